"""The data of the Monte Carlo report (:mod:`.montecarlo_pages`): what it reads from an
``irsfusion montecarlo`` directory (:data:`MC_FILES`, :func:`load_montecarlo`, the summary.json
contract), the rows of ``<stem>_montecarlo.csv`` (:func:`montecarlo_rows`) and the verdict in
plain words (:func:`montecarlo_verdict`). Every number printed in a table comes unchanged from
summary.json."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..catalog import MEASUREMENTS
from ..outputs import atomic_write
from .data import ReportError, read_csv, read_summary, require
from .style import AIDED, FREE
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
NIS_SENSORS = {m.name: m.phrase for m in MEASUREMENTS.values()}  # the measurement registry


def nis_phrase(summary: dict, sensor: str) -> str:
    """A NIS sensor's phrase: the package's (:data:`NIS_SENSORS`), a user sensor's from the
    campaign's summary.json (``nis.<sensor>.phrase``, its ``Sensor.infos``), else its name."""
    return NIS_SENSORS.get(sensor) or (summary.get("nis", {}).get(sensor) or {}).get("phrase") or sensor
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
    smoothed_epochs: pd.DataFrame | None = None  # mc_smoothed_epochs.csv (montecarlo --smooth)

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
    require(summary, SUMMARY_TOP, "", path)
    if summary["kind"] != KIND:
        raise ReportError(f"report: {path}: kind is {summary['kind']!r}, not {KIND!r}")
    r = summary["rms_over_sd"]
    require(r, ("band95", "per_component"), "rms_over_sd", path)
    require(r["per_component"], COMPONENT_NAMES, "rms_over_sd.per_component", path)
    for c in COMPONENT_NAMES:
        require(r["per_component"][c], RATIO_KEYS, f"rms_over_sd.per_component.{c}", path)
    require(summary["anees"], tuple(p for p, _ in NEES_PARTS), "anees", path)
    for p, _ in NEES_PARTS:
        require(summary["anees"][p], ANEES_KEYS, f"anees.{p}", path)
    for s, d in summary["nis"].items():
        require(d, NIS_KEYS, f"nis.{s}", path)
    require(summary["runs_distribution"], tuple(k for k, *_ in FINAL_HISTS), "runs_distribution", path)
    for k, d in summary["runs_distribution"].items():
        require(d, DIST_STATS, f"runs_distribution.{k}", path)
    for i, o in enumerate(summary["outages"]):
        require(o, OUTAGE_KEYS, f"outages[{i}]", path)
        for k in ("hor_drift_m", "ver_drift_m"):
            require(o[k], ("mean", "rms", "max"), f"outages[{i}].{k}", path)
        require(o["reconverge_s"], DIST_STATS, f"outages[{i}].reconverge_s", path)
    if "covariance" in summary:
        cov = summary["covariance"]
        require(cov, COV_KEYS, "covariance", path)
        require(cov["aided_cov_sd_over_filter_sd"], COMPONENT_NAMES, "covariance.aided_cov_sd_over_filter_sd", path)
        require(cov["free_mc_rms_over_cov_sd"], COMPONENT_NAMES, "covariance.free_mc_rms_over_cov_sd", path)
        for c in COMPONENT_NAMES:
            require(cov["aided_cov_sd_over_filter_sd"][c], ("mean", "min", "max"),
                     f"covariance.aided_cov_sd_over_filter_sd.{c}", path)
            require(cov["free_mc_rms_over_cov_sd"][c], ("final", "mean", "frac_epochs_in_band"),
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
    epochs = read_csv(run_dir / "mc_epochs.csv", EPOCH_COLUMNS)
    runs = read_csv(run_dir / "mc_runs.csv", RUN_COLUMNS)
    nis = read_csv(run_dir / "mc_nis.csv", _nis_columns(summary))
    if summary["outages"]:
        outs = read_csv(run_dir / "mc_outages.csv", OUTAGE_COLUMNS)
    else:  # no outage: the file holds the header only
        outs = pd.DataFrame(columns=list(OUTAGE_COLUMNS), dtype=float)
    cov = read_csv(run_dir / "covariance.csv", COV_COLUMNS) if has_cov else None
    if len(runs) != int(summary["runs"]):
        raise ReportError(f"report: {run_dir / 'mc_runs.csv'} has {len(runs)} runs, summary.json says {summary['runs']}")
    if cov is not None and (len(cov) != len(epochs) or not np.allclose(cov["t_s"], epochs["t_s"])):
        raise ReportError(f"report: {run_dir / 'covariance.csv'} is not on the grid of mc_epochs.csv")
    sm = None
    if "smoothed" in summary:
        if not (run_dir / "mc_smoothed_epochs.csv").is_file():
            raise FileNotFoundError(f"report: required file {run_dir / 'mc_smoothed_epochs.csv'} is missing "
                                    "(summary.json has a 'smoothed' block)")
        sm = read_csv(run_dir / "mc_smoothed_epochs.csv", ("t_s",) + tuple(
            f"{k}_{c}" for c in COMPONENT_NAMES for k in ("rms", "sd", "ratio")) + tuple(f"a{p}" for p, _ in NEES_PARTS))
    return MonteCarloData(run_dir, summary, epochs, runs, outs, nis, cov, int(max_points), sm)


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
            rows.append(_row("nis", f"NIS, {nis_phrase(summary, s)}", "", st, v, f"nis.{s}.{key}"))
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
def consistency_word(mean, lo, hi) -> str:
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
    word = consistency_word(a["mean"], *a["bounds95"])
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
            items.append(f"{nis_phrase(summary, s)} {fmt(d['mean'])} ({d['dim']} expected)")
            blo, bhi = d["bounds95_overall"]
            if d["mean"] is None or not blo <= d["mean"] <= bhi:
                bad.append(f"{nis_phrase(summary, s)} outside [{fmt(blo)}, {fmt(bhi)}]")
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
