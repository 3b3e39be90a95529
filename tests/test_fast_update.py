"""The compiled Kalman update of the built-in measurements (kalman.joseph_update_into, the GPS
epoch's; filtercore.scalar_update, the baro's) against filterpy's, and the batched compiled GPS
epochs (measurements.gps.gps_run) against the per-epoch path of the loop.

filterpy's ``update`` stays the reference (kalman.update_rows): the compiled updates must equal
it to 1e-12 relative on every built-in measurement (GPS position, velocity, both stacked, baro),
in both error models (psi, phi) and both navigation frames (NED, wander), on a mid-flight
covariance (the short flight after 150 s of aiding: correlations built by the flight, variances
from 1e-11 to 4). The products are associated differently from filterpy's BLAS calls, so the
results differ by round-off: measured 7e-16 at most (x relative to its largest entry, P relative
to sqrt(P_ii P_jj)); 1e-12 leaves a factor 1000 for other machines' BLAS kernels.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest

from irsfusion import errors, filtercore, kalman, navframe, navigator
from irsfusion.measurements import stacked
from irsfusion.measurements.base import Epoch
from irsfusion.scenario import load_scenario
from irsfusion.simulate import simulate
from irsfusion.state import ALT, LAT, VD, VE, VN

REL = 1e-12  # the bound (module docstring)
T_MID = 150.0  # s of aiding before the compared update (in the climb)


@pytest.fixture(scope="module")
def flight():
    sc = load_scenario("short")
    s = sc.segments  # hold 30 s, takeoff roll, rotate, climb 60 s, 25-deg turn 60 s (test_fault_tolerance's cut)
    segs = (dataclasses.replace(s[0], duration_s=30.0), s[1], s[2], dataclasses.replace(s[3], duration_s=60.0),
            dataclasses.replace(s[5], duration_s=60.0))
    sc = sc.replace(segments=segs, gps=dataclasses.replace(sc.gps, outages=()))
    return sc, simulate(sc)


def _mid_flight(sc, sim, model, frame):
    """(setup, AidedState, k) of the filter after T_MID s of aiding (k samples)."""
    cfg = dataclasses.replace(sc.filter, error_model=model)
    setup = navigator.filter_setup(cfg, sim.imu_spec, sim.gps_spec, sim.baro_spec, frame=frame)
    k = int(np.searchsorted(sim.truth.t, T_MID))
    t = sim.truth.t[:k + 1]
    nav0 = navframe.from_ned(sim.nav0(), frame)
    st0 = navigator.aided_start(sim.truth.t, sim.imu.dtheta, sim.imu.dv, sim.dt, nav0, setup)
    st = navigator.run_aided_chunk(t, sim.imu.dtheta[:k], sim.imu.dv[:k], sim.dt[:k], st0, setup,
                                   navigator.measurements_in(sim.gps, t), navigator.measurements_in(sim.baro, t),
                                   sc.gps.lever_arm_m, True, final=False)[5]
    return setup, st, k


def _rows(sc, sim, setup, st, k):
    """(name, z, H, R) of each built-in measurement at the next GPS fix, from the models'
    ``measure`` in the filter's frame, H in its error model; and the stacked position + velocity."""
    from irsfusion.measurements.baro import Baro

    t = sim.truth.t[k - 1:k + 2]
    i = int(np.searchsorted(sim.gps["t_s"].to_numpy(), sim.truth.t[k]))
    g = sim.gps.iloc[i:i + 1].assign(t_s=sim.truth.t[k] - 0.004)  # a fix older than its sample
    pos, vel = setup.frame_parts.gps_for_chunk(setup, t, g, sc.gps.lever_arm_m, True)
    lay = setup.layout
    T = np.empty((lay.n, lay.n))
    nav = st.nav.copy()
    needs_T = setup.error_model.needs_T and setup.frame_parts.needs_T

    def to_model(H):  # navigator.run_aided_chunk's map: H_psi = H_phi T for the NED rows
        if needs_T:
            errors.fill_T(T, nav[LAT], nav[ALT], nav[VN], nav[VE], nav[VD], lay.ints, 1.0)
            return H @ T
        return H

    ep = Epoch(float(t[1]), nav, st.est.copy(), st.prev.copy(), float(sim.dt[k - 1]), st.t_decay)
    out = []
    zp, hp, rp = pos.measure(0, ep)
    zv, hv, rv = vel.measure(0, ep)
    out.append(("gps_pos", zp, to_model(hp), rp))
    out.append(("gps_vel", zv, to_model(hv), rv))
    r6 = np.zeros((6, 6))
    r6[:3, :3], r6[3:, 3:] = rp, rv
    out.append(("gps_pos+vel", np.concatenate([zp, zv]), np.vstack([to_model(hp), to_model(hv)]), r6))
    b = Baro(lay, setup.baro_sigma, np.array([1]), np.array([float(nav[ALT]) + 3.0]), np.array([0.02]))
    zb, hb, rb = b.measure(0, ep) if setup.frame == "ned" else _baro_wander(b, ep, lay)
    out.append(("baro", zb, hb, rb))
    return out


def _baro_wander(b, ep, lay):
    """The baro row of the wander filter (the NED one on its height and down velocity)."""
    from irsfusion import wander

    nav = ep.nav
    z = np.array([(nav[wander.HGT] + nav[wander.VZ] * b.back[0]) - (b.alt[0] - ep.est[lay.BARO.start])])
    H = np.zeros((1, lay.n))
    idx, val = b.row()
    H[0, idx] = val
    return z, H, np.array([[b.r]])


def _assert_equal_update(x, P, z, R, H, xc, Pc):
    xf, Pf = kalman.update_rows(x, P, z, R, H)
    Pf = 0.5 * (Pf + Pf.T)
    np.testing.assert_array_less(np.abs(xc - xf), REL * np.abs(xf).max())
    d = np.sqrt(np.diag(Pf))
    np.testing.assert_array_less(np.abs(Pc - Pf), REL * np.outer(d, d))
    assert np.array_equal(Pc, Pc.T)


@pytest.mark.parametrize("model, frame", [("psi", "ned"), ("phi", "ned"), ("psi", "wander")])
def test_compiled_update_equals_filterpy(flight, model, frame):
    """GIVEN the filter mid-flight (model, frame) WHEN each built-in measurement (GPS position,
    velocity, both stacked, baro) is applied by the compiled Joseph update and by filterpy,
    from the closed loop's zero error state and from a nonzero one THEN x and P agree to 1e-12
    relative; the baro's in-loop scalar update (filtercore.scalar_update) as well."""
    sc, sim = flight
    setup, st, k = _mid_flight(sc, sim, model, frame)
    n = setup.layout.n
    rng = np.random.default_rng(5)
    rows = _rows(sc, sim, setup, st, k)
    assert [r[0] for r in rows] == ["gps_pos", "gps_vel", "gps_pos+vel", "baro"]
    P = st.P
    assert np.diag(P).min() < 1e-10 < 1.0 < np.diag(P).max()  # a mid-flight covariance, widely scaled
    for name, z, H, R in rows:
        m = len(z)
        for x in (np.zeros(n), 0.1 * rng.standard_normal(n) * np.sqrt(np.diag(P))):
            xc, Pc = np.empty(n), np.empty((n, n))
            kalman.joseph_update_into(x, P, z, R, H, m, xc, Pc)
            _assert_equal_update(x, P, z, R, H, xc, Pc)
        if name == "baro":  # the compiled loop's scalar update on the sparse row
            idx = np.flatnonzero(H[0])
            xs, Ps = np.zeros(n), P.copy()
            ok, nis, y, s = filtercore.scalar_update(xs, Ps, idx, H[0, idx], float(z[0]), float(R[0, 0]), np.inf,
                                                     np.empty((2, n)))
            assert ok and s == pytest.approx(float(H[0] @ P @ H[0] + R[0, 0]), rel=1e-13)
            _assert_equal_update(np.zeros(n), P, z, R, H, xs, Ps)


def test_compiled_update_hand_case():
    """A 2-state update solved by hand (tests/test_kalman.py's): x = [p, v], P = [[2, 1], [1, 2]],
    p measured (R = 1) as 3: S = 3, K = [2/3, 1/3], x+ = [2, 1], P+ = [[2/3, 1/3], [1/3, 5/3]]."""
    x, P = np.zeros(2), np.array([[2.0, 1.0], [1.0, 2.0]])
    xc, Pc = np.empty(2), np.empty((2, 2))
    kalman.joseph_update_into(x, P, np.array([3.0]), np.array([[1.0]]), np.array([[1.0, 0.0]]), 1, xc, Pc)
    np.testing.assert_allclose(xc, [2.0, 1.0], rtol=1e-15)
    np.testing.assert_allclose(Pc, [[2 / 3, 1 / 3], [1 / 3, 5 / 3]], rtol=1e-15)


def _faulty(sim):
    """The flight's GPS and baro with faults the gate-health step acts on: a 100-m north jump for
    8 s (the GPS position reset after 5 s), one velocity outlier and 7 s of baro 60 m high (the
    baro bias reset)."""
    gps, baro = sim.gps.copy(), sim.baro.copy()
    t = gps.t_s.to_numpy()
    jump = (t >= 100.0) & (t < 108.0)
    gps.loc[jump, "lat_deg"] += np.degrees(100.0 / 6378137.0)
    gps.loc[int(np.searchsorted(t, 140.0)), "ve_mps"] += 8.0
    tb = baro.t_s.to_numpy()
    baro.loc[(tb >= 160.0) & (tb < 167.0), "alt_m"] += 60.0
    return gps, baro


@pytest.mark.parametrize("model, heading_off_deg", [("psi", 0.0), ("phi", 30.0)])
def test_batched_gps_epochs_equal_per_epoch_path(flight, model, heading_off_deg):
    """GIVEN the flight with GPS and baro faults (and, in one case, the initial heading 30 deg
    off: the heading consistency test fires) WHEN the loop runs the GPS epochs in batches
    (gps_run up to the first epoch that needs the gate-health step) and one epoch a call (as
    with the smoother's store, which records each epoch's correction) THEN navigation, sd,
    estimates, innovations, NEES epochs and the resets are the same bit for bit."""
    from irsfusion.attitude import euler_to_quat, quat_to_euler
    from irsfusion.smoother.store import ForwardStore
    from irsfusion.state import NAV_QUAT

    sc, sim = flight
    cfg = dataclasses.replace(sc.filter, error_model=model)
    setup = navigator.filter_setup(cfg, sim.imu_spec, sim.gps_spec, sim.baro_spec)
    nav0 = sim.nav0().copy()
    if heading_off_deg:
        r, p, y = quat_to_euler(nav0[NAV_QUAT])
        nav0[NAV_QUAT] = euler_to_quat(r, p, y + np.radians(heading_off_deg))
    gps, baro = _faulty(sim)
    tr = sim.truth

    def run(record):
        st0 = navigator.aided_start(tr.t, sim.imu.dtheta, sim.imu.dv, sim.dt, nav0, setup)
        return navigator.run_aided_chunk(tr.t, sim.imu.dtheta, sim.imu.dv, sim.dt, st0, setup, gps, baro,
                                         sc.gps.lever_arm_m, True, final=True, record=record)

    a = run(None)
    b = run(ForwardStore(setup.layout.n))
    sensors = {r[1] for r in a[5].resets}
    assert {"gps_pos", "baro"} <= sensors and (("heading" in sensors) == bool(heading_off_deg)), a[5].resets
    inn = a[3]
    assert (inn.accepted == 0).sum() >= 15  # the faults were rejected before the resets
    for i in range(3):
        assert np.array_equal(a[i], b[i])
    pd.testing.assert_frame_equal(a[3], b[3], check_exact=True)
    assert np.array_equal(a[4][0], b[4][0]) and np.array_equal(a[4][1], b[4][1])
    assert a[5].resets == b[5].resets and a[5].gate == b[5].gate
    assert np.array_equal(a[5].P, b[5].P)
