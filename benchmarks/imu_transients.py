"""The IMU transient detectors on real logs (recorded/imugaps.py, recorded/imucheck.py): the
screen's rate and the GNSS consistency statistic's distribution on real vibration.

    python benchmarks/imu_transients.py [SHARED_FOLDER]
    python benchmarks/imu_transients.py --car [FOLDER]     # the simulated vibrating car, every preset

For the rtkexplorer drive (the run file examples/rtkexplorer_drive0708.toml, loaded as
``irsfusion run`` loads it) and the rtkexplorer walk (imu_1730_sf.csv: Unix seconds, accel in g,
gyro rad/s, sensor axes; its RTKLIB solution gnss_1730_sf.pos as the GNSS velocity, its GPST
read as the IMU's time base, WALK_GNSS_OFFSET_S; read here directly, a full run of the walk is not part of this script) it prints:

* the samples replaced and kept by the detector itself (Bridger, default settings);
* the screen's rate: samples above 6, 8, 12 robust sigmas, per hour;
* the whitened residuals of the GNSS window fit (every 2 s): their sd and tail fractions
  against the Gaussian's, J / dof;
* Lambda / scale of the GNSS test for the N samples with the largest screen statistic (the real
  transients the test meets) and for N random samples, against the threshold lambda;
* Lambda / scale for +1 m/s and +1 deg spikes added at random samples (detection rate).
"""

from __future__ import annotations

import datetime
import math
import sys
from pathlib import Path

import numpy as np
import pandas as pd

G0 = 9.80665  # m/s^2 per g (the walk's accelerometer unit)
# The walk's IMU stamps are GPS seconds, not UTC, whatever the README's "Unix" says: with the
# .pos GPST read as Unix seconds the two logs span the same 134 s, and the window fit's J / dof
# is smallest (3.5; 86 at -1 s, 6 at +0.1 s, 100 at -18 s, the GPS - UTC leap seconds) with the
# GNSS stamps moved by WALK_GNSS_OFFSET_S (:func:`walk_offset_scan`).
WALK_GNSS_OFFSET_S = -0.1


def walk_frames(folder):
    """(imu rates DataFrame in our schema, gps DataFrame with velocity) of the walk on the IMU's
    time base (the .pos GPST calendar as seconds since 1970, plus WALK_GNSS_OFFSET_S)."""
    from irsfusion.columns import IMU_RATE_COLUMNS

    folder = Path(folder)
    d = np.loadtxt(folder / "imu_1730_sf.csv", delimiter=",")
    imu = pd.DataFrame({IMU_RATE_COLUMNS[0]: d[:, 0]})
    for i, c in enumerate(IMU_RATE_COLUMNS[1:4]):
        imu[c] = d[:, 4 + i]  # gyro, rad/s
    for i, c in enumerate(IMU_RATE_COLUMNS[4:7]):
        imu[c] = d[:, 1 + i] * G0  # accel, g -> m/s^2
    rows = [ln.split() for ln in (folder / "gnss_1730_sf.pos").read_text().splitlines() if ln and not ln.startswith("%")]
    epoch = datetime.datetime(1970, 1, 1, tzinfo=datetime.timezone.utc)
    t = [(datetime.datetime.strptime(r[0] + " " + r[1], "%Y/%m/%d %H:%M:%S.%f").replace(tzinfo=datetime.timezone.utc)
          - epoch).total_seconds() + WALK_GNSS_OFFSET_S for r in rows]
    a = np.array([[float(x) for x in r[2:]] for r in rows])
    gps = pd.DataFrame({"t_s": t, "lat_deg": a[:, 0], "lon_deg": a[:, 1], "alt_m": a[:, 2], "quality": a[:, 3],
                        "vn_mps": a[:, 13], "ve_mps": a[:, 14], "vd_mps": -a[:, 15],
                        "sd_vn_mps": a[:, 16], "sd_ve_mps": a[:, 17], "sd_vd_mps": a[:, 18]})
    return imu, gps


def walk_offset_scan(folder, offsets=(-1.0, -0.2, -0.15, -0.1, -0.05, 0.0, 0.1)):
    """J / dof (median over the windows) of the walk for GNSS stamps moved by each offset from
    WALK_GNSS_OFFSET_S: the time base check of the module."""
    import dataclasses

    from irsfusion.recorded import imucheck

    lg, gv, cfg = walk_inputs(folder)
    out = {}
    for off in offsets:
        g = dataclasses.replace(gv, t=gv.t + off - WALK_GNSS_OFFSET_S)
        _, ratio, _ = imucheck.whitened_residuals(lg.t, lg.dt, lg.dtheta, lg.dv, g, cfg.lever_arm_m, cfg.window_s,
                                                  cfg.bias_sd, 2.0)
        out[off] = float(np.median(ratio))
    return out


def walk_inputs(folder, spec="consumer"):
    """(ImuLog of the walk, GnssVelocity, GapConfig with the consumer preset's bias prior, no
    lever arm: 5 cm in the author's config) for the detector."""
    from irsfusion import logs
    from irsfusion.recorded import imucheck
    from irsfusion.recorded.imugaps import GapConfig
    from irsfusion.sensors.imu import load_imu_spec

    imu, gps = walk_frames(folder)
    lg = logs.imu_log_from_frame(imu, str(Path(folder) / "imu_1730_sf.csv"), 2.0, logs.AxesMapping(("x", "y", "z")),
                                 False, lines=np.arange(len(imu)) + 1)
    gv = imucheck.gnss_velocity(gps, 0.1)
    si = load_imu_spec(spec).si()
    cfg = GapConfig(gyro_arw=si.gyro_arw_rad_rt_s, accel_vrw=si.accel_vrw_mps_rt_s,
                    window_s=imucheck.window_halfwidth_s(gv.median_interval_s), bias_sd=imucheck.bias_prior_sd(si))
    return lg, gv, cfg


def drive_inputs(shared):
    """(ImuLog, GnssVelocity, GapConfig) of the drive as ``irsfusion run`` loads it."""
    import os

    from irsfusion.recorded.inputs import _gnss_for_check, gap_config, load_inputs
    from irsfusion.recorded.runfile import load_runfile

    os.environ.setdefault("IRSFUSION_SHARED", str(shared))
    root = Path(__file__).resolve().parents[1]
    rf = load_runfile(root / "examples" / "rtkexplorer_drive0708.toml")
    import dataclasses

    rf = dataclasses.replace(rf, imu=dataclasses.replace(rf.imu, outlier_mad=0.0))  # the raw samples
    inp = load_inputs(rf, None)
    gv = _gnss_for_check(rf, inp.gps)
    return inp.whole, gv, gap_config(rf, gv)


def detect(lg, gv, cfg):
    """The detector itself on a whole log: (bridged report, transients report)."""
    import dataclasses

    from irsfusion.recorded.imugaps import Bridger

    b = Bridger(dataclasses.replace(cfg, outlier_mad=12.0), gv)
    list(b.chunks([lg]))
    return b.report(), b.transients_report()


def statistics(lg, gv, cfg, n=200, seed=1):
    """The figures listed in the module docstring, as a dict."""
    from irsfusion.recorded import imucheck
    from irsfusion.recorded.imugaps import screen
    from scipy.stats import norm

    t, dt, dth, dv = lg.t, lg.dt, lg.dtheta, lg.dv
    h = float(lg.nominal_dt)
    hours = (t[-1] - t[0]) / 3600.0
    out = {"hours": hours, "rate_hz": 1.0 / h, "window_half_s": cfg.window_s}
    out["replaced"], out["kept"] = detect(lg, gv, cfg)
    import dataclasses

    _, stat = screen(dth / dt[:, None], dv / dt[:, None], h, dataclasses.replace(cfg, outlier_mad=1e-9))
    # a flagged sample is also the local peak: count the peaks above each level
    out["screen_per_h"] = {z: float(np.sum(screen(dth / dt[:, None], dv / dt[:, None], h,
                                                  dataclasses.replace(cfg, outlier_mad=z))[0]) / hours)
                           for z in (6.0, 8.0, 12.0)}
    r, ratio, _ = imucheck.whitened_residuals(t, dt, dth, dv, gv, cfg.lever_arm_m, cfg.window_s, cfg.bias_sd, 2.0)
    a = np.abs(r).ravel()
    out["residual_sd"] = [float(x) for x in r.std(axis=0)]
    out["residual_tail"] = {z: (float(np.mean(a > z)), float(2 * norm.sf(z))) for z in (2.0, 3.0, 4.0)}
    out["j_per_dof_median_max"] = (float(np.median(ratio)), float(ratio.max()))
    lam = imucheck.threshold(1.0 / h, cfg.outlier_pfa_per_h)
    out["lambda"] = lam
    edge = int(math.ceil(cfg.window_s / h)) + 2
    inner = np.arange(edge, len(t) - edge)
    rng = np.random.default_rng(seed)

    def test(k, a_th, a_v):
        """(Lambda / scale, replaced) of row k (nan, False: untestable)."""
        v = imucheck.glrt(t, dt, a_th, a_v, k, 0.5 * (a_th[k - 1] + a_th[k + 1]), 0.5 * (a_v[k - 1] + a_v[k + 1]),
                          gv, cfg.lever_arm_m, cfg.window_s, cfg.bias_sd)
        return (v.lam / v.scale, v.replace(lam)) if v.m else (np.nan, False)

    top = inner[np.argsort(stat[inner])[::-1][:n]]
    rand = rng.choice(inner, n, replace=False)
    for name, ks in (("top_screen", top), ("random", rand)):
        x = np.array([test(int(k), dth, dv) for k in ks])
        out[f"lambda_{name}"] = {"max": float(np.nanmax(x[:, 0])), "p99": float(np.nanpercentile(x[:, 0], 99)),
                                 "lambda_above_threshold": int(np.sum(x[:, 0] > lam)), "replaced": int(x[:, 1].sum()),
                                 "n": int(np.sum(np.isfinite(x[:, 0])))}
    for name, col, val in (("spike_accel_1mps", "dv", 1.0), ("spike_gyro_1deg", "dth", math.radians(1.0))):
        x = []
        for k in rng.choice(inner, max(n // 4, 10), replace=False):
            a_th, a_v = dth.copy(), dv.copy()
            (a_v if col == "dv" else a_th)[k, rng.integers(3)] += val
            x.append(test(int(k), a_th, a_v))
        x = np.array(x)
        out[name] = {"median_lambda": float(np.nanmedian(x[:, 0])), "caught": float(np.mean(x[:, 1]))}
    return out


def car_inputs(grade, rate, folder, short=False):
    """The car scenario (its road vibration on) with IMU preset ``grade`` at ``rate`` Hz, written
    as recorded logs into ``folder`` and loaded as ``irsfusion run`` loads them: (sim, Inputs).
    ``short``: 80 s (parked 20 s, away to 15 m/s, 30 s straight, the first 15-s turn)."""
    import dataclasses

    from irsfusion import recorded
    from irsfusion.recorded.inputs import load_inputs
    from irsfusion.recorded.runfile import load_runfile
    from irsfusion.scenario import load_scenario
    from irsfusion.simulate import simulate

    root = Path(__file__).resolve().parents[1]
    sc = load_scenario(root / "scenarios" / "car.toml")
    s = sc.segments
    segs = (dataclasses.replace(s[0], duration_s=20.0), s[1], s[2], s[3]) if short else s
    spec = root / "models" / f"{grade}.toml"
    sc = sc.replace(segments=segs, imu=dataclasses.replace(sc.imu, spec=str(spec), rate_hz=rate))
    sim = simulate(sc)
    folder = Path(folder)
    recorded.write_sim_logs(sim, folder, kfgins=False)
    tr = pd.read_csv(folder / "truth.csv").iloc[0]
    init = "\n".join(f"{c} = {float(tr[c])!r}" for c in ("t_s", "lat_deg", "lon_deg", "alt_m", "roll_deg",
                                                         "pitch_deg", "yaw_deg"))
    (folder / "run.toml").write_text(f"""name = "car"
[logs]
imu = "imu.csv"
gps = "gps.csv"
[imu]
spec = "{spec}"
[gps]
spec = "gps_sps"
lever_arm_m = {list(sc.gps.lever_arm_m)}
[initial]
{init}
vn_mps = 0.0
ve_mps = 0.0
vd_mps = 0.0
""")
    return sim, load_inputs(load_runfile(folder / "run.toml"), None)


def car_table(folder, grades=("navigation", "tactical", "automotive", "consumer", "thesis", "ideal"),
              rates=(10.0, 100.0, 200.0), n=20, seed=3):
    """Per preset and rate on the whole 405-s vibrating car: samples replaced, transients kept,
    and the detection rate of +1 m/s and +1 deg spikes at n random moving samples each."""
    from irsfusion.recorded import imucheck

    rows = []
    for g in grades:
        for r in rates:
            sim, inp = car_inputs(g, r, Path(folder) / f"{g}_{int(r)}")
            b, lg = inp.bridger, inp.whole
            t, dt, dth, dv = lg.t, lg.dt, lg.dtheta, lg.dv
            lam = b.lam
            rng = np.random.default_rng(seed)
            moving = np.flatnonzero((t > 130.0) & (t < t[-1] - 12.0))
            caught = {}
            for col, val in (("dv", 1.0), ("dth", math.radians(1.0))):
                c = 0
                for k in rng.choice(moving, n, replace=False):
                    a_th, a_v = dth.copy(), dv.copy()
                    (a_v if col == "dv" else a_th)[k, rng.integers(3)] += val
                    v = imucheck.glrt(t, dt, a_th, a_v, int(k), 0.5 * (a_th[k - 1] + a_th[k + 1]),
                                      0.5 * (a_v[k - 1] + a_v[k + 1]), b.gnss, b.cfg.lever_arm_m, b.cfg.window_s,
                                      b.cfg.bias_sd)
                    c += v.replace(lam)
                caught[col] = c / n
            k = b.transients_report()
            rows.append({"imu": g, "rate_hz": r, "replaced": b.report()["outliers_gnss"] + b.report()["outliers_range"],
                         "kept": k["count"], "kept_max_lambda": max([x for x in k["gnss_lambda"] if x is not None],
                                                                     default=None),
                         "accel_1mps_caught": caught["dv"], "gyro_1deg_caught": caught["dth"]})
    return pd.DataFrame(rows)


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from _repo import shared_folder

    if argv and argv[0] == "--car":  # the simulated table: python benchmarks/imu_transients.py --car FOLDER
        with pd.option_context("display.width", 200):
            print(car_table(argv[1] if len(argv) > 1 else "/tmp/imu_transients_car").to_string(index=False))
        return
    shared = Path(argv[0]) if argv else shared_folder()
    for name, get in (("rtkexplorer_drive0708", lambda: drive_inputs(shared)),
                      ("rtkexplorer_walk0827", lambda: walk_inputs(shared / "data" / "rtkexplorer_walk0827"))):
        if name.endswith("walk0827"):
            print("  walk time base: J/dof by GNSS offset", walk_offset_scan(shared / "data" / name))
        s = statistics(*get())
        print(f"== {name}: {s['hours'] * 60:.1f} min at {s['rate_hz']:.0f} Hz, window +-{s['window_half_s']:g} s")
        for k, v in s.items():
            if k not in ("hours", "rate_hz", "window_half_s"):
                print(f"  {k}: {v}")


if __name__ == "__main__":
    main()
