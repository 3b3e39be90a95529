# %% [markdown]
# # A recorded log, forward and smoothed
#
# Recorded logs run through the same filter as simulations: alignment (accelerometer levelling
# and gyrocompassing, or the GPS course), free-inertial and aided navigation, and optionally the
# Rauch-Tung-Striebel smoother. Here the bundled demo flight (`log_demo`: a 10-minute Algiers
# departure after a 180-s alignment hold, navigation-grade IMU) is first written as logs, with
# the IMU mounted x-right, y-forward, z-up as a run file's `[imu] axes` declares it; then the
# logs are read back exactly as a user's files would be, with a 60-s GPS outage withheld.

# %%
import shutil
from pathlib import Path

import matplotlib.pyplot as plt

import irsfusion as irs
from irsfusion.recorded import write_sim_logs

sim = irs.simulate_scenario("log_demo")
paths = write_sim_logs(sim.raw, "demo", axes=("y", "x", "-z"), kfgins=False)
runfile = Path("demo") / "demo_run.toml"
shutil.copy(Path(__file__).resolve().parents[2] / "examples" / "demo_run.toml", runfile)
print(sorted(p.name for p in Path("demo").iterdir()))

# %%
res = irs.run_logs(runfile, gps_outages=[(240.0, 60.0)], smooth=True, quiet=True)  # seconds after the navigation start
for name in ("aided", "smoothed"):
    h = res.summary[name]["horizontal_error_m"]
    print(f"{name:8s} horizontal RMS {h['rms']:.2f} m, max {h['max']:.2f} m")
sc = res.summary.get("smoother_consistency", {})
print("smoothed sigmas to be trusted:", sc.get("sigmas_trusted"))

# %% [markdown]
# The east error through the withheld 60 s with the filter's 3-sigma band, forward and
# smoothed: the smoother uses the fixes after the outage too, so its error and its band stay
# small through it.

# %%
df = res.tables["aided"]
t = df["t_s"] - df["t_s"].iloc[0]
fig, ax = plt.subplots(figsize=(8, 3.5))
ax.axvspan(240.0, 300.0, color="0.9", zorder=0, label="GPS withheld")
ax.fill_between(t, -3 * df["sd_east_m"], 3 * df["sd_east_m"], color="tab:blue", alpha=0.25, zorder=1, label="±3 sigma")
ax.plot(t, df["err_east_m"], color="tab:blue", lw=0.8, zorder=2, label="aided (forward) east error")
sm = res.tables["smoothed"]
sm = sm.build(sm.rows) if hasattr(sm, "build") else sm  # smoothed.csv may come as a lazy table
ts = sm["t_s"] - df["t_s"].iloc[0]
ax.fill_between(ts, -3 * sm["sd_east_m"], 3 * sm["sd_east_m"], color="tab:green", alpha=0.25, zorder=1,
                label="±3 sigma, smoothed")
ax.plot(ts, sm["err_east_m"], color="tab:green", lw=0.8, zorder=2, label="smoothed east error")
ax.set_xlabel("time after the navigation start (s)")
ax.set_ylabel("east error (m)")
ax.legend(fontsize=8)
fig.tight_layout()
