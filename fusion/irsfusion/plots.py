"""Plot helpers of the Python API (matplotlib; navlie's ``plot_error`` / ``plot_nees`` habit).

:func:`plot_error` draws the errors against truth of a solution table (``aided``, ``smoothed``,
``free``) with the filter's +-k sigma band, the GPS outages shaded *under* the band (the band
stays visible over them); :func:`plot_nees` draws the NEES at the GPS epochs (``filter_health``)
with the per-epoch two-sided chi-square band (Bar-Shalom, Li & Kirubarajan 2001, Sec. 5.4.2:
NEES ~ chi2(n) for a consistent filter) and the fraction of epochs inside it. A single run's
epochs are time-correlated, so the fraction is a descriptive figure; the consistency test is the
Monte Carlo ANEES (``irsfusion montecarlo``).

Both take a :class:`irsfusion.Result` (or a DataFrame) and return the matplotlib Figure.
"""

from __future__ import annotations

import numpy as np

__all__ = ["plot_error", "plot_nees", "ERROR_GROUPS"]

# what: (error columns, sigma columns, unit label)
ERROR_GROUPS = {
    "position": (("err_north_m", "err_east_m", "err_down_m"), ("sd_north_m", "sd_east_m", "sd_down_m"), "m"),
    "velocity": (("err_vn_mps", "err_ve_mps", "err_vd_mps"), ("sd_vn_mps", "sd_ve_mps", "sd_vd_mps"), "m/s"),
    "attitude": (("err_roll_deg", "err_pitch_deg", "err_yaw_deg"), ("sd_roll_deg", "sd_pitch_deg", "sd_yaw_deg"), "deg"),
}
_OUTAGE_STYLE = dict(color="0.85", zorder=0, lw=0)  # below the band (zorder 1) and the error (2)
# points per drawn series: the min and max of each of 2,500 columns (report.data.decimate_index, the
# M4 aggregation of Jugel et al. 2014): an hour at 100 Hz draws 5,000 points, its spikes kept
MAX_POINTS = 5000


def _table(source, name):
    if hasattr(source, "tables"):
        if name not in source.tables:
            raise KeyError(f"table: {name!r} is not a table of this result (tables: {', '.join(source.tables)})")
        return source.tables[name], source.summary or {}
    if hasattr(source, "columns"):
        return source, {}
    raise TypeError(f"source: expected an irsfusion Result or a DataFrame, got {type(source).__name__}")


def _outages(summary, outages):
    if outages is not None:
        return [tuple(map(float, o)) for o in outages]
    return [tuple(map(float, o)) for o in (summary.get("outages") or [])]


def plot_error(source, table: str = "aided", what: str = "position", sigma: float = 3.0, outages=None, fig=None):
    """Errors against truth of ``table`` (``what``: "position", "velocity" or "attitude"; one
    panel per axis N/E/D or roll/pitch/yaw) with the filter's +-``sigma`` band (the table's
    ``sd_*`` columns; none for ``free``) and the GPS outages shaded (the result's summary, or
    ``outages`` as (start_s, duration_s) pairs). Returns the Figure."""
    import matplotlib.pyplot as plt

    if what not in ERROR_GROUPS:
        raise ValueError(f"what: expected one of {', '.join(map(repr, ERROR_GROUPS))}, got {what!r}")
    df, summary = _table(source, table)
    errs, sds, unit = ERROR_GROUPS[what]
    missing = [c for c in ("t_s",) + errs if c not in df.columns]
    if missing:
        raise KeyError(f"table {table!r}: no {', '.join(missing)} column (errors need a truth)")
    from .report.data import decimate_index

    fig = fig or plt.figure(figsize=(8, 6))
    axes = fig.subplots(3, 1, sharex=True)
    t = df["t_s"].to_numpy()
    for ax, e, s in zip(axes, errs, sds):
        for a, d in _outages(summary, outages):
            ax.axvspan(a, a + d, **_OUTAGE_STYLE)
        if s in df.columns:
            band = sigma * df[s].to_numpy()
            i = decimate_index(t.size, band, max_points=MAX_POINTS)  # each column's extremes (M4, report.data)
            ax.fill_between(t[i], -band[i], band[i], color="tab:blue", alpha=0.25, lw=0, zorder=1,
                            label=f"±{sigma:g} sigma")
        y = df[e].to_numpy()
        i = decimate_index(t.size, y, max_points=MAX_POINTS)
        ax.plot(t[i], y[i], color="tab:red", lw=0.8, zorder=2, label="error")
        ax.set_ylabel(f"{e[4:].rsplit('_', 1)[0]} [{unit}]")
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[0].set_title(f"{table}: {what} error" + (" (shaded: GPS outages)" if _outages(summary, outages) else ""))
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    return fig


def nees_band(dof: int, p: float = 0.95) -> tuple[float, float]:
    """The two-sided per-epoch chi-square band of probability ``p`` for ``dof`` states
    (:func:`irsfusion.evaluation.nees_epoch_band`)."""
    from .evaluation import nees_epoch_band

    return nees_epoch_band(dof, p)


def plot_nees(source, table: str = "filter_health", column: str = "nees", dof: int | None = None, p: float = 0.95,
              fig=None):
    """NEES at the GPS epochs (``column``: ``nees`` of the 9 navigation states, or ``nees_pos``
    / ``nees_vel`` / ``nees_att``, 3 each) with the per-epoch chi-square band of probability
    ``p`` (shaded) and the fraction of epochs inside it. Returns the Figure."""
    import matplotlib.pyplot as plt

    df, _ = _table(source, table)
    if column not in df.columns:
        raise KeyError(f"column: {column!r} is not a column of {table!r} ({', '.join(df.columns)})")
    dof = dof if dof is not None else (9 if column == "nees" else 3)
    lo, hi = nees_band(dof, p)
    t, x = df["t_s"].to_numpy(), df[column].to_numpy()
    inside = float(np.mean((x >= lo) & (x <= hi))) if len(x) else float("nan")
    fig = fig or plt.figure(figsize=(8, 3.5))
    ax = fig.subplots()
    ax.axhspan(lo, hi, color="tab:green", alpha=0.2, lw=0, zorder=0, label=f"{100 * p:g} % band, chi2({dof})")
    ax.axhline(dof, color="tab:green", lw=0.8, zorder=1)
    ax.plot(t, x, ".", ms=2, color="k", zorder=2, label=column)
    ax.set_yscale("log")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(column)
    ax.set_title(f"{column}: {100 * inside:.1f} % of {len(x)} epochs inside the band (epochs are correlated: "
                 "the test is the Monte Carlo ANEES)", fontsize=9)
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(True, alpha=0.3, which="both")
    fig.tight_layout()
    return fig
