"""Writing report pages as one reproducible PDF (fixed metadata, frozen layout, atomic write);
shared by the compare/run report (:mod:`.build`) and the Monte Carlo report
(:mod:`.montecarlo_pages`)."""

from __future__ import annotations

from pathlib import Path

import matplotlib
from matplotlib.backends.backend_pdf import FigureCanvasPdf, PdfPages

from .._version import __version__
from ..outputs import atomic_write
from .style import style

__all__ = ["pdf_metadata", "write_page", "write_pdf"]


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


def write_page(pdf, fig) -> None:
    """Lay the page out once, freeze it, and write it to ``pdf``.

    Constrained layout is solved by kiwisolver, whose internal ordering follows memory
    addresses: the axes positions it returns can differ in the last bits between two builds in
    one process, which (rarely) flips a printed digit of the PDF. The positions are therefore
    rounded to 1e-6 of the page and the layout engine switched off before the page is drawn, so
    that the bytes depend only on the outputs. The canvas's print_pdf then draws each page once
    (Figure.savefig would pre-draw every page that has a layout engine)."""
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
        with style(), PdfPages(tmp, metadata=metadata) as pdf:
            for fig in figs:
                write_page(pdf, fig)

    atomic_write(pdf_path, write)
    return pdf_path
