"""IMU gaps and single-sample outliers of a recorded log: detected, reported, and either bridged
or refused (run file ``[imu] on_gap``), never silently lost.

A row k of an :class:`irsfusion.logs.ImuLog` covers (t[k] - dt[k], t[k]]. When rows are missing
(dropped lines, non-finite rows), dt[k] spans the gap D, but the row's own sample covers one
nominal interval h: an increment log's increment is the motion of (t[k] - h, t[k]] (the motion of
the missing part is lost), a rate log's rate is the rate at t[k]. Bridging (``on_gap =
"bridge"``, gaps up to ``max_gap_s``) gives row k the interval h and inserts rows at the nominal
interval over (t[k-1], t[k] - h] whose increments integrate the angular rate and the specific
force interpolated linearly between the two neighbouring samples (trapezoidal rule, exact for a
linear rate; Savage 2000 Sec. 7.1.1 for increments as integrals of the rate). An increment whose
size shows that it covers the whole gap (its specific force |dv|/h about D/h times that of the
previous row) is an accumulating IMU's: kept as it is, counted, not bridged.

Outliers and transients. A sample is REPLACED (the same way, a run of consecutive bad samples
one bridged segment) only when it is physically implausible:

(a) beyond the sensor's range given in the run file (``gyro_range_dps``, ``accel_range_mps2``):
    a real reading cannot exceed the range the sensor saturates at, so this test has no false
    alarms when the range is right;
(b) inconsistent with the GNSS velocity: the generalised likelihood-ratio test of
    :mod:`.imucheck` (the sample as real motion against the sample as a fault, the attitude
    unknown), with the false-replacement probability per hour ``outlier_pfa_per_h`` (default
    1e-3) bounded there.

The robust screen only chooses the samples tested: a sample whose rate or specific force
deviates from the mean of its two neighbours, per axis, by more than ``outlier_mad`` times the
robust scale 1.4826 MAD of that deviation over the surrounding 2 W + 1 samples (floored at the
spec's white noise per sample: ARW / sqrt(h), VRW / sqrt(h), times sqrt(3/2) for the second
difference), and is the local maximum of that deviation. The screen's threshold is relative to
the local vibration level, so a real transient after a quiet stretch passes it: a screened
sample the GNSS velocity does not contradict (or that no GNSS velocity covers) is a
*transient*, REPORTED (``summary.json`` ``input.imu.imu_transients_kept``: count and times, the
console) and KEPT unchanged. The screen's own rate on real logs (reports, never changes) is
measured in ``benchmarks/imu_transients.py``.

Covariance over a bridged segment of length D (:func:`inflation`): the filter propagates over the
inserted rows, so its process noise of the bridged time (ARW, VRW, bias drives) enters by itself;
on top, the reconstruction's own uncertainty. Model: the true rate may deviate from the linear
interpolation by up to the change across the gap, Delta_w = w(after) - w(before) (and Delta_f);
taken as a 1-sigma error of |Delta_w| / 2 on each axis over the whole segment, the integrated
attitude error has sigma |Delta_w| D / 2 and the velocity error |Delta_f| D / 2, the position
error (the velocity error integrated over D, growing linearly) |Delta_f| D^2 / 4. These variances
are added to P (attitude, velocity, position, isotropic on the three navigation axes) at the
segment's last row -- the covariance inflation of an unmodelled input over a step (Brown & Hwang
4th ed. Sec. 9.4, "adding fictitious process noise"; as PX4 EKF2 does over IMU gaps)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numba import njit

from .. import logs
from ..logs import LogError
from . import imucheck

__all__ = ["GapConfig", "Bridger", "Event", "Transient", "inflation", "screen", "transient_lines", "console_lines", "ON_GAP_CHOICES", "DEFAULT_MAX_GAP_S"]

ON_GAP_CHOICES = ("bridge", "refuse")
DEFAULT_MAX_GAP_S = 2.0  # bridged up to this when [imu] max_gap_s is not given
GAP_RATIO = 1.5  # an interval > 1.5 nominal has at least one missing sample (one missing: 2 h)
WINDOW = 10  # half-width W of the outlier test's robust window, samples
_BLOCK = 1024  # rows per block of the robust test
MAD_TO_SIGMA = 1.4826  # sigma of a normal = 1.4826 MAD (Huber 1981 Sec. 5.1)


@dataclasses.dataclass(frozen=True)
class GapConfig:
    """What to do with gaps and outliers: ``on_gap`` "bridge" (up to ``max_gap_s``, refused above)
    or "refuse" (any gap is an error); ``outlier_mad`` the robust screen's threshold (0: no
    screen, so no GNSS test either); the ranges (rad/s, m/s^2 per axis; inf: none); the spec's
    white noise per sqrt(s) (floors of the robust scale); the GNSS consistency test
    (:mod:`.imucheck`): ``outlier_pfa_per_h`` its false-replacement probability per hour,
    ``lever_arm_m`` the antenna lever arm (body FRD), ``window_s`` the half-window H (s; 0: no
    test), ``bias_sd`` its bias prior; ``runfile`` for the messages."""

    on_gap: str = "bridge"
    max_gap_s: float = DEFAULT_MAX_GAP_S
    outlier_mad: float = 12.0
    gyro_range_radps: float = math.inf
    accel_range_mps2: float = math.inf
    gyro_arw: float = 0.0
    accel_vrw: float = 0.0
    runfile: str = "run file"
    outlier_pfa_per_h: float = imucheck.DEFAULT_PFA_PER_H
    lever_arm_m: tuple = (0.0, 0.0, 0.0)
    window_s: float = 0.0
    bias_sd: tuple = (1e-3, 1e-3, 1e-3, 1e-2, 1e-2, 1e-2)  # the test's bias prior, rad/s x 3, m/s^2 x 3


@dataclasses.dataclass(frozen=True)
class Event:
    """One bridged segment: kind ("gap", "outlier_range", "outlier_gnss", "spanned"), the file
    line of its first bad row, t0 -> t1 (s, t1 the segment's last row, where P is inflated), the
    rate and specific-force change across it (rad/s, m/s^2, norms)."""

    kind: str
    line: int
    t0: float
    t1: float
    dw: float
    df: float

    @property
    def duration_s(self):
        return self.t1 - self.t0


@dataclasses.dataclass(frozen=True)
class Transient:
    """A screened sample kept as it is: its file line, time (s), the screen's statistic (robust
    sigmas) and the GNSS test's Lambda (None: no GNSS velocity window covered it)."""

    line: int
    t_s: float
    sigmas: float
    lam: float | None


def inflation(ev: Event):
    """(var_pos m^2, var_vel (m/s)^2, var_att rad^2) added per navigation axis after a bridged
    segment (the module's model: sigma_att = |dw| D / 2, sigma_vel = |df| D / 2, sigma_pos =
    |df| D^2 / 4)."""
    d = ev.duration_s
    return (ev.df * d * d / 4.0) ** 2, (ev.df * d / 2.0) ** 2, (ev.dw * d / 2.0) ** 2


def _rates(kind, t, dt, dth, dv, cover):
    """Rates and specific forces of the rows and the time each is taken at: an increment over
    the interval it covers, at that interval's midpoint; a rate log's sample at its own time."""
    if kind == "rates":
        return dth / dt[:, None], dv / dt[:, None], t.copy()
    return dth / cover[:, None], dv / cover[:, None], t - 0.5 * cover


def _interp_rows(t_a, w_a, f_a, t_b, w_b, f_b, edges):
    """Increments of the rows between consecutive times ``edges`` (m+1,) for rates linear between
    (t_a, w_a) and (t_b, w_b): the rate at each row's midpoint times its interval (the
    trapezoidal integral of the linear rate)."""
    mid = 0.5 * (edges[1:] + edges[:-1])
    lam = ((mid - t_a) / (t_b - t_a))[:, None] if t_b > t_a else np.full((len(mid), 1), 0.5)
    h = np.diff(edges)[:, None]
    return (w_a + lam * (w_b - w_a)) * h, (f_a + lam * (f_b - f_a)) * h


def screen(w, f, nominal, cfg):
    """The robust screen (module docstring): (flagged rows, their statistic in robust sigmas,
    the largest over the six axes; 0 where not computed)."""
    n = len(w)
    flag = np.zeros(n, bool)
    stat = np.zeros(n)
    if cfg.outlier_mad > 0 and n >= 2 * WINDOW + 3:
        for x, white in ((w, cfg.gyro_arw), (f, cfg.accel_vrw)):
            d = np.zeros_like(x)
            d[1:-1] = x[1:-1] - 0.5 * (x[:-2] + x[2:])  # second difference / -2
            mad = rolling_mad(d, WINDOW)  # (n-2W, 3)
            floor = max(white / math.sqrt(nominal) * math.sqrt(1.5), 1e-9)
            scale = np.full_like(x, np.inf)
            scale[WINDOW:n - WINDOW] = np.maximum(MAD_TO_SIGMA * mad, floor)
            a = np.abs(d)
            peak = np.zeros(x.shape, bool)
            peak[1:-1] = (a[1:-1] >= a[:-2]) & (a[1:-1] >= a[2:])  # the spike, not its neighbours
            ratio = a / scale
            flag |= ((ratio > cfg.outlier_mad) & peak).any(axis=1)
            stat = np.maximum(stat, ratio.max(axis=1))
    return flag, stat


class Bridger:
    """Applies the gap and outlier rules to consecutive ImuLog chunks (:meth:`chunks`); the result
    is the same for any chunking (the rows of the last ``hold`` of a chunk wait for the next
    one's samples, the ``hold`` before stay as context: the robust window and the GNSS test's
    window). ``events`` lists every bridged segment in time order, ``transients`` the screened
    samples kept. ``gnss`` the GNSS velocity epochs (:func:`imucheck.gnss_velocity`; None: no
    consistency test, every screened sample is kept)."""

    def __init__(self, cfg: GapConfig, gnss: imucheck.GnssVelocity | None = None):
        self.cfg = cfg
        self.gnss = gnss if cfg.window_s > 0 else None
        self.events: list[Event] = []
        self.transients: list[Transient] = []
        self.untested = 0
        self.kept_spanned = 0
        self.rows_inserted = 0
        self.lam = None  # the GNSS test's threshold, from the log's rate (first chunk)

    # -- the parts --------------------------------------------------------------------------
    def _cover(self, kind, t, dt, dth, dv, nominal, lines, lo, hi):
        """The interval each row's sample covers (h for a gap row of an increment log, unless it
        is an accumulated increment) and the gap rows (index, D) in the rows [1:]."""
        cover = dt.copy()
        gaps = []
        for k in np.flatnonzero(dt[lo:hi] > GAP_RATIO * nominal) + lo:
            if k == 0:
                continue
            d = float(dt[k])
            if kind == "increments":
                f_prev = np.linalg.norm(dv[k - 1]) / cover[k - 1]
                span = np.linalg.norm(dv[k]) / f_prev if f_prev > 0 else nominal
                if abs(span - d) < abs(span - nominal):
                    self.kept_spanned += 1
                    self.events.append(Event("spanned", int(lines[k]), float(t[k] - d), float(t[k]), 0.0, 0.0))
                    continue
            cover[k] = nominal
            gaps.append((int(k), d))
        return cover, gaps

    def _refuse(self, src, lines, t, dt, k, why):
        raise LogError(f"{src}: line {int(lines[k])}, t_s = {float(t[k])!r}: IMU gap of {float(dt[k]):.6g} s from "
                       f"t = {float(t[k] - dt[k])!r} s (missing or dropped rows) {why}")

    def _hold(self, nominal):
        """Rows held back (and kept as context): the robust window and the GNSS test's window."""
        if self.gnss is None:
            return WINDOW
        return max(WINDOW, int(math.ceil(self.cfg.window_s / nominal)) + 2)

    # -- the stream --------------------------------------------------------------------------
    def chunks(self, chunks):
        """Yields the bridged chunks of the ImuLog chunks (rows inserted where bridged)."""
        ctx = None  # last hold emitted rows (context), as a tuple of arrays
        ctx_test = None  # the same rows as the tests see them (only the range outliers replaced)
        tail = None  # rows waiting for the next chunk's samples
        it = iter(chunks)
        nxt = next(it, None)
        hold = None
        while nxt is not None:
            cur, nxt = nxt, next(it, None)
            final = nxt is None
            if hold is None:
                hold = self._hold(float(cur.nominal_dt))
                self.lam = imucheck.threshold(1.0 / float(cur.nominal_dt), self.cfg.outlier_pfa_per_h)
            arrs = (cur.t, cur.dt, cur.dtheta, cur.dv, cur.flags,
                    cur.lines if cur.lines is not None else np.full(len(cur), -1, np.int64))
            pieces = [p for p in (ctx, tail) if p is not None] + [arrs]
            t, dt, dth, dv, flags, lines = (np.concatenate([p[i] for p in pieces]) for i in range(6))
            dth, dv = dth.copy(), dv.copy()
            n0 = len(ctx[0]) if ctx is not None else 0
            tdth, tdv = dth.copy(), dv.copy()
            if ctx_test is not None:
                tdth[:n0], tdv[:n0] = ctx_test
            hi = len(t) if final else max(len(t) - hold, n0)
            out = self._process(cur, t, dt, dth, dv, flags, lines, n0, hi, tdth, tdv)
            yield dataclasses.replace(cur, t=out[0], dt=out[1], dtheta=out[2], dv=out[3], flags=out[4], lines=out[5])
            keep = slice(max(hi - hold, 0), hi)
            ctx = tuple(a[keep] for a in (t, dt, dth, dv, flags, lines))
            ctx_test = (tdth[keep], tdv[keep])
            tail = tuple(a[hi:] for a in (t, dt, dth, dv, flags, lines))
            # the counters of the chunk were passed on with it; later pieces carry none
        if tail is not None and len(tail[0]):
            raise AssertionError("IMU rows left unbridged")  # pragma: no cover (final takes all)

    def _replace_run(self, kind, t, dt, dth, dv, w, f, ts, lines, k, e, record):
        """Rows k..e replaced by the interpolation of the rows k-1 and e+1 (rates w, f at ts)."""
        a, b = k - 1, e + 1
        edges = np.concatenate([[t[k] - dt[k]], t[k:e + 1]])
        dth[k:e + 1], dv[k:e + 1] = _interp_rows(ts[a], w[a], f[a], ts[b], w[b], f[b], edges)
        if record:
            self.events.append(Event(kind, int(lines[k]), float(t[k] - dt[k]), float(t[e]),
                                     float(np.linalg.norm(w[b] - w[a])), float(np.linalg.norm(f[b] - f[a]))))

    def _gnss_limits(self, t, dt, k, h):
        """(lo_t, hi_t): the GNSS test's window stops at the IMU gaps on either side of row k (the
        lost motion of a gap is not in the increments)."""
        big = np.flatnonzero(dt > GAP_RATIO * h)
        before, after = big[big <= k], big[big > k]
        lo_t = float(t[before[-1]]) if len(before) else -math.inf
        hi_t = float(t[after[0]] - dt[after[0]]) if len(after) else math.inf
        return lo_t, hi_t

    def _process(self, lg, t, dt, dth, dv, flags, lines, lo, hi, tdth, tdv):
        c, h = self.cfg, float(lg.nominal_dt)
        src = lg.source
        big = np.flatnonzero(dt[lo:hi] > GAP_RATIO * h) + lo
        big = big[big > 0]
        if c.on_gap == "refuse" and len(big):
            self._refuse(src, lines, t, dt, int(big[0]), f"refused by [imu] on_gap = \"refuse\" in {c.runfile} "
                         f"(on_gap = \"bridge\" reconstructs gaps up to max_gap_s)")
        for k in big:
            if dt[k] > c.max_gap_s:
                self._refuse(src, lines, t, dt, int(k), f"exceeds [imu] max_gap_s = {c.max_gap_s:g} s in {c.runfile} "
                             f"(the longest gap bridged)")
        cover, gaps = self._cover(lg.kind, t, dt, dth, dv, h, lines, lo, hi)
        # (a) beyond the range: replaced in the test arrays over every row not yet emitted (so the
        # tests see the same data for any chunking), recorded and emitted for the rows [lo, hi)
        w, f, ts = _rates(lg.kind, t, dt, tdth, tdv, cover)
        bad_r = (np.abs(w) > c.gyro_range_radps).any(axis=1) | (np.abs(f) > c.accel_range_mps2).any(axis=1)
        bad_r[:lo] = False
        nxt = lo
        for k in np.flatnonzero(bad_r):
            k = int(k)
            if k < nxt or k == 0 or k + 1 >= len(t):
                continue
            e = k
            while e + 1 < len(t) and bad_r[e + 1]:
                e += 1
            if e + 1 >= len(t):
                break
            self._replace_run("outlier_range", t, dt, tdth, tdv, w, f, ts, lines, k, e, record=k < hi)
            nxt = e + 1
        w, f, ts = _rates(lg.kind, t, dt, tdth, tdv, cover)
        # (b) the screen, then the GNSS test of each screened row; kept rows are reported
        flag, stat = screen(w, f, h, c)
        flag &= ~bad_r
        flag[:lo] = False
        flag[hi:] = False
        dth[lo:hi], dv[lo:hi] = tdth[lo:hi], tdv[lo:hi]  # the range replacements emitted
        for k in np.flatnonzero(flag):
            k = int(k)
            if k == 0 or k + 1 >= len(t):
                continue
            verdict = imucheck.UNTESTABLE
            edges = np.array([t[k] - dt[k], t[k]])
            rth, rv = _interp_rows(ts[k - 1], w[k - 1], f[k - 1], ts[k + 1], w[k + 1], f[k + 1], edges)
            if self.gnss is not None:
                lo_t, hi_t = self._gnss_limits(t, dt, k, h)
                verdict = imucheck.glrt(t, cover, tdth, tdv, k, rth[0], rv[0], self.gnss, c.lever_arm_m, c.window_s,
                                        c.bias_sd, lo_t, hi_t)
            if verdict.replace(self.lam):
                dth[k], dv[k] = rth[0], rv[0]
                self.events.append(Event("outlier_gnss", int(lines[k]), float(t[k] - dt[k]), float(t[k]),
                                         float(np.linalg.norm(w[k + 1] - w[k - 1])),
                                         float(np.linalg.norm(f[k + 1] - f[k - 1]))))
            else:
                self.untested += verdict.m == 0
                self.transients.append(Transient(int(lines[k]), float(t[k]), float(stat[k]),
                                                 float(verdict.lam) if verdict.m else None))
        # bridge the gaps: row k keeps its own sample over h, rows inserted over (t[k-1], t[k] - h]
        w, f, ts = _rates(lg.kind, t, dt, dth, dv, cover)
        parts, p0 = [], lo
        for k, d in gaps:
            a = k - 1
            m = max(int(round((d - h) / h)), 1)
            edges = np.linspace(t[a], t[k] - h, m + 1)
            ta, tb = ts[a], (t[k] if lg.kind == "rates" else t[k] - 0.5 * h)
            ith, idv = _interp_rows(ta, w[a], f[a], tb, w[k], f[k], edges)
            if lg.kind == "rates":
                dth[k], dv[k] = w[k] * h, f[k] * h  # the rate at t[k] over its own interval
            parts.append(tuple(x[p0:k] for x in (t, dt, dth, dv, flags, lines)))
            parts.append((edges[1:], np.diff(edges), ith, idv, np.full(m, logs.GAP, np.int32),
                          np.full(m, lines[k], np.int64)))
            p0 = k
            self.rows_inserted += m
            dt[k] = h
            self.events.append(Event("gap", int(lines[k]), float(t[a]), float(t[k]),
                                     float(np.linalg.norm(w[k] - w[a])), float(np.linalg.norm(f[k] - f[a]))))
        parts.append(tuple(x[p0:hi] for x in (t, dt, dth, dv, flags, lines)))
        return tuple(np.concatenate([p[i] for p in parts]) for i in range(6))

    def report(self):
        """summary.json's ``input.imu.bridged``: per kind count, total time, first line and time."""
        out = {"gaps": 0, "gap_time_s": 0.0, "longest_gap_s": 0.0, "outliers_range": 0, "outliers_gnss": 0,
               "spanned_increments": 0, "rows_inserted": self.rows_inserted, "first": {}}
        key = {"gap": "gaps", "outlier_range": "outliers_range", "outlier_gnss": "outliers_gnss",
               "spanned": "spanned_increments"}
        for ev in sorted(self.events, key=lambda e: e.t1):
            out[key[ev.kind]] += 1
            if ev.kind == "gap":
                out["gap_time_s"] += ev.duration_s
                out["longest_gap_s"] = max(out["longest_gap_s"], ev.duration_s)
            out["first"].setdefault(ev.kind, {"line": ev.line, "t_s": ev.t1, "duration_s": ev.duration_s})
        return out

    def transients_report(self, limit=50):
        """summary.json's ``input.imu.imu_transients_kept``: the screened samples kept as they are
        (count; line, time, screen statistic and GNSS Lambda of the first ``limit``), the GNSS
        test's threshold, half-window and false-replacement probability per hour."""
        first = self.transients[:limit]
        return {"count": len(self.transients), "untested_no_gnss": int(self.untested),
                "t_s": [x.t_s for x in first], "line": [x.line for x in first],
                "screen_sigmas": [x.sigmas for x in first], "gnss_lambda": [x.lam for x in first],
                "screen_threshold_sigmas": self.cfg.outlier_mad,
                "gnss_test": None if self.gnss is None else {
                    "lambda_threshold": self.lam, "window_half_s": self.cfg.window_s,
                    "pfa_per_h": self.cfg.outlier_pfa_per_h}}


_CONSOLE = (("gap", "gaps", "IMU gaps bridged"), ("outlier_range", "outliers_range", "IMU samples beyond the range bridged"),
            ("outlier_gnss", "outliers_gnss", "IMU outlier samples (inconsistent with the GNSS velocity) bridged"),
            ("spanned", "spanned_increments", "IMU increments spanning a gap (kept whole)"))


def rolling_mad(d, half):
    """MAD of each column of ``d`` (n, m) over the windows d[i:i + 2 half + 1]: the median of
    |d - median| (Huber 1981 Sec. 5.1), (n - 2 half, m). The compiled kernel
    (:func:`_rolling_mad_kernel`) selects the same order statistics as ``numpy.median`` and forms
    the same differences, so the values are equal bit for bit; non-finite input (where
    numpy.median's NaN rules apply) takes the numpy form."""
    d = np.ascontiguousarray(d, dtype=np.float64)
    if len(d) < 2 * half + 1:
        return np.empty((0,) + d.shape[1:])
    if np.isfinite(d).all():
        return _rolling_mad_kernel(d, int(half))
    win = np.lib.stride_tricks.sliding_window_view(d, 2 * half + 1, axis=0)  # (n-2W, m, 2W+1), a view
    mad = np.empty(win.shape[:2])
    for j in range(0, len(win), _BLOCK):  # in blocks: the memory stays bounded for a whole file
        wb = win[j:j + _BLOCK]
        mad[j:j + _BLOCK] = np.median(np.abs(wb - np.median(wb, axis=-1)[..., None]), axis=-1)
    return mad


@njit(cache=True)
def _left_index(a, v):  # pragma: no cover (compiled)
    """The first index i with a[i] >= v of the sorted a (numpy.searchsorted, side 'left'), by
    bisection."""
    lo, hi = 0, a.shape[0]
    while lo < hi:
        mid = (lo + hi) // 2
        if a[mid] < v:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(cache=True)
def _rolling_mad_kernel(d, half):  # pragma: no cover (compiled)
    """Sliding sorted window (one value out, one in per step); the MAD is the half-th smallest
    distance to the median, merged from the two sorted sides of the window."""
    n, m = d.shape
    L = 2 * half + 1
    out = np.empty((n - L + 1, m))
    buf = np.empty(L)
    for j in range(m):
        # insertion sort of the first window (L = 21; numba's sort and searchsorted cost ~1 s
        # of first compile for their generic code)
        for k in range(L):
            v = d[k, j]
            p = k
            while p > 0 and buf[p - 1] > v:
                buf[p] = buf[p - 1]
                p -= 1
            buf[p] = v
        for i in range(n - L + 1):
            if i > 0:
                old, new = d[i - 1, j], d[i + L - 1, j]
                p = _left_index(buf, old)  # buf[p] == old (finite values: found)
                q = _left_index(buf, new)
                if q > p:
                    for k in range(p, q - 1):
                        buf[k] = buf[k + 1]
                    buf[q - 1] = new
                else:
                    for k in range(p, q, -1):
                        buf[k] = buf[k - 1]
                    buf[q] = new
            med = buf[half]
            lo, hi = half - 1, half + 1  # distances grow away from the median on both sides
            dist = 0.0
            for _ in range(half):
                if hi >= L or (lo >= 0 and abs(buf[lo] - med) <= abs(buf[hi] - med)):
                    dist = abs(buf[lo] - med)
                    lo -= 1
                else:
                    dist = abs(buf[hi] - med)
                    hi += 1
            out[i, j] = dist
    return out


def console_lines(report, source):
    """One line per kind with its count and first line number (``irsfusion run``), from
    :meth:`Bridger.report` (summary.json ``input.imu.bridged``)."""
    out = []
    for kind, key, text in _CONSOLE:
        if report and report.get(key):
            first = report["first"][kind]
            extra = f", {report['gap_time_s']:.3g} s in all" if kind == "gap" else ""
            out.append(f"{text}: {report[key]}{extra}, first at {source} line {first['line']}, t = {first['t_s']:.3f} s")
    return out


def transient_lines(report, shown=5):
    """The console line of the transients kept (``irsfusion run``), from
    :meth:`Bridger.transients_report` (summary.json ``input.imu.imu_transients_kept``)."""
    if not report or not report.get("count"):
        return []
    times = ", ".join(f"{x:.3f}" for x in report["t_s"][:shown]) + (", ..." if report["count"] > shown else "")
    why = "not contradicted by the GNSS velocity" if report.get("gnss_test") else "no GNSS velocity to test them"
    return [f"IMU transients kept (screen > {report['screen_threshold_sigmas']:g} robust sigmas, {why}): "
            f"{report['count']} at t = {times} s"]
