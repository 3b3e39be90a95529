"""Fault tolerance of the aided filter (issue 17, filter side): gate health and recovery
(measurements/recovery.py), implausible GPS accuracy reports, GPS latency.

The matrix: on the simulated short flight (scenarios/short.toml cut to 250 s, no outage) and on
the demo log (examples/make_demo_log.py cut to 330 s), one fault each; for each the reset is
reported and the aided position and velocity error stays within 3 filter sigma from a stated
time after the reset (the time the filter is consistent with GPS again) to the end, and the GPS
gate accepts the last 30 s (no case ends rejecting). Measured recovery times (last sample
outside 3 sigma minus the last reset) are in the README (fault-tolerance section); the bounds
here are those times rounded up with margin. Clean data: no reset, results bit for bit those of
a filter without the recovery.
"""

from __future__ import annotations

import dataclasses
import math
import shutil

import numpy as np
import pandas as pd
import pytest

from irsfusion import errors, evaluation, navigator
from irsfusion.pipeline import filter_config
from irsfusion.scenario import load_scenario
from irsfusion.simulate import simulate
from irsfusion.units import DEG

FAULT_T = 120.0  # s, simulated flight: the fault, in the climb


@pytest.fixture(scope="module")
def flight():
    sc = load_scenario("scenarios/short.toml")
    s = sc.segments  # hold 30 s, takeoff roll, rotate, climb 60 s, 25-deg turn 60 s
    segs = (dataclasses.replace(s[0], duration_s=30.0), s[1], s[2], dataclasses.replace(s[3], duration_s=60.0),
            dataclasses.replace(s[5], duration_s=60.0))
    sc = sc.replace(segments=segs, gps=dataclasses.replace(sc.gps, outages=()))
    sim = simulate(sc)
    cfg = filter_config(sc, None)
    setup = navigator.filter_setup(cfg, sim.specs.filter_imu, sim.specs.filter_gps, sim.specs.filter_baro)
    return sim, setup


def _run(sim, setup, nav0=None, dth=None, dv=None, gps=None, split=None):
    tr = sim.truth
    dth = sim.imu.dtheta if dth is None else dth
    dv = sim.imu.dv if dv is None else dv
    gps = sim.gps if gps is None else gps
    nav0 = sim.nav0() if nav0 is None else nav0
    lever = sim.scenario.gps.lever_arm_m
    st = navigator.aided_start(tr.t, dth, dv, sim.dt, nav0, setup)
    bounds = [0, len(sim.dt)] if split is None else [0, split, len(sim.dt)]
    navs, sds, inns = [], [], []
    for a, b in zip(bounds[:-1], bounds[1:]):
        t = tr.t[a:b + 1]
        g, ba = navigator.measurements_in(gps, t), navigator.measurements_in(sim.baro, t)
        nav, sd, _, inn, _, st = navigator.run_aided_chunk(t, dth[a:b], dv[a:b], sim.dt[a:b], st, setup,
                                                           g.reset_index(drop=True), ba.reset_index(drop=True), lever,
                                                           True, final=b == len(sim.dt))
        navs.append(nav if a == 0 else nav[1:])
        sds.append(sd if a == 0 else sd[1:])
        inns.append(inn)
    nav, sd, inn = np.concatenate(navs), np.concatenate(sds), pd.concat(inns, ignore_index=True)
    e = evaluation.model_errors(nav, tr.nav_state(np.arange(len(tr.t))), setup.model, setup.layout.ints)
    return nav, sd, e, inn, st


def _consistent_after(t, e, sd, t0):
    """From t0 on, the position and velocity errors are within 3 filter sigma but for the
    excursions of a consistent filter: at most 3 % of the samples of each component outside
    (0.27 % expected of a Gaussian, time-correlated errors come in runs), none beyond 5 sigma."""
    r = np.abs(e[t >= t0, :6]) / sd[t >= t0, :6]
    return len(r) > 0 and bool(np.all(np.mean(r > 3.0, axis=0) <= 0.03) and r.max() <= 5.0)


def recovery_time(t, e, sd, t_ref, step=1.0):
    """Seconds after t_ref (the last reset, or the fault) from which :func:`_consistent_after`
    holds (None: never)."""
    for t0 in np.arange(t_ref, t[-1] - 30.0, step):
        if _consistent_after(t, e, sd, t0):
            return float(t0 - t_ref)
    return None


def _gate_ok_at_end(inn, t_end, span=30.0):
    g = inn[(inn.sensor == "gps_pos") & (inn.t_s > t_end - span)]
    return len(g) > 0 and g.accepted.mean() >= 0.9


def test_clean_flight_no_reset_bit_identical(flight):
    """Clean data: no reset, and the solution equals the filter without the recovery bit for bit."""
    sim, setup = flight
    nav, sd, e, inn, st = _run(sim, setup)
    assert st.resets == ()
    off = dataclasses.replace(setup, cfg=dataclasses.replace(setup.cfg, reset=dataclasses.replace(
        setup.cfg.reset, enabled=False)))
    nav2, sd2, _, _, _ = _run(sim, off)
    assert np.array_equal(nav, nav2) and np.array_equal(sd, sd2)
    assert _consistent_after(sim.truth.t, e, sd, 0.0)


def test_clean_short_scenario_no_reset():
    """The whole short scenario (with its 60-s GPS outage: no streak spans an outage)."""
    from irsfusion.pipeline import run_compare

    res = run_compare(load_scenario("scenarios/short.toml"), created="x")
    assert res.summary["aided"]["resets"] == 0
    assert res.aided.resets == ()


def _inject(sim, setup, case):
    tr = sim.truth
    dth, dv, gps, nav0 = sim.imu.dtheta.copy(), sim.imu.dv.copy(), sim.gps.copy(), sim.nav0()
    k = int(np.searchsorted(tr.t, FAULT_T))
    if case == "gyro_spike_1deg":
        dth[k, 0] += 1.0 * DEG
    elif case == "accel_spike_1mps":
        dv[k, 0] += 1.0
    elif case == "false_roll_5radps_2s":
        n2 = int(round(2.0 / sim.dt[0]))
        dth[k:k + n2, 0] += 5.0 * sim.dt[k:k + n2]
    elif case == "position_10km":
        nav0 = errors.inject_error(nav0, np.r_[10000.0, np.zeros(setup.layout.n - 1)], setup.model, setup.layout.ints)
    elif case == "heading_30deg":
        dx = np.zeros(setup.layout.n)
        dx[setup.layout.ATT.start + 2] = 30.0 * DEG
        nav0 = errors.inject_error(nav0, dx, setup.model, setup.layout.ints)
    return nav0, dth, dv, gps


# case -> (sensor of the (first) GPS reset, seconds after the last reset by which the error is
# consistent again (recovery_time)). Measured: gyro 0 s, accel 2 s, roll 13 s, position 0 s,
# heading 0 s (the resets 9, 6, 5, 6 and 11 s after the fault / the takeoff at 30 s).
MATRIX = {
    "gyro_spike_1deg": ("gps_vel", 10.0),
    "accel_spike_1mps": ("gps_vel", 25.0),
    "false_roll_5radps_2s": ("gps_pos", 25.0),
    "position_10km": ("gps_pos", 5.0),
    "heading_30deg": ("gps_pos", 60.0),
}


@pytest.mark.parametrize("case", list(MATRIX))
def test_fault_matrix_simulated(flight, case):
    sim, setup = flight
    nav0, dth, dv, gps = _inject(sim, setup, case)
    nav, sd, e, inn, st = _run(sim, setup, nav0, dth, dv, gps)
    sensor, within = MATRIX[case]
    assert st.resets, "the fault must be reported as a reset"
    gps_resets = [r for r in st.resets if r[1].startswith("gps")]
    assert gps_resets[0][1] == sensor
    t_last_reset = max(r[0] for r in gps_resets)
    rec = recovery_time(sim.truth.t, e, sd, t_last_reset)
    assert rec is not None and rec <= within, (case, st.resets, rec)
    assert _gate_ok_at_end(inn, sim.truth.t[-1])
    if case not in ("position_10km", "heading_30deg"):
        assert gps_resets[0][0] > FAULT_T  # nothing before the fault
    # the reset moved the states to the measurement: its covariance is the measurement's
    assert gps_resets[0][8] < 10.0


def test_baro_step_with_healthy_gps_resets_the_baro_bias(flight):
    """A 200-m step of the baro at 120 s while GPS is healthy: every baro reading is rejected
    from then on; after ``baro_after_s`` (5 s) of rejection the baro bias is reset at the next
    GPS epoch (measured: at 126 s) and every later reading is accepted, the height consistent.
    (Before the fix the compiled GPS epoch skipped the gate-health step whenever GPS itself was
    quiet, so the baro stayed rejected to the end.)"""
    sim, setup = flight
    tr = sim.truth
    baro = sim.baro.copy()
    col = [c for c in baro.columns if c != "t_s"][0]
    baro.loc[baro["t_s"] > FAULT_T, col] += 200.0
    st0 = navigator.aided_start(tr.t, sim.imu.dtheta, sim.imu.dv, sim.dt, sim.nav0(), setup)
    nav, sd, _, inn, _, st = navigator.run_aided_chunk(tr.t, sim.imu.dtheta, sim.imu.dv, sim.dt, st0, setup, sim.gps,
                                                       baro, sim.scenario.gps.lever_arm_m, True, final=True)
    resets = [r for r in st.resets if r[1] == "baro"]
    assert len(resets) == 1 and FAULT_T + 5.0 <= resets[0][0] <= FAULT_T + 7.0, st.resets
    assert not [r for r in st.resets if r[1] != "baro"]
    b = inn[inn["sensor"] == "baro"]
    assert b[b["t_s"] > resets[0][0] + 0.5]["accepted"].all()
    assert not b[(b["t_s"] > FAULT_T + 0.05) & (b["t_s"] < resets[0][0])]["accepted"].any()
    e = evaluation.model_errors(nav, tr.nav_state(np.arange(len(tr.t))), setup.model, setup.layout.ints)
    late = tr.t > resets[0][0] + 10.0
    assert np.max(np.abs(e[late, 2]) / sd[late, 2]) < 4.0  # height (dr_D) within its sigma


@pytest.mark.parametrize("case", ["position_10km", "gps_jump_200m", "false_roll_5radps_2s", "gyro_spike_1deg", "accel_spike_1mps", "heading_30deg"])
def test_wander_frame_recovers_as_the_ned_filter(flight, case):
    """The gate-health recovery in the wander-azimuth filter (measurements.recovery with the wander
    frame's shift Theta_w dr = (J K_w dr_h, 0) for the psi attitude at a position reset, the INS
    velocity turned to NED for the course difference, the TRIAD re-levelling with the fix's NED
    vectors turned into the wander axes): the same resets at the same epochs as the NED filter,
    and the same solution after them (measured: 10-km start error reset at 6 s, the two solutions
    6.7 cm apart just after the reset, 1 mm at the end; a GPS that jumps 200 m north at 120 s and
    stays: reset at 126 s, 8e-5 m apart; a false 10-rad roll: the same POS+VEL+YAW+ATT reset at
    127 s re-levelled by TRIAD in both frames, 3.7 mm apart at most, 5e-5 m and 3.4e-9 rad at the
    end; gyro / accelerometer spikes and a 30-deg heading error: < 0.12 mm, < 1.5e-9 rad at the end)."""
    from irsfusion import earth, wander

    sim, setup = flight
    if case != "gps_jump_200m":
        nav0, dth, dv, gps = _inject(sim, setup, case)
    else:
        nav0, dth, dv, gps = sim.nav0(), sim.imu.dtheta, sim.imu.dv, sim.gps.copy()
        gps.loc[gps["t_s"] > FAULT_T, "lat_deg"] += 200.0 / 111.1e3
    tr = sim.truth
    out = {}
    for fr in ("ned", "wander"):
        su = navigator.filter_setup(setup.cfg, sim.specs.filter_imu, sim.specs.filter_gps, sim.specs.filter_baro, frame=fr)
        n0 = nav0 if fr == "ned" else wander.from_ned(nav0, 0.0)
        st = navigator.aided_start(tr.t, dth, dv, sim.dt, n0, su)
        nav, _, _, inn, _, st = navigator.run_aided_chunk(tr.t, dth, dv, sim.dt, st, su, gps, sim.baro,
                                                          sim.scenario.gps.lever_arm_m, True, final=True)
        out[fr] = (nav if fr == "ned" else wander.to_ned(nav)[0], st.resets, inn)
    (a, ra, ia), (b, rb, ib) = out["ned"], out["wander"]
    assert [r[:3] for r in ra] == [r[:3] for r in rb] and len(ra) == (3 if case == "false_roll_5radps_2s" else 1)
    dn, de, _ = earth.local_ned_offset(a[:, 0], a[:, 1], a[:, 2], b[:, 0], b[:, 1], b[:, 2])
    d = np.hypot(dn, de)
    from _navdiff import att_diff
    # the 10-km reset's second-order terms leave 1e-6 rad (measured 9.9e-7); the others < 3.5e-9
    assert att_diff(a[-10:], b[-10:]).max() < (2e-6 if case == "position_10km" else 1e-8)
    assert d.max() < 0.2 and d[-1] < 0.01
    assert _gate_ok_at_end(ib, tr.t[-1])


def test_reset_streamed_equals_whole(flight):
    """A reset inside a chunked run: the rejection streak is carried in the aided state."""
    sim, setup = flight
    nav0, dth, dv, gps = _inject(sim, setup, "position_10km")
    whole = _run(sim, setup, nav0, dth, dv, gps)
    split = _run(sim, setup, nav0, dth, dv, gps, split=int(3.5 / sim.dt[0]))  # inside the streak (reset at 6 s)
    assert whole[4].resets == split[4].resets and len(whole[4].resets) == 1
    assert np.array_equal(whole[0], split[0])


def test_no_reset_when_disabled_keeps_rejecting(flight):
    """Without the recovery the 10-km case rejects GPS to the end (what issue 17 reported)."""
    sim, setup = flight
    off = dataclasses.replace(setup, cfg=dataclasses.replace(setup.cfg, reset=dataclasses.replace(
        setup.cfg.reset, enabled=False)))
    nav0, dth, dv, gps = _inject(sim, setup, "position_10km")
    _, _, _, inn, st = _run(sim, off, nav0, dth, dv, gps)
    assert st.resets == () and not _gate_ok_at_end(inn, sim.truth.t[-1])


def test_gps_lag_estimate_simulated(flight):
    """Tags 0.5 s late: the regression on the free-inertial acceleration changes finds the lag
    (measured 0.489 s, sd 0.057 s on this 250-s flight); on time: -0.011 s."""
    from irsfusion.measurements.recovery import gps_lag_estimate
    from irsfusion.strapdown import run_free

    sim, setup = flight
    nav = run_free(sim.nav0(), sim.imu.dtheta, sim.imu.dv, sim.dt)
    g = sim.gps.copy()
    g["t_s"] = g["t_s"] + 0.5
    tau, n, sd = gps_lag_estimate(sim.truth.t, nav[:, 3:6], g)
    assert abs(tau - 0.5) < 3.0 * sd and n > 100 and sd < 0.1
    tau0, _, sd0 = gps_lag_estimate(sim.truth.t, nav[:, 3:6], sim.gps)
    assert abs(tau0) < 3.0 * sd0


def test_implausible_sd_mask():
    from irsfusion.measurements.gps import implausible_sd

    g = pd.DataFrame({"t_s": np.arange(7.0), "sd_north_m": [3.0, 9999.0, 99.99, 0.0, -1.0, 1e9, np.nan],
                      "sd_east_m": 3.0, "sd_down_m": 5.0})
    assert implausible_sd(g, 100.0).tolist() == [False, True, True, True, True, True, True]
    assert not implausible_sd(g.drop(columns=["sd_north_m"]), 100.0).any()


# ---- the demo log -------------------------------------------------------------------------------

DEMO_END_S = 330.0  # hold 180 s, takeoff, rotate, climb: enough for a fault at 250 s and recovery
DEMO_FAULT_T = 250.0


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    sys.path.insert(0, str(root / "examples"))
    try:
        import make_demo_log
    finally:
        sys.path.pop(0)
    d = tmp_path_factory.mktemp("demo")
    make_demo_log.make(d / "full")
    shutil.copy(d / "full" / "demo_run.toml", d / "demo_run.toml")
    for name in ("imu", "gps", "baro", "truth"):
        df = pd.read_csv(d / "full" / f"{name}.csv")
        df[df.t_s <= DEMO_END_S].to_csv(d / f"{name}.csv", index=False, float_format="%.17g")
    return d


def _demo_case(demo, tmp_path, imu=None, gps=None, toml_extra=None, initial=None):
    """A copy of the (cut) demo log with the IMU / GPS tables changed by the callables given."""
    from irsfusion.recorded import run_logs

    for name in ("imu", "gps", "baro", "truth"):
        shutil.copy(demo / f"{name}.csv", tmp_path / f"{name}.csv")
    for name, f in (("imu", imu), ("gps", gps)):
        if f is not None:
            df = pd.read_csv(tmp_path / f"{name}.csv")
            out = f(df)  # changes df in place or returns the new table
            df = df if out is None else out
            df.to_csv(tmp_path / f"{name}.csv", index=False, float_format="%.17g")
    text = (demo / "demo_run.toml").read_text()
    for old, new in (toml_extra or {}).items():
        assert old in text
        text = text.replace(old, new)
    (tmp_path / "run.toml").write_text(text)
    return run_logs(tmp_path / "run.toml", created="x")


def _demo_recovery(res, t_ref):
    """(recovery time after t_ref (:func:`recovery_time`), the aided summary) of a demo run."""
    a = res.frames["aided"]
    t = a.t_s.to_numpy()
    e = a[["err_north_m", "err_east_m", "err_down_m", "err_vn_mps", "err_ve_mps", "err_vd_mps"]].to_numpy()
    sd = a[["sd_north_m", "sd_east_m", "sd_down_m", "sd_vn_mps", "sd_ve_mps", "sd_vd_mps"]].to_numpy()
    ok = np.isfinite(e).all(axis=1)
    return recovery_time(t[ok], e[ok], sd[ok], t_ref), res.summary["aided"]


def test_demo_clean_no_reset(demo, tmp_path):
    res = _demo_case(demo, tmp_path)
    assert res.summary["aided"]["resets"] == 0 and "resets" not in res.frames
    assert res.summary["input"]["gps"]["implausible_sd"] == 0
    lag = res.summary["gps_lag"]  # 330 s hold, takeoff and climb: too few acceleration changes to say
    assert lag is None or lag["warning"] is None


def _row(df, t):
    return int(np.searchsorted(df.t_s.to_numpy(), t))


def _add(col, value, t0, t1=None):
    """A change of the IMU table: ``value`` added to ``col`` on the row at t0 (t1 None) or on
    the rows in (t0, t1]."""
    def f(df):
        t = df.t_s.to_numpy()
        sel = (np.arange(len(df)) == np.searchsorted(t, t0)) if t1 is None else (t > t0) & (t <= t1)
        df[col] = df[col] + np.where(sel, value, 0.0)
    return f


# case -> (IMU change, seconds after the last reset by which it is consistent again); the sensor
# y axis is the body x (roll) axis, 100 Hz. Measured: gyro 11 s, accel 0 s, roll 0 s (resets 9, 5
# and 5 s after the fault).
DEMO_MATRIX = {
    "gyro_spike_1deg": (_add("dtheta_y_rad", 1.0 * DEG, DEMO_FAULT_T), 30.0),
    "accel_spike_1mps": (_add("dv_y_mps", 1.0, DEMO_FAULT_T), 30.0),
    "false_roll_5radps_2s": (_add("dtheta_y_rad", 5.0 * 0.01, DEMO_FAULT_T, DEMO_FAULT_T + 2.0), 40.0),
}


@pytest.mark.parametrize("case", list(DEMO_MATRIX))
def test_fault_matrix_demo_imu(demo, tmp_path, case):
    """IMU faults in the recorded increments (sensor y axis = body x, the roll axis)."""
    f, within = DEMO_MATRIX[case]
    res = _demo_case(demo, tmp_path, imu=f)
    a = res.summary["aided"]
    br = res.summary["input"]["imu"].get("bridged") or {}
    if a["resets"] == 0:
        # the IMU side caught the fault first: a single-sample outlier detected at its line and
        # bridged (recorded.imugaps), so the filter never had to reset
        assert br.get("outliers_range", 0) + br.get("outliers_gnss", 0) >= 1, (case, br)
        t_ref = DEMO_FAULT_T
    else:
        assert "resets" in res.frames
        t_ref = max(r["t_s"] for r in a["reset_list"] if r["sensor"].startswith("gps"))
        assert t_ref > DEMO_FAULT_T
    rec, _ = _demo_recovery(res, t_ref)
    assert rec is not None and rec <= within, (case, a["reset_list"], br, rec)
    assert _gate_ok_at_end(res.frames["innovations"], DEMO_END_S)


def test_demo_initial_position_10km(demo, tmp_path):
    """A given [initial] position 10 km north of the truth: reset at the GPS timeout."""
    tr = pd.read_csv(demo / "truth.csv")
    r = tr.iloc[0]
    lat = r.lat_deg + math.degrees(10000.0 / 6378137.0)
    res = _demo_case(demo, tmp_path, toml_extra={"[initial]\n": f"[initial]\nt_s = {float(r.t_s)!r}\nlat_deg = {float(lat)!r}\n"
                                                 f"lon_deg = {float(r.lon_deg)!r}\nalt_m = {float(r.alt_m)!r}\n"})
    a = res.summary["aided"]
    assert a["reset_list"][0]["sensor"] == "gps_pos" and a["reset_list"][0]["d_pos_m"] > 9000.0
    rec, _ = _demo_recovery(res, a["reset_list"][0]["t_s"])
    assert rec is not None and rec <= 5.0, (a["reset_list"], rec)
    assert _gate_ok_at_end(res.frames["innovations"], DEMO_END_S)


# given heading error (deg), its claimed sd (deg; None: the run file's default 2 deg) -> seconds
# after the heading reset by which the errors are consistent again. Measured: the test fires at
# 37 s (30 deg) and 109 s (2 deg), both in the hold; from the reset on, recovery_time 0 s, and the
# east velocity and the yaw inside 3 sigma at every sample (at most 2.2 and 2.6 sigma; 2.6, 2.8).
DEMO_HEADING = {"30deg_sd2": (30.0, None, 15.0), "2deg_sd0.133": (2.0, 2.0 / 15.0, 20.0)}


@pytest.mark.parametrize("case", list(DEMO_HEADING))
def test_demo_heading_off(demo, tmp_path, case):
    """A given heading 15 of its sigmas off (gyrocompassing off): 30 deg with the default 2-deg
    sd, and 2 deg claimed to 0.133 deg (the same mismatch in the small-angle range: the
    linearization is not the cause). On the demo's navigation-grade IMU the filter gyrocompasses
    during the 180-s hold, so the GPS gate never rejects for long; its yaw corrections outgrow
    their variance and the heading test (recovery.heading_check) inflates the horizontal
    navigation covariance in the hold. From a stated time after that the east velocity and the
    yaw are within 3 sigma at every sample, the position and velocity consistent (the matrix's
    criterion), the heading error below 0.05 deg over the last 30 s of the climb, no GPS reset,
    the gate accepting at the end. Without the test the east velocity left 3 sigma (3.8 at most) in the climb."""
    off, sd, within = DEMO_HEADING[case]
    tr = pd.read_csv(demo / "truth.csv")
    yaw = float(tr.yaw_deg.iloc[0])
    extra = {"gyrocompass = true": "gyrocompass = false", "# heading_deg = 56.0": f"heading_deg = {yaw + off!r}"}
    if sd is not None:
        extra["# heading_sd_deg = 2.0"] = f"heading_sd_deg = {sd!r}"
    res = _demo_case(demo, tmp_path, toml_extra=extra)
    assert res.summary["alignment"]["error_vs_truth_deg"][2] == pytest.approx(off, abs=0.01)
    a = res.summary["aided"]
    heading = [r for r in a["reset_list"] if r["sensor"] == "heading"]
    assert heading and all(r["sensor"] == "heading" for r in a["reset_list"]), a["reset_list"]
    t_ref = heading[-1]["t_s"]
    assert t_ref < 180.0  # in the hold
    rec, _ = _demo_recovery(res, t_ref)
    assert rec is not None and rec <= within, (a["reset_list"], rec)
    f = res.frames["aided"]
    after = f[f.t_s >= t_ref + within]
    assert np.all(np.abs(after.err_ve_mps) <= 3.0 * after.sd_ve_mps)
    assert np.all(np.abs(after.err_yaw_deg) <= 3.0 * after.sd_yaw_deg)
    pos = f[["err_north_m", "err_east_m", "err_down_m"]].to_numpy()
    assert np.all(np.abs(pos) <= 3.0 * f[["sd_north_m", "sd_east_m", "sd_down_m"]].to_numpy())
    assert np.all(np.abs(f[f.t_s >= DEMO_END_S - 30.0].err_yaw_deg) < 0.05)  # the climb's acceleration shows it
    assert _gate_ok_at_end(res.frames["innovations"], DEMO_END_S)


def test_demo_heading_check_off(demo, tmp_path):
    """``[filter.reset] heading_check_sigma = 0`` switches the test off: the 30-deg case of
    :func:`test_demo_heading_off` then has no reset and its east velocity error leaves 3 sigma in
    the climb (measured 3.8 at most, what the test repairs)."""
    tr = pd.read_csv(demo / "truth.csv")
    res = _demo_case(demo, tmp_path, toml_extra={
        "gyrocompass = true": "gyrocompass = false", "# heading_deg = 56.0": f"heading_deg = {float(tr.yaw_deg.iloc[0]) + 30.0!r}",
        "baro_after_s = 5.0": "baro_after_s = 5.0\nheading_check_sigma = 0.0"})
    assert res.summary["aided"]["resets"] == 0
    f = res.frames["aided"]
    climb = f[f.t_s >= 200.0]
    assert np.max(np.abs(climb.err_ve_mps) / climb.sd_ve_mps) > 3.0


def test_demo_heading_streamed_equals_whole(demo, tmp_path):
    """The heading test's sum and variance are carried in the aided state: the 30-deg case
    streamed in 1500-row IMU chunks (the test fires at 37 s, row 3700) equals the whole run."""
    from irsfusion.recorded import run_logs

    tr = pd.read_csv(demo / "truth.csv")
    whole = _demo_case(demo, tmp_path, toml_extra={"gyrocompass = true": "gyrocompass = false",
                                                   "# heading_deg = 56.0": f"heading_deg = {float(tr.yaw_deg.iloc[0]) + 30.0!r}"})
    streamed = run_logs(tmp_path / "run.toml", created="x", chunksize=1500)
    assert whole.summary["aided"]["reset_list"] == streamed.summary["aided"]["reset_list"]
    assert whole.summary["aided"]["reset_list"][0]["sensor"] == "heading"
    assert np.array_equal(whole.frames["aided"].to_numpy(float), streamed.frames["aided"].to_numpy(float), equal_nan=True)


def test_heading_check_scalar():
    """The test's statistic on a filter of a random-constant yaw observed directly (white noise
    sd 1 deg, 1000 updates): consistent priors (the error drawn from the prior, 200 seeds) never
    fire it at 5 sigma; a prior 15 of its sigmas off fires it, and the inflation raises the yaw
    variance by C^2 / V (the other horizontal states too, the vertical left alone)."""
    from types import SimpleNamespace

    from irsfusion.measurements.recovery import HEADING_KEY, ResetConfig, Tracker, heading_check

    lay = SimpleNamespace(POS=slice(0, 3), VEL=slice(3, 6), ATT=slice(6, 9))
    cfg = ResetConfig()
    r = (1.0 * DEG) ** 2

    def run(e0, sd0, rng):
        P = np.eye(9) * 1e-4
        P[8, 8] = sd0 ** 2
        e = e0  # the true yaw error of the closed-loop solution
        tracker, resets = Tracker(), []
        for k in range(1000):
            z = e + rng.normal(0.0, math.sqrt(r))
            kg = P[8, 8] / (P[8, 8] + r)
            x = np.zeros(9)
            x[8] = kg * z
            Pn = P.copy()
            Pn[8, 8] = (1.0 - kg) * P[8, 8]
            state = tracker.s.get(HEADING_KEY, (0.0, 0.0, 0.0, 0))
            heading_check(tracker, cfg, resets, float(k), x, P[8, 8], Pn, lay)
            if resets:
                c, v = state[0] + x[8], state[1] + P[8, 8] - (1.0 - kg) * P[8, 8]
                assert Pn[8, 8] == pytest.approx((1.0 - kg) * P[8, 8] * c * c / v)
                assert Pn[0, 0] == pytest.approx(1e-4 * c * c / v) and Pn[2, 2] == 1e-4 and Pn[5, 5] == 1e-4
                return resets
            e -= x[8]
            P = Pn
        return resets

    rng = np.random.default_rng(17)
    sd0 = 2.0 * DEG
    assert all(not run(rng.normal(0.0, sd0), sd0, rng) for _ in range(200))
    fired = run(30.0 * DEG, sd0, rng)
    assert fired and fired[0][1] == "heading" and fired[0][2] == "HPOS+HVEL+ATT"


def test_heading_false_alarm_bound_holds_for_a_consistent_filter():
    """recovery.heading_false_alarm_bound against the statistic it bounds: a random constant
    (prior variance P0) observed in white noise r = P0 / q, the Kalman estimate's running
    correction sum C_k (= the estimate) against k sqrt(V_k), V_k = P0 - P_k, looked at every one
    of 3000 updates (V grows by a factor 142, ln 4.96), 4000 seeded trials. The fraction that
    crosses is below the approximation and above 0.5 of it (measured 0.65-0.69 at k = 2.5-3.5),
    and many times the one-look 2 Q(k) (the many looks are what it counts)."""
    from scipy import stats

    from irsfusion.measurements.recovery import heading_false_alarm_bound

    rng = np.random.default_rng(23)
    p0, q, n = 1.0, math.exp(-5.0), 3000
    r = p0 / q
    kk = np.arange(1, n + 1)
    pk = 1.0 / (1.0 / p0 + kk / r)  # P_k of the scalar filter (information form)
    vk = p0 - pk
    ratio = vk[-1] / vk[0]
    assert math.log(ratio) == pytest.approx(4.96, abs=0.01)
    zmax = []
    for _ in range(4):
        x = rng.normal(0.0, math.sqrt(p0), (1000, 1))
        z = x + rng.normal(0.0, math.sqrt(r), (1000, n))
        est = pk * np.cumsum(z, axis=1) / r  # the estimate after k updates, prior mean 0: C_k
        zmax.append(np.max(np.abs(est) / np.sqrt(vk), axis=1))
    zmax = np.concatenate(zmax)
    for k in (2.5, 3.0, 3.5):
        frac = float(np.mean(zmax > k))
        bound = heading_false_alarm_bound(k, ratio)
        assert 0.5 * bound < frac < bound, (k, frac, bound)
        assert frac > 10.0 * 2.0 * stats.norm.sf(k), (k, frac)
    with pytest.raises(ValueError, match="v_ratio"):
        heading_false_alarm_bound(5.0, 0.5)


def test_heading_inflation_creates_no_information():
    """The heading test's inflation only adds uncertainty: on a covariance whose horizontal
    channels are strongly correlated with states outside them (the vertical, biases, range-bias
    and clock states of the tight filter), P_after - P_before is positive semi-definite, the
    channels' block scaled by a^2 = C^2 / V and everything else kept. The former P <- D P D
    (D = a on the channels' rows) is not: D P D - P has a zero block beside non-zero
    correlations, so it is indefinite, and a sub-filter of the integrity bank so reset became
    more confident than the full filter (the false alert of seed 11263, docs/integrity.md)."""
    from types import SimpleNamespace

    from irsfusion.measurements.recovery import ResetConfig, Tracker, heading_check

    lay = SimpleNamespace(POS=slice(0, 3), VEL=slice(3, 6), ATT=slice(6, 9))
    rng = np.random.default_rng(5)
    g = rng.normal(size=(14, 14))
    g[9:, :9] = g[:9, :9][:5] * 3.0 + 0.1 * g[9:, :9]  # the outside states nearly copies of channel combinations
    P = g @ g.T * 1e-2
    Pn = P.copy()
    x = np.zeros(14)
    x[8] = 10.0 * math.sqrt(P[8, 8])  # a yaw correction of 10 sigma of its variance: the test fires
    resets = []
    heading_check(Tracker(), ResetConfig(), resets, 1.0, x, 2.0 * P[8, 8], Pn, lay)
    assert resets and resets[0][1] == "heading"
    a2 = x[8] ** 2 / P[8, 8]
    ix = [0, 1, 3, 4, 6, 7, 8]
    np.testing.assert_allclose(Pn[np.ix_(ix, ix)], a2 * P[np.ix_(ix, ix)], rtol=1e-12)
    rest = np.setdiff1d(np.arange(14), ix)
    assert np.array_equal(Pn[rest], P[rest]) and np.array_equal(Pn[:, rest], P[:, rest])
    assert np.linalg.eigvalsh(Pn - P).min() > -1e-12 * np.abs(P).max()
    d = np.ones(14)
    d[ix] = math.sqrt(a2)
    assert np.linalg.eigvalsh(d[:, None] * P * d[None, :] - P).min() < -1e-3 * np.abs(P).max()  # the old step's


@pytest.mark.parametrize("bad", [9999.0, 1e9])
def test_demo_sd_placeholder_first_fix(demo, tmp_path, bad):
    """An implausible accuracy report on the first fix: the fix is missing (counted), the initial
    position sd does not come from it, and the run equals the run without that fix."""
    def f(df):
        df.loc[0, ["sd_north_m", "sd_east_m", "sd_down_m"]] = bad

    res = _demo_case(demo, tmp_path, gps=f)
    gi = res.summary["input"]["gps"]
    assert gi["implausible_sd"] == 1 and gi["implausible_sd_first_t_s"][0] == pytest.approx(1.0)
    assert res.summary["initial"]["filter_init_sd"]["init_pos_sd_m"] < 10.0
    assert res.summary["aided"]["resets"] == 0
    def drop_first(df):
        return df.iloc[1:]

    ref = _demo_case(demo, tmp_path, gps=drop_first)
    assert np.array_equal(res.frames["aided"].to_numpy(float), ref.frames["aided"].to_numpy(float), equal_nan=True)


def test_demo_gps_latency(demo, tmp_path):
    """GPS tags 0.5 s late on the whole 600-s demo log: a warning with the estimate and the key;
    with [gps] time_offset_s = -0.5 no warning and a consistent solution."""
    full = demo / "full"

    def late(df):
        df["t_s"] = df["t_s"] + 0.5

    res = _demo_case(full, tmp_path, gps=late)
    lag = res.summary["gps_lag"]
    assert lag is not None and lag["warning"] is not None and "[gps] time_offset_s = -0." in lag["warning"]
    assert abs(lag["estimate_s"] - 0.5) < 3.0 * lag["sd_s"]
    fixed = _demo_case(full, tmp_path, gps=late, toml_extra={"time_offset_s = 0.0\nsd": "time_offset_s = -0.5\nsd"})
    assert fixed.summary["gps_lag"]["warning"] is None
    rec, a = _demo_recovery(fixed, 0.0)
    assert a["resets"] == 0 and rec is not None and rec <= 5.0
