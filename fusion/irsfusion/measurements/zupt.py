"""Zero-velocity (ZUPT) and zero-angular-rate (ZARU) pseudo-measurements during stationary
periods (ground holds, taxi stops), with their IMU stationarity detector.

Detector (Groves 2013 Sec. 15.3, "zero-velocity updates"; Skog, Handel, Nilsson & Rantakokko
2010, "Zero-velocity detection -- an algorithm evaluation", IEEE T-BME 57(11): the acceleration-
magnitude (MAG) and angular-rate-energy (ARE) detectors): over the window of the W IMU intervals
(``window_s``) ending at an epoch, with f_i = dv_i / dt_i and w_i = dtheta_i / dt_i the raw
specific force and rate,
    ARE:     (1/W) sum |w_i|^2        <  gyro_threshold_dps^2
    MAG:     (1/W) sum (|f_i| - g)^2  <  accel_threshold_mps2^2   (g: local gravity, earth.gravity)
    spread:  max |f_i - f_bar|        <  accel_threshold_mps2     (a changing specific force)
    level:   |(C_nb f_bar)_horizontal| < accel_threshold_mps2     (a steady horizontal acceleration
                                                                   changes |f| only by a^2 / 2g)
and, since a vehicle in uniform straight motion gives the IMU exactly the specific force and
rate of rest (earth rate, transport rate and Coriolis below 3e-2 m/s^2 and 1e-4 rad/s even for an
aircraft in cruise), the navigation solution's speed below ``max_speed_mps``. The thresholds are
on the raw samples, so they scale with the IMU's noise per sample (tactical grade at 100 Hz:
5e-3 m/s^2 and 3.6e-4 rad/s per axis).

ZUPT (every ``interval_s`` while stationary): the true velocity is zero, so
    z = v_ins - 0 = dv,   H[:, VEL] = I,   R = velocity_sd_mps^2 I          (Groves Eq. 15.24)
ZARU (optional, once per window while stationary, so that successive windows are independent):
the true body rate is the earth rate, w_ib^b = C_bn w_ie^n; with the corrected mean rate
w_c = (w_bar - b_hat) / (1 + s_hat) and C~_bn = C_bn (I + [phi x]) the computed attitude,
    z = w_c - C~_bn w_ie^n = db_g + diag(w_bar) ds_g + C_bn [w_ie^n x] phi
    H[:, BG] = I, H[:, SG] = diag(w_bar) (with scale-factor states), H[:, ATT] = C_bn [w_ie^n x],
    R = (ARW^2 / window_s + angular_rate_sd_dph^2) I    (the white rate noise averaged over the
                                                          window, plus residual motion)
Rows are written for phi-convention errors (the filter maps them for psi). Both are off unless
``[filter.zupt] enabled = true``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numba import njit

from .. import earth
from ..attitude import quat_to_mat
from ..levelframe import attitude, earth_rate, lat_h, velocity
from ..units import DEG
from .base import Epoch, Measurement

DPH = DEG / 3600.0  # rad/s per deg/h


@dataclasses.dataclass(frozen=True)
class ZuptConfig:
    """``[filter.zupt]`` of a scenario or run file (datasheet units in the key names)."""

    enabled: bool = False
    window_s: float = 1.0  # detector window
    accel_threshold_mps2: float = 0.05  # RMS of |f| - g, spread of f, horizontal f^n over the window
    gyro_threshold_dps: float = 0.2  # RMS over the window of |w_ib^b|
    max_speed_mps: float = 0.5  # speed of the navigation solution above which no ZUPT applies
    interval_s: float = 0.1  # ZUPT update interval while stationary
    velocity_sd_mps: float = 0.01  # 1-sigma of the zero-velocity pseudo-measurement, per axis
    angular_rate: bool = False  # also apply the zero-angular-rate update (ZARU)
    angular_rate_sd_dph: float = 1.0  # residual rate of the stationary vehicle, 1 sigma per axis

    def validate(self):
        for name in ("window_s", "accel_threshold_mps2", "gyro_threshold_dps", "max_speed_mps", "interval_s",
                     "velocity_sd_mps", "angular_rate_sd_dph"):
            v = getattr(self, name)
            if not v > 0:
                raise ValueError(f"{name} must be > 0, got {v!r}")
        if self.interval_s > self.window_s:
            raise ValueError(f"interval_s ({self.interval_s!r}) must not exceed window_s ({self.window_s!r})")


@njit(cache=True)
def _window_stats(th, dv, dt, tail, rows, w):
    """Statistics over the w intervals ending at each chunk row (interval q ends at row q + 1;
    q < 0 are the previous chunk's last intervals, tail (w-1, 6) of [f, w_ib] per interval):
    [mean |f|, mean |f|^2, mean |w|^2, mean w (3), mean f (3), max |f_i - mean f|] (rows, 10),
    summed in interval order."""
    nt = tail.shape[0]
    out = np.empty((rows.shape[0], 10))
    buf = np.empty((w, 6))
    for j in range(rows.shape[0]):
        for i in range(w):
            q = rows[j] - w + i
            if q >= 0:
                for c in range(3):
                    buf[i, c] = dv[q, c] / dt[q]
                    buf[i, 3 + c] = th[q, c] / dt[q]
            else:
                for c in range(6):
                    buf[i, c] = tail[nt + q, c]
        s0 = s1 = s2 = 0.0
        m = np.zeros(6)
        for i in range(w):
            f2 = buf[i, 0] * buf[i, 0] + buf[i, 1] * buf[i, 1] + buf[i, 2] * buf[i, 2]
            s0 += math.sqrt(f2)
            s1 += f2
            s2 += buf[i, 3] * buf[i, 3] + buf[i, 4] * buf[i, 4] + buf[i, 5] * buf[i, 5]
            for c in range(6):
                m[c] += buf[i, c]
        for c in range(6):
            m[c] /= w
        spread = 0.0
        for i in range(w):
            dx, dy, dz = buf[i, 0] - m[0], buf[i, 1] - m[1], buf[i, 2] - m[2]
            spread = max(spread, math.sqrt(dx * dx + dy * dy + dz * dz))
        out[j, 0], out[j, 1], out[j, 2] = s0 / w, s1 / w, s2 / w
        out[j, 3], out[j, 4], out[j, 5] = m[3], m[4], m[5]
        out[j, 6], out[j, 7], out[j, 8] = m[0], m[1], m[2]
        out[j, 9] = spread
    return out


def _stationary_imu(stats, cfg: ZuptConfig):
    """The tests that need no navigation state: rate energy (ARE) and the spread of the specific
    force about its window mean (a changing specific force: the onset of an acceleration)."""
    return (stats[:, 2] < (cfg.gyro_threshold_dps * DEG) ** 2) & (stats[:, 9] < cfg.accel_threshold_mps2)


def _stationary_at(st, nav, cfg: ZuptConfig) -> bool:
    """The tests at the epoch: the speed gate, MAG with the local gravity, and the horizontal
    part of the window-mean specific force in the navigation frame (a constant horizontal
    acceleration a changes |f| only by a^2 / 2g)."""
    if float(np.linalg.norm(velocity(nav))) > cfg.max_speed_mps:
        return False
    g = float(earth.gravity(*lat_h(nav)))
    if not st[1] - 2.0 * g * st[0] + g * g < cfg.accel_threshold_mps2**2:
        return False
    f_n = quat_to_mat(tuple(attitude(nav))) @ st[6:9]  # level frame (levelframe: either frame)
    return math.hypot(f_n[0], f_n[1]) < cfg.accel_threshold_mps2


class ZeroVelocity(Measurement):
    name = "zupt"
    dim = 3
    nees_epoch = True  # the NEES is also recorded at ZUPT epochs (holds without GPS)

    def __init__(self, layout, cfg: ZuptConfig, rows=None, stats=None):
        self.layout, self.cfg = layout, cfg
        self.rows = np.zeros(0, np.int64) if rows is None else rows
        self.stats = stats

    def measure(self, j: int, ep: Epoch):
        if not _stationary_at(self.stats[j], ep.nav, self.cfg):
            return None
        H = np.zeros((3, self.layout.n))
        H[:, self.layout.VEL] = np.eye(3)
        return np.array(velocity(ep.nav), float), H, np.eye(3) * self.cfg.velocity_sd_mps**2


class ZeroAngularRate(Measurement):
    name = "zaru"
    dim = 3

    def __init__(self, layout, cfg: ZuptConfig, gyro_arw, rows=None, stats=None):
        self.layout, self.cfg = layout, cfg
        self.r = gyro_arw**2 / cfg.window_s + (cfg.angular_rate_sd_dph * DPH) ** 2
        self.rows = np.zeros(0, np.int64) if rows is None else rows
        self.stats = stats

    def measure(self, j: int, ep: Epoch):
        st, nav, lay = self.stats[j], ep.nav, self.layout
        if not _stationary_at(st, nav, self.cfg):
            return None
        w_bar = np.array(st[3:6])
        w_c = w_bar - ep.est[lay.BG]
        if lay.BGM is not None:  # the bias's Gauss-Markov part (state.BGM): sensed bias b_on + b_gm
            w_c = w_c - ep.est[lay.BGM]
        if lay.SG is not None:
            w_c = w_c / (1.0 + ep.est[lay.SG])
        c_bn = quat_to_mat(tuple(attitude(nav))).T
        w_ie = np.array(earth_rate(nav))  # w_ie^L of the computed frame (levelframe)
        H = np.zeros((3, lay.n))
        H[:, lay.BG] = np.eye(3)
        if lay.BGM is not None:  # its window mean taken as its value (the window << its correlation time)
            H[:, lay.BGM] = np.eye(3)
        if lay.SG is not None:
            H[:, lay.SG] = np.diag(w_bar)
        wx = np.array([[0.0, -w_ie[2], w_ie[1]], [w_ie[2], 0.0, -w_ie[0]], [-w_ie[1], w_ie[0], 0.0]])
        H[:, lay.ATT] = c_bn @ wx
        return w_c - c_bn @ w_ie, H, np.eye(3) * self.r


@dataclasses.dataclass(frozen=True)
class ZuptCarry:
    """What the detector carries from one chunk of a run to the next: the window length w and
    update steps (IMU samples), and the raw [f, w_ib] of the last w - 1 intervals."""

    w: int
    steps: int
    tail: np.ndarray


def _config(setup) -> ZuptConfig:
    return getattr(setup.cfg, "zupt", None) or ZuptConfig()


def start(setup, dt) -> ZuptCarry | None:
    """The detector's carry at the start of a run (None when ZUPT is off), its window and
    steps from the median IMU interval."""
    cfg = _config(setup)
    if not cfg.enabled:
        return None
    d = float(np.median(dt)) if len(dt) else 1.0
    w = max(1, int(round(cfg.window_s / d)))
    return ZuptCarry(w, max(1, int(round(cfg.interval_s / d))), np.zeros((0, 6)))


def for_chunk(setup, carry: ZuptCarry | None, row0: int, dtheta, dv, dt):
    """([ZUPT (and ZARU) models], carry after the chunk) of one chunk (run sample index row0 at
    the chunk's row 0); no model when ZUPT is off. Epochs: ZUPT rows on the run's grid every
    ``steps`` samples, ZARU rows every w samples, both once the window is full and where the
    IMU-only tests pass."""
    if carry is None:
        return [], None
    cfg = _config(setup)
    m = dtheta.shape[0]
    rows = np.arange(1, m + 1)
    glob = row0 + rows
    full = glob >= carry.w
    z_rows = rows[full & (glob % carry.steps == 0)]
    a_rows = rows[full & (glob % carry.w == 0)] if cfg.angular_rate else np.zeros(0, np.int64)
    both = np.union1d(z_rows, a_rows).astype(np.int64)
    stats = _window_stats(dtheta, dv, dt, carry.tail, both, carry.w)
    still = _stationary_imu(stats, cfg)
    pick = {int(r): i for i, r in enumerate(both)}

    def sel(rr):
        i = np.array([pick[int(r)] for r in rr], np.int64)
        keep = still[i] if len(i) else np.zeros(0, bool)
        return np.asarray(rr, np.int64)[keep], stats[i[keep]]

    models = [ZeroVelocity(setup.layout, cfg, *sel(z_rows))]
    if cfg.angular_rate:
        models.append(ZeroAngularRate(setup.layout, cfg, setup.noise.gyro_arw, *sel(a_rows)))
    keep = min(carry.w - 1, m)  # the raw [f, w_ib] of the chunk's last w - 1 intervals
    raw = np.column_stack([dv[m - keep:] / dt[m - keep:, None], dtheta[m - keep:] / dt[m - keep:, None]])
    tail = np.concatenate([carry.tail, raw])[-(carry.w - 1):] if carry.w > 1 else np.zeros((0, 6))
    tail = np.ascontiguousarray(tail, float)
    return models, ZuptCarry(carry.w, carry.steps, tail)


def _enabled(cfg) -> bool:
    return bool(getattr(getattr(cfg, "zupt", None), "enabled", False))


from .registry import Sensor  # noqa: E402  (the registry line catalog.SENSORS "zupt")

SENSOR = Sensor("zupt", "imu", for_chunk, _enabled, "filter.zupt.enabled", start=start, frames=("ned", "wander"))
