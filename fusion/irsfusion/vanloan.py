"""Van Loan discretization of the continuous error model: Phi = exp(F dt) and the discrete
process noise Qd (Van Loan 1978, IEEE T-AC 23(3); Brown & Hwang 4th ed. Sec. 3.9), by scaling and
squaring of the Taylor series of the block exponential (see :func:`discretize`), with the
plain-loop matrix products the compiled filter uses (no BLAS dispatch on small matrices).
Re-exported by :mod:`irsfusion.errors`.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numba.extending import register_jitable

VL_THETA = 0.5  # scaling target: h * max(||F||_1, ||F||_inf) <= 0.5 after scaling
VL_ORDER_PHI = 13  # Taylor order guaranteeing < 1e-14 relative error of Phi at theta = 0.5
VL_ORDER_QD = 17  # number of Taylor terms guaranteeing < 1e-14 relative error of Qd at theta = 0.5
_VL_STOP = 1e-17  # early stop: a term below this fraction of the sum (remainder < that term)
VL_BALANCE_SWEEPS = 3  # diagonal balancing sweeps before the scaling (see _balance)

# helpers only kernels call are numba.extending.register_jitable: compiled into their callers, without
# a CPython wrapper and a cache entry of their own (about a third less first compile each; README Speed)


@register_jitable
def _balance(F, d, dinv, n):
    """Diagonal balancing (Osborne 1960; Parlett & Reinsch 1969, as LAPACK dgebal without the
    permutations) by powers of 2, so that the scaling is exact in floating point: d (n,) with
    D^-1 F D (entries F_ij d_j / d_i) having comparable off-diagonal row and column norms; at
    most VL_BALANCE_SWEEPS sweeps. exp(D^-1 F D h) = D^-1 exp(F h) D exactly, and the error-state
    F (position <- velocity <- attitude, metres next to radians: norm 15-30 at 1 g, 5-6
    squarings at a 1-s step) balances to a norm below 0.1 in 2-3 sweeps (no squaring)."""
    # dinv = 1 / d: the divisions by d are multiplications by it (exact: powers of 2, the same
    # values bit for bit; the divisions were a fifth of the Van Loan step's time)
    # the off-diagonal nonzeros of F by row (rc: their columns) and by column (cr: their rows), in
    # ascending order: the sums below run over them only (a zero adds an exact zero: the same sums
    # bit for bit; the error-state F is 85 % zeros)
    rp = np.zeros(n + 1, np.int64)
    rc = np.empty(n * n, np.int64)
    cp = np.zeros(n + 1, np.int64)
    cr = np.empty(n * n, np.int64)
    nr, nc = 0, 0
    for i in range(n):
        d[i] = 1.0
        dinv[i] = 1.0
        for j in range(n):
            if j != i and F[i, j] != 0.0:
                rc[nr] = j
                nr += 1
            if j != i and F[j, i] != 0.0:
                cr[nc] = j
                nc += 1
        rp[i + 1] = nr
        cp[i + 1] = nc
    for _ in range(VL_BALANCE_SWEEPS):
        changed = False
        for i in range(n):
            c = 0.0
            r = 0.0
            for p in range(cp[i], cp[i + 1]):
                j = cr[p]
                c += abs(F[j, i]) * d[i] * dinv[j]
            for p in range(rp[i], rp[i + 1]):
                j = rc[p]
                r += abs(F[i, j]) * d[j] * dinv[i]
            if c == 0.0 or r == 0.0:
                continue
            f = 1.0
            c0, r0 = c, r
            while c < 0.5 * r:
                c *= 2.0
                r *= 0.5
                f *= 2.0
            while c >= 2.0 * r:
                c *= 0.5
                r *= 2.0
                f *= 0.5
            if f != 1.0 and c + r < 0.95 * (c0 + r0):
                d[i] *= f
                dinv[i] = 1.0 / d[i]
                changed = True
        if not changed:
            break


@register_jitable
def _norm1(a, n):
    best = 0.0
    for j in range(n):
        s = 0.0
        for i in range(n):
            s += abs(a[i, j])
        best = max(best, s)
    return best


@register_jitable
def _norminf(a, n):
    best = 0.0
    for i in range(n):
        s = 0.0
        for j in range(n):
            s += abs(a[i, j])
        best = max(best, s)
    return best


@register_jitable
def _balanced_norm(F, d, dinv, n):
    """max(||D^-1 F D||_1, ||D^-1 F D||_inf) (dinv = 1 / d)."""
    c1 = 0.0
    ci = 0.0
    for j in range(n):
        sc = 0.0
        sr = 0.0
        for i in range(n):
            sc += abs(F[i, j]) * d[j] * dinv[i]  # = / d[i] (exact: powers of 2)
            sr += abs(F[j, i]) * d[i] * dinv[j]
        c1 = max(c1, sc)
        ci = max(ci, sr)
    return max(c1, ci)


@register_jitable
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


@register_jitable
def _diag_rows(rowptr, cols, n, diag):
    """diag[i]: row i of the compressed F h has no entry off its diagonal (a sensor error's row:
    a random walk's zero row, a Gauss-Markov -1/tau)."""
    for i in range(n):
        diag[i] = True
        for p in range(rowptr[i], rowptr[i + 1]):
            if cols[p] != i:
                diag[i] = False


@njit(cache=True)
def discretize_into(Phi, Qd, F, GQGt, dt):
    """Van Loan discretization written into Phi and Qd (n, n); see :func:`discretize`."""
    n = F.shape[0]
    # balancing: the series below run on Fb = D^-1 F D, Qb = D^-1 GQGt D^-1 (exact powers of 2);
    # Phi = D Phi_b D^-1, Qd = D Qd_b D at the end
    d = np.empty(n)
    dinv = np.empty(n)  # 1 / d: multiplications instead of divisions, exact (powers of 2)
    _balance(F, d, dinv, n)
    # the early stop of the series: a term below _VL_STOP of the sum in the balanced coordinates,
    # where every state is in the unit the balancing gives it (entries of comparable size): the
    # remainder bound holds there (||Fb h|| <= VL_THETA), entry by entry up to that scaling
    stop = _VL_STOP
    # Qd's entries are products of two states' scales (D Qd_b D): its stop is tightened by
    # cond(D), which keeps every entry as accurate as before (measured against a long-double
    # reference, tests/test_errors.py)
    dmax, dmin = 1.0, 1.0
    for i in range(n):
        dmax = max(dmax, d[i])
        dmin = min(dmin, d[i])
    stop_q = _VL_STOP / (dmax / dmin)
    # scaling: h = dt / 2^s with h * max(||Fb||_1, ||Fb||_inf) <= VL_THETA
    nrm = _balanced_norm(F, d, dinv, n) * abs(dt)
    s = 0
    while nrm > VL_THETA:
        nrm *= 0.5
        s += 1
    h = dt / 2.0**s
    # compressed rows of Fb h
    rowptr = np.zeros(n + 1, np.int64)
    cols = np.empty(n * n, np.int64)
    vals = np.empty(n * n)
    nz = 0
    for i in range(n):
        for j in range(n):
            if F[i, j] != 0.0:
                cols[nz] = j
                vals[nz] = F[i, j] * (d[j] / d[i]) * h
                nz += 1
        rowptr[i + 1] = nz
    term = np.empty((n, n))
    tq = np.empty((n, n))
    work = np.empty((n, n))
    ct = np.empty(n)
    cp = np.empty(n)
    sparse = (rowptr, cols, vals)
    # a row of F h with no entry off its diagonal (a sensor error: a random walk's zero row, a
    # Gauss-Markov -1/tau): its row of every power (F h)^k is c^k e_i^T (both series use it)
    diag = np.empty(n, np.bool_)
    _diag_rows(rowptr, cols, n, diag)
    _phi_series(Phi, sparse, diag, term, work, ct, cp, n, stop)
    _qd_series(Qd, GQGt, dinv, h, sparse, diag, tq, work, ct, cp, n, stop_q)
    _square(Phi, Qd, s, term, tq, work, n)
    # back from the balanced coordinates (exact: powers of 2)
    for i in range(n):
        for j in range(n):
            Phi[i, j] *= d[i] * dinv[j]
            Qd[i, j] *= d[i] * d[j]


@njit(cache=True)
def _phi_series(Phi, sparse, diag, term, work, ct, cp, n, stop):
    """Phi(h) of :func:`discretize_into` by its series in the balanced coordinates (sparse: the
    compressed rows of Fb h, diag: its rows with no entry off the diagonal, :func:`_diag_rows`);
    term, work, ct, cp scratch."""
    rowptr, cols, vals = sparse
    # Phi(h) = sum_k (F h)^k / k!,  P_k = (F h) P_{k-1} / k
    for i in range(n):
        for j in range(n):
            term[i, j] = 0.0
            work[i, j] = 0.0
            Phi[i, j] = 0.0
        term[i, i] = 1.0
        Phi[i, i] = 1.0
    # a row of F h with no entry off its diagonal (a sensor error: a random walk's zero row, a
    # Gauss-Markov -1/tau) keeps row i of every power (F h)^k at c^k e_i^T, so only its diagonal
    # is computed below: its off-diagonal products are with exact zeros and add exact zeros, so
    # every sum is the one of the full loop bit for bit (half the rows at 19 states, 16 of 25)
    # one pass per term: the product, the division by k, the sum and the norms together
    cur, nxt = term, work
    for k in range(1, VL_ORDER_PHI + 1):
        inv = 1.0 / k
        check = k % 2 == 1 or k == VL_ORDER_PHI  # norms are cheap but not free: every other term
        if check:
            for j in range(n):
                ct[j] = 0.0
                cp[j] = 0.0
        for i in range(n):
            if diag[i]:  # only (i, i): the off-diagonal entries of the row stay the zeros set above
                s = 0.0
                for p in range(rowptr[i], rowptr[i + 1]):
                    s += vals[p] * cur[i, i]
                t = s * inv
                nxt[i, i] = t
                Phi[i, i] += t
                if check:
                    ct[i] += abs(t)
                    cp[i] += abs(Phi[i, i])
                continue
            for j in range(n):
                nxt[i, j] = 0.0
            for p in range(rowptr[i], rowptr[i + 1]):
                c = cols[p]
                v = vals[p]
                if diag[c]:  # row c of the power is c^k e_c^T: one product, in its place in the sum
                    nxt[i, c] += v * cur[c, c]
                else:
                    for j in range(n):
                        nxt[i, j] += v * cur[c, j]
            for j in range(n):
                t = nxt[i, j] * inv
                nxt[i, j] = t
                Phi[i, j] += t
                if check:
                    ct[j] += abs(t)
                    cp[j] += abs(Phi[i, j])
        cur, nxt = nxt, cur
        if check:  # max of ct and cp by loops (ndarray.max adds numba's reduction to the compile)
            mt, mp = 0.0, 0.0
            for j in range(n):
                mt = max(mt, ct[j])
                mp = max(mp, cp[j])
            if mt <= stop * mp:
                break


@register_jitable
def _qd_skip(GQGt, diag, n):
    """The sensor-error block of Qd's series: when the rows of F h with no entry off the
    diagonal (diag, :func:`_diag_rows`: the sensor errors) are the rows m .. n-1 and every pair
    i != j of them has GQGt[i, j] = GQGt[j, i] = 0 (independent noises, fill_GQGt), then W =
    S T_k has W[i, j] = S[i, i] T_k[i, j] there and every term T_k[i, j] is an exact zero (a
    sensor error is driven by its own noise only; Van Loan 1978 with F block-triangular).
    Returns that m (n otherwise: the full series)."""
    m = 0
    while m < n and not diag[m]:
        m += 1
    for i in range(m, n):
        if not diag[i]:
            return n
        for j in range(m, n):
            if j != i and (GQGt[i, j] != 0.0 or GQGt[j, i] != 0.0):
                return n
    return m


@register_jitable
def _sparse_left_masked(out, rowptr, cols, vals, x, n, m):
    """out = S x for S in compressed-row form (S = F h, mostly zeros), on the entries Qd's series
    reads (m: :func:`_qd_skip`): rows 0 .. m-1 whole, of a row i >= m its diagonal and columns
    0 .. m-1; its other entries are the exact zeros of :func:`_qd_skip`, neither written nor
    read, and the products with them are skipped. A skipped product is an exact zero and out
    is never -0 (a row starts at 0.0 + its first product): the same sums as the full product
    bit for bit (a fifth less work at 19 states, a third at 25). A row's first product is added
    to the zero as it is written, not in a pass of its own (a sixth less time at 25 states)."""
    for i in range(n):
        p0, p1 = rowptr[i], rowptr[i + 1]
        if i >= m:  # a sensor error's row: at most one entry, on the diagonal
            if p0 == p1:  # a random walk's zero row
                for j in range(m):
                    out[i, j] = 0.0
                out[i, i] = 0.0
                continue
            v = vals[p0]
            for j in range(m):
                out[i, j] = 0.0 + v * x[i, j]
            out[i, i] = 0.0 + v * x[i, i]
            continue
        if p0 == p1:
            for j in range(n):
                out[i, j] = 0.0
            continue
        k = cols[p0]
        v = vals[p0]
        if k < m:
            for j in range(n):
                out[i, j] = 0.0 + v * x[k, j]
        else:
            for j in range(n):
                out[i, j] = 0.0
            for j in range(m):
                out[i, j] += v * x[k, j]
            out[i, k] += v * x[k, k]
        for p in range(p0 + 1, p1):
            k = cols[p]
            v = vals[p]
            if k < m:
                for j in range(n):
                    out[i, j] += v * x[k, j]
            else:  # row k of x: columns 0 .. m-1 and its diagonal
                for j in range(m):
                    out[i, j] += v * x[k, j]
                out[i, k] += v * x[k, k]


@njit(cache=True, inline="always")
def _qd_entry(tq, Qd, work, inv, i, j):
    """Entry (i, j) of T_{k+1} = (W + W^T) / (k + 1) into tq and added to Qd (:func:`_qd_term`);
    returns (T_{k+1}[i, j], Qd[i, j]) for the stop test's norms."""
    v = (work[i, j] + work[j, i]) * inv
    tq[i, j] = v
    q = Qd[i, j] + v
    Qd[i, j] = q
    return v, q


@register_jitable
def _qd_term(tq, Qd, work, inv, n, m):
    """T_{k+1} = (W + W^T) / (k + 1) into tq and added to Qd on the entries of
    :func:`_sparse_left_masked`, row by row (each entry of the upper triangle computed twice,
    (a + b) = (b + a) exactly, with no strided store): of a row i < m every column, of a
    sensor-error row i >= m the columns 0 .. m-1 and its diagonal."""
    for i in range(n):
        for j in range(n if i < m else m):
            _qd_entry(tq, Qd, work, inv, i, j)
        if i >= m:
            _qd_entry(tq, Qd, work, inv, i, i)


@register_jitable
def _qd_term_norms(tq, Qd, work, inv, n, m, ct, cq):
    """:func:`_qd_term` with the stop test's norms: ct[j], cq[j] the column sums of |T_{k+1}|
    and |Qd| (||Qd||_1 = max cq: _norm1's sums, rows in the same order; a skipped entry would
    add an exact zero)."""
    for j in range(n):
        ct[j] = 0.0
        cq[j] = 0.0
    for i in range(n):
        for j in range(n if i < m else m):
            v, q = _qd_entry(tq, Qd, work, inv, i, j)
            ct[j] += abs(v)
            cq[j] += abs(q)
        if i >= m:
            v, q = _qd_entry(tq, Qd, work, inv, i, i)
            ct[i] += abs(v)
            cq[i] += abs(q)


@njit(cache=True)
def _qd_series(Qd, GQGt, dinv, h, sparse, diag, tq, work, ct, cq, n, stop_q):
    """Qd(h) of :func:`discretize_into` by its series in the balanced coordinates (dinv = 1 / d of
    the balancing; diag: :func:`_diag_rows`); tq, work, ct, cq scratch."""
    rowptr, cols, vals = sparse
    # Qd(h) = sum_{k>=1} h^k / k! L^{k-1}(Q), L(X) = F X + X F^T:
    # T_1 = h Q, T_{k+1} = (S T_k + (S T_k)^T) / (k+1), S = F h (T_k symmetric)
    for i in range(n):
        for j in range(n):
            tq[i, j] = 0.5 * h * (GQGt[i, j] + GQGt[j, i]) * (dinv[i] * dinv[j])  # / (d_i d_j), exact
            Qd[i, j] = tq[i, j]
    qd_norm = _norm1(Qd, n)
    if qd_norm > 0.0:
        m = _qd_skip(GQGt, diag, n)
        for i in range(m, n):  # the zeros of the sensor-error block: + 0.0 as every term adds (-0 -> 0)
            for j in range(m, n):
                if j != i:
                    Qd[i, j] += 0.0
        for k in range(1, VL_ORDER_QD):
            _sparse_left_masked(work, rowptr, cols, vals, tq, n, m)
            inv = 1.0 / (k + 1)
            if not (k % 2 == 1 or k == VL_ORDER_QD - 1):
                _qd_term(tq, Qd, work, inv, n, m)
                continue
            # every other term also the stop test's norms (cheap but not free)
            _qd_term_norms(tq, Qd, work, inv, n, m, ct, cq)
            mt, mq = 0.0, 0.0
            for j in range(n):
                mt = max(mt, ct[j])
                mq = max(mq, cq[j])
            if mt <= stop_q * mq:
                break


@njit(cache=True)
def _square(Phi, Qd, s, term, tq, work, n):
    """The s squarings of :func:`discretize_into`: (Phi, Qd)(h) -> (Phi, Qd)(2^s h)."""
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
      * balancing (:func:`_balance`): the series run on Fb = D^-1 F D and D^-1 GQGt D^-1 with
        D diagonal, powers of 2 (exact), and the results are mapped back (Phi = D Phi_b D^-1,
        Qd = D Qd_b D); the error-state F balances from a norm of 15-30 to below 0.1, so a 1-s
        step needs no squaring; the early stop below is taken in the balanced coordinates (the
        remainder below 1e-17 of the balanced norm: every entry accurate relative to the scale
        of its two states, which the original norm, dominated by the metre-per-radian entries,
        did not give the attitude and bias entries);
      * scaling: h = dt / 2^s with theta = h max(||Fb||_1, ||Fb||_inf) <= 0.5;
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
