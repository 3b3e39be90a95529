"""summary.json and aided.csv: one vocabulary for every command (irsfusion.summaries, frames).

GIVEN the real outputs of `irsfusion simulate`, `free`, `compare`, `montecarlo` and `run` (a short
flight, a two-run campaign, a recorded log written from a simulation) WHEN their summary.json is checked
against the JSON Schema of its kind shipped in the package THEN each carries its "kind" and
"schema_version" and follows its schema; a summary with a key missing, a wrong type or the wrong
kind is refused with the key path; compare and run write the same aided.csv columns.
"""

import copy
import json

import pandas as pd
import pytest

from irsfusion import recorded, summaries
from irsfusion.cli import main
from _repo import repo_root
from irsfusion.frames import AIDED_COLUMNS
from irsfusion.scenario import load_scenario
from irsfusion.simulate import simulate

RUN = """
[logs]
imu = "imu.csv"
gps = "gps.csv"
baro = "baro.csv"
{truth}
[imu]
spec = "navigation"
axes = ["y", "x", "-z"]
[gps]
spec = "gps_sps"
lever_arm_m = [2.0, 0.0, -1.5]
[baro]
spec = "baro_adc"
"""


@pytest.fixture(scope="module")
def outputs(tmp_path_factory):
    """Output directories of every command that writes a summary.json, by kind."""
    root = tmp_path_factory.mktemp("outs")
    out = {k: root / k for k in ("simulate", "free", "compare", "montecarlo", "run", "run_no_truth", "compare_smooth",
                                 "montecarlo_smooth", "run_smooth")}
    assert main(["simulate", "short", "--out", str(out["simulate"]), "--quiet"]) == 0
    assert main(["free", "short", "--out", str(out["free"]), "--quiet"]) == 0
    assert main(["compare", "short", "--out", str(out["compare"]), "--quiet", "--output-rate-hz", "1"]) == 0
    assert main(["montecarlo", "short", "--runs", "2", "--workers", "1", "--decimate-s", "10", "--out",
                 str(out["montecarlo"]), "--quiet"]) == 0
    assert main(["compare", "short", "--out", str(out["compare_smooth"]), "--quiet", "--output-rate-hz", "1", "--smooth"]) == 0
    assert main(["montecarlo", "short", "--runs", "2", "--workers", "1", "--decimate-s", "10", "--out",
                 str(out["montecarlo_smooth"]), "--quiet", "--smooth"]) == 0
    logs = root / "logs"
    sim = simulate(load_scenario(repo_root() / "scenarios" / "log_demo.toml"))
    recorded.write_sim_logs(sim, logs, axes=("y", "x", "-z"), kfgins=False)
    for name in ("imu", "gps", "baro", "truth"):  # the first 300 s: alignment hold and take-off
        df = pd.read_csv(logs / f"{name}.csv", dtype=float)
        df[df.t_s <= 300.0].to_csv(logs / f"{name}.csv", index=False)
    (logs / "t.toml").write_text(RUN.format(truth='truth = "truth.csv"'))
    (logs / "n.toml").write_text(RUN.format(truth=""))
    assert main(["run", str(logs / "t.toml"), "--out", str(out["run"]), "--gps-outages", "200:30"]) == 0
    assert main(["run", str(logs / "n.toml"), "--out", str(out["run_no_truth"])]) == 0
    assert main(["run", str(logs / "t.toml"), "--out", str(out["run_smooth"]), "--gps-outages", "200:30", "--smooth",
                 "--chunk-rows", "7000"]) == 0
    return out


def _summary(d):
    return json.loads((d / "summary.json").read_text())


@pytest.mark.parametrize("name, kind", [("simulate", "simulate"), ("free", "free"), ("compare", "compare"), ("montecarlo", "montecarlo"),
                                        ("run", "run"), ("run_no_truth", "run"), ("compare_smooth", "compare"),
                                        ("montecarlo_smooth", "montecarlo"), ("run_smooth", "run")])
def test_every_summary_has_kind_version_and_follows_its_schema(outputs, name, kind):
    s = _summary(outputs[name])
    assert list(s)[:2] == ["kind", "schema_version"]
    assert s["kind"] == kind and s["schema_version"] == summaries.SCHEMA_VERSION
    summaries.validate(s)


def test_schema_refuses_missing_key_wrong_type_and_kind(outputs):
    s = _summary(outputs["compare"])
    bad = copy.deepcopy(s)
    del bad["aided"]["nees_mean"]
    with pytest.raises(summaries.SchemaError, match=r"summary\.aided: required key 'nees_mean'"):
        summaries.validate(bad)
    bad = copy.deepcopy(s)
    bad["free"]["horizontal_error_m"]["rms"] = "3 m"
    with pytest.raises(summaries.SchemaError, match=r"summary\.free\.horizontal_error_m\.rms: expected number"):
        summaries.validate(bad)
    with pytest.raises(summaries.SchemaError, match="expected 'run'"):
        summaries.validate(s, kind="run")
    r = _summary(outputs["run"])
    r["aided"]["error_model"] = "theta"
    with pytest.raises(summaries.SchemaError, match=r"summary\.aided"):
        summaries.validate(r)


def test_one_aided_block_and_filter_block_for_compare_and_run(outputs):
    """The aided block has one author (evaluation.aided_summary): with truth, compare and run
    carry the same keys; the filter block likewise (summaries.filter_block)."""
    c, r, n = (_summary(outputs[k]) for k in ("compare", "run", "run_no_truth"))
    run_only = {"final", "n_truth_samples", "vs_gps"}  # a recorded log also compares with the GPS fixes
    assert set(r["aided"]) - run_only == set(c["aided"])
    assert set(r["filter"]) == set(c["filter"])
    assert "nees_mean" not in n["aided"] and "horizontal_error_m" not in n["aided"]
    assert n["aided"]["gps_accepted"] > 0
    assert r["outage_stats"] and r["outage_stats"][0]["duration_s"] == 30.0


def test_compare_and_run_write_one_aided_csv_schema(outputs):
    cols = {k: list(pd.read_csv(outputs[k] / "aided.csv", nrows=2).columns) for k in ("compare", "run", "run_no_truth")}
    for k, c in cols.items():
        assert c == list(AIDED_COLUMNS), k
    run = pd.read_csv(outputs["run_no_truth"] / "aided.csv")
    assert run["gyro_bias_true_x_dph"].isna().all() and run["err_north_m"].isna().all()
    assert run["gyro_bias_x_dph"].notna().all()
    comp = pd.read_csv(outputs["compare"] / "aided.csv")
    assert comp["gyro_bias_true_x_dph"].notna().all() and comp["err_north_m"].notna().all()


def test_smoothed_outputs_follow_the_aided_vocabulary(outputs):
    """--smooth: smoothed.csv has the aided.csv columns, the smoothed block the forward block's
    figures; the schema refuses a smoothed block without its NEES; without --smooth no key."""
    d = outputs["compare_smooth"]
    assert list(pd.read_csv(d / "smoothed.csv", nrows=2).columns) == list(AIDED_COLUMNS)
    s = _summary(d)
    assert set(s["components"]) == {"free", "aided", "smoothed"}
    assert len(s["smoothed_outage_stats"]) == len(s["outage_stats"])
    assert "smoothed" not in _summary(outputs["compare"]) and not (outputs["compare"] / "smoothed.csv").exists()
    bad = copy.deepcopy(s)
    del bad["smoothed"]["nees_mean"]
    with pytest.raises(summaries.SchemaError, match=r"summary\.smoothed: required key 'nees_mean'"):
        summaries.validate(bad)
    r = _summary(outputs["run_smooth"])  # streamed: the spill directory is gone, the forward figures unchanged
    assert not any(p.name.startswith(".irsfusion-smoother-") for p in outputs["run_smooth"].parent.iterdir())
    assert r["smoother"]["chunks"] > 1 and r["smoothed"]["nees_mean"] is not None
    assert list(pd.read_csv(outputs["run_smooth"] / "smoothed.csv", nrows=2).columns) == list(AIDED_COLUMNS)
    assert r["aided"]["horizontal_error_m"]["rms"] == pytest.approx(
        _summary(outputs["run"])["aided"]["horizontal_error_m"]["rms"], rel=1e-9)
    m = _summary(outputs["montecarlo_smooth"])
    assert set(m["smoothed"]["anees"]) == set(m["anees"])
    assert (outputs["montecarlo_smooth"] / "mc_smoothed_epochs.csv").exists()


def test_report_reads_the_outputs(outputs, tmp_path):
    """The report reads the folders of the command line. The smoothed compare and Monte Carlo
    folders are written with the same options as the plain ones plus ``--smooth``, so their reports
    read every file of the plain ones and the smoother's too; the plain folders' reports (no
    smoothed files) are built from command-line outputs in tests/test_cli.py (compare) and from a
    real campaign in tests/test_report_montecarlo.py, so they are not built a second time here
    (two of five reports, about 13 s of CPU)."""
    from irsfusion.report import build_report

    for k in ("run", "compare_smooth", "montecarlo_smooth"):
        paths = build_report(outputs[k], tmp_path / f"{k}.pdf")
        assert paths[0].stat().st_size > 10_000
