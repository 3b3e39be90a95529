"""The compiled tight epoch against the Python path (filterpy; issue 29's cost): ``irsfusion
compare`` of a scenario run twice, IRSFUSION_TIGHT_UPDATE=python and =compiled (measurements.
tight_fast), and every CSV of the two output folders compared: per file and numeric column the
largest difference relative to the column's scale, max |a - b| / max |a| (an error column or a
bias crossing zero would otherwise divide round-off by ~0), with the largest absolute difference, and the columns of
decisions (accepted, alerts, detections, exclusions, satellites, flags: integers, booleans and
text) compared for equality. Prints one row per column with a difference and a verdict line.

    python benchmarks/tight_path_compare.py scenarios/tight_mc.toml
    python benchmarks/tight_path_compare.py scenarios/sat_ramp.toml --tol 1e-9
"""

from __future__ import annotations

import argparse
import os
import pathlib
import subprocess
import sys
import tempfile

import numpy as np
import pandas as pd


def run(scenario, out, path, extra):
    env = dict(os.environ, IRSFUSION_TIGHT_UPDATE=path)
    subprocess.run([sys.executable, "-m", "irsfusion", "compare", scenario, "--out", str(out), "--quiet", "--overwrite",
                    *extra], env=env, check=True, stdout=subprocess.DEVNULL)


def compare_dirs(a_dir, b_dir):
    """(rows [(file, column, max diff / column scale, max abs diff)], decision mismatches [(file, column, count)], files)."""
    rows, bad, files = [], [], 0
    for fa in sorted(pathlib.Path(a_dir).rglob("*.csv")):
        fb = pathlib.Path(b_dir) / fa.relative_to(a_dir)
        a, b = pd.read_csv(fa), pd.read_csv(fb)
        files += 1
        if list(a.columns) != list(b.columns) or len(a) != len(b):
            bad.append((fa.name, "<shape>", abs(len(a) - len(b))))
            continue
        for c in a.columns:
            x, y = a[c], b[c]
            if pd.api.types.is_float_dtype(x) and pd.api.types.is_float_dtype(y):
                xv, yv = x.to_numpy(float), y.to_numpy(float)
                nan = np.isnan(xv) != np.isnan(yv)
                if nan.any():
                    bad.append((fa.name, c, int(nan.sum())))
                ok = ~np.isnan(xv) & ~np.isnan(yv)
                if not ok.any():
                    continue
                dabs = float(np.max(np.abs(xv[ok] - yv[ok])))
                if dabs > 0:
                    rows.append((fa.name, c, dabs / max(float(np.max(np.abs(xv[ok]))), 1e-300), dabs))
            else:
                n = int((x.astype(object).fillna("<na>").astype(str) != y.astype(object).fillna("<na>").astype(str)).sum())
                if n:
                    bad.append((fa.name, c, n))
    return rows, bad, files


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("scenario")
    ap.add_argument("--tol", type=float, default=1e-9)
    ap.add_argument("--keep", default=None, help="folder to keep the two outputs in (python/, compiled/)")
    a, extra = ap.parse_known_args()
    base = pathlib.Path(a.keep) if a.keep else pathlib.Path(tempfile.mkdtemp(prefix="tightpath_"))
    for p in ("python", "compiled"):
        run(a.scenario, base / p, p, extra)
    rows, bad, files = compare_dirs(base / "python", base / "compiled")
    print(f"{a.scenario}: {files} CSV files; columns with a difference (largest relative to the column's scale, absolute):")
    for f, c, d, da in sorted(rows, key=lambda r: -r[2]):
        print(f"  {f:28s} {c:34s} {d:.3g}  {da:.3g}")
    worst = max((r[2] for r in rows), default=0.0)
    print(f"largest relative difference {worst:.3g} (tolerance {a.tol:g}); decision / text / integer columns "
          f"differing: {len(bad)} {bad[:10]}")
    print("PASS" if worst <= a.tol and not bad else "FAIL")


if __name__ == "__main__":
    main()
