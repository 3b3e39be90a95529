"""Streamed tight GNSS (issue 24: a streamed simulation equals the whole one with every sensor):
the raw observations' random numbers drawn once for the whole flight on the receiver's stream
(clock, SISRE, the white grids, the Gauss-Markov series: no truth needed), each chunk's
observations made from its truth piece, the faults added row by row, the loose receiver's
least-squares start and the tight filter's own states (clock, range biases, ISB, RBE, multipath)
carried across chunks. Exact equality is the tolerance, as in tests/test_streamsim.py: every
chunk does the whole run's floating-point operations in the same order, so a wrong carry (a
Gauss-Markov value taken at the wrong epoch, a least-squares start, a state block's estimate or
covariance, the clock's decay time) changes the numbers. The integrity bank is refused, naming
the key (it reruns whole-flight filters without the satellites it excludes)."""

import dataclasses

import numpy as np
import pandas as pd
import pytest

from _stream_equal import assert_streamed_equals_whole
from irsfusion import pipeline, trajectory
from irsfusion.config import ConfigError
from irsfusion.scenario import load_scenario
from irsfusion.specs import Specs
from irsfusion.streamsim import run_streamed


def _no_integrity(sc):
    return dataclasses.replace(sc, integrity=dataclasses.replace(sc.integrity, enabled=False))


def _short_partial_sky(**gnss):
    """partial_sky cut to its first 250 s (hold, roll, rotate, climb) with the losses moved into
    them: 3 satellites for 40 s from 150 s, then 2 for 30 s."""
    sc = load_scenario("partial_sky")
    g = dataclasses.replace(sc.gnss, losses=((150.0, 40.0, 3.0), (190.0, 30.0, 2.0)), **gnss)
    return dataclasses.replace(sc, segments=sc.segments[:4], gnss=g)


def _gal_mp():
    """tight_mc_gal (GPS + Galileo: the ISB and RBE blocks) with the multipath states MP, MPE, cut
    to its first 80 s (hold, take-off roll, rotate; issue 26, the suite's time: in 0.7-s chunks the
    240-s flight was 343 chunks, this file's costliest case; 115 chunks still carry every block
    across chunks without an epoch and with one)."""
    sc = load_scenario("tight_mc_gal")
    return dataclasses.replace(sc, gnss=dataclasses.replace(sc.gnss, multipath_states=True), segments=sc.segments[:3])


def _wander(sc):
    return dataclasses.replace(sc, nav=dataclasses.replace(sc.nav, frame="wander"))


CASES = {  # name: (scenario, chunk_s)
    "tight_mc": (lambda: load_scenario("tight_mc"), 37.0),
    # chunks shorter than the 1-s epoch interval: the first chunk holds no epoch, the clock's
    # snapshot start comes from the first chunk that does (streamsim._start_tables)
    "gps_galileo_multipath": (_gal_mp, 0.7),
    "partial_sky_short_wander": (lambda: _wander(_short_partial_sky()), 61.0),
    "partial_sky_short_loose": (lambda: _short_partial_sky(coupling="loose"), 29.0),
    "sat_ramp": (lambda: _no_integrity(load_scenario("sat_ramp")), 23.0),
}


@pytest.mark.parametrize("case", list(CASES))
def test_streamed_tight_gnss_equals_compare(case):
    make, chunk_s = CASES[case]
    sc = make()
    res = pipeline.run_compare(sc, seed=5)
    s = run_streamed(sc, seed=5, chunk_s=chunk_s, decimate_s=0.5)
    assert s.chunks == int(np.ceil(sc.duration_s / chunk_s - 1e-9))
    a = assert_streamed_equals_whole(s, res)
    lay = s.setup.layout
    assert [b.name for b in lay.blocks] == [b.name for b in res.aided.setup.layout.blocks]
    sa, ca = s.summary["aided"], res.summary["aided"]
    for k in ("gps_accepted", "gps_rejected", "gnss_accepted", "gnss_rejected", "nis_gnss_mean"):
        assert sa.get(k) == ca.get(k), k
    if sc.gnss.coupling == "tight":  # the satellites' blocks are in it, under the one sensor gnss
        assert lay.CLK is not None and sa["gnss_accepted"] > 100
        assert any(str(x).startswith("gnss_G") for x in a.sensor)
        if case == "gps_galileo_multipath":
            assert {"ISB", "RBE", "MP", "MPE"} <= {b.name for b in lay.blocks}
            assert any(str(x).startswith("gnss_E") for x in a.sensor)
    else:  # the loose receiver's least-squares fixes, no clock states
        assert lay.CLK is None and (a.sensor == "gps_pos").sum() > 100


@pytest.mark.parametrize("coupling", ["tight", "loose"])
def test_chunked_observations_and_fixes_equal_the_whole_simulation(coupling):
    """The observation rows (tight coupling: the chunks' measurements) and the loose fixes (loose
    coupling) of every chunk, concatenated, are the whole simulation's tables bit for bit
    (sat_ramp: the G10 ramp added row by row), for chunks with no epoch, one epoch and many."""
    from irsfusion.measurements import gnss_tight
    from irsfusion.simulate import rng_streams, simulate

    sc = load_scenario("sat_ramp")
    sc = dataclasses.replace(sc, gnss=dataclasses.replace(sc.gnss, coupling=coupling))
    sim = simulate(sc, seed=11)
    specs = Specs.from_scenario(sc)
    n = len(sim.truth.t) - 1
    for chunk in (37, 50, 2000):  # 0.74 s (some chunks without an epoch), 1 s, 40 s at 50 Hz
        draws = gnss_tight.flight_draws(sc, specs, n, sc.dt, rng_streams(11)["gnss"])
        outs = []
        for k0, piece in trajectory.generate_chunks(sc.initial, sc.segments, sc.dt, chunk, extra=1):
            outs.append(gnss_tight.chunk_readings(sc, specs, draws, piece, k0, min(k0 + chunk, n), sc.dt))
        if coupling == "loose":
            assert all(o["gnss"] is None for o in outs)
            f = pd.concat([o["gps"] for o in outs if len(o["gps"])], ignore_index=True)
            assert len(f) > 200 and np.array_equal(f.to_numpy(float), sim.gps.to_numpy(float)), chunk
            continue
        tights = [o["gnss"] for o in outs]
        assert all(o["gps"] is None for o in outs)  # replaced by the tight measurement: not made
        assert any(len(x.t) == 0 for x in tights) == (chunk < 50)
        for col, attr in (("t_s", "t"), ("pr_m", "pr"), ("prr_mps", "prr"), ("cn0_dbhz", "cn0")):
            assert np.array_equal(np.concatenate([getattr(x, attr) for x in tights]), sim.gnss[col].to_numpy(float))
        assert np.concatenate([x.sat for x in tights]).tolist() == sim.gnss.sat.astype(str).tolist()


def test_a_streamed_run_refuses_integrity_naming_the_key():
    """[integrity] (the sub-filter bank, gnss.ssbank) reruns whole-flight filters without the
    satellites it excludes at some epoch, which a streamed run that forgets its past chunks cannot
    make: a ConfigError naming integrity.enabled, not a run without the monitor."""
    with pytest.raises(ConfigError, match=r"sat_ramp\.toml: integrity\.enabled: true is not available in a "
                                          r"streamed run"):
        run_streamed(load_scenario("sat_ramp"))


def test_a_fault_on_an_untracked_satellite_is_refused_as_in_the_whole_run():
    """A ramp on a satellite never tracked in its window: the streamed run raises the whole
    simulation's ConfigError, at the chunk that closes the window."""
    from irsfusion.gnss.faults import GnssFault
    from irsfusion.simulate import simulate

    sc = _no_integrity(load_scenario("sat_ramp"))
    sc = dataclasses.replace(sc, gnss_faults=(GnssFault("ramp", 50.0, "G01", rate_mps=1.0, duration_s=20.0),),
                             segments=sc.segments[:2])
    with pytest.raises(ConfigError) as whole:
        simulate(sc, seed=1)
    assert "satellite 'G01' is not tracked between 50.0 s and 70.0 s" in str(whole.value)
    with pytest.raises(ConfigError) as streamed:
        run_streamed(sc, seed=1, chunk_s=13.0)
    assert str(streamed.value) == str(whole.value)
