"""IMU transient detectors that do not fire on clean real data (issue 23): a sample is replaced
only when beyond the range or inconsistent with the GNSS velocity (recorded/imucheck.py), a
screened transient is otherwise reported and kept; road vibration, potholes and braking
transients in the simulated car (sensors/vibration.py).

Real logs: the rtkexplorer drive (as ``irsfusion run`` loads it) and the rtkexplorer walk (its
IMU and RTKLIB velocity read directly, benchmarks/imu_transients.py). Simulated: the car
scenario cut to 80 s (20 s parked, away to 15 m/s, 30 s straight, a 15-s turn) with its road
vibration, every IMU preset at 10, 100 and 200 Hz, written as recorded logs.
"""

from __future__ import annotations

import dataclasses
import math
import sys

import numpy as np
import pytest

from _repo import repo_root, shared_folder
from irsfusion.recorded import imucheck
from irsfusion.recorded.imugaps import Bridger
from irsfusion.recorded.runfile import load_runfile
from irsfusion.scenario import load_scenario
from irsfusion.simulate import simulate

sys.path.insert(0, str(repo_root() / "benchmarks"))
import imu_transients as bench  # noqa: E402

sys.path.pop(0)

DRIVE = shared_folder() / "data" / "rtkexplorer_drive0708"
WALK = shared_folder() / "data" / "rtkexplorer_walk0827"
PRESETS = ("navigation", "tactical", "automotive", "consumer", "thesis", "ideal")
SPIKE_T = (35.5, 52.3, 71.7)  # s, simulated car: moving (accelerating, straight, in the turn)
GYRO_SPIKE_T = (45.0, 52.3, 71.7)  # s, straight and in the turn (not at the end of the acceleration: see the test)


def _with_spikes(lg, rows, col, axis, value):
    """A copy of the ImuLog with ``value`` added to one axis of ``col`` on the given rows."""
    arr = getattr(lg, col).copy()
    arr[rows, axis] += value
    return dataclasses.replace(lg, **{col: arr})


def _run(lg, gv, cfg):
    b = Bridger(cfg, gv)
    list(b.chunks([lg]))
    return b


# ---- real logs ---------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def drive():
    if not (DRIVE / "imu.csv").is_file():
        pytest.skip(f"shared data not found: {DRIVE}")
    lg, gv, cfg = bench.drive_inputs(shared_folder())
    return lg, gv, dataclasses.replace(cfg, outlier_mad=12.0)


def test_drive0708_replaces_nothing(drive):
    """GIVEN the real drive WHEN the default detector runs THEN no sample is replaced; the one
    sample the old MAD rule replaced (line 28524, t = 243547.048 s, 15.4 robust sigmas in a
    vibration episode) is screened, tested and kept (its Lambda negative: the GNSS velocity
    prefers the sample as it is)."""
    b = _run(*drive)
    r, k = b.report(), b.transients_report()
    assert r["outliers_gnss"] == r["outliers_range"] == r["gaps"] == 0, r
    assert k["count"] == 1 and k["line"] == [28524] and k["t_s"][0] == pytest.approx(243547.048, abs=1e-3)
    assert k["gnss_lambda"][0] < 0.0 and k["gnss_test"]["window_half_s"] == 10.0


def test_drive0708_spikes_are_caught(drive):
    """GIVEN +1 m/s added to one accelerometer sample (x, y, z in turn) at 8 times 60 s apart on
    the real drive WHEN run THEN at least 7 are replaced (measured 8; the benchmark's 50 random
    spikes: 96 %) and nothing else is."""
    lg, gv, cfg = drive
    t = lg.t
    rows = [int(np.searchsorted(t, t[0] + 40.0 + 60.0 * i)) for i in range(8)]
    for i, k in enumerate(rows):
        lg = _with_spikes(lg, [k], "dv", i % 3, 1.0)
    b = _run(lg, gv, cfg)
    got = [e for e in b.events if e.kind == "outlier_gnss"]
    assert len(got) >= 7, [(x.t_s, x.lam) for x in b.transients]
    assert all(int(np.searchsorted(t, e.t1)) in rows for e in got)


@pytest.fixture(scope="module")
def walk():
    if not (WALK / "imu_1730_sf.csv").is_file():
        pytest.skip(f"shared data not found: {WALK}")
    return bench.walk_inputs(WALK)


def test_walk_replaces_nothing_and_its_statistic_stays_below_the_threshold(walk):
    """GIVEN the real walk (167 Hz consumer MEMS, 4-Hz RTK velocity with RTKLIB's own sd) WHEN the
    detector runs THEN nothing is replaced or screened, and the GNSS statistic Lambda / scale of
    the 40 samples the screen ranks highest stays below the threshold (measured: at most 30 of
    200 against 35.0; the walk's velocity residuals have heavy tails, 4.8 % beyond 4 sigma)."""
    lg, gv, cfg = walk
    b = _run(lg, gv, dataclasses.replace(cfg, outlier_mad=12.0))
    assert b.report()["outliers_gnss"] == 0 and b.transients_report()["count"] == 0
    from irsfusion.recorded.imugaps import screen

    t, dt, dth, dv = lg.t, lg.dt, lg.dtheta, lg.dv
    _, stat = screen(dth / dt[:, None], dv / dt[:, None], lg.nominal_dt, dataclasses.replace(cfg, outlier_mad=1e-9))
    edge = int(cfg.window_s / lg.nominal_dt) + 2
    inner = np.arange(edge, len(t) - edge)
    lam = imucheck.threshold(1.0 / lg.nominal_dt, cfg.outlier_pfa_per_h)
    for k in inner[np.argsort(stat[inner])[::-1][:40]]:
        v = imucheck.glrt(t, dt, dth, dv, int(k), 0.5 * (dth[k - 1] + dth[k + 1]), 0.5 * (dv[k - 1] + dv[k + 1]),
                          gv, cfg.lever_arm_m, cfg.window_s, cfg.bias_sd)
        assert v.m > 0 and not v.replace(lam) and v.lam / v.scale < lam, (t[k], v)


def test_threshold_is_the_union_bound():
    """lambda: 3600 f Q(sqrt(lambda)) = P_FA per hour (imucheck docstring): 34.0 at 100 Hz for
    1e-3 / h; higher for a higher rate or a lower probability."""
    from scipy.stats import norm

    lam = imucheck.threshold(100.0, 1e-3)
    assert lam == pytest.approx(33.98, abs=0.01)
    assert 3600.0 * 100.0 * norm.sf(math.sqrt(lam)) == pytest.approx(1e-3, rel=1e-9)
    assert imucheck.threshold(200.0, 1e-3) > lam > imucheck.threshold(10.0, 1e-3)


# ---- the simulated car with road vibration -----------------------------------------------------


def _car(grade, rate, tmp_path_factory):
    return bench.car_inputs(grade, rate, tmp_path_factory.mktemp(f"car_{grade}_{int(rate)}"), short=True)


@pytest.fixture(scope="module")
def cars(tmp_path_factory):
    return {(g, r): _car(g, r, tmp_path_factory) for g in PRESETS for r in (10.0, 100.0, 200.0)}


def test_vibrating_car_replaces_nothing(cars):
    """GIVEN the car with its road vibration (0.5 m/s^2 and 0.5 deg/s RMS at 3-50 Hz, potholes
    of 2 g, a brake-and-recover surge) for every IMU preset at 10, 100 and 200 Hz WHEN loaded as
    a recorded run THEN no sample is replaced; at 100 and 200 Hz the pothole impacts pass the
    screen (the rule that replaced them before) and are kept, at 10 Hz the increments average
    them out."""
    for (grade, rate), (sim, inp) in cars.items():
        r, k = inp.bridger.report(), inp.bridger.transients_report()
        assert r["outliers_gnss"] == r["outliers_range"] == 0, (grade, rate, r)
        if rate >= 100.0:
            assert k["count"] >= 1 and k["untested_no_gnss"] == 0, (grade, rate, k)
            assert all(x < imucheck.threshold(rate) for x in k["gnss_lambda"]), (grade, rate, k)


@pytest.mark.parametrize("rate", [10.0, 100.0, 200.0])
def test_vibrating_car_spikes_are_caught(cars, rate):
    """GIVEN +1 m/s on one accelerometer sample (x, y, z) at three times while moving, or +1 deg
    on one roll or pitch gyro sample at three other times (tactical IMU, vibration on) WHEN loaded
    THEN each is replaced and nothing else. Not caught, as the physics says: a yaw spike while
    the car does not accelerate sideways (no velocity signature), and a tilt spike at the end of
    the acceleration (measured Lambda -2 for roll at 35.5 s: a 1-deg tilt step after 15 s at 1
    m/s^2 has the velocity signature of a 10-deg yaw and 1-deg tilt of the window's unknown
    attitude). For the automotive and consumer presets the gyro spikes trade against the gyro
    bias their spec allows (benchmarks/imu_transients.py gives the detection rates)."""
    sim, inp = cars[("tactical", rate)]
    lg, b = inp.whole, inp.bridger
    for col, value, axes, times in (("dv", 1.0, (0, 1, 2), SPIKE_T),
                                    ("dtheta", math.radians(1.0), (0, 1, 0), GYRO_SPIKE_T)):
        rows = [int(np.searchsorted(lg.t, lg.t[0] + x)) for x in times]
        x = lg
        for k, ax in zip(rows, axes):
            x = _with_spikes(x, [k], col, ax, value)
        got = _run(x, b.gnss, b.cfg)
        ev = [e for e in got.events if e.kind == "outlier_gnss"]
        assert [int(np.searchsorted(lg.t, e.t1)) for e in ev] == rows, (col, rate, got.transients)


def test_vibration_is_real_motion_the_ideal_imu_follows(cars):
    """The vibration enters the truth and the IMU together (sensors/vibration.py, first order):
    the free-inertial solution of the ideal IMU at 200 Hz follows the vibrating truth over the
    80 s to 0.02 m and 1 mm/s (measured 7.5 mm, 0.3 mm/s, the neglected terms of the module;
    a perturbation model only first order in the attitude gave 0.35 m and 17 mm/s after the
    brake surge), and the random vibration has the RMS asked for
    while moving (0.5 m/s^2 per axis, within 10 %: the 60 s hold the sample RMS of a band of
    ~2800 frequency bins)."""
    from irsfusion import earth
    from irsfusion.strapdown import run_free

    sim, _ = cars[("ideal", 200.0)]
    tr = sim.truth
    nav = run_free(sim.nav0(), sim.imu.dtheta, sim.imu.dv, sim.dt)
    dn, de, dd = earth.local_ned_offset(nav[:, 0], nav[:, 1], nav[:, 2], tr.lat, tr.lon, tr.alt)
    assert np.max(np.abs(dd)) < 0.02 and np.max(np.hypot(dn, de)) < 0.02
    assert np.max(np.abs(nav[:, 3:6] - tr.vel_n)) < 1e-3
    from irsfusion import trajectory

    base = trajectory.generate(sim.scenario.initial, sim.scenario.segments, sim.scenario.dt)
    moving = np.linalg.norm(base.vel_n[1:], axis=1) > 3.0
    f_add = (tr.dv - base.dv)[moving] / tr.dt
    rms = np.sqrt(np.median(f_add ** 2, axis=0) / 0.4549)  # median of chi2(1) = 0.4549: robust to the shocks
    assert np.all(np.abs(rms / 0.5 - 1.0) < 0.1), rms


def test_vibration_has_its_own_random_stream():
    """Enabling [vibration] changes no other stream: the IMU's error draw, the GPS and baro noise
    and the initial-error draw are those of the same seed without vibration."""
    sc = load_scenario(repo_root() / "scenarios" / "car.toml")
    s = sc.segments
    sc = sc.replace(segments=(dataclasses.replace(s[0], duration_s=20.0), s[1]))
    on = simulate(sc)
    off = simulate(sc.replace(vibration=dataclasses.replace(sc.vibration, enabled=False)))
    for f in ("gyro_bias_radps", "accel_bias_mps2"):
        assert np.array_equal(getattr(on.imu, f), getattr(off.imu, f))
    # the GPS noise: the fixes differ only by the vibration's own motion at the antenna (the
    # surge's 0.2 m, the dive's 1.4 deg x 1.3 m lever arm), not by a new 3-m noise draw
    dn = (on.gps.lat_deg - off.gps.lat_deg).to_numpy() * 111.0e3
    de = (on.gps.lon_deg - off.gps.lon_deg).to_numpy() * 111.0e3 * math.cos(math.radians(36.7))
    assert np.max(np.hypot(dn, de)) < 0.3
    assert not np.array_equal(on.imu.dv, off.imu.dv)


def test_bad_keys_are_refused_naming_the_key(cars, tmp_path):
    """A run file's [imu] outlier_pfa_per_h outside (0, 1) and a scenario's bad [vibration] level
    are ConfigErrors naming the file and the key; a streamed simulation refuses [vibration] (its
    spectrum is drawn for the whole flight at once)."""
    from pathlib import Path

    from irsfusion.config import ConfigError
    from irsfusion.streamsim import run_streamed

    _, inp = cars[("tactical", 100.0)]
    folder = Path(inp.info["gps"]["file"]).parent
    text = (folder / "run.toml").read_text().replace("[imu]\n", "[imu]\noutlier_pfa_per_h = 2.0\n")
    for name in ("imu.csv", "gps.csv"):
        (tmp_path / name).write_bytes((folder / name).read_bytes())
    (tmp_path / "run.toml").write_text(text)
    with pytest.raises(ConfigError, match=r"run\.toml.*outlier_pfa_per_h"):
        load_runfile(tmp_path / "run.toml")
    car = (repo_root() / "scenarios" / "car.toml").read_text()
    (tmp_path / "car.toml").write_text(car.replace("accel_rms_mps2 = 0.5", "accel_rms_mps2 = -0.5"))
    with pytest.raises(ConfigError, match=r"car\.toml.*vibration.*accel_rms_mps2"):
        load_scenario(tmp_path / "car.toml")
    with pytest.raises(ValueError, match=r"\[vibration\]"):
        run_streamed(load_scenario(repo_root() / "scenarios" / "car.toml"))
