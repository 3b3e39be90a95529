"""The demo flight as recorded logs with its run files: what ``irsfusion examples DIR`` writes, so
that ``irsfusion run DIR/demo_run.toml`` works from an installed wheel (no checkout needed).

DIR receives ``imu.csv`` (the IMU mounted x-right, y-forward, z-up: the run file carries
``axes = ["y", "x", "-z"]``), ``gps.csv``, ``baro.csv``, ``truth.csv``, the KF-GINS files in
``DIR/kfgins`` and the commented run files ``demo_run.toml`` (CSV logs) and
``demo_run_kfgins.toml`` (the KF-GINS files), copies of the bundled ``examples/`` ones. The flight
is the bundled ``log_demo`` scenario (:func:`irsfusion.recorded.write_sim_logs`).
"""

from __future__ import annotations

import shutil
from pathlib import Path

SCENARIO = "log_demo"
AXES = ("y", "x", "-z")  # body FRD x = sensor y, body y = sensor x, body z = -sensor z
RUN_FILES = ("demo_run.toml", "demo_run_kfgins.toml")


def write_demo(out_dir, seed: int | None = None) -> list[Path]:
    """Write the demo logs and run files into ``out_dir`` (inside an output transaction: into its
    temporary folder, :func:`irsfusion.outdir.staged`). Returns the paths as the user named them."""
    from .outdir import staged, unstaged
    from .recorded import write_sim_logs
    from .resources import bundle
    from .scenario import load_scenario
    from .simulate import simulate

    out = staged(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sim = simulate(load_scenario(SCENARIO), seed=seed)
    paths = list(write_sim_logs(sim, out, axes=AXES).values())
    for name in RUN_FILES:
        src = bundle("examples") / name
        paths.append(Path(shutil.copyfile(src, out / name)))
    return [unstaged(p) for p in paths]
