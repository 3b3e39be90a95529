"""One look for every page: A4 portrait figures (``matplotlib.figure.Figure``, no pyplot, no global
state), a fixed palette, outage shading, table drawing and decimated line helpers."""

from __future__ import annotations

import contextlib
import functools

import matplotlib
import numpy as np
from matplotlib import ticker
from matplotlib.figure import Figure
from matplotlib.layout_engine import ConstrainedLayoutEngine
from matplotlib.patches import Rectangle

from .data import decimate_index

A4_PORTRAIT = (8.27, 11.69)  # inches

TRUTH = "black"
FREE = "#c0392b"
AIDED = "#1f5fa8"
GPS = "#2a9d4b"
BARO = "#8e44ad"
OUTAGE = "#f39c12"
REJECT = "#e31a1c"
GRAY = "0.45"
SMOOTHED = "#16a085"
RUN_LABEL = {"free": "free-inertial", "aided": "GPS/baro-aided", "smoothed": "RTS-smoothed"}

RC = {
    "font.size": 8.5,
    "axes.titlesize": 9,
    "axes.labelsize": 8.5,
    "xtick.labelsize": 7.5,
    "ytick.labelsize": 7.5,
    "legend.fontsize": 7,
    "legend.framealpha": 0.85,
    "figure.titlesize": 13,
    "figure.titleweight": "bold",
    "axes.grid": True,
    "grid.alpha": 0.35,
    "grid.linewidth": 0.5,
    "lines.linewidth": 1.0,
    "axes.formatter.useoffset": False,
    "axes.formatter.limits": (-7, 7),  # plain tick labels: no offset text to collide with titles
    "pdf.fonttype": 42,  # embedded TrueType: searchable, extractable text
    "pdf.compression": 6,
    "path.simplify": True,
    "svg.hashsalt": "irsfusion",
    # where the constrained layout starts from: the pages' typical final margins, so that the axes'
    # first size already gives the ticks they end with and ConvergedLayout mostly stops after one pass
    "figure.subplot.left": 0.08,
    "figure.subplot.right": 0.99,
    "figure.subplot.bottom": 0.065,
    "figure.subplot.top": 0.945,
    "figure.subplot.hspace": 0.6,
    "figure.subplot.wspace": 0.3,
}


@contextlib.contextmanager
def style():
    with matplotlib.rc_context(RC):
        yield


def styled(fn):
    """Run a page function under the report's rc settings."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with style():
            return fn(*args, **kwargs)

    return wrapper


def _tick_locs(fig) -> list:
    """The major and minor tick locations of every axes (and inset axes) at their current size:
    what the axes' decorations (tick labels) are drawn from."""
    out = []
    for ax in fig.axes:
        for a in [ax] + list(ax.child_axes):
            if a.axison:
                out += [a.xaxis.get_majorticklocs(), a.yaxis.get_majorticklocs(),
                        a.xaxis.get_minorticklocs(), a.yaxis.get_minorticklocs()]
    return out


def _end_label_overhangs(axis, box, renderer, dim: int) -> bool:
    """Whether the label of an end tick that is not at the axis limit reaches past the axes box:
    how far it does depends on the axes' length (a label of a tick at the limit overhangs by a
    fixed half width)."""
    lo, hi = sorted(axis.get_view_interval())
    edge = (box.x0, box.x1) if dim == 0 else (box.y0, box.y1)
    tol = 1e-9 * max(hi - lo, 1e-300)
    for tick in axis.get_major_ticks()[:len(axis.get_majorticklocs())]:
        loc = tick.get_loc()
        if not lo - tol <= loc <= hi + tol or min(loc - lo, hi - loc) <= tol:
            continue
        for lab in (tick.label1, tick.label2):
            if lab.get_visible() and lab.get_text():
                e = lab.get_window_extent(renderer)
                a, b = (e.x0, e.x1) if dim == 0 else (e.y0, e.y1)
                if a < edge[0] or b > edge[1]:
                    return True
    return False


def _overhangs(fig, renderer) -> bool:
    """Whether a decoration centred on or aligned to its axes is wider (a title, the x label, a
    legend) or taller (the y label, a legend) than the axes, an end tick's label reaches past it
    (:func:`_end_label_overhangs`), or an axes holds free text or annotations (placed in its data
    or axes units): the margin they need then depends on the axes' size, so a constrained layout
    of the same decorations can still move the axes."""
    for ax in fig.axes:
        for a in [ax] + list(ax.child_axes):
            if any(t.get_in_layout() and t.get_visible() for t in a.texts):
                return True  # free text and annotations: placed in data or axes units, they scale with it
            box = a.get_window_extent(renderer)
            leg = a.get_legend()
            wide = [a.title, a._left_title, a._right_title] + ([a.xaxis.label] if a.axison else [])
            for t in wide:
                if t.get_visible() and t.get_text() and t.get_window_extent(renderer).width > box.width:
                    return True
            if leg is not None and leg.get_visible():
                lb = leg.get_window_extent(renderer)
                if lb.width > box.width or lb.height > box.height:
                    return True
            if a.axison and _end_label_overhangs(a.xaxis, box, renderer, 0):
                return True  # (a y tick label's overhang above or below sits in the title / x label rows)
            lab = a.yaxis.label
            if a.axison and lab.get_visible() and lab.get_text() and lab.get_window_extent(renderer).height > box.height:
                return True
    return False


class ConvergedLayout(ConstrainedLayoutEngine):
    """Constrained layout that stops when it has converged.

    matplotlib's constrained layout (``_constrained_layout.do_constrained_layout``) measures every
    axes' decorations, solves, repositions, and then always does it a second time, because the tick
    labels may change once the axes have their new size. This engine runs matplotlib's own steps in
    its order, but after the first pass asks each axis's locator for its ticks at the new size
    (cheap: no text is laid out); when no axis's ticks changed, the second pass measures the same
    decorations and, provided no decoration is wider than its axes (a margin then depends on
    the axes' width: :func:`_overhangs`), solves the same margins, so it is skipped (a third of
    the layout time of such a page); otherwise the second pass runs as in matplotlib. Every
    position equals that of matplotlib's own two passes from the same start (the report's
    ``figure.subplot.*`` in :data:`RC`) on every page of the four benchmark folders of
    benchmarks/report_speed.py (tested on the fabricated run in tests/test_report_speed.py). A
    matplotlib without these steps falls back to its own layout."""

    passes = 2  # the passes run by the last execute (read by tests and benchmarks)

    def execute(self, fig):
        self.passes = 2
        try:
            from matplotlib import _constrained_layout as cl

            steps = (cl.make_layoutgrids, cl.make_layout_margins, cl.make_margin_suptitles,
                     cl.match_submerged_margins, cl.check_no_collapsed_axes, cl.reposition_axes, cl.reset_margins)
        except (ImportError, AttributeError):  # another matplotlib: its own two-pass layout
            return super().execute(fig)
        make_grids, margins, suptitles, submerged, not_collapsed, reposition, reset = steps
        width, height = fig.get_size_inches()
        p = self._params
        kw = dict(h_pad=p["h_pad"] / height, w_pad=p["w_pad"] / width)
        space = dict(hspace=p["hspace"], wspace=p["wspace"])
        renderer = fig._get_renderer()
        grids = make_grids(fig, None, rect=p["rect"])
        if not grids["hasgrids"] or self._compress:
            return super().execute(fig)
        for self.passes in (1, 2):
            before = _tick_locs(fig)
            margins(grids, fig, renderer, **space, **kw)
            suptitles(grids, fig, renderer, **kw)
            submerged(grids, fig)
            grids[fig].update_variables()
            if not not_collapsed(grids, fig):
                reset(grids, fig)
                return super().execute(fig)  # matplotlib's own warning
            reposition(grids, fig, renderer, **space, **kw)
            sup = fig._suptitle
            if sup is not None and sup.get_in_layout() and sup._autopos:
                sup.set_position((sup.get_position()[0], grids[fig].get_inner_bbox().y1 + kw["h_pad"]))
                sup.set_verticalalignment("bottom")
            reset(grids, fig)
            after = _tick_locs(fig)
            if (len(after) == len(before) and all(np.array_equal(u, v) for u, v in zip(before, after))
                    and not _overhangs(fig, renderer)):
                break  # converged: the decorations measured are those drawn, and their margins fixed
        return grids


def page(title: str) -> Figure:
    """A blank A4 portrait page with constrained layout (:class:`ConvergedLayout`), room for the
    footer and the page title."""
    fig = Figure(figsize=A4_PORTRAIT, layout=ConvergedLayout())
    fig.get_layout_engine().set(rect=(0.0, 0.022, 1.0, 0.978), h_pad=0.06, w_pad=0.06)
    fig.suptitle(title, x=0.5)
    fig.irs_title = title  # the page title, for the tests
    return fig


def footer(fig: Figure, text: str) -> None:
    fig.text(0.5, 0.008, text, ha="center", va="bottom", fontsize=6.5, color=GRAY)


def time_scale(duration_s: float) -> tuple[float, str]:
    """(divisor, axis label) so that long runs read in minutes."""
    return (60.0, "time (min)") if duration_s > 1200 else (1.0, "time (s)")


def shade_outages(ax, outages, scale: float = 1.0, label: bool = True) -> list:
    """Shade the GPS outage windows; returns the spans (the first one carries the legend label)."""
    return [ax.axvspan(a / scale, b / scale, color=OUTAGE, alpha=0.18, lw=0, zorder=0.5,  # under the 3-sigma bands (1)
                       label="GPS outage" if (label and i == 0) else "_nolegend_") for i, (a, b) in enumerate(outages)]


def plot_line(ax, x, y, max_points: int, **kw):
    """Line decimated with min/max preservation."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    idx = decimate_index(x.size, y, max_points=max_points)
    return ax.plot(x[idx], y[idx], **kw)


def plot_band(ax, x, center, half, max_points: int, **kw):
    """center +- half, decimated on both edges."""
    x, c, h = np.asarray(x, float), np.asarray(center, float), np.asarray(half, float)
    idx = decimate_index(x.size, c + h, c - h, max_points=max_points)
    return ax.fill_between(x[idx], (c - h)[idx], (c + h)[idx], lw=0, **kw)


def symmetric_limit(err: np.ndarray, band: np.ndarray | None = None) -> float:
    """A y half-range showing the whole error and the band except its initial transient."""
    e = np.abs(np.asarray(err, float))
    lim = float(np.nanmax(e)) if e.size else 1.0
    if band is not None and np.size(band):
        lim = max(lim, float(np.nanpercentile(np.abs(band), 98)))
    return 1.12 * lim if lim > 0 else 1.0


def range_limits(full: list[np.ndarray], band_lo=None, band_hi=None) -> tuple[float, float]:
    full = [a for a in full if np.any(np.isfinite(a))] or [np.zeros(1)]  # e.g. no error truth in a log
    lo = min(float(np.nanmin(a)) for a in full)
    hi = max(float(np.nanmax(a)) for a in full)
    if band_lo is not None:
        lo = min(lo, float(np.nanpercentile(band_lo, 5)))
        hi = max(hi, float(np.nanpercentile(band_hi, 95)))
    pad = 0.08 * (hi - lo) if hi > lo else max(abs(hi), 1e-9) * 0.1 + 1e-12
    return lo - pad, hi + pad


def legend_above(ax, ncol: int | None = None, handles=None, labels=None, **kw):
    """Legend in the row above the axes, right-aligned (the title sits at the left): never over data."""
    if handles is None:
        handles, labels = ax.get_legend_handles_labels()
    return ax.legend(handles, labels, loc="lower right", bbox_to_anchor=(1.0, 1.0), ncol=ncol or len(handles),
                     frameon=False, borderaxespad=0.15, handlelength=1.6, columnspacing=1.0, handletextpad=0.5,
                     fontsize=6.8, **kw)


class _PlainLog(ticker.LogFormatter):
    """LogFormatter writing 0.1, 10, 1e+05 (plain text, no mathtext)."""

    def _num_to_string(self, x, vmin, vmax):
        return f"{x:g}"


def plain_log(ax, axis: str = "y") -> None:
    """Log axis with plain-text tick labels (no mathtext: faster, and extractable text)."""
    a = ax.yaxis if axis == "y" else ax.xaxis
    a.set_major_formatter(_PlainLog(labelOnlyBase=False, minor_thresholds=(1.2, 0.5)))
    a.set_minor_formatter(_PlainLog(labelOnlyBase=False, minor_thresholds=(1.2, 0.5)))


def span_limits(err: np.ndarray) -> tuple[float, float]:
    """Limits that include zero and the whole series (for one-sided drifts)."""
    e = np.asarray(err, float)
    lo, hi = min(0.0, float(np.nanmin(e))), max(0.0, float(np.nanmax(e)))
    pad = 0.08 * (hi - lo) if hi > lo else 1.0
    return lo - pad, hi + pad


def draw_table(ax, header, rows, widths, align=None, fontsize=7.5, title=None, bold_first=False,
               stripe=True, header_color="#e8eef6", header_lines: int = 1):
    """A plain table drawn with text in an axis-off axes (full control over fonts and spacing).
    ``widths`` are column fractions of the axes width; ``align`` 'l' / 'r' / 'c' per column; the
    header row is ``header_lines`` rows tall (for two-line headers)."""
    ax.set_axis_off()
    align = align or ["l"] + ["r"] * (len(header) - 1)
    h = 1.0 / (len(rows) + header_lines)
    hh = h * header_lines
    xs = np.concatenate([[0.0], np.cumsum(widths)])
    ha = {"l": "left", "r": "right", "c": "center"}
    pad = 0.008

    def xpos(j):
        return {"l": xs[j] + pad, "r": xs[j + 1] - pad, "c": 0.5 * (xs[j] + xs[j + 1])}[align[j]]

    def rect(y0, height, color):
        ax.add_patch(Rectangle((0, y0), xs[-1], height, transform=ax.transAxes, color=color,
                               lw=0, zorder=0, in_layout=False))

    rect(1 - hh, hh, header_color)
    for j, txt in enumerate(header):
        ax.text(xpos(j), 1 - 0.5 * hh, txt, transform=ax.transAxes, ha=ha[align[j]], va="center",
                fontsize=fontsize, fontweight="bold", multialignment=ha[align[j]], linespacing=1.2,
                in_layout=False)
    for i, row in enumerate(rows):
        y_top = 1 - hh - i * h
        if stripe and i % 2 == 1:
            rect(y_top - h, h, "#f4f4f4")
        for j, txt in enumerate(row):
            ax.text(xpos(j), y_top - 0.5 * h, str(txt), transform=ax.transAxes, ha=ha[align[j]], va="center",
                    fontsize=fontsize, fontweight="bold" if (bold_first and j == 0) else "normal", in_layout=False)
    for y in (1.0, 1 - hh, 0.0):
        ax.plot([0, xs[-1]], [y, y], transform=ax.transAxes, color="0.3", lw=0.6, in_layout=False)
    if title:
        ax.set_title(title, loc="left", fontsize=fontsize + 1.5, fontweight="bold")
