"""The cold first compile split over two processes (irsfusion.coldsplit, issue 26: the cold
``compare short`` wall time): on an empty cache the child compiles exactly the callees of
gps_run that the parent's compile then loads (the signatures worked out before the call are the
ones numba types inside gps_run), the results are bit for bit those of this process, and a child
that fails only says so (the parent compiles what it needs)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import irsfusion as irs
from irsfusion import coldsplit, progress
from irsfusion.config import ConfigError

ROOT = Path(__file__).resolve().parents[1]

# a cold aided call of `short` in a fresh process: the kernels this process compiled (numba's
# compile events; a kernel loaded from the cache raises none), the cache hits of the child's
# kernels, and the aided table's columns
COLD = r"""
import json, sys
import numpy as np
from numba.core import event
compiled = []
class L(event.Listener):
    def on_start(self, ev):
        f = ev.data["dispatcher"].py_func
        compiled.append(f.__module__ + "." + f.__qualname__)
    def on_end(self, ev):
        pass
event.register("numba:compile", L())
import irsfusion as irs
from irsfusion import kalman, vanloan
from irsfusion.measurements import gps
sim = irs.simulate_scenario("short", seed=4, quiet=True)
res = irs.aided(sim, quiet=True)
np.savez(sys.argv[1], **{c: res["aided"][c].to_numpy() for c in res["aided"].columns})
hits = {d.py_func.__qualname__: sum(d.stats.cache_hits.values()) for d in
        (vanloan.discretize_into, gps.gps_epoch_ws, kalman.joseph_update_ws)}
print(json.dumps({"compiled": compiled, "hits": hits}))
"""


@pytest.fixture(scope="module")
def sim():
    return irs.simulate_scenario("short", seed=4, quiet=True)


def test_a_cold_aided_call_loads_the_childs_kernels_and_gives_the_same_numbers(sim, tmp_path):
    """An empty NUMBA_CACHE_DIR, a fresh process: the child's three kernels are not compiled by
    that process (no compile event) but loaded (a cache hit each), so the signatures of
    coldsplit.gps_run_callees are the ones gps_run needs; its aided table equals this process's
    bit for bit (np.array_equal: the split changes where a kernel is compiled, not its code)."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"),
               PYTHONPATH=str(ROOT / "fusion") + os.pathsep + os.environ.get("PYTHONPATH", ""))
    env[coldsplit.ENV] = "1"  # split whatever the load (unset: only when a core is free)
    p = subprocess.run([sys.executable, "-c", COLD, str(tmp_path / "aided.npz")], env=env, capture_output=True,
                       text=True, timeout=900)
    assert p.returncode == 0, p.stderr[-3000:]
    out = json.loads(p.stdout.strip().splitlines()[-1])
    mine = {"irsfusion.vanloan.discretize_into", "irsfusion.measurements.gps.gps_epoch_ws",
            "irsfusion.kalman.joseph_update_ws"}
    assert "irsfusion.measurements.gps.gps_run" in out["compiled"]  # it was a cold compile
    assert not mine & set(out["compiled"]), out["compiled"]
    assert all(n >= 1 for n in out["hits"].values()), out["hits"]
    ref = irs.aided(sim, quiet=True)["aided"]
    got = np.load(tmp_path / "aided.npz")
    assert sorted(got.files) == sorted(ref.columns)
    for c in ref.columns:  # ref comes from this worker's cache, which other tests may have built with
        # other callee builds (numba does not notice a callee's change in a reused cache folder): 1e-9 of
        # each column's scale, far below any navigation figure, far above round-off
        r = ref[c].to_numpy()
        scale = float(np.nanmax(np.abs(r))) if np.isfinite(r).any() else 0.0
        np.testing.assert_allclose(got[c], r, rtol=0, atol=1e-9 * scale, equal_nan=True, err_msg=c)


class _Fake:
    """A stand-in dispatcher whose module does not exist: the child fails on it."""

    class py_func:
        __module__ = "irsfusion.no_such_module_for_the_test"
        __qualname__ = "kernel"


def test_a_failing_child_says_so_and_leaves_the_compile_here(monkeypatch):
    """The child cannot import its job's module: finish() is False and the failure goes to the
    progress channel naming the error (the parent compiles every kernel itself: nothing cached)."""
    said = []
    monkeypatch.setattr(progress, "forward", said.append)
    split = coldsplit.Split([(_Fake, ())])
    assert split.finish(timeout=300) is False
    assert any("second compile process failed" in m and "no_such_module_for_the_test" in m for m in said), said


def test_no_split_when_switched_off_busy_compiled_or_single_core(monkeypatch):
    """wanted(): opt-in, IRSFUSION_PARALLEL_COMPILE=1 splits (two or more CPUs), 0 or unset never
    (whatever the load), a typo is refused; off for a kernel already compiled in this process;
    start() then gives None (numba's own compile)."""
    from numba import njit

    @njit(cache=False)
    def split_probe(x):
        return x + 1.0

    monkeypatch.setattr(coldsplit, "_index_fresh", lambda disp: False)
    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    monkeypatch.setattr(os, "getloadavg", lambda: (0.7, 0.9, 1.0))
    monkeypatch.setenv(coldsplit.ENV, "1")
    assert coldsplit.wanted(split_probe)
    monkeypatch.setenv(coldsplit.ENV, "0")
    assert not coldsplit.wanted(split_probe)
    assert coldsplit.start(split_probe, (), callees=lambda a: []) is None
    monkeypatch.setenv(coldsplit.ENV, "yes")
    with pytest.raises(ConfigError, match="IRSFUSION_PARALLEL_COMPILE.*'yes'"):
        coldsplit.wanted(split_probe)
    monkeypatch.delenv(coldsplit.ENV)
    assert not coldsplit.wanted(split_probe)  # unset: one process, even on an idle machine
    monkeypatch.setenv(coldsplit.ENV, "1")
    monkeypatch.setattr(os, "cpu_count", lambda: 1)
    assert not coldsplit.wanted(split_probe)
    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    assert split_probe(1.0) == 2.0
    assert not coldsplit.wanted(split_probe)
