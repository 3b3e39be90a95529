"""The per-kernel LLVM level of the glue kernels (irsfusion.jitcache.install_opt_levels, issue 26:
the first compile): a kernel named in GLUE_OPT builds its own module at its level, a callee
compiled inside it gets numba's level back, the level is numba's again afterwards, and the results
are the O3 build's bit for bit (no fastmath: LLVM keeps IEEE semantics at every level)."""

import os
import subprocess
import sys

import numpy as np
from numba import njit
from numba.core import config
from numba.core import event as ev

from irsfusion import jitcache


def _kernels():
    """A glue kernel calling a callee, both new (cache=False), the callee an IEEE-sensitive
    recurrence (a sum of products and a division: any reassociation or contraction would change
    the last bits)."""

    @njit(cache=False)
    def glue_probe_callee(x):
        s = 0.0
        for i in range(x.shape[0]):
            s = s * 0.999 + x[i] * x[i] / (1.0 + i)
        return s

    @njit(cache=False)
    def glue_probe(x, out):
        for k in range(out.shape[0]):
            out[k] = glue_probe_callee(x[k:])
        return out

    return glue_probe, glue_probe_callee


class _Levels(ev.Listener):
    """numba.config.OPT at the start of each compile, by kernel name."""

    def __init__(self):
        self.seen = {}

    def on_start(self, event):
        self.seen[event.data["dispatcher"].py_func.__qualname__.rsplit(".", 1)[-1]] = int(config.OPT)

    def on_end(self, event):
        pass


def test_the_glue_kernel_builds_at_its_level_its_callee_at_numbas(monkeypatch):
    assert jitcache.install_opt_levels()
    glue, callee = _kernels()
    name = f"{glue.py_func.__module__}.{glue.py_func.__qualname__}"
    monkeypatch.setitem(jitcache.GLUE_OPT, name, 0)
    monkeypatch.delenv(jitcache.GLUE_ENV, raising=False)
    base = int(config.OPT)
    rec = _Levels()
    ev.register("numba:compile", rec)
    try:
        x = np.sin(np.arange(200.0)) * 1e3
        got = glue(x, np.empty(50))
    finally:
        ev.unregister("numba:compile", rec)
    assert rec.seen == {"glue_probe": 0, "glue_probe_callee": base}, rec.seen
    assert int(config.OPT) == base
    # the same arithmetic built at numba's level everywhere: equal bit for bit
    glue3, _ = _kernels()
    ref = glue3(x, np.empty(50))
    assert np.array_equal(got.view(np.int64), ref.view(np.int64))
    # and an independent evaluation in Python (the same order of operations)
    s = 0.0
    for i, v in enumerate(x[7:]):
        s = s * 0.999 + v * v / (1.0 + i)
    assert got[7] == s


PROBE_MODULE = """
import numpy as np
from numba import njit

@njit(cache=True)
def callee(x):
    s = 0.0
    for i in range(x.shape[0]):
        s = s * 0.999 + x[i] * x[i] / (1.0 + i)
    return s

@njit(cache=True)
def glue(x, out):
    ws = np.zeros(3)  # an allocation: at level 0 its runtime pointer stays a dynamic global
    for k in range(out.shape[0]):
        out[k] = callee(x[k:]) + ws[0]
    return out
"""

PROBE_RUN = """
import warnings
warnings.simplefilter("error")  # numba's "Cannot cache compiled function" is a NumbaWarning
import numpy as np
from irsfusion import jitcache
jitcache.GLUE_OPT["glue_probe_mod.glue"] = min(jitcache.GLUE_OPT.values())
import glue_probe_mod as m
m.glue(np.arange(10.0), np.empty(3))
print(sum(m.glue.stats.cache_hits.values()), sum(m.glue.stats.cache_misses.values()))
"""


def test_a_glue_kernel_at_the_shipped_level_is_cached(tmp_path):
    """A kernel built at the lowest shipped level is saved to and loaded from numba's on-disk cache
    (a second process hits). At level 0 without the dead-code passes jitcache adds it is not: a dead
    load of an allocation's runtime address stays in the module as a dynamic global, which numba
    refuses to cache (a NumbaWarning, an error here), so every run would compile it."""
    (tmp_path / "glue_probe_mod.py").write_text(PROBE_MODULE)
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"),
               PYTHONPATH=str(tmp_path) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    env.pop(jitcache.GLUE_ENV, None)
    got = [subprocess.run([sys.executable, "-c", PROBE_RUN], env=env, capture_output=True, text=True, check=True,
                          cwd=tmp_path).stdout.split() for _ in range(2)]
    assert got == [["0", "1"], ["1", "0"]], got


def test_the_gps_loop_is_a_glue_kernel_and_the_hooks_are_installed_once(tmp_path):
    """gps_run is named (its module holds the whole NED filter, linked: issue 26), and importing
    irsfusion installs the level hook once under the compile lock, whether numba or irsfusion is
    imported first."""
    from irsfusion.measurements import gps

    assert f"{gps.gps_run.py_func.__module__}.{gps.gps_run.py_func.__qualname__}" in jitcache.GLUE_OPT
    code = """
import sys
if sys.argv[1] == "numba":
    import numba
import irsfusion
from irsfusion import earth, jitcache
earth.gravity(0.6, 120.0)
assert jitcache.install_opt_levels()
from numba.core.dispatcher import Dispatcher
fn, flags = Dispatcher.compile, []
while fn is not None:
    flags.append((getattr(fn, "_irsfusion_locked", False), getattr(fn, "_irsfusion_opt", False)))
    fn = getattr(fn, "__wrapped__", None)
print(flags)
"""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    for first in ("numba", "irsfusion"):
        out = subprocess.run([sys.executable, "-c", code, first], env=env, capture_output=True, text=True,
                             check=True).stdout.strip()
        want = [(True, False), (False, True), (False, False)] if os.name == "posix" else [(False, True), (False, False)]
        assert out == str(want), (first, out)


def test_no_level_hook_before_numbas_new_pass_manager(monkeypatch):
    """pyproject allows numba >= 0.59; the level-0 build's dead-code passes are added on the new
    pass manager (CPUCodegen._pass_builder). Without it the hook is not installed: numba's own
    build, the outputs as before, only the compile slower."""
    import types

    from numba.core import codegen

    from irsfusion import jitcache

    class Dispatcher:
        def compile(self, sig):
            return sig

    fake = types.SimpleNamespace(Dispatcher=Dispatcher)
    monkeypatch.delattr(codegen.CPUCodegen, "_pass_builder")
    assert jitcache.install_opt_levels(fake) is False
    assert Dispatcher.compile.__name__ == "compile" and not hasattr(Dispatcher.compile, "_irsfusion_opt")
    monkeypatch.undo()
    assert jitcache.install_opt_levels(fake) is True  # with it, installed on the given class
    assert Dispatcher.compile._irsfusion_opt
