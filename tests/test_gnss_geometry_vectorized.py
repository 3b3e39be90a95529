"""The vectorized tight geometry (one Sagnac light-time solution on the (K, 3) satellite array,
the rotation written out; irsfusion.gnss.geometry.tight_geometry and the per-quantity functions)
against the matrix-form implementation it replaced (kept here as the reference, verbatim in its
arithmetic: R3 as (n, 3, 3) matrices applied by einsum, one solution per function), on random
receivers and satellites down to and below the horizon. Both evaluate the same closed-form
expressions in a different operation order, so they may differ only by rounding: 1e-9 m in range
(the solution is iterated to ~1e-14 m, the rounding of a 2e7-m norm is ~4e-9 m relative 2e-16) and
1e-12 relative in every other quantity (a few ulp of the largest term of each sum)."""

import numpy as np
import pytest

from irsfusion import earth
from irsfusion.gnss import geometry as geo

R_GPS = 26_560e3  # GPS orbit radius, m (IS-GPS-200 nominal semi-major axis)


# ---- the reference: the matrix-form implementation before the vectorization (5b3c70d) ----------

def _rot_z(theta):
    c, s = np.cos(theta), np.sin(theta)
    z, o = np.zeros_like(c), np.ones_like(c)
    return np.stack([np.stack([c, s, z], -1), np.stack([-s, c, z], -1), np.stack([z, z, o], -1)], -2)


def _drot_z(theta):
    c, s = np.cos(theta), np.sin(theta)
    z = np.zeros_like(c)
    return np.stack([np.stack([-s, c, z], -1), np.stack([-c, -s, z], -1), np.stack([z, z, z], -1)], -2)


def _solution(sat, rx):
    rho = np.linalg.norm(sat - rx, axis=1)
    for _ in range(3):
        rot = _rot_z(geo.OMEGA_E_GPS * rho / geo.C_LIGHT)
        sat_rx = np.einsum("nij,nj->ni", rot, sat)
        rho = np.linalg.norm(sat_rx - rx, axis=1)
    return rho, sat_rx, rot


def _factor(sat, los, rho):
    drot = _drot_z(geo.OMEGA_E_GPS * rho / geo.C_LIGHT) * geo.OMEGA_E_GPS
    return 1.0 - np.einsum("ni,nij,nj->n", los, drot, sat) / geo.C_LIGHT


def _reference(sat, vs, rx, vr):
    rho, sat_rx, rot = _solution(sat, rx)
    los = (sat_rx - rx) / rho[:, None]
    k = _factor(sat, los, rho)
    dv = np.einsum("nij,nj->ni", rot, vs) - vr
    rate = np.einsum("ni,ni->n", los, dv) / k
    perp = dv - np.einsum("ni,ni->n", los, dv)[:, None] * los
    return rho, los, rate, -los / k[:, None], -perp / (rho * k)[:, None], -los / k[:, None]


# ---- random geometries -------------------------------------------------------------------------

def _scene(rng, n):
    """A receiver anywhere on earth from the ground to 13 km moving at up to 300 m/s, and n
    satellites on a GPS-radius sphere at elevations -5 to 90 deg, a third of them within 3 deg of
    the horizon (the longest paths, the largest Sagnac terms), with orbital-speed velocities."""
    lat, lon, h = rng.uniform(-np.pi / 2, np.pi / 2), rng.uniform(-np.pi, np.pi), rng.uniform(0.0, 13e3)
    rx = np.array(earth.lla_to_ecef(lat, lon, h))
    c_en = earth.mat_ne(lat, lon).T
    el = np.where(np.arange(n) % 3 == 0, rng.uniform(-np.radians(5), np.radians(3), n),
                  rng.uniform(0.0, np.pi / 2, n))
    az = rng.uniform(0.0, 2 * np.pi, n)
    u = (c_en @ np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), -np.sin(el)])).T
    # the distance along u to the sphere |rx + d u| = R_GPS
    b = u @ rx
    d = -b + np.sqrt(b * b - rx @ rx + R_GPS**2)
    sats = rx + d[:, None] * u
    vs = np.cross(rng.normal(size=(n, 3)), sats)
    vs *= 3.87e3 / np.linalg.norm(vs, axis=1)[:, None]
    vr = rng.uniform(-300.0, 300.0, 3)
    return sats, vs, rx, vr


@pytest.mark.parametrize("seed", range(40))
def test_tight_geometry_equals_the_matrix_form(seed):
    rng = np.random.default_rng(seed)
    sats, vs, rx, vr = _scene(rng, int(rng.integers(1, 16)))
    ref = _reference(sats, vs, rx, vr)
    g = geo.tight_geometry(sats, vs, rx, vr)
    assert np.max(np.abs(g.rho - ref[0])) <= 1e-9
    # relative to each row's scale: a vector's largest component; the range rate's, |v_s - v_r|
    # (the size of the terms of u . (R3 v_s - v_r), which cancel to ~0 for a satellite at its
    # closest approach)
    for new, old in zip((g.los, g.j_r, g.jrr_r, g.jrr_v), (ref[1],) + ref[3:]):
        assert np.max(np.abs(new - old) / np.max(np.abs(old), axis=1, keepdims=True)) <= 1e-12
    assert np.max(np.abs(g.rate - ref[2]) / np.linalg.norm(vs - vr, axis=1)) <= 1e-12


@pytest.mark.parametrize("seed", range(10))
def test_the_per_quantity_functions_equal_the_matrix_form(seed):
    rng = np.random.default_rng(100 + seed)
    sats, vs, rx, vr = _scene(rng, 12)
    rho, los, rate, j_r, jrr_r, jrr_v = _reference(sats, vs, rx, vr)
    r2, l2 = geo.sagnac_range(sats, rx)
    assert np.max(np.abs(r2 - rho)) <= 1e-9 and np.max(np.abs(l2 - los)) <= 1e-12
    assert np.max(np.abs(geo.range_rate(sats, vs, rx, vr) - rate) / np.linalg.norm(vs - vr, axis=1)) <= 1e-12
    assert np.max(np.abs(geo.range_jacobian(sats, rx) - j_r)) <= 1e-12
    a, b = geo.range_rate_jacobians(sats, vs, rx, vr)
    assert np.max(np.abs(a - jrr_r)) <= 1e-12 * np.abs(jrr_r).max() and np.max(np.abs(b - jrr_v)) <= 1e-12


def test_tight_geometry_is_the_sagnac_solution():
    """Not only equal to the old code: the range solves rho = |R3(omega_e rho / c) r_s - r_r|
    (Groves Eq. 8.34-8.36) to 1e-8 m (the rounding of the 2e7-m norm), and the range rate is the
    time derivative of the range (central difference over +-0.5 s of straight-line motion, whose
    error, the third derivative of the range times h^2 / 6, is below 1e-3 m/s)."""
    rng = np.random.default_rng(7)
    sats, vs, rx, vr = _scene(rng, 15)
    g = geo.tight_geometry(sats, vs, rx, vr)
    th = geo.OMEGA_E_GPS * g.rho / geo.C_LIGHT
    rot_s = np.stack([np.cos(th) * sats[:, 0] + np.sin(th) * sats[:, 1],
                      -np.sin(th) * sats[:, 0] + np.cos(th) * sats[:, 1], sats[:, 2]], 1)
    assert np.max(np.abs(np.linalg.norm(rot_s - rx, axis=1) - g.rho)) < 1e-8
    h = 0.5
    fd = (geo.sagnac_range(sats + h * vs, rx + h * vr)[0] - geo.sagnac_range(sats - h * vs, rx - h * vr)[0]) / (2 * h)
    assert np.max(np.abs(fd - g.rate)) < 2e-3
