"""IMU-to-vehicle mounting (boresight) states for the NHC and the odometer (``[filter.mounting]``,
state block MOUNT; measurements/mounting.py; Groves 2013 Sec. 16.3): the DCM partials and the NHC
and odometer rows against finite differences of the nonlinear measurements (psi and phi error
models), the simulated mounting (trajectory.mount_imu), and a simulated car whose IMU is yawed
2 deg and pitched 1 deg against the vehicle, run as recorded logs.
GIVEN a navigation state and a boresight, or the simulated car, WHEN the NHC / odometer rows are
formed with the estimated boresight, THEN the figures below hold."""

import dataclasses
import math

import numpy as np
import pytest

from irsfusion import errors, state
from irsfusion.attitude import euler_to_mat, euler_to_quat, quat_mult, quat_to_mat
from irsfusion.measurements import mounting
from irsfusion.measurements.base import Epoch
from irsfusion.measurements.nhc import NhcConfig, NonHolonomic
from irsfusion.measurements.odometer import odometer_row
from irsfusion.scenario import FilterConfig
from irsfusion.state import ALT, LAT, VD, VE, VN

DEG = math.pi / 180.0
A_TRUE = np.array([0.8, 1.0, 2.0]) * DEG  # roll, pitch, yaw of the IMU against the vehicle


def test_partials_match_finite_differences():
    """dC_b^v/da_i against central differences (step 1e-6 rad: truncation ~1e-12, round-off
    ~1e-10)."""
    a = np.array([0.3, -0.2, 0.7])
    for i, dc in enumerate(mounting.c_bv_partials(a)):
        e = np.zeros(3)
        e[i] = 1e-6
        fd = (mounting.c_bv(a + e) - mounting.c_bv(a - e)) / 2e-6
        np.testing.assert_allclose(dc, fd, atol=1e-9)


def _nav_true(v_fwd=15.0, v_side=0.0, v_down=0.0):
    """A true state whose vehicle-frame velocity is (v_fwd, v_side, v_down): the vehicle banked
    3 deg, pitched 2 deg, heading 40 deg; the IMU at the boresight A_TRUE (C_b^n = C_v^n C_b^v)."""
    q_nv = euler_to_quat(-3.0 * DEG, 2.0 * DEG, 40.0 * DEG)
    q_nb = quat_mult(q_nv, euler_to_quat(*A_TRUE))
    v_n = quat_to_mat(q_nv) @ np.array([v_fwd, v_side, v_down])
    return np.array([36.7 * DEG, 3.2 * DEG, 30.0, *v_n, *q_nb])


def _perturb(lay, model, nav_t, f, rng_seed):
    """(computed state, dx) for an error dx of scale f: 0.2 m/s, 3 mrad attitude (psi or phi as
    ``model``), 0.5 deg of boresight error (true - estimate)."""
    rng = np.random.default_rng(rng_seed)
    dx = np.zeros(lay.n)
    dx[lay.POS] = rng.uniform(-3.0, 3.0, 3)
    dx[lay.VEL] = rng.uniform(-0.2, 0.2, 3)
    dx[lay.ATT] = rng.uniform(-3e-3, 3e-3, 3)
    dx[lay.MOUNT] = np.array([0.5, -0.4, 0.5]) * DEG
    dx *= f
    return errors.inject_error(nav_t, dx, model, lay.ints), dx


def _to_model(H, nav, lay, model):
    """H for the filter's error model (phi rows mapped by T for psi: measurements docstring)."""
    if model == errors.PHI:
        return H
    T = np.empty((lay.n, lay.n))
    errors.fill_T(T, nav[LAT], nav[ALT], nav[VN], nav[VE], nav[VD], lay.ints, 1.0)
    return H @ T


@pytest.mark.parametrize("model", ["phi", "psi"])
def test_nhc_rows_match_finite_differences(model):
    """The NHC innovation of the computed state with the estimated boresight a^ = a - da equals
    H dx to second order: the residual below the second-order bound and falling about 4-fold when
    dx is halved; the boresight columns carry the 15 m/s x 0.5 deg = 0.13 m/s of the error."""
    code = errors.PHI if model == "phi" else errors.PSI
    lay = state.layout_from_blocks(state.NAV_ERROR + state.IMU_BIAS + (state.MOUNT,))
    cfg = FilterConfig(mounting=mounting.MountingConfig(enabled=True, angles_deg=(0.5, 0.0, 1.0), estimate_roll=True))
    nav_t = _nav_true()
    m = NonHolonomic(lay, NhcConfig(enabled=True), rows=np.array([1]), rate=np.zeros(1), filter_cfg=cfg)
    res = []
    for f in (1.0, 0.5):
        nav_c, dx = _perturb(lay, code, nav_t, f, 11)
        est = np.zeros(lay.n)
        est[lay.MOUNT] = A_TRUE - dx[lay.MOUNT] - cfg.mounting.angles  # a^ = prior + est = a - da
        z, H, _ = m.measure(0, Epoch(0.0, nav_c, est, np.zeros(6), 0.01))
        H = _to_model(H, nav_c, lay, code)
        assert np.abs(H[:, lay.MOUNT] @ dx[lay.MOUNT]).max() > 0.08 * f
        res.append(np.abs(z - H @ dx).max())
        e = np.linalg.norm(dx[lay.ATT]) + np.linalg.norm(dx[lay.MOUNT])
        # second order: angle x velocity error, |angle|^2 |v| / 2, and the psi map's position terms
        bound = e * np.linalg.norm(dx[lay.VEL]) + e * e * 15.0 + 1e-5
        assert res[-1] < bound, (res[-1], bound)
    assert res[1] < res[0] / 3.0, res


@pytest.mark.parametrize("model", ["phi", "psi"])
def test_odometer_row_matches_finite_differences(model):
    """The odometer row with the boresight (the reading (1 + k) (C_b^v v_o^b)_x of the true state,
    a 9-deg/s turn and a lever arm 1.5 m behind the IMU) equals H dx to second order."""
    code = errors.PHI if model == "phi" else errors.PSI
    lay = state.layout_from_blocks(state.NAV_ERROR + state.IMU_BIAS + (state.ODO, state.MOUNT))
    nav_t = _nav_true(v_fwd=8.0)
    w_eb = np.array([0.01, -0.02, 0.15])
    lever = np.array([-1.5, 0.1, 0.4])
    k = 0.01
    c_bn_t = quat_to_mat(tuple(nav_t[6:10])).T
    s = (1.0 + k) * (euler_to_mat(*A_TRUE) @ (c_bn_t @ nav_t[3:6] + np.cross(w_eb, lever)))[0]
    res = []
    for f in (1.0, 0.5):
        nav_c, dx = _perturb(lay, code, nav_t, f, 12)
        dx[lay.ODO] = 3e-3 * f
        a_hat = A_TRUE - dx[lay.MOUNT]
        z, H = odometer_row(nav_c, w_eb, lever, s, k - dx[lay.ODO][0], lay, a_hat, estimate_roll=True)
        H = _to_model(H, nav_c, lay, code)
        assert abs(float(H[0] @ dx)) > 0.02 * f
        res.append(abs(float(z[0] - H[0] @ dx)))
        e = np.linalg.norm(dx[lay.ATT]) + np.linalg.norm(dx[lay.MOUNT])
        bound = e * np.linalg.norm(dx[lay.VEL]) + e * e * 8.0 + 3e-3 * f * 0.5 + 1e-5
        assert res[-1] < bound, (res[-1], bound)
    assert res[1] < res[0] / 3.0, res


def test_roll_held_at_its_prior_by_default():
    """Without ``estimate_roll`` the roll's column is zero (the roll held at its prior), the pitch
    and yaw columns are those of the full Jacobian."""
    lay = state.layout_from_blocks(state.NAV_ERROR + state.IMU_BIAS + (state.MOUNT,))
    nav = _nav_true()
    est = np.zeros(lay.n)
    est[lay.MOUNT] = A_TRUE
    rows = {}
    for roll in (False, True):
        cfg = FilterConfig(mounting=mounting.MountingConfig(enabled=True, estimate_roll=roll))
        m = NonHolonomic(lay, NhcConfig(enabled=True), rows=np.array([1]), rate=np.zeros(1), filter_cfg=cfg)
        rows[roll] = m.measure(0, Epoch(0.0, nav, est, np.zeros(6), 0.01))[1]
    r0 = lay.MOUNT.start
    assert np.all(rows[False][:, r0] == 0.0) and np.abs(rows[True][:, r0]).max() > 0.1  # 15 m/s x 2 deg coupling
    np.testing.assert_array_equal(rows[False][:, r0 + 1:r0 + 3], rows[True][:, r0 + 1:r0 + 3])


def test_rows_without_mounting_are_unchanged():
    """Without the MOUNT block the NHC row is the body-axes one (no boresight applied)."""
    lay = state.layout_from_blocks(state.NAV_ERROR + state.IMU_BIAS)
    nav = _nav_true(v_side=0.3)
    m = NonHolonomic(lay, NhcConfig(enabled=True), rows=np.array([1]), rate=np.zeros(1), filter_cfg=FilterConfig())
    z, H, _ = m.measure(0, Epoch(0.0, nav, np.zeros(lay.n), np.zeros(6), 0.01))
    c_bn = quat_to_mat(tuple(nav[6:10])).T
    np.testing.assert_array_equal(z, (c_bn @ nav[3:6])[1:3])


def test_mount_imu_rotates_the_truth():
    """trajectory.mount_imu: the mounted truth's attitude is C_v^n C_b^v, its increments are the
    vehicle's resolved in the IMU axes (norms kept), and the vehicle-frame velocity of a car
    driving straight is along x: the body-frame one shows the boresight (v_y = -V yaw, v_z = V
    pitch to first order)."""
    from irsfusion import trajectory
    from irsfusion.scenario import load_scenario

    sc = load_scenario("car")
    truth = trajectory.generate(sc.initial, sc.segments[:3], sc.dt)
    m = trajectory.mount_imu(truth, A_TRUE)
    c_bv = euler_to_mat(*A_TRUE)
    k = len(truth.t) - 1  # in the cruise at 15 m/s
    c_nb_v, c_nb_b = quat_to_mat(tuple(truth.quat_nb[k])), quat_to_mat(tuple(m.quat_nb[k]))
    np.testing.assert_allclose(c_nb_b, c_nb_v @ c_bv, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(m.dtheta, axis=1), np.linalg.norm(truth.dtheta, axis=1), rtol=1e-12)
    np.testing.assert_allclose(m.dv, truth.dv @ c_bv, atol=1e-12)  # dv^b = C_v^b dv^v (row vectors)
    v_b = c_nb_b.T @ m.vel_n[k]
    v_v = c_bv @ v_b
    assert abs(v_v[1]) < 1e-3 and abs(v_v[2]) < 1e-3  # the vehicle's NHC holds
    assert v_b[1] == pytest.approx(-15.0 * A_TRUE[2], rel=0.05)  # the IMU's does not
    assert v_b[2] == pytest.approx(15.0 * A_TRUE[1], rel=0.05)


# ---- a simulated car with the IMU at a 2-deg yaw, 1-deg pitch boresight -----------------------------

MOUNT_DEG = (0.0, 1.0, 2.0)
MOUNT_TABLE = "\n[filter.mounting]\nenabled = true\nangles_deg = [0.0, 0.0, 0.0]\nsd_deg = [2.0, 3.0, 3.0]"
T_EVAL_S = 150.0  # RMS from 150 s after the navigation start: 30 s after the car drives away


@pytest.fixture(scope="module")
def car(tmp_path_factory):
    """scenarios/car.toml (120 s parked, 15 m/s, two 90-deg turns, 180 s straight; GPS throughout)
    with the IMU mounted at MOUNT_DEG, as recorded logs plus a 10-Hz odometer log in the vehicle
    frame (examples/car_odometer.py's errors); runs: GPS only, NHC, odometer + NHC, each of the
    last two with and without the mounting states (prior 0, sd 3 deg on pitch and yaw)."""
    import sys

    from _repo import repo_root

    from irsfusion import recorded
    from irsfusion.recorded import write_sim_logs
    from irsfusion.scenario import load_scenario
    from irsfusion.sensors.odometer import simulate_odometer
    from irsfusion.simulate import simulate

    sys.path.insert(0, str(repo_root() / "examples"))
    import car_odometer as co

    folder = tmp_path_factory.mktemp("car_mounted")
    sc = load_scenario("car")
    sim = simulate(sc.replace(imu=dataclasses.replace(sc.imu, mounting_deg=MOUNT_DEG)))
    write_sim_logs(sim, folder, kfgins=False)
    rng = np.random.default_rng([sim.seed, 77])
    simulate_odometer(sim.truth, rng, 10.0, co.ODO_SD_MPS, co.ODO_SCALE, co.ODO_LEVER_M,
                      MOUNT_DEG).to_csv(folder / "odometer.csv", index=False)
    variants = {"gps": "", "nhc": co.VARIANTS["nhc"], "odo_nhc": co.VARIANTS["odometer_nhc"],
                "nhc_mount": co.VARIANTS["nhc"] + MOUNT_TABLE, "odo_nhc_mount": co.VARIANTS["odometer_nhc"] + MOUNT_TABLE}
    runs = {}
    for v, extra in variants.items():
        log = 'odometer = "odometer.csv"' if "odo" in v else ""
        (folder / f"car_{v}.toml").write_text(co.RUN.format(variant=v, odometer_log=log, filter_extra=extra))
        runs[v] = recorded.run_logs(folder / f"car_{v}.toml")
    return runs


def _rms(res):
    """(vertical m, cross-track m, heading deg) RMS of the aided solution from T_EVAL_S on; the
    cross-track axis is across the truth's horizontal velocity."""
    a, tr = res.frames["aided"], res.frames["truth"]
    t = a.t_s.to_numpy()
    sel = t > t[0] + T_EVAL_S
    vn, ve = np.interp(t, tr.t_s, tr.vn_mps), np.interp(t, tr.t_s, tr.ve_mps)
    sp = np.maximum(np.hypot(vn, ve), 1e-9)  # parked rows (sp = 0) are before T_EVAL_S
    cross = (vn * a.err_east_m.to_numpy() - ve * a.err_north_m.to_numpy()) / sp
    rms = lambda x: float(np.sqrt(np.mean(x[sel] ** 2)))  # noqa: E731
    return rms(a.err_down_m.to_numpy()), rms(cross), rms(a.err_yaw_deg.to_numpy())


def test_without_mounting_states_nhc_degrades(car):
    """Without the boresight states the NHC (and odometer + NHC) pulls the IMU's heading onto the
    vehicle's track (2 deg off) and its pitch onto the vehicle's (1 deg: the vertical velocity
    V sin(1 deg) = 0.26 m/s is forced to zero): heading RMS several times GPS-only's, vertical
    RMS beyond 5 times it (measured: 27 m and 2.0 deg against 0.84 m and 0.19 deg)."""
    v0, _, h0 = _rms(car["gps"])
    for name in ("nhc", "odo_nhc"):
        v, _, h = _rms(car[name])
        assert v > 5.0 * v0 and h > 3.0 * h0, (name, v, v0, h, h0)


@pytest.mark.parametrize("name", ["nhc_mount", "odo_nhc_mount"])
def test_with_mounting_states_no_axis_degrades(car, name):
    """With the boresight states neither NHC nor odometer + NHC degrades any axis against
    GPS-only: vertical, cross-track and heading RMS each within 10 % of it (or better)."""
    base = _rms(car["gps"])
    got = _rms(car[name])
    for label, g, b in zip(("vertical", "cross-track", "heading"), got, base):
        assert g <= 1.10 * b, (name, label, g, b)


@pytest.mark.parametrize("name", ["nhc_mount", "odo_nhc_mount"])
def test_boresight_estimated(car, name):
    """Pitch and yaw boresight within 3 sigma of the truth at the run's end, sigma below 0.2 deg
    from the end of the first turn (the run starts parked at 0 s, drives off at 120 s, turns from
    165 to 180 s, transitions included by 182 s) to the end (measured: below 0.2 deg within 10 s of
    driving off, 0.07 / 0.055 deg at the end); the roll, unobservable from NHC and odometer
    (measurements/mounting), is held at its prior (value and 2-deg sd) and reported so."""
    res = car[name]
    s = res.summary["mounting"]
    lay = res.setup.layout
    for i in (1, 2):
        err = s["estimated_deg"][i] - MOUNT_DEG[i]
        assert abs(err) < 3.0 * s["sd_deg"][i], (i, s)
    k = int(np.searchsorted(res.t, res.t[0] + 182.0))
    sd = res.aided_sd[k:, lay.MOUNT] / DEG
    assert sd[:, 1:].max() < 0.2, sd[:, 1:].max(axis=0)
    assert s["sd_deg"][0] == pytest.approx(s["prior_sd_deg"][0], rel=1e-9) and s["estimated_deg"][0] == 0.0
    assert s["roll_observable"] is False and s["roll_held_at_prior"] is True
    assert "mounting" not in car["nhc"].summary  # off by default


def test_bad_mounting_key_is_refused():
    """Bad [filter.mounting] values are refused with the key and the value."""
    from irsfusion.config import ConfigError, from_mapping

    for bad, needle in (({"sd_deg": [0.0, 1.0, 1.0]}, "sd_deg"), ({"angles_deg": [0.0, 90.0, 0.0]}, "angles_deg"),
                        ({"sd_deg": [1.0, 1.0]}, "sd_deg")):
        with pytest.raises((ConfigError, ValueError), match=needle):
            from_mapping(FilterConfig, {"mounting": {"enabled": True, **bad}}, None, "filter")


def test_scenario_keys(tmp_path):
    """A scenario carries the simulated boresight ([imu] mounting_deg) and the filter's prior
    ([filter.mounting]) in degrees; the filter composition then holds the MOUNT block with its
    prior sd (rad) in P0, and the roll held."""
    from _repo import repo_root

    from irsfusion import navigator
    from irsfusion.scenario import load_scenario
    from irsfusion.specs import Specs

    text = (repo_root() / "scenarios" / "car.toml").read_text()
    text = text.replace('rate_hz = 100.0\n', 'rate_hz = 100.0\nmounting_deg = [0.0, 1.0, 2.0]\n', 1)
    text += "\n[filter.nhc]\nenabled = true\n[filter.mounting]\nenabled = true\nangles_deg = [0.0, 0.5, 1.5]\nsd_deg = [1.0, 2.0, 2.5]\n"
    (tmp_path / "car_mounted.toml").write_text(text)
    sc = load_scenario(tmp_path / "car_mounted.toml")
    assert sc.imu.mounting_deg == (0.0, 1.0, 2.0) and sc.filter.mounting.angles_deg == (0.0, 0.5, 1.5)
    sp = Specs.from_scenario(sc)
    setup = navigator.filter_setup(sc.filter, sp.filter_imu, sp.filter_gps, sp.filter_baro)
    sd = np.sqrt(np.diag(setup.p0))[setup.layout.MOUNT] / DEG
    np.testing.assert_allclose(sd, (1.0, 2.0, 2.5))
    assert not sc.filter.mounting.estimate_roll
