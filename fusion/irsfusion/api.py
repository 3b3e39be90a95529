"""The Python API: the jobs of the command line as functions returning pandas tables.

Every function returns a :class:`Result` whose ``tables`` are DataFrames with exactly the
columns (names and units) of the CSV files the matching command writes, and whose ``summary`` is
the content of its ``summary.json``; ``result.write(DIR)`` writes them as the command would.
Importing :mod:`irsfusion` stays cheap: the numerical modules are imported inside the functions.

    import irsfusion as irs
    sim = irs.simulate_scenario("short", seed=1)
    free = irs.free_inertial(sim)                  # the same sensor realization
    aided = irs.aided(sim)
    aided.tables["aided"][["t_s", "err_north_m", "sd_north_m"]]
"""

from __future__ import annotations

import dataclasses
from pathlib import Path


@dataclasses.dataclass(frozen=True)
class Result:
    """Tables (name -> DataFrame, the output file names without suffix) and the summary of a
    job; ``raw`` is the internal result object (arrays in SI units) for those who need it.
    ``result["aided"]`` and ``result.aided`` give the table of that name."""

    kind: str
    tables: dict
    summary: dict | None = None
    raw: object = None

    def __getitem__(self, name):
        return self.tables[name]

    def __getattr__(self, name):
        tables = self.__dict__.get("tables", {})
        if name in tables:
            return tables[name]
        raise AttributeError(f"{type(self).__name__} of kind {self.kind!r} has no table or attribute {name!r} "
                             f"(tables: {', '.join(tables)})")

    def write(self, out_dir, fmt: str = "csv") -> list[Path]:
        """Write the tables (``fmt`` "csv" or "parquet") and summary.json into ``out_dir``."""
        from .outputs import write_outputs

        return write_outputs(out_dir, self.tables, self.summary, fmt=fmt)


def load_scenario(source=None):
    """A validated scenario from a TOML file path, a bundled name (``"short"``; see
    :func:`presets`), a dict with the TOML file's content, or None for the bundled default
    (``algiers``). A scenario object is returned as is. Bad input raises
    :class:`irsfusion.config.ConfigError` naming the file (or ``<mapping>``) and the key."""
    from .scenario import Scenario, load_scenario as _load, scenario_from_mapping

    if isinstance(source, Scenario):
        return source
    if isinstance(source, dict):
        return scenario_from_mapping(source)
    return _load(source)


def presets() -> dict:
    """The bundled names: ``{"scenarios": [...], "models": [...]}`` (the sensor specs)."""
    from .resources import bundled_names

    return {k: bundled_names(k) for k in ("scenarios", "models")}


def _spec(imu):
    if imu is None:
        return None
    from .sensors.imu import load_imu_spec

    return load_imu_spec(imu, None, "imu") if isinstance(imu, (str, Path)) else imu


def simulate_scenario(scenario=None, seed: int | None = None, imu=None) -> Result:
    """Simulate truth, IMU (with errors and ideal), GPS and baro of a scenario (anything
    :func:`load_scenario` takes); ``seed`` overrides the scenario's, ``imu`` (a bundled name or
    spec file) its IMU spec. Tables: ``truth``, ``imu``, ``imu_ideal``, ``gps``, ``baro`` (as
    ``irsfusion simulate``); ``raw`` is the simulation that :func:`free_inertial` and
    :func:`aided` accept to run on the same sensor realization."""
    from . import outputs
    from .columns import BARO_COLUMNS
    from .simulate import simulate as _simulate
    from .specs import resolve_imu_spec

    sc = load_scenario(scenario)
    spec = _spec(imu) or resolve_imu_spec(sc)
    sim = _simulate(sc, seed=seed, imu_spec=spec)
    tr = sim.truth
    tables = {"truth": outputs.truth_frame(tr), "imu": outputs.imu_frame(tr.t[1:], sim.imu.dtheta, sim.imu.dv),
              "imu_ideal": outputs.imu_frame(tr.t[1:], tr.dtheta, tr.dv)}
    if sim.gps is not None:
        tables["gps"] = sim.gps
    if sim.baro is not None:
        tables["baro"] = sim.baro[list(BARO_COLUMNS)]
    return Result("simulate", tables, None, sim)


def _sim_of(source, seed, imu):
    if isinstance(source, Result) and source.kind == "simulate":
        if seed is not None or imu is not None:
            raise ValueError("seed and imu apply when simulating; this simulation is given")
        return source.raw
    return simulate_scenario(source, seed=seed, imu=imu).raw


def _step(sim, output_rate_hz):
    from .outputs import decimation_step

    return decimation_step(sim.scenario.imu.rate_hz, output_rate_hz)


def free_inertial(source=None, seed: int | None = None, imu=None, output_rate_hz: float = 10.0) -> Result:
    """Free-inertial mechanization of a simulation (a :func:`simulate_scenario` result) or of a fresh
    simulation of a scenario. Table ``free`` (solution and errors, rows at ``output_rate_hz``;
    0: every IMU sample) and the summary (figures from every IMU sample)."""
    from . import outputs
    from .pipeline import free_summary, run_free_inertial
    from .summaries import json_ready

    sim = _sim_of(source, seed, imu)
    res = run_free_inertial(sim)
    step = _step(sim, output_rate_hz)
    summary = json_ready(free_summary(sim, res, sim.scenario.imu.rate_hz / step))  # as summary.json of 'free'
    return Result("free", {"free": outputs.solution_frame(res.t, res.nav, res.err, slice(None, None, step))}, summary, res)


def aided(source=None, seed: int | None = None, imu=None, error_model: str | None = None,
          output_rate_hz: float = 10.0) -> Result:
    """The GPS/baro-aided error-state filter on a simulation (or a fresh one of a scenario).
    Tables ``aided`` (solution, errors, filter 1-sigma, sensor-error estimates against their
    simulated truth), ``innovations``, ``filter_health``; the summary is the ``aided`` block of
    ``irsfusion compare``'s summary.json. ``error_model`` "psi" or "phi" overrides the scenario's."""
    from .outputs import innovation_frame
    from .pipeline import aided_from_sim, aided_table, filter_config

    sim = _sim_of(source, seed, imu)
    sc = sim.scenario
    cfg = filter_config(sc, error_model)
    res = aided_from_sim(sim, cfg)  # the filter believes the specs the simulation carries (sim.specs)
    step = _step(sim, output_rate_hz)
    tables = {"aided": aided_table(res, sim, slice(None, None, step)), "innovations": innovation_frame(res.innovations),
              "filter_health": res.health}
    summary = {"scenario": sc.name, "seed": sim.seed, "error_model": cfg.error_model, "aided": res.summary,
               "output_rate_hz": sc.imu.rate_hz / step}
    return Result("aided", tables, summary, res)


def compare(scenario=None, seed: int | None = None, imu=None, error_model: str | None = None,
            output_rate_hz: float = 10.0, progress=None) -> Result:
    """``irsfusion compare``: simulate once, run free-inertial and aided on that realization.
    Tables ``truth``, ``free``, ``aided``, ``innovations``, ``filter_health``, ``gps``,
    ``baro``; the summary is summary.json. ``progress(message)`` is called at each phase."""
    from .outputs import LazyTable
    from .pipeline import compare_frames, run_compare

    sc = load_scenario(scenario)
    from .summaries import json_ready

    res = run_compare(sc, seed=seed, imu_spec=_spec(imu), error_model=error_model, progress=progress,
                      output_rate_hz=output_rate_hz)
    frames = {k: (v.build(v.rows) if isinstance(v, LazyTable) else v) for k, v in compare_frames(res).items()}
    return Result("compare", frames, json_ready(res.summary), res)


def monte_carlo(scenario=None, runs: int = 100, seed: int | None = None, error_model: str | None = None,
                workers: int | None = None, decimate_s: float = 1.0, scheduler: str | None = None,
                progress=None) -> Result:
    """``irsfusion montecarlo``: ``runs`` seeded runs (run i has seed S + i) of free-inertial
    and aided, on local processes (``workers``, default all cores) or a dask cluster
    (``scheduler`` address). Tables ``mc_epochs``, ``mc_runs``, ``mc_outages``, ``mc_nis``,
    ``covariance``; ``progress(done, total)`` is called as runs finish."""
    from .montecarlo import campaign_summary, campaign_tables, run_campaign

    sc = load_scenario(scenario)
    camp = run_campaign(sc, runs, seed=seed, error_model=error_model, executor="dask" if scheduler else "local",
                        scheduler=scheduler, workers=workers, decimate_s=decimate_s, progress=progress)
    summary = campaign_summary(camp)
    summary["engine"] = dict(camp.meta)
    return Result("montecarlo", campaign_tables(camp), summary, camp)


_LOG_KEYS = {"imu": "imu_path", "gps": "gps_path", "baro": "baro_path", "truth": "truth_path"}


def run_logs(runfile, imu=None, gps=None, baro=None, truth=None, error_model: str | None = None,
             gps_outages=None, output_rate_hz: float = 10.0, aided: bool = True, chunk_rows: int | None = None,
             progress=None) -> Result:
    """``irsfusion run``: recorded logs through alignment, free-inertial and aided.

    ``runfile`` is a run file (TOML path; see ``examples/demo_run.toml``) giving the sensor
    specs, initialization and filter. ``imu``, ``gps``, ``baro``, ``truth``, when given,
    replace the run file's logs: each a file path or a pandas DataFrame in the CSV schema of the
    README (IMU increments or rates, GPS ``t_s, lat_deg, lon_deg, alt_m`` ..., baro
    ``t_s, alt_m``, truth in the truth schema), checked exactly as files are (an error names
    the temporary file ``imu.csv`` etc. it was written to, and the line and column). Tables
    ``free``, ``aided``, ``innovations``, ``filter_health``, ``truth`` (when there is one).
    ``progress``, when given, is called as ``progress(message)`` at each phase and as
    ``progress(t_s, (t_first_s, t_last_s))`` after each IMU chunk of ``chunk_rows`` rows."""
    import tempfile

    from .recorded import load_runfile, run_logs as _run_logs
    from .tablefile import write_frame

    rf = load_runfile(runfile)
    given = {"imu": imu, "gps": gps, "baro": baro, "truth": truth}
    with tempfile.TemporaryDirectory(prefix="irsfusion_logs_") as tmp:
        repl = {}
        for key, v in given.items():
            if v is None:
                continue
            if hasattr(v, "columns"):  # a DataFrame: written in our CSV schema, read back with every check
                p = Path(tmp) / f"{key}.csv"
                write_frame(p, v)
                v = p
            repl[_LOG_KEYS[key]] = Path(v)
        if repl:
            if rf.logs.format != "csv" and any(k in repl for k in ("imu_path", "gps_path")):
                rf = dataclasses.replace(rf, logs=dataclasses.replace(rf.logs, format="csv"))
            rf = dataclasses.replace(rf, **repl)
        res = _run_logs(rf, error_model=error_model, gps_outages=gps_outages, chunksize=chunk_rows, aided=aided,
                        output_rate_hz=output_rate_hz, progress=progress)
    return Result("run", dict(res.frames), res.summary, res)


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

    def write(self, out_dir, fmt: str = "csv") -> list[Path]:
        """imu_tuned.toml, gps_tuned.toml and the tables as CSV (``fmt`` must be "csv")."""
        from .config import ConfigError
        from .tuning import write_specs

        if fmt != "csv":
            raise ConfigError(f"tune writes CSV tables only, got fmt={fmt!r}")
        return write_specs(self.raw, out_dir)


def tune(runfile, iterations: int = 6, seed: int = 0, progress=None, decorrelate: bool = False) -> TuneResult:
    """``irsfusion tune``: the IMU noise identified from the log's still periods (overlapping Allan
    deviation, IEEE Std 952-1997: ARW / VRW, bias instability, rate random walk where the data
    support them) and the GPS noise from the innovations (structure function of the receiver error,
    then NIS / covariance matching); the filter run with the run file's specs and with the tuned
    ones. Tables ``table`` (before / after: NEES, NIS per sensor with the band of its mean,
    horizontal / vertical / heading RMS), ``imu_terms``, ``gps_terms``, ``gps_iterations``,
    ``allan``; ``result.imu_spec`` / ``result.gps_spec`` the tuned specs; ``result.write(DIR)``
    writes imu_tuned.toml, gps_tuned.toml and the tables (:mod:`irsfusion.tuning`). ``decorrelate``:
    the GPS white variances inflated for the innovations' time correlation (NIS then below its band)."""
    from .tuning import tune as _tune

    res = _tune(runfile, iterations=iterations, seed=seed, progress=progress, decorrelate=decorrelate)
    summary = {"kind": "tune", "runfile": res.before["runfile"], "still_periods_s": [list(p) for p in res.still_periods],
               "imu_spec": dataclasses.asdict(res.imu_spec), "gps_spec": dataclasses.asdict(res.gps_spec),
               "before": res.before.get("aided"), "after": res.after.get("aided")}
    return TuneResult("tune", dict(res.tables), summary, res)


def report_pdf(source, output=None) -> list[Path]:
    """The PDF report of an output directory (written by compare, run or montecarlo, or by
    ``Result.write``) or of a :class:`Result` of :func:`compare`, :func:`run_logs` or
    :func:`monte_carlo` (written first into ``<output stem>_run/`` beside the PDF). ``output``:
    the PDF path (default ``report.pdf`` in the directory). Returns the files written (the PDF
    and its tables as CSV)."""
    from .report import build_report

    if isinstance(source, Result):
        if output is None:
            raise ValueError("report(Result): give output=FILE.pdf")
        pdf = Path(output)
        run_dir = pdf.with_name(pdf.stem + "_run")
        source.write(run_dir)
    else:
        run_dir = Path(source)
        pdf = Path(output) if output is not None else run_dir / "report.pdf"
    pdf.parent.mkdir(parents=True, exist_ok=True)
    return build_report(run_dir, pdf)
