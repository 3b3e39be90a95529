"""Simulated GPS receiver (position, optional NED velocity) and its loosely coupled measurement
models.

Simulation
    The receiver reports the position of its antenna, offset from the IMU by the body-frame
    lever arm ``lever_arm_b`` (FRD, m):
        r_ant^n = r_imu^n + C_nb l^b,   v_ant^n = v_imu^n + C_nb (w_eb^b x l^b)
    (Groves (2013) Sec. 14.3.1, the lever-arm terms of the loosely coupled measurement model;
    w_eb = w_nb + C_bn w_en is the body rate relative to the earth). The NED offset is turned
    into latitude/longitude/height increments with the radii of curvature (Groves Eq. 2.119,
    curvilinear <-> local Cartesian, linearised). Errors, all in NED metres before the same
    conversion: white noise, a first-order Gauss-Markov (GM) process discretised exactly, and the
    scenario events of :class:`GpsEvents` (outages, steps, single-epoch outliers).

Measurement models (error state "computed - true", the package convention)
    Error-state layout from :mod:`irsfusion.state` (the navigation blocks lead every layout):
    ``POS`` dr NED (m), ``VEL`` dv NED (m/s), ``ATT`` phi (rad, NED) with
    mat_nb_computed = (I - [phi x]) mat_nb_true.
    Each model returns ``(z, H, R)`` with z = INS-predicted antenna quantity - GPS quantity, so
    that z = H dx + v, v ~ N(0, R).

Angles: latitude and longitude arguments are radians (SI inside the package); only the output
DataFrame columns carry degrees (``lat_deg``, ``lon_deg``).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pandas as pd
from numba import njit

from .. import attitude, earth
from ._signal import lfilter as _lfilter
from ..timebase import in_outages
from ..config import ConfigError, from_mapping, load_toml, resolve_named_file, where
from ..state import make_layout

# ---- error-state layout contract (index slices into the error state dx) -------------------
_NAV = make_layout(False)
POS, VEL, ATT = _NAV.POS, _NAV.VEL, _NAV.ATT  # the same in every layout (state.layout_from_blocks)
POS_0, VEL_0, ATT_0 = POS.start, VEL.start, ATT.start  # (compiled kernels take ints)

# ---- output columns (names carry units) -----------------------------------------------------
GPS_POS_COLUMNS = ("t_s", "lat_deg", "lon_deg", "alt_m")
GPS_VEL_COLUMNS = ("vn_mps", "ve_mps", "vd_mps")


# ============================================================================================
# Specification and events
# ============================================================================================


def _check_positive(obj, names):
    for name in names:
        v = getattr(obj, name)
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be > 0, got {v!r}")


def _check_finite_nonneg(obj, names):
    for name in names:
        v = getattr(obj, name)
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
            raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")


@dataclasses.dataclass(frozen=True)
class GpsSpec:
    """GPS receiver error specification (datasheet units in the field names).

    rate_hz         output rate, Hz
    sigma_h_m       white horizontal position noise, 1 sigma per axis (north and east), m
    sigma_v_m       white vertical position noise, 1 sigma, m
    gm_sigma_h_m    first-order Gauss-Markov horizontal error, steady-state 1 sigma per axis, m
    gm_sigma_v_m    first-order Gauss-Markov vertical error, steady-state 1 sigma, m
    gm_tau_s        Gauss-Markov correlation time, s (shared by the three axes)
    velocity        also output NED velocity
    sigma_vel_mps   white velocity noise, 1 sigma per axis, m/s
    """

    rate_hz: float
    sigma_h_m: float
    sigma_v_m: float
    gm_sigma_h_m: float
    gm_sigma_v_m: float
    gm_tau_s: float
    velocity: bool
    sigma_vel_mps: float
    name: str = ""
    source: str = ""

    def validate(self):
        """Raise ValueError naming the bad field."""
        _check_positive(self, ("rate_hz",))
        _check_finite_nonneg(self, ("sigma_h_m", "sigma_v_m", "gm_sigma_h_m", "gm_sigma_v_m", "sigma_vel_mps"))
        if max(self.gm_sigma_h_m, self.gm_sigma_v_m) > 0:  # a correlation time only matters for a GM process
            _check_positive(self, ("gm_tau_s",))
        else:
            _check_finite_nonneg(self, ("gm_tau_s",))
        if not isinstance(self.velocity, bool):
            raise ValueError(f"velocity must be true/false, got {self.velocity!r}")
        from .ranges import GPS, check_ranges

        check_ranges(self, GPS, "GNSS receiver")  # physical plausibility (docs/spec-ranges.md); 1e200 overflowed

    def filter_usable(self):
        """Raise ValueError for a zero white sigma. A spec *file* is refused with it (every file can
        be the filter's belief), not read as "perfect": the filter's R would be singular
        (LinAlgError) once P has converged; a very good receiver is a small sigma (gps_rtk: 0.01 m).
        A GpsSpec built in code with zero sigmas still simulates a noise-free receiver."""
        for name in ("sigma_h_m", "sigma_v_m") + (("sigma_vel_mps",) if self.velocity else ()):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0 (a zero white noise makes the filter's measurement covariance "
                                 f"singular; give a small value such as 0.01), got {getattr(self, name)!r}")

    def position_sigma_m(self, include_gm: bool = True) -> tuple[float, float]:
        """(sigma_ne_m, sigma_d_m) for :func:`gps_position_measurement`. With ``include_gm`` the
        GM variance is added to the white variance (a filter that does not estimate the GM
        states should absorb them in R)."""
        var_h = self.sigma_h_m**2 + (self.gm_sigma_h_m**2 if include_gm else 0.0)
        var_v = self.sigma_v_m**2 + (self.gm_sigma_v_m**2 if include_gm else 0.0)
        return math.sqrt(var_h), math.sqrt(var_v)

    def position_r_diag(self, include_gm: bool = True) -> np.ndarray:
        """Diagonal of the position R, (sigma_N^2, sigma_E^2, sigma_D^2), m^2."""
        s_ne, s_d = self.position_sigma_m(include_gm)
        return np.array([s_ne**2, s_ne**2, s_d**2])

    def velocity_r_diag(self) -> np.ndarray:
        """Diagonal of the velocity R, m^2/s^2."""
        return np.full(3, self.sigma_vel_mps**2)


@dataclasses.dataclass(frozen=True)
class GpsEvents:
    """Scenario-level GPS faults (times on the simulation clock, s; offsets NED, m).

    outages   (start_s, duration_s): epochs with start_s <= t < start_s + duration_s are removed
    jumps     (t_s, dN_m, dE_m, dD_m): a step added to every epoch with t >= t_s (steps add up)
    outliers  (t_s, dN_m, dE_m, dD_m): added to the single epoch nearest t_s on the full epoch
              grid (before outages are removed: an outlier inside an outage is never delivered)
    Jumps and outliers act on the reported position only, not on velocity.
    """

    outages: tuple[tuple[float, float], ...] = ()
    jumps: tuple[tuple[float, float, float, float], ...] = ()
    outliers: tuple[tuple[float, float, float, float], ...] = ()

    def validate(self):
        for name, width in (("outages", 2), ("jumps", 4), ("outliers", 4)):
            for i, row in enumerate(getattr(self, name)):
                if len(row) != width or not all(math.isfinite(float(v)) for v in row):
                    raise ValueError(f"{name}[{i}] must be {width} finite numbers, got {row!r}")
        for i, (start, dur) in enumerate(self.outages):
            if not dur > 0:
                raise ValueError(f"outages[{i}]: duration_s must be > 0, got {dur!r}")


def _load_spec(cls, table, name_or_path, source, key):
    """Shared loader: top-level ``name`` and ``source`` strings and one table of fields."""
    path = resolve_named_file(name_or_path, "models", source, key)
    data = load_toml(path)
    allowed = {"name", "source", table}
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise ConfigError(f"{where(path, None, unknown[0])}: unknown key (known keys: {', '.join(sorted(allowed))})")
    if table not in data:
        raise ConfigError(f"{where(path, table)}: required table is missing")
    body = data[table]
    if not isinstance(body, dict):
        raise ConfigError(f"{where(path, table)}: expected a table")
    for k in ("name", "source"):
        if k in body:
            raise ConfigError(f"{where(path, table, k)}: belongs at the top level of the file")
        if k in data and not isinstance(data[k], str):
            raise ConfigError(f"{where(path, None, k)}: expected a string, got {data[k]!r}")
    merged = dict(body, name=data.get("name", Path(path).stem), source=data.get("source", ""))
    spec = from_mapping(cls, merged, path, table)
    try:
        spec.filter_usable()
    except ValueError as exc:
        raise ConfigError(f"{where(path, table)}: {exc}") from None
    return spec


def load_gps_spec(name_or_path: str, source=None, key=None) -> GpsSpec:
    """A :class:`GpsSpec` from a preset name in ``models/`` (``gps_sps``) or a TOML file path.
    File layout: top-level ``name`` and ``source`` strings, table ``[gps]`` with the fields.
    ``source``/``key`` name the file and key that referred to it (for error messages)."""
    return _load_spec(GpsSpec, "gps", name_or_path, source, key)


# ============================================================================================
# Shared simulation helpers (also used by the barometer)
# ============================================================================================


def epoch_indices(t_truth: np.ndarray, rate_hz: float) -> np.ndarray:
    """Indices of the truth samples that are sensor epochs, the first at t0 + 1/rate_hz.

    When the sensor interval is a whole number k of truth steps, every k-th sample. Otherwise
    (e.g. the thesis's dt = 0.067 s with a 1-Hz receiver) epoch j is the truth sample nearest to
    t0 + j / rate_hz: the fix carries that sample's time stamp, so the nominal rate is kept to
    within half an IMU step and every fix is exactly on the IMU grid. The truth grid must be
    uniform."""
    t = np.asarray(t_truth, float)
    if t.ndim != 1 or t.size < 2:
        raise ValueError("t_truth must be a 1-D array of at least two times")
    steps = np.diff(t)
    dt = (t[-1] - t[0]) / (t.size - 1)
    if not dt > 0 or np.max(np.abs(steps - dt)) > 1e-6 * dt:
        raise ValueError("t_truth must be uniformly spaced and increasing")
    if not rate_hz > 0 or rate_hz * dt > 1.0 + 1e-9:
        raise ValueError(f"sensor rate {rate_hz} Hz must be positive and not above the truth rate {1 / dt:.6g} Hz")
    return grid_epoch_indices(t.size, dt, rate_hz, t[-1] - t[0])


def grid_epoch_indices(size: int, dt: float, rate_hz: float, span_s: float | None = None) -> np.ndarray:
    """:func:`epoch_indices` of a uniform grid of ``size`` samples ``dt`` apart spanning
    ``span_s`` (default (size - 1) dt), without the time array (streamed runs)."""
    span_s = (size - 1) * dt if span_s is None else span_s
    k = int(round(1.0 / (rate_hz * dt)))
    if abs(k * dt * rate_hz - 1.0) <= 1e-6:
        return np.arange(k, size, k)
    n_ep = int(np.floor(span_s * rate_hz + 1e-9))
    idx = np.rint(np.arange(1, n_ep + 1) / (rate_hz * dt)).astype(np.int64)
    return idx[idx < size]


def gauss_markov(rng: np.random.Generator, n: int, sigma, tau_s: float, dt_s: float) -> np.ndarray:
    """n samples of independent first-order Gauss-Markov processes, one per entry of ``sigma``
    (shape (n,) for a scalar sigma, (n, m) for m sigmas), started in steady state.

    Exact discretisation of dx/dt = -x/tau + w (Brown & Hwang, *Introduction to Random Signals
    and Applied Kalman Filtering*, 4th ed. (2012), first-order Gauss-Markov process, Ch. 2-3):
    x_{k+1} = e^{-dt/tau} x_k + w_k,
    var(w) = sigma^2 (1 - e^{-2 dt/tau}); x_0 ~ N(0, sigma^2). The recursion runs in
    scipy.signal.lfilter."""
    sig = np.asarray(sigma, float)
    a = math.exp(-dt_s / tau_s)
    w = rng.standard_normal((n,) + sig.shape)
    scale = np.full(n, math.sqrt(1.0 - a * a))
    if n:
        scale[0] = 1.0
    w = w * scale.reshape((n,) + (1,) * sig.ndim)
    return _lfilter([1.0], [1.0, -a], w, axis=0) * sig


def ned_to_lla_offset(lat, alt, d_ned):
    """(dlat, dlon, dalt) in rad, rad, m of a small NED offset (m) at (lat, alt): the inverse of
    Groves Eq. 2.119 linearised, T_r(n)^p = diag(1/(M+h), 1/((N+h) cos lat), -1)."""
    m, n = earth.radii(lat)
    d = np.asarray(d_ned, float)
    return d[..., 0] / (m + alt), d[..., 1] / ((n + alt) * np.cos(lat)), -d[..., 2]


def _wrap_lon_deg(lon):
    """Longitudes (deg) outside [-180, 180] wrapped into it; the others unchanged bit for bit (a
    fix offset across the antimeridian, near a pole where the east offset is degrees of longitude)."""
    lon = np.asarray(lon, float)
    return np.where(np.abs(lon) > 180.0, (lon + 180.0) % 360.0 - 180.0, lon)


def _quat_conj_mult(p, q):
    """conj(p) * q for arrays of unit quaternions (Hamilton, scalar first; Titterton & Weston
    Eq. 3.56 with p conjugated)."""
    w1, x1, y1, z1 = p[:, 0], -p[:, 1], -p[:, 2], -p[:, 3]
    w2, x2, y2, z2 = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        -1,
    )


def _omega_nb_b_finite_difference(t, quat_nb, idx):
    """w_nb^b at samples idx by central differences of the truth quaternion: with
    q(t+d) = q(t) * q(w d) (C_nb' = C_nb [w x], Titterton & Weston Sec. 3.6), the rotation
    vector of conj(q_{k-1}) q_{k+1} divided by t_{k+1} - t_{k-1} is w_nb^b(t_k) to O(dt^2)
    (one-sided at the ends of the record)."""
    lo = np.maximum(idx - 1, 0)
    hi = np.minimum(idx + 1, len(t) - 1)
    dq = _quat_conj_mult(quat_nb[lo], quat_nb[hi])
    dq = np.where(dq[:, :1] < 0, -dq, dq)  # shortest rotation
    vn = np.linalg.norm(dq[:, 1:], axis=1)
    ang = 2.0 * np.arctan2(vn, dq[:, 0])
    # rotation vector = ang * axis; ang / |v| -> 2 / w as |v| -> 0
    fac = np.where(vn > 1e-12, ang / np.where(vn > 1e-12, vn, 1.0), 2.0 / dq[:, 0])
    return dq[:, 1:] * (fac / (t[hi] - t[lo]))[:, None]


# ============================================================================================
# Simulation
# ============================================================================================


def simulate_gps(
    t_truth,
    lat,
    lon,
    alt,
    vn,
    ve,
    vd,
    quat_nb,
    lever_arm_b,
    spec: GpsSpec,
    events: GpsEvents | None,
    rng: np.random.Generator,
    *,
    omega_nb_b=None,
) -> pd.DataFrame:
    """Simulated GPS fixes of the antenna on the truth time grid.

    t_truth (N,) s, uniform; lat, lon (N,) rad; alt (N,) m; vn, ve, vd (N,) m/s; quat_nb (N, 4)
    scalar first; lever_arm_b (3,) m, IMU to antenna in FRD body axes. ``omega_nb_b`` (N, 3)
    rad/s is the truth body rate relative to the navigation frame for the lever-arm velocity; if
    omitted it is estimated by central differences of ``quat_nb`` (error O(dt^2), about
    1e-6 m/s for a few-metre lever arm at 100 Hz). Either way the transport rate is added, so
    the lever-arm velocity uses w_eb = w_nb + C_bn w_en.

    Epochs: every 1/rate_hz on the truth grid, first at t0 + 1/rate_hz (:func:`epoch_indices`),
    minus outage windows. Noise draws, in this order from ``rng`` (the only randomness):
    white position (n_epochs, 3), GM position (n_epochs, 3), white velocity (n_epochs, 3) if
    spec.velocity -- all on the full epoch grid, so an outage does not change the other epochs.

    Returns a DataFrame with columns ``t_s, lat_deg, lon_deg, alt_m`` (+ ``vn_mps, ve_mps,
    vd_mps`` if spec.velocity).
    """
    spec.validate()
    events = events if events is not None else GpsEvents()
    events.validate()
    t = np.asarray(t_truth, float)
    idx = epoch_indices(t, spec.rate_hz)
    return gps_fixes(t, lat, lon, alt, vn, ve, vd, quat_nb, lever_arm_b, spec, events, idx,
                     gps_errors(t[idx], spec, events, rng), omega_nb_b=omega_nb_b)


def gps_errors(t_ep, spec: GpsSpec, events: GpsEvents, rng: np.random.Generator):
    """The random part of :func:`simulate_gps` on the full epoch grid ``t_ep``: (position error
    (n_epochs, 3) NED m -- white + Gauss-Markov + jumps + outliers --, velocity noise (n_epochs,
    3) m/s or None), drawn in simulate_gps's order. It needs no truth, so a streamed run draws it
    for the whole flight at the start (a few MB) and applies it chunk by chunk (:func:`gps_fixes`)."""
    n_ep = len(t_ep)
    # position error, NED metres: white + GM (exact discretisation at the epoch interval)
    dt_ep = 1.0 / spec.rate_hz
    sig_w = np.array([spec.sigma_h_m, spec.sigma_h_m, spec.sigma_v_m])
    sig_gm = np.array([spec.gm_sigma_h_m, spec.gm_sigma_h_m, spec.gm_sigma_v_m])
    err = rng.standard_normal((n_ep, 3)) * sig_w
    if spec.gm_tau_s > 0:  # gm_tau_s = 0 only with zero GM sigmas (validate): no GM part
        err += gauss_markov(rng, n_ep, sig_gm, spec.gm_tau_s, dt_ep)
    for tj, dn, de, dd in events.jumps:
        err[t_ep >= tj] += (dn, de, dd)
    for to, dn, de, dd in events.outliers:
        if n_ep == 0:
            break
        k = int(np.argmin(np.abs(t_ep - to)))
        if abs(t_ep[k] - to) > 0.5 * dt_ep + 1e-9:
            raise ValueError(f"outlier at t={to} s is outside the GPS epochs [{t_ep[0]}, {t_ep[-1]}] s")
        err[k] += (dn, de, dd)
    vel = rng.standard_normal((n_ep, 3)) * spec.sigma_vel_mps if spec.velocity else None
    return err, vel


def gps_fixes(t_truth, lat, lon, alt, vn, ve, vd, quat_nb, lever_arm_b, spec: GpsSpec, events: GpsEvents, idx, errors,
              *, omega_nb_b=None) -> pd.DataFrame:
    """The fixes at truth samples ``idx`` with ``errors`` (:func:`gps_errors` of those epochs):
    the deterministic part of :func:`simulate_gps` (lever arm, error applied, lever-arm
    velocity, outages removed). The truth arrays may be a piece of a flight holding its epochs
    and, for the velocity's central difference, one sample on each side (:func:`simulate_gps`)."""
    t = np.asarray(t_truth, float)
    lat, lon, alt = (np.asarray(a, float) for a in (lat, lon, alt))
    q = np.ascontiguousarray(quat_nb, dtype=float)
    lever = np.asarray(lever_arm_b, float).reshape(3)
    if q.shape != (t.size, 4) or not (lat.shape == lon.shape == alt.shape == t.shape):
        raise ValueError("lat, lon, alt must be (N,) and quat_nb (N, 4) with N = len(t_truth)")
    err, vel_noise = errors
    t_ep, lat_e, lon_e, alt_e = t[idx], lat[idx], lon[idx], alt[idx]
    mat_nb = attitude.quat_to_mat_batch(np.ascontiguousarray(q[idx]))

    # antenna = IMU + C_nb l (Groves Sec. 14.3.1 lever arm), NED metres -> curvilinear (Eq. 2.119)
    lever_n = mat_nb @ lever
    dlat, dlon, dalt = ned_to_lla_offset(lat_e, alt_e, lever_n)
    lat_a, lon_a, alt_a = lat_e + dlat, lon_e + dlon, alt_e + dalt
    dlat, dlon, dalt = ned_to_lla_offset(lat_a, alt_a, err)

    cols = {
        "t_s": t_ep,
        "lat_deg": np.degrees(lat_a + dlat),
        "lon_deg": _wrap_lon_deg(np.degrees(lon_a + dlon)),
        "alt_m": alt_a + dalt,
    }
    if spec.velocity:
        v = np.stack([np.asarray(c, float)[idx] for c in (vn, ve, vd)], -1)
        if omega_nb_b is None:
            w_nb = _omega_nb_b_finite_difference(t, q, idx)
        else:
            w_nb = np.asarray(omega_nb_b, float)[idx]
        w_en_n = np.stack(earth.omega_en_n(lat_e, alt_e, v[:, 0], v[:, 1]), -1)
        w_eb = w_nb + np.einsum("kji,kj->ki", mat_nb, w_en_n)  # w_eb^b = w_nb^b + C_bn w_en^n
        # v_ant = v + C_nb (w_eb^b x l^b)  (Groves Sec. 14.3.1 lever-arm velocity)
        v_ant = v + np.einsum("kij,kj->ki", mat_nb, np.cross(w_eb, lever))
        v_ant += vel_noise
        cols.update(vn_mps=v_ant[:, 0], ve_mps=v_ant[:, 1], vd_mps=v_ant[:, 2])

    keep = ~in_outages(t_ep, events.outages)
    return pd.DataFrame({k: c[keep] for k, c in cols.items()})


# ============================================================================================
# Measurement models
# ============================================================================================


def _skew(v):
    return attitude.skew(np.asarray(v, float))


def gps_position_measurement(
    lat, lon, alt, quat_nb, gps_lat, gps_lon, gps_alt, lever_arm_b, sigma_ne_m, sigma_d_m, n
):
    """Loosely coupled GPS position measurement ``(z (3,), H (3, n), R (3, 3))``.

    INS position lat, lon (rad), alt (m) and attitude quat_nb (4,); GPS fix gps_lat, gps_lon
    (rad), gps_alt (m); lever_arm_b (3,) m; sigma_ne_m, sigma_d_m 1-sigma noise; n error-state
    size.

    z = (INS-predicted antenna position) - (GPS position), NED metres, with the radii at the INS
    latitude (Groves Eq. 2.119 linearised):
        z = [(lat - lat_gps)(M+h), (lon - lon_gps)(N+h) cos lat, -(alt - alt_gps)] + C~ l.
    Linearisation (Groves Sec. 14.3.1, measurement matrix of Eq. 14.115 with its lever-arm
    term; signs re-derived for this package's computed - true convention): the INS position is
    r + dr and C~ = (I - [phi x]) C, the GPS reports r + C l + noise, so
        z = dr + C~ l - C l = dr - [phi x] C l = dr + [(C l) x] phi
    i.e. H[:, POS] = I, H[:, ATT] = +[(C l) x] (evaluated with the INS attitude; the
    difference is second order).
    """
    q = _quat(quat_nb)
    lx, ly, lz = _vec3(lever_arm_b)
    return _position_kernel(float(lat), float(lon), float(alt), q[0], q[1], q[2], q[3], float(gps_lat), float(gps_lon),
                            float(gps_alt), lx, ly, lz, float(sigma_ne_m), float(sigma_d_m), int(n))


def _quat(q):
    q = np.asarray(q, float)
    return float(q[0]), float(q[1]), float(q[2]), float(q[3])


def _vec3(v):
    v = np.asarray(v, float)
    if v.shape != (3,):
        raise ValueError(f"expected a 3-vector, got shape {v.shape}")
    return float(v[0]), float(v[1]), float(v[2])


@njit(cache=True)
def _rotate_and_skew_into(h, col, c, x, y, z):
    """(C v) for v = (x, y, z), and h[:, col:col+3] = [(C v) x]; returns C v."""
    a = c[0, 0] * x + c[0, 1] * y + c[0, 2] * z
    b = c[1, 0] * x + c[1, 1] * y + c[1, 2] * z
    d = c[2, 0] * x + c[2, 1] * y + c[2, 2] * z
    h[0, col + 1], h[0, col + 2] = -d, b
    h[1, col], h[1, col + 2] = d, -a
    h[2, col], h[2, col + 1] = -b, a
    return a, b, d


@njit(cache=True)
def _position_kernel(lat, lon, alt, q0, q1, q2, q3, glat, glon, galt, lx, ly, lz, s_ne, s_d, n):
    """Body of :func:`gps_position_measurement` (compiled: it runs at every GPS epoch)."""
    m, nr = earth.radii(lat)
    h = np.zeros((3, n))
    for i in range(3):
        h[i, POS_0 + i] = 1.0
    a, b, d = _rotate_and_skew_into(h, np.int64(ATT_0), attitude.quat_to_mat((q0, q1, q2, q3)), lx, ly, lz)
    z = np.empty(3)
    z[0] = (lat - glat) * (m + alt) + a
    z[1] = (lon - glon) * (nr + alt) * math.cos(lat) + b
    z[2] = -(alt - galt) + d
    r = np.zeros((3, 3))
    r[0, 0], r[1, 1], r[2, 2] = s_ne * s_ne, s_ne * s_ne, s_d * s_d
    return z, h, r


def gps_velocity_measurement(
    vn, ve, vd, quat_nb, gps_vn, gps_ve, gps_vd, lever_arm_b, omega_eb_b, sigma_mps, n,
    *, rate_error_index=None,
):
    """Loosely coupled GPS velocity measurement ``(z (3,), H (3, n), R (3, 3))``.

    INS velocity vn, ve, vd (m/s) and attitude quat_nb; GPS velocity gps_vn, gps_ve, gps_vd
    (m/s); lever_arm_b (3,) m; omega_eb_b (3,) rad/s the body rate relative to the earth used by
    the INS (w_ib^b - C_bn w_ie^n from the gyro); sigma_mps a scalar or (3,) 1-sigma noise.

    z = v + C~ (w_eb x l) - v_gps. With C~ = (I - [phi x]) C and a rate error dw (computed -
    true) the linearisation is (Groves Sec. 14.3.1, Eq. 14.115 lever-arm rows)
        z = dv + [(C (w x l)) x] phi - C [l x] dw
    H[:, VEL] = I, H[:, ATT] = [(C (w x l)) x]. The dw term is only included when
    ``rate_error_index`` gives the first index of a 3-state body-rate error (e.g. residual gyro
    bias, computed - true); otherwise it is omitted, as is the effect of the position error on
    w_en (both are below 1e-4 m/s for metre-level lever arms).
    """
    q = _quat(quat_nb)
    lx, ly, lz = _vec3(lever_arm_b)
    wx, wy, wz = _vec3(omega_eb_b)
    sig = np.asarray(sigma_mps, float)
    s0, s1, s2 = (float(sig),) * 3 if sig.ndim == 0 else _vec3(sig)
    z, h, r = _velocity_kernel((float(vn), float(ve), float(vd)), (q[0], q[1], q[2], q[3]),
                               (float(gps_vn), float(gps_ve), float(gps_vd)), (lx, ly, lz), (wx, wy, wz), (s0, s1, s2),
                               int(n))
    if rate_error_index is not None:
        mat = attitude.quat_to_mat(q)
        h[:, rate_error_index : rate_error_index + 3] = -mat @ _skew((lx, ly, lz))
    return z, h, r


@njit(cache=True)
def _velocity_kernel(v_ins, q, v_gps, lever, w_eb, sigma, n):
    """Body of :func:`gps_velocity_measurement` without the rate-error columns (compiled); the
    3-vectors (and the quaternion) as tuples of floats."""
    vn, ve, vd = v_ins
    q0, q1, q2, q3 = q
    gvn, gve, gvd = v_gps
    lx, ly, lz = lever
    wx, wy, wz = w_eb
    s0, s1, s2 = sigma
    h = np.zeros((3, n))
    for i in range(3):
        h[i, VEL_0 + i] = 1.0
    # C (w_eb x l) and H[:, ATT] = [(C (w_eb x l)) x]
    cx, cy, cz = wy * lz - wz * ly, wz * lx - wx * lz, wx * ly - wy * lx
    a, b, d = _rotate_and_skew_into(h, np.int64(ATT_0), attitude.quat_to_mat((q0, q1, q2, q3)), cx, cy, cz)
    z = np.empty(3)
    z[0], z[1], z[2] = vn - gvn + a, ve - gve + b, vd - gvd + d
    r = np.zeros((3, 3))
    r[0, 0], r[1, 1], r[2, 2] = s0 * s0, s1 * s1, s2 * s2
    return z, h, r
