"""The aided hour without GPS: the baro's gate-health bookkeeping (issue 26).

    PYTHONPATH=fusion python benchmarks/bench_baro_only.py
    PYTHONPATH=fusion python benchmarks/bench_baro_only.py --src /path/to/other/checkout   # before / after

A copy of the default scenario (``algiers``: 1 h at 100 Hz, baro 10 Hz) with ``[gps] enabled =
false`` (an outage may not cover the whole flight): the baro is the only aiding, 36,000 fixes, all in
the compiled loop; the gate-health tracker reads their verdicts afterwards
(navigator._ChunkLoop.baro_health, Tracker.update_many). In a fresh subprocess per checkout (its
``fusion/`` first on PYTHONPATH, the shared numba cache warmed by a first run), the filter
(pipeline.aided_from_sim) runs ``--repeat`` times on the same simulation; printed: the best and
median CPU and wall seconds of a run, the baro fixes and rejections, and the time of the
tracker's bookkeeping alone (Tracker.update / update_many, timed in place in one more run).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from benchrow import run_child  # noqa: E402  (the child process on a checkout, shared by the bench scripts)

CHILD = r"""
import json, statistics, sys, time
from irsfusion.api import _sim_of
from irsfusion.measurements import recovery
from irsfusion.pipeline import aided_from_sim, filter_config
spent = {"s": 0.0}
def timed(f):
    def w(*a, **k):
        c = time.process_time()
        try:
            return f(*a, **k)
        finally:
            spent["s"] += time.process_time() - c
    return w
import pathlib, tempfile
text = pathlib.Path("scenarios/algiers.toml").read_text()
assert "\n[gps]\n" in text
scn = pathlib.Path(tempfile.mkdtemp()) / "algiers_no_gps.toml"
scn.write_text(text.replace("\n[gps]\n", "\n[gps]\nenabled = false\n", 1).replace('name = "algiers"', 'name = "algiers_no_gps"'))
sim, _ = _sim_of(str(scn), None, None, None)
cfg = filter_config(sim.scenario, None)
res = aided_from_sim(sim, cfg)  # compile / cache load
inn = res.innovations
b = inn[inn.sensor == "baro"]
cpu, wall = [], []
for _ in range(int(sys.argv[1])):
    c0, w0 = time.process_time(), time.perf_counter()
    aided_from_sim(sim, cfg)
    cpu.append(time.process_time() - c0)
    wall.append(time.perf_counter() - w0)
for name in ("update", "update_many"):  # then one run with the tracker's calls timed (not in the figures above)
    if hasattr(recovery.Tracker, name):
        setattr(recovery.Tracker, name, timed(getattr(recovery.Tracker, name)))
aided_from_sim(sim, cfg)
book = [spent["s"]]
print(json.dumps({"cpu": cpu, "wall": wall, "book": book, "fixes": int(len(b)), "rejected": int((~b.accepted.astype(bool)).sum()),
                  "gps_rows": int((inn.sensor.str.startswith("gps")).sum())}))
"""


def measure(src: Path, repeat: int) -> dict:
    return run_child(src, CHILD, [repeat])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--src", type=Path, action="append", default=[], help="also measure another checkout (repeatable)")
    ap.add_argument("--repeat", type=int, default=5, help="timed runs per checkout (default 5)")
    args = ap.parse_args(argv)
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; algiers with [gps] enabled = false, "
          f"aided_from_sim, {args.repeat} runs after a warm-up")
    for src in [ROOT] + [s.resolve() for s in args.src]:
        r = measure(src, args.repeat)
        med = {k: sorted(r[k])[len(r[k]) // 2] for k in ("cpu", "wall")}
        print(f"{src}: {r['fixes']} baro fixes, {r['rejected']} rejected, {r['gps_rows']} GPS rows")
        print(f"  run CPU best {min(r['cpu']):.3f} s, median {med['cpu']:.3f} s; wall best {min(r['wall']):.3f} s, "
              f"median {med['wall']:.3f} s")
        print(f"  tracker bookkeeping (Tracker.update / update_many) CPU {r['book'][0] * 1e3:.2f} ms a run")
    return 0


if __name__ == "__main__":
    sys.exit(main())
