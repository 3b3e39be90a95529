"""Is one IMU sample physically implausible? The GNSS-velocity consistency test of
:mod:`.imugaps`: a sample flagged as a transient by the robust screen is replaced only when the
GNSS velocity says it cannot be real motion; otherwise it is reported and kept.

Why not a threshold on the sample alone
---------------------------------------
A real transient (a pothole, a kerb, a door slam, a sharp brake onset after a quiet stretch) and
a glitch look alike to any statistic of the IMU alone: both are a sample far from its
neighbours relative to the local vibration level. They differ in what the other sensors see: a
glitch adds velocity (a +1 m/s accelerometer sample) or tilt (a +1 deg gyro sample, after which
gravity is resolved 1 deg off: 0.17 m/s^2) that the vehicle never had, a real transient does
not. The GNSS velocity over the seconds around the sample measures exactly that.

The model (attitude-free)
-------------------------
Over a window of GNSS velocity epochs t_0 < ... < t_m around the sample (|t_j - t_k| <= H) the
velocity of the antenna obeys the navigation equation (Groves 2013 Eq. 5.54, NED, integrated):

    v_j = v_0' + b (t_j - tbar) + C [S_j + R_j (w_j x l)] + G_j + n_j

* S_j = sum over the IMU rows from t_0 to t_j of R_{i-1} (dv_i + 1/2 dtheta_i x dv_i): the
  specific-force integral resolved in the body axes at t_0, R_i the body attitude at row i
  relative to t_0 from the gyro increments (rotation-vector update, Groves Eq. 5.73; the
  rotation compensation 1/2 alpha x upsilon of Savage 1998 Part 2 Eq. 22); rows straddling an
  epoch contribute the fraction of their interval before it.
* C = C_b^n(t_0), the unknown attitude at the window start: one rotation for the window.
* R_j (w_j x l): the lever-arm velocity of the antenna (Groves Eq. 14.? / our
  measurements.gps: v_ant = v + C_b^n (w_ib^b x l^b)).
* G_j = integral of g^n - (2 Omega_ie^n + omega_en^n) x v^n from t_0 to t_j (normal gravity
  at the GNSS position, Coriolis and transport rate from the GNSS velocities, trapezoidal).
* v_0' and b: a velocity offset and a constant acceleration in the navigation frame -- the
  unknown initial velocity and whatever of the IMU's accelerometer bias and tilt error is
  linear over the window. They are eliminated by projecting both sequences onto the complement
  of span{1, t - tbar} (weighted), after which the best C is the weighted orthogonal Procrustes
  / Wahba solution (Markley 1988: SVD of B = sum w_j x_j y_j^T, C = U diag(1, 1, det U det V)
  V^T), and J = min sum w_j |x_j - C y_j|^2, w_j = 1 / sigma_j^2 (the GNSS velocity sd).

What is left unmodelled is the IMU's error growth that is not linear over the window: the tilt
drift of a gyro bias b_g (plus the earth rate, since the body rotation is taken from the gyros
against inertial space while the NED frame turns with the earth) resolves gravity into a
quadratic velocity error 1/2 (b_g + Omega_ie) g t^2 (Groves Sec. 5.7). The window half-width H
is the largest with that term at most half the GNSS velocity sd (:func:`window_halfwidth_s`),
between 2 GNSS intervals and 10 s.

The test (a generalised likelihood ratio)
-----------------------------------------
Two hypotheses about sample k: H0, the sample is the IMU's reading of real motion (J0 from the
log as it is), and H1, it is a fault whose true value is the interpolation of its neighbours
(J1 with the sample replaced). Lambda = J0 - J1. The sample is replaced when Lambda > lambda and
H1 itself fits (J1 within the chi-square bound of its 3 m - 9 degrees of freedom at 1e-6: a
window the replacement does not make consistent holds some other fault, and the sample is kept).

False-alarm probability. Let a be the whitened change that the replacement makes to the
projected residual and r the whitened residual under H0 (to first order in the rotation, r and
the replacement's effect live in the same linear space). Then Lambda = 2 r.a - |a|^2 and, with r
~ N(0, I), r.a ~ N(0, |a|^2), so

    P(Lambda > lambda | H0) = Q((lambda + |a|^2) / (2 |a|)) <= Q(sqrt(lambda))

(the bound is the minimum over |a| of the argument, at |a| = sqrt(lambda)). Every IMU sample
can at most be one test, so with n = 3600 f tests per hour at sample rate f the union bound
gives P(a false replacement in an hour) <= n Q(sqrt(lambda)); :func:`threshold` takes the
lambda for a stated probability per hour (default 1e-3: one false replacement per 1000 h; at
100 Hz lambda = 34.0, sqrt 5.83). Only the samples the screen flags are tested, so the figure is
an upper bound. It holds as long as the GNSS velocity errors are no larger than the sd the
filter is told and the IMU errors are within the window's budget: the real-log check of
tests/test_imu_transients.py (and benchmarks/imu_transients.py) measures the whitened
residuals and Lambda on the real logs.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numba import njit

from .. import earth

__all__ = ["GnssVelocity", "gnss_velocity", "threshold", "window_halfwidth_s", "glrt", "window_cost",
           "DEFAULT_PFA_PER_H", "MAX_WINDOW_S"]

DEFAULT_PFA_PER_H = 1e-3  # false replacements per hour, at most (the union bound above)
MAX_WINDOW_S = 10.0  # the longest half-window, s (beyond it the IMU's attitude drift dominates)
FIT_PFA = 1e-6  # H1 must fit: J1 below the chi-square (3 m - 9) quantile of 1 - FIT_PFA
N_UNKNOWNS = 9  # v0' (3), b (3), C (3)


@dataclasses.dataclass(frozen=True)
class GnssVelocity:
    """GNSS velocity epochs: t (s, the common time base), v (n, 3) NED m/s, sd (n,) m/s (the
    largest of the three axes' sd the filter uses), lat (rad) and alt (m) of each fix."""

    t: np.ndarray
    v: np.ndarray
    sd: np.ndarray
    lat: np.ndarray
    alt: np.ndarray

    @property
    def median_interval_s(self):
        return float(np.median(np.diff(self.t))) if len(self.t) > 1 else math.inf


def gnss_velocity(gps, sigma_vel_mps) -> GnssVelocity | None:
    """The velocity epochs of a GPS table (``vn_mps, ve_mps, vd_mps``; the fix's own
    ``sd_v*_mps`` when the table carries them, else ``sigma_vel_mps``); None without velocity."""
    if gps is None or not {"vn_mps", "ve_mps", "vd_mps"} <= set(gps.columns) or len(gps) < 2:
        return None
    v = gps[["vn_mps", "ve_mps", "vd_mps"]].to_numpy(float)
    if {"sd_vn_mps", "sd_ve_mps", "sd_vd_mps"} <= set(gps.columns):
        sd = gps[["sd_vn_mps", "sd_ve_mps", "sd_vd_mps"]].to_numpy(float).max(axis=1)
    else:
        sd = np.full(len(gps), float(sigma_vel_mps))
    ok = np.isfinite(v).all(axis=1) & np.isfinite(sd) & (sd > 0)
    if ok.sum() < 2:
        return None
    g = gps[ok]
    return GnssVelocity(g["t_s"].to_numpy(float), v[ok], sd[ok], np.radians(g["lat_deg"].to_numpy(float)),
                        g["alt_m"].to_numpy(float))


def threshold(rate_hz, pfa_per_h=DEFAULT_PFA_PER_H):
    """lambda with 3600 f Q(sqrt(lambda)) = pfa_per_h (the module's union bound)."""
    from scipy.stats import norm

    z = float(norm.isf(pfa_per_h / (3600.0 * float(rate_hz))))
    return z * z


def window_halfwidth_s(gyro_bias_radps, sigma_vel_mps, gnss_interval_s, g=9.81):
    """The largest H with 1/2 (b_g + Omega_ie) g H^2 <= sigma_v / 2 (the quadratic tilt-drift
    term the window does not model, Groves Sec. 5.7), between 2 GNSS intervals and
    MAX_WINDOW_S."""
    rate = abs(float(gyro_bias_radps)) + earth.OMEGA_IE
    h = math.sqrt(float(sigma_vel_mps) / (rate * g))
    return float(min(max(h, 2.0 * gnss_interval_s), MAX_WINDOW_S))


# ---- the compiled parts ----------------------------------------------------------------------


@njit(cache=True)
def _rotvec(a):  # pragma: no cover (compiled)
    """exp([a x]) (Rodrigues; Groves Eq. 5.73 with the rotation vector a)."""
    th = math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
    R = np.eye(3)
    if th < 1e-300:
        return R
    k = a / th
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return R + math.sin(th) * K + (1.0 - math.cos(th)) * (K @ K)


@njit(cache=True)
def _integrate(t_end, dt, dth, dv, t_ep, lever):  # pragma: no cover (compiled)
    """y_j = S(t_j) + R(t_j) (w_j x l) for the epochs t_ep (sorted, inside the rows' span): the
    specific-force integral in the body axes at the first row's start (module docstring)."""
    m = t_ep.shape[0]
    y = np.zeros((m, 3))
    R = np.eye(3)
    S = np.zeros(3)
    j = 0
    for r in range(t_end.shape[0]):
        a = t_end[r] - dt[r]
        while j < m and t_ep[j] <= t_end[r]:
            phi = min(max((t_ep[j] - a) / dt[r], 0.0), 1.0)
            w = dth[r] / dt[r]
            wl = np.array([w[1] * lever[2] - w[2] * lever[1], w[2] * lever[0] - w[0] * lever[2],
                           w[0] * lever[1] - w[1] * lever[0]])
            y[j] = S + R @ (phi * dv[r]) + R @ wl
            j += 1
        if j >= m:
            break
        x, u = dth[r], dv[r]
        c = np.array([x[1] * u[2] - x[2] * u[1], x[2] * u[0] - x[0] * u[2], x[0] * u[1] - x[1] * u[0]])
        S = S + R @ (u + 0.5 * c)  # Savage 1998 Part 2 Eq. 22 (rotation compensation)
        R = R @ _rotvec(x)
    return y


def _gravity_coriolis(gv: GnssVelocity, idx):
    """G_j (m, 3): integral of g^n - (2 Omega_ie^n + omega_en^n) x v^n from the first epoch
    (Groves Eq. 5.54; trapezoidal over the GNSS velocities)."""
    t, v, lat, alt = gv.t[idx], gv.v[idx], gv.lat[idx], gv.alt[idx]
    wie = np.stack(earth.omega_ie_n(lat), axis=1)
    wen = np.stack([np.asarray(c, float) * np.ones_like(lat) for c in earth.omega_en_n(lat, alt, v[:, 0], v[:, 1])],
                   axis=1)
    acc = -np.cross(2.0 * wie + wen, v)
    acc[:, 2] += np.array([earth.gravity(float(a), float(b)) for a, b in zip(lat, alt)])
    inc = 0.5 * (acc[1:] + acc[:-1]) * np.diff(t)[:, None]
    return np.vstack([np.zeros((1, 3)), np.cumsum(inc, axis=0)])


def window_cost(x, y, t, w):
    """J = min over v0', b, C of sum w_j |x_j - v0' - b (t_j - tbar) - C y_j|^2 (module
    docstring: weighted projection, then Markley's SVD solution of Wahba's problem); also the
    projected, whitened residual (m, 3)."""
    A = np.stack([np.ones_like(t), t - np.average(t, weights=w)], axis=1)
    AtW = A.T * w
    P = np.eye(len(t)) - A @ np.linalg.solve(AtW @ A, AtW)  # weighted projector onto span(A)'s complement
    px, py = P @ x, P @ y
    B = (px * w[:, None]).T @ py
    U, _, Vt = np.linalg.svd(B)
    C = U @ np.diag([1.0, 1.0, np.linalg.det(U) * np.linalg.det(Vt)]) @ Vt
    r = (px - py @ C.T) * np.sqrt(w)[:, None]
    return float(np.sum(r * r)), r


@dataclasses.dataclass(frozen=True)
class Verdict:
    """The test of one sample: lam = J0 - J1, j1 and its bound, m epochs (0: untestable)."""

    lam: float
    j0: float
    j1: float
    j1_bound: float
    m: int

    def replace(self, lam_threshold):
        return self.m > 0 and self.lam > lam_threshold and self.j1 <= self.j1_bound


UNTESTABLE = Verdict(0.0, 0.0, 0.0, 0.0, 0)


def glrt(t, dt, dth, dv, k, rep_dth, rep_dv, gv: GnssVelocity, lever, half_s, lo_t=-math.inf, hi_t=math.inf):
    """The test of row k of the IMU rows (t the row ends, dt their intervals, increments in the
    body axes) against the GNSS velocity: H1 replaces the row's increments by (rep_dth, rep_dv).
    The epochs used lie within half_s of t[k], inside the rows' span and (lo_t, hi_t) (the
    caller's limits: no IMU gap inside); at least one before the row's start and one after its
    end, and more than 3 in all (9 unknowns). Returns a :class:`Verdict`."""
    from scipy.stats import chi2

    t0 = max(t[k] - half_s, t[0] - dt[0], lo_t)
    t1 = min(t[k] + half_s, t[-1], hi_t)
    i0, i1 = np.searchsorted(gv.t, t0, "left"), np.searchsorted(gv.t, t1, "right")
    idx = np.arange(i0, i1)
    m = len(idx)
    if m < 4 or not (gv.t[idx[0]] <= t[k] - dt[k] and gv.t[idx[-1]] >= t[k]):
        return UNTESTABLE
    r0 = max(int(np.searchsorted(t, gv.t[idx[0]], "left")), 0)  # first row ending at or after the first epoch
    r1 = min(int(np.searchsorted(t, gv.t[idx[-1]], "left")) + 1, len(t))
    sl = slice(r0, r1)
    te, de = np.ascontiguousarray(t[sl]), np.ascontiguousarray(dt[sl])
    a_th, a_v = np.ascontiguousarray(dth[sl]), np.ascontiguousarray(dv[sl])
    tep = gv.t[idx]
    lev = np.asarray(lever, float)
    G = _gravity_coriolis(gv, idx)
    x = gv.v[idx] - G
    w = 1.0 / gv.sd[idx] ** 2
    j0, _ = window_cost(x, _integrate(te, de, a_th, a_v, tep, lev), tep, w)
    b_th, b_v = a_th.copy(), a_v.copy()
    b_th[k - r0], b_v[k - r0] = rep_dth, rep_dv
    j1, _ = window_cost(x, _integrate(te, de, b_th, b_v, tep, lev), tep, w)
    dof = 3 * m - N_UNKNOWNS
    return Verdict(j0 - j1, j0, j1, float(chi2.isf(FIT_PFA, dof)), m)


def whitened_residuals(t, dt, dth, dv, gv: GnssVelocity, lever, half_s, step_s):
    """The whitened, projected residuals of consecutive windows (every step_s) of a log, for
    the real-data check of the Gaussian assumption: (residual rows (n, 3), J / dof per window)."""
    out, ratio = [], []
    lev = np.asarray(lever, float)
    for tc in np.arange(t[0] + half_s, t[-1] - half_s, step_s):
        i0, i1 = np.searchsorted(gv.t, tc - half_s), np.searchsorted(gv.t, tc + half_s, "right")
        idx = np.arange(i0, i1)
        if len(idx) < 4:
            continue
        r0 = int(np.searchsorted(t, gv.t[idx[0]], "left"))
        r1 = min(int(np.searchsorted(t, gv.t[idx[-1]], "left")) + 1, len(t))
        tep = gv.t[idx]
        x = gv.v[idx] - _gravity_coriolis(gv, idx)
        y = _integrate(np.ascontiguousarray(t[r0:r1]), np.ascontiguousarray(dt[r0:r1]),
                       np.ascontiguousarray(dth[r0:r1]), np.ascontiguousarray(dv[r0:r1]), tep, lev)
        j, r = window_cost(x, y, tep, 1.0 / gv.sd[idx] ** 2)
        # the projection and the fit take 9 of the 3 m degrees of freedom: scale to unit variance
        m = len(idx)
        out.append(r * math.sqrt(3 * m / (3 * m - N_UNKNOWNS)))
        ratio.append(j / (3 * m - N_UNKNOWNS))
    return (np.vstack(out) if out else np.empty((0, 3))), np.asarray(ratio)
