"""IMU noise terms from the overlapping Allan deviation of still data (IEEE Std 952-1997 Annex C;
El-Sheimy, Hou & Niu 2008, IEEE Trans. Instrum. Meas. 57(1)).

The Allan variance of a rate (gyro rad/s, accelerometer m/s^2) is pooled over several still
segments (each segment's overlapping estimate weighted by its number of terms N_j - 2m), and the
three terms the filter has a parameter for are read on their characteristic slopes
(IEEE 952 Table C.2 / Fig. C.10):

* white rate noise (angle / velocity random walk) N: sigma(tau) = N / sqrt(tau), slope -1/2, read
  on that line at tau = 1 s (in rad/s/sqrt(Hz) = rad/sqrt(s));
* bias instability B: the flat part (slope 0) at the minimum, sigma_min = B sqrt(2 ln 2 / pi) =
  0.664 B; the correlation time of the equivalent first-order Gauss-Markov drift is taken as
  tau_min / 1.89 (the Allan deviation of a Gauss-Markov process peaks at tau = 1.89 T_c with
  0.62 sigma_gm, Groves 2013 Sec. 4.4.3 / IEEE 952 Fig. C.6), so B is also its steady sigma to 7 %;
* rate random walk K: sigma(tau) = K sqrt(tau / 3), slope +1/2, read on that line at tau = 3 s.

Each estimate's 1-sigma relative uncertainty is that of the Allan deviation at the tau where it
is read, from the number of independent clusters: 1 / sqrt(2 (N / n - 1)) (IEEE 952 Eq. C.44;
Lawrence-Papoulis approximation, N samples, n samples per cluster; N / n summed over the
segments). A term is claimed only when the curve shows its slope over at least
``MIN_SLOPE_POINTS`` taus with at most ``MAX_REL_SD`` relative uncertainty; otherwise it is
reported as not identifiable with the reason (the data's tau range does not reach it, or another
term hides it).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .sensors.imu import allan_deviation

__all__ = ["AllanCurve", "NoiseTerm", "pooled_allan", "read_terms", "MAX_REL_SD"]

BI_FACTOR = math.sqrt(2.0 * math.log(2.0) / math.pi)  # 0.664 (IEEE 952 Table C.2, bias instability)
GM_PEAK_TAU = 1.89  # tau of the Allan maximum of a first-order Gauss-Markov process / T_c (IEEE 952 Fig. C.6)
MAX_REL_SD = 0.25  # a tau is used only where sigma's relative 1-sigma <= 25 % (N / n >= 9 clusters)
MIN_SLOPE_POINTS = 3  # a slope must hold over at least 3 taus (of 10 per decade) to be claimed
SLOPE_TOL = 0.2  # local log-log slope within +-0.2 of -1/2, 0, +1/2
MIN_GM_SHARE = 0.5  # a bias instability is claimed when its Gauss-Markov fit is half the Allan variance at its peak


@dataclasses.dataclass(frozen=True)
class AllanCurve:
    """Pooled overlapping Allan deviation of one axis: tau (s), sigma (rate units), the number of
    independent clusters N / n at each tau and sigma's relative 1-sigma."""

    tau: np.ndarray
    sigma: np.ndarray
    clusters: np.ndarray
    rel_sd: np.ndarray


@dataclasses.dataclass(frozen=True)
class NoiseTerm:
    """One identified (or not) noise term in SI: value, 1-sigma, the tau it was read at, why not."""

    name: str  # "white", "bias_instability", "rate_random_walk"
    value: float | None
    sd: float | None
    tau_s: float | None
    reason: str = ""  # empty when identified
    corr_time_s: float | None = None  # bias instability: the Gauss-Markov fit's T_c (else tau_peak / 1.89)
    gm_sigma: float | None = None  # bias instability: the Gauss-Markov fit's steady sigma

    @property
    def identified(self) -> bool:
        return self.value is not None


def _taus(n_max: int) -> np.ndarray:
    """Cluster sizes 1 .. n_max, ten per decade (log-spaced, unique)."""
    if n_max < 1:
        return np.zeros(0, int)
    m = np.unique(np.round(np.logspace(0, math.log10(n_max), max(2, int(10 * math.log10(max(n_max, 2))) + 1))).astype(int))
    return m[(m >= 1) & (m <= n_max)]


def pooled_allan(segments, dt: float) -> AllanCurve:
    """Overlapping Allan deviation of each column of the increment arrays in ``segments`` (list of
    (n_j, k) angle or velocity increments at interval ``dt``), pooled: sigma^2(tau) = sum_j (N_j -
    2m) avar_j / sum_j (N_j - 2m) over the segments long enough for the cluster size m (IEEE 952
    Annex C, Eq. C.7 summed over segments). Returns sigma of shape (len(tau), k)."""
    segs = [np.asarray(s, float) for s in segments if len(s) >= 3]
    if not segs:
        raise ValueError("no still segment of at least 3 samples")
    n_longest = max(len(s) for s in segs)
    m_all = _taus((n_longest - 1) // 2)
    k = segs[0].shape[1]
    num = np.zeros((m_all.size, k))
    den = np.zeros(m_all.size)
    clusters = np.zeros(m_all.size)
    for s in segs:
        npts = len(s) + 1
        ok = 2 * m_all < npts
        if not ok.any():
            continue
        _, dev = allan_deviation(s, dt, m_all[ok])
        w = (npts - 2 * m_all[ok]).astype(float)
        num[ok] += w[:, None] * dev * dev
        den[ok] += w
        clusters[ok] += len(s) / m_all[ok]
    keep = den > 0
    sigma = np.sqrt(num[keep] / den[keep, None])
    cl = clusters[keep]
    rel = 1.0 / np.sqrt(np.maximum(2.0 * (cl - 1.0), 1e-12))  # IEEE 952 Eq. C.44
    return AllanCurve(m_all[keep] * dt, sigma, cl, rel)


def _slopes(tau, sig, half: int = 2):
    """Local log-log slope: the least-squares slope over the 2 half + 1 taus around each one
    (fewer at the ends), which smooths the scatter of the long-tau estimates."""
    x, y = np.log(tau), np.log(sig)
    out = np.zeros(len(x))
    for i in range(len(x)):
        a, b = max(0, i - half), min(len(x), i + half + 1)
        if b - a >= 2:
            xa = x[a:b] - x[a:b].mean()
            out[i] = float(np.dot(xa, y[a:b] - y[a:b].mean()) / np.dot(xa, xa))
    return out


def gm_avar(tau, tc):
    """Allan variance of a unit-variance first-order Gauss-Markov rate with correlation time tc
    (IEEE 952 Table C.2 / Fig. C.6, q_c = 2 sigma^2 / T_c):
    (q_c T^2 / tau) [1 - T / (2 tau) (3 - 4 exp(-tau / T) + exp(-2 tau / T))]."""
    r = tau / tc
    return (2.0 / r) * (1.0 - (3.0 - 4.0 * np.exp(-r) + np.exp(-2.0 * r)) / (2.0 * r))


def gauss_markov_fit(tau, sigma, rel_sd, with_share: bool = False):
    """(sigma_gm, T_c) of the Gauss-Markov drift that, with a white part N^2 / tau and a rate random
    walk K^2 tau / 3, best fits the Allan variance: for each T_c on a log grid over the usable taus,
    (N^2, sigma_gm^2, K^2) by weighted non-negative least squares (weight 1 / (sigma^2 rel)^2:
    sigma^2's relative 1-sigma is about 2 rel; the terms' variances add, IEEE 952 Eq. C.2), the T_c
    of the smallest residual kept. (None, None) when no fit has a Gauss-Markov part. With
    ``with_share`` also the Gauss-Markov share of the Allan variance at its peak (tau = 1.89 T_c,
    within the usable taus): a flat part that is only the crossover of the white noise and the
    rate random walk has a small one."""
    from scipy.optimize import nnls

    avar = sigma**2
    w = 1.0 / (2.0 * rel_sd * avar)
    best = (math.inf, None, None, None)
    for tc in np.logspace(math.log10(tau[0]), math.log10(tau[-1] / 2.0), 120):
        a = np.column_stack([1.0 / tau, gm_avar(tau, tc), tau / 3.0])
        coef, res = nnls(a * w[:, None], avar * w)
        if coef[1] > 0 and res < best[0]:
            best = (res, math.sqrt(coef[1]), float(tc), coef)
    if best[1] is None:
        return (None, None, 0.0) if with_share else (None, None)
    _, sg, tc, coef = best
    tp = float(np.clip(GM_PEAK_TAU * tc, tau[0], tau[-1]))
    parts = np.array([coef[0] / tp, coef[1] * float(gm_avar(np.array([tp]), tc)[0]), coef[2] * tp / 3.0])
    share = float(parts[1] / parts.sum())
    return (sg, tc, share) if with_share else (sg, tc)


def gm_bootstrap(lengths, dt: float, white: float, gm_sigma: float, corr_time: float, rng: np.random.Generator,
                 n_boot: int = 16) -> tuple[float, float]:
    """Relative 1-sigma of the fitted (sigma_gm, T_c) by parametric bootstrap (Efron & Tibshirani
    1993 Ch. 6): ``n_boot`` series of white (``white``, rate/sqrt(Hz)) plus first-order Gauss-Markov
    (``gm_sigma``, ``corr_time``) rate noise with the still segments' ``lengths`` (samples), each
    through :func:`pooled_allan` and :func:`gauss_markov_fit` as the log was; the spread of the
    estimates is that of the log's (the Allan estimates at neighbouring taus are strongly
    correlated, so the clusters' formula does not give it). Returns (sd of ln sigma_gm, sd of ln T_c)."""
    from scipy.signal import lfilter

    phi = math.exp(-dt / corr_time)
    est = []
    for _ in range(n_boot):
        segs = []
        for n in lengths:
            e = rng.standard_normal(n) * gm_sigma * math.sqrt(1.0 - phi * phi)  # AR(1) of a GM (Brown & Hwang Sec. 2.9)
            g, _ = lfilter([1.0], [1.0, -phi], e, zi=[phi * gm_sigma * rng.standard_normal()])
            w = rng.standard_normal(n) * white / math.sqrt(dt)
            segs.append(((g + w) * dt)[:, None])
        c = pooled_allan(segs, dt)
        good = c.rel_sd <= MAX_REL_SD
        sg, tc = gauss_markov_fit(c.tau[good], c.sigma[good, 0], c.rel_sd[good])
        if sg is not None:
            est.append((math.log(sg), math.log(tc)))
    if len(est) < 3:
        return math.inf, math.inf
    e = np.array(est)
    return float(np.std(e[:, 0], ddof=1)), float(np.std(e[:, 1], ddof=1))


def _runs(mask):
    """(start, stop) index ranges of the True runs of mask."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)))


def read_terms(tau, sigma, rel_sd) -> tuple[NoiseTerm, NoiseTerm, NoiseTerm]:
    """(white N, bias instability B, rate random walk K) of one axis' Allan curve, SI (rate/sqrt(Hz),
    rate, rate*sqrt(Hz)), each with its 1-sigma from the clusters at the tau where it is read."""
    tau, sigma, rel_sd = (np.asarray(a, float) for a in (tau, sigma, rel_sd))
    good = rel_sd <= MAX_REL_SD
    tau_g, sig_g, rel_g = tau[good], sigma[good], rel_sd[good]
    span = f"{tau_g[0]:.3g}-{tau_g[-1]:.3g} s" if tau_g.size else "none"
    if tau_g.size < MIN_SLOPE_POINTS:
        why = f"too little still data: usable tau range {span} ({tau_g.size} taus with <= {MAX_REL_SD:.0%} uncertainty)"
        return (NoiseTerm("white", None, None, None, why), NoiseTerm("bias_instability", None, None, None, why),
                NoiseTerm("rate_random_walk", None, None, None, why))
    slope = _slopes(tau_g, sig_g)
    # -- white noise: the first -1/2 run (IEEE 952 Fig. C.10); at the shortest taus it may be hidden
    # by a steeper slope (vibration, a sinusoid: -1; quantization: -1), then it follows that part
    run_w = [r for r in _runs(np.abs(slope + 0.5) <= SLOPE_TOL) if r[1] - r[0] >= MIN_SLOPE_POINTS]
    if run_w:
        a, b = run_w[0]
        vals = sig_g[a:b] * np.sqrt(tau_g[a:b])  # N = sigma sqrt(tau) on the line: its value at tau = 1 s
        j = a + int(np.argmin(np.abs(np.log(tau_g[a:b]))))  # the tau nearest 1 s inside the run
        white = NoiseTerm("white", float(np.median(vals)), float(np.median(vals) * rel_g[j]), float(tau_g[j]))
        w_end = b
    else:
        white = NoiseTerm("white", None, None, None,
                          f"no slope -1/2 over {MIN_SLOPE_POINTS} taus in the usable range {span} (slope {slope[0]:+.2f} at "
                          f"{tau_g[0]:.3g} s, {slope[-1]:+.2f} at {tau_g[-1]:.3g} s): the white noise is hidden (vibration, "
                          "quantization or filtering) or the still data too short")
        w_end = 0
    # -- bias instability: the first flat run (slope 0) after the white noise; read at its largest
    # sigma (a Gauss-Markov drift peaks there, a flicker floor is flat anyway: IEEE 952 Fig. C.10)
    flat = [r for r in _runs(np.abs(slope) <= SLOPE_TOL) if r[0] >= max(w_end - 1, 0) and r[1] - r[0] >= MIN_SLOPE_POINTS]
    if flat:
        a, b = flat[0]
        # the white part still present is removed (the terms' variances add, IEEE 952 Eq. C.2)
        s2 = sig_g[a:b] ** 2 - (white.value**2 / tau_g[a:b] if white.identified else 0.0)
        i_b = a + int(np.argmax(s2))
        b_val = math.sqrt(max(s2[i_b - a], 0.25 * sig_g[i_b] ** 2)) / BI_FACTOR
        sg, tc, share = gauss_markov_fit(tau_g, sig_g, rel_g, with_share=True)
        if sg is None or share < MIN_GM_SHARE:
            bias = NoiseTerm("bias_instability", None, None, None,
                             f"the flat part at {tau_g[i_b]:.3g} s is the crossover of the white noise and the rate random "
                             f"walk: a Gauss-Markov drift would carry {100 * share:.0f} % of the Allan variance at its peak "
                             f"(at least {100 * MIN_GM_SHARE:.0f} % to be claimed)")
        else:
            bias = NoiseTerm("bias_instability", b_val, b_val * float(rel_g[i_b]), float(tau_g[i_b]),
                             corr_time_s=tc, gm_sigma=sg)
        b_end = b
    else:
        bias = NoiseTerm("bias_instability", None, None, None,
                         f"no flat part (slope 0 over {MIN_SLOPE_POINTS} taus) within the usable tau range {span}: "
                         + ("the curve still falls at its end, a longer still period is needed" if slope[-1] < -SLOPE_TOL
                            else "another term hides it"))
        b_end = w_end
    # -- rate random walk: a +1/2 run after the flat part
    cand = [r for r in _runs(np.abs(slope - 0.5) <= SLOPE_TOL) if r[0] >= max(b_end - 1, 0)
            and r[1] - r[0] >= MIN_SLOPE_POINTS]
    if cand:
        a, b = cand[-1]
        vals = sig_g[a:b] * np.sqrt(3.0 / tau_g[a:b])  # K = sigma sqrt(3 / tau) on the line: its value at tau = 3 s
        rrw = NoiseTerm("rate_random_walk", float(np.median(vals)), float(np.median(vals) * rel_g[b - 1]),
                        float(tau_g[b - 1]))
    else:
        rrw = NoiseTerm("rate_random_walk", None, None, None,
                        f"no slope +1/2 over {MIN_SLOPE_POINTS} taus within the usable range {span} "
                        f"(slope at its end {slope[-1]:+.2f}): a longer still period is needed")
    return white, bias, rrw
