# %% [markdown]
# # Driving the filter yourself
#
# `irsfusion.AidedFilter` is the same aided filter as `irsfusion.aided`, stepped by the caller
# (the filterpy / navlie habit): `propagate` with each IMU interval's increments, then
# `update_gps` / `update_baro` with the measurements of that interval, and read the state. Every
# step is one call of the batch filter's own loop, so the stepped run equals the batch run (to
# 1e-9, `tests/test_stepfilter.py`). Here the first 60 s of the `short` flight, then the
# helpers `plot_error` and `plot_nees` on the batch run.

# %%
import numpy as np

import irsfusion as irs
from irsfusion.navigator import measurements_in

sim = irs.simulate_scenario("short", seed=2, quiet=True)
f = irs.AidedFilter.from_simulation(sim)
raw = sim.raw
t, dth, dv = raw.truth.t, raw.imu.dtheta, raw.imu.dv
for k in range(1, 3001):  # 60 s at 50 Hz
    f.propagate(t[k], dth[k - 1], dv[k - 1])
    for _, fix in measurements_in(sim.gps, t[k - 1:k + 1]).iterrows():
        f.update_gps(fix)
    b = measurements_in(sim.baro, t[k - 1:k + 1])
    if len(b):
        f.update_baro(b.iloc[0].to_dict())
print(f)
print({k: round(v, 6) if isinstance(v, float) else v for k, v in f.solution().items()})

# %% [markdown]
# The batch run on the same simulation gives the same state at that sample:

# %%
batch = irs.aided(sim, output_rate_hz=0, quiet=True)
print("largest difference of the navigation state:", float(np.max(np.abs(f.nav - batch.raw.nav[3000]))))

# %% [markdown]
# `plot_error` draws an error with the filter's 3-sigma band (the outage shading under it);
# `plot_nees` the NEES at the GPS epochs with its chi-square band and the fraction inside.

# %%
fig1 = irs.plot_error(batch, what="position")
fig2 = irs.plot_nees(batch)
