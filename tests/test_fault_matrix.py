"""The fault matrix of the command line (issue 16): CLI options, the environment and output folders.

Table-driven: one row per case -- the command line and its inputs, the expected exit status, a
regex of the message and the expected state of the output folder afterwards. Every case runs the
CLI in-process (``cli.main(argv)``, SystemExit caught) except those that need a separate process
(RLIMIT_FSIZE, SIGKILL). A guard fails any case whose output holds a Python traceback (only the
``--debug`` row may print one). The SIGKILL rows stop a subprocess at named write points
(``IRSFUSION_PAUSE_AT``, see :func:`irsfusion.outdir.checkpoint`) and after seeded random delays,
and assert the folder holds the previous complete set, the new complete set, or nothing -- never
a mix. Input validation of scenario/spec/log/run files is in tests/test_fault_matrix_inputs.py."""

from __future__ import annotations

import dataclasses
import errno
import hashlib
import json
import os
import re
import resource
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from irsfusion import outdir, outputs
from irsfusion.cli import main
from _repo import repo_root

TRACEBACK = "Traceback (most recent call last)"
PY = sys.executable
SRC = str(Path(__file__).resolve().parents[1] / "fusion")


# ---- inputs ------------------------------------------------------------------------------------


def tiny_scenario_text(duration_hold=20.0, duration_roll=20.0) -> str:
    """scenarios/short.toml cut to a 40-s ground run (no GPS outage): 2000 IMU samples at 50 Hz."""
    text = (repo_root() / "scenarios" / "short.toml").read_text()
    head = text[:text.index("[[segment]]")]
    head = re.sub(r"(?m)^outages = .*\n", "", head).replace('name = "short"', 'name = "tiny"')
    return head + (f'[[segment]]\nkind = "hold"\nduration_s = {duration_hold}\n\n'
                   f'[[segment]]\nkind = "takeoff_roll"\nduration_s = {duration_roll}\naccel_mps2 = 1.9\n'
                   'transition_s = 3.0\n')


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    d = tmp_path_factory.mktemp("inputs")
    (d / "tiny.toml").write_text(tiny_scenario_text())
    # a 1e7-s flight: the upfront estimate refuses it (was a MemoryError after 26 s)
    (d / "huge.toml").write_text(tiny_scenario_text(duration_hold=1e7))
    (d / "a_file.txt").write_text("not a folder\n")
    return d


def closed_port() -> int:
    """A loopback TCP port with nothing listening (bound, then closed)."""
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


# ---- the state of an output folder -------------------------------------------------------------


def snapshot(folder: Path) -> dict | None:
    """{relative path: sha256} of every file below ``folder`` (None when it does not exist)."""
    if not folder.exists():
        return None
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def is_complete(folder: Path) -> bool:
    """The folder holds exactly the set its manifest names, each file as written."""
    m = json.loads((folder / outdir.MANIFEST).read_text())["files"]
    present = sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file() and p.name != outdir.MANIFEST)
    return present == sorted(m) and not outdir.foreign_files(folder)


def leftovers(folder: Path) -> list[str]:
    """Temporary sibling folders of the transaction (the lock file is kept on purpose)."""
    return sorted(p.name for p in folder.parent.glob(f".{folder.name}.irsfusion-*") if p.is_dir())


def write_previous(folder: Path) -> dict:
    """A previous complete irsfusion set (free + aided + summary) written through the real
    writer and transaction; returns its snapshot."""
    df = pd.DataFrame({"t_s": [0.0, 1.0], "lat_deg": [36.7, 36.7]})
    with outdir.Transaction(folder, command="previous"):
        outputs.write_outputs(folder, {"free": df, "aided": df}, {"scenario": "previous"})
    return snapshot(folder)


# ---- running the CLI ---------------------------------------------------------------------------


def run_cli(argv, capsys) -> tuple[int, str]:
    try:
        rc = main([str(a) for a in argv])
    except SystemExit as exc:  # argparse errors
        rc = exc.code
    out, err = capsys.readouterr()
    return rc, out + err


@dataclasses.dataclass(frozen=True)
class Case:
    argv: tuple  # "{in}" -> the inputs folder, "{out}" -> the output folder, "{port}" -> a closed port
    status: int
    message: str  # regex searched in stdout + stderr
    folder: str  # absent | previous | new | unchanged | new+kept
    setup: str = ""  # none | previous | foreign | own_free | edited | file | locked | diskfull | ...
    env: tuple = ()
    traceback: bool = False


SIMPLE = "{in}/tiny.toml"
MSG_OUT_FOREIGN = r"--out .*: holds files irsfusion did not write \((mine\.txt|free\.csv)\); .*--overwrite"

CASES = {
    # -- option values: argparse errors, exit 2, nothing written
    "seed -1": Case(("free", SIMPLE, "--out", "{out}", "--seed", "-1"), 2, r"argument --seed: must be an integer >= 0", "absent"),
    "seed not an integer": Case(("free", SIMPLE, "--out", "{out}", "--seed", "1.5"), 2, r"argument --seed: must be an integer", "absent"),
    "output-rate-hz nan": Case(("compare", SIMPLE, "--out", "{out}", "--output-rate-hz", "nan"), 2,
                               r"argument --output-rate-hz: must be a finite number, got 'nan'", "absent"),
    "output-rate-hz inf": Case(("free", SIMPLE, "--out", "{out}", "--output-rate-hz", "inf"), 2,
                               r"argument --output-rate-hz: must be a finite number", "absent"),
    "output-rate-hz negative": Case(("free", SIMPLE, "--out", "{out}", "--output-rate-hz", "-10"), 2,
                                    r"argument --output-rate-hz: must be >= 0, got '-10'", "absent"),
    "report output-rate-hz nan": Case(("report", SIMPLE, "-o", "{out}/r.pdf", "--output-rate-hz", "nan"), 2,
                                      r"argument --output-rate-hz: must be a finite number", "absent"),
    "workers -1": Case(("montecarlo", SIMPLE, "--out", "{out}", "--workers", "-1"), 2,
                       r"argument --workers: must be an integer >= 1, got '-1'", "absent"),
    "workers 0": Case(("montecarlo", SIMPLE, "--out", "{out}", "--workers", "0"), 2,
                      r"argument --workers: must be an integer >= 1, got '0'", "absent"),
    "runs 0": Case(("montecarlo", SIMPLE, "--out", "{out}", "--runs", "0"), 2, r"argument --runs: must be an integer >= 1", "absent"),
    "decimate-s 0": Case(("montecarlo", SIMPLE, "--out", "{out}", "--decimate-s", "0"), 2,
                         r"argument --decimate-s: must be > 0, got '0'", "absent"),
    "decimate-s nan": Case(("montecarlo", SIMPLE, "--out", "{out}", "--decimate-s", "nan"), 2,
                           r"argument --decimate-s: must be a finite number", "absent"),
    "chunk-rows 0": Case(("run", "{in}/nosuch.toml", "--out", "{out}", "--chunk-rows", "0"), 2,
                         r"argument --chunk-rows: must be an integer >= 1, got '0'", "absent"),
    "chunk-rows -5": Case(("run", "{in}/nosuch.toml", "--out", "{out}", "--chunk-rows", "-5"), 2,
                          r"argument --chunk-rows: must be an integer >= 1", "absent"),
    "error-model unknown": Case(("compare", SIMPLE, "--out", "{out}", "--error-model", "xyz"), 2,
                                r"argument --error-model: invalid choice: 'xyz'", "absent"),
    "scheduler malformed": Case(("montecarlo", SIMPLE, "--out", "{out}", "--scheduler", "localhost"), 2,
                                r"argument --scheduler: must be \[tcp://\]HOST:PORT", "absent"),
    "scheduler port out of range": Case(("montecarlo", SIMPLE, "--out", "{out}", "--scheduler", "tcp://h:99999"), 2,
                                        r"argument --scheduler: must be \[tcp://\]HOST:PORT with a port 1-65535", "absent"),
    "scheduler bad scheme": Case(("montecarlo", SIMPLE, "--out", "{out}", "--scheduler", "http://h:8786"), 2,
                                 r"argument --scheduler: scheme must be one of tcp, tls, ws, wss", "absent"),
    # -- the environment
    "scheduler unreachable": Case(("montecarlo", SIMPLE, "--out", "{out}", "--runs", "2", "--scheduler", "tcp://127.0.0.1:{port}"),
                                  2, r"--scheduler tcp://127\.0\.0\.1:\d+: cannot connect within 3 s", "absent"),
    "duration 1e7 s": Case(("compare", "{in}/huge.toml", "--out", "{out}"), 2,
                           r"huge\.toml \(scenario 'tiny'\): 1e\+07 s at 50 Hz = 5e\+08 IMU samples; 'compare' needs an "
                           r"estimated \d+ GiB of memory .* IRSFUSION_MAX_MEMORY_GIB", "absent"),
    "memory limit below the estimate": Case(("free", SIMPLE, "--out", "{out}"), 2, r"above the memory limit of 0\.1 GiB",
                                            "absent", env=(("IRSFUSION_MAX_MEMORY_GIB", "0.1"),)),
    "memory limit not a number": Case(("free", SIMPLE, "--out", "{out}"), 2,
                                      r"environment IRSFUSION_MAX_MEMORY_GIB: .* must be a positive number, got 'lots'",
                                      "absent", env=(("IRSFUSION_MAX_MEMORY_GIB", "lots"),)),
    "time limit below the estimate": Case(("montecarlo", SIMPLE, "--out", "{out}", "--runs", "100000"), 2,
                                          r"above the time limit of 1 h; .* IRSFUSION_MAX_HOURS", "absent",
                                          env=(("IRSFUSION_MAX_HOURS", "1"),)),
    # -- --out itself
    "out empty string": Case(("free", SIMPLE, "--out", ""), 2, r"argument --out: must name a folder, got an empty string", "absent"),
    "out blank": Case(("compare", SIMPLE, "--out", "  "), 2, r"argument --out: must name a folder", "absent"),
    "out is a file": Case(("free", SIMPLE, "--out", "{in}/a_file.txt"), 2, r"argument --out: '.*a_file\.txt' is an existing file",
                          "absent"),
    "out below a file": Case(("free", SIMPLE, "--out", "{in}/a_file.txt/sub"), 2, r"--out .*a_file\.txt/sub: cannot create",
                             "absent"),
    "run out is a file": Case(("run", "{in}/nosuch.toml", "--out", "{in}/a_file.txt"), 2, r"argument --out: .* is an existing file",
                              "absent"),
    "out in a read-only folder": Case(("free", SIMPLE, "--out", "/sys/irsfusion-fault-matrix"), 2,
                                      r"--out /sys/irsfusion-fault-matrix: cannot write in /sys", "absent", setup="sys"),
    "out folder read-only (chmod)": Case(("free", SIMPLE, "--out", "{out}"), 2, r"--out .*: the folder is read-only",
                                         "unchanged", setup="chmod"),
    "out is the current folder": Case(("free", SIMPLE, "--out", "."), 2,
                                      r"--out \.: is the current folder or contains it; name a folder of its own", "absent"),
    "out is the root folder": Case(("free", SIMPLE, "--out", "/"), 2, r"--out /: is the root folder", "absent"),
    "report -o empty": Case(("report", SIMPLE, "-o", ""), 2, r"argument -o/--output: must name a PDF file", "absent"),
    "report -o a folder": Case(("report", SIMPLE, "-o", "{in}"), 2, r"argument -o/--output: .* is an existing folder", "absent"),
    # -- folders holding files irsfusion did not write
    "user's file in --out": Case(("free", SIMPLE, "--out", "{out}"), 2, MSG_OUT_FOREIGN, "unchanged", setup="foreign"),
    "user's own free.csv": Case(("free", SIMPLE, "--out", "{out}"), 2, MSG_OUT_FOREIGN, "unchanged", setup="own_free"),
    "irsfusion file edited by the user": Case(("free", SIMPLE, "--out", "{out}"), 2, MSG_OUT_FOREIGN, "unchanged", setup="edited"),
    "montecarlo into a user's folder": Case(("montecarlo", SIMPLE, "--out", "{out}", "--runs", "2"), 2, MSG_OUT_FOREIGN,
                                            "unchanged", setup="foreign"),
    "run into a user's folder": Case(("run", "{in}/nosuch.toml", "--out", "{out}"), 2, MSG_OUT_FOREIGN, "unchanged",
                                     setup="foreign"),
    "overwrite keeps the user's other files": Case(("free", SIMPLE, "--out", "{out}", "--overwrite"), 0, r"wrote .*free\.csv",
                                                   "new+kept", setup="foreign"),
    "overwrite replaces the user's free.csv": Case(("free", SIMPLE, "--out", "{out}", "--overwrite"), 0, r"wrote", "new",
                                                   setup="own_free"),
    "report into a run folder holding the user's report.pdf": Case(("report", "{out}"), 2,
                                                                   r"report folder .*: holds files irsfusion did not write "
                                                                   r"\(report\.pdf\)", "unchanged", setup="user_pdf"),
    "run file missing, --out below new folders": Case(("run", "{in}/nosuch.toml", "--out", "{out}/a/b"), 2,
                                                      r"nosuch\.toml", "absent"),
    # -- runs that succeed
    "new folder": Case(("free", SIMPLE, "--out", "{out}"), 0, r"wrote .*free\.csv", "new"),
    "empty existing folder": Case(("free", SIMPLE, "--out", "{out}"), 0, r"wrote", "new", setup="empty"),
    "previous set replaced, no stale file kept": Case(("free", SIMPLE, "--out", "{out}"), 0, r"wrote", "new", setup="previous"),
    "simulate over a previous set": Case(("simulate", SIMPLE, "--out", "{out}"), 0, r"wrote .*truth\.csv", "new", setup="previous"),
    # -- failures midway and concurrent runs
    "disk full on the second file": Case(("free", SIMPLE, "--out", "{out}"), 2,
                                         r"--out .*: writing summary\.json failed \(No space left on device\); the folder keeps its previous outputs",
                                         "previous", setup="previous+diskfull"),
    "disk full, no previous set": Case(("compare", SIMPLE, "--out", "{out}"), 2,
                                       r"writing free\.csv failed \(No space left on device\); nothing was written", "absent",
                                       setup="diskfull"),
    "another run holds the folder": Case(("free", SIMPLE, "--out", "{out}"), 2,
                                         r"--out .*: another irsfusion run is writing this folder \(pid \d+", "previous",
                                         setup="previous+locked"),
    "internal error": Case(("free", SIMPLE, "--out", "{out}"), 1,
                           r"^irsfusion: internal error: RuntimeError: injected fault \(run with --debug for the traceback\)$",
                           "previous", setup="previous+bug"),
    "internal error --debug": Case(("free", SIMPLE, "--out", "{out}", "--debug"), 1,
                                   r"Traceback \(most recent call last\)(.|\n)*RuntimeError: injected fault", "previous",
                                   setup="previous+bug", traceback=True),
    "out of memory midway": Case(("free", SIMPLE, "--out", "{out}"), 2, r"^irsfusion: error: out of memory; .*IRSFUSION_MAX_MEMORY_GIB",
                                 "previous", setup="previous+oom"),
    "interrupted (Ctrl-C)": Case(("free", SIMPLE, "--out", "{out}"), 130, r"interrupted; the output folder keeps its previous",
                                 "previous", setup="previous+interrupt"),
}


def _setup(case: Case, out: Path, monkeypatch) -> dict | None:
    """Prepare the folder for a case; returns its snapshot (None: absent)."""
    s = case.setup
    if s == "sys":
        try:
            os.mkdir("/sys/irsfusion-fault-matrix")
        except OSError:
            pass  # read-only, as expected
        else:
            os.rmdir("/sys/irsfusion-fault-matrix")
            pytest.skip("/sys is writable here")
    if s == "chmod":
        if os.geteuid() == 0:
            pytest.skip("root ignores permission bits")
        write_previous(out)
        out.chmod(0o555)
    if s.startswith("previous"):
        write_previous(out)
    if s == "empty":
        out.mkdir()
    if s == "foreign":
        out.mkdir()
        (out / "mine.txt").write_text("the user's notes\n")
    if s == "own_free":
        out.mkdir()
        (out / "free.csv").write_text("t_s,my_column\n0,1\n")
    if s == "edited":
        write_previous(out)
        with open(out / "free.csv", "a") as f:
            f.write("0,0\n")  # the user appended a row: no longer the file irsfusion wrote
    if s == "user_pdf":
        write_previous(out)
        (out / "report.pdf").write_bytes(b"%PDF-1.4 the user's own\n")
    if s.endswith("diskfull"):
        real = outputs.atomic_write
        calls = []

        def full(path, write):
            calls.append(path)
            if len(calls) < 2:
                return real(path, write)

            def partial(tmp):
                Path(tmp).write_bytes(b"t_s,lat_deg\n0.0,36.7")
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            return real(path, partial)
        monkeypatch.setattr(outputs, "atomic_write", full)
    if s.endswith("locked"):
        holder = outdir.Transaction(out, command="other")
        holder.__enter__()
        monkeypatch.setattr(sys.modules[__name__], "_holder", holder, raising=False)
    if s.endswith(("bug", "interrupt", "oom")):
        from irsfusion import pipeline

        exc = {"bug": RuntimeError("injected fault"), "interrupt": KeyboardInterrupt(),
               "oom": MemoryError()}[s.rsplit("+", 1)[-1]]

        def boom(*a, **k):
            raise exc
        monkeypatch.setattr(pipeline, "run_free_inertial", boom)
    for k, v in case.env:
        monkeypatch.setenv(k, v)
    return snapshot(out)


@pytest.mark.parametrize("name", list(CASES))
def test_fault_matrix(name, inputs, tmp_path, capsys, monkeypatch):
    case = CASES[name]
    out = tmp_path / "out"
    before = _setup(case, out, monkeypatch)
    argv = [a.replace("{in}", str(inputs)).replace("{out}", str(out)).replace("{port}", str(closed_port()))
            for a in case.argv]
    t0 = time.perf_counter()
    rc, text = run_cli(argv, capsys)
    elapsed = time.perf_counter() - t0
    holder = getattr(sys.modules[__name__], "_holder", None)
    if holder is not None:
        holder.__exit__(RuntimeError, RuntimeError("released"), None)
        monkeypatch.delattr(sys.modules[__name__], "_holder")
    if case.setup == "chmod":
        out.chmod(0o755)
    print(f"[{name}] exit {rc}: {text.strip().splitlines()[-1] if text.strip() else ''}")  # shown with -s / on failure
    assert (TRACEBACK in text) == case.traceback, text  # the guard: no traceback unless --debug
    assert rc == case.status, text
    assert re.search(case.message, text.strip(), re.MULTILINE), text
    if case.status == 2 and case.setup == "":
        assert elapsed < 10.0  # refused upfront (the unreachable scheduler within its 3-s connect timeout)
    after = snapshot(out)
    if case.folder == "absent":
        assert after is None
    elif case.folder in ("previous", "unchanged"):
        assert after == before
    elif case.folder == "new":
        assert after != before and is_complete(out)
        assert not (out / "aided.csv").exists()  # the previous set's aided.csv does not survive a free run
    elif case.folder == "new+kept":
        assert is_complete(out) is False  # the user's file is kept, so not only irsfusion's set...
        assert outdir.foreign_files(out) == ["mine.txt"] and (out / "mine.txt").read_text() == "the user's notes\n"
        assert (out / "free.csv").is_file() and "free.csv" in outdir.read_manifest(out)
    if out.parent.exists():
        assert leftovers(out) == [] and not (out.parent / f".{out.name}.irsfusion-lock").exists()


def test_case_count_in_readme():
    """The fault-tolerance page (docs/fault-tolerance.md, the README's former fault-table section)
    states this file's case count."""
    text = (repo_root() / "docs" / "fault-tolerance.md").read_text()
    n = len(CASES) + len(KILL_POINTS) + len(RANDOM_KILL_FRACTIONS) + 5  # + the five separate tests below
    assert f"{n} cases" in text, n


# ---- cases needing a subprocess ----------------------------------------------------------------


def _cli_proc(argv, env=None, preexec_fn=None):
    e = dict(os.environ, PYTHONPATH=SRC + os.pathsep + os.environ.get("PYTHONPATH", ""), **(env or {}))
    return subprocess.Popen([PY, "-m", "irsfusion.cli", *map(str, argv)], env=e, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=preexec_fn)


def test_file_too_large_leaves_the_previous_set(inputs, tmp_path):
    """RLIMIT_FSIZE in a subprocess: the write fails with EFBIG midway (free.csv at every IMU
    sample is ~0.5 MB, the limit 64 kB); the previous set stays, exit 2, no traceback."""
    out = tmp_path / "out"
    before = write_previous(out)

    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (64 * 1024, 64 * 1024))
    p = _cli_proc(["free", inputs / "tiny.toml", "--out", out, "--output-rate-hz", "0", "--quiet"], preexec_fn=limit)
    stdout, stderr = p.communicate(timeout=300)
    assert TRACEBACK not in stdout + stderr
    assert p.returncode == 2, stderr
    assert re.search(r"--out .*: writing free\.csv failed \(File too large\); the folder keeps its previous outputs", stderr), stderr
    assert snapshot(out) == before and leftovers(out) == []


KILL_POINTS = ["stage-created", "wrote:free.csv", "wrote:summary.json", "manifest-written", "before-swap",
               "after-swap", "fallback:before-second-rename"]
#: SIGKILL at these fractions (seeded: numpy default_rng(16); 0.3-1.05, weighted to the writing at the
#: end) of the time a run takes from creating its temporary folder to its end (compute, writing,
#: swap; measured by the fixture ``tail_s``); above 1 the run has finished.
RANDOM_KILL_FRACTIONS = [float(x) for x in __import__("numpy").random.default_rng(16).uniform(0.3, 1.05, size=6).round(3)]


def _fork_cli(argv, env, log: Path) -> int:
    """The CLI in a forked child of this (already imported) process, stdout and stderr to ``log``;
    returns its pid. A fork keeps the SIGKILL rows fast (no 6-s interpreter and kernel start)."""
    pid = os.fork()
    if pid == 0:  # the child: never returns into pytest
        rc = 1
        try:
            os.environ.update(env)
            fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
            os.dup2(fd, 1)
            os.dup2(fd, 2)
            sys.stdout = open(1, "w", closefd=False)
            sys.stderr = open(2, "w", closefd=False)
            rc = main([str(a) for a in argv])
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(rc)
    return pid


def _wait_flag(pid: int, flag: Path, limit_s: float = 120.0) -> None:
    t0 = time.time()
    while not flag.exists():
        done, status = os.waitpid(pid, os.WNOHANG)
        assert done == 0, f"the run ended (status {status}) before its pause point"
        assert time.time() - t0 < limit_s
        time.sleep(0.01)


def _kill(pid: int) -> None:
    os.kill(pid, signal.SIGKILL)
    _, status = os.waitpid(pid, 0)
    assert os.WIFSIGNALED(status) or os.WIFEXITED(status)


def _state(out: Path, before: dict, new: dict) -> str:
    snap = snapshot(out)
    if snap is None:
        return "none"
    if snap == before:
        return "previous"
    if is_complete(out) and _without_manifest(snap) == new:
        return "new"
    return "MIXED"


def _without_manifest(snap):
    return None if snap is None else {k: v for k, v in snap.items() if k != outdir.MANIFEST}


@pytest.fixture(scope="module")
def new_set(inputs, tmp_path_factory):
    """The complete set of the killed command, run to its end (seeded: the same bytes every run)."""
    out = tmp_path_factory.mktemp("ref") / "out"
    assert main(["free", str(inputs / "tiny.toml"), "--out", str(out), "--quiet"]) == 0
    return _without_manifest(snapshot(out))


@pytest.mark.parametrize("point", KILL_POINTS)
def test_sigkill_at_a_write_point(point, inputs, tmp_path, new_set, capsys):
    """SIGKILL at a named write point: the previous complete set before the swap, the new complete
    set after it; after the first rename of the fallback swap (no RENAME_EXCHANGE) no folder, and
    the next run into it restores the previous set before it writes. Never a mix, never a stale lock."""
    out = tmp_path / "out"
    before = write_previous(out)
    flag = tmp_path / "paused"
    env = {outdir.PAUSE_ENV: point.removeprefix("fallback:"), outdir.PAUSE_FILE_ENV: str(flag), "IRSFUSION_PAUSE_S": "600"}
    if point.startswith("fallback:"):
        env["IRSFUSION_NO_RENAME_EXCHANGE"] = "1"
    pid = _fork_cli(["free", inputs / "tiny.toml", "--out", out, "--quiet"], env, tmp_path / "log")
    _wait_flag(pid, flag)
    _kill(pid)
    state = _state(out, before, new_set)
    if point == "after-swap":
        assert state == "new"
    elif point == "fallback:before-second-rename":
        assert state == "none"
        with outdir.Transaction(out, command="recover"):
            assert snapshot(out) == before  # restored before anything is written
    else:
        assert state == "previous"
    # the killed run left no stale lock: the next run goes through and removes the temporary folders
    rc, text = run_cli(["free", inputs / "tiny.toml", "--out", out, "--quiet"], capsys)
    assert rc == 0 and TRACEBACK not in text, text
    assert _without_manifest(snapshot(out)) == new_set and leftovers(out) == []


@pytest.fixture(scope="module")
def tail_s(inputs, tmp_path_factory):
    """Seconds from the temporary folder's creation to the end of a forked run (median of 3)."""
    times = []
    for i in range(3):
        d = tmp_path_factory.mktemp("tail")
        flag = d / "started"
        pid = _fork_cli(["free", inputs / "tiny.toml", "--out", d / "out", "--quiet"],
                        {outdir.PAUSE_ENV: "stage-created", outdir.PAUSE_FILE_ENV: str(flag), "IRSFUSION_PAUSE_S": "0"},
                        d / "log")
        _wait_flag(pid, flag)
        t0 = time.perf_counter()
        os.waitpid(pid, 0)
        times.append(time.perf_counter() - t0)
    return sorted(times)[1]


@pytest.mark.parametrize("fraction", RANDOM_KILL_FRACTIONS)
def test_sigkill_after_a_random_delay(fraction, inputs, tmp_path, new_set, tail_s):
    """SIGKILL a seeded random time after the run created its temporary folder: the previous
    complete set or the new one, never a mix (the exchange-based swap leaves no 'none' window)."""
    out = tmp_path / "out"
    before = write_previous(out)
    flag = tmp_path / "started"
    pid = _fork_cli(["free", inputs / "tiny.toml", "--out", out, "--quiet"],
                    {outdir.PAUSE_ENV: "stage-created", outdir.PAUSE_FILE_ENV: str(flag), "IRSFUSION_PAUSE_S": "0"},
                    tmp_path / "log")
    _wait_flag(pid, flag)
    time.sleep(fraction * tail_s)
    _kill(pid)
    state = _state(out, before, new_set)
    print(f"killed {fraction * tail_s:.3f} s of {tail_s:.3f} s after stage-created: {state}")
    assert state in ("previous", "new"), state


def test_sigkill_of_a_real_subprocess(inputs, tmp_path, new_set):
    """The same guarantee through a separate interpreter (python -m irsfusion.cli), killed in the
    middle of writing (after free.csv, before summary.json)."""
    out = tmp_path / "out"
    before = write_previous(out)
    flag = tmp_path / "paused"
    p = _cli_proc(["free", inputs / "tiny.toml", "--out", out, "--quiet"],
                  env={outdir.PAUSE_ENV: "wrote:free.csv", outdir.PAUSE_FILE_ENV: str(flag)})
    t0 = time.time()
    while not flag.exists():
        assert p.poll() is None, p.communicate()
        assert time.time() - t0 < 300
        time.sleep(0.05)
    p.send_signal(signal.SIGKILL)
    p.communicate()
    assert _state(out, before, new_set) == "previous"


def test_two_concurrent_runs_never_interleave(inputs, tmp_path, new_set, capsys):
    """Two runs into one folder: the second is refused at once while the first holds the lock
    (exit 2, the holder's pid named); the first then completes its set alone."""
    out = tmp_path / "out"
    flag = tmp_path / "paused"
    pid = _fork_cli(["free", inputs / "tiny.toml", "--out", out, "--quiet"],
                    {outdir.PAUSE_ENV: "wrote:free.csv", outdir.PAUSE_FILE_ENV: str(flag), "IRSFUSION_PAUSE_S": "3"},
                    tmp_path / "log")
    _wait_flag(pid, flag)
    rc, text = run_cli(["free", inputs / "tiny.toml", "--out", out, "--quiet", "--seed", "7"], capsys)
    assert rc == 2 and re.search(rf"another irsfusion run is writing this folder \(pid {pid} on ", text), text
    assert TRACEBACK not in text
    _, status = os.waitpid(pid, 0)
    assert os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0, (tmp_path / "log").read_text()
    assert _without_manifest(snapshot(out)) == new_set and leftovers(out) == []


def test_report_adds_to_a_run_folder_as_one_set(inputs, tmp_path, capsys):
    """report on a compare folder: the PDF and its two tables join the run's files in one
    transaction; the manifest then lists all of them."""
    out = tmp_path / "cmp"
    rc, text = run_cli(["compare", inputs / "tiny.toml", "--out", out, "--quiet"], capsys)
    assert rc == 0, text
    run_files = set(outdir.read_manifest(out))
    rc, text = run_cli(["report", out, "--quiet"], capsys)
    assert rc == 0 and TRACEBACK not in text, text
    assert is_complete(out) and leftovers(out) == []
    assert set(outdir.read_manifest(out)) == run_files | {"report.pdf", "report_summary.csv", "report_outages.csv"}
    assert f"wrote {out}/report.pdf" in text


def test_report_of_a_scenario_is_one_set(inputs, tmp_path, capsys, monkeypatch):
    """report SCENARIO: by default its run folder reports/NAME/ with the PDF inside is one set;
    with -o FILE.pdf the run folder FILE_run/ is one set and the PDF and its tables sit beside it."""
    monkeypatch.chdir(tmp_path)  # the default run folder is ./reports/NAME under the current folder
    rc, text = run_cli(["report", inputs / "tiny.toml", "--quiet"], capsys)
    assert rc == 0 and TRACEBACK not in text, text
    run_dir = tmp_path / "reports" / "tiny"
    assert is_complete(run_dir) and leftovers(run_dir) == []
    assert {"report.pdf", "report_summary.csv", "summary.json", "aided.csv"} <= set(outdir.read_manifest(run_dir))
    pdf = tmp_path / "x" / "r.pdf"
    rc, text = run_cli(["report", inputs / "tiny.toml", "-o", pdf, "--quiet"], capsys)
    assert rc == 0, text
    assert is_complete(pdf.with_name("r_run")) and pdf.is_file() and (pdf.parent / "r_summary.csv").is_file()
    assert "report.pdf" not in outdir.read_manifest(pdf.with_name("r_run"))
