"""The compiled GPS epoch loop (measurements.gps.gps_run) with the registry's generic state
blocks (state.aux_block: a sensor's own states, F_aux in filtercore.KernelModel).

GIVEN a filter whose layout carries generic blocks -- the toy altimeter's random-walk bias
(tests/_toy_bias_sensor.py), coupled to the navigation error through its own measurement, or
decoupled Gauss-Markov / random-walk / clock blocks with no measurement -- WHEN the NED filter
runs its GPS epochs on the compiled path (gps_run: the Van Loan step of the whole F, F_aux
included, and the blocks' estimates propagated, E[x+] = Phi_aux E[x]; Groves 2013 Sec. 3.2.3)
and, the same run, on the generic measurement path (stacked_epoch, filterpy's update algebra)
THEN the compiled path is taken and both give the same navigation solution, sigmas and
estimates (state and covariance) to 1e-12 relative, and the same innovations."""


import numpy as np
import pytest

from irsfusion import navigator, state
from _generic_gps import force_generic_gps
from irsfusion.measurements import gps as mg
from irsfusion.measurements import registry


def _count_gps_run(monkeypatch):
    """gps_run wrapped: the number of its calls and of the epochs it ran (span)."""
    real = mg.gps_run
    calls = [0, 0]

    def spy(*a):
        out = real(*a)
        calls[0] += 1
        calls[1] += out[0] - a[11][0] + (1 if out[1] else 0)
        return out

    monkeypatch.setattr(mg, "gps_run", spy)
    return calls


def _close(a, b, what):
    """a equals b to 1e-12 relative (of each column's scale; the closed loop over the run)."""
    scale = np.maximum(np.abs(b).max(axis=0), 1e-300)
    err = (np.abs(a - b) / scale).max()
    assert err <= 1e-12, (what, err)


def _compare(fast, slow, n_fast_epochs, calls):
    assert calls[0] > 0 and calls[1] >= n_fast_epochs, calls  # the compiled path ran those epochs
    for i, what in enumerate(("nav", "sd", "est")):
        _close(fast[i], slow[i], what)
    a, b = fast[3], slow[3]
    assert len(a) == len(b) and (a.sensor.to_numpy() == b.sensor.to_numpy()).all()
    assert (a.accepted.to_numpy() == b.accepted.to_numpy()).all()
    np.testing.assert_allclose(a.nis.to_numpy(), b.nis.to_numpy(), rtol=1e-9, atol=1e-12)
    if len(fast) > 4:  # run_aided's NEES epochs and their posterior P
        assert np.array_equal(fast[4][0], slow[4][0])
        _close(fast[4][1].reshape(len(fast[4][1]), -1), slow[4][1].reshape(len(slow[4][1]), -1), "NEES P")


@pytest.fixture(scope="module")
def short_sim():
    from irsfusion.scenario import load_scenario
    from irsfusion.simulate import simulate

    return simulate(load_scenario("short"))


def test_gps_run_with_decoupled_generic_blocks_equals_the_generic_path(short_sim, monkeypatch):
    sim = short_sim
    sc = sim.scenario
    base = navigator.filter_setup(sc.filter, sim.specs.filter_imu, sim.specs.filter_gps, sim.specs.filter_baro)
    tau, sig = 20.0, 0.3
    blocks = (registry.SensorState(state.aux_block("GMX"), [2.0 * sig * sig / tau], [0.1], [[-1.0 / tau]]),
              registry.SensorState(state.aux_block("CLKX", 2, ("b", "d")), [4.0, 0.2], [3.0, 0.4],
                                   [[0.0, 1.0], [0.0, 0.0]]))
    setup = registry.add_states(base, blocks)
    assert setup.layout.ints.AUX == base.layout.n
    k = 120 * 50  # the first 120 s (50 Hz): 120 GPS epochs
    tr = sim.truth
    args = (tr.t[:k + 1], sim.imu.dtheta[:k], sim.imu.dv[:k], sim.dt[:k], sim.nav0(), setup, sim.gps, sim.baro,
            sc.gps.lever_arm_m, True)
    with monkeypatch.context() as mp:
        calls = _count_gps_run(mp)
        fast = navigator.run_aided(*args)
    with monkeypatch.context() as mp:
        force_generic_gps(mp)
        none = _count_gps_run(mp)
        slow = navigator.run_aided(*args)
    assert none[0] == 0
    _compare(fast, slow, 100, calls)
    # the blocks have no measurement: their sigmas are the analytic P0 e^(-2t/tau) + sig^2 (1 - e^(-2t/tau))
    T = tr.t[k] - tr.t[0]
    e2 = np.exp(-2.0 * T / tau)
    i_gm = setup.layout.block("GMX").start
    assert fast[1][-1, i_gm] ** 2 == pytest.approx(0.01 * e2 + sig * sig * (1.0 - e2), rel=1e-12)


def test_gps_run_with_a_state_owning_sensor_equals_the_generic_path(monkeypatch):
    """The toy altimeter at 3 Hz (its epochs meet the 1-Hz GPS fixes every 17 s only, so most
    GPS epochs are fast ones) with its bias state, whose covariance the GPS updates move through
    the cross-covariance its own rows build."""
    import _toy_bias_sensor as toy

    from irsfusion.config import load_toml
    from irsfusion.pipeline import aided_from_sim, filter_config
    from irsfusion.resources import bundled_file
    from irsfusion.scenario import scenario_from_mapping
    from irsfusion.simulate import simulate

    with registry.extended([toy.SENSOR]):  # the public scope of a user sensor (registry.extended)
        p = bundled_file("scenarios", "short")
        data = load_toml(p)
        data["altb"] = {"rate_hz": 3.0, "sd_m": 0.5, "bias0_m": 8.0, "bias_rw_m_rt_s": 0.02}
        data.setdefault("filter", {})["altb"] = {"enabled": True, "sd_m": 0.5, "bias_rw_m_rt_s": 0.02}
        data["segment"] = data["segment"][:2]  # the hold and the takeoff roll: 100 s
        data["gps"]["outages"] = []
        sc = scenario_from_mapping(data, p)
        sim = simulate(sc)
        cfg = filter_config(sc)
        with monkeypatch.context() as mp:
            calls = _count_gps_run(mp)
            fast = aided_from_sim(sim, cfg)
        with monkeypatch.context() as mp:
            force_generic_gps(mp)
            slow = aided_from_sim(sim, cfg)
    lay = fast.setup.layout
    ib = lay.block("ALTB").start
    assert lay.ints.AUX == ib
    res = [(r.nav, r.sd, r.est, r.innovations) for r in (fast, slow)]
    _compare(res[0], res[1], 80, calls)
    h = [r.health.select_dtypes("number").to_numpy() for r in (fast, slow)]
    _close(h[0], h[1], "health (NEES)")
    assert (fast.innovations.sensor == "altb").sum() > 250
    assert abs(fast.est[-1, ib] - fast.est[0, ib]) > 0.1  # the bias state was estimated (moved)
