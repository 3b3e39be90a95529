"""Loosely coupled GPS position and velocity measurements (Groves 2013 Sec. 14.3.1), with the
lever arm and the optional first-order Gauss-Markov receiver error carried as states.

Position (the rows of :func:`irsfusion.sensors.gps.gps_position_measurement`):
    z = r_ins,antenna(t_fix) - r_gps = dr + [(C l) x] phi - e_gps + v
with the INS moved back to the fix time along v when the fix is older than the IMU sample, and,
with Gauss-Markov states, the fix corrected by their estimate: z = INS - (GPS - e_hat), so that
H[:, GPS] = -I; the estimate decays like the process's mean between fixes,
e_hat(t) = e_hat exp(-dt / tau) (Brown & Hwang 4th ed. Sec. 2.9).
Velocity (:func:`irsfusion.sensors.gps.gps_velocity_measurement`): z = v + C~ (w_eb x l) - v_gps,
w_eb the last corrected gyro rate minus the earth rate (the transport rate neglected,
< 3e-5 rad/s). A fix whose position fails the gate is discarded whole (``after``).

Lever-arm states (``[filter] gps_lever_arm_states``, block LEVER; Groves 2013 Sec. 14.3.1): the
rows are formed with the estimated lever arm l^ = l_cfg + est[LEVER], and the state is the
remaining error dl = l - l^ (true - estimate, like every sensor-error state: fed back by
est += dl). The receiver reports the antenna at r + C l, the INS predicts r~ + C~ l^, so
    position: z = ... + C (l^ - l) = ... - C dl                     H[:, LEVER] = -C_b^n
    velocity: z = ... + C (w_eb x (l^ - l)) = ... - C [w_eb x] dl   H[:, LEVER] = -C_b^n [w_eb x]
(:func:`lever_columns`).
"""

from __future__ import annotations

import math

import numpy as np

from .. import earth
from ..attitude import quat_to_mat
from ..columns import GPS_SD_COLUMNS, GPS_VEL_SD_COLUMNS
from ..sensors import gps as gps_sensor
from ..state import ALT, GPS, LAT, LEVER, LON, NAV_QUAT, NAV_VEL, VD, VE, VN
from .base import Epoch, Measurement, epoch_rows


def lever_estimate(lever_cfg, est, layout):
    """The lever arm the rows use: the configured one plus the accumulated estimate of the
    LEVER states (the configured one without them)."""
    if layout.LEVER is None:
        return lever_cfg
    return lever_cfg + est[layout.LEVER]


def lever_columns(H, layout, quat_nb, w_eb=None):
    """Write the LEVER columns of a GPS position row block (``w_eb`` None: H[:, LEVER] = -C_b^n)
    or velocity row block (``w_eb`` (3,) rad/s: H[:, LEVER] = -C_b^n [w_eb x]), module docstring;
    nothing without the states."""
    sl = layout.LEVER
    if sl is None:
        return H
    c_nb = quat_to_mat(tuple(quat_nb))
    if w_eb is None:
        H[:, sl] = -c_nb
    else:
        wx = np.array([[0.0, -w_eb[2], w_eb[1]], [w_eb[2], 0.0, -w_eb[0]], [-w_eb[1], w_eb[0], 0.0]])
        H[:, sl] = -c_nb @ wx
    return H


def gm_states(gps_spec, cfg) -> bool:
    """Whether the filter carries the receiver's Gauss-Markov error as states."""
    gm = gps_spec is not None and max(gps_spec.gm_sigma_h_m, gps_spec.gm_sigma_v_m) > 0 and gps_spec.gm_tau_s > 0
    return bool(cfg.gps_error_states and gm)


def fix_white_variance(gps, state_var_ned):
    """(var, bad) for a GPS table: var (m, 3) the white measurement variance of each fix and axis
    from its own sd columns (sd_north_m, sd_east_m, sd_down_m; None when the table has none), and
    bad the (row, axis) of the first fix whose sd is not above the Gauss-Markov sigma the filter
    carries as states (else None). The sd is the fix's whole error, so the coloured part carried
    as states comes off: R = sd^2 - sigma_gm^2 (Brown & Hwang Sec. 4.6, white + coloured
    measurement noise)."""
    if not set(GPS_SD_COLUMNS) <= set(gps.columns):
        return None, None
    var = gps[list(GPS_SD_COLUMNS)].to_numpy() ** 2 - np.asarray(state_var_ned)
    rows = np.flatnonzero(~np.all(var > 0, axis=1))
    if not len(rows):
        return var, None
    j = int(rows[0])
    return var, (j, int(np.flatnonzero(~(var[j] > 0))[0]))


# receiver "no fix" / "unknown accuracy" placeholders written into an accuracy column (NMEA GST
# and receiver-log conventions): taken as no accuracy report at all
SD_PLACEHOLDERS_M = (9999.0, 99.99, 999.9, 99999.0)


def implausible_sd(gps, max_sd_m):
    """Mask of the fixes whose own accuracy report (sd_north_m, sd_east_m, sd_down_m) cannot be
    believed: not finite, zero or negative, above ``max_sd_m`` or a known placeholder
    (:data:`SD_PLACEHOLDERS_M`). PX4 EKF2 and ArduPilot EKF3 treat such a report as no fix
    (EKF2 gps checks ``EKF2_REQ_EPH``/``EKF2_REQ_EPV``; EKF3 ``GPS_REQ_ACC``): the fix is dropped
    rather than fused with a meaningless weight. All False without the columns."""
    if not set(GPS_SD_COLUMNS) <= set(gps.columns):
        return np.zeros(len(gps), bool)
    sd = gps[list(GPS_SD_COLUMNS)].to_numpy(float)
    bad = ~np.isfinite(sd) | (sd <= 0.0) | (sd > max_sd_m)
    for v in SD_PLACEHOLDERS_M:
        bad |= np.isclose(sd, v, rtol=0.0, atol=1e-6)
    return bad.any(axis=1)


class GpsPosition(Measurement):
    name = "gps_pos"
    dim = 3
    nees_epoch = True

    def __init__(self, layout, lever_arm_b, sigma_ne_m, sigma_d_m, gm_tau_s=math.inf, rows=None, lat=None, lon=None,
                 alt=None, back=None, var=None):
        self.layout = layout
        self.lever = np.asarray(lever_arm_b, float)
        self.sigma_ne_m, self.sigma_d_m, self.gm_tau_s = float(sigma_ne_m), float(sigma_d_m), float(gm_tau_s)
        self.blocks = ((GPS,) if layout.GPS is not None else ()) + ((LEVER,) if layout.LEVER is not None else ())
        self.rows = np.zeros(0, np.int64) if rows is None else np.asarray(rows, np.int64)
        self.lat, self.lon, self.alt = lat, lon, alt  # rad, rad, m
        self.back = np.zeros(len(self.rows)) if back is None else back
        self.var = var

    def measure(self, j: int, ep: Epoch):
        nav = ep.nav
        lever = lever_estimate(self.lever, ep.est, self.layout)
        z, H, R = gps_sensor.gps_position_measurement(nav[LAT], nav[LON], nav[ALT], nav[NAV_QUAT], self.lat[j],
                                                      self.lon[j], self.alt[j], lever, self.sigma_ne_m,
                                                      self.sigma_d_m, self.layout.n)
        lever_columns(H, self.layout, nav[NAV_QUAT])
        if self.var is not None:
            R = np.diag(self.var[j])
        if self.back[j] != 0.0:  # the fix is older than the IMU sample: move the INS back along v
            z = z - nav[NAV_VEL] * self.back[j]
        gsl = self.layout.GPS
        if gsl is not None:
            # the estimate of a Gauss-Markov error decays like its mean: e_hat(t) = e_hat exp(-dt/tau)
            ep.est[gsl] *= math.exp(-(ep.t - ep.t_decay) / self.gm_tau_s)
            ep.t_decay = ep.t
            z = z + ep.est[gsl]  # INS - (GPS - e_hat)
            H[:, gsl] = -np.eye(3)
        return z, H, R


class GpsVelocity(Measurement):
    name = "gps_vel"
    dim = 3
    after = "gps_pos"

    def __init__(self, layout, lever_arm_b, sigma_mps, rows=None, vel=None, var=None):
        self.layout = layout
        self.lever = np.asarray(lever_arm_b, float)
        self.sigma_mps = sigma_mps
        self.rows = np.zeros(0, np.int64) if rows is None else np.asarray(rows, np.int64)
        self.vel = vel  # (m, 3) NED m/s
        self.var = var  # (m, 3) the fixes' own velocity variances (sd_vn/ve/vd_mps), None: the spec

    def measure(self, j: int, ep: Epoch):
        nav = ep.nav
        # body rate over the earth for the lever-arm velocity w_eb x l: the last corrected gyro
        # increment minus the earth rate (transport rate neglected, < 3e-5 rad/s)
        c_bn = quat_to_mat(tuple(nav[NAV_QUAT])).T
        w_eb = ep.prev[:3] / ep.dt_prev - c_bn @ np.array(earth.omega_ie_n(nav[LAT]))
        lever = lever_estimate(self.lever, ep.est, self.layout)
        z, H, R = gps_sensor.gps_velocity_measurement(nav[VN], nav[VE], nav[VD], nav[NAV_QUAT], *self.vel[j], lever,
                                                      w_eb, self.sigma_mps, self.layout.n)
        lever_columns(H, self.layout, nav[NAV_QUAT], w_eb)
        if self.var is not None:
            R = np.diag(self.var[j])
        return z, H, R


def gps_for_chunk(setup, t, gps, lever_arm_b, use_velocity=True):
    """The GPS position and velocity models with the epochs of a GPS table (t_s, lat_deg,
    lon_deg, alt_m, + vn/ve/vd_mps, + sd_north_m/sd_east_m/sd_down_m: that fix's white noise,
    used instead of the spec's sigmas) on the chunk's sample times t; the velocity model is None
    without velocity columns or when not used. A fix at or before t[0] precedes the chunk."""
    lay = setup.layout
    pos = GpsPosition(lay, lever_arm_b, setup.gps_sigma_ne, setup.gps_sigma_d, setup.noise.gps_tau)
    if gps is None or not len(gps):
        return pos, None
    idx, back, ok = epoch_rows(t, gps["t_s"].to_numpy())
    g = gps[ok]
    later = idx > 0
    idx, back, g = idx[later], back[later], g[later]
    var, bad = fix_white_variance(g, setup.gps_state_var_ned)
    if bad is not None:
        j, i = bad
        raise ValueError(f"GPS fix at t_s = {float(g['t_s'].iloc[j])!r}: its {GPS_SD_COLUMNS[i]} "
                         f"{float(g[GPS_SD_COLUMNS[i]].iloc[j])!r} m is not above the Gauss-Markov sigma "
                         f"{math.sqrt(setup.gps_state_var_ned[i])!r} m the filter carries as a state")
    pos = GpsPosition(lay, lever_arm_b, setup.gps_sigma_ne, setup.gps_sigma_d, setup.noise.gps_tau, idx,
                      np.radians(g["lat_deg"].to_numpy()), np.radians(g["lon_deg"].to_numpy()), g["alt_m"].to_numpy(),
                      back, var)
    vel = None
    if use_velocity and "vn_mps" in g.columns:
        vvar = g[list(GPS_VEL_SD_COLUMNS)].to_numpy() ** 2 if set(GPS_VEL_SD_COLUMNS) <= set(g.columns) else None
        vel = GpsVelocity(lay, lever_arm_b, setup.gps_vel_sigma, idx, g[["vn_mps", "ve_mps", "vd_mps"]].to_numpy(), vvar)
    return pos, vel
