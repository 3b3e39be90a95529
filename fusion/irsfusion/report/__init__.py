"""The PDF error report of an ``irsfusion compare`` run (issue 4).

    from irsfusion.report import build_report
    paths = build_report("reports/algiers", "reports/algiers/report.pdf")
    # -> [report.pdf, report_summary.csv, report_outages.csv]

Pages (A4 portrait, in order): cover (scenario, specs, verdict); summary table; trajectory;
position, velocity and attitude errors; sensor error estimation; filter health (NEES; NIS and
acceptance; innovation sequences); GPS outages; and, for the ``thesis_tab_iv1`` scenario, four
thesis comparison pages plotted against the iteration number. Pages are built as
``matplotlib.figure.Figure`` objects (Agg/PDF canvases, no pyplot state); long series are
decimated with min/max preservation. Two builds from the same run directory are byte-identical.

On a Monte Carlo directory (``irsfusion montecarlo``, summary.json ``"kind": "montecarlo"``)
``build_report`` builds the Monte Carlo report instead (:mod:`.montecarlo_data`, :mod:`.montecarlo_pages`):
``[report.pdf, report_montecarlo.csv]``.
"""

from pathlib import Path

from .build import build_compare_report, build_figures
from .data import OPTIONAL_FILES, REQUIRED_FILES, ReportError, RunData, decimate_index, load_run
from .montecarlo_data import MC_FILES, MonteCarloData, is_montecarlo_dir, load_montecarlo, montecarlo_rows, montecarlo_verdict
from .montecarlo_pages import MC_PAGES, build_montecarlo_figures, build_montecarlo_report, montecarlo_pages_for
from .pages import PAGES, pages_for
from .pdf import pdf_metadata
from .tables import fmt, outage_rows, summary_rows, verdict

__all__ = [
    "build_report", "build_compare_report", "build_figures", "pdf_metadata", "load_run", "RunData", "ReportError",
    "REQUIRED_FILES", "OPTIONAL_FILES", "PAGES", "pages_for", "summary_rows", "outage_rows", "fmt",
    "verdict", "decimate_index",
    "build_montecarlo_report", "build_montecarlo_figures", "load_montecarlo", "MonteCarloData", "is_montecarlo_dir",
    "MC_FILES", "MC_PAGES", "montecarlo_pages_for", "montecarlo_rows", "montecarlo_verdict",
]


def build_report(run_dir, pdf_path, *, max_points: int = 5000) -> list[Path]:
    """Build the PDF report of an output directory: the Monte Carlo report
    (:func:`build_montecarlo_report`) when its summary.json says ``"kind": "montecarlo"``, else
    the error report of a compare or run directory (:func:`build_compare_report`). Returns the
    paths written (PDF first); raises ``FileNotFoundError`` or :class:`ReportError` naming the
    file when the directory lacks something the report needs (nothing is written then)."""
    if is_montecarlo_dir(run_dir):
        return build_montecarlo_report(run_dir, pdf_path, max_points=max_points)
    return build_compare_report(run_dir, pdf_path, max_points=max_points)
