"""Forward vs RTS-smoothed over seeds (docs/smoothing.md, "never worse than forward"): for each
scenario, N seeded `compare --smooth` runs and the ensemble RMS (the RMS over the runs of each
run's RMS) of the horizontal, vertical and heading errors, forward and smoothed, with the count of
runs where the smoothed one is worse and the paired test of tests/test_smoother_consistency.py
(the mean over the runs of smoothed^2 - forward^2 of the run RMS at most 2 standard errors of the
mean: "not worse" in expectation, which is what the RTS smoother promises), and how often
summary.json's smoother_consistency trusted the forward / smoothed sigmas (NEES inside its band).

    python benchmarks/smoother_ensemble.py --seeds 8 short car taxi
    python benchmarks/smoother_ensemble.py --seeds 8 --gps-overconfident car   # the reset case

``--gps-overconfident``: the filter believes its GPS 4 x better than it is (gps_sps with every
sigma / 4, tests/test_smoother_consistency.py): the gate rejects the fixes and the gate-health
recovery resets tens of times a run. ``--no-vibration`` switches a scenario's [vibration] off.
``--gm-states``: ``[filter] bias_gm_states = true`` (the IMU spec's in-run Gauss-Markov bias drift as
states of its own, state.BGM; off: folded into the bias random walk).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenarios", nargs="+")
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--gps-overconfident", action="store_true")
    ap.add_argument("--no-vibration", action="store_true")
    ap.add_argument("--gm-states", action="store_true")
    args = ap.parse_args(argv)

    from irsfusion.pipeline import run_compare
    from irsfusion.scenario import load_scenario
    from irsfusion.sensors.vibration import VibrationConfig

    tmp = Path(tempfile.mkdtemp(prefix="irsfusion-smoother-ensemble-"))
    for name in args.scenarios:
        sc = load_scenario(name)
        if args.no_vibration:
            sc = dataclasses.replace(sc, vibration=VibrationConfig())
        if args.gps_overconfident:
            from test_smoother_consistency import GPS_OVERCONFIDENT

            (tmp / "gps_oc.toml").write_text(GPS_OVERCONFIDENT)
            sc = dataclasses.replace(sc, filter=dataclasses.replace(sc.filter, gps_spec=str(tmp / "gps_oc.toml")))
        if args.gm_states:
            sc = dataclasses.replace(sc, filter=dataclasses.replace(sc.filter, bias_gm_states=True))
        acc, resets, trusted, t0 = {}, 0, {"forward": 0, "smoothed": 0}, time.perf_counter()
        for i in range(args.seeds):
            r = run_compare(sc, seed=sc.seed + i, smooth=True)
            c = r.summary["components"]
            resets += r.summary["aided"].get("resets", 0)
            cons = r.summary.get("smoother_consistency") or {}
            for sol in trusted:
                trusted[sol] += bool((cons.get("sigmas_trusted") or {}).get(sol))
            for run in ("aided", "smoothed"):
                for k in ("horizontal_m", "vertical_m", "yaw_deg"):
                    acc.setdefault((run, k), []).append(c[run][k]["rms"])
        print(f"{name}: {args.seeds} seeds from {sc.seed}, {resets / args.seeds:.1f} resets a run, "
              f"{time.perf_counter() - t0:.1f} s; sigmas trusted (NEES in band) forward {trusted['forward']}/"
              f"{args.seeds}, smoothed {trusted['smoothed']}/{args.seeds}")
        for k in ("horizontal_m", "vertical_m", "yaw_deg"):
            f, s = np.array(acc[("aided", k)]), np.array(acc[("smoothed", k)])
            print(f"  {k:13s} ensemble RMS forward {math.sqrt((f ** 2).mean()):9.4f}  smoothed "
                  f"{math.sqrt((s ** 2).mean()):9.4f}  runs smoothed worse {(s > f).sum()}/{len(f)}  paired test "
                  f"{'not worse' if _paired_not_worse(f, s) else 'WORSE'}")


def _paired_not_worse(f, s) -> bool:
    """tests/test_smoother_consistency.py's paired test: mean(s^2 - f^2) <= 2 standard errors."""
    d = s ** 2 - f ** 2
    return bool(d.mean() <= 2.0 * d.std(ddof=1) / math.sqrt(len(d))) if len(d) > 1 else bool(d[0] <= 0)


if __name__ == "__main__":
    main()
