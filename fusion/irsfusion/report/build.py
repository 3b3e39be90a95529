"""The report of an ``irsfusion compare`` or ``irsfusion run`` directory: its pages in order, one
reproducible PDF (:mod:`.pdf`) and the table CSVs beside it."""

from __future__ import annotations

from pathlib import Path

from ..outputs import atomic_write
from . import tables
from .data import RunData, load_run
from .pages import pages_for
from .pdf import pdf_metadata, write_pdf
from .style import footer, style


def build_figures(run: RunData) -> list:
    """All page figures of a run, in order, each with its footer."""
    s = run.summary
    selected = pages_for(run)
    figs = []
    with style():
        seed = "recorded log" if s["seed"] is None else f"seed {s['seed']}"
        for i, p in enumerate(selected, 1):
            fig = p.build(run)
            footer(fig, f"irsfusion {s['version']}  ·  {s['scenario']}  ·  {seed}  ·  {s['created']}"
                        f"  ·  page {i} / {len(selected)}")
            figs.append(fig)
    return figs


def build_compare_report(run_dir, pdf_path, *, max_points: int = 5000) -> list[Path]:
    """Build the PDF error report of an ``irsfusion compare`` (or ``run``) output directory.

    Writes ``pdf_path`` and, beside it, ``<stem>_summary.csv`` (the summary table, full precision)
    and ``<stem>_outages.csv`` (the outage table). Returns the paths written (PDF first).
    Raises ``FileNotFoundError`` or :class:`~irsfusion.report.ReportError` naming the file when
    the directory lacks something the report needs; nothing is written in that case.
    """
    run = load_run(run_dir, max_points=max_points)
    pdf_path = write_pdf(pdf_path, build_figures(run), pdf_metadata(run))
    return [pdf_path] + tables.write_tables(run.summary, pdf_path, atomic_write)
