"""Truth generator valid over the poles: a great-circle flight on the rotating WGS-84 earth,
formulated in ECEF without any north-referenced quantity, and its exact ideal IMU increments.

Path (closed form, so every derivative is analytic)
  The ellipsoid normal u(t) (unit 'up') moves on a great circle of the unit sphere:
      u = cos(th) u0 + sin(th) t0,   u' = th' tau,   u'' = th'' tau - th'^2 u,
      tau = -sin(th) u0 + cos(th) t0   (u0 the start normal, t0 the start course direction)
  th(t) is the arc angle with th' = V(t) / a: V is the nominal speed (a = WGS-84 semi-major
  axis; the real ground speed differs from V by the ellipsoid's radii of curvature and the
  height, < 0.7 %, and is what the truth table reports). The position is the point at height
  h(t) above the ellipsoid point whose normal is u (Groves Eq. 2.112 written in terms of the
  normal; singularity-free):
      r = N(u_z) D u + h u,   D = diag(1, 1, 1 - e^2),   N = a / sqrt(1 - e^2 u_z^2),
  differentiated twice analytically (dN/du_z = N e^2 u_z / W, d2N/du_z2 = a e^2 (1 + 2 e^2 u_z^2) /
  W^(5/2), W = 1 - e^2 u_z^2). h(t) follows a commanded climb-rate profile.
  Every command (acceleration, climb rate, pitch offset) changes by the quintic smoothstep of
  trajectory.py (C^2), so specific force and rate never step.
Attitude (no wind): forward along the velocity. Level track axes x_L = v_h / |v_h|,
  z_L = -u (down), y_L = z_L x x_L; flight-path angle g = atan2(v.u, |v_h|); body = track axes
  pitched by theta = g + pitch offset, zero roll (wings level on the great circle):
      C_e^b^T = mat_eb = [x_L y_L z_L] Ry(theta)
  Body rate  w_eb^b = Ry(theta)^T w_eL^L + [0, theta', 0]  with  w_eL^L = (y_L'.z_L, z_L'.x_L, x_L'.y_L)
  (rate of a moving orthonormal triad), w_ib^b = w_eb^b + C_e^b [0, 0, Omega].
Specific force (ECEF navigation equation, Groves Eq. 5.35 solved for f; thesis Eq. II.16-II.20):
  f^e = r'' + 2 Omega x r' - g^e,  g^e = -gamma(lat, h) u  (Somigliana normal gravity, earth.gravity,
  the same model as the NED generator and both mechanizations),  f^b = C_e^b f^e.
Ideal increments are the integrals of w_ib^b and f^b over each interval by 3-point Gauss-Legendre
quadrature of these analytic rates (as trajectory.generate). Checked against an independent
inertial-frame formulation (second differences of r^i) in tests/test_greatcircle.py.
Latitude, longitude, NED velocity, Euler angles and the grid heading are computed for output only.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numba import njit

from . import attitude, earth
from .catalog import NAV_FRAME_NAMES
from .trajectory import Truth, _smooth_profile
from .units import DEG

_GL_X, _GL_W = np.polynomial.legendre.leggauss(3)

ROUTE_KINDS = ("cruise", "climb", "descent", "level_off", "accelerate")
_CHUNK = 50_000  # intervals per kernel call (bounds the temporaries to a few tens of MB)


@dataclasses.dataclass(frozen=True)
class RouteStart:
    """Start of a great-circle flight (datasheet units at this edge)."""

    lat_deg: float
    lon_deg: float
    alt_m: float
    course_deg: float  # initial true course of the great circle, clockwise from north
    speed_mps: float  # nominal speed V (arc rate V / a), airborne
    pitch_deg: float = 2.0  # pitch offset from the flight path (angle of attack)

    def validate(self):
        if not -90.0 < self.lat_deg < 90.0:
            raise ValueError(f"lat_deg must be strictly within +-90 (the start course needs a north), got {self.lat_deg}")
        if not -180.0 <= self.lon_deg <= 360.0:
            raise ValueError(f"lon_deg out of range: {self.lon_deg}")
        if not -500.0 <= self.alt_m <= 25000.0:
            raise ValueError(f"alt_m must be within -500..25000, got {self.alt_m}")
        if not 1.0 <= self.speed_mps <= 1000.0:
            raise ValueError(f"speed_mps must be within 1..1000 (airborne: the attitude follows the velocity), "
                             f"got {self.speed_mps}")
        if not abs(self.pitch_deg) < 30.0:
            raise ValueError(f"pitch_deg must be within +-30, got {self.pitch_deg}")


@dataclasses.dataclass(frozen=True)
class RouteSegment:
    """One leg segment: smooth transition (transition_s) to new commands, then hold them."""

    kind: str
    duration_s: float
    accel_mps2: float = 0.0
    climb_rate_mps: float | None = None  # vertical speed, + up; None: keep the previous one
    pitch_offset_deg: float | None = None  # None: keep the previous one
    transition_s: float = 10.0

    def validate(self):
        if self.kind not in ROUTE_KINDS:
            raise ValueError(f"kind {self.kind!r} is not one of {', '.join(ROUTE_KINDS)}")
        if not self.duration_s > 0:
            raise ValueError(f"duration_s must be > 0, got {self.duration_s}")
        if not 0 < self.transition_s <= self.duration_s:
            raise ValueError(f"transition_s must be in (0, duration_s], got {self.transition_s}")
        if self.climb_rate_mps is not None and not abs(self.climb_rate_mps) <= 50.0:
            raise ValueError(f"climb_rate_mps must be within +-50, got {self.climb_rate_mps}")
        if not abs(self.accel_mps2) <= 5.0:
            raise ValueError(f"accel_mps2 must be within +-5, got {self.accel_mps2}")


@dataclasses.dataclass(frozen=True)
class RouteProfiles:
    arc: object  # PPoly th(t), rad
    speed: object  # PPoly V(t), m/s
    height: object  # PPoly h(t), m
    pitch_offset: object  # PPoly, rad
    u0: np.ndarray  # start normal (ECEF unit vector)
    t0: np.ndarray  # start course direction (ECEF unit vector)


def build_route(start: RouteStart, segments: tuple[RouteSegment, ...]) -> RouteProfiles:
    """Closed-form profiles of the flight (module docstring)."""
    accel = _smooth_profile(0.0, segments, 0.0, [s.accel_mps2 for s in segments])
    speed = accel.antiderivative()
    speed.c[-1] += start.speed_mps
    climb, pitch = [], []
    c_prev, p_prev = 0.0, start.pitch_deg * DEG
    for s in segments:
        c_prev = c_prev if s.climb_rate_mps is None else s.climb_rate_mps
        p_prev = p_prev if s.pitch_offset_deg is None else s.pitch_offset_deg * DEG
        climb.append(c_prev)
        pitch.append(p_prev)
    hdot = _smooth_profile(0.0, segments, 0.0, climb)
    height = hdot.antiderivative()
    height.c[-1] += start.alt_m
    pitch_offset = _smooth_profile(0.0, segments, start.pitch_deg * DEG, pitch)
    arc = speed.antiderivative()
    arc.c /= earth.A
    tb = np.linspace(0.0, speed.x[-1], 20001)
    sp = speed(tb)
    if sp.min() < -STOP_SPEED_MPS:
        k = int(np.argmin(sp))
        raise ValueError(f"speed falls below 0 m/s ({sp[k]:.2f} m/s) at t={tb[k]:.1f} s: check accel_mps2 of the segments "
                         f"(a stop is a deceleration to exactly 0, then cruise)")
    slow = sp < 1.0  # a land vehicle's stop: level only (the flight-path angle needs a speed)
    if np.any(slow & (np.abs(hdot(tb)) > 1e-9)):
        k = int(np.flatnonzero(slow & (np.abs(hdot(tb)) > 1e-9))[0])
        raise ValueError(f"speed falls below 1 m/s ({sp[k]:.2f} m/s) at t={tb[k]:.1f} s while climbing: check "
                         f"accel_mps2 and climb_rate_mps of the segments")
    if height(tb).min() < -500.0:
        k = int(np.argmin(height(tb)))
        raise ValueError(f"height falls below -500 m ({height(tb)[k]:.0f} m) at t={tb[k]:.1f} s: "
                         "check climb_rate_mps of the segments")
    lat, lon, crs = start.lat_deg * DEG, start.lon_deg * DEG, start.course_deg * DEG
    c_ne = earth.mat_ne(lat, lon)
    u0 = -c_ne[2]  # up = -down row of C_e^n (thesis Eq. II.3)
    t0 = math.cos(crs) * c_ne[0] + math.sin(crs) * c_ne[1]
    return RouteProfiles(arc, speed, height, pitch_offset, u0, t0)


# Below this speed (m/s) a route is stopped: the speed is taken as exactly zero and the track axis
# from the great circle's tangent (_route_kernel), so that a deceleration to rest that ends a few
# ulp below zero neither reverses the vehicle nor divides by its speed.
STOP_SPEED_MPS = 1e-9


@njit(cache=True, inline="always")
def _stopped_track_axis(u, tau, n1, nn, h):
    """The level track axis of a vehicle at rest: the level part of dr/dth, the direction the
    velocity v = th' dr/dth + h' u has at any speed (_route_kernel's r and v with th' factored out)."""
    x = np.empty(3)
    for i in range(3):
        dsc = 1.0 - earth.E2 if i == 2 else 1.0
        x[i] = n1 * tau[2] * dsc * u[i] + nn * dsc * tau[i] + h * tau[i]
    x = x - (x[0] * u[0] + x[1] * u[1] + x[2] * u[2]) * u
    return x / math.sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2])


@njit(cache=True)
def _route_kernel(th, thd, thdd, h, hd, hdd, po, pod, u0, t0):
    """Per-time r^e, v^e, quat_eb, w_ib^b, f^b (module docstring), scalar maths compiled."""
    m = th.shape[0]
    r_out = np.empty((m, 3))
    v_out = np.empty((m, 3))
    q_out = np.empty((m, 4))
    w_out = np.empty((m, 3))
    f_out = np.empty((m, 3))
    e2 = earth.E2
    om = earth.OMEGA_IE
    for k in range(m):
        ct, st = math.cos(th[k]), math.sin(th[k])
        u = np.empty(3)
        tau = np.empty(3)
        for i in range(3):
            u[i] = ct * u0[i] + st * t0[i]
            tau[i] = -st * u0[i] + ct * t0[i]
        ud = np.empty(3)
        udd = np.empty(3)
        for i in range(3):
            ud[i] = thd[k] * tau[i]
            udd[i] = thdd[k] * tau[i] - thd[k] * thd[k] * u[i]
        uz, udz, uddz = u[2], ud[2], udd[2]
        w = 1.0 - e2 * uz * uz
        nn = earth.A / math.sqrt(w)
        n1 = nn * e2 * uz / w
        n2 = earth.A * e2 * (1.0 + 2.0 * e2 * uz * uz) / (w * w * math.sqrt(w))
        r = np.empty(3)
        v = np.empty(3)
        a = np.empty(3)
        for i in range(3):
            dsc = 1.0 - e2 if i == 2 else 1.0
            du, dud, dudd = dsc * u[i], dsc * ud[i], dsc * udd[i]
            r[i] = nn * du + h[k] * u[i]
            v[i] = n1 * udz * du + nn * dud + hd[k] * u[i] + h[k] * ud[i]
            a[i] = (n2 * udz * udz * du + n1 * uddz * du + 2.0 * n1 * udz * dud + nn * dudd
                    + hdd[k] * u[i] + 2.0 * hd[k] * ud[i] + h[k] * udd[i])
        # level track axes from the velocity
        vu = v[0] * u[0] + v[1] * u[1] + v[2] * u[2]
        vh = np.empty(3)
        for i in range(3):
            vh[i] = v[i] - vu * u[i]
        sh = math.sqrt(vh[0] * vh[0] + vh[1] * vh[1] + vh[2] * vh[2])
        # d(v_h)/dt = a - (a.u + v.u') u - (v.u) u'
        au = a[0] * u[0] + a[1] * u[1] + a[2] * u[2]
        vud = v[0] * ud[0] + v[1] * ud[1] + v[2] * ud[2]
        vhd = np.empty(3)
        for i in range(3):
            vhd[i] = a[i] - (au + vud) * u[i] - vu * ud[i]
        if sh > 0.0:
            x = vh / sh
            xv = x[0] * vhd[0] + x[1] * vhd[1] + x[2] * vhd[2]  # d|v_h|/dt
            xd = (vhd - x * xv) / sh
        else:  # stopped (route_state_at: speed exactly 0)
            x, xv, xd = _stopped_track_axis(u, tau, n1, nn, h[k]), 0.0, np.zeros(3)  # x' = th' dx/dth = 0 at rest
        z = -u
        zd = -ud
        y = np.array([z[1] * x[2] - z[2] * x[1], z[2] * x[0] - z[0] * x[2], z[0] * x[1] - z[1] * x[0]])
        yd = (np.array([zd[1] * x[2] - zd[2] * x[1], zd[2] * x[0] - zd[0] * x[2], zd[0] * x[1] - zd[1] * x[0]])
              + np.array([z[1] * xd[2] - z[2] * xd[1], z[2] * xd[0] - z[0] * xd[2], z[0] * xd[1] - z[1] * xd[0]]))
        wl_x = yd[0] * z[0] + yd[1] * z[1] + yd[2] * z[2]
        wl_y = zd[0] * x[0] + zd[1] * x[1] + zd[2] * x[2]
        wl_z = xd[0] * y[0] + xd[1] * y[1] + xd[2] * y[2]
        # flight-path angle and pitch
        gam = math.atan2(vu, sh)
        gamd = ((au + vud) * sh - vu * xv) / (sh * sh + vu * vu) if sh > 0.0 else 0.0  # level at rest (build_route)
        the = gam + po[k]
        thed = gamd + pod[k]
        cp, sp = math.cos(the), math.sin(the)
        # mat_eb = [x y z] Ry(theta), Ry = [[c, 0, s], [0, 1, 0], [-s, 0, c]]
        meb = np.empty((3, 3))
        for i in range(3):
            meb[i, 0] = cp * x[i] - sp * z[i]
            meb[i, 1] = y[i]
            meb[i, 2] = sp * x[i] + cp * z[i]
        # w_eb^b = Ry^T w_eL^L + [0, theta', 0]; w_ib^b = w_eb^b + C_e^b [0, 0, Omega]
        wbx = cp * wl_x - sp * wl_z + om * meb[2, 0]
        wby = wl_y + thed + om * meb[2, 1]
        wbz = sp * wl_x + cp * wl_z + om * meb[2, 2]
        lat = math.atan2(u[2], math.sqrt(u[0] * u[0] + u[1] * u[1]))
        g = earth.gravity(lat, h[k])
        # f^e = r'' + 2 Omega x v + gamma u  (Groves Eq. 5.35)
        fe0 = a[0] - 2.0 * om * v[1] + g * u[0]
        fe1 = a[1] + 2.0 * om * v[0] + g * u[1]
        fe2 = a[2] + g * u[2]
        for i in range(3):
            f_out[k, i] = meb[0, i] * fe0 + meb[1, i] * fe1 + meb[2, i] * fe2
            r_out[k, i] = r[i]
            v_out[k, i] = v[i]
        w_out[k, 0], w_out[k, 1], w_out[k, 2] = wbx, wby, wbz
        q = attitude.mat_to_quat(meb)
        q_out[k, 0], q_out[k, 1], q_out[k, 2], q_out[k, 3] = q[0], q[1], q[2], q[3]
    return r_out, v_out, q_out, w_out, f_out


def route_state_at(prof: RouteProfiles, t):
    """r^e (m, 3), v^e, quat_eb (m, 4), w_ib^b, f^b at times t (m,)."""
    t = np.asarray(t, float)
    sp = prof.speed(t)
    sp = np.where(sp < STOP_SPEED_MPS, 0.0, sp)  # stopped (build_route refuses a speed below -STOP_SPEED_MPS)
    args = (prof.arc(t), sp / earth.A, prof.speed(t, 1) / earth.A, prof.height(t), prof.height(t, 1),
            prof.height(t, 2), prof.pitch_offset(t), prof.pitch_offset(t, 1))
    args = tuple(np.ascontiguousarray(a, float) for a in args)
    return _route_kernel(*args, np.ascontiguousarray(prof.u0), np.ascontiguousarray(prof.t0))


@dataclasses.dataclass(frozen=True)
class PolarTruth(Truth):
    """trajectory.Truth plus the frame-free ECEF truth and the grid heading."""

    pos_e: np.ndarray  # (n+1, 3) m
    vel_e: np.ndarray  # (n+1, 3) m/s, relative to the earth, ECEF axes
    quat_eb: np.ndarray  # (n+1, 4) body to ECEF
    grid_heading: np.ndarray  # (n+1,) rad, wrapped (northern polar grid, wander.grid_heading)


def _ned_outputs(prof: RouteProfiles, t, v, q_eb):
    """Output-only geodetic quantities from the ECEF truth: latitude and longitude of the normal
    u(t) (exact, no ECEF inversion), NED velocity and attitude through C_e^n (thesis Eq. II.3)."""
    th = prof.arc(t)
    u = np.cos(th)[:, None] * prof.u0 + np.sin(th)[:, None] * prof.t0
    lat = np.arctan2(u[:, 2], np.hypot(u[:, 0], u[:, 1]))
    lon = np.arctan2(u[:, 1], u[:, 0])
    c_ne = earth.mat_ne(lat, lon)
    vel_n = np.einsum("kij,kj->ki", c_ne, v)
    c_eb = attitude.quat_to_mat_batch(np.ascontiguousarray(q_eb))
    quat_nb = _quat_batch(np.einsum("kij,kjl->kil", c_ne, c_eb))
    return lat, lon, vel_n, quat_nb


@njit(cache=True)
def _quat_batch(m):
    out = np.empty((m.shape[0], 4))
    for k in range(m.shape[0]):
        q = attitude.mat_to_quat(m[k])
        out[k, 0], out[k, 1], out[k, 2], out[k, 3] = q[0], q[1], q[2], q[3]
    return out


def generate(start: RouteStart, segments: tuple[RouteSegment, ...], dt: float) -> PolarTruth:
    """Truth at t_k = k dt and exact ideal increments over (t_{k-1}, t_k] (module docstring)."""
    prof = build_route(start, segments)
    total = sum(s.duration_s for s in segments)
    n = int(round(total / dt))
    if abs(n * dt - total) > 1e-9 * max(total, 1.0):
        raise ValueError(f"total duration {total} s is not a whole number of IMU intervals dt={dt} s")
    t = np.arange(n + 1) * dt
    r, v, q_eb, _, _ = route_state_at(prof, t)
    s_nodes = 0.5 * (_GL_X + 1.0)
    w_nodes = 0.5 * _GL_W
    dtheta = np.empty((n, 3))
    dv = np.empty((n, 3))
    for k0 in range(0, n, _CHUNK):
        k1 = min(n, k0 + _CHUNK)
        tn = (t[k0:k1, None] + dt * s_nodes[None, :]).ravel()
        _, _, _, w_ib, f_b = route_state_at(prof, tn)
        dtheta[k0:k1] = (w_ib.reshape(k1 - k0, -1, 3) * w_nodes[None, :, None]).sum(1) * dt
        dv[k0:k1] = (f_b.reshape(k1 - k0, -1, 3) * w_nodes[None, :, None]).sum(1) * dt
    h = prof.height(t)
    lat, lon, vel_n, quat_nb = _ned_outputs(prof, t, v, q_eb)
    rpy = attitude.quat_to_euler_batch(np.ascontiguousarray(quat_nb))
    grid = (rpy[:, 2] - lon + np.pi) % (2 * np.pi) - np.pi
    return PolarTruth(t, lat, lon, h, vel_n, quat_nb, rpy, dtheta, dv, dt, r, v, q_eb, grid)


def truth_table(truth: PolarTruth, step: int = 1):
    """The truth.csv columns (columns.TRUTH_COLUMNS) plus ``grid_heading_deg``, every ``step``-th row."""
    import pandas as pd

    from .columns import TRUTH_COLUMNS

    sl = slice(None, None, step)
    vals = [truth.t[sl], np.degrees(truth.lat[sl]), np.degrees(truth.lon[sl]), truth.alt[sl], *truth.vel_n[sl].T,
            *np.degrees(truth.rpy[sl]).T]
    df = pd.DataFrame(dict(zip(TRUTH_COLUMNS, vals)))
    df["grid_heading_deg"] = np.degrees(truth.grid_heading[sl])
    return df


def wander_state0(truth: PolarTruth, k: int = 0, alpha: float = 0.0):
    """The wander-azimuth navigation state (wander.WNAV layout) of the truth at sample k with
    wander angle alpha (start away from the pole, where C_e^n is defined)."""
    from . import wander

    nav = np.concatenate([[truth.lat[k], truth.lon[k], truth.alt[k]], truth.vel_n[k], truth.quat_nb[k]])
    return wander.from_ned(nav, alpha)


# ---- route scenario files ------------------------------------------------------------------

NAV_FRAMES = NAV_FRAME_NAMES  # the frame registry (catalog.NAV_FRAMES)


@dataclasses.dataclass(frozen=True)
class NavConfig:
    frame: str = "ned"  # the mechanization frame: "ned" (default) or "wander" (wander azimuth)

    def validate(self):
        from .catalog import nav_frame

        nav_frame(self.frame)


def generate_scenario(sc) -> PolarTruth:
    """Truth and ideal increments of a route scenario (scenario.RouteScenario) at its IMU rate."""
    return generate(sc.start, sc.segments, sc.dt)
