"""Monte Carlo and streamed-run benchmarks (issue 15): prints, in the style of bench.py's rows,
with target and ratio,

* the wall time of ``irsfusion montecarlo SCENARIO --runs N --workers 2 --out DIR`` (a fresh
  process, as a user runs it; covariance analysis and writing included) and its CPU time;
* the split of one run (median over a few seeds in this process, warm): simulation, free-inertial,
  aided filter loop, aided evaluation (errors, NEES, summary), reduction to the statistics'
  inputs, pickling of the result; the per-campaign parts: worker start (spawn, import, compiled
  kernels loaded), truth trajectory (once per worker), covariance analysis (one task), and the
  statistics over the runs with the writing of the files;
* a 10-h 200-Hz streamed run (free + aided, :func:`irsfusion.streamsim.run_streamed`) of the
  default flight stretched by a long cruise, wall time and peak resident memory measured in a
  fresh process (``resource.getrusage`` of that process).

    python benchmarks/bench_mc.py                 # 100 runs, 10-h streamed run
    python benchmarks/bench_mc.py --runs 10 --stream-hours 1   # a quick check
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import pickle
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))

from benchrow import row  # noqa: E402  (the figure layout of the bench scripts)

MC_TARGET_S = 60.0  # issue 15: 100 runs of the default hour on 2 cores
STREAM_TARGET_S = 40.0  # 10 h at 200 Hz, free + aided
STREAM_TARGET_MB = 500.0


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "fusion")] + [p for p in [env.get("PYTHONPATH")] if p])
    return env


def long_scenario(sc, hours: float, rate_hz: float):
    """The scenario ``sc`` stretched to ``hours`` by a straight cruise inserted after its first
    cruise segment, at IMU rate ``rate_hz`` (its GPS outages kept)."""
    from irsfusion.trajectory import Segment

    segs = list(sc.segments)
    extra = hours * 3600.0 - sc.duration_s
    if extra > 0:
        i = next((k for k, s in enumerate(segs) if s.kind == "cruise"), len(segs) - 1)
        segs.insert(i + 1, Segment(kind="cruise", duration_s=extra))
    return dataclasses.replace(sc, segments=tuple(segs), imu=dataclasses.replace(sc.imu, rate_hz=rate_hz))


def peak_rss_mb() -> float:
    """This process's peak resident memory: VmHWM of /proc/self/status (Linux; getrusage's
    ru_maxrss would include the parent's size at fork, kept across exec), else ru_maxrss."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def stream_child(hours, rate_hz, chunk_s, scenario):
    """Run in a fresh process: the streamed run; prints one JSON line."""
    t0 = time.perf_counter()
    from irsfusion.scenario import load_scenario
    from irsfusion.streamsim import run_streamed

    t_imp = time.perf_counter() - t0
    sc = long_scenario(load_scenario(scenario), hours, rate_hz)
    t1 = time.perf_counter()
    phases = {}
    res = run_streamed(sc, chunk_s=chunk_s, timings=phases)
    wall = time.perf_counter() - t1
    ru = resource.getrusage(resource.RUSAGE_SELF)
    a = res.summary["aided"]
    print(json.dumps({"wall_s": wall, "import_s": t_imp, "maxrss_mb": peak_rss_mb(), "samples": res.samples,
                      "chunks": res.chunks, "cpu_s": ru.ru_utime + ru.ru_stime, "phases": phases,
                      "aided_hor_rms_m": a["horizontal_error_m"]["rms"], "nees_mean": a.get("nees_mean"),
                      "free_drift_nmi_per_h": res.summary["free"]["drift_nmi_per_h"]}))


def mc_cli(scenario, runs, workers):
    """Wall and CPU (this process's children) of the montecarlo command in a fresh process."""
    with tempfile.TemporaryDirectory() as d:
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "irsfusion.cli", "montecarlo", scenario, "--runs", str(runs),
                        "--workers", str(workers), "--out", str(Path(d) / "mc"), "--quiet"], check=True, env=_env(),
                       capture_output=True)
        wall = time.perf_counter() - t0
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        return wall, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime), r1.ru_maxrss / 1024.0


def run_split(sc, seeds):
    """Median CPU seconds (process time: robust on a shared machine) of each part of one Monte Carlo
    run (montecarlo.run_task's pieces)."""
    from irsfusion import montecarlo as mc
    from irsfusion import pipeline
    from irsfusion.navigator import aided_start, filter_setup, run_aided_chunk
    from irsfusion.simulate import simulate

    mc.retain_heap()  # as the campaign's workers do
    tr = pipeline.scenario_truth(sc)
    cfg = pipeline.filter_config(sc, None)
    mc.run_task(sc, seeds[0])  # warm
    parts = {k: [] for k in ("simulation", "free", "aided loop", "aided loop without GPS", "gps epochs",
                             "aided evaluation", "reduce", "pickle", "run_task")}
    for s in seeds:
        t = time.process_time()
        sim = simulate(sc, seed=s, truth=tr)
        parts["simulation"].append(time.process_time() - t)
        t = time.process_time()
        free = pipeline.run_free_inertial(sim)
        parts["free"].append(time.process_time() - t)
        t = time.process_time()
        aided = pipeline.aided_from_sim(sim, cfg)
        whole = time.process_time() - t
        setup = filter_setup(cfg, sim.specs.filter_imu, sim.specs.filter_gps, sim.specs.filter_baro)
        st0 = aided_start(tr.t, sim.imu.dtheta, sim.imu.dv, sim.dt, sim.nav0(), setup)
        t = time.process_time()
        run_aided_chunk(tr.t, sim.imu.dtheta, sim.imu.dv, sim.dt, st0, setup, sim.gps, sim.baro,
                        sc.gps.lever_arm_m, cfg.gps_velocity, final=True)
        loop = time.process_time() - t
        t = time.process_time()  # the same loop without GPS: the per-sample part (mechanization, P, baro)
        run_aided_chunk(tr.t, sim.imu.dtheta, sim.imu.dv, sim.dt, st0, setup, None, sim.baro,
                        sc.gps.lever_arm_m, cfg.gps_velocity, final=True)
        parts["aided loop without GPS"].append(time.process_time() - t)
        parts["gps epochs"].append(len(sim.gps))
        parts["aided loop"].append(loop)
        parts["aided evaluation"].append(max(whole - loop, 0.0))
        t = time.process_time()
        stats = mc.reduce_run(sim, free, aided, 1.0)
        parts["reduce"].append(time.process_time() - t)
        t = time.process_time()
        blob = pickle.dumps(stats)
        pickle.loads(blob)
        parts["pickle"].append(time.process_time() - t)
        t = time.process_time()
        mc.run_task(sc, s)
        parts["run_task"].append(time.process_time() - t)
    return {k: statistics.median(v) for k, v in parts.items()}, stats, len(blob)


def campaign_parts(sc, stats, runs):
    """Seconds of the per-campaign parts: statistics + writing for ``runs`` runs (copies of one
    run's reduction with the campaign's seeds), the covariance analysis, the truth."""
    from irsfusion import montecarlo as mc
    from irsfusion import trajectory
    from irsfusion.covariance import covariance_analysis

    t = time.perf_counter()
    cov = covariance_analysis(sc)
    t_cov = time.perf_counter() - t
    copies = [dataclasses.replace(stats, seed=sc.seed + i) for i in range(runs)]
    t = time.perf_counter()
    camp = mc.campaign_from_runs(sc, sc.seed, sc.filter.error_model, 1.0, copies, cov)
    with tempfile.TemporaryDirectory() as d:
        mc.write_campaign(Path(d) / "mc", camp)
    t_stats = time.perf_counter() - t
    t = time.perf_counter()
    trajectory.generate(sc.initial, sc.segments, sc.dt)
    t_truth = time.perf_counter() - t
    return t_cov, t_stats, t_truth


def worker_start():
    """A fresh process importing what a campaign worker imports and loading the compiled kernels."""
    code = ("import irsfusion.montecarlo, irsfusion.pipeline, irsfusion.navigator, irsfusion.filtercore, "
            "irsfusion.strapdown, irsfusion.trajectory, irsfusion.sensors.imu")
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], check=True, env=_env(), capture_output=True)
    return time.perf_counter() - t0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=100, help="Monte Carlo runs (default 100; fewer for a quick check)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--scenario", default="algiers")
    ap.add_argument("--split-runs", type=int, default=3, help="seeds for the per-run split (median)")
    ap.add_argument("--stream-hours", type=float, default=10.0)
    ap.add_argument("--stream-rate-hz", type=float, default=200.0)
    ap.add_argument("--chunk-s", type=float, default=60.0)
    ap.add_argument("--skip-mc", action="store_true")
    ap.add_argument("--skip-stream", action="store_true")
    ap.add_argument("--stream-child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.stream_child:
        return stream_child(args.stream_hours, args.stream_rate_hz, args.chunk_s, args.scenario)

    from irsfusion.scenario import load_scenario

    sc = load_scenario(args.scenario)
    n = int(round(sc.duration_s * sc.imu.rate_hz))
    print(f"scenario {sc.name}: {sc.duration_s:.0f} s at {sc.imu.rate_hz:g} Hz = {n} IMU samples; "
          f"{os.cpu_count()} cores; load average {os.getloadavg()[0]:.2f}")
    if not args.skip_mc:
        wall, cpu, rss = mc_cli(args.scenario, args.runs, args.workers)
        scale = 100.0 / args.runs
        row(f"Monte Carlo {args.runs} runs, {args.workers} workers (fresh CLI process)", wall, 0,
            target_s=MC_TARGET_S / scale)
        row(f"  CPU time of it (all processes), {cpu / args.runs:.2f} s per run", cpu, 0)
        print(f"  peak resident memory of its largest process: {rss:.0f} MB")
        split, stats, nbytes = run_split(sc, [sc.seed + 1000 + i for i in range(args.split_runs)])
        print(f"per run (CPU seconds, median of {args.split_runs} seeds, one process, warm):")
        for k in ("simulation", "free", "aided loop", "aided evaluation", "reduce", "pickle", "run_task"):
            row(f"  {k}" + (f" ({nbytes / 1e6:.1f} MB)" if k == "pickle" else ""), split[k], n)
            if k == "aided loop":
                epoch = (split["aided loop"] - split["aided loop without GPS"]) / split["gps epochs"]
                row("    of which without GPS (per-sample part: mechanization, P grid, baro)",
                    split["aided loop without GPS"], n)
                print(f"    GPS epochs: {split['gps epochs']:.0f}, {epoch * 1e6:.0f} us each (the lead's per-epoch path)")
        other = split["run_task"] - sum(split[k] for k in ("simulation", "free", "aided loop", "aided evaluation",
                                                           "reduce"))
        row("  rest of run_task (compare summary)", max(other, 0.0), n)
        t_cov, t_stats, t_truth = campaign_parts(sc, stats, args.runs)
        t_start = worker_start()
        print("per campaign:")
        row("  worker start: spawn, import, kernels from cache (each worker)", t_start, 0)
        row("  truth trajectory (once per worker)", t_truth, 0)
        row("  covariance analysis (one task)", t_cov, 0)
        row(f"  statistics over {args.runs} runs and writing the files", t_stats, 0)
        ideal = (args.runs * split["run_task"] + t_cov) / args.workers + t_start + t_truth + t_stats
        row(f"  => expected wall on {args.workers} idle cores", ideal, 0, target_s=MC_TARGET_S / scale)
    if not args.skip_stream:
        cmd = [sys.executable, str(Path(__file__).resolve()), "--stream-child", "--stream-hours", str(args.stream_hours),
               "--stream-rate-hz", str(args.stream_rate_hz), "--chunk-s", str(args.chunk_s), "--scenario", args.scenario]
        p = subprocess.run(cmd, check=True, env=_env(), capture_output=True, text=True)
        r = json.loads(p.stdout.strip().splitlines()[-1])
        frac = args.stream_hours / 10.0 * args.stream_rate_hz / 200.0
        row(f"streamed {args.stream_hours:g} h at {args.stream_rate_hz:g} Hz, free + aided ({r['chunks']} chunks)",
            r["wall_s"], r["samples"], target_s=STREAM_TARGET_S * frac)
        print(f"  peak resident memory {r['maxrss_mb']:.0f} MB   target {STREAM_TARGET_MB:g} MB  "
              f"ratio {r['maxrss_mb'] / STREAM_TARGET_MB:5.2f}   (CPU {r['cpu_s']:.1f} s, import {r['import_s']:.1f} s; "
              f"aided horizontal RMS {r['aided_hor_rms_m']:.2f} m, ANEES {r['nees_mean']:.2f}, "
              f"free drift {r['free_drift_nmi_per_h']:.1f} NM/h)")
        for k, v in r["phases"].items():
            row(f"  {k}", v, r["samples"])


if __name__ == "__main__":
    main()
