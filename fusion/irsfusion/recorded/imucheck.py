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
velocity of the antenna obeys the NED velocity equation (Groves 2013 Sec. 5.4), integrated:

    v_j = v_0 + C [S_j(b) + R_j (w_j x l)] + G_j + n_j

* S_j(b) = sum over the IMU rows from t_0 to t_j of R_{i-1} (dv_i + 1/2 dtheta_i x dv_i): the
  specific-force integral resolved in the body axes at t_0, R_i the body attitude at row i
  relative to t_0 from the gyro increments (the rotation-vector attitude update, Groves 2013
  Sec. 5.5.1; the rotation compensation 1/2 alpha x upsilon of the velocity increment, Savage
  1998 Part 2 Sec. 2); rows straddling an epoch contribute the fraction of their interval before
  it. The increments are corrected by the six IMU biases b = (b_g, b_a) of the window.
* C = C_b^n(t_0), the unknown attitude at the window start: one rotation for the window.
* R_j (w_j x l): the lever-arm velocity of the antenna (Groves 2013 Sec. 14.3.1, as in
  measurements/gps.py: v_ant = v + C_b^n (w_ib^b x l^b)).
* G_j = integral of g^n - (2 Omega_ie^n + omega_en^n) x v^n from t_0 to t_j (normal gravity
  at the GNSS position, Coriolis and transport rate from the GNSS velocities, trapezoidal).
* v_0, the unknown initial velocity, and n_j the GNSS velocity noise, sd sigma_j (the sd the
  filter gives the fix).

J = min over v_0, C, b of sum w_j |x_j - v_0 - C y_j(b)|^2 + |b / sd_b|^2 (w_j = 1 / sigma_j^2,
x_j = v_j - G_j, y_j = S_j + R_j (w_j x l); sd_b the spec's turn-on plus in-run bias sd, the
gyro's with the earth rate in quadrature: the gyros measure the rotation against inertial
space, the NED frame turns with the earth, which to a 20-s window is a gyro bias of at most
Omega_ie). v_0 is eliminated by removing the weighted mean, C is the weighted orthogonal
Procrustes / Wahba solution (Markley 1988: SVD of B = sum w_j x_j y_j^T, C = U diag(1, 1,
det U det V) V^T), b is found by Gauss-Newton steps (b_a enters linearly, b_g to first order,
relinearised). Estimating the biases is what lets the window be long (H = 10 s): without them
the tilt drift of a gyro bias, 1/2 b_g g t^2 (Groves Sec. 5.7), limits a consumer IMU to 2 s.
What is left unmodelled -- scale factors, misalignment, the bias change within 20 s, the
integration errors of a rate-sampled IMU in vibration -- shows as a window misfit (J / dof above
1); the variance factor below takes it in.

The test (a generalised likelihood ratio)
-----------------------------------------
Two hypotheses about sample k: H0, the sample is the IMU's reading of real motion (J0 from the
log as it is), and H1, it is a fault whose true value is the interpolation of its neighbours
(J1 with the sample replaced). Lambda = J0 - J1, scaled by the window's variance factor
s = max(1, J1 / dof) (dof = 3 m - 6; the stated GNSS sd is a floor: a window whose residuals
show more noise, e.g. unmodelled IMU errors, needs a proportionally larger Lambda). The sample
is replaced when Lambda / s > lambda AND the replacement is what the GNSS velocity asks for:
along the sample's own deviation (sample = interpolation + alpha deviation, J(alpha) the
parabola through alpha = 0, 1, 2: J2 with the deviation doubled), the GNSS-preferred alpha is
within 3 (scaled) sigma of 0. A window whose misfit the replacement only reduces (the GNSS
wants alpha = -3, an IMU error spread over the window) holds no single-sample fault.

False-alarm probability. Let a be the whitened change that the replacement makes to the
residual and r the whitened residual under H0 (to first order in the rotation and the biases,
r and the replacement's effect live in the same linear space). Then Lambda = 2 r.a - |a|^2 and,
with r ~ N(0, I), r.a ~ N(0, |a|^2), so

    P(Lambda > lambda | H0) = Q((lambda + |a|^2) / (2 |a|)) <= Q(sqrt(lambda))

(the bound is the minimum over |a| of the argument, at |a| = sqrt(lambda)). Every IMU sample
can at most be one test, so with n = 3600 f tests per hour at sample rate f the union bound
gives P(a false replacement in an hour) <= n Q(sqrt(lambda)); :func:`threshold` takes the
lambda for a stated probability per hour (default 1e-3: one false replacement per 1000 h; at
100 Hz lambda = 34.0, sqrt 5.83). The fit condition only removes replacements, and only the
samples the robust screen flags are tested (6.6 per hour on the rtkexplorer drive), so the
figure is an upper bound -- as long as the GNSS velocity errors are Gaussian with at most the
variance-factor-scaled sd. On real vibration they are not quite: benchmarks/imu_transients.py
measures the whitened residuals and Lambda on the real logs (and tests/test_imu_transients.py
asserts what it found): on the drive the residuals are 0.3 of the stated sd with a light tail,
but of the 200 samples the screen ranks highest (screen statistic 5-15 sigmas, in a few
vibration episodes), 3 have Lambda / s above lambda and 1 passes the fit condition too: the
screen at 12 sigmas is needed for the stated figure on such an IMU.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numba import njit

from .. import earth
from ..attitude import rotvec_to_mat_into

__all__ = ["GnssVelocity", "gnss_velocity", "threshold", "window_halfwidth_s", "bias_prior_sd", "glrt", "window_fit", "whitened_residuals",
           "DEFAULT_PFA_PER_H", "MAX_WINDOW_S"]

DEFAULT_PFA_PER_H = 1e-3  # false replacements per hour, at most (the union bound above)
MAX_WINDOW_S = 10.0  # the longest half-window, s (beyond it the IMU's attitude drift dominates)
N_UNKNOWNS = 6  # v0 (3) and C (3); the six biases come with their prior (one pseudo-measurement each)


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


def window_halfwidth_s(gnss_interval_s):
    """H: MAX_WINDOW_S, or 3 GNSS intervals when they are longer (module docstring)."""
    return float(max(MAX_WINDOW_S, 3.0 * gnss_interval_s))


def bias_prior_sd(si):
    """The six bias sd of the window fit from an IMU spec (:class:`sensors.imu.ImuNoiseSI`): the
    turn-on and in-run sd per axis (the largest axis), the gyro's with the earth rate (the body
    rotation is taken against inertial space, the NED frame turns with the earth: to the window
    that is a gyro bias of up to Omega_ie) added in quadrature."""
    g = math.hypot(max(si.gyro_bias_sigma_radps) + si.gyro_bias_gm_sigma_radps, earth.OMEGA_IE)
    a = max(max(si.accel_bias_sigma_mps2) + si.accel_bias_gm_sigma_mps2, 1e-6)
    return (g, g, g, a, a, a)


# ---- the compiled parts ----------------------------------------------------------------------


@njit(cache=True)
def _integrate(t_end, dt, dth, dv, t_ep, lever, bg, ba):  # pragma: no cover (compiled)
    """y_j = S(t_j) + R(t_j) (w_j x l) for the epochs t_ep (sorted, inside the rows' span): the
    specific-force integral in the body axes at the first row's start (module docstring), the
    increments corrected by the biases bg (rad/s) and ba (m/s^2)."""
    m = t_ep.shape[0]
    y = np.zeros((m, 3))
    R = np.eye(3)
    Rn = np.empty((3, 3))
    E = np.empty((3, 3))
    S = np.zeros(3)
    v = np.empty(3)
    j = 0
    for r in range(t_end.shape[0]):
        h = dt[r]
        x0, x1, x2 = dth[r, 0] - bg[0] * h, dth[r, 1] - bg[1] * h, dth[r, 2] - bg[2] * h
        u0, u1, u2 = dv[r, 0] - ba[0] * h, dv[r, 1] - ba[1] * h, dv[r, 2] - ba[2] * h
        a = t_end[r] - h
        while j < m and t_ep[j] <= t_end[r]:
            phi = min(max((t_ep[j] - a) / h, 0.0), 1.0)
            w0, w1, w2 = dth[r, 0] / h, dth[r, 1] / h, dth[r, 2] / h
            v[0] = phi * u0 + w1 * lever[2] - w2 * lever[1]  # the row's part to the epoch, and w x l
            v[1] = phi * u1 + w2 * lever[0] - w0 * lever[2]
            v[2] = phi * u2 + w0 * lever[1] - w1 * lever[0]
            for i in range(3):
                y[j, i] = S[i] + R[i, 0] * v[0] + R[i, 1] * v[1] + R[i, 2] * v[2]
            j += 1
        if j >= m:
            break
        # the rotation compensation 1/2 alpha x upsilon (Savage 1998 Part 2 Sec. 2)
        v[0] = u0 + 0.5 * (x1 * u2 - x2 * u1)
        v[1] = u1 + 0.5 * (x2 * u0 - x0 * u2)
        v[2] = u2 + 0.5 * (x0 * u1 - x1 * u0)
        for i in range(3):
            S[i] += R[i, 0] * v[0] + R[i, 1] * v[1] + R[i, 2] * v[2]
        rotvec_to_mat_into(x0, x1, x2, E)  # Rodrigues (attitude.py)
        for i in range(3):
            for k in range(3):
                Rn[i, k] = R[i, 0] * E[0, k] + R[i, 1] * E[1, k] + R[i, 2] * E[2, k]
        R[:, :] = Rn
    return y


def _gravity_coriolis(gv: GnssVelocity, idx):
    """G_j (m, 3): integral of g^n - (2 Omega_ie^n + omega_en^n) x v^n from the first epoch
    (Groves 2013 Sec. 5.4; trapezoidal over the GNSS velocities)."""
    t, v, lat, alt = gv.t[idx], gv.v[idx], gv.lat[idx], gv.alt[idx]
    wie = np.stack(earth.omega_ie_n(lat), axis=1)
    wen = np.stack([np.asarray(c, float) * np.ones_like(lat) for c in earth.omega_en_n(lat, alt, v[:, 0], v[:, 1])],
                   axis=1)
    acc = -np.cross(2.0 * wie + wen, v)
    acc[:, 2] += np.array([earth.gravity(float(a), float(b)) for a, b in zip(lat, alt)])
    inc = 0.5 * (acc[1:] + acc[:-1]) * np.diff(t)[:, None]
    return np.vstack([np.zeros((1, 3)), np.cumsum(inc, axis=0)])


def _procrustes(px, py, w):
    """The rotation C minimising sum w_j |px_j - C py_j|^2 (Markley 1988: B = sum w x y^T = U S
    V^T, C = U diag(1, 1, det U det V) V^T)."""
    B = (px * w[:, None]).T @ py
    U, _, Vt = np.linalg.svd(B)
    return U @ np.diag([1.0, 1.0, np.linalg.det(U) * np.linalg.det(Vt)]) @ Vt


def window_fit(x, integ, w, prior_sd, iterations=4):
    """J = min over v0, C, b = (b_g, b_a) of sum w_j |x_j - v0 - C y_j(b)|^2 + |b / prior_sd|^2
    (module docstring). ``integ(b)`` gives y (m, 3) for the bias corrections b (6,); v0 is the
    weighted mean (eliminated), C the Procrustes rotation, b Gauss-Newton steps on the
    finite-difference Jacobian of y (exact in b_a, which enters linearly; b_g to first order,
    relinearised each step). Returns (J, the whitened residual (m, 3), b)."""
    wn = w / w.sum()
    sw = np.sqrt(w)[:, None]
    b = np.zeros(6)
    eps = np.where(np.arange(6) < 3, 1e-4, 1e-3)  # rad/s, m/s^2: well inside the linear range
    px = x - wn @ x
    for it in range(iterations + 1):
        y = integ(b)
        py = y - wn @ y
        C = _procrustes(px, py, w)
        e = (px - py @ C.T) * sw
        if it == iterations:
            break
        Jm = np.empty((e.size, 6))
        for i in range(6):
            db = b.copy()
            db[i] += eps[i]
            yi = integ(db)
            Jm[:, i] = (((yi - wn @ yi) - py) @ C.T * sw).ravel() / eps[i]
        # e(b + d) = e - Jm d: minimise |e - Jm d|^2 + |(b + d) / sd|^2
        Wp = np.diag(1.0 / prior_sd ** 2)
        d = np.linalg.solve(Jm.T @ Jm + Wp, Jm.T @ e.ravel() - Wp @ b)
        b = b + d
    return float(np.sum(e * e) + np.sum((b / prior_sd) ** 2)), e, b


FIT_SIGMAS = 3.0  # H1 must fit along the sample's own deviation: J1 - J_min <= FIT_SIGMAS^2 (scaled)


@dataclasses.dataclass(frozen=True)
class Verdict:
    """The test of one sample: lam = J0 - J1, j0, j1, j2 (the sample's deviation from the
    interpolation doubled), dof (3 m - 6), m epochs (0: untestable)."""

    lam: float
    j0: float
    j1: float
    j2: float
    dof: int
    m: int

    @property
    def scale(self):
        """The variance factor: J1 / dof when the window's residuals show more noise than the GNSS
        sd says (never less than 1: the stated sd is a floor)."""
        return max(1.0, self.j1 / self.dof) if self.dof > 0 else 1.0

    @property
    def excess_at_zero(self):
        """J(0) - min J(alpha) along sample = interpolation + alpha deviation (the parabola through
        alpha = 0, 1, 2): how far the replaced sample (alpha = 0) is from the value the GNSS
        velocity would choose. inf when J is not convex along alpha."""
        a = 0.5 * (self.j2 - 2.0 * self.j0 + self.j1)
        if not a > 0:
            return math.inf
        b = self.j0 - self.j1 - a
        return b * b / (4.0 * a)

    def replace(self, lam_threshold):
        """Replace: the sample as real motion rejected (lam above the threshold, scaled) and the
        replacement consistent (the GNSS-preferred alpha within FIT_SIGMAS of 0): a window whose
        misfit the replacement only reduces (an IMU error spread over the window, e.g. a
        vibration episode's integration error) is not a single-sample fault."""
        return (self.m > 0 and self.lam > lam_threshold * self.scale
                and self.excess_at_zero <= FIT_SIGMAS ** 2 * self.scale)


UNTESTABLE = Verdict(0.0, 0.0, 0.0, 0.0, 0, 0)


def _window(gv, t, dt, tc, half_s, lo_t=-math.inf, hi_t=math.inf):
    """The GNSS epochs (indices) within half_s of tc inside the rows' span and (lo_t, hi_t), and
    the rows [r0, r1) that cover them."""
    t0 = max(tc - half_s, t[0] - dt[0], lo_t)
    t1 = min(tc + half_s, t[-1], hi_t)
    idx = np.arange(np.searchsorted(gv.t, t0, "left"), np.searchsorted(gv.t, t1, "right"))
    if len(idx) == 0:
        return idx, 0, 0
    r0 = int(np.searchsorted(t, gv.t[idx[0]], "left"))  # the first row ending at or after the first epoch
    r1 = min(int(np.searchsorted(t, gv.t[idx[-1]], "left")) + 1, len(t))
    return idx, r0, r1


def _integrator(t, dt, dth, dv, r0, r1, tep, lever):
    te, de = np.ascontiguousarray(t[r0:r1]), np.ascontiguousarray(dt[r0:r1])
    a_th, a_v = np.ascontiguousarray(dth[r0:r1]), np.ascontiguousarray(dv[r0:r1])
    lev = np.asarray(lever, float)
    return lambda b: _integrate(te, de, a_th, a_v, tep, lev, b[:3].copy(), b[3:].copy())


def glrt(t, dt, dth, dv, k, rep_dth, rep_dv, gv: GnssVelocity, lever, half_s, prior_sd, lo_t=-math.inf,
         hi_t=math.inf):
    """The test of row k of the IMU rows (t the row ends, dt their intervals, increments in the
    body axes) against the GNSS velocity: H1 replaces the row's increments by (rep_dth, rep_dv).
    The epochs used lie within half_s of t[k], inside the rows' span and (lo_t, hi_t) (the
    caller's limits: no IMU gap inside); at least one before the row's start and one after its
    end, and more than 3 in all. ``prior_sd`` (6,): the gyro and accelerometer bias sd (rad/s,
    m/s^2, per axis). Returns a :class:`Verdict`."""
    idx, r0, r1 = _window(gv, t, dt, t[k], half_s, lo_t, hi_t)
    m = len(idx)
    if m < 4 or not (gv.t[idx[0]] <= t[k] - dt[k] and gv.t[idx[-1]] >= t[k]):
        return UNTESTABLE
    tep = gv.t[idx]
    x = gv.v[idx] - _gravity_coriolis(gv, idx)
    w = 1.0 / gv.sd[idx] ** 2
    sd = np.asarray(prior_sd, float)
    j0, _, _ = window_fit(x, _integrator(t, dt, dth, dv, r0, r1, tep, lever), w, sd)
    b_th, b_v = dth[r0:r1].copy(), dv[r0:r1].copy()
    b_th[k - r0], b_v[k - r0] = rep_dth, rep_dv
    j1, _, _ = window_fit(x, _integrator(t[r0:r1], dt[r0:r1], b_th, b_v, 0, r1 - r0, tep, lever), w, sd)
    b_th[k - r0], b_v[k - r0] = 2.0 * dth[k] - rep_dth, 2.0 * dv[k] - rep_dv
    j2, _, _ = window_fit(x, _integrator(t[r0:r1], dt[r0:r1], b_th, b_v, 0, r1 - r0, tep, lever), w, sd)
    return Verdict(j0 - j1, j0, j1, j2, 3 * m - N_UNKNOWNS, m)


def whitened_residuals(t, dt, dth, dv, gv: GnssVelocity, lever, half_s, prior_sd, step_s):
    """The whitened residuals of windows centred every step_s along a log (the real-data check
    of the Gaussian assumption): (residual rows (n, 3) scaled to unit variance by the degrees of
    freedom, J / dof per window, the fitted biases (windows, 6))."""
    out, ratio, biases = [], [], []
    sd = np.asarray(prior_sd, float)
    for tc in np.arange(t[0] + half_s, t[-1] - half_s, step_s):
        idx, r0, r1 = _window(gv, t, dt, tc, half_s)
        m = len(idx)
        if m < 4:
            continue
        tep = gv.t[idx]
        x = gv.v[idx] - _gravity_coriolis(gv, idx)
        j, r, b = window_fit(x, _integrator(t, dt, dth, dv, r0, r1, tep, lever), 1.0 / gv.sd[idx] ** 2, sd)
        dof = 3 * m - N_UNKNOWNS
        out.append(r * math.sqrt(3 * m / dof))
        ratio.append(j / dof)
        biases.append(b)
    return (np.vstack(out) if out else np.empty((0, 3))), np.asarray(ratio), np.asarray(biases)
