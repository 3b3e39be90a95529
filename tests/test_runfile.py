"""Recorded logs through free-inertial and aided (irsfusion.recorded): KF-GINS round trip against the
direct simulation, the demo log with a remapped IMU and coarse alignment, GPS-outage windows and
their statistics, bad input writing nothing, chunked streaming equal to the single-chunk run."""

import json
import math
import tracemalloc

import numpy as np
import pandas as pd
import pytest

from irsfusion import attitude, earth, navigator, pipeline, recorded, strapdown
from irsfusion.columns import GPS_COLUMNS, GPS_SD_COLUMNS, IMU_INC_COLUMNS
from irsfusion.config import ConfigError
from irsfusion.logs import LogError
from irsfusion.scenario import load_scenario
from irsfusion.sensors.imu import load_imu_spec
from irsfusion.simulate import simulate

AXES = ("y", "x", "-z")  # the demo IMU is mounted x-right, y-forward, z-up

CSV_RUN = """
[logs]
imu = "imu.csv"
gps = "gps.csv"
baro = "baro.csv"
{truth}
[imu]
spec = "{spec}"
{axes}
[gps]
spec = "gps_sps"
lever_arm_m = [2.0, 0.0, -1.5]
[baro]
spec = "baro_adc"
[initial]
{initial}
[filter]
error_model = "psi"
cov_interval_s = 1.0
"""


def write_run(folder, name="run.toml", truth=True, spec="navigation", axes=AXES, initial='alignment = "auto"'):
    text = CSV_RUN.format(truth='truth = "truth.csv"' if truth else "", spec=spec,
                          axes=f"axes = {json.dumps(list(axes))}" if axes else "", initial=initial)
    p = folder / name
    p.write_text(text)
    return p


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    """The demo flight (180 s alignment hold, navigation-grade IMU) written as recorded logs."""
    sc = load_scenario("log_demo")
    sim = simulate(sc)
    folder = tmp_path_factory.mktemp("demo")
    recorded.write_sim_logs(sim, folder, axes=AXES)
    return sim, folder


@pytest.fixture(scope="module")
def demo_run(demo):
    """GIVEN the CSV logs with the remapped IMU WHEN run with alignment = auto."""
    sim, folder = demo
    return recorded.run_logs(write_run(folder)), sim


# ---- KF-GINS round trip --------------------------------------------------------------------


def test_kfgins_round_trip_equals_direct_simulation(demo):
    """GIVEN the simulation exported in the KF-GINS format and the true initial state in the run
    file WHEN imported and run THEN free-inertial equals the direct run to round-off and aided
    equals run_aided on the simulated arrays from the same initial state."""
    sim, folder = demo
    tr = sim.truth
    lat, lon = math.degrees(tr.lat[0]), math.degrees(tr.lon[0])
    r, p, y = np.degrees(tr.rpy[0])
    initial = (f"lat_deg = {lat!r}\nlon_deg = {lon!r}\nalt_m = {float(tr.alt[0])!r}\nvn_mps = 0.0\nve_mps = 0.0\n"
               f"vd_mps = 0.0\nroll_deg = {float(r)!r}\npitch_deg = {float(p)!r}\nyaw_deg = {float(y)!r}")
    (folder / "kf.toml").write_text(f"""
[logs]
format = "kfgins"
imu = "kfgins/imu.txt"
gnss = "kfgins/gnss.txt"
truth = "kfgins/truth.nav"
[imu]
spec = "navigation"
[gps]
lever_arm_m = [2.0, 0.0, -1.5]
[initial]
{initial}
[filter]
cov_interval_s = 1.0
""")
    res = recorded.run_logs(folder / "kf.toml")
    assert res.summary["alignment"] is None and res.summary["initial"]["sources"]["attitude"] == "run file"
    direct = pipeline.run_free_inertial(sim)
    assert res.free_nav.shape == direct.nav.shape
    np.testing.assert_allclose(res.free_nav[:, :2], direct.nav[:, :2], rtol=0, atol=1e-13)  # rad: < 1 micrometre
    np.testing.assert_allclose(res.free_nav[:, 2:6], direct.nav[:, 2:6], rtol=0, atol=1e-6)
    np.testing.assert_allclose(res.free_nav[:, 6:], direct.nav[:, 6:], rtol=0, atol=1e-12)
    assert res.summary["free"]["horizontal_error_m"]["final"] == pytest.approx(direct.summary["horizontal_error_m"]["final"],
                                                                              abs=1e-5)
    # aided: the KF-GINS files carry no GPS velocity and no baro
    nav, sd, est, innov, _ = navigator.run_aided(tr.t, sim.imu.dtheta, sim.imu.dv, sim.dt, res.nav0, res.setup,
                                                 sim.gps[list(GPS_COLUMNS)], None, (2.0, 0.0, -1.5), True)
    np.testing.assert_allclose(res.aided_nav[:, :2], nav[:, :2], rtol=0, atol=1e-13)
    np.testing.assert_allclose(res.aided_nav[:, 2:], nav[:, 2:], rtol=0, atol=1e-6)
    np.testing.assert_allclose(res.aided_sd, sd, rtol=1e-9, atol=0)
    assert len(res.innovations) == len(innov) == len(sim.gps)
    np.testing.assert_allclose(res.innovations[["y0", "y1", "y2"]].to_numpy(), innov[["y0", "y1", "y2"]].to_numpy(),
                               rtol=0, atol=1e-6)


# ---- the demo log: remapped axes, alignment, aided accuracy -----------------------------------


def test_demo_log_alignment_within_its_sigma(demo_run):
    res, sim = demo_run
    al = res.summary["alignment"]
    assert al["heading_source"] == "gyrocompass" and al["gyrocompass_refused"] is None
    assert 170.0 < al["duration_s"] <= 180.0  # the hold, less the onset of the takeoff roll
    err = np.array(al["error_vs_truth_deg"])
    sig = np.array([al["sigma_roll_deg"], al["sigma_pitch_deg"], al["sigma_yaw_deg"]])
    assert np.all(np.abs(err) < 3.0 * sig), (err, sig)
    assert sig[2] < 0.1  # navigation-grade gyrocompassing: ~0.05 deg
    # the filter starts from the alignment's sigmas and the first GPS fix (antenna -> IMU)
    ini = res.summary["initial"]
    assert ini["filter_init_sd"]["init_att_sd_deg"] == pytest.approx(list(sig))
    tr = sim.truth
    dn, de, dd = earth.local_ned_offset(res.nav0[0], res.nav0[1], res.nav0[2], tr.lat[0], tr.lon[0], tr.alt[0])
    assert math.hypot(dn, de) < 4.0 * 2.9 and abs(dd) < 4.0 * 5.1


def test_demo_log_aided_accuracy_of_the_gps_sigma(demo_run):
    res, _ = demo_run
    a = res.summary["aided"]
    s_ne = 2.9  # gps_sps horizontal sigma per axis (white + Gauss-Markov)
    assert a["horizontal_error_m"]["rms"] < 1.5 * s_ne
    assert a["vertical_error_m"]["rms"] < 1.5 * 5.1
    assert a["gps_rejected"] == 0 and a["gps_accepted"] == 600
    assert res.summary["free"]["horizontal_error_m"]["final"] > 3.0 * a["horizontal_error_m"]["final"]
    assert set(res.frames) == {"free", "aided", "innovations", "filter_health", "truth"}  # truth: for the report
    assert {"gyro_bias_x_dph", "sd_accel_bias_z_ug", "sd_yaw_deg", "err_north_m"} <= set(res.frames["aided"].columns)
    assert res.summary["kind"] == "run" and res.summary["input"]["imu"]["rows"] == 60000


def test_demo_log_without_axes_mapping_is_upside_down(demo):
    sim, folder = demo
    res = recorded.run_logs(write_run(folder, "noaxes.toml", axes=None), aided=False)
    assert abs(res.summary["alignment"]["roll_deg"]) > 170.0  # sensor z up read as body z: roll 180 deg


def test_kfgins_demo_with_alignment(demo):
    sim, folder = demo
    (folder / "kfa.toml").write_text('[logs]\nformat = "kfgins"\nimu = "kfgins/imu.txt"\ngnss = "kfgins/gnss.txt"\n'
                                     'truth = "kfgins/truth.nav"\n[imu]\nspec = "navigation"\n[gps]\n'
                                     'lever_arm_m = [2.0, 0.0, -1.5]\n[filter]\ncov_interval_s = 1.0\n')
    s = recorded.run_logs(folder / "kfa.toml").summary
    assert s["alignment"]["heading_source"] == "gyrocompass"
    assert s["aided"]["horizontal_error_m"]["rms"] < 1.5 * 2.9
    assert s["input"]["gps"]["velocity"] is False and s["input"]["baro"] is None


def test_report_of_a_run_without_baro(demo, tmp_path):
    """GIVEN the KF-GINS demo (IMU + GNSS + reference, no baro log) WHEN run and reported THEN the
    report builds (it used to fail on the missing baro spec), says GPS aiding, has no baro-bias
    panel and names the run a recorded log instead of printing a seed."""
    pypdf = pytest.importorskip("pypdf")
    from irsfusion.report import build_report

    sim, folder = demo
    (folder / "kfn.toml").write_text('[logs]\nformat = "kfgins"\nimu = "kfgins/imu.txt"\ngnss = "kfgins/gnss.txt"\n'
                                     'truth = "kfgins/truth.nav"\n[imu]\nspec = "navigation"\n[gps]\n'
                                     'lever_arm_m = [2.0, 0.0, -1.5]\n[filter]\ncov_interval_s = 1.0\n')
    out = tmp_path / "out"
    recorded.run_and_write(folder / "kfn.toml", out)
    pdf, *_ = build_report(out, tmp_path / "kf.pdf")
    texts = [" ".join(p.extract_text().split()) for p in pypdf.PdfReader(pdf).pages]
    assert "GPS aiding keeps the horizontal error" in texts[0] and "no baro." in texts[0]
    assert "no baro in this run" in texts[0] and "seed none (recorded log)" in texts[0]
    assert all("recorded log · " in t for t in texts) and not any("seed None" in t for t in texts)
    sensors = next(t for t in texts if "Sensor error estimation" in t)
    assert "gyro bias x" in sensors and "baro bias" not in sensors


def test_tactical_gyrocompass_refused_heading_from_gps_course_or_given(demo, tmp_path):
    """GIVEN a tactical IMU (1 deg/h: gyrocompass heading sigma ~5.6 deg > 5 deg) THEN the
    heading comes from the GPS course of the takeoff roll, or from heading_deg when given."""
    sim, _ = demo
    sim_t = simulate(sim.scenario, imu_spec=load_imu_spec("tactical"), truth=sim.truth)
    recorded.write_sim_logs(sim_t, tmp_path, axes=AXES, kfgins=False)
    yaw_true = math.degrees(sim.truth.rpy[0, 2])
    s = recorded.run_logs(write_run(tmp_path, spec="tactical"), aided=False).summary
    al = s["alignment"]
    assert al["heading_source"] == "gps_course" and "refused" in al["gyrocompass_refused"]
    assert 0.1 < al["sigma_yaw_deg"] < 2.0
    assert abs(al["error_vs_truth_deg"][2]) < 3.0 * al["sigma_yaw_deg"]
    assert "GPS course" in s["initial"]["sources"]["heading"]
    s = recorded.run_logs(write_run(tmp_path, "h.toml", spec="tactical",
                                   initial=f"heading_deg = {yaw_true + 0.5}\nheading_sd_deg = 1.0"), aided=False).summary
    assert s["alignment"]["heading_source"] == "given"
    assert s["alignment"]["yaw_deg"] == pytest.approx(yaw_true + 0.5)


# ---- GPS outages -----------------------------------------------------------------------------


def test_parse_gps_outages_explicit_and_periodic():
    items = recorded.parse_gps_outages("300:60, 60@180+400,10.5@100")
    assert items == (("once", 300.0, 60.0), ("every", 60.0, 180.0, 400.0), ("every", 10.5, 100.0, 100.0))
    assert recorded.outage_windows(items[:2], 1000.0, 1600.0) == [(1300.0, 60.0), (1400.0, 60.0)]
    assert recorded.outage_windows(recorded.parse_gps_outages("60@180"), 0.0, 600.0) == [(180.0, 60.0), (360.0, 60.0),
                                                                                        (540.0, 60.0)]
    assert recorded.parse_gps_outages([(10, 5)]) == (("once", 10.0, 5.0),)
    for bad, msg in [("60@30", "DURATION < PERIOD"), ("abc", "START:DURATION"), ("10:0", "duration"), ("1:2,", "empty")]:
        with pytest.raises(ValueError, match=msg):
            recorded.parse_gps_outages(bad)
    with pytest.raises(ValueError, match="overlap"):
        recorded.outage_windows(recorded.parse_gps_outages("300:60,320:10"), 0.0, 600.0)


@pytest.mark.parametrize("truth", [True, False])
def test_outages_remove_fixes_and_report_drift(demo, truth):
    sim, folder = demo
    res = recorded.run_logs(write_run(folder, f"o{truth}.toml", truth=truth), gps_outages="60@180+240")
    s = res.summary
    assert s["outages_after_nav_start_s"] == [[240.0, 60.0], [420.0, 60.0]]
    assert s["outages"] == [[s["initial"]["t_s"] + a, d] for a, d in s["outages_after_nav_start_s"]]  # absolute
    t_gps = res.innovations.t_s[res.innovations.sensor == "gps_pos"].to_numpy()
    for start, dur in s["outages_after_nav_start_s"]:
        t0 = s["initial"]["t_s"] + start
        assert not np.any((t_gps >= t0) & (t_gps < t0 + dur))
    assert [o["fixes_removed"] for o in s["outage_stats"]] == [60, 60]
    assert s["input"]["gps"]["rows_used"] == 600 - 120
    summ = s["outage_summary"]
    assert summ["n"] == 2 and summ["basis"] == ("truth" if truth else "gps_innovation")
    for o in s["outage_stats"]:
        assert o["innov_hor_m"] > 0 and o["first_fix_after_t_s"] >= o["start_s"] + o["duration_s"]
        if truth:
            assert 0 < o["hor_err_end_m"] < 50.0 and "hor_drift_m" in o and "reconverge_s" in o
    key = "hor_err_end_m" if truth else "innov_hor_m"
    x = np.array([o[key] for o in s["outage_stats"]])
    assert summ[key]["max"] == pytest.approx(x.max()) and summ[key]["rms"] == pytest.approx(np.sqrt(np.mean(x * x)))


# ---- bad input writes nothing ------------------------------------------------------------------


def _edit_lines(path, fn):
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(fn(lines)))


def _swap(lines, i):
    lines[i], lines[i + 1] = lines[i + 1], lines[i]
    return lines


def _nan_time(lines, i):
    lines[i] = "nan" + lines[i][lines[i].index(","):]
    return lines


def _in_g(path):
    df = pd.read_csv(path)
    for c in IMU_INC_COLUMNS[4:]:
        df[c] = df[c] / 9.80665
    df.to_csv(path, index=False)


def _shift_time(path, dt):
    df = pd.read_csv(path)
    df["t_s"] += dt
    df.to_csv(path, index=False)


def _drop_sd(path):
    pd.read_csv(path).drop(columns=list(GPS_SD_COLUMNS)).to_csv(path, index=False)


def _set_sd(path, row, column, value):
    df = pd.read_csv(path)
    df.loc[row, column] = value
    df.to_csv(path, index=False)


BAD = {
    "missing column": ("imu.csv", lambda p: _edit_lines(p, lambda ln: [ln[0].replace("dv_z_mps", "dvz")] + ln[1:]),
                       LogError, "missing column 'dv_z_mps'"),
    "non-numeric": ("gps.csv", lambda p: _edit_lines(p, lambda ln: ln[:5] + [ln[5].replace(",", ",abc", 1)] + ln[6:]),
                    LogError, "line 6.*not a number"),
    "empty": ("baro.csv", lambda p: p.write_text(""), LogError, "empty file"),
    "header only": ("gps.csv", lambda p: _edit_lines(p, lambda ln: ln[:1]), LogError, "header only"),
    "non-monotonic": ("imu.csv", lambda p: _edit_lines(p, lambda ln: _swap(ln, 20000)), LogError, "earlier than"),
    "NaN time": ("imu.csv", lambda p: _edit_lines(p, lambda ln: _nan_time(ln, 500)), LogError, "finite time"),
    "units": ("imu.csv", _in_g, LogError, "likely in g"),
    "no overlap": ("gps.csv", lambda p: _shift_time(p, 1.0e5), LogError, "no time overlap"),
    "unknown key": ("run.toml", lambda p: p.write_text(p.read_text().replace("[imu]", "[imu]\nrate = 1")),
                    ConfigError, r"imu\.rate: unknown key"),
    "reflection": ("run.toml", lambda p: p.write_text(p.read_text().replace('"-z"', '"z"')), ConfigError, "reflection"),
    "missing file": ("run.toml", lambda p: p.write_text(p.read_text().replace("baro.csv", "nope.csv")),
                     ConfigError, r"logs\.baro: file not found"),
    "gps sd value": ("run.toml", lambda p: p.write_text(p.read_text().replace("[gps]", '[gps]\nsd = "receiver"')),
                     ConfigError, r"run\.toml: gps: sd: expected one of 'auto', 'log', 'spec'"),
    "gps sd log without columns": ("run.toml", lambda p: (_drop_sd(p.parent / "gps.csv"), p.write_text(
        p.read_text().replace("[gps]", '[gps]\nsd = "log"'))), LogError, r"gps\.csv: \[gps\] sd = \"log\".*needs the columns"),
    "gps sd below its Gauss-Markov part": ("gps.csv", lambda p: _set_sd(p, 40, "sd_east_m", 1.2), LogError,
                                           r"gps\.csv: fix at t_s = 41\.0, column 'sd_east_m': 1\.2 m is not above"),
    "bad alignment": ("run.toml", lambda p: p.write_text(p.read_text().replace('"auto"', '"maybe"')),
                      ConfigError, r"initial\.alignment"),
}


@pytest.fixture(scope="module")
def small_logs(demo, tmp_path_factory):
    """The first 300 s of the demo logs (bad-input cases fail while loading)."""
    sim, folder = demo
    out = tmp_path_factory.mktemp("small")
    for name in ("imu", "gps", "baro", "truth"):
        df = pd.read_csv(folder / f"{name}.csv", dtype=float)
        df[df.t_s <= 300.0].to_csv(out / f"{name}.csv", index=False)
    return out


@pytest.mark.parametrize("case", list(BAD))
def test_bad_input_raises_and_writes_nothing(small_logs, tmp_path, case):
    import shutil

    fname, corrupt, exc, msg = BAD[case]
    for f in small_logs.iterdir():
        shutil.copy(f, tmp_path / f.name)
    rf = write_run(tmp_path)
    corrupt(tmp_path / fname)
    out = tmp_path / "out"
    with pytest.raises(exc, match=msg):
        recorded.run_and_write(rf, out)
    assert not out.exists()
    out.mkdir()
    with pytest.raises(exc, match=msg):
        recorded.run_and_write(rf, out)
    assert list(out.iterdir()) == []


def test_good_small_run_writes_every_table(small_logs, tmp_path):
    recorded.run_and_write(write_run(small_logs, "ok.toml"), tmp_path / "out")
    names = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert names == ["aided.csv", "filter_health.csv", "free.csv", "innovations.csv", "summary.json", "truth.csv"]
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert s["kind"] == "run" and set(s) >= {"free", "aided", "alignment", "outage_stats", "input"}


def test_gps_sd_source(small_logs, tmp_path):
    """The demo gps.csv carries sd columns: "auto" and "log" use them, "spec" ignores them, and
    the summary and the report cover say which. Here the columns hold the spec's total sigma, so
    the three runs agree to round-off; with the columns doubled only the runs that read them change."""
    import shutil

    for f in small_logs.iterdir():
        shutil.copy(f, tmp_path / f.name)
    base = write_run(tmp_path).read_text()
    res = {}
    for mode in ("auto", "log", "spec"):
        p = tmp_path / f"{mode}.toml"
        p.write_text(base.replace("[gps]", f'[gps]\nsd = "{mode}"'))
        res[mode] = recorded.run_logs(p)
        gi = res[mode].summary["input"]["gps"]
        assert gi["sd_columns"] is True and gi["sd_source"] == ("spec" if mode == "spec" else "log")
    np.testing.assert_array_equal(res["auto"].aided_nav, res["log"].aided_nav)
    np.testing.assert_allclose(res["log"].aided_sd, res["spec"].aided_sd, rtol=1e-9, atol=0)
    g = pd.read_csv(tmp_path / "gps.csv")
    g[list(GPS_SD_COLUMNS)] *= 2.0
    g.to_csv(tmp_path / "gps.csv", index=False)
    wide = {m: recorded.run_logs(tmp_path / f"{m}.toml") for m in ("log", "spec")}
    np.testing.assert_array_equal(wide["spec"].aided_nav, res["spec"].aided_nav)
    inn = {m: r.innovations[r.innovations.sensor == "gps_pos"] for m, r in (("log", wide["log"]), ("spec", res["spec"]))}
    assert (inn["log"].sd_y0.to_numpy() > inn["spec"].sd_y0.to_numpy()).all()  # wider R, wider innovation sigma


# ---- chunked streaming ---------------------------------------------------------------------------


def test_run_free_chunk_in_pieces_equals_run_free(demo):
    sim, _ = demo
    th, dv, dt = (np.ascontiguousarray(a) for a in (sim.imu.dtheta, sim.imu.dv, sim.dt))
    whole = strapdown.run_free(sim.nav0(), th, dv, dt)
    prev = np.concatenate([th[0], dv[0]])
    state, parts = sim.nav0(), []
    for a, b in [(0, 1), (1, 20000), (20000, 20001), (20001, len(dt))]:
        nav = strapdown.run_free_chunk(state, prev, th[a:b], dv[a:b], dt[a:b])
        parts.append(nav[1:])
        state = nav[-1]
    assert np.array_equal(np.vstack([whole[:1]] + parts), whole)


def test_streamed_free_inertial_equals_single_chunk(demo):
    sim, folder = demo
    rf = write_run(folder, "stream.toml", initial='alignment = "auto"\nalignment_search_s = 200.0')
    whole = recorded.run_logs(rf, aided=False, output_rate_hz=0.0)
    stream = recorded.run_logs(rf, aided=False, output_rate_hz=0.0, chunksize=3001)
    pd.testing.assert_frame_equal(whole.frames["free"], stream.frames["free"], check_exact=True)
    assert len(whole.frames["free"]) == 60001
    a, b = whole.summary, stream.summary
    for s in (a, b):
        s["input"]["imu"].pop("streamed_chunksize")
    assert json.dumps(a) == json.dumps(b)
    with pytest.raises(ConfigError, match="aided run"):
        recorded.run_logs(rf, aided=False, gps_outages="10:10")


@pytest.mark.parametrize("chunk", [3001, 997])
def test_streamed_aided_equals_single_chunk(demo, chunk):
    """GIVEN the demo logs (GPS with velocity, baro, truth) and GPS outages, one of them periodic
    (whether its last repetition is in the run depends on the run's end) WHEN the aided run is
    streamed in chunks THEN every table (free, aided at the output rate, innovations, filter
    health) and the summary equal the whole-file run exactly: the filter state is carried across
    chunks (navigator.run_aided_chunk) and each statistic is computed from the same samples."""
    sim, folder = demo
    rf = write_run(folder, "stream_aided.toml", initial='alignment = "auto"\nalignment_search_s = 200.0')
    kw = dict(gps_outages="330:30,20@100+190", output_rate_hz=10.0)  # 590+20 s: past the end
    whole = recorded.run_logs(rf, **kw)
    stream = recorded.run_logs(rf, chunksize=chunk, **kw)
    assert set(whole.frames) == set(stream.frames) == {"free", "aided", "innovations", "filter_health", "truth"}
    for name in whole.frames:
        pd.testing.assert_frame_equal(whole.frames[name], stream.frames[name], check_exact=True, obj=name)
    assert len(whole.frames["aided"]) == 6001 and len(whole.frames["innovations"]) > 1000
    a, b = whole.summary, stream.summary
    assert len(a["outages"]) == 5 and a["outage_summary"]["n"] == 5
    assert stream.aided_nav is None and whole.aided_nav.shape == (60001, 10)
    for s in (a, b):
        s["input"]["imu"].pop("streamed_chunksize")
    assert json.dumps(a) == json.dumps(b)


def _stationary_logs(folder, n, rate=100.0, seed=3):
    """A long stationary IMU log (increments, FRD), GPS at 1 Hz and a run file that gives the
    attitude (no alignment): the free-inertial streaming case."""
    rng = np.random.default_rng(seed)
    lat, lon, alt = math.radians(36.7), math.radians(3.2), 30.0
    mat_bn = attitude.euler_to_mat(0.01, -0.02, 1.0).T
    f_b = mat_bn @ np.array([0.0, 0.0, -earth.gravity(lat, alt)])
    w_b = mat_bn @ np.array(earth.omega_ie_n(lat))
    dt = 1.0 / rate
    t = dt * np.arange(1, n + 1)
    th = w_b * dt + rng.normal(0.0, 1e-7, (n, 3))
    dv = f_b * dt + rng.normal(0.0, 1e-5, (n, 3))
    pd.DataFrame(np.column_stack([t, th, dv]), columns=list(IMU_INC_COLUMNS)).to_csv(folder / "imu.csv", index=False)
    tg = np.arange(1.0, t[-1] + 0.5, 1.0)
    pd.DataFrame({"t_s": tg, "lat_deg": math.degrees(lat), "lon_deg": math.degrees(lon), "alt_m": alt}).to_csv(
        folder / "gps.csv", index=False)
    (folder / "run.toml").write_text(f"""
[logs]
imu = "imu.csv"
gps = "gps.csv"
[imu]
spec = "navigation"
[initial]
lat_deg = {math.degrees(lat)!r}
lon_deg = {math.degrees(lon)!r}
alt_m = {alt!r}
vn_mps = 0.0
ve_mps = 0.0
vd_mps = 0.0
roll_deg = {math.degrees(0.01)!r}
pitch_deg = {math.degrees(-0.02)!r}
yaw_deg = {math.degrees(1.0)!r}
""")
    return folder / "run.toml"


def test_streaming_memory_is_bounded_by_the_chunk(tmp_path):
    """GIVEN a 300 000-row IMU log WHEN streamed in 5000-row chunks THEN the peak of the traced
    (numpy/pandas) allocations is a small fraction of the whole-file run's, with equal results."""
    rf = _stationary_logs(tmp_path, 300_000)
    peaks, res = [], []
    for chunk in (None, 5000):
        tracemalloc.start()
        res.append(recorded.run_logs(rf, aided=False, output_rate_hz=0.01, chunksize=chunk))
        peaks.append(tracemalloc.get_traced_memory()[1])
        tracemalloc.stop()
    pd.testing.assert_frame_equal(res[0].frames["free"], res[1].frames["free"], check_exact=True)
    assert res[1].summary["input"]["imu"]["rows"] == 300_000
    data_bytes = 300_000 * 7 * 8
    assert peaks[0] > data_bytes  # the whole file is held (and parsed) at once
    assert peaks[1] < 0.25 * peaks[0] and peaks[1] < data_bytes / 2, peaks


def test_time_offsets_put_logs_on_one_time_base(small_logs, tmp_path):
    """GIVEN GPS and baro logs 1000 s late and [gps]/[baro] time_offset_s = -1000 THEN the run
    equals the run on the original logs."""
    import shutil

    for f in small_logs.iterdir():
        shutil.copy(f, tmp_path / f.name)
    for name in ("gps.csv", "baro.csv"):
        _shift_time(tmp_path / name, 1000.0)
    rf = write_run(tmp_path)
    rf.write_text(rf.read_text().replace('spec = "gps_sps"', 'spec = "gps_sps"\ntime_offset_s = -1000.0')
                  .replace('spec = "baro_adc"', 'spec = "baro_adc"\ntime_offset_s = -1000.0'))
    with pytest.raises(LogError, match="no time overlap"):
        recorded.run_logs(write_run(tmp_path, "plain.toml"))
    a = recorded.run_logs(rf).summary["aided"]
    b = recorded.run_logs(write_run(small_logs, "ref.toml")).summary["aided"]
    assert a["gps_accepted"] == b["gps_accepted"] and a["baro_accepted"] == b["baro_accepted"]
    assert a["horizontal_error_m"]["rms"] == pytest.approx(b["horizontal_error_m"]["rms"], rel=1e-6)


def test_cli_run_command(small_logs, tmp_path, capsys):
    """irsfusion run RUNFILE --out DIR --error-model phi --gps-outages 100:30, through the CLI."""
    from irsfusion.cli import main

    out = tmp_path / "out"
    assert main(["run", str(write_run(small_logs, "cli.toml")), "--out", str(out), "--error-model", "phi",
                 "--gps-outages", "100:30"]) in (0, None)
    text = capsys.readouterr().out
    assert "heading from gyrocompass" in text and "1 GPS outages (truth)" in text and "aided" in text
    s = json.loads((out / "summary.json").read_text())
    assert s["error_model"] == "phi" and s["aided"]["error_model"] == "phi" and s["outages_after_nav_start_s"] == [[100.0, 30.0]]
    # irsfusion report works on the result (no seed, no sensor-error truth in a log)
    pdf = tmp_path / "run.pdf"
    assert main(["report", str(out), "-o", str(pdf), "--quiet"]) == 0
    assert pdf.stat().st_size > 10_000 and (tmp_path / "run_summary.csv").is_file()
    pypdf = pytest.importorskip("pypdf")
    cover = " ".join(pypdf.PdfReader(pdf).pages[0].extract_text().split())
    assert "GPS fix noise each fix's own sd_north_m / sd_east_m / sd_down_m from the log" in cover
    # bad input through the CLI: exit 2, message naming the file, nothing written
    bad = tmp_path / "bad.toml"
    bad.write_text('[logs]\nimu = "nosuch.csv"\ngps = "nosuch_gps.csv"\n[imu]\nspec = "navigation"\n')
    out2 = tmp_path / "out2"
    assert main(["run", str(bad), "--out", str(out2)]) == 2
    assert "nosuch.csv" in capsys.readouterr().err
    assert not out2.exists()


def test_in_flight_start_position_and_velocity_from_gps(demo):
    """GIVEN the attitude at t_s = 300 s (in the climb) and no position or velocity THEN they come
    from the first GPS fix (velocity columns; in KF-GINS files, the difference of two fixes)."""
    sim, folder = demo
    r, p, y = np.degrees(sim.truth.rpy[30000])
    ini = f'alignment = "none"\nt_s = 300.0\nroll_deg = {r}\npitch_deg = {p}\nyaw_deg = {y}'
    s = recorded.run_logs(write_run(folder, "inflight.toml", initial=ini)).summary
    src = s["initial"]["sources"]
    assert s["initial"]["t_s"] == 300.0 and "GPS fix at t = 300 s" in src["position"] and "lever arm" in src["position"]
    assert src["velocity"].startswith("GPS velocity") and s["initial"]["filter_init_sd"]["init_vel_sd_mps"] == 0.1
    assert s["aided"]["horizontal_error_m"]["rms"] < 1.5 * 2.9 and s["aided"]["duration_s"] == pytest.approx(300.0)
    (folder / "inflight_kf.toml").write_text('[logs]\nformat = "kfgins"\nimu = "kfgins/imu.txt"\ngnss = "kfgins/gnss.txt"\n'
                                             'truth = "kfgins/truth.nav"\n[imu]\nspec = "navigation"\n[gps]\n'
                                             f'lever_arm_m = [2.0, 0.0, -1.5]\n[initial]\n{ini}\n')
    s = recorded.run_logs(folder / "inflight_kf.toml").summary
    assert s["initial"]["sources"]["velocity"].startswith("difference of the GPS fixes at t = 300 and 301 s")
    assert s["initial"]["filter_init_sd"]["init_vel_sd_mps"] == pytest.approx(math.sqrt(2.0) * 4.5)
    assert s["aided"]["horizontal_error_m"]["final"] < 2.0 * 2.9
