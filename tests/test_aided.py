"""GPS/baro-aided navigation: accuracy, consistency (NEES/NIS against chi-square bounds),
psi/phi equivalence, outages, outlier rejection and the baro-held vertical channel.
GIVEN a scenario and seed, WHEN free-inertial and aided runs see the same sensor data,
THEN the figures below hold."""

import dataclasses

import numpy as np
import pandas as pd
import pytest
from scipy.stats import chi2

from irsfusion import earth, metrics, trajectory
from irsfusion.columns import GPS_COLUMNS
from irsfusion.navigator import filter_setup, run_aided
from irsfusion.pipeline import aided_from_sim, run_compare, run_free_inertial
from irsfusion.scenario import load_scenario
from irsfusion.simulate import simulate


@pytest.fixture(scope="module")
def default_run():
    return run_compare(load_scenario(None), created="2026-01-01")


@pytest.fixture(scope="module")
def short():
    sc = load_scenario("short")
    return sc, trajectory.generate(sc.initial, sc.segments, sc.dt)


def _gps_fix_errors(sim):
    g = sim.gps
    idx = np.searchsorted(sim.truth.t, g.t_s.to_numpy() - 1e-9)
    dn, de, dd = earth.local_ned_offset(np.radians(g.lat_deg.to_numpy()), np.radians(g.lon_deg.to_numpy()),
                                        g.alt_m.to_numpy(), sim.truth.lat[idx], sim.truth.lon[idx], sim.truth.alt[idx])
    return np.hypot(dn, de), dd


def test_default_flight_accuracy(default_run):
    """Tactical IMU, GPS SPS (2.9 m per axis incl. its Gauss-Markov part) with velocity, baro:
    aided horizontal RMS below the GPS fixes' own horizontal RMS and >= 100x below free-inertial,
    vertical RMS at the baro/GPS level, attitude well below the free-inertial drift."""
    r = default_run
    s = r.summary
    hor_gps, ver_gps = _gps_fix_errors(r.sim)
    gps_hor_rms = float(np.sqrt(np.mean(hor_gps**2)))
    a, f = s["aided"], s["free"]
    assert a["horizontal_error_m"]["rms"] < gps_hor_rms
    assert a["horizontal_error_m"]["rms"] < np.sqrt(2) * r.sim.gps_spec.position_sigma_m()[0]
    assert f["horizontal_error_m"]["rms"] / a["horizontal_error_m"]["rms"] > 100
    assert a["vertical_error_m"]["rms"] < r.sim.gps_spec.position_sigma_m()[1]
    assert a["vertical_error_m"]["rms"] < float(np.sqrt(np.mean(ver_gps**2)))
    assert a["attitude_error_deg"]["rms"] < 0.2
    assert a["velocity_error_mps"]["rms"] < 0.3
    # filter health on the single run: position errors inside 3 sigma at the expected rate
    assert a["frac_within_3sigma"] > 0.99
    assert a["gps_rejected"] <= 3 and a["baro_rejected"] <= 10  # gate at p = 0.9999
    # NIS of each sensor near its dimension (chi-square mean)
    assert 2.0 < a["nis_gps_pos_mean"] < 4.0
    assert 0.7 < a["nis_baro_mean"] < 1.3


def test_outage_covariance_grows_error_bounded_and_reconverges(default_run):
    r = default_run
    ar = r.aided
    lay = ar.setup.layout
    start, dur = r.sim.scenario.gps.outages[0]
    t = ar.t
    k0, k1 = np.searchsorted(t, start), np.searchsorted(t, start + dur)
    sd_h = np.hypot(ar.sd[:, lay.POS.start], ar.sd[:, lay.POS.start + 1])
    assert sd_h[k1 - 1] > 5 * sd_h[k0]  # the covariance grows through the outage
    e = ar.err["pos"][k0:k1]
    sd = ar.sd[k0:k1, lay.POS]
    assert np.all(np.abs(e) <= 3 * sd)  # ... and keeps the error inside 3 sigma
    st = r.summary["outage_stats"][0]
    assert st["reconverge_s"] < 10.0  # back to twice the pre-outage level within seconds
    assert sd_h[k1 + 1000] < 2 * sd_h[k0]  # and the covariance with it (10 s later)


def test_psi_and_phi_give_the_same_answer(short):
    sc, truth = short
    sim = simulate(sc, truth=truth)
    res = {m: aided_from_sim(sim, dataclasses.replace(sc.filter, error_model=m)) for m in ("psi", "phi")}
    rp, rf = (res[m].summary["horizontal_error_m"]["rms"] for m in ("psi", "phi"))
    assert abs(rp - rf) / rf < 0.05
    # the two filters estimate the same navigation state: solutions agree far below the errors
    dn, de, dd = earth.local_ned_offset(res["psi"].nav[:, 0], res["psi"].nav[:, 1], res["psi"].nav[:, 2],
                                        res["phi"].nav[:, 0], res["phi"].nav[:, 1], res["phi"].nav[:, 2])
    assert np.abs(np.hypot(dn, de)).max() < 1e-3


def test_monte_carlo_consistency(short):
    """50 seeded runs of the 8-minute scenario, psi model: ANEES of the 9 navigation states (and
    of its position / velocity / attitude parts) inside the 95 % chi-square band
    [chi2(0.025, N n) / N, chi2(0.975, N n) / N] (Bar-Shalom et al. 2001, Sec. 5.4.2), most epochs
    inside the per-epoch band (epochs are correlated in time, so runs of outliers come together),
    position errors inside 3 sigma at the expected rate, gyro and accelerometer bias estimates
    within 3 sigma of truth at the end. The unmodelled 100-urad misalignment of the tactical
    spec is carried as an equivalent bias (imu_equivalent_noise in short.toml; measured ANEES 9.14,
    9.59 without it)."""
    sc, truth = short
    n_runs = 50
    nees, zb, inside = [], [], []
    for i in range(n_runs):
        sim = simulate(sc, seed=sc.seed + i, truth=truth)
        ar = aided_from_sim(sim, sc.filter)
        nees.append(ar.health[["nees", "nees_pos", "nees_vel", "nees_att"]].to_numpy())
        lay = ar.setup.layout
        zb.append(np.concatenate([(ar.est[-1, lay.BG] - sim.imu.gyro_bias_radps[-1]) / ar.sd[-1, lay.BG],
                                  (ar.est[-1, lay.BA] - sim.imu.accel_bias_mps2[-1]) / ar.sd[-1, lay.BA]]))
        inside.append(ar.summary["frac_within_3sigma"])
    anees = np.mean(nees, axis=0)  # (epochs, 4)
    lo9, hi9 = chi2.ppf([0.025, 0.975], 9 * n_runs) / n_runs
    lo3, hi3 = chi2.ppf([0.025, 0.975], 3 * n_runs) / n_runs
    assert lo9 < anees[:, 0].mean() < hi9
    for j in (1, 2, 3):
        assert lo3 < anees[:, j].mean() < hi3
    frac = np.mean((anees[:, 0] >= lo9) & (anees[:, 0] <= hi9))
    assert frac > 0.8
    assert np.mean(inside) > 0.99  # 99.7 % expected for a Gaussian
    zb = np.asarray(zb)
    assert np.mean(np.abs(zb) < 3) > 0.97
    assert 0.6 < np.sqrt(np.mean(zb**2)) < 1.3  # normalized bias errors ~ unit RMS


def test_single_epoch_outlier_is_rejected(short):
    sc, truth = short
    base = simulate(sc, truth=truth)
    bad_sc = sc.replace(gps=dataclasses.replace(sc.gps, outliers=((200.0, 100.0, 0.0, 0.0),)))
    bad = simulate(bad_sc, truth=truth)
    a = aided_from_sim(base, sc.filter)
    b = aided_from_sim(bad, sc.filter)
    inn = b.innovations
    row = inn[(inn.sensor == "gps_pos") & (np.abs(inn.t_s - 200.0) < 1e-6)]
    assert len(row) == 1 and row.accepted.iloc[0] == 0
    assert b.summary["gps_rejected"] == a.summary["gps_rejected"] + 1
    # the rejected fix (discarded whole, velocity too) has no influence: the solution equals,
    # to < 0.1 m, the one from the same data without that fix
    c_sim = base.replace(gps=base.gps[np.abs(base.gps.t_s - 200.0) > 1e-6])
    c = aided_from_sim(c_sim, sc.filter)
    dn, de, dd = earth.local_ned_offset(c.nav[:, 0], c.nav[:, 1], c.nav[:, 2], b.nav[:, 0], b.nav[:, 1], b.nav[:, 2])
    assert np.sqrt(dn**2 + de**2 + dd**2).max() < 0.1
    # and differs from the clean run only by the loss of one good fix (decimetres, not the 100 m)
    dn, de, dd = earth.local_ned_offset(a.nav[:, 0], a.nav[:, 1], a.nav[:, 2], b.nav[:, 0], b.nav[:, 1], b.nav[:, 2])
    assert np.sqrt(dn**2 + de**2 + dd**2).max() < 1.0


def test_baro_holds_vertical_channel_in_long_outage():
    """10-minute GPS outage: with the baro the vertical error stays at the baro level; without it
    the vertical channel diverges like the free-inertial one (cosh law, tau ~ 570 s)."""
    sc = load_scenario("long_outage")
    truth = trajectory.generate(sc.initial, sc.segments, sc.dt)
    start, dur = sc.gps.outages[0]
    assert dur >= 300
    k = (truth.t >= start) & (truth.t <= start + dur)
    with_baro = aided_from_sim(simulate(sc, truth=truth), sc.filter)
    sc_nb = sc.replace(baro=dataclasses.replace(sc.baro, enabled=False))
    sim_nb = simulate(sc_nb, truth=truth)
    no_baro = aided_from_sim(sim_nb, sc_nb.filter)
    v_with = np.abs(with_baro.err["pos"][k, 2])
    v_without = np.abs(no_baro.err["pos"][k, 2])
    h_with = np.hypot(with_baro.err["pos"][k, 0], with_baro.err["pos"][k, 1])
    assert v_with.max() < 10.0  # baro: a few metres
    assert h_with.max() > 5 * v_with.max()  # while the horizontal drifts
    assert v_without.max() > 5 * v_with.max()
    # the unaided vertical error grows over the outage (exponential instability)
    n = k.sum()
    assert v_without[-n // 10:].mean() > 3 * v_without[: n // 10].mean()
    free = run_free_inertial(sim_nb)
    assert np.abs(free.err["pos"][-1, 2]) > 100.0


@pytest.mark.parametrize("model, gps_states, lag_state", [("psi", False, False), ("phi", True, False),
                                                          ("psi", False, True)])
def test_aided_in_uneven_chunks_equals_single_call(model, gps_states, lag_state):
    """GIVEN the short flight (24 001 samples, GPS with velocity, baro, an outage) WHEN the aided
    filter runs in 5 uneven chunks (one of a single sample, boundaries on and off the covariance
    grid and the GPS epochs) carrying navigator.AidedState THEN nav, sd, est and the innovations
    equal the single call bit for bit (same operations in the same order: the covariance grid is
    global and only the last chunk propagates to its last sample; with the GPS time-tag lag
    state, its averaged specific force is carried in AidedState.acc)."""
    import pandas as pd

    from irsfusion import navigator

    sc = load_scenario("short")
    cfg = dataclasses.replace(sc.filter, error_model=model, gps_error_states=gps_states,
                              gps_time_offset_states=lag_state)
    sim = simulate(dataclasses.replace(sc, filter=cfg))
    setup = navigator.filter_setup(cfg, sim.imu_spec, sim.gps_spec, sim.baro_spec)
    assert (setup.layout.GPS is not None) == gps_states and (setup.layout.TOFF is not None) == lag_state
    t, th, dv, dt = sim.truth.t, sim.imu.dtheta, sim.imu.dv, sim.dt
    args = (setup, sim.gps, sim.baro, sc.gps.lever_arm_m, cfg.gps_velocity)
    whole = navigator.run_aided(t, th, dv, dt, sim.nav0(), *args)
    cuts = [0, 1, 7777, 12000, 12345, len(dt)]  # 12000: a GPS epoch on the covariance grid
    state = navigator.aided_start(t, th, dv, dt, sim.nav0(), setup)
    parts = []
    for a, b in zip(cuts, cuts[1:]):
        T = t[a:b + 1]
        out = navigator.run_aided_chunk(T, th[a:b], dv[a:b], dt[a:b], state, setup, navigator.measurements_in(sim.gps, T),
                                        navigator.measurements_in(sim.baro, T), *args[3:], final=b == len(dt))
        assert out[5].row0 == b
        parts.append(out)
        state = out[5]
    for i, name in enumerate(("nav", "sd", "est")):
        got = np.vstack([parts[0][i][:1]] + [p[i][1:] for p in parts])
        assert np.array_equal(got, whole[i]), name
    innov = pd.concat([p[3] for p in parts if len(p[3])], ignore_index=True)
    assert len(innov) == len(whole[3]) > 0 and set(innov.sensor) == {"gps_pos", "gps_vel", "baro"}
    pd.testing.assert_frame_equal(innov, whole[3], check_exact=True)
    nidx = np.concatenate([p[4][0] + a for p, a in zip(parts, cuts)])
    assert np.array_equal(nidx, whole[4][0])
    assert np.array_equal(np.concatenate([p[4][1] for p in parts]), whole[4][1])


def _fixes_with_noise(tr, sd, rng):
    """GPS position fixes at 1 Hz at the IMU position (no lever arm), noise N(0, sd) per fix and
    axis, with the sd columns a receiver would report."""
    from irsfusion.sensors.gps import ned_to_lla_offset

    tg = np.arange(1.0, tr.t[-1], 1.0)
    k = np.searchsorted(tr.t, tg - 1e-9)
    sd = sd(tg)
    dlat, dlon, dalt = ned_to_lla_offset(tr.lat[k], tr.alt[k], rng.standard_normal((len(tg), 3)) * sd)
    return pd.DataFrame({"t_s": tg, "lat_deg": np.degrees(tr.lat[k] + dlat), "lon_deg": np.degrees(tr.lon[k] + dlon),
                         "alt_m": tr.alt[k] + dalt, "sd_north_m": sd[:, 0], "sd_east_m": sd[:, 1], "sd_down_m": sd[:, 2]})


def test_per_fix_sd_weights_each_fix(short):
    """GIVEN fixes whose noise is 1/1/2 m except 150 s at ten times that (a receiver losing
    satellites), with sd columns saying so WHEN the filter weights each fix by its own sd THEN
    NIS over the run is inside its 95 % chi-square band (innovations of a consistent filter are
    white, so one run's mean NIS over m fixes has the chi2(3 m) / m band) with no rejection,
    in the noisy stretch too; the same fixes weighted by the spec's 1/2 m sigma give NIS far
    above it, lose fixes to the gate and a much larger error. Sd columns equal to the spec's
    sigmas give the spec run bit for bit."""
    sc, truth = short
    sim = simulate(sc, truth=truth)
    tr = sim.truth
    spec = dataclasses.replace(sim.gps_spec, sigma_h_m=1.0, sigma_v_m=2.0, gm_sigma_h_m=0.0, gm_sigma_v_m=0.0)
    setup = filter_setup(sc.filter, sim.imu_spec, spec, sim.baro_spec)
    assert (setup.gps_sigma_ne, setup.gps_sigma_d) == (1.0, 2.0) and setup.gps_state_var_ned == (0.0, 0.0, 0.0)
    noisy = (150.0, 300.0)
    fixes = _fixes_with_noise(tr, lambda t: np.where(((t >= noisy[0]) & (t < noisy[1]))[:, None], 10.0, 1.0)
                              * np.array([1.0, 1.0, 2.0]), np.random.default_rng(7))

    # the weighting alone, without the gate-health recovery (which resets a filter rejecting for
    # 5 s to GPS: measured below with it on)
    no_reset = dataclasses.replace(setup, cfg=dataclasses.replace(setup.cfg, reset=dataclasses.replace(
        setup.cfg.reset, enabled=False)))

    def run(g, su=no_reset):
        nav, _, _, inn, _ = run_aided(tr.t, sim.imu.dtheta, sim.imu.dv, sim.dt, sim.nav0(), su, g, sim.baro,
                                      (0.0, 0.0, 0.0), False)
        e = metrics.nav_errors(nav, tr.lat, tr.lon, tr.alt, tr.vel_n, tr.quat_nb)["pos"]
        return nav, inn[inn.sensor == "gps_pos"], np.sqrt(np.mean(e[:, 0] ** 2 + e[:, 1] ** 2))

    _, g_log, rms_log = run(fixes)
    _, g_spec, rms_spec = run(fixes[list(GPS_COLUMNS)])
    _, g_spec_r, rms_spec_r = run(fixes[list(GPS_COLUMNS)], setup)  # with the recovery: fewer lost, smaller error
    assert (g_spec_r.accepted == 0).sum() < (g_spec.accepted == 0).sum() and rms_spec_r < rms_spec
    print(f"spec-weighted: rejected {(g_spec.accepted == 0).sum()} / RMS {rms_spec:.3g} m without the recovery, "
          f"{(g_spec_r.accepted == 0).sum()} / {rms_spec_r:.3g} m with it; log-weighted RMS {rms_log:.3g} m")
    m = len(g_log)
    lo, hi = chi2.ppf([0.025, 0.975], 3 * m) / m
    assert lo < g_log.nis.mean() < hi and g_log.accepted.all()
    in_noisy = ((g_log.t_s >= noisy[0]) & (g_log.t_s < noisy[1])).to_numpy()
    k = int(in_noisy.sum())
    assert g_log.nis[in_noisy].mean() < chi2.ppf(0.995, 3 * k) / k
    assert g_spec.nis.mean() > 10 * hi and (g_spec.accepted == 0).sum() > 50
    assert rms_spec > 5 * rms_log
    # sd columns equal to the spec's sigmas: the spec's R exactly
    same = fixes.assign(sd_north_m=1.0, sd_east_m=1.0, sd_down_m=2.0)
    assert np.array_equal(run(same)[0], run(same[list(GPS_COLUMNS)])[0])


def test_per_fix_sd_with_gps_error_states(short):
    """With Gauss-Markov GPS states the sd columns are the fix's whole error: the white part is
    sd^2 - sigma_gm^2 (so sd columns equal to the spec's total sigma give the spec's white R bit for
    bit, up to the round-off of the square root), and an sd not above sigma_gm is refused."""
    sc, truth = short
    sim = simulate(sc, truth=truth)
    tr = sim.truth
    setup = filter_setup(dataclasses.replace(sc.filter, gps_error_states=True), sim.imu_spec, sim.gps_spec, sim.baro_spec)
    assert setup.layout.GPS is not None
    s_ne, s_d = sim.gps_spec.position_sigma_m(include_gm=True)
    g = sim.gps[list(GPS_COLUMNS)].assign(sd_north_m=s_ne, sd_east_m=s_ne, sd_down_m=s_d)
    args = (tr.t, sim.imu.dtheta, sim.imu.dv, sim.dt, sim.nav0(), setup)
    a = run_aided(*args, g, sim.baro)
    b = run_aided(*args, g[list(GPS_COLUMNS)], sim.baro)
    np.testing.assert_allclose(a[1], b[1], rtol=1e-9, atol=0)  # the filter sigmas
    g.loc[g.index[5], "sd_down_m"] = sim.gps_spec.gm_sigma_v_m
    with pytest.raises(ValueError, match="not above the Gauss-Markov sigma"):
        run_aided(*args, g, sim.baro)
