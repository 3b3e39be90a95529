"""The run behind ``irsfusion run``: :func:`run_logs` (load, check, initialize, free-inertial
and aided, evaluate) and :func:`run_and_write` (write only after the whole run succeeded)."""

from __future__ import annotations

import dataclasses
import datetime
import math
from pathlib import Path

import numpy as np
import pandas as pd

from .. import logs, metrics, outputs
from .._version import __version__
from ..columns import TRUTH_COLUMNS
from ..config import ConfigError
from ..logs import LogError
from ..specs import Specs
from ..summaries import header, json_ready
from .initialize import head_need, initialize, read_head
from .inputs import load_inputs
from .outages import parse_gps_outages
from .runfile import RunFile, load_runfile
from .stream import Accumulator, AidedStream, free_pass, gps_lag, gps_velocity_timing
from .truth import Truth

__all__ = ["RunResult", "run_logs", "write_run", "run_and_write"]


@dataclasses.dataclass(frozen=True)
class RunResult:
    """Outcome of :func:`run_logs`. ``free_nav``/``aided_nav`` (full rate, on ``t``) are kept only
    for a whole-file run; ``frames`` and ``summary`` are what :func:`write_run` writes."""

    runfile: RunFile
    nav0: np.ndarray
    t: np.ndarray | None
    free_nav: np.ndarray | None
    aided_nav: np.ndarray | None
    aided_sd: np.ndarray | None
    aided_est: np.ndarray | None
    innovations: pd.DataFrame | None
    setup: object | None
    gps_used: pd.DataFrame | None
    baro_used: pd.DataFrame | None
    frames: dict
    summary: dict


def _request(rf, error_model, gps_outages, chunksize, aided):
    if error_model is not None:
        from ..catalog import ERROR_MODEL_NAMES

        if error_model not in ERROR_MODEL_NAMES:
            raise ConfigError(f"--error-model must be {' or '.join(ERROR_MODEL_NAMES)}, got {error_model!r}")
        rf = dataclasses.replace(rf, filter=dataclasses.replace(rf.filter, error_model=error_model))
    try:
        items = parse_gps_outages(gps_outages)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    if items and not aided:
        raise ConfigError("--gps-outages apply to the aided run, which is switched off")
    from .runfile import check_frame_filter

    check_frame_filter(rf.path, rf.frame, rf.filter, None, error_model_option=error_model is not None)
    return rf, items


def check_ned_logs(rf, gps, truth_df) -> None:
    """Refuse a run in the NED frame whose logs reach beyond its latitude limit (the GPS fixes,
    the truth log, the [initial] position): a ConfigError (exit 2, before any work) naming the
    log, the latitude, its time and ``[nav] frame = "wander"`` (:func:`irsfusion.wander.check_ned_latitude`,
    the check of the simulated scenarios)."""
    from ..wander import check_ned_latitude

    if rf.frame != "ned":
        return
    tabs = [(rf.gps_path, gps)] + ([(rf.truth_path, truth_df)] if truth_df is not None and len(truth_df) else [])
    try:
        if rf.initial.lat_deg is not None:
            check_ned_latitude([math.radians(rf.initial.lat_deg)], None,
                               source=f"{rf.path}: initial.lat_deg")
        for p, df in tabs:
            check_ned_latitude(np.radians(df["lat_deg"].to_numpy()), df["t_s"].to_numpy(), source=str(p))
    except ValueError as exc:
        raise ConfigError(f"{exc} (run file {rf.path})") from None


def _check_units(rf, inp, head_log, gps):
    """The unit checks of every log (logcheck.py); the odometer's doubt is a warning."""
    from ..logcheck import check_logs, check_odometer

    check_logs(inp.whole if inp.whole is not None else head_log, gps, inp.baro, rf.imu_spec, inp.truth)
    odo_warning = check_odometer(inp.odometer, gps)
    if odo_warning:
        import warnings

        warnings.warn(odo_warning, logs.LogWarning, stacklevel=3)


def run_logs(runfile_path, error_model=None, gps_outages=None, *, chunksize=None, aided=True, output_rate_hz=10.0,
             created=None, progress=None, smooth_dir=None, measurements=(), store_sink=None) -> RunResult:
    """Load and check the logs of a run file, initialize, run free-inertial and aided, evaluate.

    ``error_model`` ("psi"/"phi") overrides ``[filter] error_model``; ``gps_outages`` a string
    (:func:`parse_gps_outages`) or (start, duration) pairs after the navigation start;
    ``chunksize`` streams a CSV IMU log (free-inertial and aided, in bounded memory);
    ``output_rate_hz`` the rate of the rows of the solution tables (0: every IMU sample).
    ``progress``, when given, is called as ``progress(message)`` at each phase and as
    ``progress(t_s, (t_first_s, t_last_s))`` after each IMU chunk (log time reached, and the time
    span the GPS log covers, for a bar).
    ``smooth_dir``: also the RTS-smoothed solution, the forward pass spilling what the backward
    pass needs to a temporary directory inside it (:mod:`irsfusion.recorded.smoothing`).
    ``measurements``: user measurements with their tables, on the log's time base
    (:mod:`irsfusion.measurements.user`; the NED frame).
    ``store_sink``: called as ``store_sink(store, row_t)`` with the forward pass's smoother records
    (:class:`~irsfusion.smoother.store.ForwardStore`) and the time of each of its rows, before the
    evaluation (:mod:`irsfusion.emtune`).
    Raises ConfigError / LogError on bad input; writes nothing (see :func:`run_and_write`)."""
    say = (lambda *a: progress(*a)) if progress is not None else (lambda *a: None)
    say("loading and checking the logs")
    rf = runfile_path if isinstance(runfile_path, RunFile) else load_runfile(runfile_path)
    rf, items = _request(rf, error_model, gps_outages, chunksize, aided)
    inp = load_inputs(rf, chunksize)
    gps = inp.gps
    check_ned_logs(rf, gps, inp.truth)
    truth = Truth(inp.truth) if inp.truth is not None and len(inp.truth) else None
    if inp.whole is not None:
        logs.check_overlap(inp.whole, gps)
    head, chunks, head_log = read_head(inp.chunks, head_need(rf, gps))
    if rf.logs.check_units:  # unit checks on every log, not only inside the alignment (logcheck.py)
        _check_units(rf, inp, head_log, gps)
    t0 = float(head.T[0])
    if inp.whole is None and gps["t_s"].iloc[-1] < t0:
        logs.check_overlap(head_log, gps)
    say("initialization and alignment")
    init = initialize(rf, head, gps, truth)
    nominal = float(head_log.nominal_dt)
    step_rows = outputs.decimation_step(1.0 / nominal, output_rate_hz)
    facc = Accumulator(init.j0, step_rows, truth, gps, rf.gps.lever_arm_m, rf.frame)
    T_nav = np.concatenate([[t0], inp.whole.t])[init.j0:] if inp.whole is not None else None
    ast = AidedStream(rf, inp, init, items, truth, step_rows, inp.whole is not None, smooth_dir,
                      measurements, store_sink) if aided else None
    if ast is not None and T_nav is not None:
        ast.check(float(T_nav[0]), float(T_nav[-1]))  # whole file: bad input fails before the run
    say("free-inertial" + (" and aided" if aided else ""))
    span = (t0, float(gps["t_s"].iloc[-1]))
    free_full, t_last, cnt = free_pass(chunks, init.j0, init.nav0, t0, facc, inp.whole is not None, ast,
                                       None if progress is None else (lambda t: progress(t, span)), frame=rf.frame)
    overlap = logs.check_overlap(np.array([t0, t_last]), gps)
    facc.finish()
    if truth is not None and facc.err is None:
        raise LogError(f"{rf.truth_path}: no truth sample within the run {init.info['t_s']!r}..{t_last!r} s")
    gaps = cnt.pop("gaps")
    if inp.bridger is not None:
        cnt["rows"] -= inp.bridger.rows_inserted  # the file's rows (the bridged rows are reported apart)
    imu_info = {"file": str(rf.imu_path), "format": rf.logs.format, **cnt, "kind": head_log.kind, "rate_hz": 1.0 / nominal,
                "gaps": len(gaps), "gap_time_s": float(sum(b - a for a, b in gaps)),
                "first_gaps": [list(g) for g in gaps[:10]], "t_first_s": t0, "t_last_s": t_last,
                "axes": list(rf.imu.axes), "time_offset_s": rf.imu.time_offset_s, "streamed_chunksize": chunksize,
                "on_gap": rf.imu.on_gap, "bridged": inp.bridger.report() if inp.bridger is not None else None,
                "imu_transients_kept": inp.bridger.transients_report() if inp.bridger is not None else None}
    summary = {**header("run"), "name": rf.name, "description": rf.description, "runfile": str(rf.path),
               "version": __version__, "created": created or datetime.date.today().isoformat(),
               "error_model": init.cfg.error_model, "nav_frame": rf.frame, "output_rate_hz": 1.0 / nominal / step_rows,
               "input": {"imu": imu_info, **inp.info, "overlap_s": list(overlap)},
               "initial": init.info, "alignment": init.align, "free": facc.summary(), "aided": None,
               "outages": [], "outage_stats": [], "outage_summary": None,
               # the keys irsfusion report reads (a log has no seed)
               "scenario": rf.name, "seed": None,
               "specs": Specs.same(rf.imu_spec, rf.gps_spec, rf.baro_spec, **dict(rf.sensor_specs)).summary()}
    if truth is not None:
        summary["components"] = {"free": metrics.component_table(facc.err)}
    frames = {"free": facc.frame()}
    if inp.truth is not None and len(inp.truth):
        frames["truth"] = inp.truth[list(TRUTH_COLUMNS)]  # the reference as given, for the report
    arrays = dict(aided_nav=None, aided_sd=None, aided_est=None, innovations=None, setup=None, gps_used=None,
                  baro_used=None)
    if aided:
        say("aided: evaluation")
        fr, summ, arrays = ast.finish(t_last)
        frames.update(fr)
        n_gps, n_baro = summ.pop("rows_used")
        summary["input"]["gps"]["rows_used"] = n_gps
        if n_baro is not None:
            summary["input"]["baro"]["rows_used"] = n_baro
        if "components" in summ:
            summary["components"]["aided"] = summ.pop("components")
        if "smoothed_components" in summ:
            summary["components"]["smoothed"] = summ.pop("smoothed_components")
        summary.update(summ)
        summary["gps_lag"] = gps_lag(rf, facc, arrays["gps_used"])
        vt = gps_velocity_timing(rf, arrays["gps_used"])
        if vt is not None:  # only with the option on or the interval-mean warning: other summaries unchanged
            summary["gps_velocity_timing"] = vt
    if rf.integrity is not None and rf.integrity.enabled:  # [integrity]: the sub-filter bank (recorded.integrity)
        from .monitor import run_log_monitor

        frames["integrity"], summary["integrity"] = run_log_monitor(rf, say)
    return RunResult(rf, init.nav0, T_nav, free_full, frames=frames, summary=json_ready(summary), **arrays)


def write_run(result: RunResult, out_dir, fmt: str = "csv", progress=None) -> list[Path]:
    """Write free.csv, aided.csv, innovations.csv, filter_health.csv (truth) and summary.json
    (``.parquet`` tables with ``fmt="parquet"``)."""
    return outputs.write_outputs(out_dir, result.frames, result.summary, fmt=fmt, progress=progress)


def run_and_write(runfile_path, out_dir, fmt: str = "csv", smooth=False, **kw) -> RunResult:
    """:func:`run_logs` then :func:`write_run`: nothing is written unless the run succeeded.
    smooth: with the RTS smoother, spilling to the output folder's parent."""
    if smooth:
        kw["smooth_dir"] = Path(out_dir).resolve().parent
    res = run_logs(runfile_path, **kw)
    write_run(res, out_dir, fmt)
    return res
