"""Names and texts of the estimator's parts, one registry each, no numerics: the CLI, the scenario
and run-file loaders, the Monte Carlo statistics and the report take their choices, labels and
dimensions from here (importable without numpy or the compiled kernels, so ``irsfusion --help``
and the report stay light and the report still imports no pipeline code).

ERROR_MODELS   name -> :class:`ErrorModel` (psi, phi); the physics is in :mod:`irsfusion.errors`.
NAV_FRAMES     name -> :class:`NavFrame` (ned, wander): the frame the mechanization, the error
               model and the measurement models are written in (``[nav] frame``); the physics
               is in :mod:`irsfusion.strapdown` / :mod:`irsfusion.wander` and the filter's parts
               per frame in :mod:`irsfusion.navframe`.
MEASUREMENTS   innovations.csv ``sensor`` -> :class:`MeasurementInfo`, in the filter's order at
               one IMU sample; the models are in :mod:`irsfusion.measurements`.
SENSORS        the sensor registry: one :class:`SensorEntry` line per sensor (GPS and baro, on
               the filter's compiled paths, then the others; name, the module declaring its ``SENSOR``, the NIS / report
               entries of a sensor added the registry way); the declarations are resolved by
               :mod:`irsfusion.measurements.registry`, lazily.
"""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True)
class ErrorModel:
    """One error-state model: ``code`` for the compiled kernels, ``label`` for tables, ``text``
    for the report, ``needs_T``: measurement rows are written for phi-convention errors, so a
    model whose attitude/velocity errors differ maps them by H_model = H_phi T
    (:func:`irsfusion.errors.fill_T`)."""

    name: str
    code: int
    label: str
    text: str
    needs_T: bool


ERROR_MODELS = {
    "psi": ErrorModel("psi", 0, "psi angle",
                      "psi-angle error model (attitude error against the computed navigation frame)", True),
    "phi": ErrorModel("phi", 1, "phi angle",
                      "phi-angle error model (attitude error against the true navigation frame)", False),
}
ERROR_MODEL_NAMES = tuple(ERROR_MODELS)


def error_model(name) -> ErrorModel:
    """The registered model of a name (or of a code); ValueError naming the choices otherwise."""
    for m in ERROR_MODELS.values():
        if name == m.name or (not isinstance(name, (str, bool)) and name == m.code):
            return m
    raise ValueError(f"error model must be one of {', '.join(ERROR_MODEL_NAMES)}, got {name!r}")


@dataclasses.dataclass(frozen=True)
class NavFrame:
    """One navigation (mechanization) frame: ``label`` for tables, ``text`` for the report,
    ``error_models`` the error models written for it, ``nav_size`` the floats of its state row."""

    name: str
    label: str
    text: str
    error_models: tuple[str, ...]
    nav_size: int


NAV_FRAMES = {
    "ned": NavFrame("ned", "NED", "north-east-down local-level frame (latitude, longitude, height; |lat| <= 89 deg)",
                    ("psi", "phi"), 10),
    # thesis Sec. II.1.5, Eq. II.5: alpha_dot = -lon_dot sin(lat) (irsfusion.wander)
    "wander": NavFrame("wander", "wander azimuth",
                       "wander-azimuth frame (C_e^w and height; no vertical transport rate, valid over the poles)",
                       ("psi", "phi"), 17),  # phi against the true wander frame (wander_errors, phi form)
}
NAV_FRAME_NAMES = tuple(NAV_FRAMES)


def nav_frame(name) -> NavFrame:
    """The registered frame of a name; ValueError naming the choices otherwise."""
    if name not in NAV_FRAMES:
        raise ValueError(f"frame must be one of {', '.join(repr(f) for f in NAV_FRAME_NAMES)}, got {name!r}")
    return NAV_FRAMES[name]


@dataclasses.dataclass(frozen=True)
class MeasurementInfo:
    """What a summary, a NIS statistic and a report page need to know about a measurement:
    ``name`` (innovations.csv sensor), ``title`` (page titles), ``phrase`` (inside sentences),
    ``dim``, ``unit`` and the names of its ``components``; ``summary_key`` the prefix of its
    accepted/rejected counts in summary.json; ``optional``: only in filters configured for it
    (tables list it only when it was used)."""

    name: str
    title: str
    phrase: str
    dim: int
    unit: str
    components: tuple[str, ...]
    summary_key: str
    optional: bool = False


@dataclasses.dataclass(frozen=True)
class SensorEntry:
    """One line of the sensor registry: ``name`` (the key of its table in the filter's mapping of
    tables, of its scenario section ``[<name>]`` and ``[filter.<name>]``, of its run-file log
    ``[logs] <name>``), ``module`` the importable module whose ``SENSOR``
    (:class:`irsfusion.measurements.registry.Sensor`) declares the rest, ``infos`` the
    :class:`MeasurementInfo` of its measurements when they are not among the built-in ones below
    (summaries, NIS statistics and report pages take them from :data:`MEASUREMENTS`)."""

    name: str
    module: str
    infos: tuple = ()


_BUILTIN = (
    MeasurementInfo("gps_pos", "GPS position", "GPS position", 3, "m", ("north", "east", "down"), "gps"),
    MeasurementInfo("gps_vel", "GPS velocity", "GPS velocity", 3, "m/s", ("north", "east", "down"), "gps_vel"),
    MeasurementInfo("baro", "Baro altitude", "baro altitude", 1, "m", ("altitude",), "baro"),
    MeasurementInfo("zupt", "Zero velocity (ZUPT)", "zero velocity", 3, "m/s", ("north", "east", "down"), "zupt",
                    True),
    MeasurementInfo("zaru", "Zero angular rate (ZARU)", "zero angular rate", 3, "rad/s", ("x", "y", "z"), "zaru", True),
    MeasurementInfo("nhc", "Non-holonomic constraint (NHC)", "non-holonomic constraint", 2, "m/s", ("lateral", "vertical"),
                    "nhc", True),
    MeasurementInfo("odo", "Odometer speed", "odometer speed", 1, "m/s", ("speed",), "odo", True),
)
# the sensor registry, in the filter's order at one IMU sample (GPS and baro first: their updates
# run on the filter's compiled paths, registry.fast_paths; their gate-health hooks run first): a
# new sensor is one line here plus its module
SENSORS = (
    SensorEntry("gps", "irsfusion.measurements.gps_sensor"),
    SensorEntry("baro", "irsfusion.measurements.baro_sensor"),
    SensorEntry("zupt", "irsfusion.measurements.zupt"),
    SensorEntry("nhc", "irsfusion.measurements.nhc"),
    SensorEntry("odometer", "irsfusion.measurements.odometer"),
    SensorEntry("mag", "irsfusion.measurements.magnetometer", (MeasurementInfo("mag", "Magnetometer heading", "magnetometer heading", 1, "rad", ("heading",), "mag", True),)),
    SensorEntry("gnss", "irsfusion.measurements.gnss_tight"),  # tight GNSS: pseudorange + Doppler, clock states
)
# names a user's sensor may not take (measurements.registry.check_declaration; its name is the key
# of its [<name>] and [filter.<name>] tables): the top-level tables of scenarios, route scenarios
# and run files, and [filter]'s own keys (tests/test_sensor_states.py checks these against
# scenario._TOP_KEYS, scenario._ROUTE_TOP_KEYS, recorded.runfile._TOP_KEYS and FilterConfig)
TOP_LEVEL_TABLES = ("baro", "description", "faults", "filter", "gnss", "gnss_fault", "gps", "imu", "initial", "integrity", "logs",
                    "name", "nav", "odometer", "route", "seed", "segment", "tight", "vibration")
FILTER_KEYS = ("error_model", "imu_spec", "gps_spec", "baro_spec", "scale_factor_states", "gps_error_states",
               "cov_interval_s", "gate_probability", "gnss_gate_probability", "init_pos_sd_m", "init_vel_sd_mps",
               "init_att_sd_deg", "gps_velocity", "imu_equivalent_noise", "misalignment_states", "bias_gm_states",
               "zupt", "reset", "nhc", "odometer", "gps_lever_arm_states", "gps_lever_arm_sd_m",
               "gps_time_offset_states", "gps_time_offset_sd_s", "mounting", "sensors")
MEASUREMENTS = {m.name: m for m in _BUILTIN + tuple(i for e in SENSORS for i in e.infos)}
# the measurements whose innovations.csv columns are written only when they are present (the
# registry's new sensors: the tables of runs without them keep their columns)
PRESENT_ONLY = frozenset(i.name for e in SENSORS for i in e.infos)
