"""Where numba keeps irsfusion's compiled kernels: the on-disk cache directory, chosen once when
the package is imported, before any kernel module imports numba.

numba's own default is ``__pycache__`` beside the sources, which a read-only installation
(system site-packages, a container image, a shared cluster environment) cannot write: numba then
falls back silently to another folder or compiles every run (about 30 s of CPU each). So the folder is
chosen here, in this order:

1. ``NUMBA_CACHE_DIR`` when the user has set it (numba's own variable; every numba program of
   the process uses it);
2. the per-user cache ``$XDG_CACHE_HOME/irsfusion/numba-<version>-<stamp>`` (``~/.cache/...``
   when ``XDG_CACHE_HOME`` is unset; ``%LOCALAPPDATA%`` on Windows), one folder per irsfusion
   version and source content (:func:`source_stamp`, a hash of every module of the package), so
   that an upgrade, an edit or another checkout at the same path never loads a kernel compiled
   against another version of its callees;
3. ``<tempdir>/irsfusion-numba-<user>-<version>-<stamp>`` when the per-user folder cannot be
   written.

The choice is handed to numba as ``numba.config.CACHE_DIR``, never through ``os.environ``
(importing irsfusion leaves the environment of a notebook or a host program unchanged): numba's
cache locator reads that value when a kernel module is imported (at decoration), and numba's
``reload_config`` re-reads the environment only when a ``NUMBA_*`` variable changed, so a value
written into the config module stays (numba.core.config, ``_EnvReloader.update``). numba itself
costs about 1 s to import, so the package does not import it: when numba is not loaded yet, a
one-shot import hook (:class:`_ConfigHook`, removed after it fired) writes the folder right after
``numba.core.config`` executes, before any kernel module decorates a function; when numba was
imported before irsfusion, the value is written at once. Monte Carlo worker processes import
irsfusion and choose the same folder by the same rules (the choice depends on the environment
only). Inside the
folder numba keeps one subfolder per source directory (named after it and a hash of its path),
so several checkouts or environments share it without conflict. numba checks each entry against
its own source file's stamp (modification time and size) and its own version only: it does not
notice a change in a *callee*'s source, and a caller compiled against the old callee would be
loaded with it (chunked and whole runs then differed in their last bits on a CI machine whose
per-user cache outlived a commit). The source stamp in the folder's name closes that: any change
of any module gives a new folder. Folders of other stamps not used for :data:`PRUNE_DAYS` days
are removed (best effort) when a folder is chosen; a user's own ``NUMBA_CACHE_DIR`` is never
pruned and carries no stamp (delete it after editing a kernel that others call).

Processes sharing the folder (Monte Carlo workers, pytest-xdist workers, two shells) are safe:
importing irsfusion installs a compile lock (:func:`install_compile_lock`, by the same import
hook or at once when numba is loaded), a file lock beside each kernel's cache index, because
numba writes the index without one (numba issue 10128). Each kernel is then compiled once and
its index stays valid.

``irsfusion --help`` states the folder (:func:`describe`). This module imports nothing heavy.
"""

from __future__ import annotations

import hashlib
import importlib.abc
import importlib.machinery
import os
import sys
import tempfile
from pathlib import Path

from ._version import __version__

ENV = "NUMBA_CACHE_DIR"

PRUNE_DAYS = 30  # a stamped cache folder of another source not used for this long is removed

# (folder, how it was chosen) once configure() ran
_chosen: tuple[Path, str] | None = None
_stamp: str | None = None


def source_stamp(package_dir: Path | None = None) -> str:
    """12 hex digits of the SHA-1 over every module of the package (relative path and bytes of
    each ``*.py`` file, in sorted order). numba keys a cached kernel by its own file's stamp
    only; this stamp in the cache folder's name makes any source change a new folder, so no
    cached caller is ever loaded with a callee of another version. About 5 ms (a few hundred
    files read once per process)."""
    global _stamp
    if package_dir is None and _stamp is not None:
        return _stamp
    root = Path(package_dir) if package_dir is not None else Path(__file__).resolve().parent
    h = hashlib.sha1()
    for f in sorted(root.rglob("*.py")):
        if "__pycache__" in f.parts:
            continue
        h.update(f.relative_to(root).as_posix().encode() + b"\0")
        h.update(f.read_bytes() + b"\0")
    stamp = h.hexdigest()[:12]
    if package_dir is None:
        _stamp = stamp
    return stamp


def _tag(version: str, stamp: str | None) -> str:
    return f"{version}-{source_stamp() if stamp is None else stamp}"


def per_user_dir(version: str = __version__, stamp: str | None = None) -> Path:
    """The per-user cache folder of this irsfusion version and source (not created)."""
    if sys.platform == "win32" and os.environ.get("LOCALAPPDATA"):
        base = Path(os.environ["LOCALAPPDATA"])
    else:
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "irsfusion" / f"numba-{_tag(version, stamp)}"


def temp_dir(version: str = __version__, stamp: str | None = None) -> Path:
    """The fallback folder in the system temporary directory (per user)."""
    try:
        user = str(os.getuid())
    except AttributeError:  # Windows
        user = os.environ.get("USERNAME", "user")
    return Path(tempfile.gettempdir()) / f"irsfusion-numba-{user}-{_tag(version, stamp)}"


def prune(chosen: Path, days: float = PRUNE_DAYS, now: float | None = None) -> list[Path]:
    """Mark ``chosen`` as used (its modification time) and remove the sibling folders of other
    versions or sources (``numba-*`` beside a per-user folder, ``irsfusion-numba-<user>-*`` beside
    a temporary one) not used for ``days``. Best effort: a folder that cannot be removed stays.
    Returns the removed folders."""
    import shutil
    import time

    now = time.time() if now is None else now
    try:
        os.utime(chosen)
    except OSError:
        return []
    prefix = chosen.name.rsplit("-", 2)[0] + "-"  # "numba-" or "irsfusion-numba-<user>-"
    removed = []
    try:
        siblings = list(chosen.parent.iterdir())
    except OSError:
        return []
    for other in siblings:
        if other == chosen or not other.name.startswith(prefix) or not other.is_dir():
            continue
        try:
            if now - other.stat().st_mtime > days * 86400.0:
                shutil.rmtree(other)
                removed.append(other)
        except OSError:
            continue
    return removed


def _writable(folder: Path) -> bool:
    """Whether ``folder`` exists or can be created and a file can be written in it (the test
    numba's own locator makes)."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()
        return True
    except OSError:
        return False


def choose(environ=os.environ, version: str = __version__) -> tuple[Path, str]:
    """(folder, how it was chosen) by the rules of the module docstring."""
    given = environ.get(ENV)
    if given:
        return Path(given), f"{ENV} set"
    for folder, why in ((per_user_dir(version), "per-user cache"),
                        (temp_dir(version), "temporary folder: the per-user cache is not writable")):
        if _writable(folder):
            prune(folder)
            return folder, why
    return per_user_dir(version), "per-user cache, not writable: kernels are compiled in every run"


class _Loader(importlib.abc.Loader):
    """numba.core.config's own loader, then the cache folder written into the module."""

    def __init__(self, inner, folder: str):
        self.inner, self.folder = inner, folder

    def create_module(self, spec):
        return self.inner.create_module(spec)

    def exec_module(self, module):
        self.inner.exec_module(module)
        if not os.environ.get(ENV):  # numba's own variable, set after irsfusion's import, wins
            module.CACHE_DIR = self.folder


class _ConfigHook(importlib.abc.MetaPathFinder):
    """Fires once, when ``numba.core.config`` is imported: its spec with :class:`_Loader`.
    The compile lock (:func:`install_compile_lock`) rides on the same hook: it is installed when
    ``numba.core.dispatcher`` has executed (:class:`_AfterExec`)."""

    def __init__(self, folder: str):
        self.folder = folder
        self.pending = {"numba.core.config", "numba.core.dispatcher"}

    def find_spec(self, name, path, target=None):
        if name not in self.pending:
            return None
        self.pending.discard(name)
        if not self.pending and self in sys.meta_path:
            sys.meta_path.remove(self)
        spec = importlib.machinery.PathFinder.find_spec(name, path)
        if spec is not None and spec.loader is not None:
            if name == "numba.core.config":
                spec.loader = _Loader(spec.loader, self.folder)
            else:
                spec.loader = _AfterExec(spec.loader, _install_hooks)
        return spec


class _AfterExec(importlib.abc.Loader):
    """A module's own loader, then ``after(module)``."""

    def __init__(self, inner, after):
        self.inner, self.after = inner, after

    def create_module(self, spec):
        return self.inner.create_module(spec)

    def exec_module(self, module):
        self.inner.exec_module(module)
        self.after(module)


def install_compile_lock(dispatcher_module=None) -> bool:
    """Make every compile of a cached numba kernel hold an exclusive file lock beside the
    kernel's cache index (``<index>.nbi.lock``), so that processes sharing one cache folder
    (Monte Carlo workers, pytest-xdist workers, two shells) compile each kernel once and never
    corrupt its index. Idempotent; returns whether the lock is (now) installed (POSIX only:
    ``fcntl.flock``; elsewhere numba's own behaviour stays).

    Why: numba writes each file of the cache atomically (a temporary file, then ``os.replace``:
    numba.core.caching ``_open_for_write``) but reads, extends and writes a kernel's index
    without a lock (``IndexDataCacheFile.save``): two processes saving two signatures of one
    kernel at once can both pick data file number 1, and the index then names the other
    signature's code (numba issue 10128; a file lock is the maintainers' suggested fix). Two
    processes reaching a kernel at once on an empty cache would also both compile it. With the
    lock the second process waits, then loads what the first one saved.

    numba's in-process compiler lock is taken first, so threads of one process cannot deadlock on
    it; across processes a wait can only follow a call edge (kernel -> callee, each compiled
    inside its caller's compile), and call graphs of kernels have no cycles, so no two processes
    wait for each other. A kernel already compiled in this process, or loaded, takes no lock."""
    if os.name != "posix":
        return False
    cls = _dispatcher_class(dispatcher_module)
    if cls is None:
        return False
    if _wraps(cls.compile, "_irsfusion_locked"):
        return True
    import fcntl

    from numba.core import sigutils
    from numba.core.compiler_lock import global_compiler_lock

    original = cls.compile
    held = set()  # index files whose lock this process holds (re-entry: nested compile of the same kernel)

    def compile(self, sig):
        index = getattr(getattr(getattr(self, "_cache", None), "_cache_file", None), "_index_path", None)
        if index is None:  # cache=False: nothing on disk to share
            return original(self, sig)
        with global_compiler_lock:
            args, _ = sigutils.normalize_signature(sig)
            if tuple(args) in self.overloads or index in held:
                return original(self, sig)
            try:
                os.makedirs(os.path.dirname(index), exist_ok=True)
                fh = open(index + ".lock", "a")
            except OSError:  # a cache folder this process cannot write: numba then caches nothing
                return original(self, sig)
            with fh:  # closing the file releases the lock
                fcntl.flock(fh, fcntl.LOCK_EX)
                held.add(index)
                try:
                    return original(self, sig)
                finally:
                    held.discard(index)

    compile._irsfusion_locked = True
    compile.__wrapped__ = original
    cls.compile = compile
    return True


def _install_hooks(dispatcher_module=None) -> None:
    """The compile lock and the per-kernel LLVM optimization level, on numba's Dispatcher."""
    install_opt_levels(dispatcher_module)  # inside the lock: a process waiting for the lock changes no level
    install_compile_lock(dispatcher_module)


def _dispatcher_class(dispatcher_module=None):
    """numba's Dispatcher class (of the given module, else of numba once imported), or None
    while numba is not imported: the hooks are installed at numba's import."""
    if dispatcher_module is None:
        dispatcher_module = sys.modules.get("numba.core.dispatcher")
    return None if dispatcher_module is None else dispatcher_module.Dispatcher


def _wraps(fn, flag: str) -> bool:
    """Whether ``fn`` or a function it wraps (``__wrapped__``) carries ``flag``."""
    while fn is not None:
        if getattr(fn, flag, False):
            return True
        fn = getattr(fn, "__wrapped__", None)
    return False


# Kernels whose own code is glue run a few times a second or less (a loop over epochs calling the
# compiled callees), and whose LLVM module holds a linked copy of every callee: numba links each
# callee's final, already optimized module into its caller and runs the whole module pipeline and
# the code generation over it again (numba.core.codegen, CPUCodeLibrary.finalize). Compiling the
# caller's own module at a lower level leaves the callees' code as their own O3 build made it
# (their copies are linkonce_odr functions the pipeline only re-optimizes) and skips most of the
# re-optimization. Name -> numba.config.OPT while that kernel's own module is built; at level 0
# the kernel's own functions still get O1 function passes (GLUE_FPM_OPT: its per-epoch code at 0
# made the aided hour ~25 % slower) and its module ends with dead-code elimination (_install_dce:
# else it is not cacheable). docs/validation.md has the measurements.
GLUE_OPT = {
    "irsfusion.measurements.gps.gps_run": 0,
}
# the function passes over a level-0 glue kernel's own functions (before its callees are linked in):
# its own loop then runs as an O1 build would, the linked callees stay as built
GLUE_FPM_OPT = int(os.environ.get("IRSFUSION_GLUE_FPM_OPT", "1"))
GLUE_ENV = "IRSFUSION_GLUE_OPT"  # an integer level for every GLUE_OPT kernel (3: numba's default build)


def install_opt_levels(dispatcher_module=None) -> bool:
    """Build the LLVM module of each :data:`GLUE_OPT` kernel at its level (numba.config.OPT for
    the duration of that kernel's own compile; a callee compiled inside it gets numba's level
    back). Idempotent; returns whether installed. The level changes no floating-point result:
    without fastmath flags LLVM may not reassociate or contract (IEEE semantics at every level)."""
    cls = _dispatcher_class(dispatcher_module)
    if cls is None:
        return False
    if _wraps(cls.compile, "_irsfusion_opt"):
        return True
    from numba.core import codegen as numba_codegen

    if not hasattr(numba_codegen.CPUCodegen, "_pass_builder"):
        return False  # numba before its new pass manager (pyproject allows >= 0.59): numba's own build
    from numba.core import config
    from numba.core.compiler_lock import global_compiler_lock

    original = cls.compile
    forced = os.environ.get(GLUE_ENV)
    state = {"base": None, "glue": []}  # numba's level; whether each compile in progress is a glue kernel's

    def compile(self, sig):
        f = getattr(self, "py_func", None)
        name = f"{getattr(f, '__module__', '')}.{getattr(f, '__qualname__', '')}"
        with global_compiler_lock:  # (re-entrant) no other thread compiles while the level is changed
            if state["base"] is None:  # numba's level; its target machine is made before any level changes
                _install_dce(state)
                state["base"] = config.OPT
            level = state["base"]
            if name in GLUE_OPT:
                level = config._OptLevel(int(forced) if forced else GLUE_OPT[name])
            before = config.OPT
            config.OPT = level
            state["glue"].append(name in GLUE_OPT)
            try:
                return original(self, sig)
            finally:
                state["glue"].pop()
                config.OPT = before

    compile._irsfusion_opt = True
    compile.__wrapped__ = original
    cls.compile = compile
    return True


def _install_dce(state) -> None:
    """At level 0 LLVM leaves dead loads of numba's dynamic globals (runtime addresses) in the
    module, and numba refuses to cache a module holding one (numba.core.caching,
    ``check_cachable``): the module passes of a level-0 build end with dead-code and
    dead-global elimination (which remove only unused instructions and globals: no result
    changes). Made on numba's CPU code generator, whose target machine is created here first,
    at numba's own level."""
    from numba.core import config
    from numba.core.registry import cpu_target

    codegen = cpu_target.target_context.codegen()
    original = codegen._module_pass_manager

    def module_pass_manager(*args, **kwargs):
        pm, pb = original(*args, **kwargs)  # (the new pass manager's pair: install_opt_levels checks it)
        if config.OPT == 0:
            pm.add_dead_code_elimination_pass()
            pm.add_global_dead_code_eliminate_pass()
        return pm, pb

    original_f = codegen._function_pass_manager

    def function_pass_manager(*args, **kwargs):
        if config.OPT == 0 and state["glue"] and state["glue"][-1] and GLUE_FPM_OPT:
            kwargs.setdefault("opt", GLUE_FPM_OPT)
        return original_f(*args, **kwargs)

    codegen._module_pass_manager = module_pass_manager
    codegen._function_pass_manager = function_pass_manager


def configure() -> Path:
    """Choose the folder (once per process) and hand it to numba (``numba.config.CACHE_DIR``,
    now or when numba is imported; ``os.environ`` is left as it is). Returns it."""
    global _chosen
    if _chosen is None:
        _chosen = choose()
        if not os.environ.get(ENV):  # else numba reads the user's NUMBA_CACHE_DIR itself
            folder = str(_chosen[0])
            config = sys.modules.get("numba.core.config")
            if config is not None:  # numba imported before irsfusion
                config.CACHE_DIR = folder
        if sys.modules.get("numba.core.dispatcher") is not None:
            _install_hooks()
        elif not any(isinstance(h, _ConfigHook) for h in sys.meta_path):
            hook = _ConfigHook(str(_chosen[0]))
            if os.environ.get(ENV) or sys.modules.get("numba.core.config") is not None:
                hook.pending.discard("numba.core.config")  # the folder is numba's already
            sys.meta_path.insert(0, hook)
    return _chosen[0]


def cache_dir() -> Path:
    """The folder of the compiled kernels (configured on first use)."""
    return configure()


def describe() -> str:
    """One line for ``irsfusion --help``: the folder and why."""
    folder = configure()
    return f"compiled numba kernels are cached in {folder} ({_chosen[1]}; {ENV} overrides)"


def source_cache_dir(source_file) -> Path:
    """The subfolder numba uses for the kernels of ``source_file`` inside the cache folder
    (numba.core.caching's _CacheLocator.get_suitable_cache_subpath: the source directory's name
    and the SHA-1 of its absolute path)."""
    parent = os.path.dirname(os.path.abspath(source_file))
    return cache_dir() / f"{os.path.split(parent)[-1]}_{hashlib.sha1(parent.encode()).hexdigest()}"


def kernel_array(a):
    """``a`` as a C-contiguous float64 array typed *writable* for numba, without a copy when it
    is a read-only view of writable memory (the recorded logs' arrays, :class:`irsfusion.logs.ImuLog`).

    numba compiles one specialization per type signature, and a read-only array is another type
    than a writable one: a kernel fed read-only log arrays in one job and writable simulated arrays
    in another compiles twice (2-3 s for the filter loop). The kernels given these arrays only
    read them."""
    import numpy as np

    v = np.ascontiguousarray(a, dtype=np.float64)
    if v.flags.writeable:
        return v
    v = v.view()
    try:
        v.flags.writeable = True  # allowed when the memory's owner is writable
    except ValueError:
        v = v.copy()
    return v
