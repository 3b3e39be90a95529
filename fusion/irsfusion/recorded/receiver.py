"""A receiver's fixes as they really come: the quality flag kept by ``[gps] quality_accept``,
held fixes (a fix repeating the previous one exactly: a receiver holding its last output)
dropped and counted (``[gps] drop_held``), columns the filter does not use listed and ignored,
and ``[imu] stamp`` (where in its interval an IMU sample is time-tagged)."""

from __future__ import annotations

import sys

import numpy as np

from ..columns import GPS_COLUMNS, GPS_QUALITY_COLUMN, GPS_SD_COLUMNS, GPS_VEL_COLUMNS, GPS_VEL_SD_COLUMNS
from ..config import where
from ..logs import LogError

__all__ = ["KNOWN_GPS_COLUMNS", "STAMP_SHIFT", "screen_fixes", "stamp_shift_s"]

KNOWN_GPS_COLUMNS = GPS_COLUMNS + GPS_SD_COLUMNS + GPS_VEL_COLUMNS + GPS_VEL_SD_COLUMNS + (GPS_QUALITY_COLUMN,)
# [imu] stamp -> the fraction of the sample interval from the stamp to the interval's end: the
# navigation grid stamps a sample (an increment, or a rate taken as the mean over its interval)
# at the end of its interval (logs module docstring)
STAMP_SHIFT = {"end": 0.0, "mid": 0.5, "start": 1.0}


def stamp_shift_s(stamp: str, nominal_dt: float) -> float:
    """Seconds added to the IMU stamps so that each marks the end of its interval."""
    return STAMP_SHIFT[stamp] * float(nominal_dt)


def screen_fixes(rf, gps):
    """(fixes kept, info): quality filter, held fixes, ignored columns (a one-line notice on
    stderr). LogError when quality_accept is given and the log has no quality column."""
    info = {}
    extra = list(gps.attrs.get("ignored_columns", ())) + [c for c in gps.columns if c not in KNOWN_GPS_COLUMNS]
    if extra:
        print(f"notice: {rf.gps_path}: column(s) {', '.join(extra)} not used by the filter, ignored", file=sys.stderr)
        gps = gps.drop(columns=[c for c in extra if c in gps.columns])
    info["ignored_columns"] = extra
    acc = rf.gps.quality_accept
    if acc is not None:
        if GPS_QUALITY_COLUMN not in gps.columns:
            raise LogError(f"{where(rf.path, 'gps', 'quality_accept')} = {list(acc)}: the GPS log {rf.gps_path} has no "
                           f"quality column ({GPS_QUALITY_COLUMN!r}); remove the key")
        keep = gps[GPS_QUALITY_COLUMN].isin(acc).to_numpy()
        info["dropped_quality"] = int((~keep).sum())
        info["quality_accept"] = list(acc)
        gps = gps[keep].reset_index(drop=True)
        if not len(gps):
            raise LogError(f"{rf.gps_path}: no fix has a quality in {where(rf.path, 'gps', 'quality_accept')} = "
                           f"{list(acc)}")
    if GPS_QUALITY_COLUMN in gps.columns:
        gps = gps.drop(columns=[GPS_QUALITY_COLUMN])
    if rf.gps.drop_held and len(gps) > 1:
        vals = gps.drop(columns=["t_s"]).to_numpy()
        held = np.concatenate([[False], np.all(vals[1:] == vals[:-1], axis=1)])
        info["dropped_held"] = int(held.sum())
        if held.any():
            print(f"notice: {rf.gps_path}: {int(held.sum())} held fix(es) (every column repeats the previous fix) "
                  f"dropped; keep them with {where(rf.path, 'gps', 'drop_held')} = false", file=sys.stderr)
            gps = gps[~held].reset_index(drop=True)
    return gps, info
