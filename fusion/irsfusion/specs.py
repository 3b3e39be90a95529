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
    """Simulating (truth) and filter-belief specs of a run; GPS / baro None when disabled. The
    fields of the registry sensors with a spec reader (``Sensor.load_spec``: ``<name>``,
    ``filter_<name>``) are filled by :meth:`from_scenario` from the registry (a new such sensor
    adds its two fields here)."""

    imu: ImuSpec
    gps: GpsSpec | None
    baro: BaroSpec | None
    filter_imu: ImuSpec
    filter_gps: GpsSpec | None
    filter_baro: BaroSpec | None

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
        # the registry sensors with a spec reader (GPS, baro): [<name>] spec and [filter] <name>_spec,
        # each into this class's fields <name> / filter_<name>
        own = {}
        for name, (spec, belief) in sensor_specs(sc, cfg).items():
            own[name], own[f"filter_{name}"] = spec, belief
        return cls(imu=imu, filter_imu=f_imu, **own)

    @classmethod
    def same(cls, imu, gps=None, baro=None) -> "Specs":
        """Specs whose filter believes exactly the simulating ones (a recorded log: the run file's)."""
        return cls(imu, gps, baro, imu, gps, baro)

    def summary(self) -> dict:
        """The ``"specs"`` block of summary.json (datasheet units, non-zero fields)."""
        return {"imu": spec_dict(self.imu), "filter_imu": spec_dict(self.filter_imu), "gps": spec_dict(self.gps),
                "baro": spec_dict(self.baro)}


def spec_dict(spec):
    """The non-zero fields of a sensor spec (datasheet units), for summaries and reports."""
    if spec is None:
        return None
    d = dataclasses.asdict(spec)
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items() if v not in (0, 0.0, (0.0, 0.0, 0.0)) or k in ("name",)}
