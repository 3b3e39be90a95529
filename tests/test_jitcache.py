"""The numba cache folder (irsfusion.jitcache): chosen explicitly, honoured by numba, and working
when the installed package cannot be written (issue 15). No timing here: the compile cost is
measured by benchmarks/bench_compile.py."""

import json
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest

import irsfusion
from irsfusion import jitcache
from irsfusion._version import __version__

PKG = Path(irsfusion.__file__).resolve().parent


def test_numba_cache_dir_set_by_the_user_wins(tmp_path):
    folder, why = jitcache.choose({"NUMBA_CACHE_DIR": str(tmp_path / "mine")})
    assert folder == tmp_path / "mine" and "NUMBA_CACHE_DIR" in why


def test_per_user_folder_then_temporary_folder(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.delenv("LOCALAPPDATA", raising=False)
    folder, why = jitcache.choose({})
    stamp = jitcache.source_stamp()
    assert folder == tmp_path / "xdg" / "irsfusion" / f"numba-{__version__}-{stamp}" and why == "per-user cache"
    assert folder.is_dir()  # created (and written to) by the check
    # a per-user cache that cannot be created (its parent is a file; permission bits do not bind root)
    (tmp_path / "afile").write_text("x")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "afile"))
    folder, why = jitcache.choose({})
    assert folder == jitcache.temp_dir() and "temporary" in why


def test_the_configured_folder_is_numbas_and_stated_in_the_help(capsys):
    import numba

    assert numba.config.CACHE_DIR == str(jitcache.cache_dir())
    from irsfusion.cli import main

    try:
        main(["--help"])
    except SystemExit:
        pass
    out = " ".join(capsys.readouterr().out.split())  # argparse wraps the epilog
    assert f"cached in {jitcache.cache_dir()}" in out


def test_import_leaves_the_environment_unchanged(tmp_path):
    """GIVEN a fresh process without NUMBA_CACHE_DIR or BLAS variables, WHEN it imports irsfusion
    and runs a kernel, THEN os.environ is as it was, no hook is left in sys.meta_path, and numba
    caches into the chosen folder all the same (numba.config.CACHE_DIR)."""
    code = """
import os, sys
before = dict(os.environ)
import irsfusion
after_import = dict(os.environ)
from irsfusion import earth, jitcache
earth.gravity(0.6, 120.0)
import numba
hooks = [type(h).__name__ for h in sys.meta_path if type(h).__name__ == "_ConfigHook"]
print(after_import == before, dict(os.environ) == before, hooks == [], numba.config.CACHE_DIR == str(jitcache.cache_dir()))
"""
    env = {k: v for k, v in os.environ.items()
           if k not in ("NUMBA_CACHE_DIR", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "LOCALAPPDATA")}
    env["XDG_CACHE_HOME"] = str(tmp_path / "cache")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True,
                         cwd=tmp_path).stdout.split()
    assert out == ["True"] * 4


def test_api_calls_leave_the_environment_unchanged():
    """GIVEN a fresh process WHEN it runs API functions (the kernels cached by this test session's
    own runs) THEN os.environ is as before the import (threadpoolctl's KMP_DUPLICATE_LIB_OK too)."""
    code = """
import os
before = dict(os.environ)
import irsfusion as irs
sim = irs.simulate_scenario("short", seed=1, quiet=True)
irs.free_inertial(sim, quiet=True)
print(dict(os.environ) == before, sorted(set(os.environ) ^ set(before)))
"""
    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "KMP_DUPLICATE_LIB_OK")}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout
    assert out.split()[0] == "True", out


def test_api_calls_run_with_one_blas_thread_scoped(monkeypatch):
    """Inside blasthreads.limited() the BLAS pool has one thread, restored after (threadpoolctl)."""
    from threadpoolctl import threadpool_info

    from irsfusion import blasthreads

    for v in blasthreads.VARIABLES:
        monkeypatch.delenv(v, raising=False)
    before = [p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"]
    with blasthreads.limited():
        inside = [p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"]
    after = [p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"]
    assert inside and all(n == 1 for n in inside)
    assert after == before


def test_source_stamp_follows_the_content_not_the_place(tmp_path):
    """GIVEN a copy of the package WHEN nothing changed THEN its stamp is the package's (a folder
    per content, not per path); WHEN one byte of one module changes (a callee that cached callers
    were compiled against: numba would load them unchanged) THEN the stamp, hence the cache
    folder, changes; a file that is not a module (a spec TOML) changes nothing."""
    copy = tmp_path / "pkg"
    shutil.copytree(PKG, copy, ignore=shutil.ignore_patterns("__pycache__"))
    assert jitcache.source_stamp(copy) == jitcache.source_stamp() == jitcache.source_stamp(PKG)
    callee = copy / "measurements" / "baro.py"
    callee.write_bytes(callee.read_bytes().replace(b"(", b" (", 1))
    edited = jitcache.source_stamp(copy)
    assert edited != jitcache.source_stamp() and len(edited) == 12
    callee.write_bytes(callee.read_bytes().replace(b" (", b"(", 1))
    assert jitcache.source_stamp(copy) == jitcache.source_stamp()
    (copy / "measurements" / "notes.txt").write_text("not a module")
    assert jitcache.source_stamp(copy) == jitcache.source_stamp()
    assert jitcache.per_user_dir(stamp=edited).name == f"numba-{__version__}-{edited}"


def test_edited_callee_gets_a_new_folder_in_a_fresh_process(tmp_path):
    """The CI failure this closes (chunked runs differing from whole runs in their last bits): a
    checkout at a path whose per-user cache held kernels compiled against an older callee. GIVEN a
    copy of the package WHEN a process of the copy runs, its kernel module's callee is edited, and
    a second process runs THEN the two chose different folders (so the second compiled afresh)."""
    site = tmp_path / "site"
    shutil.copytree(PKG, site / "irsfusion", ignore=shutil.ignore_patterns("__pycache__"))
    code = "from irsfusion import jitcache; print(jitcache.cache_dir())"
    first = _run(code, site, tmp_path / "cache").strip()
    earth = site / "irsfusion" / "earth.py"
    earth.write_text(earth.read_text() + "\n# edited\n")
    second = _run(code, site, tmp_path / "cache").strip()
    assert first != second and Path(first).parent == Path(second).parent == tmp_path / "cache" / "irsfusion"


def test_prune_removes_only_stale_folders_of_other_sources(tmp_path):
    """GIVEN the chosen folder, a sibling of another source used 40 days ago, one used yesterday,
    an unstamped folder of an older release (``numba-<version>``) and a user's folder of another
    name WHEN pruned (30 days) THEN only the stale stamped and the old release's folders go; the
    chosen one is marked as used."""
    base = tmp_path / "irsfusion"
    chosen = base / "numba-0.1.0-aaaaaaaaaaaa"
    stale, recent, old_release, other = (base / "numba-0.1.0-bbbbbbbbbbbb", base / "numba-0.1.0-cccccccccccc",
                                         base / "numba-0.0.9", base / "mine")
    now = 1.0e9
    for d, age in ((chosen, 90), (stale, 40), (recent, 1), (old_release, 31), (other, 90)):
        d.mkdir(parents=True)
        (d / "k.nbi").write_text("x")
        os.utime(d, (now - age * 86400.0,) * 2)
    removed = jitcache.prune(chosen, days=30, now=now)
    assert sorted(removed) == sorted([stale, old_release])
    assert chosen.is_dir() and recent.is_dir() and other.is_dir() and not stale.exists()
    assert chosen.stat().st_mtime > now  # marked as used now (the real clock)
    tmp = tmp_path / "irsfusion-numba-0-0.1.0-aaaaaaaaaaaa"
    tmp_stale = tmp_path / "irsfusion-numba-0-0.1.0-dddddddddddd"
    for d in (tmp, tmp_stale):
        d.mkdir()
        os.utime(d, (now - 40 * 86400.0,) * 2)
    assert jitcache.prune(tmp, days=30, now=now) == [tmp_stale]


def _read_only_copy(tmp_path) -> Path:
    site = tmp_path / "site"
    shutil.copytree(PKG, site / "irsfusion", ignore=shutil.ignore_patterns("__pycache__"))
    for p in [site / "irsfusion", *(site / "irsfusion").rglob("*")]:
        p.chmod(p.stat().st_mode & ~(stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))
    return site


def _run(code, site, cache_home, numba_first=False):
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "LOCALAPPDATA")}
    env.update(PYTHONPATH=str(site), XDG_CACHE_HOME=str(cache_home))
    pre = "import numba\n" if numba_first else ""
    return subprocess.run([sys.executable, "-c", pre + code], env=env, capture_output=True, text=True, check=True,
                          cwd=site).stdout


CODE = """
from irsfusion import earth, jitcache
g = earth.gravity(0.6, 120.0)
st = earth.gravity.stats
print(jitcache.cache_dir(), sum(st.cache_hits.values()), sum(st.cache_misses.values()), repr(g))
"""


def test_read_only_installation_compiles_once_into_the_user_cache(tmp_path):
    """A copy of the package with every write bit cleared (as root the bits do not bind, so the
    test also checks that nothing lands inside the package): the first process compiles into
    the per-user folder, the second loads from it (a cache hit, no miss) with the same result."""
    site = _read_only_copy(tmp_path)
    try:
        first = _run(CODE, site, tmp_path / "cache").split()
        expect = tmp_path / "cache" / "irsfusion" / f"numba-{__version__}-{jitcache.source_stamp()}"  # the copy's content is the package's
        assert Path(first[0]) == expect
        assert first[1:3] == ["0", "1"]  # compiled (a miss) and stored
        sub = jitcache.source_cache_dir(site / "irsfusion" / "earth.py")  # numba's subfolder of that directory
        index = list((expect / sub.name).glob("earth.gravity-*.nbi"))
        assert index, sorted(p.name for p in expect.rglob("*"))
        assert not [p for p in (site / "irsfusion").rglob("*") if p.suffix in (".nbi", ".nbc")]
        second = _run(CODE, site, tmp_path / "cache").split()
        assert second[1:3] == ["1", "0"] and second[3] == first[3]  # loaded, not compiled; same value
        # numba imported before irsfusion (it has read the environment already): the same folder
        third = _run(CODE, site, tmp_path / "cache", numba_first=True).split()
        assert Path(third[0]) == expect and third[1:3] == ["1", "0"]
    finally:
        for p in [site / "irsfusion", *(site / "irsfusion").rglob("*")]:
            p.chmod(p.stat().st_mode | stat.S_IWUSR)


def test_kernel_array_is_writable_without_a_copy():
    import numpy as np

    base = np.arange(12.0).reshape(4, 3)
    ro = base.view()
    ro.setflags(write=False)
    k = jitcache.kernel_array(ro[1:])
    assert k.flags.writeable and k.flags.c_contiguous and np.shares_memory(k, base)
    assert not ro.flags.writeable  # the caller's view is untouched
    frozen = np.frombuffer(bytes(24))  # memory that cannot be written: copied
    k = jitcache.kernel_array(frozen)
    assert k.flags.writeable and not np.shares_memory(k, frozen)


# -- the compile lock (jitcache.install_compile_lock; numba issue 10128) --------------------------

KERNEL = """
from numba import njit


@njit(cache=True)
def f(x):
    s = x * 0
    for i in range(10):
        s += x * i
    return s
"""

# a worker: imports irsfusion (the lock), waits for its peer at a file barrier, calls the kernel
WORKER = """
import json, os, sys, time
import irsfusion
sys.path.insert(0, sys.argv[1])
import lockkern
from numba.core import event

spans = []
class Span(event.Listener):
    def on_start(self, ev):
        spans.append([time.time(), None])
    def on_end(self, ev):
        spans[-1][1] = time.time()
event.register("numba:compile", Span())
open(os.path.join(sys.argv[1], "ready_" + sys.argv[2]), "w").close()
t0 = time.time()
while not all(os.path.exists(os.path.join(sys.argv[1], "ready_" + w)) for w in sys.argv[3].split(",")):
    if time.time() - t0 > 60:
        raise SystemExit("peer never started")
    time.sleep(0.001)
values = [lockkern.f(int(a) if a.isdigit() else float(a)) for a in sys.argv[4].split(",")]
st = lockkern.f.stats
print(json.dumps({"values": [float(v) for v in values], "hits": sum(st.cache_hits.values()),
                  "misses": sum(st.cache_misses.values()), "spans": spans,
                  "locked": getattr(type(lockkern.f).compile, "_irsfusion_locked", False)}))
"""


def _workers(tmp_path, args_per_worker):
    """Start one process per entry of ``args_per_worker`` (the kernel's arguments, comma-joined) at
    once on the empty cache folder ``tmp_path/cache``; their JSON reports."""
    (tmp_path / "lockkern.py").write_text(KERNEL)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env.update(NUMBA_CACHE_DIR=str(tmp_path / "cache"),
               PYTHONPATH=str(PKG.parent) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    names = ",".join(str(i) for i in range(len(args_per_worker)))
    procs = [subprocess.Popen([sys.executable, "-c", WORKER, str(tmp_path), str(i), names, a], env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for i, a in enumerate(args_per_worker)]
    out = []
    for p in procs:
        o, e = p.communicate(timeout=300)
        assert p.returncode == 0, e[-3000:]
        out.append(json.loads(o.strip().splitlines()[-1]))
    for f in tmp_path.glob("ready_*"):
        f.unlink()
    return out


@pytest.mark.skipif(os.name != "posix", reason="the lock is an fcntl.flock (POSIX)")
def test_two_processes_on_an_empty_cache_compile_a_kernel_once(tmp_path):
    """GIVEN two processes started together on one empty cache folder, both calling the same
    kernel with the same signature, WHEN they run, THEN the kernel is compiled once (one cache
    miss in all) and the other process loads it (one hit), with the same value sum_i x i = 45 x.
    Without the lock both compile it (two misses)."""
    a, b = _workers(tmp_path, ["1.5", "1.5"])
    assert a["values"] == b["values"] == [45 * 1.5]
    assert (a["misses"] + b["misses"], a["hits"] + b["hits"]) == (1, 1)
    assert a["locked"] and b["locked"]


@pytest.mark.skipif(os.name != "posix", reason="the lock is an fcntl.flock (POSIX)")
def test_two_signatures_saved_at_once_leave_a_valid_index(tmp_path):
    """GIVEN two processes started together on one empty cache folder, one compiling the kernel
    for float64 and the other for int64, WHEN they run, THEN their compiles do not overlap in time
    (the lock serializes them; without it both run at once), the index names two distinct data
    files, and a third process loads both signatures from the cache (2 hits, 0 misses) with
    the right values (45 x; an index naming the other signature's code would give a wrong type
    or value)."""
    import pickle

    a, b = _workers(tmp_path, ["2.5", "3"])
    assert a["misses"] == b["misses"] == 1
    (sa, ea), (sb, eb) = a["spans"][0], b["spans"][0]
    assert ea <= sb or eb <= sa, (a["spans"], b["spans"])
    (index,) = (tmp_path / "cache").rglob("lockkern.f-*.nbi")
    with open(index, "rb") as fh:
        pickle.load(fh)  # numba's version
        _, overloads = pickle.loads(fh.read())
    assert len(overloads) == 2 and len(set(overloads.values())) == 2
    (c,) = _workers(tmp_path, ["2.5,3"])
    assert c["values"] == [45 * 2.5, 45 * 3] and (c["hits"], c["misses"]) == (2, 0)
    assert [type(v) for v in c["values"]] == [float, float]


def test_the_lock_is_installed_whether_numba_or_irsfusion_is_imported_first(tmp_path):
    """The lock comes with ``import irsfusion`` (before numba: the import hook; after numba: at
    once), and installing it twice wraps numba's compile once."""
    code = """
import sys
first = sys.argv[1]
if first == "numba":
    import numba
import irsfusion
from irsfusion import earth, jitcache
earth.gravity(0.6, 120.0)
from numba.core.dispatcher import Dispatcher
import os
assert jitcache.install_compile_lock() == (os.name == "posix")
print(getattr(Dispatcher.compile, "_irsfusion_locked", False),
      getattr(Dispatcher.compile.__wrapped__, "_irsfusion_locked", False))
"""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    for first in ("numba", "irsfusion"):
        out = subprocess.run([sys.executable, "-c", code, first], env=env, capture_output=True, text=True,
                             check=True).stdout.split()
        assert out == (["True", "False"] if os.name == "posix" else ["False", "False"]), (first, out)
