"""Scenario -> truth, IMU (ideal and with errors), GPS and baro: the simulation pipeline.

Randomness (:func:`rng_streams`): one ``numpy.random.SeedSequence(seed)`` gives each named
stream its own child (``STREAMS``: imu, gps, baro, init -- the aided filter's initial-error
draw -- and vibration, the road vibration and shocks of ``[vibration]``), so that changing one sensor's spec does not change another's noise, and a new sensor
gets a new child index instead of silently sharing one. The sensor registry's sensors
(:mod:`irsfusion.measurements.registry`: e.g. the magnetometer) draw from their own streams,
keyed by name (``registry.rng_for``), which no other stream shares and no new sensor shifts.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from . import trajectory
from .scenario import Scenario
from .sensors import imu as imu_mod
from .specs import Specs

__all__ = ["STREAMS", "SimData", "rng_streams", "simulate"]

# SeedSequence child index of each named random stream. Never renumber: the indices are the
# reproducibility contract (run i of a campaign = ``compare --seed S+i``); append a new name
# with the next index. Child i of SeedSequence(seed) does not depend on how many are spawned.
STREAMS = {"imu": 0, "gps": 1, "baro": 2, "init": 3, "vibration": 4, "gnss": 5}  # gnss: [gnss] raw observations


def rng_streams(seed: int) -> dict[str, np.random.Generator]:
    """One independent generator per name of :data:`STREAMS`: child ``STREAMS[name]`` of
    ``SeedSequence(seed)`` (equal to ``SeedSequence(seed).spawn(n)[i]`` for any n > i)."""
    return {name: np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(i,))) for name, i in STREAMS.items()}


@dataclasses.dataclass(frozen=True)
class SimData:
    scenario: Scenario
    seed: int
    truth: trajectory.Truth
    specs: Specs  # simulating and filter-belief specs, resolved once
    imu: object  # imu_mod.ImuOutput: dtheta, dv with errors and the applied error truth
    gnss: object | None = None  # DataFrame of raw observations ([gnss]; sensors.gnss_raw), None without
    gnss_clock: object | None = None  # the true receiver clock at every [gnss] epoch (t_s, clock_bias_m, clock_drift_mps)
    # the registry's simulated tables, name -> DataFrame (GPS, baro, odometer, mag, ...; a sensor not
    # simulated has none): measurements.registry.simulate_sensors
    sensors: dict = dataclasses.field(default_factory=dict)

    @property
    def tables(self) -> dict:
        """The filter's mapping of sensor tables (``navigator.run_aided_chunk(tables=...)``)."""
        return dict(self.sensors)

    @property
    def gps(self):
        """The GPS fixes (DataFrame) or None: read-only, ``sensors["gps"]`` (kept for its many readers)."""
        return self.sensors.get("gps")

    @property
    def baro(self):
        """The baro readings (DataFrame) or None: read-only, ``sensors["baro"]``."""
        return self.sensors.get("baro")

    def replace(self, **kw) -> "SimData":
        """The simulation with fields replaced; a registry sensor's name replaces its table
        (``sim.replace(gps=fixes)``)."""
        from .measurements.registry import sensors

        tabs = {k: kw.pop(k) for k in list(kw) if k in sensors()}
        if tabs:
            kw["sensors"] = {**kw.get("sensors", self.sensors), **tabs}
        return dataclasses.replace(self, **kw)

    def __repr__(self) -> str:  # one line: the arrays and tables are the content, not the name
        n = len(self.truth.t)
        more = "".join(f", {len(v)} {k} readings" for k, v in self.sensors.items())
        return f"SimData({self.scenario.name!r}, seed {self.seed}: {n} IMU samples{more})"

    @property
    def imu_spec(self):
        return self.specs.imu

    @property
    def gps_spec(self):
        return self.specs.gps

    @property
    def baro_spec(self):
        return self.specs.baro

    @property
    def dt(self) -> np.ndarray:
        return np.full(self.truth.dv.shape[0], self.truth.dt)

    def nav0(self) -> np.ndarray:
        """True initial navigation state [lat, lon, alt, vN, vE, vD, quat_nb]."""
        return self.truth.nav_state(0)


def simulate(sc: Scenario, seed: int | None = None, imu_spec=None, truth=None, specs: Specs | None = None) -> SimData:
    """Run the whole simulation for scenario ``sc`` (``seed`` overrides the scenario's).
    ``specs`` (:meth:`Specs.from_scenario`) when the caller resolved them, else resolved here,
    ``imu_spec`` overriding the simulating IMU spec; ``truth`` a trajectory already generated."""
    seed = sc.seed if seed is None else int(seed)
    if specs is None:
        specs = Specs.from_scenario(sc, imu=imu_spec)
    if truth is None:
        if hasattr(sc, "start"):  # a great-circle route scenario: the ECEF truth (greatcircle)
            from .greatcircle import generate_scenario

            truth = generate_scenario(sc)
        else:
            truth = trajectory.generate(sc.initial, sc.segments, sc.dt)
        if any(sc.imu.mounting_deg):  # the IMU rotated against the vehicle (trajectory.mount_imu)
            truth = trajectory.mount_imu(truth, np.radians(sc.imu.mounting_deg))
    rng = rng_streams(seed)
    vib = getattr(sc, "vibration", None)
    if vib is not None and vib.enabled:  # real body motion: into the truth, so every sensor sees it
        from .sensors import vibration

        pert = vibration.perturbation(vib, truth.t, np.linalg.norm(truth.vel_n, axis=1), rng["vibration"])
        truth = vibration.apply_to_truth(truth, pert)
    imu = imu_mod.corrupt_imu(truth.dtheta, truth.dv, truth.dt, specs.imu, rng["imu"])
    from .measurements.registry import simulate_sensors

    # every registry sensor, in one loop (GPS and baro on their legacy streams, tight GNSS's raw
    # observations, clock and loose fixes on "gnss", the others on their own streams): a key naming
    # a SimData field sets it, the others are the simulated tables by sensor name
    out = simulate_sensors(sc, specs, truth, rng, seed)
    own = {f.name: out.pop(f.name) for f in dataclasses.fields(SimData) if f.name in out and f.name != "sensors"}
    return SimData(sc, seed, truth, specs, imu, sensors={k: v for k, v in out.items() if v is not None}, **own)
