"""KF-GINS / i2Nav text formats: import into and export from the CSV schema
(KF-GINS README Sec. 2.2, i2Nav-WHU/KF-GINS, 2022)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ..columns import (
    FLOAT_FORMAT,
    GPS_COLUMNS,
    GPS_SD_COLUMNS,
    GPS_VEL_COLUMNS,
    IMU_INC_COLUMNS,
    IMU_RATE_COLUMNS,
    TRUTH_COLUMNS,
)
from .schema import KFGINS_FILES, LogError, SECONDS_PER_WEEK, _TimeFilter, _blocks, _text_check
from .imu import ImuLog, imu_log_from_frame
from .tables import _check_gps, _check_truth


# Field labels (KF-GINS README Sec. 2.2). IMU: seconds of week, angle (rad) and velocity (m/s)
# increments, axes front-right-down (same as ours). GNSS: seconds of week, lat, lon (deg),
# ellipsoidal height (m), position STD north-east-down (m); the 13-field variant inserts the NED
# velocity after the height and appends velocity STDs (ignored: not part of our schema).
# Truth/navigation: GPS week, seconds of week, lat, lon (deg), h (m), v NED (m/s), roll, pitch,
# yaw (deg).
_KF_IMU = IMU_INC_COLUMNS
_KF_GNSS7 = GPS_COLUMNS + GPS_SD_COLUMNS
_KF_GNSS13 = GPS_COLUMNS + GPS_VEL_COLUMNS + GPS_SD_COLUMNS + ("sd_vn_mps", "sd_ve_mps", "sd_vd_mps")
_KF_TRUTH = ("gps_week",) + TRUTH_COLUMNS


def _kf_field_count(path: Path) -> int:
    if not path.is_file():
        raise LogError(f"{path}: file not found")
    _text_check(path)
    with path.open("r", encoding="utf-8-sig") as f:
        for k, ln in enumerate(f, 1):
            if ln.strip():
                return len(ln.split())
    raise LogError(f"{path}: empty file")


def _kf_concat(path, names, wanted):
    parts = list(_blocks(path, list(names), wanted, None, whitespace=True))
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])


def _kf_frame(path, vals, lines, columns, checker, check_units):
    tf = _TimeFilter(path)
    vals, lines, _ = tf.apply(vals, lines)
    tf.warn_duplicates()
    df = pd.DataFrame(vals, columns=list(columns))
    if checker is not None:
        checker(path, df, lines, check_units)
    df.attrs.update(source=str(path), n_dropped_nonfinite=tf.n_nonfinite, n_duplicates=tf.n_dup)
    return df


def import_kfgins(imu_path, gnss_path, truth_path=None, check_units: bool = True) -> dict[str, pd.DataFrame]:
    """Read KF-GINS / i2Nav text files into DataFrames of our schema:
    ``{"imu": IMU_INC_COLUMNS, "gps": GPS_COLUMNS + [GPS_VEL_COLUMNS] + GPS_SD_COLUMNS,
    "truth": TRUTH_COLUMNS}`` (truth only with ``truth_path``). ``t_s`` is GPS seconds of week
    (truth rows of later weeks get + 604800 s per week; ``truth.attrs['gps_week']`` is the first
    week). Yaw in [0, 360) (Inertial Explorer reference files) is mapped to (-180, 180] (the
    range of KF-GINS's own output and of ours). The checks of the CSV loaders run on every file.
    GNSS and truth rows are cleaned as :func:`load_gps` does (duplicates dropped with a warning,
    non-finite rows dropped and counted in ``attrs``); the IMU frame is returned row for row, its
    duplicates and non-finite samples being dropped and flagged when it becomes an ImuLog
    (:func:`imu_log_from_frame`, or :func:`load_imu` after writing it as CSV). Errors name the
    file, the line (first row = line 1) and the field (``field 3 (dtheta_y_rad)``)."""
    imu_path, gnss_path = Path(imu_path), Path(gnss_path)
    out = {}
    n = _kf_field_count(imu_path)
    if n != len(_KF_IMU):
        raise LogError(f"{imu_path}: line 1: {n} fields; a KF-GINS IMU file has 7 (t dtheta_x dtheta_y dtheta_z "
                       "dv_x dv_y dv_z; the 8-field odometer variant is not supported)")
    vals, lines = _kf_concat(imu_path, _KF_IMU, _KF_IMU)
    df = pd.DataFrame(vals, columns=list(_KF_IMU))
    # every load_imu check (time order, duplicates, gaps, units) runs here; the frame itself stays
    # row for row as in the file so that dropped samples are still flagged when it becomes an ImuLog
    imu_log_from_frame(df, str(imu_path), check_units=check_units, lines=lines)
    df.attrs.update(source=str(imu_path))
    out["imu"] = df
    n = _kf_field_count(gnss_path)
    if n not in (7, 13):
        raise LogError(f"{gnss_path}: line 1: {n} fields; a KF-GINS GNSS file has 7 (t lat lon h sdN sdE sdD) or 13 "
                       "(with v NED after h and velocity STDs at the end)")
    names = _KF_GNSS7 if n == 7 else _KF_GNSS13
    keep = _KF_GNSS7 if n == 7 else GPS_COLUMNS + GPS_VEL_COLUMNS + GPS_SD_COLUMNS
    vals, lines = _kf_concat(gnss_path, names, keep)
    out["gps"] = _kf_frame(gnss_path, vals, lines, keep, _check_gps, check_units)
    if truth_path is not None:
        truth_path = Path(truth_path)
        n = _kf_field_count(truth_path)
        if n != len(_KF_TRUTH):
            raise LogError(f"{truth_path}: line 1: {n} fields; a KF-GINS reference file has 11 (week t lat lon h vN vE "
                           "vD roll pitch yaw)")
        vals, lines = _kf_concat(truth_path, _KF_TRUTH, _KF_TRUTH)
        week = vals[:, 0]
        bad = (week != np.round(week)) | (week < 0) | ~np.isfinite(week)
        if bad.any():
            k = np.flatnonzero(bad)[0]
            raise LogError(f"{truth_path}: line {lines[k]}, field 1 (gps_week): {float(week[k])!r} is not a GPS week number")
        week0 = week[0]
        t = vals[:, 1] + (week - week0) * SECONDS_PER_WEEK  # exact when the week does not change
        yaw = vals[:, 10]
        yaw = np.where(yaw > 180.0, yaw - 360.0, yaw)  # [0, 360) -> (-180, 180]; values <= 180 untouched
        body = np.column_stack([t, vals[:, 2:10], yaw])
        df = _kf_frame(truth_path, body, lines, TRUTH_COLUMNS, _check_truth, check_units)
        df.attrs["gps_week"] = int(week0)
        out["truth"] = df
    return out


def _frame_of(x, columns, what):
    if isinstance(x, ImuLog):
        return pd.DataFrame(np.column_stack([x.t, x.dtheta, x.dv]), columns=list(IMU_INC_COLUMNS))
    missing = [c for c in columns if c not in x.columns]
    if missing:
        raise LogError(f"export_kfgins: {what} frame lacks column(s) {', '.join(missing)} (has {', '.join(map(str, x.columns))})")
    return x.loc[:, list(columns)]


def _write_text(path: Path, df: pd.DataFrame):
    df.to_csv(path, sep=" ", header=False, index=False, float_format=FLOAT_FORMAT, lineterminator="\n", na_rep="nan")


def export_kfgins(out_dir, imu_df, gps_df, truth_df=None, week: int = 0) -> dict[str, Path]:
    """Write our frames as KF-GINS text files (``KFGINS_FILES`` names in ``out_dir``), floats as
    ``columns.FLOAT_FORMAT`` (round-trip precision) so that :func:`import_kfgins` gives them back
    bit for bit. ``imu_df``: an ImuLog or a frame with IMU_INC_COLUMNS; ``gps_df`` needs
    GPS_SD_COLUMNS (KF-GINS weights by them; the velocity columns are not written); ``t_s`` must
    be seconds of week in [0, 604800). NaN is written as ``nan``."""
    if isinstance(week, bool) or not isinstance(week, (int, np.integer)) or week < 0:
        raise LogError(f"export_kfgins: week must be a non-negative integer GPS week, got {week!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if isinstance(imu_df, pd.DataFrame) and all(c in imu_df.columns for c in IMU_RATE_COLUMNS) \
            and not all(c in imu_df.columns for c in IMU_INC_COLUMNS):
        raise LogError("export_kfgins: KF-GINS stores increments; convert the rate frame with imu_log_from_frame first")
    frames = {"imu": _frame_of(imu_df, IMU_INC_COLUMNS, "IMU"), "gps": _frame_of(gps_df, _KF_GNSS7, "GPS")}
    if truth_df is not None:
        frames["truth"] = _frame_of(truth_df, TRUTH_COLUMNS, "truth")
    for name, df in frames.items():
        t = df["t_s"].to_numpy()
        if len(t) and (t.min() < 0 or t.max() >= SECONDS_PER_WEEK):
            raise LogError(f"export_kfgins: {name} t_s spans {float(t.min())!r}..{float(t.max())!r} s; KF-GINS files carry GPS "
                           "seconds of week in [0, 604800)")
    paths = {}
    for name, df in frames.items():
        if name == "truth":
            df = df.copy()
            df.insert(0, "gps_week", np.full(len(df), int(week), dtype=np.int64))
        p = out / KFGINS_FILES[name]
        _write_text(p, df)
        paths[name] = p
    return paths
