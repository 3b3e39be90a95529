"""The navigation frame as a part of the estimator: NED and wander-azimuth filters on the same
simulated data of the default flight, through the real pipeline (pipeline.run_compare), free and
aided; prints the largest differences of their NED outputs.

    PYTHONPATH=fusion python benchmarks/navframe.py [--segments K] [--cov-interval-s T]

(K = 6: the first 830 s of algiers -- hold, take-off, rotate, climb, level-off, first turn; the
whole flight with --segments 0. T overrides the scenario's covariance grid, 1 s: the continuous
error models of the two frames are the same model rotated by Rz(alpha) (F_w = R F_n R^T + dR/dt R^T
to round-off) and the covariance step takes each frame's rotation exactly
(errors.discretize_transported: Phi_w = R(t1) Phi_n R(t0)^T to round-off), so what differs is the
second order of the corrections and the rounding.)
"""

import argparse
import dataclasses
import time

import numpy as np

from irsfusion import earth, greatcircle, pipeline, scenario
from irsfusion.attitude import attitude_error


def _pos(a, b):
    ra = np.column_stack(earth.lla_to_ecef(a[:, 0], a[:, 1], a[:, 2]))
    rb = np.column_stack(earth.lla_to_ecef(b[:, 0], b[:, 1], b[:, 2]))
    return np.linalg.norm(ra - rb, axis=1).max()


def _att(a, b):
    return float(np.linalg.norm(attitude_error(a[:, 6:10], b[:, 6:10])[0], axis=1).max())


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--segments", type=int, default=6, help="first K segments of algiers (0: all)")
    ap.add_argument("--cov-interval-s", type=float, default=None, help="covariance grid (default the scenario's, 1 s)")
    args = ap.parse_args()
    sc = scenario.load_scenario("algiers")
    if args.cov_interval_s is not None:
        sc = sc.replace(filter=dataclasses.replace(sc.filter, cov_interval_s=args.cov_interval_s))
    if args.segments > 0:
        sc = sc.replace(segments=sc.segments[:args.segments])
    res = {}
    for fr in ("ned", "wander"):
        t0 = time.perf_counter()
        res[fr] = pipeline.run_compare(sc.replace(nav=greatcircle.NavConfig(fr)))
        print(f"{fr:6s} compare of {sc.duration_s:.0f} s: {time.perf_counter() - t0:.1f} s")
    for kind in ("free", "aided"):
        a, b = getattr(res["ned"], kind).nav, getattr(res["wander"], kind).nav
        print(f"{kind:5s} wander vs NED: position max {_pos(a, b):.2e} m, attitude max {_att(a[::10], b[::10]):.2e} rad, "
              f"velocity max {np.abs(a[:, 3:6] - b[:, 3:6]).max():.2e} m/s (covariance grid {sc.filter.cov_interval_s:g} s)")
    sa, sb = res["ned"].summary["aided"], res["wander"].summary["aided"]
    print(f"aided NEES mean NED {sa['nees_mean']:.4f}, wander {sb['nees_mean']:.4f}")


if __name__ == "__main__":
    main()
