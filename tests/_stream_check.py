"""The streamed simulation against the whole one (irsfusion.streamsim.run_streamed against
pipeline.run_compare on the same scenario and seed): one check for every test that proves the
chunked pipeline equals the single-call one bit for bit (navigator: the chunked loop carries
AidedState exactly; streamsim: the same draws, taken once for the whole flight)."""

import numpy as np

from irsfusion.pipeline import output_rows


def assert_streamed_equals_whole(s, res, decimate_s: float = 0.5):
    """``s`` (a streamed run, ``run_streamed(..., decimate_s=decimate_s)``) equals ``res`` (the
    whole run, ``run_compare``) on the decimated rows: the rows themselves, the aided solution,
    its sigmas and sensor-error estimates (every state, a sensor's own ones included) exactly, and
    the innovation records (sorted by time and sensor: the chunks emit them in a different order)
    as equal DataFrames, with at least one record. Returns the streamed run's sorted records."""
    r = s.rows
    assert np.array_equal(r, output_rows(len(res.sim.truth.t), res.sim.scenario.dt, decimate_s))
    assert np.array_equal(s.aided, res.aided.nav[r])
    assert np.array_equal(s.sd, res.aided.sd[r])
    assert np.array_equal(s.est, res.aided.est[r])
    key = ["t_s", "sensor"]
    a = s.innovations.sort_values(key, kind="stable").reset_index(drop=True)
    b = res.aided.innovations.sort_values(key, kind="stable").reset_index(drop=True)
    assert len(a) == len(b) > 0 and a.equals(b)
    return a
