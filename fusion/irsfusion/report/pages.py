"""The report pages. Each page function takes a :class:`~irsfusion.report.data.RunData` and returns
one ``matplotlib.figure.Figure`` (A4 portrait, no pyplot); :data:`PAGES` lists them in order."""

from __future__ import annotations

import math
import textwrap
from dataclasses import dataclass
from typing import Callable

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.legend_handler import HandlerTuple
from matplotlib.patches import FancyBboxPatch
from scipy.stats import chi2

from .. import earth
from ..columns import INNOVATION_COMPONENTS
from . import tables
from .data import (ACCEL_BIAS, ACCEL_BIAS_SD, ACCEL_BIAS_TRUE, AXES, BARO_BIAS, GYRO_BIAS, GYRO_BIAS_SD,
                   GYRO_BIAS_TRUE, RunData, decimate_index)
from .style import (A4_PORTRAIT, AIDED, BARO, FREE, GPS, OUTAGE, REJECT, RUN_LABEL, TRUTH, draw_table,
                    legend_above, page, plain_log, plot_band, plot_line, range_limits, shade_outages,
                    span_limits, styled, symmetric_limit, time_scale)

# (error column, sd column, label, unit) per error group
ERROR_GROUPS = {
    "position": (("err_north_m", "sd_north_m", "north", "m"), ("err_east_m", "sd_east_m", "east", "m"),
                 ("err_down_m", "sd_down_m", "down", "m")),
    "velocity": (("err_vn_mps", "sd_vn_mps", "north velocity", "m/s"), ("err_ve_mps", "sd_ve_mps", "east velocity", "m/s"),
                 ("err_vd_mps", "sd_vd_mps", "down velocity", "m/s")),
    "attitude": (("err_roll_deg", "sd_roll_deg", "roll", "deg"), ("err_pitch_deg", "sd_pitch_deg", "pitch", "deg"),
                 ("err_yaw_deg", "sd_yaw_deg", "yaw", "deg")),
}
# components key of summary.json per error column (for the RMS in the legends)
COMPONENT_OF = {
    "err_north_m": "north_m", "err_east_m": "east_m", "err_down_m": "down_m",
    "err_vn_mps": "vn_mps", "err_ve_mps": "ve_mps", "err_vd_mps": "vd_mps",
    "err_roll_deg": "roll_deg", "err_pitch_deg": "pitch_deg", "err_yaw_deg": "yaw_deg",
}
SENSORS = {  # innovations.csv sensor -> (title, unit, component names)
    "gps_pos": ("GPS position", "m", ("north", "east", "down")),
    "gps_vel": ("GPS velocity", "m/s", ("north", "east", "down")),
    "baro": ("Baro altitude", "m", ("altitude",)),
}
ERROR_MODEL_TEXT = {
    "psi": "psi-angle error model (attitude error against the computed navigation frame)",
    "phi": "phi-angle error model (attitude error against the true navigation frame)",
}


def _t(run: RunData, df):
    scale, label = time_scale(run.duration_s)
    return df["t_s"].to_numpy() / scale, scale, label


def _with_gaps(t: np.ndarray, *ys: np.ndarray):
    """Insert NaN where the sampling gap exceeds 3x the median step (outages are not bridged)."""
    if t.size < 3:
        return (t,) + ys
    dt = np.diff(t)
    cut = np.nonzero(dt > 3 * np.median(dt))[0] + 1
    if cut.size == 0:
        return (t,) + ys
    return tuple(np.insert(np.asarray(a, float), cut, np.nan) for a in (t,) + ys)


# ---------------------------------------------------------------------------------- 1 cover
def _line_h(fontsize: float, spacing: float = 1.45) -> float:
    return fontsize * spacing / 72.0 / A4_PORTRAIT[1]


def wrap_lines(text: str, width: int) -> list[str]:
    """Split text into lines of at most `width` characters at spaces only: a command option
    (`--error-model`) or a path is never cut, so it can be copied from the PDF as printed."""
    return textwrap.wrap(text, width, break_on_hyphens=False, break_long_words=False) or [""]


def _wrapped(fig, x, y, text, width, fontsize, **kw) -> float:
    """Draw wrapped text with its top at y; return the y just below it (measured, not guessed)."""
    lines = wrap_lines(text, width)
    txt = fig.text(x, y, "\n".join(lines), ha="left", va="top", fontsize=fontsize, linespacing=1.3, **kw)
    bbox = txt.get_window_extent(renderer=fig.canvas.get_renderer())
    return y - bbox.height / fig.bbox.height - 0.006


def cover_header(title: str, scenario: str, description: str):
    """A cover page with its title, scenario and description stacked from the top; returns
    (fig, x0, y) with y just below the description."""
    fig = Figure(figsize=A4_PORTRAIT)
    FigureCanvasAgg(fig)  # a renderer to measure the text blocks while stacking them
    fig.irs_title = title
    x0, y = 0.07, 0.955
    y = _wrapped(fig, x0, y, title, 200, 20, fontweight="bold") - 0.004
    y = _wrapped(fig, x0, y, f"Scenario: {scenario}", 120, 13) - 0.002
    if description:
        y = _wrapped(fig, x0, y, str(description), 105, 9, color="0.2")
    return fig, x0, y


def outages_text(outs) -> str:
    """'2: 1420–1570 s (150 s); ...' or 'none'."""
    if not outs:
        return "none"
    return f"{len(outs)}: " + "; ".join(f"{tables.fmt(a)}–{tables.fmt(b)} s ({tables.fmt(b - a)} s)" for a, b in outs)


@styled
def cover(run: RunData) -> Figure:
    s = run.summary
    fig, x0, y = cover_header("irsfusion error report", s["scenario"], s["description"])
    y -= 0.004
    otxt = outages_text(run.outages)
    meta = [("seed", "none (recorded log)" if s["seed"] is None else str(s["seed"])), ("software", f"irsfusion {s['version']}"), ("created", str(s["created"])),
            ("error model", ERROR_MODEL_TEXT.get(s["error_model"], str(s["error_model"]))),
            ("duration", f"{tables.fmt(s['free']['duration_s'])} s"), ("GPS outages", otxt)]
    gin = (s.get("input") or {}).get("gps") or {}
    if "sd_source" in gin:  # a recorded-log run: say where the filter took the fixes' noise from
        meta.append(("GPS fix noise", "each fix's own sd_north_m / sd_east_m / sd_down_m from the log"
                     if gin["sd_source"] == "log" else "the GPS spec's sigmas (the log's sd columns ignored)"
                     if gin.get("sd_columns") else "the GPS spec's sigmas (the log has no sd columns)"))
    for k, v in meta:
        _wrapped(fig, x0, y, k, 30, 8.5, fontweight="bold")
        y = _wrapped(fig, x0 + 0.13, y, v, 92, 8.5) + 0.001
    # verdict
    y = _wrapped(fig, x0, y - 0.014, "Verdict", 30, 11, fontweight="bold") - 0.008
    y_top = y
    y = _wrapped(fig, x0 + 0.012, y, tables.verdict(s), 100, 9.5)
    fig.patches.append(FancyBboxPatch(
        (x0 - 0.002, y + 0.001), 0.864, y_top - y + 0.002, boxstyle="round,pad=0.008", transform=fig.transFigure,
        facecolor="#eef3fa", edgecolor="#9db4d6", lw=0.8, zorder=-1))
    # sensor specifications
    specs = {k: (v or {}) for k, v in s["specs"].items()}  # a run without baro (or GPS) has None
    y = _wrapped(fig, x0, y - 0.022, "Sensor specifications (datasheet units, non-zero fields)", 100, 11,
                 fontweight="bold") - 0.004
    imu_rows = tables.spec_rows(specs["imu"], specs["filter_imu"])
    gps_rows = tables.spec_rows(specs["gps"]) if specs.get("gps") else [["no GPS in this run", "", ""]]
    baro_rows = tables.spec_rows(specs["baro"]) if specs.get("baro") else [["no baro in this run", "", ""]]
    src = [f"{k.replace('_', ' ')}: {specs[k].get('source', '')}" for k in ("imu", "filter_imu", "gps", "baro")
           if specs.get(k, {}).get("source")]
    # shrink the tables when a long spec would push them off the page
    nrows = len(imu_rows) + max(len(gps_rows), len(baro_rows)) + 2
    avail = y - 0.03 - 0.036 - 0.02 * len(src) - 0.018
    rh = min(_line_h(7.2, 1.55), avail / nrows)
    fs = min(7.2, rh * 72 * A4_PORTRAIT[1] / 1.55)
    names = [specs["imu"].get("name", ""), specs["filter_imu"].get("name", "")]
    h = rh * (len(imu_rows) + 1)
    ax = fig.add_axes((x0, y - h, 0.86, h))
    draw_table(ax, ["IMU field", "unit", f"simulated IMU ({names[0]})", f"filter model ({names[1]})"],
               imu_rows, [0.36, 0.14, 0.25, 0.25], ["l", "l", "r", "r"], fontsize=fs)
    y -= h + 0.018
    h = rh * (max(len(gps_rows), len(baro_rows)) + 1)
    for i, (lab, rows, sp) in enumerate((("GPS", gps_rows, specs.get("gps", {})), ("baro", baro_rows, specs.get("baro", {})))):
        hh = rh * (len(rows) + 1)
        ax = fig.add_axes((x0 + i * 0.45, y - hh, 0.41, hh))
        draw_table(ax, [f"{lab} field ({sp['name']})" if sp.get("name") else f"{lab} field", "unit", "value"], rows,
                   [0.55, 0.2, 0.25],
                   ["l", "l", "r"], fontsize=fs)
    y -= h + 0.016
    if src:
        y = _wrapped(fig, x0, y, "Sources", 30, 7.5, fontweight="bold")
        for line in src:
            y = _wrapped(fig, x0, y, line, 150, 6.5, color="0.3") + 0.003
    return fig


# ---------------------------------------------------------------------------------- 2 summary
@styled
def summary_page(run: RunData) -> Figure:
    s = run.summary
    fig = page("Summary: free-inertial vs GPS/baro-aided")
    gs = fig.add_gridspec(3, 3, height_ratios=[15.5, 11, 9])
    rows = tables.summary_rows(s)
    by = {}
    for r in rows:
        by.setdefault(r["quantity"], {})[r["statistic"]] = r
    main = []
    for q, d in by.items():
        if "rms" in d:
            main.append([q, d["rms"]["unit"]] + [tables.fmt(d[st][run_]) for run_ in ("free", "aided")
                                                 for st in ("rms", "max", "final")])
    ax = fig.add_subplot(gs[0, :])
    draw_table(ax, ["Error", "unit", "free RMS", "free max", "free final", "aided RMS", "aided max", "aided final"],
               main, [0.27, 0.07] + [0.11] * 6, fontsize=8, title="Errors (computed − true), whole run")
    scal = [[r["quantity"], r["unit"], tables.fmt(r["free"]), tables.fmt(r["aided"])]
            for r in rows if r["statistic"] == "value" and r["free"] is not None]
    counts = ("accepted", "rejected")
    filt_rows = [[r["quantity"], tables.fmt(r["aided"])] for r in rows
                 if r["free"] is None and not r["key"].endswith(counts)]
    acc_rows = [[r["quantity"].replace(" epochs", ""), tables.fmt(r["aided"])] for r in rows
                if r["free"] is None and r["key"].endswith(counts)]
    ax = fig.add_subplot(gs[1, 0:2])
    ax.set_axis_off()
    sub = ax.inset_axes((0, 0.48, 1, 0.52))
    draw_table(sub, ["Horizontal accuracy", "unit", "free", "aided"], scal, [0.46, 0.14, 0.2, 0.2], fontsize=8,
               title="Accuracy and drift")
    sub = ax.inset_axes((0, -0.08, 1, 0.44))
    draw_table(sub, ["Filter figure (aided)", "value"], filt_rows, [0.7, 0.3], fontsize=8,
               title=f"Filter consistency: {tables.consistency(s)}")
    ax = fig.add_subplot(gs[1, 2])
    ax.set_axis_off()
    sub = ax.inset_axes((0, 0.48, 1, 0.52))
    draw_table(sub, ["Measurements", "value"], acc_rows, [0.68, 0.32], fontsize=8, title="Acceptance")
    # RMS bars, one chart per unit
    comp = s["components"]
    for j, (keys, unit, title) in enumerate((
            (("north_m", "east_m", "down_m", "horizontal_m"), "m", "position"),
            (("vn_mps", "ve_mps", "vd_mps"), "m/s", "velocity"),
            (("roll_deg", "pitch_deg", "yaw_deg"), "deg", "attitude"))):
        ax = fig.add_subplot(gs[2, j])
        x = np.arange(len(keys))
        for k, (runname, col) in enumerate((("free", FREE), ("aided", AIDED))):
            vals = [max(comp[runname][key]["rms"], 1e-12) for key in keys]
            ax.bar(x + (k - 0.5) * 0.38, vals, 0.38, color=col, label=RUN_LABEL[runname])
        ax.set_yscale("log")
        plain_log(ax)
        top = max(comp[r][key]["rms"] for r in ("free", "aided") for key in keys)
        bottom = max(min(comp[r][key]["rms"] for r in ("free", "aided") for key in keys), 1e-12)
        ax.set_ylim(bottom / 3, max(top, bottom) * 40)
        ax.set_xticks(x, [k.rsplit("_", 1)[0].replace("horizontal", "hor.") for k in keys])
        ax.set_xlabel(f"{title} component")
        ax.set_ylabel(f"RMS error ({unit})")
        ax.set_title(f"RMS {title} error (log scale)")
        ax.legend(loc="upper right")
        ax.grid(True, axis="y", which="major", alpha=0.35)
        ax.grid(False, axis="x")
    return fig


# ---------------------------------------------------------------------------------- 3 trajectory
def _local_km(lat_deg, lon_deg, lat0, lon0):
    m, n = earth.radii(np.radians(lat0))
    north = np.radians(np.asarray(lat_deg) - lat0) * m / 1000.0
    dlon = (np.asarray(lon_deg) - lon0 + 180.0) % 360.0 - 180.0
    east = np.radians(dlon) * n * math.cos(math.radians(lat0)) / 1000.0
    return east, north


def _outage_mask(t, outages):
    m = np.zeros(t.size, bool)
    for a, b in outages:
        m |= (t >= a) & (t <= b)
    return m


@styled
def trajectory(run: RunData) -> Figure:
    fig = page("Trajectory")
    gs = fig.add_gridspec(2, 3, height_ratios=[1.7, 1])
    mp = run.max_points
    tr, fr, ad = run.truth, run.free, run.aided
    lat0, lon0 = float(tr["lat_deg"].iloc[0]), float(tr["lon_deg"].iloc[0])
    ax = fig.add_subplot(gs[0, :])
    xy = {k: _local_km(df["lat_deg"], df["lon_deg"], lat0, lon0) for k, df in (("truth", tr), ("free", fr), ("aided", ad))}
    ref = np.concatenate([xy["truth"][0], xy["aided"][0]]), np.concatenate([xy["truth"][1], xy["aided"][1]])
    span = max(np.ptp(ref[0]), np.ptp(ref[1]), 1e-3)
    free_span = max(np.ptp(xy["free"][0]), np.ptp(xy["free"][1]))
    clipped = free_span > 3 * span
    tt = tr["t_s"].to_numpy()
    mask = _outage_mask(tt, run.outages)
    if mask.any():
        e, n = xy["truth"]
        ee, nn = np.where(mask, e, np.nan), np.where(mask, n, np.nan)
        idx = decimate_index(ee.size, ee, nn, max_points=mp)
        ax.plot(ee[idx], nn[idx], color=OUTAGE, lw=7, alpha=0.6, solid_capstyle="butt",
                label="flown during GPS outage")
    if run.gps is not None and len(run.gps):
        ge, gn = _local_km(run.gps["lat_deg"], run.gps["lon_deg"], lat0, lon0)
        idx = decimate_index(ge.size, max_points=mp // 2)
        ax.plot(ge[idx], gn[idx], ".", ms=1.8, color=GPS, label="GPS fixes", zorder=1)
    for k, col, ls, lw in (("truth", TRUTH, "-", 1.4), ("free", FREE, "-", 1.0), ("aided", AIDED, "--", 1.0)):
        e, n = xy[k]
        idx = decimate_index(e.size, e, n, max_points=mp)
        ax.plot(e[idx], n[idx], ls, color=col, lw=lw, label="truth" if k == "truth" else RUN_LABEL[k], zorder=3)
    ax.plot(xy["truth"][0][0], xy["truth"][1][0], "o", color=TRUTH, ms=5, label="start", zorder=4)
    ax.plot(xy["truth"][0][-1], xy["truth"][1][-1], "s", color=TRUTH, ms=5, mfc="none", label="end", zorder=4)
    ax.set_aspect("equal", adjustable="datalim")
    if clipped:
        pad = 0.08 * span
        ax.set_xlim(ref[0].min() - pad, ref[0].max() + pad)
        ax.set_ylim(ref[1].min() - pad, ref[1].max() + pad)
    ax.set_xlabel(f"east of start (km); start {lat0:.5f}° N, {lon0:.5f}° E")
    ax.set_ylabel("north of start (km)")
    ax.set_title("Map view" + (" (the free-inertial track leaves the frame)" if clipped else ""), loc="left")
    legend_above(ax, ncol=4)
    # altitude profile
    ax = fig.add_subplot(gs[1, :2])
    t, scale, tlabel = _t(run, tr)
    if run.baro is not None and len(run.baro):
        plot_line(ax, run.baro["t_s"] / scale, run.baro["alt_m"], mp, color=BARO, lw=0.6, alpha=0.7, label="baro")
    if run.gps is not None and len(run.gps):
        idx = decimate_index(len(run.gps), max_points=mp // 2)
        ax.plot(run.gps["t_s"].to_numpy()[idx] / scale, run.gps["alt_m"].to_numpy()[idx], ".", ms=1.8, color=GPS,
                label="GPS")
    plot_line(ax, t, tr["alt_m"], mp, color=TRUTH, lw=1.4, label="truth")
    plot_line(ax, fr["t_s"] / scale, fr["alt_m"], mp, color=FREE, label=RUN_LABEL["free"])
    plot_line(ax, ad["t_s"] / scale, ad["alt_m"], mp, color=AIDED, ls="--", label=RUN_LABEL["aided"])
    shade_outages(ax, run.outages, scale)
    lo, hi = range_limits([tr["alt_m"].to_numpy(), ad["alt_m"].to_numpy()])
    fa = fr["alt_m"].to_numpy()
    if (np.nanmax(fa) - np.nanmin(fa)) > 3 * max(hi - lo, 50.0):
        ax.set_ylim(lo - 0.2 * (hi - lo + 50), hi + 0.2 * (hi - lo + 50))
        ax.text(0.01, 0.97, "free-inertial leaves the frame", transform=ax.transAxes, va="top", fontsize=7, color=FREE)
    ax.set_xlim(t[0], t[-1])
    ax.set_xlabel(tlabel)
    ax.set_ylabel("altitude (m)")
    ax.set_title("Altitude profile", loc="left")
    legend_above(ax, ncol=3)
    # the end of the flight, in metres around the true end point
    ax = fig.add_subplot(gs[1, 2])
    tail = max(tt[-1] - min(0.1 * run.duration_s, 120.0), tt[0])
    ends = {}
    for k, df, col, ls in (("truth", tr, TRUTH, "-"), ("free", fr, FREE, "-"), ("aided", ad, AIDED, "--")):
        sel = df["t_s"].to_numpy() >= tail
        e, nn = _local_km(df["lat_deg"].to_numpy()[sel], df["lon_deg"].to_numpy()[sel],
                          float(tr["lat_deg"].iloc[-1]), float(tr["lon_deg"].iloc[-1]))
        e, nn = 1000 * e, 1000 * nn
        idx = decimate_index(e.size, e, nn, max_points=mp)
        ax.plot(e[idx], nn[idx], ls, color=col, lw=1.2 if k == "truth" else 1.0,
                label="truth" if k == "truth" else RUN_LABEL[k])
        ax.plot(e[-1], nn[-1], "s", color=col, ms=4, mfc="none" if k == "truth" else col)
        ends[k] = (e[-1], nn[-1])
    ra, rf = max(np.hypot(*ends["aided"]), 5.0), np.hypot(*ends["free"])
    free_in = rf < 50 * ra  # a far-away free-inertial end would hide the aided one
    r = 1.4 * (max(ra, rf) if free_in else ra)
    ax.set_xlim(-r, r)
    ax.set_ylim(-r, r)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("east of true end (m)")
    ax.set_ylabel("north of true end (m)")
    ax.set_title(f"End of flight (last {tables.fmt(tt[-1] - tail)} s)" + ("" if free_in else
                 f"\nfree-inertial end {tables.fmt(rf / 1000)} km away"), loc="left")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=1, frameon=False, fontsize=6.8)
    return fig


# ---------------------------------------------------------------------------------- 4 errors
def _error_page(run: RunData, group: str, title: str) -> Figure:
    fig = page(title)
    mp = run.max_points
    comp = run.summary["components"]
    axes = fig.subplots(6, 1)
    for i, (ecol, sdcol, label, unit) in enumerate(ERROR_GROUPS[group]):
        key = COMPONENT_OF[ecol]
        for j, name in enumerate(("free", "aided")):
            ax = axes[2 * i + j]
            df = getattr(run, name)
            t, scale, tlabel = _t(run, df)
            err = df[ecol].to_numpy()
            rms = tables.fmt(comp[name][key]["rms"])
            if name == "aided":
                sd3 = 3 * df[sdcol].to_numpy()
                plot_band(ax, t, np.zeros_like(sd3), sd3, mp, color=AIDED, alpha=0.2, label="±3σ (filter)")
                lim = symmetric_limit(err, sd3)
                ylim = (-lim, lim)
            else:
                ylim = span_limits(err)
            plot_line(ax, t, err, mp, color=FREE if name == "free" else AIDED,
                      label=f"{RUN_LABEL[name]} (RMS {rms} {unit})")
            shade_outages(ax, run.outages, scale)
            ax.set_ylim(*ylim)
            ax.set_ylabel(f"{label} error ({unit})")
            ax.set_xlabel(tlabel)
            ax.set_title(f"{label.capitalize()} error, {RUN_LABEL[name]}", loc="left")
            ax.set_xlim(run.truth["t_s"].iloc[0] / scale, run.truth["t_s"].iloc[-1] / scale)
            legend_above(ax)
    return fig


@styled
def position_errors(run: RunData) -> Figure:
    return _error_page(run, "position", "Position error (computed − true)")


@styled
def velocity_errors(run: RunData) -> Figure:
    return _error_page(run, "velocity", "Velocity error (computed − true)")


@styled
def attitude_errors(run: RunData) -> Figure:
    return _error_page(run, "attitude", "Attitude error (computed − true)")


# ---------------------------------------------------------------------------------- 5 sensors
@styled
def sensor_errors(run: RunData) -> Figure:
    fig = page("Sensor error estimation")
    mp = run.max_points
    ad = run.aided
    t, scale, tlabel = _t(run, ad)
    has_baro = bool((run.summary.get("specs") or {}).get("baro"))  # no baro log: its bias state is never observed
    keys = ["gx", "gy", "gz", "ax", "ay", "az"] + (["baro"] if has_baro else [])
    axes = dict(zip(keys, fig.subplots(len(keys), 1)))
    items = [(f"g{a}", e, tr_, sd, f"gyro bias {a}", "deg/h") for a, e, tr_, sd in
             zip(AXES, GYRO_BIAS, GYRO_BIAS_TRUE, GYRO_BIAS_SD)]
    items += [(f"a{a}", e, tr_, sd, f"accelerometer bias {a}", "µg") for a, e, tr_, sd in
              zip(AXES, ACCEL_BIAS, ACCEL_BIAS_TRUE, ACCEL_BIAS_SD)]
    if has_baro:
        items.append(("baro", *BARO_BIAS, "baro bias", "m"))
    for key, ecol, tcol, sdcol, label, unit in items:
        ax = axes[key]
        est, true, sd3 = ad[ecol].to_numpy(), ad[tcol].to_numpy(), 3 * ad[sdcol].to_numpy()
        band = plot_band(ax, t, est, sd3, mp, color=AIDED, alpha=0.2)
        (line,) = plot_line(ax, t, est, mp, color=AIDED)
        (tline,) = plot_line(ax, t, true, mp, color=TRUTH, ls="--", lw=1.1)
        spans = shade_outages(ax, run.outages, scale, label=False)
        handles = [(band, line), tline] + spans[:1]
        labels = ["estimate ±3σ", "true", "GPS outage"][:len(handles)]
        ax.set_ylim(*range_limits([est, true], est - sd3, est + sd3))
        ax.set_xlim(t[0], t[-1])
        ax.set_title(f"{label.capitalize()}: final estimate {tables.fmt(est[-1])} ± {tables.fmt(sd3[-1] / 3)} {unit} "
                     f"(1σ), true {tables.fmt(true[-1])} {unit}", loc="left")
        ax.set_ylabel(f"{label} ({unit})")
        ax.set_xlabel(tlabel)
        legend_above(ax, ncol=3, handles=handles, labels=labels, handler_map={tuple: HandlerTuple(ndivide=1)})
    return fig


# ---------------------------------------------------------------------------------- 6 health
def _band(dof: int) -> tuple[float, float]:
    lo, hi = chi2.ppf([0.025, 0.975], dof)
    return float(lo), float(hi)


def _log_limits(ax, v, lo, hi):
    v = v[np.isfinite(v) & (v > 0)]
    vmin = min(float(np.min(v)) if v.size else lo, lo)
    vmax = max(float(np.max(v)) if v.size else hi, hi)
    ax.set_ylim(vmin / 1.6, vmax * 1.6)


@styled
def health_nees(run: RunData) -> Figure:
    fig = page("Filter health: NEES")
    h = run.health
    t, scale, tlabel = _t(run, h)
    axes = fig.subplots(4, 1)
    a = run.summary["aided"]
    for ax, (col, dof, label) in zip(axes, (("nees", int(a["nees_dof"]), "all 9 navigation error states"),
                                            ("nees_pos", 3, "position (3 states)"),
                                            ("nees_vel", 3, "velocity (3 states)"),
                                            ("nees_att", 3, "attitude (3 states)"))):
        v = h[col].to_numpy()
        lo, hi = _band(dof)
        inside = float(np.mean((v >= lo) & (v <= hi))) * 100 if v.size else float("nan")
        tg, vg = _with_gaps(t, np.clip(v, 1e-6, None))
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
        if col == "nees":
            blo, bhi = a["nees_bounds95"]
            sub += (f"\nmean {tables.fmt(a['nees_mean'])}; 95 % band of the mean [{tables.fmt(blo)}, {tables.fmt(bhi)}]"
                    f" → {tables.consistency(run.summary)}")
        ax.set_title(f"NEES, {label}: {sub}", loc="left", fontsize=8)
        legend_above(ax, ncol=2)
    return fig


def _sensors_present(run: RunData) -> list[str]:
    present = set(run.innovations["sensor"].unique())
    return [s for s in SENSORS if s in present] + sorted(present - set(SENSORS))


@styled
def health_nis(run: RunData) -> Figure:
    fig = page("Filter health: NIS and measurement acceptance")
    inn = run.innovations
    sensors = _sensors_present(run)
    gs = fig.add_gridspec(len(sensors) + 1, 1, height_ratios=[1] * len(sensors) + [0.9])
    scale, tlabel = time_scale(run.duration_s)
    t_end = (run.truth["t_s"].iloc[0] / scale, run.truth["t_s"].iloc[-1] / scale)
    for i, sname in enumerate(sensors):
        ax = fig.add_subplot(gs[i])
        d = inn[inn["sensor"] == sname]
        title, unit, comps = SENSORS.get(sname, (sname, "", ()))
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
    ax.set_xticks(x, [SENSORS.get(s, (s,))[0] for s in sensors])
    ax.set_xlabel("sensor")
    ax.set_ylabel("measurement epochs")
    a = run.summary["aided"]
    ax.set_title(f"Accepted vs rejected (innovations.csv)\nsummary.json: GPS {a['gps_accepted']} accepted, "
                 f"{a['gps_rejected']} rejected; baro {a['baro_accepted']} accepted, {a['baro_rejected']} rejected",
                 loc="left", fontsize=8)
    legend_above(ax, ncol=2)
    ax.grid(False, axis="x")
    return fig


@styled
def health_innovations(run: RunData) -> Figure:
    fig = page("Filter health: innovation sequences")
    inn = run.innovations
    sensors = _sensors_present(run)
    rows = []
    for s in sensors:
        _, _, comps = SENSORS.get(s, (s, "", ("y0",)))
        dim = int(inn.loc[inn["sensor"] == s, "dim"].iloc[0])
        rows += [(s, j, comps[j] if j < len(comps) else f"y{j}") for j in range(min(dim, 3))]
    axes = fig.subplots(len(rows), 1, squeeze=False)[:, 0]
    scale, tlabel = time_scale(run.duration_s)
    for ax, (s, j, comp) in zip(axes, rows):
        d = inn[inn["sensor"] == s]
        title, unit, _ = SENSORS.get(s, (s, "", ()))
        t = d["t_s"].to_numpy() / scale
        col = INNOVATION_COMPONENTS[s][j]
        y, sd3 = d[f"innov_{col}"].to_numpy(), 3 * d[f"sd_innov_{col}"].to_numpy()
        acc = d["accepted"].to_numpy() > 0.5
        tg, yg, sg = _with_gaps(t, np.where(acc, y, np.nan), sd3)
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
    draw_table(ax, ["outage", "start (s)", "duration (s)", "end (s)", "horizontal error\nat end (m)",
                    "vertical error\nat end (m)", "time to\nreconverge (s)"], body,
               [0.1, 0.13, 0.14, 0.13, 0.17, 0.17, 0.16], ["c", "r", "r", "r", "r", "r", "r"], fontsize=8,
               title="Aided solution at the end of each GPS outage (summary.json)", header_lines=2)
    ad = run.aided
    t, scale, tlabel = _t(run, ad)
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
            ax.axvspan(0, d, color=OUTAGE, alpha=0.18, lw=0)
            if r["reconverge_s"] is not None:
                ax.axvline(d + r["reconverge_s"], color=GPS, ls="--", lw=0.8)
            ax.set_xlim(x[0], x[-1]) if x.size else None
            ax.set_ylim(0, symmetric_limit(np.concatenate([hor[sel], ver[sel]]), 3 * sdh[sel]))
            ax.set_title(f"Outage {r['outage']}: {tables.fmt(d)} s at {tables.fmt(a)} s", loc="left", fontsize=8)
            ax.set_xlabel("time from outage start (s)")
            ax.set_ylabel("error (m)")
            ax.legend(loc="upper left", fontsize=6.2, handlelength=1.2, borderaxespad=0.3, labelspacing=0.25)
    return fig


# ---------------------------------------------------------------------------------- 8 thesis
def _dt(run: RunData) -> float:
    t0 = run.truth["t_s"].to_numpy()
    return float(np.median(np.diff(t0))) if t0.size > 1 else 1.0


def _iterations(run: RunData, df) -> np.ndarray:
    """Iteration number k of each row (row k of truth.csv is iteration k, at t0 + k dt)."""
    return np.rint((df["t_s"].to_numpy() - run.truth["t_s"].iloc[0]) / _dt(run))


def _thesis_grid(run: RunData, title: str, items) -> Figure:
    """items: (label, unit, free values, aided values, reference or None) per row; without a
    reference the row shows the two errors in separate columns (free left, aided right)."""
    fig = page(title)
    with_ref = items[0][4] is not None
    axes = fig.subplots(len(items), 1 if with_ref else 2, squeeze=False)
    kf, ka = _iterations(run, run.free), _iterations(run, run.aided)
    mp = run.max_points
    dt, t0 = _dt(run), float(run.truth["t_s"].iloc[0])
    outages = [((a - t0) / dt, (b - t0) / dt) for a, b in run.outages]
    xlabel = f"iteration (dt = {dt:.4g} s)"
    for r, (label, unit, fv, av, ref) in enumerate(items):
        if with_ref:
            ax = axes[r, 0]
            kt = _iterations(run, run.truth)
            plot_line(ax, kt, ref, mp, color=TRUTH, lw=1.8, label="reference (truth)")
            plot_line(ax, kf, fv, mp, color=FREE, label=f"{RUN_LABEL['free']} (IRS alone)")
            plot_line(ax, ka, av, mp, color=AIDED, ls="--", label=f"{RUN_LABEL['aided']} (hybrid)")
            lo, hi = range_limits([ref, av])
            note = ""
            if (np.nanmax(fv) - np.nanmin(fv)) > 3 * (hi - lo):
                ax.set_ylim(lo - 0.3 * (hi - lo), hi + 0.3 * (hi - lo))
                note = " (free-inertial leaves the frame)"
            shade_outages(ax, outages)
            ax.set_xlim(kt[0], kt[-1])
            ax.set_title(f"{label.capitalize()}: estimated vs reference{note}", loc="left")
            ax.set_ylabel(f"{label} ({unit})")
            ax.set_xlabel(xlabel)
            legend_above(ax, ncol=3)
            continue
        for c, (name, k, v) in enumerate((("free", kf, fv), ("aided", ka, av))):
            ax = axes[r, c]
            plot_line(ax, k, v, mp, color=FREE if name == "free" else AIDED, label=RUN_LABEL[name])
            ax.set_ylim(*(span_limits(v) if name == "free" else (-symmetric_limit(v), symmetric_limit(v))))
            shade_outages(ax, outages)
            ax.set_xlim(k[0], k[-1])
            ax.set_title(f"{label.capitalize()} error", loc="left")
            ax.set_ylabel(f"{label} error ({unit})")
            ax.set_xlabel(xlabel)
            legend_above(ax)
    return fig


def _aligned_truth(run: RunData, df, col):
    """Truth column at the rows of ``df`` (matched by time)."""
    tt = run.truth["t_s"].to_numpy()
    return np.interp(df["t_s"].to_numpy(), tt, run.truth[col].to_numpy())


@styled
def thesis_position(run: RunData) -> Figure:
    items = [(lab, unit, run.free[col].to_numpy(), run.aided[col].to_numpy(), run.truth[col].to_numpy())
             for col, lab, unit in (("lat_deg", "latitude", "deg"), ("lon_deg", "longitude", "deg"),
                                    ("alt_m", "altitude", "m"))]
    return _thesis_grid(run, "Thesis comparison: position vs iteration", items)


@styled
def thesis_position_error(run: RunData) -> Figure:
    items = []
    for col, lab, unit in (("lat_deg", "latitude", "deg"), ("lon_deg", "longitude", "deg"), ("alt_m", "altitude", "m")):
        f = run.free[col].to_numpy() - _aligned_truth(run, run.free, col)
        a = run.aided[col].to_numpy() - _aligned_truth(run, run.aided, col)
        items.append((lab, unit, f, a, None))
    return _thesis_grid(run, "Thesis comparison: position error vs iteration", items)


@styled
def thesis_attitude_error(run: RunData) -> Figure:
    items = [(lab, "deg", run.free[c].to_numpy(), run.aided[c].to_numpy(), None)
             for c, lab in (("err_roll_deg", "roll"), ("err_pitch_deg", "pitch"), ("err_yaw_deg", "yaw"))]
    return _thesis_grid(run, "Thesis comparison: attitude error vs iteration", items)


@styled
def thesis_velocity_error(run: RunData) -> Figure:
    items = [(lab, "m/s", run.free[c].to_numpy(), run.aided[c].to_numpy(), None)
             for c, lab in (("err_vn_mps", "north velocity"), ("err_ve_mps", "east velocity"),
                            ("err_vd_mps", "down velocity"))]
    return _thesis_grid(run, "Thesis comparison: velocity error vs iteration", items)


# ---------------------------------------------------------------------------------- registry
@dataclass(frozen=True)
class Page:
    title: str
    build: Callable[[RunData], Figure]
    when: Callable[[RunData], bool] = lambda run: True


PAGES: tuple[Page, ...] = (
    Page("irsfusion error report", cover),
    Page("Summary: free-inertial vs GPS/baro-aided", summary_page),
    Page("Trajectory", trajectory),
    Page("Position error (computed − true)", position_errors),
    Page("Velocity error (computed − true)", velocity_errors),
    Page("Attitude error (computed − true)", attitude_errors),
    Page("Sensor error estimation", sensor_errors),
    Page("Filter health: NEES", health_nees),
    Page("Filter health: NIS and measurement acceptance", health_nis),
    Page("Filter health: innovation sequences", health_innovations),
    Page("GPS outages", outages_page),
    Page("Thesis comparison: position vs iteration", thesis_position, lambda run: run.is_thesis),
    Page("Thesis comparison: position error vs iteration", thesis_position_error, lambda run: run.is_thesis),
    Page("Thesis comparison: attitude error vs iteration", thesis_attitude_error, lambda run: run.is_thesis),
    Page("Thesis comparison: velocity error vs iteration", thesis_velocity_error, lambda run: run.is_thesis),
)


def pages_for(run: RunData) -> list[Page]:
    return [p for p in PAGES if p.when(run)]
