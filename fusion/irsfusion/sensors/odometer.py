"""Simulated odometer / wheel-speed log of a land vehicle: the forward speed of the odometer
point with a scale-factor error and white noise (Groves 2013 Sec. 6.3: s = (1 + k) v_o,x + w,
v_o^b = C_bn v^n + w_eb^b x l_o; with the IMU mounted at a boresight against the vehicle,
s = (1 + k) (C_b^v v_o^b)_x, measurements/mounting), the table :mod:`irsfusion.measurements.odometer` reads
(``t_s, speed_mps``)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from .. import earth
from ..columns import ODOMETER_COLUMNS

__all__ = ["simulate_odometer"]


def simulate_odometer(truth, rng: np.random.Generator, rate_hz: float = 10.0, sd_mps: float = 0.05,
                      scale_factor: float = 0.0, lever_arm_m=(0.0, 0.0, 0.0),
                      mounting_deg=(0.0, 0.0, 0.0)) -> pd.DataFrame:
    """Odometer readings at ``rate_hz`` on the truth's sample times (t > t[0]): ``truth`` a
    :class:`irsfusion.trajectory.Truth`, ``scale_factor`` k (ratio), ``sd_mps`` the white noise,
    ``lever_arm_m`` the odometer point from the IMU in body axes. The body rate over the earth
    is the ideal gyro increment of the interval ending at the sample over its length, minus the
    earth rate (transport rate neglected, < 3e-6 rad/s at 15 m/s). ``mounting_deg`` the IMU's
    boresight against the vehicle (roll, pitch, yaw; the truth's attitude is the IMU's,
    :func:`irsfusion.trajectory.mount_imu`): the speed is the vehicle-frame forward one."""
    from ..attitude import euler_to_mat, quat_to_mat

    t = np.asarray(truth.t, float)
    step = max(1, int(round(1.0 / (rate_hz * float(np.median(np.diff(t)))))))
    rows = np.arange(step, len(t), step)
    lever = np.asarray(lever_arm_m, float)
    speed = np.empty(len(rows))
    c_bv = euler_to_mat(*np.radians(np.asarray(mounting_deg, float))) if any(mounting_deg) else None
    for i, k in enumerate(rows):
        c_bn = quat_to_mat(tuple(truth.quat_nb[k])).T
        w_eb = truth.dtheta[k - 1] / (t[k] - t[k - 1]) - c_bn @ np.array(earth.omega_ie_n(truth.lat[k]))
        v_o = c_bn @ truth.vel_n[k] + np.cross(w_eb, lever)
        speed[i] = (v_o if c_bv is None else c_bv @ v_o)[0]
    meas = (1.0 + scale_factor) * speed + sd_mps * rng.standard_normal(len(rows))
    return pd.DataFrame({ODOMETER_COLUMNS[0]: t[rows], ODOMETER_COLUMNS[1]: meas})
