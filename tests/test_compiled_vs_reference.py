"""The compiled kernels (numba) against the same Python source run uncompiled
(NUMBA_DISABLE_JIT=1 in a subprocess): truth generation, free-inertial mechanization and the
aided filter loop give the same numbers to round-off on a short run."""

import os
import subprocess
import sys
import textwrap

import numpy as np

SCRIPT = textwrap.dedent(
    """
    import dataclasses, sys
    import numpy as np
    from irsfusion import strapdown, trajectory
    from irsfusion.navigator import filter_setup, run_aided
    from irsfusion.scenario import load_scenario
    from irsfusion.simulate import simulate

    sc = load_scenario("short")
    # first 130 s: hold, takeoff roll, rotation, start of climb
    segs = sc.segments[:3] + (dataclasses.replace(sc.segments[3], duration_s=20.0),)
    sc = sc.replace(segments=segs, gps=dataclasses.replace(sc.gps, outages=()))
    truth = trajectory.generate(sc.initial, sc.segments, sc.dt)
    sim = simulate(sc, truth=truth)
    free = strapdown.run_free(sim.nav0(), np.ascontiguousarray(sim.imu.dtheta), np.ascontiguousarray(sim.imu.dv), sim.dt)
    k0, k1 = 4000, 5000  # 20 s of aided navigation from the takeoff roll
    cfg = dataclasses.replace(sc.filter, cov_interval_s=1.0)
    setup = filter_setup(cfg, sim.imu_spec, sim.gps_spec, sim.baro_spec)
    t = truth.t[k0:k1 + 1]
    sl = slice(k0, k1)
    g = sim.gps[(sim.gps.t_s > t[0]) & (sim.gps.t_s <= t[-1])]
    b = sim.baro[(sim.baro.t_s > t[0]) & (sim.baro.t_s <= t[-1])]
    nav0 = truth.nav_state(k0)
    nav, sd, est, innov, _ = run_aided(t, sim.imu.dtheta[sl], sim.imu.dv[sl], sim.dt[sl], nav0, setup, g, b,
                                       sc.gps.lever_arm_m, True)
    np.savez(sys.argv[1], lat=truth.lat, dv=truth.dv, dtheta=truth.dtheta, free=free, nav=nav, sd=sd, est=est,
             nis=innov.nis.to_numpy())
    """
)


def _run(path, disable_jit):
    env = dict(os.environ)
    if disable_jit:
        env["NUMBA_DISABLE_JIT"] = "1"
    subprocess.run([sys.executable, "-c", SCRIPT, str(path)], check=True, env=env, capture_output=True, text=True)
    return np.load(path)


def test_compiled_equals_uncompiled(tmp_path):
    ref = _run(tmp_path / "ref.npz", True)
    jit = _run(tmp_path / "jit.npz", False)
    for key in ("lat", "dv", "dtheta", "free", "nav", "sd", "est", "nis"):
        a, b = jit[key], ref[key]
        assert a.shape == b.shape, key
        scale = np.maximum(np.abs(b), 1e-300)
        # the same IEEE operations in the same order: identical or within a few ulps
        rel = np.max(np.abs(a - b) / np.maximum(scale, np.abs(b).max() * 1e-12))
        assert rel < 1e-9, (key, rel)
    assert np.array_equal(jit["free"][:, :3], ref["free"][:, :3]) or np.abs(jit["free"] - ref["free"]).max() < 1e-9
