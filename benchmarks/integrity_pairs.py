"""Two simultaneous pseudorange ramps on two satellites (issue 29): detection and exclusion
times of the sub-filter bank's sequential FDE (gnss.ssbank._exclusion: one fault, else the pair
named by a candidate's own sub-filter and confirmed by the sub-filter without both) for a few
pairs, on scenarios/sat_ramp.toml (the 4-minute departure of tight_mc, 7 satellites) with its
one ramp replaced by two ramps of the same rate from 100 s. Prints a Markdown table: per pair
the first detection, each satellite's exclusion (s after the start) and whether it came as a
pair, the alert epochs, the epochs whose error exceeds its level without an alert (misleading),
the largest error / level, and when the unprotected full filter's error first exceeds its own
level (the reference for the time to alert, 10 s at NPA).

    python benchmarks/integrity_pairs.py                     # 1 m/s, four pairs (~4-8 minutes)
    python benchmarks/integrity_pairs.py --rates 0.5,1 --pairs G05-G10,G04-G17
"""

from __future__ import annotations

import argparse
import copy
import pathlib
import time

from irsfusion import pipeline
from irsfusion.config import load_toml
from irsfusion.scenario import scenario_from_mapping

ROOT = pathlib.Path(__file__).resolve().parents[1]
START_S = 100.0


def _fmt(x):
    return "-" if x is None else f"{x:g}"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rates", default="1")
    ap.add_argument("--pairs", default="G05-G10,G10-G24,G04-G17,G11-G23")
    a = ap.parse_args()
    base = load_toml(ROOT / "scenarios" / "sat_ramp.toml")
    print("| pair | ramp (m/s) | first detection after (s) | detector | exclusions (s after start) | as a pair | "
          "alert epochs | misleading epochs h / v | max h err / HPL, v err / VPL | unprotected error > PL after (s) | "
          "filter runs | seconds |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for pair in a.pairs.split(","):
        sats = pair.split("-")
        for r in (float(x) for x in a.rates.split(",")):
            d = copy.deepcopy(base)
            d["gnss_fault"] = [{"kind": "ramp", "sat": s, "start_s": START_S, "rate_mps": r} for s in sats]
            t0 = time.perf_counter()
            res = pipeline.run_compare(scenario_from_mapping(d), components=False)
            wall = time.perf_counter() - t0
            s, df = res.summary["integrity"], res.integrity
            fr = s["faults"]
            det = min((f["detection_after_s"] for f in fr if f["detection_after_s"] is not None), default=None)
            dtr = next((ev["detector"] for ev in s["first_events"] if ev["t_s"] >= START_S), "-")
            exc = ", ".join(f"{e['sat']} +{e['t_s'] - START_S:g}" for e in s["exclusions"]) or "none"
            as_pair = "yes" if any("pair" in e for e in s["exclusions"]) else "no"
            st = s["stanford"]
            tpl = [f["unprotected_error_above_pl_after_s"] for f in fr if f["unprotected_error_above_pl_after_s"] is not None]
            print(f"| {pair} | {r:g} | {_fmt(det)} | {dtr} | {exc} | {as_pair} | {s['alerts']} | "
                  f"{st['horizontal']['error_above_pl_unalerted']} / {st['vertical']['error_above_pl_unalerted']} | "
                  f"{(df.h_err_m / df.hpl_m).max():.3f}, {(df.v_err_m / df.vpl_m).max():.3f} | "
                  f"{_fmt(min(tpl) if tpl else None)} | {s['bank']['filter_runs']} | {wall:.0f} |", flush=True)


if __name__ == "__main__":
    main()
