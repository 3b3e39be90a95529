"""Gate health and recovery: a sensor the chi-square gate rejects without pause is taken, after
a time, as evidence that the filter (not the sensor) is wrong, and the states the sensor
observes are reset to it.

Reference practice: PX4 EKF2 (``EKF2_*_GATE`` innovation test ratios and the reset of position
and velocity to GPS once the GPS innovations have failed the test for ``reset_timeout_max``,
ekf2/EKF/gps_control.cpp; the emergency yaw reset when the velocity innovations fail, there from
the EKF-GSF yaw estimator) and ArduPilot EKF3 (``gpsRetryTime`` / ``hgtRetryTime``: after that
time of rejected GPS position/velocity or height the states are reset to the measurement,
AP_NavEKF3_PosVelFusion.cpp ``ResetPosition``/``ResetVelocity``/``ResetHeight``). Each sensor
resets through its own hook in the sensor registry (``Sensor.recover``; :func:`recover` calls
them in the registry's order): GPS's (:mod:`.gps_sensor`, which calls :func:`gps_reset` here)
and the baro's (:mod:`.baro_sensor`) come first. Per sensor (catalog.MEASUREMENTS names
``gps_pos``, ``gps_vel``, ``baro``):

- the rejection streak starts at the first rejected epoch after an accepted one, and restarts
  when two measurements of the sensor are more than the timeout apart (a GPS outage is no
  evidence: only a timeout's worth of data that all disagree is);
- when the streak lasts ``[filter.reset] gps_after_s`` (GPS) or ``baro_after_s`` (baro), the
  reset: the reset states' rows and columns of P are cleared and their variances set to a
  diffuse value (sd 1e5 m, 1e3 m/s), then the measurement is applied ungated; the update of a
  diffuse prior puts the states at the measurement and their covariance at the measurement's own
  (Kalman update with P^-1 -> 0: x = H^-1 z, P = H^-1 R H^-T; Groves 2013 Sec. 3.2.4). GPS
  position: position and velocity (the velocity fix too when present; EKF3 resets both);
  GPS velocity (rejected while positions pass): velocity; baro: the baro bias state (the
  next reading is taken with a diffuse bias prior).
- tilt: at a reset of the velocity, the level-attitude variances are raised by the tilt that
  explains the velocity found wrong over the streak (|dv_h| / (g T)) when the velocity
  correction exceeds 3 sigma of the velocity before the reset and that tilt 3 sigma of the tilt;
- heading: at a GPS reset with a velocity fix at a speed above ``course_min_speed_mps``, the
  angle between the INS and the GPS horizontal velocity (course difference, Groves Sec. 10.1
  course over ground) is the velocity innovations' evidence of a heading error; when it exceeds
  3 times its own sigma (sigma_v sqrt(2) / speed) the yaw variance is raised to at least that
  angle squared plus ``yaw_sd_deg`` squared and its correlations cleared, so that the following
  GPS velocity fixes under horizontal acceleration re-estimate the heading (psi x a observability,
  Groves Sec. 14.2.4) instead of being rejected.
- heading consistency (:func:`heading_check`, no gate rejection needed): a heading error far
  beyond the yaw sigma the filter claims (a given heading 30 deg off with the default 2-deg sd)
  is not rejected by the gate when the heading is only weakly observable (gyrocompassing at rest:
  the velocity error it makes grows slowly), but the filter's own yaw corrections show it: the
  corrections of a consistent Kalman filter are white, each with the variance by which its update
  reduced the yaw variance (c_k = K_k nu_k, Var c_k = K_k S_k K_k^T = P_k^- - P_k^+: Groves 2013
  Sec. 3.2.2; Bar-Shalom, Li & Kirubarajan 2001 Sec. 5.4 on the innovations' whiteness), so
  their sum C since the start has the variance V = sum (P_k^- - P_k^+). C^2 > k^2 V
  (``heading_check_sigma`` k, default 5) says the prior heading (or a later yaw) error is far
  outside its variance; the horizontal navigation block of P is then inflated by the factor
  C^2 / V (the fading-memory filter's covariance scaling with an adaptive factor; the heading
  counterpart of PX4 EKF2's yaw reset), and the test starts afresh.

Both navigation frames: in the wander-azimuth frame (``setup.frame == "wander"``) the psi
attitude of a position reset is kept through the level frame's own shift (Theta_w dr =
(J K_w dr_h, 0), wander_errors._frame_shift; thesis Eq. II.5), the course difference takes the
INS velocity turned to NED (v^n = Rz(alpha)^T v^w), and the TRIAD re-levelling takes the fix's
NED velocity and acceleration turned into the computed wander axes (C_n^w = Rz(alpha)), so it
gives C_b^w directly.

Each reset is logged (time, sensor, the states reset, the streak length, the size of the
correction in position, velocity and yaw) in the aided state and reported as resets.csv and in
summary.json (``resets``). Defaults: GPS 5 s (five 1-Hz fixes: with the 0.9999 gate the chance of
five false rejections in a row on consistent data is 1e-20; PX4's reset_timeout_max is 7 s,
EKF3's gpsRetryTime 10 s for a vehicle without airspeed), baro 5 s (EKF3 hgtRetryTime 5 s).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

__all__ = ["ResetConfig", "RESET_COLUMNS", "Tracker", "recover", "gps_reset", "heading_check", "reset_frame",
           "course_difference", "gps_lag_estimate"]

# resets.csv
RESET_COLUMNS = ("t_s", "sensor", "states", "rejected_for_s", "n_rejected", "d_pos_m", "d_vel_mps", "course_diff_deg",
                 "sd_pos_after_m", "sd_vel_after_mps", "sd_yaw_after_deg", "d_yaw_deg")
DIFFUSE_VAR = {"POS": 1e10, "VEL": 1e6, "BARO": 1e10}  # sd 1e5 m, 1e3 m/s, 1e5 m: P^-1 ~ 0 against any fix


@dataclasses.dataclass(frozen=True)
class ResetConfig:
    """``[filter.reset]`` of a scenario or run file."""

    enabled: bool = True
    gps_after_s: float = 5.0  # continuous GPS rejection before position/velocity are reset to GPS
    baro_after_s: float = 5.0  # continuous baro rejection before the baro bias is reset
    course_min_speed_mps: float = 5.0  # the course difference says something about heading above it
    yaw_sd_deg: float = 2.0  # added (in quadrature) to the course difference for the yaw variance
    attitude_reset_deg: float = 10.0  # tilt evidence above which the attitude is re-levelled (TRIAD)
    attitude_reset_sd_deg: float = 5.0  # the attitude sd after a re-levelling
    heading_check_sigma: float = 5.0  # summed yaw corrections beyond this many sigma inflate the covariance; 0: off

    def validate(self):
        for k in ("gps_after_s", "baro_after_s", "course_min_speed_mps", "yaw_sd_deg", "attitude_reset_deg",
                  "attitude_reset_sd_deg"):
            if not getattr(self, k) > 0:
                raise ValueError(f"{k} must be > 0, got {getattr(self, k)}")
        if not self.heading_check_sigma >= 0:
            raise ValueError(f"heading_check_sigma must be >= 0 (0: off), got {self.heading_check_sigma}")


class Tracker:
    """The rejection streak of each sensor: (t of the first rejection of the streak or NaN,
    t of the sensor's last measurement, rejections in the streak), carried across chunks as a
    tuple (:meth:`carry`)."""

    def __init__(self, carry=()):
        self.s = {k: tuple(v) for k, v in carry}

    def carry(self):
        return tuple(sorted(self.s.items()))

    def update(self, sensor, t, accepted, after_s):
        """Record one gated measurement; True when the streak has lasted ``after_s``."""
        first, last, n = self.s.get(sensor, (math.nan, math.nan, 0))
        if accepted:
            first, n = math.nan, 0
        elif math.isnan(first) or t - last > after_s:
            first, n = t, 1
        else:
            n += 1
        self.s[sensor] = (first, float(t), n)
        return (not accepted) and t - first >= after_s - 1e-9

    def update_many(self, sensor, t, accepted, after_s):
        """:meth:`update` of each (t[i], accepted[i]) in turn, in a few array operations (the
        compiled loop's baro verdicts: 36,000 an hour; navigator._ChunkLoop.baro_health), the
        same end state bit for bit (the times are copied, never computed; the gaps t[i] - t[i-1]
        are the comparisons update makes); the verdicts' return values are not produced. Only
        the trailing run of rejections decides it: after an accepted fix the streak is closed,
        and inside a run a streak restarts where the gap to the previous fix exceeds after_s."""
        t = np.asarray(t, dtype=float)
        acc = np.asarray(accepted, dtype=bool)
        m = len(t)
        if m == 0:
            return
        first0, last0, n0 = self.s.get(sensor, (math.nan, math.nan, 0))
        if acc[-1]:
            self.s[sensor] = (math.nan, float(t[-1]), 0)
            return
        ok = np.flatnonzero(acc)
        a = int(ok[-1]) + 1 if len(ok) else 0  # the trailing run of rejections: a .. m - 1
        gap = np.diff(t[a:]) > after_s  # fix a + 1 + k restarts its streak (update: t - last > after_s)
        new = np.flatnonzero(gap)
        if len(new):
            s = a + 1 + int(new[-1])
        elif a > 0 or math.isnan(first0) or float(t[0]) - last0 > after_s:
            s = a  # after an accepted fix, or no streak open before the batch, or its gap too long
        else:  # the whole batch continues the streak carried in
            self.s[sensor] = (first0, float(t[-1]), n0 + m)
            return
        self.s[sensor] = (float(t[s]), float(t[-1]), m - s)

    def quiet(self, *sensors):
        """No rejection streak open for any of ``sensors``: an accepted measurement changes
        nothing but the time of the last one (:meth:`accepted`)."""
        s = self.s
        for k in sensors:
            v = s.get(k)
            if v is not None and not math.isnan(v[0]):
                return False
        return True

    def accepted(self, sensor, t):
        """Record an accepted measurement at t (what :meth:`update` does with accepted=True)."""
        self.s[sensor] = (math.nan, float(t), 0)

    def streak(self, sensor):
        first, last, n = self.s.get(sensor, (math.nan, math.nan, 0))
        return (0.0 if math.isnan(first) else last - first), n

    def due(self, sensor, after_s):
        """The sensor's last verdict was a rejection and its streak has lasted ``after_s``."""
        first, last, n = self.s.get(sensor, (math.nan, math.nan, 0))
        return (not math.isnan(first)) and last - first >= after_s - 1e-9

    def clear(self, sensor):
        first, last, n = self.s.get(sensor, (math.nan, math.nan, 0))
        self.s[sensor] = (math.nan, last, 0)


def diffuse(P, idx):
    """Clear the rows and columns ``idx`` of P and give them a diffuse variance (in place)."""
    for i, v in idx:
        P[i, :] = 0.0
        P[:, i] = 0.0
        P[i, i] = v


def reset_update(x, P, zhr, to_model):
    """The ungated update of a measurement onto the diffuse prior (:func:`diffuse`)."""
    from .. import kalman

    z, H, R = zhr
    return kalman.correct(x, P, z, R, to_model(H))


def _mark(marks, P, x):
    """Before a covariance change that is no measurement update (a diffuse prior, an inflation):
    P and the epoch's correction so far (the smoother's inflation record, smoother.store)."""
    if marks is not None:
        from ..smoother.store import FORGET

        marks.append([P.copy(), None, x.copy(), FORGET])


RESTART_VAR = 1e6  # a restarted state's variance in the smoother's record: nothing after it carries back


def _marked(marks, P, restart=(), sensor_step=False):
    """After that change: P as it left it, a *forget* record (smoother.store: the true state goes
    on, the filter dropped what it knew of it; the smoother puts that back, smoother.rts
    ._forget_step). ``restart``: states the step replaced outright (the re-levelled attitude: a
    new quaternion, not a correction the error state can express): then the whole step is a
    *jump* record to P with those states diffuse (RESTART_VAR, uncorrelated), so that the
    smoother's gain across it A = P_before P_after^-1 takes nothing of the reset states back
    (their estimate before the reset stays the one the data before it give). A re-levelling
    means the tilt was beyond the small-angle range (``attitude_reset_deg``): the error-state
    model the smoother carries back by (Phi, P of the forward pass, Groves 2013 Sec. 14.2: first
    order in the attitude error) does not hold on the diverged stretch before it (measured: the
    car scenario with a 4 x overconfident GPS belief, smoothed across re-levellings as forgets:
    vertical RMS 7.67 m against 4.28 m forward; as jumps: 3.00 m). ``sensor_step``: the step
    reset a sensor's error state whose value did step (the baro bias reset after a baro fault):
    a jump record too (as a forget, the faulted flight of tests/test_smoother_consistency.py:
    smoothed vertical RMS 1.7 m against 0.9 m forward)."""
    if marks is not None:
        from ..smoother.store import JUMP

        pa = P.copy()
        if len(restart):
            diffuse(pa, [(i, RESTART_VAR) for i in restart])
            marks[-1][3] = JUMP
        if sensor_step:
            marks[-1][3] = JUMP
        marks[-1][1] = pa


def recover(tracker, resets, cfg, group, done, ep, x, P, to_model, lay, setup, b_rec, jb, marks=None):
    """The gate-health step after the update of one epoch (module docstring): every registry
    sensor's ``recover`` hook in the registry's order (:mod:`irsfusion.measurements.registry`:
    GPS, then the baro, then the others), each recording its verdicts of the epoch and resetting
    what has been rejected for its timeout. x (n,) the epoch's error estimate (returned, with
    the resets' corrections), P updated in place, ``resets`` (list) appended to. ``res``: name ->
    Innovation of the epoch's updates, ``at``: name -> (model, j); a compiled-path sensor's
    verdicts come from its compiled record: the baro's b_rec[:jb] (``at["baro"]`` = (b_rec,
    jb - 1) once it has one). ``marks`` (a list, for the smoother): each covariance change that
    is no measurement update appended as [P before, P after, the correction fed back before it]
    (:func:`_mark`)."""
    res = {m.name: inn for m, inn in done}
    at = {m.name: (m, j) for m, j in group}
    if jb > 0:
        at["baro"] = (b_rec, jb - 1)  # the compiled loop's baro verdicts (t, accepted, innovation, ...)
    from .registry import sensors

    for s in sensors().values():  # the sensor registry's reset hooks (measurements.registry: Sensor.recover)
        if s.recover is not None:
            x = s.recover(tracker, resets, cfg, res, at, ep, x, P, to_model, lay, setup, marks)
    return x


def gps_reset(sensor, tracker, resets, cfg, at, ep, x, P, to_model, lay, setup, marks, a_n):
    """The GPS reset of :func:`recover` (module docstring) for the streak of ``sensor`` (gps_pos
    or gps_vel): the diffuse prior, the heading evidence, the re-levelling or the tilt, the
    reset updates, the psi attitude kept; one resets.csv row. Returns x with the correction."""
    from ..levelframe import attitude
    from ..units import DEG

    t = float(ep.t)
    wander = setup.frame == "wander"  # the wander-azimuth filter (module docstring)
    sd = (lambda sl: float(np.sqrt(np.max(np.diag(P)[sl]))))
    streak, nrej = tracker.streak(sensor)
    x0 = x.copy()
    _mark(marks, P, x0)  # the diffuse prior (yaw, position, velocity, re-levelled attitude) up to the reset update
    states = ["POS"] if sensor == "gps_pos" else []
    vel = at.get("gps_vel")
    if vel is not None:
        states.append("VEL")
    idx = [(lay.POS.start + i, DIFFUSE_VAR["POS"]) for i in range(3) if "POS" in states]
    idx += [(lay.VEL.start + i, DIFFUSE_VAR["VEL"]) for i in range(3) if "VEL" in states]
    cd = None
    if vel is not None:
        m, j = vel
        cd = course_difference(_ins_velocity_ned(ep.nav, wander), m.vel[j], m.sigma_mps, cfg.course_min_speed_mps)
    if cd is not None and abs(cd[0]) > 3.0 * cd[1]:
        # heading evidence: the yaw variance covers the course difference (PX4 EKF2 yaw emergency reset)
        iy = lay.ATT.start + 2
        var = cd[0] ** 2 + (cfg.yaw_sd_deg * DEG) ** 2
        if var > P[iy, iy]:
            diffuse(P, [(iy, var)])
            states.append("YAW")
    sd_vh = math.sqrt(P[lay.VEL.start, lay.VEL.start] + P[lay.VEL.start + 1, lay.VEL.start + 1])
    diffuse(P, idx)
    if vel is not None and a_n is not None and "VEL" in states:  # TRIAD (below; either frame)
        q = _relevel(ep, vel, a_n, x0, P, lay, cfg, streak, wander)
        if q is not None:
            attitude(ep.nav)[:] = q  # quat_bL of the frame's row (levelframe)
            x[lay.ATT] = 0.0
            states.append("ATT")
    _marked(marks, P, range(lay.ATT.start, lay.ATT.stop) if "ATT" in states else ())
    if "POS" in states:
        m, j = at["gps_pos"]
        x, P[:] = reset_update(x, P, m.measure(j, ep), to_model)
    if "VEL" in states:
        m, j = vel
        x, P[:] = reset_update(x, P, m.measure(j, ep), to_model)
    if "VEL" in states and "ATT" not in states:
        # tilt evidence: a level-attitude error e makes the horizontal velocity error grow as
        # g e (Titterton & Weston Sec. 12.3, Schuler-loop error equations, short time); the
        # velocity found wrong after the streak T bounds it: e ~ |dv_h| / (g T)
        dvh = float(np.hypot(*(x - x0)[lay.VEL.start:lay.VEL.start + 2]))
        tilt = dvh / (9.80665 * max(streak, 1.0))
        it = [lay.ATT.start, lay.ATT.start + 1]
        if dvh > 3.0 * sd_vh and tilt > 3.0 * math.sqrt(max(P[it[0], it[0]], P[it[1], it[1]])):
            _mark(marks, P, x)
            diffuse(P, [(i, P[i, i] + tilt * tilt) for i in it])
            _marked(marks, P)
            states.append("TILT")
    if wander and setup.error_model.needs_T and "POS" in states:  # psi (phi: against the true frame)
        from ..wander_errors import keep_level_attitude  # as below, with the level frame's own shift

        x[lay.ATT] = keep_level_attitude(ep.nav, x0, x, lay, "ATT" in states)
    elif setup.error_model.needs_T and "POS" in states:
        # psi model: its attitude error is against the computed frame, which the position
        # correction moves (att_phi = psi + Theta dr, errors.fill_T); the reset keeps the
        # attitude against the local level (as levelled, or as re-levelled above):
        # phi-attitude correction unchanged (zero after a re-levelling)
        from .. import errors
        from ..state import ALT, LAT, VD, VE, VN

        T = np.empty((lay.n, lay.n))
        nv = ep.nav
        errors.fill_T(T, nv[LAT], nv[ALT], nv[VN], nv[VE], nv[VD], lay.ints, 1.0)
        want = 0.0 if "ATT" in states else (T @ x0)[lay.ATT]
        x[lay.ATT] += want - (T @ x)[lay.ATT]
    dx = x - x0
    resets.append((t, sensor, "+".join(states), streak, nrej, float(np.linalg.norm(dx[lay.POS])),
                   float(np.linalg.norm(dx[lay.VEL])), math.degrees(cd[0]) if cd is not None else math.nan,
                   sd(lay.POS), sd(lay.VEL), math.degrees(math.sqrt(P[lay.ATT.start + 2, lay.ATT.start + 2])),
                   math.degrees(float(dx[lay.ATT.start + 2]))))
    tracker.clear("gps_pos")
    tracker.clear("gps_vel")
    tracker.s.pop(HEADING_KEY, None)  # the reset's own correction is no evidence: the heading test starts afresh
    return x


HEADING_KEY = "heading_check"  # the tracker's entry: (sum of yaw corrections, its variance, t of the start, n)


def heading_false_alarm_bound(k: float, v_ratio: float) -> float:
    """The probability that the heading test (:func:`heading_check`) fires on a consistent
    filter over a span in which its variance V grows by the factor ``v_ratio`` (V_end / V_first),
    approximately 2 Q(k) + k phi(k) ln(v_ratio). The test watches a zero-mean martingale C
    against k sqrt(V) at every update; in the time s = ln V, C / sqrt(V) is the
    Ornstein-Uhlenbeck process e^(-s/2) W(e^s) (correlation e^(-|s|/2)), whose two-sided
    exceedance of a high level u over a span S is asymptotically S u phi(u) (Pickands 1969,
    H_1 = 1), plus the start's own 2 Q(u). So the alarm probability grows with the log of the
    variance ratio, not with the time, and is far above the one-look 2 Q(k). Looks at discrete
    updates cross less often than the continuous process, so in practice it overstates:
    0.65-0.69 of it at u = 2.5-3.5 for a scalar filter looked at every one of 3000 updates
    (tests/test_fault_tolerance.py), 0.24-0.26 at u = 3-3.5 over 300 fault-free runs of
    ``tight_mc`` (ln V_end / V_first 12.3, 240 s each), whose V grows in a few large steps. At the
    default k = 5 it is 9.2e-5 per such run (observed: the heading test fired in one sub-filter
    of 2,880 sampled, docs/integrity.md)."""
    if not (k > 0.0 and v_ratio >= 1.0):
        raise ValueError(f"heading_false_alarm_bound needs k > 0 and v_ratio >= 1, got {k!r}, {v_ratio!r}")
    return float(math.erfc(k / math.sqrt(2.0)) + k * math.exp(-0.5 * k * k) / math.sqrt(2.0 * math.pi) * math.log(v_ratio))


def heading_check(tracker, cfg, resets, t, x, p_prior, Pn, lay):
    """The heading consistency test after one measurement update (module docstring): x (n,) the
    update's correction, p_prior the yaw variance before it, Pn the covariance after it (its
    navigation block inflated in place when the test fires). Every epoch: two additions and a
    comparison (the fast path's cost).

    A consistent filter's corrections c_k of a state are zero-mean and white with variance
    P_k^- - P_k^+ (module docstring), so their sum C has variance V = sum (P_k^- - P_k^+); the
    test fires when C^2 > k^2 V. The heading error has then acted, unmodelled, on the velocity,
    the level attitude and the position through the strapdown error dynamics (Groves 2013 Sec.
    14.2: psi x f into the velocity, the earth rate acting on psi into the tilt) over the
    test's span, so inflating the yaw variance alone leaves those states overconfident (tried:
    the heading then overshoots to -14 deg from 30 deg). The remedy is the fading-memory
    filter's (Sorenson & Sacks 1971; Anderson & Moore 1979 Sec. 6.2 exponential data
    weighting; Simon 2006 Sec. 7.4) with the adaptive factor of the fading Kalman filters (the
    observed over the predicted dispersion, here a^2 = C^2 / V >= k^2) on the horizontal
    channels the heading error acts on (north and east position and velocity, the three
    attitude errors): P <- P + (a^2 - 1) S P S, S selecting those channels, i.e. their block
    of P scaled by a^2 and the rest of P kept. The added term is a principal block of P, so it
    is positive semi-definite: the step only adds uncertainty, whatever the correlations with
    the other states, and the correlations inside the block are kept (tried: adding (a^2 - 1)
    P_ii to the diagonal alone leaves the pitch beyond 3 sigma for 120 s; with the block, the
    errors of the 30- and 2-deg cases of test_demo_heading_off stay within 3 sigma after the
    reset, and the fault matrix's heading case recovers as before). The former step, P <- D P D
    with D = a on those rows, kept the correlations with the outside states too but is not an
    inflation: D P D - P has a zero block (the outside states) beside (a - 1) times their
    cross-covariances, so it is indefinite and creates information along a combination of the
    channels with the correlated outside states (the tight filter's range-bias and clock
    states): an integrity sub-filter so reset became more confident than the full filter, and
    the separation test raised a false alert (docs/integrity.md, seed 11263). The vertical
    channel is left alone: the heading error does not act on it to first order (Groves Sec.
    14.2; Titterton & Weston Sec. 12.3).
    Logged as a reset (sensor ``heading``, states ``HPOS+HVEL+ATT``) with the span and number
    of updates of the test and C (``d_yaw_deg``); the test starts afresh with the inflated
    covariance as its prior."""
    iy = lay.ATT.start + 2
    c0, v0, t0, n0 = tracker.s.get(HEADING_KEY, (0.0, 0.0, t, 0))
    c = c0 + float(x[iy])
    v = v0 + (p_prior - float(Pn[iy, iy]))
    k = cfg.heading_check_sigma
    if v > 0.0 and c * c > k * k * v:
        # fading memory on the horizontal channels (docstring): their block of P scaled by
        # a^2 = C^2 / V, the factor by which the corrections outgrew their variance
        ix = np.array([lay.POS.start, lay.POS.start + 1, lay.VEL.start, lay.VEL.start + 1, lay.ATT.start,
                       lay.ATT.start + 1, lay.ATT.start + 2])
        Pn[np.ix_(ix, ix)] *= c * c / v  # P + (a^2 - 1) S P S: the channels' block scaled, the rest kept
        resets.append((float(t), "heading", "HPOS+HVEL+ATT", float(t - t0), n0 + 1, 0.0, 0.0, math.nan,
                       math.sqrt(max(Pn[lay.POS.start + i, lay.POS.start + i] for i in range(3))),
                       math.sqrt(max(Pn[lay.VEL.start + i, lay.VEL.start + i] for i in range(3))),
                       math.degrees(math.sqrt(Pn[iy, iy])), math.degrees(c)))
        tracker.s.pop(HEADING_KEY, None)
        return
    tracker.s[HEADING_KEY] = (c, v, t0, n0 + 1)


def _relevel(ep, vel, a_n, x0, P, lay, cfg, streak, wander=False):
    """A new attitude when the velocity found wrong over the streak shows a tilt beyond the
    small-angle range (``attitude_reset_deg``): TRIAD (Shuster & Oh 1981; Groves Sec. 6.1.2)
    with the specific force as the primary pair -- body: the last corrected accelerometer
    increment over its interval; navigation: f^n = a^n - g^n, a^n from the GPS velocities --
    and the body x axis along the GPS velocity as the secondary (zero sideslip: only the
    rotation about f comes from it). P's attitude block is set to the reset's accuracy
    (``attitude_reset_sd_deg``), its correlations cleared. None when the evidence is small, the
    speed below ``course_min_speed_mps`` or the vectors degenerate."""
    from .. import earth
    from ..attitude import mat_to_quat  # of C_Lb (body to the level frame): quat_bL, the nav state's
    from ..levelframe import attitude, lat_h, velocity
    from ..units import DEG

    m, j = vel
    v_gps = np.asarray(m.vel[j], float)
    if wander:  # the fix's NED vectors in the computed wander axes: C_n^w = Rz(alpha) (wander module docstring)
        c = ep.nav
        alpha = math.atan2(c[5], c[2])
        ca, sa = math.cos(alpha), math.sin(alpha)
        rz = np.array([[ca, -sa, 0.0], [sa, ca, 0.0], [0.0, 0.0, 1.0]])
        v_gps, a_n = rz @ v_gps, rz @ np.asarray(a_n, float)
    v_ins = np.asarray(velocity(ep.nav), float)
    g = earth.gravity(*lat_h(ep.nav))
    dvh = float(np.hypot(*(v_ins - v_gps)[:2]))
    tilt = dvh / (g * max(streak, 1.0))
    if tilt < cfg.attitude_reset_deg * DEG or np.hypot(v_gps[0], v_gps[1]) < cfg.course_min_speed_mps:
        return None
    f_b = np.asarray(ep.prev[3:6], float) / ep.dt_prev
    f_n = a_n - np.array([0.0, 0.0, g])

    def triad(a, b):
        t1 = a / np.linalg.norm(a)
        t2 = np.cross(t1, b)
        nt2 = np.linalg.norm(t2)
        if nt2 < 1e-3 * np.linalg.norm(b):
            return None
        t2 = t2 / nt2
        return np.column_stack([t1, t2, np.cross(t1, t2)])

    mb, mn = triad(f_b, np.array([1.0, 0.0, 0.0])), triad(f_n, v_gps)
    if mb is None or mn is None or np.linalg.norm(f_b) < 1.0:
        return None
    c_nb = mn @ mb.T
    q = np.asarray(mat_to_quat(c_nb), float)
    q_old = np.asarray(attitude(ep.nav), float)
    if float(np.dot(q, q_old)) < 0:
        q = -q
    var = (cfg.attitude_reset_sd_deg * DEG) ** 2
    diffuse(P, [(lay.ATT.start + i, var) for i in range(3)])
    return q


def reset_frame(resets):
    """resets.csv from the rows of the aided state."""
    import pandas as pd

    return pd.DataFrame(list(resets), columns=list(RESET_COLUMNS))


def _ins_velocity_ned(nav, wander):
    """The INS velocity in NED axes: the NED state's, or the wander state's as its NED output
    (wander.to_ned: v^n = Rz(alpha)^T v^w)."""
    from ..state import NAV_VEL

    if not wander:
        return nav[NAV_VEL]
    from .. import wander as wmod

    return wmod.to_ned(nav)[0][0, NAV_VEL]


def course_difference(v_ins, v_gps, sigma_v, min_speed):
    """(angle (rad) from the GPS course to the INS course, its sigma) of two NED velocities,
    or None below ``min_speed`` (Groves Sec. 10.1: course = atan2(vE, vN))."""
    sp = math.hypot(v_gps[0], v_gps[1])
    if sp < min_speed or math.hypot(v_ins[0], v_ins[1]) < min_speed:
        return None
    d = math.atan2(v_ins[1], v_ins[0]) - math.atan2(v_gps[1], v_gps[0])
    d = (d + math.pi) % (2.0 * math.pi) - math.pi
    return d, math.sqrt(2.0) * sigma_v / sp


def gps_lag_estimate(t_nav, v_nav, gps, min_speed=5.0, max_sd_s=0.1):
    """GPS time-tag lag (s, positive: the tags are late) from the GPS velocities against the
    IMU-driven acceleration of the free-inertial solution.

    A fix tagged tau late measures v(t - tau), so the acceleration of the GPS velocities over a
    fix interval is a_gps(t) = a(t - tau) = a(t) - tau j(t) (j the jerk); the free-inertial
    solution gives a_ins over the rows strictly inside each interval. Only the changes of the
    acceleration show the lag (a constant offset a tau is what an aided filter absorbs into
    its velocity error, and in a steady turn into its heading: the aided solution's own
    innovations show the lag attenuated, so the IMU-only solution is used; its slow drift does
    not correlate with j). In the horizontal plane (along and across track: a turn entry shows
    it as well as a change of thrust), regressing d = a_gps - a_ins on j = da_ins/dt (Groves 2013
    Sec. 17.3: a time-synchronization error appears as an error proportional to the rate of
    change) gives tau = -cov(d, j) / var(j), with the least-squares sd of the slope. t_nav (k,),
    v_nav (k, 3) the IMU-only solution's times and NED velocities (at least 2 rows per fix
    interval); gps with vn/ve/vd_mps. Returns (tau_s, n_intervals, sd_tau_s) or None with fewer
    than 10 usable intervals or too few changes of acceleration (sd of tau above ``max_sd_s``)."""
    if gps is None or "vn_mps" not in gps.columns or len(gps) < 12:
        return None
    tg = gps["t_s"].to_numpy(float)
    vg = gps[["vn_mps", "ve_mps", "vd_mps"]].to_numpy(float)
    t_nav = np.asarray(t_nav, float)
    v_nav = np.asarray(v_nav, float)
    eps = 1e-6
    mids, a_g, a_i = [], [], []
    for k in range(1, len(tg)):
        dt = tg[k] - tg[k - 1]
        if not 0.0 < dt <= 2.0:
            continue
        lo = np.searchsorted(t_nav, tg[k - 1] + eps, side="right")
        hi = np.searchsorted(t_nav, tg[k] - eps, side="left") - 1
        if hi - lo < 1:
            continue
        vm = 0.5 * (vg[k] + vg[k - 1])
        sp = math.hypot(vm[0], vm[1])
        if sp < min_speed:
            continue
        mids.append(0.5 * (tg[k] + tg[k - 1]))
        a_g.append((vg[k] - vg[k - 1]) / dt)
        a_i.append((v_nav[hi] - v_nav[lo]) / (t_nav[hi] - t_nav[lo]))
    if len(mids) < 10:
        return None
    mids = np.asarray(mids)
    ag, ai = np.asarray(a_g)[:, :2], np.asarray(a_i)[:, :2]
    jk = np.gradient(ai, mids, axis=0)
    d = ag - ai
    fin = np.all(np.isfinite(d) & np.isfinite(jk), axis=1)
    d, jk = d[fin] - d[fin].mean(axis=0), jk[fin] - jk[fin].mean(axis=0)
    sjj = float(np.sum(jk * jk))
    if len(d) < 10 or sjj <= 0.0:
        return None
    tau = -float(np.sum(d * jk) / sjj)
    res = d + tau * jk
    sd_tau = math.sqrt(float(np.sum(res * res)) / max(2 * len(d) - 1, 1) / sjj)  # least-squares sd of the slope
    if sd_tau > max_sd_s:
        return None  # too few changes of acceleration in the run to say anything
    return tau, int(len(d)), sd_tau
