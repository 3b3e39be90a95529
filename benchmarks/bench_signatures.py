"""Kernels compiled for more than one type signature (issue 26: "no specializations nobody calls").

    PYTHONPATH=fusion python benchmarks/bench_signatures.py
    PYTHONPATH=fusion python benchmarks/bench_signatures.py --src /path/to/other/checkout   # before / after

In a fresh subprocess with an empty temporary ``NUMBA_CACHE_DIR`` the jobs ``compare short
--smooth``, ``compare car`` and a spilled ``run --smooth --chunk-rows 7000`` of the demo log
(examples/make_demo_log.py, written first by its own process and cache) run one after the other
through ``irsfusion.cli.main``; numba's compile events give each job's compile CPU (the outermost
events: a kernel with the callees compiled inside it), and at the end every irsfusion dispatcher's
``signatures`` lists the kernels compiled for more than one signature. A read-only array and a
writable one, or a ``Literal[int]`` and an int64, are two signatures: two compiles of the same
code (irsfusion.jitcache.kernel_array). ``--more`` adds
``compare short``, ``compare tight_mc`` and ``compare mag_taxi`` after them. ``--src`` runs the same in another checkout (its
``fusion/`` first on PYTHONPATH), e.g. a worktree of the commit before.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from benchrow import run_child  # noqa: E402  (the child process on a checkout, shared by the bench scripts)

CHILD = r"""
import contextlib, gc, io, json, sys, time
from numba.core import event
stack, top = [], {"s": 0.0}
class Rec(event.Listener):
    def on_start(self, ev):
        stack.append(time.process_time())
    def on_end(self, ev):
        d = time.process_time() - stack.pop()
        if not stack:
            top["s"] += d
event.register("numba:compile", Rec())
from irsfusion.cli import main
out, demo = sys.argv[1], sys.argv[2]
jobs = [("compare short --smooth", ["compare", "short", "--smooth"]), ("compare car", ["compare", "car"]),
        ("run --smooth --chunk-rows 7000 (spilled)", ["run", demo + "/demo_run.toml", "--smooth", "--chunk-rows", "7000"])]
if sys.argv[3] == "1":  # --more: the other compare jobs of a user's first session
    jobs += [("compare short", ["compare", "short"]), ("compare tight_mc", ["compare", "tight_mc"]),
             ("compare mag_taxi", ["compare", "mag_taxi"])]
res = {"jobs": []}
for i, (name, argv) in enumerate(jobs):
    t0, c0 = top["s"], time.process_time()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        rc = main(argv + ["--out", f"{out}/j{i}", "--overwrite", "--quiet"])
    if rc != 0:
        raise SystemExit(f"{name}: status {rc}")
    res["jobs"].append([name, top["s"] - t0, time.process_time() - c0])
from numba.core.registry import CPUDispatcher
disp = [d for d in gc.get_objects() if isinstance(d, CPUDispatcher) and d.py_func.__module__.startswith("irsfusion")]
res["multi"] = {f"{d.py_func.__module__}.{d.py_func.__qualname__}": [str(s) for s in d.signatures]
                for d in disp if len(d.signatures) > 1}
res["kernels"], res["signatures"] = len([d for d in disp if d.signatures]), sum(len(d.signatures) for d in disp)
print(json.dumps(res))
"""


def measure(src: Path, tmp: Path, demo: Path, more: bool = False) -> dict:
    cache, out = Path(tempfile.mkdtemp(dir=tmp)), Path(tempfile.mkdtemp(dir=tmp))
    return run_child(src, CHILD, [out, demo, "1" if more else "0"], env={"NUMBA_CACHE_DIR": str(cache)}, cwd=tmp)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--src", type=Path, action="append", default=[], help="also measure another checkout (repeatable)")
    ap.add_argument("--more", action="store_true",
                    help="also compare short, compare tight_mc and compare mag_taxi (after the three jobs)")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="irsfusion_bench_sigs_") as tmp:
        tmp = Path(tmp)
        env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp / "demo_cache"), PYTHONPATH=str(ROOT / "fusion"))
        subprocess.run([sys.executable, str(ROOT / "examples" / "make_demo_log.py"), str(tmp / "demo")], env=env,
                       check=True, capture_output=True)
        print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; compile CPU s of each job "
              f"(numba's outermost compile events), fresh process, empty cache")
        for src in [ROOT] + [s.resolve() for s in args.src]:
            r = measure(src, tmp, tmp / "demo", args.more)
            print(f"{src}:")
            for name, comp, cpu in r["jobs"]:
                print(f"  {name:<44s} compile {comp:7.2f} s   (job CPU {cpu:7.2f} s)")
            print(f"  {'total':<44s} compile {sum(j[1] for j in r['jobs']):7.2f} s; {r['kernels']} kernels, "
                  f"{r['signatures']} signatures")
            for k, sigs in sorted(r["multi"].items()):
                print(f"  {len(sigs)} signatures: {k}")
                for s in sigs:
                    print(f"      {s[:160]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
