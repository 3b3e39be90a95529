"""Covariance analysis: linear propagation of the error-state covariance along the truth
trajectory, no sampling (Gelb, *Applied Optimal Estimation*, 1974, Sec. 4.2 / 7.1; Maybeck,
*Stochastic Models, Estimation and Control* vol. 1, Sec. 6.8 "covariance analysis").

What is propagated
    The filter's own model: the psi or phi error model of :mod:`irsfusion.errors`
    (``fill_F``, ``fill_GQGt``, ``discretize_into``), its process noise, initial covariance and
    measurement noise from :func:`irsfusion.navigator.filter_setup` -- the same specs the aided
    filter believes in (``[filter] imu_spec`` etc. when the scenario sets them). F is evaluated
    at the *true* state at the end of each covariance interval with the mean specific force and
    rate of the *ideal* increments over the interval, on the same fixed grid (every
    ``cov_interval_s``) as the filter (:mod:`irsfusion.filtercore`), so the only difference from
    the filter's own P is the linearisation point (truth instead of the estimate) and the gate
    (every fix is accepted here).

Two runs share the transition matrices
    free    no measurement; P0 with zero navigation-state part (POS, VEL, ATT) because the
            free-inertial runs of :func:`irsfusion.navigator.run_free_inertial` start at the
            true state, and the filter's sensor-error part (turn-on bias and scale-factor
            uncertainty from the spec). Its sigma is what the free-inertial Monte Carlo RMS
            should match.
    aided   P0 of the filter, GPS position (and velocity) and baro updates at the epochs the
            simulation delivers (outages removed), H and R as in
            :func:`irsfusion.navigator.run_aided` (GPS position / velocity rows written for phi
            errors and mapped by T for psi; lever-arm terms; GPS Gauss-Markov error states;
            the baro row -dr_D - b), Joseph update P <- (I - K H) P (I - K H)^T + K R K^T.
    The measurement order inside one IMU sample is the filter's: propagation on a grid row,
    then baro, then GPS position, then GPS velocity.

Output: :func:`covariance_analysis` -> DataFrame ``t_s, free_sd_<c>..., aided_sd_<c>...`` for
the 9 navigation components ``NAV_COMPONENTS`` (NED position m, NED velocity m/s, attitude
error angle in degrees -- psi or phi, in the definitions of the chosen model), on the grid every
``decimate_s`` seconds from t = 0.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
import pandas as pd

# attitude: the error angle vector (psi or phi) in NED components, in degrees at this output edge
NAV_COMPONENTS = ("north_m", "east_m", "down_m", "vn_mps", "ve_mps", "vd_mps", "att_north_deg", "att_east_deg", "att_down_deg")
ATT_SLICE = slice(6, 9)  # the attitude components of NAV_COMPONENTS (radians inside, degrees in the tables)


def filter_specs(sc, cfg):
    """(simulating IMU, GPS, baro specs, filter-belief IMU, GPS, baro specs) of a scenario, as
    :func:`irsfusion.pipeline.run_compare` resolves them (the filter's default to the
    simulating ones)."""
    from .sensors.baro import load_baro_spec
    from .sensors.gps import load_gps_spec
    from .sensors.imu import load_imu_spec
    from .simulate import resolve_imu_spec

    imu = resolve_imu_spec(sc)
    gps = load_gps_spec(sc.gps.spec, sc.path, "gps.spec") if sc.gps.enabled else None
    baro = load_baro_spec(sc.baro.spec, sc.path, "baro.spec") if sc.baro.enabled else None
    f_imu = load_imu_spec(cfg.imu_spec, sc.path, "filter.imu_spec") if cfg.imu_spec else None
    f_gps = load_gps_spec(cfg.gps_spec, sc.path, "filter.gps_spec") if cfg.gps_spec else None
    f_baro = load_baro_spec(cfg.baro_spec, sc.path, "filter.baro_spec") if cfg.baro_spec else None
    return imu, gps, baro, f_imu, f_gps, f_baro


def filter_config(sc, error_model=None):
    """The scenario's filter configuration with ``error_model`` overriding its model."""
    cfg = sc.filter if error_model is None else dataclasses.replace(sc.filter, error_model=error_model)
    cfg.validate()
    return cfg


@functools.lru_cache(maxsize=2)
def truth_of(initial, segments, dt):
    """The truth trajectory of a flight (it depends on the flight only, never on the seed):
    generated once per process and kept for the next call (two flights at most)."""
    from . import trajectory

    return trajectory.generate(initial, segments, dt)


def scenario_truth(sc):
    return truth_of(sc.initial, sc.segments, sc.dt)


def output_rows(n_samples: int, dt: float, decimate_s: float) -> np.ndarray:
    """Sample indices of the decimated output grid: every ``decimate_s`` (a whole number of IMU
    samples, at least one) from sample 0, the last sample included when the duration is not a
    whole number of steps."""
    if not decimate_s > 0:
        raise ValueError(f"decimate_s must be > 0, got {decimate_s}")
    step = max(1, int(round(decimate_s / dt)))
    rows = np.arange(0, n_samples, step)
    if rows[-1] != n_samples - 1:
        rows = np.append(rows, n_samples - 1)
    return rows


def _grid_rows(nsamp: int, cov_steps: int) -> np.ndarray:
    """Rows where the filter propagates its covariance (filtercore.propagate): every multiple of
    cov_steps and the last row."""
    rows = np.arange(cov_steps, nsamp + 1, cov_steps)
    if rows.size == 0 or rows[-1] != nsamp:
        rows = np.append(rows, nsamp)
    return rows


def _epoch_rows(t, t_meas):
    """Sample at or just after each measurement time (navigator._epoch_indices)."""
    idx = np.searchsorted(t, np.asarray(t_meas, float) - 1e-9)
    return idx[(idx < len(t)) & (idx > 0)]


def _transitions(truth, rows, model, setup):
    """Phi, Qd (m, n, n) of each covariance interval ending at ``rows``, evaluated at the true
    state of the row with the interval's mean ideal specific force and rate."""
    from . import errors
    from .attitude import quat_rotate, quat_to_mat

    lay = setup.layout
    li = lay.ints
    n = lay.n
    starts = np.concatenate([[0], rows[:-1]])
    dt = np.full(truth.dv.shape[0], truth.dt)
    s_th = np.add.reduceat(truth.dtheta, starts, axis=0)
    s_dv = np.add.reduceat(truth.dv, starts, axis=0)
    s_t = np.add.reduceat(dt, starts)
    F = np.zeros((n, n))
    GQ = np.zeros((n, n))
    Phi = np.empty((len(rows), n, n))
    Qd = np.empty((len(rows), n, n))
    f_n = np.empty(3)
    tau = setup.tau
    for j, r in enumerate(rows):
        q = tuple(float(x) for x in truth.quat_nb[r])
        T = s_t[j]
        f_n[:] = quat_rotate(q, s_dv[j, 0] / T, s_dv[j, 1] / T, s_dv[j, 2] / T)
        c = quat_to_mat(q)
        w_b = np.ascontiguousarray(s_th[j] / T)
        errors.fill_F(F, model, truth.lat[r], truth.alt[r], truth.vel_n[r, 0], truth.vel_n[r, 1], truth.vel_n[r, 2],
                      f_n, c, w_b, li, tau)
        errors.fill_GQGt(GQ, c, setup.qc, li)
        errors.discretize_into(Phi[j], Qd[j], F, GQ, T)
    return Phi, Qd


def _joseph(P, H, R):
    """Covariance-only Kalman update in Joseph form."""
    S = H @ P @ H.T + R
    K = np.linalg.solve(S, H @ P).T  # P H^T S^-1 (S, P symmetric)
    A = np.eye(P.shape[0]) - K @ H
    P = A @ P @ A.T + K @ R @ K.T
    return 0.5 * (P + P.T)


def covariance_analysis(sc, error_model=None, decimate_s: float = 1.0) -> pd.DataFrame:
    """Predicted 1-sigma of the 9 navigation error components, free-inertial and aided, on the
    truth trajectory of scenario ``sc`` (see the module docstring). ``error_model`` 'psi' /
    'phi' overrides the scenario's. Returns the DataFrame ``t_s, free_sd_north_m, ...,
    free_sd_att_down_deg, aided_sd_north_m, ..., aided_sd_att_down_deg``."""
    from . import earth, errors, filtercore
    from .attitude import quat_to_mat
    from .navigator import filter_setup
    from .sensors import gps as gps_mod

    cfg = filter_config(sc, error_model)
    imu, gps, baro, f_imu, f_gps, f_baro = filter_specs(sc, cfg)
    setup = filter_setup(cfg, f_imu or imu, f_gps or gps, f_baro or baro)
    tr = scenario_truth(sc)
    lay = setup.layout
    li = lay.ints
    n = lay.n
    nsamp = tr.dv.shape[0]
    cov_steps = max(1, int(round(setup.cov_interval_s / tr.dt)))
    grid = _grid_rows(nsamp, cov_steps)
    Phi, Qd = _transitions(tr, grid, setup.model, setup)

    # measurement epochs, as the simulation delivers them (GPS outages removed)
    if gps is not None:
        g_t = tr.t[gps_mod.epoch_indices(tr.t, gps.rate_hz)]
        keep = np.ones(len(g_t), bool)
        for start, dur in sc.gps.outages:
            keep &= ~((g_t >= start) & (g_t < start + dur))
        g_rows = _epoch_rows(tr.t, g_t[keep])
        has_vel = bool(cfg.gps_velocity and gps.velocity)
    else:
        g_rows, has_vel = np.zeros(0, np.int64), False
    b_rows = _epoch_rows(tr.t, tr.t[gps_mod.epoch_indices(tr.t, baro.rate_hz)]) if baro is not None else np.zeros(0, np.int64)

    out = output_rows(nsamp + 1, tr.dt, decimate_s)
    events = np.unique(np.concatenate([grid, b_rows, g_rows, out]))
    is_grid = np.isin(events, grid)
    n_baro = np.zeros(nsamp + 1, np.int64)
    np.add.at(n_baro, b_rows, 1)
    is_gps = np.zeros(nsamp + 1, bool)
    is_gps[g_rows] = True
    is_out = np.zeros(nsamp + 1, bool)
    is_out[out] = True
    grid_pos = {int(r): j for j, r in enumerate(grid)}

    p_aid = setup.p0.copy()
    p_free = setup.p0.copy()
    nav_part = slice(0, lay.BG.start)
    p_free[nav_part, :] = 0.0
    p_free[:, nav_part] = 0.0
    sd_free = np.empty((len(out), 9))
    sd_aid = np.empty((len(out), 9))
    lever = np.asarray(sc.gps.lever_arm_m, float)
    hidx = np.array([lay.POS.start + 2, lay.BARO.start])
    hval = np.array([-1.0, -1.0])
    xb = np.zeros(n)
    avec = np.zeros(n)
    T = np.empty((n, n))
    gsl = lay.GPS
    k_out = 0
    if out[0] == 0:
        sd_free[0] = np.sqrt(np.diag(p_free)[:9])
        sd_aid[0] = np.sqrt(np.diag(p_aid)[:9])
        k_out = 1
    for r, on_grid in zip(events, is_grid):
        r = int(r)
        if r == 0:
            continue
        if on_grid:
            j = grid_pos[r]
            p_aid = Phi[j] @ p_aid @ Phi[j].T + Qd[j]
            p_free = Phi[j] @ p_free @ Phi[j].T + Qd[j]
        for _ in range(n_baro[r]):
            xb[:] = 0.0
            filtercore.scalar_update(xb, p_aid, hidx, hval, 0.0, setup.baro_sigma**2, math.inf, avec)
        if is_gps[r]:
            lat, lon, alt = tr.lat[r], tr.lon[r], tr.alt[r]
            q = tr.quat_nb[r]
            if setup.model == errors.PSI:
                errors.fill_T(T, lat, alt, tr.vel_n[r, 0], tr.vel_n[r, 1], tr.vel_n[r, 2], li, 1.0)
            _, H, R = gps_mod.gps_position_measurement(lat, lon, alt, q, lat, lon, alt, lever, setup.gps_sigma_ne,
                                                       setup.gps_sigma_d, n)
            if gsl is not None:
                H[:, gsl] = -np.eye(3)
            p_aid = _joseph(p_aid, H @ T if setup.model == errors.PSI else H, R)
            if has_vel:
                c_bn = quat_to_mat(tuple(float(x) for x in q)).T
                w_eb = tr.dtheta[r - 1] / tr.dt - c_bn @ np.array(earth.omega_ie_n(lat))
                v = tr.vel_n[r]
                _, H, R = gps_mod.gps_velocity_measurement(v[0], v[1], v[2], q, v[0], v[1], v[2], lever, w_eb,
                                                           setup.gps_vel_sigma, n)
                p_aid = _joseph(p_aid, H @ T if setup.model == errors.PSI else H, R)
        if is_out[r]:
            sd_free[k_out] = np.sqrt(np.maximum(np.diag(p_free)[:9], 0.0))
            sd_aid[k_out] = np.sqrt(np.maximum(np.diag(p_aid)[:9], 0.0))
            k_out += 1
    sd_free[:, ATT_SLICE] = np.degrees(sd_free[:, ATT_SLICE])  # radians inside, degrees in the table
    sd_aid[:, ATT_SLICE] = np.degrees(sd_aid[:, ATT_SLICE])
    cols = {"t_s": tr.t[out]}
    for i, c in enumerate(NAV_COMPONENTS):
        cols[f"free_sd_{c}"] = sd_free[:, i]
    for i, c in enumerate(NAV_COMPONENTS):
        cols[f"aided_sd_{c}"] = sd_aid[:, i]
    return pd.DataFrame(cols)
