"""GPS and baro as sensor-registry sensors (issue 24): declared in measurements/gps_sensor.py and
measurements/baro_sensor.py, one line each in catalog.SENSORS.

GIVEN the registry WHEN resolved THEN gps and baro come first, of kind "compiled", each naming
the compiled routine its updates run on and its legacy random stream. WHEN the gate-health step
runs (recovery.recover) THEN it is the registry's hooks in the registry's order, the baro's hook
given the compiled loop's verdicts, and a sensor without a hook is never reset. WHEN a flight is
simulated in chunks through the declarations' streamed simulators THEN the GPS, baro and
magnetometer tables are bit for bit those of the whole simulation (the draws are the same
numbers from the same streams; the readings of an epoch depend on the truth of that epoch only).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pandas as pd
import pytest

from irsfusion import catalog, trajectory
from irsfusion.measurements import registry
from irsfusion.scenario import load_scenario
from irsfusion.simulate import STREAMS, rng_streams, simulate


def test_gps_and_baro_are_registry_sensors_on_the_compiled_paths():
    got = registry.sensors()
    assert [e.name for e in catalog.SENSORS][:2] == ["gps", "baro"] == list(got)[:2]
    assert set(registry.compiled_sensors()) == {"gps", "baro"}
    assert registry.fast_paths() == {"gps": "irsfusion.measurements.gps.gps_run",
                                     "baro": "irsfusion.filtercore.propagate"}
    for name in ("gps", "baro"):
        s = got[name]
        assert s.kind == "compiled" and s.stream == name and s.stream in STREAMS
        assert set(s.frames) == {"ned", "wander"} and s.recover is not None
        assert s.simulate and s.flight_draws and s.chunk_readings and s.frame and s.covariance and s.load
        assert name not in registry.table_sensors()  # their tables are the filter's own keys, not table sensors'
    assert got["gps"].columns == ("t_s", "lat_deg", "lon_deg", "alt_m") and got["baro"].columns == ("t_s", "alt_m")


def test_the_loop_asks_the_compiled_paths_sensors_for_their_verdicts():
    """The filter loop (navigator._ChunkLoop) names routines, not sensors: registry.on_path gives
    the declaration on gps_run / propagate, whose ``verdicts`` are the names its models record
    (the tracker's keys must be the models' names, which recover reads back) and whose ``quiet``
    hook does what recover does for an accepted epoch with no streak open."""
    from irsfusion import navigator
    from irsfusion.measurements.baro import Baro
    from irsfusion.measurements.gps import GpsPosition, GpsVelocity
    from irsfusion.measurements.recovery import Tracker

    g, b = registry.on_path(navigator.GPS_RUN), registry.on_path(navigator.PROPAGATE)
    assert g is registry.sensor("gps") and b is registry.sensor("baro") and registry.on_path("x.y") is None
    assert g.verdicts == (GpsPosition.name, GpsVelocity.name) and b.verdicts == (Baro.name,)
    tr, ref = Tracker(), Tracker()
    g.quiet(tr, 12.0, (13.0, np.array([1.0, 2.0, 3.0])))
    ref.accepted("gps_pos", 12.0)
    ref.accepted("gps_vel", 13.0)
    assert tr.s.pop("gps_vel_fix") == (13.0, 1.0, 2.0, 3.0)
    assert repr(tr.s) == repr(ref.s) and tr.quiet(*g.verdicts)


def test_chunk_measurements_takes_the_compiled_sensors_from_the_registry(monkeypatch):
    """navigator.chunk_measurements asks the registry for its compiled sensors (their
    ``for_chunk`` with the run's keywords, in the registry's order), not for gps and baro by
    name: the model of the sensor on propagate is the loop's own (baro), the others' lead the
    list (GPS position, then velocity unless use_gps_velocity is off). A declaration swapped in
    the registry is the one called."""
    from irsfusion import navigator
    from irsfusion.measurements.baro import Baro
    from irsfusion.measurements.gps import GpsPosition, GpsVelocity
    from irsfusion.stepfilter import AidedFilter

    nav0 = dict(lat_deg=45.0, lon_deg=7.0, alt_m=300.0, vn_mps=10.0, ve_mps=0.0, vd_mps=0.0, roll_deg=0.0,
                pitch_deg=0.0, yaw_deg=0.0)
    f = AidedFilter(nav0, 0.0, 100.0, "navigation")
    dt = np.full(100, 0.01)
    t = np.arange(101) * 0.01
    dth, dv = np.zeros((100, 3)), np.tile([0.0, 0.0, -9.8 * 0.01], (100, 1))
    state = navigator.aided_start(t, dth, dv, dt, f._nav0, f.setup)
    gps = pd.DataFrame({"t_s": [0.5, 1.0], "lat_deg": 45.0, "lon_deg": 7.0, "alt_m": 300.0, "vn_mps": 10.0,
                        "ve_mps": 0.0, "vd_mps": 0.0})
    baro = pd.DataFrame({"t_s": [0.25, 0.5, 0.75], "alt_m": 300.0})
    tables = {"gps": gps, "baro": baro}
    bm, models, _ = navigator.chunk_measurements(t, dth, dv, dt, state, f.setup, tables)
    assert type(bm) is Baro and len(bm.rows) == 3
    assert [type(m) for m in models] == [GpsPosition, GpsVelocity] and len(models[0].rows) == 2
    bm, models, _ = navigator.chunk_measurements(t, dth, dv, dt, state, f.setup, tables, use_gps_velocity=False)
    assert [type(m) for m in models] == [GpsPosition] and len(bm.rows) == 3
    calls = []
    gps_decl = registry.sensor("gps")

    def spy(setup, t, table, **run):
        calls.append((len(table), run))
        return gps_decl.for_chunk(setup, t, table, **run)

    swapped = {k: (dataclasses.replace(s, for_chunk=spy) if k == "gps" else s)
               for k, s in registry.compiled_sensors().items()}
    monkeypatch.setattr(registry, "compiled_sensors", lambda: swapped)
    _, models, _ = navigator.chunk_measurements(t, dth, dv, dt, state, f.setup, tables, lever_arm_b=(0.1, 0.0, 0.0))
    assert calls == [(2, {"lever_arm_b": (0.1, 0.0, 0.0), "use_gps_velocity": True})]
    assert [type(m) for m in models] == [GpsPosition, GpsVelocity]


def test_tracker_update_many_equals_update_one_by_one():
    """Tracker.update_many (the compiled loop's baro verdicts in a few array operations,
    navigator._ChunkLoop.baro_health) leaves the state Tracker.update of each verdict in turn
    leaves, bit for bit (repr of the tuples: times, NaN and the count): seeded random verdict
    sequences with streaks, gaps below, at and above after_s (a streak restarts only above),
    fed in random batches onto an empty tracker, an open streak and a closed one. A wrong
    restart rule, an off-by-one count or a lost carried streak changes the repr."""
    from irsfusion.measurements.recovery import Tracker

    rng = np.random.default_rng(26)
    after = 5.0
    starts = [(), (("baro", (3.0, 4.0, 7)),), (("baro", (math.nan, 4.0, 0)),), (("baro", (3.0, -10.0, 2)),)]
    for trial in range(400):
        m = int(rng.integers(1, 60))
        gaps = rng.choice([0.1, 0.1, 0.1, after, after + 0.5, 0.1], size=m)
        t = 4.0 + np.cumsum(gaps)
        acc = rng.random(m) < rng.choice([0.0, 0.3, 0.7, 0.95])
        rec = acc.astype(float)  # the compiled record's column (b_rec[:, 1]): 1.0 accepted, 0.0 rejected
        carry = starts[trial % len(starts)]
        one, many = Tracker(carry), Tracker(carry)
        for ti, ai in zip(t, rec):
            one.update("baro", float(ti), bool(ai), after)
        cuts = np.sort(rng.choice(np.arange(1, m + 1), size=min(m, 3), replace=False)) if m > 1 else [m]
        j = 0
        for c in list(cuts) + [m]:
            many.update_many("baro", t[j:c], rec[j:c], after)
            j = c
        assert repr(many.s) == repr(one.s), (trial, carry, t, acc)


def test_recover_runs_the_registry_hooks_in_order(monkeypatch):
    """recovery.recover is the registry's hooks, nothing else: stub hooks record their calls and
    the x each is handed (x flows through them), the baro's gets the compiled record's last row."""
    from irsfusion.measurements.recovery import recover

    calls = []

    def hook(name):
        def rec(tracker, resets, cfg, res, at, ep, x, P, to_model, lay, setup, marks):
            calls.append((name, x.copy(), dict(at)))
            return x + 1.0
        return rec

    reg = {k: dataclasses.replace(s, recover=hook(k) if s.recover is not None else None)
           for k, s in registry.sensors().items()}
    monkeypatch.setitem(registry._CACHE, "sensors", reg)
    b_rec = np.arange(12.0).reshape(3, 4)
    x = recover(None, [], None, [], [], None, np.zeros(2), None, None, None, None, b_rec, 2)
    names = [c[0] for c in calls]
    assert names == [k for k, s in registry.sensors().items() if s.recover is not None]
    assert names[:2] == ["gps", "baro"]
    assert [float(c[1][0]) for c in calls] == list(range(len(calls))) and np.all(x == len(calls))
    rec, j = calls[1][2]["baro"]
    assert rec is b_rec and j == 1  # jb = 2 verdicts so far: the last is row 1
    calls.clear()
    recover(None, [], None, [], [], None, np.zeros(2), None, None, None, None, b_rec, 0)
    assert "baro" not in calls[1][2]  # no verdict yet: the baro hook has nothing to reset on


def test_baro_hook_resets_the_bias_after_its_streak():
    """The baro hook (moved from recovery.recover): after baro_after_s of rejections the bias
    row and column of P are cleared and its variance made diffuse; one resets.csv row carrying
    the size of the last innovation; the streak cleared. Before the timeout: nothing."""
    from irsfusion.measurements.recovery import DIFFUSE_VAR, ResetConfig, Tracker
    from irsfusion.measurements.baro_sensor import recover
    from irsfusion.state import make_layout

    lay = make_layout(False)  # 16 states: navigation error, IMU biases, the baro bias
    cfg = ResetConfig()
    tr = Tracker()
    n = lay.n
    rng = np.random.default_rng(3)
    a = rng.standard_normal((n, n))
    P0 = a @ a.T + n * np.eye(n)
    b_rec = np.zeros((10, 4))
    b_rec[:, 2] = -7.5
    ep = type("Ep", (), {})()
    resets = []
    for i in range(10):  # 1-Hz rejected readings: due at 5 s after the first
        t = 100.0 + i
        tr.update("baro", t, False, cfg.baro_after_s)
        ep.t = t
        P = P0.copy()
        x = recover(tr, resets, cfg, {}, {"baro": (b_rec, i)}, ep, np.zeros(n), P, None, lay, None, None)
        assert not np.any(x)
        if t - 100.0 < cfg.baro_after_s:
            assert not resets and np.array_equal(P, P0)
        else:
            break
    assert len(resets) == 1 and resets[0][:5] == (105.0, "baro", "BARO", 5.0, 6) and resets[0][5] == 7.5
    ib = lay.BARO.start
    assert P[ib, ib] == DIFFUSE_VAR["BARO"] and not np.any(np.delete(P[ib], ib)) and not np.any(np.delete(P[:, ib], ib))
    keep = [i for i in range(n) if i != ib]
    assert np.array_equal(P[np.ix_(keep, keep)], P0[np.ix_(keep, keep)])
    assert tr.quiet("baro")
    assert math.isclose(resets[0][10], math.degrees(math.sqrt(P0[lay.ATT.start + 2, lay.ATT.start + 2])))


def _chunked_tables(sc, chunk):
    """Every registry sensor's table of a flight simulated in chunks of ``chunk`` samples
    through the declarations (streamsim's _sensor_draws / _chunk_tables), concatenated."""
    from irsfusion.specs import Specs
    from irsfusion.streamsim import _chunk_tables, _sensor_draws

    specs = Specs.from_scenario(sc)
    n = trajectory.n_samples(sc.segments, sc.dt)
    draws = _sensor_draws(sc, specs, sc.seed, rng_streams(sc.seed), n, sc.dt)
    out = {}
    for k0, piece in trajectory.generate_chunks(sc.initial, sc.segments, sc.dt, chunk, extra=1):
        k1 = min(k0 + chunk, n)
        for name, df in _chunk_tables(sc, specs, draws, piece, k0, k1, sc.dt).items():
            if df is not None:
                out.setdefault(name, []).append(df)
    return {k: pd.concat(v, ignore_index=True) for k, v in out.items()}


@pytest.mark.parametrize("chunk_s", [23.0, 1e6])
def test_streamed_simulation_equals_the_whole_one_for_every_sensor(chunk_s):
    sc = load_scenario("mag_taxi")  # GPS (an outage), baro, magnetometer
    whole = simulate(sc)
    got = _chunked_tables(sc, int(round(chunk_s / sc.dt)))
    assert set(got) == {"gps", "baro", "mag"}
    pd.testing.assert_frame_equal(got["gps"], whole.gps.reset_index(drop=True), check_exact=True)
    pd.testing.assert_frame_equal(got["baro"], whole.baro.reset_index(drop=True), check_exact=True)
    pd.testing.assert_frame_equal(got["mag"], whole.sensors["mag"].reset_index(drop=True), check_exact=True)
    assert len(got["gps"]) == 200 - 100 and len(got["baro"]) > 1000  # 1-Hz fixes outside the 100-s outage


def test_whole_simulation_is_the_sensor_simulators_on_the_legacy_streams():
    """simulate() through the registry = the sensor simulators called on STREAMS["gps"] /
    ["baro"] as before the registry (the reproducibility contract of simulate.STREAMS)."""
    from irsfusion.sensors import baro as baro_mod
    from irsfusion.sensors import gps as gps_mod

    sc = load_scenario("mag_taxi")
    sim = simulate(sc, seed=11)
    tr, rng = sim.truth, rng_streams(11)
    ev = gps_mod.GpsEvents(outages=sc.gps.outages, jumps=sc.gps.jumps, outliers=sc.gps.outliers)
    g = gps_mod.simulate_gps(tr.t, tr.lat, tr.lon, tr.alt, tr.vel_n[:, 0], tr.vel_n[:, 1], tr.vel_n[:, 2], tr.quat_nb,
                             np.asarray(sc.gps.lever_arm_m), sim.specs.gps, ev, rng["gps"])
    b = baro_mod.simulate_baro(tr.t, tr.alt, sim.specs.baro, rng["baro"])
    pd.testing.assert_frame_equal(sim.gps, g, check_exact=True)
    pd.testing.assert_frame_equal(sim.baro, b, check_exact=True)
    assert registry.compiled_frames(sim)["baro"].columns.tolist() == ["t_s", "alt_m"]
