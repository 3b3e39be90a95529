"""Filter-health pages of the compare/run report (NEES; NIS and acceptance; innovation
sequences) and the GPS-outage page."""

from __future__ import annotations

import math
import sys

import numpy as np
from matplotlib.figure import Figure
from ..catalog import MEASUREMENTS
from ..columns import SENSOR_COMPONENTS
from ..chisquare import chi2_mean_band
from . import tables
from .data import RunData, decimate_index
from .layout import time_of, with_gaps
from .style import (AIDED, BARO, GPS, OUTAGE, REJECT, SMOOTHED, draw_table, legend_above, page, plain_log, plot_band, plot_line,
                    shade_outages, styled, symmetric_limit, time_scale)

# innovations.csv sensor -> (title, unit, component names), from the package's measurements
SENSORS = {m.name: (m.title, m.unit, m.components) for m in MEASUREMENTS.values()}


def run_sensors(run: RunData) -> dict:
    """innovations.csv sensor -> (title, unit, component names) of a run: the package's
    measurements, then the registry's user sensors of the current scope
    (registry.measurement_infos, a report built inside ``registry.extended``) and those the
    run's summary.json recorded (``aided.measurement_info``: a user sensor's ``Sensor.infos``,
    written by evaluation.user_infos), so that a report made later from the directory titles
    them as the package's own.

    A scope can only be open once ``registry`` has been imported (``registry.extended`` is its
    function), so when it has not been, the package's catalog is the answer and the import is
    skipped: importing it runs ``irsfusion.measurements``, whose GPS model imports filterpy and
    with it scipy.stats (about 1 s of CPU of a report's start, issue 26)."""
    reg = sys.modules.get(__name__.split(".")[0] + ".measurements.registry")
    infos = MEASUREMENTS if reg is None else reg.measurement_infos()
    out = {m.name: (m.title, m.unit, tuple(m.components)) for m in infos.values()}
    for name, m in ((run.summary.get("aided") or {}).get("measurement_info") or {}).items():
        out.setdefault(name, (m["title"], m["unit"], tuple(m["components"])))
    return out


def _band(dof: int) -> tuple[float, float]:
    """The two-sided 95 % chi-square(dof) band of one epoch's NEES or NIS (Bar-Shalom, Li &
    Kirubarajan 2001, Sec. 5.4.2): chi2.ppf(q, dof) through evaluation.chi2_mean_band with m = 1,
    scipy.stats' own formula without its import (about 1 s of the report's start)."""
    return chi2_mean_band(dof, 1)


def _log_limits(ax, v, lo, hi):
    v = v[np.isfinite(v) & (v > 0)]
    vmin = min(float(np.min(v)) if v.size else lo, lo)
    vmax = max(float(np.max(v)) if v.size else hi, hi)
    ax.set_ylim(vmin / 1.6, vmax * 1.6)


@styled
def health_nees(run: RunData) -> Figure:
    fig = page("Filter health: NEES")
    h = run.health
    t, scale, tlabel = time_of(run, h)
    axes = fig.subplots(4, 1)
    a = run.summary["aided"]
    for ax, (col, dof, label) in zip(axes, (("nees", int(a["nees_dof"]), "all 9 navigation error states"),
                                            ("nees_pos", 3, "position (3 states)"),
                                            ("nees_vel", 3, "velocity (3 states)"),
                                            ("nees_att", 3, "attitude (3 states)"))):
        v = h[col].to_numpy()
        lo, hi = _band(dof)
        inside = float(np.mean((v >= lo) & (v <= hi))) * 100 if v.size else float("nan")
        tg, vg = with_gaps(t, np.clip(v, 1e-6, None))
        idx = decimate_index(tg.size, vg, max_points=run.max_points)
        ax.plot(tg[idx], vg[idx], "-", color=AIDED, lw=0.6, marker=".", ms=1.5, label="NEES per GPS epoch")
        ax.axhspan(lo, hi, color=GPS, alpha=0.12, lw=0, label=f"χ²({dof}) 95 % band [{lo:.3g}, {hi:.3g}]")
        ax.axhline(dof, color=GPS, lw=0.8, ls=":", label=f"expected mean {dof}")
        mean = float(np.nanmean(v)) if v.size else float("nan")
        ax.axhline(mean, color=REJECT, lw=0.9, ls="--", label=f"mean {mean:.3g}")
        shade_outages(ax, run.outages, scale)
        ax.set_yscale("log")
        plain_log(ax)
        _log_limits(ax, v, lo, hi)
        ax.set_xlim(run.truth["t_s"].iloc[0] / scale, run.truth["t_s"].iloc[-1] / scale)
        ax.set_ylabel(f"NEES ({dof} dof)")
        ax.set_xlabel(tlabel)
        sub = f"{inside:.1f} % of the epochs inside the band"
        if col == "nees":  # no verdict from one run's mean: its epochs are correlated (tables.consistency)
            sub += (f"; mean {tables.fmt(a['nees_mean'])}\n(epochs correlated: a Monte Carlo campaign tests "
                    "consistency)")
        ax.set_title(f"NEES, {label}: {sub}", loc="left", fontsize=8)
        legend_above(ax, ncol=2)
    return fig


def _sensors_present(run: RunData) -> list[str]:
    present = set(run.innovations["sensor"].unique())
    known = run_sensors(run)
    return [s for s in known if s in present] + sorted(present - set(known))


@styled
def health_nis(run: RunData) -> Figure:
    fig = page("Filter health: NIS and measurement acceptance")
    inn = run.innovations
    sensors = _sensors_present(run)
    known = run_sensors(run)
    gs = fig.add_gridspec(len(sensors) + 1, 1, height_ratios=[1] * len(sensors) + [0.9])
    scale, tlabel = time_scale(run.duration_s)
    t_end = (run.truth["t_s"].iloc[0] / scale, run.truth["t_s"].iloc[-1] / scale)
    for i, sname in enumerate(sensors):
        ax = fig.add_subplot(gs[i])
        d = inn[inn["sensor"] == sname]
        title, unit, comps = known.get(sname, (sname, "", ()))
        dof = int(d["dim"].iloc[0])
        t = d["t_s"].to_numpy() / scale
        nis = np.clip(d["nis"].to_numpy(), 1e-6, None)
        acc = d["accepted"].to_numpy() > 0.5
        lo, hi = _band(dof)
        inside = float(np.mean((nis >= lo) & (nis <= hi))) * 100
        for mask, kw in ((acc, dict(ls="none", marker=".", ms=1.8, color=AIDED, label=f"accepted ({acc.sum()})")),
                         (~acc, dict(ls="none", marker="x", ms=4, mew=0.9, color=REJECT,
                                     label=f"rejected ({(~acc).sum()})"))):
            if mask.any():
                idx = decimate_index(int(mask.sum()), nis[mask], max_points=run.max_points)
                ax.plot(t[mask][idx], nis[mask][idx], **kw)
        ax.axhspan(lo, hi, color=GPS, alpha=0.12, lw=0, label=f"χ²({dof}) 95 % band [{lo:.3g}, {hi:.3g}]")
        ax.axhline(dof, color=GPS, lw=0.8, ls=":", label=f"expected mean {dof}")
        shade_outages(ax, run.outages, scale)
        for r in run.summary["aided"].get("reset_list") or []:  # the gate-health resets (resets.csv)
            if r["sensor"] == sname:
                ax.axvline(r["t_s"] / scale, color=REJECT, lw=0.8, ls="--")
        ax.set_yscale("log")
        plain_log(ax)
        _log_limits(ax, nis, lo, hi)
        ax.set_xlim(*t_end)
        ax.set_ylabel(f"NIS ({dof} dof)")
        ax.set_xlabel(tlabel)
        ax.set_title(f"NIS, {title}\nmean {np.mean(d['nis']):.3g}, {inside:.1f} % inside the band", loc="left",
                     fontsize=8)
        legend_above(ax, ncol=3)
    ax = fig.add_subplot(gs[-1])
    x = np.arange(len(sensors))
    accn = [int((inn[inn["sensor"] == s]["accepted"] > 0.5).sum()) for s in sensors]
    rejn = [int((inn[inn["sensor"] == s]["accepted"] <= 0.5).sum()) for s in sensors]
    for off, vals, col, lab in ((-0.19, accn, AIDED, "accepted"), (0.19, rejn, REJECT, "rejected")):
        bars = ax.bar(x + off, [v if v > 0 else np.nan for v in vals], 0.38, color=col, label=lab)
        for b, v in zip(bars, vals):
            ax.annotate(str(v), (b.get_x() + b.get_width() / 2, max(v, 0.6)), xytext=(0, 2),
                        textcoords="offset points", ha="center", va="bottom", fontsize=7)
    ax.set_yscale("log")
    plain_log(ax)
    ax.set_ylim(0.5, max(accn + rejn + [1]) * 8)
    ax.set_xticks(x, [known.get(s, (s,))[0] for s in sensors])
    ax.set_xlabel("sensor")
    ax.set_ylabel("measurement epochs")
    a = run.summary["aided"]
    ax.set_title(f"Accepted vs rejected (innovations.csv)\nsummary.json: GPS {a['gps_accepted']} accepted, "
                 f"{a['gps_rejected']} rejected; baro {a['baro_accepted']} accepted, {a['baro_rejected']} rejected"
                 + _resets_text(a), loc="left", fontsize=8)
    legend_above(ax, ncol=2)
    ax.grid(False, axis="x")
    return fig


def _resets_text(a) -> str:
    """The resets of the gate-health recovery (dashed lines above), only when there were any."""
    n = a.get("resets") or 0
    if not n:
        return ""
    by = ", ".join(f"{k} {v}" for k, v in (a.get("resets_by_sensor") or {}).items())
    first = a["reset_list"][0]
    return f"\n{n} reset{'s' if n > 1 else ''} to the measurement ({by}; first at t = {first['t_s']:.6g} s: {first['states']})"


@styled
def health_innovations(run: RunData) -> Figure:
    fig = page("Filter health: innovation sequences")
    inn = run.innovations
    sensors = _sensors_present(run)
    known = run_sensors(run)
    rows = []
    for s in sensors:
        _, _, comps = known.get(s, (s, "", ("y0",)))
        dim = int(inn.loc[inn["sensor"] == s, "dim"].iloc[0])
        rows += [(s, j, comps[j] if j < len(comps) else f"y{j}") for j in range(min(dim, 3))]
    axes = fig.subplots(len(rows), 1, squeeze=False)[:, 0]
    scale, tlabel = time_scale(run.duration_s)
    for ax, (s, j, comp) in zip(axes, rows):
        d = inn[inn["sensor"] == s]
        title, unit, _ = known.get(s, (s, "", ()))
        t = d["t_s"].to_numpy() / scale
        # a sensor outside the registry (a user measurement): innov_<sensor>_<i> (outputs.innovation_frame)
        col = SENSOR_COMPONENTS[s][j] if s in SENSOR_COMPONENTS else f"{s}_{j}"
        y, sd3 = d[f"innov_{col}"].to_numpy(), 3 * d[f"sd_innov_{col}"].to_numpy()
        acc = d["accepted"].to_numpy() > 0.5
        tg, yg, sg = with_gaps(t, np.where(acc, y, np.nan), sd3)
        plot_band(ax, tg, np.zeros_like(sg), sg, run.max_points, color=AIDED, alpha=0.2, label="±3 sd (S)")
        plot_line(ax, tg, yg, run.max_points, color=AIDED, lw=0.6, label="innovation (accepted)")
        ya = np.abs(y[acc] if acc.any() else y)
        # robust frame: the steady state stays readable; the few peaks right after outages may exceed it
        lim = 1.5 * max(float(np.nanpercentile(ya, 99)), float(np.nanpercentile(sd3, 90)))
        peak = float(np.nanmax(ya)) if ya.size else 0.0
        if (~acc).any():
            off = np.abs(y[~acc]) > lim
            ax.plot(t[~acc], np.clip(y[~acc], -0.96 * lim, 0.96 * lim), "x", color=REJECT, ms=4, mew=0.9,
                    label=f"rejected ({(~acc).sum()}{', clipped to the frame' if off.any() else ''})")
        shade_outages(ax, run.outages, scale)
        ax.set_ylim(-lim, lim)
        ax.set_xlim(run.truth["t_s"].iloc[0] / scale, run.truth["t_s"].iloc[-1] / scale)
        ax.set_ylabel(f"{comp} ({unit})")
        ax.set_xlabel(tlabel)
        inside = float(np.mean(np.abs(y[acc]) <= sd3[acc])) * 100 if acc.any() else float("nan")
        clip = f"; peak |y| {tables.fmt(peak)} {unit} beyond the frame" if peak > lim else ""
        ax.set_title(f"{title} innovation, {comp}\n{inside:.1f} % of accepted within ±3 sd{clip}", loc="left",
                     fontsize=8)
        legend_above(ax, ncol=2)
    return fig


# ---------------------------------------------------------------------------------- 7 outages
MAX_ZOOMS = 8


@styled
def outages_page(run: RunData) -> Figure:
    fig = page("GPS outages")
    rows = tables.outage_rows(run.summary)
    nrow = max(len(rows), 1)
    zoom = sorted(rows, key=lambda r: -r["duration_s"])[:MAX_ZOOMS]
    zoom.sort(key=lambda r: r["start_s"])
    ncol = min(len(zoom), 4)
    nz = math.ceil(len(zoom) / 4) if zoom else 0
    gs = fig.add_gridspec(3 + nz, 1, height_ratios=[min(0.45 + 0.16 * nrow, 3.2), 1.7, 1.7] + [1.6] * nz)
    ax = fig.add_subplot(gs[0])
    body = [[str(r["outage"]), tables.fmt(r["start_s"]), tables.fmt(r["duration_s"]), tables.fmt(r["end_s"]),
             tables.fmt(r["hor_err_end_m"]), tables.fmt(r["ver_err_end_m"]),
             "not reconverged" if r["reconverge_s"] is None else tables.fmt(r["reconverge_s"])] for r in rows]
    if not body:
        body = [["–", "no GPS outage in this scenario", "", "", "", "", ""]]
    smo = run.summary.get("smoothed_outage_stats")
    if smo is not None and len(smo) == len(rows) and rows:  # --smooth: forward and smoothed error at the end
        body = [b[:5] + [tables.fmt(o["hor_err_end_m"])] + b[5:6] + [tables.fmt(o["ver_err_end_m"])] + b[6:]
                for b, o in zip(body, smo)]
        draw_table(ax, ["outage", "start (s)", "duration (s)", "end (s)", "hor. error\nforward (m)",
                        "hor. error\nsmoothed (m)", "ver. error\nforward (m)", "ver. error\nsmoothed (m)",
                        "time to\nreconverge (s)"], body,
                   [0.08, 0.1, 0.11, 0.1, 0.12, 0.13, 0.12, 0.13, 0.11], ["c"] + ["r"] * 8, fontsize=8,
                   title="Forward (aided) and RTS-smoothed solution at the end of each GPS outage (summary.json)",
                   header_lines=2)
    else:
        draw_table(ax, ["outage", "start (s)", "duration (s)", "end (s)", "horizontal error\nat end (m)",
                        "vertical error\nat end (m)", "time to\nreconverge (s)"], body,
                   [0.1, 0.13, 0.14, 0.13, 0.17, 0.17, 0.16], ["c", "r", "r", "r", "r", "r", "r"], fontsize=8,
                   title="Aided solution at the end of each GPS outage (summary.json)", header_lines=2)
    ad = run.aided
    t, scale, tlabel = time_of(run, ad)
    ts = ad["t_s"].to_numpy()
    hor = np.hypot(ad["err_north_m"], ad["err_east_m"]).to_numpy()
    sdh = np.hypot(ad["sd_north_m"], ad["sd_east_m"]).to_numpy()
    ver = np.abs(ad["err_down_m"].to_numpy())
    sdv = ad["sd_down_m"].to_numpy()
    for k, (err, sd, key, what) in enumerate(((hor, sdh, "hor_err_end_m", "horizontal"),
                                              (ver, sdv, "ver_err_end_m", "vertical"))):
        ax = fig.add_subplot(gs[1 + k])
        plot_band(ax, t, 1.5 * sd, 1.5 * sd, run.max_points, color=AIDED, alpha=0.18,
                  label="0 to 3σ" + (" (√(σN²+σE²))" if what == "horizontal" else " (σD)"))
        plot_line(ax, t, err, run.max_points, color=AIDED, label=f"{what} error, aided")
        if rows:
            ax.plot([r["end_s"] / scale for r in rows], [r[key] for r in rows], "D", color=OUTAGE, mec="k",
                    mew=0.5, ms=5, label="value at outage end", zorder=5)
            rec = [(r["end_s"] + r["reconverge_s"]) / scale for r in rows if r["reconverge_s"] is not None]
            for i, x in enumerate(rec):
                ax.axvline(x, color=GPS, ls="--", lw=0.8, label="reconverged" if i == 0 else None)
        shade_outages(ax, run.outages, scale)
        ax.set_xlim(t[0], t[-1])
        ax.set_ylim(0, symmetric_limit(err, 3 * sd))
        ax.set_xlabel(tlabel)
        ax.set_ylabel(f"{what} error (m)")
        ax.set_title(f"Aided {what} position error{' magnitude |down|' if what == 'vertical' else ''}", loc="left")
        legend_above(ax, ncol=3)
    # one zoom per outage (the longest MAX_ZOOMS), time from the outage start
    if zoom:
        sub = gs[3:].subgridspec(nz, ncol)
        for i, r in enumerate(zoom):
            ax = fig.add_subplot(sub[i // ncol, i % ncol])
            a, d = r["start_s"], r["duration_s"]
            after = max(0.5 * d, 2 * (r["reconverge_s"] or 0.0), 10.0)
            sel = (ts >= a - 0.3 * d) & (ts <= a + d + after)
            x = ts[sel] - a
            plot_band(ax, x, 1.5 * sdh[sel], 1.5 * sdh[sel], run.max_points, color=AIDED, alpha=0.18, label="3σ hor.")
            plot_line(ax, x, hor[sel], run.max_points, color=AIDED, label="horizontal")
            plot_line(ax, x, ver[sel], run.max_points, color=BARO, lw=0.8, label="|down|")
            ax.axvspan(0, d, color=OUTAGE, alpha=0.18, lw=0, zorder=0.5)  # under the band
            if r["reconverge_s"] is not None:
                ax.axvline(d + r["reconverge_s"], color=GPS, ls="--", lw=0.8)
            ax.set_xlim(x[0], x[-1]) if x.size else None
            ax.set_ylim(0, symmetric_limit(np.concatenate([hor[sel], ver[sel]]), 3 * sdh[sel]))
            ax.set_title(f"Outage {r['outage']}: {tables.fmt(d)} s at {tables.fmt(a)} s", loc="left", fontsize=8)
            ax.set_xlabel("time from outage start (s)")
            ax.set_ylabel("error (m)")
            ax.legend(loc="upper left", fontsize=6.2, handlelength=1.2, borderaxespad=0.3, labelspacing=0.25)
    return fig


# ---------------------------------------------------------------------------------- 7b outage zooms
MAX_ZOOM_PAGES = 6  # one page per outage, the longest ones (a periodic-outage run stays a short report)
ZOOM_ROWS = (("err_north_m", "sd_north_m", "north", "m"), ("err_east_m", "sd_east_m", "east", "m"),
             ("err_down_m", "sd_down_m", "down", "m"), ("err_yaw_deg", "sd_yaw_deg", "yaw", "deg"))


def zoom_outages(run: RunData) -> list[dict]:
    """The outage rows (tables.outage_rows) that get a zoom page: the MAX_ZOOM_PAGES longest, in time order."""
    rows = tables.outage_rows(run.summary)
    zoom = sorted(rows, key=lambda r: -r["duration_s"])[:MAX_ZOOM_PAGES]
    return sorted(zoom, key=lambda r: r["start_s"])


def zoom_window(r: dict) -> tuple[float, float]:
    """(first, last) time of an outage's zoom: 30 % of its duration before it, after it half its
    duration, twice its reconvergence time or 10 s, whichever is longest."""
    a, d = float(r["start_s"]), float(r["duration_s"])
    return a - 0.3 * d, a + d + max(0.5 * d, 2 * float(r["reconverge_s"] or 0.0), 10.0)


@styled
def outage_zoom(run: RunData, outage: int) -> Figure:
    """One GPS outage in close-up: north, east, down position and yaw errors with the filter's
    ±3σ band (drawn over the outage shading), the smoothed solution when the run has one."""
    r = next(x for x in tables.outage_rows(run.summary) if x["outage"] == outage)
    a, d = float(r["start_s"]), float(r["duration_s"])
    fig = page(f"GPS outage {outage} (close-up): {tables.fmt(d)} s from {tables.fmt(a)} s")
    t0, t1 = zoom_window(r)
    axes = fig.subplots(len(ZOOM_ROWS), 1)
    sources = [("aided", run.aided, AIDED)] + ([("smoothed", run.smoothed, SMOOTHED)] if run.smoothed is not None else [])
    for ax, (ecol, scol, what, unit) in zip(axes, ZOOM_ROWS):
        ax.axvspan(0, d, color=OUTAGE, alpha=0.18, lw=0, zorder=0.5, label="GPS outage")  # under the bands
        lim = []
        for name, df, col in sources:
            ts = df["t_s"].to_numpy()
            # the rows with an error (a recorded log's truth may be sparser than the output rows)
            sel = (ts >= t0) & (ts <= t1) & np.isfinite(df[ecol].to_numpy())
            x = ts[sel] - a
            e, sd = df[ecol].to_numpy()[sel], df[scol].to_numpy()[sel]
            plot_band(ax, x, np.zeros_like(sd), 3 * sd, run.max_points, color=col, alpha=0.22 if name == "aided" else 0.15,
                      label=f"±3σ {name}", zorder=1)
            plot_line(ax, x, e, run.max_points, color=col, lw=0.9, label=f"{what} error, {name}", zorder=2)
            lim += [e, 3 * sd]
        if r["reconverge_s"] is not None:
            ax.axvline(d + float(r["reconverge_s"]), color=GPS, ls="--", lw=0.8, label="reconverged")
        both = np.concatenate(lim) if lim else np.zeros(1)
        top = symmetric_limit(both[np.isfinite(both)] if np.isfinite(both).any() else np.zeros(1))
        ax.set_ylim(-top, top)
        ax.set_xlim(t0 - a, t1 - a)
        ax.set_ylabel(f"{what} error ({unit})")
        ax.set_title(f"{what.capitalize()} error and ±3σ", loc="left", fontsize=8)
        ax.set_xlabel("time from the outage start (s)")
        ax.grid(True, alpha=0.3)
        legend_above(ax, ncol=4)
    return fig


# ---------------------------------------------------------------------------------- 8 thesis
