"""One BLAS thread for irsfusion's computations, unless the user chose otherwise.

numpy's OpenBLAS (or MKL) spreads a matrix product over every core. The package's products are
small -- (n, 3) by (3, 3) at most, the rest is compiled loops -- and on a machine whose cores are
busy (a Monte Carlo campaign's two workers on two cores, a shared CI host) the worker threads
spin against each other: one (360000, 3) @ (3, 3) product measured 0.26 s with the default
threads against 0.002 s with one, on this 2-core machine under load.

Importing irsfusion changes nothing (no environment variable, no thread pool): the limit is
scoped.

* :func:`limited` -- a context manager around each function of the Python API: one BLAS thread
  inside (threadpoolctl), the previous setting restored on leaving;
* :func:`configure_process` -- for processes that are irsfusion's own (the command line, the
  Monte Carlo worker processes): ``OPENBLAS_NUM_THREADS=1`` and ``MKL_NUM_THREADS=1`` in the
  environment before numpy loads (read once, when numpy loads its BLAS), else a process-wide
  threadpoolctl limit.

A value the user set in the environment (any of :data:`VARIABLES`) is kept: no limit then.
"""

from __future__ import annotations

import contextlib
import os
import sys

VARIABLES = ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def user_chose(environ=os.environ) -> bool:
    """Whether the environment sets the BLAS threads (then irsfusion leaves them alone)."""
    return any(environ.get(v) for v in VARIABLES)


def configure_process(environ=os.environ) -> None:
    """One BLAS thread for the whole process (an irsfusion process: the command line, a worker).
    Before numpy loads: the variables; after: threadpoolctl's process-wide limit."""
    if user_chose(environ):
        return
    if "numpy" not in sys.modules:
        for var in VARIABLES:
            environ.setdefault(var, "1")
        return
    _threadpool_limits()(1, user_api="blas")


def _threadpool_limits():
    """threadpoolctl's ``threadpool_limits``, imported without its side effect on the environment:
    threadpoolctl sets ``KMP_DUPLICATE_LIB_OK=True`` at its import (for processes that load two
    Intel OpenMP runtimes), which would change the user's environment from inside a library call;
    a value the user set is kept, ours is removed."""
    had = "KMP_DUPLICATE_LIB_OK" in os.environ
    from threadpoolctl import threadpool_limits

    if not had:
        os.environ.pop("KMP_DUPLICATE_LIB_OK", None)
    return threadpool_limits


@contextlib.contextmanager
def limited():
    """One BLAS thread inside the block (threadpoolctl), restored after; nothing when the user
    set the threads (:func:`user_chose`)."""
    if user_chose():
        yield
        return
    import numpy  # noqa: F401  (threadpoolctl limits the BLAS libraries loaded: load numpy's first)

    with _threadpool_limits()(1, user_api="blas"):
        yield
