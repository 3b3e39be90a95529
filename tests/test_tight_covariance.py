"""The covariance analysis with tight GNSS (covariance.py through the sensor registry: the
``gnss`` sensor's clock and range-bias states composed into the layout, its per-satellite
pseudorange / Doppler rows on the truth at the simulated epochs and satellites, the loose fixes
replaced).

GIVEN tight_mc (4 min, full sky, clock + 32 range-bias states) WHEN the covariance analysis
(linearized at the truth, every block accepted) and the tight filter (linearized at its
estimate, its gate opened to 1e-9 so that it too accepts every block: with the default 1e-4
gate it rejects 4 blocks in the 4 minutes and its velocity sigma is then up to 2.8 % above the
prediction for a few seconds) run THEN the predicted 1-sigma equals the filter's own on every
1-s row, with the criteria of the other covariance tests (tests/test_every_sensor.py,
test_polar_covariance.py): the median ratio within 1.5e-3 for every navigation component, the
worst row within 0.5 %. Measured (NED and wander alike): medians within 6.4e-4 (attitude down),
worst row 1.7e-3 (attitude down), velocity within 4.9e-4.

GIVEN tight_mc_gal (the same flight with GPS + Galileo: clock, 32 GPS range biases, the
inter-system bias ISB and 36 Galileo range biases RBE, the last two the gnss sensor's generic
blocks) THEN the same criteria hold (measured: medians within 8.8e-4, attitude down; worst row
2.3e-3): the generic blocks' F_aux enters the analysis' transitions as the filter's
(errors.fill_aux)."""

import numpy as np
import pytest


@pytest.mark.parametrize("name, frame", [("tight_mc", "ned"), ("tight_mc", "wander"), ("tight_mc_gal", "ned")])
def test_covariance_analysis_with_tight_gnss_equals_the_filters_sigma(name, frame):
    import dataclasses

    from irsfusion.covariance import NAV_COMPONENTS, covariance_analysis
    from irsfusion.pipeline import run_compare
    from irsfusion.scenario import load_scenario

    sc = load_scenario(name)
    sc = sc.replace(filter=dataclasses.replace(sc.filter, gate_probability=1.0 - 1e-9))
    if frame != "ned":
        sc = sc.replace(nav=dataclasses.replace(sc.nav, frame=frame))
    cov = covariance_analysis(sc)
    res = run_compare(sc)
    lay = res.aided.setup.layout
    g = res.summary["gnss"]
    assert lay.CLK is not None and lay.RB is not None and g["sat_blocks_accepted"] > 1000 and g["sat_blocks_rejected"] == 0
    two = name == "tight_mc_gal"  # the ISB and RBE blocks exactly with two systems
    assert (lay.block("ISB") is not None, lay.block("RBE") is not None) == (two, two)
    idx = np.searchsorted(res.aided.t, cov.t_s.to_numpy() - 1e-9)
    sd = res.aided.sd[idx][:, :9].copy()
    sd[:, 6:9] = np.degrees(sd[:, 6:9])
    r = (cov[[f"aided_sd_{x}" for x in NAV_COMPONENTS]].to_numpy() / sd)[1:]
    med, worst = np.abs(np.median(r, axis=0) - 1.0), np.abs(r - 1.0).max(axis=0)
    assert med.max() < 1.5e-3, med
    assert worst.max() < 5e-3, worst
