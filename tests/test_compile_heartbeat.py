"""The first-compile heartbeat (issue 26: a cold run prints progress at least every 10 s while
numba compiles): it follows numba's own compile events, names the kernel group being compiled,
and ends by itself when compiling stops, leaving no listener behind."""

import time

from numba.core import event as ev

from irsfusion import progress

from _heartbeat import expected, fresh_kernel, group


def test_heartbeat_names_the_kernel_while_it_compiles_then_ends():
    import numpy as np

    lines = []
    hb = progress.CompileHeartbeat(lines.append, interval_s=0.01, idle_s=0.3)
    hb.start(force=True)  # (another test's heartbeat may still be listening)
    assert hb._listener in ev._registered["numba:compile"]
    k = fresh_kernel("heartbeat_probe_kernel")
    assert k(np.arange(5.0)) == expected(5)
    assert hb.done >= 1 and hb.depth == 0
    assert any(x.startswith(f"compiling numba kernels: {group(k)} (") for x in lines), lines
    # silent once nothing compiles (after the one tick that reports the kernels compiled since the
    # last line), then the thread ends and the listener is gone
    time.sleep(0.1)
    n = len(lines)
    hb._thread.join(timeout=5.0)
    assert not hb._thread.is_alive() and len(lines) == n
    assert hb._listener not in ev._registered["numba:compile"]


def test_one_heartbeat_per_process():
    """A second start while one heartbeat runs does nothing (the command line and the API may both
    give the notice in one process: one line a tick, not two)."""
    a = progress.CompileHeartbeat(lambda s: None, interval_s=0.01, idle_s=0.2).start(force=True)
    b = progress.CompileHeartbeat(lambda s: None, interval_s=0.01, idle_s=0.2).start()
    assert a._thread.is_alive() and b._thread is None
    a.stop()
    time.sleep(0.05)
    assert not a._thread.is_alive()


def test_warmup_runs_the_jobs_it_is_given_and_refuses_unknown_ones(capsys):
    from irsfusion import cli

    assert cli.main(["warmup", "--jobs", "simulate,free", "--quiet"]) in (0, None)
    out = capsys.readouterr().out
    assert "warmup: simulate, free in" in out and "kernels cached in" in out
    assert cli.main(["warmup", "--jobs", "simulate,nope"]) == 2
    assert "--jobs: unknown job 'nope'" in capsys.readouterr().err


def test_heartbeat_ends_when_its_stream_is_closed():
    """A heartbeat outliving its command (a test's captured stream, a notebook cell's) ends at its
    first line to the closed stream instead of raising in its thread at every later compile (seen in
    CI: 'I/O operation on closed file' from a fault-matrix row's heartbeat)."""
    import io
    import threading

    import numpy as np

    stream = io.StringIO()
    stream.close()
    raised, hook = [], threading.excepthook
    threading.excepthook = lambda args: raised.append(args.exc_value)
    try:
        hb = progress.CompileHeartbeat(lambda s: print(s, file=stream), interval_s=0.01, idle_s=30.0)
        hb.start(force=True)
        k = fresh_kernel("heartbeat_probe_kernel")
        assert k(np.arange(3.0)) == expected(3)
        hb._thread.join(timeout=5.0)
    finally:
        threading.excepthook = hook
    assert not raised, raised  # the thread ended quietly, not by the closed stream's ValueError
    assert not hb._thread.is_alive()  # and long before its 30-s idle limit
    assert hb._listener not in ev._registered["numba:compile"]


def test_a_tick_between_two_kernels_still_writes_a_line():
    """GIVEN kernels that compile and finish between two ticks (no compile running at the tick),
    WHEN the tick comes, THEN it writes a line all the same, and only one: the silence between
    lines stays one interval (issue 26: a line at least every 10 s), not two or more as when a
    tick wrote only while a compile was running (a 10.8-s silence seen under load)."""
    from types import SimpleNamespace

    def probe_between_ticks():
        pass

    event = SimpleNamespace(data={"dispatcher": SimpleNamespace(py_func=probe_between_ticks)})
    lines = []
    hb = progress.CompileHeartbeat(lines.append, interval_s=0.05, idle_s=30.0)
    hb.start(force=True)
    try:
        hb._on_start(event)
        hb._on_end(event)  # compiled within one interval: depth 0 at the next tick
        time.sleep(0.3)  # six ticks
    finally:
        hb.stop()
    assert hb.depth == 0 and hb.done == 1
    assert 1 <= len(lines) <= 2, lines  # (2: a tick fell between the start and the end)
    assert all("probe_between_ticks (1 compiled" in x or "(0 compiled" in x for x in lines), lines
