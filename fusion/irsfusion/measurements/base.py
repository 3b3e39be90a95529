"""The measurement interface, the epoch rule and the one update of an epoch (see the package
docstring)."""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import numpy as np

from ..timebase import epoch_index


def epoch_rows(t_grid, t_meas):
    """IMU sample at or just after each measurement time, the time offset (s) back to it, and
    the mask of the measurements inside the grid (the one epoch rule of the filter)."""
    idx = epoch_index(t_grid, t_meas)  # the one epoch rule (timebase)
    ok = idx < len(t_grid)
    idx = idx[ok]
    return idx, t_grid[idx] - np.asarray(t_meas)[ok], ok


@dataclasses.dataclass
class Epoch:
    """The filter's view at one epoch, for :meth:`Measurement.measure`: ``t`` the sample time,
    ``nav`` (10,) the navigation state, ``est`` (n,) the accumulated sensor-error estimates (a
    model may decay a Gauss-Markov estimate in place and move ``t_decay``), ``prev`` (6,) the
    last corrected increments (gyro, accelerometer) over ``dt_prev`` s, ``acc`` the filter's
    carried accumulator (:func:`irsfusion.filtercore.propagate`; its averaged specific force
    feeds the GPS time-tag lag's velocity row) or None."""

    t: float
    nav: np.ndarray
    est: np.ndarray
    prev: np.ndarray
    dt_prev: float
    t_decay: float = 0.0
    acc: np.ndarray | None = None
    P: np.ndarray | None = None  # the prior covariance of the epoch's update (stacked_epoch sets it; a model may add process noise in place)
    to_model: object = None  # its map of phi-convention rows to the filter's error model (stacked_epoch sets it)


class Measurement:
    """One measurement model (package docstring). Class attributes: ``name`` (the catalog key
    and innovations.csv sensor), ``dim``, ``compiled`` (applied inside the compiled loop through
    :meth:`row`), ``after`` (applied at an epoch only when that measurement of the same epoch
    was accepted: a GPS fix whose position fails the gate is discarded whole), ``nees_epoch``
    (the filter records its covariance for the NEES at these epochs). Instances carry
    ``rows`` (chunk-local IMU sample index of each epoch, increasing, > 0) and ``blocks``."""

    name: ClassVar[str] = ""
    dim: ClassVar[int] = 0
    compiled: ClassVar[bool] = False
    after: ClassVar[str | None] = None
    nees_epoch: ClassVar[bool] = False
    blocks: tuple = ()
    rows: np.ndarray  # set by every instance

    def measure(self, j: int, ep: Epoch):
        """(z (dim,), H (dim, n), R (dim, dim)) at epoch j, or None: no update."""
        raise NotImplementedError


def epoch_groups(models):
    """The epochs of the non-compiled models merged in time: a list of (row, [(model, j), ...]),
    rows increasing; within a row the models keep their order, and a model's second epoch on
    the same row opens a new group (each group is one update, fed back before the next)."""
    if not models:
        return []
    rows = [np.asarray(m.rows, np.int64).ravel() for m in models]
    r_all = np.concatenate(rows)
    i_all = np.concatenate([np.full(len(r), i, np.int64) for i, r in enumerate(rows)])
    j_all = np.concatenate([np.arange(len(r), dtype=np.int64) for r in rows])
    order = np.lexsort((j_all, i_all, r_all))  # by row, then model, then epoch (stable)
    groups = []
    prev_r, prev_i, cur = None, -1, None
    # sorted by (row, model, epoch): a model's second epoch on a row directly follows its first
    for r, i, j in zip(r_all[order].tolist(), i_all[order].tolist(), j_all[order].tolist()):
        if r != prev_r or i == prev_i:
            cur = []
            groups.append((r, cur))
            prev_r = r
        cur.append((models[i], j))
        prev_i = i
    return groups


def apply_epoch(group, ep: Epoch, x, P, to_model, gate):
    """The sequential reference of :func:`irsfusion.measurements.stacked.stacked_epoch` (the
    filter's update path, which the tests check against this): for each (model, j) in order, z, H, R from the model,
    H mapped to the filter's error model (``to_model``), innovation and chi-square gate
    (``gate(dim)`` the threshold), Kalman update through :mod:`irsfusion.kalman` (Joseph form)
    when accepted. x (n,) the error-state estimate of this epoch, P (n, n) updated in place.
    Returns (x, [(model, Innovation), ...])."""
    from .. import kalman

    accepted = {}
    out = []
    for m, j in group:
        if m.after is not None and not accepted.get(m.after, False):
            continue
        zhr = m.measure(j, ep)
        if zhr is None:
            continue
        z, H, R = zhr
        H = to_model(H)
        inn = kalman.innovation(x, P, z, R, H, gate(m.dim))
        if inn.accepted:
            x, P[:] = kalman.correct(x, P, z, R, H)
        accepted[m.name] = inn.accepted
        out.append((m, inn))
    return x, out
