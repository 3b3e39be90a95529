"""Free-inertial and aided runs: short drivers that delegate to the compiled kernels."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from . import metrics, strapdown


@dataclasses.dataclass(frozen=True)
class FreeResult:
    t: np.ndarray
    nav: np.ndarray  # (n+1, 10)
    err: dict
    summary: dict


def run_free_inertial(sim) -> FreeResult:
    """Pure IRS mechanization of the simulated (error-laden) IMU from the true initial state;
    no aiding at all, vertical channel included."""
    tr = sim.truth
    nav = strapdown.run_free(sim.nav0(), np.ascontiguousarray(sim.imu.dtheta), np.ascontiguousarray(sim.imu.dv), sim.dt)
    err = metrics.nav_errors(nav, tr.lat, tr.lon, tr.alt, tr.vel_n, tr.quat_nb)
    return FreeResult(tr.t, nav, err, metrics.summarize(tr.t, err))


# ---- aided run -----------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class FilterSetup:
    """Everything the aided loop needs from the specs, in SI, built once."""

    model: int  # the error model's code for the compiled kernels (catalog.ERROR_MODELS)
    model_name: str
    layout: object  # state.StateLayout
    noise: object  # state.NoiseParams
    qc: np.ndarray
    tau: tuple  # state.Taus
    p0: np.ndarray  # (n, n)
    gps_sigma_ne: float
    gps_sigma_d: float
    gps_vel_sigma: float
    baro_sigma: float
    gate_probability: float
    cov_interval_s: float
    # variance (m^2, N E D) of the GPS Gauss-Markov error the filter carries as states (zeros
    # without them): the part of a log's per-fix sd that is not white measurement noise
    gps_state_var_ned: tuple = (0.0, 0.0, 0.0)
    cfg: object = None  # the scenario.FilterConfig it was built from (measurement models read their keys)

    @property
    def error_model(self):
        """The registered error model (catalog.ErrorModel)."""
        from .catalog import ERROR_MODELS

        return ERROR_MODELS[self.model_name]


def filter_setup(cfg, imu_spec, gps_spec=None, baro_spec=None) -> FilterSetup:
    """The filter's process noise, initial covariance and measurement noise from the specs it
    believes in (which may differ from the simulating specs: filter mismatch).

    The state layout is composed of the blocks its parts contribute (:mod:`irsfusion.state`):
    the navigation error, the IMU biases (and scale factors), the baro bias of the baro model and
    the GPS Gauss-Markov error of the GPS position model. Bias states are modelled as random
    walks started from the turn-on uncertainty; the in-run Gauss-Markov drift of the spec enters
    as the random-walk intensity q = 2 sigma^2 / tau + rw^2 (Brown & Hwang Sec. 2.9; a
    conservative bound on a first-order Markov process over the flight). GPS Gauss-Markov error:
    states when ``cfg.gps_error_states`` (and the spec has one), otherwise its variance is added
    to R."""
    from . import catalog, state
    from .measurements.baro import Baro
    from .measurements.gps import gm_states
    from .units import DEG

    em = catalog.error_model(cfg.error_model)
    gps_states = gm_states(gps_spec, cfg)
    lay = state.layout_from_blocks(state.NAV_ERROR + state.IMU_BIAS + Baro.blocks +
                                   (state.IMU_SCALE if cfg.scale_factor_states else ()) +
                                   ((state.GPS,) if gps_states else ()))
    si = imu_spec.si()

    def rw(sig, tau, rw0):
        return math.sqrt(rw0 * rw0 + (2.0 * sig * sig / tau if sig > 0 else 0.0))

    bsig = baro_spec.bias_sigma_m if baro_spec is not None else 0.0
    bfix = baro_spec.bias_m if baro_spec is not None else 0.0
    bgm = baro_spec.gm_sigma_m if baro_spec is not None else 0.0
    btau = baro_spec.gm_tau_s if baro_spec is not None and baro_spec.gm_tau_s > 0 else 600.0
    noise = state.NoiseParams(
        gyro_arw=si.gyro_arw_rad_rt_s, accel_vrw=si.accel_vrw_mps_rt_s,
        gyro_bias_rw=rw(si.gyro_bias_gm_sigma_radps, max(si.gyro_bias_gm_tau_s, 1e-9), si.gyro_bias_rw_radps_rt_s),
        accel_bias_rw=rw(si.accel_bias_gm_sigma_mps2, max(si.accel_bias_gm_tau_s, 1e-9), si.accel_bias_rw_mps2_rt_s),
        baro_bias_rw=rw(bgm, btau, 0.0),
        gyro_scale_rw=rw(si.gyro_scale_instab_sigma, max(si.gyro_scale_instab_tau_s, 1e-9), 0.0),
        accel_scale_rw=rw(si.accel_scale_instab_sigma, max(si.accel_scale_instab_tau_s, 1e-9), 0.0),
        gps_tau=gps_spec.gm_tau_s if gps_states else math.inf,
    )
    qc = state.noise_intensity(noise, lay)
    p0 = np.zeros((lay.n, lay.n))
    d = np.zeros(lay.n)
    d[lay.POS] = cfg.init_pos_sd_m
    d[lay.VEL] = cfg.init_vel_sd_mps
    d[lay.ATT] = np.asarray(cfg.init_att_sd_deg) * DEG
    d[lay.BG] = np.hypot(si.gyro_bias_sigma_radps, si.gyro_bias_gm_sigma_radps)
    d[lay.BA] = np.hypot(si.accel_bias_sigma_mps2, si.accel_bias_gm_sigma_mps2)
    d[lay.BARO] = max(math.sqrt(bsig**2 + bfix**2 + bgm**2), 1.0)
    if lay.scale_factors:
        d[lay.SG] = np.hypot(si.gyro_scale_sigma, si.gyro_scale_instab_sigma)
        d[lay.SA] = np.hypot(si.accel_scale_sigma, si.accel_scale_instab_sigma)
    if gps_states:
        # GPS receiver error, first-order Gauss-Markov: q = 2 sigma^2 / tau per axis (Brown & Hwang Sec. 2.9)
        sg_ned = np.array([gps_spec.gm_sigma_h_m, gps_spec.gm_sigma_h_m, gps_spec.gm_sigma_v_m])
        d[lay.GPS] = sg_ned
        qc[lay.W_GPS] = 2.0 * sg_ned**2 / gps_spec.gm_tau_s
    d = np.maximum(d, 1e-12)  # an ideal spec still needs a positive-definite P0
    p0[np.diag_indices(lay.n)] = d * d
    s_ne, s_d = gps_spec.position_sigma_m(include_gm=not gps_states) if gps_spec is not None else (1.0, 1.0)
    return FilterSetup(
        em.code, em.name, lay, noise,
        qc, noise.taus, p0,
        s_ne, s_d, gps_spec.sigma_vel_mps if gps_spec is not None else 0.1,
        math.sqrt(baro_spec.variance_m2(include_gm=False)) if baro_spec is not None else 1.0,
        cfg.gate_probability, cfg.cov_interval_s,
        tuple(float(x) for x in d[lay.GPS] ** 2) if gps_states else (0.0, 0.0, 0.0),
        cfg,
    )


@dataclasses.dataclass(frozen=True)
class AidedResult:
    t: np.ndarray
    nav: np.ndarray  # (n+1, 10)
    sd: np.ndarray  # (n+1, n_states) filter 1-sigma (in the model's own error definitions)
    est: np.ndarray  # (n+1, n_states) accumulated sensor-error estimates (sensor slices only)
    err: dict
    summary: dict
    innovations: object  # DataFrame
    health: object  # DataFrame: NEES at GPS epochs
    setup: FilterSetup


def _epoch_indices(t_grid, t_meas):
    """IMU sample at or just after each measurement time, and the time offset (s) back to it
    (:func:`irsfusion.measurements.base.epoch_rows`)."""
    from .measurements.base import epoch_rows

    return epoch_rows(t_grid, t_meas)


@dataclasses.dataclass(frozen=True)
class AidedState:
    """The aided filter between two chunks of a run (:func:`run_aided_chunk`): everything the
    loop carries from one IMU sample to the next. Arrays are copied in and out, never shared.

    nav (10,) navigation state at the chunk's last sample; P (n, n) covariance; est (n,)
    accumulated sensor-error estimates; prev (6,) the last corrected increments (coning and
    sculling); acc (7,) increments and time accumulated since the last covariance grid point;
    t_decay the time the GPS Gauss-Markov estimates were last decayed to; row0 the run's sample
    index of the next chunk's first row (its t[0]); cov_steps the covariance grid step; carry
    what the IMU-derived measurements (:data:`irsfusion.measurements.IMU_DERIVED`) carry from
    one chunk to the next, by name (e.g. the ZUPT detector's window)."""

    nav: np.ndarray
    P: np.ndarray
    est: np.ndarray
    prev: np.ndarray
    acc: np.ndarray
    t_decay: float
    row0: int
    cov_steps: int
    carry: tuple = ()  # ((name, value), ...)


def aided_start(t, dtheta, dv, dt, nav0, setup: FilterSetup) -> AidedState:
    """The state at the start of a run: nav0, P0, no sensor-error estimate; the first interval's
    own increments stand in for its predecessor (coning/sculling terms zero); the covariance grid
    step (and the IMU-derived measurements' start carry) from the median IMU interval of (the
    first chunk of) the run."""
    from .measurements import IMU_DERIVED

    n = setup.layout.n
    prev = np.concatenate([dtheta[0], dv[0]]).astype(float) if len(dtheta) else np.zeros(6)
    cov_steps = max(1, int(round(setup.cov_interval_s / float(np.median(dt))))) if len(dt) else 1
    carry = tuple((name, m.start(setup, dt)) for name, m in IMU_DERIVED.items())
    return AidedState(np.array(nav0, float), setup.p0.copy(), np.zeros(n), prev, np.zeros(7), float(t[0]), 0,
                      cov_steps, carry)


def fix_white_variance(gps, setup: FilterSetup):
    """(var, bad) of a GPS table's own sd columns against the Gauss-Markov variance the filter
    carries as states (:func:`irsfusion.measurements.gps.fix_white_variance`)."""
    from .measurements.gps import fix_white_variance as fwv

    return fwv(gps, setup.gps_state_var_ned)


def measurements_in(df, t):
    """The rows of a measurement table (t_s) that belong to the chunk on sample times t: those
    whose IMU sample (at or just after t_s, as :func:`_epoch_indices`) is t[1:], i.e. t_s - 1e-9
    in (t[0], t[-1]]. Consecutive chunks take every row of a run exactly once."""
    if df is None:
        return None
    tm = df["t_s"].to_numpy() - 1e-9
    return df[(tm > t[0]) & (tm <= t[-1])]


def run_aided(t, dtheta, dv, dt, nav0, setup: FilterSetup, gps=None, baro=None, lever_arm_b=(0.0, 0.0, 0.0),
              use_gps_velocity=True):
    """Closed-loop error-state EKF: the IRS mechanization at the IMU rate, covariance on a fixed
    grid every cov_interval_s, baro updates inside the compiled loop, the other measurement
    models (GPS position and velocity, ZUPT/ZARU when configured; :mod:`irsfusion.measurements`)
    through one update path; chi-square gating; feedback of position, velocity, attitude and
    sensor errors, then reset (Groves Sec. 14.1.4).

    t (n+1,) sample times; dtheta, dv (n, 3) raw increments; dt (n,); nav0 (10,) initial
    estimate. gps: DataFrame t_s, lat_deg, lon_deg, alt_m (+ vn/ve/vd_mps) (+ sd_north_m,
    sd_east_m, sd_down_m: that fix's position noise, used instead of the spec's sigmas; with GPS
    Gauss-Markov states they stand for the white part); baro: t_s, alt_m.
    Returns (nav (n+1, 10), sd (n+1, n_states), est (n+1, n_states), innovations DataFrame,
    (gps epoch indices, their posterior 9x9 covariances)). One :func:`run_aided_chunk` from
    :func:`aided_start`."""
    state = aided_start(t, dtheta, dv, dt, nav0, setup)
    return run_aided_chunk(t, dtheta, dv, dt, state, setup, gps, baro, lever_arm_b, use_gps_velocity, final=True)[:5]


INNOVATION_COLUMNS = ("t_s", "sensor", "dim", "nis", "accepted", "y0", "y1", "y2", "sd_y0", "sd_y1", "sd_y2")


def _pad3(v):
    v = np.asarray(v, float)
    return tuple(v) + (math.nan,) * (3 - len(v))


def chunk_measurements(t, dtheta, dv, dt, state: AidedState, setup: FilterSetup, gps=None, baro=None,
                       lever_arm_b=(0.0, 0.0, 0.0), use_gps_velocity=True):
    """The measurement models of one chunk, in the filter's order at one IMU sample: the compiled
    baro model, then GPS position and velocity (those present), then the models derived from the
    IMU stream itself (:data:`irsfusion.measurements.IMU_DERIVED`: ZUPT/ZARU when configured);
    and the carry of the latter after the chunk."""
    from .measurements import IMU_DERIVED
    from .measurements.baro import Baro
    from .measurements.gps import gps_for_chunk

    baro_m = Baro.for_chunk(setup.layout, setup.baro_sigma, t, baro)
    pos, vel = gps_for_chunk(setup, t, gps, lever_arm_b, use_gps_velocity)
    models = [pos] + ([vel] if vel is not None else [])
    carry = dict(state.carry)
    for name, m in IMU_DERIVED.items():
        ms, carry[name] = m.for_chunk(setup, carry.get(name), state.row0, dtheta, dv, dt)
        models += ms
    return baro_m, models, tuple(carry.items())


def run_aided_chunk(t, dtheta, dv, dt, state: AidedState, setup: FilterSetup, gps=None, baro=None,
                    lever_arm_b=(0.0, 0.0, 0.0), use_gps_velocity=True, final=True):
    """:func:`run_aided` over one chunk of a run from ``state`` (:func:`aided_start` for the
    first chunk, then the state returned by the previous chunk; t[0] of a chunk is the previous
    chunk's t[-1]). gps and baro: the chunk's rows (:func:`measurements_in`). final: this chunk
    ends the run (the covariance is propagated to its last sample). Consecutive chunks equal one
    call on the whole run bit for bit. Returns run_aided's 5-tuple (row 0 = the state passed in,
    indices local to the chunk) and the state after the chunk's last sample."""
    import pandas as pd

    from . import errors, filtercore, kalman
    from .measurements.base import Epoch, apply_epoch, epoch_groups
    from .state import ALT, LAT, N_NAV, N_NAV_ERR, VD, VE, VN

    lay = setup.layout
    li = lay.ints
    n = lay.n
    nsamp = dtheta.shape[0]
    dtheta = np.ascontiguousarray(dtheta, float)
    dv = np.ascontiguousarray(dv, float)
    dt = np.ascontiguousarray(dt, float)
    nav = np.array(state.nav, float)
    P = np.array(state.P, float)
    est = np.array(state.est, float)
    prev = np.array(state.prev, float)
    acc = np.array(state.acc, float)
    row0, cov_steps = int(state.row0), int(state.cov_steps)
    nav_out = np.empty((nsamp + 1, N_NAV))
    sd_out = np.empty((nsamp + 1, n))
    est_out = np.empty((nsamp + 1, n))
    nav_out[0] = nav
    sd_out[0] = np.sqrt(np.diag(P))
    est_out[0] = est
    work = np.zeros((6, n, n))

    baro_m, models, carry = chunk_measurements(t, dtheta, dv, dt, state, setup, gps, baro, lever_arm_b,
                                                use_gps_velocity)
    b_rec = np.zeros((len(baro_m.rows), 4))
    b_thr = kalman.gate_threshold(1, setup.gate_probability)
    b_hidx, b_hval = baro_m.row()
    thresholds = {}

    def gate(dim):
        if dim not in thresholds:
            thresholds[dim] = kalman.gate_threshold(dim, setup.gate_probability)
        return thresholds[dim]

    def run_to(k, kk, jb):
        return filtercore.propagate(nav, P, est, prev, k, kk, dtheta, dv, dt, setup.model, li, setup.tau, setup.qc,
                                    cov_steps, row0, final, work, acc, nav_out, sd_out, est_out,
                                    baro_m.rows, baro_m.alt, baro_m.back, jb, b_hidx, b_hval, baro_m.r, b_thr, b_rec)

    T = np.empty((n, n))
    needs_T = setup.error_model.needs_T

    def to_model(H):
        """Measurement rows are written for phi-convention errors; psi: H_psi = H_phi T."""
        if needs_T:
            errors.fill_T(T, nav[LAT], nav[ALT], nav[VN], nav[VE], nav[VD], li, 1.0)
            return H @ T
        return H

    innov = []
    nees_idx, nees_p = [], []
    ep = Epoch(float(t[0]), nav, est, prev, 1.0, state.t_decay)
    k, jb = 0, 0
    for kk, group in epoch_groups(models):
        if kk > k:
            jb = run_to(k, kk, jb)
            k = kk
        ep.t, ep.dt_prev = t[kk], dt[kk - 1]
        x, done = apply_epoch(group, ep, np.zeros(n), P, to_model, gate)
        for m, inn in done:
            sd_y = np.sqrt(np.diag(inn.S))
            if m.dim == 3:
                innov.append((t[kk], m.name, 3, inn.nis, inn.accepted, *inn.y, *sd_y))
            else:
                innov.append((t[kk], m.name, m.dim, inn.nis, inn.accepted, *_pad3(inn.y), *_pad3(sd_y)))
        if np.any(x):  # closed-loop feedback and reset
            nav[:] = errors.remove_error(nav, x, setup.model, li)
            est[lay.sensor] += x[lay.sensor]
        nav_out[kk] = nav
        sd_out[kk] = np.sqrt(np.diag(P))
        est_out[kk] = est
        if any(m.nees_epoch for m, _ in group):
            nees_idx.append(kk)
            nees_p.append(P[:N_NAV_ERR, :N_NAV_ERR].copy())
    if k < nsamp:
        jb = run_to(k, nsamp, jb)
    cols = list(INNOVATION_COLUMNS)
    frames = [pd.DataFrame(innov, columns=cols)]
    if len(baro_m.rows):
        nanc = np.full(len(baro_m.rows), np.nan)
        frames.append(pd.DataFrame({"t_s": t[baro_m.rows], "sensor": baro_m.name, "dim": baro_m.dim, "nis": b_rec[:, 0],
                                    "accepted": b_rec[:, 1].astype(bool), "y0": b_rec[:, 2], "y1": nanc, "y2": nanc,
                                    "sd_y0": b_rec[:, 3], "sd_y1": nanc, "sd_y2": nanc}))
    innov_df = pd.concat([f for f in frames if len(f)], ignore_index=True) if any(len(f) for f in frames) else frames[0]
    innov_df = innov_df.sort_values(["t_s", "sensor"], kind="stable").reset_index(drop=True)
    innov_df["accepted"] = innov_df["accepted"].astype(int)
    new_state = AidedState(nav.copy(), P.copy(), est.copy(), prev.copy(), acc.copy(), float(ep.t_decay), row0 + nsamp,
                           cov_steps, carry)
    return (nav_out, sd_out, est_out, innov_df,
            (np.asarray(nees_idx, int), np.asarray(nees_p).reshape(-1, N_NAV_ERR, N_NAV_ERR)), new_state)


def nees_series(nav, truth, nees_idx, nees_p, model, layout):
    """NEES of the 9 navigation error states (and its position / velocity / attitude parts) at
    the GPS epochs, true errors expressed in the filter's own (psi or phi) definitions."""
    from . import errors

    li = layout.ints
    out = np.empty((len(nees_idx), 4))
    dx = np.zeros(layout.n)
    for j, k in enumerate(nees_idx):
        nav_t = np.concatenate([[truth.lat[k], truth.lon[k], truth.alt[k]], truth.vel_n[k], truth.quat_nb[k]])
        errors.nav_error(nav[k], nav_t, model, li, dx)
        e = dx[:9]
        p = nees_p[j]
        out[j, 0] = e @ np.linalg.solve(p, e)
        for b, sl in enumerate((layout.POS, layout.VEL, layout.ATT)):
            out[j, 1 + b] = e[sl] @ np.linalg.solve(p[sl, sl], e[sl])
    return out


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
        ke = int(np.searchsorted(t, end - 1e-9))
        kd = max(ke - 1, 0)  # the fix at t[ke] (if any) has corrected the state stored there
        pre = (t >= start - window_s) & (t < start)
        ref = 2.0 * float(np.sqrt(np.mean(hor[pre] ** 2))) if pre.any() else float(hor[:ke].min())
        after = np.nonzero(hor[ke:] <= ref)[0]
        rec = float(t[ke + after[0]] - t[ke]) if after.size else float("nan")
        out.append({"start_s": float(start), "duration_s": float(dur), "hor_err_end_m": float(hor[kd]),
                    "ver_err_end_m": float(abs(err_pos[kd, 2])), "reconverge_s": rec})
    return out


def aided_from_sim(sim, cfg, imu_spec_f=None, gps_spec_f=None, baro_spec_f=None, init_rng=None) -> AidedResult:
    """The aided run on simulated data, evaluated against truth. The filter starts from the true
    state plus an initial error drawn from its own P0 (position, velocity, attitude)."""
    from scipy.stats import chi2

    from . import errors

    tr = sim.truth
    setup = filter_setup(cfg, imu_spec_f or sim.imu_spec, gps_spec_f or sim.gps_spec, baro_spec_f or sim.baro_spec)
    lay = setup.layout
    rng = init_rng if init_rng is not None else np.random.default_rng(np.random.SeedSequence(sim.seed).spawn(4)[3])
    dx0 = np.zeros(lay.n)
    dx0[:9] = rng.standard_normal(9) * np.sqrt(np.diag(setup.p0)[:9])
    nav0 = errors.inject_error(sim.nav0(), dx0, setup.model, lay.ints)
    lever = sim.scenario.gps.lever_arm_m
    nav, sd, est, innov, (nidx, np_) = run_aided(tr.t, sim.imu.dtheta, sim.imu.dv, sim.dt, nav0, setup, sim.gps, sim.baro,
                                                 lever, cfg.gps_velocity)
    err = metrics.nav_errors(nav, tr.lat, tr.lon, tr.alt, tr.vel_n, tr.quat_nb)
    summ = metrics.summarize(tr.t, err)
    health = nees_series(nav, tr, nidx, np_, setup.model, lay)
    import pandas as pd

    health_df = pd.DataFrame(np.column_stack([tr.t[nidx], health]), columns=["t_s", "nees", "nees_pos", "nees_vel", "nees_att"])
    within = np.abs(err["pos"]) <= 3.0 * sd[:, lay.POS]
    m = len(nidx)
    summ.update({
        "nees_mean": float(health[:, 0].mean()) if m else float("nan"),
        "nees_dof": 9,
        "nees_bounds95": [float(chi2.ppf(0.025, 9 * m) / m), float(chi2.ppf(0.975, 9 * m) / m)] if m else [],
        "nees_pos_mean": float(health[:, 1].mean()) if m else float("nan"),
        "nees_vel_mean": float(health[:, 2].mean()) if m else float("nan"),
        "nees_att_mean": float(health[:, 3].mean()) if m else float("nan"),
        "frac_within_3sigma": float(within.mean()),
        "gps_accepted": int(((innov.sensor == "gps_pos") & (innov.accepted == 1)).sum()),
        "gps_rejected": int(((innov.sensor == "gps_pos") & (innov.accepted == 0)).sum()),
        "gps_vel_accepted": int(((innov.sensor == "gps_vel") & (innov.accepted == 1)).sum()),
        "gps_vel_rejected": int(((innov.sensor == "gps_vel") & (innov.accepted == 0)).sum()),
        "baro_accepted": int(((innov.sensor == "baro") & (innov.accepted == 1)).sum()),
        "baro_rejected": int(((innov.sensor == "baro") & (innov.accepted == 0)).sum()),
        "error_model": setup.model_name,
        "n_states": lay.n,
    })
    for sensor in ("gps_pos", "gps_vel", "baro"):
        sel = innov.sensor == sensor
        if sel.any():
            summ[f"nis_{sensor}_mean"] = float(innov.nis[sel].mean())
    return AidedResult(tr.t, nav, sd, est, err, summ, innov, health_df, setup)
