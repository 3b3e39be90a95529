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
            free-inertial runs of :func:`irsfusion.pipeline.run_free_inertial` start at the
            true state, and the filter's sensor-error part (turn-on bias and scale-factor
            uncertainty from the spec). Its sigma is what the free-inertial Monte Carlo RMS
            should match.
    aided   P0 of the filter, GPS position (and velocity) and baro updates at the epochs the
            simulation delivers (outages removed), the sensor registry's sensors
            (:mod:`irsfusion.measurements.registry`: ZUPT/ZARU and NHC detected on the truth's
            ideal increments, the odometer, the magnetometer, ... at the epochs of the
            scenario's simulated tables; the filter's own ``for_chunk`` models), H and R as in
            :func:`irsfusion.navigator.run_aided` (GPS position / velocity rows written for phi
            errors and mapped by T for psi; lever-arm terms; GPS Gauss-Markov error states;
            the baro row -dr_D - b): the filter's measurement models and update path
            (Joseph form P <- (I - K H) P (I - K H)^T + K R K^T).
    The measurement order inside one IMU sample is the filter's: propagation on a grid row,
    then baro, then GPS position, then GPS velocity, then the registry's sensors in its order.

Frame: the scenario's ``[nav] frame``. In the wander-azimuth frame the psi model of
:mod:`irsfusion.wander_errors` is propagated along the truth resolved in the wander frame the
filter flies (:func:`_wander_rows`: alpha = 0 at the start, as the filter, then the frame's own
motion), with the frame's transport rate and rotation C_e^w taken exactly
(errors.discretize_transported, as filtercore's wander step) and the wander measurement rows
(:mod:`irsfusion.measurements.wander`, the registry's rows read through levelframe); the phi
model's sigmas are those of T P T^T, its exact map (wander_errors.fill_T). The columns north /
east / down are then the wander axes x_w, y_w, down, the axes of that filter's own sigmas and of
its Monte Carlo errors (montecarlo: model_errors in the frame).

Output: :func:`covariance_analysis` -> DataFrame ``t_s, free_sd_<c>..., aided_sd_<c>...`` for
the 9 navigation components ``NAV_COMPONENTS`` (NED position m, NED velocity m/s, attitude
error angle in degrees -- psi or phi, in the definitions of the chosen model), on the grid every
``decimate_s`` seconds from t = 0.
"""

from __future__ import annotations

import math
import types

import numpy as np
import pandas as pd

from .columns import ATT_SLICE, NAV_COMPONENTS  # the 9 components of its tables (the smoother's Monte Carlo's too)
from .pipeline import filter_config, filter_specs, nav_frame, output_rows, scenario_truth
from .timebase import epoch_index



def _grid_rows(nsamp: int, cov_steps: int) -> np.ndarray:
    """Rows where the filter propagates its covariance (filtercore.propagate): every multiple of
    cov_steps and the last row."""
    rows = np.arange(cov_steps, nsamp + 1, cov_steps)
    if rows.size == 0 or rows[-1] != nsamp:
        rows = np.append(rows, nsamp)
    return rows


def _epoch_rows(t, t_meas):
    """Sample at or just after each measurement time (:func:`irsfusion.timebase.epoch_index`)."""
    idx = epoch_index(t, t_meas)
    return idx[(idx < len(t)) & (idx > 0)]


def _transitions(truth, rows, model, setup):
    """Phi, Qd (m, n, n) of each covariance interval ending at ``rows``, evaluated at the true
    state of the row with the interval's mean ideal specific force and rate."""
    from . import earth, errors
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
        errors.fill_aux(F, li, setup.kernel_aux_F)  # the registry's generic blocks (as filtercore._cov_step)
        errors.fill_GQGt(GQ, c, setup.qc, li)
        # the filter's step (filtercore.propagate): the frame's rotation over the step exact
        r0 = starts[j]
        lat, h, vn, ve = truth.lat[r], truth.alt[r], truth.vel_n[r, 0], truth.vel_n[r, 1]
        errors.discretize_transported(Phi[j], Qd[j], F, GQ, T, *earth.omega_en_n(lat, h, vn, ve),  # Groves Eq. 5.44
                                      errors.mat_en9(lat, truth.lon[r]),
                                      np.array(errors.mat_en9(truth.lat[r0], truth.lon[r0])), li)
    return Phi, Qd


def _p0_propagated(setup, wt):
    """The filter's P0 in the errors propagated here: as given, or for the wander phi model the
    psi one T^-1 P0 T^-T at the truth's first row (the map's inverse, wander_errors.fill_T)."""
    from . import errors

    if wt is None or setup.model != errors.PHI:
        return setup.p0.copy()
    from . import wander_errors

    ti = np.empty((setup.layout.n, setup.layout.n))
    w = wt[0]
    wander_errors.fill_T(ti, tuple(w[:9]), w[9], w[10], w[11], w[12], setup.layout.ints, -1.0)
    return ti @ setup.p0 @ ti.T


def _sd_rows(wt, setup):
    """sd(r, P): the 1-sigma of the 9 navigation errors at row r of covariance P in the filter's
    own definitions: P as propagated (NED, and the wander psi model), or for the wander phi model
    T P T^T with T the exact psi -> phi map at the truth's row (wander_errors.fill_T)."""
    from . import errors
    from .state import N_NAV_ERR

    if wt is None or setup.model != errors.PHI:
        return lambda r, P: np.sqrt(np.maximum(np.diag(P)[:N_NAV_ERR], 0.0))
    from . import wander_errors

    T = np.empty((setup.layout.n, setup.layout.n))

    def sd(r, P):
        w = wt[r]
        wander_errors.fill_T(T, tuple(w[:9]), w[9], w[10], w[11], w[12], setup.layout.ints, 1.0)
        return np.sqrt(np.maximum(np.diag(T @ P @ T.T)[:N_NAV_ERR], 0.0))

    return sd


def _wander_rows(tr):
    """The truth as wander-azimuth state rows (m, 17): the frame integrated from the true initial
    state with alpha = 0 (as the filter starts, pipeline.initial_estimate) on the truth's ideal
    increments (wander.run_free: the truth to the mechanization's closure, millimetres to metres
    over hours, what the linearization point needs), the position, velocity and attitude of the
    truth resolved in that frame (its wander angle alpha = atan2(C[1, 2], C[0, 2]) each row)."""
    from . import wander

    w = wander.run_free(wander.from_ned(tr.nav_state(0), 0.0), np.ascontiguousarray(tr.dtheta),
                        np.ascontiguousarray(tr.dv), np.full(tr.dv.shape[0], tr.dt))
    alpha = np.arctan2(w[:, 5], w[:, 2])
    nav = tr.nav_state(np.arange(len(w)))
    return np.array([wander.from_ned(nav[k], alpha[k]) for k in range(len(w))])


def _transitions_wander(wt, truth, rows, setup):
    """:func:`_transitions` of the wander-azimuth filter (psi model, wander_errors.fill_F; the
    frame's own transport rate and rotation C_e^w taken exactly, as filtercore's wander step)
    along the truth's wander rows ``wt``."""
    from . import errors, wander, wander_errors
    from .attitude import quat_rotate, quat_to_mat

    lay = setup.layout
    n = lay.n
    starts = np.concatenate([[0], rows[:-1]])
    s_th = np.add.reduceat(truth.dtheta, starts, axis=0)
    s_dv = np.add.reduceat(truth.dv, starts, axis=0)
    s_t = np.add.reduceat(np.full(truth.dv.shape[0], truth.dt), starts)
    F, GQ = np.zeros((n, n)), np.zeros((n, n))
    Phi, Qd = np.empty((len(rows), n, n)), np.empty((len(rows), n, n))
    for j, r in enumerate(rows):
        w = wt[r]
        c = tuple(float(x) for x in w[:9])
        q = tuple(float(x) for x in w[13:17])
        T = s_t[j]
        f_w = np.array(quat_rotate(q, s_dv[j, 0] / T, s_dv[j, 1] / T, s_dv[j, 2] / T))
        cb = np.asarray(quat_to_mat(q))
        wander_errors.fill_F(F, c, w[9], w[10], w[11], w[12], f_w, cb, np.ascontiguousarray(s_th[j] / T), lay.ints,
                             setup.tau)
        errors.fill_aux(F, lay.ints, setup.kernel_aux_F)  # the registry's generic blocks (as filtercore._cov_step)
        errors.fill_GQGt(GQ, cb, setup.qc, lay.ints)
        errors.discretize_transported(Phi[j], Qd[j], F, GQ, T, *wander.transport_rate(c, w[9], w[10], w[11]), c,
                                      np.ascontiguousarray(wt[starts[j], :9]), lay.ints)
    return Phi, Qd


def _measurement_models(sc, cfg, setup, tr, gps, baro, tables):
    """(models, baro rows, baro model) of the covariance analysis on truth ``tr``: the
    registry's compiled-path sensors' models at the epochs the simulation delivers (their
    ``Sensor.covariance``: GPS position and velocity, outages removed; the baro model and its
    rows; none for a table another sensor replaces: tight GNSS replaces the fixes), then the other
    registry sensors' models on ``tables`` (:func:`irsfusion.measurements.registry.covariance_models`)."""
    from .measurements.registry import compiled_sensors, covariance_models, replaced

    if replaced(setup, {"gps": True, **tables}).get("gps") is None:  # a registry sensor replaces the fixes (tight GNSS)
        gps = None
    specs = {"gps": gps, "baro": baro}
    own = {name: s.covariance(sc, cfg, setup, tr, specs.get(name), _epoch_rows)
           for name, s in compiled_sensors().items() if s.covariance is not None}
    models = list(own["gps"])
    baro_m = own["baro"]
    # the sensor registry's models (measurements.registry): the epochs of the scenario's simulated
    # tables (their times only: H and R are evaluated at the truth)
    models += covariance_models(setup, tr, tables)
    return models, baro_m.rows, baro_m


def _registry_tables(sc, tr) -> dict:
    """The filter's mapping of the registry's tables for the scenario (registry.sim_tables of its
    simulation on the truth ``tr``: the same readings, epochs and satellites as the filter's run;
    only their times and geometry matter here; the GPS and baro fixes' models are built from the
    specs). Without ``[gnss]`` (tight GNSS's table is made from its raw observations, ``from_sim``)
    only the registry's own simulated tables (registry.simulate_tables: no IMU simulated)."""
    from .measurements import registry

    if getattr(sc, "gnss", None) is None or not sc.gnss.enabled:
        return registry.simulate_tables(sc, tr, sc.seed)
    from .simulate import simulate

    sim = simulate(sc, truth=tr)
    tables = registry.sim_tables(sim)
    for name in ("gps", "baro"):  # the fixes' models are built from the specs below
        tables.pop(name, None)
    for t in tables.values():
        if hasattr(t, "jump_test"):  # tight GNSS: no clock-jump test (z is not formed on the truth)
            t.jump_test = False
    return tables


def _sensor_states(setup, tables, tr, wt):
    """The setup with the registry sensors' own states (registry.compose_states) and their start
    (registry.start_states at the true initial state: tight GNSS's range-bias P0 by elevation)."""
    from .measurements import registry
    from .navigator import aided_start

    setup = registry.compose_states(setup, tables)
    nav0 = tr.nav_state(0) if wt is None else wt[0]
    dt = np.full(tr.dv.shape[0], tr.dt)
    st = aided_start(tr.t, tr.dtheta, tr.dv, dt, nav0, setup)
    return registry.start_states(st, setup, tables, tr.t[0])[1]


def covariance_analysis(sc, error_model=None, decimate_s: float = 1.0) -> pd.DataFrame:
    """Predicted 1-sigma of the 9 navigation error components, free-inertial and aided, on the
    truth trajectory of scenario ``sc`` (see the module docstring). ``error_model`` 'psi' /
    'phi' overrides the scenario's. Returns the DataFrame ``t_s, free_sd_north_m, ...,
    free_sd_att_down_deg, aided_sd_north_m, ..., aided_sd_att_down_deg``.

    The measurements are the filter's own models (:mod:`irsfusion.measurements`: the GPS
    position and velocity models with the truth as both the navigation state and the fix, the
    baro model's sparse row) through the filter's update path
    (:func:`irsfusion.measurements.stacked.stacked_epoch`, every fix accepted)."""
    from . import errors, filtercore
    from .measurements.base import Epoch, epoch_groups
    from .measurements.stacked import stacked_epoch
    from .measurements.registry import replaced
    from .navigator import filter_setup
    from .state import ALT, LAT, N_NAV, N_NAV_ERR, VD, VE, VN

    cfg = filter_config(sc, error_model)
    imu, gps, baro, f_imu, f_gps, f_baro = filter_specs(sc, cfg)
    frame = nav_frame(sc)
    tr = scenario_truth(sc)
    wt = _wander_rows(tr) if frame != "ned" else None  # wander: psi propagated, phi by its exact map at the output
    tables = _registry_tables(sc, tr)
    # a registry sensor replacing the fixes (tight GNSS): no GPS spec, as the filter (pipeline.aided_from_sim)
    no_fixes = replaced(types.SimpleNamespace(cfg=cfg), {"gps": True, **tables}).get("gps") is None
    setup = filter_setup(cfg, f_imu or imu, None if no_fixes else (f_gps or gps), f_baro or baro, frame=frame)
    setup = _sensor_states(setup, tables, tr, wt)
    lay = setup.layout
    li = lay.ints
    n = lay.n
    nsamp = tr.dv.shape[0]
    cov_steps = max(1, int(round(setup.cov_interval_s / tr.dt)))
    grid = _grid_rows(nsamp, cov_steps)
    Phi, Qd = _transitions(tr, grid, setup.model, setup) if wt is None else _transitions_wander(wt, tr, grid, setup)

    models, b_rows, baro_m = _measurement_models(sc, cfg, setup, tr, gps, baro, tables)
    groups = epoch_groups(models)
    g_rows = np.array([r for r, _ in groups], np.int64)
    out = output_rows(nsamp + 1, tr.dt, decimate_s)
    events = np.unique(np.concatenate([grid, b_rows, g_rows, out]))
    is_grid = np.isin(events, grid)
    n_baro = np.zeros(nsamp + 1, np.int64)
    np.add.at(n_baro, b_rows, 1)
    is_out = np.zeros(nsamp + 1, bool)
    is_out[out] = True
    grid_pos = {int(r): j for j, r in enumerate(grid)}

    p_aid = _p0_propagated(setup, wt)
    p_free = p_aid.copy()
    p_free[lay.nav, :] = 0.0
    p_free[:, lay.nav] = 0.0
    sd_free = np.empty((len(out), N_NAV_ERR))
    sd_aid = np.empty((len(out), N_NAV_ERR))
    hidx, hval = baro_m.row()
    xb = np.zeros(n)
    avec = np.zeros((2, n))  # filtercore.scalar_update's scratch
    T = np.empty((n, n))
    needs_T = setup.error_model.needs_T and wt is None
    ep = Epoch(0.0, np.zeros(N_NAV if wt is None else wt.shape[1]), np.zeros(n), np.zeros(6), tr.dt)
    sd_of = _sd_rows(wt, setup)

    def to_model(H):
        if needs_T:
            errors.fill_T(T, ep.nav[LAT], ep.nav[ALT], ep.nav[VN], ep.nav[VE], ep.nav[VD], li, 1.0)
            return H @ T
        return H

    k_out = gi = 0
    if out[0] == 0:
        sd_free[0], sd_aid[0] = sd_of(0, p_free), sd_of(0, p_aid)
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
            filtercore.scalar_update(xb, p_aid, hidx, hval, 0.0, baro_m.r, math.inf, avec)
        while gi < len(groups) and groups[gi][0] == r:  # each group one update (a second epoch of a model on a row: the next)
            ep.t, ep.t_decay = float(tr.t[r]), float(tr.t[r])
            ep.nav[:] = np.concatenate([[tr.lat[r], tr.lon[r], tr.alt[r]], tr.vel_n[r], tr.quat_nb[r]]) if wt is None \
                else wt[r]
            ep.prev[:3], ep.prev[3:] = tr.dtheta[r - 1], tr.dv[r - 1]
            stacked_epoch(groups[gi][1], ep, p_aid, to_model, lambda dim, key=None: math.inf)
            gi += 1
        if is_out[r]:
            sd_free[k_out], sd_aid[k_out] = sd_of(r, p_free), sd_of(r, p_aid)
            k_out += 1
    sd_free[:, ATT_SLICE] = np.degrees(sd_free[:, ATT_SLICE])  # radians inside, degrees in the table
    sd_aid[:, ATT_SLICE] = np.degrees(sd_aid[:, ATT_SLICE])
    cols = {"t_s": tr.t[out]}
    for i, c in enumerate(NAV_COMPONENTS):
        cols[f"free_sd_{c}"] = sd_free[:, i]
    for i, c in enumerate(NAV_COMPONENTS):
        cols[f"aided_sd_{c}"] = sd_aid[:, i]
    return pd.DataFrame(cols)
