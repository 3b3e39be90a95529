"""psi- and phi-angle error-state models of the NED mechanization, and their discretization.

Error convention: dx = computed - true. State blocks (named once in :mod:`irsfusion.state`; the
layout is derived from the blocks a filter is composed of):
  POS  (3) dr^n, m:   dr_N = (lat_c - lat)(M+h),  dr_E = (lon_c - lon)(N+h) cos lat,
                      dr_D = -(h_c - h)            (radii and h at the true position)
  VEL  (3) velocity error, m/s (definition per model, below)
  ATT  (3) attitude error angle, rad (phi or psi, below; the package docstring's definitions)
  BG   (3) gyro bias, rad/s       BA (3) accelerometer bias, m/s^2      BARO (1) baro bias, m
  SG, SA (3 + 3, optional) gyro / accelerometer scale-factor errors, 1
  MG, MA (6 + 6, optional) gyro / accelerometer misalignment / non-orthogonality, the six
       off-diagonals of M (row-major: M_xy, M_xz, M_yx, M_yz, M_zx, M_zy), rad
  BGM, BAM (3 + 3, optional) the in-run first-order Gauss-Markov part of the gyro / accelerometer
       bias (the sensed bias is BG + BGM, BA + BAM; state.BGM)
  GPS  (3, optional) GPS receiver position error (first-order Gauss-Markov), NED m; the fixes
       are corrected with its estimate (z = INS - (GPS - e_hat), H[:, GPS] = -I)
The sensor states are the residual sensor errors of a closed-loop filter (their estimate is fed
back into the increments and the state reset to zero): the increments the mechanization uses
carry  dw^b = b_g + diag(w_ib^b) s_g + M_g w_ib^b  and  df^b = b_a + diag(f^b) s_a + M_a f^b
(Groves 2013 Eq. 4.16-4.18; M zero on its diagonal).

Definitions (exact, so that the two models map into each other to first order)
-----------------------------------------------------------------------------
n is the NED frame at the true position, n' (= Benson's "computer frame" c) the NED frame at the
computed position, and C = mat_nb.
  dtheta  small rotation from n to n':  C_n'n = C_n'e C_en = I - [dtheta x],
          dtheta = [dlon cos lat, -dlat, -dlon sin lat] = Theta dr,
          Theta = [[0, 1/(N+h), 0], [-1/(M+h), 0, 0], [0, -tan(lat)/(N+h), 0]]
          (the transport rate is the same map of the velocity: w_en^n = Theta v^n).
  phi     C_c = (I - [phi x]) C_true;        dv_phi = v_c - v_true  (NED components, each frame)
  psi     C_c = (I - [psi x]) C_n'n C_true;  dv_psi = v_c - C_n'n v_true  (vector difference,
          resolved in the computed frame n': Benson's "computer-frame" velocity error)
  phi = psi + dtheta;   dv_phi = dv_psi + v x dtheta;   dr is common to both models (the
  position-vector difference R_c - R_true resolved in n or n' differs only at second order).

Continuous model  d(dx)/dt = F dx + G w,  w = [gyro white (3), accel white (3), gyro-bias
driving (3), accel-bias driving (3), baro-bias driving (1), (gyro-scale (3), accel-scale (3))].
Common blocks (both models; f = f^n = C f^b, w_in = w_ie + w_en, all at the nominal state):
  d(dr)/dt  += dv                                     (Groves Eq. 14.70, F32)
  d(dv)/dt   = f x att - (2 w_ie + w_en) x dv + C df^b + dg      (computed f^n = (I - [att x]) f
                                                       + C df^b, so df^n = -att x f = f x att)
  d(att)/dt  = -w_in x att - C dw^b (+ dw_in for phi)
  d(b)/dt    = -b / tau (tau = inf: random walk / random constant)    (Brown & Hwang Ch. 2, GM)
  dg_D       = -(dg/dh) dr_D + (dg/dlat) dr_N/(M+h)   (h_c - h = -dr_D; dg/dh ~ -2g/R is the
                                                       unstable vertical channel)
psi model (Benson 1975, IEEE T-AES 11(4), the psi / "computer-frame" approach; Titterton &
Weston 2nd ed. Sec. 12.3; Savage *Strapdown Analytics* Ch. 12). Derivation: n' rotates at
w_in' = w_ie(lat_c) + w_en(r_c, v_c), exactly the rate the computer applies. In any frame a,
dv^a/dt = f^a + g^a - (2 w_ie + w_ea) x v^a, and dC_ab/dt = C_ab [w_ib x] - [w_ia x] C_ab; taking
a = n' for both the computed and the true quantities, the frame-rate terms are identical and
cancel in the differences, so the position coupling of the attitude and velocity equations
vanishes and only the gravity of the true position seen from n' remains:
  d(psi)/dt = -w_in x psi - C dw^b
  d(dv)/dt  = f x psi - (2 w_ie + w_en) x dv + C df^b + dg',
              dg' = g(r_c) - C_n'n g(r_true) = [-g dr_N/(M+h), -g dr_E/(N+h), dg_D]
  d(dr)/dt  = -w_en x dr + dv                      (d/dt|_e (R_c - R) = v_c - v, resolved in n')
phi model (Groves 2013 Sec. 14.2.4 Eq. 14.63-14.71, blocks F11..F33, re-derived in our sign
convention -- Groves' attitude error is -phi -- with dr in metres in place of (dlat, dlon, dh);
Titterton & Weston Sec. 12.3):
  d(phi)/dt = -w_in x phi + dw_in - C dw^b,  dw_in = dw_ie + dw_en (computed - true rates)
  d(dv)/dt  = f x phi - (2 w_ie + w_en) x dv - (2 dw_ie + dw_en) x v + C df^b + [0, 0, dg_D]
  d(dr)/dt  = dv + dtheta x v - w_en x dr       (= vector form; equals the direct
              linearisation of lat' = vN/(M+h), lon' = vE/((N+h)cos lat), h' = -vD via
              d(N cos lat)/dlat = -M sin lat)
  dw_ie = Omega [-sin lat, 0, -cos lat] dr_N/(M+h);  dw_en = Theta dv + (dTheta) v including
  the height and latitude (radius-derivative) dependence of w_en.

Discretization: Van Loan (1978) with the block exponential by scaling and squaring of Taylor
series, exploiting its block-triangular structure (:mod:`irsfusion.vanloan`, re-exported here).

Compiled functions take the layout as the named tuple :attr:`StateLayout.ints`
(:class:`irsfusion.state.LayoutIndex`: ``lay.BG``, -1 for an absent block) and the model as its
registry code (:data:`irsfusion.catalog.ERROR_MODELS`), fill preallocated C-contiguous float64
arrays and write all small-matrix maths out by hand.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numba.extending import register_jitable

from . import earth, kerneltypes  # noqa: F401  (fast typing of LayoutIndex / Taus arguments)
from .attitude import mat9_to_quat, quat_mult, quat_normalize, quat_rotate, quat_to_mat, quat_to_rotvec, rotvec_to_quat
from .catalog import ERROR_MODELS as _REGISTRY
from .catalog import ErrorModel, error_model  # noqa: F401
from .state import (ALT, LAT, LON, N_NAV, NAV_QUAT, Q0, VD, VE, VN, LayoutIndex, NoiseParams,  # noqa: F401
                    StateLayout, Taus, make_layout, noise_intensity)
from .vanloan import (VL_ORDER_PHI, VL_ORDER_QD, VL_THETA, discretize, discretize_into,  # noqa: F401
                      discretize_reference, matmul_into)

# helpers only kernels call are numba.extending.register_jitable: compiled into their callers, without
# a CPython wrapper and a cache entry of their own (about a third less first compile each; README Speed)

# the registry (catalog.ERROR_MODELS, the one place a model is named) and its codes for the
# compiled functions, which branch on ``model == PSI``
ERROR_MODELS = _REGISTRY
PSI, PHI = _REGISTRY["psi"].code, _REGISTRY["phi"].code
MODELS = {name: m.code for name, m in _REGISTRY.items()}


def model_code(model) -> int:
    """'psi' / 'phi' (or the codes PSI / PHI) -> code."""
    try:
        return error_model(model).code
    except ValueError:
        if isinstance(model, str):
            raise ValueError(f"model must be one of {', '.join(_REGISTRY)}, got {model!r}") from None
        raise ValueError(f"model code must be one of {sorted(MODELS.values())}, got {model!r}") from None


# ---- compiled kernels ------------------------------------------------------------------------

_DLAT = 1e-5  # rad, central-difference step for dg/dlat (truncation ~1e-12, round-off ~1e-10)


@njit(cache=True, inline="always")
def _cross(ax, ay, az, bx, by, bz):
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


@njit(cache=True, inline="always")
def _put_skew(F, r, c, s, x, y, z):
    """F[r:r+3, c:c+3] = s [ (x, y, z) x ]."""
    F[r, c + 1] = -s * z
    F[r, c + 2] = s * y
    F[r + 1, c] = s * z
    F[r + 1, c + 2] = -s * x
    F[r + 2, c] = -s * y
    F[r + 2, c + 1] = s * x


@njit(cache=True, inline="always")
def _inv_tau(tau):
    return 0.0 if math.isinf(tau) else 1.0 / tau


@njit(cache=True)
def fill_F(F, model, lat, h, vn, ve, vd, f_n, mat_nb, w_ib_b, lay, tau):
    """Fill the continuous system matrix F (n, n) of the psi (model = 0) or phi (model = 1)
    error model at the nominal state: lat (rad), h (m), NED velocity, specific force f_n in NED
    axes (3-seq), mat_nb (3, 3), body rate w_ib_b (3-seq, for the scale-factor columns),
    lay = StateLayout.ints (state.LayoutIndex), tau = NoiseParams.taus (state.Taus, s, inf
    allowed). See the module docstring for the equations and their sources."""
    pos, vel, att, n = lay.POS, lay.VEL, lay.ATT, lay.n
    for i in range(n):
        for j in range(n):
            F[i, j] = 0.0
    c = mat_nb
    m, nr = earth.radii(lat)
    rm, rn = m + h, nr + h
    sl, cl = math.sin(lat), math.cos(lat)
    tl = sl / cl
    om = earth.OMEGA_IE
    wie_n, wie_d = om * cl, -om * sl
    wen_n, wen_e, wen_d = ve / rn, -vn / rm, -ve * tl / rn  # Groves Eq. 5.44
    fn, fe, fd = f_n[0], f_n[1], f_n[2]
    g = earth.gravity(lat, h)
    dg_dh = earth.dgravity_dh(lat, h)
    dg_dlat = (earth.gravity(lat + _DLAT, h) - earth.gravity(lat - _DLAT, h)) / (2.0 * _DLAT)

    # -- common blocks ------------------------------------------------------------------------
    for i in range(3):
        F[pos + i, vel + i] = 1.0  # d(dr)/dt = dv + ...
    _put_skew(F, vel, att, 1.0, fn, fe, fd)  # f x att  (df^n = -att x f; Groves Eq. 14.67 F21)
    # -(2 w_ie + w_en) x dv  (Coriolis and transport rate; Groves Eq. 14.68 F22, Benson)
    _put_skew(F, vel, vel, -1.0, 2.0 * wie_n + wen_n, wen_e, 2.0 * wie_d + wen_d)
    # -w_in x att  (Groves Eq. 14.64 F11; Benson psi equation)
    _put_skew(F, att, att, -1.0, wie_n + wen_n, wen_e, wie_d + wen_d)
    # vertical gravity: dg_D = -(dg/dh) dr_D + (dg/dlat) dr_N/(M+h)  (TR8350.2 Eq. 4-3 derivative)
    F[vel + 2, pos + 2] = -dg_dh
    F[vel + 2, pos] = dg_dlat / rm
    fill_sensor_blocks(F, c, f_n, w_ib_b, lay, tau)  # the sensor-error columns and rows

    if model == PSI:
        # -- psi model (Benson 1975; Titterton & Weston Sec. 12.3) ---------------------------
        _put_skew(F, pos, pos, -1.0, wen_n, wen_e, wen_d)  # d(dr)/dt = -w_en x dr + dv
        F[vel, pos] = -g / rm  # dg' horizontal: g^n' of the true gravity tilted by dtheta
        F[vel + 1, pos + 1] = -g / rn
        return

    # -- phi model (Groves Sec. 14.2.4 Eq. 14.64-14.71, dr in metres) -----------------------------
    # radius derivatives: dM/dlat = 3 M e^2 s c / W^2, dN/dlat = N e^2 s c / W^2
    w2 = 1.0 - earth.E2 * sl * sl
    dm = 3.0 * m * earth.E2 * sl * cl / w2
    dn = nr * earth.E2 * sl * cl / w2
    # d(dr)/dt = dv + dtheta x v - w_en x dr  (Groves Eq. 14.71 F33 in metres)
    F[pos, pos] = -vd / rm
    F[pos, pos + 2] = vn / rm
    F[pos + 1, pos] = ve * tl / rn
    F[pos + 1, pos + 1] = -(vn * tl + vd) / rn
    F[pos + 1, pos + 2] = ve / rn
    # d(w_en)/d(dv) = Theta  (Groves Eq. 14.65 F12)
    F[att, vel + 1] = 1.0 / rn
    F[att + 1, vel] = -1.0 / rm
    F[att + 2, vel + 1] = -tl / rn
    # d(w_ie)/d(dr) and d(w_en)/d(dr): columns dr_N (latitude) and dr_D (height = -dr_D)
    aie_n, aie_d = -om * sl / rm, -om * cl / rm  # d(w_ie)/d(dr_N), N and D components
    aen_nn = -ve * dn / (rn * rn * rm)
    aen_nd = ve / (rn * rn)
    aen_en = vn * dm / (rm * rm * rm)
    aen_ed = -vn / (rm * rm)
    aen_dn = (-ve / (cl * cl * rn) + ve * tl * dn / (rn * rn)) / rm
    aen_dd = -ve * tl / (rn * rn)
    # d(phi)/dt += dw_ie + dw_en  (Groves Eq. 14.66 F13)
    F[att, pos] = aie_n + aen_nn
    F[att + 1, pos] = aen_en
    F[att + 2, pos] = aie_d + aen_dn
    F[att, pos + 2] = aen_nd
    F[att + 1, pos + 2] = aen_ed
    F[att + 2, pos + 2] = aen_dd
    # d(dv)/dt += v x (2 dw_ie + dw_en)  (Groves Eq. 14.68 F22 for dv, Eq. 14.69 F23 for dr)
    x, y, z = _cross(vn, ve, vd, 0.0, -1.0 / rm, 0.0)  # dw_en / d(dv_N)
    F[vel, vel] += x
    F[vel + 1, vel] += y
    F[vel + 2, vel] += z
    x, y, z = _cross(vn, ve, vd, 1.0 / rn, 0.0, -tl / rn)  # dw_en / d(dv_E)
    F[vel, vel + 1] += x
    F[vel + 1, vel + 1] += y
    F[vel + 2, vel + 1] += z
    x, y, z = _cross(vn, ve, vd, 2.0 * aie_n + aen_nn, aen_en, 2.0 * aie_d + aen_dn)  # d/d(dr_N)
    F[vel, pos] += x
    F[vel + 1, pos] += y
    F[vel + 2, pos] += z
    x, y, z = _cross(vn, ve, vd, aen_nd, aen_ed, aen_dd)  # d/d(dr_D)
    F[vel, pos + 2] += x
    F[vel + 1, pos + 2] += y
    F[vel + 2, pos + 2] += z


@register_jitable
def fill_sensor_blocks(F, mat_nb, f_n, w_ib_b, lay, tau):
    """The sensor-error part of F (the columns of the sensor states in the attitude and velocity
    rows, and their own Gauss-Markov rows), common to the psi and phi models of any level frame:
    mat_nb the body-to-frame C (3, 3), f_n the specific force in that frame (3-seq), w_ib_b the
    body rate (3-seq). Writes only those entries (the rest of F is the caller's)."""
    att, vel, bg, ba, baro, sg, sa = lay.ATT, lay.VEL, lay.BG, lay.BA, lay.BARO, lay.SG, lay.SA
    c = mat_nb
    fn, fe, fd = f_n[0], f_n[1], f_n[2]
    # sensor errors: d(att)/dt -= C dw^b, d(dv)/dt += C df^b  (Groves Eq. 14.63 F15, F24)
    for i in range(3):
        for j in range(3):
            F[att + i, bg + j] = -c[i, j]
            F[vel + i, ba + j] = c[i, j]
    fbx = c[0, 0] * fn + c[1, 0] * fe + c[2, 0] * fd  # f^b = C^T f^n
    fby = c[0, 1] * fn + c[1, 1] * fe + c[2, 1] * fd
    fbz = c[0, 2] * fn + c[1, 2] * fe + c[2, 2] * fd
    if sg >= 0:
        for i in range(3):
            F[att + i, sg] = -c[i, 0] * w_ib_b[0]  # dw^b = diag(w_ib^b) s_g
            F[att + i, sg + 1] = -c[i, 1] * w_ib_b[1]
            F[att + i, sg + 2] = -c[i, 2] * w_ib_b[2]
            F[vel + i, sa] = c[i, 0] * fbx  # df^b = diag(f^b) s_a
            F[vel + i, sa + 1] = c[i, 1] * fby
            F[vel + i, sa + 2] = c[i, 2] * fbz
    if lay.MG >= 0:
        # misalignment / non-orthogonality, dw^b = M_g w^b and df^b = M_a f^b with M's six
        # off-diagonals as states (state.MISALIGN_IJ order, row-major): component (i, j) puts
        # M_ij w_j on sensor axis i, so d(att)/dt -= C[:, i] w_j and d(dv)/dt += C[:, i] f_j
        # (Groves 2013 Eq. 4.18 in Eq. 14.63 F15, F24; Titterton & Weston 2004 Sec. 12.5);
        # random constants (no row of their own)
        _put_misalign(F, att, lay.MG, c, w_ib_b[0], w_ib_b[1], w_ib_b[2], -1.0)
    if lay.MA >= 0:
        _put_misalign(F, vel, lay.MA, c, fbx, fby, fbz, 1.0)
    # first-order Gauss-Markov / random-walk sensor errors (Brown & Hwang Ch. 2)
    kg, ka, kb = _inv_tau(tau.BG), _inv_tau(tau.BA), _inv_tau(tau.BARO)
    for i in range(3):
        F[bg + i, bg + i] = -kg
        F[ba + i, ba + i] = -ka
    if baro >= 0:
        F[baro, baro] = -kb
    if sg >= 0:
        ks, kf = _inv_tau(tau.SG), _inv_tau(tau.SA)
        for i in range(3):
            F[sg + i, sg + i] = -ks
            F[sa + i, sa + i] = -kf
    if lay.GPS >= 0:
        kp = _inv_tau(tau.GPS)
        for i in range(3):
            F[lay.GPS + i, lay.GPS + i] = -kp  # GPS error, first-order Gauss-Markov
    if lay.CLK >= 0:
        F[lay.CLK, lay.CLK + 1] = 1.0  # receiver clock: bias' = drift (Brown & Hwang 4th ed. Sec. 9.3)
    _put_bias_gm(F, att, lay.BGM, c, -1.0, tau.BGM)
    _put_bias_gm(F, vel, lay.BAM, c, 1.0, tau.BAM)


@register_jitable
def _put_bias_gm(F, row, col, c, sign, tau):
    """The in-run Gauss-Markov bias block at ``col`` (state.BGM or BAM; nothing when -1): it enters
    the attitude (sign -1) or velocity (+1) rows at ``row`` like the turn-on bias, sign C (the sensed
    bias is b_on + b_gm; Groves Eq. 14.63 F15, F24), and decays, db_gm/dt = -b_gm / tau (first-order
    Gauss-Markov, Groves 2013 Sec. 3.4.3, Maybeck 1979 Vol. 1 Sec. 4.9; Van Loan's exact
    discretization then gives Phi = exp(-dt / tau), Qd = sigma^2 (1 - exp(-2 dt / tau)) with
    qc = 2 sigma^2 / tau)."""
    if col < 0:
        return
    k = _inv_tau(tau)
    for i in range(3):
        for j in range(3):
            F[row + i, col + j] = sign * c[i, j]
        F[col + i, col + i] = -k


@register_jitable
def _put_misalign(F, row, col, c, ux, uy, uz, sign):
    """F[row:row+3, col:col+6] = sign C [e_i u_j] for the six off-diagonals (i, j) of a
    misalignment matrix M (state.MISALIGN_IJ, row-major), u the sensed body vector: the error
    M u^b resolved by C (:func:`fill_sensor_blocks`)."""
    for k in range(3):
        F[row + k, col] = sign * c[k, 0] * uy  # (0, 1)
        F[row + k, col + 1] = sign * c[k, 0] * uz  # (0, 2)
        F[row + k, col + 2] = sign * c[k, 1] * ux  # (1, 0)
        F[row + k, col + 3] = sign * c[k, 1] * uz  # (1, 2)
        F[row + k, col + 4] = sign * c[k, 2] * ux  # (2, 0)
        F[row + k, col + 5] = sign * c[k, 2] * uy  # (2, 1)


@njit(cache=True)
def fill_G(G, mat_nb, lay):
    """Fill the noise-input matrix G (n, n_noise): -C on gyro noise, C on accel noise, identity
    on the sensor-error driving noises (the sensor-error columns of F, Groves Eq. 14.63)."""
    att, vel, bg, ba, baro, sg, sa, n = lay.ATT, lay.VEL, lay.BG, lay.BA, lay.BARO, lay.SG, lay.SA, lay.n
    wg, wa, wbg, wba, wbaro, wsg, wsa, nw = (lay.W_GYRO, lay.W_ACCEL, lay.W_BG, lay.W_BA, lay.W_BARO, lay.W_SG, lay.W_SA,
                                             lay.n_noise)
    for i in range(n):
        for j in range(nw):
            G[i, j] = 0.0
    for i in range(3):
        for j in range(3):
            G[att + i, wg + j] = -mat_nb[i, j]
            G[vel + i, wa + j] = mat_nb[i, j]
        G[bg + i, wbg + i] = 1.0
        G[ba + i, wba + i] = 1.0
        if sg >= 0:
            G[sg + i, wsg + i] = 1.0
            G[sa + i, wsa + i] = 1.0
        if lay.GPS >= 0:
            G[lay.GPS + i, lay.W_GPS + i] = 1.0
    if baro >= 0:
        G[baro, wbaro] = 1.0
    for b, w in ((lay.BGM, lay.W_BGM), (lay.BAM, lay.W_BAM)):  # the bias Gauss-Markov parts (state.BGM, BAM)
        if b >= 0:
            for i in range(3):
                G[b + i, w + i] = 1.0
    if lay.CLK >= 0:  # receiver clock bias and drift driving noises (state.CLK)
        G[lay.CLK, lay.W_CLK] = 1.0
        G[lay.CLK + 1, lay.W_CLK + 1] = 1.0
    if lay.RB >= 0:  # per-satellite pseudorange biases, random walks (state.RB)
        for i in range(32):
            G[lay.RB + i, lay.W_RB + i] = 1.0
    if lay.AUX >= 0:  # the registry's generic blocks (state.aux_block): one noise input per component
        for i in range(lay.n - lay.AUX):
            G[lay.AUX + i, lay.W_AUX + i] = 1.0


@njit(cache=True)
def fill_GQGt(Q, mat_nb, qc, lay):
    """Fill G Qc G^T (n, n) directly for diagonal Qc = diag(qc): C diag(q) C^T on the attitude
    and velocity blocks, qc on the sensor-error diagonals."""
    att, vel, bg, ba, baro, sg, sa, n = lay.ATT, lay.VEL, lay.BG, lay.BA, lay.BARO, lay.SG, lay.SA, lay.n
    wg, wa, wbg, wba, wbaro, wsg, wsa = lay.W_GYRO, lay.W_ACCEL, lay.W_BG, lay.W_BA, lay.W_BARO, lay.W_SG, lay.W_SA
    c = mat_nb
    for i in range(n):
        for j in range(n):
            Q[i, j] = 0.0
    for i in range(3):
        for j in range(3):
            Q[att + i, att + j] = c[i, 0] * qc[wg] * c[j, 0] + c[i, 1] * qc[wg + 1] * c[j, 1] + c[i, 2] * qc[wg + 2] * c[j, 2]
            Q[vel + i, vel + j] = c[i, 0] * qc[wa] * c[j, 0] + c[i, 1] * qc[wa + 1] * c[j, 1] + c[i, 2] * qc[wa + 2] * c[j, 2]
        Q[bg + i, bg + i] = qc[wbg + i]
        Q[ba + i, ba + i] = qc[wba + i]
        if sg >= 0:
            Q[sg + i, sg + i] = qc[wsg + i]
            Q[sa + i, sa + i] = qc[wsa + i]
        if lay.GPS >= 0:
            Q[lay.GPS + i, lay.GPS + i] = qc[lay.W_GPS + i]
    if baro >= 0:
        Q[baro, baro] = qc[wbaro]
    for b, w in ((lay.BGM, lay.W_BGM), (lay.BAM, lay.W_BAM)):  # the bias Gauss-Markov parts (state.BGM, BAM)
        if b >= 0:
            for i in range(3):
                Q[b + i, b + i] = qc[w + i]
    if lay.CLK >= 0:
        Q[lay.CLK, lay.CLK] = qc[lay.W_CLK]
        Q[lay.CLK + 1, lay.CLK + 1] = qc[lay.W_CLK + 1]
    if lay.RB >= 0:
        for i in range(32):
            Q[lay.RB + i, lay.RB + i] = qc[lay.W_RB + i]
    if lay.AUX >= 0:  # the registry's generic blocks (state.aux_block), G = I on them
        for i in range(lay.n - lay.AUX):
            Q[lay.AUX + i, lay.AUX + i] = qc[lay.W_AUX + i]


@register_jitable
def fill_aux(F, lay, aux_F):
    """The registry's generic state blocks' continuous dynamics into F: F[AUX:, AUX:] = aux_F,
    the block-diagonal linear time-invariant part the sensors declare (registry.SensorState.F:
    clock bias' = drift, random walks, random constants, first-order Gauss-Markov -1/tau). The
    blocks are self-contained (no row couples them to the navigation error), so the Van Loan step
    of the whole F gives their exact Phi = expm(F_aux dt) and Qd (Van Loan 1978, IEEE T-AC 23(3);
    Groves 2013 Sec. 3.2.3). No-op without them (lay.AUX = -1)."""
    a = lay.AUX
    if a >= 0:
        m = aux_F.shape[0]
        for i in range(m):
            for j in range(m):
                F[a + i, a + j] = aux_F[i, j]


@njit(cache=True)
def discretize_transported(Phi, Qd, F, GQGt, dt, wx, wy, wz, c1, c0, lay):
    """Van Loan step with the frame's own rotation taken exactly (F is scratch: it is modified).
    The POS, VEL and ATT states are vectors resolved in a local-level frame L (psi: the computed
    one; phi: the true one), which turns against the earth at the transport rate w = w_eL^L
    (NED: Groves Eq. 5.44; wander: w_ew^w, zero vertical by thesis Eq. II.5), so F holds
    -[w x] on each of their diagonal blocks (Benson 1975; module docstring): F = G - Omega,
    Omega = [w x] on the three blocks, G the dynamics resolved in earth axes and rotated into L
    (frame-covariant: G_w = R G_n R^T for a wander frame at angle alpha to north, R = Rz(alpha)
    on the blocks). With x_L = C_e^L y and G frozen over the step (as F was),
    Phi = exp(G dt) M, M = C_e^L(t1) C_e^L(t0)^T the frame's actual rotation over the step
    (on the three blocks; c1, c0 the 9 entries of C_e^L, row-major, at the step's end and start;
    Savage 2000 Ch. 12, error vectors differentiated in earth axes). Freezing F itself
    (exp(F dt)) differs from it at O(dt^2 [G, Omega]), and from frame to frame, NED against
    wander, at O(dt^2 [F, d(alpha)/dt]) (README, Polar navigation); this step is the same in
    every local-level frame to round-off (Phi_w = R1 Phi_n R0^T). The phi model's position block
    carries more than -[w x] (the dtheta x v term), so its G is not frame-covariant, but the step
    is the same first-order-exact discretization (and psi and phi filters agree as closely as
    with the frozen-F step: README). Qd: Van Loan of G with GQGt (the noise resolved in L at the
    step's end, as before)."""
    add_transport(F, wx, wy, wz, lay)
    discretize_into(Phi, Qd, F, GQGt, dt)
    rotate_columns(Phi, c1, c0, lay)


@njit(cache=True)
def add_transport(F, wx, wy, wz, lay):
    """G = F + [w x] on the POS, VEL and ATT diagonal blocks (:func:`discretize_transported`)."""
    for b in (lay.POS, lay.VEL, lay.ATT):
        F[b, b + 1] -= wz
        F[b, b + 2] += wy
        F[b + 1, b] += wz
        F[b + 1, b + 2] -= wx
        F[b + 2, b] -= wy
        F[b + 2, b + 1] += wx


@njit(cache=True)
def rotate_columns(Phi, c1, c0, lay):
    """Phi[:, b:b+3] <- Phi[:, b:b+3] M on the POS, VEL and ATT columns, M = C1 C0^T (c1, c0 the
    9 entries of C_e^L row-major at the step's end and start: :func:`discretize_transported`)."""
    # M[i, j] = sum_k C1[i, k] C0[j, k]
    m00 = c1[0] * c0[0] + c1[1] * c0[1] + c1[2] * c0[2]
    m01 = c1[0] * c0[3] + c1[1] * c0[4] + c1[2] * c0[5]
    m02 = c1[0] * c0[6] + c1[1] * c0[7] + c1[2] * c0[8]
    m10 = c1[3] * c0[0] + c1[4] * c0[1] + c1[5] * c0[2]
    m11 = c1[3] * c0[3] + c1[4] * c0[4] + c1[5] * c0[5]
    m12 = c1[3] * c0[6] + c1[4] * c0[7] + c1[5] * c0[8]
    m20 = c1[6] * c0[0] + c1[7] * c0[1] + c1[8] * c0[2]
    m21 = c1[6] * c0[3] + c1[7] * c0[4] + c1[8] * c0[5]
    m22 = c1[6] * c0[6] + c1[7] * c0[7] + c1[8] * c0[8]
    n = Phi.shape[0]
    for b in (lay.POS, lay.VEL, lay.ATT):
        for i in range(n):
            p0, p1, p2 = Phi[i, b], Phi[i, b + 1], Phi[i, b + 2]
            Phi[i, b] = p0 * m00 + p1 * m10 + p2 * m20
            Phi[i, b + 1] = p0 * m01 + p1 * m11 + p2 * m21
            Phi[i, b + 2] = p0 * m02 + p1 * m12 + p2 * m22


@njit(cache=True, inline="always")
def mat_en9(lat, lon):
    """C_e^n as 9 floats, row-major (Groves Eq. 2.150)."""
    sl, cl, so, co = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
    return (-sl * co, -sl * so, cl, -so, co, 0.0, -cl * co, -cl * so, -sl)


@njit(cache=True)
def fill_T(T, lat, h, vn, ve, vd, lay, sign):
    """Fill the psi -> phi mapping (sign = +1) or its inverse phi -> psi (sign = -1):
    att_phi = psi + Theta dr,  dv_phi = dv_psi + [v x] Theta dr,  everything else unchanged.
    T = I + E with E mapping POS into ATT/VEL only, so E^2 = 0 and T^-1 = I - E exactly."""
    pos, vel, att, n = lay.POS, lay.VEL, lay.ATT, lay.n
    for i in range(n):
        for j in range(n):
            T[i, j] = 0.0
        T[i, i] = 1.0
    m, nr = earth.radii(lat)
    rm, rn = m + h, nr + h
    tl = math.tan(lat)
    T[att, pos + 1] = sign / rn  # Theta
    T[att + 1, pos] = -sign / rm
    T[att + 2, pos + 1] = -sign * tl / rn
    x, y, z = _cross(vn, ve, vd, 0.0, -1.0 / rm, 0.0)  # [v x] Theta, column dr_N
    T[vel, pos], T[vel + 1, pos], T[vel + 2, pos] = sign * x, sign * y, sign * z
    x, y, z = _cross(vn, ve, vd, 1.0 / rn, 0.0, -tl / rn)  # column dr_E
    T[vel, pos + 1], T[vel + 1, pos + 1], T[vel + 2, pos + 1] = sign * x, sign * y, sign * z


# ---- error-state definitions applied to navigation states --------------------------------------


@register_jitable
def _quat_nn(lat_c, lon_c, lat_t, lon_t):
    """Quaternion of C_n'n = C_n'e C_en: rotation from the true to the computed NED frame
    (C_n'n = I - [dtheta x] for small errors). On tuples: no array allocated (the closed-loop
    feedback of every baro fix calls it)."""
    a = mat_en9(lat_c, lon_c)  # C_e^n' and C_e^n (Groves Eq. 2.150), 9 entries row-major
    b = mat_en9(lat_t, lon_t)
    return mat9_to_quat((a[0] * b[0] + a[1] * b[1] + a[2] * b[2], a[0] * b[3] + a[1] * b[4] + a[2] * b[5],
                         a[0] * b[6] + a[1] * b[7] + a[2] * b[8],
                         a[3] * b[0] + a[4] * b[1] + a[5] * b[2], a[3] * b[3] + a[4] * b[4] + a[5] * b[5],
                         a[3] * b[6] + a[4] * b[7] + a[5] * b[8],
                         a[6] * b[0] + a[7] * b[1] + a[8] * b[2], a[6] * b[3] + a[7] * b[4] + a[8] * b[5],
                         a[6] * b[6] + a[7] * b[7] + a[8] * b[8]))


@njit(cache=True, inline="always")
def _conj(q):
    return (q[0], -q[1], -q[2], -q[3])


@njit(cache=True)
def nav_error(nav_c, nav_t, model, lay, dx):
    """Write the POS, VEL, ATT parts of dx = error of nav_c with respect to nav_t (NAV layout
    [lat, lon, h, vN, vE, vD, q0..q3]) in the definitions of the model (0 psi, 1 phi); the
    attitude angle is the exact rotation vector (first-order equal to the small-angle form)."""
    pos, vel, att = lay.POS, lay.VEL, lay.ATT
    lat, lon, h = nav_t[LAT], nav_t[LON], nav_t[ALT]
    m, nr = earth.radii(lat)
    dx[pos] = (nav_c[LAT] - lat) * (m + h)
    dx[pos + 1] = (nav_c[LON] - lon) * (nr + h) * math.cos(lat)
    dx[pos + 2] = -(nav_c[ALT] - h)
    qc = (nav_c[Q0], nav_c[Q0 + 1], nav_c[Q0 + 2], nav_c[Q0 + 3])
    qt = (nav_t[Q0], nav_t[Q0 + 1], nav_t[Q0 + 2], nav_t[Q0 + 3])
    if model == PSI:
        qnn = _quat_nn(nav_c[LAT], nav_c[LON], lat, lon)
        vx, vy, vz = quat_rotate(qnn, nav_t[VN], nav_t[VE], nav_t[VD])
        qt = quat_mult(qnn, qt)  # true attitude relative to the computed frame
    else:
        vx, vy, vz = nav_t[VN], nav_t[VE], nav_t[VD]
    dx[vel], dx[vel + 1], dx[vel + 2] = nav_c[VN] - vx, nav_c[VE] - vy, nav_c[VD] - vz
    rx, ry, rz = quat_to_rotvec(quat_mult(qc, _conj(qt)))  # C_c C_t^T = exp(-[att x])
    dx[att], dx[att + 1], dx[att + 2] = -rx, -ry, -rz


@njit(cache=True)
def nav_error_rows(nav_c, nav_t, model, lay, out):
    """:func:`nav_error` of every row of ``nav_c`` (m, 10) against ``nav_t`` (m, 10) into
    ``out`` (m, >= 9): one compiled loop instead of one call per row (Monte Carlo reductions)."""
    dx = np.zeros(out.shape[1])
    for j in range(nav_c.shape[0]):
        nav_error(nav_c[j], nav_t[j], model, lay, dx)
        for i in range(out.shape[1]):
            out[j, i] = dx[i]


@register_jitable
def inject_error(nav_t, dx, model, lay):
    """The computed state whose error with respect to nav_t is the POS/VEL/ATT part of dx
    (inverse of :func:`nav_error`); used to build perturbed runs. Called once per run from
    Python, so it runs there (register_jitable: compiled only if a kernel calls it), which saves
    its first compile."""
    pos, vel, att = lay.POS, lay.VEL, lay.ATT
    out = np.empty(N_NAV)
    lat, lon, h = nav_t[LAT], nav_t[LON], nav_t[ALT]
    m, nr = earth.radii(lat)
    out[LAT] = lat + dx[pos] / (m + h)
    out[LON] = lon + dx[pos + 1] / ((nr + h) * math.cos(lat))
    out[ALT] = h - dx[pos + 2]
    qt = (nav_t[Q0], nav_t[Q0 + 1], nav_t[Q0 + 2], nav_t[Q0 + 3])
    vx, vy, vz = nav_t[VN], nav_t[VE], nav_t[VD]
    if model == PSI:
        qnn = _quat_nn(out[LAT], out[LON], lat, lon)
        vx, vy, vz = quat_rotate(qnn, vx, vy, vz)
        qt = quat_mult(qnn, qt)
    out[VN], out[VE], out[VD] = vx + dx[vel], vy + dx[vel + 1], vz + dx[vel + 2]
    q = quat_normalize(quat_mult(rotvec_to_quat(-dx[att], -dx[att + 1], -dx[att + 2]), qt))
    out[Q0], out[Q0 + 1], out[Q0 + 2], out[Q0 + 3] = q[0], q[1], q[2], q[3]
    return out


@njit(cache=True)
def remove_error(nav_c, dx, model, lay):
    """The closed-loop correction: the state nav_t whose error makes nav_c, given the estimated
    POS/VEL/ATT error dx (exact inverse of :func:`inject_error`; the latitude, whose radius is
    taken at the true position, by fixed-point iteration)."""
    out = np.empty(N_NAV)
    remove_error_into(nav_c, dx, model, lay, out)
    return out


@njit(cache=True)
def remove_error_into(nav_c, dx, model, lay, out):
    """:func:`remove_error` written into out (N_NAV,), which must not be nav_c: without an
    allocation (the 10-Hz baro feedback of the compiled loop, filtercore._baro_fixes)."""
    pos, vel, att = lay.POS, lay.VEL, lay.ATT
    h = nav_c[ALT] + dx[pos + 2]
    lat = nav_c[LAT]
    m, nr = earth.radii(lat)
    for _ in range(3):  # contraction ~ dr M'/M^2 < 1e-6 per pass
        new = nav_c[LAT] - dx[pos] / (m + h)
        if new == lat:  # a fixed point: every further pass and the radii at lat are the ones at hand
            break  # (the three passes' result bit for bit, without the radii nobody needs)
        lat = new
        m, nr = earth.radii(lat)
    lon = nav_c[LON] - dx[pos + 1] / ((nr + h) * math.cos(lat))
    q = quat_mult(rotvec_to_quat(dx[att], dx[att + 1], dx[att + 2]),
                  (nav_c[Q0], nav_c[Q0 + 1], nav_c[Q0 + 2], nav_c[Q0 + 3]))
    vx, vy, vz = nav_c[VN] - dx[vel], nav_c[VE] - dx[vel + 1], nav_c[VD] - dx[vel + 2]
    if model == PSI:
        qtn = _conj(_quat_nn(nav_c[LAT], nav_c[LON], lat, lon))  # C_nn'
        vx, vy, vz = quat_rotate(qtn, vx, vy, vz)
        q = quat_mult(qtn, q)
    q = quat_normalize(q)
    out[LAT], out[LON], out[ALT] = lat, lon, h
    out[VN], out[VE], out[VD] = vx, vy, vz
    out[Q0], out[Q0 + 1], out[Q0 + 2], out[Q0 + 3] = q[0], q[1], q[2], q[3]


# ---- Python conveniences -----------------------------------------------------------------------


def error_matrices(model, nav, f_b, w_ib_b, layout: StateLayout, noise: NoiseParams):
    """F (n, n), G (n, n_noise) and Qc (n_noise, n_noise, diagonal) of the psi or phi model at
    the navigation state nav (10,) with body specific force f_b and rate w_ib_b (3,)."""
    code = model_code(model)
    nav = np.asarray(nav, float)
    c = quat_to_mat(tuple(nav[NAV_QUAT]))
    f_b = np.ascontiguousarray(f_b, dtype=float)
    w = np.ascontiguousarray(w_ib_b, dtype=float)
    f_n = c @ f_b
    F = np.zeros((layout.n, layout.n))
    fill_F(F, code, nav[LAT], nav[ALT], nav[VN], nav[VE], nav[VD], f_n, c, w, layout.ints, noise.taus)
    G = np.zeros((layout.n, layout.n_noise))
    fill_G(G, c, layout.ints)
    return F, G, np.diag(noise_intensity(noise, layout))


def mapping_psi_to_phi(nav, layout: StateLayout) -> np.ndarray:
    """T (n, n) with dx_phi = T dx_psi at the state nav (first order; module docstring)."""
    T = np.empty((layout.n, layout.n))
    fill_T(T, nav[LAT], nav[ALT], nav[VN], nav[VE], nav[VD], layout.ints, 1.0)
    return T


def mapping_phi_to_psi(nav, layout: StateLayout) -> np.ndarray:
    """The exact inverse of :func:`mapping_psi_to_phi`."""
    T = np.empty((layout.n, layout.n))
    fill_T(T, nav[LAT], nav[ALT], nav[VN], nav[VE], nav[VD], layout.ints, -1.0)
    return T
