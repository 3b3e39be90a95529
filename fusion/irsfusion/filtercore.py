"""The compiled per-IMU-sample part of the aided run: sensor-error correction of the increments,
the IRS mechanization (the same :func:`irsfusion.strapdown.step` as the free-inertial run) and
the error-state covariance propagation, between two measurement epochs.

The covariance is propagated every ``cov_steps`` IMU samples (and at every measurement epoch)
with Phi, Qd from the Van Loan discretization of the psi or phi model with the frame's own
rotation over the interval taken exactly (:func:`irsfusion.errors.discretize_transported`),
evaluated at the current state with the mean specific force and rate of the interval. In the closed loop the error state is zero between
updates, so only P is propagated.
"""

import math

import numpy as np
from numba import njit

from . import earth, errors, wander, wander_errors
from .attitude import quat_rotate, quat_to_mat
from .state import ALT, LAT, LON, Q0, VD, VE, VN
from .strapdown import step

# The carried accumulator ``acc`` of :func:`propagate` (kept across calls and chunks: navigator.AidedState):
# [0:3] gyro and [3:6] accelerometer increments since the last covariance grid point, [6] their time,
# [7:16] C_e^n there; with the GPS time-tag lag state (TOFF) also [16:19] the exponentially weighted
# sum of the navigation-frame specific force f^n = C_b^n dv / dt and [19] its weight, so that
# acc[16:19] / acc[19] is f^n averaged over the last LAG_ACCEL_TAU_S (measurements.gps.ins_acceleration).
ACC_FN, ACC_FW, ACC_SIZE = 16, 19, 20
# Time constant (s) of that average. The lag moves a velocity fix by the integral of a^n over the lag
# and over the receiver's own velocity averaging, tau times their mean acceleration (Groves 2013
# Sec. 17.3), not the last 10-ms interval's: 0.2 s spans a 50-ms lag and the 0.1-0.25 s smoothing
# of a 4-10 Hz receiver's velocity, and averages down a 3-50 Hz road vibration (gain 1/sqrt(1 +
# (2 pi f T)^2) < 0.26 above 3 Hz), while the car's turns and braking (> 1 s) pass.
LAG_ACCEL_TAU_S = 0.2


@njit(cache=True)
def _sandwich(P, Phi, Qd, tmp, n):
    """P <- Phi P Phi^T + Qd with plain loops (no BLAS dispatch on small matrices), skipping the
    zeros of Phi: the sensor-error rows of Phi are diagonal (sensor errors drive the navigation
    errors, not the reverse), so about 60-75 % of its entries are zero. The second product runs
    over Phi's nonzeros in compressed rows, in the order of the columns (the same sums as a
    dense loop skipping the zeros, without a branch per entry)."""
    errors.matmul_into(tmp, Phi, P, n)
    rowptr = np.empty(n + 1, np.int64)
    cols = np.empty(n * n, np.int64)
    vals = np.empty(n * n)
    nz = 0
    for j in range(n):
        rowptr[j] = nz
        for k in range(n):
            b = Phi[j, k]
            if b != 0.0:
                cols[nz] = k
                vals[nz] = b
                nz += 1
    rowptr[n] = nz
    for i in range(n):
        for j in range(i, n):
            s = Qd[i, j]
            for p in range(rowptr[j], rowptr[j + 1]):
                s += tmp[i, cols[p]] * vals[p]
            P[i, j] = s
            P[j, i] = s


@njit(cache=True, inline="always")
def _unmix(est, m, sx, sy, sz, ux, uy, uz):
    """w with (I + diag(s) + M) w = u, M the misalignment matrix whose six off-diagonals are
    est[m:m+6] (state.MISALIGN_IJ order): the exact inverse by Cramer's rule (3x3)."""
    a00, a01, a02 = 1.0 + sx, est[m], est[m + 1]
    a10, a11, a12 = est[m + 2], 1.0 + sy, est[m + 3]
    a20, a21, a22 = est[m + 4], est[m + 5], 1.0 + sz
    c00, c01, c02 = a11 * a22 - a12 * a21, a12 * a20 - a10 * a22, a10 * a21 - a11 * a20  # cofactors
    det = a00 * c00 + a01 * c01 + a02 * c02
    wx = (ux * c00 + uy * (a02 * a21 - a01 * a22) + uz * (a01 * a12 - a02 * a11)) / det
    wy = (ux * c01 + uy * (a00 * a22 - a02 * a20) + uz * (a02 * a10 - a00 * a12)) / det
    wz = (ux * c02 + uy * (a01 * a20 - a00 * a21) + uz * (a00 * a11 - a01 * a10)) / det
    return wx, wy, wz


@njit(cache=True)
def correct_increments(th, dv, dt, est, lay):
    """Subtract the estimated sensor errors from raw increments: (x_meas - b dt) / (1 + s)
    (inverse of the measurement model x_meas = (1 + s) x + b dt; Groves Eq. 4.17/4.18); with
    misalignment states (I + diag(s) + M)^-1 (x_meas - b dt), the inverse of
    x_meas = (I + S + M) x + b dt (Groves Eq. 4.16-4.18)."""
    bg, ba, sg, sa = lay.BG, lay.BA, lay.SG, lay.SA
    gx, gy, gz = th[0] - est[bg] * dt, th[1] - est[bg + 1] * dt, th[2] - est[bg + 2] * dt
    ax, ay, az = dv[0] - est[ba] * dt, dv[1] - est[ba + 1] * dt, dv[2] - est[ba + 2] * dt
    if lay.MG >= 0 or lay.MA >= 0:
        s0, s1, s2 = (est[sg], est[sg + 1], est[sg + 2]) if sg >= 0 else (0.0, 0.0, 0.0)
        f0, f1, f2 = (est[sa], est[sa + 1], est[sa + 2]) if sa >= 0 else (0.0, 0.0, 0.0)
        if lay.MG >= 0:
            gx, gy, gz = _unmix(est, lay.MG, s0, s1, s2, gx, gy, gz)
        else:
            gx, gy, gz = gx / (1.0 + s0), gy / (1.0 + s1), gz / (1.0 + s2)
        if lay.MA >= 0:
            ax, ay, az = _unmix(est, lay.MA, f0, f1, f2, ax, ay, az)
        else:
            ax, ay, az = ax / (1.0 + f0), ay / (1.0 + f1), az / (1.0 + f2)
        return (gx, gy, gz), (ax, ay, az)
    if sg >= 0:
        gx, gy, gz = gx / (1.0 + est[sg]), gy / (1.0 + est[sg + 1]), gz / (1.0 + est[sg + 2])
        ax, ay, az = ax / (1.0 + est[sa]), ay / (1.0 + est[sa + 1]), az / (1.0 + est[sa + 2])
    return (gx, gy, gz), (ax, ay, az)


@njit(cache=True)
def scalar_update(x, P, idx, val, z, r, threshold, a):
    """Scalar measurement update with a sparse H row (H[idx] = val): innovation, NIS gate and
    Joseph-form covariance update P <- (I - K H) P (I - K H)^T + r K K^T, written for the
    high-rate baro where a call into filterpy (~30 us) would dominate the run. It is the same
    algebra as filterpy.kalman.update, checked against it to 1e-12 in tests/test_fast_update.py.
    a: (2, n) scratch (P H^T and the gain K, each division done once). Returns (accepted, nis,
    y, s)."""
    n = x.shape[0]
    pht = a[0]
    K = a[1]
    for i in range(n):
        s_ = 0.0
        for j in range(idx.shape[0]):
            s_ += P[i, idx[j]] * val[j]
        pht[i] = s_  # P H^T
    s = r
    hx = 0.0
    for j in range(idx.shape[0]):
        s += val[j] * pht[idx[j]]
        hx += val[j] * x[idx[j]]
    y = z - hx
    nis = y * y / s
    if nis > threshold:
        return False, nis, y, s
    # K = P H^T / s;  Joseph: P - K (P H^T)^T - (P H^T) K^T + (H P H^T + r) K K^T
    for i in range(n):
        K[i] = pht[i] / s
        x[i] += K[i] * y
    for i in range(n):
        ki = K[i]
        ai = pht[i]
        for j in range(i, n):
            kj = K[j]
            v = P[i, j] - ki * pht[j] - ai * kj + s * ki * kj
            P[i, j] = v
            P[j, i] = v
    return True, nis, y, s


@njit(cache=True)
def propagate(nav, P, est, prev, k0, k1, dtheta, dv, dt, model, lay, tau, qc, cov_steps, row0, final,
              work, acc, nav_out, sd_out, est_out, baro, jb, rec):
    """Run IMU intervals k0 .. k1-1 (interval k ends at sample k+1) from nav (10,) at sample k0.
    baro = (baro_idx, baro_alt, baro_back, baro_hidx, baro_hval, baro_r, baro_thr, baro_rec,
    baro_nrej) and rec = (rec_cnt, rec_rows, rec_pprev, rec_phi, rec_pm, rec_bc), as tuples.

    nav, P, est (accumulated sensor-error estimates, indexed like the error state) and prev
    (6,: previous corrected increments, for coning/sculling) are updated in place; rows k+1 of
    nav_out, sd_out (sqrt diag P) and est_out are written. work: (6, n, n) scratch; acc (ACC_SIZE,):
    the increments and time accumulated since the last covariance grid point and C_e^n there,
    after its updates (kept across calls; errors.discretize_transported), and with the lag state
    the averaged f^n (:data:`ACC_FN`).
    The covariance is propagated at every sample index that is a multiple of cov_steps (a fixed
    grid, so that 1-Hz GPS epochs coincide with it); a measurement between two grid points
    uses P from the last grid point (the cost of this is measured in the README). The grid is
    global over a run streamed in chunks: row0 is the run's sample index of this chunk's row 0,
    so sample ``row`` is on the grid when (row0 + row) % cov_steps == 0; the last sample of the
    run is propagated to as well (final: this chunk ends the run; a chunk boundary is not a
    grid point, so consecutive chunks equal one call on the whole run).
    Baro fixes with sample index in (k0, k1] are applied here (scalar update + feedback) with
    the sparse row (baro_hidx, baro_hval) and variance baro_r of the baro measurement model
    (:class:`irsfusion.measurements.baro.Baro`, whose innovation convention the z below is:
    INS height moved to the fix time minus the bias-corrected baro height); jb is the index of
    the next unprocessed baro fix; returns the new jb. baro_rec (m, 4) receives
    (nis, accepted, y, sqrt(s)) per fix; baro_nrej[0] counts the rejected ones (so that the
    caller's gate-health step reads the verdicts only when one was rejected).

    Smoother storage (:mod:`irsfusion.smoother`; off when rec_pprev has no row, zero cost then):
    at every covariance propagation the grid record rec_cnt[0] receives its run row (row0 +
    row), P before (rec_pprev), Phi (rec_phi) and P after (rec_pm); rec_bc[jb] the correction
    fed back by baro fix jb (zeros when rejected)."""
    n = lay.n
    F, GQ, Phi, Qd, tmp = work[0], work[1], work[2], work[3], work[4]
    avec = work[5, 2:4]  # scalar_update's scratch
    xb = work[5, 1]
    lat, lon, h, vn, ve, vd = nav[LAT], nav[LON], nav[ALT], nav[VN], nav[VE], nav[VD]
    q = (nav[Q0], nav[Q0 + 1], nav[Q0 + 2], nav[Q0 + 3])
    pth = (prev[0], prev[1], prev[2])
    pdv = (prev[3], prev[4], prev[5])
    sth = acc[0:3]
    sdv = acc[3:6]
    f_n = np.empty(3)
    w_b = np.empty(3)
    sd = np.empty(n)
    baro_idx, baro_alt, baro_back, baro_hidx, baro_hval, baro_r, baro_thr, baro_rec, baro_nrej = baro
    rec_cnt, rec_rows, rec_pprev, rec_phi, rec_pm, rec_bc = rec
    for i in range(n):
        sd[i] = math.sqrt(P[i, i])
    nb = baro_idx.shape[0]
    acc_t = acc[6]
    c0 = acc[7:16]  # C_e^n at the last grid point, after its updates (errors.discretize_transported)
    if (row0 + k0) % cov_steps == 0:
        _put9(c0, errors.mat_en9(lat, lon))
    lag_on = lay.TOFF >= 0
    for k in range(k0, k1):
        th, vv = correct_increments((dtheta[k, 0], dtheta[k, 1], dtheta[k, 2]), (dv[k, 0], dv[k, 1], dv[k, 2]), dt[k], est, lay)
        lat, lon, h, vn, ve, vd, q = step(lat, lon, h, vn, ve, vd, q, th, vv, pth, pdv, dt[k])
        pth, pdv = th, vv
        if lag_on:  # f^n averaged over LAG_ACCEL_TAU_S: a first-order low-pass, exact for f^n constant over dt
            e = math.exp(-dt[k] / LAG_ACCEL_TAU_S)
            fx, fy, fz = quat_rotate(q, vv[0] / dt[k], vv[1] / dt[k], vv[2] / dt[k])
            acc[ACC_FN] = e * acc[ACC_FN] + (1.0 - e) * fx
            acc[ACC_FN + 1] = e * acc[ACC_FN + 1] + (1.0 - e) * fy
            acc[ACC_FN + 2] = e * acc[ACC_FN + 2] + (1.0 - e) * fz
            acc[ACC_FW] = e * acc[ACC_FW] + (1.0 - e)
        for i in range(3):
            sth[i] += th[i]
            sdv[i] += vv[i]
        acc_t += dt[k]
        row = k + 1
        grid = (row0 + row) % cov_steps == 0 or (final and row == nav_out.shape[0] - 1)
        if grid:
            # error model at the current state with the interval's mean f^b and w_ib^b
            fx, fy, fz = quat_rotate(q, sdv[0] / acc_t, sdv[1] / acc_t, sdv[2] / acc_t)
            f_n[0], f_n[1], f_n[2] = fx, fy, fz
            for i in range(3):
                w_b[i] = sth[i] / acc_t
            c = quat_to_mat(q)
            errors.fill_F(F, model, lat, h, vn, ve, vd, f_n, c, w_b, lay, tau)
            errors.fill_GQGt(GQ, c, qc, lay)
            # the Van Loan step with the frame's rotation over it taken exactly (C_e^n then and now)
            c1 = errors.mat_en9(lat, lon)
            wx, wy, wz = earth.omega_en_n(lat, h, vn, ve)  # w_en^n (Groves Eq. 5.44, as in errors.fill_F)
            # errors.discretize_transported's three steps, called here so that every caller shares
            # the one compiled Van Loan kernel
            errors.add_transport(F, wx, wy, wz, lay)
            errors.discretize_into(Phi, Qd, F, GQ, acc_t)
            errors.rotate_columns(Phi, c1, c0, lay)
            _put9(c0, c1)
            g = rec_cnt[0]
            if g < rec_pprev.shape[0]:  # smoother storage (Rauch, Tung & Striebel 1965)
                rec_rows[g] = row0 + row
                for i in range(n):  # element loops: numba's array assignment costs ~2 s of compile
                    for j in range(n):
                        rec_pprev[g, i, j] = P[i, j]
                        rec_phi[g, i, j] = Phi[i, j]
            _sandwich(P, Phi, Qd, tmp, n)
            if g < rec_pprev.shape[0]:
                for i in range(n):
                    for j in range(n):
                        rec_pm[g, i, j] = P[i, j]
                rec_cnt[0] = g + 1
            for i in range(n):
                sd[i] = math.sqrt(P[i, i])
            for i in range(3):
                sth[i] = 0.0
                sdv[i] = 0.0
            acc_t = 0.0
        while jb < nb and baro_idx[jb] == row:
            for i in range(n):
                xb[i] = 0.0
            z = (h + vd * baro_back[jb]) - (baro_alt[jb] - est[lay.BARO])
            ok, nis, y, s = scalar_update(xb, P, baro_hidx, baro_hval, z, baro_r, baro_thr, avec)
            baro_rec[jb, 0], baro_rec[jb, 1], baro_rec[jb, 2], baro_rec[jb, 3] = nis, 1.0 if ok else 0.0, y, math.sqrt(s)
            if not ok:
                baro_nrej[0] += 1
            if ok:
                cur = work[5, 4]  # the nav state as a row (scratch: no allocation a fix)
                cur[LAT], cur[LON], cur[ALT], cur[VN], cur[VE], cur[VD] = lat, lon, h, vn, ve, vd
                cur[Q0], cur[Q0 + 1], cur[Q0 + 2], cur[Q0 + 3] = q[0], q[1], q[2], q[3]
                new = errors.remove_error(cur, xb, model, lay)  # closed-loop feedback
                lat, lon, h, vn, ve, vd = new[LAT], new[LON], new[ALT], new[VN], new[VE], new[VD]
                q = (new[Q0], new[Q0 + 1], new[Q0 + 2], new[Q0 + 3])
                for i in range(lay.ATT + 3, n):  # the sensor-error states follow the navigation error
                    est[i] += xb[i]
                if rec_bc.shape[0] > 0:
                    for i in range(n):
                        rec_bc[jb, i] = xb[i]
                for i in range(n):
                    sd[i] = math.sqrt(P[i, i])
                if grid:  # the frame after the grid point's updates
                    _put9(c0, errors.mat_en9(lat, lon))
            jb += 1
        nav_out[row, LAT], nav_out[row, LON], nav_out[row, ALT] = lat, lon, h
        nav_out[row, VN], nav_out[row, VE], nav_out[row, VD] = vn, ve, vd
        nav_out[row, Q0], nav_out[row, Q0 + 1], nav_out[row, Q0 + 2], nav_out[row, Q0 + 3] = q[0], q[1], q[2], q[3]
        for i in range(n):
            sd_out[row, i] = sd[i]
            est_out[row, i] = est[i]
    nav[LAT], nav[LON], nav[ALT], nav[VN], nav[VE], nav[VD] = lat, lon, h, vn, ve, vd
    nav[Q0], nav[Q0 + 1], nav[Q0 + 2], nav[Q0 + 3] = q[0], q[1], q[2], q[3]
    prev[0], prev[1], prev[2] = pth[0], pth[1], pth[2]
    prev[3], prev[4], prev[5] = pdv[0], pdv[1], pdv[2]
    acc[6] = acc_t
    return jb


@njit(cache=True, inline="always")
def _put9(a, c):
    for i in range(9):
        a[i] = c[i]


@njit(cache=True, inline="always")
def _put_wnav(out, o, c, h, vx, vy, vz, q):
    """Write a WNAV row (wander.WNAV_SIZE floats: C_e^w row-major, h, v^w, quat_wb) at out[o:]."""
    for i in range(9):
        out[o + i] = c[i]
    out[o + wander.HGT], out[o + wander.VX], out[o + wander.VY], out[o + wander.VZ] = h, vx, vy, vz
    for i in range(4):
        out[o + wander.QW + i] = q[i]


@njit(cache=True)
def propagate_wander(nav, P, est, prev, k0, k1, dtheta, dv, dt, lay, tau, qc, cov_steps, row0, final,
              work, acc, nav_out, sd_out, est_out,
              baro_idx, baro_alt, baro_back, jb, baro_hidx, baro_hval, baro_r, baro_thr, baro_rec, baro_nrej):
    """The wander-azimuth twin of :func:`propagate` (same arguments without ``model``: the psi
    model only): nav is the WNAV row (17,) of :mod:`irsfusion.wander` (C_e^w, h, v^w, quat_wb),
    the mechanization :func:`irsfusion.wander.step`, the error model
    :func:`irsfusion.wander_errors.fill_F` and the feedback :func:`irsfusion.wander_errors.remove_error`;
    the increment correction, G Qc G^T (C = C_b^w), the Van Loan step, the covariance sandwich, the
    baro scalar update and the fixed covariance grid are the shared pieces of :func:`propagate`.
    A separate kernel because numba compiles one specialization per state layout: taking the
    frame as a parameter would carry both mechanizations' state in one loop."""
    n = lay.n
    F, GQ, Phi, Qd, tmp = work[0], work[1], work[2], work[3], work[4]
    avec = work[5, 2:4]  # scalar_update's scratch
    xb = work[5, 1]
    c = (nav[0], nav[1], nav[2], nav[3], nav[4], nav[5], nav[6], nav[7], nav[8])  # C_e^w
    h, vn, ve, vd = nav[wander.HGT], nav[wander.VX], nav[wander.VY], nav[wander.VZ]  # v^w: x, y, down
    q = (nav[wander.QW], nav[wander.QW + 1], nav[wander.QW + 2], nav[wander.QW + 3])
    pth = (prev[0], prev[1], prev[2])
    pdv = (prev[3], prev[4], prev[5])
    sth = acc[0:3]
    sdv = acc[3:6]
    f_n = np.empty(3)
    w_b = np.empty(3)
    sd = np.empty(n)
    for i in range(n):
        sd[i] = math.sqrt(P[i, i])
    nb = baro_idx.shape[0]
    acc_t = acc[6]
    c0 = acc[7:16]  # C_e^w at the last grid point, after its updates (errors.discretize_transported)
    if (row0 + k0) % cov_steps == 0:
        _put9(c0, c)
    for k in range(k0, k1):
        th, vv = correct_increments((dtheta[k, 0], dtheta[k, 1], dtheta[k, 2]), (dv[k, 0], dv[k, 1], dv[k, 2]), dt[k], est, lay)
        c, h, vn, ve, vd, q = wander.step(c, h, vn, ve, vd, q, th, vv, pth, pdv, dt[k])
        pth, pdv = th, vv
        for i in range(3):
            sth[i] += th[i]
            sdv[i] += vv[i]
        acc_t += dt[k]
        row = k + 1
        grid = (row0 + row) % cov_steps == 0 or (final and row == nav_out.shape[0] - 1)
        if grid:
            # error model at the current state with the interval's mean f^b and w_ib^b
            fx, fy, fz = quat_rotate(q, sdv[0] / acc_t, sdv[1] / acc_t, sdv[2] / acc_t)
            f_n[0], f_n[1], f_n[2] = fx, fy, fz
            for i in range(3):
                w_b[i] = sth[i] / acc_t
            cb = quat_to_mat(q)
            wander_errors.fill_F(F, c, h, vn, ve, vd, f_n, cb, w_b, lay, tau)
            errors.fill_GQGt(GQ, cb, qc, lay)
            wx, wy, wz = wander.transport_rate(c, h, vn, ve)  # w_ew^w (zero vertical: thesis Eq. II.5)
            errors.add_transport(F, wx, wy, wz, lay)  # errors.discretize_transported's steps (above)
            errors.discretize_into(Phi, Qd, F, GQ, acc_t)
            errors.rotate_columns(Phi, c, c0, lay)
            _put9(c0, c)
            _sandwich(P, Phi, Qd, tmp, n)
            for i in range(n):
                sd[i] = math.sqrt(P[i, i])
            for i in range(3):
                sth[i] = 0.0
                sdv[i] = 0.0
            acc_t = 0.0
        while jb < nb and baro_idx[jb] == row:
            for i in range(n):
                xb[i] = 0.0
            z = (h + vd * baro_back[jb]) - (baro_alt[jb] - est[lay.BARO])
            ok, nis, y, s = scalar_update(xb, P, baro_hidx, baro_hval, z, baro_r, baro_thr, avec)
            baro_rec[jb, 0], baro_rec[jb, 1], baro_rec[jb, 2], baro_rec[jb, 3] = nis, 1.0 if ok else 0.0, y, math.sqrt(s)
            if not ok:
                baro_nrej[0] += 1
            if ok:
                cur = np.empty(wander.WNAV_SIZE)
                _put_wnav(cur, 0, c, h, vn, ve, vd, q)
                new = wander_errors.remove_error(cur, xb, lay)  # closed-loop feedback
                c = (new[0], new[1], new[2], new[3], new[4], new[5], new[6], new[7], new[8])
                h, vn, ve, vd = new[wander.HGT], new[wander.VX], new[wander.VY], new[wander.VZ]
                q = (new[wander.QW], new[wander.QW + 1], new[wander.QW + 2], new[wander.QW + 3])
                for i in range(lay.ATT + 3, n):  # the sensor-error states follow the navigation error
                    est[i] += xb[i]
                for i in range(n):
                    sd[i] = math.sqrt(P[i, i])
                if grid:  # the frame after the grid point's updates
                    _put9(c0, c)
            jb += 1
        _put_wnav(nav_out[row], 0, c, h, vn, ve, vd, q)
        for i in range(n):
            sd_out[row, i] = sd[i]
            est_out[row, i] = est[i]
    _put_wnav(nav, 0, c, h, vn, ve, vd, q)
    prev[0], prev[1], prev[2] = pth[0], pth[1], pth[2]
    prev[3], prev[4], prev[5] = pdv[0], pdv[1], pdv[2]
    acc[6] = acc_t
    return jb


@njit(cache=True)
def epoch_feedback(nav, est, x, Pn, P, model, lay, row, nav_out, sd_out, est_out, nees_p, ine):
    """After the update of a measurement epoch at sample ``row``: P <- (Pn + Pn^T) / 2 (the
    updated covariance, symmetrized; Pn may be P itself), the closed-loop feedback of x
    (n,) into nav (errors.remove_error) and the accumulated sensor-error estimates, then reset
    (Groves 2013 Sec. 14.1.4: the error state is zero again), the outputs of the row written,
    and, when ine >= 0, P's navigation block stored as nees_p[ine] (the NEES epochs). nav, est
    updated in place. Returns ine + 1 (or ine when < 0)."""
    n = lay.n
    for i in range(n):
        for j in range(i, n):
            v = 0.5 * (Pn[i, j] + Pn[j, i])
            P[i, j] = v
            P[j, i] = v
    nz = False
    for i in range(n):
        if x[i] != 0.0:
            nz = True
            break
    if nz:
        new = errors.remove_error(nav, x, model, lay)
        for i in range(nav.shape[0]):
            nav[i] = new[i]
        for i in range(lay.ATT + 3, n):  # the sensor-error states follow the navigation error
            est[i] += x[i]
    for i in range(nav.shape[0]):
        nav_out[row, i] = nav[i]
    for i in range(n):
        sd_out[row, i] = math.sqrt(P[i, i])
        est_out[row, i] = est[i]
    if ine < 0:
        return ine
    k = nees_p.shape[1]
    for i in range(k):
        for j in range(k):
            nees_p[ine, i, j] = P[i, j]
    return ine + 1
