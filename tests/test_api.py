"""The Python API at the level of the command line (issue 25): the CLI's run options as keywords,
arguments checked naming the argument, short reprs, tables indexed by time, Result.write refusing
what --out refuses, run_logs from DataFrames without a TOML file, progress through logging."""

import logging

import numpy as np
import pandas as pd
import pytest

import irsfusion as irs
from irsfusion.config import ConfigError
from irsfusion.outdir import OutDirError


@pytest.fixture(scope="module")
def sim():
    return irs.simulate_scenario("short", seed=4, quiet=True)


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    """The log_demo flight written as recorded logs with the run file of test_outputs_api."""
    from irsfusion.recorded import write_sim_logs
    from irsfusion.scenario import load_scenario
    from irsfusion.simulate import simulate

    folder = tmp_path_factory.mktemp("demo")
    write_sim_logs(simulate(load_scenario("log_demo")), folder, axes=("y", "x", "-z"), kfgins=False)
    (folder / "run.toml").write_text(
        '[logs]\nimu = "imu.csv"\ngps = "gps.csv"\nbaro = "baro.csv"\ntruth = "truth.csv"\n'
        '[imu]\nspec = "navigation"\naxes = ["y", "x", "-z"]\n[gps]\nspec = "gps_sps"\nlever_arm_m = [2.0, 0.0, -1.5]\n'
        '[baro]\nspec = "baro_adc"\n')
    return folder


def test_aided_smooth_equals_compare_smooth(sim):
    """irs.aided(sim, smooth=True) is compare --smooth's aided and smoothed tables, bit for bit
    (the same realization, the same code path)."""
    a = irs.aided(sim, smooth=True, quiet=True)
    c = irs.compare("short", seed=4, smooth=True, quiet=True)
    for name in ("aided", "smoothed", "smoothed_health"):
        pd.testing.assert_frame_equal(a[name], c[name], check_exact=True)
    assert a.summary["smoothed"] == c.summary["smoothed"]
    # RTS: the smoothed covariance never exceeds the forward one (P_s = P + C (P_s' - P') C^T with
    # P_s' <= P'; Rauch, Tung & Striebel 1965; Brown & Hwang 2012, Sec. 6.2); 1e-9 relative is
    # round-off. Inside the 60-s outage the future fixes shrink it clearly: at its middle below 0.8 of the forward sigma (measured ~0.5)
    for c in ("sd_north_m", "sd_east_m", "sd_down_m"):
        assert (a.smoothed[c] <= a.aided[c] * (1 + 1e-9)).all(), c
    mid = (a.aided.t_s - 360.0).abs().idxmin()
    assert a.smoothed.sd_north_m[mid] < 0.8 * a.aided.sd_north_m[mid]


def test_gps_outages_and_frame_as_keywords(sim):
    """gps_outages replaces the scenario's outages on the same draws: the fixes outside every
    window are those of the original simulation; frame='wander' runs the wander-azimuth filter."""
    a = irs.aided(sim, gps_outages="100:50", quiet=True)
    g0, g1 = sim.gps, a.raw.innovations
    assert a.summary["aided"]["gps_accepted"] + a.summary["aided"]["gps_rejected"] < len(g0) + 60
    resim = irs.simulate_scenario("short", seed=4, gps_outages=[(100.0, 50.0)], quiet=True)
    t = resim.gps.t_s
    assert not ((t >= 100.0) & (t < 150.0)).any() and ((t >= 330.0) & (t < 390.0)).any()  # the old one is gone
    kept = g0[g0.t_s.isin(t)]
    pd.testing.assert_frame_equal(kept.reset_index(drop=True), resim.gps[resim.gps.t_s.isin(g0.t_s)].reset_index(drop=True))
    assert len(g1)
    w = irs.aided(sim, frame="wander", quiet=True)
    assert w.summary["nav_frame"] == "wander" and "wander_angle_deg" in w.aided.columns


@pytest.mark.parametrize("call, exc, name", [
    (lambda: irs.load_scenario(123), TypeError, "source"),
    (lambda: irs.simulate_scenario("short", seed=-1), ValueError, "seed"),
    (lambda: irs.simulate_scenario("short", seed="x"), TypeError, "seed"),
    (lambda: irs.simulate_scenario("short", seed=1.0), TypeError, "seed"),
    (lambda: irs.monte_carlo("short", runs=2.5), TypeError, "runs"),
    (lambda: irs.monte_carlo("short", runs=0), ValueError, "runs"),
    (lambda: irs.compare("short", error_model="kappa"), ValueError, "error_model"),
    (lambda: irs.compare("short", frame="wandr"), ValueError, "frame"),
    (lambda: irs.compare("short", output_rate_hz=-1), ValueError, "output_rate_hz"),
    (lambda: irs.compare("short", smooth="yes"), TypeError, "smooth"),
    (lambda: irs.compare("short", gps_outages=5), TypeError, "gps_outages"),
    (lambda: irs.compare("short", gps_outages="0:600"), ValueError, "gps_outages"),
    (lambda: irs.run_logs(), TypeError, "imu_spec"),
    (lambda: irs.run_logs(42), TypeError, "runfile"),
])
def test_argument_errors_name_the_argument(call, exc, name):
    with pytest.raises(exc, match=rf"^{name}: "):
        call()


def test_did_you_mean_for_bundled_names():
    with pytest.raises(ConfigError, match=r"^scenario: no file or preset 'shrt'; did you mean 'short'\?"):
        irs.load_scenario("shrt")
    from irsfusion.config import resolve_named_file

    with pytest.raises(ConfigError, match=r"^--imu: no file or preset 'tacticl'; did you mean 'tactical'\?"):
        resolve_named_file("tacticl", "models", None, "--imu")


def test_repr_is_a_few_lines(sim):
    text = repr(sim)
    assert len(text.splitlines()) <= 4 and len(text) < 400, text  # was 17,020 characters
    assert "truth (24001 x" in text and "scenario='short'" in text
    a = irs.aided(sim, quiet=True)
    for obj in (sim.raw, a.raw, irs.load_scenario("short"), irs.load_scenario("transpolar"), a):
        assert len(repr(obj)) < 400 and len(repr(obj).splitlines()) <= 4, repr(obj)[:200]
    assert repr(irs.load_scenario("short")).startswith("Scenario('short': 480 s, 7 segments")


def test_tables_indexed_by_time(sim):
    df = sim.table("truth", time_index=True)
    assert df.index.name == "t_s" and "t_s" not in df.columns
    np.testing.assert_array_equal(df.index.to_numpy(), sim.truth.t_s.to_numpy())
    with pytest.raises(KeyError, match="'nope': no such table"):
        sim.table("nope")


def test_result_write_refuses_the_log_folder(demo, tmp_path):
    """Result.write refuses what --out refuses: the folder of the run's logs (whatever
    overwrite says), and a folder of the user's files without overwrite."""
    res = irs.run_logs(demo / "run.toml", quiet=True)
    with pytest.raises(ConfigError, match=r"out_dir .*holds the run's input"):
        res.write(demo)
    with pytest.raises(ConfigError, match=r"out_dir .*holds the run's input"):
        res.write(demo, overwrite=True)
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("mine")
    with pytest.raises(OutDirError, match="out_dir"):
        res.write(mine)
    paths = res.write(tmp_path / "out")
    assert (tmp_path / "out" / "aided.csv") in paths and (tmp_path / "out" / "summary.json").is_file()
    res.write(tmp_path / "out")  # its own files: written again
    assert (mine / "notes.txt").read_text() == "mine"


def test_run_logs_from_dataframes_without_a_run_file(demo, monkeypatch):
    """The logs as DataFrames and the specs as keywords (no TOML, no temporary file) give the
    run of the equivalent run file bit for bit."""
    import tempfile

    written = []
    real = tempfile.TemporaryDirectory

    def spy(*a, **kw):
        written.append(kw.get("prefix"))
        return real(*a, **kw)

    monkeypatch.setattr(tempfile, "TemporaryDirectory", spy)
    frames = {k: pd.read_csv(demo / f"{k}.csv") for k in ("imu", "gps", "baro", "truth")}
    cfg = {"imu": {"spec": "navigation", "axes": ["y", "x", "-z"]}, "gps": {"lever_arm_m": [2.0, 0.0, -1.5]}}
    mem = irs.run_logs(cfg, **frames, quiet=True)
    assert written == []  # no temporary folder, no CSV file
    files = irs.run_logs(demo / "run.toml", quiet=True)
    for name in ("free", "aided", "innovations", "truth"):
        pd.testing.assert_frame_equal(mem[name], files[name], check_exact=True)
    assert mem.summary["aided"] == files.summary["aided"]
    assert mem.summary["input"]["imu"]["file"] == "<imu DataFrame>"
    assert set(mem.inputs) == {"[imu] spec", "[gps] spec", "[baro] spec"}  # the logs are in memory: only the specs
    # keywords only (imu_spec, no run file): checked as files are, messages naming the DataFrame
    bad = frames["gps"].rename(columns={"lat_deg": "latitude"})
    from irsfusion.logs import LogError

    with pytest.raises(LogError, match=r"<gps DataFrame>: line 1 \(header\): missing column 'lat_deg'"):
        irs.run_logs(imu=frames["imu"], gps=bad, imu_spec="navigation", quiet=True)
    nan = frames["baro"].astype({"alt_m": object})
    nan.loc[5, "alt_m"] = "x"
    with pytest.raises(LogError, match=r"<baro DataFrame>: line 7, column 'alt_m': not a number: 'x'"):
        irs.run_logs(cfg, **{**frames, "baro": nan}, quiet=True)


def test_run_logs_keyword_options(demo):
    """gps_outages, smooth and aided=False as keywords (the options of irsfusion run)."""
    res = irs.run_logs(demo / "run.toml", gps_outages="100:30", smooth=True, quiet=True)
    assert len(res.summary["outages"]) == 1 and "smoothed" in res.tables
    free = irs.run_logs(demo / "run.toml", aided=False, quiet=True)
    assert "aided" not in free.tables and free.summary["aided"] is None


def test_a_cold_api_call_logs_compile_progress(sim, caplog, monkeypatch):
    """Through the API a cold call starts the compile heartbeat (issue 26: progress at least every
    10 s while numba compiles): its INFO lines on the irsfusion logger name the kernel being
    compiled. Forced cold (kernels_cached False), a 10-ms interval, and a kernel nobody compiled
    yet compiled after the call (0.1-1 s of typing and LLVM); the thread name is the test's own,
    so that a heartbeat another test left running does not stand in for this one."""
    from irsfusion import progress

    from _heartbeat import expected, fresh_kernel, group

    monkeypatch.setattr(progress, "kernels_cached", lambda modules=None: False)
    monkeypatch.setattr(progress, "HEARTBEAT_S", 0.01)
    monkeypatch.setattr(progress, "HEARTBEAT_THREAD", "irsfusion-compile-heartbeat-api-test")

    probe = fresh_kernel("api_heartbeat_probe")
    with caplog.at_level(logging.INFO, logger="irsfusion"):
        irs.aided(sim)
        assert probe(np.arange(4.0)) == expected(4)
        import time

        time.sleep(0.1)  # a tick after the compile ended reports it too
    msgs = [r.getMessage() for r in caplog.records if r.name == "irsfusion" and r.levelno == logging.INFO]
    assert any(m.startswith(f"compiling numba kernels: {group(probe)} (") for m in msgs), msgs


def test_progress_through_logging_and_quiet(sim, caplog, monkeypatch):
    """The phases go to the irsfusion logger at INFO, the compile notice at WARNING when the
    kernels are not cached (forced here); quiet=True silences both."""
    from irsfusion import progress

    monkeypatch.setattr(progress, "kernels_cached", lambda modules=None: False)
    with caplog.at_level(logging.INFO, logger="irsfusion"):
        irs.aided(sim)
    recs = [(r.levelno, r.getMessage()) for r in caplog.records if r.name == "irsfusion"]
    assert any(lv == logging.WARNING and m.startswith("compiling numba kernels") for lv, m in recs)
    assert any(lv == logging.INFO and m.startswith("aided (psi-angle") for lv, m in recs)
    caplog.clear()
    with caplog.at_level(logging.DEBUG, logger="irsfusion"):
        irs.aided(sim, quiet=True)
    assert [r for r in caplog.records if r.name == "irsfusion"] == []
    got = []
    irs.aided(sim, progress=got.append)
    assert got and got[0].startswith("aided (")
