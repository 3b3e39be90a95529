"""Speed benchmarks (issue 5): prints, for each target, the median of several runs, the
per-sample figure and the ratio to the target. No timed assertion lives in the test suite.

    python benchmarks/bench.py            # all figures, default scenario (1 h at 100 Hz)
    python benchmarks/bench.py --quick    # fewer repetitions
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

ROOT = Path(__file__).resolve().parents[1]


def median_time(fn, reps):
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def row(name, seconds, n_samples, target_us=None, target_s=None, unit="us/sample"):
    per = seconds / n_samples * 1e6 if n_samples else float("nan")
    if target_us is not None:
        ratio = per / target_us
        print(f"{name:<58s} {seconds:9.3f} s  {per:9.3f} {unit:<10s} target {target_us:g} {unit}  ratio {ratio:5.2f}")
    elif target_s is not None:
        print(f"{name:<58s} {seconds:9.3f} s  {'':9s} {'':10s} target {target_s:g} s  ratio {seconds / target_s:5.2f}")
    else:
        print(f"{name:<58s} {seconds:9.3f} s  {per:9.3f} {unit}")


def fresh_process(code):
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)
    return time.perf_counter() - t0


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--scenario", default=None)
    args = ap.parse_args(argv)
    reps = 3 if args.quick else 5

    from irsfusion import kalman, strapdown, trajectory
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

    for em in ("psi", "phi"):
        for sf in (False, True):
            cfg = dataclasses.replace(sc.filter, error_model=em, scale_factor_states=sf)
            setup = filter_setup(cfg, sim.imu_spec, sim.gps_spec, sim.baro_spec)
            run_aided(sim.truth.t, th, dv, dt, nav0, setup)
            t_prop = median_time(lambda: run_aided(sim.truth.t, th, dv, dt, nav0, setup), reps)
            row(f"aided per-sample part ({em}, {setup.layout.n} states, cov every {cfg.cov_interval_s:g} s)", t_prop, n,
                target_us=1.0)
            t_all = median_time(lambda: run_aided(sim.truth.t, th, dv, dt, nav0, setup, sim.gps, sim.baro,
                                                  sc.gps.lever_arm_m, cfg.gps_velocity), reps)
            row(f"aided whole loop incl. GPS 1 Hz + baro 10 Hz updates ({em}, {setup.layout.n})", t_all, n,
                target_us=5.0)
    # filterpy update cost at this state size
    setup = filter_setup(sc.filter, sim.imu_spec, sim.gps_spec, sim.baro_spec)
    m = setup.layout.n
    x, P = np.zeros(m), setup.p0.copy()
    H = np.zeros((3, m))
    H[:, :3] = np.eye(3)
    R = np.eye(3) * 9.0
    z = np.ones(3)
    k = 2000
    t_up = median_time(lambda: [kalman.correct(x, P, z, R, H) for _ in range(k)], reps) / k
    print(f"{'filterpy update via the adapter (' + str(m) + ' states, 3-D GPS)':<58s} {t_up * 1e6:9.1f} us a call")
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
