"""The in-run Gauss-Markov bias drift as states of its own ([filter] bias_gm_states; issue 23).

The IMU's bias is b = b_on + b_gm (sensors/imu.py): a turn-on constant (plus a random walk) and a
first-order Gauss-Markov drift of steady sigma s and correlation time tau. With the option the
filter carries b_gm in the blocks BGM / BAM: F_bb = -1/tau, q = 2 s^2 / tau, entering the attitude /
velocity rows like the turn-on bias (Groves 2013 Sec. 3.4.3; Maybeck 1979 Vol. 1 Sec. 4.9).

GIVEN the error model with the blocks WHEN it is discretized THEN Phi's block is exp(-dt/tau) and
Qd's sigma^2 (1 - exp(-2 dt/tau)) (the exact discretization of a first-order Markov process, Brown &
Hwang 4th ed. Sec. 2.9), and the whole Phi / Qd equal scipy's expm of Van Loan's block matrix.
GIVEN the specs WHEN the filter is set up with and without the option THEN without it nothing
changes (the drift folded into the random walk, the layout without the blocks) and with it the
turn-on bias keeps only its own sigma and random walk. GIVEN the car with the tactical IMU (a
600-s drift) WHEN the covariance analysis and the aided filter run with the states THEN their
sigmas agree (as tests/test_every_sensor.py without them), in the NED and the wander frame.
"""

import dataclasses
import math
import re

import numpy as np
import pytest

from irsfusion import errors, state
from irsfusion.navigator import filter_setup
from irsfusion.scenario import FilterConfig
from irsfusion.sensors.imu import ImuSpec
from irsfusion.units import DPH, UG
from irsfusion.vanloan import discretize, discretize_reference

SPEC = ImuSpec(gyro_bias_sigma_dph=3.0, gyro_bias_gm_sigma_dph=5.0, gyro_bias_gm_tau_s=20.0, gyro_bias_rw_dph_rt_h=0.5,
               gyro_arw_deg_rt_h=0.15, accel_bias_sigma_ug=300.0, accel_bias_gm_sigma_ug=60.0, accel_bias_gm_tau_s=20.0,
               accel_vrw_mps_rt_h=0.03)


def _layout():
    return state.layout_from_blocks(state.NAV_ERROR + state.IMU_BIAS + (state.BARO, state.BGM, state.BAM))


@pytest.mark.parametrize("dt", [0.1, 1.0, 30.0])
def test_discretized_gauss_markov_block_is_exact(dt):
    lay = _layout()
    noise = state.NoiseParams(gyro_arw=1e-4, accel_vrw=1e-3, gyro_gm_sigma=5.0 * DPH, gyro_gm_tau=20.0,
                              accel_gm_sigma=60.0 * UG, accel_gm_tau=20.0)
    nav = np.array([0.64, 0.056, 26.0, 30.0, -5.0, 0.3, 0.96, 0.02, -0.03, 0.27])
    nav[6:] /= np.linalg.norm(nav[6:])
    F, G, Qc = errors.error_matrices("psi", nav, [0.3, -0.2, -9.8], [0.01, -0.02, 0.05], lay, noise)
    gqg = G @ Qc @ G.T
    phi, qd = discretize(F, gqg, dt)
    e = math.exp(-dt / 20.0)
    for sl, s in ((lay.BGM, 5.0 * DPH), (lay.BAM, 60.0 * UG)):
        np.testing.assert_allclose(np.diag(phi[sl, sl]), e, rtol=1e-13)
        np.testing.assert_allclose(np.diag(qd[sl, sl]), s * s * -math.expm1(-2.0 * dt / 20.0), rtol=1e-11)
    # the drift enters like the turn-on bias: the sensed bias is b_on + b_gm (Groves Eq. 14.63 F15, F24)
    np.testing.assert_array_equal(F[lay.ATT, lay.BGM], F[lay.ATT, lay.BG])
    np.testing.assert_array_equal(F[lay.VEL, lay.BAM], F[lay.VEL, lay.BA])
    ref_phi, ref_qd = discretize_reference(F, gqg, dt)
    np.testing.assert_allclose(phi, ref_phi, rtol=1e-10, atol=1e-14 * np.abs(ref_phi).max())  # (expm: round-off of the 2n block)
    np.testing.assert_allclose(qd, ref_qd, rtol=1e-8, atol=1e-13 * np.abs(ref_qd).max())


def test_filter_setup_with_and_without_the_states():
    off = filter_setup(FilterConfig(), SPEC)
    on = filter_setup(FilterConfig(bias_gm_states=True), SPEC)
    si = SPEC.si()
    assert off.layout.BGM is None and off.layout.BAM is None
    assert on.layout.n == off.layout.n + 6
    # off: the drift folded into the random walk, q = 2 s^2 / tau + rw^2, P0 with the drift's sigma
    q_off = 2.0 * si.gyro_bias_gm_sigma_radps**2 / 20.0 + si.gyro_bias_rw_radps_rt_s**2
    np.testing.assert_allclose(off.qc[off.layout.W_BG], q_off, rtol=1e-14)
    np.testing.assert_allclose(np.sqrt(np.diag(off.p0)[off.layout.BG]),
                               math.hypot(si.gyro_bias_sigma_radps[0], si.gyro_bias_gm_sigma_radps), rtol=1e-14)
    # on: the turn-on bias keeps its own sigma and random walk; the drift its steady sigma, q and tau
    lay = on.layout
    np.testing.assert_allclose(on.qc[lay.W_BG], si.gyro_bias_rw_radps_rt_s**2, rtol=1e-14)
    np.testing.assert_allclose(on.qc[lay.W_BA], 0.0, atol=0.0)
    np.testing.assert_allclose(np.sqrt(np.diag(on.p0)[lay.BG]), si.gyro_bias_sigma_radps[0], rtol=1e-14)
    np.testing.assert_allclose(np.sqrt(np.diag(on.p0)[lay.BGM]), 5.0 * DPH, rtol=1e-14)
    np.testing.assert_allclose(np.sqrt(np.diag(on.p0)[lay.BAM]), 60.0 * UG, rtol=1e-14)
    np.testing.assert_allclose(on.qc[lay.W_BGM], 2.0 * (5.0 * DPH) ** 2 / 20.0, rtol=1e-14)
    np.testing.assert_allclose(on.qc[lay.W_BAM], 2.0 * (60.0 * UG) ** 2 / 20.0, rtol=1e-14)
    assert on.tau.BGM == 20.0 and on.tau.BAM == 20.0 and math.isinf(on.tau.BG)
    # a spec without a drift gets no block (the option asks for the spec's Gauss-Markov terms)
    plain = dataclasses.replace(SPEC, accel_bias_gm_sigma_ug=0.0, accel_bias_gm_tau_s=0.0)
    lay2 = filter_setup(FilterConfig(bias_gm_states=True), plain).layout
    assert lay2.BGM is not None and lay2.BAM is None


@pytest.mark.parametrize("frame", ["ned", "wander"])
def test_covariance_analysis_equals_the_filters_sigma_with_gm_states(frame):
    from irsfusion.config import load_toml
    from irsfusion.covariance import NAV_COMPONENTS, covariance_analysis
    from irsfusion.pipeline import run_compare
    from irsfusion.resources import bundled_file
    from irsfusion.scenario import scenario_from_mapping

    p = bundled_file("scenarios", "car")
    d = load_toml(p)
    d.pop("vibration", None)
    d["filter"] = dict(d.get("filter", {}), bias_gm_states=True)
    d["gps"] = dict(d["gps"], outages=[[240.0, 120.0]])
    d["nav"] = {"frame": frame}
    sc = scenario_from_mapping(d, p)
    cov = covariance_analysis(sc)
    res = run_compare(sc)
    assert res.summary["filter"]["bias_gm_states"] is True and res.summary["filter"]["n_states"] >= 22
    idx = np.searchsorted(res.aided.t, cov.t_s.to_numpy() - 1e-9)
    sd = res.aided.sd[idx][:, :9].copy()
    sd[:, 6:9] = np.degrees(sd[:, 6:9])
    r = (cov[[f"aided_sd_{x}" for x in NAV_COMPONENTS]].to_numpy() / sd)[1:]
    # tolerances of tests/test_every_sensor.py (GPS + baro): the linearisation point differs only
    assert np.abs(np.median(r, axis=0) - 1.0).max() < 1.5e-3
    assert np.abs(r - 1.0).max() < 5e-3
    # aided.csv's bias columns: the sensed bias b_on + b_gm, against the simulated total bias
    from irsfusion.pipeline import aided_table

    lay, est = res.aided.setup.layout, res.aided.est
    df = aided_table(res.aided, res.sim)
    np.testing.assert_allclose(df.gyro_bias_x_dph, (est[:, lay.BG.start] + est[:, lay.BGM.start]) / DPH, rtol=1e-12)
    assert (df.gyro_bias_true_x_dph != 0).any()


# the tactical spec with a strong, short in-run drift: 3 deg/h and 200 ug over 60 s (the 8-min flight
# sees eight correlation times; folded into a random walk its sigma would grow 4x over the flight)
GM_TACTICAL = {"gyro_bias_gm_sigma_dph": 3.0, "gyro_bias_gm_tau_s": 60.0, "accel_bias_gm_sigma_ug": 200.0,
               "accel_bias_gm_tau_s": 60.0}
N_MC = 12


def test_monte_carlo_anees_inside_its_band_with_the_truths_bias_model(tmp_path):
    """GIVEN the short flight (8 min) whose IMU has a 60-s Gauss-Markov bias drift and a filter that
    believes the true spec WHEN 12 seeded runs are made with and without the states THEN with them
    the 9-state ANEES (time mean) is inside the 95 % band of a mean of 12 chi-square(9) values and
    >= 90 % of the epochs are (measured 9.43, 99 %); without them the random-walk model of the drift
    is conservative (measured 7.25, 66 % of the epochs; attitude part 2.01 against 3.89 with the
    states), the case issue 23 found on the 1-h hold."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from irsfusion.montecarlo import campaign_summary, chi2_band, run_campaign
    from irsfusion.resources import bundled_file
    from irsfusion.scenario import load_scenario
    from irsfusion.sensors.imu import load_imu_spec

    text = bundled_file("models", "tactical").read_text()
    for k, v in GM_TACTICAL.items():  # the bundled file's key lines, values replaced
        text = re.sub(rf"^{k} = [0-9.]+", f"{k} = {v!r}", text, count=1, flags=re.M)
    (tmp_path / "imu_gm.toml").write_text(text)
    assert load_imu_spec(str(tmp_path / "imu_gm.toml")) == dataclasses.replace(load_imu_spec("tactical"), **GM_TACTICAL)
    sc0 = load_scenario("short")
    sc0 = dataclasses.replace(sc0, imu=dataclasses.replace(sc0.imu, spec=str(tmp_path / "imu_gm.toml")))
    lo, hi = chi2_band(N_MC, 9)
    got = {}
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as ex:
        for gm in (False, True):
            sc = dataclasses.replace(sc0, filter=dataclasses.replace(sc0.filter, bias_gm_states=gm))
            got[gm] = campaign_summary(run_campaign(sc, N_MC, executor=ex, covariance=False))["anees"]
    on, off = got[True]["nees"], got[False]["nees"]
    assert lo < on["mean"] < hi and on["frac_epochs_in_band"] >= 0.9, on
    assert off["mean"] < on["mean"] and off["frac_epochs_in_band"] < 0.9, off
