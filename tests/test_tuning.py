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


def test_cli_and_api(tuned_zupt, tmp_path, capsys):
    """The command writes the files and prints the table; the API gives the same specs (the same
    seed and iterations, the same result; one matching step each, to keep the test short). On
    the 5-min-hold log of ``tuned_zupt`` (645 s, not the 1-h hold's 3945 s: the command and the
    API tune it twice more: the call 21.2 s on the long log, 3.8 s here, pytest --durations under
    load): what is asserted is the
    plumbing -- the files written, the table printed, the API's specs equal to the files the
    command wrote, key by key -- not the identification (test_claimed_terms_are_within_a_factor_of_
    the_truth asserts that on the long hold). A difference between the two paths (seed, iterations,
    a key the command drops or writes wrongly) changes the compared specs on any log: on this one
    the ARW, VRW and the GPS sigmas are tuned away from the run file's 10x-wrong values (asserted
    below, so that the equality compares tuned values, not two copies of the run file's), the GPS
    Gauss-Markov terms dropped to 0, the rest kept in both."""
    import dataclasses

    import irsfusion
    from irsfusion.cli import main

    base, res = tuned_zupt
    out = tmp_path / "out"
    assert main(["tune", str(base / "run.toml"), "--out", str(out), "--iterations", "1", "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "gyro_arw_deg_rt_h" in text and "nis_mean" in text and (out / "gps_tuned.toml").is_file()
    assert "velocity_sd_mps" in text and (out / "filter_tuned.toml").is_file()  # the run file has ZUPT on
    api = irsfusion.tune(base / "run.toml", iterations=1)
    assert set(api.tables) >= {"table", "imu_terms", "gps_terms", "gps_iterations", "allan"}
    assert api.imu_spec == dataclasses.replace(load_imu_spec(str(out / "imu_tuned.toml")), source=api.imu_spec.source)
    assert api.gps_spec == dataclasses.replace(load_gps_spec(str(out / "gps_tuned.toml")), source=api.gps_spec.source)
    wrong_imu, wrong_gps = load_imu_spec(str(base / "imu_wrong.toml")), load_gps_spec(str(base / "gps_wrong.toml"))
    for spec, wrong, keys in ((api.imu_spec, wrong_imu, ("gyro_arw_deg_rt_h", "accel_vrw_mps_rt_h")),
                              (api.gps_spec, wrong_gps, ("sigma_h_m", "sigma_v_m"))):
        for k in keys:
            assert not 1 / FACTOR < getattr(spec, k) / getattr(wrong, k) < FACTOR, k  # tuned, not the run file's
    assert api.imu_spec == res.imu_spec  # the IMU part does not depend on the GPS iterations
    assert api.zupt is not None and api.zupt.enabled


ZUPT_SD_WRONG_MPS, ZARU_SD_WRONG_DPH = 0.1, 10.0  # 10x the ZuptConfig defaults (0.01 m/s, 1 deg/h)


@pytest.fixture(scope="module")
def tuned_zupt(tmp_path_factory):
    """A 5-min hold (300 ZUPT and 300 ZARU updates, one a second) and the flight, the run file's
    ZUPT and ZARU sigmas 10x the defaults (the IMU's bias instability is not identified in 5 min:
    its terms stay 10x wrong, which the ZUPT / ZARU matching absorbs)."""
    from irsfusion.tuning import tune

    base = tmp_path_factory.mktemp("tune_zupt")
    run = _example().make(base, seed=5, hold_s=300.0, zupt_sd_mps=ZUPT_SD_WRONG_MPS, zaru_sd_dph=ZARU_SD_WRONG_DPH)
    return base, tune(run)


def test_zupt_and_zaru_sigmas_matched(tuned_zupt, tmp_path):
    """GIVEN a stationary period and ZUPT / ZARU sigmas 10x too large (their NIS far below the band)
    WHEN tuned THEN both are claimed (300 updates), each one's mean NIS in the tuned run is inside the
    95 % band of its mean, and filter_tuned.toml applied to the run file gives the tuned [filter.zupt]."""
    from irsfusion import recorded
    from irsfusion.tuning import apply_filter_fragment, write_specs

    base, res = tuned_zupt
    t = res.table.set_index(["run", "quantity", "sensor"])
    for sensor in ("zupt", "zaru"):
        assert t.loc[("before", "nis_mean", sensor), "inside"] == 0  # 10x too large: NIS ~ 0.01-0.04
        assert t.loc[("after", "nis_mean", sensor), "inside"] == 1, t.loc[("after", "nis_mean", sensor)]
    zt = res.tables["zupt_terms"].set_index("key")
    assert zt.identified.all() and (zt.n_updates >= 100).all()
    assert res.zupt.velocity_sd_mps < ZUPT_SD_WRONG_MPS / 10 and res.zupt.angular_rate_sd_dph < ZARU_SD_WRONG_DPH
    write_specs(res, tmp_path)
    rf = apply_filter_fragment(recorded.load_runfile(base / "run.toml"), tmp_path / "filter_tuned.toml")
    assert rf.filter.zupt == res.zupt


def test_pseudo_claim_rule_and_fragment_errors(tuned_zupt, tmp_path):
    """The claim rule by hand: the mean of n_eff independent chi-square(3) values has relative
    1-sigma sqrt(2 / (3 n_eff)): 0.198 at 17 (claimed), 0.204 at 16 (not); a fragment with another
    table, or a bad value, is refused naming the file (and the key)."""
    from irsfusion import recorded
    from irsfusion.config import ConfigError
    from irsfusion.tuning import apply_filter_fragment, pseudo_claimed

    assert pseudo_claimed({"n_eff": 17.0})[0] and not pseudo_claimed({"n_eff": 16.0})[0]
    assert abs(pseudo_claimed({"n_eff": 17.0})[1] - math.sqrt(2 / 51)) < 1e-12
    assert not pseudo_claimed(None)[0]
    rf = recorded.load_runfile(tuned_zupt[0] / "run.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[filter.nhc]\nsd_mps = 0.1\n")
    with pytest.raises(ConfigError, match="bad.toml"):
        apply_filter_fragment(rf, bad)
    bad.write_text("[filter.zupt]\nvelocity_sd_mps = -1.0\n")
    with pytest.raises(ConfigError, match="bad.toml: filter.zupt"):
        apply_filter_fragment(rf, bad)


def test_fragment_carries_the_bias_model(tuned_zupt, tmp_path):
    """tune(..., bias_gm_states=True) (``irsfusion tune --bias-gm-states``): filter_tuned.toml says
    ``[filter] bias_gm_states = true`` with the Gauss-Markov terms it was tuned with (claimed or not),
    and applied to the run file it switches the states on; without it the fragment has no [filter]
    key (as before) and leaves the run file's setting; a non-boolean value is refused naming the key."""
    import dataclasses

    from irsfusion import recorded
    from irsfusion.config import ConfigError
    from irsfusion.tuning import apply_filter_fragment, filter_fragment

    base, res = tuned_zupt
    rf = recorded.load_runfile(base / "run.toml")
    assert not rf.filter.bias_gm_states and not res.bias_gm_states
    plain = filter_fragment(res)
    assert "bias_gm_states" not in plain
    on = filter_fragment(dataclasses.replace(res, bias_gm_states=True))
    assert "bias_gm_states = true" in on and "gyro_bias_gm_tau_s" in on and "accel_bias_gm_sigma_ug" in on
    for text, want in ((plain, False), (on, True)):
        (tmp_path / "f.toml").write_text(text)
        out = apply_filter_fragment(rf, tmp_path / "f.toml")
        assert out.filter.bias_gm_states is want and out.filter.zupt == res.zupt
    (tmp_path / "f.toml").write_text(on.replace("bias_gm_states = true", 'bias_gm_states = "yes"'))
    with pytest.raises(ConfigError, match="f.toml: filter.bias_gm_states"):
        apply_filter_fragment(rf, tmp_path / "f.toml")


def test_floored_zaru_reason_names_the_arw_part():
    """A ZARU sigma floored while Mehra's R_hat is positive (the drive log: R_hat 4.5e-7 (rad/s)^2
    against the R's fixed part ARW^2 / window_s = 1.55e-6 for ARW 3.03 deg/sqrt(h) and a 0.5-s
    window): the reason names that fixed part with its value, not "smaller than H P- H^T alone";
    a ZUPT floored with R_hat <= 0 keeps that wording."""
    import dataclasses

    from irsfusion.measurements.zupt import ZuptConfig
    from irsfusion.sensors.imu import ImuSpec
    from irsfusion.tuning import _pseudo_terms

    imu = dataclasses.replace(ImuSpec(), gyro_arw_deg_rt_h=3.03)
    z0 = ZuptConfig(enabled=True, window_s=0.5, angular_rate=True)
    zc = dataclasses.replace(z0, velocity_sd_mps=1e-4, angular_rate_sd_dph=1e-3)
    st = {"zupt": {"n": 353, "n_eff": 100.0, "k": 0.711, "r_hat": -7.1e-6},
          "zaru": {"n": 71, "n_eff": 71.0, "k": 0.402, "r_hat": 4.51e-7}}
    _, t = _pseudo_terms(z0, zc, ["zupt", "zaru"], st, {"zupt": True, "zaru": True}, imu)
    white = (3.03 * math.pi / 180 / 60) ** 2 / 0.5  # (rad/s)^2: N^2 / tau, IEEE 952 Annex C
    zaru, zupt = t.set_index("sensor").loc["zaru"], t.set_index("sensor").loc["zupt"]
    assert not zaru.identified and f"ARW^2 / window_s = {white:.3g}" in zaru.reason and "alone" not in zaru.reason
    assert not zupt.identified and "smaller than H P- H^T alone" in zupt.reason
