"""specs.Specs holds the sensors' specs by name (issue 24): every registry sensor with a spec
reader (``Sensor.load_spec``) gets its simulating spec and the filter's belief in
``Specs.sensors``, read by :meth:`Specs.spec` / :meth:`Specs.belief`; ``gps`` / ``baro`` /
``filter_gps`` / ``filter_baro`` are read-only accessors of the same values.

GIVEN a sensor declared outside the package with a spec reader (a radar altimeter, ``[radalt]
spec``, ``[filter.radalt] spec`` its belief) WHEN it joins the registry for a scope
(``registry.extended``) THEN Specs.from_scenario holds its spec and belief with no edit of
specs.py, the GPS and baro specs unchanged, summary.json's ``specs`` lists it after them, its
simulated readings come at its spec's rate, and a bad spec is a ConfigError naming the file and
the key (the rate above the IMU rate or giving no sample in the flight, a reader that does not
return a spec, an unknown preset) -- outside the scope nothing of it is seen.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest

from irsfusion.config import ConfigError, where
from irsfusion.measurements import registry
from irsfusion.measurements.registry import Sensor, filter_section
from irsfusion.scenario import load_scenario
from irsfusion.sensors.baro import load_baro_spec
from irsfusion.sensors.gps import load_gps_spec
from irsfusion.specs import Specs

FLIGHT = ('name = "x"\n[initial]\nlat_deg = 1.0\nlon_deg = 2.0\nalt_m = 100.0\nyaw_deg = 0.0\n'
          '[[segment]]\nkind = "hold"\nduration_s = 10.0\ntransition_s = 1.0\n'
          '[gps]\nspec = "gps_sps"\n[baro]\nspec = "baro_adc"\n')


@dataclasses.dataclass(frozen=True)
class RadaltSpec:
    """A radar altimeter's datasheet: output rate and white range noise."""

    name: str
    rate_hz: float
    sd_m: float
    source: str = "test preset"


PRESETS = {"ra_5hz": RadaltSpec("ra_5hz", 5.0, 0.3), "ra_20hz": RadaltSpec("ra_20hz", 20.0, 0.1),
           "ra_fast": RadaltSpec("ra_fast", 1.0e6, 0.1), "ra_slow": RadaltSpec("ra_slow", 0.01, 1.0),
           "not_a_spec": {"rate_hz": 5.0}}


def load_spec(name, folder, key):
    if name not in PRESETS:
        raise ConfigError(f"{where(folder, *key.rsplit('.', 1))}: no radar altimeter preset {name!r}")
    return PRESETS[name]


@dataclasses.dataclass(frozen=True)
class RadaltSection:
    spec: str = "ra_5hz"
    enabled: bool = True


@dataclasses.dataclass(frozen=True)
class RadaltFilter:
    enabled: bool = False
    spec: str = ""  # the filter's belief ("": the simulating spec)


def epochs(sec, size, dt):
    """Readings every 1/rate_hz of the spec, the first 1/rate_hz after the start."""
    step = max(1, int(round(1.0 / (load_spec(sec.spec, None, "radalt.spec").rate_hz * dt))))
    return np.arange(step, size, step)


def draw(sec, m, rng):
    return load_spec(sec.spec, None, "radalt.spec").sd_m * rng.standard_normal(m)


def readings(sec, sc, truth, idx, draws):
    return pd.DataFrame({"t_s": truth.t[idx], "alt_m": truth.alt[idx] + draws})


RADALT = Sensor(name="radalt", kind="table", for_chunk=lambda setup, t, table: [],
                enabled=lambda cfg: filter_section(cfg, "radalt").enabled, key="filter.radalt.enabled",
                config=RadaltFilter, section=RadaltSection, epochs=epochs, draw=draw, readings=readings,
                columns=("t_s", "alt_m"), load_spec=load_spec)


def _scenario(tmp_path, extra=""):
    p = tmp_path / "sc.toml"
    p.write_text(FLIGHT + extra)
    return p


def test_specs_hold_the_spec_readers_specs_by_name(tmp_path):
    """The fields are the IMU's and one mapping; gps / baro / filter_gps / filter_baro read it
    and cannot be assigned; a disabled section gives None, and Specs.same believes the truth."""
    p = _scenario(tmp_path, '[filter]\ngps_spec = "gps_sbas"\n')
    sp = Specs.from_scenario(load_scenario(p))
    assert [f.name for f in dataclasses.fields(Specs)] == ["imu", "filter_imu", "sensors"]
    assert [n for n, _, _ in sp.sensors] == ["gps", "baro"]
    assert sp.gps is sp.spec("gps") and sp.gps == load_gps_spec("gps_sps")
    assert sp.filter_gps is sp.belief("gps") and sp.filter_gps == load_gps_spec("gps_sbas")
    assert sp.baro == sp.filter_baro == load_baro_spec("baro_adc")
    assert sp.spec("radalt") is None and sp.belief("radalt") is None
    with pytest.raises(AttributeError):
        sp.gps = None
    with pytest.raises(dataclasses.FrozenInstanceError):
        sp.sensors = ()
    assert list(sp.summary()) == ["imu", "filter_imu", "gps", "baro"]
    same = Specs.same(sp.imu, sp.gps)
    assert same.filter_gps is same.gps is sp.gps and same.baro is None and same.filter_imu is sp.imu
    with pytest.raises(ValueError, match="distinct"):
        Specs(sp.imu, sp.imu, (("gps", None, None), ("gps", None, None)))


def test_a_users_sensor_with_a_spec_reader_needs_no_specs_edit(tmp_path):
    p = _scenario(tmp_path, '[radalt]\nspec = "ra_20hz"\n[filter.radalt]\nspec = "ra_5hz"\n')
    (tmp_path / "plain").mkdir()
    plain = Specs.from_scenario(load_scenario(_scenario(tmp_path / "plain")))
    with registry.extended([RADALT]):
        sc = load_scenario(p)
        sp = Specs.from_scenario(sc)
        assert [n for n, _, _ in sp.sensors] == ["gps", "baro", "radalt"]
        assert sp.spec("radalt") is PRESETS["ra_20hz"] and sp.belief("radalt") is PRESETS["ra_5hz"]
        assert (sp.gps, sp.baro, sp.filter_gps, sp.filter_baro) == (plain.gps, plain.baro, plain.gps, plain.baro)
        assert list(sp.summary()) == ["imu", "filter_imu", "gps", "baro", "radalt"]
        assert sp.summary()["radalt"] == {"name": "ra_20hz", "rate_hz": 20.0, "sd_m": 0.1, "source": "test preset"}
        from irsfusion.simulate import simulate

        sim = simulate(sc, specs=sp)
        ra = sim.sensors["radalt"]
        # epochs k / 20 Hz, k = 1.. inside the flight on the IMU grid: floor(T * 20) - (a last one
        # at exactly T is not a sample: arange stops before the grid's size)
        n_t = len(sim.truth.t)
        assert len(ra) == len(np.arange(int(round(1 / (20.0 * sim.truth.dt))), n_t, int(round(1 / (20.0 * sim.truth.dt)))))
        assert np.allclose(np.diff(ra.t_s), 1 / 20.0, atol=1e-9)
        # no [filter.radalt] spec: the filter believes the simulating spec
        sp2 = Specs.from_scenario(load_scenario(_scenario(tmp_path, '[radalt]\nspec = "ra_20hz"\n')))
        assert sp2.belief("radalt") is sp2.spec("radalt") is PRESETS["ra_20hz"]
    assert [n for n, _, _ in Specs.from_scenario(load_scenario(_scenario(tmp_path))).sensors] == ["gps", "baro"]


@pytest.mark.parametrize("extra, match", [
    ('[radalt]\nspec = "ra_fast"\n', r"sc\.toml: radalt\.spec: ra_fast rate_hz = 1e\+06 Hz is above the IMU rate"),
    ('[radalt]\nspec = "ra_slow"\n', r"sc\.toml: radalt\.spec: ra_slow rate_hz = 0\.01 Hz gives no sample in the 10 s flight"),
    ('[radalt]\nspec = "not_a_spec"\n', r"sc\.toml: radalt\.spec: radalt's load_spec gave \{'rate_hz': 5\.0\}, not a spec"),
    ('[radalt]\nspec = "nosuch"\n', r"sc\.toml: radalt\.spec: no radar altimeter preset 'nosuch'"),
])
def test_a_bad_user_spec_names_the_file_and_the_key(tmp_path, extra, match):
    with registry.extended([RADALT]), pytest.raises(ConfigError, match=match):
        load_scenario(_scenario(tmp_path, extra))


def test_a_bad_belief_names_its_key(tmp_path):
    p = _scenario(tmp_path, '[radalt]\nspec = "ra_5hz"\n[filter.radalt]\nspec = "not_a_spec"\n')
    with registry.extended([RADALT]):
        sc = load_scenario(p)  # the belief is read where the specs are resolved
        with pytest.raises(ConfigError, match=r"sc\.toml: filter\.radalt\.spec: radalt's load_spec gave"):
            Specs.from_scenario(sc)


def test_a_users_check_section_runs_at_load(tmp_path):
    seen = []

    def check(sc, sec, spec, total):
        seen.append((sec.spec, spec.name, total))
        raise ConfigError(f"{where(sc.path, 'radalt', 'spec')}: refused by the sensor's check")

    with registry.extended([dataclasses.replace(RADALT, check_section=check)]):
        with pytest.raises(ConfigError, match=r"sc\.toml: radalt\.spec: refused by the sensor's check"):
            load_scenario(_scenario(tmp_path, '[radalt]\nspec = "ra_5hz"\n'))
    assert seen and seen[0][:2] == ("ra_5hz", "ra_5hz") and seen[0][2] == 10.0  # the 10-s hold


@pytest.mark.parametrize("change, match", [
    (dict(section=None, epochs=None, draw=None, readings=None), r"load_spec needs a section with a field spec"),
    (dict(load_spec=None, check_section=lambda *a: None), r"check_section without load_spec"),
    (dict(load_spec="ra_5hz"), r"load_spec must be a callable"),
    (dict(domain_key="radalt_spec"), r"domain_key is only for the package's compiled sensors"),
])
def test_bad_spec_reader_declarations(change, match):
    with pytest.raises(ConfigError, match=match):
        registry.check_declaration(dataclasses.replace(RADALT, **change))
