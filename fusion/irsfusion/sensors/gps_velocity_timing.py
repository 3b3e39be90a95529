"""The timing of a receiver's velocity fixes (issue 23, the rtkexplorer drive).

A receiver (or a post-processing package) that outputs the velocity of a fix as the change of
position over the fix interval, v_k = (p_k - p_{k-1}) / (t_k - t_{k-1}), reports the mean velocity
over [t_{k-1}, t_k]: the velocity at the interval's midpoint m_k = t_k - dt_k / 2 to O(dt^2 jerk)
(the midpoint rule's error, dt^2 / 24 times the second derivative), not at its tag t_k. Compared
with the INS velocity at t_k the fix is then late by dt_k / 2 (125 ms at 4 Hz), which puts an
innovation -dt/2 a^n (a^n the vehicle's acceleration) into every velocity update: correlated with
the longitudinal and lateral acceleration and in time, as the drive's innovations are.

``velocity_lag_from_positions`` measures that lag from the log alone (the fixes' positions against
their velocities, nothing of the filter); ``recentre_interval_velocity`` moves interval velocities
onto their tags: ``[gps] velocity_timing`` in a run file (``"tag"``, the default: as logged;
``"interval"``: causal linear extrapolation from the last two midpoints; ``"interval_centred"``:
linear interpolation between this fix's midpoint and the next one's, post-processing only).
"""

from __future__ import annotations

import numpy as np

VELOCITY_TIMINGS = ("tag", "interval", "interval_centred")


def velocity_lag_from_positions(t, pos_ned, vel_ned, max_gap_s=1.0):
    """(tau_s, sd_tau_s, n) the lag of the velocity fixes behind their tags, from the positions.

    t (m,) s; pos_ned (m, 3) the fixes' positions in a local NED frame, m; vel_ned (m, 3) m/s. For
    each fix k with neighbours within ``max_gap_s`` the central difference of the positions
    c_k = (p_{k+1} - p_{k-1}) / (t_{k+1} - t_{k-1}) is the velocity at t_k to O(dt^2) (for equal
    intervals; Fornberg 1988's 3-point weights), and the central difference of the velocities a_k
    its acceleration. A velocity late by tau reads v(t_k - tau) = v(t_k) - tau a_k, so the
    horizontal least squares of d_k = v_k - c_k on a_k gives tau = -sum(d a) / sum(a a), with the
    slope's least-squares sd. Returns None with fewer than 10 usable fixes or no acceleration."""
    t = np.asarray(t, float)
    p = np.asarray(pos_ned, float)[:, :2]
    v = np.asarray(vel_ned, float)[:, :2]
    if len(t) < 12:
        return None
    dt_prev, dt_next = t[1:-1] - t[:-2], t[2:] - t[1:-1]
    ok = (dt_prev > 0) & (dt_next > 0) & (dt_prev <= max_gap_s) & (dt_next <= max_gap_s)
    span = (t[2:] - t[:-2])[:, None]
    c = (p[2:] - p[:-2]) / span
    a = (v[2:] - v[:-2]) / span
    d = v[1:-1] - c
    d, a = d[ok].ravel(), a[ok].ravel()
    saa = float(a @ a)
    if ok.sum() < 10 or saa <= 0.0:
        return None
    tau = -float(d @ a) / saa
    res = d + tau * a
    sd = float(np.sqrt(res @ res / max(len(d) - 1, 1) / saa))
    return tau, sd, int(ok.sum())


def recentre_interval_velocity(t, vel, mode="interval", max_gap_s=1.0):
    """(vel at the tags (m, 3), number of fixes left as logged) of interval-mean velocities.

    ``vel[k]`` is the mean velocity over [t_{k-1}, t_k] (module docstring), the velocity at the
    midpoint m_k = (t_{k-1} + t_k) / 2. ``mode="interval"`` (causal): the line through the
    midpoints of k - 1 and k, evaluated at t_k, v(t_k) = v_k + (t_k - m_k) (v_k - v_{k-1}) /
    (m_k - m_{k-1}) (equal intervals: 1.5 v_k - 0.5 v_{k-1}, which for position differences is the
    second-order backward difference (3 p_k - 4 p_{k-1} + p_{k-2}) / (2 dt)); ``"interval_centred"``
    (uses the next fix): the line through the midpoints of k and k + 1, v(t_k) = v_k + (t_k - m_k)
    (v_{k+1} - v_k) / (m_{k+1} - m_k) (equal intervals: (v_k + v_{k+1}) / 2, the central
    difference (p_{k+1} - p_{k-1}) / (2 dt)). Both are exact for a constant acceleration. A fix
    whose intervals are not both within ``max_gap_s`` (the first, the last for the centred mode,
    those next to a gap) keeps its logged velocity and is counted."""
    if mode not in VELOCITY_TIMINGS:
        raise ValueError(f"velocity_timing must be one of {', '.join(VELOCITY_TIMINGS)}, got {mode!r}")
    t = np.asarray(t, float)
    v = np.array(vel, float)
    out = v.copy()
    if mode == "tag" or len(t) < 3:
        return out, (0 if mode == "tag" else len(t))
    dt = np.diff(t)  # dt[k - 1] = t_k - t_{k-1}
    mid = np.concatenate([[np.nan], t[1:] - dt / 2.0])  # m_k, undefined for the first fix
    good = np.concatenate([[False], (dt > 0) & (dt <= max_gap_s)])  # fix k's own interval is usable
    k = np.arange(len(t))
    if mode == "interval":
        use = good & np.roll(good, 1)
        use[0] = False
        j = k[use]
        w = (t[j] - mid[j]) / (mid[j] - mid[j - 1])
        out[j] = v[j] + w[:, None] * (v[j] - v[j - 1])
    else:
        use = good & np.roll(good, -1)
        use[-1] = False
        j = k[use]
        w = (t[j] - mid[j]) / (mid[j + 1] - mid[j])
        out[j] = v[j] + w[:, None] * (v[j + 1] - v[j])
    return out, int(len(t) - use.sum())
