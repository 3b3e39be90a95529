"""One BLAS thread for the process, unless the user chose otherwise.

numpy's OpenBLAS (or MKL) spreads a matrix product over every core. The package's products are
small -- (n, 3) by (3, 3) at most, the rest is compiled loops -- and on a machine whose cores are
busy (a Monte Carlo campaign's two workers on two cores, a shared CI host) the worker threads
spin against each other: one (360000, 3) @ (3, 3) product measured 0.26 s with the default
threads against 0.002 s with one, on this 2-core machine under load. The variables are read
once, when numpy loads its BLAS, so this runs at the package's import, before numpy; a value
already in the environment is kept (set OPENBLAS_NUM_THREADS yourself to override), and a
process that imported numpy before irsfusion keeps its BLAS as it was.
"""

import os

VARIABLES = ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def configure():
    for var in VARIABLES:
        os.environ.setdefault(var, "1")
