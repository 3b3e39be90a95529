"""Writing report pages as one reproducible PDF (fixed metadata, frozen layout, atomic write);
shared by the compare/run report (:mod:`.build`) and the Monte Carlo report
(:mod:`.montecarlo_pages`)."""

from __future__ import annotations

import contextlib
import types
from pathlib import Path

import matplotlib
from matplotlib.backends.backend_pdf import FigureCanvasPdf, PdfPages

from .._version import __version__
from ..outputs import atomic_write
from .style import style

__all__ = ["LAYOUT_TABLES", "lean_font_subsets", "memo_ticks", "pdf_metadata", "write_page", "write_pdf"]


def pdf_metadata(run) -> dict:
    """Fixed metadata (no dates) of a loaded run (anything with a ``summary`` dict): two builds
    from the same outputs are byte-identical."""
    s = run.summary
    return {
        "Title": f"irsfusion error report: {s['scenario']}",
        "Subject": str(s.get("description", "")),
        "Creator": f"irsfusion {s.get('version', __version__)}",
        "Producer": f"irsfusion {__version__} report (matplotlib {matplotlib.__version__})",
        "CreationDate": None,
        "ModDate": None,
    }


def _axes_of(fig) -> list:
    """Every axes of a figure with its inset axes (recursively)."""
    out = []
    todo = list(fig.axes)
    while todo:
        ax = todo.pop(0)
        out.append(ax)
        todo += [a for a in ax.child_axes if a not in out]
    return out


def _tick_key(axis) -> tuple:
    """What an axis's ticks (``Axis._update_ticks``) are made from once a page is built: its view
    interval, its axes' box in pixels (the locators' tick space; the figure's dpi), its scale and
    its locators and formatters (the objects themselves: a replaced one is a new key)."""
    return (tuple(axis.get_view_interval()), tuple(axis.axes.bbox.bounds), axis.get_scale(),
            axis.major.locator, axis.major.formatter, axis.minor.locator, axis.minor.formatter)


@contextlib.contextmanager
def memo_ticks(fig):
    """Within the block, each axis of ``fig`` makes its ticks once per layout state (issue 26).

    matplotlib recomputes an axis's ticks (``Axis._update_ticks``: the locator's positions, the
    formatter's labels, the tick artists' positions and texts) each time a layout or a drawing
    step asks for an extent: the axis, each of its four spines, its label's position against its
    siblings', the layout's margins and the drawing itself, about 12 times per axis on a page of
    the report, for the same view interval and the same axes box. With nothing else changed the
    result is the same ticks, so the first result is reused until the key of :func:`_tick_key`
    changes (the layout moving the axes, the PDF canvas's dpi). The instance attribute shadows the
    class method for this figure only, and is removed on leaving; the PDF is byte-identical to one
    written without it (tests/test_report_speed.py). A matplotlib without ``_update_ticks`` is
    left alone."""
    axes = [a for ax in _axes_of(fig) for a in (ax.xaxis, ax.yaxis)
            if callable(getattr(type(a), "_update_ticks", None))]

    def memo(axis):
        orig, last = type(axis)._update_ticks.__get__(axis), []

        def update_ticks():
            key = _tick_key(axis)
            if not last or last[0] != key:
                last[:] = [key, orig()]
            return last[1]

        return update_ticks

    for a in axes:
        a._update_ticks = memo(a)
    try:
        yield
    finally:
        for a in axes:
            a.__dict__.pop("_update_ticks", None)


# OpenType layout tables: glyph substitution and positioning rules for a text shaper. A PDF shows
# glyphs by their ids at the positions its content stream gives (PDF 1.7, ISO 32000-1 Sec. 9.7.4,
# CIDFontType2), which matplotlib works out itself from the whole font when it draws the text; a
# viewer never reads these tables, and subsetting them was most of the fonts' embedding time.
LAYOUT_TABLES = ("GSUB", "GPOS", "GDEF", "kern", "JSTF", "BASE", "MATH")


@contextlib.contextmanager
def lean_font_subsets():
    """Within the block, the fonts matplotlib embeds in a PDF are subset without their layout
    tables (:data:`LAYOUT_TABLES`; issue 26): fontTools otherwise prunes every GSUB/GPOS feature
    of DejaVu Sans for each embedded font (0.16 s of CPU a font against 0.04 s without). The
    glyph outlines, metrics, character map and the PDF's ToUnicode map (what a text extractor
    reads) are those of the full subset; tests/test_report_speed.py checks each page's text with
    pypdf. matplotlib's ``_backend_pdf_ps`` calls ``fontTools.subset.Options`` through its
    module attribute ``subset``, which is swapped for the block for a module whose ``Options``
    adds the tables to ``drop_tables`` (everything else is fontTools'); a matplotlib without that
    attribute is left alone."""
    try:
        from matplotlib.backends import _backend_pdf_ps as pdf_ps
    except ImportError:  # another matplotlib: its own subsetting
        yield
        return
    real = getattr(pdf_ps, "subset", None)
    if not isinstance(real, types.ModuleType) or not isinstance(getattr(real, "Options", None), type):
        yield
        return

    class LeanOptions(real.Options):
        def __init__(self, **kw):
            super().__init__(**kw)
            self.drop_tables = list(self.drop_tables) + [t for t in LAYOUT_TABLES if t not in self.drop_tables]

    class LeanSubset(types.ModuleType):
        def __getattr__(self, name):
            return getattr(real, name)

    lean = LeanSubset(real.__name__)
    lean.Options = LeanOptions
    pdf_ps.subset = lean
    try:
        yield
    finally:
        pdf_ps.subset = real


def write_page(pdf, fig) -> None:
    """Lay the page out once, freeze it, and write it to ``pdf``.

    Constrained layout is solved by kiwisolver, whose internal ordering follows memory
    addresses: the axes positions it returns can differ in the last bits between two builds in
    one process, which (rarely) flips a printed digit of the PDF. The positions are therefore
    rounded to 1e-6 of the page and the layout engine switched off before the page is drawn, so
    that the bytes depend only on the outputs. The canvas's print_pdf then draws each page once
    (Figure.savefig would pre-draw every page that has a layout engine)."""
    with memo_ticks(fig):
        engine = fig.get_layout_engine()
        if engine is not None:
            engine.execute(fig)
            fig.set_layout_engine("none")
            for ax in fig.axes:
                x0, y0, w, h = ax.get_position().bounds
                ax.set_position([round(x0, 6), round(y0, 6), round(w, 6), round(h, 6)])
        FigureCanvasPdf(fig).print_pdf(pdf)


def write_pdf(pdf_path, figs, metadata) -> Path:
    """Write the page figures as one PDF with fixed metadata, atomically; returns its path."""
    pdf_path = Path(pdf_path)
    pdf_path.parent.mkdir(parents=True, exist_ok=True)

    def write(tmp: Path) -> None:
        with lean_font_subsets(), style(), PdfPages(tmp, metadata=metadata) as pdf:
            for fig in figs:
                write_page(pdf, fig)

    atomic_write(pdf_path, write)
    return pdf_path
