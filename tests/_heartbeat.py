"""The compile-heartbeat probe shared by tests/test_compile_heartbeat.py and tests/test_api.py: a
numba kernel nobody has compiled in this process, under the name a test looks for in the
heartbeat's lines."""

from __future__ import annotations

from numba import njit


def fresh_kernel(name: str):
    """A kernel named ``name`` (its ``__name__`` and ``__qualname__``) that nobody has compiled in
    this process (cache=False, a new function object each call): its first call compiles it,
    which takes well over a test's 10-ms heartbeat interval (type inference and LLVM: about
    0.1-1 s). It returns sum(x_i^2 - x_i / 2) (:func:`expected`)."""

    def probe(x):
        s = 0.0
        for i in range(x.shape[0]):
            s += x[i] * x[i] - 0.5 * x[i]
        return s

    probe.__name__ = probe.__qualname__ = name
    return njit(cache=False)(probe)


def expected(n: int) -> float:
    """What ``fresh_kernel(name)(np.arange(float(n)))`` returns, written out."""
    return sum(v * v - 0.5 * v for v in range(n))


def group(kernel) -> str:
    """The kernel as the heartbeat names it ("MODULE.QUALNAME", progress.CompileHeartbeat)."""
    f = kernel.py_func
    return f"{f.__module__.rsplit('.', 1)[-1]}.{f.__qualname__}"
