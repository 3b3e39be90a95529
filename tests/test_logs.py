"""Log readers: schema, error messages (file, line, column, likely unit), dropped rows, gaps,
chunked streaming, KF-GINS round trip, axes remapping."""

import math

import numpy as np
import pandas as pd
import pytest

from irsfusion import logs
from irsfusion.logs import (
    AFTER_DROP,
    GAP,
    GPS_COLUMNS,
    GPS_SD_COLUMNS,
    GPS_VEL_COLUMNS,
    IMU_INC_COLUMNS,
    IMU_RATE_COLUMNS,
    TRUTH_COLUMNS,
    LogError,
    LogWarning,
)

DT = 0.01


def imu_frame(n=1500, rates=False, seed=0, manoeuvre=False, dt=DT, t0=100.0):
    """Stationary-ish IMU: f ~ (0, 0, -9.8), small noise; optional 0.3 rad/s turn."""
    rng = np.random.default_rng(seed)
    t = t0 + dt * np.arange(1, n + 1)
    w = rng.normal(0.0, 1e-3, (n, 3))
    if manoeuvre:
        w[:, 2] += 0.3 * np.sin(2 * np.pi * t / 20.0)
        w[:, 0] += 0.5 * np.sin(2 * np.pi * t / 7.0)
    f = rng.normal(0.0, 0.05, (n, 3)) + [0.0, 0.0, -9.8]
    if rates:
        return pd.DataFrame(np.column_stack([t, w, f]), columns=list(IMU_RATE_COLUMNS))
    return pd.DataFrame(np.column_stack([t, w * dt, f * dt]), columns=list(IMU_INC_COLUMNS))


def write(df, path):
    df.to_csv(path, index=False, float_format="%.17g")
    return path


def write_text(path, text):
    path.write_text(text)
    return path


def gps_frame(n=60, lat0=36.7, lon0=3.2, v_east=100.0, alt0=500.0, sd=True, vel=False, dt=1.0):
    t = 100.0 + dt * np.arange(n)
    lat = np.full(n, lat0)
    lon = lon0 + np.degrees(v_east * (t - t[0]) / (6378137.0 * math.cos(math.radians(lat0))))
    cols = {"t_s": t, "lat_deg": lat, "lon_deg": lon, "alt_m": alt0 + 5.0 * (t - t[0])}
    if sd:
        cols.update(sd_north_m=np.full(n, 2.0), sd_east_m=np.full(n, 2.0), sd_down_m=np.full(n, 4.0))
    if vel:
        cols.update(vn_mps=np.zeros(n), ve_mps=np.full(n, v_east), vd_mps=np.full(n, -5.0))
    return pd.DataFrame(cols)


# ---- schema -------------------------------------------------------------------------------


def test_constants_are_the_schema():
    assert IMU_INC_COLUMNS[0] == IMU_RATE_COLUMNS[0] == GPS_COLUMNS[0] == "t_s"
    assert len(IMU_INC_COLUMNS) == len(IMU_RATE_COLUMNS) == 7
    assert TRUTH_COLUMNS[-3:] == ("roll_deg", "pitch_deg", "yaw_deg")
    assert GPS_SD_COLUMNS == ("sd_north_m", "sd_east_m", "sd_down_m")


def test_increment_log_loads_exactly(tmp_path):
    df = imu_frame()
    log = logs.load_imu(write(df, tmp_path / "imu.csv"))
    assert log.kind == "increments" and len(log) == len(df)
    np.testing.assert_array_equal(log.t, df["t_s"].to_numpy())
    np.testing.assert_array_equal(log.dtheta, df[list(IMU_INC_COLUMNS[1:4])].to_numpy())
    np.testing.assert_array_equal(log.dv, df[list(IMU_INC_COLUMNS[4:7])].to_numpy())
    assert log.nominal_dt == pytest.approx(DT, rel=1e-9)
    assert log.dt[0] == log.nominal_dt  # first interval: nominal
    np.testing.assert_allclose(log.dt[1:], DT, rtol=1e-9)
    assert not log.flags.any() and log.gaps == () and log.n_duplicates == log.n_dropped_nonfinite == 0
    with pytest.raises(ValueError):
        log.t[0] = 0.0  # read-only


def test_rate_log_is_recognised_and_integrated(tmp_path):
    df = imu_frame(rates=True)
    df = df.drop(index=range(500, 504)).reset_index(drop=True)  # a 0.05 s gap (5 intervals)
    log = logs.load_imu(write(df, tmp_path / "imu.csv"))
    assert log.kind == "rates"
    w = df[list(IMU_RATE_COLUMNS[1:4])].to_numpy()
    f = df[list(IMU_RATE_COLUMNS[4:7])].to_numpy()
    t = df["t_s"].to_numpy()
    dt = np.diff(t)
    np.testing.assert_array_equal(log.dtheta[1:], w[1:] * dt[:, None])  # true interval
    np.testing.assert_array_equal(log.dv[0], f[0] * log.nominal_dt)  # first row: nominal
    assert log.flags[500] == GAP and log.dt[500] == pytest.approx(5 * DT)
    np.testing.assert_allclose(log.dtheta[500], w[500] * 5 * DT)  # the increment spans the gap
    assert log.gaps == ((t[499], t[500]),)


def test_columns_in_any_order_and_header_blanks(tmp_path):
    df = imu_frame()
    p = tmp_path / "imu.csv"
    df[list(IMU_INC_COLUMNS[::-1])].to_csv(p, index=False, float_format="%.17g")
    text = p.read_text().splitlines()
    text[0] = ", ".join(text[0].split(","))  # blanks after the commas in the header
    p.write_text("\n".join(text) + "\n")
    log = logs.load_imu(p)
    np.testing.assert_array_equal(log.dv, df[list(IMU_INC_COLUMNS[4:7])].to_numpy())


# ---- bad input: messages name file, line, column -----------------------------------------


def test_misnamed_column_suggests_closest(tmp_path):
    df = imu_frame().rename(columns={"dtheta_y_rad": "dtheta_y"})
    with pytest.raises(LogError, match=r"imu\.csv: line 1 \(header\).*missing column 'dtheta_y_rad' \(found 'dtheta_y': misnamed\?\)"):
        logs.load_imu(write(df, tmp_path / "imu.csv"))


def test_unknown_gps_column_did_you_mean(tmp_path):
    df = gps_frame().rename(columns={"sd_east_m": "sd_est_m"})
    with pytest.raises(LogError, match=r"gps\.csv: line 1 \(header\).*(sd_est_m|sd_east_m).*Expected columns: t_s, lat_deg"):
        logs.load_gps(write(df, tmp_path / "gps.csv"))
    df = gps_frame().assign(sats=7.0)
    with pytest.raises(LogError, match=r"unknown column 'sats'"):
        logs.load_gps(write(df, tmp_path / "gps2.csv"))


def test_imu_header_neither_form(tmp_path):
    p = write_text(tmp_path / "imu.csv", "time,a,b,c,d,e,f\n1,2,3,4,5,6,7\n")
    msg = r"imu\.csv: line 1 \(header\): neither the increment form .*dtheta_x_rad.* nor the rate form .*gyro_x_radps"
    with pytest.raises(LogError, match=msg):
        logs.load_imu(p)


def test_optional_group_is_all_or_none(tmp_path):
    df = gps_frame(vel=True).drop(columns=["vd_mps"])
    with pytest.raises(LogError, match=r"gps\.csv: line 1 \(header\): columns vn_mps, ve_mps, vd_mps go together.*without vd_mps"):
        logs.load_gps(write(df, tmp_path / "gps.csv"))


def test_non_numeric_cell_names_line_column_text(tmp_path):
    p = write(imu_frame(), tmp_path / "imu.csv")
    lines = p.read_text().splitlines()
    cells = lines[3].split(",")
    cells[5] = "1.2.3"  # dv_y_mps of the third data row = line 4
    lines[3] = ",".join(cells)
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(LogError, match=r"imu\.csv: line 4, column 'dv_y_mps': not a number: '1\.2\.3'"):
        logs.load_imu(p)


def test_empty_file_header_only_and_header_missing(tmp_path):
    with pytest.raises(LogError, match=r"empty\.csv: empty file"):
        logs.load_imu(write_text(tmp_path / "empty.csv", ""))
    with pytest.raises(LogError, match=r"hdr\.csv: header only, no data rows"):
        logs.load_gps(write_text(tmp_path / "hdr.csv", "t_s,lat_deg,lon_deg,alt_m\n"))
    with pytest.raises(LogError, match=r"nohdr\.csv: line 1 looks like data"):
        logs.load_baro(write_text(tmp_path / "nohdr.csv", "1.0,200.0\n2.0,201.0\n"))
    with pytest.raises(LogError, match=r"missing\.csv: file not found"):
        logs.load_baro(tmp_path / "missing.csv")


def test_extra_field_and_blank_line_inside(tmp_path):
    p = write_text(tmp_path / "baro.csv", "t_s,alt_m\n1,200\n2,201,5\n3,202\n")
    with pytest.raises(LogError, match=r"baro\.csv: line 3: 3 fields, more than the 2 of the header"):
        logs.load_baro(p)
    p = write_text(tmp_path / "baro2.csv", "t_s,alt_m\n1,200,9\n2,201\n")
    with pytest.raises(LogError, match=r"baro2\.csv: line 2: 3 fields"):
        logs.load_baro(p)
    p = write_text(tmp_path / "baro3.csv", "t_s,alt_m\n1,200\n\n3,202\n")
    with pytest.raises(LogError, match=r"baro3\.csv: line 3: blank line inside the data"):
        logs.load_baro(p)
    ok = logs.load_baro(write_text(tmp_path / "baro4.csv", "t_s,alt_m\n1,200\n2,201\n\n\n"))
    assert len(ok) == 2  # trailing blank lines are not data


def test_duplicates_warn_and_are_dropped(tmp_path):
    df = imu_frame()
    dup = pd.concat([df.iloc[:300], df.iloc[[299, 299]], df.iloc[300:]]).reset_index(drop=True)
    with pytest.warns(LogWarning, match=r"imu\.csv: dropped 2 row\(s\) with a duplicate timestamp \(first on line 302"):
        log = logs.load_imu(write(dup, tmp_path / "imu.csv"))
    assert log.n_duplicates == 2 and len(log) == len(df)
    np.testing.assert_array_equal(log.t, df["t_s"].to_numpy())
    assert not log.flags.any()


def test_non_monotonic_names_both_lines_and_times(tmp_path):
    p = write_text(tmp_path / "baro.csv", "t_s,alt_m\n0.01,200\n0.02,201\n0.04,202\n0.03,203\n")
    with pytest.raises(LogError, match=r"baro\.csv: line 5, column 't_s': time 0\.03 s is earlier than 0\.04 s on line 4"):
        logs.load_baro(p)


def test_nonfinite_time_is_an_error(tmp_path):
    p = write_text(tmp_path / "baro.csv", "t_s,alt_m\n1,200\nnan,201\n")
    with pytest.raises(LogError, match=r"baro\.csv: line 3, column 't_s': time is nan"):
        logs.load_baro(p)


def test_gap_flagged_and_max_gap(tmp_path):
    df = imu_frame().drop(index=range(700, 703)).reset_index(drop=True)
    p = write(df, tmp_path / "imu.csv")
    log = logs.load_imu(p)
    assert np.flatnonzero(log.flags).tolist() == [700] and log.flags[700] == GAP
    t = df["t_s"].to_numpy()
    assert log.gaps == ((t[699], t[700]),)
    assert log.dt[700] == pytest.approx(4 * DT)
    msg = (r"imu\.csv: line 702, column 't_s': IMU gap of 0\.04 s from t = 107\.0 s \(line 701\) to t = 107\.04 s "
           r"exceeds max_gap_s = 0\.03 s")
    with pytest.raises(LogError, match=msg):
        logs.load_imu(p, max_gap_s=0.03)
    assert len(logs.load_imu(p, max_gap_s=0.05)) == len(df)


@pytest.mark.parametrize("rates", [False, True])
def test_nonfinite_imu_dropped_counted_and_flagged(tmp_path, rates):
    df = imu_frame(rates=rates)
    col = df.columns[2]
    df.loc[400, col] = np.nan
    df.loc[401, df.columns[5]] = np.inf
    df.loc[900, col] = -np.inf
    p = tmp_path / "imu.csv"
    df.to_csv(p, index=False, float_format="%.17g", na_rep="nan")
    log = logs.load_imu(p)
    assert log.n_dropped_nonfinite == 3 and len(log) == len(df) - 3
    assert np.all(np.isfinite(log.dtheta)) and np.all(np.isfinite(log.dv))
    flagged = np.flatnonzero(log.flags)
    assert flagged.tolist() == [400, 898]  # the rows after the dropped ones
    assert np.all(log.flags[flagged] == GAP | AFTER_DROP)
    assert log.dt[400] == pytest.approx(3 * DT)  # spans the two dropped intervals
    # an empty cell (how pandas writes NaN by default) is a missing value too
    df.to_csv(p, index=False, float_format="%.17g")
    assert logs.load_imu(p).n_dropped_nonfinite == 3


# ---- unit sanity -------------------------------------------------------------------------


def test_gyro_in_deg_per_s_is_caught(tmp_path):
    df = imu_frame(rates=True, manoeuvre=True)
    for c in IMU_RATE_COLUMNS[1:4]:
        df[c] = np.degrees(df[c])
    with pytest.raises(LogError, match=r"imu\.csv: columns gyro_x_radps/gyro_y_radps/gyro_z_radps: .*likely in deg/s labelled rad/s"):
        logs.load_imu(write(df, tmp_path / "imu.csv"))
    ok = imu_frame(rates=True, manoeuvre=True)  # the same manoeuvres in rad/s pass
    assert len(logs.load_imu(write(ok, tmp_path / "ok.csv"))) == len(ok)


def test_increments_in_degrees_are_caught(tmp_path):
    df = imu_frame(manoeuvre=True)
    for c in IMU_INC_COLUMNS[1:4]:
        df[c] = np.degrees(df[c])
    with pytest.raises(LogError, match=r"columns dtheta_x_rad/dtheta_y_rad/dtheta_z_rad: .*likely in degrees labelled radians"):
        logs.load_imu(write(df, tmp_path / "imu.csv"))


def test_accelerometer_in_g_is_caught(tmp_path):
    df = imu_frame(rates=True)
    for c in IMU_RATE_COLUMNS[4:7]:
        df[c] = df[c] / 9.80665
    msg = (r"imu\.csv: columns accel_x_mps2/accel_y_mps2/accel_z_mps2: mean \|f\| = (0\.99|1\.00).*"
           r"likely in g \(9\.80665 m/s\^2\) labelled m/s\^2")
    with pytest.raises(LogError, match=msg):
        logs.load_imu(write(df, tmp_path / "imu.csv"))
    assert len(logs.load_imu(tmp_path / "imu.csv", check_units=False)) == len(df)


def test_latitude_in_radians_is_caught(tmp_path):
    df = gps_frame()
    df["lat_deg"], df["lon_deg"] = np.radians(df["lat_deg"]), np.radians(df["lon_deg"])
    with pytest.raises(LogError, match=r"gps\.csv: columns 'lat_deg'/'lon_deg': .*look like radians labelled degrees"):
        logs.load_gps(write(df, tmp_path / "gps.csv"))
    dfv = gps_frame(vel=True)
    dfv["lat_deg"], dfv["lon_deg"] = np.radians(dfv["lat_deg"]), np.radians(dfv["lon_deg"])
    with pytest.raises(LogError, match=r"slower than the velocity columns"):
        logs.load_gps(write(dfv, tmp_path / "gpsv.csv"))


@pytest.mark.parametrize("vel", [False, True])
def test_real_flight_near_null_island_is_not_flagged(tmp_path, vel):
    df = gps_frame(lat0=0.5, lon0=1.0, v_east=120.0, vel=vel)  # Gulf of Guinea, in degrees
    assert len(logs.load_gps(write(df, tmp_path / "gps.csv"))) == len(df)
    df = gps_frame(lat0=0.5, lon0=30.0, v_east=0.0)  # equatorial Africa, parked: outside the box
    assert len(logs.load_gps(write(df, tmp_path / "gps2.csv"))) == len(df)


def test_altitude_in_feet(tmp_path):
    df = gps_frame(alt0=35000.0)
    with pytest.raises(LogError, match=r"gps\.csv: line \d+, column 'alt_m': altitude reaches 3.* m, above 30 km.*likely in feet"):
        logs.load_gps(write(df, tmp_path / "gps.csv"))
    gps = logs.load_gps(write(gps_frame(alt0=500.0), tmp_path / "gps_ok.csv"))
    t = gps["t_s"].to_numpy()
    baro_ft = pd.DataFrame({"t_s": t, "alt_m": (gps["alt_m"].to_numpy() + 30.0) / 0.3048})
    baro = logs.load_baro(write(baro_ft, tmp_path / "baro.csv"))
    with pytest.raises(LogError, match=r"baro\.csv: column 'alt_m' changes 3\.28 x as fast as GPS.*baro altitude is likely in feet"):
        logs.check_altitude_units(gps, baro)
    baro_m = logs.load_baro(write(baro_ft.assign(alt_m=baro_ft["alt_m"] * 0.3048), tmp_path / "baro_m.csv"))
    assert logs.check_altitude_units(gps, baro_m) == pytest.approx(1.0, abs=1e-6)


def test_gps_nan_row_dropped_and_sd_checked(tmp_path):
    df = gps_frame()
    df.loc[5, "lat_deg"] = np.nan
    df.loc[9, "sd_down_m"] = np.nan
    gps = logs.load_gps(write(df, tmp_path / "gps.csv"))
    assert len(gps) == len(df) - 2 and gps.attrs["n_dropped_nonfinite"] == 2
    assert list(gps.columns) == list(GPS_COLUMNS + GPS_SD_COLUMNS)
    df = gps_frame()
    df.loc[3, "sd_east_m"] = -1.0
    # a negative sd is an implausible accuracy report: the loader keeps the row and the run drops and counts
    # it as a missing fix (measurements.gps.implausible_sd, issue 27), instead of refusing the whole log
    gps = logs.load_gps(write(df, tmp_path / "gps2.csv"))
    assert len(gps) == len(df) and gps["sd_east_m"].iloc[3] == -1.0


def test_baro_and_truth_load(tmp_path):
    b = pd.DataFrame({"t_s": [1.0, 2.0, 3.0], "alt_m": [100.0, np.nan, 102.0]})
    baro = logs.load_baro(write(b, tmp_path / "baro.csv"))
    assert baro["alt_m"].tolist() == [100.0, 102.0] and baro.attrs["n_dropped_nonfinite"] == 1
    g = gps_frame(vel=True, sd=False)
    truth = g.assign(roll_deg=0.0, pitch_deg=2.0, yaw_deg=90.0)[list(TRUTH_COLUMNS)]
    out = logs.load_truth(write(truth, tmp_path / "truth.csv"))
    pd.testing.assert_frame_equal(out, truth, check_like=False)
    bad = truth.copy()
    bad.loc[4, "pitch_deg"] = 95.0
    with pytest.raises(LogError, match=r"truth2\.csv: line 6, column 'pitch_deg': 95\.0 is outside \[-90, 90\]"):
        logs.load_truth(write(bad, tmp_path / "truth2.csv"))


def test_check_overlap(tmp_path):
    imu = logs.load_imu(write(imu_frame(), tmp_path / "imu.csv"))  # 100.0 .. 115 s
    gps = logs.load_gps(write(gps_frame(), tmp_path / "gps.csv"))  # 100 .. 159 s
    lo, hi = logs.check_overlap(imu, gps)
    assert lo == pytest.approx(100.0) and hi == pytest.approx(115.0)
    far = gps_frame().assign(t_s=lambda d: d["t_s"] + 345600.0)
    gps2 = logs.load_gps(write(far, tmp_path / "gps2.csv"))
    msg = r"no time overlap: IMU .*imu\.csv covers 100\.0.*\.\.115\.0.* s, GPS .*gps2\.csv covers 345700\.0\.\.345759\.0 s"
    with pytest.raises(LogError, match=msg):
        logs.check_overlap(imu, gps2)


# ---- streaming -----------------------------------------------------------------------------


def test_chunked_equals_whole(tmp_path):
    df = imu_frame(n=3000, rates=True, seed=3)
    df.loc[[13, 999, 1500, 1501], "gyro_y_radps"] = np.nan  # rows 13, 999: last of a chunk of 7, 1000
    # a duplicate that opens a chunk of 7 (data row 1400)
    df = pd.concat([df.iloc[:1400], df.iloc[[1399]], df.iloc[1400:2100], df.iloc[2105:]]).reset_index(drop=True)
    assert df.loc[1400, "t_s"] == df.loc[1399, "t_s"] and 1400 % 7 == 0
    p = tmp_path / "imu.csv"
    df.to_csv(p, index=False, float_format="%.17g", na_rep="nan")
    with pytest.warns(LogWarning):
        whole = logs.load_imu(p)
    for chunksize in (7, 1000, 1001, 4096):
        with pytest.warns(LogWarning):
            chunks = list(logs.iter_imu_chunks(p, chunksize=chunksize))
        assert len(chunks) > 1 or chunksize == 4096
        got = logs.concat_imu(chunks)
        for name in ("t", "dt", "dtheta", "dv", "flags"):
            np.testing.assert_array_equal(getattr(got, name), getattr(whole, name), err_msg=f"{name}, chunksize {chunksize}")
        assert (got.gaps, got.n_duplicates, got.n_dropped_nonfinite, got.nominal_dt) == (
            whole.gaps, whole.n_duplicates, whole.n_dropped_nonfinite, whole.nominal_dt)
    assert whole.n_duplicates == 1 and whole.n_dropped_nonfinite == 4 and len(whole.gaps) == 4


def test_chunked_checks_cross_chunk_boundaries(tmp_path):
    df = imu_frame(n=1500)
    t = df["t_s"].to_numpy().copy()
    t[1203] = t[1201]  # goes back in time across a chunk edge at chunksize 1202
    p = write(df.assign(t_s=t), tmp_path / "imu.csv")
    with pytest.raises(LogError, match=r"imu\.csv: line 1205, column 't_s': time 112\.02.* s is earlier than 112\.03.* s on line 1204"):
        list(logs.iter_imu_chunks(p, chunksize=1202))


# ---- KF-GINS -------------------------------------------------------------------------------


def test_kfgins_round_trip_bit_exact(tmp_path):
    rng = np.random.default_rng(7)
    imu = imu_frame(n=1200, seed=7, t0=356400.0)
    gps = gps_frame(n=12)
    gps["t_s"] = 356400.0 + np.arange(12) * 1.0 + 0.5
    gps[list(GPS_SD_COLUMNS)] = rng.uniform(0.01, 3.0, (12, 3))
    truth = gps_frame(n=12, vel=True, sd=False)
    truth["t_s"] = gps["t_s"]
    truth = truth.assign(roll_deg=rng.uniform(-180, 180, 12), pitch_deg=rng.uniform(-89, 89, 12),
                         yaw_deg=rng.uniform(-180, 180, 12))[list(TRUTH_COLUMNS)]
    paths = logs.export_kfgins(tmp_path / "kf", imu, gps, truth, week=2200)
    first = paths["truth"].read_text().split("\n")[0].split()
    assert len(first) == 11 and first[0] == "2200"
    back = logs.import_kfgins(paths["imu"], paths["gps"], paths["truth"])
    np.testing.assert_array_equal(back["imu"].to_numpy(), imu.to_numpy())
    assert list(back["imu"].columns) == list(IMU_INC_COLUMNS)
    np.testing.assert_array_equal(back["gps"].to_numpy(), gps[list(GPS_COLUMNS + GPS_SD_COLUMNS)].to_numpy())
    np.testing.assert_array_equal(back["truth"].to_numpy(), truth.to_numpy())
    assert back["truth"].attrs["gps_week"] == 2200


def test_kfgins_import_yaw_range_and_13_field_gnss(tmp_path):
    imu = tmp_path / "imu.txt"
    logs.export_kfgins(tmp_path, imu_frame(n=300, t0=1000.0), gps_frame(n=3))
    gnss = write_text(tmp_path / "g13.txt", "".join(
        f"{1000.5 + k} 36.7 3.2 100.0 1.0 2.0 -0.5 0.1 0.2 0.3 0.01 0.02 0.03\n" for k in range(3)))
    truth = write_text(tmp_path / "t.nav", "2200 1000.5 36.7 3.2 100 1 2 -0.5 1 2 350.0\n"
                                           "2200 1001.5 36.7 3.2 100 1 2 -0.5 1 2 10.0\n")
    out = logs.import_kfgins(imu, gnss, truth)
    assert out["truth"]["yaw_deg"].tolist() == [-10.0, 10.0]
    assert list(out["gps"].columns) == list(GPS_COLUMNS + GPS_VEL_COLUMNS + GPS_SD_COLUMNS)
    assert out["gps"]["ve_mps"].tolist() == [2.0] * 3 and out["gps"]["sd_down_m"].tolist() == [0.3] * 3


def test_kfgins_errors_name_line_and_field(tmp_path):
    logs.export_kfgins(tmp_path, imu_frame(n=300, t0=1000.0), gps_frame(n=3))
    imu, gnss = tmp_path / "imu.txt", tmp_path / "gnss.txt"
    lines = gnss.read_text().splitlines()
    f = lines[1].split()
    f[2] = "3.2E"  # longitude of row 2
    lines[1] = " ".join(f)
    gnss.write_text("\n".join(lines) + "\n")
    with pytest.raises(LogError, match=r"gnss\.txt: line 2, column 'field 3 \(lon_deg\)': not a number: '3\.2E'"):
        logs.import_kfgins(imu, gnss)
    write_text(gnss, "1000.5 36.7 3.2 100 1 1\n")
    with pytest.raises(LogError, match=r"gnss\.txt: line 1: 6 fields; a KF-GINS GNSS file has 7"):
        logs.import_kfgins(imu, gnss)
    write_text(imu, "1000.01 0 0 0 0 0 -0.098\n1000.02 0 0 0 0 -0.098\n")
    with pytest.raises(LogError, match=r"imu\.txt: line 2: fewer fields than the 7 of the format"):
        logs.import_kfgins(imu, tmp_path / "gnss.txt")
    write_text(imu, "1000.01 0 0 0 0 0 -0.098\n1000.02 0 0 0 0 0 -0.098 7\n")
    with pytest.raises(LogError, match=r"imu\.txt: line 2: 8 fields, more than the 7 of the format"):
        logs.import_kfgins(imu, tmp_path / "gnss.txt")


def test_export_rejects_missing_sd_and_week_overflow(tmp_path):
    with pytest.raises(LogError, match=r"export_kfgins: GPS frame lacks column\(s\) sd_north_m, sd_east_m, sd_down_m"):
        logs.export_kfgins(tmp_path, imu_frame(n=300), gps_frame(sd=False))
    with pytest.raises(LogError, match=r"seconds of week in \[0, 604800\)"):
        logs.export_kfgins(tmp_path, imu_frame(n=300, t0=604799.0), gps_frame())


# ---- axes ----------------------------------------------------------------------------------


def test_axes_remap_known_rotation():
    # sensor x-right, y-forward, z-up -> FRD
    m = logs.AxesMapping(("y", "x", "-z"))
    np.testing.assert_array_equal(m.mat_bs, [[0, 1, 0], [1, 0, 0], [0, 0, -1]])
    v_s = np.array([[1.0, 2.0, 3.0], [0.0, 9.8, 0.0]])  # (right 1, forward 2, up 3); forward accel
    np.testing.assert_array_equal(logs.remap_axes(v_s, m), [[2.0, 1.0, -3.0], [9.8, 0.0, 0.0]])
    # a 90 deg yaw mount given as strings: body x = -sensor y, body y = sensor x
    r = logs.remap_axes([1.0, 0.0, 0.0], ("-y", "x", "z"))
    np.testing.assert_array_equal(r, [0.0, 1.0, 0.0])
    assert abs(np.linalg.det(logs.AxesMapping(("-y", "x", "z")).mat_bs) - 1.0) < 1e-15


def test_axes_reflection_and_repeats_rejected():
    with pytest.raises(ValueError, match=r"reflection \(det = -1\)"):
        logs.AxesMapping(("y", "x", "z"))
    with pytest.raises(ValueError, match=r"sensor axis x is used twice"):
        logs.AxesMapping(("x", "-x", "z"))
    with pytest.raises(ValueError, match=r"'w' is not one of x, y, z"):
        logs.AxesMapping(("x", "y", "w"))


def test_load_imu_applies_axes(tmp_path):
    df = imu_frame()
    p = write(df, tmp_path / "imu.csv")
    a, b = logs.load_imu(p), logs.load_imu(p, axes=("y", "x", "-z"))
    np.testing.assert_array_equal(b.dv, a.dv[:, [1, 0, 2]] * [1, 1, -1])


def test_frame_path_equals_file_path_and_kfgins_keeps_imu_rows(tmp_path):
    df = imu_frame(n=1200)
    df.loc[50, "dv_x_mps"] = np.nan
    p = tmp_path / "imu.csv"
    df.to_csv(p, index=False, float_format="%.17g", na_rep="nan")
    a, b = logs.load_imu(p), logs.imu_log_from_frame(df)
    for name in ("t", "dt", "dtheta", "dv", "flags"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    paths = logs.export_kfgins(tmp_path / "kf", df, gps_frame(n=5))
    back = logs.import_kfgins(paths["imu"], paths["gps"])["imu"]
    assert len(back) == len(df) and np.isnan(back.loc[50, "dv_x_mps"])  # row for row
    c = logs.imu_log_from_frame(back)
    assert c.n_dropped_nonfinite == 1 and c.flags[50] == GAP | AFTER_DROP


def test_decimated_sim_logs_integrate_the_rate_over_the_longer_interval(tmp_path):
    """write_sim_logs(imu_decimate=k) (benchmarks/bench_logs.py's 10-Hz log): each row is the
    sum of k increments, i.e. the integral of the rate over the k-times longer interval (the
    increments of w = a + b cos(om t) are exact integrals here, so the sums are, to round-off);
    the truth is written at the same times, the start included; a partial last group is dropped."""
    from types import SimpleNamespace

    from irsfusion.recorded import write_sim_logs
    from irsfusion.recorded.export import decimate_increments

    dt, n, k = 0.01, 1003, 10  # 100 Hz, 100 whole groups of 10 and 3 rows left over
    t = np.arange(n + 1) * dt
    a, b, om = np.array([0.01, -0.02, 0.03]), 0.5, 2.0

    def integral(t0, t1):  # int_t0^t1 (a + b cos(om t)) dt, per axis
        return a * (t1 - t0)[:, None] + (b / om) * (np.sin(om * t1) - np.sin(om * t0))[:, None]

    dth = integral(t[:-1], t[1:])
    dv = 2.0 * dth + np.array([0.0, 0.0, -9.8 * dt])
    tk, sth, sdv = decimate_increments(t[1:], dth, dv, k)
    assert len(tk) == n // k and np.allclose(tk, t[k::k][: n // k], rtol=0, atol=1e-12)
    assert np.allclose(sth, integral(tk - k * dt, tk), rtol=0, atol=1e-15)
    assert np.allclose(sdv, 2.0 * sth + np.array([0.0, 0.0, -9.8 * k * dt]), rtol=0, atol=1e-14)
    same = decimate_increments(t[1:], dth, dv, 1)
    assert same[1] is dth and same[2] is dv
    with pytest.raises(ValueError, match="imu_decimate"):
        decimate_increments(t[1:], dth, dv, 0)

    z = np.zeros(n + 1)
    truth = SimpleNamespace(t=t, lat=z + 0.6, lon=z + 0.05, alt=z + 100.0, vel_n=np.zeros((n + 1, 3)),
                            rpy=np.zeros((n + 1, 3)))
    gps = pd.DataFrame({"t_s": t[::100], "lat_deg": 34.4, "lon_deg": 2.9, "alt_m": 100.0})
    spec = SimpleNamespace(position_sigma_m=lambda include_gm: (3.0, 5.0))
    sim = SimpleNamespace(truth=truth, imu=SimpleNamespace(dtheta=dth, dv=dv), gps=gps, gps_spec=spec, baro=None)
    write_sim_logs(sim, tmp_path, kfgins=False, imu_decimate=k)
    imu = logs.load_imu(tmp_path / "imu.csv")
    tr = logs.load_truth(tmp_path / "truth.csv")
    assert len(imu) == n // k and np.array_equal(imu.dtheta, sth) and np.array_equal(imu.t, tk)
    assert np.array_equal(tr["t_s"].to_numpy(), np.concatenate([[0.0], tk]))
