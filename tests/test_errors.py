"""psi/phi error models: Jacobians against perturbed nonlinear runs, the psi <-> phi mapping,
Van Loan discretization, and analytic Schuler / vertical-channel checks."""

import math

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.spatial.transform import Rotation

from irsfusion import earth, errors, strapdown, trajectory
from irsfusion.attitude import attitude_error, euler_to_mat, mat_to_quat, quat_to_mat

DT = 0.01  # s, IMU interval
# window t = 15 ... 35 s: end of the accelerating climb, the roll into the turn and the steady
# climbing turn. 20 s rather than 10 s so that the earth-rate and transport-rate terms
# (~1e-5 1/s) change the columns by more than the column tolerance: with it, flipping the sign
# of any single F entry fails test_jacobian_columns except three of size v_D/R or v^2/R^2.
K0, K = 1500, 2000
COLUMN_RTOL = 2e-4  # measured maximum 6.8e-5 (second order: quartered when dx0 is halved)
NOISE = errors.NoiseParams(gyro_arw=1e-4, accel_vrw=1e-3)  # tau = inf: constant sensor errors

# perturbation size per block: 5 m, 0.05 m/s, 1e-4 rad, 1e-5 rad/s (2 deg/h), 1e-3 m/s^2 (100 ug),
# 1 m baro bias, 1e-4 (100 ppm) scale factors
BLOCK_SCALE = {"POS": 5.0, "VEL": 0.05, "ATT": 1e-4, "BG": 1e-5, "BA": 1e-3, "BARO": 1.0, "SG": 1e-4, "SA": 1e-4,
               "MG": 1e-4, "MA": 1e-4}  # misalignment 100 urad
# float noise floors of the perturbed-minus-nominal errors after 20 s (latitude round-off
# accumulates ~3e-8 m): below these a residual is not a model error
FLOOR = {"POS": 2e-7, "VEL": 1e-10, "ATT": 1e-13}
NAV_BLOCKS = ("POS", "VEL", "ATT")


def _scales(lay):
    s = np.zeros(lay.n)
    for key, val in BLOCK_SCALE.items():
        sl = getattr(lay, key)
        if sl is not None:
            s[sl] = val
    return s


@pytest.fixture(scope="module")
def window():
    """Nominal (unperturbed mechanization) over the window and its ideal increments."""
    init = trajectory.InitialState(36.702064, 3.228181, 1000.0, 56.0, 2.0, speed_mps=150.0)
    segs = (
        trajectory.Segment("climb", 20.0, accel_mps2=1.0, path_angle_deg=5.0),
        trajectory.Segment("turn", 20.0, bank_deg=30, transition_s=5),
    )
    tr = trajectory.generate(init, segs, DT)
    nav0 = tr.nav_state(K0)
    dth = np.ascontiguousarray(tr.dtheta[K0 : K0 + K])
    dv = np.ascontiguousarray(tr.dv[K0 : K0 + K])
    nom = strapdown.run_free(nav0, dth, dv, np.full(K, DT))
    return nav0, dth, dv, nom


_PHI_CACHE = {}


def transition(window, model, lay, mutate=None):
    """Phi(T) = product of the per-interval discretized transitions along the nominal, F at the
    interval midpoint (second-order accurate in dt). ``mutate(F)`` edits F (mutation checks)."""
    key = (model, lay.n)
    if mutate is None and key in _PHI_CACHE:
        return _PHI_CACHE[key]
    _, dth, dv, nom = window
    code = errors.model_code(model)
    F = np.zeros((lay.n, lay.n))
    Q = np.zeros((lay.n, lay.n))
    P = np.eye(lay.n)
    for k in range(K):
        mid = 0.5 * (nom[k] + nom[k + 1])
        mid[6:] /= np.linalg.norm(mid[6:])
        c = quat_to_mat(tuple(mid[6:]))
        f_n = c @ (dv[k] / DT)
        errors.fill_F(F, code, mid[0], mid[2], mid[3], mid[4], mid[5], f_n, c, dth[k] / DT, lay.ints, NOISE.taus)
        if mutate is not None:
            mutate(F)
        phi_k, _ = errors.discretize(F, Q, DT)
        P = phi_k @ P
    if mutate is None:
        _PHI_CACHE[key] = P
    return P


def perturbed_error(window, model, lay, dx0):
    """Nonlinear error at T of a run started at nominal + dx0 whose increments carry the sensor
    errors of dx0 (constant bias b: + b dt; scale factor s: + s * increment)."""
    nav0, dth, dv, nom = window
    code = errors.model_code(model)
    nav_c = errors.inject_error(nav0, dx0, code, lay.ints)
    th = dth + dx0[lay.BG] * DT
    vv = dv + dx0[lay.BA] * DT
    if lay.scale_factors:
        th = th + dth * dx0[lay.SG]
        vv = vv + dv * dx0[lay.SA]
    if lay.misalignment:  # + M dtheta, M dv with M's off-diagonals from dx0 (sensors/imu.py, Groves Eq. 4.18)
        th = th + dth @ _misalign_matrix(dx0[lay.MG]).T
        vv = vv + dv @ _misalign_matrix(dx0[lay.MA]).T
    run = strapdown.run_free(nav_c, np.ascontiguousarray(th), np.ascontiguousarray(vv), np.full(K, DT))
    dx = dx0.copy()  # sensor errors are constant (tau = inf); BARO is not observed by the INS
    errors.nav_error(run[-1], nom[-1], code, lay.ints, dx)
    return dx


def _misalign_matrix(m6):
    """The 3x3 M whose off-diagonals, row-major, are m6 (state.MISALIGN_IJ)."""
    from irsfusion.state import MISALIGN_IJ

    m = np.zeros((3, 3))
    for v, (i, j) in zip(m6, MISALIGN_IJ):
        m[i, j] = v
    return m


def block_norms(lay, x):
    return {b: np.linalg.norm(x[getattr(lay, b)]) for b in NAV_BLOCKS}


# ---- layout and definitions ---------------------------------------------------------------------


@pytest.mark.parametrize("scale", [False, True])
@pytest.mark.parametrize("gps", [False, True])
def test_layout(scale, gps):
    """The named contract: every block of the composition owns a disjoint slice, the slices tile
    the state (and the driving noises the noise input), the kernels' named indices are the slice
    starts (-1 for an absent block), and names() labels each state by its block."""
    from irsfusion import state

    lay = errors.make_layout(scale, gps)
    sizes = {b.name: b.size for b in lay.blocks}
    assert lay.n == sum(sizes.values()) == 16 + 6 * scale + 3 * gps
    idx = np.concatenate([np.arange(lay.n)[getattr(lay, b.name)] for b in lay.blocks])
    np.testing.assert_array_equal(np.sort(idx), np.arange(lay.n))
    noise = [getattr(lay, w) for w, _ in state.NAV_NOISE] + [getattr(lay, b.noise) for b in lay.blocks if b.noise]
    np.testing.assert_array_equal(np.sort(np.concatenate([np.arange(lay.n_noise)[s] for s in noise])),
                                  np.arange(lay.n_noise))
    li = lay.ints
    for name in state.LayoutIndex._fields:
        s = getattr(lay, name)
        assert getattr(li, name) == (s if isinstance(s, int) else (s.start if s is not None else -1))
    assert (li.SG >= 0) == scale and (li.GPS >= 0) == gps and li.BARO >= 0
    names = lay.names()
    assert len(names) == lay.n and names[lay.BARO.start] == "BARO" and names[lay.ATT.start + 2] == "ATT_D"
    # the navigation error leads every composition (the measurement rows and NEES rely on it)
    assert lay.nav == slice(0, state.N_NAV_ERR)
    with pytest.raises(ValueError, match="POS, VEL, ATT"):
        state.layout_from_blocks((state.BG, state.BA) + state.NAV_ERROR)


def _reference_error(nav_c, nav_t, model):
    """The documented definitions, written independently (earth.mat_ne, scipy Rotation)."""
    dn, de, dd = earth.local_ned_offset(nav_c[0], nav_c[1], nav_c[2], nav_t[0], nav_t[1], nav_t[2])
    c_c, c_t = quat_to_mat(tuple(nav_c[6:])), quat_to_mat(tuple(nav_t[6:]))
    if model == "phi":
        att = attitude_error(nav_c[None, 6:], nav_t[None, 6:])[0][0]
        dv = nav_c[3:6] - nav_t[3:6]
    else:
        c_nn = earth.mat_ne(nav_c[0], nav_c[1]) @ earth.mat_ne(nav_t[0], nav_t[1]).T  # C_n'n
        att = -Rotation.from_matrix(c_c @ (c_nn @ c_t).T).as_rotvec()  # (I - [psi x]) = C_c C_n'b^T
        dv = nav_c[3:6] - c_nn @ nav_t[3:6]
    return np.r_[dn, de, dd, dv, att]


@pytest.mark.parametrize("model", ["psi", "phi"])
def test_nav_error_definitions_and_round_trip(window, model):
    nav0 = window[0]
    lay = errors.make_layout(False)
    code = errors.model_code(model)
    dx = np.zeros(lay.n)
    dx[:9] = [300.0, -200.0, 50.0, 0.3, -0.2, 0.1, 2e-4, -1e-4, 3e-4]
    nav_c = errors.inject_error(nav0, dx, code, lay.ints)
    ref = _reference_error(nav_c, nav0, model)
    np.testing.assert_allclose(ref[:6], dx[:6], rtol=0, atol=1e-9)
    np.testing.assert_allclose(ref[6:9], dx[6:9], rtol=0, atol=1e-11)  # small-angle vs rotvec: O(att^3)
    back = np.zeros(lay.n)
    errors.nav_error(nav_c, nav0, code, lay.ints, back)
    np.testing.assert_allclose(back[:9], dx[:9], rtol=0, atol=1e-9)
    nav_t = errors.remove_error(nav_c, dx, code, lay.ints)  # the closed-loop correction
    np.testing.assert_allclose(nav_t[:2], nav0[:2], rtol=0, atol=1e-14)
    np.testing.assert_allclose(nav_t[2:], nav0[2:], rtol=0, atol=1e-9)
    # psi and phi differ exactly by dtheta: a pure position error leaves psi = 0 but phi != 0
    dx_pos = np.zeros(lay.n)
    dx_pos[lay.POS] = [100.0, 100.0, 0.0]
    e = np.zeros(lay.n)
    errors.nav_error(errors.inject_error(nav0, dx_pos, errors.PHI, lay.ints), nav0, errors.PSI, lay.ints, e)
    m, n = earth.radii(nav0[0])
    lat, h = nav0[0], nav0[2]
    dtheta = 100.0 * np.array([1.0 / (n + h), -1.0 / (m + h), -math.tan(lat) / (n + h)])
    np.testing.assert_allclose(e[lay.ATT], -dtheta, rtol=1e-4)  # phi = 0 -> psi = -dtheta (+ O(dtheta^2))


# ---- the core test: Jacobians against the nonlinear mechanization ---------------------------------


@pytest.mark.parametrize("scale", [False, True])
@pytest.mark.parametrize("model", ["psi", "phi"])
def test_jacobian_full_perturbation_second_order(window, model, scale):
    """GIVEN a 20 s window through the roll into a 30 deg turn, WHEN the nominal is perturbed by
    dx0 (all states) and run through the nonlinear mechanization, THEN dx(T) = Phi(T) dx0 to
    second order: relative residual small, and quartered when dx0 is halved."""
    lay = errors.make_layout(scale)
    P = transition(window, model, lay)
    rng = np.random.default_rng(7)
    dx0 = _scales(lay) * rng.choice([-1.0, 1.0], lay.n) * rng.uniform(0.5, 1.0, lay.n)
    res = []
    for s in (1.0, 0.5):
        nl = perturbed_error(window, model, lay, s * dx0)
        r = nl - P @ (s * dx0)
        res.append((block_norms(lay, r), block_norms(lay, nl)))
    (r1, n1), (r2, _) = res
    for b in NAV_BLOCKS:
        assert r1[b] < 1e-3 * n1[b], (b, r1[b], n1[b])  # measured <= 9e-5
        assert 3.0 < r1[b] / r2[b] < 5.5, (b, r1[b], r2[b])


@pytest.mark.parametrize("model", ["psi", "phi"])
def test_jacobian_columns(window, model):
    """Each state perturbed alone (22-state layout): every nav block of every column of Phi(T)
    matches the nonlinear response, so a wrong sign in any F block that matters fails."""
    lay = errors.make_layout(True)
    P = transition(window, model, lay)
    scales = _scales(lay)
    names = lay.names()
    for j in range(lay.n):
        dx0 = np.zeros(lay.n)
        dx0[j] = scales[j]
        nl = perturbed_error(window, model, lay, dx0)
        r = block_norms(lay, nl - P @ dx0)
        n = block_norms(lay, nl)
        for b in NAV_BLOCKS:
            assert r[b] <= COLUMN_RTOL * n[b] + FLOOR[b], (names[j], b, r[b], n[b])


@pytest.mark.parametrize("model", ["psi", "phi"])
def test_jacobian_misalignment_columns(window, model):
    """GIVEN the 34-state layout with the misalignment states MG, MA, WHEN one off-diagonal of
    the gyro or accelerometer M is perturbed alone (100 urad) and the increments run through the
    nonlinear mechanization, THEN every nav block of its column of Phi(T) matches (the F columns
    -C[:, i] w_j and C[:, i] f_j of errors.fill_sensor_blocks); each response is far above the
    float floor, so a wrong sign or a swapped (i, j) fails. And the full perturbation of all 34
    states agrees to second order (residual quartered when dx0 is halved)."""
    lay = errors.make_layout(True, misalignment=True)
    assert lay.n == 34 and lay.names()[lay.MG.start + 1] == "MG_xz"
    P = transition(window, model, lay)
    scales = _scales(lay)
    for j in list(range(lay.MG.start, lay.MG.stop)) + list(range(lay.MA.start, lay.MA.stop)):
        dx0 = np.zeros(lay.n)
        dx0[j] = scales[j]
        nl = perturbed_error(window, model, lay, dx0)
        r = block_norms(lay, nl - P @ dx0)
        n = block_norms(lay, nl)
        blk = "ATT" if j < lay.MG.stop else "VEL"  # the block a gyro / accelerometer misalignment drives
        assert n[blk] > 1e4 * FLOOR[blk], (lay.names()[j], n)
        for b in NAV_BLOCKS:
            assert r[b] <= COLUMN_RTOL * n[b] + FLOOR[b], (lay.names()[j], b, r[b], n[b])
    rng = np.random.default_rng(8)
    dx0 = scales * rng.choice([-1.0, 1.0], lay.n) * rng.uniform(0.5, 1.0, lay.n)
    (r1, n1), (r2, _) = [(block_norms(lay, perturbed_error(window, model, lay, s * dx0) - P @ (s * dx0)),
                          block_norms(lay, perturbed_error(window, model, lay, s * dx0))) for s in (1.0, 0.5)]
    for b in NAV_BLOCKS:
        assert r1[b] < 1e-3 * n1[b], (b, r1[b], n1[b])  # as test_jacobian_full_perturbation_second_order
        assert 3.0 < r1[b] / r2[b] < 5.5, (b, r1[b], r2[b])


# ---- psi <-> phi mapping --------------------------------------------------------------------------


def test_mapping_of_nonlinear_errors(window):
    """The same perturbed run expressed in both models: dx_phi = T dx_psi to first order."""
    nav0, dth, dv, nom = window
    lay = errors.make_layout(False)
    dx0 = _scales(lay) * np.r_[1, -1, 1, -1, 1, 1, 1, -1, 1, 1, -1, 1, -1, 1, 1, 1]
    res = []
    for s in (1.0, 0.5):
        nav_c = errors.inject_error(nav0, s * dx0, errors.PHI, lay.ints)
        th, vv = dth + s * dx0[lay.BG] * DT, dv + s * dx0[lay.BA] * DT
        run = strapdown.run_free(nav_c, th, vv, np.full(K, DT))
        for k in (0, K):
            e_psi, e_phi = np.zeros(lay.n), np.zeros(lay.n)
            errors.nav_error(run[k], nom[k], errors.PSI, lay.ints, e_psi)
            errors.nav_error(run[k], nom[k], errors.PHI, lay.ints, e_phi)
            r = e_phi - errors.mapping_psi_to_phi(nom[k], lay) @ e_psi
            back = errors.mapping_phi_to_psi(nom[k], lay) @ e_phi - e_psi
            if k == K:
                res.append((block_norms(lay, r), block_norms(lay, e_phi), block_norms(lay, back)))
    (r1, n1, b1), (r2, _, _) = res
    for b in ("VEL", "ATT"):  # POS is common to both models
        assert r1[b] < 1e-5 * n1[b] and b1[b] < 1e-5 * n1[b], (b, r1[b], n1[b])  # measured 2e-7
        assert 3.0 < r1[b] / r2[b] < 5.5, (b, r1[b], r2[b])
    T = errors.mapping_psi_to_phi(nom[0], lay)
    np.testing.assert_array_equal(errors.mapping_phi_to_psi(nom[0], lay) @ T, np.eye(lay.n))
    assert T[lay.ATT, lay.POS].any() and T[lay.VEL, lay.POS].any()


def test_mapping_commutes_with_transitions(window):
    """T(t1) Phi_psi = Phi_phi T(t0): the two models are the same linear system in two sets of
    coordinates (up to the O(dt^2) discretization of the time-varying F)."""
    nom = window[3]
    lay = errors.make_layout(True)
    lhs = errors.mapping_psi_to_phi(nom[K], lay) @ transition(window, "psi", lay)
    rhs = transition(window, "phi", lay) @ errors.mapping_psi_to_phi(nom[0], lay)
    for key in ("POS", "VEL", "ATT"):
        sl = getattr(lay, key)
        assert np.abs(lhs[sl] - rhs[sl]).max() < 1e-7 * np.abs(rhs[sl]).max(), key
    np.testing.assert_array_equal(lhs[lay.BG.start :], rhs[lay.BG.start :])


# ---- discretization -------------------------------------------------------------------------------


def _qd_rel(a, b):
    return np.linalg.norm(a - b) / np.linalg.norm(b)


@pytest.mark.parametrize("model", ["psi", "phi"])
def test_van_loan_matches_scipy_reference(window, model):
    _, dth, dv, nom = window
    lay = errors.make_layout(True)
    noise = errors.NoiseParams(
        gyro_arw=3e-5, accel_vrw=2e-4, gyro_bias_sigma=5e-6, gyro_bias_tau=600.0, accel_bias_rw=1e-6,
        baro_bias_sigma=10.0, baro_bias_tau=300.0, gyro_scale_sigma=1e-4, gyro_scale_tau=3600.0,
        accel_scale_rw=1e-7,
    )
    F, G, Qc = errors.error_matrices(model, nom[600], dv[600] / DT, dth[600] / DT, lay, noise)
    Q = G @ Qc @ G.T
    for dt in (0.01, 0.1, 1.0, 10.0):  # 0 to 8 squarings
        phi, qd = errors.discretize(F, Q, dt)
        phi_r, qd_r = errors.discretize_reference(F, Q, dt)
        assert _qd_rel(phi, phi_r) < 1e-12 and _qd_rel(qd, qd_r) < 1e-12, dt
        np.testing.assert_array_equal(qd, qd.T)
    rng = np.random.default_rng(3)
    A = rng.normal(size=(22, 22))  # dense, no structure to lean on
    B = rng.normal(size=(22, 22))
    for dt in (0.01, 0.3):
        phi, qd = errors.discretize(A, B @ B.T, dt)
        phi_r, qd_r = errors.discretize_reference(A, B @ B.T, dt)
        assert _qd_rel(phi, phi_r) < 1e-12 and _qd_rel(qd, qd_r) < 1e-12, dt


def _expm_longdouble(a):
    """exp(a) in numpy long double (x86: 64-bit mantissa): scaling to norm 1/4, 40 Taylor
    terms, squaring (the reference for the entry-wise check below)."""
    a = np.asarray(a, np.longdouble)
    s = max(0, int(np.ceil(np.log2(float(np.abs(a).sum(0).max()) / 0.25))))
    a = a / (2**s)
    e = np.eye(len(a), dtype=np.longdouble)
    t = e.copy()
    for k in range(1, 40):
        t = t @ a / k
        e = e + t
    for _ in range(s):
        e = e @ e
    return e


@pytest.mark.parametrize("model", ["psi", "phi"])
def test_van_loan_every_entry_against_long_double(model):
    """GIVEN the 25-state F of a manoeuvre (1.5 g, 0.1-0.3 rad/s) with every noise input WHEN
    discretized over 0.1, 1 and 10 s (balanced: no squaring at 1 s) THEN every nonzero entry of
    Phi and Qd is within 1e-11 relative of the Van Loan block exponential in long double, and
    the zeros of Phi are exact zeros (the norm-wise test above cannot see a small entry's
    error)."""
    if np.finfo(np.longdouble).nmant < 60:
        pytest.skip("no extended long double on this platform")
    lay = errors.make_layout(True, gps_states=True)
    noise = errors.NoiseParams(gyro_arw=1e-5, accel_vrw=1e-4, gyro_bias_tau=3600.0, accel_bias_tau=3600.0,
                               baro_bias_tau=600.0, gyro_bias_rw=1e-7, accel_bias_rw=1e-6, gps_tau=300.0, gps_rw=0.1,
                               gyro_scale_rw=1e-7, accel_scale_rw=1e-7, baro_bias_rw=0.01)
    nav = np.r_[0.64, 0.05, 3000.0, 200.0, 30.0, -2.0, mat_to_quat(euler_to_mat(0.2, 0.1, 0.8))]
    F, G, Qc = errors.error_matrices(model, nav, [3.0, 2.0, -15.0], [0.1, 0.2, 0.3], lay, noise)
    Q = G @ Qc @ G.T
    n = F.shape[0]
    for dt in (0.1, 1.0, 10.0):
        phi, qd = errors.discretize(F, Q, dt)
        sc = np.abs(Q).max()
        a = np.zeros((2 * n, 2 * n))
        a[:n, :n], a[:n, n:], a[n:, n:] = -F, Q / sc, F.T
        e = _expm_longdouble(a * dt)
        phi_r = e[n:, n:].T
        qd_r = phi_r @ e[:n, n:] * sc
        qd_r = (qd_r + qd_r.T) / 2
        for got, ref, name in ((phi, phi_r, "Phi"), (qd, qd_r, "Qd")):
            nz = ref != 0
            rel = float((np.abs(got - ref)[nz] / np.abs(ref)[nz]).max())
            assert rel < 1e-11, (name, dt, rel)
        assert np.array_equal(phi == 0, phi_r == 0), dt


@pytest.mark.parametrize("scale_factors", [False, True])
def test_van_loan_sensor_block_skip_against_full_series(scale_factors):
    """GIVEN the 19- and 25-state F of a manoeuvre, whose sensor-error rows (no entry off the
    diagonal, independent noises) are its last rows, so that the Qd series skips their exact
    zeros (vanloan._qd_skip) WHEN discretized over 0.01, 0.1 and 1 s (the covariance grid's
    range, scenario.FilterConfig.cov_interval_s <= 1 s) THEN Qd's sensor-error block
    is exactly diagonal, and Phi and Qd agree to 1e-13 relative (norm-wise) and 1e-11 entry-wise
    with the full series, which runs on the same F with a sensor state moved to the first row
    (no suffix of sensor rows: vanloan._qd_skip gives m = n)."""
    lay = errors.make_layout(scale_factors, gps_states=True)
    noise = errors.NoiseParams(gyro_arw=1e-5, accel_vrw=1e-4, gyro_bias_tau=3600.0, accel_bias_tau=3600.0,
                               baro_bias_tau=600.0, gyro_bias_rw=1e-7, accel_bias_rw=1e-6, gps_tau=300.0, gps_rw=0.1,
                               gyro_scale_rw=1e-7, accel_scale_rw=1e-7, baro_bias_rw=0.01)
    nav = np.r_[0.64, 0.05, 3000.0, 200.0, 30.0, -2.0, mat_to_quat(euler_to_mat(0.2, 0.1, 0.8))]
    F, G, Qc = errors.error_matrices("psi", nav, [3.0, 2.0, -15.0], [0.1, 0.2, 0.3], lay, noise)
    Q = G @ Qc @ G.T
    n, s0 = F.shape[0], lay.BG.start
    perm = np.r_[s0, np.arange(s0), np.arange(s0 + 1, n)]  # BG x first
    sens = np.arange(s0, n)
    for dt in (0.01, 0.1, 1.0):
        phi, qd = errors.discretize(F, Q, dt)
        phi_p, qd_p = errors.discretize(F[np.ix_(perm, perm)], Q[np.ix_(perm, perm)], dt)
        inv = np.argsort(perm)
        phi_f, qd_f = phi_p[np.ix_(inv, inv)], qd_p[np.ix_(inv, inv)]
        block = qd[np.ix_(sens, sens)]
        assert np.array_equal(block, np.diag(np.diag(block))), dt
        assert _qd_rel(phi, phi_f) < 1e-13 and _qd_rel(qd, qd_f) < 1e-13, dt
        for got, ref in ((phi, phi_f), (qd, qd_f)):
            nz = ref != 0
            assert np.array_equal(got != 0, nz), dt
            assert float((np.abs(got - ref)[nz] / np.abs(ref)[nz]).max()) < 1e-11, dt


def test_van_loan_double_integrator_closed_form():
    q = 0.37
    F = np.array([[0.0, 1.0], [0.0, 0.0]])
    Q = np.array([[0.0, 0.0], [0.0, q]])
    for dt in (0.1, 1.0, 7.0):
        phi, qd = errors.discretize(F, Q, dt)
        np.testing.assert_allclose(phi, [[1.0, dt], [0.0, 1.0]], rtol=1e-15, atol=1e-15)
        np.testing.assert_allclose(qd, q * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]]), rtol=1e-13)


def test_gauss_markov_and_noise_input():
    """Gauss-Markov states: Phi = exp(-dt/tau), Qd = sigma^2 (1 - exp(-2 dt/tau)); random walk
    adds rw^2 dt; G Qc G^T equals the direct fill."""
    lay = errors.make_layout(True)
    noise = errors.NoiseParams(
        gyro_arw=1e-4, accel_vrw=1e-3, gyro_bias_sigma=2e-5, gyro_bias_tau=100.0, accel_bias_rw=3e-5,
        baro_bias_sigma=4.0, baro_bias_tau=50.0, gyro_scale_sigma=1e-4,
    )
    nav = np.r_[0.6, 0.1, 500.0, 100.0, 20.0, -1.0, mat_to_quat(euler_to_mat(0.1, 0.05, 1.0))]
    F, G, Qc = errors.error_matrices("phi", nav, [0.3, -0.2, -9.7], [0.01, -0.02, 0.03], lay, noise)
    Q = G @ Qc @ G.T
    direct = np.empty_like(Q)
    errors.fill_GQGt(direct, quat_to_mat(tuple(nav[6:])), np.diag(Qc).copy(), lay.ints)
    np.testing.assert_allclose(direct, Q, rtol=1e-14, atol=1e-15 * np.abs(Q).max())
    dt = 20.0
    phi, qd = errors.discretize(F, Q, dt)
    bg, ba, baro, sg = lay.BG.start, lay.BA.start, lay.BARO.start, lay.SG.start
    assert phi[bg, bg] == pytest.approx(math.exp(-dt / 100.0), rel=1e-13)
    assert qd[bg, bg] == pytest.approx(2e-5**2 * (1 - math.exp(-2 * dt / 100.0)), rel=1e-12)
    assert qd[baro, baro] == pytest.approx(16.0 * (1 - math.exp(-2 * dt / 50.0)), rel=1e-12)
    assert qd[ba, ba] == pytest.approx(3e-5**2 * dt, rel=1e-12) and phi[ba, ba] == 1.0
    assert qd[sg, sg] == 0.0 and phi[sg, sg] == 1.0  # random constant: sigma is only its P0
    small = errors.discretize(F, Q, 1e-3)[1]
    assert small[lay.ATT, lay.ATT].trace() == pytest.approx(3 * 1e-4**2 * 1e-3, rel=1e-4)  # ARW^2 dt


# ---- analytic checks ------------------------------------------------------------------------------


def _stationary_F(model, lat=math.radians(36.7), h=0.0, yaw=0.5):
    lay = errors.make_layout(False)
    c = euler_to_mat(0.0, 0.0, yaw)
    g = earth.gravity(lat, h)
    F = np.zeros((lay.n, lay.n))
    errors.fill_F(F, errors.model_code(model), lat, h, 0.0, 0.0, 0.0, np.array([0.0, 0.0, -g]), c, np.zeros(3), lay.ints, NOISE.taus)
    return F, lay, c, lat, h, g


@pytest.mark.parametrize("model", ["psi", "phi"])
def test_schuler_response_to_north_accel_bias(model):
    """Stationary, accelerometer bias b along north: dv_N(t) = b sin(w_s t) / w_s over 30 min,
    w_s = sqrt(g / (M + h)) (Titterton & Weston Sec. 12.2; Schuler period 84.4 min)."""
    F, lay, c, lat, h, g = _stationary_F(model)
    b = 1e-3
    x = np.zeros(lay.n)
    x[lay.BA] = c.T @ np.array([b, 0.0, 0.0])  # body-axis bias that points north
    m, _ = earth.radii(lat)
    ws = math.sqrt(g / (m + h))
    step = 10.0
    phi = expm(F * step)
    err = 0.0
    for k in range(1, 181):
        x = phi @ x
        err = max(err, abs(x[lay.VEL.start] - b * math.sin(ws * k * step) / ws))
    assert err < 1e-2 * b / ws, err / (b / ws)
    assert 2 * math.pi / ws / 60 == pytest.approx(84.4, abs=0.3)


@pytest.mark.parametrize("model", ["psi", "phi"])
def test_vertical_channel_eigenvalues(model):
    F, lay, *_ , g = _stationary_F(model)
    i = [lay.POS.start + 2, lay.VEL.start + 2]
    ev = np.sort(np.linalg.eigvals(F[np.ix_(i, i)]).real)
    expected = math.sqrt(2 * g / earth.A)
    np.testing.assert_allclose(ev, [-expected, expected], rtol=1e-2)


def test_error_matrices_and_model_names(window):
    _, dth, dv, nom = window
    lay = errors.make_layout(False)
    F, G, Qc = errors.error_matrices("psi", nom[10], dv[10] / DT, dth[10] / DT, lay, NOISE)
    assert F.shape == (16, 16) and G.shape == (16, 13) and Qc.shape == (13, 13)
    assert not F[lay.ATT, lay.POS].any() and not F[lay.ATT, lay.VEL].any()  # psi: no position coupling
    Fphi = errors.error_matrices(errors.PHI, nom[10], dv[10] / DT, dth[10] / DT, lay, NOISE)[0]
    assert Fphi[lay.ATT, lay.VEL].any()
    np.testing.assert_array_equal(F[lay.ATT, lay.BG], -quat_to_mat(tuple(nom[10, 6:])))
    with pytest.raises(ValueError, match="psi"):
        errors.model_code("theta")
    with pytest.raises(ValueError, match="gyro_bias_tau"):
        errors.NoiseParams(1e-4, 1e-3, gyro_bias_tau=0.0)
