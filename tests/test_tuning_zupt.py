"""The tuner's ZUPT / ZARU matching, its fragment of [filter] keys, and the command and API plumbing
(issue 23: ``irsfusion tune``, irsfusion.tuning), on examples/make_tune_log.py's log with a 5-min
hold (645 s). Split from tests/test_tuning.py (the 1-h hold's identification) so that the two
module fixtures, each a tune of its own log, run on the two xdist workers at once under
``--dist loadfile`` (issue 26, the suite's time)."""

from __future__ import annotations

import math

import pytest

from irsfusion.sensors.gps import load_gps_spec
from irsfusion.sensors.imu import load_imu_spec

from test_tuning import FACTOR, _example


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


def test_cli_and_api(tuned_zupt, tmp_path, capsys):
    """The command writes the files and prints the table; the API gives the same specs (the same
    seed and iterations, the same result; one matching step each, to keep the test short). On
    the 5-min-hold log of ``tuned_zupt`` (645 s, not the 1-h hold's 3945 s: the command and the
    API tune it twice more: the call 21.2 s on the long log, 3.8 s here, pytest --durations under
    load): what is asserted is the
    plumbing -- the files written, the table printed, the API's specs equal to the files the
    command wrote, key by key -- not the identification (tests/test_tuning.py::
    test_claimed_terms_are_within_a_factor_of_the_truth asserts that on the long hold). A
    difference between the two paths (seed, iterations, a key the command drops or writes
    wrongly) changes the compared specs on any log: on this one the ARW, VRW and the GPS sigmas
    are tuned away from the run file's 10x-wrong values (asserted below, so that the equality
    compares tuned values, not two copies of the run file's), the GPS Gauss-Markov terms dropped
    to 0, the rest kept in both."""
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
