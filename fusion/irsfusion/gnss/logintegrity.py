"""The sub-filter bank integrity monitor (:mod:`irsfusion.gnss.ssbank`) on a recorded log: the
tight filter of :mod:`irsfusion.gnss.logtight` (the run file's IMU, the u-blox pseudoranges
and Doppler) run once with every satellite and once without each, the same epoch-by-epoch
monitor (separation test, the integrity innovation test, exclusion, HPL / VPL), and faults
injected into the recorded pseudoranges (:class:`irsfusion.gnss.faults.GnssFault`, start_s
after the navigation start: a ramp on one real satellite).

The error of each filter is against the log's reference (NAV-PVT, the receiver's RTK solution,
ellipsoidal heights) interpolated to the IMU sample of each receiver epoch (NaN outside its
span), less the reference's constant offset (the RTK base's unknown offset, ~8 m on the walk,
docs/gnss.md: :func:`reference_offset`, the SPP's mean error), so the Stanford counts of a
recorded log bound the error about an imperfect truth.
"""

from __future__ import annotations

import time

import numpy as np

from .. import earth
from ..state import ALT, LAT, LON
from . import ssbank
from .logtight import LogTight, WEEK_S, tight_run

__all__ = ["LogBank", "run_log_integrity", "reference_offset"]


class LogBank:
    """:class:`ssbank.FilterBank`'s interface (``obs``, ``all_sats``, ``t_ep``, ``run``, ``n_runs``,
    ``seconds``) over a prepared log: ``run(excluded)`` is the tight filter on the observations
    without those satellites, read at the IMU sample at or after each receiver epoch."""

    def __init__(self, lt: LogTight, reference, offset_ned=(0.0, 0.0, 0.0)):
        self.lt, self.ref = lt, reference
        self.offset = np.asarray(offset_ned, float)
        self.obs = lt.obs
        self.all_sats = tuple(sorted(set(lt.obs["sat"].astype(str))))  # the constellation modes' satellites
        self.t_ep = np.unique(lt.obs["t_s"].to_numpy(float))
        self.k = np.minimum(np.searchsorted(lt.T, self.t_ep - 1e-9), len(lt.T) - 1)
        self._runs: dict = {}
        self.seconds = 0.0
        self.clock_jumps: dict = {}  # excluded set -> the run's absorbed clock jumps

    def run(self, excluded=frozenset()) -> ssbank.FilterRun:
        excluded = frozenset(excluded)
        if excluded not in self._runs:
            t0 = time.perf_counter()
            obs = self.obs[~self.obs["sat"].astype(str).isin(sorted(excluded))].reset_index(drop=True)
            nav, sd, innov, setup, tight = tight_run(self.lt, obs)
            self.seconds += time.perf_counter() - t0
            self.clock_jumps[excluded] = list(tight.clock_jumps)
            self._runs[excluded] = self._filter_run(excluded, nav, sd, innov, setup.layout.POS)
        return self._runs[excluded]

    def _filter_run(self, excluded, nav, sd, innov, pos) -> ssbank.FilterRun:
        k, T = self.k, self.lt.T
        g = innov[innov.sensor.astype(str).str.startswith("gnss_") & (innov.accepted == 0)]
        rej = {}
        for t, sen, nis in zip(g.t_s.to_numpy(float), g.sensor.astype(str), g.nis.to_numpy(float)):
            rej.setdefault(t, {})[sen[5:]] = nis  # keyed by the IMU sample time of the update
        return ssbank.FilterRun(excluded, nav[k, LAT], nav[k, LON], nav[k, ALT], sd[k][:, pos],
                                self._errors(nav[k], T[k]), tuple(rej.get(t, {}) for t in T[k].tolist()))

    def _errors(self, nav, t_tow):
        """NED error (solution - reference, m) at the sample times (GPS time of week)."""
        ref = self.ref
        t_ref = ref["t_gps_s"].to_numpy(float) - self.lt.week * WEEK_S
        at = {c: np.interp(t_tow, t_ref, ref[c].to_numpy(float), left=np.nan, right=np.nan)
              for c in ("lat_deg", "lon_deg", "height_m")}
        # solution - reference (Groves Eq. 2.119), less the reference's constant offset
        dn, de, dd = earth.local_ned_offset(nav[:, LAT], nav[:, LON], nav[:, ALT], np.radians(at["lat_deg"]),
                                            np.radians(at["lon_deg"]), at["height_m"])
        return np.stack([dn, de, dd], axis=-1) - self.offset

    @property
    def n_runs(self) -> int:
        return len(self._runs)


def reference_offset(spp_result, reference, t_start):
    """The reference's constant offset (north, east, down m): the mean error of the SPP against
    it after t_start (GPS time of week). Every solution of the same pseudoranges carries it
    (docs/gnss.md: ~8 m on the walk, the RTK base's unknown offset), so the errors against the
    levels are taken about it."""
    from .evaluate import reference_errors

    sol = spp_result.solutions
    ep = sol[sol["t_gps_s"] - sol["week"] * WEEK_S > t_start]
    err = reference_errors(ep, reference)
    return np.array([err["dn_m"].mean(), err["de_m"].mean(), err["dd_m"].mean()])


def run_log_integrity(lt: LogTight, reference, icfg: ssbank.IntegrityConfig | None = None, faults=(),
                      offset_ned=(0.0, 0.0, 0.0), gate_under_monitor=True):
    """The monitor on a prepared log (module docstring): (integrity table, summary block, bank).
    ``faults`` only labels the fault response (the faults are in ``lt``'s observations, times
    after the navigation start: they are shifted to the log's time of week here); ``offset_ned``
    the reference's constant offset taken off the errors (:func:`reference_offset`);
    ``gate_under_monitor``: the filter's gate as under a scenario's ``[integrity]``
    (:meth:`ssbank.IntegrityConfig.filter_gate_probability`), else the run file's."""
    import dataclasses

    icfg = icfg or ssbank.IntegrityConfig()
    if gate_under_monitor:  # the tight filter's gate no tighter than the monitor's test (IntegrityConfig)
        t = np.unique(lt.obs["t_s"].to_numpy(float))
        dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
        c0 = lt.cfg0
        g = icfg.filter_gate_probability(dt, c0.gate_probability if c0.gnss_gate_probability is None
                                         else c0.gnss_gate_probability)
        lt = dataclasses.replace(lt, cfg0=dataclasses.replace(c0, gnss_gate_probability=g))
    bank = LogBank(lt, reference, offset_ned)
    t0 = time.perf_counter()
    df, events = ssbank.monitor(bank, icfg)
    wall = time.perf_counter() - t0
    t_start = float(lt.T[0])
    shifted = [dataclasses.replace(f, start_s=f.start_s + t_start) for f in faults]
    summary = ssbank.integrity_summary(df, events, bank, icfg, shifted, wall)
    summary["clock_jumps"] = bank.clock_jumps.get(frozenset(), [])
    return df, summary, bank
