"""Simulated raw GNSS observations: pseudorange and pseudorange rate (Doppler) of every visible
satellite from the truth trajectory, for the tightly coupled filter
(:mod:`irsfusion.measurements.gnss_tight`).

Observation model (Groves 2013 Sec. 9.3.1 and 9.4, the error budget of Sec. 9.4):
    pr  = rho + b_r - c dt_s + e_iono + e_tropo + e_mp + e_code
    prr = rho_dot + d_r - c ddt_s + e_dopp
rho the Sagnac-corrected geometric range from the antenna at the reception time to the
satellite at its transmission time (:mod:`irsfusion.gnss.geometry`, :mod:`irsfusion.gnss.sky`), rho_dot the range rate; b_r,
d_r the receiver clock bias and drift (:mod:`irsfusion.gnss.clock`), dt_s, ddt_s the simulated
satellite's clock terms of the satellite source, i.e. its SISRE (:mod:`irsfusion.gnss.constellation`:
-c dt_s is the range error the error-free broadcast model leaves). The error terms (the
residuals after the corrections a receiver applies; each a key of :class:`GnssConfig`):

    term      key(s)                          model and source
    SISRE     sisre_sigma_m, sisre_rate_sigma_mps   a random constant + rate per satellite (the
              broadcast clock and ephemeris error on the line of sight; GPS SPS PS 2020
              Sec. 3.4.1 bounds the global average SIS URE at 7.0 m 95 %; the default 0.5 m is well inside)
    iono      iono_zenith_sigma_m, iono_tau_s  first-order Gauss-Markov per satellite times the
              Klobuchar obliquity factor F = 1 + 16 (0.53 - E)^3, E the elevation in
              semicircles (IS-GPS-200 Sec. 20.3.3.5.2.5): the residual of the broadcast
              Klobuchar correction, which removes about half of the delay (Klobuchar 1987)
    tropo     tropo_zenith_sigma_m, tropo_tau_s  Gauss-Markov per satellite times the mapping
              m(E) = 1.001 / sqrt(0.002001 + sin^2 E) (RTCA DO-229 App. A.4.2.4, whose zenith
              residual sigma is 0.12 m): the residual of the Saastamoinen model
    code      code_sigma_m at cn0_ref_dbhz      white, sigma scaled by sqrt(10^((C/N0_ref - C/N0)/10))
              (DLL tracking noise ~ 1/sqrt(C/N0), Groves 2013 Sec. 9.3.3)
    C/N0      cn0_zenith_dbhz, cn0_horizon_dbhz  C/N0 = horizon + (zenith - horizon) sin E
    multipath multipath_sigma_m, multipath_el0_deg, multipath_tau_s  Gauss-Markov per satellite,
              sigma = multipath_sigma_m exp(-E / el0) (low satellites see the strongest
              ground reflections; Groves 2013 Sec. 9.4.4)
    Doppler   doppler_sigma_mps at cn0_ref_dbhz  white, scaled as the code noise (FLL/PLL
              tracking noise, Groves 2013 Sec. 9.3.3)

Systems (``constellations``, default ["gps"]): GPS (the 24-slot table or a YUMA almanac) and
optionally Galileo (the Walker 24/3/1 reference constellation of the Galileo OS SDD,
:func:`irsfusion.gnss.constellation.nominal_galileo`). The receiver clock keeps GPS time, so a
Galileo pseudorange carries the offset of Galileo system time (GST) from GPS time as seen by
this receiver, the GGTO plus the receiver's inter-system hardware delay difference (Groves 2013
Sec. 9.3 / 14.3.2: the inter-system bias, ISB):
    pr_E = rho + b_r + isb(t) - c dt_s + ...,   prr_E = rho_dot + d_r + isb_dot - c ddt_s + ...
    isb(t) = ggto_m + ggto_drift_mps t      (a constant plus a drift; keys ggto_m, ggto_drift_mps)
The Galileo SISRE is its own key, ``galileo_sisre_sigma_m`` (the OS SDD, Issue 1.1 Sec. 3.4.1,
bounds the SIS ranging error at 7 m 95 % per satellite; the default 0.5 m is well inside, as
GPS's). The other error terms are the same catalogue for both systems.

Visibility: the elevation mask ``mask_deg``; ``blockage`` rows [az_from_deg, az_to_deg,
el_below_deg] hide the satellites in that azimuth sector (clockwise from az_from to az_to) below
that elevation (a building, terrain); ``body_mask_deg`` hides those below that elevation above the
airframe's x-y plane (the wing and fuselage shadowing of a banked aircraft: in a 30-deg bank a
0-deg body mask hides the low satellites on the high wing's side); ``losses`` rows [start_s, duration_s, n_keep] keep only the
n_keep highest satellites in that window (a scripted partial sky).

Randomness: the receiver's own stream (``simulate.STREAMS["gnss"]``), drawn in a fixed order on
the full grid of epochs x constellation satellites (clock, SISRE, code, Doppler, multipath,
iono, tropo), so a mask or a loss never changes the other observations' errors. With Galileo its
draws (SISRE, then the five white grids) follow all of GPS's on the same stream, so adding
Galileo does not change a GPS observation's errors. The draws need no truth
(:func:`gnss_draws`, the Gauss-Markov series filtered over the whole flight) and the readings are
made epoch by epoch from the truth (:func:`observation_rows`), so a streamed run draws once and
makes each chunk's observations from its truth piece, equal to the whole run's bit for bit.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pandas as pd

from ..gnss import geometry, sky
from ..gnss.clock import clock_preset, simulate_clock
from ..gnss.constellation import C_LIGHT, MultiSource, nominal_galileo, nominal_gps, satellite_names, with_sisre

__all__ = ["GnssConfig", "OBS_COLUMNS", "simulate_gnss", "GnssDraws", "gnss_draws", "observation_rows",
           "observation_frame", "obliquity_klobuchar", "tropo_mapping", "cn0_of_elevation",
           "pr_sigma", "prr_sigma", "visible_count"]

OBS_COLUMNS = ("t_s", "sat", "pr_m", "prr_mps", "cn0_dbhz", "el_deg", "az_deg")


@dataclasses.dataclass(frozen=True)
class GnssConfig:
    """The scenario's ``[gnss]`` table: the raw-observation receiver (module docstring) and the
    coupling of the filter: ``coupling = "tight"`` (pseudoranges and pseudorange rates,
    :mod:`irsfusion.measurements.gnss_tight`) or ``"loose"`` (the ``[gps]`` fixes, which the
    receiver gives only at epochs with at least 4 satellites)."""

    enabled: bool = True
    coupling: str = "tight"
    rate_hz: float = 1.0
    time0_s: float = 0.0  # GNSS time at the run's t = 0 (which sky the flight sees)
    mask_deg: float = 10.0
    clock: str = "tcxo"
    sisre_sigma_m: float = 0.5
    sisre_rate_sigma_mps: float = 0.0
    iono_zenith_sigma_m: float = 0.5
    iono_tau_s: float = 1800.0
    tropo_zenith_sigma_m: float = 0.12
    tropo_tau_s: float = 3600.0
    code_sigma_m: float = 0.5
    cn0_ref_dbhz: float = 45.0
    cn0_zenith_dbhz: float = 48.0
    cn0_horizon_dbhz: float = 35.0
    multipath_sigma_m: float = 1.0
    multipath_el0_deg: float = 15.0
    multipath_tau_s: float = 20.0
    doppler_sigma_mps: float = 0.05
    blockage: tuple[tuple[float, float, float], ...] = ()
    body_mask_deg: float | None = None  # airframe mask: hidden below this elevation above the body x-y plane
    losses: tuple[tuple[float, float, float], ...] = ()
    almanac: str | None = None  # a YUMA almanac file (relative to the scenario's folder); None: the nominal 24 slots
    range_bias_states: bool = True  # tight filter: a pseudorange-bias state per satellite (state.RB) for the slow errors
    constellations: tuple[str, ...] = ("gps",)  # "gps" and/or "galileo" (module docstring, Systems)
    galileo_sisre_sigma_m: float = 0.5  # Galileo SISRE (OS SDD Issue 1.1 Sec. 3.4.1 bound: 7 m 95 %)
    ggto_m: float = 3.0  # simulated GST - GPS time offset + receiver inter-system delay at t = 0 (m, ~10 ns)
    ggto_drift_mps: float = 1.0e-4  # its drift (m/s)
    isb_sd_m: float = 5.0  # tight filter: the ISB state's prior sigma after the snapshot estimate (m)
    isb_rw_m_per_sqrt_s: float = 1.0e-3  # tight filter: the ISB state's random-walk density (m/sqrt(s); 0: a constant)
    multipath_states: bool = False  # tight filter: the multipath as a Gauss-Markov state per satellite (gnss_tight.MP, MPE)
    loose_fixes: bool = True  # tight coupling: the loose receiver's fixes made too (gps.csv, the epoch table's DOPs)

    @property
    def galileo(self) -> bool:
        """Galileo is simulated (two systems: the tight filter gets the ISB state)."""
        return "galileo" in self.constellations

    def validate(self):
        known = ("gps", "galileo")
        if not self.constellations or any(c not in known for c in self.constellations) or \
                len(set(self.constellations)) != len(self.constellations):
            raise ValueError(f"constellations: a non-empty list of distinct names out of {list(known)}, "
                             f"got {list(self.constellations)}")
        if "gps" not in self.constellations:
            raise ValueError('constellations: "gps" is required (the receiver clock keeps GPS time)')
        if not (self.galileo_sisre_sigma_m >= 0 and self.isb_sd_m > 0 and self.isb_rw_m_per_sqrt_s >= 0):
            raise ValueError("galileo_sisre_sigma_m >= 0, isb_sd_m > 0 and isb_rw_m_per_sqrt_s >= 0 required, got "
                             f"{self.galileo_sisre_sigma_m!r}, {self.isb_sd_m!r}, {self.isb_rw_m_per_sqrt_s!r}")
        if self.coupling not in ("tight", "loose"):
            raise ValueError(f'coupling must be "tight" or "loose", got {self.coupling!r}')
        if self.coupling == "loose" and not self.loose_fixes:
            raise ValueError('loose_fixes = false needs coupling = "tight" (the loose filter reads the fixes)')
        clock_preset(self.clock)
        if not (0 < self.rate_hz <= 20):
            raise ValueError(f"rate_hz must be in (0, 20], got {self.rate_hz!r}")
        if not (0 <= self.mask_deg < 90):
            raise ValueError(f"mask_deg must be in [0, 90), got {self.mask_deg!r}")
        for k in ("sisre_sigma_m", "sisre_rate_sigma_mps", "iono_zenith_sigma_m", "tropo_zenith_sigma_m",
                  "multipath_sigma_m"):
            if not getattr(self, k) >= 0:
                raise ValueError(f"{k} must be >= 0, got {getattr(self, k)!r}")
        for k in ("code_sigma_m", "doppler_sigma_mps", "iono_tau_s", "tropo_tau_s", "multipath_tau_s",
                  "multipath_el0_deg"):
            if not getattr(self, k) > 0:
                raise ValueError(f"{k} must be > 0, got {getattr(self, k)!r}")
        if not self.cn0_zenith_dbhz >= self.cn0_horizon_dbhz:
            raise ValueError("cn0_zenith_dbhz must be >= cn0_horizon_dbhz")
        for i, (a0, a1, e) in enumerate(self.blockage):
            if not (0 <= a0 <= 360 and 0 <= a1 <= 360 and 0 < e <= 90):
                raise ValueError(f"blockage[{i}]: [az_from_deg, az_to_deg, el_below_deg] in [0, 360], [0, 360], "
                                 f"(0, 90], got {[a0, a1, e]}")
        if self.body_mask_deg is not None and not (-90 <= self.body_mask_deg < 90):
            raise ValueError(f"body_mask_deg must be in [-90, 90), got {self.body_mask_deg!r}")
        for i, (s, d, n) in enumerate(self.losses):
            if not (s >= 0 and d > 0 and n >= 0 and float(n).is_integer()):
                raise ValueError(f"losses[{i}]: [start_s >= 0, duration_s > 0, n_keep a whole number >= 0], "
                                 f"got {[s, d, n]}")


# ---- error-term models ----------------------------------------------------------------------


def obliquity_klobuchar(el):
    """Klobuchar obliquity factor F = 1 + 16 (0.53 - E)^3, E elevation in semicircles
    (IS-GPS-200 Sec. 20.3.3.5.2.5); el in rad."""
    e = np.asarray(el, float) / math.pi
    return 1.0 + 16.0 * (0.53 - e) ** 3


def tropo_mapping(el):
    """Tropospheric mapping m(E) = 1.001 / sqrt(0.002001 + sin^2 E) (RTCA DO-229 App. A.4.2.4); el in rad."""
    s = np.sin(np.asarray(el, float))
    return 1.001 / np.sqrt(0.002001 + s * s)


def cn0_of_elevation(cfg: GnssConfig, el):
    """C/N0 (dB-Hz) of a satellite at elevation el (rad): horizon + (zenith - horizon) sin E."""
    return cfg.cn0_horizon_dbhz + (cfg.cn0_zenith_dbhz - cfg.cn0_horizon_dbhz) * np.sin(np.maximum(el, 0.0))


def _cn0_scale(cfg, cn0):
    """Tracking-noise scale sqrt(10^((C/N0_ref - C/N0)/10)) (Groves 2013 Sec. 9.3.3)."""
    return np.sqrt(10.0 ** ((cfg.cn0_ref_dbhz - np.asarray(cn0, float)) / 10.0))


def _multipath_sigma(cfg, el):
    return cfg.multipath_sigma_m * np.exp(-np.degrees(np.asarray(el, float)) / cfg.multipath_el0_deg)


def pr_sigma(cfg: GnssConfig, el, cn0, sisre_sigma_m=None, fast_sigma_m=None):
    """Total 1-sigma (m) of a pseudorange's errors at elevation el (rad) and C/N0 (dB-Hz): the
    root sum square of the catalogued terms (module docstring), the filter's white R without
    range-bias states (``sisre_sigma_m``: the satellites' SISRE sigma, default cfg.sisre_sigma_m;
    ``fast_sigma_m``: :func:`pr_sigma_fast` already computed for these rows, cn0 then unused)."""
    fast = pr_sigma_fast(cfg, el, cn0) if fast_sigma_m is None else fast_sigma_m
    return np.hypot(fast, pr_sigma_slow(cfg, el, sisre_sigma_m))


def pr_sigma_code(cfg: GnssConfig, cn0):
    """1-sigma (m) of the white code tracking noise at C/N0 (dB-Hz) alone: R of a pseudorange whose
    multipath and slow errors are states (Groves 2013 Sec. 9.3.3)."""
    return cfg.code_sigma_m * _cn0_scale(cfg, cn0)


def multipath_sigma(cfg: GnssConfig, el):
    """Steady-state 1-sigma (m) of the simulated multipath at elevation el (rad):
    multipath_sigma_m exp(-E / el0) (module docstring; Groves 2013 Sec. 9.4.4)."""
    return _multipath_sigma(cfg, el)


def pr_sigma_fast(cfg: GnssConfig, el, cn0, code_sigma_m=None):
    """1-sigma (m) of the fast pseudorange errors: code noise and multipath (seconds).
    ``code_sigma_m``: :func:`pr_sigma_code` of these rows already computed (cn0 then unused; the
    tight filter computes it once per observation row, the same bits)."""
    el = np.asarray(el, float)
    code = pr_sigma_code(cfg, cn0) if code_sigma_m is None else code_sigma_m
    return np.hypot(code, _multipath_sigma(cfg, el))


def pr_sigma_slow(cfg: GnssConfig, el, sisre_sigma_m=None):
    """1-sigma (m) of the slow pseudorange errors: SISRE, ionosphere and troposphere residuals
    (tens of minutes and longer), the range-bias states' prior (``sisre_sigma_m``: default
    cfg.sisre_sigma_m, the GPS one; :func:`sisre_of` for a mixed set)."""
    el = np.asarray(el, float)
    sis = cfg.sisre_sigma_m if sisre_sigma_m is None else np.asarray(sisre_sigma_m, float)
    return np.sqrt(sis**2 + (cfg.iono_zenith_sigma_m * obliquity_klobuchar(el)) ** 2 +
                   (cfg.tropo_zenith_sigma_m * tropo_mapping(el)) ** 2)


def sisre_of(cfg: GnssConfig, sats):
    """The SISRE sigma (m) of each satellite: ``galileo_sisre_sigma_m`` for Galileo ('E..'),
    ``sisre_sigma_m`` for the others; None when there is no Galileo satellite (the default)."""
    is_e = np.array([str(x)[:1] == "E" for x in sats], bool)
    return np.where(is_e, cfg.galileo_sisre_sigma_m, cfg.sisre_sigma_m) if is_e.any() else None


def slow_rate_intensity(cfg: GnssConfig, el):
    """Random-walk intensity (m^2/s) of the slow pseudorange errors at elevation el: 2 sigma^2 / tau
    of the ionosphere and troposphere Gauss-Markov terms (Brown & Hwang 4th ed. Sec. 2.9, the
    package's random-walk bound on a Gauss-Markov process) plus the square of the SISRE rate's
    sigma over one second (a drift of that size grows like a walk of that intensity for ~1 s;
    at the default 0 it adds nothing)."""
    el = np.asarray(el, float)
    return (2.0 * (cfg.iono_zenith_sigma_m * obliquity_klobuchar(el)) ** 2 / cfg.iono_tau_s +
            2.0 * (cfg.tropo_zenith_sigma_m * tropo_mapping(el)) ** 2 / cfg.tropo_tau_s + cfg.sisre_rate_sigma_mps**2)


def prr_sigma(cfg: GnssConfig, el, cn0):
    """1-sigma (m/s) of a pseudorange rate: the Doppler noise scaled by C/N0 and the SISRE rate
    (the Doppler measures the carrier phase rate: code multipath does not enter it)."""
    el = np.asarray(el, float)
    d = cfg.doppler_sigma_mps * _cn0_scale(cfg, cn0)
    return np.sqrt(d**2 + cfg.sisre_rate_sigma_mps**2)


def _gauss_markov(w, dt, tau):
    """Unit-variance first-order Gauss-Markov series along axis 0 from white draws w (k, m):
    x_0 = w_0, x_k = a x_{k-1} + sqrt(1 - a^2) w_k, a = exp(-dt / tau) (exact discretization,
    Brown & Hwang 4th ed. Sec. 2.9)."""
    from ._signal import lfilter

    a = math.exp(-dt / tau)
    x = lfilter([math.sqrt(1.0 - a * a)], [1.0, -a], w, axis=0)
    return x + (a ** np.arange(len(w)))[:, None] * (1.0 - math.sqrt(1.0 - a * a)) * w[:1]


def _in_sector(az_deg, a0, a1):
    return (az_deg >= a0) & (az_deg <= a1) if a0 <= a1 else (az_deg >= a0) | (az_deg <= a1)


def _antenna_ecef(truth, idx, lever):
    """Antenna ECEF position (k, 3) and earth-fixed velocity (k, 3) at the truth rows idx: the
    IMU position plus C_e^n^T C_b^n l (Groves 2013 Sec. 14.3.1 lever arm), the velocity from
    central differences of the antenna position on the truth grid (error O(dt^2))."""
    from ..attitude import quat_to_mat
    from ..earth import lla_to_ecef, mat_ne

    def pos(rows):
        x, y, z = lla_to_ecef(truth.lat[rows], truth.lon[rows], truth.alt[rows])
        r = np.stack([x, y, z], axis=1)
        if np.any(lever):
            c_nb = np.array([quat_to_mat(tuple(q)) for q in truth.quat_nb[rows]])
            c_en = np.swapaxes(mat_ne(truth.lat[rows], truth.lon[rows]), -1, -2)
            r = r + np.einsum("kij,kjl,l->ki", c_en, c_nb, lever)
        return r

    n = len(truth.t)
    lo, hi = np.maximum(idx - 1, 0), np.minimum(idx + 1, n - 1)
    v = (pos(hi) - pos(lo)) / (truth.t[hi] - truth.t[lo])[:, None]
    return pos(idx), v


def simulate_gnss(truth, cfg: GnssConfig, lever_arm_b, rng: np.random.Generator, constellation=None) -> pd.DataFrame:
    """(obs, clock): the observation table (:data:`OBS_COLUMNS`, one row per visible satellite
    per epoch, sorted by t_s then sat) of a receiver on the truth trajectory, its antenna at the
    body-frame lever arm, epochs every 1/rate_hz from t[0] + 1/rate_hz on the truth grid; and the
    true receiver clock at every epoch (``t_s``, ``clock_bias_m``, ``clock_drift_mps``), for the
    evaluation. The two parts of :func:`gnss_draws` (every random number, no truth) and
    :func:`observation_rows` (the readings from the truth), which a streamed run calls chunk by
    chunk (:mod:`irsfusion.streamsim`)."""
    d = gnss_draws(cfg, rng, len(truth.t), truth.dt, constellation, truth.t)
    rows = observation_rows(truth, cfg, lever_arm_b, d, 0, len(d.idx), 0)
    return observation_frame(rows), d.clock_frame()


@dataclasses.dataclass(frozen=True, eq=False)
class GnssDraws:
    """The random part of a receiver's observations over a whole flight (:func:`gnss_draws`): the
    epochs (IMU sample ``idx``, time ``t``), the source with its drawn SISRE, the satellite
    names, the receiver clock, the inter-system bias, and per epoch x satellite (k, m) the white
    code and Doppler draws and the unit Gauss-Markov multipath, iono and tropo series."""

    idx: np.ndarray
    t: np.ndarray
    src: object
    sats: list
    is_e: np.ndarray
    clk_b: np.ndarray
    clk_d: np.ndarray
    isb: np.ndarray
    w_code: np.ndarray
    w_dopp: np.ndarray
    g_mp: np.ndarray
    g_iono: np.ndarray
    g_tropo: np.ndarray

    def clock_frame(self) -> pd.DataFrame:
        """The true receiver clock at every epoch (t_s, clock_bias_m, clock_drift_mps; isb_m with Galileo)."""
        clock = pd.DataFrame({"t_s": self.t, "clock_bias_m": self.clk_b, "clock_drift_mps": self.clk_d})
        if self.is_e.any():
            clock["isb_m"] = self.isb  # the true inter-system bias (Galileo - GPS), m
        return clock


def gnss_draws(cfg: GnssConfig, rng: np.random.Generator, size: int, dt: float, constellation=None,
               t_grid=None) -> GnssDraws:
    """Every random number of the observations of a flight of ``size`` IMU samples ``dt`` apart,
    drawn in their fixed order on the full grid (module docstring: clock, then each system's SISRE
    and white grids), the Gauss-Markov series filtered over the whole flight: no truth needed.
    ``t_grid`` the truth's sample times (default ``arange(size) * dt``, the generator's grid)."""
    src0 = nominal_gps() if constellation is None else constellation
    parts = src0.sources if isinstance(src0, MultiSource) else (src0,)  # GPS first, then Galileo
    step = max(1, int(round(1.0 / (cfg.rate_hz * dt))))
    idx = np.arange(step, size, step)
    t = (np.arange(size) * dt if t_grid is None else np.asarray(t_grid))[idx]
    clk_b, clk_d = simulate_clock(clock_preset(cfg.clock), t, rng)
    src, sats, w_code, w_dopp, w_mp, w_iono, w_tropo = _system_draws(parts, cfg, rng, len(idx))
    k = len(idx)
    # the inter-system bias of the Galileo pseudoranges (module docstring, Systems): GGTO + drift
    is_e = np.array([s[:1] == "E" for s in sats])
    isb = cfg.ggto_m + cfg.ggto_drift_mps * t
    dt_e = step * dt
    g_mp = _gauss_markov(w_mp, dt_e, cfg.multipath_tau_s) if k else w_mp
    g_iono = _gauss_markov(w_iono, dt_e, cfg.iono_tau_s) if k else w_iono
    g_tropo = _gauss_markov(w_tropo, dt_e, cfg.tropo_tau_s) if k else w_tropo
    return GnssDraws(idx, t, src, sats, is_e, clk_b, clk_d, isb, w_code, w_dopp, g_mp, g_iono, g_tropo)


def observation_frame(rows) -> pd.DataFrame:
    """The observation table (:data:`OBS_COLUMNS`) of the rows of :func:`observation_rows`."""
    return pd.DataFrame(rows, columns=list(OBS_COLUMNS))


def observation_rows(truth, cfg: GnssConfig, lever_arm_b, d: GnssDraws, e0: int, e1: int, k0: int) -> list:
    """The observation rows (tuples of :data:`OBS_COLUMNS`) of the epochs e0..e1-1 of the draws
    ``d``, from the truth ``truth`` whose row 0 is IMU sample k0 (the whole flight: k0 = 0; a
    streamed chunk: its piece, with the look-ahead sample for the antenna velocity's central
    difference)."""
    from ..attitude import quat_to_mat
    from ..earth import mat_ne

    idx = d.idx[e0:e1] - k0
    if not len(idx):
        return []
    src, sats, is_e = d.src, d.sats, d.is_e
    r_ant, v_ant = _antenna_ecef(truth, idx, np.asarray(lever_arm_b, float))
    rows = []
    for i_loc, e in enumerate(range(e0, e1)):
        ke = idx[i_loc]
        tg = cfg.time0_s + d.t[e]
        pos, vel, cb, cd = sky.transmit_states(src, sats, tg, r_ant[i_loc])
        rho, u = geometry.sagnac_range(pos, r_ant[i_loc])
        rr = geometry.range_rate(pos, vel, r_ant[i_loc], v_ant[i_loc])
        az, el = geometry.az_el((truth.lat[ke], truth.lon[ke], truth.alt[ke]), pos)
        cn0 = cn0_of_elevation(cfg, el)
        sc = _cn0_scale(cfg, cn0)
        # the satellite clock enters as -c dt_s (the interface's clk_bias_s is what a receiver adds
        # to a pseudorange, gnss.ephemeris): with the simulated source's SISRE as dt_s, a receiver
        # that knew it would recover rho + b exactly; the filter's error-free source sees -SISRE
        pr = (rho + d.clk_b[e] - C_LIGHT * cb + cfg.iono_zenith_sigma_m * obliquity_klobuchar(el) * d.g_iono[e] +
              cfg.tropo_zenith_sigma_m * tropo_mapping(el) * d.g_tropo[e] + _multipath_sigma(cfg, el) * d.g_mp[e] +
              cfg.code_sigma_m * sc * d.w_code[e])
        prr = rr + d.clk_d[e] - C_LIGHT * cd + cfg.doppler_sigma_mps * sc * d.w_dopp[e]
        if is_e.any():
            pr, prr = pr + np.where(is_e, d.isb[e], 0.0), prr + np.where(is_e, cfg.ggto_drift_mps, 0.0)
        el_b = None
        if cfg.body_mask_deg is not None:  # the line of sight in body axes: elevation above the x-y plane
            un = geometry.line_of_sight(pos, r_ant[i_loc]) @ mat_ne(truth.lat[ke], truth.lon[ke]).T
            ub = un @ np.asarray(quat_to_mat(tuple(truth.quat_nb[ke])), float)  # (C_b^n)^T u^n, row form
            el_b = np.degrees(np.arcsin(np.clip(-ub[:, 2], -1.0, 1.0)))
        vis = _visible(cfg, d.t[e], np.degrees(az), np.degrees(el), el_b)
        for i in np.flatnonzero(vis):
            rows.append((d.t[e], sats[i], pr[i], prr[i], cn0[i], math.degrees(el[i]), math.degrees(az[i])))
    return rows


def _system_draws(parts, cfg, rng, k):
    """(the source with its SISRE, satellite names, the five white grids (k, m) of code, Doppler,
    multipath, iono, tropo) of the systems' sources ``parts`` (GPS first): each system's SISRE and
    grids drawn in turn, so a second system's draws follow all of the first's (module docstring)."""
    srcs, names, grids = [], [], []
    for i, part in enumerate(parts):
        sig = cfg.sisre_sigma_m if i == 0 else cfg.galileo_sisre_sigma_m
        srcs.append(with_sisre(part, rng, sig, cfg.sisre_rate_sigma_mps))
        names += list(satellite_names(part))
        grids.append([rng.standard_normal((k, len(satellite_names(part)))) for _ in range(5)])
    if len(parts) == 1:
        return (srcs[0], names, *grids[0])
    return (MultiSource(srcs), names, *(np.hstack([g[j] for g in grids]) for j in range(5)))


def satellite_source(cfg: GnssConfig, scenario_path=None):
    """The error-free satellite source of a ``[gnss]`` table: the YUMA almanac of ``almanac``
    (:mod:`irsfusion.gnss.almanac`; a relative path from the scenario file's folder; times then
    GPS seconds of the week, so ``time0_s`` is the time of week at t = 0), else the nominal
    24-slot constellation; with ``constellations`` holding "galileo", GPS and the nominal Galileo
    constellation as one :class:`irsfusion.gnss.constellation.MultiSource`."""
    gps = _gps_source(cfg, scenario_path)
    return MultiSource((gps, nominal_galileo())) if cfg.galileo else gps


def _gps_source(cfg, scenario_path):
    if cfg.almanac is None:
        return nominal_gps()
    from pathlib import Path

    from ..gnss.almanac import load_yuma

    p = Path(cfg.almanac)
    if not p.is_absolute() and scenario_path is not None:
        p = Path(scenario_path).parent / p
    if not p.is_file():
        from ..config import ConfigError

        raise ConfigError(f"{scenario_path or '<scenario>'}: [gnss] almanac: no file {str(p)!r}")
    return load_yuma(p)


def _visible(cfg, t, az_deg, el_deg, el_body_deg=None):
    """Mask of the satellites the receiver tracks at time t: above the mask, outside the blockage
    sectors and above the airframe mask (``el_body_deg``: elevations above the body x-y plane),
    and the n_keep highest in a loss window (module docstring)."""
    vis = el_deg >= cfg.mask_deg
    if el_body_deg is not None and cfg.body_mask_deg is not None:
        vis &= el_body_deg >= cfg.body_mask_deg
    for a0, a1, eb in cfg.blockage:
        vis &= ~(_in_sector(az_deg, a0, a1) & (el_deg < eb))
    for s, d, n in cfg.losses:
        if s <= t < s + d:
            order = np.argsort(-np.where(vis, el_deg, -np.inf), kind="stable")
            keep = np.zeros_like(vis)
            keep[order[:int(n)]] = True
            vis &= keep
    return vis


def visible_count(obs: pd.DataFrame, t) -> np.ndarray:
    """Number of satellites observed at each of the times t (s)."""
    counts = obs.groupby("t_s").size()
    return np.array([int(counts.get(x, 0)) for x in np.asarray(t, float)])

