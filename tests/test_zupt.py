"""Zero-velocity updates (measurements/zupt.py): the IMU stationarity detector and the ZUPT /
ZARU pseudo-measurements (Groves 2013 Sec. 15.3; Skog et al. 2010).
GIVEN a stationary hold, a hold-then-taxi run or the default flight, WHEN the aided filter runs
with ``[filter.zupt] enabled = true``, THEN the figures below hold."""

import dataclasses
import math

import numpy as np
import pytest
from scipy.stats import chi2

from irsfusion import navigator, trajectory
from irsfusion.config import ConfigError
from irsfusion.measurements import ZuptConfig
from irsfusion.pipeline import aided_from_sim, run_free_inertial
from irsfusion.scenario import load_scenario
from irsfusion.simulate import simulate
from irsfusion.trajectory import Segment

ZUPT_ON = ZuptConfig(enabled=True)


def zaru_r(setup):
    """The ZARU variance per axis, rad^2/s^2, written out from its definition."""
    z = setup.cfg.zupt
    return setup.noise.gyro_arw**2 / z.window_s + (z.angular_rate_sd_dph * math.pi / 180.0 / 3600.0) ** 2


def _hold(minutes, zupt, **zkw):
    """The stationary scenario with the tactical IMU, no GPS, no baro, for ``minutes``."""
    sc = load_scenario("stationary")
    cfg = dataclasses.replace(sc.filter, zupt=dataclasses.replace(zupt, **zkw))
    return sc.replace(imu=dataclasses.replace(sc.imu, spec="tactical"),
                      segments=(Segment("hold", 60.0 * minutes, transition_s=1.0),), filter=cfg)


@pytest.fixture(scope="module")
def hold10():
    sc = _hold(10, ZUPT_ON)
    sim = simulate(sc)
    return sc, sim, aided_from_sim(sim, sc.filter), run_free_inertial(sim)


def test_stationary_hold_velocity_and_position_held(hold10):
    """10-minute hold, tactical IMU (300 ug, 1 deg/h), ZUPT only: the velocity error stays below
    0.02 m/s RMS and the horizontal position error at its initial value (P0 draw, unobservable)
    within 0.5 m, while the free-inertial solution drifts by hundreds of metres (Schuler:
    b / w_s^2 (1 - cos w_s t) = 0.5 km at 10 min for 300 ug)."""
    sc, sim, ar, free = hold10
    v = ar.err["vel"]
    assert np.sqrt(np.mean(np.sum(v**2, axis=1))) < 0.02
    hor = ar.err["pos"][:, :2]
    assert np.max(np.hypot(*(hor - hor[0]).T)) < 0.5  # no Schuler growth
    free_hor = np.hypot(free.err["pos"][:, 0], free.err["pos"][:, 1])
    assert free_hor[-1] > 100.0
    z = ar.innovations[ar.innovations.sensor == "zupt"]
    # every 0.1 s once the 1-s window is full, all accepted
    assert len(z) == int(round((600.0 - 1.0) / 0.1)) + 1 and z.accepted.all()


def test_stationary_hold_velocity_covariance_collapses(hold10):
    """The filter's velocity sigma falls from its initial 0.1 m/s to below 3 mm/s under the
    ZUPTs, while without them (same filter, no measurement) it grows past 0.5 m/s (tilt and
    accelerometer-bias driven Schuler error, b / w_s = 2.4 m/s for 300 ug)."""
    sc, sim, ar, _ = hold10
    lay = ar.setup.layout
    sd_v = ar.sd[:, lay.VEL]
    assert np.all(sd_v[0] == pytest.approx(0.1))
    assert np.all(sd_v[-1] < 3e-3)
    off = aided_from_sim(sim, dataclasses.replace(sc.filter, zupt=ZuptConfig()))
    assert np.all(off.sd[-1, lay.VEL][:2] > 0.5)
    assert not (off.innovations.sensor == "zupt").any()


def test_zero_angular_rate_update_estimates_gyro_bias():
    """With ZARU the gyro bias is observed directly (z = corrected rate - C_bn w_ie^n): after 10
    minutes its error is within 3 sigma on every axis, and the sigma of the vertical gyro bias (not
    observable through ZUPT alone: heading is not) is near the averaging limit sqrt(R / N) of
    N = 600 one-second windows, R = ARW^2 / 1 s + (1 deg/h)^2 (7.5 deg/h for the tactical
    0.125 deg/sqrt(h), hence 0.31 deg/h), the bias random walk adding a little: within 1.5 times
    that and below half of its 1.04-deg/h start."""
    sc = _hold(10, ZUPT_ON, angular_rate=True)
    sim = simulate(sc)
    ar = aided_from_sim(sim, sc.filter)
    lay = ar.setup.layout
    zaru = ar.innovations[ar.innovations.sensor == "zaru"]
    assert len(zaru) == 600 and zaru.accepted.all()  # once per 1-s window (1 s .. 600 s)
    e = (ar.est[-1, lay.BG] - sim.imu.gyro_bias_radps[-1]) / ar.sd[-1, lay.BG]
    assert np.all(np.abs(e) < 3.0)
    limit = math.sqrt(zaru_r(ar.setup) / len(zaru))
    assert limit <= ar.sd[-1, lay.BG][2] < 1.5 * limit
    assert ar.sd[-1, lay.BG][2] < ar.sd[0, lay.BG][2] / 2.0


def test_hold_then_taxi_nees_in_band():
    """20 seeded runs of scenarios/taxi.toml (hold, taxi at 5 m/s with a turn, stop, hold; GPS
    lost after 100 s so the stop and the last hold are ZUPT-only): the time-averaged ANEES of
    position and attitude inside the 95 % chi-square band for N = 20 (Bar-Shalom et al. 2001,
    Sec. 5.4.2), and neither the 9-state ANEES nor its velocity part above the band: the velocity
    part is pessimistic by construction, because the simulated vehicle is exactly at rest (the
    pseudo-measurement's true noise is zero while the filter assumes velocity_sd_mps; for a
    random-walk error tracked with K << 1 the error variance is then half the filter's), so it is
    only required to stay above a quarter of its 3 degrees of freedom."""
    sc = load_scenario("taxi")
    assert sc.filter.zupt.enabled
    truth = trajectory.generate(sc.initial, sc.segments, sc.dt)
    n_runs = 20
    nees = []
    for i in range(n_runs):
        ar = aided_from_sim(simulate(sc, seed=sc.seed + i, truth=truth), sc.filter)
        assert (ar.innovations.sensor == "zupt").sum() > 1000  # both holds
        nees.append(ar.health[["nees", "nees_pos", "nees_vel", "nees_att"]].to_numpy())
    anees = np.mean(nees, axis=0).mean(axis=0)
    lo9, hi9 = chi2.ppf([0.025, 0.975], 9 * n_runs) / n_runs
    lo3, hi3 = chi2.ppf([0.025, 0.975], 3 * n_runs) / n_runs
    assert lo3 < anees[1] < hi3 and lo3 < anees[3] < hi3, anees
    assert 0.75 < anees[2] < hi3, anees
    assert anees[0] < hi9, anees


def test_detector_never_fires_on_the_moving_default_flight(algiers, algiers_truth):
    """The default flight (scenarios/algiers.toml) with ZUPT switched on: ZUPTs are applied in
    the 120-s hold before the take-off roll, and never while the aircraft moves -- at every ZUPT
    epoch the true speed is below 0.01 m/s (the pseudo-measurement's sigma), through the take-off
    roll, the turns and the straight cruise (where the IMU alone reads as at rest: the speed
    gate)."""
    sc = algiers.replace(filter=dataclasses.replace(algiers.filter, zupt=ZUPT_ON))
    ar = aided_from_sim(simulate(sc, truth=algiers_truth), sc.filter)
    z = ar.innovations[ar.innovations.sensor == "zupt"]
    k = np.searchsorted(algiers_truth.t, z.t_s.to_numpy() - 1e-9)
    speed = np.linalg.norm(algiers_truth.vel_n[k], axis=1)
    assert len(z) > 1000 and z.t_s.max() < 125.0
    assert speed.max() < 0.01


def test_zupt_in_chunks_equals_single_call():
    """The detector's window spans chunk boundaries (its tail travels in AidedState): the taxi
    run in uneven chunks equals the single call bit for bit."""
    import pandas as pd

    sc = load_scenario("taxi")
    sim = simulate(sc)
    setup = navigator.filter_setup(sc.filter, sim.imu_spec, sim.gps_spec, sim.baro_spec)
    t, th, dv, dt = sim.truth.t, sim.imu.dtheta, sim.imu.dv, sim.dt
    whole = navigator.run_aided(t, th, dv, dt, sim.nav0(), setup, sim.gps, sim.baro, sc.gps.lever_arm_m)
    cuts = [0, 1, 20, 3333, 5000, 9001, len(dt)]
    state = navigator.aided_start(t, th, dv, dt, sim.nav0(), setup)
    parts = []
    for a, b in zip(cuts, cuts[1:]):
        T = t[a:b + 1]
        out = navigator.run_aided_chunk(T, th[a:b], dv[a:b], dt[a:b], state, setup, navigator.measurements_in(sim.gps, T),
                                        navigator.measurements_in(sim.baro, T), sc.gps.lever_arm_m, final=b == len(dt))
        parts.append(out)
        state = out[5]
    for i in range(3):
        assert np.array_equal(np.vstack([parts[0][i][:1]] + [p[i][1:] for p in parts]), whole[i])
    innov = pd.concat([p[3] for p in parts if len(p[3])], ignore_index=True)
    assert "zupt" in set(innov.sensor)
    pd.testing.assert_frame_equal(innov, whole[3], check_exact=True)


def test_zupt_config_errors_name_the_key(tmp_path):
    """A bad [filter.zupt] value is refused naming the file and the key."""
    text = (load_scenario("taxi").path.read_text().replace("window_s = 1.0", "window_s = -1.0"))
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=r"bad\.toml: filter\.zupt: window_s must be > 0"):
        load_scenario(p)
    p.write_text(text.replace("window_s = -1.0", "windows_s = 1.0"))
    with pytest.raises(ConfigError, match=r"bad\.toml: filter\.zupt\.windows_s: unknown key"):
        load_scenario(p)


def test_recorded_log_with_zupt(tmp_path):
    """A recorded log (the demo flight's logs, 180-s alignment hold, written by
    recorded.write_sim_logs) run with ``[filter.zupt] enabled = true`` in its run file: ZUPTs
    are applied in the hold and only there (its last one before the 180-s take-off), all
    accepted, and streaming the CSV in chunks gives the same solution."""
    import shutil
    from pathlib import Path

    from irsfusion.recorded import run_logs, write_sim_logs

    sc = load_scenario("log_demo")
    sc = sc.replace(segments=sc.segments[:3])  # hold, take-off roll, rotate: 230 s
    write_sim_logs(simulate(sc), tmp_path, axes=("y", "x", "-z"), kfgins=False)
    src = Path(__file__).resolve().parents[1] / "examples" / "demo_run.toml"
    text = src.read_text() + "\n[filter.zupt]\nenabled = true\n"
    (tmp_path / "run.toml").write_text(text)
    res = [run_logs(tmp_path / "run.toml", chunksize=cs) for cs in (None, 7000)]
    inn = res[0].frames["innovations"]
    z = inn[inn.sensor == "zupt"]
    assert len(z) > 1000 and z.accepted.all() and z.t_s.max() <= 180.5
    assert np.array_equal(res[0].frames["aided"].to_numpy(), res[1].frames["aided"].to_numpy(), equal_nan=True)
    shutil.rmtree(tmp_path, ignore_errors=True)
