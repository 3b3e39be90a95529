"""The real drive (rtkexplorer_drive0708) with and without a GNSS Gauss-Markov error state (issue 23):
the forward GPS NIS per axis against its band, and the outage protocol's forward and smoothed NEES
against theirs, with the end-of-outage accuracy (examples/rtkexplorer_protocol.py).

    IRSFUSION_SHARED=/path/to/shared python benchmarks/drive_gm_state.py [--gm-sigma-h-m 0.1 --gm-sigma-v-m 0.05 --gm-tau-s 10]
    python benchmarks/drive_gm_state.py --gps-spec tuned_car/gps_tuned.toml
    python benchmarks/drive_gm_state.py --imu-spec tuned_em/imu_em_end.toml --gps-spec tuned_em/gps_em_end.toml

Without a Gauss-Markov option or spec: the run file's GPS spec. The per-axis NIS of a fix is
nu_i^2 / S_ii, chi-square(1) for a consistent filter; its band is that of the mean over the
effective number of independent epochs (irsfusion.smoother.consistency.effective_count: the
innovations are time-correlated, so the 2070 epochs are worth fewer), as the summary's NIS check.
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

AXES = (("gps_pos", ("north_m", "east_m", "down_m")), ("gps_vel", ("vn_mps", "ve_mps", "vd_mps")))


def axis_nis(innov) -> list[tuple]:
    """(sensor, axis, mean nu^2 / S, band lo, band hi, effective epochs, epochs) per GPS axis."""
    from irsfusion.smoother.consistency import effective_count, nees_bounds_eff

    out = []
    for sensor, cols in AXES:
        g = innov[innov.sensor == sensor]
        for c in cols:
            k = ((g[f"innov_{c}"] / g[f"sd_innov_{c}"]) ** 2).to_numpy()
            m_eff = effective_count(k, g.t_s.to_numpy())
            lo, hi = nees_bounds_eff(1, m_eff)
            out.append((sensor, c, float(k.mean()), lo, hi, m_eff, len(k)))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--gps-spec", type=Path, help="a GPS spec replacing the run file's (e.g. tune's gps_tuned.toml)")
    ap.add_argument("--imu-spec", type=Path, help="an IMU spec replacing the run file's (e.g. tune --em's imu_em_end.toml)")
    ap.add_argument("--gm-sigma-h-m", type=float, default=0.0, help="Gauss-Markov horizontal sigma, m (0: the spec's)")
    ap.add_argument("--gm-sigma-v-m", type=float, default=0.0, help="Gauss-Markov vertical sigma, m")
    ap.add_argument("--gm-tau-s", type=float, default=0.0, help="Gauss-Markov correlation time, s")
    ap.add_argument("--variants", default="ZUPT+NHC,ZUPT", help="the protocol's variants, comma-separated")
    args = ap.parse_args(argv)

    import rtkexplorer_protocol as proto
    from irsfusion import recorded
    from irsfusion.sensors.gps import load_gps_spec

    c0 = time.process_time()
    rf = recorded.load_runfile(proto.RUNFILE)
    gps = load_gps_spec(str(args.gps_spec), None, "--gps-spec") if args.gps_spec else rf.gps_spec
    if args.gm_sigma_h_m > 0:
        gps = dataclasses.replace(gps, gm_sigma_h_m=args.gm_sigma_h_m, gm_sigma_v_m=args.gm_sigma_v_m,
                                  gm_tau_s=args.gm_tau_s, name=gps.name + "_gm")
    rf = dataclasses.replace(rf, gps_spec=gps)
    if args.imu_spec:
        from irsfusion.sensors.imu import load_imu_spec

        rf = dataclasses.replace(rf, imu_spec=load_imu_spec(str(args.imu_spec), None, "--imu-spec"))
        print(f"IMU spec {args.imu_spec}")
    print(f"GPS spec {gps.name}: sigma_h {gps.sigma_h_m} m, sigma_v {gps.sigma_v_m} m, Gauss-Markov "
          f"{gps.gm_sigma_h_m} / {gps.gm_sigma_v_m} m, tau {gps.gm_tau_s} s, sigma_vel {gps.sigma_vel_mps} m/s")
    res = recorded.run_logs(rf, output_rate_hz=1.0)
    print("forward GPS NIS per axis (no outage; band over the effective epochs):")
    for sensor, c, mean, lo, hi, m_eff, n in axis_nis(res.frames["innovations"]):
        print(f"  {sensor} {c:8s} {mean:6.3f}  band {lo:.3f}-{hi:.3f} ({m_eff:.0f} of {n} epochs) "
              f"{'inside' if lo <= mean <= hi else 'OUTSIDE'}")
    summ, out = {}, []
    for name, v in proto.variants(rf):  # the protocol's variants of the run file holding the spec
        if name in args.variants.split(","):
            out.append(_protocol_one(proto, v, name, summ))
    for name, _, s, sm in out:
        h = s["hor_err_end_m"]
        sh = np.array([o["hor_err_end_m"] for o in sm])
        print(f"{name}: end of outage forward mean / RMS / max {h['mean']:.3f} / {h['rms']:.3f} / {h['max']:.3f} m; "
              f"smoothed {sh.mean():.3f} / {np.sqrt(np.mean(sh ** 2)):.3f} / {sh.max():.3f} m")
        for line in summ[name]["smoother_consistency"]["messages"]:
            print("  " + line)
    print(f"CPU {time.process_time() - c0:.1f} s")
    return 0


def _protocol_one(proto, v, name, summ):
    """(name, outage_stats, outage_summary, smoothed_outage_stats) of one protocol variant of a run file
    already holding the spec (as examples/rtkexplorer_protocol.run_protocol with smooth=True)."""
    import tempfile

    from irsfusion import recorded

    import pandas as pd

    gps = pd.read_csv(v.gps_path, usecols=["t"])
    wins = proto.outage_windows(float(gps.t.iloc[0]), float(gps.t.iloc[-1]))
    t0 = recorded.run_logs(v, aided=False).summary["initial"]["t_s"]
    with tempfile.TemporaryDirectory() as tmp:
        res = recorded.run_logs(v, gps_outages=[(s - t0, d) for s, d in wins], smooth_dir=Path(tmp))
    summ[name] = res.summary
    return name, res.summary["outage_stats"], res.summary["outage_summary"], res.summary["smoothed_outage_stats"]


if __name__ == "__main__":
    sys.exit(main())
