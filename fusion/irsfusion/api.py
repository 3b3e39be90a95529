"""The Python API: the jobs of the command line as functions returning pandas tables.

Every function returns a :class:`Result` whose ``tables`` are DataFrames with exactly the
columns (names and units) of the CSV files the matching command writes, and whose ``summary`` is
the content of its ``summary.json``; ``result.write(DIR)`` writes them as the command would (and
refuses what the command refuses: a folder holding the run's inputs, a folder of the user's
files without ``overwrite=True``). The run functions take the command line's options as
keywords (``frame``, ``smooth``, ``gps_outages``, ``error_model``, ``output_rate_hz``,
``seed``, ``imu``); a bad argument raises TypeError / ValueError naming it.
Importing :mod:`irsfusion` stays cheap and changes nothing in the process (no environment
variable): the numerical modules are imported inside the functions, which run with one BLAS
thread (:mod:`irsfusion.blasthreads`).

Progress and the first-compile notice go to the ``logging`` logger ``"irsfusion"``: the compile
notice at WARNING (shown by default, it precedes up to a minute of silence), the phases at INFO
(``logging.basicConfig(level=logging.INFO)`` shows them); ``quiet=True`` silences both, and a
``progress`` callback, when given, receives the phases instead.

    import irsfusion as irs
    sim = irs.simulate_scenario("short", seed=1)
    free = irs.free_inertial(sim)                  # the same sensor realization
    aided = irs.aided(sim, smooth=True)            # + the RTS-smoothed solution
    aided.tables["aided"][["t_s", "err_north_m", "sd_north_m"]]
    aided.table("smoothed", time_index=True)       # indexed by t_s
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import numbers
from pathlib import Path

LOGGER = logging.getLogger("irsfusion")


# ---- argument checks: errors naming the argument -----------------------------------------------


def _int_arg(name: str, value, minimum: int | None = None, allow_none: bool = True):
    """``value`` as an int (numpy integers too; never a bool or a float such as 2.5), or None."""
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name}: expected an integer{' or None' if allow_none else ''}, got {value!r} "
                        f"({type(value).__name__})")
    value = int(value)
    if minimum is not None and value < minimum:
        raise ValueError(f"{name}: must be >= {minimum}, got {value}")
    return value


def _float_arg(name: str, value, minimum: float | None = None, positive: bool = False):
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name}: expected a number, got {value!r} ({type(value).__name__})")
    value = float(value)
    if not value == value or value in (float("inf"), float("-inf")):
        raise ValueError(f"{name}: must be finite, got {value}")
    if positive and not value > 0:
        raise ValueError(f"{name}: must be > 0, got {value}")
    if minimum is not None and value < minimum:
        raise ValueError(f"{name}: must be >= {minimum:g}, got {value}")
    return value


def _choice_arg(name: str, value, choices):
    if value is None:
        return None
    if not isinstance(value, str):
        raise TypeError(f"{name}: expected one of {', '.join(map(repr, choices))} or None, got {value!r} "
                        f"({type(value).__name__})")
    if value not in choices:
        import difflib

        close = difflib.get_close_matches(value, choices, n=1)
        raise ValueError(f"{name}: expected one of {', '.join(map(repr, choices))}, got {value!r}"
                         + (f" (did you mean {close[0]!r}?)" if close else ""))
    return value


def _bool_arg(name: str, value) -> bool:
    if not isinstance(value, bool):
        raise TypeError(f"{name}: expected True or False, got {value!r} ({type(value).__name__})")
    return value


def _callable_arg(name: str, value):
    if value is not None and not callable(value):
        raise TypeError(f"{name}: expected a callable or None, got {value!r} ({type(value).__name__})")
    return value


def _error_model_arg(value):
    from .catalog import ERROR_MODEL_NAMES

    return _choice_arg("error_model", value, ERROR_MODEL_NAMES)


def _frame_arg(value):
    from .catalog import NAV_FRAME_NAMES

    return _choice_arg("frame", value, NAV_FRAME_NAMES)


def _api(func):
    """A public function of the API: one BLAS thread inside the call (blasthreads.limited); a
    function with the keyword ``sensors`` runs inside the sensor registry extended by the user's
    declarations it is given (:func:`irsfusion.measurements.registry.extended`: for this call
    only, loading the scenario included)."""
    import inspect

    scoped = "sensors" in inspect.signature(func).parameters

    @functools.wraps(func)
    def call(*args, **kw):
        from .blasthreads import limited

        with limited(), _sensors_scope(kw.get("sensors") if scoped else None):
            return func(*args, **kw)

    return call


def _sensors_scope(sensors):
    """The registry extended by ``sensors`` (user Sensor declarations) for a call, or nothing."""
    if sensors is None:
        return _nothing()
    from .measurements.registry import extended

    return extended(sensors)


# ---- progress through logging ------------------------------------------------------------------


def _say(progress, quiet: bool):
    """The phase callback of a run: the user's ``progress``, else the logger at INFO (nothing
    with ``quiet``). Calls with more than a message (the recorded run's chunk positions) go to
    the user's callback only."""
    progress = _callable_arg("progress", progress)
    quiet = _bool_arg("quiet", quiet)
    if progress is not None:
        return progress
    if quiet:
        return lambda *a: None

    def say(*a):
        if len(a) == 1 and isinstance(a[0], str):
            LOGGER.info(a[0])

    return say


def _compile_notice(quiet: bool, modules=None) -> None:
    """The command line's first-compile notice (progress.compile_notice) as a WARNING of the
    ``irsfusion`` logger when the kernels the call runs are not cached yet."""
    if quiet:
        return
    from .progress import COMPILE_NOTICE, PROBE_AIDED, compile_estimate, kernels_cached

    if not kernels_cached(modules or PROBE_AIDED):
        from .coldsplit import prestart_split

        prestart_split(modules or PROBE_AIDED)
        from .jitcache import cache_dir

        LOGGER.warning(f"{COMPILE_NOTICE}{compile_estimate()} (cached in {cache_dir()})")
        from . import progress as _progress

        # INFO lines every HEARTBEAT_S (5 s) while numba compiles (issue 26: at least every 10 s)
        _progress.CompileHeartbeat(LOGGER.info, interval_s=_progress.HEARTBEAT_S).start()


# ---- the result --------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True, repr=False)
class Result:
    """Tables (name -> DataFrame, the output file names without suffix) and the summary of a
    job; ``raw`` is the internal result object (arrays in SI units) for those who need it.
    ``result["aided"]`` and ``result.aided`` give the table of that name,
    ``result.table("aided", time_index=True)`` the same indexed by its ``t_s`` column.
    ``inputs`` ({label: path}) are the run's input files, which :meth:`write` never writes over."""

    kind: str
    tables: dict
    summary: dict | None = None
    raw: object = None
    inputs: dict = dataclasses.field(default_factory=dict)

    def __getitem__(self, name):
        return self.tables[name]

    def __getattr__(self, name):
        tables = self.__dict__.get("tables", {})
        if name in tables:
            return tables[name]
        raise AttributeError(f"{type(self).__name__} of kind {self.kind!r} has no table or attribute {name!r} "
                             f"(tables: {', '.join(tables)})")

    def __repr__(self) -> str:
        s = self.summary or {}
        head = ", ".join(f"{k}={s[k]!r}" for k in ("scenario", "name", "seed", "error_model") if s.get(k) is not None)
        lines = [f"Result(kind={self.kind!r}" + (f", {head}" if head else "") + ")"]
        lines.append("  tables: " + ", ".join(f"{k} ({len(v)} x {len(v.columns)})" if hasattr(v, "columns") else k
                                            for k, v in self.tables.items()))
        if s:
            keys = list(s)
            lines.append("  summary: " + ", ".join(keys[:12]) + (f", ... ({len(keys)} keys)" if len(keys) > 12 else ""))
        return "\n".join(lines)

    def table(self, name: str, time_index: bool = False):
        """Table ``name``; with ``time_index`` indexed by its time column ``t_s`` (kept as the
        index, seconds; a table without one raises KeyError naming it)."""
        if name not in self.tables:
            raise KeyError(f"{name!r}: no such table (tables: {', '.join(self.tables)})")
        df = self.tables[name]
        if not time_index:
            return df
        if "t_s" not in df.columns:
            raise KeyError(f"{name!r}: the table has no t_s column to index by")
        return df.set_index("t_s")

    def write(self, out_dir, fmt: str = "csv", overwrite: bool = False) -> list[Path]:
        """Write the tables (``fmt`` "csv" or "parquet") and summary.json into ``out_dir``, as the
        command line's ``--out`` does: never into a folder holding one of the run's inputs (a
        log, the run file, the scenario, a spec; :func:`irsfusion.checks.refuse_outputs_over_inputs`),
        the whole set at once (:class:`irsfusion.outdir.Transaction`), and a folder holding files
        irsfusion did not write only with ``overwrite=True``. Returns the files written."""
        from .checks import refuse_outputs_over_inputs
        from .outdir import Transaction
        from .outputs import write_outputs

        fmt = _choice_arg("fmt", fmt, ("csv", "parquet"))
        overwrite = _bool_arg("overwrite", overwrite)
        if not isinstance(out_dir, (str, Path)):
            raise TypeError(f"out_dir: expected a folder path, got {out_dir!r} ({type(out_dir).__name__})")
        refuse_outputs_over_inputs(self.inputs, out_dir, option="out_dir")
        with Transaction(out_dir, option="out_dir", overwrite=overwrite, command=self.kind):
            return write_outputs(out_dir, self.tables, self.summary, fmt=fmt)


def _files(inputs: dict) -> dict:
    """The inputs that are files (a DataFrame's label or a mapping's is not)."""
    return {k: Path(v) for k, v in inputs.items() if v is not None and Path(v).is_file()}


def _scenario_inputs(sc, imu=None) -> dict:
    from .checks import scenario_inputs

    return _files(scenario_inputs(sc, imu if isinstance(imu, (str, Path)) else None))


# ---- scenarios ---------------------------------------------------------------------------------


def load_scenario(source=None, *, sensors=None):
    """A validated scenario from a TOML file path, a bundled name (``"short"``; see
    :func:`presets`), a dict with the TOML file's content, or None for the bundled default
    (``algiers``). A scenario object is returned as is. Bad input raises
    :class:`irsfusion.config.ConfigError` naming the file (or ``<mapping>``) and the key; a
    ``source`` of another type a TypeError naming it. ``sensors``: user sensor declarations
    (:class:`irsfusion.Sensor`) whose ``[<name>]`` / ``[filter.<name>]`` tables the scenario
    may then hold (docs/extending.md); pass the same ``sensors`` to the run functions."""
    if sensors is not None:
        with _sensors_scope(sensors):
            return load_scenario(source)
    from .scenario import Scenario, load_scenario as _load, scenario_from_mapping

    if isinstance(source, Scenario) or type(source).__name__ == "RouteScenario":
        return source
    if isinstance(source, dict):
        return scenario_from_mapping(source)
    if source is not None and not isinstance(source, (str, Path)):
        raise TypeError(f"source: expected a scenario file path, a bundled name, a dict or a scenario, got "
                        f"{source!r} ({type(source).__name__})")
    return _load(source)


def presets() -> dict:
    """The bundled names: ``{"scenarios": [...], "models": [...]}`` (the sensor specs)."""
    from .resources import bundled_names

    return {k: bundled_names(k) for k in ("scenarios", "models")}


def _spec(imu):
    if imu is None:
        return None
    from .sensors.imu import ImuSpec, load_imu_spec

    if isinstance(imu, (str, Path)):
        return load_imu_spec(imu, None, "imu")
    if isinstance(imu, ImuSpec):
        return imu
    raise TypeError(f"imu: expected a bundled spec name, a spec file or an ImuSpec, got {imu!r} ({type(imu).__name__})")


def _outage_windows(gps_outages, duration_s: float) -> tuple:
    """``gps_outages`` (the ``--gps-outages`` text, ``"300:60,60@180+400"``, or (start_s,
    duration_s) pairs; seconds after the start) as the scenario's ``[gps] outages``."""
    from .recorded.outages import outage_windows, parse_gps_outages

    if not isinstance(gps_outages, (str, list, tuple)):
        raise TypeError(f"gps_outages: expected a text such as '300:60,60@180+400' or (start_s, duration_s) pairs, "
                        f"got {gps_outages!r} ({type(gps_outages).__name__})")
    try:
        return tuple((float(s), float(d)) for s, d in outage_windows(parse_gps_outages(gps_outages), 0.0, duration_s))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"gps_outages: {exc}") from None


def _scenario_with(sc, frame=None, gps_outages=None):
    """The scenario with ``frame`` overriding its ``[nav] frame`` and ``gps_outages`` replacing
    its ``[gps] outages`` (validated as the file's would be)."""
    frame = _frame_arg(frame)
    if frame is not None:
        from .greatcircle import NavConfig

        sc = sc.replace(nav=NavConfig(frame))
    if gps_outages is not None:
        from .config import ConfigError
        from .scenario import _check_sensors

        if not sc.gps.enabled:
            raise ValueError(f"gps_outages: the scenario {sc.name!r} has no GPS ([gps] enabled = false)")
        sc = sc.replace(gps=dataclasses.replace(sc.gps, outages=_outage_windows(gps_outages, sc.duration_s)))
        try:
            sc.gps.validate()
            _check_sensors(sc)
        except (ValueError, ConfigError) as exc:
            raise ValueError(f"gps_outages: {exc}") from None
    return sc


@_api
def simulate_scenario(scenario=None, seed: int | None = None, imu=None, *, gps_outages=None,
                      quiet: bool = False, sensors=None) -> Result:
    """Simulate truth, IMU (with errors and ideal), GPS and baro of a scenario (anything
    :func:`load_scenario` takes); ``seed`` overrides the scenario's, ``imu`` (a bundled name or
    spec file) its IMU spec, ``gps_outages`` its GPS outages (``"300:60,60@180+400"`` or
    (start_s, duration_s) pairs; the other fixes are the same draws). Tables: ``truth``, ``imu``,
    ``imu_ideal``, ``gps``, ``baro`` (as ``irsfusion simulate``); ``raw`` is the simulation
    that :func:`free_inertial` and :func:`aided` accept to run on the same sensor realization."""
    from .progress import PROBE_SIMULATE
    from .simulate import simulate as _simulate
    from .specs import resolve_imu_spec

    seed = _int_arg("seed", seed, 0)
    sc = _scenario_with(load_scenario(scenario), gps_outages=gps_outages)
    spec = _spec(imu) or resolve_imu_spec(sc)
    _compile_notice(quiet, PROBE_SIMULATE)
    _say(None, quiet)(f"simulating {sc.name}: {sc.duration_s:.0f} s at {sc.imu.rate_hz:g} Hz, IMU {spec.name}")
    sim = _simulate(sc, seed=seed, imu_spec=spec)
    return _sim_result(sim, _scenario_inputs(sc, imu))


def _sim_result(sim, inputs) -> Result:
    from . import outputs

    tr = sim.truth
    tables = {"truth": outputs.truth_frame(tr), "imu": outputs.imu_frame(tr.t[1:], sim.imu.dtheta, sim.imu.dv),
              "imu_ideal": outputs.imu_frame(tr.t[1:], tr.dtheta, tr.dv)}
    from .measurements.registry import compiled_frames, sensor_frames

    tables.update(compiled_frames(sim))  # the registry's GPS and baro
    if sim.gnss is not None:  # [gnss]: the raw observations (sensors.gnss_raw)
        tables["gnss_obs"] = sim.gnss

    tables.update(sensor_frames(sim))  # the sensor registry's tables
    summary = {"scenario": sim.scenario.name, "seed": sim.seed, "imu_spec": sim.imu_spec.name,
               "duration_s": float(tr.t[-1] - tr.t[0]), "imu_rate_hz": sim.scenario.imu.rate_hz,
               "outages": [list(o) for o in sim.scenario.gps.outages] if sim.scenario.gps.enabled else []}
    return Result("simulate", tables, summary, sim, inputs)


def _sim_of(source, seed, imu, frame=None, gps_outages=None):
    """(simulation, inputs) of a :func:`simulate_scenario` result or of a fresh simulation of a
    scenario, with ``frame`` and ``gps_outages`` applied (a given simulation is drawn again with
    its own seed, specs and truth: the same sensor realization without the fixes of the new
    outages)."""
    seed = _int_arg("seed", seed, 0)
    if isinstance(source, Result):
        if source.kind != "simulate":
            raise TypeError(f"source: a Result of {source.kind!r} is not a simulation (give simulate_scenario's result "
                            "or a scenario)")
        if seed is not None or imu is not None:
            raise ValueError("seed and imu apply when simulating; this simulation is given")
        sim = source.raw
        sc = _scenario_with(sim.scenario, frame, gps_outages)
        if gps_outages is not None:
            from .simulate import simulate as _simulate

            sim = _simulate(sc, seed=sim.seed, truth=sim.truth, specs=sim.specs)
        elif sc is not sim.scenario:
            sim = dataclasses.replace(sim, scenario=sc)
        return sim, source.inputs
    from .simulate import simulate as _simulate
    from .specs import resolve_imu_spec

    sc = _scenario_with(load_scenario(source), frame, gps_outages)
    spec = _spec(imu) or resolve_imu_spec(sc)
    return _simulate(sc, seed=seed, imu_spec=spec), _scenario_inputs(sc, imu)


def _step(sim, output_rate_hz):
    from .outputs import decimation_step

    return decimation_step(sim.scenario.imu.rate_hz, _float_arg("output_rate_hz", output_rate_hz, 0.0))


@_api
def free_inertial(source=None, seed: int | None = None, imu=None, output_rate_hz: float = 10.0, *,
                  frame: str | None = None, quiet: bool = False, sensors=None) -> Result:
    """Free-inertial mechanization of a simulation (a :func:`simulate_scenario` result) or of a fresh
    simulation of a scenario, in the navigation frame ``frame`` ("ned" or "wander"; default the
    scenario's). Table ``free`` (solution and errors, rows at ``output_rate_hz``; 0: every IMU
    sample) and the summary (figures from every IMU sample). No aiding at all: the vertical
    channel is unaided too: it diverges (gravity falls with height, so an altitude error feeds
    itself back through the computed gravity)."""
    from .pipeline import free_frame, free_summary, run_free_inertial
    from .progress import PROBE_FREE
    from .summaries import json_ready

    _compile_notice(quiet, PROBE_FREE)
    sim, inputs = _sim_of(source, seed, imu, frame)
    _say(None, quiet)("free-inertial mechanization")
    res = run_free_inertial(sim)
    step = _step(sim, output_rate_hz)
    summary = json_ready(free_summary(sim, res, sim.scenario.imu.rate_hz / step))  # as summary.json of 'free'
    return Result("free", {"free": free_frame(res, slice(None, None, step))}, summary, res, inputs)


@_api
def aided(source=None, seed: int | None = None, imu=None, error_model: str | None = None,
          output_rate_hz: float = 10.0, *, frame: str | None = None, smooth: bool = False, gps_outages=None,
          quiet: bool = False, progress=None, measurements=None, sensors=None) -> Result:
    """The GPS/baro-aided error-state filter on a simulation (or a fresh one of a scenario).
    Tables ``aided`` (solution, errors, filter 1-sigma, sensor-error estimates against their
    simulated truth), ``innovations``, ``filter_health``; with ``smooth`` also ``smoothed`` and
    ``smoothed_health`` (the Rauch-Tung-Striebel smoothed solution, as ``compare --smooth``).
    The summary is the ``aided`` block of ``irsfusion compare``'s summary.json (+ ``smoothed``).
    ``error_model`` "psi" or "phi" and ``frame`` "ned" or "wander" override the scenario's;
    ``gps_outages`` replaces its GPS outages (``"300:60,60@180+400"`` or (start_s,
    duration_s) pairs). ``progress(message)``, when given, receives the phases (else the
    ``irsfusion`` logger at INFO; nothing with ``quiet``). ``measurements``: measurements
    written in your own script (subclasses of :class:`irsfusion.UserMeasurement`, each holding
    its table on the simulation's time base), applied with the package's; their innovations
    are the ``innov_<name>_<i>`` columns and their mean NIS ``nis_<name>_mean`` of the summary
    (:mod:`irsfusion.measurements.user`; the NED frame). ``sensors``: whole sensor declarations written in your own script
    (:class:`irsfusion.Sensor`: scenario and filter sections, simulator, table columns, measurement
    model, own state blocks) added to the sensor registry for this call only (docs/extending.md)."""
    from .measurements.user import check_measurements
    from .outputs import innovation_frame
    from .pipeline import aided_from_sim, aided_table, filter_config, nav_frame, smoothed_table

    error_model = _error_model_arg(error_model)
    smooth = _bool_arg("smooth", smooth)
    user = check_measurements(measurements)
    say = _say(progress, quiet)
    sim, inputs = _sim_of(source, seed, imu, frame, gps_outages)
    sc = sim.scenario
    cfg = filter_config(sc, error_model)
    step = _step(sim, output_rate_hz)
    _compile_notice(quiet)
    say(f"aided ({cfg.error_model}-angle error-state filter)" + (" and RTS smoother" if smooth else ""))
    # the filter believes the specs the simulation carries (sim.specs)
    res = aided_from_sim(sim, cfg, smooth=smooth, measurements=user)
    rows = slice(None, None, step)
    tables = {"aided": aided_table(res, sim, rows), "innovations": innovation_frame(res.innovations),
              "filter_health": res.health}
    summary = {"scenario": sc.name, "seed": sim.seed, "error_model": cfg.error_model, "nav_frame": nav_frame(sc),
               "aided": res.summary, "output_rate_hz": sc.imu.rate_hz / step}
    if res.smoothed is not None:
        tables["smoothed"] = smoothed_table(res, sim, rows)
        tables["smoothed_health"] = res.smoothed.health
        summary["smoothed"] = res.smoothed.summary
    from .summaries import json_ready

    return Result("aided", tables, json_ready(summary), res, inputs)


@_api
def compare(scenario=None, seed: int | None = None, imu=None, error_model: str | None = None,
            output_rate_hz: float = 10.0, progress=None, *, frame: str | None = None, smooth: bool = False,
            gps_outages=None, quiet: bool = False, measurements=None, sensors=None) -> Result:
    """``irsfusion compare``: simulate once, run free-inertial and aided on that realization.
    Tables ``truth``, ``free``, ``aided``, ``innovations``, ``filter_health``, ``gps``,
    ``baro`` (+ ``smoothed``, ``smoothed_health`` with ``smooth``); the summary is summary.json.
    ``frame``, ``error_model``, ``gps_outages``, ``measurements`` (user measurements, their
    tables on the scenario's time base: the truth does not depend on the seed), ``sensors`` (user
    sensor declarations, for this call only; their tables are written as ``<name>``) as :func:`aided`.
    ``progress(message)`` is called at each phase (else the ``irsfusion`` logger at INFO;
    nothing with ``quiet``)."""
    from .measurements.user import check_measurements
    from .outputs import LazyTable
    from .pipeline import compare_frames, run_compare
    from .summaries import json_ready

    seed = _int_arg("seed", seed, 0)
    error_model = _error_model_arg(error_model)
    smooth = _bool_arg("smooth", smooth)
    rate = _float_arg("output_rate_hz", output_rate_hz, 0.0)
    user = check_measurements(measurements)
    say = _say(progress, quiet)
    sc = _scenario_with(load_scenario(scenario), frame, gps_outages)
    spec = _spec(imu)
    _compile_notice(quiet)
    res = run_compare(sc, seed=seed, imu_spec=spec, error_model=error_model, progress=say, output_rate_hz=rate,
                      smooth=smooth, measurements=user)
    frames = {k: (v.build(v.rows) if isinstance(v, LazyTable) else v) for k, v in compare_frames(res).items()}
    return Result("compare", frames, json_ready(res.summary), res, _scenario_inputs(sc, imu))


@_api
def monte_carlo(scenario=None, runs: int = 100, seed: int | None = None, error_model: str | None = None,
                workers: int | None = None, decimate_s: float = 1.0, scheduler: str | None = None,
                progress=None, *, imu=None, frame: str | None = None, smooth: bool = False,
                quiet: bool = False, sensors=None) -> Result:
    """``irsfusion montecarlo``: ``runs`` seeded runs (run i has seed S + i) of free-inertial
    and aided, on local processes (``workers``, default all cores) or a dask cluster
    (``scheduler`` address). Tables ``mc_epochs``, ``mc_runs``, ``mc_outages``, ``mc_nis``,
    ``covariance`` (NED frame); ``smooth`` smooths each run too. ``progress(done, total)`` is
    called as runs finish (else the ``irsfusion`` logger at INFO; nothing with ``quiet``).
    ``sensors``: user sensor declarations as :func:`aided`, sent to the worker processes with
    each task (by pickle: their hooks must be module-level functions of an importable module or
    of the ``__main__`` script; a lambda is refused with a ConfigError naming the sensor)."""
    from .montecarlo import campaign_summary, campaign_tables, run_campaign
    from .pipeline import filter_config, refuse_ned_route

    runs = _int_arg("runs", runs, 1, allow_none=False)
    seed = _int_arg("seed", seed, 0)
    workers = _int_arg("workers", workers, 1)
    decimate_s = _float_arg("decimate_s", decimate_s, positive=True)
    error_model = _error_model_arg(error_model)
    smooth = _bool_arg("smooth", smooth)
    progress = _callable_arg("progress", progress)
    if scheduler is not None and not isinstance(scheduler, str):
        raise TypeError(f"scheduler: expected an address such as 'tcp://host:8786', got {scheduler!r}")
    sc = _scenario_with(load_scenario(scenario), frame)
    inputs = _scenario_inputs(sc, imu)
    if imu is not None:
        if not isinstance(imu, (str, Path)):
            raise TypeError(f"imu: a Monte Carlo campaign takes a bundled spec name or a spec file, got {type(imu).__name__}")
        from .config import resolve_named_file

        _spec(imu)  # validated
        sc = sc.replace(imu=dataclasses.replace(sc.imu, spec=str(resolve_named_file(imu, "models", None, "imu").resolve())))
    filter_config(sc, error_model)
    refuse_ned_route(sc)
    _compile_notice(quiet)
    _say(None, quiet)(f"{runs} runs of {sc.name}" + (f" on {scheduler}" if scheduler else ""))
    if progress is None and not quiet:  # the runs as they finish, to the logger at INFO
        def progress(done, total=None):
            LOGGER.info(f"Monte Carlo: {done}/{total if total is not None else runs} runs done")
    camp = run_campaign(sc, runs, seed=seed, error_model=error_model, executor="dask" if scheduler else "local",
                        scheduler=scheduler, workers=workers, decimate_s=decimate_s, progress=progress, smooth=smooth)
    summary = campaign_summary(camp)
    summary["engine"] = dict(camp.meta)
    return Result("montecarlo", campaign_tables(camp), summary, camp, inputs)


# ---- recorded logs -----------------------------------------------------------------------------


_LOGS = ("imu", "gps", "baro", "truth")


def _named_args(named: dict):
    """((imu_spec, gps_spec, baro_spec), {registry log name: log}) of run_logs' keywords; another
    keyword is a TypeError naming it and the known ones."""
    from .measurements.registry import log_sensors

    logs = [n for n in log_sensors() if n != "odometer"] + ["odometer"]
    known = ("imu_spec", "gps_spec", "baro_spec", *logs)
    bad = sorted(set(named) - set(known))
    if bad:
        raise TypeError(f"run_logs() got an unexpected keyword argument {bad[0]!r} (known: {', '.join(known)})")
    return (tuple(named.get(k) for k in known[:3]), {k: named[k] for k in logs if named.get(k) is not None})


def _runfile_of(runfile, given: dict, imu_spec, gps_spec, baro_spec):
    """The RunFile of ``run_logs``: a TOML path, a dict of its content or None (the specs as
    keywords), with the logs of ``given`` (DataFrames in memory, or file paths) in place of the
    run file's."""
    from .config import load_toml
    from .recorded.runfile import runfile_from_mapping

    path = None
    if runfile is None:
        if imu_spec is None:
            raise TypeError("imu_spec: needed without a run file (a bundled spec name such as 'navigation' or a spec "
                            "file), or give runfile=PATH or a dict of the run file's content")
        data = {}
    elif isinstance(runfile, dict):
        data = runfile
    elif isinstance(runfile, (str, Path)):
        path = Path(runfile)
        data = load_toml(path)
    else:
        raise TypeError(f"runfile: expected a run file path, a dict of its content or None, got {runfile!r} "
                        f"({type(runfile).__name__})")
    data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in data.items()}
    for key, name in (("imu", imu_spec), ("gps", gps_spec), ("baro", baro_spec)):
        if name is not None:
            if not isinstance(name, (str, Path)):
                raise TypeError(f"{key}_spec: expected a bundled spec name or a spec file, got {name!r}")
            data.setdefault(key, {})
            if not isinstance(data[key], dict):
                raise TypeError(f"runfile[{key!r}]: expected a table (dict)")
            data[key]["spec"] = str(name)
    if "baro" in given and given["baro"] is not None and "baro" not in data:
        data["baro"] = {}
    frames, files = {}, {}
    for key, v in given.items():
        if v is None:
            continue
        if hasattr(v, "columns"):
            frames[key] = v
        elif isinstance(v, (str, Path)):
            files[key] = str(Path(v).resolve())
        else:
            raise TypeError(f"{key}: expected a pandas DataFrame or a file path, got {v!r} ({type(v).__name__})")
    if frames or files:
        lg = dict(data.get("logs", {})) if isinstance(data.get("logs", {}), dict) else data["logs"]
        if isinstance(lg, dict):
            for key in list(frames) + list(files):
                lg.pop(key, None)
                if key == "gps":
                    lg.pop("gnss", None)
            if lg.get("format", "csv") != "csv" and {"imu", "gps"} & (set(frames) | set(files)):
                lg["format"] = "csv"  # the logs given are in our CSV schema
            lg.update(files)
            data["logs"] = lg
    return runfile_from_mapping(data, path, frames)


@_api
def run_logs(runfile=None, imu=None, gps=None, baro=None, truth=None, error_model: str | None = None,
             gps_outages=None, output_rate_hz: float = 10.0, aided: bool = True, chunk_rows: int | None = None,
             progress=None, *, smooth: bool = False, quiet: bool = False, measurements=None, sensors=None,
             **named) -> Result:
    """``irsfusion run``: recorded logs through alignment, free-inertial and aided.

    ``runfile`` is a run file (TOML path; ``irsfusion examples DIR`` writes one), a dict with
    its content, or None. ``imu``, ``gps``, ``baro``, ``truth``, when given, replace the run
    file's logs: each a file path or a pandas DataFrame in the CSV schema of the README (IMU
    increments or rates, GPS ``t_s, lat_deg, lon_deg, alt_m`` ..., baro ``t_s, alt_m``, truth
    in the truth schema), checked in memory exactly as files are (an error names ``<imu
    DataFrame>`` etc., the line as if read from a CSV file with a header, and the column).
    Without a run file, ``imu_spec`` (and ``gps_spec``, default ``gps_sps``; ``baro_spec``,
    default ``baro_adc``) name the sensor specs and the rest takes the run file's defaults
    (alignment "auto", the psi model)::

        irs.run_logs(imu=imu_df, gps=gps_df, baro=baro_df, imu_spec="navigation")

    Options as ``irsfusion run``: ``error_model``, ``gps_outages`` (``"300:60,60@180+400"``
    or (start_s, duration_s) pairs after the navigation start), ``output_rate_hz``, ``aided``
    (False: free-inertial only), ``chunk_rows`` (stream a CSV IMU file), ``smooth`` (the
    RTS-smoothed solution, the forward pass spilled to a temporary folder). Tables ``free``,
    ``aided``, ``innovations``, ``filter_health``, ``truth`` (when there is one), ``smoothed``.
    ``progress``, when given, is called as ``progress(message)`` at each phase and as
    ``progress(t_s, (t_first_s, t_last_s))`` after each IMU chunk of ``chunk_rows`` rows (else
    the phases go to the ``irsfusion`` logger at INFO; nothing with ``quiet``).
    ``measurements``: user measurements (:class:`irsfusion.UserMeasurement` subclasses, their
    tables on the logs' time base) applied by the aided filter, as in :func:`aided`. Keywords
    ``imu_spec``, ``gps_spec``, ``baro_spec``, and the logs of the sensor registry's sensors by
    name (``mag=...``: a file path or a DataFrame, as ``imu``; :mod:`irsfusion.measurements.registry`).
    ``sensors``: user sensor declarations as :func:`aided`; their logs by name too (``altb=df``,
    read by the declaration's ``load``; the run file's ``[filter.<name>]`` switches them on)."""
    import tempfile

    from .measurements.user import check_measurements

    from .checks import runfile_inputs
    from .progress import PROBE_AIDED, PROBE_FREE
    from .recorded import run_logs as _run_logs

    error_model = _error_model_arg(error_model)
    aided = _bool_arg("aided", aided)
    smooth = _bool_arg("smooth", smooth)
    chunk_rows = _int_arg("chunk_rows", chunk_rows, 1)
    rate = _float_arg("output_rate_hz", output_rate_hz, 0.0)
    user = check_measurements(measurements)
    if gps_outages is not None and not isinstance(gps_outages, (str, list, tuple)):
        raise TypeError(f"gps_outages: expected a text such as '300:60,60@180+400' or (start_s, duration_s) pairs, "
                        f"got {gps_outages!r} ({type(gps_outages).__name__})")
    say = _say(progress, quiet)
    specs, more_logs = _named_args(named)
    rf = _runfile_of(runfile, {"imu": imu, "gps": gps, "baro": baro, "truth": truth, **more_logs}, *specs)
    inputs = _files(runfile_inputs(rf))  # the logs given as DataFrames are no files: only the others
    _compile_notice(quiet, PROBE_AIDED if aided else PROBE_FREE)
    with tempfile.TemporaryDirectory(prefix="irsfusion_smooth_") if smooth else _nothing() as tmp:
        res = _run_logs(rf, error_model=error_model, gps_outages=gps_outages, chunksize=chunk_rows, aided=aided,
                        output_rate_hz=rate, progress=say, smooth_dir=Path(tmp) if smooth else None,
                        measurements=user)
    return Result("run", dict(res.frames), res.summary, res, inputs)


@dataclasses.dataclass(frozen=True)
class TuneResult(Result):
    """The :class:`Result` of :func:`tune`: the tables, a summary, and the tuned specs
    (``imu_spec``, ``gps_spec``: frozen :class:`~irsfusion.sensors.imu.ImuSpec` /
    :class:`~irsfusion.sensors.gps.GpsSpec`); ``write(DIR)`` writes the spec TOMLs and the tables."""

    @property
    def imu_spec(self):
        return self.raw.imu_spec

    @property
    def gps_spec(self):
        return self.raw.gps_spec

    @property
    def zupt(self):
        """The tuned [filter.zupt] (ZuptConfig; None when ZUPT is off in the run file)."""
        return self.raw.zupt

    def write(self, out_dir, fmt: str = "csv") -> list[Path]:
        """imu_tuned.toml, gps_tuned.toml, filter_tuned.toml and the tables as CSV (``fmt`` must be "csv")."""
        from .config import ConfigError
        from .tuning import write_specs

        if fmt != "csv":
            raise ConfigError(f"tune writes CSV tables only, got fmt={fmt!r}")
        return write_specs(self.raw, out_dir)


@_api
def tune(runfile, iterations: int = 6, seed: int = 0, progress=None, decorrelate: bool = False,
         bias_gm_states: bool | None = None, zupt_mehra: bool = False, em: bool = False,
         em_iterations: int = 40) -> TuneResult:
    """``irsfusion tune``: the IMU noise identified from the log's still periods (overlapping Allan
    deviation, IEEE Std 952-1997: ARW / VRW, bias instability, rate random walk where the data
    support them) and the GPS noise from the innovations (structure function of the receiver error,
    then NIS / covariance matching); the filter run with the run file's specs and with the tuned
    ones. Tables ``table`` (before / after: NEES, NIS per sensor with the band of its mean,
    horizontal / vertical / heading RMS), ``imu_terms``, ``gps_terms``, ``gps_iterations``,
    ``allan``, ``zupt_terms`` (the [filter.zupt] ZUPT / ZARU sigmas, matched in the same runs);
    ``result.imu_spec`` / ``result.gps_spec`` the tuned specs; ``result.write(DIR)`` writes
    imu_tuned.toml, gps_tuned.toml, filter_tuned.toml and the tables (:mod:`irsfusion.tuning`). ``decorrelate``:
    the GPS white variances inflated for the innovations' time correlation (NIS then below its band);
    ``bias_gm_states``: the tuned runs with the tuned Gauss-Markov bias drift as states ([filter]
    bias_gm_states; None: the run file's); ``zupt_mehra``: the ZUPT sigma from Mehra's R_hat
    (``irsfusion.tuning._zupt_mehra``; default off); ``em``: the process noise and the GPS white sigmas
    by EM with the RTS smoother (:mod:`irsfusion.emtune`; tables ``em_terms``, ``em_iterations``)."""
    from .tuning import tune as _tune

    res = _tune(runfile, iterations=iterations, seed=seed, progress=progress, decorrelate=decorrelate,
                bias_gm_states=bias_gm_states, zupt_mehra=zupt_mehra, em=em, em_iterations=em_iterations)
    summary = {"kind": "tune", "runfile": res.before["runfile"], "still_periods_s": [list(p) for p in res.still_periods],
               "imu_spec": dataclasses.asdict(res.imu_spec), "gps_spec": dataclasses.asdict(res.gps_spec),
               "zupt": dataclasses.asdict(res.zupt) if res.zupt is not None else None,
               "before": res.before.get("aided"), "after": res.after.get("aided")}
    return TuneResult("tune", dict(res.tables), summary, res)


class _nothing:
    def __enter__(self):
        return None

    def __exit__(self, *exc):
        return False


@_api
def report_pdf(source, output=None) -> list[Path]:
    """The PDF report of an output directory (written by compare, run or montecarlo, or by
    ``Result.write``) or of a :class:`Result` of :func:`compare`, :func:`run_logs` or
    :func:`monte_carlo` (written first into ``<output stem>_run/`` beside the PDF). ``output``:
    the PDF path (default ``report.pdf`` in the directory). Returns the files written (the PDF
    and its tables as CSV)."""
    from .report import build_report

    if isinstance(source, Result):
        if output is None:
            raise ValueError("output: report_pdf(Result) needs output=FILE.pdf")
        pdf = Path(output)
        run_dir = pdf.with_name(pdf.stem + "_run")
        source.write(run_dir)
    elif isinstance(source, (str, Path)):
        run_dir = Path(source)
        pdf = Path(output) if output is not None else run_dir / "report.pdf"
    else:
        raise TypeError(f"source: expected a run directory or a Result, got {source!r} ({type(source).__name__})")
    pdf.parent.mkdir(parents=True, exist_ok=True)
    return build_report(run_dir, pdf)
