"""Tightly coupled GNSS: the pseudorange and pseudorange rate of every tracked satellite as a
measurement of the INS antenna position and velocity and of the receiver clock states
(Groves 2013 Sec. 14.3.2; Farrell 2008 Ch. 8).

Per satellite j at an epoch (z = INS-predicted - measured, the package's sign):
    z_pr  = rho_j(r~_a) + b^ - c dt_s,j - pr_j
    z_prr = rho_dot_j(r~_a, v~_a) + d^ - c ddt_s,j - prr_j
with r~_a, v~_a the INS antenna position and earth-fixed velocity (the lever arm l, as the
loose GPS rows: r_a = r + C_b^n l, v_a = v + C_b^n (w_eb x l), Groves Sec. 14.3.1), rho the
Sagnac-corrected range to the satellite at its transmit time and rho_dot its rate
(:mod:`irsfusion.gnss.geometry`), b^, d^ the clock estimates (est[CLK]). Linearized over the
error state (dx = computed - true for the navigation error, true - estimate for the clock:
the package's sensor-error convention, fed back by est += x):
    z_pr  = (d rho / d r_a) H_a dx - x_b + v,          d rho / d r_a = -u^T / k  (the line of sight)
    z_prr = (d rho_dot / d r_a) H_a dx + (d rho_dot / d v_a) (H_va dx + Theta dr x v) - x_d + v
H_a, H_va the 3 x n rows of the loose antenna position / velocity measurements
(:func:`irsfusion.sensors.gps.gps_position_measurement` / ``gps_velocity_measurement`` with their
lever-arm states, :func:`irsfusion.measurements.gps.lever_columns`): the range sees the antenna
error along the line of sight, the ECEF Jacobians rotated into NED by C_e^n; Theta dr the turn
of the NED frame by a position error (:func:`irsfusion.errors.fill_T`), which moves the
earth-fixed velocity C_e^n v^n by ~1e-5 (m/s)/m.

Wander-azimuth frame (``[nav] frame = "wander"``; the same rows, no north needed): the antenna
position is r_a = r(C_e^w, h) + C_w^e C_b^w l (wander.ecef_position: the position from the
frame's own C_n^e, C_w^e = (C_e^w)^T) and its earth-fixed velocity C_w^e (v^w + C_b^w (w_eb x l));
the range Jacobians are taken into the wander level axes by C_w^e (the line of sight turned by
the wander angle: u^w = Rz(alpha) u^n, C_n^w = Rz(alpha); Groves 2013 Sec. 5.3.5, Titterton &
Weston 2004 Sec. 3.7.3), and H_a, H_va are the rows of the wander loose measurements
(:func:`irsfusion.wander_errors.gps_position_measurement` / ``gps_velocity_measurement``), already
in the wander filter's psi errors: dr = C_e^c (r_c - r_t) and dv = v_c - C_e^c v_t^e are the
antenna's ECEF errors resolved in the computed frame, so the velocity row needs no frame-turn
term Theta dr (the NED phi velocity error is against the turned NED frame; H_phi T of the NED
filter is the same row to first order, tests/test_gnss_tight.py). The elevation is that of
the line of sight against the common down axis. Regular over the poles.

Each satellite is one 2-row block (pseudorange, pseudorange rate) gated on its own chi-square
(2 degrees of freedom) in the epoch's stacked update (:mod:`.stacked`); its innovations.csv
sensor is ``gnss_<sat>``. R is diagonal: the catalogued error terms' total sigma
(:func:`irsfusion.sensors.gnss_raw.pr_sigma`, ``prr_sigma``) at the satellite's elevation (from
the INS position) and C/N0.

Clock between epochs: the bias estimate moves with the drift estimate, b^(t) = b^(t0) + d^ (t - t0),
advanced in place at each epoch from the time in ``Epoch.t_decay`` (the time the GPS
Gauss-Markov estimates use; the tight filter has no GPS states); the error states follow
F[b, d] = 1 (:func:`irsfusion.errors.fill_sensor_blocks`).
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from .. import earth
from ..attitude import quat_to_mat
from ..gnss import geometry
from ..gnss.sky import transmit_states
from ..sensors import gnss_raw
from ..sensors import gps as gps_sensor
from ..state import ALT, CLK, LAT, LON, NAV_QUAT, NAV_VEL, RB, VD, VE, VN, aux_block
from .base import Epoch, Measurement, epoch_rows
from .gps import lever_columns, lever_estimate

WNAV_SIZE = 17  # a wander-azimuth state row (irsfusion.wander.WNAV_SIZE; levelframe: the frame told by the size)

__all__ = ["TightGnss", "tight_setup", "tight_start", "epoch_table", "tight_states", "ISB", "RBE", "MP", "MPE"]

# The tight filter's own generic state blocks (state.aux_block, declared by the registry's "gnss"
# sensor: tight_states), each self-contained with linear time-invariant dynamics, so the compiled
# loop takes them as F_aux (errors.fill_aux; the Van Loan step discretizes them exactly, the
# estimates follow E[x+] = Phi_aux E[x]: filtercore._aux_estimate) and no kernel entry is needed:
# - ISB: the inter-system bias with GPS + Galileo, the Galileo pseudoranges' receiver time offset
#   against GPS time (GGTO + inter-system hardware delay; Groves 2013 Sec. 9.3 / 14.3.2), a random
#   walk (F = 0, q = isb_rw_m_per_sqrt_s^2; a random constant at zero driving noise)
ISB = aux_block("ISB", 1)
# - RBE: the pseudorange bias per Galileo satellite E01-E36 (the RB model of the GPS ones: the slow
#   SISRE + iono + tropo residuals as random walks)
RBE = aux_block("RBE", 36, tuple(f"E{i:02d}" for i in range(1, 37)))
# - MP, MPE: code multipath per GPS / Galileo satellite ([gnss] multipath_states): the simulator's
#   sigma_mp(E) g(t), g a unit-variance first-order Gauss-Markov process of correlation time
#   multipath_tau_s (sensors/gnss_raw; Groves 2013 Sec. 9.4.4), carried as the unit process x_j
#   itself (dx/dt = -x / tau + w, q = 2 / tau, P0 = 1; Brown & Hwang 4th ed. Sec. 2.9) with the
#   elevation-dependent sigma in the pseudorange row's H (H = -sigma_mp(E_j))
MP = aux_block("MP", 32, tuple(f"G{i:02d}" for i in range(1, 33)))
MPE = aux_block("MPE", 36, tuple(f"E{i:02d}" for i in range(1, 37)))


class TightGnss:
    """The tight GNSS measurement of a run: the observation table ``obs`` (``t_s``, ``sat``,
    ``pr_m``, ``prr_mps``, ``cn0_dbhz``; rows of one epoch share t_s), the satellite ``source``
    the filter believes (``states(sats, t_tx)``), the error catalogue ``cfg``
    (:class:`irsfusion.sensors.gnss_raw.GnssConfig`) for R, the antenna lever arm (body, m) and
    the GNSS time at the run's t = 0. Passed to the aided run like a user measurement
    (``measurements=[...]``): :meth:`for_chunk` gives one model per satellite."""

    name = "gnss"

    def __init__(self, obs, source, cfg, lever_arm_b=(0.0, 0.0, 0.0), time0_s=0.0):
        need = ("t_s", "sat", "pr_m", "prr_mps", "cn0_dbhz")
        missing = [c for c in need if c not in obs.columns]
        if missing:
            raise ValueError(f"gnss observations: missing column(s) {', '.join(missing)} (needs {', '.join(need)})")
        t = obs["t_s"].to_numpy(float)
        if np.any(np.diff(t) < 0):
            raise ValueError(f"gnss observations: t_s must not decrease (row {int(np.flatnonzero(np.diff(t) < 0)[0]) + 1})")
        vals = obs[["pr_m", "prr_mps", "cn0_dbhz"]].to_numpy(float)
        bad = np.flatnonzero(~np.isfinite(vals).all(axis=1) | ~np.isfinite(t))
        if len(bad):
            raise ValueError(f"gnss observations: row {int(bad[0])} is not finite")
        self.t, self.sat = t, obs["sat"].astype(str).to_numpy()
        self.pr, self.prr, self.cn0 = vals[:, 0], vals[:, 1], vals[:, 2]
        self.epochs, self.epoch_of = np.unique(t, return_inverse=True)
        self.source, self.cfg = source, cfg
        self.lever = np.asarray(lever_arm_b, float)
        self.time0_s = float(time0_s)
        self.clock_jumps = []  # (t s, jump of every pseudorange m) absorbed by the clock (clock_jump_reset)
        self.systems = None  # the systems of the filter's layout ('G', 'E'; tight_states), None: cfg's constellations
        self.jump_test = True  # the clock-jump test on (off in the covariance analysis: z is not formed there)
        from .tight_fast import compiled_default

        self.compiled = compiled_default()  # the compiled epoch (tight_fast); False: stacked_epoch with filterpy
        self._cols, self._orb = {}, {}  # per satellite set: the state columns (_columns), the orbits (_orbits)
        self._ep_rows, self._cn0 = {}, None  # per epoch its rows (_rows); per row the C/N0 terms (_cn0_terms)

    def for_chunk(self, setup, t):
        """One :class:`_SatModel` per satellite with readings in the chunk on sample times t
        (those whose IMU sample is t[1:], as the user measurements)."""
        if setup.layout.CLK is None:
            raise ValueError("tight GNSS needs the clock states: build the filter with tight_setup")
        idx, back, ok = epoch_rows(t, self.epochs)
        e_in = np.flatnonzero(ok)[idx > 0]
        rows = dict(zip(e_in.tolist(), idx[idx > 0].tolist()))
        backs = dict(zip(e_in.tolist(), back[idx > 0].tolist()))
        cache = _EpochCache(self, setup.layout)
        sel = np.flatnonzero(np.isin(self.epoch_of, e_in))
        models = []
        for s in sorted(set(self.sat[sel].tolist())):
            r = sel[self.sat[sel] == s]
            ep = self.epoch_of[r]
            models.append(_SatModel(s, cache, np.array([rows[e] for e in ep], np.int64), r,
                                    np.array([backs[e] for e in ep])))
        return models

    def predicted(self, nav, est, layout, e, prev=None, dt_prev=1.0, back=0.0):
        """(z (m, 2), H (m, 2, n), R (m, 2), rows of the epoch e) of every satellite of epoch e
        at the navigation state nav, either frame's row (module docstring)."""
        rows = self._rows(e)
        lever = lever_estimate(self.lever, est, layout)
        if len(nav) == WNAV_SIZE:
            c_le, r_ant, v_ant, hp, hv, pos_v = _antenna_wander(nav, lever, layout, prev, dt_prev, back)
        elif self.compiled:  # the same rows in one kernel (tight_fast.antenna_ned_kernel)
            c_le, r_ant, v_ant, hp, hv, pos_v = _antenna_ned_compiled(nav, lever, layout, prev, dt_prev, back)
        else:
            c_le, r_ant, v_ant, hp, hv, pos_v = _antenna_ned(nav, lever, layout, prev, dt_prev, back)
        sats = self.sat[rows].tolist()
        pos, vel, cb, cd = self._transmit(sats, self.time0_s + self.epochs[e], r_ant)
        if self.compiled:  # one Sagnac solution for all rows (tight_fast.geometry_kernel)
            from .tight_fast import geometry_kernel

            rho, u, rr, j_r, jrr_r, jrr_v = geometry_kernel(pos, vel, np.asarray(r_ant, float),
                                                            np.asarray(v_ant, float))
        else:
            geo = geometry.tight_geometry(pos, vel, r_ant, v_ant)  # one Sagnac solution for all rows
            rho, u, rr, j_r, jrr_r, jrr_v = geo.rho, geo.los, geo.rate, geo.j_r, geo.jrr_r, geo.jrr_v
        j_r = j_r @ c_le  # d rho / d r_a^L (m, 3): the line of sight in L
        jrr_r, jrr_v = jrr_r @ c_le, jrr_v @ c_le
        n = layout.n
        c = geometry.C_LIGHT
        b, d = est[layout.CLK]
        col_rb, has, is_e, col_mp, sis = self._columns(sats, layout)
        b_sat = np.where(has, est[np.maximum(col_rb, 0)], 0.0) if has.any() else 0.0
        k_isb = layout.block("ISB")
        if is_e is not None:  # Galileo - GPS receiver time offset (ISB; Groves 2013 Sec. 14.3.2)
            b_sat = b_sat + np.where(is_e, est[k_isb.start], 0.0)
        el = np.arcsin(np.clip(-(u @ c_le)[:, 2], -1.0, 1.0))  # both level frames have z down
        mp = col_mp >= 0  # multipath sigma_mp(E_j) x_j (MP, MPE), the unit state scaled in H
        s_mp = np.where(mp, gnss_raw.multipath_sigma(self.cfg, el), 0.0) if mp.any() else None
        if s_mp is not None:
            b_sat = b_sat + s_mp * np.where(mp, est[np.maximum(col_mp, 0)], 0.0)
        z = np.stack([rho + b + b_sat - c * cb - self.pr[rows], rr + d - c * cd - self.prr[rows]], axis=1)
        H = np.zeros((len(rows), 2, n))
        H[:, 0] = j_r @ hp
        H[:, 1] = jrr_r @ hp + jrr_v @ hv
        if pos_v is not None:  # NED: the turn of the frame by the position error (_antenna_ned)
            H[:, 1, layout.POS] += jrr_v @ pos_v
        H[:, 0, layout.CLK.start] = -1.0
        H[:, 1, layout.CLK.start + 1] = -1.0
        if has.any():
            H[np.flatnonzero(has), 0, col_rb[has]] = -1.0
        if is_e is not None:  # dz_pr / d x_isb = -1 for a Galileo pseudorange (x = true - estimate, as CLK)
            H[np.flatnonzero(is_e), 0, k_isb.start] = -1.0
        # the slow part is a state for the satellites with a range-bias state, in R for the others
        if self.compiled:  # the C/N0 terms per row computed once (_cn0_terms), the same bits
            code, prr_sd = self._cn0_terms()
            fast = gnss_raw.pr_sigma_fast(self.cfg, el, None, code_sigma_m=code[rows])
            var_pr = fast**2 if has.all() else np.where(has, fast**2, gnss_raw.pr_sigma(
                self.cfg, el, None, sis, fast_sigma_m=fast) ** 2)
        else:
            var_pr = np.where(has, gnss_raw.pr_sigma_fast(self.cfg, el, self.cn0[rows]) ** 2,
                              gnss_raw.pr_sigma(self.cfg, el, self.cn0[rows], sis) ** 2)
        if s_mp is not None:  # the multipath is a state: H = -sigma_mp(E), R without its variance
            k = np.flatnonzero(mp)
            H[k, 0, col_mp[k]] = -s_mp[k]
            var_pr = var_pr - np.where(mp, s_mp**2, 0.0)
        R = np.empty((len(rows), 2))
        R[:, 0] = var_pr
        R[:, 1] = prr_sd[rows] ** 2 if self.compiled else gnss_raw.prr_sigma(self.cfg, el, self.cn0[rows]) ** 2
        return z, H, R, rows

    def _rows(self, e):
        """The observation rows of epoch e (np.flatnonzero(epoch_of == e), kept per epoch)."""
        hit = self._ep_rows.get(e)
        if hit is None:
            hit = self._ep_rows[e] = np.flatnonzero(self.epoch_of == e)
        return hit

    def _cn0_terms(self):
        """(code-noise sigma cfg.code_sigma_m x the C/N0 scale, pr_sigma_fast's first term; the
        pseudorange-rate sigma gnss_raw.prr_sigma) of every observation row: functions of C/N0
        alone (Groves 2013 Sec. 9.3.3), element by element the same bits as per epoch."""
        if self._cn0 is None:
            self._cn0 = (gnss_raw.pr_sigma_code(self.cfg, self.cn0),
                         gnss_raw.prr_sigma(self.cfg, np.zeros(len(self.cn0)), self.cn0))
        return self._cn0

    def _columns(self, sats, layout):
        """(range-bias column (-1: none), has one, Galileo (None without ISB), multipath column,
        SISRE sigma) of the satellites ``sats``: fixed by the satellite set and the layout, so kept
        per set on the compiled path (the same arrays as formed each epoch on the Python path)."""
        key = (tuple(sats), id(layout))
        hit = self._cols.get(key) if self.compiled else None
        if hit is not None and hit[0] is layout:
            return hit[1]
        col_rb = _range_bias_columns(sats, layout)  # each satellite's range-bias state, -1: none
        is_e = np.array([x[:1] == "E" for x in sats]) if layout.block("ISB") is not None else None
        val = (col_rb, col_rb >= 0, is_e, _multipath_columns(sats, layout), gnss_raw.sisre_of(self.cfg, sats))
        if self.compiled:
            self._cols[key] = (layout, val)
        return val

    def _transmit(self, sats, t_rx, r_ant):
        """sky.transmit_states of the filter's source; compiled (tight_fast.transmit_circular) for
        error-free circular-orbit constellations (a Constellation without SISRE, or a MultiSource
        of them: GPS + Galileo) on the compiled path."""
        el = self._orbits(sats) if self.compiled else None
        if el is None:
            return transmit_states(self.source, sats, t_rx, r_ant)
        from .tight_fast import transmit_circular

        pos, vel = transmit_circular(*el, float(t_rx), np.asarray(r_ant, float))
        return pos, vel, np.zeros(len(sats)), np.zeros(len(sats))

    def _orbits(self, sats):
        """The circular-orbit elements (a, inc, node0, u0) of the satellites ``sats``, or None when
        a satellite's source is not an error-free Constellation (kept per satellite set)."""
        from ..gnss.constellation import Constellation, MultiSource

        key = tuple(sats)
        if key in self._orb:
            return self._orb[key]
        src = self.source
        subs = src.sources if type(src) is MultiSource else (src,)
        if not all(type(x) is Constellation and not x.sisre_m for x in subs):
            self._orb[key] = None
            return None
        el = np.zeros((4, len(sats)))
        for x in subs:
            mine = [i for i, sv in enumerate(sats) if sv in x._lookup]
            if mine:
                el[:, mine] = np.array(x._elements)[:, x.index([sats[i] for i in mine])]
        self._orb[key] = val = tuple(np.ascontiguousarray(v) for v in el)
        return val

    def initial_clock(self, nav0, t0, with_geometry=False, isb=False):
        """(bias m, drift m/s) at t0 from the first epoch: the medians of pr - rho and prr -
        rho_dot at the INS state nav0 moved along its velocity to that epoch (a snapshot clock
        estimate, as a receiver's first fix gives; the position error enters through the lines of
        sight, at its own size). With ``isb``: the bias from the GPS satellites alone and, last,
        the inter-system bias, the median of the Galileo ones less it (0 without both)."""
        from ..state import make_layout

        if not len(self.epochs):
            return 0.0, 0.0
        lay = make_layout(False)
        lay = dataclasses.replace(lay, CLK=slice(lay.n, lay.n + 2), n=lay.n + 2)
        dt = float(self.epochs[0] - t0)
        nav = np.array(nav0, float)
        if len(nav) == WNAV_SIZE:  # a wander row: its NED state (the snapshot's own approximation is NED)
            from ..wander import to_ned

            nav = np.array(to_ned(nav)[0][0], float)
        rm, rn = earth.radii(nav[LAT])
        nav[LAT] += nav[VN] * dt / (rm + nav[ALT])
        nav[LON] += nav[VE] * dt / ((rn + nav[ALT]) * math.cos(nav[LAT]))
        nav[ALT] -= nav[VD] * dt
        z, H, _, rows = self.predicted(nav, np.zeros(lay.n), lay, 0)
        d0 = -float(np.median(z[:, 1]))
        b0 = -float(np.median(z[:, 0])) - d0 * dt
        isb0 = 0.0
        if isb:
            is_e = np.array([x[:1] == "E" for x in self.sat[rows]])
            if is_e.any() and (~is_e).any():  # Groves 2013 Sec. 14.3.2: GPS gives the clock, Galileo clock + ISB
                b0 = -float(np.median(z[~is_e, 0])) - d0 * dt
                isb0 = -float(np.median(z[is_e, 0])) - d0 * dt - b0
        if not with_geometry:
            return (b0, d0, isb0) if isb else (b0, d0)
        # elevation of each satellite: -(d rho / d r^n)_down = sin E (the pseudorange row's POS_D column)
        el = np.arcsin(np.clip(H[:, 0, lay.POS.start + 2], -1.0, 1.0))
        return (b0, d0, self.sat[rows].tolist(), el) + ((isb0,) if isb else ())


def prn_index(sats) -> np.ndarray:
    """Index 0..31 into the range-bias block (state.RB) of GPS satellites 'G01'..'G32'; -1 for a
    satellite of another system (no range-bias state: its slow errors stay in R). ValueError for
    a GPS id out of range."""
    k = np.full(len(sats), -1, np.int64)
    for i, s in enumerate(sats):
        if s[:1] == "G":
            if not (s[1:].isdigit() and 1 <= int(s[1:]) <= 32):
                raise ValueError(f"range-bias states: GPS satellites G01..G32, got {s!r}")
            k[i] = int(s[1:]) - 1
    return k


def gal_index(sats) -> np.ndarray:
    """Index 0..35 into the Galileo range-bias block (RBE) of satellites 'E01'..'E36'; -1 for
    the other systems. ValueError for a Galileo id out of range."""
    k = np.full(len(sats), -1, np.int64)
    for i, s in enumerate(sats):
        if s[:1] == "E":
            if not (s[1:].isdigit() and 1 <= int(s[1:]) <= 36):
                raise ValueError(f"range-bias states: Galileo satellites E01..E36, got {s!r}")
            k[i] = int(s[1:]) - 1
    return k


def _range_bias_columns(sats, layout) -> np.ndarray:
    """The state column of each satellite's pseudorange bias (RB for GPS, RBE for Galileo), -1
    for a satellite without one (its slow errors stay in R)."""
    col = np.full(len(sats), -1, np.int64)
    for block, index in ((layout.RB, prn_index), (layout.block("RBE"), gal_index)):
        if block is not None:
            k = index(sats)
            col = np.where(k >= 0, block.start + k, col)
    return col


def _multipath_columns(sats, layout) -> np.ndarray:
    """The state column of each satellite's multipath state (MP for GPS, MPE for Galileo), -1: none."""
    col = np.full(len(sats), -1, np.int64)
    for block, index in ((layout.block("MP"), prn_index), (layout.block("MPE"), gal_index)):
        if block is not None:
            k = index(sats)
            col = np.where(k >= 0, block.start + k, col)
    return col


def two_systems(sats) -> bool:
    """GPS and Galileo satellites both among ``sats`` (the tight filter then has the ISB state)."""
    sys = {str(s)[:1] for s in sats}
    return "G" in sys and "E" in sys


def _cross3(a, b):
    """a x b of two 3-vectors, the components as numpy.cross forms them (the same products and
    differences, so the same bits) without its general-shape machinery."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _antenna_ned(nav, lever, layout, prev, dt_prev, back):
    """The NED frame's part of :meth:`TightGnss.predicted`: (C_n^e, antenna ECEF position and
    velocity, the loose antenna position / velocity rows hp, hv (3, n) in the NED phi errors,
    the velocity row's position term) (module docstring)."""
    lat, lon, h = nav[LAT], nav[LON], nav[ALT]
    c_nb = np.asarray(quat_to_mat(tuple(nav[NAV_QUAT])), float)
    c_en = earth.mat_ne(lat, lon).T
    if prev is not None:  # body rate over the earth for the lever-arm velocity (as GpsVelocity)
        w_eb = prev[:3] / dt_prev - c_nb.T @ np.array(earth.omega_ie_n(lat))
    else:
        w_eb = np.zeros(3)
    v_n = np.asarray(nav[NAV_VEL], float)
    r_ant = np.array(earth.lla_to_ecef(lat, lon, h)) + c_en @ (c_nb @ lever - v_n * back)
    w_l = _cross3(w_eb, lever)  # w_eb x l (the lever arm's velocity in the body frame)
    v_ant = c_en @ (v_n + c_nb @ w_l)
    n = layout.n
    _, hp, _ = gps_sensor.gps_position_measurement(lat, lon, h, nav[NAV_QUAT], lat, lon, h, lever, 1.0, 1.0, n)
    lever_columns(hp, layout, nav[NAV_QUAT])
    _, hv, _ = gps_sensor.gps_velocity_measurement(nav[VN], nav[VE], nav[VD], nav[NAV_QUAT], 0.0, 0.0, 0.0, lever,
                                                   w_eb, 1.0, n)
    lever_columns(hv, layout, nav[NAV_QUAT], w_eb)
    # the earth-fixed velocity is C_e^n(r) v^n: a position error turns the NED frame by
    # Theta dr (errors.fill_T's Theta), so v^e moves by C_e^n (Theta dr x v_a^n) at a fixed v_a^n
    rm, rn = (x + h for x in earth.radii(lat))
    theta = np.array([[0.0, 1.0 / rn, 0.0], [-1.0 / rm, 0.0, 0.0], [0.0, -math.tan(lat) / rn, 0.0]])
    va = v_n + c_nb @ w_l  # the antenna's NED velocity
    vx = np.array([[0.0, -va[2], va[1]], [va[2], 0.0, -va[0]], [-va[1], va[0], 0.0]])
    return c_en, r_ant, v_ant, hp, hv, -vx @ theta


def _antenna_ned_compiled(nav, lever, layout, prev, dt_prev, back):
    """:func:`_antenna_ned` through tight_fast.antenna_ned_kernel (the same rows; the LEVER
    columns, when the layout has them, written here as there)."""
    from .tight_fast import antenna_ned_kernel

    has_prev = prev is not None
    w_prev = np.asarray(prev[:3], float) if has_prev else np.zeros(3)
    c_en, r_ant, v_ant, hp, hv, pos_v, w_eb = antenna_ned_kernel(
        np.asarray(nav, float), np.asarray(lever, float), w_prev, has_prev, float(dt_prev), float(back), layout.n)
    if layout.LEVER is not None:
        lever_columns(hp, layout, nav[NAV_QUAT])
        lever_columns(hv, layout, nav[NAV_QUAT], w_eb)
    return c_en, r_ant, v_ant, hp, hv, pos_v


def _antenna_wander(w, lever, layout, prev, dt_prev, back):
    """The wander-azimuth frame's part of :meth:`TightGnss.predicted` (module docstring, wander
    frame): C_w^e = (C_e^w)^T of the computed frame, the antenna ECEF position and velocity, and
    the rows hp, hv of the loose wander measurements (wander_errors.gps_position_measurement /
    gps_velocity_measurement, psi errors: the antenna's ECEF position and velocity errors resolved
    in the computed frame, dr + [(C_b^c l) x] psi and dv + [(C_b^c (w_eb x l)) x] psi). No frame-turn
    term: the psi velocity error dv = v_c - C_e^c v_t^e is already an earth-fixed velocity error."""
    from .. import wander, wander_errors

    c = tuple(float(x) for x in w[:9])
    c_ew = np.asarray(w[:9], float).reshape(3, 3).T  # C_w^e
    q = w[wander.QW:wander.QW + 4]
    c_bw = np.asarray(quat_to_mat(tuple(q)), float)
    if prev is not None:  # as WanderGpsVelocity: w_eb = w_ib - C_w^b w_ie^w (transport rate neglected)
        w_eb = prev[:3] / dt_prev - c_bw.T @ np.array(wander.earth_rate(c))
    else:
        w_eb = np.zeros(3)
    v_w = np.asarray(w[wander.VX:wander.VX + 3], float)
    r_ant = wander.ecef_position(w)[0] + c_ew @ (c_bw @ lever - v_w * back)
    v_ant = c_ew @ (v_w + c_bw @ np.cross(w_eb, lever))
    _, hp, _ = wander_errors.gps_position_measurement(w, r_ant, lever, 1.0, 1.0, layout)
    lever_columns(hp, layout, q)  # H[:, LEVER] = -C_b^w
    _, hv, _ = wander_errors.gps_velocity_measurement(w, v_ant, lever, w_eb, 1.0, layout)
    lever_columns(hv, layout, q, w_eb)
    return c_ew, r_ant, v_ant, hp, hv, None


# the receiver clock-jump test (clock_jump_reset): false-reset probability an epoch of the
# common-mode test, and the parity test's (the rest consistent once the common shift is out)
CLOCK_JUMP_P = 1e-9
CLOCK_JUMP_PARITY_P = 1e-4


@functools.lru_cache(maxsize=64)
def _chi2_isf(p: float, dof: int) -> float:
    from scipy import stats

    return float(stats.chi2.isf(p, dof))


def common_mode(y, Hm, r, P):
    """The common shift of K pseudorange innovations y (K,) with rows Hm (K, n) in the filter's
    error model, noise variances r (K,), prior covariance P (n, n): the generalized least-squares
    fit y = 1 m + e, cov(e) = S = Hm P Hm^T + diag(r) (the innovation covariance; Bar-Shalom et
    al. 2001 Eq. 5.2.3-9), m = (1^T S^-1 1)^-1 1^T S^-1 y with variance (1^T S^-1 1)^-1, and the
    parity of the rest q = (y - m)^T S^-1 (y - m) (chi-square, K - 1 dof, fault-free; the
    detection-identification split of Teunissen's DIA, one common bias the alternative).
    Returns (m, var_m, q)."""
    S = Hm @ P @ Hm.T + np.diag(r)
    w = np.linalg.solve(S, np.column_stack([np.ones(len(y)), y]))  # S^-1 [1, y]
    var_m = 1.0 / float(np.sum(w[:, 0]))
    m = var_m * float(np.sum(w[:, 1]))
    e = y - m
    # S is solved a second time on purpose: S^-1 e = w_y - m w_1 from the first solve is the same
    # in exact arithmetic but not bit for bit (q changes in its last bits), for a few us a call
    return m, var_m, float(e @ np.linalg.solve(S, e))


def clock_jump_reset(z, H, R, ep, ib) -> float | None:
    """A receiver clock jump at this epoch: every pseudorange innovation shifted by the same
    amount (a clock phase jump is common to all satellites; Groves 2013 Ch. 17, consistency
    checks on the innovations: the per-satellite gate would reject every block and the filter would never recover). Detected
    when the common shift m is significant, m^2 / var_m > chi2_1(CLOCK_JUMP_P) (|m| > 6.1 sigma),
    and the rest consistent, q <= chi2_(K-1)(CLOCK_JUMP_PARITY_P), with K >= 4 satellites
    (:func:`common_mode`). Then the clock-bias estimate takes the shift (b^ -= m, z = INS -
    measured so a jump J of every pseudorange gives m = -J) and its variance a process-noise
    impulse of the jump's size, P_bb += m^2 (the prior clock knowledge discarded: RTKLIB
    re-initializes its clock state every epoch, ppp.c udclk_ppp), so the update re-estimates the
    clock from the satellites. z (K, 2) and ep.est, ep.P are changed in place. Returns m on a
    reset, else None."""
    k = len(z)
    if k < 4:
        return None
    hm = ep.to_model(H[:, 0]) if ep.to_model is not None else H[:, 0]
    m, var_m, q = common_mode(z[:, 0], hm, R[:, 0], ep.P)
    if m * m / var_m <= _chi2_isf(CLOCK_JUMP_P, 1) or q > _chi2_isf(CLOCK_JUMP_PARITY_P, k - 1):
        return None
    ep.est[ib] -= m
    z[:, 0] -= m
    ep.P[ib, ib] += m * m
    return m


class _EpochCache:
    """The rows of the satellites of one epoch, computed once at the epoch's first satellite
    (the group's measures all see the same prior state) and the clock estimate advanced then."""

    def __init__(self, tight, layout):
        self.tight, self.layout = tight, layout
        self.key = None
        self.val = None
        self._ws = {}  # the compiled epoch's Joseph scratch by (states, satellites)

    def get(self, e, ep: Epoch, back):
        key = (e, ep.t)
        if key != self.key:
            sl = self.layout.CLK
            ep.est[sl.start] += ep.est[sl.start + 1] * (ep.t - ep.t_decay)  # b^ += d^ dt (module docstring)
            ep.t_decay = ep.t
            z, H, R, rows = self.tight.predicted(ep.nav, ep.est, self.layout, e, ep.prev, ep.dt_prev, back)
            m = clock_jump_reset(z, H, R, ep, sl.start) if ep.P is not None and self.tight.jump_test else None
            if m is not None:
                self.tight.clock_jumps.append((float(ep.t), -m))  # (time, jump of the pseudoranges m)
            self.key, self.val = key, (z, H, R, {int(r): i for i, r in enumerate(rows)})
        return self.val


    def stacked(self, group, ep: Epoch, P, to_model, gate):
        """The epoch of the group (all its satellites' models, one receiver epoch) on the compiled
        path (tight_fast.tight_update): what stacked.stacked_epoch does for it (the clock advanced
        and the rows formed as :meth:`get`, the clock-jump test, the gates, the Joseph update), or
        None when the path is off or the group is not one epoch's satellites."""
        from . import tight_fast

        tight = self.tight
        if not (tight.compiled and tight.jump_test) or any(getattr(m, "cache", None) is not self for m, _ in group):
            return None
        r = [int(m.obs_rows[j]) for m, j in group]
        e = int(tight.epoch_of[r[0]])
        if any(int(tight.epoch_of[x]) != e for x in r):
            return None
        sl = self.layout.CLK
        ep.P, ep.to_model = P, to_model
        ep.est[sl.start] += ep.est[sl.start + 1] * (ep.t - ep.t_decay)  # b^ += d^ dt (module docstring)
        ep.t_decay = ep.t
        m0, j0 = group[0]
        z, H, R, rows = tight.predicted(ep.nav, ep.est, self.layout, e, ep.prev, ep.dt_prev, float(m0.back[j0]))
        where = {int(x): i for i, x in enumerate(rows)}
        if len(where) != len(r) or any(x not in where for x in r):
            return None
        order = np.array([where[x] for x in r], np.int64)
        k, n = len(order), P.shape[0]
        z, R = np.ascontiguousarray(z[order]), np.ascontiguousarray(R[order])
        hm = np.ascontiguousarray(to_model(H[order].reshape(2 * k, n)), float)
        jump = (k >= 4, int(sl.start), _chi2_isf(CLOCK_JUMP_P, 1), _chi2_isf(CLOCK_JUMP_PARITY_P, max(k - 1, 1)))
        ws = self._ws.get((n, k))
        if ws is None:
            ws = self._ws[(n, k)] = tight_fast.kalman.joseph_workspace(n, 2 * k)
        x = np.zeros(n)
        status, nis = np.zeros(k, np.int64), np.zeros(k)
        yb, sb = np.zeros((k, 3)), np.zeros((k, 3, 3))
        m = tight_fast.tight_update(P, ep.est, z, hm, R, tight_fast.thresholds(gate, k, m0.gate_key), jump, ws, x,
                                    status, nis, yb, sb)
        if not math.isnan(m):
            tight.clock_jumps.append((float(ep.t), -float(m)))  # (time, jump of the pseudoranges m)
        self.key = None  # a later generic call forms its rows anew
        return x, tight_fast.blocks_done(group, status, nis, yb, sb)


class _SatModel(Measurement):
    """One satellite over a chunk: ``rows`` the chunk-local IMU samples of its epochs,
    ``obs_rows`` its observation rows, a 2-row block (pseudorange, pseudorange rate)."""

    dim = 2
    nees_epoch = True
    blocks = (CLK,)
    gate_key = "gnss"  # gated at [filter] gnss_gate_probability when set (stacked.Gate)

    def __init__(self, sat, cache, rows, obs_rows, back):
        self.sat, self.name = sat, f"gnss_{sat}"
        self.cache = cache
        self.rows = np.asarray(rows, np.int64)
        self.obs_rows = np.asarray(obs_rows, np.int64)
        self.back = back

    def measure(self, j: int, ep: Epoch):
        r = int(self.obs_rows[j])
        z, H, R, where = self.cache.get(int(self.cache.tight.epoch_of[r]), ep, float(self.back[j]))
        i = where[r]
        return z[i], H[i], np.diag(R[i])


def tight_setup(setup, cfg, clock_spec, bias_sd_m=None, drift_sd_mps=None, systems=None):
    """The filter setup with the receiver clock states appended (state.CLK, its driving noise
    W_CLK last): Qc = diag(S_f, S_g) of the clock (:mod:`irsfusion.gnss.clock`), P0 the clock's
    initial sigmas after the snapshot clock estimate of :func:`tight_start` (or those given).
    ``systems`` the satellite systems observed ('G', 'E'; default from ``cfg.constellations``):
    with both, the inter-system bias state (ISB, prior cfg.isb_sd_m, random-walk density
    cfg.isb_rw_m_per_sqrt_s) and, with range-bias states, the Galileo block RBE.
    The registry's ``states`` hook (:func:`tight_states`) through
    :func:`irsfusion.measurements.registry.add_states`, for callers building a setup by hand."""
    from .registry import SensorState, add_states

    holder = type("_Tight", (), {"cfg": cfg, "clock": clock_spec, "systems": systems})()
    states = tight_states(setup, holder)
    if bias_sd_m is not None or drift_sd_mps is not None:
        b, d = np.sqrt(np.diag(states[0].cov))
        b = b if bias_sd_m is None else bias_sd_m
        d = d if drift_sd_mps is None else drift_sd_mps
        states = (SensorState(CLK, states[0].qc, np.diag([b * b, d * d])),) + states[1:]
    return add_states(setup, states)


def tight_start(state, setup, tight: TightGnss, t0):
    """(state, setup) at the start of a run: the clock estimate of the first epoch
    (:meth:`TightGnss.initial_clock`); with range-bias states, the prior variance and random-walk
    intensity of each satellite of that epoch at its elevation there (pr_sigma_slow,
    slow_rate_intensity), the others' at the mask elevation."""
    est = np.array(state.est, float)
    lay = setup.layout
    k_isb, k_rbe = lay.block("ISB"), lay.block("RBE")
    if k_isb is not None:
        b0, d0, sats, el, isb0 = tight.initial_clock(state.nav, t0, with_geometry=True, isb=True)
        est[k_isb] = isb0
    else:
        b0, d0, sats, el = tight.initial_clock(state.nav, t0, with_geometry=True)
    est[lay.CLK] = b0, d0
    if (lay.RB is None and k_rbe is None) or not len(sats):
        return dataclasses.replace(state, est=est), setup
    P = np.array(state.P, float)
    qc = setup.qc.copy()
    for block, noise, index, sis in ((lay.RB, lay.W_RB, prn_index, None),
                                     (k_rbe, lay.noise_block("RBE"), gal_index, tight.cfg.galileo_sisre_sigma_m)):
        if block is None:
            continue
        kr = index(sats)
        g = kr >= 0
        k = block.start + kr[g]
        P[k, k] = gnss_raw.pr_sigma_slow(tight.cfg, el[g], sis) ** 2
        qc[noise.start + kr[g]] = gnss_raw.slow_rate_intensity(tight.cfg, el[g])
    return dataclasses.replace(state, est=est, P=P), dataclasses.replace(setup, qc=qc, p0=P)


def epoch_table(innov, t_obs=None):
    """Satellites per epoch from innovations.csv's ``gnss_*`` rows: ``t_s``, ``n_sats`` (gated),
    ``n_used`` (accepted), ``nis_mean`` (2-dof NIS mean of the epoch)."""
    import pandas as pd

    g = innov[innov.sensor.astype(str).str.startswith("gnss_")]
    if not len(g):
        return pd.DataFrame(columns=["t_s", "n_sats", "n_used", "nis_mean"])
    by = g.groupby("t_s")
    return pd.DataFrame({"t_s": by.size().index.to_numpy(float), "n_sats": by.size().to_numpy(),
                         "n_used": by["accepted"].sum().to_numpy(), "nis_mean": by["nis"].mean().to_numpy()})


def gnss_frames(aided, sim) -> dict:
    """The GNSS tables of a simulated run with ``[gnss]``: ``gnss_obs`` (the raw observations),
    ``gnss_epochs`` (per raw epoch: satellites tracked, gated and used by the tight filter with
    the epoch's mean NIS, the least-squares fix's DOPs (NaN: no fix), the true receiver clock and,
    with tight coupling, the filter's clock bias / drift estimates and sigmas)."""
    import pandas as pd

    obs = sim.gnss
    clk = sim.gnss_clock
    t = clk["t_s"].to_numpy(float)
    counts = obs.groupby("t_s").size()
    df = pd.DataFrame({"t_s": t, "n_sats_tracked": [int(counts.get(x, 0)) for x in t]})
    ep = epoch_table(aided.innovations)
    df = df.merge(ep.rename(columns={"n_sats": "n_sats_gated"}), on="t_s", how="left")
    fix = sim.gps[["t_s", "pdop", "hdop"]] if sim.gps is not None and "pdop" in sim.gps.columns else None
    df = df.merge(fix, on="t_s", how="left") if fix is not None else df.assign(pdop=np.nan, hdop=np.nan)
    df["clock_bias_true_m"] = clk["clock_bias_m"].to_numpy()
    df["clock_drift_true_mps"] = clk["clock_drift_mps"].to_numpy()
    lay = aided.setup.layout
    nan = np.full(len(t), np.nan)
    if lay.CLK is not None:
        k = np.searchsorted(aided.t, t - 1e-9)  # the IMU sample of each epoch (after its update)
        k = np.minimum(k, len(aided.t) - 1)
        c0 = lay.CLK.start
        df["clock_bias_m"], df["clock_drift_mps"] = aided.est[k, c0], aided.est[k, c0 + 1]
        df["sd_clock_bias_m"], df["sd_clock_drift_mps"] = aided.sd[k, c0], aided.sd[k, c0 + 1]
    else:
        df["clock_bias_m"] = df["clock_drift_mps"] = df["sd_clock_bias_m"] = df["sd_clock_drift_mps"] = nan
    if lay.block("ISB") is not None:  # two systems: the inter-system bias estimate (and its truth)
        i = lay.block("ISB").start
        df["isb_m"], df["sd_isb_m"] = aided.est[k, i], aided.sd[k, i]
        df["isb_true_m"] = clk["isb_m"].to_numpy() if "isb_m" in clk.columns else nan
    return {"gnss_obs": obs.reset_index(drop=True), "gnss_epochs": df, "innovations": innovation_table(aided.innovations)}


def one_sensor(raw):
    """The filter's innovation records with every satellite's rows (``gnss_<sat>``) under the
    one sensor ``gnss`` and the satellite in a ``sat`` column (empty for the other sensors): the
    summary's counts and mean NIS (``gnss_accepted``, ``nis_gnss_mean``) and innovations.csv."""
    sensor = raw["sensor"].astype(str)
    is_sat = sensor.str.startswith("gnss_").to_numpy()
    r = raw.copy()
    r["sat"] = np.where(is_sat, sensor.str[5:], "")
    r.loc[is_sat, "sensor"] = "gnss"
    return r


def innovation_table(raw):
    """innovations.csv with the satellites' rows under the sensor ``gnss``: the pseudorange and
    pseudorange-rate innovations in ``innov_gnss_0`` (m), ``innov_gnss_1`` (m/s) and their sigmas
    in ``sd_innov_gnss_0``, ``sd_innov_gnss_1`` (a user measurement's columns,
    :func:`irsfusion.outputs.innovation_frame`), the satellite in the last column ``sat``."""
    from ..outputs import innovation_frame

    r = one_sensor(raw)
    out = innovation_frame(r.drop(columns="sat"))
    out["sat"] = r["sat"].to_numpy()
    return out


def gnss_summary(aided, sim) -> dict:
    """summary.json's ``gnss`` block: the coupling, satellites tracked per epoch (mean, min),
    the tight filter's pseudorange blocks accepted / rejected and their mean NIS (2 dof), and the
    RMS of its clock-bias and drift errors against the simulated clock."""
    fr = gnss_frames(aided, sim)["gnss_epochs"]
    inn = aided.innovations
    g = inn[inn.sensor.astype(str).str.startswith("gnss_")]
    out = {"coupling": sim.scenario.gnss.coupling, "epochs": int(len(fr)),
           "sats_tracked_mean": float(fr["n_sats_tracked"].mean()) if len(fr) else None,
           "sats_tracked_min": int(fr["n_sats_tracked"].min()) if len(fr) else None,
           "sat_blocks_accepted": int((g.accepted == 1).sum()), "sat_blocks_rejected": int((g.accepted == 0).sum()),
           "nis_sat_mean": float(g.nis.mean()) if len(g) else None, "nis_sat_dof": 2}
    if aided.setup.layout.CLK is not None:
        eb = fr["clock_bias_m"] - fr["clock_bias_true_m"]
        ed = fr["clock_drift_mps"] - fr["clock_drift_true_mps"]
        out["clock_bias_error_rms_m"] = float(np.sqrt(np.nanmean(eb**2)))
        out["clock_drift_error_rms_mps"] = float(np.sqrt(np.nanmean(ed**2)))
    if aided.setup.layout.block("ISB") is not None and len(fr):  # the ISB at the last epoch against its truth
        last = fr.iloc[-1]
        out["isb_final_m"], out["sd_isb_final_m"] = float(last["isb_m"]), float(last["sd_isb_m"])
        out["isb_true_final_m"] = float(last["isb_true_m"])
        out["isb_error_rms_m"] = float(np.sqrt(np.nanmean((fr["isb_m"] - fr["isb_true_m"]) ** 2)))
    return out


# ---- the sensor registry's declaration (catalog.SENSORS "gnss") --------------------------------


def tight_states(setup, tight):
    """The registry's ``states`` hook: the receiver clock (state.CLK: bias' = drift, Qc = diag(S_f,
    S_g) of the clock spec ``tight.clock``, Brown & Hwang 4th ed. Sec. 9.3) and, with
    ``range_bias_states``, a random-walk pseudorange bias per GPS satellite (state.RB), with the
    P0 of :func:`tight_setup` (the named blocks' F is the compiled kernel's); then the generic
    blocks of :func:`_system_states` (ISB, RBE, MP, MPE) for the systems ``tight.systems``
    (None: those of ``cfg.constellations``)."""
    from .registry import SensorState

    if setup.layout.GPS is not None:
        raise ValueError("tight GNSS coupling: no GPS Gauss-Markov states (build the setup without a GPS spec)")
    cfg, clock_spec = tight.cfg, tight.clock
    el_m = math.radians(cfg.mask_deg)
    # after the snapshot estimate (tight_start) the clock is known to about the size of the initial
    # position / velocity error seen along the lines of sight, plus the code noise (5 m, 0.5 m/s)
    po, ve = setup.layout.POS, setup.layout.VEL
    b = math.sqrt(np.trace(setup.p0[po, po])) + 5.0
    d = math.sqrt(np.trace(setup.p0[ve, ve])) + 0.5
    out = (SensorState(CLK, [clock_spec.s_f, clock_spec.s_g], np.diag([b * b, d * d])),)
    # RB: the slow errors' prior and random-walk intensity at the mask elevation until tight_start
    # sets each satellite's from its elevation at the first epoch
    if bool(getattr(cfg, "range_bias_states", False)):
        out += (SensorState(RB, np.full(RB.size, float(gnss_raw.slow_rate_intensity(cfg, el_m))),
                            np.eye(RB.size) * float(gnss_raw.pr_sigma_slow(cfg, el_m)) ** 2),)
    systems = getattr(tight, "systems", None)
    if systems is None:
        systems = ("G", "E") if getattr(cfg, "galileo", False) else ("G",)
    return out + _system_states(cfg, systems, el_m)


def _system_states(cfg, systems, el_m):
    """The generic blocks (state.aux_block) of the systems observed: with GPS and Galileo the ISB
    (random walk: F = 0, q = isb_rw_m_per_sqrt_s^2, P0 = isb_sd_m^2); with Galileo and
    ``range_bias_states`` the RBE block (the RB model: prior and random-walk intensity at the mask
    elevation ``el_m`` until tight_start sets each satellite's); with ``multipath_states`` MP (and
    MPE with Galileo): unit-variance first-order Gauss-Markov, F = -1/tau, q = 2/tau, P0 = 1
    (Brown & Hwang 4th ed. Sec. 2.9). In this order (the AUX region after CLK, RB)."""
    from .registry import SensorState

    out = ()
    if "G" in systems and "E" in systems:
        out += (SensorState(ISB, [cfg.isb_rw_m_per_sqrt_s**2], np.array([[cfg.isb_sd_m**2]]), np.zeros((1, 1))),)
    if bool(getattr(cfg, "range_bias_states", False)) and "E" in systems:
        s_slow = float(gnss_raw.pr_sigma_slow(cfg, el_m, cfg.galileo_sisre_sigma_m))
        out += (SensorState(RBE, np.full(RBE.size, float(gnss_raw.slow_rate_intensity(cfg, el_m))),
                            np.eye(RBE.size) * s_slow**2, np.zeros((RBE.size, RBE.size))),)
    if getattr(cfg, "multipath_states", False):
        tau = float(cfg.multipath_tau_s)
        for b in (MP,) + ((MPE,) if "E" in systems else ()):
            out += (SensorState(b, np.full(b.size, 2.0 / tau), np.eye(b.size), np.diag(np.full(b.size, -1.0 / tau))),)
    return out


def tight_from_sim(sim):
    """The registry's ``from_sim`` hook: the tight measurement of a simulated run with ``[gnss]
    coupling = "tight"`` on its raw observations and the error-free nominal constellation (its
    clock spec as ``.clock``), or None (no ``[gnss]`` observations, or loose coupling)."""
    g = getattr(sim.scenario, "gnss", None)
    if getattr(sim, "gnss", None) is None or g is None or g.coupling != "tight":
        return None
    return _tight_of(sim.gnss, sim.scenario, gnss_raw.satellite_source(g, sim.scenario.path))


def _tight_of(obs, sc, source):
    """The tight measurement of the observations ``obs`` of scenario ``sc`` ([gnss], the lever
    arm of [gps]) on the error-free satellite source, its clock spec as ``.clock``."""
    from ..gnss.clock import clock_preset

    g = sc.gnss
    tight = TightGnss(obs, source, g, sc.gps.lever_arm_m, g.time0_s)
    tight.clock = clock_preset(g.clock)
    return tight


def simulate_raw(sc, specs, truth, rng) -> dict:
    """The registry's ``simulate`` hook: with an enabled ``[gnss]`` the raw observations
    (:func:`irsfusion.sensors.gnss_raw.simulate_gnss` on the fixed stream ``rng["gnss"]``,
    simulate.STREAMS), the scripted faults added after the draws (``[[gnss_fault]]``,
    :mod:`irsfusion.gnss.faults`: the streams unchanged), the true receiver clock, and the loose
    receiver's least-squares fixes of the same signals as the ``gps`` table (none with < 4
    satellites; None with tight coupling and ``loose_fixes = false``, as in a streamed tight run:
    only gps.csv and the epoch table's DOP columns read them, and they are about 60 % of a tight
    flight's simulation time); {} without ``[gnss]``."""
    g = getattr(sc, "gnss", None)
    if g is None or not g.enabled:
        return {}
    from ..gnss.lsq_fix import spp_fixes

    src = gnss_raw.satellite_source(g, sc.path)
    obs, clock = gnss_raw.simulate_gnss(truth, g, sc.gps.lever_arm_m, rng["gnss"], src)
    if getattr(sc, "gnss_faults", ()):
        from ..gnss.faults import apply_faults

        obs = apply_faults(obs, sc.gnss_faults, str(sc.path or sc.name))
    fixes = spp_fixes(obs, src, g, g.time0_s) if g.coupling != "tight" or g.loose_fixes else None
    return {"gnss": obs, "gnss_clock": clock, "gps": fixes}


class _StreamCarry:
    """What a streamed run's receiver carries from chunk to chunk (:func:`flight_draws`): the
    loose receiver's last fix (the next epoch's least-squares start, lsq_fix.spp_fix_chunk), the
    faults' tracked-satellite test (gnss.faults.FaultWindows) and the clock jumps the tight filter
    absorbed (one list shared by every chunk's measurement, as the whole run's one measurement)."""

    def __init__(self, sc):
        from ..gnss.faults import FaultWindows

        self.x0 = None
        faults = getattr(sc, "gnss_faults", ())
        self.faults = FaultWindows(faults, str(sc.path or sc.name)) if faults else None
        self.clock_jumps = []


def flight_draws(sc, specs, n, dt, rng):
    """The registry's ``flight_draws`` hook (the streamed simulation, :mod:`irsfusion.streamsim`):
    with an enabled ``[gnss]``, every random number of the receiver over the flight of n
    intervals on its fixed stream ``rng`` (simulate.STREAMS["gnss"]: gnss_raw.gnss_draws, the
    draws of :func:`simulate_raw` in the same order, no truth needed), the error-free satellite
    source and the chunks' carry (:class:`_StreamCarry`); None without ``[gnss]``. The draws
    hold 5 (epochs x satellites) arrays: 46 MB for 10 h at 1 Hz of GPS, 98 MB with Galileo."""
    g = getattr(sc, "gnss", None)
    if g is None or not g.enabled:
        return None
    src = gnss_raw.satellite_source(g, sc.path)
    return gnss_raw.gnss_draws(g, rng, n + 1, dt, src), src, _StreamCarry(sc)


def chunk_readings(sc, specs, draws, piece, k0, k1, dt) -> dict:
    """The registry's ``chunk_readings`` hook: the chunk (k0, k1]'s tables from its truth piece
    (its first row sample k0, the look-ahead sample after k1) and the flight's draws, as
    :func:`simulate_raw` makes them for the whole flight: its epochs' observations
    (gnss_raw.observation_rows), the faults added row by row, and with tight coupling ``gnss``,
    the tight measurement of the chunk's observations (the filter's table); with loose coupling
    the receiver's fixes replacing ``gps`` (its iteration started at the previous chunk's last fix).
    Equal bit for bit to the whole run's rows (tests/test_streamsim.py)."""
    from ..gnss.lsq_fix import spp_fix_chunk

    d, src, carry = draws
    g = sc.gnss
    a, b = np.searchsorted(d.idx, k0, side="right"), np.searchsorted(d.idx, k1, side="right")
    obs = gnss_raw.observation_frame(gnss_raw.observation_rows(piece, g, sc.gps.lever_arm_m, d, a, b, k0))
    if carry.faults is not None:
        from ..gnss.faults import apply_faults

        obs = apply_faults(obs, carry.faults.faults, carry.faults.name, check=False)
        carry.faults.add(obs, float(piece.t[k1 - k0]), final=b == len(d.idx))
    if g.coupling != "tight":
        fixes, carry.x0 = spp_fix_chunk(obs, src, g, g.time0_s, carry.x0)
        return {"gps": fixes, "gnss": None}
    tight = _tight_of(obs, sc, src)
    tight.clock_jumps = carry.clock_jumps
    # tight coupling: the loose fixes are replaced in the filter (Sensor.replaces), so they are not
    # made (half of the readings' time: the outputs of a streamed run have no gps.csv)
    return {"gps": None, "gnss": tight}


def _for_chunk(setup, t, tight):
    return tight.for_chunk(setup, t)


def _start_states(state, setup, tight, t0):
    return tight_start(state, setup, tight, t0)


def _declaration():
    from .registry import Sensor

    # the filter's table "gnss" is the TightGnss measurement itself (its observations, satellite
    # source, catalogue and clock spec); the loose fixes ("gps") are replaced while it is applied
    return Sensor("gnss", "table", _for_chunk, lambda cfg: True, "gnss.coupling", frames=("ned", "wander"),
                  states=tight_states, start_states=_start_states, replaces=("gps",), from_sim=tight_from_sim,
                  innovations=one_sensor, simulate=simulate_raw, stream="gnss", flight_draws=flight_draws,
                  chunk_readings=chunk_readings)


SENSOR = _declaration()
