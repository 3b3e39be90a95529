"""The bundled scenarios and sensor specs, read through :mod:`importlib.resources`.

Source layout: the TOML files live in the top-level ``scenarios/`` and ``models/`` folders of the
checkout. The wheel maps them into the package as ``irsfusion/_data/scenarios`` and
``irsfusion/_data/models`` (``pyproject.toml``: ``package-dir``), so an installed package reads
them from inside itself, wherever it is installed. A source checkout used in place (the package
on ``PYTHONPATH``, or an editable install) has no ``_data`` folder inside the package; then, and
only then, the two top-level folders beside the ``fusion/`` source root are the bundle.
"""

from __future__ import annotations

import importlib.resources
from pathlib import Path

KINDS = ("scenarios", "models", "examples")  # examples: the demo run files (irsfusion examples DIR)


def bundle(kind: str):
    """The folder (a :class:`pathlib.Path` for any file-system install) of the bundled
    ``kind`` ("scenarios", "models" or "examples")."""
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    inside = importlib.resources.files("irsfusion") / "_data" / kind
    if inside.is_dir():
        return inside
    # source checkout in place: fusion/irsfusion/ -> the checkout's top-level folder
    return Path(__file__).resolve().parents[2] / kind


def bundled_names(kind: str) -> list[str]:
    """Names (file stems) of the bundled TOML files of ``kind``, sorted."""
    folder = bundle(kind)
    if not folder.is_dir():
        return []
    return sorted(p.name[: -len(".toml")] for p in folder.iterdir() if p.name.endswith(".toml"))


def bundled_file(kind: str, name: str):
    """The bundled ``name.toml`` of ``kind``, or None when there is none."""
    p = bundle(kind) / f"{name}.toml"
    return p if p.is_file() else None


def describe(kind: str, name: str) -> str:
    """One line about a bundled file: its ``description`` (scenarios) or ``source`` (specs),
    with the sensor table it holds for a spec."""
    import tomllib

    p = bundled_file(kind, name)
    with p.open("rb") as f:
        data = tomllib.load(f)
    if kind == "scenarios":
        text = data.get("description", "")
    else:
        table = next((t for t in ("imu", "gps", "baro") if t in data), "?")
        text = f"[{table}] {data.get('source', '')}"
    return " ".join(str(text).split())
