"""Every sensor of the registry through the covariance analysis and the streamed simulation
(issue 24): GPS, baro, ZUPT, NHC, odometer and magnetometer.

GIVEN the car scenario (120 s parked, then driving; a 120-s GPS outage from 240 s) with each
aiding sensor added alone and all of them together WHEN the covariance analysis
(covariance.covariance_analysis: the filter's own models, linearized at the truth, every
measurement accepted) and the aided filter (linearized at its estimate, gated) run on it THEN the
predicted 1-sigma equals the filter's own: the median ratio over the run is 1.000 to 1.5e-3 for
every navigation component, the worst 1-s row within 0.5 % (5 % with the NHC alone, whose rows
during the outage are formed with the estimated attitude and velocity: its velocity sigmas of a
few mm/s at the end of the outage differ by up to 3 %, the others by < 1 %) -- and each sensor changes the prediction (it is in the analysis, not left out: ZUPT,
NHC and odometer were missing before the registry). A streamed simulation with every sensor
equals the whole one bit for bit (the registry's sensors draw their whole flight's errors upfront
and make their readings per chunk)."""

import numpy as np
import pytest

from _stream_check import assert_streamed_equals_whole
from irsfusion.config import load_toml
from irsfusion.covariance import NAV_COMPONENTS, covariance_analysis
from irsfusion.pipeline import run_compare
from irsfusion.resources import bundled_file
from irsfusion.scenario import scenario_from_mapping

SENSORS = {
    "zupt": lambda d: d["filter"].update(zupt={"enabled": True, "interval_s": 0.1, "velocity_sd_mps": 0.01}),
    "nhc": lambda d: d["filter"].update(nhc={"enabled": True, "sd_mps": 0.05}),
    "odometer": lambda d: (d.update(odometer={"rate_hz": 10.0, "sd_mps": 0.05}),
                           d["filter"].update(odometer={"enabled": True, "sd_mps": 0.05})),
    "mag": lambda d: (d.update(mag={"rate_hz": 10.0, "noise_ut": 0.41}),
                      d["filter"].update(mag={"enabled": True, "sd_deg": 1.0})),
}


def car_with(*names, outage=True):
    p = bundled_file("scenarios", "car")
    d = load_toml(p)
    d.pop("vibration", None)  # (the streamed simulation takes none)
    d["filter"] = dict(d.get("filter", {}))
    d["baro"] = {"spec": "baro_adc"}  # (the car's file has none: every sensor here)
    if outage:
        d["gps"] = dict(d["gps"], outages=[[240.0, 120.0]])
    for n in names:
        SENSORS[n](d)
    return scenario_from_mapping(d, p)


def _ratio(sc):
    """(covariance analysis / the filter's sd on the analysis' 1-s rows, the analysis' sd)."""
    cov = covariance_analysis(sc)
    res = run_compare(sc)
    idx = np.searchsorted(res.aided.t, cov.t_s.to_numpy() - 1e-9)
    sd = res.aided.sd[idx][:, :9].copy()
    sd[:, 6:9] = np.degrees(sd[:, 6:9])
    c = cov[[f"aided_sd_{x}" for x in NAV_COMPONENTS]].to_numpy()
    return (c / sd)[1:], c, res


@pytest.fixture(scope="module")
def baseline():
    return _ratio(car_with())


@pytest.mark.parametrize("names", [(), ("zupt",), ("nhc",), ("odometer",), ("mag",), ("zupt", "nhc", "odometer", "mag")],
                         ids=["gps+baro", "zupt", "nhc", "odometer", "mag", "all"])
def test_covariance_analysis_equals_the_filters_sigma(baseline, names):
    r, c, res = _ratio(car_with(*names)) if names else baseline
    med = np.median(r, axis=0)
    assert np.abs(med - 1.0).max() < 1.5e-3, med
    worst = np.abs(r - 1.0).max(axis=0)
    tol = np.full(9, 5e-3)
    if names == ("nhc",):  # the NHC alone through the outage: its rows follow the estimate (docstring)
        tol[:] = 0.05
    assert (worst < tol).all(), worst
    a = res.summary["aided"]
    for n in names:  # the sensor was applied by the filter ...
        assert a[f"{'odo' if n == 'odometer' else n}_accepted"] > 1000
    if names:  # ... and is in the prediction: it changes some component's sigma by more than 10 %
        assert np.abs(c / baseline[1] - 1.0).max() > 0.1


@pytest.mark.parametrize("names", [(), ("zupt", "nhc", "odometer", "mag")], ids=["gps+baro", "all"])
def test_covariance_analysis_in_the_wander_frame_equals_the_filters_sigma(names):
    """The covariance analysis of the wander-azimuth filter (issue 30; covariance.py: the psi model
    along the truth resolved in the wander frame the filter flies, alpha = 0 at the start): the
    same criteria as the NED analysis above against the wander filter's own sigma, in its axes
    (x_w, y_w, down, the columns north / east / down of covariance.csv)."""
    import dataclasses

    sc = car_with(*names)
    sc = sc.replace(nav=dataclasses.replace(sc.nav, frame="wander"))
    r, c, res = _ratio(sc)
    assert res.aided.setup.frame_parts.name == "wander"
    med = np.median(r, axis=0)
    assert np.abs(med - 1.0).max() < 1.5e-3, med
    assert (np.abs(r - 1.0).max(axis=0) < 5e-3).all(), np.abs(r - 1.0).max(axis=0)


def test_streamed_simulation_with_every_sensor_equals_the_whole():
    from irsfusion.streamsim import run_streamed

    sc = car_with(*SENSORS)
    res = run_compare(sc, seed=3)
    s = run_streamed(sc, seed=3, chunk_s=47.0, decimate_s=0.5)
    assert s.chunks > 5
    a = assert_streamed_equals_whole(s, res, 0.5)
    assert set(a.sensor) >= {"gps_pos", "gps_vel", "baro", "zupt", "nhc", "odo", "mag"}
