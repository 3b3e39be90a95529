"""GPS (loose position and velocity fixes) declared in the sensor registry
(:mod:`irsfusion.measurements.registry`): what the filter, the simulation, the streamed
simulation, the writers and the gate-health loop ask of it.

GPS is the filter's own sensor (kind ``"compiled"``): its models are built by the frame's
``gps_for_chunk`` (:mod:`irsfusion.measurements.gps`, :mod:`irsfusion.measurements.wander`) and
its NED updates run on the compiled fast path :func:`irsfusion.measurements.gps.gps_run`
(``fast_path``); its scenario section ``[gps]`` is a registry section (:class:`GpsConfig`: spec,
lever arm, outages, jumps, outliers; an absent one is a disabled one), its spec
:func:`irsfusion.sensors.gps.load_gps_spec` (``[gps] spec``, ``[filter] gps_spec``), its filter
settings the ``gps_*`` keys of ``[filter]``, its log ``[logs] gps`` / ``gnss`` of a run file
(:mod:`irsfusion.recorded`), its table ``gps.csv`` (t_s, lat_deg, lon_deg, alt_m, + vn/ve/vd_mps).
Its simulator draws from the legacy stream ``simulate.STREAMS["gps"]`` in the order of
:func:`irsfusion.sensors.gps.simulate_gps` (white position, Gauss-Markov position, white
velocity on the full epoch grid), so every output is unchanged by the registry.

Gate health (:func:`recover`): PX4 EKF2 / ArduPilot EKF3 practice, the physics in
:mod:`irsfusion.measurements.recovery` (the streak, the diffuse prior, the heading and tilt
evidence, the TRIAD re-levelling: :func:`irsfusion.measurements.recovery.gps_reset`).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..columns import GPS_COLUMNS
from .registry import Sensor

__all__ = ["SENSOR", "GpsConfig", "GpsSection", "GPS_SD_CHOICES", "recover"]


@dataclasses.dataclass(frozen=True)
class GpsConfig:
    """Scenario section ``[gps]`` (also ``irsfusion.scenario.GpsConfig``)."""

    spec: str = "gps_sps"
    lever_arm_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # antenna in body FRD axes
    outages: tuple[tuple[float, float], ...] = ()  # (start_s, duration_s)
    jumps: tuple[tuple[float, float, float, float], ...] = ()  # (t_s, dN_m, dE_m, dD_m) step
    outliers: tuple[tuple[float, float, float, float], ...] = ()  # single epoch (t_s, dN, dE, dD)
    enabled: bool = True

    def validate(self):
        from ..checks import check_lever_arm

        check_lever_arm(self.lever_arm_m)
        for i, (s, d) in enumerate(self.outages):
            if s < 0 or d <= 0:
                raise ValueError(f"outages[{i}]: start_s must be >= 0 and duration_s > 0, got {[s, d]}")


@dataclasses.dataclass(frozen=True)
class GpsSection:
    """Run-file table ``[gps]`` (``run_section``; also ``irsfusion.recorded.runfile.GpsSection``):
    the recorded fixes' spec, antenna lever arm, time offset and screening."""

    spec: str = "gps_sps"
    lever_arm_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    time_offset_s: float = 0.0
    sd: str = "auto"  # position noise per fix: "auto" | "log" | "spec" (GPS_SD_CHOICES)
    max_sd_m: float = 100.0  # a fix reporting a larger sd (or a placeholder, 0, negative) is missing
    lag_warn_s: float = 0.1  # warn when the velocity innovations show a GPS time-tag lag above this
    quality_accept: tuple[int, ...] | None = None  # the quality-flag values kept (None: every fix)
    drop_held: bool = True  # drop a fix that repeats the previous one exactly (a held output)
    # when the logged velocity is the fix interval's mean (p_k - p_{k-1}) / dt, late by dt / 2: "interval" moves it
    # onto the tag (causal), "interval_centred" too (with the next fix); "tag": as logged (sensors/gps_velocity_timing)
    velocity_timing: str = "tag"

    def validate(self):
        for k in ("max_sd_m", "lag_warn_s"):
            if not (math.isfinite(getattr(self, k)) and getattr(self, k) > 0):
                raise ValueError(f"{k} must be a finite number > 0, got {getattr(self, k)}")
        if self.quality_accept is not None and not self.quality_accept:
            raise ValueError("quality_accept: an empty list would drop every fix; remove the key to keep them all")
        if self.sd not in GPS_SD_CHOICES:
            raise ValueError(f"sd: expected one of {', '.join(repr(c) for c in GPS_SD_CHOICES)}, got {self.sd!r}")
        from ..sensors.gps_velocity_timing import VELOCITY_TIMINGS

        if self.velocity_timing not in VELOCITY_TIMINGS:
            raise ValueError(f"velocity_timing: expected one of {', '.join(repr(c) for c in VELOCITY_TIMINGS)}, "
                             f"got {self.velocity_timing!r}")
        from ..checks import check_lever_arm

        check_lever_arm(self.lever_arm_m)


# [gps] sd: where the filter takes a fix's position noise from. "log": the fix's own
# sd_north_m/sd_east_m/sd_down_m columns (KF-GINS sigma columns), required; "spec": the [gps]
# spec's sigmas, the columns ignored; "auto": the columns when the log carries them, else the spec.
GPS_SD_CHOICES = ("auto", "log", "spec")


def check_section(sc, sec, spec, total):
    """Load time: every outage inside the flight, not the whole flight, and a fix left
    (ConfigError naming the file and ``gps.outages``)."""
    from ..config import ConfigError, where

    path, rate = sc.path, spec.rate_hz
    n_epochs = int(np.floor(total * rate + 1e-9))  # epochs k / rate, k = 1..n_epochs (no array: a 1e12-s
    for i, (start, dur) in enumerate(sec.outages):  # flight is refused by the memory estimate, issue 27)
        if start >= total:
            raise ConfigError(f"{where(path, 'gps', 'outages')}[{i}]: starts at {start:g} s, at or after the end of the "
                              f"{total:g} s flight")
        if start <= 1.0 / rate and start + dur >= total:
            raise ConfigError(f"{where(path, 'gps', 'outages')}[{i}]: {start:g}..{start + dur:g} s covers the whole "
                              f"{total:g} s flight (no GPS fix left; set [gps] enabled = false for a free-inertial run)")
    if not _epoch_left(n_epochs, rate, sec.outages):
        raise ConfigError(f"{where(path, 'gps', 'outages')}: the outages remove every GPS fix of the {total:g} s flight")


def _epoch_left(n_epochs: int, rate: float, outages) -> bool:
    """Whether a GPS epoch k / rate (k = 1..n_epochs) lies outside every outage window
    start <= t < start + duration (gps.GpsEvents), found by walking the sorted windows."""
    k = 1  # the first epoch not yet known to be inside a window
    for start, dur in sorted(outages):
        if k > n_epochs:
            break
        if k / rate < start:
            return True
        k = max(k, int(np.ceil((start + dur) * rate - 1e-9)))  # the first epoch at or after the window's end
        while k / rate < start + dur:
            k += 1
    return k <= n_epochs


def _load_spec(name, folder, key):
    from ..sensors.gps import load_gps_spec

    return load_gps_spec(name, folder, key)


def for_chunk(setup, t, table, lever_arm_b=(0.0, 0.0, 0.0), use_gps_velocity=True):
    """The frame's GPS position and velocity models of a chunk (``FrameParts.gps_for_chunk``):
    [position] or [position, velocity] (the run's keywords: navigator.chunk_measurements)."""
    pos, vel = setup.frame_parts.gps_for_chunk(setup, t, table, lever_arm_b, use_gps_velocity)
    return [pos] + ([vel] if vel is not None else [])


VERDICTS = ("gps_pos", "gps_vel")  # the tracker's names of the position and velocity verdicts
VEL_FIX = "gps_vel_fix"  # the tracker's carried last velocity fix (t, vn, ve, vd), for the GPS acceleration


def quiet(tracker, t, vel_fix):
    """What :func:`recover` does for epochs all accepted with no streak open, for the last of
    them (the loop defers them: navigator._ChunkLoop.flush_quiet): the time of the last position
    fix t (or None), and vel_fix = (t, v (3,)) the last velocity fix (or None)."""
    if t is not None:
        tracker.accepted(VERDICTS[0], t)
    if vel_fix is not None:
        tracker.accepted(VERDICTS[1], vel_fix[0])
        tracker.s[VEL_FIX] = (float(vel_fix[0]), *map(float, vel_fix[1]))


def recover(tracker, resets, cfg, res, at, ep, x, P, to_model, lay, setup, marks):
    """GPS's gate-health step of an epoch (:mod:`irsfusion.measurements.recovery` module
    docstring): the velocity fix carried for the GPS acceleration, the position and velocity
    verdicts into their streaks, the reset when one has lasted ``[filter.reset] gps_after_s``
    (a velocity streak only while the positions pass). Returns x with the reset's correction."""
    from .recovery import gps_reset

    t = float(ep.t)
    a_n = None  # the GPS acceleration (NED) from this and the previous velocity fix (carried)
    pos, vel = VERDICTS
    if vel in at:
        m, j = at[vel]
        v = np.asarray(m.vel[j], float)
        prev_fix = tracker.s.get(VEL_FIX)
        if prev_fix is not None and 0.0 < t - prev_fix[0] <= 2.0:
            a_n = (v - np.asarray(prev_fix[1:])) / (t - prev_fix[0])  # velocity differencing (Groves Sec. 9.4.2)
        tracker.s[VEL_FIX] = (t, *map(float, v))
    due = {}
    for name in VERDICTS:
        if name in res:
            due[name] = tracker.update(name, t, res[name].accepted, cfg.gps_after_s)
    if due.get(pos) or (due.get(vel) and res[pos].accepted):
        x = gps_reset(pos if due.get(pos) else vel, tracker, resets, cfg, at, ep, x, P, to_model, lay, setup, marks,
                      a_n)
    return x


def simulate(sc, specs, truth, rng):
    """The registry's ``simulate`` hook: ``{"gps": the scenario's fixes over a whole truth}``
    (:func:`irsfusion.sensors.gps.simulate_gps` on the legacy stream ``rng["gps"]``), None
    without a GPS spec ([gps] enabled = false)."""
    if specs.gps is None:
        return {"gps": None}
    from ..sensors import gps as gps_mod

    events = gps_mod.GpsEvents(outages=sc.gps.outages, jumps=sc.gps.jumps, outliers=sc.gps.outliers)
    return {"gps": gps_mod.simulate_gps(truth.t, truth.lat, truth.lon, truth.alt, truth.vel_n[:, 0], truth.vel_n[:, 1],
                                        truth.vel_n[:, 2], truth.quat_nb, np.asarray(sc.gps.lever_arm_m), specs.gps,
                                        events, rng["gps"])}


def flight_draws(sc, specs, n, dt, rng):
    """A streamed flight of n intervals: (events, epochs, errors) drawn for the whole flight
    (:func:`irsfusion.sensors.gps.gps_errors`: no truth needed), None without a GPS spec."""
    if specs.gps is None:
        return None
    from ..sensors import gps as gps_mod

    events = gps_mod.GpsEvents(outages=sc.gps.outages, jumps=sc.gps.jumps, outliers=sc.gps.outliers)
    specs.gps.validate()
    events.validate()
    idx = gps_mod.grid_epoch_indices(n + 1, dt, specs.gps.rate_hz)
    return events, idx, gps_mod.gps_errors(idx * dt, specs.gps, events, rng)


def chunk_readings(sc, specs, draws, piece, k0, k1, dt):
    """The fixes of the chunk (k0, k1] from its truth piece and the flight's draws
    (:func:`irsfusion.sensors.gps.gps_fixes`)."""
    from ..sensors import gps as gps_mod

    events, idx, err = draws
    a, b = np.searchsorted(idx, k0, side="right"), np.searchsorted(idx, k1, side="right")
    return gps_mod.gps_fixes(piece.t, piece.lat, piece.lon, piece.alt, piece.vel_n[:, 0], piece.vel_n[:, 1],
                             piece.vel_n[:, 2], piece.quat_nb, np.asarray(sc.gps.lever_arm_m, float), specs.gps, events,
                             idx[a:b] - k0, tuple(e[a:b] if e is not None else None for e in err))


def covariance(sc, cfg, setup, tr, spec, rows_of):
    """The covariance analysis's GPS models on truth ``tr`` (:mod:`irsfusion.covariance`): position
    (and velocity) at the epochs the simulation delivers (outages removed), the truth as the fix
    (only H and R matter); the wander frame's own rows; [] without a GPS spec. ``rows_of(t, t_ep)``
    the truth rows of the epochs."""
    from ..sensors import gps as gps_mod
    from .gps import GpsPosition, GpsVelocity

    lay = setup.layout
    lever = np.asarray(sc.gps.lever_arm_m, float)
    models = []
    if spec is None:
        return models
    g_t = tr.t[gps_mod.epoch_indices(tr.t, spec.rate_hz)]
    keep = np.ones(len(g_t), bool)
    for start, dur in sc.gps.outages:
        keep &= ~((g_t >= start) & (g_t < start + dur))
    g_rows = rows_of(tr.t, g_t[keep])
    models.append(GpsPosition(lay, lever, setup.gps_sigma_ne, setup.gps_sigma_d, setup.noise.gps_tau, g_rows,
                              tr.lat[g_rows], tr.lon[g_rows], tr.alt[g_rows]))
    if cfg.gps_velocity and spec.velocity:
        models.append(GpsVelocity(lay, lever, setup.gps_vel_sigma, g_rows, tr.vel_n[g_rows]))
    if setup.frame_parts.name != "ned":  # the frame's own rows (measurements.wander: the same data)
        from .wander import WanderGpsPosition, WanderGpsVelocity

        for i, cls in enumerate((WanderGpsPosition, WanderGpsVelocity)[:len(models)]):
            m = cls.__new__(cls)
            m.__dict__.update(models[i].__dict__)
            models[i] = m
    return models


def load(path, check_units=True):
    """A GPS log of a run file's ``[logs] gps`` (CSV: :func:`irsfusion.logs.tables.load_gps`; a
    column it does not know is ignored: receivers write more)."""
    from ..logs.tables import load_gps

    return load_gps(path, check_units=check_units, ignore_extra=True)


def frame(sim):
    """gps.csv of a simulation (its fixes as simulated, or the [gnss] receiver's least-squares fixes)."""
    return sim.gps


SENSOR = Sensor("gps", "compiled", for_chunk, lambda cfg: True, "gps.enabled", frames=("ned", "wander"),
                section=GpsConfig, section_off=True, load_spec=_load_spec, check_section=check_section,
                columns=GPS_COLUMNS, recover=recover,
                fast_path="irsfusion.measurements.gps.gps_run", stream="gps", simulate=simulate,
                flight_draws=flight_draws, chunk_readings=chunk_readings, frame=frame,
                covariance=covariance, load=load, verdicts=VERDICTS, quiet=quiet, run_section=GpsSection,
                run_needs_log=False)
