"""Reading an ``irsfusion compare`` output directory for the report, and decimation for plotting.

Only the columns the pages draw are parsed (``pandas.read_csv(usecols=...)``). A missing file, a
missing column or a missing ``summary.json`` key raises :class:`ReportError` (a ``ValueError``)
or ``FileNotFoundError`` naming the path, so a broken run directory fails before any page is drawn.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..columns import BARO_COLUMNS, ERROR_COLUMNS, GPS_COLUMNS, SD_COLUMNS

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
INNOVATION_COLUMNS = ("t_s", "sensor", "dim", "nis", "accepted", "y0", "y1", "y2", "sd_y0", "sd_y1", "sd_y2")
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


def read_csv(path: Path, columns: tuple[str, ...]) -> pd.DataFrame:
    if not path.is_file():
        raise FileNotFoundError(f"report: required file {path} is missing")
    with path.open() as fh:
        header = fh.readline().strip().split(",")
    missing = [c for c in columns if c not in header]
    if missing:
        raise ReportError(f"report: {path} lacks column(s) {', '.join(missing)}")
    dtypes = {c: (str if c == "sensor" else float) for c in columns}
    df = pd.read_csv(path, usecols=list(columns), dtype=dtypes)
    if df.empty:
        raise ReportError(f"report: {path} has no data rows")
    return df[list(columns)]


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
        return run_dir, spath, json.loads(spath.read_text())
    except json.JSONDecodeError as exc:
        raise ReportError(f"report: {spath} is not valid JSON: {exc}") from None


def load_run(run_dir, max_points: int = 5000) -> RunData:
    """Read a run directory (see :data:`REQUIRED_FILES`); raise before drawing if anything lacks."""
    run_dir, spath, summary = read_summary(run_dir)
    check_summary(summary, spath)
    frames = {name: read_csv(run_dir / name, cols) for name, cols in REQUIRED_FILES.items() if cols}
    optional = {name: (read_csv(run_dir / name, cols) if (run_dir / name).is_file() else None)
                for name, cols in OPTIONAL_FILES.items()}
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
    several series is returned (sorted, unique)."""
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
