"""irsfusion: strapdown IRS mechanization fused with GPS and a barometric altimeter.

Conventions (written once; the README repeats them)
---------------------------------------------------
Frames
    i  inertial (ECI), e  earth-fixed (ECEF, WGS-84), n  local navigation frame North-East-Down,
    b  body frame Forward-Right-Down (FRD), fixed to the IMU.
Naming
    ``vec_a``  a vector resolved in frame a (``omega_ie_n`` is Omega_ie in n);
    ``mat_ab`` a direction cosine matrix that projects a vector from frame b into frame a
    (``vec_a = mat_ab @ vec_b``). The thesis's C_n^b (Eq. II.4) is ``mat_bn``; C_e^n (Eq. II.3)
    is ``mat_ne``.
Quaternions
    Hamilton, scalar first ``[q0, q1, q2, q3] = [w, x, y, z]``. ``quat_nb`` rotates b into n,
    i.e. ``quat_to_mat(quat_nb) == mat_nb``.
Euler angles
    roll, pitch, yaw = rotations about x, y, z applied in the sequence yaw (z), then pitch (y'),
    then roll (x'') -- the aerospace ZYX sequence; ``mat_nb = Rz(yaw) Ry(pitch) Rx(roll)``.
Units
    SI and radians inside the package. Datasheet units (deg, deg/h, ug, ppm, deg/sqrt(h)) only at
    the edges -- in TOML files and CSV columns whose names carry the unit (``lat_deg``,
    ``gyro_bias_dph``) -- converted in :mod:`irsfusion.units`.
Time index
    IMU row k holds the increments over (t_{k-1}, t_k]; the navigation state of row k is at t_k.
Error-state attitude
    phi: small angle between the computed body attitude and the true navigation frame
         (``mat_nb_computed = (I - [phi x]) mat_nb_true``).
    psi: small angle between the computed body attitude and the *computed* navigation frame
         (the frame at the computed position); ``phi = psi + dtheta`` with dtheta the angle
         between the true and computed navigation frames due to position error.

Python API (the jobs of the command line; importing irsfusion stays cheap, the numerical
modules load when a function is first called)
----------
load_scenario  a scenario from a file, a bundled name or a dict
presets        the bundled scenario and sensor-spec names
simulate_scenario  truth, IMU, GPS and baro tables
free_inertial  the free-inertial solution and its errors
aided          the GPS/baro-aided error-state filter
compare        simulate once, free-inertial and aided side by side
monte_carlo    a seeded Monte Carlo campaign with covariance analysis
run_logs       recorded logs (files or pandas DataFrames) through alignment, free and aided
report_pdf     the PDF report of an output directory or of a result
AidedFilter    the aided filter stepped by the caller (propagate, update_gps, update_baro)
Sensor, SensorState  a whole sensor declared in your own script (sections, simulator, table,
               measurement model, own states), passed as ``sensors=[...]`` (docs/extending.md)
MeasurementInfo  a measurement's report / NIS texts (title, dimension, unit): ``Sensor(infos=...)``
extended_sensors  the sensor registry with your declarations, for a ``with`` block
plot_error     errors against truth with the filter's 3-sigma band (matplotlib)
plot_nees      NEES at the GPS epochs with its chi-square band (matplotlib)
tune           the IMU and GPS noise identified from a recorded log (tuned spec files)
Each returns a :class:`Result` (``tables``: DataFrames with the CSV column names, ``summary``).
"""

from ._version import __version__
from . import jitcache as _jitcache

# numba's cache folder, handed to numba.config before any kernel module decorates (jitcache.py);
# os.environ is left unchanged (the BLAS thread limit is scoped: blasthreads.py)
_jitcache.configure()

# (simulate_scenario / report_pdf: the names simulate and report are the sub-modules)
from .api import (Result, aided, compare, free_inertial, load_scenario, monte_carlo, presets,  # noqa: E402
                  report_pdf, run_logs, simulate_scenario, tune)

__all__ = ["Result", "aided", "compare", "free_inertial", "load_scenario", "monte_carlo", "presets", "report_pdf",
           "run_logs", "simulate_scenario", "tune", "AidedFilter", "plot_error", "plot_nees", "UserMeasurement",
           "NavView", "Sensor", "SensorState", "MeasurementInfo", "extended_sensors", "__version__"]

_LAZY = {"AidedFilter": "stepfilter", "plot_error": "plots", "plot_nees": "plots",
         "UserMeasurement": "measurements.user", "NavView": "measurements.user", "Sensor": "measurements.registry",
         "SensorState": "measurements.registry", "extended_sensors": "measurements.registry",
         "MeasurementInfo": "catalog"}


_RENAMED = {"extended_sensors": "extended"}


def __getattr__(name):  # the names whose modules import numpy / matplotlib: loaded on first use
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), _RENAMED.get(name, name))
    raise AttributeError(f"module 'irsfusion' has no attribute {name!r}")
