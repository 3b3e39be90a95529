"""Wander-azimuth (polar) navigation figures: equivalence with NED away from the poles, perfect-
sensor closure across the North Pole, speed, the NED refusal, and the free-inertial error of the
tactical IMU over the pole against the covariance analysis in the same frame.

    PYTHONPATH=fusion python benchmarks/polar.py [--runs N] [--aided-runs M] [--skip-long]

The aided Monte Carlo uses the reference closed-loop EKF of tests/test_wander_aided.py (built
from the wander pieces; the composable estimator is to reproduce it once the frame is wired in).
"""

import argparse
import dataclasses
import math
import sys
import time
from pathlib import Path

import numpy as np

from irsfusion import attitude, earth, greatcircle as gc, strapdown, trajectory, wander, wander_errors
from irsfusion.navigator import filter_setup
from irsfusion.scenario import FilterConfig, load_scenario
from irsfusion.sensors.imu import corrupt_imu, load_imu_spec
from irsfusion.scenario import load_route_scenario


def _best_of(fn, k=3):
    times = []
    for _ in range(k):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def equivalence():
    sc = load_scenario(None)
    tr = trajectory.generate(sc.initial, sc.segments, sc.dt)
    nav0 = np.concatenate([[tr.lat[0], tr.lon[0], tr.alt[0]], tr.vel_n[0], tr.quat_nb[0]])
    dt = np.full(len(tr.dv), tr.dt)
    ned = strapdown.run_free(nav0, tr.dtheta, tr.dv, dt)
    x, y, z = earth.lla_to_ecef(ned[:, 0], ned[:, 1], ned[:, 2])
    for alpha in (0.0, 0.7):
        w = wander.run_free(wander.from_ned(nav0, alpha), tr.dtheta, tr.dv, dt)
        nav, _, _ = wander.to_ned(w)
        dpos = np.linalg.norm(wander.ecef_position(w) - np.c_[x, y, z], axis=1)
        phi, _ = attitude.attitude_error(nav[:, 6:10], ned[:, 6:10])
        print(f"algiers (1 h, ideal IMU), wander alpha0 = {alpha:.1f} rad vs NED: position max {dpos.max():.2e} m, "
              f"attitude max {np.abs(phi).max():.2e} rad, velocity max {np.abs(nav[:, 3:6] - ned[:, 3:6]).max():.2e} m/s")
    w0 = wander.from_ned(nav0, 0.0)
    t_ned = _best_of(lambda: strapdown.run_free(nav0, tr.dtheta, tr.dv, dt))
    t_w = _best_of(lambda: wander.run_free(w0, tr.dtheta, tr.dv, dt))
    n = len(dt)
    print(f"speed (free-inertial hour, best of 3): NED {1e6 * t_ned / n:.2f} us/sample, wander {1e6 * t_w / n:.2f} us/sample")


def closure(name):
    """Ideal IMU from the true state 30 minutes before the crossing (earlier starts only let the
    unaided vertical channel's exp(t / 570 s) growth amplify round-off), up to an hour after it."""
    sc = load_route_scenario(name)
    t0 = time.perf_counter()
    truth = gc.generate_scenario(sc)
    t_gen = time.perf_counter() - t0
    kp = int(np.argmax(truth.lat))
    k0 = max(0, kp - int(round(1800 / truth.dt)))
    k1 = min(len(truth.t) - 1, kp + int(round(3600 / truth.dt)))
    dt = np.full(k1 - k0, truth.dt)
    run = wander.run_free(gc.wander_state0(truth, k0, 0.0), np.ascontiguousarray(truth.dtheta[k0:k1]),
                          np.ascontiguousarray(truth.dv[k0:k1]), dt)
    hor, up = wander.position_error_hv(run, truth.pos_e[k0:k1 + 1])
    d_pole = (math.pi / 2 - truth.lat[kp]) * earth.radii(math.pi / 2)[0]
    print(f"{name} ({sc.duration_s / 3600:.2f} h at {sc.imu.rate_hz:g} Hz; truth generated in {t_gen:.1f} s): pole passed "
          f"{d_pole / 1e3:.2f} km off at t = {truth.t[kp]:.0f} s; ideal IMU, wander frame, from t = {truth.t[k0]:.0f} s "
          f"to {truth.t[k1]:.0f} s: horizontal max {hor.max():.2e} m, after the crossing {hor[kp - k0:].max():.2e} m; "
          f"vertical max {np.abs(up).max():.2e} m")
    try:
        wander.check_ned_latitude(truth.lat, truth.t, source=str(sc.path))
    except ValueError as exc:
        print(f"  NED refused: {exc}")
    return sc, truth


def tactical_over_the_pole(sc, truth, runs, before_s=600.0, after_s=1800.0):
    """Free-inertial tactical IMU from the true state `before_s` before the crossing to `after_s`
    after it: RMS error over `runs` seeds against the covariance analysis (psi model in the wander
    frame, the filter's layout and noise; P0 zero on the navigation states, the spec's turn-on
    sigmas on the sensor states). Longer windows leave the linear regime: the unaided vertical
    channel grows as exp(t / 570 s) to hundreds of km."""
    spec = load_imu_spec("tactical")
    setup = filter_setup(FilterConfig(scale_factor_states=True), spec)
    lay = setup.layout
    p0 = setup.p0.copy()
    p0[:9, :] = 0.0
    p0[:, :9] = 0.0
    kp = int(np.argmax(truth.lat))
    k0 = max(0, kp - int(round(before_s / truth.dt)))
    k1 = min(len(truth.t) - 1, kp + int(round(after_s / truth.dt)))
    dth = np.ascontiguousarray(truth.dtheta[k0:k1])
    dvv = np.ascontiguousarray(truth.dv[k0:k1])
    w0 = gc.wander_state0(truth, k0, 0.0)
    dt = np.full(k1 - k0, truth.dt)
    nominal = wander.run_free(w0, dth, dvv, dt)
    every = int(round(10.0 / truth.dt))
    rows, P = wander_errors.free_covariance(nominal, dth, dvv, dt, p0, setup.qc, lay, setup.tau, every)
    sd_h = np.sqrt(P[:, 0, 0] + P[:, 1, 1])
    sd_v = np.sqrt(P[:, 2, 2])
    ref = truth.pos_e[k0 + rows]
    hor2 = np.zeros(len(rows))
    up2 = np.zeros(len(rows))
    t0 = time.perf_counter()
    for s in np.random.SeedSequence(20261218).spawn(runs):
        imu = corrupt_imu(dth, dvv, truth.dt, spec, np.random.default_rng(s))
        hor, up = wander.position_error_hv(wander.run_free(w0, imu.dtheta, imu.dv, dt)[rows], ref)
        hor2 += hor**2
        up2 += up**2
    rms, rms_v = np.sqrt(hor2 / runs), np.sqrt(up2 / runs)
    print(f"{sc.name}, tactical IMU, free inertial from {before_s / 60:.0f} min before the crossing, {runs} runs "
          f"({time.perf_counter() - t0:.0f} s): RMS over runs vs covariance 1-sigma (horizontal sqrt(Pxx + Pyy), "
          f"vertical sqrt(Pzz); wander psi model; sampling sd of a {runs}-run RMS about {100 / math.sqrt(4 * runs):.0f} % "
          f"horizontal)")
    t_rows = truth.t[k0 + rows]
    for t_s in np.arange(-before_s + 300.0, after_s + 1.0, 300.0) + truth.t[kp]:
        j = int(np.argmin(np.abs(t_rows - t_s)))
        print(f"  {(t_rows[j] - truth.t[kp]) / 60:+5.1f} min from the pole: horizontal RMS {rms[j]:7.0f} m, covariance "
              f"{sd_h[j]:7.0f} m, ratio {rms[j] / sd_h[j]:.2f}; vertical RMS {rms_v[j]:6.0f} m, covariance {sd_v[j]:6.0f} m, "
              f"ratio {rms_v[j] / sd_v[j]:.2f}")


def aided_monte_carlo(runs):
    """ANEES of the 9 navigation states over `runs` aided runs of transpolar_short (GPS 1 Hz,
    baro; tactical IMU) from 5 min to 20 min past the crossing, against the chi-square band."""
    from scipy.stats import chi2

    from irsfusion.sensors import baro as baro_mod
    from irsfusion.sensors import gps as gps_mod

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from test_wander_aided import run_aided_wander

    sc = load_route_scenario("transpolar_short")
    sc = dataclasses.replace(sc, filter=dataclasses.replace(sc.filter, scale_factor_states=True))
    truth = gc.generate_scenario(sc)
    spec, gspec, bspec = load_imu_spec(sc.imu.spec), gps_mod.load_gps_spec(sc.gps.spec), baro_mod.load_baro_spec(sc.baro.spec)
    setup = filter_setup(sc.filter, spec, gspec, bspec)
    t_pole = float(truth.t[np.argmax(truth.lat)])
    nees, hor2, parts = [], [], []
    t0 = time.perf_counter()
    for seed in np.random.SeedSequence(sc.seed).spawn(runs):
        r_imu, r_gps, r_baro, r_init = (np.random.default_rng(s) for s in seed.spawn(4))
        imu = corrupt_imu(truth.dtheta, truth.dv, truth.dt, spec, r_imu)
        gps = gps_mod.simulate_gps(truth.t, truth.lat, truth.lon, truth.alt, *truth.vel_n.T, truth.quat_nb, np.zeros(3),
                                   gspec, None, r_gps)
        baro = baro_mod.simulate_baro(truth.t, truth.alt, bspec, r_baro)
        t, ne, err, sd = run_aided_wander(truth, imu, gps, baro, setup, r_init, t_pole + 1200.0)
        nees.append(ne)
        hor2.append(err[:, 0] ** 2 + err[:, 1] ** 2)
        parts.append((err / sd) ** 2)
    late = t > 300.0
    nees = np.array(nees)[:, late]
    anees = nees.mean(0)
    lo, hi = chi2.ppf([0.025, 0.975], 9 * runs) / runs
    around = np.abs(t[late] - t_pole) < 300.0
    z2 = np.array(parts)[:, late].mean((0, 1))
    print(f"transpolar_short aided (GPS 1 Hz position + velocity, baro 10 Hz, tactical IMU, reference EKF in the wander "
          f"frame), {runs} runs ({time.perf_counter() - t0:.0f} s), t = 300 s to 20 min past the crossing: ANEES "
          f"{anees.mean():.2f} (per-epoch 95 % band {lo:.2f}-{hi:.2f}), {100 * ((anees > lo) & (anees < hi)).mean():.0f} % of "
          f"epochs inside; within 5 min of the crossing ANEES {anees[around].mean():.2f}; horizontal RMS "
          f"{math.sqrt(np.array(hor2)[:, late].mean()):.2f} m; mean (e/sd)^2 per axis (pos, vel, att x y z) "
          f"{' '.join(f'{v:.2f}' for v in z2)}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=20, help="Monte Carlo runs of the tactical comparison (default 20)")
    ap.add_argument("--aided-runs", type=int, default=10, help="aided Monte Carlo runs (default 10; 0 skips)")
    ap.add_argument("--skip-long", action="store_true", help="skip the 5-hour transpolar closure")
    args = ap.parse_args()
    equivalence()
    sc, truth = closure("transpolar_short")
    if not args.skip_long:
        closure("transpolar")
    tactical_over_the_pole(sc, truth, args.runs)
    if args.aided_runs > 0:
        aided_monte_carlo(args.aided_runs)


if __name__ == "__main__":
    main()
