"""Writers for the CSV / Parquet and JSON outputs (tables through :mod:`irsfusion.tablefile`). Everything is assembled in memory and written only
after the run succeeded; files go to a temporary name first and are renamed, so a failing run
leaves no partial output."""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import numpy as np
import pandas as pd

from . import outdir
from .columns import ERROR_COLUMNS, IMU_INC_COLUMNS, TRUTH_COLUMNS


def nav_columns(t: np.ndarray, nav: np.ndarray, rows=slice(None)) -> dict[str, np.ndarray]:
    """Navigation states (n, 10) -> truth-schema columns (degrees at this edge), selected rows."""
    from . import attitude  # numba: imported by what writes a solution, not by a report (issue 26)

    rpy = np.degrees(attitude.quat_to_euler_batch(np.ascontiguousarray(nav[rows, 6:10])))
    return dict(zip(TRUTH_COLUMNS, (t[rows], np.degrees(nav[rows, 0]), np.degrees(nav[rows, 1]), nav[rows, 2],
                                    nav[rows, 3], nav[rows, 4], nav[rows, 5], rpy[:, 0], rpy[:, 1], rpy[:, 2])))


def nav_frame(t: np.ndarray, nav: np.ndarray) -> pd.DataFrame:
    return pd.DataFrame(nav_columns(t, nav))


def truth_frame(truth, rows=slice(None)) -> pd.DataFrame:
    rpy = np.degrees(truth.rpy[rows])
    data = np.column_stack([truth.t[rows], np.degrees(truth.lat[rows]), np.degrees(truth.lon[rows]), truth.alt[rows],
                            truth.vel_n[rows], rpy])
    return pd.DataFrame(data, columns=list(TRUTH_COLUMNS))


def imu_frame(t: np.ndarray, dtheta: np.ndarray, dv: np.ndarray) -> pd.DataFrame:
    """Row k: increments over (t[k-1], t[k]]; ``t`` is the time of the end of each interval."""
    return pd.DataFrame(np.column_stack([t, dtheta, dv]), columns=list(IMU_INC_COLUMNS))


def error_columns(err: dict, rows=slice(None)) -> dict[str, np.ndarray]:
    e = np.column_stack([err["pos"][rows], err["vel"][rows], np.degrees(err["euler"][rows])])
    return {c: e[:, i] for i, c in enumerate(ERROR_COLUMNS)}


def error_frame(err: dict) -> pd.DataFrame:
    return pd.DataFrame(error_columns(err))


def solution_columns(t, nav, err, rows=slice(None)) -> dict[str, np.ndarray]:
    """Truth-schema columns of a navigation solution and its errors, for the selected rows."""
    return {**nav_columns(t, nav, rows), **error_columns(err, rows)}


def solution_frame(t, nav, err, rows=slice(None)) -> pd.DataFrame:
    return pd.DataFrame(solution_columns(t, nav, err, rows))


def decimation_step(imu_rate_hz: float, output_rate_hz: float) -> int:
    """Row stride for solution CSVs at ``output_rate_hz`` (0 or above the IMU rate: every row)."""
    if output_rate_hz < 0:
        raise ValueError(f"--output-rate-hz must be >= 0, got {output_rate_hz}")
    if output_rate_hz == 0 or output_rate_hz >= imu_rate_hz:
        return 1
    return max(1, int(round(imu_rate_hz / output_rate_hz)))


def atomic_write(path: Path, write) -> None:
    """Write through ``write(tmp)`` to a temporary name beside ``path``, then rename: a failure
    leaves no partial file. Inside an open output transaction the file goes to its temporary folder."""
    path = outdir.staged(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        write(tmp)
        os.replace(tmp, path)
        outdir.checkpoint(f"wrote:{path.name}")
    except OSError as exc:  # a failed write (disk full, file too large) names the output file
        if exc.filename is None:
            exc.filename = str(path)
        raise
    finally:
        if tmp.exists():
            tmp.unlink()


@dataclasses.dataclass(frozen=True)
class LazyTable:
    """A table built block by block when written: ``build(rows)`` returns the DataFrame of the
    given row indices (an int array) of a table of ``rows`` rows. Keeps the memory of writing an
    IMU-rate table to one block (an hour at 100 Hz with 60 columns would be 170 MB at once)."""

    rows: np.ndarray
    build: object
    block: int = 50_000


def _write_lazy(tmp: Path, table: LazyTable, fmt: str = "csv", progress=None):
    from .tablefile import TableWriter

    with TableWriter(tmp, fmt) as w:
        for i in range(0, max(len(table.rows), 1), table.block):
            df = table.build(table.rows[i:i + table.block])
            w.write(df)
            if progress is not None:
                progress(len(df))


def write_outputs(out_dir: str | Path, frames: dict, summary: dict | None = None, fmt: str = "csv",
                  progress=None) -> list[Path]:
    """Write ``name.csv`` (or ``name.parquet`` with ``fmt="parquet"``: same columns and
    values) for each frame (a DataFrame or a :class:`LazyTable`) and ``summary.json``; returns
    the paths written. ``progress(rows)`` is called after each block of rows written."""
    from .tablefile import SUFFIX, check_format, write_frame

    check_format(fmt)
    out = outdir.staged(out_dir)  # inside an output transaction: its temporary folder
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, df in frames.items():
        p = out / f"{name}{SUFFIX[fmt]}"
        if isinstance(df, LazyTable):
            atomic_write(p, lambda tmp, df=df: _write_lazy(tmp, df, fmt, progress))
        else:
            atomic_write(p, lambda tmp, df=df: write_frame(tmp, df, fmt))
            if progress is not None:
                progress(len(df))
        paths.append(p)
    if summary is not None:
        p = out / "summary.json"
        atomic_write(p, lambda tmp: tmp.write_text(json.dumps(summary, indent=2, sort_keys=False) + "\n"))
        paths.append(p)
    return [outdir.unstaged(p) for p in paths]


def table_rows(frames: dict) -> int:
    """Total number of rows the frames will write (for a progress bar)."""
    return sum(len(f.rows) if isinstance(f, LazyTable) else len(f) for f in frames.values())


def innovation_frame(raw: pd.DataFrame) -> pd.DataFrame:
    """The filter's innovation records (``t_s, sensor, dim, nis, accepted, y0..y2,
    sd_y0..sd_y2``, the components in the sensor's own order) -> the innovations.csv table:
    named, unit-carrying columns per sensor (:data:`irsfusion.columns.INNOVATION_COMPONENTS`),
    NaN in the columns of the other sensors. A sensor outside the registry (a user measurement,
    :mod:`irsfusion.measurements.user`) gets ``innov_<sensor>_<i>`` and ``sd_innov_<sensor>_<i>``,
    i = 0 .. dim - 1, after the registry's columns."""
    from .columns import INNOVATION_COLUMNS, INNOVATION_COMPONENTS

    n = len(raw)
    out = {c: raw[c].to_numpy() if c in raw else np.empty(0) for c in INNOVATION_COLUMNS[:5]}
    sensor = raw["sensor"].to_numpy() if n else np.empty(0, dtype=object)
    src_cols = {}  # each raw component column converted once
    extra = {}  # the sensors outside the registry, in their order of appearance: their component names
    from .columns import PRESENT_ONLY_COMPONENTS

    for name in dict.fromkeys(sensor.tolist()):
        if name in PRESENT_ONLY_COMPONENTS:  # a registry sensor's named columns, only in runs that have it
            extra[name] = PRESENT_ONLY_COMPONENTS[name]
        elif name not in INNOVATION_COMPONENTS:
            d = int(raw["dim"].to_numpy()[sensor == name].max())
            extra[name] = tuple(f"{name}_{i}" for i in range(d))
    for name, comps in {**INNOVATION_COMPONENTS, **extra}.items():
        sel = np.flatnonzero(sensor == name) if n else None
        for j, c in enumerate(comps):
            for src, dst in ((f"y{j}", f"innov_{c}"), (f"sd_y{j}", f"sd_innov_{c}")):
                col = np.full(n, np.nan)
                if n and len(sel):
                    if src not in src_cols:
                        src_cols[src] = raw[src].to_numpy(dtype=float)
                    col[sel] = src_cols[src][sel]
                out[dst] = col
    cols = INNOVATION_COLUMNS + tuple(f"innov_{c}" for comps in extra.values() for c in comps) + \
        tuple(f"sd_innov_{c}" for comps in extra.values() for c in comps)
    return pd.DataFrame({c: out[c] for c in cols})
