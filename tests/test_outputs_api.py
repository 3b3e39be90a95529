"""Output tables (pyarrow CSV at round-trip precision, Parquet), the innovation vocabulary, the
progress reporting and the Python API, on the 8-minute `short` flight and the demo log."""

import io
import json

import numpy as np
import pandas as pd
import pytest

import irsfusion
from irsfusion import outputs, progress, tablefile
from irsfusion.columns import INNOVATION_COLUMNS, INNOVATION_COMPONENTS
from irsfusion.pipeline import compare_frames, run_compare
from irsfusion.report.data import load_run
from irsfusion.scenario import load_scenario
from irsfusion.simulate import simulate


@pytest.fixture(scope="module")
def short_compare():
    return run_compare(load_scenario("short"), seed=3)


@pytest.fixture(scope="module")
def written(short_compare, tmp_path_factory):
    """The compare tables at the IMU rate, written as CSV and as Parquet."""
    frames = compare_frames(short_compare, 1)
    d = tmp_path_factory.mktemp("written")
    outputs.write_outputs(d / "csv", frames, short_compare.summary, fmt="csv")
    outputs.write_outputs(d / "parquet", frames, short_compare.summary, fmt="parquet")
    return frames, d


def _frame(f):
    return f.build(f.rows) if isinstance(f, outputs.LazyTable) else f


def test_csv_and_parquet_round_trip_every_float(written):
    frames, d = written
    for name, f in frames.items():
        df = _frame(f)
        tablefile.check_round_trip(d / "csv" / f"{name}.csv", df)
        tablefile.check_round_trip(d / "parquet" / f"{name}.parquet", df)


def test_csv_and_parquet_load_to_equal_dataframes(written):
    frames, d = written
    for name in frames:
        a = pd.read_csv(d / "csv" / f"{name}.csv")
        b = pd.read_parquet(d / "parquet" / f"{name}.parquet")
        assert list(a.columns) == list(b.columns)
        pd.testing.assert_frame_equal(a, b, check_exact=True, check_dtype=False)
    ra, rb = load_run(d / "csv"), load_run(d / "parquet")  # the report reads either
    for k in ("truth", "free", "aided", "innovations", "health", "gps", "baro"):
        pd.testing.assert_frame_equal(getattr(ra, k), getattr(rb, k), check_exact=True)


def test_csv_round_trip_detects_a_lost_digit(tmp_path):
    df = pd.DataFrame({"x": [0.1 + 0.2, 1 / 3]})
    p = tmp_path / "x.csv"
    p.write_text("x\n0.3\n0.3333333333333333\n")  # 0.1 + 0.2 is 0.30000000000000004
    with pytest.raises(AssertionError, match="column x differs at row 0"):
        tablefile.check_round_trip(p, df)


def test_innovations_have_named_unit_columns(short_compare, written):
    raw = short_compare.aided.innovations
    _, d = written
    inn = pd.read_csv(d / "csv" / "innovations.csv")
    assert tuple(inn.columns) == INNOVATION_COLUMNS
    assert not any(c.startswith("y") or c.startswith("sd_y") for c in inn.columns)
    present = set(raw.sensor)
    assert {"gps_pos", "gps_vel", "baro"} <= present  # the short flight's sensors (no ZUPT/NHC)
    for sensor, comps in INNOVATION_COMPONENTS.items():
        sel = (raw.sensor == sensor).to_numpy()
        if sensor not in present:  # a registered measurement this run did not use: empty columns
            assert inn[[f"innov_{c}" for c in comps]].isna().all().all()
            continue
        for j, c in enumerate(comps):
            np.testing.assert_array_equal(inn[f"innov_{c}"].to_numpy()[sel], raw[f"y{j}"].to_numpy()[sel])
            np.testing.assert_array_equal(inn[f"sd_innov_{c}"].to_numpy()[sel], raw[f"sd_y{j}"].to_numpy()[sel])
        others = [f"innov_{c}" for s, cc in INNOVATION_COMPONENTS.items() if s != sensor for c in cc]
        assert inn.loc[sel, others].isna().all().all()


# ---- progress ---------------------------------------------------------------------------------


class _Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_progress_plain_lines_are_rate_limited_with_rate_and_eta():
    buf = io.StringIO()  # not a terminal
    p = progress.Progress(stream=buf, interval_s=3600.0)
    p.phase("loading")
    with p.bar(1000, "runs", unit="run") as bar:
        for i in range(1000):
            bar(i + 1, 1000)
    lines = buf.getvalue().splitlines()
    assert lines[0].endswith("] loading")
    assert "\r" not in buf.getvalue()
    bars = lines[1:]
    assert 1 <= len(bars) <= 3, bars  # first, (maybe one more), last: not 1000 lines
    assert "1000/1000" in bars[-1] and "100%" in bars[-1] and "run/s" in bars[-1]


def test_progress_quiet_prints_nothing(monkeypatch):
    buf = io.StringIO()
    monkeypatch.setattr(progress, "kernels_cached", lambda modules=(): False)
    p = progress.Progress(quiet=True, stream=buf)
    p.compile_notice()
    p.phase("x")
    with p.bar(10, "y") as bar:
        bar(10)
    assert buf.getvalue() == ""


def test_compile_notice_only_on_a_cold_cache(monkeypatch):
    buf = io.StringIO()
    p = progress.Progress(stream=buf)
    monkeypatch.setattr(progress, "kernels_cached", lambda modules=(): True)
    p.compile_notice()
    assert buf.getvalue() == ""
    monkeypatch.setattr(progress, "kernels_cached", lambda modules=(): False)
    p.compile_notice()
    assert progress.COMPILE_NOTICE in buf.getvalue() and "compiling numba kernels" in buf.getvalue()


def test_compile_estimate_stretches_the_cpu_time_by_the_load(monkeypatch):
    """The notice's wall estimate: 30 s of CPU with a core free (load 0.5 or 1 on 2 cores) is
    30 s; at load 3 a new process gets 2 / 4 of a core (60 s), at load 9 2 / 10 (150 s, printed
    in minutes); no load average (Windows): nothing added to the notice."""
    import os

    assert progress.compile_estimate(load=0.5, cores=2, cpu_s=30.0) == "; now about 30 s wall (load average 0.5 on 2 cores)"
    assert progress.compile_estimate(load=1.0, cores=2, cpu_s=30.0).startswith("; now about 30 s wall")
    assert progress.compile_estimate(load=3.0, cores=2, cpu_s=30.0).startswith("; now about 60 s wall")
    assert progress.compile_estimate(load=9.0, cores=2, cpu_s=30.0).startswith("; now about 2 min wall")

    def no_load():
        raise OSError("no load average")

    monkeypatch.setattr(os, "getloadavg", no_load)
    assert progress.compile_estimate() == ""


def test_kernels_cached_sees_the_numba_index(tmp_path, monkeypatch):
    """After the kernels ran in this process their index files exist (in the cache folder of
    irsfusion.jitcache); an empty cache folder elsewhere reads as cold."""
    from irsfusion import strapdown  # noqa: F401  (compiled by the fixtures above or earlier tests)

    run_compare(load_scenario("short"), seed=1)
    assert progress.kernels_cached()
    monkeypatch.setattr(progress, "_cache_dirs", lambda: [tmp_path / "__pycache__"])
    assert not progress.kernels_cached()


@pytest.fixture(scope="module")
def demo_logs(tmp_path_factory):
    from irsfusion.recorded import write_sim_logs

    folder = tmp_path_factory.mktemp("demo_logs")
    sim = simulate(load_scenario("log_demo"))
    write_sim_logs(sim, folder, axes=("y", "x", "-z"), kfgins=False)
    (folder / "run.toml").write_text(
        '[logs]\nimu = "imu.csv"\ngps = "gps.csv"\nbaro = "baro.csv"\ntruth = "truth.csv"\n'
        '[imu]\nspec = "navigation"\naxes = ["y", "x", "-z"]\n[gps]\nspec = "gps_sps"\nlever_arm_m = [2.0, 0.0, -1.5]\n'
        '[baro]\nspec = "baro_adc"\n[initial]\nalignment = "auto"\n[filter]\nerror_model = "psi"\ncov_interval_s = 1.0\n')
    return folder


def test_redirected_run_writes_progress_lines_with_eta(demo_logs, tmp_path, capsys, monkeypatch):
    from irsfusion.cli import main

    monkeypatch.setattr(progress, "PLAIN_INTERVAL_S", 0.0)  # every chunk a line
    assert main(["run", str(demo_logs / "run.toml"), "--out", str(tmp_path / "o"), "--chunk-rows", "10000"]) == 0
    err = capsys.readouterr().err  # capsys: not a terminal
    assert "loading and checking the logs" in err and "initialization and alignment" in err
    bar = [line for line in err.splitlines() if line.startswith("IMU log")]
    assert len(bar) >= 3 and "<" in bar[1] and "s of log/s" in bar[1]  # elapsed<ETA and the rate
    assert "100%" in bar[-1]
    assert any(line.startswith("writing CSV") for line in err.splitlines())
    assert main(["run", str(demo_logs / "run.toml"), "--out", str(tmp_path / "q"), "--quiet"]) == 0
    assert capsys.readouterr().err == ""


# ---- the Python API ---------------------------------------------------------------------------


def test_api_compare_tables_are_the_csv_tables(tmp_path):
    from irsfusion.cli import main

    res = irsfusion.compare("short", seed=5)
    assert main(["compare", "short", "--seed", "5", "--out", str(tmp_path), "--quiet"]) == 0
    for name, df in res.tables.items():
        back = pd.read_csv(tmp_path / f"{name}.csv")
        assert list(back.columns) == list(df.columns), name
        np.testing.assert_array_equal(back.select_dtypes("number").to_numpy(float),
                                      df[back.select_dtypes("number").columns].to_numpy(float))
    cli_summary = json.loads((tmp_path / "summary.json").read_text())
    assert cli_summary["aided"] == json.loads(json.dumps(res.summary["aided"]))
    paths = irsfusion.report_pdf(res, tmp_path / "api" / "r.pdf")  # a Result: written to r_run/ first
    assert (tmp_path / "api" / "r.pdf") in paths and (tmp_path / "api" / "r_run" / "aided.csv").is_file()
    assert (tmp_path / "api" / "r.pdf").read_bytes().startswith(b"%PDF")


def test_api_free_and_aided_share_one_realization():
    sim = irsfusion.simulate_scenario("short", seed=5)
    free, aided = irsfusion.free_inertial(sim), irsfusion.aided(sim)
    both = irsfusion.compare("short", seed=5)
    pd.testing.assert_frame_equal(free.free, both.free)
    pd.testing.assert_frame_equal(aided.aided, both.aided)
    pd.testing.assert_frame_equal(aided.innovations, both.innovations)
    assert set(sim.tables) == {"truth", "imu", "imu_ideal", "gps", "baro"}
    with pytest.raises(AttributeError, match="no table or attribute 'nope'"):
        sim.nope


def test_api_scenario_from_a_dict_equals_the_file():
    import tomllib

    from irsfusion import resources
    from irsfusion.config import ConfigError

    path = resources.bundled_file("scenarios", "short")
    data = tomllib.loads(path.read_text())
    a, b = irsfusion.load_scenario(data), irsfusion.load_scenario("short")
    assert a.replace(path=None) == b.replace(path=None)
    data["imu"]["rate_hz"] = "fast"
    with pytest.raises(ConfigError, match=r"<mapping>: imu.rate_hz: expected a number"):
        irsfusion.load_scenario(data)


def test_api_run_logs_from_dataframes_equals_files(demo_logs):
    from_files = irsfusion.run_logs(demo_logs / "run.toml")
    frames = {k: pd.read_csv(demo_logs / f"{k}.csv") for k in ("imu", "gps", "baro", "truth")}
    from_frames = irsfusion.run_logs(demo_logs / "run.toml", **frames)
    for name in ("free", "aided", "innovations"):
        pd.testing.assert_frame_equal(from_files.tables[name], from_frames.tables[name], check_exact=True)
    assert from_files.summary["aided"] == from_frames.summary["aided"]
    bad = frames["imu"].rename(columns={"dv_x_mps": "dvx"})
    from irsfusion.logs import LogError

    with pytest.raises(LogError, match="dv_x_mps"):
        irsfusion.run_logs(demo_logs / "run.toml", imu=bad)


def test_api_all_is_documented():
    for name in irsfusion.__all__:
        if name == "__version__":
            continue
        obj = getattr(irsfusion, name)
        assert obj.__doc__ and len(obj.__doc__.split()) > 8, name
