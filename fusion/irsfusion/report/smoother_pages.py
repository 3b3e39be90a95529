"""Monte Carlo pages of the RTS smoother (``irsfusion montecarlo --smooth``): the smoothed RMS
error over the smoothed sigma per component against the N-run band (the forward filter's ratio
beside it), and the smoothed ANEES against its chi-square bounds with the forward and smoothed
horizontal error at the end of each outage. Drawn only when the campaign holds the
``"smoothed"`` block and ``mc_smoothed_epochs.csv``."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from .layout import with_gaps
from .montecarlo_data import COMPONENTS, NEES_PARTS, MonteCarloData, consistency_word
from .style import AIDED, GPS, REJECT, SMOOTHED, TRUTH, draw_table, page, plot_line, shade_outages, styled, time_scale
from .tables import fmt


def _t(mc: MonteCarloData, df):
    scale, label = time_scale(mc.duration_s)
    return df["t_s"].to_numpy() / scale, scale, label


def _ylim(ax, lo, hi, values, pad):
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    ylo = min(lo, float(v.min()) if v.size else lo)
    yhi = max(hi, float(v.max()) if v.size else hi)
    p = pad * (yhi - ylo)
    ax.set_ylim(max(0.0, ylo - p), yhi + p)


@styled
def mc_smoothed_ratio(mc: MonteCarloData) -> Figure:
    s = mc.summary["smoothed"]
    fig = page("RTS smoother: RMS error / σ over time")
    ep, sep = mc.epochs, mc.smoothed_epochs
    t, scale, tlabel = _t(mc, sep)
    lo, hi = s["rms_over_sd"]["band95"]
    pc = s["rms_over_sd"]["per_component"]
    gs = fig.add_gridspec(4, 3, height_ratios=[0.22, 1, 1, 1])
    axes = []
    for i, (c, label, unit, _f) in enumerate(COMPONENTS):
        ax = fig.add_subplot(gs[1 + i // 3, i % 3])
        axes.append(ax)
        ax.axhspan(lo, hi, color=GPS, alpha=0.14, lw=0, label=f"95 % band for {mc.n_runs} runs [{fmt(lo)}, {fmt(hi)}]")
        ax.axhline(1.0, color=TRUTH, lw=0.8, ls=":", label="ideal 1")
        r = sep[f"ratio_{c}"].to_numpy()
        rf = ep[f"ratio_{c}"].to_numpy()
        plot_line(ax, t, rf, mc.max_points, color=AIDED, lw=0.7, alpha=0.6, label="forward: MC RMS / filter σ")
        plot_line(ax, t, r, mc.max_points, color=SMOOTHED, lw=1.0, label="smoothed: MC RMS / smoother σ")
        shade_outages(ax, mc.outages, scale)
        _ylim(ax, lo, hi, np.concatenate([r, rf]), 0.1)
        ax.set_xlim(t[0], t[-1])
        ax.set_xlabel(tlabel)
        ax.set_ylabel("RMS / σ")
        frac = pc[c]["frac_epochs_in_band"]
        ax.set_title(f"{label[:1].upper() + label[1:]}\nsmoothed mean {fmt(pc[c]['mean'])}, "
                     f"{'n/a' if frac is None else f'{100 * frac:.0f} %'} in band", loc="left", fontsize=8)
    handles, labels = [], []
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    lax = fig.add_subplot(gs[0, :])
    lax.set_axis_off()
    lax.legend(handles, labels, loc="center", ncol=2, frameon=False, fontsize=7.5)
    return fig


@styled
def mc_smoothed_anees(mc: MonteCarloData) -> Figure:
    s = mc.summary["smoothed"]
    fig = page("RTS smoother: ANEES and outage errors")
    sep = mc.smoothed_epochs
    t, scale, tlabel = _t(mc, sep)
    gs = fig.add_gridspec(5, 1, height_ratios=[1.0, 1, 1, 1, 1])
    for k, (p, label) in enumerate(NEES_PARTS):
        ax = fig.add_subplot(gs[1 + k])
        a = s["anees"][p]
        lo, hi = a["bounds95"]
        v = sep[f"a{p}"].to_numpy()
        vf = mc.epochs[f"a{p}"].to_numpy()
        ax.axhspan(lo, hi, color=GPS, alpha=0.13, lw=0, label=f"95 % band of the mean of {mc.n_runs} χ²({a['dof']})")
        ax.axhline(a["dof"], color=GPS, lw=0.8, ls=":")
        for vals, col, lab in ((vf, AIDED, "forward"), (v, SMOOTHED, "smoothed")):
            ok = np.isfinite(vals)
            tg, vg = with_gaps(t[ok], vals[ok])
            plot_line(ax, tg, vg, mc.max_points, color=col, lw=0.8, label=f"ANEES {lab}")
        if a["mean"] is not None:
            ax.axhline(a["mean"], color=REJECT, lw=0.9, ls="--", label="smoothed time mean")
        shade_outages(ax, mc.outages, scale)
        _ylim(ax, lo, hi, np.concatenate([v[np.isfinite(v)], [lo, hi]]), 0.12)
        ax.set_xlim(t[0], t[-1])
        ax.set_ylabel(f"ANEES ({a['dof']} dof)")
        ax.set_xlabel(tlabel)
        frac = a["frac_epochs_in_band"]
        ax.set_title(f"Smoothed ANEES, {label}: time mean {fmt(a['mean'])} in [{fmt(lo)}, {fmt(hi)}] → "
                     f"{consistency_word(a['mean'], lo, hi)}; "
                     f"{'n/a' if frac is None else f'{100 * frac:.1f} %'} of {a['epochs']} epochs inside",
                     loc="left", fontsize=8)
        ax.legend(loc="upper right", fontsize=6.5, ncol=2)
    ax = fig.add_subplot(gs[0])
    body = [[fmt(o["start_s"]), fmt(o["duration_s"])] +
            [fmt(o[k][st]) for k in ("forward_hor_err_end_m", "smoothed_hor_err_end_m") for st in ("mean", "rms", "max")]
            for o in s["outages"]] or [["–", "no GPS outage", "", "", "", "", "", ""]]
    draw_table(ax, ["start (s)", "duration (s)", "forward mean", "forward RMS", "forward max", "smoothed mean",
                    "smoothed RMS", "smoothed max"], body, [0.12, 0.12] + [0.126] * 6, fontsize=8,
               title="Horizontal error at the end of each outage over the runs (m), forward vs smoothed")
    return fig
