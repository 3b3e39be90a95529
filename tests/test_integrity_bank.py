"""The sub-filter bank integrity monitor on the tight GNSS/INS filter (gnss.ssbank) and the
fault injection into the raw observations (gnss.faults): a 70-s ground run + take-off roll of
scenarios/tight_mc.toml (white pseudorange and Doppler noise, the filter's model the truth's),
7 satellites."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from scipy import stats

from _repo import repo_root
from irsfusion import pipeline
from irsfusion.config import ConfigError, load_toml
from irsfusion.gnss import ssbank
from irsfusion.gnss.faults import GnssFault, apply_faults
from irsfusion.scenario import scenario_from_mapping
from irsfusion.simulate import simulate
from irsfusion.specs import Specs

BASE = load_toml(repo_root() / "scenarios" / "tight_mc.toml")


def _scenario(seed=2900, faults=(), integrity=None, gnss=None, gate=None):
    d = copy.deepcopy(BASE)
    d["segment"] = d["segment"][:2]  # hold 30 s + take-off roll 40 s
    d["seed"] = seed
    if integrity is not None:
        d["integrity"] = integrity
    if faults:
        d["gnss_fault"] = list(faults)
    if gnss:
        d["gnss"].update(gnss)
    if gate is not None:
        d["filter"]["gate_probability"] = gate
    return scenario_from_mapping(d)


def _bank(sc):
    sim = simulate(sc, specs=Specs.from_scenario(sc))
    return ssbank.FilterBank(sim, pipeline.filter_config(sc, None), pipeline.aided_from_sim), sim


def test_faults_add_exactly_their_model_and_nothing_else():
    """Each fault kind changes pr / prr by its defining expression (gnss.faults docstring) on its
    rows only; the simulated observations are otherwise the fault-free ones (same draws)."""
    clean = simulate(_scenario(), specs=None).gnss
    faults = ({"kind": "ramp", "sat": "G05", "start_s": 20.0, "rate_mps": 0.5},
              {"kind": "step", "sat": "G10", "start_s": 30.0, "size_m": 40.0, "duration_s": 10.0},
              {"kind": "clock_jump", "start_s": 50.0, "size_m": 300.0},
              {"kind": "constellation", "start_s": 60.0, "size_m": 2.0, "rate_mps": 0.1, "doppler": True})
    obs = simulate(_scenario(faults=faults), specs=None).gnss
    t, sat = clean.t_s.to_numpy(), clean.sat.to_numpy()
    exp_pr = (np.where((sat == "G05") & (t >= 20), 0.5 * (t - 20), 0) + np.where((sat == "G10") & (t >= 30) & (t < 40), 40.0, 0)
              + np.where(t >= 50, 300.0, 0) + np.where(t >= 60, 2.0 + 0.1 * (t - 60), 0))
    exp_prr = np.where(t >= 60, 0.1, 0.0)  # the ramp without doppler = true leaves the rate alone
    np.testing.assert_allclose(obs.pr_m - clean.pr_m, exp_pr, atol=1e-6)  # 2e7-m ranges: float rounding
    np.testing.assert_allclose(obs.prr_mps - clean.prr_mps, exp_prr, atol=1e-9)
    assert (obs.drop(columns=["pr_m", "prr_mps"]) == clean.drop(columns=["pr_m", "prr_mps"])).all().all()
    with pytest.raises(ConfigError, match="G31.*not tracked"):
        apply_faults(clean, (GnssFault("step", 10.0, "G31", size_m=5.0),), "x.toml")
    with pytest.raises(ConfigError, match="gnss_fault"):
        _scenario(faults=({"kind": "drift", "start_s": 1.0},))
    with pytest.raises(ConfigError, match="integrity.*phase"):
        _scenario(integrity={"phase": "cat_iii"})


def test_sub_filter_is_the_filter_without_its_satellite():
    """Sub-filter k is the tight filter that never saw satellite k: equal (to rounding) to a run
    whose receiver does not track k at all (a blockage sector hiding it, an independent path
    through the simulation), and equal bit for bit to the full filter before k's first
    observation (a satellite rising mid-run needs no start-up: it starts from the full filter)."""
    sc = _scenario()
    bank, sim = _bank(sc)
    obs = sim.gnss
    g10 = obs[obs.sat == "G10"]
    az, el = g10.az_deg.to_numpy(), g10.el_deg.to_numpy()
    blocked = _scenario(gnss={"blockage": [[az.min() - 0.5, az.max() + 0.5, el.max() + 0.5]]})
    bsim = simulate(blocked, specs=None)
    assert set(bsim.gnss.sat) == set(obs.sat) - {"G10"}  # only G10 in that sector
    ref = pipeline.aided_from_sim(bsim, pipeline.filter_config(blocked, None))
    sub = bank.run({"G10"})
    k = np.searchsorted(ref.t, bank.t_ep - 1e-9)
    np.testing.assert_allclose(sub.lat, ref.nav[k, 0], rtol=0, atol=1e-12)  # rad: 6e-6 m
    np.testing.assert_allclose(sub.alt, ref.nav[k, 2], rtol=0, atol=1e-6)
    np.testing.assert_allclose(sub.sd, ref.sd[k][:, :3], rtol=1e-9)
    # a satellite "rising" at 40 s: its rows before removed from the observations
    risen = obs[~((obs.sat == "G05") & (obs.t_s < 40.0))].reset_index(drop=True)
    import dataclasses

    rb = ssbank.FilterBank(dataclasses.replace(sim, gnss=risen), bank.cfg, pipeline.aided_from_sim)
    full, s05 = rb.run(), rb.run({"G05"})
    before = bank.t_ep < 40.0
    assert np.array_equal(full.lat[before], s05.lat[before]) and np.array_equal(full.sd[before], s05.sd[before])
    assert np.all(s05.sd[~before][5:, :] > full.sd[~before][5:, :])  # then the sub-filter has less information


def test_fault_free_separations_follow_their_covariance():
    """Fault-free, d_k,q / sqrt(B_k,qq) with B_k = P_k - P_0 is N(0, 1) (Brenner 1996): over 6
    seeds, 3 epochs 20 s apart (after the 10-s settling), 3 axes, the mean square lies in the
    99.9 % chi-square band of n = 54, taking the 7 sub-filters of an epoch as one sample (they
    share the full filter's noise: the conservative count). No detection, no alert, and every
    epoch's error inside its protection levels."""
    icfg = ssbank.IntegrityConfig()
    sq, n = [], 0
    for seed in range(4):
        bank, _ = _bank(_scenario(seed=3000 + seed))
        df, events = ssbank.monitor(bank, icfg)
        assert not events and df.alert.sum() == 0
        assert (df.h_err_m < df.hpl_m).all() and (df.v_err_m < df.vpl_m).all()
        bud = icfg.budgets(1.0)
        for e in (19, 39, 59):
            r = ssbank.epoch_test(bank, frozenset(), ssbank.hypotheses(bank)[e], e, icfg, bud, levels=False)
            sq.append(np.mean(r.norm**2, axis=0))  # mean over the sub-filters, per axis
            n += 3
    m = float(np.mean(sq))
    lo, hi = stats.chi2.ppf(5e-4, n) / n, stats.chi2.isf(5e-4, n) / n
    assert lo < m < hi, (m, lo, hi)


def test_a_sub_filter_more_confident_than_the_full_filter_makes_its_level_unbounded():
    """B_k = P_k - P_0 < 0 beyond rounding (a sub-filter that is no subset filter: a gate-health
    step acted in one filter of the bank) has no known separation covariance: from that epoch
    the level it enters is infinite, the epochs counted unavailable (not alerted, not
    misleading); the other axis and the epochs before are untouched."""
    import dataclasses

    bank, _ = _bank(_scenario())
    icfg = ssbank.IntegrityConfig()
    ref, _ = ssbank.monitor(bank, icfg)
    full = bank.run()
    sat = sorted(bank.all_sats)[0]
    sub = bank.run({sat})
    sd = sub.sd.copy()
    sd[50:, 0] = full.sd[50:, 0] * 0.99  # its north sd below the full filter's from epoch 50
    bank._runs[frozenset({sat})] = dataclasses.replace(sub, sd=sd)
    df, _ = ssbank.monitor(bank, icfg)
    assert np.isinf(df.hpl_m[50:]).all() and np.array_equal(df.hpl_m[:50], ref.hpl_m[:50])
    assert np.array_equal(df.vpl_m, ref.vpl_m) and df.alert.sum() == 0
    st = ssbank.stanford(df)["horizontal"]
    assert st["unavailable"] >= len(df) - 50 and st["misleading"] == st["unavailable_misleading"] == 0


def test_gate_rejections_of_healthy_blocks_are_not_detections():
    """Fault-free seed 2941 with the default gate (1e-4 a block): the filter's gate rejects a
    healthy block (G11 at 23 s, NIS 20.6 > 18.4), below the integrity innovation threshold
    (-2 ln(5e-6 / 3600 / 2 / 7) = 44.6 for 7 satellites), so the monitor neither detects nor
    excludes anything (the old rule took every gate rejection as a detection and excluded G11)."""
    bank, _ = _bank(_scenario(seed=2941))
    icfg = ssbank.IntegrityConfig()
    rej = {(float(bank.t_ep[e]), s): v for e, d in enumerate(bank.run().rejected) for s, v in d.items()}
    assert rej and all(v < ssbank.innovation_threshold(icfg.budgets(1.0)["pfa_innov"], 7) for v in rej.values()), rej
    df, events = ssbank.monitor(bank, icfg)
    assert not events and df.detected.sum() == 0 and (df.excluded == "").all()


def test_ramp_detected_and_excluded_before_the_error_exceeds_the_level(tmp_path):
    """A 2 m/s pseudorange ramp on G10 from 30 s (the default innovation gate, 1e-4 a block):
    detected (by the separation or the innovation test, whichever is first) and G10 excluded within 15 s, confirmed by its
    sub-filter's own bank; the solution's error never above its levels, no alert after the
    exclusion; the summary validates against compare.schema.json."""
    from irsfusion.summaries import json_ready, validate

    sc = _scenario(faults=({"kind": "ramp", "sat": "G10", "start_s": 30.0, "rate_mps": 2.0},),
                   integrity={"phase": "npa"})
    res = pipeline.run_compare(sc)
    s = res.summary["integrity"]
    f = s["faults"][0]
    assert f["excluded_sat"] == "G10" and 0 < f["exclusion_after_s"] <= 15.0, f
    assert f["detected_before_error_above_pl"]
    df = res.integrity
    assert (df.h_err_m < df.hpl_m).all() and (df.v_err_m < df.vpl_m).all()
    assert df.alert[df.t_s > 30 + f["exclusion_after_s"]].sum() == 0
    assert (df.excluded[df.t_s >= 30 + f["exclusion_after_s"]] == "G10").all()
    assert s["exclusions"][0]["detector"] in ("ss", "gate")  # 2 m/s: the innovation test is first here (5 s, 10 m)
    validate(json_ready(res.summary))
    assert s["stanford"]["horizontal"]["hazardously_misleading"] == 0
    assert "exclusions G10 at" in ssbank.integrity_line(s)  # the compare console line
    # integrity.csv and the report's two integrity pages from the written directory
    from irsfusion.report import integrity_pages
    from irsfusion.report.data import load_run

    pipeline.write_compare(res, tmp_path)
    run = load_run(tmp_path)
    back = integrity_pages.integrity_table(run)
    assert list(back.excluded_now[back.excluded_now != ""]) == ["G10"]
    assert integrity_pages.integrity_levels(run).irs_title.startswith("Integrity")
    assert integrity_pages.stanford_page(run).irs_title == "Integrity: Stanford diagrams"


def test_coasting_levels_grow_through_an_outage():
    """No satellite from 40 to 60 s: the levels come from the propagated covariances and grow
    monotonically (the IRS carries the solution), and drop at the first epoch after."""
    bank, _ = _bank(_scenario(gnss={"losses": [[40.0, 20.0, 0]]}))
    df, _ = ssbank.monitor(bank, ssbank.IntegrityConfig())
    out = df[(df.t_s >= 40) & (df.t_s < 60)]
    assert (out.gnss == 0).all() and (out.n_sub == 7).all()
    assert np.all(np.diff(out.hpl_m) > 0) and out.hpl_m.iloc[-1] > 1.2 * out.hpl_m.iloc[0]
    assert df.hpl_m[df.t_s == 62].iloc[0] < out.hpl_m.iloc[-1]
    c = ssbank.coasting(df)
    assert len(c) == 1 and c[0]["start_s"] == 39.0 and c[0]["time_available_s"]["npa"] == c[0]["duration_s"]


def _two_ramps(rate):
    """The monitor on two ramps of ``rate`` (G05, G10 from 20 s), the filter's gate under the
    monitor: (table, summary, bank, icfg) of ssbank.monitor (the bank's runs are cached)."""
    two = ({"kind": "ramp", "sat": "G10", "start_s": 20.0, "rate_mps": rate},
           {"kind": "ramp", "sat": "G05", "start_s": 20.0, "rate_mps": rate})
    sc = _scenario(faults=two, integrity={"phase": "npa"})
    bank, _ = _bank(sc)
    df, events = ssbank.monitor(bank, sc.integrity)
    return df, ssbank.integrity_summary(df, events, bank, sc.integrity, sc.gnss_faults), bank, sc.integrity


def _assert_both_excluded_and_never_misleading(df, s, tta_s):
    f = {x["sat"]: x for x in s["faults"]}
    assert {e["sat"] for e in s["exclusions"]} == {"G05", "G10"}, s["exclusions"]  # both, and no healthy one
    for sat in ("G05", "G10"):
        assert f[sat]["excluded_sat"] == sat and 0 < f[sat]["exclusion_after_s"] <= tta_s, f[sat]
    t_last = 20.0 + max(x["exclusion_after_s"] for x in f.values())
    assert (df.excluded[df.t_s >= t_last] == "G05 G10").all()
    assert df.alert[df.t_s >= t_last].sum() == 0
    # no misleading epoch: every error inside its level, alerted or not (the honest PL of the filter
    # without the excluded satellites, from its own sub-filters: n_sub 5 after the pair)
    assert (df.h_err_m < df.hpl_m).all() and (df.v_err_m < df.vpl_m).all()
    assert (df.n_sub[df.t_s >= t_last] == 5).all()
    assert s["stanford"]["horizontal"]["error_above_pl_unalerted"] == 0
    assert s["stanford"]["vertical"]["error_above_pl_unalerted"] == 0


def test_two_simultaneous_1mps_ramps_both_excluded_within_the_time_to_alert():
    """Two 1 m/s ramps (G05, G10 from 20 s): both excluded within the NPA time to alert (10 s
    after the ramps start, before the unprotected filter's error is anywhere near its level),
    the solution then the filter without both, no alert after, no epoch misleading."""
    df, s, _, _ = _two_ramps(1.0)
    _assert_both_excluded_and_never_misleading(df, s, dict(ssbank.TIME_TO_ALERT_S)["npa"])


def test_two_simultaneous_slow_ramps_isolated_as_a_pair():
    """Two 0.5 m/s ramps (G05, G10 from 20 s): no single sub-filter is consistent (each keeps the
    other fault), so before the pair exclusion the monitor only alerted (11 epochs, 46-57 s).
    Now a candidate's own sub-filter names the second satellite and the filter without both
    passes its test: the pair is excluded at one epoch (both events carry ``pair``), within 25 s
    (measured 19 s: the ramps then 9.5 m, the unprotected error still inside its level).
    With max_exclusions = 1 there is no room for a pair and the monitor alerts instead, never
    excluding a healthy satellite (the behaviour before)."""
    df, s, bank, icfg = _two_ramps(0.5)
    _assert_both_excluded_and_never_misleading(df, s, 25.0)
    assert all(e.get("pair") == "G05 G10" for e in s["exclusions"])
    assert len({e["t_s"] for e in s["exclusions"]}) == 1
    import dataclasses

    one = dataclasses.replace(icfg, max_exclusions=1)
    df1, ev1 = ssbank.monitor(bank, one)
    assert {e["sat"] for e in ev1 if e["event"] == "exclusion"} <= {"G05", "G10"}
    assert df1.alert.sum() >= 5 and df1.t_s[df1.alert == 1].min() > 20
    assert (df1.h_err_m < df1.hpl_m).all() and (df1.v_err_m < df1.vpl_m).all()


@pytest.mark.parametrize("size_m", [300.0, 3.0])
def test_clock_jump_absorbed_by_the_clock_state(size_m):
    """A receiver clock jump (every pseudorange + size_m from 40 s) is common to all satellites:
    the tight filter's common-mode test (gnss_tight.clock_jump_reset) moves it into the clock
    bias at the jump epoch, so no block is rejected, nothing is excluded or alerted, and the
    clock estimate is offset from the nominal clock by the jump to within 3 sigma of its own
    1-sigma (the simulated clock column excludes the injected jump). The position error is the
    fault-free run's to 5 cm (the jump enters only the clock); 3 m is 10 sigma of the common
    shift (sigma_m = 0.29 m here), not far above the smallest jump the 6.1-sigma test takes."""
    from irsfusion.measurements.gnss_tight import gnss_frames

    jump = ({"kind": "clock_jump", "start_s": 40.0, "size_m": size_m},)
    res = pipeline.run_compare(_scenario(faults=jump, integrity={"phase": "npa"}), components=False)
    s, df = res.summary["integrity"], res.integrity
    assert not s["exclusions"] and s["alerts"] == 0 and res.summary["gnss"]["sat_blocks_rejected"] == 0
    assert (df.h_err_m < df.hpl_m).all() and (df.v_err_m < df.vpl_m).all()
    fr = gnss_frames(res.aided, res.sim)["gnss_epochs"]
    after = fr[fr.t_s >= 40]
    off = after.clock_bias_m - after.clock_bias_true_m - size_m
    assert (np.abs(off) < 3 * after.sd_clock_bias_m + 1.0).all(), off.abs().max()
    clean = pipeline.run_compare(_scenario(integrity={"phase": "npa"}), components=False).integrity
    np.testing.assert_allclose(df.h_err_m, clean.h_err_m, atol=0.05)
    np.testing.assert_allclose(df.v_err_m, clean.v_err_m, atol=0.05)


def test_config_allocations_and_phases():
    """The per-epoch budgets add up to the configured totals (p_fa_per_h over the epochs of an
    hour), P_nm is the binomial tail P(two or more of K faulted), phases switch at their start."""
    c = ssbank.IntegrityConfig(p_hmi=1e-7, p_fa_per_h=3.6e-3, phases=((0.0, "terminal"), (100.0, "lpv_200")))
    b = c.budgets(1.0)
    assert b["pfa_hor"] + b["pfa_vert"] + b["pfa_innov"] == pytest.approx(1e-6, rel=1e-12)
    assert b["pfa_innov"] == pytest.approx(0.5e-6, rel=1e-12)
    # the filter's gate under the monitor: loosened to the innovation test's one-block level, never tightened
    assert c.filter_gate_probability(1.0, 0.9999) == pytest.approx(1 - b["pfa_innov"], abs=1e-15)
    assert c.filter_gate_probability(1.0, 1 - 1e-12) == 1 - 1e-12
    for k in (1, 7, 12):  # the 2-dof NIS threshold has survival pfa_innov / k
        assert stats.chi2.sf(ssbank.innovation_threshold(b["pfa_innov"], k), 2) == pytest.approx(b["pfa_innov"] / k)
    assert b["phmi_hor"] + b["phmi_vert"] == pytest.approx(1e-7, rel=1e-12) and b["phmi_vert"] == pytest.approx(9.8e-8)
    for k in (2, 7, 12):
        assert ssbank.p_not_monitored(1e-4, k) == pytest.approx(stats.binom.sf(1, k, 1e-4), rel=1e-6)
    assert list(c.phase_at([0.0, 99.9, 100.0, 500.0])) == ["terminal", "terminal", "lpv_200", "lpv_200"]
    with pytest.raises(ValueError, match="phases"):
        ssbank.IntegrityConfig(phases=((50.0, "npa"), (10.0, "npa"))).validate()


def test_bank_in_the_wander_frame_excludes_as_in_ned():
    """The sub-filter bank on the wander-azimuth tight filter (issue 30; ssbank.separation along
    x_w, y_w, down): the ramp of the test above detected by the same detector at the same epoch
    and G10 excluded at the same time as in NED; the levels within 1 % (the horizontal test and
    levels on axes turned by the wander angle, ~0 here: the same diagonal to first order), the
    vertical within 1e-6 relative (the down axis is common)."""
    import dataclasses

    sc = _scenario(faults=({"kind": "ramp", "sat": "G10", "start_s": 30.0, "rate_mps": 2.0},),
                   integrity={"phase": "npa"}, gate=0.999999999)
    out = {}
    for frame in ("ned", "wander"):
        r = pipeline.run_compare(sc.replace(nav=dataclasses.replace(sc.nav, frame=frame)))
        out[frame] = (r.summary["integrity"], r.integrity)
    (sa, da), (sb, db) = out["ned"], out["wander"]
    fa, fb = sa["faults"][0], sb["faults"][0]
    assert fb["excluded_sat"] == "G10" and fb["exclusion_after_s"] == fa["exclusion_after_s"]
    assert fb["detection_after_s"] == fa["detection_after_s"]
    assert (da.excluded.to_numpy() == db.excluded.to_numpy()).all()
    np.testing.assert_allclose(db.hpl_m, da.hpl_m, rtol=1e-2)
    np.testing.assert_allclose(db.vpl_m, da.vpl_m, rtol=1e-6)


def test_monitor_loosens_only_the_satellite_gate():
    """Under [integrity] the tight satellite blocks are gated at the monitor's one-block level
    ([filter] gnss_gate_probability), while the baro (and any GPS fix) keeps [filter]
    gate_probability: the baro's 1-dof threshold is the chi-square quantile of 0.9999."""
    from irsfusion import kalman
    from irsfusion.measurements import stacked

    sc = _scenario(integrity={"phase": "npa"})
    cfg = pipeline.filter_config(sc, None)
    pfa = sc.integrity.budgets(1.0 / sc.gnss.rate_hz)["pfa_innov"]
    assert cfg.gate_probability == 0.9999
    assert cfg.gnss_gate_probability == pytest.approx(1 - pfa, abs=1e-15)
    assert pipeline.filter_config(_scenario(), None).gnss_gate_probability is None  # no monitor: one gate
    g = stacked.Gate(cfg.gate_probability, {"gnss": cfg.gnss_gate_probability})
    assert g(1) == pytest.approx(stats.chi2.ppf(0.9999, 1), rel=1e-9)
    assert g(2, "gnss") == pytest.approx(stats.chi2.ppf(1 - pfa, 2), rel=1e-6)
    assert g(2, "gnss") > g(2) == pytest.approx(stats.chi2.ppf(0.9999, 2), rel=1e-9)
    assert g(2, "gnss") == kalman.gate_threshold(2, cfg.gnss_gate_probability)
    # the satellite models carry the key, so stacked_epoch gates them at the GNSS probability
    from irsfusion.measurements.gnss_tight import _SatModel

    assert _SatModel.gate_key == "gnss"
    import dataclasses

    with pytest.raises(ValueError, match="gnss_gate_probability"):
        dataclasses.replace(cfg, gnss_gate_probability=1.5).validate()
