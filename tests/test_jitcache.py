"""The numba cache folder (irsfusion.jitcache): chosen explicitly, honoured by numba, and working
when the installed package cannot be written (issue 15). No timing here: the compile cost is
measured by benchmarks/bench_compile.py."""

import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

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
    assert folder == tmp_path / "xdg" / "irsfusion" / f"numba-{__version__}" and why == "per-user cache"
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
        expect = tmp_path / "cache" / "irsfusion" / f"numba-{__version__}"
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
