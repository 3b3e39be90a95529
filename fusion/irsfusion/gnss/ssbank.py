"""Filter-level integrity of the tightly coupled GNSS/INS: a bank of sub-filters (one per
satellite, that satellite's pseudorange and Doppler left out), solution-separation fault
detection and exclusion, HPL / VPL every receiver epoch, coasting through outages, alert limits
by phase of flight and the Stanford counts (Brenner 1996; Joerger & Pervan 2013; Blanch et al.
2015; the pure functions of :mod:`irsfusion.gnss.integrity`).

The bank. Each filter of the bank is the same tight filter (same IMU samples, same initial
state drawn from the same seed, same settings) run on the observation table without the rows of
its excluded satellites: sub-filter k is *exactly* the filter that never received satellite k,
which is the definition the separation covariance B_k = P_k - P_0 needs (each sub-filter uses a
subset of the full filter's information; Brenner 1996). A satellite that rises at t_r needs no
start-up: until t_r its sub-filter has received the same measurements as the full filter and
equals it bit for bit (tested), so it "starts from the full filter's state and covariance" by
construction. The cost is one filter run per satellite ever tracked plus the full one: K + 1
runs, linear in the number of satellites (K runs more per exclusion level, for the confirming
sub-sub-filters, and up to K - 2 per pair tried for two faults); ``benchmarks/integrity_ramp.py
--cost`` measures it. When the fault modes need pairs ("Fault modes" below) K(K-1)/2 more
(``benchmarks/integrity_pair_cost.py``). The runs are causal, so the
epoch-by-epoch decisions below (taken in time order, switching to the sub-filter of an excluded
satellite) are those a real-time bank would take; only the order of computation differs.

Per epoch (hypotheses: the satellites tracked at the epoch, or at the last epoch with any
through an outage, minus those excluded):
  separation   d_k = x_0 - x_k (north, east, down), B_k,qq = sigma_k,q^2 - sigma_0,q^2
               (wander-azimuth frame: along x_w, y_w, down, the axes of its error states; the
               horizontal test and levels then on the wander level axes, the same physics on
               axes turned by the wander angle: :func:`separation`)
  threshold    T_k,q = K_fa,q sqrt(B_k,qq)                (integrity.ss_thresholds)
  detection    any |d_k,q| > T_k,q;   candidate argmax_k max_q |d_k,q| / T_k,q
  exclusion    candidate c accepted when sub-filter c passes the same test against its own
               sub-sub-filters (c and j left out) (integrity.confirm_exclusion's rule) and no
               other of the leading candidates does (unique); then sub-filter c is the solution
               and (c, j) its bank. Two faults: with no single candidate consistent, the pair
               {c, c2} (c2 named by sub-filter c's own test) whose filter passes against its
               sub-filters (c, c2, j), when it is the only such pair (_exclusion; sequential
               FDE). A block the filter's gate rejected with its NIS above the
               integrity innovation threshold on innov_persistence epochs in a row is a
               detection too (its satellite the candidate; the risk allocation below)
  levels       the risk equation of integrity.ss_protection_levels with the priors p_sat (and the
               fault modes and the state budget below)
Alerts: an epoch with a detection not resolved by an exclusion. During an outage no filter gets
a measurement and the levels come from the propagated covariances (coasting).

Risk allocation. False alerts: p_fa_per_h is the probability of a false alert in an hour. A
false alert starts at an epoch where a test statistic crosses its threshold, so by the union
bound over the alert onsets of an hour the budget of a test at an epoch is P_FA,epoch =
p_fa_per_h * dt / 3600. Correlation in time buys little: dividing the hour by "independent
samples" of 2 tau (tau the e-folding time of the normalized separation, 13-22 s on tight_mc)
would assume one onset per 2 tau of exceedance, but the probability of an up-crossing
P(z_t <= u < z_t+1) against the exceedance Q(u) grows with the threshold: 0.26 at 2 sigma and
0.57 at the 5.5-sigma thresholds for an AR(1) of the measured lag-1 correlation 0.962 (0.09
measured at 2 sigma; benchmarks/integrity_mc.py), against the 0.02-0.04 the division assumes,
so it would under-count the onsets ~25 times at the thresholds. P_FA,epoch is split: the fraction g (p_fa_innov_fraction) to
the per-satellite innovation test, the rest (1 - f) horizontal and f vertical
(p_fa_vert_fraction) to the separation test. The innovation test is the filter's chi-square
block NIS (2 dof: pseudorange, rate; the innovations are white, one sample an epoch) against
-2 ln(g P_FA,epoch / K) (the 2-dof chi-square survival exp(-x/2), the budget split over the K
blocks): a block the filter's own gate ([filter] gate_probability, 1e-4 a block by default)
rejects below that is an outlier the filter did not use, not a detection. (Taking every gate
rejection as a detection spent 1e-4 x K x 3600 = 2.5 false detections an hour against the 1e-5
budget, and excluded healthy satellites; docs/integrity.md.) A block must fail the test on
innov_persistence consecutive epochs (2 by default) to be a detection. PHMI = p_hmi split (1 - g) horizontal, g vertical (p_hmi_vert_fraction,
the ADD's 9.8e-8 / 1e-7 by default); prior of each satellite fault p_sat (the ADD's P_sat
1e-5). Alert limits and times to alert: ICAO Annex 10 Vol. I Table 3.7.2.4-1.

Fault modes (Blanch et al. 2015, IEEE T-AES 51(1), Sec. III "Determination of the faults to be
monitored"; the EU-US ARAIM ADD): at each epoch, for its n satellites of prior p_sat each and
its constellations of prior p_const each, N_sat,max is the smallest r >= 1 with P(more than r
satellites faulted) <= p_nm_max (binomial law, independent faults; at most 2) and N_const,max
is 1 when P(any constellation faulted) > p_nm_max (else 0). Monitored: every satellite, every
pair when N_sat,max = 2 (prior p_sat^2; a pair sub-filter without both), every constellation
when N_const,max = 1 (prior p_const; the sub-filter without all its satellites, which the IRS
carries). P_nm, the prior left (more than N_sat,max satellites, more than N_const,max
constellations), is taken off the budget. Each monitored mode's sub-filter is tested (its
threshold's P_FA split over all modes) and enters the levels; the exclusion candidates stay
the single satellites (and pairs, above), checked against single sub-sub-filters. At the
default p_sat 1e-5 and p_const 0, P(two or more of K <= 13) <= 7.8e-9 < 4e-8: singles only,
the bank and its levels as before (fault_modes_summary says which epochs needed more).

Exclusion levels (after Blanch, Walter & Enge 2017, "Protection levels after fault exclusion
for ARAIM", NAVIGATION 64(4) 505-513: a budget pre-allocated to the exclusion outcomes). The
integrity risk of an epoch is the sum over the monitor's possible states: P(HMI) = P(HMI, no
exclusion) + sum_E P(HMI, E excluded), E any set of up to max_exclusions of the n satellites.
The detection state's levels solve the risk equation at (1 - f) PHMI - P_nm (f =
p_hmi_exc_fraction). In the state E the filter without E is the solution; its risk is bounded
by its fault-free term (no fault, or the fault in E: the right exclusion) and, for each
monitored mode j outside E, p_j Q((L - T_E,j) / sigma_E,j): the wrong exclusion (j faulted, E
excluded; the state passed its test against the sub-filter without E and j, which j does not
touch). Its levels solve that equation at f PHMI / N_exc, N_exc = sum_{m<=max} C(n, m) (the
union bound over the outcomes), so the budgets of all states add to PHMI. exclusion_levels =
false gives the levels of the bank before this change (every state the whole PHMI, P_nm of
its own satellites), for comparisons only: their sum over the states is not bounded by PHMI.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np

from .. import earth
from . import integrity as itg

__all__ = ["IntegrityConfig", "TIME_TO_ALERT_S", "FilterBank", "monitor", "integrity_summary", "run_integrity",
           "integrity_line"]

# ICAO Annex 10 Vol. I Table 3.7.2.4-1: time to alert of each operation (s)
TIME_TO_ALERT_S = (("en_route", 300.0), ("terminal", 15.0), ("npa", 10.0), ("apv_i", 10.0), ("lpv_200", 6.0))


@dataclass(frozen=True)
class IntegrityConfig:
    """A scenario's ``[integrity]`` table (module docstring)."""

    enabled: bool = True
    p_hmi: float = 1e-7
    p_hmi_vert_fraction: float = 0.98
    p_fa_per_h: float = 1e-5
    p_fa_vert_fraction: float = 0.5
    p_fa_innov_fraction: float = 0.5  # share of the false-alert budget of the per-satellite innovation test
    innov_persistence: int = 2  # consecutive epochs a satellite's block must fail the innovation test
    p_sat: float = 1e-5
    phase: str = "npa"
    phases: tuple[tuple[float, str], ...] = ()  # rows [start_s, phase]: the phase from start_s on
    max_exclusions: int = 2
    max_candidates: int = 3  # candidates checked at a detection, the largest ratios (each costs K sub-sub-filter runs)
    # fault-mode determination (Blanch et al. 2015 Sec. III; module docstring "Fault modes")
    p_const: float = 0.0  # prior of a constellation-wide fault, each constellation (0: none)
    p_nm_max: float = 4e-8  # allocation of the unmonitored prior P_nm (the ADD's P_THRES)
    # the exclusion protection level (Blanch, Walter & Enge 2017; module docstring "Exclusion levels")
    exclusion_levels: bool = True  # false: the levels of the bank before the exclusion budget (comparisons only)
    p_hmi_exc_fraction: float = 0.1  # share of p_hmi pre-allocated to the exclusion outcomes

    def validate(self):
        for k in ("p_hmi", "p_fa_per_h", "p_sat"):
            if not 0.0 < getattr(self, k) < 1.0:
                raise ValueError(f"{k}: a probability in (0, 1), got {getattr(self, k)}")
        for k in ("p_hmi_vert_fraction", "p_fa_vert_fraction", "p_fa_innov_fraction", "p_hmi_exc_fraction"):
            if not 0.0 < getattr(self, k) < 1.0:
                raise ValueError(f"{k}: a fraction in (0, 1), got {getattr(self, k)}")
        if not 0.0 <= self.p_const < 1.0:
            raise ValueError(f"p_const: a probability in [0, 1), got {self.p_const}")
        if not 0.0 < self.p_nm_max < self.p_hmi:
            raise ValueError(f"p_nm_max: a probability in (0, p_hmi = {self.p_hmi}), got {self.p_nm_max}")
        for i, name in enumerate([self.phase] + [p for _, p in self.phases]):
            try:
                itg.alert_limit(name)
            except itg.IntegrityInputError as exc:
                raise ValueError(f"{'phase' if i == 0 else f'phases[{i - 1}]'}: {exc}") from None
        st = [s for s, _ in self.phases]
        if any(b <= a for a, b in zip(st, st[1:])) or any(s < 0 for s in st):
            raise ValueError("phases: rows [start_s, phase] with start_s >= 0 increasing")
        if self.max_exclusions < 0 or self.max_candidates < 1 or self.innov_persistence < 1:
            raise ValueError("max_exclusions >= 0, max_candidates >= 1 and innov_persistence >= 1 needed")

    def phase_at(self, t_s) -> np.ndarray:
        """The phase of flight at each time (``phase`` before the first ``phases`` row)."""
        t = np.asarray(t_s, float)
        out = np.full(t.shape, self.phase, dtype=object)
        for s, p in self.phases:
            out[t >= s] = p
        return out

    def filter_gate_probability(self, dt_s: float, gate_probability: float) -> float:
        """The tight filter's gate under the monitor: no tighter than the monitor's innovation test
        for one block, 1 - p_fa_innov_fraction P_FA,epoch (NIS 40.7 at 1 Hz against the test's
        44.6 for 7 satellites). A tighter gate (the 1e-4 default) rejects the blocks of a slowly
        growing fault intermittently, in the full filter and the sub-filters alike; the
        separations then no longer follow B_k = P_k - P_0 (which assumes no data-dependent
        rejection) and a 0.2 m/s ramp on G10 excluded the healthy G11 (docs/integrity.md)."""
        return max(gate_probability, 1.0 - self.budgets(dt_s)["pfa_innov"])

    def budgets(self, dt_s: float) -> dict:
        """Per-epoch allocations: pfa_hor, pfa_vert (separation test), pfa_innov (innovation
        test), phmi_hor, phmi_vert (module docstring: the union bound over the alert onsets)."""
        pfa = self.p_fa_per_h * dt_s / 3600.0
        ss = pfa * (1 - self.p_fa_innov_fraction)
        return {"pfa_hor": ss * (1 - self.p_fa_vert_fraction), "pfa_vert": ss * self.p_fa_vert_fraction,
                "pfa_innov": pfa * self.p_fa_innov_fraction,
                "phmi_hor": self.p_hmi * (1 - self.p_hmi_vert_fraction), "phmi_vert": self.p_hmi * self.p_hmi_vert_fraction}


def innovation_threshold(pfa_innov: float, k: int) -> float:
    """NIS threshold of the integrity innovation test of k 2-row blocks (pseudorange, rate):
    P(chi2_2 > x) = exp(-x / 2) = pfa_innov / k (the 2-dof chi-square survival function; the
    budget split over the blocks by the union bound)."""
    return -2.0 * math.log(pfa_innov / max(k, 1))


def p_not_monitored(p_sat: float, k: int) -> float:
    """P(two or more of k independent satellites faulted) = 1 - (1-p)^k - k p (1-p)^(k-1)."""
    q = 1.0 - p_sat
    return max(0.0, 1.0 - q**k - k * p_sat * q ** (k - 1)) if k >= 2 else 0.0


def binomial_tail(p: float, k: int, r: int) -> float:
    """P(more than r of k independent events of probability p each) = sum_{i>r} C(k, i) p^i
    (1-p)^(k-i) (the binomial law; Blanch et al. 2015 Sec. III's tail of the fault count). For
    r = 1 the closed form of :func:`p_not_monitored` (so P_nm is the same number as before)."""
    if r >= k or p <= 0.0:
        return 0.0
    if r == 1:
        return p_not_monitored(p, k)
    return float(sum(math.comb(k, i) * p**i * (1.0 - p) ** (k - i) for i in range(r + 1, k + 1)))


@dataclass(frozen=True)
class FaultModes:
    """The fault modes a state of the monitor watches (Blanch et al. 2015 Sec. III, "Determination
    of the faults to be monitored"; the ADD): N_sat,max the largest number of simultaneous
    satellite faults monitored (1: single satellites; 2: also every pair), N_const,max (0 or 1:
    every constellation out), and P_nm the prior of the modes left unmonitored, taken off the
    integrity budget."""

    max_sat_faults: int
    max_const_faults: int
    p_nm: float


def fault_modes(k: int, n_systems: int, p_sat: float, p_const: float, p_nm_max: float) -> FaultModes:
    """N_sat,max: the smallest r >= 1 with P(more than r of the k satellites faulted) <= p_nm_max,
    at most 2 (three simultaneous faults are not monitored: their tail stays in P_nm);
    N_const,max: 0 when P(any of the n_systems constellations faulted) <= p_nm_max, else 1
    (Blanch et al. 2015 Sec. III; as raim.araim_fault_modes with P_THRES,sat = P_THRES,const =
    p_nm_max). P_nm = the two tails left (binomial, independent faults)."""
    r = 1
    while r < 2 and binomial_tail(p_sat, k, r) > p_nm_max:
        r += 1
    c = 0 if binomial_tail(p_const, n_systems, 0) <= p_nm_max else 1
    return FaultModes(r, c, binomial_tail(p_sat, k, r) + binomial_tail(p_const, n_systems, c))


def exclusion_outcomes(n: int, max_exclusions: int) -> int:
    """The number of exclusion outcomes of a monitor that excludes up to max_exclusions of n
    satellites: sum_{m=1}^{max} C(n, m) (each an excluded set; the union bound over them splits
    the exclusion budget, module docstring "Exclusion levels")."""
    return sum(math.comb(n, m) for m in range(1, min(max_exclusions, n) + 1))


def multi_modes(sats, excluded: frozenset, fm: FaultModes, icfg, all_sats) -> dict:
    """{fault mode (frozenset of satellites): prior} beyond the single satellites of ``sats``:
    every pair when N_sat,max = 2 (prior p_sat^2), every constellation when N_const,max = 1
    (prior p_const; all of its satellites the bank ever tracks, less those excluded: a constellation
    fault touches the satellites it had before the epoch too). A mode equal to another adds its
    prior to it (a constellation of one or two satellites)."""
    out: dict = {}
    if fm.max_sat_faults >= 2:
        for i, a in enumerate(sats):
            for b in sats[i + 1:]:
                out[frozenset((a, b))] = icfg.p_sat**2
    if fm.max_const_faults >= 1:
        for sy in sorted({s[0] for s in sats}):
            m = frozenset(s for s in all_sats if s[0] == sy) - excluded
            out[m] = out.get(m, 0.0) + icfg.p_const
    return out


@dataclass(frozen=True)
class FilterRun:
    """One filter of the bank at the receiver epochs: the navigation position (lat, lon rad,
    alt m), its 1-sigma north / east / down (m), the NED error against the truth (m)."""

    excluded: frozenset
    lat: np.ndarray
    lon: np.ndarray
    alt: np.ndarray
    sd: np.ndarray
    err: np.ndarray
    rejected: tuple = ()  # per epoch: {satellite: NIS} of the blocks its innovation gate rejected
    # the wander-azimuth frame (issue 30): per epoch the ECEF position (m, 3) and C_e^w (m, 3, 3) of the
    # filter's own rows; sd is then along x_w, y_w, down (its error states' axes) and so is the separation
    r_e: np.ndarray | None = None
    c_we: np.ndarray | None = None


class FilterBank:
    """The tight filter runs of one simulated flight, by excluded satellite set (cached).
    ``run(excluded)`` is ``runner(sim, cfg)`` (:func:`irsfusion.pipeline.aided_from_sim`, passed
    in by the caller: the pipeline orchestrates, this module does not import it) on the
    observation table without those satellites, read at the receiver epochs ``t_ep``."""

    def __init__(self, sim, cfg, runner):
        self.sim, self.cfg, self.runner = sim, cfg, runner
        self.obs = sim.gnss
        self.t_ep = sim.gnss_clock["t_s"].to_numpy(float)
        self._runs: dict = {}
        self.all_sats = tuple(sorted(set(self.obs["sat"].astype(str))))  # every satellite the flight tracks
        self.seconds = 0.0  # wall time of the runs made here

    def run(self, excluded=frozenset()) -> FilterRun:
        excluded = frozenset(excluded)
        if excluded not in self._runs:
            t0 = time.perf_counter()
            obs = self.obs[~self.obs["sat"].astype(str).isin(sorted(excluded))] if excluded else self.obs
            aided = self.runner(dataclasses.replace(self.sim, gnss=obs.reset_index(drop=True)), self.cfg)
            self.seconds += time.perf_counter() - t0
            self.add(aided, excluded)
        return self._runs[excluded]

    def add(self, aided, excluded=frozenset()) -> None:
        """Take an aided run already made (compare's own full filter) as the bank's filter excluding
        ``excluded``, read at the receiver epochs (the IMU sample of each epoch, after its update)."""
        k = np.minimum(np.searchsorted(aided.t, self.t_ep - 1e-9), len(aided.t) - 1)
        pos = aided.setup.layout.POS
        inn = aided.innovations
        g = inn[inn.sensor.astype(str).str.startswith("gnss_") & (inn.accepted == 0)]
        rej = {}
        for t, sen, nis in zip(g.t_s.to_numpy(float), g.sensor.astype(str), g.nis.to_numpy(float)):
            rej.setdefault(t, {})[sen[5:]] = nis
        r_e = c_we = None
        fn = getattr(aided, "frame_nav", None)
        if fn is not None:  # the wander frame: positions and level axes without latitude functions
            from ..wander import ecef_position

            w = np.asarray(fn, float)[k]
            r_e, c_we = ecef_position(w), w[:, :9].reshape(-1, 3, 3)
        self._runs[frozenset(excluded)] = FilterRun(frozenset(excluded), aided.nav[k, 0], aided.nav[k, 1],
                                                    aided.nav[k, 2], aided.sd[k][:, pos], aided.err["pos"][k],
                                                    tuple(rej.get(t, {}) for t in self.t_ep.tolist()), r_e, c_we)

    @property
    def n_runs(self) -> int:
        return len(self._runs)


def separation(base: FilterRun, sub: FilterRun, e) -> np.ndarray:
    """x_0 - x_k at epoch(s) e, north / east / down (m; Groves Eq. 2.119 about the full filter);
    in the wander-azimuth frame along the sub-filter's x_w, y_w, down, C_e^w (r_0 - r_k) (the axes
    of the filters' sigmas; regular over a pole, where lat / lon differences are not)."""
    if base.r_e is not None:
        return np.einsum("...ij,...j->...i", sub.c_we[e], base.r_e[e] - sub.r_e[e])
    dn, de, dd = earth.local_ned_offset(base.lat[e], base.lon[e], base.alt[e], sub.lat[e], sub.lon[e], sub.alt[e])
    return np.stack([dn, de, dd], axis=-1)


@dataclass(frozen=True)
class EpochTest:
    sats: tuple
    ratio: np.ndarray    # (K, 3) |d_k,q| / T_k,q
    norm: np.ndarray     # (K, 3) d_k,q / sqrt(B_k,qq): N(0, 1) fault-free
    detected: bool
    candidate: str       # "" if none
    hpl_m: float
    vpl_m: float
    detector: str = ""   # "ss" (separation), "gate" (the filter's innovation test), "" none
    ranked: tuple = ()   # exclusion candidates, most likely first
    ratio_multi: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 3)))  # pair / constellation modes
    p_nm: float = 0.0    # the prior of the unmonitored fault modes of the epoch (state_modes)
    n_modes: int = 0     # fault modes tested (sub-filters)


def state_modes(bank: FilterBank, excluded: frozenset, tracked, icfg: IntegrityConfig):
    """(FaultModes, n_all) of the monitor's state excluding ``excluded`` at an epoch with the
    satellites ``tracked``: with the exclusion levels, the modes are determined once for the
    epoch's n_all satellites (tracked or excluded; P_nm then counts once, in the detection
    state); without them (the bank before this change) for the state's own satellites."""
    n_all = len(set(tracked) | set(excluded))
    own = [s for s in tracked if s not in excluded]
    k = n_all if icfg.exclusion_levels else len(own)
    n_sys = len({s[0] for s in (tracked if icfg.exclusion_levels else own)})
    return fault_modes(k, n_sys, icfg.p_sat, icfg.p_const, icfg.p_nm_max), n_all


def state_budget(icfg: IntegrityConfig, bud: dict, n_all: int, n_excluded: int, p_nm: float) -> tuple:
    """(PHMI_hor, PHMI_vert, P_nm) the levels of a state solve for (module docstring "Exclusion
    levels"): the detection state (nothing excluded) (1 - f) PHMI less P_nm; a state after an
    exclusion f PHMI / N_exc, N_exc = exclusion_outcomes(n_all, max_exclusions) (Blanch, Walter &
    Enge 2017: a budget pre-allocated to the exclusion outcomes, split by the union bound over
    them). Without ``exclusion_levels`` every state the whole PHMI less its own P_nm (as before)."""
    ph, pv = bud["phmi_hor"], bud["phmi_vert"]
    if not icfg.exclusion_levels:
        return ph, pv, p_nm
    n_out = exclusion_outcomes(n_all, icfg.max_exclusions)
    f = icfg.p_hmi_exc_fraction if n_out else 0.0
    if n_excluded == 0:
        return ph * (1.0 - f), pv * (1.0 - f), p_nm
    return ph * f / n_out, pv * f / n_out, 0.0


def _modes(bank, excluded, sats, tracked, icfg, levels):
    """(modes, priors, FaultModes, n_all) of a state: the single satellites first (prior p_sat),
    then with the levels the pair / constellation modes its fault-mode determination needs."""
    modes, prior = [frozenset((x,)) for x in sats], [icfg.p_sat] * len(sats)
    fm, n_all = state_modes(bank, excluded, tracked, icfg)
    if levels:
        for m, p in multi_modes(sats, excluded, fm, icfg, bank.all_sats).items():
            if len(m) == 1 and next(iter(m)) in sats:
                prior[sats.index(next(iter(m)))] += p
            elif len(m) >= 1:
                modes.append(m)
                prior.append(p)
    return modes, np.array(prior), fm, n_all


def epoch_test(bank: FilterBank, excluded: frozenset, sats, e: int, icfg: IntegrityConfig, bud: dict,
               levels: bool = True) -> EpochTest:
    """The separation test and the levels of the filter excluding ``excluded`` against its
    sub-filters for ``sats`` at epoch e (module docstring): one sub-filter per satellite, and
    with ``levels`` one per pair / constellation mode its fault-mode determination needs (tested
    and in the levels; the exclusion candidates are the single satellites)."""
    base = bank.run(excluded)
    tracked = tuple(sats)
    sats = tuple(s for s in sats if s not in excluded)
    s0 = base.sd[e]
    modes, prior, fm, n_all = _modes(bank, excluded, sats, tracked, icfg, levels)
    ph, pv, p_nm = state_budget(icfg, bud, n_all, len(excluded), fm.p_nm)
    if not sats:  # nothing to monitor: the fault-free term alone
        lv = itg.ss_protection_levels(np.diag(s0**2), np.zeros((0, 3, 3)), np.zeros(0), np.zeros((0, 3)),
                                      ph, pv) if levels else None
        z = np.zeros((0, 3))
        return EpochTest(sats, z, z, False, "", lv.hpl_m if lv else np.nan, lv.vpl_m if lv else np.nan)
    subs = [bank.run(excluded | m) for m in modes]
    d = np.array([separation(base, r, e) for r in subs])
    sk = np.array([r.sd[e] for r in subs])
    braw = sk**2 - s0**2  # B_k = P_k - P_0 (Brenner 1996): >= 0 for a filter of a subset of the measurements
    bdiag = np.maximum(braw, 0.0)  # 0 exactly before the satellite's first use (the same arithmetic), rounding about it
    # a sub-filter more confident than the full filter beyond rounding is no subset filter (a
    # gate-health step acted in one of them, measurements.recovery): its mode's separation has
    # no known covariance, so the level it enters is unbounded (the epoch unavailable, not an alert)
    inconsistent = braw < -1e-9 * s0**2
    T = itg.ss_thresholds(bdiag[:, :, None] * np.eye(3), bud["pfa_hor"], bud["pfa_vert"])  # P_FA over all modes
    ratio_all = np.divide(np.abs(d), T, out=np.zeros_like(d), where=T > 0)
    k = len(sats)
    ratio = ratio_all[:k]
    norm = np.divide(d[:k], np.sqrt(bdiag[:k]), out=np.zeros_like(d[:k]), where=bdiag[:k] > 0)
    det = bool(np.any(ratio_all > 1.0))
    cand = sats[int(np.argmax(ratio.max(axis=1)))] if det else ""
    rej = _innovation_detections(base, sats, e, innovation_threshold(bud["pfa_innov"], len(sats)),
                                 icfg.innov_persistence)
    detector = "ss" if det else ""
    order = [sats[i] for i in np.argsort(-ratio.max(axis=1), kind="stable")]
    if not det and rej:  # the per-satellite innovation test (the filter's chi-square gate) rejected a block
        det, cand, detector = True, max(rej, key=rej.get), "gate"
        order = sorted(rej, key=rej.get, reverse=True) + [x for x in order if x not in rej]
    hpl = vpl = np.nan
    if levels:
        pk = np.array([np.diag(np.maximum(x, s0) ** 2) for x in sk])
        lv = itg.ss_protection_levels(np.diag(s0**2), pk, prior, T, ph, pv, p_nm)
        hpl = math.inf if inconsistent[:, :2].any() else lv.hpl_m
        vpl = math.inf if inconsistent[:, 2].any() else lv.vpl_m
    return EpochTest(sats, ratio, norm, det, cand, hpl, vpl, detector, tuple(order) if det else (),
                     ratio_all[k:], fm.p_nm, len(modes))


def _innovation_detections(base: FilterRun, sats, e: int, thr: float, persistence: int) -> dict:
    """{satellite: NIS} of the blocks of epoch e that the filter's gate rejected with NIS > thr
    (the integrity innovation test, module docstring) at this epoch and the persistence - 1
    epochs before it: a fault persists, a single-epoch excursion (the heavy-tailed multipath
    spikes of recorded logs: 1 % of the walk's blocks beyond the 1e-4 chi-square quantile) does
    not. Persistence only removes detections, so the per-epoch budget stays an upper bound."""
    if not base.rejected or e + 1 < persistence:
        return {}
    out = {}
    for s, v in base.rejected[e].items():
        if s in sats and all(base.rejected[e - i].get(s, 0.0) > thr for i in range(persistence)):
            out[s] = v
    return out


def hypotheses(bank: FilterBank) -> list:
    """The satellites monitored at each receiver epoch: those tracked then, or through an
    outage those of the last epoch with any (coasting)."""
    by = bank.obs.groupby("t_s")["sat"].agg(lambda s: tuple(sorted(s.astype(str))))
    out, last = [], ()
    for t in bank.t_ep:
        last = by.get(t, ()) or last
        out.append(last)
    return out


def _exclusion(bank, excluded, res: EpochTest, sats, e, icfg, bud) -> tuple:
    """The satellites to exclude at epoch e after the detection ``res`` of the filter excluding
    ``excluded`` (module docstring, "exclusion"), () when the fault is not isolated (an alert).

    One fault: exactly one of the leading candidates c whose sub-filter passes its own test.
    Two faults (sequential FDE, the second level of Brenner 1996's exclusion and of the ADD's
    exclusion of subsets, Blanch et al. 2015 Sec. VI): when no single sub-filter is consistent,
    each leading candidate's sub-filter is the monitor's filter for a moment and names its own
    candidate c2 (the largest separation ratio against its sub-filters (c, j), or its
    innovation test); the pair {c, c2} is confirmed when the filter without both passes the test
    against its own sub-filters (c, c2, j). Accepted when exactly one distinct pair is confirmed
    (the uniqueness rule of one fault), and only within ``max_exclusions``. A gate detection
    names its satellite: every sub-filter rejected that block too, so only its own sub-filter
    (and its pairs) is tried."""
    cands = res.ranked[:1] if res.detector == "gate" else res.ranked[:icfg.max_candidates]
    tests = {c: epoch_test(bank, excluded | {c}, sats, e, icfg, bud, levels=False) for c in cands}
    ok = [c for c in cands if not tests[c].detected]
    if len(ok) == 1:
        return (ok[0],)
    if ok or len(excluded) + 2 > icfg.max_exclusions:
        return ()  # two consistent single exclusions (not isolated yet), or no room for a pair
    pairs = set()
    for c in cands:
        for c2 in tests[c].ranked[:1] if tests[c].detector == "gate" else tests[c].ranked[:icfg.max_candidates]:
            if c2 != c and not epoch_test(bank, excluded | {c, c2}, sats, e, icfg, bud, levels=False).detected:
                pairs.add(frozenset((c, c2)))
    if len(pairs) != 1:
        return ()
    (pair,) = pairs
    return tuple(sorted(pair, key=lambda x: (x not in cands, cands.index(x) if x in cands else 0)))


def monitor(bank: FilterBank, icfg: IntegrityConfig):
    """The epoch-by-epoch monitor (module docstring). Returns (table, events): the per-epoch
    DataFrame of integrity.csv and the list of detection / exclusion events (dicts)."""
    import pandas as pd

    t = bank.t_ep
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    bud = icfg.budgets(dt)
    hyp = hypotheses(bank)
    excluded, events, modes = frozenset(), [], []
    t_obs = set(bank.obs["t_s"].to_numpy(float).tolist())
    rows = []
    e = 0
    while e < len(t):
        res = epoch_test(bank, excluded, hyp[e], e, icfg, bud)
        first_det, detector = res.detected, res.detector
        new_excl = ""
        while res.detected and len(excluded) < icfg.max_exclusions:
            # exclusion only when exactly one of the leading candidates (or, for two faults, one
            # pair) is consistent (the unique exclusion of raim.snapshot_fde's require_unique):
            # otherwise the fault is not isolated yet (alert; tried again at the next epoch, the
            # runs cached). _exclusion's docstring.
            ok = _exclusion(bank, excluded, res, hyp[e], e, icfg, bud)
            if not ok:
                break
            for c in ok:
                events.append({"t_s": float(t[e]), "event": "exclusion", "sat": c, "detector": res.detector,
                               **({"pair": " ".join(ok)} if len(ok) == 2 else {})})
            excluded, new_excl = excluded | set(ok), " ".join(ok)
            res = epoch_test(bank, excluded, hyp[e], e, icfg, bud)
        if res.detected and not new_excl and res.detector == "gate":
            # the innovation test alone, not isolated: the block was not used and the solution
            # passed the separation test, so no alert (the gate's own false rejections, 1 -
            # gate_probability a block, would otherwise be alerts)
            res = dataclasses.replace(res, detected=False)
        if res.detected:
            events.append({"t_s": float(t[e]), "event": "alert", "sat": res.candidate, "detector": res.detector})
        base = bank.run(excluded)
        rows.append(_row(t[e], res, first_det, detector, new_excl, excluded, base.err[e], float(t[e]) in t_obs))
        modes.append((res.p_nm, res.n_modes, len(res.sats)))
        e += 1
    df = pd.DataFrame(rows)
    df.attrs["fault_modes"] = FrozenRows(modes)  # per epoch (P_nm, modes tested, satellites): the summary's fault_modes
    _add_unprotected(df, bank, hyp, icfg, bud)
    _add_limits(df, icfg)
    return df, events


class FrozenRows(tuple):
    """A tuple of immutable rows that deep-copies as itself: pandas deep-copies a frame's attrs
    into every frame or column derived from it, which for the monitor's per-epoch fault-mode rows
    cost more than the column operations themselves."""

    __slots__ = ()

    def __deepcopy__(self, memo):
        return self


def _row(t, res: EpochTest, first_det, detector, new_excl, excluded, err, gnss_epoch) -> dict:
    r = np.concatenate([res.ratio, res.ratio_multi]) if res.ratio_multi.size else res.ratio
    rh = r[:, :2].max() if r.size else 0.0
    rv = r[:, 2].max() if r.size else 0.0
    return {"t_s": float(t), "gnss": int(gnss_epoch), "n_sub": len(res.sats), "hpl_m": res.hpl_m, "vpl_m": res.vpl_m,
            "ss_ratio_h": float(rh), "ss_ratio_v": float(rv), "detected": int(first_det), "detector": detector,
            "alert": int(res.detected), "candidate": res.candidate, "excluded_now": new_excl,
            "excluded": " ".join(sorted(excluded)), "h_err_m": float(np.hypot(err[0], err[1])),
            "v_err_m": float(abs(err[2]))}


def _add_unprotected(df, bank, hyp, icfg, bud):
    """The full filter without fault exclusion (what the solution would be with no monitor):
    its error and its own levels, for the ramp's time to alert."""
    base = bank.run(frozenset())
    df["h_err_nofde_m"] = np.hypot(base.err[:, 0], base.err[:, 1])
    df["v_err_nofde_m"] = np.abs(base.err[:, 2])
    same = df["excluded"].to_numpy() == ""
    hpl, vpl = df["hpl_m"].to_numpy().copy(), df["vpl_m"].to_numpy().copy()
    for e in np.flatnonzero(~same):
        r = epoch_test(bank, frozenset(), hyp[e], e, icfg, bud)
        hpl[e], vpl[e] = r.hpl_m, r.vpl_m
    df["hpl_nofde_m"], df["vpl_nofde_m"] = hpl, vpl


def _add_limits(df, icfg):
    ph = icfg.phase_at(df["t_s"].to_numpy())
    df["phase"] = ph
    df["hal_m"] = [itg.alert_limit(p).hal_m for p in ph]
    df["val_m"] = [itg.alert_limit(p).val_m if itg.alert_limit(p).val_m is not None else np.nan for p in ph]
    ok = (df["hpl_m"] <= df["hal_m"]) & ((df["vpl_m"] <= df["val_m"]) | df["val_m"].isna())
    df["available"] = (ok & (df["alert"] == 0)).astype(int)


def run_integrity(sim, cfg, aided, icfg: IntegrityConfig, runner):
    """The monitor of a compare run: the bank around compare's own full filter ``aided``
    (``runner``: pipeline.aided_from_sim). Returns (integrity.csv's DataFrame, summary.json's
    ``integrity`` block)."""
    bank = FilterBank(sim, cfg, runner)
    bank.add(aided)
    t0 = time.perf_counter()
    df, events = monitor(bank, icfg)
    wall = time.perf_counter() - t0
    return df, integrity_summary(df, events, bank, icfg, getattr(sim.scenario, "gnss_faults", ()), wall)


def _windows(mask) -> list:
    """[start, stop) index pairs of the True runs of a boolean array."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    d = np.flatnonzero(np.diff(m.astype(int)))
    return list(zip(d[::2].tolist(), d[1::2].tolist()))


def stanford(df) -> dict:
    """Stanford counts (integrity.stanford_counts) of the horizontal and vertical errors against
    HPL / VPL and each epoch's alert limits (summed over the phases; vertical only where the
    phase has a VAL), and the epochs with error > PL and no alert whatever the limit."""
    out = {}
    alert = df["alert"].to_numpy(bool)
    for ax, err, pl, al in (("horizontal", "h_err_m", "hpl_m", "hal_m"), ("vertical", "v_err_m", "vpl_m", "val_m")):
        tot = dict.fromkeys(itg.STANFORD_REGIONS, 0)
        for lim, g in df[df[al].notna()].groupby(al):
            c = itg.stanford_counts(g[err], g[pl], float(lim), g["alert"].to_numpy(bool))
            tot = {k: tot[k] + c[k] for k in tot}
        tot["error_above_pl_unalerted"] = int(np.sum((df[err] > df[pl]).to_numpy() & ~alert))
        tot["max_error_over_pl"] = float((df[err] / df[pl]).max()) if len(df) else None
        out[ax] = tot
    return out


def fault_response(df, events, faults) -> list:
    """Per injected fault: the first alert / exclusion after its start (s after the start), the
    satellite excluded, and when the unprotected full filter's error (no exclusion) first exceeds
    its own HPL / VPL, against the time to alert of the phase at the fault's start."""
    t = df["t_s"].to_numpy()
    out = []
    for f in faults:
        after = [ev for ev in events if ev["t_s"] >= f.start_s]
        det = next((ev["t_s"] for ev in after), None)
        exc_all = [ev for ev in after if ev["event"] == "exclusion"]  # its own satellite's, else the first
        exc = next((ev for ev in exc_all if ev["sat"] == f.sat), exc_all[0] if exc_all else None)
        over = (df["h_err_nofde_m"] > df["hpl_nofde_m"]) | (df["v_err_nofde_m"] > df["vpl_nofde_m"])
        k = np.flatnonzero(over.to_numpy() & (t >= f.start_s))
        t_pl = float(t[k[0]]) if k.size else None
        phase = str(df["phase"].to_numpy()[min(np.searchsorted(t, f.start_s), len(t) - 1)])
        tta = dict(TIME_TO_ALERT_S)[phase]
        out.append({"kind": f.kind, "sat": f.sat, "start_s": f.start_s, "size_m": f.size_m, "rate_mps": f.rate_mps,
                    "detection_after_s": None if det is None else det - f.start_s,
                    "exclusion_after_s": None if exc is None else exc["t_s"] - f.start_s,
                    "excluded_sat": None if exc is None else exc["sat"],
                    "unprotected_error_above_pl_after_s": None if t_pl is None else t_pl - f.start_s,
                    "phase": phase, "time_to_alert_s": tta,
                    "detected_before_error_above_pl": det is not None and (t_pl is None or det < t_pl)})
    return out


def coasting(df) -> list:
    """Per receiver outage (epochs without any observation): the levels at its start and end
    and, per ICAO phase, the time from its start until HPL / VPL first exceed the phase's alert
    limits (integrity.time_available_s; the whole outage when they never do)."""
    out = []
    for a, b in _windows(df["gnss"].to_numpy() == 0):
        if a == 0:
            continue  # before the first epoch: no filter level yet
        g = df.iloc[a - 1:b]  # from the last epoch with satellites
        t = g["t_s"].to_numpy()
        out.append({"start_s": float(t[0]), "duration_s": float(t[-1] - t[0]),
                    "hpl_start_m": float(g["hpl_m"].iloc[0]), "vpl_start_m": float(g["vpl_m"].iloc[0]),
                    "hpl_end_m": float(g["hpl_m"].iloc[-1]), "vpl_end_m": float(g["vpl_m"].iloc[-1]),
                    "time_available_s": {a.phase: itg.time_available_s(t, g["hpl_m"], g["vpl_m"], a.phase)
                                         for a in itg.ALERT_LIMITS}})
    return out


def integrity_summary(df, events, bank, icfg, faults=(), wall_s=float("nan")) -> dict:
    """summary.json's ``integrity`` block."""
    dt = float(np.median(np.diff(df["t_s"]))) if len(df) > 1 else 1.0
    ph = df["phase"].to_numpy()
    return {
        "config": dataclasses.asdict(icfg), "per_epoch": icfg.budgets(dt), "epochs": int(len(df)),
        "bank": {"filter_runs": bank.n_runs, "satellites": int(bank.obs["sat"].nunique()),
                 "run_seconds": bank.seconds, "monitor_seconds": wall_s},
        "detections": int(df["detected"].sum()), "alerts": int(df["alert"].sum()),
        "exclusions": [ev for ev in events if ev["event"] == "exclusion"],
        "first_events": events[:20],
        "availability": {p: float(df["available"][ph == p].mean()) for p in dict.fromkeys(ph)},
        "availability_by_operation": {a.phase: itg.availability(df["hpl_m"], df["vpl_m"], a.phase)
                                      for a in itg.ALERT_LIMITS},
        "stanford": stanford(df), "faults": fault_response(df, events, faults), "coasting": coasting(df),
        "fault_modes": fault_modes_summary(df, icfg),
    }


def fault_modes_summary(df, icfg) -> dict:
    """summary.json's ``fault_modes``: what the levels protect against (module docstring "Fault
    modes"): the epochs whose state monitored pairs or constellations (more modes than
    satellites), the largest P_nm taken off the budget, and the exclusion budget."""
    fm = df.attrs.get("fault_modes", [])
    multi = sum(1 for _, n, k in fm if n > k)
    return {"epochs_with_multi_fault_modes": multi, "max_modes": max((n for _, n, _ in fm), default=0),
            "max_p_nm": max((p for p, _, _ in fm), default=0.0), "p_nm_max": icfg.p_nm_max,
            "p_nm_taken_off_budget": True, "exclusion_levels": icfg.exclusion_levels,
            "p_hmi_exc_fraction": icfg.p_hmi_exc_fraction if icfg.exclusion_levels else 0.0}


def integrity_line(s: dict) -> str:
    """The console line of ``irsfusion compare`` for the ``integrity`` summary block."""
    st = s["stanford"]
    exc = ", ".join(f"{e['sat']} at {e['t_s']:g} s ({e['detector']})" for e in s["exclusions"]) or "none"
    av = ", ".join(f"{k} {100 * v:.1f} %" for k, v in s["availability"].items())
    return (f"integrity: {s['bank']['filter_runs']} filter runs; {s['alerts']} alert epochs; exclusions {exc}; "
            f"available {av}; error > PL unalerted h {st['horizontal']['error_above_pl_unalerted']} / "
            f"v {st['vertical']['error_above_pl_unalerted']}, hazardously misleading h "
            f"{st['horizontal']['hazardously_misleading']} / v {st['vertical']['hazardously_misleading']}")
