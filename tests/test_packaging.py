"""Packaging and the command-line surface: the bundled data, the package list of pyproject.toml,
`python -m irsfusion`, no command, `irsfusion presets`, help texts, and outputs relative to the
current directory."""

import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

import irsfusion
from irsfusion import resources
from irsfusion.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[1]


def test_pyproject_lists_every_package_and_maps_the_bundles():
    """The explicit package list (needed for the data mapping) names every package under fusion/,
    and the bundles map to the top-level folders: a new sub-package cannot be left out of the wheel."""
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    found = {".".join(p.relative_to(ROOT / "fusion").parts[:-1]) for p in (ROOT / "fusion").rglob("__init__.py")}
    listed = set(cfg["packages"])
    assert found <= listed, f"add to pyproject.toml [tool.setuptools] packages: {sorted(found - listed)}"
    assert cfg["package-dir"]["irsfusion._data.scenarios"] == "scenarios"
    assert cfg["package-dir"]["irsfusion._data.models"] == "models"


def test_bundles_are_the_top_level_folders():
    assert resources.bundled_names("scenarios") == sorted(p.stem for p in (ROOT / "scenarios").glob("*.toml"))
    assert resources.bundled_names("models") == sorted(p.stem for p in (ROOT / "models").glob("*.toml"))
    assert "algiers" in resources.bundled_names("scenarios") and "tactical" in resources.bundled_names("models")


def test_bundled_names_load_from_another_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    sc = irsfusion.load_scenario("short")
    assert sc.name == "short" and sc.duration_s == 480.0
    from irsfusion.sensors.imu import load_imu_spec

    assert load_imu_spec("navigation").name


def test_no_command_prints_help_and_exits_2(capsys):
    assert main([]) == 2
    err = capsys.readouterr().err
    assert "usage: irsfusion" in err and "presets" in err


def test_python_dash_m(tmp_path):
    r = subprocess.run([sys.executable, "-m", "irsfusion", "--help"], cwd=tmp_path, capture_output=True, text=True)
    assert r.returncode == 0 and "usage: irsfusion" in r.stdout
    r = subprocess.run([sys.executable, "-m", "irsfusion"], cwd=tmp_path, capture_output=True, text=True)
    assert r.returncode == 2 and "usage: irsfusion" in r.stderr


def test_presets_one_line_each(capsys):
    assert main(["presets"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    names = resources.bundled_names("scenarios") + resources.bundled_names("models")
    assert len(lines) == len(names)
    for line, name in zip(lines, names):
        kind, n = line.split()[:2]
        assert n == name and kind in ("scenario", "spec")
    assert any(line.startswith("spec") and " tactical " in line and "[imu]" in line for line in lines)


def _actions(parser):
    import argparse

    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            for name, sp in a.choices.items():
                yield from ((name, x) for x in sp._actions)


def test_every_option_has_help_and_every_command_an_example():
    ap = build_parser()
    for cmd, action in _actions(ap):
        if action.dest == "help":
            continue
        assert action.help and action.help.strip(), f"{cmd} {action.option_strings or action.dest}: no help text"
    import argparse

    sub = next(a for a in ap._actions if isinstance(a, argparse._SubParsersAction))
    for name, sp in sub.choices.items():
        assert sp.epilog and f"irsfusion {name}" in sp.epilog, f"{name}: no example in the epilog"


def test_montecarlo_has_no_output_rate_option():
    with pytest.raises(SystemExit):
        build_parser().parse_args(["montecarlo", "short", "--out", "x", "--output-rate-hz", "1"])


def test_negative_output_rate_is_refused(capsys):
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(["compare", "short", "--out", "x", "--output-rate-hz", "-1"])
    assert exc.value.code == 2 and "--output-rate-hz" in capsys.readouterr().err


def test_report_without_output_writes_under_the_current_directory(tmp_path, monkeypatch):
    """`irsfusion report SCENARIO` without -o: the run and the PDF go to ./reports/NAME/, never
    into the installation."""
    import irsfusion.cli as cli

    seen = {}
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr("irsfusion.report.build_report", lambda run_dir, pdf: seen.update(run=run_dir, pdf=pdf) or [pdf])
    assert cli.main(["report", "short", "--quiet"]) == 0
    # the report is built inside the run folder's transaction (its temporary sibling in ./reports/,
    # renamed to ./reports/short when complete: irsfusion.outdir)
    assert (tmp_path / seen["run"]).resolve().parent == (tmp_path / "reports").resolve()
    assert (tmp_path / "reports" / "short" / "summary.json").is_file()


def test_license_file_and_a_short_long_description():
    """LICENSE (MIT, as the metadata says) is in the repository and named for the wheel; the wheel's
    long description is a short page without relative links (they break on the package index)."""
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert cfg["license"] == "MIT" and cfg["license-files"] == ["LICENSE"]
    assert (ROOT / "LICENSE").read_text().startswith("MIT License")
    text = (ROOT / cfg["readme"]["file"]).read_text()
    assert len(text.splitlines()) < 80
    import re

    links = re.findall(r"\]\(([^)]+)\)", text)
    assert all(link.startswith("https://") for link in links), links


def test_examples_command_writes_a_runnable_demo(tmp_path, monkeypatch, capsys):
    """`irsfusion examples DIR` writes logs and run files from the bundle (no checkout needed), and
    `irsfusion run DIR/demo_run.toml` runs them."""
    monkeypatch.chdir(tmp_path)
    assert main(["examples", "demo", "--quiet"]) == 0
    assert "next: irsfusion run demo/demo_run.toml" in capsys.readouterr().out
    for name in ("imu.csv", "gps.csv", "baro.csv", "truth.csv", "demo_run.toml", "demo_run_kfgins.toml"):
        assert (tmp_path / "demo" / name).is_file(), name
    assert main(["run", "demo/demo_run.toml", "--out", "out", "--quiet"]) == 0
    assert (tmp_path / "out" / "aided.csv").is_file()


def test_report_of_a_missing_folder_is_not_a_scenario_name(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "cmp_short").mkdir()
    (tmp_path / "cmp_short" / "summary.json").write_text("{}")
    assert main(["report", "cmp_shrt"]) == 2
    err = capsys.readouterr().err
    assert "cmp_shrt: no such run directory, scenario file or bundled scenario; did you mean 'cmp_short'?" in err
    assert main(["compare", "shrt", "--out", "x"]) == 2
    err = capsys.readouterr().err
    assert "irsfusion: error: scenario: no file or preset 'shrt'; did you mean 'short'?" in err and "<mapping>" not in err
