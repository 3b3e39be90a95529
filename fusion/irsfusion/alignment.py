"""Stationary coarse alignment: accelerometer levelling and gyrocompassing (thesis Sec. II.8.2
and III.6.2), with the accuracy the sensors allow and a refusal when it is not good enough.

At rest the IMU measures f_b = C_bn (0, 0, -g) and omega_b = C_bn omega_ie_n (the transport rate
is zero). Levelling takes roll and pitch from the mean specific force; gyrocompassing takes the
heading from the horizontal earth-rate components once the gyro vector is levelled
(Titterton & Weston, *Strapdown Inertial Navigation Technology*, 2nd ed., 2004, Sec. 10.2.1
"analytic coarse alignment"; Groves, *Principles of GNSS, Inertial and Multisensor Integrated
Navigation Systems*, 2nd ed., 2013, Sec. 5.6.2 "levelling" and "gyrocompassing").

Achievable accuracy (same sources): a horizontal accelerometer error df tilts the computed
vertical by df / g; a horizontal gyro error dw perpendicular to north turns the computed north
by dw / (Omega cos L); a tilt e leaks the vertical earth rate Omega sin L into the horizontal and
adds e tan L of heading error. Averaging white noise over T seconds leaves ARW / sqrt(T) of gyro
and VRW / sqrt(T) of accelerometer error. With 0.01 deg/h of gyro bias the heading is good to
~0.05 deg at mid latitudes; with a consumer MEMS gyro (hundreds of deg/h) the earth rate
(15 deg/h, 12 deg/h horizontal at 36.7 deg) is buried and :func:`align` refuses.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from . import attitude, earth
from .units import DPH, G0

__all__ = ["AlignmentError", "AlignmentResult", "detect_stationary", "coarse_align", "align",
           "heading_from_gps_course"]

# detect_stationary defaults. Per-sample noise at 100-200 Hz is ~2-3 mg (0.02-0.03 m/s^2) for a
# consumer MEMS accelerometer and ~0.1 deg/s (0.002 rad/s) for a consumer MEMS gyro; people
# boarding, a taxiing aircraft or engine run-up exceed 10 mg of |f| scatter and 0.5 deg/s of rate.
WINDOW_S = 2.0
MIN_DURATION_S = 10.0
ACCEL_STD_MAX_MPS2 = 0.1  # std of each accelerometer axis over a window (about 10 mg)
GYRO_STD_MAX_RADPS = 0.01  # std of each gyro axis over a window (0.57 deg/s)
GYRO_RATE_MAX_RADPS = 0.01  # |mean rate| over a window: catches a slow steady turn
GRAVITY_TOL_MPS2 = 0.3  # |mean |f| - g|: catches a steady acceleration (and g-unit data)
MAX_HEADING_SIGMA_RAD = math.radians(5.0)


class AlignmentError(ValueError):
    """Alignment impossible or not accurate enough; the message says why and what to do."""


@dataclasses.dataclass(frozen=True)
class AlignmentResult:
    """Coarse attitude (rad, ZYX Euler of mat_nb) with its predicted 1-sigma accuracy (rad)."""

    roll: float
    pitch: float
    yaw: float
    window: tuple[float, float]  # stationary interval used, s
    n_samples: int
    duration_s: float
    sigma_roll: float
    sigma_pitch: float
    sigma_yaw: float
    heading_source: str  # "gyrocompass" or "given"
    mean_f_b: tuple[float, float, float]  # mean specific force over the window, m/s^2
    mean_w_b: tuple[float, float, float]  # mean angular rate over the window, rad/s

    @property
    def quat_nb(self) -> tuple[float, float, float, float]:
        return attitude.euler_to_quat(self.roll, self.pitch, self.yaw)

    @property
    def mat_nb(self) -> np.ndarray:
        return attitude.euler_to_mat(self.roll, self.pitch, self.yaw)


def _intervals(t, dt):
    t = np.asarray(t, float)
    if dt is None:
        if len(t) < 2:
            raise AlignmentError(f"alignment needs at least 2 samples, got {len(t)}")
        d = np.diff(t)
        dt = np.concatenate([[np.median(d)], d])  # first interval unknown: nominal (as logs.py)
    return t, np.asarray(dt, float)


def _window_stats(x, n):
    """Mean and std of x over every window of n consecutive samples (cumulative sums about x[0]
    to avoid cancellation)."""
    x = x - x[0]
    c1 = np.concatenate([[0.0], np.cumsum(x)])
    c2 = np.concatenate([[0.0], np.cumsum(x * x)])
    s1 = c1[n:] - c1[:-n]
    s2 = c2[n:] - c2[:-n]
    mean = s1 / n
    var = np.maximum(s2 / n - mean * mean, 0.0)
    return mean, np.sqrt(var * n / (n - 1))


def detect_stationary(t, dtheta, dv, dt=None, window_s: float = WINDOW_S, min_duration_s: float = MIN_DURATION_S,
                      accel_std_max_mps2: float = ACCEL_STD_MAX_MPS2, gyro_std_max_radps: float = GYRO_STD_MAX_RADPS,
                      gyro_rate_max_radps: float = GYRO_RATE_MAX_RADPS,
                      gravity_tol_mps2: float = GRAVITY_TOL_MPS2) -> tuple[float, float]:
    """(t_start, t_end) of the first still period lasting at least ``min_duration_s``.

    A window of ``window_s`` is still when, over it, the std of every accelerometer axis <=
    accel_std_max_mps2 (not of |f|: a horizontal acceleration a changes |f| only by a^2 / 2g), the
    std of every gyro axis <= gyro_std_max_radps, |mean rate| <= gyro_rate_max_radps and
    |mean |f| - G0| <= gravity_tol_mps2 (the four defaults are justified above). The
    period is the union of consecutive still windows, less a quarter window at an end next to
    motion (the onset of motion hides in a window's average for a few samples); it covers the
    rows whose intervals (t_k - dt_k, t_k] lie inside it. Limitation: a vehicle moving at constant velocity in a
    straight line is indistinguishable from one at rest by an IMU alone.
    """
    t, dt = _intervals(t, dt)
    if len(t) < 2:
        raise AlignmentError(f"detect_stationary: {len(t)} sample(s) in the search span, fewer than one {window_s:g} s "
                             "window (alignment_search_s too short?)")
    w = np.asarray(dtheta, float) / dt[:, None]
    f = np.asarray(dv, float) / dt[:, None]
    n_w = max(2, int(round(window_s / float(np.median(dt)))))
    if len(t) < n_w:
        raise AlignmentError(f"detect_stationary: {len(t)} samples, fewer than one {window_s:g} s window ({n_w})")
    fa = np.linalg.norm(f, axis=1)
    mean_fa, _ = _window_stats(fa, n_w)
    std_fa = np.max(np.stack([_window_stats(f[:, j], n_w)[1] for j in range(3)], 1), 1)
    stats = [_window_stats(w[:, j], n_w) for j in range(3)]
    mean_w = np.stack([m + w[0, j] for j, (m, _) in enumerate(stats)], 1)
    std_w = np.max(np.stack([s for _, s in stats], 1), 1)
    rate = np.linalg.norm(mean_w, axis=1)
    still = ((std_fa <= accel_std_max_mps2) & (std_w <= gyro_std_max_radps) & (rate <= gyro_rate_max_radps)
             & (np.abs(mean_fa + fa[0] - G0) <= gravity_tol_mps2))
    # runs of consecutive still windows -> sample ranges [i0, i1 + n_w - 1]
    edges = np.diff(np.concatenate([[0], still.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    # a motion onset inside a window can pass the tests for a few samples (the window averages
    # it down), so a run bounded by a failing window loses a guard of a quarter window there
    guard = n_w // 4
    longest = 0.0
    for i0, i1 in zip(starts, ends):
        j0 = i0 + guard if i0 > 0 else i0
        j1 = i1 + n_w - 1 - (guard if i1 < len(still) - 1 else 0)
        if j1 <= j0:
            continue
        t0, t1 = t[j0] - dt[j0], t[j1]
        if t1 - t0 >= min_duration_s:
            return float(t0), float(t1)
        longest = max(longest, t1 - t0)
    k = int(np.argmin(std_fa / accel_std_max_mps2 + std_w / gyro_std_max_radps))
    raise AlignmentError(
        f"no stationary period of at least {min_duration_s:g} s (longest still stretch {longest:.3g} s); the quietest "
        f"{window_s:g} s window has accel std {std_fa[k]:.3g} m/s^2 (limit {accel_std_max_mps2:g}), gyro std "
        f"{std_w[k]:.3g} rad/s (limit {gyro_std_max_radps:g}), |mean rate| {rate[k]:.3g} rad/s (limit "
        f"{gyro_rate_max_radps:g}); give the window explicitly or relax the thresholds"
    )


def coarse_align(mean_f_b, mean_w_b, lat: float) -> tuple[float, float, float]:
    """(roll, pitch, yaw) in rad from the mean specific force and angular rate at rest (FRD body,
    NED navigation frame). ``lat`` is not needed by the formulas (the heading is the direction
    of the horizontal earth rate, north by definition) and is checked only for range."""
    if not abs(lat) <= math.pi / 2:
        raise AlignmentError(f"latitude {lat!r} rad is outside [-pi/2, pi/2] (degrees passed for radians?)")
    fx, fy, fz = (float(v) for v in mean_f_b)
    # Levelling: f_b = C_bn (0, 0, -g) = (g sin p, -g sin r cos p, -g cos r cos p)
    # (Titterton & Weston Sec. 10.2.1; Groves Sec. 5.6.2), written out for FRD body / NED
    roll = math.atan2(-fy, -fz)
    pitch = math.atan2(fx, math.hypot(fy, fz))
    # Gyrocompassing: level the rate, omega_l = Ry(p) Rx(r) omega_b = Rz(yaw)^T omega_ie_n
    # = (Omega cos L cos y, -Omega cos L sin y, -Omega sin L)  (Groves Sec. 5.6.2;
    # Titterton & Weston Sec. 10.2.1)
    w_l = attitude.euler_to_mat(roll, pitch, 0.0) @ np.asarray(mean_w_b, float)
    yaw = math.atan2(-w_l[1], w_l[0])
    return roll, pitch, yaw


def align(t, dtheta, dv, lat: float, window=None, *, gyro_bias_sigma_radps: float, accel_bias_sigma_mps2: float,
          allow_gyrocompass: bool = True, heading: float | None = None, heading_sigma_rad: float = math.nan,
          height_m: float = 0.0, max_heading_sigma_rad: float = MAX_HEADING_SIGMA_RAD,
          gyro_arw_rad_rt_s: float | None = None, accel_vrw_mps_rt_s: float | None = None, dt=None,
          **detect_kw) -> AlignmentResult:
    """Stationary coarse alignment from IMU increments (rows over (t_k - dt_k, t_k]).

    ``window``: (t0, t1) in s, or None to find it with :func:`detect_stationary` (``detect_kw``
    passed on). Rows whose interval midpoint lies in the window are averaged. Bias sigmas are
    per axis (turn-on bias uncertainty of the sensor); the noise terms use ``gyro_arw_rad_rt_s``
    / ``accel_vrw_mps_rt_s`` when given, otherwise the scatter of the samples in the window
    (white-noise assumption: sample std / sqrt(N)). ``heading`` (rad), when given, replaces
    gyrocompassing. Raises AlignmentError when the window is not at rest or when the predicted
    gyrocompass heading sigma exceeds ``max_heading_sigma_rad``.
    """
    t, dt = _intervals(t, dt)
    dtheta, dv = np.asarray(dtheta, float), np.asarray(dv, float)
    if window is None:
        window = detect_stationary(t, dtheta, dv, dt, **detect_kw)
    t0, t1 = float(window[0]), float(window[1])
    mid = t - 0.5 * dt
    sel = (mid >= t0) & (mid <= t1)
    n = int(sel.sum())
    if n < 2:
        raise AlignmentError(f"alignment window {t0!r}..{t1!r} s holds {n} sample(s); the IMU log covers "
                             f"{float(t[0] - dt[0])!r}..{float(t[-1])!r} s")
    T = float(dt[sel].sum())
    mean_f = dv[sel].sum(0) / T  # exact mean of f over the window from the increments
    mean_w = dtheta[sel].sum(0) / T
    g = float(earth.gravity(lat, height_m))
    fa = float(np.linalg.norm(mean_f))
    if abs(fa - g) > detect_kw.get("gravity_tol_mps2", GRAVITY_TOL_MPS2):
        raise AlignmentError(
            f"mean |f| over {t0:.6g}..{t1:.6g} s is {fa:.5g} m/s^2 but gravity at latitude {math.degrees(lat):.1f} deg is "
            f"{g:.5g} m/s^2: the vehicle was accelerating, or the accelerometer units or scale are wrong"
        )
    # noise left after averaging T seconds of white noise: ARW / sqrt(T), VRW / sqrt(T)
    # (Groves Ch. 4, random noise; the standard deviation of a mean of white noise)
    if gyro_arw_rad_rt_s is None:
        sw = float(np.sqrt(np.mean(np.var(dtheta[sel] / dt[sel, None], axis=0, ddof=1)))) / math.sqrt(n)
    else:
        sw = gyro_arw_rad_rt_s / math.sqrt(T)
    if accel_vrw_mps_rt_s is None:
        sf = float(np.sqrt(np.mean(np.var(dv[sel] / dt[sel, None], axis=0, ddof=1)))) / math.sqrt(n)
    else:
        sf = accel_vrw_mps_rt_s / math.sqrt(T)
    # levelling accuracy: d(tilt) = d(f_horizontal) / g  (Titterton & Weston Sec. 10.2.1)
    sigma_tilt = math.hypot(accel_bias_sigma_mps2, sf) / g
    roll, pitch, yaw = coarse_align(mean_f, mean_w, lat)
    omega_h = earth.OMEGA_IE * math.cos(lat)
    if heading is not None:
        yaw, sigma_yaw, source = float(heading), float(heading_sigma_rad), "given"
    elif not allow_gyrocompass:
        raise AlignmentError("gyrocompassing disabled (allow_gyrocompass=False) and no heading given: supply a heading "
                             "in the run file or use GPS course (alignment.heading_from_gps_course)")
    else:
        sg = math.hypot(gyro_bias_sigma_radps, sw)
        rate_excess = abs(float(np.linalg.norm(mean_w)) - earth.OMEGA_IE)
        if rate_excess > 5.0 * math.sqrt(3.0) * sg + 1e-12:
            raise AlignmentError(
                f"mean angular rate {np.linalg.norm(mean_w) / DPH:.4g} deg/h over {t0:.6g}..{t1:.6g} s differs from the "
                f"earth rate {earth.OMEGA_IE / DPH:.4g} deg/h by more than 5 sigma of the stated gyro bias and noise "
                f"({sg / DPH:.3g} deg/h per axis): the vehicle was turning, or gyro_bias_sigma_radps is understated"
            )
        # heading accuracy: dpsi = dw_E / (Omega cos L) + d(tilt) tan L  (Titterton & Weston
        # Sec. 10.2.1; Groves Sec. 5.6.2)
        s_bias = gyro_bias_sigma_radps / omega_h
        s_noise = sw / omega_h
        sigma_yaw = math.sqrt(s_bias**2 + s_noise**2 + (sigma_tilt * math.tan(lat)) ** 2)
        if sigma_yaw > max_heading_sigma_rad:
            y = math.degrees(sigma_yaw)
            ytxt = f"{y:.3g} deg" if y < 180.0 else (
                f"more than 180 deg (small-angle estimate {y:.0f} deg: the bias exceeds the horizontal earth rate, "
                "the heading is unobservable)")
            raise AlignmentError(
                f"gyrocompassing refused: gyro bias {gyro_bias_sigma_radps / DPH:.3g} deg/h gives heading uncertainty "
                f"{ytxt} at latitude {math.degrees(lat):.1f} deg (horizontal earth rate {omega_h / DPH:.3g} deg/h; "
                f"noise over {T:.3g} s adds {math.degrees(s_noise):.2g} deg; limit "
                f"{math.degrees(max_heading_sigma_rad):.3g} deg): supply a heading in the run file or use GPS course "
                "(alignment.heading_from_gps_course)"
            )
        source = "gyrocompass"
    return AlignmentResult(
        roll, pitch, yaw, (t0, t1), n, T, sigma_tilt, sigma_tilt, sigma_yaw, source,
        tuple(float(v) for v in mean_f), tuple(float(v) for v in mean_w),
    )


def heading_from_gps_course(vn, ve, min_speed_mps: float = 5.0):
    """Course over ground atan2(ve, vn) (rad) as a heading substitute: equal to the heading only
    without sideslip or crab (on the runway, in still air). Scalars give a float (AlignmentError
    below ``min_speed_mps``); arrays give an array with NaN where slower (AlignmentError if all
    are). The course uncertainty is about sigma_v / speed."""
    vn_a, ve_a = np.asarray(vn, float), np.asarray(ve, float)
    speed = np.hypot(vn_a, ve_a)
    course = np.arctan2(ve_a, vn_a)  # track angle from north, clockwise (NED)
    slow = ~(speed >= min_speed_mps)
    if np.all(slow):
        raise AlignmentError(
            f"GPS speed {float(np.max(speed)) if speed.size else 0.0:.3g} m/s is below min_speed_mps = {min_speed_mps:g}: "
            "the course over ground is too noisy to serve as a heading"
        )
    if course.ndim == 0:
        return float(course)
    return np.where(slow, np.nan, course)
