"""GPS + Galileo in the tightly coupled filter (issue 28): the nominal Galileo constellation
(Galileo OS SDD, Walker 24/3/1), the simulated Galileo observations with the GGTO, the
inter-system bias (ISB) and Galileo range-bias (RBE) rows against finite differences, the
two-system least-squares fix, and the ISB estimated in a short simulated flight within 3 sigma;
GPS-only simulations unchanged by the second system."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from _repo import repo_root
from _tight_fd import assert_rows_match_central_differences
from irsfusion import earth, errors, state
from irsfusion.gnss import geometry
from irsfusion.measurements import gnss_tight as gt
from irsfusion.gnss.constellation import (GAL_A_M, GAL_INC_RAD, MU_GPS, OMEGA_IE, MultiSource, nominal_galileo,
                                          nominal_gps)
from irsfusion.sensors import gnss_raw

SCEN = repo_root() / "scenarios"
ALGIERS = (math.radians(36.7), math.radians(3.23), 100.0)


def _eci(p, t):
    """ECEF positions at time t in the inertial axes that coincide with ECEF at t = 0: Rz(w t) p."""
    c, s = math.cos(OMEGA_IE * t), math.sin(OMEGA_IE * t)
    return p @ np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


def test_galileo_orbit_geometry_and_slot_table():
    """24 satellites E01..E24 on circular orbits |r| = a = 29,600.318 km, three planes at 56 deg
    (angular momentum) with RAAN 0 / 120 / 240 deg, 8 slots 45 deg apart and the Walker F = 1 phase
    step of 15 deg between planes; the Keplerian period 2 pi sqrt(a^3 / mu) brings every satellite
    back to its inertial position (to 1 mm) and is within 5 s (1e-4) of the ground-track repeat
    period, 10 sidereal days / 17 revolutions = 14 h 04 min 45 s (the rest is J2, neglected)."""
    c = nominal_galileo()
    assert c.names == tuple(f"E{i:02d}" for i in range(1, 25))
    p0, v0, cb, cd = c.states(c.names, 0.0)
    assert np.allclose(np.linalg.norm(p0, axis=1), GAL_A_M, rtol=1e-12) and not cb.any() and not cd.any()
    vi = v0 + np.cross([0.0, 0.0, OMEGA_IE], p0)
    h = np.cross(p0, vi)
    h /= np.linalg.norm(h, axis=1)[:, None]
    assert np.allclose(h[:, 2], math.cos(GAL_INC_RAD), atol=1e-12)
    raan = np.degrees(np.arctan2(h[:, 0], -h[:, 1])) % 360.0  # the node is along z x h
    d_raan = (raan.reshape(3, 8) - np.array([0.0, 120.0, 240.0])[:, None] + 180.0) % 360.0 - 180.0
    assert np.abs(d_raan).max() < 1e-9
    u = np.degrees(np.asarray(c.u0_rad)).reshape(3, 8)
    assert np.allclose(np.diff(u, axis=1), 45.0) and np.allclose(u[:, 0], [0.0, 15.0, 30.0])
    T = 2 * math.pi * math.sqrt(GAL_A_M**3 / MU_GPS)
    pT = c.states(c.names, T)[0]
    assert np.abs(_eci(pT, T) - p0).max() < 1e-3
    repeat = 10 * 86164.0905 / 17  # s
    assert abs(T - repeat) < 5.0 and abs(repeat - (14 * 3600 + 4 * 60 + 45)) < 0.5


def test_galileo_visible_counts():
    """Over one ground-track repeat (10 sidereal days) at Algiers, sampled every 10 min: the 24-slot
    Galileo constellation keeps at least 4 satellites above a 10-deg mask (the reference
    constellation's design coverage), with a mean of 6-9 (ESA: six to eight visible from most
    places with the full constellation), and GPS + Galileo together about twice GPS's."""
    rx = np.array(earth.lla_to_ecef(*ALGIERS))
    both = MultiSource((nominal_gps(), nominal_galileo()))
    counts = []
    for t in np.arange(0.0, 10 * 86164.0905, 600.0):
        p = both.states(both.names, t)[0]
        _, el = geometry.az_el(ALGIERS, p)
        vis = np.degrees(el) >= 10.0
        counts.append((vis[24:].sum(), vis[:24].sum()))
    del rx
    n_e, n_g = np.array(counts).T
    assert n_e.min() >= 4 and 6.0 <= n_e.mean() <= 9.0, (n_e.min(), n_e.mean())
    assert 1.6 < (n_e + n_g).mean() / n_g.mean() < 2.4


def test_multisource_dispatches_and_names_unknown():
    g, e = nominal_gps(), nominal_galileo()
    m = MultiSource((g, e))
    p, v, _, _ = m.states(["E03", "G05"], np.array([100.0, 200.0]))
    assert np.array_equal(p[0], e.states(["E03"], 100.0)[0][0]) and np.array_equal(v[1], g.states(["G05"], 200.0)[1][0])
    with pytest.raises(ValueError, match="E30"):
        m.states(["E30"], 0.0)


def test_constellations_key_errors_name_the_key(tmp_path):
    from irsfusion.config import ConfigError
    from irsfusion.scenario import load_scenario

    text = (SCEN / "tight_mc.toml").read_text().replace('coupling = "tight"', 'coupling = "tight"\nconstellations = ["gps", "glonass"]')
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ConfigError, match="constellations"):
        load_scenario(f)


# ---- the ISB and RBE rows against finite differences -----------------------------------------


def _row_setup(extra_blocks):
    from irsfusion.attitude import euler_to_quat
    from irsfusion.measurements.gnss_tight import TightGnss

    lay = state.layout_from_blocks(state.NAV_ERROR + state.IMU_BIAS + (state.BARO, state.LEVER, state.CLK) +
                                   extra_blocks)
    src = MultiSource((nominal_gps(), nominal_galileo()))
    nav = np.array([*ALGIERS[:2], 3000.0, 120.0, 80.0, -3.0, *euler_to_quat(0.2, 0.05, 0.9)])
    p = src.states(src.names, 500.0)[0]
    _, el = geometry.az_el(tuple(nav[:3]), p)
    sats = [s for s, e in zip(src.names, el) if e > math.radians(10)]
    obs = pd.DataFrame({"t_s": 500.0, "sat": sats, "pr_m": 2.2e7, "prr_mps": 0.0, "cn0_dbhz": 45.0})
    tight = TightGnss(obs, src, gnss_raw.GnssConfig(constellations=("gps", "galileo")), lever_arm_b=(2.0, 0.5, -1.5))
    est = np.zeros(lay.n)
    est[lay.CLK] = (1500.0, 2.0)
    if lay.block("ISB") is not None:
        est[lay.block("ISB")] = 4.0
    if lay.RB is not None:
        est[lay.RB] = np.linspace(-2.0, 2.0, 32)
    if lay.block("RBE") is not None:
        est[lay.block("RBE")] = np.linspace(1.5, -1.5, 36)
    return tight, lay, nav, est, np.array([0.01, -0.02, 0.03, 0.0, 0.0, -0.098])


@pytest.mark.parametrize("model", ["phi", "psi"])
@pytest.mark.parametrize("blocks", [(gt.ISB,), (state.RB, gt.ISB, gt.RBE)])
def test_isb_rows_match_finite_differences(model, blocks):
    """H of the GPS + Galileo rows (navigation error, lever arm, clock, ISB, range biases) equals
    central differences of z through the package's error injection (the FD scheme of
    test_gnss_tight: psi as H_phi T; tolerance 1e-3 relative + 1e-6, the steps' linearization
    error); the ISB column is -1 on exactly the Galileo pseudoranges, 0 elsewhere (the Doppler
    rows see no ISB)."""
    tight, lay, nav, est, prev = _row_setup(blocks)
    code = errors.PHI if model == "phi" else errors.PSI
    li = lay.ints
    z0, H, _, rows = tight.predicted(nav, est, lay, 0, prev, 0.01)
    is_e = np.array([s[0] == "E" for s in tight.sat[rows]])
    assert is_e.sum() >= 4 and (~is_e).sum() >= 4
    if model == "psi":
        T = np.empty((lay.n, lay.n))
        errors.fill_T(T, nav[0], nav[2], nav[3], nav[4], nav[5], li, 1.0)
        H = H @ T
    assert_rows_match_central_differences(
        tight, nav, est, lay, prev, H, lambda x, dx: errors.inject_error(x, dx, code, li),
        [(lay.LEVER, 1e-2), (lay.CLK, (1.0, 1e-2)), (lay.block("ISB"), 1.0), (lay.RB, 1.0), (lay.block("RBE"), 1.0)])
    k = lay.block("ISB").start
    assert np.array_equal(H[:, 0, k], np.where(is_e, -1.0, 0.0)) and not H[:, 1, k].any()


def test_isb_state_in_G_and_Q_and_absent_for_gps_only():
    """The ISB and RBE are the gnss sensor's generic blocks (gnss_tight.tight_states, the AUX region
    after CLK, RB): their driving noises on their diagonals of G Qc G^T, nothing in F (random walks:
    F_aux = 0, errors.fill_aux), no row of F coupling them to the other states; a GPS-only tight
    setup has neither block (its layout, hence its outputs, unchanged)."""
    from irsfusion.gnss.clock import clock_preset
    from irsfusion.measurements.gnss_tight import tight_setup
    from irsfusion.navigator import filter_setup
    from irsfusion.pipeline import Specs, filter_config
    from irsfusion.scenario import load_scenario

    sc = load_scenario(SCEN / "tight_mc.toml")
    sp = Specs.from_scenario(sc)
    base = filter_setup(filter_config(sc), sp.filter_imu, None, sp.filter_baro)
    g = tight_setup(base, sc.gnss, clock_preset("tcxo"))
    ge = tight_setup(base, sc.gnss, clock_preset("tcxo"), systems=("G", "E"))
    assert g.layout.block("ISB") is None and g.layout.block("RBE") is None and g.aux_F is None
    lay = ge.layout
    k, e = lay.block("ISB").start, lay.block("RBE")
    assert lay.names()[lay.RB.stop:] == ("ISB",) + tuple(f"RBE_E{i:02d}" for i in range(1, 37))
    assert lay.n == g.layout.n + 1 + 36 and ge.p0[k, k] == sc.gnss.isb_sd_m**2
    assert ge.qc[lay.noise_block("ISB")][0] == sc.gnss.isb_rw_m_per_sqrt_s**2
    # noise_block against the registry's own W bookkeeping (registry._noise_slices, add_states' qc)
    from irsfusion.measurements.registry import _noise_slices

    ws = _noise_slices(lay)
    assert all(lay.noise_block(b.name) == ws[b.name] for b in lay.blocks if b.noise is not None)
    assert lay.noise_block("ISB").stop == lay.noise_block("RBE").start and lay.noise_block("RBE").stop == lay.n_noise
    li = lay.ints
    qc = np.arange(1.0, lay.n_noise + 1.0)
    Q = np.zeros((lay.n, lay.n))
    errors.fill_GQGt(Q, np.eye(3), qc, li)
    assert Q[k, k] == qc[lay.noise_block("ISB").start] and np.array_equal(np.diag(Q)[e], qc[lay.noise_block("RBE")])
    F = np.zeros((lay.n, lay.n))
    errors.fill_F(F, errors.PSI, 0.6, 100.0, 50.0, 10.0, 0.0, np.array([0.0, 0.0, -9.8]), np.eye(3), np.zeros(3), li,
                  ge.tau)
    errors.fill_aux(F, li, ge.kernel_aux_F)
    assert not F[k].any() and not F[:, k].any() and not F[e].any()


def test_two_system_fix_estimates_the_isb():
    """The least-squares fix of white-noise GPS + Galileo pseudoranges carrying an ISB of 7 m
    recovers it within 4 sigma of the fix's own covariance, and the position within 4 sigma."""
    from irsfusion.gnss.lsq_fix import epoch_fix
    from irsfusion.gnss.sky import transmit_states

    rng = np.random.default_rng(5)
    src = MultiSource((nominal_gps(), nominal_galileo()))
    rx = np.array(earth.lla_to_ecef(*ALGIERS))
    p = src.states(src.names, 900.0)[0]
    _, el = geometry.az_el(ALGIERS, p)
    sats = [s for s, e in zip(src.names, el) if e > math.radians(10)]
    cfg = gnss_raw.GnssConfig(sisre_sigma_m=0.0, galileo_sisre_sigma_m=0.0, iono_zenith_sigma_m=0.0,
                              tropo_zenith_sigma_m=0.0, multipath_sigma_m=0.0, code_sigma_m=0.5)
    pos, _, _, _ = transmit_states(src, sats, 900.0, rx)
    rho = geometry.sagnac_range(pos, rx)[0]
    is_e = np.array([s[0] == "E" for s in sats])
    cn0 = np.full(len(sats), 45.0)
    pr = rho + 1000.0 + 7.0 * is_e + 0.5 * rng.standard_normal(len(sats))
    f = epoch_fix(src, sats, 900.0, pr, np.zeros(len(sats)), cn0, cfg)
    sd = np.sqrt(np.diag(f["P_r"]))
    assert f["G"].shape[1] == 5 and abs(f["isb"] - 7.0) < 4 * sd[4]
    assert np.all(np.abs(f["r"] - rx) < 4 * sd[:3])


# ---- simulated flights -------------------------------------------------------------------------


def _short(galileo, duration=90.0):
    from irsfusion.config import load_toml
    from irsfusion.scenario import scenario_from_mapping

    data = load_toml(SCEN / "tight_mc.toml")
    data["segment"] = [{"kind": "hold", "duration_s": 10.0}, {"kind": "takeoff_roll", "duration_s": duration - 10.0,
                                                             "accel_mps2": 1.9, "transition_s": 3.0}]
    if galileo:
        data["gnss"] = {**data["gnss"], "constellations": ["gps", "galileo"]}
    return scenario_from_mapping(data, SCEN / "tight_mc.toml")


def test_galileo_keeps_the_gps_observations_and_carries_the_ggto():
    """With Galileo added, every GPS observation and the receiver clock equal the GPS-only run's
    (Galileo's draws follow GPS's on the stream), the IMU and baro draws too; the Galileo
    pseudoranges minus the error-free range and the receiver clock have the GGTO
    (ggto_m + ggto_drift_mps t) as their mean within 4 standard errors."""
    from irsfusion.simulate import simulate

    s1, s2 = simulate(_short(False, 40.0)), simulate(_short(True, 40.0))
    g2 = s2.gnss[s2.gnss.sat.str[0] == "G"].reset_index(drop=True)
    pd.testing.assert_frame_equal(s1.gnss, g2, check_exact=True)
    assert s1.gnss_clock.equals(s2.gnss_clock.drop(columns="isb_m"))
    assert np.array_equal(s1.imu.dtheta, s2.imu.dtheta) and s1.baro.equals(s2.baro)
    cfg = s2.scenario.gnss
    assert np.allclose(s2.gnss_clock.isb_m, cfg.ggto_m + cfg.ggto_drift_mps * s2.gnss_clock.t_s)
    e = s2.gnss[s2.gnss.sat.str[0] == "E"]
    assert e.sat.nunique() >= 5
    src = nominal_galileo()
    tr = s2.truth
    r_ant, _ = gnss_raw._antenna_ecef(tr, np.searchsorted(tr.t, e.t_s.to_numpy() - 1e-9), np.array(s2.scenario.gps.lever_arm_m))
    from irsfusion.gnss.sky import transmit_states

    clk = s2.gnss_clock.set_index("t_s")
    res = []
    for i, row in enumerate(e.itertuples()):
        rho = geometry.sagnac_range(transmit_states(src, [row.sat], row.t_s, r_ant[i])[0], r_ant[i])[0][0]
        res.append(row.pr_m - rho - clk.loc[row.t_s, "clock_bias_m"] - clk.loc[row.t_s, "isb_m"])
    res = np.array(res)
    # the per-satellite errors are correlated in time: the standard error over the satellites'
    # means, sigma of one pseudorange (<= 2 m with SISRE, iono, tropo, multipath, code) / sqrt(n_sats)
    sat_mean = pd.Series(res).groupby(e.sat.to_numpy()).mean()
    assert abs(sat_mean.mean()) < 4 * 2.0 / math.sqrt(len(sat_mean))


def test_isb_estimated_within_3_sigma_in_a_short_flight():
    """A 90-s tight GPS + Galileo run: the ISB estimate against the simulated GGTO within 3 of its
    sigma at every epoch after the first 10 s (a random walk tracking a constant plus a 1e-4 m/s
    drift); the GPS-only run of the same flight has no ISB state."""
    from irsfusion.measurements.gnss_tight import gnss_frames
    from irsfusion.pipeline import run_compare

    r = run_compare(_short(True), components=False)
    ep = gnss_frames(r.aided, r.sim)["gnss_epochs"]
    ep = ep[ep.t_s > ep.t_s.iloc[0] + 10.0]
    z = (ep.isb_m - ep.isb_true_m) / ep.sd_isb_m
    assert np.all(np.abs(z) < 3.0), z.abs().max()
    assert ep.sd_isb_m.iloc[-1] < 1.0  # resolved to better than a metre


# ---- multipath states --------------------------------------------------------------------------


@pytest.mark.parametrize("model", ["phi", "psi"])
def test_multipath_rows_match_finite_differences(model):
    """With multipath states (gnss_tight.MP, MPE) each pseudorange row reads its satellite's unit state
    scaled by the simulator's sigma_mp(E) = multipath_sigma_m exp(-E / el0): H = -sigma_mp(E_j)
    (central differences, as above), no Doppler entry, and R without the multipath variance."""
    tight, lay0, nav, est0, prev = _row_setup((state.RB, gt.ISB, gt.RBE))
    lay = state.layout_from_blocks(lay0.blocks + (gt.MP, gt.MPE))
    est = np.concatenate([est0, np.linspace(-1.0, 1.0, 68)])
    z, H, R, rows = tight.predicted(nav, est, lay, 0, prev, 0.01)
    z0, _, R0, _ = tight.predicted(nav, est0, lay0, 0, prev, 0.01)
    if model == "psi":
        T = np.empty((lay.n, lay.n))
        errors.fill_T(T, nav[0], nav[2], nav[3], nav[4], nav[5], lay.ints, 1.0)
        H = H @ T
    cols = np.r_[lay.block("MP").start:lay.block("MPE").stop]
    fd = np.zeros((len(rows), 2, len(cols)))
    for j, i in enumerate(cols):
        dx = np.zeros(lay.n)
        dx[i] = 1.0
        fd[:, :, j] = (tight.predicted(nav, est - dx, lay, 0, prev, 0.01)[0] -
                       tight.predicted(nav, est + dx, lay, 0, prev, 0.01)[0]) / 2.0
    assert np.allclose(H[:, :, cols], fd, rtol=0.0, atol=1e-7)  # round-off of 2e7-m ranges: ~4e-9 m
    el = np.arcsin(np.clip(H[:, 0, lay.POS.start + 2], -1.0, 1.0))  # -(d rho / d r)_down = sin E
    sig = tight.cfg.multipath_sigma_m * np.exp(-np.degrees(el) / tight.cfg.multipath_el0_deg)
    k = _mp_col(tight.sat[rows], lay)
    # rtol 1e-4: the elevation read back from the range Jacobian (which carries the Sagnac term,
    # rotating the line of sight by ~1e-6 rad) against the line of sight the row uses
    assert np.allclose(H[np.arange(len(rows)), 0, k], -sig, rtol=1e-4) and not H[:, 1, cols].any()
    assert np.allclose(R0[:, 0] - R[:, 0], sig**2, rtol=1e-4)
    assert np.allclose(z[:, 0] - z0[:, 0], sig * est[k], rtol=1e-4, atol=1e-7)


def _mp_col(sats, lay):
    from irsfusion.measurements.gnss_tight import gal_index, prn_index

    g, e = prn_index(sats), gal_index(sats)
    return np.where(g >= 0, lay.block("MP").start + g, lay.block("MPE").start + e)


def test_multipath_states_decay_in_F_and_are_stationary():
    """F = -1 / tau on the multipath states (their F_aux, errors.fill_aux) and G Qc G^T = 2 / tau
    (tight_setup's qc): the Van Loan
    step then keeps a unit-variance process at unit variance, P' = e^(-2 dt / tau) + (1 -
    e^(-2 dt / tau)) = 1 (Brown & Hwang 4th ed. Sec. 2.9)."""
    from irsfusion.gnss.clock import clock_preset
    from irsfusion.measurements.gnss_tight import tight_setup
    from irsfusion.navigator import filter_setup
    from irsfusion.pipeline import Specs, filter_config
    from irsfusion.scenario import load_scenario

    sc = load_scenario(SCEN / "tight_mc.toml")
    cfg = sc.gnss.__class__(**{**sc.gnss.__dict__, "multipath_states": True, "multipath_tau_s": 20.0})
    sp = Specs.from_scenario(sc)
    s = tight_setup(filter_setup(filter_config(sc), sp.filter_imu, None, sp.filter_baro), cfg, clock_preset("tcxo"))
    lay = s.layout
    m = lay.block("MP")
    assert m is not None and lay.block("MPE") is None
    assert np.allclose(s.qc[lay.noise_block("MP")], 0.1) and np.allclose(np.diag(s.p0)[m], 1.0)
    F = np.zeros((lay.n, lay.n))
    errors.fill_F(F, errors.PSI, 0.6, 100.0, 50.0, 10.0, 0.0, np.array([0.0, 0.0, -9.8]), np.eye(3), np.zeros(3),
                  lay.ints, s.tau)
    errors.fill_aux(F, lay.ints, s.kernel_aux_F)
    assert np.allclose(np.diag(F)[m], -0.05) and not F[m, :m.start].any()
    dt = 1.0
    a = math.exp(-dt / 20.0)
    assert math.isclose(a * a * 1.0 + 0.1 * 20.0 / 2.0 * (1 - a * a), 1.0)
