"""Initialization of a recorded-log run: the head of the IMU log, the still window, coarse
alignment with the heading from gyrocompassing, the run file or the GPS course, the initial
position and velocity from the fixes, and the filter's initial sigmas that follow the data
(rules in the :mod:`irsfusion.recorded` docstring)."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pandas as pd

from .. import alignment, attitude, earth, logs
from ..config import ConfigError, where
from ..jitcache import kernel_array
from ..logs import LogError
from ..scenario import FilterConfig
from ..strapdown import run_free_chunk
from ..units import DPH
from .runfile import RunFile
from .truth import MATCH_TOL_S, Truth, wrap_pi

__all__ = ["Head", "Init", "read_head", "head_need", "initialize", "ALIGN_END_MARGIN_S", "COURSE_MIN_SPEED_MPS"]

ALIGN_END_MARGIN_S = alignment.WINDOW_S  # trimmed from a detected still period that ends in motion
COURSE_MIN_SPEED_MPS = 10.0  # default [initial] course_min_speed_mps: 0.1 m/s velocity noise -> 0.6 deg


@dataclasses.dataclass(frozen=True)
class Head:
    """The first rows of the IMU log (up to the end of the initialization span) on the nav grid:
    T (n+1,) with T[0] the log start; rows k covers (T[k], T[k+1]]."""

    T: np.ndarray
    dtheta: np.ndarray
    dv: np.ndarray
    dt: np.ndarray


def read_head(chunks, need):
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
    return Head(T, np.asarray(head.dtheta[:n]), np.asarray(head.dv[:n]), np.asarray(head.dt[:n])), \
        itertools.chain(buf, chunks), head


@dataclasses.dataclass(frozen=True)
class Init:
    j0: int  # nav index of the start on the global grid (0 = the log start)
    nav0: np.ndarray
    cfg: FilterConfig  # with the initial sigmas that follow the data
    info: dict
    align: dict | None


def _fix_lla(gps, k):
    r = gps.iloc[k]
    return math.radians(float(r["lat_deg"])), math.radians(float(r["lon_deg"])), float(r["alt_m"])


def _imu_from_antenna(lat, lon, alt, quat_nb, lever):
    from ..sensors.gps import ned_to_lla_offset

    d = -(attitude.quat_to_mat(tuple(quat_nb)) @ np.asarray(lever, float))
    dlat, dlon, dalt = ned_to_lla_offset(lat, alt, d)
    return float(lat + dlat), float(lon + dlon), float(alt + dalt)


def _course_candidates(gps, gps_spec):
    """(t, vN, vE, sigma of each velocity, how): the fixes' velocity columns (their own sd
    columns when present), else the differences of consecutive fixes at their mid times
    (sigma from the fixes' sd columns, else sqrt(2) sigma_h / dt)."""
    t = gps["t_s"].to_numpy()
    if "vn_mps" in gps.columns:
        sig = (np.hypot(gps["sd_vn_mps"].to_numpy(), gps["sd_ve_mps"].to_numpy()) / math.sqrt(2.0)
               if "sd_vn_mps" in gps.columns else np.full(len(t), gps_spec.sigma_vel_mps))
        return t, gps["vn_mps"].to_numpy(), gps["ve_mps"].to_numpy(), np.maximum(sig, 1e-3), "gps velocity"
    lat, lon, alt = (np.radians(gps["lat_deg"].to_numpy()), np.radians(gps["lon_deg"].to_numpy()), gps["alt_m"].to_numpy())
    dn, de, _ = earth.local_ned_offset(lat[1:], lon[1:], alt[1:], lat[:-1], lon[:-1], alt[:-1])
    dtf = np.maximum(np.diff(t), 1e-9)
    if "sd_north_m" in gps.columns:  # the fixes' own sigmas: per axis sqrt(sd_k^2 + sd_k+1^2) / dt
        s2 = 0.5 * (gps["sd_north_m"].to_numpy() ** 2 + gps["sd_east_m"].to_numpy() ** 2)
        sig = np.sqrt(s2[1:] + s2[:-1]) / dtf
    else:
        sig = math.sqrt(2.0) * max(gps_spec.sigma_h_m, 1e-3) / dtf
    return 0.5 * (t[1:] + t[:-1]), dn / dtf, de / dtf, sig, "gps position difference"


def _imu_speed_bound(head, f_rest, ta, tb):
    """Upper bound of the horizontal speed change between ta and tb from the IMU: the integral
    of |f_xy^b - f_xy,rest| (the still period's mean removes the mounting tilt's gravity part)."""
    T = head.T[1:]
    rows = (T > ta) & (T <= tb)
    dv = head.dv[rows, :2] - np.asarray(f_rest, float)[:2] * head.dt[rows, None]
    return float(np.linalg.norm(dv, axis=1).sum())


COURSE_SPEED_AGREE_MPS = 0.3  # consecutive course fixes: speeds within max(0.3 m/s, 15 % of their median)
COURSE_SPEED_AGREE_FRAC = 0.15  # of their linear trend, and each change within the IMU bound + 0.3 m/s


def _course(gps, t_after, t_before, gps_spec, vmin, n, head=None, f_rest=None):
    """The GPS course from the first n consecutive velocities (fix velocities or position
    differences) faster than vmin whose speeds agree with each other and with the IMU (a
    position jump gives two apparent speeds far from their neighbours': rejected). Returns
    ((t, course rad, sigma rad, how), n rejected windows) or (None, n rejected). The course is
    the circular mean at the mean time; its sigma the velocity noise over the speed, averaged
    over n, combined with the scatter of the courses about their linear trend."""
    t, vn, ve, sig, how = _course_candidates(gps, gps_spec)
    sp = np.hypot(vn, ve)
    ok = (t > t_after) & (t <= t_before) & (sp >= vmin)
    dts = np.diff(t)
    step = float(np.median(dts)) if len(dts) else 1.0
    rejected = 0
    for k in np.flatnonzero(ok):
        w = slice(int(k), int(k) + n)
        if k + n > len(t) or not ok[w].all() or np.any(np.diff(t[w]) > 1.5 * step):
            continue
        s = sp[w]
        med = float(np.median(s))
        # with each other: about their linear trend in time (an accelerating vehicle agrees)
        fit = np.polyval(np.polyfit(t[w] - t[w].mean(), s, 1), t[w] - t[w].mean()) if n >= 3 else np.full(n, s.mean())
        agree = np.max(np.abs(s - fit)) <= max(COURSE_SPEED_AGREE_MPS, COURSE_SPEED_AGREE_FRAC * med)
        if agree and head is not None:
            tw = t[w]
            agree = all(abs(s[i + 1] - s[i]) <= _imu_speed_bound(head, f_rest, tw[i], tw[i + 1]) + COURSE_SPEED_AGREE_MPS
                        for i in range(n - 1))
        if not agree:
            rejected += 1
            continue
        c = np.arctan2(ve[w], vn[w])
        cm = math.atan2(float(np.sin(c).mean()), float(np.cos(c).mean()))
        tm = float(t[w].mean())
        r = wrap_pi(c - cm)
        resid = r - np.polyval(np.polyfit(t[w] - tm, r, 1), t[w] - tm) if n >= 3 else r
        s_noise = math.sqrt(float(np.mean((sig[w] / s) ** 2)) / n)
        s_scatter = float(np.sqrt(np.sum(resid ** 2) / max(n - 2, 1)) / math.sqrt(n))
        return (tm, float(wrap_pi(cm)), math.hypot(s_noise, s_scatter), how), rejected
    return None, rejected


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
    course: dict | None = None  # the GPS-course heading used (time, course, its sigma, windows rejected)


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
    T, ini = head.T, rf.initial
    c, rejected = _course(gps, w1, T[-1], rf.gps_spec, ini.course_min_speed_mps, ini.course_fixes, head, lvl.mean_f_b)
    if c is None:
        return None, rejected
    tc, course, s_course, how = c
    jc = min(_j_of(T, tc), len(T) - 1)
    lat, lon, alt = st.lla
    sl = slice(st.j0, jc)
    yaw = 0.0
    for _ in range(2):  # the second pass compensates the earth rate with the right heading
        nav_s = np.array([lat, lon, alt, *st.vel, *attitude.euler_to_quat(lvl.roll, lvl.pitch, yaw)])
        prev = np.concatenate([head.dtheta[st.j0], head.dv[st.j0]])
        nv = run_free_chunk(nav_s, prev, *(kernel_array(a[sl]) for a in (head.dtheta, head.dv, head.dt)))
        yaw = float(wrap_pi(yaw + course - attitude.quat_to_euler(tuple(nv[-1, 6:10]))[2]))
    s_drift = kw["gyro_bias_sigma_radps"] * float(T[jc] - T[st.j0])
    st.src["heading"] = (f"GPS course ({how}, {ini.course_fixes} consecutive fixes above course_min_speed_mps = "
                         f"{ini.course_min_speed_mps:g} m/s whose speeds agree; {rejected} window(s) rejected as speed "
                         f"jumps) at t = {tc:.3f} s, sigma {math.degrees(s_course):.3g} deg, carried back through the gyros")
    st.course = {"t_s": tc, "course_deg": math.degrees(course), "sigma_deg": math.degrees(s_course), "source": how,
                 "n_fixes": ini.course_fixes, "rejected_windows": rejected, "min_speed_mps": ini.course_min_speed_mps}
    return dataclasses.replace(lvl, yaw=yaw, sigma_yaw=math.hypot(s_course, s_drift), heading_source="gps_course"), rejected


def _align_kw(rf, head, alt):
    """The sensor figures :func:`alignment.align` takes from the run file's IMU spec."""
    si = rf.imu_spec.si()
    return dict(gyro_bias_sigma_radps=math.hypot(max(si.gyro_bias_sigma_radps), si.gyro_bias_gm_sigma_radps),
                accel_bias_sigma_mps2=math.hypot(max(si.accel_bias_sigma_mps2), si.accel_bias_gm_sigma_mps2),
                height_m=alt, dt=head.dt)


#: a gyrocompass heading this far (or 5 sigma) from the GPS course carried back is an axes-mapping warning
COURSE_CHECK_MIN_DEG = 30.0


def _check_heading_against_course(rf, head, gps, st, w1, res):
    """The axes mapping against the GPS course (issue 27): a gyrocompassed heading is compared with
    the heading the first fast GPS course gives when carried back through the gyros
    (:func:`_course_heading`, on a copy of the start state); beyond COURSE_CHECK_MIN_DEG and 5
    sigma, a note names imu.axes (a mount turned 180 deg about z reads as a heading 180 deg off).
    Returns the difference in deg (None without a usable course)."""
    probe = dataclasses.replace(st, src=dict(st.src))
    try:
        c, _ = _course_heading(rf, head, gps, probe, w1, res, _align_kw(rf, head, st.lla[2]))
    except (alignment.AlignmentError, ValueError):
        return None
    if c is None:
        return None
    d = math.degrees(float(wrap_pi(res.yaw - c.yaw)))
    lim = max(COURSE_CHECK_MIN_DEG, 5.0 * math.degrees(math.hypot(res.sigma_yaw, c.sigma_yaw)))
    if abs(d) > lim:
        import warnings

        warnings.warn(f"{rf.path}: imu.axes = {list(rf.imu.axes)}: the gyrocompass heading {math.degrees(res.yaw):.1f} deg "
                      f"differs by {d:.1f} deg from the GPS course carried back to the start ({math.degrees(c.yaw):.1f} "
                      f"deg; limit {lim:.3g} deg): the [imu] axes mapping is likely turned (body x must point forward), "
                      "or the vehicle started backwards", logs.LogWarning, stacklevel=3)
    return d


def _align_attitude(rf, head, gps, st, w0, w1):
    """Levelling and heading: gyrocompass, else heading_deg, else GPS course. Returns the
    AlignmentResult and why gyrocompassing was not used (None when it was)."""
    ini = rf.initial
    lat, _, alt = st.lla
    kw = _align_kw(rf, head, alt)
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
    res, rejected = _course_heading(rf, head, gps, st, w1, alignment.align(*args, heading=0.0, **kw), kw)
    if res is None:
        raise alignment.AlignmentError(
            f"{refused}; no heading_deg in the run file and no {ini.course_fixes} consecutive GPS fixes faster than "
            f"course_min_speed_mps = {ini.course_min_speed_mps:g} m/s with agreeing speeds ({rejected} window(s) "
            f"rejected as speed jumps) within alignment_search_s = {ini.alignment_search_s:g} s for the GPS course: "
            f"lower {where(rf.path, 'initial')}.course_min_speed_mps or course_fixes, raise alignment_search_s, or give "
            "heading_deg")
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
                "mean_f_b_mps2": list(res.mean_f_b), "mean_w_b_dph": [x / DPH for x in res.mean_w_b],
                "gps_course": st.course}
    if res.heading_source == "gyrocompass" and abs(res.roll) <= math.pi / 2:  # the axes mapping against the course
        st.align["heading_vs_gps_course_deg"] = _check_heading_against_course(rf, head, gps, st, w1, res)
    if abs(res.roll) > math.pi / 2:  # the axes mapping against gravity (issue 27): body z must point down at rest
        import warnings

        warnings.warn(f"{rf.path}: imu.axes = {list(rf.imu.axes)}: the alignment finds the vehicle upside down (roll "
                      f"{math.degrees(res.roll):.1f} deg: the mean specific force {np.round(res.mean_f_b, 2).tolist()} "
                      "m/s^2 points along body +z, down, where at rest it points up); the [imu] axes mapping is likely wrong "
                      '(a z-up sensor needs "-z"; body axes are forward, right, down)', logs.LogWarning, stacklevel=2)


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


def initialize(rf: RunFile, head: Head, gps: pd.DataFrame, truth: Truth | None) -> Init:
    """The initial state and the filter's initial sigmas by the rules of the module docstring."""
    from ..sensors.gps import ned_to_lla_offset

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
    return Init(int(st.j0), nav0, cfg, info, st.align)


def head_need(rf, gps):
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
