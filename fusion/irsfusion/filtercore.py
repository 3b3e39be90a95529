"""The compiled per-IMU-sample part of the aided run: sensor-error correction of the increments,
the IRS mechanization (the same :func:`irsfusion.strapdown.step` / :func:`irsfusion.wander.step`
as the free-inertial run) and the error-state covariance propagation, between two measurement
epochs. One loop (:func:`propagate`) for both navigation frames: the frame, passed as a tag,
supplies its state row, mechanization, transport rate, gravity and position representation (in
its error model) and the rotation of its level axes (the frame's parts below).

The covariance is propagated every ``cov_steps`` IMU samples (and at every measurement epoch)
with Phi, Qd from the Van Loan discretization of the psi or phi model with the frame's own
rotation over the interval taken exactly (:func:`irsfusion.errors.discretize_transported`),
evaluated at the current state with the mean specific force and rate of the interval. In the closed loop the error state is zero between
updates, so only P is propagated.
"""

import math
from typing import NamedTuple

import numpy as np
from numba import njit, typeof, types
from numba.extending import overload, register_jitable

from . import earth, errors, wander, wander_errors
from .attitude import quat_rotate, quat_to_mat
from .state import ALT, LAT, LON, Q0, VD, VE, VN, LayoutIndex, Taus
from .strapdown import step

# The carried accumulator ``acc`` of :func:`propagate` (kept across calls and chunks: navigator.AidedState):
# [0:3] gyro and [3:6] accelerometer increments since the last covariance grid point, [6] their time,
# [7:16] C_e^n there; with the GPS time-tag lag state (TOFF) also [16:19] the exponentially weighted
# sum of the navigation-frame specific force f^n = C_b^n dv / dt and [19] its weight, so that
# acc[16:19] / acc[19] is f^n averaged over the last LAG_ACCEL_TAU_S (measurements.gps.ins_acceleration);
# [20] h and [21:24] the level-frame velocity at the last grid point (the wander phi model's T(t0):
# wander_errors.phi_transition).
ACC_FN, ACC_FW, ACC_GH, ACC_SIZE = 16, 19, 20, 24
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
    for i in range(n):  # tmp = Phi P over the compressed rows (errors.matmul_into's sums, without its test per entry)
        for j in range(n):
            tmp[i, j] = 0.0
        for p in range(rowptr[i], rowptr[i + 1]):
            k, b = cols[p], vals[p]
            for j in range(n):
                tmp[i, j] += b * P[k, j]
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
    if lay.BGM >= 0:  # the bias's Gauss-Markov part (state.BGM): the sensed bias is b_on + b_gm
        gx, gy, gz = gx - est[lay.BGM] * dt, gy - est[lay.BGM + 1] * dt, gz - est[lay.BGM + 2] * dt
    if lay.BAM >= 0:
        ax, ay, az = ax - est[lay.BAM] * dt, ay - est[lay.BAM + 1] * dt, az - est[lay.BAM + 2] * dt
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


@register_jitable
def decay_bias_gm(est, lay, tau, dt):
    """The estimate of the bias's Gauss-Markov part (state.BGM, BAM) over one interval dt: its
    expectation decays, E[b(t + dt)] = exp(-dt / tau) b(t) (first-order Gauss-Markov, Groves 2013 Sec.
    3.4.3), so that the closed-loop error est - b has the filter's dynamics -1 / tau (as the GPS
    Gauss-Markov estimate in measurements.gps)."""
    for b, t in ((lay.BGM, tau.BGM), (lay.BAM, tau.BAM)):
        if b >= 0:
            e = math.exp(-dt / t)
            for i in range(3):
                est[b + i] *= e


@register_jitable
def _aux_estimate(est, lay, Phi, tmp):
    """The estimate of the registry's generic blocks (state.aux_block) over one covariance
    interval: its expectation follows the blocks' own dynamics, est_aux <- Phi_aux est_aux with
    Phi_aux = expm(F_aux dt) the aux-aux block of the interval's Phi (exact: the blocks are
    self-contained; Groves 2013 Sec. 3.2.3), so that the closed-loop error keeps the filter's
    dynamics (a clock bias moves with its drift, a Gauss-Markov bias decays; random walks and
    constants are unchanged). tmp: scratch of n floats or more."""
    a = lay.AUX
    m = lay.n - a
    for i in range(m):
        s = 0.0
        for j in range(m):
            s += Phi[a + i, a + j] * est[a + j]
        tmp[0, i] = s
    for i in range(m):
        est[a + i] = tmp[0, i]


@njit(cache=True)
def scalar_update(x, P, idx, val, z, r, threshold, a):
    """Scalar measurement update with a sparse H row (H[idx] = val): innovation, NIS gate and
    the covariance update, written for the high-rate baro where a call into filterpy (~30 us)
    would dominate the run. With the optimal gain K = P H^T / s the Joseph form
    (I - K H) P (I - K H)^T + r K K^T = P - K (P H^T)^T - (P H^T) K^T + s K K^T reduces to the
    symmetric rank-1 downdate P - (P H^T)(P H^T)^T / s (Maybeck 1979 Sec. 5.7; Grewal & Andrews
    2015 Sec. 6.3), taken over whole rows (contiguous, vectorized: no strided mirrored store,
    which bounded the Joseph loop) and exactly symmetric, the product of two entries of P H^T
    being the same in either order: 0.12 against 0.28 us a fix at 19 states, 0.19 against 0.44 us
    at 25 (docs/validation.md, the loop26b round). The same algebra as
    filterpy.kalman.update, checked against it to 1e-12 in tests/test_fast_update.py.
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
    for i in range(n):
        K[i] = pht[i] / s
        x[i] += K[i] * y
    c = 1.0 / s
    for i in range(n):  # P <- P - (P H^T)(P H^T)^T / s, whole rows: contiguous, vectorized, and
        ai = pht[i]  # exactly symmetric (ai pht[j] = pht[j] ai in floating point), no mirrored stores
        for j in range(n):
            P[i, j] -= (ai * pht[j]) * c
    return True, nis, y, s


# ---- the frame of the compiled loop -----------------------------------------------------------
# :func:`propagate` is written once for both navigation frames. The frame comes as its first
# argument, a tag whose numba type is the frame's (NedFrame, WanderFrame), and the frame's parts
# are functions overloaded on that type (frame_unpack .. frame_remove below): numba compiles one
# specialization of the loop per frame, each with only its own mechanization in it (the reason
# the frames once had two kernels), from one source. The frame supplies its state row
# (position NED (lat, lon), wander the 9 entries of C_e^w; h; the level-frame velocity; quat_bL),
# the mechanization, C_e^L (the rotation of its level axes over a covariance step,
# errors.discretize_transported), its transport rate and error model, and the feedback. Called from
# Python (NUMBA_DISABLE_JIT, tests/test_compiled_vs_reference.py) each runs the implementation its
# overload gives for the tag's numba type.


class NedFrame(NamedTuple):
    """Tag of the NED frame (state row [lat, lon, h, vN, vE, vD, quat_nb]; strapdown, errors)."""

    code: int


class WanderFrame(NamedTuple):
    """Tag of the wander-azimuth frame (state row wander.WNAV; wander, wander_errors)."""

    code: int


NED_FRAME, WANDER_FRAME = NedFrame(0), WanderFrame(1)


class Increments(NamedTuple):
    """The IMU increments of a chunk: dtheta (n, 3) rad, dv (n, 3) m/s, dt (n,) s."""

    dtheta: np.ndarray
    dv: np.ndarray
    dt: np.ndarray


class KernelModel(NamedTuple):
    """The error model of the loop: model code (errors.PSI / PHI), the layout (state.LayoutIndex),
    the time constants (state.Taus), the white-noise intensities qc (n_noise,) and the generic
    blocks' continuous dynamics aux_F (:func:`kernel_model`)."""

    model: int
    lay: LayoutIndex
    tau: Taus
    qc: np.ndarray
    aux_F: np.ndarray  # (k, k) F of the generic AUX blocks (errors.fill_aux; (0, 0) without them)


class CovGrid(NamedTuple):
    """The covariance grid: every cov_steps samples of the run, row0 the run's sample index of
    the chunk's row 0, final: the chunk ends the run (its last sample is propagated to)."""

    cov_steps: int
    row0: int
    final: bool


class Buffers(NamedTuple):
    """work (6, n, n) scratch, the carried accumulator acc (ACC_SIZE,) and the output rows
    nav_out (m+1, nav size), sd_out and est_out (m+1, n)."""

    work: np.ndarray
    acc: np.ndarray
    nav_out: np.ndarray
    sd_out: np.ndarray
    est_out: np.ndarray


class BaroFixes(NamedTuple):
    """The chunk's baro fixes for the compiled update: sample index, height, time back to the
    fix, the sparse measurement row (hidx, hval), variance r, gate threshold, the record
    (m, 4) (nis, accepted, y, sqrt(s)) and the rejection counter nrej (1,)."""

    idx: np.ndarray
    alt: np.ndarray
    back: np.ndarray
    hidx: np.ndarray
    hval: np.ndarray
    r: float
    thr: float
    rec: np.ndarray
    nrej: np.ndarray


class GridRecord(NamedTuple):
    """The smoother's storage (smoother.store; off when pprev has no row): count, run rows, P
    before, Phi, P after at each grid point, and the baro corrections bc (m, n)."""

    cnt: np.ndarray
    rows: np.ndarray
    pprev: np.ndarray
    phi: np.ndarray
    pm: np.ndarray
    bc: np.ndarray


def _is_frame(fr, cls):
    return isinstance(fr, types.BaseNamedTuple) and fr.instance_class is cls


def frame_unpack(fr, nav):
    """(p, h, v, q) of a state row: p the position (NED (lat, lon), wander C_e^w as 9 floats), h
    (m), v the level-frame velocity (3,) and q = quat_bL (compiled only: overloaded below)."""
    return _ov_unpack(typeof(fr), nav)(fr, nav)


def frame_pack(fr, out, p, h, v, q):
    """Write (p, h, v, q) as the frame's state row into out (the inverse of frame_unpack)."""
    return _ov_pack(typeof(fr), out, p, h, v, q)(fr, out, p, h, v, q)


def frame_pack_row(fr, out, row, p, h, v, q):
    """frame_pack into row ``row`` of the 2-D out, indexed directly (no row view a sample)."""
    return _ov_pack_row(typeof(fr), out, row, p, h, v, q)(fr, out, row, p, h, v, q)


def frame_step(fr, p, h, v, q, th, vv, pth, pdv, dt):
    """One mechanization step: strapdown.step (NED), wander.step (wander)."""
    return _ov_step(typeof(fr), p, h, v, q, th, vv, pth, pdv, dt)(fr, p, h, v, q, th, vv, pth, pdv, dt)


def frame_ce9(fr, p):
    """C_e^L, the earth-to-level-frame rotation, as 9 floats row-major (NED Groves Eq. 2.150)."""
    return _ov_ce9(typeof(fr), p)(fr, p)


def frame_error_model(fr, F, model, p, h, v, f_l, c_bl, w_b, lay, tau):
    """Fill F (errors.fill_F / wander_errors.fill_F) and return the transport rate w_eL^L of
    the frame (NED w_en^n, Groves Eq. 5.44; wander w_ew^w, zero vertical: thesis Eq. II.5)."""
    impl = _ov_error_model(typeof(fr), F, model, p, h, v, f_l, c_bl, w_b, lay, tau)
    return impl(fr, F, model, p, h, v, f_l, c_bl, w_b, lay, tau)


def frame_remove(fr, nav, x, model, lay):
    """The closed-loop feedback (errors.remove_error / wander_errors.remove_error_model)."""
    return _ov_remove(typeof(fr), nav, x, model, lay)(fr, nav, x, model, lay)


def frame_remove_into(fr, nav, x, model, lay, out):
    """frame_remove written into the state row out (not nav): NED without an allocation
    (errors.remove_error_into)."""
    return _ov_remove_into(typeof(fr), nav, x, model, lay, out)(fr, nav, x, model, lay, out)


def frame_model_step(fr, Phi, Qd, model, p, h, v, acc, lay, work):
    """The step of the frame's model from the psi step (Phi, Qd of its error states): NED none
    (errors.fill_F is either model); wander phi Phi <- T1 Phi T0^-1, Qd <- T1 Qd T1^T
    (wander_errors.phi_transition; T0 at the last grid point: acc[7:16], acc[ACC_GH:ACC_SIZE])."""
    impl = _ov_model_step(typeof(fr), Phi, Qd, model, p, h, v, acc, lay, work)
    return impl(fr, Phi, Qd, model, p, h, v, acc, lay, work)


@overload(frame_unpack)
def _ov_unpack(fr, nav):
    if _is_frame(fr, NedFrame):
        return lambda fr, nav: ((nav[LAT], nav[LON]), nav[ALT], (nav[VN], nav[VE], nav[VD]),
                                (nav[Q0], nav[Q0 + 1], nav[Q0 + 2], nav[Q0 + 3]))
    if _is_frame(fr, WanderFrame):
        return lambda fr, nav: ((nav[0], nav[1], nav[2], nav[3], nav[4], nav[5], nav[6], nav[7], nav[8]),
                                nav[wander.HGT], (nav[wander.VX], nav[wander.VY], nav[wander.VZ]),
                                (nav[wander.QW], nav[wander.QW + 1], nav[wander.QW + 2], nav[wander.QW + 3]))
    return None


@overload(frame_pack)
def _ov_pack(fr, out, p, h, v, q):
    if _is_frame(fr, NedFrame):
        def ned(fr, out, p, h, v, q):
            out[LAT], out[LON], out[ALT] = p[0], p[1], h
            out[VN], out[VE], out[VD] = v[0], v[1], v[2]
            out[Q0], out[Q0 + 1], out[Q0 + 2], out[Q0 + 3] = q[0], q[1], q[2], q[3]
        return ned
    if _is_frame(fr, WanderFrame):
        return lambda fr, out, p, h, v, q: _put_wnav(out, 0, p, h, v[0], v[1], v[2], q)
    return None


@overload(frame_pack_row)
def _ov_pack_row(fr, out, row, p, h, v, q):
    if _is_frame(fr, NedFrame):
        def ned(fr, out, row, p, h, v, q):
            out[row, LAT], out[row, LON], out[row, ALT] = p[0], p[1], h
            out[row, VN], out[row, VE], out[row, VD] = v[0], v[1], v[2]
            out[row, Q0], out[row, Q0 + 1], out[row, Q0 + 2], out[row, Q0 + 3] = q[0], q[1], q[2], q[3]
        return ned
    if _is_frame(fr, WanderFrame):
        def wnd(fr, out, row, p, h, v, q):
            for i in range(9):
                out[row, i] = p[i]
            out[row, wander.HGT], out[row, wander.VX], out[row, wander.VY], out[row, wander.VZ] = h, v[0], v[1], v[2]
            for i in range(4):
                out[row, wander.QW + i] = q[i]
        return wnd
    return None


@overload(frame_step)
def _ov_step(fr, p, h, v, q, th, vv, pth, pdv, dt):
    if _is_frame(fr, NedFrame):
        def ned(fr, p, h, v, q, th, vv, pth, pdv, dt):
            lat, lon, h1, vn, ve, vd, q1 = step(p[0], p[1], h, v[0], v[1], v[2], q, th, vv, pth, pdv, dt)
            return (lat, lon), h1, (vn, ve, vd), q1
        return ned
    if _is_frame(fr, WanderFrame):
        def wnd(fr, p, h, v, q, th, vv, pth, pdv, dt):
            c, h1, vx, vy, vz, q1 = wander.step(p, h, v[0], v[1], v[2], q, th, vv, pth, pdv, dt)
            return c, h1, (vx, vy, vz), q1
        return wnd
    return None


@overload(frame_ce9)
def _ov_ce9(fr, p):
    if _is_frame(fr, NedFrame):
        return lambda fr, p: errors.mat_en9(p[0], p[1])
    if _is_frame(fr, WanderFrame):
        return lambda fr, p: p
    return None


@overload(frame_error_model)
def _ov_error_model(fr, F, model, p, h, v, f_l, c_bl, w_b, lay, tau):
    if _is_frame(fr, NedFrame):
        def ned(fr, F, model, p, h, v, f_l, c_bl, w_b, lay, tau):
            errors.fill_F(F, model, p[0], h, v[0], v[1], v[2], f_l, c_bl, w_b, lay, tau)
            return earth.omega_en_n(p[0], h, v[0], v[1])  # w_en^n (Groves Eq. 5.44, as in errors.fill_F)
        return ned
    if _is_frame(fr, WanderFrame):
        def wnd(fr, F, model, p, h, v, f_l, c_bl, w_b, lay, tau):
            wander_errors.fill_F(F, p, h, v[0], v[1], v[2], f_l, c_bl, w_b, lay, tau)
            return wander.transport_rate(p, h, v[0], v[1])  # w_ew^w (zero vertical: thesis Eq. II.5)
        return wnd
    return None


@overload(frame_remove)
def _ov_remove(fr, nav, x, model, lay):
    if _is_frame(fr, NedFrame):
        return lambda fr, nav, x, model, lay: errors.remove_error(nav, x, model, lay)
    if _is_frame(fr, WanderFrame):
        return lambda fr, nav, x, model, lay: wander_errors.remove_error_model(nav, x, model, lay)
    return None


@overload(frame_remove_into)
def _ov_remove_into(fr, nav, x, model, lay, out):
    if _is_frame(fr, NedFrame):
        return lambda fr, nav, x, model, lay, out: errors.remove_error_into(nav, x, model, lay, out)
    if _is_frame(fr, WanderFrame):
        def wnd(fr, nav, x, model, lay, out):
            new = wander_errors.remove_error_model(nav, x, model, lay)
            for i in range(new.shape[0]):
                out[i] = new[i]
        return wnd
    return None


@overload(frame_model_step)
def _ov_model_step(fr, Phi, Qd, model, p, h, v, acc, lay, work):
    if _is_frame(fr, NedFrame):
        return lambda fr, Phi, Qd, model, p, h, v, acc, lay, work: None
    if _is_frame(fr, WanderFrame):
        def wnd(fr, Phi, Qd, model, p, h, v, acc, lay, work):
            if model == errors.PHI:
                c0 = (acc[7], acc[8], acc[9], acc[10], acc[11], acc[12], acc[13], acc[14], acc[15])
                wander_errors.phi_transition(Phi, Qd, p, h, v, c0, acc[ACC_GH], acc[ACC_GH + 1:ACC_SIZE],
                                             lay, work[0], work[1], work[4])
        return wnd
    return None


@njit(cache=True, inline="always")
def _put9(a, c):
    for i in range(9):
        a[i] = c[i]


@njit(cache=True, inline="always")
def _put_grid(acc, fr, p, h, v):
    """The state at a grid point after its updates into acc: C_e^L (acc[7:16]), h and v
    (acc[ACC_GH:ACC_SIZE])."""
    _put9(acc[7:16], frame_ce9(fr, p))
    acc[ACC_GH] = h
    acc[ACC_GH + 1], acc[ACC_GH + 2], acc[ACC_GH + 3] = v[0], v[1], v[2]


@njit(cache=True, inline="always")
def _put_wnav(out, o, c, h, vx, vy, vz, q):
    """Write a WNAV row (wander.WNAV_SIZE floats: C_e^w row-major, h, v^w, quat_wb) at out[o:]."""
    for i in range(9):
        out[o + i] = c[i]
    out[o + wander.HGT], out[o + wander.VX], out[o + wander.VY], out[o + wander.VZ] = h, vx, vy, vz
    for i in range(4):
        out[o + wander.QW + i] = q[i]


@njit(cache=True, inline="always")
def _lag_average(acc, q, vv, dtk):
    """f^L averaged over LAG_ACCEL_TAU_S into acc[ACC_FN:ACC_FW+1]: a first-order low-pass, exact
    for f^L constant over dt (the GPS time-tag lag's velocity row, measurements.gps)."""
    e = math.exp(-dtk / LAG_ACCEL_TAU_S)
    fx, fy, fz = quat_rotate(q, vv[0] / dtk, vv[1] / dtk, vv[2] / dtk)
    acc[ACC_FN] = e * acc[ACC_FN] + (1.0 - e) * fx
    acc[ACC_FN + 1] = e * acc[ACC_FN + 1] + (1.0 - e) * fy
    acc[ACC_FN + 2] = e * acc[ACC_FN + 2] + (1.0 - e) * fz
    acc[ACC_FW] = e * acc[ACC_FW] + (1.0 - e)


@njit(cache=True)
def _cov_step(fr, P, p, h, v, q, sth, sdv, acc_t, acc, flt, work, rec, run_row):
    """P <- Phi P Phi^T + Qd over the grid interval ending at the state (p, h, v, q): the error
    model at the current state with the interval's mean f^b = sdv / acc_t and w_ib^b = sth / acc_t,
    the Van Loan step with the frame's rotation over it taken exactly (C_e^L then, c0, and now;
    errors.discretize_transported's three steps, called here so that every caller shares the one
    compiled Van Loan kernel), the frame's model step (frame_model_step); the state now into acc
    (:func:`_put_grid`). With the smoother's storage (rec.pprev has rows)
    the grid record rec.cnt[0] receives run_row, P before, Phi and P after (Rauch, Tung &
    Striebel 1965)."""
    lay = flt.lay
    n = lay.n
    F, GQ, Phi, Qd, tmp = work[0], work[1], work[2], work[3], work[4]
    f_l = np.empty(3)
    w_b = np.empty(3)
    fx, fy, fz = quat_rotate(q, sdv[0] / acc_t, sdv[1] / acc_t, sdv[2] / acc_t)
    f_l[0], f_l[1], f_l[2] = fx, fy, fz
    for i in range(3):
        w_b[i] = sth[i] / acc_t
    c = quat_to_mat(q)
    wx, wy, wz = frame_error_model(fr, F, flt.model, p, h, v, f_l, c, w_b, lay, flt.tau)
    errors.fill_aux(F, lay, flt.aux_F)  # the registry's generic blocks (state.aux_block)
    errors.fill_GQGt(GQ, c, flt.qc, lay)
    c1 = frame_ce9(fr, p)
    errors.add_transport(F, wx, wy, wz, lay)
    errors.discretize_into(Phi, Qd, F, GQ, acc_t)
    errors.rotate_columns(Phi, c1, acc[7:16], lay)
    frame_model_step(fr, Phi, Qd, flt.model, p, h, v, acc, lay, work)
    _put_grid(acc, fr, p, h, v)
    g = rec.cnt[0]
    keep = g < rec.pprev.shape[0]
    if keep:
        rec.rows[g] = run_row
        for i in range(n):  # element loops: numba's array assignment costs ~2 s of compile
            for j in range(n):
                rec.pprev[g, i, j] = P[i, j]
                rec.phi[g, i, j] = Phi[i, j]
    _sandwich(P, Phi, Qd, tmp, n)
    if keep:
        for i in range(n):
            for j in range(n):
                rec.pm[g, i, j] = P[i, j]
        rec.cnt[0] = g + 1


@njit(cache=True, inline="always")
def _baro_fixes(fr, P, est, p, h, v, q, row, on_grid, acc, cur, flt, work, baro, jb, rec):
    """The baro fixes from jb at sample ``row``: scalar update with the sparse row (baro.hidx,
    baro.hval) and variance baro.r of :class:`irsfusion.measurements.baro.Baro`, whose
    innovation convention the z below is (INS height moved to the fix time minus the
    bias-corrected baro height), and the closed-loop feedback of an accepted one (cur: two
    scratch state rows). Returns the state, the next jb and whether a fix was accepted (P changed)."""
    lay = flt.lay
    n = lay.n
    avec = work[5, 2:4]  # scalar_update's scratch
    xb = work[5, 1]
    upd = False
    while jb < baro.idx.shape[0] and baro.idx[jb] == row:
        for i in range(n):
            xb[i] = 0.0
        z = (h + v[2] * baro.back[jb]) - (baro.alt[jb] - est[lay.BARO])
        ok, nis, y, s = scalar_update(xb, P, baro.hidx, baro.hval, z, baro.r, baro.thr, avec)
        baro.rec[jb, 0], baro.rec[jb, 1], baro.rec[jb, 2], baro.rec[jb, 3] = nis, 1.0 if ok else 0.0, y, math.sqrt(s)
        if not ok:
            baro.nrej[0] += 1
        if ok:
            upd = True
            frame_pack(fr, cur[0], p, h, v, q)
            frame_remove_into(fr, cur[0], xb, flt.model, lay, cur[1])  # closed-loop feedback
            p, h, v, q = frame_unpack(fr, cur[1])
            for i in range(lay.ATT + 3, n):  # the sensor-error states follow the navigation error
                est[i] += xb[i]
            if rec.bc.shape[0] > 0:
                for i in range(n):
                    rec.bc[jb, i] = xb[i]
            if on_grid:  # the frame after the grid point's updates
                _put_grid(acc, fr, p, h, v)
        jb += 1
    return p, h, v, q, jb, upd


@njit(cache=True)
def propagate(fr, nav, P, est, prev, k0, k1, imu, flt, grid, buf, baro, jb, rec):
    """Run IMU intervals k0 .. k1-1 (interval k ends at sample k+1) in the frame ``fr``
    (NED_FRAME or WANDER_FRAME: the frame's parts above) from the state row nav at sample k0:
    imu :class:`Increments`, flt :class:`KernelModel`, grid :class:`CovGrid`, buf
    :class:`Buffers`, baro :class:`BaroFixes`, rec :class:`GridRecord`.

    nav, P, est (accumulated sensor-error estimates, indexed like the error state) and prev
    (6,: previous corrected increments, for coning/sculling) are updated in place; rows k+1 of
    buf.nav_out, sd_out (sqrt diag P) and est_out are written. buf.acc (ACC_SIZE,): the
    increments and time accumulated since the last covariance grid point and C_e^L there, after
    its updates (kept across calls; errors.discretize_transported), and with the lag state the
    averaged f^L (:data:`ACC_FN`).
    The covariance is propagated (:func:`_cov_step`) at every sample index that is a multiple of
    cov_steps (a fixed grid, so that 1-Hz GPS epochs coincide with it); a measurement between
    two grid points uses P from the last grid point (the cost of this is measured in the
    README). The grid is global over a run streamed in chunks: sample ``row`` is on the grid
    when (row0 + row) % cov_steps == 0; the last sample of the run is propagated to as well
    (final; a chunk boundary is not a grid point, so consecutive chunks equal one call on the
    whole run). Baro fixes with sample index in (k0, k1] are applied here (:func:`_baro_fixes`);
    jb is the index of the next unprocessed fix; returns the new jb. baro.rec receives (nis,
    accepted, y, sqrt(s)) per fix; baro.nrej[0] counts the rejected ones (so that the caller's
    gate-health step reads the verdicts only when one was rejected). Smoother storage: rec
    (off when rec.pprev has no row, zero cost then), rec.bc[jb] the correction fed back by baro
    fix jb (zeros when rejected)."""
    n = flt.lay.n
    dtheta, dv, dt = imu.dtheta, imu.dv, imu.dt
    acc, nav_out = buf.acc, buf.nav_out
    p, h, v, q = frame_unpack(fr, nav)
    pth = (prev[0], prev[1], prev[2])
    pdv = (prev[3], prev[4], prev[5])
    sth = acc[0:3]
    sdv = acc[3:6]
    sd = np.empty(n)
    cur = np.empty((2, nav.shape[0]))  # two state rows for the baro feedback (scratch: before, after)
    for i in range(n):
        sd[i] = math.sqrt(P[i, i])
    acc_t = acc[6]
    if (grid.row0 + k0) % grid.cov_steps == 0:  # C_e^L (and h, v) at the last grid point, after its updates
        _put_grid(acc, fr, p, h, v)
    lag_on = flt.lay.TOFF >= 0
    # the next grid row: the first row > k0 with (row0 + row) % cov_steps == 0, then every cov_steps
    # (one integer division a call instead of one a sample: a 64-bit division is 40-90 cycles)
    cs = grid.cov_steps
    next_grid = k0 + 1 + (cs - (grid.row0 + k0 + 1) % cs) % cs
    last = nav_out.shape[0] - 1
    for k in range(k0, k1):
        th, vv = correct_increments((dtheta[k, 0], dtheta[k, 1], dtheta[k, 2]), (dv[k, 0], dv[k, 1], dv[k, 2]), dt[k],
                                    est, flt.lay)
        if flt.lay.BGM >= 0 or flt.lay.BAM >= 0:  # [filter] bias_gm_states: the Gauss-Markov part's estimate decays
            decay_bias_gm(est, flt.lay, flt.tau, dt[k])
        p, h, v, q = frame_step(fr, p, h, v, q, th, vv, pth, pdv, dt[k])
        pth, pdv = th, vv
        if lag_on:
            _lag_average(acc, q, vv, dt[k])
        for i in range(3):
            sth[i] += th[i]
            sdv[i] += vv[i]
        acc_t += dt[k]
        row = k + 1
        on_grid = row == next_grid
        if on_grid:
            next_grid += cs
        elif grid.final and row == last:
            on_grid = True
        if on_grid:
            _cov_step(fr, P, p, h, v, q, sth, sdv, acc_t, acc, flt, buf.work, rec, grid.row0 + row)
            if flt.lay.AUX >= 0:  # the generic blocks' estimates over the interval: E[x+] = Phi_aux E[x]
                _aux_estimate(est, flt.lay, buf.work[2], buf.work[4])
            for i in range(n):
                sd[i] = math.sqrt(P[i, i])
            for i in range(3):
                sth[i] = 0.0
                sdv[i] = 0.0
            acc_t = 0.0
        if jb < baro.idx.shape[0] and baro.idx[jb] == row:
            p, h, v, q, jb, upd = _baro_fixes(fr, P, est, p, h, v, q, row, on_grid, acc, cur, flt, buf.work, baro, jb,
                                              rec)
            if upd:  # a rejected fix leaves P as it was
                for i in range(n):
                    sd[i] = math.sqrt(P[i, i])
        frame_pack_row(fr, nav_out, row, p, h, v, q)
        for i in range(n):
            buf.sd_out[row, i] = sd[i]
            buf.est_out[row, i] = est[i]
    frame_pack(fr, nav, p, h, v, q)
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
