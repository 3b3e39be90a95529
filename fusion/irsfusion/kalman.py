"""The one adapter between irsfusion and filterpy's Kalman algebra.

filterpy's functional ``filterpy.kalman.update`` (Joseph form) does the algebra; this module
checks every shape first (filterpy 2.0.0's ``KalmanFilter.update(z, H=H)`` with a 1-D ``z``
silently broadcasts a 15-vector state to 15x3 -- the class is not used here), computes the
innovation and its covariance for gating and NIS, and returns new arrays (no hidden state).
filterpy is the update of the generic measurement path (:func:`correct`) and the reference of
the compiled one (:func:`joseph_update_into`, its algebra step by step), which the built-in NED
GPS epoch uses (:func:`irsfusion.measurements.gps.gps_run`; equal to filterpy's to 1e-12,
``tests/test_fast_update.py``).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from filterpy.kalman import update as _filterpy_update
from numba import njit


@dataclasses.dataclass(frozen=True)
class Innovation:
    y: np.ndarray  # innovation z - H x
    S: np.ndarray  # its covariance H P H^T + R
    nis: float  # y^T S^-1 y (Bar-Shalom et al. 2001, Eq. 5.4.2-3)
    accepted: bool


def _check(x, P, z, R, H):
    n = x.shape[0]
    if x.ndim != 1:
        raise ValueError(f"state must be 1-D, got shape {x.shape}")
    if P.shape != (n, n):
        raise ValueError(f"P must be {n}x{n}, got {P.shape}")
    if z.ndim != 1:
        raise ValueError(f"z must be 1-D, got shape {z.shape}")
    m = z.shape[0]
    if H.shape != (m, n):
        raise ValueError(f"H must be {m}x{n}, got {H.shape}")
    if R.shape != (m, m):
        raise ValueError(f"R must be {m}x{m}, got {R.shape}")


def gate_threshold(m: int, probability: float) -> float:
    """Chi-square innovation gate for an m-dimensional measurement: the chi-square(m) quantile of
    ``probability``, chi2.ppf(p, m) = 2 gammaincinv(m / 2, p) (the form scipy.stats uses, equal
    bit for bit; scipy.special alone keeps scipy.stats out of every command's start)."""
    from scipy.special import gammaincinv

    return float(2.0 * gammaincinv(m / 2.0, probability))


def innovation(x, P, z, R, H, threshold=np.inf) -> Innovation:
    """Innovation y = z - H x, its covariance S = H P H^T + R and NIS = y^T S^-1 y, with the
    chi-square gate (compiled: it runs at every measurement)."""
    x, P, z, R, H = (np.ascontiguousarray(a, float) for a in (x, P, z, R, H))
    _check(x, P, z, R, H)
    y, S, nis = _innovation_kernel(x, P, z, R, H)
    return Innovation(y, S, nis, bool(nis <= threshold))


@njit(cache=True)
def _innovation_kernel(x, P, z, R, H):
    y = z - H @ x
    S = H @ P @ H.T + R
    return y, S, float(y @ np.linalg.solve(S, y))


def correct(x, P, z, R, H):
    """Measurement update by filterpy (Joseph form). Returns (x_new, P_new)."""
    x, P, z, R, H = (np.asarray(a, float) for a in (x, P, z, R, H))
    _check(x, P, z, R, H)
    xn, Pn = _filterpy_update(x, P, z, R, H)
    xn = np.asarray(xn, float)
    if xn.shape != x.shape or Pn.shape != P.shape:  # guard against filterpy broadcasting
        raise RuntimeError(f"filterpy returned state {xn.shape} / covariance {Pn.shape}, expected {x.shape} / {P.shape}")
    return xn, 0.5 * (Pn + Pn.T)


def update_rows(x, P, z, R, H):
    """filterpy's update of a stacked epoch (:mod:`irsfusion.measurements.stacked`) on arrays
    built by the compiled kernels (float64, the shapes of :func:`_check`, checked by the
    kernels' construction): the reference of :func:`joseph_update_into`. Returns (x_new, P_new)
    with P_new not yet symmetrized (:func:`irsfusion.filtercore.epoch_feedback` does it)."""
    xn, Pn = _filterpy_update(x, P, z, R, H)
    if xn.shape != x.shape or Pn.shape != P.shape:  # guard against filterpy broadcasting
        raise RuntimeError(f"filterpy returned state {xn.shape} / covariance {Pn.shape}, expected {x.shape} / {P.shape}")
    return xn, Pn


# ---- the compiled update of the built-in measurements --------------------------------------


@njit(cache=True)
def _inv_lu(S, m, out, lu, perm):
    """out[:m, :m] = S[:m, :m]^-1 by LU with partial pivoting (what numpy.linalg.inv, the
    inverse filterpy's update takes, does through LAPACK getrf/getri; Golub & Van Loan 4th ed.
    Sec. 3.4), written out for the small S of one epoch (m <= 6 for the GPS epoch)."""
    for i in range(m):
        perm[i] = i
        for j in range(m):
            lu[i, j] = S[i, j]
    for c in range(m):
        p, big = c, abs(lu[c, c])
        for r in range(c + 1, m):
            if abs(lu[r, c]) > big:
                p, big = r, abs(lu[r, c])
        if p != c:
            for j in range(m):
                lu[c, j], lu[p, j] = lu[p, j], lu[c, j]
            perm[c], perm[p] = perm[p], perm[c]
        for r in range(c + 1, m):
            f = lu[r, c] / lu[c, c]
            lu[r, c] = f
            for j in range(c + 1, m):
                lu[r, j] -= f * lu[c, j]
    for col in range(m):  # solve L U out[:, col] = e_perm
        for i in range(m):
            s = 1.0 if perm[i] == col else 0.0
            for j in range(i):
                s -= lu[i, j] * out[j, col]
            out[i, col] = s
        for i in range(m - 1, -1, -1):
            s = out[i, col]
            for j in range(i + 1, m):
                s -= lu[i, j] * out[j, col]
            out[i, col] = s / lu[i, i]


@njit(cache=True)
def joseph_update_into(x, P, z, R, H, m, xo, Po):
    """The Kalman update of filterpy.kalman.update as kalman.update_rows calls it, compiled:
    the same algebra (Joseph form; Brown & Hwang 4th ed. Sec. 4.2, Eq. 4.2.18; Bucy & Joseph
    1968), step by step as filterpy takes it:

        y = z - H x,  S = H P H^T + R,  K = P H^T S^-1,  x+ = x + K y,
        P+ = (I - K H) P (I - K H)^T + K R K^T,

    on the first m rows of z (>= m,), H (>= m, n) and R (>= m, >= m); x (n,), P (n, n) are
    read only, the result goes to xo (n,) and Po (n, n). The products are associated for
    small work: (I - K H) P = P - K (H P), and A (I - K H)^T + K R K^T = A - (A H^T - K R) K^T
    (A = (I - K H) P), the upper triangle computed and mirrored (filterpy's result differs from
    its transpose by round-off, which the caller's symmetrization removes); only the columns of
    H with a nonzero entry enter the products with H (a GPS epoch's rows touch 6 to 12 states).
    So the round-off differs from that of filterpy's BLAS calls, nothing else:
    tests/test_fast_update.py checks 1e-12 relative on every built-in measurement."""
    joseph_update_ws(x, P, z, R, H, m, xo, Po, joseph_workspace(P.shape[0], m))


@njit(cache=True)
def joseph_workspace(n, mmax):
    """The scratch of :func:`joseph_update_ws` for n states and up to mmax rows (allocated once
    by a caller that updates many epochs: the compiled GPS epochs, measurements.gps.gps_run)."""
    return (np.empty(n, np.int64), np.empty((n, mmax)), np.empty((n, mmax)), np.empty((n, mmax)),
            np.empty((mmax, n)), np.empty((mmax, n)), np.empty((mmax, mmax)), np.empty((mmax, mmax)),
            np.empty((mmax, mmax)), np.empty(mmax, np.int64), np.empty(mmax))


@njit(cache=True)
def joseph_update_ws(x, P, z, R, H, m, xo, Po, ws):
    """:func:`joseph_update_into` with its scratch ws (:func:`joseph_workspace`, m <= its mmax):
    the same arithmetic, without an allocation an epoch."""
    n = P.shape[0]
    nzc, pht, K, W, HP, Kt, S, Si, lu, perm, y = ws  # nzc: the columns of H with a nonzero entry
    c = 0
    for k in range(n):
        for r in range(m):
            if H[r, k] != 0.0:
                nzc[c] = k
                c += 1
                break
    # pht: P H^T; W: K R, then A H^T - K R (their first m columns / rows in use)
    for r in range(m):  # y = z - H x;  H P (row by row)
        hx = 0.0
        for j in range(n):
            HP[r, j] = 0.0
        for a in range(c):
            k = nzc[a]
            h = H[r, k]
            hx += h * x[k]
            for j in range(n):
                HP[r, j] += h * P[k, j]
        y[r] = z[r] - hx
    sym = True  # P exactly symmetric (the filter's always is: every step mirrors it)
    for i in range(n):
        for j in range(i):
            if P[i, j] != P[j, i]:
                sym = False
    for i in range(n):  # P H^T; with P symmetric it is (H P)^T bit for bit: the same products in the same order
        for r in range(m):
            if sym:
                pht[i, r] = HP[r, i]
                continue
            s = 0.0
            for a in range(c):
                k = nzc[a]
                s += P[i, k] * H[r, k]
            pht[i, r] = s
    for r in range(m):  # S = (H P) H^T + R
        for q in range(m):
            s = 0.0
            for a in range(c):
                k = nzc[a]
                s += HP[r, k] * H[q, k]
            S[r, q] = s + R[r, q]
    _inv_lu(S, m, Si, lu, perm)
    for i in range(n):  # K = P H^T S^-1;  x+ = x + K y;  K R
        dx = 0.0
        for q in range(m):
            s = 0.0
            for r in range(m):
                s += pht[i, r] * Si[r, q]
            K[i, q] = s
            Kt[q, i] = s
            dx += s * y[q]
        xo[i] = x[i] + dx
        for q in range(m):
            s = 0.0
            for r in range(m):
                s += K[i, r] * R[r, q]
            W[i, q] = s
    A = Po  # (I - K H) P = P - K (H P), then the result in place
    for i in range(n):
        for j in range(n):
            A[i, j] = P[i, j]
        for q in range(m):
            f = K[i, q]
            for j in range(n):
                A[i, j] -= f * HP[q, j]
    for i in range(n):  # W = A H^T - K R
        for r in range(m):
            s = 0.0
            for a in range(c):
                k = nzc[a]
                s += A[i, k] * H[r, k]
            W[i, r] = s - W[i, r]
    # P+ = A - W K^T, upper triangle (row i of A is read for row i of the result only), mirrored
    for i in range(n):
        for q in range(m):
            f = W[i, q]
            for j in range(i, n):
                A[i, j] -= f * Kt[q, j]
    for i in range(n):
        for j in range(i):
            A[i, j] = A[j, i]
