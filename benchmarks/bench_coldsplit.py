"""The cold first compile split over two processes (irsfusion.coldsplit), its critical path.

    PYTHONPATH=fusion python benchmarks/bench_coldsplit.py [--rounds 2]

Runs the cold ``irsfusion compare short`` (empty NUMBA_CACHE_DIR, a fresh process each) with the
split (default) and without it (IRSFUSION_PARALLEL_COMPILE=0), alternating, and prints for each:
wall, the CPU of every process, and for the split the parent's own CPU, the child's CPU and the
wall the parent spent waiting for a compile lock the child held (fcntl.flock timed in the parent).

Why the critical path: on a loaded Linux machine with autogroup scheduling
(/proc/sys/kernel/sched_autogroup_enabled = 1) CPU is shared fairly between sessions, not
processes, so a second process of the same command gets no more CPU and the wall time cannot
drop under load. On an idle 2-core machine each process has its own core, and the command's wall
is about the parent's critical path: its own CPU plus the time it waits for the child. The
estimate printed scales the idle serial figure (--idle-serial-s, the last idle measurement of
bench_compile.py --first-run) by the same-run ratio (parent CPU + waits) / serial CPU.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# the measured process: the command line in-process, the parent's lock waits and the child's figures
WRAP = r"""
import fcntl, json, resource, sys, time
waits = []
_flock = fcntl.flock
def flock(fh, op):
    t = time.perf_counter()
    _flock(fh, op)
    waits.append(time.perf_counter() - t)
fcntl.flock = flock
from irsfusion import coldsplit
child = {}
_finish = coldsplit.Split.finish
def finish(self, timeout=600.0):
    ok = _finish(self, timeout)
    child.update(ok=ok, cpu=self.cpu_s, done=self.done)
    return ok
coldsplit.Split.finish = finish
from irsfusion.cli import main
import contextlib, io
with contextlib.redirect_stdout(io.StringIO()):
    rc = main(["compare", "short", "--out", sys.argv[1]])  # not quiet: the notice prestarts the child
ru = resource.getrusage(resource.RUSAGE_SELF)
print(json.dumps({"rc": rc, "self_cpu": ru.ru_utime + ru.ru_stime, "waits": sum(waits), "n_waits": len(waits),
                  "child": child}))
"""


def one(tmp: Path, serial: bool):
    import resource

    cache = tmp / "cache"
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache),
               PYTHONPATH=str(ROOT / "fusion") + os.pathsep + os.environ.get("PYTHONPATH", ""))
    env["IRSFUSION_PARALLEL_COMPILE"] = "0" if serial else "1"
    load0 = os.getloadavg()[0]
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-c", WRAP, str(tmp / "out")], env=env, cwd=tmp, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if p.returncode != 0:
        raise SystemExit(p.stderr[-3000:])
    res = json.loads(p.stdout.strip().splitlines()[-1])
    res.update(wall=wall, all_cpu=(r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime), load0=load0,
               load1=os.getloadavg()[0], serial=serial)
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=1, help="pairs (serial, split), alternating")
    ap.add_argument("--idle-serial-s", type=float, default=45.9,
                    help="the idle wall of the serial cold compare short (bench_compile.py --first-run), s")
    args = ap.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory(prefix="irsfusion_bench_coldsplit_") as tmp:
        for k in range(args.rounds):
            for serial in (True, False):
                d = Path(tmp) / f"{k}_{int(serial)}"
                d.mkdir()
                r = one(d, serial)
                rows.append(r)
                how = "serial (one process)" if serial else "split (two processes)"
                print(f"{how:<22s} load {r['load0']:.1f}-{r['load1']:.1f}: wall {r['wall']:6.1f} s, CPU of every "
                      f"process {r['all_cpu']:6.1f} s, this process {r['self_cpu']:6.1f} s", flush=True)
                if not serial:
                    c = r["child"]
                    print(f"    child: CPU {c.get('cpu') or 0:.1f} s ({', '.join(f'{k} {v:.1f}' for k, v in (c.get('done') or {}).items())}); "
                          f"ok {c.get('ok')}; the parent waited {r['waits']:.1f} s wall for locks ({r['n_waits']} locks)")
                    ser = [x for x in rows if x["serial"]][-1]
                    rate = r["self_cpu"] / max(r["wall"] - r["waits"], 1e-9)  # the parent's CPU per running wall s
                    crit = r["self_cpu"] + r["waits"] * rate
                    print(f"    critical path (parent CPU + waits at its running rate) {crit:.1f} s against the serial "
                          f"run's CPU {ser['self_cpu']:.1f} s: ratio {crit / ser['self_cpu']:.2f}; idle estimate "
                          f"{args.idle_serial_s * crit / ser['self_cpu']:.1f} s (serial idle {args.idle_serial_s} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
