"""A 24-satellite GPS-like sky for the integrity tests and benchmarks/raim_check.py: six orbital
planes 60 deg apart in right ascension, inclination 55 deg, semi-major axis 26 559.7 km, four
satellites a plane with uneven in-plane spacing: the slots of the GPS SPS Performance
Standard (irsfusion.gnss.constellation.SLOT_TABLE, the 2020 edition's Table 3.1-1), the RAAN taken as
the node's longitude at t = 0 (a 24-slot geometry, not the sky of the table's epoch).
Circular Keplerian orbits, the Earth turning at 7.292115e-5 rad/s; the user on the WGS-84
ellipsoid. Only az / el come out: what the snapshot integrity functions take."""

import numpy as np

from irsfusion.gnss.constellation import GPS_A_M as A_GPS
from irsfusion.gnss.constellation import GPS_INC_RAD as INC
from irsfusion.gnss.constellation import MU_GPS as MU
from irsfusion.gnss.constellation import OMEGA_IE as OMEGA_E
from irsfusion.gnss.constellation import SLOT_TABLE

# the package's slot table (gnss/constellation.py: GPS SPS PS 2020 Table 3.1-1), as arrays
RAAN_DEG = np.array([raan for _, raan, _ in SLOT_TABLE])
ARGLAT_DEG = np.array([slots for _, _, slots in SLOT_TABLE])


def sat_ecef(t_s, shift_deg=0.0):
    """(24, 3) ECEF positions at time t_s from the reference epoch (ECI = ECEF at t = 0).
    ``shift_deg``: a copy of the constellation turned by that angle in right ascension and
    1.5 times it in argument of latitude (a stand-in second constellation for the
    multi-constellation cases)."""
    n = np.sqrt(MU / A_GPS**3)
    raan = np.radians(np.repeat(RAAN_DEG, 4) + shift_deg)
    u = np.radians(ARGLAT_DEG.reshape(-1) + 1.5 * shift_deg) + n * t_s
    x = A_GPS * (np.cos(u) * np.cos(raan) - np.sin(u) * np.cos(INC) * np.sin(raan))
    y = A_GPS * (np.cos(u) * np.sin(raan) + np.sin(u) * np.cos(INC) * np.cos(raan))
    z = A_GPS * np.sin(u) * np.sin(INC)
    th = OMEGA_E * t_s
    return np.column_stack([np.cos(th) * x + np.sin(th) * y, -np.sin(th) * x + np.cos(th) * y, z])


def user_ecef(lat_rad, lon_rad, h_m=0.0):
    a, e2 = 6378137.0, 6.69437999014e-3
    N = a / np.sqrt(1 - e2 * np.sin(lat_rad) ** 2)
    return np.array([(N + h_m) * np.cos(lat_rad) * np.cos(lon_rad), (N + h_m) * np.cos(lat_rad) * np.sin(lon_rad),
                     (N * (1 - e2) + h_m) * np.sin(lat_rad)])


def sky(t_s, lat_deg=36.7, lon_deg=3.1, h_m=3000.0, mask_deg=5.0, shift_deg=0.0):
    """(az_rad, el_rad, prn_index) of the satellites above the mask at t_s (default: Algiers)."""
    lat, lon = np.radians(lat_deg), np.radians(lon_deg)
    d = sat_ecef(t_s, shift_deg) - user_ecef(lat, lon, h_m)
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    e = -so * d[:, 0] + co * d[:, 1]
    n = -sl * co * d[:, 0] - sl * so * d[:, 1] + cl * d[:, 2]
    u = cl * co * d[:, 0] + cl * so * d[:, 1] + sl * d[:, 2]
    el = np.arctan2(u, np.hypot(e, n))
    az = np.mod(np.arctan2(e, n), 2 * np.pi)
    keep = el > np.radians(mask_deg)
    return az[keep], el[keep], np.flatnonzero(keep)
