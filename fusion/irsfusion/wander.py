"""The IRS mechanization in the wander-azimuth (polar) frame: navigation over the poles.

Why: the NED frame keeps its x axis on true north, so it must turn about the vertical at the
transport rate  w_en_D = -v_E tan(lat) / (N + h),  which grows without bound near a pole and is
undefined over it (thesis Sec. II.1.5; Titterton & Weston 2nd ed. Sec. 3.7.3; Savage *Strapdown
Analytics* Sec. 4.5; Groves 2013 Sec. 2.1.5 and 5.5). Airline IRSs mechanize in a wander-azimuth
frame instead.

The frame w (variant: "wander azimuth" -- the vertical component of the transport rate w_ew is
held at zero; not the "free azimuth" variant, where w_iw has no vertical component)
--------------------------------------------------------------------------------------------
  w is the local-level frame at the vehicle, z_w down along the ellipsoid normal (as NED), x_w and
  y_w level, rotated from north / east about the vertical by the wander angle alpha.
  Thesis Sec. II.1.5 defines the polar frame p by: origin at the IMU, z normal to the ellipsoid,
  y rotated by alpha counter-clockwise from north (seen from above), and (Eq. II.5)

      alpha_dot = -lambda_dot sin(lambda)                               (thesis Eq. II.5)

  read with lambda_dot the longitude rate and sin(lambda) the sine of the latitude (the thesis
  swaps its latitude / longitude symbols, see earth.lla_to_ecef); i.e. alpha_dot = -lon_dot sin(lat),
  the wander-angle rate of Titterton & Weston Sec. 3.7.3. In this package's NED-like axes the thesis's north-pointing
  y is our x: x_w is true north turned by alpha counter-clockwise (towards west), so
      mat_wn = C_n^w = Rz(alpha) = [[cos a, -sin a, 0], [sin a, cos a, 0], [0, 0, 1]],
      w_nw^w = [0, 0, -alpha_dot]  and  w_ew_D = w_en_D - alpha_dot = -lon_dot sin(lat) - alpha_dot = 0
  -- Eq. II.5 is exactly the condition that w turns about the vertical at zero rate over the earth.
  Headings: yaw of mat_wb (wander heading) = true heading + alpha.

State  WNAV = [C_e^w (9, row-major), h, v^w (3), quat_wb (4)]  (17 floats)
  C_e^w = mat_we projects ECEF onto w: its rows are x_w, y_w, z_w in ECEF. It is singularity-free
  everywhere; latitude, longitude, alpha and the true heading are *outputs only*:
      row z_w = -(cos lat cos lon, cos lat sin lon, sin lat)  -> lat, lon
      column 3 = (cos a cos lat, sin a cos lat, -sin lat)        -> alpha = atan2(C[1,2], C[0,2])
  (Savage Ch. 4, the position matrix C_N^E and its extraction, in our axis naming; T&W Sec. 3.7.3.)

Mechanization (same increments, coning, sculling and attitude update as strapdown.step)
  earth rate        w_ie^w = C_e^w [0, 0, Omega]^T = Omega * column 3 of C_e^w   (no trig)
  transport rate    w_ew^w = [J K_w v_h, 0],  J = [[0, 1], [-1, 0]]  (Savage Ch. 5: rho = F_C (u_Up x v) with
                    F_C = J K_w J^T, since J v_h = u_Up x v)
                    K_w = R(alpha) diag(1/(M+h), 1/(N+h)) R(alpha)^T, the curvature matrix in wander
                    axes, written without latitude functions (Savage Ch. 5 curvature matrix F_C; T&W Sec. 3.8):
                      K_w = I/(N+h) + k c c^T,  c = (C[0,2], C[1,2]) = cos(lat) (cos a, sin a),
                      k = (1/(M+h) - 1/(N+h)) / cos^2 lat = N e^2 / ((1 - e^2 sin^2 lat)(M+h)(N+h)),
                    finite at the pole (sin^2 lat = C[2,2]^2); no tan(lat) anywhere.
  velocity          v^w' = C_b^w f^b + g^w - (2 w_ie^w + w_ew^w) x v^w        (Groves Eq. 5.54 in w)
                    with g^w = [0, 0, gamma(lat, h)], Somigliana normal gravity (earth.gravity)
  position          dC_e^w/dt = -[w_ew^w x] C_e^w  (Savage Ch. 4, C_N^E rate equation transposed; T&W Sec. 3.7.3)
                    C_e^w(k) = exp(-[xi x]) C_e^w(k-1),  xi = w_ew^w(midpoint) dt   (Rodrigues),
                    then one orthonormalization pass against round-off drift
                    h(k) = h(k-1) - v_D(mid) dt
  attitude          q_wb(k) = q(-zeta) q_wb(k-1) q(phi_b),  zeta = (w_ie^w + w_ew^w)(mid) dt
The predictor-corrector midpoint iteration mirrors strapdown.step line by line, so that away from
the poles both give the same solution to round-off (tests/test_wander.py).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numba.extending import register_jitable

from . import earth
from .attitude import quat_mult, quat_normalize, quat_rotate, quat_to_euler, rotvec_to_quat
from .strapdown import _cross, body_increments

WNAV_SIZE = 17
C0, HGT, VX, VY, VZ, QW = 0, 9, 10, 11, 12, 13  # offsets in the WNAV layout
NED_LAT_LIMIT_DEG = 89.0  # beyond this the NED mechanization is refused (check_ned_latitude)


# ---- frame geometry (scalar kernels; c is the 9-tuple of C_e^w, row-major) -------------------


@njit(cache=True, inline="always")
def latitude(c):
    """Geodetic latitude from the down row of C_e^w (well conditioned at the poles)."""
    return math.atan2(-c[8], math.sqrt(c[6] * c[6] + c[7] * c[7]))


@njit(cache=True)
def curvature(c, h):
    """Curvature matrix K_w (kxx, kxy, kyy), 1/m, in wander axes (module docstring;
    Savage Ch. 5 curvature matrix F_C): maps a level displacement to the rotation of the normal."""
    s2 = c[8] * c[8]
    w = 1.0 - earth.E2 * s2
    sw = math.sqrt(w)
    n = earth.A / sw
    m = earth.A * (1.0 - earth.E2) / (w * sw)
    rn = 1.0 / (n + h)
    k = n * earth.E2 / (w * (m + h) * (n + h))
    return rn + k * c[2] * c[2], k * c[2] * c[5], rn + k * c[5] * c[5]


@njit(cache=True)
def transport_rate(c, h, vx, vy):
    """w_ew^w = [J K_w v_h, 0], rad/s (Savage Ch. 5): zero vertical component by definition
    of the wander-azimuth frame (thesis Eq. II.5)."""
    kxx, kxy, kyy = curvature(c, h)
    return kxy * vx + kyy * vy, -(kxx * vx + kxy * vy), 0.0


@njit(cache=True, inline="always")
def earth_rate(c):
    """w_ie^w = C_e^w [0, 0, Omega] (Groves Eq. 2.123 rotated into w)."""
    om = earth.OMEGA_IE
    return om * c[2], om * c[5], om * c[8]


@njit(cache=True)
def rotate_left(c, x, y, z):
    """exp(-[xi x]) C for xi = (x, y, z) (Rodrigues' formula, Titterton & Weston Sec. 11.2.1),
    as a 9-tuple."""
    t2 = x * x + y * y + z * z
    if t2 < 1e-6:
        a = 1.0 - t2 / 6.0 + t2 * t2 / 120.0  # sin(t)/t, error < t^6/5040
        b = 0.5 - t2 / 24.0 + t2 * t2 / 720.0  # (1 - cos t)/t^2
    else:
        t = math.sqrt(t2)
        a = math.sin(t) / t
        b = (1.0 - math.cos(t)) / t2
    # E = I - a [xi x] + b (xi xi^T - t^2 I)
    e00, e11, e22 = 1.0 + b * (x * x - t2), 1.0 + b * (y * y - t2), 1.0 + b * (z * z - t2)
    e01, e10 = a * z + b * x * y, -a * z + b * x * y
    e02, e20 = -a * y + b * x * z, a * y + b * x * z
    e12, e21 = a * x + b * y * z, -a * x + b * y * z
    return (
        e00 * c[0] + e01 * c[3] + e02 * c[6], e00 * c[1] + e01 * c[4] + e02 * c[7], e00 * c[2] + e01 * c[5] + e02 * c[8],
        e10 * c[0] + e11 * c[3] + e12 * c[6], e10 * c[1] + e11 * c[4] + e12 * c[7], e10 * c[2] + e11 * c[5] + e12 * c[8],
        e20 * c[0] + e21 * c[3] + e22 * c[6], e20 * c[1] + e21 * c[4] + e22 * c[7], e20 * c[2] + e21 * c[5] + e22 * c[8],
    )


@njit(cache=True)
def orthonormalize(c):
    """One orthonormalization pass C <- (3 I - C C^T) C / 2 (Titterton & Weston Sec. 11.2.3;
    Savage Sec. 7.1.1.3; the row form of attitude_methods' pass): removes the round-off drift of
    repeated rotations (otherwise ~1e-16 per step, 3e-11 after an hour at 100 Hz)."""
    e00 = 0.5 * (c[0] * c[0] + c[1] * c[1] + c[2] * c[2] - 1.0)
    e11 = 0.5 * (c[3] * c[3] + c[4] * c[4] + c[5] * c[5] - 1.0)
    e22 = 0.5 * (c[6] * c[6] + c[7] * c[7] + c[8] * c[8] - 1.0)
    e01 = 0.5 * (c[0] * c[3] + c[1] * c[4] + c[2] * c[5])
    e02 = 0.5 * (c[0] * c[6] + c[1] * c[7] + c[2] * c[8])
    e12 = 0.5 * (c[3] * c[6] + c[4] * c[7] + c[5] * c[8])
    return (
        c[0] - e00 * c[0] - e01 * c[3] - e02 * c[6], c[1] - e00 * c[1] - e01 * c[4] - e02 * c[7],
        c[2] - e00 * c[2] - e01 * c[5] - e02 * c[8],
        c[3] - e01 * c[0] - e11 * c[3] - e12 * c[6], c[4] - e01 * c[1] - e11 * c[4] - e12 * c[7],
        c[5] - e01 * c[2] - e11 * c[5] - e12 * c[8],
        c[6] - e02 * c[0] - e12 * c[3] - e22 * c[6], c[7] - e02 * c[1] - e12 * c[4] - e22 * c[7],
        c[8] - e02 * c[2] - e12 * c[5] - e22 * c[8],
    )




# ---- the mechanization ---------------------------------------------------------------------


@njit(cache=True)
def step(c, h, vx, vy, vz, q, dth, dvk, dth_prev, dv_prev, dt):
    """One wander-azimuth mechanization step (module docstring); c is the 9-tuple C_e^w, q the
    quat_wb 4-tuple, increments 3-sequences. Returns (c, h, vx, vy, vz, q)."""
    px, py, pz, bx, by, bz = body_increments(dth, dvk, dth_prev, dv_prev)
    fx, fy, fz = quat_rotate(q, bx, by, bz)  # C_b^w(k-1) dv_b
    # predictor (quantities at t_{k-1}) then corrector (at the interval midpoint), as strapdown.step
    cm, h_m, vx_m, vy_m, vz_m = c, h, vx, vy, vz
    vx1, vy1, vz1 = vx, vy, vz
    zx, zy, zz = 0.0, 0.0, 0.0
    for _ in range(2):
        wie_x, wie_y, wie_z = earth_rate(cm)
        wew_x, wew_y, wew_z = transport_rate(cm, h_m, vx_m, vy_m)
        g = earth.gravity(latitude(cm), h_m)
        zx, zy, zz = (wie_x + wew_x) * dt, (wie_y + wew_y) * dt, (wie_z + wew_z) * dt
        tx, ty, tz = _cross(zx, zy, zz, fx, fy, fz)
        ox, oy, oz = 2.0 * wie_x + wew_x, 2.0 * wie_y + wew_y, 2.0 * wie_z + wew_z
        kx, ky, kz = _cross(ox, oy, oz, vx_m, vy_m, vz_m)
        vx1 = vx + fx - 0.5 * tx - kx * dt  # Savage Eq. 7.2.2.2-9, Groves Eq. 5.54
        vy1 = vy + fy - 0.5 * ty - ky * dt
        vz1 = vz + fz - 0.5 * tz + (g - kz) * dt
        vx_m, vy_m, vz_m = 0.5 * (vx + vx1), 0.5 * (vy + vy1), 0.5 * (vz + vz1)
        h_m = h - 0.5 * vz_m * dt
        wx, wy, _wz = transport_rate(c, h_m, vx_m, vy_m)  # curvature at the start, as strapdown
        cm = rotate_left(c, 0.5 * wx * dt, 0.5 * wy * dt, 0.0)
    h1 = h - vz_m * dt
    wx, wy, _wz = transport_rate(cm, h_m, vx_m, vy_m)
    c1 = orthonormalize(rotate_left(c, wx * dt, wy * dt, 0.0))  # dC_e^w/dt = -[w_ew x] C_e^w
    qb = rotvec_to_quat(px, py, pz)
    qn = rotvec_to_quat(-zx, -zy, -zz)
    q1 = quat_normalize(quat_mult(qn, quat_mult(q, qb)))
    return c1, h1, vx1, vy1, vz1, q1


@njit(cache=True)
def run_free_chunk(wnav0, prev, dtheta, dv, dt):
    """Free-inertial wander-azimuth integration, previous interval's increments carried in and
    out as strapdown.run_free_chunk: wnav0 (17,), prev (6,) updated in place, dtheta/dv (n, 3),
    dt (n,). Returns wnav (n+1, 17), wnav[0] = wnav0."""
    n = dtheta.shape[0]
    out = np.empty((n + 1, WNAV_SIZE))
    for i in range(WNAV_SIZE):  # not out[0] = wnav0: numba's array assignment costs ~2 s of compile
        out[0, i] = wnav0[i]
    c = (wnav0[0], wnav0[1], wnav0[2], wnav0[3], wnav0[4], wnav0[5], wnav0[6], wnav0[7], wnav0[8])
    h, vx, vy, vz = wnav0[9], wnav0[10], wnav0[11], wnav0[12]
    q = (wnav0[13], wnav0[14], wnav0[15], wnav0[16])
    pth = (prev[0], prev[1], prev[2])
    pdv = (prev[3], prev[4], prev[5])
    for k in range(n):
        th = (dtheta[k, 0], dtheta[k, 1], dtheta[k, 2])
        vv = (dv[k, 0], dv[k, 1], dv[k, 2])
        c, h, vx, vy, vz, q = step(c, h, vx, vy, vz, q, th, vv, pth, pdv, dt[k])
        pth, pdv = th, vv
        for i in range(9):
            out[k + 1, i] = c[i]
        out[k + 1, 9], out[k + 1, 10], out[k + 1, 11], out[k + 1, 12] = h, vx, vy, vz
        out[k + 1, 13], out[k + 1, 14], out[k + 1, 15], out[k + 1, 16] = q[0], q[1], q[2], q[3]
    prev[0], prev[1], prev[2] = pth[0], pth[1], pth[2]
    prev[3], prev[4], prev[5] = pdv[0], pdv[1], pdv[2]
    return out


@register_jitable  # a thin wrapper, run from Python: only run_free_chunk is compiled
def run_free(wnav0, dtheta, dv, dt):
    """Free-inertial integration from wnav0 (17,); the first interval stands in for its own
    predecessor (as strapdown.run_free). Returns wnav (n+1, 17)."""
    prev = np.zeros(6)
    if dtheta.shape[0] > 0:
        for i in range(3):
            prev[i] = dtheta[0, i]
            prev[3 + i] = dv[0, i]
    return run_free_chunk(wnav0, prev, dtheta, dv, dt)


# ---- conversions (NED <-> wander) and outputs -------------------------------------------------


def from_ned(nav, alpha=0.0):
    """WNAV (17,) from an NED state nav = [lat, lon, h, vN, vE, vD, quat_nb] (10,) and the wander
    angle alpha (rad, thesis Sec. II.1.5 sign): C_e^w = Rz(alpha) C_e^n (thesis Eq. II.3),
    v^w = Rz(alpha) v^n, q_wb = q(Rz(alpha)) q_nb."""
    nav = np.asarray(nav, float)
    ca, sa = math.cos(alpha), math.sin(alpha)
    rz = np.array([[ca, -sa, 0.0], [sa, ca, 0.0], [0.0, 0.0, 1.0]])
    c_we = rz @ earth.mat_ne(nav[0], nav[1])
    q = quat_mult((math.cos(0.5 * alpha), 0.0, 0.0, math.sin(0.5 * alpha)), tuple(nav[6:10]))
    return np.concatenate([c_we.ravel(), [nav[2]], rz @ nav[3:6], q])


@njit(cache=True)
def _to_ned_kernel(w):
    m = w.shape[0]
    nav = np.empty((m, 10))
    extra = np.empty((m, 2))  # alpha, wander heading
    for k in range(m):
        c = (w[k, 0], w[k, 1], w[k, 2], w[k, 3], w[k, 4], w[k, 5], w[k, 6], w[k, 7], w[k, 8])
        alpha = math.atan2(c[5], c[2])
        ca, sa = math.cos(alpha), math.sin(alpha)
        vx, vy = w[k, 10], w[k, 11]
        q = quat_mult((math.cos(0.5 * alpha), 0.0, 0.0, -math.sin(0.5 * alpha)), (w[k, 13], w[k, 14], w[k, 15], w[k, 16]))
        nav[k, 0] = latitude(c)
        nav[k, 1] = math.atan2(-c[7], -c[6])
        nav[k, 2] = w[k, 9]
        nav[k, 3], nav[k, 4], nav[k, 5] = ca * vx + sa * vy, -sa * vx + ca * vy, w[k, 12]
        nav[k, 6], nav[k, 7], nav[k, 8], nav[k, 9] = q[0], q[1], q[2], q[3]
        extra[k, 0] = alpha
        extra[k, 1] = quat_to_euler((w[k, 13], w[k, 14], w[k, 15], w[k, 16]))[2]
    return nav, extra


def to_ned(wnav):
    """NED outputs of WNAV rows (m, 17): (nav (m, 10) [lat, lon, h, vN, vE, vD, quat_nb], alpha (m,),
    wander heading (m,), rad). Longitude, alpha and true heading are undefined exactly at a pole
    (output only; the state itself is regular there)."""
    w = np.ascontiguousarray(np.atleast_2d(wnav), dtype=float)
    nav, extra = _to_ned_kernel(w)
    return nav, extra[:, 0], extra[:, 1]


def ecef_position(wnav):
    """ECEF position (m, 3) of WNAV rows without latitude functions: r = N D u + h u, u = -z_w row,
    N = a / sqrt(1 - e^2 u_z^2), D = diag(1, 1, 1 - e^2) (Groves Eq. 2.112 in terms of the normal)."""
    w = np.atleast_2d(np.asarray(wnav, float))
    u = -w[:, 6:9]
    n = earth.A / np.sqrt(1.0 - earth.E2 * u[:, 2] ** 2)
    r = (n + w[:, 9])[:, None] * u
    r[:, 2] -= n * earth.E2 * u[:, 2]
    return r


def position_error_hv(wnav, pos_e_true):
    """Frame-free position error of WNAV rows against true ECEF positions (m, 3): (horizontal
    (m,), up (m,)) metres, split along the computed ellipsoid normal; valid at the poles, where
    latitude/longitude differences (earth.local_ned_offset) are not."""
    d = ecef_position(wnav) - np.atleast_2d(np.asarray(pos_e_true, float))
    u = -np.atleast_2d(np.asarray(wnav, float))[:, 6:9]
    up = (d * u).sum(1)
    return np.sqrt(np.maximum((d * d).sum(1) - up * up, 0.0)), up


def wrap_deg(x):
    """Angle(s) in degrees wrapped to (-180, 180]."""
    return -((-np.asarray(x, float) + 180.0) % 360.0 - 180.0)


def grid_heading(yaw, lon):
    """Grid heading, rad, on the northern polar grid (grid north parallel to the Greenwich
    meridian): true heading minus east longitude ("longitude west, grid best"); continuous
    through the North Pole, where true heading and longitude both jump by 180 deg."""
    return np.asarray(yaw) - np.asarray(lon)


def solution_table(t, wnav):
    """The navigation-solution columns (columns.TRUTH_COLUMNS) of WNAV rows plus
    ``wander_angle_deg``, ``wander_heading_deg`` (continuous through a pole) and
    ``grid_heading_deg``."""
    import pandas as pd

    from .attitude import quat_to_euler_batch
    from .columns import TRUTH_COLUMNS

    nav, alpha, wyaw = to_ned(wnav)
    rpy = quat_to_euler_batch(np.ascontiguousarray(nav[:, 6:10]))
    vals = [np.asarray(t, float), np.degrees(nav[:, 0]), np.degrees(nav[:, 1]), nav[:, 2], nav[:, 3], nav[:, 4],
            nav[:, 5], *np.degrees(rpy).T]
    df = pd.DataFrame(dict(zip(TRUTH_COLUMNS, vals)))
    df["wander_angle_deg"] = np.degrees(alpha)
    df["wander_heading_deg"] = np.degrees(wyaw)
    df["grid_heading_deg"] = wrap_deg(np.degrees(grid_heading(rpy[:, 2], nav[:, 1])))
    return df


def check_ned_latitude(lat_rad, t_s=None, source="trajectory", limit_deg=NED_LAT_LIMIT_DEG):
    """Refuse an NED mechanization on a path beyond +-limit_deg of latitude: raise ValueError
    naming the most polar latitude of the path, the time it first passes the limit and the option
    that switches frames (a NaN latitude is named as such). The NED transport rate
    v_E tan(lat)/(N+h) and the true heading are singular at the poles (thesis Sec. II.1.5); the
    wander-azimuth frame is not."""
    lat = np.degrees(np.asarray(lat_rad, float)).ravel()
    bad = np.flatnonzero(~(np.abs(lat) <= limit_deg))
    if bad.size == 0:
        return
    k = int(bad[0])
    worst = lat[k] if np.isnan(lat[k]) else lat[bad[np.argmax(np.abs(lat[bad]))]]
    when = "" if t_s is None else f" at t = {float(np.asarray(t_s, float).ravel()[k]):.2f} s"
    raise ValueError(
        f"{source}: the path reaches latitude {worst:.4f} deg, beyond the NED mechanization's limit of "
        f"+-{limit_deg:g} deg from sample {k}{when} (its transport rate v_E tan(lat)/(N+h) and the true heading "
        f'are singular at the pole); set [nav] frame = "wander" to navigate this path in the wander-azimuth frame')
