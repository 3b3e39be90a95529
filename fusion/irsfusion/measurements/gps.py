"""Loosely coupled GPS position and velocity measurements (Groves 2013 Sec. 14.3.1), with the
lever arm and the optional first-order Gauss-Markov receiver error carried as states.

Position (the rows of :func:`irsfusion.sensors.gps.gps_position_measurement`):
    z = r_ins,antenna(t_fix) - r_gps = dr + [(C l) x] phi - e_gps + v
with the INS moved back to the fix time along v when the fix is older than the IMU sample, and,
with Gauss-Markov states, the fix corrected by their estimate: z = INS - (GPS - e_hat), so that
H[:, GPS] = -I; the estimate decays like the process's mean between fixes,
e_hat(t) = e_hat exp(-dt / tau) (Brown & Hwang 4th ed. Sec. 2.9).
Velocity (:func:`irsfusion.sensors.gps.gps_velocity_measurement`): z = v + C~ (w_eb x l) - v_gps,
w_eb the last corrected gyro rate minus the earth rate (the transport rate neglected,
< 3e-5 rad/s). A fix whose position fails the gate is discarded whole (``after``).

Lever-arm states (``[filter] gps_lever_arm_states``, block LEVER; Groves 2013 Sec. 14.3.1): the
rows are formed with the estimated lever arm l^ = l_cfg + est[LEVER], and the state is the
remaining error dl = l - l^ (true - estimate, like every sensor-error state: fed back by
est += dl). The receiver reports the antenna at r + C l, the INS predicts r~ + C~ l^, so
    position: z = ... + C (l^ - l) = ... - C dl                     H[:, LEVER] = -C_b^n
    velocity: z = ... + C (w_eb x (l^ - l)) = ... - C [w_eb x] dl   H[:, LEVER] = -C_b^n [w_eb x]
(:func:`lever_columns`).

Time-tag lag state (``[filter] gps_time_offset_states``, block TOFF, s; Groves 2013 Sec. 17.3:
a time-synchronization error appears as an error proportional to the rate of change of the
measured quantity): a fix tagged t measures the state at t - tau (tau > 0: the tags are late
against the IMU clock, the sign of ``summary.json`` ``gps_lag``). With the estimate tau^ =
est[TOFF] the INS is moved back by tau^ as well, and the state is dtau = tau - tau^ (true -
estimate, fed back by est += dtau):
    position: z = r_ins(t - tau^) - r(t - tau) = ... + v^n dtau    H[:, TOFF] = v^n
    velocity: z = v_ins(t - tau^) - v(t - tau) = ... + a^n dtau    H[:, TOFF] = a^n,
a^n = C_b^n f^b + g^n the INS's acceleration (Groves Eq. 5.54 with the Coriolis and transport
terms neglected, below 3e-3 m/s^2 at 20 m/s), its specific force C_b^n f^b averaged over the last
:data:`irsfusion.filtercore.LAG_ACCEL_TAU_S` = 0.2 s (a first-order low-pass carried in the
filter's ``acc``, across IMU samples and chunks): the lag moves a velocity fix by
v(t) - v(t - tau) = integral of a^n over the lag (and over the receiver's own velocity
averaging), tau times the mean acceleration there, not the last 10-ms interval's, which a road
vibration of 3-50 Hz dominates (before the first IMU interval: the last increment). Observable
when the velocity changes direction (turns) or magnitude: a constant along-track v tau is otherwise the GPS error's along-track component. The corrected
lag is ``[gps] time_offset_s`` - tau^ (``summary.json`` ``gps_time_offset``).
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from numba import njit

from .. import earth, errors, filtercore, kalman
from ..attitude import quat_to_mat
from ..columns import GPS_SD_COLUMNS, GPS_VEL_SD_COLUMNS
from ..sensors import gps as gps_sensor
from ..levelframe import attitude, lat_h
from ..state import ALT, GPS, LAT, LEVER, LON, NAV_QUAT, NAV_VEL, Q0, TOFF, VD, VE, VN, LayoutIndex, Taus
from . import stacked
from .base import Epoch, Measurement, epoch_rows


def lever_estimate(lever_cfg, est, layout):
    """The lever arm the rows use: the configured one plus the accumulated estimate of the
    LEVER states (the configured one without them)."""
    if layout.LEVER is None:
        return lever_cfg
    return lever_cfg + est[layout.LEVER]


def lever_columns(H, layout, quat_nb, w_eb=None):
    """Write the LEVER columns of a GPS position row block (``w_eb`` None: H[:, LEVER] = -C_b^n)
    or velocity row block (``w_eb`` (3,) rad/s: H[:, LEVER] = -C_b^n [w_eb x]), module docstring;
    nothing without the states."""
    sl = layout.LEVER
    if sl is None:
        return H
    c_nb = quat_to_mat(tuple(quat_nb))
    if w_eb is None:
        H[:, sl] = -c_nb
    else:
        wx = np.array([[0.0, -w_eb[2], w_eb[1]], [w_eb[2], 0.0, -w_eb[0]], [-w_eb[1], w_eb[0], 0.0]])
        H[:, sl] = -c_nb @ wx
    return H


def gm_states(gps_spec, cfg) -> bool:
    """Whether the filter carries the receiver's Gauss-Markov error as states."""
    gm = gps_spec is not None and max(gps_spec.gm_sigma_h_m, gps_spec.gm_sigma_v_m) > 0 and gps_spec.gm_tau_s > 0
    return bool(cfg.gps_error_states and gm)


def fix_white_variance(gps, state_var_ned):
    """(var, bad) for a GPS table: var (m, 3) the white measurement variance of each fix and axis
    from its own sd columns (sd_north_m, sd_east_m, sd_down_m; None when the table has none), and
    bad the (row, axis) of the first fix whose sd is not above the Gauss-Markov sigma the filter
    carries as states (else None). The sd is the fix's whole error, so the coloured part carried
    as states comes off: R = sd^2 - sigma_gm^2 (Brown & Hwang Sec. 4.6, white + coloured
    measurement noise)."""
    if not set(GPS_SD_COLUMNS) <= set(gps.columns):
        return None, None
    var = gps[list(GPS_SD_COLUMNS)].to_numpy() ** 2 - np.asarray(state_var_ned)
    rows = np.flatnonzero(~np.all(var > 0, axis=1))
    if not len(rows):
        return var, None
    j = int(rows[0])
    return var, (j, int(np.flatnonzero(~(var[j] > 0))[0]))


# receiver "no fix" / "unknown accuracy" placeholders written into an accuracy column (NMEA GST
# and receiver-log conventions): taken as no accuracy report at all
SD_PLACEHOLDERS_M = (9999.0, 99.99, 999.9, 99999.0)


def implausible_sd(gps, max_sd_m):
    """Mask of the fixes whose own accuracy report (sd_north_m, sd_east_m, sd_down_m) cannot be
    believed: not finite, zero or negative, above ``max_sd_m`` or a known placeholder
    (:data:`SD_PLACEHOLDERS_M`). PX4 EKF2 and ArduPilot EKF3 treat such a report as no fix
    (EKF2 gps checks ``EKF2_REQ_EPH``/``EKF2_REQ_EPV``; EKF3 ``GPS_REQ_ACC``): the fix is dropped
    rather than fused with a meaningless weight. All False without the columns."""
    if not set(GPS_SD_COLUMNS) <= set(gps.columns):
        return np.zeros(len(gps), bool)
    sd = gps[list(GPS_SD_COLUMNS)].to_numpy(float)
    bad = ~np.isfinite(sd) | (sd <= 0.0) | (sd > max_sd_m)
    for v in SD_PLACEHOLDERS_M:
        bad |= np.isclose(sd, v, rtol=0.0, atol=1e-6)
    return bad.any(axis=1)


class GpsPosition(Measurement):
    name = "gps_pos"
    dim = 3
    nees_epoch = True

    def __init__(self, layout, lever_arm_b, sigma_ne_m, sigma_d_m, gm_tau_s=math.inf, rows=None, lat=None, lon=None,
                 alt=None, back=None, var=None):
        self.layout = layout
        self.lever = np.asarray(lever_arm_b, float)
        self.sigma_ne_m, self.sigma_d_m, self.gm_tau_s = float(sigma_ne_m), float(sigma_d_m), float(gm_tau_s)
        self.blocks = ((GPS,) if layout.GPS is not None else ()) + ((LEVER,) if layout.LEVER is not None else ()) + \
            ((TOFF,) if layout.TOFF is not None else ())
        self.rows = np.zeros(0, np.int64) if rows is None else np.asarray(rows, np.int64)
        self.lat, self.lon, self.alt = lat, lon, alt  # rad, rad, m
        self.back = np.zeros(len(self.rows)) if back is None else back
        self.var = var

    def measure(self, j: int, ep: Epoch):
        nav = ep.nav
        lever = lever_estimate(self.lever, ep.est, self.layout)
        z, H, R = gps_sensor.gps_position_measurement(nav[LAT], nav[LON], nav[ALT], nav[NAV_QUAT], self.lat[j],
                                                      self.lon[j], self.alt[j], lever, self.sigma_ne_m,
                                                      self.sigma_d_m, self.layout.n)
        lever_columns(H, self.layout, nav[NAV_QUAT])
        if self.var is not None:
            R = np.diag(self.var[j])
        if self.back[j] != 0.0:  # the fix is older than the IMU sample: move the INS back along v
            z = z - nav[NAV_VEL] * self.back[j]
        tsl = self.layout.TOFF
        if tsl is not None:  # and by the estimated time-tag lag; H[:, TOFF] = v^n (module docstring)
            z = z - nav[NAV_VEL] * ep.est[tsl][0]
            H[:, tsl.start] = nav[NAV_VEL]
        gsl = self.layout.GPS
        if gsl is not None:
            # the estimate of a Gauss-Markov error decays like its mean: e_hat(t) = e_hat exp(-dt/tau)
            ep.est[gsl] *= math.exp(-(ep.t - ep.t_decay) / self.gm_tau_s)
            ep.t_decay = ep.t
            z = z + ep.est[gsl]  # INS - (GPS - e_hat)
            H[:, gsl] = -np.eye(3)
        return z, H, R


class GpsVelocity(Measurement):
    name = "gps_vel"
    dim = 3
    after = "gps_pos"

    def __init__(self, layout, lever_arm_b, sigma_mps, rows=None, vel=None, var=None):
        self.layout = layout
        self.lever = np.asarray(lever_arm_b, float)
        self.sigma_mps = sigma_mps
        self.rows = np.zeros(0, np.int64) if rows is None else np.asarray(rows, np.int64)
        self.vel = vel  # (m, 3) NED m/s
        self.var = var  # (m, 3) the fixes' own velocity variances (sd_vn/ve/vd_mps), None: the spec

    def measure(self, j: int, ep: Epoch):
        nav = ep.nav
        # body rate over the earth for the lever-arm velocity w_eb x l: the last corrected gyro
        # increment minus the earth rate (transport rate neglected, < 3e-5 rad/s)
        c_bn = quat_to_mat(tuple(nav[NAV_QUAT])).T
        w_eb = ep.prev[:3] / ep.dt_prev - c_bn @ np.array(earth.omega_ie_n(nav[LAT]))
        lever = lever_estimate(self.lever, ep.est, self.layout)
        z, H, R = gps_sensor.gps_velocity_measurement(nav[VN], nav[VE], nav[VD], nav[NAV_QUAT], *self.vel[j], lever,
                                                      w_eb, self.sigma_mps, self.layout.n)
        lever_columns(H, self.layout, nav[NAV_QUAT], w_eb)
        tsl = self.layout.TOFF
        if tsl is not None:  # the estimated time-tag lag: v_ins(t - tau^), H[:, TOFF] = a^n (module docstring)
            a_n = ins_acceleration(nav, ep.prev, ep.dt_prev, ep.acc)
            z = z - a_n * ep.est[tsl][0]
            H[:, tsl.start] = a_n
        if self.var is not None:
            R = np.diag(self.var[j])
        return z, H, R


def ins_acceleration(nav, prev, dt_prev, acc=None):
    """a^n = C_b^n f^b + g^n of the INS (m/s^2, NED), g^n = (0, 0, g) normal gravity (Groves
    Eq. 5.54 without the Coriolis and transport terms; module docstring): C_b^n f^b the specific
    force averaged over the last LAG_ACCEL_TAU_S (acc: the filter's carried accumulator,
    filtercore.ACC_FN) or, without acc or before the first IMU interval, the last corrected
    accelerometer increment over its interval."""
    if acc is not None and len(acc) >= filtercore.ACC_SIZE and acc[filtercore.ACC_FW] > 0.0:
        a = np.array(acc[filtercore.ACC_FN:filtercore.ACC_FN + 3], float) / acc[filtercore.ACC_FW]
    else:
        a = quat_to_mat(tuple(attitude(nav))) @ (np.asarray(prev[3:6], float) / dt_prev)
    a[2] += earth.gravity(*lat_h(nav))  # level frame L of either navigation frame (levelframe)
    return a


# ---- the compiled GPS epoch (NED frame) -----------------------------------------------------
# par: the constants of a chunk's GPS models, one float array (fewer arguments to dispatch)
P_SNE, P_SD, P_TAU, P_LX, P_LY, P_LZ, P_SV, P_THR_P, P_THR_V, P_PSI, P_VEL, P_PVAR, P_VVAR, P_SIZE = range(14)
# the per-fix data: pdat (m, 7) lat, lon (rad), alt (m), back (s), white variance N, E, D (m^2;
# NaN: the spec's sigmas); vdat (m, 6) vn, ve, vd (m/s), variance (m^2/s^2; NaN: the spec's)


@njit(cache=True)
def epoch_workspace(n):
    """The row buffers of :func:`gps_epoch_ws` for n states (allocated once by gps_run, not an
    epoch): z (6,), H (6, n), R (6, 6) of the stacked rows, Hm (6, n) their psi map, the accepted
    rows zc, hc, rc (their first k), keep (6,) and the gate's block constants starts, dims, after,
    thr (2,)."""
    return (np.zeros(6), np.zeros((6, n)), np.zeros((6, 6)), np.empty((6, n)), np.empty(6), np.empty((6, n)),
            np.empty((6, 6)), np.empty(6, np.int64), np.array([0, 3]), np.array([3, 3]), np.array([-1, 0]),
            np.empty(2))


@njit(cache=True)
def gps_epoch_kernel(nav, est, prev, dt_prev, acc, t, t_decay, j, with_vel, gdat, li, P, scratch, ig):
    """:func:`gps_epoch_ws` with its own buffers: (t_decay, k, ig, z, H, R), the k accepted rows
    as arrays of their own (the function the tests and bench.py call from Python)."""
    ws = epoch_workspace(P.shape[0])
    t_decay, k, ig = gps_epoch_ws(nav, est, prev, dt_prev, acc, t, t_decay, j, with_vel, gdat, li, P, scratch, ig, ws)
    return t_decay, k, ig, ws[4][:k].copy(), ws[5][:k].copy(), ws[6][:k, :k].copy()


@njit(cache=True)
def gps_epoch_ws(nav, est, prev, dt_prev, acc, t, t_decay, j, with_vel, gdat, li, P, scratch, ig, ws):
    """The GPS epoch of the NED filter in one compiled call: the rows of :class:`GpsPosition`
    and (``with_vel``) :class:`GpsVelocity` for fix j stacked (the same equations as their
    ``measure``: :func:`irsfusion.sensors.gps.gps_position_measurement` /
    ``gps_velocity_measurement``, Groves 2013 Sec. 14.3.1, the Gauss-Markov estimate decayed,
    Brown & Hwang Sec. 2.9), mapped to the psi model when ``par[P_PSI]`` (T scratch (n, n),
    :func:`irsfusion.errors.fill_T`), then gated block by block (:func:`stacked.gate_blocks`:
    velocity after position). est is updated in place (the decay); the innovation of each gated
    block is recorded as row ig, ig + 1 of g_rec (t, block 0 position / 1 velocity, NIS,
    status, y (3), sd of y (3)). Returns (t_decay, k, ig, z, H, R): the k accepted rows for the
    one filterpy update and the next free row of g_rec. gdat = (pdat, vdat, par) the chunk's GPS
    data (:func:`fast_data`), scratch = (T, status, nis, yb, sb, g_rec) (:class:`GateScratch`),
    ws the row buffers (:func:`epoch_workspace`, zeroed here). Returns (t_decay, k, ig): the k
    accepted rows are the first k of ws[4] (z), ws[5] (H), ws[6] (R)."""
    pdat, vdat, par = gdat
    n = P.shape[0]
    nvel = with_vel
    m = 6 if nvel else 3
    z, H, R = ws[0], ws[1], ws[2]
    for a_ in range(6):
        z[a_] = 0.0
        for i in range(n):
            H[a_, i] = 0.0
        for i in range(6):
            R[a_, i] = 0.0
    lat, lon, alt = nav[LAT], nav[LON], nav[ALT]
    q = (nav[Q0], nav[Q0 + 1], nav[Q0 + 2], nav[Q0 + 3])
    c = quat_to_mat(q)
    lx, ly, lz = par[P_LX], par[P_LY], par[P_LZ]
    l0 = li.LEVER
    if l0 >= 0:  # lever-arm states: the rows use the estimated lever arm (lever_estimate)
        lx, ly, lz = lx + est[l0], ly + est[l0 + 1], lz + est[l0 + 2]
    # position: z = r_ins,antenna - r_gps = dr + [(C l) x] phi (- e_gps) (- C dl) + v
    rm, rn = earth.radii(lat)
    for i in range(3):
        H[i, li.POS + i] = 1.0
    a, b, d = gps_sensor._rotate_and_skew_into(H[0:3], li.ATT, c, lx, ly, lz)
    if l0 >= 0:  # H[:, LEVER] = -C_b^n (lever_columns)
        for i in range(3):
            for k in range(3):
                H[i, l0 + k] = -c[i, k]
    z[0] = (lat - pdat[j, 0]) * (rm + alt) + a
    z[1] = (lon - pdat[j, 1]) * (rn + alt) * math.cos(lat) + b
    z[2] = -(alt - pdat[j, 2]) + d
    back = pdat[j, 3]
    if back != 0.0:  # the fix is older than the IMU sample: move the INS back along v
        z[0] -= nav[VN] * back
        z[1] -= nav[VE] * back
        z[2] -= nav[VD] * back
    t0 = li.TOFF
    if t0 >= 0:  # and by the estimated time-tag lag; H[:, TOFF] = v^n (GpsPosition.measure)
        for i in range(3):
            z[i] -= nav[VN + i] * est[t0]
            H[i, t0] = nav[VN + i]
    if par[P_PVAR] > 0.5:
        R[0, 0], R[1, 1], R[2, 2] = pdat[j, 4], pdat[j, 5], pdat[j, 6]
    else:
        R[0, 0], R[1, 1], R[2, 2] = par[P_SNE] ** 2, par[P_SNE] ** 2, par[P_SD] ** 2
    g0 = li.GPS
    if g0 >= 0:
        # the estimate of a Gauss-Markov error decays like its mean: e_hat(t) = e_hat exp(-dt/tau)
        f = math.exp(-(t - t_decay) / par[P_TAU])
        t_decay = t
        for i in range(3):
            est[g0 + i] *= f
            z[i] += est[g0 + i]  # INS - (GPS - e_hat)
            H[i, g0 + i] = -1.0
    if nvel:
        _velocity_rows(nav, est, prev, dt_prev, acc, c, (lx, ly, lz), j, vdat, par, li, z, H, R)
    k, ig = _gate_rows(nav, P, z, H, R, m, par, li, scratch, t, ig, ws)
    return t_decay, k, ig


@njit(cache=True)
def _velocity_rows(nav, est, prev, dt_prev, acc, c, lever, j, vdat, par, li, z, H, R):
    """The velocity rows 3..5 of :func:`gps_epoch_kernel` (z, H, R filled in place): the
    equations of :class:`GpsVelocity`'s ``measure`` (Groves 2013 Sec. 14.3.1), c = C_b^n, lever
    the lever arm in use (configured + estimated)."""
    lx, ly, lz = lever
    lat, alt = nav[LAT], nav[ALT]
    l0, t0 = li.LEVER, li.TOFF
    # w_eb = last corrected gyro rate - C_bn w_ie^n (transport rate neglected, < 3e-5 rad/s)
    wie_n, wie_d = earth.OMEGA_IE * math.cos(lat), -earth.OMEGA_IE * math.sin(lat)
    wx = prev[0] / dt_prev - (c[0, 0] * wie_n + c[2, 0] * wie_d)
    wy = prev[1] / dt_prev - (c[0, 1] * wie_n + c[2, 1] * wie_d)
    wz = prev[2] / dt_prev - (c[0, 2] * wie_n + c[2, 2] * wie_d)
    cx, cy, cz = wy * lz - wz * ly, wz * lx - wx * lz, wx * ly - wy * lx  # w_eb x l
    for i in range(3):
        H[3 + i, li.VEL + i] = 1.0
    a, b, d = gps_sensor._rotate_and_skew_into(H[3:6], li.ATT, c, cx, cy, cz)
    if l0 >= 0:  # H[:, LEVER] = -C_b^n [w_eb x] (lever_columns)
        for i in range(3):
            H[3 + i, l0] = -(c[i, 1] * wz - c[i, 2] * wy)
            H[3 + i, l0 + 1] = -(-c[i, 0] * wz + c[i, 2] * wx)
            H[3 + i, l0 + 2] = -(c[i, 0] * wy - c[i, 1] * wx)
    z[3] = nav[VN] - vdat[j, 0] + a
    z[4] = nav[VE] - vdat[j, 1] + b
    z[5] = nav[VD] - vdat[j, 2] + d
    if t0 >= 0:  # v_ins(t - tau^), H[:, TOFF] = a^n = C_b^n f^b + g^n (ins_acceleration)
        fw = acc[filtercore.ACC_FW] if acc.shape[0] >= filtercore.ACC_SIZE else 0.0
        fx, fy, fz = prev[3] / dt_prev, prev[4] / dt_prev, prev[5] / dt_prev
        for i in range(3):
            if fw > 0.0:  # f^n averaged over the lag's time scale (Groves Sec. 17.3: the integral of a)
                an = acc[filtercore.ACC_FN + i] / fw
            else:
                an = c[i, 0] * fx + c[i, 1] * fy + c[i, 2] * fz
            if i == 2:
                an += earth.gravity(lat, alt)
            z[3 + i] -= an * est[t0]
            H[3 + i, t0] = an
    if par[P_VVAR] > 0.5:
        R[3, 3], R[4, 4], R[5, 5] = vdat[j, 3], vdat[j, 4], vdat[j, 5]
    else:
        R[3, 3], R[4, 4], R[5, 5] = par[P_SV] ** 2, par[P_SV] ** 2, par[P_SV] ** 2


@njit(cache=True)
def _gate_rows(nav, P, z, H, R, m, par, li, scratch, t, ig, ws):
    """The end of :func:`gps_epoch_ws`: the m rows mapped to psi when ``par[P_PSI]``, gated
    block by block (:func:`stacked.gate_blocks`: velocity after position), each gated block's
    innovation recorded in g_rec; returns (k, ig), the k accepted rows into ws[4:7]."""
    T, status, nis, yb, sb, g_rec = scratch
    n = P.shape[0]
    lat, alt = nav[LAT], nav[ALT]
    if par[P_PSI] > 0.5:  # rows written for phi-convention errors: H_psi = H_phi T
        errors.fill_T(T, lat, alt, nav[VN], nav[VE], nav[VD], li, 1.0)
        Hm = ws[3]
        stacked.apply_psi_map(H, m, T, Hm)
        H = Hm
    zc, hc, rc, keep, starts, dims, after, thr = ws[4], ws[5], ws[6], ws[7], ws[8], ws[9], ws[10], ws[11]
    thr[0], thr[1] = par[P_THR_P], par[P_THR_V]
    k = stacked.gate_blocks(P, z, H, R, m, starts[: m // 3], dims[: m // 3], after[: m // 3], thr[: m // 3], status,
                            nis, yb, sb, keep)
    for b in range(m // 3):
        if status[b] == stacked.SKIPPED:
            continue
        g_rec[ig, 0], g_rec[ig, 1], g_rec[ig, 2], g_rec[ig, 3] = t, b, nis[b], status[b]
        for i in range(3):
            g_rec[ig, 4 + i] = yb[b, i]
            g_rec[ig, 7 + i] = math.sqrt(sb[b, i, i])
        ig += 1
    for a_ in range(k):
        zc[a_] = z[keep[a_]]
        for i in range(n):
            hc[a_, i] = H[keep[a_], i]
        for b_ in range(k):
            rc[a_, b_] = R[keep[a_], keep[b_]]
    return k, ig


# gps_run's arguments come packed in plain tuples (numba's C dispatcher types a plain tuple fast, a
# named tuple in Python), named here for reading: the feedback buffers, the propagation's arrays,
# its constants, the chunk's epochs, the gates' scratch and the gate-health flags
GpsFeedback = namedtuple("GpsFeedback", "xb pb nees_p")
Propagation = namedtuple("Propagation", "nav P est prev dtheta dv dt qc work acc nav_out sd_out est_out")
KernelConfig = namedtuple("KernelConfig", "model cov_steps row0 final lit taut aux_F")
GpsEpochs = namedtuple("GpsEpochs", "t_grid ek ej ewv")
GateScratch = namedtuple("GateScratch", "T status nis yb sb g_rec")
GpsHealth = namedtuple("GpsHealth", "batch strict nrej_seen hdg_k iy hst")


@njit(cache=True)
def gps_run(fb, fb_row, ine, pa, k0, kcfg, baro, jb, rec, epochs, t_decay, span, gdat, scratch, ig, health):
    """The NED filter's GPS epochs i0 .. i1 - 1 of a chunk (sample ek[i], fix ej[i], with its
    velocity fix when ewv[i]) in one compiled call, each epoch: the feedback of the previous
    epoch's update (filtercore.epoch_feedback of xb, pb at row fb_row, when fb_row >= 0), the
    propagation to its sample (filtercore.propagate, with the baro fixes in between), its
    stacked, gated rows (:func:`gps_epoch_kernel`) and their Kalman update
    (:func:`irsfusion.kalman.joseph_update_into`, filterpy's algebra; into xb, pb, zero and a
    copy of P when no row was accepted). The arguments are those calls'.

    An epoch is done here (quiet) when it needs nothing of the gate-health step
    (:mod:`irsfusion.measurements.recovery`): with ``strict`` (the recovery on, no GPS or baro
    rejection streak open) every block accepted and no baro fix rejected since the caller last
    read the verdicts (``baro[8][0] == nrej_seen``); and, with ``hdg_k`` > 0, the heading
    consistency test quiet: hst = (C, V, t0, n, present) its running sums
    (recovery.heading_check: C += x[iy], V += P-[iy, iy] - P+[iy, iy], fired when C^2 > k^2 V),
    advanced here for the quiet epochs. The first epoch that is not quiet -- or every epoch
    when not ``batch`` -- is handed back after its update (xb, pb, the statuses) for the
    caller's Python step; a quiet epoch's feedback is left pending for the next epoch's call
    (or the caller's). The same arithmetic in the same order as the caller's per-epoch path.
    The arguments come in plain tuples named by :class:`GpsFeedback` (fb), :class:`Propagation`
    (pa), :class:`KernelConfig` (kcfg: the layout and the time constants as plain tuples lit =
    tuple(LayoutIndex), taut = tuple(Taus), rebuilt as the named tuples here, and aux_F the
    generic state blocks' dynamics, filtercore.KernelModel.aux_F: (0, 0) without them, so that one
    specialization serves both), :class:`GpsEpochs`,
    (i0, i1) = span, gdat (:func:`fast_data`), :class:`GateScratch`, :class:`GpsHealth`: numba
    types a plain tuple in its C dispatcher, a named tuple in Python (1.2 us less a call, measured).

    Returns (i, handed, ine, jb, t_decay, k, ig): epochs i0 .. i - 1 quiet (the last one's
    feedback pending: xb, pb at row ek[i - 1]); handed: epoch i was updated and is the caller's
    (its feedback not yet applied, k its accepted rows); else i == i1."""
    xb, pb, nees_p = fb
    nav, P, est, prev, dtheta, dv, dt, qc, work, acc, nav_out, sd_out, est_out = pa
    model, cov_steps, row0, final, lit, taut, aux_F = kcfg
    t_grid, ek, ej, ewv = epochs
    i0, i1 = span
    batch, strict, nrej_seen, hdg_k, iy, hst = health
    status = scratch[1]
    li = LayoutIndex(*lit)
    tau = Taus(*taut)
    n = P.shape[0]
    x0 = np.zeros(n)
    jws = kalman.joseph_workspace(n, np.int64(6))  # the update's scratch, once a call (int64: the type
    # joseph_update_into passes, so that one specialization serves both; a literal 6 is Literal[int])
    ews = epoch_workspace(n)  # and the rows'; zc, hc, rc below are its accepted rows (the first kacc)
    zc, hc, rc = ews[4], ews[5], ews[6]
    nrej = baro[8]
    kacc = 0
    imu, flt = filtercore.Increments(dtheta, dv, dt), filtercore.KernelModel(model, li, tau, qc, aux_F)  # the loop's packs
    grid, buf = filtercore.CovGrid(cov_steps, row0, final), filtercore.Buffers(work, acc, nav_out, sd_out, est_out)
    for i in range(i0, i1):
        kk = ek[i]
        if fb_row >= 0:
            ine = filtercore.epoch_feedback(nav, est, xb, pb, P, model, li, fb_row, nav_out, sd_out, est_out,
                                            nees_p, ine)
            fb_row = -1
        jb = filtercore.propagate(filtercore.NED_FRAME, nav, P, est, prev, k0, kk, imu, flt, grid, buf, baro, jb, rec)
        k0 = kk
        t = t_grid[kk]
        wv = ewv[i] != 0
        t_decay, kacc, ig = gps_epoch_ws(nav, est, prev, dt[kk - 1], acc, t, t_decay, ej[i], wv, gdat, li, P, scratch,
                                         ig, ews)
        if kacc > 0:
            kalman.joseph_update_ws(x0, P, zc, rc, hc, kacc, xb, pb, jws)
        else:
            for a in range(n):
                xb[a] = 0.0
                for b in range(n):
                    pb[a, b] = P[a, b]
        quiet = batch
        if quiet and strict:
            quiet = nrej[0] == nrej_seen and status[0] == stacked.ACCEPTED and (not wv or status[1] == stacked.ACCEPTED)
        if quiet and hdg_k > 0.0 and kacc > 0:
            c0, v0, t0, n0 = (hst[0], hst[1], hst[2], hst[3]) if hst[4] > 0.5 else (0.0, 0.0, t, 0.0)
            c = c0 + xb[iy]
            v = v0 + (P[iy, iy] - pb[iy, iy])
            if v > 0.0 and c * c > hdg_k * hdg_k * v:
                quiet = False  # the test fires: the caller's heading_check acts
            else:
                hst[0], hst[1], hst[2], hst[3], hst[4] = c, v, t0, n0 + 1.0, 1.0
        if not quiet:
            return i, True, ine, jb, t_decay, kacc, ig
        fb_row = kk
    return i1, False, ine, jb, t_decay, kacc, ig


def fast_epochs(models, pos, vel):
    """The epochs of a chunk's measurement models (:func:`irsfusion.measurements.base.epoch_groups`)
    with, for :func:`gps_run`, those that are one GPS fix of ``pos`` (with its velocity fix of
    ``vel`` when present), the compiled GPS epoch: (groups, fast, end, k, j, wv), fast[g] whether
    group g is one, end[g] the end of the run of fast groups that holds it, and k, j, wv the
    group's sample, fix and whether it has the velocity fix (arrays over the groups). pos None
    (no compiled GPS epoch in this frame): no group is fast."""
    from .base import epoch_groups

    if pos is not None and len(models) == (2 if vel is not None else 1) and models[0] is pos and \
            (vel is None or models[1] is vel) and (vel is None or np.array_equal(vel.rows, pos.rows)) and \
            np.all(np.diff(pos.rows) > 0):
        # GPS alone, a fix per sample at most: every epoch is (pos j[, vel j]) (epoch_groups' order)
        m = len(pos.rows)
        pair = [(pos, 0), (vel, 0)] if vel is not None else [(pos, 0)]
        groups = _LazyGroups(pos.rows, pair)
        return (groups, np.ones(m, bool), np.full(m, m, np.int64), np.asarray(pos.rows, np.int64),
                np.arange(m, dtype=np.int64), np.full(m, vel is not None))
    groups = epoch_groups(models)
    ng = len(groups)
    fast = np.zeros(ng, bool)
    k, j, wv = np.zeros(ng, np.int64), np.zeros(ng, np.int64), np.zeros(ng, bool)
    if pos is not None:
        for g, (kk, group) in enumerate(groups):
            m0, j0 = group[0]
            if m0 is pos and (len(group) == 1 or (len(group) == 2 and group[1][0] is vel and group[1][1] == j0)):
                fast[g], k[g], j[g], wv[g] = True, kk, j0, len(group) == 2
    end = np.arange(1, ng + 1, dtype=np.int64)
    for g in range(ng - 2, -1, -1):
        if fast[g] and fast[g + 1]:
            end[g] = end[g + 1]
    return groups, fast, end, k, j, wv


class _LazyGroups:
    """The epoch groups of GPS alone, (row, [(pos, j), (vel, j)]), built when one is read (the
    compiled path reads only those it hands back)."""

    def __init__(self, rows, pair):
        self.rows, self.pair = rows, pair

    def __len__(self):
        return len(self.rows)

    def __getitem__(self, g):
        return int(self.rows[g]), [(m, g) for m, _ in self.pair]


def fast_data(pos, vel, psi, gate):
    """(pdat, vdat, par) of a chunk's GPS models for :func:`gps_epoch_kernel`."""
    m = len(pos.rows)
    pdat = np.empty((m, 7))
    if m:
        pdat[:, 0], pdat[:, 1], pdat[:, 2], pdat[:, 3] = pos.lat, pos.lon, pos.alt, pos.back
        pdat[:, 4:7] = pos.var if pos.var is not None else np.nan
    vdat = np.full((m, 6), np.nan)
    if vel is not None and m:
        vdat[:, 0:3] = vel.vel
        if vel.var is not None:
            vdat[:, 3:6] = vel.var
    par = np.zeros(P_SIZE)
    par[P_SNE], par[P_SD], par[P_TAU] = pos.sigma_ne_m, pos.sigma_d_m, pos.gm_tau_s
    par[P_LX:P_LZ + 1] = pos.lever
    par[P_SV] = float(vel.sigma_mps) if vel is not None else 0.0
    par[P_THR_P], par[P_THR_V] = gate(3), gate(3)
    par[P_PSI] = 1.0 if psi else 0.0
    par[P_VEL] = 1.0 if vel is not None else 0.0
    par[P_PVAR] = 1.0 if pos.var is not None else 0.0
    par[P_VVAR] = 1.0 if vel is not None and vel.var is not None else 0.0
    return np.ascontiguousarray(pdat), np.ascontiguousarray(vdat), par


def gps_for_chunk(setup, t, gps, lever_arm_b, use_velocity=True):
    """The GPS position and velocity models with the epochs of a GPS table (t_s, lat_deg,
    lon_deg, alt_m, + vn/ve/vd_mps, + sd_north_m/sd_east_m/sd_down_m: that fix's white noise,
    used instead of the spec's sigmas) on the chunk's sample times t; the velocity model is None
    without velocity columns or when not used. A fix at or before t[0] precedes the chunk."""
    lay = setup.layout
    pos = GpsPosition(lay, lever_arm_b, setup.gps_sigma_ne, setup.gps_sigma_d, setup.noise.gps_tau)
    if gps is None or not len(gps):
        return pos, None
    idx, back, ok = epoch_rows(t, gps["t_s"].to_numpy())
    g = gps[ok]
    later = idx > 0
    idx, back, g = idx[later], back[later], g[later]
    var, bad = fix_white_variance(g, setup.gps_state_var_ned)
    if bad is not None:
        j, i = bad
        raise ValueError(f"GPS fix at t_s = {float(g['t_s'].iloc[j])!r}: its {GPS_SD_COLUMNS[i]} "
                         f"{float(g[GPS_SD_COLUMNS[i]].iloc[j])!r} m is not above the Gauss-Markov sigma "
                         f"{math.sqrt(setup.gps_state_var_ned[i])!r} m the filter carries as a state")
    pos = GpsPosition(lay, lever_arm_b, setup.gps_sigma_ne, setup.gps_sigma_d, setup.noise.gps_tau, idx,
                      np.radians(g["lat_deg"].to_numpy()), np.radians(g["lon_deg"].to_numpy()), g["alt_m"].to_numpy(),
                      back, var)
    vel = None
    if use_velocity and "vn_mps" in g.columns:
        vvar = g[list(GPS_VEL_SD_COLUMNS)].to_numpy() ** 2 if set(GPS_VEL_SD_COLUMNS) <= set(g.columns) else None
        vel = GpsVelocity(lay, lever_arm_b, setup.gps_vel_sigma, idx, g[["vn_mps", "ve_mps", "vd_mps"]].to_numpy(), vvar)
    return pos, vel
