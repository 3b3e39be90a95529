"""Two parts of a report build's CPU time (issue 26), each measured alone, where the whole
``irsfusion report`` process's time moves too much between runs on this shared machine to show
them (benchmarks/report_speed.py):

- the imports of a report process (the command line, the log error classes, ``irsfusion.report``
  and the chi-square band), in fresh processes of this checkout and, with ``--src DIR``, of another
  one (e.g. a checkout of the commit before, which imported ``irsfusion.logs`` and
  ``irsfusion.evaluation`` for the same), in turn;
- the PDF's close (matplotlib embedding the fonts) of one folder's pages in this process, with the
  report's lean font subsets (``report.pdf.lean_font_subsets``) and with matplotlib's own, in turn.

Prints the median CPU seconds and the load average.

    python benchmarks/report_parts.py FOLDER [--src BEFORE] [--reps 8]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

NEW = ("import irsfusion.cli, irsfusion.logerrors, irsfusion.report; "
       "from irsfusion.chisquare import nees_epoch_band; nees_epoch_band(9)")
OLD = ("import irsfusion.cli, irsfusion.logs, irsfusion.report; "
       "from irsfusion.evaluation import nees_epoch_band; nees_epoch_band(9)")


def child_cpu(code: str, env=None) -> float:
    """CPU s (user + system) of a fresh interpreter running ``code``."""
    p = subprocess.Popen([sys.executable, "-c", code], env=env)
    _, status, ru = os.wait4(p.pid, 0)
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"the child failed: {code}")
    return ru.ru_utime + ru.ru_stime


def imports(srcs: list[Path], reps: int) -> None:
    codes = [("this checkout", NEW, None)]
    for src in srcs:
        codes.append((str(src), OLD, dict(os.environ, PYTHONPATH=str(src.resolve() / "fusion"))))
    cpu = {name: [] for name, _, _ in codes}
    for _ in range(reps):
        for name, code, env in codes:
            cpu[name].append(child_cpu(code, env))
    for name, v in cpu.items():
        print(f"  imports of a report process, {name[-24:]:24s} {statistics.median(v):6.3f} s CPU "
              f"(min {min(v):.3f}, max {max(v):.3f})")


def font_close(folder: Path, reps: int) -> None:
    from matplotlib.backends.backend_pdf import PdfPages

    from irsfusion.report import build_figures, load_run
    from irsfusion.report import pdf as pm
    from irsfusion.report.style import style

    run = load_run(folder)
    cpu = {"lean font subsets": [], "matplotlib's subsets": []}
    for _ in range(reps):
        for k in cpu:
            figs = build_figures(run)
            with (pm.lean_font_subsets() if k.startswith("lean") else contextlib.nullcontext()), style():
                pdf = PdfPages(io.BytesIO())
                for f in figs:
                    pm.write_page(pdf, f)
                c = time.process_time()
                pdf.close()
                cpu[k].append(time.process_time() - c)
    for k, v in cpu.items():
        print(f"  PDF close (font embedding), {k:24s} {statistics.median(v):6.3f} s CPU "
              f"(min {min(v):.3f}, max {max(v):.3f})")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", type=Path, help="an output folder of irsfusion compare (e.g. of short)")
    ap.add_argument("--src", type=Path, action="append", default=[], help="another checkout's imports, in turn")
    ap.add_argument("--reps", type=int, default=8, help="runs of each (median; default 8)")
    args = ap.parse_args(argv)
    print(f"load average {os.getloadavg()[0]:.2f} (1 min) on {os.cpu_count()} cores; median of {args.reps}, in turn")
    imports(args.src, args.reps)
    font_close(args.folder, max(2, args.reps // 2))
    print(f"load average {os.getloadavg()[0]:.2f} (1 min) at the end")


if __name__ == "__main__":
    main()
