"""Scenario files (TOML) -> frozen dataclasses, validated in one place.

Every error is a :class:`~irsfusion.config.ConfigError` naming the file and the key, e.g.
``scenarios/algiers.toml: segment[3].bank_deg: must be within +-80``.
See the README section "Scenario format" for the keys.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from .catalog import ERROR_MODEL_NAMES as ERROR_MODELS
from .config import ConfigError, from_mapping, load_toml, repo_root, resolve_named_file, where
from .measurements.nhc import NhcConfig
from .measurements.zupt import ZuptConfig
from .trajectory import InitialState, Segment


@dataclasses.dataclass(frozen=True)
class ImuConfig:
    spec: str = "tactical"
    rate_hz: float = 100.0

    def validate(self):
        if not 1.0 <= self.rate_hz <= 2000.0:
            raise ValueError(f"rate_hz must be within 1..2000, got {self.rate_hz}")


@dataclasses.dataclass(frozen=True)
class GpsConfig:
    spec: str = "gps_sps"
    lever_arm_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # antenna in body FRD axes
    outages: tuple[tuple[float, float], ...] = ()  # (start_s, duration_s)
    jumps: tuple[tuple[float, float, float, float], ...] = ()  # (t_s, dN_m, dE_m, dD_m) step
    outliers: tuple[tuple[float, float, float, float], ...] = ()  # single epoch (t_s, dN, dE, dD)
    enabled: bool = True

    def validate(self):
        for i, (s, d) in enumerate(self.outages):
            if s < 0 or d <= 0:
                raise ValueError(f"outages[{i}]: start_s must be >= 0 and duration_s > 0, got {[s, d]}")


@dataclasses.dataclass(frozen=True)
class BaroConfig:
    spec: str = "baro_adc"
    enabled: bool = True


@dataclasses.dataclass(frozen=True)
class FilterConfig:
    error_model: str = "psi"
    imu_spec: str | None = None  # the filter's belief about the IMU; None: the simulating spec
    gps_spec: str | None = None
    baro_spec: str | None = None
    scale_factor_states: bool = False
    gps_error_states: bool = True  # estimate the receiver's Gauss-Markov error (when its spec has one)
    cov_interval_s: float = 0.1  # covariance propagation interval (mechanization runs at IMU rate)
    gate_probability: float = 0.9999  # chi-square innovation gate
    init_pos_sd_m: float = 3.0
    init_vel_sd_mps: float = 0.1
    init_att_sd_deg: tuple[float, float, float] = (0.05, 0.05, 0.2)
    gps_velocity: bool = True  # use GPS velocity fixes when the receiver provides them
    zupt: ZuptConfig = ZuptConfig()  # [filter.zupt]: zero-velocity updates during holds (off by default)
    nhc: NhcConfig = NhcConfig()  # [filter.nhc]: land-vehicle non-holonomic constraint (off by default)

    def validate(self):
        if self.error_model not in ERROR_MODELS:
            raise ValueError(f"error_model must be one of {ERROR_MODELS}, got {self.error_model!r}")
        if not 0.0 < self.cov_interval_s <= 1.0:
            raise ValueError(f"cov_interval_s must be in (0, 1], got {self.cov_interval_s}")
        if not 0.5 < self.gate_probability < 1.0:
            raise ValueError(f"gate_probability must be in (0.5, 1), got {self.gate_probability}")


@dataclasses.dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    seed: int
    initial: InitialState
    segments: tuple[Segment, ...]
    imu: ImuConfig
    gps: GpsConfig
    baro: BaroConfig
    filter: FilterConfig
    path: Path | None = None

    @property
    def dt(self) -> float:
        return 1.0 / self.imu.rate_hz

    @property
    def duration_s(self) -> float:
        return sum(s.duration_s for s in self.segments)

    def replace(self, **kw) -> "Scenario":
        return dataclasses.replace(self, **kw)


_TOP_KEYS = {"name", "description", "seed", "initial", "imu", "gps", "baro", "filter", "segment"}


def default_scenario_path() -> Path:
    return repo_root() / "scenarios" / "algiers.toml"


def load_scenario(path: str | Path | None = None) -> Scenario:
    """Read and validate a scenario file; ``None`` gives the bundled default (Algiers)."""
    path = Path(path) if path is not None else default_scenario_path()
    if not path.is_file() and path.suffix != ".toml":
        path = resolve_named_file(str(path), "scenarios")
    data = load_toml(path)
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise ConfigError(f"{where(path, None, unknown[0])}: unknown key (known: {', '.join(sorted(_TOP_KEYS))})")
    for key in ("name", "initial", "segment"):
        if key not in data:
            raise ConfigError(f"{where(path, None, key)}: required key is missing")
    name = data["name"]
    if not isinstance(name, str):
        raise ConfigError(f"{where(path, None, 'name')}: expected a string")
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"{where(path, None, 'seed')}: expected a non-negative integer, got {seed!r}")
    desc = data.get("description", "")
    if not isinstance(desc, str):
        raise ConfigError(f"{where(path, None, 'description')}: expected a string")
    initial = from_mapping(InitialState, data["initial"], path, "initial")
    segs = data["segment"]
    if not isinstance(segs, list) or not segs:
        raise ConfigError(f"{where(path, None, 'segment')}: expected one or more [[segment]] tables")
    segments = tuple(from_mapping(Segment, s, path, f"segment[{i}]") for i, s in enumerate(segs))
    imu = from_mapping(ImuConfig, data.get("imu", {}), path, "imu")
    gps = from_mapping(GpsConfig, data.get("gps", {"enabled": False}), path, "gps")
    baro = from_mapping(BaroConfig, data.get("baro", {"enabled": False}), path, "baro")
    filt = from_mapping(FilterConfig, data.get("filter", {}), path, "filter")
    sc = Scenario(name, desc, seed, initial, segments, imu, gps, baro, filt, path)
    total = sc.duration_s
    n = round(total * imu.rate_hz)
    if abs(n / imu.rate_hz - total) > 1e-9 * max(total, 1.0):
        raise ConfigError(f"{where(path, 'segment')}: total duration {total} s is not a whole number of IMU intervals at {imu.rate_hz} Hz")
    # profiles are checked here too so that a bad flight (negative speed, bank without speed) is
    # reported against the file before any output is written
    from .trajectory import build_profiles

    try:
        build_profiles(initial, segments)
    except ValueError as exc:
        raise ConfigError(f"{where(path, 'segment')}: {exc}") from None
    return sc
