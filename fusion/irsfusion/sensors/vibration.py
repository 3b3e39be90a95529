"""Road vibration, pothole shocks and braking transients: real motion of the vehicle body about
its smooth trajectory, added to the truth and so seen by every sensor (scenario ``[vibration]``,
off by default; on in ``scenarios/car.toml``).

The motion is a small body perturbation about the generated trajectory: a velocity u^b(t) and
an attitude angle theta^b(t) (body axes), each returning to zero, so the vehicle stays on its
trajectory on average (zero-mean random vibration; shocks whose velocity, displacement and
angle all start and end at zero). Three parts:

* random vibration (engine and road): band-limited Gaussian noise with a flat acceleration PSD
  between ``band_low_hz`` and ``band_high_hz`` (Bendat & Piersol, *Random Data*, 4th ed. 2010,
  Sec. 5.2: band-limited white noise), ``accel_rms_mps2`` and ``gyro_rms_dps`` the RMS per axis
  at speed (road vibration grows with speed: from ``idle_fraction`` of the level at rest to the
  full level at ``full_speed_mps``, a smoothstep envelope). Synthesised in the frequency domain
  (random phases and Gaussian amplitudes on the FFT bins of the band) on a grid fine enough for
  the band, and integrated there (divided by i 2 pi f): u and theta are then enveloped, and the
  IMU increments are their differences, so the motion and the increments agree exactly;
* pothole shocks at random times (Poisson, ``pothole_per_min``): a vertical velocity pulse
  u_z = V hann(t / T) sin(4 pi t / T) (two wheel-hop cycles, T = ``pothole_duration_s``) of
  peak acceleration ``pothole_accel_mps2``, with a pitch pulse of the same form (one cycle, the
  front then the rear axle) of peak rate ``pothole_rate_dps``;
* braking transients (Poisson, ``braking_per_min``): a brake-and-recover surge along body x,
  u_x = -V hann(t / T) sin(2 pi t / T) (T = ``braking_duration_s``) of peak deceleration
  ``braking_accel_mps2``, with the suspension's pitch dive theta_y = -Theta hann(t / T) of
  peak rate ``braking_rate_dps``. (The Hann window makes the pulse, its derivative and, the
  sine being odd about T/2, its integral vanish at both ends: no net velocity, displacement or
  attitude change.)

How it enters (first order in the perturbation; Groves 2013 Sec. 5.4, the specific force of a
body whose attitude is C_b^n (I + [theta x]) and velocity v^n + C_b^n u):

* truth: v^n += C_b^n u, position += C_b^n r (r = integral of u), quat_nb = quat_nb (x)
  q(theta); so the GPS fixes (position, antenna velocity) see the motion too;
* IMU increments over (t_{k-1}, t_k], the perturbed body being C_b^n R(theta):
  dv = R(theta)^T (dv_ideal + u(t_k) - u(t_{k-1}) + (w x u) h) (the kinematic acceleration of
  C_b^n u is C_b^n (du/dt + w x u), and the specific force is resolved in the perturbed axes),
  dtheta = R(theta)^T dtheta_ideal + theta(t_k) - theta(t_{k-1}), theta and u at the interval's
  midpoint.

Neglected: the right-Jacobian term 1/2 theta x d(theta)/dt of the body rate (zero for the
single-axis shocks, below 1e-7 rad/s for the random part), the change of C_b^n during one shock
in the velocity and position mapping (0.6 deg over a 0.1-s shock in a 6-deg/s turn) and the
earth-rate and transport terms of u (below 1e-4 m/s^2). Measured: the ideal IMU's free-inertial
solution follows the vibrating truth (tests/test_imu_transients.py).

Randomness: only the generator passed in (``simulate.STREAMS["vibration"]``, a child of the
scenario's SeedSequence of its own: enabling vibration does not shift the IMU, GPS, baro or
initial-error draws).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .. import attitude, earth
from ..units import DEG

__all__ = ["VibrationConfig", "Perturbation", "perturbation", "apply_to_truth"]


@dataclasses.dataclass(frozen=True)
class VibrationConfig:
    """Scenario ``[vibration]`` (off unless ``enabled``). Levels per axis; rates per minute."""

    enabled: bool = False
    accel_rms_mps2: float = 0.0  # random vibration, RMS specific force per axis, m/s^2
    gyro_rms_dps: float = 0.0  # random vibration, RMS angular rate per axis, deg/s
    band_low_hz: float = 3.0  # flat PSD from ... (body and suspension modes)
    band_high_hz: float = 50.0  # ... to (engine, road texture)
    full_speed_mps: float = 2.0  # the random vibration grows from idle_fraction at rest to its level at this speed
    idle_fraction: float = 0.0  # its fraction at rest (0: engine off while parked, the alignment stays still)
    pothole_per_min: float = 0.0
    pothole_accel_mps2: float = 0.0  # peak vertical acceleration of a shock
    pothole_rate_dps: float = 0.0  # peak pitch rate of a shock
    pothole_duration_s: float = 0.2
    braking_per_min: float = 0.0
    braking_accel_mps2: float = 0.0  # peak deceleration of a brake-and-recover surge
    braking_rate_dps: float = 0.0  # peak pitch rate of its dive
    braking_duration_s: float = 1.5

    def validate(self):
        for k in ("accel_rms_mps2", "gyro_rms_dps", "pothole_per_min", "pothole_accel_mps2", "pothole_rate_dps",
                  "braking_per_min", "braking_accel_mps2", "braking_rate_dps"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{k} must be a finite number >= 0, got {v!r}")
        for k in ("pothole_duration_s", "braking_duration_s"):
            v = getattr(self, k)
            if not (math.isfinite(v) and 0 < v <= 10.0):
                raise ValueError(f"{k} must be within (0, 10] s, got {v!r}")
        if not (math.isfinite(self.full_speed_mps) and self.full_speed_mps > 0):
            raise ValueError(f"full_speed_mps must be > 0, got {self.full_speed_mps!r}")
        if not (0.0 <= self.idle_fraction <= 1.0):
            raise ValueError(f"idle_fraction must be within [0, 1], got {self.idle_fraction!r}")
        if not (0 < self.band_low_hz < self.band_high_hz <= 500.0):
            raise ValueError(f"band_low_hz < band_high_hz within (0, 500] Hz needed, got {self.band_low_hz!r}, "
                             f"{self.band_high_hz!r}")


@dataclasses.dataclass(frozen=True)
class Perturbation:
    """u (n+1, 3) m/s, r (n+1, 3) m, theta (n+1, 3) rad, body axes, at the truth sample times;
    the shock times (s) for the record."""

    u: np.ndarray
    r: np.ndarray
    theta: np.ndarray
    potholes_s: tuple
    brakings_s: tuple


def _band_noise(n, fs, lo, hi, rms, rng, order):
    """(value, integral) (n, 3) of band-limited noise of the given RMS (flat PSD in [lo, hi] Hz)
    on a grid of rate fs, ``order`` integrations of it (0: the noise itself) returned: the
    integrals divided by (i 2 pi f)^order in the frequency domain (exact for the band)."""
    nf = n // 2 + 1
    f = np.fft.rfftfreq(n, 1.0 / fs)
    band = (f >= lo) & (f <= min(hi, fs / 2.0))
    spec = (rng.standard_normal((nf, 3)) + 1j * rng.standard_normal((nf, 3))) * band[:, None]
    x = np.fft.irfft(spec, n, axis=0)
    s = float(np.sqrt(np.mean(x * x)))
    scale = rms / s if s > 0 else 0.0
    out = []
    for o in order:
        sp = spec.copy()
        if o:
            with np.errstate(divide="ignore", invalid="ignore"):
                sp = np.where(band[:, None], sp / (2j * np.pi * f[:, None]) ** o, 0.0)
        out.append(np.fft.irfft(sp, n, axis=0) * scale)
    return out


def _hann_pulse(s, cycles):
    """(p, dp/ds) of hann(s) sin(2 pi cycles s) for s in [0, 1] (0 outside), cycles = 0: hann."""
    inside = (s >= 0.0) & (s <= 1.0)
    h = 0.5 * (1.0 - np.cos(2.0 * np.pi * s))
    dh = np.pi * np.sin(2.0 * np.pi * s)
    if cycles == 0:
        return np.where(inside, h, 0.0), np.where(inside, dh, 0.0)
    w = 2.0 * np.pi * cycles
    return np.where(inside, h * np.sin(w * s), 0.0), np.where(inside, dh * np.sin(w * s) + h * w * np.cos(w * s), 0.0)


def _peak_slope(cycles):
    s = np.linspace(0.0, 1.0, 20001)
    return float(np.max(np.abs(_hann_pulse(s, cycles)[1])))


def _pulse_integral(s, cycles, T):
    """Integral over time of the pulse from its start, at the pulse times s (T times the integral
    over s: trapezoidal on 4001 points of the pulse, interpolated; zero after the pulse, the
    sine's odd symmetry about s = 1/2)."""
    g = np.linspace(0.0, 1.0, 4001)
    p, _ = _hann_pulse(g, cycles)
    c = np.concatenate([[0.0], np.cumsum(0.5 * (p[1:] + p[:-1]) * np.diff(g))]) * T
    return np.interp(s, g, c, left=0.0, right=c[-1])


def perturbation(cfg: VibrationConfig, t, speed, rng: np.random.Generator) -> Perturbation:
    """The body perturbation at the times t (uniform grid): random vibration, and the shocks at
    Poisson times while the vehicle moves (speed > 1 m/s)."""
    n = len(t)
    fs = 1.0 / float(t[1] - t[0])
    m = max(1, int(math.ceil(2.5 * cfg.band_high_hz / fs)))  # internal grid: the band's content exactly
    nn = (n - 1) * m + 1
    u = np.zeros((n, 3))
    r = np.zeros((n, 3))
    th = np.zeros((n, 3))
    if cfg.accel_rms_mps2 > 0 or cfg.gyro_rms_dps > 0:
        tf = t[0] + np.arange(nn) / (fs * m)
        x = np.clip(np.interp(tf, t, speed) / cfg.full_speed_mps, 0.0, 1.0)
        env = (cfg.idle_fraction + (1.0 - cfg.idle_fraction) * x * x * (3.0 - 2.0 * x))[:, None]  # smoothstep
        if cfg.accel_rms_mps2 > 0:
            (uu,) = _band_noise(nn, fs * m, cfg.band_low_hz, cfg.band_high_hz, cfg.accel_rms_mps2, rng, (1,))
            uf = uu * env  # the velocity itself is enveloped: its increments stay exact differences
            rf = np.vstack([np.zeros((1, 3)), np.cumsum(0.5 * (uf[1:] + uf[:-1]), axis=0) / (fs * m)])
            u += uf[::m]
            r += rf[::m]
        if cfg.gyro_rms_dps > 0:
            (tt,) = _band_noise(nn, fs * m, cfg.band_low_hz, cfg.band_high_hz, cfg.gyro_rms_dps * DEG, rng, (1,))
            th += (tt * env)[::m]
    moving = speed > 1.0
    shocks = {}
    for name, rate, T, acc, rate_dps, c_lin, c_ang, axis, sign in (
            ("pothole", cfg.pothole_per_min, cfg.pothole_duration_s, cfg.pothole_accel_mps2, cfg.pothole_rate_dps,
             2, 1, 2, 1.0),
            ("braking", cfg.braking_per_min, cfg.braking_duration_s, cfg.braking_accel_mps2, cfg.braking_rate_dps,
             1, 0, 0, -1.0)):
        times = []
        if rate > 0 and (acc > 0 or rate_dps > 0):
            span = float(t[-1] - t[0])
            k = rng.poisson(rate * span / 60.0)
            cand = np.sort(t[0] + rng.random(k) * span)
            for tc in cand:
                i = int(np.searchsorted(t, tc))
                if i < n and moving[i] and (not times or tc > times[-1] + T) and tc + T < t[-1]:
                    times.append(float(tc))
            for tc in times:
                s = (t - tc) / T
                sel = (s >= -0.01) & (s <= 1.01)
                if not sel.any():  # a shock between two samples of a low-rate grid: no sample sees it
                    continue
                ss = s[sel]
                if acc > 0:  # velocity pulse V p(s): acceleration V p'(s) / T, peak acc
                    V = acc * T / _peak_slope(c_lin)
                    p, _ = _hann_pulse(ss, c_lin)
                    u[sel, axis] += sign * V * p
                    r[sel, axis] += sign * V * _pulse_integral(ss, c_lin, T)
                if rate_dps > 0:  # angle pulse Theta p(s): rate Theta p'(s) / T
                    Th = rate_dps * DEG * T / _peak_slope(c_ang)
                    p, _ = _hann_pulse(ss, c_ang)
                    th[sel, 1] += sign * Th * p
        shocks[name] = tuple(times)
    return Perturbation(u, r, th, shocks["pothole"], shocks["braking"])


def apply_to_truth(truth, pert: Perturbation):
    """The truth with the perturbation (module docstring): position, velocity, attitude and the
    ideal increments."""
    C = attitude.quat_to_mat_batch(truth.quat_nb)  # (n+1, 3, 3) C_b^n
    dvn = np.einsum("kij,kj->ki", C, pert.u)
    drn = np.einsum("kij,kj->ki", C, pert.r)
    m_r, n_r = earth.radii(truth.lat)
    lat = truth.lat + drn[:, 0] / (m_r + truth.alt)
    lon = truth.lon + drn[:, 1] / ((n_r + truth.alt) * np.cos(truth.lat))
    alt = truth.alt - drn[:, 2]
    dq = np.array([attitude.rotvec_to_quat(*x) for x in pert.theta])
    # rows as tuples: quat_mult's one compiled signature (the kernels' call), not a second for arrays
    q = np.array([attitude.quat_mult(tuple(a), tuple(b)) for a, b in zip(truth.quat_nb, dq)])
    rpy = attitude.quat_to_euler_batch(q)
    h = float(truth.dt)
    w = truth.dtheta / h
    um = 0.5 * (pert.u[1:] + pert.u[:-1])
    thm = 0.5 * (pert.theta[1:] + pert.theta[:-1])
    # the body rate of C_b^n R(theta): R^T w + d(theta)/dt (the right-Jacobian term 1/2 theta x
    # d(theta)/dt is zero for the single-axis shocks and below 1e-7 rad/s for the random part)
    dth = _rotate_back(thm, truth.dtheta) + np.diff(pert.theta, axis=0)
    dv = _rotate_back(thm, truth.dv + np.diff(pert.u, axis=0) + np.cross(w, um) * h)
    return dataclasses.replace(truth, lat=lat, lon=lon, alt=alt, vel_n=truth.vel_n + dvn, quat_nb=q, rpy=rpy,
                               dtheta=dth, dv=dv)


def _rotate_back(theta, v):
    """R(theta)^T v row by row, R = exp([theta x]) (Rodrigues' formula of the rotation vector,
    Groves 2013 Sec. 2.2.3; R^T = R(-theta))."""
    a = np.linalg.norm(theta, axis=1, keepdims=True)
    k = np.divide(theta, a, out=np.zeros_like(theta), where=a > 0)
    c, s = np.cos(a), np.sin(a)
    return v * c - np.cross(k, v) * s + k * np.sum(k * v, axis=1, keepdims=True) * (1.0 - c)
