"""Snapshot least-squares position, velocity and clock from one epoch's pseudoranges and
pseudorange rates (single point positioning), the loose receiver of a simulated ``[gnss]`` run:
its fixes are what a loosely coupled filter receives from the same signals, so tight and loose
coupling are compared on one set of observations.

Weighted Gauss-Newton on pr_j = rho_j(r) + b (Groves 2013 Sec. 9.4.1, Eq. 9.126-9.127 in weighted
form; Kaplan & Hegarty 2017 Sec. 11.2): G = [d rho / d r, 1], W = R^-1 from the error catalogue
at each satellite's elevation and C/N0, dx = (G^T W G)^-1 G^T W (pr - rho - b), iterated from the
earth's centre (or the previous fix) to below 1 mm. The velocity and the clock drift are the
linear weighted least squares on prr_j = rho_dot_j(r, v) + d with the rows [d rho_dot / d v, 1].
The covariances (G^T W G)^-1 are the fix's 1-sigma columns; the DOPs come from the unweighted
G rotated into NED (Groves Eq. 9.128-9.129). Fewer than 4 satellites: no fix. With GPS and
Galileo satellites in one epoch, G gains a fifth column, 1 on the Galileo rows: the inter-system
bias (Groves 2013 Sec. 9.4.1, one clock unknown per system); then 5 satellites are needed.

A private solver for the simulation (``gnss.spp``, branch gnss-real, is the package's SPP for
real logs); the error-free satellite source is the filter's, as for the tight filter.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from .. import earth
from . import geometry

__all__ = ["epoch_fix", "spp_fixes", "spp_fix_chunk", "FIX_COLUMNS"]

FIX_COLUMNS = ("t_s", "lat_deg", "lon_deg", "alt_m", "vn_mps", "ve_mps", "vd_mps", "sd_north_m", "sd_east_m",
               "sd_down_m", "sd_vn_mps", "sd_ve_mps", "sd_vd_mps", "n_sats", "pdop", "hdop", "clock_bias_m",
               "clock_drift_mps")


def epoch_fix(source, sats, t_gps, pr, prr, cn0, cfg, x0=None):
    """The weighted least-squares fix of one epoch (module docstring): a dict with ``r`` (3,)
    ECEF m, ``b`` m, ``v`` (3,) ECEF m/s, ``d`` m/s, ``P_r`` (4, 4) over (r, b), ``P_v`` (4, 4)
    over (v, d), ``G`` (n, 4) the position geometry, or None with fewer than 4 satellites."""
    from ..sensors.gnss_raw import pr_sigma, prr_sigma
    from .sky import transmit_states

    # two systems: a fifth unknown, the inter-system bias, on the Galileo rows (Groves 2013 Sec. 9.4.1)
    is_e = np.array([str(s)[:1] == "E" for s in sats])
    two = bool(is_e.any() and (~is_e).any())
    if len(sats) < 4 + two:
        return None
    x = np.zeros(4 + two) if x0 is None or len(x0) != 4 + two else np.array(x0, float)
    sis = None
    if two:
        from ..sensors.gnss_raw import sisre_of

        sis = sisre_of(cfg, sats)
    for _ in range(12):
        pos, vel, cb, cd = transmit_states(source, sats, t_gps, x[:3])
        rho, u, j_r = geometry.range_and_jacobian(pos, x[:3])
        el = _elevation(x[:3], u)
        w = 1.0 / (pr_sigma(cfg, el, cn0) if sis is None else pr_sigma(cfg, el, cn0, sis)) ** 2
        cols = [j_r, np.ones(len(sats))] + ([is_e.astype(float)] if two else [])
        G = np.column_stack(cols)
        res = pr - (rho + x[3] - geometry.C_LIGHT * cb + (x[4] * is_e if two else 0.0))
        N = G.T @ (w[:, None] * G)
        dx = np.linalg.solve(N, G.T @ (w * res))
        x += dx
        if np.linalg.norm(dx) < 1e-3:
            break
    P_r = np.linalg.inv(N)
    geo = geometry.tight_geometry(pos, vel, x[:3], np.zeros(3))  # range_rate and its Jacobians, one solution
    jv, rr0 = geo.jrr_v, geo.rate
    Gv = np.column_stack([jv, np.ones(len(sats))])
    wv = 1.0 / prr_sigma(cfg, el, cn0) ** 2
    Nv = Gv.T @ (wv[:, None] * Gv)
    y = np.linalg.solve(Nv, Gv.T @ (wv * (prr - rr0 + geometry.C_LIGHT * cd)))
    out = {"r": x[:3], "b": x[3], "v": y[:3], "d": y[3], "P_r": P_r, "P_v": np.linalg.inv(Nv), "G": G}
    if two:
        out["isb"] = x[4]
    return out


def _epoch_groups(obs: pd.DataFrame):
    """(t, row indices) of each epoch of ``obs`` in time order, each epoch's rows in table order:
    ``obs.groupby("t_s", sort=True)``'s groups, without a DataFrame built per epoch."""
    t = obs["t_s"].to_numpy(float)
    order = np.argsort(t, kind="stable")
    order = order[~np.isnan(t[order])]  # groupby drops a NaN key
    ts = t[order]
    cut = np.flatnonzero(ts[1:] != ts[:-1]) + 1
    return [(t[g[0]], g) for g in np.split(order, cut)] if len(order) else []


def _elevation(r, u):
    """Elevations (rad) of the lines of sight u from r; 90 deg for all (equal weights) while the
    iteration is still far below the earth's surface (started at the centre)."""
    if np.linalg.norm(r) < 6.0e6:
        return np.full(len(u), np.pi / 2)
    lat, lon, _ = earth.ecef_to_lla(*r)
    un = u @ earth.mat_ne(float(lat), float(lon)).T
    return np.arcsin(np.clip(-un[:, 2], -1.0, 1.0))


def spp_fixes(obs: pd.DataFrame, source, cfg, time0_s=0.0) -> pd.DataFrame:
    """The fixes (:data:`FIX_COLUMNS`, antenna position and velocity, NED 1-sigma from the
    least-squares covariance, DOPs) of every epoch of ``obs`` with at least 4 satellites."""
    return spp_fix_chunk(obs, source, cfg, time0_s)[0]


def spp_fix_chunk(obs: pd.DataFrame, source, cfg, time0_s=0.0, x0=None):
    """(:func:`spp_fixes` of ``obs``, the last fix's (r, b[, isb])): each epoch's iteration starts
    at the previous fix, ``x0`` for the first (None: the earth's centre), so a streamed run that
    passes each chunk's last fix on to the next gets the whole run's fixes bit for bit."""
    rows = []
    sat, pr = obs["sat"].to_numpy(), obs["pr_m"].to_numpy(float)
    prr, cn0 = obs["prr_mps"].to_numpy(float), obs["cn0_dbhz"].to_numpy(float)
    for t, g in _epoch_groups(obs):
        f = epoch_fix(source, sat[g].tolist(), time0_s + float(t), pr[g], prr[g], cn0[g], cfg, x0)
        if f is None:
            continue
        x0 = np.concatenate([f["r"], [f["b"]], [f["isb"]] if "isb" in f else []])
        lat, lon, h = (float(v) for v in earth.ecef_to_lla(*f["r"]))
        c_ne = earth.mat_ne(lat, lon)
        v_n = c_ne @ f["v"]
        sd_r = np.sqrt(np.diag(c_ne @ f["P_r"][:3, :3] @ c_ne.T))
        sd_v = np.sqrt(np.diag(c_ne @ f["P_v"][:3, :3] @ c_ne.T))
        g_n = np.column_stack([f["G"][:, :3] @ c_ne.T, f["G"][:, 3:]])  # Groves Eq. 9.128: NED geometry
        q = np.linalg.inv(g_n.T @ g_n)
        rows.append((float(t), np.degrees(lat), np.degrees(lon), h, *v_n, *sd_r, *sd_v, len(g),
                     float(np.sqrt(np.trace(q[:3, :3]))), float(np.sqrt(q[0, 0] + q[1, 1])), f["b"], f["d"]))
    return pd.DataFrame(rows, columns=list(FIX_COLUMNS)), x0
