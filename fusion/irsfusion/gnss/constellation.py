"""The nominal 24-slot GPS constellation and its Keplerian propagation (circular orbits), the
simulated satellite source of the tightly coupled filter.

Slot table: GPS Standard Positioning Service Performance Standard, 5th ed. (2020), Table 3.1-1
"Baseline 24-Slot Constellation Slot Assignments" (the same values as the 4th ed., 2008,
Table 3.2-1): six planes A..F, right ascension of the ascending node (RAAN) 272.847 deg + 60 deg
per plane, four slots per plane with their argument of latitude, circular orbits of semi-major
axis 26,559.7 km and inclination 55 deg at the reference epoch. Here the RAAN of the table is
taken as the longitude of the ascending node in ECEF at the simulation's GNSS time t = 0 (the
sky of the table's epoch is not reproduced; the geometry, 24 satellites in six 55-deg planes, is).

Propagation (Groves 2013 Sec. 8.5.2 with e = 0): argument of latitude
u(t) = u0 + n t, n = sqrt(mu / a^3), longitude of the node Omega(t) = Omega0 - omega_ie t (the
J2 nodal regression, -0.04 deg/day, neglected), position in ECEF
    r = a [cos u cos O - sin u cos i sin O,  cos u sin O + sin u cos i cos O,  sin u sin i],
and the velocity its analytic time derivative (earth-fixed).

Satellite-source interface (shared with the broadcast-ephemeris source of ``gnss.ephemeris``):
``states(sats, t_tx_gps) -> (pos (n, 3) m ECEF, vel (n, 3) m/s, clk_bias_s (n,), clk_drift (n,))``.
For a simulated satellite the clock bias and drift are its signal-in-space range error (SISRE,
satellite clock and ephemeris error projected on the line of sight) as a time (s) and a rate
(s/s): what the broadcast corrections leave; the filter's source of the same constellation has
none (the broadcast model is all a receiver knows).

Galileo (:func:`nominal_galileo`): the nominal 24-satellite reference constellation of the
Galileo Open Service Service Definition Document (OS SDD, Issue 1.1, 2019, Sec. 2.1 "Galileo
space segment": a Walker 24/3/1 constellation, three planes of 8 slots, inclination 56 deg,
circular orbits of semi-major axis 29,600.318 km, orbital period 14 h 04 min 45 s). Walker
i:T/P/F = 56:24/3/1 (Walker 1984): plane p has RAAN 120 p deg, slot k its argument of latitude
45 k + 15 p deg (the phase offset F 360 / T between adjacent planes). The planes are placed at
RAAN 0, 120, 240 deg at t = 0 (as the GPS table, only the geometry is reproduced). Satellites
E01 (plane A slot 1) .. E24 (plane C slot 8). Both systems propagate with the WGS 84 mu of
IS-GPS-200 (Galileo's OS SIS ICD value, 3.986004418e14, differs by 1.3e-7 relative: 1.3 m on
the radius of a circular orbit of the same period; the nominal geometry is not that precise).
:class:`MultiSource` joins the sources of two systems into one.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

__all__ = ["GAL_A_M", "GAL_INC_RAD", "GAL_PLANES", "GAL_SLOTS", "MultiSource", "nominal_galileo", "MU_GPS", "OMEGA_IE", "C_LIGHT", "GPS_A_M", "GPS_INC_RAD", "SLOT_TABLE", "Constellation",
           "SisreSource", "nominal_gps", "kepler_circular", "satellite_names", "with_sisre"]

MU_GPS = 3.986005e14  # m^3/s^2, WGS 84 value of IS-GPS-200 Table 20-IV
OMEGA_IE = 7.2921151467e-5  # rad/s, WGS 84 earth rotation rate (IS-GPS-200 Table 20-IV)
C_LIGHT = 299792458.0  # m/s (IS-GPS-200 Sec. 20.3.4.3)
GPS_A_M = 26559.7e3  # semi-major axis of the nominal orbit (GPS SPS PS 2020 Sec. 3.1)
GPS_INC_RAD = math.radians(55.0)  # nominal inclination (GPS SPS PS 2020 Sec. 3.1)

GAL_A_M = 29600.318e3  # Galileo nominal semi-major axis (Galileo OS SDD Issue 1.1, Sec. 2.1)
GAL_INC_RAD = math.radians(56.0)  # Galileo nominal inclination (Galileo OS SDD Issue 1.1, Sec. 2.1)
GAL_PLANES, GAL_SLOTS = 3, 8  # Walker 24/3/1: 3 planes of 8 slots (Galileo OS SDD Issue 1.1, Sec. 2.1)

# GPS SPS PS 2020 Table 3.1-1: plane -> (RAAN deg, argument of latitude deg of slots 1..4)
SLOT_TABLE = (
    ("A", 272.847, (268.126, 161.786, 11.676, 41.806)),
    ("B", 332.847, (80.956, 173.336, 309.976, 204.376)),
    ("C", 32.847, (111.876, 11.796, 339.666, 241.556)),
    ("D", 92.847, (135.226, 265.446, 35.156, 167.356)),
    ("E", 152.847, (197.046, 302.596, 66.066, 333.686)),
    ("F", 212.847, (238.886, 345.226, 105.206, 135.346)),
)


def kepler_circular(a, inc, node0, u0, t):
    """ECEF position (n, 3) m and velocity (n, 3) m/s of circular orbits (module docstring):
    a (n,) m, inc (n,) rad, node0 (n,) longitude of the ascending node at t = 0, u0 (n,)
    argument of latitude at t = 0, t scalar or (n,) s."""
    a, inc, node0, u0 = (np.asarray(x, float) for x in (a, inc, node0, u0))
    n = np.sqrt(MU_GPS / a**3)  # mean motion
    u = u0 + n * t
    om = node0 - OMEGA_IE * t  # node longitude, Omega_dot = 0
    cu, su, co, so, ci, si = np.cos(u), np.sin(u), np.cos(om), np.sin(om), np.cos(inc), np.sin(inc)
    pos = np.empty((len(a), 3))  # the columns in place (np.stack's bits, without its machinery)
    pos[:, 0], pos[:, 1], pos[:, 2] = a * (cu * co - su * ci * so), a * (cu * so + su * ci * co), a * (su * si)
    # d/dt with du/dt = n, dO/dt = -omega_ie
    du, dom = n, -OMEGA_IE
    vx = -su * du * co - cu * so * dom - cu * du * ci * so - su * ci * co * dom
    vy = -su * du * so + cu * co * dom + cu * du * ci * co - su * ci * so * dom
    vz = cu * du * si
    vel = np.empty((len(a), 3))
    vel[:, 0], vel[:, 1], vel[:, 2] = a * vx, a * vy, a * vz
    return pos, vel


@dataclasses.dataclass(frozen=True)
class Constellation:
    """A constellation of circular-orbit satellites: ``names`` ('G01'..), their elements
    (a m, inclination rad, node longitude and argument of latitude at t = 0, rad), and the
    SISRE of each (``sisre_m`` range error at t = 0, ``sisre_rate_mps`` its rate; zeros: an
    error-free broadcast model)."""

    names: tuple
    a_m: tuple
    inc_rad: tuple
    node0_rad: tuple
    u0_rad: tuple
    sisre_m: tuple = ()
    sisre_rate_mps: tuple = ()

    def __post_init__(self):
        n = len(self.names)
        for f in ("a_m", "inc_rad", "node0_rad", "u0_rad"):
            if len(getattr(self, f)) != n:
                raise ValueError(f"Constellation.{f}: {len(getattr(self, f))} values for {n} satellites")
        for f in ("sisre_m", "sisre_rate_mps"):
            if len(getattr(self, f)) not in (0, n):
                raise ValueError(f"Constellation.{f}: {len(getattr(self, f))} values for {n} satellites")
        if len(set(self.names)) != n:
            raise ValueError(f"Constellation: repeated satellite names in {self.names}")

    @functools.cached_property
    def _lookup(self) -> dict:
        """Satellite name -> row (derived from the frozen fields once per instance)."""
        return {s: i for i, s in enumerate(self.names)}

    @functools.cached_property
    def _elements(self) -> tuple:
        """The orbital elements as arrays (a, inc, node0, u0), derived once per instance."""
        return tuple(np.asarray(v, float) for v in (self.a_m, self.inc_rad, self.node0_rad, self.u0_rad))

    def index(self, sats) -> np.ndarray:
        lookup = self._lookup
        try:
            return np.array([lookup[s] for s in sats], np.int64)
        except KeyError as exc:
            raise ValueError(f"satellite {exc.args[0]!r} is not in the constellation ({', '.join(self.names)})") from None

    def states(self, sats, t_tx_gps):
        """(pos (n, 3) m ECEF, vel (n, 3) m/s, clk_bias_s (n,), clk_drift (n,) s/s) of the
        satellites ``sats`` at transmit times ``t_tx_gps`` (scalar or (n,), s of GNSS time)."""
        i = self.index(sats)
        t = np.broadcast_to(np.asarray(t_tx_gps, float), i.shape)
        a, inc, node0, u0 = self._elements
        pos, vel = kepler_circular(a[i], inc[i], node0[i], u0[i], t)
        if self.sisre_m:
            rate = np.asarray(self.sisre_rate_mps)[i]
            bias = (np.asarray(self.sisre_m)[i] + rate * t) / C_LIGHT
            return pos, vel, bias, rate / C_LIGHT
        return pos, vel, np.zeros(len(i)), np.zeros(len(i))

    def with_sisre(self, rng: np.random.Generator, sigma_m: float, rate_sigma_mps: float = 0.0) -> "Constellation":
        """A copy whose satellites carry a SISRE drawn from ``rng``: a constant N(0, sigma_m^2) and
        a rate N(0, rate_sigma_mps^2) per satellite, in the order of ``names``."""
        n = len(self.names)
        b = rng.standard_normal(n) * sigma_m
        r = rng.standard_normal(n) * rate_sigma_mps
        return dataclasses.replace(self, sisre_m=tuple(map(float, b)), sisre_rate_mps=tuple(map(float, r)))

    def without(self, names) -> "Constellation":
        """The constellation with the satellites ``names`` removed (a partial constellation)."""
        keep = [i for i, s in enumerate(self.names) if s not in set(names)]
        pick = lambda v: tuple(v[i] for i in keep) if v else ()  # noqa: E731
        return Constellation(pick(self.names), pick(self.a_m), pick(self.inc_rad), pick(self.node0_rad),
                             pick(self.u0_rad), pick(self.sisre_m), pick(self.sisre_rate_mps))


def nominal_gps() -> Constellation:
    """The 24 slots of :data:`SLOT_TABLE` as satellites G01 (A1) .. G24 (F4)."""
    names, node, u = [], [], []
    for p, (_, raan, slots) in enumerate(SLOT_TABLE):
        for k, lat in enumerate(slots):
            names.append(f"G{4 * p + k + 1:02d}")
            node.append(math.radians(raan))
            u.append(math.radians(lat))
    n = len(names)
    return Constellation(tuple(names), (GPS_A_M,) * n, (GPS_INC_RAD,) * n, tuple(node), tuple(u))


def nominal_galileo() -> Constellation:
    """The Walker 24/3/1 Galileo reference constellation (module docstring) as E01 .. E24:
    plane p = 0, 1, 2 (A, B, C) at RAAN 120 p deg, slot k = 0..7 at argument of latitude
    45 k + 15 p deg (Walker phasing F = 1: 360 F / T = 15 deg between adjacent planes)."""
    names, node, u = [], [], []
    t_total = GAL_PLANES * GAL_SLOTS
    for p in range(GAL_PLANES):
        for k in range(GAL_SLOTS):
            names.append(f"E{GAL_SLOTS * p + k + 1:02d}")
            node.append(math.radians(360.0 * p / GAL_PLANES))
            u.append(math.radians(360.0 * k / GAL_SLOTS + 360.0 * 1 * p / t_total))
    n = len(names)
    return Constellation(tuple(names), (GAL_A_M,) * n, (GAL_INC_RAD,) * n, tuple(node), tuple(u))


class MultiSource:
    """Several satellite sources (one per system, disjoint satellite names) as one: ``names`` in
    the sources' order, ``states`` dispatched to each satellite's own source."""

    def __init__(self, sources):
        self.sources = tuple(sources)
        self.names = tuple(s for src in self.sources for s in satellite_names(src))
        if len(set(self.names)) != len(self.names):
            raise ValueError("MultiSource: the sources share satellite names")
        self._of = {s: i for i, src in enumerate(self.sources) for s in satellite_names(src)}

    def states(self, sats, t_tx_gps):
        sats = list(sats)
        try:
            which = np.array([self._of[s] for s in sats], np.int64)
        except KeyError as exc:
            raise ValueError(f"satellite {exc.args[0]!r} is not in the constellation ({', '.join(self.names)})") from None
        t = np.broadcast_to(np.asarray(t_tx_gps, float), (len(sats),))
        pos, vel, cb, cd = np.zeros((len(sats), 3)), np.zeros((len(sats), 3)), np.zeros(len(sats)), np.zeros(len(sats))
        for i, src in enumerate(self.sources):
            j = np.flatnonzero(which == i)
            if len(j):
                pos[j], vel[j], cb[j], cd[j] = src.states([sats[k] for k in j], t[j])
        return pos, vel, cb, cd


class SisreSource:
    """Any satellite source with a SISRE per satellite added to its clock terms (as
    :meth:`Constellation.with_sisre` does for the nominal constellation): ``bias_m`` and
    ``rate_mps`` by satellite name."""

    def __init__(self, source, bias_m: dict, rate_mps: dict):
        self.source, self.bias_m, self.rate_mps = source, dict(bias_m), dict(rate_mps)

    def states(self, sats, t_tx_gps):
        pos, vel, cb, cd = self.source.states(sats, t_tx_gps)
        t = np.broadcast_to(np.asarray(t_tx_gps, float), (len(sats),))
        rate = np.array([self.rate_mps[s] for s in sats])
        bias = np.array([self.bias_m[s] for s in sats]) + rate * t
        return pos, vel, cb + bias / C_LIGHT, cd + rate / C_LIGHT


def satellite_names(source) -> tuple:
    """The satellites of a source: ``names`` of a :class:`Constellation`, ``satellites`` of a
    broadcast-ephemeris / almanac source."""
    names = getattr(source, "names", None)
    return tuple(names) if names is not None else tuple(source.satellites)


def with_sisre(source, rng: np.random.Generator, sigma_m: float, rate_sigma_mps: float = 0.0):
    """The source with a SISRE drawn per satellite (a constant N(0, sigma_m^2) and a rate
    N(0, rate_sigma_mps^2), in the order of :func:`satellite_names`; the same draws as
    :meth:`Constellation.with_sisre`)."""
    if isinstance(source, Constellation):
        return source.with_sisre(rng, sigma_m, rate_sigma_mps)
    names = satellite_names(source)
    b = rng.standard_normal(len(names)) * sigma_m
    r = rng.standard_normal(len(names)) * rate_sigma_mps
    return SisreSource(source, dict(zip(names, map(float, b))), dict(zip(names, map(float, r))))
