"""WGS-84 earth model: radii, earth and transport rates, normal gravity, LLA <-> ECEF.

Scalar functions are numba-compiled and are the single definition used both by the compiled
kernels and by Python code (numba functions accept NumPy arrays as well as floats). The three
that Python code also calls with arrays (radii, omega_en_n, lla_to_ecef) are registered with
numba.extending.register_jitable instead: compiled (for scalars) where a kernel calls them, plain
NumPy when Python calls them, so that no array specialization is compiled (about 1 s of first
compile; the array results agree with the compiled ones to the last bit or two).
Sources: NIMA TR8350.2 (3rd ed., 2000) Ch. 3-4; Groves, *Principles of GNSS, Inertial and
Multisensor Integrated Navigation Systems*, 2nd ed. (2013), Sec. 2.4 and 2.4.7; thesis Eq. II.2-II.3.
"""


import numpy as np
from numba import njit
from numba.extending import register_jitable

from .wgs84 import A, B, E2, FLAT, GAMMA_E, GM, K_SOMIGLIANA, M_RATIO, OMEGA_IE  # noqa: F401  (TR8350.2 Tab. 3.1, 3.3)
from . import wgs84

# Meridian (M) and transverse (N) radii of curvature (Groves Eq. 2.105-2.106; wgs84.radii):
# compiled where a kernel calls it, plain NumPy from Python
radii = register_jitable(wgs84.radii)


@njit(cache=True)
def gravity(lat, h):
    """Normal gravity magnitude (down component of g^n), m/s^2, at latitude lat and height h.

    Somigliana closed form (TR8350.2 Eq. 4-1) with the second-order height series
    (TR8350.2 Eq. 4-3); this is the normal-gravity model of thesis Sec. III.1.5 / Tab. III.1.
    The ~1e-8 g north component of normal gravity off the ellipsoid is neglected.
    """
    s2 = np.sin(lat) ** 2
    g0 = GAMMA_E * (1.0 + K_SOMIGLIANA * s2) / np.sqrt(1.0 - E2 * s2)
    return g0 * (1.0 - 2.0 / A * (1.0 + FLAT + M_RATIO - 2.0 * FLAT * s2) * h + 3.0 * h * h / (A * A))


@njit(cache=True)
def dgravity_dh(lat, h):
    """d(gravity)/dh, 1/s^2 (derivative of TR8350.2 Eq. 4-3): about -2 g / R, the term that
    makes the free-inertial vertical channel unstable."""
    s2 = np.sin(lat) ** 2
    g0 = GAMMA_E * (1.0 + K_SOMIGLIANA * s2) / np.sqrt(1.0 - E2 * s2)
    return g0 * (-2.0 / A * (1.0 + FLAT + M_RATIO - 2.0 * FLAT * s2) + 6.0 * h / (A * A))


@njit(cache=True)
def omega_ie_n(lat):
    """Earth rate resolved in NED, rad/s (Groves Eq. 2.123)."""
    return OMEGA_IE * np.cos(lat), 0.0 * lat, -OMEGA_IE * np.sin(lat)


@register_jitable
def omega_en_n(lat, h, vn, ve):
    """Transport rate of the NED frame over the earth, rad/s (Groves Eq. 5.44)."""
    m, n = radii(lat)
    return ve / (n + h), -vn / (m + h), -ve * np.tan(lat) / (n + h)


@register_jitable
def lla_to_ecef(lat, lon, h):
    """Geodetic latitude, longitude (rad), height (m) to ECEF (m): thesis Eq. II.2 with the
    ellipsoidal radii (Groves Eq. 2.112). The thesis writes lambda for latitude and phi for
    longitude and uses N for both the radius and the north axis."""
    _, n = radii(lat)
    cl = np.cos(lat)
    return (n + h) * cl * np.cos(lon), (n + h) * cl * np.sin(lon), (n * (1.0 - E2) + h) * np.sin(lat)


def ecef_to_lla(x, y, z):
    """ECEF (m) to geodetic latitude, longitude (rad) and height (m); Bowring's method with
    Newton refinement (Groves Sec. 2.4.2, Eq. 2.113 and C.29); exact to < 1e-9 m on earth."""
    x, y, z = np.asarray(x, float), np.asarray(y, float), np.asarray(z, float)
    lon = np.arctan2(y, x)
    p = np.hypot(x, y)
    lat = np.arctan2(z, p * (1.0 - E2))
    for _ in range(6):
        _, n = radii(lat)
        h = p * np.cos(lat) + z * np.sin(lat) - A * A / n  # Groves C.29 (robust at any latitude)
        lat = np.arctan2(z, p * (1.0 - E2 * n / (n + h)))
    _, n = radii(lat)
    h = p * np.cos(lat) + z * np.sin(lat) - A * A / n
    return lat, lon, h


def mat_ne(lat, lon):
    """C_e^n, projection from ECEF to NED (thesis Eq. II.3, Groves Eq. 2.150); shape (..., 3, 3)."""
    lat, lon = np.asarray(lat, float), np.asarray(lon, float)
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    if sl.ndim == 0 and co.ndim == 0:  # one position: the same products as below, one array built
        return np.array([[-sl * co, -sl * so, cl], [-so, co, 0.0], [-cl * co, -cl * so, -sl]])
    z = np.zeros_like(sl)
    return np.stack(
        [
            np.stack([-sl * co, -sl * so, cl], -1),
            np.stack([-so, co, z], -1),
            np.stack([-cl * co, -cl * so, -sl], -1),
        ],
        -2,
    )


def local_ned_offset(lat, lon, h, lat_ref, lon_ref, h_ref):
    """North, east, down differences (m) of (lat, lon, h) from the reference, using the radii at
    the reference (Groves Eq. 2.119 linearised); adequate for navigation errors below ~10 km."""
    m, n = radii(np.require(lat_ref, float, "C"))  # NumPy for arrays (earth: register_jitable)
    dn = (np.asarray(lat) - lat_ref) * (m + h_ref)
    de = (np.asarray(lon) - lon_ref) * (n + h_ref) * np.cos(lat_ref)
    dd = -(np.asarray(h) - h_ref)
    return dn, de, dd
