"""First compile of the numba kernels on a fresh install (issue 15: <= 20 s), and the cached load.

    PYTHONPATH=fusion python benchmarks/bench_compile.py            # all jobs, fresh cache
    PYTHONPATH=fusion python benchmarks/bench_compile.py --top 25 --by-job   # costliest kernels, per job
    PYTHONPATH=fusion python benchmarks/bench_compile.py --jobs simulate,free
    PYTHONPATH=fusion python benchmarks/bench_compile.py --first-run          # the issue-26 figures only
    PYTHONPATH=fusion python benchmarks/bench_compile.py --first-run --first-run-modes serial,split   # one / two processes

First (unless ``--no-first-run``) the first run of a new user: the whole cold ``irsfusion compare
short`` in a fresh process with an empty cache (wall with the load average, CPU, the longest
silence on stderr) and the cached start of ``irsfusion --help``.

In a fresh subprocess with an empty temporary numba cache directory (``NUMBA_CACHE_DIR``, which
irsfusion.jitcache honours), every main job of the command line runs twice through
``irsfusion.cli.main``: simulate, free, compare with psi and with phi, compare in the wander
frame, compare --smooth, run of a recorded log (the demo flight of examples/make_demo_log.py)
and report. The first call of a job compiles what it needs and runs; the second only runs;
their difference is the job's compile cost. A second fresh subprocess on the now filled cache
times the same jobs once: the cached load. numba's compile events give the per-kernel cost
(exclusive of the callees compiled inside it, so the column sums to the total) and the number of
type signatures each kernel was compiled for (more than one is a candidate for a consistent call).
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

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
from benchrow import row, run_child  # noqa: E402  (the figure layout, the child process of the bench scripts)

TARGET_S = 20.0  # first compile of `compare short`, CPU s (issue 26)
TARGET_COLD_WALL_S = 40.0  # the whole cold `irsfusion compare short`, wall s on an idle machine (issue 26)
TARGET_HELP_S = 0.5  # cached start of `irsfusion --help`, s (issue 26)


def line(name, seconds):
    """A figure without a target (bench.row's layout without the per-sample column)."""
    print(f"{name:<58s} {seconds:9.3f} s")

# the child: runs the jobs through the command line, records numba's compile events
CHILD = r"""
import contextlib, io, json, sys, time
from collections import defaultdict
t_start = time.process_time()
from numba.core import event

class Rec(event.Listener):
    def __init__(self):
        self.stack, self.by = [], defaultdict(lambda: {"s": 0.0, "llvm": 0.0, "n": 0, "sigs": []})
        self.top = 0.0  # CPU time of the outermost compile events (the whole compile of a job)
        self.job = None
        self.groups = {}  # outermost kernel (called from Python) -> {job: CPU s with its callees}
    def on_start(self, ev):
        self.stack.append([time.process_time(), 0.0, 0.0])
    def on_end(self, ev):
        t, inner, llvm = self.stack.pop()
        d = time.process_time() - t
        f = ev.data["dispatcher"].py_func
        if self.stack:
            self.stack[-1][1] += d
        else:
            self.top += d
            g = self.groups.setdefault(f"{f.__module__.replace('irsfusion.', '')}.{f.__qualname__}", {})
            g[self.job] = g.get(self.job, 0.0) + d
        r = self.by[f"{f.__module__.replace('irsfusion.', '')}.{f.__qualname__}"]
        r["s"] += d - inner
        r["llvm"] += llvm
        r["n"] += 1
        r["sigs"].append(str(ev.data["args"]))
        r.setdefault("jobs", {})
        r["jobs"][self.job] = r["jobs"].get(self.job, 0.0) + d - inner

class Llvm(event.Listener):  # time holding the LLVM lock (optimisation, code generation), per compile
    depth = 0
    def on_start(self, ev):
        self.depth += 1
        if self.depth == 1:
            self.t = time.process_time()
    def on_end(self, ev):
        self.depth -= 1
        if self.depth == 0 and rec.stack:
            rec.stack[-1][2] += time.process_time() - self.t

rec = Rec()
event.register("numba:compile", rec)
event.register("numba:llvm_lock", Llvm())
from irsfusion.cli import main
t_import = time.process_time() - t_start
jobs, twice, work = json.loads(sys.argv[1]), sys.argv[2] == "1", sys.argv[3]
out = {"import_s": t_import, "jobs": []}
for name, argv in jobs:
    times, walls = [], []
    rec.job = name
    for k in range(2 if twice else 1):
        a = [x.replace("{OUT}", f"{work}/{name.split(' (')[0].replace(' ', '_')}_{k}") for x in argv]
        err = io.StringIO()
        top0 = rec.top
        t0, w0 = time.process_time(), time.perf_counter()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            rc = main(a + (["--overwrite"] if "--out" in a else []))
        times.append(time.process_time() - t0)
        walls.append(time.perf_counter() - w0)
        if rc != 0:
            raise SystemExit(f"{name}: status {rc}\n{err.getvalue()}")
        if k == 0:
            notice = "compiling numba kernels" in err.getvalue()
            compiled = rec.top - top0
    out["jobs"].append({"name": name, "times": times, "walls": walls, "notice": notice, "compile": compiled})
from numba.core.registry import CPUDispatcher
import gc
disp = [o for o in gc.get_objects() if isinstance(o, CPUDispatcher) and o.py_func.__module__.startswith("irsfusion")]
out["cache"] = {"hits": sum(sum(d.stats.cache_hits.values()) for d in disp),
                "misses": sum(sum(d.stats.cache_misses.values()) for d in disp)}
out["kernels"] = dict(rec.by)
out["groups"] = rec.groups
print(json.dumps(out))
"""


def jobs(demo: Path):
    run = str(demo / "demo_run.toml")
    return [
        ("simulate", ["simulate", "short", "--out", "{OUT}", "--quiet"]),
        ("free", ["free", "short", "--out", "{OUT}"]),
        ("compare psi", ["compare", "short", "--error-model", "psi", "--out", "{OUT}"]),
        ("compare phi", ["compare", "short", "--error-model", "phi", "--out", "{OUT}"]),
        ("run (recorded log)", ["run", run, "--out", "{OUT}"]),
        ("report", ["report", "{WORK}/compare_psi_0", "-o", "{OUT}.pdf"]),
        ("compare wander", ["compare", "short", "--frame", "wander", "--out", "{OUT}"]),
        ("compare --smooth", ["compare", "short", "--smooth", "--out", "{OUT}"]),
    ]


def child(job_list, cache_dir, work, twice, opt=None):
    # one process (irsfusion.coldsplit off): numba's compile events of this process then cover every kernel
    env = ({"NUMBA_CACHE_DIR": str(cache_dir), "IRSFUSION_PARALLEL_COMPILE": "0"}
           | ({} if opt is None else {"NUMBA_OPT": str(opt)}))
    job_list = [(n, [a.replace("{WORK}", str(work)) for a in argv]) for n, argv in job_list]
    t0 = time.perf_counter()
    res = run_child(ROOT, CHILD, [json.dumps(job_list), "1" if twice else "0", work], env=env, cwd=work)
    res["wall_s"] = time.perf_counter() - t0
    return res


def _env(cache_dir=None):
    env = dict(os.environ, PYTHONPATH=str(ROOT / "fusion") + os.pathsep + os.environ.get("PYTHONPATH", ""))
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = str(cache_dir)
    return env


def timed(argv, env, cwd):
    """(wall s, CPU s user + system) of a subprocess (resource.getrusage of the children)."""
    import resource

    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    p = subprocess.run(argv, env=env, cwd=cwd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(argv)}: status {p.returncode}\n{p.stderr[-3000:]}")
    return wall, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime), p.stderr


def first_run(tmp: Path, help_runs: int = 5, modes=("",)):
    """:func:`first_run_one` for each mode ("" the default, "serial": IRSFUSION_PARALLEL_COMPILE=0,
    the cold compile in one process), alternating when several (the same load for each)."""
    res = []
    for k, mode in enumerate(modes):
        sub = tmp / f"first_run_{k}"
        sub.mkdir()
        res.append(first_run_one(sub, help_runs, mode))
    return res


def first_run_one(tmp: Path, help_runs: int = 5, mode: str = ""):
    """The first run of a new user (issue 26), printed: the whole cold ``irsfusion compare short``
    (a fresh process, empty NUMBA_CACHE_DIR: import, compile, run, write) as wall and CPU with
    the load average around it, the longest silence on its stderr while it ran (the compile
    progress: <= 10 s), and the cached start of ``irsfusion --help`` (the fastest of
    ``help_runs`` fresh processes; the numba cache is not touched by --help)."""
    cache = tmp / "first_run_cache"
    cache.mkdir()
    py = [sys.executable, "-m", "irsfusion"]
    load0 = os.getloadavg()[0]
    # stderr through a pipe read line by line: the gaps between lines are the silences
    import resource
    import threading

    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    env = _env(cache) | ({"serial": {"IRSFUSION_PARALLEL_COMPILE": "0"}, "split": {"IRSFUSION_PARALLEL_COMPILE": "1"}}
                         .get(mode, {}))
    p = subprocess.Popen(py + ["compare", "short", "--out", str(tmp / "first_run_out")], env=env, cwd=tmp,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    stamps = []

    lines = []

    def read():
        for ln in p.stderr:
            stamps.append(time.perf_counter())
            lines.append(ln.rstrip())

    th = threading.Thread(target=read)
    th.start()
    rc = p.wait()
    th.join()
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    if rc != 0:
        raise SystemExit(f"cold compare short: status {rc}")
    gaps = [b - a for a, b in zip([t0] + stamps, stamps + [t0 + wall])]
    worst = max(range(len(gaps)), key=gaps.__getitem__)
    before = lines[worst - 1] if worst > 0 else "(start)"
    after = lines[worst] if worst < len(lines) else "(end)"
    load1 = os.getloadavg()[0]
    helps = [timed(py + ["--help"], _env(cache), tmp) for _ in range(help_runs)]
    hw, hc, _ = min(helps)
    how = {"serial": "one compile process (IRSFUSION_PARALLEL_COMPILE=0)",
           "split": "two compile processes (IRSFUSION_PARALLEL_COMPILE=1)"}.get(mode, "default")
    print(f"first run of a new user [{how}]: load average {load0:.1f} before, {load1:.1f} after "
          f"({os.cpu_count()} cores)")
    row("  cold `irsfusion compare short` (empty cache), wall", wall, 0, target_s=TARGET_COLD_WALL_S)
    line(f"    its CPU (import, compile, run, write; every process); longest silence on stderr {max(gaps):.1f} s", cpu)
    row(f"  cached start of `irsfusion --help`, wall (fastest of {help_runs})", hw, 0, target_s=TARGET_HELP_S)
    line("    its CPU", hc)
    print(f"    the longest silence ({max(gaps):.1f} s) is between: {before[:110]!r}\n      and {after[:110]!r}")
    return {"wall": wall, "cpu": cpu, "silence": max(gaps), "help_wall": hw, "help_cpu": hc}


def make_demo(out: Path):
    """The demo log, written by this process (its own numba cache, not the measured one)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT / "fusion") + os.pathsep + os.environ.get("PYTHONPATH", ""))
    subprocess.run([sys.executable, str(ROOT / "examples" / "make_demo_log.py"), str(out)], env=env, check=True,
                   capture_output=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--top", type=int, default=15, help="kernels listed, costliest first (default 15)")
    ap.add_argument("--jobs", default=None, help="comma-separated job names (default: all)")
    ap.add_argument("--by-job", action="store_true", help="also the costliest kernels of each job")
    ap.add_argument("--numba-opt", default=None, help="NUMBA_OPT of the measured processes (default: numba's, 3)")
    ap.add_argument("--first-run", action="store_true",
                    help="only the first run of a new user: cold compare short (wall, CPU), cached --help start")
    ap.add_argument("--no-first-run", action="store_true", help="without the first-run figures")
    ap.add_argument("--first-run-modes", default="",
                    help="comma-separated first-run modes, run alternately: default (empty), serial "
                         "(IRSFUSION_PARALLEL_COMPILE=0: the cold compile in one process), split (=1: two processes "
                         "whatever the load), e.g. 'serial,split,serial,split'")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="irsfusion_bench_compile_") as tmp:
        tmp = Path(tmp)
        if not args.no_first_run:
            first_run(tmp, modes=tuple(m.strip() for m in args.first_run_modes.split(",")))
        if args.first_run:
            return 0
        make_demo(tmp / "demo")
        jl = jobs(tmp / "demo")
        if args.jobs:
            keep = {s.strip() for s in args.jobs.split(",")}
            jl = [j for j in jl if j[0] in keep]
        cache = tmp / "numba_cache"
        cache.mkdir()
        (tmp / "w1").mkdir()
        (tmp / "w2").mkdir()
        cold = child(jl, cache, tmp / "w1", twice=True, opt=args.numba_opt)
        n_files = sum(1 for _ in cache.rglob("*.nbi"))
        warm = child(jl, cache, tmp / "w2", twice=False, opt=args.numba_opt)

    print(f"first compile on a fresh install (empty NUMBA_CACHE_DIR), {os.cpu_count()} cores, CPU seconds of the "
          f"measuring process (wall in brackets); a job's compile = its first call - its second call")
    total = total_wall = 0.0
    for j in cold["jobs"]:
        (first, second), (wf, ws) = j["times"], j["walls"]
        total += first - second
        total_wall += wf - ws
        line(f"  {j['name']}: compiling (first call {first:.2f} s, second {second:.2f} s) [{wf - ws:.1f} s]", j["compile"])
    for j in cold["jobs"]:
        if j["name"] == "compare psi":
            row("first compile of `compare short` (its compile events, CPU)", j["compile"], 0, target_s=TARGET_S)
    k_total = sum(r["s"] for r in cold["kernels"].values())
    line("first compile of all kernels (numba's compile events, sum over the jobs)", k_total)
    line(f"  the same as sum(first call - second call) [wall {total_wall:.1f} s]", total)
    line("    of which holding the LLVM lock (optimisation, machine code)", sum(r["llvm"] for r in cold["kernels"].values()))
    line("fresh process: import irsfusion.cli (numba, numpy)", cold["import_s"])
    print(f"cache: {n_files} index files; second process: {warm['cache']['hits']} cache hits, "
          f"{warm['cache']['misses']} misses, {len(warm['kernels'])} kernels compiled "
          f"({sum(r['s'] for r in warm['kernels'].values()):.2f} s); wall of the processes {cold['wall_s']:.1f} s, "
          f"{warm['wall_s']:.1f} s")
    for jc, jw in zip(cold["jobs"], warm["jobs"]):
        line(f"  {jw['name']}: cached load + run (warm run {jc['times'][1]:.2f} s) [{jw['walls'][0]:.1f} s]"
             + ("" if not jw["notice"] else "  [compile notice printed]"), jw["times"][0])
    print(f"kernels compiled: {len(cold['kernels'])}, signatures: {sum(r['n'] for r in cold['kernels'].values())}; "
          f"the {args.top} costliest (CPU s, exclusive of the callees compiled inside them):")
    for name, r in sorted(cold["kernels"].items(), key=lambda kv: -kv[1]["s"])[:args.top]:
        print(f"  {name:<60s} {r['s']:7.2f} s  (LLVM {r['llvm']:5.2f} s)  {r['n']} signature{'s' if r['n'] != 1 else ''}")
    if args.by_job:
        for j in cold["jobs"]:
            ks = sorted(((r["jobs"][j["name"]], k) for k, r in cold["kernels"].items() if j["name"] in r.get("jobs", {})),
                        reverse=True)
            if ks:
                print(f"{j['name']}: {len(ks)} kernels, {sum(t for t, _ in ks):.2f} s; "
                      + ", ".join(f"{k} {t:.2f}" for t, k in ks[:12]))
    print("kernel groups (a kernel called from Python, CPU s with the callees compiled inside it), per job:")
    for j in cold["jobs"]:
        gs = sorted(((g[j["name"]], k) for k, g in cold["groups"].items() if j["name"] in g), reverse=True)
        print(f"  {j['name']}: {len(gs)} groups, {sum(t for t, _ in gs):.2f} s")
        for t, k in gs:
            print(f"      {k:<56s} {t:7.2f} s")
    multi = {k: r for k, r in cold["kernels"].items() if r["n"] > 1 and not k.startswith("numba.")}
    if multi:
        print("irsfusion kernels compiled for more than one signature:")
        for name, r in sorted(multi.items(), key=lambda kv: -kv[1]["s"]):
            print(f"  {name} ({r['s']:.2f} s):")
            for sig in r["sigs"]:
                print(f"      {sig}")
    if warm["kernels"]:
        print("compiled again in the second process (not cached):", ", ".join(sorted(warm["kernels"])))
    return 0


if __name__ == "__main__":
    sys.exit(main())
