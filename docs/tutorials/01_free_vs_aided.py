# %% [markdown]
# # Free-inertial vs GPS/baro-aided
#
# One simulated flight, two navigators on the same sensor realization: the free-inertial IRS
# (the pure mechanization) and the closed-loop error-state EKF aided by GPS and the baro
# altimeter. The bundled `short` scenario is an 8-minute flight with a 60-s GPS outage and a
# tactical-grade IMU. This page is executed when the documentation is built.

# %%
import matplotlib.pyplot as plt
import numpy as np

import irsfusion as irs

sc = irs.load_scenario("short")
print(f"{sc.name}: {sc.duration_s:.0f} s at {sc.imu.rate_hz:g} Hz, GPS outages {sc.gps.outages}")

# %% [markdown]
# `simulate_scenario` draws the truth and every sensor from the scenario's seed; the two
# navigators then run on exactly the same IMU samples.

# %%
sim = irs.simulate_scenario(sc, seed=1)
free = irs.free_inertial(sim)
aided = irs.aided(sim)
for name, res in (("free", free), ("aided", aided)):
    s = res.summary[name]["horizontal_error_m"]
    print(f"{name:5s} horizontal error RMS {s['rms']:10.2f} m, final {s['final']:10.2f} m")

# %% [markdown]
# The aided north error against the filter's own 3-sigma band (columns `err_north_m`,
# `sd_north_m` of `aided.csv`); the GPS outage is shaded behind the band.

# %%
df = aided.tables["aided"]
t_min = df["t_s"] / 60
fig, (ax0, ax1) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
ax0.plot(free.tables["free"]["t_s"] / 60, free.tables["free"]["err_north_m"], color="tab:red")
ax0.set_ylabel("free north error (m)")
for start, dur in sc.gps.outages:
    ax1.axvspan(start / 60, (start + dur) / 60, color="0.9", zorder=0, label="GPS outage")
ax1.fill_between(t_min, -3 * df["sd_north_m"], 3 * df["sd_north_m"], color="tab:blue", alpha=0.25,
                 zorder=1, label="±3 sigma (filter)")
ax1.plot(t_min, df["err_north_m"], color="tab:blue", lw=0.8, zorder=2, label="aided north error")
ax1.set_xlabel("time (min)")
ax1.set_ylabel("aided north error (m)")
ax1.legend(loc="upper left", fontsize=8)
inside = float(np.mean(np.abs(df["err_north_m"]) <= 3 * df["sd_north_m"]))
ax1.set_title(f"{100 * inside:.1f} % of the rows inside ±3 sigma", fontsize=9)
fig.tight_layout()
