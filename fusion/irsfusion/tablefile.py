"""Table files of the outputs: CSV (round-trip precision) or Parquet, written with pyarrow.

Why pyarrow: ``pandas.DataFrame.to_csv`` formats every double through Python's ``repr`` (the
shortest string that round-trips), which made writing the CSV tables the largest cost of a
recorded-log run. pyarrow's CSV writer formats doubles in C++ with the same guarantee (shortest
round-trip representation, double-conversion's ``ToShortest``), several times faster
(``benchmarks/write_speed.py``); :func:`check_round_trip` verifies it on written files.
Parquet stores the same columns, names and values in binary (float64 exactly).

Conventions kept from the pandas writer: no index column, unquoted header and text; a missing
value (NaN) is an empty CSV field, read back as NaN; integer columns stay integers, text columns
(``sensor``) text. One difference: a whole-number double is written ``2`` (pandas: ``2.0``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

FORMATS = ("csv", "parquet")
SUFFIX = {"csv": ".csv", "parquet": ".parquet"}


def check_format(fmt: str) -> str:
    if fmt not in FORMATS:
        raise ValueError(f"--format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    return fmt


def _arrow(df: pd.DataFrame, schema=None):
    import pyarrow as pa

    return pa.Table.from_pandas(df, schema=schema, preserve_index=False)


class TableWriter:
    """Write a table block by block (each block a DataFrame with the same columns) to ``path``
    in ``fmt``; use as a context manager."""

    def __init__(self, path, fmt: str = "csv"):
        self.path, self.fmt = Path(path), check_format(fmt)
        self._w = None
        self._schema = None
        self._sink = None

    def write(self, df: pd.DataFrame) -> None:
        table = _arrow(df, self._schema)
        if self._w is None:
            self._schema = table.schema
            if self.fmt == "csv":
                import pyarrow.csv as pacsv

                self._sink = open(self.path, "wb")
                # the header unquoted, as pandas writes it; values never quoted (our text columns
                # are identifiers; pyarrow raises if one ever needed quotes)
                self._sink.write((",".join(self._schema.names) + "\n").encode())
                opts = pacsv.WriteOptions(include_header=False, quoting_style="none")
                self._w = pacsv.CSVWriter(self._sink, self._schema, write_options=opts)
            else:
                import pyarrow as pa
                import pyarrow.parquet as pq

                # dictionary encoding only for the text columns: on float columns of distinct
                # values it costs 4/5 of the write time and makes the file larger (same values)
                text = [f.name for f in self._schema if not (pa.types.is_floating(f.type) or pa.types.is_integer(f.type))]
                self._w = pq.ParquetWriter(str(self.path), self._schema, use_dictionary=text)
        self._w.write_table(table)

    def close(self) -> None:
        if self._w is not None:
            self._w.close()
        if self._sink is not None:
            self._sink.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def write_frame(path, df: pd.DataFrame, fmt: str = "csv") -> None:
    """Write one DataFrame (also an empty one: a header-only CSV / an empty Parquet table)."""
    with TableWriter(path, fmt) as w:
        w.write(df)


def locate(path) -> Path:
    """``name.csv`` as given, or the ``name.parquet`` beside it when only that exists (the
    readers take either format)."""
    path = Path(path)
    if path.is_file():
        return path
    for suffix in SUFFIX.values():
        alt = path.with_suffix(suffix)
        if alt.is_file():
            return alt
    return path


def exists(path) -> bool:
    return locate(path).is_file()


def columns_of(path) -> list[str]:
    """The column names of a CSV or Parquet table file."""
    path = Path(path)
    if path.suffix == ".parquet":
        import pyarrow.parquet as pq

        return list(pq.read_schema(path).names)
    with path.open() as fh:
        return [c.strip().strip('"') for c in fh.readline().strip().split(",")]


def read_table(path, columns=None, dtypes=None) -> pd.DataFrame:
    """Read a CSV or Parquet table (by its suffix) into a DataFrame, the ``columns`` only."""
    path = Path(path)
    cols = list(columns) if columns is not None else None
    if path.suffix == ".parquet":
        df = pd.read_parquet(path, columns=cols)
        return df.astype(dtypes) if dtypes else df
    return pd.read_csv(path, usecols=cols, dtype=dtypes)


def check_round_trip(path, df: pd.DataFrame) -> None:
    """Raise AssertionError unless every float column of the file at ``path`` reads back equal,
    bit for bit (NaN where NaN), to ``df``. (A float column whose values are all whole numbers
    is written ``0``, ``1``, ... and read back by pandas as integers: compared as floats.)"""
    back = read_table(path)
    assert list(back.columns) == list(df.columns), (list(back.columns), list(df.columns))
    for c in df.columns:
        a = df[c].to_numpy()
        if a.dtype.kind == "f":
            b = np.asarray(back[c].to_numpy(dtype=float), dtype=np.float64)
            # bit for bit, except that a -0 read back as an integer column loses its sign
            same = (a.view(np.int64) == b.view(np.int64)) | (np.isnan(a) & np.isnan(b)) | ((a == 0) & (b == 0))
            assert same.all(), f"{path}: column {c} differs at row {int(np.flatnonzero(~same)[0])}"
