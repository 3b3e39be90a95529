"""Wander-azimuth mechanization: frame geometry, equivalence with NED away from the poles,
perfect-sensor closure across the North Pole, continuous headings, and the NED refusal."""

import math

import numpy as np
import pytest

from irsfusion import attitude, earth, greatcircle, strapdown, wander
from irsfusion.columns import TRUTH_COLUMNS
from irsfusion.scenario import load_route_scenario

from conftest import nav0_of


def _c9(w):
    return tuple(float(x) for x in w[:9])


@pytest.fixture(scope="module")
def polar():
    """The short transpolar scenario (91 min, pole at t = 1809 s) and its wander run."""
    sc = load_route_scenario("transpolar_short")
    truth = greatcircle.generate_scenario(sc)
    w0 = greatcircle.wander_state0(truth, 0, alpha=0.3)
    run = wander.run_free(w0, truth.dtheta, truth.dv, np.full(len(truth.dv), truth.dt))
    return sc, truth, run


# ---- frame geometry ----------------------------------------------------------------------------


@pytest.mark.parametrize("lat_deg", [0.0, 36.7, -62.0, 88.9])
def test_rates_and_curvature_match_ned_formulas_rotated(lat_deg):
    """At any wander angle, w_ie^w, w_ew^w (horizontal) and K_w are the NED quantities (Groves
    Eq. 2.123, 5.44) rotated by Rz(alpha); the vertical transport rate is zero (thesis Eq. II.5)."""
    lat, lon, h = math.radians(lat_deg), 0.4, 9000.0
    vn, ve = 180.0, -95.0
    m, n = earth.radii(lat)
    for alpha in (0.0, 1.1, -2.5):
        w = wander.from_ned(np.r_[lat, lon, h, vn, ve, 3.0, 1.0, 0.0, 0.0, 0.0], alpha)
        c = _c9(w)
        rz = np.array([[math.cos(alpha), -math.sin(alpha), 0], [math.sin(alpha), math.cos(alpha), 0], [0, 0, 1]])
        np.testing.assert_allclose(wander.earth_rate(c), rz @ np.array(earth.omega_ie_n(lat)), rtol=0, atol=1e-19)
        wen = np.array(earth.omega_en_n(lat, h, vn, ve))
        wen[2] = 0.0
        np.testing.assert_allclose(wander.transport_rate(c, h, w[10], w[11]), rz @ wen, rtol=0, atol=1e-18)
        kxx, kxy, kyy = wander.curvature(c, h)
        k_ref = rz[:2, :2] @ np.diag([1 / (m + h), 1 / (n + h)]) @ rz[:2, :2].T
        # atol: the reference's off-diagonal is a difference of nearly equal products
        np.testing.assert_allclose([[kxx, kxy], [kxy, kyy]], k_ref, rtol=1e-12, atol=1e-12 / earth.A)
        assert wander.latitude(c) == pytest.approx(lat, abs=1e-15)


def test_curvature_is_regular_at_the_pole():
    """Over the pole M = N and K_w = I / (N + h) whatever the wander angle; C_e^w stays a rotation."""
    c = earth.mat_ne(math.pi / 2, 0.3)
    m, n = earth.radii(math.pi / 2)
    assert m == pytest.approx(n, rel=1e-15)
    for alpha in (0.0, 2.0):
        rz = np.array([[math.cos(alpha), -math.sin(alpha), 0], [math.sin(alpha), math.cos(alpha), 0], [0, 0, 1]])
        kxx, kxy, kyy = wander.curvature(tuple((rz @ c).ravel()), 1e4)
        np.testing.assert_allclose([kxx, kxy, kyy], [1 / (n + 1e4), 0.0, 1 / (n + 1e4)], rtol=1e-13, atol=1e-22)


def test_from_ned_to_ned_round_trip():
    rng = np.random.default_rng(4)
    for _ in range(20):
        lat, lon, alpha = rng.uniform(-1.5, 1.5), rng.uniform(-3, 3), rng.uniform(-3, 3)
        q = attitude.euler_to_quat(*rng.uniform(-1, 1, 3))
        nav = np.r_[lat, lon, 1234.0, rng.normal(size=3) * 100, q]
        w = wander.from_ned(nav, alpha)
        back, a, wyaw = wander.to_ned(w)
        np.testing.assert_allclose(back[0, :6], nav[:6], rtol=0, atol=1e-9)
        assert abs(abs(np.dot(back[0, 6:], nav[6:])) - 1) < 1e-15
        assert a[0] == pytest.approx(alpha, abs=1e-13)
        yaw = attitude.quat_to_euler(tuple(nav[6:]))[2]
        assert wander.wrap_deg(math.degrees(wyaw[0] - yaw - alpha)) == pytest.approx(0.0, abs=1e-9)  # psi_w = psi + alpha
        np.testing.assert_allclose(wander.ecef_position(w)[0], earth.lla_to_ecef(lat, lon, 1234.0), rtol=0, atol=1e-8)


# ---- equivalence with the NED mechanization ---------------------------------------------------


@pytest.mark.parametrize("alpha", [0.0, 0.7])
def test_same_solution_as_ned_on_default_flight(algiers_truth, alpha):
    """GIVEN the default one-hour flight (ideal increments), WHEN it is navigated in NED and in the
    wander frame from the same true state, THEN both give the same solution to round-off: position
    < 1 mm, attitude < 1e-8 rad (measured 1.2e-5 m and 8e-12 rad over the hour; the two position
    integrators differ at O(dt^3) per step)."""
    tr = algiers_truth
    dt = np.full(len(tr.dv), tr.dt)
    ned = strapdown.run_free(nav0_of(tr), tr.dtheta, tr.dv, dt)
    w = wander.run_free(wander.from_ned(nav0_of(tr), alpha), tr.dtheta, tr.dv, dt)
    nav, a, _ = wander.to_ned(w)
    x, y, z = earth.lla_to_ecef(ned[:, 0], ned[:, 1], ned[:, 2])
    dpos = np.linalg.norm(wander.ecef_position(w) - np.c_[x, y, z], axis=1)
    phi, _ = attitude.attitude_error(nav[:, 6:10], ned[:, 6:10])
    assert dpos.max() < 1e-3
    assert np.abs(phi).max() < 1e-8
    assert np.abs(nav[:, 3:6] - ned[:, 3:6]).max() < 1e-6
    # the wander angle has moved by Eq. II.5 integrated along the path: -int lon' sin(lat) dt
    lon_rate = np.diff(np.unwrap(ned[:, 1]))
    expected = alpha - np.cumsum(lon_rate * np.sin(0.5 * (ned[1:, 0] + ned[:-1, 0])))
    assert np.abs(np.unwrap(a[1:]) - expected).max() < 1e-9
    # C_e^w stays orthonormal without re-normalization
    c = w[-1, :9].reshape(3, 3)
    assert np.abs(c @ c.T - np.eye(3)).max() < 1e-13


def test_chunked_run_equals_one_call(algiers_truth):
    tr = algiers_truth
    n = 3000
    w0 = wander.from_ned(nav0_of(tr), 0.2)
    dt = np.full(n, tr.dt)
    whole = wander.run_free(w0, tr.dtheta[:n], tr.dv[:n], dt)
    prev = np.r_[tr.dtheta[0], tr.dv[0]]
    a = wander.run_free_chunk(w0, prev, np.ascontiguousarray(tr.dtheta[:1234]), np.ascontiguousarray(tr.dv[:1234]), dt[:1234])
    b = wander.run_free_chunk(a[-1].copy(), prev, np.ascontiguousarray(tr.dtheta[1234:n]),
                              np.ascontiguousarray(tr.dv[1234:n]), dt[1234:])
    np.testing.assert_array_equal(np.vstack([a, b[1:]]), whole)


# ---- across the pole --------------------------------------------------------------------------


def test_perfect_sensor_closure_across_the_pole(polar):
    """GIVEN the transpolar flight (1.9 km from the pole at FL350) with ideal increments, THEN the
    wander solution closes below 1 m horizontal up to an hour after the crossing (measured 2e-5 m:
    the truth and the mechanization share no north-referenced quantity)."""
    _, truth, run = polar
    kp = int(np.argmax(truth.lat))
    assert math.degrees(truth.lat[kp]) > 89.98  # really over the pole
    hor, up = wander.position_error_hv(run, truth.pos_e)
    k1 = kp + int(round(3600.0 / truth.dt))
    assert k1 <= len(truth.t) - 1
    assert hor[: k1 + 1].max() < 1.0
    assert np.abs(up[: k1 + 1]).max() < 1.0  # the unstable vertical channel: round-off grown e^(t/tau)
    nav, _, _ = wander.to_ned(run)
    phi, _ = attitude.attitude_error(nav[:, 6:10], truth.quat_nb)
    far = np.abs(truth.lat) < math.radians(89.9)  # the NED attitude output is defined away from the pole
    assert np.abs(phi[far]).max() < 1e-7
    v_e = np.einsum("kji,kj->ki", run[:, :9].reshape(-1, 3, 3), run[:, 10:13])  # C_w^e v^w
    assert np.abs(v_e[: k1 + 1] - truth.vel_e[: k1 + 1]).max() < 1e-3


def test_headings_through_the_crossing(polar):
    """True heading swings by 180 deg through the crossing (by definition); the wander and grid
    headings written beside it are continuous (steps of round-off size)."""
    _, truth, run = polar
    df = wander.solution_table(truth.t[::10], run[::10])
    assert tuple(df.columns[: len(TRUTH_COLUMNS)]) == TRUTH_COLUMNS
    kp = int(np.argmax(truth.lat)) // 10
    win = slice(kp - 600, kp + 600)  # +-60 s
    steps = {c: np.abs(wander.wrap_deg(np.diff(df[c].to_numpy()[win])))
             for c in ("yaw_deg", "wander_heading_deg", "grid_heading_deg")}
    yaw = np.unwrap(np.radians(df["yaw_deg"].to_numpy()[win]))
    # a straight pass at distance d from the pole turns the true heading by 2 atan(x / d) over
    # +-x of track: -> 180 deg as d -> 0
    kq = int(np.argmax(truth.lat))
    d = (math.pi / 2 - truth.lat[kq]) * earth.radii(math.pi / 2)[0]
    x = np.linalg.norm(truth.vel_e[kq]) * 60.0
    assert abs(math.degrees(yaw[-1] - yaw[0])) == pytest.approx(2 * math.degrees(math.atan(x / d)), abs=0.5)
    assert steps["yaw_deg"].max() > 0.5  # fast swing (the flight passes 1.9 km from the pole)
    assert steps["wander_heading_deg"].max() < 1e-6
    assert steps["grid_heading_deg"].max() < 1e-3
    # the solution's grid heading agrees with the truth's (northern polar grid)
    dg = wander.wrap_deg(df["grid_heading_deg"].to_numpy() - np.degrees(truth.grid_heading[::10]))
    assert np.abs(dg[np.abs(truth.lat[::10]) < math.radians(89.9)]).max() < 1e-5


def test_ned_latitude_check():
    """The NED mechanization must refuse a path beyond +-89 deg: one message naming the
    latitude, the time and the option that switches frames; paths below the limit pass."""
    lat = np.radians([80.0, 88.5, 89.2, 89.9])
    with pytest.raises(ValueError) as exc:
        wander.check_ned_latitude(lat, t_s=[0.0, 10.0, 20.0, 30.0], source="scenarios/transpolar.toml")
    msg = str(exc.value)
    assert "latitude 89.9000 deg" in msg and "sample 2 at t = 20.00 s" in msg and '[nav] frame = "wander"' in msg
    assert msg.startswith("scenarios/transpolar.toml:")
    wander.check_ned_latitude(np.radians([-89.0, 0.0, 89.0]))
    with pytest.raises(ValueError, match=r"latitude -89\.5000 deg"):
        wander.check_ned_latitude(np.radians([-89.0, -89.5, -89.1]))
    with pytest.raises(ValueError, match="latitude nan"):
        wander.check_ned_latitude([0.1, float("nan")])


def test_ned_refuses_the_transpolar_truth(polar):
    _, truth, _ = polar
    with pytest.raises(ValueError, match=r'latitude 89\.98\d\d deg, .* at t = 1345\.\d\d s .*frame = "wander"'):
        wander.check_ned_latitude(truth.lat, truth.t, source="transpolar_short")


def test_tactical_free_inertial_over_the_pole_matches_covariance(polar):
    """GIVEN the tactical IMU (16 seeded draws) navigating free from 5 min before the crossing to
    10 min after it, THEN the RMS horizontal and vertical errors match the covariance analysis of
    the wander psi model (filter layout and noise, P0 on the sensor states only). Measured with
    50 runs over -10..+30 min: ratio 0.92-1.08 (benchmarks/polar.py); here 0.85-0.88. The bounds allow the
    ~13 % sampling sd of a 16-run RMS and the unmodelled misalignment of the spec."""
    from irsfusion import wander_errors
    from irsfusion.navigator import filter_setup
    from irsfusion.scenario import FilterConfig
    from irsfusion.sensors.imu import corrupt_imu, load_imu_spec

    _, truth, _ = polar
    spec = load_imu_spec("tactical")
    setup = filter_setup(FilterConfig(scale_factor_states=True), spec)
    p0 = setup.p0.copy()
    p0[:9, :] = 0.0
    p0[:, :9] = 0.0
    kp = int(np.argmax(truth.lat))
    k0, k1 = kp - int(round(300 / truth.dt)), kp + int(round(600 / truth.dt))
    dth, dvv = np.ascontiguousarray(truth.dtheta[k0:k1]), np.ascontiguousarray(truth.dv[k0:k1])
    dt = np.full(k1 - k0, truth.dt)
    w0 = greatcircle.wander_state0(truth, k0, 0.0)
    every = int(round(10.0 / truth.dt))
    rows, P = wander_errors.free_covariance(wander.run_free(w0, dth, dvv, dt), dth, dvv, dt, p0, setup.qc,
                                            setup.layout, setup.tau, every)
    hor2, up2 = np.zeros(len(rows)), np.zeros(len(rows))
    for s in np.random.SeedSequence(1212).spawn(16):
        imu = corrupt_imu(dth, dvv, truth.dt, spec, np.random.default_rng(s))
        hor, up = wander.position_error_hv(wander.run_free(w0, imu.dtheta, imu.dv, dt)[rows], truth.pos_e[k0 + rows])
        hor2 += hor * hor
        up2 += up * up
    j_pole, j_end = (kp - k0) // every, len(rows) - 1
    for j in (j_pole, j_end):
        ratio_h = math.sqrt(hor2[j] / 16 / (P[j, 0, 0] + P[j, 1, 1]))
        ratio_v = math.sqrt(up2[j] / 16 / P[j, 2, 2])
        assert 0.7 < ratio_h < 1.4, (j, ratio_h)
        assert 0.7 < ratio_v < 1.4, (j, ratio_v)
    assert np.sqrt(P[j_end, 0, 0] + P[j_end, 1, 1]) > 1e3  # errors grown well above any floor


def test_position_error_split_is_frame_free():
    """Near the pole: a true position 4 m along x_w and 3 m above the computed one gives 4 m
    horizontal and -3 m up (computed - true), whatever the wander angle."""
    for alpha in (0.0, 2.2):
        w = wander.from_ned(np.r_[math.radians(89.9999), 1.0, 10000.0, 0, 0, 0, 1.0, 0, 0, 0], alpha)
        c = w[:9].reshape(3, 3)
        r_true = wander.ecef_position(w)[0] + 4.0 * c[0] - 3.0 * c[2]  # rows: x_w, y_w, z_w (down)
        hor, up = wander.position_error_hv(w, r_true)
        assert hor[0] == pytest.approx(4.0, abs=1e-8) and up[0] == pytest.approx(-3.0, abs=1e-8)
