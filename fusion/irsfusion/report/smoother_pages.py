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


# ------------------------------------------------------------ single run (compare / run --smooth)
_PART_LABEL = {"nees": "9 states", "nees_pos": "position", "nees_vel": "velocity", "nees_att": "attitude"}


def _band(p):
    return f"{fmt(p['band95'][0])}–{fmt(p['band95'][1])}" if p["band95"] else "–"


@styled
def smoother_consistency_page(run) -> Figure:
    """The ``smoother_consistency`` block of summary.json (irsfusion.smoother.consistency): the
    forward and smoothed NEES next to their chi-square band with the verdict, whether each
    solution's sigmas are to be trusted, the accuracy of both and, on a recorded log, the
    forward NIS per sensor."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from .layout import wrapped

    c = run.summary["smoother_consistency"]
    fig = page("RTS smoother: consistency and accuracy")
    fig.set_layout_engine("none")  # placed by hand: axes stacked below the measured text blocks
    FigureCanvasAgg(fig)  # a renderer to measure the wrapped text blocks while stacking them
    y = 0.95
    y = wrapped(fig, 0.06, y, f"Scored on: {c['basis']}.", 110, 8) - 0.004
    y = wrapped(fig, 0.06, y, f"Band: {c['band_rule']}; above the band the solution is overconfident (its sigmas are "
                "smaller than its errors and are not to be trusted), below it conservative (sigmas safe as bounds, "
                "larger than the errors).", 120, 7.5, color="0.3") - 0.01
    for line in c["messages"]:
        bad = "NOT" in line or "worse" in line or "conservative" in line
        y = wrapped(fig, 0.06, y, ("⚠ " if bad else "") + line, 98, 8, color=REJECT if bad else "0.1",
                    fontweight="bold" if bad else "normal") - 0.004
    rows = []
    for name in ("nees", "nees_pos", "nees_vel", "nees_att"):
        f, s = c["forward"][name], c["smoothed"][name]
        rows.append([_PART_LABEL[name], str(f["dof"]), fmt(f["mean"]), _band(f), f["verdict"], fmt(f["effective_epochs"]),
                     fmt(s["mean"]), _band(s), s["verdict"], fmt(s["effective_epochs"])])
    h = 0.03 * (len(rows) + 2)
    ax = fig.add_axes((0.06, y - 0.02 - h, 0.88, h))
    draw_table(ax, ["NEES part", "dof", "forward\nmean", "forward\n95 % band", "forward", "eff.\nepochs", "smoothed\nmean",
                    "smoothed\n95 % band", "smoothed", "eff.\nepochs"], rows,
               [0.11, 0.05, 0.09, 0.13, 0.12, 0.07, 0.09, 0.13, 0.12, 0.07], fontsize=7, header_lines=2,
               title="Time-mean NEES against its band")
    y -= h + 0.07
    arows = []
    for k, a in c["accuracy"].items():
        ok = a["smoothed_not_worse"]
        arows.append([k, fmt(a["forward"]), fmt(a["smoothed"]),
                      "n/a" + (f" ({a['note']})" if a.get("note") else "") if ok is None else ("yes" if ok else "NO")])
    h = 0.028 * (len(arows) + 1)
    ax = fig.add_axes((0.06, y - h, 0.88, h))
    draw_table(ax, ["RMS error", "forward", "smoothed", "smoothed not worse"], arows, [0.25, 0.2, 0.2, 0.35], fontsize=7.5,
               title=f"Accuracy ({c['accuracy_basis']})")
    y -= h + 0.06
    nis = c.get("forward_nis") or {}
    if nis:
        nrows = [[k, str(n["dof"]), fmt(n["mean"]), _band(n), fmt(n["effective_epochs"]), n["verdict"]] for k, n in nis.items()]
        h = 0.028 * (len(nrows) + 1)
        ax = fig.add_axes((0.06, y - h, 0.88, h))
        draw_table(ax, ["sensor", "dof", "mean NIS", "95 % band", "eff. epochs", "verdict"], nrows,
                   [0.22, 0.08, 0.14, 0.22, 0.14, 0.2], fontsize=7.5,
                   title="Forward filter NIS (accepted innovations; the check that needs no truth)")
    return fig
