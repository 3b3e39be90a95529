"""The PDF report's speed (issue 26: "PDF of ``short`` from an existing folder <= 8 s"), on the four
kinds of output folder a user reports from:

- ``short``: ``irsfusion compare short``;
- ``default``: ``irsfusion compare`` (the default hour, 360,001 rows per table);
- ``montecarlo``: ``irsfusion montecarlo short --runs 4 --workers 1``;
- ``run``: a recorded log (``examples/make_demo_log.py`` then ``irsfusion run demo/demo_run.toml``).

Each report is built by a fresh ``irsfusion report FOLDER -o x.pdf --quiet`` process (warm numba
cache), ``--reps`` times; the script prints the median wall time, the median CPU time (user +
system of the child, from ``os.wait4``: less sensitive than the wall time to the load of other
jobs on this shared 2-core machine, so the figure to compare with an idle machine's wall time),
the peak resident memory of the child (``ru_maxrss``), the PDF's page count and size, and the load
average. ``--phases`` adds an in-process split of one build (import, load, build, layout, draw,
close) for the ``short`` folder.

    python benchmarks/report_speed.py                 # the four folders, made in a temporary dir
    python benchmarks/report_speed.py --keep /tmp/rb  # make (or reuse) the folders in /tmp/rb
    python benchmarks/report_speed.py --only short --reps 5 --phases
"""

from __future__ import annotations

import argparse
import io
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
KINDS = ("short", "default", "montecarlo", "run")


def _cli() -> list[str]:
    exe = Path(sys.executable).with_name("irsfusion")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "irsfusion"]


def make_folder(kind: str, work: Path) -> Path:
    """The output folder of ``kind`` in ``work`` (made once; reused when its summary.json exists)."""
    cli, out = _cli(), work / kind
    if (out / "summary.json").is_file():
        return out
    quiet = dict(cwd=work, check=True, stdout=subprocess.DEVNULL)
    if kind == "short":
        subprocess.run(cli + ["compare", "short", "--out", str(out), "--quiet"], **quiet)
    elif kind == "default":
        subprocess.run(cli + ["compare", "--out", str(out), "--quiet"], **quiet)
    elif kind == "montecarlo":
        subprocess.run(cli + ["montecarlo", "short", "--runs", "4", "--workers", "1", "--out", str(out), "--quiet"],
                       **quiet)
    elif kind == "run":
        subprocess.run([sys.executable, str(ROOT / "examples" / "make_demo_log.py"), str(work / "demo")], **quiet)
        subprocess.run(cli + ["run", str(work / "demo" / "demo_run.toml"), "--out", str(out), "--quiet"], **quiet)
    else:
        raise ValueError(f"kind: expected one of {', '.join(KINDS)}, got {kind!r}")
    return out


def pdf_pages(path: Path) -> int:
    """Page count of a PDF written by matplotlib (its page tree's /Count), without a PDF library."""
    m = re.findall(rb"/Type /Pages[^>]*?/Count (\d+)|/Count (\d+)[^>]*?/Type /Pages", path.read_bytes())
    return max(int(a or b) for a, b in m) if m else -1


def timed(argv: list[str], cwd: Path, reps: int, env=None):
    """(median wall s, median CPU s, max peak RSS MB) of ``argv`` run ``reps`` times as a child."""
    walls, cpus, rss = [], [], []
    for _ in range(reps):
        t0 = time.perf_counter()
        p = subprocess.Popen(argv, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)
        _, status, ru = os.wait4(p.pid, 0)
        walls.append(time.perf_counter() - t0)
        p.returncode = os.waitstatus_to_exitcode(status)
        if p.returncode != 0:
            raise SystemExit(f"{' '.join(argv)} failed ({p.returncode}): {p.stderr.read().decode()[-2000:]}")
        p.stderr.close()
        cpus.append(ru.ru_utime + ru.ru_stime)
        rss.append(ru.ru_maxrss / 1024.0)  # kB on Linux
    return statistics.median(walls), statistics.median(cpus), max(rss)


def phases(folder: Path) -> None:
    """One in-process build of ``folder``'s report, split into its phases (CPU s)."""
    c = time.process_time()
    from matplotlib.backends.backend_pdf import FigureCanvasPdf, PdfPages

    from irsfusion.report import load_run, pages_for
    from irsfusion.report.style import footer, style

    c_imp = time.process_time() - c
    c = time.process_time()
    run = load_run(folder)
    c_load = time.process_time() - c
    tot = dict(build=0.0, layout=0.0, draw=0.0)
    with style(), PdfPages(io.BytesIO()) as pdf:
        for i, p in enumerate(pages_for(run), 1):
            c0 = time.process_time()
            fig = p.build(run)
            footer(fig, f"page {i}")
            c1 = time.process_time()
            engine = fig.get_layout_engine()
            if engine is not None:
                engine.execute(fig)
                fig.set_layout_engine("none")
            c2 = time.process_time()
            FigureCanvasPdf(fig).print_pdf(pdf)
            c3 = time.process_time()
            tot["build"] += c1 - c0
            tot["layout"] += c2 - c1
            tot["draw"] += c3 - c2
        c = time.process_time()
    c_close = time.process_time() - c
    print(f"  phases (CPU s, one in-process build of {folder.name}): import {c_imp:.2f}, load {c_load:.2f}, "
          f"build {tot['build']:.2f}, layout {tot['layout']:.2f}, draw {tot['draw']:.2f}, "
          f"close (fonts) {c_close:.2f}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=3, help="builds per folder (median; default 3)")
    ap.add_argument("--only", default=",".join(KINDS), help=f"comma-separated folders of {', '.join(KINDS)}")
    ap.add_argument("--keep", type=Path, help="make (or reuse) the folders here instead of a temporary directory")
    ap.add_argument("--phases", action="store_true", help="also split one in-process build of short into phases")
    ap.add_argument("--src", type=Path, action="append", default=[],
                    help="also time the report of another checkout (its fusion/ first on PYTHONPATH, e.g. a "
                         "worktree of the commit before; repeatable): before/after in one run, under the same load")
    args = ap.parse_args(argv)
    kinds = [k.strip() for k in args.only.split(",") if k.strip()]
    bad = [k for k in kinds if k not in KINDS]
    if bad:
        ap.error(f"--only: unknown folder(s) {', '.join(bad)} (expected {', '.join(KINDS)})")
    work = args.keep or Path(tempfile.mkdtemp(prefix="irsfusion-report-speed-"))
    work.mkdir(parents=True, exist_ok=True)
    try:
        folders = {k: make_folder(k, work) for k in kinds}
        print(f"load average {os.getloadavg()[0]:.2f} (1 min) on {os.cpu_count()} cores; median of {args.reps} "
              f"builds each, fresh process each, "
              f"the checkouts in turn")
        import irsfusion

        codes = [("this checkout", _cli(), None, Path(irsfusion.__file__).parents[2])]
        for src in args.src:
            env = dict(os.environ, PYTHONPATH=str(src.resolve() / "fusion"))
            codes.append((str(src), [sys.executable, "-m", "irsfusion"], env, src.resolve()))
        print(f"{'code':24s} {'folder':12s} {'wall s':>8s} {'CPU s':>8s} {'peak MB':>8s} {'pages':>6s} {'PDF kB':>8s}")
        for k, folder in folders.items():
            # the checkouts take turns, one build each per round, so that a change in the other jobs'
            # load during the run falls on all of them alike
            runs = {ci: ([], [], []) for ci in range(len(codes))}
            for _ in range(args.reps):
                for ci, (name, cli, env, _) in enumerate(codes):
                    pdf = work / f"{k}_{ci}.pdf"
                    for acc, v in zip(runs[ci], timed(cli + ["report", str(folder), "-o", str(pdf), "--quiet",
                                                             "--overwrite"], work, 1, env)):
                        acc.append(v)
            for ci, (name, cli, env, _) in enumerate(codes):
                pdf = work / f"{k}_{ci}.pdf"
                walls, cpus, rss = runs[ci]
                target = "  (target 8 s)" if k == "short" else ""
                print(f"{name[-24:]:24s} {k:12s} {statistics.median(walls):8.2f} {statistics.median(cpus):8.2f} "
                      f"{max(rss):8.0f} {pdf_pages(pdf):6d} {pdf.stat().st_size / 1024:8.0f}{target}", flush=True)
        if args.phases and "short" in folders:
            phases(folders["short"])
        print(f"load average {os.getloadavg()[0]:.2f} (1 min) at the end")
    finally:
        if args.keep is None:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
