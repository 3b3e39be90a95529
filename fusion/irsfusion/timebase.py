"""Time conventions shared by the filter, its evaluation and the covariance analysis.

* Epoch rule: a measurement time-tagged t_m belongs to the IMU sample at or just after it,
  ``k = searchsorted(t, t_m - EPOCH_TOL_S)`` (row k of the navigation solution is the state at
  t[k], the end of IMU interval k; README "time index"). The tolerance makes a measurement
  tagged a rounding error after a sample still belong to that sample.
* Outage membership: a GPS outage (start, duration) removes the fixes with
  start <= t < start + duration (half-open: the fix at the end time is the first one back).
"""

from __future__ import annotations

import numpy as np

__all__ = ["EPOCH_TOL_S", "epoch_index", "in_outages"]

EPOCH_TOL_S = 1e-9  # s: a time tag this close after a sample belongs to it


def epoch_index(t, t_meas):
    """Index of the sample of the increasing times ``t`` at or just after each ``t_meas``
    (len(t) when after the last sample): the epoch rule of the module docstring."""
    return np.searchsorted(t, np.asarray(t_meas, float) - EPOCH_TOL_S)


def in_outages(t, outages) -> np.ndarray:
    """Boolean mask of the times ``t`` inside any outage window (start, duration): [s, s + d)."""
    t = np.asarray(t, float)
    out = np.zeros(t.shape, bool)
    for start, dur in outages:
        out |= (t >= start) & (t < start + dur)
    return out
