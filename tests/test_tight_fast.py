"""The compiled tight epoch (measurements/tight_fast.py, issue 29's cost) against its reference,
the Python path (stacked.stacked_epoch: the clock-jump test of gnss_tight.clock_jump_reset, the
compiled gates, filterpy's Joseph update).

GIVEN a tight flight (tight_mc cut to 70 s: the hold and the take-off roll; a 300-m receiver
clock jump at 40 s in one case) in each error model (psi, phi) and frame
(NED, wander azimuth) WHEN every receiver epoch is first run through the Python path on copies of
the filter's state, then through the compiled path on the state itself THEN the two give the same
error estimate, posterior covariance, clock estimate and the same verdicts: |dx_i| and |dP_ij| <=
1e-12 in units of the prior sigmas of the update (sqrt(P_ii), sqrt(P_ii P_jj), after a
clock reset's P_bb += m^2), NIS to 1e-12 relative, every
accept / reject decision and clock jump identical (at the jump's reset epoch, where S is ~1e4
times worse conditioned, x to 1e4 x 1e-12). (Only round-off differs: written-out products
against filterpy's BLAS calls; measured <= 3e-14.) The satellites' transmit-time states of the
compiled light-time solution equal sky.transmit_states' to 1e-12 relative (1e-5 m), and the
environment variable refuses a value other than compiled / python, naming itself.
"""

import copy
import dataclasses
from pathlib import Path

import numpy as np
import pytest

TOL = 1e-12
SCEN = Path(__file__).resolve().parents[1] / "scenarios"


def _scenario(model, frame, jump=False):
    from irsfusion.config import load_toml
    from irsfusion.scenario import scenario_from_mapping

    d = load_toml(SCEN / "tight_mc.toml")
    d["segment"] = copy.deepcopy(d["segment"][:2])
    d["filter"]["error_model"] = model
    d.setdefault("nav", {})["frame"] = frame
    if jump:
        d["gnss_fault"] = [{"kind": "clock_jump", "start_s": 40.0, "size_m": 300.0}]
    return scenario_from_mapping(d, SCEN / "tight_mc.toml")


def _spied_run(sc, monkeypatch):
    """The aided run with every compiled epoch checked against the Python path on copies."""
    from irsfusion import pipeline
    from irsfusion.measurements import gnss_tight, stacked
    from irsfusion.simulate import simulate

    orig = gnss_tight._EpochCache.stacked
    worst = {"x": 0.0, "x_jump": 0.0, "P": 0.0, "nis": 0.0, "est": 0.0, "epochs": 0, "jumps": 0, "rejected": 0}

    def spy(self, group, ep, P, to_model, gate):
        if not self.tight.compiled:
            return None
        ep_r = dataclasses.replace(ep, est=ep.est.copy())
        P_r = P.copy()
        n_jumps = len(self.tight.clock_jumps)
        self.tight.compiled = False
        try:
            x_r, done_r = stacked.stacked_epoch(group, ep_r, P_r, to_model, gate)
        finally:
            self.tight.compiled = True
        jumps_r = self.tight.clock_jumps[n_jumps:]
        del self.tight.clock_jumps[n_jumps:]
        p_used = np.diag(P).copy()  # the prior variances the update used: with a clock reset P_bb + m^2
        for _, jump in jumps_r:
            p_used[self.layout.CLK.start] += jump * jump
        sd = np.sqrt(p_used)
        x, done = orig(self, group, ep, P, to_model, gate)
        jumps = self.tight.clock_jumps[n_jumps:]
        assert len(jumps) == len(jumps_r)
        np.testing.assert_allclose(np.reshape(jumps, (-1, 2)), np.reshape(jumps_r, (-1, 2)), rtol=TOL, atol=0)
        kx = "x_jump" if jumps_r else "x"
        worst[kx] = max(worst[kx], float(np.max(np.abs(x - x_r) / sd)))
        worst["P"] = max(worst["P"], float(np.max(np.abs(P - P_r) / np.outer(sd, sd))))
        worst["est"] = max(worst["est"], float(np.max(np.abs(ep.est - ep_r.est) / np.maximum(np.abs(ep_r.est), 1.0))))
        assert [m for m, _ in done] == [m for m, _ in done_r]
        assert [i.accepted for _, i in done] == [i.accepted for _, i in done_r]
        nis, nis_r = np.array([i.nis for _, i in done]), np.array([i.nis for _, i in done_r])
        worst["nis"] = max(worst["nis"], float(np.max(np.abs(nis - nis_r) / nis_r)))
        for (_, a), (_, b) in zip(done, done_r):
            np.testing.assert_allclose(a.y, b.y, rtol=0, atol=TOL * np.sqrt(np.max(np.diag(b.S))))
            np.testing.assert_allclose(a.S, b.S, rtol=TOL, atol=0)
        worst["epochs"] += 1
        worst["jumps"] += len(jumps_r)
        worst["rejected"] += sum(not i.accepted for _, i in done_r)
        return x, done

    monkeypatch.setattr(gnss_tight._EpochCache, "stacked", spy)
    sim = simulate(sc)
    r = pipeline.aided_from_sim(sim, pipeline.filter_config(sc, None))
    return r, worst


@pytest.mark.parametrize("model,frame", [("psi", "ned"), ("phi", "ned"), ("psi", "wander"), ("phi", "wander")])
def test_compiled_epoch_equals_filterpy(model, frame, monkeypatch):
    monkeypatch.delenv("IRSFUSION_TIGHT_UPDATE", raising=False)
    r, w = _spied_run(_scenario(model, frame), monkeypatch)
    assert r.setup.frame_parts.name == frame
    inn = r.innovations
    assert w["epochs"] == inn[inn.sensor.astype(str).str.startswith("gnss_")].t_s.nunique() >= 69  # every epoch, both paths
    assert w["x"] <= TOL and w["P"] <= TOL and w["nis"] <= TOL and w["est"] <= TOL, w


def test_compiled_epoch_takes_the_clock_jump(monkeypatch):
    """The jump branch (the GLS common shift, the clock reset and P_bb += m^2) on both paths."""
    monkeypatch.delenv("IRSFUSION_TIGHT_UPDATE", raising=False)
    r, w = _spied_run(_scenario("psi", "ned", jump=True), monkeypatch)
    assert w["jumps"] == 1, w  # the reference found the jump, and the compiled path the same (spy asserts)
    # at the reset epoch S = H P H^T + R carries the 300-m impulse P_bb + m^2 = 9e4 m^2 on a common
    # mode against R of 1-100 m^2: S's condition number is ~1e4 times the others', and so is the
    # round-off of either implementation's solve (~1e4 x 2.2e-16 ~ 2e-12; measured 5.0e-12)
    assert w["x_jump"] <= 1e4 * TOL, w
    assert w["x"] <= TOL and w["P"] <= TOL and w["nis"] <= TOL and w["est"] <= TOL, w


def test_transmit_circular_equals_transmit_states():
    from irsfusion.gnss.constellation import nominal_gps
    from irsfusion.gnss.sky import transmit_states
    from irsfusion.measurements.tight_fast import transmit_circular

    src = nominal_gps()
    rng = np.random.default_rng(29)
    a, inc, node0, u0 = src._elements
    for _ in range(20):
        rx = rng.normal(size=3)
        rx = rx / np.linalg.norm(rx) * (6.378e6 + rng.uniform(0, 12e3))
        t = rng.uniform(0, 86400.0)
        sats = list(src.names)
        pos, vel, _, _ = transmit_states(src, sats, t, rx)
        p2, v2 = transmit_circular(a, inc, node0, u0, t, rx)
        np.testing.assert_allclose(p2, pos, rtol=TOL, atol=1e-5)
        np.testing.assert_allclose(v2, vel, rtol=TOL, atol=1e-8)


def test_the_path_variable_is_checked(monkeypatch):
    from irsfusion.config import ConfigError
    from irsfusion.measurements import tight_fast

    monkeypatch.setenv(tight_fast.ENV, "python")
    assert tight_fast.compiled_default() is False
    monkeypatch.setenv(tight_fast.ENV, "fast")
    with pytest.raises(ConfigError, match="IRSFUSION_TIGHT_UPDATE"):
        tight_fast.compiled_default()
    monkeypatch.delenv(tight_fast.ENV)
    assert tight_fast.compiled_default() is True


def test_transmit_of_gps_and_galileo_equals_transmit_states():
    """The compiled light-time solution through a GPS + Galileo MultiSource (the orbits gathered
    per satellite set, gnss_tight.TightGnss._orbits) against sky.transmit_states."""
    import types

    from irsfusion.gnss.constellation import MultiSource, nominal_galileo, nominal_gps
    from irsfusion.gnss.sky import transmit_states
    from irsfusion.measurements.gnss_tight import TightGnss

    src = MultiSource((nominal_gps(), nominal_galileo()))
    me = types.SimpleNamespace(source=src, compiled=True, _orb={})
    me._orbits = types.MethodType(TightGnss._orbits, me)
    sats = ["E03", "G01", "E17", "G22", "G05"]
    rx = np.array([4.9e6, 0.3e6, 4.0e6])
    pos, vel, cb, cd = transmit_states(src, sats, 1234.5, rx)
    p2, v2, cb2, cd2 = TightGnss._transmit(me, sats, 1234.5, rx)
    np.testing.assert_allclose(p2, pos, rtol=TOL, atol=1e-5)
    np.testing.assert_allclose(v2, vel, rtol=TOL, atol=1e-8)
    assert not cb.any() and not cd.any() and not cb2.any() and not cd2.any()


def test_antenna_kernel_equals_python_rows_bit_for_bit():
    """GIVEN 400 random NED states (latitudes to +-80 deg, heights to 10 km, speeds ~100 m/s, any
    attitude), lever arms, last gyro increments (or none: the first epoch) and transmit offsets
    WHEN the tight rows' antenna part is formed by gnss_tight._antenna_ned (numpy) and by
    tight_fast.antenna_ned_kernel (compiled) THEN every output (C_n^e, antenna ECEF position and
    velocity, the loose rows hp, hv, the frame-turn term) is the same to the last bit: the kernel
    does the same operations in the same order (the same transposed C_e^n in the same BLAS calls),
    so the compiled path's rows equal the reference's, not only to round-off."""
    from irsfusion.measurements import gnss_tight
    from irsfusion.state import make_layout

    lay = make_layout(True)
    rng = np.random.default_rng(29)
    for i in range(400):
        nav = np.zeros(10)
        nav[:3] = rng.uniform(-1.4, 1.4), rng.uniform(-np.pi, np.pi), rng.uniform(0.0, 1e4)
        nav[3:6] = rng.normal(0.0, 100.0, 3)
        q = rng.normal(size=4)
        nav[6:10] = q / np.linalg.norm(q)
        prev = rng.normal(0.0, 0.01, 3) if i % 3 else None
        args = (nav, rng.normal(size=3), lay, prev, 0.02, float(rng.uniform(0.0, 0.08)))
        for a, b in zip(gnss_tight._antenna_ned(*args), gnss_tight._antenna_ned_compiled(*args)):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
