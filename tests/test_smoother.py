"""The closed-loop RTS smoother (irsfusion.smoother): a linear Gaussian case against batch least
squares, and the aided filter's smoothed sigma against the forward one at every row."""

import numpy as np
import pytest

from irsfusion.smoother import ForwardStore, backward
from irsfusion.smoother.rts import corrections


def _closed_loop_linear(seed=3, n=4, steps=40, m_every=3):
    """A linear Gaussian system x_{k+1} = Phi x_k + w, z = H x + v, filtered in the closed-loop
    form of the aided filter: the nominal solution m carries the estimate, the error state
    e = m - x is estimated from the innovation z_model = H m - z = H e - v, fed back (m -= c)
    and reset. Returns the store, the corrected forward solutions (steps+1, n) and the problem."""
    rng = np.random.default_rng(seed)
    Phi = np.eye(n) + 0.1 * rng.standard_normal((n, n))
    Q = np.diag(rng.uniform(0.01, 0.1, n))
    H = rng.standard_normal((2, n))
    R = np.diag([0.2, 0.3])
    P0 = np.diag(rng.uniform(0.5, 2.0, n))
    x = rng.multivariate_normal(np.zeros(n), P0)
    m = np.zeros(n)  # prior mean 0
    P = P0.copy()
    st = ForwardStore(n)
    grid_rows, pprev, phis, pms, urows, ucs = [], [], [], [], [], []
    zs, sols = [], [m.copy()]

    def update(row, m, P, z):
        S = H @ P @ H.T + R
        K = P @ H.T @ np.linalg.inv(S)
        c = K @ (H @ m - z)
        I_KH = np.eye(n) - K @ H
        urows.append(row)
        ucs.append(c)
        return m - c, I_KH @ P @ I_KH.T + K @ R @ K.T

    z0 = H @ x + rng.multivariate_normal(np.zeros(2), R)
    zs.append((0, z0))
    m, P = update(0, m, P, z0)
    sols[0] = m.copy()
    for k in range(1, steps + 1):
        x = Phi @ x + rng.multivariate_normal(np.zeros(n), Q)
        grid_rows.append(k)
        pprev.append(P.copy())
        phis.append(Phi)
        m = Phi @ m
        P = Phi @ P @ Phi.T + Q
        pms.append(P.copy())
        if k % m_every == 0:
            z = H @ x + rng.multivariate_normal(np.zeros(2), R)
            zs.append((k, z))
            m, P = update(k, m, P, z)
        sols.append(m.copy())
    rec = (np.array([len(grid_rows)]), np.array(grid_rows), np.array(pprev), np.array(phis), np.array(pms),
           np.zeros((0, n)))
    st.add_chunk(rec, np.zeros(0, np.int64), np.array(urows), np.array(ucs), P)
    return st, np.array(sols), (Phi, Q, H, R, P0, zs, steps)


def _batch_least_squares(Phi, Q, H, R, P0, zs, steps):
    """argmin over x_0..x_N of |x_0|^2_P0^-1 + sum |x_k+1 - Phi x_k|^2_Q^-1 + sum |z - H x_k|^2_R^-1
    (the MAP estimate of the same linear Gaussian problem): its normal equations solved at once;
    returns the estimates and the inverse of the information matrix (their covariance)."""
    n = Phi.shape[0]
    N = steps + 1
    rows, rhs, w = [], [], []
    L0 = np.linalg.cholesky(np.linalg.inv(P0)).T
    A = np.zeros((n, N * n))
    A[:, :n] = L0
    rows.append(A)
    rhs.append(np.zeros(n))
    Lq = np.linalg.cholesky(np.linalg.inv(Q)).T
    for k in range(steps):
        A = np.zeros((n, N * n))
        A[:, (k + 1) * n:(k + 2) * n] = Lq
        A[:, k * n:(k + 1) * n] = -Lq @ Phi
        rows.append(A)
        rhs.append(np.zeros(n))
    Lr = np.linalg.cholesky(np.linalg.inv(R)).T
    for k, z in zs:
        A = np.zeros((2, N * n))
        A[:, k * n:(k + 1) * n] = Lr @ H
        rows.append(A)
        rhs.append(Lr @ z)
    A = np.vstack(rows)
    b = np.concatenate(rhs)
    info = A.T @ A
    xhat = np.linalg.solve(info, A.T @ b)
    return xhat.reshape(N, n), np.linalg.inv(info)


def test_linear_gaussian_equals_batch_least_squares():
    st, sols, prob = _closed_loop_linear()
    sm = backward(st)
    rows = np.arange(prob[-1] + 1)
    dx = corrections(sm, rows)
    smoothed = sols - dx  # the forward solution corrected by the smoothed error (m -= dx)
    xb, cov = _batch_least_squares(*prob)
    n = sols.shape[1]
    assert np.max(np.abs(smoothed - xb)) < 1e-10 * max(1.0, np.max(np.abs(xb)))
    # smoothed covariance = the batch one (its diagonal blocks), on every grid interval and the end
    from irsfusion.smoother.rts import sd_rows
    sd = sd_rows(sm, rows)
    assert np.allclose(sd ** 2, np.array([np.diag(cov[k * n:(k + 1) * n, k * n:(k + 1) * n]) for k in rows]),
                       rtol=1e-9, atol=1e-12)
    # the forward estimate differs from the batch one before the end (the test can fail)
    assert np.max(np.abs(sols[:-5] - xb[:-5])) > 1e-3
    assert np.allclose(sols[-1], xb[-1], atol=1e-10)


@pytest.fixture(scope="module", params=["psi", "phi"])
def short_smoothed(request):
    """The short flight smoothed under both error models (the feedback differs: psi corrects in
    the computer frame, phi in the true frame; errors.remove_error)."""
    from irsfusion.pipeline import run_compare
    from irsfusion.scenario import load_scenario

    sc = load_scenario("short")
    return sc, run_compare(sc, error_model=request.param, smooth=True)


def test_smoothed_sigma_never_above_forward(short_smoothed):
    _, res = short_smoothed
    a, s = res.aided, res.smoothed
    # every row (every epoch included): smoothed sigma <= forward sigma, all states
    assert np.all(s.sd <= a.sd * (1.0 + 1e-9) + 1e-15)
    # and strictly smaller somewhere inside the outage (the fix after it corrects the states before)
    assert np.mean(s.sd[:, a.setup.layout.POS] < 0.9 * a.sd[:, a.setup.layout.POS]) > 0.1


def test_smoothed_outage_error_and_summary(short_smoothed):
    sc, res = short_smoothed
    fwd = res.summary["outage_stats"][0]["hor_err_end_m"]
    smo = res.summary["smoothed_outage_stats"][0]["hor_err_end_m"]
    assert smo < 0.5 * fwd
    assert res.summary["smoothed"]["nees_mean"] is not None


def test_streamed_backward_equals_in_memory(tmp_path):
    """The same forward pass recorded in chunks spilled to disk and smoothed chunk by chunk in
    reverse (smoother.backward_rows) gives the in-memory backward pass's values on any rows."""
    from irsfusion.navigator import aided_start, run_aided_chunk
    from irsfusion.pipeline import filter_config
    from irsfusion.scenario import load_scenario
    from irsfusion.simulate import simulate
    from irsfusion.smoother.rts import backward_rows, p9_rows, sd_rows

    sc = load_scenario("short")
    sim = simulate(sc)
    cfg = filter_config(sc)
    from irsfusion.navigator import filter_setup
    s = sim.specs
    setup = filter_setup(cfg, s.filter_imu, s.filter_gps, s.filter_baro)
    tr = sim.truth
    n = setup.layout.n
    whole = ForwardStore(n)
    state = aided_start(tr.t, sim.imu.dtheta, sim.imu.dv, sim.dt, sim.nav0(), setup)
    run_aided_chunk(tr.t, sim.imu.dtheta, sim.imu.dv, sim.dt, state, setup, sim.gps, sim.baro, final=True, record=whole)
    spilled = ForwardStore(n, spill_dir=tmp_path)
    from irsfusion.navigator import measurements_in
    state = aided_start(tr.t, sim.imu.dtheta, sim.imu.dv, sim.dt, sim.nav0(), setup)
    edges = [0, 3001, 9000, 12345, len(tr.t) - 1]  # chunk boundaries off the covariance grid
    for a, b in zip(edges[:-1], edges[1:]):
        T = tr.t[a:b + 1]
        _, _, _, _, _, state = run_aided_chunk(T, sim.imu.dtheta[a:b], sim.imu.dv[a:b], sim.dt[a:b], state, setup,
                                               measurements_in(sim.gps, T).reset_index(drop=True),
                                               measurements_in(sim.baro, T).reset_index(drop=True),
                                               final=b == len(tr.t) - 1, record=spilled)
    assert spilled.n_chunks == 4 and len(list(tmp_path.iterdir())) == 1
    sm = backward(whole)
    rows = np.unique(np.concatenate([np.arange(0, len(tr.t), 7), [3001, 3002, 9000, len(tr.t) - 1]]))
    nrows = np.arange(50, len(tr.t), 50)
    dx, sd, p9 = backward_rows(spilled, rows, nrows)
    assert np.allclose(dx, corrections(sm, rows), rtol=1e-9, atol=1e-12)
    assert np.allclose(sd, sd_rows(sm, rows), rtol=1e-9, atol=1e-15)
    assert np.allclose(p9, p9_rows(sm, nrows), rtol=1e-9, atol=1e-18)
    spilled.close()
    assert not any(tmp_path.iterdir())
