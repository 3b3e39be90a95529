"""Attitude updates compared: quaternion, direction cosine matrix and Euler angles.

The thesis (Sec. III.4, conclusion) solves the mechanization with the quaternion and states that
it beats the Euler-angle and DCM solutions "studied before". This module lets a reader measure
that claim on the same gyro increments instead of taking it on trust. Each method propagates the
body attitude against the navigation frame, C_b^n, from the increments dtheta_k (rad, body axes,
interval k) and the navigation-frame rotation zeta_k = w_in^n dt over the interval (zero for
motion against the inertial frame); all return quat_nb (Hamilton, scalar first) at every sample
so that :func:`irsfusion.attitude.attitude_error` compares them with the truth.

METHODS
  "quaternion"   the mechanization's update (strapdown.py step 6): q_k = q(-zeta) q_{k-1} q(phi)
                 with the closed-form rotation-vector quaternion (Titterton & Weston Eq. 11.29-33)
  "dcm"          C_k = exp(-[zeta x]) C_{k-1} exp([phi x]) with the exact Rodrigues matrix
                 A = I + sin(s)/s [phi x] + (1 - cos s)/s^2 [phi x]^2, s = |phi| (Titterton &
                 Weston Sec. 11.2.1); the same rotation as "quaternion", nine numbers instead of four
  "dcm_first"    the truncated update A = I + [phi x] (the classic first-order DCM algorithm), then
                 one orthonormalization C <- C (3 I - C^T C) / 2 per step (Titterton & Weston
                 Sec. 11.2.3; Savage Sec. 7.1.1.3)
  "euler"        roll, pitch, yaw integrated from the Euler-angle rates (ZYX, Titterton & Weston
                 Sec. 3.6.3):  roll' = w_x + (w_y sin r + w_z cos r) tan p,
                 pitch' = w_y cos r - w_z sin r,  yaw' = (w_y sin r + w_z cos r) / cos p,
                 with w = w_nb^b = (phi - C_n^b zeta) / dt held over the step, classical RK4;
                 singular at pitch = +-90 deg
phi is the rotation vector of the interval: dtheta_k plus, with ``coning=True``, the two-sample
coning correction dtheta_{k-1} x dtheta_k / 12 (Savage Eq. 7.1.1.1-11), as in the mechanization.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .jitcache import kernel_array

from .attitude import (euler_to_quat, mat_to_quat, quat_mult, quat_normalize, quat_to_euler, quat_to_mat,
                       rotvec_to_mat_into as _rodrigues, rotvec_to_quat)

METHODS = ("quaternion", "dcm", "dcm_first", "euler")


@njit(cache=True)
def _rotvec(dth, k, coning):
    """phi_k = dth_k + dth_{k-1} x dth_k / 12 (Savage Eq. 7.1.1.1-11) when coning, else dth_k."""
    x, y, z = dth[k, 0], dth[k, 1], dth[k, 2]
    if coning and k > 0:
        a, b, c = dth[k - 1, 0], dth[k - 1, 1], dth[k - 1, 2]
        return x + (b * z - c * y) / 12.0, y + (c * x - a * z) / 12.0, z + (a * y - b * x) / 12.0
    return x, y, z


@njit(cache=True)
def _run_quaternion(q0, dth, zeta, coning):
    n = dth.shape[0]
    out = np.empty((n + 1, 4))
    q = (q0[0], q0[1], q0[2], q0[3])
    out[0] = q0
    for k in range(n):
        px, py, pz = _rotvec(dth, k, coning)
        q = quat_mult(q, rotvec_to_quat(px, py, pz))
        q = quat_normalize(quat_mult(rotvec_to_quat(-zeta[k, 0], -zeta[k, 1], -zeta[k, 2]), q))
        for j in range(4):
            out[k + 1, j] = q[j]
    return out


@njit(cache=True)
def _mm3(a, b, out):
    """out = a b (3 x 3, no temporaries)."""
    for i in range(3):
        for j in range(3):
            out[i, j] = a[i, 0] * b[0, j] + a[i, 1] * b[1, j] + a[i, 2] * b[2, j]


@njit(cache=True)
def _mtm3(a, b, out):
    """out = a^T b."""
    for i in range(3):
        for j in range(3):
            out[i, j] = a[0, i] * b[0, j] + a[1, i] * b[1, j] + a[2, i] * b[2, j]


@njit(cache=True)
def _run_dcm(q0, dth, zeta, coning, first_order):
    n = dth.shape[0]
    out = np.empty((n + 1, 4))
    c = quat_to_mat((q0[0], q0[1], q0[2], q0[3]))
    a = np.empty((3, 3))
    z = np.empty((3, 3))
    t1 = np.empty((3, 3))
    t2 = np.empty((3, 3))
    out[0] = q0
    for k in range(n):
        px, py, pz = _rotvec(dth, k, coning)
        if first_order:  # A = I + [phi x]
            a[0, 0], a[0, 1], a[0, 2] = 1.0, -pz, py
            a[1, 0], a[1, 1], a[1, 2] = pz, 1.0, -px
            a[2, 0], a[2, 1], a[2, 2] = -py, px, 1.0
            z[0, 0], z[0, 1], z[0, 2] = 1.0, zeta[k, 2], -zeta[k, 1]
            z[1, 0], z[1, 1], z[1, 2] = -zeta[k, 2], 1.0, zeta[k, 0]
            z[2, 0], z[2, 1], z[2, 2] = zeta[k, 1], -zeta[k, 0], 1.0
        else:
            _rodrigues(px, py, pz, a)
            _rodrigues(-zeta[k, 0], -zeta[k, 1], -zeta[k, 2], z)
        _mm3(c, a, t1)
        _mm3(z, t1, c)
        if first_order:  # C <- C (3 I - C^T C) / 2 (Titterton & Weston Sec. 11.2.3)
            _mtm3(c, c, t1)
            for i in range(3):
                for j in range(3):
                    t1[i, j] = (1.5 if i == j else 0.0) - 0.5 * t1[i, j]
            _mm3(c, t1, t2)
            c[:, :] = t2
        q = mat_to_quat(c)
        for j in range(4):
            out[k + 1, j] = q[j]
    return out


@njit(cache=True)
def _euler_rates(r, p, y, px, py, pz, zx, zy, zz, h):
    """ZYX Euler-angle rates (Titterton & Weston Sec. 3.6.3) for the body rate over the earth
    frame w_nb^b = (phi - C_n^b(r, p, y) zeta) / h: gyro rate held over the step, the
    navigation-frame rate resolved at the stage's own attitude."""
    sr, cr = math.sin(r), math.cos(r)
    sp, cp = math.sin(p), math.cos(p)
    sy, cy = math.sin(y), math.cos(y)
    # C_n^b(roll, pitch, yaw), thesis Eq. II.4 (the transpose of attitude.euler_to_mat)
    bx = cp * cy * zx + cp * sy * zy - sp * zz
    by = (sr * sp * cy - cr * sy) * zx + (sr * sp * sy + cr * cy) * zy + sr * cp * zz
    bz = (cr * sp * cy + sr * sy) * zx + (cr * sp * sy - sr * cy) * zy + cr * cp * zz
    wx, wy, wz = (px - bx) / h, (py - by) / h, (pz - bz) / h
    u = wy * sr + wz * cr
    return wx + u * math.tan(p), wy * cr - wz * sr, u / cp


@njit(cache=True)
def _run_euler(q0, dth, zeta, dt, coning):
    n = dth.shape[0]
    out = np.empty((n + 1, 4))
    r, p, y = quat_to_euler((q0[0], q0[1], q0[2], q0[3]))
    out[0] = q0
    for k in range(n):
        px, py, pz = _rotvec(dth, k, coning)
        zx, zy, zz = zeta[k, 0], zeta[k, 1], zeta[k, 2]
        h = dt[k]
        # classical RK4 over the step
        k1 = _euler_rates(r, p, y, px, py, pz, zx, zy, zz, h)
        k2 = _euler_rates(r + 0.5 * h * k1[0], p + 0.5 * h * k1[1], y + 0.5 * h * k1[2], px, py, pz, zx, zy, zz, h)
        k3 = _euler_rates(r + 0.5 * h * k2[0], p + 0.5 * h * k2[1], y + 0.5 * h * k2[2], px, py, pz, zx, zy, zz, h)
        k4 = _euler_rates(r + h * k3[0], p + h * k3[1], y + h * k3[2], px, py, pz, zx, zy, zz, h)
        r += h * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]) / 6.0
        p += h * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]) / 6.0
        y += h * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]) / 6.0
        q = euler_to_quat(r, p, y)
        for j in range(4):
            out[k + 1, j] = q[j]
    return out


def propagate_attitude(method: str, quat0, dtheta, dt, zeta=None, coning: bool = True) -> np.ndarray:
    """quat_nb (n+1, 4) from quat0 (4,) and the increments dtheta (n, 3) over intervals dt (n,)
    (scalar or array), with the navigation-frame rotation zeta (n, 3) per interval (None: zero,
    i.e. attitude against an inertial frame). ``method`` one of METHODS (module docstring)."""
    if method not in METHODS:
        raise ValueError(f"method: expected one of {', '.join(METHODS)}, got {method!r}")
    dth = np.ascontiguousarray(dtheta, float)
    if dth.ndim != 2 or dth.shape[1] != 3:
        raise ValueError(f"dtheta: expected shape (n, 3), got {dth.shape}")
    n = dth.shape[0]
    z = np.zeros((n, 3)) if zeta is None else np.ascontiguousarray(zeta, float)
    if z.shape != (n, 3):
        raise ValueError(f"zeta: expected shape ({n}, 3), got {z.shape}")
    # writable (jitcache.kernel_array): a read-only broadcast of dt would compile a second _run_euler
    h = kernel_array(np.broadcast_to(np.asarray(dt, float), (n,)))
    q0 = np.asarray(quat_normalize(tuple(float(x) for x in quat0)), float)
    if method == "quaternion":
        return _run_quaternion(q0, dth, z, coning)
    if method == "dcm":
        return _run_dcm(q0, dth, z, coning, False)
    if method == "dcm_first":
        return _run_dcm(q0, dth, z, coning, True)
    return _run_euler(q0, dth, z, h, coning)


def nav_frame_rotation(lat, alt, vel_n, dt) -> np.ndarray:
    """zeta_k = w_in^n dt over each interval from a trajectory sampled at its ends (trapezoidal
    rule): w_in^n = w_ie^n + w_en^n (Groves Eq. 2.123, 5.44). lat, alt (n+1,), vel_n (n+1, 3),
    dt (n,) -> (n, 3)."""
    from . import earth

    lat = np.asarray(lat, float)
    alt = np.asarray(alt, float)
    v = np.asarray(vel_n, float)
    m, nr = earth.radii(lat)
    w = np.column_stack([earth.OMEGA_IE * np.cos(lat) + v[:, 1] / (nr + alt), -v[:, 0] / (m + alt),
                         -earth.OMEGA_IE * np.sin(lat) - v[:, 1] * np.tan(lat) / (nr + alt)])
    return 0.5 * (w[1:] + w[:-1]) * np.asarray(dt, float).reshape(-1, 1)


# ---- reference motions with analytic truth (tests, benchmarks/attitude_methods.py) -----------


def _increments(rate, t, ngl=5):
    """Exact increments of a smooth body rate: Gauss-Legendre quadrature of rate(t) (m, 3)
    over each interval of t (n+1,), ngl nodes."""
    x, w = np.polynomial.legendre.leggauss(ngl)
    h = np.diff(t)[:, None]
    return sum(wi / 2 * h * rate(t[:-1] + (xi + 1) / 2 * np.diff(t)) for xi, wi in zip(x, w))


def coning_motion(half_angle, omega, duration, dt):
    """Classical coning: quat_nb(t) = [cos(b/2), sin(b/2) cos(W t), sin(b/2) sin(W t), 0]
    (Savage Sec. 7.1.1.1), body rate w = 2 vec(q* dq/dt). Returns t (n+1,), quat_nb (n+1, 4)
    and the exact increments (n, 3). Its exact drift is the coning rate W (1 - cos b) about z;
    an algorithm without coning correction keeps only sin(W dt) / (W dt) of it."""
    s, c = math.sin(half_angle / 2), math.cos(half_angle / 2)
    n = int(round(duration / dt))
    t = np.arange(n + 1) * dt

    def quat(tt):
        return np.stack([np.full_like(tt, c), s * np.cos(omega * tt), s * np.sin(omega * tt), 0 * tt], -1)

    def rate(tt):
        q = quat(tt)
        qd = np.stack([0 * tt, -s * omega * np.sin(omega * tt), s * omega * np.cos(omega * tt), 0 * tt], -1)
        # vec(q* qdot) = w vdot - wdot v - v x vdot (Hamilton product, Titterton & Weston Eq. 3.56)
        v, vd = q[:, 1:], qd[:, 1:]
        return 2 * (q[:, :1] * vd - qd[:, :1] * v - np.cross(v, vd))

    return t, quat(t), _increments(rate, t)


def constant_rate_motion(rate_b, quat0, duration, dt):
    """A constant body rate rate_b (3,) rad/s from quat0: quat_nb(t) = quat0 q(rate_b t). A
    pitch rate from a near-zero roll passes close to the vertical (the Euler singularity)."""
    n = int(round(duration / dt))
    t = np.arange(n + 1) * dt
    q0 = tuple(float(x) for x in quat0)
    w = np.asarray(rate_b, float)
    quat = np.array([quat_mult(q0, rotvec_to_quat(*(w * tk))) for tk in t])
    return t, quat, np.tile(w * dt, (n, 1))
