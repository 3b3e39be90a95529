"""Scenario files (TOML) -> frozen dataclasses, validated in one place.

Every error is a :class:`~irsfusion.config.ConfigError` naming the file and the key, e.g.
``scenarios/algiers.toml: segment[3].bank_deg: must be within +-80``.
See the README section "Scenario format" for the keys.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from .catalog import ERROR_MODEL_NAMES as ERROR_MODELS
from .config import ConfigError, from_mapping, load_toml, resolve_named_file, where
from .measurements.baro_sensor import BaroConfig  # noqa: F401  ([baro], the registry's section; re-exported)
from .measurements.gps_sensor import GpsConfig  # noqa: F401  ([gps], the registry's section; re-exported)
from .measurements.recovery import ResetConfig
from .measurements.registry import SensorSections
from .measurements.mounting import MountingConfig
from .measurements.nhc import NhcConfig
from .measurements.odometer import OdometerConfig
from .measurements.zupt import ZuptConfig
from .greatcircle import NavConfig, RouteSegment, RouteStart, build_route
from .sensors.vibration import VibrationConfig
from .trajectory import InitialState, Segment


@dataclasses.dataclass(frozen=True)
class ImuConfig:
    spec: str = "tactical"
    rate_hz: float = 100.0
    # the IMU's true boresight against the vehicle axes (roll, pitch, yaw deg, C_b^v ZYX;
    # trajectory.mount_imu): the trajectory is the vehicle's, the IMU senses in its own rotated axes
    mounting_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def validate(self):
        if not 1.0 <= self.rate_hz <= 2000.0:
            raise ValueError(f"rate_hz must be within 1..2000, got {self.rate_hz}")
        if len(self.mounting_deg) != 3 or not all(np.isfinite(x) and abs(x) <= 45.0 for x in self.mounting_deg):
            raise ValueError(f"mounting_deg must be 3 finite angles within +-45 deg (roll, pitch, yaw), "
                             f"got {list(self.mounting_deg)!r}")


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
    # the tight GNSS satellite blocks' gate (measurements/gnss_tight); None: gate_probability. An [integrity]
    # monitor sets it no tighter than its innovation test (ssbank.IntegrityConfig.filter_gate_probability), so
    # the other sensors (baro, GPS fixes) keep their own gate
    gnss_gate_probability: float | None = None
    init_pos_sd_m: float = 3.0
    init_vel_sd_mps: float = 0.1
    init_att_sd_deg: tuple[float, float, float] = (0.05, 0.05, 0.2)
    gps_velocity: bool = True  # use GPS velocity fixes when the receiver provides them
    # the IMU terms without states (misalignment, scale factor without states, non-linearity) as a bounded
    # equivalent bias (navigator.equivalent_bias); off by default: the default flight's figures are without it
    imu_equivalent_noise: bool = False
    # estimate the IMU misalignment / non-orthogonality (6 + 6 states MG, MA: the off-diagonals of the gyro and
    # accelerometer M, random constants from the spec's *_misalign_urad); off by default
    misalignment_states: bool = False
    # the IMU spec's in-run Gauss-Markov bias drift (*_bias_gm_sigma_* / *_bias_gm_tau_s) as 3 + 3 states BGM, BAM
    # of their own beside the turn-on bias (state.BGM; first-order Gauss-Markov, Groves 2013 Sec. 3.4.3); off: it
    # enters the bias random walk as q = 2 sigma^2 / tau (navigator.filter_setup), the figures before the option
    bias_gm_states: bool = False
    zupt: ZuptConfig = ZuptConfig()  # [filter.zupt]: zero-velocity updates during holds (off by default)
    reset: ResetConfig = ResetConfig()  # [filter.reset]: reset to a sensor rejected for a timeout (measurements.recovery)
    nhc: NhcConfig = NhcConfig()  # [filter.nhc]: land-vehicle non-holonomic constraint (off by default)
    odometer: OdometerConfig = OdometerConfig()  # [filter.odometer]: wheel-speed aiding from an odometer log (off)
    # estimate the GPS antenna lever arm (3 states LEVER, body axes; measurements/gps.lever_columns), started
    # from the configured lever arm with this 1-sigma per axis
    gps_lever_arm_states: bool = False
    gps_lever_arm_sd_m: float = 1.0
    # estimate the GPS time-tag lag against the IMU clock (1 state TOFF, s; measurements/gps), a random
    # constant about [gps] time_offset_s with this 1-sigma
    gps_time_offset_states: bool = False
    gps_time_offset_sd_s: float = 0.1
    # [filter.mounting]: IMU-to-vehicle boresight states for NHC and odometer (measurements/mounting; off)
    mounting: MountingConfig = MountingConfig()
    # [filter.<name>] of the sensor registry's sensors (measurements.registry.split_filter): ((name, config), ...),
    # read with measurements.registry.filter_section(cfg, name)
    sensors: tuple = ()

    def validate(self):
        if self.error_model not in ERROR_MODELS:
            raise ValueError(f"error_model must be one of {ERROR_MODELS}, got {self.error_model!r}")
        if not 0.0 < self.cov_interval_s <= 1.0:
            raise ValueError(f"cov_interval_s must be in (0, 1], got {self.cov_interval_s}")
        if not 0.5 < self.gate_probability < 1.0:
            raise ValueError(f"gate_probability must be in (0.5, 1), got {self.gate_probability}")
        if self.gnss_gate_probability is not None and not 0.5 < self.gnss_gate_probability < 1.0:
            raise ValueError(f"gnss_gate_probability must be in (0.5, 1), got {self.gnss_gate_probability}")
        if not (np.isfinite(self.gps_lever_arm_sd_m) and self.gps_lever_arm_sd_m > 0):
            raise ValueError(f"gps_lever_arm_sd_m must be a finite number > 0 (m, 1 sigma per axis), "
                             f"got {self.gps_lever_arm_sd_m!r}")
        if not (np.isfinite(self.gps_time_offset_sd_s) and 0.0 < self.gps_time_offset_sd_s <= 10.0):
            raise ValueError(f"gps_time_offset_sd_s must be a finite number in (0, 10] (s, 1 sigma), "
                             f"got {self.gps_time_offset_sd_s!r}")
        # initial sigmas: zero means "known exactly" (P0 = 0 is a valid covariance), negative is refused
        for name in ("init_pos_sd_m", "init_vel_sd_mps", "init_att_sd_deg"):
            v = getattr(self, name)
            if min(v if isinstance(v, tuple) else (v,)) < 0:
                raise ValueError(f"{name} must be >= 0 (a standard deviation), got {list(v) if isinstance(v, tuple) else v}")
        from .sensors.ranges import FILTER, check_ranges

        check_ranges(self, FILTER, "initialization")  # 1e30 m gave NaN positions (docs/spec-ranges.md)


class _ScenarioBase(SensorSections):
    """What both scenario formats share: a one-line repr (the dataclass's own is thousands of
    characters; ``repr=False`` on the subclasses keeps this one), the IMU interval and the
    duration of the segments."""

    def __repr__(self) -> str:  # one line: the dataclass's own repr is thousands of characters
        from .config import scenario_repr

        return scenario_repr(self)

    @property
    def dt(self) -> float:
        return 1.0 / self.imu.rate_hz

    @property
    def duration_s(self) -> float:
        return sum(s.duration_s for s in self.segments)


@dataclasses.dataclass(frozen=True, repr=False)
class Scenario(_ScenarioBase):
    """A flight scenario. The registry sensors' sections ([gps], [baro], [odometer], [mag], ...)
    are in ``sensors`` (``sc.section(name)``; ``sc.gps`` / ``sc.baro`` read-only accessors,
    measurements.registry.SensorSections)."""

    name: str
    description: str
    seed: int
    initial: InitialState
    segments: tuple[Segment, ...]
    imu: ImuConfig
    filter: FilterConfig
    path: Path | None = None
    nav: NavConfig = NavConfig()  # [nav]: the mechanization frame (greatcircle.NavConfig; NED default)
    vibration: VibrationConfig = VibrationConfig()  # [vibration]: road vibration and shocks (sensors.vibration; off)
    gnss: object = None  # [gnss]: raw GNSS observations and the coupling (sensors.gnss_raw.GnssConfig; None: none)
    # [<name>] sections of the sensor registry's sensors ([gps], [baro], [mag], ...: measurements.registry.split_scenario)
    sensors: tuple = ()
    integrity: object = None  # [integrity]: the sub-filter bank monitor (gnss.ssbank.IntegrityConfig; None: none)
    gnss_faults: tuple = ()  # [[gnss_fault]]: faults injected into the raw observations (gnss.faults.GnssFault)


@dataclasses.dataclass(frozen=True, repr=False)
class RouteScenario(_ScenarioBase):
    """A great-circle scenario: the NED scenario format with [route] in place of [initial],
    RouteSegment keys in [[segment]] (greatcircle.RouteSegment) and a [nav] table (README
    "Great-circle scenarios"); the registry sensors' sections ([gps], [baro], [odometer], ...) in
    ``sensors`` as in :class:`Scenario` (this class was greatcircle.RouteScenario)."""

    name: str
    description: str
    seed: int
    nav: NavConfig
    start: RouteStart
    segments: tuple[RouteSegment, ...]
    imu: ImuConfig
    filter: FilterConfig
    path: object = None
    gnss: object = None  # [gnss]: raw GNSS observations and the coupling (sensors.gnss_raw.GnssConfig; None: none)
    # [<name>] sections of the sensor registry's sensors ([gps], [baro], [odometer], [mag], ...:
    # measurements.registry.split_scenario), as Scenario.sensors
    sensors: tuple = ()


# the route format's own tables; the registry sensors' sections ([gps], [baro], ...) are split off first
_ROUTE_TOP_KEYS = {"name", "description", "seed", "nav", "route", "imu", "filter", "segment", "gnss"}
# the scenario's own tables; the registry sensors' sections ([gps], [baro], ...) are split off first
_TOP_KEYS = {"name", "description", "seed", "nav", "initial", "imu", "filter", "segment", "vibration", "gnss",
             "integrity", "gnss_fault"}


def default_scenario_path():
    """The bundled default scenario (``algiers``)."""
    from .resources import bundled_file

    return bundled_file("scenarios", "algiers")


def load_scenario(path: str | Path | None = None) -> Scenario:
    """Read and validate a scenario file; ``None`` gives the bundled default (Algiers)."""
    path = Path(path) if path is not None else default_scenario_path()
    if not path.is_file() and path.suffix != ".toml":
        path = resolve_named_file(str(path), "scenarios")
    data = load_toml(path)
    if isinstance(data, dict) and "route" in data and "initial" not in data:  # the great-circle format (README "Great-circle scenarios")
        return load_route_scenario(path)
    return scenario_from_mapping(data, path)


def scenario_from_mapping(data: dict, path=None) -> Scenario:
    """Validate a scenario given as a mapping (the TOML file's content as a dict); ``path``
    names its source in error messages (``<mapping>`` when None) and is the folder that
    relative spec paths are taken from (the current directory when None)."""
    if not isinstance(data, dict):
        raise ConfigError(f"{where(path, None)}: a scenario must be a table (dict), got {type(data).__name__}")
    from .measurements.registry import split_scenario

    data, sections = split_scenario(data, path)  # the registry's sensor sections ([gps], [baro], [mag], ...)
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise ConfigError(f"{where(path, None, unknown[0])}: unknown key (known: {_known(_TOP_KEYS)})")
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
    filt = filter_from_mapping(data.get("filter", {}), path)
    nav = from_mapping(NavConfig, data.get("nav", {}), path, "nav")
    vib = from_mapping(VibrationConfig, data.get("vibration", {}), path, "vibration")
    gnss = None
    if "gnss" in data:  # raw GNSS observations, tight coupling (sensors.gnss_raw)
        from .sensors.gnss_raw import GnssConfig

        gnss = from_mapping(GnssConfig, data["gnss"], path, "gnss")
    sc = Scenario(name, desc, seed, initial, segments, imu, filt, path, nav, vib, gnss, sections,
                  *_integrity_tables(data, path, gnss))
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
    _check_sensors(sc)
    return sc


def filter_from_mapping(data, path=None) -> FilterConfig:
    """``[filter]`` of a scenario: :class:`FilterConfig` with the sensor registry's
    ``[filter.<name>]`` sub-tables in its ``sensors`` (measurements.registry.split_filter)."""
    from .measurements.registry import split_filter

    rest, found = split_filter(data, path)
    filt = from_mapping(FilterConfig, rest, path, "filter")
    return dataclasses.replace(filt, sensors=found) if found else filt


def _integrity_tables(data, path, gnss):
    """([integrity] as gnss.ssbank.IntegrityConfig or None, [[gnss_fault]] as gnss.faults.GnssFault
    rows); both need a [gnss] table with tight coupling (the sub-filter bank is the tight filter's)."""
    from .gnss.faults import GnssFault
    from .gnss.ssbank import IntegrityConfig

    icfg = from_mapping(IntegrityConfig, data["integrity"], path, "integrity") if "integrity" in data else None
    rows = data.get("gnss_fault", [])
    if not isinstance(rows, list):
        raise ConfigError(f"{where(path, None, 'gnss_fault')}: expected [[gnss_fault]] tables")
    faults = tuple(from_mapping(GnssFault, r, path, f"gnss_fault[{i}]") for i, r in enumerate(rows))
    for key, val in (("integrity", icfg), ("gnss_fault", faults)):
        if val and (gnss is None or not gnss.enabled):
            raise ConfigError(f"{where(path, None, key)}: needs a [gnss] table (raw observations)")
    if icfg is not None and icfg.enabled and gnss.coupling != "tight":
        raise ConfigError(f"{where(path, 'integrity')}: the sub-filter bank needs [gnss] coupling = \"tight\"")
    return icfg, faults


def _known(tops) -> str:
    """The known top-level keys of a scenario format: its own tables and the registry's sections."""
    from .measurements.registry import sensors

    return ", ".join(sorted(set(tops) | {n for n, s in sensors().items() if s.section is not None}))


def _check_sensors(sc) -> None:
    """Where the input enters: the IMU spec, the registry sensors' specs, rates and sections
    against the IMU rate and the flight (measurements.registry.check_sections: GPS outages), and
    the flight against the simulator's domain (domain.py, which needs the baro spec for the ISA
    ceiling: the sensors' ``domain_key``). Errors name the scenario file and the key."""
    from .domain import check_flight
    from .measurements.registry import check_sections
    from .sensors.imu import load_imu_spec

    path = sc.path
    load_imu_spec(sc.imu.spec, path, "imu.spec")  # a bad IMU spec is reported against the scenario now
    domain = check_sections(sc)
    if isinstance(sc, RouteScenario):  # one validation path for both formats (issue 27)
        from .domain import check_route

        check_route(sc.start, sc.segments, where(path, None), **domain)
    else:
        check_flight(sc.initial, sc.segments, where(path, None), **domain)
    check_frame_features(sc.filter, sc.nav.frame, path)


def check_frame_features(cfg, frame: str, source) -> None:
    """Refuse the filter features the navigation frame ``frame`` does not have, naming the
    scenario ``source`` and the key: at load time for ``[nav] frame``, and again in
    pipeline.filter_config for ``--frame``. The wander-azimuth filter has every built-in
    measurement and state of the NED one (ZUPT/ZARU, NHC, odometer, lever-arm, mounting and
    time-tag lag states; levelframe's level-frame rows); a registry sensor declares its frames
    (measurements.registry.check_frame: every sensor of the registry has both today; the
    magnetometer's heading gives no update above its ``max_lat_deg``, docs/polar.md)."""
    if frame == "ned":
        return
    from .measurements.registry import check_frame

    check_frame(cfg, frame, source)  # the sensor registry's sensors: their declared frames


def _gnss_table(data, path):
    """[gnss] of a great-circle scenario (raw observations, loose or tight coupling; the tight
    filter runs in either frame, measurements.gnss_tight), None without."""
    if "gnss" not in data:
        return None
    from .sensors.gnss_raw import GnssConfig

    return from_mapping(GnssConfig, data["gnss"], path, "gnss")


def load_route_scenario(path) -> RouteScenario:
    """Read and validate a great-circle scenario file (a bundled name such as ``transpolar`` or a
    path); every error is a ConfigError naming the file and the key."""
    path = Path(path)
    if not path.is_file() and path.suffix != ".toml":
        path = resolve_named_file(str(path), "scenarios")
    from .measurements.registry import split_scenario

    data, sections = split_scenario(load_toml(path), path)  # the registry's sensor sections ([gps], [odometer], ...)
    unknown = sorted(set(data) - _ROUTE_TOP_KEYS)
    if unknown:
        raise ConfigError(f"{where(path, None, unknown[0])}: unknown key (known: {_known(_ROUTE_TOP_KEYS)})")
    for key in ("name", "route", "segment"):
        if key not in data:
            raise ConfigError(f"{where(path, None, key)}: required key is missing")
    if not isinstance(data["name"], str):
        raise ConfigError(f"{where(path, None, 'name')}: expected a string")
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"{where(path, None, 'seed')}: expected a non-negative integer, got {seed!r}")
    desc = data.get("description", "")
    if not isinstance(desc, str):
        raise ConfigError(f"{where(path, None, 'description')}: expected a string")
    segs = data["segment"]
    if not isinstance(segs, list) or not segs:
        raise ConfigError(f"{where(path, None, 'segment')}: expected one or more [[segment]] tables")
    sc = RouteScenario(
        data["name"], desc, seed,
        from_mapping(NavConfig, data.get("nav", {}), path, "nav"),
        from_mapping(RouteStart, data["route"], path, "route"),
        tuple(from_mapping(RouteSegment, s, path, f"segment[{i}]") for i, s in enumerate(segs)),
        from_mapping(ImuConfig, data.get("imu", {}), path, "imu"),
        filter_from_mapping(data.get("filter", {}), path),
        path,
        _gnss_table(data, path),
        sections,
    )
    n = round(sc.duration_s * sc.imu.rate_hz)
    if abs(n / sc.imu.rate_hz - sc.duration_s) > 1e-9 * max(sc.duration_s, 1.0):
        raise ConfigError(f"{where(path, 'segment')}: total duration {sc.duration_s} s is not a whole number of IMU "
                          f"intervals at {sc.imu.rate_hz} Hz")
    try:
        build_route(sc.start, sc.segments)
    except ValueError as exc:
        raise ConfigError(f"{where(path, 'segment')}: {exc}") from None
    _check_sensors(sc)  # the load-time checks of segment scenarios: rates, outages, the flight's domain
    return sc
