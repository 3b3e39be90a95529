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


@pytest.fixture(scope="session")
def algiers():
    return load_scenario(None)


@pytest.fixture(scope="session")
def algiers_truth(algiers):
    """Truth of the default one-hour flight (generated once per test session)."""
    return trajectory.generate(algiers.initial, algiers.segments, algiers.dt)


def nav0_of(truth, k=0):
    return truth.nav_state(k)
