"""IMU-to-vehicle mounting (boresight) angles for the land-vehicle measurements (NHC, odometer):
the IMU body frame b is rotated against the vehicle frame v (x forward along the wheels' track,
z down) by the boresight roll, pitch, yaw a = (r, p, y), ZYX as every attitude of the package:

    C_b^v(a) = Rz(y) Ry(p) Rx(r)     (:func:`irsfusion.attitude.euler_to_mat`; C_b^n = C_v^n C_b^v)

The non-holonomic constraint and the odometer hold in the vehicle frame (Groves 2013 Sec. 16.3:
the installation angles of the odometer / NHC; the mounting states of the KF-GINS-style
GNSS/INS/odometer filters): v^v = C_b^v v^b. ``[filter.mounting] enabled = true`` adds
the state block MOUNT (3 random constants, rad) with the prior ``angles_deg`` and its 1-sigma
``sd_deg``; the estimate is a^ = angles + est[MOUNT] and the state the remaining error
da = a - a^ (true - estimate, like every sensor-error state: fed back by est += da). Then
    C_b^v(a^) = C_b^v(a - da) = C_b^v(a) - sum_i (dC/da_i) da_i + O(da^2)
so a measurement formed with C^ = C_b^v(a^) gets the columns
    H[:, MOUNT_i] = -(dC/da_i v^b)[rows]     (:func:`mount_columns`)
with dC/dr = C [e_x x], dC/dp = Rz Ry [e_y x] Rx, dC/dy = [e_z x] C (the derivative of a
rotation about an axis e: R'(t) = [e x] R = R [e x]).

Observability (stated, not hidden): NHC and odometer constrain the direction of the vehicle's x
axis in the body frame (2 degrees of freedom: the boresight pitch and yaw, through the lateral
and vertical body velocity v_y, v_z = V * angle). A rotation of the IMU about the vehicle's
forward axis leaves that direction, and so every NHC and odometer measurement, unchanged to first
order, whatever the vehicle does: the boresight roll enters only through its product with the
other two angles (15 m/s x 2 deg of yaw gives 0.5 m/s per rad of roll), and there it competes with
what the constraint does not model (side-slip, the IMU's offset from the rear axle, w x l, in
turns). On the real rtkexplorer drive an estimated roll wandered 1.9 deg from its prior on those.
So by default the roll is held at its prior (``estimate_roll = false``: its column of H is zero,
its estimate stays ``angles_deg[0]`` and its sd ``sd_deg[0]``; the state stays in the layout, so
that ``estimate_roll = true`` gives the exact Jacobian for a vehicle model that makes the roll
observable). ``summary.json`` ``mounting`` reports each angle's sd next to its prior sd.

Off by default: without ``[filter.mounting]`` the layout has no MOUNT block and the measurements
are formed as before (the identity, not applied), so every output is unchanged.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..attitude import euler_to_mat
from ..state import MOUNT
from ..units import DEG

__all__ = ["MountingConfig", "mounting_config", "blocks_of", "c_bv", "c_bv_partials", "estimate", "mount_columns"]


@dataclasses.dataclass(frozen=True)
class MountingConfig:
    """``[filter.mounting]`` of a scenario or run file: the prior of the IMU's boresight
    against the vehicle (roll, pitch, yaw, deg, ZYX: C_b^v) and its 1-sigma per angle."""

    enabled: bool = False
    angles_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    sd_deg: tuple[float, float, float] = (2.0, 2.0, 2.0)
    estimate_roll: bool = False  # the roll is unobservable from NHC and odometer: held at its prior (docstring)

    def validate(self):
        if len(self.angles_deg) != 3 or not all(math.isfinite(x) and abs(x) <= 45.0 for x in self.angles_deg):
            raise ValueError(f"angles_deg must be 3 finite angles within +-45 deg (roll, pitch, yaw), "
                             f"got {list(self.angles_deg)!r}")
        if len(self.sd_deg) != 3 or not all(math.isfinite(x) and 0.0 < x <= 30.0 for x in self.sd_deg):
            raise ValueError(f"sd_deg must be 3 finite sigmas in (0, 30] deg (roll, pitch, yaw), "
                             f"got {list(self.sd_deg)!r}")

    @property
    def angles(self) -> np.ndarray:
        """The prior angles, rad."""
        return np.asarray(self.angles_deg, float) * DEG

    @property
    def sd(self) -> np.ndarray:
        """The prior 1-sigma, rad."""
        return np.asarray(self.sd_deg, float) * DEG


def mounting_config(cfg) -> MountingConfig:
    """The ``[filter.mounting]`` of a FilterConfig (the default, off, when it has none)."""
    return getattr(cfg, "mounting", None) or MountingConfig()


def blocks_of(cfg) -> tuple:
    """The state blocks the mounting contributes to a filter of config ``cfg``."""
    return (MOUNT,) if mounting_config(cfg).enabled else ()


def c_bv(a) -> np.ndarray:
    """C_b^v = Rz(y) Ry(p) Rx(r) of the boresight a = (r, p, y) rad (module docstring)."""
    return euler_to_mat(float(a[0]), float(a[1]), float(a[2]))


def c_bv_partials(a) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(dC/dr, dC/dp, dC/dy) of C_b^v(a) (module docstring; checked against finite differences
    in tests/test_mounting.py)."""
    r, p, y = (float(v) for v in a)
    ex, ey, ez = (np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]),
                  np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [-1.0, 0.0, 0.0]]),
                  np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]]))
    c = c_bv(a)
    rz_ry = euler_to_mat(0.0, p, y)  # Rz(y) Ry(p)
    rx = euler_to_mat(r, 0.0, 0.0)
    return c @ ex, rz_ry @ ey @ rx, ez @ c


def estimate(layout, cfg, est) -> np.ndarray | None:
    """The boresight estimate a^ = prior + est[MOUNT] (rad), or None without the MOUNT block
    (no mounting: the measurements use the body axes as the vehicle's)."""
    if layout.MOUNT is None:
        return None
    return mounting_config(cfg).angles + np.asarray(est[layout.MOUNT], float)


def mount_columns(H, layout, a_hat, v_b, rows, estimate_roll=False):
    """Write H[:, MOUNT] = -(dC/da_i v^b)[rows] (module docstring) for the vehicle-frame
    components ``rows`` of C_b^v(a^) v^b; v_b (3,) the body-frame velocity the row is formed
    with; the roll column stays zero unless ``estimate_roll`` (the roll held at its prior)."""
    for i, dc in enumerate(c_bv_partials(a_hat)):
        if i > 0 or estimate_roll:
            H[:, layout.MOUNT.start + i] = -(dc @ v_b)[rows]
