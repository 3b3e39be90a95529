"""The report's tables and words: summary rows, outage rows, sensor-spec rows and the verdict.

Every number comes from ``summary.json`` unchanged; :func:`fmt` is the one formatter the PDF uses
(four significant digits, integers in full) and the CSV files carry the full double.
"""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd

from ..columns import FLOAT_FORMAT

# (components key, label, unit); the components table C of summary.json
COMPONENT_ROWS = (
    ("north_m", "North position", "m"),
    ("east_m", "East position", "m"),
    ("down_m", "Down position", "m"),
    ("horizontal_m", "Horizontal position", "m"),
    ("vertical_m", "Vertical position", "m"),
    ("vn_mps", "North velocity", "m/s"),
    ("ve_mps", "East velocity", "m/s"),
    ("vd_mps", "Down velocity", "m/s"),
    ("roll_deg", "Roll", "deg"),
    ("pitch_deg", "Pitch", "deg"),
    ("yaw_deg", "Yaw", "deg"),
)
# (S key, label, unit): norms that the components table does not hold
NORM_ROWS = (
    ("velocity_error_mps", "Velocity error norm", "m/s"),
    ("attitude_error_deg", "Attitude error angle", "deg"),
)
SCALAR_ROWS = (
    ("cep50_m", "Horizontal CEP50", "m"),
    ("r95_m", "Horizontal R95", "m"),
    ("drift_nmi_per_h", "Radial drift rate (free-inertial)", "NM/h"),
    ("duration_s", "Duration", "s"),
)
# figures that mean something for the free-inertial solution only: an aided error does not grow
# with time, so a drift rate (final radial error / duration) of it describes nothing
FREE_ONLY = ("drift_nmi_per_h",)
STAT_LABELS = {"rms": "RMS", "max": "max", "final": "final"}
SUMMARY_CSV_COLUMNS = ("quantity", "unit", "statistic", "free", "aided", "key")
OUTAGE_CSV_COLUMNS = ("outage", "start_s", "duration_s", "end_s", "hor_err_end_m", "ver_err_end_m", "reconverge_s")


def fmt(x) -> str:
    """The PDF's number format: 4 significant digits; integers (and |x| >= 1e4) without exponent."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int):
        return str(x)
    x = float(x)
    if x == 0:
        return "0"
    if 1e4 <= abs(x) < 1e9:
        return f"{x:.0f}"
    return f"{x:.4g}"


def summary_rows(summary: dict) -> list[dict]:
    """The summary table, one row per (quantity, statistic), values straight from summary.json.
    ``key`` is the JSON path with ``{run}`` standing for free / aided."""
    rows = []
    comp = summary["components"]
    for key, label, unit in COMPONENT_ROWS:
        for st in ("rms", "max", "final"):
            rows.append({"quantity": f"{label} error", "unit": unit, "statistic": st,
                         "free": comp["free"][key][st], "aided": comp["aided"][key][st],
                         "key": f"components.{{run}}.{key}.{st}"})
    for key, label, unit in NORM_ROWS:
        for st in ("rms", "max", "final"):
            rows.append({"quantity": label, "unit": unit, "statistic": st,
                         "free": summary["free"][key][st], "aided": summary["aided"][key][st],
                         "key": f"{{run}}.{key}.{st}"})
    for key, label, unit in SCALAR_ROWS:
        rows.append({"quantity": label, "unit": unit, "statistic": "value",
                     "free": summary["free"][key], "aided": None if key in FREE_ONLY else summary["aided"][key],
                     "key": f"{{run}}.{key}"})
    a = summary["aided"]
    for label, value, key in (
        ("Mean NEES", a["nees_mean"], "aided.nees_mean"),
        ("NEES degrees of freedom", a["nees_dof"], "aided.nees_dof"),
        ("Fraction of errors within 3 sigma", a["frac_within_3sigma"], "aided.frac_within_3sigma"),
        ("GPS epochs accepted", a["gps_accepted"], "aided.gps_accepted"),
        ("GPS epochs rejected", a["gps_rejected"], "aided.gps_rejected"),
        ("Baro epochs accepted", a["baro_accepted"], "aided.baro_accepted"),
        ("Baro epochs rejected", a["baro_rejected"], "aided.baro_rejected"),
    ):
        rows.append({"quantity": label, "unit": "", "statistic": "value", "free": None, "aided": value, "key": key})
    rows += input_rows(summary)
    return rows


def input_rows(summary: dict) -> list[dict]:
    """A recorded run's dropped and repaired input (issues 16, 17): the rows the console prints,
    values straight from summary.json (``input.imu``, ``input.gps``, ``aided.resets``); none for
    a simulated run."""
    if summary.get("kind") != "run":
        return []
    inp = summary.get("input") or {}
    imu, gps = inp.get("imu") or {}, inp.get("gps") or {}
    br = imu.get("bridged") or {}
    a = summary.get("aided") or {}
    found = [
        ("IMU rows dropped (non-finite)", imu.get("dropped_nonfinite"), "input.imu.dropped_nonfinite"),
        ("IMU first non-finite row (file line)", imu.get("first_nonfinite_line"), "input.imu.first_nonfinite_line"),
        ("IMU duplicate time stamps dropped", imu.get("duplicates"), "input.imu.duplicates"),
        ("IMU gaps bridged", br.get("gaps"), "input.imu.bridged.gaps"),
        ("IMU outlier samples bridged (range)", br.get("outliers_range"), "input.imu.bridged.outliers_range"),
        ("IMU outlier samples bridged (GNSS velocity)", br.get("outliers_gnss"), "input.imu.bridged.outliers_gnss"),
        ("IMU transients kept (screened, not contradicted)", (imu.get("imu_transients_kept") or {}).get("count"),
         "input.imu.imu_transients_kept.count"),
        ("GPS fixes dropped (implausible accuracy)", gps.get("implausible_sd"), "input.gps.implausible_sd"),
        ("GPS fixes dropped (held)", gps.get("dropped_held"), "input.gps.dropped_held"),
        ("GPS fixes dropped (quality flag)", gps.get("dropped_quality"), "input.gps.dropped_quality"),
        ("Filter resets (gate-health recovery)", a.get("resets"), "aided.resets"),
    ]
    return [{"quantity": label, "unit": "", "statistic": "value", "free": None, "aided": value, "key": key}
            for label, value, key in found if value is not None]


def outage_rows(summary: dict) -> list[dict]:
    rows = []
    for i, o in enumerate(summary["outage_stats"], 1):
        rows.append({"outage": i, "start_s": o["start_s"], "duration_s": o["duration_s"],
                     "end_s": float(o["start_s"]) + float(o["duration_s"]),
                     "hor_err_end_m": o["hor_err_end_m"], "ver_err_end_m": o["ver_err_end_m"],
                     "reconverge_s": o["reconverge_s"]})
    return rows


def _write_csv(rows: list[dict], columns, path: Path, write) -> Path:
    df = pd.DataFrame(rows, columns=list(columns))
    write(path, lambda tmp: df.to_csv(tmp, index=False, float_format=FLOAT_FORMAT, lineterminator="\n"))
    return path


def write_tables(summary: dict, pdf_path: Path, write) -> list[Path]:
    """``<stem>_summary.csv`` and ``<stem>_outages.csv`` beside the PDF (full precision)."""
    stem = pdf_path.with_suffix("")
    return [
        _write_csv(summary_rows(summary), SUMMARY_CSV_COLUMNS, Path(f"{stem}_summary.csv"), write),
        _write_csv(outage_rows(summary), OUTAGE_CSV_COLUMNS, Path(f"{stem}_outages.csv"), write),
    ]


# ---------------------------------------------------------------- sensor specifications
_UNIT_SUFFIXES = (
    ("_ppm_per_dps", "ppm/(deg/s)"), ("_dph_rt_h", "deg/h/√h"), ("_ug_rt_h", "µg/√h"),
    ("_deg_rt_h", "deg/√h"), ("_mps_rt_h", "m/s/√h"), ("_m_rt_h", "m/√h"), ("_dph", "deg/h"),
    ("_dps", "deg/s"), ("_ug", "µg"), ("_ppm", "ppm"), ("_urad", "µrad"), ("_rad", "rad"),
    ("_mps", "m/s"), ("_hpa", "hPa"), ("_hz", "Hz"), ("_deg", "deg"), ("_m", "m"), ("_s", "s"), ("_k", "K"),
)
_WORDS = {
    "gm": "GM", "rw": "random walk", "arw": "ARW", "vrw": "VRW", "instab": "instability",
    "asym": "asymmetry", "nonlin": "nonlinearity", "quant": "quantization", "misalign": "misalignment",
    "sigma": "σ", "tau": "τ", "h": "horizontal", "v": "vertical", "vel": "velocity", "qnh": "QNH",
    "temp": "temperature", "accel": "accel", "gyro": "gyro",
}


def spec_label(key: str) -> tuple[str, str]:
    """``gyro_bias_gm_sigma_dph`` -> (``gyro bias GM σ``, ``deg/h``)."""
    unit = ""
    for suf, u in _UNIT_SUFFIXES:
        if key.endswith(suf):
            key, unit = key[: -len(suf)], u
            break
    return " ".join(_WORDS.get(w, w) for w in key.split("_")), unit


def _nonzero(v) -> bool:
    if isinstance(v, (list, tuple)):
        return any(_nonzero(x) for x in v)
    if isinstance(v, str):
        return v != ""
    if v is None:
        return False
    return bool(v)


def spec_value(v) -> str:
    if isinstance(v, (list, tuple)):
        if len(v) and all(x == v[0] for x in v):
            return f"{spec_value(v[0])} (each axis)"
        return " / ".join(spec_value(x) for x in v)
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, float)):
        return fmt(v)
    return str(v)


def spec_rows(*specs: dict) -> list[list[str]]:
    """Rows (label, unit, value per spec) of the fields non-zero in at least one spec, in the order
    they first appear; ``name`` and ``source`` are left to the caption."""
    keys: list[str] = []
    for s in specs:
        keys += [k for k in s if k not in keys and k not in ("name", "source")]
    rows = []
    for k in keys:
        vals = [s.get(k) for s in specs]
        if not any(_nonzero(v) for v in vals):
            continue
        label, unit = spec_label(k)
        rows.append([label, unit] + ["–" if v is None else spec_value(v) for v in vals])
    return rows


# ---------------------------------------------------------------- the verdict
def _duration(s: float) -> str:
    if s >= 3600:
        return f"{s / 3600:.3g} h"
    if s >= 120:
        return f"{s / 60:.3g} min"
    return f"{s:.3g} s"


def epoch_band(dof: int) -> tuple[float, float]:
    """The per-epoch 95 % chi-square band of a NEES with ``dof`` states (evaluation.nees_epoch_band)."""
    from ..chisquare import nees_epoch_band

    return nees_epoch_band(dof)


def nees_in_band(summary: dict, health=None) -> dict | None:
    """The NEES epochs (``filter_health.csv``) against the per-epoch band
    (:func:`irsfusion.evaluation.nees_in_epoch_band`); None without epochs or without the table."""
    if health is None or "nees" not in getattr(health, "columns", ()) or len(health) == 0:
        return None
    from ..chisquare import nees_in_epoch_band

    return nees_in_epoch_band(health["nees"].to_numpy(float), int(summary["aided"].get("nees_dof") or 9))


# a single run's epochs are time-correlated (the error states are Gauss-Markov and random-walk
# processes: successive NEES values share most of their error), so the band of the *mean* NEES,
# chi2(m dof)/m for m independent epochs, is far too narrow: on the default flight the mean NEES
# of four seeds spans 6.85-9.90 against that band's 8.86-9.14, while the 50- and 100-run Monte
# Carlo ANEES are inside theirs. An effective sample size from the NEES autocorrelation (Geyer's
# initial positive sequence) gave 18-75 epochs of 3,450 and still labelled two seeds of four
# "pessimistic" -- the spread across seeds shows it overestimates the independent information
# (about 9 effective epochs per hour). So one run gets no consistency label from its mean: it
# reports the fraction of epochs inside the per-epoch band (descriptive) and points to the Monte
# Carlo ANEES, the test. Only a gross departure -- most epochs outside on one side, which no
# correlation makes likely for a consistent filter -- is named, as a hint to confirm.
GROSS_FRACTION = 0.5


def consistency(summary: dict, health=None) -> str:
    """A single run's consistency phrase, never a verdict from a test assuming independent epochs
    (see GROSS_FRACTION): the fraction of GPS epochs whose NEES is inside the per-epoch 95 % band
    and the pointer to the Monte Carlo test; a hint when most epochs are above (σ understated) or
    below (σ overstated) the band."""
    a = summary["aided"]
    m = a.get("nees_mean")
    if m is None or not math.isfinite(float(m)):
        return "not evaluated (no GPS epoch)"
    b = nees_in_band(summary, health)
    if b is None:
        return "see the NEES page; a Monte Carlo campaign tests it"
    if b["above"] > GROSS_FRACTION:
        return (f"σ likely understated: NEES above the per-epoch 95 % band at {100 * b['above']:.0f} % of the epochs "
                "(confirm with a Monte Carlo campaign)")
    if b["below"] > GROSS_FRACTION:
        return (f"σ likely overstated: NEES below the per-epoch 95 % band at {100 * b['below']:.0f} % of the epochs "
                "(confirm with a Monte Carlo campaign)")
    return f"{100 * b['inside']:.1f} % of the epochs in the per-epoch 95 % band; a Monte Carlo campaign tests it"


def _ratio(x: float) -> str:
    """A ratio in words: 2 significant digits below 100, a whole number (thousands separated) above."""
    return f"{x:.2g}" if x < 100 else f"{x:,.0f}"


def verdict(summary: dict, health=None) -> str:
    """One paragraph in plain words, generated from summary.json (and the NEES epochs of
    ``filter_health.csv`` when given)."""
    f, a = summary["free"], summary["aided"]
    fh, ah = f["horizontal_error_m"], a["horizontal_error_m"]
    fv, av = f["vertical_error_m"], a["vertical_error_m"]
    parts = [
        f"Over {_duration(f['duration_s'])} the free-inertial solution drifts {fmt(f['drift_nmi_per_h'])} NM/h "
        f"(horizontal error {fmt(fh['final'])} m at the end, {fmt(fh['rms'])} m RMS); its vertical channel is "
        f"unaided (no baro: it diverges), {fmt(fv['rms'])} m RMS."
    ]
    ratio = fh["rms"] / ah["rms"] if ah["rms"] else math.inf
    better = f", {_ratio(ratio)} times smaller than free-inertial" if math.isfinite(ratio) and ratio >= 1 else ""
    has_baro = bool((summary.get("specs") or {}).get("baro")) or a.get("baro_accepted", 0) + a.get("baro_rejected", 0) > 0
    parts.append(
        f"{'GPS/baro' if has_baro else 'GPS'} aiding keeps the horizontal error at {fmt(ah['rms'])} m RMS (max {fmt(ah['max'])} m){better}, "
        f"and the vertical at {fmt(av['rms'])} m RMS."
    )
    stats = summary["outage_stats"]
    if stats:
        worst = max(stats, key=lambda o: o["hor_err_end_m"])
        rec = [o["reconverge_s"] for o in stats]
        n = len(stats)
        txt = (f"Across {n} GPS outage{'s' if n > 1 else ''} the aided horizontal error grows to at most "
               f"{fmt(worst['hor_err_end_m'])} m (after the {fmt(worst['duration_s'])} s outage at {fmt(worst['start_s'])} s)")
        if all(r is not None and math.isfinite(float(r)) for r in rec):
            longest = max(float(r) for r in rec)
            txt += (" and is back below twice its pre-outage RMS at the first fix after GPS returns." if longest == 0
                    else f" and is back below twice its pre-outage RMS within {fmt(longest)} s of GPS returning.")
        else:
            txt += f"; {sum(r is None or not math.isfinite(float(r)) for r in rec)} outage(s) did not reconverge."
        parts.append(txt)
    b = nees_in_band(summary, health)
    if a.get("nees_mean") is None or not math.isfinite(float(a["nees_mean"])):
        parts.append("No GPS epoch: the NEES is not evaluated.")
    else:
        inband = (f"the NEES is inside the per-epoch 95 % χ²({b['dof']}) band at {100 * b['inside']:.1f} % of the "
                  f"{b['n']} GPS epochs (95 % expected), " if b is not None else "")
        hint = ""
        if b is not None and max(b["above"], b["below"]) > GROSS_FRACTION:
            hint = f" Here {consistency(summary, health)}."
        parts.append(
            f"Filter consistency, single run: {inband}mean NEES {fmt(a['nees_mean'])} for {fmt(a['nees_dof'])} states; "
            f"{100 * a['frac_within_3sigma']:.1f} % of the error components lie within ±3σ (99.7 % expected). "
            "Successive epochs are correlated, so one run cannot test consistency: a Monte Carlo campaign does "
            f"(irsfusion montecarlo, ANEES).{hint}"
        )
    parts.append(
        f"GPS: {a['gps_accepted']} epochs accepted, {a['gps_rejected']} rejected"
        + (f"; baro: {a['baro_accepted']} accepted, {a['baro_rejected']} rejected." if has_baro else "; no baro.")
    )
    return " ".join(parts)
