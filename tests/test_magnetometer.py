"""The magnetometer (measurements/magnetometer.py), the first sensor added through the sensor
registry: its earth field (the IGRF-13 dipole) against the dipole's closed forms, its simulator's
hard- and soft-iron errors and noise, its heading row against finite differences in both error
models, its own random stream, the heading through the filter (NIS in its chi-square band, the
yaw held through a GPS loss) and a recorded ``mag`` log through ``irsfusion run``.

GIVEN the scenario mag_taxi (taxi with a 10-Hz magnetometer, 1-deg heading, unknown initial yaw
of 10 deg sd) WHEN simulated and filtered THEN the figures below hold."""

import dataclasses
import math

import numpy as np
import pandas as pd
import pytest

from irsfusion import earth, errors, state
from irsfusion.attitude import euler_to_quat, quat_to_mat
from irsfusion.measurements import magnetometer as mag
from irsfusion.measurements import registry
from irsfusion.scenario import load_scenario
from _runfiles import car_run

G = np.array([mag.IGRF13_G11, mag.IGRF13_H11, mag.IGRF13_G10]) / mag.NT_PER_UT  # the dipole vector, uT, ECEF
B0 = float(np.linalg.norm(G))  # the dipole's equatorial field at r = a


def _at_ecef_direction(u, h=0.0):
    """Geodetic lat, lon and the ECEF radius of the point on the ellipsoid (height h) whose ECEF
    position is along the unit vector u."""
    lat, lon, _ = earth.ecef_to_lla(*(np.asarray(u) * 6.371e6))
    r = np.linalg.norm(earth.lla_to_ecef(lat, lon, h))
    return float(lat), float(lon), float(r)


def test_dipole_field_closed_forms():
    """At the geomagnetic pole the field is -2 B0 (a/r)^3 u (inward, twice the equatorial one);
    on the dipole's equator it is -g (a/r)^3 (B0 (a/r)^3, along the axis); on the pole's
    meridian the declination is zero; tan I = 2 tan(lat_m) (Campbell 2003 Eq. 2.16) to within
    the geodetic-geocentric vertical difference (< 0.2 deg)."""
    pole = -G / B0  # the north geomagnetic pole's direction (the field points down there)
    lat, lon, r = _at_ecef_direction(pole)
    b = mag.dipole_field_ned(lat, lon, 0.0)
    k = (mag.IGRF_RADIUS_M / r) ** 3
    # rel 1e-9: the point is found along u through the geodetic round trip (ecef_to_lla, lla_to_ecef)
    assert np.linalg.norm(b) == pytest.approx(2.0 * B0 * k, rel=1e-9)
    assert math.degrees(math.atan2(b[2], math.hypot(b[0], b[1]))) > 89.7  # vertical down, to the vertical's tilt
    assert math.degrees(lat) == pytest.approx(80.65, abs=0.05) and math.degrees(lon) == pytest.approx(-72.68, abs=0.05)
    eq = np.cross(pole, [0.0, 0.0, 1.0])
    eq /= np.linalg.norm(eq)
    lat, lon, r = _at_ecef_direction(eq)
    b_e = np.asarray(earth.mat_ne(lat, lon)).T @ mag.dipole_field_ned(lat, lon, 0.0)  # back to ECEF
    np.testing.assert_allclose(b_e, -G * (mag.IGRF_RADIUS_M / r) ** 3, rtol=1e-9, atol=1e-9)
    plon = math.atan2(pole[1], pole[0])
    for la in (-60.0, -10.0, 20.0, 50.0, 75.0):
        assert abs(float(mag.declination(math.radians(la), plon, 0.0))) < 1e-12
        assert abs(float(mag.declination(math.radians(la), plon + math.pi, 0.0))) < 1e-12  # the other side: north too
    for la in (-40.0, 10.0, 45.0):
        b = mag.dipole_field_ned(math.radians(la), plon, 1000.0)
        incl = math.atan2(b[2], math.hypot(b[0], b[1]))
        p = np.asarray(earth.lla_to_ecef(math.radians(la), plon, 1000.0))
        lat_m = math.asin(float(p @ pole) / np.linalg.norm(p))  # geomagnetic latitude
        assert math.degrees(incl) == pytest.approx(math.degrees(math.atan(2.0 * math.tan(lat_m))), abs=0.2)


def _nav(roll=10.0, pitch=-5.0, yaw=120.0, lat=36.7, lon=3.2, h=30.0):
    q = euler_to_quat(*np.radians([roll, pitch, yaw]))
    return np.array([math.radians(lat), math.radians(lon), h, 3.0, -2.0, 0.1, *q])


CAL = dict(hard_iron_ut=(12.0, -5.0, 8.0), soft_iron=(1.04, 0.02, 0.0, 0.02, 0.97, 0.01, 0.0, 0.01, 1.01))


def _reading(nav_t, cfg_sim, noise=(0.0, 0.0, 0.0)):
    """The magnetometer's reading of the true state nav_t (the simulator's equation)."""
    c_nb = np.asarray(quat_to_mat(tuple(nav_t[6:10])))
    b_n = mag.dipole_field_ned(nav_t[0], nav_t[1], nav_t[2])
    S = np.asarray(cfg_sim.soft_iron, float).reshape(3, 3)
    return S @ (c_nb.T @ b_n) + np.asarray(cfg_sim.hard_iron_ut) + np.asarray(noise)


def test_heading_is_zero_at_the_truth_and_the_yaw_error_with_its_sign():
    """Calibrated with the true hard and soft iron, the innovation of a noiseless reading at the
    true state is 0 (to round-off); an INS yaw 1 deg too large gives z = +1 deg (z = yaw_INS -
    yaw_mag) at any tilt; an uncalibrated hard iron a heading error of its size."""
    cfg = mag.MagConfig(enabled=True, **CAL)
    sec = mag.MagSim(**CAL)
    lay = state.make_layout(False)
    for att in ((0.0, 0.0, 10.0), (10.0, -5.0, 120.0), (-20.0, 15.0, -100.0)):
        nav_t = _nav(*att)
        m = _reading(nav_t, sec)
        z, H = mag.mag_row(nav_t, m, cfg, lay.n, lay.ATT)
        assert abs(z[0]) < 1e-12
        nav_c = _nav(att[0], att[1], att[2] + 1.0)
        z1, _ = mag.mag_row(nav_c, m, cfg, lay.n, lay.ATT)
        assert math.degrees(z1[0]) == pytest.approx(1.0, abs=0.02)  # the tilt compensation: exact to second order
    z_unc, _ = mag.mag_row(_nav(), _reading(_nav(), sec), mag.MagConfig(enabled=True), lay.n, lay.ATT)
    assert 5.0 < abs(math.degrees(z_unc[0])) < 60.0  # a 12-uT hard iron against a 27-uT horizontal field


@pytest.mark.parametrize("model", ["phi", "psi"])
def test_heading_row_against_finite_differences(model):
    """H (phi convention, mapped by T for psi: H_psi = H_phi T, errors.fill_T) against central
    differences of z(x(dx)), x(dx) the computed state with error dx injected in that model's own
    definitions (errors.inject_error): attitude steps 1e-5 rad (truncation ~ step^2 = 1e-10),
    position 1 m (the declination's change, ~1e-7 rad/m, is what H leaves out: within atol)."""
    code = errors.PSI if model == "psi" else errors.PHI
    cfg = mag.MagConfig(enabled=True, **CAL)
    lay = state.make_layout(False)
    nav_t = _nav()
    m = _reading(nav_t, mag.MagSim(**CAL))
    _, H = mag.mag_row(nav_t, m, cfg, lay.n, lay.ATT)
    if model == "psi":
        T = np.empty((lay.n, lay.n))
        errors.fill_T(T, nav_t[0], nav_t[2], nav_t[3], nav_t[4], nav_t[5], lay.ints, 1.0)
        H = H @ T
    Hfd = np.zeros(9)
    for i in range(9):
        d = 1e-5 if i >= 6 else (1.0 if i < 3 else 1e-2)
        dx = np.zeros(lay.n)
        dx[i] = d
        zp = mag.mag_row(errors.inject_error(nav_t, dx, code, lay.ints), m, cfg, lay.n, lay.ATT)[0][0]
        zm = mag.mag_row(errors.inject_error(nav_t, -dx, code, lay.ints), m, cfg, lay.n, lay.ATT)[0][0]
        Hfd[i] = (zp - zm) / (2 * d)
    np.testing.assert_allclose(H[0, :9], Hfd, atol=2e-6, rtol=1e-6)
    assert abs(H[0, lay.ATT.start + 2] + 1.0) < 0.5 and np.abs(H[0, 6:9]).max() > 0.1  # the yaw and the tilt terms


def test_simulated_readings_hard_soft_iron_noise_and_own_stream():
    """The readings are S C_nb^T B^n + h + w: the residual against the noiseless model is white
    with the configured sd (its sample variance inside the 99.9 % chi-square band of 3 x N
    values); the stream is the sensor's own (the same numbers for the same seed, other sensors'
    numbers unchanged by it)."""
    from scipy.stats import chi2

    from irsfusion.simulate import simulate

    sc = load_scenario("mag_taxi")
    sim = simulate(sc)
    tab = sim.sensors["mag"]
    assert list(tab.columns) == list(mag.MAG_COLUMNS) and len(tab) == 200 * 10
    sec = registry.scenario_section(sc, "mag")
    rows = mag.mag_epochs(sec, len(sim.truth.t), sim.truth.dt)
    ideal = mag.mag_readings(dataclasses.replace(sec, noise_ut=0.0), sc, sim.truth, rows, np.zeros((len(rows), 3)))
    w = (tab[list(mag.MAG_COLUMNS[1:])] - ideal[list(mag.MAG_COLUMNS[1:])]).to_numpy()
    n = w.size
    ss = float((w ** 2).sum()) / sec.noise_ut ** 2
    assert chi2.ppf(0.0005, n) < ss < chi2.ppf(0.9995, n)
    assert abs(float(np.corrcoef(w[:-1, 0], w[1:, 0])[0, 1])) < 4.0 / math.sqrt(len(w))  # white
    again = simulate(sc)
    pd.testing.assert_frame_equal(again.sensors["mag"], tab, check_exact=True)
    base = simulate(sc.replace(mag=None))  # without [mag]
    assert np.array_equal(base.imu.dtheta, sim.imu.dtheta) and base.gps.equals(sim.gps) and base.baro.equals(sim.baro)
    other = simulate(sc, seed=sc.seed + 1).sensors["mag"]
    assert not np.allclose(other.mag_x_ut.to_numpy(), tab.mag_x_ut.to_numpy())


@pytest.fixture(scope="module")
def runs():
    """mag_taxi with and without the magnetometer heading (the same seed: the same readings)."""
    from irsfusion.pipeline import run_compare

    sc = load_scenario("mag_taxi")
    off = sc.replace(filter=dataclasses.replace(sc.filter, sensors=()))
    return run_compare(sc), run_compare(off)


def test_heading_through_the_filter(runs):
    """The heading's NIS mean inside its 99 % chi-square band (2000 one-dof values), every heading
    accepted; at the end of the first hold (t = 59 s, GPS position only, no motion) the yaw sd is
    below 0.2 deg with the magnetometer (above 3 deg without: a tactical IMU's gyrocompassing from
    the 10-deg prior) and the yaw error within 3 sigma; at the end (100 s without GPS) still below
    0.3 deg."""
    from irsfusion.evaluation import chi2_mean_band

    on, off = runs
    a = on.summary["aided"]
    assert a["mag_accepted"] == 2000 and a["mag_rejected"] == 0
    lo, hi = chi2_mean_band(2000, 2000, 0.005, 0.995)
    assert lo < a["nis_mag_mean"] < hi
    assert "nis_mag_mean" not in off.summary["aided"]
    t = on.aided.t
    lay = on.aided.setup.layout
    iy = lay.ATT.start + 2
    k = int(np.searchsorted(t, 59.0))
    sd_on, sd_off = math.degrees(on.aided.sd[k, iy]), math.degrees(off.aided.sd[k, iy])
    assert sd_on < 0.2 and sd_off > 3.0  # without: 10 deg at the start, ~5 deg after 60 s of gyrocompassing
    # the down attitude error (phi; the psi angle's differs by the position error / R, < 1e-6 rad here)
    assert abs(math.degrees(on.aided.err["phi"][k, 2])) < 3 * sd_on
    assert math.degrees(on.aided.sd[-1, iy]) < 0.3
    inn = on.aided.innovations
    assert (inn.sensor == "mag").sum() == 2000


def test_outputs_name_the_magnetometer(runs, tmp_path):
    """innovations.csv gains innov_mag_heading_rad / sd_innov_mag_heading_rad (only with the
    magnetometer), mag.csv is written beside gps.csv, summary.json counts it."""
    import json

    from irsfusion.pipeline import write_compare

    on, off = runs
    write_compare(on, tmp_path / "on")
    write_compare(off, tmp_path / "off")
    cols_on = pd.read_csv(tmp_path / "on" / "innovations.csv", nrows=1).columns
    cols_off = pd.read_csv(tmp_path / "off" / "innovations.csv", nrows=1).columns
    assert "innov_mag_heading_rad" in cols_on and "sd_innov_mag_heading_rad" in cols_on
    assert "innov_mag_heading_rad" not in cols_off
    assert list(pd.read_csv(tmp_path / "on" / "mag.csv", nrows=1).columns) == list(mag.MAG_COLUMNS)
    s = json.loads((tmp_path / "on" / "summary.json").read_text())
    assert s["aided"]["mag_accepted"] == 2000


def _wander_fd(w_t, m, cfg, lay):
    """Central differences of the wander row's z over psi errors injected into the WNAV state w_t
    (wander_errors.inject_error): attitude steps 1e-5 rad, position 1 m."""
    from irsfusion import wander_errors

    Hfd = np.zeros(9)
    for i in range(9):
        d = 1e-5 if i >= 6 else (1.0 if i < 3 else 1e-2)
        dx = np.zeros(lay.n)
        dx[i] = d
        zp = mag.mag_row(wander_errors.inject_error(w_t, dx, lay.ints), m, cfg, lay.n, lay.ATT, lay.POS)[0][0]
        zm = mag.mag_row(wander_errors.inject_error(w_t, -dx, lay.ints), m, cfg, lay.n, lay.ATT, lay.POS)[0][0]
        Hfd[i] = (zp - zm) / (2 * d)
    return Hfd


@pytest.mark.parametrize("alpha_deg", [0.0, 35.0, -120.0])
def test_wander_heading_row_against_finite_differences_and_the_ned_row(alpha_deg, monkeypatch):
    """The wander-frame row (magnetometer module docstring): z equals the NED z at any wander angle
    (to round-off); H against central differences of z over the wander filter's psi errors,
    with the declination held at the true position (the model's own approximation, as the NED
    row: then the position columns, the level turn of north tan(lat) Theta_w dr included, are
    exact to the steps' truncation, < 1e-10 rad/m); and H is the NED row H_phi T (errors.fill_T)
    turned into wander axes (dr^w = Rz dr^n, psi^w = Rz psi^n): H_w = H_n Rz^T on POS and ATT."""
    from irsfusion import wander

    cfg = mag.MagConfig(enabled=True, **CAL)
    lay = state.make_layout(False)
    nav_t = _nav()
    m = _reading(nav_t, mag.MagSim(**CAL))
    w_t = wander.from_ned(nav_t, math.radians(alpha_deg))
    zn, Hn = mag.mag_row(nav_t, m, cfg, lay.n, lay.ATT)
    zw, Hw = mag.mag_row(w_t, m, cfg, lay.n, lay.ATT, lay.POS)
    assert abs(zw[0] - zn[0]) < 1e-12
    d0 = float(mag.declination(nav_t[0], nav_t[1], nav_t[2]))
    monkeypatch.setattr(mag, "declination", lambda lat, lon, h: d0)
    Hfd = _wander_fd(w_t, m, cfg, lay)
    np.testing.assert_allclose(Hw[0, 6:9], Hfd[6:9], atol=1e-9)
    np.testing.assert_allclose(Hw[0, 0:3], Hfd[0:3], atol=1e-12)
    assert np.abs(Hw[0, 0:2]).max() > 1e-8  # the position columns are not empty (~1e-7 rad/m)
    assert np.all(Hw[0, 3:6] == 0.0) and np.all(Hw[0, 9:] == 0.0)
    T = np.empty((lay.n, lay.n))
    errors.fill_T(T, nav_t[0], nav_t[2], nav_t[3], nav_t[4], nav_t[5], lay.ints, 1.0)
    Hn = Hn @ T
    a = math.radians(alpha_deg)
    rz = np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(Hw[0, 6:9], Hn[0, 6:9] @ rz.T, atol=1e-12)
    np.testing.assert_allclose(Hw[0, 0:3], Hn[0, 0:3] @ rz.T, atol=1e-15, rtol=1e-6)


def test_latitude_rule_skips_headings_near_a_pole():
    """Above ``max_lat_deg`` (89 deg) the reading gives no update in both frames (the warning:
    the transpolar test below); at 88.9 deg it is applied (on the meridian away from the
    geomagnetic pole, 80.65 N 72.68 W, where the dipole's horizontal field is 5.5 uT, above the 5-uT floor); the key is
    validated."""
    from irsfusion import wander

    cfg = mag.MagConfig(enabled=True, **CAL)
    lay = state.make_layout(False)
    for lat in (89.5, -89.5):
        nav_t = _nav(lat=lat)
        m = _reading(nav_t, mag.MagSim(**CAL))
        assert mag.mag_row(nav_t, m, cfg, lay.n, lay.ATT) is None
        assert mag.mag_row(wander.from_ned(nav_t, 0.3), m, cfg, lay.n, lay.ATT, lay.POS) is None
    nav_t = _nav(lat=88.9, lon=107.0)
    m = _reading(nav_t, mag.MagSim(**CAL))
    assert abs(mag.mag_row(wander.from_ned(nav_t, 0.3), m, cfg, lay.n, lay.ATT, lay.POS)[0][0]) < 1e-9
    with pytest.raises(ValueError, match=r"max_lat_deg must be in \(0, 90\]"):
        mag.MagConfig(max_lat_deg=91.0).validate()


def test_wander_frame_magnetometer_agrees_with_ned():
    """mag_taxi (36.7 N; ZUPT, the 10-Hz heading, 100 s without GPS) filtered in the NED and the
    wander-azimuth frame from the same initial error: the same 2000 headings accepted, and the
    solutions within the issue's bounds (tests/test_wander_features.py) on every sample: < 1 mm
    and < 1e-8 rad (the two filters' rows are the same to first order: the row test above)."""
    from _frame_pair import ned_and_wander
    from _navdiff import att_diff, pos_diff

    out = ned_and_wander(load_scenario("mag_taxi"))
    a, b = out["ned"], out["wander"]
    assert a.summary["mag_accepted"] == b.summary["mag_accepted"] == 2000
    assert pos_diff(a.nav, b.nav).max() < 1e-3  # measured 8.2e-6 m
    assert att_diff(a.nav, b.nav).max() < 1e-8  # measured 1.2e-9 rad


def test_bad_mag_keys_name_the_key(tmp_path):
    from irsfusion.config import ConfigError, load_toml
    from irsfusion.resources import bundled_file
    from irsfusion.scenario import scenario_from_mapping

    data = load_toml(bundled_file("scenarios", "mag_taxi"))
    bad = dict(data, filter=dict(data["filter"], mag=dict(data["filter"]["mag"], sd_deg=-1.0)))
    with pytest.raises(ConfigError, match=r"filter\.mag: sd_deg must be in \(0, 90\]"):
        scenario_from_mapping(bad, "x.toml")
    bad = dict(data, mag=dict(data["mag"], soft_iron=[1.0, 0.0]))
    with pytest.raises(ConfigError, match=r"mag: soft_iron must be 9 finite numbers"):
        scenario_from_mapping(bad, "x.toml")
    bad = dict(data, mag=dict(data["mag"], bias=1.0))
    with pytest.raises(ConfigError, match=r"mag\.bias: unknown key"):
        scenario_from_mapping(bad, "x.toml")


# ---- a recorded mag log -----------------------------------------------------------------------

# scenarios/car.toml's run file (tests/_runfiles.py) with the mag log and the magnetometer's
# calibration (the hard and soft iron of mag_taxi's [mag] table)
MAG_TABLE = ("filter.mag", "enabled = true\nsd_deg = 1.0\nhard_iron_ut = [12.0, -5.0, 8.0]\n"
             "soft_iron = [1.04, 0.02, 0.0, 0.02, 0.97, 0.01, 0.0, 0.01, 1.01]")
RUN = car_run("car_mag", extra_logs=(("mag", "mag.csv"),), tables=(MAG_TABLE,))
RUN_WANDER = car_run("car_mag", frame="wander", extra_logs=(("mag", "mag.csv"),), tables=(MAG_TABLE,))


@pytest.fixture(scope="module")
def car_logs(tmp_path_factory):
    """scenarios/car.toml with the magnetometer of mag_taxi, written as recorded logs (mag.csv by
    the same writer as gps.csv) with a run file that applies it."""
    from irsfusion.config import load_toml
    from irsfusion.recorded import write_sim_logs
    from irsfusion.resources import bundled_file
    from irsfusion.scenario import scenario_from_mapping
    from irsfusion.simulate import simulate

    p = bundled_file("scenarios", "car")
    data = load_toml(p)
    data["mag"] = dict(load_toml(bundled_file("scenarios", "mag_taxi"))["mag"])
    data.pop("vibration", None)
    sim = simulate(scenario_from_mapping(data, p))
    folder = tmp_path_factory.mktemp("carmag")
    write_sim_logs(sim, folder, kfgins=False)
    (folder / "run.toml").write_text(RUN)
    return folder, sim


@pytest.fixture(scope="module")
def car_run_ned(car_logs):
    """``irsfusion run`` of the car's mag log in the NED frame (run once for the tests below)."""
    from irsfusion import recorded

    return recorded.run_logs(car_logs[0] / "run.toml")


def test_recorded_mag_log_through_run(car_logs, car_run_ned):
    """``irsfusion run`` with ``[logs] mag``: the headings applied (NIS in its 99 % band), the
    streamed run equal to the whole one, the log read by the package's table rules (a field in
    nT is refused naming the line)."""
    from irsfusion import recorded
    from irsfusion.evaluation import chi2_mean_band
    from irsfusion.logs.schema import LogError

    folder, sim = car_logs
    assert (folder / "mag.csv").is_file()
    res = car_run_ned
    info = res.summary["input"]["mag"]
    assert info["rows"] == len(sim.sensors["mag"]) and info["used"] and info["file"].endswith("mag.csv")
    a = res.summary["aided"]
    n = a["mag_accepted"]
    assert n > 0.95 * len(sim.sensors["mag"]) * (1 - 130 / 420) and a["mag_rejected"] <= 0.001 * n + 1
    lo, hi = chi2_mean_band(n, n, 0.005, 0.995)
    assert lo < a["nis_mag_mean"] < hi
    streamed = recorded.run_logs(folder / "run.toml", chunksize=7000)
    pd.testing.assert_frame_equal(streamed.frames["innovations"], res.frames["innovations"], check_exact=True)
    bad = pd.read_csv(folder / "mag.csv")
    bad.loc[5, "mag_x_ut"] *= 1000.0  # nT
    bad.to_csv(folder / "mag_nt.csv", index=False)
    with pytest.raises(LogError, match=r"mag_nt\.csv: line 7: a field component above 1000 uT"):
        mag.load_mag(folder / "mag_nt.csv")


def test_transpolar_run_applies_the_heading_below_the_latitude_limit_only():
    """The latitude rule through the wander filter (magnetometer module docstring): transpolar_mc
    (86.1 N towards the pole, 89 deg passed at t = 1345 s) cut to 1500 s at 10 Hz, with a 1-Hz
    magnetometer (its readings from the registry's simulator on the truth, the dipole field, no
    iron) applied at 1 deg (min_horizontal_ut 2: the dipole's horizontal field is 4.9-5.3 uT this
    close to the geomagnetic pole, 80.65 N). The headings are applied up to 89 deg and none
    beyond, with the one warning naming filter.mag.max_lat_deg; their NIS mean is inside its 99 %
    band about its expected value. Measured: 1345 headings applied (up to 88.9997 deg), the 155
    readings beyond 89 deg skipped; NIS mean 0.646 against 0.619 expected."""
    from irsfusion import navframe, navigator, pipeline
    from irsfusion.evaluation import chi2_mean_band
    from irsfusion.scenario import load_route_scenario
    from irsfusion.simulate import rng_streams, simulate

    base = load_route_scenario("transpolar_mc")
    segs = base.segments[:2] + (dataclasses.replace(base.segments[2], duration_s=1380.0),)
    sc = base.replace(segments=segs, imu=dataclasses.replace(base.imu, rate_hz=10.0))
    sim = simulate(sc)
    tr = sim.truth
    sec = mag.MagSim(rate_hz=1.0, noise_ut=0.07)  # 0.8 deg of heading at the 5-uT horizontal field
    rows = mag.mag_epochs(sec, len(tr.t), tr.dt)
    table = mag.mag_readings(sec, sc, tr, rows, mag.mag_draws(sec, len(rows), registry.rng_for(sc.seed, "mag")))
    cfg = dataclasses.replace(sc.filter, sensors=(("mag", mag.MagConfig(enabled=True, min_horizontal_ut=2.0)),))
    specs = sim.specs
    setup = navigator.filter_setup(cfg, specs.filter_imu, specs.filter_gps, specs.filter_baro, frame="wander")
    nav0 = pipeline.initial_estimate(sim.nav0(), setup, rng_streams(sim.seed)["init"], "wander")
    st0 = navigator.aided_start(tr.t, sim.imu.dtheta, sim.imu.dv, sim.dt, nav0, setup)
    with pytest.warns(UserWarning, match=r"filter\.mag\.max_lat_deg") as rec:
        fnav, _sd, _est, innov, _n, _st = navigator.run_aided_chunk(
            tr.t, sim.imu.dtheta, sim.imu.dv, sim.dt, st0, setup, lever_arm_b=sc.gps.lever_arm_m,
            use_gps_velocity=cfg.gps_velocity, final=True, tables={"gps": sim.gps, "baro": sim.baro, "mag": table})
    assert sum("max_lat_deg" in str(w.message) for w in rec) == 1
    m = innov[innov.sensor == "mag"]
    lat_at = np.interp(m.t_s.to_numpy(), tr.t, np.degrees(tr.lat))
    beyond = (np.degrees(tr.lat[rows]) > 89.0 + 1e-3).sum()  # readings taken beyond the limit
    assert beyond > 30 and len(m) > 1000 and lat_at.max() <= 89.0 + 1e-3
    assert len(m) + beyond >= len(rows) - 5  # every reading below the limit applied (a few at the field floor)
    assert (m.accepted == 1).mean() > 0.99
    # the heading noise is 0.07 uT / B_H rad against the filter's 1 deg: the NIS mean is the mean of
    # (0.07 uT / B_H / 1 deg)^2 along the path (computed from the truth)
    bh = np.hypot(*mag.dipole_field_ned(tr.lat[rows], tr.lon[rows], tr.alt[rows])[:, :2].T)
    expect = float(np.mean((sec.noise_ut / bh[np.degrees(tr.lat[rows]) <= 89.0]) ** 2)) / math.radians(1.0) ** 2
    lo, hi = chi2_mean_band(len(m), len(m), 0.005, 0.995)
    assert lo * expect < m.nis.mean() < hi * expect * 1.1  # 10 %: the INS yaw sigma's share, small at 1 deg
    assert navframe.to_ned(fnav, "wander")[0].shape[0] == len(tr.t)


def test_recorded_mag_log_in_the_wander_frame_agrees_with_ned(car_logs, car_run_ned):
    """``irsfusion run`` with ``[logs] mag`` and ``[nav] frame = "wander"`` (issue 30): the same
    headings accepted and the aided solution the NED one to the issue's bounds (< 1 mm,
    < 1e-8 rad on every 20th sample)."""
    from _navdiff import att_diff, pos_diff

    from irsfusion import recorded

    folder, _sim = car_logs
    (folder / "run_wander.toml").write_text(RUN_WANDER)
    a, b = car_run_ned, recorded.run_logs(folder / "run_wander.toml")
    assert b.summary["nav_frame"] == "wander"
    assert a.summary["aided"]["mag_accepted"] == b.summary["aided"]["mag_accepted"] > 1000
    assert pos_diff(a.aided_nav, b.aided_nav).max() < 1e-3
    assert att_diff(a.aided_nav[::20], b.aided_nav[::20]).max() < 1e-8
