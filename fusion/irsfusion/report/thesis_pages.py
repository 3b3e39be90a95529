"""Thesis comparison pages (scenario ``thesis_tab_iv1``): position, position error,
attitude error and velocity error against the iteration number, as the thesis plots them."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from .data import RunData
from .style import (AIDED, FREE, RUN_LABEL, TRUTH, legend_above, page, plot_line, range_limits, shade_outages,
                    span_limits, styled, symmetric_limit)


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
