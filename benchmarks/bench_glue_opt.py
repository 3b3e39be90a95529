"""The glue kernels' LLVM level (irsfusion.jitcache.GLUE_OPT, issue 26) against numba's O3 build:
first compile of the aided loop, the loop's speed and its numbers, in alternating fresh processes.

    PYTHONPATH=fusion python benchmarks/bench_glue_opt.py                  # shipped levels vs 3, 2 rounds
    PYTHONPATH=fusion python benchmarks/bench_glue_opt.py --levels 3,0,1 --rounds 1

Each process (IRSFUSION_GLUE_OPT=level, its own empty NUMBA_CACHE_DIR) simulates the scenario
(default ``short``), times the first ``run_aided`` call with GPS and baro (CPU: the compile of the
aided loop and one run), then the whole loop ``--reps`` times (the minimum CPU time: a loaded
machine moves it least) and hashes the loop's outputs (nav, sd, est): equal hashes are
bit-identical results. Levels alternate within a round, so each pair shares the machine's load.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

CHILD = r"""
import hashlib, json, sys, time
scenario, reps = sys.argv[1], int(sys.argv[2])
import numpy as np
from irsfusion.navigator import filter_setup, run_aided
from irsfusion.scenario import load_scenario
from irsfusion.simulate import simulate
sc = load_scenario(scenario)
sim = simulate(sc)
th, dv, dt = np.ascontiguousarray(sim.imu.dtheta), np.ascontiguousarray(sim.imu.dv), sim.dt
setup = filter_setup(sc.filter, sim.imu_spec, sim.gps_spec, sim.baro_spec)
go = lambda: run_aided(sim.truth.t, th, dv, dt, sim.nav0(), setup, sim.gps, sim.baro, sc.gps.lever_arm_m,
                       sc.filter.gps_velocity)
c0 = time.process_time()
res = go()
first = time.process_time() - c0
runs = []
for _ in range(reps):
    c0 = time.process_time()
    go()
    runs.append(time.process_time() - c0)
h = hashlib.sha256()
for a in res[:3]:  # nav, sd, est (run_aided's tuple), then the innovations table
    h.update(np.ascontiguousarray(a).tobytes())
h.update(res[3].to_csv().encode())
for a in res[4]:  # the GPS epochs' indices and posterior covariances
    h.update(np.ascontiguousarray(a).tobytes())
print(json.dumps({"first": first, "loop": min(runs), "n": int(th.shape[0]), "hash": h.hexdigest()[:16]}))
"""


def measure(level: str, scenario: str, reps: int) -> dict:
    with tempfile.TemporaryDirectory(prefix="irsfusion_glue_") as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, IRSFUSION_GLUE_OPT=level,
                   PYTHONPATH=str(ROOT / "fusion") + os.pathsep + os.environ.get("PYTHONPATH", ""))
        load = os.getloadavg()[0]
        p = subprocess.run([sys.executable, "-c", CHILD, scenario, str(reps)], env=env, capture_output=True,
                           text=True)
        if p.returncode != 0:
            raise SystemExit(f"level {level}: status {p.returncode}\n{p.stderr[-3000:]}")
        out = json.loads(p.stdout.strip().splitlines()[-1])
        out["load"] = (load + os.getloadavg()[0]) / 2
        return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--levels", default=None, help="comma-separated IRSFUSION_GLUE_OPT values (default: shipped,3)")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--scenario", default="short")
    args = ap.parse_args(argv)
    if args.levels is None:
        sys.path.insert(0, str(ROOT / "fusion"))
        from irsfusion.jitcache import GLUE_OPT

        levels = [str(min(GLUE_OPT.values())), "3"]
    else:
        levels = [s.strip() for s in args.levels.split(",")]
    print(f"aided loop on {args.scenario}: first call (compile + one run) and the loop's minimum CPU of "
          f"{args.reps}, fresh process and empty cache per row, {os.cpu_count()} cores")
    rows = []
    for r in range(args.rounds):
        for lv in levels:
            m = measure(lv, args.scenario, args.reps)
            rows.append((lv, m))
            print(f"  round {r + 1} glue level {lv}: first call {m['first']:6.2f} s CPU, loop {m['loop']:.4f} s "
                  f"({m['loop'] / m['n'] * 1e6:.3f} us/sample), outputs {m['hash']}, load average {m['load']:.1f}",
                  flush=True)
    hashes = {m["hash"] for _, m in rows}
    print("outputs bit-identical across levels" if len(hashes) == 1 else f"outputs DIFFER: {sorted(hashes)}")
    return 0 if len(hashes) == 1 else 1


if __name__ == "__main__":
    sys.exit(main())
