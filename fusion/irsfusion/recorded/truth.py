"""The reference trajectory of a recorded log as navigation states, interpolation of a
solution to the truth times, and the comparison of a solution with the GPS fixes."""

from __future__ import annotations

import numpy as np

from .. import attitude, earth
from ..evaluation import errors_vs_states

__all__ = ["MATCH_TOL_S", "Truth", "interp_nav", "slerp", "truth_errors", "ecef_errors", "antenna_vs_fix", "wrap_pi"]

MATCH_TOL_S = 1e-6  # a truth (or GPS) time this close to an IMU time is taken as simultaneous
TRUTH_GAP_FACTOR = 1.5  # a truth interval longer than 1.5 x its median is a gap: no interpolation across


def wrap_pi(a):
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def interp_nav(T, nav, tq):
    """States (n, 10) at increasing times T -> at times tq inside [T[0], T[-1]]: the sample itself
    within MATCH_TOL_S, else linear in position/velocity (longitude wrapped) and the attitude by
    quaternion slerp (:func:`slerp`)."""
    tq = np.asarray(tq, float)
    i = np.minimum(np.searchsorted(T, tq - MATCH_TOL_S), len(T) - 1)
    out = nav[i].copy()
    ne = np.abs(T[i] - tq) > MATCH_TOL_S
    if ne.any():
        i1 = np.maximum(i[ne], 1)
        i0 = i1 - 1
        w = ((tq[ne] - T[i0]) / (T[i1] - T[i0]))[:, None]
        a, b = nav[i0], nav[i1]
        o = a[:, :6] + w * (b[:, :6] - a[:, :6])
        o[:, 1] = a[:, 1] + w[:, 0] * wrap_pi(b[:, 1] - a[:, 1])
        out[ne] = np.column_stack([o, slerp(a[:, 6:], b[:, 6:], w[:, 0])])
    return out


def slerp(qa, qb, w):
    """Spherical linear interpolation of unit quaternions (k, 4) at fractions w (k,) (Shoemake
    1985; Groves 2013 App. E.6 for the quaternion attitude): a constant-rate rotation between
    the two, the shorter way (hemisphere-aligned), so the yaw needs no unwrapping."""
    qb = qb * np.where(np.einsum("ki,ki->k", qa, qb) < 0, -1.0, 1.0)[:, None]
    c = np.clip(np.einsum("ki,ki->k", qa, qb), -1.0, 1.0)
    ang = np.arccos(c)
    s = np.sin(ang)
    small = s < 1e-9  # (nearly) equal: the linear form is exact to O(angle^2)
    ss = np.where(small, 1.0, s)
    ka = np.where(small, 1.0 - w, np.sin((1.0 - w) * ang) / ss)
    kb = np.where(small, w, np.sin(w * ang) / ss)
    q = ka[:, None] * qa + kb[:, None] * qb
    return q / np.linalg.norm(q, axis=1, keepdims=True)


class Truth:
    """The reference log as navigation states (rad, SI) for the evaluation."""

    def __init__(self, df):
        self.t = df["t_s"].to_numpy()
        self.step = float(np.median(np.diff(self.t))) if len(self.t) > 1 else 0.0  # the truth's own interval
        rpy = np.radians(df[["roll_deg", "pitch_deg", "yaw_deg"]].to_numpy())
        self.states = np.column_stack([np.radians(df["lat_deg"].to_numpy()), np.radians(df["lon_deg"].to_numpy()),
                                       df["alt_m"].to_numpy(), df[["vn_mps", "ve_mps", "vd_mps"]].to_numpy(),
                                       attitude.euler_to_quat_batch(np.ascontiguousarray(rpy))])

    def at(self, tq):
        """Truth interpolated to times tq (within its span)."""
        return interp_nav(self.t, self.states, tq)

    def covers(self, tq):
        """Whether the truth covers each time tq: inside its span and, unless tq is a truth
        sample itself, between two samples no further apart than TRUTH_GAP_FACTOR x the
        median truth interval (a gap of the reference is never interpolated across)."""
        tq = np.asarray(tq, float)
        inside = (tq >= self.t[0] - MATCH_TOL_S) & (tq <= self.t[-1] + MATCH_TOL_S)
        if len(self.t) < 2:
            return inside & (np.abs(tq - self.t[0]) <= MATCH_TOL_S)
        i = np.clip(np.searchsorted(self.t, tq - MATCH_TOL_S), 1, len(self.t) - 1)
        on = (np.abs(self.t[i] - tq) <= MATCH_TOL_S) | (np.abs(self.t[i - 1] - tq) <= MATCH_TOL_S)
        short = (self.t[i] - self.t[i - 1]) <= TRUTH_GAP_FACTOR * self.step
        return inside & (on | short)


def truth_errors(nav, ref, frame="ned"):
    """Errors of the states nav against the reference states ref on the same rows: latitude /
    longitude differences in the NED frame (:func:`irsfusion.evaluation.errors_vs_states`), formed
    in ECEF for a wander-frame solution (:func:`ecef_errors`, valid near a pole)."""
    if frame != "ned":
        return ecef_errors(nav, ref)
    return errors_vs_states(nav, ref)


def _ecef(nav):
    return np.column_stack(earth.lla_to_ecef(nav[:, 0], nav[:, 1], nav[:, 2]))


def ecef_errors(nav, ref):
    """Errors computed - true of NED states nav (m, 10) against ref (m, 10) formed in ECEF and
    resolved in the true NED frame at the true position (thesis Eq. II.3; the NED-row form of
    :func:`irsfusion.evaluation.errors_vs_truth_ecef`): position C_e^n (r_c - r_t), velocity
    C_e^n (C_n'^e v_c - C_n^e v_t), attitude of C_e^n C_n'^e C_b^n' against the true C_b^n. No
    latitude / longitude difference enters, so kilometre errors within kilometres of a pole are
    measured as they are (the linearized differences of metrics.nav_errors are not); off the poles
    equal to those to second order in the error."""
    from ..greatcircle import _quat_batch

    nav, ref = np.atleast_2d(np.asarray(nav, float)), np.atleast_2d(np.asarray(ref, float))
    c_t = earth.mat_ne(ref[:, 0], ref[:, 1])  # (m, 3, 3) C_e^n at the truth
    c_c = earth.mat_ne(nav[:, 0], nav[:, 1])  # C_e^n' at the solution
    pos = np.einsum("kij,kj->ki", c_t, _ecef(nav) - _ecef(ref))
    v_e = np.einsum("kji,kj->ki", c_c, nav[:, 3:6]) - np.einsum("kji,kj->ki", c_t, ref[:, 3:6])
    vel = np.einsum("kij,kj->ki", c_t, v_e)
    c_bn = attitude.quat_to_mat_batch(np.ascontiguousarray(nav[:, 6:10]))
    q_c = _quat_batch(np.einsum("kij,klj,klm->kim", c_t, c_c, c_bn))  # C_e^n C_n'^e C_b^n'
    phi, deul = attitude.attitude_error(q_c, ref[:, 6:10])
    return {"pos": pos, "vel": vel, "euler": deul, "phi": phi}


def antenna_vs_fix(nav, gps_lla, lever, frame="ned"):
    """Antenna position of the solution minus the GPS fix, NED m (radii at the fix); for a
    wander-frame solution formed in ECEF and resolved in the NED frame at the fix (valid near a
    pole, as :func:`ecef_errors`)."""
    from ..sensors.gps import ned_to_lla_offset

    if frame != "ned":
        c_c = earth.mat_ne(nav[:, 0], nav[:, 1])
        lever_n = attitude.quat_to_mat_batch(np.ascontiguousarray(nav[:, 6:10])) @ np.asarray(lever, float)
        r_ant = _ecef(nav) + np.einsum("kji,kj->ki", c_c, lever_n)  # r + C_n^e C_b^n l
        c_f = earth.mat_ne(gps_lla[:, 0], gps_lla[:, 1])
        return np.einsum("kij,kj->ki", c_f, r_ant - _ecef(gps_lla))
    lever_n = attitude.quat_to_mat_batch(np.ascontiguousarray(nav[:, 6:10])) @ np.asarray(lever, float)
    # a contiguous latitude column (earth.radii runs as NumPy for arrays: any layout would do)
    dlat, dlon, dalt = ned_to_lla_offset(np.ascontiguousarray(nav[:, 0]), nav[:, 2], lever_n)
    dn, de, dd = earth.local_ned_offset(nav[:, 0] + dlat, nav[:, 1] + dlon, nav[:, 2] + dalt,
                                        gps_lla[:, 0], gps_lla[:, 1], gps_lla[:, 2])
    return np.stack([dn, de, dd], -1)
