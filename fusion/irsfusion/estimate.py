"""Upfront memory and time estimates of a scenario command, and the refusal above the limits.

The model is linear in the number of IMU samples n = duration x IMU rate: peak resident memory
``BASE_GIB + n * BYTES_PER_SAMPLE[cmd]`` and compute time ``n * SECONDS_PER_SAMPLE[cmd]``
(plus the start-up, not counted). The coefficients are the slopes between the bundled ``short``
(24 000 samples) and ``algiers`` (360 000 samples) scenarios, measured with
``/usr/bin/time -f %M,%e irsfusion CMD SCENARIO --out DIR --quiet`` on the development machine
(2 cores); they are rounded up, so the estimate errs high. A Monte Carlo campaign holds one run
per worker process at a time (each worker also ``BASE_GIB``) plus its statistics grid
(``MC_BYTES_PER_EPOCH`` per run and grid epoch, not measured: an upper guess of the per-epoch
rows of mc_epochs.csv). Recorded-log runs (``irsfusion run``) are not estimated: their size is
the logs', and ``--chunk-rows`` bounds it."""

from __future__ import annotations

import os

from .config import ConfigError

MEMORY_ENV = "IRSFUSION_MAX_MEMORY_GIB"  # memory limit of a scenario command, GiB (default 75 % of RAM)
HOURS_ENV = "IRSFUSION_MAX_HOURS"  # time limit of a scenario command, hours of compute (default 24)

BASE_GIB = 0.5
#: peak RSS slope, bytes per IMU sample (measured 2026-12-16: simulate 690, free 690, compare 870;
#: short 483-591 MB, algiers 725-884 MB peak RSS; rounded up)
BYTES_PER_SAMPLE = {"simulate": 800.0, "free": 800.0, "compare": 1000.0, "report": 1000.0, "montecarlo": 1000.0}
#: wall time per IMU sample, s (measured on algiers: simulate 77e-6 (CSV writing of three IMU-rate
#: tables), free 37e-6, compare 47e-6, each including the start-up; rounded up)
SECONDS_PER_SAMPLE = {"simulate": 1e-4, "free": 5e-5, "compare": 6e-5, "report": 8e-5, "montecarlo": 6e-5}
MC_BYTES_PER_EPOCH = 400.0


def estimate(sc, cmd: str, runs: int = 1, workers: int | None = None, decimate_s: float = 1.0) -> dict:
    """``{"samples", "memory_gib", "hours"}`` of running ``cmd`` on scenario ``sc``."""
    n = sc.duration_s * sc.imu.rate_hz
    per_run_gib = n * BYTES_PER_SAMPLE[cmd] / 2**30
    if cmd == "montecarlo":
        w = max(1, min(runs, workers or os.cpu_count() or 1))
        grid = runs * (sc.duration_s / max(decimate_s, 1e-9)) * MC_BYTES_PER_EPOCH / 2**30
        # each worker is a process of its own (interpreter, numpy, numba kernels: BASE_GIB) holding one run
        return {"samples": n, "memory_gib": BASE_GIB + w * (BASE_GIB + per_run_gib) + grid,
                "hours": runs * n * SECONDS_PER_SAMPLE[cmd] / w / 3600.0}
    return {"samples": n, "memory_gib": BASE_GIB + per_run_gib, "hours": n * SECONDS_PER_SAMPLE[cmd] / 3600.0}


def check_resources(sc, cmd: str, *, runs: int = 1, workers: int | None = None, decimate_s: float = 1.0,
                    max_gib: float, max_hours: float, source=None) -> dict:
    """Refuse (ConfigError, exit 2) a command whose estimate exceeds ``max_gib`` or ``max_hours``."""

    e = estimate(sc, cmd, runs=runs or 1, workers=workers, decimate_s=decimate_s or 1.0)
    label = f"{source} (scenario {sc.name!r})" if source else f"scenario {sc.name!r}"
    what = (f"{label}: {sc.duration_s:.6g} s at {sc.imu.rate_hz:g} Hz = {e['samples']:.3g} IMU samples; "
            f"'{cmd}' needs an estimated {e['memory_gib']:.3g} GiB of memory and {e['hours']:.3g} h")
    if e["memory_gib"] > max_gib:
        raise ConfigError(f"{what}, above the memory limit of {max_gib:.3g} GiB; shorten the scenario (duration_s of "
                          f"its segments) or raise the limit with the environment variable {MEMORY_ENV}")
    if e["hours"] > max_hours:
        raise ConfigError(f"{what}, above the time limit of {max_hours:.3g} h; shorten the scenario or raise the "
                          f"limit with the environment variable {HOURS_ENV}")
    return e
