# %% [markdown]
# # Monte Carlo consistency
#
# A single run's NEES cannot say whether a filter is consistent: its epochs are time-correlated.
# A Monte Carlo campaign can: N seeded runs (run i has seed S + i) of the same scenario, the
# error statistics over the runs at each epoch, and the average NEES (ANEES) at each epoch
# against its chi-square band for N runs, chi2(N n) / N (Bar-Shalom, Li & Kirubarajan 2001
# Sec. 5.4.2). Four runs here to keep the page quick; the validation record uses 50 and 100.

# %%
import matplotlib.pyplot as plt

import irsfusion as irs

mc = irs.monte_carlo("short", runs=4, workers=1)
ep = mc.tables["mc_epochs"]
for part, s in mc.summary["anees"].items():
    lo, hi = s["bounds95"]
    print(f"{part:8s} ({s['dof']} states): time mean {s['mean']:.2f}, per-epoch band [{lo:.2f}, {hi:.2f}], "
          f"{100 * s['frac_epochs_in_band']:.0f} % of {s['epochs']} epochs inside")

# %% [markdown]
# The per-epoch ANEES of the 9 navigation states with its 95 % band, and the ratio of the
# Monte Carlo RMS error to the filter's sigma (1 for a consistent filter) for the north position.

# %%
lo, hi = mc.summary["anees"]["nees"]["bounds95"]
fig, (ax0, ax1) = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
ax0.axhspan(lo, hi, color="0.88", label=f"95 % band, {mc.summary['runs']} runs")
ax0.plot(ep["t_s"] / 60, ep["anees"], lw=0.8, label="ANEES (9 states)")
ax0.set_ylabel("ANEES")
ax0.legend(fontsize=8)
ax1.plot(ep["t_s"] / 60, ep["ratio_north_m"], lw=0.8, color="tab:green")
ax1.axhline(1.0, color="k", lw=0.6)
ax1.set_ylabel("RMS / sigma, north")
ax1.set_xlabel("time (min)")
fig.tight_layout()
