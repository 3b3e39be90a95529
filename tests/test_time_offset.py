"""The GPS time-tag lag against the IMU clock as a filter state (``[filter] gps_time_offset_states``,
block TOFF; measurements/gps.py; Groves 2013 Sec. 17.3): the position and velocity columns
against the nonlinear measurement of a fix tagged late, and a simulated car whose GPS tags are
50 ms late, run as recorded logs: the lag estimated within 10 ms and reported in summary.json.
GIVEN a navigation state and a late fix, or the simulated car, WHEN the GPS rows are formed with
the estimated lag, THEN the figures below hold."""

import dataclasses
import math

import numpy as np
import pandas as pd
import pytest

from irsfusion import earth, state
from irsfusion.attitude import euler_to_quat, quat_to_mat
from irsfusion.measurements.base import Epoch
from irsfusion.measurements.gps import GpsPosition, GpsVelocity, ins_acceleration

LAY = state.layout_from_blocks(state.NAV_ERROR + state.IMU_BIAS + (state.TOFF,))
LAG_S = 0.05


def _moving():
    """A car at 15 m/s heading 40 deg, accelerating 1 m/s^2 along and turning at 6 deg/s (a
    lateral 1.6 m/s^2): nav (10,), the last accelerometer increment prev (6,) over 0.01 s, a^n."""
    q = euler_to_quat(0.0, 0.0, math.radians(40.0))
    c_nb = quat_to_mat(q)
    v_n = c_nb @ np.array([15.0, 0.0, 0.0])
    nav = np.array([math.radians(36.7), math.radians(3.2), 30.0, *v_n, *q])
    a_b = np.array([1.0, 15.0 * math.radians(6.0), 0.0])  # body-frame acceleration
    g = earth.gravity(nav[0], nav[2])
    f_b = a_b - c_nb.T @ np.array([0.0, 0.0, g])  # f = a - g (Groves Eq. 5.54, Coriolis neglected)
    prev = np.concatenate([np.zeros(3), f_b * 0.01])
    return nav, prev, c_nb @ a_b


def test_ins_acceleration_is_the_kinematic_one():
    nav, prev, a_n = _moving()
    np.testing.assert_allclose(ins_acceleration(nav, prev, 0.01), a_n, atol=1e-12)


@pytest.mark.parametrize("est_lag", [0.0, 0.03])
def test_rows_match_a_late_fix(est_lag):
    """A fix tagged tau = 50 ms late reports the state of t - tau (constant acceleration:
    r - v tau + a tau^2 / 2, v - a tau); with the estimate tau^ the innovation of the error-free
    INS is H[:, TOFF] (tau - tau^) to second order: position v dtau (0.75 m at dtau = 50 ms)
    within a tau^2 / 2 + 1e-6 m, velocity a dtau exactly (constant a)."""
    nav, prev, a_n = _moving()
    v_n = nav[3:6]
    d_ned = -v_n * LAG_S + 0.5 * a_n * LAG_S**2  # r(t - tau) - r(t)
    m, n = earth.radii(nav[0])
    lat, lon, alt = nav[0] + d_ned[0] / (m + nav[2]), nav[1] + d_ned[1] / ((n + nav[2]) * math.cos(nav[0])), nav[2] - d_ned[2]
    est = np.zeros(LAY.n)
    est[LAY.TOFF] = est_lag
    ep = Epoch(0.0, nav, est, prev, 0.01)
    pos = GpsPosition(LAY, (0.0, 0.0, 0.0), 2.5, 4.5, rows=[1], lat=np.array([lat]), lon=np.array([lon]),
                      alt=np.array([alt]))
    z, H, _ = pos.measure(0, ep)
    np.testing.assert_allclose(H[:, LAY.TOFF][:, 0], v_n)
    dtau = LAG_S - est_lag
    assert np.abs(z - H[:, LAY.TOFF][:, 0] * dtau).max() < np.linalg.norm(a_n) * LAG_S**2 / 2 + 1e-6
    vel = GpsVelocity(LAY, (0.0, 0.0, 0.0), 0.1, rows=[1], vel=(v_n - a_n * LAG_S)[None, :])
    z, H, _ = vel.measure(0, ep)
    np.testing.assert_allclose(H[:, LAY.TOFF][:, 0], a_n, atol=1e-12)
    np.testing.assert_allclose(z, a_n * dtau, atol=1e-9)


def test_velocity_row_takes_the_averaged_specific_force():
    """The velocity row's H[:, TOFF] = a^n is the filter's averaged specific force (acc[ACC_FN:]
    over its weight, here 0.8: 0.2 s into a run with the 0.2-s average) plus gravity, not the last
    IMU interval's: a 2-g pothole in that interval leaves it unchanged (to round-off, 1e-12 m/s^2);
    without the average (acc None) the row is the last interval's (the pothole's 19.6 m/s^2)."""
    from irsfusion import filtercore

    nav, prev, a_n = _moving()
    g_n = np.array([0.0, 0.0, earth.gravity(nav[0], nav[2])])
    acc = np.zeros(filtercore.ACC_SIZE)
    acc[filtercore.ACC_FN:filtercore.ACC_FN + 3] = 0.8 * (a_n - g_n)  # weighted sum of f^n = a^n - g^n
    acc[filtercore.ACC_FW] = 0.8
    bumped = prev.copy()
    bumped[5] -= 2.0 * 9.80665 * 0.01  # a 2-g upward bump (FRD: -z) over the last 10-ms interval
    vel = GpsVelocity(LAY, (0.0, 0.0, 0.0), 0.1, rows=[1], vel=nav[3:6][None, :])
    H = vel.measure(0, Epoch(0.0, nav, np.zeros(LAY.n), bumped, 0.01, acc=acc))[1]
    np.testing.assert_allclose(H[:, LAY.TOFF][:, 0], a_n, atol=1e-12)
    H_last = vel.measure(0, Epoch(0.0, nav, np.zeros(LAY.n), bumped, 0.01))[1]
    assert np.linalg.norm(H_last[:, LAY.TOFF][:, 0] - a_n) == pytest.approx(2.0 * 9.80665, rel=1e-9)


# ---- a simulated car with GPS tags 50 ms late -------------------------------------------------------


CASES = (("on_time", 0.0, True), ("late", LAG_S, True), ("late_no_state", LAG_S, False),
         ("on_time_no_state", 0.0, False))  # (name, lag of the tags (s), lag state on)


def _car_runs(folder, vibration, cases=CASES):
    """scenarios/car.toml (its road vibration, or none: vibration False) as recorded logs
    (examples/car_odometer.py's run file, GPS only), run once per case: the GPS tags late by the
    case's lag, with the lag state (prior 0, sd 0.1 s) or without."""
    import sys

    from _repo import repo_root

    from irsfusion import recorded
    from irsfusion.recorded import write_sim_logs
    from irsfusion.scenario import load_scenario
    from irsfusion.sensors.vibration import VibrationConfig
    from irsfusion.simulate import simulate

    sys.path.insert(0, str(repo_root() / "examples"))
    import car_odometer as co

    sc = load_scenario("car")
    assert sc.vibration.enabled  # scenarios/car.toml [vibration]: 3-50 Hz, 0.5 m/s^2 RMS, potholes
    write_sim_logs(simulate(sc if vibration else dataclasses.replace(sc, vibration=VibrationConfig())), folder,
                   kfgins=False)
    g = pd.read_csv(folder / "gps.csv")
    runs = {}
    for name, lag, on in cases:
        g2 = g.copy()
        g2["t_s"] = g2["t_s"] + lag  # the fix of time t tagged t + lag
        g2.to_csv(folder / f"gps_{name}.csv", index=False)
        extra = "gps_time_offset_states = true\ngps_time_offset_sd_s = 0.1" if on else ""
        txt = co.RUN.format(variant=name, odometer_log="", filter_extra=extra).replace('gps = "gps.csv"',
                                                                                        f'gps = "gps_{name}.csv"')
        (folder / f"{name}.toml").write_text(txt)
        runs[name] = recorded.run_logs(folder / f"{name}.toml")
    return runs


@pytest.fixture(scope="module")
def car(tmp_path_factory):
    """The car with its road vibration, the four cases. The velocity row's H = a^n takes the
    specific force averaged over filtercore.LAG_ACCEL_TAU_S = 0.2 s: with the last IMU interval's,
    which the 3-50 Hz vibration dominates, the 50-ms lag read 26 ms (sd 6 ms)."""
    return _car_runs(tmp_path_factory.mktemp("car_lag"), True)


@pytest.fixture(scope="module")
def car_smooth_road(tmp_path_factory):
    """The car without its road vibration, the lag state on: tags on time and 50 ms late."""
    return _car_runs(tmp_path_factory.mktemp("car_lag_smooth"), False, CASES[:2])


def _check_lag(runs):
    """The 50-ms lag estimated within 10 ms and within 3 sigma; the on-time run's estimate
    within 3 sigma of 0 and the two runs' difference, where the shared noise cancels, 50 ms
    within 5 ms."""
    late, on = runs["late"].summary["gps_time_offset"], runs["on_time"].summary["gps_time_offset"]
    assert abs(late["lag_estimated_s"] - LAG_S) < 0.010, late
    assert abs(late["lag_estimated_s"] - LAG_S) < 3.0 * late["sd_s"], late
    assert late["sd_s"] < 0.02 and late["time_offset_s_to_set"] == pytest.approx(-late["lag_estimated_s"])
    assert abs(on["lag_estimated_s"]) < 3.0 * on["sd_s"], on
    assert abs(late["lag_estimated_s"] - on["lag_estimated_s"] - LAG_S) < 0.005, (late, on)


def test_50ms_lag_estimated_within_10ms(car):
    """With the road vibration (measured: 53.7 ms, sd 12.7 ms with the car's SPS receiver: the
    along-track v tau = 0.75 m is told from the receiver's slow error by the two turns and the
    acceleration; on time -0.9 ms, the difference 54.6 ms): :func:`_check_lag`."""
    _check_lag(car)
    assert "gps_time_offset" not in car["late_no_state"].summary  # off by default


def test_50ms_lag_estimated_within_10ms_without_vibration(car_smooth_road):
    """Without the road vibration (measured: 52.3 ms, sd 13.4 ms; on time 3.5 ms, the difference
    48.8 ms): :func:`_check_lag`."""
    _check_lag(car_smooth_road)


def _along_track_mean(res):
    """Mean along-track position error (m, positive ahead of the truth) while driving."""
    a, tr = res.frames["aided"], res.frames["truth"]
    t = a.t_s.to_numpy()
    vn, ve = np.interp(t, tr.t_s, tr.vn_mps), np.interp(t, tr.t_s, tr.ve_mps)
    sp = np.hypot(vn, ve)
    moving = sp > 10.0
    return float(np.mean((vn * a.err_north_m.to_numpy() + ve * a.err_east_m.to_numpy())[moving] / sp[moving]))


def test_lag_state_removes_the_lag_from_the_solution(car):
    """Without the state late tags pull the solution back along the track by about v tau =
    0.75 m against the on-time run (the same noise realization: the difference is the lag's);
    with it the late-tag solution is the on-time one: mean along-track error within 0.15 m
    (a fifth of v tau) and horizontal RMS within 5 % of the on-time run without the state."""
    rms = lambda r: r.summary["components"]["aided"]["horizontal_m"]["rms"]  # noqa: E731
    ref = _along_track_mean(car["on_time_no_state"])
    assert _along_track_mean(car["late_no_state"]) - ref == pytest.approx(-15.0 * LAG_S, abs=0.15)
    assert abs(_along_track_mean(car["late"]) - ref) < 0.15
    assert abs(rms(car["late"]) / rms(car["on_time_no_state"]) - 1.0) < 0.05, (rms(car["late"]),
                                                                              rms(car["on_time_no_state"]))
