"""One stacked measurement update per epoch, with each model gated as if applied in turn.

The measurements of one epoch (GPS position and velocity, ZUPT and ZARU, ...) are stacked,
z = [z_1; z_2; ...], H = [H_1; H_2; ...], R = blockdiag(R_1, R_2, ...) (independent noises), and
applied in one Kalman update through filterpy. With a block-diagonal R the stacked update equals
the sequential updates of the blocks exactly (Brown & Hwang 4th ed. Sec. 4.5, sequential
processing of measurements; Bar-Shalom, Li & Kirubarajan 2001 Sec. 5.4); what the sequential
order adds is the gate of each block on the innovation left after the blocks before it. That
conditional innovation and its covariance come from the stacked prior ones by conditioning on
the accepted blocks (Gaussian conditioning in innovation space; Bar-Shalom et al. Sec. 1.4.12):

    y_b|A = y_b - S_bA S_AA^-1 y_A,    S_b|A = S_bb - S_bA S_AA^-1 S_Ab,

which is y_b - H_b x_A and H_b P_A H_b^T + R_b of the sequential filter after the blocks A (the
same numbers to round-off, ``tests/test_stacked_update.py``). A block is gated with
NIS = y_b|A^T S_b|A^-1 y_b|A (Bar-Shalom et al. Eq. 5.4.2-3) against its chi-square threshold;
a block whose ``after`` block was rejected is skipped; the accepted rows go into the one update.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["gate_blocks", "apply_psi_map", "stacked_epoch"]

# status of a block after gate_blocks
SKIPPED, REJECTED, ACCEPTED = -1, 0, 1


@njit(cache=True)
def _inv_small(a, d, out):
    """Inverse of the leading d x d block of a (d <= 3, symmetric positive definite) into out;
    Gauss-Jordan written out (no LAPACK call for a 1- to 3-D block)."""
    if d == 1:
        out[0, 0] = 1.0 / a[0, 0]
        return
    if d == 2:
        det = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
        out[0, 0], out[0, 1] = a[1, 1] / det, -a[0, 1] / det
        out[1, 0], out[1, 1] = -a[1, 0] / det, a[0, 0] / det
        return
    # 3 x 3: adjugate over the determinant
    c00 = a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1]
    c01 = a[1, 2] * a[2, 0] - a[1, 0] * a[2, 2]
    c02 = a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0]
    det = a[0, 0] * c00 + a[0, 1] * c01 + a[0, 2] * c02
    out[0, 0] = c00 / det
    out[1, 0] = c01 / det
    out[2, 0] = c02 / det
    out[0, 1] = (a[0, 2] * a[2, 1] - a[0, 1] * a[2, 2]) / det
    out[1, 1] = (a[0, 0] * a[2, 2] - a[0, 2] * a[2, 0]) / det
    out[2, 1] = (a[0, 1] * a[2, 0] - a[0, 0] * a[2, 1]) / det
    out[0, 2] = (a[0, 1] * a[1, 2] - a[0, 2] * a[1, 1]) / det
    out[1, 2] = (a[0, 2] * a[1, 0] - a[0, 0] * a[1, 2]) / det
    out[2, 2] = (a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]) / det


@njit(cache=True)
def gate_blocks(P, z, H, R, m, starts, dims, after, thr, status, nis, yb, sb, keep):
    """Gate the blocks of a stacked measurement (module docstring) in their order.

    P (n, n) prior covariance, the prior error estimate zero (closed loop); z (>= m,), H (>= m,
    n), R (>= m, >= m): the stacked rows, m of them; block b has rows starts[b] .. starts[b] +
    dims[b] - 1 (dims <= 3), after[b] the block that must have been accepted first (-1: none),
    thr[b] its chi-square threshold. Out: status[b] (SKIPPED, REJECTED, ACCEPTED), nis[b],
    yb[b, :d] the conditional innovation, sb[b, :d, :d] its covariance, keep[:k] the rows of the
    accepted blocks; returns k. Cost O(n m^2 + m^3)."""
    n = P.shape[0]
    nbk = starts.shape[0]
    pht = np.empty((n, m))
    for i in range(n):  # P H^T, skipping the zeros of H (a GPS row has about 5 nonzeros)
        for r in range(m):
            pht[i, r] = 0.0
    for r in range(m):
        for k in range(n):
            h = H[r, k]
            if h != 0.0:
                for i in range(n):
                    pht[i, r] += P[i, k] * h
    S = np.empty((m, m))
    y = np.empty(m)
    for r in range(m):
        y[r] = z[r]
        for c in range(m):
            s = R[r, c]
            for k in range(n):
                h = H[r, k]
                if h != 0.0:
                    s += h * pht[k, c]
            S[r, c] = s
    inv = np.empty((3, 3))
    sbb = np.empty((3, 3))
    gain = np.empty((m, 3))
    nk = 0
    for b in range(nbk):
        a = after[b]
        if a >= 0 and status[a] != ACCEPTED:
            status[b] = SKIPPED
            nis[b] = math.nan
            continue
        r0, d = starts[b], dims[b]
        for i in range(d):
            for j in range(d):
                sbb[i, j] = S[r0 + i, r0 + j]
        _inv_small(sbb, d, inv)
        q = 0.0
        for i in range(d):
            yb[b, i] = y[r0 + i]
            for j in range(d):
                sb[b, i, j] = sbb[i, j]
                q += y[r0 + i] * inv[i, j] * y[r0 + j]
        nis[b] = q
        if not q <= thr[b]:
            status[b] = REJECTED
            continue
        status[b] = ACCEPTED
        for i in range(d):
            keep[nk] = r0 + i
            nk += 1
        # condition the other rows on this block: G = S[:, b] S_bb^-1; y -= G y_b; S -= G S[b, :]
        for r in range(m):
            for j in range(d):
                g = 0.0
                for i in range(d):
                    g += S[r, r0 + i] * inv[i, j]
                gain[r, j] = g
        ybk = np.empty(3)
        for i in range(d):
            ybk[i] = y[r0 + i]
        srow = np.empty((3, m))
        for i in range(d):
            for c in range(m):
                srow[i, c] = S[r0 + i, c]
        for r in range(m):
            for j in range(d):
                y[r] -= gain[r, j] * ybk[j]
            for c in range(m):
                s = 0.0
                for j in range(d):
                    s += gain[r, j] * srow[j, c]
                S[r, c] -= s
    return nk


@njit(cache=True)
def apply_psi_map(H, m, T, out):
    """out[:m] = H[:m] T: measurement rows written for phi-convention errors mapped to the psi
    model (H_psi = H_phi T, :func:`irsfusion.errors.fill_T`), skipping the zeros of H."""
    n = T.shape[0]
    for r in range(m):
        for c in range(n):
            out[r, c] = 0.0
        for k in range(n):
            h = H[r, k]
            if h != 0.0:
                for c in range(n):
                    t = T[k, c]
                    if t != 0.0:
                        out[r, c] += h * t


class Gate:
    """The chi-square thresholds of one filter, by dimension (computed once); ``by_key``: the
    probability of the models whose ``gate_key`` names it (``{"gnss": ...}``: [filter]
    gnss_gate_probability), the others take ``probability``."""

    def __init__(self, probability, by_key=None):
        self.probability = float(probability)
        self.by_key = {k: float(v) for k, v in (by_key or {}).items() if v is not None}
        self._thr = {}

    def __call__(self, dim, key=None):
        p = self.by_key.get(key, self.probability)
        t = self._thr.get((dim, p))
        if t is None:
            from .. import kalman

            t = self._thr[(dim, p)] = kalman.gate_threshold(dim, p)
        return t


def stacked_epoch(group, ep, P, to_model, gate):
    """The measurement update of one epoch for any measurement models (the generic path; the
    GPS position + velocity epoch of the NED frame has its compiled twin in
    :mod:`irsfusion.measurements.gps`): for each (model, j) of the group its (z, H, R) from
    ``measure``, H mapped to the filter's error model (``to_model``), the blocks gated in order
    (:func:`gate_blocks`, a model's ``after`` block accepted first), then one Kalman update of the
    accepted rows through :func:`irsfusion.kalman.correct` (filterpy, Joseph form). x starts at
    zero (closed loop); P (n, n) is updated in place. Returns (x, [(model, Innovation), ...])
    for the blocks that were gated."""
    from .. import kalman

    owner = getattr(group[0][0], "cache", None) if group else None
    if owner is not None and hasattr(owner, "stacked"):  # one measurement's own compiled epoch (gnss_tight)
        done = owner.stacked(group, ep, P, to_model, gate)
        if done is not None:
            return done
    n = P.shape[0]
    zs, hs, rs, mods = [], [], [], []
    names = {}
    ep.P, ep.to_model = P, to_model  # for a model's reset of its own states (gnss_tight's clock jump)
    for m, j in group:
        if m.after is not None and m.after not in names:
            continue  # its prerequisite gave no measurement at this epoch
        zhr = m.measure(j, ep)
        if zhr is None:
            continue
        z, H, R = zhr
        names[m.name] = len(mods)
        zs.append(np.asarray(z, float))
        hs.append(np.asarray(to_model(H), float))
        rs.append(np.asarray(R, float))
        mods.append(m)
    x = np.zeros(n)
    if not mods:
        return x, []
    dims = np.array([len(z) for z in zs], np.int64)
    if np.any(dims > 3) or np.any(dims < 1):
        raise ValueError(f"stacked_epoch: measurement blocks of 1 to 3 rows, got {dims.tolist()}")
    starts = np.concatenate([[0], np.cumsum(dims)[:-1]]).astype(np.int64)
    mtot = int(dims.sum())
    z = np.concatenate(zs)
    H = np.vstack(hs)
    R = np.zeros((mtot, mtot))
    for s, d, r in zip(starts, dims, rs):
        R[s:s + d, s:s + d] = r
    after = np.array([names.get(m.after, -1) if m.after is not None else -1 for m in mods], np.int64)
    thr = np.array([gate(m.dim, getattr(m, "gate_key", None)) for m in mods])
    nb = len(mods)
    status = np.zeros(nb, np.int64)
    nis = np.zeros(nb)
    yb = np.zeros((nb, 3))
    sb = np.zeros((nb, 3, 3))
    keep = np.zeros(mtot, np.int64)
    k = gate_blocks(P, z, H, R, mtot, starts, dims, after, thr, status, nis, yb, sb, keep)
    if k:
        sel = keep[:k]
        x, P[:] = kalman.correct(x, P, z[sel], R[np.ix_(sel, sel)], H[sel])
    out = []
    for b, m in enumerate(mods):
        if status[b] == SKIPPED:
            continue
        d = int(dims[b])
        out.append((m, kalman.Innovation(yb[b, :d].copy(), sb[b, :d, :d].copy(), float(nis[b]),
                                         bool(status[b] == ACCEPTED))))
    return x, out
