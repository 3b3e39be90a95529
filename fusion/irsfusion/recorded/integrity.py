"""The sub-filter bank integrity monitor from a run file (issue 29): ``[logs] ubx`` (the
receiver's raw u-blox log: RXM-RAWX pseudoranges and Doppler, RXM-SFRBX ephemerides, NAV-PVT as
the reference), ``[tight]`` (the tight filter on those observations), ``[integrity]`` (the
monitor, :class:`irsfusion.gnss.ssbank.IntegrityConfig`) and ``[[faults]]`` (faults added to
the recorded pseudoranges: the keys of a scenario's ``[[gnss_fault]]``,
:class:`irsfusion.gnss.faults.GnssFault`, ``start_s`` in seconds after the navigation start).
``irsfusion run RUNFILE`` then runs the same monitor as ``benchmarks/integrity_walk.py``
(:func:`irsfusion.gnss.logintegrity.run_log_integrity`) after the run's own filters and writes
``integrity.csv`` and summary.json's ``integrity`` block. Errors name the file and the key or
the row (``faults[i]``, 0-based as a scenario's ``gnss_fault[i]``). This module parses the
tables (the run-file loader's layer); :mod:`irsfusion.recorded.monitor` runs the bank (it needs the
tight filter on recorded logs, which needs the loader: kept apart so no import circle forms)."""

from __future__ import annotations

import dataclasses

from ..config import ConfigError, from_mapping, where

__all__ = ["TightSection", "integrity_tables"]

TABLES = ("tight", "integrity", "faults")


@dataclasses.dataclass(frozen=True)
class TightSection:
    """A run file's ``[tight]`` table: the tight filter of the integrity bank
    (:func:`irsfusion.gnss.logtight.prepare_log_tight`)."""

    systems: tuple[str, ...] = ("G", "E")  # "G" GPS, "E" Galileo
    cn0_min_dbhz: float = 0.0  # C/N0 mask of the observations
    range_bias_states: bool = False  # one range-bias state per satellite (state.RB, RBE)
    doppler_sigma_mps: float = 0.1  # the walk's median receiver sigma_prr
    isb: bool = True  # an inter-system bias state with GPS and Galileo
    clock: str = "tcxo"  # receiver clock preset (gnss.clock)

    def validate(self):
        if not self.systems or any(s not in ("G", "E") for s in self.systems):
            raise ValueError(f"systems: a list of \"G\" and \"E\", got {list(self.systems)}")
        if not (self.cn0_min_dbhz >= 0 and self.doppler_sigma_mps > 0):
            raise ValueError("cn0_min_dbhz >= 0 and doppler_sigma_mps > 0 needed")


def integrity_tables(data: dict, path, ubx_path):
    """(TightSection | None, IntegrityConfig | None, faults tuple) of a run file's content; a
    ``[tight]``, ``[integrity]`` or ``[[faults]]`` table without ``[logs] ubx`` (the raw
    observations they need), or faults without ``[integrity]``, raise ConfigError."""
    from ..gnss.faults import GnssFault
    from ..gnss.ssbank import IntegrityConfig

    given = [k for k in TABLES if k in data]
    if not given:
        return None, None, ()
    if ubx_path is None:
        raise ConfigError(f"{where(path, given[0])}: needs [logs] ubx = \"...\" (the receiver's raw u-blox log)")
    tight = from_mapping(TightSection, data.get("tight", {}), path, "tight")
    icfg = from_mapping(IntegrityConfig, data["integrity"], path, "integrity") if "integrity" in data else None
    rows = data.get("faults", [])
    if not isinstance(rows, list) or not all(isinstance(r, dict) for r in rows):
        raise ConfigError(f"{where(path, None, 'faults')}: expected [[faults]] tables")
    faults = tuple(from_mapping(GnssFault, r, path, f"faults[{i}]") for i, r in enumerate(rows))
    if faults and icfg is None:
        raise ConfigError(f"{where(path, None, 'faults')}: [[faults]] are for the integrity monitor: add an "
                          "[integrity] table")
    return tight, icfg, faults
