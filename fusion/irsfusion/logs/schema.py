"""The log schema's shared parts: flags and unit-sanity thresholds, :class:`LogError` and
:class:`LogWarning`, the file/line/column message helpers, the checked CSV and text block reader
and the streaming time checks every log goes through (see :mod:`irsfusion.logs`)."""

from __future__ import annotations

import csv
import difflib
import math
import warnings
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from ..logerrors import LogError, LogWarning  # defined apart, for the command line's start (issue 26)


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
# Odometer speed: a road vehicle stays below 100 m/s (360 km/h); a larger |speed_mps| is a unit
# slip (km/h, mm/s) or a corrupt reading
ODO_MAX_SPEED_MPS = 100.0

KFGINS_FILES = {"imu": "imu.txt", "gps": "gnss.txt", "truth": "truth.nav"}  # export_kfgins names
SECONDS_PER_WEEK = 604800.0

_NAN_TEXT = frozenset({"", "nan", "-nan", "+nan"})  # text read as a missing value (NaN)
_DEFAULT_CHUNK = 1_000_000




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
