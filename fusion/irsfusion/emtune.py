"""Process and measurement noise from a log by EM with the RTS smoother (``irsfusion tune --em``; issue 23).

The filter's error-state model between two covariance-grid nodes is linear, x(k+1) = Phi_k x(k) + w_k,
w_k ~ N(0, Qd_k), with the GPS fixes z = H x + v, v ~ N(0, R). EM for a linear-Gaussian state-space
model (Shumway & Stoffer 1982; Sarkka 2013 Sec. 12.3, Theorem 12.8 / 12.9) maximizes the likelihood of
the innovations by alternating the RTS smoother (E step) with the closed-form maximizers of the expected
complete-data log-likelihood (M step). With the smoothed mean x_s, covariance P_s and the smoother gain
A_k = P+(k) Phi_k^T P-(k+1)^-1 (the lag-one cross-covariance cov(x(k+1), x(k) | all data) = P_s(k+1) A_k^T,
Sarkka 2013 Eq. 12.33):

    E[w_k w_k^T | Y] = m m^T + P_s(k+1) - Phi C^T - C Phi^T + Phi P_s(k) Phi^T,
    m = x_s(k+1) - Phi x_s(k),   C = P_s(k+1) A_k^T

    E[v v^T | Y] = e e^T + H P_s H^T,   e = z - H x_s   (at each fix)

The Q is restricted to a few physically named terms, each a scale s_j of its own noise-driven block of
the filter's Qd_k (Qd_k,jj = s_j Q0_k,jj): the velocity block (the accelerometer's velocity random walk
VRW^2), the attitude block (the gyro's ARW^2), the accelerometer- and gyro-bias blocks (their random-walk
intensity, 2 sigma_gm^2 / tau_gm + rw^2 as the filter folds the Gauss-Markov drift,
``navigator.filter_setup``). The M step of a scale of a d-dimensional Gaussian block is
s_j = (1 / (N d)) sum_k tr(Q0_k,jj^-1 E[w_k w_k^T]_jj) (the block's cross terms with the others,
O(dt^2) at the 0.1-s grid, are left out). R: the white GPS sigmas (horizontal, vertical, velocity),
sigma^2 = mean over the fixes of the axes' E[v v^T | Y] (H the position / velocity selection: the lever
arm's attitude columns, a few mm here, are left out).

The closed-loop filter feeds every correction back, so its error states are relative to the stored
solutions (:mod:`irsfusion.smoother`): the backward pass below is that of :mod:`irsfusion.smoother.rts`
(the same store, the same recursion), written in numpy with the full covariance it needs for the
statistics (the compiled one keeps only diagonals). Inflation records (jumps and forgets) are crossed as
steps with Phi = I and left out of the statistics.

Claim rule (the tuner's, ``tuning.MAX_REL_SD_CLAIM``): the EM iteration is a fixed-point map whose rate
lambda near the maximum is the fraction of missing information (Dempster, Laird & Rubin 1977 Sec. 3;
Meng & Rubin 1991); the sd of the fixed point is the sd of the M-step statistic divided by (1 - lambda).
The statistic's sd comes from the spread of its means over ``N_BATCH`` consecutive time batches (batch
means; the per-step values are correlated). A term is claimed only when that relative sd is at most 0.2
and the iteration has converged (the distance left to the fixed point, |step| lambda / (1 - lambda), below
``CONVERGED_LN`` in ln); otherwise the run file's value is kept and the table says why.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pandas as pd

N_BATCH = 16  # batches of consecutive steps for the sd of the M-step statistic (batch means)
CONVERGED_LN = 0.05  # ln distance to the fixed point below which a term counts as converged
STEP_TOL_LN = 0.01  # stop when every term moves less than this (ln) in an iteration
MAX_REL_SD_CLAIM = 0.2
MAX_LN_STEP = math.log(4.0)  # the largest change of a variance in one iteration (x4)
SEM_DELTA_LN = 0.2  # the SEM perturbation of ln variance
#: the filter's noise-driven blocks (state.NAV_ERROR + state.IMU_BIAS come first in every layout)
BLOCKS = {"vel": slice(3, 6), "att": slice(6, 9), "bg": slice(9, 12), "ba": slice(12, 15)}
#: block -> the IMU spec keys it scales (by sqrt(s): the keys are sigmas / root-PSDs)
BLOCK_KEYS = {"vel": ("accel_vrw_mps_rt_h",), "att": ("gyro_arw_deg_rt_h",),
              "bg": ("gyro_bias_rw_dph_rt_h", "gyro_bias_gm_sigma_dph"),
              "ba": ("accel_bias_rw_ug_rt_h", "accel_bias_gm_sigma_ug")}
GPS_KEYS = ("sigma_h_m", "sigma_v_m", "sigma_vel_mps")


def _concat(store):
    ch = [store.chunk(i) for i in range(store.n_chunks)]
    return {k: np.concatenate([np.asarray(c[k]) for c in ch]) for k in ch[0]} if ch else None


def _block_ratio(w, q):
    """tr(q^-1 w) / d of a block (q positive definite); NaN when q is not."""
    try:
        c = np.linalg.cholesky(q)
    except np.linalg.LinAlgError:
        return math.nan
    x = np.linalg.solve(c, np.linalg.solve(c, w).T)  # c^-1 w c^-T: tr equals tr(q^-1 w)
    return float(np.trace(x)) / q.shape[0]


def _rts(pp, f, pm, xs1, ps1):
    """One RTS step back over a propagation (Rauch, Tung & Striebel 1965): (x_s(k), P_s(k), A); states
    whose prior variance is zero (an unused block) get no gain."""
    act = np.flatnonzero(np.diag(pm) > 0.0)
    a = np.zeros_like(pp)
    a[:, act] = np.linalg.solve(pm[np.ix_(act, act)], (f @ pp)[act, :]).T  # A = P+ Phi^T (P-)^-1
    xs = a @ xs1
    ps = pp + a @ (ps1 - pm) @ a.T
    return xs, 0.5 * (ps + ps.T), a


def em_statistics(store, row_t) -> dict:
    """The E step over a forward store: per propagation step the ratio tr(Q0^-1 E[w w^T | Y]_jj) / d of
    each block of :data:`BLOCKS` (``ratio[j]``, with ``t`` the step's end time), and at each update row
    (``knot_t``) the smoothed error relative to the solution before the row's corrections (``knot_x``,
    (k, 6): position, velocity) and the diagonal of P_s there (``knot_p``); ``n_inflations`` crossed."""
    d = _concat(store)
    n = store.n
    xs, ps = np.zeros(n), np.array(store.p_end, float)
    ratio = {j: [] for j in BLOCKS}
    t_step, kt, kx, kp = [], [], [], []
    if d is None:
        return {"ratio": {j: np.zeros(0) for j in BLOCKS}, "t": np.zeros(0), "knot_t": np.zeros(0),
                "knot_x": np.zeros((0, 6)), "knot_p": np.zeros((0, 6)), "n_inflations": 0}
    gr, gk, urows, uc = d["grid_rows"], d["grid_kind"], d["upd_rows"], d["upd_c"]
    ig, iu, n_infl = len(gr) - 1, len(urows) - 1, 0
    while ig >= 0 or iu >= 0:
        row = max(gr[ig] if ig >= 0 else -1, urows[iu] if iu >= 0 else -1)
        if iu >= 0 and urows[iu] == row:
            while iu >= 0 and urows[iu] == row:  # e_prior = e_post + c (smoother docstring)
                xs = xs + uc[iu]
                iu -= 1
            kt.append(row_t[row])
            kx.append(xs[:6].copy())
            kp.append(np.diag(ps)[:6].copy())
        while ig >= 0 and gr[ig] == row and gk[ig] != 0:  # an inflation: a step with Phi = I, no statistics
            xs, ps, _ = _rts(d["p_prior_prop"][ig], np.eye(n), d["p_after_prop"][ig], xs, ps)
            xs = xs + d["grid_c"][ig]
            ig -= 1
            n_infl += 1
        if ig >= 0 and gr[ig] == row:
            pp, f, pm = d["p_prior_prop"][ig], d["phi"][ig], d["p_after_prop"][ig]
            xk, pk, a = _rts(pp, f, pm, xs, ps)
            m = xs - f @ xk
            c = ps @ a.T  # cov(x(k+1), x(k) | Y), Sarkka 2013 Eq. 12.33
            w = np.outer(m, m) + ps - f @ c.T - c @ f.T + f @ pk @ f.T
            qd = pm - f @ pp @ f.T  # the filter's own Qd of the step (P- = Phi P+ Phi^T + Qd)
            for j, sl in BLOCKS.items():
                ratio[j].append(_block_ratio(w[sl, sl], 0.5 * (qd[sl, sl] + qd[sl, sl].T)))
            t_step.append(row_t[row])
            xs, ps = xk, pk
            ig -= 1
    flip = (lambda v: np.asarray(v[::-1], float))
    return {"ratio": {j: flip(v) for j, v in ratio.items()}, "t": flip(t_step), "knot_t": flip(kt),
            "knot_x": np.asarray(kx[::-1], float).reshape(-1, 6), "knot_p": np.asarray(kp[::-1], float).reshape(-1, 6),
            "n_inflations": n_infl}


def batch_rel_sd(x) -> float:
    """Relative 1-sigma of mean(x) from the means of :data:`N_BATCH` consecutive batches (x in time order)."""
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if len(x) < 2 * N_BATCH or not np.mean(x) > 0:
        return math.inf
    b = np.array([v.mean() for v in np.array_split(x, N_BATCH)])
    return float(b.std(ddof=1) / math.sqrt(N_BATCH) / abs(x.mean()))


def gps_residuals(stats, innov):
    """Per GPS fix (accepted updates): E[v_i^2 | Y] = (nu_i - x_s,i)^2 + P_s,ii for the position (N, E, D)
    and velocity axes (the innovation nu = INS - fix of the error-state measurement, H = the position /
    velocity selection, :mod:`irsfusion.measurements.gps`): {"pos": (m, 3), "vel": (m, 3)} in time order."""
    out = {}
    kt = stats["knot_t"]
    for key, sensor, cols, sl in (("pos", "gps_pos", ("north_m", "east_m", "down_m"), slice(0, 3)),
                                  ("vel", "gps_vel", ("vn_mps", "ve_mps", "vd_mps"), slice(3, 6))):
        g = innov[(innov.sensor == sensor) & innov.accepted.astype(bool)]
        if not len(g) or not len(kt):
            out[key] = np.zeros((0, 3))
            continue
        t = g.t_s.to_numpy()
        j = np.clip(np.searchsorted(kt, t), 1, len(kt) - 1)
        j = np.where(np.abs(kt[j - 1] - t) < np.abs(kt[j] - t), j - 1, j)  # the nearest update row
        nu = g[[f"innov_{c}" for c in cols]].to_numpy()
        out[key] = (nu - stats["knot_x"][j, sl]) ** 2 + stats["knot_p"][j, sl]
    return out


def _scaled_imu(spec, s):
    """The IMU spec with each block's keys scaled by sqrt(s_j) (a scale of the block's Qd)."""
    kw = {}
    for j, sj in s.items():
        for key in BLOCK_KEYS[j]:
            kw[key] = getattr(spec, key) * math.sqrt(sj)
    return dataclasses.replace(spec, **kw)


def _scales(stats, res, gps):
    """The M step: {term: (scale of its variance, relative sd of the statistic)} for the IMU blocks whose
    Qd is non-zero and the GPS white sigmas present."""
    out = {}
    for j, r in stats["ratio"].items():
        r = r[np.isfinite(r)]
        if len(r):
            out[j] = (float(r.mean()), batch_rel_sd(r))
    ev = gps_residuals(stats, res.frames["innovations"])
    var = {"sigma_h_m": (ev["pos"][:, :2].mean(axis=1) if len(ev["pos"]) else None, gps.sigma_h_m),
           "sigma_v_m": (ev["pos"][:, 2] if len(ev["pos"]) else None, gps.sigma_v_m),
           "sigma_vel_mps": (ev["vel"].mean(axis=1) if len(ev["vel"]) else None, gps.sigma_vel_mps)}
    for k, (v, sig) in var.items():
        if v is not None and sig > 0:
            out[k] = (float(v.mean()) / sig**2, batch_rel_sd(v))
    return out


def _e_step(rf, imu, gps, run):
    """One E step: the run and its M-step scales (:func:`_scales`), the step count, the run."""
    got = {}
    gps_sec = dataclasses.replace(rf.gps, sd="spec")
    res = run(dataclasses.replace(rf, imu_spec=imu, gps_spec=gps, gps=gps_sec),
              lambda store, row_t: got.update(em_statistics(store, row_t)))
    lay = res.setup.layout
    if (lay.VEL, lay.ATT, lay.BG, lay.BA) != tuple(BLOCKS.values()):
        raise ValueError(f"{rf.path}: EM expects the velocity, attitude and bias blocks at {BLOCKS} ({lay})")
    return _scales(got, res, gps), got, res


def _apply(imu, gps, ln_step):
    """The specs with each term's variance multiplied by exp(ln_step[term])."""
    imu = _scaled_imu(imu, {j: math.exp(v) for j, v in ln_step.items() if j in BLOCKS})
    return imu, dataclasses.replace(gps, **{k: getattr(gps, k) * math.exp(0.5 * v) for k, v in ln_step.items()
                                           if k in GPS_KEYS})


def em_noise(rf, iterations: int = 12, run=None, progress=None, accelerate: bool = True):
    """EM of the named process-noise terms and the GPS white sigmas from the run file's spec (module
    docstring). ``run(rf, sink)`` runs the filter handing the store to ``sink`` (default
    :func:`irsfusion.recorded.run_logs` at 1 Hz output). ``accelerate``: Aitken's step on each term
    (ln theta + step / (1 - lambda), lambda the ratio of its last two EM steps, when both have the same
    sign; Louis 1982, McLachlan & Krishnan 2008 Sec. 4.8), each step at most ``MAX_LN_STEP``. Then one
    SEM perturbation run per term (Meng & Rubin 1991: lambda_j = d theta'_j / d theta_j at the end point)
    for the claim rule (:func:`em_claims`). Returns (ImuSpec, GpsSpec, iterations table, terms table); a
    term not claimed keeps the run file's value."""
    from .recorded import run_logs

    run = run or (lambda r, sink: run_logs(r, output_rate_hz=1.0, store_sink=sink))
    say = progress or (lambda *a: None)
    imu, gps = rf.imu_spec, rf.gps_spec
    rows, hist = [], []
    for it in range(max(int(iterations), 1)):
        sc, got, res = _e_step(rf, imu, gps, run)
        inn = res.frames["innovations"]
        row = {"iteration": it + 1, "n_steps": len(got["t"]), "n_inflations": got["n_inflations"],
               **{f"nis_{s}": float(inn.nis[inn.sensor == s].mean()) for s in ("gps_pos", "gps_vel", "zupt", "zaru")
                  if (inn.sensor == s).any()}}
        for j, keys in BLOCK_KEYS.items():
            row[keys[0]] = getattr(imu, keys[0])
        for k in GPS_KEYS:
            row[k] = getattr(gps, k)
        row.update({f"scale_{k}": v[0] for k, v in sc.items()})
        row.update({f"rel_sd_{k}": v[1] for k, v in sc.items()})
        step = {k: math.log(v[0]) for k, v in sc.items() if v[0] > 0}
        jump = dict(step)
        if accelerate and hist:
            for k, v in step.items():
                p = hist[-1].get(k, 0.0)
                lam = v / p if p != 0.0 else 0.0
                if 0.0 < lam < 0.995:
                    jump[k] = v / (1.0 - lam)
        jump = {k: max(min(v, MAX_LN_STEP), -MAX_LN_STEP) for k, v in jump.items()}
        row.update({f"ln_step_{k}": v for k, v in jump.items()})
        rows.append(row)
        hist.append(step)
        say(f"EM {it + 1}: " + ", ".join(f"{k} x{math.exp(0.5 * v):.3g}" for k, v in jump.items()))
        # converged when each term's distance to its fixed point, |step| / (1 - lambda) with lambda the
        # ratio of its last two steps (linear convergence), is below the tolerance
        left = [abs(v) / (1.0 - min(max(v / hist[-2][k], 0.0), 0.995)) if len(hist) > 1 and hist[-2].get(k) else
                math.inf for k, v in step.items()]
        if max(left, default=0.0) < STEP_TOL_LN:
            break
        imu, gps = _apply(imu, gps, jump)
    sc_end, got_end, _ = _e_step(rf, imu, gps, run)  # the end point's own statistics and the SEM base
    lam = {}
    for k, v in sc_end.items():  # SEM: perturb one term, the rate of its own M map
        if not v[0] > 0:
            continue
        sc_p, _, _ = _e_step(rf, *_apply(imu, gps, {k: SEM_DELTA_LN}), run)
        if sc_p.get(k, (0.0,))[0] > 0:
            lam[k] = 1.0 + (math.log(sc_p[k][0]) - math.log(v[0])) / SEM_DELTA_LN
        say(f"EM rate of {k}: {lam.get(k, math.nan):.3f}")
    terms = joint_rule(em_claims(rf, imu, gps, sc_end, lam, {j: len(got_end["ratio"][j]) for j in BLOCKS},
                                 len(got_end["knot_t"])))
    keep_imu = {key: getattr(rf.imu_spec, key) for r in terms.itertuples() if not r.identified and r.block in BLOCKS
                for key in BLOCK_KEYS[r.block]}
    keep_gps = {r.block: getattr(rf.gps_spec, r.block) for r in terms.itertuples() if not r.identified
                and r.block in GPS_KEYS}
    return EmFit(dataclasses.replace(imu, **keep_imu), dataclasses.replace(gps, **keep_gps), imu, gps,
                 pd.DataFrame(rows), terms)


@dataclasses.dataclass(frozen=True)
class EmFit:
    """What :func:`em_noise` found: the specs written (claimed terms only), the EM end point's specs (every
    term, claimed or not: what the likelihood prefers), the iteration table and the term table."""

    imu_spec: object
    gps_spec: object
    end_imu_spec: object
    end_gps_spec: object
    iterations: pd.DataFrame
    terms: pd.DataFrame


def joint_rule(terms: pd.DataFrame) -> pd.DataFrame:
    """A GPS white sigma estimated jointly with a process noise that is not claimed is not claimed either
    when that process term's end value is more than the claim factor 1.5 from the run file's: the R was
    maximized with a Q that is not written, and with the run file's Q it is not the likelihood's."""
    moved = [r.key for r in terms.itertuples() if r.block in BLOCKS and not r.identified
             and not (1 / 1.5 <= r.em_value / r.before <= 1.5 if r.before > 0 else r.em_value == 0)]
    if not moved:
        return terms
    terms = terms.copy()
    sel = terms.block.isin(GPS_KEYS) & terms.identified.astype(bool)
    terms.loc[sel, "reason"] = ("estimated jointly with " + ", ".join(moved) + " (not claimed, its EM value more than "
                                "1.5x the run file's): the run file's value kept")
    terms.loc[sel, "identified"] = False
    return terms


def em_claims(rf, imu, gps, sc_end, lam, n_steps, n_knots) -> pd.DataFrame:
    """The term table: each term's run-file value, EM value, the EM rate lambda (SEM), the relative sd of
    the fixed point, the ln distance left to it, identified or why not (module docstring, claim rule).
    The relative sd is the larger of the Fisher information's, sqrt(2 / (N d (1 - lambda))) (N d
    independent Gaussian components carry N d / 2 of complete-data information on ln of a variance;
    the observed information is (1 - lambda) of it: Dempster, Laird & Rubin 1977 Sec. 3.2) and the
    batch spread of the M-step statistic / (1 - lambda)."""
    out = []
    for term, (r, bsd) in sc_end.items():
        key = BLOCK_KEYS[term][0] if term in BLOCKS else term
        before = getattr(rf.imu_spec if term in BLOCKS else rf.gps_spec, key)
        after = getattr(imu if term in BLOCKS else gps, key)
        la = min(max(lam.get(term, math.nan), 0.0), 0.999) if math.isfinite(lam.get(term, math.nan)) else math.nan
        nd = n_steps[term] * 3 if term in BLOCKS else n_knots * (2 if term == "sigma_h_m" else 1 if term == "sigma_v_m" else 3)
        fisher = math.sqrt(2.0 / (nd * (1.0 - la))) if math.isfinite(la) and nd > 0 else math.inf
        rel = max(fisher, bsd / (1.0 - la)) if math.isfinite(la) else math.inf
        left = abs(math.log(r)) / (1.0 - la) if r > 0 and math.isfinite(la) else math.inf
        why = ""
        if not (rel <= MAX_REL_SD_CLAIM):
            why = (f"relative sd {rel:.2f} > {MAX_REL_SD_CLAIM} (EM rate {la:.3f}: the log holds "
                   f"{100 * (1 - la):.2g} % of the complete-data information)" if math.isfinite(la) else "no EM rate")
        elif not (left < CONVERGED_LN):
            why = f"not converged: ln distance left {left:.3f} (EM rate {la:.3f}) >= {CONVERGED_LN}"
        out.append({"block": term, "key": key, "before": before, "em_value": after, "em_rate": la, "rel_sd": rel,
                    "rel_sd_fisher": fisher, "rel_sd_batch": bsd / (1.0 - la) if math.isfinite(la) else math.inf,
                    "ln_left": left, "identified": not why,
                    "reason": (why + ": the run file's value kept") if why else ""})
    return pd.DataFrame(out)
