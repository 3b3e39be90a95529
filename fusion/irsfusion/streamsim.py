"""A simulated scenario run streamed: truth, sensors, free-inertial and aided filter chunk by
chunk, without holding the whole run in memory (long flights at high IMU rates: 10 h at 200 Hz
is 7.2 million samples, about 0.9 GB of truth alone).

Each chunk of ``chunk_s`` seconds is simulated (:func:`irsfusion.trajectory.generate_chunks`,
the IMU errors by :class:`irsfusion.sensors.imustream.ImuStream`, every simulated sensor of the
registry, :mod:`irsfusion.measurements.registry`, its errors drawn for the whole flight at the
start -- they need no truth, a few MB -- and applied to the chunk's epochs: GPS, baro and tight
GNSS by their ``flight_draws`` / ``chunk_readings`` on their fixed streams of simulate.STREAMS, the
others by their ``draw`` / ``readings``; tight GNSS's raw observations from the chunk's truth
piece, its faults row by row, the loose receiver's least-squares start and the clock jumps
carried, and its filter table the chunk's measurement, :mod:`irsfusion.measurements.gnss_tight`),
then mechanized free (:func:`irsfusion.strapdown.run_free_chunk`) and filtered
(:func:`irsfusion.navigator.run_aided_chunk`), both carrying their state across chunks. Only the
rows of the decimated output grid (:func:`irsfusion.pipeline.output_rows`), the innovations and
the NEES at the GPS epochs are kept.

Every piece equals its whole-run counterpart bit for bit, so a streamed run has exactly the
numbers of ``irsfusion compare`` with the same seed on those rows (tested on a short scenario
with several chunk lengths). What differs is the summary: its RMS / max / CEP figures are taken
on the decimated rows, not on every IMU sample. Either navigation frame (``[nav] frame``: the
wander-azimuth filter and free-inertial integration carried across chunks as the NED ones, the
kept rows converted to NED by :func:`irsfusion.navframe.to_ned`, the errors formed in ECEF as
compare's, :func:`irsfusion.evaluation.errors_vs_truth_ecef`), segment scenarios (not
great-circle routes: the truth is generated in chunks by the segment generator), no smoother.
Tight GNSS with its own states (clock, range biases, ISB, RBE, multipath: the registry's blocks,
carried in the filter state like the navigation states) equals the whole run bit for bit too
(tests/test_streamsim_gnss.py); the sensors' own states start from their first readings, taken
from a later chunk when the first holds none (:func:`_start_tables`). The integrity monitor
(``[integrity]``) is refused: its bank reruns whole-flight filters.
"""

from __future__ import annotations

import dataclasses
import itertools
import time

import numpy as np
import pandas as pd

from . import metrics, navframe, trajectory, wander
from .evaluation import aided_summary, errors_vs_states, errors_vs_truth_ecef, model_errors, nees_series
from .navigator import aided_start, filter_setup, run_aided_chunk
from .measurements.registry import summary_innovations
from .pipeline import filter_config, initial_estimate, nav_frame, output_rows
from .sensors.imustream import ImuStream
from .simulate import rng_streams
from .specs import Specs
from .strapdown import run_free_chunk

__all__ = ["StreamResult", "run_streamed"]


@dataclasses.dataclass(frozen=True, eq=False)
class StreamResult:
    """The decimated rows of a streamed run (m rows, sample indices ``rows``)."""

    rows: np.ndarray  # (m,) IMU sample index of each row
    t: np.ndarray  # (m,) s
    truth: np.ndarray  # (m, 10) true navigation state
    free: np.ndarray  # (m, 10) free-inertial solution
    aided: np.ndarray  # (m, 10) aided solution
    sd: np.ndarray  # (m, n_states) filter 1-sigma
    est: np.ndarray  # (m, n_states) accumulated sensor-error estimates
    innovations: pd.DataFrame
    nees: np.ndarray  # (k, 4) NEES at the GPS epochs (evaluation.nees_series)
    nees_t: np.ndarray  # (k,) s
    setup: object  # navigator.FilterSetup
    summary: dict  # free / aided summary figures on the decimated rows
    samples: int  # IMU intervals run
    chunks: int
    frame_aided: np.ndarray | None = None  # (m, k) the aided frame's own rows (None: NED, the same as aided)


class _Clock:
    """Adds the time since the previous call to ``timings[phase]`` (nothing when timings is None)."""

    def __init__(self, timings):
        self.timings, self.t = timings, time.perf_counter()

    def __call__(self, phase):
        if self.timings is not None:
            now = time.perf_counter()
            self.timings[phase] = self.timings.get(phase, 0.0) + now - self.t
            self.t = now


def _in(idx, k0, k1):
    """Positions of the sorted epoch indices ``idx`` inside (k0, k1]."""
    return np.searchsorted(idx, k0, side="right"), np.searchsorted(idx, k1, side="right")


def _sensor_draws(sc, specs, seed, rng, n, dt):
    """Every sensor's epochs and random errors for the whole flight of n intervals (they need no
    truth), the sensor registry's (:mod:`irsfusion.measurements.registry`): GPS and baro
    (``registry.compiled_draws``: ``Sensor.flight_draws`` on their legacy streams), the
    simulated table sensors (``registry.simulation_draws``, their own streams). Returns
    (compiled draws, registry draws)."""
    from .measurements.registry import compiled_draws, simulation_draws

    return compiled_draws(sc, specs, n, dt, rng), simulation_draws(sc, seed, n + 1, dt)


def _chunk_tables(sc, specs, draws, piece, k0, k1, dt) -> dict:
    """The sensor tables of the chunk (k0, k1] (the filter's mapping): the readings of the
    epochs inside it from the truth piece and the whole flight's draws (:func:`_sensor_draws`),
    every sensor of the registry."""
    own, reg = draws
    tables = {}
    for name, (s, dr) in own.items():  # in the registry's order: tight GNSS's loose fixes replace gps's, as simulate's
        out = s.chunk_readings(sc, specs, dr, piece, k0, k1, dt) if dr is not None else None
        tables.update(out if isinstance(out, dict) else {name: out})  # a dict: several tables (tight GNSS: gps, gnss)
    for name, (s, sec, idx, dr) in reg.items():  # the sensor registry's table sensors (measurements.registry)
        a, b = _in(idx, k0, k1)
        tables[name] = s.readings(sec, sc, piece, idx[a:b] - k0, dr[a:b])
    return tables


def _check_streamable(sc) -> None:
    """Refuse what a streamed run cannot chunk: a great-circle route, [vibration], [integrity]."""
    if hasattr(sc, "start"):
        raise ValueError("a streamed run takes a segment scenario (the truth of a great-circle route is not chunked)")
    if sc.vibration.enabled:  # sensors.vibration synthesises the whole record in the frequency domain
        raise ValueError("a streamed run takes no [vibration] (the vibration is drawn for the whole flight at once)")
    icfg = getattr(sc, "integrity", None)
    if icfg is not None and icfg.enabled and _gnss_on(sc):
        # the sub-filter bank (gnss.ssbank) runs, on demand, whole-flight filters without the satellites
        # it excludes at some epoch: after an exclusion at t it needs filters without {that satellite,
        # each other} from t = 0, which a run that forgets its past chunks cannot make
        from .config import ConfigError, where

        raise ConfigError(f"{where(sc.path or sc.name, 'integrity', 'enabled')}: true is not available in a streamed "
                          "run (the sub-filter bank reruns whole-flight filters without the satellites it excludes; "
                          "run it unstreamed, or set [integrity] enabled = false)")


def _gnss_on(sc) -> bool:
    """The scenario simulates raw GNSS observations ([gnss] enabled)."""
    return getattr(sc, "gnss", None) is not None and sc.gnss.enabled


def _start_tables(first, later) -> dict:
    """The tables the run's start composes and starts the sensors' own states from
    (registry.compose_states / start_states): the first chunk's, each applied sensor with
    ``start_states`` taking the first table of the chunks ``first, *later`` that has readings
    (tight GNSS: its clock's snapshot estimate at the first observed epoch, which a chunk
    shorter than the epoch interval does not hold), as the whole run's start sees its whole table."""
    from .measurements.registry import table_sensors

    out = dict(first)
    for name, s in table_sensors().items():
        if s.start_states is None or first.get(name) is None or _readings(first[name]):
            continue
        out[name] = next((t[name] for t in later if t.get(name) is not None and _readings(t[name])), first[name])
    return out


def _readings(table) -> int:
    """The number of epochs of a sensor table (a DataFrame's rows, tight GNSS's epochs)."""
    return len(getattr(table, "epochs", table))


def _startable(head) -> bool:
    """Every applied sensor with ``start_states`` of the first of the chunks ``head`` has readings
    in one of them (:func:`_start_tables`)."""
    from .measurements.registry import table_sensors

    first = head[0][3]
    return all(any(h[3].get(name) is not None and _readings(h[3][name]) for h in head)
               for name, s in table_sensors().items() if s.start_states is not None and first.get(name) is not None)


def _chunks(sc, specs, draws, n, dt, chunk, clock):
    """(k0, k1, truth piece, tables) of each chunk: the truth by trajectory.generate_chunks, the
    sensors' tables by :func:`_chunk_tables` (timed as the phases truth and gps_baro)."""
    for k0, piece in trajectory.generate_chunks(sc.initial, sc.segments, dt, chunk, extra=1):
        clock("truth")
        k1 = min(k0 + chunk, n)
        tables = _chunk_tables(sc, specs, draws, piece, k0, k1, dt)
        clock("gps_baro")
        yield k0, k1, piece, tables


def _start(setup, tables, T, th, dv, dts, nav0_est):
    """(state, setup) at the first chunk: the registry sensors' own states composed from the
    chunk's tables and started (registry.compose_states / start_states, as aided_from_sim)."""
    from .measurements import registry

    setup = registry.compose_states(setup, tables)
    st = aided_start(T, th, dv, dts, nav0_est, setup)
    return registry.start_states(st, setup, tables, T[0])


def run_streamed(sc, seed: int | None = None, error_model: str | None = None, chunk_s: float = 60.0,
                 decimate_s: float = 1.0, progress=None, timings: dict | None = None) -> StreamResult:
    """Simulate, mechanize free and filter scenario ``sc`` in chunks of ``chunk_s`` seconds (see
    the module docstring); ``progress(t_s)`` after each chunk; ``timings``, a dict, receives the
    seconds spent in each phase (truth, imu, gps_baro, free, aided, keep, setup, evaluation)."""
    clock = _Clock(timings)
    _check_streamable(sc)
    frame = nav_frame(sc)
    seed = sc.seed if seed is None else int(seed)
    cfg = filter_config(sc, error_model)
    specs = Specs.from_scenario(sc)
    dt = sc.dt
    n = trajectory.n_samples(sc.segments, dt)
    chunk = max(1, int(round(chunk_s / dt)))
    rng = rng_streams(seed)
    imu = ImuStream(specs.imu, rng["imu"], n, dt)
    draws = _sensor_draws(sc, specs, seed, rng, n, dt)
    # with [gnss] the fixes are the receiver's least-squares ones (no GPS states), as pipeline.aided_from_sim's
    setup = filter_setup(cfg, specs.filter_imu, None if _gnss_on(sc) else specs.filter_gps, specs.filter_baro,
                         frame=frame)
    lay = setup.layout
    lever = np.asarray(sc.gps.lever_arm_m, float)
    out_rows = output_rows(n + 1, dt, decimate_s)
    keep = {k: [] for k in ("truth", "free", "aided", "sd", "est")}
    free_chunk = run_free_chunk if frame == "ned" else wander.run_free_chunk
    innov, nees, nees_t = [], [], []
    free_nav = free_prev = st = None
    chunks = 0
    clock("setup")
    stream = _chunks(sc, specs, draws, n, dt, chunk, clock)
    head = [next(stream)]  # the first chunk, and those up to a start sensor's first readings (_start_tables)
    while not _startable(head) and (nxt := next(stream, None)) is not None:
        head.append(nxt)
    start_tables = _start_tables(head[0][3], [h[3] for h in head[1:]])
    for k0, k1, piece, tables in itertools.chain(head, stream):
        j = k1 - k0
        T = piece.t[:j + 1]
        out = imu.corrupt(piece.dtheta[:j], piece.dv[:j])
        th, dv = np.ascontiguousarray(out.dtheta), np.ascontiguousarray(out.dv)
        dts = np.full(j, dt)
        clock("imu")
        if st is None:  # the start of the run: the true state, the filter's drawn initial error
            nav0 = piece.nav_state(0)
            free_nav, free_prev = navframe.from_ned(nav0, frame), np.concatenate([th[0], dv[0]])
            st, setup = _start(setup, start_tables, T, th, dv, dts, initial_estimate(nav0, setup, rng["init"], frame))
            lay = setup.layout
        fnav = free_chunk(free_nav, free_prev, th, dv, dts)
        free_nav = fnav[-1].copy()
        clock("free")
        anav, sd, est, inn, (nidx, p9), st = run_aided_chunk(T, th, dv, dts, st, setup, lever_arm_b=lever,
                                                            use_gps_velocity=cfg.gps_velocity, final=k1 == n,
                                                            tables=tables)
        clock("aided")
        a, b = _in(out_rows, k0 - 1 if k0 == 0 else k0, k1)
        loc = out_rows[a:b] - k0
        keep["truth"].append(piece.nav_state(loc))
        keep["free"].append(fnav[loc])
        keep["aided"].append(anav[loc])
        keep["sd"].append(sd[loc])
        keep["est"].append(est[loc])
        if len(inn):
            innov.append(inn)
        if len(nidx):
            nidx = np.asarray(nidx)
            nees.append(nees_series(anav[nidx], piece.nav_state(nidx), np.asarray(p9), setup.model, lay, frame))
            nees_t.append(T[nidx])
        chunks += 1
        if progress is not None:
            progress(float(T[-1]))
        clock("keep")
    cat = {k: np.concatenate(v) for k, v in keep.items()}
    t = out_rows * dt
    innov_df = pd.concat(innov, ignore_index=True) if innov else pd.DataFrame()
    nees_a = np.concatenate(nees) if nees else np.zeros((0, 4))
    frame_aided = None
    if frame == "ned":
        err_f = errors_vs_states(cat["free"], cat["truth"])
        err_a = errors_vs_states(cat["aided"], cat["truth"])
    else:  # the frame's rows to NED for the outputs, the errors in ECEF as compare's (module docstring)
        tr = _rows_truth(cat["truth"])
        err_f, err_a = errors_vs_truth_ecef(cat["free"], tr), errors_vs_truth_ecef(cat["aided"], tr)
        frame_aided = cat["aided"]
        cat["free"], cat["aided"] = navframe.to_ned(cat["free"], frame)[0], navframe.to_ned(cat["aided"], frame)[0]
    summary = {"free": metrics.summarize(t, err_f),
               "aided": aided_summary(metrics.summarize(t, err_a), summary_innovations(setup, start_tables, innov_df),
                                      setup, nees_a if len(nees_a) else None,
                                      err_a["pos"], cat["sd"][:, lay.POS], st.resets),
               "rows": "decimated", "decimate_s": float(decimate_s)}
    clock("evaluation")
    return StreamResult(out_rows, t, cat["truth"], cat["free"], cat["aided"], cat["sd"], cat["est"], innov_df,
                        nees_a, np.concatenate(nees_t) if nees_t else np.zeros(0), setup, summary, n, chunks,
                        frame_aided)


def _rows_truth(ref):
    """The true states ``ref`` (m, 10) as the truth attributes errors_vs_truth_ecef reads."""
    import types

    return types.SimpleNamespace(lat=ref[:, 0], lon=ref[:, 1], alt=ref[:, 2], vel_n=ref[:, 3:6], quat_nb=ref[:, 6:10])


def model_error_rows(res: StreamResult) -> np.ndarray:
    """(m, 9) aided errors of a streamed run in the filter's own definitions (as the Monte Carlo)."""
    if res.frame_aided is not None:
        return model_errors(res.frame_aided, res.truth, res.setup.model, res.setup.layout.ints, "wander")
    return model_errors(res.aided, res.truth, res.setup.model, res.setup.layout.ints)
