"""The filter evaluated against truth: navigation errors, errors in the filter's own (psi or
phi) definitions, NEES with its chi-square band, GPS-outage figures, and the one builder of the
``"aided"`` block of summary.json used by ``compare``, ``run`` and every Monte Carlo run.

Nothing here runs the filter (:mod:`irsfusion.navigator`); everything takes its outputs (the
solution, its sigmas, the GPS-epoch covariances, the innovations table) and a reference.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from . import errors, metrics
from .catalog import MEASUREMENTS
# the chi-square bands live apart (no numba behind them: a report imports them), re-exported here
from .chisquare import chi2_mean_band, nees_bounds, nees_epoch_band, nees_in_epoch_band  # noqa: F401
from .timebase import epoch_index

__all__ = [
    "N_NAV_ERR", "NEES_COLUMNS", "SUMMARY_SENSORS", "errors_vs_truth", "errors_vs_truth_ecef", "errors_vs_states", "model_errors",
    "nees_series", "health_frame", "nees_bounds", "nees_stats", "outage_stats", "innovation_stats", "reset_stats", "aided_summary",
]

N_NAV_ERR = 9  # navigation error states: position (3), velocity (3), attitude (3)
NEES_COLUMNS = ("t_s", "nees", "nees_pos", "nees_vel", "nees_att")  # filter_health.csv
# innovations.csv sensor -> summary.json key prefix of its accepted / rejected counts, from the
# measurement registry (catalog.MEASUREMENTS); optional models (ZUPT, ZARU) only when present
SUMMARY_SENSORS = {m.name: m.summary_key for m in MEASUREMENTS.values()}
_OPTIONAL = frozenset(m.name for m in MEASUREMENTS.values() if m.optional)


def errors_vs_truth(nav, truth) -> dict:
    """Errors computed - true (:func:`metrics.nav_errors`) of a solution on the samples of a
    :class:`~irsfusion.trajectory.Truth`."""
    return metrics.nav_errors(nav, truth.lat, truth.lon, truth.alt, truth.vel_n, truth.quat_nb)


def errors_vs_truth_ecef(wnav, truth) -> dict:
    """Errors computed - true of a wander-frame solution (WNAV rows, :mod:`irsfusion.wander`) formed
    in ECEF and resolved in the true NED frame at the true position: position C_e^n (r_c - r_t),
    velocity C_e^n (v_c^e - v_t^e), attitude of the computed C_b^e seen in the true NED frame
    (C_e^n C_w^e C_b^w; thesis Eq. II.3), so that no computed latitude, longitude or north enters:
    valid wherever the truth is off the exact pole, for kilometre errors as well (the lat/lon
    differences of :func:`metrics.nav_errors` are not, within a few kilometres of a pole). Same
    keys as :func:`errors_vs_truth`."""
    from . import attitude, earth, wander
    from .greatcircle import _quat_batch

    w = np.asarray(wnav, float)
    c_ne = earth.mat_ne(truth.lat, truth.lon)  # (m, 3, 3) C_e^n
    r_t = getattr(truth, "pos_e", None)
    if r_t is None:
        r_t = np.column_stack(earth.lla_to_ecef(truth.lat, truth.lon, truth.alt))
    v_t = getattr(truth, "vel_e", None)
    if v_t is None:
        v_t = np.einsum("kji,kj->ki", c_ne, truth.vel_n)
    c_we = w[:, :9].reshape(-1, 3, 3)  # C_e^w
    pos = np.einsum("kij,kj->ki", c_ne, wander.ecef_position(w) - r_t)
    vel = np.einsum("kij,kj->ki", c_ne, np.einsum("kji,kj->ki", c_we, w[:, 10:13]) - v_t)
    c_bw = attitude.quat_to_mat_batch(np.ascontiguousarray(w[:, 13:17]))
    q_c = _quat_batch(np.einsum("kij,kjl,klm->kim", c_ne, np.transpose(c_we, (0, 2, 1)), c_bw))
    phi, deul = attitude.attitude_error(q_c, truth.quat_nb)
    return {"pos": pos, "vel": vel, "euler": deul, "phi": phi}


def errors_vs_states(nav, ref) -> dict:
    """Errors computed - true of a solution against reference states ``ref`` (m, 10) (lat, lon,
    alt, vN, vE, vD, quat_nb) on the same rows."""
    return metrics.nav_errors(nav, ref[:, 0], ref[:, 1], ref[:, 2], ref[:, 3:6], ref[:, 6:10])


def model_errors(nav, ref, model, lay_ints, frame="ned") -> np.ndarray:
    """(m, 9) errors of the states ``nav`` (m, 10) with respect to ``ref`` (m, 10), in the error
    definitions of the filter's model (:func:`irsfusion.errors.nav_error`: psi -- computer-frame
    position/velocity and the psi angle -- or phi), so that an error and the filter's sigma mean
    the same quantity. frame "wander": ``nav`` are WNAV rows (m, 17) and the errors those of
    :func:`irsfusion.wander_errors.nav_error` (psi in the computed wander frame; the true state's
    wander angle does not enter them)."""
    out = np.empty((len(nav), N_NAV_ERR))
    if frame == "ned":  # one compiled loop over the rows
        errors.nav_error_rows(np.ascontiguousarray(nav, float), np.ascontiguousarray(ref, float), model, lay_ints, out)
        return out
    from . import wander, wander_errors

    dx = np.zeros(N_NAV_ERR)
    phi = model == errors.PHI or model == "phi"
    if phi:  # the phi errors T e_psi at the computed state (wander_errors module docstring, phi form)
        lay9 = lay_ints._replace(n=N_NAV_ERR) if hasattr(lay_ints, "_replace") else lay_ints
        T = np.empty((N_NAV_ERR, N_NAV_ERR))
    for j in range(len(nav)):
        wander_errors.nav_error(np.ascontiguousarray(nav[j]), wander.from_ned(ref[j], 0.0), lay_ints, dx)
        if phi:
            w = nav[j]
            wander_errors.fill_T(T, tuple(w[:9]), w[9], w[10], w[11], w[12], lay9, 1.0)
            dx = T @ dx
        out[j] = dx
    return out


def nees_series(nav, ref, p9, model, layout, frame="ned") -> np.ndarray:
    """(m, 4) NEES e^T P^-1 e of the 9 navigation error states and of its position / velocity /
    attitude parts (Bar-Shalom, Li & Kirubarajan 2001, Sec. 5.4.2) at m epochs: ``nav``, ``ref``
    (m, 10) the solution and the truth there, ``p9`` (m, 9, 9) the filter's posterior
    covariance of the navigation states; errors in the filter's own definitions
    (:func:`model_errors`)."""
    e = model_errors(nav, ref, model, layout.ints, frame)
    out = np.empty((len(e), 4))
    if not len(e):
        return out
    p9 = np.asarray(p9, float)
    # stacked solves (one LAPACK call per block instead of four per epoch)
    for b, sl in enumerate((slice(0, N_NAV_ERR), layout.POS, layout.VEL, layout.ATT)):
        es = np.ascontiguousarray(e[:, sl])
        x = np.linalg.solve(p9[:, sl, sl], es[:, :, None])[:, :, 0]
        out[:, b] = (es[:, None, :] @ x[:, :, None])[:, 0, 0]  # the same dot products as e @ x per epoch
    return out


def health_frame(t, nees) -> pd.DataFrame:
    """filter_health.csv: the NEES series at its epoch times."""
    return pd.DataFrame(np.column_stack([t, nees]) if len(t) else np.zeros((0, 5)), columns=list(NEES_COLUMNS))


def nees_stats(nees) -> dict:
    """Mean NEES (9 states and the position / velocity / attitude parts) with the band of the
    9-state mean; None when there is no epoch."""
    m = len(nees)
    mean = (lambda j: float(nees[:, j].mean()) if m else None)
    return {"nees_mean": mean(0), "nees_dof": N_NAV_ERR, "nees_bounds95": nees_bounds(N_NAV_ERR, m),
            "nees_pos_mean": mean(1), "nees_vel_mean": mean(2), "nees_att_mean": mean(3)}


def outage_stats(t, err_pos, outages, window_s=60.0):
    """Per GPS outage: horizontal and vertical error at its end (the last sample before the first
    returning fix is applied: the coasting drift), and the time after GPS returns until the
    horizontal error is back below twice its RMS over the window before the outage."""
    hor = np.hypot(err_pos[:, 0], err_pos[:, 1])
    out = []
    for start, dur in outages:
        end = start + dur
        if end > t[-1]:
            continue
        ke = int(epoch_index(t, end))
        kd = max(ke - 1, 0)  # the fix at t[ke] (if any) has corrected the state stored there
        pre = (t >= start - window_s) & (t < start)
        ref = 2.0 * float(np.sqrt(np.mean(hor[pre] ** 2))) if pre.any() else float(hor[:ke].min())
        after = np.nonzero(hor[ke:] <= ref)[0]
        rec = float(t[ke + after[0]] - t[ke]) if after.size else float("nan")
        out.append({"start_s": float(start), "duration_s": float(dur), "hor_err_end_m": float(hor[kd]),
                    "ver_err_end_m": float(abs(err_pos[kd, 2])), "reconverge_s": rec})
    return out


def innovation_stats(innov) -> dict:
    """Accepted / rejected counts per sensor (``gps_accepted``, ..., :data:`SUMMARY_SENSORS`) and
    the mean NIS of each sensor present (``nis_<sensor>_mean``, gated values included); a
    sensor outside the registry (a user measurement) as ``<sensor>_accepted`` etc."""
    s = {}
    for sensor, key in SUMMARY_SENSORS.items():
        sel = innov.sensor == sensor
        if sensor in _OPTIONAL and not sel.any():
            continue
        s[f"{key}_accepted"] = int((sel & (innov.accepted == 1)).sum())
        s[f"{key}_rejected"] = int((sel & (innov.accepted == 0)).sum())
    # a sensor outside the registry (a user measurement, measurements.user): keyed by its name
    # (a user sensor's measurement with its Sensor.infos: keyed by their summary_key)
    from .measurements.registry import extension_infos

    keys = {m.name: m.summary_key for m in extension_infos()}
    user = [x for x in dict.fromkeys(innov.sensor.tolist()) if x not in SUMMARY_SENSORS]
    for sensor in user:
        sel = innov.sensor == sensor
        key = keys.get(sensor, sensor)
        s[f"{key}_accepted"] = int((sel & (innov.accepted == 1)).sum())
        s[f"{key}_rejected"] = int((sel & (innov.accepted == 0)).sum())
    for sensor in (*SUMMARY_SENSORS, *user):
        sel = innov.sensor == sensor
        if sel.any():
            s[f"nis_{sensor}_mean"] = float(innov.nis[sel].mean())
    return s


def user_infos(innov) -> dict:
    """``measurement_info``: the texts of the user sensors' measurements present in the run
    (their ``Sensor.infos``, :func:`irsfusion.measurements.registry.extension_infos`: title,
    phrase, dim, unit, components, summary_key), so that a report made later from the output
    directory titles them as the package's own; {} without any (the package's runs)."""
    from .measurements.registry import extension_infos

    present = set(innov.sensor.unique()) if len(innov) else set()
    out = {m.name: {"title": m.title, "phrase": m.phrase, "dim": m.dim, "unit": m.unit,
                    "components": list(m.components), "summary_key": m.summary_key}
           for m in extension_infos() if m.name in present}
    return {"measurement_info": out} if out else {}


def reset_stats(resets) -> dict:
    """The resets of a run (rows of :data:`irsfusion.measurements.recovery.RESET_COLUMNS`):
    ``resets`` their number, ``resets_by_sensor`` and ``reset_list`` (time, sensor, states, size)."""
    by = {}
    for r in resets:
        by[r[1]] = by.get(r[1], 0) + 1
    return {"resets": len(resets), "resets_by_sensor": by,
            "reset_list": [{"t_s": float(r[0]), "sensor": r[1], "states": r[2], "rejected_for_s": float(r[3]),
                            "d_pos_m": float(r[5]), "d_vel_mps": float(r[6])} for r in resets]}


def aided_summary(base: dict, innov, setup, nees=None, err_pos=None, sd_pos=None, resets=()) -> dict:
    """The ``"aided"`` block of summary.json, the same keys for compare, run and each Monte
    Carlo run: ``base`` (:func:`metrics.summarize` of the errors against truth, plus what the
    caller adds), NEES statistics when ``nees`` (m, 4) is given (a truth), the fraction of
    position errors inside 3 sigma (``err_pos``, ``sd_pos`` (k, 3) on the same rows), the
    innovation counts and mean NIS, the resets (:func:`reset_stats`), the error model and the
    number of states."""
    s = dict(base)
    if nees is not None:
        s.update(nees_stats(nees))
    if err_pos is not None:
        s["frac_within_3sigma"] = float((np.abs(err_pos) <= 3.0 * sd_pos).mean())
    s.update(innovation_stats(innov))
    s.update(user_infos(innov))
    s.update(reset_stats(resets))
    s.update(error_model=setup.model_name, n_states=setup.layout.n)
    return s
