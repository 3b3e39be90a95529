"""Transactional output folders: the whole set of a command's outputs appears at once or not at all.

A command's outputs are written into a temporary sibling folder ``.<name>.irsfusion-new-XXXX``
(:func:`staged` maps the paths the writers are given into it). Only when the command succeeded is
the set committed:

1. the manifest ``.irsfusion-manifest.json`` (name, size and mtime of every file irsfusion wrote)
   is written into the temporary folder;
2. the temporary folder and ``<name>`` are exchanged in one step (Linux ``renameat2`` with
   ``RENAME_EXCHANGE``; a new folder is a plain ``rename``) and the previous set, now in the
   temporary folder, is removed.

A failed, interrupted or killed run therefore leaves ``<name>`` holding the previous complete set
(or nothing when there was none). On a file system without ``RENAME_EXCHANGE`` the swap is two
renames (``<name>`` -> ``.<name>.irsfusion-old-XXXX``, then the new folder -> ``<name>``); a kill
between them leaves no ``<name>``, and the next run into it restores the previous set first.

Concurrency: one run at a time per folder. The lock is ``fcntl.flock`` on the sibling file
``.<name>.irsfusion-lock`` (holding the holder's pid; removed on release), taken without waiting:
a second run into a folder being written is refused at once (exit 2). The kernel releases the
lock when its holder dies, so a killed run leaves no stale lock (only the file, which the next run
reuses); leftover temporary folders of killed runs are removed by the next run that takes the lock.

Files irsfusion did not write (absent from the manifest, or changed since: other size or mtime)
are the user's: a folder holding any is refused unless ``overwrite``; with ``overwrite`` the
outputs replace same-named files and every other file of the user's is carried into the new
folder (hard links, so a kill never loses one). irsfusion's own files of the previous run that
the new run does not write are dropped (the folder holds one run's set, never a mix); with
``keep`` (a report added to a run folder) they are carried over as well.
"""

from __future__ import annotations

import contextvars
import ctypes
import errno
import json
import os
import shutil
import socket
import tempfile
import time
from pathlib import Path

from .config import ConfigError

MANIFEST = ".irsfusion-manifest.json"
MANIFEST_SCHEMA = 1
#: Test hook: ``IRSFUSION_PAUSE_AT=<point>`` makes a run stop at that named point (it writes
#: ``<IRSFUSION_PAUSE_FILE>`` and sleeps) so that a test can SIGKILL it there; see :func:`checkpoint`.
PAUSE_ENV = "IRSFUSION_PAUSE_AT"
PAUSE_FILE_ENV = "IRSFUSION_PAUSE_FILE"

# (real folder, temporary folder) pairs of the transactions open in this context, innermost last
_active: contextvars.ContextVar[tuple] = contextvars.ContextVar("irsfusion_outdir_active", default=())


class OutDirError(ConfigError):
    """An output folder that cannot be written (named with its option): exit status 2."""


def checkpoint(point: str) -> None:
    """A named write point (``stage-created``, ``wrote:<file>``, ``manifest-written``,
    ``before-swap``, ``after-swap``, ``before-second-rename``). Does nothing unless the
    environment names the point in ``IRSFUSION_PAUSE_AT`` (test hook for the SIGKILL matrix)."""
    want = os.environ.get(PAUSE_ENV)
    if want is None or want != point:
        return
    flag = os.environ.get(PAUSE_FILE_ENV)
    if flag:
        Path(flag).write_text(point)
    time.sleep(float(os.environ.get("IRSFUSION_PAUSE_S", "600")))  # 0: only signal the point


def staged(path) -> Path:
    """``path`` inside an open transaction's folder -> the same path inside its temporary folder;
    any other path unchanged. Writers call this so that the whole set lands in the temporary folder."""
    p = Path(path)
    ap = Path(os.path.abspath(p))
    for roots, stage, _ in reversed(_active.get()):
        for real in roots:
            if ap == real:
                return stage
            try:
                return stage / ap.relative_to(real)
            except ValueError:
                continue
    return p


def inside(path, folder) -> bool:
    """Is ``path`` (not necessarily existing) inside ``folder``?"""
    return Path(os.path.abspath(path)).is_relative_to(os.path.abspath(folder))


def unstaged(path) -> Path:
    """The inverse of :func:`staged`: a path inside an open transaction's temporary folder -> where
    it will be once committed (the folder as the user named it)."""
    p = Path(path)
    ap = Path(os.path.abspath(p))
    for _, stage, shown in reversed(_active.get()):
        try:
            return shown / ap.relative_to(stage)
        except ValueError:
            continue
    return p


def out_argument(value: str) -> str:
    """argparse ``type`` of ``--out``: not empty, not an existing file."""
    import argparse

    if value.strip() == "":
        raise argparse.ArgumentTypeError("must name a folder, got an empty string")
    p = Path(value)
    if p.exists() and not p.is_dir():
        raise argparse.ArgumentTypeError(f"{value!r} is an existing file, not a folder")
    return value


# ---- the manifest --------------------------------------------------------------------------


def _identity(path: Path) -> dict:
    st = path.stat()
    return {"size": st.st_size, "mtime_ns": st.st_mtime_ns}


def read_manifest(folder: Path) -> dict:
    """``{relative name: {"size", "mtime_ns"}}`` of the files irsfusion wrote in ``folder``
    (empty when there is no readable manifest)."""
    try:
        m = json.loads((Path(folder) / MANIFEST).read_text())
        files = m["files"]
        return {str(k): dict(v) for k, v in files.items()} if isinstance(files, dict) else {}
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return {}


def _entries(folder: Path) -> list[str]:
    """Every file (and symlink) below ``folder``, relative, sorted; the manifest excluded."""
    out = []
    for root, dirs, files in os.walk(folder):
        dirs.sort()
        rel = Path(root).relative_to(folder)
        for d in dirs:
            if os.path.islink(os.path.join(root, d)):
                out.append(str(rel / d))
        for f in files:
            out.append(str(rel / f))
    return sorted(x for x in out if x != MANIFEST)


def foreign_files(folder: Path) -> list[str]:
    """Files in ``folder`` that irsfusion did not write (absent from its manifest or changed since)."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    own = read_manifest(folder)
    bad = []
    for name in _entries(folder):
        p = folder / name
        ident = own.get(name)
        try:
            if ident is None or p.is_symlink() or _identity(p) != {"size": ident.get("size"), "mtime_ns": ident.get("mtime_ns")}:
                bad.append(name)
        except OSError:
            bad.append(name)
    return bad


# ---- renames ----------------------------------------------------------------------------------


# errors of a write that ran out of room or permission: the environment, not a bug (exit 2)
_WRITE_ERRNOS = {errno.ENOSPC, errno.EFBIG, errno.EDQUOT, errno.EROFS, errno.EIO, errno.EACCES, errno.EPERM}
_AT_FDCWD = -100
_RENAME_EXCHANGE = 2


def _exchange(a: Path, b: Path) -> bool:
    """Swap two existing paths atomically (Linux renameat2 RENAME_EXCHANGE). False when the
    platform or file system has no such call."""
    if os.environ.get("IRSFUSION_NO_RENAME_EXCHANGE"):  # test hook: the two-rename fallback
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    e = ctypes.get_errno()
    if e in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(e, os.strerror(e), str(b))


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _link_tree(src: Path, dst: Path, names) -> None:
    """Hard-link (or copy where links fail) the files ``names`` of ``src`` into ``dst``."""
    for name in names:
        s, d = src / name, dst / name
        d.parent.mkdir(parents=True, exist_ok=True)
        if s.is_symlink():
            os.symlink(os.readlink(s), d)
            continue
        try:
            os.link(s, d)
        except OSError:
            shutil.copy2(s, d)


# ---- the transaction --------------------------------------------------------------------------


class Transaction:
    """``with Transaction(folder, option="--out") as txn:`` -- writers given paths inside
    ``folder`` (through :func:`staged`) write into ``txn.stage``; the set is committed on a clean
    exit and discarded on an exception. See the module docstring for the guarantees.
    ``keep``: the run adds files to the folder's (a report into a run folder); ``expect`` then names
    the files it will write, so that a clash with a file of the user's is refused before any work."""

    def __init__(self, folder, *, option: str = "--out", overwrite: bool = False, keep: bool = False,
                 command: str = "", expect=()):
        if str(folder).strip() == "":
            raise OutDirError(f"{option}: must name a folder, got an empty string")
        self.given = str(folder)
        self.option = option
        self.overwrite = overwrite
        self.keep = keep
        self.command = command
        self.expect = tuple(str(x) for x in expect)  # with keep: names the run will write, checked upfront
        self.folder = Path(os.path.realpath(os.path.abspath(folder)))
        self.parent = self.folder.parent
        self.name = self.folder.name
        self.stage: Path | None = None
        self._lock_fd: int | None = None
        self._token = None
        self._carried: set[str] = set()
        self._stage_path: Path | None = None
        self._made: list[Path] = []

    # -- errors
    def _err(self, what: str) -> OutDirError:
        return OutDirError(f"{self.option} {self.given}: {what}")

    # -- lock
    @property
    def lock_path(self) -> Path:
        return self.parent / f".{self.name}.irsfusion-lock"

    def _lock(self) -> None:
        """flock the sibling lock file without waiting. The file is removed on release, so after
        taking the lock we check that the path still names the file we locked (else a releasing
        holder removed it between our open and our flock: try again)."""
        try:
            import fcntl
        except ImportError:  # no flock (Windows): no lock; the rename makes the last complete run win
            return
        for _ in range(20):
            try:
                fd = os.open(self.lock_path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as exc:
                raise self._err(f"cannot write in {self.parent} ({exc.strerror})") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                holder = ""
                try:
                    holder = os.pread(fd, 200, 0).decode(errors="replace").strip()
                except OSError:
                    pass
                os.close(fd)
                if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                    raise self._err(f"another irsfusion run is writing this folder ({holder or 'pid unknown'}, lock "
                                    f"{self.lock_path}); wait for it to finish") from None
                raise self._err(f"cannot lock {self.lock_path} ({exc.strerror})") from None
            try:
                same = os.stat(self.lock_path).st_ino == os.fstat(fd).st_ino
            except OSError:
                same = False
            if not same:
                os.close(fd)
                continue
            try:
                os.ftruncate(fd, 0)
                os.pwrite(fd, f"pid {os.getpid()} on {socket.gethostname()}\n".encode(), 0)
            except OSError as exc:
                os.close(fd)
                raise self._err(f"cannot write in {self.parent} ({exc.strerror})") from None
            self._lock_fd = fd
            return
        raise self._err(f"cannot take the lock {self.lock_path} (it keeps being replaced)")

    def _unlock(self) -> None:
        if self._lock_fd is not None:
            try:
                os.unlink(self.lock_path)  # still ours: we hold the flock (see _lock)
            except OSError:
                pass
            os.close(self._lock_fd)  # closing releases the flock
            self._lock_fd = None
        for d in reversed(self._made):  # parent folders this run created and left empty
            try:
                os.rmdir(d)
            except OSError:
                break
        self._made = []

    def _recover(self) -> None:
        """Under the lock: remove the temporary folders of dead runs; after a kill between the two
        renames of the fallback swap, put the previous set back."""
        prefix = f".{self.name}.irsfusion-"
        olds = sorted(p for p in self.parent.glob(prefix + "old-*") if p.is_dir())
        if not self.folder.exists() and olds:
            os.rename(olds[-1], self.folder)
            olds = olds[:-1]
        for p in list(self.parent.glob(prefix + "new-*")) + olds:
            shutil.rmtree(p, ignore_errors=True)

    # -- enter / exit
    def check_place(self) -> None:
        """The folder's place alone (no file looked at): not a file, not the root, not the current
        folder or one holding it. Also run by the CLI's pre-flight, before any other check."""
        if self.folder.exists() and not self.folder.is_dir():
            raise self._err("is an existing file, not a folder")
        if self.folder == self.parent:
            raise self._err("is the root folder; name a folder below it")
        if inside(os.getcwd(), self.folder):  # the swap would leave the shell in a removed folder
            raise self._err("is the current folder or contains it; name a folder of its own")

    def __enter__(self) -> "Transaction":
        self.check_place()
        try:
            missing = [p for p in [self.parent, *self.parent.parents] if not p.exists()]
            self.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise self._err(f"cannot create {exc.filename or self.parent} ({exc.strerror})") from None
        self._made = list(reversed(missing))  # outermost first
        if not os.access(self.parent, os.W_OK | os.X_OK):
            raise self._err(f"cannot write in {self.parent} (read-only or no permission)")
        if self.folder.is_dir() and not os.access(self.folder, os.W_OK | os.X_OK):
            raise self._err("the folder is read-only")
        try:
            self._lock()
            self._recover()
            # with keep (files added to a folder) only the files the run replaces matter: checked at commit
            clash = foreign_files(self.folder)
            if self.keep:
                clash = [f for f in clash if f in self.expect]
            if clash and not self.overwrite:
                raise self._err(self._foreign_message(clash))
            self.stage = Path(tempfile.mkdtemp(prefix=f".{self.name}.irsfusion-new-", dir=self.parent))
            self._stage_path = self.stage
            os.chmod(self.stage, self._mode())
            if self.keep and self.folder.is_dir():
                self._carried = set(_entries(self.folder))
                _link_tree(self.folder, self.stage, sorted(self._carried))
            roots = (self.folder, Path(os.path.abspath(self.given)))
            self._token = _active.set(_active.get() + ((roots, self.stage, Path(self.given)),))
            checkpoint("stage-created")
        except BaseException:
            self._discard()
            raise
        return self

    def _mode(self) -> int:
        """The folder's mode: the previous folder's, else 0o777 less the umask (mkdtemp gives 0o700)."""
        try:
            return self.folder.stat().st_mode & 0o7777
        except OSError:
            um = os.umask(0)
            os.umask(um)
            return 0o777 & ~um

    def _foreign_message(self, names) -> str:
        shown = ", ".join(names[:5]) + (f" and {len(names) - 5} more" if len(names) > 5 else "")
        return (f"holds files irsfusion did not write ({shown}); choose another folder or give --overwrite "
                "to replace them")

    def __exit__(self, exc_type, exc, tb) -> bool:
        try:
            if self._token is not None:
                _active.reset(self._token)
                self._token = None
            if exc_type is None:
                try:
                    self._commit()
                except OutDirError:
                    raise
                except OSError as e:
                    raise self._err(f"writing failed ({e.strerror or e}); {self._untouched()}") from e
            elif issubclass(exc_type, OSError) and not isinstance(exc, ConfigError) and self.stage is not None \
                    and self._is_write_error(exc):
                what = f"writing {Path(exc.filename).name}" if getattr(exc, "filename", None) else "writing"
                raise self._err(f"{what} failed ({exc.strerror or exc}); {self._untouched()}") from exc
        finally:
            self._discard()
        return False

    def _untouched(self) -> str:
        return "the folder keeps its previous outputs" if self.folder.exists() else "nothing was written"

    def _is_write_error(self, exc: OSError) -> bool:
        """A failure writing the outputs: an error on a file of the temporary folder, or one without
        a file name whose kind is a write's (disk full, file too large, ...). An error on an input
        file is left to the CLI guard (it names that file)."""
        name = getattr(exc, "filename", None)
        return self._in_stage(name) if name else exc.errno in _WRITE_ERRNOS

    def _in_stage(self, name) -> bool:
        try:
            Path(os.path.abspath(name)).relative_to(self.stage)
            return True
        except (ValueError, TypeError):
            return False

    def _discard(self) -> None:
        if self.stage is not None and self.stage.exists():
            shutil.rmtree(self.stage, ignore_errors=True)
        self.stage = None
        self._unlock()

    # -- commit
    def _commit(self) -> None:
        stage = self.stage
        old_own = read_manifest(self.folder) if self.folder.is_dir() else {}
        written = [n for n in _entries(stage) if n not in self._carried or self._changed(n)]
        clash = [f for f in foreign_files(self.folder) if f in set(written)]
        if clash and not self.overwrite:
            raise self._err(self._foreign_message(clash))
        # the user's files (and, with keep, everything) the new set does not replace go along
        if self.folder.is_dir():
            carry = [f for f in foreign_files(self.folder) if not (stage / f).exists()]
            _link_tree(self.folder, stage, carry)
        files = {}
        for n in written:
            files[n] = _identity(stage / n)
        if self.keep:
            for n in self._carried:
                if n in old_own and n not in files and (stage / n).exists() and _identity(stage / n) == {
                        "size": old_own[n].get("size"), "mtime_ns": old_own[n].get("mtime_ns")}:
                    files[n] = old_own[n]
        from ._version import __version__

        manifest = {"schema_version": MANIFEST_SCHEMA, "writer": f"irsfusion {__version__}", "command": self.command,
                    "files": dict(sorted(files.items()))}
        (stage / MANIFEST).write_text(json.dumps(manifest, indent=1) + "\n")
        checkpoint("manifest-written")
        _fsync_dir(stage)
        checkpoint("before-swap")
        if not self.folder.exists():
            os.rename(stage, self.folder)
            self.stage = None
        elif _exchange(stage, self.folder):
            checkpoint("after-swap")  # the folder holds the new set; the stage the previous one
        else:
            old = Path(tempfile.mkdtemp(prefix=f".{self.name}.irsfusion-old-", dir=self.parent))
            os.rmdir(old)
            os.rename(self.folder, old)
            checkpoint("before-second-rename")
            os.rename(stage, self.folder)
            self.stage = old
            checkpoint("after-swap")
        _fsync_dir(self.parent)

    def _changed(self, name: str) -> bool:
        """With keep: was a carried file replaced in the stage by the run (new inode)?"""
        try:
            return os.stat(self.stage / name).st_ino != os.stat(self.folder / name).st_ino
        except OSError:
            return True

    def final(self, path) -> Path:
        """A path inside the temporary folder -> where it lives once committed."""
        p = Path(os.path.abspath(path))
        if self._stage_path is not None:
            try:
                return Path(os.path.abspath(self.given)) / p.relative_to(self._stage_path)
            except ValueError:
                pass
        return Path(path)
