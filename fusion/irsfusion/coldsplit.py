"""A cold first compile split over two processes (issue 26: the whole cold ``compare short``
<= 40 s wall on the 2-core machine).

The aided loop's first call, ``measurements.gps.gps_run``, compiles the whole NED filter inside
it (about 80 % of a cold ``compare short``'s compile, one process, one core). When that compile
is ahead (gps_run not compiled in this process, no fresh cache index of it on disk) and a core
is free (:func:`_allowed`; ``IRSFUSION_PARALLEL_COMPILE`` "1" / "0" forces it on / off),
:func:`start` hands some of gps_run's callees,
with the exact type signatures gps_run will call them with (:func:`gps_run_callees`), to a child
process that compiles them into the shared numba cache (``cache=True``) while this process goes on
with gps_run's own compile. When this process's compile reaches one of those callees it takes
the callee's compile lock (:func:`irsfusion.jitcache.install_compile_lock`): it waits while the
child compiles it, then loads it from the cache, or, when the child has not started on it (or
failed, or was killed), compiles it itself. So the child can only save time: a wrong or stale
signature is compiled by the child for nothing (this process compiles what it needs), a child
that fails leaves no cache entry, and numba's cache is keyed by the signature and checked against
the source, so what this process loads is exactly what it would have compiled (a cached kernel
carries its LLVM bitcode for the caller's link: numba.core.codegen,
``serialize_using_object_code``). Outputs are byte-identical to a serial compile (tested).

Which callees: the Van Loan step (``vanloan.discretize_into``, deep inside the propagation: this
process reaches it about a quarter into gps_run's compile, so the child, started first on it,
holds its lock by then), then the GPS epoch's rows and gates (``measurements.gps.gps_epoch_ws``)
and the Kalman update (``kalman.joseph_update_ws``), which gps_run types after the propagation.
Measured split (``benchmarks/bench_coldsplit.py``, cold ``compare short``, load 5-17): the child
24.8-25.9 s of CPU, this process 38.7-39.8 s against 49.4-60.8 s alone, and it never waited for
the child's locks. This attacks the wall time on a machine with a free core only; the CPU of the
two together is more than one process's (docs/validation.md).

The child's progress lines go through this process's compile heartbeat
(:func:`irsfusion.progress.forward`): on stderr for the command line, to the ``irsfusion`` logger
through the API, nothing when quiet.
"""

from __future__ import annotations

import os
import sys
import threading
import time

ENV = "IRSFUSION_PARALLEL_COMPILE"  # "1": always split the cold compile, "0": never; unset: when a core is free

# the child: import irsfusion (its cache folder and compile lock), read the jobs, compile each
CHILD = r"""
import importlib, os, pickle, sys, time
import irsfusion  # noqa: F401  (jitcache: the cache folder and the compile lock)
for module in sys.argv[2:]:  # imported while the parent works out the signatures
    importlib.import_module(module)
if os.name == "posix":  # a parent that never sends jobs (its workers run the loop): end after a while
    import select
    if not select.select([sys.stdin.buffer], [], [], float(sys.argv[1]))[0]:
        raise SystemExit(0)
data = sys.stdin.buffer.read()
jobs = pickle.loads(data) if data else []  # nothing: the parent needed no split
for module, qualname, sig in jobs:
    disp = getattr(importlib.import_module(module), qualname)
    name = module.replace("irsfusion.", "") + "." + qualname
    print(f"start {name}", flush=True)
    t0 = time.process_time()
    disp.compile(sig)
    print(f"done {name} {time.process_time() - t0:.1f}", flush=True)
print(f"cpu {time.process_time():.2f}", flush=True)  # the child's whole CPU (benchmarks/bench_coldsplit.py)
"""
IDLE_S = 300.0  # a prestarted child that gets no jobs in this long ends (a Monte Carlo parent: its workers compile)
# the modules of gps_run_callees' kernels (the child imports them first)
CHILD_MODULES = ("irsfusion.vanloan", "irsfusion.measurements.gps", "irsfusion.kalman")


def _index_fresh(disp) -> bool:
    """Whether numba's cache holds an index of ``disp``'s kernels for its current source (numba's
    own locator's stamp against the index's: numba.core.caching)."""
    import pickle

    cache = getattr(disp, "_cache", None)
    path = getattr(getattr(cache, "_cache_file", None), "_index_path", None)
    if path is None:
        return True  # not a cached kernel: nothing to split
    try:
        stamp = cache._impl.locator.get_source_stamp()
        with open(path, "rb") as f:
            pickle.load(f)  # numba's version
            return pickle.loads(f.read())[0] == stamp
    except Exception:  # no index, or an unreadable one: a compile is ahead
        return False


def _allowed() -> bool:
    """Whether to split: opt-in, :data:`ENV` "1" (whatever the load; "0" or unset: never). Not by
    default: a loaded machine gives the second process no core of its own (5-15 % more wall,
    docs/validation.md), and the split is new (its outputs were checked equal on compare short,
    car and tight_mc, not yet across the chunked and streamed paths)."""
    how = os.environ.get(ENV, "").strip()
    if how not in ("", "0", "1"):  # a typo must not pass for "unset"
        from .config import ConfigError

        raise ConfigError(f"environment variable {ENV}: '1' (split the cold compile), '0' or unset (do not), "
                          f"got {how!r}")
    return how == "1" and (os.cpu_count() or 1) >= 2


def wanted(disp) -> bool:
    """Whether a first call of ``disp`` should split its compile: not compiled in this process, no
    fresh cache index, two or more CPUs, not switched off (:data:`ENV`)."""
    if not _allowed():
        return False
    if disp.signatures:
        return False
    return not _index_fresh(disp)


def gps_run_callees(args):
    """[(dispatcher, signature)] of the callees :func:`start` hands to the child, for the call
    ``gps_run(*args)``: the types numba gives them inside gps_run, from the values it is called
    with (the same packing as gps_run's first lines: measurements.gps.gps_run; a test checks that
    a cold call compiles exactly these signatures)."""
    import numpy as np
    from numba import typeof, types

    from . import kalman, vanloan
    from .measurements import gps
    from .state import LayoutIndex

    fb, _fb_row, _ine, pa, _k0, kcfg, _baro, _jb, _rec, epochs, t_decay, _span, gdat, scratch, ig, _h = args
    xb, pb, _nees_p = fb
    nav, P, est, prev, _dtheta, _dv, dt, _qc, work, acc = pa[:10]
    lit = kcfg[4]
    ej = epochs[2]
    n = P.shape[0]
    a2 = typeof(work[0])  # work[k] inside the kernel: a 2-d C slice of the 3-d C array
    ews = gps.epoch_workspace.py_func(n)  # the workspaces' Python bodies: the types numba gives them,
    jws = kalman.joseph_workspace.py_func(n, np.int64(6))  # without compiling them before the child starts
    f64 = types.float64
    return [
        (vanloan.discretize_into, (a2, a2, a2, a2, f64)),
        (gps.gps_epoch_ws, (typeof(nav), typeof(est), typeof(prev), typeof(dt).dtype, typeof(acc), f64,
                            typeof(t_decay), typeof(ej).dtype, types.boolean, typeof(gdat), typeof(LayoutIndex(*lit)),
                            typeof(P), typeof(scratch), typeof(ig), typeof(ews))),
        (kalman.joseph_update_ws, (typeof(np.zeros(n)), typeof(P), typeof(ews[4]), typeof(ews[6]), typeof(ews[5]),
                                   types.int64, typeof(xb), typeof(pb), typeof(jws))),
    ]


def _spawn():
    """The child process, started (its imports run), waiting for its jobs on stdin."""
    import subprocess

    from . import jitcache

    pkg_parent = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([pkg_parent] + [p for p in (env.get("PYTHONPATH") or "").split(os.pathsep)
                                                        if p])
    env[jitcache.ENV] = str(jitcache.cache_dir())  # the very folder this process uses
    env[ENV] = "0"  # the child never splits again
    return subprocess.Popen([sys.executable, "-c", CHILD, str(IDLE_S), *CHILD_MODULES], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


_prestarted = None  # a child started by prestart(), waiting for its jobs


def prestart_split(modules) -> None:
    """Start the second compile process ahead (:func:`prestart`) when ``modules`` include the
    filter loop's and its kernels are not cached (the command line's and the API's compile
    notice)."""
    from .progress import _module_cached

    if "filtercore" in modules and not _module_cached("filtercore"):
        prestart()


def prestart() -> None:
    """Start the child ahead (a command about to run the aided loop on a cold cache: its compile
    notice), so that its imports (numba, irsfusion: 1-2 s) run while this process simulates; it
    ends without work when this process sends none (its stdin closed: :func:`start`, or this
    process's exit)."""
    global _prestarted
    if _prestarted is None and _allowed():
        try:
            _prestarted = _spawn()
        except OSError:
            _prestarted = None


class Split:
    """The child process compiling its share, and the thread forwarding its progress lines."""

    def __init__(self, jobs, proc=None):
        import pickle

        self.jobs = jobs
        self.proc = proc if proc is not None else _spawn()
        self.done, self.cpu_s = {}, None  # the child's CPU s per kernel, and its whole CPU when it ended
        self.reader = threading.Thread(target=self._read, name="irsfusion-coldsplit", daemon=True)
        self.reader.start()
        self.proc.stdin.write(pickle.dumps([(d.py_func.__module__, d.py_func.__qualname__, s) for d, s in jobs]))
        self.proc.stdin.close()

    def _read(self):
        from .progress import forward

        for raw in self.proc.stdout:
            ln = raw.decode(errors="replace").split()
            if len(ln) >= 2 and ln[0] == "start":
                forward(f"compiling numba kernels in a second process: {ln[1]}")
            elif len(ln) == 2 and ln[0] == "cpu":
                self.cpu_s = float(ln[1])
            elif len(ln) >= 3 and ln[0] == "done":
                self.done[ln[1]] = float(ln[2])
                forward(f"compiled in the second process: {ln[1]} ({ln[2]} s of CPU)")

    def finish(self, timeout: float = 600.0) -> bool:
        """Wait for the child (it has finished when this process's compile ended: every kernel it
        compiles is one this process's compile waits for or compiled itself) and say whether it
        compiled everything; a failure is said on the progress channel (this process compiled what
        the child did not)."""
        from .progress import forward

        try:
            rc = self.proc.wait(timeout)
        except Exception:  # (subprocess.TimeoutExpired) a child stuck: ended, this process has what it needs
            self.proc.kill()
            rc = self.proc.wait()
        self.reader.join(5.0)
        err = self.proc.stderr.read().decode(errors="replace").strip() if self.proc.stderr else ""
        self.proc.stderr.close()
        ok = rc == 0 and len(self.done) == len(self.jobs)
        if not ok:
            last = err.splitlines()[-1] if err else f"status {rc}"
            forward(f"the second compile process failed ({last}); its kernels were compiled here")
        return ok


def _take_prestarted():
    """The prestarted child when it is still waiting (None otherwise)."""
    global _prestarted
    proc, _prestarted = _prestarted, None
    if proc is not None and proc.poll() is not None:
        return None
    return proc


def start(disp, args, callees=gps_run_callees):
    """A :class:`Split` for the first call ``disp(*args)`` when :func:`wanted`, else None (also
    when the signatures cannot be worked out or the child cannot be started: the compile then
    runs here alone, as numba's own). A prestarted child gets the jobs, or is ended (no jobs)."""
    proc = _take_prestarted()
    try:
        if wanted(disp):
            return Split(callees(args), proc)
    except Exception:  # no split: numba compiles everything in this process
        pass
    if proc is not None:
        try:
            proc.stdin.close()  # no jobs: it ends
        except OSError:
            pass
    return None
