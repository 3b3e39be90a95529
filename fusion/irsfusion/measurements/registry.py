"""The sensor registry: a sensor declared once, in its own module, and every part of the package
that handles sensors iterating over it.

The registry's lines are :data:`irsfusion.catalog.SENSORS` (name, module, the NIS / report
entries of a new sensor: importable without numerics); each names a module whose ``SENSOR`` is a
:class:`Sensor`, which this module resolves lazily. What a declaration carries, and who reads it:

    for_chunk, start   the filter's models of a chunk (:func:`chunk_models`, called by
                       :func:`irsfusion.navigator.chunk_measurements`): a sensor with its own
                       data table (``kind = "table"``) gets the chunk's rows of its table from
                       the filter's mapping of tables; one derived from the IMU stream
                       (``kind = "imu"``: ZUPT, NHC) gets the increments and carries its state
                       across chunks (``AidedState.carry``)
    enabled, key       whether the configured filter applies it, and the configuration key that
                       switches it on (the capability checks name it: :func:`check_frame`)
    frames             the navigation frames it is written for (``[nav] frame``)
    config             its ``[filter.<name>]`` dataclass (a registry-way sensor's filter settings,
                       carried by ``FilterConfig.sensors``: :func:`split_filter`)
    section            its scenario section ``[<name>]`` (simulation)
    epochs, draw,      its simulator in three pure parts: the IMU-grid samples of its readings
    readings           ``epochs(section, size, dt) -> idx``, its random errors for all of them
                       ``draw(section, m, rng) -> array`` (first axis: the readings), and the
                       readings of some epochs from a truth ``readings(section, sc, truth, idx,
                       draws) -> DataFrame`` (idx local to that truth): :func:`simulate_tables`
                       runs them on the whole truth, :mod:`irsfusion.streamsim` chunk by chunk
                       with the same draws (equal bit for bit); its random stream
                       (:func:`rng_for`) is a SeedSequence child keyed by the sensor's name, so a
                       new sensor never shifts the existing sensors' streams
    columns, load      the columns of its log table and its reader (run files: ``[logs] <name>``)
    (the covariance analysis, :func:`irsfusion.covariance.covariance_analysis`, takes every
    registry sensor's models from the same ``for_chunk`` on the truth: :func:`covariance_models`)
    states, start      its own state blocks (:class:`SensorState`: block, continuous dynamics F,
    _states            driving-noise intensity qc, initial covariance P0): ``states(setup, table)
                       -> (SensorState, ...)``, composed into the filter's layout by
                       :func:`compose_states` when its table is in the filter's mapping; a named
                       block of :mod:`irsfusion.state` (CLK, RB) keeps its compiled code, a
                       generic one (:func:`irsfusion.state.aux_block`) needs no package edit: its
                       F rides into the compiled loop as F_aux (errors.fill_aux) and the Van Loan
                       step discretizes it exactly; ``start_states(state, setup, table, t0) ->
                       (state, setup)`` the estimate / P0 of its states at the run's start after
                       ``aided_start`` (:func:`start_states`)
    sim_fields         a table-producing simulator on the scenario's fixed streams, for a sensor
                       whose readings are not one table of epochs: ``sim_fields(sc, truth, rng) ->
                       {SimData field: value}`` (rng: simulate.rng_streams; tight GNSS: ``gnss``,
                       ``gnss_clock`` and the loose receiver's ``gps`` fixes on its stream
                       ``gnss``): :func:`simulate_fields`
    replaces           the tables its own table replaces in the filter (tight GNSS: ``gps``, the
                       loose fixes), applied in :func:`irsfusion.navigator.chunk_measurements`
    from_sim           the filter's table of a simulation (``from_sim(sim) -> table or None``) when
                       it is not the simulated readings themselves (tight GNSS: its measurement on
                       the raw observations): :func:`sim_tables`
    innovations        regroups the filter's raw innovation records for the summary (``(raw) ->
                       raw``; tight GNSS: every satellite under ``gnss``), or None
    recover            its gate-health reset hook, or None (gated, never reset):
                       ``recover(tracker, resets, reset_cfg, res, at, ep, x, P, to_model, lay,
                       setup, marks) -> x``, called in the registry's order by
                       :func:`irsfusion.measurements.recovery.recover` at every epoch (``res``:
                       name -> Innovation of the epoch's updates, ``at``: name -> (model, j); a
                       compiled-path sensor's verdicts: ``at["baro"]`` = (the compiled loop's
                       baro record, the index of its last reading))

GPS and baro are registry sensors of kind ``"compiled"`` (:mod:`.gps_sensor`, :mod:`.baro_sensor`):
the filter builds their models itself (``for_chunk``, called by
:func:`irsfusion.navigator.chunk_measurements`, not by :func:`chunk_models`) and runs them on its
compiled paths (``fast_path``: the GPS fast path :func:`irsfusion.measurements.gps.gps_run` in
the NED frame, the baro inside :func:`irsfusion.filtercore.propagate`; the loop asks
:func:`fast_paths`); their sections are the scenario's own ``[gps]`` / ``[baro]``. What else
they declare, and who reads it:

    stream, simulate   the legacy random stream of simulate.STREAMS (``gps``, ``baro``) and the
                       whole-flight simulator on it (:func:`compiled_tables`, called by
                       :func:`irsfusion.simulate.simulate`): every output unchanged
    flight_draws,      the streamed simulator: the flight's draws at the start, each chunk's
    chunk_readings     readings from its truth piece (:func:`compiled_draws`,
                       :mod:`irsfusion.streamsim`), equal bit for bit to the whole simulation
    frame              its output table of a simulation (gps.csv, baro.csv: :func:`compiled_frames`)
    covariance         its models of the covariance analysis (:mod:`irsfusion.covariance`)
    load               its CSV log reader ``load(path, check_units)`` (run files: ``[logs] gps`` / ``baro``)
"""

from __future__ import annotations

import dataclasses
import importlib
import zlib
from typing import Callable

import numpy as np

__all__ = ["Sensor", "SensorState", "add_states", "compose_states", "start_states", "replaced", "sim_tables",
           "summary_innovations", "sensors", "sensor", "chunk_models", "start_carry", "check_frame", "split_filter",
           "filter_section", "scenario_section", "split_scenario", "rng_for", "simulate_tables", "table_sensors",
           "covariance_models", "sensor_frames", "STREAM_BRANCH", "log_sensors", "fast_paths", "compiled_sensors",
           "compiled_tables", "compiled_draws", "compiled_frames"]


@dataclasses.dataclass(frozen=True)
class Sensor:
    """One sensor's declaration (module docstring). ``for_chunk``: kind "table":
    ``(setup, t, table) -> [Measurement]`` (table: the chunk's rows, never None); kind "imu":
    ``(setup, carry, row0, dtheta, dv, dt) -> ([Measurement], carry)`` with ``start(setup, dt)
    -> carry``; kind "compiled" (GPS, baro): the filter's own call (their modules). ``enabled(cfg)`` on a ``scenario.FilterConfig``; ``key`` the configuration
    key naming it in errors (``filter.odometer.enabled``)."""

    name: str
    kind: str
    for_chunk: Callable
    enabled: Callable
    key: str
    start: Callable | None = None
    frames: tuple = ("ned",)
    config: type | None = None
    section: type | None = None
    epochs: Callable | None = None
    draw: Callable | None = None
    readings: Callable | None = None
    columns: tuple = ()
    load: Callable | None = None
    recover: Callable | None = None
    states: Callable | None = None
    start_states: Callable | None = None
    sim_fields: Callable | None = None
    replaces: tuple = ()
    from_sim: Callable | None = None
    innovations: Callable | None = None

    # GPS and baro (kind "compiled"): the filter builds their models itself and runs them on a
    # compiled path (below); their simulator keeps its legacy stream of simulate.STREAMS
    fast_path: str = ""  # the compiled routine its updates run on ("" none; the loop asks: :func:`fast_paths`)
    stream: str = ""  # its legacy random stream, a name of simulate.STREAMS ("" : rng_for(name))
    simulate: Callable | None = None  # whole flight: (sc, specs, truth, rng) -> DataFrame or None
    flight_draws: Callable | None = None  # streamed: (sc, specs, n, dt, rng) -> draws or None (no truth needed)
    chunk_readings: Callable | None = None  # streamed: (sc, specs, draws, piece, k0, k1, dt) -> the chunk's table
    frame: Callable | None = None  # its output table from a simulation: (sim) -> DataFrame or None
    covariance: Callable | None = None  # covariance analysis: (sc, cfg, setup, truth, spec, rows_of) -> its models
    # the gate-health tracker's names of the verdicts its compiled path records, in the path's block
    # order (GPS: position, velocity; baro: its fix), and what its recover hook does with epochs that
    # were all accepted with no streak open (the loop defers them): (tracker, t, vel_fix) -> None
    verdicts: tuple = ()
    quiet: Callable | None = None


@dataclasses.dataclass(frozen=True)
class SensorState:
    """One state block a sensor declares (``Sensor.states``): ``block`` a
    :class:`irsfusion.state.StateBlock` (a named one with compiled code, CLK / RB, or a generic
    :func:`irsfusion.state.aux_block`), ``qc`` (size,) the white driving-noise intensities
    (unit^2 / s; G = I on the block), ``p0`` the initial covariance (size, size) or its sigmas
    (size,), ``F`` (size, size) the block's continuous linear time-invariant dynamics dx/dt =
    F x + w: required for a generic block (clock [[0, 1], [0, 0]]; random walk or constant 0;
    first-order Gauss-Markov -1/tau: Brown & Hwang 4th ed. Sec. 2.9, 9.3), None for a named
    block (its F is the kernel's)."""

    block: object
    qc: object
    p0: object
    F: object = None

    def __post_init__(self):
        b = self.block
        k = b.size
        qc, p0 = np.asarray(self.qc, float), np.asarray(self.p0, float)
        if qc.shape != (k,) or not np.all(np.isfinite(qc)) or np.any(qc < 0):
            raise ValueError(f"state block {b.name}: qc must be {k} finite values >= 0, got {self.qc!r}")
        if p0.shape not in ((k,), (k, k)) or not np.all(np.isfinite(p0)):
            raise ValueError(f"state block {b.name}: p0 must be {k} sigmas or a {k} x {k} covariance, got {self.p0!r}")
        if b.aux:
            F = None if self.F is None else np.asarray(self.F, float)
            if F is None or F.shape != (k, k) or not np.all(np.isfinite(F)):
                raise ValueError(f"state block {b.name}: a generic block needs F, a finite {k} x {k} matrix")
        elif self.F is not None:
            raise ValueError(f"state block {b.name}: a named block's F is the compiled kernel's (give F=None)")

    @property
    def cov(self) -> np.ndarray:
        p0 = np.asarray(self.p0, float)
        return np.diag(p0 * p0) if p0.ndim == 1 else p0


_CACHE: dict = {}


def sensors() -> dict:
    """name -> :class:`Sensor` of every registry line (:data:`irsfusion.catalog.SENSORS`), in the
    filter's order."""
    from ..catalog import SENSORS

    key = tuple(SENSORS)
    if _CACHE.get("key") != key:
        out = {}
        for e in SENSORS:
            s = importlib.import_module(e.module).SENSOR
            if s.name != e.name:
                raise ValueError(f"catalog.SENSORS: {e.module}.SENSOR is named {s.name!r}, the line says {e.name!r}")
            out[e.name] = s
        _CACHE.clear()
        _CACHE.update(key=key, sensors=out)
    return _CACHE["sensors"]


def sensor(name: str) -> Sensor:
    return sensors()[name]


def fast_paths() -> dict:
    """name -> the compiled routine of the sensors whose updates run on a compiled path of the
    filter (``Sensor.fast_path``: GPS, baro)."""
    return {k: s.fast_path for k, s in sensors().items() if s.fast_path}


def on_path(routine: str):
    """The sensor whose updates run on the compiled routine ``routine`` (``Sensor.fast_path``,
    e.g. "irsfusion.measurements.gps.gps_run"), None when none does: the filter's loop asks by
    the routine it calls, not by a sensor's name."""
    for s in sensors().values():
        if s.fast_path == routine:
            return s
    return None


def compiled_sensors() -> dict:
    """The filter's own sensors (kind "compiled": GPS, baro), in the registry's order."""
    return {k: s for k, s in sensors().items() if s.kind == "compiled"}


def table_sensors() -> dict:
    """The registry's sensors with their own data table (the keys of the filter's mapping)."""
    return {k: s for k, s in sensors().items() if s.kind == "table"}


def log_sensors() -> dict:
    """The table sensors whose table is a log of readings (a ``load`` reader: run files' ``[logs]
    <name>``, ``run_logs(name=...)``, ``AidedFilter.update``); tight GNSS's table is its
    measurement object, made by :mod:`irsfusion.gnss.logtight` or ``from_sim``, not a log."""
    return {k: s for k, s in table_sensors().items() if s.load is not None}


# ---- the filter ------------------------------------------------------------------------------


def start_carry(setup, dt) -> tuple:
    """The start carry of the IMU-derived sensors, by name (``AidedState.carry``)."""
    return tuple((name, s.start(setup, dt)) for name, s in sensors().items() if s.kind == "imu")


def chunk_models(setup, carry: tuple, row0: int, t, dtheta, dv, dt, tables) -> tuple:
    """The registry's models of one chunk in the registry's order and the IMU-derived sensors'
    carry after it: an IMU-derived sensor every chunk (it reads its own keys from
    ``setup.cfg``), a table sensor when its table is in ``tables`` and the filter is configured
    for it (``enabled``)."""
    out = []
    carry = dict(carry)
    tables = tables or {}
    for name, s in sensors().items():
        if s.kind == "imu":
            ms, carry[name] = s.for_chunk(setup, carry.get(name), row0, dtheta, dv, dt)
            out += ms
        elif s.kind == "table" and tables.get(name) is not None and s.enabled(setup.cfg):
            out += s.for_chunk(setup, t, tables[name])
    return out, tuple(carry.items())  # (kind "compiled", GPS and baro: built by navigator.chunk_measurements)


def check_frame(cfg, frame: str, source, why: str | None = None) -> None:
    """Refuse a configured sensor the navigation frame does not have, as a ConfigError naming the
    source and the key (the one capability check of the registry's sensors); ``why`` the end of
    the message (default: the frame and the frames the sensor is written for)."""
    from ..config import ConfigError, where

    for s in sensors().values():
        if frame not in s.frames and s.enabled(cfg):
            table, _, key = s.key.rpartition(".")
            end = why or (f'with the navigation frame "{frame}" ([nav] frame or --frame; {s.name} is written for '
                          f'{", ".join(s.frames)}: use frame = "ned")')
            raise ConfigError(f"{where(source, table, key)}: true is not available {end}")


# ---- the sensors' own states ----------------------------------------------------------------


def active(setup, tables) -> dict:
    """name -> (Sensor, table) of the registry's table sensors the filter applies: the table in
    the mapping ``tables`` and ``enabled`` on the setup's configuration."""
    tables = tables or {}
    return {name: (s, tables[name]) for name, s in table_sensors().items()
            if tables.get(name) is not None and s.enabled(getattr(setup, "cfg", None))}


def replaced(setup, tables) -> dict:
    """``tables`` with the tables an applied sensor replaces (``Sensor.replaces``) set to None."""
    out = dict(tables or {})
    for s, _ in active(setup, out).values():
        for name in s.replaces:
            out[name] = None
    return out


def _noise_slices(lay) -> dict:
    """block name -> slice of its driving-noise inputs in the layout's W vector (state.layout_from_blocks's order)."""
    from ..state import NAV_NOISE

    out, i = {}, 0
    for name, size in NAV_NOISE:
        out[name] = slice(i, i + size)
        i += size
    for b in lay.blocks:
        if b.noise is not None:
            out[b.name] = slice(i, i + b.size)
            i += b.size
    return out


def add_states(setup, states):
    """The filter setup with the blocks of ``states`` (:class:`SensorState`) added: named blocks
    after the setup's named ones, generic ones at the end (the AUX region), P0 and qc of the
    existing states kept, the new ones' from their declarations, aux_F block-diagonal."""
    from ..state import layout_from_blocks

    states = tuple(states)
    if not states:
        return setup
    old = setup.layout
    new_blocks = tuple(st.block for st in states)
    lay = layout_from_blocks(tuple(b for b in old.blocks if not b.aux) + tuple(b for b in new_blocks if not b.aux) +
                             tuple(b for b in old.blocks if b.aux) + tuple(b for b in new_blocks if b.aux))
    m = np.concatenate([np.arange(lay.block(b.name).start, lay.block(b.name).stop) for b in old.blocks])
    p0 = np.zeros((lay.n, lay.n))
    p0[np.ix_(m, m)] = setup.p0
    qc = np.zeros(lay.n_noise)
    ws_old, ws = _noise_slices(old), _noise_slices(lay)
    for name, sl in ws_old.items():
        qc[ws[name]] = setup.qc[sl]
    dyn = {}
    if old.AUX is not None:
        a0 = old.AUX.start
        for b in old.blocks:
            if b.aux:
                sl = old.block(b.name)
                dyn[b.name] = setup.aux_F[sl.start - a0:sl.stop - a0, sl.start - a0:sl.stop - a0]
    for st in states:
        sl = lay.block(st.block.name)
        p0[sl, sl] = st.cov
        if st.block.noise is not None:
            qc[ws[st.block.name]] = np.asarray(st.qc, float)
        if st.block.aux:
            dyn[st.block.name] = np.asarray(st.F, float)
    aux_F = None
    if lay.AUX is not None:
        a0 = lay.AUX.start
        aux_F = np.zeros((lay.n - a0, lay.n - a0))
        for b in lay.blocks:
            if b.aux:
                sl = lay.block(b.name)
                aux_F[sl.start - a0:sl.stop - a0, sl.start - a0:sl.stop - a0] = dyn[b.name]
    return dataclasses.replace(setup, layout=lay, qc=qc, p0=p0, aux_F=aux_F)


def compose_states(setup, tables):
    """The filter setup with the state blocks of every applied registry sensor (:func:`active`)
    that declares ``states``, in the registry's order (the one place the layout takes a sensor's
    own states: tight GNSS's clock CLK and range biases RB, a user sensor's generic blocks)."""
    for s, table in active(setup, tables).values():
        if s.states is not None:
            setup = add_states(setup, s.states(setup, table))
    return setup


def start_states(state, setup, tables, t0):
    """(state, setup) at the run's start with every applied sensor's ``start_states`` (after
    ``navigator.aided_start``): its states' first estimate and their P0 from the first readings."""
    for s, table in active(setup, tables).values():
        if s.start_states is not None:
            state, setup = s.start_states(state, setup, table, t0)
    return state, setup


def sim_tables(sim) -> dict:
    """The filter's mapping of tables of a simulation: ``sim.tables`` and, for a sensor with
    ``from_sim``, the table it makes of the simulation (when not None)."""
    out = dict(sim.tables)
    for name, s in sensors().items():
        if s.from_sim is not None:
            t = s.from_sim(sim)
            if t is not None:
                out[name] = t
    return out


def summary_innovations(setup, tables, raw):
    """The raw innovation records regrouped by every applied sensor's ``innovations`` hook."""
    for s, _ in active(setup, tables).values():
        if s.innovations is not None:
            raw = s.innovations(raw)
    return raw


# ---- configuration ---------------------------------------------------------------------------


def split_filter(data, path=None, table: str = "filter"):
    """``[filter]``'s mapping without the registry sensors' sub-tables, and those as
    ``FilterConfig.sensors`` ((name, config), ...) validated by :func:`irsfusion.config.from_mapping`
    (errors name ``filter.<name>.<key>``)."""
    from ..config import from_mapping

    if not isinstance(data, dict):
        return data, ()
    rest, found = dict(data), []
    for name, s in sensors().items():
        if s.config is not None and name in rest:
            found.append((name, from_mapping(s.config, rest.pop(name), path, f"{table}.{name}")))
    return rest, tuple(found)


def filter_section(cfg, name: str):
    """The ``[filter.<name>]`` configuration of a registry sensor (its default when absent)."""
    for n, c in getattr(cfg, "sensors", ()) or ():
        if n == name:
            return c
    cls = sensor(name).config
    return cls() if cls is not None else None


def split_scenario(data, path=None):
    """A scenario mapping without the registry sensors' sections ``[<name>]``, and those as
    ``Scenario.sensors`` ((name, section), ...)."""
    from ..config import from_mapping

    rest, found = dict(data), []
    for name, s in sensors().items():
        if s.section is not None and name in rest:
            found.append((name, from_mapping(s.section, rest.pop(name), path, name)))
    return rest, tuple(found)


def scenario_section(sc, name: str):
    """A scenario's ``[<name>]`` section of a registry sensor, or None when it has none."""
    for n, c in getattr(sc, "sensors", ()) or ():
        if n == name:
            return c
    return None


# ---- simulation ------------------------------------------------------------------------------

# The registry sensors' random streams: SeedSequence(seed) child (STREAM_BRANCH, crc32(name)),
# disjoint from the fixed children 0..5 of simulate.STREAMS (imu, gps, baro, init, vibration, gnss) and
# from each other's, and independent of the registry's order or length: adding a sensor changes
# no other stream (numpy SeedSequence: a spawn key is a path in the tree of children).
STREAM_BRANCH = 1000


def rng_for(seed: int, name: str) -> np.random.Generator:
    """The random stream of registry sensor ``name`` for scenario seed ``seed``."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(STREAM_BRANCH, zlib.crc32(name.encode()))))


def simulated(sc) -> dict:
    """name -> (Sensor, section) of the registry sensors the scenario simulates (an enabled section)."""
    out = {}
    for name, s in sensors().items():
        sec = scenario_section(sc, name)
        if s.readings is not None and sec is not None and getattr(sec, "enabled", True):
            out[name] = (s, sec)
    return out


def simulation_draws(sc, seed: int, size: int, dt: float) -> dict:
    """name -> (Sensor, section, epochs, draws) of the simulated registry sensors on a uniform grid
    of ``size`` samples ``dt`` apart: everything random, drawn once for the whole flight."""
    out = {}
    for name, (s, sec) in simulated(sc).items():
        idx = np.asarray(s.epochs(sec, size, dt), np.int64)
        out[name] = (s, sec, idx, s.draw(sec, len(idx), rng_for(seed, name)))
    return out


def compiled_tables(sc, specs, truth, streams) -> dict:
    """name -> simulated table (or None) of the sensors with a whole-flight simulator on a legacy
    stream (GPS, baro: ``Sensor.simulate``), ``streams`` the generators of simulate.STREAMS."""
    return {name: s.simulate(sc, specs, truth, streams[s.stream])
            for name, s in sensors().items() if s.simulate is not None}


def compiled_draws(sc, specs, n: int, dt: float, streams) -> dict:
    """name -> (Sensor, draws) of the legacy-stream sensors of a streamed flight of n intervals
    (``Sensor.flight_draws``: everything random, drawn once for the whole flight; None draws:
    the sensor is not simulated), in the registry's order."""
    return {name: (s, s.flight_draws(sc, specs, n, dt, streams[s.stream]))
            for name, s in sensors().items() if s.flight_draws is not None}


def simulate_fields(sc, truth, rng) -> dict:
    """The SimData fields of the registry's table-producing simulators (``Sensor.sim_fields``), in
    the registry's order, each on the scenario's fixed streams ``rng`` (simulate.rng_streams)."""
    out = {}
    for s in sensors().values():
        if s.sim_fields is not None:
            out.update(s.sim_fields(sc, truth, rng))
    return out


def simulate_tables(sc, truth, seed: int) -> dict:
    """name -> simulated readings of every registry sensor with an enabled scenario section."""
    return {name: s.readings(sec, sc, truth, idx, draws)
            for name, (s, sec, idx, draws) in simulation_draws(sc, seed, len(truth.t), float(truth.dt)).items()}


def covariance_models(setup, truth, tables) -> list:
    """The registry sensors' models over the whole truth for the covariance analysis: the
    filter's own (:func:`chunk_models` as one chunk from the start carry), the IMU-derived ones
    on the truth's ideal increments, the table sensors on the epochs of ``tables`` (the
    scenario's simulated tables: only their times matter, H and R are evaluated at the truth)."""
    dt = np.full(truth.dv.shape[0], truth.dt)
    models, _ = chunk_models(setup, start_carry(setup, dt), 0, truth.t, truth.dtheta, truth.dv, dt, tables)
    return models


def compiled_frames(sim) -> dict:
    """The output tables of a simulation's GPS and baro (``gps.csv``, ``baro.csv``: their
    ``Sensor.frame``, the ones simulated), in the registry's order."""
    out = {}
    for name, s in sensors().items():
        if s.frame is not None:
            df = s.frame(sim)
            if df is not None:
                out[name] = df
    return out


def sensor_frames(sim) -> dict:
    """The output tables (``<name>.csv``) of a simulation's registry sensors, their log columns
    only (the one writer of them: compare, simulate, the API and the log export)."""
    sims = getattr(sim, "sensors", {}) or {}
    return {name: df[list(sensor(name).columns)] if sensor(name).columns else df for name, df in sims.items()}
