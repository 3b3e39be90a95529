"""The central-difference check of the tight GNSS rows (measurements.gnss_tight), shared by the
NED, wander and two-system tests (tests/test_gnss_tight.py, tests/test_gnss_isb.py)."""

from __future__ import annotations

import numpy as np


def assert_rows_match_central_differences(tight, nav, est, lay, prev, H, inject, sensor_steps):
    """H (pseudorange and pseudorange-rate rows) against central differences of z over every
    state with a step: the navigation errors through ``inject(nav, dx)`` (the frame's error
    injection: computed - true; steps 1 m, 1 cm/s, 0.1 mrad), the sensor states of
    ``sensor_steps`` ((index or slice, step), ...) as true - estimate (the estimate est - dx).
    Tolerance 1e-3 relative + 1e-6, the linearization error of those steps (a smaller attitude
    step meets the round-off of 2e7-m ranges, 4e-9 m / step)."""
    steps = np.zeros(lay.n)
    steps[lay.POS], steps[lay.VEL], steps[lay.ATT] = 1.0, 1e-2, 1e-4
    for where, step in sensor_steps:
        if where is not None:
            steps[where] = step
    H_fd = np.zeros_like(H)
    for i in np.flatnonzero(steps):
        zz = []
        for sg in (1.0, -1.0):
            dx = np.zeros(lay.n)
            dx[i] = sg * steps[i]
            if i < 9:  # navigation error: computed - true
                zz.append(tight.predicted(inject(nav, dx), est, lay, 0, prev, 0.01)[0])
            else:  # sensor states: true - estimate, so the estimate is est - dx
                zz.append(tight.predicted(nav, est - dx, lay, 0, prev, 0.01)[0])
        H_fd[:, :, i] = (zz[0] - zz[1]) / (2 * steps[i])
    cols = np.flatnonzero(steps)
    err = np.abs(H[:, :, cols] - H_fd[:, :, cols]) / (1e-6 + 1e-3 * np.abs(H_fd[:, :, cols]))
    assert err.max() <= 1.0, np.unravel_index(np.argmax(err), err.shape)
