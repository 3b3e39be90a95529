"""Odometer / wheel-speed aiding (measurements/odometer.py; Groves 2013 Sec. 16.3): the
measurement row against finite differences of the nonlinear measurement, the odometer bounding
the along-track drift of a car through a GPS outage, its scale-factor state, and the messages
for bad odometer keys and logs (file, key or line, value; exit 2; nothing written).
GIVEN a simulated car run written as recorded logs plus an odometer log, WHEN ``irsfusion run``
runs it with and without ``[filter.odometer]``, THEN the figures below hold."""

import json
import math

import numpy as np
import pandas as pd
import pytest

from irsfusion import errors, recorded, state
from irsfusion.attitude import euler_to_quat, quat_to_mat
from irsfusion.measurements.odometer import OdometerConfig, odometer_row

# ---- the measurement row against finite differences --------------------------------------------


def _nav(yaw_deg=40.0, pitch_deg=2.0, roll_deg=-3.0, v=(8.0, 6.0, 0.3)):
    q = euler_to_quat(math.radians(roll_deg), math.radians(pitch_deg), math.radians(yaw_deg))
    return np.array([math.radians(36.7), math.radians(3.2), 30.0, *v, *q])


def _z_true_speed(nav_t, w_eb, lever, k):
    """The odometer's reading of the true state: (1 + k) times the forward speed of its point."""
    c_bn = quat_to_mat(tuple(nav_t[6:10])).T
    return (1.0 + k) * (c_bn @ nav_t[3:6] + np.cross(w_eb, lever))[0]


@pytest.mark.parametrize("scale", [False, True])
def test_row_matches_finite_differences(scale):
    """z(computed state) for the error dx (VEL, ATT, ODO; phi convention, computed - true for
    the navigation error, true - estimate for the scale factor) equals H dx to second order:
    the residual is inside the second-order bound |phi| |dv| + |phi|^2 |v| / 2 + |dk| |dv| and
    falls by about 4 when dx is halved."""
    lay = state.layout_from_blocks(state.NAV_ERROR + state.IMU_BIAS + ((state.ODO,) if scale else ()))
    nav_t = _nav()
    w_eb = np.array([0.01, -0.02, 0.15])  # a 8.6 deg/s turn
    lever = np.array([-1.2, 0.1, 0.4])
    k = 0.02
    s = _z_true_speed(nav_t, w_eb, lever, k)
    rng = np.random.default_rng(3)
    dx0 = np.zeros(lay.n)
    dx0[lay.VEL] = rng.uniform(-0.3, 0.3, 3)
    dx0[lay.ATT] = rng.uniform(-5e-3, 5e-3, 3)
    if scale:
        dx0[lay.ODO] = 5e-3
    res = []
    for f in (1.0, 0.5):
        dx = f * dx0
        nav_c = errors.inject_error(nav_t, dx, errors.PHI, lay.ints)
        k_hat = k - (dx[lay.ODO][0] if scale else 0.0)  # dk = k - k_hat
        if not scale:  # without the state the filter knows the true scale factor here
            k_hat = k
        z, H = odometer_row(nav_c, w_eb, lever, s, k_hat, lay)
        hdx = float(H[0] @ dx)
        assert abs(hdx) > 0.05
        res.append(abs(float(z[0]) - hdx))
        phi, dv = np.linalg.norm(dx[lay.ATT]), np.linalg.norm(dx[lay.VEL])
        dk = abs(dx[lay.ODO][0]) if scale else 0.0
        bound = phi * dv + 0.5 * phi**2 * np.linalg.norm(nav_t[3:6]) + dk * (dv + phi * 10.0 + dk * 10.0)
        assert res[-1] < bound, (res[-1], bound)
    assert res[1] < res[0] / 3.0  # second order


def test_row_is_zero_at_the_truth():
    """With no error and the true scale factor the innovation is zero, with the lever-arm term."""
    lay = state.layout_from_blocks(state.NAV_ERROR + state.IMU_BIAS + (state.ODO,))
    nav = _nav()
    w_eb, lever = np.array([0.0, 0.0, 0.3]), np.array([-2.0, 0.5, 0.0])
    s = _z_true_speed(nav, w_eb, lever, 0.01)
    z, H = odometer_row(nav, w_eb, lever, s, 0.01, lay)
    assert abs(z[0]) < 1e-12
    assert H[0, lay.ODO][0] == pytest.approx(-s / 1.01**2)  # the predicted v_o,x = s / 1.01


# ---- a simulated car through a GPS outage, as recorded logs ---------------------------------------


@pytest.fixture(scope="module")
def car(tmp_path_factory):
    """scenarios/car.toml as recorded logs plus a 10-Hz odometer log (scale-factor error +0.5 %,
    white noise 0.05 m/s, rear axle 1.5 m behind the IMU; examples/car_odometer.py), the runs
    without aiding beyond GPS, with the odometer and its scale-factor state, and with the
    odometer but no scale-factor state, each through a 120-s outage (1.8 km at 15 m/s)."""
    import sys

    from _repo import repo_root

    sys.path.insert(0, str(repo_root() / "examples"))
    import car_odometer as co

    folder = tmp_path_factory.mktemp("car")
    co.make(folder)
    runs = {v: recorded.run_logs(folder / f"car_{v}.toml", gps_outages=[co.OUTAGE])
            for v in ("none", "odometer", "odometer_no_scale_state")}
    return co, folder, runs


def test_odometer_bounds_along_track_drift(car):
    """Without the odometer the along-track position drifts freely through the outage (the
    tactical IMU's residual velocity and accelerometer-bias errors: 9 m here); with it the drift
    is the remaining scale-factor error times the distance plus the averaged reading noise,
    sd_k D (+) sd_mps T / sqrt(N), inside 3 sigma of that (2.3 m) and below a quarter of the
    unaided drift. Without the scale-factor state the drift is the whole scale-factor error
    times the distance, k D = 0.005 x 1800 m = 9 m (within 15 %: the INS errors on top)."""
    co, _, runs = car
    al_none = co.outage_drift(runs["none"])[0]
    res = runs["odometer"]
    al_odo = co.outage_drift(res)[0]
    lay = res.setup.layout
    t = res.frames["aided"].t_s.to_numpy()
    # the scale-factor sigma at the outage start, from the full-rate sigmas (rows of the IMU grid)
    k0 = int(np.searchsorted(res.t, co.OUTAGE[0])) - 1
    sd_k = float(res.aided_sd[k0, lay.ODO][0])
    dist = 15.0 * co.OUTAGE[1]
    n = co.OUTAGE[1] * 10.0
    bound = 3.0 * math.hypot(sd_k * dist, co.ODO_SD_MPS * co.OUTAGE[1] / math.sqrt(n))
    assert len(t) and abs(al_none) > 4.0
    assert abs(al_odo) < bound, (al_odo, bound)
    assert abs(al_odo) < 0.25 * abs(al_none), (al_odo, al_none)
    al_fixed = co.outage_drift(runs["odometer_no_scale_state"])[0]
    assert al_fixed == pytest.approx(co.ODO_SCALE * dist, rel=0.15)


def test_odometer_scale_factor_and_consistency(car):
    """The scale-factor state converges to the true +0.5 % within 3 sigma during the GPS-aided
    drive (its sigma from 1 % to below 0.06 %), and the odometer innovations are consistent with
    their covariance: mean NIS of the ~4000 readings within 1 +- 3 sqrt(2 / N) (chi-square with
    one degree of freedom), all but a few accepted."""
    co, folder, runs = car
    res = runs["odometer"]
    lay = res.setup.layout
    k0 = int(np.searchsorted(res.t, co.OUTAGE[0])) - 1
    k_hat, sd_k = float(res.aided_est[k0, lay.ODO][0]), float(res.aided_sd[k0, lay.ODO][0])
    assert sd_k < 6e-4
    assert abs(k_hat - co.ODO_SCALE) < 3.0 * sd_k, (k_hat, sd_k)
    o = res.innovations[res.innovations.sensor == "odo"]
    n = len(o)
    assert n > 3500
    assert abs(o.nis.mean() - 1.0) < 3.0 * math.sqrt(2.0 / n), o.nis.mean()
    assert o.accepted.mean() > 0.995
    assert "odo" not in runs["none"].innovations.sensor.unique()  # off by default
    s = res.summary["input"]["odometer"]
    odo = pd.read_csv(folder / "odometer.csv")
    assert s["used"] and s["rows"] == len(odo)  # every reading of the log is read
    after = odo.t_s.to_numpy() > res.t[0]
    assert n == int(after.sum())  # and each one after the navigation start applied once
    assert not runs["none"].summary["input"].get("odometer")
    sf = res.summary["odometer_scale_factor"]  # at the run's end, in ppm
    assert abs(sf["estimated_ppm"] - co.ODO_SCALE * 1e6) < 3.0 * sf["sd_ppm"] and sf["sd_ppm"] < 600.0
    assert "odometer_scale_factor" not in runs["odometer_no_scale_state"].summary


# ---- bad values: file, key, value; exit 2; nothing written -----------------------------------------

BAD = {
    "sd": ("[filter.odometer]\nenabled = true\nsd_mps = -1.0", True, ["filter.odometer", "sd_mps", "-1.0"]),
    "scale_sd": ("[filter.odometer]\nenabled = true\nscale_factor_sd_ppm = 0.0", True,
                 ["filter.odometer", "scale_factor_sd_ppm", "0.0"]),
    "lever": ("[filter.odometer]\nenabled = true\nlever_arm_m = [1500.0, 0.0, 0.0]", True,
              ["filter.odometer", "lever_arm_m", "1500"]),
    "key": ("[filter.odometer]\nenabled = true\nsd = 0.1", True, ["filter.odometer.sd", "unknown key"]),
    "no_log": ("[filter.odometer]\nenabled = true", False, ["filter.odometer.enabled", "[logs] odometer"]),
    "table_no_log": ("[odometer]\ntime_offset_s = 0.5", False, ["odometer", "without [logs] odometer"]),
    "offset": ("[odometer]\ntime_offset_s = nan", True, ["odometer", "time_offset_s", "nan"]),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_odometer_option_exit_2_nothing_written(car, tmp_path, capsys, case):
    from irsfusion.cli import main

    co, folder, _ = car
    extra, with_log, needles = BAD[case]
    rf = folder / f"bad_{case}.toml"
    rf.write_text(co.RUN.format(variant=case, odometer_log='odometer = "odometer.csv"' if with_log else "",
                                filter_extra=extra))
    out = tmp_path / "out"
    assert main(["run", str(rf), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert str(rf) in err or rf.name in err, err
    for s in needles:
        assert s in err, (s, err)
    assert not out.exists()


def test_bad_odometer_log_names_line_and_value(car, tmp_path, capsys):
    """A speed in km/h (54 for 15 m/s is plausible, 150 is not) is refused with its line."""
    from irsfusion.cli import main

    co, folder, _ = car
    odo = pd.read_csv(folder / "odometer.csv")
    odo.loc[100, "speed_mps"] = 150.0
    odo.to_csv(tmp_path / "odometer_bad.csv", index=False)
    rf = folder / "bad_log.toml"
    rf.write_text(co.RUN.format(variant="bad_log", odometer_log=f'odometer = "{tmp_path / "odometer_bad.csv"}"',
                                filter_extra=co.VARIANTS["odometer"]))
    out = tmp_path / "out"
    assert main(["run", str(rf), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    for s in ("odometer_bad.csv", "line 102", "speed_mps", "150.0"):
        assert s in err, (s, err)
    assert not out.exists()


def test_streamed_equals_whole(car):
    """The odometer rows follow the chunks (navigator.measurements_in): the aided solution of a
    run streamed in 7000-row chunks equals the whole-file run (the filter state carried across
    chunks; bit for bit as the other measurements)."""
    co, folder, runs = car
    whole = runs["odometer"]
    streamed = recorded.run_logs(folder / "car_odometer.toml", gps_outages=[co.OUTAGE], chunksize=7000)
    a, b = whole.frames["aided"], streamed.frames["aided"]
    assert len(a) == len(b)
    np.testing.assert_array_equal(a[["lat_deg", "lon_deg", "alt_m", "vn_mps"]].to_numpy(),
                                  b[["lat_deg", "lon_deg", "alt_m", "vn_mps"]].to_numpy())
    assert streamed.summary["odometer_scale_factor"] == whole.summary["odometer_scale_factor"]


def test_log_without_enabled_is_read_not_applied(car):
    """[logs] odometer without [filter.odometer] enabled: the log is read and checked, reported
    in summary.json input.odometer with used = false, and no odometer update is applied (the
    solution equals the GPS-only run)."""
    co, folder, runs = car
    rf = folder / "car_log_only.toml"
    rf.write_text(co.RUN.format(variant="log_only", odometer_log='odometer = "odometer.csv"', filter_extra=""))
    res = recorded.run_logs(rf, gps_outages=[co.OUTAGE])
    s = res.summary["input"]["odometer"]
    assert s["used"] is False and s["rows"] == len(pd.read_csv(folder / "odometer.csv"))
    assert "odo" not in res.innovations.sensor.unique()
    np.testing.assert_array_equal(res.frames["aided"].lat_deg.to_numpy(), runs["none"].frames["aided"].lat_deg.to_numpy())
