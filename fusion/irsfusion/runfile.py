"""Recorded logs through the free-inertial and aided solutions: the run behind ``irsfusion run``.

A *run file* (TOML) names the logs and says what the sensors are; :func:`run_logs` loads and
checks everything, initializes the navigation state (from the run file, the first GPS fix and a
stationary coarse alignment), runs the free-inertial mechanization and the aided filter, and
evaluates both against a reference trajectory when one is given. :func:`run_and_write` writes
the tables only after the whole run succeeded (:func:`irsfusion.outputs.write_outputs`), so a bad
input leaves the output directory untouched.

Run file (paths relative to the run file; every key but ``[logs] imu``/``gps`` and ``[imu] spec``
optional; a full commented example is ``examples/demo_run.toml``)::

    [logs]
    format = "csv"                # "csv" (our schema, logs.py) or "kfgins" (KF-GINS text files)
    imu = "imu.csv"               # kfgins: "imu.txt"
    gps = "gps.csv"               # csv only; kfgins: gnss = "gnss.txt"
    baro = "baro.csv"             # optional, our CSV schema in both formats
    truth = "truth.csv"           # optional reference; kfgins: "truth.nav"
    check_units = true            # unit-sanity tests of logs.py
    [imu]
    spec = "navigation"           # preset in models/ or an IMU spec file
    axes = ["y", "x", "-z"]       # body FRD axis i = sensor axis axes[i] (logs.AxesMapping)
    time_offset_s = 0.0           # added to the file's t_s (onto the common time base)
    max_gap_s = 0.5               # an IMU interval longer than this is an error
    [gps]
    spec = "gps_sps"
    lever_arm_m = [2.0, 0.0, -1.5]   # IMU -> antenna, body FRD, m
    time_offset_s = 0.0
    sd = "auto"                   # fix noise: "log" (sd_*_m columns) | "spec" | "auto" (log if present)
    [baro]
    spec = "baro_adc"
    time_offset_s = 0.0
    [initial]
    alignment = "auto"            # "auto" | [t0_s, t1_s] | "none"
    heading_deg = 56.0            # used when gyrocompassing is refused or gyrocompass = false
    [filter]                      # scenario.FilterConfig keys
    error_model = "psi"

Initialization rules (each recorded in ``summary.json["initial"]``)
------------------------------------------------------------------
* ``[initial]`` may give ``t_s``, position (``lat_deg, lon_deg, alt_m``), velocity
  (``vn_mps, ve_mps, vd_mps``) and attitude (``roll_deg, pitch_deg, yaw_deg``), each group all or
  none. Attitude given means no alignment (``alignment`` must then be ``"none"`` or absent);
  attitude not given means alignment (default ``"auto"``).
* Alignment: ``"auto"`` looks for the first still period (:func:`alignment.detect_stationary`)
  in the first ``alignment_search_s`` (600 s) of the IMU log; a detected period that ends in
  motion loses its last ``ALIGN_END_MARGIN_S`` (the onset of motion hides in a window average
  for a fraction of a window). ``[t0, t1]`` uses that window as given. Navigation starts at the
  window start (the state is constant over the still window), or at ``t_s`` inside it.
* Heading: gyrocompassing (:func:`alignment.align`) when its predicted sigma is within
  ``max_heading_sd_deg`` (5 deg, the limit of alignment.py) and ``gyrocompass = true``;
  otherwise ``heading_deg`` (sigma ``heading_sd_deg``) when given; otherwise the GPS course of
  the first fix after the window faster than ``COURSE_MIN_SPEED_MPS``
  (:func:`alignment.heading_from_gps_course`; from the velocity columns, else from the
  displacement to the next fix), carried back to the start through the gyros: the mechanization
  is run from the levelled attitude to that fix and the initial yaw is turned by the difference
  (twice, so that the earth-rate compensation uses the right heading). Valid without sideslip or
  crab (a ground roll). ``heading_source`` names the choice: ``gyrocompass``, ``given``,
  ``gps_course`` or ``initial`` (attitude from the run file).
* Position: the run file, else the first GPS fix inside the still window (aligned), else the
  first fix at or after ``t_s`` (or the IMU start), where navigation then starts; the antenna
  fix is moved to the IMU by the lever arm, and by v x (t_nav - t_fix) onto the IMU sample.
* Velocity: the run file, else zero (aligned: at rest), else the fix's velocity columns (antenna
  velocity, lever-arm term neglected), else the difference of the first two fixes.
* Filter initial sigmas (``init_pos_sd_m``, ``init_vel_sd_mps``, ``init_att_sd_deg``) follow the
  source of each part unless ``[filter]`` gives them: the GPS sigma of the fix (largest axis),
  the GPS velocity sigma, sqrt(2) sigma_h / dt for a position difference, the alignment sigmas.

Evaluation: when a truth log is given, errors are computed at the truth times inside the run
(the navigation solution interpolated to them, exactly the sample where a truth time lies within
``MATCH_TOL_S`` of an IMU time); the solution CSVs carry the error columns on rows that have a
truth sample at their time (NaN elsewhere). ``vs_gps`` compares each solution with the GPS fixes
(antenna position, at the IMU sample at or just after each fix) with or without truth.

GPS outages (``--gps-outages``, :func:`parse_gps_outages`): comma-separated items, times in
seconds after the navigation start: ``START:DURATION`` (one outage) or
``DURATION@PERIOD[+FIRST]`` (a DURATION-long outage every PERIOD seconds, the first one at FIRST,
default PERIOD, up to the end of the run), e.g. ``300:60,60@180+400``. Fixes with t in
[start, start + duration) are removed before the aided run. Per outage the summary reports,
against truth, the error at the end (:func:`navigator.outage_stats`) and the drift (error change)
over it; with or without truth, the innovation of the first fix after it (INS antenna minus GPS,
which includes the GPS error); their mean, RMS and max (basis: truth when given).

Large logs: ``chunksize`` streams a CSV IMU log through :func:`logs.iter_imu_chunks`; the
free-inertial solution is integrated chunk by chunk with the coning/sculling increments carried
across chunks, and the aided filter runs chunk by chunk carrying its state
(:func:`navigator.run_aided_chunk`: navigation state, P, sensor-error estimates, increments,
covariance-grid accumulators), both equal to the single-chunk run bit for bit. Only the output
rows (``output_rate_hz``), the solution and the filter sigmas at the truth times, NEES at the GPS
epochs and the innovations are kept, so memory is bounded by the chunk (and the GPS/baro/truth
logs, which are read whole); every statistic (errors, NEES, fraction within 3 sigma, outage
figures) is computed from those, exactly as in the whole-file run (which takes the same path
with one chunk). Periodic GPS outages are decided by the run's end: chunks are read ahead by
the outage duration. The covariance grid step comes from the median IMU interval of the first
chunk (of the whole log in a whole-file run).
"""

from __future__ import annotations

import dataclasses
import datetime
import collections
import itertools
import math
import re
from pathlib import Path

import numpy as np
import pandas as pd

from . import __version__, alignment, attitude, earth, logs, metrics, outputs
from .columns import BARO_COLUMNS, GPS_COLUMNS, GPS_SD_COLUMNS, GPS_VEL_COLUMNS, SD_COLUMNS, TRUTH_COLUMNS
from .config import ConfigError, from_mapping, load_toml, where
from .logs import LogError
from .pipeline import spec_dict
from .scenario import FilterConfig
from .strapdown import NAV_SIZE, run_free_chunk
from .units import DPH, UG

__all__ = [
    "RunFile", "RunResult", "load_runfile", "parse_gps_outages", "outage_windows", "run_logs", "write_run",
    "run_and_write", "write_sim_logs", "cli_run",
]

ALIGN_END_MARGIN_S = alignment.WINDOW_S  # trimmed from a detected still period that ends in motion
COURSE_MIN_SPEED_MPS = 10.0  # GPS course as heading: 0.1 m/s velocity noise -> 0.6 deg
MATCH_TOL_S = 1e-6  # a truth (or GPS) time this close to an IMU time is taken as simultaneous
FORMATS = ("csv", "kfgins")
_TOP_KEYS = ("name", "description", "logs", "imu", "gps", "baro", "initial", "filter")


# ---- run file -----------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class LogsSection:
    imu: str
    gps: str | None = None
    gnss: str | None = None
    baro: str | None = None
    truth: str | None = None
    format: str = "csv"
    check_units: bool = True

    def validate(self):
        if self.format not in FORMATS:
            raise ValueError(f"format must be one of {', '.join(FORMATS)}, got {self.format!r}")
        want, other = ("gps", "gnss") if self.format == "csv" else ("gnss", "gps")
        if getattr(self, other) is not None:
            raise ValueError(f"{other}: not a key of format {self.format!r}; name the GPS file {want} = ...")
        if getattr(self, want) is None:
            raise ValueError(f"{want}: required key is missing (the GPS log)")


@dataclasses.dataclass(frozen=True)
class ImuSection:
    spec: str
    axes: tuple[str, str, str] = ("x", "y", "z")
    time_offset_s: float = 0.0
    max_gap_s: float | None = None

    def validate(self):
        logs.AxesMapping(tuple(self.axes))
        if self.max_gap_s is not None and not self.max_gap_s > 0:
            raise ValueError(f"max_gap_s must be > 0, got {self.max_gap_s}")


@dataclasses.dataclass(frozen=True)
class GpsSection:
    spec: str = "gps_sps"
    lever_arm_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    time_offset_s: float = 0.0
    sd: str = "auto"  # position noise per fix: "auto" | "log" | "spec" (GPS_SD_CHOICES)

    def validate(self):
        if self.sd not in GPS_SD_CHOICES:
            raise ValueError(f"sd: expected one of {', '.join(repr(c) for c in GPS_SD_CHOICES)}, got {self.sd!r}")


# [gps] sd: where the filter takes a fix's position noise from. "log": the fix's own
# sd_north_m/sd_east_m/sd_down_m columns (KF-GINS sigma columns), required; "spec": the [gps]
# spec's sigmas, the columns ignored; "auto": the columns when the log carries them, else the spec.
GPS_SD_CHOICES = ("auto", "log", "spec")


@dataclasses.dataclass(frozen=True)
class BaroSection:
    spec: str = "baro_adc"
    time_offset_s: float = 0.0


_GROUPS = (("lat_deg", "lon_deg", "alt_m"), ("vn_mps", "ve_mps", "vd_mps"), ("roll_deg", "pitch_deg", "yaw_deg"))


@dataclasses.dataclass(frozen=True)
class InitialSection:
    t_s: float | None = None
    lat_deg: float | None = None
    lon_deg: float | None = None
    alt_m: float | None = None
    vn_mps: float | None = None
    ve_mps: float | None = None
    vd_mps: float | None = None
    roll_deg: float | None = None
    pitch_deg: float | None = None
    yaw_deg: float | None = None
    heading_deg: float | None = None
    heading_sd_deg: float = 2.0
    gyrocompass: bool = True
    max_heading_sd_deg: float = math.degrees(alignment.MAX_HEADING_SIGMA_RAD)
    alignment_search_s: float = 600.0

    def validate(self):
        for g in _GROUPS:
            have = [k for k in g if getattr(self, k) is not None]
            if have and len(have) != 3:
                raise ValueError(f"{', '.join(g)} go together; got only {', '.join(have)}")
        if self.lat_deg is not None and not -90.0 <= self.lat_deg <= 90.0:
            raise ValueError(f"lat_deg must be within [-90, 90], got {self.lat_deg}")
        for k in ("heading_sd_deg", "max_heading_sd_deg", "alignment_search_s"):
            if not getattr(self, k) > 0:
                raise ValueError(f"{k} must be > 0, got {getattr(self, k)}")

    def group(self, i):
        g = _GROUPS[i]
        return None if getattr(self, g[0]) is None else tuple(float(getattr(self, k)) for k in g)


@dataclasses.dataclass(frozen=True)
class RunFile:
    """A validated run file; paths resolved against the file's folder."""

    path: Path
    name: str
    description: str
    logs: LogsSection
    imu_path: Path
    gps_path: Path
    baro_path: Path | None
    truth_path: Path | None
    imu: ImuSection
    gps: GpsSection
    baro: BaroSection | None
    initial: InitialSection
    alignment: object  # "auto" | "none" | (t0, t1) | None (not given)
    filter: FilterConfig
    filter_keys: frozenset  # the [filter] keys the file gives (the others may follow the data)
    imu_spec: object
    gps_spec: object
    baro_spec: object | None


def _alignment_value(v, path):
    loc = where(path, "initial", "alignment")
    if isinstance(v, str):
        if v not in ("auto", "none"):
            raise ConfigError(f'{loc}: expected "auto", "none" or [t0_s, t1_s], got {v!r}')
        return v
    if isinstance(v, list) and len(v) == 2 and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
        t0, t1 = float(v[0]), float(v[1])
        if not (math.isfinite(t0) and math.isfinite(t1) and t1 > t0):
            raise ConfigError(f"{loc}: the window [t0_s, t1_s] needs finite t1 > t0, got {v!r}")
        return (t0, t1)
    raise ConfigError(f'{loc}: expected "auto", "none" or [t0_s, t1_s], got {v!r}')


def load_runfile(path) -> RunFile:
    """Read and validate a run file; every problem is a ConfigError naming the file and key."""
    from .sensors.baro import load_baro_spec
    from .sensors.gps import load_gps_spec
    from .sensors.imu import load_imu_spec

    path = Path(path)
    data = load_toml(path)
    unknown = sorted(set(data) - set(_TOP_KEYS))
    if unknown:
        raise ConfigError(f"{where(path, None, unknown[0])}: unknown key (known: {', '.join(_TOP_KEYS)})")
    for key in ("logs", "imu"):
        if key not in data:
            raise ConfigError(f"{where(path, key)}: required table is missing")
    for key in ("name", "description"):
        if not isinstance(data.get(key, ""), str):
            raise ConfigError(f"{where(path, None, key)}: expected a string")
    lg = from_mapping(LogsSection, data["logs"], path, "logs")
    base = path.parent

    def file_of(key, value):
        if value is None:
            return None
        p = Path(value)
        p = p if p.is_absolute() else base / p
        if not p.is_file():
            raise ConfigError(f"{where(path, 'logs', key)}: file not found: {p}")
        return p

    gps_key = "gps" if lg.format == "csv" else "gnss"
    imu_p, gps_p = file_of("imu", lg.imu), file_of(gps_key, getattr(lg, gps_key))
    baro_p, truth_p = file_of("baro", lg.baro), file_of("truth", lg.truth)
    imu = from_mapping(ImuSection, data["imu"], path, "imu")
    gps = from_mapping(GpsSection, data.get("gps", {}), path, "gps")
    if "baro" in data and baro_p is None:
        raise ConfigError(f"{where(path, 'baro')}: a [baro] table without [logs] baro (the baro log)")
    baro = from_mapping(BaroSection, data.get("baro", {}), path, "baro") if baro_p is not None else None
    init_data = dict(data.get("initial", {})) if isinstance(data.get("initial", {}), dict) else data["initial"]
    align_v = _alignment_value(init_data.pop("alignment"), path) if isinstance(init_data, dict) and "alignment" in init_data else None
    initial = from_mapping(InitialSection, init_data, path, "initial")
    if initial.group(2) is not None and align_v not in (None, "none"):
        raise ConfigError(f'{where(path, "initial", "alignment")}: roll_deg/pitch_deg/yaw_deg are given: set alignment = '
                          '"none" or remove the attitude')
    if initial.group(2) is None and align_v == "none":
        raise ConfigError(f'{where(path, "initial", "alignment")}: "none" needs roll_deg, pitch_deg and yaw_deg '
                          '(the attitude must come from somewhere)')
    fdata = data.get("filter", {})
    if isinstance(fdata, dict):
        for k in ("imu_spec", "gps_spec", "baro_spec"):
            if k in fdata:
                raise ConfigError(f"{where(path, 'filter', k)}: in a run file the filter believes the [{k[:-5]}] spec; "
                                  "give it there")
    filt = from_mapping(FilterConfig, fdata, path, "filter")
    imu_spec = load_imu_spec(imu.spec, path, "imu.spec")
    gps_spec = load_gps_spec(gps.spec, path, "gps.spec")
    baro_spec = load_baro_spec(baro.spec, path, "baro.spec") if baro is not None else None
    return RunFile(path, data.get("name", path.stem), data.get("description", ""), lg, imu_p, gps_p, baro_p, truth_p,
                   imu, gps, baro, initial, align_v, filt, frozenset(fdata) if isinstance(fdata, dict) else frozenset(),
                   imu_spec, gps_spec, baro_spec)


# ---- GPS outages --------------------------------------------------------------------------

_NUM = r"([0-9]+(?:\.[0-9]*)?|\.[0-9]+)"
_EXPLICIT_RE = re.compile(rf"^{_NUM}:{_NUM}$")
_PERIODIC_RE = re.compile(rf"^{_NUM}@{_NUM}(?:\+{_NUM})?$")


def parse_gps_outages(text) -> tuple:
    """``"300:60,60@180+400"`` -> (("once", 300, 60), ("every", 60, 180, 400)); ValueError
    naming the bad item. Times in seconds after the navigation start (module docstring)."""
    if text is None:
        return ()
    if not isinstance(text, str):  # already a sequence of (start, duration)
        out = []
        for i, item in enumerate(text):
            s, d = (float(x) for x in item)
            if not (s >= 0 and d > 0):
                raise ValueError(f"gps outage {i}: start must be >= 0 and duration > 0, got {list(item)}")
            out.append(("once", s, d))
        return tuple(out)
    items = [x.strip() for x in text.split(",")]
    out = []
    for it in items:
        if not it:
            raise ValueError(f"--gps-outages {text!r}: empty item (two commas or a trailing comma)")
        m = _EXPLICIT_RE.match(it)
        if m:
            s, d = float(m.group(1)), float(m.group(2))
            if not d > 0:
                raise ValueError(f"--gps-outages item {it!r}: duration must be > 0")
            out.append(("once", s, d))
            continue
        m = _PERIODIC_RE.match(it)
        if m:
            d, p = float(m.group(1)), float(m.group(2))
            first = float(m.group(3)) if m.group(3) is not None else p
            if not (d > 0 and p > d):
                raise ValueError(f"--gps-outages item {it!r}: need 0 < DURATION < PERIOD in DURATION@PERIOD")
            out.append(("every", d, p, first))
            continue
        raise ValueError(f"--gps-outages item {it!r}: expected START:DURATION or DURATION@PERIOD[+FIRST] (seconds "
                         "after the navigation start), e.g. 300:60 or 60@180+400")
    return tuple(out)


def outage_windows(items, t0: float, t1: float) -> list[tuple[float, float]]:
    """Absolute (start, duration) windows of parsed outage items for a run over [t0, t1];
    periodic items repeat while the outage ends by t1. ValueError when windows overlap."""
    wins = []
    for it in items:
        if it[0] == "once":
            wins.append((t0 + it[1], it[2]))
        else:
            _, d, p, first = it
            k = 0
            while t0 + first + k * p + d <= t1:
                wins.append((t0 + first + k * p, d))
                k += 1
    wins.sort()
    for (s0, d0), (s1, _) in zip(wins, wins[1:]):
        if s1 < s0 + d0:
            raise ValueError(f"GPS outages overlap: {s0 - t0:g}+{d0:g} s and {s1 - t0:g} s after the start")
    return wins


def _remove_fixes(gps, wins):
    t = gps["t_s"].to_numpy()
    keep = np.ones(len(t), bool)
    counts = []
    for s, d in wins:
        m = (t >= s) & (t < s + d)
        counts.append(int(m.sum()))
        keep &= ~m
    return gps[keep].reset_index(drop=True), counts


# ---- the free-inertial loop with carried coning/sculling state ------------------------------


# ---- interpolation, truth, GPS comparison ---------------------------------------------------


def _wrap(a):
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def _interp_nav(T, nav, tq):
    """States (n, 10) at increasing times T -> at times tq inside [T[0], T[-1]]: the sample itself
    within MATCH_TOL_S, else linear in position/velocity (longitude wrapped) and normalized
    linear in the quaternion (hemisphere-aligned; error O(angle^3) over one interval)."""
    tq = np.asarray(tq, float)
    i = np.minimum(np.searchsorted(T, tq - MATCH_TOL_S), len(T) - 1)
    out = nav[i].copy()
    ne = np.abs(T[i] - tq) > MATCH_TOL_S
    if ne.any():
        i1 = np.maximum(i[ne], 1)
        i0 = i1 - 1
        w = ((tq[ne] - T[i0]) / (T[i1] - T[i0]))[:, None]
        a, b = nav[i0], nav[i1]
        o = a[:, :6] + w * (b[:, :6] - a[:, :6])
        o[:, 1] = a[:, 1] + w[:, 0] * _wrap(b[:, 1] - a[:, 1])
        qa, qb = a[:, 6:], b[:, 6:]
        qb = qb * np.where(np.einsum("ki,ki->k", qa, qb) < 0, -1.0, 1.0)[:, None]
        qq = qa + w * (qb - qa)
        out[ne] = np.column_stack([o, qq / np.linalg.norm(qq, axis=1, keepdims=True)])
    return out


class _Truth:
    """The reference log as navigation states (rad, SI) for the evaluation."""

    def __init__(self, df):
        self.t = df["t_s"].to_numpy()
        rpy = np.radians(df[["roll_deg", "pitch_deg", "yaw_deg"]].to_numpy())
        self.states = np.column_stack([np.radians(df["lat_deg"].to_numpy()), np.radians(df["lon_deg"].to_numpy()),
                                       df["alt_m"].to_numpy(), df[["vn_mps", "ve_mps", "vd_mps"]].to_numpy(),
                                       attitude.euler_to_quat_batch(np.ascontiguousarray(rpy))])

    def at(self, tq):
        """Truth interpolated to times tq (within its span)."""
        return _interp_nav(self.t, self.states, tq)

    def covers(self, tq):
        tq = np.asarray(tq, float)
        return (tq >= self.t[0] - MATCH_TOL_S) & (tq <= self.t[-1] + MATCH_TOL_S)


def _errors(nav, ref):
    return metrics.nav_errors(nav, ref[:, 0], ref[:, 1], ref[:, 2], ref[:, 3:6], ref[:, 6:10])


def _antenna_vs_fix(nav, gps_lla, lever):
    """Antenna position of the solution minus the GPS fix, NED m (radii at the fix)."""
    from .sensors.gps import ned_to_lla_offset

    lever_n = attitude.quat_to_mat_batch(np.ascontiguousarray(nav[:, 6:10])) @ np.asarray(lever, float)
    dlat, dlon, dalt = ned_to_lla_offset(nav[:, 0], nav[:, 2], lever_n)
    dn, de, dd = earth.local_ned_offset(nav[:, 0] + dlat, nav[:, 1] + dlon, nav[:, 2] + dalt,
                                        gps_lla[:, 0], gps_lla[:, 1], gps_lla[:, 2])
    return np.stack([dn, de, dd], -1)


class _Accumulator:
    """Collects one solution over consecutive pieces (chunks): the decimated output rows, the
    solution at the truth times and at the GPS epochs. Pieces are (T (m+1,), nav (m+1, 10)) whose
    first row repeats the previous piece's last row (it is skipped, except for the first piece)."""

    def __init__(self, j0, step_rows, truth, gps, lever):
        self.j0, self.step, self.truth, self.lever = j0, step_rows, truth, lever
        self.gps_t = gps["t_s"].to_numpy() if gps is not None else np.zeros(0)
        self.gps_lla = (np.column_stack([np.radians(gps["lat_deg"].to_numpy()), np.radians(gps["lon_deg"].to_numpy()),
                                         gps["alt_m"].to_numpy()]) if gps is not None else np.zeros((0, 3)))
        self.rows_t, self.rows_nav, self.rows_j = [], [], []
        self.tr_idx, self.tr_nav = [], []
        self.g_t, self.g_d = [], []
        self.rows_x, self.tr_x = [], []  # extra per-sample arrays: at the output rows, at the truth times
        self.first = True
        self.t_end = None
        self.nav_end = None

    def add(self, jbase, T, nav, extra=()):
        """extra: arrays (m+1, ...) on the piece's samples (the aided sd, est) kept at the output
        rows and, at the sample at or just after each truth time, in ``tr_x``."""
        lo = 0 if self.first else 1
        t_lo = T[0] - (MATCH_TOL_S if self.first else -MATCH_TOL_S)
        self.first = False
        j = jbase + np.arange(lo, len(T))
        sel = np.flatnonzero((j - self.j0) % self.step == 0) + lo
        self.rows_t.append(T[sel])
        self.rows_nav.append(nav[sel])
        self.rows_j.append(jbase + sel)
        self.rows_x.append([x[sel] for x in extra])
        t_hi = T[-1] + MATCH_TOL_S
        if self.truth is not None:
            k = np.flatnonzero((self.truth.t > t_lo) & (self.truth.t <= t_hi))
            if len(k):
                self.tr_idx.append(k)
                self.tr_nav.append(_interp_nav(T, nav, self.truth.t[k]))
                i = np.minimum(np.searchsorted(T, self.truth.t[k] - MATCH_TOL_S), len(T) - 1)
                self.tr_x.append([x[i] for x in extra])
        k = np.flatnonzero((self.gps_t > t_lo) & (self.gps_t <= t_hi))
        if len(k):
            i = np.minimum(np.searchsorted(T, self.gps_t[k] - MATCH_TOL_S), len(T) - 1)
            self.g_t.append(self.gps_t[k])
            self.g_d.append(_antenna_vs_fix(nav[i], self.gps_lla[k], self.lever))
        self.t_end, self.nav_end = float(T[-1]), nav[-1].copy()

    def finish(self):
        cat = (lambda x, shape: np.concatenate(x) if x else np.zeros(shape))
        self.rows_t, self.rows_nav = cat(self.rows_t, (0,)), cat(self.rows_nav, (0, NAV_SIZE))
        self.rows_j = cat(self.rows_j, (0,)).astype(np.int64)
        self.tr_idx, self.tr_nav = cat(self.tr_idx, (0,)).astype(np.int64), cat(self.tr_nav, (0, NAV_SIZE))
        self.g_t, self.g_d = cat(self.g_t, (0,)), cat(self.g_d, (0, 3))
        self.rows_x = [np.concatenate(x) for x in zip(*self.rows_x)]
        self.tr_x = [np.concatenate(x) for x in zip(*self.tr_x)]
        if self.truth is not None and len(self.tr_idx):
            self.t_eval = self.truth.t[self.tr_idx]
            self.err = _errors(self.tr_nav, self.truth.states[self.tr_idx])
        else:
            self.t_eval, self.err = None, None
        return self

    def row_errors(self):
        """Errors at the output rows that have a truth sample at their time (NaN elsewhere)."""
        n = len(self.rows_t)
        err = {k: np.full((n, 3), np.nan) for k in ("pos", "vel", "euler", "phi")}
        if self.truth is None or n == 0:
            return err
        i = np.minimum(np.searchsorted(self.truth.t, self.rows_t - MATCH_TOL_S), len(self.truth.t) - 1)
        hit = np.flatnonzero(np.abs(self.truth.t[i] - self.rows_t) <= MATCH_TOL_S)
        if len(hit):
            e = _errors(self.rows_nav[hit], self.truth.states[i[hit]])
            for k in err:
                err[k][hit] = e[k]
        return err

    def frame(self):
        base = outputs.nav_frame(self.rows_t, self.rows_nav)
        if self.truth is None:
            return base
        return pd.concat([base, outputs.error_frame(self.row_errors())], axis=1)

    def summary(self):
        s = {"duration_s": float(self.t_end - self.rows_t[0]) if len(self.rows_t) else 0.0,
             "final": outputs.nav_frame(np.array([self.t_end]), self.nav_end[None]).iloc[0].to_dict()}
        if self.err is not None:
            s.update(metrics.summarize(self.t_eval, self.err))
            s["n_truth_samples"] = int(len(self.t_eval))
        if len(self.g_t):
            hor = np.hypot(self.g_d[:, 0], self.g_d[:, 1])
            s["vs_gps"] = {"n_fixes": int(len(self.g_t)), "horizontal_m": metrics._stats(hor),
                           "vertical_m": metrics._stats(self.g_d[:, 2])}
        return s


# ---- loading --------------------------------------------------------------------------------


def _shift_imu(log, off):
    if off == 0.0:
        return log
    return dataclasses.replace(log, t=log.t + off, gaps=tuple((a + off, b + off) for a, b in log.gaps))


def _shift_frame(df, off):
    if df is None:
        return None
    out = df.copy()
    if off != 0.0:
        out["t_s"] = out["t_s"] + off
    out.attrs = dict(df.attrs)
    return out


def _frame_info(df, path, off):
    if df is None:
        return None
    return {"file": str(path), "rows": int(len(df)), "dropped_nonfinite": int(df.attrs.get("n_dropped_nonfinite", 0)),
            "duplicates": int(df.attrs.get("n_duplicates", 0)), "time_offset_s": off,
            "t_first_s": float(df["t_s"].iloc[0]), "t_last_s": float(df["t_s"].iloc[-1])}


@dataclasses.dataclass
class _Inputs:
    chunks: object  # iterator of ImuLog
    gps: pd.DataFrame
    baro: pd.DataFrame | None
    truth: pd.DataFrame | None
    info: dict
    whole: logs.ImuLog | None  # the whole IMU log when not streaming


def _load_inputs(rf: RunFile, chunksize) -> _Inputs:
    lg, axes = rf.logs, logs.AxesMapping(tuple(rf.imu.axes))
    gps = baro = truth = None
    imu_df = None
    if lg.format == "kfgins":
        if chunksize is not None:
            raise ConfigError(f"{where(rf.path, 'logs', 'format')}: streaming (chunksize) reads CSV IMU logs only; "
                              "convert the KF-GINS IMU file with logs.import_kfgins and write it as CSV")
        d = logs.import_kfgins(rf.imu_path, rf.gps_path, rf.truth_path, check_units=lg.check_units)
        imu_df, gps, truth = d["imu"], d["gps"], d.get("truth")
    else:
        gps = logs.load_gps(rf.gps_path, check_units=lg.check_units)
        truth = logs.load_truth(rf.truth_path, check_units=lg.check_units) if rf.truth_path else None
    if rf.baro_path is not None:
        baro = logs.load_baro(rf.baro_path, check_units=lg.check_units)
    if len(gps) == 0:
        raise LogError(f"{rf.gps_path}: no valid GPS fixes")
    whole = None
    if imu_df is not None:
        whole = logs.imu_log_from_frame(imu_df, str(rf.imu_path), rf.imu.max_gap_s, axes, lg.check_units,
                                        lines=np.arange(len(imu_df)) + 1)
    elif chunksize is None:
        whole = logs.load_imu(rf.imu_path, rf.imu.max_gap_s, axes, lg.check_units)
    else:
        chunks = logs.iter_imu_chunks(rf.imu_path, int(chunksize), rf.imu.max_gap_s, axes, lg.check_units)
    off = rf.imu.time_offset_s
    if whole is not None:
        whole = _shift_imu(whole, off)
        chunks = iter([whole])
    else:
        chunks = (_shift_imu(c, off) for c in chunks)
    info = {"gps": _frame_info(gps, rf.gps_path, rf.gps.time_offset_s),
            "baro": _frame_info(baro, rf.baro_path, rf.baro.time_offset_s) if baro is not None else None,
            "truth": _frame_info(truth, rf.truth_path, 0.0) if truth is not None else None}
    gps = _shift_frame(gps, rf.gps.time_offset_s)
    baro = _shift_frame(baro, rf.baro.time_offset_s) if baro is not None else None
    if baro is not None:
        logs.check_altitude_units(gps, baro)
    has_sd = set(GPS_SD_COLUMNS) <= set(gps.columns)
    if rf.gps.sd == "log" and not has_sd:
        raise LogError(f"{rf.gps_path}: [gps] sd = \"log\" in {rf.path} needs the columns "
                       f"{', '.join(GPS_SD_COLUMNS)} (the fixes' own sigmas); the log has none")
    sd_source = "log" if has_sd and rf.gps.sd != "spec" else "spec"
    if sd_source == "spec" and has_sd:
        gps = gps.drop(columns=list(GPS_SD_COLUMNS))
    if info["gps"] is not None:
        info["gps"].update(velocity="vn_mps" in gps.columns, sd_columns=has_sd, sd_source=sd_source)
    return _Inputs(chunks, gps, baro, truth, info, whole)


# ---- initialization -------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class _Head:
    """The first rows of the IMU log (up to the end of the initialization span) on the nav grid:
    T (n+1,) with T[0] the log start; rows k covers (T[k], T[k+1]]."""

    T: np.ndarray
    dtheta: np.ndarray
    dv: np.ndarray
    dt: np.ndarray


def _read_head(chunks, need):
    """Buffer chunks until the IMU time reaches ``need(T0)`` (an absolute time; T0 the log
    start) or the log ends; returns the head (the rows up to that time), an iterator over all
    chunks (the buffered ones first) and the buffered ImuLog."""
    buf = []
    t0 = t_end = None
    for c in chunks:
        buf.append(c)
        if len(c):
            if t0 is None:
                t0 = float(c.t[0] - c.dt[0])
                t_end = need(t0)
            if c.t[-1] > t_end + MATCH_TOL_S:  # one row past t_end in the buffer, as in the whole log
                break
    if t0 is None:
        raise LogError("IMU log: no valid samples")
    head = logs.concat_imu(buf) if len(buf) > 1 else buf[0]
    n = int(np.searchsorted(head.t, t_end + MATCH_TOL_S, side="right")) + 1  # one row past: covers t_end
    n = max(n, min(len(head), 2))
    T = np.concatenate([[t0], head.t[:n]])
    return _Head(T, np.asarray(head.dtheta[:n]), np.asarray(head.dv[:n]), np.asarray(head.dt[:n])), \
        itertools.chain(buf, chunks), head


@dataclasses.dataclass(frozen=True)
class _Init:
    j0: int  # nav index of the start on the global grid (0 = the log start)
    nav0: np.ndarray
    cfg: FilterConfig  # with the initial sigmas that follow the data
    info: dict
    align: dict | None


def _fix_lla(gps, k):
    r = gps.iloc[k]
    return math.radians(float(r["lat_deg"])), math.radians(float(r["lon_deg"])), float(r["alt_m"])


def _imu_from_antenna(lat, lon, alt, quat_nb, lever):
    from .sensors.gps import ned_to_lla_offset

    d = -(attitude.quat_to_mat(tuple(quat_nb)) @ np.asarray(lever, float))
    dlat, dlon, dalt = ned_to_lla_offset(lat, alt, d)
    return float(lat + dlat), float(lon + dlon), float(alt + dalt)


def _course(gps, t_after, t_before, gps_spec):
    """(t, course rad, sigma rad, how) of the first fix after t_after faster than
    COURSE_MIN_SPEED_MPS, or None."""
    t = gps["t_s"].to_numpy()
    if "vn_mps" in gps.columns:
        vn, ve = gps["vn_mps"].to_numpy(), gps["ve_mps"].to_numpy()
        sp = np.hypot(vn, ve)
        k = np.flatnonzero((t > t_after) & (t <= t_before) & (sp >= COURSE_MIN_SPEED_MPS))
        if not len(k):
            return None
        k = int(k[0])
        c = alignment.heading_from_gps_course(vn[k], ve[k], COURSE_MIN_SPEED_MPS)
        return float(t[k]), c, max(gps_spec.sigma_vel_mps, 1e-3) / float(sp[k]), "gps velocity"
    lat, lon, alt = (np.radians(gps["lat_deg"].to_numpy()), np.radians(gps["lon_deg"].to_numpy()), gps["alt_m"].to_numpy())
    dn, de, _ = earth.local_ned_offset(lat[1:], lon[1:], alt[1:], lat[:-1], lon[:-1], alt[:-1])
    dist = np.hypot(dn, de)
    sp = dist / np.maximum(np.diff(t), 1e-9)
    tm = 0.5 * (t[1:] + t[:-1])
    k = np.flatnonzero((t[:-1] > t_after) & (tm <= t_before) & (sp >= COURSE_MIN_SPEED_MPS))
    if not len(k):
        return None
    k = int(k[0])
    c = alignment.heading_from_gps_course(dn[k] / (t[k + 1] - t[k]), de[k] / (t[k + 1] - t[k]), COURSE_MIN_SPEED_MPS)
    return float(tm[k]), c, math.sqrt(2.0) * max(gps_spec.sigma_h_m, 1e-3) / float(dist[k]), "gps position difference"


@dataclasses.dataclass
class _Start:
    """The initial state while it is assembled: nav index, position (rad, m; the antenna fix
    while ``kfix`` is set), velocity, attitude, and where each came from."""

    j0: int = 0
    lla: tuple | None = None
    kfix: int | None = None
    vel: tuple | None = None
    q: tuple | None = None
    src: dict = dataclasses.field(default_factory=dict)
    sig: dict = dataclasses.field(default_factory=dict)  # FilterConfig initial sigmas that follow the data
    align: dict | None = None


def _j_of(T, t):
    return int(np.searchsorted(T, t - MATCH_TOL_S))


def _still_window(rf, head, mode):
    """(w0, w1) of the alignment: detected ("auto") or given."""
    T = head.T
    if mode == "auto":
        rows = T[1:] <= T[0] + rf.initial.alignment_search_s + MATCH_TOL_S
        w0, w1 = alignment.detect_stationary(T[1:][rows], head.dtheta[rows], head.dv[rows], head.dt[rows])
        if w1 < T[-1] - MATCH_TOL_S and w1 - ALIGN_END_MARGIN_S - w0 >= alignment.MIN_DURATION_S:
            w1 -= ALIGN_END_MARGIN_S  # the period ends in motion: drop its onset
        return float(w0), float(w1)
    w0, w1 = mode
    if w0 < T[0] - MATCH_TOL_S or w1 > T[-1] + MATCH_TOL_S:
        raise alignment.AlignmentError(f"window {w0!r}..{w1!r} s is outside the IMU log {T[0]!r}..{T[-1]!r} s")
    return w0, w1


def _course_heading(rf, head, gps, st, w1, lvl, kw):
    """Levelled result ``lvl`` with the yaw from the GPS course of the first fast fix after the
    window, carried back to the start sample through the gyros (module docstring)."""
    T = head.T
    c = _course(gps, w1, T[-1], rf.gps_spec)
    if c is None:
        return None
    tc, course, s_course, how = c
    jc = min(_j_of(T, tc), len(T) - 1)
    lat, lon, alt = st.lla
    sl = slice(st.j0, jc)
    yaw = 0.0
    for _ in range(2):  # the second pass compensates the earth rate with the right heading
        nav_s = np.array([lat, lon, alt, *st.vel, *attitude.euler_to_quat(lvl.roll, lvl.pitch, yaw)])
        prev = np.concatenate([head.dtheta[st.j0], head.dv[st.j0]])
        nv = run_free_chunk(nav_s, prev, *(np.ascontiguousarray(a[sl]) for a in (head.dtheta, head.dv, head.dt)))
        yaw = float(_wrap(yaw + course - attitude.quat_to_euler(tuple(nv[-1, 6:10]))[2]))
    s_drift = kw["gyro_bias_sigma_radps"] * float(T[jc] - T[st.j0])
    st.src["heading"] = f"GPS course ({how}) at t = {tc:.6g} s, carried back through the gyros"
    return dataclasses.replace(lvl, yaw=yaw, sigma_yaw=math.hypot(s_course, s_drift), heading_source="gps_course")


def _align_attitude(rf, head, gps, st, w0, w1):
    """Levelling and heading: gyrocompass, else heading_deg, else GPS course. Returns the
    AlignmentResult and why gyrocompassing was not used (None when it was)."""
    ini, si = rf.initial, rf.imu_spec.si()
    lat, _, alt = st.lla
    kw = dict(gyro_bias_sigma_radps=math.hypot(max(si.gyro_bias_sigma_radps), si.gyro_bias_gm_sigma_radps),
              accel_bias_sigma_mps2=math.hypot(max(si.accel_bias_sigma_mps2), si.accel_bias_gm_sigma_mps2),
              height_m=alt, dt=head.dt)
    args = (head.T[1:], head.dtheta, head.dv, lat, (w0, w1))
    refused = "gyrocompassing not wanted (gyrocompass = false)"
    if ini.gyrocompass:
        res = alignment.align(*args, max_heading_sigma_rad=math.inf, **kw)
        if res.sigma_yaw <= math.radians(ini.max_heading_sd_deg):
            return res, None
        refused = (f"gyrocompassing refused: heading sigma {math.degrees(res.sigma_yaw):.3g} deg > max_heading_sd_deg = "
                   f"{ini.max_heading_sd_deg:g} (gyro bias {kw['gyro_bias_sigma_radps'] / DPH:.3g} deg/h at latitude "
                   f"{math.degrees(lat):.1f} deg)")
    if ini.heading_deg is not None:
        return alignment.align(*args, heading=math.radians(ini.heading_deg),
                               heading_sigma_rad=math.radians(ini.heading_sd_deg), **kw), refused
    res = _course_heading(rf, head, gps, st, w1, alignment.align(*args, heading=0.0, **kw), kw)
    if res is None:
        raise alignment.AlignmentError(
            f"{refused}; no heading_deg in the run file and no GPS fix faster than {COURSE_MIN_SPEED_MPS:g} m/s within "
            f"the first {ini.alignment_search_s:g} s for the GPS course: give {where(rf.path, 'initial')}.heading_deg")
    return res, refused


def _init_aligned(rf, head, gps, mode, st):
    ini = rf.initial
    gt = gps["t_s"].to_numpy()
    w0, w1 = _still_window(rf, head, mode)
    t_nav = w0 if ini.t_s is None else ini.t_s
    if not w0 - MATCH_TOL_S <= t_nav <= w1:
        raise alignment.AlignmentError(f"t_s = {t_nav!r} s lies outside the still window {w0!r}..{w1!r} s")
    st.j0 = _j_of(head.T, t_nav)
    if ini.group(0) is None:
        k = np.flatnonzero((gt >= w0 - MATCH_TOL_S) & (gt <= w1 + MATCH_TOL_S))
        if not len(k):
            raise LogError(f"{rf.gps_path}: no GPS fix during the still window {w0:.6g}..{w1:.6g} s to take the initial "
                           f"position from; give {where(rf.path, 'initial')}.lat_deg/lon_deg/alt_m")
        st.kfix = int(k[0])
        st.lla = _fix_lla(gps, st.kfix)
        st.src["position"] = f"GPS fix at t = {float(gt[st.kfix]):.6g} s (in the still window)"
    if ini.group(1) is None:
        st.vel = (0.0, 0.0, 0.0)
        st.src["velocity"] = "zero (at rest in the still window)"
        st.sig["init_vel_sd_mps"] = 0.01  # at rest: 1 cm/s covers vibration and rocking
    res, refused = _align_attitude(rf, head, gps, st, w0, w1)
    st.q = res.quat_nb
    st.src["attitude"] = f"coarse alignment, heading from {res.heading_source}"
    st.sig["init_att_sd_deg"] = tuple(math.degrees(x) for x in (res.sigma_roll, res.sigma_pitch, res.sigma_yaw))
    st.align = {"roll_deg": math.degrees(res.roll), "pitch_deg": math.degrees(res.pitch), "yaw_deg": math.degrees(res.yaw),
                "sigma_roll_deg": math.degrees(res.sigma_roll), "sigma_pitch_deg": math.degrees(res.sigma_pitch),
                "sigma_yaw_deg": math.degrees(res.sigma_yaw), "window_s": [w0, w1], "duration_s": res.duration_s,
                "n_samples": res.n_samples, "mode": "auto" if mode == "auto" else "given window",
                "heading_source": res.heading_source, "gyrocompass_refused": refused,
                "mean_f_b_mps2": list(res.mean_f_b), "mean_w_b_dph": [x / DPH for x in res.mean_w_b]}


def _gps_velocity(rf, gps, st, t_nav):
    """Velocity from the fix's velocity columns, else from the difference of two fixes."""
    gt = gps["t_s"].to_numpy()
    k = st.kfix
    if k is None:
        kk = np.flatnonzero(gt >= t_nav - MATCH_TOL_S)
        k = int(kk[0]) if len(kk) else None
    if k is not None and "vn_mps" in gps.columns:
        r = gps.iloc[k]
        st.vel = (float(r["vn_mps"]), float(r["ve_mps"]), float(r["vd_mps"]))
        st.sig["init_vel_sd_mps"] = rf.gps_spec.sigma_vel_mps
        st.src["velocity"] = f"GPS velocity of the fix at t = {float(gt[k]):.6g} s"
    elif k is not None and k + 1 < len(gt):
        dtf = float(gt[k + 1] - gt[k])
        d = earth.local_ned_offset(*_fix_lla(gps, k + 1), *_fix_lla(gps, k))
        st.vel = tuple(float(x) / dtf for x in d)
        st.sig["init_vel_sd_mps"] = math.sqrt(2.0) * max(rf.gps_spec.sigma_h_m, rf.gps_spec.sigma_v_m) / dtf
        st.src["velocity"] = f"difference of the GPS fixes at t = {float(gt[k]):.6g} and {float(gt[k + 1]):.6g} s"
    else:
        raise LogError(f"{rf.gps_path}: cannot take the initial velocity from GPS (no velocity columns, fewer than two "
                       f"fixes after t = {t_nav!r} s); give {where(rf.path, 'initial')}.vn_mps/ve_mps/vd_mps")


def _init_attitude_given(rf, head, gps, st):
    ini = rf.initial
    gt = gps["t_s"].to_numpy()
    st.q = attitude.euler_to_quat(*(math.radians(a) for a in ini.group(2)))
    st.src["attitude"] = "run file"
    t_nav = ini.t_s if ini.t_s is not None else float(head.T[0])
    if ini.group(0) is None:
        k = np.flatnonzero(gt >= t_nav - MATCH_TOL_S)
        if not len(k):
            raise LogError(f"{rf.gps_path}: no GPS fix at or after t = {t_nav!r} s for the initial position")
        st.kfix = int(k[0])
        st.lla = _fix_lla(gps, st.kfix)
        t_nav = float(gt[st.kfix])
        st.src["position"] = f"GPS fix at t = {t_nav:.6g} s"
    st.j0 = _j_of(head.T, t_nav)
    if ini.group(1) is None:
        _gps_velocity(rf, gps, st, t_nav)


def _initialize(rf: RunFile, head: _Head, gps: pd.DataFrame, truth: _Truth | None) -> _Init:
    """The initial state and the filter's initial sigmas by the rules of the module docstring."""
    from .sensors.gps import ned_to_lla_offset

    ini, T = rf.initial, head.T
    mode = rf.alignment if rf.alignment is not None else ("none" if ini.group(2) is not None else "auto")
    st = _Start()
    if ini.group(0) is not None:
        st.lla = (math.radians(ini.lat_deg), math.radians(ini.lon_deg), float(ini.alt_m))
        st.src["position"] = "run file"
    if ini.group(1) is not None:
        st.vel, st.src["velocity"] = ini.group(1), "run file"
    try:
        (_init_aligned(rf, head, gps, mode, st) if mode != "none" else _init_attitude_given(rf, head, gps, st))
    except alignment.AlignmentError as exc:
        raise ConfigError(f"{where(rf.path, 'initial', 'alignment')}: {exc}") from None
    if st.j0 >= len(T) - 1:
        raise LogError(f"{rf.imu_path}: the navigation start is at or after the end of the IMU log ({T[-1]!r} s)")
    t_start = float(T[st.j0])
    lat, lon, alt = st.lla
    if st.kfix is not None:  # antenna fix -> IMU (lever arm), then along v onto the IMU sample
        lever = np.asarray(rf.gps.lever_arm_m, float)
        lat, lon, alt = _imu_from_antenna(lat, lon, alt, st.q, lever)
        t_fix = float(gps["t_s"].iloc[st.kfix])
        dlat, dlon, dalt = ned_to_lla_offset(lat, alt, np.asarray(st.vel) * (t_start - t_fix))
        lat, lon, alt = lat + float(dlat), lon + float(dlon), alt + float(dalt)
        st.src["position"] += f", moved to the IMU by the lever arm {[float(x) for x in lever]} m"
        s_ne, s_d = rf.gps_spec.position_sigma_m(include_gm=True)
        if "sd_north_m" in gps.columns:
            r = gps.iloc[st.kfix]
            s_ne, s_d = max(float(r["sd_north_m"]), float(r["sd_east_m"])), float(r["sd_down_m"])
        st.sig["init_pos_sd_m"] = max(s_ne, s_d)
    nav0 = np.array([lat, lon, alt, *st.vel, *st.q], float)
    cfg = dataclasses.replace(rf.filter, **{k: v for k, v in st.sig.items() if k not in rf.filter_keys})
    rpy = np.degrees(attitude.quat_to_euler(tuple(nav0[6:])))
    info = {"t_s": t_start, "nav_index": int(st.j0), "lat_deg": math.degrees(lat), "lon_deg": math.degrees(lon),
            "alt_m": alt, "vn_mps": nav0[3], "ve_mps": nav0[4], "vd_mps": nav0[5],
            "roll_deg": rpy[0], "pitch_deg": rpy[1], "yaw_deg": rpy[2], "sources": st.src,
            "filter_init_sd": {"init_pos_sd_m": cfg.init_pos_sd_m, "init_vel_sd_mps": cfg.init_vel_sd_mps,
                               "init_att_sd_deg": list(cfg.init_att_sd_deg)}}
    if st.align is not None and truth is not None and truth.covers([t_start])[0]:
        _, de = attitude.attitude_error(nav0[None, 6:10], truth.at([t_start])[:, 6:10])
        st.align["error_vs_truth_deg"] = [float(x) for x in np.degrees(de[0])]
    return _Init(int(st.j0), nav0, cfg, info, st.align)


# ---- the run ----------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class RunResult:
    """Outcome of :func:`run_logs`. ``free_nav``/``aided_nav`` (full rate, on ``t``) are kept only
    for a whole-file run; ``frames`` and ``summary`` are what :func:`write_run` writes."""

    runfile: RunFile
    nav0: np.ndarray
    t: np.ndarray | None
    free_nav: np.ndarray | None
    aided_nav: np.ndarray | None
    aided_sd: np.ndarray | None
    aided_est: np.ndarray | None
    innovations: pd.DataFrame | None
    setup: object | None
    gps_used: pd.DataFrame | None
    baro_used: pd.DataFrame | None
    frames: dict
    summary: dict


def _aided_frame(acc, sd, est, lay):
    """aided.csv: the solution (+ errors), the filter sigmas and the sensor-error estimates in
    datasheet units (pipeline.aided_frame without the simulated-truth columns); sd, est at the
    output rows (acc.rows_t)."""
    from .pipeline import euler_sd

    nav = acc.rows_nav
    cols = {}
    sdd = np.column_stack([sd[:, lay.POS], sd[:, lay.VEL], np.degrees(euler_sd(nav[:, 6:10], sd[:, lay.ATT]))])
    cols.update({name: sdd[:, i] for i, name in enumerate(SD_COLUMNS)})
    groups = [("gyro_bias", "dph", lay.BG, DPH), ("accel_bias", "ug", lay.BA, UG)]
    if lay.scale_factors:
        groups += [("gyro_scale", "ppm", lay.SG, 1e-6), ("accel_scale", "ppm", lay.SA, 1e-6)]
    for name, unit, sl, k in groups:
        for i, ax in enumerate("xyz"):
            cols[f"{name}_{ax}_{unit}"] = est[:, sl.start + i] / k
            cols[f"sd_{name}_{ax}_{unit}"] = sd[:, sl.start + i] / k
    cols["baro_bias_m"] = est[:, lay.BARO.start]
    cols["sd_baro_bias_m"] = sd[:, lay.BARO.start]
    # a recorded log carries no truth of its sensor errors: the columns are there, empty (NaN)
    nan = np.full(len(est), np.nan)
    for name, unit in (("gyro_bias", "dph"), ("accel_bias", "ug")):
        for ax in "xyz":
            cols[f"{name}_true_{ax}_{unit}"] = nan
    cols["baro_bias_true_m"] = nan
    if lay.GPS is not None:
        for i, ax in enumerate(("north", "east", "down")):
            cols[f"gps_err_{ax}_m"] = est[:, lay.GPS.start + i]
            cols[f"sd_gps_err_{ax}_m"] = sd[:, lay.GPS.start + i]
    return pd.concat([acc.frame(), pd.DataFrame(cols)], axis=1)


def _count(innov, sensor, ok):
    return int(((innov.sensor == sensor) & (innov.accepted == int(ok))).sum())


def _outage_report(wins, removed, innov, acc, t0):
    """Per outage: truth-based error at the end and drift (when truth), and the innovation of
    the first GPS fix after it; with mean / RMS / max."""
    from .navigator import outage_stats

    g = innov[innov.sensor == "gps_pos"]
    tg = g.t_s.to_numpy()
    by_truth = {}
    if acc.err is not None:
        te, ep = acc.t_eval, acc.err["pos"]
        for s in outage_stats(te, ep, wins):
            by_truth[s["start_s"]] = s
    out = []
    for (s, d), nrem in zip(wins, removed):
        e = {"start_s": float(s), "start_after_nav_start_s": float(s - t0), "duration_s": float(d), "fixes_removed": nrem}
        st = by_truth.get(float(s))
        if st is not None:
            ks, ke = int(np.searchsorted(acc.t_eval, s)), int(np.searchsorted(acc.t_eval, s + d))
            dd = acc.err["pos"][ke] - acc.err["pos"][ks]
            e.update(hor_err_end_m=st["hor_err_end_m"], ver_err_end_m=st["ver_err_end_m"],
                     hor_drift_m=float(np.hypot(dd[0], dd[1])), ver_drift_m=float(abs(dd[2])),
                     reconverge_s=st["reconverge_s"])
        k = np.flatnonzero(tg >= s + d)
        if len(k):
            r = g.iloc[int(k[0])]
            e.update(first_fix_after_t_s=float(r.t_s), innov_hor_m=float(math.hypot(r.y0, r.y1)),
                     innov_ver_m=float(abs(r.y2)), innov_accepted=bool(r.accepted))
        out.append(e)
    basis = "truth" if acc.err is not None else "gps_innovation"
    kh, kv = ("hor_err_end_m", "ver_err_end_m") if basis == "truth" else ("innov_hor_m", "innov_ver_m")
    agg = {"basis": basis, "n": 0}
    for key in (kh, kv) + (("hor_drift_m", "ver_drift_m") if basis == "truth" else ()):
        x = np.array([e[key] for e in out if key in e])
        agg["n"] = max(agg["n"], len(x))
        if len(x):
            agg[key] = {"mean": float(x.mean()), "rms": float(np.sqrt(np.mean(x * x))), "max": float(x.max())}
    return out, agg


def _aided_summary(acc, innov, health, sd_eval, lay, setup):
    from scipy.stats import chi2

    s = acc.summary()
    m = len(health) if health is not None else 0
    if acc.err is not None and m:
        h = health
        s.update({"nees_mean": float(h.nees.mean()), "nees_dof": 9,
                  "nees_bounds95": [float(chi2.ppf(0.025, 9 * m) / m), float(chi2.ppf(0.975, 9 * m) / m)],
                  "nees_pos_mean": float(h.nees_pos.mean()), "nees_vel_mean": float(h.nees_vel.mean()),
                  "nees_att_mean": float(h.nees_att.mean())})
    if acc.err is not None:
        s["frac_within_3sigma"] = float((np.abs(acc.err["pos"]) <= 3.0 * sd_eval).mean())
    for sensor in ("gps_pos", "gps_vel", "baro"):
        key = {"gps_pos": "gps", "gps_vel": "gps_vel", "baro": "baro"}[sensor]
        s[f"{key}_accepted"], s[f"{key}_rejected"] = _count(innov, sensor, True), _count(innov, sensor, False)
        sel = innov.sensor == sensor
        if sel.any():
            s[f"nis_{sensor}_mean"] = float(innov.nis[sel].mean())
    s.update(error_model=setup.model_name, n_states=lay.n)
    return s


def _head_need(rf, gps):
    """need(T0): the absolute IMU time the initialization reads up to (search span, given
    window, start time, first fix when the position comes from it)."""
    ini = rf.initial
    gt = gps["t_s"].to_numpy()
    aligning = rf.alignment != "none" and not (rf.alignment is None and ini.group(2) is not None)

    def need(t0):
        t = [t0 + ini.alignment_search_s if aligning else t0]
        if isinstance(rf.alignment, tuple):
            t.append(rf.alignment[1])
        if ini.t_s is not None:
            t.append(ini.t_s)
        if not aligning and ini.group(0) is None:
            k = np.flatnonzero(gt >= max(t0, ini.t_s if ini.t_s is not None else t0) - MATCH_TOL_S)
            t.append(gt[k[0]] if len(k) else t0)
        return max(t)

    return need


def _free_pass(chunks, j0, nav0, t0, acc, keep_full, aided=None, progress=None):
    """Free-inertial (and, with ``aided``, the aided filter: :class:`_AidedStream`) over the
    chunks from nav index j0, the coning/sculling increments carried across chunks; returns
    (full-rate nav or None, t of the last sample, IMU counters). Chunks are read ahead until a
    non-empty one follows (the aided run must know its last chunk) and, for GPS outages, until
    the IMU time passes the end of any outage that may contain this chunk's fixes (whether a
    periodic outage is in the run depends on the run's end)."""
    state, prev, r0, t_prev, full = nav0.copy(), None, 0, t0, None
    cnt = {"rows": 0, "dropped_nonfinite": 0, "duplicates": 0, "gaps": []}
    src, buf, done = iter(chunks), collections.deque(), False

    def pull():
        nonlocal done
        c = next(src, None)
        if c is None:
            done = True
        else:
            buf.append(c)
        return c is not None

    def ahead():  # t of the last buffered sample, whether a non-empty chunk is buffered
        ne = [c for c in buf if len(c)]
        return (float(ne[-1].t[-1]) if ne else None), bool(ne)

    while buf or pull():
        c = buf.popleft()
        cnt["rows"] += len(c)
        cnt["dropped_nonfinite"] += c.n_dropped_nonfinite
        cnt["duplicates"] += c.n_duplicates
        cnt["gaps"].extend(c.gaps)
        if len(c) == 0:
            continue
        r1 = r0 + len(c)
        if r1 > j0:
            lo = max(j0 - r0, 0)
            th, dv, dt = (np.ascontiguousarray(a[lo:]) for a in (c.dtheta, c.dv, c.dt))
            T = np.concatenate([[c.t[lo - 1] if lo > 0 else t_prev], c.t[lo:]])
            if prev is None:
                prev = np.concatenate([th[0], dv[0]])
            nav = run_free_chunk(state, prev, th, dv, dt)
            state = nav[-1].copy()
            acc.add(r0 + lo, T, nav)
            full = nav if keep_full else None
            if aided is not None:
                need = float(T[-1]) + aided.lookahead_s
                while not done and (ahead()[0] is None or ahead()[0] < need):
                    pull()
                t_ahead, more = ahead()
                aided.add(r0 + lo, T, th, dv, dt, t_ahead if more else float(T[-1]), final=not more)
        t_prev, r0 = float(c.t[-1]), r1
        if progress is not None:
            progress(t_prev)
    if prev is None:
        raise LogError("IMU log: no samples after the navigation start")
    return full, t_prev, cnt


def _check_fix_sd(rf, gps, setup):
    """A fix's sd is its whole error; with GPS Gauss-Markov states its white part must stay
    positive (:func:`navigator.fix_white_variance`), else the log and the spec contradict."""
    from .navigator import fix_white_variance

    var, bad = fix_white_variance(gps, setup)
    if bad is None:
        return
    j, i = bad
    c = GPS_SD_COLUMNS[i]
    n_bad = int((~np.all(var > 0, axis=1)).sum())
    raise LogError(
        f"{rf.gps_path}: fix at t_s = {float(gps['t_s'].iloc[j]) - rf.gps.time_offset_s!r}, column {c!r}: "
        f"{float(gps[c].iloc[j])!r} m is not above the Gauss-Markov sigma "
        f"{math.sqrt(setup.gps_state_var_ned[i])!r} m of the GPS spec {rf.gps.spec!r} that the filter carries as a "
        f"state ({n_bad} of {len(var)} fixes): the sd columns are the fix's whole error, so set [gps] sd = "
        f'"spec" or [filter] gps_error_states = false in {rf.path}')


class _AidedStream:
    """The aided run fed chunk by chunk (:func:`navigator.run_aided_chunk`): keeps the output
    rows (decimated), the solution and sigmas at the truth times, NEES at the GPS epochs that
    have truth, and the innovations; the full-rate arrays only with ``keep_full`` (one chunk)."""

    def __init__(self, rf, inp, init, items, truth, step_rows, keep_full):
        from .navigator import filter_setup

        self.rf, self.init, self.items, self.truth, self.keep_full = rf, init, items, truth, keep_full
        self.setup = filter_setup(init.cfg, rf.imu_spec, rf.gps_spec, rf.baro_spec)
        self.gps = inp.gps
        _check_fix_sd(rf, inp.gps, self.setup)
        self.baro_all = inp.baro
        self.baro = inp.baro[list(BARO_COLUMNS)] if inp.baro is not None else None
        self.acc = _Accumulator(init.j0, step_rows, truth, inp.gps, rf.gps.lever_arm_m)
        # a periodic outage is in the run when it ends by the run's end: read that far ahead
        self.lookahead_s = max([it[1] for it in items if it[0] == "every"], default=0.0)
        self.state, self.t0 = None, None
        self.innov, self.health = [], []
        self.full = None

    def _windows(self, t1):
        try:
            return outage_windows(self.items, self.t0, t1)
        except ValueError as exc:
            raise ConfigError(f"--gps-outages: {exc}") from None

    def check(self, t0, t1):
        """The outage and baro checks of :meth:`finish` for a run over [t0, t1] known upfront."""
        self.t0 = t0
        self._windows(t1)
        if self.baro is not None:
            b = self.baro[(self.baro.t_s > t0 + MATCH_TOL_S) & (self.baro.t_s <= t1 + MATCH_TOL_S)]
            _check_baro_inside(self.rf, b, self.baro_all, t0, t1)

    def add(self, jbase, T, th, dv, dt, t_known, final):
        """One chunk (T: its nav times, T[0] the previous chunk's last); t_known: the IMU time
        read so far (the run's end when final or when the log is exhausted)."""
        from .navigator import aided_start, measurements_in, nees_series, run_aided_chunk

        if self.state is None:
            self.t0 = float(T[0])
            self.state = aided_start(T, th, dv, dt, self.init.nav0, self.setup)
        after = (lambda df: df[df.t_s > self.t0 + MATCH_TOL_S])  # the start state needs no correction
        g, _ = _remove_fixes(after(measurements_in(self.gps, T)), self._windows(t_known))
        b = after(measurements_in(self.baro, T)) if self.baro is not None else None
        nav, sd, est, innov, (nidx, np9), self.state = run_aided_chunk(
            T, th, dv, dt, self.state, self.setup, g.reset_index(drop=True), b.reset_index(drop=True) if b is not None else None,
            self.rf.gps.lever_arm_m, self.init.cfg.gps_velocity, final=final)
        self.acc.add(jbase, T, nav, (sd, est))
        if len(innov):
            self.innov.append(innov)
        if self.truth is not None and len(nidx):
            cov = self.truth.covers(T[nidx])
            kk = nidx[cov]
            h = nees_series(nav[kk], _TruthRows(self.truth.at(T[kk])), np.arange(len(kk)), np9[cov], self.setup.model,
                            self.setup.layout)
            self.health.append(np.column_stack([T[kk], h]))
        if self.keep_full:
            self.full = (nav, sd, est)

    def finish(self, t_end):
        """Frames, summary parts and arrays of the run over [t0, t_end]."""
        rf, setup, cfg = self.rf, self.setup, self.init.cfg
        lay = setup.layout
        acc = self.acc.finish()
        inside = (lambda df: df[(df.t_s > self.t0 + MATCH_TOL_S) & (df.t_s <= t_end + MATCH_TOL_S)].reset_index(drop=True))
        wins = self._windows(t_end)
        g, removed = _remove_fixes(inside(self.gps), wins)
        b = inside(self.baro) if self.baro is not None else None
        _check_baro_inside(rf, b, self.baro_all, self.t0, t_end)
        if self.innov:
            innov = pd.concat(self.innov, ignore_index=True)
        else:
            innov = pd.DataFrame(columns=["t_s", "sensor", "dim", "nis", "accepted", "y0", "y1", "y2", "sd_y0", "sd_y1",
                                          "sd_y2"])
        frames, health, sd_eval = {}, None, None
        if self.truth is not None:
            h = np.concatenate(self.health) if self.health else np.zeros((0, 5))
            health = frames["filter_health"] = pd.DataFrame(h, columns=["t_s", "nees", "nees_pos", "nees_vel", "nees_att"])
            sd_eval = acc.tr_x[0][:, lay.POS] if acc.tr_x else np.zeros((0, 3))
        frames["aided"] = _aided_frame(acc, *acc.rows_x, lay)
        frames["innovations"] = outputs.innovation_frame(innov)
        summ = {"aided": _aided_summary(acc, innov, health, sd_eval, lay, setup),
                "filter": {"n_states": lay.n, "cov_interval_s": cfg.cov_interval_s, "gate_probability": cfg.gate_probability,
                           "scale_factor_states": cfg.scale_factor_states, "gps_error_states": lay.GPS is not None,
                           "gps_velocity": cfg.gps_velocity},
                "rows_used": (len(g), None if b is None else len(b))}
        if self.truth is not None:
            summ["components"] = metrics.component_table(acc.err)
        if wins:
            summ["outages"] = [[float(s - self.t0), float(d)] for s, d in wins]
            summ["outage_stats"], summ["outage_summary"] = _outage_report(wins, removed, innov, acc, self.t0)
        nav, sd, est = self.full if self.full is not None else (None, None, None)
        arrays = dict(aided_nav=nav, aided_sd=sd, aided_est=est, innovations=innov, setup=setup, gps_used=g, baro_used=b)
        return frames, summ, arrays


def _check_baro_inside(rf, b, baro_all, t0, t1):
    if b is not None and len(b) == 0:
        raise LogError(f"{rf.baro_path}: no baro sample within the run {t0!r}..{t1!r} s (baro covers "
                       f"{baro_all.t_s.iloc[0]!r}..{baro_all.t_s.iloc[-1]!r} s: a different time base? see [baro] "
                       "time_offset_s)")


def _request(rf, error_model, gps_outages, chunksize, aided):
    if error_model is not None:
        if error_model not in ("psi", "phi"):
            raise ConfigError(f"--error-model must be psi or phi, got {error_model!r}")
        rf = dataclasses.replace(rf, filter=dataclasses.replace(rf.filter, error_model=error_model))
    try:
        items = parse_gps_outages(gps_outages)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    if items and not aided:
        raise ConfigError("--gps-outages apply to the aided run, which is switched off")
    return rf, items


def run_logs(runfile_path, error_model=None, gps_outages=None, *, chunksize=None, aided=True, output_rate_hz=10.0,
             created=None, progress=None) -> RunResult:
    """Load and check the logs of a run file, initialize, run free-inertial and aided, evaluate.

    ``error_model`` ("psi"/"phi") overrides ``[filter] error_model``; ``gps_outages`` a string
    (:func:`parse_gps_outages`) or (start, duration) pairs after the navigation start;
    ``chunksize`` streams a CSV IMU log (free-inertial and aided, in bounded memory);
    ``output_rate_hz`` the rate of the rows of the solution tables (0: every IMU sample).
    ``progress``, when given, is called as ``progress(message)`` at each phase and as
    ``progress(t_s, (t_first_s, t_last_s))`` after each IMU chunk (log time reached, and the time
    span the GPS log covers, for a bar).
    Raises ConfigError / LogError on bad input; writes nothing (see :func:`run_and_write`)."""
    say = (lambda *a: progress(*a)) if progress is not None else (lambda *a: None)
    say("loading and checking the logs")
    rf = runfile_path if isinstance(runfile_path, RunFile) else load_runfile(runfile_path)
    rf, items = _request(rf, error_model, gps_outages, chunksize, aided)
    inp = _load_inputs(rf, chunksize)
    gps = inp.gps
    truth = _Truth(inp.truth) if inp.truth is not None and len(inp.truth) else None
    if inp.whole is not None:
        logs.check_overlap(inp.whole, gps)
    head, chunks, head_log = _read_head(inp.chunks, _head_need(rf, gps))
    t0 = float(head.T[0])
    if inp.whole is None and gps["t_s"].iloc[-1] < t0:
        logs.check_overlap(head_log, gps)
    say("initialization and alignment")
    init = _initialize(rf, head, gps, truth)
    nominal = float(head_log.nominal_dt)
    step_rows = outputs.decimation_step(1.0 / nominal, output_rate_hz)
    facc = _Accumulator(init.j0, step_rows, truth, gps, rf.gps.lever_arm_m)
    T_nav = np.concatenate([[t0], inp.whole.t])[init.j0:] if inp.whole is not None else None
    ast = _AidedStream(rf, inp, init, items, truth, step_rows, inp.whole is not None) if aided else None
    if ast is not None and T_nav is not None:
        ast.check(float(T_nav[0]), float(T_nav[-1]))  # whole file: bad input fails before the run
    say("free-inertial" + (" and aided" if aided else ""))
    span = (t0, float(gps["t_s"].iloc[-1]))
    free_full, t_last, cnt = _free_pass(chunks, init.j0, init.nav0, t0, facc, inp.whole is not None, ast,
                                        None if progress is None else (lambda t: progress(t, span)))
    overlap = logs.check_overlap(np.array([t0, t_last]), gps)
    facc.finish()
    if truth is not None and facc.err is None:
        raise LogError(f"{rf.truth_path}: no truth sample within the run {init.info['t_s']!r}..{t_last!r} s")
    gaps = cnt.pop("gaps")
    imu_info = {"file": str(rf.imu_path), "format": rf.logs.format, **cnt, "kind": head_log.kind, "rate_hz": 1.0 / nominal,
                "gaps": len(gaps), "gap_time_s": float(sum(b - a for a, b in gaps)),
                "first_gaps": [list(g) for g in gaps[:10]], "t_first_s": t0, "t_last_s": t_last,
                "axes": list(rf.imu.axes), "time_offset_s": rf.imu.time_offset_s, "streamed_chunksize": chunksize}
    summary = {"kind": "run", "name": rf.name, "description": rf.description, "runfile": str(rf.path),
               "version": __version__, "created": created or datetime.date.today().isoformat(),
               "error_model": init.cfg.error_model, "output_rate_hz": 1.0 / nominal / step_rows,
               "input": {"imu": imu_info, **inp.info, "overlap_s": list(overlap)},
               "initial": init.info, "alignment": init.align, "free": facc.summary(), "aided": None,
               "outages": [], "outage_stats": [], "outage_summary": None,
               # the keys irsfusion report reads (a log has no seed)
               "scenario": rf.name, "seed": None,
               "specs": {"imu": spec_dict(rf.imu_spec), "filter_imu": spec_dict(rf.imu_spec),
                         "gps": spec_dict(rf.gps_spec), "baro": spec_dict(rf.baro_spec)}}
    if truth is not None:
        summary["components"] = {"free": metrics.component_table(facc.err)}
    frames = {"free": facc.frame()}
    if inp.truth is not None and len(inp.truth):
        frames["truth"] = inp.truth[list(TRUTH_COLUMNS)]  # the reference as given, for the report
    arrays = dict(aided_nav=None, aided_sd=None, aided_est=None, innovations=None, setup=None, gps_used=None,
                  baro_used=None)
    if aided:
        say("aided: evaluation")
        fr, summ, arrays = ast.finish(t_last)
        frames.update(fr)
        n_gps, n_baro = summ.pop("rows_used")
        summary["input"]["gps"]["rows_used"] = n_gps
        if n_baro is not None:
            summary["input"]["baro"]["rows_used"] = n_baro
        if "components" in summ:
            summary["components"]["aided"] = summ.pop("components")
        summary.update(summ)
    return RunResult(rf, init.nav0, T_nav, free_full, frames=frames, summary=_jsonable(summary), **arrays)


class _TruthRows:
    """Truth rows in the attribute form navigator.nees_series reads (lat[k], ..., quat_nb[k])."""

    def __init__(self, ref):
        self.lat, self.lon, self.alt = ref[:, 0], ref[:, 1], ref[:, 2]
        self.vel_n, self.quat_nb = ref[:, 3:6], ref[:, 6:10]


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, Path):
        return str(x)
    return x


def write_run(result: RunResult, out_dir, fmt: str = "csv", progress=None) -> list[Path]:
    """Write free.csv, aided.csv, innovations.csv, filter_health.csv (truth) and summary.json
    (``.parquet`` tables with ``fmt="parquet"``)."""
    return outputs.write_outputs(out_dir, result.frames, result.summary, fmt=fmt, progress=progress)


def run_and_write(runfile_path, out_dir, fmt: str = "csv", **kw) -> RunResult:
    """:func:`run_logs` then :func:`write_run`: nothing is written unless the run succeeded."""
    res = run_logs(runfile_path, **kw)
    write_run(res, out_dir, fmt)
    return res


# ---- simulated data as recorded logs -----------------------------------------------------------


def write_sim_logs(sim, out_dir, axes=("x", "y", "z"), kfgins: bool = True, week: int = 0) -> dict:
    """Write a simulation as recorded logs: ``imu.csv`` (increments resolved in *sensor* axes:
    ``axes`` is the mapping a run file must carry to get the body axes back), ``gps.csv`` (with
    the spec sigmas as sd columns), ``baro.csv``, ``truth.csv``; with ``kfgins`` also the
    KF-GINS files (body axes, :func:`logs.export_kfgins`) in ``out_dir/kfgins``. Returns the paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    tr = sim.truth
    mat_bs = logs.AxesMapping(tuple(axes)).mat_bs
    imu_b = outputs.imu_frame(tr.t[1:], sim.imu.dtheta, sim.imu.dv)
    imu_s = outputs.imu_frame(tr.t[1:], sim.imu.dtheta @ mat_bs, sim.imu.dv @ mat_bs)  # vec_s = mat_bs^T vec_b
    gps = sim.gps.copy()
    s_ne, s_d = sim.gps_spec.position_sigma_m(include_gm=True)
    gps["sd_north_m"], gps["sd_east_m"], gps["sd_down_m"] = s_ne, s_ne, s_d
    vel = [c for c in GPS_VEL_COLUMNS if c in gps.columns]
    frames = {"imu": imu_s, "gps": gps[list(GPS_COLUMNS + GPS_SD_COLUMNS) + vel],
              "truth": outputs.truth_frame(tr)}
    if sim.baro is not None:
        frames["baro"] = sim.baro[list(BARO_COLUMNS)]
    paths = {p.stem: p for p in outputs.write_outputs(out, frames)}
    if kfgins:
        paths.update({f"kfgins_{k}": v for k, v in
                      logs.export_kfgins(out / "kfgins", imu_b, gps, outputs.truth_frame(tr), week=week).items()})
    return paths


# ---- command line -------------------------------------------------------------------------------


def cli_run(args):
    """Handler of ``irsfusion run RUNFILE --out DIR [--error-model psi|phi] [--gps-outages ...]
    [--output-rate-hz HZ] [--chunk-rows N] [--free-only]``."""
    from .cli import _write, print_summary
    from .progress import Progress

    p = Progress(getattr(args, "quiet", False))
    p.compile_notice()
    bars = []

    def hook(*a):  # phases as lines; chunks on a bar (log seconds reached of the span the GPS log covers)
        if len(a) == 1:
            while bars:  # a phase after the chunks: the bar is done
                bars.pop().__exit__(None, None, None)
            p(a[0])
            return
        t, (t0, t1) = a
        if not bars:
            bars.append(p.bar(round(t1 - t0, 1), "IMU log", unit="s of log"))
        bars[0](round(min(max(t - t0, 0.0), t1 - t0), 1))

    try:
        res = run_logs(args.runfile, error_model=args.error_model, gps_outages=args.gps_outages,
                       chunksize=args.chunk_rows, aided=not args.free_only, output_rate_hz=args.output_rate_hz,
                       progress=hook)
    finally:
        while bars:
            bars.pop().__exit__(None, None, None)
    _write(p, args.out, res.frames, res.summary, getattr(args, "format", "csv"))
    s = res.summary
    al = s["alignment"]
    if al is not None:
        print(f"alignment over {al['window_s'][0]:.6g}..{al['window_s'][1]:.6g} s: roll {al['roll_deg']:.4f}, pitch "
              f"{al['pitch_deg']:.4f}, yaw {al['yaw_deg']:.3f} deg (1 sigma {al['sigma_roll_deg']:.2g} / "
              f"{al['sigma_pitch_deg']:.2g} / {al['sigma_yaw_deg']:.2g} deg), heading from {al['heading_source']}"
              + (f" ({al['gyrocompass_refused']})" if al["gyrocompass_refused"] else ""))
    runs = {k: s[k] for k in ("free", "aided") if s.get(k) is not None}
    if all("horizontal_error_m" in v for v in runs.values()):
        print_summary(runs)
    for k, v in runs.items():
        if "vs_gps" in v:
            g = v["vs_gps"]
            print(f"{k} vs GPS ({g['n_fixes']} fixes): horizontal RMS {g['horizontal_m']['rms']:.4g} m, max "
                  f"{g['horizontal_m']['max']:.4g} m; vertical RMS {g['vertical_m']['rms']:.4g} m")
    o = s.get("outage_summary")
    if o:
        kh = "hor_err_end_m" if o["basis"] == "truth" else "innov_hor_m"
        kv = "ver_err_end_m" if o["basis"] == "truth" else "innov_ver_m"
        if kh in o:
            print(f"{o['n']} GPS outages ({o['basis']}): horizontal at the end mean {o[kh]['mean']:.4g} / RMS "
                  f"{o[kh]['rms']:.4g} / max {o[kh]['max']:.4g} m; vertical max {o[kv]['max']:.4g} m")
    print(f"wrote {args.out}/")
