"""Shared layout helpers of the report pages (compare/run and Monte Carlo): the page record,
the time axis, gap-aware series, wrapped text and the cover header."""

from __future__ import annotations

import textwrap
from dataclasses import dataclass
from typing import Callable

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ..catalog import ERROR_MODELS
from . import tables
from .style import A4_PORTRAIT, time_scale

ERROR_MODEL_TEXT = {name: m.text for name, m in ERROR_MODELS.items()}  # the registry


@dataclass(frozen=True)
class Page:
    """One report page: its title, the function drawing it from the loaded data, and when it
    is included."""

    title: str
    build: Callable[[object], Figure]
    when: Callable[[object], bool] = lambda run: True


def time_of(run, df):
    """(t in the run's display unit, scale, unit label) of a table's t_s column."""
    scale, label = time_scale(run.duration_s)
    return df["t_s"].to_numpy() / scale, scale, label


def with_gaps(t: np.ndarray, *ys: np.ndarray):
    """Insert NaN where the sampling gap exceeds 3x the median step (outages are not bridged)."""
    if t.size < 3:
        return (t,) + ys
    dt = np.diff(t)
    cut = np.nonzero(dt > 3 * np.median(dt))[0] + 1
    if cut.size == 0:
        return (t,) + ys
    return tuple(np.insert(np.asarray(a, float), cut, np.nan) for a in (t,) + ys)



def line_h(fontsize: float, spacing: float = 1.45) -> float:
    return fontsize * spacing / 72.0 / A4_PORTRAIT[1]


def wrap_lines(text: str, width: int) -> list[str]:
    """Split text into lines of at most `width` characters at spaces only: a command option
    (`--error-model`) or a path is never cut, so it can be copied from the PDF as printed."""
    return textwrap.wrap(text, width, break_on_hyphens=False, break_long_words=False) or [""]


def wrapped(fig, x, y, text, width, fontsize, **kw) -> float:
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
    y = wrapped(fig, x0, y, title, 200, 20, fontweight="bold") - 0.004
    y = wrapped(fig, x0, y, f"Scenario: {scenario}", 120, 13) - 0.002
    if description:
        y = wrapped(fig, x0, y, str(description), 105, 9, color="0.2")
    return fig, x0, y


def outages_text(outs) -> str:
    """'2: 1420–1570 s (150 s); ...' or 'none'."""
    if not outs:
        return "none"
    return f"{len(outs)}: " + "; ".join(f"{tables.fmt(a)}–{tables.fmt(b)} s ({tables.fmt(b - a)} s)" for a, b in outs)


