"""GPS velocity fixes that are the fix interval's mean (issue 23; sensors/gps_velocity_timing.py):
the lag measured from the log's own positions, and the velocities moved onto their tags."""

import numpy as np
import pytest

from irsfusion.sensors.gps_velocity_timing import recentre_interval_velocity, velocity_lag_from_positions

DT = 0.25  # a 4-Hz receiver, as the rtkexplorer drive


def _car(t):
    """An analytic car path (NED, m): speed 10 + 4 sin(0.2 t) m/s along a heading 0.3 sin(0.1 t) + 0.02 t
    (longitudinal accelerations up to 0.8 m/s^2, lateral up to about 4 m/s^2), integrated finely."""
    tf = np.arange(t[0] - 1.0, t[-1] + 1.0, 1e-3)
    spd = 10.0 + 4.0 * np.sin(0.2 * tf)
    psi = 0.3 * np.sin(0.1 * tf) + 0.02 * tf
    vf = np.column_stack([spd * np.cos(psi), spd * np.sin(psi), 0.1 * np.cos(0.3 * tf)])
    pf = np.cumsum(vf, axis=0) * 1e-3
    return np.column_stack([np.interp(t, tf, pf[:, i]) for i in range(3)]), \
        np.column_stack([np.interp(t, tf, vf[:, i]) for i in range(3)])


def _log(noise_m=0.01, seed=3, n=1200):
    """(t, noisy positions, their backward differences, the true velocity at the tags)."""
    t = 100.0 + DT * np.arange(n)
    p, v = _car(t)
    p = p + np.random.default_rng(seed).normal(0.0, noise_m, p.shape)  # RTK-fixed white noise
    vb = np.vstack([v[:1], np.diff(p, axis=0) / DT])  # the receiver's velocity: (p_k - p_{k-1}) / dt
    return t, p, vb, v


def test_lag_of_interval_velocities_is_half_the_interval():
    """GIVEN velocities that are the positions' backward differences WHEN the lag is measured against the
    positions' central differences THEN it is dt / 2 = 125 ms: within 5 ms (the
    central differences' O(dt^2 jerk) error, dt^2 / 6 times the jerk, is below 1 mm/s here); velocities at their
    tags (the truth plus 2 cm/s white noise) give 0 within 5 ms."""
    t, p, vb, v = _log()
    tau, sd, n = velocity_lag_from_positions(t, p, vb)
    assert n == len(t) - 2
    assert abs(tau - DT / 2) < 0.005, (tau, sd)
    vt = v + np.random.default_rng(4).normal(0.0, 0.02, v.shape)
    tau0, sd0, _ = velocity_lag_from_positions(t, p, vt)
    assert abs(tau0) < 0.005, (tau0, sd0)
    assert sd < 0.002 and sd0 < 0.002  # the 1200 fixes' turns and speed changes hold the lag to a ms


def test_recentred_velocity_exact_for_constant_acceleration():
    """GIVEN a constant acceleration (the midpoint rule is exact for a linear velocity) WHEN interval-mean
    velocities are moved onto their tags THEN both modes give v(t_k) to round-off, where the logged ones are
    late by dt / 2 (an error a dt / 2); the first fix (causal) and the last (centred) keep the logged value."""
    t = DT * np.arange(40)
    a, v0 = np.array([0.5, -1.2, 0.05]), np.array([3.0, 1.0, 0.0])
    p = v0 * t[:, None] + 0.5 * a * t[:, None] ** 2
    vb = np.vstack([v0, np.diff(p, axis=0) / DT])
    truth = v0 + a * t[:, None]
    assert np.allclose(vb[1:] - truth[1:], -a * DT / 2, atol=1e-12)
    for mode in ("interval", "interval_centred"):
        out, n_kept = recentre_interval_velocity(t, vb, mode)
        ok = np.ones(len(t), bool)
        ok[0] = False  # the first fix's interval is unknown in both modes
        if mode == "interval":
            ok[1] = False  # its previous interval is unknown
        else:
            ok[-1] = False
        assert np.allclose(out[ok], truth[ok], atol=1e-9), mode
        assert n_kept == int((~ok).sum())
        assert np.array_equal(out[~ok], vb[~ok])


def test_recentred_velocity_on_a_car_path_and_gaps():
    """GIVEN the car path with 1-cm position noise WHEN recentred THEN the part of the velocity error that
    follows the acceleration (its least-squares slope on the true acceleration, in s) goes from the logged
    velocities' -dt / 2 to 0 within 10 ms (what is left is the differenced white noise: 0.10 m/s for the
    causal form, whose weights 3/2, -2, 1/2 on the positions amplify it by sqrt(6.5) / sqrt(2), 0.028 m/s
    centred; so on a log whose position noise is white and large the causal form trades the lag for noise);
    a fix next to a gap (1.5 s) keeps its velocity; a mode not in the list is refused."""
    t, p, vb, v = _log()
    acc = np.gradient(v, t, axis=0)[2:-1, :2].ravel()

    def slope(vel):
        e = (vel - v)[2:-1, :2].ravel()
        return float(e @ acc / (acc @ acc))

    assert abs(slope(vb) + DT / 2) < 0.01
    for mode, noise in (("interval", 0.01 * np.sqrt(6.5) / DT), ("interval_centred", 0.01 * np.sqrt(2.0) / (2 * DT))):
        out, _ = recentre_interval_velocity(t, vb, mode)
        assert abs(slope(out)) < 0.01, mode
        e = np.sqrt(np.mean((out[2:-1, :2] - v[2:-1, :2]) ** 2))
        assert 0.8 * noise < e < 1.25 * noise, (mode, e, noise)  # 2 x 1200 samples: the RMS to about 2 %
    # the noise-free path: only the O(dt^2) terms remain, against the lag's a dt / 2
    tc = 100.0 + DT * np.arange(400)
    pc, vc = _car(tc)
    vbc = np.vstack([vc[:1], np.diff(pc, axis=0) / DT])
    out, _ = recentre_interval_velocity(tc, vbc, "interval")
    assert np.sqrt(np.mean((out[2:] - vc[2:]) ** 2)) < 0.05 * np.sqrt(np.mean((vbc[2:] - vc[2:]) ** 2))
    tg = t.copy()
    tg[600:] += 1.5  # a 1.75-s interval before fix 600
    out, n_kept = recentre_interval_velocity(tg, vb, "interval", max_gap_s=1.0)
    assert np.array_equal(out[[0, 1, 600, 601]], vb[[0, 1, 600, 601]]) and n_kept == 4
    with pytest.raises(ValueError, match="velocity_timing"):
        recentre_interval_velocity(t, vb, "middle")


def _ned(g):
    lat, lon = np.radians(g.lat_deg.to_numpy()), np.radians(g.lon_deg.to_numpy())
    a_e = 6378137.0  # WGS-84 semi-major axis; a flat local frame over the demo's 600 s (relative error < 1e-3)
    return np.column_stack([(lat - lat[0]) * a_e, (lon - lon[0]) * a_e * np.cos(lat[0]), -(g.alt_m - g.alt_m.iloc[0])])


def test_injected_interval_velocity_on_a_simulated_log_is_found_and_recovered(tmp_path):
    """GIVEN the demo flight's simulated logs (navigation IMU, 1-Hz SPS fixes with 0.1 m/s white velocity noise)
    with the velocities replaced by the interval means of the true velocity over [t_{k-1}, t_k] (the effect the
    drive shows, injected: 0.5 s late at 1 Hz; the same noise added) WHEN run as logged ("tag") and with
    velocity_timing = "interval" THEN (i) the log's positions alone find the lag, 0.5 s within 3 sds (the SPS
    positions' 2.5-m white noise through the central differences: sd about 0.03 s); (ii) as logged the filter
    follows the late fixes: its velocity error's slope on the true acceleration is about -0.5 s (measured -0.47)
    and its velocity error 0.7 m/s RMS; (iii) with the option the slope is 0 within 0.05 s, the velocity error
    within 2.5 x the clean log's (measured 0.020 against 0.0117 m/s: the causal form amplifies the fixes' white
    velocity noise by sqrt(1.5^2 + 0.5^2) = 1.58, and the O(dt^2 jerk) rest at 1 Hz), the horizontal RMS within
    1.3 x the clean log's (measured 2.98 / 2.56 m); summary.json's ``gps_velocity_timing`` is absent for the
    clean log, warns naming the key as logged, and is quiet with the option."""
    import dataclasses
    import sys
    from pathlib import Path

    import pandas as pd

    from _repo import repo_root
    from irsfusion import recorded
    from irsfusion.sensors.gps_velocity_timing import velocity_lag_from_positions

    sys.path.insert(0, str(repo_root() / "examples"))
    import make_demo_log

    make_demo_log.make(tmp_path, seed=1)
    g, tr = pd.read_csv(tmp_path / "gps.csv"), pd.read_csv(tmp_path / "truth.csv")
    tt, vt = tr.t_s.to_numpy(), tr[["vn_mps", "ve_mps", "vd_mps"]].to_numpy()
    tg = g.t_s.to_numpy()
    cols = ["vn_mps", "ve_mps", "vd_mps"]
    vtag = np.column_stack([np.interp(tg, tt, vt[:, i]) for i in range(3)])
    # the interval mean: the 100-Hz truth's trapezoid integral (its position) differenced over each fix interval
    cum = np.vstack([np.zeros(3), np.cumsum(0.5 * (vt[1:] + vt[:-1]) * np.diff(tt)[:, None], axis=0)])
    p = np.column_stack([np.interp(tg, tt, cum[:, i]) for i in range(3)])
    vint = vtag.copy()
    vint[1:] = np.diff(p, axis=0) / np.diff(tg)[:, None]
    gi = g.copy()
    gi[cols] = vint + (g[cols].to_numpy() - vtag)  # the simulation's own velocity noise kept
    gi.to_csv(tmp_path / "gps_interval.csv", index=False, float_format="%.12g")

    tau, sd, _ = velocity_lag_from_positions(tg, _ned(gi), gi[cols].to_numpy())
    assert abs(tau - 0.5) < 3 * sd and sd < 0.1, (tau, sd)
    tau0, sd0, _ = velocity_lag_from_positions(tg, _ned(g), g[cols].to_numpy())
    assert abs(tau0) < 3 * sd0, (tau0, sd0)

    acc = np.gradient(vt, tt, axis=0)
    rf = recorded.load_runfile(tmp_path / "demo_run.toml")

    def run(gps_file, mode):
        r = dataclasses.replace(rf, gps_path=Path(tmp_path / gps_file),
                                gps=dataclasses.replace(rf.gps, velocity_timing=mode))
        res = recorded.run_logs(r, output_rate_hz=10.0)
        ad = res.frames["aided"]
        e = ad[["err_vn_mps", "err_ve_mps", "err_vd_mps"]].to_numpy()
        a = np.column_stack([np.interp(ad.t_s, tt, acc[:, i]) for i in range(3)])
        return (float((e * a).sum() / (a * a).sum()), float(np.sqrt(np.mean(e[:, :2] ** 2))),
                float(np.sqrt(np.mean(ad.err_north_m ** 2 + ad.err_east_m ** 2))), res.summary.get("gps_velocity_timing"))

    clean = run("gps.csv", "tag")
    late = run("gps_interval.csv", "tag")
    fixed = run("gps_interval.csv", "interval")
    assert abs(clean[0]) < 0.05 and clean[3] is None  # summary.json: no key for a log without the effect
    assert "velocity_timing = \"interval\"" in late[3]["warning"]  # the run names the key to set
    assert fixed[3]["warning"] is None and abs(fixed[3]["lag_vs_positions_s"]) < 3 * fixed[3]["sd_s"] + 0.05
    assert -0.55 < late[0] < -0.35 and late[1] > 0.3, late
    assert abs(fixed[0]) < 0.05 and fixed[1] < 2.5 * clean[1] and fixed[2] < 1.3 * clean[2], (fixed, clean)
