"""Where the test suite's time goes (issue 26: "the test suite under 5 min on this machine when it
is idle, under 10 min under the load of another job").

Runs the README's test command (``python -m pytest -q -n 2 --dist loadfile``, or the files given)
with a small pytest plugin in each worker that records, per test, the wall time and the CPU time
of the worker and of its waited-for children (``getrusage`` SELF + CHILDREN: the subprocesses of
tests/test_examples.py, tests/test_cli.py, Monte Carlo workers), setup and teardown included,
then prints

- each file's CPU and wall seconds and the worker that ran it, costliest first;
- each worker's busy time (the sum of its tests' wall times) and its span (first test's start to
  last test's end): the suite ends when the slower worker ends, so the two should be close
  (tests/conftest.py's COSTLIEST_FIRST is the order the workers take the files in);
- the whole run's wall and CPU time (``os.wait4`` of the pytest process: user + system of it and
  every child) and the load average before and after (a shared machine: compare CPU times and
  same-run ratios, quote the load beside every wall time).

``--cold`` runs on an empty numba cache folder (a fresh clone's CI: every kernel is compiled
once in the run, by the first worker that needs it, tests/conftest.py); by default the user's
cache (warm after any earlier run).

    python benchmarks/suite_profile.py --cold                      # the whole suite, as CI runs it
    python benchmarks/suite_profile.py tests/test_summaries.py -n 0 # one file in this process
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

PLUGIN = '''
import json, os, resource, time
import pytest


def _cpu():
    a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    c0, w0 = _cpu(), time.time()
    yield
    with open(os.path.join(os.environ["SUITE_PROFILE_DIR"], os.environ.get("PYTEST_XDIST_WORKER", "main") + ".jsonl"),
              "a") as f:
        f.write(json.dumps({"id": item.nodeid, "cpu": _cpu() - c0, "t0": w0, "t1": time.time()}) + "\\n")
'''


def summarize(folder: Path) -> tuple[list, dict]:
    """(files: (file, worker, cpu_s, wall_s) costliest first, workers: name -> (busy_s, span_s, cpu_s))."""
    files, workers = collections.defaultdict(lambda: [None, 0.0, 0.0]), {}
    for path in sorted(folder.glob("*.jsonl")):
        rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
        if not rows:
            continue
        for r in rows:
            f = files[r["id"].split("::")[0]]
            f[0], f[1], f[2] = path.stem, f[1] + r["cpu"], f[2] + r["t1"] - r["t0"]
        workers[path.stem] = (sum(r["t1"] - r["t0"] for r in rows), max(r["t1"] for r in rows) - min(r["t0"] for r in rows),
                              sum(r["cpu"] for r in rows))
    out = sorted(((k, *v) for k, v in files.items()), key=lambda x: -x[2])
    return out, workers


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("tests", nargs="*", help="test files (default: the whole suite)")
    ap.add_argument("-n", default="2", help="pytest-xdist workers (0: in this process; default 2, the README's)")
    ap.add_argument("--cold", action="store_true", help="an empty numba cache folder (a fresh clone's CI)")
    ap.add_argument("--top", type=int, default=30, help="files to print (default 30)")
    args = ap.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix="suite-profile-"))
    (work / "plug").mkdir()
    (work / "plug" / "suite_profile_plugin.py").write_text(PLUGIN)
    (work / "rows").mkdir()
    env = dict(os.environ, SUITE_PROFILE_DIR=str(work / "rows"),
               PYTHONPATH=os.pathsep.join([str(work / "plug")] + ([os.environ["PYTHONPATH"]] if os.environ.get("PYTHONPATH") else [])))
    if args.cold:
        env["NUMBA_CACHE_DIR"] = str(work / "numba_cache")
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "suite_profile_plugin", *args.tests]
    if args.n != "0":
        cmd += ["-n", args.n, "--dist", "loadfile"]
    load0 = os.getloadavg()
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env)
    _, status, ru = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    load1 = os.getloadavg()
    files, workers = summarize(work / "rows")
    print(f"\n{'file':58s} {'worker':>7s} {'cpu_s':>8s} {'wall_s':>8s}")
    for name, w, cpu, wl in files[: args.top]:
        print(f"{name:58s} {w:>7s} {cpu:8.1f} {wl:8.1f}")
    for w, (busy, span, cpu) in sorted(workers.items()):
        print(f"worker {w}: busy {busy:.1f} s, span {span:.1f} s, CPU (with its children) {cpu:.1f} s")
    print(f"whole run: wall {wall:.1f} s, CPU {ru.ru_utime + ru.ru_stime:.1f} s (pytest and every child), "
          f"exit status {os.waitstatus_to_exitcode(status)}; load average before {load0[0]:.2f} / after "
          f"{load1[0]:.2f} ({load1[1]:.2f} over 5 min); {'empty' if args.cold else 'the user'}'s numba cache; "
          f"rows in {work / 'rows'}")
    return 0 if os.waitstatus_to_exitcode(status) == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
