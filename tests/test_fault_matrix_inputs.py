"""Fault matrix, input rows (issues 16 and 18): every bad scenario, spec, run file, log or report
folder ends as one message naming the file and the key (or line and column), the value and the
limit, with exit status 2, before any computation, and with the input folder untouched. Each row
of CASES is one fault; ``ok`` rows are the few extreme-but-valid inputs that must run (exit 0).

The cases run ``irsfusion.cli.main`` in-process (the numba kernels compile once). The demo log
(scenarios/log_demo.toml: 180 s still, take-off, climb, 25 deg turn) supplies the recorded-log
cases, a 100-s version of scenarios/short.toml the scenario cases."""

from __future__ import annotations

import hashlib
import re
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from irsfusion import cli, recorded
from _repo import repo_root
from irsfusion.scenario import load_scenario
from irsfusion.simulate import simulate

SHORT = (repo_root() / "scenarios" / "short.toml").read_text()
TINY = SHORT.split("[[segment]]")[0] + """[[segment]]
kind = "hold"
duration_s = 60.0

[[segment]]
kind = "takeoff_roll"
duration_s = 40.0
accel_mps2 = 1.9
transition_s = 3.0
"""
TINY = TINY.replace("outages = [[330.0, 60.0]]", "outages = [[70.0, 10.0]]")
DEMO_RUN = (repo_root() / "examples" / "demo_run.toml").read_text()


def snapshot(folder: Path) -> dict:
    """Names, sizes and content digests of every file under ``folder``."""
    return {str(p.relative_to(folder)): (p.stat().st_size, hashlib.sha1(p.read_bytes()).hexdigest())
            for p in sorted(folder.rglob("*")) if p.is_file()}


def run_cli(argv, capsys):
    try:
        rc = cli.main([str(a) for a in argv])
    except SystemExit as exc:  # an argparse refusal of an option value (exit 2, the option named)
        rc = exc.code
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


@pytest.fixture(scope="module")
def demo_logs(tmp_path_factory):
    sc = load_scenario(repo_root() / "scenarios" / "log_demo.toml")
    folder = tmp_path_factory.mktemp("demo_logs")
    recorded.write_sim_logs(simulate(sc), folder, axes=("y", "x", "-z"), kfgins=False)
    return folder


@pytest.fixture(scope="module")
def compare_dir(tmp_path_factory):
    """A complete `irsfusion compare` output of the tiny scenario (for the report rows)."""
    folder = tmp_path_factory.mktemp("cmp")
    sc = folder / "tiny.toml"
    sc.write_text(TINY)
    assert cli.main(["compare", str(sc), "--out", str(folder / "out"), "--quiet"]) == 0
    return folder / "out"


# ---- scenario / spec rows: (id, scenario text edit, extra files, expected message pieces) -------

def _edit(old, new):
    def f(text):
        assert old in text, old
        return text.replace(old, new)
    return f


def _spec(model, old, new):
    text = (repo_root() / "models" / f"{model}.toml").read_text()
    assert old in text, old
    return text.replace(old, new)


SCENARIO_CASES = [
    ("lat_beyond_ned_limit", lambda t: t.replace("lat_deg = 36.702064", "lat_deg = 88.99").replace("yaw_deg = 56.007384", "yaw_deg = 0.0"), {},
     ["segment[", "latitude reaches", "at t = ", "|lat| <= 89 deg", '[nav] frame = "wander"']),
    ("initial_altitude_-1e7", _edit("alt_m = 26.055208", "alt_m = -1e7"), {},
     ["initial", "alt_m", "-10000000", "-1000..30000 m"]),
    ("pitch_95_deg", _edit("transition_s = 3.0\n", "transition_s = 3.0\npitch_offset_deg = 95.0\n"), {},
     ["segment[1] (takeoff_roll)", "pitch reaches", "at t = ", "|pitch| <= 89 deg"]),
    ("turn_rate_bypasses_bank_limit", _edit("transition_s = 3.0\n", "transition_s = 3.0\nturn_rate_dps = 60.0\n"), {},
     ["segment[1] (takeoff_roll)", "bank (roll) reaches", "at t = ", "+-80 deg"]),
    ("huge_initial_speed", _edit("speed_mps = 0.0", "speed_mps = 5000.0"), {},
     ["segment[0] (hold)", "speed reaches 5000 m/s", "at t = 0.0 s", "1000 m/s"]),
    ("baro_rate_above_low_imu_rate", _edit("rate_hz = 50.0", "rate_hz = 5.0"), {},
     ["baro.spec", "rate_hz = 10 Hz", "imu.rate_hz = 5 Hz"]),
    ("gps_rate_far_below_1_over_duration", _edit('spec = "gps_sps"', 'spec = "gps_slow.toml"'),
     {"gps_slow.toml": _spec("gps_sps", "rate_hz = 1.0", "rate_hz = 0.001")},
     ["gps.spec", "rate_hz = 0.001 Hz", "no sample in the 100 s flight"]),
    ("gps_sigma_zero", _edit('spec = "gps_sps"', 'spec = "gps_zero.toml"'),
     {"gps_zero.toml": _spec("gps_sps", "sigma_h_m = 2.5", "sigma_h_m = 0.0")},
     ["gps_zero.toml", "gps: sigma_h_m must be > 0", "got 0.0"]),
    ("baro_sigma_zero", _edit('spec = "baro_adc"', 'spec = "baro_zero.toml"'),
     {"baro_zero.toml": _spec("baro_adc", "sigma_m = 0.5", "sigma_m = 0.0")},
     ["baro_zero.toml", "baro: sigma_m must be > 0", "got 0.0"]),
    ("gps_sigma_negative", _edit('spec = "gps_sps"', 'spec = "gps_neg.toml"'),
     {"gps_neg.toml": _spec("gps_sps", "sigma_v_m = 4.5", "sigma_v_m = -4.5")},
     ["gps_neg.toml", "sigma_v_m", "-4.5", ">= 0"]),
    ("huge_arw", _edit('spec = "tactical"', 'spec = "imu_arw.toml"'),
     {"imu_arw.toml": _spec("tactical", "gyro_arw_deg_rt_h = 0.125", "gyro_arw_deg_rt_h = 1e200")},
     ["imu_arw.toml", "gyro_arw_deg_rt_h", "1e+200", "above 600"]),
    ("negative_initial_sigma", _edit("cov_interval_s = 1.0", "cov_interval_s = 1.0\ninit_pos_sd_m = -3.0"), {},
     ["filter", "init_pos_sd_m", ">= 0", "-3.0"]),
    ("negative_initial_att_sigma", _edit("cov_interval_s = 1.0", "cov_interval_s = 1.0\ninit_att_sd_deg = [0.1, -0.1, 0.2]"), {},
     ["filter", "init_att_sd_deg", ">= 0", "-0.1"]),
    ("outage_covers_whole_flight", _edit("outages = [[70.0, 10.0]]", "outages = [[0.0, 100.0]]"), {},
     ["gps.outages[0]", "0..100 s", "covers the whole 100 s flight"]),
    ("outage_starts_after_flight", _edit("outages = [[70.0, 10.0]]", "outages = [[150.0, 10.0]]"), {},
     ["gps.outages[0]", "starts at 150 s", "end of the 100 s flight"]),
]


@pytest.mark.parametrize("case", SCENARIO_CASES, ids=[c[0] for c in SCENARIO_CASES])
def test_scenario_fault_refused_at_load(case, tmp_path, capsys):
    name, edit, files, pieces = case
    for fname, text in files.items():
        (tmp_path / fname).write_text(text)
    sc = tmp_path / "sc.toml"
    sc.write_text(edit(TINY))
    before = snapshot(tmp_path)
    rc, out, err = run_cli(["free", sc, "--out", tmp_path / "out", "--quiet"], capsys)
    assert rc == 2, err
    msg = err.strip()
    assert msg.startswith("irsfusion: error: ") and msg.count("\n") == 0
    assert "np.float64" not in msg and "Traceback" not in msg
    assert str(tmp_path) in msg  # the file is named
    for p in pieces:
        assert p in msg, (p, msg)
    assert not (tmp_path / "out").exists()  # refused before any computation: nothing written
    assert snapshot(tmp_path) == before


def test_climb_above_isa_ceiling_names_segment_and_time(tmp_path, capsys):
    """A climb through 20 km with a baro: refused at load with the segment and the time (it used
    to be an isa_pressure ValueError from deep inside the simulation)."""
    text = SHORT.replace("accel_mps2 = 0.15\npitch_offset_deg = 3.0", "accel_mps2 = 0.15\npath_angle_deg = 45.0\npitch_offset_deg = 3.0")
    text = text.replace("duration_s = 170.0", "duration_s = 2000.0")
    sc = tmp_path / "climb.toml"
    sc.write_text(text)
    rc, _, err = run_cli(["compare", sc, "--out", tmp_path / "out", "--quiet"], capsys)
    assert rc == 2
    m = re.search(r"segment\[3\] \(climb\): altitude reaches ([0-9.]+) m at t = ([0-9.]+) s, above the baro's ISA model "
                  r"ceiling \(20 km", err)
    assert m, err
    # the coarse path crosses 20 km about 20 km / (V sin 45 deg) after the climb starts (110 s)
    assert 20000.0 <= float(m.group(1)) < 20100.0 and 110.0 < float(m.group(2)) < 2110.0
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("content,pieces", [
    (lambda: SHORT.encode("utf-16"), ["encoded as UTF-16", "must be UTF-8 text"]),
    (lambda: bytes(range(256)) * 4, ["line 1: a NUL byte", "must be UTF-8 text"]),
    (lambda: b'name = "x"\n' + "description = \"caf\u00e9\"\n".encode("latin-1"), ["line 2, column", "0xe9", "not UTF-8"]),
], ids=["utf16", "binary", "latin1"])
def test_non_utf8_scenario_file_is_one_message(content, pieces, tmp_path, capsys):
    sc = tmp_path / "bad.toml"
    sc.write_bytes(content())
    rc, _, err = run_cli(["free", sc, "--out", tmp_path / "out", "--quiet"], capsys)
    assert rc == 2 and str(sc) in err
    for p in pieces:
        assert p in err, err


def test_domain_edges_that_are_valid_still_run(tmp_path, capsys):
    """Not over-strict: 88 deg N heading east and a gentle turn-rate turn load without a word."""
    text = TINY.replace("lat_deg = 36.702064", "lat_deg = 88.0").replace("yaw_deg = 56.007384", "yaw_deg = 90.0")
    text = text.replace("transition_s = 3.0\n", "transition_s = 3.0\nturn_rate_dps = 5.0\n")
    sc = tmp_path / "edge.toml"
    sc.write_text(text)
    load_scenario(sc)  # no exception


# ---- recorded-log rows ---------------------------------------------------------------------------

def _logs_case(demo_logs, tmp_path, edit_files=None, edit_run=None):
    folder = tmp_path / "logs"
    folder.mkdir()
    for f in ("imu.csv", "gps.csv", "baro.csv", "truth.csv"):
        shutil.copy(demo_logs / f, folder / f)
    if edit_files:
        edit_files(folder)
    text = DEMO_RUN if edit_run is None else edit_run(DEMO_RUN)
    (folder / "run.toml").write_text(text)
    return folder


def _to_deg_rates(folder):
    imu = pd.read_csv(folder / "imu.csv")
    dt = 0.01
    out = pd.DataFrame({"t_s": imu.t_s})
    for a in "xyz":
        out[f"gyro_{a}_radps"] = np.degrees(imu[f"dtheta_{a}_rad"] / dt)
    for a in "xyz":
        out[f"accel_{a}_mps2"] = imu[f"dv_{a}_mps"] / dt
    out.to_csv(folder / "imu.csv", index=False)


def _attitude_given(text, truth_row=(0.0, 1.888692, 56.007384)):
    r, p, y = truth_row
    return text.replace('alignment = "auto"          # "auto"', f'roll_deg = {r}\npitch_deg = {p}\nyaw_deg = {y}\n'
                        'alignment = "none"  # "auto"')


def _feet(folder):
    for f in ("gps.csv", "baro.csv"):
        d = pd.read_csv(folder / f)
        d["alt_m"] = d["alt_m"] / 0.3048
        d.to_csv(folder / f, index=False)


def _swap(folder):
    d = pd.read_csv(folder / "gps.csv")
    d["lat_deg"], d["lon_deg"] = d["lon_deg"].copy(), d["lat_deg"].copy()
    d.to_csv(folder / "gps.csv", index=False)


def _nan_imu(folder):
    lines = (folder / "imu.csv").read_text().splitlines(True)
    for k in (30000, 30001, 40000):  # file lines 30001, 30002, 40001
        f = lines[k].split(",")
        f[2] = "nan"
        lines[k] = ",".join(f)
    (folder / "imu.csv").write_text("".join(lines))


def _ms_times(folder):
    d = pd.read_csv(folder / "imu.csv")
    d["t_s"] = d["t_s"] * 1000.0
    d.to_csv(folder / "imu.csv", index=False)


def _baro_other_time_base(folder):
    d = pd.read_csv(folder / "baro.csv")
    d["t_s"] = d["t_s"] + 1.0e6
    d.to_csv(folder / "baro.csv", index=False)


def _gps_utf16(folder):
    (folder / "gps.csv").write_bytes((folder / "gps.csv").read_text().encode("utf-16"))


def _imu_binary(folder):
    (folder / "imu.csv").write_bytes(bytes(range(256)) * 100)


def _gps_latin1_byte(folder):
    b = (folder / "gps.csv").read_bytes()
    k = b.index(b"\n", 50000) + 1  # start of a line in the middle of the file
    (folder / "gps.csv").write_bytes(b[:k] + b"\xe9" + b[k:])


def _truth_last_line_cut(folder):
    b = (folder / "truth.csv").read_bytes()
    (folder / "truth.csv").write_bytes(b[: b.rfind(b",", 0, len(b) - 200)])


LOG_CASES = [
    ("gps_log_utf16", _gps_utf16, None, ["gps.csv", "UTF-16", "UTF-8"]),
    ("imu_log_binary", _imu_binary, None, ["imu.csv: line 1", "NUL byte"]),
    ("gps_log_non_utf8_byte_mid_file", _gps_latin1_byte, None, ["gps.csv: line ", "byte 0xe9", "not UTF-8"]),
    ("truth_last_line_cut", _truth_last_line_cut, None, ["truth.csv: line 60001", "of the 10 fields", "truncated"]),
    ("lever_arm_in_mm", None, lambda t: t.replace("lever_arm_m = [2.0, 0.0, -1.5]", "lever_arm_m = [2000.0, 0.0, -1500.0]"),
     ["run.toml: gps", "lever_arm_m", "2500 m long", "above 100 m"]),
    ("alignment_search_too_short", None, lambda t: t.replace("alignment_search_s = 600.0", "alignment_search_s = 0.001"),
     ["run.toml: initial.alignment", "0 sample(s) in the search span"]),
    ("gyro_deg_per_s_with_attitude_given", _to_deg_rates, _attitude_given,
     ["imu.csv", "gyro_x_radps", "still period", "57.2 x the earth rate", "deg/s labelled rad/s"]),
    ("gyro_deg_per_s_aligned", _to_deg_rates, None, ["imu.csv", "deg/s labelled rad/s"]),
    ("gps_and_baro_altitude_in_feet", _feet, None,
     ["gps.csv", "column 'alt_m'", "3.2", "vertical velocity vd_mps", "feet", "baro.csv"]),
    ("gps_lat_lon_swapped", _swap, None,
     ["gps.csv", "'lat_deg'/'lon_deg'", "W sin(lat)", "sin(lat) = 0.59", "swapped"]),
    ("increment_log_nonfinite_refused", _nan_imu, None,
     ["imu.csv: line 30001, column 'dtheta_y_rad'", "non-finite value nan", 'on_nonfinite = "drop"']),
    ("millisecond_time_stamps", _ms_times, None,
     ["imu.csv: line 2, column 't_s'", "nominal IMU interval", "is 10 s", "milliseconds"]),
    ("baro_on_another_time_base", _baro_other_time_base, None,
     ["baro.csv", "no baro sample within the run", "1000000.1"]),
    ("on_nonfinite_bad_value", None, lambda t: t.replace("max_gap_s = 0.5 ", 'on_nonfinite = "skip"\nmax_gap_s = 0.5 '),
     ["run.toml: imu", "on_nonfinite", "'skip'"]),
]


@pytest.mark.parametrize("case", LOG_CASES, ids=[c[0] for c in LOG_CASES])
def test_log_fault_refused_before_computation(case, demo_logs, tmp_path, capsys):
    name, edit_files, edit_run, pieces = case
    folder = _logs_case(demo_logs, tmp_path, edit_files, edit_run)
    before = snapshot(folder)
    rc, out, err = run_cli(["run", folder / "run.toml", "--out", tmp_path / "out", "--quiet"], capsys)
    assert rc == 2, (out, err)
    msg = [ln for ln in err.splitlines() if ln.startswith("irsfusion: error: ")]
    assert len(msg) == 1, err
    assert "np.float64" not in err and "Traceback" not in err and "line -1" not in err and "nan s" not in err
    for p in pieces:
        assert p in msg[0], (p, msg[0])
    assert not (tmp_path / "out").exists()
    assert snapshot(folder) == before


def test_good_log_passes_every_unit_check(demo_logs, tmp_path, capsys):
    """The checks' false-alarm side: the demo log in SI units, aligned and with the attitude
    given, passes all of them (free-inertial only, to keep the test short)."""
    for i, edit in enumerate((None, _attitude_given)):
        (tmp_path / str(i)).mkdir()
        folder = _logs_case(demo_logs, tmp_path / str(i), None, edit)
        rc, out, err = run_cli(["run", folder / "run.toml", "--out", tmp_path / f"out{i}", "--free-only", "--quiet"], capsys)
        assert rc == 0, err


def test_dropped_samples_reported_on_console_and_in_summary(demo_logs, tmp_path, capsys):
    import json

    folder = _logs_case(demo_logs, tmp_path, _nan_imu, lambda t: t.replace("max_gap_s = 0.5 ", 'on_nonfinite = "drop"\nmax_gap_s = 0.5 '))
    rc, out, err = run_cli(["run", folder / "run.toml", "--out", tmp_path / "out", "--free-only", "--quiet"], capsys)
    assert rc == 0, err
    notes = [ln for ln in err.splitlines() if ln.startswith("irsfusion: note: ")]
    assert notes == [f"irsfusion: note: {folder / 'imu.csv'}: dropped 3 row(s) with a non-finite value (first on line 30001)"]
    s = json.loads((tmp_path / "out" / "summary.json").read_text())["input"]
    assert s["imu"]["dropped_nonfinite"] == 3 and s["imu"]["first_nonfinite_line"] == 30001
    assert s["gps"]["dropped_nonfinite"] == 0 and s["gps"]["first_nonfinite_line"] is None


# ---- outputs over inputs (issue 18) --------------------------------------------------------------

def test_run_out_into_the_log_folder_is_refused_whatever_overwrite(demo_logs, tmp_path, capsys):
    folder = _logs_case(demo_logs, tmp_path)
    before = snapshot(folder)
    for out in (folder, folder / "truth.csv", folder / "."):
        rc, _, err = run_cli(["run", folder / "run.toml", "--out", out, "--quiet"], capsys)
        # a file is refused by argparse already (an existing file is no folder); a folder as an input
        assert rc == 2 and "--out" in err and str(out) in err, err
        assert "input" in err or "is an existing file, not a folder" in err, err
    assert snapshot(folder) == before


def test_scenario_out_over_its_spec_or_scenario_folder_is_refused(tmp_path, capsys):
    (tmp_path / "imu.toml").write_text((repo_root() / "models" / "tactical.toml").read_text())
    sc = tmp_path / "sc.toml"
    sc.write_text(TINY.replace('spec = "tactical"', 'spec = "imu.toml"'))
    before = snapshot(tmp_path)
    for cmd in ("simulate", "free", "compare"):
        rc, _, err = run_cli([cmd, sc, "--out", tmp_path, "--quiet"], capsys)
        assert rc == 2 and f"--out {tmp_path}" in err and "scenario" in err, err
    rc, _, err = run_cli(["free", sc, "--out", tmp_path / "imu.toml", "--quiet"], capsys)
    assert rc == 2 and ("imu.spec" in err or "is an existing file, not a folder" in err), err  # argparse refuses it first
    assert snapshot(tmp_path) == before


# ---- CLI rows of issue 18 ----------------------------------------------------------------------------

def test_compare_without_gps_epoch_exits_0_with_a_note(tmp_path, capsys):
    sc = tmp_path / "nogps.toml"
    sc.write_text(TINY.replace("[gps]\n", "[gps]\nenabled = false\n"))
    rc, out, err = run_cli(["compare", sc, "--out", tmp_path / "out", "--quiet"], capsys)
    assert rc == 0, err
    assert "no GPS epoch in the run: NEES not evaluated" in out and "GPS 0 accepted" in out
    assert (tmp_path / "out" / "summary.json").is_file()


def test_workers_0_is_refused(tmp_path, capsys):
    rc, _, err = run_cli(["montecarlo", "short", "--runs", "2", "--workers", "0", "--out", tmp_path / "mc"], capsys)
    assert rc == 2 and "--workers" in err and ("got 0" in err or "got '0'" in err), err
    assert not (tmp_path / "mc").exists()


# ---- report folder rows ----------------------------------------------------------------------------

def _cut_half_bytes(p):
    b = p.read_bytes()
    p.write_bytes(b[: len(b) // 2])


def _keep_half_lines(p):
    lines = p.read_text().splitlines(True)
    p.write_text("".join(lines[: len(lines) // 2]))


def _garble_cell(p):
    lines = p.read_text().splitlines(True)
    f = lines[50].split(",")
    f[1] = "3#.7x"
    lines[50] = ",".join(f)
    p.write_text("".join(lines))


def _binary(p):
    p.write_bytes(p.read_bytes()[:500] + bytes(range(256)) + b"\n")


def _drop_middle_rows(p):
    lines = p.read_text().splitlines(True)
    p.write_text("".join(lines[:300] + lines[400:]))


REPORT_CASES = [
    ("truth_cut_mid_line", "truth.csv", _cut_half_bytes, ["truth.csv: line", "no line end", "truncated"]),
    ("truth_cut_at_a_line", "truth.csv", _keep_half_lines, ["truth.csv: ends at t = ", "run lasts 100 s", "truncated"]),
    ("gps_cut_at_a_line", "gps.csv", _keep_half_lines, ["gps.csv: the last fix is at t = ", "until 100 s", "truncated"]),
    ("free_rows_missing", "free.csv", _drop_middle_rows, ["free.csv: ", "rows are missing"]),
    ("garbled_cell", "aided.csv", _garble_cell, ["aided.csv: line 51, column", "not a number", "3#.7x"]),
    ("binary_bytes", "truth.csv", _binary, ["truth.csv: line", "NUL byte"]),
    ("summary_json_binary", "summary.json", lambda p: p.write_bytes(b"{\xff\xfe" + bytes(range(1, 200))),
     ["summary.json", "not UTF-8 text"]),
    ("summary_json_cut", "summary.json", _cut_half_bytes, ["summary.json is not valid JSON"]),
]


@pytest.mark.parametrize("case", REPORT_CASES, ids=[c[0] for c in REPORT_CASES])
def test_report_on_damaged_run_folder(case, compare_dir, tmp_path, capsys):
    name, fname, damage, pieces = case
    folder = tmp_path / "run"
    shutil.copytree(compare_dir, folder)
    damage(folder / fname)
    before = snapshot(folder)
    rc, _, err = run_cli(["report", folder, "-o", tmp_path / "r.pdf", "--quiet"], capsys)
    assert rc == 2, err
    for p in pieces:
        assert p in err, (p, err)
    assert not (tmp_path / "r.pdf").exists() and snapshot(folder) == before


def test_montecarlo_one_run_prints_no_negative_band(tmp_path, capsys):
    """1 +- 1.96/sqrt(2N) is negative at its lower end for N = 1: the band is said to be undefined."""
    sc = tmp_path / "tiny.toml"
    sc.write_text(TINY)
    rc, out, err = run_cli(["montecarlo", sc, "--runs", "1", "--workers", "1", "--out", tmp_path / "mc", "--quiet"], capsys)
    assert rc == 0, err
    assert "95 % band undefined for fewer than 2 runs" in out
    assert not re.search(r"band -\d", out) and "epochs in band" not in out


def test_missing_imu_samples_reported_once(demo_logs, tmp_path, capsys):
    """Rows absent from the file (a gap the next increment spans) are one console note with the
    count and the first line, and are listed in summary.json."""
    import json

    def drop_rows(folder):
        lines = (folder / "imu.csv").read_text().splitlines(True)
        (folder / "imu.csv").write_text("".join(lines[:25000] + lines[25003:35000] + lines[35002:]))

    folder = _logs_case(demo_logs, tmp_path, drop_rows)
    rc, out, err = run_cli(["run", folder / "run.toml", "--out", tmp_path / "out", "--free-only", "--quiet"], capsys)
    assert rc == 0, err
    notes = [ln for ln in err.splitlines() if ln.startswith("irsfusion: note: ")]
    assert len(notes) == 1 and "2 IMU interval(s) longer than 2 x the nominal" in notes[0]
    assert "first ending on line 25001" in notes[0]
    s = json.loads((tmp_path / "out" / "summary.json").read_text())["input"]["imu"]
    assert s["gaps"] == 2 and s["rows"] == 60000 - 5


def test_report_pdf_over_a_run_file_is_refused(compare_dir, tmp_path, capsys):
    folder = tmp_path / "run"
    shutil.copytree(compare_dir, folder)
    before = snapshot(folder)
    rc, _, err = run_cli(["report", folder, "-o", folder / "truth.csv", "--quiet"], capsys)
    assert rc == 2 and f"-o {folder / 'truth.csv'}: is the run's input truth.csv" in err, err
    assert snapshot(folder) == before
