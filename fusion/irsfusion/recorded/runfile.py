"""The run file (TOML): its sections as frozen dataclasses and :func:`load_runfile`, which
validates every key (a ConfigError naming the file and key). The keys are listed in the
package docstring (:mod:`irsfusion.recorded`) and in ``examples/demo_run.toml``."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

from .. import alignment, logs
from ..checks import check_lever_arm
from ..config import ConfigError, from_mapping, load_toml, where
from ..scenario import FilterConfig, NavConfig
from .integrity import integrity_tables

__all__ = ["LogsSection", "ImuSection", "GpsSection", "BaroSection", "InitialSection", "RunFile", "load_runfile",
           "runfile_from_mapping", "frame_label",
           "FORMATS", "GPS_SD_CHOICES"]

FORMATS = ("csv", "kfgins", "rtkexplorer", "rtkexplorer_sf")
IMU_STAMPS = ("end", "mid", "start")  # [imu] stamp: where in its interval a sample is time-tagged
SHARED_VAR = "${IRSFUSION_SHARED}"  # in [logs] folder: $IRSFUSION_SHARED, else the shared/ folder beside the checkout
_TOP_KEYS = ("name", "description", "logs", "imu", "gps", "baro", "odometer", "initial", "filter", "nav",
             "tight", "integrity", "faults")  # the last three: the integrity monitor (recorded.integrity)


@dataclasses.dataclass(frozen=True)
class LogsSection:
    imu: str
    gps: str | None = None
    gnss: str | None = None
    baro: str | None = None
    odometer: str | None = None  # forward-speed log t_s, speed_mps (used with [filter.odometer] enabled)
    truth: str | None = None
    ubx: str | None = None  # the receiver's raw u-blox log (RAWX, SFRBX, NAV-PVT): [tight] / [integrity]
    format: str = "csv"
    check_units: bool = True
    folder: str | None = None  # the log paths are relative to it (itself relative to the run file)

    def validate(self):
        if self.format not in FORMATS:
            raise ValueError(f"format must be one of {', '.join(FORMATS)}, got {self.format!r}")
        want, other = ("gps", "gnss") if self.format == "csv" else ("gnss", "gps")
        if getattr(self, other) is not None:
            raise ValueError(f"{other}: not a key of format {self.format!r}; name the GPS file {want} = ...")
        if getattr(self, want) is None:
            raise ValueError(f"{want}: required key is missing (the GPS log)")


@dataclasses.dataclass(frozen=True)
class ImuSection:
    spec: str
    axes: tuple[str, str, str] = ("x", "y", "z")
    time_offset_s: float = 0.0
    max_gap_s: float | None = None
    on_nonfinite: str = "error"  # increment logs: "error" refuses a non-finite sample, "drop" drops and reports it
    on_gap: str = "bridge"  # IMU gaps: "bridge" (up to max_gap_s, default 2 s) | "refuse" (recorded.imugaps)
    outlier_mad: float = 12.0  # the transient screen, robust sigmas (0: off); screened samples are tested
    outlier_pfa_per_h: float = 1e-3  # false replacements per hour of the GNSS consistency test (recorded.imucheck)
    gyro_range_dps: float | None = None  # per-axis sensor range; samples beyond it are outliers
    accel_range_mps2: float | None = None
    stamp: str = "end"  # a sample's stamp: "end" (of its interval), "mid" or "start" (IMU_STAMPS)

    def validate(self):
        from .imugaps import ON_GAP_CHOICES

        if self.stamp not in IMU_STAMPS:
            raise ValueError(f"stamp: expected one of {', '.join(repr(c) for c in IMU_STAMPS)}, got {self.stamp!r}")
        logs.AxesMapping(tuple(self.axes))
        if self.on_nonfinite not in logs.ON_NONFINITE:
            raise ValueError(f"on_nonfinite must be one of {', '.join(map(repr, logs.ON_NONFINITE))}, got {self.on_nonfinite!r}")
        if self.max_gap_s is not None and not self.max_gap_s > 0:
            raise ValueError(f"max_gap_s must be > 0, got {self.max_gap_s}")
        if self.on_gap not in ON_GAP_CHOICES:
            raise ValueError(f"on_gap must be one of {', '.join(ON_GAP_CHOICES)}, got {self.on_gap!r}")
        if not (math.isfinite(self.outlier_mad) and self.outlier_mad >= 0):
            raise ValueError(f"outlier_mad must be >= 0 (0: no test), got {self.outlier_mad}")
        if not (math.isfinite(self.outlier_pfa_per_h) and 0.0 < self.outlier_pfa_per_h < 1.0):
            raise ValueError(f"outlier_pfa_per_h must be in (0, 1) (false replacements per hour), got {self.outlier_pfa_per_h}")
        for k in ("gyro_range_dps", "accel_range_mps2"):
            v = getattr(self, k)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ValueError(f"{k} must be > 0, got {v}")


# The run file's [gps] / [baro] / [odometer] tables are declared with their sensors
# (``Sensor.run_section``: measurements.gps_sensor.GpsSection, baro_sensor.BaroSection,
# odometer.OdometerSection) and read by :func:`_run_sections`; the names stay importable here.
from ..measurements.baro_sensor import BaroSection  # noqa: E402
from ..measurements.gps_sensor import GPS_SD_CHOICES, GpsSection  # noqa: E402
from ..measurements.odometer import OdometerSection  # noqa: E402


_GROUPS = (("lat_deg", "lon_deg", "alt_m"), ("vn_mps", "ve_mps", "vd_mps"), ("roll_deg", "pitch_deg", "yaw_deg"))


@dataclasses.dataclass(frozen=True)
class InitialSection:
    t_s: float | None = None
    lat_deg: float | None = None
    lon_deg: float | None = None
    alt_m: float | None = None
    vn_mps: float | None = None
    ve_mps: float | None = None
    vd_mps: float | None = None
    roll_deg: float | None = None
    pitch_deg: float | None = None
    yaw_deg: float | None = None
    heading_deg: float | None = None
    heading_sd_deg: float = 2.0
    gyrocompass: bool = True
    max_heading_sd_deg: float = math.degrees(alignment.MAX_HEADING_SIGMA_RAD)
    alignment_search_s: float = 600.0
    course_min_speed_mps: float = 10.0  # GPS-course heading: fixes at least this fast (initialize.COURSE_*)
    course_fixes: int = 3  # ... this many consecutive ones whose speeds agree

    def validate(self):
        if not self.course_fixes >= 2:
            raise ValueError(f"course_fixes must be >= 2 (consecutive fixes whose speeds agree), got {self.course_fixes}")
        for g in _GROUPS:
            have = [k for k in g if getattr(self, k) is not None]
            if have and len(have) != 3:
                raise ValueError(f"{', '.join(g)} go together; got only {', '.join(have)}")
        if self.lat_deg is not None and not -90.0 <= self.lat_deg <= 90.0:
            raise ValueError(f"lat_deg must be within [-90, 90], got {self.lat_deg}")
        for k in ("heading_sd_deg", "max_heading_sd_deg", "alignment_search_s", "course_min_speed_mps"):
            if not getattr(self, k) > 0:
                raise ValueError(f"{k} must be > 0, got {getattr(self, k)}")
        from ..domain import ALT_MAX_M, ALT_MIN_M, SPEED_MAX_MPS

        # the domain of the mechanization (domain.py: altitude envelope, Mach 3) and of the angles (issue 27)
        for k, lo, hi, why in (("lon_deg", -180.0, 360.0, "deg"),
                               ("alt_m", ALT_MIN_M, ALT_MAX_M, "m (domain.py: no height on earth below, the aircraft "
                                                               "envelope and the normal-gravity series above)"),
                               ("vn_mps", -SPEED_MAX_MPS, SPEED_MAX_MPS, "m/s (Mach 3, domain.py)"),
                               ("ve_mps", -SPEED_MAX_MPS, SPEED_MAX_MPS, "m/s (Mach 3, domain.py)"),
                               ("vd_mps", -SPEED_MAX_MPS, SPEED_MAX_MPS, "m/s (Mach 3, domain.py)"),
                               ("roll_deg", -180.0, 180.0, "deg"), ("pitch_deg", -90.0, 90.0, "deg"),
                               ("yaw_deg", -360.0, 360.0, "deg"), ("heading_deg", -360.0, 360.0, "deg"),
                               ("heading_sd_deg", 0.0, 180.0, "deg"), ("max_heading_sd_deg", 0.0, 180.0, "deg"),
                               ("course_min_speed_mps", 0.0, SPEED_MAX_MPS, "m/s (Mach 3, domain.py)")):
            v = getattr(self, k)
            if v is not None and not lo <= v <= hi:
                raise ValueError(f"{k} must be within {lo:g}..{hi:g} {why}, got {v!r}")

    def group(self, i):
        g = _GROUPS[i]
        return None if getattr(self, g[0]) is None else tuple(float(getattr(self, k)) for k in g)


@dataclasses.dataclass(frozen=True)
class RunFile:
    """A validated run file; paths resolved against the file's folder."""

    path: Path
    name: str
    description: str
    logs: LogsSection
    imu_path: Path
    gps_path: Path
    baro_path: Path | None
    truth_path: Path | None
    imu: ImuSection
    gps: GpsSection
    baro: BaroSection | None
    initial: InitialSection
    alignment: object  # "auto" | "none" | (t0, t1) | None (not given)
    filter: FilterConfig
    filter_keys: frozenset  # the [filter] keys the file gives (the others may follow the data)
    imu_spec: object
    gps_spec: object
    baro_spec: object | None
    odometer_path: Path | None = None  # [logs] odometer
    odometer: OdometerSection | None = None
    frame: str = "ned"  # [nav] frame: the mechanization frame (catalog.NAV_FRAMES; navframe)
    # logs given in memory (the Python API): {"imu" | "gps" | "baro" | "truth" | "odometer": DataFrame};
    # their *_path is the label frame_label(key) ("<gps DataFrame>"), never a file
    frames: dict = dataclasses.field(default_factory=dict, compare=False, repr=False)
    # the logs of the sensor registry's table sensors ([logs] <name>; measurements.registry): ((name, path), ...)
    sensor_logs: tuple = ()
    # the integrity monitor on the raw observations (recorded.integrity): [logs] ubx, [tight],
    # [integrity] (gnss.ssbank.IntegrityConfig), [[faults]] (gnss.faults.GnssFault rows)
    ubx_path: Path | None = None
    tight: object = None
    integrity: object = None
    faults: tuple = ()
    # the run-file tables and specs of registry sensors beyond the fixed fields gps / baro / odometer
    # (a new sensor's Sensor.run_section, its load_spec): ((name, section), ...), ((name, spec), ...)
    sections: tuple = ()
    sensor_specs: tuple = ()

    def section(self, name: str):
        """The run file's ``[<name>]`` table of a registry sensor (None: not read)."""
        fixed = {"gps": self.gps, "baro": self.baro, "odometer": self.odometer}
        return fixed[name] if name in fixed else dict(self.sections).get(name)

    def frame_of(self, key: str):
        """The DataFrame given in memory for log ``key`` or None (a file)."""
        return self.frames.get(key)


LOG_FIELDS = tuple(f.name for f in dataclasses.fields(LogsSection))


def frame_label(key: str) -> str:
    """The name a log given as a DataFrame goes by in messages and summary.json."""
    return f"<{key} DataFrame>"


def check_frame_filter(path, frame, filt, fdata, error_model_option=False):
    """Refuse the [filter] parts the filter of frame ``frame`` has no form for (the wander-azimuth
    filter has every error model and built-in sensor today, :func:`irsfusion.navigator.filter_setup`,
    and every registry sensor declares both frames; a sensor declaring the NED frame only would be
    refused by :func:`irsfusion.measurements.registry.check_frame`): a ConfigError naming the key.
    The gate-health recovery (``[filter.reset]``) works in both frames (``fdata``: the [filter]
    table as written, unused now). ``error_model_option``: the error model came from
    ``--error-model``."""
    if frame == "ned":
        return
    from ..catalog import nav_frame

    nf = nav_frame(frame)
    why = f'with [nav] frame = "{frame}" ({nf.label}: not available in that frame yet; use frame = "ned")'
    if filt.error_model not in nf.error_models:
        key = "--error-model" if error_model_option else where(path, "filter", "error_model")
        raise ConfigError(f"{key}: {filt.error_model!r} is not available {why}; the {nf.label} filter has "
                          f"{', '.join(nf.error_models)} only")
    from ..measurements.registry import check_frame

    check_frame(filt, frame, path, why)  # the registry's sensors: their declared frames


def _alignment_value(v, path):
    loc = where(path, "initial", "alignment")
    if isinstance(v, str):
        if v not in ("auto", "none"):
            raise ConfigError(f'{loc}: expected "auto", "none" or [t0_s, t1_s], got {v!r}')
        return v
    if isinstance(v, list) and len(v) == 2 and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
        t0, t1 = float(v[0]), float(v[1])
        if not (math.isfinite(t0) and math.isfinite(t1) and t1 > t0):
            raise ConfigError(f"{loc}: the window [t0_s, t1_s] needs finite t1 > t0, got {v!r}")
        return (t0, t1)
    raise ConfigError(f'{loc}: expected "auto", "none" or [t0_s, t1_s], got {v!r}')


def _shared_folder(base: Path) -> Path | None:
    """The ``shared/`` folder nearest above the run file's folder ``base`` (the run file's own
    folder, then each parent, looked at for a child named ``shared``), or None."""
    for d in (base, *base.parents):
        if (d / "shared").is_dir():
            return d / "shared"
    return None


def _log_folder(folder, base, path):
    """[logs] folder: ${IRSFUSION_SHARED} -> that environment variable, else the nearest shared/
    folder above the run file (:func:`_shared_folder`; for a checkout, the one beside it); a
    relative folder is taken from the run file's folder."""
    import os

    shared = os.environ.get("IRSFUSION_SHARED") or _shared_folder(Path(base).resolve())
    if SHARED_VAR in folder and shared is None:
        raise ConfigError(f"{where(path, 'logs', 'folder')}: {folder!r} names {SHARED_VAR}, but $IRSFUSION_SHARED is not "
                          f"set and no shared/ folder is above {base}")
    text = folder.replace(SHARED_VAR, str(shared)) if shared is not None else folder
    p = Path(text)
    p = p if p.is_absolute() else base / p
    if not p.is_dir():
        raise ConfigError(f"{where(path, 'logs', 'folder')}: folder not found: {p} (from {folder!r}; "
                          f"{SHARED_VAR} is $IRSFUSION_SHARED or the nearest shared/ folder above the run file)")
    return p


def load_runfile(path) -> RunFile:
    """Read and validate a run file; every problem is a ConfigError naming the file and key."""
    path = Path(path)
    return runfile_from_mapping(load_toml(path), path)


def _with_frames(data, frames, path):
    """The run file's content with the logs given as DataFrames (``frames``) labelled in its
    [logs] (:func:`frame_label`); a log given both ways is an error naming the key."""
    if not frames:
        return data
    lg0 = data.get("logs", {})
    if not isinstance(lg0, dict):
        raise ConfigError(f"{where(path, 'logs')}: expected a table")
    lg0 = dict(lg0)
    if lg0.get("format", "csv") != "csv":  # DataFrames are in the CSV schema
        if {"imu", "gps"} & set(frames):
            lg0["format"] = "csv"
            lg0.pop("gnss", None)
    for key in frames:
        if key in lg0:
            raise ConfigError(f"{where(path, 'logs', key)}: the {key} log is given twice (a file and a DataFrame)")
        lg0[key] = frame_label(key)
    data["logs"] = lg0
    return data


def _registry_logs(lg_data, reg, path):
    """[logs] without the sensor registry's logs (names ``reg``), and those ({name: path})."""
    if not isinstance(lg_data, dict):
        return lg_data, {}
    lg_data = dict(lg_data)
    out = {n: lg_data.pop(n) for n in reg if n in lg_data}
    for n, v in out.items():
        if not isinstance(v, str):
            raise ConfigError(f"{where(path, 'logs', n)}: expected a file path (string), got {v!r}")
    return lg_data, out


_FIXED = ("gps", "baro", "odometer")  # the registry sensors whose run-file tables are RunFile fields


def _run_sections(data, path, logs) -> dict:
    """name -> the run file's table ``[<name>]`` of every registry sensor declaring one
    (``Sensor.run_section``), in the registry's order, validated by
    :func:`irsfusion.config.from_mapping` (errors name the file and ``<name>.<key>``): read
    when its log is given (``logs``: name -> the log's path or None), a table without its log
    a ConfigError; a sensor with ``run_needs_log = False`` (GPS, whose log the run file
    requires) always read, an absent table its defaults."""
    from ..measurements.registry import sensors

    out = {}
    for name, s in sensors().items():
        if s.run_section is None:
            continue
        if s.run_needs_log and logs.get(name) is None:
            if name in data:
                a = "an" if name[0] in "aeiou" else "a"
                raise ConfigError(f"{where(path, name)}: {a} [{name}] table without [logs] {name} (the {name} log)")
            continue
        out[name] = from_mapping(s.run_section, data.get(name, {}), path, name)
    return out


def runfile_from_mapping(data, path=None, frames=None) -> RunFile:
    """:func:`load_runfile` of a run file's content given as a dict (the Python API; ``path``
    None: messages say ``<mapping>``, relative paths are taken from the current folder).
    ``frames``: logs given as DataFrames ({"imu" | "gps" | "baro" | "truth" | "odometer": df});
    a [logs] key they give may be left out (``[logs]`` as a whole too), and a file named for the
    same log is an error."""
    from ..sensors.imu import load_imu_spec

    from ..measurements.registry import log_sensors

    reg = [n for n in log_sensors() if n not in LOG_FIELDS]  # the registry's logs beyond the built-in ones
    frames = dict(frames or {})
    known_logs = ("imu", "gps", "baro", "truth", "odometer", *reg)
    unknown_frames = sorted(set(frames) - set(known_logs))
    if unknown_frames:
        raise ConfigError(f"{unknown_frames[0]}: not a log ({', '.join(known_logs)})")
    if not isinstance(data, dict):
        raise ConfigError(f"{where(path, None)}: a run file's content must be a dict, got {type(data).__name__}")
    data = _with_frames(dict(data), frames, path)
    from ..measurements.registry import sensors as _sensors

    top = _TOP_KEYS + tuple(n for n, s in _sensors().items() if s.run_section is not None and n not in _TOP_KEYS)
    unknown = sorted(set(data) - set(top))
    if unknown:
        raise ConfigError(f"{where(path, None, unknown[0])}: unknown key (known: {', '.join(top)})")
    for key in ("logs", "imu"):
        if key not in data:
            raise ConfigError(f"{where(path, key)}: required table is missing")
    for key in ("name", "description"):
        if not isinstance(data.get(key, ""), str):
            raise ConfigError(f"{where(path, None, key)}: expected a string")
    lg_data, reg_logs = _registry_logs(data["logs"], reg, path)
    lg = from_mapping(LogsSection, lg_data, path, "logs")
    base = path.parent if path is not None else Path.cwd()
    if lg.folder is not None:
        base = _log_folder(lg.folder, base, path)

    def file_of(key, value):
        if value is None:
            return None
        if key in frames:  # in memory: its label stands for the path
            return Path(frame_label(key))
        p = Path(value)
        p = p if p.is_absolute() else base / p
        if not p.is_file():
            raise ConfigError(f"{where(path, 'logs', key)}: file not found: {p}")
        return p

    gps_key = "gps" if lg.format == "csv" else "gnss"
    imu_p, gps_p = file_of("imu", lg.imu), file_of(gps_key, getattr(lg, gps_key))
    baro_p, truth_p = file_of("baro", lg.baro), file_of("truth", lg.truth)
    odo_p = file_of("odometer", lg.odometer)
    ubx_p = file_of("ubx", lg.ubx)
    tight, icfg, faults = integrity_tables(data, path, ubx_p)  # [tight], [integrity], [[faults]]
    imu = from_mapping(ImuSection, data["imu"], path, "imu")
    secs = _run_sections(data, path, {"gps": gps_p, "baro": baro_p, "odometer": odo_p, **reg_logs})
    gps, baro, odo = secs.get("gps"), secs.get("baro"), secs.get("odometer")
    init_data = dict(data.get("initial", {})) if isinstance(data.get("initial", {}), dict) else data["initial"]
    align_v = _alignment_value(init_data.pop("alignment"), path) if isinstance(init_data, dict) and "alignment" in init_data else None
    initial = from_mapping(InitialSection, init_data, path, "initial")
    if initial.group(2) is not None and align_v not in (None, "none"):
        raise ConfigError(f'{where(path, "initial", "alignment")}: roll_deg/pitch_deg/yaw_deg are given: set alignment = '
                          '"none" or remove the attitude')
    if initial.group(2) is None and align_v == "none":
        raise ConfigError(f'{where(path, "initial", "alignment")}: "none" needs roll_deg, pitch_deg and yaw_deg '
                          '(the attitude must come from somewhere)')
    fdata = data.get("filter", {})
    if isinstance(fdata, dict):
        for k in ("imu_spec", "gps_spec", "baro_spec"):
            if k in fdata:
                raise ConfigError(f"{where(path, 'filter', k)}: in a run file the filter believes the [{k[:-5]}] spec; "
                                  "give it there")
    from ..measurements.registry import sensor, split_filter

    fdata_rest, reg_cfg = split_filter(fdata, path)
    filt = from_mapping(FilterConfig, fdata_rest, path, "filter")
    if reg_cfg:
        filt = dataclasses.replace(filt, sensors=reg_cfg)
    for n in reg:
        if sensor(n).enabled(filt) and n not in reg_logs:
            raise ConfigError(f"{where(path, 'filter.' + n, 'enabled')}: true needs [logs] {n} = \"...\" (a "
                              f"{', '.join(sensor(n).columns)} log)")
    if filt.odometer.enabled and odo_p is None:
        raise ConfigError(f"{where(path, 'filter.odometer', 'enabled')}: true needs [logs] odometer = \"...\" (a "
                          "t_s, speed_mps log)")
    nav = from_mapping(NavConfig, data.get("nav", {}), path, "nav")
    check_frame_filter(path, nav.frame, filt, fdata)
    imu_spec = load_imu_spec(imu.spec, path, "imu.spec")
    specs = {n: sensor(n).load_spec(sec.spec, path, f"{n}.spec") for n, sec in secs.items()
             if sensor(n).load_spec is not None}  # GPS, baro: their spec readers, in the registry's order
    gps_spec, baro_spec = specs.get("gps"), specs.get("baro")
    return RunFile(path if path is not None else Path("<mapping>"), data.get("name", path.stem if path is not None else "logs"),
                   data.get("description", ""), lg, imu_p, gps_p, baro_p, truth_p,
                   imu, gps, baro, initial, align_v, filt, frozenset(fdata) if isinstance(fdata, dict) else frozenset(),
                   imu_spec, gps_spec, baro_spec, odo_p, odo, nav.frame, frames,
                   tuple((n, file_of(n, v)) for n, v in reg_logs.items()), ubx_p, tight, icfg, faults,
                   tuple((n, c) for n, c in secs.items() if n not in _FIXED),
                   tuple((n, c) for n, c in specs.items() if n not in _FIXED))
