"""The one-line figure layout every benchmark script prints (name, seconds, per-sample figure,
target and ratio), shared so that bench.py can import its sections without an import circle;
and where the shared material is (the real logs: never copied into the project)."""

import os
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
