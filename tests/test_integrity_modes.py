"""Fault-mode determination and the exclusion protection level of the sub-filter bank (issue 29;
gnss.ssbank "Fault modes" and "Exclusion levels"): the monitored set and P_nm against binomial
probabilities written out by hand, the union bound of the exclusion budget, the pair sub-filters
of a bank at p_sat = 1e-4 (their terms only raise the levels), a GPS + Galileo bank with pairs,
and the levels after an exclusion against their own risk equation."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from _repo import repo_root

from irsfusion import pipeline
from irsfusion.config import ConfigError, load_toml
from irsfusion.gnss import integrity as itg
from irsfusion.gnss import ssbank
from irsfusion.scenario import scenario_from_mapping
from irsfusion.simulate import simulate
from irsfusion.specs import Specs

TIGHT = load_toml(repo_root() / "scenarios" / "tight_mc.toml")
TIGHT_GAL = load_toml(repo_root() / "scenarios" / "tight_mc_gal.toml")


def _scenario(base, segments, integrity, faults=(), hold_s=None):
    d = copy.deepcopy(base)
    d["segment"] = d["segment"][:segments]
    if hold_s is not None:
        d["segment"][0]["duration_s"] = hold_s
    d["integrity"] = integrity
    if faults:
        d["gnss_fault"] = list(faults)
    return scenario_from_mapping(d)


def _bank(sc):
    sim = simulate(sc, specs=Specs.from_scenario(sc))
    return ssbank.FilterBank(sim, pipeline.filter_config(sc, None), pipeline.aided_from_sim)


def test_fault_modes_and_p_nm_against_the_binomial_law_by_hand():
    # K = 7 satellites, p = 1e-4: P(two or more) = 21 p^2 q^5 + 35 p^3 q^4 + ... > 4e-8 -> pairs
    p, q = 1e-4, 1 - 1e-4
    p2 = 21 * p**2 * q**5 + 35 * p**3 * q**4 + 35 * p**4 * q**3 + 21 * p**5 * q**2 + 7 * p**6 * q + p**7
    p3 = 35 * p**3 * q**4 + 35 * p**4 * q**3 + 21 * p**5 * q**2 + 7 * p**6 * q + p**7
    assert p2 == pytest.approx(2.0993e-7, rel=1e-4) and p3 == pytest.approx(3.4989e-11, rel=1e-4)
    fm = ssbank.fault_modes(7, 1, p, 0.0, 4e-8)
    assert (fm.max_sat_faults, fm.max_const_faults) == (2, 0)
    assert fm.p_nm == pytest.approx(p3, rel=1e-9)
    # K = 13, p = 1e-5 (the last note's case): P(two or more) = 78 p^2 q^11 + 286 p^3 q^10 + ... <= 4e-8
    p, q = 1e-5, 1 - 1e-5
    p2 = 78 * p**2 * q**11 + 286 * p**3 * q**10 + 715 * p**4 * q**9
    fm = ssbank.fault_modes(13, 2, p, 0.0, 4e-8)
    assert (fm.max_sat_faults, fm.max_const_faults) == (1, 0)
    assert fm.p_nm == pytest.approx(p2, rel=1e-6) and fm.p_nm == pytest.approx(7.7994e-9, rel=1e-4)
    assert fm.p_nm == ssbank.p_not_monitored(p, 13)  # the same number as the bank before this change
    # constellations: 2 systems of prior 1e-4: P(any) = 1 - (1 - pc)^2 = 2e-4 - 1e-8 > 4e-8 -> monitored,
    # P(both) = pc^2 = 1e-8 left; one system of 1e-8 (the ADD's GPS value) is below 4e-8: not monitored
    fm = ssbank.fault_modes(13, 2, 1e-5, 1e-4, 4e-8)
    assert fm.max_const_faults == 1 and fm.p_nm == pytest.approx(7.7994e-9 + 1e-8, rel=1e-4)
    fm = ssbank.fault_modes(7, 1, 1e-5, 1e-8, 4e-8)
    assert fm.max_const_faults == 0 and fm.p_nm == pytest.approx(21e-10 + 1e-8, rel=1e-3)
    # three faults are not monitored: their tail stays in P_nm (K = 13, p = 1e-3: C(13,3) p^3 ~ 2.8e-7)
    fm = ssbank.fault_modes(13, 1, 1e-3, 0.0, 4e-8)
    assert fm.max_sat_faults == 2 and fm.p_nm == pytest.approx(math.comb(13, 3) * 1e-9, rel=0.02)


def test_the_modes_enumerated_with_their_priors():
    icfg = ssbank.IntegrityConfig(p_sat=1e-4, p_const=1e-4)
    sats = ("E01", "E02", "G01", "G02", "G03")
    every = sats + ("E09",)  # E09 tracked at another epoch: a constellation fault touches it too
    m = ssbank.multi_modes(sats, frozenset(), ssbank.FaultModes(2, 1, 0.0), icfg, every)
    pairs = [k for k in m if len(k) == 2 and k != frozenset(("E01", "E02"))]
    assert len(pairs) == math.comb(5, 2) - 1 and all(m[k] == 1e-8 for k in pairs)
    assert m[frozenset(("E01", "E02", "E09"))] == 1e-4 and m[frozenset(("G01", "G02", "G03"))] == 1e-4
    assert m[frozenset(("E01", "E02"))] == 1e-8  # a pair, not the constellation (E09 is in it)
    # after excluding E09 the Galileo mode {E01, E02} equals that pair: the priors add
    m = ssbank.multi_modes(sats, frozenset({"E09"}), ssbank.FaultModes(2, 1, 0.0), icfg, every)
    assert m[frozenset(("E01", "E02"))] == pytest.approx(1e-8 + 1e-4, rel=1e-12)


def test_exclusion_budget_is_a_union_bound_over_the_outcomes():
    # 7 satellites, up to 2 exclusions: 7 + 21 outcomes; the detection state's (1 - f) PHMI and
    # every outcome's f PHMI / 28 add to PHMI
    icfg = ssbank.IntegrityConfig()
    bud = icfg.budgets(1.0)
    assert ssbank.exclusion_outcomes(7, 2) == 28 and ssbank.exclusion_outcomes(7, 0) == 0
    h0, v0, nm0 = ssbank.state_budget(icfg, bud, 7, 0, 2e-9)
    h1, v1, nm1 = ssbank.state_budget(icfg, bud, 7, 1, 2e-9)
    assert (nm0, nm1) == (2e-9, 0.0)
    assert h0 + 28 * h1 == pytest.approx(bud["phmi_hor"], rel=1e-12)
    assert v0 + 28 * v1 == pytest.approx(bud["phmi_vert"], rel=1e-12)
    # no exclusion possible: the detection state keeps the whole budget
    assert ssbank.state_budget(ssbank.IntegrityConfig(max_exclusions=0), bud, 7, 0, 0.0)[1] == bud["phmi_vert"]
    legacy = ssbank.IntegrityConfig(exclusion_levels=False)
    assert ssbank.state_budget(legacy, bud, 7, 1, 2e-9) == (bud["phmi_hor"], bud["phmi_vert"], 2e-9)


@pytest.mark.parametrize("key, value", [("p_const", 1.0), ("p_const", -1e-4), ("p_nm_max", 2e-7),
                                        ("p_nm_max", 0.0), ("p_hmi_exc_fraction", 0.0), ("exclusion_levels", 2)])
def test_bad_keys_are_refused_naming_them(key, value):
    with pytest.raises(ConfigError, match=key):
        _scenario(TIGHT, 1, {"phase": "npa", key: value})


def _levels_without(res_bank, e, excluded, icfg, bud, hyp):
    """The levels of the state with only its single-satellite terms (the pair terms dropped, the
    thresholds and budget kept): what the pair terms add."""
    base = res_bank.run(excluded)
    sats = tuple(s for s in hyp if s not in excluded)
    modes, prior, fm, n_all = ssbank._modes(res_bank, excluded, sats, hyp, icfg, True)
    ph, pv, p_nm = ssbank.state_budget(icfg, bud, n_all, len(excluded), fm.p_nm)
    s0 = base.sd[e]
    sk = np.array([res_bank.run(excluded | m).sd[e] for m in modes])
    bd = np.maximum(sk**2 - s0**2, 0.0)
    T = itg.ss_thresholds(bd[:, :, None] * np.eye(3), bud["pfa_hor"], bud["pfa_vert"])
    k = len(sats)
    pk = np.array([np.diag(np.maximum(x, s0) ** 2) for x in sk[:k]])
    return itg.ss_protection_levels(np.diag(s0**2), pk, prior[:k], T[:k], ph, pv, p_nm)


class _SharedRuns(ssbank.FilterBank):
    """A bank over another bank's flight and filter configuration whose runs come from that bank's
    cache (issue 26, the suite's time: the same sub-filters are not run twice); ``n_runs`` counts
    the excluded sets asked of this bank."""

    def __init__(self, other):
        super().__init__(other.sim, other.cfg, other.runner)
        self.other = other

    def run(self, excluded=frozenset()):
        excluded = frozenset(excluded)
        if excluded not in self._runs:
            self._runs[excluded] = self.other.run(excluded)
        return self._runs[excluded]


def test_pair_sub_filters_at_p_sat_1e4_and_their_terms_raise_the_levels():
    # tight_mc's hold and take-off roll (70 s, 7 GPS satellites at a time), fault-free, p_sat 1e-4:
    # P(two or more of 7) = 2.1e-7 > 4e-8, so the bank runs every pair's sub-filter
    icfg = {"phase": "npa", "p_sat": 1e-4}
    sc = _scenario(TIGHT, 2, icfg)
    bank = _bank(sc)
    df, events = ssbank.monitor(bank, sc.integrity)
    k = bank.obs["sat"].nunique()
    hyp = ssbank.hypotheses(bank)
    n_pairs = len({frozenset((a, b)) for h in hyp for i, a in enumerate(h) for b in h[i + 1:]})
    assert bank.n_runs == 1 + k + n_pairs  # the full filter, one per satellite, one per pair
    fm = df.attrs["fault_modes"]
    assert all(n == s + s * (s - 1) // 2 for _, n, s in fm)
    assert not events and df["alert"].sum() == 0
    assert (df["h_err_m"] < df["hpl_m"]).all() and (df["v_err_m"] < df["vpl_m"]).all()
    bud = sc.integrity.budgets(1.0)
    more = 0
    for e in range(5, len(df), 6):
        lv = _levels_without(bank, e, frozenset(), sc.integrity, bud, hyp[e])
        assert df["hpl_m"][e] >= lv.hpl_m - 1e-3 and df["vpl_m"][e] >= lv.vpl_m - 1e-3  # bisection tolerance
        more += df["vpl_m"][e] > lv.vpl_m + 1e-3
    assert more > 0  # the pair terms matter somewhere (the check above is not vacuous)
    # the same flight at the default p_sat 1e-5: P(two or more of 7) = 2.1e-9, singles only, K + 1 runs,
    # and lower levels at every epoch (a smaller prior, fewer modes to split the false alerts over).
    # Its runs are the 1e-4 bank's (_SharedRuns: p_sat is no input of the simulation or of the
    # filters, the filter configuration is asserted equal); n_runs counts what this monitor asked for
    sc5 = _scenario(TIGHT, 2, {"phase": "npa"})
    assert pipeline.filter_config(sc5, None) == bank.cfg
    bank5 = _SharedRuns(bank)
    df5, _ = ssbank.monitor(bank5, sc5.integrity)
    assert bank5.n_runs == 1 + k
    assert all(n == s for _, n, s in df5.attrs["fault_modes"])
    assert (df5["hpl_m"] < df["hpl_m"]).all() and (df5["vpl_m"] < df["vpl_m"]).all()


def test_gps_galileo_bank_with_pairs_runs():
    # tight_mc_gal cut to a 10-s hold (GPS + Galileo, 13-15 satellites), p_sat 1e-4 and p_const 1e-4
    # (both constellation modes monitored): every pair's and each constellation's sub-filter. The
    # bank is 1 + K + K(K-1)/2 + 2 runs (about 120) whatever the hold's length, and the counts below
    # are per epoch; 10 s instead of 20 s halves each run (issue 26, the suite's time: the file's
    # costliest test, 33 ms per filter-epoch, benchmarks/integrity_pair_cost.py)
    sc = _scenario(TIGHT_GAL, 1, {"phase": "npa", "p_sat": 1e-4, "p_const": 1e-4}, hold_s=10.0)
    bank = _bank(sc)
    df, events = ssbank.monitor(bank, sc.integrity)
    hyp = ssbank.hypotheses(bank)
    assert len({s[0] for s in bank.all_sats}) == 2
    n_pairs = len({frozenset((a, b)) for h in hyp for i, a in enumerate(h) for b in h[i + 1:]})
    assert bank.n_runs >= 1 + len(bank.all_sats) + n_pairs
    assert all(n >= s + s * (s - 1) // 2 + 1 for _, n, s in df.attrs["fault_modes"])  # pairs, constellations
    assert not events and df["alert"].sum() == 0
    assert np.isfinite(df["hpl_m"]).all() and (df["v_err_m"] < df["vpl_m"]).all()
    assert (df["h_err_m"] < df["hpl_m"]).all()


def test_levels_after_an_exclusion_carry_the_exclusion_budget():
    # tight_mc 70 s, a 2 m/s ramp on G10 from 30 s: excluded; the same bank (cached runs) with the
    # levels as before (exclusion_levels false): the same decisions, lower levels
    ramp = ({"kind": "ramp", "sat": "G10", "start_s": 30.0, "rate_mps": 2.0},)
    sc = _scenario(TIGHT, 2, {"phase": "npa"}, faults=ramp)
    bank = _bank(sc)
    df, events = ssbank.monitor(bank, sc.integrity)
    old, ev_old = ssbank.monitor(bank, ssbank.dataclasses.replace(sc.integrity, exclusion_levels=False))
    assert events == ev_old and [e["sat"] for e in events if e["event"] == "exclusion"] == ["G10"]
    for c in ("detected", "alert", "excluded", "excluded_now", "candidate", "ss_ratio_h", "ss_ratio_v"):
        assert df[c].equals(old[c]), c
    after = df["excluded"].to_numpy() == "G10"
    assert after.sum() > 10
    assert (df["vpl_m"] >= old["vpl_m"]).all() and (df["hpl_m"] >= old["hpl_m"]).all()
    assert (df["h_err_m"] < df["hpl_m"]).all() and (df["v_err_m"] < df["vpl_m"]).all()
    # one epoch after the exclusion against the risk equation written out: the filter without G10
    # and its sub-filters (the wrong-exclusion hypotheses: another satellite faulted, G10 excluded)
    # at f PHMI / N_exc, N_exc = C(n, 1) + C(n, 2)
    e = int(np.flatnonzero(after)[5])
    hyp = ssbank.hypotheses(bank)[e]
    n = len(set(hyp) | {"G10"})
    bud = sc.integrity.budgets(1.0)
    base = bank.run({"G10"})
    rest = [s for s in hyp if s != "G10"]
    s0 = base.sd[e]
    sk = np.array([bank.run({"G10", s}).sd[e] for s in rest])
    bd = np.maximum(sk**2 - s0**2, 0.0)
    T = itg.ss_thresholds(bd[:, :, None] * np.eye(3), bud["pfa_hor"], bud["pfa_vert"])
    n_out = n + n * (n - 1) // 2
    f = sc.integrity.p_hmi_exc_fraction
    lv = itg.ss_protection_levels(np.diag(s0**2), np.array([np.diag(np.maximum(x, s0) ** 2) for x in sk]),
                                  np.full(len(rest), 1e-5), T, bud["phmi_hor"] * f / n_out,
                                  bud["phmi_vert"] * f / n_out, 0.0)
    assert df["hpl_m"][e] == lv.hpl_m and df["vpl_m"][e] == lv.vpl_m
    s = ssbank.integrity_summary(df, events, bank, sc.integrity)["fault_modes"]
    assert s["exclusion_levels"] and s["epochs_with_multi_fault_modes"] == 0 and s["max_p_nm"] < 4e-8
