"""What a user waits for (issue 26), each as a whole fresh process with a warm numba cache: the PDF
of ``short`` from an existing output folder (target 8 s) and the cached start of
``irsfusion --help`` (target 0.5 s). Prints the median wall time and the median CPU time (user +
system of the process and its children) of several runs, and the load average when it ran: on
this shared 2-core machine the wall time doubles under load while the CPU time barely moves, so
the CPU figure is the one to compare against an idle machine's wall time.

    python benchmarks/bench_user.py [--reps 5]
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from benchrow import row  # noqa: E402


def _cli():
    exe = Path(sys.executable).with_name("irsfusion")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "irsfusion"]


def timed(argv, cwd, reps):
    """(median wall s, median CPU s) of ``argv`` run ``reps`` times as child processes."""
    walls, cpus = [], []
    for _ in range(reps):
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run(argv, cwd=cwd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        walls.append(time.perf_counter() - t0)
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpus.append((r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime))
    return statistics.median(walls), statistics.median(cpus)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=5)
    args = ap.parse_args(argv)
    cli = _cli()
    work = Path(tempfile.mkdtemp(prefix="irsfusion-bench-user-"))
    try:
        subprocess.run(cli + ["compare", "short", "--out", "cmp", "--quiet"], cwd=work, check=True,
                       stdout=subprocess.DEVNULL)  # the existing folder (and a warm cache)
        print(f"load average {os.getloadavg()[0]:.2f} (1 min) on {os.cpu_count()} cores; median of {args.reps} runs")
        wall, cpu = timed(cli + ["report", "cmp", "-o", "cmp.pdf", "--quiet"], work, args.reps)
        row("PDF of short from an existing folder, wall", wall, 0, target_s=8.0)
        row("  the same, CPU of the process", cpu, 0, target_s=8.0)
        wall, cpu = timed(cli + ["--help"], work, args.reps)
        row("irsfusion --help, cached start, wall", wall, 0, target_s=0.5)
        row("  the same, CPU of the process", cpu, 0, target_s=0.5)
        print(f"load average {os.getloadavg()[0]:.2f} (1 min) at the end")
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
