"""``[nav] frame`` in run files (irsfusion run on recorded logs): a log written from a simulated
flight runs in the NED and the wander-azimuth frames to the same NED solution away from the pole
(free and aided, whole file and streamed), a transpolar log runs in the wander frame through the
crossing and is refused in the NED frame, and what the wander filter cannot do yet is refused
naming the run-file key (exit 2, nothing written)."""

import dataclasses
import math

import numpy as np
import pytest

from irsfusion import earth, recorded
from _navdiff import att_diff, pos_diff
from irsfusion.cli import main
from irsfusion.config import ConfigError
from irsfusion.scenario import load_route_scenario, load_scenario
from irsfusion.simulate import simulate
from _runfiles import demo_run


def write_run(folder, name, frame=None, **kw):
    """The log_demo run file (tests/_runfiles.py: demo_run) written as folder/name."""
    p = folder / name
    p.write_text(demo_run(frame=frame, **kw))
    return p


@pytest.fixture(scope="module")
def demo_logs(tmp_path_factory):
    """The log_demo flight (180 s alignment hold, take-off, climb, turn; navigation-grade IMU,
    GPS 1 Hz with velocity and lever arm, baro) written as recorded logs, IMU in sensor axes."""
    folder = tmp_path_factory.mktemp("wander_logs")
    recorded.write_sim_logs(simulate(load_scenario("log_demo")), folder, axes=("y", "x", "-z"), kfgins=False)
    return folder


@pytest.fixture(scope="module")
def both(demo_logs):
    """The same run file in each frame (no [nav] table: NED, the default)."""
    return {"ned": recorded.run_logs(write_run(demo_logs, "ned.toml")),
            "wander": recorded.run_logs(write_run(demo_logs, "wander.toml", frame="wander"))}


def test_free_inertial_same_solution_in_both_frames(both):
    """The two mechanizations integrate the same increments from the same aligned state: the NED
    outputs agree to round-off (measured 2.9e-6 m, 3.3e-13 rad, 6.6e-11 m/s over the 600 s)."""
    a, b = both["ned"].free_nav, both["wander"].free_nav
    assert a.shape == b.shape and len(a) > 50000
    assert pos_diff(a, b).max() < 1e-4
    assert att_diff(a[::20], b[::20]).max() < 1e-11
    assert np.abs(a[:, 3:6] - b[:, 3:6]).max() < 1e-8


def test_aided_same_solution_in_both_frames(both):
    """Aided (GPS position + velocity with lever arm, baro, scale-factor states): the psi states of
    the two filters differ by Rz(alpha) only (measured 4.1e-6 m, 3.3e-10 rad, 7.1e-8 m/s; the
    simulated default flight's hour: 1.7e-4 m, 3.9e-9 rad, tests/test_navframe.py)."""
    a, b = both["ned"], both["wander"]
    assert pos_diff(a.aided_nav, b.aided_nav).max() < 1e-3
    assert att_diff(a.aided_nav[::20], b.aided_nav[::20]).max() < 1e-8
    assert np.abs(a.aided_nav[:, 3:6] - b.aided_nav[:, 3:6]).max() < 1e-5
    sa, sb = a.summary["aided"], b.summary["aided"]
    assert sa["gps_accepted"] == sb["gps_accepted"] > 500 and sa["baro_accepted"] == sb["baro_accepted"]
    assert sa["nees_mean"] == pytest.approx(sb["nees_mean"], rel=1e-4)
    assert sa["horizontal_error_m"]["rms"] == pytest.approx(sb["horizontal_error_m"]["rms"], abs=1e-3)


def test_outputs_keep_the_ned_columns_and_add_the_wander_headings(both):
    a, b = both["ned"], both["wander"]
    assert a.summary["nav_frame"] == "ned" and b.summary["nav_frame"] == "wander"
    assert b.setup.frame == "wander" and b.setup.frame_parts.nav_size == 17
    extra = ["wander_angle_deg", "wander_heading_deg", "grid_heading_deg"]
    for name in ("free", "aided"):
        ca, cb = list(a.frames[name].columns), list(b.frames[name].columns)
        i = ca.index("yaw_deg") + 1
        assert cb == ca[:i] + extra + ca[i:]  # the NED run's columns, the wander ones after yaw_deg
        da, db = a.frames[name], b.frames[name]
        np.testing.assert_allclose(db["lat_deg"], da["lat_deg"], rtol=0, atol=1e-9)  # deg: < 0.1 mm
        # wander heading = true heading + alpha (wander.py), alpha = -int lon_dot sin(lat) (thesis Eq. II.5)
        d = (db["wander_heading_deg"] - db["yaw_deg"] - db["wander_angle_deg"] + 180.0) % 360.0 - 180.0
        assert np.abs(d).max() < 1e-6
        assert db["wander_angle_deg"].iloc[0] == 0.0
        dlon = np.radians(db["lon_deg"].iloc[-1] - db["lon_deg"].iloc[0])
        assert np.radians(db["wander_angle_deg"].iloc[-1]) == pytest.approx(
            -dlon * math.sin(np.radians(db["lat_deg"].mean())), rel=0.05)


def test_streamed_wander_run_equals_the_whole_file(demo_logs, both):
    """--chunk-rows: the wander filter carried across chunks, equal to the whole-file run."""
    res = recorded.run_logs(demo_logs / "wander.toml", chunksize=7001)
    for name in ("free", "aided"):
        x, y = res.frames[name], both["wander"].frames[name]
        assert list(x.columns) == list(y.columns)
        np.testing.assert_allclose(x.to_numpy(float), y.to_numpy(float), rtol=1e-12, atol=1e-9, equal_nan=True)
    assert res.summary["aided"]["nees_mean"] == pytest.approx(both["wander"].summary["aided"]["nees_mean"], rel=1e-12)


# ---- what the wander filter takes and refuses -----------------------------------------------------


def test_wander_takes_the_phi_model_and_the_land_aiding(demo_logs):
    """The phi model, ZUPT and the lever-arm states compose in the wander frame (docs/polar.md);
    each runs against NED in tests/test_wander_features.py."""
    text = write_run(demo_logs, "phi.toml", frame="wander").read_text().replace('error_model = "psi"', 'error_model = "phi"')
    p = demo_logs / "phi.toml"
    p.write_text(text + "gps_lever_arm_states = true\n[filter.zupt]\nenabled = true\n")
    rf = recorded.load_runfile(p)
    assert rf.filter.error_model == "phi" and rf.filter.zupt.enabled and rf.filter.gps_lever_arm_states


def test_wander_takes_odometer_refuses_bad_frame(demo_logs):
    (demo_logs / "odo.csv").write_text("t_s,speed_mps\n0.0,0.0\n1.0,0.0\n")
    p = write_run(demo_logs, "odo.toml", frame="wander", filt="[filter.odometer]\nenabled = true")
    p.write_text(p.read_text().replace('truth = "truth.csv"', 'truth = "truth.csv"\nodometer = "odo.csv"'))
    assert recorded.load_runfile(p).filter.odometer.enabled is True  # the odometer composes in the wander frame
    p = write_run(demo_logs, "ecef.toml", frame="ecef")
    with pytest.raises(ConfigError, match=r"ecef\.toml: nav: frame must be one of 'ned', 'wander', got 'ecef'"):
        recorded.load_runfile(p)
    p.write_text(p.read_text().replace('frame = "ecef"', 'frames = "ned"'))
    with pytest.raises(ConfigError, match=r"ecef\.toml: nav\.frames: unknown key"):
        recorded.load_runfile(p)
    # the gate-health recovery works in both frames: on by default, [filter.reset] taken as written
    p = write_run(demo_logs, "reset_off.toml", frame="wander", filt="[filter.reset]\nenabled = false")
    assert recorded.load_runfile(p).filter.reset.enabled is False
    p = write_run(demo_logs, "reset_on.toml", frame="wander", filt="[filter.reset]\ngps_after_s = 4.0")
    assert recorded.load_runfile(p).filter.reset.gps_after_s == 4.0
    assert recorded.load_runfile(demo_logs / "wander.toml").filter.reset.enabled is True
    assert recorded.load_runfile(demo_logs / "ned.toml").filter.reset.enabled is True


def test_smoothed_recorded_run_same_in_both_frames(demo_logs, tmp_path):
    """``run --smooth`` in the wander frame (the streamed smoother corrects the frame's own rows,
    recorded.smoothing): the smoothed NED outputs of the two frames agree as the forward ones do
    (< 1 mm, < 1e-8 rad on every output row; the streamed store spilled and removed)."""
    out = {}
    for fr in ("ned", "wander"):
        res = recorded.run_logs(write_run(demo_logs, f"{fr}_s.toml", frame=None if fr == "ned" else fr),
                                smooth_dir=tmp_path / fr)
        lt = res.frames["smoothed"]  # outputs.LazyTable: built on demand
        df = lt.build(lt.rows)
        out[fr] = (df, res.summary["smoothed"])
    (a, sa), (b, sb) = out["ned"], out["wander"]
    cols = ["lat_deg", "lon_deg", "alt_m", "vn_mps", "ve_mps", "vd_mps", "roll_deg", "pitch_deg", "yaw_deg"]
    na, nb = a[cols].to_numpy(float), b[cols].to_numpy(float)
    qa, qb = (np.column_stack([np.radians(n[:, :2]), n[:, 2:6], _quat(n[:, 6:9])]) for n in (na, nb))
    assert len(qa) > 1000 and pos_diff(qa, qb).max() < 1e-3 and att_diff(qa, qb).max() < 1e-8
    assert sa["nees_mean"] == pytest.approx(sb["nees_mean"], rel=1e-4)
    assert not any(p.name.startswith("irsfusion") for p in tmp_path.rglob("*") if p.is_dir())  # spill removed


def _quat(rpy_deg):
    from irsfusion.attitude import euler_to_quat

    return np.array([euler_to_quat(*np.radians(r)) for r in rpy_deg])


# ---- over the pole -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def polar_logs(tmp_path_factory):
    """transpolar_short at 10 Hz cut to 41 min (the pole passed 1.9 km away at t = 1809 s; 89 deg
    passed at t = 1345 s), tactical IMU, written as recorded logs; run files starting from the true
    state in flight (no alignment) in each frame."""
    sc = load_route_scenario("transpolar_short")
    segs = sc.segments[:2] + (dataclasses.replace(sc.segments[2], duration_s=2280.0),)
    sim = simulate(dataclasses.replace(sc, segments=segs, imu=dataclasses.replace(sc.imu, rate_hz=10.0)))
    folder = tmp_path_factory.mktemp("polar_logs")
    recorded.write_sim_logs(sim, folder, kfgins=False)
    tr = sim.truth
    r, p, y = (float(x) for x in np.degrees(tr.rpy[0]))
    v = [float(x) for x in tr.vel_n[0]]
    init = (f'alignment = "none"\nlat_deg = {math.degrees(tr.lat[0])!r}\nlon_deg = {math.degrees(tr.lon[0])!r}\n'
            f"alt_m = {float(tr.alt[0])!r}\nvn_mps = {v[0]!r}\nve_mps = {v[1]!r}\nvd_mps = {v[2]!r}\n"
            f"roll_deg = {r!r}\npitch_deg = {p!r}\nyaw_deg = {y!r}")
    for fr in ("ned", "wander"):
        write_run(folder, f"{fr}.toml", frame=fr, spec="tactical", axes="", lever="", initial=init,
                  filt="[filter.reset]\nenabled = false")
    return folder


def test_ned_run_file_over_the_pole_refused_naming_latitude_and_key(polar_logs, tmp_path, capsys):
    with pytest.raises(ConfigError) as exc:
        recorded.run_logs(polar_logs / "ned.toml")
    msg = str(exc.value)
    assert "gps.csv: the path reaches latitude 89.98" in msg and "+-89 deg" in msg and "t = 1346.00 s" in msg
    assert '[nav] frame = "wander"' in msg and "ned.toml" in msg
    out = tmp_path / "out"
    assert main(["run", str(polar_logs / "ned.toml"), "--out", str(out), "--quiet"]) == 2
    assert "latitude 89.98" in capsys.readouterr().err
    assert not out.exists() or not any(out.iterdir())


def test_wander_run_file_through_the_crossing(polar_logs):
    """The wander filter on the recorded transpolar log: aided horizontal RMS 1.92 m (GPS sd 2.5 m
    + Gauss-Markov), mean NEES 5.7 (9 states, one run); the wander and grid headings step at most
    0.0103 deg per 0.1-s row within 100 s of the crossing while the true heading steps 0.73 deg
    (it turns by 2 atan(x / d) past a pole at distance d = 1.9 km, README "Polar navigation")."""
    res = recorded.run_logs(polar_logs / "wander.toml")
    s = res.summary["aided"]
    assert s["horizontal_error_m"]["rms"] < 4.0 and s["horizontal_error_m"]["max"] < 10.0
    assert 3.0 < s["nees_mean"] < 15.0
    # the free-inertial errors (64 km at the end, the tactical IMU unaided for 40 min) formed in ECEF:
    # the true heading of a solution kilometres off near the pole is measured in the true NED frame
    # (0.63 deg max; 132 deg from latitude / longitude differences), and the error against truth and
    # against the GPS fixes agree (recorded.truth.ecef_errors, antenna_vs_fix)
    f = res.summary["free"]
    assert f["horizontal_error_m"]["max"] > 3e4 and f["attitude_error_deg"]["max"] < 2.0
    assert f["vs_gps"]["horizontal_m"]["rms"] == pytest.approx(f["horizontal_error_m"]["rms"], rel=0.01)
    df = res.frames["aided"]
    assert df["lat_deg"].max() > 89.98 and np.isfinite(df.drop(columns=df.columns[df.isna().all()]).to_numpy(float)).all()
    near = np.abs(df["t_s"].to_numpy() - 1809.0) < 100.0
    step = (lambda c: np.abs((np.diff(df[c].to_numpy()[near]) + 180.0) % 360.0 - 180.0).max())
    assert step("yaw_deg") > 0.5
    assert step("wander_heading_deg") < 0.02 and step("grid_heading_deg") < 0.02


def test_ecef_errors_near_the_pole_and_off_it():
    """recorded.truth.ecef_errors: off the poles equal to the latitude / longitude differences to
    second order in the error (100 m: < 1 mm); 1.1 km from the pole with the solution 2 km away on the
    far side, the true offset (ECEF, resolved in the true NED frame), where the linearized
    differences are off by kilometres."""
    from irsfusion.attitude import euler_to_quat
    from irsfusion.evaluation import errors_vs_states
    from irsfusion.recorded.truth import ecef_errors

    def state(lat, lon, alt, yaw):
        return np.array([lat, lon, alt, 200.0, 10.0, -1.0, *euler_to_quat(0.01, 0.02, yaw)])

    lat, lon, h = np.radians(45.0), np.radians(7.0), 3000.0
    m, n = earth.radii(lat)
    ref = state(lat, lon, h, 0.5)[None]
    nav = state(lat + 100.0 / (m + h), lon + 50.0 / ((n + h) * np.cos(lat)), h - 20.0, 0.5 + 1e-4)[None]
    a, b = ecef_errors(nav, ref), errors_vs_states(nav, ref)
    np.testing.assert_allclose(a["pos"], b["pos"], atol=1e-3)
    np.testing.assert_allclose(a["pos"][0], [100.0, 50.0, 20.0], atol=2e-3)
    # attitude: the solution's in the true NED frame against each in its own NED frame; they differ
    # by the frames' rotation Theta dr (errors.py: 1.6e-5 rad tilt, 7.8e-6 rad about down here)
    np.testing.assert_allclose(a["euler"], b["euler"], atol=2.5e-5)
    assert np.abs(a["euler"] - b["euler"]).max() > 5e-6
    np.testing.assert_allclose(a["vel"], b["vel"], atol=4e-3)  # [v x] Theta dr: 200 m/s x 1.6e-5 rad
    # near the North Pole: the truth 1.1 km from it at longitude 0, the solution 0.9 km past it
    # (longitude 180 deg): 2 km north of the truth along its meridian, same attitude in space
    lat_t = np.radians(90.0) - 1100.0 / 6.4e6
    lat_c = np.radians(90.0) - 900.0 / 6.4e6
    r_t = np.array(earth.lla_to_ecef(lat_t, 0.0, h))
    r_c = np.array(earth.lla_to_ecef(lat_c, np.pi, h))
    ref = state(lat_t, 0.0, h, 0.0)[None]
    # the same body attitude over the pole: north at the solution points back at the truth (yaw + 180 deg)
    nav = state(lat_c, np.pi, h, np.pi)[None]
    nav[0, 3:6] = [-200.0, -10.0, -1.0]  # the same velocity vector, resolved in the solution's NED
    e = ecef_errors(nav, ref)
    c_t = earth.mat_ne(lat_t, 0.0)
    np.testing.assert_allclose(e["pos"][0], c_t @ (r_c - r_t), atol=1e-6)
    assert e["pos"][0, 0] == pytest.approx(2000.0, rel=1e-3) and abs(e["pos"][0, 1]) < 1e-3
    # the same NED components 2 km apart: the frames tilt by 2000 / R = 3.1e-4 rad, 0.063 m/s of 200 m/s
    np.testing.assert_allclose(e["vel"][0], 0.0, atol=0.08)
    assert np.abs(e["phi"][0]).max() < 1e-3  # attitudes agree but for the 3e-4 rad of the frames' tilt
    assert np.abs(errors_vs_states(nav, ref)["euler"]).max() > 3.0  # the NED yaw difference: 180 deg
