"""The report pages. Each page function takes a :class:`~irsfusion.report.data.RunData` and returns
one ``matplotlib.figure.Figure`` (A4 portrait, no pyplot); :data:`PAGES` lists them in order (the
filter-health and outage pages in :mod:`.health_pages`, the thesis pages in :mod:`.thesis_pages`)."""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure
from matplotlib.legend_handler import HandlerTuple
from matplotlib.patches import FancyBboxPatch

from .. import wgs84  # the earth model without numba (earth.radii is wgs84.radii)
from . import tables
from .data import (ACCEL_BIAS, ACCEL_BIAS_SD, ACCEL_BIAS_TRUE, AXES, BARO_BIAS, GYRO_BIAS, GYRO_BIAS_SD,
                   GYRO_BIAS_TRUE, RunData, decimate_index)
from .health_pages import health_innovations, health_nees, health_nis, outage_zoom, outages_page, zoom_outages
from .integrity_pages import integrity_levels, stanford_page
from .layout import ERROR_MODEL_TEXT, Page, cover_header, line_h, outages_text, time_of, wrapped
from .style import (A4_PORTRAIT, AIDED, BARO, FREE, GPS, OUTAGE, RUN_LABEL, SMOOTHED, TRUTH, draw_table, legend_above, page,
                    plain_log, plot_band, plot_line, range_limits, shade_outages, span_limits, styled, symmetric_limit)
from .gnss_pages import gnss_page, has_gnss
from .smoother_pages import smoother_consistency_page
from .thesis_pages import thesis_attitude_error, thesis_position, thesis_position_error, thesis_velocity_error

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


@styled

def _num(x):
    """A summary figure, NaN for None (a truth without attitude has no attitude figures)."""
    return float("nan") if x is None else float(x)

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
        wrapped(fig, x0, y, k, 30, 8.5, fontweight="bold")
        y = wrapped(fig, x0 + 0.13, y, v, 92, 8.5) + 0.001
    # verdict
    y = wrapped(fig, x0, y - 0.014, "Verdict", 30, 11, fontweight="bold") - 0.008
    y_top = y
    y = wrapped(fig, x0 + 0.012, y, tables.verdict(s, run.health), 100, 9.5)
    fig.patches.append(FancyBboxPatch(
        (x0 - 0.002, y + 0.001), 0.864, y_top - y + 0.002, boxstyle="round,pad=0.008", transform=fig.transFigure,
        facecolor="#eef3fa", edgecolor="#9db4d6", lw=0.8, zorder=-1))
    # sensor specifications
    specs = {k: (v or {}) for k, v in s["specs"].items()}  # a run without baro (or GPS) has None
    y = wrapped(fig, x0, y - 0.022, "Sensor specifications (datasheet units, non-zero fields)", 100, 11,
                 fontweight="bold") - 0.004
    imu_rows = tables.spec_rows(specs["imu"], specs["filter_imu"])
    gps_rows = tables.spec_rows(specs["gps"]) if specs.get("gps") else [["no GPS in this run", "", ""]]
    baro_rows = tables.spec_rows(specs["baro"]) if specs.get("baro") else [["no baro in this run", "", ""]]
    src = [f"{k.replace('_', ' ')}: {specs[k].get('source', '')}" for k in ("imu", "filter_imu", "gps", "baro")
           if specs.get(k, {}).get("source")]
    # shrink the tables when a long spec would push them off the page
    nrows = len(imu_rows) + max(len(gps_rows), len(baro_rows)) + 2
    avail = y - 0.03 - 0.036 - 0.02 * len(src) - 0.018
    rh = min(line_h(7.2, 1.55), avail / nrows)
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
        y = wrapped(fig, x0, y, "Sources", 30, 7.5, fontweight="bold")
        for line in src:
            y = wrapped(fig, x0, y, line, 150, 6.5, color="0.3") + 0.003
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
    if "smoothed" in s.get("components", {}):  # --smooth: the smoothed solution's column
        srows = [r for r in rows if r["statistic"] in ("rms", "max", "final")]
        sm = {}
        for r in srows:
            v = s
            for part in r["key"].format(run="smoothed").split("."):
                v = v[part]
            sm.setdefault(r["quantity"], []).append(tables.fmt(v))
        main = [m + sm[m[0]] for m in main]
        draw_table(ax, ["Error", "unit"] + [f"{r} {st}" for r in ("free", "aided", "smoothed") for st in ("RMS", "max", "final")],
                   main, [0.2, 0.05] + [0.0833] * 9, fontsize=7, title="Errors (computed − true), whole run; free-inertial: unaided, its vertical channel too")
    else:
        draw_table(ax, ["Error", "unit", "free RMS", "free max", "free final", "aided RMS", "aided max", "aided final"],
                   main, [0.27, 0.07] + [0.11] * 6, fontsize=8, title="Errors (computed − true), whole run; free-inertial: unaided, its vertical channel too")
    scal = [[r["quantity"], r["unit"], tables.fmt(r["free"]), "–" if r["aided"] is None else tables.fmt(r["aided"])]
            for r in rows if r["statistic"] == "value" and r["free"] is not None]
    counts = ("accepted", "rejected")
    inputs = {r["key"] for r in tables.input_rows(s)}  # a recorded run's dropped / repaired input
    in_rows = [[r["quantity"], tables.fmt(r["aided"])] for r in rows if r["key"] in inputs]
    filt_rows = [[r["quantity"], tables.fmt(r["aided"])] for r in rows
                 if r["free"] is None and not r["key"].endswith(counts) and r["key"] not in inputs]
    acc_rows = [[r["quantity"].replace(" epochs", ""), tables.fmt(r["aided"])] for r in rows
                if r["free"] is None and r["key"].endswith(counts)]
    ax = fig.add_subplot(gs[1, 0:2])
    ax.set_axis_off()
    sub = ax.inset_axes((0, 0.48, 1, 0.52))
    draw_table(sub, ["Horizontal accuracy", "unit", "free", "aided"], scal, [0.46, 0.14, 0.2, 0.2], fontsize=8,
               title="Accuracy and drift")
    sub = ax.inset_axes((0, -0.08, 1, 0.44))
    draw_table(sub, ["Filter figure (aided)", "value"], filt_rows, [0.7, 0.3], fontsize=8,
               title="Filter figures (one run; a Monte Carlo campaign tests consistency)")
    ax = fig.add_subplot(gs[1, 2])
    ax.set_axis_off()
    sub = ax.inset_axes((0, 0.48, 1, 0.52))
    draw_table(sub, ["Measurements", "value"], acc_rows, [0.68, 0.32], fontsize=8, title="Acceptance")
    if in_rows:
        sub = ax.inset_axes((0, -0.08, 1, 0.5))
        draw_table(sub, ["Input (summary.json input)", "value"], in_rows, [0.76, 0.24], fontsize=6.5,
                   title="Dropped and repaired input")
    # RMS bars, one chart per unit
    comp = s["components"]
    for j, (keys, unit, title) in enumerate((
            (("north_m", "east_m", "down_m", "horizontal_m"), "m", "position"),
            (("vn_mps", "ve_mps", "vd_mps"), "m/s", "velocity"),
            (("roll_deg", "pitch_deg", "yaw_deg"), "deg", "attitude"))):
        ax = fig.add_subplot(gs[2, j])
        x = np.arange(len(keys))
        for k, (runname, col) in enumerate((("free", FREE), ("aided", AIDED))):
            vals = [max(_num(comp[runname][key]["rms"]), 1e-12) for key in keys]  # None: no truth attitude
            ax.bar(x + (k - 0.5) * 0.38, vals, 0.38, color=col, label=RUN_LABEL[runname])
        ax.set_yscale("log")
        plain_log(ax)
        top = np.nanmax([_num(comp[r][key]["rms"]) for r in ("free", "aided") for key in keys] + [1e-12])
        bottom = max(np.nanmin([_num(comp[r][key]["rms"]) for r in ("free", "aided") for key in keys] + [np.inf]), 1e-12)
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
    m, n = wgs84.radii(np.radians(lat0))
    north = np.radians(np.asarray(lat_deg) - lat0) * m / 1000.0
    dlon = (np.asarray(lon_deg) - lon0 + 180.0) % 360.0 - 180.0
    east = np.radians(dlon) * n * math.cos(math.radians(lat0)) / 1000.0
    return east, north


POLAR_MAP_LAT_DEG = 80.0  # a flight beyond this latitude is mapped in a polar projection


def _polar_km(lat_deg, lon_deg, north: bool):
    """Azimuthal equidistant projection about the pole (Snyder 1987, Sec. 25, polar aspect, on the
    sphere of the mean radius a (1 - f/3)): rho = R (pi/2 -+ lat), x = rho sin(lon),
    y = -+ rho cos(lon) (north: the Greenwich meridian points down the page); km. Continuous
    through the pole, where a local north/east plot of latitude and longitude is not."""
    r = wgs84.A * (1.0 - wgs84.FLAT / 3.0) / 1000.0
    lat, lon = np.radians(np.asarray(lat_deg, float)), np.radians(np.asarray(lon_deg, float))
    rho = r * (0.5 * np.pi - (lat if north else -lat))
    return rho * np.sin(lon), (-rho if north else rho) * np.cos(lon)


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
    lat_t = tr["lat_deg"].to_numpy()
    polar = bool(np.nanmax(np.abs(lat_t)) > POLAR_MAP_LAT_DEG)
    north = bool(lat_t[np.nanargmax(np.abs(lat_t))] > 0)

    def to_map(la, lo):
        return _polar_km(la, lo, north) if polar else _local_km(la, lo, lat0, lon0)

    xy = {k: to_map(df["lat_deg"], df["lon_deg"]) for k, df in (("truth", tr), ("free", fr), ("aided", ad))}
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
        ge, gn = to_map(run.gps["lat_deg"], run.gps["lon_deg"])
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
    if polar:
        ax.plot(0.0, 0.0, "+", color="k", ms=9, label=f"{'North' if north else 'South'} Pole", zorder=4)
        ax.set_xlabel(f"x (km), polar azimuthal equidistant projection (pole at 0, 0; 0° E "
                      f"{'down' if north else 'up'}); start {lat0:.5f}°, {lon0:.5f}° E")
        ax.set_ylabel("y (km)")
    else:
        ax.set_xlabel(f"east of start (km); start {lat0:.5f}° N, {lon0:.5f}° E")
        ax.set_ylabel("north of start (km)")
    ax.set_title(("Polar map view" if polar else "Map view") +
                 (" (the free-inertial track leaves the frame)" if clipped else ""), loc="left")
    legend_above(ax, ncol=4)
    # altitude profile
    ax = fig.add_subplot(gs[1, :2])
    t, scale, tlabel = time_of(run, tr)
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
    _end_of_flight(fig.add_subplot(gs[1, 2]), run, tt, mp)  # in metres around the true end point
    return fig


def _end_of_flight(ax, run: RunData, tt, mp) -> None:
    """The trajectory page's last panel: the end of the flight, in metres around the true end."""
    tr, fr, ad = run.truth, run.free, run.aided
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


# ---------------------------------------------------------------------------------- 4 errors
def _untrusted(run: RunData, name: str) -> str:
    """" -- NOT to be trusted (NEES outside its band)" for a solution whose sigmas the
    ``smoother_consistency`` block of summary.json found inconsistent (--smooth runs)."""
    c = run.summary.get("smoother_consistency")
    sol = "forward" if name == "aided" else name
    if not c or c["sigmas_trusted"].get(sol) is not False:
        return ""
    return " — NOT to be trusted (NEES outside its band, see the smoother page)"


def _error_page(run: RunData, group: str, title: str) -> Figure:
    fig = page(title)
    mp = run.max_points
    comp = run.summary["components"]
    names = ("free", "aided") + (("smoothed",) if run.smoothed is not None else ())  # smoothed: --smooth
    axes = fig.subplots(3 * len(names), 1)
    for i, (ecol, sdcol, label, unit) in enumerate(ERROR_GROUPS[group]):
        key = COMPONENT_OF[ecol]
        for j, name in enumerate(names):
            ax = axes[len(names) * i + j]
            df = getattr(run, name)
            t, scale, tlabel = time_of(run, df)
            err = df[ecol].to_numpy()
            rms = tables.fmt(comp[name][key]["rms"])
            if name != "free":
                sd3 = 3 * df[sdcol].to_numpy()
                plot_band(ax, t, np.zeros_like(sd3), sd3, mp, color=AIDED if name == "aided" else SMOOTHED, alpha=0.2,
                          label=("±3σ (filter)" if name == "aided" else "±3σ (smoother)") + _untrusted(run, name))
                lim = symmetric_limit(err, sd3)
                ylim = (-lim, lim)
            else:
                ylim = span_limits(err)
            plot_line(ax, t, err, mp, color={"free": FREE, "aided": AIDED}.get(name, SMOOTHED),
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
    t, scale, tlabel = time_of(run, ad)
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


# ---------------------------------------------------------------------------------- registry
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
    Page("GNSS: sky, satellites and per-satellite NIS", gnss_page, has_gnss),  # [gnss] runs (report.gnss_pages)
    Page("Thesis comparison: position vs iteration", thesis_position, lambda run: run.is_thesis),
    Page("Thesis comparison: position error vs iteration", thesis_position_error, lambda run: run.is_thesis),
    Page("Thesis comparison: attitude error vs iteration", thesis_attitude_error, lambda run: run.is_thesis),
    Page("Thesis comparison: velocity error vs iteration", thesis_velocity_error, lambda run: run.is_thesis),
    Page("RTS smoother: consistency and accuracy", smoother_consistency_page,
         lambda run: "smoother_consistency" in run.summary),  # --smooth
    Page("Integrity: protection levels, errors and alert limits", integrity_levels,
         lambda run: "integrity" in run.summary and (run.run_dir / "integrity.csv").exists()),  # [integrity]
    Page("Integrity: Stanford diagrams", stanford_page,
         lambda run: "integrity" in run.summary and (run.run_dir / "integrity.csv").exists()),
)


def pages_for(run: RunData) -> list[Page]:
    """:data:`PAGES` (those whose condition holds), with one close-up page per GPS outage
    (health_pages.zoom_outages: the longest six) after the outages page."""
    import functools

    out = []
    for p in PAGES:
        if not p.when(run):
            continue
        out.append(p)
        if p.build is outages_page:
            for r in zoom_outages(run):
                out.append(Page(f"GPS outage {r['outage']} (close-up)", functools.partial(outage_zoom, outage=r["outage"])))
    return out
