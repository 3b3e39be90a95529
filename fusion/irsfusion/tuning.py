"""Noise identification from a recorded log: ``irsfusion tune RUNFILE`` (issue 23).

1. IMU: the still periods of the log (the alignment window the run file gives, and every period
   :func:`irsfusion.alignment.detect_stationary` finds -- with the run file's ZUPT thresholds when
   [filter.zupt] is on -- where the GPS speed stays below the ZUPT speed gate) give the pooled
   overlapping Allan deviation per axis (:mod:`irsfusion.allan`, IEEE Std 952-1997 Annex C); the
   white noise (ARW / VRW), the bias instability (as a first-order Gauss-Markov drift) and the rate
   random walk are read where the data's tau range supports them. The spec takes the largest
   axis value of each identified term (one scalar per triad in the spec; the conservative axis),
   claimed only when it is within ``CLAIM_FACTOR`` of every axis' value (else no one value
   represents the triad within the claim tolerance); a term not identified or not claimed keeps
   the run file's value and the table says why.
2. GPS, with the tuned IMU: (a) the receiver's error structure from a velocity-aided run (the
   position fixes only monitored, R = 1 km^2; GPS velocity aiding, its R iterated by covariance
   matching, Mehra 1972 / Myers & Tapley 1976: R_hat = mean(nu^2) - H P- H^T): the position
   innovations are then the receiver error plus the slow drift of the velocity-aided INS, and
   their structure function D(m) = mean((nu_{k+m} - nu_k)^2) is fitted by 2 sigma_w^2 +
   2 sigma_gm^2 (1 - exp(-m dt / tau)) + q m dt + a (m dt)^2 (white plus first-order Gauss-Markov,
   Brown & Hwang 4th ed. Sec. 2.9, plus the INS drift) per axis; a Gauss-Markov part is found
   only when both horizontal axes show one (on one axis alone it is that channel's INS drift),
   and claimed only when its parametric bootstrap (:func:`gps_gm_bootstrap`: the fitted model
   redrawn at the log's epochs and refitted) gives a relative 1-sigma of at most
   ``MAX_REL_SD_CLAIM`` (:func:`_gm_claims`; else the run file's values are kept).
   (b) the white sigmas of the whole model (position horizontal / vertical, velocity) are then
   scaled until each axis' mean nu^2 / S is 1 (NIS matching, the ratio form of covariance
   matching; Mohamed & Schwarz 1999), by a secant step in log sigma: the white R the filter
   needs, which on a real log includes what the INS model misses. The matching makes the mean
   NIS right, not the innovations white: their lag-1 correlation is in ``gps_iterations``.
   (c) optional (``decorrelate``): a white R given to innovations whose lag-1 autocorrelation is
   rho weighs n correlated fixes as n independent ones; the variance of the mean of n AR(1)
   samples is sigma^2 / n (1 + rho) / (1 - rho) (the equivalent sample size, Bayley & Hammersley
   1946; von Storch & Zwiers 1999 Sec. 6.6.8), so the white variances are multiplied by that
   factor: the mean NIS then falls below its band by it, by design. A matched white sigma is
   claimed only when that factor is at most ``CLAIM_FACTOR`` on each of its axes
   (:func:`_white_claims`: the log bounds the white sigma only to it); otherwise the run file's
   value is kept and the matching runs again with it held (the ZUPT / ZARU sigmas matched with the
   GPS model that is written).
   (d) with [filter.zupt] on, in the same runs and by the same secant: the ZUPT sigma
   (``velocity_sd_mps``) and the ZARU rate sigma (``angular_rate_sd_dph``; the ZARU R is
   ARW^2 / window_s + sd^2, the ARW part fixed by the tuned IMU) are scaled until each one's mean
   nu^2 / S over its updates is 1. When the innovations are smaller than H P- H^T alone (Mehra's
   R_hat = mean(nu^2) - mean(H P- H^T) <= 0, the R already at ``MIN_ZUPT_SD_MPS`` or at the ARW
   part) no R brings the NIS to its band: the sigma stops at that floor and the table says
   "floored". A sigma is claimed only with enough updates: the relative 1-sigma of the mean NIS
   of n updates of dimension d, sqrt(2 / (d n_eff)), with n_eff = n (1 - rho) / (1 + rho) the
   equivalent sample size of innovations of lag-1 autocorrelation rho (2 c), at most
   ``MAX_REL_SD_CLAIM`` (n_eff >= 17 for d = 3; or the NIS values' own standard error of the mean
   when they spread wider than chi-square); otherwise the run file's value is kept. With
   ``zupt_mehra`` (off by default) the ZUPT sigma written is Mehra's own estimate sqrt(R_hat) of
   the last matching run when R_hat > 0 (:func:`_zupt_mehra`: the ratio step's fixed point weighs
   the updates by 1 / S and, on a swaying vehicle, lands 2.4 x below the sway). They are written
   to ``filter_tuned.toml``, a run-file fragment (the sigmas are run-file keys, not spec keys).
3. The tuned run (GPS Gauss-Markov states when the tuned spec has them) against the run file's:
   NEES (with truth), NIS per sensor against the chi-square band of its mean, horizontal /
   vertical / heading RMS (with truth).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pandas as pd

from . import allan
from .units import DEG_RT_H, DPH, DPH_RT_H, MPS_RT_H, UG, UG_RT_H

__all__ = ["TuneResult", "tune", "still_periods", "imu_terms", "gps_noise", "consistency_table", "write_specs",
           "MAX_LAG_S", "apply_filter_fragment"]

MAX_LAG_S = 300.0  # the longest lag of the structure-function fit, s
MIN_STILL_S = 10.0  # a still period shorter than this is not used (alignment.MIN_DURATION_S)
AXES = ("x", "y", "z")
# term -> (spec key, SI per datasheet unit) of the gyro and the accelerometer
_KEYS = {
    ("gyro", "white"): ("gyro_arw_deg_rt_h", DEG_RT_H),
    ("gyro", "bias_instability"): ("gyro_bias_gm_sigma_dph", DPH),
    ("gyro", "rate_random_walk"): ("gyro_bias_rw_dph_rt_h", DPH_RT_H),
    ("accel", "white"): ("accel_vrw_mps_rt_h", MPS_RT_H),
    ("accel", "bias_instability"): ("accel_bias_gm_sigma_ug", UG),
    ("accel", "rate_random_walk"): ("accel_bias_rw_ug_rt_h", UG_RT_H),
}


@dataclasses.dataclass(frozen=True)
class TuneResult:
    """What :func:`tune` found: the tuned specs, the tables (``allan``: the curves; ``imu_terms``,
    ``gps_terms``: each term with its value, 1-sigma, identified or why not; ``iterations``: the
    GPS covariance-matching steps; ``table``: before / after consistency and accuracy) and the two
    runs' summaries."""

    imu_spec: object
    gps_spec: object
    still_periods: tuple
    tables: dict
    before: dict
    after: dict
    zupt: object = None  # the tuned ZuptConfig ([filter.zupt]; None when ZUPT is off in the run file)
    bias_gm_states: bool = False  # the tuned runs carried the spec's Gauss-Markov bias drift as states ([filter])
    em_end: tuple | None = None  # tune(em=True): the EM end point's (ImuSpec, GpsSpec), every term, claimed or not

    @property
    def table(self) -> pd.DataFrame:
        return self.tables["table"]


# ---------------------------------------------------------------------------------------------- IMU


def still_periods(rf, imu, gps) -> list[tuple[float, float]]:
    """(t0, t1) of the still periods used for the Allan deviation: the run file's alignment
    window when it gives one, and each period of :func:`alignment.detect_stationary` (searched
    again after each one found; thresholds from [filter.zupt] when it is on) in which every GPS
    speed is below the ZUPT speed gate (``max_speed_mps``)."""
    from .alignment import AlignmentError, detect_stationary
    from .units import DEG

    z = rf.filter.zupt
    kw = {}
    if z.enabled:  # the run file's own at-rest thresholds (an engine-on vehicle vibrates above the defaults)
        kw = dict(accel_std_max_mps2=z.accel_threshold_mps2, gyro_std_max_radps=z.gyro_threshold_dps * DEG)
    t, dt = np.asarray(imu.t), np.asarray(imu.dt)
    gt = gps["t_s"].to_numpy()
    speed = (np.sqrt(sum(gps[c].to_numpy() ** 2 for c in ("vn_mps", "ve_mps", "vd_mps")))
             if "vn_mps" in gps.columns else None)
    out = []
    if isinstance(rf.alignment, tuple):
        out.append((float(rf.alignment[0]), float(rf.alignment[1])))
    k = 0
    while k < len(t) - 2:
        try:
            a, b = detect_stationary(t[k:], imu.dtheta[k:], imu.dv[k:], dt[k:], min_duration_s=MIN_STILL_S, **kw)
        except AlignmentError:
            break
        inside = (gt >= a) & (gt <= b)
        if speed is None or not inside.any() or float(np.nanmax(speed[inside])) <= z.max_speed_mps:
            out.append((a, b))
        k = int(np.searchsorted(t, b, side="right")) + 1
    merged = []
    for a, b in sorted(out):  # the given window and a detected one may overlap
        if merged and a <= merged[-1][1]:
            merged[-1] = (merged[-1][0], max(merged[-1][1], b))
        else:
            merged.append((a, b))
    return merged


def imu_terms(imu, periods):
    """The Allan curves (DataFrame: sensor, axis, tau_s, sigma_si, clusters, rel_sd), the terms
    (list of (sensor, axis, NoiseTerm)) and the segment lengths of the IMU log's still periods.
    A gap (an interval above 1.5 nominal) splits a period; the samples are taken as rates
    (increment / its interval) on the nominal interval, so that a jittered time stamp does not
    enter the Allan deviation as noise."""
    t, dt = np.asarray(imu.t), np.asarray(imu.dt)
    h = float(imu.nominal_dt)
    segs = []
    for a, b in periods:
        sel = np.flatnonzero((t - dt >= a - 1e-9) & (t <= b + 1e-9))
        if sel.size < 3:
            continue
        for i0, i1 in _true_runs(dt[sel] <= 1.5 * h):
            segs.append(sel[i0:i1])
    if not segs:
        raise ValueError("no still period with IMU samples")
    curves, terms = [], []
    for sensor, inc in (("gyro", imu.dtheta), ("accel", imu.dv)):
        c = allan.pooled_allan([np.asarray(inc)[s] / dt[s, None] * h for s in segs], h)
        for j, ax in enumerate(AXES):
            curves.append(pd.DataFrame({"sensor": sensor, "axis": ax, "tau_s": c.tau, "sigma_si": c.sigma[:, j],
                                        "clusters": c.clusters, "rel_sd": c.rel_sd}))
            for term in allan.read_terms(c.tau, c.sigma[:, j], c.rel_sd):
                terms.append((sensor, ax, term))
    return pd.concat(curves, ignore_index=True), terms, [len(x) for x in segs]


def _true_runs(mask):
    edges = np.diff(np.concatenate([[0], np.asarray(mask).astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)))


MAX_REL_SD_CLAIM = 0.2  # a term is claimed when its relative 1-sigma is <= 20 % (a factor 1.5 is 2 sigma)
CLAIM_FACTOR = 1.5  # the project's claim tolerance (issue 23: a claimed term within a factor 1.5 of the truth)


def tuned_imu_spec(spec, terms, lengths, dt, rng):
    """The spec with each identified term replaced and the term table (one row per axis and term,
    then one row per spec key with the value written). The spec has one value per triad: the
    largest axis value (the conservative one); the Gauss-Markov correlation time is the geometric
    mean of the axes' fits. The Gauss-Markov sigma and time are claimed when their parametric
    bootstrap relative 1-sigma (:func:`allan.gm_bootstrap`) is at most ``MAX_REL_SD_CLAIM``; else the
    estimate is written (the spec needs a value) and the table says it is not claimed."""
    rows, new = [], {}
    for (sensor, name), (key, k) in _KEYS.items():
        sel = [(ax, tm) for s_, ax, tm in terms if s_ == sensor and tm.name == name]
        for ax, tm in sel:
            val = tm.gm_sigma if name == "bias_instability" else tm.value
            ok = tm.identified and val is not None
            rows.append({"sensor": sensor, "axis": ax, "term": name, "key": key,
                         "value": val / k if ok else math.nan,
                         "rel_sd": tm.sd / tm.value if ok else math.nan,
                         "read_at_tau_s": tm.tau_s if ok else math.nan,
                         "corr_time_s": tm.corr_time_s if ok and tm.corr_time_s else math.nan,
                         "before": getattr(spec, key), "identified": ok,
                         "reason": tm.reason if not tm.identified else ("" if ok else "no Gauss-Markov fit")})
        got = [r for r in rows[-len(sel):] if r["identified"]]
        if len(got) != len(sel) or not sel:
            why = next((r["reason"] for r in rows[-len(sel):] if not r["identified"]), "no axis")
            rows.append({"sensor": sensor, "axis": "xyz", "term": name, "key": key, "value": getattr(spec, key),
                         "before": getattr(spec, key), "identified": False,
                         "reason": f"not identified on every axis ({why}): the run file's value kept"})
            continue
        top = max(got, key=lambda r: r["value"])
        spread = top["value"] / min(r["value"] for r in got) if min(r["value"] for r in got) > 0 else math.inf
        if spread > CLAIM_FACTOR:  # one value per triad cannot be within the claim factor of every axis
            rows.append({"sensor": sensor, "axis": "xyz", "term": name, "key": key, "value": getattr(spec, key),
                         "before": getattr(spec, key), "identified": False, "reason": (
                             "the axes disagree: " + " / ".join(f"{r['axis']} {r['value']:.3g}" for r in got)
                             + f" (a factor {spread:.3g} > {CLAIM_FACTOR:g}); the spec's one value per triad cannot be "
                             "within the claim factor of each axis: the run file's value kept")})
            continue
        row = {"sensor": sensor, "axis": "xyz", "term": name, "key": key, "value": float(top["value"]),
               "rel_sd": top["rel_sd"], "before": getattr(spec, key), "identified": True, "reason": ""}
        new[key] = float(top["value"])
        if name == "bias_instability":
            tkey = f"{sensor}_bias_gm_tau_s"
            tc = float(np.exp(np.mean(np.log([r["corr_time_s"] for r in got]))))
            white = [r for r in rows if r["sensor"] == sensor and r["axis"] == "xyz" and r["term"] == "white"]
            n_si = (white[0]["value"] if white else getattr(spec, _KEYS[(sensor, "white")][0])) * _KEYS[(sensor, "white")][1]
            sd_s, sd_t = allan.gm_bootstrap(lengths, dt, n_si, new[key] * k, tc, rng)
            row["rel_sd"] = sd_s
            if sd_s > MAX_REL_SD_CLAIM:
                row.update(identified=False, reason=f"bootstrap relative sd {sd_s:.2f} > {MAX_REL_SD_CLAIM}: estimated, "
                                                    "not claimed (a longer still period is needed)")
            rows.append(row)
            claim_t = sd_t <= MAX_REL_SD_CLAIM
            rows.append({"sensor": sensor, "axis": "xyz", "term": "bias_corr_time", "key": tkey, "value": tc,
                         "rel_sd": sd_t, "before": getattr(spec, tkey), "identified": claim_t,
                         "reason": "" if claim_t else f"bootstrap relative sd {sd_t:.2f} > {MAX_REL_SD_CLAIM}: estimated, "
                                                      "not claimed (a longer still period is needed)"})
            new[tkey] = tc
        else:
            rows.append(row)
    return dataclasses.replace(spec, **new), pd.DataFrame(rows)


# ---------------------------------------------------------------------------------------------- GPS

_POS = ("north_m", "east_m", "down_m")
_VEL = ("vn_mps", "ve_mps", "vd_mps")


def structure_function(x, t, dt_nom, max_lag):
    """D(m) = mean((x_{k+m} - x_k)^2) at lags m = 1..max_lag epochs, over the pairs whose epochs
    are m nominal intervals apart (an outage or a gap breaks a pair); (D, n) (NaN where < 10 pairs)."""
    x = np.asarray(x, float)
    d, n = np.full(max_lag, np.nan), np.zeros(max_lag, int)
    for m in range(1, min(max_lag, len(x) - 1) + 1):
        ok = (np.abs((t[m:] - t[:-m]) - m * dt_nom) <= 0.1 * dt_nom) & np.isfinite(x[m:]) & np.isfinite(x[:-m])
        if ok.sum() >= 10:
            d[m - 1] = float(np.mean((x[m:][ok] - x[:-m][ok]) ** 2))
            n[m - 1] = int(ok.sum())
    return d, n


def gm_structure_fit(d, n, dt_nom):
    """Fit D(m) = 2 sigma_w^2 + 2 sigma_gm^2 (1 - exp(-m dt / tau)) + q m dt + a (m dt)^2 (white plus
    first-order Gauss-Markov receiver error, Brown & Hwang 4th ed. Sec. 2.9: var(e_{k+m} - e_k) =
    2 sigma^2 (1 - rho(m)); plus the drift of the velocity-aided INS position between the epochs,
    a random walk q and a velocity error a) by non-negative least squares for each tau on a log grid
    (weights n / D^2: D's relative variance is about 1 / n for independent pairs), the tau of the
    smallest residual kept. Returns (sigma_w, sigma_gm, tau, (q, a)); sigma_gm = 0 and tau None
    when the fit has no Gauss-Markov part, or its tau is not inside the fitted lags (2 .. max/3)."""
    from scipy.optimize import nnls

    ok = np.isfinite(d)
    m = np.arange(1, len(d) + 1)[ok] * dt_nom
    y, w = d[ok], np.sqrt(n[ok]) / d[ok]
    best = (math.inf, None, None)
    for tau in np.logspace(math.log10(dt_nom), math.log10(m[-1]), 100):
        a = np.column_stack([np.full(m.size, 2.0), 2.0 * (1.0 - np.exp(-m / tau)), m, m * m])
        coef, res = nnls(a * w[:, None], y * w)
        if res < best[0]:
            best = (res, coef, float(tau))
    _, coef, tau = best
    sw, sg = math.sqrt(coef[0]), math.sqrt(coef[1])
    if sg == 0.0 or not (2.0 * dt_nom <= tau <= m[-1] / 3.0):
        a = np.column_stack([np.full(m.size, 2.0), m, m * m])
        c2, _ = nnls(a * w[:, None], y * w)
        return math.sqrt(c2[0]), 0.0, None, (float(c2[1]), float(c2[2]))
    return sw, sg, tau, (float(coef[2]), float(coef[3]))


def lag1_correlation(t, x) -> float:
    """Mean over the columns of the lag-1 sample autocorrelation of x at consecutive epochs (pairs
    one median interval apart): 0 for the white innovations of an optimal filter (Mehra 1970's
    whiteness test), near 1 when the model misses a time-correlated error."""
    t = np.asarray(t, float)
    x = np.asarray(x, float).reshape(len(t), -1)
    if len(t) < 3:
        return math.nan
    d = np.diff(t)
    ok = np.abs(d - np.median(d)) <= 0.1 * np.median(d)
    out = []
    for j in range(x.shape[1]):
        v = x[:, j] - np.nanmean(x[:, j])
        den = np.nanmean(v * v)
        if ok.sum() > 10 and den > 0:
            out.append(float(np.nanmean(v[1:][ok] * v[:-1][ok]) / den))
    return float(np.mean(out)) if out else math.nan


def _innov(res, sensor, cols):
    inn = res.frames["innovations"]
    x = inn[inn.sensor == sensor]
    return x.t_s.to_numpy(), x[[f"innov_{c}" for c in cols]].to_numpy(), x[[f"sd_innov_{c}" for c in cols]].to_numpy()


def _matched(res, sensor, cols, r_used):
    """Covariance matching (Mehra 1972; Myers & Tapley 1976): R_hat = mean(nu^2) - mean(H P- H^T)
    per axis, H P- H^T = S - R_used (diag S = sd_innov^2); every update, gated ones included."""
    _, nu, sd = _innov(res, sensor, cols)
    return np.nanmean(nu**2, axis=0) - np.nanmean(sd**2, axis=0) + np.asarray(r_used, float)


def _damped(r_hat, r_used):
    """The next R of a covariance-matching step: half-way (geometrically) from the R used to the
    estimate, which is only right near the right R (it uses the filter's P, computed with the R
    used: a full step overshoots and oscillates); a non-positive estimate halves R."""
    return float(math.sqrt(r_used * r_hat)) if r_hat > 0 else float(r_used / 2.0)


CONVERGED = 0.01  # the matching stops when every axis' mean nu^2 / S is within 1 % of 1
MAX_RHO = 0.95  # the lag-1 correlation used by decorrelate at most (the factor (1 + rho) / (1 - rho) <= 39)
MAX_STEP = 4.0  # a matching step changes a sigma by at most this factor


def _secant(hist, sigma, k):
    """The next sigma of the NIS matching: solve ln k(ln sigma) = 0 by the secant through the last
    two (sigma, k) of ``hist`` (appended to), the first step ln sigma += ln k / 2 (k = nu^2 / S
    falls as R^-1 at most: S grows with R); each step at most a factor ``MAX_STEP``."""
    hist.append((math.log(sigma), math.log(max(k, 1e-12))))
    if len(hist) >= 2 and hist[-1][0] != hist[-2][0] and hist[-1][1] != hist[-2][1]:
        slope = (hist[-1][1] - hist[-2][1]) / (hist[-1][0] - hist[-2][0])
        step = -hist[-1][1] / slope if slope < 0 else 0.5 * hist[-1][1]
    else:
        step = 0.5 * hist[-1][1]
    return sigma * math.exp(max(min(step, math.log(MAX_STEP)), -math.log(MAX_STEP)))


# ---------------------------------------------------------------------------------- ZUPT / ZARU

MIN_ZUPT_SD_MPS = 1e-4  # the ZUPT sigma's floor: 0.1 mm/s, below the velocity noise of any IMU over one update
# (an R that small is already an exact constraint: R / H P- H^T < 1e-2 for a P of cm/s)
MIN_ZARU_SD_DPH = 1e-3  # the ZARU residual-rate sigma's floor (the key must be > 0): the R is then the ARW part
_PSEUDO = {"zupt": "velocity_sd_mps", "zaru": "angular_rate_sd_dph"}  # sensor -> its [filter.zupt] sigma key


def _zaru_white(zc, imu_spec) -> float:
    """The ZARU R's fixed part (measurements/zupt.py): the gyro white rate noise averaged over the
    window, ARW^2 / window_s (rad/s)^2 (IEEE Std 952 Annex C: sigma^2(tau) = N^2 / tau)."""
    return imu_spec.si().gyro_arw_rad_rt_s ** 2 / zc.window_s


def _pseudo_sigma(zc, imu_spec, sensor) -> float:
    """The filter's 1-sigma of a ZUPT (m/s) or ZARU (rad/s) pseudo-measurement: sqrt(R)."""
    if sensor == "zupt":
        return zc.velocity_sd_mps
    return math.sqrt(_zaru_white(zc, imu_spec) + (zc.angular_rate_sd_dph * DPH) ** 2)


def _with_pseudo_sigma(zc, imu_spec, sensor, sigma):
    """(ZuptConfig with the sensor's key set so that its sqrt(R) is ``sigma``, floored: True when the
    floor was hit)."""
    if sensor == "zupt":
        return dataclasses.replace(zc, velocity_sd_mps=max(sigma, MIN_ZUPT_SD_MPS)), sigma <= MIN_ZUPT_SD_MPS
    rest = sigma * sigma - _zaru_white(zc, imu_spec)
    sd = math.sqrt(rest) / DPH if rest > 0 else 0.0
    return dataclasses.replace(zc, angular_rate_sd_dph=max(sd, MIN_ZARU_SD_DPH)), sd <= MIN_ZARU_SD_DPH


def pseudo_stats(res, sensor, r_used):
    """One run's statistics of the ZUPT or ZARU updates (every update, gated ones included): n,
    k = mean nu^2 / S over the components (one sigma for the three axes), Mehra's R_hat =
    mean(nu^2) - mean(H P- H^T) (H P- H^T = S - R_used; Mehra 1972, Myers & Tapley 1976), the
    lag-1 autocorrelation rho and the equivalent number of independent updates n (1 - rho) / (1 + rho)
    (Bayley & Hammersley 1946; rho taken in [0, MAX_RHO]); None when the run has no such update."""
    from .columns import INNOVATION_COMPONENTS

    t, nu, sd = _innov(res, sensor, INNOVATION_COMPONENTS[sensor])
    if len(t) == 0:
        return None
    rho = lag1_correlation(t, nu)
    r = min(max(rho, 0.0), MAX_RHO) if math.isfinite(rho) else 0.0
    q = np.nansum(nu**2 / sd**2, axis=1)  # each update's NIS
    return {"n": len(t), "k": float(np.nanmean(nu**2 / sd**2)), "cv": float(np.std(q) / np.mean(q)) if np.mean(q) > 0 else math.nan,
            "r_hat": float(np.nanmean(nu**2) - np.nanmean(sd**2) + r_used), "rho": rho,
            "n_eff": len(t) * (1 - r) / (1 + r)}


def pseudo_claimed(st, dim: int = 3) -> tuple[bool, float]:
    """(claimed, relative 1-sigma of the mean NIS): the mean of n_eff independent chi-square(dim)
    values has relative 1-sigma sqrt(2 / (dim n_eff)) (Bar-Shalom et al. 2001 Sec. 5.4.2); when the
    NIS values spread wider than chi-square (``st["cv"]``, their coefficient of variation, above
    sqrt(2 / dim): heavy tails, e.g. gated updates of a vehicle that was not at rest) the relative
    1-sigma of their mean is cv / sqrt(n_eff) (the standard error of a mean); claimed when the larger
    of the two is at most MAX_REL_SD_CLAIM."""
    if st is None or st["n_eff"] <= 0:
        return False, math.inf
    rel = math.sqrt(2.0 / (dim * st["n_eff"]))
    if st.get("cv") is not None and math.isfinite(st["cv"]):
        # the NIS values' own spread where it is wider than chi-square's (heavy tails: a few gated
        # updates of a vehicle not at rest decide the mean): sd(mean) = sd(NIS) / sqrt(n_eff)
        rel = max(rel, st["cv"] / math.sqrt(st["n_eff"]))
    return rel <= MAX_REL_SD_CLAIM, rel


MIN_WHITE_M = 1e-3  # a white sigma below 1 mm from the structure function: none found
GPS_MONITOR_SIGMA_M = 1000.0  # the position R of the velocity-aided run: the fixes only monitored


def _decorrelated(spec, rows, ks):
    """The GPS spec with the white sigmas of ``ks`` inflated for the last iteration's lag-1
    correlation (module docstring, 2 c); a "decorrelate" row appended to ``rows``."""
    last = rows[-1]
    upd = {}
    for keys, rho in ((("sigma_h_m", "sigma_v_m"), last.get("lag1_corr_gps_pos")),
                      (("sigma_vel_mps",), last.get("lag1_corr_gps_vel"))):
        if rho is not None and math.isfinite(rho) and rho > 0:
            rho = min(rho, MAX_RHO)
            upd.update({k: getattr(spec, k) * math.sqrt((1 + rho) / (1 - rho)) for k in keys if k in ks})
    spec = dataclasses.replace(spec, **upd)
    rows.append({"step": "decorrelate", **{k: getattr(spec, k) for k in upd}})
    return spec


_GM_KEYS = ("gm_sigma_h_m", "gm_sigma_v_m", "gm_tau_s")


def _gps_terms(g0, spec, gm_why, base_w, white_why=None, gm_sd=None) -> pd.DataFrame:
    """The term table of :func:`gps_noise`: each GPS term before and after, identified or why not
    (``gm_why``: Gauss-Markov key -> why it is not claimed, :func:`_gm_claims`; ``white_why``:
    white-sigma key -> why it is not claimed, :func:`_white_claims`; ``gm_sd``: Gauss-Markov key ->
    its bootstrap relative 1-sigma)."""
    white_why, gm_sd = white_why or {}, gm_sd or {}
    why = {**gm_why, **white_why}
    return pd.DataFrame([
        {"term": k, "before": getattr(g0, k), "after": getattr(spec, k), "rel_sd": gm_sd.get(k, math.nan),
         "identified": k not in why,
         "reason": why[k] if k in why else
         (f"receiver white sigma from the structure function {base_w[k == 'sigma_v_m']:.4g} m; the filter's after the "
          "NIS matching" if k in ("sigma_h_m", "sigma_v_m") else
          f"bootstrap relative sd {gm_sd[k]:.2f} <= {MAX_REL_SD_CLAIM}" if k in gm_sd else "")}
        for k in ("sigma_h_m", "sigma_v_m", *_GM_KEYS, "sigma_vel_mps")
        if k != "sigma_vel_mps" or g0.velocity])


# a white sigma is claimed when the matched innovations of each of its axes have a lag-1
# autocorrelation rho with sqrt((1 + rho) / (1 - rho)) <= CLAIM_FACTOR, i.e. rho <= (F^2 - 1) / (F^2 + 1)
MAX_RHO_CLAIM = (CLAIM_FACTOR**2 - 1.0) / (CLAIM_FACTOR**2 + 1.0)  # 5 / 13 = 0.385
_WHITE_AXES = {"sigma_h_m": ("gps_pos", (0, 1)), "sigma_v_m": ("gps_pos", (2,)), "sigma_vel_mps": ("gps_vel", (0, 1, 2))}


def _white_claims(res, g0, spec, ks, decorrelate):
    """(GpsSpec, {key: why not claimed}): which matched white sigmas the log identifies. NIS
    matching finds the R that makes the mean innovation variance right; that R is the receiver's
    white noise only if the innovations are white (Mehra 1970: the innovations of the optimal
    filter are a white sequence; covariance matching, Mehra 1972, assumes it). When they are
    time-correlated (lag-1 autocorrelation rho), the variance a white R is matched to includes an
    error the model misses, and the white R that weighs the correlated fixes right is larger by
    sqrt((1 + rho) / (1 - rho)) (the equivalent sample size, von Storch & Zwiers 1999 Sec. 6.6.8;
    ``decorrelate``): the log bounds the sigma only to that factor. A key is claimed when that
    factor is within the claim tolerance ``CLAIM_FACTOR`` on each of its axes (the last matching
    run ``res``, per axis: north and east for sigma_h_m, down for sigma_v_m, the three for
    sigma_vel_mps); otherwise the run file's value is kept (with ``decorrelate`` the inflated value
    asked for is written, not claimed)."""
    why, keep = {}, {}
    for key, (sensor, axes) in _WHITE_AXES.items():
        if key not in ks or not (res.frames["innovations"].sensor == sensor).any():
            continue
        t, nu, _ = _innov(res, sensor, _POS if sensor == "gps_pos" else _VEL)
        rho = max(lag1_correlation(t, nu[:, j]) for j in axes)
        if not (rho > MAX_RHO_CLAIM):
            continue
        f = math.sqrt((1 + min(rho, MAX_RHO)) / (1 - min(rho, MAX_RHO)))
        what = (f"the decorrelated {getattr(spec, key):.4g} written (--decorrelate)" if decorrelate else
                f"the matched {getattr(spec, key):.4g}, the equivalent-sample-size one {f * getattr(spec, key):.4g}")
        why[key] = (f"the matched innovations are time-correlated (lag-1 autocorrelation {rho:.3g} > {MAX_RHO_CLAIM:.3g}): "
                    f"the white sigma is bounded only to a factor {f:.3g} ({what}), beyond {CLAIM_FACTOR:g}: not claimed"
                    + ("" if decorrelate else ", the run file's value kept"))
        if not decorrelate:
            keep[key] = getattr(g0, key)
    return dataclasses.replace(spec, **keep), why


GM_BOOT = 16  # synthetic logs of the GPS Gauss-Markov bootstrap (as allan.gm_bootstrap's)


def _axis_fits(t, nu, dt_nom):
    """The three axes' :func:`gm_structure_fit` of innovations ``nu`` (n x 3) at epochs ``t``, lags up
    to MAX_LAG_S (and a tenth of the epochs)."""
    max_lag = int(min(MAX_LAG_S / dt_nom, max(len(t) // 10, 3)))
    return [gm_structure_fit(*structure_function(nu[:, j], t, dt_nom, max_lag), dt_nom) for j in range(3)]


def _combine(fits):
    """(white h, white v, Gauss-Markov h, v, tau) of the north / east / down fits: the horizontal
    sigmas the RMS of north and east; a Gauss-Markov part only when both horizontal axes show one
    (a receiver's correlated error -- multipath, atmosphere, orbit -- shows on both; on one axis
    alone it is that channel's INS drift), its tau the geometric mean of the axes' that have one;
    (..., 0.0, 0.0, 0.0) without."""
    sw_h = math.sqrt(0.5 * (fits[0][0] ** 2 + fits[1][0] ** 2))
    sg_h = math.sqrt(0.5 * (fits[0][1] ** 2 + fits[1][1] ** 2))
    sw_v, sg_v = fits[2][0], fits[2][1]
    horiz = fits[0][2] is not None and fits[1][2] is not None
    taus = [f[2] for f in fits if f[2] is not None] if horiz else []
    if not taus:
        return sw_h, sw_v, 0.0, 0.0, 0.0
    return sw_h, sw_v, sg_h, sg_v, float(np.exp(np.mean(np.log(taus))))  # one time for the three axes


def synthetic_innovations(t, dt_nom, fit, rng):
    """One axis' series at the epochs ``t`` drawn from a structure-function model ``fit`` = (sigma_w,
    sigma_gm, tau, (q, a)) of :func:`gm_structure_fit`: white noise sigma_w, a first-order
    Gauss-Markov error of steady sigma sigma_gm and correlation time tau (the exact AR(1) of the
    nominal interval, phi = exp(-dt / tau), started in its steady state: Brown & Hwang 4th ed. Sec.
    2.9), a random walk of intensity q (m^2/s) and a constant rate sqrt(a) (m/s): the model whose
    D(m) is 2 sigma_w^2 + 2 sigma_gm^2 (1 - e^(-m dt / tau)) + q m dt + a (m dt)^2."""
    from scipy.signal import lfilter

    sw, sg, tau, (q, a) = fit
    k = np.rint((np.asarray(t, float) - t[0]) / dt_nom).astype(np.int64)
    n = int(k[-1]) + 1
    x = rng.standard_normal(n) * math.sqrt(q * dt_nom)
    x = np.cumsum(x) + math.sqrt(a) * dt_nom * np.arange(n)
    if sg > 0 and tau:
        phi = math.exp(-dt_nom / tau)
        e = rng.standard_normal(n) * sg * math.sqrt(1.0 - phi * phi)
        g, _ = lfilter([1.0], [1.0, -phi], e, zi=[phi * sg * rng.standard_normal()])
        x = x + g
    return x[k] + sw * rng.standard_normal(k.size)


def gps_gm_bootstrap(t, dt_nom, fits, rng, n_boot: int = GM_BOOT) -> dict:
    """Relative 1-sigma of the receiver's Gauss-Markov (sigma_h, sigma_v, tau) by parametric
    bootstrap (Efron & Tibshirani 1993 Ch. 6; as :func:`allan.gm_bootstrap` for the IMU): ``n_boot``
    synthetic innovation series of the three axes' fitted models at the log's epochs
    (:func:`synthetic_innovations`), each fitted and combined as the log was (:func:`_axis_fits`,
    :func:`_combine`). Returns {spec key: sd of the log of the estimate} (inf for a key whose value
    one synthetic log did not find: its Gauss-Markov part is then not identified) and "found", the
    number of synthetic logs that had one."""
    est = []
    for _ in range(n_boot):
        nu = np.column_stack([synthetic_innovations(t, dt_nom, f, rng) for f in fits])
        est.append(_combine(_axis_fits(t, nu, dt_nom))[2:])
    e = np.array(est)
    out = {"found": int(np.sum(e[:, 2] > 0))}
    for j, key in enumerate(_GM_KEYS):
        out[key] = float(np.std(np.log(e[:, j]), ddof=1)) if np.all(e[:, j] > 0) else math.inf
    return out


def _receiver_structure(res, g0, dt_nom, rows, rng):
    """Step (a)'s structure-function fit of the position innovations of the velocity-aided run
    ``res`` (None: no GPS velocity): (white h, white v, Gauss-Markov h, v, tau, {Gauss-Markov key:
    why not claimed}, {key: bootstrap relative 1-sigma}); the fits written into the last row of
    ``rows``. A Gauss-Markov part found is claimed per :func:`_gm_claims`."""
    if res is not None:
        t, nu, _ = _innov(res, "gps_pos", _POS)
        fits = _axis_fits(t, nu, dt_nom)
        for c, f in zip(_POS, fits):
            rows[-1].update({f"sf_sigma_w_{c}": f[0], f"sf_sigma_gm_{c}": f[1], f"sf_tau_{c[:-2]}_s": f[2]})
    else:
        fits = [(0.0, 0.0, None, (0.0, 0.0))] * 3
    sw_h, sw_v, sg_h, sg_v, tau = _combine(fits)
    if not tau:
        why = ("no GPS velocity in the log: the receiver's error is not separable from the free INS drift" if not g0.velocity
               else "no Gauss-Markov part on both horizontal axes of the innovations' structure function (white, or hidden "
               "by the INS drift" + (f"; the one on the down axis, tau {fits[2][2]:.3g} s, is taken as the INS vertical "
                                     "drift)" if fits[2][2] is not None else ")"))
        return sw_h, sw_v, 0.0, 0.0, 0.0, dict.fromkeys(_GM_KEYS, why), {}
    sd = gps_gm_bootstrap(t, dt_nom, fits, rng)
    rows[-1].update({f"boot_rel_sd_{k}": sd[k] for k in _GM_KEYS}, boot_found=sd["found"])
    return (sw_h, sw_v, *_gm_claims(g0, sg_h, sg_v, tau, sd))


def _gm_claims(g0, sg_h, sg_v, tau, sd):
    """(Gauss-Markov h, v, tau written, {key: why not claimed}, {key: relative 1-sigma}) of a
    Gauss-Markov part the structure function found, by the tuner's claim rule (its bootstrap
    relative 1-sigma at most MAX_REL_SD_CLAIM, so that the claim factor 1.5 is 2 sigma, as the
    IMU's Gauss-Markov terms): the horizontal sigma and tau together (a sigma means nothing without
    its correlation time), else the run file's three values are kept; the vertical sigma on its
    own, else the run file's is kept."""
    rel = {k: sd[k] for k in _GM_KEYS}
    why = {}
    found = f"found in {sd['found']} of {GM_BOOT} synthetic logs"
    bad = [k for k in ("gm_sigma_h_m", "gm_tau_s") if not rel[k] <= MAX_REL_SD_CLAIM]
    if bad:
        msg = ("bootstrap relative sd " + ", ".join(f"{k} {rel[k]:.2f}" for k in bad) + f" > {MAX_REL_SD_CLAIM} ({found}): "
               "the Gauss-Markov part is not identified to the claim factor; the run file's values kept")
        return g0.gm_sigma_h_m, g0.gm_sigma_v_m, g0.gm_tau_s, dict.fromkeys(_GM_KEYS, msg), rel
    if not rel["gm_sigma_v_m"] <= MAX_REL_SD_CLAIM:
        why["gm_sigma_v_m"] = (f"bootstrap relative sd {rel['gm_sigma_v_m']:.2f} > {MAX_REL_SD_CLAIM}" +
                               (" (no Gauss-Markov part on the down axis)" if sg_v == 0 else "") + ": the run file's value kept")
        sg_v = g0.gm_sigma_v_m
    return sg_h, sg_v, tau, why, rel


class _Matching:
    """Step (b) and (d) of :func:`gps_noise`: the NIS-matching runs of the GPS white sigmas and the
    ZUPT / ZARU sigmas (module docstring); ``match`` leaves the keys of ``fixed`` at their value."""

    def __init__(self, rf, imu_spec, gps_sec, pseudo, run, say, step="covariance_matching"):
        self.rf, self.imu_spec, self.gps_sec, self.pseudo, self.run, self.say = rf, imu_spec, gps_sec, pseudo, run, say
        self.step, self.floored, self.last_st = step, {}, {}

    def match(self, spec, zc, iterations, rows, fixed):
        """(GpsSpec, ZuptConfig, the last run's {key: mean nu^2 / S}, the last run); a row per run
        appended to ``rows``."""
        rf, imu_spec, gps_sec, pseudo, run, say = self.rf, self.imu_spec, self.gps_sec, self.pseudo, self.run, self.say
        g0, hist, floored, last_st = rf.gps_spec, {}, self.floored, self.last_st
        for it in range(max(iterations, 1)):
            rf_it = dataclasses.replace(rf, imu_spec=imu_spec, gps_spec=spec, gps=gps_sec)
            if zc is not None:
                rf_it = dataclasses.replace(rf_it, filter=dataclasses.replace(rf.filter, zupt=zc))
            res = run(rf_it)
            say(f"GPS{' + ZUPT' if pseudo else ''}: covariance matching {it + 1}")
            _, nu, sd = _innov(res, "gps_pos", _POS)
            kp = np.nanmean(nu**2 / sd**2, axis=0)
            inn = res.frames["innovations"]
            row = {"step": self.step, "iteration": it + 1, "sigma_h_m": spec.sigma_h_m,
                   "sigma_v_m": spec.sigma_v_m, "k_north": kp[0], "k_east": kp[1], "k_down": kp[2],
                   "nis_gps_pos": float(inn.nis[inn.sensor == "gps_pos"].mean()),
                   "lag1_corr_gps_pos": lag1_correlation(*_innov(res, "gps_pos", _POS)[:2])}
            ks = {k: v for k, v in {"sigma_h_m": 0.5 * (kp[0] + kp[1]), "sigma_v_m": kp[2]}.items() if k not in fixed}
            if g0.velocity and (inn.sensor == "gps_vel").any():
                _, nv, sv = _innov(res, "gps_vel", _VEL)
                kv = float(np.nanmean(nv**2 / sv**2))
                if "sigma_vel_mps" not in fixed:
                    ks["sigma_vel_mps"] = kv
                row.update(sigma_vel_mps=spec.sigma_vel_mps, k_vel=kv,
                           nis_gps_vel=float(inn.nis[inn.sensor == "gps_vel"].mean()),
                           lag1_corr_gps_vel=lag1_correlation(*_innov(res, "gps_vel", _VEL)[:2]))
            kz = {}  # (d) the ZUPT / ZARU sigma of this run, matched by the same ratio step
            for sensor in pseudo:
                sig = _pseudo_sigma(zc, imu_spec, sensor)
                st = pseudo_stats(res, sensor, sig * sig)
                last_st[sensor] = st
                if st is None:
                    continue
                row.update({f"{_PSEUDO[sensor]}": getattr(zc, _PSEUDO[sensor]), f"k_{sensor}": st["k"],
                            f"r_hat_{sensor}": st["r_hat"], f"n_{sensor}": st["n"], f"lag1_corr_{sensor}": st["rho"]})
                # a floored sigma whose NIS is still low cannot move: it leaves the convergence test
                if not (floored.get(sensor) and st["k"] < 1.0):
                    kz[sensor] = st["k"]
            rows.append(row)
            if max((abs(k - 1.0) for k in (*ks.values(), *kz.values())), default=0.0) < CONVERGED:
                break
            spec = dataclasses.replace(spec, **{key: _secant(hist.setdefault(key, []), getattr(spec, key), k)
                                                for key, k in ks.items()})
            for sensor, k in kz.items():
                sig = _secant(hist.setdefault(sensor, []), _pseudo_sigma(zc, imu_spec, sensor), k)
                zc, floored[sensor] = _with_pseudo_sigma(zc, imu_spec, sensor, sig)
        return spec, zc, ks, res


def gps_noise(rf, imu_spec, iterations: int = 6, run=None, progress=None, decorrelate: bool = False,
              zupt_mehra: bool = False, seed: int = 0):
    """Tuned GpsSpec, the iteration table, the term table, the tuned ZuptConfig (None when ZUPT is
    off) and its term table (module docstring, step 2, d: matched in the same runs as the GPS
    sigmas). ``run(rf)`` runs the filter (default :func:`recorded.run_logs`); ``seed``: the Gauss-Markov
    bootstrap's random stream (:func:`gps_gm_bootstrap`; its own, ``default_rng([seed, 23])``, so that the
    IMU bootstrap's draws are not shifted)."""
    from .recorded import run_logs

    run = run or (lambda r: run_logs(r, output_rate_hz=1.0))
    say = progress or (lambda *a: None)
    g0 = rf.gps_spec
    dt_nom = 1.0 / g0.rate_hz
    filt = dataclasses.replace(rf.filter, gps_error_states=False)
    gps_sec = dataclasses.replace(rf.gps, sd="spec")
    r_vel = g0.sigma_vel_mps**2
    rows = []
    # (a) the receiver's error structure: position fixes monitored only (R = 1 km^2), the INS aided by
    # the GPS velocity; the innovations are then the receiver error plus the slow INS drift (without
    # GPS velocity the INS would be free: (a) is skipped, (b) starts from the run file's sigmas)
    for it in range(iterations if g0.velocity else 0):
        spec_m = dataclasses.replace(g0, sigma_h_m=GPS_MONITOR_SIGMA_M, sigma_v_m=GPS_MONITOR_SIGMA_M, gm_sigma_h_m=0.0,
                                     gm_sigma_v_m=0.0, gm_tau_s=0.0, sigma_vel_mps=math.sqrt(r_vel))
        res = run(dataclasses.replace(rf, imu_spec=imu_spec, gps_spec=spec_m, filter=filt, gps=gps_sec))
        say(f"GPS: velocity-aided run {it + 1}")
        row = {"step": "velocity_aided", "iteration": it + 1, "r_used_vel_mps2": r_vel}
        if g0.velocity and (res.frames["innovations"].sensor == "gps_vel").any():
            rv = _matched(res, "gps_vel", _VEL, [r_vel] * 3)
            row.update({f"r_hat_{c}2": v for c, v in zip(_VEL, rv)})
            r_vel = _damped(float(np.max(rv)), r_vel)  # one sigma for the three axes: the largest
        rows.append(row)
    sw_h, sw_v, sg_h, sg_v, tau, gm_why, gm_sd = _receiver_structure(res if g0.velocity else None, g0, dt_nom, rows,
                                                                      np.random.default_rng([seed, 23]))
    base_w = (sw_h, sw_v)
    # the matching starts from the structure function's white sigma, or from the run file's when the
    # structure function has none (the INS drift between the epochs hides the receiver's white noise)
    spec = dataclasses.replace(g0, sigma_h_m=sw_h if sw_h > MIN_WHITE_M else g0.sigma_h_m,
                               sigma_v_m=sw_v if sw_v > MIN_WHITE_M else g0.sigma_v_m, gm_sigma_h_m=sg_h,
                               gm_sigma_v_m=sg_v, gm_tau_s=tau, sigma_vel_mps=math.sqrt(r_vel))
    # (b) the white R the whole model needs beyond the receiver's (unmodelled INS errors, the real
    # log's vibration and time-correlated INS error between fixes): each axis' white variance scaled
    # by its mean normalized innovation squared nu_i^2 / S_ii until it is 1 (the NIS-matching scale
    # of adaptive filtering, Mohamed & Schwarz 1999 Sec. 3; Mehra 1972's covariance matching in ratio
    # form: at the fixed point mean(nu^2) = mean(S), R_hat = mean(nu^2) - H P- H^T). The ratio step
    # is monotone (S grows less than R), so it converges without the sign problems of the difference.
    z0 = rf.filter.zupt
    zc = z0 if z0.enabled else None
    pseudo = [x for x in ("zupt", "zaru") if zc is not None and (x == "zupt" or zc.angular_rate)]
    m = _Matching(rf, imu_spec, gps_sec, pseudo, run, say)
    spec, zc, ks, res = m.match(spec, zc, iterations, rows, set())
    if decorrelate:  # white R of correlated innovations: the equivalent sample size (module docstring, 2 c)
        spec = _decorrelated(spec, rows, ks)
    spec, white_why = _white_claims(res, g0, spec, ks, decorrelate)
    if white_why and not decorrelate:  # matched again with the keys not claimed held at the run file's values
        m = _Matching(rf, imu_spec, gps_sec, pseudo, run, say, step="covariance_matching_prior_kept")
        spec, zc, ks, res = m.match(spec, z0 if z0.enabled else None, iterations, rows, set(white_why))
        spec, more = _white_claims(res, g0, spec, ks, decorrelate)
        white_why.update(more)
    floored, last_st = m.floored, m.last_st
    terms = _gps_terms(g0, spec, gm_why, base_w, white_why, gm_sd)
    zc, mehra = _zupt_mehra(zc, last_st.get("zupt"), floored) if zupt_mehra else (zc, "")
    zc, zterms = _pseudo_terms(z0, zc, pseudo, last_st, floored, imu_spec)
    if mehra and not zterms.empty:
        zterms.loc[(zterms.sensor == "zupt") & zterms.identified.astype(bool), "reason"] = mehra
    return spec, pd.DataFrame(rows), terms, zc, zterms


def _zupt_mehra(zc, st, floored):
    """The ZUPT sigma written: Mehra's covariance-matching estimate of the last matching run,
    sqrt(R_hat), R_hat = mean(nu^2) - mean(H P- H^T) (Mehra 1972; Mohamed & Schwarz 1999 Sec. 3),
    when it is positive; otherwise the ratio step's sigma (or its floor) stays. (ZuptConfig, the
    note for the term table or ""; ``floored`` updated.) Why not the ratio step's fixed point,
    mean(nu^2 / S) = 1: it weighs each update by 1 / S, so the updates where the INS is most
    certain decide it, and when the INS model's velocity noise between the updates is off (on a
    swaying vehicle the Allan VRW takes in part of the sway's -1 slope) it lands far from the
    R that makes the mean innovation variance match: measured on examples/make_tune_log.py
    --sway-mps 3e-4, 1.27e-4 m/s (ratio) against 3.21e-4 (Mehra; the sway 3.0e-4), and the
    tuned filter's Monte Carlo ANEES 21.2 against 8.67 (band 6.57-11.81; docs/tuning.md)."""
    if zc is None or st is None or not (st["r_hat"] > 0):
        return zc, ""
    sd = math.sqrt(st["r_hat"])
    if sd <= MIN_ZUPT_SD_MPS:
        return zc, ""
    floored["zupt"] = False
    note = (f"Mehra's R_hat of the last matching run, sqrt {sd:.4g} m/s (the ratio step's sigma "
            f"{zc.velocity_sd_mps:.4g} m/s, mean NIS / dim {st['k']:.3g} there)")
    return dataclasses.replace(zc, velocity_sd_mps=sd), note


def _pseudo_terms(z0, zc, pseudo, last_st, floored, imu_spec):
    """The tuned ZuptConfig (each sigma claimed, or floored, or the run file's kept) and its term
    table (key, before, after, n updates, n_eff, relative 1-sigma of the mean NIS, identified, reason),
    from the last matching run's statistics. A floored ZARU's reason names the R's fixed part
    ARW^2 / window_s: Mehra's R_hat can be positive and still below it (the window-mean rates at
    rest quieter than the Allan ARW's white noise says), a floor all the same."""
    if zc is None:
        return None, pd.DataFrame(columns=["key", "before", "after", "identified", "reason"])
    rows, keep = [], {}
    for sensor in pseudo:
        key, st = _PSEUDO[sensor], last_st.get(sensor)
        ok, rel = pseudo_claimed(st)
        row = {"key": key, "sensor": sensor, "before": getattr(z0, key), "after": getattr(zc, key),
               "n_updates": st["n"] if st else 0, "n_eff": st["n_eff"] if st else 0.0, "rel_sd_nis": rel,
               "r_hat_last": st["r_hat"] if st else math.nan, "identified": ok, "reason": ""}
        if not ok:
            keep[key] = getattr(z0, key)
            row.update(after=getattr(z0, key), reason=(
                f"{row['n_updates']} updates, {row['n_eff']:.1f} independent (lag-1 autocorrelation), relative sd of the "
                f"mean NIS {rel:.2f} > {MAX_REL_SD_CLAIM} (chi-square's, or the NIS values' own spread when wider: "
                f"coefficient of variation {st['cv'] if st and st.get('cv') is not None else math.nan:.3g}): too few "
                f"{sensor.upper()} epochs or a few outlying ones decide the mean, the run file's value kept"))
        elif floored.get(sensor) and st["k"] < 1.0 - CONVERGED:
            white = _zaru_white(zc, imu_spec) if sensor == "zaru" else 0.0
            what = ("H P- H^T alone" if sensor == "zupt" or st["r_hat"] <= 0 else
                    f"H P- H^T plus the R's fixed part ARW^2 / window_s = {white:.3g} (rad/s)^2 (the window-mean rates "
                    "are quieter than the Allan ARW's white noise)")
            row.update(identified=False, reason=(
                f"floored: the innovations are smaller than {what} (Mehra R_hat {st['r_hat']:.3g}, mean NIS / dim "
                f"{st['k']:.3g} at the floor): no R brings the NIS to its band; the floor is written, not claimed"))
        rows.append(row)
    return dataclasses.replace(zc, **keep), pd.DataFrame(rows)


# ---------------------------------------------------------------------------------------------- table


def _band_of_mean(dof_sum: float, m: int):
    """95 % band of the mean of m chi-square values with dof_sum degrees of freedom in all
    (:func:`irsfusion.evaluation.chi2_mean_band`); NaN without values."""
    from .evaluation import chi2_mean_band

    if m == 0:
        return math.nan, math.nan
    return chi2_mean_band(dof_sum, m)


def consistency_table(runs: dict) -> pd.DataFrame:
    """Rows (run, quantity, sensor, value, band_lo, band_hi, inside) for each run (label -> RunResult):
    mean NEES (9 states, with truth), mean NIS per sensor (every update, gated ones included)
    with the band of its mean, the GPS innovations' lag-1 autocorrelation, horizontal / vertical /
    heading RMS (with truth)."""
    rows = []
    for label, res in runs.items():
        s = res.summary["aided"] or {}
        if s.get("nees_mean") is not None:
            lo, hi = s["nees_bounds95"]
            rows.append((label, "nees_mean", "", s["nees_mean"], lo, hi))
        inn = res.frames["innovations"]
        for sensor, g in inn.groupby("sensor", sort=False):
            lo, hi = _band_of_mean(float(g.dim.sum()), len(g))
            rows.append((label, "nis_mean", sensor, float(g.nis.mean()), lo, hi))
        for sensor, cols in (("gps_pos", _POS), ("gps_vel", _VEL)):
            if (inn.sensor == sensor).any():  # whiteness (Mehra 1970): the lag-1 autocorrelation, 0 if optimal
                rows.append((label, "innov_lag1_corr", sensor, lag1_correlation(*_innov(res, sensor, cols)[:2]),
                             math.nan, math.nan))
        comp = (res.summary.get("components") or {}).get("aided")
        if comp:
            rows.append((label, "horizontal_rms_m", "", s["horizontal_error_m"]["rms"], math.nan, math.nan))
            rows.append((label, "vertical_rms_m", "", s["vertical_error_m"]["rms"], math.nan, math.nan))
            yaw = comp["yaw_deg"]["rms"]
            if yaw is not None and math.isfinite(yaw):  # a truth log without attitude has none
                rows.append((label, "heading_rms_deg", "", yaw, math.nan, math.nan))
    df = pd.DataFrame(rows, columns=["run", "quantity", "sensor", "value", "band_lo", "band_hi"])
    df["inside"] = np.where(df.band_lo.notna(), (df.value >= df.band_lo) & (df.value <= df.band_hi), np.nan)
    return _not_worse(df)


def _not_worse(df):
    """``df`` with the column ``after_not_worse``: on the "after" rows of the accuracy figures (the
    RMS rows, with truth), whether the tuned run's figure is at most the run file's; NaN elsewhere."""
    acc = df.quantity.str.endswith("_rms_m") | df.quantity.str.endswith("_rms_deg")
    before = df[(df.run == "before") & acc].set_index("quantity").value
    ref = df.quantity.map(before)
    df["after_not_worse"] = np.where((df.run == "after") & acc & ref.notna(), df.value <= ref, np.nan)
    return df


# ---------------------------------------------------------------------------------------------- files


def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, tuple):
        return "[" + ", ".join(repr(float(x)) for x in v) + "]"
    if isinstance(v, float):
        return repr(v)  # the shortest form that reads back to the same double, always with a point
    return repr(v)


def spec_toml(spec, table: str, header: str) -> str:
    """The TOML text of a spec (the models/*.toml layout: name, source, one table of unit-suffixed
    keys; an ImuSpec writes only its non-zero keys)."""
    lines = [f"# {ln}" if ln else "#" for ln in header.splitlines()]
    lines += [f'name = "{spec.name}"', f'source = "{spec.source}"', "", f"[{table}]"]
    for f in dataclasses.fields(spec):
        if f.name in ("name", "source"):
            continue
        v = getattr(spec, f.name)
        if table == "imu" and (v == f.default):
            continue
        val = _toml_value(float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else v)
        lines.append(f"{f.name} = {val}")
    return "\n".join(lines) + "\n"


def write_specs(result: TuneResult, out_dir) -> list[Path]:
    """imu_tuned.toml, gps_tuned.toml and the tables (CSV) into out_dir."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    src = "irsfusion tune: Allan deviation of the log's still periods (IEEE Std 952-1997 Annex C)"
    imu_hdr = (f"Tuned by irsfusion tune from {result.before['runfile']}.\nStill periods used (s): "
               + ", ".join(f"{a:.6g}-{b:.6g}" for a, b in result.still_periods)
               + "\nTerms not identified keep the run file's value (imu_terms.csv says why).")
    gps_hdr = (f"Tuned by irsfusion tune from {result.before['runfile']}: the receiver's white and Gauss-Markov\n"
               "error from the structure function of the innovations of a velocity-aided run, then the white sigmas\n"
               "matched to the innovations (NIS / covariance matching, Mehra 1972; gps_iterations.csv, gps_terms.csv).")
    paths = []
    gsrc = "irsfusion tune: innovation structure function, NIS matching"
    if result.em_end is not None:  # tune --em: the claimed EM terms, the run file's values for the others
        src = gsrc = "irsfusion tune --em: EM with the RTS smoother (claimed terms only; em_terms.csv)"
        imu_hdr = gps_hdr = (f"Tuned by irsfusion tune --em from {result.before['runfile']}: EM of the process noise and "
                             "the GPS white sigmas\nwith the RTS smoother; terms not claimed keep the run file's value "
                             "(em_terms.csv says why).")
    for name, spec, table, hdr in (("imu_tuned.toml", dataclasses.replace(result.imu_spec, source=src), "imu", imu_hdr),
                                   ("gps_tuned.toml", dataclasses.replace(result.gps_spec, source=gsrc), "gps", gps_hdr)):
        p = out / name
        p.write_text(spec_toml(spec, table, hdr))
        paths.append(p)
    if result.em_end is not None:  # the EM end point, every term whether claimed or not: for study, not to run with
        for name, spec, table in (("imu_em_end.toml", result.em_end[0], "imu"), ("gps_em_end.toml", result.em_end[1], "gps")):
            p = out / name
            p.write_text(spec_toml(spec, table, f"NOT claimed: the EM end point of irsfusion tune --em from "
                                   f"{result.before['runfile']},\nevery term whether the log identifies it or not "
                                   "(em_terms.csv says which it does)."))
            paths.append(p)
    if result.zupt is not None or result.bias_gm_states:  # run-file keys (ZUPT / ZARU sigmas, the bias model): a fragment
        p = out / "filter_tuned.toml"
        p.write_text(filter_fragment(result))
        paths.append(p)
    for name, df in result.tables.items():
        if name == "allan":
            df = df.assign(sigma=df.sigma_si)  # SI (rad/s, m/s^2) as computed
        p = out / f"{name}.csv"
        df.to_csv(p, index=False)
        paths.append(p)
    return paths


def filter_fragment(result: TuneResult) -> str:
    """The run-file fragment of the tuned [filter.zupt] sigmas (copy its keys into the run file's
    [filter.zupt], or give it to examples/rtkexplorer_protocol.py --filter-toml); each key's line
    says whether it was claimed. With ``result.bias_gm_states`` (``tune(..., bias_gm_states=True)``)
    also ``[filter] bias_gm_states = true``: the tuned runs carried the Gauss-Markov bias drift as states."""
    lines = [f"# Tuned by irsfusion tune from {result.before['runfile']}: the ZUPT / ZARU sigmas matched to their",
             "# innovations (NIS / covariance matching, Mehra 1972) in the GPS matching runs (gps_iterations.csv,",
             "# zupt_terms.csv). A run-file fragment: copy these keys into the run file's [filter.zupt].", ""]
    if result.bias_gm_states:
        it = result.tables["imu_terms"]
        claimed = set(it[(it.axis == "xyz") & it.identified.astype(bool)].key)
        lines += ["[filter]", "bias_gm_states = true  # the tuned runs' bias model, imu_tuned.toml's " + ", ".join(
            f"{k} {_toml_value(float(getattr(result.imu_spec, k)))} ({'claimed' if k in claimed else 'not claimed'})"
            for k in ("gyro_bias_gm_sigma_dph", "gyro_bias_gm_tau_s", "accel_bias_gm_sigma_ug", "accel_bias_gm_tau_s")),
                  ""]
    lines.append("[filter.zupt]")
    for r in result.tables["zupt_terms"].itertuples():
        lines.append(f"{r.key} = {_toml_value(float(r.after))}  # "
                     + (f"claimed: {r.n_updates} updates, mean NIS +-{100 * r.rel_sd_nis:.0f} %" if r.identified
                        else r.reason.split(":")[0] + " (" + ("the run file's" if r.after == r.before else "floor") + ")"))
    return "\n".join(lines) + "\n"


def apply_filter_fragment(rf, path):
    """The run file ``rf`` with the [filter.zupt] keys of a fragment (``filter_tuned.toml``) replacing
    its own; an unknown key or a bad value raises ConfigError naming the file and key."""
    from .config import ConfigError, from_mapping, load_toml
    from .measurements.zupt import ZuptConfig

    data = load_toml(path)
    extra = sorted(set(data) - {"filter"}) or sorted(set(data.get("filter", {})) - {"zupt", "bias_gm_states"})
    if extra or "zupt" not in data.get("filter", {}):
        raise ConfigError(f"{path}: a filter fragment holds [filter.zupt] (and [filter] bias_gm_states) only"
                          + (f" (found {extra[0]!r})" if extra else " (no [filter.zupt] table)"))
    merged = {**dataclasses.asdict(rf.filter.zupt), **data["filter"]["zupt"]}
    zc = from_mapping(ZuptConfig, merged, path, "filter.zupt")
    filt = dataclasses.replace(rf.filter, zupt=zc)
    if "bias_gm_states" in data["filter"]:
        v = data["filter"]["bias_gm_states"]
        if not isinstance(v, bool):
            raise ConfigError(f"{path}: filter.bias_gm_states: expected true or false, got {v!r}")
        filt = dataclasses.replace(filt, bias_gm_states=v)
    return dataclasses.replace(rf, filter=filt)


# ---------------------------------------------------------------------------------------------- tune


def tune(runfile, iterations: int = 6, seed: int = 0, progress=None, decorrelate: bool = False,
         bias_gm_states: bool | None = None, zupt_mehra: bool = False, em: bool = False,
         em_iterations: int = 40) -> TuneResult:
    """Identify the IMU and GPS noise of a run file's logs, run the filter with the run file's
    specs and with the tuned ones, and compare (module docstring). Raises ConfigError / LogError
    on bad input like :func:`recorded.run_logs`, ValueError when the log has no still period.
    ``seed``: the bootstrap's random stream (the same seed, the same result); ``decorrelate``: the
    GPS white variances inflated for the innovations' time correlation (module docstring, 2 c);
    ``bias_gm_states``: the GPS matching runs and the tuned run carry the tuned spec's Gauss-Markov
    bias drift (sigma and correlation time from the Allan deviation) as states of their own
    ([filter] bias_gm_states; None: the run file's setting; the "before" run keeps the run file's);
    ``zupt_mehra``: the ZUPT sigma from Mehra's R_hat of the last matching run (:func:`_zupt_mehra`;
    off: the ratio step's, as before); ``em``: the IMU process noise (VRW, ARW, bias random walks) and the
    GPS white sigmas by EM with the RTS smoother from the run file's spec instead of steps 1-2
    (:mod:`irsfusion.emtune`, at most ``em_iterations``; the Allan table is still computed, for
    reference; the [filter.zupt] sigmas stay the run file's), each written only when claimed."""
    from .recorded import load_runfile, run_logs
    from .recorded.inputs import load_inputs

    say = progress or (lambda *a: None)
    rf0 = runfile if not isinstance(runfile, (str, Path)) else load_runfile(runfile)
    gm = rf0.filter.bias_gm_states if bias_gm_states is None else bool(bias_gm_states)
    rf = dataclasses.replace(rf0, filter=dataclasses.replace(rf0.filter, bias_gm_states=gm))
    say("loading the logs")
    inp = load_inputs(rf, None)
    periods = still_periods(rf, inp.whole, inp.gps)
    if not periods:
        raise ValueError(f"{rf.path}: no still period of at least {MIN_STILL_S:g} s in the IMU log (the Allan "
                         "deviation needs one; give [initial] alignment = [t0, t1] or ZUPT thresholds)")
    say(f"Allan deviation over {len(periods)} still period(s), {sum(b - a for a, b in periods):.0f} s")
    curves, terms, lengths = imu_terms(inp.whole, periods)
    imu_spec, imu_table = tuned_imu_spec(rf.imu_spec, terms, lengths, float(inp.whole.nominal_dt),
                                         np.random.default_rng(seed))
    imu_spec = dataclasses.replace(imu_spec, name=f"{rf.imu_spec.name}_tuned")
    run = lambda r: run_logs(r, output_rate_hz=1.0)  # noqa: E731 (the statistics use every sample anyway)
    extra = {}
    if em:
        say("EM of the process and GPS noise with the RTS smoother")
        imu_spec, gps_spec, iters, gps_table, zupt, zupt_table, extra = _em_specs(rf, em_iterations, say)
    else:
        say("GPS noise from the innovations")
        gps_spec, iters, gps_table, zupt, zupt_table = gps_noise(rf, imu_spec, iterations, run=run, progress=say,
                                                                 decorrelate=decorrelate, zupt_mehra=zupt_mehra, seed=seed)
    gps_spec = dataclasses.replace(gps_spec, name=f"{rf.gps_spec.name}_tuned")
    say("the run file's specs and the tuned ones")
    before = run(rf0)
    tuned_rf = dataclasses.replace(rf, imu_spec=imu_spec, gps_spec=gps_spec, gps=dataclasses.replace(rf.gps, sd="spec"))
    if zupt is not None:
        tuned_rf = dataclasses.replace(tuned_rf, filter=dataclasses.replace(rf.filter, zupt=zupt))
    after = run(tuned_rf)
    table = consistency_table({"before": before, "after": after})
    em_end = extra.pop("_em_end", None)
    tables = {"table": table, "imu_terms": imu_table, "gps_terms": gps_table, "gps_iterations": iters, "allan": curves,
              "zupt_terms": zupt_table, **extra}
    return TuneResult(imu_spec, gps_spec, tuple(periods), tables, before.summary, after.summary, zupt, gm, em_end)


def _em_specs(rf, em_iterations, say):
    """``tune(..., em=True)``: (imu_spec, gps_spec, empty GPS iteration / term tables, zupt None, empty
    zupt table, {"em_terms", "em_iterations"}) from :func:`irsfusion.emtune.em_noise` (the claimed terms
    only; the others keep the run file's values)."""
    from .emtune import em_noise

    fit = em_noise(rf, iterations=em_iterations, progress=say)
    imu = dataclasses.replace(fit.imu_spec, name=f"{rf.imu_spec.name}_tuned")
    empty = pd.DataFrame(columns=["term", "before", "after", "identified", "reason"])
    zempty = pd.DataFrame(columns=["key", "before", "after", "identified", "reason"])
    return imu, fit.gps_spec, pd.DataFrame(), empty, None, zempty, {"em_terms": fit.terms,
                                                                     "em_iterations": fit.iterations,
                                                                     "_em_end": (fit.end_imu_spec, fit.end_gps_spec)}


def console_lines(result: TuneResult) -> list[str]:
    """The console summary of ``irsfusion tune``: the still periods, each spec term before -> after
    (or why it was not identified), and the before / after table."""
    out = ["still periods used for the Allan deviation: " + ", ".join(
        f"{a:.6g}-{b:.6g} s" for a, b in result.still_periods) + f" ({sum(b - a for a, b in result.still_periods):.0f} s)"]
    it = result.tables["imu_terms"]
    for r in it[it.axis == "xyz"].itertuples():
        mark = f"+-{100 * r.rel_sd:.0f} %" if r.identified and math.isfinite(r.rel_sd) else "not identified"
        out.append(f"  {r.key:<26s} {r.before:>12.6g} -> {r.value:<12.6g} {mark}" + (f": {r.reason}" if r.reason else ""))
    for r in result.tables["gps_terms"].itertuples():
        sd = getattr(r, "rel_sd", math.nan)  # the Gauss-Markov terms' bootstrap relative 1-sigma
        out.append(f"  {r.term:<26s} {r.before:>12.6g} -> {r.after:<12.6g} "
                   + (("" if not math.isfinite(sd) else f"+-{100 * sd:.0f} %") if r.identified else "not identified")
                   + (f": {r.reason}" if r.reason and not r.identified else ""))
    for r in result.tables.get("em_terms", pd.DataFrame()).itertuples():
        out.append(f"  {r.key:<26s} {r.before:>12.6g} -> {r.em_value:<12.6g} EM, "
                   + (f"+-{100 * r.rel_sd:.0f} %" if r.identified else f"not claimed: {r.reason}"))
    for r in result.tables.get("zupt_terms", pd.DataFrame()).itertuples():
        out.append(f"  {r.key:<26s} {r.before:>12.6g} -> {r.after:<12.6g} "
                   + (f"{r.n_updates} updates, mean NIS +-{100 * r.rel_sd_nis:.0f} %" if r.identified else "not claimed")
                   + (f": {r.reason}" if r.reason else "") + " [filter.zupt]")
    out.append(f"{'run':<7s} {'quantity':<18s} {'sensor':<8s} {'value':>10s}  95 % band")
    for r in result.table.itertuples():
        band = f"{r.band_lo:.3f}-{r.band_hi:.3f} {'inside' if r.inside == 1 else 'OUTSIDE'}" if math.isfinite(r.band_lo) else ""
        if getattr(r, "after_not_worse", math.nan) in (0, 1):
            band = "not worse than before" if r.after_not_worse == 1 else "WORSE than before"
        out.append(f"{r.run:<7s} {r.quantity:<18s} {r.sensor:<8s} {r.value:>10.4g}  {band}")
    return out
