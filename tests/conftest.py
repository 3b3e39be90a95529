import os

import pytest

from irsfusion import blasthreads

# the test process is irsfusion's own, as the command line's: one BLAS thread for the session (set
# before numpy loads; importing irsfusion itself no longer sets it, blasthreads.py)
blasthreads.configure_process()

from irsfusion import trajectory  # noqa: E402
from irsfusion.scenario import load_scenario  # noqa: E402


# Under pytest-xdist (the README's ``-n 2``) the workers share one numba cache folder: importing
# irsfusion (above) installs irsfusion.jitcache's compile lock (install_compile_lock: a file lock
# beside each kernel's cache index, numba issue 10128), so each kernel is compiled once per test
# run and its index stays valid; tests/test_jitcache.py tests the lock across processes.


# Test files in the order the two xdist workers should start them: the costliest first (CPU
# seconds of the file's tests, cold numba cache, measured with a process_time hook per test on
# 2026-12-24; test_examples and test_integrity_walk by their wall time on a quiet machine, their
# work is in subprocesses / real logs). pytest-xdist's loadfile scheduler hands out whole files in
# collection order (after its own sort by number of tests, which puts 2-test files of 40 s last),
# so a costly file taken last leaves the other worker idle; longest first keeps the two finish
# times within about the cost of one file (LPT rule, Graham 1969). Files not listed keep
# xdist's order (most tests first) after these. test_integrity_runfile.py (11 tests, one of them the
# real walk's bank: 26.6 s CPU after the cut to 50 s against 48.3 s before, in one run at load
# 3; at load 8-16, 33.7 / 71.2 s, with test_integrity_bank.py 51.6 s in that measurement) was
# unlisted, so xdist placed it by its number of tests, not by its cost. test_integrity_modes.py (12
# tests, three sub-filter banks, one with every pair of 13-15 satellites) was unlisted too: 63.6 s
# CPU when it is the first to need the tight filter's kernels (their compile, about 40 s), 17.9 s
# warm (2026-12-25, load 12-16, benchmarks/suite_profile.py's plugin); test_tuning_zupt.py is the
# 5-min hold's half of test_tuning.py, split off so that the two tuning fixtures run on the two
# workers (issue 26).
COSTLIEST_FIRST = (
    "test_tuning.py", "test_summaries.py", "test_examples.py", "test_integrity_modes.py", "test_fault_matrix.py",
    "test_report.py", "test_integrity_walk.py", "test_runfile.py", "test_gnss_tight.py", "test_integrity_bank.py",
    "test_tuning_zupt.py", "test_integrity_runfile.py", "test_fault_tolerance.py", "test_streamsim_gnss.py",
    "test_every_sensor.py",
    "test_campaign.py", "test_fault_matrix_inputs.py", "test_cli.py", "test_report_speed.py", "test_jitcache.py",
    "test_gnss_isb.py", "test_zupt_sway.py",
)


def pytest_configure(config):
    """Under ``--dist loadfile`` keep the order of :func:`pytest_collection_modifyitems` (xdist
    would otherwise re-sort the files by their number of tests)."""
    if getattr(config.option, "dist", "no") == "loadfile" and hasattr(config.option, "loadscopereorder"):
        config.option.loadscopereorder = False


def pytest_collection_modifyitems(session, config, items):
    """Under xdist: the files of COSTLIEST_FIRST first, in that order, then the others by their
    number of tests (xdist's own rule), each file's tests in their own order (both workers
    collect the same order: the scheduler requires it)."""
    if not os.environ.get("PYTEST_XDIST_WORKER"):
        return
    files, count = {}, {}
    for it in items:
        f = it.nodeid.split("::")[0]
        files.setdefault(f, len(files))
        count[f] = count.get(f, 0) + 1
    rank = {name: i for i, name in enumerate(COSTLIEST_FIRST)}

    def key(f):
        base = f.rsplit("/", 1)[-1]
        return (0, rank[base], 0) if base in rank else (1, -count[f], files[f])

    order = {f: i for i, f in enumerate(sorted(files, key=key))}
    items.sort(key=lambda it: order[it.nodeid.split("::")[0]])  # stable: a file's tests keep their order


@pytest.fixture(scope="session")
def algiers():
    return load_scenario(None)


@pytest.fixture(scope="session")
def algiers_truth(algiers):
    """Truth of the default one-hour flight (generated once per test session)."""
    return trajectory.generate(algiers.initial, algiers.segments, algiers.dt)


def nav0_of(truth, k=0):
    return truth.nav_state(k)
