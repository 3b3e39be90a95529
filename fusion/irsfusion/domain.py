"""The simulator's valid domain, checked when a scenario is loaded (before any computation).

The flight is propagated cheaply from its command profiles (:func:`trajectory.build_profiles`,
exact polynomials) on a coarse grid (every 0.5 s at most, at most ``MAX_POINTS`` points, plus
every profile breakpoint): height h = h0 + int V sin(gamma) dt and latitude
lat = lat0 + int vN / (M + h) dt (Groves Eq. 2.111, thesis Eq. II.8), trapezoidal rule with the
meridian radius M of WGS-84 (Groves Eq. 2.105). The coarse path differs from the exact one
(trajectory.generate) by far less than the margins below, so a limit is reported against the
segment and the time at which the coarse path reaches it.

Limits (each the domain of a model the simulation uses):
  latitude   |lat| <= 89 deg for the NED mechanization (the north axis and the transport rate
             tan(lat) are undefined at the pole; strapdown.py, errors.py); a polar flight needs the
             wander-azimuth frame (``[nav] frame = "wander"``);
  altitude   -1000 m .. 30 km: no ellipsoidal height on earth is below -1000 m (Dead Sea shore
             -430 m, geoid >= -106 m), no aircraft flies above 30 km (U-2 21 km, SR-71 26 km), and
             the normal-gravity height series (TR8350.2 Eq. 4-3) is a near-earth expansion;
             with a baro, the ISA model's 20 km (baro.H_MAX_M: ICAO Doc 7488 troposphere + lower
             stratosphere), evaluated with the baro spec's weather offsets;
  speed      <= 1000 m/s (Mach 3: above it no aircraft model applies -- a hypersonic climb
             leaves the altitude envelope within seconds);
  pitch      |pitch| <= 89 deg: truth.csv carries ZYX Euler angles, singular at 90 deg (roll and
             yaw undefined; Titterton & Weston Sec. 3.6.3.2);
  bank       |roll| <= 80 deg for every turn form (bank_deg, turn_rate_dps): the coordinated-turn
             law (trajectory.py) gives a load factor 1/cos(roll) = 5.8 g at 80 deg.
"""

from __future__ import annotations

import math

import numpy as np

from .config import ConfigError
from .earth import A, E2
from .units import DEG

FRAME_LAT_LIMIT_DEG = {"ned": 89.0}  # the wander-azimuth frame (issue 12) has no latitude limit
ALT_MIN_M = -1000.0
ALT_MAX_M = 30000.0
SPEED_MAX_MPS = 1000.0
PITCH_MAX_DEG = 89.0
BANK_MAX_DEG = 80.0
GRID_STEP_S = 0.5
MAX_POINTS = 200_000


def _segment_at(segments, t):
    """(index, kind) of the segment holding time t (the last one for t at the very end)."""
    end = 0.0
    for i, s in enumerate(segments):
        end += s.duration_s
        if t < end:
            return i, s.kind
    return len(segments) - 1, segments[-1].kind


def coarse_path(initial, segments):
    """Times, kinematics (trajectory.Profiles.kinematics), latitude (rad) and height (m) of the
    flight on the coarse grid of the module docstring."""
    from .trajectory import build_profiles

    prof = build_profiles(initial, segments)
    total = sum(s.duration_s for s in segments)
    n = int(min(MAX_POINTS, max(2, math.ceil(total / GRID_STEP_S) + 1)))
    t = np.union1d(np.linspace(0.0, total, n), np.clip(prof.speed.x, 0.0, total))
    k = prof.kinematics(t)
    v, g, psi = k["v"], k["gamma"], k["psi"]
    dt = np.diff(t)
    h_rate = v * np.sin(g)
    h = initial.alt_m + np.concatenate([[0.0], np.cumsum(0.5 * (h_rate[1:] + h_rate[:-1]) * dt)])
    vn = v * np.cos(g) * np.cos(psi)
    lat = np.full(t.shape, initial.lat_deg * DEG)
    for _ in range(2):  # meridian radius at the previous pass's latitude (Groves Eq. 2.105)
        m = A * (1 - E2) / (1 - E2 * np.sin(lat) ** 2) ** 1.5
        r = vn / (m + h)
        lat = initial.lat_deg * DEG + np.concatenate([[0.0], np.cumsum(0.5 * (r[1:] + r[:-1]) * dt)])
    return t, k, lat, h


def check_flight(initial, segments, source, frame: str = "ned", baro_spec=None) -> None:
    """Raise ConfigError naming ``source``, the segment and the time at which the flight first
    leaves the domain of the module docstring (earliest violation first)."""
    t, k, lat, h = coarse_path(initial, segments)
    lat_lim = FRAME_LAT_LIMIT_DEG[frame]
    lat_deg = np.degrees(lat)
    checks = [
        (np.abs(lat_deg) > lat_lim, lat_deg, "latitude", "deg",
         f"beyond the {frame.upper()} frame's limit |lat| <= {lat_lim:g} deg (transport rate tan(lat) at the pole); "
         'a polar flight needs the wander-azimuth frame: [nav] frame = "wander", flown as a great-circle '
         'route scenario ([route] table, README "Great-circle scenarios"; the [initial]/[[segment]] truth '
         'generator is NED-based)'),
        (h < ALT_MIN_M, h, "altitude", "m", f"below {ALT_MIN_M:g} m (no ellipsoidal height on earth is that low)"),
        (h > ALT_MAX_M, h, "altitude", "m",
         f"above {ALT_MAX_M / 1000:g} km (aircraft envelope; the normal-gravity height series is a near-earth expansion)"),
        (k["v"] > SPEED_MAX_MPS, k["v"], "speed", "m/s", f"above {SPEED_MAX_MPS:g} m/s (Mach 3: no aircraft model applies)"),
        (np.abs(k["pitch"]) > PITCH_MAX_DEG * DEG, np.degrees(k["pitch"]), "pitch", "deg",
         f"beyond |pitch| <= {PITCH_MAX_DEG:g} deg (the Euler angles of truth.csv are singular at 90 deg)"),
        (np.abs(k["roll"]) > BANK_MAX_DEG * DEG + 1e-9, np.degrees(k["roll"]), "bank (roll)", "deg",
         f"beyond +-{BANK_MAX_DEG:g} deg (coordinated-turn load factor 5.8 g); lower turn_rate_dps or bank_deg, or "
         "fly the turn faster/slower"),
    ]
    if baro_spec is not None:
        checks.append(_baro_check(h, baro_spec))
    _report_first(t, checks, segments, source)


def _baro_check(h, baro_spec):
    """The check row of the baro's ISA ceiling (the baro's weather offsets applied)."""
    from .sensors.baro import H_MAX_M, pressure_altitude

    bad = h > H_MAX_M
    try:
        pressure_altitude(np.clip(h, ALT_MIN_M, None), baro_spec.qnh_offset_hpa, baro_spec.temp_offset_k)
    except ValueError:
        if not bad.any():
            bad = h >= np.max(h)
    return (bad, h, "altitude", "m",
            f"above the baro's ISA model ceiling ({H_MAX_M / 1000:g} km with the spec's weather offsets; "
            "ICAO Doc 7488); set [baro] enabled = false for a higher flight")


def check_route(start, segments, source, baro_spec=None) -> None:
    """The limits of the module docstring for a great-circle route scenario (greatcircle.py): the
    same altitude, speed, pitch and baro limits as :func:`check_flight`, evaluated on the route's
    closed-form profiles (height h(t), speed V(t), flight-path angle atan(h'/V) plus the pitch
    offset, greatcircle module docstring) on the same coarse grid; no latitude limit (the route
    is flown in the wander-azimuth frame, or refused over a pole by pipeline.refuse_ned_route)."""
    from .greatcircle import build_route

    prof = build_route(start, segments)
    total = sum(s.duration_s for s in segments)
    n = int(min(MAX_POINTS, max(2, math.ceil(total / GRID_STEP_S) + 1)))
    t = np.union1d(np.linspace(0.0, total, n), np.clip(prof.speed.x, 0.0, total))
    h, v = prof.height(t), prof.speed(t)
    pitch = np.arctan2(prof.height.derivative()(t), v) + prof.pitch_offset(t)
    checks = [
        (h < ALT_MIN_M, h, "altitude", "m", f"below {ALT_MIN_M:g} m (no ellipsoidal height on earth is that low)"),
        (h > ALT_MAX_M, h, "altitude", "m",
         f"above {ALT_MAX_M / 1000:g} km (aircraft envelope; the normal-gravity height series is a near-earth expansion)"),
        (v > SPEED_MAX_MPS, v, "speed", "m/s", f"above {SPEED_MAX_MPS:g} m/s (Mach 3: no aircraft model applies)"),
        (np.abs(pitch) > PITCH_MAX_DEG * DEG, np.degrees(pitch), "pitch", "deg",
         f"beyond |pitch| <= {PITCH_MAX_DEG:g} deg (the Euler angles of truth.csv are singular at 90 deg)"),
    ]
    if baro_spec is not None:
        checks.append(_baro_check(h, baro_spec))
    _report_first(t, checks, segments, source)


def _report_first(t, checks, segments, source) -> None:
    """Raise the ConfigError of the earliest violation among ``checks`` (bad mask, values, what,
    unit, why), naming ``source``, the segment and the time."""
    first = None
    for bad, val, what, unit, why in checks:
        if bad.any():
            j = int(np.flatnonzero(bad)[0])
            if first is None or t[j] < first[0]:
                first = (float(t[j]), float(val[j]), what, unit, why)
    if first is None:
        return
    tj, val, what, unit, why = first
    i, kind = _segment_at(segments, tj)
    raise ConfigError(f"{source}: segment[{i}] ({kind}): {what} reaches {val:.6g} {unit} at t = {tj:.1f} s, {why}")
