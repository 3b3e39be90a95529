"""A simulated scenario run streamed: truth, sensors, free-inertial and aided filter chunk by
chunk, without holding the whole run in memory (long flights at high IMU rates: 10 h at 200 Hz
is 7.2 million samples, about 0.9 GB of truth alone).

Each chunk of ``chunk_s`` seconds is simulated (:func:`irsfusion.trajectory.generate_chunks`,
the IMU errors by :class:`irsfusion.sensors.imustream.ImuStream`, the GPS and baro errors drawn
for the whole flight at the start -- they need no truth, a few MB -- and applied to the chunk's
epochs by :func:`irsfusion.sensors.gps.gps_fixes` / :func:`irsfusion.sensors.baro.baro_readings`,
and so every simulated sensor of the registry, :mod:`irsfusion.measurements.registry`: its
``draw`` for the whole flight, its ``readings`` per chunk),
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
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import pandas as pd

from . import metrics, navframe, trajectory, wander
from .evaluation import aided_summary, errors_vs_states, errors_vs_truth_ecef, model_errors, nees_series
from .navigator import aided_start, filter_setup, run_aided_chunk
from .pipeline import filter_config, initial_estimate, nav_frame, output_rows
from .sensors import baro as baro_mod
from .sensors import gps as gps_mod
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
    truth): GPS and baro (``gps_mod.gps_errors``, ``baro_mod.baro_errors`` on their fixed
    streams), the sensor registry's simulated sensors (``registry.simulation_draws``, their own
    streams). Returns (events, (g_idx, g_err), (b_idx, b_err), registry draws)."""
    from .measurements.registry import simulation_draws

    events = gps_mod.GpsEvents(outages=sc.gps.outages, jumps=sc.gps.jumps, outliers=sc.gps.outliers)
    g = b = (None, None)
    if specs.gps is not None:
        specs.gps.validate()
        events.validate()
        g_idx = gps_mod.grid_epoch_indices(n + 1, dt, specs.gps.rate_hz)
        g = (g_idx, gps_mod.gps_errors(g_idx * dt, specs.gps, events, rng["gps"]))
    if specs.baro is not None:
        specs.baro.validate()
        b_idx = gps_mod.grid_epoch_indices(n + 1, dt, specs.baro.rate_hz)
        b = (b_idx, baro_mod.baro_errors(b_idx.size, specs.baro, rng["baro"]))
    return events, g, b, simulation_draws(sc, seed, n + 1, dt)


def _chunk_tables(sc, specs, draws, piece, k0, k1, lever, dt) -> dict:
    """The sensor tables of the chunk (k0, k1] (the filter's mapping): the readings of the
    epochs inside it from the truth piece and the whole flight's draws (:func:`_sensor_draws`)."""
    events, (g_idx, g_err), (b_idx, b_err), reg = draws
    tables = {"gps": None, "baro": None}
    if g_idx is not None:
        a, b = _in(g_idx, k0, k1)
        tables["gps"] = gps_mod.gps_fixes(piece.t, piece.lat, piece.lon, piece.alt, piece.vel_n[:, 0],
                                          piece.vel_n[:, 1], piece.vel_n[:, 2], piece.quat_nb, lever, specs.gps, events,
                                          g_idx[a:b] - k0, tuple(e[a:b] if e is not None else None for e in g_err))
    if b_idx is not None:
        a, b = _in(b_idx, k0, k1)
        tables["baro"] = baro_mod.baro_readings(b_idx[a:b] * dt, piece.alt[b_idx[a:b] - k0], specs.baro,
                                                (b_err[0], b_err[1][a:b], b_err[2][a:b]))
    for name, (s, sec, idx, dr) in reg.items():  # the sensor registry's (measurements.registry)
        a, b = _in(idx, k0, k1)
        tables[name] = s.readings(sec, sc, piece, idx[a:b] - k0, dr[a:b])
    return tables


def _check_streamable(sc) -> None:
    """Refuse what a streamed run cannot chunk: a great-circle route, [vibration], [gnss]."""
    if hasattr(sc, "start"):
        raise ValueError("a streamed run takes a segment scenario (the truth of a great-circle route is not chunked)")
    if sc.vibration.enabled:  # sensors.vibration synthesises the whole record in the frequency domain
        raise ValueError("a streamed run takes no [vibration] (the vibration is drawn for the whole flight at once)")
    if getattr(sc, "gnss", None) is not None and sc.gnss.enabled:
        # the raw observations' draws are made on the whole epoch grid at once (sensors.gnss_raw.simulate_gnss),
        # not chunk by chunk yet: refused, rather than streaming the loose fixes of [gps] in its place
        from .config import ConfigError, where

        raise ConfigError(f"{where(sc.path or sc.name, 'gnss', 'enabled')}: true is not available in a streamed run "
                          "(the GNSS observations are simulated for the whole flight at once; run it unstreamed)")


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
    setup = filter_setup(cfg, specs.filter_imu, specs.filter_gps, specs.filter_baro, frame=frame)
    lay = setup.layout
    lever = np.asarray(sc.gps.lever_arm_m, float)
    out_rows = output_rows(n + 1, dt, decimate_s)
    keep = {k: [] for k in ("truth", "free", "aided", "sd", "est")}
    free_chunk = run_free_chunk if frame == "ned" else wander.run_free_chunk
    innov, nees, nees_t = [], [], []
    free_nav = free_prev = st = None
    chunks = 0
    clock("setup")
    for k0, piece in trajectory.generate_chunks(sc.initial, sc.segments, dt, chunk, extra=1):
        clock("truth")
        k1 = min(k0 + chunk, n)
        j = k1 - k0
        T = piece.t[:j + 1]
        out = imu.corrupt(piece.dtheta[:j], piece.dv[:j])
        th, dv = np.ascontiguousarray(out.dtheta), np.ascontiguousarray(out.dv)
        dts = np.full(j, dt)
        clock("imu")
        tables = _chunk_tables(sc, specs, draws, piece, k0, k1, lever, dt)
        clock("gps_baro")
        if st is None:  # the start of the run: the true state, the filter's drawn initial error
            nav0 = piece.nav_state(0)
            free_nav, free_prev = navframe.from_ned(nav0, frame), np.concatenate([th[0], dv[0]])
            st, setup = _start(setup, tables, T, th, dv, dts, initial_estimate(nav0, setup, rng["init"], frame))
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
               "aided": aided_summary(metrics.summarize(t, err_a), innov_df, setup, nees_a if len(nees_a) else None,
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
