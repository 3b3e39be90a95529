"""Detection time of a pseudorange ramp against its rate for the tight filter's sub-filter bank
(docs/integrity.md): scenarios/sat_ramp.toml with the rate changed (0.1 - 5 m/s, G10 from 100 s),
and the cost of the bank (filter runs, seconds). The scenario's filter gate is the default 1e-4
a block (the monitor's innovation test has its own threshold from the false-alert budget);
`--gate P` sets [filter] gate_probability = P instead. Prints a Markdown table.

    python benchmarks/integrity_ramp.py            # about 2 minutes
"""

from __future__ import annotations

import argparse
import copy
import time

from irsfusion import pipeline
from irsfusion.config import load_toml
from irsfusion.scenario import scenario_from_mapping

import pathlib

ROOT = pathlib.Path(__file__).resolve().parents[1]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rates", default="0.1,0.2,0.5,1,2,5")
    ap.add_argument("--gate", type=float, default=None, help="[filter] gate_probability (default the scenario's)")
    ap.add_argument("--cost", action="store_true", help="the bank's cost against the number of satellites instead")
    a = ap.parse_args()
    if a.cost:
        return cost()
    base = load_toml(ROOT / "scenarios" / "sat_ramp.toml")
    print("| ramp (m/s) | detected after (s) | detector | excluded | after (s) | ramp then (m) | max h / v error after start (m) "
          "| max h err / HPL | alerts | filter runs | seconds |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in (float(x) for x in a.rates.split(",")):
        d = copy.deepcopy(base)
        d["gnss_fault"][0]["rate_mps"] = r
        if a.gate is not None:
            d["filter"]["gate_probability"] = a.gate
        sc = scenario_from_mapping(d)
        t0 = time.perf_counter()
        res = pipeline.run_compare(sc)
        wall = time.perf_counter() - t0
        s = res.summary["integrity"]
        f = s["faults"][0]
        df = res.integrity
        aft = df[df.t_s >= f["start_s"]]
        det = f["detection_after_s"]
        dtr = next((ev["detector"] for ev in s["first_events"] if ev["t_s"] >= f["start_s"]), "-")
        print(f"| {r:g} | {det if det is not None else 'never'} | {dtr} | {f['excluded_sat'] or '-'} | "
              f"{f['exclusion_after_s'] if f['exclusion_after_s'] is not None else '-'} | "
              f"{r * det if det is not None else float('nan'):.1f} | {aft.h_err_m.max():.2f} / {aft.v_err_m.max():.2f} | "
              f"{(df.h_err_m / df.hpl_m).max():.3f} | {s['alerts']} | {s['bank']['filter_runs']} | {wall:.1f} |")


def cost(rows=None):
    """Fault-free bank on the sat_ramp flight without its fault, the sky moved by [gnss] time0_s,
    the mask and the constellations to change the number of satellites K: runs, seconds a run,
    and the time per receiver epoch of the whole bank and of one of its filters, wall and CPU
    (the CPU time of this process: less sensitive than the wall time to the other jobs of a
    shared machine). Issue 29, the cost against K: K + 1 filter runs, each of cost a + b m per
    epoch with m ~ K the satellites in view (one 2-row pseudorange + rate block each, sequential
    updates on a state of fixed size for one constellation: the 32 GPS range-bias states are there
    whatever K; + ISB and 36 Galileo range-bias states with Galileo), so the bank's time per epoch
    ~ (K + 1)(a + b K): between linear and quadratic in K; the separation test and the levels add
    O(K), about 1 ms an epoch."""
    from irsfusion.gnss import ssbank
    from irsfusion.simulate import simulate

    base = load_toml(ROOT / "scenarios" / "sat_ramp.toml")
    print("| constellations | satellites K | in view (mean) | filter runs | s per run (wall) | bank ms per epoch (wall) | "
          "bank ms per epoch (CPU) | CPU ms per epoch per filter | monitor without the runs (s) |")
    print("|---|---|---|---|---|---|---|---|---|")
    rows = rows or (("gps", 0.0, 25.0), ("gps", 0.0, 10.0), ("gps", 0.0, 5.0), ("gps", 20000.0, 5.0),
                    ("gps+galileo", 0.0, 10.0), ("gps+galileo", 0.0, 5.0))
    for cons, t0, mask in rows:
        d = copy.deepcopy(base)
        d.pop("gnss_fault")
        d["gnss"].update({"time0_s": t0, "mask_deg": mask, "constellations": cons.split("+")})
        sc = scenario_from_mapping(d)
        sim = simulate(sc)
        bank = ssbank.FilterBank(sim, pipeline.filter_config(sc, None), pipeline.aided_from_sim)
        t1, c1 = time.perf_counter(), time.process_time()
        ssbank.monitor(bank, ssbank.IntegrityConfig())
        tot, cpu = time.perf_counter() - t1, time.process_time() - c1
        n_ep = len(bank.t_ep)
        view = sim.gnss.groupby("t_s").size().mean()
        print(f"| {cons} | {sim.gnss.sat.nunique()} | {view:.1f} | {bank.n_runs} | {bank.seconds / bank.n_runs:.2f} | "
              f"{1e3 * tot / n_ep:.1f} | {1e3 * cpu / n_ep:.1f} | {1e3 * cpu / bank.n_runs / n_ep:.2f} | "
              f"{tot - bank.seconds:.2f} |", flush=True)


if __name__ == "__main__":
    main()
