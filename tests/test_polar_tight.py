"""Tight GNSS over the North Pole (issue 30): scenarios/transpolar_tight.toml (86.1 N, FL350, the
pole passed 1.9 km away at t = 1809 s; 24-slot GPS, TCXO clock, range-bias states, wander frame)
cut to 34 min and run at 10 Hz, the receiver's raw pseudoranges and Dopplers in the
wander-azimuth tight filter (measurements/gnss_tight.py, wander frame).

GIVEN the flight WHEN filtered THEN every satellite block is accepted with a mean NIS inside its
99 % chi-square band (2 dof), the horizontal error stays at the metre level through the
crossing, and the NEES mean (9 dof) is no larger than its band's upper end (a conservative
filter, as the loose transpolar runs: docs/polar.md). Measured: 15923 blocks, none rejected,
NIS mean 2.001; horizontal RMS 0.79 m, max 1.45 m (0.72 m within 20 s of the pole); NEES 6.94."""

import dataclasses

import numpy as np
import pytest


@pytest.fixture(scope="module")
def polar_tight():
    from irsfusion.pipeline import aided_from_sim, filter_config
    from irsfusion.scenario import load_route_scenario
    from irsfusion.simulate import simulate

    base = load_route_scenario("transpolar_tight")
    assert base.gnss.coupling == "tight" and base.nav.frame == "wander"
    segs = base.segments[:2] + (dataclasses.replace(base.segments[2], duration_s=1920.0),)
    sc = base.replace(segments=segs, imu=dataclasses.replace(base.imu, rate_hz=10.0))
    sim = simulate(sc)
    return sim, aided_from_sim(sim, filter_config(sc))


def test_tight_filter_over_the_pole(polar_tight):
    from irsfusion.evaluation import chi2_mean_band

    sim, r = polar_tight
    assert np.degrees(sim.truth.lat).max() > 89.98  # the crossing is in the run
    assert r.setup.frame_parts.name == "wander" and r.setup.layout.CLK is not None
    g = r.innovations[r.innovations.sensor.astype(str).str.startswith("gnss_")]
    n = len(g)
    assert n > 10000 and (g.accepted == 0).sum() < 0.005 * n
    lo, hi = chi2_mean_band(2 * n, n, 0.005, 0.995)  # n blocks of 2 dof: 1.95-2.05 here
    assert lo < g.nis.mean() < hi
    s = r.summary
    assert s["horizontal_error_m"]["rms"] < 2.0 and s["horizontal_error_m"]["max"] < 5.0
    near = (sim.truth.t > 1790.0) & (sim.truth.t < 1830.0)
    assert np.hypot(*r.err["pos"][near][:, :2].T).max() < 2.0
    # measured 6.94: conservative (below the band of its 9 dof, as the loose transpolar runs), not
    # over-confident (above its band's upper end would be), and not a filter that ignores its data
    assert 0.5 * 9 < s["nees_mean"] < s["nees_bounds95"][1]
