"""The sensor specs of one run, resolved once: what simulates the sensors (the truth) and what
the filter believes (``[filter] imu_spec`` / ``gps_spec`` / ``baro_spec``, each defaulting to
the simulating spec; a difference is a deliberate filter mismatch).

Every path from a scenario to a result (:func:`irsfusion.simulate.simulate`,
:func:`irsfusion.pipeline.run_compare`, the Monte Carlo tasks, the covariance analysis) takes
its specs from one :class:`Specs` value built by :meth:`Specs.from_scenario`; a spec file is
read there and nowhere else.
"""

from __future__ import annotations

import dataclasses

from .sensors.baro import BaroSpec
from .sensors.gps import GpsSpec
from .sensors.imu import ImuSpec, load_imu_spec

__all__ = ["Specs", "resolve_imu_spec", "spec_dict"]


def resolve_imu_spec(sc, override=None) -> ImuSpec:
    """The simulating IMU spec of scenario ``sc``: ``override`` (a preset name or spec file, as
    ``--imu``) when given, else the scenario's ``[imu] spec``."""
    if override is not None:
        return load_imu_spec(override, None, "--imu")
    return load_imu_spec(sc.imu.spec, sc.path, "imu.spec")


@dataclasses.dataclass(frozen=True)
class Specs:
    """Simulating (truth) and filter-belief specs of a run. ``imu`` / ``filter_imu``: the IMU's;
    ``sensors``: ((name, spec, belief), ...) of the registry sensors with a spec reader
    (``Sensor.load_spec``: GPS, baro, any new one), in the registry's order, the spec None when the
    sensor's section is disabled: filled by :meth:`from_scenario` from the registry, so a new
    sensor with a spec reader needs no edit here. :meth:`spec` / :meth:`belief` read them by name;
    ``gps`` / ``baro`` / ``filter_gps`` / ``filter_baro`` are read-only accessors kept for the
    callers that name them."""

    imu: ImuSpec
    filter_imu: ImuSpec
    sensors: tuple = ()  # ((name, simulating spec or None, the filter's belief or None), ...)

    def __post_init__(self):
        names = [e[0] for e in self.sensors]
        if any(len(e) != 3 for e in self.sensors) or len(set(names)) != len(names):
            raise ValueError(f"Specs.sensors: expected distinct (name, spec, belief) triples, got {self.sensors!r}")

    def spec(self, name: str):
        """The simulating spec of sensor ``name`` (None: disabled, or no spec reader)."""
        for n, spec, _ in self.sensors:
            if n == name:
                return spec
        return None

    def belief(self, name: str):
        """The filter's belief spec of sensor ``name`` (None: none)."""
        for n, _, belief in self.sensors:
            if n == name:
                return belief
        return None

    @property
    def gps(self):
        return self.spec("gps")

    @property
    def baro(self):
        return self.spec("baro")

    @property
    def filter_gps(self):
        return self.belief("gps")

    @property
    def filter_baro(self):
        return self.belief("baro")

    @classmethod
    def from_scenario(cls, sc, imu=None, cfg=None) -> "Specs":
        """Resolve the specs of scenario ``sc``; ``imu`` overrides the simulating IMU spec (an
        ImuSpec, or a preset name / spec file as ``--imu``). The filter believes ``imu_spec``
        etc. of ``cfg`` (default the scenario's ``[filter]``) when given, else the simulating
        spec."""
        from .measurements.registry import sensor_specs

        if imu is None or isinstance(imu, str):
            imu = resolve_imu_spec(sc, imu)
        cfg = sc.filter if cfg is None else cfg
        f_imu = load_imu_spec(cfg.imu_spec, sc.path, "filter.imu_spec") if cfg.imu_spec else imu
        # every registry sensor with a spec reader: [<name>] spec and [filter] <name>_spec
        own = tuple((name, spec, belief) for name, (spec, belief) in sensor_specs(sc, cfg).items())
        return cls(imu=imu, filter_imu=f_imu, sensors=own)

    @classmethod
    def same(cls, imu, gps=None, baro=None, **others) -> "Specs":
        """Specs whose filter believes exactly the simulating ones (a recorded log: the run file's);
        ``others``: name -> spec of further sensors."""
        own = {"gps": gps, "baro": baro, **others}
        return cls(imu, imu, tuple((n, s, s) for n, s in own.items()))

    def summary(self) -> dict:
        """The ``"specs"`` block of summary.json (datasheet units, non-zero fields): the IMU's,
        the filter's IMU, then each sensor's simulating spec by name."""
        out = {"imu": spec_dict(self.imu), "filter_imu": spec_dict(self.filter_imu)}
        out.update((n, spec_dict(spec)) for n, spec, _ in self.sensors)
        return out


def spec_dict(spec):
    """The non-zero fields of a sensor spec (datasheet units), for summaries and reports."""
    if spec is None:
        return None
    d = dataclasses.asdict(spec)
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items() if v not in (0, 0.0, (0.0, 0.0, 0.0)) or k in ("name",)}
