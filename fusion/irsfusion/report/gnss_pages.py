"""The GNSS page of a compare report with ``[gnss]`` (issue 28): the sky plot of the satellites
tracked (azimuth / elevation tracks from ``gnss_obs.csv``), the satellites tracked and used per
epoch with the least-squares fix's HDOP (``gnss_epochs.csv``), and the mean NIS of each
satellite's pseudorange + rate blocks against the 95 % chi-square band of a mean of that many
2-dof values (Bar-Shalom, Li & Kirubarajan 2001 Sec. 5.4.2; :func:`irsfusion.evaluation.chi2_mean_band`)."""

from __future__ import annotations

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from ..chisquare import chi2_mean_band
from .style import AIDED, GPS, GRAY, REJECT, page, styled, time_scale


def has_gnss(run) -> bool:
    """The run directory holds the GNSS tables (a ``[gnss]`` scenario)."""
    return (run.run_dir / "gnss_obs.csv").is_file() and (run.run_dir / "gnss_epochs.csv").is_file()


@styled
def gnss_page(run) -> Figure:
    obs = pd.read_csv(run.run_dir / "gnss_obs.csv")
    ep = pd.read_csv(run.run_dir / "gnss_epochs.csv")
    g = run.summary.get("gnss", {})
    fig = page(f"GNSS: sky, satellites in view and per-satellite NIS ({g.get('coupling', '?')} coupling)")
    gs = fig.add_gridspec(3, 1, height_ratios=[1.25, 0.8, 0.8])
    sky = fig.add_subplot(gs[0], projection="polar")
    sky.set_theta_zero_location("N")
    sky.set_theta_direction(-1)  # azimuth clockwise from north
    for sat, d in obs.groupby("sat"):
        th, r = np.radians(d["az_deg"].to_numpy()), 90.0 - d["el_deg"].to_numpy()
        sky.plot(th, r, ".", ms=1.2, color=AIDED)
        sky.annotate(sat, (th[-1], r[-1]), fontsize=6, color=AIDED)
    sky.set_rlim(0, 90)
    sky.set_rticks([0, 30, 60, 90])
    sky.set_yticklabels(["90°", "60°", "30°", "0°"], fontsize=6)
    sky.set_title("Sky plot: tracks of the satellites tracked (elevation from the centre)", loc="left", fontsize=8)
    scale, tlabel = time_scale(run.duration_s)
    ax = fig.add_subplot(gs[1])
    t = ep["t_s"].to_numpy() / scale
    ax.step(t, ep["n_sats_tracked"], where="post", color=GRAY, lw=1.0, label="tracked")
    if ep["n_used"].notna().any():
        ax.step(t, ep["n_used"], where="post", color=GPS, lw=1.0, label="used by the tight filter")
    ax.axhline(4, color=REJECT, lw=0.7, ls=":", label="4: a least-squares fix")
    ax.set_ylabel("satellites")
    ax.set_xlabel(tlabel)
    ax2 = ax.twinx()
    ax2.plot(t, ep["hdop"], color=AIDED, lw=0.8, alpha=0.7, label="HDOP of the fix")
    ax2.set_ylabel("HDOP")
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, fontsize=7, ncol=4, loc="upper center", bbox_to_anchor=(0.5, 1.25), frameon=False)
    ax3 = fig.add_subplot(gs[2])
    inn = pd.read_csv(run.run_dir / "innovations.csv", usecols=lambda c: c in ("sensor", "sat", "nis"),
                      dtype={"sensor": str, "sat": str})
    s = inn[inn["sensor"] == "gnss"] if "sat" in inn.columns else inn.iloc[:0]
    if len(s):
        by = s.groupby("sat")["nis"]
        names = list(by.mean().index)
        mean, count = by.mean().to_numpy(), by.size().to_numpy()
        x = np.arange(len(names))
        band = np.array([chi2_mean_band(2.0 * c, c) for c in count])
        inside = (mean >= band[:, 0]) & (mean <= band[:, 1])
        ax3.bar(x, mean, color=np.where(inside, GPS, REJECT), width=0.7, label="mean NIS (2 dof)")
        ax3.errorbar(x, np.full(len(x), 2.0), yerr=[2.0 - band[:, 0], band[:, 1] - 2.0], fmt="none", ecolor=TRUTH_GRAY,
                     capsize=2, lw=0.8, label="95 % band of the mean")
        ax3.set_xticks(x, names, rotation=90, fontsize=6)
        ax3.set_ylabel("mean NIS")
        ax3.legend(fontsize=7, frameon=False)
        ax3.set_title(f"Per-satellite NIS: {int(inside.sum())} of {len(x)} satellites inside the band; "
                      f"{g.get('sat_blocks_rejected', 0)} blocks rejected of "
                      f"{g.get('sat_blocks_accepted', 0) + g.get('sat_blocks_rejected', 0)}", loc="left", fontsize=8)
    else:
        ax3.set_axis_off()
        ax3.text(0.5, 0.5, "loose coupling: no per-satellite innovations", ha="center", va="center")
    return fig


TRUTH_GRAY = "0.2"
