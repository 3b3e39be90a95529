"""GPS + Galileo in simulation: tight (range-bias states + the inter-system bias state) against
loose on scenarios/tight_mc_gal.toml, and the ISB estimate against the simulated GGTO, the
figures of docs/tight-coupling.md ("Two systems").

    python benchmarks/tight_galileo.py [--seeds 8]

For seeds 2900.. (the scenario's seed on): each coupling's horizontal RMS, their RMS over the
seeds and the ratio; the tight filter's ISB at the last epoch against the truth (ggto_m +
ggto_drift_mps t) in units of its sigma, and the largest |z| over all epochs after the first
10 s. GPS-only (tight_mc.toml) on the same seeds for comparison.
"""

import argparse
import dataclasses
import math
import time
from pathlib import Path

import numpy as np
from irsfusion.measurements.gnss_tight import gnss_frames
from irsfusion.pipeline import run_compare
from irsfusion.scenario import load_scenario

SCEN = Path(__file__).resolve().parents[1] / "scenarios"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=8)
    n = ap.parse_args().seeds
    gal = load_scenario(SCEN / "tight_mc_gal.toml")
    gps = load_scenario(SCEN / "tight_mc.toml")
    t0 = time.perf_counter()
    h = {}
    zs = []
    for name, sc, coupling in (("tight GPS+Galileo (RB, RBE, ISB)", gal, "tight"), ("loose GPS+Galileo", gal, "loose"),
                               ("tight GPS only (RB)", gps, "tight"), ("loose GPS only", gps, "loose")):
        s = sc.replace(gnss=dataclasses.replace(sc.gnss, coupling=coupling))
        runs = []
        for i in range(n):
            r = run_compare(s, seed=sc.seed + i, components=False)
            runs.append(r.aided.summary["horizontal_error_m"]["rms"])
            if coupling == "tight" and sc is gal:
                ep = gnss_frames(r.aided, r.sim)["gnss_epochs"]
                ep = ep[ep.t_s > ep.t_s.iloc[0] + 10.0]
                z = (ep.isb_m - ep.isb_true_m) / ep.sd_isb_m
                last = ep.iloc[-1]
                zs.append((float(last.isb_m), float(last.sd_isb_m), float(last.isb_true_m), float(z.iloc[-1]),
                           float(z.abs().max())))
        h[name] = math.sqrt(np.mean(np.square(runs)))
        print(f"{name:<34s} H RMS over {n} seeds {h[name]:.3f} m   runs {np.round(runs, 3).tolist()}")
    print(f"ratio tight / loose: GPS+Galileo {h['tight GPS+Galileo (RB, RBE, ISB)'] / h['loose GPS+Galileo']:.3f}, "
          f"GPS only {h['tight GPS only (RB)'] / h['loose GPS only']:.3f}")
    print("ISB at the last epoch (tight GPS+Galileo): estimate +- sigma, truth, z; largest |z| after 10 s")
    for i, (e, sd, tr, z, zmax) in enumerate(zs):
        print(f"   seed {gal.seed + i}: {e:.3f} +- {sd:.3f} m, truth {tr:.3f} m, z {z:+.2f}, max |z| {zmax:.2f}")
    print(f"({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
