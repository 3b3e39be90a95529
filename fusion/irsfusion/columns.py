"""CSV column names, defined once; every name carries its unit."""

from .catalog import MEASUREMENTS, PRESENT_ONLY

TRUTH_COLUMNS = ("t_s", "lat_deg", "lon_deg", "alt_m", "vn_mps", "ve_mps", "vd_mps", "roll_deg", "pitch_deg", "yaw_deg")
IMU_INC_COLUMNS = ("t_s", "dtheta_x_rad", "dtheta_y_rad", "dtheta_z_rad", "dv_x_mps", "dv_y_mps", "dv_z_mps")
IMU_RATE_COLUMNS = ("t_s", "gyro_x_radps", "gyro_y_radps", "gyro_z_radps", "accel_x_mps2", "accel_y_mps2", "accel_z_mps2")
GPS_COLUMNS = ("t_s", "lat_deg", "lon_deg", "alt_m")
GPS_SD_COLUMNS = ("sd_north_m", "sd_east_m", "sd_down_m")
GPS_VEL_COLUMNS = ("vn_mps", "ve_mps", "vd_mps")
GPS_VEL_SD_COLUMNS = ("sd_vn_mps", "sd_ve_mps", "sd_vd_mps")  # a fix's own velocity 1-sigma
GPS_QUALITY_COLUMN = "quality"  # a receiver's fix-quality flag ([gps] quality_accept)
BARO_COLUMNS = ("t_s", "alt_m")
ODOMETER_COLUMNS = ("t_s", "speed_mps")  # forward speed of the odometer point, signed (reverse < 0)
# the 9 navigation error components of the covariance analysis and the Monte Carlo tables; attitude:
# the error angle vector (psi or phi) in NED components, in degrees at this output edge
NAV_COMPONENTS = ("north_m", "east_m", "down_m", "vn_mps", "ve_mps", "vd_mps", "att_north_deg", "att_east_deg", "att_down_deg")
ATT_SLICE = slice(6, 9)  # the attitude components of NAV_COMPONENTS (radians inside, degrees in the tables)
ERROR_COLUMNS = (
    "err_north_m", "err_east_m", "err_down_m",
    "err_vn_mps", "err_ve_mps", "err_vd_mps",
    "err_roll_deg", "err_pitch_deg", "err_yaw_deg",
)
SD_COLUMNS = (
    "sd_north_m", "sd_east_m", "sd_down_m",
    "sd_vn_mps", "sd_ve_mps", "sd_vd_mps",
    "sd_roll_deg", "sd_pitch_deg", "sd_yaw_deg",
)
FLOAT_FORMAT = None  # pandas writes the shortest repr that round-trips: full double precision
# innovations.csv: one row per measurement update (t_s, sensor, dim, nis, accepted), then the
# innovation (measurement minus prediction, as the filter forms it: z = INS - sensor) and its
# 1-sigma sqrt(diag S) in named columns per sensor; the other sensors' columns are empty (NaN).
_UNIT_SUFFIX = {"m": "m", "m/s": "mps", "rad/s": "radps", "rad": "rad", "m/s^2": "mps2", "T": "t", "s": "s"}


def unit_suffix(unit: str, sensor: str = "") -> str:
    """The column-name suffix of a catalog unit (``m/s`` -> ``mps``); an unknown unit is a
    ValueError naming the measurement and the known units (it was a KeyError at import)."""
    try:
        return _UNIT_SUFFIX[unit]
    except KeyError:
        raise ValueError(f"catalog.MEASUREMENTS[{sensor!r}].unit: {unit!r} has no column suffix "
                         f"(known: {', '.join(_UNIT_SUFFIX)}; add it to columns._UNIT_SUFFIX)") from None


def state_columns(block) -> tuple:
    """The aided.csv columns of a generic state block (:func:`irsfusion.state.aux_block`): per
    component (estimate column, sigma column), the estimate column its declared ``columns`` or
    ``<name>_<axis>_<unit suffix>`` in lower case (no axis for a scalar block, no suffix
    without a unit: ``ALTB`` in m -> ``altb_m``, ``sd_altb_m``); values in the declared SI unit."""
    units = (block.unit,) * block.size if isinstance(block.unit, str) else tuple(block.unit)
    if block.columns:
        names = tuple(block.columns)
    else:
        axes = ("",) if block.size == 1 else tuple(block.axes)
        names = tuple("_".join(p for p in (block.name.lower(), str(a).lower(), unit_suffix(u, block.name) if u else "")
                               if p) for a, u in zip(axes, units))
    return tuple((c, f"sd_{c}") for c in names)


SENSOR_COMPONENTS = {
    "gps_pos": ("north_m", "east_m", "down_m"),
    "gps_vel": ("vn_mps", "ve_mps", "vd_mps"),
    "baro": ("alt_m",),
    # every other measurement of the registry: <sensor>_<component>_<unit> (zupt_north_mps, ...)
    **{m.name: tuple(f"{m.name}_{c}_{unit_suffix(m.unit, m.name)}" for c in m.components)
       for m in MEASUREMENTS.values() if m.name not in ("gps_pos", "gps_vel", "baro")},
}
# the named columns of every innovations.csv; a sensor added the registry way (catalog.PRESENT_ONLY)
# adds its own (PRESENT_ONLY_COMPONENTS) only to the runs that have it, after these
INNOVATION_COMPONENTS = {k: v for k, v in SENSOR_COMPONENTS.items() if k not in PRESENT_ONLY}
PRESENT_ONLY_COMPONENTS = {k: v for k, v in SENSOR_COMPONENTS.items() if k in PRESENT_ONLY}
INNOVATION_VALUE_COLUMNS = tuple(f"innov_{c}" for comps in INNOVATION_COMPONENTS.values() for c in comps)
INNOVATION_SD_COLUMNS = tuple(f"sd_innov_{c}" for comps in INNOVATION_COMPONENTS.values() for c in comps)
INNOVATION_COLUMNS = ("t_s", "sensor", "dim", "nis", "accepted") + INNOVATION_VALUE_COLUMNS + INNOVATION_SD_COLUMNS
