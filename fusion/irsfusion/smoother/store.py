"""What the forward pass records for the backward pass (:mod:`irsfusion.smoother`), chunk by
chunk: the covariance grid records (run row, P before the propagation, Phi, P after it) and the
corrections fed back at the measurement epochs (run row, correction c (n,)). A covariance change
that is neither a propagation nor a measurement update is an *inflation record*: a grid record
with Phi = I, P before and P after it, placed after the row's propagation record, with the part
of the row's correction fed back before it (``grid_c``; zero for a propagation record), of one
of two kinds (``grid_kind``):

- FORGET: the gate-health reset's diffuse prior of position, velocity and yaw, the tilt
  inflation, the heading check's fading memory. The true state goes on; the filter dropped
  what it knew. The backward pass puts it back (:func:`irsfusion.smoother.rts._forget_step`,
  the two-filter combination P_new^-1 = P_s^-1 + P_before^-1 - P_after^-1), so the data after
  a reset flow back into the solution before it.
- JUMP: the inflation after a bridged IMU gap (a real step of the solution's error), the baro
  bias reset (a step of the sensor), a re-levelled attitude (recovery._marked). The step
  x+ = x + w, Q = P after - P before (Rauch, Tung & Striebel 1965 with Phi = I):
  A = P before (P after)^-1 decouples what the data after a diffuse step say from the solution
  before it.

Without any record the backward pass carried every reset's correction back through the whole
run as if it were an error of the solution before (measured: the car scenario with a GPS noise
believed 4 x too small, 34 resets: smoothed horizontal RMS 1064 m against 8.2 m forward); with
every reset a jump, nothing after a reset reached the solution before it (the real drive's
reset outage: 12.9 m smoothed instead of 0.6 m; docs/smoothing.md, "Resets"). In memory, or
spilled to one .npy file per array and chunk in a temporary directory (``spill_dir``: the
directory is created inside it and removed by :meth:`ForwardStore.close`), so that a long
streamed run holds one chunk at a time. The backward pass reads the chunks in reverse."""

from __future__ import annotations

import os
import shutil
import tempfile

import numpy as np

#: grid_kind of a record: a propagation, an inflation crossed as a jump of the error, one crossed as a forget
PROPAGATION, JUMP, FORGET = 0, 1, 2
_KEYS = ("grid_rows", "p_prior_prop", "phi", "p_after_prop", "grid_c", "grid_kind", "upd_rows", "upd_c")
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
        self._pending = []  # inflation records (row, P before, P after, c before) for the next chunk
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

    def inflation(self, row: int, p_before, p_after, c_before=None, kind=JUMP):
        """An inflation record at run row ``row`` (module docstring), kept for the next
        :meth:`add_chunk` (the chunk holding that row); ``c_before`` the part of the row's
        correction fed back before it (default none); ``kind`` JUMP or FORGET."""
        if kind not in (JUMP, FORGET):
            raise ValueError(f"inflation record kind {kind!r}: JUMP ({JUMP}) or FORGET ({FORGET})")
        n = self.n
        c = np.zeros(n) if c_before is None else np.asarray(c_before, float).reshape(n)
        self._pending.append((int(row), np.array(p_before, float), np.array(p_after, float), c.copy(), int(kind)))

    def add_chunk(self, rec, baro_rows, upd_rows, upd_c, p_end):
        """Keep a chunk: the filled part of the grid buffers with the inflation records given
        since the last chunk merged in (after the propagation record of their row, in the order
        given), and the corrections of the accepted baro fixes and of the other measurement
        updates, sorted by row (run rows); p_end the forward covariance after the chunk's last
        sample (the backward pass starts from the last chunk's)."""
        self.p_end = np.array(p_end, float)
        cnt, grows, pprev, phi, pm, bc = rec
        g = int(cnt[0])
        n = self.n
        ok = np.any(bc != 0.0, axis=1)
        rows = np.concatenate([np.asarray(baro_rows, np.int64)[ok], np.asarray(upd_rows, np.int64)])
        cs = np.concatenate([bc[ok], np.asarray(upd_c, float).reshape(-1, n)])
        order = np.argsort(rows, kind="stable")
        grid = (grows[:g].copy(), pprev[:g].copy(), phi[:g].copy(), pm[:g].copy(), np.zeros((g, n)),
                np.zeros(g, np.int64))
        if self._pending:
            k = len(self._pending)
            pend = self._pending
            infl = (np.array([p[0] for p in pend], np.int64), np.stack([p[1] for p in pend]),
                    np.broadcast_to(np.eye(n), (k, n, n)), np.stack([p[2] for p in pend]),
                    np.stack([p[3] for p in pend]), np.array([p[4] for p in pend], np.int64))
            self._pending = []
            both = tuple(np.concatenate([a, b]) for a, b in zip(grid, infl))
            go = np.lexsort((np.arange(g + k), both[5] != 0, both[0]))  # by row; a row's propagation first, then in order
            grid = tuple(np.ascontiguousarray(a[go]) for a in both)
        arrays = (*grid, rows[order], cs[order])
        self.nbytes += sum(a.nbytes for a in arrays)
        if self.dir is None:
            self._mem.append(arrays)
        else:
            for key, a in zip(_KEYS, arrays):
                np.save(os.path.join(self.dir, f"{self.n_chunks:06d}_{key}.npy"), a)
        self.n_chunks += 1

    def chunk(self, i: int):
        """The arrays of chunk i (dict by key; memory-mapped when spilled, copy-on-write ("c"): typed
        writable like the in-memory chunks, so the compiled backward pass has one signature; the
        kernels only read them and the files are never written)."""
        if self.dir is None:
            return dict(zip(_KEYS, self._mem[i]))
        return {key: np.load(os.path.join(self.dir, f"{i:06d}_{key}.npy"), mmap_mode="c") for key in _KEYS}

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
