"""The RTS smoother's cost against the forward aided pass, and its storage.

    PYTHONPATH=fusion python benchmarks/bench_smoother.py [SCENARIO] [--chunk-s S] [--spill DIR]

Simulates the scenario (default the default flight, scenarios/algiers.toml: 1 h at 100 Hz), runs
the aided filter forward in chunks of ``--chunk-s`` seconds recording into a store spilled to
``--spill`` (default a temporary directory: the layout of ``irsfusion run --smooth``), then the
backward pass chunk by chunk in reverse evaluated on 10-Hz output rows
(:func:`irsfusion.smoother.rts.backward_rows`) and the correction of those rows. Prints the
forward wall time (first a warm-up chunk so that no compile time is counted), the backward time,
the store's size per hour of flight and the process's peak RSS (ru_maxrss) after each phase.
"""

import argparse
import resource
import tempfile
import time

import numpy as np

from irsfusion.navigator import aided_start, filter_setup, measurements_in, run_aided_chunk
from irsfusion.pipeline import filter_config
from irsfusion.scenario import load_scenario
from irsfusion.simulate import simulate
from irsfusion.smoother import ForwardStore
from irsfusion.smoother.rts import backward_rows, correct_nav


def rss_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def forward(sim, setup, cfg, chunk, store):
    tr = sim.truth
    N = len(tr.t) - 1
    state = aided_start(tr.t, sim.imu.dtheta, sim.imu.dv, sim.dt, sim.nav0(), setup)
    edges = list(range(0, N, chunk)) + [N]
    rows_nav, rows_est = [], []
    for a, b in zip(edges[:-1], edges[1:]):
        T = tr.t[a:b + 1]
        nav, sd, est, _, _, state = run_aided_chunk(
            T, sim.imu.dtheta[a:b], sim.imu.dv[a:b], sim.dt[a:b], state, setup,
            measurements_in(sim.gps, T).reset_index(drop=True), measurements_in(sim.baro, T).reset_index(drop=True),
            sim.scenario.gps.lever_arm_m, cfg.gps_velocity, final=b == N, record=store)
        rows_nav.append(nav[:-1])
        rows_est.append(est[:-1])
    rows_nav.append(nav[-1:])
    rows_est.append(est[-1:])
    return np.concatenate(rows_nav), np.concatenate(rows_est)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default="algiers")
    ap.add_argument("--chunk-s", type=float, default=300.0)
    ap.add_argument("--spill", default=None)
    args = ap.parse_args()
    sc = load_scenario(args.scenario)
    cfg = filter_config(sc)
    sim = simulate(sc)
    s = sim.specs
    setup = filter_setup(cfg, s.filter_imu, s.filter_gps, s.filter_baro)
    n = setup.layout.n
    chunk = max(1, int(round(args.chunk_s * sc.imu.rate_hz)))
    dur_h = (sim.truth.t[-1] - sim.truth.t[0]) / 3600.0
    # warm-up (numba compile of both passes) on the first 20 s
    with tempfile.TemporaryDirectory(dir=args.spill) as tmp:
        w = ForwardStore(n, tmp)
        st0 = aided_start(sim.truth.t, sim.imu.dtheta, sim.imu.dv, sim.dt, sim.nav0(), setup)
        k = int(20 * sc.imu.rate_hz)
        T = sim.truth.t[:k + 1]
        run_aided_chunk(T, sim.imu.dtheta[:k], sim.imu.dv[:k], sim.dt[:k], st0, setup,
                        measurements_in(sim.gps, T).reset_index(drop=True), measurements_in(sim.baro, T).reset_index(drop=True),
                        final=True, record=w)
        backward_rows(w, np.arange(0, k, 10), np.arange(0, k, 100))
        w.close()
        print(f"{sc.name}: {dur_h * 3600:.0f} s at {sc.imu.rate_hz:g} Hz, {n} states, covariance grid {cfg.cov_interval_s:g} s, "
              f"chunks of {args.chunk_s:g} s; peak RSS after simulation {rss_mb():.0f} MB")
        t0 = time.perf_counter()
        fwd_plain = forward(sim, setup, cfg, chunk, None)
        t_plain = time.perf_counter() - t0
        store = ForwardStore(n, tmp)
        t0 = time.perf_counter()
        nav, est = forward(sim, setup, cfg, chunk, store)
        t_fwd = time.perf_counter() - t0
        assert np.array_equal(nav, fwd_plain[0])
        print(f"forward aided pass without storage {t_plain:.2f} s, with storage (spilled .npy per chunk) {t_fwd:.2f} s; "
              f"peak RSS {rss_mb():.0f} MB")
        step = max(1, int(round(sc.imu.rate_hz / 10)))
        rows = np.arange(0, len(sim.truth.t), step)
        t0 = time.perf_counter()
        dx, sd, _ = backward_rows(store, rows, np.zeros(0, np.int64))
        nav_s = correct_nav(np.ascontiguousarray(nav[rows]), dx, setup.model, setup.layout.ints)
        t_bwd = time.perf_counter() - t0
        print(f"backward pass (reverse chunks) + correction of {len(rows)} 10-Hz rows {t_bwd:.2f} s "
              f"({t_bwd / t_plain:.2f} x the forward pass); peak RSS {rss_mb():.0f} MB")
        print(f"store: {store.nbytes / 1e6:.1f} MB on disk in {store.n_chunks} chunks = {store.nbytes / 1e6 / dur_h:.0f} MB "
              f"per hour of flight (grid records of 3 {n}x{n} matrices every {cfg.cov_interval_s:g} s, corrections per "
              f"accepted fix); one chunk in memory at a time: {store.nbytes / store.n_chunks / 1e6:.1f} MB")
        store.close()


if __name__ == "__main__":
    main()
