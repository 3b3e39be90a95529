"""The velocity NEES of an error-free ZUPT is a / (1 + a) after the update (issue 23: the still
log's tuned ANEES below its band, docs/tuning.md "Limits").

Derivation (docs/tuning.md): a velocity error that is a random walk of variance q per update
interval, measured every interval by a ZUPT whose true error is zero while the filter assumes R.
The filter's variances: P+ = a P-, P- = P+ + q, a = R / (P- + R) (the Kalman update of a scalar,
Gelb 1974 Sec. 4.2). The true error after the update is e+ = (1 - K) e- = a e- (z = e- exactly),
so the true variances are V+ = a^2 V-, V- = V+ + q (the error of a filter whose assumed R is not
the true one, Gelb 1974 Ch. 7). In steady state q = (1 - a) P- gives V- = P- / (1 + a) and
V+ = a^2 P- / (1 + a): the NEES per axis is V+ / P+ = a / (1 + a) after the update and
V- / P- = 1 / (1 + a) before it, below 1/2 after it for every R > 0.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import math

import numpy as np
import pytest

from _repo import repo_root


def _steady_prior(q: float, r: float) -> float:
    """The filter's steady prior variance: P- = a P- + q with a = r / (P- + r), i.e. the positive
    root of P-^2 - q P- - q r = 0."""
    return 0.5 * (q + math.sqrt(q * q + 4.0 * q * r))


@pytest.mark.parametrize("r_over_q", [0.01, 1.0, 100.0])
def test_error_free_zupt_nees_is_a_over_one_plus_a(r_over_q):
    """GIVEN N = 4000 independent velocity-error random walks (q = 1 per interval), each measured
    by an error-free zero-velocity update through the project's Joseph-form update
    (:func:`irsfusion.kalman.correct`, filterpy's, on blocks of 40 independent axes: H = I,
    R = r I) and fed back, the filter started at the derivation's steady prior P- and the truth
    at rest (e = 0) WHEN 40 intervals have run (the true variance converges as a^2 per interval;
    a <= 0.91 here, 0.905^80 < 4e-4) THEN the update keeps P- at its fixed point (P+ = a P-,
    P+ + q = P-, to 1e-12) and the mean NEES over the N axes is a / (1 + a) after the update
    and 1 / (1 + a) before it, within 3 Monte Carlo sigmas (the mean of N values e^2 / P of
    Gaussian e: relative sd sqrt(2 / N) = 2.2 %)."""
    from irsfusion.kalman import correct

    rng = np.random.default_rng(23)
    q, r, n, block, steps = 1.0, r_over_q, 4000, 40, 40
    pm = _steady_prior(q, r)
    a = r / (pm + r)
    eye = np.eye(block)
    e = np.zeros(n)  # the true velocity error of each axis (the truth is still: v_ins = e)
    for _ in range(steps):
        e = e + rng.standard_normal(n) * math.sqrt(q)  # the random walk between the updates
        e_prior = e.copy()
        for j in range(0, n, block):  # z = v_ins - 0 = e exactly: the error-free ZUPT
            x, p = correct(np.zeros(block), pm * eye, e[j:j + block], r * eye, eye)
            e[j:j + block] -= x  # closed-loop feedback of the estimated error
    p_plus = float(p[0, 0])
    assert np.allclose(np.diag(p), p_plus, rtol=1e-12)
    assert p_plus == pytest.approx(a * pm, rel=1e-12) and p_plus + q == pytest.approx(pm, rel=1e-12)
    tol = 3.0 * math.sqrt(2.0 / n)
    after, before = np.mean(e**2) / p_plus, np.mean(e_prior**2) / pm
    assert after == pytest.approx(a / (1 + a), rel=tol), (a, after)
    assert before == pytest.approx(1 / (1 + a), rel=tol), (a, before)
    assert after < 0.5


def _example():
    spec = importlib.util.spec_from_file_location("make_tune_log", repo_root() / "examples" / "make_tune_log.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


ZUPT_SD_MPS = 5e-4  # about the VRW's velocity step over the 1-s ZUPT interval (0.03 m/s/sqrt(h) x 1 s): a ~ 0.3


def _still_axes(tmp_path, seed):
    """(a, NEES after the update) per axis (north, east, down) at each ZUPT epoch of the hold's
    steady state (60-300 s), on examples/make_tune_log.py's still truth (5-min hold, ZUPT every
    1 s, error-free) run with the true specs and the Gauss-Markov bias states; a = R / S from the
    filter's own innovation variance S = H P- H^T + R of the ZUPT."""
    from irsfusion import recorded
    from irsfusion.sensors.gps import load_gps_spec
    from irsfusion.sensors.imu import load_imu_spec

    base = tmp_path / f"still_{seed}"
    run = _example().make(base, seed=seed, hold_s=300.0, zupt_sd_mps=ZUPT_SD_MPS, zaru_sd_dph=1e-3)
    rf = recorded.load_runfile(run)
    rf = dataclasses.replace(rf, imu_spec=load_imu_spec(str(base / "imu_true.toml")),
                             gps_spec=load_gps_spec(str(base / "gps_true.toml")),
                             filter=dataclasses.replace(rf.filter, bias_gm_states=True))
    fr = recorded.run_logs(rf, output_rate_hz=1.0).frames
    inn, aid = fr["innovations"], fr["aided"].set_index(fr["aided"].t_s.round(6))
    z = inn[(inn.sensor == "zupt") & (inn.t_s >= 60.0) & (inn.t_s < 300.0)]
    z = z.set_index(z.t_s.round(6))
    z = z[z.index.isin(aid.index)]
    out = []
    for ax, c in (("north", "vn"), ("east", "ve"), ("down", "vd")):
        a = ZUPT_SD_MPS**2 / z[f"sd_innov_zupt_{ax}_mps"].to_numpy() ** 2
        nees = (aid.loc[z.index, f"err_{c}_mps"].to_numpy() / aid.loc[z.index, f"sd_{c}_mps"].to_numpy()) ** 2
        out.append((a, nees))
    return out


def test_still_log_vertical_velocity_nees_is_a_over_one_plus_a(tmp_path):
    """GIVEN the tune log's still truth with an error-free ZUPT (sigma 0.5 mm/s) and the true
    specs, two seeds WHEN the filter runs THEN the down axis' mean velocity NEES after the update
    equals the mean a / (1 + a) of its epochs within 3 Monte Carlo sigmas (measured 0.209 and
    0.199 against 0.224; the sigma from 10 batch means per seed, 24 epochs each, the error's lag-1
    autocorrelation 0.35-0.4 being within a batch). The down channel is the derivation's: its
    velocity error between the updates is the accelerometer's white noise, the filter's only
    velocity state that the ZUPT observes directly. The horizontal axes are not: their velocity
    error is also driven by the tilt error through g (Groves 2013 Eq. 14.65's f x psi term), which
    the ZUPT estimates too, and their NEES is lower still (measured 0.08-0.10 against 0.153); both
    are below the derivation's 1/2, the bound docs/tuning.md uses for the still log's ANEES."""
    means, vars_, preds = [], [], []
    horiz = []
    for seed in (7, 8):
        axes = _still_axes(tmp_path, seed)
        a, nees = axes[2]
        m = len(nees) // 10 * 10
        b = nees[:m].reshape(10, -1).mean(axis=1)
        means.append(nees.mean())
        vars_.append(b.var(ddof=1) / 10)
        preds.append(float(np.mean(a / (1 + a))))
        horiz += [float(np.mean(n)) for _, n in axes[:2]]
    mean, sd, pred = np.mean(means), math.sqrt(sum(vars_)) / 2, np.mean(preds)
    assert 0.15 < pred < 0.3  # a moderate a: the test separates a / (1 + a) from a and from 1/2
    assert abs(mean - pred) <= 3 * sd, (mean, pred, sd)
    assert max(horiz) < 0.5, horiz
