"""Notebook-style tour of the Python API: simulate a flight, run free-inertial and GPS/baro-aided
navigation on the same sensor data, and plot the aided north error with its 3-sigma band.

    python examples/free_vs_aided.py [--scenario short] [--seed 1] [--out free_vs_aided.png]

Every table is a pandas DataFrame with the CSV column names of the README ("Output files and
columns"); the summaries are the summary.json content. Run as is it takes seconds (the bundled
8-minute ``short`` flight; the first run ever also compiles the numba kernels, about 20 s).
"""

# %% imports -- irsfusion itself imports nothing heavy until a function is called
import argparse

import matplotlib

matplotlib.use("Agg")  # a file, no window (remove in a notebook)
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import irsfusion as irs  # noqa: E402

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--scenario", default="short", help="bundled name or scenario file (default short)")
ap.add_argument("--seed", type=int, default=1, help="seed of the sensor errors (default 1)")
ap.add_argument("--out", default="free_vs_aided.png", help="figure file (default free_vs_aided.png)")
args = ap.parse_args()

# %% the scenario: a bundled name, a TOML file or a dict
sc = irs.load_scenario(args.scenario)
print(f"{sc.name}: {sc.duration_s:.0f} s at {sc.imu.rate_hz:g} Hz; bundled: {', '.join(irs.presets()['scenarios'])}")

# %% one simulation, two navigators on the same sensor realization
sim = irs.simulate_scenario(sc, seed=args.seed)
free = irs.free_inertial(sim)
aided = irs.aided(sim)
print(sim.tables["imu"].head(3))

# %% the figures of summary.json
for name, res in (("free", free), ("aided", aided)):
    s = res.summary[name]["horizontal_error_m"]
    print(f"{name:5s} horizontal error RMS {s['rms']:10.2f} m, final {s['final']:10.2f} m")
a = aided.summary["aided"]
print(f"aided: {100 * a['frac_within_3sigma']:.1f} % of position errors within 3 sigma, mean NEES {a['nees_mean']:.2f}")

# %% the aided north error against its filter 3-sigma band (columns err_north_m, sd_north_m)
df = aided.tables["aided"]
t_min = df["t_s"] / 60
inside = float(np.mean(np.abs(df["err_north_m"]) <= 3 * df["sd_north_m"]))
fig, (ax0, ax1) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
ax0.plot(free.tables["free"]["t_s"] / 60, free.tables["free"]["err_north_m"], color="tab:red")
ax0.set_ylabel("free north error (m)")
ax1.fill_between(t_min, -3 * df["sd_north_m"], 3 * df["sd_north_m"], color="tab:blue", alpha=0.2, label="±3 sigma (filter)")
ax1.plot(t_min, df["err_north_m"], color="tab:blue", lw=0.8, label="aided north error")
for start, dur in sc.gps.outages:
    ax1.axvspan(start / 60, (start + dur) / 60, color="0.85", zorder=0, label="GPS outage")  # under the band
ax1.set_xlabel("time (min)")
ax1.set_ylabel("aided north error (m)")
ax1.legend(loc="upper left", fontsize=8)
ax1.set_title(f"{100 * inside:.1f} % of the rows inside ±3 sigma", fontsize=9)
fig.tight_layout()
fig.savefig(args.out, dpi=100)
print(f"wrote {args.out}")
