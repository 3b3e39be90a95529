"""The README stays a first-day page that tells the truth: at most 250 lines, two quick-start
commands, every command in it either run by CI (`.ci/run`) or a valid command of the project
(the CLI's own parser accepts it, the script and its options exist), every link to a page that
exists. The Python snippet itself is run by tests/test_examples.py."""

import re
import shlex

import pytest

from _repo import repo_root

ROOT = repo_root()
README = (ROOT / "README.md").read_text()
CI = (ROOT / ".ci" / "run").read_text()


def _bash_blocks(text):
    return re.findall(r"```bash\n(.*?)```", text, re.S)


def _commands(text):
    """Every shell command of the README's bash blocks, split at && (comments dropped)."""
    out = []
    for block in _bash_blocks(text):
        for line in block.splitlines():
            line = line.split(" #")[0].strip()
            if line:
                out += [c.strip() for c in line.split("&&")]
    return out


def test_readme_is_short():
    assert len(README.splitlines()) <= 250


def test_quick_start_has_two_commands():
    sec = README[README.index("## Quick start"):README.index("## Install as a wheel")]
    blocks = _bash_blocks(sec)
    assert len(blocks) == 2 and all(len(b.strip().splitlines()) == 1 for b in blocks), blocks
    setup, tests = (b.strip() for b in blocks)
    assert setup.endswith("irsfusion report") and "pip install -e '.[test,cluster]'" in setup
    # CI installs the same extras and runs the same test command
    assert "pip install --quiet -e '.[test,cluster" in CI
    assert tests == ".venv/bin/python -m pytest -q -n 2 --dist loadfile"
    assert "\n.venv/bin/python -m pytest -q -n 2 --dist loadfile\n" in CI


def test_every_irsfusion_command_parses():
    """Each `irsfusion ...` of the README (bash blocks and the command table) is accepted by the
    CLI's parser; the subcommands are the ones CI runs from the wheel."""
    from irsfusion import cli

    ap = cli.build_parser()
    cmds = [c for c in _commands(README) if re.search(r"(^|/)irsfusion ", c)]
    table = re.findall(r"^\| `(irsfusion [^`]*)` \|", README, re.M)
    assert len(cmds) >= 3 and len(table) >= 7
    for c in cmds + table:
        argv = shlex.split(c.replace("\\|", "|"))
        argv = argv[[i for i, a in enumerate(argv) if a.endswith("irsfusion")][0] + 1:]
        # the table's syntax: [OPTIONAL] and A|B alternatives -> the first concrete form
        argv = [re.sub(r"\|.*", "", a).strip("[]") for a in argv if not re.fullmatch(r"\[?[A-Z_.\-|]+\]?", a)]
        argv = [a for a in argv if a]
        if not argv:  # `irsfusion report` with no argument
            argv = ["report"]
        fill = {"--out": "DIR", "-o": "FILE.pdf", "--runs": "2", "--error-model": "psi"}
        fixed = []
        for i, a in enumerate(argv):
            fixed.append(a)
            if a in fill and (i + 1 == len(argv) or argv[i + 1].startswith("-")):
                fixed.append(fill[a])
        needs = {"montecarlo": "short", "run": "run.toml", "examples": "demo"}  # their positional argument is required
        if fixed[0] in needs and (len(fixed) == 1 or fixed[1].startswith("-")):
            fixed.insert(1, needs[fixed[0]])
        try:
            ap.parse_args(fixed)
        except SystemExit as e:  # argparse's error exit
            pytest.fail(f"README command {c!r} (as {fixed}) is refused by the CLI parser: exit {e.code}")
        assert f'"$IRS" {fixed[0]}' in CI, f"CI does not run `irsfusion {fixed[0]}` from the wheel"


def test_scripts_and_options_exist():
    """`python benchmarks/X.py --opt` and `python examples/X.py --opt` of the README: the script
    exists and defines the option."""
    found = re.findall(r"`python ((?:benchmarks|examples)/[\w.]+\.py)([^`]*)`", README)
    assert found
    for script, opts in found:
        src = (ROOT / script).read_text()
        for opt in re.findall(r"--[\w-]+", opts):
            assert f'"{opt}"' in src, f"{script} has no option {opt}"


def test_links_exist():
    for target in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", README):
        if "://" in target:
            continue
        assert (ROOT / target).exists(), target
