"""The shared rtkexplorer drive's GPS velocities are the positions' backward differences (issue 23;
sensors/gps_velocity_timing.py, docs/tuning.md "The GPS velocity's timing"): skipped without the log."""

import dataclasses

import numpy as np
import pandas as pd
import pytest

from _repo import repo_root, shared_folder

DRIVE = shared_folder() / "data" / "rtkexplorer_drive0708"
pytestmark = pytest.mark.skipif(not (DRIVE / "imu.csv").is_file(),
                                reason=f"real log not present: {DRIVE} (set IRSFUSION_SHARED to the shared/ folder)")


def _gnss():
    g = pd.read_csv(DRIVE / "gnss.csv")
    lat, lon = np.radians(g.lat.to_numpy()), np.radians(g.lon.to_numpy())
    a_e = 6378137.0  # WGS-84 semi-major axis; a flat local frame over the 9-min drive (a few km: < 1e-3 relative)
    ned = np.column_stack([(lat - lat[0]) * a_e, (lon - lon[0]) * a_e * np.cos(lat[0]), -(g.h_msl - g.h_msl.iloc[0])])
    return g, ned


def test_the_drive_velocities_are_late_by_half_the_fix_interval():
    """GIVEN the drive's 4-Hz fixes WHEN their velocities are compared with their positions' central
    differences THEN they are late by half the interval, 125 ms (measured 127.7 ms, sd 0.6 ms, over 2195
    fixes): within 5 ms; and they equal the backward differences (p_k - p_{k-1}) / dt to 5 cm/s RMS on the
    move (measured 3.7 / 3.2 cm/s N / E, the lat / lon rounding to 1e-7 deg, 1.1 cm, over 0.25 s), against
    0.19-0.22 m/s for the forward differences."""
    from irsfusion.sensors.gps_velocity_timing import velocity_lag_from_positions

    g, ned = _gnss()
    t = g.t.to_numpy()
    v = g[["vN", "vE", "vD"]].to_numpy()
    tau, sd, n = velocity_lag_from_positions(t, ned, v)
    dt = float(np.median(np.diff(t)))
    assert dt == pytest.approx(0.25) and n > 2000
    assert abs(tau - dt / 2) < 0.005 and sd < 0.002, (tau, sd)
    back = np.diff(ned, axis=0) / np.diff(t)[:, None]
    moving = np.hypot(v[1:, 0], v[1:, 1]) > 3.0
    assert np.sqrt(np.mean((back - v[1:])[moving, :2] ** 2, axis=0)).max() < 0.05
    assert np.sqrt(np.mean((back - v[:-1])[moving, :2] ** 2, axis=0)).min() > 0.15


def _lateral_correlation(res):
    """Correlation of the cross-track GPS velocity innovation with the lateral acceleration v r (moving
    > 3 m/s; yaw and its rate from the filter's output rows, speed from the fixes)."""
    inn, aided = res.frames["innovations"], res.frames["aided"]
    gv = inn[(inn.sensor == "gps_vel") & inn.accepted.astype(bool)]
    t = gv.t_s.to_numpy()
    yaw = np.unwrap(np.radians(aided.yaw_deg.to_numpy()))
    psi = np.interp(t, aided.t_s.to_numpy(), yaw)
    r = np.interp(t, aided.t_s.to_numpy(), np.gradient(yaw, aided.t_s.to_numpy()))
    cross = -np.sin(psi) * gv.innov_vn_mps.to_numpy() + np.cos(psi) * gv.innov_ve_mps.to_numpy()
    sp = np.hypot(np.interp(t, aided.t_s, aided.vn_mps), np.interp(t, aided.t_s, aided.ve_mps))
    mv = sp > 3.0
    return float(np.corrcoef(cross[mv], (sp * r)[mv])[0, 1])


def test_velocity_timing_removes_the_innovations_lateral_acceleration_term():
    """GIVEN the run file (velocities as logged: late by dt / 2, so a turn's lateral acceleration a puts
    a dt / 2 innovation into the cross-track velocity update) WHEN [gps] velocity_timing = "interval"
    moves them onto their tags THEN the cross-track velocity innovation's correlation with the lateral
    acceleration falls from 0.80 (measured; > 0.7 asserted) to -0.19 (|r| < 0.3), summary.json's
    ``gps_velocity_timing`` warns as logged and not with the option, and the outage protocol's
    ZUPT-only end-of-outage RMS is not worse than the README's 7.41 m (measured 7.17 m)."""
    import sys

    from irsfusion import recorded

    sys.path.insert(0, str(repo_root() / "examples"))
    import rtkexplorer_protocol as proto

    rf = recorded.load_runfile(proto.RUNFILE)
    base = recorded.run_logs(rf, output_rate_hz=10.0)
    rft = dataclasses.replace(rf, gps=dataclasses.replace(rf.gps, velocity_timing="interval"))
    fixed = recorded.run_logs(rft, output_rate_hz=10.0)
    c0, c1 = _lateral_correlation(base), _lateral_correlation(fixed)
    assert c0 > 0.7 and abs(c1) < 0.3, (c0, c1)
    # summary.json: as logged the run warns naming the key (127.7 ms against the positions); with it the
    # velocities the filter takes are on time to 5.8 ms (the O(dt^2) rest of the extrapolation), no warning
    w0, w1 = base.summary["gps_velocity_timing"], fixed.summary["gps_velocity_timing"]
    assert abs(w0["lag_vs_positions_s"] - 0.125) < 0.005 and "velocity_timing" in w0["warning"]
    assert abs(w1["lag_vs_positions_s"]) < 0.01 and w1["warning"] is None
    v = dict(proto.variants(rft))["ZUPT"]  # the protocol's ZUPT-only variant of the run file with the option
    gps = pd.read_csv(v.gps_path, usecols=["t"])
    wins = proto.outage_windows(float(gps.t.iloc[0]), float(gps.t.iloc[-1]))
    t0 = recorded.run_logs(v, aided=False).summary["initial"]["t_s"]
    res = recorded.run_logs(v, gps_outages=[(s - t0, d) for s, d in wins])
    rms = res.summary["outage_summary"]["hor_err_end_m"]["rms"]
    assert rms <= 7.41, rms
