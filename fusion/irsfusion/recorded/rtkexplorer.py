"""The CSV files of rtklibexplorer's GNSS_IMU sample logs (``[logs] format = "rtkexplorer"``):
``imu.csv`` (``t, gyro_x, gyro_y, gyro_z`` rad/s, ``accel_x, accel_y, accel_z`` m/s^2, rate
samples), ``gnss.csv`` (``t, lat, lon, h_msl, sN, sE, sD, vN, vE, vD, svN, svE, svD, Q, ns``)
and ``truth.csv`` (``t, lat, lon, h_msl, vN, vE, vD, roll, pitch, yaw``; attitude may be NaN),
renamed to the CSV schema of :mod:`irsfusion.columns`. ``h_msl`` is taken as ``alt_m``: the GPS
fixes and the truth share it, and the 17-m geoid undulation changes gravity by 5e-5 m/s^2
(Groves 2013 Sec. 2.4.4). ``Q`` is the receiver's quality flag (1 RTK fixed, 2 float, ...),
``ns`` the satellite count; both are kept as ``quality`` / ``n_sats``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ..columns import GPS_COLUMNS, GPS_SD_COLUMNS, GPS_VEL_COLUMNS, GPS_VEL_SD_COLUMNS, IMU_RATE_COLUMNS, TRUTH_COLUMNS
from ..logs import LogError

__all__ = ["IMU_NAMES", "GNSS_NAMES", "TRUTH_NAMES", "import_rtkexplorer"]

IMU_NAMES = dict(zip(("t", "gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z"), IMU_RATE_COLUMNS))
GNSS_NAMES = {"t": "t_s", "lat": "lat_deg", "lon": "lon_deg", "h_msl": "alt_m",
              **dict(zip(("sN", "sE", "sD"), GPS_SD_COLUMNS)), **dict(zip(("vN", "vE", "vD"), GPS_VEL_COLUMNS)),
              **dict(zip(("svN", "svE", "svD"), GPS_VEL_SD_COLUMNS)), "Q": "quality", "ns": "n_sats"}
TRUTH_NAMES = {"t": "t_s", "lat": "lat_deg", "lon": "lon_deg", "h_msl": "alt_m", "vN": "vn_mps", "vE": "ve_mps",
               "vD": "vd_mps", "roll": "roll_deg", "pitch": "pitch_deg", "yaw": "yaw_deg"}


def _read(path: Path, names: dict, required) -> pd.DataFrame:
    try:
        df = pd.read_csv(path)
    except (OSError, ValueError, pd.errors.ParserError) as exc:
        raise LogError(f"{path}: cannot read as CSV: {exc}") from None
    df.columns = [str(c).strip() for c in df.columns]
    missing = [c for c in required if c not in df.columns]
    if missing:
        raise LogError(f"{path}: line 1 (header): missing column(s) {', '.join(missing)} of the rtkexplorer format "
                       f"(expected {', '.join(names)}); found {', '.join(df.columns)}")
    for c in df.columns:
        if c in names and df[c].dtype.kind not in "fiu":
            bad = pd.to_numeric(df[c], errors="coerce").isna() & df[c].notna()
            i = int(np.flatnonzero(bad.to_numpy())[0]) if bad.any() else 0
            raise LogError(f"{path}: line {i + 2}, column {c!r}: not a number: {df[c].iloc[i]!r}")
    return df.rename(columns=names)


def import_rtkexplorer(imu_path, gnss_path, truth_path=None) -> dict:
    """{"imu": IMU_RATE_COLUMNS frame, "gps": GPS + sd + velocity (+ velocity sd, quality, n_sats),
    "truth": TRUTH_COLUMNS (with ``truth_path``)}; the extra columns of a file are kept under
    their own names (the run-file loader lists and ignores them)."""
    imu = _read(Path(imu_path), IMU_NAMES, list(IMU_NAMES))
    imu = imu[list(IMU_RATE_COLUMNS)].astype(float)
    gps = _read(Path(gnss_path), GNSS_NAMES, ["t", "lat", "lon", "h_msl"])
    gps = gps.astype({c: float for c in gps.columns if c in GNSS_NAMES.values() and c not in ("quality", "n_sats")})
    fin = np.isfinite(gps[list(GPS_COLUMNS)].to_numpy()).all(axis=1)
    gps = gps[fin].reset_index(drop=True)
    gps.attrs["n_dropped_nonfinite"] = int((~fin).sum())
    out = {"imu": imu, "gps": gps}
    if truth_path is not None:
        tr = _read(Path(truth_path), TRUTH_NAMES, list(TRUTH_NAMES))[list(TRUTH_COLUMNS)].astype(float)
        out["truth"] = tr[np.isfinite(tr[list(GPS_COLUMNS)].to_numpy()).all(axis=1)].reset_index(drop=True)
    return out
