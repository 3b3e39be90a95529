"""Simulated barometric altimeter (pressure altitude) and its measurement model.

Atmosphere
    ICAO Standard Atmosphere (ICAO Doc 7488/3, 1993), troposphere and the isothermal layer
    above the tropopause (valid to 20 km):
        h <= 11 km:  p = p0 (1 - L h / T0)^(g0 / (R L)),         g0 / (R L) = 5.25588
        h >  11 km:  p = p11 exp(-g0 (h - 11 km) / (R T11)),   T11 = T0 - L * 11 km
    with p0 = 101325 Pa, T0 = 288.15 K, L = 0.0065 K/m, R = 287.05287 J/(kg K),
    g0 = 9.80665 m/s^2. A non-standard day is the same profile with the sea-level pressure
    p0 + qnh_offset and temperature T0 + temp_offset everywhere ("ISA + dT", same lapse rate).

Approximation: the ISA is written in geopotential height; the simulation uses the geometric
(ellipsoidal) height in its place. The two differ by about h^2 / R_earth (16 m at 10 km,
0.16 % of h); since the same relation is used to make the pressure and to invert it, that
difference does not appear in the simulated error (a real altimeter in a standard atmosphere
would read geopotential height: add it through ``scale_ppm`` of about -1.6e3 ppm at 10 km if
wanted). Gravity variation with latitude is likewise ignored.

Altimeter error model (what :func:`simulate_baro` produces)
    p      = isa_pressure(h_true, p0 + qnh_offset, T0 + temp_offset)   actual atmosphere
    h_p    = isa_altitude(p)                                             standard-atmosphere inverse
    h_baro = h_p (1 + scale) + bias + b_on + gm + white
    b_on ~ N(0, bias_sigma^2) once per run (turn-on), gm a first-order Gauss-Markov drift.
    QNH higher than standard (qnh_offset > 0) makes h_p read LOWER than true: about -8.3 m per
    hPa near sea level (dh/dp = -R T0 / (g0 p0)); in the troposphere exactly
    h_p - h = -(T(h) / L) ((1 + dp/p0)^(1/n) - 1), shrinking with the temperature T(h) aloft.
    A warmer day (temp_offset > 0) makes it read lower by h dT / (T0 + dT) (exact in the
    troposphere), an error growing with height.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pandas as pd

from ..units import G0, HPA, PPM
from .gps import POS, _check_finite_nonneg, _check_positive, _load_spec, epoch_indices, gauss_markov

# ---- ICAO Standard Atmosphere constants (ICAO Doc 7488/3, Tables A and D) -------------------
P0_PA = 101325.0  # sea-level pressure, Pa
T0_K = 288.15  # sea-level temperature, K
LAPSE_K_PER_M = 0.0065  # tropospheric temperature lapse rate, K/m
R_AIR = 287.05287  # specific gas constant of dry air, J/(kg K)
EXPONENT = G0 / (R_AIR * LAPSE_K_PER_M)  # = 5.25588
H_TROPOPAUSE_M = 11000.0
H_MAX_M = 20000.0  # top of the isothermal layer; the model is not valid above

BARO_COLUMNS = ("t_s", "alt_m")


def _layer_constants(p0, t0):
    t11 = t0 - LAPSE_K_PER_M * H_TROPOPAUSE_M
    p11 = p0 * (t11 / t0) ** EXPONENT
    return t11, p11


def isa_pressure(h_m, p0: float = P0_PA, t0: float = T0_K):
    """Static pressure (Pa) at height h_m (m, treated as geopotential) in the ISA with sea-level
    pressure p0 (Pa) and temperature t0 (K) (ICAO Doc 7488 troposphere and lower stratosphere;
    module docstring). Valid for h <= 20 km; raises ValueError above."""
    h = np.asarray(h_m, float)
    if np.any(h > H_MAX_M):
        raise ValueError(f"isa_pressure: height above {H_MAX_M:.0f} m is outside the model")
    t11, p11 = _layer_constants(p0, t0)
    tropo = p0 * np.power(np.maximum(1.0 - LAPSE_K_PER_M * h / t0, 1e-300), EXPONENT)
    strato = p11 * np.exp(-G0 * (h - H_TROPOPAUSE_M) / (R_AIR * t11))
    out = np.where(h <= H_TROPOPAUSE_M, tropo, strato)
    return out if out.ndim else float(out)


def isa_altitude(p_pa, p0: float = P0_PA, t0: float = T0_K):
    """Height (m) at which the ISA with sea-level p0 (Pa), t0 (K) has pressure p_pa (Pa): the
    inverse of :func:`isa_pressure`. With the defaults this is the pressure altitude."""
    p = np.asarray(p_pa, float)
    t11, p11 = _layer_constants(p0, t0)
    p_top = p11 * math.exp(-G0 * (H_MAX_M - H_TROPOPAUSE_M) / (R_AIR * t11))
    if np.any(~(p > 0)) or np.any(p < p_top * (1 - 1e-12)):
        raise ValueError(f"isa_altitude: pressure must be above {p_top:.1f} Pa (20 km)")
    tropo = t0 / LAPSE_K_PER_M * (1.0 - np.power(p / p0, 1.0 / EXPONENT))
    strato = H_TROPOPAUSE_M + R_AIR * t11 / G0 * np.log(p11 / p)
    out = np.where(p >= p11, tropo, strato)
    return out if out.ndim else float(out)


@dataclasses.dataclass(frozen=True)
class BaroSpec:
    """Barometric altimeter error specification (datasheet units in the field names).

    rate_hz         output rate, Hz
    sigma_m         white altitude noise, 1 sigma, m
    bias_m          fixed altitude bias, m
    bias_sigma_m    turn-on bias, 1 sigma, m (drawn once per run)
    gm_sigma_m      first-order Gauss-Markov drift, steady-state 1 sigma, m
    gm_tau_s        its correlation time, s
    scale_ppm       scale-factor error on the pressure altitude, ppm
    qnh_offset_hpa  sea-level pressure minus the ISA 1013.25 hPa (weather), hPa
    temp_offset_k   temperature deviation from the ISA (ISA + dT), K
    """

    rate_hz: float
    sigma_m: float
    bias_m: float
    bias_sigma_m: float
    gm_sigma_m: float
    gm_tau_s: float
    scale_ppm: float
    qnh_offset_hpa: float
    temp_offset_k: float
    name: str = ""
    source: str = ""

    def validate(self):
        """Raise ValueError naming the bad field."""
        _check_positive(self, ("rate_hz", "gm_tau_s"))
        _check_finite_nonneg(self, ("sigma_m", "bias_sigma_m", "gm_sigma_m"))
        for name in ("bias_m", "scale_ppm", "qnh_offset_hpa", "temp_offset_k"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name} must be finite, got {getattr(self, name)!r}")
        if not -200.0 < self.qnh_offset_hpa < 200.0:
            raise ValueError(f"qnh_offset_hpa must be within +-200 hPa, got {self.qnh_offset_hpa!r}")
        if not -100.0 < self.temp_offset_k < 100.0:
            raise ValueError(f"temp_offset_k must be within +-100 K, got {self.temp_offset_k!r}")
        from .ranges import BARO, check_ranges

        check_ranges(self, BARO, "barometric altimeter")  # physical plausibility (docs/spec-ranges.md)

    def filter_usable(self):
        """Raise ValueError for a zero white sigma (refused in spec files, not read as "perfect":
        the baro update divides by its variance; see GpsSpec.filter_usable)."""
        if not self.sigma_m > 0:
            raise ValueError(f"sigma_m must be > 0 (a zero white noise makes the filter's baro variance zero; give a "
                             f"small value such as 0.01), got {self.sigma_m!r}")

    def variance_m2(self, include_gm: bool = True) -> float:
        """Measurement variance for :func:`baro_measurement`: white, plus the GM drift variance
        if the filter does not estimate it."""
        return self.sigma_m**2 + (self.gm_sigma_m**2 if include_gm else 0.0)


def load_baro_spec(name_or_path: str, source=None, key=None) -> BaroSpec:
    """A :class:`BaroSpec` from a preset name in ``models/`` (``baro_adc``) or a TOML file path.
    File layout: top-level ``name`` and ``source`` strings, table ``[baro]`` with the fields."""
    return _load_spec(BaroSpec, "baro", name_or_path, source, key)


def pressure_altitude(h_true_m, qnh_offset_hpa: float = 0.0, temp_offset_k: float = 0.0):
    """Pressure altitude (m) an ideal altimeter reads at true height h_true_m in an ISA + dT
    atmosphere with sea-level pressure 1013.25 hPa + qnh_offset_hpa: the weather error alone."""
    p = isa_pressure(h_true_m, P0_PA + qnh_offset_hpa * HPA, T0_K + temp_offset_k)
    return isa_altitude(p)


def simulate_baro(t, alt, spec: BaroSpec, rng: np.random.Generator) -> pd.DataFrame:
    """Simulated barometric altitude on the truth time grid.

    t (N,) s uniform; alt (N,) m true height. Epochs as for GPS (:func:`epoch_indices`: every
    1/rate_hz, first at t0 + 1/rate_hz). Draws from ``rng`` (the only randomness), in order:
    turn-on bias (1), GM drift (n_epochs), white noise (n_epochs). Error model in the module
    docstring. Returns a DataFrame with columns ``t_s, alt_m, bias_true_m``.
    """
    spec.validate()
    t = np.asarray(t, float)
    alt = np.asarray(alt, float)
    if alt.shape != t.shape:
        raise ValueError("alt must have the shape of t")
    idx = epoch_indices(t, spec.rate_hz)
    return baro_readings(t[idx], alt[idx], spec, baro_errors(idx.size, spec, rng))


def baro_errors(n_ep: int, spec: BaroSpec, rng: np.random.Generator):
    """The random part of :func:`simulate_baro` over n_ep epochs, in its order: (turn-on bias m,
    GM drift (n_ep,) m, white noise (n_ep,) m); no truth needed (streamed runs draw it upfront)."""
    b_on = spec.bias_sigma_m * rng.standard_normal()
    gm = gauss_markov(rng, n_ep, spec.gm_sigma_m, spec.gm_tau_s, 1.0 / spec.rate_hz)
    white = spec.sigma_m * rng.standard_normal(n_ep)
    return b_on, gm, white


def baro_readings(t_ep, alt_ep, spec: BaroSpec, errors) -> pd.DataFrame:
    """The baro table at epochs t_ep with true heights alt_ep and ``errors`` of those epochs
    (:func:`baro_errors`): the deterministic part of :func:`simulate_baro`."""
    b_on, gm, white = errors
    alt_ep = np.asarray(alt_ep, float)
    h_p = pressure_altitude(alt_ep, spec.qnh_offset_hpa, spec.temp_offset_k)
    h_baro = h_p * (1.0 + spec.scale_ppm * PPM) + spec.bias_m + b_on + gm + white
    # bias_true_m: the slowly varying part of the error (weather, scale, bias, drift; no white
    # noise), the truth against which the filter's baro-bias estimate is judged; not in baro.csv
    return pd.DataFrame({"t_s": np.asarray(t_ep, float), "alt_m": h_baro, "bias_true_m": h_baro - white - alt_ep})


def baro_measurement(alt_ins, baro_alt, sigma_m, n, bias_index=None):
    """Baro height measurement ``(z (1,), H (1, n), R (1, 1))``.

    Model: the baro reads h_baro = h + b + noise, with b the baro error state (baro minus true
    height: bias, drift and weather together -- the state is b itself, not the error of an
    estimate of it); the INS height is h~ = h + dh with dh = -dr_D (computed - true, NED down).
        z = h~ - h_baro = -dr_D - b - noise
    so H[0, POS.start + 2] = -1 and H[0, bias_index] = -1 (no bias column when bias_index is
    None). A filter that instead feeds a bias-corrected baro (h_baro - b_hat) and carries
    db = b_hat - b (computed - true) has z = -dr_D + db, i.e. +1 in that column.
    """
    z = np.array([float(alt_ins) - float(baro_alt)])
    h = np.zeros((1, n))
    h[0, POS.start + 2] = -1.0
    if bias_index is not None:
        h[0, bias_index] = -1.0
    return z, h, np.array([[float(sigma_m) ** 2]])
