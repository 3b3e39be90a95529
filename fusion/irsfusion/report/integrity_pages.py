"""Integrity pages of a compare run with ``[integrity]`` (gnss.ssbank; docs/integrity.md): the
protection levels against the errors and the phase's alert limits over time, with the
detections, exclusions and receiver outages marked, each operation's alert-limit crossing in an
outage; and the Stanford diagrams (error against protection level, horizontal and vertical, the
regions counted; Tossaint et al. 2007). Drawn from ``integrity.csv`` beside the summary."""

from __future__ import annotations

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from .style import AIDED, GPS, REJECT, TRUTH, page, styled, time_scale


def integrity_table(run) -> pd.DataFrame:
    text = ("candidate", "excluded_now", "excluded", "detector", "phase")
    df = pd.read_csv(run.run_dir / "integrity.csv", dtype={c: str for c in text})
    for c in text:
        df[c] = df[c].fillna("")
    return df


def _mark(ax, df, t, scale):
    ex = df[df["excluded_now"] != ""]
    al = df[df["alert"] == 1]
    for x in ex["t_s"]:
        ax.axvline(x / scale, color=GPS, lw=0.8, ls="--")
    if len(al):
        ax.plot(al["t_s"] / scale, np.zeros(len(al)), "|", color=REJECT, ms=10, label="alert")
    out = df["gnss"].to_numpy() == 0
    if out.any():
        ax.fill_between(t, 0, 1, where=out, transform=ax.get_xaxis_transform(), color="0.85", lw=0, label="no satellite")


@styled
def integrity_levels(run) -> Figure:
    df = integrity_table(run)
    s = run.summary["integrity"]
    scale, label = time_scale(float(df["t_s"].iloc[-1] - df["t_s"].iloc[0]) if len(df) else 0.0)
    t = df["t_s"].to_numpy() / scale
    fig = page("Integrity: protection levels, errors and alert limits")
    axs = fig.subplots(2, 1, sharex=True)
    for ax, pl, err, nofde, al, name in ((axs[0], "hpl_m", "h_err_m", "h_err_nofde_m", "hal_m", "horizontal"),
                                         (axs[1], "vpl_m", "v_err_m", "v_err_nofde_m", "val_m", "vertical")):
        ax.semilogy(t, df[pl], color=AIDED, label=pl.upper()[:3])
        ax.semilogy(t, np.maximum(df[err], 1e-3), color=TRUTH, lw=0.8, label=f"{name} error")
        if not np.allclose(df[nofde], df[err]):
            ax.semilogy(t, np.maximum(df[nofde], 1e-3), color=REJECT, lw=0.6, alpha=0.7, label="error without exclusion")
        if df[al].notna().any():
            ax.semilogy(t, df[al], color="k", lw=0.8, ls=":", label="alert limit")
        _mark(ax, df, t, scale)
        ax.set_ylabel(f"{name} (m)")
        ax.legend(fontsize=7, loc="upper left", ncol=3)
    axs[1].set_xlabel(label)
    txt = [f"{e['t_s']:.0f} s: {e['event']} {e['sat']} ({e['detector']})" for e in s.get("first_events", [])[:6]]
    for c in s.get("coasting", []):
        ta = ", ".join(f"{k} {v:.0f} s" for k, v in c["time_available_s"].items())
        txt.append(f"outage from {c['start_s']:.0f} s ({c['duration_s']:.0f} s): available for {ta}")
    if txt:
        fig.text(0.02, 0.03, "\n".join(txt), fontsize=7, va="bottom")
    return fig


@styled
def stanford_page(run) -> Figure:
    df = integrity_table(run)
    st = run.summary["integrity"]["stanford"]
    fig = page("Integrity: Stanford diagrams")
    axs = fig.subplots(2, 1)
    for ax, pl, err, al, name in ((axs[0], "hpl_m", "h_err_m", "hal_m", "horizontal"),
                                  (axs[1], "vpl_m", "v_err_m", "val_m", "vertical")):
        ok = df["alert"].to_numpy() == 0
        x, y = df[err].to_numpy(), df[pl].to_numpy()
        ax.loglog(x[ok], y[ok], ".", ms=2, color=AIDED, label="epochs")
        if (~ok).any():
            ax.loglog(x[~ok], y[~ok], "x", ms=3, color=REJECT, label="alerted")
        fin = np.isfinite(y)  # an unbounded level (ssbank.epoch_test: an inconsistent sub-filter) at the top edge
        hi = max(np.nanmax(y[fin], initial=0.0), np.nanmax(x), float(np.nanmax(df[al])) if df[al].notna().any() else 1.0) * 2
        lo = max(1e-3, min(np.nanmin(x[x > 0]) if (x > 0).any() else 1e-2, np.nanmin(y[fin], initial=np.inf)) / 2)
        if (~fin).any():
            ax.loglog(x[~fin], np.full((~fin).sum(), hi / 1.05), "^", ms=3, color=REJECT, label="level unbounded")
        ax.plot([lo, hi], [lo, hi], "k-", lw=0.8)
        if df[al].notna().any():
            for a in sorted(set(df[al].dropna())):
                ax.axhline(a, color="k", ls=":", lw=0.7)
                ax.axvline(a, color="k", ls=":", lw=0.7)
        ax.set_xlim(lo, hi)
        ax.set_ylim(lo, hi)
        ax.set_xlabel(f"{name} error (m)")
        ax.set_ylabel(f"{pl.upper()[:3]} (m)")
        c = st[name]
        ax.set_title(f"{name}: nominal {c['nominal']}, misleading {c['misleading']}, hazardously misleading "
                     f"{c['hazardously_misleading']}, unavailable {c['unavailable']} (+{c['unavailable_misleading']} MI), "
                     f"alerted {c['alerted']}; error > PL unalerted {c['error_above_pl_unalerted']}", fontsize=7)
        ax.legend(fontsize=7, loc="lower right")
    return fig
