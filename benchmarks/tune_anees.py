"""Monte Carlo ANEES of the filter tuned by ``irsfusion tune`` (issue 23).

    python benchmarks/tune_anees.py [--runs 10] [--seed 5] [--bias gm|rw] [--attribution] [--gm-states]
        [--sway-mps 3e-4] [--zupt-mehra] [--cases true+zupt,true]

Tunes examples/make_tune_log.py's simulated log (seed ``--seed``, specs 10x wrong), then runs the
filter on ``--runs`` new realizations of the same flight (seeds 101, 102, ...) with the tuned
specs and the tuned [filter.zupt] sigmas (tune's filter_tuned.toml: "tuned+zupt"), the true specs
with the same sigmas ("true+zupt"), and with the run file's sigmas the tuned, true and wrong specs,
and prints per case the average NEES (9 states)
over the runs at each GPS epoch, ANEES(t) = mean_r NEES_r(t), its time mean, the fraction of the
epochs inside the 95 % band of a mean of R chi-square(9) values, chi2.ppf(0.025 / 0.975, 9 R) / R
(Bar-Shalom et al. 2001 Sec. 5.4.2), and the same over the hold and over the flight.
``--gm-states``: every case with ``[filter] bias_gm_states = true`` (the spec's in-run Gauss-Markov
bias drift as states BGM, BAM, the truth's own model; off: folded into the bias random walk);
``--sway-mps S``: the vehicle sways with a velocity RMS of S per axis (examples/make_tune_log.py
``sway_section``: its idling engines' vibration, at rest and in motion), in the tuned log and in
every Monte Carlo run, and the case "true+sway" is added: the true specs with the ZUPT sigma the
sway's own, velocity_sd_mps = S (the ZUPT's R is the truth's micro-motion, Groves 2013 Sec. 15.3),
and the ZARU's residual rate at its floor (the sway has no rotation: the ZARU's R is the
window-averaged ARW alone, the truth's); ``--zupt-mehra``: tune's ZUPT sigma from Mehra's R_hat
(``tune(..., zupt_mehra=True)``); ``--cases``: only the named cases.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _example():
    spec = importlib.util.spec_from_file_location("make_tune_log", ROOT / "examples" / "make_tune_log.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--bias", choices=("gm", "rw"), default="gm", help="the simulated bias drift (make_tune_log.py)")
    ap.add_argument("--attribution", action="store_true",
                    help="also the tuned IMU spec with the true GPS spec and the reverse (with filter_tuned.toml)")
    ap.add_argument("--gm-states", action="store_true", help="[filter] bias_gm_states = true in every case")
    ap.add_argument("--sway-mps", type=float, default=0.0,
                    help="the vehicle's sway velocity RMS per axis, m/s (default 0: exactly still at rest)")
    ap.add_argument("--zupt-mehra", action="store_true", help="tune(..., zupt_mehra=True)")
    ap.add_argument("--cases", default="", help="comma-separated case names (default: all)")
    args = ap.parse_args(argv)
    from irsfusion import recorded
    from irsfusion.evaluation import nees_bounds
    from irsfusion.sensors.gps import load_gps_spec
    from irsfusion.sensors.imu import load_imu_spec
    from irsfusion.tuning import MIN_ZARU_SD_DPH, apply_filter_fragment, filter_fragment, tune

    ex = _example()
    t0 = time.time()
    with tempfile.TemporaryDirectory() as tmp:
        run0 = ex.make(Path(tmp) / "tuned_on", seed=args.seed, bias=args.bias, sway_mps=args.sway_mps)
        res = tune(run0, bias_gm_states=True if args.gm_states else None, zupt_mehra=args.zupt_mehra)  # the ZUPT matching with the same bias model
        base = run0.parent
        frag = base / "filter_tuned.toml"
        frag.write_text(filter_fragment(res))
        true = (load_imu_spec(str(base / "imu_true.toml")), load_gps_spec(str(base / "gps_true.toml")))
        # (IMU spec, GPS spec, the tuned [filter.zupt] keys or the run file's): the tuned filter is
        # the tuned specs with tune's filter_tuned.toml (the run file's ZUPT / ZARU sigmas, 0.01
        # m/s and 1 deg/h, are conservative for the simulation's exact pseudo-measurements)
        specs = {"tuned+zupt": (res.imu_spec, res.gps_spec, frag), "true+zupt": (*true, frag),
                 "tuned": (res.imu_spec, res.gps_spec, None), "true": (*true, None),
                 "wrong": (load_imu_spec(str(base / "imu_wrong.toml")), load_gps_spec(str(base / "gps_wrong.toml")), None)}
        if args.sway_mps > 0:  # the truth's own ZUPT / ZARU noise: the sway, and no residual rotation
            sway = base / "filter_sway.toml"
            sway.write_text(f"[filter.zupt]\nvelocity_sd_mps = {args.sway_mps!r}\n"
                            f"angular_rate_sd_dph = {MIN_ZARU_SD_DPH!r}\n")
            specs["true+sway"] = (*true, sway)
        if args.attribution:  # which tuned spec moves the ANEES away from the true specs' figure
            specs.update({"imu-tuned": (res.imu_spec, true[1], frag), "gps-tuned": (true[0], res.gps_spec, frag)})
        if args.cases:
            specs = {k: v for k, v in specs.items() if k in args.cases.split(",")}
        nees = {k: [] for k in specs}
        hold_end = None
        for i in range(args.runs):
            run = ex.make(Path(tmp) / f"mc{i}", seed=101 + i, bias=args.bias, sway_mps=args.sway_mps)
            rf = recorded.load_runfile(run)
            if args.gm_states:
                rf = dataclasses.replace(rf, filter=dataclasses.replace(rf.filter, bias_gm_states=True))
            for k, (imu, gps, zupt) in specs.items():
                v = dataclasses.replace(rf, imu_spec=imu, gps_spec=gps)
                h = recorded.run_logs(apply_filter_fragment(v, zupt) if zupt else v, output_rate_hz=1.0)
                fh = h.frames["filter_health"]
                nees[k].append(fh[["t_s", "nees", "nees_pos", "nees_vel", "nees_att"]].to_numpy())
            hold_end = float(np.min(fh.t_s)) + 3600.0
    if args.sway_mps > 0:
        z = res.tables["zupt_terms"]
        print(f"sway {args.sway_mps:g} m/s per axis; tune's ZUPT / ZARU: " + "; ".join(
            f"{r.key} {r.after:.4g} ({'claimed' if r.identified else 'not claimed'})" for r in z.itertuples()))
    print(f"filter bias model: {'Gauss-Markov states' if args.gm_states else 'random walk'}; bias drift {args.bias}, "
          f"tuned on seed {args.seed}; {args.runs} Monte Carlo runs (seeds 101..{100 + args.runs}), {time.time() - t0:.0f} s")
    lo, hi = nees_bounds(9, args.runs)
    print(f"95 % band of ANEES(t) over {args.runs} runs: {lo:.3f} - {hi:.3f}")
    print(f"{'specs':10s} {'ANEES mean':>10s} {'in band':>8s} {'hold mean':>10s} {'flight mean':>12s} "
          f"{'flight in band':>15s}  hold pos / vel / att (3 each)")
    for k, rows in nees.items():
        t = rows[0][:, 0]
        for r in rows[1:]:  # the epochs every run has (the GPS epochs; ZUPT epochs follow the detector)
            t = t[np.isin(np.round(t, 6), np.round(r[:, 0], 6))]
        parts = np.mean([r[np.isin(np.round(r[:, 0], 6), np.round(t, 6)), 1:] for r in rows], axis=0)
        a = parts[:, 0]
        inside = (a >= lo) & (a <= hi)
        hold = t < hold_end
        print(f"{k:10s} {a.mean():10.3f} {100 * inside.mean():7.1f}% {a[hold].mean():10.3f} {a[~hold].mean():12.3f} "
              f"{100 * inside[~hold].mean():14.1f}%  " + " / ".join(f"{x:.2f}" for x in parts[hold, 1:].mean(axis=0)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
