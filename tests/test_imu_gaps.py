"""IMU gaps and single-sample outliers in recorded logs (issue 17, recorded/imugaps.py), NEES only
where the truth covers the time, and the filter's consistency for every IMU grade.

The flight: a demo-log-style (examples/make_demo_log.py) simulated departure, tactical IMU at
100 Hz, 150 s (30 s hold, takeoff roll, rotation, climb, a turn entry), written as recorded logs
with the initial state given (no alignment). Dropouts of 0.01, 0.1, 0.3 and 1 s at t = 100 s
(climbing at about 60 m/s, 1.15 g: the lost motion of a 1-s gap is about 11 m/s) in the
increment log and in the same log written as rates."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from irsfusion import recorded
from irsfusion.columns import ERROR_COLUMNS, IMU_RATE_COLUMNS, SD_COLUMNS
from irsfusion.logs import LogError
from irsfusion.recorded.imugaps import Event, inflation
from irsfusion.scenario import load_scenario
from irsfusion.simulate import simulate

GAP_T = 100.0  # s, the dropout start
RECOVER_S = 20.0  # the aided error is back within 3 sigma this long after a bridged gap (stated in the README)

SCENARIO = """
name = "gapflight"
seed = 17
[initial]
lat_deg = 36.702064
lon_deg = 3.228181
alt_m = 26.0
yaw_deg = 56.0
pitch_deg = 1.9
speed_mps = 0.0
[imu]
spec = "tactical"
rate_hz = 100.0
[gps]
spec = "gps_sps"
lever_arm_m = [2.0, 0.0, -1.5]
[baro]
spec = "baro_adc"
[filter]
error_model = "psi"
scale_factor_states = true
[[segment]]
kind = "hold"
duration_s = 30.0
[[segment]]
kind = "takeoff_roll"
duration_s = 35.0
accel_mps2 = 1.9
transition_s = 3.0
[[segment]]
kind = "rotate"
duration_s = 10.0
accel_mps2 = 0.5
path_angle_deg = 6.0
pitch_offset_deg = 5.0
transition_s = 6.0
[[segment]]
kind = "climb"
duration_s = 45.0
accel_mps2 = 0.15
pitch_offset_deg = 3.0
transition_s = 10.0
[[segment]]
kind = "turn"
duration_s = 30.0
bank_deg = 25.0
transition_s = 8.0
"""


def _runfile(folder, extra_imu=""):
    tr = pd.read_csv(folder / "truth.csv").iloc[0]
    (folder / "run.toml").write_text(f"""
name = "gaps"
[logs]
imu = "imu.csv"
gps = "gps.csv"
baro = "baro.csv"
truth = "truth.csv"
[imu]
spec = "tactical"
{extra_imu}
[gps]
spec = "gps_sps"
lever_arm_m = [2.0, 0.0, -1.5]
[initial]
t_s = {float(tr.t_s)!r}
lat_deg = {float(tr.lat_deg)!r}
lon_deg = {float(tr.lon_deg)!r}
alt_m = {float(tr.alt_m)!r}
vn_mps = 0.0
ve_mps = 0.0
vd_mps = 0.0
roll_deg = {float(tr.roll_deg)!r}
pitch_deg = {float(tr.pitch_deg)!r}
yaw_deg = {float(tr.yaw_deg)!r}
[filter]
scale_factor_states = true
""")
    return folder / "run.toml"


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    base = tmp_path_factory.mktemp("gapflight")
    (base / "sc.toml").write_text(SCENARIO)
    sim = simulate(load_scenario(base / "sc.toml"))
    recorded.write_sim_logs(sim, base / "logs", kfgins=False)
    return base / "logs"


def _copy(flight, dst, imu):
    dst.mkdir()
    for name in ("gps.csv", "baro.csv", "truth.csv"):
        (dst / name).write_bytes((flight / name).read_bytes())
    imu.to_csv(dst / "imu.csv", index=False, float_format="%.17g")
    return dst


def _as_rates(df):
    t = df["t_s"].to_numpy()
    dt = np.diff(np.concatenate([[t[0] - (t[1] - t[0])], t]))
    out = pd.DataFrame({"t_s": t})
    for src, dst in zip(df.columns[1:], IMU_RATE_COLUMNS[1:]):
        out[dst] = df[src].to_numpy() / dt
    return out


def _drop(df, t0, dur):
    t = df["t_s"].to_numpy()
    return df[~((t > t0 + 1e-9) & (t < t0 + dur + 1e-9))].reset_index(drop=True)


def _run(folder, **kw):
    return recorded.run_logs(_runfile(folder, kw.pop("extra_imu", "")), output_rate_hz=0.0, **kw)


def _within_3_sigma_after(res, t_from):
    a = res.frames["aided"]
    a = a[a.t_s >= t_from]
    err = np.abs(a[list(ERROR_COLUMNS[:6])].to_numpy())
    sd = a[list(SD_COLUMNS[:6])].to_numpy()
    ok = np.isfinite(err).all(axis=1)
    return float(np.max(err[ok] / sd[ok]))


def _rejected_after(res, t_from, sensor):
    inn = res.frames["innovations"]
    x = inn[(inn.t_s > t_from) & (inn.sensor == sensor)]
    return int((x.accepted == 0).sum()), len(x)


@pytest.fixture(scope="module")
def clean(flight, tmp_path_factory):
    return _run(_copy(flight, tmp_path_factory.mktemp("clean") / "c", pd.read_csv(flight / "imu.csv")))


def test_clean_log_bridges_nothing(clean):
    """GIVEN the clean log WHEN run THEN nothing is bridged (the rules never trigger on clean
    data) and the aided errors stay within 3 sigma."""
    assert clean.summary["input"]["imu"]["imu_transients_kept"]["count"] == 0
    b = clean.summary["input"]["imu"]["bridged"]
    assert b["gaps"] == b["outliers_gnss"] == b["outliers_range"] == b["spanned_increments"] == 0
    assert _within_3_sigma_after(clean, 10.0) < 3.0


@pytest.mark.parametrize("form", ["increments", "rates"])
@pytest.mark.parametrize("dur", [0.01, 0.1, 0.3, 1.0])
def test_dropout_is_bridged_and_the_filter_recovers(flight, clean, tmp_path, form, dur):
    """GIVEN dur s of missing rows at t = 100 s WHEN run (default on_gap = "bridge") THEN one gap
    of dur + 0.01 s is reported, the aided position and velocity errors are within 3 sigma from
    RECOVER_S after the gap to the end, and no more GPS or baro fixes are rejected after the gap
    than in the clean run plus 2 (no gate lockout)."""
    df = pd.read_csv(flight / "imu.csv")
    df = _drop(df, GAP_T, dur)
    if form == "rates":
        df = _as_rates(df)
    res = _run(_copy(flight, tmp_path / "g", df))
    b = res.summary["input"]["imu"]["bridged"]
    assert b["gaps"] == 1, b
    assert b["gap_time_s"] == pytest.approx(dur + 0.01, abs=1e-6)
    assert b["first"]["gap"]["t_s"] == pytest.approx(GAP_T + dur + 0.01, abs=1e-6)
    assert res.summary["input"]["imu"]["rows"] == len(df)
    assert _within_3_sigma_after(res, GAP_T + dur + RECOVER_S) < 3.0
    for sensor in ("gps_pos", "baro"):
        rej, n = _rejected_after(res, GAP_T, sensor)
        rej0, _ = _rejected_after(clean, GAP_T, sensor)
        assert n > 0 and rej <= rej0 + 2, (sensor, rej, rej0, n)


def test_the_lost_motion_is_restored(flight, tmp_path):
    """GIVEN a 0.3-s dropout in the increment log WHEN bridged THEN the velocity after the gap is
    within 0.05 m/s of the clean run's (the lost specific force, about 0.3 s x 11 m/s^2 = 3.4 m/s,
    is reconstructed), free-inertial alike."""
    df = pd.read_csv(flight / "imu.csv")
    a = _run(_copy(flight, tmp_path / "a", df), aided=False)
    b = _run(_copy(flight, tmp_path / "b", _drop(df, GAP_T, 0.3)), aided=False)
    fa, fb = a.frames["free"].set_index("t_s"), b.frames["free"].set_index("t_s")
    t = GAP_T + 1.0
    i, j = fa.index.get_indexer([t], method="nearest")[0], fb.index.get_indexer([t], method="nearest")[0]
    dv = [fa.iloc[i][c] - fb.iloc[j][c] for c in ("vn_mps", "ve_mps", "vd_mps")]
    assert np.max(np.abs(dv)) < 0.05, dv


def test_bridging_is_independent_of_the_chunking(flight, tmp_path):
    """GIVEN a log with a gap and an outlier WHEN run whole and streamed in 997-row chunks THEN
    the same rows are bridged (the outlier by the GNSS test, whose window is longer than a
    chunk), the same transients kept, and the free solutions agree exactly."""
    df = _drop(pd.read_csv(flight / "imu.csv"), GAP_T, 0.1)
    df.loc[11990, "dtheta_x_rad"] += math.radians(1.0)  # t = 120 s: the climb, 20 s after the gap
    folder = _copy(flight, tmp_path / "g", df)
    r = [_run(folder, aided=False, chunksize=c) for c in (None, 997)]
    assert r[0].summary["input"]["imu"]["bridged"] == r[1].summary["input"]["imu"]["bridged"]
    assert r[0].summary["input"]["imu"]["bridged"]["outliers_gnss"] == 1  # the GNSS test's 10-s window spans chunks
    assert r[0].summary["input"]["imu"]["imu_transients_kept"] == r[1].summary["input"]["imu"]["imu_transients_kept"]
    pd.testing.assert_frame_equal(r[0].frames["free"], r[1].frames["free"], check_exact=True)


def test_refuse_names_file_line_time_and_key(flight, tmp_path):
    """GIVEN on_gap = "refuse" and a 0.1-s dropout WHEN run THEN a LogError names the IMU file,
    the line of the row after the gap, its time and the run-file key."""
    df = _drop(pd.read_csv(flight / "imu.csv"), GAP_T, 0.1)
    folder = _copy(flight, tmp_path / "g", df)
    k = int(np.searchsorted(df.t_s.to_numpy(), GAP_T + 0.1))
    with pytest.raises(LogError) as e:
        _run(folder, extra_imu='on_gap = "refuse"')
    msg = str(e.value)
    assert str(folder / "imu.csv") in msg and f"line {k + 2}" in msg and 'on_gap = "refuse"' in msg
    assert f"t_s = {float(df.t_s.iloc[k])!r}" in msg


def test_gap_above_max_gap_is_refused(flight, tmp_path):
    """GIVEN a 1-s dropout and max_gap_s = 0.5 WHEN run THEN the gap is refused (error naming the
    file and max_gap_s), nothing bridged silently."""
    folder = _copy(flight, tmp_path / "g", _drop(pd.read_csv(flight / "imu.csv"), GAP_T, 1.0))
    with pytest.raises(LogError, match="max_gap_s"):
        _run(folder, extra_imu="max_gap_s = 0.5")


@pytest.mark.parametrize("col,delta", [("dtheta_x_rad", math.radians(1.0)), ("dv_y_mps", 1.0)])
def test_single_sample_outlier_detected_and_bridged(flight, clean, tmp_path, col, delta):
    """GIVEN one gyro sample +1 deg (a 100 deg/s spike) or one accelerometer sample +1 m/s WHEN run
    THEN the screen flags it and the GNSS velocity contradicts it: one outlier replaced at its
    line, and the aided solution stays within 3 sigma with no more rejections than the clean
    run's plus 2."""
    df = pd.read_csv(flight / "imu.csv")
    row = int(np.searchsorted(df.t_s.to_numpy(), GAP_T))
    df.loc[row, col] += delta
    res = _run(_copy(flight, tmp_path / "o", df))
    b = res.summary["input"]["imu"]["bridged"]
    assert b["outliers_gnss"] == 1 and b["gaps"] == 0, b
    assert b["first"]["outlier_gnss"]["line"] == row + 2
    assert _within_3_sigma_after(res, GAP_T) < 3.0
    rej, _ = _rejected_after(res, GAP_T, "gps_pos")
    assert rej <= _rejected_after(clean, GAP_T, "gps_pos")[0] + 2


def test_range_outlier_in_a_rate_log(flight, tmp_path):
    """GIVEN a rate log with one gyro sample of 400 deg/s and gyro_range_dps = 300 WHEN run THEN
    it is reported as beyond the range (not as a MAD outlier) and bridged."""
    df = _as_rates(pd.read_csv(flight / "imu.csv"))
    df.loc[9000, "gyro_z_radps"] = math.radians(400.0)
    res = _run(_copy(flight, tmp_path / "r", df), aided=False, extra_imu="gyro_range_dps = 300.0")
    b = res.summary["input"]["imu"]["bridged"]
    assert b["outliers_range"] == 1 and b["outliers_gnss"] == 0 and b["first"]["outlier_range"]["line"] == 9002


def test_inflation_model():
    """The reconstruction variance: sigma_att = |dw| D / 2, sigma_vel = |df| D / 2, sigma_pos =
    |df| D^2 / 4 (recorded/imugaps.py)."""
    vp, vv, va = inflation(Event("gap", 2, 10.0, 10.5, 0.2, 4.0))
    assert va == pytest.approx((0.2 * 0.25) ** 2) and vv == pytest.approx((4.0 * 0.25) ** 2)
    assert vp == pytest.approx((4.0 * 0.25 * 0.25) ** 2)


def test_nees_excludes_truth_gaps(flight, tmp_path):
    """GIVEN a truth log with 20 s missing WHEN run THEN no NEES epoch lies inside the truth gap and
    the excluded epochs are counted (about 20 GPS epochs at 1 Hz)."""
    folder = _copy(flight, tmp_path / "t", pd.read_csv(flight / "imu.csv"))
    tr = pd.read_csv(folder / "truth.csv")
    tr[~((tr.t_s > 60.0) & (tr.t_s < 80.0))].to_csv(folder / "truth.csv", index=False, float_format="%.17g")
    res = _run(folder)
    assert 18 <= res.summary["truth_gap_excluded"] <= 21
    h = res.frames["filter_health"]
    assert not ((h.t_s > 60.0) & (h.t_s < 80.0)).any()


@pytest.mark.parametrize("grade", ["navigation", "tactical", "automotive", "consumer"])
def test_every_imu_grade_is_consistent(grade):
    """GIVEN scenarios/short.toml (imu_equivalent_noise = true) with each bundled IMU grade WHEN 8
    seeded Monte Carlo runs THEN the time-averaged ANEES of the 9 navigation states lies in the
    95 % chi-square band of the mean of 8 runs (chi2(0.025 / 0.975, 72) / 8 = 6.5-11.8; the
    README gives the 50-run figures). Before the equivalent noise, consumer gave 78 and
    automotive 16 (50 runs)."""
    import dataclasses
    from concurrent.futures import ThreadPoolExecutor
    from pathlib import Path

    from irsfusion.montecarlo import campaign_summary, chi2_band, run_campaign

    root = Path(__file__).resolve().parents[1]
    sc = load_scenario(root / "scenarios" / "short.toml")
    sc = sc.replace(imu=dataclasses.replace(sc.imu, spec=str(root / "models" / f"{grade}.toml")))
    with ThreadPoolExecutor(max_workers=1) as ex:
        c = run_campaign(sc, runs=8, executor=ex, covariance=False)
    a = campaign_summary(c)["anees"]["nees"]
    lo, hi = (float(x) for x in chi2_band(8, 9))
    assert a["bounds95"] == pytest.approx([lo, hi])
    assert lo < a["mean"] < hi, (grade, a["mean"], lo, hi)


def test_rolling_mad_equals_numpy_median_form():
    """The compiled sliding-window MAD of the outlier test selects the same order statistics as
    numpy.median(|x - numpy.median(x)|) over each window of 2 W + 1 samples: equal bit for bit,
    also with ties and signed zeros, and non-finite input takes the numpy form (NaN windows)."""
    from irsfusion.recorded.imugaps import WINDOW, rolling_mad

    def numpy_form(d):
        win = np.lib.stride_tricks.sliding_window_view(d, 2 * WINDOW + 1, axis=0)
        return np.median(np.abs(win - np.median(win, axis=-1)[..., None]), axis=-1)

    rng = np.random.default_rng(15)
    cases = [rng.normal(size=(500, 3)), np.round(rng.normal(size=(400, 3)), 1) * 1e-3,
             np.where(rng.random((300, 3)) < 0.3, -0.0, 0.0) + (np.arange(300)[:, None] % 7 == 0)]
    for d in cases:
        got, want = rolling_mad(d, WINDOW), numpy_form(d)
        assert got.shape == (len(d) - 2 * WINDOW, 3)
        assert np.array_equal(got.view(np.int64), want.view(np.int64))
    d = cases[0].copy()
    d[50, 1] = np.nan
    got, want = rolling_mad(d, WINDOW), numpy_form(d)
    assert np.array_equal(got, want, equal_nan=True) and np.isnan(got[40:51, 1]).all()
    assert rolling_mad(d[:2 * WINDOW], WINDOW).shape == (0, 3)
