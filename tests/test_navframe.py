"""The navigation frame as a part of the composed estimator (``[nav] frame``): away from the poles
the wander-azimuth and NED filters give the same solution (free and aided, through the real
pipeline), and the NED frame given a polar route stops with a clear message (exit 2, no output)."""

import dataclasses

import numpy as np
import pytest

from irsfusion import catalog, earth, greatcircle, navigator, pipeline, scenario
from irsfusion.attitude import quat_mult
from irsfusion.cli import main
from irsfusion.config import ConfigError
from irsfusion.scenario import load_route_scenario


def _pos_diff(a, b):
    ra = np.column_stack(earth.lla_to_ecef(a[:, 0], a[:, 1], a[:, 2]))
    rb = np.column_stack(earth.lla_to_ecef(b[:, 0], b[:, 1], b[:, 2]))
    return np.linalg.norm(ra - rb, axis=1)


def _att_diff(a, b):
    """Angle (rad) of q_a q_b^* per row."""
    q = np.array([quat_mult(tuple(x), (y[0], -y[1], -y[2], -y[3])) for x, y in zip(a[:, 6:10], b[:, 6:10])])
    return 2.0 * np.arcsin(np.minimum(np.linalg.norm(q[:, 1:], axis=1), 1.0))


@pytest.fixture(scope="module")
def both_frames():
    """compare of the default flight's first 830 s (hold, take-off, climb, level-off, first turn:
    speeds up to 158 m/s, alpha drifting with the longitude) in each frame, same seed."""
    sc = scenario.load_scenario("algiers")
    sc = sc.replace(segments=sc.segments[:6])
    return {fr: pipeline.run_compare(sc.replace(nav=greatcircle.NavConfig(fr))) for fr in ("ned", "wander")}


def test_frame_registry():
    assert catalog.NAV_FRAME_NAMES == ("ned", "wander")
    assert catalog.nav_frame("wander").error_models == ("psi",)
    with pytest.raises(ValueError, match="frame must be one of"):
        catalog.nav_frame("ecef")


def test_wander_filter_is_composed_with_its_own_parts(both_frames):
    a = both_frames["wander"].aided
    assert a.setup.frame == "wander" and a.setup.frame_parts.nav_size == 17
    assert both_frames["ned"].aided.setup.frame_parts.nav_size == 10
    assert a.extra and set(a.extra) == {"wander_angle", "wander_heading"}


def test_free_inertial_same_solution_in_both_frames(both_frames):
    """Free inertial: the two mechanizations integrate the same increments (tests/test_wander.py
    for the kernel); through the pipeline the NED outputs agree to round-off (measured 2.7e-6 m,
    3e-13 rad)."""
    a, b = both_frames["ned"].free.nav, both_frames["wander"].free.nav
    assert _pos_diff(a, b).max() < 1e-3
    assert _att_diff(a[::20], b[::20]).max() < 1e-8
    assert np.abs(a[:, 3:6] - b[:, 3:6]).max() < 1e-6


def test_aided_same_solution_in_both_frames(both_frames):
    """Aided (GPS position + velocity with lever arm, Gauss-Markov receiver states, baro): the psi
    states of the two filters differ by the rotation Rz(alpha) only, so the estimates agree up to
    second-order terms of the corrections (measured 3.6e-5 m, 7e-9 rad, 3.3e-7 m/s)."""
    a, b = both_frames["ned"].aided, both_frames["wander"].aided
    assert _pos_diff(a.nav, b.nav).max() < 1e-3
    assert _att_diff(a.nav[::20], b.nav[::20]).max() < 1e-8
    assert np.abs(a.nav[:, 3:6] - b.nav[:, 3:6]).max() < 1e-5
    sa, sb = a.summary, b.summary
    assert sa["nees_mean"] == pytest.approx(sb["nees_mean"], rel=1e-4)
    assert sa["gps_accepted"] == sb["gps_accepted"] and sa["baro_accepted"] == sb["baro_accepted"]


def test_wander_frame_refuses_phi_and_zupt():
    sc = scenario.load_scenario("algiers").replace(nav=greatcircle.NavConfig("wander"))
    with pytest.raises(ConfigError, match="--error-model: 'phi' is not available in the wander azimuth frame"):
        pipeline.filter_config(sc, "phi")
    cfg = dataclasses.replace(sc.filter, zupt=dataclasses.replace(sc.filter.zupt, enabled=True))
    s = pipeline.Specs.from_scenario(sc)
    with pytest.raises(ValueError, match="zupt"):
        navigator.filter_setup(cfg, s.filter_imu, s.filter_gps, s.filter_baro, frame="wander")


def _polar_route(frame):
    """transpolar_short cut to its first 25 min at 10 Hz (the pole is passed at t = 1809 s): the path
    passes 89 deg at t = 1345 s."""
    sc = load_route_scenario("transpolar_short")
    segs = sc.segments[:2] + (dataclasses.replace(sc.segments[2], duration_s=1380.0),)
    return dataclasses.replace(sc, segments=segs, imu=dataclasses.replace(sc.imu, rate_hz=10.0),
                               nav=greatcircle.NavConfig(frame))


def test_ned_refuses_a_polar_route_naming_latitude_and_frame_option():
    sc = _polar_route("ned")
    tr = pipeline.scenario_truth(sc)
    assert np.isfinite(tr.lat).all()
    with pytest.raises(ConfigError) as exc:
        pipeline.check_frame(sc, tr)
    msg = str(exc.value)
    assert "transpolar_short.toml" in msg and "latitude 89." in msg and "+-89 deg" in msg
    assert '[nav] frame = "wander"' in msg and "--frame wander" in msg
    pipeline.check_frame(dataclasses.replace(sc, nav=greatcircle.NavConfig("wander")), tr)  # no error
    with pytest.raises(ConfigError, match="latitude 89"):
        pipeline.run_compare(sc)


@pytest.mark.parametrize("cmd", ["free", "compare", "montecarlo"])
def test_cli_ned_over_the_pole_exits_2_and_writes_nothing(tmp_path, capsys, cmd):
    out = tmp_path / "out"
    argv = [cmd, "transpolar_short", "--frame", "ned", "--out", str(out), "--quiet"]
    if cmd == "montecarlo":
        argv += ["--runs", "2"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "latitude 89.98" in err and 'frame = "wander"' in err
    assert not out.exists() or not any(out.iterdir())


@pytest.mark.parametrize("alpha", [0.0, 0.4, -2.5])
def test_wander_error_model_is_the_ned_one_rotated(alpha):
    """The two continuous psi models are one model in two frames: psi_w = R psi_n with R = Rz(alpha)
    on the position, velocity and attitude blocks, so F_w = R F_n R^T + (dR/dt) R^T, dR/dt R^T =
    alpha_dot [e_z x] on each block, alpha_dot = -lon_dot sin(lat) (thesis Eq. II.5); sensor blocks
    unchanged (body axes). What remains between the aided filters is the discretization of each
    frame's time-varying F (README "Polar navigation": the covariance grid)."""
    from irsfusion import errors, wander, wander_errors
    from irsfusion.attitude import euler_to_quat

    sc = scenario.load_scenario("algiers")
    s = pipeline.Specs.from_scenario(sc)
    setup = navigator.filter_setup(sc.filter, s.filter_imu, s.filter_gps, s.filter_baro)
    lay = setup.layout
    nav = np.array([np.radians(37.2), np.radians(3.5), 6000.0, 90.0, 130.0, -2.0, *euler_to_quat(0.3, 0.05, 0.9)])
    f_b, w_b = np.array([0.3, 3.0, -9.5]), np.array([0.001, 0.01, 0.05])
    Fn, Gn, _ = errors.error_matrices("psi", nav, f_b, w_b, lay, setup.noise)
    Fw, Gw, _ = wander_errors.error_matrices(wander.from_ned(nav, alpha), f_b, w_b, lay, setup.noise)
    ca, sa = np.cos(alpha), np.sin(alpha)
    rz = np.array([[ca, -sa, 0.0], [sa, ca, 0.0], [0.0, 0.0, 1.0]])
    _m, n_r = earth.radii(nav[0])
    alpha_dot = -nav[4] / ((n_r + nav[2]) * np.cos(nav[0])) * np.sin(nav[0])
    R, Om = np.eye(lay.n), np.zeros((lay.n, lay.n))
    for sl in (lay.POS, lay.VEL, lay.ATT):
        R[sl, sl] = rz
        Om[sl, sl] = alpha_dot * np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    assert abs(alpha_dot) > 1e-5  # the frame-rate term is there to be matched (-1.5e-5 rad/s)
    np.testing.assert_allclose(Fw, R @ Fn @ R.T + Om, rtol=0, atol=1e-13)  # entries up to 8.2 (f x psi)
    np.testing.assert_allclose(Gw, R @ Gn, rtol=0, atol=1e-14)  # the noise enters through C_b^w = Rz C_b^n
