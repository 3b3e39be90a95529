"""The IRS mechanization in the NED frame (thesis Sec. III.4.5, quaternion form): the process
model of every free-inertial and aided run.

One step takes the navigation state at t_{k-1}, the (already error-corrected) increments of
interval k and of interval k-1, and dt; it returns the state at t_k:
  1. coning-corrected rotation vector (two-sample, Savage *Strapdown Analytics* Eq. 7.1.1.1-11;
     Titterton & Weston Eq. 11.26):        phi_b = dth_k + dth_{k-1} x dth_k / 12
  2. velocity increment in body axes with rotation and two-sample sculling compensation
     (Savage Eq. 7.2.2.2-22; Titterton & Weston Eq. 11.41):
        dv_b = dv_k + dth_k x dv_k / 2 + (dth_{k-1} x dv_k + dv_{k-1} x dth_k) / 12
  3. navigation-frame rotation over the interval zeta = (w_ie^n + w_en^n) dt at the interval
     midpoint (predictor-corrector), Groves Eq. 5.45 / Savage Eq. 7.1.2-6
  4. specific-force velocity change  dv_n = [I - zeta x / 2] C_b^n(k-1) dv_b  (Savage
     Eq. 7.2.2.2-9), then  v_k = v_{k-1} + dv_n + (g^n - (2 w_ie^n + w_en^n) x v_mid) dt
     (Groves Eq. 5.54, thesis Eq. II.20)
  5. position by the trapezoidal rule with radii at the midpoint (Groves Eq. 5.56)
  6. attitude  q_k = q(-zeta) * q_{k-1} * q(phi_b), closed-form rotation-vector quaternions
     (Titterton & Weston Eq. 11.29-11.33), renormalized.
Free-inertial means exactly this with no aiding: the vertical channel is left unstable.

The step is written once with scalar maths (numba-compiled; no heap allocation) and called by
the free-inertial loop here and by the filter loop in :mod:`irsfusion.navigator`.
State layout NAV = [lat, lon, alt, vN, vE, vD, q0, q1, q2, q3] (rad, rad, m, m/s, quat_nb).
"""

import math

import numpy as np
from numba import njit
from numba.extending import register_jitable

from . import earth
from .attitude import quat_mult, quat_normalize, quat_rotate, rotvec_to_quat

NAV_SIZE = 10
LAT, LON, ALT, VN, VE, VD, Q0 = 0, 1, 2, 3, 4, 5, 6


@njit(cache=True, inline="always")
def _cross(ax, ay, az, bx, by, bz):
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


@njit(cache=True, inline="always")
def body_increments(dth, dvk, dth_prev, dv_prev):
    """Coning-corrected rotation vector and sculling-compensated velocity increment, body axes,
    shared by :func:`step` and the wander-azimuth mechanization (wander.step).
    Coning: Savage Eq. 7.1.1.1-11; rotation + sculling: Savage Eq. 7.2.2.2-22."""
    cx, cy, cz = _cross(dth_prev[0], dth_prev[1], dth_prev[2], dth[0], dth[1], dth[2])
    px, py, pz = dth[0] + cx / 12.0, dth[1] + cy / 12.0, dth[2] + cz / 12.0
    rx, ry, rz = _cross(dth[0], dth[1], dth[2], dvk[0], dvk[1], dvk[2])
    s1x, s1y, s1z = _cross(dth_prev[0], dth_prev[1], dth_prev[2], dvk[0], dvk[1], dvk[2])
    s2x, s2y, s2z = _cross(dv_prev[0], dv_prev[1], dv_prev[2], dth[0], dth[1], dth[2])
    bx = dvk[0] + 0.5 * rx + (s1x + s2x) / 12.0
    by = dvk[1] + 0.5 * ry + (s1y + s2y) / 12.0
    bz = dvk[2] + 0.5 * rz + (s1z + s2z) / 12.0
    return px, py, pz, bx, by, bz


@njit(cache=True)
def step(lat, lon, h, vn, ve, vd, q, dth, dvk, dth_prev, dv_prev, dt):
    """One mechanization step; q, dth, dvk, dth_prev, dv_prev are 4-/3-sequences.
    Returns (lat, lon, h, vn, ve, vd, q_new)."""
    # 1-2. coning, rotation and sculling of the body increments (Savage Eq. 7.1.1.1-11, 7.2.2.2-22)
    px, py, pz, bx, by, bz = body_increments(dth, dvk, dth_prev, dv_prev)
    fx, fy, fz = quat_rotate(q, bx, by, bz)  # C_b^n(k-1) dv_b
    m0, n0 = earth.radii(lat)
    # 3-5. predictor (quantities at t_{k-1}) then corrector (at the interval midpoint)
    lat_m, h_m, vn_m, ve_m, vd_m = lat, h, vn, ve, vd
    vn1, ve1, vd1 = vn, ve, vd
    zx, zy, zz = 0.0, 0.0, 0.0
    for _ in range(2):
        wie_n, wie_e, wie_d = earth.omega_ie_n(lat_m)
        wen_n, wen_e, wen_d = earth.omega_en_n(lat_m, h_m, vn_m, ve_m)
        g = earth.gravity(lat_m, h_m)
        zx, zy, zz = (wie_n + wen_n) * dt, (wie_e + wen_e) * dt, (wie_d + wen_d) * dt
        tx, ty, tz = _cross(zx, zy, zz, fx, fy, fz)
        ox, oy, oz = 2.0 * wie_n + wen_n, 2.0 * wie_e + wen_e, 2.0 * wie_d + wen_d
        kx, ky, kz = _cross(ox, oy, oz, vn_m, ve_m, vd_m)
        vn1 = vn + fx - 0.5 * tx - kx * dt
        ve1 = ve + fy - 0.5 * ty - ky * dt
        vd1 = vd + fz - 0.5 * tz + (g - kz) * dt
        vn_m, ve_m, vd_m = 0.5 * (vn + vn1), 0.5 * (ve + ve1), 0.5 * (vd + vd1)
        h_m = h - 0.5 * vd_m * dt
        mm, _nn = earth.radii(lat)
        lat_m = lat + 0.5 * vn_m * dt / (mm + h_m)
    h1 = h - vd_m * dt
    mm, nn = earth.radii(lat_m)
    lat1 = lat + vn_m * dt / (mm + h_m)
    lon1 = lon + ve_m * dt / ((nn + h_m) * math.cos(lat_m))
    # 6. attitude
    qb = rotvec_to_quat(px, py, pz)
    qn = rotvec_to_quat(-zx, -zy, -zz)
    q1 = quat_normalize(quat_mult(qn, quat_mult(q, qb)))
    return lat1, lon1, h1, vn1, ve1, vd1, q1


@njit(cache=True)
def run_free_chunk(nav0, prev, dtheta, dv, dt):
    """Free-inertial integration of IMU increments with the previous interval's increments
    carried in and out: nav0 (10,), prev (6,) = (dtheta, dv) of the interval before this chunk
    (updated in place), dtheta/dv (n, 3), dt (n,). Consecutive calls equal one call on the
    concatenation bit for bit (streamed logs). Returns nav (n+1, 10), nav[0] = nav0."""
    n = dtheta.shape[0]
    out = np.empty((n + 1, NAV_SIZE))
    for i in range(NAV_SIZE):  # not out[0] = nav0: numba's array assignment costs ~2 s of compile
        out[0, i] = nav0[i]
    lat, lon, h, vn, ve, vd = nav0[0], nav0[1], nav0[2], nav0[3], nav0[4], nav0[5]
    q = (nav0[6], nav0[7], nav0[8], nav0[9])
    pth = (prev[0], prev[1], prev[2])
    pdv = (prev[3], prev[4], prev[5])
    for k in range(n):
        th = (dtheta[k, 0], dtheta[k, 1], dtheta[k, 2])
        vv = (dv[k, 0], dv[k, 1], dv[k, 2])
        lat, lon, h, vn, ve, vd, q = step(lat, lon, h, vn, ve, vd, q, th, vv, pth, pdv, dt[k])
        pth, pdv = th, vv
        out[k + 1, 0], out[k + 1, 1], out[k + 1, 2] = lat, lon, h
        out[k + 1, 3], out[k + 1, 4], out[k + 1, 5] = vn, ve, vd
        out[k + 1, 6], out[k + 1, 7], out[k + 1, 8], out[k + 1, 9] = q[0], q[1], q[2], q[3]
    prev[0], prev[1], prev[2] = pth[0], pth[1], pth[2]
    prev[3], prev[4], prev[5] = pdv[0], pdv[1], pdv[2]
    return out


@register_jitable  # a thin wrapper, run from Python: only run_free_chunk is compiled
def run_free(nav0, dtheta, dv, dt):
    """Free-inertial integration of IMU increments. nav0 (10,), dtheta/dv (n, 3), dt (n,).
    Returns nav (n+1, 10) with nav[0] = nav0 and nav[k] the state at t_k. The first interval
    has no predecessor: its own increments stand in (coning/sculling terms zero)."""
    prev = np.zeros(6)
    if dtheta.shape[0] > 0:
        for i in range(3):
            prev[i] = dtheta[0, i]
            prev[3 + i] = dv[0, i]
    return run_free_chunk(nav0, prev, dtheta, dv, dt)
