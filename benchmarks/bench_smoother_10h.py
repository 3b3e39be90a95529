"""The RTS smoother on a long streamed recorded log (issue 11): memory and time of
``irsfusion run RUNFILE --chunk-rows N [--smooth]`` on a 10-h 200-Hz log set.

    PYTHONPATH=fusion python benchmarks/bench_smoother_10h.py                  # 10 h at 200 Hz
    PYTHONPATH=fusion python benchmarks/bench_smoother_10h.py --hours 0.5      # a quick check
    PYTHONPATH=fusion python benchmarks/bench_smoother_10h.py --hours 2 --keep /tmp/logs2h

The log set is simulated and written chunk by chunk, never holding the whole run: the default
flight (scenarios/algiers.toml: tactical IMU, GPS 1 Hz with velocity, baro 10 Hz, seeded)
stretched to ``--hours`` by a straight cruise inserted after its first cruise segment (the
Algiers departure, then west-south-west over the Atlantic: 36.7 N 3.2 E to about 24.6 N 49.7 W
in 10 h, far from the poles and inside the simulator's domain, :mod:`irsfusion.domain`), the IMU
at ``--rate-hz``. Truth by :func:`irsfusion.trajectory.generate_chunks`, IMU errors by
:class:`irsfusion.sensors.imustream.ImuStream`, GPS and baro errors drawn for the whole flight
(a few MB) and applied per chunk (the pieces of :func:`irsfusion.streamsim.run_streamed`), each
chunk appended to ``imu.csv`` (increments in sensor axes x-right, y-forward, z-up, as
examples/make_demo_log.py), ``truth.csv`` (at ``--truth-rate-hz``), then ``gps.csv`` (with sd
columns) and ``baro.csv``; the log set goes to a temporary folder under /tmp (removed at the
end unless ``--keep``). The files equal those of :func:`irsfusion.recorded.write_sim_logs` on the
whole-run simulation with the same seed (checked on a 0.1-h flight with the truth at 200 Hz: every
value of the four files equal).

Then, after a warm-up run on a 0.1-h log (the compiled kernels loaded into the numba cache, or
compiled on a first run), ``irsfusion run --chunk-rows N --output-rate-hz HZ`` runs twice in a
fresh process under ``/usr/bin/time -v`` (peak resident set size, wall), without and with
``--smooth``. The child wraps the functions doing each phase
(inclusive wall time): the forward aided pass (every ``navigator.run_aided_chunk`` call, with
the store's spill to .npy when smoothing, ``ForwardStore.add_chunk`` also apart), the
free-inertial kernel, the backward pass (``smoother.rts.backward_rows``: reverse chunks, on the
output rows and the NEES epochs) with the correction of the rows (``correct_nav``), the whole
smoothed evaluation (``StreamSmoother.finish``), and the writing; and records its peak resident
memory (VmHWM) at the end of the chunk loop, after the evaluation and after the writing. Prints
the rows in the style of benchmarks/bench.py, the store's size on disk and the output's size.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from benchrow import row  # noqa: E402  (the figure layout of the bench scripts)
from bench_logs import RUNFILE_TABLES  # noqa: E402  (the same run file tables)

SEED = 1111
AXES = ("y", "x", "-z")  # body FRD x = sensor y, body y = sensor x, body z = -sensor z (make_demo_log.py)

RUNFILE = """# {hours:g}-h {rate:g}-Hz tactical IMU log written by benchmarks/bench_smoother_10h.py (seed {seed})
name = "bench_smoother_long"
description = "default flight stretched by a long cruise, as a recorded log"

""" + RUNFILE_TABLES


def long_scenario(sc, hours: float, rate_hz: float):
    """The scenario ``sc`` stretched to ``hours`` by a straight cruise inserted after its first
    cruise segment, at IMU rate ``rate_hz`` (as benchmarks/bench_mc.py)."""
    import dataclasses

    from irsfusion.trajectory import Segment

    segs = list(sc.segments)
    extra = hours * 3600.0 - sc.duration_s
    if extra > 0:
        i = next((k for k, s in enumerate(segs) if s.kind == "cruise"), len(segs) - 1)
        segs.insert(i + 1, Segment(kind="cruise", duration_s=extra))
    elif extra < 0:  # shorter than the default flight: the flight cut (its segments kept while they fit)
        left, cut = hours * 3600.0, []
        for s in segs:
            if left <= 0:
                break
            cut.append(dataclasses.replace(s, duration_s=min(s.duration_s, left)))
            left -= s.duration_s
        segs = cut
    return dataclasses.replace(sc, segments=tuple(segs), imu=dataclasses.replace(sc.imu, rate_hz=rate_hz))


def _in(idx, k0, k1):
    """Positions of the sorted epoch indices ``idx`` inside (k0, k1] (as streamsim._in)."""
    import numpy as np

    return np.searchsorted(idx, k0, side="right"), np.searchsorted(idx, k1, side="right")


def build_logs(out_dir, hours: float, rate_hz: float, truth_rate_hz: float, seed: int = SEED,
               chunk_s: float = 600.0) -> tuple[Path, int]:
    """Simulate the stretched flight chunk by chunk and write it as a recorded log set with a
    run file into ``out_dir``; returns (run file, IMU rows)."""
    import numpy as np
    import pandas as pd

    from irsfusion import logs, outputs, trajectory
    from irsfusion.columns import BARO_COLUMNS, GPS_COLUMNS, GPS_SD_COLUMNS, GPS_VEL_COLUMNS
    from irsfusion.domain import check_flight
    from irsfusion.scenario import load_scenario
    from irsfusion.sensors import baro as baro_mod
    from irsfusion.sensors import gps as gps_mod
    from irsfusion.sensors.imustream import ImuStream
    from irsfusion.simulate import rng_streams
    from irsfusion.specs import Specs
    from irsfusion.tablefile import TableWriter

    sc = long_scenario(load_scenario(None), hours, rate_hz)
    check_flight(sc.initial, sc.segments, "bench_smoother_10h long flight")
    specs = Specs.from_scenario(sc)
    dt = sc.dt
    n = trajectory.n_samples(sc.segments, dt)
    chunk = max(1, int(round(chunk_s / dt)))
    tstep = max(1, int(round(rate_hz / truth_rate_hz)))
    rng = rng_streams(seed)
    imu = ImuStream(specs.imu, rng["imu"], n, dt)
    events = gps_mod.GpsEvents(outages=sc.gps.outages, jumps=sc.gps.jumps, outliers=sc.gps.outliers)
    g_idx = gps_mod.grid_epoch_indices(n + 1, dt, specs.gps.rate_hz)
    g_err = gps_mod.gps_errors(g_idx * dt, specs.gps, events, rng["gps"])
    b_idx = gps_mod.grid_epoch_indices(n + 1, dt, specs.baro.rate_hz)
    b_err = baro_mod.baro_errors(b_idx.size, specs.baro, rng["baro"])
    lever = np.asarray(sc.gps.lever_arm_m, float)
    mat_bs = logs.AxesMapping(AXES).mat_bs
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    gps_parts, baro_parts = [], []
    with TableWriter(out / "imu.csv") as w_imu, TableWriter(out / "truth.csv") as w_tr:
        for k0, piece in trajectory.generate_chunks(sc.initial, sc.segments, dt, chunk, extra=1):
            k1 = min(k0 + chunk, n)
            j = k1 - k0
            o = imu.corrupt(piece.dtheta[:j], piece.dv[:j])
            # increments in sensor axes: vec_s = mat_bs^T vec_b (recorded/export.write_sim_logs)
            w_imu.write(outputs.imu_frame(piece.t[1:j + 1], o.dtheta @ mat_bs, o.dv @ mat_bs))
            ks = np.arange(k0 if k0 == 0 else k0 + 1, k1 + 1)
            w_tr.write(outputs.truth_frame(piece, ks[ks % tstep == 0] - k0))
            a, b = _in(g_idx, k0 - 1 if k0 == 0 else k0, k1)
            gps_parts.append(gps_mod.gps_fixes(
                piece.t, piece.lat, piece.lon, piece.alt, piece.vel_n[:, 0], piece.vel_n[:, 1], piece.vel_n[:, 2],
                piece.quat_nb, lever, specs.gps, events, g_idx[a:b] - k0, tuple(e[a:b] if e is not None else None for e in g_err)))
            a, b = _in(b_idx, k0 - 1 if k0 == 0 else k0, k1)
            baro_parts.append(baro_mod.baro_readings(b_idx[a:b] * dt, piece.alt[b_idx[a:b] - k0], specs.baro,
                                                     (b_err[0], b_err[1][a:b], b_err[2][a:b])))
    gps = pd.concat(gps_parts, ignore_index=True)
    s_ne, s_d = specs.gps.position_sigma_m(include_gm=True)
    gps["sd_north_m"], gps["sd_east_m"], gps["sd_down_m"] = s_ne, s_ne, s_d
    vel = [c for c in GPS_VEL_COLUMNS if c in gps.columns]
    baro = pd.concat(baro_parts, ignore_index=True)
    outputs.write_outputs(out, {"gps": gps[list(GPS_COLUMNS + GPS_SD_COLUMNS) + vel], "baro": baro[list(BARO_COLUMNS)]})
    rf = out / "bench_run.toml"
    rf.write_text(RUNFILE.format(hours=hours, rate=rate_hz, seed=seed))
    return rf, n


def _vm_hwm_mb() -> float:
    """This process's peak resident memory so far (VmHWM, Linux)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def child(argv):
    """In the fresh process: ``irsfusion run`` (cli.main) with its phases timed; the figures go
    as JSON to the file named by the first argument."""
    import irsfusion.cli as cli
    import irsfusion.navigator as navigator
    import irsfusion.recorded.smoothing as smoothing
    import irsfusion.recorded.stream as stream
    from irsfusion.smoother.store import ForwardStore

    report_path, args = argv[0], argv[1:]
    tim, marks = {}, {}

    def wrap(owner, name, key, mark=None):
        fn = getattr(owner, name)

        def timed(*a, **kw):
            if mark is not None:
                marks.setdefault(f"{mark}_start", _vm_hwm_mb())
            t0 = time.perf_counter()
            try:
                return fn(*a, **kw)
            finally:
                tim[key] = tim.get(key, 0.0) + time.perf_counter() - t0
                if mark is not None:
                    marks[f"{mark}_end"] = _vm_hwm_mb()

        setattr(owner, name, timed)

    wrap(navigator, "run_aided_chunk", "forward_aided")
    wrap(ForwardStore, "add_chunk", "store_spill")
    wrap(stream, "run_free_chunk", "free")
    wrap(smoothing, "backward_rows", "backward")
    wrap(smoothing, "correct_nav", "correct_rows")
    wrap(smoothing.StreamSmoother, "finish", "smoothed_evaluation")
    wrap(stream.AidedStream, "finish", "aided_evaluation", mark="evaluation")
    wrap(cli, "_write", "writing", mark="writing")
    t0 = time.perf_counter()
    rc = cli.main(args)
    tim["total"] = time.perf_counter() - t0
    Path(report_path).write_text(json.dumps({"rc": rc, "t": tim, "hwm_mb": marks, "hwm_end_mb": _vm_hwm_mb()}))
    return rc or 0


def _time_v(stderr: str) -> dict:
    out = {}
    m = re.search(r"Maximum resident set size \(kbytes\): (\d+)", stderr)
    out["maxrss_mb"] = int(m.group(1)) / 1024.0 if m else float("nan")
    m = re.search(r"Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): ([\d:.]+)", stderr)
    if m:
        parts = [float(x) for x in m.group(1).split(":")]
        out["wall_s"] = sum(p * 60 ** i for i, p in enumerate(reversed(parts)))
    return out


def du(path: Path) -> int:
    return sum(f.stat().st_size for f in Path(path).rglob("*") if f.is_file())


def run_once(rf: Path, out: Path, chunk_rows: int, smooth: bool, output_rate_hz: float = 10.0) -> dict:
    import irsfusion

    env = dict(os.environ)  # the fresh process imports the irsfusion this one runs
    src = str(Path(irsfusion.__file__).resolve().parents[1])
    env["PYTHONPATH"] = os.pathsep.join([src] + [p for p in [env.get("PYTHONPATH")] if p])
    rep = out.parent / f".{out.name}.json"
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", str(rep), "run", str(rf), "--out", str(out),
           "--chunk-rows", str(chunk_rows), "--output-rate-hz", f"{output_rate_hz:g}", "--quiet"] + (["--smooth"] if smooth else [])
    timev = shutil.which("time") and Path("/usr/bin/time").exists()
    t0 = time.perf_counter()
    p = subprocess.run((["/usr/bin/time", "-v"] if timev else []) + cmd, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        sys.stderr.write(p.stdout + p.stderr)
        raise SystemExit(f"irsfusion run failed (exit {p.returncode})")
    r = json.loads(rep.read_text())
    rep.unlink()
    r.update(_time_v(p.stderr) if timev else {"maxrss_mb": r["hwm_end_mb"], "wall_s": wall})
    r["summary"] = json.loads((out / "summary.json").read_text())
    r["out_bytes"] = du(out)
    r["stdout"] = p.stdout
    return r


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] == "--child":
        return child(argv[1:])
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=10.0, help="flight duration (default 10)")
    ap.add_argument("--rate-hz", type=float, default=200.0, help="IMU rate (default 200)")
    ap.add_argument("--truth-rate-hz", type=float, default=10.0, help="rate of truth.csv (default 10: the output rate)")
    ap.add_argument("--chunk-rows", type=int, default=100_000, help="irsfusion run --chunk-rows (default 100000)")
    ap.add_argument("--output-rate-hz", type=float, default=10.0, help="irsfusion run --output-rate-hz (default 10)")
    ap.add_argument("--seed", type=int, default=SEED)
    ap.add_argument("--keep", default=None, metavar="DIR", help="build the log set into DIR and keep it")
    ap.add_argument("--logs", default=None, metavar="DIR", help="an existing log set (DIR/bench_run.toml)")
    ap.add_argument("--no-warm", action="store_true", help="no warm-up run (the first run may compile kernels)")
    ap.add_argument("--only", choices=("plain", "smooth"), default=None, help="one of the two runs only")
    args = ap.parse_args(argv)
    tmp = None
    if args.logs or args.keep:
        base = Path(args.logs or args.keep)
    else:
        tmp = base = Path(tempfile.mkdtemp(prefix="bench_smoother_10h-", dir="/tmp" if Path("/tmp").is_dir() else None))
    try:
        if args.logs:
            rf = base / "bench_run.toml"
            n_imu = sum(1 for _ in open(base / "imu.csv")) - 1
            print(f"log set {base}: {n_imu} IMU rows")
        else:
            t0 = time.perf_counter()
            rf, n_imu = build_logs(base, args.hours, args.rate_hz, args.truth_rate_hz, args.seed)
            t_b = time.perf_counter() - t0
            print(f"log set {base}: {args.hours:g} h at {args.rate_hz:g} Hz, {n_imu} IMU rows, truth at "
                  f"{args.truth_rate_hz:g} Hz, seed {args.seed}; built in {t_b:.1f} s; imu.csv "
                  f"{(base / 'imu.csv').stat().st_size / 1e9:.2f} GB; {os.cpu_count()} cores")
        if not args.no_warm:  # compiled kernels loaded into (or compiled to) the cache before timing
            t0 = time.perf_counter()
            wf, _ = build_logs(base / "warm", 0.1, args.rate_hz, args.truth_rate_hz, args.seed)
            run_once(wf, base / "warm" / "out", args.chunk_rows, True)
            shutil.rmtree(base / "warm")
            print(f"warm-up (a 0.1-h log with --smooth, compiled kernels cached) {time.perf_counter() - t0:.1f} s")
        runs = {}
        for name in ("plain", "smooth"):
            if args.only not in (None, name):
                continue
            out = base / f"out_{name}"
            if out.exists():
                shutil.rmtree(out)
            runs[name] = r = run_once(rf, out, args.chunk_rows, name == "smooth", args.output_rate_hz)
            t, h = r["t"], r["hwm_mb"]
            label = (f"irsfusion run --chunk-rows {args.chunk_rows} --output-rate-hz {args.output_rate_hz:g}"
                     + (" --smooth" if name == "smooth" else ""))
            print(f"{label}: peak RSS {r['maxrss_mb']:.0f} MB (/usr/bin/time -v), wall {r['wall_s']:.1f} s; peak RSS at "
                  f"the end of the chunk loop {h.get('evaluation_start', float('nan')):.0f} MB, after the evaluation "
                  f"{h.get('evaluation_end', float('nan')):.0f} MB, after writing {h.get('writing_end', float('nan')):.0f} MB")
            row("  whole run (fresh process, wall)", r["wall_s"], n_imu)
            row("  free-inertial kernel", t.get("free", 0.0), n_imu)
            row("  forward aided pass (run_aided_chunk)", t.get("forward_aided", 0.0), n_imu)
            if name == "smooth":
                row("    of which the store's spill to .npy", t.get("store_spill", 0.0), n_imu)
                row("  backward pass (reverse chunks, output rows + NEES epochs)", t.get("backward", 0.0), n_imu)
                row("  correction of the rows (correct_nav)", t.get("correct_rows", 0.0), n_imu)
                row("  smoothed evaluation, whole (StreamSmoother.finish)", t.get("smoothed_evaluation", 0.0), n_imu)
            row("  aided evaluation (AidedStream.finish)", t.get("aided_evaluation", 0.0), n_imu)
            row("  writing the outputs", t.get("writing", 0.0), n_imu)
            s = r["summary"]
            print(f"  output {r['out_bytes'] / 1e6:.0f} MB ({', '.join(sorted(p.name for p in out.iterdir()))}); aided "
                  f"horizontal RMS {s['aided']['horizontal_error_m']['rms']:.3f} m"
                  + (f", smoothed {s['smoothed']['horizontal_error_m']['rms']:.3f} m; store {s['smoother']['store_mb']:.0f} MB "
                     f"on disk in {s['smoother']['chunks']} chunks" if "smoothed" in s else ""))
        if "smooth" in runs:
            t = runs["smooth"]["t"]
            print(f"backward pass / forward aided pass: {t['backward'] / t['forward_aided']:.3f}; whole smoothed "
                  f"evaluation / forward aided pass: {t['smoothed_evaluation'] / t['forward_aided']:.3f}")
        if len(runs) == 2:
            print(f"--smooth costs {runs['smooth']['maxrss_mb'] - runs['plain']['maxrss_mb']:+.0f} MB peak RSS and "
                  f"{runs['smooth']['wall_s'] - runs['plain']['wall_s']:+.1f} s wall")
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
