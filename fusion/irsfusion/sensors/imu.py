"""IMU error model: datasheet spec (TOML, frozen), per-run error draw, vectorized corruption.

The model (per sensor triad; gyro shown, the accelerometer is identical with f for omega)
---------------------------------------------------------------------------------------
For IMU row k (increments over (t_{k-1}, t_k], length dt_k) the ideal increment is converted to
the average rate over the interval, ``w = dtheta / dt``, and the sensor output is

    w_s  = w + M w + (s + ds_k) * w + a * |w| + k2 * w**2 + (b_fix + b_on + b_gm,k + b_rw,k)
    w_dz = 0 where |w_s| < dead zone, else w_s                      (per axis)
    dtheta_out = Q( w_dz dt_k + n_k ),  n_k ~ N(0, (ARW^2) dt_k)    (angle white noise)

with ``*`` element-wise per axis and, in order of application (thesis Sec. II.7):

1. misalignment / non-orthogonality ``M`` (II.7.1.7-8): 3x3, zero diagonal, six independent
   small angles; ``M[i, j]`` is the sensitivity of sensor axis i to body-axis j input. With the
   scale factor this is Groves (2013) Eq. 4.16-4.18, ``measured = (I + S + M) true`` with
   ``S = diag(s)``; non-orthogonality and mounting misalignment both appear as off-diagonal
   terms, so one 1-sigma describes both.
2. scale factor ``s`` (thesis Eq. II.23, ``K = 1 + s``): fixed per-axis part + run-to-run draw;
   asymmetry ``a`` (II.7.1.4): scale ``1 + s + a`` for positive, ``1 + s - a`` for negative
   input, i.e. the term ``a |w|``; instability ``ds_k`` (II.7.2.3): first-order Gauss-Markov.
3. non-linearity ``k2`` (thesis Eq. II.24, the quadratic term ``K_2 w^2``).
4. bias (thesis Eq. II.22, II.25): fixed per-axis + turn-on (run-to-run, II.7.2.1) + in-run
   drift as first-order Gauss-Markov + random walk (IEEE Std 952-1997 rate random walk).
5. dead zone (II.7.1.5): output zero while the sensed rate at this stage is below the threshold.
6. white noise (thesis Eq. II.26-II.27): angle / velocity random walk, added to the increment.
7. quantization (II.7.1.6) last, with the residual carried over (pulse-output style):
   ``out_k = (round(S_k/q) - round(S_{k-1}/q)) q`` with S the cumulative increment, so the
   quantization error never accumulates (``|sum out - S| <= q/2``).

Steps 1-4 are all computed from the *true* rate and added (first-order model: products of two
error terms, e.g. ``s * M``, are neglected), so their mutual order does not matter. The terms
with a time series (Gauss-Markov, random walk) are held constant over each IMU interval (zero
order hold), so the value reported per row is both the value applied and its interval average.

Randomness: every coefficient named ``*_sigma_*`` or without ``_fixed_`` is the 1-sigma of a
zero-mean Gaussian, drawn independently per axis (and per run); ``*_fixed_*`` are deterministic
3-vectors; dead zone, quantization, correlation times and noise densities are deterministic.
Only the :class:`numpy.random.Generator` passed in is used; terms that are zero draw nothing.

Sources: thesis Sec. II.7 (Eq. II.22-II.27); Groves, *Principles of GNSS, Inertial and
Multisensor Integrated Navigation Systems*, 2nd ed. (2013), Sec. 4.4; Titterton & Weston,
*Strapdown Inertial Navigation Technology*, 2nd ed. (2004), Ch. 8; IEEE Std 952-1997 (gyros) and
IEEE Std 1293-1998 (accelerometers), Annex C, Allan variance; Brown & Hwang, *Introduction to
Random Signals and Applied Kalman Filtering*, 4th ed. (2012), Ch. 2 (Gauss-Markov process).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
from numba import njit

from .. import units
from ..jitcache import kernel_array
from ._signal import lfilter as _lfilter
from .ranges import IMU as IMU_RANGES, check_ranges
from ..config import ConfigError, from_mapping, load_toml, resolve_named_file, where

GYRO_NONLIN = units.PPM / units.DEG  # 1/(rad/s) per ppm/(deg/s) (quadratic coefficient K2)
ACCEL_NONLIN = units.UG / units.G0**2  # 1/(m/s^2) per ug/g^2 (quadratic coefficient K2)

Vec3 = tuple[float, float, float]


@dataclasses.dataclass(frozen=True)
class ImuSpec:
    """IMU error specification in datasheet units (the unit is in each key); all zero = ideal.

    Scalars are 1-sigma values applied to each of the three axes independently, unless the key
    says otherwise. ``*_fixed_*`` are deterministic per-axis values (x, y, z) in body axes.
    """

    name: str = ""
    source: str = ""  # citation for the values

    # -- gyroscopes ---------------------------------------------------------------------------
    gyro_bias_fixed_dph: Vec3 = (0.0, 0.0, 0.0)  # deterministic bias, deg/h (Eq. II.22)
    gyro_bias_sigma_dph: float = 0.0  # turn-on (run-to-run) bias 1-sigma, deg/h (II.7.2.1)
    gyro_bias_gm_sigma_dph: float = 0.0  # in-run bias drift, Gauss-Markov steady 1-sigma, deg/h
    gyro_bias_gm_tau_s: float = 0.0  # its correlation time, s
    gyro_bias_rw_dph_rt_h: float = 0.0  # bias random walk (IEEE 952 rate random walk K), deg/h/sqrt(h)
    gyro_scale_fixed_ppm: Vec3 = (0.0, 0.0, 0.0)  # deterministic scale-factor error, ppm
    gyro_scale_ppm: float = 0.0  # run-to-run scale-factor error 1-sigma, ppm (Eq. II.23)
    gyro_scale_asym_ppm: float = 0.0  # scale asymmetry 1-sigma: scale 1+s+a (w>0), 1+s-a (w<0), ppm
    gyro_scale_instab_ppm: float = 0.0  # in-run scale instability, Gauss-Markov 1-sigma, ppm
    gyro_scale_instab_tau_s: float = 0.0  # its correlation time, s
    gyro_nonlin_ppm_per_dps: float = 0.0  # quadratic K2 1-sigma: error = K2 w^2, ppm of w per deg/s
    gyro_misalign_urad: float = 0.0  # misalignment + non-orthogonality, 1-sigma per off-diagonal, urad
    gyro_dead_zone_dps: float = 0.0  # sensed |rate| below this -> zero output, deg/s (per axis)
    gyro_quant_rad: float = 0.0  # LSB of the delta-theta output, rad
    gyro_arw_deg_rt_h: float = 0.0  # angle random walk (white rate noise), deg/sqrt(h)

    # -- accelerometers -----------------------------------------------------------------------
    accel_bias_fixed_ug: Vec3 = (0.0, 0.0, 0.0)  # deterministic bias, ug
    accel_bias_sigma_ug: float = 0.0  # turn-on (run-to-run) bias 1-sigma, ug
    accel_bias_gm_sigma_ug: float = 0.0  # in-run bias drift, Gauss-Markov steady 1-sigma, ug
    accel_bias_gm_tau_s: float = 0.0  # its correlation time, s
    accel_bias_rw_ug_rt_h: float = 0.0  # bias random walk, ug/sqrt(h)
    accel_scale_fixed_ppm: Vec3 = (0.0, 0.0, 0.0)  # deterministic scale-factor error, ppm
    accel_scale_ppm: float = 0.0  # run-to-run scale-factor error 1-sigma, ppm
    accel_scale_asym_ppm: float = 0.0  # scale asymmetry 1-sigma, ppm
    accel_scale_instab_ppm: float = 0.0  # in-run scale instability, Gauss-Markov 1-sigma, ppm
    accel_scale_instab_tau_s: float = 0.0  # its correlation time, s
    accel_nonlin_ug_per_g2: float = 0.0  # quadratic K2 1-sigma: error = K2 f^2, ug per g^2
    accel_misalign_urad: float = 0.0  # misalignment + non-orthogonality, 1-sigma per off-diagonal, urad
    accel_dead_zone_ug: float = 0.0  # sensed |specific force| below this -> zero output, ug
    accel_quant_mps: float = 0.0  # LSB of the delta-v output, m/s
    accel_vrw_mps_rt_h: float = 0.0  # velocity random walk (white specific-force noise), m/s/sqrt(h)

    def __post_init__(self):
        # keep the 3-vectors immutable and hashable even when built from lists in Python
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if "_fixed_" in f.name and isinstance(v, (list, np.ndarray)):
                object.__setattr__(self, f.name, tuple(float(x) for x in v))

    def validate(self):
        """Raise ValueError naming the key for a negative sigma/time/threshold, a non-finite
        value, a wrong vector length, a value outside its physical range (sensors/ranges.py), or a
        Gauss-Markov sigma without a correlation time."""
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name in ("name", "source"):
                if not isinstance(v, str):
                    raise ValueError(f"{f.name}: expected a string, got {v!r}")
                continue
            if "_fixed_" in f.name:
                if not isinstance(v, tuple) or len(v) != 3 or not all(math.isfinite(x) for x in v):
                    raise ValueError(f"{f.name}: expected 3 finite numbers, got {v!r}")
                continue
            if not math.isfinite(v):
                raise ValueError(f"{f.name}: must be finite, got {v!r}")
            if v < 0:
                raise ValueError(f"{f.name}: must be >= 0, got {v!r}")
        # physical plausibility of every key (sensors/ranges.py, docs/spec-ranges.md with the sources)
        check_ranges(self, IMU_RANGES, "inertial sensor")
        for sigma, tau in (
            ("gyro_bias_gm_sigma_dph", "gyro_bias_gm_tau_s"),
            ("gyro_scale_instab_ppm", "gyro_scale_instab_tau_s"),
            ("accel_bias_gm_sigma_ug", "accel_bias_gm_tau_s"),
            ("accel_scale_instab_ppm", "accel_scale_instab_tau_s"),
        ):
            if getattr(self, sigma) > 0 and getattr(self, tau) <= 0:
                raise ValueError(f"{tau}: must be > 0 when {sigma} > 0, got {getattr(self, tau)!r}")

    def si(self) -> ImuNoiseSI:
        """The SI values a Kalman filter needs for its process noise and initial covariance."""
        return imu_noise_si(self)


@dataclasses.dataclass(frozen=True)
class ImuNoiseSI:
    """SI noise / uncertainty figures of an :class:`ImuSpec` for the filter.

    ``*_bias_sigma_*`` and ``*_scale_sigma`` are per axis and combine the random turn-on value
    with the fixed value as an uncertainty the filter does not know: sqrt(sigma^2 + fixed^2).
    """

    gyro_arw_rad_rt_s: float  # white rate noise PSD^(1/2), rad/sqrt(s) = rad/s/sqrt(Hz)
    accel_vrw_mps_rt_s: float  # white specific-force noise PSD^(1/2), m/s/sqrt(s)
    gyro_bias_sigma_radps: Vec3
    accel_bias_sigma_mps2: Vec3
    gyro_bias_gm_sigma_radps: float
    gyro_bias_gm_tau_s: float
    accel_bias_gm_sigma_mps2: float
    accel_bias_gm_tau_s: float
    gyro_bias_rw_radps_rt_s: float  # bias random walk PSD^(1/2), rad/s/sqrt(s)
    accel_bias_rw_mps2_rt_s: float  # m/s^2/sqrt(s)
    gyro_scale_sigma: Vec3  # dimensionless
    accel_scale_sigma: Vec3
    gyro_scale_instab_sigma: float
    gyro_scale_instab_tau_s: float
    accel_scale_instab_sigma: float
    accel_scale_instab_tau_s: float
    gyro_misalign_sigma_rad: float
    accel_misalign_sigma_rad: float


def imu_noise_si(spec: ImuSpec) -> ImuNoiseSI:
    """Convert the filter-relevant parts of ``spec`` to SI (see :class:`ImuNoiseSI`)."""

    def rss(sigma, fixed, k):
        return tuple(float(math.hypot(sigma * k, x * k)) for x in fixed)

    return ImuNoiseSI(
        gyro_arw_rad_rt_s=spec.gyro_arw_deg_rt_h * units.DEG_RT_H,
        accel_vrw_mps_rt_s=spec.accel_vrw_mps_rt_h * units.MPS_RT_H,
        gyro_bias_sigma_radps=rss(spec.gyro_bias_sigma_dph, spec.gyro_bias_fixed_dph, units.DPH),
        accel_bias_sigma_mps2=rss(spec.accel_bias_sigma_ug, spec.accel_bias_fixed_ug, units.UG),
        gyro_bias_gm_sigma_radps=spec.gyro_bias_gm_sigma_dph * units.DPH,
        gyro_bias_gm_tau_s=spec.gyro_bias_gm_tau_s,
        accel_bias_gm_sigma_mps2=spec.accel_bias_gm_sigma_ug * units.UG,
        accel_bias_gm_tau_s=spec.accel_bias_gm_tau_s,
        gyro_bias_rw_radps_rt_s=spec.gyro_bias_rw_dph_rt_h * units.DPH_RT_H,
        accel_bias_rw_mps2_rt_s=spec.accel_bias_rw_ug_rt_h * units.UG_RT_H,
        gyro_scale_sigma=rss(spec.gyro_scale_ppm, spec.gyro_scale_fixed_ppm, units.PPM),
        accel_scale_sigma=rss(spec.accel_scale_ppm, spec.accel_scale_fixed_ppm, units.PPM),
        gyro_scale_instab_sigma=spec.gyro_scale_instab_ppm * units.PPM,
        gyro_scale_instab_tau_s=spec.gyro_scale_instab_tau_s,
        accel_scale_instab_sigma=spec.accel_scale_instab_ppm * units.PPM,
        accel_scale_instab_tau_s=spec.accel_scale_instab_tau_s,
        gyro_misalign_sigma_rad=spec.gyro_misalign_urad * units.URAD,
        accel_misalign_sigma_rad=spec.accel_misalign_urad * units.URAD,
    )


_FILE_KEYS = ("name", "source", "imu")


def load_imu_spec(name_or_path: str | Path, source=None, key=None) -> ImuSpec:
    """Load a preset (``"tactical"`` -> ``models/tactical.toml``) or an IMU TOML file.

    File format: top-level ``name`` and ``source`` (citation) strings and a table ``[imu]``
    holding :class:`ImuSpec` fields. ``source``/``key`` name the file and key that refer to this
    one (a scenario), for error messages and relative paths. Any error is a ConfigError naming
    the file and the key.
    """
    path = resolve_named_file(str(name_or_path), "models", source, key)
    data = load_toml(path)
    unknown = sorted(set(data) - set(_FILE_KEYS))
    if unknown:
        raise ConfigError(f"{where(path, None, unknown[0])}: unknown key (known keys: {', '.join(_FILE_KEYS)})")
    strings = {}
    for k, default in (("name", path.stem), ("source", "")):
        v = data.get(k, default)
        if not isinstance(v, str):
            raise ConfigError(f"{where(path, None, k)}: expected a string, got {v!r}")
        strings[k] = v
    if "imu" not in data:
        raise ConfigError(f"{where(path, 'imu')}: required table is missing")
    table = data["imu"]
    if isinstance(table, dict):
        for k in ("name", "source"):
            if k in table:
                raise ConfigError(f"{where(path, 'imu', k)}: unknown key ({k!r} belongs at the top level)")
    spec = from_mapping(ImuSpec, table, path, "imu")
    return dataclasses.replace(spec, **strings)


# ---------------------------------------------------------------------------------------------
# per-run draw


def _readonly(a):
    a = np.array(a, dtype=float)
    a.flags.writeable = False
    return a


@dataclasses.dataclass(frozen=True)
class ImuErrorDraw:
    """Per-run constants, SI, body axes (arrays are read-only).

    ``*_bias`` and ``*_scale`` already include the fixed values; ``*_misalign`` is the 3x3
    ``M`` of ``measured = (I + S + M) true`` (zero diagonal); ``*_nonlin`` is K2 of thesis
    Eq. II.24 in 1/(rad/s) (gyro) and 1/(m/s^2) (accel).
    """

    gyro_bias_radps: np.ndarray  # (3,)
    gyro_scale: np.ndarray  # (3,)
    gyro_asym: np.ndarray  # (3,)
    gyro_nonlin_per_radps: np.ndarray  # (3,)
    gyro_misalign: np.ndarray  # (3, 3)
    accel_bias_mps2: np.ndarray
    accel_scale: np.ndarray
    accel_asym: np.ndarray
    accel_nonlin_per_mps2: np.ndarray
    accel_misalign: np.ndarray

    def __post_init__(self):
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, _readonly(getattr(self, f.name)))


_OFFDIAG = ~np.eye(3, dtype=bool)


def draw_imu_errors(spec: ImuSpec, rng: np.random.Generator) -> ImuErrorDraw:
    """Draw the per-run constants of ``spec`` from ``rng`` (always the same 42 normals in the
    same order, so the draw of one term does not depend on which other terms are zero)."""
    spec.validate()
    z = rng.standard_normal(42)
    gz, az = z[:21], z[21:]  # [18:21] of each are spare, so a new per-run term keeps the streams

    def misalign(zz, sigma_urad):
        m = np.zeros((3, 3))
        m[_OFFDIAG] = zz * (sigma_urad * units.URAD)  # six independent small angles (Groves Eq. 4.18)
        return m

    return ImuErrorDraw(
        gyro_bias_radps=(np.array(spec.gyro_bias_fixed_dph) + spec.gyro_bias_sigma_dph * gz[0:3]) * units.DPH,
        gyro_scale=(np.array(spec.gyro_scale_fixed_ppm) + spec.gyro_scale_ppm * gz[3:6]) * units.PPM,
        gyro_asym=spec.gyro_scale_asym_ppm * units.PPM * gz[6:9],
        gyro_nonlin_per_radps=spec.gyro_nonlin_ppm_per_dps * GYRO_NONLIN * gz[9:12],
        gyro_misalign=misalign(gz[12:18], spec.gyro_misalign_urad),
        accel_bias_mps2=(np.array(spec.accel_bias_fixed_ug) + spec.accel_bias_sigma_ug * az[0:3]) * units.UG,
        accel_scale=(np.array(spec.accel_scale_fixed_ppm) + spec.accel_scale_ppm * az[3:6]) * units.PPM,
        accel_asym=spec.accel_scale_asym_ppm * units.PPM * az[6:9],
        accel_nonlin_per_mps2=spec.accel_nonlin_ug_per_g2 * ACCEL_NONLIN * az[9:12],
        accel_misalign=misalign(az[12:18], spec.accel_misalign_urad),
    )


# ---------------------------------------------------------------------------------------------
# time series


@njit(cache=True)
def _ar1_varying(w, phi, y0):
    # y_k = phi_k y_{k-1} + w_k for a time-varying phi (non-uniform dt); y0 = y_{-1}
    n, m = w.shape
    y = np.empty_like(w)
    prev = y0.copy()
    for k in range(n):
        for j in range(m):
            prev[j] = phi[k] * prev[j] + w[k, j]
            y[k, j] = prev[j]
    return y


def _ar1(w, phi, y0):
    """y_k = phi_k y_{k-1} + w_k along axis 0 with y_{-1} = y0; scalar phi uses lfilter."""
    if np.ndim(phi) == 0:
        return _lfilter([1.0], [1.0, -float(phi)], w, axis=0, zi=(phi * y0)[None, :])[0]
    return _ar1_varying(np.ascontiguousarray(w), np.ascontiguousarray(phi, dtype=float), np.asarray(y0, float))


def _gauss_markov_chunk(sigma, tau, dt, n, g, y_prev):
    """Stationary first-order Gauss-Markov samples (n, 3), sampled exactly (Brown & Hwang Ch. 2):
    x_k = phi x_{k-1} + w_k, phi = exp(-dt/tau), var(w_k) = sigma^2 (1 - phi^2), x_{-1} ~ N(0, sigma^2)
    (drawn first when ``y_prev`` is None, else the last sample of the previous chunk)."""
    x0 = sigma * g.standard_normal(3) if y_prev is None else y_prev
    phi = np.exp(-dt / tau)
    q = sigma * np.sqrt(-np.expm1(-2.0 * dt / tau))  # sigma sqrt(1 - phi^2), accurate for dt << tau
    w = g.standard_normal((n, 3)) * (q if np.ndim(q) == 0 else q[:, None])
    return _ar1(w, phi, x0)


def _random_walk_chunk(k_rt_s, dt, n, g, carry):
    """Random walk b_k = b_{k-1} + K sqrt(dt_k) n_k, b_{-1} = 0 (or ``carry``, the previous
    chunk's last value), so var(b_k) = K^2 t_k (IEEE Std 952-1997 Annex C rate random walk)."""
    sd = k_rt_s * np.sqrt(dt)
    x = g.standard_normal((n, 3)) * (sd if np.ndim(sd) == 0 else sd[:, None])
    if carry is not None and n:
        x[0] += carry  # the same additions, in the same order, as one cumulative sum over the run
    return np.cumsum(x, axis=0)


@dataclasses.dataclass(frozen=True)
class _TriadParams:
    # SI parameters of one sensor triad for the time-series part of the model
    bias_gm_sigma: float
    bias_gm_tau: float
    bias_rw: float
    scale_instab: float
    scale_instab_tau: float
    dead_zone: float
    quant: float
    white: float  # rad/sqrt(s) or m/s/sqrt(s)


def _triad_params(spec: ImuSpec, gyro: bool) -> _TriadParams:
    if gyro:
        return _TriadParams(
            spec.gyro_bias_gm_sigma_dph * units.DPH, spec.gyro_bias_gm_tau_s,
            spec.gyro_bias_rw_dph_rt_h * units.DPH_RT_H,
            spec.gyro_scale_instab_ppm * units.PPM, spec.gyro_scale_instab_tau_s,
            spec.gyro_dead_zone_dps * units.DEG, spec.gyro_quant_rad,
            spec.gyro_arw_deg_rt_h * units.DEG_RT_H,
        )
    return _TriadParams(
        spec.accel_bias_gm_sigma_ug * units.UG, spec.accel_bias_gm_tau_s,
        spec.accel_bias_rw_ug_rt_h * units.UG_RT_H,
        spec.accel_scale_instab_ppm * units.PPM, spec.accel_scale_instab_tau_s,
        spec.accel_dead_zone_ug * units.UG, spec.accel_quant_mps,
        spec.accel_vrw_mps_rt_h * units.MPS_RT_H,
    )


@njit(cache=True)
def _apply_errors(inc, dt, mw, scale_t, asym, nonlin, bias_t, flags, dead_zone, white, arw):
    """Steps 1-6 of the model (module docstring) per sample, in the rate domain from the true
    average rate w = inc / dt: err = M w (given, ``mw``) + s w (thesis Eq. II.23) + a |w|
    (II.7.1.4) + K2 w^2 (Eq. II.24) + b (Eq. II.22 / II.25), out = inc + err dt; dead zone
    (II.7.1.5): no output while |w + err| < dead_zone; white increment noise ARW sqrt(dt) n
    (Eq. II.26-27, IEEE 952 Annex C). ``flags``: which terms are present (mis, scale, asym,
    nonlin, bias); the terms are added in that order, as the vectorized form did."""
    n = inc.shape[0]
    out = np.empty((n, 3))
    anyterm = flags[0] or flags[1] or flags[2] or flags[3] or flags[4]
    for k in range(n):
        sw = arw * math.sqrt(dt[k]) if white.shape[0] else 0.0
        for i in range(3):
            r = inc[k, i] / dt[k]
            e = 0.0
            if flags[0]:
                e += mw[k, i]
            if flags[1]:
                e += scale_t[k, i] * r
            if flags[2]:
                e += asym[i] * abs(r)
            if flags[3]:
                e += nonlin[i] * (r * r)
            if flags[4]:
                e += bias_t[k, i]
            o = inc[k, i] + e * dt[k] if anyterm else inc[k, i]
            if dead_zone > 0 and abs(r + e) < dead_zone:
                o = 0.0
            if white.shape[0]:
                o += white[k, i] * sw
            out[k, i] = o
    return out


class _TriadSeries:
    """The random streams and the state carried between chunks of one triad's time series.

    ``gens``: the generator of each term (bias_gm, bias_rw, scale_gm, white); the same generator
    for all of them in a whole run (the draws then come in the order of the terms, as they
    always have), one snapshot per term in a streamed run (:class:`ImuStream`), so that a run
    cut into chunks draws exactly the numbers of the whole run."""

    TERMS = ("bias_gm", "bias_rw", "scale_gm", "white")

    def __init__(self, gens):
        self.gens = gens
        self.bias_gm = self.bias_rw = self.scale_gm = None  # last values of the previous chunk
        self.q_sum = self.q_count = None  # quantization: running sum and count

    @classmethod
    def shared(cls, rng):
        return cls(dict.fromkeys(cls.TERMS, rng))


def _term_draws(p: _TriadParams, n: int) -> dict:
    """Normals each present term of a triad draws over n intervals (GM: the start value first)."""
    out = {}
    if p.bias_gm_sigma > 0:
        out["bias_gm"] = 3 + 3 * n
    if p.bias_rw > 0:
        out["bias_rw"] = 3 * n
    if p.scale_instab > 0:
        out["scale_gm"] = 3 + 3 * n
    if p.white > 0:
        out["white"] = 3 * n
    return out


def _corrupt_triad(inc, dt, dtc, p: _TriadParams, bias, scale, asym, nonlin, mis, ser: _TriadSeries):
    """One triad over one chunk (or the whole run): returns (corrupted increments, bias series,
    scale series), all (n, 3); ``ser`` carries the time series across chunks."""
    n = inc.shape[0]
    g = ser.gens
    # time series first, in a fixed order, each only if present
    bias_t = np.empty((n, 3))
    bias_t[:] = bias
    if p.bias_gm_sigma > 0:
        y = _gauss_markov_chunk(p.bias_gm_sigma, p.bias_gm_tau, dt, n, g["bias_gm"], ser.bias_gm)
        ser.bias_gm = y[-1].copy() if n else ser.bias_gm
        bias_t += y
    if p.bias_rw > 0:
        y = _random_walk_chunk(p.bias_rw, dt, n, g["bias_rw"], ser.bias_rw)
        ser.bias_rw = y[-1].copy() if n else ser.bias_rw
        bias_t += y
    scale_t = np.empty((n, 3))
    scale_t[:] = scale
    if p.scale_instab > 0:
        y = _gauss_markov_chunk(p.scale_instab, p.scale_instab_tau, dt, n, g["scale_gm"], ser.scale_gm)
        ser.scale_gm = y[-1].copy() if n else ser.scale_gm
        scale_t += y
    has = {
        "mis": bool(np.any(mis)),
        "scale": bool(np.any(scale)) or p.scale_instab > 0,
        "asym": bool(np.any(asym)),
        "nonlin": bool(np.any(nonlin)),
        "bias": bool(np.any(bias)) or p.bias_gm_sigma > 0 or p.bias_rw > 0,
    }

    # steps 1-6 in one compiled pass (_apply_errors); the misalignment product stays a matrix
    # product (M w, Groves Eq. 4.16-4.18), computed first from the true average rate
    inc = np.ascontiguousarray(inc, float)
    dtv = np.ascontiguousarray(np.broadcast_to(np.asarray(dtc, float).reshape(-1), (n,)) if np.ndim(dtc) else
                               np.full(n, float(dtc)))
    mw = (inc / dtc) @ mis.T if has["mis"] else np.zeros((0, 3))
    white = (g["white"].standard_normal((n, 3)) if p.white > 0 else np.zeros((0, 3)))
    flags = np.array([has["mis"], has["scale"], has["asym"], has["nonlin"], has["bias"]])
    # asym, nonlin: the draw's read-only arrays, typed writable (one compiled signature, jitcache.kernel_array)
    out = _apply_errors(inc, dtv, mw, scale_t, kernel_array(asym), kernel_array(nonlin), bias_t, flags,
                        float(p.dead_zone), white, float(p.white))
    if p.quant > 0 and n:  # step 7, quantization with the residual carried over (across chunks too)
        if ser.q_sum is not None:
            out[0] += ser.q_sum
        csum = np.cumsum(out, axis=0)
        counts = np.rint(csum / p.quant)
        out = np.diff(counts, axis=0, prepend=np.zeros((1, 3)) if ser.q_count is None else ser.q_count[None]) * p.quant
        ser.q_sum, ser.q_count = csum[-1].copy(), counts[-1].copy()
    return out, bias_t, scale_t


@dataclasses.dataclass(frozen=True)
class ImuOutput:
    """Corrupted increments and the truth of the errors applied, row k = interval (t_{k-1}, t_k]."""

    dtheta: np.ndarray  # (n, 3) rad
    dv: np.ndarray  # (n, 3) m/s
    gyro_bias_radps: np.ndarray  # (n, 3) total additive bias (fixed + turn-on + GM + RW)
    accel_bias_mps2: np.ndarray  # (n, 3)
    gyro_scale: np.ndarray  # (n, 3) symmetric scale error s + ds_k (asymmetry/K2 are in draw)
    accel_scale: np.ndarray  # (n, 3)
    draw: ImuErrorDraw  # the per-run constants used


def corrupt_imu(dtheta, dv, dt, spec: ImuSpec, rng: np.random.Generator, draw: ImuErrorDraw | None = None) -> ImuOutput:
    """Apply ``spec`` to ideal increments ``dtheta`` (rad) and ``dv`` (m/s), both (n, 3), over
    intervals ``dt`` (s, scalar or (n,)). ``draw`` defaults to ``draw_imu_errors(spec, rng)``
    (taken from ``rng`` first). An all-zero spec returns the input values bit for bit."""
    spec.validate()
    dtheta = np.array(dtheta, dtype=float)
    dv = np.array(dv, dtype=float)
    if dtheta.ndim != 2 or dtheta.shape[1] != 3 or dv.shape != dtheta.shape:
        raise ValueError(f"dtheta and dv must both be (n, 3), got {dtheta.shape} and {dv.shape}")
    n = dtheta.shape[0]
    dt = np.asarray(dt, dtype=float)
    if dt.ndim == 1 and dt.shape[0] == n and n > 0 and np.all(dt == dt[0]):
        dt = dt[0]  # uniform: use the constant-coefficient (lfilter) path
    if not (dt.ndim == 0 or dt.shape == (n,)):
        raise ValueError(f"dt must be a scalar or ({n},), got shape {dt.shape}")
    if not np.all(np.isfinite(dt) & (dt > 0)):
        raise ValueError("dt must be finite and > 0")
    dt = float(dt) if dt.ndim == 0 else dt
    dtc = dt if np.ndim(dt) == 0 else dt[:, None]
    if draw is None:
        draw = draw_imu_errors(spec, rng)
    return _corrupt_both(dtheta, dv, dt, dtc, spec, draw, _TriadSeries.shared(rng), _TriadSeries.shared(rng))


def _corrupt_both(dtheta, dv, dt, dtc, spec, draw, g_ser, a_ser) -> ImuOutput:
    g_out, g_bias, g_scale = _corrupt_triad(
        dtheta, dt, dtc, _triad_params(spec, True), draw.gyro_bias_radps, draw.gyro_scale,
        draw.gyro_asym, draw.gyro_nonlin_per_radps, draw.gyro_misalign, g_ser,
    )
    a_out, a_bias, a_scale = _corrupt_triad(
        dv, dt, dtc, _triad_params(spec, False), draw.accel_bias_mps2, draw.accel_scale,
        draw.accel_asym, draw.accel_nonlin_per_mps2, draw.accel_misalign, a_ser,
    )
    return ImuOutput(g_out, a_out, g_bias, a_bias, g_scale, a_scale, draw)


# ---------------------------------------------------------------------------------------------
# analysis


def allan_deviation(increments, dt: float, m) -> tuple[np.ndarray, np.ndarray]:
    """Overlapping Allan deviation of a rate from its increments (IEEE Std 952-1997 Annex C,
    IEEE Std 1293-1998 Annex C; NIST SP 1065 Eq. 14 in phase form).

    ``increments`` (n,) or (n, k) angle or velocity increments at uniform interval ``dt``; ``m``
    cluster sizes (1 <= m <= (n-1)/2). Returns ``tau = m dt`` and the deviation in rate units,
    shape (len(m),) or (len(m), k):
    sigma^2(tau) = sum_k (th_{k+2m} - 2 th_{k+m} + th_k)^2 / (2 tau^2 (N - 2m)), th = cumulative
    increment with N = n + 1 points. For white rate noise sigma(tau) = ARW / sqrt(tau).
    """
    x = np.asarray(increments, dtype=float)
    theta = np.concatenate([np.zeros((1,) + x.shape[1:]), np.cumsum(x, axis=0)], axis=0)
    m = np.atleast_1d(np.asarray(m, dtype=int))
    npts = theta.shape[0]
    if np.any(m < 1) or np.any(2 * m >= npts):
        raise ValueError(f"cluster sizes must be within 1..{(npts - 1) // 2}")
    tau = m * dt
    out = np.empty((m.size,) + x.shape[1:])
    for i, mi in enumerate(m):  # loop over cluster sizes only
        d = theta[2 * mi :] - 2.0 * theta[mi:-mi] + theta[: -2 * mi]
        out[i] = np.sqrt(np.sum(d * d, axis=0) / (2.0 * tau[i] ** 2 * (npts - 2 * mi)))
    return tau, out
