"""Streamed simulated runs (irsfusion.streamsim): every piece cut into chunks gives exactly the
numbers of the whole run -- truth (trajectory.generate_chunks), IMU errors (ImuStream), GPS and
baro (errors drawn upfront, applied per chunk), free-inertial and aided filter -- so the
streamed run equals ``compare`` with the same seed on its rows, bit for bit, whatever the chunk
length. Exact equality is the right tolerance: each chunk does the same floating-point
operations in the same order as the whole run; any mistake in a carried state (a Gauss-Markov
value, a random-walk sum, a generator position, the coning/sculling increments, the filter
state) changes the numbers."""

import dataclasses

import numpy as np
import pytest

from _stream_check import assert_streamed_equals_whole
from irsfusion import pipeline, trajectory
from irsfusion.scenario import load_scenario
from irsfusion.sensors.imu import corrupt_imu, load_imu_spec
from irsfusion.sensors.imustream import ImuStream
from irsfusion.streamsim import run_streamed

IMU_FIELDS = ("dtheta", "dv", "gyro_bias_radps", "accel_bias_mps2", "gyro_scale", "accel_scale")


def test_truth_chunks_equal_the_whole_flight():
    sc = load_scenario("short")
    whole = trajectory.generate(sc.initial, sc.segments, sc.dt)
    n = len(whole.t) - 1
    for chunk in (777, n):  # uneven pieces, and one piece
        got = {f: [] for f in ("t", "lat", "lon", "alt", "vel_n", "quat_nb", "rpy", "dtheta", "dv")}
        for k0, piece in trajectory.generate_chunks(sc.initial, sc.segments, sc.dt, chunk, extra=1):
            j = min(k0 + chunk, n) - k0
            assert len(piece.t) == j + 1 + (1 if k0 + j < n else 0)  # the look-ahead sample, except at the end
            first = 0 if k0 == 0 else 1  # a piece's first sample is the previous piece's last
            for f in ("t", "lat", "lon", "alt", "vel_n", "quat_nb", "rpy"):
                got[f].append(getattr(piece, f)[first:j + 1])
            got["dtheta"].append(piece.dtheta[:j])
            got["dv"].append(piece.dv[:j])
        for f, parts in got.items():
            assert np.array_equal(np.concatenate(parts), getattr(whole, f)), (chunk, f)


@pytest.mark.parametrize("preset", ["tactical", "consumer", "thesis"])
def test_imu_stream_equals_corrupt_imu(preset):
    # every term on (asymmetry, non-linearity, dead zone, quantization with its carried residual)
    spec = dataclasses.replace(load_imu_spec(preset), gyro_scale_asym_ppm=50.0, accel_nonlin_ug_per_g2=20.0,
                               gyro_quant_rad=1e-6, accel_quant_mps=1e-5, accel_dead_zone_ug=100.0)
    g = np.random.default_rng(1)
    n, dt = 5000, 0.005
    th, dv = g.standard_normal((n, 3)) * 1e-3, g.standard_normal((n, 3)) * 1e-2
    whole = corrupt_imu(th, dv, dt, spec, np.random.default_rng(5))
    stream = ImuStream(spec, np.random.default_rng(5), n, dt)
    cuts = (0, 1, 1, 700, 2501, n)  # an empty chunk and a one-sample chunk among them
    parts = [stream.corrupt(th[a:b], dv[a:b]) for a, b in zip(cuts[:-1], cuts[1:])]
    for f in IMU_FIELDS:
        assert np.array_equal(np.concatenate([getattr(p, f) for p in parts]), getattr(whole, f)), f
    with pytest.raises(ValueError, match="exceed"):
        stream.corrupt(th[:1], dv[:1])


@pytest.fixture(scope="module")
def short_compare():
    sc = load_scenario("short")
    return sc, pipeline.run_compare(sc, seed=7)


@pytest.mark.parametrize("chunk_s", [37.0, 1e6])
def test_streamed_run_equals_compare(short_compare, chunk_s):
    sc, res = short_compare
    s = run_streamed(sc, seed=7, chunk_s=chunk_s, decimate_s=0.5)
    r = s.rows
    assert s.chunks == (1 if chunk_s > sc.duration_s else int(np.ceil(sc.duration_s / chunk_s)))
    assert_streamed_equals_whole(s, res, 0.5)
    assert np.array_equal(s.truth, res.sim.truth.nav_state(r))
    assert np.array_equal(s.free, res.free.nav[r])
    h = res.aided.health
    assert np.array_equal(s.nees_t, h.t_s.to_numpy())
    assert np.array_equal(s.nees, h[["nees", "nees_pos", "nees_vel", "nees_att"]].to_numpy())
    # the summary is taken on the decimated rows: the same final errors, RMS close to compare's
    sa, ca = s.summary["aided"], res.summary["aided"]
    assert sa["horizontal_error_m"]["final"] == pytest.approx(ca["horizontal_error_m"]["final"], rel=1e-12)
    assert sa["gps_rejected"] == ca["gps_rejected"] and sa["baro_rejected"] == ca["baro_rejected"]


def test_streamed_run_in_the_wander_frame_equals_compare():
    """The streamed run in the wander-azimuth frame (issue 30): the frame's filter and free
    integration carried across chunks equal compare's wander run bit for bit on the rows (NED
    outputs, sigmas, estimates, innovations, NEES), as the NED ones do; the model errors through
    the frame's own rows. A great-circle route is refused (its truth is not chunked), naming why."""
    from irsfusion.evaluation import model_errors
    from irsfusion.scenario import load_route_scenario
    from irsfusion.streamsim import model_error_rows

    sc = load_scenario("short")
    wander = dataclasses.replace(sc, nav=dataclasses.replace(sc.nav, frame="wander"))
    res = pipeline.run_compare(wander, seed=7)
    s = run_streamed(wander, seed=7, chunk_s=37.0, decimate_s=0.5)
    r = s.rows
    assert s.chunks > 1 and s.setup.frame_parts.name == "wander"
    assert np.array_equal(s.free, res.free.nav[r])
    assert np.array_equal(s.aided, res.aided.nav[r]) and np.array_equal(s.frame_aided, res.aided.frame_nav[r])
    assert np.array_equal(s.sd, res.aided.sd[r]) and np.array_equal(s.est, res.aided.est[r])
    key = ["t_s", "sensor"]
    a = s.innovations.sort_values(key, kind="stable").reset_index(drop=True)
    b = res.aided.innovations.sort_values(key, kind="stable").reset_index(drop=True)
    assert len(a) == len(b) > 0 and a.equals(b)
    h = res.aided.health
    assert np.array_equal(s.nees, h[["nees", "nees_pos", "nees_vel", "nees_att"]].to_numpy())
    sa, ca = s.summary["aided"], res.summary["aided"]
    assert sa["horizontal_error_m"]["final"] == pytest.approx(ca["horizontal_error_m"]["final"], rel=1e-9)
    me = model_error_rows(s)
    lay = s.setup.layout
    assert np.array_equal(me, model_errors(res.aided.frame_nav[r], res.sim.truth.nav_state(r), s.setup.model,
                                           lay.ints, "wander"))
    with pytest.raises(ValueError, match="great-circle route"):
        run_streamed(load_route_scenario("transpolar_short"))
