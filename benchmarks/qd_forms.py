"""What a cheaper process-noise discretization would buy the aided loop (issue 26), measured on
the run's own error model: every 1-s covariance step of the default hour (psi, NED; F, GQG^T
built as filtercore._cov_step builds them, at the free-inertial states of the hour), each
discretized three ways:

    van loan   vanloan.discretize_into: Phi = exp(F T) and Qd = int_0^T Phi(s) GQG^T Phi(s)^T ds
               to 1e-14 (Van Loan 1978; what the filter runs)
    trapezoid  Phi from the Van Loan step, Qd = (Phi GQG^T Phi^T + GQG^T) T / 2 (the first-order
               trapezoidal form, Groves 2013 Sec. 3.2.5 / 14.2.4)
    series-2   Phi from the Van Loan step, Qd = GQG^T T + (F GQG^T + GQG^T F^T) T^2 / 2 (Van
               Loan's series, Brown & Hwang 4th ed. Sec. 3.9, to second order)

and prints the CPU time per step of each Qd form (and of the Van Loan step's Phi alone) (compiled, the loop over the hour's steps in
one call, so no Python dispatch), the largest error of each entry against Van Loan in the scale
of its two states (|dQ_ij| / sqrt(Q_ii Q_jj)), and what that error does to the covariance over
the hour: P propagated through all the steps with each Qd (no measurement: the largest relative
change of any sigma at the end; with measurements the change is smaller, they pull P back).
Nothing in the package changes; this is the figure a number-changing cut would start from.

    python benchmarks/qd_forms.py [--states 19|25] [--reps 5]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time

import numpy as np
from numba import njit

from irsfusion import earth, errors, strapdown, vanloan
from irsfusion.attitude import quat_to_mat
from irsfusion.navigator import filter_setup
from irsfusion.scenario import load_scenario
from irsfusion.simulate import simulate


def step_inputs(sc, sf):
    """F (m, n, n), GQG^T (m, n, n) and T of the hour's covariance steps (filtercore._cov_step's
    construction: the mean f^b and w_ib^b of the interval, f^n = C_b^n f^b at its end, F of the
    psi model with the transport rate added; errors.add_transport) at the free-inertial states."""
    sim = simulate(sc)
    cfg = dataclasses.replace(sc.filter, error_model="psi", scale_factor_states=sf)
    setup = filter_setup(cfg, sim.imu_spec, sim.gps_spec, sim.baro_spec)
    lay, n = setup.layout, setup.layout.n
    th, dv, dt = np.ascontiguousarray(sim.imu.dtheta), np.ascontiguousarray(sim.imu.dv), sim.dt
    nav = strapdown.run_free(sim.nav0(), th, dv, dt)
    cs = int(round(cfg.cov_interval_s / float(np.median(dt))))
    rows = np.arange(cs, len(dt) + 1, cs)
    F = np.zeros((len(rows), n, n))
    GQ = np.zeros((len(rows), n, n))
    T = np.empty(len(rows))
    for g, r in enumerate(rows):
        T[g] = dt[r - cs:r].sum()
        f_b = dv[r - cs:r].sum(axis=0) / T[g]
        w_b = th[r - cs:r].sum(axis=0) / T[g]
        lat, h, vn, ve, vd = nav[r, 0], nav[r, 2], nav[r, 3], nav[r, 4], nav[r, 5]
        c = np.array(quat_to_mat(tuple(nav[r, 6:10])))
        errors.fill_F(F[g], setup.model, lat, h, vn, ve, vd, c @ f_b, c, w_b, lay.ints, setup.tau)
        errors.fill_GQGt(GQ[g], c, setup.qc, lay.ints)
        wx, wy, wz = earth.omega_en_n(lat, h, vn, ve)
        errors.add_transport(F[g], wx, wy, wz, lay.ints)
    return F, GQ, T, setup.p0.copy(), n


@njit(cache=False)
def run_vanloan(F, GQ, T, Phi, Qd):
    for g in range(F.shape[0]):
        vanloan.discretize_into(Phi[g], Qd[g], F[g], GQ[g], T[g])


@njit(cache=False)
def run_trapezoid(Phi, GQ, T, Qd, work):
    """Qd = (Phi GQG^T Phi^T + GQG^T) T / 2, the products skipping Phi's zeros."""
    n = GQ.shape[1]
    for g in range(GQ.shape[0]):
        vanloan.matmul_into(work, Phi[g], GQ[g], n)  # Phi GQG^T
        for i in range(n):
            for j in range(i, n):
                s = 0.0
                for k in range(n):
                    b = Phi[g, j, k]
                    if b != 0.0:
                        s += work[i, k] * b
                v = 0.5 * T[g] * (s + GQ[g, i, j])
                Qd[g, i, j] = v
                Qd[g, j, i] = v


@njit(cache=False)
def run_series2(F, GQ, T, Qd, work):
    """Qd = GQG^T T + (F GQG^T + GQG^T F^T) T^2 / 2, F's zeros skipped."""
    n = GQ.shape[1]
    for g in range(GQ.shape[0]):
        vanloan.matmul_into(work, F[g], GQ[g], n)  # F GQG^T
        t, t2 = T[g], 0.5 * T[g] * T[g]
        for i in range(n):
            for j in range(i, n):
                v = GQ[g, i, j] * t + (work[i, j] + work[j, i]) * t2
                Qd[g, i, j] = v
                Qd[g, j, i] = v


@njit(cache=False)
def propagate_P(P0, Phi, Qd):
    """P <- Phi P Phi^T + Qd over every step (dense; the sigmas at the end)."""
    n = P0.shape[0]
    P = P0.copy()
    tmp = np.empty((n, n))
    for g in range(Phi.shape[0]):
        vanloan.matmul_into(tmp, Phi[g], P, n)
        for i in range(n):
            for j in range(i, n):
                s = Qd[g, i, j]
                for k in range(n):
                    s += tmp[i, k] * Phi[g, j, k]
                P[i, j] = s
                P[j, i] = s
    return np.sqrt(np.diag(P))


def cpu_min(fn, reps):
    best = np.inf
    for _ in range(reps):
        c0 = time.process_time()
        fn()
        best = min(best, time.process_time() - c0)
    return best


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--states", type=int, default=19, choices=(19, 25))
    ap.add_argument("--reps", type=int, default=5)
    a = ap.parse_args(argv)
    F, GQ, T, P0, n = step_inputs(load_scenario(None), a.states == 25)
    m = F.shape[0]
    Phi, Qv, Qt, Qs = (np.empty((m, n, n)) for _ in range(4))
    work = np.empty((n, n))
    run_vanloan(F, GQ, T, Phi, Qv)
    run_trapezoid(Phi, GQ, T, Qt, work)
    run_series2(F, GQ, T, Qs, work)
    t_v = cpu_min(lambda: run_vanloan(F, GQ, T, Phi, Qv), a.reps)
    print(f"default hour, psi, {n} states, {m} covariance steps of {np.median(T):g} s; CPU, min of {a.reps}; "
          f"load average {os.getloadavg()[0]:.1f}")
    print(f"{'van loan (Phi and Qd, what the filter runs)':<46s} {t_v / m * 1e6:7.2f} us a step")
    Z, Phz, Qz = np.zeros_like(GQ), np.empty_like(Phi), np.empty_like(Qv)
    t_z = cpu_min(lambda: run_vanloan(F, Z, T, Phz, Qz), a.reps)  # GQG^T = 0: the Qd series is skipped
    print(f"{'  of which Phi alone (GQG^T = 0: no Qd series)':<46s} {t_z / m * 1e6:7.2f} us a step   "
          f"Phi equal to the full step's: {np.array_equal(Phz, Phi)}")
    sd_v = propagate_P(P0, Phi, Qv)
    d = np.sqrt(np.abs(np.einsum("gii->gi", Qv)))
    scale = np.maximum(d[:, :, None] * d[:, None, :], 1e-300)
    for name, fn, Q in (("trapezoid", lambda: run_trapezoid(Phi, GQ, T, Qt, work), Qt),
                        ("series-2", lambda: run_series2(F, GQ, T, Qs, work), Qs)):
        t = cpu_min(fn, a.reps)
        err = np.abs(Q - Qv) / scale
        err[scale <= 1e-300] = 0.0
        sd = propagate_P(P0, Phi, Q)
        rel = np.max(np.abs(sd / sd_v - 1.0))
        print(f"{'  Qd ' + name + ' (Phi from van loan)':<46s} {t / m * 1e6:7.2f} us a step   "
              f"max |dQ_ij|/sqrt(Q_ii Q_jj) {err.max():.1e}   sigma after the hour, largest rel. change {rel:.1e}")


if __name__ == "__main__":
    main()
