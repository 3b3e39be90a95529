"""The stacked epoch update (measurements.stacked) against sequential updates, and the compiled
GPS epoch (measurements.gps.gps_epoch_kernel) against the measurement models' own ``measure``.

With a block-diagonal R, one stacked Kalman update equals the sequential updates of its blocks
(Brown & Hwang Sec. 4.5), and the conditional innovation of a block given the accepted ones is
the sequential filter's innovation (Gaussian conditioning): the figures below must agree to
round-off (1e-9 relative on well-conditioned random problems)."""

import dataclasses
import math

import numpy as np
import pytest

from irsfusion import filtercore, kalman
from irsfusion.measurements import stacked
from irsfusion.measurements.base import Epoch, Measurement, apply_epoch


class _Fixed(Measurement):
    """A measurement model returning given (z, H, R)."""

    def __init__(self, name, z, H, R, after=None):
        self.name, self.dim, self._zhr = name, len(z), (np.asarray(z, float), np.asarray(H, float), np.asarray(R, float))
        self.after = after
        self.rows = np.array([1])

    def measure(self, j, ep):
        z, H, R = self._zhr
        return z.copy(), H.copy(), R.copy()


def _problem(rng, n=19, dims=(3, 3, 1)):
    a = rng.standard_normal((n, n))
    P = a @ a.T / n + np.eye(n) * 0.1
    blocks = []
    for d in dims:
        H = np.zeros((d, n))
        cols = rng.choice(n, size=5, replace=False)
        H[:, cols] = rng.standard_normal((d, 5))
        r = np.diag(rng.uniform(0.5, 2.0, d))
        blocks.append((H, r))
    return P, blocks


def _ep(n):
    return Epoch(0.0, np.zeros(10), np.zeros(n), np.zeros(6), 1.0)


@pytest.mark.parametrize("scale_b, expect", [(1.0, (True, True, True)), (40.0, (True, False, True)),
                                             ("first", (False, None, True))])
def test_stacked_equals_sequential_with_gating(scale_b, expect):
    """GIVEN three blocks (3-D, 3-D after the first, 1-D) WHEN the second block's innovation is
    small, large or the first block is an outlier THEN the stacked update's x, P, NIS and
    innovations equal the sequential ones (apply_epoch), and the same blocks are accepted,
    rejected or skipped."""
    rng = np.random.default_rng(7)
    P, blocks = _problem(rng)
    n = P.shape[0]
    x_true = rng.standard_normal(n) * np.sqrt(np.diag(P))
    zs = [H @ x_true + rng.standard_normal(len(H)) * np.sqrt(np.diag(R)) for H, R in blocks]
    if scale_b == "first":
        zs[0] = zs[0] + 100.0
    else:
        zs[1] = zs[1] * scale_b
    models = [_Fixed("a", zs[0], *blocks[0]), _Fixed("b", zs[1], *blocks[1], after="a"), _Fixed("c", zs[2], *blocks[2])]
    group = [(m, 0) for m in models]
    gate = stacked.Gate(0.9999)
    P1, P2 = P.copy(), P.copy()
    x1, done1 = apply_epoch(group, _ep(n), np.zeros(n), P1, lambda H: H, gate)
    x2, done2 = stacked.stacked_epoch(group, _ep(n), P2, lambda H: H, gate)
    assert [m.name for m, _ in done1] == [m.name for m, _ in done2]
    got = {m.name: inn.accepted for m, inn in done2}
    for name, want in zip("abc", expect):
        assert got.get(name) == want
    for (_, i1), (_, i2) in zip(done1, done2):
        assert i2.nis == pytest.approx(i1.nis, rel=1e-9)
        np.testing.assert_allclose(i2.y, i1.y, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(i2.S, i1.S, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(x2, x1, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(P2, P1, rtol=1e-9, atol=1e-12)


def test_gate_blocks_rejects_what_its_threshold_says():
    """GIVEN one 2-D block with S = I + R and y = (3, 4) THEN NIS = 25 / 2 exactly; accepted
    under a threshold of 13, rejected under 12 (no row kept)."""
    P = np.eye(4)
    H = np.zeros((2, 4))
    H[0, 0] = H[1, 1] = 1.0
    z, R = np.array([3.0, 4.0]), np.eye(2)
    for thr, ok in ((13.0, True), (12.0, False)):
        st, nis, yb, sb, keep = np.zeros(1, np.int64), np.zeros(1), np.zeros((1, 3)), np.zeros((1, 3, 3)), np.zeros(2, np.int64)
        k = stacked.gate_blocks(P, z, H, R, 2, np.array([0]), np.array([2]), np.array([-1]), np.array([thr]), st, nis, yb,
                                sb, keep)
        assert nis[0] == pytest.approx(12.5)
        assert (k == 2) == ok and st[0] == (stacked.ACCEPTED if ok else stacked.REJECTED)


@pytest.mark.parametrize("model, gps_states, per_fix_var, lever_states, toff_states",
                         [("psi", False, False, False, False), ("phi", True, True, False, False),
                          ("psi", True, False, True, False), ("psi", True, False, False, True)])
def test_compiled_gps_epoch_equals_measurement_models(model, gps_states, per_fix_var, lever_states, toff_states):
    """GIVEN a filter mid-flight (the short scenario's state after 300 s of aiding, lever arm,
    a fix older than the IMU sample) WHEN one GPS epoch (position + velocity) goes through the
    compiled kernel and through GpsPosition/GpsVelocity.measure + the stacked generic path THEN
    the accepted rows, NIS, innovations, their sd and the Kalman update agree to round-off."""
    from irsfusion import navigator
    from irsfusion.measurements import gps as mg
    from irsfusion.scenario import load_scenario
    from irsfusion.simulate import simulate

    sc = load_scenario("short")
    cfg = dataclasses.replace(sc.filter, error_model=model, gps_error_states=gps_states,
                              gps_lever_arm_states=lever_states, gps_time_offset_states=toff_states)
    sim = simulate(dataclasses.replace(sc, filter=cfg))
    setup = navigator.filter_setup(cfg, sim.imu_spec, sim.gps_spec, sim.baro_spec)
    assert (setup.layout.LEVER is not None) == lever_states
    k = 30000 if len(sim.dt) > 30000 else len(sim.dt) // 2
    nav, sd, est, _, _, st = navigator.run_aided_chunk(sim.truth.t[:k + 1], sim.imu.dtheta[:k], sim.imu.dv[:k],
                                                       sim.dt[:k], navigator.aided_start(sim.truth.t, sim.imu.dtheta,
                                                                                         sim.imu.dv, sim.dt, sim.nav0(),
                                                                                         setup), setup,
                                                       navigator.measurements_in(sim.gps, sim.truth.t[:k + 1]), None,
                                                       sc.gps.lever_arm_m, True, final=False)
    rng = np.random.default_rng(3)
    i = int(np.argmin(np.abs(sim.gps["t_s"].to_numpy() - sim.truth.t[k])))
    g = sim.gps.iloc[i:i + 1].copy()
    g["t_s"] = sim.truth.t[k] - 0.004  # older than the IMU sample: the INS is moved back
    if per_fix_var:
        for c in ("sd_north_m", "sd_east_m", "sd_down_m"):
            g[c] = 4.0 + rng.uniform(0, 1, len(g))
        for c in ("sd_vn_mps", "sd_ve_mps", "sd_vd_mps"):
            g[c] = 0.2 + rng.uniform(0, 0.1, len(g))
    t = sim.truth.t[k - 1:k + 2]
    pos, vel = mg.gps_for_chunk(setup, t, g, np.array([1.5, -0.5, -2.0]), True)
    j = 0
    est1 = st.est.copy() + (0.3 if gps_states else 0.0)
    if lever_states:
        est1[setup.layout.LEVER] = (0.2, -0.1, 0.3)  # an estimated lever-arm correction
    if toff_states:
        est1[setup.layout.TOFF] = 0.08  # an estimated time-tag lag, s
    ep1 = Epoch(float(t[1]), st.nav.copy(), est1, st.prev.copy(), float(sim.dt[k - 1]), float(t[1]) - 7.0,
                st.acc.copy())  # acc: with the lag state, the averaged f^n of the velocity row
    assert (st.acc[filtercore.ACC_FW] > 0.9) == toff_states  # 300 s of samples: the average's weight ~1
    ep2 = dataclasses.replace(ep1, nav=ep1.nav.copy(), est=ep1.est.copy())
    gate = stacked.Gate(setup.gate_probability)
    needs_T = setup.error_model.needs_T
    lay = setup.layout
    from irsfusion import errors
    from irsfusion.state import ALT, LAT, VD, VE, VN

    T = np.empty((lay.n, lay.n))

    def to_model(H):
        if needs_T:
            errors.fill_T(T, ep1.nav[LAT], ep1.nav[ALT], ep1.nav[VN], ep1.nav[VE], ep1.nav[VD], lay.ints, 1.0)
            return H @ T
        return H

    P1, P2 = st.P.copy(), st.P.copy()
    x1, done = stacked.stacked_epoch([(pos, j), (vel, j)], ep1, P1, to_model, gate)
    pdat, vdat, par = mg.fast_data(pos, vel, needs_T, gate)
    stb, nis, yb, sb, g_rec = np.zeros(2, np.int64), np.zeros(2), np.zeros((2, 3)), np.zeros((2, 3, 3)), np.zeros((2, 10))
    t_decay, kacc, ig, zc, hc, rc = mg.gps_epoch_kernel(ep2.nav, ep2.est, ep2.prev, ep2.dt_prev, ep2.acc, ep2.t, ep2.t_decay, j, True,
                                                        (pdat, vdat, par), lay.ints, P2,
                                                        (np.empty((lay.n, lay.n)), stb, nis, yb, sb, g_rec),
                                                        0)  # scratch a plain tuple (GateScratch's fields), as gps_run passes it:
    # the specialization the aided loop runs (a named tuple would compile another one, ~10 s)
    assert [inn.accepted for _, inn in done] == [True, True] and kacc == 6 and ig == 2
    if gps_states:  # the Gauss-Markov estimate decayed to the epoch in both
        assert t_decay == ep1.t_decay == ep1.t
    np.testing.assert_allclose(ep2.est, ep1.est, rtol=1e-12)
    for b, (_, inn) in enumerate(done):
        assert nis[b] == pytest.approx(inn.nis, rel=1e-9)
        np.testing.assert_allclose(yb[b], inn.y, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(g_rec[b, 7:10], np.sqrt(np.diag(inn.S)), rtol=1e-9)
    x2, P2n = kalman.update_rows(np.zeros(lay.n), P2, zc, rc, hc)
    np.testing.assert_allclose(x2, x1, rtol=1e-9, atol=1e-12 * np.abs(x1).max())
    np.testing.assert_allclose(0.5 * (P2n + P2n.T), P1, rtol=1e-9, atol=1e-15)


def test_fast_and_generic_paths_give_the_same_run(monkeypatch):
    """GIVEN the short flight WHEN the aided filter runs with the compiled GPS epoch and with
    the generic measurement path (the same models as subclasses, which the fast path does not
    take) THEN navigation, sd, estimates and innovations agree to round-off amplified by the
    closed loop (1e-6 m / 1e-8 m/s / 1e-9 rad)."""
    from _generic_gps import force_generic_gps
    from irsfusion import navigator
    from irsfusion.scenario import load_scenario
    from irsfusion.simulate import simulate

    sc = load_scenario("short")
    sim = simulate(sc)
    setup = navigator.filter_setup(sc.filter, sim.imu_spec, sim.gps_spec, sim.baro_spec)
    args = (sim.truth.t, sim.imu.dtheta, sim.imu.dv, sim.dt, sim.nav0(), setup, sim.gps, sim.baro, sc.gps.lever_arm_m,
            sc.filter.gps_velocity)
    fast = navigator.run_aided(*args)
    force_generic_gps(monkeypatch)
    slow = navigator.run_aided(*args)
    assert len(fast[3]) == len(slow[3]) > 1000
    assert (fast[3].accepted == slow[3].accepted).all()
    np.testing.assert_allclose(fast[3].nis, slow[3].nis, rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(fast[0][:, :2], slow[0][:, :2], atol=1e-6 / 6.4e6)  # lat, lon: 1e-6 m
    np.testing.assert_allclose(fast[0][:, 2], slow[0][:, 2], atol=1e-6)
    np.testing.assert_allclose(fast[0][:, 3:6], slow[0][:, 3:6], atol=1e-8)
    np.testing.assert_allclose(fast[0][:, 6:], slow[0][:, 6:], atol=1e-9)
    np.testing.assert_allclose(fast[1], slow[1], rtol=1e-7)
    np.testing.assert_array_equal(fast[4][0], slow[4][0])
    assert math.isfinite(fast[1][-1, 0])
