"""GNSS geometry: the Sagnac-corrected range against its defining equation and RTKLIB's first-order
form, range rate against finite differences of the range, Jacobians against finite differences,
azimuth/elevation of constructed satellites."""

import numpy as np
import pytest

from irsfusion import earth
from irsfusion.gnss import geometry as geo

R_GPS = 26_560e3  # GPS orbit radius, m (IS-GPS-200 nominal semi-major axis)


def _scene(seed=0, n=12):
    """A receiver and n satellites on a GPS-radius sphere above its horizon, with orbital-speed
    ECEF velocities (~3.9 km/s) and a moving receiver (~250 m/s, an aircraft)."""
    rng = np.random.default_rng(seed)
    lat, lon, h = np.radians(48.1), np.radians(11.6), 520.0
    rx = np.array(earth.lla_to_ecef(lat, lon, h))
    sats = []
    while len(sats) < n:
        d = rng.normal(size=3)
        s = R_GPS * d / np.linalg.norm(d)
        if (s - rx) @ rx > 0.1 * np.linalg.norm(s - rx) * np.linalg.norm(rx):  # above ~6 deg
            sats.append(s)
    sats = np.array(sats)
    vs = np.cross(rng.normal(size=(n, 3)), sats)
    vs *= 3.9e3 / np.linalg.norm(vs, axis=1)[:, None]
    vr = np.array([150.0, -200.0, 10.0])
    return sats, vs, rx, vr, (lat, lon, h)


def test_sagnac_range_solves_its_equation_and_matches_rtklib_first_order():
    sats, _, rx, _, _ = _scene()
    rho, los = geo.sagnac_range(sats, rx)
    # defining equation rho = |R3(omega rho / c) r_s - r_r| (Groves Eq. 8.34-8.36) to 1 um
    th = geo.OMEGA_E_GPS * rho / geo.C_LIGHT
    rot_s = np.stack([np.cos(th) * sats[:, 0] + np.sin(th) * sats[:, 1],
                      -np.sin(th) * sats[:, 0] + np.cos(th) * sats[:, 1], sats[:, 2]], 1)
    assert np.abs(np.linalg.norm(rot_s - rx, axis=1) - rho).max() < 1e-6
    assert np.allclose(np.linalg.norm(los, axis=1), 1.0, atol=1e-15)
    # RTKLIB geodist(): |r_s - r_r| + omega (x_s y_r - y_s x_r) / c; the second-order terms are
    # (omega tau |r_s|)^2 / (2 rho) ~ 0.5 mm, so the two agree to 2 mm
    rtk = np.linalg.norm(sats - rx, axis=1) + geo.OMEGA_E_GPS * (sats[:, 0] * rx[1] - sats[:, 1] * rx[0]) / geo.C_LIGHT
    assert np.abs(rho - rtk).max() < 2e-3
    # and the correction itself is the tens of metres it should be (not accidentally zero)
    assert np.abs(rho - np.linalg.norm(sats - rx, axis=1)).max() > 1.0


def test_sagnac_correction_vanishes_on_the_rotation_axis():
    rx = np.array(earth.lla_to_ecef(np.radians(70.0), 0.3, 0.0))
    sat = np.array([[0.0, 0.0, R_GPS]])
    rho, _ = geo.sagnac_range(sat, rx)
    assert abs(rho[0] - np.linalg.norm(sat[0] - rx)) < 1e-9


def test_range_rate_is_the_time_derivative_of_the_sagnac_range():
    sats, vs, rx, vr, _ = _scene(1)
    dt = 1e-2  # central difference: rounding 4e-9 m / 0.02 s = 2e-7 m/s; truncation ~ dt^2 |rho'''| << 1e-7
    fd = (geo.sagnac_range(sats + vs * dt, rx + vr * dt)[0] - geo.sagnac_range(sats - vs * dt, rx - vr * dt)[0]) / (2 * dt)
    assert np.abs(geo.range_rate(sats, vs, rx, vr) - fd).max() < 1e-5
    # RTKLIB resdop(): u.(v_s - v_r) + omega/c (vy_s x_r + y_s vx_r - vx_s y_r - x_s vy_r); the
    # difference is the transit-time derivative omega rho_dot/c |r_s| ~ 5 mm/s at most
    d = sats - rx
    u = d / np.linalg.norm(d, axis=1)[:, None]
    w = geo.OMEGA_E_GPS / geo.C_LIGHT
    rtk = np.einsum("ni,ni->n", u, vs - vr) + w * (vs[:, 1] * rx[0] + sats[:, 1] * vr[0] - vs[:, 0] * rx[1] - sats[:, 0] * vr[1])
    assert np.abs(geo.range_rate(sats, vs, rx, vr) - rtk).max() < 1e-2


def test_range_and_range_rate_jacobians_against_finite_differences():
    sats, vs, rx, vr, _ = _scene(2)
    h = 1.0  # m or m/s: rho is linear in r_r to |d|^2/rho ~ 5e-8 m over 1 m
    j_r = geo.range_jacobian(sats, rx)
    j_rr_r, j_rr_v = geo.range_rate_jacobians(sats, vs, rx, vr)
    for i in range(3):
        e = np.zeros(3)
        e[i] = h
        fd = (geo.sagnac_range(sats, rx + e)[0] - geo.sagnac_range(sats, rx - e)[0]) / (2 * h)
        assert np.abs(j_r[:, i] - fd).max() < 1e-8  # rounding 4e-9 m / 2 m
        fd_v = (geo.range_rate(sats, vs, rx, vr + e) - geo.range_rate(sats, vs, rx, vr - e)) / (2 * h)
        assert np.abs(j_rr_v[:, i] - fd_v).max() < 1e-10
        hp = 100.0  # position step for the rate: d rho_dot / d r_r ~ 2e-4 (m/s)/m, so 2e-2 m/s
        ep = e * hp / h
        fd_p = (geo.range_rate(sats, vs, rx + ep, vr) - geo.range_rate(sats, vs, rx - ep, vr)) / (2 * hp)
        # neglected transit-time terms are < 1e-5 of the entry; FD truncation (hp/rho)^2 ~ 2e-11
        assert np.abs(j_rr_r[:, i] - fd_p).max() < 1e-5 * np.abs(j_rr_r).max() + 1e-11
    assert np.abs(j_rr_r).max() > 1e-5  # the line-of-sight turning term is there
    rho, los, j = geo.range_and_jacobian(sats, rx)  # one Sagnac solution for both: the same bits
    rho0, los0 = geo.sagnac_range(sats, rx)
    assert rho.tobytes() == rho0.tobytes() and los.tobytes() == los0.tobytes() and j.tobytes() == j_r.tobytes()


@pytest.mark.parametrize("az_deg, el_deg", [(0.0, 90.0), (0.0, 0.0), (90.0, 30.0), (225.0, 5.0), (359.0, 60.0)])
def test_az_el_of_constructed_satellites(az_deg, el_deg):
    lat, lon, h = np.radians(-33.9), np.radians(151.2), 40.0
    rx = np.array(earth.lla_to_ecef(lat, lon, h))
    az, el = np.radians(az_deg), np.radians(el_deg)
    u_n = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), -np.sin(el)])
    sat = rx + 2.2e7 * (earth.mat_ne(lat, lon).T @ u_n)  # NED -> ECEF: C_n^e = (C_e^n)^T
    got_az, got_el = geo.az_el((lat, lon, h), sat[None, :])
    assert abs(got_el[0] - el) < 1e-12
    if el_deg < 90.0:
        assert abs(np.angle(np.exp(1j * (got_az[0] - az)))) < 1e-12
        assert 0.0 <= got_az[0] < 2 * np.pi


def test_bad_shapes_are_named():
    with pytest.raises(ValueError, match="rx_ecef"):
        geo.sagnac_range(np.zeros((2, 3)), np.zeros(2))
    with pytest.raises(ValueError, match="sat_ecef"):
        geo.sagnac_range(np.zeros((2, 4)), np.zeros(3))
