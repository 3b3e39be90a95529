"""Odometer / wheel-speed aiding of a land vehicle: a recorded forward-speed log (``t_s,
speed_mps``, :data:`irsfusion.columns.ODOMETER_COLUMNS`) applied as a measurement of the INS
velocity along the body x axis at the odometer (Groves 2013 Sec. 16.3, INS/odometer integration;
the odometer itself Sec. 6.3).

The odometer reports the forward speed of its own point o (the rear-axle centre, or the
wheel), ``lever_arm_m`` l_o from the IMU in body axes, with a scale-factor error k (the rolling
radius assumed against the true one):
    s = (1 + k) e_x^T v_o^b + w,     v_o^b = C_bn v^n + w_eb^b x l_o        (Groves Eq. 6.18 form)
With the accumulated estimate k^ of k (``est[ODO]``, 0 without the state), the corrected speed is
s_c = s / (1 + k^) = (1 + dk / (1 + k^)) v_o,x + w', dk = k - k^ the remaining scale-factor
error (true - estimate, like every sensor-error state: fed back by est += dk). The innovation
(package convention: INS-predicted minus measured):
    z = e_x^T (C~_bn v~^n + w_eb x l_o) - s_c
with the computed C~_bn = C_bn (I + [phi x]) and v~^n = v^n + dv (phi convention, as the NHC in
:mod:`.nhc`), to first order
    z = e_x^T C_bn dv - e_x^T C_bn [v^n x] phi - v_o,x dk / (1 + k^) + w'
    H[0, VEL] = (C_bn)_x,  H[0, ATT] = -(C_bn [v^n x])_x,  H[0, ODO] = -v~_o,x / (1 + k^)
(v_o,x taken at the INS's prediction, not at the reading s_c: the reading's noise in H would
correlate with the innovation and walk the scale factor at standstill),
    R = (sd_mps / (1 + k^))^2
(the rate-error and lever-arm-rate terms of w_eb x l_o are left out of H: a metre lever arm at a
1-deg/h rate error gives 5e-6 m/s). w_eb = the last corrected gyro rate minus the earth rate, as
for the GPS velocity (:mod:`.gps`). A reading is applied at the IMU sample at or just after its
stamp; the speed change over that offset (below one IMU interval: 0.03 m/s at 100 Hz and 3 m/s^2)
is not compensated. Wheel slip and skid appear as innovations beyond the gate and are rejected.
The scale-factor state (``scale_factor_states = true``) is a random constant started at
``scale_factor_sd_ppm``. Off unless ``[filter.odometer] enabled = true``.

With the mounting states (``[filter.mounting]``, :mod:`.mounting`) the odometer measures the
forward speed in the vehicle frame, s = (1 + k) e_x^T C_b^v v_o^b + w, and the row is formed with
the estimated boresight C^_bv: H[0, VEL] = (C^_bv C_bn)_x, H[0, ATT] = -(C^_bv C_bn [v^n x])_x,
H[0, ODO] = -(C^_bv v~_o^b)_x / (1 + k^), H[0, MOUNT_i] = -(dC_bv/da_i v~_o^b)_x (the forward
speed changes by V (1 - cos a) only, second order in the angles: the yaw column is minus the
vehicle-frame lateral velocity of the odometer point, zero where the NHC holds, so the odometer
hardly sees the boresight; its pitch and yaw come from the NHC).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..attitude import quat_to_mat
from ..checks import check_lever_arm
from ..levelframe import attitude, earth_rate, velocity
from ..state import ODO
from ..units import PPM
from . import mounting
from .base import Epoch, Measurement, epoch_rows

__all__ = ["OdometerConfig", "Odometer", "odometer_for_chunk", "odometer_row"]


@dataclasses.dataclass(frozen=True)
class OdometerConfig:
    """``[filter.odometer]`` of a scenario or run file."""

    enabled: bool = False
    sd_mps: float = 0.05  # 1-sigma white noise of one speed reading
    lever_arm_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # the odometer point from the IMU, body x y z
    scale_factor_states: bool = False  # estimate the odometer scale factor (a state block ODO)
    scale_factor_sd_ppm: float = 10000.0  # its initial 1-sigma (1 %: a tyre's radius to 3 mm)

    def validate(self):
        if not (math.isfinite(self.sd_mps) and self.sd_mps > 0):
            raise ValueError(f"sd_mps must be a finite number > 0, got {self.sd_mps!r}")
        if not (math.isfinite(self.scale_factor_sd_ppm) and self.scale_factor_sd_ppm > 0):
            raise ValueError(f"scale_factor_sd_ppm must be a finite number > 0, got {self.scale_factor_sd_ppm!r}")
        if not all(math.isfinite(x) for x in self.lever_arm_m):
            raise ValueError(f"lever_arm_m must be finite, got {list(self.lever_arm_m)!r}")
        check_lever_arm(self.lever_arm_m)

    @property
    def scale_factor_sd(self) -> float:
        """The initial scale-factor sigma, as a ratio."""
        return self.scale_factor_sd_ppm * PPM


def odometer_config(cfg) -> OdometerConfig:
    """The ``[filter.odometer]`` of a FilterConfig (the default when it has none)."""
    return getattr(cfg, "odometer", None) or OdometerConfig()


def blocks_of(cfg) -> tuple:
    """The state blocks the odometer contributes to a filter of config ``cfg``."""
    o = odometer_config(cfg)
    return (ODO,) if o.enabled and o.scale_factor_states else ()


def odometer_row(nav, w_eb, lever_b, speed, k_hat, layout, a_hat=None, estimate_roll=False):
    """(z, H (1, n)) of one reading (module docstring): nav (10,) the NED navigation state,
    w_eb (3,) rad/s, lever_b (3,) m, speed the measured forward speed (m/s), k_hat the scale
    factor estimate, a_hat the estimated boresight (rad, :mod:`.mounting`; None: none, the body
    axes are the vehicle's), estimate_roll: the boresight roll's column too (else held)."""
    v_n = np.asarray(velocity(nav), float)  # level frame L (levelframe: either frame)
    c_bn = quat_to_mat(tuple(attitude(nav))).T
    v_o = c_bn @ v_n + np.cross(w_eb, lever_b)  # velocity of the odometer point, body axes
    s_c = speed / (1.0 + k_hat)
    vx = np.array([[0.0, -v_n[2], v_n[1]], [v_n[2], 0.0, -v_n[0]], [-v_n[1], v_n[0], 0.0]])
    H = np.zeros((1, layout.n))
    if a_hat is not None:  # the vehicle frame (module docstring)
        v_ob = v_o
        c_bv = mounting.c_bv(a_hat)
        c_bn, v_o = c_bv @ c_bn, c_bv @ v_ob  # from here C^_bv C_bn and v_o^v: the rows below unchanged
        mounting.mount_columns(H, layout, a_hat, v_ob, slice(0, 1), estimate_roll)
    H[0, layout.VEL] = c_bn[0]
    H[0, layout.ATT] = -(c_bn @ vx)[0]
    if layout.ODO is not None:
        H[0, layout.ODO] = -v_o[0] / (1.0 + k_hat)  # d s_c / d dk = v_o,x / (1 + k^), at the INS's v_o,x
    return np.array([v_o[0] - s_c]), H


class Odometer(Measurement):
    name = "odo"
    dim = 1

    def __init__(self, layout, cfg: OdometerConfig, rows=None, speed=None, filter_cfg=None):
        self.layout, self.cfg, self.filter_cfg = layout, cfg, filter_cfg
        self.lever = np.asarray(cfg.lever_arm_m, float)
        self.blocks = ((ODO,) if layout.ODO is not None else ()) + ((mounting.MOUNT,) if layout.MOUNT is not None else ())
        self.rows = np.zeros(0, np.int64) if rows is None else np.asarray(rows, np.int64)
        self.speed = np.zeros(0) if speed is None else np.asarray(speed, float)

    def measure(self, j: int, ep: Epoch):
        nav, lay = ep.nav, self.layout
        c_bn = quat_to_mat(tuple(attitude(nav))).T
        # body rate over the earth (GPS velocity's w_eb, measurements/gps): transport rate neglected
        w_eb = ep.prev[:3] / ep.dt_prev - c_bn @ np.array(earth_rate(nav))
        k_hat = float(ep.est[lay.ODO][0]) if lay.ODO is not None else 0.0
        a_hat = mounting.estimate(lay, self.filter_cfg, ep.est)
        z, H = odometer_row(nav, w_eb, self.lever, self.speed[j], k_hat, lay, a_hat,
                            mounting.mounting_config(self.filter_cfg).estimate_roll)
        return z, H, np.array([[(self.cfg.sd_mps / (1.0 + k_hat)) ** 2]])


def odometer_for_chunk(setup, t, table) -> Odometer:
    """The odometer model with the epochs of an odometer table (t_s, speed_mps) on the chunk's
    sample times t (a reading at or before t[0] precedes the chunk)."""
    cfg = odometer_config(setup.cfg)
    if table is None or not len(table):
        return Odometer(setup.layout, cfg, filter_cfg=setup.cfg)
    idx, _, ok = epoch_rows(t, table["t_s"].to_numpy())
    s = table["speed_mps"].to_numpy(float)[ok]
    later = idx > 0
    return Odometer(setup.layout, cfg, idx[later], s[later], setup.cfg)


def _enabled(cfg) -> bool:
    return odometer_config(cfg).enabled


def _load(path):
    from ..logs.tables import load_odometer

    return load_odometer(path)


@dataclasses.dataclass(frozen=True)
class OdometerSection:
    """Run-file table ``[odometer]`` (``run_section``; also
    ``irsfusion.recorded.runfile.OdometerSection``)."""

    time_offset_s: float = 0.0  # added to the odometer log's t_s

    def validate(self):
        if not math.isfinite(self.time_offset_s):
            raise ValueError(f"time_offset_s must be finite, got {self.time_offset_s!r}")


from ..columns import ODOMETER_COLUMNS  # noqa: E402
from .registry import Sensor  # noqa: E402  (the registry line catalog.SENSORS "odometer")

from ..sensors import odometer as _sim  # noqa: E402

SENSOR = Sensor("odometer", "table", lambda setup, t, table: [odometer_for_chunk(setup, t, table)], _enabled,
                "filter.odometer.enabled", frames=("ned", "wander"), section=_sim.OdometerSim,
                epochs=_sim.odometer_epochs, draw=_sim.odometer_draws, readings=_sim.odometer_readings, columns=ODOMETER_COLUMNS, load=_load,
                run_section=OdometerSection)
