"""Reading an ``irsfusion compare`` output directory for the report, and decimation for plotting.

Only the columns the pages draw are parsed (``pandas.read_csv(usecols=...)``). A missing file, a
missing column or a missing ``summary.json`` key raises :class:`ReportError` (a ``ValueError``)
or ``FileNotFoundError`` naming the path, so a broken run directory fails before any page is drawn.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..columns import BARO_COLUMNS, ERROR_COLUMNS, GPS_COLUMNS, INNOVATION_COLUMNS, SD_COLUMNS

POS_COLUMNS = ("t_s", "lat_deg", "lon_deg", "alt_m")
AXES = ("x", "y", "z")
GYRO_BIAS = tuple(f"gyro_bias_{a}_dph" for a in AXES)
GYRO_BIAS_TRUE = tuple(f"gyro_bias_true_{a}_dph" for a in AXES)
GYRO_BIAS_SD = tuple(f"sd_gyro_bias_{a}_dph" for a in AXES)
ACCEL_BIAS = tuple(f"accel_bias_{a}_ug" for a in AXES)
ACCEL_BIAS_TRUE = tuple(f"accel_bias_true_{a}_ug" for a in AXES)
ACCEL_BIAS_SD = tuple(f"sd_accel_bias_{a}_ug" for a in AXES)
BARO_BIAS = ("baro_bias_m", "baro_bias_true_m", "sd_baro_bias_m")
BIAS_COLUMNS = GYRO_BIAS + GYRO_BIAS_TRUE + GYRO_BIAS_SD + ACCEL_BIAS + ACCEL_BIAS_TRUE + ACCEL_BIAS_SD + BARO_BIAS
HEALTH_COLUMNS = ("t_s", "nees", "nees_pos", "nees_vel", "nees_att")

# file name -> columns the report reads; None marks summary.json
REQUIRED_FILES: dict[str, tuple[str, ...] | None] = {
    "summary.json": None,
    "truth.csv": POS_COLUMNS,
    "free.csv": POS_COLUMNS + ERROR_COLUMNS,
    "aided.csv": POS_COLUMNS + ERROR_COLUMNS + SD_COLUMNS + BIAS_COLUMNS,
    "innovations.csv": INNOVATION_COLUMNS,
    "filter_health.csv": HEALTH_COLUMNS,
}
# measurements: drawn when present (a scenario may fly without baro or GPS)
OPTIONAL_FILES: dict[str, tuple[str, ...]] = {"gps.csv": GPS_COLUMNS, "baro.csv": BARO_COLUMNS}

STATS = ("rms", "max", "final")
S_KEYS = ("horizontal_error_m", "vertical_error_m", "velocity_error_mps", "attitude_error_deg")
S_SCALARS = ("drift_nmi_per_h", "cep50_m", "r95_m", "duration_s")
C_KEYS = ("north_m", "east_m", "down_m", "horizontal_m", "vertical_m", "vn_mps", "ve_mps", "vd_mps",
          "roll_deg", "pitch_deg", "yaw_deg")
AIDED_EXTRA = ("nees_mean", "nees_dof", "nees_bounds95", "frac_within_3sigma",
               "gps_accepted", "gps_rejected", "baro_accepted", "baro_rejected")
SUMMARY_TOP = ("scenario", "description", "seed", "version", "error_model", "created", "specs",
               "outages", "free", "aided", "components", "outage_stats")
OUTAGE_KEYS = ("start_s", "duration_s", "hor_err_end_m", "ver_err_end_m", "reconverge_s")
THESIS_SCENARIO = "thesis_tab_iv1"


class ReportError(ValueError):
    """The run directory does not hold what the report needs (the message names file and key)."""


@dataclass(frozen=True)
class RunData:
    """Everything the pages draw, read once from a run directory."""

    run_dir: Path
    summary: dict
    truth: pd.DataFrame
    free: pd.DataFrame
    aided: pd.DataFrame
    innovations: pd.DataFrame
    health: pd.DataFrame
    gps: pd.DataFrame | None = None
    baro: pd.DataFrame | None = None
    max_points: int = 5000
    smoothed: pd.DataFrame | None = None  # smoothed.csv (compare/run --smooth)

    @property
    def outages(self) -> list[tuple[float, float]]:
        """GPS outage windows as (start_s, end_s)."""
        return [(float(s), float(s) + float(d)) for s, d in self.summary["outages"]]

    @property
    def is_thesis(self) -> bool:
        return self.summary["scenario"] == THESIS_SCENARIO

    @property
    def duration_s(self) -> float:
        t = self.truth["t_s"].to_numpy()
        return float(t[-1] - t[0]) if t.size else 0.0


def _text_problem(path: Path) -> str:
    """Why a CSV is garbled or cut ('' when it looks whole): not UTF-8 text, NUL bytes, or a last
    line without its line end (the writer always ends the file with one: a cut file)."""
    raw = path.read_bytes()
    nl = b"\n"
    if b"\x00" in raw:
        return f"line {raw.count(nl, 0, raw.find(bytes(1))) + 1}: a NUL byte (binary data, not CSV text)"
    try:
        raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        return f"line {raw.count(nl, 0, exc.start) + 1}: byte 0x{raw[exc.start]:02x} is not UTF-8 text (garbled file)"
    if raw and not raw.endswith(nl):
        return (f"line {raw.count(nl) + 1}: the last line has no line end: the file is truncated (cut while being "
                "written or copied)")
    return ""


def _bad_cell(path: Path, columns) -> str:
    """The first line and column of a cell that is not a number (only on the error path)."""
    import csv

    with path.open(newline="") as fh:
        rd = csv.reader(fh)
        header = [h.strip() for h in next(rd)]
        idx = {c: header.index(c) for c in columns if c != "sensor"}
        for row in rd:
            if len(row) != len(header):
                return f"line {rd.line_num}: {len(row)} fields, the header has {len(header)}"
            for c, i in idx.items():
                cell = row[i].strip()
                try:
                    float(cell) if cell else None
                except ValueError:
                    return f"line {rd.line_num}, column {c!r}: not a number: {cell[:40]!r}"
    return "unreadable"


def read_csv(path: Path, columns: tuple[str, ...]) -> pd.DataFrame:
    """The ``columns`` of table ``name.csv``, or of ``name.parquet`` when the run wrote Parquet
    (``--format parquet``: the same columns); a CSV that is garbled or cut is refused with its line."""
    from ..tablefile import columns_of, locate

    path = locate(path)
    if not path.is_file():
        raise FileNotFoundError(f"report: required file {path} is missing")
    if path.suffix == ".csv":
        bad = _text_problem(path)
        if bad:
            raise ReportError(f"report: {path}: {bad}")
    header = [h.strip() for h in columns_of(path)]
    if path.stem == "innovations":  # a user measurement's innov_<name>_<i> columns (outputs.innovation_frame)
        columns = tuple(columns) + tuple(h for h in header
                                         if h.startswith(("innov_", "sd_innov_")) and h not in columns)
    missing = [c for c in columns if c not in header]
    if missing:
        raise ReportError(f"report: {path} lacks column(s) {', '.join(missing)}")
    dtypes = {c: (str if c == "sensor" else float) for c in columns}
    if path.suffix == ".csv":
        try:
            df = pd.read_csv(path, usecols=list(columns), dtype=dtypes)
        except (ValueError, pd.errors.ParserError):
            raise ReportError(f"report: {path}: {_bad_cell(path, columns)}") from None
    else:
        from ..tablefile import read_table

        df = read_table(path, columns, dtypes)
    if df.empty:
        raise ReportError(f"report: {path} has no data rows")
    return df[list(columns)]


def check_spans(frames: dict, summary: dict, run_dir: Path) -> None:
    """Truncation that leaves whole lines: a simulated run's truth, free and aided tables must
    reach the end of the run (summary ``free.duration_s``, to within one output interval), hold
    the rows their time span and step imply, and gps.csv must reach the last GPS epoch outside
    the outages. Recorded-log runs (``kind = "run"``) are checked for missing rows only, and not
    their truth.csv: the user's own reference may have gaps (the run counts them)."""
    dur = summary["free"].get("duration_s")
    rate = summary.get("output_rate_hz")
    if not isinstance(dur, (int, float)) or not math.isfinite(dur):
        return
    simulated = summary.get("kind") != "run"
    step = 1.0 / rate if isinstance(rate, (int, float)) and rate > 0 else None
    for name in ("truth.csv", "free.csv", "aided.csv"):
        df = frames.get(name)
        if df is None or len(df) < 2:
            continue
        if name == "truth.csv" and not simulated:  # a recorded reference as given may have gaps (the walk's
            continue  # RTK-fixed epochs: the float ones left out); the run counts them (truth_gap_excluded)
        t = df["t_s"].to_numpy()
        dt = float(np.median(np.diff(t)))
        span = float(t[-1] - t[0])
        expect = int(round(span / dt)) + 1 if dt > 0 else len(t)
        if len(t) < expect - max(2, expect // 1000):
            raise ReportError(f"report: {run_dir / name}: {len(t)} data rows where its time span {t[0]:.6g}..{t[-1]:.6g} s "
                              f"at a {dt:.6g} s step implies {expect}: rows are missing (a damaged file)")
        if simulated and step is not None and span < dur - step - 1e-6:
            raise ReportError(f"report: {run_dir / name}: ends at t = {t[-1]:.6g} s (line {len(t) + 1}) but the run lasts "
                              f"{dur:.6g} s (summary.json free.duration_s): the file is truncated")
    gps = frames.get("gps.csv")
    g = summary.get("specs", {}).get("gps") if isinstance(summary.get("specs"), dict) else None
    if simulated and gps is not None and len(gps) and isinstance(g, dict) and isinstance(g.get("rate_hz"), (int, float)):
        r = float(g["rate_hz"])
        epochs = np.arange(1, int(np.floor(dur * r + 1e-9)) + 1) / r
        for o in summary.get("outages", []):
            epochs = epochs[~((epochs >= float(o[0])) & (epochs < float(o[0]) + float(o[1])))]
        t_last = float(gps["t_s"].iloc[-1])
        if len(epochs) and t_last < epochs[-1] - 1.5 / r:  # more than the last epoch missing (fix times may jitter)
            raise ReportError(f"report: {run_dir / 'gps.csv'}: the last fix is at t = {t_last:.6g} s (line {len(gps) + 1}) "
                              f"but the receiver ({r:g} Hz) delivers fixes until {epochs[-1]:.6g} s: the file is truncated")


def require(d, keys, where: str, path: Path):
    if not isinstance(d, dict):
        raise ReportError(f"report: {path}: '{where}' must be an object")
    missing = [k for k in keys if k not in d]
    if missing:
        raise ReportError(f"report: {path} lacks key(s) {', '.join(f'{where}.{k}' if where else k for k in missing)}")


def check_summary(summary: dict, path: Path) -> None:
    """Raise ReportError naming the first missing key of the summary.json contract."""
    require(summary, SUMMARY_TOP, "", path)
    for run in ("free", "aided"):
        require(summary[run], S_KEYS + S_SCALARS + (AIDED_EXTRA if run == "aided" else ()), run, path)
        for k in S_KEYS:
            require(summary[run][k], STATS, f"{run}.{k}", path)
        require(summary["components"], ("free", "aided"), "components", path)
        require(summary["components"][run], C_KEYS, f"components.{run}", path)
        for k in C_KEYS:
            require(summary["components"][run][k], STATS, f"components.{run}.{k}", path)
    for i, o in enumerate(summary["outage_stats"]):
        require(o, OUTAGE_KEYS, f"outage_stats[{i}]", path)
    require(summary["specs"], ("imu", "filter_imu", "gps", "baro"), "specs", path)


def read_summary(run_dir, what: str = "run directory") -> tuple[Path, Path, dict]:
    """(run_dir, path of summary.json, its content); errors name the directory or the file."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise FileNotFoundError(f"report: {what} {run_dir} does not exist")
    spath = run_dir / "summary.json"
    if not spath.is_file():
        raise FileNotFoundError(f"report: required file {spath} is missing")
    try:
        return run_dir, spath, json.loads(spath.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ReportError(f"report: {spath} is not valid JSON: {exc}") from None
    except UnicodeDecodeError as exc:
        raise ReportError(f"report: {spath}: byte 0x{exc.object[exc.start]:02x} at offset {exc.start} is not UTF-8 text "
                          "(a garbled file)") from None


def check_own_files(run_dir, names) -> None:
    """Refuse report inputs that are not the files the run wrote: a folder with a manifest
    (outdir.MANIFEST: size and modification time of each file written) whose ``aided.csv`` was
    copied in from another run (another seed) would be drawn against a truth and summary it does
    not belong to (issue 27). Inside the report's own transaction the folder is a temporary copy:
    a hard link of the run's file is checked against the run folder's manifest, a file this
    command has just written is its own. A folder without a manifest is not checked."""
    from .. import outdir

    run_dir = Path(run_dir)
    for name in names:
        p = run_dir / name
        real = outdir.unstaged(p)
        if real != p:  # a transaction's temporary folder
            try:
                carried = real.is_file() and os.path.samefile(p, real)
            except OSError:
                carried = False
            if not carried:
                continue  # written by this command
        own = outdir.read_manifest(real.parent)
        if not own:
            continue
        if name in outdir.foreign_files(real.parent):
            raise ReportError(f"report: {real}: not the file the run wrote ({outdir.MANIFEST} records another size or "
                              "modification time): it comes from another run (another seed?) or was edited; rerun the "
                              f"command that wrote {real.parent}")


def load_run(run_dir, max_points: int = 5000) -> RunData:
    """Read a run directory (see :data:`REQUIRED_FILES`); raise before drawing if anything lacks."""
    from ..tablefile import locate

    run_dir, spath, summary = read_summary(run_dir)
    check_summary(summary, spath)
    frames = {name: read_csv(run_dir / name, cols) for name, cols in REQUIRED_FILES.items() if cols}
    optional = {name: (read_csv(run_dir / name, cols) if locate(run_dir / name).is_file() else None)
                for name, cols in OPTIONAL_FILES.items()}
    check_spans({**frames, **optional}, summary, run_dir)
    check_own_files(run_dir, ["summary.json"] + [locate(run_dir / n).name for n in (*frames, *optional)
                                                  if locate(run_dir / n).is_file()])
    return RunData(
        run_dir=run_dir, summary=summary,
        truth=frames["truth.csv"], free=frames["free.csv"], aided=frames["aided.csv"],
        innovations=frames["innovations.csv"], health=frames["filter_health.csv"],
        gps=optional["gps.csv"], baro=optional["baro.csv"], max_points=int(max_points),
        smoothed=read_csv(run_dir / "smoothed.csv", POS_COLUMNS + ERROR_COLUMNS + SD_COLUMNS)
        if (run_dir / "smoothed.csv").is_file() and "smoothed" in summary.get("components", {}) else None,
    )


def decimate_index(n: int, *series: np.ndarray, max_points: int = 5000) -> np.ndarray:
    """Indices into ``n`` samples keeping at most about ``max_points`` per series: the first and last
    sample and, in each of ``max_points // 2`` equal buckets, the minimum and maximum of every given
    series (so spikes survive), and the few NaN samples that break a line at a gap. The union over
    several series is returned (sorted, unique).

    This is the min/max-per-pixel-column aggregation of Jugel, Jerzak, Hackenbroich & Markl (2014),
    "M4: A Visualization-Oriented Time Series Data Aggregation", PVLDB 7(10), Sec. 4: with one
    bucket per pixel column of the plot, a line through each column's extremes draws the same
    pixels as the full series (a peak or a one-sample outage spike is kept; plain striding drops
    it). A bucket here is one column of a time axis sampled at a constant rate: the default 5000
    points are 2,500 columns, more than a full-width report axis has at 300 dpi (7.6 in: 2,280).
    """
    if n <= max_points:
        return np.arange(n)
    buckets = max(1, max_points // 2)
    k = math.ceil(n / buckets)
    pad = buckets * k - n
    starts = np.arange(buckets) * k
    keep = [np.array([0, n - 1])]
    for y in series:
        y = np.asarray(y, float)
        lo = np.concatenate([np.where(np.isnan(y), np.inf, y), np.full(pad, np.inf)]).reshape(buckets, k)
        hi = np.concatenate([np.where(np.isnan(y), -np.inf, y), np.full(pad, -np.inf)]).reshape(buckets, k)
        keep += [starts + lo.argmin(1), starts + hi.argmax(1)]
        gaps = np.flatnonzero(np.isnan(y))
        if gaps.size <= max_points // 10:  # NaN separators (gaps in a line) survive decimation
            keep.append(gaps)
    if not series:
        keep.append(np.linspace(0, n - 1, max_points).astype(np.int64))
    idx = np.unique(np.concatenate(keep))
    return idx[idx < n]
