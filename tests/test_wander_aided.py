"""GPS/baro-aided navigation across the North Pole with the wander-frame models: a minimal
closed-loop error-state EKF written here, in the test, out of the pure pieces (wander.step loop,
wander_errors F / G Qc G^T / measurement models / feedback, errors.discretize), as the reference
the composable estimator must reproduce once the frame is plugged into it. It checks that the
pieces fit together: the error stays at the GPS level through the crossing and the filter's
covariance is honest about it (NEES)."""

import dataclasses
import math

import numpy as np
import pytest

from irsfusion import earth, errors, greatcircle as gc, wander, wander_errors as we
from irsfusion.attitude import quat_to_mat
from irsfusion.navigator import filter_setup
from irsfusion.sensors import baro as baro_mod
from irsfusion.sensors import gps as gps_mod
from irsfusion.sensors.imu import corrupt_imu, load_imu_spec
from irsfusion.scenario import load_route_scenario


def _true_wnav(truth, k):
    return gc.wander_state0(truth, k, 0.0)  # only its ECEF content enters the psi error definitions


def _update(x, P, z, H, R):
    """Joseph-form Kalman update (Groves Eq. 3.58 family); returns the NIS."""
    y = z - H @ x
    S = H @ P @ H.T + R
    K = np.linalg.solve(S, H @ P).T
    x += K @ y
    ikh = np.eye(len(x)) - K @ H
    P[:] = ikh @ P @ ikh.T + K @ R @ K.T
    return float(y @ np.linalg.solve(S, y))


def run_aided_wander(truth, imu, gps, baro, setup, rng_init, t_end=None):
    """Closed loop at 1 Hz (GPS position + velocity, then baro), covariance step of 1 s, IMU
    errors fed back into the increments, navigation errors into the state (remove_error).
    Returns (t, nees (m,), err (m, 9), sd (m, 9))."""
    lay = setup.layout
    li = lay.ints
    n = lay.n
    dt = truth.dt
    per = int(round(1.0 / dt))
    P = setup.p0.copy()
    x = np.zeros(n)
    # the filter starts from a state drawn from its own P0 (navigation block)
    dx0 = np.zeros(n)
    dx0[:9] = rng_init.multivariate_normal(np.zeros(9), P[:9, :9])
    w = we.inject_error(_true_wnav(truth, 0), dx0, li)
    est = np.zeros(n)  # accumulated IMU-error estimates (BG, BA, SG, SA slices)
    prev = np.r_[imu.dtheta[0], imu.dv[0]]
    F = np.zeros((n, n))
    GQ = np.zeros((n, n))
    g_t = np.round(gps["t_s"].to_numpy() / dt).astype(int)
    g_ecef = np.column_stack(earth.lla_to_ecef(np.radians(gps["lat_deg"].to_numpy()), np.radians(gps["lon_deg"].to_numpy()),
                                               gps["alt_m"].to_numpy()))
    g_vn = gps[["vn_mps", "ve_mps", "vd_mps"]].to_numpy()
    g_at = dict(zip(g_t, range(len(g_t))))
    b_t = np.round(baro["t_s"].to_numpy() / dt).astype(int)
    b_at = dict(zip(b_t, baro["alt_m"].to_numpy()))
    kmax = len(truth.t) - 1 if t_end is None else int(round(t_end / dt))
    out_t, nees, errs, sds = [], [], [], []
    for k0 in range(0, kmax, per):
        k1 = min(kmax, k0 + per)
        th = imu.dtheta[k0:k1] - est[lay.BG] * dt
        vv = imu.dv[k0:k1] - est[lay.BA] * dt
        if lay.scale_factors:
            th = th - imu.dtheta[k0:k1] * est[lay.SG]
            vv = vv - imu.dv[k0:k1] * est[lay.SA]
        th, vv = np.ascontiguousarray(th), np.ascontiguousarray(vv)
        cb = quat_to_mat((w[13], w[14], w[15], w[16]))
        T = (k1 - k0) * dt
        we.fill_F(F, tuple(w[:9]), w[9], w[10], w[11], w[12], cb @ (vv.sum(0) / T), cb, np.ascontiguousarray(th.sum(0) / T),
                  li, setup.tau)
        we.fill_GQGt(GQ, cb, setup.qc, li)
        phi, qd = errors.discretize(F, GQ, T)
        P[:] = phi @ P @ phi.T + qd
        x = phi @ x
        w = wander.run_free_chunk(w, prev, th, vv, np.full(k1 - k0, dt))[-1]
        k = k1
        if k in g_at:
            j = g_at[k]
            # the simulator forms the NED velocity at the true antenna position: back to ECEF there
            v_e = earth.mat_ne(truth.lat[k], truth.lon[k]).T @ g_vn[j]
            zp, Hp, Rp = we.gps_position_measurement(w, g_ecef[j], np.zeros(3), setup.gps_sigma_ne, setup.gps_sigma_d, lay)
            if lay.GPS is not None:
                Hp[:, lay.GPS] = -np.eye(3)
            _update(x, P, zp, Hp, Rp)
            zv, Hv, Rv = we.gps_velocity_measurement(w, v_e, np.zeros(3), np.zeros(3), setup.gps_vel_sigma, lay)
            _update(x, P, zv, Hv, Rv)
        if k in b_at:
            zb, Hb, Rb = we.baro_measurement(w, b_at[k], setup.baro_sigma, lay)
            _update(x, P, zb, Hb, Rb)
        # feedback: navigation errors into the state, IMU errors into the increments; the baro and
        # GPS error states stay in x (they are errors of the aiding sensors, not of the INS)
        w = we.remove_error(w, x, li)
        for blk in (lay.BG, lay.BA, lay.SG, lay.SA):
            if blk is not None:
                est[blk] += x[blk]
                x[blk] = 0.0
        x[:9] = 0.0
        e = np.zeros(n)
        we.nav_error(w, _true_wnav(truth, k), li, e)
        out_t.append(truth.t[k])
        errs.append(e[:9].copy())
        sds.append(np.sqrt(np.diag(P)[:9]))
        nees.append(float(e[:9] @ np.linalg.solve(P[:9, :9], e[:9])))
    return np.array(out_t), np.array(nees), np.array(errs), np.array(sds)


@pytest.fixture(scope="module")
def aided():
    sc = load_route_scenario("transpolar_short")
    sc = dataclasses.replace(sc, filter=dataclasses.replace(sc.filter, scale_factor_states=True))
    truth = gc.generate_scenario(sc)
    spec = load_imu_spec(sc.imu.spec)
    gspec = gps_mod.load_gps_spec(sc.gps.spec)
    bspec = baro_mod.load_baro_spec(sc.baro.spec)
    setup = filter_setup(sc.filter, spec, gspec, bspec)
    r_imu, r_gps, r_baro, r_init = (np.random.default_rng(s) for s in np.random.SeedSequence(sc.seed).spawn(4))
    imu = corrupt_imu(truth.dtheta, truth.dv, truth.dt, spec, r_imu)
    gps = gps_mod.simulate_gps(truth.t, truth.lat, truth.lon, truth.alt, *truth.vel_n.T, truth.quat_nb, np.zeros(3), gspec,
                               None, r_gps)
    baro = baro_mod.simulate_baro(truth.t, truth.alt, bspec, r_baro)
    t_end = float(truth.t[np.argmax(truth.lat)]) + 1200.0  # 20 minutes past the crossing
    return truth, run_aided_wander(truth, imu, gps, baro, setup, r_init, t_end)


def test_aided_error_stays_at_gps_level_through_the_pole(aided):
    """GIVEN the tactical IMU, GPS 1 Hz (position + velocity) and baro 10 Hz across the pole
    (1.9 km off), THEN the horizontal error stays at the GPS level (free inertial would be ~3 km
    at the crossing, benchmarks/polar.py) and the vertical at the baro level."""
    truth, (t, nees, err, sd) = aided
    kp = float(truth.t[np.argmax(truth.lat)])
    hor = np.hypot(err[:, 0], err[:, 1])
    late = t > 300.0  # after the initial convergence
    assert np.sqrt(np.mean(hor[late] ** 2)) < 4.0  # measured 1.4 m (GPS white 2.5 m per axis)
    assert np.abs(err[late, 2]).max() < 8.0  # measured 3.9 m
    around = np.abs(t - kp) < 120.0
    assert hor[around].max() < 8.0  # measured 1.8 m
    assert np.abs(err[late, 6:9]).max() < math.radians(0.5)  # measured 0.11 deg (heading)


def test_aided_filter_is_consistent_over_the_pole(aided):
    """Time-averaged NEES of the 9 navigation states (expectation 9): one run, whose epochs are
    correlated, so the band is loose -- measured 5.0 here, 8.4-9.7 for seeds 1-3; the heading
    part is the pessimistic one (mean (e/sd)^2 0.06-0.14: heading is weakly observable on a
    straight great circle, its sigma grows while the error stays small). The errors lie within
    3 sigma at least 97 % of the time on every axis (measured >= 99.5 %)."""
    truth, (t, nees, err, sd) = aided
    late = t > 300.0
    assert 3.0 < nees[late].mean() < 18.0, nees[late].mean()
    frac = (np.abs(err[late]) < 3.0 * sd[late]).mean(axis=0)
    assert frac.min() > 0.97, frac
