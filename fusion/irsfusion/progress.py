"""Progress reporting of the command line (stderr): phases, bars with rate and ETA, and the
one-time notice that the compiled kernels are being built.

Only the command layer creates a :class:`Progress`; the computing functions take an optional
plain callback (``progress(done, total)`` or ``progress(message)``) and know nothing of it.

On a terminal the bars are tqdm bars. When stderr is not a terminal (a redirected run, a
cluster job, a CI log) the same tqdm meter is written as plain lines, at most one every
``interval_s`` seconds (default :data:`PLAIN_INTERVAL_S`, 10 s) plus the last one, so a log file gets a readable trace with
rate and ETA instead of carriage returns. ``quiet`` silences everything.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

# Modules whose kernels are compiled with numba(cache=True) on their first call: the truth
# generator (simulation), the mechanization (free-inertial) and the filter loop (aided). A command
# probes the modules it will run; one without a cache index newer than its source compiles.
PROBE_SIMULATE = ("trajectory",)
PROBE_FREE = ("trajectory", "strapdown")
PROBE_AIDED = ("trajectory", "strapdown", "filtercore")
# + the cache folder; 28-30 s of CPU on an idle machine (benchmarks/bench_compile.py), 49-106 s wall seen
# on the 2 shared cores under load (issues 25, 26)
COMPILE_NOTICE = "compiling numba kernels once: about 30 s of CPU, 1-2 min on a busy 2-core machine"
COMPILE_CPU_S = 30.0  # the CPU seconds of COMPILE_NOTICE (benchmarks/bench_compile.py, compare short)


def compile_estimate(load: float | None = None, cores: int | None = None, cpu_s: float = COMPILE_CPU_S) -> str:
    """How long the compile will take on this machine now, for the notice: ``cpu_s`` stretched by
    the share of a core a new CPU-bound process gets at the 1-min load average (``load`` other
    runnable processes on ``cores`` cores: min(1, cores / (load + 1)), the fair share of the
    scheduler); "" when the load is not known (os.getloadavg: not on Windows). Measured on this
    2-core machine: load 8 -> 109 s wall (estimate 135 s), load 17 -> 252 s (estimate 283 s)."""
    import os

    if load is None:
        try:
            load = os.getloadavg()[0]
        except (AttributeError, OSError):
            return ""
    cores = cores or os.cpu_count() or 1
    wall = cpu_s / min(1.0, cores / (load + 1.0))
    return (f"; now about {wall / 60:.0f} min wall (load average {load:.1f} on {cores} cores)" if wall >= 90
            else f"; now about {wall:.0f} s wall (load average {load:.1f} on {cores} cores)")


PLAIN_INTERVAL_S = 10.0  # at most one plain progress line per bar every this many seconds (not a terminal)
HEARTBEAT_S = 5.0  # while numba compiles, a line at least this often (issue 26: at least every 10 s)
HEARTBEAT_IDLE_S = 60.0  # the heartbeat ends after this long without a compile
HEARTBEAT_THREAD = "irsfusion-compile-heartbeat"


class CompileHeartbeat:
    """Lines while numba compiles: every ``interval_s`` during a compile, ``emit`` gets
    "compiling numba kernels: MODULE.FUNCTION (N compiled, T s)", the outermost kernel being
    compiled (the group: its callees compile inside it) and the count of kernels compiled so far.
    It listens to numba's own compile events (``numba:compile``, numba.core.event) and ends by
    itself after ``idle_s`` without a compile, so a long-lived process (a notebook) keeps no
    listener. One per process: :meth:`start` does nothing while another one runs."""

    def __init__(self, emit, interval_s: float = HEARTBEAT_S, idle_s: float = HEARTBEAT_IDLE_S):
        import threading

        self.emit, self.interval_s, self.idle_s = emit, interval_s, idle_s
        self.depth, self.done, self.group, self.t_first, self.t_last = 0, 0, "", None, time.perf_counter()
        self._stop = threading.Event()
        self._thread = None
        self._listener = None

    def _on_start(self, event):
        if self.depth == 0:
            disp = event.data.get("dispatcher") if isinstance(event.data, dict) else None
            f = getattr(disp, "py_func", None)
            mod = getattr(f, "__module__", "") or ""
            self.group = f"{mod.rsplit('.', 1)[-1]}.{getattr(f, '__qualname__', '?')}" if f is not None else "?"
            if self.t_first is None:
                self.t_first = time.perf_counter()
        self.depth += 1

    def _on_end(self, event):
        self.depth = max(0, self.depth - 1)
        self.done += 1
        self.t_last = time.perf_counter()

    def _run(self):
        from numba.core import event as ev

        seen = 0  # kernels compiled at the last tick: one that found no compile running but kernels
        try:  # compiled since the last line still writes one (no silence of two ticks between kernels)
            while not self._stop.wait(self.interval_s):
                now = time.perf_counter()
                if self.depth > 0 or self.done != seen:
                    seen = self.done
                    try:
                        self.emit(f"compiling numba kernels: {self.group} ({self.done} compiled, "
                                  f"{now - self.t_first:.0f} s)")
                    except (ValueError, OSError):  # its stream was closed (the command that started it
                        break  # ended; a later compile in the process is another's): no more lines
                elif now - self.t_last > self.idle_s:
                    break
        finally:
            ev.unregister("numba:compile", self._listener)

    def start(self, force: bool = False) -> "CompileHeartbeat":
        """Listen and start the thread, unless another heartbeat runs in the process (``force``:
        start anyway, for the tests)."""
        import threading

        from numba.core import event as ev

        if not force and any(t.name == HEARTBEAT_THREAD and t.is_alive() for t in threading.enumerate()):
            return self
        hb = self

        class _Listener(ev.Listener):
            def on_start(self, event):
                hb._on_start(event)

            def on_end(self, event):
                hb._on_end(event)

        self._listener = _Listener()
        ev.register("numba:compile", self._listener)
        global _active
        _active = self
        self._thread = threading.Thread(target=self._run, name=HEARTBEAT_THREAD, daemon=True)
        self._thread.start()
        import atexit

        atexit.register(self._stop.set)  # no line from a daemon thread while the interpreter ends
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()


_active = None  # the heartbeat started last in this process (forward's channel)


def forward(msg: str) -> None:
    """``msg`` through the running compile heartbeat's channel (stderr of the command line, the
    irsfusion logger of the API), nothing when none runs (quiet): the lines of the second compile
    process (irsfusion.coldsplit)."""
    hb = _active
    if hb is not None and hb._thread is not None and hb._thread.is_alive():
        try:
            hb.emit(msg)
        except (ValueError, OSError):  # its stream was closed
            pass


def _cache_dirs() -> list[Path]:
    """Where numba keeps the on-disk cache of this package's kernels: the folder chosen by
    :mod:`irsfusion.jitcache` (NUMBA_CACHE_DIR, else the per-user cache)."""
    from .jitcache import cache_dir

    return [cache_dir()]


def _source_stamp(src: Path):
    """numba's freshness stamp of a source file as its cache index stores it (numba >= 0.60: a
    hash of the file's content, ``numba.core.caching._hash_source_file``), or None where this
    numba has no such function (then the index's modification time is compared instead)."""
    try:
        from numba.core.caching import _hash_source_file
    except ImportError:
        return None
    st = src.stat()
    return _hash_source_file(str(src), st.st_mtime, st.st_size)


def _index_stamp(p: Path):
    """The source stamp stored in numba's cache index ``p`` (a ``.nbi``: the numba version
    pickled, then (stamp, overloads) pickled), or None when unreadable."""
    import pickle

    try:
        with open(p, "rb") as f:
            pickle.load(f)
            return pickle.loads(f.read())[0]
    except Exception:  # a partly written or foreign file: not a usable entry
        return None


def _module_cached(module: str) -> bool:
    """Whether numba's cache holds an index of ``module``'s kernels for its current source: the
    index's stamp equal to the source's (a copy of the same source elsewhere, e.g. a fresh clone
    at a path used before, hits the cache even though its files are newer than the index)."""
    src = Path(__file__).parent / f"{module}.py"
    try:
        mtime = src.stat().st_mtime
        stamp = _source_stamp(src)
    except OSError:
        return True
    for d in _cache_dirs():
        if d.name != "__pycache__":
            from .jitcache import source_cache_dir

            d = d / source_cache_dir(src).name  # numba's subfolder of this source directory
        if not d.is_dir():
            continue
        for p in d.glob(f"{module}.*.nbi"):
            try:
                if (stamp is not None and _index_stamp(p) == stamp) or (stamp is None and p.stat().st_mtime >= mtime):
                    return True
            except OSError:
                continue
    return False


def kernels_cached(modules=PROBE_AIDED) -> bool:
    """Whether compiled kernels of every module in ``modules`` are on disk, newer than their
    source (numba recompiles when the source changed)."""
    return all(_module_cached(m) for m in modules)


class _Lines:
    """A file-like target for tqdm that turns each carriage-return refresh into one line."""

    def __init__(self, stream):
        self.stream = stream

    def write(self, text):
        text = text.replace("\r", "").strip()
        if text:
            self.stream.write(text + "\n")

    def flush(self):
        self.stream.flush()


class _Silent:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def update(self, n=1):
        pass

    def set_postfix_str(self, s):
        pass

    def __call__(self, done, total=None):
        pass


class _Bar:
    """A tqdm bar; call it as ``bar(done, total)`` (an absolute count) or ``bar.update(n)``."""

    def __init__(self, tqdm_bar):
        self.bar = tqdm_bar

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.bar.close()
        return False

    def update(self, n=1):
        self.bar.update(n)

    def set_postfix_str(self, s):
        self.bar.set_postfix_str(s, refresh=False)

    def __call__(self, done, total=None):
        if total is not None and total != self.bar.total:
            self.bar.total = total
        self.bar.update(done - self.bar.n)


class Progress:
    """Phases and bars on ``stream`` (stderr). ``phase(msg)`` prints ``[  12.3 s] msg``."""

    def __init__(self, quiet: bool = False, stream=None, interval_s: float | None = None):
        self.stream = stream if stream is not None else sys.stderr
        self.quiet = quiet
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.interval_s = PLAIN_INTERVAL_S if interval_s is None else interval_s
        self.t0 = time.perf_counter()

    def phase(self, msg: str) -> None:
        if not self.quiet:
            print(f"[{time.perf_counter() - self.t0:7.1f} s] {msg}", file=self.stream, flush=True)

    __call__ = phase

    def compile_notice(self, modules=PROBE_AIDED) -> bool:
        """Say so when the command's first call will compile kernels (cold numba cache); True when
        it did (the command line then starts the second compile process: cli._Progress)."""
        if self.quiet or kernels_cached(modules):
            return False
        from .jitcache import cache_dir

        self.phase(f"{COMPILE_NOTICE}{compile_estimate()} (cached in {cache_dir()})")
        CompileHeartbeat(self.phase).start()  # a line every few seconds while it compiles
        return True

    def bar(self, total, desc: str, unit: str = "it", unit_scale=False):
        """A bar with rate and ETA (a context manager); silent with ``quiet``."""
        if self.quiet:
            return _Silent()
        from tqdm import tqdm

        if self.tty:
            b = tqdm(total=total, desc=desc, unit=unit, unit_scale=unit_scale, file=self.stream, leave=True,
                     dynamic_ncols=True)
        else:
            b = tqdm(total=total, desc=desc, unit=unit, unit_scale=unit_scale, file=_Lines(self.stream), ncols=100,
                     mininterval=self.interval_s, maxinterval=self.interval_s, miniters=1, ascii=True, leave=True)
        return _Bar(b)
