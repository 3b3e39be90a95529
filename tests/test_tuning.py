"""Noise identification from a recorded log (issue 23: ``irsfusion tune``, irsfusion.tuning and
irsfusion.allan).

GIVEN examples/make_tune_log.py's simulated log (a 1-h still hold and a 6-min flight, IMU at 10 Hz
with white noise and 20-s Gauss-Markov bias drift, GPS at 1 Hz with white plus 30-s Gauss-Markov
position error) and a run file whose specs are 10x wrong (ARW / VRW, bias-instability sigmas and
correlation times, GPS sigmas and correlation time) WHEN tuned THEN every term the tuner claims is
within a factor 1.5 of the simulated truth, the terms it cannot see say why, the tuned run's NIS is
inside the band of its mean and the written TOMLs read back as the tuned specs.
"""

from __future__ import annotations

import importlib.util
import math

import numpy as np
import pytest

from irsfusion import allan
from irsfusion.tuning import MAX_REL_SD_CLAIM
from irsfusion.sensors.gps import load_gps_spec
from irsfusion.sensors.imu import load_imu_spec

from _repo import repo_root

FACTOR = 1.5  # issue 23: a claimed term within a factor 1.5 of the truth


def _example():
    spec = importlib.util.spec_from_file_location("make_tune_log", repo_root() / "examples" / "make_tune_log.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def tuned(tmp_path_factory):
    """The 1-h hold and the flight, tuned (the suite's costliest fixture: 38 s under load, 14 filter
    runs of the 3945-s log). Not shortened: the hold is what lets the tuner claim the 20-s
    correlation time within the factor 1.5 asserted below. Measured (seed 5): with an 1800-s hold
    the accelerometer's and the gyro's Gauss-Markov correlation times have a bootstrap relative sd
    of 0.32 and 0.36, above the tuner's claim limit 0.2 (tuning.MAX_REL_SD_CLAIM), so neither is
    claimed (with 1200 s the accelerometer's is 0.28, not claimed either) and the assertion that
    accel_bias_gm_tau_s is claimed would fail on a correct tuner; with the hour it is at most 0.2
    (claimed: this test passes)."""
    from irsfusion.tuning import tune

    base = tmp_path_factory.mktemp("tune_log")
    run = _example().make(base, seed=5)
    return base, tune(run)


def test_allan_reads_white_noise_and_gauss_markov_drift():
    """Synthetic rate noise (seeded): white N = 0.6 and a Gauss-Markov drift sigma 1, T_c 5 s, 1 h
    at 20 Hz. The white term is read to 3 % (its relative 1-sigma from 72,000 clusters at tau = 1 s
    is 0.3 %, plus the Gauss-Markov part's slope near 1 s), the Gauss-Markov sigma to 15 % (the
    bootstrap's spread for this length is about 5 %); no rate random walk is claimed (there is none)."""
    rng = np.random.default_rng(3)
    dt, n, tc = 0.05, 72000, 5.0
    phi = math.exp(-dt / tc)
    from scipy.signal import lfilter

    g = lfilter([1.0], [1.0, -phi], rng.standard_normal(n) * math.sqrt(1 - phi * phi))
    rate = 0.6 / math.sqrt(dt) * rng.standard_normal(n) + g
    c = allan.pooled_allan([(rate * dt)[:, None]], dt)
    white, bias, rrw = allan.read_terms(c.tau, c.sigma[:, 0], c.rel_sd)
    assert white.identified and abs(white.value / 0.6 - 1) < 0.03
    assert bias.identified and abs(bias.gm_sigma - 1.0) < 0.15
    assert not rrw.identified and "+1/2" in rrw.reason
    # a white-only series: sigma(tau) = N / sqrt(tau) at every usable tau (IEEE 952 Table C.2)
    w = 0.6 / math.sqrt(dt) * rng.standard_normal(n)
    c = allan.pooled_allan([(w * dt)[:, None]], dt)
    ok = c.rel_sd <= 0.1
    np.testing.assert_allclose(c.sigma[ok, 0] * np.sqrt(c.tau[ok]), 0.6, rtol=3 * 0.1)  # 3 sigma of the worst tau


def test_too_short_still_data_claims_nothing():
    rng = np.random.default_rng(1)
    c = allan.pooled_allan([rng.standard_normal((20, 1))], 0.01)  # 9 clusters or more at 2 taus only
    terms = allan.read_terms(c.tau, c.sigma[:, 0], c.rel_sd)
    assert not any(t.identified for t in terms) and all("too little still data" in t.reason for t in terms)


def test_claimed_terms_are_within_a_factor_of_the_truth(tuned):
    base, res = tuned
    true_imu, true_gps = load_imu_spec(str(base / "imu_true.toml")), load_gps_spec(str(base / "gps_true.toml"))
    wrong_imu, wrong_gps = load_imu_spec(str(base / "imu_wrong.toml")), load_gps_spec(str(base / "gps_wrong.toml"))
    assert len(res.still_periods) == 1 and res.still_periods[0][1] - res.still_periods[0][0] > 3500
    it = res.tables["imu_terms"]
    spec_rows = it[it.axis == "xyz"]
    claimed = spec_rows[spec_rows.identified.astype(bool)]
    # white noise, both bias-instability sigmas and the accelerometer's correlation time are claimed
    assert set(claimed.key) >= {"gyro_arw_deg_rt_h", "accel_vrw_mps_rt_h", "gyro_bias_gm_sigma_dph",
                                "accel_bias_gm_sigma_ug", "accel_bias_gm_tau_s"}
    for r in claimed.itertuples():
        truth = getattr(true_imu, r.key)
        assert 1 / FACTOR < r.value / truth < FACTOR, (r.key, r.value, truth)
        assert getattr(res.imu_spec, r.key) == r.value
        assert not 1 / FACTOR < getattr(wrong_imu, r.key) / truth < FACTOR  # it was wrong
    for r in spec_rows[~spec_rows.identified.astype(bool)].itertuples():
        assert r.reason  # not identified: it says why (the rate random walk: no +1/2 slope)
    gt = res.tables["gps_terms"]
    assert gt.identified.all()
    gm = gt.set_index("term").loc[["gm_sigma_h_m", "gm_sigma_v_m", "gm_tau_s"]]
    # the Gauss-Markov part claimed by its bootstrap (tuning.gps_gm_bootstrap): relative sd <= 0.2 each
    assert (gm.rel_sd <= MAX_REL_SD_CLAIM).all(), gm
    for r in gt.itertuples():
        truth = getattr(true_gps, r.term)
        assert 1 / FACTOR < r.after / truth < FACTOR, (r.term, r.after, truth)
        assert not 1 / FACTOR < getattr(wrong_gps, r.term) / truth < FACTOR


def test_tuned_run_nis_inside_band_and_nees_closer(tuned):
    """Before: NIS 0.02-0.04 and NEES 0.5 (the 10x too large sigmas); after: each GPS sensor's mean
    NIS inside the 95 % band of its mean, the GPS innovations white (lag-1 autocorrelation below
    0.1: an optimal filter's are, Mehra 1970), and the mean NEES that of the filter given the true
    specs (and the same tuned [filter.zupt] sigmas) to 15 % (a factor 1.5 on a term moves it by more).
    Both are below 9: the filter models
    the Gauss-Markov bias drift as a random walk of the same short-term intensity
    (navigator.filter_setup), conservative over the 1-h hold (benchmarks/tune_anees.py)."""
    import dataclasses

    from irsfusion import recorded

    base, res = tuned
    rf = recorded.load_runfile(base / "run.toml")
    true = recorded.run_logs(dataclasses.replace(rf, imu_spec=load_imu_spec(str(base / "imu_true.toml")),
                                                 gps_spec=load_gps_spec(str(base / "gps_true.toml")),
                                                 filter=dataclasses.replace(rf.filter, zupt=res.zupt)),
                             output_rate_hz=1.0)
    t = res.table
    after = t[t.run == "after"].set_index(["quantity", "sensor"])
    for sensor in ("gps_pos", "gps_vel"):
        assert after.loc[("nis_mean", sensor), "inside"] == 1, after.loc[("nis_mean", sensor)]
        assert abs(after.loc[("innov_lag1_corr", sensor), "value"]) < 0.1
    assert abs(after.loc[("nees_mean", ""), "value"] / true.summary["aided"]["nees_mean"] - 1) < 0.15
    before = t[t.run == "before"].set_index(["quantity", "sensor"])
    assert before.loc[("nees_mean", ""), "value"] < 0.2 * 9


def test_written_specs_read_back(tuned, tmp_path):
    from irsfusion.tuning import write_specs

    _, res = tuned
    paths = {p.name for p in write_specs(res, tmp_path)}
    assert {"imu_tuned.toml", "gps_tuned.toml", "table.csv", "imu_terms.csv", "allan.csv"} <= paths
    imu, gps = load_imu_spec(str(tmp_path / "imu_tuned.toml")), load_gps_spec(str(tmp_path / "gps_tuned.toml"))
    import dataclasses

    assert dataclasses.replace(imu, source="") == dataclasses.replace(res.imu_spec, source="")
    assert dataclasses.replace(gps, source="") == dataclasses.replace(res.gps_spec, source="")
