"""Cost of the pair sub-filters of the integrity bank (issue 29; gnss.ssbank "Fault modes"): the
same fault-free flight monitored at the default p_sat 1e-5 (single satellites: K + 1 filter runs)
and at p_sat 1e-4 (P(two or more of K) above p_nm_max: every pair too, 1 + K + K(K-1)/2 runs),
optionally with p_const (one sub-filter per constellation). Prints a Markdown table: satellites,
filter runs, the bank's CPU time (time.process_time of the monitor, the filter runs included),
CPU per filter-epoch, the median HPL / VPL and the load average (the machine is shared).

    python benchmarks/integrity_pair_cost.py                      # tight_mc_gal, a 30-s hold
    python benchmarks/integrity_pair_cost.py --scenario tight_mc --hold-s 30 --segments 2
"""

from __future__ import annotations

import argparse
import copy
import os
import pathlib
import time

import numpy as np

from irsfusion import pipeline
from irsfusion.config import load_toml
from irsfusion.gnss import ssbank
from irsfusion.scenario import scenario_from_mapping
from irsfusion.simulate import simulate
from irsfusion.specs import Specs

ROOT = pathlib.Path(__file__).resolve().parents[1]


def measure(d, integrity):
    d = copy.deepcopy(d)
    d["integrity"] = integrity
    sc = scenario_from_mapping(d)
    sim = simulate(sc, specs=Specs.from_scenario(sc))
    bank = ssbank.FilterBank(sim, pipeline.filter_config(sc, None), pipeline.aided_from_sim)
    c0, w0 = time.process_time(), time.perf_counter()
    df, events = ssbank.monitor(bank, sc.integrity)
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    fm = df.attrs["fault_modes"]
    return {"sats": len(bank.all_sats), "runs": bank.n_runs, "cpu": cpu, "wall": wall, "epochs": len(df),
            "modes": max(n for _, n, _ in fm), "p_nm": max(p for p, _, _ in fm),
            "hpl": float(np.median(df["hpl_m"])), "vpl": float(np.median(df["vpl_m"])),
            "alerts": int(df["alert"].sum()), "load": os.getloadavg()[0]}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default="tight_mc_gal")
    ap.add_argument("--hold-s", type=float, default=30.0)
    ap.add_argument("--segments", type=int, default=1)
    ap.add_argument("--p-const", type=float, default=0.0)
    a = ap.parse_args()
    d = load_toml(ROOT / "scenarios" / f"{a.scenario}.toml")
    d["segment"] = d["segment"][:a.segments]
    d["segment"][0]["duration_s"] = a.hold_s
    pipeline.run_compare(scenario_from_mapping({**copy.deepcopy(d), "segment": d["segment"][:1]}), components=False)
    print("| p_sat | p_const | satellites | max modes | max P_nm | filter runs | bank CPU (s) | CPU per filter-epoch (ms) "
          "| wall (s) | median HPL / VPL (m) | alert epochs | load |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for p_sat, p_const in ((1e-5, 0.0), (1e-4, a.p_const)):
        r = measure(d, {"phase": "npa", "p_sat": p_sat, "p_const": p_const})
        print(f"| {p_sat:g} | {p_const:g} | {r['sats']} | {r['modes']} | {r['p_nm']:.2g} | {r['runs']} | {r['cpu']:.1f} | "
              f"{1e3 * r['cpu'] / (r['runs'] * r['epochs']):.1f} | {r['wall']:.1f} | {r['hpl']:.1f} / {r['vpl']:.1f} | "
              f"{r['alerts']} | {r['load']:.1f} |", flush=True)


if __name__ == "__main__":
    main()
