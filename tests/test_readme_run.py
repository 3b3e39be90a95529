"""Every command of the README run, and each accuracy figure the README states read back from
what its command prints (issue 25: "every command in it is run by a test"; the brief: "keep every
figure the README states reproducible").

Opt-in: marked ``readme`` and deselected by the README's test command (``pyproject.toml``
``addopts``); ``.ci/run`` runs them after the suite (``pytest -q -m readme``), about 6 minutes of
CPU on 2 cores. A figure agrees when the README's rounding of the printed value can give it (the
two roundings' half-units added). Timing figures are not asserted (they depend on the machine's
load, and the README labels them with it): their commands run and must print the timed lines.
The commands of the quick start and of the wheel section are run by ``.ci/run`` itself
(:func:`test_every_readme_command_is_covered` checks that each README command is one of these).
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from _repo import shared_folder

pytestmark = pytest.mark.readme

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
CI = (ROOT / ".ci" / "run").read_text()
SHARED = shared_folder()
NEEDS_DRIVE = pytest.mark.skipif(not (SHARED / "data" / "rtkexplorer_drive0708").is_dir(),
                                 reason="shared/data/rtkexplorer_drive0708 not found")
NEEDS_WALK = pytest.mark.skipif(not (SHARED / "data" / "rtkexplorer_walk0827").is_dir(),
                                reason="shared/data/rtkexplorer_walk0827 not found")

NUM = r"-?\d+(?:\.\d+)?(?:e-?\d+)?"


# ---- reading the README ---------------------------------------------------------------------

def figures_table():
    """The 'Measured accuracy and speed' table: (what, figure, command or '') per row."""
    rows = []
    for m in re.finditer(r"^\| ([^|]+?) \| ([^|]+?) \| (.+?) \|$", README, re.M):
        what, fig, cmd = m.groups()
        c = re.fullmatch(r"`([^`]+)`", cmd.strip())
        rows.append((what, fig, c.group(1) if c else ""))
    return rows


def figure(what_starts):
    """The figure column of the README row whose first column starts with ``what_starts``."""
    hits = [(w, f) for w, f, _ in figures_table() if w.startswith(what_starts)]
    assert len(hits) == 1, f"README: {len(hits)} rows start with {what_starts!r}"
    return hits[0][1]


def numbers(text):
    return re.findall(NUM, text)


def agrees(readme: str, printed: str | float, printed_decimals: int | None = None) -> bool:
    """The README's figure ``readme`` (a decimal string) is a rounding of the printed value."""
    def half_unit(s):
        mant, _, exp = s.partition("e")
        return 0.5 * 10.0 ** (-(len(mant.split(".")[1]) if "." in mant else 0) + (int(exp) if exp else 0))

    if isinstance(printed, str):
        tol_p = half_unit(printed)
        value = float(printed)
    else:
        value = float(printed)
        tol_p = 0.0 if printed_decimals is None else 0.5 * 10.0 ** -printed_decimals
    return abs(float(readme) - value) <= half_unit(readme) + tol_p + 1e-12


def check(readme_figs, printed, label):
    assert len(readme_figs) == len(printed), (label, readme_figs, printed)
    bad = [(r, p) for r, p in zip(readme_figs, printed) if not agrees(r, p)]
    assert not bad, f"{label}: README says {readme_figs}, the command prints {printed}"


# ---- running a README command -----------------------------------------------------------------

def run(cmd: str, cwd: Path, timeout=900) -> str:
    """Run one README command line as a user would from the checkout: `python` is this
    interpreter, `irsfusion` this package's command line; paths of the checkout stay valid from
    ``cwd`` (a temporary folder, so nothing is written into the checkout)."""
    argv = shlex.split(cmd)
    if argv[0] == "python":
        argv[0] = sys.executable
    elif argv[0] == "irsfusion":
        argv = [sys.executable, "-m", "irsfusion"] + argv[1:]
    argv = [str(ROOT / a) if not a.startswith("-") and (ROOT / a).exists() and "/" in a else a for a in argv]
    env = dict(os.environ, IRSFUSION_SHARED=str(SHARED))
    p = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert p.returncode == 0, f"README command {cmd!r} failed ({p.returncode}):\n{p.stdout[-3000:]}\n{p.stderr[-3000:]}"
    return p.stdout + p.stderr


def command_of(what_starts):
    hits = [c for w, _, c in figures_table() if w.startswith(what_starts)]
    assert len(hits) == 1 and hits[0], f"README row {what_starts!r} names no command"
    return hits[0]


# ---- the figures ------------------------------------------------------------------------------

def test_closure(tmp_path):
    out = run(command_of("perfect-sensor closure"), tmp_path)
    m = re.search(rf"algiers\s+ideal IMU\s+max error over the first\s+60\.0 min: horizontal ({NUM}) m", out)
    assert m, out
    check(numbers(figure("perfect-sensor closure")), [m.group(1)], "closure")


def test_default_hour_figures(tmp_path):
    cmd = command_of("default hour, tactical IMU")
    assert cmd == command_of("default hour: aided vertical")
    out = run(cmd, tmp_path)
    free = re.search(rf"\[psi\] free horizontal RMS ({NUM}) m", out).group(1)
    aided = re.search(rf"\[psi\] aided horizontal RMS ({NUM}) m", out).group(1)
    fig = figure("default hour, tactical IMU")
    km, m_ = numbers(fig)
    assert "km" in fig
    assert agrees(km, float(free) / 1000.0, 3) and agrees(m_, aided), (fig, free, aided)
    vert = re.search(rf"\[psi\] aided horizontal RMS .*?vertical RMS ({NUM}) m", out).group(1)
    att = re.search(rf"\[psi\] aided .*\(roll ({NUM}), pitch ({NUM}), yaw ({NUM})\)", out).groups()
    check(numbers(figure("default hour: aided vertical")), [vert, *att], "vertical, attitude")
    # psi and phi give the same solution to the digits shown (README, Conventions)
    for k in ("aided horizontal RMS", "free horizontal RMS"):
        a = re.search(rf"\[psi\] {k} ({NUM})", out).group(1)
        b = re.search(rf"\[phi\] {k} ({NUM})", out).group(1)
        assert a == b, (k, a, b)


def test_monte_carlo_short(tmp_path):
    out = run(command_of("`short`, 50-run Monte Carlo") + " --out mc", tmp_path)
    m = re.search(rf"^ANEES\s+({NUM})\s+\(dof 9, 95 % band ({NUM})-({NUM}), (\d+) % of epochs inside\)", out, re.M)
    assert m, out
    what = [w for w, _, _ in figures_table() if w.startswith("`short`, 50-run Monte Carlo")][0]
    band = re.search(rf"band ({NUM})-({NUM})", what).groups()
    check(list(band), [m.group(2), m.group(3)], "ANEES band")
    check(numbers(figure("`short`, 50-run Monte Carlo")), [m.group(1), m.group(4)], "ANEES, epochs inside")


def _protocol_rows(out):
    """rtkexplorer_protocol.py's table: variant -> (mean, RMS, max of the filter epochs,
    output rows end forward mean / RMS / max, smoothed mean / RMS / max) as printed strings."""
    rows = {}
    for line in out.splitlines():
        m = re.match(rf"^(ZUPT\+NHC|ZUPT|NHC|neither)\s+(\d+)\s+({NUM})\s+({NUM})\s+({NUM})\s+"
                     rf"({NUM}) / ({NUM}) / ({NUM})(?: \| ({NUM}) / ({NUM}) / ({NUM}))?", line)
        if m:
            rows[m.group(1)] = m.groups()[2:]
    return rows


def _real_table():
    """The README's real-log table: row label -> (untuned, tuned) figure strings."""
    block = README.split("| real log, variant | untuned | tuned |", 1)[1].split("\n\n", 1)[0]
    rows = {}
    for m in re.finditer(r"^\| ([^|]+?) \| ([^|]+?) \| ([^|]+?) \|$", block, re.M):
        rows[m.group(1)] = (m.group(2), m.group(3))
    return rows


@NEEDS_DRIVE
def test_real_drive_untuned_and_tuned(tmp_path):
    table = _real_table()
    cmds = [c for c in re.findall(r"^(irsfusion tune .*|python examples/rtkexplorer_protocol\.py .*)$", README, re.M)]
    tune_cmd, proto_tuned = cmds
    # untuned: the protocol as the figures table names it
    proto = command_of("real car drive (rtkexplorer_drive0708)")
    rows = _protocol_rows(run(proto, tmp_path))
    check(numbers(figure("real car drive (rtkexplorer_drive0708)")),
          [rows["ZUPT+NHC"][4], rows["ZUPT+NHC"][7]], "drive protocol, output rows")
    check(numbers(table["car drive, ZUPT + NHC"][0]), list(rows["ZUPT+NHC"][:3]), "ZUPT+NHC untuned")
    check(numbers(table["car drive, ZUPT only"][0]), list(rows["ZUPT"][:3]), "ZUPT untuned")
    check(numbers(table["car drive, ZUPT + NHC, smoothed"][0]), list(rows["ZUPT+NHC"][6:9]), "smoothed untuned")
    # tuned: the two commands of the README's block, in order
    tune_out = run(tune_cmd, tmp_path)
    nis = {(r, s): v for r, s, v in re.findall(rf"^(before|after)\s+nis_mean\s+(\w+)\s+({NUM})", tune_out, re.M)}
    for label, sensors in (("car drive: GPS position / velocity NIS", ("gps_pos", "gps_vel")),
                           ("car drive: ZUPT / ZARU NIS", ("zupt", "zaru"))):
        key = [k for k in table if k.startswith(label)]
        assert len(key) == 1, (label, list(table))
        untuned, tuned = table[key[0]]
        check(numbers(untuned), [nis[("before", s)] for s in sensors], label + " untuned")
        check(numbers(tuned)[:2], [nis[("after", s)] for s in sensors], label + " tuned")
    rows_t = _protocol_rows(run(proto_tuned, tmp_path))
    check(numbers(table["car drive, ZUPT + NHC"][1]), list(rows_t["ZUPT+NHC"][:3]), "ZUPT+NHC tuned")
    check(numbers(table["car drive, ZUPT only"][1]), list(rows_t["ZUPT"][:3]), "ZUPT tuned")
    check(numbers(table["car drive, ZUPT + NHC, smoothed"][1]), list(rows_t["ZUPT+NHC"][6:9]), "smoothed tuned")


@NEEDS_WALK
def test_real_walk(tmp_path):
    import json

    cmd = re.search(r"^(irsfusion run examples/rtkexplorer_walk0827\.toml .*)$", README, re.M).group(1)
    run(cmd, tmp_path)
    out_dir = tmp_path / shlex.split(cmd)[shlex.split(cmd).index("--out") + 1]
    acc = json.loads((out_dir / "summary.json").read_text())["smoother_consistency"]["accuracy"]["horizontal_m"]
    fwd, smo = numbers([v for k, v in _real_table().items() if k.startswith("handheld walk")][0][0])
    assert agrees(fwd, acc["forward"], None) and agrees(smo, acc["smoothed"], None), (fwd, smo, acc)


@pytest.mark.parametrize("section,line", [
    ("core", "ratio to the hand-written baseline"),
    ("mc", "expected wall on 2 idle cores"),
    ("logs", "irsfusion run, whole"),
])
def test_speed_commands_run(tmp_path, section, line):
    cmd = f"python benchmarks/bench.py --only {section}"
    assert any(c == cmd for _, _, c in figures_table()), f"README names no `{cmd}`"
    if section == "core" and not (SHARED / "perf" / "baseline.py").is_file():
        pytest.skip("shared/perf/baseline.py not found: the loop ratio needs the hand-written baseline")
    out = run(cmd, tmp_path, timeout=1800)
    assert line in out, out[-3000:]


# ---- coverage: each README command is run by this file or by .ci/run ----------------------------

# rows whose figures are read back generically: each number of the figure column is a rounding of
# a number the command prints (the rows above have their own parser)
GENERIC = ("tight GNSS, `partial_sky`", "tight GNSS, full sky", "`tight_mc`, 20-run", "real walk, u-blox raw log",
           "`sat_ramp`, 1 m/s ramp", "snapshot chi-square RAIM", "polar, `transpolar_short`", "magnetometer, `mag_taxi`",
           "integrity on the real walk", "polar tight GNSS, `transpolar_tight`", "real drive, GPS velocity re-timed",
           "integrity Monte Carlo, `tight_mc` fault-free")
_OUT = {}


@pytest.mark.parametrize("what", GENERIC)
def test_generic_figures(tmp_path, what):
    cmd = command_of(what)
    needs = {"real walk": NEEDS_WALK, "integrity on the real walk": NEEDS_WALK, "real drive": NEEDS_DRIVE}
    for k, mark in needs.items():
        if what.startswith(k) and mark.args[0]:
            pytest.skip(mark.kwargs["reason"])
    if cmd not in _OUT:
        _OUT[cmd] = run(cmd + (" --out out" if cmd.startswith("irsfusion ") else ""), tmp_path)
    printed = numbers(_OUT[cmd])
    fig = figure(what)
    missing = [x for x in numbers(fig) if not any(agrees(x, p) for p in printed)]
    assert not missing, f"README row {what!r}: {missing} of {fig!r} not printed by `{cmd}`"


@NEEDS_DRIVE
def test_real_drive_zupt_only_smoothed(tmp_path):
    rows = _protocol_rows(run(command_of("real drive, ZUPT only"), tmp_path))
    check(numbers(figure("real drive, ZUPT only")), [rows["ZUPT"][4], rows["ZUPT"][7]], "ZUPT only, output rows")


RUN_HERE = ("python benchmarks/closure.py", "python benchmarks/integrity_mc.py --report", "python benchmarks/figures.py", "irsfusion montecarlo scenarios/short.toml",
            "python examples/rtkexplorer_protocol.py", "irsfusion tune examples/rtkexplorer_drive0708.toml",
            "irsfusion run examples/rtkexplorer_walk0827.toml", "python benchmarks/bench.py --only",
            "python benchmarks/tight_coupling.py", "python benchmarks/tight_galileo.py", "irsfusion montecarlo scenarios/tight_mc.toml",
            "python benchmarks/gnss_walk_tight.py", "irsfusion compare scenarios/sat_ramp.toml",
            "python benchmarks/raim_check.py", "irsfusion compare transpolar_short", "irsfusion compare mag_taxi",
            "python benchmarks/integrity_walk.py", "irsfusion compare transpolar_tight",
            "python benchmarks/drive_innov_diag.py")
# README commands no test runs, each with why (the README row says how long it takes)
NOT_RUN = {           "python benchmarks/bench_compile.py": "a cold-cache wall time: its figure holds on an idle machine only, by hand"}


def _readme_commands():
    cmds = []
    for block in re.findall(r"```bash\n(.*?)```", README, re.S):
        for line in block.strip().splitlines():
            cmds += [c.strip() for c in line.split("&&")]
    cmds += [c for c in re.findall(r"`((?:python|irsfusion) [^`]*)`", README)]
    return cmds


def test_every_readme_command_is_covered():
    """A README command is run by this file (with its figure checked where it states one), or by
    .ci/run (the quick start, the wheel section and the command table, from the wheel; the
    table's syntax forms by tests/test_readme.py's parser check)."""
    missing = []
    for c in _readme_commands():
        if c.startswith(RUN_HERE + tuple(NOT_RUN)) or re.search(r"[A-Z]{3,}|\[", c):  # run here, by hand, or a syntax form
            continue
        head = re.sub(r"^(\.venv/bin/|/tmp/irs/bin/)", "", c)
        words = head.split()
        if head.startswith("cd ") or head.startswith("python3.11 -m venv") or "pip " in head:
            continue  # set-up steps CI performs in its own folders
        if words[0] == "irsfusion" and (len(words) == 1 or f'"$IRS" {words[1]}' in CI):
            continue
        if head.startswith("python -m pytest") and head in CI.replace(".venv/bin/", ""):
            continue
        if head.startswith("python -m irsfusion") and "-m irsfusion" in CI:
            continue
        missing.append(c)
    assert not missing, f"README commands run by no test nor by .ci/run: {missing}"
