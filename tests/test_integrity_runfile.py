"""Faults on recorded logs from a run file (issue 29, recorded.integrity): ``[logs] ubx``,
``[tight]``, ``[integrity]`` and ``[[faults]]`` (the keys of a scenario's ``[[gnss_fault]]``).
GIVEN bad tables, THEN ConfigError names the file and the key or the row; GIVEN
examples/rtkexplorer_walk0827_ramp.toml (the real walk, a 1 m/s ramp on G10 from 30 s, GPS +
Galileo with the ISB and range-bias states, 38 dB-Hz), WHEN run as ``irsfusion run`` runs it,
THEN integrity.csv and summary.json's block give the figure of benchmarks/integrity_walk.py
--config ge_rb_isb (G10 excluded 3.49 s into the ramp by the innovation test, no alert, the
errors inside the levels). The walk test is skipped when the shared data is absent."""

from __future__ import annotations

import pytest

from _repo import repo_root, shared_folder
from irsfusion.config import ConfigError

RAMP = repo_root() / "examples" / "rtkexplorer_walk0827_ramp.toml"
DATA = shared_folder() / "data" / "rtkexplorer_walk0827"
CUT_S = 50.0  # the real walk's seconds after the navigation start the ramp test runs


def _runfile(tmp_path, extra: str, ubx=True):
    """A minimal csv run file (the logs only need to exist: the tables are checked at load)."""
    for n in ("imu.csv", "gps.csv", "raw.ubx"):
        (tmp_path / n).write_text("x\n")
    p = tmp_path / "run.toml"
    p.write_text('[logs]\nimu = "imu.csv"\ngps = "gps.csv"\n' + ('ubx = "raw.ubx"\n' if ubx else "")
                 + '[imu]\nspec = "tactical"\n' + extra)
    return p


FAULT = '[[faults]]\nkind = "ramp"\nsat = "G10"\nstart_s = 30.0\nrate_mps = 1.0\n'


@pytest.mark.parametrize("extra, ubx, match", [
    ('[integrity]\nphase = "npa"\n' + FAULT + '[[faults]]\nkind = "drift"\nstart_s = 1.0\n', True,
     r"run\.toml: faults\[1\]: kind: one of step, ramp"),
    ('[integrity]\n' + FAULT.replace("rate_mps", "magnitude"), True, r"run\.toml: faults\[0\]\.magnitude: unknown key"),
    ('[integrity]\n[[faults]]\nkind = "ramp"\nstart_s = 3.0\nrate_mps = 1.0\n', True, r"faults\[0\]: kind = 'ramp' needs sat"),
    ('[integrity]\n[[faults]]\nkind = "step"\nsat = "G10"\nstart_s = -1.0\nsize_m = 5.0\n', True,
     r"faults\[0\]: start_s >= 0"),
    (FAULT, True, r"run\.toml: faults: \[\[faults\]\] are for the integrity monitor"),
    ('[integrity]\nphase = "cat_iii"\n', True, r"run\.toml: integrity: phase: unknown phase"),
    ('[integrity]\n', False, r"run\.toml: integrity: needs \[logs\] ubx"),
    ('[tight]\nsystems = ["R"]\n[integrity]\n', True, r"run\.toml: tight: systems"),
    ('[integrity]\n[faults]\nkind = "ramp"\n', True, r"run\.toml: faults: expected \[\[faults\]\] tables"),
])
def test_bad_integrity_tables_name_the_file_and_the_row(tmp_path, extra, ubx, match):
    from irsfusion.recorded import load_runfile

    with pytest.raises(ConfigError, match=match):
        load_runfile(_runfile(tmp_path, extra, ubx))


def test_tables_parsed_into_the_monitor_settings(tmp_path):
    from irsfusion.gnss.faults import GnssFault
    from irsfusion.recorded import load_runfile

    rf = load_runfile(_runfile(tmp_path, '[tight]\ncn0_min_dbhz = 38.0\n[integrity]\nphase = "npa"\n' + FAULT))
    assert rf.ubx_path == tmp_path / "raw.ubx" and rf.tight.cn0_min_dbhz == 38.0 and rf.integrity.phase == "npa"
    assert rf.faults == (GnssFault("ramp", 30.0, "G10", rate_mps=1.0),)
    plain = load_runfile(_runfile(tmp_path, "", ubx=False))  # without the tables: nothing of the monitor
    assert plain.integrity is None and plain.faults == () and plain.ubx_path is None


@pytest.mark.skipif(not (DATA / "gnss_1730.ubx").is_file() or not (DATA / "imu_1730_sf.csv").is_file(),
                    reason=f"real log not present: {DATA} (set IRSFUSION_SHARED)")
def test_runfile_ramp_on_the_real_walk_reproduces_the_benchmark(monkeypatch, tmp_path):
    pytest.importorskip("pyubx2", reason="pyubx2 (irsfusion[gnss]) not installed")
    import dataclasses

    import numpy as np

    from irsfusion.recorded import load_runfile
    from irsfusion.recorded.monitor import raw_inputs, run_log_monitor

    from irsfusion.gnss import logtight
    from irsfusion.jitcache import kernel_array

    monkeypatch.setenv("IRSFUSION_SHARED", str(shared_folder()))
    rf = load_runfile(RAMP)
    inputs = raw_inputs(rf)
    # The walk cut to its first CUT_S = 50 s after the navigation start (of 125 s; issue 26, the
    # suite's time: the bank's K + 1 tight filters over the whole walk were most of this file's
    # CPU). The ramp starts at 30 s and the NPA time to alert is 10 s, so the window holds the
    # whole detection-and-exclusion decision and 16 s after it. The tight filters and the bank run
    # forward (an epoch's test and exclusion use the epochs up to it), so the cut run's rows are
    # the whole walk's first rows: checked once by hand (2026-12-24), the cut run's 200 rows of
    # integrity.csv equal the whole run's first 200 in every column but on the last row (the
    # cut's final epoch: its levels and errors within 7e-3 m / 7e-3 of ss_ratio), the same 13
    # satellites, the same exclusion event (G10 by the gate at the same epoch), 1 detection, 0 alerts.
    # CPU of the monitor: 50.6 s for the whole walk, 26.4 s for the cut (load 9-15).
    # What the cut drops is the error-inside-the-levels check over the walk's last 75 s with this
    # configuration; tests/test_integrity_walk.py keeps the whole walk (clean with GPS + Galileo
    # and the range-bias states, and the G10 ramp with GPS only).
    whole = logtight.prepare_log_tight

    def first_seconds(*a, **k):
        lt = whole(*a, **k)
        n = int(np.searchsorted(lt.T, lt.T[0] + CUT_S, side="right")) - 1  # T: n + 1 stamps, n increments
        return dataclasses.replace(lt, T=lt.T[:n + 1], th=kernel_array(lt.th[:n]), dv=kernel_array(lt.dv[:n]),
                                   dt=kernel_array(lt.dt[:n]), obs=lt.obs[lt.obs.t_s <= lt.T[n]].reset_index(drop=True))

    monkeypatch.setattr(logtight, "prepare_log_tight", first_seconds)
    df, s = run_log_monitor(rf, inputs=inputs)
    assert df.t_s.max() - s["tight"]["t_nav_start_s"] <= CUT_S + 1e-6
    t_ramp = s["tight"]["t_nav_start_s"] + 30.0
    assert [e["sat"] for e in s["exclusions"]] == ["G10"], s["first_events"]
    after = s["exclusions"][0]["t_s"] - t_ramp
    # benchmarks/integrity_walk.py --config ge_rb_isb --rates 1: +3.49 s; 4-Hz epochs, so the same epoch
    assert abs(after - 3.49) < 0.125 and s["exclusions"][0]["detector"] == "gate", after
    assert s["alerts"] == 0 and s["faults"][0]["excluded_sat"] == "G10"
    ok = df.h_err_m.notna().to_numpy()
    assert ok.sum() > 0.9 * len(df)
    assert np.all(df.h_err_m[ok] < df.hpl_m[ok]) and np.all(df.v_err_m[ok] < df.vpl_m[ok])
    # a fault on a satellite the log never tracks: the run file and the row named
    bad = dataclasses.replace(rf, faults=(dataclasses.replace(rf.faults[0], sat="G99"),))
    with pytest.raises(ConfigError, match=r"rtkexplorer_walk0827_ramp\.toml: \[\[faults\]\] 1: satellite 'G99'"):
        run_log_monitor(bad, inputs=inputs)
