"""Sensor-to-body axes remapping."""

from __future__ import annotations

import dataclasses
import re

import numpy as np


_AXIS_RE = re.compile(r"^\s*([+-]?)\s*([xyz])\s*$", re.IGNORECASE)


def _axes_matrix(axes) -> np.ndarray:
    return (axes if isinstance(axes, AxesMapping) else AxesMapping(tuple(axes))).mat_bs


@dataclasses.dataclass(frozen=True)
class AxesMapping:
    """Which sensor axis each body (FRD) axis is: ``("y", "x", "-z")`` means body_x = sensor_y,
    body_y = sensor_x, body_z = -sensor_z (a sensor mounted x-right, y-forward, z-up). Must be a
    proper rotation (det = +1); a reflection or a repeated axis is a ValueError."""

    axes: tuple[str, str, str] = ("x", "y", "z")

    def __post_init__(self):
        axes = self.axes
        if isinstance(axes, str) or len(axes) != 3:
            raise ValueError(f"axes mapping {axes!r}: give three axis names such as ('y', 'x', '-z')")
        m = np.zeros((3, 3))
        for i, a in enumerate(axes):
            hit = _AXIS_RE.match(a) if isinstance(a, str) else None
            if hit is None:
                raise ValueError(f"axes mapping {tuple(axes)!r}: body {'xyz'[i]} = {a!r} is not one of x, y, z, -x, -y, -z")
            j = "xyz".index(hit.group(2).lower())
            if m[:, j].any():
                raise ValueError(f"axes mapping {tuple(axes)!r}: sensor axis {'xyz'[j]} is used twice")
            m[i, j] = -1.0 if hit.group(1) == "-" else 1.0
        if np.linalg.det(m) < 0:
            raise ValueError(
                f"axes mapping {tuple(axes)!r} is a reflection (det = -1), not a rotation: one sign is wrong or the "
                "sensor frame is left-handed (flip the sign of one axis)"
            )
        object.__setattr__(self, "_m", m)

    @property
    def mat_bs(self) -> np.ndarray:
        """Projection from sensor to body axes: vec_b = mat_bs @ vec_s."""
        return self._m.copy()


def remap_axes(vec_sensor, mapping) -> np.ndarray:
    """Sensor-axes vectors (3,) or (n, 3) resolved in body axes; ``mapping`` an AxesMapping
    or three strings."""
    v = np.asarray(vec_sensor, float)
    if v.shape[-1] != 3:
        raise ValueError(f"remap_axes: expected vectors of 3 components, got shape {v.shape}")
    return v @ _axes_matrix(mapping).T
