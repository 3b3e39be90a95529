"""Tightly coupled GNSS/INS (issue 28): the nominal constellation, the receiver clock, the
simulated raw observations, the pseudorange / pseudorange-rate rows against finite differences
(psi and phi error models), and the simulated flights: tight against loose with a full sky, the
partial-sky bound, and a Monte Carlo ANEES."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pandas as pd
import pytest

from _repo import repo_root
from _tight_fd import assert_rows_match_central_differences
from irsfusion import errors, state
from irsfusion.gnss import clock as gclock
from irsfusion.gnss import geometry
from irsfusion.gnss.constellation import GPS_A_M, GPS_INC_RAD, MU_GPS, OMEGA_IE, nominal_gps
from irsfusion.scenario import load_scenario
from irsfusion.sensors import gnss_raw

SCEN = repo_root() / "scenarios"
ALGIERS = (math.radians(36.7), math.radians(3.23), 100.0)


# ---- constellation ---------------------------------------------------------------------------


def _inertial_velocity(p, v):
    """Earth-fixed velocity to inertial (ECI axes coinciding at that instant): v + w_ie x r."""
    return v + np.cross([0.0, 0.0, OMEGA_IE], p)


def test_constellation_orbits():
    """24 satellites in six 55-deg planes on circular orbits of a = 26,559.7 km: |r| = a, the
    inertial speed sqrt(mu / a) (vis-viva for e = 0), the angular-momentum direction at 55 deg,
    the analytic earth-fixed velocity equal to central differences of the position."""
    c = nominal_gps()
    assert len(c.names) == 24 and len(set(c.names)) == 24
    p, v, cb, cd = c.states(c.names, 3600.0)
    assert np.allclose(np.linalg.norm(p, axis=1), GPS_A_M, rtol=1e-12)
    vi = _inertial_velocity(p, v)
    assert np.allclose(np.linalg.norm(vi, axis=1), math.sqrt(MU_GPS / GPS_A_M), rtol=1e-9)
    h = np.cross(p, vi)
    assert np.allclose(h[:, 2] / np.linalg.norm(h, axis=1), math.cos(GPS_INC_RAD), atol=1e-9)
    dt = 1e-2  # central differences: error ~ a n^3 dt^2 / 6 < 1e-6 m/s
    fd = (c.states(c.names, 3600.0 + dt)[0] - c.states(c.names, 3600.0 - dt)[0]) / (2 * dt)
    assert np.abs(fd - v).max() < 1e-5
    assert not cb.any() and not cd.any()  # the error-free (broadcast) source


def test_constellation_coverage():
    """The 24-slot constellation keeps at least 4 satellites above a 5-deg mask at a mid-latitude
    site over a whole sidereal day (the design condition of the SPS PS 2020 Sec. 3.2 coverage
    standard), and about 8 on average."""
    from irsfusion import earth

    c = nominal_gps()
    rx = np.array(earth.lla_to_ecef(*ALGIERS))
    counts = []
    for t in np.arange(0.0, 86164.0, 600.0):
        p = c.states(c.names, t)[0]
        _, el = geometry.az_el(ALGIERS, p)
        counts.append(int((el > math.radians(5.0)).sum()))
    assert min(counts) >= 4 and 6.0 < np.mean(counts) < 11.0
    del rx


def test_sisre_draws_and_unknown_satellite():
    c = nominal_gps().with_sisre(np.random.default_rng(1), 0.5, 0.001)
    _, _, cb, cd = c.states(["G01", "G24"], 100.0)
    assert np.all(np.abs(cb * geometry.C_LIGHT) < 5 * 0.5 + 5 * 0.001 * 100) and np.all(cd != 0)
    with pytest.raises(ValueError, match="G99"):
        c.states(["G99"], 0.0)


# ---- receiver clock --------------------------------------------------------------------------


def test_clock_process_noise_matches_simulation():
    """The simulated clock's one-step prediction residuals have the covariance Q of the two-state
    model (Brown & Hwang Sec. 9.3): each variance within the chi-square 99.9 % band of n samples."""
    from scipy.stats import chi2

    spec = gclock.clock_preset("tcxo")
    t = np.arange(0.0, 20001.0)
    b, d = gclock.simulate_clock(spec, t, np.random.default_rng(7))
    rb = b[1:] - b[:-1] - d[:-1] * 1.0
    rd = d[1:] - d[:-1]
    Q = gclock.clock_q(spec, 1.0)
    n = len(rb)
    lo, hi = chi2.ppf(0.0005, n) / n, chi2.ppf(0.9995, n) / n
    assert lo < np.mean(rb**2) / Q[0, 0] < hi
    assert lo < np.mean(rd**2) / Q[1, 1] < hi
    # S_f = c^2 h0 / 2, S_g = 2 pi^2 c^2 h-2 (Brown & Hwang Sec. 9.3)
    assert math.isclose(spec.s_f, geometry.C_LIGHT**2 * 2e-19 / 2) and math.isclose(
        spec.s_g, 2 * math.pi**2 * geometry.C_LIGHT**2 * 2e-20)
    assert gclock.clock_preset("ocxo").s_g < spec.s_g / 100
    with pytest.raises(ValueError, match="known: tcxo, ocxo"):
        gclock.clock_preset("rubidium")


# ---- raw observations ------------------------------------------------------------------------


def test_error_catalogue_models():
    """Klobuchar obliquity 1 + 16 (0.53 - E)^3 (IS-GPS-200 20.3.3.5.2.5): 1.0 - 1.5 % at zenith,
    ~3 at 5 deg; the DO-229 tropo mapping 1 / sin E at high elevation; code sigma scaled by
    10^(dC/N0 / 20) per dB-Hz."""
    assert math.isclose(gnss_raw.obliquity_klobuchar(math.pi / 2), 1 + 16 * 0.03**3)
    assert 2.9 < float(gnss_raw.obliquity_klobuchar(math.radians(5))) < 3.1
    assert math.isclose(float(gnss_raw.tropo_mapping(math.radians(60))), 1.001 / math.sqrt(0.002001 + 0.75))
    cfg = gnss_raw.GnssConfig(sisre_sigma_m=0, iono_zenith_sigma_m=0, tropo_zenith_sigma_m=0, multipath_sigma_m=0)
    s45, s35 = gnss_raw.pr_sigma(cfg, np.array([1.0, 1.0]), np.array([45.0, 35.0]))
    assert math.isclose(s45, 0.5) and math.isclose(s35 / s45, math.sqrt(10.0))


WHITE = {"sisre_sigma_m": 0.0, "iono_zenith_sigma_m": 0.0, "tropo_zenith_sigma_m": 0.0, "multipath_sigma_m": 0.0,
         "code_sigma_m": 1.0}  # a catalogue of white terms only


def _short_sim(extra_gnss=None, duration=60.0):
    from irsfusion.scenario import scenario_from_mapping
    from irsfusion.config import load_toml

    data = load_toml(SCEN / "tight_mc.toml")
    data["segment"] = [{"kind": "hold", "duration_s": 10.0}, {"kind": "takeoff_roll", "duration_s": duration - 10.0,
                                                             "accel_mps2": 1.9, "transition_s": 3.0}]
    if extra_gnss is not None:
        data["gnss"] = {**data["gnss"], **extra_gnss}
    return scenario_from_mapping(data, SCEN / "tight_mc.toml")


def test_observations_match_the_model_and_keep_other_streams():
    """White-error observations minus the Sagnac range (truth antenna, error-free satellites)
    minus the true clock are the code noise: mean ~ 0, sd ~ the catalogue's sigma within 10 %;
    the IMU and baro draws are those of the same scenario without [gnss] (own random stream)."""
    from irsfusion.simulate import simulate

    sc = _short_sim(WHITE)
    sim = simulate(sc)
    obs = sim.gnss
    assert list(obs.columns) == list(gnss_raw.OBS_COLUMNS) and (obs.el_deg >= sc.gnss.mask_deg).all()
    clk = sim.gnss_clock.set_index("t_s")
    src = nominal_gps()
    tr = sim.truth
    r_ant, _ = gnss_raw._antenna_ecef(tr, np.searchsorted(tr.t, obs.t_s.to_numpy() - 1e-9), np.array(sc.gps.lever_arm_m))
    from irsfusion.gnss.sky import transmit_states

    res = []
    for i, row in enumerate(obs.itertuples()):
        p = transmit_states(src, [row.sat], row.t_s, r_ant[i])[0]
        rho = geometry.sagnac_range(p, r_ant[i])[0][0]
        res.append((row.pr_m - rho - clk.loc[row.t_s, "clock_bias_m"]) /
                   float(gnss_raw.pr_sigma(sc.gnss, math.radians(row.el_deg), row.cn0_dbhz)))
    res = np.array(res)
    assert abs(res.mean()) < 4 / math.sqrt(len(res)) and 0.9 < res.std() < 1.1
    sc0 = sc.replace(gnss=None)
    sim0 = simulate(sc0)
    assert np.array_equal(sim0.imu.dtheta, sim.imu.dtheta) and sim0.baro.equals(sim.baro)


def test_tight_run_without_the_loose_fixes_is_the_same_run():
    """``loose_fixes = false`` (tight coupling): no gps table, the observations and the tight
    filter's every output equal to the run with the fixes (nothing in the filter reads them), and
    the epoch table's DOP columns empty."""
    from irsfusion import pipeline
    from irsfusion.measurements.gnss_tight import gnss_frames
    from irsfusion.simulate import simulate

    runs = []
    for fixes in (True, False):
        sc = _short_sim({"loose_fixes": fixes}, duration=30.0)
        sim = simulate(sc)
        runs.append((sim, pipeline.aided_from_sim(sim, pipeline.filter_config(sc, None))))
    (s1, a1), (s0, a0) = runs
    assert s0.gps is None and len(s1.gps) > 0
    assert s0.gnss.equals(s1.gnss) and np.array_equal(s0.imu.dtheta, s1.imu.dtheta)
    assert np.array_equal(a0.nav, a1.nav) and np.array_equal(a0.sd, a1.sd) and a0.innovations.equals(a1.innovations)
    e1, e0 = gnss_frames(a1, s1)["gnss_epochs"], gnss_frames(a0, s0)["gnss_epochs"]
    assert e1.pdop.notna().all() and e0.pdop.isna().all()
    assert e0.drop(columns=["pdop", "hdop"]).equals(e1.drop(columns=["pdop", "hdop"]))


def test_masks_and_losses():
    """Elevation mask, a blockage sector and a scripted loss (n highest kept)."""
    cfg = gnss_raw.GnssConfig(mask_deg=10.0, blockage=((0.0, 90.0, 60.0),), losses=((5.0, 10.0, 2),))
    az = np.array([45.0, 45.0, 200.0, 300.0, 100.0])
    el = np.array([30.0, 70.0, 5.0, 40.0, 50.0])
    assert gnss_raw._visible(cfg, 0.0, az, el).tolist() == [False, True, False, True, True]
    assert gnss_raw._visible(cfg, 7.0, az, el).tolist() == [False, True, False, False, True]
    with pytest.raises(ValueError, match="losses"):
        gnss_raw.GnssConfig(losses=((0.0, -1.0, 2),)).validate()


# ---- the tight rows against finite differences -------------------------------------------------


def _row_setup():
    from irsfusion.measurements.gnss_tight import TightGnss

    lay = state.layout_from_blocks(state.NAV_ERROR + state.IMU_BIAS + (state.BARO, state.LEVER, state.CLK))
    src = nominal_gps()
    from irsfusion import earth
    from irsfusion.attitude import euler_to_quat

    nav = np.array([*ALGIERS[:2], 3000.0, 120.0, 80.0, -3.0, *euler_to_quat(0.2, 0.05, 0.9)])
    rx = np.array(earth.lla_to_ecef(*nav[:3]))
    p = src.states(src.names, 500.0)[0]
    _, el = geometry.az_el(tuple(nav[:3]), p)
    sats = [s for s, e in zip(src.names, el) if e > math.radians(10)]
    obs = pd.DataFrame({"t_s": 500.0, "sat": sats, "pr_m": 2.2e7, "prr_mps": 0.0, "cn0_dbhz": 45.0})
    cfg = gnss_raw.GnssConfig()
    tight = TightGnss(obs, src, cfg, lever_arm_b=(2.0, 0.5, -1.5))
    est = np.zeros(lay.n)
    est[lay.CLK] = (1500.0, 2.0)
    prev = np.array([0.01, -0.02, 0.03, 0.0, 0.0, -0.098])  # last gyro increment over 0.01 s: a 1-3 rad/s rate
    del rx
    return tight, lay, nav, est, prev


def _assert_rows_match_central_differences(tight, nav, est, lay, prev, H, range_bias, inject):
    """The shared check (tests/_tight_fd.py) with the lever-arm, clock (1 m, 1 cm/s) and, with
    ``range_bias``, range-bias (1 m) steps."""
    sensor = [(lay.LEVER, 1e-2), (lay.CLK, (1.0, 1e-2))] + ([(lay.RB, 1.0)] if range_bias else [])
    assert_rows_match_central_differences(tight, nav, est, lay, prev, H, inject, sensor)


@pytest.mark.parametrize("model", ["phi", "psi"])
@pytest.mark.parametrize("range_bias", [False, True])
def test_pseudorange_rows_match_finite_differences(model, range_bias):
    """H of the pseudorange and pseudorange-rate rows (navigation error, lever-arm, clock and
    range-bias states) equals central differences of z through the package's error injection; for psi the
    phi rows mapped by T (H_psi = H_phi T, errors.fill_T). Tolerance: 1e-3 relative + 1e-6,
    the linearization error of the steps (1 m, 1 cm/s, 0.1 mrad, 1 cm, 1 m, 1 cm/s; a
    smaller attitude step meets the round-off of 2e7-m ranges, 4e-9 m / step)."""
    tight, lay, nav, est, prev = _row_setup()
    if range_bias:
        lay = state.layout_from_blocks(lay.blocks + (state.RB,))
        est = np.concatenate([est, np.linspace(-2.0, 2.0, 32)])
    code = errors.PHI if model == "phi" else errors.PSI
    li = lay.ints
    z0, H, _, _ = tight.predicted(nav, est, lay, 0, prev, 0.01)
    if model == "psi":
        T = np.empty((lay.n, lay.n))
        errors.fill_T(T, nav[0], nav[2], nav[3], nav[4], nav[5], li, 1.0)
        H = H @ T
    _assert_rows_match_central_differences(tight, nav, est, lay, prev, H, range_bias,
                                           lambda x, dx: errors.inject_error(x, dx, code, li))
    assert np.allclose(H[:, 0, lay.CLK.start], -1) and np.allclose(H[:, 1, lay.CLK.start + 1], -1)
    assert len(z0) >= 5


@pytest.mark.parametrize("alpha_deg", [0.0, 50.0, -140.0])
@pytest.mark.parametrize("range_bias", [False, True])
def test_wander_pseudorange_rows_match_finite_differences(alpha_deg, range_bias):
    """The rows in the wander-azimuth frame (measurements.gnss_tight, _antenna_wander): z equals
    the NED z at any wander angle (the same antenna in ECEF: within 1e-6 m, the round-off of the
    two frames' 2e7-m ranges), and H, in the wander filter's psi errors, equals central differences
    of z through the wander error injection (wander_errors.inject_error); tolerance as the NED test."""
    from irsfusion import wander, wander_errors

    tight, lay, nav, est, prev = _row_setup()
    if range_bias:
        lay = state.layout_from_blocks(lay.blocks + (state.RB,))
        est = np.concatenate([est, np.linspace(-2.0, 2.0, 32)])
    w = wander.from_ned(nav, math.radians(alpha_deg))
    prev_w = prev.copy()  # body-frame increments: the same in both frames
    zn = tight.predicted(nav, est, lay, 0, prev, 0.01)[0]
    z0, H, _, _ = tight.predicted(w, est, lay, 0, prev_w, 0.01)
    assert np.abs(z0 - zn).max() < 1e-6
    _assert_rows_match_central_differences(tight, w, est, lay, prev_w, H, range_bias,
                                           lambda x, dx: wander_errors.inject_error(x, dx, lay.ints))
    # the NED psi rows (H_phi T) turned into wander axes: the same rows to first order
    zT, Hn, _, _ = tight.predicted(nav, est, lay, 0, prev, 0.01)
    T = np.empty((lay.n, lay.n))
    errors.fill_T(T, nav[0], nav[2], nav[3], nav[4], nav[5], lay.ints, 1.0)
    Hn = Hn @ T
    a = math.radians(alpha_deg)
    rz = np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0], [0.0, 0.0, 1.0]])
    for blk in (lay.POS, lay.VEL, lay.ATT):
        np.testing.assert_allclose(H[:, :, blk], Hn[:, :, blk] @ rz.T, atol=2e-6, rtol=1e-5)
    np.testing.assert_allclose(H[:, :, lay.ATT.stop:], Hn[:, :, lay.ATT.stop:], atol=1e-9)


def test_tight_filter_wander_agrees_with_ned():
    """The tight filter (clock and range-bias states, per-satellite gate) on the 60-s flight of
    tight_mc in the NED and the wander-azimuth frame from the same initial error: the same
    satellite blocks accepted and the solutions within the issue-30 bounds on every sample
    (< 1 mm, < 1e-8 rad; tests/test_wander_features.py), the clock estimates within 1 mm."""
    from _frame_pair import ned_and_wander
    from _navdiff import att_diff, pos_diff

    out = ned_and_wander(_short_sim({"range_bias_states": True}))
    a, b = out["ned"], out["wander"]
    ga, gb = (r.innovations[r.innovations.sensor.astype(str).str.startswith("gnss_")] for r in (a, b))
    assert len(ga) > 300 and (ga.accepted.to_numpy() == gb.accepted.to_numpy()).all()
    assert pos_diff(a.nav, b.nav).max() < 1e-3
    assert att_diff(a.nav, b.nav).max() < 1e-8
    c = a.setup.layout.CLK
    assert np.abs(a.est[:, c] - b.est[:, c]).max() < 1e-3


def test_clock_states_in_F_and_Q():
    """F[b, d] = 1 and the clock's driving noise in G Qc G^T (errors.fill_sensor_blocks,
    fill_GQGt), in both error models; no CLK, no entries (existing layouts unchanged)."""
    lay = state.layout_from_blocks(state.NAV_ERROR + state.IMU_BIAS + (state.BARO, state.CLK))
    li, tau = lay.ints, state.Taus(*([math.inf] * 6))
    qc = np.arange(1.0, lay.n_noise + 1.0)
    for code in (errors.PSI, errors.PHI):
        F = np.zeros((lay.n, lay.n))
        errors.fill_F(F, code, 0.6, 100.0, 50.0, 10.0, 0.0, np.array([0.0, 0.0, -9.8]), np.eye(3), np.zeros(3), li, tau)
        c = lay.CLK.start
        assert F[c, c + 1] == 1.0 and F[c, c] == 0.0 and F[c + 1, c + 1] == 0.0 and not F[c:c + 2, :c].any()
    Q = np.zeros((lay.n, lay.n))
    errors.fill_GQGt(Q, np.eye(3), qc, li)
    assert Q[c, c] == qc[lay.W_CLK.start] and Q[c + 1, c + 1] == qc[lay.W_CLK.start + 1]
    assert state.make_layout(False).ints.CLK == -1


# ---- simulated flights -----------------------------------------------------------------------


def _run(sc, coupling=None, seed=None):
    from irsfusion.pipeline import run_compare

    if coupling is not None:
        sc = sc.replace(gnss=dataclasses.replace(sc.gnss, coupling=coupling))
    return run_compare(sc, seed=seed, components=False)


def test_tight_and_loose_agree_with_a_full_sky():
    """Same flights and signals (the default catalogue: SISRE, iono, tropo, multipath), 4 seeds of
    a 120-s departure: the tight filter with the same white treatment of every error as the loose
    filter's least-squares fixes (range_bias_states = false) within 10 % of the loose one in
    horizontal RMS (the RMS over the seeds), and with range-bias states not worse than 10 %
    above it; every satellite block accepted at the gate's rate, the clock tracked."""
    sc = _short_sim(duration=120.0)
    h = {}
    for name, kw in (("white", dict(coupling="tight", range_bias_states=False)), ("rb", dict(coupling="tight")),
                     ("loose", dict(coupling="loose"))):
        s = sc.replace(gnss=dataclasses.replace(sc.gnss, **kw))
        runs = [_run(s, seed=sc.seed + i) for i in range(4)]
        h[name] = math.sqrt(np.mean([r.aided.summary["horizontal_error_m"]["rms"] ** 2 for r in runs]))
        if name == "rb":
            ti = runs[0]
    assert abs(h["white"] / h["loose"] - 1.0) < 0.10 and h["rb"] < 1.10 * h["loose"], h
    g = ti.summary["gnss"]
    assert g["sat_blocks_accepted"] > 500 and g["sat_blocks_rejected"] <= 0.01 * g["sat_blocks_accepted"] + 2
    assert g["clock_bias_error_rms_m"] < 5.0 and g["clock_drift_error_rms_mps"] < 0.2
    from irsfusion.pipeline import compare_frames
    from irsfusion.summaries import json_ready, validate

    frames = compare_frames(ti)
    iv = frames["innovations"]
    gi = iv[iv.sensor == "gnss"]
    assert gi[["innov_gnss_0", "innov_gnss_1"]].notna().all().all() and len(gi) == len(
        ti.aided.innovations[ti.aided.innovations.sensor.str.startswith("gnss_")])
    assert not any(c.startswith("innov_gnss_G") for c in iv.columns) and set(gi.sat) <= set(nominal_gps().names)
    a = ti.summary["aided"]
    assert a["gnss_accepted"] == ti.summary["gnss"]["sat_blocks_accepted"] and "nis_gnss_mean" in a
    ep = frames["gnss_epochs"]
    assert (ep.n_used <= ep.n_sats_tracked).all() and ep.pdop.notna().all()
    assert frames["gnss_obs"].groupby("t_s").size().min() >= 4
    validate(json_ready(ti.summary))  # compare.schema.json: the "gnss" block
    inn = ti.aided.innovations
    assert set(inn.sensor[inn.sensor.str.startswith("gnss_")]) <= {f"gnss_{s}" for s in nominal_gps().names}


def test_gnss_table_errors_name_the_key(tmp_path):
    from irsfusion.config import ConfigError, load_toml
    from irsfusion.scenario import scenario_from_mapping

    data = load_toml(SCEN / "tight_mc.toml")
    for bad, match in (({"coupling": "medium"}, "coupling"), ({"clock": "quartz"}, "clock"),
                       ({"mask_deg": 95.0}, "mask_deg"), ({"sisre_m": 1.0}, "sisre_m"),
                       ({"coupling": "loose", "loose_fixes": False}, "loose_fixes")):
        with pytest.raises(ConfigError, match=match):
            scenario_from_mapping({**data, "gnss": {**data["gnss"], **bad}}, tmp_path / "x.toml")


def test_partial_sky_bound():
    """partial_sky.toml: with 3 then 2 satellites (340-520 s) the tight horizontal error stays
    below the geometric bound B = max 3-satellite snapshot radius (99 %, gnss.bounds) + the INS's
    99 % coast over the 60 s of 2 satellites (the loose filter's own covariance growth, INS and
    baro only); the loose run has no fix there and its error exceeds B (free-inertial drift)."""
    from irsfusion.gnss.bounds import partial_sky_bound
    from irsfusion.gnss.clock import clock_preset

    sc = load_scenario(SCEN / "partial_sky.toml")
    ti, lo = _run(sc, "tight"), _run(sc, "loose")
    sb = math.sqrt(ti.sim.specs.baro.variance_m2(include_gm=True))
    tb, bd = partial_sky_bound(ti.sim.gnss, nominal_gps(), sc.gnss, clock_preset(sc.gnss.clock), sb, ti.sim.truth)
    b3 = bd[(tb >= 340) & (tb < 460)].max()
    t = lo.aided.t
    k0, k1 = np.searchsorted(t, [340.0, 400.0])
    sd = lo.aided.sd
    coast = 3.035 * (math.hypot(sd[k1, 0], sd[k1, 1]) - math.hypot(sd[k0, 0], sd[k0, 1]))
    B = b3 + coast
    w = (t >= 340) & (t < 520)
    h_t = np.hypot(*ti.aided.err["pos"][w, :2].T)
    h_l = np.hypot(*lo.aided.err["pos"][w, :2].T)
    assert h_t.max() < B < h_l.max(), (h_t.max(), b3, coast, h_l.max())
    g = ti.summary["gnss"]  # the gate rejects about 1 - gate_probability of consistent blocks
    assert g["sats_tracked_min"] == 2 and g["sat_blocks_rejected"] <= 0.01 * g["sat_blocks_accepted"]


def test_monte_carlo_anees_in_band():
    """20 runs of a 60-s tight flight (the default catalogue, range-bias states): the ANEES (9
    navigation states) over the runs,
    averaged over the epochs, inside the 95 % chi-square band of a mean of 20 NEES values
    (evaluation.chi2_mean_band), and at least 85 % of the epochs inside it."""
    from irsfusion.evaluation import chi2_mean_band

    sc = _short_sim(duration=60.0)
    nees = np.array([_run(sc, seed=sc.seed + i).aided.health["nees"].to_numpy() for i in range(20)])
    anees = nees.mean(axis=0)
    lo, hi = chi2_mean_band(9 * 20, 20)
    assert lo < anees.mean() < hi, (anees.mean(), lo, hi)
    assert np.mean((anees > lo) & (anees < hi)) >= 0.85


def test_airframe_mask_in_a_banked_turn():
    """body_mask_deg hides the satellites below that elevation above the airframe's x-y plane:
    in tight_mc's 25-deg bank turn (220-280 s) a 15-deg airframe mask removes satellites that the
    10-deg earth mask keeps, on the low-wing... high-wing side only: each removed one is below
    15 deg in body axes while above 10 deg in local level; before the takeoff (level, pitch
    1.9 deg) it removes none of those above 17 deg."""
    from irsfusion.simulate import simulate

    sc = load_scenario(SCEN / "tight_mc.toml")
    a = simulate(sc).gnss
    b = simulate(sc.replace(gnss=dataclasses.replace(sc.gnss, body_mask_deg=15.0))).gnss
    key = ["t_s", "sat"]
    gone = a.merge(b[key], on=key, how="left", indicator=True)
    gone = gone[gone["_merge"] == "left_only"]
    turn = gone[(gone.t_s >= 225) & (gone.t_s < 280)]
    assert len(turn) > 0 and (gone.el_deg >= 10).all()
    hold = gone[gone.t_s < 30]
    assert (hold.el_deg < 17.0).all()
    assert len(b) < len(a) and set(map(tuple, b[key].to_numpy())) <= set(map(tuple, a[key].to_numpy()))


@pytest.mark.parametrize("frame", ["ned", "wander"])
def test_psi_and_phi_tight_filters_agree(frame):
    """The tight filter in the psi and the phi error model (NED: the rows written for phi, mapped
    by T for psi; wander: the rows written for psi, mapped by T^-1 for phi) on the same 60-s
    flight: the same solution to well below its error (horizontal RMS within 1 %, mean NEES
    within 2 %), as the package's two models agree with loose GPS."""
    from irsfusion.pipeline import run_compare

    sc = _short_sim()
    sc = sc.replace(nav=dataclasses.replace(sc.nav, frame=frame))
    a = {em: run_compare(sc, error_model=em, components=False).aided.summary for em in ("psi", "phi")}
    h = [a[em]["horizontal_error_m"]["rms"] for em in ("psi", "phi")]
    n = [a[em]["nees_mean"] for em in ("psi", "phi")]
    assert abs(h[0] / h[1] - 1) < 0.01 and abs(n[0] / n[1] - 1) < 0.02, (h, n)


# ---- YUMA almanac --------------------------------------------------------------------------


def test_almanac_orbits_equal_the_closed_form_circular_ones():
    """The nominal constellation written as a YUMA almanac (e = 0, t_oa = 0) and propagated by the
    IS-GPS-200 user algorithm (gnss.ephemeris.kepler_states, an independent implementation) gives
    the closed-form circular orbits of gnss.constellation: positions to 1e-6 m, velocities to
    1e-9 m/s over a day."""
    from irsfusion.gnss.almanac import parse_yuma, yuma_text
    from irsfusion.gnss.ephemeris import BroadcastEphemerides

    c = nominal_gps()
    src = BroadcastEphemerides(parse_yuma(yuma_text(c)))
    assert src.satellites == c.names
    for t in (0.0, 3600.0, 86400.0):
        p1, v1, _, _ = c.states(c.names, t)
        p2, v2, b, d = src.states(list(c.names), t)
        assert np.abs(p1 - p2).max() < 1e-6 and np.abs(v1 - v2).max() < 1e-9 and not b.any() and not d.any()


def test_almanac_errors_and_a_scenario_on_an_almanac(tmp_path):
    from irsfusion.config import ConfigError, load_toml
    from irsfusion.gnss.almanac import parse_yuma, yuma_text
    from irsfusion.scenario import scenario_from_mapping
    from irsfusion.simulate import simulate

    text = yuma_text(nominal_gps().without([f"G{i:02d}" for i in range(13, 25)]))  # 12 satellites
    with pytest.raises(ValueError, match="record 2: 'Eccentricity'"):
        parse_yuma(text.replace("Eccentricity:               0.0000000000E+000", "Eccentricity: x", 2)
                   .replace("Eccentricity: x", "Eccentricity:               0.0000000000E+000", 1))
    with pytest.raises(ValueError, match="missing 'week'"):
        parse_yuma("\n".join(line for line in text.splitlines() if not line.startswith("week")))
    (tmp_path / "sky.alm").write_text(text)
    data = load_toml(SCEN / "tight_mc.toml")
    data["segment"] = data["segment"][:1]
    sc = scenario_from_mapping({**data, "gnss": {**data["gnss"], "almanac": "sky.alm"}}, tmp_path / "sc.toml")
    sim = simulate(sc)
    assert set(sim.gnss.sat) <= {f"G{i:02d}" for i in range(1, 13)} and len(sim.gnss)
    sc2 = scenario_from_mapping({**data, "gnss": {**data["gnss"], "almanac": "none.alm"}}, tmp_path / "sc.toml")
    with pytest.raises(ConfigError, match="none.alm"):
        simulate(sc2)


def test_report_has_the_gnss_page(tmp_path):
    """A compare run with [gnss] written out: the report gains the GNSS page (sky plot, satellites
    in view, per-satellite NIS), and loads innovations.csv's one 'gnss' sensor."""
    from irsfusion.pipeline import write_compare
    from irsfusion.report.build import build_figures
    from irsfusion.report.data import load_run

    from irsfusion.pipeline import run_compare

    res = run_compare(_short_sim(duration=40.0))
    write_compare(res, tmp_path / "out")
    figs = build_figures(load_run(tmp_path / "out"))
    titles = [f.irs_title for f in figs]
    assert any(t.startswith("GNSS: sky") for t in titles), titles
    gpage = next(f for f in figs if f.irs_title.startswith("GNSS: sky"))
    assert any("satellites inside the band" in ax.get_title(loc="left") for ax in gpage.axes)


def test_range_bias_rows_gps_only():
    """With range-bias states a GPS satellite's pseudorange row reads its own state (-1) and its R
    only the fast errors; a Galileo satellite has no state and its slow errors in R."""
    from irsfusion.measurements.gnss_tight import prn_index

    assert prn_index(["G01", "E11", "G32"]).tolist() == [0, -1, 31]
    with pytest.raises(ValueError, match="G33"):
        prn_index(["G33"])
    tight, lay0, nav, est0, prev = _row_setup()
    lay = state.layout_from_blocks(lay0.blocks + (state.RB,))
    est = np.concatenate([est0, np.zeros(32)])
    est[lay.RB.start + prn_index(tight.sat[:1])[0]] = 3.0
    z, H, R, rows = tight.predicted(nav, est, lay, 0, prev, 0.01)
    z0, _, R0, _ = tight.predicted(nav, est0, lay0, 0, prev, 0.01)
    k = prn_index(tight.sat[rows])
    assert np.allclose(H[np.arange(len(rows)), 0, lay.RB.start + k], -1.0)
    assert math.isclose(z[0, 0] - z0[0, 0], 3.0) and np.allclose(z[1:], z0[1:])
    assert np.all(R[:, 0] < R0[:, 0])
