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

from . import __version__, metrics, outputs, strapdown
from .evaluation import N_NAV_ERR, aided_summary, errors_vs_truth, health_frame, nees_series, outage_stats
from .frames import aided_frame
from .navigator import filter_setup, run_aided
from .simulate import rng_streams, simulate
from .specs import Specs, spec_dict
from .summaries import filter_block, header

__all__ = [
    "FreeResult", "AidedResult", "CompareResult", "Specs", "spec_dict", "filter_config", "filter_specs", "truth_of",
    "scenario_truth", "output_rows", "run_free_inertial", "simulate_summary", "free_summary", "aided_from_sim", "run_compare",
    "compare_frames", "write_compare",
]


@dataclasses.dataclass(frozen=True)
class FreeResult:
    t: np.ndarray
    nav: np.ndarray  # (n+1, 10)
    err: dict
    summary: dict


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
    smoothed: object = None  # smoother.evaluate.SmoothedResult (smooth=True)


@dataclasses.dataclass(frozen=True)
class CompareResult:
    sim: object  # simulate.SimData
    free: FreeResult
    aided: AidedResult
    summary: dict  # summary.json, "kind": "compare"
    step: int = 1  # row stride of the IMU-rate tables (output_rate_hz)

    @property
    def smoothed(self):
        """The RTS-smoothed solution (smoother.evaluate.SmoothedResult) or None."""
        return self.aided.smoothed


# ---- the scenario's pieces, resolved once ------------------------------------------------------


def filter_config(sc, error_model=None):
    """The scenario's filter configuration with ``error_model`` overriding its model."""
    cfg = sc.filter if error_model is None else dataclasses.replace(sc.filter, error_model=error_model)
    cfg.validate()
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


def scenario_truth(sc):
    """The truth trajectory of scenario ``sc`` (:func:`truth_of`, cached)."""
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


# ---- the runs ----------------------------------------------------------------------------------


def run_free_inertial(sim) -> FreeResult:
    """Pure IRS mechanization of the simulated (error-laden) IMU from the true initial state;
    no aiding at all, vertical channel included."""
    tr = sim.truth
    nav = strapdown.run_free(sim.nav0(), np.ascontiguousarray(sim.imu.dtheta), np.ascontiguousarray(sim.imu.dv), sim.dt)
    err = errors_vs_truth(nav, tr)
    return FreeResult(tr.t, nav, err, metrics.summarize(tr.t, err))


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


def aided_from_sim(sim, cfg, specs: Specs | None = None, init_rng=None, smooth=False) -> AidedResult:
    """The aided run on simulated data, evaluated against truth. The filter believes the
    filter-belief specs of ``specs`` (default the ones the simulation was made with,
    ``sim.specs``) and starts from the true state plus an initial error drawn from its own P0
    (position, velocity, attitude) with the ``init`` random stream of the seed
    (:func:`irsfusion.simulate.rng_streams`) unless ``init_rng`` is given. smooth: also the
    RTS-smoothed solution (:mod:`irsfusion.smoother`; the forward pass records in memory)."""
    from . import errors

    specs = sim.specs if specs is None else specs
    tr = sim.truth
    setup = filter_setup(cfg, specs.filter_imu, specs.filter_gps, specs.filter_baro)
    lay = setup.layout
    rng = init_rng if init_rng is not None else rng_streams(sim.seed)["init"]
    dx0 = np.zeros(lay.n)
    dx0[:N_NAV_ERR] = rng.standard_normal(N_NAV_ERR) * np.sqrt(np.diag(setup.p0)[:N_NAV_ERR])
    nav0 = errors.inject_error(sim.nav0(), dx0, setup.model, lay.ints)
    lever = sim.scenario.gps.lever_arm_m
    store = None
    if smooth:
        from .smoother import ForwardStore

        store = ForwardStore(lay.n)
    nav, sd, est, innov, (nidx, p9) = run_aided(tr.t, sim.imu.dtheta, sim.imu.dv, sim.dt, nav0, setup, sim.gps, sim.baro,
                                                lever, cfg.gps_velocity, record=store)
    err = errors_vs_truth(nav, tr)
    nees = nees_series(nav[nidx], tr.nav_state(nidx), p9, setup.model, lay)
    summ = aided_summary(metrics.summarize(tr.t, err), innov, setup, nees, err["pos"], sd[:, lay.POS])
    smoothed = None
    if store is not None:
        from .smoother import backward
        from .smoother.evaluate import smooth_vs_truth

        smoothed = smooth_vs_truth(tr.t, nav, est, setup, backward(store), tr, nidx)
        store.close()
    return AidedResult(tr.t, nav, sd, est, err, summ, innov, health_frame(tr.t[nidx], nees), setup, smoothed)


def run_compare(sc, seed=None, imu_spec=None, error_model=None, created=None, *, truth=None,
                output_rate_hz: float = 0.0, smooth: bool = False) -> CompareResult:
    """Simulate once, then run free-inertial and aided on that same sensor realization.

    ``imu_spec`` overrides the simulating IMU (an ImuSpec or a preset name / file, as
    ``--imu``), ``error_model`` the filter's; ``truth`` a trajectory of ``sc`` already generated
    (:func:`scenario_truth`); ``output_rate_hz`` the rate of the rows :func:`compare_frames`
    writes (0: every IMU sample), recorded in the summary; ``smooth`` adds the RTS-smoothed
    solution (summary keys ``smoothed``, ``components.smoothed``, ``smoothed_outage_stats``)."""
    cfg = filter_config(sc, error_model)
    specs = Specs.from_scenario(sc, imu=imu_spec)
    sim = simulate(sc, seed=seed, truth=truth, specs=specs)
    free = run_free_inertial(sim)
    aided = aided_from_sim(sim, cfg, smooth=smooth)
    step = outputs.decimation_step(sc.imu.rate_hz, output_rate_hz)
    outs = [list(o) for o in sc.gps.outages] if sc.gps.enabled else []
    summary = {
        **header("compare"),
        "scenario": sc.name,
        "description": sc.description,
        "seed": sim.seed,
        "version": __version__,
        "error_model": cfg.error_model,
        "created": created or datetime.date.today().isoformat(),
        "imu_rate_hz": sc.imu.rate_hz,
        "output_rate_hz": sc.imu.rate_hz / step,
        "specs": specs.summary(),
        "filter": filter_block(cfg, aided.setup),
        "outages": outs,
        "free": free.summary,
        "aided": aided.summary,
        "components": {"free": metrics.component_table(free.err), "aided": metrics.component_table(aided.err)},
        "outage_stats": outage_stats(aided.t, aided.err["pos"], sc.gps.outages) if sc.gps.enabled else [],
    }
    if aided.smoothed is not None:
        s = aided.smoothed
        summary["smoothed"] = s.summary
        summary["components"]["smoothed"] = metrics.component_table(s.err)
        summary["smoothed_outage_stats"] = outage_stats(s.t, s.err["pos"], sc.gps.outages) if sc.gps.enabled else []
    return CompareResult(sim, free, aided, summary, step)


# ---- the tables --------------------------------------------------------------------------------


def _sensor_truth(sim, rows) -> dict:
    """The simulated sensor errors on the sample rows (SI), for the ``*_true_*`` columns."""
    def with_first(a):  # interval series (n, 3) -> sample rows (n + 1, 3): row 0 repeats interval 1
        return np.vstack([a[:1], a])[rows]

    imu = sim.imu
    out = {"gyro_bias": with_first(imu.gyro_bias_radps), "accel_bias": with_first(imu.accel_bias_mps2),
           "gyro_scale": with_first(imu.gyro_scale), "accel_scale": with_first(imu.accel_scale)}
    if sim.baro is not None and "bias_true_m" in sim.baro:
        out["baro_bias"] = np.interp(sim.truth.t[rows], sim.baro.t_s.to_numpy(), sim.baro.bias_true_m.to_numpy())
    return out


def compare_aided_frame(res: CompareResult, rows=slice(None)):
    """aided.csv rows of a compare run (:func:`irsfusion.frames.aided_frame`)."""
    a = res.aided
    err = {k: v[rows] for k, v in a.err.items()}
    return aided_frame(a.t[rows], a.nav[rows], err, a.sd[rows], a.est[rows], a.setup.layout,
                       _sensor_truth(res.sim, rows))


def compare_smoothed_frame(res: CompareResult, rows=slice(None)):
    """smoothed.csv rows of a compare run: the aided.csv columns (:func:`irsfusion.frames.aided_frame`)
    of the RTS-smoothed solution, its errors against truth and its sigmas."""
    s = res.smoothed
    err = {k: v[rows] for k, v in s.err.items()}
    return aided_frame(s.t[rows], s.nav[rows], err, s.sd[rows], s.est[rows], res.aided.setup.layout,
                       _sensor_truth(res.sim, rows))


def compare_frames(res: CompareResult, step: int | None = None) -> dict:
    """The CSV tables of a compare run; the IMU-rate series keep every ``step``-th row (default
    the result's, from ``output_rate_hz``) and are built block by block as they are written
    (:class:`irsfusion.outputs.LazyTable`)."""
    from .columns import BARO_COLUMNS

    sim = res.sim
    step = res.step if step is None else step
    rows = np.arange(0, len(sim.truth.t), step)
    frames = {
        "truth": outputs.LazyTable(rows, lambda r: outputs.truth_frame(sim.truth, r)),
        "free": outputs.LazyTable(rows, lambda r: outputs.solution_frame(res.free.t, res.free.nav, res.free.err, r)),
        "aided": outputs.LazyTable(rows, lambda r: compare_aided_frame(res, r)),
        "innovations": res.aided.innovations,
        "filter_health": res.aided.health,
    }
    if res.smoothed is not None:
        frames["smoothed"] = outputs.LazyTable(rows, lambda r: compare_smoothed_frame(res, r))
        frames["smoothed_health"] = res.smoothed.health
    if sim.gps is not None:
        frames["gps"] = sim.gps
    if sim.baro is not None:
        frames["baro"] = sim.baro[list(BARO_COLUMNS)]
    return frames


def write_compare(res: CompareResult, out_dir) -> list:
    """Write the tables (:func:`compare_frames`) and summary.json of a compare run."""
    from .summaries import json_ready

    return outputs.write_outputs(out_dir, compare_frames(res), json_ready(res.summary))
