"""Measurement models as values: one interface, used alike by the filter loop
(:func:`irsfusion.navigator.run_aided_chunk`), the covariance analysis
(:func:`irsfusion.covariance.covariance_analysis`) and the Monte Carlo NIS statistics.

A measurement model (:class:`~.base.Measurement`) holds its noise and geometry and, for one chunk
of a run, its epochs: ``rows`` (the IMU sample each epoch is applied at) and the data of each.
For epoch ``j`` with the filter's view :class:`~.base.Epoch` (navigation state, accumulated
sensor-error estimates, last increments) it gives ``measure(j, ep) -> (z, H, R)`` or None (no
update at this epoch), with the package's innovation convention
    z = (INS-predicted quantity) - (measured quantity) = H dx + v,  v ~ N(0, R),
H written for phi-convention navigation errors (the filter maps it by T for psi,
:data:`irsfusion.catalog.ERROR_MODELS`); ``blocks`` the state blocks it contributes to the
layout (:mod:`irsfusion.state`). A high-rate scalar model may in addition expose its sparse row
(``row() -> (idx, val)``) and be applied inside the compiled loop (``compiled = True``: baro).

The sensor registry (:mod:`.registry`, its lines :data:`irsfusion.catalog.SENSORS`) is what the
filter, the simulation, the loaders, the covariance analysis and the writers iterate over: each
sensor's module declares ``SENSOR`` (GPS and baro on the filter's compiled paths, declared in
:mod:`.gps_sensor` and :mod:`.baro_sensor`; ZUPT and NHC derived from the IMU stream; the
odometer and the magnetometer with their own tables). :data:`MODELS` (innovations.csv sensor -> class) and
:data:`IMU_DERIVED` are kept as an index of the package's models (the filter reads the
registry); names, titles and dimensions for summaries and report pages are in
:data:`irsfusion.catalog.MEASUREMENTS`.
"""

from . import nhc, zupt
from .base import Epoch, Measurement, apply_epoch
from .baro import Baro
from .gps import GpsPosition, GpsVelocity
from .nhc import NhcConfig, NonHolonomic
from .odometer import Odometer, OdometerConfig
from .zupt import ZeroAngularRate, ZeroVelocity, ZuptConfig

MODELS = {m.name: m for m in (Baro, GpsPosition, GpsVelocity, ZeroVelocity, ZeroAngularRate, NonHolonomic,
                                Odometer)}
IMU_DERIVED = {"zupt": zupt, "nhc": nhc}

__all__ = ["Epoch", "Measurement", "apply_epoch", "Baro", "GpsPosition", "GpsVelocity", "ZeroVelocity",
           "ZeroAngularRate", "ZuptConfig", "NonHolonomic", "NhcConfig", "Odometer", "OdometerConfig", "MODELS",
           "IMU_DERIVED"]
