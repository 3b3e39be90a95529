"""Per-run CPU of the fault-free integrity Monte Carlo (benchmarks/integrity_mc.py's run_one: one
tight_mc flight, its sub-filter bank and the separation calibration; issue 29's campaign cost).

    python benchmarks/integrity_cost.py                                   # this checkout
    python benchmarks/integrity_cost.py --src /path/to/other/checkout     # alternating with another
    python benchmarks/integrity_cost.py --split --runs 2 --rounds 1        # where a run's CPU goes

In a fresh subprocess per checkout (its ``fusion/`` first on PYTHONPATH, its own
benchmarks/integrity_mc.py, one BLAS thread), a first run (seed0 - 1) warms the numba cache and
the imports, then the seeds seed0 .. seed0 + runs - 1 each run once; printed per checkout and round:
the CPU seconds a run (median, min), the wall seconds, a digest of the runs' counts (epochs,
detections, alerts, exclusions, Stanford counts, filter runs, the calibration's exceedance and
up-crossing counts), which must agree between checkouts, and the largest error / PL ratios (to
12 digits: floating-point sums in another order may move their last digits). With ``--src`` the two
checkouts alternate ``--rounds`` times (same session, same load), and the ratio of their median
CPU per round is printed. ``--split``: also the CPU a run inside the covariance propagation, the
tight rows (of which the light-time solution) and the simulation, timed in place. The load average is printed beside each figure: on a shared machine
wall time is inflated, CPU time much less so.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import hashlib, importlib.util, json, sys, time
spec = importlib.util.spec_from_file_location("imc", sys.argv[1])
imc = importlib.util.module_from_spec(spec); spec.loader.exec_module(imc)
from irsfusion import blasthreads
blasthreads.configure_process()
seed0, runs = int(sys.argv[2]), int(sys.argv[3])
imc.run_one((seed0 - 1, None))  # numba cache / imports
spent = {}
if sys.argv[4] == "split":  # CPU inside a few functions, by wrapping them (a few us a call)
    from irsfusion import filtercore, simulate
    from irsfusion.measurements import gnss_tight
    def timed(owner, name, key):
        f = getattr(owner, name)
        def w(*a, **k):
            c = time.process_time()
            try:
                return f(*a, **k)
            finally:
                spent[key] = spent.get(key, 0.0) + time.process_time() - c
        setattr(owner, name, w)
    timed(filtercore, "propagate", "covariance propagation (filtercore.propagate, compiled)")
    timed(gnss_tight.TightGnss, "predicted", "tight rows (TightGnss.predicted)")
    timed(gnss_tight, "transmit_states", "  of which the light-time solution (sky.transmit_states)")
    timed(simulate, "simulate", "the flight's simulation (simulate.simulate)")
cpu, wall, digest, maxes = [], [], [], []
for s in range(seed0, seed0 + runs):
    c0, w0 = time.process_time(), time.perf_counter()
    r = imc.run_one((s, None))
    cpu.append(time.process_time() - c0); wall.append(time.perf_counter() - w0)
    maxes.append([r["max_h"], r["max_v"]])
    st = {ax: {k: v for k, v in r["stanford"][ax].items() if k != "max_error_over_pl"} for ax in r["stanford"]}
    digest.append([r["epochs"], r["detection_onsets"], r["detections"], r["alerts"], r["exclusions"], st, r["runs"],
                   [int(x) for x in r["cal"].ravel()]])
print(json.dumps({"cpu": cpu, "wall": wall, "digest": hashlib.sha1(json.dumps(digest, sort_keys=True).encode()).hexdigest()[:12],
                  "max": [[round(r, 12) for r in m] for m in maxes],
                  "split": {k: v / runs for k, v in spent.items()}}))
"""


def measure(src: Path, seed0: int, runs: int, split: bool = False) -> dict:
    env = dict(os.environ, PYTHONPATH=str(src / "fusion"))
    out = subprocess.run([sys.executable, "-c", CHILD, str(src / "benchmarks" / "integrity_mc.py"), str(seed0), str(runs),
                          "split" if split else "-"],
                         env=env, cwd=src, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--src", default=None, help="another checkout to alternate with (its fusion/ and benchmarks/)")
    ap.add_argument("--runs", type=int, default=4)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--seed0", type=int, default=2900)
    ap.add_argument("--split", action="store_true", help="also the CPU a run inside the main parts (timed in place)")
    a = ap.parse_args()
    trees = [("this", ROOT)] + ([("other", Path(a.src).resolve())] if a.src else [])
    med = {n: [] for n, _ in trees}
    for rnd in range(a.rounds):
        for name, src in trees:
            r = measure(src, a.seed0, a.runs, a.split)
            cpu = sorted(r["cpu"])
            m = cpu[len(cpu) // 2] if len(cpu) % 2 else 0.5 * (cpu[len(cpu) // 2 - 1] + cpu[len(cpu) // 2])
            med[name].append(m)
            print(f"round {rnd + 1} {name:5s} {src}: CPU a run median {m:.3f} s (min {cpu[0]:.3f}), wall median "
                  f"{sorted(r['wall'])[len(cpu) // 2]:.3f} s over {a.runs} runs; digest {r['digest']}, max h, v / PL {r['max']}; "
                  f"load {os.getloadavg()[0]:.1f}", flush=True)
            for k, v in r["split"].items():
                print(f"    {k}: {v:.3f} s CPU a run", flush=True)
        if a.src:
            print(f"  this / other CPU: {med['this'][-1] / med['other'][-1]:.3f}", flush=True)


if __name__ == "__main__":
    main()
