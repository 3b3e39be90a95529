"""mkdocs hooks: the reference pages generated from the code, and the tutorials executed.

- ``reference/cli.md``: every command's ``--help`` from the argparse parser (``cli.build_parser``).
- ``reference/columns.md``: the output tables' columns from ``columns`` / ``frames`` (the names
  the writers use).
- ``reference/spec-keys.md``: every key of the IMU, GPS and baro spec files with its default and
  its comment, read from the spec dataclasses.
- ``tutorials/*.md``: each ``docs/tutorials/*.py`` script (``# %%`` cells, markdown in ``# ``
  comment lines of a ``# %% [markdown]`` cell) is executed cell by cell at build time; the page
  shows the code, what it printed and the figures it drew. A failing tutorial fails the build.
  ``IRSFUSION_DOCS_EXECUTE=0`` shows the code without running it (a quick local preview).

Nothing is written into ``docs/``: the pages are generated files of the build."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import os
import re
import tempfile
import traceback
from pathlib import Path

from mkdocs.structure.files import File

DOCS = Path(__file__).resolve().parent


def _cli_page() -> str:
    from irsfusion import cli

    ap = cli.build_parser()
    out = ["# Command line reference", "",
           "Generated from the argparse parser (`irsfusion.cli.build_parser`) when the site is built.", "",
           "```text", ap.format_help().rstrip(), "```", ""]
    sub = next(a for a in ap._actions if isinstance(a, argparse._SubParsersAction))
    for name, sp in sub.choices.items():
        out += [f"## `irsfusion {name}`", "", "```text", sp.format_help().rstrip(), "```", ""]
    return "\n".join(out)


def _columns_page() -> str:
    from irsfusion import columns, frames

    rows = [("truth.csv, free.csv (solution)", columns.TRUTH_COLUMNS),
            ("imu.csv (increments)", columns.IMU_INC_COLUMNS),
            ("IMU rate log (recorded input)", columns.IMU_RATE_COLUMNS),
            ("gps.csv", columns.GPS_COLUMNS + columns.GPS_VEL_COLUMNS),
            ("GPS log: a fix's own sigmas (optional)", columns.GPS_SD_COLUMNS + columns.GPS_VEL_SD_COLUMNS),
            ("baro.csv", columns.BARO_COLUMNS),
            ("odometer log", columns.ODOMETER_COLUMNS),
            ("errors (computed - true) in free.csv / aided.csv", columns.ERROR_COLUMNS),
            ("aided.csv (and smoothed.csv)", frames.AIDED_COLUMNS),
            ("innovations.csv", columns.INNOVATION_COLUMNS)]
    out = ["# Output columns", "",
           "Generated from `irsfusion.columns` and `irsfusion.frames` (the tuples the writers use) "
           "when the site is built. The meaning of each table: [Output files and columns](../outputs.md).", ""]
    for title, cols in rows:
        out += [f"## {title}", "", ", ".join(f"`{c}`" for c in cols), ""]
    return "\n".join(out)


_FIELD = re.compile(r"^\s+(\w+):\s*[^=#]+=\s*([^#]+?)\s*#\s*(.*)$")


def _spec_rows(cls):
    import inspect

    comments = {}
    for line in inspect.getsource(cls).splitlines():
        m = _FIELD.match(line)
        if m:
            comments[m.group(1)] = m.group(3)
    doc = inspect.getdoc(cls) or ""
    for line in doc.splitlines():  # "key   description" lines of a docstring
        m = re.match(r"^(\w+)\s{2,}(.+)$", line)
        if m and m.group(1) not in comments:
            comments[m.group(1)] = m.group(2)
    for f in dataclasses.fields(cls):
        if f.name in ("name", "source"):
            continue
        default = "" if f.default is dataclasses.MISSING else repr(f.default)
        yield f.name, default, comments.get(f.name, "").replace("|", "\\|")


def _spec_page() -> str:
    from irsfusion.sensors.baro import BaroSpec
    from irsfusion.sensors.gps import GpsSpec
    from irsfusion.sensors.imu import ImuSpec

    out = ["# Sensor spec keys", "",
           "Generated from the spec dataclasses (`ImuSpec`, `GpsSpec`, `BaroSpec`) when the site is built: "
           "every key a spec file's `[imu]`, `[gps]` or `[baro]` table accepts, with its default and meaning. "
           "The file format: [Sensor specification files](../specs.md).", ""]
    for table, cls in (("imu", ImuSpec), ("gps", GpsSpec), ("baro", BaroSpec)):
        out += [f"## `[{table}]`", "", "| key | default | meaning |", "|---|---|---|"]
        out += [f"| `{k}` | {d} | {c} |" for k, d, c in _spec_rows(cls)]
        out.append("")
    return "\n".join(out)


# ---- tutorials ------------------------------------------------------------------------------

def _cells(src: str):
    """(kind, text) per ``# %%`` cell; kind "markdown" for ``# %% [markdown]`` cells."""
    cells, kind, buf = [], "code", []
    for line in src.splitlines():
        if line.startswith("# %%"):
            if any(s.strip() for s in buf):
                cells.append((kind, "\n".join(buf).strip("\n")))
            kind, buf = ("markdown" if "[markdown]" in line else "code"), []
        else:
            buf.append(line)
    if any(s.strip() for s in buf):
        cells.append((kind, "\n".join(buf).strip("\n")))
    return cells


def _run_tutorial(path: Path, execute: bool, img_prefix: str):
    """The page's markdown and the images [(name, png bytes)]."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cells = _cells(path.read_text())
    md, images = [], []
    ns = {"__name__": "__main__", "__file__": str(path)}
    cwd = os.getcwd()
    with tempfile.TemporaryDirectory(prefix="irsfusion-docs-") as work:
        os.chdir(work)  # the tutorial's outputs go to a scratch folder
        try:
            for i, (kind, text) in enumerate(cells):
                if kind == "markdown":
                    md.append("\n".join(re.sub(r"^# ?", "", s) for s in text.splitlines()))
                    continue
                md.append(f"```python\n{text}\n```")
                if not execute:
                    continue
                buf = io.StringIO()
                try:
                    with contextlib.redirect_stdout(buf):
                        exec(compile(text, f"{path.name} cell {i}", "exec"), ns)
                except Exception as e:
                    raise RuntimeError(f"tutorial {path.name}, cell {i}: {e}\n{traceback.format_exc()}") from e
                if buf.getvalue().strip():
                    md.append(f"```text\n{buf.getvalue().rstrip()}\n```")
                for num in plt.get_fignums():
                    fig = plt.figure(num)
                    b = io.BytesIO()
                    fig.savefig(b, format="png", dpi=90, bbox_inches="tight")
                    name = f"{path.stem}_{len(images)}.png"
                    images.append((name, b.getvalue()))
                    md.append(f"![figure {len(images)}]({img_prefix}{name})")
                plt.close("all")
        finally:
            os.chdir(cwd)
    return "\n\n".join(md) + "\n", images


def on_files(files, config):
    files.append(File.generated(config, "reference/cli.md", content=_cli_page()))
    files.append(File.generated(config, "reference/columns.md", content=_columns_page()))
    files.append(File.generated(config, "reference/spec-keys.md", content=_spec_page()))
    execute = os.environ.get("IRSFUSION_DOCS_EXECUTE", "1") != "0"
    for path in sorted((DOCS / "tutorials").glob("*.py")):
        page, images = _run_tutorial(path, execute, "img/")
        files.append(File.generated(config, f"tutorials/{path.stem}.md", content=page))
        for name, data in images:
            files.append(File.generated(config, f"tutorials/img/{name}", content=data))
    return files

