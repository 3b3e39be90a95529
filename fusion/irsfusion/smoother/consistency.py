"""Is the smoother (and the forward filter) to be trusted on this run? The ``"smoother_consistency"``
block of summary.json (``compare --smooth``, ``run --smooth``): the forward and the smoothed NEES
next to their chi-square band, a verdict per part, whether the sigmas are to be trusted, the
forward and smoothed accuracy side by side, and on a recorded log the forward NIS per sensor.

The band. The NEES of one run is a time series whose epochs are not independent (the errors of an
aided INS are correlated over tens of seconds), so the band of the mean of m independent
chi-square(dof) values (Bar-Shalom et al. 2001, Sec. 5.4.2; :func:`irsfusion.evaluation.nees_bounds`)
is far too narrow for a time average: it is taken over the effective number of independent epochs
m_eff = m / tau, tau = 1 + 2 sum_k rho_k the integrated autocorrelation time of the NEES series
(Sokal 1997, Sec. 3; the sum stops at the first lag whose autocorrelation is not positive, Geyer
1992 "initial positive sequence"), the lags taken inside the series' contiguous stretches only
(a gap longer than 1.5 median intervals starts a new stretch). A part is "consistent" when its
time-mean NEES lies inside the 95 % band, "overconfident" above it (the errors larger than the
sigmas say: the sigmas are NOT to be trusted, ``sigmas_trusted`` false), "conservative" below it
(sigmas larger than the errors: safe as bounds, not accurate; ``inside_band`` false).

What is scored. With an independent truth (simulated runs, a reference log that is not the GNSS
input): the NEES at the NEES epochs (GPS epochs; knot rows of the smoother, where its correction
is exact), the 9 states and each part. When the truth is the GNSS input itself (the RTK fixes of
the shared rtkexplorer logs: :func:`truth_is_gnss`) the NEES at the fixes the filter used is no
consistency test (the estimate was pulled to that very "truth"); there the NEES is formed only at
the output rows inside the GNSS outages (the withheld fixes), per axis with the diagonal sigmas
(sum (e_i / sigma_i)^2: expectation dof whatever the correlations, so the band of the mean applies;
sigma_i^2 = P_ii + the withheld fix's own reported variance, the reference's noise),
and the forward filter's innovations (NIS against chi-square(dim), same band rule) stand for the
rest of the run."""

from __future__ import annotations

import math

import numpy as np

from ..evaluation import chi2_mean_band, nees_bounds

__all__ = ["PARTS", "effective_count", "nees_check", "nis_check", "diagonal_nees", "truth_is_gnss", "accuracy_entry",
           "consistency_block", "trust_lines"]

PARTS = (("nees", 9, "9 states"), ("nees_pos", 3, "position"), ("nees_vel", 3, "velocity"), ("nees_att", 3, "attitude"))
GAP_FACTOR = 1.5  # a gap longer than this many median intervals starts a new stretch of the series
BASIS_TRUTH = "truth at the NEES epochs (GPS epochs)"
BASIS_WITHHELD = ("withheld GNSS epochs only (the truth is the GNSS input): output rows inside the GNSS outages, "
                  "diagonal sigmas combined with the withheld fix's own reported sigma; the forward NIS for the rest "
                  "of the run")
BASIS_NONE = ("not evaluated: the truth is the GNSS input and no GNSS was withheld (use --gps-outages); "
              "the forward NIS only")
BAND_RULE = ("95 % chi-square band of the time-mean NEES over the effective number of independent epochs "
             "m / tau (tau: integrated autocorrelation time of the series)")


def _stretches(t):
    """Start indices of the contiguous stretches of the sample times t (a gap > GAP_FACTOR x the
    median interval breaks a stretch), with len(t) appended."""
    t = np.asarray(t, float)
    if len(t) < 2:
        return np.array([0, len(t)])
    d = np.diff(t)
    med = float(np.median(d))
    cut = np.flatnonzero(d > GAP_FACTOR * med) + 1 if med > 0 else np.zeros(0, int)
    return np.concatenate([[0], cut, [len(t)]])


def effective_count(x, t) -> float:
    """m / tau for the series x at times t (NaN-free): tau = 1 + 2 sum_{k>=1} rho_k, summed while
    rho_k > 0 (Sokal 1997; Geyer 1992), rho_k pooled over the pairs k apart inside one stretch
    (:func:`_stretches`); in [1, m]; 0 for an empty series."""
    x = np.asarray(x, float)
    m = len(x)
    if m < 3:
        return float(m)
    edges = _stretches(t)
    xc = x - x.mean()
    var = float(np.mean(xc * xc))
    if var <= 0:
        return float(m)
    num, cnt = np.zeros(m), np.zeros(m)
    for a, b in zip(edges[:-1], edges[1:]):  # the lagged products inside each stretch, by FFT (Wiener-Khinchin)
        n = b - a
        f = np.fft.rfft(xc[a:b], 2 * n)
        num[:n] += np.fft.irfft(f * np.conj(f), 2 * n)[:n]
        cnt[:n] += np.arange(n, 0, -1)
    with np.errstate(invalid="ignore", divide="ignore"):
        rho = np.where(cnt > 0, num / np.maximum(cnt, 1) / var, 0.0)
    stop = np.flatnonzero(rho[1:] <= 0)
    k_end = int(stop[0]) + 1 if stop.size else m
    tau = 1.0 + 2.0 * float(rho[1:k_end].sum())
    return float(min(max(m / tau, 1.0), m))


def _verdict(mean, lo, hi) -> str:
    if mean is None:
        return "not evaluated"
    return "overconfident" if mean > hi else ("conservative" if mean < lo else "consistent")


def nees_check(nees, t) -> dict:
    """Per part of a NEES series (m, 4: 9 states, position, velocity, attitude; NaN where not
    formed): time mean, dof, epochs, effective epochs, the 95 % band over them and the verdict."""
    nees = np.asarray(nees, float).reshape(-1, 4)
    t = np.asarray(t, float)
    out = {}
    for j, (name, dof, _) in enumerate(PARTS):
        ok = np.isfinite(nees[:, j])
        v = nees[ok, j]
        if not v.size:
            out[name] = {"mean": None, "dof": dof, "epochs": 0, "effective_epochs": None, "band95": [],
                         "verdict": "not evaluated"}
            continue
        m_eff = effective_count(v, t[ok])
        lo, hi = nees_bounds_eff(dof, m_eff)
        mean = float(v.mean())
        out[name] = {"mean": mean, "dof": dof, "epochs": int(v.size), "effective_epochs": m_eff, "band95": [lo, hi],
                     "verdict": _verdict(mean, lo, hi), "error_over_sigma": math.sqrt(mean / dof)}
    return out


def nees_bounds_eff(dof: int, m_eff: float):
    """The band of :func:`irsfusion.evaluation.nees_bounds` for a (non-integer) effective count:
    chi2.ppf(0.025 / 0.975, dof m_eff) / m_eff (:func:`irsfusion.evaluation.chi2_mean_band`; the
    chi-square quantile is defined for any dof > 0)."""
    if m_eff >= 1 and float(m_eff).is_integer():
        return tuple(nees_bounds(dof, int(m_eff)))
    return chi2_mean_band(dof * m_eff, m_eff)


def nis_check(innov) -> dict:
    """The forward filter's NIS per sensor (the accepted innovations of ``innovations.csv``):
    time mean against chi-square(dim), with the band over the effective epochs and the verdict."""
    out = {}
    if innov is None or not len(innov):
        return out
    for sensor in sorted(set(innov["sensor"])):
        sel = (innov["sensor"] == sensor) & (innov["accepted"] == 1)
        d = innov[sel]
        if not len(d):
            continue
        dims = d["dim"].to_numpy()
        dof = int(np.median(dims))
        d = d[dims == dof]
        v, t = d["nis"].to_numpy(float), d["t_s"].to_numpy(float)
        m_eff = effective_count(v, t)
        lo, hi = nees_bounds_eff(dof, m_eff)
        mean = float(v.mean())
        out[str(sensor)] = {"mean": mean, "dof": dof, "epochs": int(len(v)), "effective_epochs": m_eff,
                            "band95": [lo, hi], "verdict": _verdict(mean, lo, hi)}
    return out


def diagonal_nees(err_pos, err_vel, sd_pos, sd_vel, err_att=None, sd_att=None) -> np.ndarray:
    """(m, 4) NEES with the diagonal sigmas: sum over the axes of (e_i / sigma_i)^2 per part (its
    expectation is the part's dof for a consistent filter whatever the off-diagonal terms); the
    9-state column the sum of the three parts (NaN when a part is: no attitude reference)."""
    def part(e, s):
        if e is None or s is None:
            return np.full(len(err_pos), np.nan)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.sum((np.asarray(e, float) / np.asarray(s, float)) ** 2, axis=1)

    p, v, a = part(err_pos, sd_pos), part(err_vel, sd_vel), part(err_att, sd_att)
    return np.column_stack([p + v + a, p, v, a])


def truth_is_gnss(truth_t, truth_lat_deg, truth_lon_deg, gps_t, gps_lat_deg, gps_lon_deg, tol_s=1e-3,
                  tol_deg=1e-7) -> bool:
    """Whether the reference log is the GNSS input itself: at least half of the truth epochs have
    a GNSS fix at the same time (within ``tol_s``) and position (within ``tol_deg``, about 1 cm).
    The rtkexplorer logs' truth is their RTK-fixed epochs."""
    tt, gt = np.asarray(truth_t, float), np.asarray(gps_t, float)
    if not len(tt) or not len(gt):
        return False
    i = np.clip(np.searchsorted(gt, tt), 1, len(gt) - 1) if len(gt) > 1 else np.zeros(len(tt), int)
    j = np.where(np.abs(gt[i - 1] - tt) < np.abs(gt[i] - tt), i - 1, i) if len(gt) > 1 else i
    same = ((np.abs(gt[j] - tt) <= tol_s) & (np.abs(np.asarray(gps_lat_deg)[j] - truth_lat_deg) <= tol_deg)
            & (np.abs(np.asarray(gps_lon_deg)[j] - truth_lon_deg) <= tol_deg))
    return bool(same.mean() >= 0.5)


def accuracy_entry(forward, smoothed) -> dict:
    """{"forward", "smoothed", "smoothed_not_worse"} for one RMS figure (None: not evaluated)."""
    ok = forward is not None and smoothed is not None and np.isfinite(forward) and np.isfinite(smoothed)
    return {"forward": None if forward is None else float(forward), "smoothed": None if smoothed is None else float(smoothed),
            "smoothed_not_worse": bool(smoothed <= forward) if ok else None}


def _trusted(check: dict):
    """False when a part is overconfident (its errors beyond what the sigmas say), else True;
    None when nothing was evaluated. Conservative parts keep the sigmas usable as bounds."""
    ev = [c for c in check.values() if c["verdict"] != "not evaluated"]
    return None if not ev else not any(c["verdict"] == "overconfident" for c in ev)


def _inside(check: dict):
    ev = [c for c in check.values() if c["verdict"] != "not evaluated"]
    return None if not ev else all(c["verdict"] == "consistent" for c in ev)


def consistency_block(basis, forward_nees, forward_t, smoothed_nees, smoothed_t, accuracy, accuracy_basis,
                      innov=None) -> dict:
    """The ``"smoother_consistency"`` block (see the module docstring); ``accuracy``:
    {"horizontal_m": accuracy_entry, "vertical_m": ..., "heading_deg": ...}."""
    fwd = nees_check(forward_nees, forward_t)
    smo = nees_check(smoothed_nees, smoothed_t)
    block = {"basis": basis, "band_rule": BAND_RULE, "forward": fwd, "smoothed": smo,
             "sigmas_trusted": {"forward": _trusted(fwd), "smoothed": _trusted(smo)},
             "inside_band": {"forward": _inside(fwd), "smoothed": _inside(smo)},
             "accuracy": accuracy, "accuracy_basis": accuracy_basis}
    if innov is not None:
        block["forward_nis"] = nis_check(innov)
    block["messages"] = trust_lines(block)
    return block


def trust_lines(block) -> list[str]:
    """The sentences the console and the report print: per solution whether its sigmas are to be
    trusted, naming each part outside its band with the factor errors / sigmas; and every
    accuracy figure where the smoothed solution is worse than the forward one."""
    lines = []
    for sol, label in (("forward", "forward (aided)"), ("smoothed", "smoothed")):
        tr = block["sigmas_trusted"][sol]
        parts = block[sol]
        if tr is None:
            lines.append(f"{label} sigmas: consistency not evaluated ({block['basis']})")
            continue
        bad = [(PARTS_LABEL[n], c) for n, c in parts.items() if c["verdict"] not in ("consistent", "not evaluated")]
        if not bad:
            lines.append(f"{label} sigmas consistent: every NEES part inside its 95 % band")
            continue
        what = "; ".join(f"{lab} NEES {c['mean']:.3g} {'above' if c['verdict'] == 'overconfident' else 'below'} its band "
                         f"{c['band95'][0]:.3g}-{c['band95'][1]:.3g} ({c['dof']} dof, {c['effective_epochs']:.0f} effective "
                         f"epochs): errors {c['error_over_sigma']:.2g} x the sigmas" for lab, c in bad)
        if any(c["verdict"] == "overconfident" for _, c in bad):
            lines.append(f"{label} sigmas NOT to be trusted (overconfident): {what}")
        else:
            lines.append(f"{label} sigmas conservative (safe as bounds, larger than the errors): {what}")
    worse = [k for k, a in block["accuracy"].items() if a["smoothed_not_worse"] is False]
    if worse:
        lines.append("smoothed worse than forward in " + ", ".join(
            f"{k} RMS ({block['accuracy'][k]['smoothed']:.3g} vs {block['accuracy'][k]['forward']:.3g})" for k in worse)
            + f" [{block['accuracy_basis']}]")
    return lines


PARTS_LABEL = {name: label for name, _, label in PARTS}
