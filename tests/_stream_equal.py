"""The one check that a streamed simulated run (irsfusion.streamsim.run_streamed) equals the
whole run (pipeline.run_compare with the same seed) on its rows, bit for bit (the reason exact
equality is the tolerance: tests/test_streamsim.py's docstring)."""

import numpy as np

from irsfusion.pipeline import output_rows


def assert_streamed_equals_whole(s, res):
    """The streamed run ``s`` against compare's ``res``: its decimated rows, the truth, free and
    aided solutions (and the wander frame's own rows), sigmas, estimates, the innovations (sorted
    by time and sensor: the chunks append them in the same order within an epoch) and the NEES at
    the GPS epochs. Returns the sorted innovations, for the caller's own checks."""
    r = s.rows
    assert np.array_equal(r, output_rows(len(res.sim.truth.t), res.sim.scenario.dt, s.summary["decimate_s"]))
    assert np.array_equal(s.truth, res.sim.truth.nav_state(r))
    assert np.array_equal(s.free, res.free.nav[r])
    assert np.array_equal(s.aided, res.aided.nav[r])
    if s.frame_aided is not None:
        assert np.array_equal(s.frame_aided, res.aided.frame_nav[r])
    assert np.array_equal(s.sd, res.aided.sd[r])
    assert np.array_equal(s.est, res.aided.est[r])
    key = ["t_s", "sensor"]
    a = s.innovations.sort_values(key, kind="stable").reset_index(drop=True)
    b = res.aided.innovations.sort_values(key, kind="stable").reset_index(drop=True)
    assert len(a) == len(b) > 0 and a.equals(b)
    h = res.aided.health
    assert np.array_equal(s.nees_t, h.t_s.to_numpy())
    assert np.array_equal(s.nees, h[["nees", "nees_pos", "nees_vel", "nees_att"]].to_numpy())
    return a
