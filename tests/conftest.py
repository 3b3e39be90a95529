import os

import pytest

from irsfusion import blasthreads

# the test process is irsfusion's own, as the command line's: one BLAS thread for the session (set
# before numpy loads; importing irsfusion itself no longer sets it, blasthreads.py)
blasthreads.configure_process()

from irsfusion import trajectory  # noqa: E402
from irsfusion.scenario import load_scenario  # noqa: E402


def _compile_once_across_workers():
    """Under pytest-xdist (the README's ``-n 2``) the workers share one numba cache folder
    (irsfusion.jitcache). numba writes each file of it atomically (a temporary file, then
    os.replace: numba.core.caching._open_for_write) but the index of a kernel is read, extended and
    written without a lock (IndexDataCacheFile.save): two workers saving two signatures of one
    kernel at once can both pick data file number 1, and the index then names the other
    signature's code (numba issue 10128: a file lock is the maintainers' suggested fix). Two
    workers reaching a kernel at once on an empty cache would also both compile it. So each
    compile of a cached kernel holds an exclusive flock on a file beside the kernel's index: the
    second worker waits, then loads what the first one saved (compiled once per test run).
    numba's in-process compiler lock is taken first, so threads of one worker cannot deadlock on
    it; across workers a wait can only follow a call edge (kernel -> callee), and call graphs of
    kernels have no cycles, so no two workers wait for each other."""
    import fcntl
    import os

    from numba.core import dispatcher, sigutils
    from numba.core.compiler_lock import global_compiler_lock

    original = dispatcher.Dispatcher.compile
    held = set()  # index files whose lock this worker holds (re-entry: nested compile of the same kernel)

    def compile(self, sig):
        index = getattr(getattr(getattr(self, "_cache", None), "_cache_file", None), "_index_path", None)
        if index is None:  # cache=False: nothing on disk to share
            return original(self, sig)
        with global_compiler_lock:
            args, _ = sigutils.normalize_signature(sig)
            if tuple(args) in self.overloads or index in held:
                return original(self, sig)
            try:
                os.makedirs(os.path.dirname(index), exist_ok=True)
                fh = open(index + ".lock", "a")
            except OSError:  # a cache folder this worker cannot write: numba itself then caches nothing
                return original(self, sig)
            with fh:  # closing the file releases the lock
                fcntl.flock(fh, fcntl.LOCK_EX)
                held.add(index)
                try:
                    return original(self, sig)
                finally:
                    held.discard(index)

    dispatcher.Dispatcher.compile = compile


if os.environ.get("PYTEST_XDIST_WORKER") and os.name == "posix":
    _compile_once_across_workers()


@pytest.fixture(scope="session")
def algiers():
    return load_scenario(None)


@pytest.fixture(scope="session")
def algiers_truth(algiers):
    """Truth of the default one-hour flight (generated once per test session)."""
    return trajectory.generate(algiers.initial, algiers.segments, algiers.dt)


def nav0_of(truth, k=0):
    return truth.nav_state(k)
