"""The sensor registry (irsfusion.measurements.registry, catalog.SENSORS): one declaration per
sensor, read by the filter (a mapping of tables), the simulation (its own random stream), the
writers and the capability checks.

GIVEN the registry's lines WHEN resolved and used THEN: every line names its module's SENSOR;
the filter given a mapping of tables equals the filter given the per-sensor keywords bit for
bit; a simulated odometer from the registry equals the odometer simulator on the same stream;
the registry's streams are disjoint from the fixed ones and do not depend on the registry's
length; a unit the column names do not know is an error naming the measurement (it crashed the
package at import); a sensor the wander frame lacks (the magnetometer) is a ConfigError naming the key."""

import dataclasses
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from irsfusion import catalog, columns
from irsfusion.config import ConfigError
from irsfusion.measurements import registry
from irsfusion.scenario import load_scenario, scenario_from_mapping
from irsfusion.simulate import STREAMS, rng_streams


def test_every_line_resolves_to_its_declaration_in_the_filters_order():
    got = registry.sensors()
    assert list(got) == [e.name for e in catalog.SENSORS]
    # the filter's order: GPS and baro (its compiled paths), then IMU_DERIVED, then the odometer
    assert list(got)[:5] == ["gps", "baro", "zupt", "nhc", "odometer"]
    for name, s in got.items():
        assert s.name == name and s.kind in ("table", "imu", "compiled")
        # the key switching it on: [filter.<name>] enabled ([<name>] enabled for GPS and baro), or tight
        # GNSS's [gnss] coupling = "tight"
        assert ((s.key.startswith("filter." if s.kind != "compiled" else f"{name}.") and s.key.endswith(".enabled"))
                or (name, s.key) == ("gnss", "gnss.coupling"))
        assert "ned" in s.frames
    assert set(registry.table_sensors()) >= {"odometer"}


def test_unit_suffix_knows_rad_and_names_an_unknown_unit():
    assert columns.unit_suffix("rad") == "rad" and columns.unit_suffix("m/s") == "mps"
    with pytest.raises(ValueError, match=r"MEASUREMENTS\['lidar'\]\.unit: 'furlong' has no column suffix"):
        columns.unit_suffix("furlong", "lidar")


@pytest.mark.parametrize("seed", [0, 7, 2**33 + 1])
def test_registry_streams_are_their_own(seed):
    """A registry stream is SeedSequence(seed) child (STREAM_BRANCH, crc32(name)): the same
    numbers for the same seed, none of the fixed streams' numbers, another name another stream."""
    import zlib

    a = registry.rng_for(seed, "mag").standard_normal(6)
    assert np.array_equal(a, registry.rng_for(seed, "mag").standard_normal(6))
    ref = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(registry.STREAM_BRANCH,
                                                                      zlib.crc32(b"mag")))).standard_normal(6)
    assert np.array_equal(a, ref)
    for name, g in rng_streams(seed).items():
        assert not np.array_equal(a, g.standard_normal(6)), name
    assert not np.array_equal(a, registry.rng_for(seed, "odometer").standard_normal(6))
    assert registry.STREAM_BRANCH > max(STREAMS.values())


def _car_with_odometer(**odo):
    from irsfusion.config import load_toml
    from irsfusion.resources import bundled_file

    p = bundled_file("scenarios", "car")
    data = load_toml(p)
    data["odometer"] = {"rate_hz": 10.0, "sd_mps": 0.05, **odo}
    data.setdefault("filter", {})["odometer"] = {"enabled": True, "sd_mps": 0.05}
    data.pop("vibration", None)
    return scenario_from_mapping(data, p)


def test_simulated_odometer_is_the_odometer_simulator_on_its_own_stream():
    from irsfusion import trajectory
    from irsfusion.sensors.odometer import simulate_odometer
    from irsfusion.simulate import simulate

    sc = _car_with_odometer(scale_factor_ppm=2000.0, lever_arm_m=[-1.0, 0.0, 0.5])
    truth = trajectory.generate(sc.initial, sc.segments, sc.dt)
    sim = simulate(sc, truth=truth)
    ref = simulate_odometer(truth, registry.rng_for(sc.seed, "odometer"), 10.0, 0.05, 2000e-6, (-1.0, 0.0, 0.5))
    pd.testing.assert_frame_equal(sim.sensors["odometer"], ref, check_exact=True)
    base = simulate(sc.replace(odometer=None), truth=truth)  # without [odometer]: the other sensors' numbers do not move
    assert np.array_equal(sim.imu.dtheta, base.imu.dtheta) and sim.gps.equals(base.gps)
    assert registry.sensor_frames(sim)["odometer"].columns.tolist() == ["t_s", "speed_mps"]


def test_tables_mapping_equals_the_keywords_bit_for_bit():
    from irsfusion import navigator
    from irsfusion.simulate import simulate

    sc = _car_with_odometer()
    sim = simulate(sc)
    k = 9000  # 180 s at 50 Hz: parked, then driving (the odometer and GPS both in)
    t, th, dv, dt = sim.truth.t[:k + 1], sim.imu.dtheta[:k], sim.imu.dv[:k], sim.dt[:k]
    setup = navigator.filter_setup(sc.filter, sim.specs.filter_imu, sim.specs.filter_gps, sim.specs.filter_baro)
    nav0 = sim.nav0()
    a = navigator.run_aided(t, th, dv, dt, nav0, setup, sim.gps, sim.baro, sc.gps.lever_arm_m,
                            odometer=sim.sensors["odometer"])
    b = navigator.run_aided(t, th, dv, dt, nav0, setup, lever_arm_b=sc.gps.lever_arm_m, tables=sim.tables)
    for x, y in zip(a[:3], b[:3]):
        assert np.array_equal(x, y)
    pd.testing.assert_frame_equal(a[3], b[3], check_exact=True)
    assert (a[3].sensor == "odo").sum() > 500
    with pytest.raises(ValueError, match="tables: unknown sensor 'lidar'"):
        navigator.sensor_tables({"lidar": sim.gps})
    with pytest.raises(ValueError, match="the gps table is given twice"):
        navigator.sensor_tables({"gps": sim.gps}, gps=sim.gps)


def _ned_only_mag(monkeypatch):
    """The registry with the magnetometer declared for the NED frame only (a sensor written for
    NED: what check_frame refuses; every sensor of the registry has both frames today)."""
    reg = dict(registry.sensors())
    reg["mag"] = dataclasses.replace(reg["mag"], frames=("ned",))
    monkeypatch.setitem(registry._CACHE, "sensors", reg)


def test_wander_capabilities_are_config_errors_naming_the_key(monkeypatch):
    """The wander-azimuth filter has every built-in sensor and state of the NED one (branch
    wander): ZUPT, NHC, time-tag and mounting states set up without error, the magnetometer too
    (issue 30); a registry sensor written for NED only (``frames=("ned",)``) is a ConfigError
    naming its key, from the scenario check and from filter_setup alike."""
    from irsfusion.measurements.magnetometer import MagConfig
    from irsfusion.navigator import filter_setup
    from irsfusion.pipeline import filter_config
    from irsfusion.specs import Specs

    sc = load_scenario("taxi")
    wander = sc.replace(nav=dataclasses.replace(sc.nav, frame="wander"))
    assert filter_config(wander).zupt.enabled  # ZUPT in the wander frame: no refusal
    s = Specs.from_scenario(sc)
    off = dataclasses.replace(sc.filter, zupt=dataclasses.replace(sc.filter.zupt, enabled=False))
    with_mag = dataclasses.replace(off, sensors=(("mag", MagConfig(enabled=True)),))
    for cfg in (dataclasses.replace(off, nhc=dataclasses.replace(off.nhc, enabled=True)),
                dataclasses.replace(off, gps_time_offset_states=True),
                dataclasses.replace(off, mounting=dataclasses.replace(off.mounting, enabled=True)), with_mag):
        assert filter_setup(cfg, s.imu, s.gps, s.baro, frame="wander").frame_parts.name == "wander"
    assert filter_config(wander.replace(filter=with_mag)).sensors[0][1].enabled
    _ned_only_mag(monkeypatch)
    with pytest.raises(ConfigError, match=r"taxi\.toml: filter\.mag\.enabled: true is not available with the "
                                          r'navigation frame "wander"'):
        filter_config(wander.replace(filter=with_mag))
    with pytest.raises(ConfigError, match=r"filter\.mag\.enabled: true is not available"):
        filter_setup(with_mag, s.imu, s.gps, s.baro, frame="wander")


def test_cli_compare_taxi_wander_is_a_config_error(tmp_path, capsys, monkeypatch):
    """A NED-only registry sensor in a wander run: exit 2 naming the key, no internal error."""
    from irsfusion import cli

    _ned_only_mag(monkeypatch)
    sc = tmp_path / "taxi_mag.toml"
    src = (Path(load_scenario("taxi").path)).read_text()
    sc.write_text(src + "\n[filter.mag]\nenabled = true\n")
    rc = cli.main(["compare", str(sc), "--frame", "wander", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert "internal error" not in err and "filter.mag.enabled" in err
