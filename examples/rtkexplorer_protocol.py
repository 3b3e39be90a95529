"""The author's protocol on the real car log rtkexplorer_drive0708 (rtklibexplorer GNSS_IMU,
src/GNSS_IMU.py "simulated coast intervals"): GNSS withheld for 15 s, the first outage 40 s after
the first GNSS epoch, then every 45 s (15 s coasting, 30 s with GNSS: "delay between coasts is
twice length of coast"), the last ending by 30 s before the last GNSS epoch. Scored: the
horizontal error at the end of each outage (the last withheld RTK fix before GNSS returns)
against that fix: mean, RMS, max, with and without ZUPT and NHC; with ``--smooth`` also the
RTS-smoothed solution's (``irsfusion run --smooth``) at the same epochs; with ``--mounting`` also
the NHC variants with the IMU-to-vehicle boresight states (``[filter.mounting]``, prior 0, sd
MOUNT_SD_DEG; measurements/mounting.py), their boresight estimates printed below the table;
``--runfile`` another run file of the drive; ``--imu-spec`` / ``--gps-spec`` / ``--filter-toml`` replace the run file's specs and [filter.zupt]
keys (e.g. by ``irsfusion tune``'s imu_tuned.toml, gps_tuned.toml and filter_tuned.toml).

    IRSFUSION_SHARED=/path/to/shared PYTHONPATH=fusion python examples/rtkexplorer_protocol.py [--csv out.csv] [--smooth] [--mounting]

(without IRSFUSION_SHARED the data are looked up in shared/ beside the checkout).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

import pandas as pd

from irsfusion import recorded

HERE = Path(__file__).resolve().parent
RUNFILE = HERE / "rtkexplorer_drive0708.toml"
START_S, END_BEFORE_S, COAST_S, PERIOD_S = 40.0, 30.0, 15.0, 45.0  # drive_config.py start/end_coast, coast_len
MOUNT_SD_DEG = (2.0, 3.0, 3.0)  # the boresight prior's 1-sigma, roll / pitch / yaw (the roll is unobservable)


def outage_windows(gps_t0: float, gps_t1: float) -> list[tuple[float, float]]:
    """Absolute (start, duration) of the author's coasting intervals."""
    out, s = [], gps_t0 + START_S
    while s + COAST_S <= gps_t1 - END_BEFORE_S:
        out.append((s, COAST_S))
        s += PERIOD_S
    return out


def variants(rf, mounting=False):
    z, n = rf.filter.zupt, rf.filter.nhc
    cases = (("ZUPT+NHC", True, True), ("ZUPT", True, False), ("NHC", False, True), ("neither", False, False))
    for name, zon, non in cases:
        f = dataclasses.replace(rf.filter, zupt=dataclasses.replace(z, enabled=zon), nhc=dataclasses.replace(n, enabled=non))
        yield name, dataclasses.replace(rf, filter=f)
    if mounting:
        from irsfusion.measurements.mounting import MountingConfig

        m = MountingConfig(enabled=True, sd_deg=MOUNT_SD_DEG)
        for name, zon, non in cases:
            if non:
                f = dataclasses.replace(rf.filter, zupt=dataclasses.replace(z, enabled=zon),
                                        nhc=dataclasses.replace(n, enabled=True), mounting=m)
                yield name + "+mount", dataclasses.replace(rf, filter=f)


def run_protocol(runfile=RUNFILE, names=None, smooth=False, mounting=False, summaries=None, imu_spec=None, gps_spec=None,
                 filter_toml=None):
    """[(variant, outage_stats rows, outage_summary, smoothed_outage_stats rows or None)] of the
    protocol; names: the variants to run; smooth: also the RTS-smoothed solution; mounting: also
    the NHC variants with the boresight states; summaries: a dict that receives each variant's
    summary.json; imu_spec / gps_spec: spec files replacing the run file's (e.g. the tuned ones of
    ``irsfusion tune``); filter_toml: a [filter.zupt] fragment replacing the run file's keys (tune's
    filter_tuned.toml; the variants still switch ZUPT on and off)."""
    rf = recorded.load_runfile(runfile)
    if imu_spec is not None:
        from irsfusion.sensors.imu import load_imu_spec

        rf = dataclasses.replace(rf, imu_spec=load_imu_spec(str(imu_spec), None, "--imu-spec"))
    if gps_spec is not None:
        from irsfusion.sensors.gps import load_gps_spec

        rf = dataclasses.replace(rf, gps_spec=load_gps_spec(str(gps_spec), None, "--gps-spec"))
    if filter_toml is not None:
        from irsfusion.tuning import apply_filter_fragment

        rf = apply_filter_fragment(rf, filter_toml)
    gps = pd.read_csv(rf.gps_path, usecols=["t"])
    wins = outage_windows(float(gps.t.iloc[0]), float(gps.t.iloc[-1]))
    t0 = recorded.run_logs(rf, aided=False).summary["initial"]["t_s"]
    rel = [(s - t0, d) for s, d in wins]
    out = []
    for name, v in variants(rf, mounting):
        if names is None or name in names:
            if smooth:
                with tempfile.TemporaryDirectory() as tmp:
                    res = recorded.run_logs(v, gps_outages=rel, smooth_dir=Path(tmp))
                sm = [dict(o, hor_err_max_in_m=_max_inside(res.frames["smoothed"], w),
                           forward_hor_err_max_in_m=_max_inside(res.frames["aided"], w))
                      for o, w in zip(res.summary["smoothed_outage_stats"], wins)]
            else:
                res, sm = recorded.run_logs(v, gps_outages=rel), None
            s = res.summary
            if summaries is not None:
                summaries[name] = s
            out.append((name, s["outage_stats"], s["outage_summary"], sm))
    return out


def _max_inside(frame, win):
    """The largest horizontal error of a solution table (aided.csv / smoothed.csv rows) inside
    the outage window (absolute start, duration)."""
    if hasattr(frame, "build"):  # smoothed.csv: an outputs.LazyTable
        frame = frame.build(frame.rows)
    t = frame.t_s.to_numpy()
    inside = (t > win[0]) & (t < win[0] + win[1])
    h = np.hypot(frame.err_north_m.to_numpy()[inside], frame.err_east_m.to_numpy()[inside])
    return float(np.nanmax(h)) if np.isfinite(h).any() else math.nan  # rows outside the truth: NaN


def _stats(x):
    x = np.asarray(x, float)
    return float(x.mean()), float(np.sqrt(np.mean(x * x))), float(x.max())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runfile", type=Path, default=RUNFILE,
                    help="the drive's run file (default rtkexplorer_drive0708.toml)")
    ap.add_argument("--csv", type=Path, help="write the per-outage errors here")
    ap.add_argument("--smooth", action="store_true", help="also score the RTS-smoothed solution")
    ap.add_argument("--mounting", action="store_true", help="also the NHC variants with the boresight states")
    ap.add_argument("--imu-spec", type=Path, help="IMU spec file replacing the run file's (e.g. tuned/imu_tuned.toml)")
    ap.add_argument("--gps-spec", type=Path, help="GPS spec file replacing the run file's (e.g. tuned/gps_tuned.toml)")
    ap.add_argument("--filter-toml", type=Path,
                    help="[filter.zupt] fragment replacing the run file's keys (e.g. tuned/filter_tuned.toml)")
    args = ap.parse_args(argv)
    summaries = {}
    res = run_protocol(runfile=args.runfile, smooth=args.smooth, mounting=args.mounting, summaries=summaries, imu_spec=args.imu_spec,
                       gps_spec=args.gps_spec, filter_toml=args.filter_toml)
    rows = []
    print(f"{'variant':10s} {'n':>3s} {'mean m':>8s} {'RMS m':>8s} {'max m':>8s}" +
          ("   output rows, end: forward | smoothed; largest inside, mean / max: forward | smoothed (m)"
           if args.smooth else ""))
    for name, stats, summ, sm in res:
        h = summ["hor_err_end_m"]
        line = f"{name:10s} {summ['n']:3d} {h['mean']:8.3f} {h['rms']:8.3f} {h['max']:8.3f}"
        if sm is not None:
            line += "   {:.3f} / {:.3f} / {:.3f} | {:.3f} / {:.3f} / {:.3f}".format(
                *_stats([o["forward_hor_err_end_m"] for o in sm]), *_stats([o["hor_err_end_m"] for o in sm]))
            fi, si = _stats([o["forward_hor_err_max_in_m"] for o in sm]), _stats([o["hor_err_max_in_m"] for o in sm])
            line += f"   {fi[0]:.3f} / {fi[2]:.3f} | {si[0]:.3f} / {si[2]:.3f}"
        print(line)
        for i, o in enumerate(stats):
            rows.append({"variant": name, "start_s": o["start_s"], "start_after_nav_start_s": o["start_after_nav_start_s"],
                         "t_end_eval_s": o["t_end_eval_s"], "hor_err_end_m": o["hor_err_end_m"],
                         "ver_err_end_m": o["ver_err_end_m"], "reconverge_s": o["reconverge_s"],
                         "smoothed_hor_err_end_m": sm[i]["hor_err_end_m"] if sm is not None else math.nan,
                         "smoothed_hor_err_max_in_m": sm[i]["hor_err_max_in_m"] if sm is not None else math.nan})
    for name, s in summaries.items():
        if "mounting" in s:
            m = s["mounting"]
            print(f"{name}: boresight roll / pitch / yaw " + " / ".join(
                f"{e:+.3f} (sd {d:.3f})" for e, d in zip(m["estimated_deg"], m["sd_deg"])) + " deg")
    if args.csv:
        pd.DataFrame(rows).to_csv(args.csv, index=False)
    bad = [r for r in rows if not math.isfinite(r["hor_err_end_m"])]
    return 1 if bad or not rows else 0


if __name__ == "__main__":
    sys.exit(main())
