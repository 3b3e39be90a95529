"""Fault-free Monte Carlo of the tight filter with the sub-filter bank (docs/integrity.md):
scenarios/tight_mc.toml (4-minute departure, full error catalogue, range-bias states, the
default innovation gate) with an [integrity] table (phase LPV-200 so that the vertical has an
alert limit), seeds seed0 + i, on worker processes (spawned, one BLAS thread each, as
irsfusion montecarlo's local scheduler).

Prints, summed over the runs: the epochs; the Stanford counts of the horizontal and vertical
errors against HPL / VPL and the LPV-200 limits (nominal, misleading, hazardously misleading,
unavailable); the false alerts (every detection is false: no fault is injected) as onsets per
hour against p_fa_per_h; the exclusions; the calibration of the separation test (the normalized
separations d / sqrt(B) fault-free: the fraction beyond u against 2 Q(u), and the up-crossings
against the exceedances: the ratio the per-hour -> per-epoch conversion rests on, ssbank's
docstring); the independent epochs, counted per run as duration / (2 tau) with tau the
e-folding lag of the autocorrelation of the error / PL ratio (the effective sample count of a
first-order Gauss-Markov series), the larger of the horizontal and vertical tau.

    python benchmarks/integrity_mc.py --runs 420 --workers 2 --out mc.jsonl   # 1.0e5 epochs
    python benchmarks/integrity_mc.py --runs 8 --workers 2                     # the per-run cost
    python benchmarks/integrity_mc.py --report mc.jsonl                        # the sums of a file

With ``--out`` each run is appended to a JSON-lines file as it ends and the seeds already there
are skipped, so a long campaign can be stopped and resumed (or split over machines with
``--seed0``, the files concatenated) and ``--report`` sums any such file.

The campaign's record is kept in the repository, so that it can be checked and continued on
another machine (docs/integrity.md): ``benchmarks/results/integrity_mc.jsonl.gz``, the runs
sorted by seed, floats rounded to the digits the report prints (``--pack``, about 110 bytes a
run). ``--record`` skips the seeds already in it; ``--pack`` merges a run file into it (a seed
in both must agree in its counts: the runs are deterministic):

    python benchmarks/integrity_mc.py --report benchmarks/results/integrity_mc.jsonl.gz
    python benchmarks/integrity_mc.py --report benchmarks/results/integrity_mc.jsonl.gz --runs 5000  # 2900-7899
    python benchmarks/integrity_mc.py --runs 19000 --record benchmarks/results/integrity_mc.jsonl.gz --out mc.jsonl
    python benchmarks/integrity_mc.py --pack mc.jsonl     # merged into the record
"""

from __future__ import annotations

import argparse
import gzip
import json
import math
import multiprocessing
import pathlib
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
RECORD = ROOT / "benchmarks" / "results" / "integrity_mc.jsonl.gz"
LEVELS = (2.0, 2.576, 3.291)  # |z| thresholds of the calibration (two-sided 4.6e-2, 1e-2, 1e-3)
THRESHOLD_Z = 5.5  # about the separation test's K_fa: too rare to count per run, its AR(1) up-crossing ratio only


def corr_time(x, dt=1.0):
    """e-folding lag (s) of the autocorrelation of x (the whole span when it never falls)."""
    x = np.asarray(x, float)
    x = x[np.isfinite(x)] - np.mean(x[np.isfinite(x)])
    ac = np.correlate(x, x, "full")[len(x) - 1:]
    ac = ac / ac[0]
    k = np.flatnonzero(ac < np.exp(-1))
    return float(k[0] * dt) if k.size else float(len(x) * dt)


def _calibration(bank, settle=10):
    """Per level u: (epochs beyond u, up-crossings of u, samples) of the normalized separations
    of every sub-filter and axis of the full filter, and their lag-1 correlations."""
    from irsfusion.gnss import ssbank

    full, e = bank.run(), np.arange(len(bank.t_ep))
    sats = sorted({s for h in ssbank.hypotheses(bank) for s in h})
    out = np.zeros((len(LEVELS), 3))
    rho = []
    for s in sats:
        sub = bank.run({s})
        b = sub.sd**2 - full.sd**2
        z = ssbank.separation(full, sub, e) / np.sqrt(np.where(b > 0, b, np.nan))
        for q in range(3):
            x = z[settle:, q]
            x = x[np.isfinite(x)]
            if len(x) < 3:
                continue
            rho.append(float(np.corrcoef(x[:-1], x[1:])[0, 1]))
            for i, u in enumerate(LEVELS):
                over = np.abs(x) > u
                out[i] += (over.sum(), np.sum(over[1:] & ~over[:-1]), len(x))
    return out, rho


def run_one(args):
    """One fault-free flight (seed): its counts (main's docstring)."""
    seed, gate = args
    from irsfusion import pipeline
    from irsfusion.config import load_toml
    from irsfusion.gnss import ssbank
    from irsfusion.scenario import scenario_from_mapping
    from irsfusion.simulate import simulate
    from irsfusion.specs import Specs

    t0 = time.perf_counter()
    d = load_toml(ROOT / "scenarios" / "tight_mc.toml")
    d["integrity"], d["seed"] = {"phase": "lpv_200"}, seed
    d["gnss"]["loose_fixes"] = False  # nothing here reads the loose fixes (the same counts, 15 % less a run)
    if gate is not None:
        d["filter"]["gate_probability"] = gate
    sc = scenario_from_mapping(d)
    sim = simulate(sc, specs=Specs.from_scenario(sc))
    bank = ssbank.FilterBank(sim, pipeline.filter_config(sc, None), pipeline.aided_from_sim)
    df, events = ssbank.monitor(bank, sc.integrity)
    cal, rho = _calibration(bank)
    det = df["detected"].to_numpy(bool)
    rh, rv = (df.h_err_m / df.hpl_m).to_numpy(), (df.v_err_m / df.vpl_m).to_numpy()
    return {"seed": seed, "epochs": len(df), "duration_s": float(df.t_s.iloc[-1] - df.t_s.iloc[0] + 1.0),
            "detection_onsets": int(det[0] + np.sum(det[1:] & ~det[:-1])), "detections": int(det.sum()),
            "alerts": int(df.alert.sum()), "exclusions": [e["sat"] for e in events if e["event"] == "exclusion"],
            "stanford": ssbank.stanford(df), "max_h": float(np.max(rh)), "max_v": float(np.max(rv)),
            "tau_s": max(corr_time(rh), corr_time(rv)), "cal": cal, "rho": rho,
            "p_fa_per_h": sc.integrity.p_fa_per_h, "runs": bank.n_runs, "wall_s": time.perf_counter() - t0}


def _start():
    from irsfusion import blasthreads

    blasthreads.configure_process()


def report(res, wall):
    """Print the sums of the runs (main's docstring)."""
    from scipy import stats

    ep = sum(r["epochs"] for r in res)
    hours = sum(r["duration_s"] for r in res) / 3600.0
    indep = sum(r["duration_s"] / (2 * r["tau_s"]) for r in res)
    onsets = sum(r["detection_onsets"] for r in res)
    print(f"\nruns {len(res)}, epochs {ep} ({hours:.2f} h of flight), wall {wall:.0f} s "
          f"({np.mean([r['wall_s'] for r in res]):.1f} s a run in a worker, {res[0]['runs']} filter runs each)")
    taus = [r["tau_s"] for r in res]
    print(f"error / PL e-folding time median {np.median(taus):.0f} s (max {max(taus):.0f} s) -> independent epochs "
          f"~ {indep:.0f} (sum of duration / 2 tau)")
    pfa = res[0]["p_fa_per_h"]
    print(f"false alerts: {onsets} detection onsets ({sum(r['detections'] for r in res)} epochs), "
          f"{sum(r['alerts'] for r in res)} alert epochs, {sum(len(r['exclusions']) for r in res)} exclusions "
          f"{sorted({s for r in res for s in r['exclusions']})}; rate {onsets / hours:.3g} / h against the allocation "
          f"{pfa:g} / h (95 % upper bound with none: {3 / hours:.3g} / h)")
    for ax in ("horizontal", "vertical"):
        c = {k: sum(r["stanford"][ax][k] for r in res) for k in res[0]["stanford"][ax] if k != "max_error_over_pl"}
        print(f"Stanford {ax} (LPV-200): {c}; largest error / PL {max(r['max_' + ax[0]] for r in res):.3f}")
    cal = sum(r["cal"] for r in res)
    rho = np.concatenate([r["rho"] for r in res])
    print(f"separation calibration (normalized d / sqrt(B), {int(cal[0, 2])} samples, lag-1 correlation median "
          f"{np.median(rho):.3f}):")
    r1 = float(np.median(rho))
    for u, (over, up, n) in zip(LEVELS, cal):
        print(f"  |z| > {u:.3f}: fraction {over / n:.2e} (2 Q(u) = {2 * stats.norm.sf(u):.2e}), "
              f"up-crossings / exceedances {up / max(over, 1):.2f} (an AR(1) of that lag-1 correlation: "
              f"{ar1_upcrossing_ratio(u, r1):.2f})")
    u = THRESHOLD_Z
    print(f"  |z| > {u:.3f} (the thresholds' scale, 2 Q(u) = {2 * stats.norm.sf(u):.2e}): not counted; "
          f"up-crossings / exceedances of an AR(1) of that lag-1 correlation: {ar1_upcrossing_ratio(u, r1):.2f}")


def ar1_upcrossing_ratio(u, rho):
    """P(z_t <= u < z_t+1) / Q(u) for a stationary Gaussian AR(1) of lag-1 correlation rho: the
    bivariate normal, P(z_t <= u < z_t+1) = Q(u) - P(z_t > u, z_t+1 > u), the joint tail
    int_u^inf phi(x) Q((u - rho x) / sqrt(1 - rho^2)) dx (z_t+1 | z_t = x ~ N(rho x, 1 - rho^2)),
    by quadrature (accurate at the 1e-8 tails, where the generic bivariate CDF is not)."""
    from scipy import integrate, stats

    s = math.sqrt(1.0 - rho * rho)
    both = integrate.quad(lambda x: stats.norm.pdf(x) * stats.norm.sf((u - rho * x) / s), u, np.inf,
                          epsabs=0.0, epsrel=1e-10)[0]
    q = stats.norm.sf(u)
    return float((q - both) / q)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=None,
                    help="runs (seeds seed0 ...; default 20); with --report: sum exactly these seeds")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed0", type=int, default=2900)
    ap.add_argument("--gate", type=float, default=None, help="[filter] gate_probability (default the scenario's)")
    ap.add_argument("--out", default=None, help="append each run to this JSON-lines file; skip the seeds in it")
    ap.add_argument("--report", default=None, help="only print the sums of a JSON-lines file (.gz read too)")
    ap.add_argument("--record", default=None, help="a packed record (.jsonl.gz) whose seeds are skipped")
    ap.add_argument("--pack", default=None, help="merge this run file into the record (--record, default %s)" % RECORD.name)
    a = ap.parse_args()
    if a.report:
        res = _load(a.report)
        if a.runs is not None:
            res = select(res, a.seed0, a.runs, a.report)
        print(f"seeds {_seed_ranges([r['seed'] for r in res])}")
        return report(res, sum(r["wall_s"] for r in res) / max(a.workers, 1))
    if a.pack:
        n = pack(a.pack, pathlib.Path(a.record) if a.record else RECORD)
        return print(f"{a.record or RECORD}: {n} runs")
    a.runs = 20 if a.runs is None else a.runs
    t0 = time.perf_counter()
    done = {r["seed"]: r for r in _load(a.out)} if a.out and pathlib.Path(a.out).is_file() else {}
    if a.record and pathlib.Path(a.record).is_file():
        done.update({r["seed"]: r for r in _load(a.record) if r["seed"] not in done})
    jobs = [(a.seed0 + i, a.gate) for i in range(a.runs) if a.seed0 + i not in done]
    res = [done[s] for s in sorted(done) if a.seed0 <= s < a.seed0 + a.runs]
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=a.workers, mp_context=ctx, initializer=_start) as ex:
        for r in ex.map(run_one, jobs):
            res.append(r)
            if a.out:
                with open(a.out, "a") as fh:
                    fh.write(json.dumps({k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in r.items()}) + "\n")
            print(f"seed {r['seed']}: detections {r['detections']}, alerts {r['alerts']}, exclusions {r['exclusions']}, "
                  f"max h/HPL {r['max_h']:.3f}, v/VPL {r['max_v']:.3f}, tau {r['tau_s']:.0f} s, {r['wall_s']:.1f} s",
                  flush=True)
    report(res, time.perf_counter() - t0)


def _load(path):
    """The runs of a JSON-lines file written by --out, or of a packed record (gzip), the
    calibration counts back as arrays. A line that is not a run is refused naming file and line."""
    path = pathlib.Path(path)
    text = gzip.open(path, "rt").read() if path.suffix == ".gz" else path.read_text()
    out = []
    for i, line in enumerate(text.splitlines(), 1):
        if line.strip():
            try:
                r = json.loads(line)
                r["cal"] = np.asarray(r["cal"], float)
                r["seed"], r["epochs"]
            except (ValueError, KeyError, TypeError) as exc:
                raise SystemExit(f"{path}: line {i} is not a Monte Carlo run ({exc})") from None
            out.append(r)
    return out


def select(res, seed0, runs, name):
    """The runs of seeds seed0 .. seed0 + runs - 1, every one of them (a figure read from a
    record that keeps growing stays the figure of those seeds); a missing seed is refused."""
    want = range(seed0, seed0 + runs)
    got = {r["seed"]: r for r in res if seed0 <= r["seed"] < seed0 + runs}
    missing = [s for s in want if s not in got]
    if missing:
        raise SystemExit(f"{name}: {len(missing)} of the seeds {seed0}-{seed0 + runs - 1} are not in it "
                         f"(first {missing[0]})")
    return [got[s] for s in want]


def _compact(r):
    """A run with its floats rounded to what the report prints or sums (6 significant digits
    for the error / PL maxima, 6 decimals for the lag-1 correlations whose median is printed to 3,
    10 ms for the wall time)."""
    r = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in r.items()}
    r["rho"] = [round(x, 6) for x in r["rho"]]
    r["max_h"], r["max_v"] = float(f"{r['max_h']:.6g}"), float(f"{r['max_v']:.6g}")
    r["wall_s"] = round(r["wall_s"], 2)
    r["stanford"] = {ax: {k: (float(f"{v:.6g}") if k == "max_error_over_pl" else v) for k, v in c.items()}
                     for ax, c in r["stanford"].items()}
    return r


def _key(r):
    """What two runs of one seed must agree in (the counts; the wall time differs)."""
    st = {ax: {k: v for k, v in c.items() if k != "max_error_over_pl"} for ax, c in r["stanford"].items()}
    return (r["epochs"], r["duration_s"], r["detection_onsets"], r["detections"], r["alerts"],
            list(r["exclusions"]), st, np.asarray(r["cal"]).tolist(), float(f"{r['max_h']:.6g}"),
            float(f"{r['max_v']:.6g}"), r["tau_s"])


def pack(runs_file, record):
    """Merge the runs of a run file into the packed record (sorted by seed, _compact); returns
    the record's run count. A seed in both whose counts differ stops the merge: it would mean
    the tree that ran one of them computes something else."""
    have = {r["seed"]: r for r in _load(record)} if record.is_file() else {}
    for r in _load(runs_file):
        old = have.get(r["seed"])
        if old is not None and _key(old) != _key(r):
            raise SystemExit(f"seed {r['seed']}: {runs_file} and {record} disagree ({_key(r)} against {_key(old)})")
        have.setdefault(r["seed"], r)
    record.parent.mkdir(parents=True, exist_ok=True)
    body = "".join(json.dumps(_compact(have[s]), separators=(",", ":")) + "\n" for s in sorted(have))
    tmp = record.with_suffix(".tmp")
    with open(tmp, "wb") as fh:  # mtime 0: the same runs give the same bytes
        with gzip.GzipFile(fileobj=fh, mode="wb", compresslevel=9, mtime=0, filename="") as gz:
            gz.write(body.encode())
    tmp.replace(record)
    return len(have)


def _seed_ranges(seeds):
    """'2900-9244' style ranges of a set of seeds."""
    s = sorted(set(seeds))
    out, start = [], None
    for a, b in zip([None] + s, s + [None]):
        if start is None:
            start = b
        elif b is None or b != a + 1:
            out.append(f"{start}-{a}" if a != start else f"{start}")
            start = b
    return ", ".join(out)


if __name__ == "__main__":
    main()
