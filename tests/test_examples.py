"""Every script in examples/ runs (as navlie's CI does), from an empty folder, with small
settings, so the examples cannot rot; and the README's Python snippet runs and prints what the
README says it prints."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("*.py"))
# arguments per script (small settings); a script not listed runs with none
# (make_tune_log.py: the 5-min hold of tests/test_tuning_zupt.py, not its default hour: the script's
# writing is what runs here, the tuner's identification on the hour is tests/test_tuning.py's)
ARGS = {"make_demo_log.py": ["demo", "--run"], "free_vs_aided.py": ["--out", "fig.png"], "car_odometer.py": ["car"],
        "make_tune_log.py": ["tune_log", "--hold-s", "300"]}
OUTPUTS = {"make_demo_log.py": ["demo/out_csv/aided.csv", "demo/out_kfgins/summary.json"], "free_vs_aided.py": ["fig.png"],
           "make_tune_log.py": ["tune_log/run.toml", "tune_log/logs/imu.csv"]}
# what a script must print (regular expressions): the user measurement's NIS from both entry points
PRINTS = {"custom_measurement.py": [r"Jacobian check: ok=True",
                                    r"compare short: altimeter accepted \d+, rejected \d+, mean NIS",
                                    r"run_logs demo: altimeter accepted \d+, rejected \d+, mean NIS"],
          # the user sensor with its own bias state, through both entry points, then gone
          "custom_sensor_states.py": [r"compare: bias estimated .* within 3 sigma: True\); alt_bias accepted \d+",
                                      r"run_logs: bias estimated .* within 3 sigma: True\); alt_bias accepted \d+",
                                      r"without sensors=: <mapping>: alt_bias: unknown key"]}


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "fusion")] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    env["MPLBACKEND"] = "Agg"
    return env


def test_there_are_examples():
    assert {p.name for p in EXAMPLES} >= {"free_vs_aided.py", "make_demo_log.py", "custom_measurement.py",
                                           "custom_sensor_states.py"}


# examples that read the shared real-car log (referenced by path, never copied into the project)
from _repo import shared_folder  # noqa: E402

_SHARED = shared_folder()
NEEDS_DATA = {"rtkexplorer_protocol.py": _SHARED / "data" / "rtkexplorer_drive0708" / "imu.csv"}


@pytest.mark.parametrize("script", EXAMPLES, ids=[p.name for p in EXAMPLES])
def test_example_runs(script, tmp_path):
    need = NEEDS_DATA.get(script.name)
    if need is not None and not need.is_file():
        pytest.skip(f"real log not present: {need.parent} (set IRSFUSION_SHARED to the shared/ folder)")
    r = subprocess.run([sys.executable, str(script), *ARGS.get(script.name, [])], cwd=tmp_path, env=_env(),
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    for rel in OUTPUTS.get(script.name, []):
        assert (tmp_path / rel).is_file() and (tmp_path / rel).stat().st_size > 0, rel
    for pattern in PRINTS.get(script.name, []):
        assert re.search(pattern, r.stdout), (pattern, r.stdout)


def _readme_snippet():
    text = (ROOT / "README.md").read_text()
    sec = text[text.index("## Python API"):]
    code = re.search(r"```python\n(.*?)```", sec, re.S).group(1)
    out = re.search(r"prints:\n\n```text\n(.*?)```", sec, re.S).group(1)
    return code, out


def test_readme_python_snippet_prints_what_the_readme_says(tmp_path):
    code, expected = _readme_snippet()
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=_env(), capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert r.stdout == expected


def test_car_odometer_run_file_is_the_tests_car_preset():
    """examples/car_odometer.py keeps its run file whole (an example is read as a whole); the tests
    build the same car run file from tests/_runfiles.py: both are the same TOML for every variant,
    so a change to one shows here."""
    import tomllib

    from _runfiles import car_run

    sys.path.insert(0, str(ROOT / "examples"))
    try:
        import car_odometer as co
    finally:
        sys.path.remove(str(ROOT / "examples"))
    for v, extra in co.VARIANTS.items():
        log = 'odometer = "odometer.csv"' if "odometer" in v else ""
        example = tomllib.loads(co.RUN.format(variant=v, odometer_log=log, filter_extra=extra))
        tables = tuple((k, extra_v) for k, extra_v in _tables(extra))
        ours = tomllib.loads(car_run(f"car_{v}", description=f"scenarios/car.toml as recorded logs, variant {v}",
                                     extra_logs=(("odometer", "odometer.csv"),) if log else (), tables=tables))
        assert ours == example, v


def _tables(text):
    """(table name, body) pairs of a TOML fragment made of [a.b] tables only."""
    out = []
    for line in text.splitlines():
        if line.startswith("["):
            out.append([line.strip("[]"), []])
        elif line.strip():
            out[-1][1].append(line)
    return [(name, "\n".join(body)) for name, body in out]
