"""Reading recorded sensor logs safely: the CSV schema, the KF-GINS text format, input sanity
checks, streaming of large IMU files and sensor-to-body axes remapping.

CSV schema (the simulator writes the same columns, floats at full precision)
----------------------------------------------------------------------------
``imu.csv``   increments ``IMU_INC_COLUMNS`` (row k = increments over (t_{k-1}, t_k]) or rates
              ``IMU_RATE_COLUMNS``; the form is recognised from the header.
``gps.csv``   ``GPS_COLUMNS`` [+ ``GPS_SD_COLUMNS``] [+ ``GPS_VEL_COLUMNS``] (optional groups are
              all-or-none).
``baro.csv``  ``BARO_COLUMNS``.
``odometer.csv`` ``ODOMETER_COLUMNS`` (forward speed, signed; `[filter.odometer]`).
``truth.csv`` ``TRUTH_COLUMNS``.
A rate log becomes increments as rate sample at t_k x (t_k - t_{k-1}) (the sample is taken as the
mean rate over the interval that ends at it); the first row, whose interval is unknown, uses the
nominal interval, in both forms. :class:`ImuLog` holds t, the true interval dt, dtheta, dv and a
``flags`` bitmask (``GAP``, ``AFTER_DROP``) per row, with the counts of dropped rows.
Column order is free, names are not: a missing, misnamed, duplicated or unknown column is an
error (with the closest expected name suggested). Header names are stripped of surrounding
blanks and a UTF-8 byte-order mark; nothing else is normalised.

Error discipline
----------------
Every problem raises :class:`LogError` (a ``ValueError``) whose message names the file, the
**line** of the file (the header is line 1, so the first data row is line 2; KF-GINS files have
no header and their first row is line 1) and the column (or, for KF-GINS, the 1-based field
index and its meaning). Nothing is coerced silently:

* non-numeric text, a row with more fields than the header, or a blank line followed by more
  data are errors (blank lines at the very end of the file are ignored). ``nan``/``inf`` are
  numbers and an empty cell is a missing value (pandas writes NaN as an empty cell; the missing
  trailing cells of a short row read the same way): all are handled by the value rules below;
* a non-finite time is an error (a sample that cannot be placed in time cannot be dropped
  safely); times must not decrease (error naming both lines and both times); a repeated time is
  a duplicate: the later row is dropped, counted and reported with one ``LogWarning``;
* a non-finite IMU value drops the row (counted in ``n_dropped_nonfinite``, never propagated).
  The next kept row then spans the dropped interval in ``dt``; for a rate log its increment is
  rate x true interval, for an increment log the dropped increment -- that motion -- is lost.
  Either way the next row is flagged ``GAP | AFTER_DROP``;
* IMU intervals longer than ``GAP_FACTOR`` x the nominal interval are flagged ``GAP`` and listed
  in ``ImuLog.gaps``; an interval beyond ``max_gap_s`` raises. The nominal interval is the
  median of the first ``NOMINAL_WINDOW`` intervals (so that it is known before a streamed file
  ends; the whole-file and chunked readers use the same rule and agree bit for bit);
* a non-finite GPS, baro or truth value marks the row missing: dropped and counted
  (``DataFrame.attrs["n_dropped_nonfinite"]``);
* unit sanity (``check_units=True``): gyro in deg/s (or increments in deg) labelled rad, specific
  force in g or ft/s^2 labelled m/s^2, latitude/longitude in radians labelled deg, altitude in
  feet labelled m (see the thresholds in :mod:`irsfusion.logs.schema` and
  :func:`check_altitude_units`).

Modules: ``schema`` (flags, thresholds, errors, the checked block reader, time checks),
``imu`` (:class:`ImuLog` and the streamed IMU readers), ``tables`` (GPS, baro, truth readers and the
cross-log checks), ``axes`` (sensor-to-body remapping), ``kfgins`` (KF-GINS text import/export).
Every public name is re-exported here.

Sources: KF-GINS README Sec. 2.2 (i2Nav-WHU/KF-GINS, 2022) for the text formats.
"""

from ..columns import (  # the column names are defined once, in columns.py, and re-exported here
    BARO_COLUMNS,
    FLOAT_FORMAT,
    GPS_COLUMNS,
    GPS_QUALITY_COLUMN,
    GPS_SD_COLUMNS,
    GPS_VEL_COLUMNS,
    GPS_VEL_SD_COLUMNS,
    IMU_INC_COLUMNS,
    IMU_RATE_COLUMNS,
    ODOMETER_COLUMNS,
    TRUTH_COLUMNS,
)
from .schema import (
    GAP,
    AFTER_DROP,
    GAP_FACTOR,
    MAX_NOMINAL_DT_S,
    NOMINAL_WINDOW,
    GYRO_FAST_RADPS,
    GYRO_FAST_FRACTION,
    ACCEL_G_BAND,
    ACCEL_FT_BAND,
    ACCEL_BAND_FRACTION,
    LATLON_NEAR_ZERO,
    LATLON_RAD_MAX_SPEED_MPS,
    LATLON_MIN_SPEED_MPS,
    ALT_MAX_M,
    ALT_MIN_M,
    FT_RATIO_BAND,
    KFGINS_FILES,
    SECONDS_PER_WEEK,
    LogError,
    LogWarning,
)
from .imu import (
    ImuLog,
    ON_NONFINITE,
    iter_imu_chunks,
    concat_imu,
    load_imu,
    imu_log_from_frame,
)
from .tables import (
    load_gps,
    load_baro,
    load_odometer,
    load_truth,
    table_from_frame,
    check_overlap,
    check_altitude_units,
)
from .axes import (
    AxesMapping,
    remap_axes,
)
from .kfgins import (
    import_kfgins,
    export_kfgins,
)

__all__ = [
    "BARO_COLUMNS", "GPS_COLUMNS", "GPS_SD_COLUMNS", "GPS_VEL_COLUMNS", "IMU_INC_COLUMNS",
    "IMU_RATE_COLUMNS", "TRUTH_COLUMNS", "GAP", "AFTER_DROP", "LogError", "LogWarning", "ImuLog",
    "load_imu", "iter_imu_chunks", "concat_imu", "imu_log_from_frame", "load_gps", "load_baro",
    "load_truth", "check_overlap", "check_altitude_units", "import_kfgins", "export_kfgins",
    "AxesMapping", "remap_axes", "ODOMETER_COLUMNS", "load_odometer", "table_from_frame",
]
# The module-level constants (flags' companions, unit-sanity thresholds, KF-GINS names) of the
# single logs.py, still importable from irsfusion.logs now that they live in the sub-modules.
__all__ += [
    "FLOAT_FORMAT", "GPS_QUALITY_COLUMN", "GPS_VEL_SD_COLUMNS", "GAP_FACTOR",
    "MAX_NOMINAL_DT_S", "NOMINAL_WINDOW", "GYRO_FAST_RADPS", "GYRO_FAST_FRACTION",
    "ACCEL_G_BAND", "ACCEL_FT_BAND", "ACCEL_BAND_FRACTION", "LATLON_NEAR_ZERO",
    "LATLON_RAD_MAX_SPEED_MPS", "LATLON_MIN_SPEED_MPS", "ALT_MAX_M", "ALT_MIN_M",
    "FT_RATIO_BAND", "KFGINS_FILES", "SECONDS_PER_WEEK", "ON_NONFINITE",
]
