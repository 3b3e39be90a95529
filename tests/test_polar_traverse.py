"""A simulated polar land traverse with ZUPT and wheel-speed aiding (issue 30): the bundled
scenarios/polar_traverse.toml (8 m/s at 2835 m across the South Pole, 48 m from it at t = 772 s,
stopped for a minute from 320 s and from 912 s; here at 50 Hz) written as recorded logs with a
10-Hz odometer log (scale-factor error +0.5 %, 0.05 m/s noise, the rear axle 1.5 m behind the
IMU: examples/car_odometer.py's odometer), run in the wander-azimuth frame with ZUPT at the
stops, the odometer (and its scale-factor state) and NHC. Checks: the run passes the pole, every
aiding is applied, the error stays at the GPS level and the filter's covariance is honest about
it (NEES of one run; the Monte Carlo of docs/polar.md is the statistical test)."""

import dataclasses
import math

import numpy as np
import pytest

from irsfusion import recorded
from irsfusion.scenario import load_route_scenario
from irsfusion.sensors.odometer import simulate_odometer
from irsfusion.simulate import simulate
from _runfiles import car_run

# the car's run file (tests/_runfiles.py) in the wander frame with the land aiding, the lever arm
# of the polar vehicle's antenna and its initial state given (no alignment near the pole)
LAND = (("filter.reset", "enabled = false"), ("filter.nhc", "enabled = true\nsd_mps = 0.05"),
        ("filter.zupt", "enabled = true"),
        ("filter.odometer", "enabled = true\nsd_mps = 0.05\nlever_arm_m = [-1.5, 0.0, 0.4]\nscale_factor_states = true"))


def run_file(initial):
    return car_run("polar_traverse_logs", frame="wander", extra_logs=(("odometer", "odometer.csv"),),
                   gps='spec = "gps_sps"\nlever_arm_m = [0.0, 0.0, -1.2]', initial=initial, tables=LAND)


@pytest.fixture(scope="module")
def traverse(tmp_path_factory):
    sc = load_route_scenario("polar_traverse")
    sc = dataclasses.replace(sc, imu=dataclasses.replace(sc.imu, rate_hz=50.0))
    sim = simulate(sc)
    folder = tmp_path_factory.mktemp("polar_traverse")
    recorded.write_sim_logs(sim, folder, kfgins=False)
    rng = np.random.default_rng([sim.seed, 77])  # the odometer's own stream of the seed
    simulate_odometer(sim.truth, rng, 10.0, 0.05, 0.005, (-1.5, 0.0, 0.4)).to_csv(folder / "odometer.csv", index=False)
    tr = sim.truth
    r, p, y = (float(x) for x in np.degrees(tr.rpy[0]))
    v = [float(x) for x in tr.vel_n[0]]
    init = (f'alignment = "none"\nlat_deg = {math.degrees(tr.lat[0])!r}\nlon_deg = {math.degrees(tr.lon[0])!r}\n'
            f"alt_m = {float(tr.alt[0])!r}\nvn_mps = {v[0]!r}\nve_mps = {v[1]!r}\nvd_mps = {v[2]!r}\n"
            f"roll_deg = {r!r}\npitch_deg = {p!r}\nyaw_deg = {y!r}")
    (folder / "run.toml").write_text(run_file(init))
    return sim, recorded.run_logs(folder / "run.toml")


def test_traverse_passes_the_pole_with_land_aiding(traverse):
    """Horizontal RMS below 3 m (GPS sd 2.5 m + Gauss-Markov, NHC, ZUPT and the odometer holding
    the velocity), mean NEES of the 9 navigation states inside 3..15 (one run, 1200 epochs of
    correlated errors); the ZUPT updates at the two stops only (10 Hz while the detector holds:
    at most 1200), the NHC and odometer ones while moving."""
    sim, res = traverse
    assert np.abs(np.degrees(sim.truth.lat)).max() > 89.999  # within 100 m of the pole
    s = res.summary["aided"]
    assert s["horizontal_error_m"]["rms"] < 3.0
    assert 3.0 < s["nees_mean"] < 15.0
    inn = res.frames["innovations"]
    counts = inn[inn.accepted == 1].sensor.value_counts().to_dict()
    assert counts.get("odo", 0) > 10000 and counts.get("nhc", 0) > 9000 and 600 < counts.get("zupt", 0) <= 1200
    z = inn[(inn.sensor == "zupt") & (inn.accepted == 1)].t_s.to_numpy()
    assert ((z > 316.0) & (z < 382.0) | (z > 908.0) & (z < 974.0)).all()  # at the stops only


def test_odometer_scale_factor_converges_over_the_pole(traverse):
    """The odometer scale-factor state estimates the true +0.5 % within 3 sigma at the end."""
    _, res = traverse
    lay = res.setup.layout
    k = float(res.aided_est[-1, lay.ODO][0])
    sd = float(res.aided_sd[-1, lay.ODO][0])
    assert abs(k - 0.005) < 3.0 * sd and sd < 0.002


def test_route_scenario_simulates_registry_sensors(tmp_path):
    """A great-circle route scenario reads the sensor registry's sections as a segment scenario
    does (measurements.registry.split_scenario): the bundled traverse at 50 Hz with an
    ``[odometer]`` (+0.5 % scale factor, the rear axle 1.5 m behind the IMU) and
    ``[filter.odometer]`` simulates the wheel-speed log itself (``irsfusion compare`` over the
    pole) and the filter applies it: the scale-factor state finds the true +0.5 % within 3 sigma."""
    import irsfusion as irs
    from irsfusion.config import resolve_named_file

    text = resolve_named_file("polar_traverse", "scenarios").read_text()
    text = text.replace("rate_hz = 100.0", "rate_hz = 50.0").replace("[filter.zupt]", (
        "[filter.odometer]\nenabled = true\nsd_mps = 0.05\nlever_arm_m = [-1.5, 0.0, 0.4]\n"
        "scale_factor_states = true\n\n[filter.zupt]"))
    text += "\n[odometer]\nrate_hz = 10.0\nsd_mps = 0.05\nscale_factor_ppm = 5000.0\nlever_arm_m = [-1.5, 0.0, 0.4]\n"
    path = tmp_path / "traverse_odo.toml"
    path.write_text(text)
    sc = load_route_scenario(path)
    assert [n for n, _ in sc.sensors] == ["gps", "baro", "odometer"]  # the registry sections, in its order
    sim = irs.simulate_scenario(path, quiet=True)
    odo = sim.raw.sensors["odometer"]
    assert len(odo) == 12000 and odo.t_s.iloc[0] == pytest.approx(0.1)  # 10 Hz over 1200 s, from 0.1 s
    res = irs.aided(sim, quiet=True)
    lay = res.raw.setup.layout
    k, sd = float(res.raw.est[-1, lay.ODO][0]), float(res.raw.sd[-1, lay.ODO][0])
    assert abs(k - 0.005) < 3.0 * sd and sd < 0.002
    inn = res.table("innovations")
    assert (inn[inn.sensor == "odo"].accepted == 1).sum() > 10000
