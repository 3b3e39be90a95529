"""The gate-health recovery's outputs of two checkouts, compared bit for bit (issue 26: the baro
verdicts into the tracker as arrays, navigator._ChunkLoop.baro_health / Tracker.update_many).

    PYTHONPATH=fusion python benchmarks/check_baro_health.py --src /path/to/other/checkout

Cases on tests/test_fault_tolerance.py's flight (scenarios/short.toml cut to 4 min, no outage):
a 200-m baro step at 120 s (every later reading rejected; with GPS the baro bias is reset after
baro_after_s; without GPS no epoch runs the reset, the tracker carries the streak), each as one
chunk and split into two chunks inside the streak (124 s; 126 s: after the reset) and with
short baro dropouts in the streak (gaps beyond baro_after_s restart it). Compared: the solution
and sigmas (bytes), the innovations table (innovations.csv's rows), the resets (resets.csv's
rows) and the carried tracker state (repr). Prints one line a case; exit status 1 on a difference.
"""

from __future__ import annotations

import argparse
import os
import pickle
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import dataclasses, pickle, sys
import numpy as np, pandas as pd
from irsfusion import navigator
from irsfusion.pipeline import filter_config
from irsfusion.scenario import load_scenario
from irsfusion.simulate import simulate
sc = load_scenario("scenarios/short.toml")
s = sc.segments
segs = (dataclasses.replace(s[0], duration_s=30.0), s[1], s[2], dataclasses.replace(s[3], duration_s=60.0),
        dataclasses.replace(s[5], duration_s=60.0))
sc = sc.replace(segments=segs, gps=dataclasses.replace(sc.gps, outages=()))
sim = simulate(sc)
setup = navigator.filter_setup(filter_config(sc, None), sim.specs.filter_imu, sim.specs.filter_gps, sim.specs.filter_baro)
tr, rate = sim.truth, sc.imu.rate_hz
col = [c for c in sim.baro.columns if c != "t_s"][0]
step = sim.baro.copy()
step.loc[step["t_s"] > 120.0, col] += 200.0
gappy = step[~(((step["t_s"] > 130.0) & (step["t_s"] < 136.5)) | ((step["t_s"] > 150.0) & (step["t_s"] < 152.0)))]
gappy = gappy.reset_index(drop=True)
def run(gps, baro, split):
    st = navigator.aided_start(tr.t, sim.imu.dtheta, sim.imu.dv, sim.dt, sim.nav0(), setup)
    bounds = [0, len(sim.dt)] if split is None else [0, int(split * rate), len(sim.dt)]
    out = []
    for a, b in zip(bounds[:-1], bounds[1:]):
        t = tr.t[a:b + 1]
        g = navigator.measurements_in(gps, t).reset_index(drop=True) if gps is not None else None
        ba = navigator.measurements_in(baro, t).reset_index(drop=True)
        nav, sd, _, inn, _, st = navigator.run_aided_chunk(t, sim.imu.dtheta[a:b], sim.imu.dv[a:b], sim.dt[a:b], st,
                                                           setup, g, ba, sc.gps.lever_arm_m, True,
                                                           final=b == len(sim.dt))
        out.append((nav.tobytes(), sd.tobytes(), inn.to_csv(index=False, float_format="%.17g"), repr(st.gate)))
    return out, repr(st.resets)
res = {}
for gname, gps in (("gps", sim.gps), ("no gps", None)):
    for bname, baro in (("baro step", step), ("baro step + dropouts", gappy)):
        for split in (None, 124.0, 126.0):
            res[f"{gname}, {bname}, split {split}"] = run(gps, baro, split)
pickle.dump(res, open(sys.argv[1], "wb"))
"""


def measure(src: Path, tmp: Path) -> dict:
    out = Path(tempfile.mkstemp(dir=tmp, suffix=".pkl")[1])
    env = dict(os.environ, PYTHONPATH=str(src / "fusion"))
    p = subprocess.run([sys.executable, "-c", CHILD, str(out)], env=env, capture_output=True, text=True, cwd=src)
    if p.returncode != 0:
        raise SystemExit(f"{src}: child failed\n{p.stderr[-3000:]}")
    return pickle.loads(out.read_bytes())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--src", type=Path, required=True, help="the other checkout")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="irsfusion_baro_health_") as tmp:
        a, b = measure(ROOT, Path(tmp)), measure(args.src.resolve(), Path(tmp))
    bad = 0
    for k in a:
        same = a[k] == b[k]
        bad += not same
        n_resets = a[k][1].count("'baro'")
        print(f"{'equal' if same else 'DIFFERENT':9s} {k}: {len(a[k][0])} chunk(s), {n_resets} baro reset(s), "
              f"gate carried {a[k][0][-1][3][:90]}")
    print(f"{len(a) - bad} of {len(a)} cases bit-identical")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
