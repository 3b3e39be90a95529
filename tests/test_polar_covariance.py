"""The covariance analysis over the North Pole (issue 30; covariance.py in the wander-azimuth
frame: the psi model propagated along the truth resolved in the wander frame the filter flies,
its own transport rate and rotation C_e^w exact, the wander GPS rows).

GIVEN transpolar_mc (86.1 N, the pole passed 1.9 km away at t = 1809 s, 40 min) at 10 Hz WHEN the
covariance analysis (linearized at the truth, every fix accepted) and the wander filter
(linearized at its estimate, gated) run THEN the predicted 1-sigma equals the filter's own on
every 1-s row through the crossing, with the criteria of the mid-latitude analysis
(tests/test_every_sensor.py): the median ratio within 1.5e-3 for every navigation component, the
worst row within 0.5 %. Measured: medians within 6e-4 (att down), worst 4.1e-3 (att down, at the
end)."""

import dataclasses

import numpy as np


def test_covariance_analysis_over_the_pole_equals_the_filters_sigma():
    from irsfusion.covariance import NAV_COMPONENTS, covariance_analysis
    from irsfusion.pipeline import run_compare
    from irsfusion.scenario import load_route_scenario

    base = load_route_scenario("transpolar_mc")
    sc = base.replace(imu=dataclasses.replace(base.imu, rate_hz=10.0))
    assert sc.nav.frame == "wander"
    cov = covariance_analysis(sc)
    res = run_compare(sc)
    assert np.degrees(res.sim.truth.lat).max() > 89.98
    idx = np.searchsorted(res.aided.t, cov.t_s.to_numpy() - 1e-9)
    sd = res.aided.sd[idx][:, :9].copy()
    sd[:, 6:9] = np.degrees(sd[:, 6:9])
    r = (cov[[f"aided_sd_{x}" for x in NAV_COMPONENTS]].to_numpy() / sd)[1:]
    assert np.abs(np.median(r, axis=0) - 1.0).max() < 1.5e-3
    assert (np.abs(r - 1.0).max(axis=0) < 5e-3).all(), np.abs(r - 1.0).max(axis=0)
