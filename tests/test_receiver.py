"""Receiver reality and robust initialization on recorded logs (issue 14): per-fix velocity sd
columns, the quality flag, held fixes, extra columns, the [imu] stamp convention, gm_tau_s free
without a Gauss-Markov part, the GPS-course heading through a position jump, the non-holonomic
constraint, and the message for each new option's bad values (file, key, value; exit 2;
nothing written)."""

import json
import math

import numpy as np
import pandas as pd
import pytest

from irsfusion import recorded
from _repo import repo_root
from irsfusion.config import ConfigError
from irsfusion.scenario import load_scenario
from irsfusion.sensors.gps import load_gps_spec
from irsfusion.simulate import simulate

RUN = """
[logs]
imu = "{imu}"
gps = "{gps}"
truth = "truth.csv"
{logs_extra}
[imu]
spec = "navigation"
axes = ["y", "x", "-z"]
{imu_extra}
[gps]
spec = "gps_sps"
lever_arm_m = {lever}
{gps_extra}
[initial]
alignment = "auto"
{initial_extra}
[filter]
error_model = "psi"
cov_interval_s = 1.0
{filter_extra}
"""


def write_run(folder, name, imu="imu.csv", gps="gps.csv", lever="[2.0, 0.0, -1.5]", **extra):
    keys = ("logs_extra", "imu_extra", "gps_extra", "initial_extra", "filter_extra")
    p = folder / name
    p.write_text(RUN.format(imu=imu, gps=gps, lever=lever, **{k: extra.get(k, "") for k in keys}))
    return p


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    """The first 300 s of the demo flight (180 s hold, takeoff roll, climb) as recorded logs."""
    sim = simulate(load_scenario(repo_root() / "scenarios" / "log_demo.toml"))
    folder = tmp_path_factory.mktemp("receiver")
    recorded.write_sim_logs(sim, folder, axes=("y", "x", "-z"), kfgins=False)
    for name in ("imu", "gps", "truth"):
        df = pd.read_csv(folder / f"{name}.csv")
        df[df.t_s <= 300.0].to_csv(folder / f"{name}.csv", index=False)
    return folder


@pytest.fixture(scope="module")
def base(logs):
    return recorded.run_logs(write_run(logs, "base.toml"), output_rate_hz=0)


# ---- receiver columns ----------------------------------------------------------------------


def test_velocity_sd_quality_held_and_extra_columns(logs, base, capsys):
    """GIVEN fixes with their own velocity sd (0.5 m/s), a quality flag (every 7th fix 5, kept
    only 1), one held fix (row 201 repeats row 200 but for its time) and an extra column WHEN run
    THEN the quality-5 fixes and the held one are dropped and counted, the extra column is named
    in a one-line notice and in the summary, and the velocity innovations carry the fixes' sd."""
    g = pd.read_csv(logs / "gps.csv")
    for c in ("sd_vn_mps", "sd_ve_mps", "sd_vd_mps"):
        g[c] = 0.5
    g["quality"] = np.where(np.arange(len(g)) % 7 == 3, 5, 1)
    g["n_sats"] = 9
    cols = [c for c in g.columns if c != "t_s"]
    g.loc[201, cols] = g.loc[200, cols].to_numpy()  # both quality 1
    g.to_csv(logs / "gps_rx.csv", index=False)
    res = recorded.run_logs(write_run(logs, "rx.toml", gps="gps_rx.csv", gps_extra="quality_accept = [1]"))
    err = capsys.readouterr().err
    assert "n_sats" in err and "ignored" in err and "1 held fix" in err and "drop_held" in err
    info = res.summary["input"]["gps"]
    n5 = int((g["quality"] == 5).sum())
    assert info["dropped_quality"] == n5 and info["dropped_held"] == 1 and info["ignored_columns"] == ["n_sats"]
    assert info["velocity_sd_columns"] is True
    v = res.innovations[res.innovations.sensor == "gps_vel"]
    assert len(v) > 0 and (v.sd_y0 >= 0.5).all()  # innovation sd = sqrt(HPH' + 0.5^2)
    assert res.summary["input"]["gps"]["rows_used"] <= len(g) - n5 - 1


def test_gm_tau_free_when_gm_sigmas_zero(tmp_path):
    """A GPS spec without a Gauss-Markov part takes gm_tau_s = 0; with one, gm_tau_s = 0 is refused."""
    text = ("[gps]\nrate_hz = 1.0\nsigma_h_m = 1.0\nsigma_v_m = 2.0\ngm_sigma_h_m = {gm}\ngm_sigma_v_m = 0.0\n"
            "gm_tau_s = 0.0\nvelocity = true\nsigma_vel_mps = 0.1\n")
    (tmp_path / "g0.toml").write_text(text.format(gm=0.0))
    assert load_gps_spec(str(tmp_path / "g0.toml")).gm_tau_s == 0.0
    (tmp_path / "g1.toml").write_text(text.format(gm=1.0))
    with pytest.raises(ConfigError, match=r"g1\.toml.*gm_tau_s must be > 0, got 0\.0"):
        load_gps_spec(str(tmp_path / "g1.toml"))


# ---- [imu] stamp ----------------------------------------------------------------------------


@pytest.mark.parametrize("stamp, shift", [("start", 1.0), ("mid", 0.5)])
def test_imu_stamp_convention(logs, base, stamp, shift):
    """GIVEN the same increments stamped at the start (t - dt) or the middle (t - dt/2) of their
    interval WHEN run with [imu] stamp = "start" / "mid" THEN the solution equals the end-stamped run."""
    imu = pd.read_csv(logs / "imu.csv")
    dt = 0.01
    imu["t_s"] = imu["t_s"] - shift * dt
    imu.to_csv(logs / f"imu_{stamp}.csv", index=False)
    res = recorded.run_logs(write_run(logs, f"st_{stamp}.toml", imu=f"imu_{stamp}.csv", imu_extra=f'stamp = "{stamp}"'),
                            output_rate_hz=0)
    assert res.summary["input"]["imu_stamp"] == stamp
    np.testing.assert_allclose(res.t, base.t, rtol=0, atol=1e-9)
    np.testing.assert_allclose(res.aided_nav[:, 2:], base.aided_nav[:, 2:], rtol=0, atol=1e-6)


# ---- GPS-course heading through a position jump ------------------------------------------------


def test_gps_course_heading_rejects_a_position_jump(logs):
    """GIVEN 1-Hz fixes without velocity (the true positions + 5 cm noise, sd columns 5 cm, antenna
    at the IMU) with one fix moved 9 m sideways at the start of motion (apparent speeds jump by
    9 m/s) and no gyrocompassing WHEN initialized from the GPS course THEN the jump's windows are
    rejected, the heading is within 1 deg of the truth and its sigma is reported."""
    rng = np.random.default_rng(14)
    tr = pd.read_csv(logs / "truth.csv")
    g = tr[np.isclose(np.modf(tr.t_s.to_numpy())[0], 0.0, atol=1e-6)][["t_s", "lat_deg", "lon_deg", "alt_m"]].copy()
    g = g.reset_index(drop=True)
    r_e = 6378137.0
    lat0 = math.radians(float(g.lat_deg.iloc[0]))
    g["lat_deg"] += np.degrees(0.05 * rng.standard_normal(len(g)) / r_e)
    g["lon_deg"] += np.degrees(0.05 * rng.standard_normal(len(g)) / (r_e * math.cos(lat0)))
    g["alt_m"] += 0.05 * rng.standard_normal(len(g))
    for c in ("sd_north_m", "sd_east_m", "sd_down_m"):
        g[c] = 0.05
    sp = np.hypot(np.interp(g.t_s, tr.t_s, tr.vn_mps), np.interp(g.t_s, tr.t_s, tr.ve_mps))
    k = int(np.flatnonzero(sp > 5.0)[0])  # the first fix of the motion above the threshold
    yaw = math.radians(float(np.interp(g.t_s[k], tr.t_s, tr.yaw_deg)))
    g.loc[k, "lat_deg"] += math.degrees(-9.0 * math.sin(yaw) / r_e)  # 9 m to the right of the track
    g.loc[k, "lon_deg"] += math.degrees(9.0 * math.cos(yaw) / (r_e * math.cos(lat0)))
    g.to_csv(logs / "gps_jump.csv", index=False)
    res = recorded.run_logs(write_run(logs, "jump.toml", gps="gps_jump.csv", lever="[0.0, 0.0, 0.0]", initial_extra=(
        "gyrocompass = false\ncourse_min_speed_mps = 5.0\ncourse_fixes = 3")), aided=False)
    al = res.summary["alignment"]
    c = al["gps_course"]
    assert al["heading_source"] == "gps_course" and c["source"] == "gps position difference"
    assert c["rejected_windows"] >= 1 and 0 < c["sigma_deg"] < 1.0
    assert abs(al["error_vs_truth_deg"][2]) < 1.0
    src = res.summary["initial"]["sources"]["heading"]
    assert "course_min_speed_mps = 5" in src and "rejected" in src
    # the old rule (the first difference above the threshold) takes the jump: atan(9 / 5) = 61 deg off


# ---- non-holonomic constraint ------------------------------------------------------------------


def test_nhc_updates_only_above_min_speed(logs, base):
    """GIVEN [filter.nhc] enabled WHEN run THEN NHC epochs are applied only while the solution
    moves faster than min_speed_mps (none in the 180-s hold), and on the ground roll their
    lateral/vertical innovations are accepted and consistent with their sigma; off by default."""
    res = recorded.run_logs(write_run(logs, "nhc.toml", filter_extra="[filter.nhc]\nenabled = true\nsd_mps = 0.5\n"
                                      "min_speed_mps = 2.0"))
    n = res.innovations[res.innovations.sensor == "nhc"]
    a = res.frames["aided"].set_index("t_s")
    spd = np.hypot(a.vn_mps, a.ve_mps).reindex(n.t_s, method="nearest").to_numpy()
    assert len(n) > 100 and np.all(spd > 1.9) and n.t_s.min() > 180.0
    # on the ground roll (the wheels on the runway: below 1 m above the start) the lateral
    # constraint holds (inside 3 sigma); the vertical one sees the demo's 1.89-deg nose-up attitude
    # on a level runway -- the IMU is pitched against the direction of motion -- as v sin(theta)
    tr = pd.read_csv(logs / "truth.csv")
    alt = np.interp(n.t_s, tr.t_s, tr.alt_m)
    roll = n[alt < tr.alt_m.iloc[0] + 0.01]
    assert len(roll) > 50
    assert (np.abs(roll.y0) < 3 * roll.sd_y0).all()
    v = np.hypot(np.interp(roll.t_s, tr.t_s, tr.vn_mps), np.interp(roll.t_s, tr.t_s, tr.ve_mps))
    theta = np.radians(np.interp(roll.t_s, tr.t_s, tr.pitch_deg))
    np.testing.assert_allclose(roll.y1, v * np.sin(theta), rtol=0.05, atol=0.05)
    assert "nhc" not in base.innovations.sensor.unique()  # off by default


# ---- bad values of the new options: file, key, value; exit 2; nothing written --------------------


BAD = {
    "stamp": (dict(imu_extra='stamp = "middle"'), ["imu", "stamp", "'middle'"]),
    "quality_empty": (dict(gps_extra="quality_accept = []"), ["gps", "quality_accept"]),
    "quality_no_column": (dict(gps_extra="quality_accept = [1]"), ["gps.quality_accept", "[1]", "no quality column"]),
    "quality_type": (dict(gps_extra='quality_accept = ["fixed"]'), ["gps.quality_accept", "'fixed'"]),
    "drop_held": (dict(gps_extra='drop_held = "yes"'), ["gps.drop_held", "'yes'"]),
    "course_speed": (dict(initial_extra="course_min_speed_mps = 0.0"), ["initial", "course_min_speed_mps", "0.0"]),
    "course_fixes": (dict(initial_extra="course_fixes = 1"), ["initial", "course_fixes", "1"]),
    "nhc_sd": (dict(filter_extra="[filter.nhc]\nenabled = true\nsd_mps = -1.0"), ["filter.nhc", "sd_mps", "-1.0"]),
    "nhc_key": (dict(filter_extra="[filter.nhc]\nsd = 1.0"), ["filter.nhc.sd", "unknown key"]),
    "folder": (dict(logs_extra='folder = "no_such_folder"'), ["logs.folder", "no_such_folder"]),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_new_option_exit_2_nothing_written(logs, tmp_path, capsys, case):
    from irsfusion.cli import main

    extra, needles = BAD[case]
    rf = write_run(logs, f"bad_{case}.toml", **extra)
    out = tmp_path / "out"
    assert main(["run", str(rf), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert str(rf) in err or rf.name in err, err
    for s in needles:
        assert s in err, (s, err)
    assert not out.exists()


def test_summary_json_lists_receiver_screening(logs, tmp_path):
    """The screening counts reach summary.json and its schema still validates."""
    from irsfusion.summaries import validate

    out = tmp_path / "o"
    recorded.run_and_write(write_run(logs, "sj.toml"), out)
    s = json.loads((out / "summary.json").read_text())
    assert s["input"]["gps"]["ignored_columns"] == [] and s["input"]["gps"]["dropped_held"] == 0
    validate(s)
