"""Output writing speed: the old pandas CSV writer against the pyarrow CSV and Parquet writers,
on the same frames in the same process.

    python benchmarks/write_speed.py [SCENARIO] [--repeat N]

The frames are those of ``irsfusion compare`` (default scenario: the one-hour 100-Hz flight) at
the IMU rate (``--output-rate-hz 0``): truth, free, aided, innovations, filter health, GPS and
baro. Each writer writes them into its own temporary folder; the figure is the median wall time
of ``--repeat`` writes (the tables are built from the run's arrays block by block inside the
timed write, in both cases, as ``irsfusion compare`` does; that building alone is timed too). Then every file written by the new
CSV writer is read back and compared with the frame, bit for bit (float round trip), and the
Parquet files are read back and compared with the CSV files.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import pandas as pd

from irsfusion import outputs, tablefile
from irsfusion.pipeline import compare_frames, run_compare
from irsfusion.scenario import load_scenario


def old_write(out_dir: Path, frames: dict) -> None:
    """The writer before pyarrow (irsfusion 0.1.0 outputs.write_outputs), verbatim in effect:
    pandas ``to_csv`` with the shortest round-trip float repr, LazyTables block by block."""
    out_dir.mkdir(parents=True, exist_ok=True)
    for name, df in frames.items():
        p = out_dir / f"{name}.csv"
        if isinstance(df, outputs.LazyTable):
            with open(p, "w", newline="") as f:
                for i in range(0, max(len(df.rows), 1), df.block):
                    df.build(df.rows[i:i + df.block]).to_csv(f, index=False, header=(i == 0), float_format=None)
        else:
            df.to_csv(p, index=False, float_format=None)


def materialize(df):
    return df.build(df.rows) if isinstance(df, outputs.LazyTable) else df


def timed(fn, repeat):
    times = []
    for _ in range(repeat):
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            fn(Path(d))
            times.append(time.perf_counter() - t0)
    return statistics.median(times), times


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("scenario", nargs="?", default=None, help="scenario file or bundled name (default: algiers)")
    ap.add_argument("--repeat", type=int, default=3, help="writes per writer; the median is printed (default 3)")
    args = ap.parse_args()
    sc = load_scenario(args.scenario)
    t0 = time.perf_counter()
    res = run_compare(sc)
    print(f"compare run of {sc.name}: {time.perf_counter() - t0:.1f} s (numba compile included on a cold cache)")
    frames = compare_frames(res, 1)  # --output-rate-hz 0: every IMU sample
    rows = outputs.table_rows(frames)
    cols = sum(len(materialize(f).columns) if not isinstance(f, outputs.LazyTable) else len(f.build(f.rows[:1]).columns)
               for f in frames.values())
    print(f"frames: {', '.join(frames)}; {rows} rows, {cols} columns in all")

    def build_only(_d):  # the floor both writers share: the tables built from the arrays, no file
        for f in frames.values():
            if isinstance(f, outputs.LazyTable):
                for i in range(0, max(len(f.rows), 1), f.block):
                    f.build(f.rows[i:i + f.block])

    t_build, all_build = timed(build_only, args.repeat)
    t_old, all_old = timed(lambda d: old_write(d, frames), args.repeat)
    t_csv, all_csv = timed(lambda d: outputs.write_outputs(d, frames, fmt="csv"), args.repeat)
    t_pq, all_pq = timed(lambda d: outputs.write_outputs(d, frames, fmt="parquet"), args.repeat)
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        old_write(d / "old", frames)
        outputs.write_outputs(d / "csv", frames, fmt="csv")
        outputs.write_outputs(d / "parquet", frames, fmt="parquet")
        size = {k: sum(p.stat().st_size for p in (d / k).iterdir()) / 1e6 for k in ("old", "csv", "parquet")}
        for name, f in frames.items():
            df = materialize(f)
            tablefile.check_round_trip(d / "csv" / f"{name}.csv", df)
            tablefile.check_round_trip(d / "parquet" / f"{name}.parquet", df)
            pd.testing.assert_frame_equal(pd.read_csv(d / "csv" / f"{name}.csv"), pd.read_parquet(d / "parquet" / f"{name}.parquet"),
                                          check_exact=True, check_dtype=False)
            del df
    print(f"building the tables only        : {t_build:7.2f} s  ({', '.join(f'{t:.2f}' for t in all_build)}) "
          "(included in each writer's time)")
    print(f"old writer (pandas to_csv)      : {t_old:7.2f} s  ({', '.join(f'{t:.2f}' for t in all_old)}), {size['old']:.0f} MB")
    print(f"new CSV writer (pyarrow.csv)    : {t_csv:7.2f} s  ({', '.join(f'{t:.2f}' for t in all_csv)}), {size['csv']:.0f} MB"
          f"  -> {t_old / t_csv:.1f}x faster")
    print(f"Parquet writer (pyarrow.parquet): {t_pq:7.2f} s  ({', '.join(f'{t:.2f}' for t in all_pq)}), {size['parquet']:.0f} MB"
          f"  -> {t_old / t_pq:.1f}x faster")
    print("round trip: every float of every new CSV and Parquet file reads back bit for bit; CSV and Parquet load to equal DataFrames")


if __name__ == "__main__":
    main()
