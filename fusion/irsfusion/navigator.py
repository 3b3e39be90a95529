"""The aided filter: its setup from the specs (:func:`filter_setup`), its state between chunks
and the closed-loop loop (:func:`run_aided`, :func:`run_aided_chunk`). Running it on a
scenario and evaluating it against truth is :mod:`irsfusion.pipeline` and
:mod:`irsfusion.evaluation`."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .timebase import EPOCH_TOL_S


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
    frame: str = "ned"  # the navigation frame (catalog.NAV_FRAMES; [nav] frame): its parts in navframe.parts
    # (k, k) continuous dynamics of the registry sensors' generic state blocks (the layout's AUX
    # region, state.aux_block; registry.compose_states), None without them
    aux_F: object = None

    @property
    def kernel_aux_F(self) -> np.ndarray:
        """aux_F for the compiled loop (filtercore.KernelModel): (0, 0) without generic blocks."""
        return np.zeros((0, 0)) if self.aux_F is None else np.ascontiguousarray(self.aux_F, float)

    @property
    def error_model(self):
        """The registered error model (catalog.ErrorModel)."""
        from .catalog import ERROR_MODELS

        return ERROR_MODELS[self.model_name]

    @property
    def frame_parts(self):
        """The filter's parts of its navigation frame (:func:`irsfusion.navframe.parts`)."""
        from .navframe import parts

        return parts(self.frame)


def filter_setup(cfg, imu_spec, gps_spec=None, baro_spec=None, frame: str = "ned") -> FilterSetup:
    """The filter's process noise, initial covariance and measurement noise from the specs it
    believes in (which may differ from the simulating specs: filter mismatch).

    The state layout is composed of the blocks its parts contribute (:mod:`irsfusion.state`):
    the navigation error, the IMU biases (and scale factors), the baro bias of the baro model and
    the GPS Gauss-Markov error of the GPS position model. Bias states are modelled as random
    walks started from the turn-on uncertainty; the in-run Gauss-Markov drift of the spec enters
    as the random-walk intensity q = 2 sigma^2 / tau + rw^2 (Brown & Hwang Sec. 2.9; a
    conservative bound on a first-order Markov process over the flight), or, with
    ``cfg.bias_gm_states``, as states of their own (:func:`bias_gm_blocks`). GPS Gauss-Markov error:
    states when ``cfg.gps_error_states`` (and the spec has one), otherwise its variance is added
    to R. ``frame``: the navigation frame the filter is mechanized in (catalog.NAV_FRAMES); the
    wander-azimuth frame has every measurement, state and error model of the NED one (navframe: the
    level-frame rows; wander_errors: its phi form)."""
    from . import catalog, state
    from .measurements.baro import Baro
    from .measurements.gps import gm_states
    from .measurements.mounting import blocks_of as mounting_blocks
    from .config import ConfigError
    from .measurements.odometer import blocks_of as odometer_blocks

    em = catalog.error_model(cfg.error_model)
    nf = catalog.nav_frame(frame)
    if em.name not in nf.error_models:
        raise ConfigError(f'filter.error_model: {em.name!r} is not available in the {nf.label} frame (frame = "{frame}": '
                          f"{', '.join(nf.error_models)})")
    if frame != "ned":  # the registry sensors' frames, checked once (a ConfigError naming the key)
        from .measurements.registry import check_frame

        check_frame(cfg, frame, None)
    gps_states = gm_states(gps_spec, cfg)
    lay = state.layout_from_blocks(state.NAV_ERROR + state.IMU_BIAS + Baro.blocks +
                                   (state.IMU_SCALE if cfg.scale_factor_states else ()) +
                                   ((state.GPS,) if gps_states else ()) + odometer_blocks(cfg) +
                                   ((state.LEVER,) if getattr(cfg, "gps_lever_arm_states", False) else ()) +
                                   mounting_blocks(cfg) +
                                   ((state.TOFF,) if getattr(cfg, "gps_time_offset_states", False) else ()) +
                                   (state.IMU_MISALIGN if getattr(cfg, "misalignment_states", False) else ()) +
                                   bias_gm_blocks(cfg, imu_spec))
    si = imu_spec.si()

    def rw(sig, tau, rw0):
        return math.sqrt(rw0 * rw0 + (2.0 * sig * sig / tau if sig > 0 else 0.0))

    eq_g, eq_a = (equivalent_bias(imu_spec, cfg.scale_factor_states, lay.MG is not None, lay.MA is not None)
                  if getattr(cfg, "imu_equivalent_noise", False) else (0.0, 0.0))
    bsig = baro_spec.bias_sigma_m if baro_spec is not None else 0.0
    bfix = baro_spec.bias_m if baro_spec is not None else 0.0
    bgm = baro_spec.gm_sigma_m if baro_spec is not None else 0.0
    btau = baro_spec.gm_tau_s if baro_spec is not None and baro_spec.gm_tau_s > 0 else 600.0
    # the in-run Gauss-Markov drift: its own states (lay.BGM / BAM, :func:`bias_gm_blocks`) or folded into
    # the random walk (gm_g / gm_a its (sigma, tau) for the random walk, zero when it has states)
    gm_g = (0.0, 1.0) if lay.BGM is not None else (si.gyro_bias_gm_sigma_radps, max(si.gyro_bias_gm_tau_s, 1e-9))
    gm_a = (0.0, 1.0) if lay.BAM is not None else (si.accel_bias_gm_sigma_mps2, max(si.accel_bias_gm_tau_s, 1e-9))
    noise = state.NoiseParams(
        gyro_arw=si.gyro_arw_rad_rt_s, accel_vrw=si.accel_vrw_mps_rt_s,
        gyro_bias_rw=math.hypot(rw(*gm_g, si.gyro_bias_rw_radps_rt_s), eq_g / math.sqrt(EQUIV_TIME_S)),
        accel_bias_rw=math.hypot(rw(*gm_a, si.accel_bias_rw_mps2_rt_s), eq_a / math.sqrt(EQUIV_TIME_S)),
        **_bias_gm_noise(lay, si),
        baro_bias_rw=rw(bgm, btau, 0.0),
        gyro_scale_rw=rw(si.gyro_scale_instab_sigma, max(si.gyro_scale_instab_tau_s, 1e-9), 0.0),
        accel_scale_rw=rw(si.accel_scale_instab_sigma, max(si.accel_scale_instab_tau_s, 1e-9), 0.0),
        gps_tau=gps_spec.gm_tau_s if gps_states else math.inf,
    )
    qc = state.noise_intensity(noise, lay)
    d = _initial_sd(cfg, lay, si, (eq_g, eq_a), (bsig, bfix, bgm), gps_spec if gps_states else None, qc)
    p0 = np.zeros((lay.n, lay.n))
    p0[np.diag_indices(lay.n)] = d * d
    s_ne, s_d = gps_spec.position_sigma_m(include_gm=not gps_states) if gps_spec is not None else (1.0, 1.0)
    return FilterSetup(
        em.code, em.name, lay, noise,
        qc, noise.taus, p0,
        s_ne, s_d, gps_spec.sigma_vel_mps if gps_spec is not None else 0.1,
        math.sqrt(baro_spec.variance_m2(include_gm=False)) if baro_spec is not None else 1.0,
        cfg.gate_probability, cfg.cov_interval_s,
        tuple(float(x) for x in d[lay.GPS] ** 2) if gps_states else (0.0, 0.0, 0.0),
        cfg, frame,
    )


def _initial_sd(cfg, lay, si, eq, baro_sd, gps_spec, qc) -> np.ndarray:
    """The initial 1-sigma of every state of layout ``lay`` (P0's diagonal, :func:`filter_setup`):
    the configured navigation sigmas, the IMU spec's turn-on biases (with the equivalent bias
    ``eq`` = (gyro, accel)), the baro bias ``baro_sd`` = (bias sigma, fixed bias, Gauss-Markov
    sigma), the GPS Gauss-Markov error of ``gps_spec`` (None: no states; its driving noise into
    qc), and the random constants of the optional blocks."""
    from .measurements.mounting import mounting_config
    from .measurements.odometer import odometer_config
    from .units import DEG

    eq_g, eq_a = eq
    bsig, bfix, bgm = baro_sd
    gps_states = gps_spec is not None
    d = np.zeros(lay.n)
    d[lay.POS] = cfg.init_pos_sd_m
    d[lay.VEL] = cfg.init_vel_sd_mps
    d[lay.ATT] = np.asarray(cfg.init_att_sd_deg) * DEG
    # the turn-on bias, with the in-run Gauss-Markov drift's steady sigma unless that has states of its own
    gm_g = 0.0 if lay.BGM is not None else si.gyro_bias_gm_sigma_radps
    gm_a = 0.0 if lay.BAM is not None else si.accel_bias_gm_sigma_mps2
    d[lay.BG] = np.sqrt(np.square(si.gyro_bias_sigma_radps) + gm_g**2 + eq_g**2)
    d[lay.BA] = np.sqrt(np.square(si.accel_bias_sigma_mps2) + gm_a**2 + eq_a**2)
    if lay.BGM is not None:  # a stationary first-order Gauss-Markov process starts at its steady sigma
        d[lay.BGM] = si.gyro_bias_gm_sigma_radps
    if lay.BAM is not None:
        d[lay.BAM] = si.accel_bias_gm_sigma_mps2
    d[lay.BARO] = max(math.sqrt(bsig**2 + bfix**2 + bgm**2), 1.0)
    if lay.scale_factors:
        d[lay.SG] = np.hypot(si.gyro_scale_sigma, si.gyro_scale_instab_sigma)
        d[lay.SA] = np.hypot(si.accel_scale_sigma, si.accel_scale_instab_sigma)
    if gps_states:
        # GPS receiver error, first-order Gauss-Markov: q = 2 sigma^2 / tau per axis (Brown & Hwang Sec. 2.9)
        sg_ned = np.array([gps_spec.gm_sigma_h_m, gps_spec.gm_sigma_h_m, gps_spec.gm_sigma_v_m])
        d[lay.GPS] = sg_ned
        qc[lay.W_GPS] = 2.0 * sg_ned**2 / gps_spec.gm_tau_s
    if lay.ODO is not None:  # odometer scale factor, a random constant from its initial sigma
        d[lay.ODO] = odometer_config(cfg).scale_factor_sd
    if lay.LEVER is not None:  # GPS antenna lever arm, a random constant about the configured one
        d[lay.LEVER] = cfg.gps_lever_arm_sd_m
    if lay.MOUNT is not None:  # IMU-to-vehicle boresight, random constants about the prior (measurements/mounting)
        d[lay.MOUNT] = mounting_config(cfg).sd
    if lay.TOFF is not None:  # GPS time-tag lag, a random constant about the configured offset (measurements/gps)
        d[lay.TOFF] = cfg.gps_time_offset_sd_s
    if lay.MG is not None:  # misalignment / non-orthogonality: random constants, the spec's 1-sigma per off-diagonal
        d[lay.MG] = si.gyro_misalign_sigma_rad
    if lay.MA is not None:
        d[lay.MA] = si.accel_misalign_sigma_rad
    return np.maximum(d, 1e-12)  # an ideal spec still needs a positive-definite P0


def bias_gm_blocks(cfg, imu_spec) -> tuple:
    """The bias Gauss-Markov blocks of ``[filter] bias_gm_states`` (state.BGM, BAM): the gyro's when its
    spec has an in-run Gauss-Markov drift (gyro_bias_gm_sigma_dph > 0 with gyro_bias_gm_tau_s > 0), the
    accelerometer's likewise; none when the option is off."""
    from . import state

    if not getattr(cfg, "bias_gm_states", False):
        return ()
    return (((state.BGM,) if imu_spec.gyro_bias_gm_sigma_dph > 0 and imu_spec.gyro_bias_gm_tau_s > 0 else ()) +
            ((state.BAM,) if imu_spec.accel_bias_gm_sigma_ug > 0 and imu_spec.accel_bias_gm_tau_s > 0 else ()))


def _bias_gm_noise(lay, si) -> dict:
    """The state.NoiseParams keys of the bias Gauss-Markov blocks the layout has: steady sigma and
    correlation time, so that q = 2 sigma^2 / tau (Groves 2013 Sec. 3.4.3; Brown & Hwang 4th ed. Sec. 2.9)."""
    out = {}
    if lay.BGM is not None:
        out.update(gyro_gm_sigma=si.gyro_bias_gm_sigma_radps, gyro_gm_tau=si.gyro_bias_gm_tau_s)
    if lay.BAM is not None:
        out.update(accel_gm_sigma=si.accel_bias_gm_sigma_mps2, accel_gm_tau=si.accel_bias_gm_tau_s)
    return out


# The IMU error terms the filter has no state for, as an equivalent bias (Groves 2013 Sec. 4.4.6:
# misalignment / non-orthogonality, scale factor, non-linearity act on the sensed vector like a
# bias of their size times the sensed magnitude): at the reference rate and specific force below
# a bias-like error of sigma = term x magnitude, added in quadrature to the bias states' initial
# sigma and, since it changes with the attitude and the manoeuvre, as a random-walk drive that
# lets it change by that sigma over EQUIV_TIME_S (Brown & Hwang 4th ed. Sec. 9.4, added process
# noise for unmodelled errors). Conservative: the reference magnitudes bound a transport
# aircraft's manoeuvres (6 deg/s, 1 g). Quantization (residual carried over: the angle error is
# bounded by one LSB / 2, never accumulates) and the dead zone are not modelled (README).
EQUIV_RATE_RADPS = 0.03  # reference angular rate, 1.7 deg/s: the mean |rate| of a turning departure
EQUIV_FORCE_MPS2 = 9.80665  # reference specific force, 1 g
EQUIV_TIME_S = 600.0  # time over which the equivalent bias may change by its sigma


def equivalent_bias(imu_spec, scale_factor_states, gyro_misalign_states=False, accel_misalign_states=False):
    """(gyro rad/s, accel m/s^2) 1-sigma per axis of the equivalent bias of the unmodelled terms:
    misalignment (one off-diagonal of a row: the sensed vector along one axis) when not states (MG, MA),
    scale factor when not states, its asymmetry, and the quadratic non-linearity, at EQUIV_RATE_RADPS /
    EQUIV_FORCE_MPS2."""
    from .units import DEG, PPM, UG

    si = imu_spec.si()
    w, f = EQUIV_RATE_RADPS, EQUIV_FORCE_MPS2
    g_terms = [imu_spec.gyro_scale_asym_ppm * PPM * w,
               imu_spec.gyro_nonlin_ppm_per_dps * PPM * w * w / DEG]
    a_terms = [imu_spec.accel_scale_asym_ppm * PPM * f,
               imu_spec.accel_nonlin_ug_per_g2 * UG * (f / 9.80665) ** 2]
    if not gyro_misalign_states:
        g_terms.insert(0, si.gyro_misalign_sigma_rad * w)
    if not accel_misalign_states:
        a_terms.insert(0, si.accel_misalign_sigma_rad * f)
    if not scale_factor_states:
        g_terms.append(max(si.gyro_scale_sigma) * w)
        a_terms.append(max(si.accel_scale_sigma) * f)
    return math.sqrt(sum(x * x for x in g_terms)), math.sqrt(sum(x * x for x in a_terms))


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
    sculling); acc (filtercore.ACC_SIZE,) increments and time accumulated since the last covariance grid point, and C_e^L there,
    and the averaged specific force of the GPS time-tag lag's velocity row (filtercore.propagate);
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
    gate: tuple = ()  # the rejection streak per sensor (measurements.recovery.Tracker.carry)
    resets: tuple = ()  # the resets so far in the run, rows of measurements.recovery.RESET_COLUMNS


def aided_start(t, dtheta, dv, dt, nav0, setup: FilterSetup) -> AidedState:
    """The state at the start of a run: nav0, P0, no sensor-error estimate; the first interval's
    own increments stand in for its predecessor (coning/sculling terms zero); the covariance grid
    step (and the IMU-derived measurements' start carry) from the median IMU interval of (the
    first chunk of) the run."""
    from . import filtercore
    from .measurements.registry import start_carry

    n = setup.layout.n
    prev = np.concatenate([dtheta[0], dv[0]]).astype(float) if len(dtheta) else np.zeros(6)
    cov_steps = max(1, int(round(setup.cov_interval_s / float(np.median(dt))))) if len(dt) else 1
    carry = start_carry(setup, dt)  # the registry's IMU-derived sensors (ZUPT, NHC)
    return AidedState(np.array(nav0, float), setup.p0.copy(), np.zeros(n), prev, np.zeros(filtercore.ACC_SIZE), float(t[0]), 0,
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
    tm = df["t_s"].to_numpy() - EPOCH_TOL_S
    return df[(tm > t[0]) & (tm <= t[-1])]


def sensor_tables(tables=None, gps=None, baro=None, odometer=None) -> dict:
    """The filter's mapping of sensor tables, name -> DataFrame (``gps``, ``baro`` and the
    registry's table sensors, :mod:`irsfusion.measurements.registry`: ``odometer``, ...); the
    per-sensor keywords of the earlier interface folded in (a table given both ways is refused)."""
    out = {} if tables is None else dict(tables)
    for name, df in (("gps", gps), ("baro", baro), ("odometer", odometer)):
        if df is not None:
            if out.get(name) is not None:
                raise ValueError(f"the {name} table is given twice (tables[{name!r}] and {name}=)")
            out[name] = df
    from .measurements.registry import compiled_sensors, table_sensors

    known = {*compiled_sensors(), *table_sensors()}  # the registry's tables: gps, baro and the table sensors
    unknown = sorted(set(out) - known)
    if unknown:
        raise ValueError(f"tables: unknown sensor {unknown[0]!r} (known: {', '.join(sorted(known))}; a measurement "
                         f"of your own goes in measurements=[...])")
    return out


def run_aided(t, dtheta, dv, dt, nav0, setup: FilterSetup, gps=None, baro=None, lever_arm_b=(0.0, 0.0, 0.0),
              use_gps_velocity=True, record=None, odometer=None, measurements=(), tables=None):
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
    :func:`aided_start`. record: a smoother store (:class:`irsfusion.smoother.store.ForwardStore`)
    receiving what the backward pass needs, or None. tables: the mapping of sensor tables
    (:func:`sensor_tables`: ``gps``, ``baro``, and the registry's sensors such as ``odometer``
    -- t_s, speed_mps, applied with ``[filter.odometer] enabled`` -- or ``mag``); the keywords
    gps, baro, odometer are the same tables given one by one. measurements: user
    measurements (:class:`irsfusion.measurements.user.UserMeasurement`, each with its table),
    applied after the package's at an epoch."""
    state = aided_start(t, dtheta, dv, dt, nav0, setup)
    return run_aided_chunk(t, dtheta, dv, dt, state, setup, lever_arm_b=lever_arm_b, use_gps_velocity=use_gps_velocity,
                           final=True, record=record, measurements=measurements,
                           tables=sensor_tables(tables, gps, baro, odometer))[:5]


INNOVATION_COLUMNS = ("t_s", "sensor", "dim", "nis", "accepted", "y0", "y1", "y2", "sd_y0", "sd_y1", "sd_y2")


def _pad3(v):
    if type(v) is np.ndarray and v.shape == (2,) and v.dtype == np.float64:  # a satellite's block
        return v[0], v[1], math.nan
    v = np.asarray(v, float)
    return tuple(v) + (math.nan,) * (3 - len(v))


def chunk_measurements(t, dtheta, dv, dt, state: AidedState, setup: FilterSetup, tables=None,
                       lever_arm_b=(0.0, 0.0, 0.0), use_gps_velocity=True, measurements=()):
    """The measurement models of one chunk, in the filter's order at one IMU sample: the model of
    the compiled sensor whose fixes run inside filtercore.propagate (the baro), then the other
    compiled sensors' (GPS position and velocity, those present), then the sensor registry's
    (:func:`irsfusion.measurements.registry.chunk_models`: the IMU-derived ZUPT/ZARU and NHC when
    configured, the table sensors -- odometer, magnetometer, ... -- whose table is in
    ``tables``), then the user measurements (their readings in the chunk,
    :mod:`.measurements.user`); and the carry of the IMU-derived ones after the chunk. tables:
    the chunk's rows of each sensor table, name -> DataFrame (:func:`sensor_tables`)."""
    from .measurements.registry import chunk_models, compiled_sensors, on_path, replaced

    tables = replaced(setup, tables or {})  # a registry sensor replacing others' tables (tight GNSS: the fixes)
    # the registry's compiled-path sensors (kind "compiled": measurements.gps_sensor, baro_sensor),
    # each given the run's keywords; the one on propagate is the loop's own model, asked by routine
    prop, baro_m, models = on_path(PROPAGATE), None, []
    for name, s in compiled_sensors().items():
        ms = s.for_chunk(setup, t, tables.get(name), lever_arm_b=lever_arm_b, use_gps_velocity=use_gps_velocity)
        if s is prop:
            (baro_m,) = ms
        else:
            models += ms
    ms, carry = chunk_models(setup, state.carry, state.row0, t, dtheta, dv, dt, tables)
    models += ms
    for m in measurements:  # user measurements (measurements.user); a list: one model per satellite (gnss_tight)
        ms = m.for_chunk(setup, t)
        models += ms if isinstance(ms, list) else [ms]
    return baro_m, models, carry


def _innovation_table(innov, gr, pos_name, t_baro, baro_name, baro_dim, b_rec):
    """innovations.csv's rows of a chunk (:data:`INNOVATION_COLUMNS`) from the Python epochs'
    tuples (innov), the compiled GPS epochs' records gr (t, block 0 position / 1 velocity, NIS,
    status, y (3), sd (3)) and the compiled loop's baro records, sorted by time, then sensor
    name (stable): one DataFrame built from columns (pandas concat and sort of three frames cost
    about 4 us per GPS epoch)."""
    import pandas as pd

    from .measurements import stacked
    from .measurements.gps import GpsVelocity

    cols = list(INNOVATION_COLUMNS)
    # per source: its columns, the distinct sensor names and each row's index into them
    parts = []
    if innov:
        c = list(zip(*innov))
        names = tuple(dict.fromkeys(c[1]))
        codes = np.array([names.index(x) for x in c[1]], np.int64)
        parts.append(([np.asarray(c[0], float), None, np.asarray(c[2], np.int64),
                       np.asarray(c[3], float), np.asarray(c[4], bool)] + [np.asarray(v, float) for v in c[5:]],
                      names, codes))
    if gr is not None and len(gr):
        names = (pos_name, GpsVelocity.name)  # block 0 position, 1 velocity
        codes = (gr[:, 1] != 0).astype(np.int64)
        parts.append(([gr[:, 0], None, np.full(len(gr), 3, np.int64), gr[:, 2],
                       gr[:, 3] == stacked.ACCEPTED] + [gr[:, 4 + i] for i in range(6)], names, codes))
    if t_baro is not None:
        m = len(t_baro)
        nanc = np.full(m, np.nan)
        parts.append(([np.asarray(t_baro, float), None, np.full(m, baro_dim, np.int64),
                       b_rec[:, 0], b_rec[:, 1].astype(bool), b_rec[:, 2], nanc, nanc, b_rec[:, 3], nanc, nanc],
                      (baro_name,), np.zeros(m, np.int64)))
    if not parts:
        df = pd.DataFrame([], columns=cols)
        df["accepted"] = df["accepted"].astype(int)
        return df
    # the sensor column (None in the parts) from the names' ranks: each row's name is keys[rank]
    keys = sorted({x for p in parts for x in p[1]})  # the names' sort order
    rk = {x: i for i, x in enumerate(keys)}
    rank = np.concatenate([np.array([rk[x] for x in names], np.int64)[codes] for _, names, codes in parts])
    t_s = np.concatenate([p[0][0] for p in parts])
    order = np.lexsort((rank, t_s))  # by t_s, then sensor; stable
    cdict = {c: np.concatenate([p[0][i] for p in parts])[order] for i, c in enumerate(cols) if i > 1}
    df = pd.DataFrame({cols[0]: t_s[order], cols[1]: _sensor_column(keys, rank[order]), **cdict})
    df["accepted"] = df["accepted"].astype(int)
    return df


def _sensor_column(names, codes):
    """The innovation table's sensor column names[codes] (codes: each row's index into the
    list of names) as pandas stores it: when pandas keeps strings in pyarrow (its default with
    pyarrow installed), a dictionary array decoded by pyarrow, not an object array of Python
    strings that pandas converts one by one (about 12 ms of the 1-h run's 43,200 rows, measured
    at load 17; the same column: DataFrame.equals, tests/test_navigator_innov.py); else the
    object array."""
    import pandas as pd

    obj = np.asarray(names, object)
    dt = pd.Series(obj[:1]).dtype
    if not (isinstance(dt, pd.StringDtype) and dt.storage == "pyarrow") or not len(codes):
        return obj[codes]
    import pyarrow as pa

    arr = pa.DictionaryArray.from_arrays(pa.array(codes, pa.int64()), pa.array(names, pa.large_string()))
    col = pd.array(arr.dictionary_decode(), dtype=dt)
    return col


def _heading_check(marks, tracker, rcfg, resets, t, x, p_prior, Pn, lay):
    """:func:`~irsfusion.measurements.recovery.heading_check`, its inflation of Pn (when it
    fires) kept as an inflation record for the smoother in ``marks`` (None: no smoother)."""
    from .measurements.recovery import heading_check

    pb = Pn.copy() if marks is not None else None
    heading_check(tracker, rcfg, resets, t, x, p_prior, Pn, lay)
    if marks is not None and not np.array_equal(pb, Pn):
        from .smoother.store import FORGET

        marks.append([pb, Pn.copy(), np.array(x, float), FORGET])  # the true heading goes on: a forget record


def _record_epoch(record, upd, kk, x, marks, row0):
    """The smoother's records of one measurement epoch (chunk row kk, run row row0 + kk): each
    covariance change that was no measurement update (``marks``: [P before, P after, the
    correction so far, the record kind]) as an inflation record at the run row with the part of
    the correction fed back before it (smoother.store), the rest of the correction x as the
    epoch's update (chunk row; made a run row with the chunk's updates)."""
    done = None
    for pb, pa, xc, kind in marks or ():
        record.inflation(row0 + kk, pb, pa, xc if done is None else xc - done, kind)
        done = xc
    rest = x if done is None else x - done
    if np.any(rest):
        upd.append((kk, np.array(rest, float)))


def run_aided_chunk(t, dtheta, dv, dt, state: AidedState, setup: FilterSetup, gps=None, baro=None,
                    lever_arm_b=(0.0, 0.0, 0.0), use_gps_velocity=True, final=True, record=None, odometer=None,
                    measurements=(), tables=None):
    """:func:`run_aided` over one chunk of a run from ``state`` (:func:`aided_start` for the
    first chunk, then the state returned by the previous chunk; t[0] of a chunk is the previous
    chunk's t[-1]). tables: the chunk's rows of each sensor table (:func:`measurements_in`;
    :func:`sensor_tables`: ``gps``, ``baro``, the registry's ``odometer``, ``mag``, ...; the
    keywords gps, baro, odometer the same one by one). final: this chunk ends the run (the
    covariance is propagated to its last sample). Consecutive chunks equal one call on the whole
    run bit for bit. record: the smoother's store (:func:`run_aided`), which receives the chunk's
    covariance-grid records and the corrections fed back. Returns run_aided's 5-tuple (row 0 =
    the state passed in, indices local to the chunk) and the state after the chunk's last
    sample. The loop itself is :class:`_ChunkLoop`."""
    loop = _ChunkLoop(t, dtheta, dv, dt, state, setup, final, record)
    loop.measurements(sensor_tables(tables, gps, baro, odometer), lever_arm_b, use_gps_velocity, measurements)
    return loop.run()


# the compiled routines the loop calls (Sensor.fast_path of the sensors whose updates run on them)
GPS_RUN, PROPAGATE = "irsfusion.measurements.gps.gps_run", "irsfusion.filtercore.propagate"


class _ChunkLoop:
    """The closed-loop filter over one chunk (:func:`run_aided_chunk`), its state as attributes:
    the navigation state, covariance and estimates (updated in place), the output rows, the
    chunk's measurement models, the compiled propagation (``run_to``: the frame's kernel with the
    baro fixes in between) and the GPS fast path (``gps_run``), the gate-health recovery's
    tracker and the feedback pending from the fast path. :meth:`run` walks the chunk's epochs:
    a run of compiled GPS epochs (:meth:`_fast`) or one epoch through the stacked update of its
    models (:meth:`_python_epoch`); :meth:`_finish` builds the outputs and the state after it."""

    def __init__(self, t, dtheta, dv, dt, state, setup, final, record):
        from . import filtercore
        from .measurements import stacked
        from .measurements.recovery import Tracker

        self.t, self.state, self.setup, self.final, self.record = t, state, setup, final, record
        self.fp = fp = setup.frame_parts
        self.lay = lay = setup.layout
        self.li, self.n = lay.ints, lay.n
        n, nsamp = lay.n, dtheta.shape[0]
        self.nsamp = nsamp
        self.dtheta = np.ascontiguousarray(dtheta, float)
        self.dv = np.ascontiguousarray(dv, float)
        self.dt = np.ascontiguousarray(dt, float)
        self.nav = np.array(state.nav, float)
        self.P = np.array(state.P, float)
        self.est = np.array(state.est, float)
        self.prev = np.array(state.prev, float)
        self.acc = np.array(state.acc, float)
        self.row0, self.cov_steps = int(state.row0), int(state.cov_steps)
        self.nav_out = np.empty((nsamp + 1, fp.nav_size))
        self.sd_out = np.empty((nsamp + 1, n))
        self.est_out = np.empty((nsamp + 1, n))
        self.nav_out[0] = self.nav
        self.sd_out[0] = np.sqrt(np.diag(self.P))
        self.est_out[0] = self.est
        self.work = np.zeros((6, n, n))
        # the compiled loop's packs (filtercore: Increments, KernelModel, CovGrid, Buffers)
        self.k_imu = filtercore.Increments(self.dtheta, self.dv, self.dt)
        self.k_flt = filtercore.KernelModel(setup.model, self.li, setup.tau, setup.qc, setup.kernel_aux_F)
        self.k_grid = filtercore.CovGrid(self.cov_steps, self.row0, final)
        self.k_buf = filtercore.Buffers(self.work, self.acc, self.nav_out, self.sd_out, self.est_out)
        self.gate = stacked.Gate(setup.gate_probability, {"gnss": getattr(setup.cfg, "gnss_gate_probability", None)})
        self.T = np.empty((n, n))
        self.needs_T = setup.error_model.needs_T and fp.needs_T  # the wander rows are psi-form already
        self.innov, self.nees_idx, self.upd = [], [], []
        self.ine = 0
        self.k, self.jb = 0, 0
        # the gate-health recovery (measurements.recovery; both frames, TRIAD re-levelling included)
        rcfg = self.rcfg = getattr(setup.cfg, "reset", None)
        self.rec_on = rcfg is not None and rcfg.enabled
        self.hdg_on = self.rec_on and rcfg.heading_check_sigma > 0  # the heading consistency test (recovery.heading_check)
        self.iy = lay.ATT.start + 2
        self.tracker = Tracker(state.gate)
        self.resets = list(state.resets)

    def measurements(self, tables, lever_arm_b, use_gps_velocity, measurements):
        """The chunk's models (:func:`chunk_measurements`) and what the compiled loop needs of them:
        the baro's verdict buffers, the GPS fast path's data, the smoother's storage."""
        from . import filtercore, kalman
        from .measurements.base import Epoch
        from .measurements.gps import P_SIZE, GpsPosition, GpsVelocity, fast_data, fast_epochs
        from .measurements.registry import on_path
        from .state import N_NAV_ERR

        t, n, state = self.t, self.n, self.state
        self.baro_m, models, self.carry = chunk_measurements(t, self.dtheta, self.dv, self.dt, state, self.setup,
                                                             tables, lever_arm_b, use_gps_velocity, measurements)
        bm = self.baro_m
        self.b_rec = np.zeros((len(bm.rows), 4))
        self.b_nrej = np.zeros(1, np.int64)  # baro fixes rejected so far in the chunk (the compiled loop counts)
        b_hidx, b_hval = bm.row()
        thr = kalman.gate_threshold(1, self.setup.gate_probability)
        self.baro_t = filtercore.BaroFixes(bm.rows, bm.alt, bm.back, b_hidx, b_hval, bm.r, thr, self.b_rec, self.b_nrej)
        # smoother storage: grid records and the baro corrections filled by the compiled loop
        rec = (self.record.buffers(self.nsamp // self.cov_steps + 2, len(bm.rows), n) if self.record is not None else
               (np.zeros(1, np.int64), np.zeros(0, np.int64), np.zeros((0, n, n)), np.zeros((0, n, n)),
                np.zeros((0, n, n)), np.zeros((0, n))))
        self.rec = filtercore.GridRecord(*rec)
        self.nees_p = np.empty((sum(len(m.rows) for m in models if m.nees_epoch), N_NAV_ERR, N_NAV_ERR))
        self.ep = Epoch(float(t[0]), self.nav, self.est, self.prev, 1.0, state.t_decay, self.acc)
        # the compiled paths' sensors (Sensor.fast_path), asked by the routine the loop calls: their
        # verdicts' names in the gate-health tracker (Sensor.verdicts) and the deferred quiet epochs
        self.on_run, on_prop = on_path(GPS_RUN), on_path(PROPAGATE)
        self.v_fast = self.on_run.verdicts if self.on_run is not None else ()  # gps_run's blocks (position, velocity)
        self.v_prop = on_prop.verdicts[0] if on_prop is not None else None  # propagate's fixes (baro)
        # the compiled GPS epoch (NED frame; measurements.gps.gps_epoch_kernel): position (+ velocity),
        # with the registry's generic state blocks too (their F_aux rides in gps_run's kcfg)
        fast = self.on_run is not None
        pos = models[0] if (fast and models and type(models[0]) is GpsPosition and self.fp.name == "ned") else None
        vel = models[1] if pos is not None and len(models) > 1 and type(models[1]) is GpsVelocity else None
        self.pos, self.vel = pos, vel
        if pos is not None:
            self.gdat = fast_data(pos, vel, self.needs_T, self.gate)
            self.g_rec = np.empty((2 * len(pos.rows), 10))  # t, block (0 pos, 1 vel), nis, accepted, y0..2, sd_y0..2
        else:  # (gps_run's arguments, unused without GPS rows)
            self.gdat, self.g_rec = (np.zeros((0, 7)), np.zeros((0, 6)), np.zeros(P_SIZE)), np.zeros((0, 10))
        self.st_b, self.nis_b = np.zeros(2, np.int64), np.zeros(2)
        self.yb_b, self.sb_b = np.zeros((2, 3)), np.zeros((2, 3, 3))
        self.ig = 0
        self.gps_quiet = self.tracker.quiet(*self.v_fast)
        self.quiet_pos = self.quiet_vel = None  # the last quiet GPS epoch (t) and velocity fix (t, j) not yet in the tracker
        self.baro_open = not self.tracker.quiet(self.v_prop)  # a baro rejection streak is open (recover must see it)
        self.jb_seen, self.nrej_seen = 0, 0  # the baro verdicts [0, jb_seen) are in the tracker; rejections counted then
        # the fast GPS epoch's feedback is deferred into the next compiled call (gps_run), or applied
        # alone before any other epoch and at the end (flush_feedback): the same order of operations
        self.xbuf, self.pbuf = np.zeros(n), np.zeros((n, n))  # gps_run's update (x, P+) and the feedback pending
        self.pend_x, self.pend_p, self.pend_row = np.zeros(n), self.P, -1
        self.groups, self.fast, self.f_end, self.fk, self.fj, self.fw = fast_epochs(models, pos, vel)
        self.batch = self.record is None  # the smoother records each epoch's correction: one epoch a call then
        self.hst = np.zeros(5)  # the heading test's running sums for gps_run (recovery.heading_check)
        self.hdg_k = self.rcfg.heading_check_sigma if self.hdg_on else 0.0

    # ---- the compiled parts ------------------------------------------------------------------

    def run_to(self, k, kk, jb):
        """Propagate from sample k to kk with the baro fixes in between (filtercore.propagate with
        the frame's tag)."""
        from . import filtercore

        s = self
        return filtercore.propagate(s.fp.tag, s.nav, s.P, s.est, s.prev, k, kk, s.k_imu, s.k_flt, s.k_grid, s.k_buf,
                                    s.baro_t, jb, s.rec)

    def to_model(self, H):
        """Measurement rows are written for phi-convention errors; psi: H_psi = H_phi T."""
        if self.needs_T:
            from . import errors
            from .state import ALT, LAT, VD, VE, VN

            nav = self.nav
            errors.fill_T(self.T, nav[LAT], nav[ALT], nav[VN], nav[VE], nav[VD], self.li, 1.0)
            return H @ self.T
        if self.fp.rows_to_model is not None:  # the frame's own map (navframe: wander phi)
            return self.fp.rows_to_model(H, self.nav, self.setup.model, self.lay)
        return H

    # ---- the gate-health bookkeeping ---------------------------------------------------------

    def flush_quiet(self):
        """Write the last quiet GPS epoch into the tracker (what Tracker.accepted would have done
        at each: only the time of the last measurement and the last velocity fix change; the
        declaration's ``quiet`` hook, gps_sensor.quiet)."""
        if self.quiet_pos is not None or self.quiet_vel is not None:
            vf = None if self.quiet_vel is None else (self.quiet_vel[0], self.vel.vel[self.quiet_vel[1]])
            self.on_run.quiet(self.tracker, self.quiet_pos, vf)
        self.quiet_pos = self.quiet_vel = None

    def baro_health(self, jb1, flush=False):
        """The compiled loop's baro verdicts [jb_seen, jb1) into the rejection streak. Without a
        rejection since the last call and no streak open, only the time of the last accepted fix
        would change (Tracker.accepted): that is written when the tracker is next read (flush:
        before recover and at the end), so a quiet segment costs one comparison."""
        if jb1 <= self.jb_seen:
            return
        if not self.baro_open and self.b_nrej[0] == self.nrej_seen:  # all accepted, no streak open
            if flush:
                self.tracker.accepted(self.v_prop, float(self.t[self.baro_m.rows[jb1 - 1]]))
                self.jb_seen = jb1
            return
        rows = np.asarray(self.baro_m.rows[self.jb_seen:jb1], np.int64)  # Tracker.update of each, as arrays
        self.tracker.update_many(self.v_prop, self.t[rows], self.b_rec[self.jb_seen:jb1, 1], self.rcfg.baro_after_s)
        self.jb_seen, self.nrej_seen = jb1, int(self.b_nrej[0])
        self.baro_open = not self.tracker.quiet(self.v_prop)

    def flush_feedback(self):
        """Apply the pending feedback of the last fast GPS epoch (filtercore.epoch_feedback)."""
        from . import filtercore

        if self.pend_row >= 0:
            self.ine = filtercore.epoch_feedback(self.nav, self.est, self.pend_x, self.pend_p, self.P, self.setup.model,
                                                 self.li, self.pend_row, self.nav_out, self.sd_out, self.est_out,
                                                 self.nees_p, self.ine)
            self.pend_row = -1

    def _recover(self, group, done, x, marks):
        """The gate-health step of an epoch (measurements.recovery.recover), the tracker read first."""
        from .measurements.recovery import recover

        self.flush_quiet()
        self.baro_health(self.jb, True)
        x = recover(self.tracker, self.resets, self.rcfg, group, done, self.ep, x, self.P, self.to_model, self.lay,
                    self.setup, self.b_rec, self.jb, marks)
        self.gps_quiet = self.tracker.quiet(*self.v_fast)
        self.baro_open = not self.tracker.quiet(self.v_prop)
        return x

    # ---- the loop ----------------------------------------------------------------------------

    def run(self):
        gi, ng = 0, len(self.groups)
        while gi < ng:
            gi = self._fast(gi) if self.fast[gi] else self._python_epoch(gi)
        return self._finish()

    def _fast(self, gi):
        """The run of GPS epochs gi .. f_end[gi] - 1 in one compiled call, up to the first that
        needs the gate-health step (gps_run): feedback, propagation, rows, gates and update; that
        one is then finished here (:meth:`_handed`). Returns the next group."""
        from . import coldsplit
        from .measurements.gps import gps_run

        s = self
        bt = s.batch and (not s.rec_on or (s.gps_quiet and not s.baro_open))
        if s.pend_row >= 0:  # the pending feedback goes in through gps_run's buffers
            if s.pend_x is not s.xbuf:
                s.xbuf[:] = s.pend_x
            if s.pend_p is not s.pbuf:
                s.pbuf[:] = s.pend_p
        if s.hdg_on:
            from .measurements.recovery import HEADING_KEY

            h = s.tracker.s.get(HEADING_KEY)
            s.hst[:] = (*h, 1.0) if h is not None else 0.0
        # the kernel's arguments packed in plain tuples (measurements.gps.GpsRunArgs: their names)
        kcfg = (s.setup.model, s.cov_steps, s.row0, s.final, tuple(s.li), tuple(s.setup.tau), s.k_flt.aux_F)
        pa = (s.nav, s.P, s.est, s.prev, s.dtheta, s.dv, s.dt, s.setup.qc, s.work, s.acc, s.nav_out, s.sd_out,
              s.est_out)
        health = (bt, s.rec_on, int(s.b_nrej[0]), s.hdg_k, s.iy, s.hst)
        args = ((s.xbuf, s.pbuf, s.nees_p), s.pend_row, s.ine, pa, s.k, kcfg, s.baro_t, s.jb, s.rec,
                (s.t, s.fk, s.fj, s.fw), s.ep.t_decay, (gi, s.f_end[gi] if bt else gi + 1), s.gdat,
                (s.T, s.st_b, s.nis_b, s.yb_b, s.sb_b, s.g_rec), s.ig, health)
        # a cold compile: 2 processes (not with NUMBA_DISABLE_JIT, where gps_run is a plain function)
        split = coldsplit.start(gps_run, args) if getattr(gps_run, "signatures", True) == [] else None
        try:
            i, handed, s.ine, s.jb, s.ep.t_decay, kacc, s.ig = gps_run(*args)
        finally:
            if split is not None:
                split.finish()
        s.pend_row = -1
        if s.hdg_on and s.hst[4] > 0.5:
            from .measurements.recovery import HEADING_KEY

            s.tracker.s[HEADING_KEY] = (float(s.hst[0]), float(s.hst[1]), float(s.hst[2]), int(s.hst[3]))
        if i > gi:  # epochs gi .. i - 1 were quiet: their feedback pending, the last fix's time only
            s.nees_idx.extend(s.fk[gi:i].tolist())
            if s.rec_on:
                s.quiet_pos = s.t[s.fk[i - 1]]
                w = np.flatnonzero(s.fw[gi:i])
                if len(w):
                    s.quiet_vel = (s.t[s.fk[gi + w[-1]]], int(s.fj[gi + w[-1]]))
            s.pend_x, s.pend_p, s.pend_row = s.xbuf, s.pbuf, int(s.fk[i - 1])
            s.k = int(s.fk[i - 1])
            s.ep.t, s.ep.dt_prev = s.t[s.k], s.dt[s.k - 1]
        if not handed:
            return i
        self._handed(i, kacc)
        return i + 1

    def _handed(self, i, kacc):
        """Epoch i of the fast path, updated by gps_run and handed back for the gate-health step."""
        from . import kalman
        from .measurements import stacked

        s = self
        kk, group = s.groups[i]
        j0, wv = int(s.fj[i]), bool(s.fw[i])
        s.k = kk
        s.ep.t, s.ep.dt_prev = s.t[kk], s.dt[kk - 1]
        if s.rec_on:
            s.baro_health(s.jb)
        x, Pn = s.xbuf, s.pbuf
        marks = [] if s.record is not None else None  # the smoother's inflation records of this epoch
        if kacc and s.hdg_on:
            _heading_check(marks, s.tracker, s.rcfg, s.resets, s.ep.t, x, s.P[s.iy, s.iy], Pn, s.lay)
        if s.rec_on:
            if s.gps_quiet and not s.baro_open and s.st_b[0] == stacked.ACCEPTED and \
                    (not wv or s.st_b[1] == stacked.ACCEPTED):
                # no streak open (GPS or baro), all accepted: only the time of the last fix changes
                # (Tracker.accepted, written when the tracker is next read: flush_quiet)
                s.quiet_pos = s.ep.t
                if wv:
                    s.quiet_vel = (s.ep.t, j0)
            else:
                s.P[:] = 0.5 * (Pn + Pn.T)
                Pn = s.P
                nblk = 2 if wv and s.st_b[1] != stacked.SKIPPED else 1
                done = [(m, kalman.Innovation(s.yb_b[b].copy(), s.sb_b[b].copy(), float(s.nis_b[b]),
                                              bool(s.st_b[b] == stacked.ACCEPTED))) for b, (m, _) in
                        enumerate(group[:nblk])]
                # (flush_quiet and baro_health(jb, True) come first in _recover, as before: after the
                # symmetrization, which neither reads)
                x = s._recover(group, done, x.copy(), marks)
        if s.record is not None:
            _record_epoch(s.record, s.upd, kk, x, marks, s.row0)
        s.nees_idx.append(kk)
        s.pend_x, s.pend_p, s.pend_row = x, Pn, kk

    def _python_epoch(self, gi):
        """Epoch gi through the stacked update of its models (measurements.stacked.stacked_epoch)."""
        from .measurements import stacked
        from .state import N_NAV_ERR

        s = self
        kk, group = s.groups[gi]
        s.flush_feedback()
        if kk > s.k:
            s.jb = s.run_to(s.k, kk, s.jb)
            if s.rec_on:
                s.baro_health(s.jb)
            s.k = kk
        s.ep.t, s.ep.dt_prev = s.t[kk], s.dt[kk - 1]
        p_yaw = s.P[s.iy, s.iy]
        marks = [] if s.record is not None else None
        x, done = stacked.stacked_epoch(group, s.ep, s.P, s.to_model, s.gate)
        if s.hdg_on and np.any(x):
            _heading_check(marks, s.tracker, s.rcfg, s.resets, float(s.t[kk]), x, p_yaw, s.P, s.lay)
        for m, inn in done:
            sd_y = np.sqrt(inn.S.diagonal())
            s.innov.append((s.t[kk], m.name, m.dim, inn.nis, inn.accepted, *_pad3(inn.y), *_pad3(sd_y)))
        if s.rec_on:
            x = s._recover(group, done, x, marks)
        if s.record is not None:
            _record_epoch(s.record, s.upd, kk, x, marks, s.row0)
        if np.any(x):  # closed-loop feedback and reset
            s.nav[:] = s.fp.remove_error(s.nav, x, s.setup.model, s.li)
            s.est[s.lay.sensor] += x[s.lay.sensor]
        s.nav_out[kk] = s.nav
        s.sd_out[kk] = np.sqrt(np.diag(s.P))
        s.est_out[kk] = s.est
        if any(m.nees_epoch for m, _ in group):
            s.nees_idx.append(kk)
            s.nees_p[s.ine] = s.P[:N_NAV_ERR, :N_NAV_ERR]
            s.ine += 1
        return gi + 1

    def _finish(self):
        """The chunk's outputs (run_aided's 5-tuple) and the state after it."""
        s = self
        s.flush_feedback()
        if s.k < s.nsamp:
            s.jb = s.run_to(s.k, s.nsamp, s.jb)
        if s.rec_on:
            s.baro_health(s.jb, True)
        s.flush_quiet()
        n, bm = s.n, s.baro_m
        if s.record is not None:
            s.record.add_chunk(s.rec, s.row0 + np.asarray(bm.rows, np.int64),
                               s.row0 + np.array([r for r, _ in s.upd], np.int64),
                               np.array([c for _, c in s.upd]).reshape(-1, n), s.P)
        nees_p = s.nees_p[:s.ine]
        innov_df = _innovation_table(s.innov, s.g_rec[:s.ig] if s.pos is not None else None,
                                     s.pos.name if s.pos is not None else None,
                                     s.t[bm.rows] if len(bm.rows) else None, bm.name, bm.dim, s.b_rec)
        new_state = AidedState(s.nav.copy(), s.P.copy(), s.est.copy(), s.prev.copy(), s.acc.copy(),
                               float(s.ep.t_decay), s.row0 + s.nsamp, s.cov_steps, s.carry, s.tracker.carry(),
                               tuple(s.resets))
        return (s.nav_out, s.sd_out, s.est_out, innov_df, (np.asarray(s.nees_idx, int), nees_p), new_state)
