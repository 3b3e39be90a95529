"""The one adapter between irsfusion and filterpy's Kalman algebra.

filterpy's functional ``filterpy.kalman.update`` (Joseph form) does the algebra; this module
checks every shape first (filterpy 2.0.0's ``KalmanFilter.update(z, H=H)`` with a 1-D ``z``
silently broadcasts a 15-vector state to 15x3 -- the class is not used here), computes the
innovation and its covariance for gating and NIS, and returns new arrays (no hidden state).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from filterpy.kalman import update as _filterpy_update
from numba import njit


@dataclasses.dataclass(frozen=True)
class Innovation:
    y: np.ndarray  # innovation z - H x
    S: np.ndarray  # its covariance H P H^T + R
    nis: float  # y^T S^-1 y (Bar-Shalom et al. 2001, Eq. 5.4.2-3)
    accepted: bool


def _check(x, P, z, R, H):
    n = x.shape[0]
    if x.ndim != 1:
        raise ValueError(f"state must be 1-D, got shape {x.shape}")
    if P.shape != (n, n):
        raise ValueError(f"P must be {n}x{n}, got {P.shape}")
    if z.ndim != 1:
        raise ValueError(f"z must be 1-D, got shape {z.shape}")
    m = z.shape[0]
    if H.shape != (m, n):
        raise ValueError(f"H must be {m}x{n}, got {H.shape}")
    if R.shape != (m, m):
        raise ValueError(f"R must be {m}x{m}, got {R.shape}")


def gate_threshold(m: int, probability: float) -> float:
    """Chi-square innovation gate for an m-dimensional measurement: the chi-square(m) quantile of
    ``probability``, chi2.ppf(p, m) = 2 gammaincinv(m / 2, p) (the form scipy.stats uses, equal
    bit for bit; scipy.special alone keeps scipy.stats out of every command's start)."""
    from scipy.special import gammaincinv

    return float(2.0 * gammaincinv(m / 2.0, probability))


def innovation(x, P, z, R, H, threshold=np.inf) -> Innovation:
    """Innovation y = z - H x, its covariance S = H P H^T + R and NIS = y^T S^-1 y, with the
    chi-square gate (compiled: it runs at every measurement)."""
    x, P, z, R, H = (np.ascontiguousarray(a, float) for a in (x, P, z, R, H))
    _check(x, P, z, R, H)
    y, S, nis = _innovation_kernel(x, P, z, R, H)
    return Innovation(y, S, nis, bool(nis <= threshold))


@njit(cache=True)
def _innovation_kernel(x, P, z, R, H):
    y = z - H @ x
    S = H @ P @ H.T + R
    return y, S, float(y @ np.linalg.solve(S, y))


def correct(x, P, z, R, H):
    """Measurement update by filterpy (Joseph form). Returns (x_new, P_new)."""
    x, P, z, R, H = (np.asarray(a, float) for a in (x, P, z, R, H))
    _check(x, P, z, R, H)
    xn, Pn = _filterpy_update(x, P, z, R, H)
    xn = np.asarray(xn, float)
    if xn.shape != x.shape or Pn.shape != P.shape:  # guard against filterpy broadcasting
        raise RuntimeError(f"filterpy returned state {xn.shape} / covariance {Pn.shape}, expected {x.shape} / {P.shape}")
    return xn, 0.5 * (Pn + Pn.T)


def update_rows(x, P, z, R, H):
    """The one filterpy update of a stacked epoch (:mod:`irsfusion.measurements.stacked`) on
    arrays built by the compiled kernels (float64, the shapes of :func:`_check`, checked by the
    kernels' construction). Returns (x_new, P_new) with P_new not yet symmetrized (the caller's
    compiled feedback does it: :func:`irsfusion.filtercore.epoch_feedback`)."""
    xn, Pn = _filterpy_update(x, P, z, R, H)
    if xn.shape != x.shape or Pn.shape != P.shape:  # guard against filterpy broadcasting
        raise RuntimeError(f"filterpy returned state {xn.shape} / covariance {Pn.shape}, expected {x.shape} / {P.shape}")
    return xn, Pn
