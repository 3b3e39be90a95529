"""IMU misalignment / non-orthogonality states (``[filter] misalignment_states``, blocks MG, MA):
the scenario key, the filter's initial sigma and equivalent bias, the exact increment correction,
the frames and error models, and the per-epoch consistency of the consumer filter on ``short``.
The F columns are checked against the nonlinear mechanization in tests/test_errors.py and
tests/test_wander_errors.py (``test_jacobian_misalignment_columns``).
GIVEN the bundled `short` flight, WHEN the filter carries (or does not carry) the misalignment as
states, THEN the figures below hold."""

import dataclasses

import numpy as np
import pytest
from scipy.stats import chi2

from irsfusion import earth, filtercore, state, trajectory
from irsfusion.config import ConfigError
from irsfusion.frames import MISALIGN_GROUPS
from irsfusion.navigator import equivalent_bias, filter_setup
from irsfusion.pipeline import aided_from_sim, aided_table
from irsfusion.scenario import load_scenario
from irsfusion.sensors.imu import corrupt_imu, load_imu_spec
from irsfusion.simulate import simulate

N_RUNS = 8  # seeds 1000..1007 (the scenario's seed on): about 2 s of filter per configuration


@pytest.fixture(scope="module")
def consumer():
    """`short` with the consumer IMU (5 mrad misalignment, 1 % scale factors), its truth, and
    the N_RUNS simulations (seeds fixed) both filters see."""
    sc = load_scenario("short")
    sc = sc.replace(imu=dataclasses.replace(sc.imu, spec="consumer"))
    truth = trajectory.generate(sc.initial, sc.segments, sc.dt)
    return sc, [simulate(sc, seed=sc.seed + i, truth=truth) for i in range(N_RUNS)]


def _anees(sims, cfg, z=None):
    """Per-epoch ANEES over the runs (epochs, 2: 9 states, attitude part) and the epoch times;
    appends to ``z`` each run's final misalignment errors over their sigma (aided.csv columns)."""
    nees, t = [], None
    for s in sims:
        ar = aided_from_sim(s, cfg)
        nees.append(ar.health[["nees", "nees_att"]].to_numpy())
        t = ar.health["t_s"].to_numpy()
        if z is not None:
            row = aided_table(ar, s).iloc[-1]
            z += [(row[f"{g}_{ax}_urad"] - row[f"{g}_true_{ax}_urad"]) / row[f"sd_{g}_{ax}_urad"]
                  for g in MISALIGN_GROUPS for ax in state.MISALIGN_AXES]
    a = np.mean(nees, axis=0)
    ok = ~np.isnan(a[:, 0])  # the epochs with a GPS update (none in the outage)
    return a[ok], t[ok]


def test_consumer_filter_consistent_per_epoch(consumer):
    """GIVEN 8 seeded runs of `short` with the consumer IMU, WHEN the filter carries the
    misalignment as states (with the scenario's scale-factor states and equivalent noise), THEN the
    ANEES of the 9 navigation states is inside its 95 % band [chi2(0.025, 9N)/N, chi2(0.975, 9N)/N]
    (Bar-Shalom et al. 2001 Sec. 5.4.2) as a time mean and on most epochs, and the attitude part
    after the 100-s turn stays inside its 3-dof band on every epoch. Measured at these seeds: 96 %
    of the epochs in band, attitude ANEES after the turn at most 3.66 (band 1.56-4.92); on two other
    seed sets (2000.., 3000..) 97 % / 90 % and 4.39 / 3.06, hence the 85 % floor. Without the states
    (the equivalent bias only: right on average, not per epoch) the attitude ANEES after the turn
    averages 9.5 (6.4 and 27.6 on the other sets): the guard tells the two apart."""
    sc, sims = consumer
    lo9, hi9 = chi2.ppf([0.025, 0.975], 9 * N_RUNS) / N_RUNS
    lo3, hi3 = chi2.ppf([0.025, 0.975], 3 * N_RUNS) / N_RUNS
    z = []
    a, t = _anees(sims, dataclasses.replace(sc.filter, misalignment_states=True), z)
    after_turn = t >= 390.0  # the turn ends at 410 s, the GPS returns at 390 s
    assert lo9 < a[:, 0].mean() < hi9, a[:, 0].mean()  # measured 8.25
    assert np.mean((a[:, 0] >= lo9) & (a[:, 0] <= hi9)) >= 0.85
    assert a[after_turn, 1].max() < hi3, a[after_turn, 1].max()
    # the misalignment estimates at the end (aided.csv against the drawn M): within 3 sigma at
    # the Gaussian rate (96 values: 0.26 outside expected), normalized RMS near 1 (measured all
    # inside, RMS 0.88; 0.99 and 0.89 on the other seed sets)
    z = np.asarray(z)
    assert np.mean(np.abs(z) < 3) > 0.97 and 0.6 < np.sqrt(np.mean(z**2)) < 1.3, (np.mean(np.abs(z) < 3), np.sqrt(np.mean(z**2)))
    b, _ = _anees(sims, dataclasses.replace(sc.filter, misalignment_states=False))
    assert b[after_turn, 1].mean() > hi3, b[after_turn, 1].mean()  # the over-confident filter of before


def test_frames_and_error_models_agree(consumer):
    """The misalignment columns are shared by every frame and model (errors.fill_sensor_blocks,
    filtercore.correct_increments): the NED psi, NED phi and wander psi filters on the same data
    give the same solution to far below its error (measured 0.4 mm wander, 2.1 mm phi, over 480 s
    of a consumer IMU with errors of metres) and the same misalignment estimates (0.04 / 0.14 urad
    of estimates of thousands)."""
    sc, sims = consumer
    cfg = dataclasses.replace(sc.filter, misalignment_states=True)
    ned = aided_from_sim(sims[0], cfg)
    lay = ned.setup.layout
    assert lay.n == 37 and lay.MG is not None and lay.MA is not None
    phi = aided_from_sim(sims[0], dataclasses.replace(cfg, error_model="phi"))
    wsc = sc.replace(nav=dataclasses.replace(sc.nav, frame="wander"))
    wan = aided_from_sim(dataclasses.replace(sims[0], scenario=wsc), cfg)
    assert wan.setup.frame == "wander" and phi.setup.model_name == "phi"
    for other in (phi, wan):
        d = earth.local_ned_offset(ned.nav[:, 0], ned.nav[:, 1], ned.nav[:, 2],
                                   other.nav[:, 0], other.nav[:, 1], other.nav[:, 2])
        assert np.abs(np.array(d)).max() < 0.01
        np.testing.assert_allclose(other.est[:, lay.MG], ned.est[:, lay.MG], rtol=0, atol=1e-6)
    # the estimate moved toward the drawn M (a 5-mrad draw is observable in the turn)
    assert np.any(np.abs(ned.est[-1, lay.MG]) > 1e-3)


def test_increment_correction_inverts_the_sensor_model():
    """filtercore.correct_increments with the true bias, scale factors and misalignment as the
    estimate returns the ideal increments from the corrupted ones: the exact inverse
    (I + S + M)^-1 (x - b dt) of the sensor model x = (I + S + M) w dt + b dt (sensors/imu.py,
    Groves Eq. 4.16-4.18) to round-off (1e-15 relative on increments of 1e-2)."""
    spec = dataclasses.replace(load_imu_spec("consumer"), gyro_arw_deg_rt_h=0.0, accel_vrw_mps_rt_h=0.0)
    rng = np.random.default_rng(5)
    dt = 0.02
    th = rng.normal(0.0, 0.01, (20, 3))
    dv = rng.normal(0.0, 0.2, (20, 3)) + [0.0, 0.0, -9.8 * dt]
    out = corrupt_imu(th, dv, dt, spec, rng)
    lay = state.make_layout(True, misalignment=True)
    est = np.zeros(lay.n)
    est[lay.BG], est[lay.BA] = out.draw.gyro_bias_radps, out.draw.accel_bias_mps2
    est[lay.SG], est[lay.SA] = out.draw.gyro_scale, out.draw.accel_scale
    est[lay.MG] = [out.draw.gyro_misalign[i, j] for i, j in state.MISALIGN_IJ]
    est[lay.MA] = [out.draw.accel_misalign[i, j] for i, j in state.MISALIGN_IJ]
    assert np.abs(est[lay.MG]).max() > 1e-3  # a consumer draw: 5 mrad per off-diagonal
    for k in range(len(th)):
        g, a = filtercore.correct_increments(tuple(out.dtheta[k]), tuple(out.dv[k]), dt, est, lay.ints)
        np.testing.assert_allclose(g, th[k], rtol=0, atol=1e-15)
        np.testing.assert_allclose(a, dv[k], rtol=0, atol=1e-14)


def test_filter_setup_prior_and_equivalent_bias():
    """The states start from the spec's 1-sigma per off-diagonal (consumer: 5 mrad) as random
    constants (no driving noise), and the equivalent bias then leaves the misalignment out: with
    scale-factor and misalignment states the consumer spec has nothing left to carry (no
    asymmetry, no non-linearity), while without them it carries 5 mrad x 0.03 rad/s."""
    spec = load_imu_spec("consumer")
    sc = load_scenario("short")
    cfg = dataclasses.replace(sc.filter, misalignment_states=True)
    fs = filter_setup(cfg, spec)
    lay = fs.layout
    np.testing.assert_allclose(np.sqrt(np.diag(fs.p0)[lay.MG]), 5e-3, rtol=1e-12)
    np.testing.assert_allclose(np.sqrt(np.diag(fs.p0)[lay.MA]), 5e-3, rtol=1e-12)
    assert lay.n_noise == filter_setup(sc.filter, spec).layout.n_noise  # not driven
    assert equivalent_bias(spec, True, True, True) == (0.0, 0.0)
    g, a = equivalent_bias(spec, True, False, False)
    assert g == pytest.approx(5e-3 * 0.03) and a == pytest.approx(5e-3 * 9.80665)
    assert equivalent_bias(spec, True, True, False) == (0.0, a)  # each triad's term left out with its block
    assert lay.names()[lay.MG.start:lay.MG.stop] == tuple(f"MG_{ax}" for ax in state.MISALIGN_AXES)


def test_scenario_key(tmp_path):
    """`[filter] misalignment_states` is read from a scenario (off by default); a value that is
    not a boolean is refused with a message naming the key."""
    assert load_scenario("short").filter.misalignment_states is False
    src = (load_scenario("short").path).read_text()
    good = tmp_path / "mis.toml"
    good.write_text(src.replace("[filter]\n", "[filter]\nmisalignment_states = true\n"))
    assert load_scenario(good).filter.misalignment_states is True
    bad = tmp_path / "bad.toml"
    bad.write_text(src.replace("[filter]\n", '[filter]\nmisalignment_states = "yes"\n'))
    with pytest.raises(ConfigError, match="misalignment_states"):
        load_scenario(bad)
