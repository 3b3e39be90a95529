"""One orchestration path from a scenario to its outputs: the run behind ``irsfusion free``,
``irsfusion compare``, ``irsfusion report SCENARIO`` and every Monte Carlo task.

    scenario -> Specs (resolved once) -> simulate (named random streams) -> free-inertial
             -> aided filter (navigator) -> evaluation against truth -> summary.json / CSV tables

:func:`run_compare` simulates once and runs free-inertial and aided on that same sensor
realization; :func:`write_compare` writes its tables (``aided.csv`` by
:func:`irsfusion.frames.aided_frame`) and its summary.json (``"kind": "compare"``, written by
this module only). The Monte Carlo tasks (:func:`irsfusion.montecarlo.run_task`) call
:func:`run_compare` too, so run i of a campaign is exactly ``irsfusion compare --seed S+i``.
"""

from __future__ import annotations

import dataclasses
import datetime
import functools

import numpy as np

from . import metrics, outputs
from ._version import __version__
from .evaluation import (N_NAV_ERR, aided_summary, errors_vs_truth, errors_vs_truth_ecef, health_frame, nees_series,
                         outage_stats)
from .frames import aided_frame
from .navigator import aided_start, filter_setup, run_aided_chunk
from .simulate import rng_streams, simulate
from .specs import Specs, spec_dict
from .summaries import filter_block, header

__all__ = [
    "FreeResult", "AidedResult", "CompareResult", "Specs", "spec_dict", "filter_config", "filter_specs", "truth_of",
    "scenario_truth", "output_rows", "initial_estimate", "run_free_inertial", "simulate_summary", "free_summary", "aided_from_sim", "run_compare",
    "compare_frames", "write_compare", "aided_table", "compare_aided_frame", "smoothed_table",
]


@dataclasses.dataclass(frozen=True)
class FreeResult:
    t: np.ndarray
    nav: np.ndarray  # (n+1, 10)
    err: dict
    summary: dict
    extra: dict = dataclasses.field(default_factory=dict)  # frame outputs beside NED (navframe.to_ned)
    frame_nav: np.ndarray | None = None  # the frame's own state rows (None: NED, the same as nav)

    def __repr__(self) -> str:
        return f"FreeResult({len(self.t)} samples, horizontal RMS {self.summary['horizontal_error_m']['rms']:.4g} m)"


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
    setup: object  # navigator.FilterSetup
    extra: dict = dataclasses.field(default_factory=dict)  # frame outputs beside NED (navframe.to_ned)
    resets: tuple = ()  # rows of measurements.recovery.RESET_COLUMNS
    smoothed: object = None  # smoother.evaluate.SmoothedResult (smooth=True)
    frame_nav: np.ndarray | None = None  # the frame's own state rows (None: NED, the same as nav)

    def __repr__(self) -> str:
        return (f"AidedResult({self.setup.model_name}-angle, {self.setup.layout.n} states, {len(self.t)} samples, "
                f"horizontal RMS {self.summary['horizontal_error_m']['rms']:.4g} m"
                + (", smoothed" if self.smoothed is not None else "") + ")")


@dataclasses.dataclass(frozen=True)
class CompareResult:
    sim: object  # simulate.SimData
    free: FreeResult
    aided: AidedResult
    summary: dict  # summary.json, "kind": "compare"
    step: int = 1  # row stride of the IMU-rate tables (output_rate_hz)
    integrity: object = None  # [integrity]: integrity.csv's DataFrame (gnss.ssbank.monitor), None without

    @property
    def smoothed(self):
        """The RTS-smoothed solution (smoother.evaluate.SmoothedResult) or None."""
        return self.aided.smoothed

    def __repr__(self) -> str:
        return f"CompareResult({self.sim!r}, {self.free!r}, {self.aided!r})"


# ---- the scenario's pieces, resolved once ------------------------------------------------------


def filter_config(sc, error_model=None):
    """The scenario's filter configuration with ``error_model`` overriding its model."""
    cfg = sc.filter if error_model is None else dataclasses.replace(sc.filter, error_model=error_model)
    cfg.validate()
    from .catalog import nav_frame as frame_info

    nf = frame_info(nav_frame(sc))
    if cfg.error_model not in nf.error_models:
        from .config import ConfigError

        key = "--error-model" if error_model is not None else f"{sc.path or sc.name}: filter.error_model"
        raise ConfigError(f"{key}: {cfg.error_model!r} is not available in the {nf.label} frame ([nav] frame = "
                          f"\"{nf.name}\" has {', '.join(nf.error_models)})")
    from .scenario import check_frame_features

    check_frame_features(cfg, nf.name, sc.path or sc.name)  # [filter.zupt] etc. with --frame wander (issue 27)
    icfg = getattr(sc, "integrity", None)
    if icfg is not None and icfg.enabled and getattr(sc, "gnss", None) is not None:  # the GNSS gate under the monitor
        g = cfg.gate_probability if cfg.gnss_gate_probability is None else cfg.gnss_gate_probability
        cfg = dataclasses.replace(cfg, gnss_gate_probability=icfg.filter_gate_probability(1.0 / sc.gnss.rate_hz, g))
    return cfg


def filter_specs(sc, cfg=None):
    """(simulating IMU, GPS, baro specs, filter-belief IMU, GPS, baro specs) of a scenario
    (:meth:`Specs.from_scenario`; the filter's default to the simulating ones)."""
    s = Specs.from_scenario(sc, cfg=cfg)
    return s.imu, s.gps, s.baro, s.filter_imu, s.filter_gps, s.filter_baro


@functools.lru_cache(maxsize=2)
def truth_of(initial, segments, dt):
    """The truth trajectory of a flight (it depends on the flight only, never on the seed):
    generated once per process and kept for the next call (two flights at most)."""
    from . import trajectory

    return trajectory.generate(initial, segments, dt)


@functools.lru_cache(maxsize=2)
def route_truth_of(start, segments, dt):
    """:func:`truth_of` for a great-circle route (:func:`irsfusion.greatcircle.generate`, ECEF truth)."""
    from . import greatcircle

    return greatcircle.generate(start, segments, dt)


def scenario_truth(sc):
    """The truth trajectory of scenario ``sc`` (:func:`truth_of` or :func:`route_truth_of`, cached)."""
    if hasattr(sc, "start"):  # scenario.RouteScenario
        return route_truth_of(sc.start, sc.segments, sc.dt)
    return truth_of(sc.initial, sc.segments, sc.dt)


def nav_frame(sc) -> str:
    """The navigation frame of a scenario (``[nav] frame``, NED by default)."""
    nav = getattr(sc, "nav", None)
    return nav.frame if nav is not None else "ned"


def check_frame(sc, truth) -> None:
    """Refuse to mechanize scenario ``sc`` in the NED frame along a truth beyond its latitude limit:
    a ConfigError (exit 2) naming the latitude, the time and ``[nav] frame = "wander"``
    (:func:`irsfusion.wander.check_ned_latitude`; the one such check of the pipeline)."""
    from .config import ConfigError
    from .wander import check_ned_latitude

    if nav_frame(sc) != "ned":
        return
    try:
        check_ned_latitude(truth.lat, truth.t, source=str(sc.path) if sc.path is not None else sc.name)
    except ValueError as exc:
        raise ConfigError(f"{exc} (or pass --frame wander)") from None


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


# ---- the runs ----------------------------------------------------------------------------------


def refuse_ned_route(sc, truth=None) -> None:
    """:func:`check_frame` before any simulation for a great-circle route (which may cross a pole)
    in the NED frame, on its (cached) truth; nothing to do otherwise."""
    if nav_frame(sc) == "ned" and hasattr(sc, "start"):
        check_frame(sc, scenario_truth(sc) if truth is None else truth)


def run_free_inertial(sim) -> FreeResult:
    """Pure IRS mechanization of the simulated (error-laden) IMU from the true initial state;
    no aiding at all, vertical channel included; in the scenario's navigation frame
    (:func:`irsfusion.navframe.run_free`), its NED outputs and errors against truth."""
    from . import navframe

    tr = sim.truth
    frame = nav_frame(sim.scenario)
    check_frame(sim.scenario, tr)
    fnav = navframe.run_free(sim.nav0(), sim.imu.dtheta, sim.imu.dv, sim.dt, frame)
    nav, extra = navframe.to_ned(fnav, frame)
    err = errors_vs_truth(nav, tr) if frame == "ned" else errors_vs_truth_ecef(fnav, tr)
    return FreeResult(tr.t, nav, err, metrics.summarize(tr.t, err), extra, None if frame == "ned" else fnav)


def simulate_summary(sim, files) -> dict:
    """summary.json of ``irsfusion simulate`` (``"kind": "simulate"``): what was simulated, with
    which seed and specs, and the rows of each file written."""
    sc = sim.scenario
    return {**header("simulate"), "scenario": sc.name, "description": sc.description, "seed": sim.seed,
            "version": __version__, "imu_rate_hz": sc.imu.rate_hz, "duration_s": float(sim.truth.t[-1] - sim.truth.t[0]),
            "specs": sim.specs.summary(), "outages": [list(o) for o in sc.gps.outages] if sc.gps.enabled else [],
            "rows": {name: int(len(df)) for name, df in files.items()}}


def free_summary(sim, free: FreeResult, output_rate_hz: float) -> dict:
    """summary.json of ``irsfusion free`` (``"kind": "free"``)."""
    return {**header("free"), "scenario": sim.scenario.name, "seed": sim.seed, "version": __version__,
            "imu_spec": sim.imu_spec.name, "output_rate_hz": output_rate_hz, "free": free.summary}


def initial_estimate(nav0_true, setup, rng, frame: str = "ned") -> np.ndarray:
    """The aided filter's initial state: the true state plus an error drawn from its own P0
    (position, velocity, attitude) with ``rng`` (the ``init`` stream of the seed)."""
    from . import errors, navframe

    lay = setup.layout
    dx0 = np.zeros(lay.n)
    dx0[:N_NAV_ERR] = rng.standard_normal(N_NAV_ERR) * np.sqrt(np.diag(setup.p0)[:N_NAV_ERR])
    # the initial error is drawn and injected in NED (psi; the wander frame starts with alpha = 0,
    # its axes those of NED): the same computed initial state in every frame
    return navframe.from_ned(errors.inject_error(nav0_true, dx0, setup.model, lay.ints), frame)


def aided_from_sim(sim, cfg, specs: Specs | None = None, init_rng=None, smooth=False, measurements=()) -> AidedResult:
    """The aided run on simulated data, evaluated against truth. The filter believes the
    filter-belief specs of ``specs`` (default the ones the simulation was made with,
    ``sim.specs``) and starts from the true state plus an initial error drawn from its own P0
    (position, velocity, attitude) with the ``init`` random stream of the seed
    (:func:`irsfusion.simulate.rng_streams`) unless ``init_rng`` is given. smooth: also the
    RTS-smoothed solution (:mod:`irsfusion.smoother`; the forward pass records in memory).
    measurements: user measurements with their tables (:mod:`irsfusion.measurements.user`)."""
    from . import navframe

    specs = sim.specs if specs is None else specs
    tr = sim.truth
    frame = nav_frame(sim.scenario)
    check_frame(sim.scenario, tr)
    from .measurements import registry

    tables = registry.sim_tables(sim)  # the registry's tables (tight GNSS: its measurement on the raw observations)
    # with [gnss] the fixes are the receiver's least-squares ones, each with its own sd (no GPS states)
    setup = filter_setup(cfg, specs.filter_imu, specs.filter_gps if sim.gnss is None else None, specs.filter_baro,
                         frame=frame)
    rng = init_rng if init_rng is not None else rng_streams(sim.seed)["init"]
    nav0 = initial_estimate(sim.nav0(), setup, rng, frame)
    setup = registry.compose_states(setup, tables)  # the sensors' own states (tight GNSS: clock, range biases)
    lay = setup.layout
    lever = sim.scenario.gps.lever_arm_m
    store = None
    if smooth:
        from .smoother import ForwardStore

        store = ForwardStore(lay.n)
    st0 = aided_start(tr.t, sim.imu.dtheta, sim.imu.dv, sim.dt, nav0, setup)  # run_aided, keeping the end state
    st0, setup = registry.start_states(st0, setup, tables, tr.t[0])
    fnav, sd, est, innov, (nidx, p9), st = run_aided_chunk(tr.t, sim.imu.dtheta, sim.imu.dv, sim.dt, st0, setup,
                                                           lever_arm_b=lever, use_gps_velocity=cfg.gps_velocity,
                                                           final=True, record=store, measurements=measurements,
                                                           tables=tables)
    nav, extra = navframe.to_ned(fnav, frame)
    err = errors_vs_truth(nav, tr) if frame == "ned" else errors_vs_truth_ecef(fnav, tr)
    nees = nees_series(fnav[nidx], tr.nav_state(nidx), p9, setup.model, lay, frame)
    summ = aided_summary(metrics.summarize(tr.t, err), registry.summary_innovations(setup, tables, innov), setup,
                         nees, err["pos"], sd[:, lay.POS], st.resets)
    smoothed = None
    if store is not None:
        from .smoother import backward
        from .smoother.evaluate import smooth_vs_truth

        smoothed = smooth_vs_truth(tr.t, fnav, est, setup, backward(store), tr, nidx)  # the frame's own rows
        store.close()
    return AidedResult(tr.t, nav, sd, est, err, summ, innov, health_frame(tr.t[nidx], nees), setup, extra, st.resets,
                       smoothed, None if frame == "ned" else fnav)


def run_compare(sc, seed=None, imu_spec=None, error_model=None, created=None, *, truth=None,
                output_rate_hz: float = 0.0, progress=None, smooth: bool = False, components: bool = True,
                measurements=()) -> CompareResult:
    """Simulate once, then run free-inertial and aided on that same sensor realization.

    ``imu_spec`` overrides the simulating IMU (an ImuSpec or a preset name / file, as
    ``--imu``), ``error_model`` the filter's; ``truth`` a trajectory of ``sc`` already generated
    (:func:`scenario_truth`); ``output_rate_hz`` the rate of the rows :func:`compare_frames`
    writes (0: every IMU sample), recorded in the summary; ``smooth`` adds the RTS-smoothed
    solution (summary keys ``smoothed``, ``components.smoothed``, ``smoothed_outage_stats``).
    ``progress(message)``, when given, is called at the start of each phase. ``components=False``
    leaves the per-component tables out of the summary (the Monte Carlo tasks, which reduce the
    runs themselves: 0.05 s of a default run). ``measurements``: user measurements given to the
    aided run (:mod:`irsfusion.measurements.user`)."""
    say = progress or (lambda msg: None)
    cfg = filter_config(sc, error_model)
    refuse_ned_route(sc, truth)
    specs = Specs.from_scenario(sc, imu=imu_spec)
    say(f"simulating {sc.name}: {sc.duration_s:.0f} s at {sc.imu.rate_hz:g} Hz")
    sim = simulate(sc, seed=seed, truth=truth, specs=specs)
    say("free-inertial mechanization")
    free = run_free_inertial(sim)
    say(f"aided ({cfg.error_model}-angle error-state filter)" + (" and RTS smoother" if smooth else ""))
    aided = aided_from_sim(sim, cfg, smooth=smooth, measurements=measurements)
    step = outputs.decimation_step(sc.imu.rate_hz, output_rate_hz)
    outs = [list(o) for o in sc.gps.outages] if sc.gps.enabled else []
    summary = {
        **header("compare"),
        "scenario": sc.name,
        "description": sc.description,
        "seed": sim.seed,
        "version": __version__,
        "error_model": cfg.error_model,
        "nav_frame": nav_frame(sc),
        "created": created or datetime.date.today().isoformat(),
        "imu_rate_hz": sc.imu.rate_hz,
        "output_rate_hz": sc.imu.rate_hz / step,
        "specs": specs.summary(),
        "filter": filter_block(cfg, aided.setup),
        "outages": outs,
        "free": free.summary,
        "aided": aided.summary,
        "components": ({"free": metrics.component_table(free.err), "aided": metrics.component_table(aided.err)}
                       if components else {}),
        "outage_stats": outage_stats(aided.t, aided.err["pos"], sc.gps.outages) if sc.gps.enabled else [],
    }
    if sim.gnss is not None:  # [gnss]: coupling, satellites, per-satellite gate, clock (measurements.gnss_tight)
        from .measurements.gnss_tight import gnss_summary

        summary["gnss"] = gnss_summary(aided, sim)
    integ = None
    if getattr(sc, "integrity", None) is not None and sc.integrity.enabled:  # the sub-filter bank (gnss.ssbank)
        from .gnss.ssbank import run_integrity

        say("integrity: sub-filter bank, one filter per satellite")
        integ, summary["integrity"] = run_integrity(sim, cfg, aided, sc.integrity, aided_from_sim)
    if aided.smoothed is not None:
        s = aided.smoothed
        summary["smoothed"] = s.summary
        if components:
            summary["components"]["smoothed"] = metrics.component_table(s.err)
        summary["smoothed_outage_stats"] = outage_stats(s.t, s.err["pos"], sc.gps.outages) if sc.gps.enabled else []
        summary["smoother_consistency"] = smoother_consistency(aided, s)
    return CompareResult(sim, free, aided, summary, step, integ)


def smoother_consistency(aided: AidedResult, s) -> dict:
    """The ``"smoother_consistency"`` block of a simulated run (:mod:`irsfusion.smoother.consistency`):
    forward and smoothed NEES at the GPS epochs against the truth, and the whole-run horizontal,
    vertical and heading RMS of both solutions."""
    from .smoother.consistency import BASIS_TRUTH, accuracy_entry, consistency_block

    fc, sc_ = metrics.component_table(aided.err), metrics.component_table(s.err)
    acc = {k: accuracy_entry(fc[c]["rms"], sc_[c]["rms"])
           for k, c in (("horizontal_m", "horizontal_m"), ("vertical_m", "vertical_m"), ("heading_deg", "yaw_deg"))}
    cols = ["nees", "nees_pos", "nees_vel", "nees_att"]
    return consistency_block(BASIS_TRUTH, aided.health[cols].to_numpy(), aided.health["t_s"].to_numpy(),
                             s.health[cols].to_numpy(), s.health["t_s"].to_numpy(), acc,
                             "whole run, every sample, against the simulated truth")


# ---- the tables --------------------------------------------------------------------------------


def _sensor_truth(sim, rows) -> dict:
    """The simulated sensor errors on the sample rows (SI), for the ``*_true_*`` columns."""
    def with_first(a):  # interval series (n, 3) -> sample rows (n + 1, 3): row 0 repeats interval 1
        return np.vstack([a[:1], a])[rows]

    imu = sim.imu
    out = {"gyro_bias": with_first(imu.gyro_bias_radps), "accel_bias": with_first(imu.accel_bias_mps2),
           "gyro_scale": with_first(imu.gyro_scale), "accel_scale": with_first(imu.accel_scale)}
    draw = getattr(imu, "draw", None)  # the per-run constants (sensors/imu.ImuErrorDraw)
    if draw is not None:
        from .state import MISALIGN_IJ

        k = len(out["gyro_scale"])
        for name, m in (("gyro_misalign", draw.gyro_misalign), ("accel_misalign", draw.accel_misalign)):
            out[name] = np.broadcast_to(np.array([m[i, j] for i, j in MISALIGN_IJ]), (k, 6))
    if sim.baro is not None and "bias_true_m" in sim.baro:
        out["baro_bias"] = np.interp(sim.truth.t[rows], sim.baro.t_s.to_numpy(), sim.baro.bias_true_m.to_numpy())
    return out


def aided_table(aided: AidedResult, sim, rows=slice(None)):
    """aided.csv rows of an aided run on simulated data (:func:`irsfusion.frames.aided_frame`)."""
    err = {k: v[rows] for k, v in aided.err.items()}
    df = aided_frame(aided.t[rows], aided.nav[rows], err, aided.sd[rows], aided.est[rows], aided.setup.layout,
                     _sensor_truth(sim, rows))
    return with_heading_columns(df, aided.nav, aided.extra, rows)


def compare_aided_frame(res: CompareResult, rows=slice(None)):
    """aided.csv rows of a compare run (:func:`aided_table`)."""
    return aided_table(res.aided, res.sim, rows)


def with_heading_columns(df, nav, extra, rows=slice(None)):
    """A solution table with the frame's output-only columns beside the true heading (none for
    NED): ``wander_angle_deg``, ``wander_heading_deg`` (continuous through a pole) and
    ``grid_heading_deg`` (northern polar grid, wander.grid_heading), inserted after ``yaw_deg``."""
    if not extra:
        return df
    from .attitude import quat_to_euler_batch
    from .wander import grid_heading, wrap_deg

    yaw = quat_to_euler_batch(np.ascontiguousarray(nav[rows, 6:10]))[:, 2]
    cols = {"wander_angle_deg": wrap_deg(np.degrees(extra["wander_angle"][rows])),
            "wander_heading_deg": np.degrees(extra["wander_heading"][rows]),
            "grid_heading_deg": wrap_deg(np.degrees(grid_heading(yaw, nav[rows, 1])))}
    at = list(df.columns).index("yaw_deg") + 1 if "yaw_deg" in df.columns else len(df.columns)
    for i, (k, v) in enumerate(cols.items()):
        df.insert(at + i, k, v)
    return df


def free_frame(res: FreeResult, rows=slice(None)):
    """free.csv rows of a free-inertial run (outputs.solution_frame plus the frame's heading columns)."""
    return with_heading_columns(outputs.solution_frame(res.t, res.nav, res.err, rows), res.nav, res.extra, rows)


def smoothed_table(aided: AidedResult, sim, rows=slice(None)):
    """smoothed.csv rows of an aided run on simulated data with ``smooth``: the aided.csv columns
    (:func:`irsfusion.frames.aided_frame`) of the RTS-smoothed solution, its errors against truth
    and its sigmas."""
    s = aided.smoothed
    err = {k: v[rows] for k, v in s.err.items()}
    return aided_frame(s.t[rows], s.nav[rows], err, s.sd[rows], s.est[rows], aided.setup.layout,
                       _sensor_truth(sim, rows))


def compare_smoothed_frame(res: CompareResult, rows=slice(None)):
    """smoothed.csv rows of a compare run (:func:`smoothed_table`)."""
    return smoothed_table(res.aided, res.sim, rows)


def compare_frames(res: CompareResult, step: int | None = None) -> dict:
    """The CSV tables of a compare run; the IMU-rate series keep every ``step``-th row (default
    the result's, from ``output_rate_hz``) and are built block by block as they are written
    (:class:`irsfusion.outputs.LazyTable`)."""
    sim = res.sim
    step = res.step if step is None else step
    rows = np.arange(0, len(sim.truth.t), step)
    frames = {
        "truth": outputs.LazyTable(rows, lambda r: truth_frame(sim.truth, r)),
        "free": outputs.LazyTable(rows, lambda r: free_frame(res.free, r)),
        "aided": outputs.LazyTable(rows, lambda r: compare_aided_frame(res, r)),
        "innovations": outputs.innovation_frame(res.aided.innovations),
        "filter_health": res.aided.health,
    }
    if res.aided.resets:  # resets.csv only when the gate-health recovery acted
        from .measurements.recovery import reset_frame

        frames["resets"] = reset_frame(res.aided.resets)
    if res.smoothed is not None:
        frames["smoothed"] = outputs.LazyTable(rows, lambda r: compare_smoothed_frame(res, r))
        frames["smoothed_health"] = res.smoothed.health
    from .measurements.registry import compiled_frames, sensor_frames

    frames.update(compiled_frames(sim))  # the registry's GPS and baro (gps.csv, baro.csv)
    if sim.gnss is not None:  # [gnss]: raw observations, satellites and clock per epoch (measurements.gnss_tight)
        from .measurements.gnss_tight import gnss_frames

        frames.update(gnss_frames(res.aided, sim))

    frames.update(sensor_frames(sim))  # the sensor registry's tables (odometer.csv, mag.csv, ...)
    if res.integrity is not None:  # [integrity]: per receiver epoch, levels, tests, alerts (gnss.ssbank)
        frames["integrity"] = res.integrity
    return frames


def truth_frame(truth, rows=slice(None)):
    """truth.csv rows (outputs.truth_frame), with ``grid_heading_deg`` for an ECEF (great-circle) truth."""
    df = outputs.truth_frame(truth, rows)
    if hasattr(truth, "grid_heading"):
        df["grid_heading_deg"] = np.degrees(truth.grid_heading[rows])
    return df


def write_compare(res: CompareResult, out_dir, fmt: str = "csv", progress=None) -> list:
    """Write the tables (:func:`compare_frames`) and summary.json of a compare run (``.parquet``
    tables with ``fmt="parquet"``)."""
    from .summaries import json_ready

    return outputs.write_outputs(out_dir, compare_frames(res), json_ready(res.summary), fmt=fmt, progress=progress)
