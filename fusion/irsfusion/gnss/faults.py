"""Faults injected into simulated raw GNSS observations (the integrity monitor's test cases).

A scenario's ``[[gnss_fault]]`` tables, applied to the observation table of
:func:`irsfusion.sensors.gnss_raw.simulate_gnss` after the nominal errors (so a fault never
changes any random draw; a scenario without faults is byte-identical). Kinds, after the fault
models of the ARAIM and RAIM literature (Walter & Enge 1995; Blanch et al. 2015; the
satellite clock run-off of the GPS SPS PS 2020 Sec. 3.4.1 "major service failure"):

``step``
    pseudorange += size_m on satellite ``sat`` from start_s (Doppler unchanged).
``ramp``
    pseudorange += rate_mps (t - start_s): the slowly growing code error of the RAIM / ARAIM
    literature (Walter & Enge 1995; Blanch et al. 2015), hard to detect while it is small.
    With ``doppler = true`` the pseudorange rate += rate_mps too, as a satellite clock run-off
    (its frequency error) gives; the Doppler noise being ~0.05 m/s, the per-satellite innovation
    gate then rejects a 1 m/s ramp at its first epoch.
``clock_jump``
    every pseudorange += size_m from start_s: a receiver clock phase jump (common to all
    satellites; ``sat`` ignored).
``constellation``
    every pseudorange += size_m + rate_mps (t - start_s) (Doppler += rate_mps with
    ``doppler = true``): a whole-
    constellation bias (a common error, which a GPS-only receiver cannot tell from its clock).

``duration_s`` (default: to the end) ends the fault; two tables give two simultaneous faults.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["GnssFault", "apply_faults", "FaultWindows", "FAULT_KINDS"]

FAULT_KINDS = ("step", "ramp", "clock_jump", "constellation")


@dataclass(frozen=True)
class GnssFault:
    """One injected fault (module docstring). SI units: m, m/s, s."""

    kind: str
    start_s: float
    sat: str = ""
    size_m: float = 0.0
    rate_mps: float = 0.0
    duration_s: float = math.inf
    doppler: bool = False  # a ramp's rate also on the pseudorange rate (a clock run-off)

    def validate(self):
        if self.kind not in FAULT_KINDS:
            raise ValueError(f"kind: one of {', '.join(FAULT_KINDS)}, got {self.kind!r}")
        if self.kind in ("step", "ramp") and not self.sat:
            raise ValueError(f"kind = {self.kind!r} needs sat (e.g. \"G05\")")
        if not (self.start_s >= 0 and self.duration_s > 0):
            raise ValueError(f"start_s >= 0 and duration_s > 0 needed, got {self.start_s}, {self.duration_s}")
        if self.kind == "step" and self.size_m == 0 or self.kind == "ramp" and self.rate_mps == 0:
            raise ValueError(f"kind = {self.kind!r}: a zero fault (size_m / rate_mps)")


def fault_errors(fault: GnssFault, t_s, sat):
    """(pseudorange error m, pseudorange-rate error m/s) of one fault on observation rows
    (t_s, sat), zero outside [start_s, start_s + duration_s) and off its satellite."""
    t = np.asarray(t_s, float)
    on = (t >= fault.start_s) & (t < fault.start_s + fault.duration_s)
    if fault.kind in ("step", "ramp"):
        on &= np.asarray(sat).astype(str) == fault.sat
    dt = t - fault.start_s
    if fault.kind in ("step", "clock_jump"):
        return np.where(on, fault.size_m, 0.0), np.zeros_like(t)
    rate = np.where(on & fault.doppler, fault.rate_mps, 0.0)
    if fault.kind == "ramp":
        return np.where(on, fault.rate_mps * dt, 0.0), rate
    return np.where(on, fault.size_m + fault.rate_mps * dt, 0.0), rate


def apply_faults(obs, faults, name: str = "scenario", table: str = "[[gnss_fault]]", check: bool = True):
    """The observation table with the faults added to ``pr_m`` and ``prr_mps`` (a new
    DataFrame; ``obs`` is not changed). A step or ramp on a satellite never tracked in the
    fault's window raises ConfigError naming the fault (a silent no-op would hide a typo);
    ``check = False`` leaves that test to the caller (a streamed run, whose chunks each hold part
    of the window: :class:`FaultWindows`). Row by row, so a chunk's rows get the whole table's."""
    if not faults:
        return obs
    out = obs.copy()
    t, sat = out["t_s"].to_numpy(float), out["sat"].astype(str).to_numpy()
    pr, prr = out["pr_m"].to_numpy(float).copy(), out["prr_mps"].to_numpy(float).copy()
    for i, f in enumerate(faults):
        if check and f.kind in ("step", "ramp"):
            tracked = tracked_in_window(f, t, sat)
            if f.sat not in tracked:
                raise untracked_error(name, i, f, tracked, table)
        d_pr, d_prr = fault_errors(f, t, sat)
        pr += d_pr
        prr += d_prr
    out["pr_m"], out["prr_mps"] = pr, prr
    return out


def tracked_in_window(fault: GnssFault, t, sat) -> set:
    """The satellites of the observation rows (t, sat) inside the fault's window."""
    win = (np.asarray(t, float) >= fault.start_s) & (np.asarray(t, float) < fault.start_s + fault.duration_s)
    return set(np.asarray(sat).astype(str)[win].tolist())


def untracked_error(name, i, fault, tracked, table: str = "[[gnss_fault]]"):
    """The ConfigError of a step or ramp on a satellite not tracked in its window (fault i, 0-based;
    ``table`` the file's table: a scenario's [[gnss_fault]], a run file's [[faults]])."""
    from ..config import ConfigError

    return ConfigError(f"{name}: {table} {i + 1}: satellite {fault.sat!r} is not tracked between "
                       f"{fault.start_s} s and {fault.start_s + fault.duration_s} s (tracked then: "
                       f"{', '.join(sorted(tracked)) or 'none'})")


class FaultWindows:
    """The tracked-satellite test of :func:`apply_faults` over a streamed run's chunks: each
    chunk's rows are added (:meth:`add`, up to the chunk's end time), and a step or ramp whose
    window has closed without its satellite raises the whole run's ConfigError then (or at the
    run's end, ``final``), as soon as the chunks have shown the whole window."""

    def __init__(self, faults, name: str):
        self.faults, self.name = tuple(faults), name
        self.tracked = [set() for _ in self.faults]
        self.open = [f.kind in ("step", "ramp") for f in self.faults]

    def add(self, obs, t_end: float, final: bool = False) -> None:
        t, sat = obs["t_s"].to_numpy(float), obs["sat"].astype(str).to_numpy()
        for i, f in enumerate(self.faults):
            if not self.open[i]:
                continue
            self.tracked[i] |= tracked_in_window(f, t, sat)
            if f.sat in self.tracked[i]:
                self.open[i] = False
            elif final or f.start_s + f.duration_s <= t_end:
                raise untracked_error(self.name, i, f, self.tracked[i])
