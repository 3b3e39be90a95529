"""The PDF report of an ``irsfusion montecarlo`` output directory (issue 6).

    from irsfusion.report import build_report            # dispatches on summary.json "kind"
    paths = build_report("/tmp/mc20", "/tmp/mc20/report.pdf")
    # -> [report.pdf, report_montecarlo.csv]

Pages (A4 portrait, in order): cover (scenario, runs, seeds and the replay rule, error model,
verdict in plain words, time-averaged RMS/sigma per component); summary tables; Monte Carlo RMS
error vs filter sigma vs covariance-analysis sigma for position, velocity and attitude (aided,
and free-inertial against the covariance analysis's free sigma); RMS/sigma over time with the
N-run band; ANEES; NIS per sensor; distributions of the per-run final errors and of the GPS
outage drift (one more page per five further outages).

The input is what :func:`irsfusion.montecarlo.write_campaign` writes: ``summary.json``
(``"kind": "montecarlo"``), ``mc_epochs.csv``, ``mc_runs.csv``, ``mc_outages.csv``,
``mc_nis.csv`` and -- when the summary holds a ``covariance`` block -- ``covariance.csv``.
Every number printed in a table comes unchanged from summary.json (:func:`montecarlo_rows`, the
rows of ``<stem>_montecarlo.csv``); the curves come from the CSV files. Nothing depends on the
wall clock or on the engine that ran the campaign (the summary's ``engine`` block is not read),
so two builds from the same directory are byte-identical.
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib import ticker
from matplotlib.figure import Figure
from matplotlib.patches import FancyBboxPatch

from ..outputs import atomic_write
from .build import pdf_metadata, write_pdf
from .data import ReportError, _read_csv, _require, read_summary
from .pages import ERROR_MODEL_TEXT, Page, _wrapped, _with_gaps, cover_header, outages_text
from .style import (AIDED, BARO, FREE, GPS, REJECT, TRUTH, draw_table, footer, page,
                    plain_log, plot_line, shade_outages, style, styled, time_scale)
from .tables import fmt

KIND = "montecarlo"
RAD2DEG = 180.0 / math.pi
# (component, label, plot unit, factor from the file's unit to the plot unit)
GROUPS = {
    "position": (("north_m", "north position", "m", 1.0), ("east_m", "east position", "m", 1.0),
                 ("down_m", "down position", "m", 1.0)),
    "velocity": (("vn_mps", "north velocity", "m/s", 1.0), ("ve_mps", "east velocity", "m/s", 1.0),
                 ("vd_mps", "down velocity", "m/s", 1.0)),
    "attitude": (("att_north_deg", "attitude N", "deg", 1.0), ("att_east_deg", "attitude E", "deg", 1.0),
                 ("att_down_deg", "attitude D (yaw)", "deg", 1.0)),
}
COMPONENTS = tuple(c for g in GROUPS.values() for c in g)
COMPONENT_NAMES = tuple(c[0] for c in COMPONENTS)
LABEL = {c[0]: c[1] for c in COMPONENTS}
SHORT = {"north_m": "N", "east_m": "E", "down_m": "D", "vn_mps": "vN", "ve_mps": "vE", "vd_mps": "vD",
         "att_north_deg": "att N", "att_east_deg": "att E", "att_down_deg": "att D"}
NEES_PARTS = (("nees", "all 9 navigation error states"), ("nees_pos", "position (3 states)"),
              ("nees_vel", "velocity (3 states)"), ("nees_att", "attitude (3 states)"))
NIS_SENSORS = {"gps_pos": "GPS position", "gps_vel": "GPS velocity", "baro": "baro altitude"}
# (mc_runs.csv / runs_distribution key, label, unit): the run distributions of the summary table
RUN_ROWS = (
    ("aided_hor_rms_m", "Aided horizontal error, RMS over the run", "m"),
    ("aided_hor_max_m", "Aided horizontal error, max", "m"),
    ("aided_hor_final_m", "Aided horizontal error at the end", "m"),
    ("aided_ver_rms_m", "Aided vertical error, RMS over the run", "m"),
    ("aided_ver_final_m", "Aided vertical error at the end", "m"),
    ("aided_vel_rms_mps", "Aided velocity error, RMS over the run", "m/s"),
    ("aided_att_rms_deg", "Aided attitude error, RMS over the run", "deg"),
    ("aided_nees_mean", "Aided NEES, mean over the run", ""),
    ("aided_frac_within_3sigma", "Aided errors within ±3σ (fraction)", ""),
    ("free_hor_final_m", "Free-inertial horizontal error at the end", "m"),
    ("free_ver_final_m", "Free-inertial vertical error at the end", "m"),
    ("free_vel_final_mps", "Free-inertial velocity error at the end", "m/s"),
    ("free_att_final_deg", "Free-inertial attitude error at the end", "deg"),
    ("free_drift_nmi_per_h", "Free-inertial radial drift rate", "NM/h"),
)
DIST_STATS = ("median", "p95", "mean", "max")
RECONVERGE_STATS = ("median", "p95", "max")
# histograms of per-run figures: (mc_runs.csv column, title, x label, colour)
FINAL_HISTS = (
    ("aided_hor_final_m", "Aided horizontal error at the end", "horizontal error at the end (m)", AIDED),
    ("aided_ver_final_m", "Aided vertical error at the end", "vertical error at the end (m)", AIDED),
    ("free_hor_final_m", "Free-inertial horizontal error at the end", "horizontal error at the end (m)", FREE),
    ("free_drift_nmi_per_h", "Free-inertial radial drift rate", "drift rate (NM/h)", FREE),
)
CSV_COLUMNS = ("section", "quantity", "unit", "statistic", "value", "key")
OUTAGES_ON_FIRST_PAGE = 2
OUTAGES_PER_PAGE = 5

SUMMARY_TOP = ("kind", "scenario", "version", "runs", "seed", "seeds", "replay", "error_model", "decimate_s",
               "epochs", "components", "rms_over_sd", "anees", "nis", "runs_distribution", "outages")
RATIO_KEYS = ("mean", "min", "max", "frac_epochs_in_band", "frac_runs_within_3sd")
ANEES_KEYS = ("dof", "mean", "bounds95", "frac_epochs_in_band", "epochs")
NIS_KEYS = ("dim", "mean", "bounds95_overall", "frac_epochs_in_band", "count")
OUTAGE_KEYS = ("start_s", "duration_s", "hor_drift_m", "ver_drift_m", "filter_sd_hor_drift_m",
               "filter_sd_ver_drift_m", "hor_drift_rms_over_sd", "ver_drift_rms_over_sd", "reconverge_s",
               "runs_not_reconverged")
COV_KEYS = ("skip_first_s", "aided_cov_sd_over_filter_sd", "free_mc_rms_over_cov_sd")

EPOCH_COLUMNS = (("t_s",) + tuple(f"{p}_{c}" for c in COMPONENT_NAMES for p in ("rms", "sd", "ratio"))
                 + tuple(f"free_rms_{c}" for c in COMPONENT_NAMES) + tuple(f"a{p}" for p, _ in NEES_PARTS))
RUN_COLUMNS = ("run", "seed") + tuple(k for k, *_ in FINAL_HISTS)
OUTAGE_COLUMNS = ("run", "outage", "start_s", "duration_s", "hor_drift_m", "ver_drift_m", "sd_hor_drift_m",
                  "sd_ver_drift_m")
COV_COLUMNS = ("t_s",) + tuple(f"{r}_sd_{c}" for r in ("free", "aided") for c in COMPONENT_NAMES)
# file name -> columns the report reads (mc_nis.csv: plus those of the sensors in summary.json "nis");
# None marks summary.json; covariance.csv only when summary.json holds a "covariance" block
MC_FILES: dict[str, tuple[str, ...] | None] = {
    "summary.json": None,
    "mc_epochs.csv": EPOCH_COLUMNS,
    "mc_runs.csv": RUN_COLUMNS,
    "mc_outages.csv": OUTAGE_COLUMNS,
    "mc_nis.csv": ("t_s",),
    "covariance.csv": COV_COLUMNS,
}


# ---------------------------------------------------------------------------------- data
@dataclass(frozen=True)
class MonteCarloData:
    """Everything the Monte Carlo pages draw, read once from a campaign directory."""

    run_dir: Path
    summary: dict
    epochs: pd.DataFrame
    runs: pd.DataFrame
    outage_rows: pd.DataFrame
    nis: pd.DataFrame
    covariance: pd.DataFrame | None = None
    max_points: int = 5000

    @property
    def n_runs(self) -> int:
        return int(self.summary["runs"])

    @property
    def outages(self) -> list[tuple[float, float]]:
        """GPS outage windows as (start_s, end_s)."""
        return [(float(o["start_s"]), float(o["start_s"]) + float(o["duration_s"])) for o in self.summary["outages"]]

    @property
    def duration_s(self) -> float:
        t = self.epochs["t_s"].to_numpy()
        return float(t[-1] - t[0]) if t.size else 0.0

    @property
    def sensors(self) -> list[str]:
        """NIS sensors of the summary, in the fixed order (then any other, sorted)."""
        present = list(self.summary["nis"])
        return [s for s in NIS_SENSORS if s in present] + sorted(set(present) - set(NIS_SENSORS))

    @property
    def band(self) -> tuple[float, float]:
        lo, hi = self.summary["rms_over_sd"]["band95"]
        return float(lo), float(hi)


def _peek_summary(run_dir) -> dict | None:
    """summary.json of ``run_dir`` or None when it is missing or not valid JSON."""
    p = Path(run_dir) / "summary.json"
    try:
        return json.loads(p.read_text())
    except (OSError, ValueError):
        return None


def is_montecarlo_dir(run_dir) -> bool:
    """True when ``run_dir/summary.json`` says ``"kind": "montecarlo"``."""
    s = _peek_summary(run_dir)
    return isinstance(s, dict) and s.get("kind") == KIND


def check_montecarlo_summary(summary: dict, path: Path) -> None:
    """Raise ReportError naming the first missing key of the Monte Carlo summary.json contract."""
    _require(summary, SUMMARY_TOP, "", path)
    if summary["kind"] != KIND:
        raise ReportError(f"report: {path}: kind is {summary['kind']!r}, not {KIND!r}")
    r = summary["rms_over_sd"]
    _require(r, ("band95", "per_component"), "rms_over_sd", path)
    _require(r["per_component"], COMPONENT_NAMES, "rms_over_sd.per_component", path)
    for c in COMPONENT_NAMES:
        _require(r["per_component"][c], RATIO_KEYS, f"rms_over_sd.per_component.{c}", path)
    _require(summary["anees"], tuple(p for p, _ in NEES_PARTS), "anees", path)
    for p, _ in NEES_PARTS:
        _require(summary["anees"][p], ANEES_KEYS, f"anees.{p}", path)
    for s, d in summary["nis"].items():
        _require(d, NIS_KEYS, f"nis.{s}", path)
    _require(summary["runs_distribution"], tuple(k for k, *_ in FINAL_HISTS), "runs_distribution", path)
    for k, d in summary["runs_distribution"].items():
        _require(d, DIST_STATS, f"runs_distribution.{k}", path)
    for i, o in enumerate(summary["outages"]):
        _require(o, OUTAGE_KEYS, f"outages[{i}]", path)
        for k in ("hor_drift_m", "ver_drift_m"):
            _require(o[k], ("mean", "rms", "max"), f"outages[{i}].{k}", path)
        _require(o["reconverge_s"], DIST_STATS, f"outages[{i}].reconverge_s", path)
    if "covariance" in summary:
        cov = summary["covariance"]
        _require(cov, COV_KEYS, "covariance", path)
        _require(cov["aided_cov_sd_over_filter_sd"], COMPONENT_NAMES, "covariance.aided_cov_sd_over_filter_sd", path)
        _require(cov["free_mc_rms_over_cov_sd"], COMPONENT_NAMES, "covariance.free_mc_rms_over_cov_sd", path)
        for c in COMPONENT_NAMES:
            _require(cov["aided_cov_sd_over_filter_sd"][c], ("mean", "min", "max"),
                     f"covariance.aided_cov_sd_over_filter_sd.{c}", path)
            _require(cov["free_mc_rms_over_cov_sd"][c], ("final", "mean", "frac_epochs_in_band"),
                     f"covariance.free_mc_rms_over_cov_sd.{c}", path)


def _nis_columns(summary: dict) -> tuple[str, ...]:
    return ("t_s",) + tuple(f"nis_{s}_{k}" for s in summary["nis"] for k in ("mean", "count", "lo", "hi"))


def load_montecarlo(run_dir, max_points: int = 5000) -> MonteCarloData:
    """Read a Monte Carlo directory (see :data:`MC_FILES`); raise ``FileNotFoundError`` or
    :class:`ReportError` naming the file (and column or key) before anything is drawn."""
    from ..tablefile import exists

    run_dir, spath, summary = read_summary(run_dir, "Monte Carlo directory")
    check_montecarlo_summary(summary, spath)
    has_cov = "covariance" in summary
    for name in MC_FILES:  # every missing file first, before parsing any
        if (name != "covariance.csv" or has_cov) and not exists(run_dir / name):  # .csv or .parquet
            raise FileNotFoundError(f"report: required file {run_dir / name} is missing (Monte Carlo directory)")
    epochs = _read_csv(run_dir / "mc_epochs.csv", EPOCH_COLUMNS)
    runs = _read_csv(run_dir / "mc_runs.csv", RUN_COLUMNS)
    nis = _read_csv(run_dir / "mc_nis.csv", _nis_columns(summary))
    if summary["outages"]:
        outs = _read_csv(run_dir / "mc_outages.csv", OUTAGE_COLUMNS)
    else:  # no outage: the file holds the header only
        outs = pd.DataFrame(columns=list(OUTAGE_COLUMNS), dtype=float)
    cov = _read_csv(run_dir / "covariance.csv", COV_COLUMNS) if has_cov else None
    if len(runs) != int(summary["runs"]):
        raise ReportError(f"report: {run_dir / 'mc_runs.csv'} has {len(runs)} runs, summary.json says {summary['runs']}")
    if cov is not None and (len(cov) != len(epochs) or not np.allclose(cov["t_s"], epochs["t_s"])):
        raise ReportError(f"report: {run_dir / 'covariance.csv'} is not on the grid of mc_epochs.csv")
    return MonteCarloData(run_dir, summary, epochs, runs, outs, nis, cov, int(max_points))


# ---------------------------------------------------------------------------------- the table
def _row(section, quantity, unit, statistic, value, key) -> dict:
    return {"section": section, "quantity": quantity, "unit": unit, "statistic": statistic, "value": value,
            "key": key}


def montecarlo_rows(summary: dict) -> list[dict]:
    """The summary table, one row per number, each straight from summary.json; ``key`` is its
    JSON path (``a.b[0]``). These are the rows of ``<stem>_montecarlo.csv`` and of the summary
    page."""
    rows = []
    lo, hi = summary["rms_over_sd"]["band95"]
    rows.append(_row("rms_over_sd", "95 % band of RMS / σ, lower", "", "value", lo, "rms_over_sd.band95[0]"))
    rows.append(_row("rms_over_sd", "95 % band of RMS / σ, upper", "", "value", hi, "rms_over_sd.band95[1]"))
    pc = summary["rms_over_sd"]["per_component"]
    for c in COMPONENT_NAMES:
        for st in RATIO_KEYS:
            rows.append(_row("rms_over_sd", f"RMS error / filter σ, {LABEL[c]}", "", st, pc[c][st],
                             f"rms_over_sd.per_component.{c}.{st}"))
    if "covariance" in summary:
        cov = summary["covariance"]
        for c in COMPONENT_NAMES:
            rows.append(_row("covariance", f"covariance-analysis σ / filter σ, {LABEL[c]}", "", "mean",
                             cov["aided_cov_sd_over_filter_sd"][c]["mean"],
                             f"covariance.aided_cov_sd_over_filter_sd.{c}.mean"))
            for st in ("final", "mean"):
                rows.append(_row("covariance", f"free-inertial MC RMS / covariance σ, {LABEL[c]}", "", st,
                                 cov["free_mc_rms_over_cov_sd"][c][st], f"covariance.free_mc_rms_over_cov_sd.{c}.{st}"))
    for p, label in NEES_PARTS:
        a = summary["anees"][p]
        for st, v, key in (("dof", a["dof"], "dof"), ("mean", a["mean"], "mean"),
                           ("band low", a["bounds95"][0], "bounds95[0]"), ("band high", a["bounds95"][1], "bounds95[1]"),
                           ("frac_epochs_in_band", a["frac_epochs_in_band"], "frac_epochs_in_band"),
                           ("epochs", a["epochs"], "epochs")):
            rows.append(_row("anees", f"ANEES, {label}", "", st, v, f"anees.{p}.{key}"))
    for s, n in summary["nis"].items():
        for st, v, key in (("dim", n["dim"], "dim"), ("mean", n["mean"], "mean"),
                           ("band low", n["bounds95_overall"][0], "bounds95_overall[0]"),
                           ("band high", n["bounds95_overall"][1], "bounds95_overall[1]"),
                           ("frac_epochs_in_band", n["frac_epochs_in_band"], "frac_epochs_in_band"),
                           ("count", n["count"], "count")):
            rows.append(_row("nis", f"NIS, {NIS_SENSORS.get(s, s)}", "", st, v, f"nis.{s}.{key}"))
    dist = summary["runs_distribution"]
    for key, label, unit in RUN_ROWS:
        if key in dist:
            for st in DIST_STATS:
                rows.append(_row("runs", label, unit, st, dist[key][st], f"runs_distribution.{key}.{st}"))
    for i, o in enumerate(summary["outages"]):
        name = f"Outage {i + 1} ({fmt(o['duration_s'])} s at {fmt(o['start_s'])} s)"
        for what, k in (("horizontal", "hor"), ("vertical", "ver")):
            for st in ("mean", "rms", "max"):
                rows.append(_row("outages", f"{name}: {what} drift", "m", st, o[f"{k}_drift_m"][st],
                                 f"outages[{i}].{k}_drift_m.{st}"))
            rows.append(_row("outages", f"{name}: {what} drift", "m", "filter σ", o[f"filter_sd_{k}_drift_m"],
                             f"outages[{i}].filter_sd_{k}_drift_m"))
            rows.append(_row("outages", f"{name}: {what} drift", "", "rms / σ", o[f"{k}_drift_rms_over_sd"],
                             f"outages[{i}].{k}_drift_rms_over_sd"))
        for st in RECONVERGE_STATS:
            rows.append(_row("outages", f"{name}: time to reconverge", "s", st, o["reconverge_s"][st],
                             f"outages[{i}].reconverge_s.{st}"))
        rows.append(_row("outages", f"{name}: runs not reconverged", "", "count", o["runs_not_reconverged"],
                         f"outages[{i}].runs_not_reconverged"))
    return rows


def write_montecarlo_table(summary: dict, pdf_path: Path, write=atomic_write) -> Path:
    """``<stem>_montecarlo.csv`` beside the PDF: the rows of :func:`montecarlo_rows`, each value
    as in summary.json (shortest round-trip repr; integers stay integers, null is empty)."""
    path = Path(f"{pdf_path.with_suffix('')}_montecarlo.csv")
    df = pd.DataFrame(montecarlo_rows(summary), columns=list(CSV_COLUMNS), dtype=object)
    write(path, lambda tmp: df.to_csv(tmp, index=False, lineterminator="\n"))
    return path


# ---------------------------------------------------------------------------------- the verdict
def _consistency(mean, lo, hi) -> str:
    if mean is None or not math.isfinite(float(mean)):
        return "of unknown consistency"
    return "optimistic" if mean > hi else "pessimistic" if mean < lo else "consistent"


def _pct(x: float) -> str:
    return f"{100 * x:.0f} %" if abs(100 * x) >= 1 else f"{100 * x:.2g} %"


def _sigma_words(label: str, r: float) -> str:
    """'yaw σ pessimistic by 11 % (RMS/σ 0.89)'."""
    word = "optimistic" if r > 1 else "pessimistic"
    return f"{label} σ {word} by {_pct(abs(r - 1))} (RMS/σ {fmt(r)})"


def montecarlo_verdict(summary: dict) -> str:
    """One paragraph in plain words, generated from the Monte Carlo summary.json."""
    n = summary["runs"]
    lo, hi = summary["rms_over_sd"]["band95"]
    an = summary["anees"]
    a = an["nees"]
    word = _consistency(a["mean"], *a["bounds95"])
    where = {"consistent": "inside", "optimistic": "above", "pessimistic": "below"}.get(word, "against")
    parts_txt = ", ".join(f"{w} {fmt(an[p]['mean'])}" for p, w in (("nees_pos", "position"), ("nees_vel", "velocity"),
                                                                  ("nees_att", "attitude")))
    b3 = an["nees_pos"]["bounds95"]
    out = [f"Over {n} runs the filter is {word}: ANEES {fmt(a['mean'])} {where} [{fmt(a['bounds95'][0])}, "
           f"{fmt(a['bounds95'][1])}] for 9 states ({parts_txt} against [{fmt(b3[0])}, {fmt(b3[1])}])."]
    pc = summary["rms_over_sd"]["per_component"]
    means = {c: pc[c]["mean"] for c in COMPONENT_NAMES if pc[c]["mean"] is not None}

    def span(names):
        v = [means[c] for c in names if c in means]
        return f"between {fmt(min(v))} and {fmt(max(v))}" if v else "not available"

    pv = COMPONENT_NAMES[:6]
    out.append(f"Time-averaged RMS error / σ is {span(pv)} for position and velocity and {span(COMPONENT_NAMES[6:])} "
               f"for attitude (95 % band for {n} runs [{fmt(lo)}, {fmt(hi)}]).")
    outside = [c for c, r in means.items() if not lo <= r <= hi]
    if outside:
        out.append("Outside the band: " + "; ".join(_sigma_words(LABEL[c], means[c]) for c in outside) + ".")
    if means:
        worst = max(means, key=lambda c: abs(means[c] - 1))
        if worst not in outside:
            dev = abs(means[worst] - 1)
            out.append(f"Largest deviation: {_sigma_words(LABEL[worst], means[worst])}." if dev >= 0.03 else
                       f"Every σ is within {_pct(max(dev, 0.0))} of the Monte Carlo RMS.")
    frac = [pc[c]["frac_epochs_in_band"] for c in COMPONENT_NAMES if pc[c]["frac_epochs_in_band"] is not None]
    if frac:
        out.append(f"{_pct(min(frac))} to {_pct(max(frac))} of the epochs lie inside the band, per component.")
    nis = summary["nis"]
    if nis:
        items, bad = [], []
        for s, d in nis.items():
            items.append(f"{NIS_SENSORS.get(s, s)} {fmt(d['mean'])} ({d['dim']} expected)")
            blo, bhi = d["bounds95_overall"]
            if d["mean"] is None or not blo <= d["mean"] <= bhi:
                bad.append(f"{NIS_SENSORS.get(s, s)} outside [{fmt(blo)}, {fmt(bhi)}]")
        out.append("Mean NIS: " + ", ".join(items) + ("; " + "; ".join(bad) + "." if bad else
                                                      ", each inside its 95 % band."))
    cov = summary.get("covariance")
    if cov:
        ac = cov["aided_cov_sd_over_filter_sd"]
        dev = max(max(abs(ac[c]["max"] - 1), abs(ac[c]["min"] - 1)) for c in COMPONENT_NAMES)
        fr = [cov["free_mc_rms_over_cov_sd"][c]["mean"] for c in COMPONENT_NAMES]
        fr = [x for x in fr if x is not None]
        txt = (f"The covariance analysis reproduces the filter σ within {_pct(dev)} after the first "
               f"{fmt(cov['skip_first_s'])} s")
        if fr:
            inside = sum(lo <= x <= hi for x in fr)
            txt += (f"; the free-inertial Monte Carlo RMS over its free σ averages {fmt(min(fr))} to {fmt(max(fr))} "
                    f"({inside} of {len(fr)} components inside the band)")
        out.append(txt + ".")
    d = summary["runs_distribution"]
    ah, fh, fd = d["aided_hor_final_m"], d["free_hor_final_m"], d["free_drift_nmi_per_h"]
    out.append(f"Final horizontal error: aided median {fmt(ah['median'])} m (95th percentile {fmt(ah['p95'])} m), "
               f"free-inertial median {fmt(fh['median'])} m (95th percentile {fmt(fh['p95'])} m, drift "
               f"{fmt(fd['median'])} NM/h median).")
    outs = summary["outages"]
    if outs:
        shown = outs if len(outs) <= 3 else [max(outs, key=lambda o: o["hor_drift_m"]["rms"])]
        txt = []
        for o in shown:
            txt.append(f"{'after' if len(outs) <= 3 else 'worst, after'} the {fmt(o['duration_s'])} s GPS outage at "
                       f"{fmt(o['start_s'])} s the horizontal drift is {fmt(o['hor_drift_m']['rms'])} m RMS against a "
                       f"filter σ of {fmt(o['filter_sd_hor_drift_m'])} m (ratio {fmt(o['hor_drift_rms_over_sd'])}), "
                       f"the vertical {fmt(o['ver_drift_m']['rms'])} m against {fmt(o['filter_sd_ver_drift_m'])} m")
        s = "; ".join(txt)
        out.append(s[0].upper() + s[1:] + ".")
    return " ".join(out)


# ---------------------------------------------------------------------------------- helpers
def _t(mc: MonteCarloData, df):
    scale, label = time_scale(mc.duration_s)
    return df["t_s"].to_numpy() / scale, scale, label


def _xlim(ax, mc: MonteCarloData, scale: float) -> None:
    t = mc.epochs["t_s"].to_numpy()
    ax.set_xlim(t[0] / scale, t[-1] / scale)


def _log_limits(ax, *series, decades: float = 5.0) -> None:
    """Log y limits showing every positive value, at most ``decades`` below the largest."""
    v = np.concatenate([np.asarray(s, float).ravel() for s in series])
    v = v[np.isfinite(v) & (v > 0)]
    if not v.size:
        return
    top = float(v.max())
    bottom = max(float(v.min()), top * 10.0 ** -decades)
    ax.set_ylim(bottom / 1.6, top * 1.8)


def _positive(y):
    y = np.asarray(y, float)
    return np.where(y > 0, y, np.nan)


def _legend_axes(fig, spec, axes, ncol):
    """One legend, in its own axis-off row, for the panels ``axes`` (which draw the same items):
    the labelled artists of all panels, each label once, in the order they were drawn."""
    handles, labels = [], []
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    lax = fig.add_subplot(spec)
    lax.set_axis_off()
    lax.legend(handles, labels, loc="center", ncol=ncol, frameon=False, fontsize=7.5, handlelength=2.2,
               columnspacing=1.6)
    return lax


def _cap(text: str) -> str:
    return text[:1].upper() + text[1:]


def _finish_log_axis(ax, mc, scale, series, decades, ylabel, xlabel, title) -> None:
    """Log y axis spanning ``decades`` of the series, the flight's time range, labels, title."""
    ax.set_yscale("log")
    plain_log(ax)
    _log_limits(ax, *series, decades=decades)
    _xlim(ax, mc, scale)
    ax.set_ylabel(ylabel)
    ax.set_xlabel(xlabel)
    ax.set_title(title, loc="left", fontsize=8)


def _band_ylim(ax, lo, hi, values, pad, top=1.0) -> None:
    """y limits that hold the band [lo, hi] and the finite values, padded by pad x the span
    below (floored at 0) and top x that above."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    ylo = min(lo, float(v.min()) if v.size else lo)
    yhi = max(hi, float(v.max()) if v.size else hi)
    p = pad * (yhi - ylo)
    ax.set_ylim(max(0.0, ylo - p), yhi + top * p)


def _int_counts(ax) -> None:
    ax.yaxis.set_major_locator(ticker.MaxNLocator(integer=True))


# ---------------------------------------------------------------------------------- 1 cover
@styled
def mc_cover(mc: MonteCarloData) -> Figure:
    s = mc.summary
    fig, x0, y = cover_header("irsfusion Monte Carlo report", s["scenario"], s.get("description"))
    y -= 0.006
    a, b = s["seeds"]
    otxt = outages_text(mc.outages)
    meta = [("runs", f"{s['runs']}"), ("seeds", f"{a}–{b} (run i has seed {s['seed']} + i)"),
            ("replay", str(s["replay"])),
            ("error model", ERROR_MODEL_TEXT.get(s["error_model"], str(s["error_model"]))),
            ("output grid", f"every {fmt(s['decimate_s'])} s, {s['epochs']} epochs"
                            f" ({fmt(mc.duration_s)} s)"),
            ("GPS outages", otxt),
            ("covariance", "covariance analysis of the same model on the same grid" if "covariance" in s
             else "no covariance analysis in this campaign"),
            ("software", f"irsfusion {s['version']}")]
    if s.get("created"):
        meta.append(("created", str(s["created"])))
    for k, v in meta:
        _wrapped(fig, x0, y, k, 30, 8.5, fontweight="bold")
        y = _wrapped(fig, x0 + 0.13, y, v, 92, 8.5) + 0.001
    y = _wrapped(fig, x0, y - 0.014, "Verdict", 30, 11, fontweight="bold") - 0.008
    y_top = y
    y = _wrapped(fig, x0 + 0.012, y, montecarlo_verdict(s), 100, 9.5)
    fig.patches.append(FancyBboxPatch(
        (x0 - 0.002, y + 0.001), 0.864, y_top - y + 0.002, boxstyle="round,pad=0.008", transform=fig.transFigure,
        facecolor="#eef3fa", edgecolor="#9db4d6", lw=0.8, zorder=-1))
    lo, hi = mc.band
    y = _wrapped(fig, x0, y - 0.022, "How to read the statistics", 60, 11, fontweight="bold") - 0.004
    notes = [
        f"RMS error / σ: at each epoch, the RMS over the {s['runs']} runs of the aided error over the quadratic mean "
        f"of the filter's 1σ; 1 for an honest filter. Its 95 % band is 1 ± 1.96/√(2N) = [{fmt(lo)}, {fmt(hi)}] "
        "(relative spread of a sample RMS of N Gaussian errors); neighbouring epochs are correlated, so the fraction "
        "of epochs inside the band fluctuates more than a binomial 95 %. Above 1: σ optimistic; below 1: pessimistic.",
        "ANEES: the mean over the runs of the NEES at each GPS epoch, inside [χ²(0.025, Nn)/N, χ²(0.975, Nn)/N] for n "
        "states (Bar-Shalom, Li & Kirubarajan 2001, Sec. 5.4.2). NIS: the mean over runs and fixes per grid interval, "
        "band χ²(p, md)/m for m values of dimension d.",
        "Covariance analysis: the filter's own error model propagated along the truth (no sampling); its aided σ "
        "should equal the filter σ, its free σ the free-inertial Monte Carlo RMS.",
        "Attitude errors are the error angles of the chosen model (north, east, down components), drawn in degrees.",
    ]
    for t in notes:
        y = _wrapped(fig, x0 + 0.012, y, "•  " + t, 118, 8, color="0.15") - 0.002
    # time-averaged ratio per component at a glance
    h = min(0.27, y - 0.11)
    ax = fig.add_axes((x0 + 0.05, 0.075, 0.80, h))
    pc = s["rms_over_sd"]["per_component"]
    x = np.arange(len(COMPONENT_NAMES))
    ax.axhspan(lo, hi, color=GPS, alpha=0.13, lw=0, label=f"95 % band for {s['runs']} runs [{fmt(lo)}, {fmt(hi)}]")
    ax.axhline(1.0, color=TRUTH, lw=0.8, ls=":", label="ideal 1")
    m = np.array([np.nan if pc[c]["mean"] is None else pc[c]["mean"] for c in COMPONENT_NAMES], float)
    ax.plot(x - 0.12, m, "o", color=AIDED, ms=6, label="aided RMS / filter σ, time average", zorder=4)
    vals = [m]
    cov = s.get("covariance")
    if cov:
        fm = np.array([np.nan if cov["free_mc_rms_over_cov_sd"][c]["mean"] is None else
                       cov["free_mc_rms_over_cov_sd"][c]["mean"] for c in COMPONENT_NAMES], float)
        ax.plot(x + 0.12, fm, "s", color=FREE, ms=5, label="free-inertial RMS / covariance σ, time average", zorder=4)
        vals.append(fm)
    _band_ylim(ax, lo, hi, np.concatenate(vals), 0.15, top=2.2)
    ax.set_xticks(x, [SHORT[c] for c in COMPONENT_NAMES])
    ax.set_xlim(-0.6, len(x) - 0.4)
    ax.set_xlabel("error component (position N/E/D, velocity N/E/D, attitude N/E/D)")
    ax.set_ylabel("RMS error / σ")
    ax.set_title("RMS error / σ per component, time-averaged (summary.json)", loc="left")
    ax.legend(loc="upper center", ncol=2, fontsize=6.8)
    ax.grid(False, axis="x")
    return fig


# ---------------------------------------------------------------------------------- 2 summary
def _by(rows):
    d = {}
    for r in rows:
        d.setdefault((r["section"], r["quantity"]), {})[r["statistic"]] = r["value"]
    return d


@styled
def mc_summary_page(mc: MonteCarloData) -> Figure:
    s = mc.summary
    fig = page("Monte Carlo summary")
    rows = montecarlo_rows(s)
    by = _by(rows)
    has_cov = "covariance" in s
    n_out = len(s["outages"])
    n_runs_rows = sum(k in s["runs_distribution"] for k, *_ in RUN_ROWS)
    heights = [9 + 2, 4 + 1.6, len(s["nis"]) + 1.6 if s["nis"] else 0, n_runs_rows + 1.6, 3 * n_out + 2 if n_out else 0]
    heights = [h for h in heights if h]
    gs = fig.add_gridspec(len(heights), 1, height_ratios=heights)
    k = 0
    lo, hi = s["rms_over_sd"]["band95"]
    ax = fig.add_subplot(gs[k])
    k += 1
    body = []
    for c in COMPONENT_NAMES:
        d = by[("rms_over_sd", f"RMS error / filter σ, {LABEL[c]}")]
        row = [_cap(LABEL[c])] + [fmt(d[st]) for st in RATIO_KEYS]
        if has_cov:
            cs = by[("covariance", f"covariance-analysis σ / filter σ, {LABEL[c]}")]
            fs = by[("covariance", f"free-inertial MC RMS / covariance σ, {LABEL[c]}")]
            row += [fmt(cs["mean"]), fmt(fs["final"]), fmt(fs["mean"])]
        body.append(row)
    head = ["component", "RMS / σ\ntime mean", "RMS / σ\nmin", "RMS / σ\nmax", "epochs\nin band", "runs in\n±3σ"]
    widths = [0.16] + [0.105] * 5
    if has_cov:
        head += ["cov. σ /\nfilter σ", "free RMS /\ncov. σ, end", "free RMS /\ncov. σ, mean"]
        widths += [0.105] * 3
    draw_table(ax, head, body, widths, fontsize=7.5, header_lines=2,
               title=f"RMS error / σ per component; 95 % band for {s['runs']} runs [{fmt(lo)}, {fmt(hi)}]")
    ax = fig.add_subplot(gs[k])
    k += 1
    body = []
    for p, label in NEES_PARTS:
        d = by[("anees", f"ANEES, {label}")]
        body.append([_cap(label), fmt(d["dof"]), fmt(d["mean"]), fmt(d["band low"]), fmt(d["band high"]),
                     fmt(d["frac_epochs_in_band"]), fmt(d["epochs"]),
                     _consistency(d["mean"], d["band low"], d["band high"])])
    draw_table(ax, ["ANEES", "dof", "mean", "band low", "band high", "epochs in band", "GPS epochs", "verdict"], body,
               [0.28, 0.06, 0.1, 0.1, 0.1, 0.13, 0.11, 0.12], fontsize=7.5,
               title="ANEES (mean NEES over the runs per GPS epoch), time mean against the 95 % χ² band")
    if s["nis"]:
        ax = fig.add_subplot(gs[k])
        k += 1
        body = []
        for sn in mc.sensors:
            d = by[("nis", f"NIS, {NIS_SENSORS.get(sn, sn)}")]
            body.append([_cap(NIS_SENSORS.get(sn, sn)), fmt(d["dim"]), fmt(d["mean"]), fmt(d["band low"]),
                         fmt(d["band high"]), fmt(d["frac_epochs_in_band"]), fmt(d["count"]),
                         _consistency(d["mean"], d["band low"], d["band high"])])
        draw_table(ax, ["NIS", "dim", "mean", "band low", "band high", "intervals in band", "fixes", "verdict"], body,
                   [0.28, 0.06, 0.1, 0.1, 0.1, 0.13, 0.11, 0.12], fontsize=7.5,
                   title="NIS per sensor, mean over all runs and fixes against its overall 95 % χ² band")
    ax = fig.add_subplot(gs[k])
    k += 1
    body = []
    for key, label, unit in RUN_ROWS:
        if key in s["runs_distribution"]:
            d = by[("runs", label)]
            body.append([label, unit] + [fmt(d[st]) for st in DIST_STATS])
    draw_table(ax, ["per-run figure", "unit", "median", "95th pct.", "mean", "max"], body,
               [0.44, 0.08, 0.12, 0.12, 0.12, 0.12], fontsize=7.5,
               title=f"Distribution over the {s['runs']} runs (mc_runs.csv)")
    if n_out:
        ax = fig.add_subplot(gs[k])
        body = []
        for i, o in enumerate(s["outages"]):
            name = f"Outage {i + 1} ({fmt(o['duration_s'])} s at {fmt(o['start_s'])} s)"
            for what in ("horizontal", "vertical"):
                d = by[("outages", f"{name}: {what} drift")]
                body.append([f"{i + 1}", f"{what} drift (m)", fmt(d["mean"]), fmt(d["rms"]), fmt(d["max"]),
                             fmt(d["filter σ"]), fmt(d["rms / σ"])])
            d = by[("outages", f"{name}: time to reconverge")]
            nr = by[("outages", f"{name}: runs not reconverged")]["count"]
            body.append([f"{i + 1}", f"reconverge time (s): median, p95, max; {nr} runs not reconverged",
                         fmt(d["median"]), fmt(d["p95"]), fmt(d["max"]), "–", "–"])
        draw_table(ax, ["outage", "quantity", "mean", "RMS", "max", "filter σ", "RMS / σ"], body,
                   [0.07, 0.45, 0.09, 0.09, 0.09, 0.1, 0.11], ["c", "l", "r", "r", "r", "r", "r"], fontsize=7.5,
                   title="GPS outage drift at the outage end over the runs, against the filter σ there")
    return fig


# ---------------------------------------------------------------------------------- 3-5 RMS vs sigma
def _rms_page(mc: MonteCarloData, group: str) -> Figure:
    s = mc.summary
    fig = page(f"RMS error vs σ: {group}")
    ep, cov = mc.epochs, mc.covariance
    t, scale, tlabel = _t(mc, ep)
    mp = mc.max_points
    n = mc.n_runs
    pc = s["rms_over_sd"]["per_component"]
    gs = fig.add_gridspec(8, 1, height_ratios=[0.13, 1, 1, 1, 0.13, 1, 1, 1])
    axes = [fig.add_subplot(gs[k]) for k in (1, 2, 3, 5, 6, 7)]
    for i, (c, label, unit, f) in enumerate(GROUPS[group]):
        ax = axes[i]
        rms, sd = ep[f"rms_{c}"].to_numpy() * f, ep[f"sd_{c}"].to_numpy() * f
        plot_line(ax, t, _positive(rms), mp, color=AIDED, lw=1.1, label=f"aided Monte Carlo RMS ({n} runs)")
        plot_line(ax, t, _positive(sd), mp, color=TRUTH, ls="--", lw=1.0, label="filter σ (quadratic mean)")
        series = [rms, sd]
        sub = f"RMS/σ {fmt(pc[c]['mean'])} (time mean)"
        if cov is not None:
            cs = cov[f"aided_sd_{c}"].to_numpy() * f
            plot_line(ax, t, _positive(cs), mp, color=BARO, ls=":", lw=1.8, label="covariance-analysis σ")
            series.append(cs)
            sub += f", covariance σ / filter σ {fmt(s['covariance']['aided_cov_sd_over_filter_sd'][c]['mean'])}"
        shade_outages(ax, mc.outages, scale)
        _finish_log_axis(ax, mc, scale, series, 3, f"{label} ({unit})", tlabel, f"{_cap(label)}, GPS/baro-aided: {sub}")
    for i, (c, label, unit, f) in enumerate(GROUPS[group]):
        ax = axes[3 + i]
        fr = ep[f"free_rms_{c}"].to_numpy() * f
        plot_line(ax, t, _positive(fr), mp, color=FREE, lw=1.1, label=f"free-inertial Monte Carlo RMS ({n} runs)")
        series = [fr]
        sub = ""
        if cov is not None:
            cf = cov[f"free_sd_{c}"].to_numpy() * f
            plot_line(ax, t, _positive(cf), mp, color=TRUTH, ls="--", lw=1.0, label="covariance-analysis free σ")
            series.append(cf)
            fc = s["covariance"]["free_mc_rms_over_cov_sd"][c]
            sub = f": RMS / covariance σ {fmt(fc['final'])} at the end, {fmt(fc['mean'])} time mean"
        _finish_log_axis(ax, mc, scale, series, 4, f"{label} ({unit})", tlabel, f"{_cap(label)}, free-inertial{sub}")
    _legend_axes(fig, gs[0], axes[:3], ncol=4)
    _legend_axes(fig, gs[4], axes[3:], ncol=2)
    return fig


@styled
def mc_position(mc: MonteCarloData) -> Figure:
    return _rms_page(mc, "position")


@styled
def mc_velocity(mc: MonteCarloData) -> Figure:
    return _rms_page(mc, "velocity")


@styled
def mc_attitude(mc: MonteCarloData) -> Figure:
    return _rms_page(mc, "attitude")


# ---------------------------------------------------------------------------------- 6 ratio
@styled
def mc_ratio(mc: MonteCarloData) -> Figure:
    s = mc.summary
    fig = page("RMS error / σ over time")
    ep, cov = mc.epochs, mc.covariance
    t, scale, tlabel = _t(mc, ep)
    lo, hi = mc.band
    n = mc.n_runs
    pc = s["rms_over_sd"]["per_component"]
    gs = fig.add_gridspec(4, 3, height_ratios=[0.22, 1, 1, 1])
    axes = []
    for i, (c, label, unit, _f) in enumerate(COMPONENTS):
        ax = fig.add_subplot(gs[1 + i // 3, i % 3])
        axes.append(ax)
        ax.axhspan(lo, hi, color=GPS, alpha=0.14, lw=0, label=f"95 % band for {n} runs [{fmt(lo)}, {fmt(hi)}]")
        ax.axhline(1.0, color=TRUTH, lw=0.8, ls=":", label="ideal 1")
        r = ep[f"ratio_{c}"].to_numpy()
        plot_line(ax, t, r, mc.max_points, color=AIDED, lw=1.0, label="aided: MC RMS / filter σ")
        vals = [r]
        if cov is not None:
            cf = cov[f"free_sd_{c}"].to_numpy()
            with np.errstate(invalid="ignore", divide="ignore"):
                rf = np.where(cf > 0, ep[f"free_rms_{c}"].to_numpy() / cf, np.nan)
            plot_line(ax, t, rf, mc.max_points, color=FREE, lw=0.8, alpha=0.8,
                      label="free-inertial: MC RMS / covariance free σ")
            vals.append(rf)
        shade_outages(ax, mc.outages, scale)
        _band_ylim(ax, lo, hi, np.concatenate(vals), 0.1)
        _xlim(ax, mc, scale)
        ax.set_xlabel(tlabel)
        ax.set_ylabel("RMS / σ")
        ax.set_title(f"{_cap(label)}\nmean {fmt(pc[c]['mean'])}, {100 * pc[c]['frac_epochs_in_band']:.0f} % in band",
                     loc="left", fontsize=8)
    _legend_axes(fig, gs[0, :], axes, ncol=3)
    return fig


# ---------------------------------------------------------------------------------- 7 ANEES
def _gap_line(ax, t, v, mp, **kw):
    """Plot the finite samples of v, broken where the sampling gap exceeds 3x the median step."""
    ok = np.isfinite(v)
    tg, vg = _with_gaps(t[ok], v[ok])
    return plot_line(ax, tg, vg, mp, **kw)


@styled
def mc_anees(mc: MonteCarloData) -> Figure:
    s = mc.summary
    fig = page("Filter consistency: ANEES")
    ep = mc.epochs
    t, scale, tlabel = _t(mc, ep)
    gs = fig.add_gridspec(5, 1, height_ratios=[0.16, 1, 1, 1, 1])
    axes = [fig.add_subplot(gs[k]) for k in range(1, 5)]
    for ax, (p, label) in zip(axes, NEES_PARTS):
        a = s["anees"][p]
        lo, hi = a["bounds95"]
        dof = a["dof"]
        v = ep[f"a{p}"].to_numpy()
        ax.axhspan(lo, hi, color=GPS, alpha=0.13, lw=0, label=f"95 % band of the mean of {mc.n_runs} χ²(dof) values")
        ax.axhline(dof, color=GPS, lw=0.8, ls=":", label="expected: the dof")
        _gap_line(ax, t, v, mc.max_points, color=AIDED, lw=0.8, marker=".", ms=1.5, label="ANEES per GPS epoch")
        if a["mean"] is not None:
            ax.axhline(a["mean"], color=REJECT, lw=0.9, ls="--", label="time mean (summary.json)")
        shade_outages(ax, mc.outages, scale)
        _band_ylim(ax, lo, hi, v, 0.12)
        _xlim(ax, mc, scale)
        ax.set_ylabel(f"ANEES ({dof} dof)")
        ax.set_xlabel(tlabel)
        frac = a["frac_epochs_in_band"]
        ftxt = "n/a" if frac is None else f"{100 * frac:.1f} %"
        ax.set_title(f"ANEES, {label}: time mean {fmt(a['mean'])} in band [{fmt(lo)}, {fmt(hi)}] → "
                     f"{_consistency(a['mean'], lo, hi)}\n{ftxt} of the {a['epochs']} GPS epochs inside the band",
                     loc="left", fontsize=8)
    _legend_axes(fig, gs[0], axes, ncol=3)
    return fig


# ---------------------------------------------------------------------------------- 8 NIS
@styled
def mc_nis(mc: MonteCarloData) -> Figure:
    s = mc.summary
    fig = page("Filter consistency: NIS per sensor")
    sensors = mc.sensors
    nis = mc.nis
    t, scale, tlabel = _t(mc, nis)
    nrow = max(len(sensors), 3)
    gs = fig.add_gridspec(nrow + 1, 1, height_ratios=[0.16] + [1] * nrow)
    axes = [fig.add_subplot(gs[1 + k]) for k in range(len(sensors))]
    for ax, sn in zip(axes, sensors):
        d = s["nis"][sn]
        dim = d["dim"]
        name = NIS_SENSORS.get(sn, sn)
        m = nis[f"nis_{sn}_mean"].to_numpy()
        lo, hi = nis[f"nis_{sn}_lo"].to_numpy(), nis[f"nis_{sn}_hi"].to_numpy()
        ok = np.isfinite(m)
        tg, mg, log, hig = _with_gaps(t[ok], m[ok], lo[ok], hi[ok])
        ax.fill_between(tg, log, hig, color=GPS, alpha=0.14, lw=0, label="95 % band per interval")
        ax.axhline(dim, color=GPS, lw=0.8, ls=":", label="expected: the dimension")
        plot_line(ax, tg, mg, mc.max_points, color=AIDED, lw=0.8,
                  label=f"mean NIS over the runs and the fixes of each {fmt(mc.summary['decimate_s'])} s interval")
        ax.axhline(d["mean"], color=REJECT, lw=0.9, ls="--", label="overall mean (summary.json)")
        shade_outages(ax, mc.outages, scale)
        fin = np.concatenate([m[ok], lo[ok], hi[ok]])
        fin = fin[np.isfinite(fin)]
        ylo, yhi = (float(fin.min()), float(fin.max())) if fin.size else (0.0, 2.0 * dim)
        pad = 0.12 * (yhi - ylo)
        ax.set_ylim(max(0.0, ylo - pad), yhi + 1.5 * pad)
        _xlim(ax, mc, scale)
        ax.set_ylabel(f"NIS ({dim} dof)")
        ax.set_xlabel(tlabel)
        blo, bhi = d["bounds95_overall"]
        ax.set_title(f"NIS, {name} ({dim} dof): overall mean {fmt(d['mean'])} of {d['count']} fixes in band "
                     f"[{fmt(blo)}, {fmt(bhi)}] → {_consistency(d['mean'], blo, bhi)}\n"
                     f"{100 * d['frac_epochs_in_band']:.1f} % of the intervals inside their band", loc="left", fontsize=8)
    _legend_axes(fig, gs[0], axes, ncol=3)
    return fig


# ---------------------------------------------------------------------------------- 9 distributions
def _bins(x: np.ndarray) -> np.ndarray:
    x = x[np.isfinite(x)]
    if not x.size or float(np.ptp(x)) == 0.0:
        c = float(x[0]) if x.size else 0.0
        return np.array([c - 0.5, c + 0.5]) if c == 0 else np.array([c * 0.95, c * 1.05])
    nb = int(np.clip(np.ceil(2.0 * x.size ** (1 / 3)), 5, 30))  # Rice rule
    return np.linspace(float(x.min()), float(x.max()), nb + 1)


def _headroom(rows: int) -> float:
    """y range over the tallest bar, so that the legend (upper right, three lines) clears the
    bars: the shorter the panels (more rows on the page), the more room it takes."""
    return 1.2 + 0.12 * rows


def _hist(ax, x, color, label):
    x = np.asarray(x, float)
    ax.hist(x[np.isfinite(x)], bins=_bins(x), color=color, alpha=0.55, edgecolor=color, lw=0.6, label=label)
    _int_counts(ax)
    ax.grid(False, axis="x")


def _final_hist(ax, mc: MonteCarloData, key, title, xlabel, color, headroom: float):
    d = mc.summary["runs_distribution"][key]
    unit = xlabel[xlabel.rfind("(") + 1:-1]
    _hist(ax, mc.runs[key].to_numpy(), color, f"{mc.n_runs} runs")
    ax.axvline(d["median"], color=TRUTH, ls="--", lw=1.1, label=f"median {fmt(d['median'])} {unit}")
    ax.axvline(d["p95"], color=REJECT, ls=":", lw=1.5, label=f"95th percentile {fmt(d['p95'])} {unit}")
    x0, x1 = ax.get_xlim()
    ax.set_xlim(x0, x1 + 0.04 * (x1 - x0))
    top = ax.get_ylim()[1]
    ax.set_ylim(0, top * headroom)  # room for the legend above the bars
    ax.set_title(title, loc="left", fontsize=8)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("runs")
    ax.legend(loc="upper right", fontsize=6.5, framealpha=1.0)


def _outage_hists(fig, spec_row, mc: MonteCarloData, j: int, headroom: float):
    o = mc.summary["outages"][j]
    rows = mc.outage_rows[mc.outage_rows["outage"] == j]
    for k, (key, what) in enumerate((("hor", "horizontal"), ("ver", "vertical"))):
        ax = fig.add_subplot(spec_row[k])
        x = rows[f"{key}_drift_m"].to_numpy()
        _hist(ax, x, AIDED if key == "hor" else BARO, f"{len(x)} runs")
        sd, rms = o[f"filter_sd_{key}_drift_m"], o[f"{key}_drift_m"]["rms"]
        ax.axvline(sd, color=TRUTH, ls="--", lw=1.1, label=f"filter σ {fmt(sd)} m (quadratic mean)")
        ax.axvline(rms, color=REJECT, ls=":", lw=1.5, label=f"RMS {fmt(rms)} m")
        ax.set_xlim(0, max(float(np.nanmax(x)) if x.size else 0.0, sd, rms) * 1.1)
        ax.set_ylim(0, ax.get_ylim()[1] * headroom)
        ax.set_title(f"Outage {j + 1} ({fmt(o['duration_s'])} s at {fmt(o['start_s'])} s): {what} drift\n"
                     f"RMS / σ {fmt(o[f'{key}_drift_rms_over_sd'])}", loc="left", fontsize=8)
        ax.set_xlabel(f"{what} drift at the outage end (m)" if key == "hor" else "|down| drift at the outage end (m)")
        ax.set_ylabel("runs")
        ax.legend(loc="upper right", fontsize=6.5, framealpha=1.0)


@styled
def mc_distributions(mc: MonteCarloData) -> Figure:
    fig = page("Distributions over the runs")
    nout = min(len(mc.summary["outages"]), OUTAGES_ON_FIRST_PAGE)
    gs = fig.add_gridspec(2 + max(nout, 1), 2)
    for i, item in enumerate(FINAL_HISTS):
        _final_hist(fig.add_subplot(gs[i // 2, i % 2]), mc, *item, headroom=_headroom(2 + max(nout, 1)))
    for j in range(nout):
        _outage_hists(fig, [gs[2 + j, 0], gs[2 + j, 1]], mc, j, _headroom(2 + max(nout, 1)))
    if not nout:
        ax = fig.add_subplot(gs[2, :])
        ax.set_axis_off()
        ax.text(0.0, 0.8, "No GPS outage in this scenario: no outage drift.", transform=ax.transAxes, fontsize=9)
    return fig


@styled
def mc_outage_drift(mc: MonteCarloData, first: int) -> Figure:
    """Further outages (``first`` ... ``first + OUTAGES_PER_PAGE - 1``), one row each."""
    outs = list(range(first, min(first + OUTAGES_PER_PAGE, len(mc.summary["outages"]))))
    fig = page(f"GPS outage drift over the runs (outages {outs[0] + 1}–{outs[-1] + 1})")
    gs = fig.add_gridspec(OUTAGES_PER_PAGE, 2)
    for r, j in enumerate(outs):
        _outage_hists(fig, [gs[r, 0], gs[r, 1]], mc, j, _headroom(OUTAGES_PER_PAGE))
    return fig


# ---------------------------------------------------------------------------------- registry
MC_PAGES: tuple[Page, ...] = (
    Page("irsfusion Monte Carlo report", mc_cover),
    Page("Monte Carlo summary", mc_summary_page),
    Page("RMS error vs σ: position", mc_position),
    Page("RMS error vs σ: velocity", mc_velocity),
    Page("RMS error vs σ: attitude", mc_attitude),
    Page("RMS error / σ over time", mc_ratio),
    Page("Filter consistency: ANEES", mc_anees),
    Page("Filter consistency: NIS per sensor", mc_nis, lambda mc: bool(mc.summary["nis"])),
    Page("Distributions over the runs", mc_distributions),
)


def montecarlo_pages_for(mc: MonteCarloData) -> list[Page]:
    """The pages of a campaign: :data:`MC_PAGES` and one page per further five outages."""
    pages = [p for p in MC_PAGES if p.when(mc)]
    n = len(mc.summary["outages"])
    for first in range(OUTAGES_ON_FIRST_PAGE, n, OUTAGES_PER_PAGE):
        last = min(first + OUTAGES_PER_PAGE, n)
        pages.append(Page(f"GPS outage drift over the runs (outages {first + 1}–{last})",
                          functools.partial(mc_outage_drift, first=first)))
    return pages


# ---------------------------------------------------------------------------------- build
def montecarlo_metadata(mc: MonteCarloData) -> dict:
    """Fixed PDF metadata (no dates), as :func:`~irsfusion.report.build.pdf_metadata`."""
    s = mc.summary
    meta = pdf_metadata(mc)
    meta["Title"] = f"irsfusion Monte Carlo report: {s['scenario']}"
    meta["Subject"] = f"{s['runs']} runs, seeds {s['seeds'][0]}-{s['seeds'][1]}, {s['error_model']} error model"
    return meta


def build_montecarlo_figures(mc: MonteCarloData) -> list:
    """All page figures of a campaign, in order, each with its footer."""
    s = mc.summary
    selected = montecarlo_pages_for(mc)
    created = f"  ·  {s['created']}" if s.get("created") else ""
    figs = []
    with style():
        for i, p in enumerate(selected, 1):
            fig = p.build(mc)
            footer(fig, f"irsfusion {s['version']}  ·  Monte Carlo {s['scenario']}  ·  {s['runs']} runs, seeds "
                        f"{s['seeds'][0]}–{s['seeds'][1]}  ·  {s['error_model']} model{created}"
                        f"  ·  page {i} / {len(selected)}")
            figs.append(fig)
    return figs


def build_montecarlo_report(run_dir, pdf_path, *, max_points: int = 5000) -> list[Path]:
    """Build the PDF report of an ``irsfusion montecarlo`` output directory.

    Writes ``pdf_path`` and, beside it, ``<stem>_montecarlo.csv`` (the summary table, full
    precision, columns :data:`CSV_COLUMNS`). Returns the paths written (PDF first). Raises
    ``FileNotFoundError`` or :class:`~irsfusion.report.ReportError` naming the file when the
    directory lacks something the report needs; nothing is written in that case."""
    mc = load_montecarlo(run_dir, max_points=max_points)
    pdf_path = write_pdf(pdf_path, build_montecarlo_figures(mc), montecarlo_metadata(mc))
    return [pdf_path, write_montecarlo_table(mc.summary, pdf_path)]
