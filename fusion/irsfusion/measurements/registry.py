"""The sensor registry: a sensor declared once, in its own module, and every part of the package
that handles sensors iterating over it.

The registry's lines are :data:`irsfusion.catalog.SENSORS` (name, module, the NIS / report
entries of a new sensor: importable without numerics); each names a module whose ``SENSOR`` is a
:class:`Sensor`, which this module resolves lazily. A user's own declarations (a script outside
the package) join them for a scope only: :func:`extended` (``with registry.extended([SENSOR]):``;
the API's ``sensors=[...]``), checked by :func:`check_declaration`; :func:`sensors` is the
package's lines followed by the current scope's (a ContextVar: no module state changes). What a declaration carries, and who reads it:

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
    section            its scenario section ``[<name>]``, read by both scenario formats into
                       ``Scenario.sensors`` (:func:`split_scenario`; ``sc.section(name)``,
                       :class:`SensorSections`); ``section_off``: an absent one reads as its
                       disabled one (GPS, baro)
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
    simulate           a whole-flight simulator on the scenario's fixed streams, for a sensor whose
                       readings are not one table of epochs or that keeps a legacy stream:
                       ``simulate(sc, specs, truth, rng) -> {key: value}`` (rng: the generators
                       of simulate.rng_streams; specs: specs.Specs): a key naming a field of
                       simulate.SimData sets that field, any other is the simulated table of the
                       sensor of that name (``SimData.sensors``); GPS ``{"gps": fixes}`` on its
                       stream ``gps``, baro ``{"baro": readings}`` on ``baro``, tight GNSS
                       ``gnss``, ``gnss_clock`` and the loose receiver's ``gps`` fixes on its
                       stream ``gnss`` (later sensors' keys win: tight GNSS's fixes replace the
                       GPS ones): :func:`simulate_sensors`, the one registry loop of
                       :func:`irsfusion.simulate.simulate`
    replaces           the tables its own table replaces in the filter (tight GNSS: ``gps``, the
                       loose fixes), applied in :func:`irsfusion.navigator.chunk_measurements`
    from_sim           the filter's table of a simulation (``from_sim(sim) -> table or None``) when
                       it is not the simulated readings themselves (tight GNSS: its measurement on
                       the raw observations): :func:`sim_tables`
    innovations        regroups the filter's raw innovation records for the summary (``(raw) ->
                       raw``; tight GNSS: every satellite under ``gnss``), or None
    infos              the :class:`irsfusion.catalog.MeasurementInfo` of a user sensor's
                       measurements (title, phrase, dim, unit, components, summary key):
                       :func:`measurement_infos` (the package's, then the scope's) is read by
                       the Monte Carlo NIS statistics, the summaries and the report (a built-in
                       sensor's are its ``catalog.SENSORS`` line's ``infos``)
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
:func:`fast_paths`); their sections ``[gps]`` / ``[baro]`` are registry sections like any other
(``section``: ``GpsConfig``, ``BaroConfig``; ``section_off``: an absent one is read as a
disabled one). What else they declare, and who reads it:

    simulate           the whole-flight simulator on its legacy stream of simulate.STREAMS
                       (``gps``, ``baro``; above): every output unchanged
    load_spec          its spec reader ``load_spec(name_or_path, folder, key) -> spec``
                       (``[<name>] spec``, the belief ``[filter] <name>_spec``, or for a sensor
                       with a ``config``, ``[filter.<name>] spec``): the scenario's load-time
                       checks (rate against the IMU and the flight) and
                       :meth:`irsfusion.specs.Specs.from_scenario` (:func:`sensor_specs`: the
                       specs by name in ``Specs.sensors``, so a new sensor with a spec reader
                       needs no edit of specs.py); open to a user's sensor too (its section has
                       a field ``spec``; its spec checked to be a dataclass with a name and a
                       rate_hz: :func:`_read_spec`)
    check_section      the load-time checks of its section against the flight
                       ``(sc, section, spec, total_s) -> None`` raising ConfigError (GPS: the
                       outages against the fixes); a user's sensor's too (with ``load_spec``)
    domain_key         the keyword its spec is given to domain.check_flight / check_route as
                       (baro: ``baro_spec``, the ISA ceiling)
    stream, flight_    the streamed simulator: its legacy stream, the flight's draws at the
    draws, chunk_      start, each chunk's readings from its truth piece (:func:`compiled_draws`,
    readings           :mod:`irsfusion.streamsim`), equal bit for bit to the whole simulation
                       (tight GNSS declares them too, on its stream ``gnss``: its
                       ``chunk_readings`` returns a dict of tables, ``gps`` and ``gnss``, as
                       its ``simulate`` does for the whole flight)
    frame              its output table of a simulation (gps.csv, baro.csv: :func:`compiled_frames`)
    covariance         its models of the covariance analysis (:mod:`irsfusion.covariance`)
    load               its CSV log reader ``load(path, check_units)`` (run files: ``[logs] gps`` / ``baro``)
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import importlib
import zlib
from typing import Callable

import numpy as np

__all__ = ["Sensor", "SensorState", "extended", "extension", "check_declaration", "builtin_sensors", "check_table", "add_states", "compose_states", "start_states", "replaced", "sim_tables",
           "summary_innovations", "sensors", "sensor", "chunk_models", "start_carry", "check_frame", "split_filter",
           "filter_section", "scenario_section", "split_scenario", "rng_for", "simulate_tables", "table_sensors",
           "covariance_models", "sensor_frames", "STREAM_BRANCH", "log_sensors", "fast_paths", "compiled_sensors",
           "compiled_draws", "compiled_frames", "simulate_sensors", "SensorSections", "sensor_specs",
           "check_sections", "measurement_infos", "extension_infos"]


@dataclasses.dataclass(frozen=True)
class Sensor:
    """One sensor's declaration (module docstring). ``for_chunk``: kind "table":
    ``(setup, t, table) -> [Measurement]`` (table: the chunk's rows, never None); kind "imu":
    ``(setup, carry, row0, dtheta, dv, dt) -> ([Measurement], carry)`` with ``start(setup, dt)
    -> carry``; kind "compiled" (GPS, baro): ``(setup, t, table, **run) -> [Measurement]``
    with ``run`` the filter run's keywords (``lever_arm_b``, ``use_gps_velocity``: each takes
    those it needs), called by :func:`irsfusion.navigator.chunk_measurements` in the registry's order. ``enabled(cfg)`` on a ``scenario.FilterConfig``; ``key`` the configuration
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
    simulate: Callable | None = None  # whole flight: (sc, specs, truth, rng) -> {SimData field or table name: value}
    section_off: bool = False  # an absent [<name>] section reads as its disabled one (section(enabled=False))
    load_spec: Callable | None = None  # its spec reader (name_or_path, folder, key) -> spec ([<name>] spec)
    check_section: Callable | None = None  # load time: (sc, section, spec, total_s) -> None, or ConfigError
    domain_key: str = ""  # the keyword its spec goes to domain.check_flight / check_route as ("": none)
    replaces: tuple = ()
    from_sim: Callable | None = None
    # its run-file table [<name>] (recorded.runfile._run_sections): the dataclass of its keys (they
    # differ from the scenario section's: GPS sd, time_offset_s, ...), read only with its log
    # ([logs] <name>; a table without the log is a ConfigError) unless run_needs_log is False (GPS:
    # its log is the run file's required one); its spec through load_spec ([<name>] spec)
    run_section: type | None = None
    run_needs_log: bool = True
    innovations: Callable | None = None
    # the catalog.MeasurementInfo of each measurement it adds (innovations.csv ``sensor``): its
    # title, phrase, dimension, unit and components in the report's pages, the summaries' NIS
    # blocks and the Monte Carlo NIS table (:func:`measurement_infos`); a user's sensor's own
    infos: tuple = ()

    # GPS and baro (kind "compiled"): the filter builds their models itself and runs them on a
    # compiled path (below); their simulator keeps its legacy stream of simulate.STREAMS
    fast_path: str = ""  # the compiled routine its updates run on ("" none; the loop asks: :func:`fast_paths`)
    stream: str = ""  # its legacy random stream of the streamed simulator, a name of simulate.STREAMS
    flight_draws: Callable | None = None  # streamed: (sc, specs, n, dt, rng) -> draws or None (no truth needed)
    chunk_readings: Callable | None = None  # streamed: (sc, specs, draws, piece, k0, k1, dt) -> table or {name: table}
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

# The user's sensors of the current call (:func:`extended`): a ContextVar, so the extension is
# scoped to the ``with`` block (and to its thread / task: contextvars, PEP 567) and nothing of the
# module changes; its value is an immutable tuple of declarations.
_EXTENSION: contextvars.ContextVar = contextvars.ContextVar("irsfusion_sensor_extension", default=())


def sensors() -> dict:
    """name -> :class:`Sensor` of every registry line (:data:`irsfusion.catalog.SENSORS`), in the
    filter's order, then the user's sensors of the current :func:`extended` scope."""
    ext = _EXTENSION.get()
    base = builtin_sensors()
    if not ext:
        return base
    out = dict(base)
    out.update((s.name, s) for s in ext)
    return out


def measurement_infos() -> dict:
    """innovations.csv ``sensor`` -> :class:`irsfusion.catalog.MeasurementInfo` of every
    measurement the registry knows: the package's (:data:`irsfusion.catalog.MEASUREMENTS`, in the
    filter's order) then the ``infos`` of the user's sensors of the current :func:`extended` scope
    (:func:`extension_infos`). The report, the summaries' NIS blocks and the Monte Carlo NIS
    table read this, not the fixed catalog."""
    from ..catalog import MEASUREMENTS

    ext = extension_infos()
    if not ext:
        return MEASUREMENTS
    out = dict(MEASUREMENTS)
    out.update((m.name, m) for m in ext)
    return out


def extension_infos() -> tuple:
    """The MeasurementInfo of the user's sensors of the current :func:`extended` scope (their
    ``Sensor.infos``, in declaration order; () outside one)."""
    return tuple(m for s in _EXTENSION.get() for m in s.infos)


def extension() -> tuple:
    """The user's sensor declarations of the current :func:`extended` scope (() outside one)."""
    return _EXTENSION.get()


def builtin_sensors() -> dict:
    """name -> :class:`Sensor` of the package's registry lines (:data:`irsfusion.catalog.SENSORS`)."""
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


# ---- the user's sensors: a scoped extension of the registry ---------------------------------

# what a user's declaration may set (an allow-list: a Sensor field not named here, e.g. one added
# for the package's compiled sensors later, is refused for a user's sensor unless it keeps its
# default; tests/test_sensor_states.py checks that this list and _PACKAGE_ONLY partition the
# fields). Package-only: the compiled paths and legacy streams are the package's own GPS and baro
# (their code is in the compiled loop), simulate writes fixed SimData fields, and domain_key names
# a fixed keyword of domain.check_flight / check_route; a run-file table (run_section) is stored in
# the RunFile's fixed fields, which a user's hooks never see. A spec reader (load_spec,
# check_section) is open to a user's sensor: specs.Specs holds the specs by name and its spec is
# checked where it is read (_read_spec)
_USER_FIELDS = ("name", "kind", "for_chunk", "enabled", "key", "start", "frames", "config", "section", "epochs",
                "draw", "readings", "columns", "load", "recover", "states", "start_states", "section_off",
                "load_spec", "check_section", "replaces", "from_sim", "run_needs_log", "innovations", "infos")
_PACKAGE_ONLY = ("simulate", "domain_key", "run_section", "fast_path", "stream", "flight_draws", "chunk_readings",
                 "frame", "covariance", "verdicts", "quiet")


def _package_only_set(s: Sensor) -> list:
    """The fields of ``s`` outside :data:`_USER_FIELDS` that differ from their default, in the
    fields' order (a field without a default is always counted as set): what check_declaration
    refuses, so a field nobody listed is refused too."""
    out = []
    for f in dataclasses.fields(s):
        if f.name in _USER_FIELDS:
            continue
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        else:
            out.append(f.name)
            continue
        if getattr(s, f.name) != default:
            out.append(f.name)
    return out


def _reserved_names() -> dict:
    """name -> what it already is: the built-in sensors, their measurements (innovations.csv's
    ``sensor``), the scenario's / run file's top-level tables and ``[filter]``'s own keys."""
    from ..catalog import FILTER_KEYS, MEASUREMENTS, TOP_LEVEL_TABLES

    out = {k: "a key of [filter]" for k in FILTER_KEYS}
    out.update({k: "a top-level table of scenarios or run files" for k in TOP_LEVEL_TABLES})
    out.update({k: "a built-in measurement" for k in MEASUREMENTS})
    out.update({k: "a built-in sensor" for k in builtin_sensors()})
    return out


def check_declaration(decl) -> Sensor:
    """A user's sensor declaration (a :class:`Sensor`, or a module whose ``SENSOR`` is one)
    checked for :func:`extended`: a ConfigError naming the sensor and the field for a name taken
    by the package (a built-in sensor, measurement, scenario table or ``[filter]`` key), a kind
    other than "table" / "imu", a missing or non-callable hook, a simulator given in part, or a
    field only the package's compiled sensors may set."""
    from ..catalog import NAV_FRAME_NAMES
    from ..config import ConfigError

    s = getattr(decl, "SENSOR", decl) if not isinstance(decl, Sensor) else decl
    if not isinstance(s, Sensor):
        raise TypeError(f"sensors: expected irsfusion.measurements.registry.Sensor declarations (or modules with a "
                        f"SENSOR), got {decl!r} ({type(decl).__name__})")
    if not isinstance(s.name, str) or not s.name.isidentifier():
        raise ConfigError(f"sensor {s.name!r}: name must be an identifier (the key of its table, [<name>] and "
                          "[filter.<name>])")
    taken = _reserved_names().get(s.name)
    if taken:
        raise ConfigError(f"sensor {s.name!r}: name clashes with {taken} of the package; choose another name")
    what = f"sensor {s.name!r}"
    if s.kind not in ("table", "imu"):
        raise ConfigError(f"{what}: kind must be 'table' or 'imu' (a user's sensor), got {s.kind!r}")
    need = ["for_chunk", "enabled"] + (["start"] if s.kind == "imu" else [])
    for f in need + [f for f in ("states", "start_states", "epochs", "draw", "readings", "load", "recover",
                                 "from_sim", "innovations", "load_spec", "check_section") if getattr(s, f) is not None]:
        if not callable(getattr(s, f)):
            raise ConfigError(f"{what}: {f} must be a callable (the hook's signature: registry.Sensor), "
                              f"got {getattr(s, f)!r}")
    if not isinstance(s.key, str) or not s.key:
        raise ConfigError(f"{what}: key must name the configuration key that switches it on "
                          f"(e.g. 'filter.{s.name}.enabled'), got {s.key!r}")
    bad = _package_only_set(s)
    if bad:
        raise ConfigError(f"{what}: {bad[0]} is only for the package's compiled sensors (GPS, baro, tight GNSS)")
    sim = [f for f in ("section", "epochs", "draw", "readings") if getattr(s, f) is not None]
    if sim and len(sim) < 4:
        miss = sorted({"section", "epochs", "draw", "readings"} - set(sim))
        raise ConfigError(f"{what}: a simulated sensor needs section, epochs, draw and readings; missing "
                          f"{', '.join(miss)}")
    if s.start_states is not None and s.states is None:
        raise ConfigError(f"{what}: start_states without states (the blocks it starts)")
    if s.check_section is not None and s.load_spec is None:
        raise ConfigError(f"{what}: check_section without load_spec (the spec it checks the section against)")
    if s.load_spec is not None and not (dataclasses.is_dataclass(s.section) and "spec" in
                                        {f.name for f in dataclasses.fields(s.section)}):
        raise ConfigError(f"{what}: load_spec needs a section with a field spec (the [{s.name}] spec it reads)")
    for f in ("config", "section"):
        c = getattr(s, f)
        if c is not None and not (isinstance(c, type) and dataclasses.is_dataclass(c)):
            raise ConfigError(f"{what}: {f} must be a dataclass (its TOML table's keys), got {c!r}")
    if s.kind == "table" and (not s.columns or s.columns[0] != "t_s"):
        raise ConfigError(f"{what}: columns must name its table's columns, t_s first, got {s.columns!r}")
    bad = [f for f in s.frames if f not in NAV_FRAME_NAMES]
    if not s.frames or bad:
        raise ConfigError(f"{what}: frames must be among {', '.join(NAV_FRAME_NAMES)}, got {s.frames!r}")
    bad = [r for r in s.replaces if r not in builtin_sensors()]
    if bad:
        raise ConfigError(f"{what}: replaces {bad[0]!r}, not a built-in sensor")
    _check_infos(s, what)
    return s


def _check_infos(s: Sensor, what: str) -> None:
    """A user's ``Sensor.infos``: a tuple of catalog.MeasurementInfo, each named by a measurement
    that is not the package's, with a dimension >= 1, its components' count, and a unit with a
    column suffix (columns.unit_suffix); else a ConfigError naming the sensor and the entry."""
    from ..catalog import MEASUREMENTS, MeasurementInfo
    from ..columns import unit_suffix
    from ..config import ConfigError

    if not isinstance(s.infos, tuple):
        raise ConfigError(f"{what}: infos must be a tuple of irsfusion.catalog.MeasurementInfo, got {s.infos!r}")
    names = set()
    for k, m in enumerate(s.infos):
        at = f"{what}: infos[{k}]"
        if not isinstance(m, MeasurementInfo):
            raise ConfigError(f"{at}: expected an irsfusion.catalog.MeasurementInfo, got {m!r}")
        if not isinstance(m.name, str) or not m.name.isidentifier() or m.name in MEASUREMENTS or m.name in names:
            raise ConfigError(f"{at}: name {m.name!r} must be an identifier that is not a package measurement nor "
                              "repeated (its innovations.csv sensor, the Measurement's name)")
        names.add(m.name)
        if not isinstance(m.dim, int) or m.dim < 1 or len(m.components) != m.dim:
            raise ConfigError(f"{at}: dim must be an int >= 1 with one component name each, got dim {m.dim!r}, "
                              f"components {m.components!r}")
        try:
            unit_suffix(m.unit, m.name)
        except ValueError as exc:
            raise ConfigError(f"{at}: {exc}") from None
        if not isinstance(m.summary_key, str) or not m.summary_key.isidentifier():
            raise ConfigError(f"{at}: summary_key must be an identifier (summary.json's <key>_accepted), got "
                              f"{m.summary_key!r}")


@contextlib.contextmanager
def extended(declarations):
    """The registry with the user's sensors ``declarations`` (:class:`Sensor` objects, or modules
    with a ``SENSOR``; :func:`check_declaration`) added after the package's, for the ``with``
    block only: every part of the package that iterates the registry (scenario and run-file
    loading, simulation, the filter and its state layout, the streamed simulator, the covariance
    analysis, the writers) sees them inside it, and nothing outside it (after the block, or in
    another thread) does. Nested blocks add up; the same declaration twice counts once, two
    declarations of one name are a ConfigError. Yields the extended name -> Sensor mapping.

        with registry.extended([my_sensor.SENSOR]):
            res = pipeline.run_compare(load_scenario("my_scenario.toml"))

    :mod:`irsfusion.api` does this for the call given ``sensors=[...]``, and
    :func:`irsfusion.montecarlo.run_campaign` sends the current extension to its workers."""
    from ..config import ConfigError

    if declarations is None:
        declarations = ()
    elif isinstance(declarations, Sensor) or hasattr(declarations, "SENSOR"):
        declarations = (declarations,)
    elif isinstance(declarations, (str, bytes, dict)) or not hasattr(declarations, "__iter__"):
        raise TypeError(f"sensors: expected a list of Sensor declarations, got {declarations!r} "
                        f"({type(declarations).__name__})")
    now = list(_EXTENSION.get())
    for d in declarations:
        s = check_declaration(d)
        same = [o for o in now if o.name == s.name]
        if same and same[0] is not s and same[0] != s:
            raise ConfigError(f"sensor {s.name!r}: declared twice (two different declarations of one name)")
        if not same:
            now.append(s)
    seen = {}
    for s in now:  # one measurement, one record: a second user sensor's infos may not reuse a name
        for m in s.infos:
            if seen.setdefault(m.name, s.name) != s.name:
                raise ConfigError(f"sensor {s.name!r}: infos name the measurement {m.name!r} that sensor "
                                  f"{seen[m.name]!r} already describes")
    token = _EXTENSION.set(tuple(now))
    try:
        yield sensors()
    finally:
        _EXTENSION.reset(token)


def check_table(s: Sensor, table) -> None:
    """A user sensor's table in the filter's mapping: a DataFrame with its declared ``columns``
    (ValueError naming the sensor and the columns missing)."""
    if not s.columns or not hasattr(table, "columns"):
        return
    missing = [c for c in s.columns if c not in table.columns]
    if missing:
        raise ValueError(f"sensor {s.name!r}: its table is missing column(s) {', '.join(missing)} (the {s.name} "
                         f"table: {', '.join(s.columns)})")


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
    user = {u.name for u in _EXTENSION.get()}
    for name, s in sensors().items():
        if s.kind == "imu":
            ms, carry[name] = s.for_chunk(setup, carry.get(name), row0, dtheta, dv, dt)
            out += ms
        elif s.kind == "table" and tables.get(name) is not None and s.enabled(setup.cfg):
            if name in user:
                check_table(s, tables[name])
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
    own states: tight GNSS's clock CLK and range biases RB, a user sensor's generic blocks).
    A ``[filter.<name>]`` of a sensor the registry does not have (a user's, outside its
    :func:`extended` scope) is a ConfigError naming it, not silently dropped."""
    _check_declared("[filter.{}]", (n for n, _ in getattr(getattr(setup, "cfg", None), "sensors", ()) or ()))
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
    ``Scenario.sensors`` ((name, section), ...) in the registry's order, each validated by
    :func:`irsfusion.config.from_mapping` (errors name the file and ``<name>.<key>``); an absent
    section is not stored (``SensorSections.section``: None, or the disabled one of a sensor
    with ``section_off``: GPS, baro)."""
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


class SensorSections:
    """The registry sections of a scenario (``sensors``: ((name, section), ...)) for the scenario
    classes (:class:`irsfusion.scenario.Scenario`, :class:`irsfusion.scenario.RouteScenario`):
    :meth:`section` by name, ``replace`` taking a section by its sensor's name, and the read-only
    accessors ``gps`` / ``baro`` kept for the many callers that read ``sc.gps.lever_arm_m``."""

    def section(self, name: str):
        """``[<name>]``: the scenario's section, else (absent) the disabled one of a sensor with
        ``section_off`` (GPS, baro: ``section(enabled=False)``), else None."""
        sec = scenario_section(self, name)
        if sec is None and sensor(name).section_off:
            sec = sensor(name).section(enabled=False)
        return sec

    @property
    def gps(self):
        return self.section("gps")

    @property
    def baro(self):
        return self.section("baro")

    def replace(self, **kw):
        """The scenario with fields replaced; a registry sensor's name replaces its section
        (``sc.replace(gps=dataclasses.replace(sc.gps, outages=()))``; None removes it), the
        sections kept in the registry's order."""
        secs = {k: kw.pop(k) for k in list(kw) if k in sensors() and sensors()[k].section is not None}
        if secs:
            have = dict(kw.get("sensors", self.sensors))
            have.update(secs)
            kw["sensors"] = tuple((n, have[n]) for n in sensors() if have.get(n) is not None)
        return dataclasses.replace(self, **kw)


def sensor_specs(sc, cfg=None) -> dict:
    """name -> (simulating spec, the filter's belief) of every registry sensor with a spec reader
    (``load_spec``: GPS, baro): ``[<name>] spec`` when its section is enabled (else None), the
    belief ``[filter] <name>_spec`` of ``cfg`` (default the scenario's) when set, else the
    simulating spec; errors name the file and the key."""
    cfg = sc.filter if cfg is None else cfg
    out = {}
    for name, s in sensors().items():
        if s.load_spec is None:
            continue
        sec = sc.section(name)
        spec = _read_spec(s, sec.spec, sc.path, f"{name}.spec") if _on(sec) else None
        belief, key = getattr(cfg, f"{name}_spec", None), f"filter.{name}_spec"
        if not belief and s.config is not None:  # a registry-way sensor: [filter.<name>] spec, when it has one
            belief, key = getattr(filter_section(cfg, name), "spec", None), f"filter.{name}.spec"
        out[name] = (spec, _read_spec(s, belief, sc.path, key) if belief else spec)
    return out


def _on(sec) -> bool:
    """Whether a sensor's scenario section is there and enabled (no ``enabled`` field: on)."""
    return sec is not None and getattr(sec, "enabled", True)


def _read_spec(s, value, path, key):
    """Sensor ``s``'s spec ``value`` (a preset name or spec file) read by its ``load_spec``; a user's
    sensor's (:func:`extended`) checked to be what the registry reads of it: a dataclass (summary.json's ``specs``) with a ``name`` and
    a ``rate_hz`` > 0 (:func:`check_sections`); else a ConfigError naming the file and ``key``."""
    from ..config import ConfigError, where

    spec = s.load_spec(value, path, key)
    if not any(e is s for e in _EXTENSION.get()):
        return spec  # a package sensor's reader (GPS, baro): its own checks, messages unchanged
    rate = getattr(spec, "rate_hz", None)
    if not (dataclasses.is_dataclass(spec) and not isinstance(spec, type) and isinstance(getattr(spec, "name", None), str)
            and isinstance(rate, (int, float)) and not isinstance(rate, bool) and np.isfinite(rate) and rate > 0):
        sec, _, k = key.rpartition(".")
        raise ConfigError(f"{where(path, sec, k)}: {s.name}'s load_spec gave {spec!r}, not a spec (a dataclass "
                          "with a name and a finite rate_hz > 0)")
    return spec


def check_sections(sc) -> dict:
    """The load-time checks of the registry sensors with a spec reader and an enabled section:
    the spec read (a bad one reported against the scenario), its rate against the IMU rate and
    the flight, and the sensor's own ``check_section``. Returns ``domain_key`` -> spec for the
    flight's domain check (domain.check_flight / check_route: the baro's ISA ceiling)."""
    from ..config import ConfigError, where

    path, total, domain = sc.path, sc.duration_s, {}
    for name, s in sensors().items():
        sec = sc.section(name) if s.load_spec is not None else None
        if not _on(sec):
            continue
        spec = _read_spec(s, sec.spec, path, f"{name}.spec")
        if spec.rate_hz > sc.imu.rate_hz * (1 + 1e-9):
            raise ConfigError(f"{where(path, name, 'spec')}: {spec.name} rate_hz = {spec.rate_hz:g} Hz is above the IMU "
                              f"rate imu.rate_hz = {sc.imu.rate_hz:g} Hz (a {name} sample is taken on the IMU grid)")
        if spec.rate_hz * total < 1.0 - 1e-9:
            raise ConfigError(f"{where(path, name, 'spec')}: {spec.name} rate_hz = {spec.rate_hz:g} Hz gives no sample in "
                              f"the {total:g} s flight (the first comes 1/rate_hz = {1 / spec.rate_hz:g} s after the start)")
        if s.check_section is not None:
            s.check_section(sc, sec, spec, total)
        if s.domain_key:
            domain[s.domain_key] = spec
    return domain


# ---- simulation ------------------------------------------------------------------------------

# The registry sensors' random streams: SeedSequence(seed) child (STREAM_BRANCH, crc32(name)),
# disjoint from the fixed children 0..5 of simulate.STREAMS (imu, gps, baro, init, vibration, gnss) and
# from each other's, and independent of the registry's order or length: adding a sensor changes
# no other stream (numpy SeedSequence: a spawn key is a path in the tree of children).
STREAM_BRANCH = 1000


def rng_for(seed: int, name: str) -> np.random.Generator:
    """The random stream of registry sensor ``name`` for scenario seed ``seed``."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(STREAM_BRANCH, zlib.crc32(name.encode()))))


def _check_declared(what: str, names) -> None:
    """Every name a registry sensor (a user's section met outside its scope: a ConfigError)."""
    from ..config import ConfigError

    known = sensors()
    for n in names:
        if n not in known:
            raise ConfigError(f"{what.format(n)}: no sensor {n!r} in the registry (a sensor of your own: pass its "
                              "declaration with sensors=[...] or registry.extended, as when the scenario was loaded)")


def simulated(sc) -> dict:
    """name -> (Sensor, section) of the registry sensors the scenario simulates (an enabled section;
    a section of a sensor the registry does not have is a ConfigError naming it)."""
    _check_declared("[{}]", (n for n, _ in getattr(sc, "sensors", ()) or ()))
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


def compiled_draws(sc, specs, n: int, dt: float, streams) -> dict:
    """name -> (Sensor, draws) of the legacy-stream sensors of a streamed flight of n intervals
    (``Sensor.flight_draws``: everything random, drawn once for the whole flight; None draws:
    the sensor is not simulated), in the registry's order."""
    return {name: (s, s.flight_draws(sc, specs, n, dt, streams[s.stream]))
            for name, s in sensors().items() if s.flight_draws is not None}


def simulate_sensors(sc, specs, truth, streams, seed: int) -> dict:
    """Every registry sensor's simulation of a whole truth, in one loop in the registry's order:
    a sensor's ``simulate`` hook on the scenario's fixed streams ``streams``
    (simulate.rng_streams: GPS and baro on their legacy streams, tight GNSS on ``gnss``), or its
    ``epochs`` / ``draw`` / ``readings`` on its own stream (:func:`rng_for`) when the scenario
    has an enabled section. Returns {key: value}: a SimData field (``gnss``, ``gnss_clock``) or
    a sensor's table by name (None: not simulated); a later sensor's key wins."""
    draws = simulation_draws(sc, seed, len(truth.t), float(truth.dt))
    out = {}
    for name, s in sensors().items():
        if s.simulate is not None:
            out.update(s.simulate(sc, specs, truth, streams))
        elif name in draws:
            _, sec, idx, d = draws[name]
            out[name] = s.readings(sec, sc, truth, idx, d)
    for s in _EXTENSION.get():
        if out.get(s.name) is not None:
            check_table(s, out[s.name])  # a user simulator's readings in its declared columns
    return out


def simulate_tables(sc, truth, seed: int) -> dict:
    """name -> simulated readings of every registry sensor with an enabled scenario section."""
    out = {name: s.readings(sec, sc, truth, idx, draws)
           for name, (s, sec, idx, draws) in simulation_draws(sc, seed, len(truth.t), float(truth.dt)).items()}
    for s in _EXTENSION.get():
        if s.name in out:
            check_table(s, out[s.name])  # a user simulator's readings in its declared columns
    return out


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
    """The output tables (``<name>.csv``) of a simulation's registry sensors without a ``frame``
    of their own, their log columns only (the one writer of them: compare, simulate, the API and
    the log export)."""
    sims = getattr(sim, "sensors", {}) or {}
    return {name: df[list(sensor(name).columns)] if sensor(name).columns else df for name, df in sims.items()
            if df is not None and sensor(name).frame is None}  # GPS, baro: their own frame (compiled_frames)
