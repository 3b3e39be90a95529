"""Monte Carlo campaigns: many seeded runs of one scenario, reduced on the workers, and the
statistics that say whether the filter's sigma is honest.

Runs and seeds
    Run i of a campaign with seed S uses seed S + i: it is exactly the run behind
    ``irsfusion compare <scenario> --seed S+i --error-model <model>`` (same simulation, same
    free-inertial and aided runs, same initial-error draw), so any run can be replayed and
    inspected alone. :func:`run_task` is a pure function of (scenario, seed, error model,
    decimation); the truth trajectory, which does not depend on the seed, is generated once per
    worker process (:func:`irsfusion.pipeline.truth_of`).

Engines (:func:`run_campaign`, one interface)
    ``"local"``  :class:`concurrent.futures.ProcessPoolExecutor`, ``os.cpu_count()`` worker
                 processes by default, started with the "spawn" method (no fork of a process
                 that may hold numba / BLAS threads; a script calling it needs the usual
                 ``if __name__ == "__main__":`` guard);
    ``"dask"``   a ``distributed.Client`` on the scheduler address given (or on a loopback
                 ``LocalCluster`` of ``workers`` single-threaded processes when none is given):
                 ``client.map(run_task, ...)`` and ``as_completed``; the tasks are pure, so a
                 task lost with its worker is simply recomputed by the scheduler. The workers
                 need irsfusion installed (``pip install -e '.[cluster]'``) with the same
                 ``models/`` and scenario-relative spec files: the Scenario travels with each
                 task, the spec TOML files it names are read on the worker.
    An existing ``concurrent.futures.Executor`` or ``distributed.Client`` may be passed instead
    of the name; it is used and left open. Results are put back in run order, so the
    statistics are bit-identical whatever the engine, the number of workers or the completion
    order. Progress is reported through the ``progress(done, total)`` callback only (the CLI
    prints it).

What a run is reduced to (:class:`RunStats`), on the decimated grid (every ``decimate_s``,
sample 0 included)
    * aided error and filter 1-sigma of the 9 navigation components
      (:data:`irsfusion.covariance.NAV_COMPONENTS`): NED position m, NED velocity m/s, attitude
      error angle deg (NED components). The errors are expressed in the filter's own definitions
      (:func:`irsfusion.errors.nav_error`, the function behind the filter's NEES): for the phi
      model they are ``aided.err['pos']``, ``aided.err['vel']`` and ``aided.err['phi']`` (to
      first order), for the psi model the psi attitude angle and the computer-frame velocity
      error, so that an error and its sigma always mean the same quantity;
    * the free-inertial error in the same definitions (no sigma: the free run has no filter);
    * NEES of the 9 navigation states and of its position / velocity / attitude parts at the
      grid rows that are GPS epochs (NaN elsewhere);
    * NIS per sensor (gps_pos, gps_vel, baro): sum and count of the NIS values of the fixes in
      each grid interval (t_{j-1}, t_j], every fix counted (gated ones too);
    * the summary figures of both runs and the per-outage figures: the drift -- horizontal and
      vertical error and filter sigma at the last sample before the first fix after the outage
      -- with :func:`irsfusion.evaluation.outage_stats` (the same errors, and the re-convergence
      time).

Statistics (:func:`campaign_tables`, :func:`campaign_summary`)
    * per epoch: RMS over the runs of each error component next to the filter sigma
      (quadratic mean over the runs, sqrt(mean sigma^2), because E[e^2] = E[sigma^2] for a
      consistent filter whose sigma varies slightly between runs) and their ratio; the
      fraction of runs inside +-3 sigma; the mean error; the free-inertial RMS;
    * the ratio band: for N runs the sample RMS of N zero-mean Gaussian errors has relative
      standard deviation ~ 1/sqrt(2N), so the 95 % band of the ratio is
      [1 - 1.96/sqrt(2N), 1 + 1.96/sqrt(2N)] at each epoch; reported: its time average and the
      fraction of epochs inside the band (neighbouring epochs are strongly correlated, so the
      fraction fluctuates much more than a binomial 95 %);
    * ANEES (mean NEES over the runs) per GPS epoch with the 95 % chi-square band
      [chi2.ppf(0.025, N n) / N, chi2.ppf(0.975, N n) / N], n = 9 (3 for the parts)
      (Bar-Shalom, Li & Kirubarajan 2001, Sec. 5.4.2);
    * NIS per sensor: mean over the runs and the fixes of each grid interval, band
      chi2.ppf(p, m d) / m for m values of dimension d;
    * per-run figures and their distribution (median, 95th percentile, mean, max); per-outage
      horizontal and vertical drift at the outage end (mean, RMS, max) against the filter's
      predicted sigma there;
    * the covariance analysis (:mod:`irsfusion.covariance`) of the same model on the same grid:
      its aided sigma against the filter sigma, and the free-inertial Monte Carlo RMS against
      its free sigma.

Files (:func:`write_campaign`): ``mc_epochs.csv``, ``mc_runs.csv``, ``mc_outages.csv``,
``mc_nis.csv``, ``covariance.csv`` and ``summary.json`` (``"kind": "montecarlo"``).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import time
from pathlib import Path

import numpy as np
import pandas as pd

from .catalog import MEASUREMENTS
from .covariance import ATT_SLICE, NAV_COMPONENTS, covariance_analysis
from .evaluation import model_errors, outage_stats
from .pipeline import filter_config, output_rows, run_compare, scenario_truth
from .summaries import header, json_ready
from .timebase import epoch_index

NIS_SENSORS = tuple(MEASUREMENTS)  # the package's measurements (catalog.MEASUREMENTS); a run's own: RunStats.nis_infos
NIS_DIMS = tuple(m.dim for m in MEASUREMENTS.values())
NEES_PARTS = ("nees", "nees_pos", "nees_vel", "nees_att")
NEES_DOF = (9, 3, 3, 3)
EXECUTORS = ("local", "dask")
SKIP_COVARIANCE_S = 60.0  # covariance vs filter sigma is compared after the first minute


@dataclasses.dataclass(frozen=True, eq=False)
class RunStats:
    """One run reduced to what the statistics need (see the module docstring); m grid rows."""

    seed: int
    t: np.ndarray  # (m,) s
    err_aided: np.ndarray  # (m, 9) computed - true, the filter's own definitions
    sd_aided: np.ndarray  # (m, 9) filter 1-sigma
    err_free: np.ndarray  # (m, 9) free-inertial error, same definitions
    nees: np.ndarray  # (m, 4) NEES (9 states, pos, vel, att) at GPS-epoch rows, NaN elsewhere
    nis_sum: np.ndarray  # (m, len(nis_infos)) sum of NIS per measurement over the grid interval ending at row j
    nis_count: np.ndarray  # (m, len(nis_infos)) number of updates in it
    free_summary: dict
    aided_summary: dict
    outages: tuple  # of dicts: evaluation.outage_stats + the drift before the first fix (reduce_run)
    smoothed: dict | None = None  # the smoother's reduction (smoother.montecarlo.reduce_smoothed), --smooth
    # the measurements of the nis_* columns (registry.measurement_infos in the worker: the
    # package's, then the user's sensors'); () : the package's (catalog.MEASUREMENTS)
    nis_infos: tuple = ()


@dataclasses.dataclass(frozen=True, eq=False)
class Campaign:
    """All runs of a campaign, in run order (run i has seed ``seed + i``)."""

    scenario: object  # Scenario
    runs: int
    seed: int
    error_model: str
    decimate_s: float
    t: np.ndarray  # (m,)
    seeds: np.ndarray  # (N,)
    err_aided: np.ndarray  # (N, m, 9)
    sd_aided: np.ndarray  # (N, m, 9)
    err_free: np.ndarray  # (N, m, 9)
    nees: np.ndarray  # (N, m, 4)
    nis_sum: np.ndarray  # (N, m, len(nis_infos))
    nis_count: np.ndarray  # (N, m, len(nis_infos))
    free_summaries: tuple
    aided_summaries: tuple
    outages: tuple  # per run, a tuple of per-outage dicts
    covariance: pd.DataFrame | None = None
    meta: dict = dataclasses.field(default_factory=dict)  # engine, workers, elapsed_s: not statistics
    smoothed: dict | None = None  # the runs' smoother reductions stacked (smoother.montecarlo.stack), --smooth
    nis_infos: tuple = ()  # the measurements of nis_sum's last axis (RunStats.nis_infos; () : catalog.MEASUREMENTS)


def nis_infos(c) -> tuple:
    """The MeasurementInfo of each column of a RunStats' / Campaign's ``nis_sum`` (the
    registry's measurements when the run was reduced, a user sensor's ``infos`` included)."""
    return c.nis_infos or tuple(MEASUREMENTS.values())


# ---- the task ----------------------------------------------------------------------------------


def _as_scenario(scenario):
    from .scenario import RouteScenario, Scenario, load_scenario

    return scenario if isinstance(scenario, (Scenario, RouteScenario)) else load_scenario(scenario)


def _frame_nav(res):
    """The solution rows in the navigation frame's own state layout (pipeline results carry them
    beside the NED outputs when the frame is not NED)."""
    fn = getattr(res, "frame_nav", None)
    return res.nav if fn is None else fn


def reduce_run(sim, free, aided, decimate_s: float = 1.0) -> RunStats:
    """Reduce one simulation with its free-inertial and aided results to a :class:`RunStats`."""
    tr = sim.truth
    t = tr.t
    lay = aided.setup.layout
    li = lay.ints
    rows = output_rows(len(t), tr.dt, decimate_s)
    m = len(rows)
    ref = tr.nav_state(rows)
    frame = aided.setup.frame  # errors in the filter's own frame and definitions (its sigmas' axes)
    err_a = model_errors(_frame_nav(aided)[rows], ref, aided.setup.model, li, frame)
    err_f = model_errors(_frame_nav(free)[rows], ref, aided.setup.model, li, frame)
    sd = np.column_stack([aided.sd[rows][:, lay.POS], aided.sd[rows][:, lay.VEL], aided.sd[rows][:, lay.ATT]])

    nees = np.full((m, 4), np.nan)
    h = aided.health
    if len(h):
        k = epoch_index(t, h.t_s.to_numpy())
        pos = np.minimum(np.searchsorted(rows, k), m - 1)
        on = rows[pos] == k
        nees[pos[on]] = h[list(NEES_PARTS)].to_numpy()[on]

    from .measurements.registry import measurement_infos

    infos = tuple(measurement_infos().values())  # the package's measurements, then the user sensors'
    nis_sum = np.zeros((m, len(infos)))
    nis_cnt = np.zeros((m, len(infos)))
    inn = aided.innovations
    for s, name in enumerate(i.name for i in infos):
        sel = (inn.sensor == name).to_numpy()
        if not sel.any():
            continue
        k = epoch_index(t, inn.t_s.to_numpy()[sel])
        j = np.minimum(np.searchsorted(rows, k), m - 1)  # interval (rows[j-1], rows[j]]
        np.add.at(nis_sum[:, s], j, inn.nis.to_numpy()[sel])
        np.add.at(nis_cnt[:, s], j, 1.0)

    sc = sim.scenario
    outs = []
    if sc.gps.enabled:
        p, s_ = aided.err["pos"], aided.sd[:, lay.POS]
        for o in outage_stats(aided.t, p, sc.gps.outages):
            # the drift with its filter sigma, at the last sample before the first fix after the
            # outage (the sample at which outage_stats takes its *_err_end_m)
            kd = int(epoch_index(t, o["start_s"] + o["duration_s"])) - 1
            outs.append(dict(o, hor_drift_m=float(math.hypot(p[kd, 0], p[kd, 1])), ver_drift_m=float(abs(p[kd, 2])),
                             sd_hor_drift_m=float(math.hypot(s_[kd, 0], s_[kd, 1])), sd_ver_drift_m=float(s_[kd, 2]),
                             t_drift_s=float(t[kd])))
    for a in (err_a, sd, err_f):  # the attitude components in degrees, as in every output table
        a[:, ATT_SLICE] = np.degrees(a[:, ATT_SLICE])
    return RunStats(int(sim.seed), t[rows], err_a, sd, err_f, nees, nis_sum, nis_cnt, free.summary, aided.summary,
                    tuple(outs), nis_infos=() if infos == tuple(MEASUREMENTS.values()) else infos)


def run_task(scenario, seed: int, error_model: str | None = None, decimate_s: float = 1.0, smooth: bool = False) -> RunStats:
    """One Monte Carlo run: simulate with ``seed``, run free-inertial and aided, reduce.

    A pure function of its arguments (``scenario`` a :class:`~irsfusion.scenario.Scenario` --
    frozen and picklable, so overrides travel with it -- or a scenario file path / bundled
    name). Identical to the run of ``irsfusion compare <scenario> --seed <seed>
    --error-model <error_model>``: the same :func:`irsfusion.pipeline.run_compare`, with the
    truth trajectory generated once per process (:func:`irsfusion.pipeline.scenario_truth`);
    smooth: with the RTS smoother's reduction (:mod:`irsfusion.smoother.montecarlo`)."""
    sc = _as_scenario(scenario)
    res = run_compare(sc, seed=seed, error_model=error_model, truth=scenario_truth(sc), smooth=smooth,
                      components=False)
    stats = reduce_run(res.sim, res.free, res.aided, decimate_s)
    if smooth:
        from .smoother.montecarlo import reduce_smoothed

        rows = output_rows(len(res.sim.truth.t), res.sim.truth.dt, decimate_s)
        stats = dataclasses.replace(stats, smoothed=reduce_smoothed(res, rows))
    return stats


def campaign_from_runs(scenario, seed: int, error_model: str, decimate_s: float, runs, covariance=None,
                       meta=None) -> Campaign:
    """Stack RunStats given in run order (run i has seed ``seed + i``) into a Campaign."""
    runs = list(runs)
    if not runs:
        raise ValueError("a campaign needs at least one run")
    for i, r in enumerate(runs):
        if r.seed != seed + i:
            raise ValueError(f"run {i} has seed {r.seed}, expected {seed + i}")
        if not np.array_equal(r.t, runs[0].t):
            raise ValueError(f"run {i} has a different output grid")
        if nis_infos(r) != nis_infos(runs[0]):
            raise ValueError(f"run {i} has other measurements than run 0 (a user sensor in some runs only)")

    def stack(name):
        return np.stack([getattr(r, name) for r in runs])

    smoothed = None
    if all(r.smoothed is not None for r in runs):
        from .smoother.montecarlo import stack as stack_smoothed

        smoothed = stack_smoothed([r.smoothed for r in runs])
    return Campaign(scenario, len(runs), int(seed), error_model, float(decimate_s), runs[0].t.copy(),
                    np.array([r.seed for r in runs]), stack("err_aided"), stack("sd_aided"), stack("err_free"),
                    stack("nees"), stack("nis_sum"), stack("nis_count"), tuple(r.free_summary for r in runs),
                    tuple(r.aided_summary for r in runs), tuple(r.outages for r in runs), covariance, dict(meta or {}),
                    smoothed, runs[0].nis_infos)


# ---- engines -----------------------------------------------------------------------------------


def worker_start() -> None:
    """A local worker process's start: :func:`retain_heap` and one BLAS thread for the process
    (it is irsfusion's own; :func:`irsfusion.blasthreads.configure_process`)."""
    from .blasthreads import configure_process

    retain_heap()
    configure_process()


def retain_heap() -> bool:
    """Keep freed memory in the process for reuse (glibc ``mallopt``: large blocks from the heap,
    no trimming). A run allocates and frees about 0.4 GB of arrays; by default glibc maps each
    large array afresh and the kernel zero-fills every page again at first touch (measured: about
    20,000 page faults and 0.05-0.35 s of system time per run of the default hour). The worker
    processes of a campaign call it once; the peak resident size grows by a few percent. Returns
    whether it applied (False off glibc)."""
    import ctypes

    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    m_trim_threshold, m_mmap_threshold = -1, -3  # <malloc.h>
    return bool(mallopt(m_mmap_threshold, 1 << 30)) and bool(mallopt(m_trim_threshold, (1 << 31) - 1))


def scoped_task(declarations, func, *args, **kw):
    """``func(*args, **kw)`` inside the sensor registry extended by the user's ``declarations``
    (:func:`irsfusion.measurements.registry.extended`): a worker process has no ``with`` block of
    its caller, so the declarations travel with each task."""
    from .measurements.registry import extended

    with extended(declarations):
        return func(*args, **kw)


def _tasks():
    """(run, covariance) task functions for the workers: with the caller's user sensors
    (registry.extension) wrapped by :func:`scoped_task`; the package's own as before without."""
    from .measurements.registry import extension

    ext = extension()
    if not ext:
        return run_task, covariance_analysis
    _check_picklable(ext)
    return (functools.partial(scoped_task, ext, run_task), functools.partial(scoped_task, ext, covariance_analysis))


def _check_picklable(ext) -> None:
    """Each user declaration pickles (its hooks module-level functions of an importable module),
    else a ConfigError naming the sensor: a worker process imports them by name."""
    import pickle

    from .config import ConfigError

    for s in ext:
        try:
            pickle.dumps(s)
        except (pickle.PicklingError, AttributeError, TypeError) as exc:
            raise ConfigError(f"sensor {s.name!r}: its declaration cannot be sent to Monte Carlo worker processes "
                              f"({exc}); declare its hooks as module-level functions (no lambda or closure) in a "
                              "module the workers can import (or the __main__ script)") from None


def _run_local(ex, sc, seeds, model, decimate_s, covariance, progress, smooth=False):
    from concurrent.futures import as_completed

    task, cov_task = _tasks()
    cov_f = ex.submit(cov_task, sc, model, decimate_s) if covariance else None
    futs = {ex.submit(task, sc, s, model, decimate_s, smooth): i for i, s in enumerate(seeds)}
    results = [None] * len(seeds)
    for done, f in enumerate(as_completed(futs), 1):
        results[futs[f]] = f.result()
        if progress is not None:
            progress(done, len(seeds))
    return results, (cov_f.result() if cov_f is not None else None)


def _run_dask(client, sc, seeds, model, decimate_s, covariance, progress, smooth=False):
    from distributed import as_completed

    task, cov_task = _tasks()
    cov_f = client.submit(cov_task, sc, model, decimate_s, pure=True) if covariance else None
    futs = client.map(task, [sc] * len(seeds), list(seeds), error_model=model, decimate_s=decimate_s, smooth=smooth,
                      pure=True)
    index = {f.key: i for i, f in enumerate(futs)}
    results = [None] * len(seeds)
    for done, f in enumerate(as_completed(futs), 1):
        results[index[f.key]] = f.result()
        if progress is not None:
            progress(done, len(seeds))
    cov = cov_f.result() if cov_f is not None else None
    client.cancel(futs + ([cov_f] if cov_f is not None else []))
    return results, cov, len(client.scheduler_info().get("workers", {}))


def run_campaign(scenario, runs: int, seed: int | None = None, error_model: str | None = None, executor="local",
                 scheduler: str | None = None, workers: int | None = None, progress=None, decimate_s: float = 1.0,
                 covariance: bool = True, smooth: bool = False) -> Campaign:
    """Run ``runs`` seeded runs (seeds seed, seed+1, ...; default the scenario's seed) of
    ``scenario`` (Scenario or path / bundled name) with the ``error_model`` ('psi' / 'phi',
    default the scenario's) and reduce them to a :class:`Campaign`; also runs the
    covariance analysis on the same grid unless ``covariance`` is False.

    executor: "local" (process pool of ``workers``, default ``os.cpu_count()``), "dask"
    (``distributed.Client(scheduler)``, or a loopback LocalCluster of ``workers`` processes when
    ``scheduler`` is None), or an existing concurrent.futures.Executor / distributed.Client.
    progress: optional callable ``progress(done, total)``, called as runs finish. smooth: each run
    also smoothed (:mod:`irsfusion.smoother.montecarlo`: the ``"smoothed"`` summary block)."""
    from concurrent.futures import Executor

    if runs < 1:
        raise ValueError(f"runs must be >= 1, got {runs}")
    sc = _as_scenario(scenario)
    cfg = filter_config(sc, error_model)
    model = cfg.error_model
    seed = sc.seed if seed is None else int(seed)
    seeds = [seed + i for i in range(runs)]
    n_workers = workers or os.cpu_count() or 1
    t0 = time.perf_counter()
    if isinstance(executor, Executor):
        results, cov = _run_local(executor, sc, seeds, model, decimate_s, covariance, progress, smooth)
        engine = type(executor).__name__
        n_workers = getattr(executor, "_max_workers", None)
    elif executor == "local":
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        ctx = multiprocessing.get_context("spawn")
        n_workers = min(n_workers, runs + int(covariance))
        with ProcessPoolExecutor(max_workers=n_workers, mp_context=ctx, initializer=worker_start) as ex:
            results, cov = _run_local(ex, sc, seeds, model, decimate_s, covariance, progress, smooth)
        engine = "local"
    elif executor == "dask" or type(executor).__name__ == "Client":
        import distributed

        if isinstance(executor, distributed.Client):
            results, cov, n_workers = _run_dask(executor, sc, seeds, model, decimate_s, covariance, progress, smooth)
        elif scheduler is not None:
            with distributed.Client(scheduler) as client:
                results, cov, n_workers = _run_dask(client, sc, seeds, model, decimate_s, covariance, progress, smooth)
        else:
            with distributed.LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                                          dashboard_address=None) as cluster, distributed.Client(cluster) as client:
                results, cov, n_workers = _run_dask(client, sc, seeds, model, decimate_s, covariance, progress, smooth)
        engine = "dask"
    else:
        raise ValueError(f"executor must be one of {EXECUTORS} or an Executor / distributed.Client, got {executor!r}")
    meta = {"executor": engine, "workers": n_workers, "elapsed_s": time.perf_counter() - t0}
    return campaign_from_runs(sc, seed, model, decimate_s, results, cov, meta)


# ---- statistics --------------------------------------------------------------------------------


def ratio_band(n_runs: int) -> tuple[float, float]:
    """95 % band of the ratio sample-RMS / sigma of n zero-mean Gaussian errors: the sample
    RMS has relative standard deviation ~ 1/sqrt(2n) (chi distribution, large n)."""
    h = 1.96 / math.sqrt(2.0 * n_runs)
    return 1.0 - h, 1.0 + h


def chi2_band(n_runs, dof) -> tuple:
    """95 % band of the mean of n_runs chi-square(dof) values (n_runs may be an array)."""
    from scipy.stats import chi2

    n = np.asarray(n_runs, float)
    with np.errstate(invalid="ignore", divide="ignore"):
        lo = np.where(n > 0, chi2.ppf(0.025, np.maximum(n, 1) * dof) / np.maximum(n, 1), np.nan)
        hi = np.where(n > 0, chi2.ppf(0.975, np.maximum(n, 1) * dof) / np.maximum(n, 1), np.nan)
    return lo, hi


def _epoch_arrays(c: Campaign) -> dict:
    rms = np.sqrt(np.mean(c.err_aided**2, axis=0))
    sd = np.sqrt(np.mean(c.sd_aided**2, axis=0))
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(sd > 0, rms / sd, np.nan)
    inside = np.mean(np.abs(c.err_aided) <= 3.0 * c.sd_aided, axis=0)
    has = np.isfinite(c.nees[..., 0]).all(axis=0)  # GPS-epoch rows (the same in every run)
    anees = np.full((len(c.t), 4), np.nan)
    anees[has] = np.mean(c.nees[:, has], axis=0)
    cnt = c.nis_count.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        nis = np.where(cnt > 0, c.nis_sum.sum(axis=0) / np.where(cnt > 0, cnt, 1.0), np.nan)
    return {"rms": rms, "sd": sd, "ratio": ratio, "inside3": inside, "mean": np.mean(c.err_aided, axis=0),
            "free_rms": np.sqrt(np.mean(c.err_free**2, axis=0)), "anees": anees, "has_nees": has,
            "nis": nis, "nis_count": cnt}


def _flat_summary(prefix, s):
    out = {}
    for key, short in (("horizontal_error_m", "hor"), ("vertical_error_m", "ver"), ("velocity_error_mps", "vel"),
                       ("attitude_error_deg", "att")):
        unit = key.rsplit("_", 1)[1]
        for stat in ("rms", "max", "final"):
            out[f"{prefix}_{short}_{stat}_{unit}"] = s[key][stat]
    for key in ("drift_nmi_per_h", "cep50_m", "r95_m"):
        out[f"{prefix}_{key}"] = s[key]
    return out


def _runs_frame(c: Campaign) -> pd.DataFrame:
    rows = []
    for i, (fs, as_) in enumerate(zip(c.free_summaries, c.aided_summaries)):
        row = {"run": i, "seed": int(c.seeds[i])}
        row.update(_flat_summary("free", fs))
        row.update(_flat_summary("aided", as_))
        for key in ("nees_mean", "nees_pos_mean", "nees_vel_mean", "nees_att_mean", "frac_within_3sigma",
                    "nis_gps_pos_mean", "nis_gps_vel_mean", "nis_baro_mean"):
            row[f"aided_{key}"] = as_.get(key, np.nan)
        for key in ("gps_rejected", "gps_vel_rejected", "baro_rejected"):
            row[key] = as_.get(key, 0)
        rows.append(row)
    return pd.DataFrame(rows)


def _outages_frame(c: Campaign) -> pd.DataFrame:
    cols = ["run", "seed", "outage", "start_s", "duration_s", "t_drift_s", "hor_drift_m", "ver_drift_m",
            "sd_hor_drift_m", "sd_ver_drift_m", "hor_err_end_m", "ver_err_end_m", "reconverge_s"]
    rows = [dict({"run": i, "seed": int(c.seeds[i]), "outage": j}, **o)
            for i, outs in enumerate(c.outages) for j, o in enumerate(outs)]
    return pd.DataFrame(rows, columns=cols)


def campaign_tables(c: Campaign) -> dict[str, pd.DataFrame]:
    """The campaign's tables: ``mc_epochs`` (per grid epoch: RMS over runs, filter sigma,
    ratio, fraction inside 3 sigma and mean of each aided error component; free-inertial RMS;
    ANEES), ``mc_runs`` (one row per run), ``mc_outages`` (one row per run and outage),
    ``mc_nis`` (per grid interval and sensor: mean NIS, count, 95 % band) and ``covariance``
    (the covariance analysis, when it was run)."""
    e = _epoch_arrays(c)
    ep = {"t_s": c.t}
    for i, name in enumerate(NAV_COMPONENTS):
        ep[f"rms_{name}"] = e["rms"][:, i]
        ep[f"sd_{name}"] = e["sd"][:, i]
        ep[f"ratio_{name}"] = e["ratio"][:, i]
        ep[f"in3sd_{name}"] = e["inside3"][:, i]
        ep[f"mean_{name}"] = e["mean"][:, i]
    for i, name in enumerate(NAV_COMPONENTS):
        ep[f"free_rms_{name}"] = e["free_rms"][:, i]
    for j, name in enumerate(NEES_PARTS):
        ep[f"a{name}"] = e["anees"][:, j]
    nis = {"t_s": c.t}
    for s, info in enumerate(nis_infos(c)):
        name, dim = info.name, info.dim
        if info.optional and not e["nis_count"][:, s].any():
            continue  # a measurement the campaign's filter does not use
        lo, hi = chi2_band(e["nis_count"][:, s], dim)
        nis[f"nis_{name}_mean"] = e["nis"][:, s]
        nis[f"nis_{name}_count"] = e["nis_count"][:, s].astype(int)
        nis[f"nis_{name}_lo"] = lo
        nis[f"nis_{name}_hi"] = hi
    out = {"mc_epochs": pd.DataFrame(ep), "mc_runs": _runs_frame(c), "mc_outages": _outages_frame(c),
           "mc_nis": pd.DataFrame(nis)}
    if c.smoothed is not None:
        from .smoother.montecarlo import epochs_frame

        out["mc_smoothed_epochs"] = epochs_frame(c.t, c.smoothed)
    if c.covariance is not None:
        out["covariance"] = c.covariance
    return out


def _dist(x) -> dict:
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if not x.size:
        return {"median": None, "p95": None, "mean": None, "max": None}
    return {"median": float(np.median(x)), "p95": float(np.percentile(x, 95)), "mean": float(np.mean(x)),
            "max": float(np.max(x))}


def _ratio_stats(ratio, band) -> dict:
    r = ratio[np.isfinite(ratio)]
    if not r.size:
        return {"mean": None, "min": None, "max": None, "frac_epochs_in_band": None}
    return {"mean": float(r.mean()), "min": float(r.min()), "max": float(r.max()),
            "frac_epochs_in_band": float(np.mean((r >= band[0]) & (r <= band[1])))}


def _scenario_arg(sc) -> str:
    """How the command line names the scenario: its bundled name when it is the bundled file."""
    from .resources import bundled_file

    bundled = bundled_file("scenarios", sc.name)
    if sc.path is not None and bundled is not None and Path(sc.path).resolve() == Path(bundled).resolve():
        return sc.name
    return str(sc.path or sc.name)


def campaign_summary(c: Campaign) -> dict:
    """The campaign's statistics as a JSON-ready dict (no engine details: identical for the
    same scenario, seed, runs and model whatever the engine)."""
    from ._version import __version__

    e = _epoch_arrays(c)
    n = c.runs
    band = ratio_band(n)
    sc = c.scenario
    comp = {name: _ratio_stats(e["ratio"][:, i], band) for i, name in enumerate(NAV_COMPONENTS)}
    for i, name in enumerate(NAV_COMPONENTS):
        comp[name]["frac_runs_within_3sd"] = float(np.mean(e["inside3"][:, i]))
    has = e["has_nees"]
    anees = {}
    for j, (name, dof) in enumerate(zip(NEES_PARTS, NEES_DOF)):
        lo, hi = (float(x) for x in chi2_band(n, dof))
        a = e["anees"][has, j]
        anees[name] = {"dof": dof, "mean": float(a.mean()) if a.size else None, "bounds95": [lo, hi],
                       "frac_epochs_in_band": float(np.mean((a >= lo) & (a <= hi))) if a.size else None,
                       "epochs": int(a.size)}
    nis = {}
    for s, info in enumerate(nis_infos(c)):
        name, dim = info.name, info.dim
        cnt = e["nis_count"][:, s]
        total = float(cnt.sum())
        if total == 0:
            continue
        lo_e, hi_e = chi2_band(cnt, dim)
        m = e["nis"][:, s]
        ok = cnt > 0
        lo, hi = (float(x) for x in chi2_band(total, dim))
        nis[name] = {"dim": dim, "mean": float(c.nis_sum[..., s].sum() / total), "bounds95_overall": [lo, hi],
                     "frac_epochs_in_band": float(np.mean((m[ok] >= lo_e[ok]) & (m[ok] <= hi_e[ok]))),
                     "count": int(total)}
        if name not in MEASUREMENTS:  # a user sensor's measurement: its texts for the report (Sensor.infos)
            nis[name].update(title=info.title, phrase=info.phrase, unit=info.unit)
    runs = _runs_frame(c)
    dist = {col: _dist(runs[col]) for col in runs.columns if col.startswith(("free_", "aided_"))}
    outages = []
    for j, o in enumerate(c.outages[0] if c.outages else ()):
        rows = [outs[j] for outs in c.outages]
        entry = {"start_s": o["start_s"], "duration_s": o["duration_s"], "t_drift_s": o["t_drift_s"]}
        for key in ("hor_drift_m", "ver_drift_m", "hor_err_end_m", "ver_err_end_m"):
            x = np.array([r[key] for r in rows])
            entry[key] = {"mean": float(x.mean()), "rms": float(np.sqrt(np.mean(x**2))), "max": float(x.max())}
        for key in ("hor", "ver"):
            sd = math.sqrt(float(np.mean([r[f"sd_{key}_drift_m"] ** 2 for r in rows])))
            entry[f"filter_sd_{key}_drift_m"] = sd  # quadratic mean over the runs
            entry[f"{key}_drift_rms_over_sd"] = entry[f"{key}_drift_m"]["rms"] / sd if sd > 0 else None
        rec = np.array([r["reconverge_s"] for r in rows])
        entry["reconverge_s"] = _dist(rec)
        entry["runs_not_reconverged"] = int(np.sum(~np.isfinite(rec)))
        outages.append(entry)
    out = {
        **header("montecarlo"),
        "scenario": sc.name,
        "scenario_path": str(sc.path) if sc.path is not None else None,
        "version": __version__,
        "runs": n,
        "seed": c.seed,
        "seeds": [int(c.seeds[0]), int(c.seeds[-1])],
        "replay": f"run i is `irsfusion compare {_scenario_arg(sc)} --seed {c.seed}+i --error-model {c.error_model}`",
        "error_model": c.error_model,
        "decimate_s": c.decimate_s,
        "epochs": int(len(c.t)),
        "components": list(NAV_COMPONENTS),
        "rms_over_sd": {
            "note": "per epoch: RMS over runs of the aided error / quadratic mean of the filter sigma; 95 % band "
                    "1 +- 1.96/sqrt(2N) (relative std of a sample RMS of N Gaussian errors); mean = time average",
            "band95": list(band),
            "per_component": comp,
        },
        "anees": anees,
        "nis": nis,
        "runs_distribution": dist,
        "outages": outages,
    }
    if c.covariance is not None:
        out["covariance"] = covariance_comparison(c, e)
    if c.smoothed is not None:
        from .smoother.montecarlo import campaign_block

        out["smoothed"] = campaign_block(c.smoothed, n, ratio_band, chi2_band, c.outages)
    return out


def covariance_comparison(c: Campaign, e=None) -> dict:
    """Covariance analysis against the campaign: (a) its aided sigma over the filter's sigma
    (quadratic mean over the runs), per component, epochs after the first minute; (b) the
    free-inertial Monte Carlo RMS over its free sigma, per component, at the end of the run and
    time-averaged after the first minute, with the N-run band."""
    e = _epoch_arrays(c) if e is None else e
    cov = c.covariance
    if not np.allclose(cov.t_s.to_numpy(), c.t):
        raise ValueError("covariance analysis and campaign are on different grids")
    late = c.t >= SKIP_COVARIANCE_S
    band = ratio_band(c.runs)
    aided, free = {}, {}
    with np.errstate(invalid="ignore", divide="ignore"):
        for i, name in enumerate(NAV_COMPONENTS):
            ca = cov[f"aided_sd_{name}"].to_numpy()
            r = np.where(e["sd"][:, i] > 0, ca / e["sd"][:, i], np.nan)[late]
            aided[name] = {"mean": float(np.nanmean(r)), "min": float(np.nanmin(r)), "max": float(np.nanmax(r))}
            cf = cov[f"free_sd_{name}"].to_numpy()
            rf = np.where(cf > 0, e["free_rms"][:, i] / cf, np.nan)
            st = _ratio_stats(rf[late], band)
            free[name] = {"final": float(rf[-1]), "mean": st["mean"], "frac_epochs_in_band": st["frac_epochs_in_band"]}
    return {"skip_first_s": SKIP_COVARIANCE_S, "aided_cov_sd_over_filter_sd": aided,
            "free_mc_rms_over_cov_sd": free, "band95": list(band)}


def write_campaign(out_dir, campaign: Campaign, fmt: str = "csv") -> list[Path]:
    """Write ``mc_epochs.csv``, ``mc_runs.csv``, ``mc_outages.csv``, ``mc_nis.csv``,
    ``covariance.csv`` (when the covariance analysis was run) and ``summary.json`` into
    ``out_dir`` (atomically, :func:`irsfusion.outputs.write_outputs`). summary.json is
    :func:`campaign_summary` plus an ``engine`` block (executor, workers, elapsed time)."""
    from . import outputs

    summary = campaign_summary(campaign)
    summary["engine"] = dict(campaign.meta)
    return outputs.write_outputs(out_dir, campaign_tables(campaign), json_ready(summary), fmt=fmt)
