"""The run file's [gps] / [baro] / [odometer] tables read through the sensor declarations
(``Sensor.run_section``, ``run_needs_log``; recorded.runfile._run_sections), issue 24.

GIVEN a run file WHEN a table holds a bad key or value THEN the ConfigError names the file and
the key, with the messages of the hand-written reader it replaced (a table without its log:
``a [baro] table without [logs] baro (the baro log)``). WHEN a registry sensor declares a
run-file table (a package line; a user's declaration may not) THEN the run file accepts it as a
top-level table, reads it with its log into ``RunFile.sections`` and its spec into
``RunFile.sensor_specs``, and refuses it without its log -- no edit of runfile.py.
"""

from __future__ import annotations

import dataclasses
import re

import pytest

from irsfusion.config import ConfigError
from irsfusion.measurements import registry
from irsfusion.recorded import runfile
from irsfusion.recorded.runfile import load_runfile

BASE = ('[logs]\nimu = "imu.csv"\ngps = "gps.csv"\n{logs}\n[imu]\nspec = "tactical"\n'
        '[initial]\nalignment = "auto"\n{extra}\n')


def _write(tmp_path, logs="", extra=""):
    for f in ("imu.csv", "gps.csv", "baro.csv", "odometer.csv", "radalt.csv"):
        (tmp_path / f).write_text("t_s\n")  # loading a run file checks the files exist, reads none
    p = tmp_path / "run.toml"
    p.write_text(BASE.format(logs=logs, extra=extra))
    return p


def test_the_tables_are_the_declarations():
    assert registry.sensor("gps").run_section is runfile.GpsSection and not registry.sensor("gps").run_needs_log
    assert registry.sensor("baro").run_section is runfile.BaroSection and registry.sensor("baro").run_needs_log
    assert registry.sensor("odometer").run_section is runfile.OdometerSection
    assert [n for n, s in registry.sensors().items() if s.run_section is not None] == ["gps", "baro", "odometer"]


def test_a_run_file_reads_its_tables(tmp_path):
    rf = load_runfile(_write(tmp_path, 'baro = "baro.csv"', '[gps]\nlever_arm_m = [1.0, 0.0, -0.5]\nsd = "spec"\n'
                                                           '[baro]\ntime_offset_s = 0.25\n'))
    assert rf.gps == runfile.GpsSection(lever_arm_m=(1.0, 0.0, -0.5), sd="spec") and rf.section("gps") is rf.gps
    assert rf.baro == runfile.BaroSection(time_offset_s=0.25) and rf.odometer is None
    assert rf.gps_spec.name == "gps_sps" and rf.baro_spec.name == "baro_adc" and rf.sections == rf.sensor_specs == ()
    rf = load_runfile(_write(tmp_path))  # no [gps]: its defaults (its log is required); no baro log: no [baro]
    assert rf.gps == runfile.GpsSection() and rf.baro is None and rf.baro_spec is None


@pytest.mark.parametrize("logs, extra, match", [
    ("", '[gps]\nsd = "x"\n', "run.toml: gps: sd: expected one of 'auto', 'log', 'spec', got 'x'"),
    ("", '[gps]\nbogus = 1\n', "run.toml: gps.bogus: unknown key"),
    ("", '[gps]\nmax_sd_m = -1.0\n', "run.toml: gps: max_sd_m must be a finite number > 0"),
    ("", '[gps]\nspec = "nosuch"\n', "run.toml: gps.spec: no file or preset 'nosuch'"),
    ('baro = "baro.csv"', '[baro]\nspce = "baro_adc"\n', "run.toml: baro.spce: unknown key"),
    ('baro = "baro.csv"', '[baro]\nspec = "nosuch"\n', "run.toml: baro.spec: no file or preset 'nosuch'"),
    ("", '[baro]\nspec = "baro_adc"\n', "run.toml: baro: a [baro] table without [logs] baro (the baro log)"),
    ("", '[odometer]\ntime_offset_s = 0.1\n',
     "run.toml: odometer: an [odometer] table without [logs] odometer (the odometer log)"),
    ('odometer = "odometer.csv"', '[odometer]\ntime_offset_s = nan\n', "run.toml: odometer.time_offset_s: must be finite, got nan"),
    ("", '[radalt]\nspec = "x"\n', "run.toml: radalt: unknown key (known: " + ", ".join(runfile._TOP_KEYS) + ")"),
])
def test_bad_tables_name_the_file_and_the_key(tmp_path, logs, extra, match):
    with pytest.raises(ConfigError, match=re.escape(match)):
        load_runfile(_write(tmp_path, logs, extra))


@dataclasses.dataclass(frozen=True)
class RadaltRun:
    spec: str = "baro_adc"  # read by the baro's spec reader: only what a spec reader returns matters here
    time_offset_s: float = 0.0


def test_a_new_sensors_run_table_needs_no_runfile_edit(tmp_path):
    """A package line declaring run_section (set here as catalog.SENSORS would: past the user
    checks, which refuse run_section) is read like [baro]."""
    from irsfusion.measurements.baro_sensor import _load_spec

    line = dataclasses.replace(registry.sensor("odometer"), name="radalt", run_section=RadaltRun,
                               load_spec=_load_spec, section=None, epochs=None, draw=None, readings=None)
    with pytest.raises(ConfigError, match="run_section is only for the package's compiled sensors"):
        registry.check_declaration(line)
    tok = registry._EXTENSION.set(registry._EXTENSION.get() + (line,))
    try:
        rf = load_runfile(_write(tmp_path, 'radalt = "radalt.csv"', '[radalt]\ntime_offset_s = 0.5\n'))
        assert rf.sections == (("radalt", RadaltRun(time_offset_s=0.5)),) and rf.section("radalt") is rf.sections[0][1]
        assert [n for n, _ in rf.sensor_specs] == ["radalt"] and rf.sensor_specs[0][1].name == "baro_adc"
        assert rf.gps == runfile.GpsSection() and rf.baro is None  # the fixed tables unchanged
        with pytest.raises(ConfigError, match=re.escape("run.toml: radalt: a [radalt] table without [logs] radalt")):
            load_runfile(_write(tmp_path, "", '[radalt]\ntime_offset_s = 0.5\n'))
        with pytest.raises(ConfigError, match=re.escape("run.toml: radalt.bogus: unknown key")):
            load_runfile(_write(tmp_path, 'radalt = "radalt.csv"', '[radalt]\nbogus = 1\n'))
    finally:
        registry._EXTENSION.reset(tok)
