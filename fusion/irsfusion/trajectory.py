"""Reference (truth) trajectory: the thesis's Newton-law model (Eq. II.6-II.8) on the rotating
WGS-84 earth, and the exact ideal IMU increments it implies.

A flight is a sequence of segments, each commanding smooth profiles of
  a(t)      longitudinal acceleration along the flight path, m/s^2
  gamma(t)  flight-path angle, rad (positive climbing)
  psidot(t) turn (heading) rate, rad/s
  alpha(t)  pitch offset from the flight path (angle of attack / ground attitude), rad
Every change of command is a quintic smoothstep (C^2) over the segment's ``transition_s``, so
acceleration, turn rate and attitude rate are continuous. Speed V = V0 + int a dt and heading
psi = psi0 + int psidot dt are exact polynomial antiderivatives (scipy PPoly).

Kinematics (no wind, no sideslip):
  v^n = V [cos g cos psi, cos g sin psi, -sin g]                       (Eq. II.7)
  attitude: yaw = psi, pitch = theta = gamma + alpha, roll = coordinated-turn bank
            tan(roll) = V psidot cos(gamma) / (g cos(theta))   (zero lateral specific force of a
            body pitched by theta in a turn; Stevens & Lewis, *Aircraft Control and Simulation*,
            2nd ed., Sec. 3.6 level-turn relation, with g the normal gravity at the start point)
  position: lat' = vN/(M+h), lon' = vE/((N+h) cos lat), h' = -vD   (Groves Eq. 2.111; Eq. II.8)
Sensor truth (Groves Eq. 5.54 rearranged; thesis Eq. II.15-II.20):
  f^n = dv^n/dt - g^n + (2 w_ie^n + w_en^n) x v^n ,   f^b = C_n^b f^n
  w_ib^b = w_nb^b + C_n^b (w_ie^n + w_en^n),  w_nb^b from Euler rates (Titterton & Weston Eq. 3.60)
Ideal IMU increments are the integrals of w_ib^b and f^b over each interval (what an integrating
IMU outputs), evaluated by 3-point Gauss-Legendre quadrature of the analytic rates -- exact to
round-off for the smooth profiles, not a sampled rate times dt.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numba import njit
from scipy.interpolate import PPoly

from . import attitude, earth
from .units import DEG, G0

_GL_X, _GL_W = np.polynomial.legendre.leggauss(3)  # nodes on [-1, 1]; exact to degree 5

SEGMENT_KINDS = ("hold", "takeoff_roll", "rotate", "climb", "level_off", "turn", "cruise", "descent", "accelerate")


@dataclasses.dataclass(frozen=True)
class Segment:
    """One flight segment with physical commands (datasheet units at this edge)."""

    kind: str
    duration_s: float
    accel_mps2: float = 0.0
    path_angle_deg: float | None = None  # None: keep the previous value
    turn_rate_dps: float | None = None  # turn (heading) rate; or give bank_deg
    bank_deg: float | None = None  # converted to a turn rate with the speed at segment start
    pitch_offset_deg: float | None = None  # pitch minus path angle; None: keep previous
    transition_s: float = 5.0

    def validate(self):
        if self.kind not in SEGMENT_KINDS:
            raise ValueError(f"kind {self.kind!r} is not one of {', '.join(SEGMENT_KINDS)}")
        if not self.duration_s > 0:
            raise ValueError(f"duration_s must be > 0, got {self.duration_s}")
        if not 0 < self.transition_s <= self.duration_s:
            raise ValueError(f"transition_s must be in (0, duration_s], got {self.transition_s}")
        if self.turn_rate_dps is not None and self.bank_deg is not None:
            raise ValueError("give turn_rate_dps or bank_deg, not both")
        if self.bank_deg is not None and not abs(self.bank_deg) < 80:
            raise ValueError(f"bank_deg must be within +-80, got {self.bank_deg}")
        if self.path_angle_deg is not None and not abs(self.path_angle_deg) < 60:
            raise ValueError(f"path_angle_deg must be within +-60, got {self.path_angle_deg}")


@dataclasses.dataclass(frozen=True)
class InitialState:
    lat_deg: float
    lon_deg: float
    alt_m: float
    yaw_deg: float
    pitch_deg: float = 0.0  # initial pitch offset (ground attitude), path angle starts at 0
    speed_mps: float = 0.0

    def validate(self):
        if not -89.0 <= self.lat_deg <= 89.0:
            raise ValueError(f"lat_deg must be within +-89 (NED mechanization; a polar flight needs the wander-azimuth "
                             f'frame: [nav] frame = "wander"), got {self.lat_deg}')
        if not -180.0 <= self.lon_deg <= 360.0:
            raise ValueError(f"lon_deg out of range: {self.lon_deg}")
        if not -360.0 <= self.yaw_deg <= 360.0:
            raise ValueError(f"yaw_deg must be within -360..360, got {self.yaw_deg}")
        if self.speed_mps < 0:
            raise ValueError(f"speed_mps must be >= 0, got {self.speed_mps}")
        if not -1000.0 <= self.alt_m <= 30000.0:  # the envelope of domain.py (gravity series, aircraft)
            raise ValueError(f"alt_m must be within -1000..30000 m, got {self.alt_m}")


def _smooth_profile(t0, segments, start_value, targets):
    """PPoly of a command that moves from its previous value to each segment's target by a
    quintic smoothstep s^3 (10 - 15 s + 6 s^2) over transition_s (C^2 continuous), then holds."""
    breaks, coefs = [], []
    value = start_value
    t = t0
    for seg, target in zip(segments, targets):
        tau = seg.transition_s
        d = target - value
        # value + d (10 s^3 - 15 s^4 + 6 s^5), s = x / tau; PPoly wants highest power first
        coefs.append([6 * d / tau**5, -15 * d / tau**4, 10 * d / tau**3, 0.0, 0.0, value])
        breaks.append(t)
        if seg.duration_s > tau:
            coefs.append([0.0, 0.0, 0.0, 0.0, 0.0, target])
            breaks.append(t + tau)
        value = target
        t += seg.duration_s
    breaks.append(t)
    return PPoly(np.array(coefs).T, np.array(breaks))


@dataclasses.dataclass(frozen=True)
class Profiles:
    accel: PPoly
    speed: PPoly
    gamma: PPoly
    psidot: PPoly
    psi: PPoly
    alpha: PPoly
    g_ref: float  # normal gravity at the start point, for the coordinated-turn bank law

    def kinematics(self, t):
        """Speed, path angle, heading, attitude and their rates at times t (arrays)."""
        a = self.accel(t)
        v = self.speed(t)
        g = self.gamma(t)
        gd = self.gamma(t, 1)
        pd = self.psidot(t)
        pdd = self.psidot(t, 1)
        psi = self.psi(t)
        al = self.alpha(t)
        ald = self.alpha(t, 1)
        cg, sg = np.cos(g), np.sin(g)
        th, thd = g + al, gd + ald
        ct, st = np.cos(th), np.sin(th)
        # coordinated turn: zero lateral specific force in body axes for a body pitched by theta,
        # tan(roll) = V psidot cos(gamma) / (g cos(theta))
        num = v * pd * cg
        numd = a * pd * cg + v * pdd * cg - v * pd * sg * gd
        den = self.g_ref * ct
        dend = -self.g_ref * st * thd
        u = num / den
        ud = (numd * den - num * dend) / (den * den)
        return dict(a=a, v=v, gamma=g, gammadot=gd, psidot=pd, psi=psi, roll=np.arctan(u),
                    rolldot=ud / (1 + u * u), pitch=th, pitchdot=thd)


def build_profiles(initial: InitialState, segments: tuple[Segment, ...], t0: float = 0.0) -> Profiles:
    accel = _smooth_profile(t0, segments, 0.0, [s.accel_mps2 for s in segments])
    speed = accel.antiderivative()
    speed.c[-1] += initial.speed_mps  # PPoly.antiderivative is continuous and 0 at t0
    # resolve 'keep previous' targets and bank -> turn-rate (with the speed at segment start)
    gam, alp, turn = [], [], []
    g_prev, a_prev = 0.0, initial.pitch_deg * DEG
    t = t0
    for seg in segments:
        g_prev = g_prev if seg.path_angle_deg is None else seg.path_angle_deg * DEG
        a_prev = a_prev if seg.pitch_offset_deg is None else seg.pitch_offset_deg * DEG
        if seg.bank_deg is not None:
            v0 = float(speed(t))
            if v0 < 1.0:
                raise ValueError(f"segment at t={t:.1f} s: bank_deg needs forward speed (speed {v0:.2f} m/s)")
            turn.append(G0 * math.tan(seg.bank_deg * DEG) * math.cos(g_prev + a_prev) / (v0 * math.cos(g_prev)))
        else:
            turn.append(0.0 if seg.turn_rate_dps is None else seg.turn_rate_dps * DEG)
        gam.append(g_prev)
        alp.append(a_prev)
        t += seg.duration_s
    gamma = _smooth_profile(t0, segments, 0.0, gam)
    alpha = _smooth_profile(t0, segments, initial.pitch_deg * DEG, alp)
    psidot = _smooth_profile(t0, segments, 0.0, turn)
    psi = psidot.antiderivative()
    psi.c[-1] += initial.yaw_deg * DEG
    # Newton's law on the ground/in the air: speed may not go negative
    tb = np.linspace(t0, speed.x[-1], 20001)
    vmin = speed(tb).min()
    if vmin < -1e-9:
        k = int(np.argmin(speed(tb)))
        raise ValueError(f"speed becomes negative ({vmin:.2f} m/s) at t={tb[k]:.1f} s: check accel_mps2 of the segments")
    g_ref = float(earth.gravity(initial.lat_deg * DEG, initial.alt_m))
    return Profiles(accel, speed, gamma, psidot, psi, alpha, g_ref)


@njit(cache=True)
def _sensor_truth_kernel(v, a, g, gd, psi, pd, r, rd, p, thd, lat, h):
    """Per-sample w_ib^b, f^b, v^n (module docstring equations), scalar maths compiled."""
    n = v.shape[0]
    w_out = np.empty((n, 3))
    f_out = np.empty((n, 3))
    v_out = np.empty((n, 3))
    for k in range(n):
        cg, sg, cp, sp = math.cos(g[k]), math.sin(g[k]), math.cos(psi[k]), math.sin(psi[k])
        # v^n and dv^n/dt (Eq. II.7 differentiated)
        vn, ve, vd = v[k] * cg * cp, v[k] * cg * sp, -v[k] * sg
        an = a[k] * cg * cp - v[k] * sg * gd[k] * cp - v[k] * cg * sp * pd[k]
        ae = a[k] * cg * sp - v[k] * sg * gd[k] * sp + v[k] * cg * cp * pd[k]
        ad = -a[k] * sg - v[k] * cg * gd[k]
        # w_nb^b from ZYX Euler rates (Titterton & Weston Eq. 3.60)
        cr, sr, ct, st = math.cos(r[k]), math.sin(r[k]), math.cos(p[k]), math.sin(p[k])
        wx = rd[k] - pd[k] * st
        wy = thd[k] * cr + pd[k] * sr * ct
        wz = -thd[k] * sr + pd[k] * cr * ct
        wie_n, wie_e, wie_d = earth.omega_ie_n(lat[k])
        wen_n, wen_e, wen_d = earth.omega_en_n(lat[k], h[k], vn, ve)
        gr = earth.gravity(lat[k], h[k])
        # f^n = dv/dt - g^n + (2 w_ie + w_en) x v   (Groves Eq. 5.54 solved for f)
        ox, oy, oz = 2 * wie_n + wen_n, 2 * wie_e + wen_e, 2 * wie_d + wen_d
        fn = an + (oy * vd - oz * ve)
        fe = ae + (oz * vn - ox * vd)
        fd = ad - gr + (ox * ve - oy * vn)
        c = attitude.euler_to_mat(r[k], p[k], psi[k])  # mat_nb; C_n^b is its transpose
        tn, te, td = wie_n + wen_n, wie_e + wen_e, wie_d + wen_d
        for i in range(3):
            f_out[k, i] = c[0, i] * fn + c[1, i] * fe + c[2, i] * fd
        w_out[k, 0] = wx + c[0, 0] * tn + c[1, 0] * te + c[2, 0] * td  # thesis Eq. II.15
        w_out[k, 1] = wy + c[0, 1] * tn + c[1, 1] * te + c[2, 1] * td
        w_out[k, 2] = wz + c[0, 2] * tn + c[1, 2] * te + c[2, 2] * td
        v_out[k, 0], v_out[k, 1], v_out[k, 2] = vn, ve, vd
    return w_out, f_out, v_out


def _sensor_truth(kin, lat, h):
    """w_ib^b, f^b and v^n at the given kinematics and positions."""
    args = [np.ascontiguousarray(kin[k], dtype=float) for k in
            ("v", "a", "gamma", "gammadot", "psi", "psidot", "roll", "rolldot", "pitch", "pitchdot")]
    return _sensor_truth_kernel(*args, np.ascontiguousarray(lat, float), np.ascontiguousarray(h, float))


@njit(cache=True, inline="always")
def _hermite(y0, y1, d0, d1, s, dt):
    """Cubic Hermite interpolation at fraction s of an interval of length dt."""
    h00 = 2 * s**3 - 3 * s**2 + 1
    h10 = s**3 - 2 * s**2 + s
    h01 = -2 * s**3 + 3 * s**2
    h11 = s**3 - s**2
    return h00 * y0 + h10 * dt * d0 + h01 * y1 + h11 * dt * d1


@njit(cache=True)
def _velocity_kernel(v, g, psi):
    """v^n = V [cos g cos psi, cos g sin psi, -sin g] (Eq. II.7)."""
    out = np.empty((v.shape[0], 3))
    for k in range(v.shape[0]):
        cg = math.cos(g[k])
        out[k, 0] = v[k] * cg * math.cos(psi[k])
        out[k, 1] = v[k] * cg * math.sin(psi[k])
        out[k, 2] = -v[k] * math.sin(g[k])
    return out


@njit(cache=True)
def _integrate_position(vel_g, vel_n, s_nodes, w_nodes, dt, lat0, lon0, h0):
    """Geodetic position from the analytic velocity (Groves Eq. 2.111; thesis Eq. II.8):
    h' = -vD, lat' = vN/(M+h), lon' = vE/((N+h) cos lat), each interval by Gauss-Legendre
    quadrature of the velocity at its nodes, with the position at the nodes from cubic Hermite
    interpolation of the interval's end values and rates, iterated to convergence (the radius
    varies by ~1e-9 over an interval, so two passes reach round-off)."""
    n = vel_n.shape[0]
    m_nodes = s_nodes.shape[0]
    lat = np.empty(n + 1)
    lon = np.empty(n + 1)
    h = np.empty(n + 1)
    lat_nodes = np.empty((n, m_nodes))
    h_nodes = np.empty((n, m_nodes))
    lat[0], lon[0], h[0] = lat0, lon0, h0
    for k in range(n):
        inc = 0.0
        for j in range(m_nodes):
            inc += w_nodes[j] * vel_n[k, j, 2]
        h[k + 1] = h[k] - inc * dt
        for j in range(m_nodes):
            h_nodes[k, j] = _hermite(h[k], h[k + 1], -vel_g[k, 2], -vel_g[k + 1, 2], s_nodes[j], dt)
        m0, n0 = earth.radii(lat[k])
        d0 = vel_g[k, 0] / (m0 + h[k])
        lat1 = lat[k] + d0 * dt
        for _ in range(4):
            m1, n1 = earth.radii(lat1)
            d1 = vel_g[k + 1, 0] / (m1 + h[k + 1])
            inc = 0.0
            for j in range(m_nodes):
                la = _hermite(lat[k], lat1, d0, d1, s_nodes[j], dt)
                lat_nodes[k, j] = la
                mj, nj = earth.radii(la)
                inc += w_nodes[j] * vel_n[k, j, 0] / (mj + h_nodes[k, j])
            lat1 = lat[k] + inc * dt
        lat[k + 1] = lat1
        inc = 0.0
        for j in range(m_nodes):
            mj, nj = earth.radii(lat_nodes[k, j])
            inc += w_nodes[j] * vel_n[k, j, 1] / ((nj + h_nodes[k, j]) * math.cos(lat_nodes[k, j]))
        lon[k + 1] = lon[k] + inc * dt
    return lat, lon, h, lat_nodes, h_nodes


@dataclasses.dataclass(frozen=True)
class Truth:
    """Truth at the IMU sample times t[0..n] and ideal increments over (t[k-1], t[k]], k>=1."""

    t: np.ndarray  # (n+1,)
    lat: np.ndarray
    lon: np.ndarray
    alt: np.ndarray
    vel_n: np.ndarray  # (n+1, 3)
    quat_nb: np.ndarray  # (n+1, 4)
    rpy: np.ndarray  # (n+1, 3) roll, pitch, yaw rad
    dtheta: np.ndarray  # (n, 3) rad, ideal
    dv: np.ndarray  # (n, 3) m/s, ideal
    dt: float

    def nav_state(self, k=slice(None)) -> np.ndarray:
        """Navigation state(s) [lat, lon, alt, vN, vE, vD, quat_nb] at sample(s) k: (10,) for an
        integer k, (m, 10) for a slice or an index array (the state layout of :mod:`strapdown`)."""
        if np.ndim(k) == 0 and not isinstance(k, slice):
            return np.concatenate([[self.lat[k], self.lon[k], self.alt[k]], self.vel_n[k], self.quat_nb[k]])
        return np.column_stack([self.lat[k], self.lon[k], self.alt[k], self.vel_n[k], self.quat_nb[k]])


def mount_imu(truth: Truth, mounting_rad) -> Truth:
    """The truth of an IMU mounted with the boresight ``mounting_rad`` (roll, pitch, yaw rad) against
    the vehicle whose motion ``truth`` is: C_b^n = C_v^n C_b^v with C_b^v = Rz Ry Rx of the angles
    (measurements/mounting; Groves 2013 Sec. 2.2.1 for composing frame rotations), and the ideal
    increments resolved in the IMU's axes, dtheta^b = C_v^b dtheta^v, dv^b = C_v^b dv^v (exact for
    a rigid, constant rotation: the attitude increment of b is that of v conjugated by C_b^v, whose
    rotation vector is the rotated one, and the integrated specific force rotates with it; the
    IMU is taken at the vehicle's reference point, so no lever-arm term). Position and velocity
    are unchanged."""
    r, p, y = (float(v) for v in mounting_rad)
    q_vb = np.asarray(attitude.euler_to_quat(r, p, y))
    c_vb = attitude.euler_to_mat(r, p, y).T
    a, b = np.asarray(truth.quat_nb, float).T, q_vb  # Hamilton product q_nv * q_vb (Titterton & Weston Eq. 3.56)
    quat = np.column_stack([a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
                            a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
                            a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
                            a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0]])
    return dataclasses.replace(truth, quat_nb=quat, rpy=attitude.quat_to_euler_batch(quat),
                               dtheta=truth.dtheta @ c_vb.T, dv=truth.dv @ c_vb.T)


def _samples(segments, dt) -> int:
    total = sum(s.duration_s for s in segments)
    n = int(round(total / dt))
    if abs(n * dt - total) > 1e-9 * max(total, 1.0):
        raise ValueError(f"total duration {total} s is not a whole number of IMU intervals dt={dt} s")
    return n


def _span(prof: Profiles, dt: float, k0: int, k1: int, lat0: float, lon0: float, h0: float) -> Truth:
    """Truth at samples k0..k1 (t_k = k dt) from the position at sample k0: every quantity of a
    sample depends only on its time and on the position integrated up to it, so consecutive
    spans equal one span over the whole flight bit for bit (:func:`generate_chunks`)."""
    n = k1 - k0
    t = np.arange(k0, k1 + 1) * dt
    s_nodes = 0.5 * (_GL_X + 1.0)  # node fractions in [0, 1]
    w_nodes = 0.5 * _GL_W
    tn = (t[:-1, None] + dt * s_nodes[None, :]).ravel()  # GL nodes of every interval

    kin_g = prof.kinematics(t)
    kin_n = prof.kinematics(tn)
    vel_g = _velocity_kernel(kin_g["v"], kin_g["gamma"], kin_g["psi"])
    vel_nodes = _velocity_kernel(kin_n["v"], kin_n["gamma"], kin_n["psi"]).reshape(n, len(s_nodes), 3)
    lat, lon, h, lat_nodes, h_nodes = _integrate_position(vel_g, vel_nodes, s_nodes, w_nodes, dt, lat0, lon0, h0)
    w_ib, f_b, _ = _sensor_truth(kin_n, lat_nodes.ravel(), h_nodes.ravel())

    dtheta = (w_ib.reshape(n, -1, 3) * w_nodes[None, :, None]).sum(1) * dt
    dv = (f_b.reshape(n, -1, 3) * w_nodes[None, :, None]).sum(1) * dt

    rpy = np.stack([kin_g["roll"], kin_g["pitch"], kin_g["psi"]], -1)
    quat_nb = attitude.euler_to_quat_batch(np.ascontiguousarray(rpy))
    rpy_wrapped = rpy.copy()
    rpy_wrapped[:, 2] = (rpy[:, 2] + np.pi) % (2 * np.pi) - np.pi
    return Truth(t, lat, lon, h, vel_g, quat_nb, rpy_wrapped, dtheta, dv, dt)


def generate(initial: InitialState, segments: tuple[Segment, ...], dt: float) -> Truth:
    """Integrate the segment model and return truth and exact ideal IMU increments at rate 1/dt."""
    prof = build_profiles(initial, segments)
    n = _samples(segments, dt)
    return _span(prof, dt, 0, n, initial.lat_deg * DEG, initial.lon_deg * DEG, initial.alt_m)


def n_samples(segments, dt) -> int:
    """Number of IMU intervals of a flight (its duration a whole number of dt, else ValueError)."""
    return _samples(segments, dt)


def generate_chunks(initial: InitialState, segments: tuple[Segment, ...], dt: float, chunk: int, extra: int = 0):
    """The truth of :func:`generate` in pieces of ``chunk`` intervals, without holding the whole
    flight: yields (k0, Truth of samples k0..k1 + extra), k1 = min(k0 + chunk, n), each piece
    starting at the previous one's k1 (its first sample repeats the previous piece's last).
    ``extra`` samples past k1 (never past the end) are a look-ahead for central differences;
    the next piece recomputes them identically. Pieces equal the rows of :func:`generate` bit
    for bit."""
    if chunk < 1:
        raise ValueError(f"chunk must be >= 1 interval, got {chunk}")
    prof = build_profiles(initial, segments)
    n = _samples(segments, dt)
    k0, lat0, lon0, h0 = 0, initial.lat_deg * DEG, initial.lon_deg * DEG, initial.alt_m
    while k0 < n:
        k1 = min(k0 + chunk, n)
        piece = _span(prof, dt, k0, min(k1 + extra, n), lat0, lon0, h0)
        yield k0, piece
        j = k1 - k0
        k0, lat0, lon0, h0 = k1, float(piece.lat[j]), float(piece.lon[j]), float(piece.alt[j])


def sensor_truth_at(initial: InitialState, segments, t, lat, h):
    """w_ib^b, f^b, v^n and quat_nb at arbitrary times given the position there (for tests and
    for the independent-formulation check)."""
    kin = build_profiles(initial, segments).kinematics(np.asarray(t, float))
    w_ib, f_b, vel = _sensor_truth(kin, np.asarray(lat, float), np.asarray(h, float))
    quat_nb = attitude.euler_to_quat_batch(np.ascontiguousarray(np.stack([kin["roll"], kin["pitch"], kin["psi"]], -1)))
    return w_ib, f_b, vel, quat_nb
