"""Satellite-receiver geometry: line of sight, azimuth/elevation, the Sagnac-corrected geometric
range and range rate and their Jacobians with respect to the receiver position and velocity.

The satellite position of an ephemeris is ECEF at the transmit time t_tx; the receiver is ECEF at
the receive time t_rx = t_tx + tau. During the transit tau the ECEF frame turns by omega_e * tau
about z, so the satellite position in the receive-time frame is R3(omega_e tau) r_s (Groves 2013
Sec. 8.5.3, Eq. 8.34-8.36; IS-GPS-200 20.3.3.4.3.4 "earth rotation correction"). Neglecting it
costs up to omega_e |r_s| |r_r| / c ~ 40 m of range (tens of metres of position, Groves Sec. 8.5.3).

All functions are pure and vectorised over satellites (rows).
"""

from dataclasses import dataclass

import numpy as np

from .. import earth

C_LIGHT = 299792458.0  # speed of light in vacuum, m/s (IS-GPS-200 20.3.4.3)
OMEGA_E_GPS = 7.2921151467e-5  # WGS-84 earth rotation rate used by GPS, rad/s (IS-GPS-200 Table 20-IV)
F_L1 = 1575.42e6  # GPS L1 carrier frequency, Hz (IS-GPS-200 3.3.1.1)
LAMBDA_L1 = C_LIGHT / F_L1  # GPS L1 wavelength, m (~0.1903 m)

_SAGNAC_ITERATIONS = 3  # tau converges by ~1e-5 relative per pass (omega_e |r_s| / c): 3 passes < 1 um


def _rotate_z(c, s, v):
    """R3(theta) v for each row, theta given by its cosine c (n,) and sine s (n,), v (n, 3): the
    coordinate rotation of a frame turned by theta about z written out, R3 = [[c, s, 0], [-s, c, 0],
    [0, 0, 1]] (Groves 2013 Eq. 8.35, exact form; IS-GPS-200 20.3.3.4.3.4)."""
    x, y = v[:, 0], v[:, 1]
    out = np.empty((len(v), 3))  # the columns written in place (np.stack's bits, without its machinery)
    out[:, 0] = c * x + s * y
    out[:, 1] = c * y - s * x
    out[:, 2] = v[:, 2]
    return out


def _norm(d):
    """Euclidean norm of each row of d (n, 3)."""
    return np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2])


def _as_sat(sat_ecef, name="sat_ecef"):
    a = np.asarray(sat_ecef, float)
    if a.ndim == 1:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"{name} must have shape (n, 3), got {np.shape(sat_ecef)}")
    return a


def _as_rx(rx_ecef, name="rx_ecef"):
    a = np.asarray(rx_ecef, float)
    if a.shape != (3,):
        raise ValueError(f"{name} must have shape (3,), got {np.shape(rx_ecef)}")
    return a


def _sagnac_solution(sat, rx):
    """Solve rho = |R3(omega_e rho / c) r_s - r_r| by fixed-point iteration for all satellites at
    once (rows of sat); returns rho, the rotated satellite positions and the cosine and sine of
    the rotation angle omega_e tau the rotated positions were formed with."""
    rho = _norm(sat - rx)
    for _ in range(_SAGNAC_ITERATIONS):
        th = OMEGA_E_GPS * rho / C_LIGHT
        c, s = np.cos(th), np.sin(th)
        sat_rx = _rotate_z(c, s, sat)
        rho = _norm(sat_rx - rx)
    return rho, sat_rx, c, s


def _sagnac_factor(sat, los, rho):
    """k = 1 - u . (dR3/dtau r_s) / c: the factor by which the dependence of the transit time on
    the range scales every derivative of rho (differentiating rho = |R3(omega rho/c) r_s - r_r|
    implicitly); k - 1 is about omega_e |r_s| / c ~ 6e-6. dR3/dtheta r = (-s x + c y, -c x - s y, 0)
    (the derivative of Groves Eq. 8.35), times d theta / d tau = omega_e."""
    th = OMEGA_E_GPS * rho / C_LIGHT
    c, s = np.cos(th), np.sin(th)
    x, y = sat[:, 0], sat[:, 1]
    dot = los[:, 0] * (c * y - s * x) - los[:, 1] * (c * x + s * y)
    return 1.0 - OMEGA_E_GPS * dot / C_LIGHT


def sagnac_range(sat_ecef, rx_ecef):
    """Geometric range with the Sagnac (earth rotation during transit) correction.

    sat_ecef: (n, 3) satellite ECEF positions at their transmit times, m.
    rx_ecef: (3,) receiver ECEF position at the receive time, m.
    Returns (range_m (n,), los_unit (n, 3)): rho = |R3(omega_e tau) r_s - r_r| with tau = rho / c
    (Groves Eq. 8.34-8.36; IS-GPS-200 20.3.3.4.3.4), and the unit line of sight from the receiver
    to the rotated satellite position (receive-time ECEF). To first order in omega_e tau this is
    RTKLIB's |r_s - r_r| + omega_e (x_s y_r - y_s x_r) / c (tests/test_gnss_geometry.py).
    """
    sat, rx = _as_sat(sat_ecef), _as_rx(rx_ecef)
    rho, sat_rx, _, _ = _sagnac_solution(sat, rx)
    return rho, (sat_rx - rx) / rho[:, None]


def range_rate(sat_ecef, sat_vel, rx_ecef, rx_vel):
    """Time derivative of :func:`sagnac_range` when satellite and receiver move with the given
    ECEF velocities (m/s), shape (n,) in m/s.

    Differentiating rho = |R3(omega_e rho / c) r_s - r_r| (Groves Eq. 8.44-8.46 with the
    Sagnac-rotated satellite state): rho_dot = u . (R3 v_s - v_r) / k, with u the line of sight
    and k = 1 - u . (dR3/dtau r_s) / c the transit-time factor (~1 - 6e-6). The pseudorange rate
    the receiver measures is this plus c (clock drift_rx - clock drift_sat).
    """
    sat, rx = _as_sat(sat_ecef), _as_rx(rx_ecef)
    vs, vr = _as_sat(sat_vel, "sat_vel"), _as_rx(rx_vel, "rx_vel")
    rho, sat_rx, c, s = _sagnac_solution(sat, rx)
    los = (sat_rx - rx) / rho[:, None]
    k = _sagnac_factor(sat, los, rho)
    return np.sum(los * (_rotate_z(c, s, vs) - vr), axis=1) / k


def range_jacobian(sat_ecef, rx_ecef):
    """d rho / d r_r, shape (n, 3): -u / k (implicit derivative of the Sagnac range; the usual
    -u to ~6e-6 relative). A pseudorange row of the geometry matrix is [d rho/d r_r, 1]."""
    sat, rx = _as_sat(sat_ecef), _as_rx(rx_ecef)
    rho, sat_rx, _, _ = _sagnac_solution(sat, rx)
    los = (sat_rx - rx) / rho[:, None]
    return -los / _sagnac_factor(sat, los, rho)[:, None]


def range_and_jacobian(sat_ecef, rx_ecef):
    """(range_m, los_unit, d rho / d r_r) of :func:`sagnac_range` and :func:`range_jacobian` from
    one Sagnac solution (Groves 2013 Eq. 8.34-8.36; the implicit derivative -u / k): the same
    operations as the two, so the same bits, at the cost of one (the least-squares fix's
    iteration, gnss/lsq_fix.py)."""
    sat, rx = _as_sat(sat_ecef), _as_rx(rx_ecef)
    rho, sat_rx, _, _ = _sagnac_solution(sat, rx)
    los = (sat_rx - rx) / rho[:, None]
    return rho, los, -los / _sagnac_factor(sat, los, rho)[:, None]


def range_rate_jacobians(sat_ecef, sat_vel, rx_ecef, rx_vel):
    """Jacobians of :func:`range_rate`: (d rho_dot / d r_r (n, 3), d rho_dot / d v_r (n, 3)).

    d/d v_r = -u / k exactly. d/d r_r = -(I - u u^T) (R3 v_s - v_r) / (rho k): the turning of the
    line of sight (Groves Eq. 14.126's neglected term, ~1e-4 (m/s)/m); the transit-time dependence
    of R3 and k adds < 1e-5 relative, which is neglected.
    """
    sat, rx = _as_sat(sat_ecef), _as_rx(rx_ecef)
    vs, vr = _as_sat(sat_vel, "sat_vel"), _as_rx(rx_vel, "rx_vel")
    geo = tight_geometry(sat, vs, rx, vr)
    return geo.jrr_r, geo.jrr_v


@dataclass(frozen=True)
class TightGeometry:
    """Every geometric quantity of the tight rows of one epoch from one Sagnac solution
    (:func:`tight_geometry`): range ``rho`` (n,) m, unit line of sight ``los`` (n, 3), range rate
    ``rate`` (n,) m/s, d rho / d r_r ``j_r`` (n, 3), d rho_dot / d r_r ``jrr_r`` (n, 3) 1/s and
    d rho_dot / d v_r ``jrr_v`` (n, 3), all ECEF."""

    rho: np.ndarray
    los: np.ndarray
    rate: np.ndarray
    j_r: np.ndarray
    jrr_r: np.ndarray
    jrr_v: np.ndarray


def tight_geometry(sat_ecef, sat_vel, rx_ecef, rx_vel) -> TightGeometry:
    """:func:`sagnac_range`, :func:`range_rate`, :func:`range_jacobian` and
    :func:`range_rate_jacobians` of the satellites (rows) for one receiver state, from a single
    Sagnac light-time solution on the (n, 3) array (Groves 2013 Sec. 8.5.3; IS-GPS-200
    20.3.3.4.3.4) instead of one per function: the tight filter's rows of an epoch."""
    sat, rx = _as_sat(sat_ecef), _as_rx(rx_ecef)
    vs, vr = _as_sat(sat_vel, "sat_vel"), _as_rx(rx_vel, "rx_vel")
    rho, sat_rx, c, s = _sagnac_solution(sat, rx)
    los = (sat_rx - rx) / rho[:, None]
    k = _sagnac_factor(sat, los, rho)
    dv = _rotate_z(c, s, vs) - vr  # R3 v_s - v_r (Groves Eq. 8.44-8.46, Sagnac-rotated)
    rate = np.sum(los * dv, axis=1) / k
    perp = dv - np.sum(los * dv, axis=1)[:, None] * los  # (I - u u^T) (R3 v_s - v_r)
    j_v = -los / k[:, None]
    return TightGeometry(rho, los, rate, j_v, -perp / (rho * k)[:, None], j_v)


def line_of_sight(sat_ecef, rx_ecef):
    """Unit vectors from the receiver to the satellites, ECEF, without the Sagnac rotation, (n, 3)."""
    sat, rx = _as_sat(sat_ecef), _as_rx(rx_ecef)
    d = sat - rx
    return d / np.linalg.norm(d, axis=1)[:, None]


def az_el(rx_lla, sat_ecef):
    """Azimuth (from north, clockwise, in [0, 2 pi)) and elevation (rad) of each satellite.

    rx_lla = (lat_rad, lon_rad, h_m) of the receiver; sat_ecef (n, 3), m. The line of sight in ECEF
    is projected into the local NED frame by C_e^n (Groves Eq. 8.39-8.40, 2.150); the geometry is
    not Sagnac-rotated (omega_e tau ~ 5.5e-6 rad turns the direction by < 1e-5 rad, ~2 arcsec).
    """
    lat, lon, h = (float(v) for v in rx_lla)
    rx = np.array(earth.lla_to_ecef(lat, lon, h), float)
    u_n = line_of_sight(sat_ecef, rx) @ earth.mat_ne(lat, lon).T
    az = np.arctan2(u_n[:, 1], u_n[:, 0])
    az = np.where(az < 0.0, az + 2.0 * np.pi, az)
    az = np.where(az >= 2.0 * np.pi, 0.0, az)  # -1e-17 + 2 pi rounds to 2 pi
    el = np.arctan2(-u_n[:, 2], np.hypot(u_n[:, 0], u_n[:, 1]))
    return az, el
