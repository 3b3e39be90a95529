"""The registry's state-block hook (Sensor.states, registry.SensorState, state.aux_block): a
sensor's own states composed into the filter's layout, their linear time-invariant dynamics in
the compiled loop through F_aux (errors.fill_aux), discretized exactly (Van Loan 1978).

GIVEN generic blocks added to a filter WHEN the filter runs THEN: with no measurement their
variance follows the analytic solution of their dynamics (random walk P0 + q t; first-order
Gauss-Markov P0 e^(-2t/tau) + sigma^2 (1 - e^(-2t/tau)); the clock pair bias' = drift) and the
Gauss-Markov estimate decays as e^(-t/tau), while the navigation solution is bit for bit that of
the filter without them; a toy sensor declared outside the package (tests/_toy_bias_sensor.py:
an altimeter with a random-walk bias state) joins the registry by one line added at run time,
is simulated on its own stream and estimates its bias within its filter's own sigma."""

import dataclasses
import math

import numpy as np
import pytest

from irsfusion import catalog, navigator, state
from irsfusion.measurements import registry


@pytest.fixture(scope="module")
def sim60():
    from irsfusion.scenario import load_scenario
    from irsfusion.simulate import simulate

    return simulate(load_scenario("short"))


def _setup(sim):
    return navigator.filter_setup(sim.scenario.filter, sim.specs.filter_imu, sim.specs.filter_gps,
                                  sim.specs.filter_baro)


def test_generic_blocks_follow_their_analytic_covariance(sim60):
    sim = sim60
    k = 3000  # 60 s at 50 Hz, on the 1-s covariance grid
    t, th, dv, dt = sim.truth.t[:k + 1], sim.imu.dtheta[:k], sim.imu.dv[:k], sim.dt[:k]
    base = _setup(sim)
    tau, sig, q_rw, p_rw = 20.0, 0.3, 0.01, 0.5
    s_f, s_g = 4.0, 0.2  # a clock pair: bias' = drift + w_f, drift' = w_g (Brown & Hwang Sec. 9.3)
    blocks = (registry.SensorState(state.aux_block("GMX"), [2.0 * sig * sig / tau], [0.1], [[-1.0 / tau]]),
              registry.SensorState(state.aux_block("RWX"), [q_rw], [p_rw], [[0.0]]),
              registry.SensorState(state.aux_block("CLKX", 2, ("b", "d")), [s_f, s_g], [3.0, 0.4],
                                   [[0.0, 1.0], [0.0, 0.0]]))
    setup = registry.add_states(base, blocks)
    lay = setup.layout
    assert lay.n == base.layout.n + 4 and lay.names()[-4:] == ("GMX", "RWX", "CLKX_b", "CLKX_d")
    assert lay.ints.AUX == base.layout.n and lay.ints.W_AUX == base.layout.n_noise
    nav0 = sim.nav0()
    st0 = navigator.aided_start(t, th, dv, dt, nav0, setup)
    est = np.array(st0.est)
    est[lay.block("GMX")] = 1.0
    est[lay.block("CLKX")] = (2.0, 0.5)
    st0 = dataclasses.replace(st0, est=est)
    nav_a, sd_a, est_a = navigator.run_aided_chunk(t, th, dv, dt, st0, setup, final=True)[:3]
    nav_b, sd_b = navigator.run_aided(t, th, dv, dt, nav0, base)[:2]
    T = t[-1] - t[0]
    e2 = math.exp(-2.0 * T / tau)
    i_gm, i_rw, i_c = lay.block("GMX").start, lay.block("RWX").start, lay.block("CLKX").start
    # exact discretization: the analytic solutions to the Van Loan series' accuracy (1e-12 relative)
    assert sd_a[-1, i_gm] ** 2 == pytest.approx(0.01 * e2 + sig * sig * (1.0 - e2), rel=1e-12)
    assert sd_a[-1, i_rw] ** 2 == pytest.approx(p_rw ** 2 + q_rw * T, rel=1e-12)
    # clock pair: P_bb(T) = P_bb0 + P_dd0 T^2 + s_f T + s_g T^3 / 3, P_dd(T) = P_dd0 + s_g T
    assert sd_a[-1, i_c] ** 2 == pytest.approx(9.0 + 0.16 * T * T + s_f * T + s_g * T ** 3 / 3.0, rel=1e-12)
    assert sd_a[-1, i_c + 1] ** 2 == pytest.approx(0.16 + s_g * T, rel=1e-12)
    # the estimates follow the blocks' expectation: e^(-t/tau), b + d t, the random walk still
    assert est_a[-1, i_gm] == pytest.approx(math.exp(-T / tau), rel=1e-12)
    assert est_a[-1, i_c] == pytest.approx(2.0 + 0.5 * T, rel=1e-12)
    assert est_a[-1, i_c + 1] == pytest.approx(0.5, rel=1e-14)
    assert est_a[-1, i_rw] == 0.0
    # no measurement: the navigation does not see P, bit for bit; its sigmas unchanged (decoupled blocks)
    assert np.array_equal(nav_a, nav_b)
    np.testing.assert_allclose(sd_a[:, :base.layout.n], sd_b, rtol=1e-10, atol=0.0)


def test_state_declarations_are_checked():
    with pytest.raises(ValueError, match="a generic block needs F"):
        registry.SensorState(state.aux_block("X1"), [0.1], [1.0])
    with pytest.raises(ValueError, match="qc must be 2 finite values"):
        registry.SensorState(state.aux_block("X2", 2), [0.1], [1.0, 1.0], np.zeros((2, 2)))
    with pytest.raises(ValueError, match="named block's F is the compiled kernel's"):
        registry.SensorState(state.CLK, [1.0, 1.0], [1.0, 1.0], np.zeros((2, 2)))
    with pytest.raises(ValueError, match="not a named block"):
        state.aux_block("CLK")
    with pytest.raises(ValueError, match="generic .aux. blocks come after"):
        state.layout_from_blocks(state.NAV_ERROR + state.IMU_BIAS + (state.aux_block("X3"), state.BARO))


def _toy_scenario(monkeypatch):
    import _toy_bias_sensor as toy

    from irsfusion.config import load_toml
    from irsfusion.resources import bundled_file
    from irsfusion.scenario import scenario_from_mapping

    monkeypatch.setattr(catalog, "SENSORS", catalog.SENSORS + (toy.ENTRY,))
    p = bundled_file("scenarios", "short")
    data = load_toml(p)
    data["altb"] = {"rate_hz": 5.0, "sd_m": 0.5, "bias0_m": 8.0, "bias_rw_m_rt_s": 0.02}
    data.setdefault("filter", {})["altb"] = {"enabled": True, "sd_m": 0.5, "bias_rw_m_rt_s": 0.02}
    return scenario_from_mapping(data, p)


def test_a_streamed_run_with_a_state_owning_sensor_equals_the_whole(monkeypatch):
    """streamsim composes the registry sensors' states at its first chunk as aided_from_sim does:
    the streamed toy run equals the whole one bit for bit (solution, sigmas, estimates with the
    bias state, innovations)."""
    from _stream_equal import assert_streamed_equals_whole
    from irsfusion.pipeline import run_compare
    from irsfusion.streamsim import run_streamed

    sc = _toy_scenario(monkeypatch)
    res = run_compare(sc)
    s = run_streamed(sc, chunk_s=47.0, decimate_s=0.5)
    assert s.chunks > 5 and s.setup.layout.names()[-1] == "ALTB"
    a = assert_streamed_equals_whole(s, res)
    assert (a.sensor == "altb").sum() > 1000


def test_a_sensor_declared_outside_the_package_estimates_its_own_bias(monkeypatch):
    """The toy sensor (tests/_toy_bias_sensor.py) through the registry: its [altb] section
    simulated on its own stream, its [filter.altb] switching it on, its bias state in the
    layout from its ``states`` hook; the filter, with GPS giving the height, estimates the
    simulated bias (8 m, P0 sigma 10 m) within 3 of its own sigmas at the end, and that sigma
    is below a quarter of the prior's (the bias is observed through the GPS height: about the
    GPS vertical sigma, the 0.5-m readings and the baro averaging down over the 8 minutes)."""
    from irsfusion.pipeline import aided_from_sim, filter_config
    from irsfusion.simulate import simulate

    sc = _toy_scenario(monkeypatch)
    sim = simulate(sc)
    alt = sim.sensors["altb"]
    assert len(alt) > 1000 and "altb" in registry.sensors()
    res = aided_from_sim(sim, filter_config(sc))
    lay = res.setup.layout
    ib = lay.block("ALTB").start
    assert lay.names()[-1] == "ALTB" and lay.ints.AUX == ib
    inn = res.innovations
    n_alt = int((inn.sensor == "altb").sum())
    assert len(alt) - 2 <= n_alt <= len(alt) and inn[inn.sensor == "altb"].accepted.mean() > 0.95
    err = res.est[-1, ib] - alt["bias_true_m"].to_numpy()[-1]
    sd = res.sd[-1, ib]
    assert sd < 2.5 and abs(err) < 3.0 * sd, (err, sd)
    # the other sensors' numbers do not move with the toy's stream
    base = simulate(sc.replace(altb=None))  # without [altb]
    assert np.array_equal(sim.imu.dtheta, base.imu.dtheta) and sim.gps.equals(base.gps)


def test_tight_gnss_is_the_registrys_gnss_sensor_and_replaces_the_fixes():
    """The registry line ``gnss``: its declaration's hooks, and while its table is in the
    filter's mapping the loose fixes ``gps`` are dropped (registry.replaced, applied in
    navigator.chunk_measurements for every caller); without it the mapping is unchanged."""
    import types

    import pandas as pd

    from irsfusion.measurements import gnss_tight

    s = registry.sensor("gnss")
    assert s is gnss_tight.SENSOR and s.kind == "table" and s.replaces == ("gps",)
    assert set(s.frames) == {"ned", "wander"} and s.states is not None and s.simulate is not None
    assert "gnss" not in registry.log_sensors()  # its table is the measurement, not a log
    fixes = pd.DataFrame({"t_s": [1.0]})
    setup = types.SimpleNamespace(cfg=None)
    assert registry.replaced(setup, {"gps": fixes, "gnss": object()})["gps"] is None
    assert registry.replaced(setup, {"gps": fixes, "gnss": None})["gps"] is fixes
