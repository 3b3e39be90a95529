"""Why are the real drive's GPS innovations time-correlated? (issue 23, rtkexplorer_drive0708)

    IRSFUSION_SHARED=/path/to/shared python benchmarks/drive_innov_diag.py [--cases base,toff,...] [--protocol]
    python benchmarks/drive_innov_diag.py --list

Each case is the run file with one candidate cause modelled (a filter option or a run-file value:
the IMU-GPS time offset applied or as a state, the antenna lever arm as states or scanned, the
boresight states with NHC, scale-factor / misalignment / Gauss-Markov bias states). For each it runs
the drive without outages and prints the GPS position / velocity NIS (3 dof; the summary's mean, gated
fixes included, and the accepted fixes' alone, with the number rejected and the gate-health resets), the
innovations' lag-1 autocorrelation per axis in NED and in the body-horizontal frame (along-track,
cross-track, from the filter's yaw at the fix) and vertical, and with ``--protocol`` the author's
outage protocol's end-of-outage horizontal errors (examples/rtkexplorer_protocol.py; the README's
real-log table: ZUPT + NHC 2.75 / 3.38 / 6.93 m, ZUPT only 6.00 / 7.41 / 15.2 m, smoothed 0.098 /
0.109 / 0.194 m). ``--regress`` also prints, for the base case, the innovations against speed, yaw
rate and longitudinal acceleration (from the GPS velocities), their autocorrelation function and the
RTK fix-type changes.

Lag-1 autocorrelation: r1 = sum(x_k x_{k+1}) / sum(x_k^2) over consecutive accepted fixes (0.25 s
apart at 4 Hz) of the mean-removed innovation (Mehra 1970: an optimal filter's innovations are white).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "examples"))
sys.path.insert(0, str(HERE))

POS = ("north_m", "east_m", "down_m")
VEL = ("vn_mps", "ve_mps", "vd_mps")


def _f(rf, **kw):
    return dataclasses.replace(rf, filter=dataclasses.replace(rf.filter, **kw))


def _gps(rf, **kw):
    return dataclasses.replace(rf, gps=dataclasses.replace(rf.gps, **kw))


def _imu(rf, **kw):
    return dataclasses.replace(rf, imu=dataclasses.replace(rf.imu, **kw))


def _lever(dx=0.0, dy=0.0, dz=0.0):
    def f(rf):
        la = tuple(float(a) + d for a, d in zip(rf.gps.lever_arm_m, (dx, dy, dz)))
        return _gps(rf, lever_arm_m=la)
    return f


def _mount(rf):
    from irsfusion.measurements.mounting import MountingConfig

    import rtkexplorer_protocol as proto
    return _f(rf, mounting=MountingConfig(enabled=True, sd_deg=proto.MOUNT_SD_DEG))


def cases() -> dict:
    """name -> (description, run-file transform)."""
    c = {"base": ("the run file", lambda rf: rf)}
    for ms in (-100, -50, -29, -25, 25, 50, 78, 100):
        c[f"gpslag{ms:+d}"] = (f"[gps] time_offset_s {ms / 1000:+.3f} s (the fixes' tags moved)",
                               lambda rf, s=ms / 1000: _gps(rf, time_offset_s=s))
    for ms in (-78, -50):
        c[f"imulag{ms:+d}"] = (f"[imu] time_offset_s {ms / 1000:+.3f} s (the IMU's stamps moved; the fixes and the "
                               f"reference, the same fixes, stay on one time base)",
                               lambda rf, s=ms / 1000: _imu(rf, time_offset_s=s))
    c["toff_state"] = ("[filter] gps_time_offset_states (sd 0.1 s)", lambda rf: _f(rf, gps_time_offset_states=True))
    c["lever_state"] = ("[filter] gps_lever_arm_states (sd 0.5 m)",
                        lambda rf: _f(rf, gps_lever_arm_states=True, gps_lever_arm_sd_m=0.5))
    for ax, i in (("x", 0), ("y", 1), ("z", 2)):
        for d in (-0.5, 0.5):
            c[f"lever_{ax}{d:+.1f}"] = (f"lever arm {ax} {d:+.1f} m", _lever(*[d if j == i else 0.0 for j in range(3)]))
    c["mount"] = ("[filter.mounting] boresight states (NHC on)", lambda rf: _nhc(_mount(rf)))
    c["nhc"] = ("NHC on (the ZUPT + NHC variant)", lambda rf: _nhc(rf))
    c["vt_interval"] = ("[gps] velocity_timing = \"interval\" (causal: 1.5 v_k - 0.5 v_k-1)",
                        lambda rf: _gps(rf, velocity_timing="interval"))
    c["vt_centred"] = ("[gps] velocity_timing = \"interval_centred\" ((v_k + v_k+1) / 2)",
                       lambda rf: _gps(rf, velocity_timing="interval_centred"))
    c["sd_log"] = ("[gps] sd = \"auto\": the fixes' own sd columns (1 cm; velocity 3-8 cm/s)", lambda rf: _gps(rf, sd="auto"))
    c["novel"] = ("[filter] gps_velocity = false (the log's velocity is the positions' backward difference)",
                  lambda rf: _f(rf, gps_velocity=False))
    c["scale"] = ("[filter] scale_factor_states, prior 1 % (gyro and accelerometer; consumer MEMS)",
                  lambda rf: _spec(_f(rf, scale_factor_states=True), gyro_scale_ppm=1e4, accel_scale_ppm=1e4))
    c["misalign"] = ("[filter] misalignment_states, prior 10 mrad per off-diagonal",
                     lambda rf: _spec(_f(rf, misalignment_states=True), gyro_misalign_urad=1e4, accel_misalign_urad=1e4))
    c["bias_gm"] = ("[filter] bias_gm_states", lambda rf: _f(rf, bias_gm_states=True))
    return c


def _spec(rf, **kw):
    return dataclasses.replace(rf, imu_spec=dataclasses.replace(rf.imu_spec, **kw))


def _nhc(rf):
    return _f(rf, nhc=dataclasses.replace(rf.filter.nhc, enabled=True))


def lag1(x) -> float:
    x = np.asarray(x, float) - np.mean(x)
    return float(np.sum(x[1:] * x[:-1]) / np.sum(x * x))


def acf(x, lags) -> list[float]:
    x = np.asarray(x, float) - np.mean(x)
    v = np.sum(x * x)
    return [float(np.sum(x[m:] * x[:-m]) / v) for m in lags]


def gps_innov(res):
    """(t, pos innov (n, 3), pos S diag, vel innov, vel S diag, yaw rad at t) of the accepted fixes."""
    inn = res.frames["innovations"]
    aided = res.frames["aided"]
    out = {}
    for sensor, cols in (("gps_pos", POS), ("gps_vel", VEL)):
        a = inn[inn.sensor == sensor]
        g = a[a.accepted.astype(bool)]
        out[sensor] = (g.t_s.to_numpy(), g[[f"innov_{c}" for c in cols]].to_numpy(),
                       g[[f"sd_innov_{c}" for c in cols]].to_numpy(), g.nis.to_numpy())
        out[sensor + "_all"] = (float(a.nis.mean()), int((~a.accepted.astype(bool)).sum()), len(a))
    yaw = np.unwrap(np.radians(aided.yaw_deg.to_numpy()))
    return out, (aided.t_s.to_numpy(), yaw)


def body_h(t, nu, yawtab):
    """along-track / cross-track / down of NED innovations nu (n, 3) (body-horizontal: rotated by the yaw)."""
    psi = np.interp(t, *yawtab)
    c, s = np.cos(psi), np.sin(psi)
    return np.column_stack([c * nu[:, 0] + s * nu[:, 1], -s * nu[:, 0] + c * nu[:, 1], nu[:, 2]])


def metrics(res) -> dict:
    out, yawtab = gps_innov(res)
    m = {}
    for sensor in ("gps_pos", "gps_vel"):
        t, nu, sd, nis = out[sensor]
        m[f"{sensor}_nis"] = out[sensor + "_all"][0]  # the summary's nis_<sensor>_mean: gated fixes included
        m[f"{sensor}_nis_acc"] = float(np.mean(nis))
        m[f"{sensor}_rejected"] = out[sensor + "_all"][1:]
        m[f"{sensor}_r1_ned"] = [lag1(nu[:, i]) for i in range(3)]
        b = body_h(t, nu, yawtab)
        m[f"{sensor}_r1_body"] = [lag1(b[:, i]) for i in range(2)]
        m[f"{sensor}_rms_body"] = [float(np.sqrt(np.mean(b[:, i] ** 2))) for i in range(3)]
    lag = res.summary.get("gps_lag") or {}
    m["gps_lag_s"] = lag.get("estimate_s")
    m["resets"] = res.summary["aided"].get("resets")
    m["extra"] = {k: res.summary[k] for k in ("gps_time_offset", "mounting", "gps_lever_arm") if k in res.summary}
    return m


def regress(res, rf):
    """The base run's innovations against the motion, their ACF and the RTK fix type."""
    import pandas as pd

    out, yawtab = gps_innov(res)
    g = pd.read_csv(rf.gps_path)
    tg = g.t.to_numpy() + rf.gps.time_offset_s
    vh = g[["vN", "vE"]].to_numpy()
    speed = np.hypot(vh[:, 0], vh[:, 1])
    course = np.unwrap(np.arctan2(vh[:, 1], vh[:, 0]))
    # central differences over the fix intervals (0.25 s): yaw rate from the filter's yaw, longitudinal acceleration
    # as the GPS velocity change along the course
    dvdt = np.gradient(vh, tg, axis=0)
    along_acc = (dvdt[:, 0] * np.cos(course) + dvdt[:, 1] * np.sin(course))
    t_yaw, yaw = yawtab
    yawrate = np.gradient(yaw, t_yaw)
    print("\ninnovations (accepted fixes, moving > 3 m/s) against the motion; correlation coefficients")
    for sensor in ("gps_pos", "gps_vel"):
        t, nu, sd, nis = out[sensor]
        b = body_h(t, nu, yawtab)
        sp = np.interp(t, tg, speed)
        yr = np.interp(t, t_yaw, yawrate)
        la = np.interp(t, tg, along_acc)
        mv = sp > 3.0
        for i, name in enumerate(("along", "cross", "down")):
            x = b[mv, i]
            cs = [float(np.corrcoef(x, q[mv])[0, 1]) for q in (sp, yr, la, sp * yr)]
            print(f"  {sensor} {name:5s}: rms {np.sqrt(np.mean(x ** 2)):.4f}  corr speed {cs[0]:+.2f}  yaw rate {cs[1]:+.2f}  "
                  f"long. acc {cs[2]:+.2f}  lateral acc (v r) {cs[3]:+.2f}")
            # the least-squares slope on the lateral acceleration v r (m per m/s^2), the size a lever arm / boresight / lag
            a = sp[mv] * yr[mv]
            k = float(np.dot(x - x.mean(), a - a.mean()) / np.dot(a - a.mean(), a - a.mean()))
            kl = float(np.dot(x - x.mean(), la[mv] - la[mv].mean()) / np.dot(la[mv] - la[mv].mean(), la[mv] - la[mv].mean()))
            print(f"      slope on v r {k:+.4f} per m/s^2; on the long. acc {kl:+.4f} per m/s^2")
        lags = (1, 2, 4, 8, 20, 40, 80)
        for i, name in enumerate(("along", "cross", "down")):
            print(f"  {sensor} {name:5s} ACF at {', '.join(f'{m / 4:g}' for m in lags)} s: "
                  + " ".join(f"{r:+.2f}" for r in acf(b[:, i], lags)))
    from irsfusion.sensors.gps_velocity_timing import velocity_lag_from_positions

    lat, lon = np.radians(g.lat.to_numpy()), np.radians(g.lon.to_numpy())
    a_e = 6378137.0  # WGS-84; a local tangent plane over the 9-min drive (Groves 2013 Eq. 2.119, flat-earth form)
    ned = np.column_stack([(lat - lat[0]) * a_e, (lon - lon[0]) * a_e * np.cos(lat[0]), -(g.h_msl - g.h_msl.iloc[0])])
    lag = velocity_lag_from_positions(tg, ned, g[["vN", "vE", "vD"]].to_numpy())
    print(f"\nthe log's velocities against its positions' central differences: late by {lag[0] * 1e3:.1f} ms "
          f"(sd {lag[1] * 1e3:.1f} ms, {lag[2]} fixes); half the fix interval: {np.median(np.diff(tg)) * 500:.1f} ms")
    # a velocity-dependent latency: the same lag by speed band
    sp_k = np.hypot(g.vN.to_numpy(), g.vE.to_numpy())
    for lo, hi in ((3.0, 8.0), (8.0, 14.0), (14.0, 40.0)):
        sel = (sp_k >= lo) & (sp_k < hi)
        idx = np.flatnonzero(sel)
        runs = np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)
        lags = [velocity_lag_from_positions(tg[r], ned[r], g[["vN", "vE", "vD"]].to_numpy()[r]) for r in runs if len(r) >= 12]
        lags = [x for x in lags if x is not None]
        if lags:
            w = np.array([1.0 / x[1] ** 2 for x in lags])
            tau = float(np.sum(w * np.array([x[0] for x in lags])) / w.sum())
            print(f"  speed {lo:g}-{hi:g} m/s: velocity lag {tau * 1e3:.1f} ms (sd {1e3 / np.sqrt(w.sum()):.1f} ms, "
                  f"{sum(x[2] for x in lags)} fixes)")
    vibration(res, rf, out, yawtab)
    # fix type: innovations at fix-float switches
    q = g.Q.to_numpy()
    sw = np.flatnonzero(np.diff(q) != 0)
    print(f"\nRTK solution type Q: {', '.join(f'{v}: {np.sum(q == v)}' for v in np.unique(q))} epochs; "
          f"{len(sw)} switches at t = {', '.join(f'{tg[i + 1] - tg[0]:.1f}' for i in sw[:20])} s after the first fix")
    t, nu, sd, nis = out["gps_pos"]
    qq = np.interp(t, tg, q)
    for v in np.unique(q):
        sel = np.abs(qq - v) < 1e-9
        if sel.sum() > 2:
            print(f"  Q = {v}: {sel.sum()} accepted fixes, position NIS {np.mean(nis[sel]):.2f}, "
                  f"horizontal innovation rms {np.sqrt(np.mean(nu[sel, :2] ** 2)):.4f} m")


def vibration(res, rf, out, yawtab):
    """Whether the innovations' size follows the vibration: the normalized squared innovation of each fix
    against the variance of the gyro and accelerometer samples over the second before it (the statistic an
    adaptive Q in the spirit of Mohamed & Schwarz 1999 would scale Q by). Spearman rank correlations (robust to
    the heavy tails of both)."""
    import pandas as pd

    imu = pd.read_csv(rf.imu_path)
    ti = imu.t.to_numpy() + rf.imu.time_offset_s
    gyr = imu[["gyro_x", "gyro_y", "gyro_z"]].to_numpy()
    acc = imu[["accel_x", "accel_y", "accel_z"]].to_numpy()
    # running sums for the 1-s window variances (sum over axes of each axis' variance)
    def win_var(x, t):
        c1 = np.vstack([np.zeros(3), np.cumsum(x, axis=0)])
        c2 = np.vstack([np.zeros(3), np.cumsum(x * x, axis=0)])
        hi = np.searchsorted(ti, t)
        lo = np.searchsorted(ti, t - 1.0)
        n = np.maximum(hi - lo, 1)[:, None]
        m = (c1[hi] - c1[lo]) / n
        return np.sum((c2[hi] - c2[lo]) / n - m * m, axis=1)

    def rank(x):
        return np.argsort(np.argsort(x)).astype(float)

    print("\n  innovations' size against the vibration over the last second (Spearman, fixes moving > 3 m/s):")
    for sensor in ("gps_pos", "gps_vel"):
        t, nu, sd, nis = out[sensor]
        gv, av = win_var(gyr, t), win_var(acc, t)
        aided = res.frames["aided"]
        sp = np.hypot(np.interp(t, aided.t_s, aided.vn_mps), np.interp(t, aided.t_s, aided.ve_mps))
        mv = sp > 3.0
        k = np.sum((nu / sd) ** 2, axis=1)[mv]
        rg = np.corrcoef(rank(k), rank(gv[mv]))[0, 1]
        ra = np.corrcoef(rank(k), rank(av[mv]))[0, 1]
        rs = np.corrcoef(rank(gv[mv]), rank(sp[mv]))[0, 1]
        print(f"  {sensor}: NIS vs gyro variance {rg:+.2f}, vs accelerometer variance {ra:+.2f} "
              f"(gyro variance vs speed {rs:+.2f})")


def protocol(rf) -> dict:
    import drive_gm_state as dg
    import rtkexplorer_protocol as proto

    summ, res = {}, {}
    for name, v in proto.variants(rf):
        if name in ("ZUPT+NHC", "ZUPT"):
            _, _, s, sm = dg._protocol_one(proto, v, name, summ)
            h = s["hor_err_end_m"]
            sh = np.array([o["hor_err_end_m"] for o in sm])
            res[name] = (h["mean"], h["rms"], h["max"], sh.mean(), float(np.sqrt(np.mean(sh ** 2))), sh.max())
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="base", help="comma-separated case names (--list); a&b: both")
    ap.add_argument("--list", action="store_true")
    ap.add_argument("--protocol", action="store_true", help="also the outage protocol (ZUPT + NHC, ZUPT only)")
    ap.add_argument("--regress", action="store_true", help="each case's innovations against the motion")
    ap.add_argument("--gps-sd", default="", help="sigma_h_m,sigma_v_m,sigma_vel_mps replacing the GPS spec's white sigmas "
                                                "in every case (e.g. tune's matched 0.42,0.016,0.048)")
    ap.add_argument("--gps-every", type=int, default=1, help="keep every K-th GNSS fix only (4 Hz -> 4 / K Hz; the "
                                                              "decimated log written to a temporary file; scored on truth.csv)")
    args = ap.parse_args(argv)
    if args.gps_every < 1:
        ap.error(f"--gps-every must be >= 1, got {args.gps_every}")
    cs = cases()
    if args.list:
        for k, (d, _) in cs.items():
            print(f"{k:14s} {d}")
        return 0
    from irsfusion import recorded

    import rtkexplorer_protocol as proto

    rf0 = recorded.load_runfile(proto.RUNFILE)
    if args.gps_sd:
        h, v, vel = (float(x) for x in args.gps_sd.split(","))
        rf0 = dataclasses.replace(rf0, gps_spec=dataclasses.replace(rf0.gps_spec, sigma_h_m=h, sigma_v_m=v, sigma_vel_mps=vel))
    tmpdir = None  # the decimated GNSS log of --gps-every, removed when main returns
    if args.gps_every > 1:
        import tempfile

        tmpdir = tempfile.TemporaryDirectory(prefix="drive_gps_every_")
        lines = Path(rf0.gps_path).read_text().splitlines()
        tmp = Path(tmpdir.name) / Path(rf0.gps_path).name
        tmp.write_text("\n".join([lines[0]] + lines[1::args.gps_every]) + "\n")
        rf0 = dataclasses.replace(rf0, gps_path=tmp)
    for name in args.cases.split(","):
        c0 = time.process_time()
        rf, descs = rf0, []
        for part in name.split("&"):  # "a&b": both candidates modelled
            d, tf = cs[part]
            rf, descs = tf(rf), descs + [d]
        desc = "; ".join(descs)
        res = recorded.run_logs(rf, output_rate_hz=10.0)
        m = metrics(res)
        line = (f"{name:12s} NIS pos {m['gps_pos_nis']:.2f} vel {m['gps_vel_nis']:.2f} (accepted only {m['gps_pos_nis_acc']:.2f} / "
                f"{m['gps_vel_nis_acc']:.2f}; rejected {m['gps_pos_rejected'][0]} / {m['gps_vel_rejected'][0]} of "
                f"{m['gps_pos_rejected'][1]}; resets {m['resets']}) | r1 pos N/E/D "
                + "/".join(f"{r:.3f}" for r in m["gps_pos_r1_ned"]) + " along/cross "
                + "/".join(f"{r:.3f}" for r in m["gps_pos_r1_body"]) + " | vel N/E/D "
                + "/".join(f"{r:.3f}" for r in m["gps_vel_r1_ned"]) + " along/cross "
                + "/".join(f"{r:.3f}" for r in m["gps_vel_r1_body"])
                + " | pos rms along/cross/down " + "/".join(f"{r:.4f}" for r in m["gps_pos_rms_body"]))
        if args.protocol:
            p = protocol(rf)
            for k, v in p.items():
                line += f"\n{'':12s} {k}: end of outage {v[0]:.2f} / {v[1]:.2f} / {v[2]:.2f} m; smoothed {v[3]:.3f} / {v[4]:.3f} / {v[5]:.3f} m"
        print(line + f"\n{'':12s} ({desc}; lag estimator {m['gps_lag_s']}; {m['extra']}; CPU {time.process_time() - c0:.1f} s)",
              flush=True)
        if args.regress:
            regress(res, rf)
    if tmpdir is not None:
        tmpdir.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
