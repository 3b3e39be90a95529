"""The receiver's Gauss-Markov position-error states in the wander-azimuth frame (issue 30,
docs/polar.md "The receiver's Gauss-Markov states"): kept as NED components e^n with
H[:, GPS] = -C_n^w = -Rz(alpha) (measurements/wander.py), they give the same filter as the same
error resolved in the wander axes, e^w = Rz(alpha) e^n, "rotated with the frame":

    e^w_k+1 = Rz(alpha_k+1) exp(-dt/tau) Rz(alpha_k)^T e^w_k + Rz(alpha_k+1) w_k,   H = -I

(a time-varying change of state variables A_k = Rz(alpha_k) leaves a Kalman filter's estimate
and covariance of the other states unchanged when Phi, Q and H are transformed with it:
Phi' = A_k+1 Phi A_k^-1, Q' = A Q A^T, H' = H A^-1; Maybeck 1979 Vol. 1 Sec. 5.4; Brown & Hwang
2012 Sec. 4.2). The horizontal Gauss-Markov noise is isotropic (sigma_N = sigma_E), so
Q' = Rz Q Rz^T = Q, and the only difference is the turn Rz(alpha_k+1 - alpha_k) of the wander
axes over the step, alpha_dot = -lon_dot sin(lat) (thesis Eq. II.5), which is large near a pole
(half a turn in the crossing). This test runs both forms through the same sequence of
propagations and GPS position updates with the wander angle turning by 180 deg (a pole
crossing) and shows the position estimate and covariance equal to round-off, and the wander form
without the turn (the GM block of F left -I / tau in wander axes) different by far more."""

import math

import numpy as np


def _rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _run(form, alpha, dt=1.0, tau=300.0, sig_h=3.0, sig_v=5.0, seed=7):
    """A 6-state filter [dr (3, wander axes), e (3)] over len(alpha) GPS epochs: dr a random walk
    (the INS position error), e the receiver's Gauss-Markov error in the ``form``'s axes
    ("ned": H = -Rz(alpha); "wander": e^w rotated with the frame; "wander_noturn": e^w without
    the turn); z = dr - e^w + v. Returns the estimates and covariances of dr."""
    rng = np.random.default_rng(seed)
    phi_gm = math.exp(-dt / tau)
    q_gm = np.diag([sig_h**2, sig_h**2, sig_v**2]) * (1.0 - phi_gm**2)  # discrete GM (Brown & Hwang Eq. 4.2.11)
    q_ins = np.eye(3) * 0.5**2
    r = np.eye(3) * 1.0
    zs = rng.normal(0.0, 4.0, (len(alpha), 3))  # the same measurement sequence for every form
    x = np.zeros(6)
    P = np.diag([10.0**2] * 3 + [sig_h**2, sig_h**2, sig_v**2])
    out_x, out_p = [], []
    for k in range(len(alpha)):
        if k > 0:
            if form == "wander":  # Phi' = A_k+1 Phi A_k^-1 (module docstring)
                pe = _rz(alpha[k]) @ (phi_gm * np.eye(3)) @ _rz(alpha[k - 1]).T
            else:
                pe = phi_gm * np.eye(3)
            Phi = np.eye(6)
            Phi[3:, 3:] = pe
            Q = np.zeros((6, 6))
            Q[:3, :3] = q_ins
            Q[3:, 3:] = q_gm  # isotropic horizontally: A Q A^T = Q
            x = Phi @ x
            P = Phi @ P @ Phi.T + Q
        H = np.zeros((3, 6))
        H[:, :3] = np.eye(3)
        H[:, 3:] = -_rz(alpha[k]) if form == "ned" else -np.eye(3)
        S = H @ P @ H.T + r
        K = P @ H.T @ np.linalg.inv(S)
        x = x + K @ (zs[k] - H @ x)
        P = (np.eye(6) - K @ H) @ P @ (np.eye(6) - K @ H).T + K @ r @ K.T
        out_x.append(x[:3].copy())
        out_p.append(P[:3, :3].copy())
    return np.array(out_x), np.array(out_p)


def test_ned_component_and_rotated_gauss_markov_states_give_the_same_filter():
    n = 600
    alpha = np.concatenate([np.zeros(200), np.linspace(0.0, math.pi, 200), np.full(200, math.pi)])
    xa, pa = _run("ned", alpha)
    xb, pb = _run("wander", alpha)
    xc, pc = _run("wander_noturn", alpha)
    assert len(xa) == n
    # equal to round-off (the products differ in order only): 1e-9 m against estimates of metres
    assert np.abs(xa - xb).max() < 1e-9 and np.abs(pa - pb).max() < 1e-9
    # without the turn the wander form is another filter (the receiver error's axes lost in the
    # crossing): its estimates differ by centimetres to metres
    assert np.abs(xa - xc).max() > 1e-2
    # and with a constant wander angle (no crossing: alpha_dot = 0) the three coincide
    x0, _ = _run("ned", np.full(n, 0.7))
    x1, _ = _run("wander", np.full(n, 0.7))
    x2, _ = _run("wander_noturn", np.full(n, 0.7))
    assert np.abs(x0 - x1).max() < 1e-9 and np.abs(x0 - x2).max() < 1e-9
