"""EM of the process noise with the RTS smoother (irsfusion.emtune, issue 23).

A linear-Gaussian toy of the filter's 15-state error layout, run as the closed-loop filter records it
(smoother.store: P before / after each propagation, Phi, the corrections fed back), checks the E step
against the innovation likelihood it must maximize (an EM fixed point is a stationary point of the
likelihood: Dempster, Laird & Rubin 1977 Theorem 1; Shumway & Stoffer 1982): at the maximum-likelihood
velocity noise, found by a golden-section search of the exact innovation log-likelihood, the M step
returns the same value, and it moves towards it from either side.
"""

import math

import numpy as np
import pytest

from irsfusion import emtune
from irsfusion.smoother.store import ForwardStore

N = 15
DT = 0.1


def _model(q):
    """Phi, Qd, H, R of the toy: position integrates velocity; velocity, attitude and the biases random
    walks of intensities q = (q_vel, q_att, q_bg, q_ba); position, velocity and attitude measured."""
    f = np.eye(N)
    f[0:3, 3:6] = DT * np.eye(3)
    qd = np.zeros((N, N))
    qv, qa, qg, qb = q
    # the Qd of a random-walk velocity integrated into position over DT (Groves 2013 Eq. 3.43 form)
    qd[0:3, 0:3] = qv * DT**3 / 3 * np.eye(3)
    qd[0:3, 3:6] = qd[3:6, 0:3] = qv * DT**2 / 2 * np.eye(3)
    qd[3:6, 3:6] = qv * DT * np.eye(3)
    qd[6:9, 6:9] = qa * DT * np.eye(3)
    qd[9:12, 9:12] = qg * DT * np.eye(3)
    qd[12:15, 12:15] = qb * DT * np.eye(3)
    h = np.zeros((9, N))
    h[:, :9] = np.eye(9)
    r = np.diag([0.05**2] * 3 + [0.01**2] * 3 + [1e-3**2] * 3)
    return f, qd, h, r


def _simulate(q_true, steps, rng):
    f, qd, h, r = _model(q_true)
    lq, lr = np.linalg.cholesky(qd + 1e-30 * np.eye(N)), np.linalg.cholesky(r)
    x, zs = np.zeros(N), []
    for _ in range(steps):
        x = f @ x + lq @ rng.standard_normal(N)
        zs.append(h @ x + lr @ rng.standard_normal(9))
    return np.array(zs)


def _filter(q, zs, store=None):
    """The Kalman filter of the toy; the innovation log-likelihood (up to a constant); with ``store``,
    the records the closed-loop filter writes (its error e = computed - true: the correction
    c = K (H x- - z) is fed back, e+ = e- - c)."""
    f, qd, h, r = _model(q)
    x, p = np.zeros(N), np.eye(N) * 1e-2
    ll = 0.0
    g = (np.zeros(1, np.int64), np.zeros(len(zs), np.int64), np.empty((len(zs), N, N)), np.empty((len(zs), N, N)),
         np.empty((len(zs), N, N)), np.zeros((0, N)))
    cs = []
    for k, z in enumerate(zs):
        pm = f @ p @ f.T + qd
        g[1][k], g[2][k], g[3][k], g[4][k] = k + 1, p, f, pm
        x = f @ x
        s = h @ pm @ h.T + r
        nu = z - h @ x
        ll -= 0.5 * (np.linalg.slogdet(s)[1] + nu @ np.linalg.solve(s, nu))
        k_gain = pm @ h.T @ np.linalg.inv(s)
        x = x + k_gain @ nu
        ikh = np.eye(N) - k_gain @ h
        p = ikh @ pm @ ikh.T + k_gain @ r @ k_gain.T  # Joseph form
        cs.append(-(k_gain @ nu))
    g[0][0] = len(zs)
    if store is not None:
        store.add_chunk(g, np.zeros(0, np.int64), np.arange(1, len(zs) + 1), np.array(cs), p)
    return ll


def _scale_vel(q, zs):
    st = ForwardStore(N)
    _filter(q, zs, st)
    stats = emtune.em_statistics(st, np.arange(len(zs) + 1) * DT)
    return float(np.nanmean(stats["ratio"]["vel"]))


def _golden(fun, a, b, tol=1e-3):
    """The maximum of fun on [a, b] in ln q (golden-section search)."""
    gr = (math.sqrt(5) - 1) / 2
    c, d = b - gr * (b - a), a + gr * (b - a)
    while b - a > tol:
        if fun(c) > fun(d):
            b, d = d, c
            c = b - gr * (b - a)
        else:
            a, c = c, d
            d = a + gr * (b - a)
    return 0.5 * (a + b)


@pytest.fixture(scope="module")
def toy():
    rng = np.random.default_rng(23)
    q_true = (4e-4, 1e-6, 1e-12, 1e-10)
    zs = _simulate(q_true, 600, rng)
    ln_qv = _golden(lambda lq: _filter((math.exp(lq), *q_true[1:]), zs), math.log(q_true[0]) - 3,
                    math.log(q_true[0]) + 3)
    return q_true, zs, math.exp(ln_qv)


def test_the_em_fixed_point_is_the_likelihood_maximum(toy):
    q_true, zs, qv_ml = toy
    # the maximum-likelihood velocity noise of 600 steps lies near the truth (1800 velocity components)
    assert 1 / 1.5 < qv_ml / q_true[0] < 1.5
    # the M step at the ML value returns it (a stationary point of the likelihood is an EM fixed point):
    # the golden search's tolerance 1e-3 in ln q bounds the residual step
    assert _scale_vel((qv_ml, *q_true[1:]), zs) == pytest.approx(1.0, abs=0.01)
    # and from either side the M step moves towards it, without overshooting (EM's monotone ascent)
    assert 1.0 < _scale_vel((qv_ml / 4, *q_true[1:]), zs) < 4.0
    assert 0.25 < _scale_vel((qv_ml * 4, *q_true[1:]), zs) < 1.0


def test_em_iterated_from_a_10x_wrong_prior_reaches_the_truth(toy):
    q_true, zs, qv_ml = toy
    qv = 10 * q_true[0]
    for _ in range(80):
        s = _scale_vel((qv, *q_true[1:]), zs)
        qv *= s
        if abs(math.log(s)) < 1e-3:
            break
    assert qv == pytest.approx(qv_ml, rel=0.05)  # the ML value (EM converges to it: the fixed point above)
    assert 1 / 1.5 < qv / q_true[0] < 1.5  # and within the claim factor of the truth


def test_batch_rel_sd_is_that_of_the_mean():
    rng = np.random.default_rng(1)
    x = 1.0 + 0.5 * rng.standard_normal(16_000)
    # iid values: the batch-means sd of the mean is sd / sqrt(n) / mean = 0.5 / sqrt(16000), to ~20 % (16 batches)
    assert emtune.batch_rel_sd(x) == pytest.approx(0.5 / math.sqrt(16_000), rel=0.4)
    assert emtune.batch_rel_sd(x[:10]) == math.inf


# ---------------------------------------------------------------- the INS filter on a simulated log

MEMS_TRUTH = {"accel_vrw_mps_rt_h": 0.6, "gyro_arw_deg_rt_h": 2.4, "gyro_bias_rw_dph_rt_h": 16.4,
              "accel_bias_rw_ug_rt_h": 1680.0, "sigma_h_m": 0.01, "sigma_v_m": 0.02, "sigma_vel_mps": 0.02}


@pytest.fixture(scope="module")
def ins_fit(tmp_path_factory):
    """examples/make_tune_log.py with a MEMS IMU (the drive's spec: random-walk biases, the filter's own
    model) and a 5-Hz RTK receiver as the truth, the run file's specs 10x wrong; EM from them."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))
    import make_tune_log

    from irsfusion.recorded import load_runfile

    d = tmp_path_factory.mktemp("em_log")
    run = make_tune_log.make(d, seed=5, hold_s=HOLD_S, bias="rw", imu_text=make_tune_log.MEMS_IMU_RW,
                             gps_text=make_tune_log.RTK_GPS)
    rf = load_runfile(run)
    return rf, emtune.em_noise(rf, iterations=40)


HOLD_S = 300.0


def test_em_on_a_simulated_log_finds_the_process_and_gps_noise(ins_fit):
    """From the 10x wrong run file (make_tune_log.WRONG), EM reaches the true VRW and ARW and the GPS
    white sigmas within the claim factor 1.5 (measured, seed 5: VRW 0.598, ARW 3.46, sigma_h 0.0099,
    sigma_v 0.0198, sigma_vel 0.0210 against 0.6, 2.4, 0.01, 0.02, 0.02); the bias random walks, which the
    5-min hold and the 6-min flight do not inform (EM rate >= 0.99), stay unclaimed."""
    rf, fit = ins_fit
    t = fit.terms.set_index("key")
    for key in ("accel_vrw_mps_rt_h", "gyro_arw_deg_rt_h", "sigma_h_m", "sigma_v_m", "sigma_vel_mps"):
        assert 1 / 1.5 < t.em_value[key] / MEMS_TRUTH[key] < 1.5, (key, t.em_value[key])
        assert t.before[key] / MEMS_TRUTH[key] == pytest.approx(10.0)  # the prior: 10x wrong
    for key in ("gyro_bias_rw_dph_rt_h", "accel_bias_rw_ug_rt_h"):
        assert t.em_rate[key] >= 0.99 and not t.identified[key]


def test_em_claims_only_terms_within_the_claim_factor(ins_fit):
    rf, fit = ins_fit
    for key, row in fit.terms.set_index("key").iterrows():
        if row.identified:  # every claimed term within 1.5 of the truth
            assert 1 / 1.5 < row.em_value / MEMS_TRUTH[key] < 1.5, (key, row.em_value)
        else:  # a term not claimed is written with the run file's value, and the table says why
            assert row.reason
            gps = key in emtune.GPS_KEYS
            assert getattr(fit.gps_spec if gps else fit.imu_spec, key) == getattr(rf.gps_spec if gps else rf.imu_spec, key)


def test_a_gps_sigma_estimated_with_an_unclaimed_moved_process_term_is_not_claimed():
    import pandas as pd

    def terms(arw_after):
        return pd.DataFrame([
            {"block": "att", "key": "gyro_arw_deg_rt_h", "before": 2.4, "em_value": arw_after, "identified": False,
             "reason": "relative sd 0.37 > 0.2: the run file's value kept"},
            {"block": "sigma_h_m", "key": "sigma_h_m", "before": 0.1, "em_value": 0.005, "identified": True, "reason": ""}])

    moved = emtune.joint_rule(terms(18.2))  # the drive's ARW end point: 7.6x the run file's
    assert not moved.identified[1] and "gyro_arw_deg_rt_h" in moved.reason[1]
    kept = emtune.joint_rule(terms(2.4 * 1.4))  # within the claim factor of the run file's: the R stands
    assert kept.identified[1] and kept.reason[1] == ""
