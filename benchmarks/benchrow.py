"""The one-line figure layout every benchmark script prints (name, seconds, per-sample figure,
target and ratio), shared so that bench.py can import its sections without an import circle;
where the shared material is (the real logs: never copied into the project); and the child
process that measures a checkout (:func:`run_child`)."""

import json
import os
import subprocess
import sys
from pathlib import Path


def shared_dir() -> Path:
    """$IRSFUSION_SHARED, else the nearest shared/ folder above the checkout (as the run files'
    ${IRSFUSION_SHARED}: recorded.runfile)."""
    if os.environ.get("IRSFUSION_SHARED"):
        return Path(os.environ["IRSFUSION_SHARED"])
    root = Path(__file__).resolve().parents[1]
    for d in root.parents:
        if (d / "shared").is_dir():
            return d / "shared"
    return root.parent / "shared"


def row(name, seconds, n_samples, target_us=None, target_s=None, unit="us/sample"):
    per = seconds / n_samples * 1e6 if n_samples else float("nan")
    if target_us is not None:
        ratio = per / target_us
        print(f"{name:<58s} {seconds:9.3f} s  {per:9.3f} {unit:<10s} target {target_us:g} {unit}  ratio {ratio:5.2f}")
    elif target_s is not None:
        print(f"{name:<58s} {seconds:9.3f} s  {'':9s} {'':10s} target {target_s:g} s  ratio {seconds / target_s:5.2f}")
    else:
        print(f"{name:<58s} {seconds:9.3f} s  {per:9.3f} {unit}")


def run_child(src, code, args, env=None, cwd=None) -> dict:
    """Run the snippet ``code`` in a fresh ``python -c`` process on the checkout ``src`` (its
    ``fusion/`` first on PYTHONPATH, then the caller's PYTHONPATH) with ``args`` as its
    ``sys.argv[1:]``, the variables ``env`` added to this process's environment (e.g. its own
    NUMBA_CACHE_DIR), in the folder ``cwd`` (default: ``src``); returns the JSON object the
    child prints on its last line. A failed child stops the script with the end of its stderr.
    (bench_baro_only, bench_signatures and bench_compile measure a checkout this way.)"""
    src = Path(src)
    path = [str(src / "fusion")] + ([os.environ["PYTHONPATH"]] if os.environ.get("PYTHONPATH") else [])
    full = dict(os.environ, **(env or {}))
    full["PYTHONPATH"] = os.pathsep.join(path)
    p = subprocess.run([sys.executable, "-c", code, *(str(a) for a in args)], env=full, capture_output=True,
                       text=True, cwd=src if cwd is None else cwd)
    if p.returncode != 0:
        raise SystemExit(f"{src}: child failed\n{p.stderr[-4000:]}")
    return json.loads(p.stdout.strip().splitlines()[-1])
