"""Reading recorded sensor logs safely: the CSV schema, the KF-GINS text format, input sanity
checks, streaming of large IMU files and sensor-to-body axes remapping.

CSV schema (the simulator writes the same columns, floats at full precision)
----------------------------------------------------------------------------
``imu.csv``   increments ``IMU_INC_COLUMNS`` (row k = increments over (t_{k-1}, t_k]) or rates
              ``IMU_RATE_COLUMNS``; the form is recognised from the header.
``gps.csv``   ``GPS_COLUMNS`` [+ ``GPS_SD_COLUMNS``] [+ ``GPS_VEL_COLUMNS``] (optional groups are
              all-or-none).
``baro.csv``  ``BARO_COLUMNS``.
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
  feet labelled m (see the thresholds below and :func:`check_altitude_units`).

Sources: KF-GINS README Sec. 2.2 (i2Nav-WHU/KF-GINS, 2022) for the text formats.
"""

from __future__ import annotations

import csv
import dataclasses
import difflib
import math
import re
import warnings
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from .columns import (  # the column names are defined once, in columns.py, and re-exported here
    BARO_COLUMNS,
    FLOAT_FORMAT,
    GPS_COLUMNS,
    GPS_QUALITY_COLUMN,
    GPS_SD_COLUMNS,
    GPS_VEL_COLUMNS,
    GPS_VEL_SD_COLUMNS,
    IMU_INC_COLUMNS,
    IMU_RATE_COLUMNS,
    TRUTH_COLUMNS,
)
from .units import FT

__all__ = [
    "BARO_COLUMNS", "GPS_COLUMNS", "GPS_SD_COLUMNS", "GPS_VEL_COLUMNS", "IMU_INC_COLUMNS",
    "IMU_RATE_COLUMNS", "TRUTH_COLUMNS", "GAP", "AFTER_DROP", "LogError", "LogWarning", "ImuLog",
    "load_imu", "iter_imu_chunks", "concat_imu", "imu_log_from_frame", "load_gps", "load_baro",
    "load_truth", "check_overlap", "check_altitude_units", "import_kfgins", "export_kfgins",
    "AxesMapping", "remap_axes",
]

# ---- flags and thresholds (each justified where it is defined) ---------------------------

GAP = 1  # ImuLog.flags bit: the interval ending at this row is longer than GAP_FACTOR x nominal,
#          or it follows dropped (non-finite) rows
AFTER_DROP = 2  # ImuLog.flags bit: one or more non-finite rows were dropped just before this one

GAP_FACTOR = 2.0  # an interval > 2 x nominal means at least one sample is missing
MAX_NOMINAL_DT_S = 1.0  # an IMU slower than 1 Hz is not a navigation IMU: its t_s are likely milliseconds
NOMINAL_WINDOW = 1000  # intervals used for the median nominal interval (5 s at 200 Hz)

# Gyro in deg/s labelled rad/s: aircraft body rates stay below ~4 rad/s even in a fighter's
# full-stick roll, and only for seconds. More than 1 % of the samples above one revolution per
# second (2 pi rad/s = 360 deg/s) is not an aircraft; the same data in deg/s cross that line as
# soon as the true rate exceeds 6.3 deg/s, which any manoeuvring flight does (a 3 deg/s turn is
# entered at 10-20 deg/s of roll rate). Limitation: a log with no manoeuvre (stationary, straight
# and level) in deg/s is indistinguishable by magnitude and is not flagged.
GYRO_FAST_RADPS = 2.0 * math.pi
GYRO_FAST_FRACTION = 0.01
# Specific force in g: an aircraft log has |f| near 9.8 m/s^2 most of the time; a median
# |f| between 0.5 and 2 (i.e. more than half of the samples in that band) means units of g, a
# band 25-40 means ft/s^2 (g = 32.17 ft/s^2). A free-fall or ballistic log (|f| ~ 0) is not
# flagged.
ACCEL_G_BAND = (0.5, 2.0)
ACCEL_FT_BAND = (25.0, 40.0)
ACCEL_BAND_FRACTION = 0.5
# Latitude/longitude in radians labelled deg: radians always satisfy |lat| <= pi/2 and
# |lon| <= pi. In degrees that box is the open sea around 0 N 0 E (Gulf of Guinea), where a real
# flight can be; it is told apart by speed: the radian reading moves 57.3 x faster than the
# degree reading. With velocity columns the position-derived speed is compared with them; without,
# a radian-reading speed above LATLON_RAD_MAX_SPEED_MPS (Mach 3) proves degrees. A log within
# LATLON_NEAR_ZERO of (0, 0) in either reading is ambiguous and not flagged. When ambiguity remains
# the error says so and check_units=False accepts the log.
LATLON_NEAR_ZERO = 0.05
LATLON_RAD_MAX_SPEED_MPS = 1000.0
LATLON_MIN_SPEED_MPS = 5.0  # velocity samples slower than this do not enter the speed ratio
# Altitude: the highest-flying aircraft (U-2 ~21 km, SR-71 ~26 km) stay below 30 km, so a larger
# alt_m in an aircraft log is most likely feet (FL350 = 35 000 ft). Ellipsoidal heights below
# -1000 m do not exist on earth (Dead Sea shore -430 m orthometric, geoid >= -106 m).
ALT_MAX_M = 30000.0
ALT_MIN_M = -1000.0
FT_RATIO_BAND = (2.8, 3.8)  # 1 / 0.3048 = 3.281, +-15 % for baro-vs-GPS offsets and noise

KFGINS_FILES = {"imu": "imu.txt", "gps": "gnss.txt", "truth": "truth.nav"}  # export_kfgins names
SECONDS_PER_WEEK = 604800.0

_NAN_TEXT = frozenset({"", "nan", "-nan", "+nan"})  # text read as a missing value (NaN)
_DEFAULT_CHUNK = 1_000_000


class LogError(ValueError):
    """A recorded log is unreadable or implausible; the message names file, line and column."""


class LogWarning(UserWarning):
    """Something was dropped from a log (duplicates); the data are still usable."""


def _loc(path, line=None, column=None) -> str:
    s = str(path)
    if line is not None:
        s += f": line {int(line)}"
    if column is not None:
        s += f", column {column!r}" if line is not None else f": column {column!r}"
    return s


def _num(x: float) -> str:
    return f"{x:.10g}"


# ---- column matching ----------------------------------------------------------------------


def _closest(name: str, candidates: Iterable[str]) -> str | None:
    m = difflib.get_close_matches(name, list(candidates), n=1, cutoff=0.6)
    return m[0] if m else None


def _column_problems(found: Sequence[str], required: Sequence[str], optional: Sequence[str]) -> list[str]:
    known = list(required) + list(optional)
    missing = [c for c in required if c not in found]
    unknown = [c for c in found if c not in known]
    probs = []
    for c in missing:
        hint = _closest(c, unknown)
        probs.append(f"missing column {c!r}" + (f" (found {hint!r}: misnamed?)" if hint else ""))
    for c in unknown:
        if any(c == _closest(m, unknown) for m in missing):
            continue  # already reported as the likely misnaming of a missing column
        hint = _closest(c, [k for k in known if k not in found])
        probs.append(f"unknown column {c!r}" + (f" (did you mean {hint!r}?)" if hint else ""))
    return probs


def _check_columns(path, found, required, groups=()) -> None:
    optional = [c for g in groups for c in g]
    probs = _column_problems(found, required, optional)
    if probs:
        exp = ", ".join(required) + "".join(f" [+ {', '.join(g)}]" for g in groups)
        raise LogError(f"{path}: line 1 (header): {'; '.join(probs)}. Expected columns: {exp}; found: {', '.join(found)}")
    for g in groups:
        have = [c for c in g if c in found]
        if have and len(have) != len(g):
            lack = [c for c in g if c not in found]
            raise LogError(
                f"{path}: line 1 (header): columns {', '.join(g)} go together; found {', '.join(have)} "
                f"without {', '.join(lack)}"
            )


def _count_lines(path: Path, upto: int | None = None) -> int:
    """Newlines in the file (before byte ``upto``), read in bounded blocks (error path only)."""
    n, pos = 0, 0
    with path.open("rb") as f:
        while True:
            b = f.read(1 << 22)
            if not b:
                return n
            if upto is not None and pos + len(b) >= upto:
                return n + b.count(b"\n", 0, upto - pos)
            n += b.count(b"\n")
            pos += len(b)


def _text_check(path: Path, nfields: int | None = None) -> None:
    """Refuse a log that is not UTF-8 text (UTF-16 mark, NUL bytes, undecodable bytes at its start
    or end) or whose last line was cut (no line end and fewer than ``nfields`` fields): one
    LogError naming the line, instead of a UnicodeDecodeError or a silently dropped short row.
    Only the first and last 64 KiB are read here; a bad byte in between is caught by the reader."""
    size = path.stat().st_size
    with path.open("rb") as f:
        head = f.read(1 << 16)
        f.seek(max(0, size - (1 << 16)))
        tail = f.read()
    if head[:2] in (b"\xff\xfe", b"\xfe\xff"):
        raise LogError(f"{path}: encoded as UTF-16 (byte-order mark at the start); a log must be UTF-8 (or ASCII) text")
    for block, base in ((head, 0), (tail, max(0, size - len(tail)))):
        nul = block.find(b"\x00")
        if nul >= 0:
            raise LogError(f"{path}: line {_count_lines(path, base + nul) + 1}: a NUL byte (binary data or UTF-16 text, "
                           "not a CSV/text log)")
        start = 0 if base == 0 else block.find(b"\n") + 1  # skip a partial first line (cut multibyte char)
        end = len(block) if base != 0 or size <= len(block) else block.rfind(b"\n") + 1
        try:
            block[start:end].decode("utf-8")
        except UnicodeDecodeError as exc:
            at = base + start + exc.start
            raise LogError(f"{path}: line {_count_lines(path, at) + 1}: byte 0x{block[start + exc.start]:02x} is not UTF-8 "
                           "text (binary data or another encoding)") from None
    if tail and not tail.endswith(b"\n") and nfields is not None:
        last = tail[tail.rfind(b"\n") + 1:].decode("utf-8", "replace")
        k = len(next(csv.reader([last]))) if last.strip() else 0
        if 0 < k < nfields:
            raise LogError(f"{path}: line {_count_lines(path) + 1}: {k} of the {nfields} fields and no line end: the last "
                           "line was cut (the file is truncated)")


def _read_header(path: Path) -> list[str]:
    if not path.is_file():
        raise LogError(f"{path}: file not found")
    _text_check(path)
    with path.open("r", encoding="utf-8-sig", newline="") as f:
        first = f.readline()
    if first == "":
        raise LogError(f"{path}: empty file (expected a header line: column names)")
    if not first.strip():
        raise LogError(f"{path}: line 1: blank; expected the header line (column names)")
    names = [c.strip() for c in next(csv.reader([first]))]
    for i, c in enumerate(names):
        if not c:
            raise LogError(f"{path}: line 1 (header): column {i + 1} has no name")
        if c in names[:i]:
            raise LogError(f"{path}: line 1 (header): column {c!r} appears twice")
    try:
        [float(c) for c in names]
    except ValueError:
        _text_check(path, len(names))
        return names
    raise LogError(f"{path}: line 1 looks like data, not a header; the file must start with the column names")


# ---- parsing: text -> float blocks with line numbers ---------------------------------------


def _field_count_error(path: Path, nfields: int, whitespace: bool, line_offset: int) -> LogError:
    """Scan the file for the first row whose field count differs (only on the error path)."""
    with path.open("r", encoding="utf-8-sig", newline="") as f:
        if whitespace:
            rows = ((k, ln.split()) for k, ln in enumerate(f, 1))
        else:
            rd = csv.reader(f)
            rows = ((rd.line_num, r) for r in rd)
        for k, row in rows:
            if k <= line_offset or not row:
                continue
            if len(row) > nfields:
                what = "the header" if not whitespace else "the format"
                return LogError(f"{path}: line {k}: {len(row)} fields, more than the {nfields} of {what}")
    return LogError(f"{path}: a row has more fields than the {nfields} expected")


def _as_float(series: pd.Series, path, column, lines: np.ndarray, nfields=None) -> np.ndarray:
    """Column -> float64; NaN text and (CSV only) empty cells are missing values. In a
    whitespace-separated file an empty cell can only be a short row (``nfields`` given)."""
    kind = series.dtype.kind
    if kind in "fiu":
        return series.to_numpy(np.float64)
    text = series.astype(str)  # bool-looking cells ('True') stay text and are rejected below
    vals = pd.to_numeric(text, errors="coerce").to_numpy(np.float64)
    bad = np.isnan(vals)
    if bad.any():
        low = text[bad].str.strip().str.lower()
        really = ~low.isin(_NAN_TEXT).to_numpy()
        if nfields is not None:
            really |= (low == "").to_numpy()
        if really.any():
            k = np.flatnonzero(bad)[really][0]
            if nfields is not None and not text.iloc[k].strip():
                raise LogError(f"{path}: line {lines[k]}: fewer fields than the {nfields} of the format")
            raise LogError(f"{_loc(path, lines[k], column)}: not a number: {text.iloc[k]!r}")
    return vals


def _blocks(path: Path, names: list[str], wanted: Sequence[str], chunksize: int | None,
            whitespace: bool = False, labels: Sequence[str] | None = None):
    """Yield (values (n, len(wanted)) float64, lines (n,) int64) blocks of the data rows.

    CSV: header on line 1 named ``names``. Whitespace (KF-GINS): no header, ``names`` are field
    labels used in messages (``field 3 (lat_deg)``).
    """
    kw = dict(na_filter=False, skip_blank_lines=False, index_col=False, chunksize=chunksize or _DEFAULT_CHUNK,
              encoding="utf-8-sig")
    if whitespace:
        kw.update(sep=r"\s+", header=None, names=list(range(len(names))))
        line0 = 1
    else:
        kw.update(header=0, names=names)
        line0 = 2
    col_of = {c: (i if whitespace else c) for i, c in enumerate(names)}
    label = (lambda c: f"field {names.index(c) + 1} ({c})") if whitespace else (lambda c: c)
    pending_blank = None
    n_rows = 0
    try:
        with pd.read_csv(path, **kw) as reader:
            while True:
                with warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always", pd.errors.ParserWarning)
                    try:
                        df = next(reader)
                    except StopIteration:
                        break
                if any(issubclass(w.category, pd.errors.ParserWarning) for w in caught):
                    raise _field_count_error(path, len(names), whitespace, line0 - 1)
                lines = df.index.to_numpy(np.int64) + line0
                if len(df) == 0:
                    continue
                if all(df[c].dtype.kind not in "fiub" for c in df.columns):
                    blank = np.all(np.stack([df[c].astype(str).str.strip().to_numpy() == "" for c in df.columns]), 0)
                else:
                    blank = np.zeros(len(df), bool)
                if pending_blank is not None and not blank.all():
                    raise LogError(f"{path}: line {pending_blank}: blank line inside the data")
                if blank.any():
                    first_blank = np.flatnonzero(blank)[0]
                    if not blank[first_blank:].all():
                        raise LogError(f"{path}: line {lines[first_blank]}: blank line inside the data")
                    if pending_blank is None:
                        pending_blank = int(lines[first_blank])
                    df, lines = df.iloc[:first_blank], lines[:first_blank]
                    if len(df) == 0:
                        continue
                vals = np.column_stack([_as_float(df[col_of[c]], path, label(c), lines,
                                                  len(names) if whitespace else None) for c in wanted])
                n_rows += len(vals)
                yield vals, lines
    except pd.errors.ParserError:
        raise _field_count_error(path, len(names), whitespace, line0 - 1) from None
    except pd.errors.EmptyDataError:
        raise LogError(f"{path}: empty file") from None
    except UnicodeDecodeError:  # a bad byte between the checked head and tail of the file
        with path.open("rb") as f:
            raw = f.read()
        try:
            raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            line = raw.count(b"\n", 0, exc.start) + 1
            raise LogError(f"{path}: line {line}: byte 0x{raw[exc.start]:02x} is not UTF-8 "
                           "text (binary data or another encoding)") from None
        raise
    if n_rows == 0:
        raise LogError(f"{path}: header only, no data rows" if not whitespace else f"{path}: no data rows")


# ---- time checks shared by every log -------------------------------------------------------


class _TimeFilter:
    """Streaming time checks: finite, non-decreasing times; duplicates and non-finite rows
    dropped and counted. State carries across blocks so chunk boundaries are invisible."""

    def __init__(self, path, columns=None, on_nonfinite="drop", why=""):
        self.path = path
        self.columns = columns  # names of vals' columns (for messages), or None
        self.on_nonfinite = on_nonfinite  # "drop" (count and report) or "error" (refuse the file)
        self.why = why  # why "error" applies (the message's reason)
        self.first_nonfinite = None  # line of the first dropped non-finite row
        self.last_t = None  # time and line of the previous row (any)
        self.last_line = None
        self.last_valid_t = None  # time of the previous row with finite values
        self.pending_drop = False  # a non-finite row was dropped since the last kept row
        self.n_dup = 0
        self.first_dup = None  # (line, t)
        self.n_nonfinite = 0

    def apply(self, vals, lines):
        """vals[:, 0] is time. Returns (kept vals, kept lines, after_drop (bool per kept row))."""
        t = vals[:, 0]
        fin_t = np.isfinite(t)
        if not fin_t.all():
            k = np.flatnonzero(~fin_t)[0]
            raise LogError(f"{_loc(self.path, lines[k], 't_s')}: time is {float(t[k])!r}; every row needs a finite time")
        prev = np.concatenate([[self.last_t if self.last_t is not None else -np.inf], t[:-1]])
        back = t < prev
        if back.any():
            k = np.flatnonzero(back)[0]
            pl = lines[k - 1] if k > 0 else self.last_line
            raise LogError(
                f"{_loc(self.path, lines[k], 't_s')}: time {float(t[k])!r} s is earlier than {float(prev[k])!r} s on line {pl} "
                "(timestamps must not decrease)"
            )
        self.last_t, self.last_line = t[-1], lines[-1]
        valid = np.isfinite(vals[:, 1:]).all(1)
        if not valid.all():
            k = int(np.flatnonzero(~valid)[0])
            if self.on_nonfinite == "error":
                j = int(np.flatnonzero(~np.isfinite(vals[k, 1:]))[0]) + 1
                col = self.columns[j] if self.columns is not None else None
                raise LogError(f"{_loc(self.path, lines[k], col)}: non-finite value {float(vals[k, j])!r}{self.why}")
            if self.first_nonfinite is None:
                self.first_nonfinite = int(lines[k])
        self.n_nonfinite += int((~valid).sum())
        vi = np.flatnonzero(valid)
        tv = t[vi]
        prev_v = np.concatenate([[self.last_valid_t if self.last_valid_t is not None else np.nan], tv[:-1]])
        dup = tv == prev_v
        if dup.any():
            if self.first_dup is None:
                k = vi[np.flatnonzero(dup)[0]]
                self.first_dup = (int(lines[k]), float(t[k]))
            self.n_dup += int(dup.sum())
        if len(tv):
            self.last_valid_t = tv[-1]
        keep = vi[~dup]
        inv_before = np.cumsum(~valid)[keep] if len(keep) else np.zeros(0, np.int64)
        after = np.empty(len(keep), bool)
        if len(keep):
            after[1:] = inv_before[1:] > inv_before[:-1]
            after[0] = self.pending_drop or inv_before[0] > 0
            self.pending_drop = bool((~valid).sum() > inv_before[-1])
        else:
            self.pending_drop = self.pending_drop or bool((~valid).any())
        return vals[keep], lines[keep], after

    def warn_duplicates(self):
        if self.n_nonfinite:  # reported like the duplicates: one line with the count and the first line
            warnings.warn(f"{self.path}: dropped {self.n_nonfinite} row(s) with a non-finite value (first on line "
                          f"{self.first_nonfinite})", LogWarning, stacklevel=3)
        if self.n_dup:
            line, t = self.first_dup
            warnings.warn(
                f"{self.path}: dropped {self.n_dup} row(s) with a duplicate timestamp (first on line {line}, "
                f"t = {t!r} s); the first row of each time was kept",
                LogWarning,
                stacklevel=3,
            )


# ---- IMU -----------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True, eq=False)
class ImuLog:
    """IMU samples as increments (SI). Row k covers (t[k] - dt[k], t[k]]; arrays are read-only.

    ``kind`` is the file's form ("increments" or "rates"); ``gaps`` lists (t_start, t_end) of the
    GAP-flagged intervals; the counters count rows dropped from the file."""

    t: np.ndarray
    dt: np.ndarray
    dtheta: np.ndarray
    dv: np.ndarray
    flags: np.ndarray
    nominal_dt: float
    kind: str
    source: str
    n_dropped_nonfinite: int = 0
    n_duplicates: int = 0
    gaps: tuple = ()
    first_nonfinite_line: int | None = None  # file line of the first dropped row of each kind
    first_duplicate_line: int | None = None
    lines: np.ndarray | None = None  # the file line of each row (messages of recorded.imugaps)

    def __post_init__(self):
        for name in ("t", "dt", "dtheta", "dv", "flags"):
            v = np.asarray(getattr(self, name)).view()  # a read-only view; the caller's array is untouched
            v.setflags(write=False)
            object.__setattr__(self, name, v)

    def __len__(self):
        return len(self.t)


def _imu_kind(path, found):
    inc = _column_problems(found, IMU_INC_COLUMNS, ())
    rate = _column_problems(found, IMU_RATE_COLUMNS, ())
    if not inc:
        return "increments", IMU_INC_COLUMNS
    if not rate:
        return "rates", IMU_RATE_COLUMNS
    score_inc = sum(c in found for c in IMU_INC_COLUMNS[1:])
    score_rate = sum(c in found for c in IMU_RATE_COLUMNS[1:])
    if score_inc == score_rate == 0:
        raise LogError(
            f"{path}: line 1 (header): neither the increment form ({', '.join(IMU_INC_COLUMNS)}) nor the rate form "
            f"({', '.join(IMU_RATE_COLUMNS)}); found: {', '.join(found)}"
        )
    cols, probs, form = (IMU_INC_COLUMNS, inc, "increment") if score_inc >= score_rate else (IMU_RATE_COLUMNS, rate, "rate")
    raise LogError(f"{path}: line 1 (header), {form} form: {'; '.join(probs)}. Expected columns: {', '.join(cols)}; "
                   f"found: {', '.join(found)}")


class _ImuStats:
    """Counts for the unit-sanity tests; additive, so identical for any chunking."""

    def __init__(self):
        self.n = self.n_fast = self.n_g = self.n_ft = 0
        self.sum_f = 0.0
        self.max_w = 0.0

    def add(self, w, f):
        self.n += len(w)
        self.n_fast += int((w > GYRO_FAST_RADPS).sum())
        self.n_g += int(((f > ACCEL_G_BAND[0]) & (f < ACCEL_G_BAND[1])).sum())
        self.n_ft += int(((f > ACCEL_FT_BAND[0]) & (f < ACCEL_FT_BAND[1])).sum())
        self.sum_f += float(f.sum())
        if len(w):
            self.max_w = max(self.max_w, float(w.max()))

    def check(self, path, cols):
        if self.n == 0:
            return
        gyro, acc = "/".join(cols[1:4]), "/".join(cols[4:7])
        inc = cols is IMU_INC_COLUMNS
        frac = self.n_fast / self.n
        if frac > GYRO_FAST_FRACTION:
            like = ("the angle increments are likely in degrees labelled radians (multiply by pi/180)" if inc else
                    "the gyro rates are likely in deg/s labelled rad/s (multiply by pi/180)")
            raise LogError(
                f"{path}: columns {gyro}: {100 * frac:.1f} % of the samples imply a rate above 2*pi rad/s (360 deg/s; "
                f"maximum {self.max_w:.4g} rad/s), which no aircraft sustains: {like}; or pass check_units=False"
            )
        mean_f = self.sum_f / self.n
        for band, count, unit, factor in ((ACCEL_G_BAND, self.n_g, "g (9.80665 m/s^2)", "9.80665"),
                                          (ACCEL_FT_BAND, self.n_ft, "ft/s^2", "0.3048")):
            if count / self.n > ACCEL_BAND_FRACTION:
                what = "|dv|/dt" if inc else "|f|"
                raise LogError(
                    f"{path}: columns {acc}: mean {what} = {mean_f:.4g} and {100 * count / self.n:.0f} % of the samples "
                    f"lie between {band[0]:g} and {band[1]:g} instead of near 9.8 m/s^2: the accelerometer is likely in "
                    f"{unit} labelled m/s^2 (multiply by {factor}); or pass check_units=False"
                )


def _nominal_dt(t):
    """Nominal sampling interval: median of the first NOMINAL_WINDOW intervals."""
    return float(np.median(np.diff(t[: NOMINAL_WINDOW + 1])))


ON_NONFINITE = ("error", "drop")
_INC_NONFINITE_WHY = ("; a dropped increment loses the motion of its interval, so an increment log with a non-finite "
                      'sample is refused (the run file\'s [imu] on_nonfinite = "drop" drops it and reports it)')


def _imu_process(blocks, source, kind, cols, max_gap_s, axes, check_units, on_nonfinite="drop") -> Iterator[ImuLog]:
    """The streaming IMU core: time filter -> nominal interval -> dt, flags, increments.
    ``on_nonfinite`` ("drop" | "error") applies to increment logs; a rate log's non-finite row is
    always dropped and repaired (the next rate spans the interval)."""
    path = source
    if on_nonfinite not in ON_NONFINITE:
        raise ValueError(f"on_nonfinite must be one of {ON_NONFINITE}, got {on_nonfinite!r}")
    policy = on_nonfinite if kind == "increments" else "drop"
    tf = _TimeFilter(path, cols, policy, _INC_NONFINITE_WHY)
    stats = _ImuStats()
    mat = _axes_matrix(axes) if axes is not None else None
    state = {"prev_t": None, "prev_line": None, "nominal": None, "counts": (0, 0), "n_gaps": 0, "gap_line": None}

    def emit(vals, lines, after):
        n_nf, n_dup = tf.n_nonfinite - state["counts"][0], tf.n_dup - state["counts"][1]
        if (n_nf and not state["counts"][0]) or (n_dup and not state["counts"][1]):
            state["first"] = (tf.first_nonfinite if n_nf and not state["counts"][0] else None,
                              tf.first_dup[0] if n_dup and not state["counts"][1] else None)
        state["counts"] = (tf.n_nonfinite, tf.n_dup)
        nominal = state["nominal"]
        t = vals[:, 0].copy()
        if len(t) == 0:
            z = np.zeros((0, 3))
            first = state.pop("first", None)
            return ImuLog(t, np.zeros(0), z, z.copy(), np.zeros(0, np.int32), nominal, kind, str(path), n_nf, n_dup, (),
                          *(first if first is not None else (None, None)), lines=np.zeros(0, np.int64))
        prev = np.concatenate([[state["prev_t"] if state["prev_t"] is not None else np.nan], t[:-1]])
        prev_lines = np.concatenate([[state["prev_line"] if state["prev_line"] is not None else -1], lines[:-1]])
        dt = t - prev
        if state["prev_t"] is None:
            dt[0] = nominal  # the first row's interval is unknown: nominal (documented)
            if nominal > MAX_NOMINAL_DT_S or (max_gap_s is not None and nominal > max_gap_s):
                lim = f"max_gap_s = {max_gap_s:g} s" if max_gap_s is not None and nominal <= MAX_NOMINAL_DT_S else \
                    f"{MAX_NOMINAL_DT_S:g} s (an IMU samples at 1 Hz or faster)"
                raise LogError(
                    f"{_loc(path, lines[0], 't_s')}: the nominal IMU interval (median of the first intervals, lines "
                    f"{lines[0]}..{lines[min(len(lines), NOMINAL_WINDOW + 1) - 1]}) is {_num(nominal)} s, above {lim}: "
                    "are the time stamps in milliseconds? t_s must be seconds (divide by 1000)")
        if max_gap_s is not None:
            big = dt > max_gap_s
            if big.any():
                k = np.flatnonzero(big)[0]
                raise LogError(
                    f"{_loc(path, lines[k], 't_s')}: IMU gap of {_num(dt[k])} s from t = {float(prev[k])!r} s (line "
                    f"{prev_lines[k]}) to t = {float(t[k])!r} s exceeds max_gap_s = {max_gap_s:g} s"
                )
        gap = (dt > GAP_FACTOR * nominal) | after
        missing = (dt > GAP_FACTOR * nominal) & ~after  # samples absent from the file (not dropped here)
        if missing.any():
            state["n_gaps"] += int(missing.sum())
            if state["gap_line"] is None:
                state["gap_line"] = int(lines[np.flatnonzero(missing)[0]])
        flags = np.where(gap, GAP, 0).astype(np.int32) | np.where(after, AFTER_DROP, 0).astype(np.int32)
        if kind == "rates":
            w_abs = np.linalg.norm(vals[:, 1:4], axis=1)
            f_abs = np.linalg.norm(vals[:, 4:7], axis=1)
            dtheta = vals[:, 1:4] * dt[:, None]  # increment = rate sampled at t_k x (t_k - t_{k-1})
            dv = vals[:, 4:7] * dt[:, None]
        else:
            dtheta, dv = vals[:, 1:4].copy(), vals[:, 4:7].copy()
            w_abs = np.linalg.norm(dtheta, axis=1) / dt
            f_abs = np.linalg.norm(dv, axis=1) / dt
        stats.add(w_abs, f_abs)
        if mat is not None:
            dtheta, dv = dtheta @ mat.T, dv @ mat.T  # vec_b = mat_bs vec_s
        gaps = tuple((float(prev[k]) if k or state["prev_t"] is not None else float(t[k] - dt[k]), float(t[k]))
                     for k in np.flatnonzero(gap))
        state["prev_t"], state["prev_line"] = t[-1], lines[-1]
        first = state.pop("first", None)
        return ImuLog(t, dt, dtheta, dv, flags, nominal, kind, str(path), n_nf, n_dup, gaps,
                      *(first if first is not None else (None, None)), lines=np.asarray(lines))

    buf = []
    n_buf = 0
    for vals, lines in blocks:
        kept = tf.apply(vals, lines)
        if state["nominal"] is None:
            buf.append(kept)
            n_buf += len(kept[0])
            if n_buf < NOMINAL_WINDOW + 1:
                continue
            kept = tuple(np.concatenate(x) for x in zip(*buf))
            buf = []
            state["nominal"] = _nominal_dt(kept[0][:, 0])
            out = emit(*kept)
            if check_units:
                stats.check(path, cols)  # early check on the first block; repeated at the end
            yield out
            continue
        if len(kept[0]) or tf.n_nonfinite != state["counts"][0] or tf.n_dup != state["counts"][1]:
            yield emit(*kept)
    if state["nominal"] is None:
        kept = tuple(np.concatenate(x) for x in zip(*buf)) if buf else (np.zeros((0, 7)), np.zeros(0, np.int64), np.zeros(0, bool))
        if len(kept[0]) < 2:
            raise LogError(f"{path}: fewer than 2 valid IMU samples ({len(kept[0])} kept); cannot form an interval")
        state["nominal"] = _nominal_dt(kept[0][:, 0])
        yield emit(*kept)
    if check_units:
        stats.check(path, cols)
    if state["n_gaps"]:  # repaired: the next row spans the gap (rate x true interval, or the increment as given)
        warnings.warn(f"{path}: {state['n_gaps']} IMU interval(s) longer than {GAP_FACTOR:g} x the nominal "
                      f"{_num(state['nominal'])} s (samples missing from the file; first ending on line {state['gap_line']})",
                      LogWarning, stacklevel=2)
    tf.warn_duplicates()


def iter_imu_chunks(path, chunksize: int = 100_000, max_gap_s: float | None = None, axes=None,
                    check_units: bool = True, on_nonfinite: str = "drop") -> Iterator[ImuLog]:
    """Stream an IMU CSV in bounded memory: yields ImuLog chunks whose concatenation
    (:func:`concat_imu`) equals :func:`load_imu` exactly. The first chunk holds at least
    NOMINAL_WINDOW + 1 rows (needed for the nominal interval); a chunk may be empty when it only
    carries dropped-row counts. The unit check runs on the first chunk (a wrong-unit file fails
    before the rest is read) and again on the whole file after the last chunk, with the
    duplicate warning. ``axes``: an :class:`AxesMapping` (or three strings) applied to both vectors."""
    path = Path(path)
    names = _read_header(path)
    kind, cols = _imu_kind(path, names)
    if chunksize < 1:
        raise ValueError(f"chunksize must be >= 1, got {chunksize}")
    return _imu_process(_blocks(path, names, cols, chunksize), path, kind, cols, max_gap_s, axes, check_units,
                        on_nonfinite)


def concat_imu(chunks: Iterable[ImuLog]) -> ImuLog:
    """One ImuLog from consecutive chunks (arrays concatenated, counters summed)."""
    chunks = list(chunks)
    if not chunks:
        raise LogError("concat_imu: no chunks")
    c0 = chunks[0]
    return ImuLog(
        np.concatenate([c.t for c in chunks]),
        np.concatenate([c.dt for c in chunks]),
        np.concatenate([c.dtheta for c in chunks]),
        np.concatenate([c.dv for c in chunks]),
        np.concatenate([c.flags for c in chunks]),
        c0.nominal_dt,
        c0.kind,
        c0.source,
        sum(c.n_dropped_nonfinite for c in chunks),
        sum(c.n_duplicates for c in chunks),
        tuple(g for c in chunks for g in c.gaps),
        next((c.first_nonfinite_line for c in chunks if c.first_nonfinite_line is not None), None),
        next((c.first_duplicate_line for c in chunks if c.first_duplicate_line is not None), None),
        np.concatenate([c.lines for c in chunks]) if all(c.lines is not None for c in chunks) else None,
    )


def load_imu(path, max_gap_s: float | None = None, axes=None, check_units: bool = True,
             on_nonfinite: str = "drop") -> ImuLog:
    """Load an IMU CSV (increment or rate form, recognised from the header) as increments.
    ``on_nonfinite="error"`` refuses an increment log with a non-finite sample (LogError naming
    the line and column) instead of dropping it."""
    return concat_imu(iter_imu_chunks(path, _DEFAULT_CHUNK, max_gap_s, axes, check_units, on_nonfinite))


def imu_log_from_frame(df: pd.DataFrame, source: str = "<DataFrame>", max_gap_s: float | None = None, axes=None,
                       check_units: bool = True, lines=None, on_nonfinite: str = "drop") -> ImuLog:
    """The same processing as :func:`load_imu` for a DataFrame in the CSV schema (increment or
    rate columns). Messages call row i "line i + 2", as if it had been read from a CSV file with
    a header, unless ``lines`` gives the line numbers."""
    kind, cols = _imu_kind(source, [str(c) for c in df.columns])
    vals = df.loc[:, list(cols)].to_numpy(np.float64)
    lines = np.arange(len(vals), dtype=np.int64) + 2 if lines is None else np.asarray(lines, np.int64)
    if len(vals) == 0:
        raise LogError(f"{source}: no data rows")
    return concat_imu(_imu_process(iter([(vals, lines)]), source, kind, cols, max_gap_s, axes, check_units,
                                   on_nonfinite))


# ---- GPS, baro, truth ---------------------------------------------------------------------


def _table(path: Path, required, groups, check_units, checker, skip=()):
    names = _read_header(path)
    _check_columns(path, [c for c in names if c not in skip], required, groups)
    cols = list(required) + [c for g in groups for c in g if c in names]
    tf = _TimeFilter(path)
    parts = [tf.apply(v, ln)[:2] for v, ln in _blocks(path, names, cols, None)]
    vals = np.concatenate([p[0] for p in parts])
    lines = np.concatenate([p[1] for p in parts])
    tf.warn_duplicates()
    df = pd.DataFrame(vals, columns=cols)
    checker(path, df, lines, check_units)
    df.attrs.update(source=str(path), n_dropped_nonfinite=tf.n_nonfinite, n_duplicates=tf.n_dup,
                    first_nonfinite_line=tf.first_nonfinite, first_duplicate_line=tf.first_dup[0] if tf.first_dup else None)
    return df


def _range_check(path, df, lines, column, lo, hi, what):
    x = df[column].to_numpy()
    bad = (x < lo) | (x > hi)
    if bad.any():
        k = np.flatnonzero(bad)[0]
        raise LogError(f"{_loc(path, lines[k], column)}: {float(x[k])!r} is outside {what}")


def _check_alt(path, df, lines, check_units, column="alt_m"):
    _range_check(path, df, lines, column, ALT_MIN_M, np.inf, f"the plausible range (>= {ALT_MIN_M:g} m)")
    if check_units:
        h = df[column].to_numpy()
        if len(h) and h.max() > ALT_MAX_M:
            k = int(np.argmax(h))
            raise LogError(
                f"{_loc(path, lines[k], column)}: altitude reaches {h[k]:.6g} m, above {ALT_MAX_M / 1000:g} km (no aircraft "
                f"flies that high): likely in feet ({h[k]:.6g} ft = {h[k] * FT:.6g} m; multiply by 0.3048); or pass "
                "check_units=False"
            )


def _latlon_look_like_radians(t, lat, lon, vn=None, ve=None):
    """(verdict, evidence) for lat/lon columns labelled degrees; see the LATLON_* notes."""
    if not (np.all(np.abs(lat) <= math.pi / 2) and np.all(np.abs(lon) <= math.pi)):
        return False, ""
    if max(np.abs(lat).max(), np.abs(lon).max()) < LATLON_NEAR_ZERO:
        return False, ""
    r = 6371000.0  # mean earth radius: a speed ratio test needs no ellipsoid
    latr = np.radians(lat)
    dn = np.diff(latr) * r
    de = np.diff(np.radians(lon)) * r * np.cos(latr[:-1])
    dtt = np.diff(t)
    ok = dtt > 0
    speed_deg = np.hypot(dn, de)[ok] / dtt[ok]  # ground speed if the values are degrees
    if vn is not None and len(speed_deg):
        sp = 0.5 * (np.hypot(vn, ve)[1:] + np.hypot(vn, ve)[:-1])[ok]
        moving = sp > LATLON_MIN_SPEED_MPS
        if moving.sum() >= 3:
            ratio = float(np.median(speed_deg[moving] / sp[moving]))
            if ratio < 0.1:  # radians read as degrees move 1/57.3 = 0.017 as fast as the velocity says
                return True, f"; the positions move {1 / max(ratio, 1e-12):.3g} x slower than the velocity columns say"
            if ratio > 0.3:
                return False, ""
    if len(speed_deg) and np.percentile(speed_deg * (180.0 / math.pi), 90) > LATLON_RAD_MAX_SPEED_MPS:
        return False, ""  # read as radians the track would move faster than Mach 3: degrees
    return True, ""


def _check_latlon(path, df, lines, check_units, vel=True):
    _range_check(path, df, lines, "lat_deg", -90.0, 90.0, "[-90, 90] deg")
    _range_check(path, df, lines, "lon_deg", -180.0, 360.0, "[-180, 360] deg")
    if not check_units or len(df) == 0:
        return
    lat, lon = df["lat_deg"].to_numpy(), df["lon_deg"].to_numpy()
    v = (df["vn_mps"].to_numpy(), df["ve_mps"].to_numpy()) if vel and "vn_mps" in df else (None, None)
    rad, why = _latlon_look_like_radians(df["t_s"].to_numpy(), lat, lon, *v)
    if rad:
        raise LogError(
            f"{path}: columns 'lat_deg'/'lon_deg': every value lies within +-pi/2 / +-pi (lat {lat.min():.6g}..{lat.max():.6g}, "
            f"lon {lon.min():.6g}..{lon.max():.6g}){why}: they look like radians labelled degrees (convert with "
            "numpy.degrees); if this really is a log near 0 N 0 E in degrees, pass check_units=False"
        )


def _check_gps(path, df, lines, check_units):
    _check_latlon(path, df, lines, check_units)
    _check_alt(path, df, lines, check_units)
    for c in GPS_SD_COLUMNS:
        if c in df:
            _range_check(path, df, lines, c, np.nextafter(0.0, 1.0), np.inf, "(0, inf): a standard deviation must be > 0")


def _check_truth(path, df, lines, check_units):
    _check_latlon(path, df, lines, check_units)
    _check_alt(path, df, lines, check_units)
    _range_check(path, df, lines, "roll_deg", -180.0, 180.0, "[-180, 180] deg")
    _range_check(path, df, lines, "pitch_deg", -90.0, 90.0, "[-90, 90] deg")
    _range_check(path, df, lines, "yaw_deg", -180.0, 360.0, "[-180, 360] deg")


def load_gps(path, check_units: bool = True, ignore_extra: bool = False) -> pd.DataFrame:
    """GPS fixes: GPS_COLUMNS [+ GPS_SD_COLUMNS] [+ GPS_VEL_COLUMNS] [+ GPS_VEL_SD_COLUMNS]
    [+ quality], in that order, float64. Non-finite rows are dropped (``attrs['n_dropped_nonfinite']``),
    duplicates dropped with a warning (``attrs['n_duplicates']``). With ``ignore_extra`` a column
    of no known name (and not a near-miss of one) is not read and listed in ``attrs['ignored_columns']``."""
    groups = (GPS_SD_COLUMNS, GPS_VEL_COLUMNS, GPS_VEL_SD_COLUMNS, (GPS_QUALITY_COLUMN,))
    path = Path(path)
    if not ignore_extra:
        return _table(path, GPS_COLUMNS, groups, check_units, _check_gps)
    known = list(GPS_COLUMNS) + [c for g in groups for c in g]
    found = _read_header(path)
    extra = [c for c in found if c not in known and _closest(c, [k for k in known if k not in found]) is None]
    df = _table(path, GPS_COLUMNS, groups, check_units, _check_gps, skip=extra)
    df.attrs["ignored_columns"] = extra
    return df


def load_baro(path, check_units: bool = True) -> pd.DataFrame:
    """Barometric altitude: BARO_COLUMNS, float64; same row rules as :func:`load_gps`."""
    return _table(Path(path), BARO_COLUMNS, (), check_units, _check_alt)


def load_truth(path, check_units: bool = True) -> pd.DataFrame:
    """Reference trajectory: TRUTH_COLUMNS (degrees as in the file), float64."""
    return _table(Path(path), TRUTH_COLUMNS, (), check_units, _check_truth)


def _span(x, what):
    if isinstance(x, ImuLog):
        t, src = x.t, x.source
    elif isinstance(x, pd.DataFrame):
        t, src = x["t_s"].to_numpy(), x.attrs.get("source", what)
    else:
        t, src = np.asarray(x, float), what
    if len(t) == 0:
        raise LogError(f"{src}: no samples")
    return float(t[0] - (x.dt[0] if isinstance(x, ImuLog) else 0.0)), float(t[-1]), src


def check_overlap(imu, gps) -> tuple[float, float]:
    """The common time interval of an IMU log (ImuLog, DataFrame or times) and GPS fixes;
    LogError naming both ranges when they do not overlap."""
    a0, a1, sa = _span(imu, "IMU")
    b0, b1, sb = _span(gps, "GPS")
    lo, hi = max(a0, b0), min(a1, b1)
    if lo > hi:
        raise LogError(
            f"no time overlap: IMU {sa} covers {a0!r}..{a1!r} s, GPS {sb} covers {b0!r}..{b1!r} s "
            "(different time bases? e.g. GPS seconds of week against time since power-on)"
        )
    return lo, hi


def check_altitude_units(gps: pd.DataFrame, baro: pd.DataFrame) -> float | None:
    """Compare GPS and baro altitude over their common times: a slope (or level ratio) of
    ~3.28 means one of them is in feet (LogError naming which). Returns the slope of baro
    against GPS altitude, or None when neither climbs nor sits high enough to tell."""
    tg, hg = gps["t_s"].to_numpy(), gps["alt_m"].to_numpy()
    tb, hb = baro["t_s"].to_numpy(), baro["alt_m"].to_numpy()
    m = (tg >= tb[0]) & (tg <= tb[-1]) if len(tb) else np.zeros(len(tg), bool)
    if m.sum() < 10:
        return None
    hg = hg[m]
    hbi = np.interp(tg[m], tb, hb)
    if np.percentile(hg, 95) - np.percentile(hg, 5) > 100.0 and np.ptp(hbi) > 100.0:
        slope = float(np.polyfit(hg, hbi, 1)[0])  # climbs and descents: d(baro)/d(gps)
    elif abs(np.median(hg)) > 300.0 and abs(np.median(hbi)) > 300.0:
        slope = float(np.median(hbi) / np.median(hg))  # level flight high up: ratio of levels
    else:
        return None
    sg, sb = gps.attrs.get("source", "GPS"), baro.attrs.get("source", "baro")
    if FT_RATIO_BAND[0] < slope < FT_RATIO_BAND[1]:
        raise LogError(f"{sb}: column 'alt_m' changes {slope:.3g} x as fast as GPS alt_m in {sg} (1 m = 3.281 ft): the "
                       "baro altitude is likely in feet (multiply by 0.3048)")
    if 1.0 / FT_RATIO_BAND[1] < slope < 1.0 / FT_RATIO_BAND[0]:
        raise LogError(f"{sg}: column 'alt_m' changes {1 / slope:.3g} x as fast as baro alt_m in {sb} (1 m = 3.281 ft): "
                       "the GPS altitude is likely in feet (multiply by 0.3048)")
    return slope


# ---- KF-GINS / i2Nav text formats ----------------------------------------------------------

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


# ---- sensor -> body axes -------------------------------------------------------------------

_AXIS_RE = re.compile(r"^\s*([+-]?)\s*([xyz])\s*$", re.IGNORECASE)


def _axes_matrix(axes) -> np.ndarray:
    return (axes if isinstance(axes, AxesMapping) else AxesMapping(tuple(axes))).mat_bs


@dataclasses.dataclass(frozen=True)
class AxesMapping:
    """Which sensor axis each body (FRD) axis is: ``("y", "x", "-z")`` means body_x = sensor_y,
    body_y = sensor_x, body_z = -sensor_z (a sensor mounted x-right, y-forward, z-up). Must be a
    proper rotation (det = +1); a reflection or a repeated axis is a ValueError."""

    axes: tuple[str, str, str] = ("x", "y", "z")

    def __post_init__(self):
        axes = self.axes
        if isinstance(axes, str) or len(axes) != 3:
            raise ValueError(f"axes mapping {axes!r}: give three axis names such as ('y', 'x', '-z')")
        m = np.zeros((3, 3))
        for i, a in enumerate(axes):
            hit = _AXIS_RE.match(a) if isinstance(a, str) else None
            if hit is None:
                raise ValueError(f"axes mapping {tuple(axes)!r}: body {'xyz'[i]} = {a!r} is not one of x, y, z, -x, -y, -z")
            j = "xyz".index(hit.group(2).lower())
            if m[:, j].any():
                raise ValueError(f"axes mapping {tuple(axes)!r}: sensor axis {'xyz'[j]} is used twice")
            m[i, j] = -1.0 if hit.group(1) == "-" else 1.0
        if np.linalg.det(m) < 0:
            raise ValueError(
                f"axes mapping {tuple(axes)!r} is a reflection (det = -1), not a rotation: one sign is wrong or the "
                "sensor frame is left-handed (flip the sign of one axis)"
            )
        object.__setattr__(self, "_m", m)

    @property
    def mat_bs(self) -> np.ndarray:
        """Projection from sensor to body axes: vec_b = mat_bs @ vec_s."""
        return self._m.copy()


def remap_axes(vec_sensor, mapping) -> np.ndarray:
    """Sensor-axes vectors (3,) or (n, 3) resolved in body axes; ``mapping`` an AxesMapping
    or three strings."""
    v = np.asarray(vec_sensor, float)
    if v.shape[-1] != 3:
        raise ValueError(f"remap_axes: expected vectors of 3 components, got shape {v.shape}")
    return v @ _axes_matrix(mapping).T
