"""Unit and plausibility checks across the logs of a run (``[logs] check_units = true``), run on
every log before the initialization -- not only inside the alignment -- so that a wrong unit is
caught whether the run file gives the attitude or not. Each check refuses only its own signature
(the wrong-unit reading must fit where the labelled one does not); the README lists what each
cannot see and why.

1. Gyro in deg/s (or increments in deg) labelled rad: during a still period the mean gyro rate is
   the earth rate W = 7.292e-5 rad/s plus the gyro bias (Titterton & Weston Sec. 10.2,
   gyrocompassing). Above W + 5 sigma of the spec's bias (turn-on, Gauss-Markov, fixed) and
   ARW/sqrt(T), while the same value read as deg/s fits, the log is in deg/s.
2. Gyro vs the GPS course rate when moving: the rotation about the specific-force direction
   (the apparent vertical) equals the course change times cos(bank) in a coordinated turn
   (Stevens & Lewis Sec. 3.6), i.e. a slope of 0.17..1.1 (bank <= 80 deg) of the integrated gyro
   rotation against the GPS course change; a slope above GYRO_COURSE_SLOPE_MAX (57 x in deg/s)
   means deg/s.
3. Swapped GPS latitude and longitude: (a) the still-period gyro gives sin(lat) = (w . u) / W
   with u the specific-force (up) direction (Groves Sec. 6.1.2, the vertical component W sin(lat)
   of the earth rate); when the GPS latitude misses it and the GPS longitude fits it, the columns
   are swapped. (b) A swap mirrors the track (north <-> east): the course computed from the
   positions then turns against the gyro (negative slope in check 2).
4. GPS altitude in feet: the GPS vertical velocity vd_mps (Doppler, unaffected by the altitude
   column's unit) integrated over climbs and descents against the alt_m change: a slope of 3.28
   means feet. With a baro log the existing GPS-vs-baro comparison (logs.check_altitude_units)
   then tells whether the baro is in feet too. The truth log gets the same test (its alt_m against
   its own vd_mps): a truth in feet would make every vertical error and NEES meaningless.
"""

from __future__ import annotations

import math

import numpy as np

from .earth import OMEGA_IE
from .logs import FT_RATIO_BAND, LogError
from .units import DEG

STILL_WINDOW_S = 1.0  # still test on 1-s windows of the specific force
STILL_F_SD_MPS2 = 0.1  # |f| spread inside a still window (vibration of a parked aircraft, MEMS noise)
STILL_F_BAND_MPS2 = 0.3  # |mean f| within this of 9.8 m/s^2
STILL_GPS_SPEED_MPS = 1.0  # GPS ground speed of a parked vehicle (noise of a Doppler speed: ~0.1 m/s)
STILL_MIN_S = 20.0  # a still period shorter than this is not used (the mean needs averaging)
GYRO_COURSE_SLOPE_MAX = 3.0  # coordinated flight: 0.17..1.1; deg/s labelled rad/s: 10..63
COURSE_MIN_SPEED_MPS = 10.0
COURSE_BASE_S = 10.0  # course samples this far apart (1-Hz GPS noise over a >= 100 m chord: ~2 deg)
COURSE_MIN_TURN_DEG = 20.0  # total course change needed for the slope
CLIMB_MIN_M = 100.0  # total vertical motion needed for the feet test
POS_SPEED_BASE_S = 30.0  # GPS speed from positions (no velocity columns): fixes this far apart


def _gps_speed(gps):
    """(t, ground speed m/s) of the GPS fixes: velocity columns, else position differences."""
    t = gps["t_s"].to_numpy()
    if "vn_mps" in gps:
        return t, np.hypot(gps["vn_mps"].to_numpy(), gps["ve_mps"].to_numpy())
    # position differences over POS_SPEED_BASE_S: over 1 s the noise of SPS fixes (2.9 m per axis) alone makes
    # ~4 m/s and no window would be still (a KF-GINS gnss.txt has no velocity; issue 27); over 30 s it is 0.14 m/s
    la, lo = np.radians(gps["lat_deg"].to_numpy()), np.radians(gps["lon_deg"].to_numpy())
    m = max(1, int(round(POS_SPEED_BASE_S / max(float(np.median(np.diff(t))) if len(t) > 1 else 1.0, 1e-9))))
    m = min(m, max(1, len(t) - 1))
    d = np.hypot((la[m:] - la[:-m]) * 6371000.0, (lo[m:] - lo[:-m]) * 6371000.0 * np.cos(la[:-m]))
    dtt = np.maximum(t[m:] - t[:-m], 1e-9)
    return 0.5 * (t[m:] + t[:-m]), d / dtt


def _still_period(imu, gps=None):
    """(i0, i1) sample range of the longest still period, or None: 1-s windows whose |f| is
    steady near 9.8 m/s^2 and, where GPS fixes cover them, whose GPS ground speed stays below
    STILL_GPS_SPEED_MPS (an accelerating take-off roll changes |f| only to second order)."""
    dt = np.asarray(imu.dt)
    f = np.linalg.norm(imu.dv, axis=1) / dt
    n_win = max(1, int(round(STILL_WINDOW_S / float(imu.nominal_dt))))
    m = len(f) // n_win
    if m < 2:
        return None
    fw = f[: m * n_win].reshape(m, n_win)
    still = (fw.std(1) < STILL_F_SD_MPS2) & (np.abs(fw.mean(1) - 9.8) < STILL_F_BAND_MPS2)
    if gps is not None and len(gps) >= 2:
        tg, sp = _gps_speed(gps)
        tw = np.asarray(imu.t)[: m * n_win].reshape(m, n_win)
        t_lo, t_hi = tw[:, 0] - COURSE_BASE_S, tw[:, -1] + COURSE_BASE_S
        fast = sp > STILL_GPS_SPEED_MPS
        # a window is moving when a fast fix lies within COURSE_BASE_S of it
        cum = np.concatenate([[0], np.cumsum(fast)])
        moving = cum[np.searchsorted(tg, t_hi, "right")] - cum[np.searchsorted(tg, t_lo, "left")] > 0
        still &= ~moving
    best, start = None, None
    for j, s in enumerate(np.append(still, False)):
        if s and start is None:
            start = j
        elif not s and start is not None:
            if best is None or j - start > best[1] - best[0]:
                best = (start, j)
            start = None
    if best is None or (best[1] - best[0]) * n_win * float(imu.nominal_dt) < STILL_MIN_S:
        return None
    return best[0] * n_win, best[1] * n_win


def _bias_sd_radps(spec, T):
    """1-sigma of the mean gyro error per axis over T s: turn-on + GM bias, fixed bias, ARW/sqrt(T)."""
    b = math.hypot(spec.gyro_bias_sigma_dph, spec.gyro_bias_gm_sigma_dph) * DEG / 3600.0
    fixed = max(abs(x) for x in spec.gyro_bias_fixed_dph) * DEG / 3600.0
    arw = spec.gyro_arw_deg_rt_h * DEG / 60.0 / math.sqrt(T)
    return math.sqrt(b * b + fixed * fixed + arw * arw)


def _check_still(imu, gps, spec):
    win = _still_period(imu, gps)
    if win is None:
        return
    i0, i1 = win
    t0, t1 = float(imu.t[i0] - imu.dt[i0]), float(imu.t[i1 - 1])
    T = float(np.sum(imu.dt[i0:i1]))
    w = np.sum(imu.dtheta[i0:i1], 0) / T
    up = np.sum(imu.dv[i0:i1], 0)
    up /= np.linalg.norm(up)
    sd = _bias_sd_radps(spec, T)
    bound = 1.2 * OMEGA_IE + 5.0 * math.sqrt(3.0) * sd  # 5 sigma of the bias, 20 % of W for residual motion
    wn = float(np.linalg.norm(w))
    gyro = "/".join(("dtheta_x_rad", "dtheta_y_rad", "dtheta_z_rad") if imu.kind == "increments"
                    else ("gyro_x_radps", "gyro_y_radps", "gyro_z_radps"))
    if wn > 5.0 * bound and wn * DEG <= bound:
        raise LogError(
            f"{imu.source}: columns {gyro}: over the still period {t0:.1f}..{t1:.1f} s the mean rotation rate is "
            f"{wn:.4g} rad/s, {wn / OMEGA_IE:.3g} x the earth rate {OMEGA_IE:.4g} rad/s, above the {bound:.3g} rad/s that "
            f"the earth rate and the [imu] spec {spec.name!r} bias allow (5 sigma); read as deg/s it is {wn * DEG:.3g} rad/s, "
            f"which fits: the gyro is likely in {'deg/s labelled rad/s' if imu.kind != 'increments' else 'degrees labelled radians'} "
            "(multiply by pi/180); or set [logs] check_units = false")
    # 3a: the vertical earth-rate component W sin(lat) against the GPS latitude
    s_imu = float(w @ up) / OMEGA_IE
    s_sd = 5.0 * sd / OMEGA_IE + 0.02  # 5 sigma of the bias along u, + 0.02 for the levelling / motion residue
    if s_sd >= 0.5:
        return  # the spec's bias hides the earth rate (MEMS): no latitude from the gyro
    g = gps[(gps["t_s"] >= t0) & (gps["t_s"] <= t1)]
    if len(g) == 0:
        return
    lat, lon = float(np.median(g["lat_deg"])), float(np.median(g["lon_deg"]))
    if abs(math.sin(lat * DEG) - s_imu) > s_sd and abs(lon) <= 90.0 and abs(math.sin(lon * DEG) - s_imu) <= s_sd:
        src = gps.attrs.get("source", "GPS log")
        raise LogError(
            f"{src}: columns 'lat_deg'/'lon_deg': over the still period {t0:.1f}..{t1:.1f} s the gyro's vertical earth rate "
            f"W sin(lat) gives sin(lat) = {s_imu:.3f} (+-{s_sd:.2g}), i.e. lat {math.degrees(math.asin(max(-1, min(1, s_imu)))):.1f} "
            f"deg; the GPS says lat {lat:.4f}, lon {lon:.4f} deg and its longitude fits: latitude and longitude are likely "
            "swapped; or set [logs] check_units = false")


def _course_samples(t, chi_or_pos, from_pos):
    """Course samples (t_mid, course rad) at least COURSE_BASE_S apart while moving."""
    if from_pos:
        lat, lon = chi_or_pos
        keep = [0]
        for k in range(1, len(t)):
            if t[k] - t[keep[-1]] >= COURSE_BASE_S:
                keep.append(k)
        keep = np.array(keep)
        tk, la, lo = t[keep], lat[keep] * DEG, lon[keep] * DEG
        dn = np.diff(la) * 6371000.0
        de = np.diff(lo) * 6371000.0 * np.cos(la[:-1])
        dtk = np.diff(tk)
        ok = (np.hypot(dn, de) / dtk > COURSE_MIN_SPEED_MPS) & (dtk < 3 * COURSE_BASE_S)
        return 0.5 * (tk[1:] + tk[:-1])[ok], np.arctan2(de, dn)[ok], dtk[ok]
    vn, ve = chi_or_pos
    keep = [0]
    for k in range(1, len(t)):
        if t[k] - t[keep[-1]] >= COURSE_BASE_S:
            keep.append(k)
    keep = np.array(keep)
    ok = np.hypot(vn[keep], ve[keep]) > COURSE_MIN_SPEED_MPS
    return t[keep][ok], np.arctan2(ve[keep], vn[keep])[ok], None


def _course_slope(imu, tc, chi):
    """Least-squares slope of the gyro rotation about the apparent vertical against the course
    change between consecutive course samples; None when the turns are too small."""
    if len(tc) < 6:
        return None
    f = np.asarray(imu.dv)
    down = -f / np.maximum(np.linalg.norm(f, axis=1), 1e-12)[:, None]
    rot = np.concatenate([[0.0], np.cumsum(np.einsum("ij,ij->i", imu.dtheta, down))])
    T = np.concatenate([[float(imu.t[0] - imu.dt[0])], imu.t])
    inside = (tc >= T[0]) & (tc <= T[-1])
    tc, chi = tc[inside], chi[inside]
    if len(tc) < 6:
        return None
    dchi = (np.diff(chi) + np.pi) % (2 * np.pi) - np.pi
    gap = np.diff(tc) < 3 * COURSE_BASE_S
    dpsi = np.diff(np.interp(tc, T, rot))
    dchi, dpsi = dchi[gap], dpsi[gap]
    if np.degrees(np.abs(dchi).sum()) < COURSE_MIN_TURN_DEG:
        return None
    return float(dpsi @ dchi / (dchi @ dchi)), float(np.degrees(np.abs(dchi).sum()))


def _check_course(imu, gps):
    t = gps["t_s"].to_numpy()
    src = gps.attrs.get("source", "GPS log")
    gyro = "dtheta_*_rad" if imu.kind == "increments" else "gyro_*_radps"
    if "vn_mps" in gps:
        tc, chi, _ = _course_samples(t, (gps["vn_mps"].to_numpy(), gps["ve_mps"].to_numpy()), False)
        r = _course_slope(imu, tc, chi)
        if r is not None and r[0] > GYRO_COURSE_SLOPE_MAX:
            raise LogError(
                f"{imu.source}: columns {gyro}: the gyro rotation about the vertical is {r[0]:.3g} x the GPS course change "
                f"({r[1]:.0f} deg of turns in {src}); coordinated flight gives 0.17..1.1 (cos bank): the gyro is likely in "
                "deg/s labelled rad/s (multiply by pi/180); or set [logs] check_units = false")
    tc, chi, _ = _course_samples(t, (gps["lat_deg"].to_numpy(), gps["lon_deg"].to_numpy()), True)
    r = _course_slope(imu, tc, chi)
    if r is not None and r[0] < -0.15:
        raise LogError(
            f"{src}: columns 'lat_deg'/'lon_deg': the track drawn from the positions turns against the gyro (slope "
            f"{r[0]:.2f} of the gyro rotation against the course change over {r[1]:.0f} deg of turns; a right turn is a "
            "left turn): a mirrored track, i.e. latitude and longitude are likely swapped (or the [imu] axes mapping "
            "mirrors the vertical); or set [logs] check_units = false")


def _check_gps_feet(gps, baro, what="GPS"):
    """Also the truth log (``what`` = "truth"): its alt_m against its own vd_mps (issue 27)."""
    if "vd_mps" not in gps or "alt_m" not in gps:
        return
    t, h, vd = gps["t_s"].to_numpy(), gps["alt_m"].to_numpy(), gps["vd_mps"].to_numpy()
    if len(t) < 10:
        return
    climb = -np.concatenate([[0.0], np.cumsum(0.5 * (vd[1:] + vd[:-1]) * np.diff(t))])  # int -vd dt (Eq. II.8)
    k = np.arange(0, len(t), max(1, int(round(COURSE_BASE_S / max(np.median(np.diff(t)), 1e-9)))))
    dc, dh = np.diff(climb[k]), np.diff(h[k])
    if np.abs(dc).sum() < CLIMB_MIN_M:
        return
    slope = float(dh @ dc / (dc @ dc))
    if FT_RATIO_BAND[0] < slope < FT_RATIO_BAND[1]:
        src = gps.attrs.get("source", f"{what} log")
        also = (f"; the baro log {baro.attrs.get('source', '')} agrees with it, so it is in feet too"
                if baro is not None else "")
        raise LogError(
            f"{src}: column 'alt_m' changes {slope:.3g} x as fast as the {what} vertical velocity vd_mps says (over "
            f"{np.abs(dc).sum():.0f} m of climbs and descents; 1 m = 3.281 ft): the altitude is likely in feet (multiply "
            f"by 0.3048){also}; or set [logs] check_units = false")


ODO_MIN_SPEED_MPS = 2.0  # GPS speeds above this enter the odometer comparison
ODO_KMH_BAND = (3.0, 4.3)  # odometer / GPS speed of a log in km/h: 3.6


def check_odometer(odo, gps) -> str:
    """The odometer's speed against the GPS ground speed sqrt(vn^2 + ve^2) at the odometer times
    (fixes faster than ODO_MIN_SPEED_MPS): the least-squares slope is about 1 for a good log, -1 for
    a sign-flipped one (speed negative forward), 3.6 for km/h. Returns a warning ('' when none),
    issued by the caller as a note (the filter would reject most updates, seen only in the counts)."""
    if odo is None or "vn_mps" not in gps or len(odo) < 10 or len(gps) < 10:
        return ""
    tg = gps["t_s"].to_numpy()
    sg = np.hypot(gps["vn_mps"].to_numpy(), gps["ve_mps"].to_numpy())
    t, v = odo["t_s"].to_numpy(), odo["speed_mps"].to_numpy()
    inside = (t >= tg[0]) & (t <= tg[-1])
    g = np.interp(t[inside], tg, sg)
    v = v[inside]
    fast = g > ODO_MIN_SPEED_MPS
    if fast.sum() < 10:
        return ""
    slope = float(v[fast] @ g[fast] / (g[fast] @ g[fast]))
    src = odo.attrs.get("source", "odometer log")
    if slope < -0.5:
        return (f"{src}: column 'speed_mps' is {slope:.3g} x the GPS ground speed (over {int(fast.sum())} samples above "
                f"{ODO_MIN_SPEED_MPS:g} m/s): the sign looks flipped (forward must be positive); the filter will reject "
                "most odometer updates")
    if ODO_KMH_BAND[0] < slope < ODO_KMH_BAND[1]:
        return (f"{src}: column 'speed_mps' is {slope:.3g} x the GPS ground speed (over {int(fast.sum())} samples above "
                f"{ODO_MIN_SPEED_MPS:g} m/s): it looks like km/h labelled m/s (divide by 3.6); the filter will reject "
                "most odometer updates")
    return ""


def check_logs(imu, gps, baro, imu_spec, truth=None) -> None:
    """Run the checks of the module docstring on an ImuLog (body axes, common time base), the
    GPS, baro and truth frames and the run file's IMU spec; LogError naming the file and columns."""
    if truth is not None and len(truth) >= 10:
        _check_gps_feet(truth, None, "truth")  # the truth's altitude against its own vd_mps (check 4)
    if len(imu) < 10 or len(gps) < 2:
        return
    _check_gps_feet(gps, baro)
    _check_still(imu, gps, imu_spec)
    _check_course(imu, gps)
