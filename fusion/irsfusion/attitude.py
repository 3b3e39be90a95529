"""Quaternion, direction-cosine-matrix and Euler-angle conversions.

Conventions (see the package docstring): Hamilton quaternions, scalar first, ``quat_nb`` rotates
body into navigation frame; Euler ZYX (yaw, pitch, roll); ``mat_nb = Rz(yaw) Ry(pitch) Rx(roll)``,
the transpose of the thesis's C_n^b (Eq. II.4).

The scalar kernels (numba-compiled, tuples in and out, no allocation) are the single definition
used by the compiled strapdown loop; the ``*_batch`` helpers apply them along arrays.
Sources: Titterton & Weston, *Strapdown Inertial Navigation Technology*, 2nd ed. (2004),
Sec. 3.6; Groves (2013) Sec. 2.2; Savage, *Strapdown Analytics* (2000) Ch. 3.
"""

import math

import numpy as np
from numba import njit


@njit(cache=True)
def quat_mult(p, q):
    """Hamilton product p * q (Titterton & Weston Eq. 3.56)."""
    return (
        p[0] * q[0] - p[1] * q[1] - p[2] * q[2] - p[3] * q[3],
        p[0] * q[1] + p[1] * q[0] + p[2] * q[3] - p[3] * q[2],
        p[0] * q[2] - p[1] * q[3] + p[2] * q[0] + p[3] * q[1],
        p[0] * q[3] + p[1] * q[2] - p[2] * q[1] + p[3] * q[0],
    )


@njit(cache=True)
def rotvec_to_quat(x, y, z):
    """Quaternion of the rotation vector (x, y, z), closed form (Titterton & Weston Eq. 11.29);
    series for small angles so that it stays exact to round-off near zero."""
    a2 = x * x + y * y + z * z
    if a2 < 1e-8:
        # cos(a/2) and sin(a/2)/a to O(a^6): error < 1e-26
        c = 1.0 - a2 / 8.0 + a2 * a2 / 384.0
        s = 0.5 - a2 / 48.0 + a2 * a2 / 3840.0
    else:
        a = math.sqrt(a2)
        c = math.cos(0.5 * a)
        s = math.sin(0.5 * a) / a
    return (c, s * x, s * y, s * z)


@njit(cache=True)
def quat_to_rotvec(q):
    """Rotation vector of a unit quaternion, the shortest rotation (inverse of rotvec_to_quat;
    Groves Eq. 2.37 inverted: angle 2 atan2(|u|, w) about u/|u|)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    k = 2.0 * math.atan2(s, w) / s if s > 1e-12 else 2.0 / w
    return k * x, k * y, k * z


@njit(cache=True)
def quat_normalize(q):
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


@njit(cache=True)
def quat_rotate(q, x, y, z):
    """Vector q * v * q^-1, i.e. mat(q) @ v, for a unit quaternion (Groves Eq. 2.36)."""
    w, a, b, c = q[0], q[1], q[2], q[3]
    # t = 2 (u x v); v' = v + w t + u x t  (u = vector part)
    tx = 2.0 * (b * z - c * y)
    ty = 2.0 * (c * x - a * z)
    tz = 2.0 * (a * y - b * x)
    return (
        x + w * tx + b * tz - c * ty,
        y + w * ty + c * tx - a * tz,
        z + w * tz + a * ty - b * tx,
    )


@njit(cache=True)
def rotvec_to_mat_into(x, y, z, out):
    """out = exp([v x]) in place for the rotation vector v = (x, y, z), s = |v|: Rodrigues'
    I + sin(s)/s [v x] + (1 - cos s)/s^2 [v x]^2 (Titterton & Weston Sec. 11.2.1), the series
    below s^2 = 1e-8."""
    s2 = x * x + y * y + z * z
    if s2 < 1e-8:
        a = 1.0 - s2 / 6.0 + s2 * s2 / 120.0
        b = 0.5 - s2 / 24.0 + s2 * s2 / 720.0
    else:
        s = math.sqrt(s2)
        a = math.sin(s) / s
        b = (1.0 - math.cos(s)) / s2
    out[0, 0] = 1.0 - b * (y * y + z * z)
    out[1, 1] = 1.0 - b * (x * x + z * z)
    out[2, 2] = 1.0 - b * (x * x + y * y)
    out[0, 1] = -a * z + b * x * y
    out[1, 0] = a * z + b * x * y
    out[0, 2] = a * y + b * x * z
    out[2, 0] = -a * y + b * x * z
    out[1, 2] = -a * x + b * y * z
    out[2, 1] = a * x + b * y * z


@njit(cache=True)
def quat_to_mat(q):
    """Direction cosine matrix of a unit quaternion (Titterton & Weston Eq. 3.63)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    m = np.empty((3, 3))
    m[0, 0] = w * w + x * x - y * y - z * z
    m[0, 1] = 2.0 * (x * y - w * z)
    m[0, 2] = 2.0 * (x * z + w * y)
    m[1, 0] = 2.0 * (x * y + w * z)
    m[1, 1] = w * w - x * x + y * y - z * z
    m[1, 2] = 2.0 * (y * z - w * x)
    m[2, 0] = 2.0 * (x * z - w * y)
    m[2, 1] = 2.0 * (y * z + w * x)
    m[2, 2] = w * w - x * x - y * y + z * z
    return m


@njit(cache=True)
def mat_to_quat(m):
    """Unit quaternion (w >= 0) of a rotation matrix, Shepperd's method (Titterton & Weston
    Sec. 3.6.4.3); numerically robust for every rotation. :func:`mat9_to_quat` of its entries."""
    return mat9_to_quat((m[0, 0], m[0, 1], m[0, 2], m[1, 0], m[1, 1], m[1, 2], m[2, 0], m[2, 1], m[2, 2]))


@njit(cache=True, inline="always")
def mat9_to_quat(c):
    """:func:`mat_to_quat` of the 9 entries c of the matrix, row-major (a tuple: no array to
    allocate in a compiled loop; Shepperd's method, Titterton & Weston Sec. 3.6.4.3)."""
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = c
    tr = m00 + m11 + m22
    if tr >= m00 and tr >= m11 and tr >= m22:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = (0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s)
    elif m00 >= m11 and m00 >= m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        q = ((m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s)
    elif m11 >= m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        q = ((m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
        q = ((m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s)
    if q[0] < 0.0:
        q = (-q[0], -q[1], -q[2], -q[3])
    return q


@njit(cache=True)
def euler_to_quat(roll, pitch, yaw):
    """quat_nb from ZYX Euler angles: q = qz(yaw) * qy(pitch) * qx(roll) (Titterton & Weston
    Eq. 3.65)."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


@njit(cache=True)
def quat_to_euler(q):
    """ZYX Euler angles (roll, pitch, yaw) of quat_nb (Titterton & Weston Eq. 3.66); yaw in
    (-pi, pi]; pitch clipped to [-pi/2, pi/2]."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = 2.0 * (w * y - z * x)
    s = min(1.0, max(-1.0, s))
    pitch = math.asin(s)
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


@njit(cache=True)
def euler_to_mat(roll, pitch, yaw):
    """mat_nb = Rz(yaw) Ry(pitch) Rx(roll); the transpose of thesis Eq. II.4 (C_n^b)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    m = np.empty((3, 3))
    m[0, 0] = cp * cy
    m[0, 1] = -cr * sy + sr * sp * cy
    m[0, 2] = sr * sy + cr * sp * cy
    m[1, 0] = cp * sy
    m[1, 1] = cr * cy + sr * sp * sy
    m[1, 2] = -sr * cy + cr * sp * sy
    m[2, 0] = -sp
    m[2, 1] = sr * cp
    m[2, 2] = cr * cp
    return m


@njit(cache=True)
def mat_to_euler(m):
    """ZYX Euler angles of mat_nb (Titterton & Weston Eq. 3.48)."""
    roll = math.atan2(m[2, 1], m[2, 2])
    pitch = math.asin(min(1.0, max(-1.0, -m[2, 0])))
    yaw = math.atan2(m[1, 0], m[0, 0])
    return roll, pitch, yaw


def skew(v):
    """Cross-product matrix [v x], so that skew(a) @ b == cross(a, b)."""
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


# ---- array helpers: the scalar kernels above applied along the first axis ----------------


@njit(cache=True)
def euler_to_quat_batch(rpy):
    out = np.empty((rpy.shape[0], 4))
    for k in range(rpy.shape[0]):
        q = euler_to_quat(rpy[k, 0], rpy[k, 1], rpy[k, 2])
        for j in range(4):
            out[k, j] = q[j]
    return out


@njit(cache=True)
def quat_to_euler_batch(q):
    out = np.empty((q.shape[0], 3))
    for k in range(q.shape[0]):
        r, p, y = quat_to_euler((q[k, 0], q[k, 1], q[k, 2], q[k, 3]))
        out[k, 0], out[k, 1], out[k, 2] = r, p, y
    return out


@njit(cache=True)
def quat_to_mat_batch(q):
    out = np.empty((q.shape[0], 3, 3))
    for k in range(q.shape[0]):
        m = quat_to_mat((q[k, 0], q[k, 1], q[k, 2], q[k, 3]))
        for i in range(3):  # element loops, not out[k] = m: numba's array assignment costs ~2 s of compile
            for j in range(3):
                out[k, i, j] = m[i, j]
    return out


@njit(cache=True)
def _attitude_error_kernel(qe, qt):
    n = qe.shape[0]
    phi = np.empty((n, 3))
    de = np.empty((n, 3))
    for k in range(n):
        a = (qe[k, 0], qe[k, 1], qe[k, 2], qe[k, 3])
        b = (qt[k, 0], qt[k, 1], qt[k, 2], qt[k, 3])
        # q_d = q_true * conj(q_est) is the rotation mat_nb_true mat_nb_est^T = I + [phi x]
        d = quat_mult(b, (a[0], -a[1], -a[2], -a[3]))
        w, x, y, z = d[0], d[1], d[2], d[3]
        if w < 0.0:
            w, x, y, z = -w, -x, -y, -z
        s = math.sqrt(x * x + y * y + z * z)
        f = 2.0 * math.atan2(s, w) / s if s > 1e-12 else 2.0 / w  # rotation vector of q_d
        phi[k, 0], phi[k, 1], phi[k, 2] = f * x, f * y, f * z
        ea = quat_to_euler(a)
        eb = quat_to_euler(b)
        for i in range(3):
            v = ea[i] - eb[i]
            de[k, i] = (v + math.pi) % (2.0 * math.pi) - math.pi
    return phi, de


def attitude_error(quat_nb_est, quat_nb_true):
    """Attitude error of an estimated attitude against the truth, per sample.

    Returns (phi (n, 3), d_euler (n, 3)): phi is the rotation vector (rad, resolved in n) with
    mat_nb_est = exp(-[phi x]) mat_nb_true ~ (I - [phi x]) mat_nb_true (the package's error
    convention, computed - true; Groves Eq. 5.109 region), and d_euler = euler_est - euler_true
    wrapped to +-pi. Compiled, no (n, 3, 3) temporaries."""
    qe = np.ascontiguousarray(quat_nb_est, dtype=float)
    qt = np.ascontiguousarray(quat_nb_true, dtype=float)
    return _attitude_error_kernel(qe, qt)
