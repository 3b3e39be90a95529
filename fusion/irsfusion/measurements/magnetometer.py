"""Magnetometer heading aiding: the first sensor added through the sensor registry
(:mod:`irsfusion.measurements.registry`; one line in :data:`irsfusion.catalog.SENSORS`). This
module is the whole sensor: its scenario section and simulator, its log columns and reader,
its filter configuration and heading measurement, its reset hook and its registry declaration.

Earth field (the reference the heading is taken against): the geomagnetic dipole of IGRF-13, its
degree-1 Gauss coefficients at 2020.0 (Alken et al. 2021, "International Geomagnetic Reference
Field: the thirteenth generation", Earth Planets Space 73:49, Table 2: g10 = -29404.8,
g11 = -1450.9, h11 = 4652.5 nT). The degree-1 potential V = a (a/r)^2 (g . r^) with
g = (g11, h11, g10) in ECEF axes is that of a centred dipole, whose field is
    B(r) = -grad V = (a / r)^3 [3 (g . r^) r^ - g]                 (Campbell 2003, Sec. 2.3;
                                                                     Langel 1987, Eq. 4.2)
a = 6371.2 km the IGRF reference radius; resolved in NED by C_e^n (:func:`irsfusion.earth.mat_ne`).
Its declination D = atan2(B_E, B_N) and inclination I = atan(B_D / B_H) (tan I = 2 tan(lat_m)
at geomagnetic latitude lat_m, the dipole's Eq. 2.16 of Campbell) leave out the non-dipole field
(about a tenth of the total), so D can be off the full model by 10 deg and more (Algiers: dipole
D = -11.6 deg, I = 57.4 deg, B_H = 23.5 uT): the simulation and the filter use the same model,
so that is no error here (a real log needs the full IGRF / WMM declination, or a calibrated
``anomaly``); a local anomaly can be simulated (``anomaly_deg``, a rotation of the true field
about the vertical that the filter does not know).

Sensor (simulation, ``[mag]``): m = S B^b + h + w, B^b = C_b^n^T B^n the field in body axes,
S the soft-iron matrix (3 x 3, row major; identity: none), h the hard-iron offset (uT, body
axes), w white noise (``noise_ut`` per axis) (Gebre-Egziabher et al. 2006, "Calibration of
strapdown magnetometers in magnetic field domain", J. Aerosp. Eng. 19(2), Eq. 1-3;
Groves 2013 Sec. 6.1.1). Log ``mag``: ``t_s, mag_x_ut, mag_y_ut, mag_z_ut`` (uT, body axes).

Measurement (``[filter.mag]``): the filter removes its calibration, b = S_c^-1 (m - h_c), turns
the body field to NED with the INS attitude, m~^n = C~_b^n b, and takes the heading of its
horizontal part against the declination: the magnetic heading, tilt-compensated with the INS
roll and pitch (Groves 2013 Sec. 6.1.1, Eq. 6.7-6.8), is yaw_mag = yaw_INS - (alpha~ - D),
alpha~ = atan2(m~_E, m~_N), so the innovation (package convention, INS minus measured) is
    z = yaw_INS - yaw_mag = wrap(alpha~ - D),      R = sd^2 (``sd_deg``, ~1 deg).
With the phi-convention attitude error (C~_b^n = (I - [phi x]) C_b^n, :mod:`irsfusion.errors`)
m~^n = (I - [phi x]) m^n, dm = -phi x m, and with m_H^2 = m_N^2 + m_E^2
    d alpha = (m_N dm_E - m_E dm_N) / m_H^2 = (m_N m_D phi_N + m_E m_D phi_E - m_H^2 phi_D) / m_H^2
    H[0, ATT] = (m_N m_D, m_E m_D, -m_H^2) / m_H^2                         (evaluated at m~^n)
(a yaw error alone: H = -1 on phi_D, i.e. z = yaw_INS - yaw_true; the level terms are the tilt
compensation's share, which the dip m_D makes large at high inclination). The declination's
change with position (about 1e-7 rad/m) is left out of H. The filter maps H to psi by T
(``catalog.ERROR_MODELS``: H_psi = H_phi T). Epochs with a horizontal field below
``min_horizontal_ut`` (near the magnetic poles) give no update.

Wander-azimuth frame (``[nav] frame = "wander"``, :mod:`irsfusion.wander`): the same heading, the
reading turned to the computed wander axes, m~^w = C~_b^w b. x_w is true north turned by the wander
angle alpha towards west (C_n^w = Rz(alpha); Groves 2013 Sec. 5.3.5, Titterton & Weston 2004
Sec. 3.7.3), so an azimuth in w is the true one plus alpha and
    z = wrap(atan2(m~_y, m~_x) - alpha - D),    alpha = atan2(C_e^w[1, 2], C_e^w[0, 2])
(equal to the NED z to round-off). Its rows are in the wander filter's psi errors
(:mod:`irsfusion.wander_errors`): with the NED filter's attitude error against the true north
frame written in wander axes, phi_N = psi + Theta_w dr + e_z (-tan(lat) n_h . Theta_w dr) (the
level turn Theta_w dr = J K_w dr_h of the frame moved to the true position, wander_errors'
phi form, and the turn of north about the vertical with it, the NED Theta's third row
-tan(lat) dr_E / (N + h), n_h = (cos alpha, sin alpha) the north direction in w), the row
H_phi = h_att (as above, m~ in w) becomes
    H[0, ATT] = h_att,   H[0, POS] = (h_att[:2] - h_att[2] tan(lat) n_h) Theta_w[:2]
the NED filter's row H_phi T to first order (the declination's change with position left out as
there), so at mid latitude the two filters give the same solution.

Latitude rule (``max_lat_deg``, default 89 = :data:`irsfusion.wander.NED_LAT_LIMIT_DEG`): a
heading against north needs a north, whose direction turns by dr_E / (d_pole) for a displacement
dr_E at a distance d_pole from a geographic pole (the tan(lat) / (N + h) above), and the
declination D itself is undefined at the pole. At 89 deg (111 km from the pole) that is
9e-6 rad per metre of position error, 0.005 deg for 10 m against the heading's 1 deg; closer it
grows as 1 / d_pole. Readings above ``max_lat_deg`` (either hemisphere) give no update, with a
warning naming the key (once a chunk of the run: :class:`MagHeading`): the one feature of the filter refused near a pole, because it physically
needs a defined north (docs/polar.md).

Reset (``[filter.mag] reset_after_s`` > 0, with ``[filter.reset] enabled``): when the heading is
rejected for that long, the yaw variance is made diffuse and the heading applied ungated (the
gate-health rule of :mod:`irsfusion.measurements.recovery`: P^-1 -> 0 puts the state at the
measurement, Groves 2013 Sec. 3.2.4).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pandas as pd

from .. import earth
from ..attitude import quat_to_mat
from ..levelframe import lat_h
from ..state import LAT, LON, NAV_QUAT
from .base import Epoch, Measurement, epoch_rows
from .registry import Sensor

__all__ = ["MagSim", "MagConfig", "MAG_COLUMNS", "dipole_field_ned", "declination", "simulate_mag", "mag_row",
           "MagHeading", "SENSOR"]

MAG_COLUMNS = ("t_s", "mag_x_ut", "mag_y_ut", "mag_z_ut")  # magnetometer log: uT, body axes

# IGRF-13 degree-1 Gauss coefficients at 2020.0 (Alken et al. 2021, Table 2), nT
IGRF13_G10, IGRF13_G11, IGRF13_H11 = -29404.8, -1450.9, 4652.5
IGRF_RADIUS_M = 6371200.0  # the IGRF reference radius a
NT_PER_UT = 1000.0


def dipole_field_ned(lat, lon, h):
    """The IGRF-13 dipole field (module docstring) at geodetic lat, lon (rad), height h (m), in
    NED axes, uT; arrays broadcast, shape (..., 3)."""
    r = np.stack(earth.lla_to_ecef(np.asarray(lat, float), np.asarray(lon, float), np.asarray(h, float)), -1)
    rn = np.linalg.norm(r, axis=-1, keepdims=True)
    u = r / rn
    g = np.array([IGRF13_G11, IGRF13_H11, IGRF13_G10]) / NT_PER_UT  # (g11, h11, g10) in ECEF axes, uT
    b_e = (IGRF_RADIUS_M / rn) ** 3 * (3.0 * (u @ g)[..., None] * u - g)  # B = (a/r)^3 [3 (g.r^) r^ - g]
    return np.einsum("...ij,...j->...i", earth.mat_ne(lat, lon), b_e)


def declination(lat, lon, h) -> np.ndarray:
    """The dipole's declination D = atan2(B_E, B_N) (rad, east positive)."""
    b = dipole_field_ned(lat, lon, h)
    return np.arctan2(b[..., 1], b[..., 0])


def _wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _check3(name, v):
    if len(v) != 3 or not all(math.isfinite(x) for x in v):
        raise ValueError(f"{name} must be 3 finite numbers, got {list(v)!r}")


def _soft_iron(name, v) -> np.ndarray:
    if len(v) != 9 or not all(math.isfinite(x) for x in v):
        raise ValueError(f"{name} must be 9 finite numbers (a 3 x 3 matrix, row major), got {list(v)!r}")
    S = np.asarray(v, float).reshape(3, 3)
    if abs(np.linalg.det(S)) < 1e-6:
        raise ValueError(f"{name} must be an invertible matrix, got {list(v)!r}")
    return S


_IDENTITY = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


@dataclasses.dataclass(frozen=True)
class MagSim:
    """``[mag]`` of a scenario: the simulated magnetometer (module docstring)."""

    enabled: bool = True
    rate_hz: float = 10.0
    noise_ut: float = 0.1  # white noise per axis, uT
    hard_iron_ut: tuple[float, float, float] = (0.0, 0.0, 0.0)  # h, body axes
    soft_iron: tuple[float, ...] = _IDENTITY  # S, row major
    anomaly_deg: float = 0.0  # the true field turned about the vertical by this (east positive) against the model

    def validate(self):
        if not (math.isfinite(self.rate_hz) and 0.0 < self.rate_hz <= 1000.0):
            raise ValueError(f"rate_hz must be in (0, 1000], got {self.rate_hz!r}")
        if not (math.isfinite(self.noise_ut) and self.noise_ut >= 0.0):
            raise ValueError(f"noise_ut must be a finite number >= 0, got {self.noise_ut!r}")
        _check3("hard_iron_ut", self.hard_iron_ut)
        _soft_iron("soft_iron", self.soft_iron)
        if not (math.isfinite(self.anomaly_deg) and abs(self.anomaly_deg) <= 180.0):
            raise ValueError(f"anomaly_deg must be within +-180, got {self.anomaly_deg!r}")


@dataclasses.dataclass(frozen=True)
class MagConfig:
    """``[filter.mag]`` of a scenario or run file: the heading measurement (module docstring)."""

    enabled: bool = False
    sd_deg: float = 1.0  # 1-sigma of one heading
    hard_iron_ut: tuple[float, float, float] = (0.0, 0.0, 0.0)  # the calibration h_c the filter removes
    soft_iron: tuple[float, ...] = _IDENTITY  # the calibration S_c (row major)
    min_horizontal_ut: float = 5.0  # no heading from a weaker horizontal field
    reset_after_s: float = 0.0  # rejected this long: the yaw is reset to the heading (0: never)
    max_lat_deg: float = 89.0  # no heading above this |latitude| (north undefined at a pole: module docstring)

    def validate(self):
        if not (math.isfinite(self.sd_deg) and 0.0 < self.sd_deg <= 90.0):
            raise ValueError(f"sd_deg must be in (0, 90], got {self.sd_deg!r}")
        _check3("hard_iron_ut", self.hard_iron_ut)
        _soft_iron("soft_iron", self.soft_iron)
        if not (math.isfinite(self.min_horizontal_ut) and self.min_horizontal_ut > 0.0):
            raise ValueError(f"min_horizontal_ut must be a finite number > 0, got {self.min_horizontal_ut!r}")
        if not (math.isfinite(self.reset_after_s) and self.reset_after_s >= 0.0):
            raise ValueError(f"reset_after_s must be a finite number >= 0 (0: never), got {self.reset_after_s!r}")
        if not (math.isfinite(self.max_lat_deg) and 0.0 < self.max_lat_deg <= 90.0):
            raise ValueError(f"max_lat_deg must be in (0, 90], got {self.max_lat_deg!r}")


# ---- simulation ------------------------------------------------------------------------------


def mag_epochs(sec: MagSim, size: int, dt: float) -> np.ndarray:
    """The IMU-grid samples of the readings: every round(1 / (rate dt))-th after the first."""
    step = max(1, int(round(1.0 / (sec.rate_hz * dt))))
    return np.arange(step, size, step)


def mag_draws(sec: MagSim, m: int, rng: np.random.Generator) -> np.ndarray:
    """The readings' white noise (m, 3), uT."""
    return sec.noise_ut * rng.standard_normal((m, 3))


def mag_readings(sec: MagSim, sc, truth, rows, noise) -> pd.DataFrame:
    """m = S C_b^n^T B^n + h + w at the truth's samples ``rows`` (module docstring)."""
    rows = np.asarray(rows, np.int64)
    b_n = dipole_field_ned(truth.lat[rows], truth.lon[rows], truth.alt[rows])
    if sec.anomaly_deg:  # the true field turned about the vertical (east positive)
        a = math.radians(sec.anomaly_deg)
        rz = np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0], [0.0, 0.0, 1.0]])
        b_n = b_n @ rz.T
    S = _soft_iron("soft_iron", sec.soft_iron)
    m = np.empty((len(rows), 3))
    for i, k in enumerate(rows):
        c_nb = np.asarray(quat_to_mat(tuple(truth.quat_nb[k])), float)
        m[i] = S @ (c_nb.T @ b_n[i])
    m += np.asarray(sec.hard_iron_ut, float) + noise
    return pd.DataFrame({MAG_COLUMNS[0]: np.asarray(truth.t, float)[rows], **{c: m[:, i] for i, c in
                                                                              enumerate(MAG_COLUMNS[1:])}})


def simulate_mag(sec: MagSim, truth, rng: np.random.Generator, sc=None) -> pd.DataFrame:
    """The whole flight's readings (:func:`mag_epochs`, :func:`mag_draws`, :func:`mag_readings`)."""
    rows = mag_epochs(sec, len(truth.t), float(truth.dt))
    return mag_readings(sec, sc, truth, rows, mag_draws(sec, len(rows), rng))


def load_mag(path) -> pd.DataFrame:
    """A magnetometer log (:data:`MAG_COLUMNS`), a CSV file or a DataFrame, checked by the
    package's table rules (:func:`irsfusion.logs.tables.load_columns`); a field above 1000 uT
    (20 times the earth's) is refused with its line (a log in nT, not uT)."""
    from ..logs.schema import LogError
    from ..logs.tables import load_columns

    def check(p, df, lines):
        big = np.flatnonzero((np.abs(df[list(MAG_COLUMNS[1:])].to_numpy()) > 1000.0).any(axis=1))
        if len(big):
            raise LogError(f"{p}: line {int(lines[big[0]])}: a field component above 1000 uT (mag_*_ut are in uT; "
                           "the earth's field is 25-65 uT)")

    return load_columns(path, MAG_COLUMNS, check)


# ---- the measurement -------------------------------------------------------------------------


POLAR_WARNING = ("filter.mag.max_lat_deg: magnetometer headings above the latitude limit give no update (a "
                 "heading against north needs a north: undefined at a geographic pole; docs/polar.md)")


def _level_reading(c_lb, m_body, cfg: MagConfig):
    """(m~^L, m_H^2) the calibrated reading turned to the level frame L by the INS attitude
    C_b^L (module docstring: b = S_c^-1 (m - h_c), m~^L = C~_b^L b)."""
    S = _soft_iron("soft_iron", cfg.soft_iron)
    b = np.linalg.solve(S, np.asarray(m_body, float) - np.asarray(cfg.hard_iron_ut, float))
    m = np.asarray(c_lb, float) @ b
    return m, m[0] * m[0] + m[1] * m[1]


def _above_limit(lat, cfg: MagConfig) -> bool:
    """The latitude rule (module docstring): True above ``max_lat_deg`` (either hemisphere)."""
    return abs(lat) > math.radians(cfg.max_lat_deg)


def mag_row(nav, m_body, cfg: MagConfig, n: int, att: slice, pos: slice | None = None):
    """(z (1,), H (1, n)) of one reading (module docstring): nav the frame's state row (NED (10,)
    or wander WNAV (17,): :func:`mag_row_wander`, which needs ``pos``, the position columns),
    m_body (3,) the raw reading (uT), ``att`` the attitude columns of the layout; None when the
    horizontal field is below ``min_horizontal_ut`` or the latitude above ``max_lat_deg``."""
    from ..wander import WNAV_SIZE

    if len(nav) == WNAV_SIZE:
        return mag_row_wander(nav, m_body, cfg, n, att, pos)
    m, mh2 = _level_reading(quat_to_mat(tuple(nav[NAV_QUAT])), m_body, cfg)  # m~^n: the reading in NED
    if _above_limit(nav[LAT], cfg) or mh2 < cfg.min_horizontal_ut ** 2:
        return None
    d = float(declination(nav[LAT], nav[LON], nav[2]))
    H = np.zeros((1, n))
    H[0, att] = np.array([m[0] * m[2], m[1] * m[2], -mh2]) / mh2
    return np.array([_wrap(math.atan2(m[1], m[0]) - d)]), H


def mag_row_wander(w, m_body, cfg: MagConfig, n: int, att: slice, pos: slice):
    """:func:`mag_row` in the wander-azimuth frame (module docstring): w the WNAV row (17,),
    the row in the wander filter's psi errors."""
    from .. import wander

    c = tuple(float(x) for x in w[:9])
    m, mh2 = _level_reading(quat_to_mat(tuple(w[wander.QW:wander.QW + 4])), m_body, cfg)  # m~^w
    lat = float(wander.latitude(c))
    if _above_limit(lat, cfg) or mh2 < cfg.min_horizontal_ut ** 2:
        return None
    h = float(w[wander.HGT])
    alpha = math.atan2(c[5], c[2])  # C_n^w = Rz(alpha) (wander module docstring)
    d = float(declination(lat, math.atan2(-c[7], -c[6]), h))
    h_att = np.array([m[0] * m[2], m[1] * m[2], -mh2]) / mh2
    kxx, kxy, kyy = wander.curvature(c, h)
    theta = np.array([[kxy, kyy, 0.0], [-kxx, -kxy, 0.0]])  # Theta_w's level rows (J K_w)
    cos2 = c[2] * c[2] + c[5] * c[5]  # cos^2(lat)
    tan_n = -c[8] * np.array([c[2], c[5]]) / cos2  # tan(lat) n_h = sin(lat) (C02, C12) / cos^2(lat)
    H = np.zeros((1, n))
    H[0, att] = h_att
    H[0, pos] = (h_att[:2] - h_att[2] * tan_n) @ theta
    return np.array([_wrap(math.atan2(m[1], m[0]) - alpha - d)]), H


class MagHeading(Measurement):
    """The magnetometer heading of a chunk (module docstring)."""

    name = "mag"
    dim = 1

    def __init__(self, layout, cfg: MagConfig, rows=None, field=None):
        self.layout, self.cfg = layout, cfg
        self.rows = np.zeros(0, np.int64) if rows is None else np.asarray(rows, np.int64)
        self.field = np.zeros((0, 3)) if field is None else np.asarray(field, float)
        self.r = np.array([[math.radians(cfg.sd_deg) ** 2]])
        self.warned = False  # the latitude rule's warning given in this chunk

    def measure(self, j: int, ep: Epoch):
        zh = mag_row(ep.nav, self.field[j], self.cfg, self.layout.n, self.layout.ATT, self.layout.POS)
        if zh is None and not self.warned and _above_limit(lat_h(ep.nav)[0], self.cfg):
            import warnings

            warnings.warn(POLAR_WARNING, UserWarning, stacklevel=2)  # once a chunk (the latitude rule)
            self.warned = True
        return None if zh is None else (zh[0], zh[1], self.r)


def config(cfg) -> MagConfig:
    """The ``[filter.mag]`` of a FilterConfig (its default when absent)."""
    from .registry import filter_section

    return filter_section(cfg, "mag")


def for_chunk(setup, t, table) -> list:
    """The heading model with the readings of the chunk on sample times t (those whose IMU sample
    is t[1:]: a reading at or before t[0] belongs to the previous chunk)."""
    cfg = config(setup.cfg)
    if table is None or not len(table):
        return [MagHeading(setup.layout, cfg)]
    idx, _, ok = epoch_rows(t, table["t_s"].to_numpy())
    vals = table[list(MAG_COLUMNS[1:])].to_numpy(float)[ok]
    later = idx > 0
    return [MagHeading(setup.layout, cfg, idx[later], vals[later])]


def recover(tracker, resets, reset_cfg, res, at, ep, x, P, to_model, lay, setup, marks):
    """The heading's gate-health reset (module docstring): after ``reset_after_s`` of rejected
    headings, the yaw variance diffuse and the heading applied ungated (one resets.csv row)."""
    from .recovery import _mark, _marked, diffuse, reset_update

    cfg = config(setup.cfg)
    if cfg.reset_after_s <= 0 or "mag" not in res:
        return x
    if not tracker.update("mag", float(ep.t), res["mag"].accepted, cfg.reset_after_s):
        return x
    streak, nrej = tracker.streak("mag")
    iy = lay.ATT.start + 2
    x0 = x.copy()
    _mark(marks, P, x0)
    diffuse(P, [(iy, 1e2)])  # yaw sd 10 rad: P^-1 ~ 0 against a 1-deg heading
    _marked(marks, P)
    m, j = at["mag"]
    zhr = m.measure(j, ep)
    if zhr is not None:
        x, P[:] = reset_update(x, P, zhr, to_model)
    dx = x - x0
    sd = (lambda sl: float(np.sqrt(np.max(np.diag(P)[sl]))))
    resets.append((float(ep.t), "mag", "YAW", streak, nrej, float(np.linalg.norm(dx[lay.POS])),
                   float(np.linalg.norm(dx[lay.VEL])), math.nan, sd(lay.POS), sd(lay.VEL),
                   math.degrees(math.sqrt(P[iy, iy])), math.degrees(float(dx[iy]))))
    tracker.clear("mag")
    return x


SENSOR = Sensor("mag", "table", for_chunk, lambda cfg: config(cfg).enabled, "filter.mag.enabled", frames=("ned", "wander"),
                config=MagConfig, section=MagSim, epochs=mag_epochs, draw=mag_draws, readings=mag_readings,
                columns=MAG_COLUMNS, load=load_mag, recover=recover)
