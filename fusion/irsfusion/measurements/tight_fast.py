"""The compiled epoch of the tightly coupled GNSS filter (issue 29's cost: the sub-filter bank
runs 1 + K (+ K(K-1)/2) tight filters, each an epoch of Python per receiver epoch).

Two kernels replace the per-epoch Python of :mod:`.gnss_tight` and :mod:`.stacked` for an epoch
whose models are all satellites of one tight measurement:

- :func:`transmit_circular`: the satellites' states at their transmit times
  (:func:`irsfusion.gnss.sky.transmit_states`: two light-time passes, Groves 2013 Sec. 8.5.3) for
  the circular-orbit source :class:`irsfusion.gnss.constellation.Constellation` without SISRE
  (the filter's error-free nominal constellation), its Keplerian propagation
  (:func:`irsfusion.gnss.constellation.kepler_circular`, Groves Sec. 8.5.2 with e = 0) and the
  Sagnac range (:func:`irsfusion.gnss.geometry.sagnac_range`, IS-GPS-200 20.3.3.4.3.4) written
  out per satellite, the same operations in the same order.
- :func:`tight_update`: the receiver clock-jump test (:func:`.gnss_tight.clock_jump_reset`: the
  generalized least-squares common shift of the pseudorange innovations and its parity, Teunissen's
  DIA split), the satellites' 2-row blocks gated in order (:func:`.stacked.gate_blocks`: the
  conditional innovations of the sequential filter, Bar-Shalom et al. 2001 Sec. 5.4), and the one
  Joseph-form update of the accepted rows (:func:`irsfusion.kalman.joseph_update_ws`: filterpy's
  algebra, Brown & Hwang 4th ed. Eq. 4.2.18).

filterpy stays the reference: the Python path (``IRSFUSION_TIGHT_UPDATE=python``, or
``TightGnss.compiled = False``) is :func:`.stacked.stacked_epoch` with filterpy's update, and
``tests/test_tight_fast.py`` checks the compiled epoch against it to 1e-12 in both error models and
both frames. Only round-off differs (BLAS against written-out products).
"""

from __future__ import annotations

import math
import os

import numpy as np
from numba import njit

from .. import attitude, earth, kalman
from ..sensors import gps as gps_sensor
from ..gnss.constellation import MU_GPS, OMEGA_IE
from ..gnss.geometry import C_LIGHT, OMEGA_E_GPS
from . import stacked

__all__ = ["ENV", "compiled_default", "transmit_circular", "geometry_kernel", "tight_update", "common_mode_kernel"]

ENV = "IRSFUSION_TIGHT_UPDATE"  # "compiled" (the default) or "python" (filterpy's update, the reference)


def compiled_default() -> bool:
    """Whether a new tight measurement takes the compiled epoch: the environment variable ENV
    ("compiled" or unset: yes; "python": no); any other value is refused, naming the variable."""
    v = os.environ.get(ENV, "compiled").strip().lower()
    if v not in ("compiled", "python"):
        from ..config import ConfigError

        raise ConfigError(f"environment variable {ENV}: 'compiled' or 'python', got {v!r}")
    return v == "compiled"


@njit(cache=True)
def _kepler_into(a, inc, node0, u0, t, pos, vel):
    """kepler_circular (Groves 2013 Sec. 8.5.2, e = 0; constellation's module docstring) of each
    row at its own time t[i], into pos, vel (n, 3)."""
    for i in range(a.shape[0]):
        nm = math.sqrt(MU_GPS / a[i] ** 3)  # mean motion
        u = u0[i] + nm * t[i]
        om = node0[i] - OMEGA_IE * t[i]  # node longitude, Omega_dot = 0
        cu, su, co, so = math.cos(u), math.sin(u), math.cos(om), math.sin(om)
        ci, si = math.cos(inc[i]), math.sin(inc[i])
        pos[i, 0] = a[i] * (cu * co - su * ci * so)
        pos[i, 1] = a[i] * (cu * so + su * ci * co)
        pos[i, 2] = a[i] * (su * si)
        du, dom = nm, -OMEGA_IE  # d/dt with du/dt = n, dO/dt = -omega_ie
        vel[i, 0] = a[i] * (-su * du * co - cu * so * dom - cu * du * ci * so - su * ci * co * dom)
        vel[i, 1] = a[i] * (-su * du * so + cu * co * dom + cu * du * ci * co - su * ci * so * dom)
        vel[i, 2] = a[i] * (cu * du * si)


@njit(cache=True)
def _sagnac_rho(p, rx):
    """rho = |R3(omega_e rho / c) r_s - r_r| by three fixed-point passes (geometry._sagnac_solution,
    Groves 2013 Eq. 8.34-8.36) for one satellite position p (3,)."""
    dx, dy, dz = p[0] - rx[0], p[1] - rx[1], p[2] - rx[2]
    rho = math.sqrt(dx * dx + dy * dy + dz * dz)
    for _ in range(3):
        th = OMEGA_E_GPS * rho / C_LIGHT
        c, s = math.cos(th), math.sin(th)
        dx = c * p[0] + s * p[1] - rx[0]
        dy = c * p[1] - s * p[0] - rx[1]
        dz = p[2] - rx[2]
        rho = math.sqrt(dx * dx + dy * dy + dz * dz)
    return rho


@njit(cache=True)
def transmit_circular(a, inc, node0, u0, t_rx, rx):
    """(pos (n, 3), vel (n, 3)) of circular-orbit satellites (elements a, inc, node0, u0 (n,)) at
    their transmit times for a reception at t_rx (s) at rx (3,) m ECEF: sky.transmit_states'
    light-time solution (a first guess tau = 0.075 s, two passes tau = rho / c, then the states at
    t_rx - tau; module docstring)."""
    n = a.shape[0]
    tau = np.full(n, 0.075)
    t = np.empty(n)
    pos, vel = np.empty((n, 3)), np.empty((n, 3))
    for _ in range(2):
        for i in range(n):
            t[i] = t_rx - tau[i]
        _kepler_into(a, inc, node0, u0, t, pos, vel)
        for i in range(n):
            tau[i] = _sagnac_rho(pos[i], rx) / C_LIGHT
    for i in range(n):
        t[i] = t_rx - tau[i]
    _kepler_into(a, inc, node0, u0, t, pos, vel)
    return pos, vel


@njit(cache=True)
def geometry_kernel(sat, vs, rx, vr):
    """geometry.tight_geometry compiled, per satellite (rows of sat, vs (n, 3) ECEF at transmit
    time; receiver rx, vr (3,)): the Sagnac range rho (three passes, Groves 2013 Eq. 8.34-8.36),
    the line of sight u, the transit-time factor k = 1 - u . (dR3/dtau r_s) / c, the range rate
    u . (R3 v_s - v_r) / k (Groves Eq. 8.44-8.46), d rho / d r = d rho_dot / d v = -u / k and
    d rho_dot / d r = -(I - u u^T)(R3 v_s - v_r) / (rho k); the same operations in the same order.
    Returns (rho, los, rate, j_r, jrr_r, jrr_v)."""
    n = sat.shape[0]
    rho, rate = np.empty(n), np.empty(n)
    los, j_r, jrr_r = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
    for i in range(n):
        x, y, zz = sat[i, 0], sat[i, 1], sat[i, 2]
        dx, dy, dz = x - rx[0], y - rx[1], zz - rx[2]
        r = math.sqrt(dx * dx + dy * dy + dz * dz)
        c, s = 1.0, 0.0
        for _ in range(3):
            th = OMEGA_E_GPS * r / C_LIGHT
            c, s = math.cos(th), math.sin(th)
            dx, dy, dz = (c * x + s * y) - rx[0], (c * y - s * x) - rx[1], zz - rx[2]
            r = math.sqrt(dx * dx + dy * dy + dz * dz)
        u0, u1, u2 = dx / r, dy / r, dz / r
        th = OMEGA_E_GPS * r / C_LIGHT  # _sagnac_factor recomputes the angle from the final rho
        c2, s2 = math.cos(th), math.sin(th)
        k = 1.0 - OMEGA_E_GPS * (u0 * (c2 * y - s2 * x) - u1 * (c2 * x + s2 * y)) / C_LIGHT
        w0 = (c * vs[i, 0] + s * vs[i, 1]) - vr[0]
        w1 = (c * vs[i, 1] - s * vs[i, 0]) - vr[1]
        w2 = vs[i, 2] - vr[2]
        ud = u0 * w0 + u1 * w1 + u2 * w2
        rho[i], rate[i] = r, ud / k
        los[i, 0], los[i, 1], los[i, 2] = u0, u1, u2
        j_r[i, 0], j_r[i, 1], j_r[i, 2] = -u0 / k, -u1 / k, -u2 / k
        rk = r * k
        jrr_r[i, 0] = -(w0 - ud * u0) / rk
        jrr_r[i, 1] = -(w1 - ud * u1) / rk
        jrr_r[i, 2] = -(w2 - ud * u2) / rk
    return rho, los, rate, j_r, jrr_r, j_r.copy()


@njit(cache=True)
def common_mode_kernel(y, Hm, r, P):
    """gnss_tight.common_mode compiled: the GLS common shift m of the K pseudorange innovations y
    with rows Hm (K, n) and noise variances r, S = Hm P Hm^T + diag(r) (Bar-Shalom et al. 2001
    Eq. 5.2.3-9), m = (1^T S^-1 1)^-1 1^T S^-1 y, its variance, and the parity
    q = (y - m)^T S^-1 (y - m) (chi-square K - 1 dof fault-free). Returns (m, var_m, q)."""
    k = y.shape[0]
    S = (Hm @ P) @ Hm.T
    for i in range(k):
        S[i, i] += r[i]
    rhs = np.empty((k, 2))
    for i in range(k):
        rhs[i, 0], rhs[i, 1] = 1.0, y[i]
    w = np.linalg.solve(S, rhs)
    var_m = 1.0 / np.sum(w[:, 0])
    m = var_m * np.sum(w[:, 1])
    e = y - m
    return m, var_m, float(e @ np.linalg.solve(S, e))  # S solved again: as common_mode (its comment)


@njit(cache=True)
def tight_update(P, est, z, Hm, R, thr, jump, ws, x, status, nis, yb, sb):
    """One tight epoch of K satellites after its rows: z (K, 2) innovations (INS-predicted -
    measured), Hm (2K, n) their rows in the filter's error model (satellite i rows 2i, 2i + 1),
    R (K, 2) variances, thr (K,) the blocks' chi-square thresholds; jump = (on, clock-bias column,
    chi2_1 threshold, chi2_(K-1) parity threshold). The clock-jump test first (module docstring; a
    reset changes est, z and P in place as clock_jump_reset does), then the gates and the Joseph
    update of the accepted rows (ws: kalman.joseph_workspace(n, 2K)); P is updated in place, x (n,)
    gets the error estimate, status / nis / yb / sb the blocks' verdicts (stacked.gate_blocks).
    Returns the clock jump m taken (NaN: none)."""
    k, n = z.shape[0], P.shape[0]
    on, ib, thr1, thr_par = jump
    m_jump = math.nan
    if on and k >= 4:
        hm = np.empty((k, n))
        r = np.empty(k)
        y = np.empty(k)
        for i in range(k):
            hm[i] = Hm[2 * i]
            r[i], y[i] = R[i, 0], z[i, 0]
        m, var_m, q = common_mode_kernel(y, hm, r, P)
        if not (m * m / var_m <= thr1 or q > thr_par):
            est[ib] -= m
            for i in range(k):
                z[i, 0] -= m
            P[ib, ib] += m * m
            m_jump = m
    mt = 2 * k
    zs = np.empty(mt)
    Rs = np.zeros((mt, mt))
    for i in range(k):
        zs[2 * i], zs[2 * i + 1] = z[i, 0], z[i, 1]
        Rs[2 * i, 2 * i], Rs[2 * i + 1, 2 * i + 1] = R[i, 0], R[i, 1]
    starts = np.arange(0, mt, 2)
    dims = np.full(k, 2, np.int64)
    after = np.full(k, -1, np.int64)
    keep = np.zeros(mt, np.int64)
    nk = stacked.gate_blocks(P, zs, Hm, Rs, mt, starts, dims, after, thr, status, nis, yb, sb, keep)
    for i in range(n):
        x[i] = 0.0
    if nk:
        zc = np.empty(nk)
        Hc = np.empty((nk, n))
        Rc = np.zeros((nk, nk))
        for a in range(nk):
            zc[a] = zs[keep[a]]
            Hc[a] = Hm[keep[a]]
            Rc[a, a] = Rs[keep[a], keep[a]]
        x0 = np.zeros(n)
        Po = np.empty((n, n))
        kalman.joseph_update_ws(x0, P, zc, Rc, Hc, nk, x, Po, ws)
        P[:, :] = Po  # exactly symmetric (mirrored): kalman.correct's 0.5 (P + P^T) is the same matrix
    return m_jump


def thresholds(gate, k, key):
    """(K,) the blocks' chi-square gate thresholds (stacked.Gate, 2 dof, the models' gate_key)."""
    return np.full(k, gate(2, key))


def blocks_done(group, status, nis, yb, sb):
    """stacked_epoch's [(model, Innovation)] of the gated blocks from the kernel's verdicts."""
    out = []
    for b, (m, _) in enumerate(group):
        out.append((m, kalman.Innovation(yb[b, :2].copy(), sb[b, :2, :2].copy(), float(nis[b]),
                                         bool(status[b] == stacked.ACCEPTED))))
    return out


@njit(cache=True)
def antenna_ned_kernel(nav, lever, w_prev, has_prev, dt_prev, back, n):
    """gnss_tight._antenna_ned compiled (NED navigation state nav, lever arm (3,) m, the last IMU
    increment's angle w_prev (3,) rad over dt_prev s when has_prev): C_n^e (thesis Eq. II.3,
    Groves Eq. 2.150, transposed), the antenna's ECEF position (Groves Eq. 2.112 with the lever
    arm C_n^e (C_b^n l - v^n back)) and velocity C_n^e (v^n + C_b^n (w_eb x l)) (Groves Sec.
    14.3.1), the loose position / velocity rows hp, hv (3, n) (sensors.gps._position_kernel /
    _velocity_kernel at unit sigmas, without the LEVER columns) and the velocity row's position
    term -[v_a x] Theta (errors.fill_T's Theta: the NED frame turned by the position error).
    Returns (c_en, r_ant, v_ant, hp, hv, pos_v, w_eb)."""
    lat, lon, h = nav[0], nav[1], nav[2]
    q = (nav[6], nav[7], nav[8], nav[9])
    c_nb = attitude.quat_to_mat(q)
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    c_ne = np.empty((3, 3))  # C_e^n (earth.mat_ne), used transposed as there (the same BLAS calls)
    c_ne[0, 0], c_ne[0, 1], c_ne[0, 2] = -sl * co, -sl * so, cl
    c_ne[1, 0], c_ne[1, 1], c_ne[1, 2] = -so, co, 0.0
    c_ne[2, 0], c_ne[2, 1], c_ne[2, 2] = -cl * co, -cl * so, -sl
    c_en = c_ne.T
    w_eb = np.zeros(3)
    if has_prev:  # body rate over the earth for the lever-arm velocity (as GpsVelocity)
        wie = earth.omega_ie_n(lat)
        for i in range(3):
            w_eb[i] = w_prev[i] / dt_prev - (c_nb[0, i] * wie[0] + c_nb[1, i] * wie[1] + c_nb[2, i] * wie[2])
    v_n = nav[3:6]
    x, y, z = earth.lla_to_ecef(lat, lon, h)
    a = c_nb @ lever - v_n * back
    w_l = np.array([w_eb[1] * lever[2] - w_eb[2] * lever[1], w_eb[2] * lever[0] - w_eb[0] * lever[2],
                    w_eb[0] * lever[1] - w_eb[1] * lever[0]])  # w_eb x l
    va = v_n + c_nb @ w_l  # the antenna's NED velocity
    r_ant = np.array([x, y, z]) + c_en @ a
    v_ant = c_en @ va
    lx, ly, lz = lever[0], lever[1], lever[2]
    _, hp, _ = gps_sensor._position_kernel(lat, lon, h, q[0], q[1], q[2], q[3], lat, lon, h, lx, ly, lz, 1.0, 1.0, n)
    _, hv, _ = gps_sensor._velocity_kernel((nav[3], nav[4], nav[5]), q, (0.0, 0.0, 0.0), (lx, ly, lz),
                                           (w_eb[0], w_eb[1], w_eb[2]), (1.0, 1.0, 1.0), n)
    rm, rn = earth.radii(lat)
    rm, rn = rm + h, rn + h
    # -[v_a x] Theta, Theta = [[0, 1/rn, 0], [-1/rm, 0, 0], [0, -tan(lat)/rn, 0]] (errors.fill_T)
    th = np.zeros((3, 3))
    th[0, 1], th[1, 0], th[2, 1] = 1.0 / rn, -1.0 / rm, -math.tan(lat) / rn
    vx = np.zeros((3, 3))
    vx[0, 1], vx[0, 2], vx[1, 0], vx[1, 2], vx[2, 0], vx[2, 1] = -va[2], va[1], va[2], -va[0], -va[1], va[0]
    return c_en, r_ant, v_ant, hp, hv, -vx @ th, w_eb
