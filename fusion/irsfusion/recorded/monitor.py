"""Running the sub-filter bank integrity monitor of a run file (:mod:`irsfusion.recorded.integrity`
parses its ``[logs] ubx``, ``[tight]``, ``[integrity]`` and ``[[faults]]``): the raw u-blox log
read, the tight filter prepared on its observations and the bank run, as
``benchmarks/integrity_walk.py`` (:func:`irsfusion.gnss.logintegrity.run_log_integrity`)."""

from __future__ import annotations

import dataclasses

from ..config import ConfigError, where

__all__ = ["raw_inputs", "run_log_monitor"]


def raw_inputs(rf):
    """(the :func:`irsfusion.gnss.ubx.read_ubx` log of ``[logs] ubx``, its :func:`spp.run_spp`
    result): the tight filter's observations and ephemerides, NAV-PVT the reference."""
    from ..gnss import spp, ubx

    log = ubx.read_ubx(rf.ubx_path)
    if log["pvt"] is None or not len(log["pvt"]):
        raise ConfigError(f"{where(rf.path, 'logs', 'ubx')}: {rf.ubx_path} has no NAV-PVT (the monitor's reference)")
    return log, spp.run_spp(log["obs"], log["ephemerides"], spp.SppConfig(), klobuchar=log["klobuchar"])


def run_log_monitor(rf, say=lambda *a: None, inputs=None):
    """The monitor of a run file with ``[integrity]`` (module docstring): (integrity.csv's
    DataFrame, summary.json's ``integrity`` block with ``tight``, the filter's settings). The
    errors are against the log's NAV-PVT less its constant offset
    (:func:`irsfusion.gnss.logintegrity.reference_offset`, 1 s after the navigation start, as
    benchmarks/integrity_walk.py). ``inputs``: :func:`raw_inputs` already read."""
    from ..gnss import logintegrity, logtight
    from ..sensors.gnss_raw import GnssConfig

    say("integrity: reading the raw GNSS log and the SPP")
    log, res = inputs if inputs is not None else raw_inputs(rf)
    tc = rf.tight
    gcfg = GnssConfig(doppler_sigma_mps=tc.doppler_sigma_mps, range_bias_states=tc.range_bias_states)
    lt = logtight.prepare_log_tight(rf, log, res, gcfg, tc.clock, tc.systems, None, tc.cn0_min_dbhz, rf.faults,
                                    tc.isb, fault_where=(str(rf.path), "[[faults]]"))
    off = logintegrity.reference_offset(res, log["pvt"], float(lt.T[0]) + 1.0)
    say(f"integrity: sub-filter bank, one tight filter per satellite ({lt.obs['sat'].nunique()} satellites)")
    df, s, _ = logintegrity.run_log_integrity(lt, log["pvt"], rf.integrity, rf.faults, off)
    s["tight"] = {**dataclasses.asdict(tc), "reference_offset_ned_m": off.tolist(),
                  "satellites": sorted(lt.obs["sat"].astype(str).unique().tolist()),
                  "t_nav_start_s": float(lt.T[0])}
    return df, s
