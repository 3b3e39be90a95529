"""Estimation of the GPS antenna lever arm (``[filter] gps_lever_arm_states``, state block LEVER;
measurements/gps.py ``lever_columns``; Groves 2013 Sec. 14.3.1): the position and velocity rows
against finite differences of the nonlinear measurements, and a simulated run whose configured
lever arm is 2 m off converging to the true one within 3 sigma after manoeuvres.
GIVEN a navigation state and an antenna fix, or a simulated car, WHEN the GPS rows are formed
with the estimated lever arm, THEN the figures below hold."""

import dataclasses
import math

import numpy as np
import pytest

from irsfusion import earth, errors, state
from irsfusion.attitude import euler_to_quat, quat_to_mat
from irsfusion.measurements.base import Epoch
from irsfusion.measurements.gps import GpsPosition, GpsVelocity

LAY = state.layout_from_blocks(state.NAV_ERROR + state.IMU_BIAS + (state.LEVER,))


def _nav():
    q = euler_to_quat(math.radians(12.0), math.radians(4.0), math.radians(70.0))
    return np.array([math.radians(36.7), math.radians(3.2), 300.0, 40.0, 30.0, -2.0, *q])


def _antenna(nav, lever):
    """lat, lon (rad), alt of the antenna at r + C_b^n l (the NED offset on the curvilinear
    position; the curvature of a metre offset is below 1e-6 m)."""
    d = quat_to_mat(tuple(nav[6:10])) @ lever
    m, n = earth.radii(nav[0])
    return nav[0] + d[0] / (m + nav[2]), nav[1] + d[1] / ((n + nav[2]) * math.cos(nav[0])), nav[2] - d[2]


def _dx(f, rng):
    dx = np.zeros(LAY.n)
    dx[LAY.POS] = rng.uniform(-5.0, 5.0, 3)
    dx[LAY.VEL] = rng.uniform(-0.2, 0.2, 3)
    dx[LAY.ATT] = rng.uniform(-2e-3, 2e-3, 3)
    dx[LAY.LEVER] = [2.0, -0.7, 0.4]  # true - estimate
    return f * dx


def test_position_rows_match_finite_differences():
    """z(computed state, estimated lever arm) for the antenna fix of the true state equals H dx
    to second order (the residual below |phi| |dl| + 1e-4 m -- the attitude error acting on the
    lever-arm error, and the curvature of the position offsets -- and falling about 4-fold when
    dx is halved); H[:, LEVER] = -C_b^n."""
    nav_t = _nav()
    lever_t = np.array([1.5, 0.3, -1.2])
    rng = np.random.default_rng(5)
    dx0 = _dx(1.0, rng)
    res = []
    for f in (1.0, 0.5):
        dx = f * dx0
        nav_c = errors.inject_error(nav_t, dx, errors.PHI, LAY.ints)
        lat, lon, alt = _antenna(nav_t, lever_t)
        est = np.zeros(LAY.n)
        est[LAY.LEVER] = lever_t - dx[LAY.LEVER] - np.array([1.0, 0.0, 0.0])  # l^ = l_cfg + est
        m = GpsPosition(LAY, (1.0, 0.0, 0.0), 2.5, 4.5, rows=[1], lat=np.array([lat]), lon=np.array([lon]),
                        alt=np.array([alt]))
        z, H, _ = m.measure(0, Epoch(0.0, nav_c, est, np.zeros(6), 0.01))
        np.testing.assert_allclose(H[:, LAY.LEVER], -quat_to_mat(tuple(nav_c[6:10])), atol=1e-15)
        res.append(np.abs(z - H @ dx).max())
        assert res[-1] < np.linalg.norm(dx[LAY.ATT]) * np.linalg.norm(dx[LAY.LEVER]) + 1e-4, res
    assert res[1] < res[0] / 3.0, res


def test_velocity_rows_match_finite_differences():
    """The antenna velocity v + C (w_eb x l) of the true state against the INS's with the
    estimated lever arm: z = H dx to second order with H[:, LEVER] = -C_b^n [w_eb x]
    (a 0.2 rad/s turn: the lever arm term is 0.4 m/s); the residual below |phi| |w| |dl| +
    |phi| |dv| and second order."""
    nav_t = _nav()
    lever_t = np.array([1.5, 0.3, -1.2])
    w_eb = np.array([0.05, -0.03, 0.2])
    c = quat_to_mat(tuple(nav_t[6:10]))
    v_gps = nav_t[3:6] + c @ np.cross(w_eb, lever_t)
    # the filter's last corrected gyro increment is w_ib = w_eb + C_bn w_ie over dt_prev
    prev = np.zeros(6)
    dtp = 0.01
    rng = np.random.default_rng(6)
    dx0 = _dx(1.0, rng)
    res = []
    for f in (1.0, 0.5):
        dx = f * dx0
        nav_c = errors.inject_error(nav_t, dx, errors.PHI, LAY.ints)
        c_bn_c = quat_to_mat(tuple(nav_c[6:10])).T
        prev[:3] = (w_eb + c_bn_c @ np.array(earth.omega_ie_n(nav_c[0]))) * dtp
        est = np.zeros(LAY.n)
        est[LAY.LEVER] = lever_t - dx[LAY.LEVER]  # configured (0, 0, 0) + est
        m = GpsVelocity(LAY, (0.0, 0.0, 0.0), 0.1, rows=[1], vel=v_gps[None, :])
        z, H, _ = m.measure(0, Epoch(0.0, nav_c, est, prev, dtp))
        wx = np.array([[0.0, -w_eb[2], w_eb[1]], [w_eb[2], 0.0, -w_eb[0]], [-w_eb[1], w_eb[0], 0.0]])
        np.testing.assert_allclose(H[:, LAY.LEVER], -quat_to_mat(tuple(nav_c[6:10])) @ wx, atol=1e-12)
        assert np.abs(H[:, LAY.LEVER] @ dx[LAY.LEVER]).max() > 0.05 * f
        res.append(np.abs(z - H @ dx).max())
        phi = np.linalg.norm(dx[LAY.ATT])
        assert res[-1] < phi * (np.linalg.norm(w_eb) * np.linalg.norm(dx[LAY.LEVER]) + np.linalg.norm(dx[LAY.VEL])) + 1e-6
    assert res[1] < res[0] / 3.0, res


# ---- a simulated car with a wrong configured lever arm -------------------------------------------


@pytest.fixture(scope="module")
def car_runs():
    """scenarios/car.toml (turns of 90 deg at 6 deg/s, banked 9 deg), no outage; the filter is
    told a lever arm 2 m off along x and estimates it (initial sigma 3 m per axis)."""
    from irsfusion.pipeline import aided_from_sim
    from irsfusion.scenario import load_scenario
    from irsfusion.simulate import simulate

    sc = load_scenario("car")
    sim = simulate(sc)
    true = np.array(sc.gps.lever_arm_m)
    wrong = sc.replace(gps=dataclasses.replace(sc.gps, lever_arm_m=tuple(true + [2.0, 0.0, 0.0])))
    cfg = dataclasses.replace(sc.filter, gps_lever_arm_states=True, gps_lever_arm_sd_m=3.0)
    return true, wrong, aided_from_sim(dataclasses.replace(sim, scenario=wrong), cfg)


def test_lever_arm_converges_after_manoeuvres(car_runs):
    """Parked, the lever arm is not observable apart from the position (its sigma stays above
    2 m); after the two turns (from 250 s: the velocity rows see w x dl, 0.1 rad/s x dl against
    a 0.1-m/s GPS velocity sigma over 30 s of turning: ~0.2 m) the horizontal sigmas are below
    0.35 m and the estimate is within 3 sigma of the truth on every axis, from the 2-m-off start."""
    true, wrong, ar = car_runs
    lay = ar.setup.layout
    assert lay.LEVER is not None
    l_hat = np.asarray(wrong.gps.lever_arm_m) + ar.est[:, lay.LEVER]
    sd = ar.sd[:, lay.LEVER]
    k_park = int(np.searchsorted(ar.t, 110.0))
    assert np.all(sd[k_park] > 2.0)
    after = ar.t >= 250.0
    assert np.all(sd[after][:, :2] < 0.35)
    assert np.all(np.abs(l_hat[after] - true) < 3.0 * sd[after]), (l_hat[-1] - true, sd[-1])
    assert abs(l_hat[-1, 0] - true[0]) < 0.5  # from 2 m off


def test_lever_arm_states_off_by_default():
    from irsfusion.scenario import FilterConfig

    assert FilterConfig().gps_lever_arm_states is False
    assert state.make_layout(False).LEVER is None


@pytest.fixture(scope="module")
def car_logs(tmp_path_factory):
    import sys

    from _repo import repo_root

    sys.path.insert(0, str(repo_root() / "examples"))
    import car_odometer as co

    folder = tmp_path_factory.mktemp("car_lever")
    co.make(folder)
    return co, folder


def _runfile(co, folder, name, extra, lever="[2.5, 0.0, -1.2]"):
    text = co.RUN.format(variant=name, odometer_log="", filter_extra=extra).replace("[0.5, 0.0, -1.2]", lever)
    p = folder / f"{name}.toml"
    p.write_text(text)
    return p


def test_recorded_run_reports_the_estimated_lever_arm(car_logs, tmp_path):
    """The car as recorded logs with the run file's lever arm 2 m off: summary.json
    ``gps_lever_arm`` gives the configured, estimated and sd values; the estimate is within 3
    sigma of the true [0.5, 0, -1.2] m and its x within 0.5 m of it."""
    import json

    from irsfusion import recorded

    co, folder = car_logs
    rf = _runfile(co, folder, "lever_on", "gps_lever_arm_states = true\ngps_lever_arm_sd_m = 3.0")
    recorded.run_and_write(rf, tmp_path / "out")
    from irsfusion.summaries import validate

    full = json.loads((tmp_path / "out" / "summary.json").read_text())
    validate(full)  # run.schema.json: gps_lever_arm
    s = full["gps_lever_arm"]
    assert s["configured_m"] == [2.5, 0.0, -1.2]
    est, sd = np.array(s["estimated_m"]), np.array(s["sd_m"])
    true = np.array([0.5, 0.0, -1.2])
    assert np.all(np.abs(est - true) < 3.0 * sd), (est, sd)
    assert abs(est[0] - true[0]) < 0.5 and np.all(sd[:2] < 0.5)


@pytest.mark.parametrize("value", ["-1.0", "0.0", "nan"])
def test_bad_lever_arm_sd_exit_2_nothing_written(car_logs, tmp_path, capsys, value):
    from irsfusion.cli import main

    co, folder = car_logs
    rf = _runfile(co, folder, f"bad_lever_{value}", f"gps_lever_arm_states = true\ngps_lever_arm_sd_m = {value}")
    out = tmp_path / "out"
    assert main(["run", str(rf), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    for s in (rf.name, "filter", "gps_lever_arm_sd_m", value):
        assert s in err, (s, err)
    assert not out.exists()


def test_bad_lever_arm_key_in_a_scenario(tmp_path):
    """The same key in a scenario's [filter]: a ConfigError naming the file, key and value."""
    from irsfusion.config import ConfigError
    from irsfusion.scenario import load_scenario
    from _repo import repo_root

    text = (repo_root() / "scenarios" / "car.toml").read_text().replace(
        'error_model = "psi"', 'error_model = "psi"\ngps_lever_arm_states = "yes"')
    p = tmp_path / "car_bad.toml"
    p.write_text(text)
    with pytest.raises(ConfigError) as e:
        load_scenario(p)
    for s in (str(p), "filter.gps_lever_arm_states", "'yes'"):
        assert s in str(e.value), (s, str(e.value))
