"""The PDF report of an ``irsfusion montecarlo`` output directory (issue 6).

    from irsfusion.report import build_report            # dispatches on summary.json "kind"
    paths = build_report("/tmp/mc20", "/tmp/mc20/report.pdf")
    # -> [report.pdf, report_montecarlo.csv]

Pages (A4 portrait, in order): cover (scenario, runs, seeds and the replay rule, error model,
verdict in plain words, time-averaged RMS/sigma per component); summary tables; Monte Carlo RMS
error vs filter sigma vs covariance-analysis sigma for position, velocity and attitude (aided,
and free-inertial against the covariance analysis's free sigma); RMS/sigma over time with the
N-run band; ANEES; NIS per sensor; distributions of the per-run final errors and of the GPS
outage drift (one more page per five further outages).

The input is what :func:`irsfusion.montecarlo.write_campaign` writes: ``summary.json``
(``"kind": "montecarlo"``), ``mc_epochs.csv``, ``mc_runs.csv``, ``mc_outages.csv``,
``mc_nis.csv`` and -- when the summary holds a ``covariance`` block -- ``covariance.csv``.
Every number printed in a table comes unchanged from summary.json (:func:`montecarlo_rows`, the
rows of ``<stem>_montecarlo.csv``); the curves come from the CSV files. Nothing depends on the
wall clock or on the engine that ran the campaign (the summary's ``engine`` block is not read),
so two builds from the same directory are byte-identical.
"""


from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
from matplotlib import ticker
from matplotlib.figure import Figure
from matplotlib.patches import FancyBboxPatch

from .layout import ERROR_MODEL_TEXT, Page, cover_header, outages_text, with_gaps, wrapped
from .montecarlo_data import (COMPONENT_NAMES, COMPONENTS, DIST_STATS, FINAL_HISTS, GROUPS, LABEL,
                              NEES_PARTS, RATIO_KEYS, RUN_ROWS, SHORT, MonteCarloData, consistency_word,
                              load_montecarlo, montecarlo_rows, montecarlo_verdict, nis_phrase, write_montecarlo_table)
from .pdf import pdf_metadata, write_pdf
from .smoother_pages import mc_smoothed_anees, mc_smoothed_ratio
from .style import (AIDED, BARO, FREE, GPS, REJECT, TRUTH, draw_table, footer, page,
                    plain_log, plot_line, shade_outages, style, styled, time_scale)
from .tables import fmt

OUTAGES_ON_FIRST_PAGE = 2  # outage-drift histograms on the distributions page
OUTAGES_PER_PAGE = 5  # on each further page

def _t(mc: MonteCarloData, df):
    scale, label = time_scale(mc.duration_s)
    return df["t_s"].to_numpy() / scale, scale, label


def _xlim(ax, mc: MonteCarloData, scale: float) -> None:
    t = mc.epochs["t_s"].to_numpy()
    ax.set_xlim(t[0] / scale, t[-1] / scale)


def _log_limits(ax, *series, decades: float = 5.0) -> None:
    """Log y limits showing every positive value, at most ``decades`` below the largest."""
    v = np.concatenate([np.asarray(s, float).ravel() for s in series])
    v = v[np.isfinite(v) & (v > 0)]
    if not v.size:
        return
    top = float(v.max())
    bottom = max(float(v.min()), top * 10.0 ** -decades)
    ax.set_ylim(bottom / 1.6, top * 1.8)


def _positive(y):
    y = np.asarray(y, float)
    return np.where(y > 0, y, np.nan)


def _legend_axes(fig, spec, axes, ncol):
    """One legend, in its own axis-off row, for the panels ``axes`` (which draw the same items):
    the labelled artists of all panels, each label once, in the order they were drawn."""
    handles, labels = [], []
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    lax = fig.add_subplot(spec)
    lax.set_axis_off()
    lax.legend(handles, labels, loc="center", ncol=ncol, frameon=False, fontsize=7.5, handlelength=2.2,
               columnspacing=1.6)
    return lax


def _cap(text: str) -> str:
    return text[:1].upper() + text[1:]


def _finish_log_axis(ax, mc, scale, series, decades, ylabel, xlabel, title) -> None:
    """Log y axis spanning ``decades`` of the series, the flight's time range, labels, title."""
    ax.set_yscale("log")
    plain_log(ax)
    _log_limits(ax, *series, decades=decades)
    _xlim(ax, mc, scale)
    ax.set_ylabel(ylabel)
    ax.set_xlabel(xlabel)
    ax.set_title(title, loc="left", fontsize=8)


def _band_ylim(ax, lo, hi, values, pad, top=1.0) -> None:
    """y limits that hold the band [lo, hi] and the finite values, padded by pad x the span
    below (floored at 0) and top x that above."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    ylo = min(lo, float(v.min()) if v.size else lo)
    yhi = max(hi, float(v.max()) if v.size else hi)
    p = pad * (yhi - ylo)
    ax.set_ylim(max(0.0, ylo - p), yhi + top * p)


def _int_counts(ax) -> None:
    ax.yaxis.set_major_locator(ticker.MaxNLocator(integer=True))


# ---------------------------------------------------------------------------------- 1 cover
@styled
def mc_cover(mc: MonteCarloData) -> Figure:
    s = mc.summary
    fig, x0, y = cover_header("irsfusion Monte Carlo report", s["scenario"], s.get("description"))
    y -= 0.006
    a, b = s["seeds"]
    otxt = outages_text(mc.outages)
    meta = [("runs", f"{s['runs']}"), ("seeds", f"{a}–{b} (run i has seed {s['seed']} + i)"),
            ("replay", str(s["replay"])),
            ("error model", ERROR_MODEL_TEXT.get(s["error_model"], str(s["error_model"]))),
            ("output grid", f"every {fmt(s['decimate_s'])} s, {s['epochs']} epochs"
                            f" ({fmt(mc.duration_s)} s)"),
            ("GPS outages", otxt),
            ("covariance", "covariance analysis of the same model on the same grid" if "covariance" in s
             else "no covariance analysis in this campaign"),
            ("software", f"irsfusion {s['version']}")]
    if s.get("created"):
        meta.append(("created", str(s["created"])))
    for k, v in meta:
        wrapped(fig, x0, y, k, 30, 8.5, fontweight="bold")
        y = wrapped(fig, x0 + 0.13, y, v, 92, 8.5) + 0.001
    y = wrapped(fig, x0, y - 0.014, "Verdict", 30, 11, fontweight="bold") - 0.008
    y_top = y
    y = wrapped(fig, x0 + 0.012, y, montecarlo_verdict(s), 100, 9.5)
    fig.patches.append(FancyBboxPatch(
        (x0 - 0.002, y + 0.001), 0.864, y_top - y + 0.002, boxstyle="round,pad=0.008", transform=fig.transFigure,
        facecolor="#eef3fa", edgecolor="#9db4d6", lw=0.8, zorder=-1))
    lo, hi = mc.band
    y = wrapped(fig, x0, y - 0.022, "How to read the statistics", 60, 11, fontweight="bold") - 0.004
    notes = [
        f"RMS error / σ: at each epoch, the RMS over the {s['runs']} runs of the aided error over the quadratic mean "
        f"of the filter's 1σ; 1 for an honest filter. Its 95 % band is 1 ± 1.96/√(2N) = [{fmt(lo)}, {fmt(hi)}] "
        "(relative spread of a sample RMS of N Gaussian errors); neighbouring epochs are correlated, so the fraction "
        "of epochs inside the band fluctuates more than a binomial 95 %. Above 1: σ optimistic; below 1: pessimistic.",
        "ANEES: the mean over the runs of the NEES at each GPS epoch, inside [χ²(0.025, Nn)/N, χ²(0.975, Nn)/N] for n "
        "states (Bar-Shalom, Li & Kirubarajan 2001, Sec. 5.4.2). NIS: the mean over runs and fixes per grid interval, "
        "band χ²(p, md)/m for m values of dimension d.",
        "Covariance analysis: the filter's own error model propagated along the truth (no sampling); its aided σ "
        "should equal the filter σ, its free σ the free-inertial Monte Carlo RMS.",
        "Attitude errors are the error angles of the chosen model (north, east, down components), drawn in degrees.",
    ]
    for t in notes:
        y = wrapped(fig, x0 + 0.012, y, "•  " + t, 118, 8, color="0.15") - 0.002
    # time-averaged ratio per component at a glance
    h = min(0.27, y - 0.11)
    ax = fig.add_axes((x0 + 0.05, 0.075, 0.80, h))
    pc = s["rms_over_sd"]["per_component"]
    x = np.arange(len(COMPONENT_NAMES))
    ax.axhspan(lo, hi, color=GPS, alpha=0.13, lw=0, label=f"95 % band for {s['runs']} runs [{fmt(lo)}, {fmt(hi)}]")
    ax.axhline(1.0, color=TRUTH, lw=0.8, ls=":", label="ideal 1")
    m = np.array([np.nan if pc[c]["mean"] is None else pc[c]["mean"] for c in COMPONENT_NAMES], float)
    ax.plot(x - 0.12, m, "o", color=AIDED, ms=6, label="aided RMS / filter σ, time average", zorder=4)
    vals = [m]
    cov = s.get("covariance")
    if cov:
        fm = np.array([np.nan if cov["free_mc_rms_over_cov_sd"][c]["mean"] is None else
                       cov["free_mc_rms_over_cov_sd"][c]["mean"] for c in COMPONENT_NAMES], float)
        ax.plot(x + 0.12, fm, "s", color=FREE, ms=5, label="free-inertial RMS / covariance σ, time average", zorder=4)
        vals.append(fm)
    _band_ylim(ax, lo, hi, np.concatenate(vals), 0.15, top=2.2)
    ax.set_xticks(x, [SHORT[c] for c in COMPONENT_NAMES])
    ax.set_xlim(-0.6, len(x) - 0.4)
    ax.set_xlabel("error component (position N/E/D, velocity N/E/D, attitude N/E/D)")
    ax.set_ylabel("RMS error / σ")
    ax.set_title("RMS error / σ per component, time-averaged (summary.json)", loc="left")
    ax.legend(loc="upper center", ncol=2, fontsize=6.8)
    ax.grid(False, axis="x")
    return fig


# ---------------------------------------------------------------------------------- 2 summary
def _by(rows):
    d = {}
    for r in rows:
        d.setdefault((r["section"], r["quantity"]), {})[r["statistic"]] = r["value"]
    return d


@styled
def mc_summary_page(mc: MonteCarloData) -> Figure:
    s = mc.summary
    fig = page("Monte Carlo summary")
    rows = montecarlo_rows(s)
    by = _by(rows)
    has_cov = "covariance" in s
    n_out = len(s["outages"])
    n_runs_rows = sum(k in s["runs_distribution"] for k, *_ in RUN_ROWS)
    heights = [9 + 2, 4 + 1.6, len(s["nis"]) + 1.6 if s["nis"] else 0, n_runs_rows + 1.6, 3 * n_out + 2 if n_out else 0]
    heights = [h for h in heights if h]
    gs = fig.add_gridspec(len(heights), 1, height_ratios=heights)
    k = 0
    lo, hi = s["rms_over_sd"]["band95"]
    ax = fig.add_subplot(gs[k])
    k += 1
    body = []
    for c in COMPONENT_NAMES:
        d = by[("rms_over_sd", f"RMS error / filter σ, {LABEL[c]}")]
        row = [_cap(LABEL[c])] + [fmt(d[st]) for st in RATIO_KEYS]
        if has_cov:
            cs = by[("covariance", f"covariance-analysis σ / filter σ, {LABEL[c]}")]
            fs = by[("covariance", f"free-inertial MC RMS / covariance σ, {LABEL[c]}")]
            row += [fmt(cs["mean"]), fmt(fs["final"]), fmt(fs["mean"])]
        body.append(row)
    head = ["component", "RMS / σ\ntime mean", "RMS / σ\nmin", "RMS / σ\nmax", "epochs\nin band", "runs in\n±3σ"]
    widths = [0.16] + [0.105] * 5
    if has_cov:
        head += ["cov. σ /\nfilter σ", "free RMS /\ncov. σ, end", "free RMS /\ncov. σ, mean"]
        widths += [0.105] * 3
    draw_table(ax, head, body, widths, fontsize=7.5, header_lines=2,
               title=f"RMS error / σ per component; 95 % band for {s['runs']} runs [{fmt(lo)}, {fmt(hi)}]")
    ax = fig.add_subplot(gs[k])
    k += 1
    body = []
    for p, label in NEES_PARTS:
        d = by[("anees", f"ANEES, {label}")]
        body.append([_cap(label), fmt(d["dof"]), fmt(d["mean"]), fmt(d["band low"]), fmt(d["band high"]),
                     fmt(d["frac_epochs_in_band"]), fmt(d["epochs"]),
                     consistency_word(d["mean"], d["band low"], d["band high"])])
    draw_table(ax, ["ANEES", "dof", "mean", "band low", "band high", "epochs in band", "GPS epochs", "verdict"], body,
               [0.28, 0.06, 0.1, 0.1, 0.1, 0.13, 0.11, 0.12], fontsize=7.5,
               title="ANEES (mean NEES over the runs per GPS epoch), time mean against the 95 % χ² band")
    if s["nis"]:
        ax = fig.add_subplot(gs[k])
        k += 1
        body = []
        for sn in mc.sensors:
            d = by[("nis", f"NIS, {nis_phrase(s, sn)}")]
            body.append([_cap(nis_phrase(s, sn)), fmt(d["dim"]), fmt(d["mean"]), fmt(d["band low"]),
                         fmt(d["band high"]), fmt(d["frac_epochs_in_band"]), fmt(d["count"]),
                         consistency_word(d["mean"], d["band low"], d["band high"])])
        draw_table(ax, ["NIS", "dim", "mean", "band low", "band high", "intervals in band", "fixes", "verdict"], body,
                   [0.28, 0.06, 0.1, 0.1, 0.1, 0.13, 0.11, 0.12], fontsize=7.5,
                   title="NIS per sensor, mean over all runs and fixes against its overall 95 % χ² band")
    ax = fig.add_subplot(gs[k])
    k += 1
    body = []
    for key, label, unit in RUN_ROWS:
        if key in s["runs_distribution"]:
            d = by[("runs", label)]
            body.append([label, unit] + [fmt(d[st]) for st in DIST_STATS])
    draw_table(ax, ["per-run figure", "unit", "median", "95th pct.", "mean", "max"], body,
               [0.44, 0.08, 0.12, 0.12, 0.12, 0.12], fontsize=7.5,
               title=f"Distribution over the {s['runs']} runs (mc_runs.csv)")
    if n_out:
        ax = fig.add_subplot(gs[k])
        body = []
        for i, o in enumerate(s["outages"]):
            name = f"Outage {i + 1} ({fmt(o['duration_s'])} s at {fmt(o['start_s'])} s)"
            for what in ("horizontal", "vertical"):
                d = by[("outages", f"{name}: {what} drift")]
                body.append([f"{i + 1}", f"{what} drift (m)", fmt(d["mean"]), fmt(d["rms"]), fmt(d["max"]),
                             fmt(d["filter σ"]), fmt(d["rms / σ"])])
            d = by[("outages", f"{name}: time to reconverge")]
            nr = by[("outages", f"{name}: runs not reconverged")]["count"]
            body.append([f"{i + 1}", f"reconverge time (s): median, p95, max; {nr} runs not reconverged",
                         fmt(d["median"]), fmt(d["p95"]), fmt(d["max"]), "–", "–"])
        draw_table(ax, ["outage", "quantity", "mean", "RMS", "max", "filter σ", "RMS / σ"], body,
                   [0.07, 0.45, 0.09, 0.09, 0.09, 0.1, 0.11], ["c", "l", "r", "r", "r", "r", "r"], fontsize=7.5,
                   title="GPS outage drift at the outage end over the runs, against the filter σ there")
    return fig


# ---------------------------------------------------------------------------------- 3-5 RMS vs sigma
def _rms_page(mc: MonteCarloData, group: str) -> Figure:
    s = mc.summary
    fig = page(f"RMS error vs σ: {group}")
    ep, cov = mc.epochs, mc.covariance
    t, scale, tlabel = _t(mc, ep)
    mp = mc.max_points
    n = mc.n_runs
    pc = s["rms_over_sd"]["per_component"]
    gs = fig.add_gridspec(8, 1, height_ratios=[0.13, 1, 1, 1, 0.13, 1, 1, 1])
    axes = [fig.add_subplot(gs[k]) for k in (1, 2, 3, 5, 6, 7)]
    for i, (c, label, unit, f) in enumerate(GROUPS[group]):
        ax = axes[i]
        rms, sd = ep[f"rms_{c}"].to_numpy() * f, ep[f"sd_{c}"].to_numpy() * f
        plot_line(ax, t, _positive(rms), mp, color=AIDED, lw=1.1, label=f"aided Monte Carlo RMS ({n} runs)")
        plot_line(ax, t, _positive(sd), mp, color=TRUTH, ls="--", lw=1.0, label="filter σ (quadratic mean)")
        series = [rms, sd]
        sub = f"RMS/σ {fmt(pc[c]['mean'])} (time mean)"
        if cov is not None:
            cs = cov[f"aided_sd_{c}"].to_numpy() * f
            plot_line(ax, t, _positive(cs), mp, color=BARO, ls=":", lw=1.8, label="covariance-analysis σ")
            series.append(cs)
            sub += f", covariance σ / filter σ {fmt(s['covariance']['aided_cov_sd_over_filter_sd'][c]['mean'])}"
        shade_outages(ax, mc.outages, scale)
        _finish_log_axis(ax, mc, scale, series, 3, f"{label} ({unit})", tlabel, f"{_cap(label)}, GPS/baro-aided: {sub}")
    for i, (c, label, unit, f) in enumerate(GROUPS[group]):
        ax = axes[3 + i]
        fr = ep[f"free_rms_{c}"].to_numpy() * f
        plot_line(ax, t, _positive(fr), mp, color=FREE, lw=1.1, label=f"free-inertial Monte Carlo RMS ({n} runs)")
        series = [fr]
        sub = ""
        if cov is not None:
            cf = cov[f"free_sd_{c}"].to_numpy() * f
            plot_line(ax, t, _positive(cf), mp, color=TRUTH, ls="--", lw=1.0, label="covariance-analysis free σ")
            series.append(cf)
            fc = s["covariance"]["free_mc_rms_over_cov_sd"][c]
            sub = f": RMS / covariance σ {fmt(fc['final'])} at the end, {fmt(fc['mean'])} time mean"
        _finish_log_axis(ax, mc, scale, series, 4, f"{label} ({unit})", tlabel, f"{_cap(label)}, free-inertial{sub}")
    _legend_axes(fig, gs[0], axes[:3], ncol=4)
    _legend_axes(fig, gs[4], axes[3:], ncol=2)
    return fig


@styled
def mc_position(mc: MonteCarloData) -> Figure:
    return _rms_page(mc, "position")


@styled
def mc_velocity(mc: MonteCarloData) -> Figure:
    return _rms_page(mc, "velocity")


@styled
def mc_attitude(mc: MonteCarloData) -> Figure:
    return _rms_page(mc, "attitude")


# ---------------------------------------------------------------------------------- 6 ratio
@styled
def mc_ratio(mc: MonteCarloData) -> Figure:
    s = mc.summary
    fig = page("RMS error / σ over time")
    ep, cov = mc.epochs, mc.covariance
    t, scale, tlabel = _t(mc, ep)
    lo, hi = mc.band
    n = mc.n_runs
    pc = s["rms_over_sd"]["per_component"]
    gs = fig.add_gridspec(4, 3, height_ratios=[0.22, 1, 1, 1])
    axes = []
    for i, (c, label, unit, _f) in enumerate(COMPONENTS):
        ax = fig.add_subplot(gs[1 + i // 3, i % 3])
        axes.append(ax)
        ax.axhspan(lo, hi, color=GPS, alpha=0.14, lw=0, label=f"95 % band for {n} runs [{fmt(lo)}, {fmt(hi)}]")
        ax.axhline(1.0, color=TRUTH, lw=0.8, ls=":", label="ideal 1")
        r = ep[f"ratio_{c}"].to_numpy()
        plot_line(ax, t, r, mc.max_points, color=AIDED, lw=1.0, label="aided: MC RMS / filter σ")
        vals = [r]
        if cov is not None:
            cf = cov[f"free_sd_{c}"].to_numpy()
            with np.errstate(invalid="ignore", divide="ignore"):
                rf = np.where(cf > 0, ep[f"free_rms_{c}"].to_numpy() / cf, np.nan)
            plot_line(ax, t, rf, mc.max_points, color=FREE, lw=0.8, alpha=0.8,
                      label="free-inertial: MC RMS / covariance free σ")
            vals.append(rf)
        shade_outages(ax, mc.outages, scale)
        _band_ylim(ax, lo, hi, np.concatenate(vals), 0.1)
        _xlim(ax, mc, scale)
        ax.set_xlabel(tlabel)
        ax.set_ylabel("RMS / σ")
        ax.set_title(f"{_cap(label)}\nmean {fmt(pc[c]['mean'])}, {100 * pc[c]['frac_epochs_in_band']:.0f} % in band",
                     loc="left", fontsize=8)
    _legend_axes(fig, gs[0, :], axes, ncol=3)
    return fig


# ---------------------------------------------------------------------------------- 7 ANEES
def _gap_line(ax, t, v, mp, **kw):
    """Plot the finite samples of v, broken where the sampling gap exceeds 3x the median step."""
    ok = np.isfinite(v)
    tg, vg = with_gaps(t[ok], v[ok])
    return plot_line(ax, tg, vg, mp, **kw)


@styled
def mc_anees(mc: MonteCarloData) -> Figure:
    s = mc.summary
    fig = page("Filter consistency: ANEES")
    ep = mc.epochs
    t, scale, tlabel = _t(mc, ep)
    gs = fig.add_gridspec(5, 1, height_ratios=[0.16, 1, 1, 1, 1])
    axes = [fig.add_subplot(gs[k]) for k in range(1, 5)]
    for ax, (p, label) in zip(axes, NEES_PARTS):
        a = s["anees"][p]
        lo, hi = a["bounds95"]
        dof = a["dof"]
        v = ep[f"a{p}"].to_numpy()
        ax.axhspan(lo, hi, color=GPS, alpha=0.13, lw=0, label=f"95 % band of the mean of {mc.n_runs} χ²(dof) values")
        ax.axhline(dof, color=GPS, lw=0.8, ls=":", label="expected: the dof")
        _gap_line(ax, t, v, mc.max_points, color=AIDED, lw=0.8, marker=".", ms=1.5, label="ANEES per GPS epoch")
        if a["mean"] is not None:
            ax.axhline(a["mean"], color=REJECT, lw=0.9, ls="--", label="time mean (summary.json)")
        shade_outages(ax, mc.outages, scale)
        _band_ylim(ax, lo, hi, v, 0.12)
        _xlim(ax, mc, scale)
        ax.set_ylabel(f"ANEES ({dof} dof)")
        ax.set_xlabel(tlabel)
        frac = a["frac_epochs_in_band"]
        ftxt = "n/a" if frac is None else f"{100 * frac:.1f} %"
        ax.set_title(f"ANEES, {label}: time mean {fmt(a['mean'])} in band [{fmt(lo)}, {fmt(hi)}] → "
                     f"{consistency_word(a['mean'], lo, hi)}\n{ftxt} of the {a['epochs']} GPS epochs inside the band",
                     loc="left", fontsize=8)
    _legend_axes(fig, gs[0], axes, ncol=3)
    return fig


# ---------------------------------------------------------------------------------- 8 NIS
@styled
def mc_nis(mc: MonteCarloData) -> Figure:
    s = mc.summary
    fig = page("Filter consistency: NIS per sensor")
    sensors = mc.sensors
    nis = mc.nis
    t, scale, tlabel = _t(mc, nis)
    nrow = max(len(sensors), 3)
    gs = fig.add_gridspec(nrow + 1, 1, height_ratios=[0.16] + [1] * nrow)
    axes = [fig.add_subplot(gs[1 + k]) for k in range(len(sensors))]
    for ax, sn in zip(axes, sensors):
        d = s["nis"][sn]
        dim = d["dim"]
        name = nis_phrase(s, sn)
        m = nis[f"nis_{sn}_mean"].to_numpy()
        lo, hi = nis[f"nis_{sn}_lo"].to_numpy(), nis[f"nis_{sn}_hi"].to_numpy()
        ok = np.isfinite(m)
        tg, mg, log, hig = with_gaps(t[ok], m[ok], lo[ok], hi[ok])
        ax.fill_between(tg, log, hig, color=GPS, alpha=0.14, lw=0, label="95 % band per interval")
        ax.axhline(dim, color=GPS, lw=0.8, ls=":", label="expected: the dimension")
        plot_line(ax, tg, mg, mc.max_points, color=AIDED, lw=0.8,
                  label=f"mean NIS over the runs and the fixes of each {fmt(mc.summary['decimate_s'])} s interval")
        ax.axhline(d["mean"], color=REJECT, lw=0.9, ls="--", label="overall mean (summary.json)")
        shade_outages(ax, mc.outages, scale)
        fin = np.concatenate([m[ok], lo[ok], hi[ok]])
        fin = fin[np.isfinite(fin)]
        ylo, yhi = (float(fin.min()), float(fin.max())) if fin.size else (0.0, 2.0 * dim)
        pad = 0.12 * (yhi - ylo)
        ax.set_ylim(max(0.0, ylo - pad), yhi + 1.5 * pad)
        _xlim(ax, mc, scale)
        ax.set_ylabel(f"NIS ({dim} dof)")
        ax.set_xlabel(tlabel)
        blo, bhi = d["bounds95_overall"]
        ax.set_title(f"NIS, {name} ({dim} dof): overall mean {fmt(d['mean'])} of {d['count']} fixes in band "
                     f"[{fmt(blo)}, {fmt(bhi)}] → {consistency_word(d['mean'], blo, bhi)}\n"
                     f"{100 * d['frac_epochs_in_band']:.1f} % of the intervals inside their band", loc="left", fontsize=8)
    _legend_axes(fig, gs[0], axes, ncol=3)
    return fig


# ---------------------------------------------------------------------------------- 9 distributions
def _bins(x: np.ndarray) -> np.ndarray:
    x = x[np.isfinite(x)]
    if not x.size or float(np.ptp(x)) == 0.0:
        c = float(x[0]) if x.size else 0.0
        return np.array([c - 0.5, c + 0.5]) if c == 0 else np.array([c * 0.95, c * 1.05])
    nb = int(np.clip(np.ceil(2.0 * x.size ** (1 / 3)), 5, 30))  # Rice rule
    return np.linspace(float(x.min()), float(x.max()), nb + 1)


def _headroom(rows: int) -> float:
    """y range over the tallest bar, so that the legend (upper right, three lines) clears the
    bars: the shorter the panels (more rows on the page), the more room it takes."""
    return 1.2 + 0.12 * rows


def _hist(ax, x, color, label):
    x = np.asarray(x, float)
    ax.hist(x[np.isfinite(x)], bins=_bins(x), color=color, alpha=0.55, edgecolor=color, lw=0.6, label=label)
    _int_counts(ax)
    ax.grid(False, axis="x")


def _final_hist(ax, mc: MonteCarloData, key, title, xlabel, color, headroom: float):
    d = mc.summary["runs_distribution"][key]
    unit = xlabel[xlabel.rfind("(") + 1:-1]
    _hist(ax, mc.runs[key].to_numpy(), color, f"{mc.n_runs} runs")
    ax.axvline(d["median"], color=TRUTH, ls="--", lw=1.1, label=f"median {fmt(d['median'])} {unit}")
    ax.axvline(d["p95"], color=REJECT, ls=":", lw=1.5, label=f"95th percentile {fmt(d['p95'])} {unit}")
    x0, x1 = ax.get_xlim()
    ax.set_xlim(x0, x1 + 0.04 * (x1 - x0))
    top = ax.get_ylim()[1]
    ax.set_ylim(0, top * headroom)  # room for the legend above the bars
    ax.set_title(title, loc="left", fontsize=8)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("runs")
    ax.legend(loc="upper right", fontsize=6.5, framealpha=1.0)


def _outage_hists(fig, spec_row, mc: MonteCarloData, j: int, headroom: float):
    o = mc.summary["outages"][j]
    rows = mc.outage_rows[mc.outage_rows["outage"] == j]
    for k, (key, what) in enumerate((("hor", "horizontal"), ("ver", "vertical"))):
        ax = fig.add_subplot(spec_row[k])
        x = rows[f"{key}_drift_m"].to_numpy()
        _hist(ax, x, AIDED if key == "hor" else BARO, f"{len(x)} runs")
        sd, rms = o[f"filter_sd_{key}_drift_m"], o[f"{key}_drift_m"]["rms"]
        ax.axvline(sd, color=TRUTH, ls="--", lw=1.1, label=f"filter σ {fmt(sd)} m (quadratic mean)")
        ax.axvline(rms, color=REJECT, ls=":", lw=1.5, label=f"RMS {fmt(rms)} m")
        ax.set_xlim(0, max(float(np.nanmax(x)) if x.size else 0.0, sd, rms) * 1.1)
        ax.set_ylim(0, ax.get_ylim()[1] * headroom)
        ax.set_title(f"Outage {j + 1} ({fmt(o['duration_s'])} s at {fmt(o['start_s'])} s): {what} drift\n"
                     f"RMS / σ {fmt(o[f'{key}_drift_rms_over_sd'])}", loc="left", fontsize=8)
        ax.set_xlabel(f"{what} drift at the outage end (m)" if key == "hor" else "|down| drift at the outage end (m)")
        ax.set_ylabel("runs")
        ax.legend(loc="upper right", fontsize=6.5, framealpha=1.0)


@styled
def mc_distributions(mc: MonteCarloData) -> Figure:
    fig = page("Distributions over the runs")
    nout = min(len(mc.summary["outages"]), OUTAGES_ON_FIRST_PAGE)
    gs = fig.add_gridspec(2 + max(nout, 1), 2)
    for i, item in enumerate(FINAL_HISTS):
        _final_hist(fig.add_subplot(gs[i // 2, i % 2]), mc, *item, headroom=_headroom(2 + max(nout, 1)))
    for j in range(nout):
        _outage_hists(fig, [gs[2 + j, 0], gs[2 + j, 1]], mc, j, _headroom(2 + max(nout, 1)))
    if not nout:
        ax = fig.add_subplot(gs[2, :])
        ax.set_axis_off()
        ax.text(0.0, 0.8, "No GPS outage in this scenario: no outage drift.", transform=ax.transAxes, fontsize=9)
    return fig


@styled
def mc_outage_drift(mc: MonteCarloData, first: int) -> Figure:
    """Further outages (``first`` ... ``first + OUTAGES_PER_PAGE - 1``), one row each."""
    outs = list(range(first, min(first + OUTAGES_PER_PAGE, len(mc.summary["outages"]))))
    fig = page(f"GPS outage drift over the runs (outages {outs[0] + 1}–{outs[-1] + 1})")
    gs = fig.add_gridspec(OUTAGES_PER_PAGE, 2)
    for r, j in enumerate(outs):
        _outage_hists(fig, [gs[r, 0], gs[r, 1]], mc, j, _headroom(OUTAGES_PER_PAGE))
    return fig


# ---------------------------------------------------------------------------------- registry
MC_PAGES: tuple[Page, ...] = (
    Page("irsfusion Monte Carlo report", mc_cover),
    Page("Monte Carlo summary", mc_summary_page),
    Page("RMS error vs σ: position", mc_position),
    Page("RMS error vs σ: velocity", mc_velocity),
    Page("RMS error vs σ: attitude", mc_attitude),
    Page("RMS error / σ over time", mc_ratio),
    Page("Filter consistency: ANEES", mc_anees),
    Page("Filter consistency: NIS per sensor", mc_nis, lambda mc: bool(mc.summary["nis"])),
    Page("Distributions over the runs", mc_distributions),
)
# a campaign run with --smooth: the smoother's pages after those of the forward filter
SMOOTHER_PAGES: tuple[Page, ...] = (
    Page("RTS smoother: RMS error / σ over time", mc_smoothed_ratio),
    Page("RTS smoother: ANEES and outage errors", mc_smoothed_anees),
)


def montecarlo_pages_for(mc: MonteCarloData) -> list[Page]:
    """The pages of a campaign: :data:`MC_PAGES` (then :data:`SMOOTHER_PAGES` with --smooth) and one
    page per further five outages."""
    pages = [p for p in MC_PAGES if p.when(mc)] + (list(SMOOTHER_PAGES) if mc.smoothed_epochs is not None else [])
    n = len(mc.summary["outages"])
    for first in range(OUTAGES_ON_FIRST_PAGE, n, OUTAGES_PER_PAGE):
        last = min(first + OUTAGES_PER_PAGE, n)
        pages.append(Page(f"GPS outage drift over the runs (outages {first + 1}–{last})",
                          functools.partial(mc_outage_drift, first=first)))
    return pages


# ---------------------------------------------------------------------------------- build
def montecarlo_metadata(mc: MonteCarloData) -> dict:
    """Fixed PDF metadata (no dates), as :func:`~irsfusion.report.pdf.pdf_metadata`."""
    s = mc.summary
    meta = pdf_metadata(mc)
    meta["Title"] = f"irsfusion Monte Carlo report: {s['scenario']}"
    meta["Subject"] = f"{s['runs']} runs, seeds {s['seeds'][0]}-{s['seeds'][1]}, {s['error_model']} error model"
    return meta


def build_montecarlo_figures(mc: MonteCarloData) -> list:
    """All page figures of a campaign, in order, each with its footer."""
    s = mc.summary
    selected = montecarlo_pages_for(mc)
    created = f"  ·  {s['created']}" if s.get("created") else ""
    figs = []
    with style():
        for i, p in enumerate(selected, 1):
            fig = p.build(mc)
            footer(fig, f"irsfusion {s['version']}  ·  Monte Carlo {s['scenario']}  ·  {s['runs']} runs, seeds "
                        f"{s['seeds'][0]}–{s['seeds'][1]}  ·  {s['error_model']} model{created}"
                        f"  ·  page {i} / {len(selected)}")
            figs.append(fig)
    return figs


def build_montecarlo_report(run_dir, pdf_path, *, max_points: int = 5000) -> list[Path]:
    """Build the PDF report of an ``irsfusion montecarlo`` output directory.

    Writes ``pdf_path`` and, beside it, ``<stem>_montecarlo.csv`` (the summary table, full
    precision, columns :data:`CSV_COLUMNS`). Returns the paths written (PDF first). Raises
    ``FileNotFoundError`` or :class:`~irsfusion.report.ReportError` naming the file when the
    directory lacks something the report needs; nothing is written in that case."""
    mc = load_montecarlo(run_dir, max_points=max_points)
    pdf_path = write_pdf(pdf_path, build_montecarlo_figures(mc), montecarlo_metadata(mc))
    return [pdf_path, write_montecarlo_table(mc.summary, pdf_path)]

