"""Recorded-log speed (issue 15): the whole ``irsfusion run`` of a 1-h 10-Hz IMU / 1-Hz GPS log
and its phases. No timed assertion lives in the test suite.

    python benchmarks/bench_logs.py             # median of 3 (fresh-process runs and in-process phases)
    python benchmarks/bench_logs.py --reps 5 --keep DIR

The log set is built into a temporary folder (or DIR with --keep) from the simulator, seeded:
the default scenario (scenarios/algiers.toml: 1 h, tactical IMU simulated at 100 Hz, GPS 1 Hz
with velocity and a 150-s outage, baro 10 Hz) written as recorded logs the way
examples/make_demo_log.py writes its demo (IMU in sensor axes x-right, y-forward, z-up, GPS
with sd columns), the IMU decimated to 10 Hz (each row the sum of 10 increments) and the truth
at the same 10-Hz times; a tactical gyro cannot gyrocompass (refused above 5 deg), so the
heading comes from the GPS course of the take-off roll. Targets: the whole run <= 5 s wall
with the compiled kernels cached, the aided pass <= 10 us per IMU sample.

Phases are timed in one process by wrapping the functions that do them (exclusive time: a
phase nested in another is subtracted from it): load (run file, read, parse, per-log checks,
IMU gap/outlier screening), checks (time overlap, unit checks, outage/baro/fix-sd checks),
alignment (stationary detection, levelling, heading, initial state), free (the free-inertial
kernel), aided (filter set-up and the aided chunk loop), evaluation (output rows, truth
interpolation, errors, statistics, the aided frames and summary), writing (CSV; Parquet
beside it); "other" is the rest of ``run_logs``.
"""

from __future__ import annotations

import argparse
import collections
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from benchrow import row  # noqa: E402  (the figure layout of the bench scripts)

SEED = 1515
IMU_RATE_HZ = 10.0
AXES = ("y", "x", "-z")  # body FRD x = sensor y, body y = sensor x, body z = -sensor z (make_demo_log.py)

# the run file's tables (also benchmarks/bench_smoother_10h.py's)
RUNFILE_TABLES = """[logs]
format = "csv"
imu = "imu.csv"
gps = "gps.csv"
baro = "baro.csv"
truth = "truth.csv"

[imu]
spec = "tactical"
axes = ["y", "x", "-z"]

[gps]
spec = "gps_sps"
lever_arm_m = [2.0, 0.0, -1.5]

[baro]
spec = "baro_adc"

[initial]
alignment = "auto"          # the 120-s hold; the tactical gyro's gyrocompass is refused: GPS course

[filter]
error_model = "psi"
scale_factor_states = true
cov_interval_s = 1.0
"""

RUNFILE = """# 1-h 10-Hz tactical IMU log written by benchmarks/bench_logs.py (seed {seed})
name = "bench_log_10hz"
description = "default scenario as a recorded log, IMU decimated to 10 Hz"

""" + RUNFILE_TABLES


def build_logs(out_dir, seed: int = SEED, rate_hz: float = IMU_RATE_HZ) -> Path:
    """Simulate the default scenario (seeded) and write it as a recorded 10-Hz log set with a run
    file into ``out_dir``; returns the run file's path."""
    from irsfusion.recorded import write_sim_logs
    from irsfusion.scenario import load_scenario
    from irsfusion.simulate import simulate

    sc = load_scenario(None)
    k = int(round(sc.imu.rate_hz / rate_hz))
    if k < 1 or abs(sc.imu.rate_hz / k - rate_hz) > 1e-9:
        raise ValueError(f"{rate_hz} Hz is not the simulated {sc.imu.rate_hz} Hz over a whole number")
    sim = simulate(sc, seed=seed)
    out = Path(out_dir)
    write_sim_logs(sim, out, axes=AXES, kfgins=False, imu_decimate=k)
    rf = out / "bench_run.toml"
    rf.write_text(RUNFILE.format(seed=seed))
    return rf


class PhaseTimer:
    """Exclusive wall time per phase of the wrapped functions (a call inside another wrapped
    call is subtracted from the outer one)."""

    def __init__(self):
        self.total = collections.defaultdict(float)
        self.by_name = collections.defaultdict(float)  # (phase, wrapped function) -> exclusive seconds
        self._stack = []
        self._undo = []

    def wrap(self, owner, name, phase):
        fn = getattr(owner, name)
        label = f"{getattr(owner, '__name__', owner)}.{name}".replace("irsfusion.", "")

        def timed(*a, **kw):
            t0 = time.perf_counter()
            self._stack.append(0.0)
            try:
                return fn(*a, **kw)
            finally:
                inner = self._stack.pop()
                el = time.perf_counter() - t0
                self.total[phase] += el - inner
                self.by_name[(phase, label)] += el - inner
                if self._stack:
                    self._stack[-1] += el

        setattr(owner, name, timed)
        self._undo.append((owner, name, fn))

    def restore(self):
        for owner, name, fn in reversed(self._undo):
            setattr(owner, name, fn)
        self._undo = []


PHASES = ("load", "checks", "alignment", "free", "aided", "evaluation")


def _instrument(pt: PhaseTimer):
    import irsfusion.logcheck as logcheck
    import irsfusion.logs as logs_pkg
    import irsfusion.recorded.run as run_mod
    import irsfusion.recorded.stream as stream

    pt.wrap(run_mod, "load_runfile", "load")
    pt.wrap(run_mod, "load_inputs", "load")
    pt.wrap(logs_pkg, "check_overlap", "checks")
    pt.wrap(logcheck, "check_logs", "checks")
    pt.wrap(stream.AidedStream, "check", "checks")
    pt.wrap(stream, "_check_fix_sd", "checks")
    pt.wrap(run_mod, "read_head", "alignment")
    pt.wrap(run_mod, "initialize", "alignment")
    pt.wrap(stream, "run_free_chunk", "free")
    pt.wrap(stream.AidedStream, "__init__", "aided")
    pt.wrap(stream.AidedStream, "add", "aided")
    for name in ("add", "finish", "frame", "summary"):
        pt.wrap(stream.Accumulator, name, "evaluation")
    pt.wrap(stream.AidedStream, "finish", "evaluation")
    pt.wrap(stream, "nees_series", "evaluation")  # NEES at the GPS epochs, inside the aided chunk loop
    pt.wrap(run_mod, "gps_lag", "evaluation")
    pt.wrap(run_mod, "json_ready", "evaluation")


def phases_once(runfile):
    """One in-process ``run_logs`` with the phases timed: (phase seconds, total seconds, result)."""
    from irsfusion.recorded import run_logs

    pt = PhaseTimer()
    _instrument(pt)
    try:
        t0 = time.perf_counter()
        res = run_logs(runfile)
        total = time.perf_counter() - t0
    finally:
        pt.restore()
    ph = {p: pt.total.get(p, 0.0) for p in PHASES}
    ph["other"] = total - sum(ph.values())
    ph.update({k: v for k, v in pt.by_name.items()})
    return ph, total, res


def write_once(res, fmt):
    from irsfusion.recorded import write_run

    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        write_run(res, Path(d) / "out", fmt)
        return time.perf_counter() - t0


def cli_once(runfile, out_dir):
    import irsfusion

    env = dict(os.environ)  # the fresh process imports the irsfusion this one runs
    src = str(Path(irsfusion.__file__).resolve().parents[1])
    env["PYTHONPATH"] = os.pathsep.join([src] + [p for p in [env.get("PYTHONPATH")] if p])
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "irsfusion.cli", "run", str(runfile), "--out", str(out_dir), "--quiet"],
                   check=True, capture_output=True, env=env)
    return time.perf_counter() - t0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=3, help="repetitions (median), >= 3 for a quoted figure")
    ap.add_argument("--keep", default=None, metavar="DIR", help="build the logs into DIR and keep them")
    ap.add_argument("--logs", default=None, metavar="DIR", help="time an existing log set (DIR/bench_run.toml) instead")
    ap.add_argument("--seed", type=int, default=SEED)
    ap.add_argument("--detail", action="store_true", help="also each timed function's exclusive time")
    args = ap.parse_args(argv)
    reps = max(1, args.reps)
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(args.logs or args.keep or tmp)
        t0 = time.perf_counter()
        rf = base / "bench_run.toml" if args.logs else build_logs(base, args.seed)
        t_build = time.perf_counter() - t0
        n_imu = sum(1 for _ in open(base / "imu.csv")) - 1
        built = f"built in {t_build:.1f} s (seed {args.seed}); " if not args.logs else ""
        print(f"log set {base}: {n_imu} IMU rows at {IMU_RATE_HZ:g} Hz, {built}{os.cpu_count()} cores; "
              f"median of {reps} runs")

        cli_once(rf, Path(tmp) / "warm")  # kernels compiled / loaded into the cache
        t_cli = statistics.median(cli_once(rf, Path(tmp) / f"cli{i}") for i in range(reps))
        row("irsfusion run, whole (fresh process, kernels cached)", t_cli, n_imu, target_s=5.0)

        phases_once(rf)  # warm this process
        runs = [phases_once(rf) for _ in range(reps)]
        res = runs[-1][2]
        med = {p: statistics.median(r[0][p] for r in runs) for p in (*PHASES, "other")}
        t_total = statistics.median(r[1] for r in runs)
        t_csv = statistics.median(write_once(res, "csv") for _ in range(reps))
        t_pq = statistics.median(write_once(res, "parquet") for _ in range(reps))
        row("run_logs in process (load .. evaluation)", t_total, n_imu)
        for p in (*PHASES, "other"):
            if p == "aided":
                row(f"  {p}: filter set-up and aided chunk loop", med[p], n_imu, target_us=10.0)
            else:
                row(f"  {p}", med[p], n_imu)
        if args.detail:
            for key in sorted({k for r in runs for k in r[0] if isinstance(k, tuple)}):
                row(f"    {key[0]}: {key[1]}", statistics.median(r[0].get(key, 0.0) for r in runs), n_imu)
        row("  writing CSV (write_run)", t_csv, n_imu)
        row("  writing Parquet (write_run)", t_pq, n_imu)
        row("in-process sum: run_logs + writing CSV", t_total + t_csv, n_imu, target_s=5.0)
        rows = {k: len(v.rows) if hasattr(v, "rows") and not hasattr(v, "columns") else len(v)
                for k, v in res.frames.items()}
        print("tables: " + ", ".join(f"{k} {n} rows" for k, n in rows.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
