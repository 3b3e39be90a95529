"""Speed benchmarks (issues 5 and 15): prints, for each target, the median of several runs, the
per-sample figure and the ratio to the target. No timed assertion lives in the test suite.

    python benchmarks/bench.py            # every section, default scenario (1 h at 100 Hz)
    python benchmarks/bench.py --quick    # fewer repetitions, 20 Monte Carlo runs, 1-h stream
    python benchmarks/bench.py --only core,logs,mc,compile,user

Sections: core (this file: simulation, free, aided per-sample part and whole loop, the GPS
epoch and its split, the hand-written numba baseline of ../shared/perf in the same run and the
ratio), logs (benchmarks/bench_logs.py: the 1-h 10-Hz recorded log end to end), mc
(benchmarks/bench_mc.py: 100-run Monte Carlo, 10-h 200-Hz streamed run), compile
(benchmarks/bench_compile.py: first compile with an empty cache, cached load), user
(benchmarks/bench_user.py: the PDF of `short` from an existing folder, the cached `--help`).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from benchrow import row  # noqa: E402  (the figure layout shared by the bench scripts)

ROOT = Path(__file__).resolve().parents[1]


def median_time(fn, reps):
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def paired_times(fn_a, fn_b, reps):
    """fn_a and fn_b run alternately reps times: (median time of a, median time of b, median of
    the reps differences a - b). The GPS epoch is such a difference (the whole loop minus the same
    loop without GPS); on this shared machine a slow spell of a few seconds moves one median of
    five by 20 %, and the difference of two separately taken medians by more than the epoch
    itself, while each pair's two runs share the spell."""
    ta, tb = [], []
    for _ in range(reps):
        for fn, acc in ((fn_a, ta), (fn_b, tb)):
            t0 = time.perf_counter()
            fn()
            acc.append(time.perf_counter() - t0)
    return statistics.median(ta), statistics.median(tb), statistics.median([a - b for a, b in zip(ta, tb)])


def fresh_process(code):
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)
    return time.perf_counter() - t0


def shared_folder():
    """The workplace's shared/ folder ($IRSFUSION_SHARED, else the nearest shared/ above the
    checkout), holding perf/ with the hand-written baseline; None when absent."""
    if os.environ.get("IRSFUSION_SHARED"):
        return Path(os.environ["IRSFUSION_SHARED"])
    for d in ROOT.parents:
        if (d / "shared" / "perf" / "baseline.py").is_file():
            return d / "shared"
    return None


def baseline(sc, reps, scenario_arg=None):
    """The hand-written numba 15-state ESKF of ../shared/perf/baseline.py (W2b: GPS 1 Hz + baro
    10 Hz, covariance every 1 s) on this scenario's simulated hour (fed by
    ../shared/perf/make_traj.py from `irsfusion simulate`), loaded into this process: a function
    running it once (its numba compile done here, without an on-disk cache: nothing is written
    into shared/), or None without shared/. Timed alternately with the project's loop
    (:func:`paired_ratio`)."""
    import importlib.util
    import tempfile

    sh = shared_folder()
    if sh is None:
        print("hand-written baseline: ../shared/perf not found (set IRSFUSION_SHARED); ratios not printed")
        return None
    perf = sh / "perf"
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        subprocess.run([sys.executable, "-m", "irsfusion", "simulate", scenario_arg or "algiers", "--out", str(d / "sim")],
                       check=True, capture_output=True)
        subprocess.run([sys.executable, str(perf / "make_traj.py"), str(d / "sim"), str(d / "traj.npz")],
                       check=True, capture_output=True)
        with np.load(d / "traj.npz") as z:
            traj = {k: z[k] for k in z.files}
    spec = importlib.util.spec_from_file_location("irsfusion_bench_baseline", perf / "baseline.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    from numba import njit

    kern = njit(mod.ekf_loop)
    every = int(round(sc.filter.cov_interval_s * sc.imu.rate_hz))
    a = mod.w2_args(traj, every, True)
    kern(a[0][:10], a[1][:10], *a[2:])  # compile

    def run():
        args = mod.w2_args(traj, every, True)  # fresh outputs each run, as baseline.py's own timing
        t0, c0 = time.perf_counter(), time.process_time()
        kern(*args)
        run.cpu = time.process_time() - c0  # its CPU time, read by paired_ratio
        return time.perf_counter() - t0

    run.cpu = 0.0

    return run


def paired_ratio(fn, base_run, reps):
    """fn and the baseline run alternately reps times in this process: (median time of fn, median
    time of the baseline, median of the reps ratios fn / baseline; each pair's two runs share the
    machine's load of the moment), and the ratio of the two minimum CPU times (time.process_time;
    one thread each), which a machine with more runnable jobs than cores moves far less than the
    wall ratio (wall time there includes the waits for a core)."""
    ta, tb, ca, cb = [], [], [], []
    for _ in range(reps):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        ta.append(time.perf_counter() - t0)
        ca.append(time.process_time() - c0)
        tb.append(base_run())
        cb.append(base_run.cpu)
    cpu = min(ca) / min(cb) if min(cb) > 0 else float("nan")
    return statistics.median(ta), statistics.median(tb), statistics.median([x / y for x, y in zip(ta, tb)]), cpu


def epoch_split(sim, setup, cfg, sc, reps):
    """The parts of one GPS epoch, each timed on its own with the shapes of the run: one call of
    the compiled epoch from Python (measurements.gps.gps_run over one epoch: the previous
    epoch's feedback, the propagation -- here over no sample --, this epoch's rows and gates and
    the compiled Joseph update; its dispatch from Python, most of the figure, is paid once per
    chunk in the loop, which runs the quiet epochs inside one call: the GPS epoch row above is
    the in-loop cost), and, for reference, filterpy's update of the same stacked rows
    (kalman.update_rows, what the loop called before the compiled update)."""
    import timeit

    from irsfusion import kalman, navigator
    from irsfusion.measurements import gps as mg
    from irsfusion.measurements import stacked

    lay = setup.layout
    n = lay.n
    k = len(sim.dt) // 2
    st = navigator.run_aided_chunk(sim.truth.t[:k + 1], sim.imu.dtheta[:k], sim.imu.dv[:k], sim.dt[:k],
                                   navigator.aided_start(sim.truth.t, sim.imu.dtheta, sim.imu.dv, sim.dt, sim.nav0(), setup),
                                   setup, navigator.measurements_in(sim.gps, sim.truth.t[:k + 1]), None,
                                   sc.gps.lever_arm_m, cfg.gps_velocity, final=False)[5]
    gate = stacked.Gate(setup.gate_probability)
    i = int(np.argmin(np.abs(sim.gps["t_s"].to_numpy() - sim.truth.t[k])))
    pos, vel = mg.gps_for_chunk(setup, sim.truth.t[k - 1:k + 2], sim.gps.iloc[i:i + 1].assign(t_s=sim.truth.t[k]),
                                sc.gps.lever_arm_m, True)
    pdat, vdat, par = mg.fast_data(pos, vel, setup.error_model.needs_T, gate)
    T = np.empty((n, n))
    bufs = (np.zeros(2, np.int64), np.zeros(2), np.zeros((2, 3)), np.zeros((2, 3, 3)), np.zeros((2, 10)))
    nav, P, est, prev, acc = st.nav.copy(), st.P.copy(), st.est.copy(), st.prev.copy(), st.acc.copy()
    m = 3
    dth, dvv, dtt = np.zeros((m, 3)), np.zeros((m, 3)), np.full(m, 0.01)
    outs = (np.zeros((m + 1, len(nav))), np.zeros((m + 1, n)), np.zeros((m + 1, n)))
    from irsfusion import filtercore

    baro = filtercore.BaroFixes(np.zeros(0, np.int64), np.zeros(0), np.zeros(0), np.zeros(1, np.int64), np.zeros(1),
                                1.0, 1.0, np.zeros((0, 4)), np.zeros(1, np.int64))
    rec = filtercore.GridRecord(np.zeros(1, np.int64), np.zeros(0, np.int64), np.zeros((0, n, n)), np.zeros((0, n, n)),
                                np.zeros((0, n, n)), np.zeros((0, n)))
    nees = np.zeros((1, 9, 9))
    lit, taut = tuple(lay.ints), tuple(setup.tau)
    work = np.zeros((6, n, n))
    t_k = float(sim.truth.t[k])
    tg = np.full(m + 1, t_k)
    ek, ej, ew = np.array([1]), np.array([0]), np.array([True])
    xb, pb = np.zeros(n), P.copy()
    P0 = P.copy()

    def step():  # feedback of a zero correction at row 1, no propagation (k0 = k1 = 1), the rows at t_k, the update
        xb[:] = 0.0
        pb[:] = P0
        return mg.gps_run((xb, pb, nees), 1, 0, pa, 1, kcfg, baro, 0, rec, (tg, ek, ej, ew), t_k, (0, 1),
                          gdat, scratch, 0, health)

    gdat = (pdat, vdat, par)
    scratch = (T, *bufs)
    kcfg = (setup.model, 100, 1, False, lit, taut, setup.kernel_aux_F)
    pa = (nav, P, est, prev, dth, dvv, dtt, setup.qc, work, acc, *outs)
    health = (False, False, 0, 0.0, lay.ATT.start + 2, np.zeros(5))
    step()
    _, _, _, _, _, kacc, _ = step()
    zc, hc, rc = mg.gps_epoch_kernel(nav, est.copy(), prev, 0.01, acc, t_k, t_k, 0, True, gdat, lay.ints, P,
                                     scratch, 0)[3:]
    num = 2000
    x0 = np.zeros(n)
    parts = [("one gps_run call from Python (16 arguments' dispatch incl.)", step),
             (f"(filterpy's update of the {kacc} stacked rows, {n} states)", lambda: kalman.update_rows(x0, P, zc, rc, hc))]
    for name, f in parts:
        tcall = min(timeit.repeat(f, number=num, repeat=max(reps, 3))) / num
        print(f"{'    ' + name:<58s} {tcall * 1e6:9.1f} us a call")


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--scenario", default=None)
    ap.add_argument("--only", default="core,logs,mc,compile,user", help="comma-separated sections")
    args = ap.parse_args(argv)
    reps = 3 if args.quick else 5
    only = {x.strip() for x in args.only.split(",") if x.strip()}
    sys.path.insert(0, str(ROOT / "benchmarks"))
    if "core" in only:
        core(args, reps)
    if "logs" in only:
        print("\n== recorded log (benchmarks/bench_logs.py)", flush=True)
        import bench_logs

        bench_logs.main(["--reps", str(reps)])
    if "mc" in only:
        print("\n== Monte Carlo and the streamed long run (benchmarks/bench_mc.py)", flush=True)
        import bench_mc

        bench_mc.main(["--runs", "20", "--stream-hours", "1"] if args.quick else [])
    if "compile" in only:
        print("\n== first compile and cached load (benchmarks/bench_compile.py)", flush=True)
        try:
            import bench_compile
        except ImportError:
            print("benchmarks/bench_compile.py not present")
        else:
            bench_compile.main([])
    if "user" in only:
        print("\n== what a user waits for: the report, the cached start (benchmarks/bench_user.py)", flush=True)
        import bench_user

        bench_user.main(["--reps", str(reps)])


def core(args, reps):
    """The simulated hour: simulation, free, the aided loop and its GPS epoch, the baseline."""
    from irsfusion import strapdown, trajectory
    from irsfusion.navigator import filter_setup, run_aided
    from irsfusion.pipeline import aided_from_sim
    from irsfusion.scenario import load_scenario
    from irsfusion.simulate import simulate

    sc = load_scenario(args.scenario)
    n = int(round(sc.duration_s * sc.imu.rate_hz))
    print(f"scenario {sc.name}: {sc.duration_s:.0f} s at {sc.imu.rate_hz:g} Hz = {n} IMU samples; "
          f"{os.cpu_count()} cores; median of {reps} runs")

    # warm-up / compile (numba on-disk cache): measured in fresh processes
    warm = fresh_process("import irsfusion.filtercore, irsfusion.strapdown, irsfusion.trajectory")
    row("import + load compiled kernels from cache (fresh process)", warm, 0)
    sim = simulate(sc)  # also warms everything in this process
    t_sim = median_time(lambda: simulate(sc), reps)
    row("simulation: truth + IMU errors + GPS + baro", t_sim, n, target_s=2.0)
    t_tr = median_time(lambda: trajectory.generate(sc.initial, sc.segments, sc.dt), reps)
    row("  of which truth trajectory and ideal increments", t_tr, n)

    nav0 = sim.nav0()
    th, dv, dt = np.ascontiguousarray(sim.imu.dtheta), np.ascontiguousarray(sim.imu.dv), sim.dt
    strapdown.run_free(nav0, th, dv, dt)
    t_free = median_time(lambda: strapdown.run_free(nav0, th, dv, dt), reps)
    row("free-inertial mechanization (increments -> nav states)", t_free, n, target_us=0.3)

    base_run = baseline(sc, reps, args.scenario)  # the hand-written numba 15-state ESKF on this same hour (../shared/perf)
    if base_run is not None:
        base = statistics.median([base_run() for _ in range(reps)])
        row("hand-written numba ESKF baseline (15 states, GPS 1 Hz + baro 10 Hz, P every 1 s)", base, n)
        print(f"  (in this process; each ratio below: median of {2 * reps - 1} runs alternating with it; "
              f"load average {os.getloadavg()[0]:.1f})")
    n_gps = len(sim.gps)
    for em in ("psi", "phi"):
        for sf in (False, True):
            cfg = dataclasses.replace(sc.filter, error_model=em, scale_factor_states=sf)
            setup = filter_setup(cfg, sim.imu_spec, sim.gps_spec, sim.baro_spec)
            run_aided(sim.truth.t, th, dv, dt, nav0, setup)
            t_prop = median_time(lambda: run_aided(sim.truth.t, th, dv, dt, nav0, setup), reps)
            row(f"aided per-sample part ({em}, {setup.layout.n} states, cov every {cfg.cov_interval_s:g} s)", t_prop, n,
                target_us=1.0)
            t_all, t_baro, t_gps = paired_times(
                lambda: run_aided(sim.truth.t, th, dv, dt, nav0, setup, sim.gps, sim.baro, sc.gps.lever_arm_m,
                                  cfg.gps_velocity),
                lambda: run_aided(sim.truth.t, th, dv, dt, nav0, setup, None, sim.baro, sc.gps.lever_arm_m,
                                  cfg.gps_velocity), 2 * reps - 1)
            row(f"aided whole loop incl. GPS 1 Hz + baro 10 Hz updates ({em}, {setup.layout.n})", t_all, n,
                target_us=5.0)
            if base_run is not None:
                _, t_b, r, r_cpu = paired_ratio(lambda: run_aided(sim.truth.t, th, dv, dt, nav0, setup, sim.gps, sim.baro,
                                                           sc.gps.lever_arm_m, cfg.gps_velocity), base_run, 2 * reps - 1)
                print(f"{'  ratio to the hand-written baseline (alternating, same process)':<58s} {r:9.2f} x  "
                      f"target 2.0 x  ratio {r / 2.0:5.2f}  (baseline {t_b:.3f} s)")
                print(f"{'    the same as CPU time (min / min: a loaded machine)':<58s} {r_cpu:9.2f} x  "
                      f"(load average {os.getloadavg()[0]:.1f})")
            row(f"  GPS epoch (position + velocity), median of paired (whole - baro only) / {n_gps}", t_gps, n_gps,
                target_us=60.0, unit="us/epoch")
            if em == "psi":
                epoch_split(sim, setup, cfg, sc, reps)
    t_cmp = median_time(lambda: aided_from_sim(sim, sc.filter), reps)
    row("aided run with evaluation against truth (aided_from_sim)", t_cmp, n)
    help_t = min(fresh_process("from irsfusion.cli import main; import sys; sys.argv=['irsfusion','--help']\n"
                               "try:\n    main()\nexcept SystemExit:\n    pass") for _ in range(3))
    row("irsfusion --help (fresh process)", help_t, 0, target_s=1.0)
    peak = subprocess.run([sys.executable, "-c",
                           "import resource, tempfile\nfrom irsfusion.scenario import load_scenario\n"
                           "from irsfusion.pipeline import run_compare, compare_frames\nfrom irsfusion import outputs\n"
                           "r = run_compare(load_scenario(None))\n"
                           "with tempfile.TemporaryDirectory() as d:\n"
                           "    outputs.write_outputs(d, compare_frames(r), r.summary)\n"
                           "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)"],
                          check=True, capture_output=True, text=True).stdout.split()[-1]
    print(f"{'peak memory: compare run writing every output at the IMU rate':<58s} {int(peak) / 1024:9.0f} MB   target < 1000 MB")


if __name__ == "__main__":
    main()
