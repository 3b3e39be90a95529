"""The aided filter: its setup from the specs (:func:`filter_setup`), its state between chunks
and the closed-loop loop (:func:`run_aided`, :func:`run_aided_chunk`). Running it on a
scenario and evaluating it against truth is :mod:`irsfusion.pipeline` and
:mod:`irsfusion.evaluation`."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .columns import GPS_SD_COLUMNS
from .timebase import EPOCH_TOL_S, epoch_index


# ---- aided run -----------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class FilterSetup:
    """Everything the aided loop needs from the specs, in SI, built once."""

    model: int  # errors.PSI / errors.PHI
    model_name: str
    layout: object  # errors.StateLayout
    noise: object  # errors.NoiseParams
    qc: np.ndarray
    tau: tuple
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


def filter_setup(cfg, imu_spec, gps_spec=None, baro_spec=None) -> FilterSetup:
    """The filter's process noise, initial covariance and measurement noise from the specs it
    believes in (which may differ from the simulating specs: filter mismatch).

    Bias states are modelled as random walks started from the turn-on uncertainty; the in-run
    Gauss-Markov drift of the spec enters as the random-walk intensity q = 2 sigma^2 / tau +
    rw^2 (Brown & Hwang Sec. 2.9; a conservative bound on a first-order Markov process over the
    flight). GPS Gauss-Markov error: states when ``cfg.gps_error_states`` (and the spec has
    one), otherwise its variance is added to R."""
    from . import errors
    from .units import DEG

    gps_gm = gps_spec is not None and max(gps_spec.gm_sigma_h_m, gps_spec.gm_sigma_v_m) > 0 and gps_spec.gm_tau_s > 0
    gps_states = bool(cfg.gps_error_states and gps_gm)
    lay = errors.make_layout(cfg.scale_factor_states, gps_states)
    si = imu_spec.si()

    def rw(sig, tau, rw0):
        return math.sqrt(rw0 * rw0 + (2.0 * sig * sig / tau if sig > 0 else 0.0))

    bsig = baro_spec.bias_sigma_m if baro_spec is not None else 0.0
    bfix = baro_spec.bias_m if baro_spec is not None else 0.0
    bgm = baro_spec.gm_sigma_m if baro_spec is not None else 0.0
    btau = baro_spec.gm_tau_s if baro_spec is not None and baro_spec.gm_tau_s > 0 else 600.0
    noise = errors.NoiseParams(
        gyro_arw=si.gyro_arw_rad_rt_s, accel_vrw=si.accel_vrw_mps_rt_s,
        gyro_bias_rw=rw(si.gyro_bias_gm_sigma_radps, max(si.gyro_bias_gm_tau_s, 1e-9), si.gyro_bias_rw_radps_rt_s),
        accel_bias_rw=rw(si.accel_bias_gm_sigma_mps2, max(si.accel_bias_gm_tau_s, 1e-9), si.accel_bias_rw_mps2_rt_s),
        baro_bias_rw=rw(bgm, btau, 0.0),
        gyro_scale_rw=rw(si.gyro_scale_instab_sigma, max(si.gyro_scale_instab_tau_s, 1e-9), 0.0),
        accel_scale_rw=rw(si.accel_scale_instab_sigma, max(si.accel_scale_instab_tau_s, 1e-9), 0.0),
        gps_tau=gps_spec.gm_tau_s if gps_states else math.inf,
    )
    qc = errors.noise_intensity(noise, lay)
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
        errors.model_code(cfg.error_model), cfg.error_model, lay, noise,
        qc, tuple(float(x) for x in noise.taus), p0,
        s_ne, s_d, gps_spec.sigma_vel_mps if gps_spec is not None else 0.1,
        math.sqrt(baro_spec.variance_m2(include_gm=False)) if baro_spec is not None else 1.0,
        cfg.gate_probability, cfg.cov_interval_s,
        tuple(float(x) for x in d[lay.GPS] ** 2) if gps_states else (0.0, 0.0, 0.0),
    )


def _epoch_indices(t_grid, t_meas):
    """IMU sample at or just after each measurement time, and the time offset (s) back to it."""
    idx = epoch_index(t_grid, t_meas)
    ok = idx < len(t_grid)
    idx = idx[ok]
    return idx, t_grid[idx] - np.asarray(t_meas)[ok], ok


@dataclasses.dataclass(frozen=True)
class AidedState:
    """The aided filter between two chunks of a run (:func:`run_aided_chunk`): everything the
    loop carries from one IMU sample to the next. Arrays are copied in and out, never shared.

    nav (10,) navigation state at the chunk's last sample; P (n, n) covariance; est (n,)
    accumulated sensor-error estimates; prev (6,) the last corrected increments (coning and
    sculling); acc (7,) increments and time accumulated since the last covariance grid point;
    t_decay the time the GPS Gauss-Markov estimates were last decayed to; row0 the run's sample
    index of the next chunk's first row (its t[0]); cov_steps the covariance grid step."""

    nav: np.ndarray
    P: np.ndarray
    est: np.ndarray
    prev: np.ndarray
    acc: np.ndarray
    t_decay: float
    row0: int
    cov_steps: int


def aided_start(t, dtheta, dv, dt, nav0, setup: FilterSetup) -> AidedState:
    """The state at the start of a run: nav0, P0, no sensor-error estimate; the first interval's
    own increments stand in for its predecessor (coning/sculling terms zero); the covariance grid
    step from the median IMU interval of (the first chunk of) the run."""
    n = setup.layout.n
    prev = np.concatenate([dtheta[0], dv[0]]).astype(float) if len(dtheta) else np.zeros(6)
    cov_steps = max(1, int(round(setup.cov_interval_s / float(np.median(dt))))) if len(dt) else 1
    return AidedState(np.array(nav0, float), setup.p0.copy(), np.zeros(n), prev, np.zeros(7), float(t[0]), 0,
                      cov_steps)


def fix_white_variance(gps, setup: FilterSetup):
    """(var, bad) for a GPS table: var (m, 3) the white measurement variance of each fix and axis
    from its own sd columns (sd_north_m, sd_east_m, sd_down_m; None when the table has none), and
    bad the (row, axis) of the first fix whose sd is not above the Gauss-Markov sigma the filter
    carries as states (else None). The sd is the fix's whole error, so the coloured part carried
    as states comes off: R = sd^2 - sigma_gm^2 (Brown & Hwang Sec. 4.6, white + coloured
    measurement noise)."""
    if not set(GPS_SD_COLUMNS) <= set(gps.columns):
        return None, None
    var = gps[list(GPS_SD_COLUMNS)].to_numpy() ** 2 - np.asarray(setup.gps_state_var_ned)
    rows = np.flatnonzero(~np.all(var > 0, axis=1))
    if not len(rows):
        return var, None
    j = int(rows[0])
    return var, (j, int(np.flatnonzero(~(var[j] > 0))[0]))


def measurements_in(df, t):
    """The rows of a measurement table (t_s) that belong to the chunk on sample times t: those
    whose IMU sample (at or just after t_s, as :func:`_epoch_indices`) is t[1:], i.e. t_s - 1e-9
    in (t[0], t[-1]]. Consecutive chunks take every row of a run exactly once."""
    if df is None:
        return None
    tm = df["t_s"].to_numpy() - EPOCH_TOL_S
    return df[(tm > t[0]) & (tm <= t[-1])]


def run_aided(t, dtheta, dv, dt, nav0, setup: FilterSetup, gps=None, baro=None, lever_arm_b=(0.0, 0.0, 0.0),
              use_gps_velocity=True):
    """Closed-loop error-state EKF: the IRS mechanization at the IMU rate, covariance on a fixed
    grid every cov_interval_s, baro updates inside the compiled loop, GPS position (and velocity)
    updates through the filterpy adapter; chi-square gating; feedback of position, velocity,
    attitude and sensor errors, then reset (Groves Sec. 14.1.4).

    t (n+1,) sample times; dtheta, dv (n, 3) raw increments; dt (n,); nav0 (10,) initial
    estimate. gps: DataFrame t_s, lat_deg, lon_deg, alt_m (+ vn/ve/vd_mps) (+ sd_north_m,
    sd_east_m, sd_down_m: that fix's position noise, used instead of the spec's sigmas; with GPS
    Gauss-Markov states they stand for the white part); baro: t_s, alt_m.
    Returns (nav (n+1, 10), sd (n+1, n_states), est (n+1, n_states), innovations DataFrame,
    (gps epoch indices, their posterior 9x9 covariances)). One :func:`run_aided_chunk` from
    :func:`aided_start`."""
    state = aided_start(t, dtheta, dv, dt, nav0, setup)
    return run_aided_chunk(t, dtheta, dv, dt, state, setup, gps, baro, lever_arm_b, use_gps_velocity, final=True)[:5]


def run_aided_chunk(t, dtheta, dv, dt, state: AidedState, setup: FilterSetup, gps=None, baro=None,
                    lever_arm_b=(0.0, 0.0, 0.0), use_gps_velocity=True, final=True):
    """:func:`run_aided` over one chunk of a run from ``state`` (:func:`aided_start` for the
    first chunk, then the state returned by the previous chunk; t[0] of a chunk is the previous
    chunk's t[-1]). gps and baro: the chunk's rows (:func:`measurements_in`). final: this chunk
    ends the run (the covariance is propagated to its last sample). Consecutive chunks equal one
    call on the whole run bit for bit. Returns run_aided's 5-tuple (row 0 = the state passed in,
    indices local to the chunk) and the state after the chunk's last sample."""
    import pandas as pd

    from . import earth, errors, filtercore, kalman
    from .attitude import quat_to_mat
    from .sensors import gps as gps_mod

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
    nav_out = np.empty((nsamp + 1, 10))
    sd_out = np.empty((nsamp + 1, n))
    est_out = np.empty((nsamp + 1, n))
    nav_out[0] = nav
    sd_out[0] = np.sqrt(np.diag(P))
    est_out[0] = est
    work = np.zeros((6, n, n))
    lever = np.asarray(lever_arm_b, float)
    tau = setup.tau

    if baro is not None and len(baro):
        b_idx, b_back, ok = _epoch_indices(t, baro["t_s"].to_numpy())
        b_alt = np.ascontiguousarray(baro["alt_m"].to_numpy()[ok], float)
        keep = b_idx > 0
        b_idx, b_back, b_alt = b_idx[keep], b_back[keep], b_alt[keep]
    else:
        b_idx, b_back, b_alt = np.zeros(0, np.int64), np.zeros(0), np.zeros(0)
    b_t = t[b_idx]
    b_rec = np.zeros((len(b_idx), 4))
    b_r = setup.baro_sigma**2
    b_thr = kalman.gate_threshold(1, setup.gate_probability)
    jb = 0

    g_idx = np.zeros(0, np.int64)
    if gps is not None and len(gps):
        g_idx, g_back, ok = _epoch_indices(t, gps["t_s"].to_numpy())
        g = gps[ok]
        later = g_idx > 0  # a fix at or before the first sample precedes the run
        g_idx, g_back, g = g_idx[later], g_back[later], g[later]
        glat = np.radians(g["lat_deg"].to_numpy())
        glon = np.radians(g["lon_deg"].to_numpy())
        galt = g["alt_m"].to_numpy()
        has_vel = use_gps_velocity and "vn_mps" in g.columns
        gvel = g[["vn_mps", "ve_mps", "vd_mps"]].to_numpy() if has_vel else None
        gvar, bad = fix_white_variance(g, setup)
        if bad is not None:
            j, i = bad
            raise ValueError(f"GPS fix at t_s = {float(g['t_s'].iloc[j])!r}: its {GPS_SD_COLUMNS[i]} "
                             f"{float(g[GPS_SD_COLUMNS[i]].iloc[j])!r} m is not above the Gauss-Markov sigma "
                             f"{math.sqrt(setup.gps_state_var_ned[i])!r} m the filter carries as a state")
    thr3 = kalman.gate_threshold(3, setup.gate_probability)
    sensor_part = slice(lay.BG.start, n)
    innov = []
    nees_idx, nees_p = [], []

    def run_to(k, kk, jb):
        return filtercore.propagate(nav, P, est, prev, k, kk, dtheta, dv, dt, setup.model, li, tau, setup.qc,
                                    cov_steps, row0, final, work, acc, nav_out, sd_out, est_out,
                                    b_idx, b_alt, b_back, jb, b_r, b_thr, b_rec)

    gsl = lay.GPS
    t_decay = state.t_decay
    T = np.empty((n, n))

    def to_model(H):
        """Measurement rows are written for phi-convention errors; psi: H_psi = H_phi T."""
        if setup.model == errors.PSI:
            errors.fill_T(T, nav[0], nav[2], nav[3], nav[4], nav[5], li, 1.0)
            return H @ T
        return H

    k = 0
    for jg, kk in enumerate(g_idx):
        kk = int(kk)
        if kk > k:
            jb = run_to(k, kk, jb)
            k = kk
        x = np.zeros(n)
        z, H, R = gps_mod.gps_position_measurement(nav[0], nav[1], nav[2], nav[6:10], glat[jg], glon[jg], galt[jg],
                                                   lever, setup.gps_sigma_ne, setup.gps_sigma_d, n)
        if gvar is not None:
            R = np.diag(gvar[jg])
        if g_back[jg] != 0.0:  # the fix is older than the IMU sample: move the INS back along v
            z = z - nav[3:6] * g_back[jg]
        if gsl is not None:
            # the estimate of a Gauss-Markov error decays like its mean: e_hat(t) = e_hat exp(-dt/tau)
            est[gsl] *= math.exp(-(t[kk] - t_decay) / setup.noise.gps_tau)
            t_decay = t[kk]
            z = z + est[gsl]  # INS - (GPS - e_hat)
            H[:, gsl] = -np.eye(3)
        H = to_model(H)
        inn = kalman.innovation(x, P, z, R, H, thr3)
        innov.append((t[kk], "gps_pos", 3, inn.nis, inn.accepted, *inn.y, *np.sqrt(np.diag(inn.S))))
        if inn.accepted:
            x, P[:] = kalman.correct(x, P, z, R, H)
        if has_vel and inn.accepted:  # a fix whose position fails the gate is discarded whole
            # body rate over the earth for the lever-arm velocity w_eb x l: the last corrected
            # gyro increment minus the earth rate (transport rate neglected, < 3e-5 rad/s)
            c_bn = quat_to_mat(tuple(nav[6:10])).T
            w_eb = prev[:3] / dt[kk - 1] - c_bn @ np.array(earth.omega_ie_n(nav[0]))
            z, H, R = gps_mod.gps_velocity_measurement(nav[3], nav[4], nav[5], nav[6:10], *gvel[jg], lever, w_eb,
                                                       setup.gps_vel_sigma, n)
            H = to_model(H)
            inn = kalman.innovation(x, P, z, R, H, thr3)
            innov.append((t[kk], "gps_vel", 3, inn.nis, inn.accepted, *inn.y, *np.sqrt(np.diag(inn.S))))
            if inn.accepted:
                x, P[:] = kalman.correct(x, P, z, R, H)
        if np.any(x):  # closed-loop feedback and reset
            nav[:] = errors.remove_error(nav, x, setup.model, li)
            est[sensor_part] += x[sensor_part]
        nav_out[kk] = nav
        sd_out[kk] = np.sqrt(np.diag(P))
        est_out[kk] = est
        nees_idx.append(kk)
        nees_p.append(P[:9, :9].copy())
    if k < nsamp:
        jb = run_to(k, nsamp, jb)
    cols = ["t_s", "sensor", "dim", "nis", "accepted", "y0", "y1", "y2", "sd_y0", "sd_y1", "sd_y2"]
    frames = [pd.DataFrame(innov, columns=cols)]
    if len(b_idx):
        nanc = np.full(len(b_idx), np.nan)
        frames.append(pd.DataFrame({"t_s": b_t, "sensor": "baro", "dim": 1, "nis": b_rec[:, 0],
                                    "accepted": b_rec[:, 1].astype(bool), "y0": b_rec[:, 2], "y1": nanc, "y2": nanc,
                                    "sd_y0": b_rec[:, 3], "sd_y1": nanc, "sd_y2": nanc}))
    innov_df = pd.concat([f for f in frames if len(f)], ignore_index=True) if any(len(f) for f in frames) else frames[0]
    innov_df = innov_df.sort_values(["t_s", "sensor"], kind="stable").reset_index(drop=True)
    innov_df["accepted"] = innov_df["accepted"].astype(int)
    new_state = AidedState(nav.copy(), P.copy(), est.copy(), prev.copy(), acc.copy(), float(t_decay), row0 + nsamp,
                           cov_steps)
    return (nav_out, sd_out, est_out, innov_df, (np.asarray(nees_idx, int), np.asarray(nees_p).reshape(-1, 9, 9)),
            new_state)
