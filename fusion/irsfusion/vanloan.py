"""Van Loan discretization of the continuous error model: Phi = exp(F dt) and the discrete
process noise Qd (Van Loan 1978, IEEE T-AC 23(3); Brown & Hwang 4th ed. Sec. 3.9), by scaling and
squaring of the Taylor series of the block exponential (see :func:`discretize`), with the
plain-loop matrix products the compiled filter uses (no BLAS dispatch on small matrices).
Re-exported by :mod:`irsfusion.errors`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

VL_THETA = 0.5  # scaling target: h * max(||F||_1, ||F||_inf) <= 0.5 after scaling
VL_ORDER_PHI = 13  # Taylor order guaranteeing < 1e-14 relative error of Phi at theta = 0.5
VL_ORDER_QD = 17  # number of Taylor terms guaranteeing < 1e-14 relative error of Qd at theta = 0.5
_VL_STOP = 1e-17  # early stop: a term below this fraction of the sum (remainder < that term)


@njit(cache=True)
def _norm1(a, n):
    best = 0.0
    for j in range(n):
        s = 0.0
        for i in range(n):
            s += abs(a[i, j])
        best = max(best, s)
    return best


@njit(cache=True)
def _norminf(a, n):
    best = 0.0
    for i in range(n):
        s = 0.0
        for j in range(n):
            s += abs(a[i, j])
        best = max(best, s)
    return best


@njit(cache=True)
def _sparse_left(out, rowptr, cols, vals, x, n):
    """out = S x for S in compressed-row form (S = F h, mostly zeros)."""
    for i in range(n):
        for j in range(n):
            out[i, j] = 0.0
        for p in range(rowptr[i], rowptr[i + 1]):
            k = cols[p]
            v = vals[p]
            for j in range(n):
                out[i, j] += v * x[k, j]


@njit(cache=True)
def matmul_into(out, a, b, n):
    """out = a b for n x n arrays, plain loops skipping the zeros of a (no BLAS dispatch)."""
    for i in range(n):
        for j in range(n):
            out[i, j] = 0.0
        for k in range(n):
            aik = a[i, k]
            if aik != 0.0:
                for j in range(n):
                    out[i, j] += aik * b[k, j]


@njit(cache=True)
def discretize_into(Phi, Qd, F, GQGt, dt):
    """Van Loan discretization written into Phi and Qd (n, n); see :func:`discretize`."""
    n = F.shape[0]
    # scaling: h = dt / 2^s with h * max(||F||_1, ||F||_inf) <= VL_THETA
    nrm = max(_norm1(F, n), _norminf(F, n)) * abs(dt)
    s = 0
    while nrm > VL_THETA:
        nrm *= 0.5
        s += 1
    h = dt / 2.0**s
    # compressed rows of F h
    rowptr = np.zeros(n + 1, np.int64)
    cols = np.empty(n * n, np.int64)
    vals = np.empty(n * n)
    nz = 0
    for i in range(n):
        for j in range(n):
            if F[i, j] != 0.0:
                cols[nz] = j
                vals[nz] = F[i, j] * h
                nz += 1
        rowptr[i + 1] = nz
    term = np.empty((n, n))
    tq = np.empty((n, n))
    work = np.empty((n, n))
    # Phi(h) = sum_k (F h)^k / k!,  P_k = (F h) P_{k-1} / k
    for i in range(n):
        for j in range(n):
            term[i, j] = 0.0
            Phi[i, j] = 0.0
        term[i, i] = 1.0
        Phi[i, i] = 1.0
    phi_norm = 1.0
    for k in range(1, VL_ORDER_PHI + 1):
        _sparse_left(work, rowptr, cols, vals, term, n)
        inv = 1.0 / k
        for i in range(n):
            for j in range(n):
                term[i, j] = work[i, j] * inv
                Phi[i, j] += term[i, j]
        if k % 2 == 1 or k == VL_ORDER_PHI:  # norms are cheap but not free: every other term
            tn = _norm1(term, n)
            phi_norm = _norm1(Phi, n)
            if tn <= _VL_STOP * phi_norm:
                break
    # Qd(h) = sum_{k>=1} h^k / k! L^{k-1}(Q), L(X) = F X + X F^T:
    # T_1 = h Q, T_{k+1} = (S T_k + (S T_k)^T) / (k+1), S = F h (T_k symmetric)
    for i in range(n):
        for j in range(n):
            tq[i, j] = 0.5 * h * (GQGt[i, j] + GQGt[j, i])
            Qd[i, j] = tq[i, j]
    qd_norm = _norm1(Qd, n)
    if qd_norm > 0.0:
        for k in range(1, VL_ORDER_QD):
            _sparse_left(work, rowptr, cols, vals, tq, n)
            inv = 1.0 / (k + 1)
            for i in range(n):
                for j in range(i, n):
                    v = (work[i, j] + work[j, i]) * inv
                    tq[i, j] = v
                    tq[j, i] = v
            for i in range(n):
                for j in range(n):
                    Qd[i, j] += tq[i, j]
            if k % 2 == 1 or k == VL_ORDER_QD - 1:
                if _norm1(tq, n) <= _VL_STOP * _norm1(Qd, n):
                    break
    # squaring of the block exponential, in the (Phi, Qd) coordinates:
    # Phi(2h) = Phi(h)^2,  Qd(2h) = Phi(h) Qd(h) Phi(h)^T + Qd(h)
    for _ in range(s):
        matmul_into(work, Phi, Qd, n)  # W = Phi Qd
        for i in range(n):
            for j in range(n):
                tq[i, j] = work[j, i]  # W^T
        matmul_into(term, Phi, tq, n)  # Phi W^T = Phi Qd Phi^T (the zero rows of Phi are skipped)
        for i in range(n):
            for j in range(i, n):
                v = 0.5 * (term[i, j] + term[j, i] + Qd[i, j] + Qd[j, i])
                Qd[i, j] = v
                Qd[j, i] = v
        matmul_into(work, Phi, Phi, n)
        for i in range(n):
            for j in range(n):
                Phi[i, j] = work[i, j]


@njit(cache=True)
def discretize(F, GQGt, dt):
    """Transition matrix Phi = exp(F dt) and discrete process noise
    Qd = int_0^dt exp(F s) GQGt exp(F s)^T ds, by the Van Loan method (Van Loan 1978,
    "Computing integrals involving the matrix exponential", IEEE T-AC 23(3); Brown & Hwang
    4th ed. Sec. 3.9): exp([[-F, GQGt], [0, F^T]] dt) = [[Phi^-1, Phi^-1 Qd], [0, Phi^T]].

    The block exponential is evaluated by scaling and squaring of its Taylor series, using its
    block-triangular structure instead of forming the 2n x 2n matrix:
      * scaling: h = dt / 2^s with theta = h max(||F||_1, ||F||_inf) <= 0.5;
      * Taylor series of the two blocks at h: Phi(h) = sum (F h)^k / k! and
        Qd(h) = sum_{k>=1} h^k/k! L^{k-1}(GQGt) with L(X) = F X + X F^T, ||h L|| <= 2 theta;
        the remainder bounds (theta^(m+1)/(m+1)! e^theta for Phi, (2 theta)^m / (m+1)! / (3 - e)
        for Qd, relative) give < 1e-14 with m = 13 and 17 terms, which are the maxima used; the
        series stop earlier once a term falls below 1e-17 of the sum, which bounds the remainder
        by that term because ||h F|| <= 1/2 and ||h L|| <= 1 make the terms shrink geometrically;
      * squaring: the square of the block exponential is, in these coordinates,
        Phi(2h) = Phi(h)^2, Qd(2h) = Phi(h) Qd(h) Phi(h)^T + Qd(h)  (s times).
    F is multiplied in compressed-row form (error-state F is mostly zeros). Plain loops, no BLAS.
    """
    n = F.shape[0]
    Phi = np.empty((n, n))
    Qd = np.empty((n, n))
    discretize_into(Phi, Qd, F, GQGt, dt)
    return Phi, Qd


def discretize_reference(F, GQGt, dt):
    """Van Loan with scipy.linalg.expm of the full 2n block (test reference). GQGt is normalized
    to unit norm before the exponential (the upper-right block is linear in it) so that a tiny
    Q next to an O(1) F keeps its relative accuracy."""
    from scipy.linalg import expm

    F = np.asarray(F, float)
    Q = np.asarray(GQGt, float)
    n = F.shape[0]
    scale = np.abs(Q).max()
    scale = scale if scale > 0 else 1.0
    a = np.zeros((2 * n, 2 * n))
    a[:n, :n] = -F
    a[:n, n:] = Q / scale
    a[n:, n:] = F.T
    b = expm(a * dt)
    phi = b[n:, n:].T
    qd = phi @ b[:n, n:] * scale
    return phi, 0.5 * (qd + qd.T)
