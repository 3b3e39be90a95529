# %% [markdown]
# # Writing a measurement
#
# A measurement of your own needs no package edit: subclass `irsfusion.UserMeasurement`, give
# its `name`, `dim` and the value `columns` of its table, and write `measure(t, nav, values)`
# returning z (the package's sign: INS-predicted minus measured), H over the navigation errors
# (phi convention; the columns named by `POS`, `VEL`, `ATT`, each N/E/D) and R. The filter maps H
# to the psi model itself and applies the reading at the IMU sample at or just after its time,
# with the chi-square gate. Here an altimeter with its own 0.5-m white noise:
# y = h_true + w, z = h_INS - y, h_INS = h_true - dx_D, so H[POS down] = -1 and R = sd^2.

# %%
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

import irsfusion as irs
from irsfusion.measurements.user import POS


class Altimeter(irs.UserMeasurement):
    name = "altimeter"
    dim = 1
    columns = ("alt_m",)

    def __init__(self, table, sd_m):
        super().__init__(table)
        self.sd_m = float(sd_m)

    @staticmethod
    def h(nav):
        return np.array([nav.alt_m])  # the predicted reading: the INS altitude

    def measure(self, t, nav, values):
        H = np.zeros((1, 9))
        H[0, POS.start + 2] = -1.0
        return self.h(nav) - values, H, np.array([[self.sd_m ** 2]])


# %% [markdown]
# Its readings, simulated from the flight's truth with our own seeded generator (the package's
# random streams are untouched), and the check of H against finite differences of `h`:

# %%
rng = np.random.default_rng(1)
sim = irs.simulate_scenario("short", seed=1, quiet=True)
truth = sim.table("truth")
ts = np.arange(truth.t_s.iloc[0] + 0.2, truth.t_s.iloc[-1], 0.2)  # 5 Hz
table = pd.DataFrame({"t_s": ts, "alt_m": np.interp(ts, truth.t_s, truth.alt_m) + 0.5 * rng.standard_normal(len(ts))})
alt = Altimeter(table, 0.5)
row = truth.iloc[len(truth) // 2]
nav = np.r_[np.radians([row.lat_deg, row.lon_deg]), row.alt_m, row.vn_mps, row.ve_mps, row.vd_mps, 1, 0, 0, 0]
print(alt.check_jacobian(Altimeter.h, nav, values=[row.alt_m]))

# %% [markdown]
# Through `compare` with `measurements=[alt]`: its innovations are rows of `innovations.csv`
# (`innov_altimeter_0`) and its mean NIS is in the summary (1 for a consistent 1-D measurement).

# %%
res = irs.compare("short", seed=1, measurements=[alt], quiet=True)
a = res.summary["aided"]
print(f"altimeter accepted {a['altimeter_accepted']}, rejected {a['altimeter_rejected']}, "
      f"mean NIS {a['nis_altimeter_mean']:.3f}; aided vertical RMS {a['vertical_error_m']['rms']:.2f} m")
inn = res.table("innovations")
inn = inn[inn.sensor == "altimeter"]
fig, ax = plt.subplots(figsize=(8, 3))
ax.fill_between(inn.t_s, -3 * inn.sd_innov_altimeter_0, 3 * inn.sd_innov_altimeter_0, color="0.85", label="±3 sd (S)")
ax.plot(inn.t_s, inn.innov_altimeter_0, lw=0.5, label="altimeter innovation")
ax.set_xlabel("t (s)")
ax.set_ylabel("innovation (m)")
ax.legend(fontsize=8)
fig.tight_layout()
