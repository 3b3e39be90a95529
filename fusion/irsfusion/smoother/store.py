"""What the forward pass records for the backward pass (:mod:`irsfusion.smoother`), chunk by
chunk: the covariance grid records (run row, P before the propagation, Phi, P after it) and the
corrections fed back at the measurement epochs (run row, correction c (n,)). In memory, or
spilled to one .npy file per array and chunk in a temporary directory (``spill_dir``: the
directory is created inside it and removed by :meth:`ForwardStore.close`), so that a long
streamed run holds one chunk at a time. The backward pass reads the chunks in reverse."""

from __future__ import annotations

import os
import shutil
import tempfile

import numpy as np

_KEYS = ("grid_rows", "p_prior_prop", "phi", "p_after_prop", "upd_rows", "upd_c")
PREFIX = ".irsfusion-smoother-"  # spill directories: <spill_dir>/.irsfusion-smoother-XXXX
OWNER_LOCK = "owner.lock"  # flock-ed by the live store; the kernel releases it when its process dies
#: a spill directory without an owner lock (written before the lock existed) older than this is a leftover
UNLOCKED_AGE_S = 3600.0


def _hold(path):
    """Open and flock ``path`` for the store's lifetime (None where flock does not exist)."""
    try:
        import fcntl
    except ImportError:
        return None
    tmp = path + ".new"
    fd = os.open(tmp, os.O_RDWR | os.O_CREAT, 0o644)
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    os.rename(tmp, path)  # visible only once locked: remove_leftovers never takes a live store's lock
    return fd


def remove_leftovers(spill_dir) -> list[str]:
    """Remove the spill directories that killed runs left in ``spill_dir`` (SIGKILL, power loss:
    close() never ran): those whose owner lock can be taken (its process is gone), and those
    without one older than UNLOCKED_AGE_S. One note names what was removed (issue 27); a live
    run's directory (its lock held) is left alone. Returns the names removed."""
    import time
    import warnings

    try:
        import fcntl
    except ImportError:
        return []
    removed, freed = [], 0
    for name in sorted(os.listdir(spill_dir)):
        d = os.path.join(spill_dir, name)
        if not name.startswith(PREFIX) or not os.path.isdir(d) or os.path.islink(d):
            continue
        try:
            fd = os.open(os.path.join(d, OWNER_LOCK), os.O_RDWR)
        except FileNotFoundError:
            try:
                dead = time.time() - os.stat(d).st_mtime > UNLOCKED_AGE_S
            except OSError:
                continue
            fd = None
        except OSError:
            continue
        else:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                dead = True
            except OSError:  # held: a run is using it
                dead = False
        try:
            if dead:
                freed += sum(os.path.getsize(os.path.join(r, f)) for r, _, fs in os.walk(d) for f in fs)
                shutil.rmtree(d, ignore_errors=True)
                removed.append(name)
        finally:
            if fd is not None:
                os.close(fd)
    if removed:
        from ..logs import LogWarning

        warnings.warn(f"{spill_dir}: removed {len(removed)} smoother spill folder(s) left by a killed run "
                      f"({', '.join(removed)}; {freed / 2**20:.1f} MB)", LogWarning, stacklevel=2)
    return removed


class ForwardStore:
    """Receives :meth:`add_chunk` from :func:`irsfusion.navigator.run_aided_chunk` (which asks
    for its compiled-loop buffers by :meth:`buffers`). ``spill_dir`` None: in memory."""

    def __init__(self, n: int, spill_dir=None):
        self.n = int(n)
        self._mem = []
        self.dir = None
        self.nbytes = 0
        self.n_chunks = 0
        self.p_end = None
        self._lock_fd = None
        if spill_dir is not None:
            os.makedirs(spill_dir, exist_ok=True)
            remove_leftovers(spill_dir)
            self.dir = tempfile.mkdtemp(prefix=PREFIX, dir=spill_dir)
            self._lock_fd = _hold(os.path.join(self.dir, OWNER_LOCK))

    def buffers(self, n_grid: int, n_baro: int, n: int):
        """Buffers of one chunk for the compiled loop: (count (1,), grid rows, P before,
        Phi, P after, baro corrections (n_baro, n), zero for rejected fixes)."""
        return (np.zeros(1, np.int64), np.zeros(n_grid, np.int64), np.empty((n_grid, n, n)), np.empty((n_grid, n, n)),
                np.empty((n_grid, n, n)), np.zeros((n_baro, n)))

    def add_chunk(self, rec, baro_rows, upd_rows, upd_c, p_end):
        """Keep a chunk: the filled part of the grid buffers and the corrections of the
        accepted baro fixes and of the other measurement updates, sorted by row (run rows);
        p_end the forward covariance after the chunk's last sample (the backward pass starts
        from the last chunk's)."""
        self.p_end = np.array(p_end, float)
        cnt, grows, pprev, phi, pm, bc = rec
        g = int(cnt[0])
        ok = np.any(bc != 0.0, axis=1)
        rows = np.concatenate([np.asarray(baro_rows, np.int64)[ok], np.asarray(upd_rows, np.int64)])
        cs = np.concatenate([bc[ok], np.asarray(upd_c, float).reshape(-1, self.n)])
        order = np.argsort(rows, kind="stable")
        arrays = (grows[:g].copy(), pprev[:g].copy(), phi[:g].copy(), pm[:g].copy(), rows[order], cs[order])
        self.nbytes += sum(a.nbytes for a in arrays)
        if self.dir is None:
            self._mem.append(arrays)
        else:
            for key, a in zip(_KEYS, arrays):
                np.save(os.path.join(self.dir, f"{self.n_chunks:06d}_{key}.npy"), a)
        self.n_chunks += 1

    def chunk(self, i: int):
        """The arrays of chunk i (dict by key; memory-mapped when spilled)."""
        if self.dir is None:
            return dict(zip(_KEYS, self._mem[i]))
        return {key: np.load(os.path.join(self.dir, f"{i:06d}_{key}.npy"), mmap_mode="r") for key in _KEYS}

    def reversed_chunks(self):
        """The chunks from the last to the first."""
        for i in range(self.n_chunks - 1, -1, -1):
            yield self.chunk(i)

    def close(self):
        """Remove the spill directory (a store in memory is emptied)."""
        self._mem = []
        if self.dir is not None:
            shutil.rmtree(self.dir, ignore_errors=True)
            self.dir = None
        if self._lock_fd is not None:
            os.close(self._lock_fd)  # releases the owner's flock
            self._lock_fd = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
