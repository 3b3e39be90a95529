"""Navigation errors against truth and their summary figures (RMS, max, final, drift, CEP)."""

from __future__ import annotations

import numpy as np

from . import attitude, earth
from .units import NMI



def nav_errors(nav: np.ndarray, lat, lon, alt, vel_n, quat_nb) -> dict[str, np.ndarray]:
    """Errors computed - true (SI): position NED metres (radii at the true position), NED
    velocity, Euler-angle differences (rad, wrapped), and the small-angle attitude error phi (n)."""
    dn, de, dd = earth.local_ned_offset(nav[:, 0], nav[:, 1], nav[:, 2], lat, lon, alt)
    # longitude wrap for flights crossing +-180 deg
    _, nrad = earth.radii(np.require(lat, float, "C"))  # NumPy for arrays (earth: register_jitable)
    dlon = (nav[:, 1] - lon + np.pi) % (2 * np.pi) - np.pi
    de = dlon * (nrad + alt) * np.cos(lat)
    dvel = nav[:, 3:6] - vel_n
    phi, deul = attitude.attitude_error(nav[:, 6:10], quat_nb)
    return {"pos": np.stack([dn, de, dd], -1), "vel": dvel, "euler": deul, "phi": phi}


def _stats(x: np.ndarray) -> dict[str, float]:
    x = np.asarray(x, float)
    return {"rms": float(np.sqrt(np.mean(x * x))), "max": float(np.max(np.abs(x))), "final": float(abs(x[-1]))}


def summarize(t: np.ndarray, err: dict[str, np.ndarray]) -> dict:
    """Summary figures of one run. ``drift_nmi_per_h`` is the horizontal (radial) error at the end
    of the run divided by the run time (the 'radial error rate' used to grade free inertial
    systems, e.g. 1 NM/h for a navigation-grade INS; Titterton & Weston Sec. 1.1)."""
    hor = np.hypot(err["pos"][:, 0], err["pos"][:, 1])
    ver = err["pos"][:, 2]
    vel = np.linalg.norm(err["vel"], axis=1)
    att = np.degrees(np.linalg.norm(err["phi"], axis=1))
    hours = (t[-1] - t[0]) / 3600.0
    out = {
        "horizontal_error_m": _stats(hor),
        "vertical_error_m": _stats(ver),
        "velocity_error_mps": _stats(vel),
        "attitude_error_deg": _stats(att),
        "drift_nmi_per_h": float(hor[-1] / NMI / hours) if hours > 0 else 0.0,
        "cep50_m": float(np.percentile(hor, 50)),
        "r95_m": float(np.percentile(hor, 95)),
        "duration_s": float(t[-1] - t[0]),
    }
    return out


def component_table(err: dict[str, np.ndarray]) -> dict[str, dict[str, float]]:
    """Per-component RMS / max / final (north, east, down, horizontal, vertical, N/E/D velocity,
    roll, pitch, yaw) in output units."""
    pos, vel, eul = err["pos"], err["vel"], np.degrees(err["euler"])
    cols = {
        "north_m": pos[:, 0], "east_m": pos[:, 1], "down_m": pos[:, 2],
        "horizontal_m": np.hypot(pos[:, 0], pos[:, 1]), "vertical_m": pos[:, 2],
        "vn_mps": vel[:, 0], "ve_mps": vel[:, 1], "vd_mps": vel[:, 2],
        "roll_deg": eul[:, 0], "pitch_deg": eul[:, 1], "yaw_deg": eul[:, 2],
    }
    return {k: _stats(v) for k, v in cols.items()}
