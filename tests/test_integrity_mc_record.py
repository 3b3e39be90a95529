"""The integrity Monte Carlo's packed record (benchmarks/integrity_mc.py --pack / --report /
--record; docs/integrity.md "The campaign"): the record is what the README's Monte Carlo row is
read back from (tests/test_readme_run.py), so merging must be deterministic, refuse two runs of
one seed that disagree, and sum to what the raw run file sums to."""

from __future__ import annotations

import gzip
import json
import sys

import numpy as np
import pytest

from _repo import repo_root

sys.path.insert(0, str(repo_root() / "benchmarks"))
import integrity_mc  # noqa: E402


def _run(seed, rng, misleading=0):
    """A run dict of run_one's form, with random floats of full precision."""
    st = {"nominal": 240 - misleading, "misleading": misleading, "hazardously_misleading": 0, "unavailable": 0,
          "unavailable_misleading": 0, "alerted": 0, "error_above_pl_unalerted": misleading,
          "max_error_over_pl": float(rng.uniform(0.01, 0.5))}
    return {"seed": seed, "epochs": 240, "duration_s": 240.0, "detection_onsets": 0, "detections": 0, "alerts": 0,
            "exclusions": [], "stanford": {"horizontal": dict(st), "vertical": dict(st)},
            "max_h": st["max_error_over_pl"], "max_v": st["max_error_over_pl"], "tau_s": float(rng.integers(10, 60)),
            "cal": rng.integers(0, 5000, (3, 3)).astype(float).tolist(), "rho": rng.uniform(0.85, 0.99, 21).tolist(),
            "p_fa_per_h": 1e-5, "runs": 8, "wall_s": float(rng.uniform(1, 3))}


def _write(path, runs):
    path.write_text("".join(json.dumps(r) + "\n" for r in runs))


def test_pack_is_deterministic_and_sums_like_the_run_file(tmp_path, capsys):
    rng = np.random.default_rng(7)
    runs = [_run(s, rng) for s in range(100, 130)]
    _write(tmp_path / "a.jsonl", runs[:20])
    _write(tmp_path / "b.jsonl", runs[10:][::-1])  # overlapping, out of order
    rec, rec2 = tmp_path / "r.jsonl.gz", tmp_path / "r2.jsonl.gz"
    assert integrity_mc.pack(tmp_path / "a.jsonl", rec) == 20
    assert integrity_mc.pack(tmp_path / "b.jsonl", rec) == 30      # the 10 shared seeds once
    _write(tmp_path / "all.jsonl", runs)
    integrity_mc.pack(tmp_path / "all.jsonl", rec2)
    assert rec.read_bytes() == rec2.read_bytes()                    # same runs, same bytes
    seeds = [json.loads(x)["seed"] for x in gzip.open(rec, "rt").read().splitlines()]
    assert seeds == list(range(100, 130))
    packed, raw = integrity_mc._load(rec), integrity_mc._load(tmp_path / "all.jsonl")
    integrity_mc.report(packed, 1.0)
    a = capsys.readouterr().out
    integrity_mc.report(raw, 1.0)
    b = capsys.readouterr().out
    assert a.splitlines()[2:] == b.splitlines()[2:]                 # every printed sum but the wall line
    assert integrity_mc._seed_ranges([3, 1, 2, 7, 9, 8, 5]) == "1-3, 5, 7-9"


def test_pack_refuses_a_seed_whose_counts_disagree(tmp_path):
    rng = np.random.default_rng(8)
    runs = [_run(s, rng) for s in range(5)]
    _write(tmp_path / "a.jsonl", runs)
    rec = tmp_path / "r.jsonl.gz"
    integrity_mc.pack(tmp_path / "a.jsonl", rec)
    other = dict(runs[3], stanford={ax: dict(c, misleading=1) for ax, c in runs[3]["stanford"].items()})
    _write(tmp_path / "b.jsonl", [other])
    with pytest.raises(SystemExit, match="seed 3: .* disagree"):
        integrity_mc.pack(tmp_path / "b.jsonl", rec)
    assert integrity_mc.pack(tmp_path / "a.jsonl", rec) == 5        # the record untouched


def test_a_line_that_is_not_a_run_is_refused_naming_file_and_line(tmp_path):
    rng = np.random.default_rng(9)
    p = tmp_path / "bad.jsonl"
    p.write_text(json.dumps(_run(1, rng)) + "\n" + '{"seed": 2}\n')
    with pytest.raises(SystemExit, match=r"bad\.jsonl: line 2 is not a Monte Carlo run"):
        integrity_mc._load(p)


def test_report_of_a_seed_range_needs_every_seed(tmp_path):
    rng = np.random.default_rng(10)
    runs = [_run(s, rng) for s in (10, 11, 12, 14)]
    assert [r["seed"] for r in integrity_mc.select(runs, 10, 3, "r")] == [10, 11, 12]
    with pytest.raises(SystemExit, match=r"r: 1 of the seeds 11-14 are not in it \(first 13\)"):
        integrity_mc.select(runs, 11, 4, "r")
