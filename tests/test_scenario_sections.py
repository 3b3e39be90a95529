"""[gps] and [baro] as registry sections (issue 24): both scenario formats (a flight and a
great-circle route) read them through measurements.registry.split_scenario into
``Scenario.sensors``, like [mag] or [odometer].

GIVEN a scenario file WHEN [gps] / [baro] hold an unknown key, a value of the wrong type, a table
that is not a table, or a bad spec THEN the ConfigError names the file and the key, in both
formats. WHEN a section is absent THEN it reads as a disabled one (no spec read, nothing
simulated). WHEN a section is replaced by the sensor's name THEN the sections keep the registry's
order. The simulation's tables are the registry loop's (one simulate hook per sensor): the GPS
and baro tables under their names in ``SimData.sensors``, read through ``sim.gps`` / ``sim.baro``.
"""

from __future__ import annotations

import dataclasses

import pytest

from irsfusion.config import ConfigError
from irsfusion.measurements import registry
from irsfusion.scenario import BaroConfig, GpsConfig, load_route_scenario, load_scenario

FLIGHT = ('name = "x"\n[initial]\nlat_deg = 1.0\nlon_deg = 2.0\nalt_m = 100.0\nyaw_deg = 0.0\n'
          '[[segment]]\nkind = "hold"\nduration_s = 10.0\ntransition_s = 1.0\n')
ROUTE = ('name = "x"\n[route]\nlat_deg = 80.0\nlon_deg = 0.0\nalt_m = 1000.0\ncourse_deg = 0.0\nspeed_mps = 100.0\n'
         '[[segment]]\nkind = "cruise"\nduration_s = 10.0\n')
LOAD = {"flight": (FLIGHT, load_scenario), "route": (ROUTE, load_route_scenario)}


def _write(tmp_path, fmt, extra):
    base, load = LOAD[fmt]
    p = tmp_path / "bad.toml"
    p.write_text(base + extra)
    return p, load


@pytest.mark.parametrize("fmt", ["flight", "route"])
@pytest.mark.parametrize("extra, match", [
    ('[gps]\nspec = "gps_sps"\nbogus = 1\n', r"bad\.toml: gps\.bogus: unknown key"),
    ('[baro]\nspce = "baro_adc"\n', r"bad\.toml: baro\.spce: unknown key"),
    ('[gps]\nenabled = "yes"\n', r"bad\.toml: gps\.enabled: expected"),
    ('[baro]\nspec = 3\n', r"bad\.toml: baro\.spec: expected a string"),
    ('[gps]\nlever_arm_m = [0.0, "x", 0.0]\n', r"bad\.toml: gps\.lever_arm_m"),
    ('gps = 3\n', r"bad\.toml: gps"),
    ('[gps]\nspec = "nosuch"\n', r"bad\.toml: gps\.spec: no file or preset 'nosuch'"),
    ('[baro]\nspec = "nosuch"\n', r"bad\.toml: baro\.spec: no file or preset 'nosuch'"),
    ('[gps]\noutages = [[20.0, 5.0]]\n', r"bad\.toml: gps\.outages\[0\]: starts at 20 s, at or after the end"),
    ('[gpss]\nspec = "gps_sps"\n', r"bad\.toml: gpss: unknown key \(known: .*\bbaro\b.*\bgps\b"),
])
def test_bad_gps_and_baro_sections_name_the_file_and_the_key(tmp_path, fmt, extra, match):
    base, load = LOAD[fmt]
    p = tmp_path / "bad.toml"
    # a top-level value goes before the first table header; a [table] after the last one
    p.write_text(extra + base if extra.startswith("gps =") else base + "\n" + extra)
    with pytest.raises(ConfigError, match=match):
        load(p)


@pytest.mark.parametrize("fmt", ["flight", "route"])
def test_sections_are_the_registrys_absent_ones_disabled(tmp_path, fmt):
    p, load = _write(tmp_path, fmt, '\n[baro]\nspec = "baro_adc"\n\n[gps]\nlever_arm_m = [1.0, 0.0, -0.5]\n')
    sc = load(p)
    assert [n for n, _ in sc.sensors] == ["gps", "baro"]  # the registry's order, not the file's
    assert sc.gps == GpsConfig(lever_arm_m=(1.0, 0.0, -0.5)) and sc.section("gps") is sc.gps
    assert sc.baro == BaroConfig() and sc.baro is dict(sc.sensors)["baro"]
    p, load = _write(tmp_path, fmt, "")
    sc = load(p)
    assert sc.sensors == () and registry.scenario_section(sc, "gps") is None
    assert sc.gps == GpsConfig(enabled=False) and sc.baro == BaroConfig(enabled=False)
    with pytest.raises(dataclasses.FrozenInstanceError):
        sc.gps.spec = "x"
    with pytest.raises(AttributeError):  # a read-only accessor, not a field
        sc.gps = GpsConfig()
    assert "gps" not in {f.name for f in dataclasses.fields(sc)}


def test_replace_by_sensor_name_keeps_the_registry_order():
    sc = load_scenario("mag_taxi")
    names = [n for n, _ in sc.sensors]
    assert names[:2] == ["gps", "baro"] and "mag" in names
    sc2 = sc.replace(gps=dataclasses.replace(sc.gps, outages=()), seed=5)
    assert [n for n, _ in sc2.sensors] == names and sc2.gps.outages == () and sc2.seed == 5
    assert sc2.baro is sc.baro and sc2.section("mag") is sc.section("mag") and sc.gps.outages  # sc unchanged



def test_replace_adds_an_absent_section_in_the_registry_order(tmp_path):
    p, load = _write(tmp_path, "flight", '\n[baro]\nspec = "baro_adc"\n')
    sc = load(p)
    assert [n for n, _ in sc.sensors] == ["baro"] and not sc.gps.enabled
    on = sc.replace(gps=GpsConfig())
    assert [n for n, _ in on.sensors] == ["gps", "baro"] and on.gps.enabled and on.baro is sc.baro


def test_the_specs_are_resolved_from_the_declarations(tmp_path):
    """Specs.from_scenario reads every spec through the registry's load_spec: [<name>] spec, and
    [filter] <name>_spec as the filter's belief; a disabled section gives no spec."""
    from irsfusion.sensors.baro import load_baro_spec
    from irsfusion.sensors.gps import load_gps_spec
    from irsfusion.specs import Specs

    p, _ = _write(tmp_path, "flight", '\n[gps]\nspec = "gps_sps"\n\n[filter]\ngps_spec = "gps_sbas"\n')
    sp = Specs.from_scenario(load_scenario(p))
    assert sp.gps == load_gps_spec("gps_sps") and sp.filter_gps == load_gps_spec("gps_sbas")
    assert sp.baro is None and sp.filter_baro is None
    p.write_text(p.read_text().replace("[filter]", '[baro]\nspec = "baro_adc"\n\n[filter]'))
    sp = Specs.from_scenario(load_scenario(p))
    assert sp.baro == sp.filter_baro == load_baro_spec("baro_adc")
    assert set(registry.sensor_specs(load_scenario(p))) == {"gps", "baro"}


def test_one_simulate_hook_gives_every_table():
    """The registry's one simulator hook: GPS and baro give {name: table} on their legacy
    streams, tight GNSS nothing without [gnss]; SimData keeps them by name, sim.gps / sim.baro
    read them, and sim.replace(gps=...) replaces the GPS table only."""
    from irsfusion.simulate import simulate

    sc = load_scenario("mag_taxi")
    sim = simulate(sc)
    assert list(sim.sensors) == ["gps", "baro", "mag"] and sim.gps is sim.sensors["gps"]
    assert sim.tables == sim.sensors and sim.gnss is None and sim.gnss_clock is None
    hooks = {k for k, s in registry.sensors().items() if s.simulate is not None}
    assert {"gps", "baro", "gnss"} <= hooks and not hasattr(registry.Sensor, "sim_fields")
    assert registry.sensor("gnss").simulate(sc, sim.specs, sim.truth, None) == {}
    fewer = sim.replace(gps=sim.gps.iloc[:10])
    assert len(fewer.gps) == 10 and fewer.baro is sim.baro and len(sim.gps) > 10
    off = simulate(load_scenario("car"))
    assert off.baro is None and "baro" not in off.sensors
