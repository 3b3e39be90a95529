"""WGS-84 constants and the radii of curvature, without numba: what a report needs of the earth
model (its map page) without importing numba (about 0.3 s of a report process's start; issue 26).
irsfusion.earth takes its constants from here and registers :func:`radii` for its kernels
(``earth.radii is wgs84.radii``). Sources: NIMA TR8350.2 (3rd ed., 2000) Ch. 3-4; Groves 2013
Sec. 2.4."""

import numpy as np

A = 6378137.0  # WGS-84 semi-major axis, m (TR8350.2 Tab. 3.1)
FLAT = 1.0 / 298.257223563  # WGS-84 flattening
E2 = FLAT * (2.0 - FLAT)  # first eccentricity squared
B = A * (1.0 - FLAT)  # semi-minor axis, m
OMEGA_IE = 7.292115e-5  # earth rotation rate, rad/s (TR8350.2 Tab. 3.1)
GM = 3.986004418e14  # m^3/s^2
GAMMA_E = 9.7803253359  # normal gravity at the equator, m/s^2 (TR8350.2 Eq. 4-1)
K_SOMIGLIANA = 0.00193185265241  # Somigliana constant (TR8350.2 Tab. 3.3)
M_RATIO = OMEGA_IE**2 * A**2 * B / GM  # m = w^2 a^2 b / GM (TR8350.2 Eq. 4-3)


def radii(lat):
    """Meridian (M) and transverse/normal (N) radii of curvature, m (Groves Eq. 2.105-2.106).

    The thesis's expression for N under Eq. II.2 is misprinted; this is the standard form
    N = a / sqrt(1 - e^2 sin^2 lat).
    """
    s2 = np.sin(lat) ** 2
    w = 1.0 - E2 * s2
    n = A / np.sqrt(w)
    m = A * (1.0 - E2) / (w * np.sqrt(w))
    return m, n
