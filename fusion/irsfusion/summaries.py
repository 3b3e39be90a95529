"""summary.json: one vocabulary for every command.

Every summary.json starts with ``"kind"`` (:data:`KINDS`: which command wrote it and so which
keys it holds) and ``"schema_version"`` (:data:`SCHEMA_VERSION`, raised when a key is renamed or
removed or changes meaning; adding a key keeps it). The keys of each kind are specified by a JSON
Schema shipped in the package, ``irsfusion/schemas/<kind>.schema.json`` (:func:`schema`), and
checked by :func:`validate` (the subset of JSON Schema 2020-12 those files use: type, required,
properties, additionalProperties, items, enum, const, minimum, allOf, anyOf, and $ref to
``$defs`` of the same file or of ``defs.schema.json``). Each kind
has one author: ``simulate``, ``free`` and ``compare`` :mod:`irsfusion.pipeline`, ``run``
:mod:`irsfusion.recorded.run`, ``montecarlo`` :mod:`irsfusion.montecarlo`.
"""

from __future__ import annotations

import json
import math
from importlib import resources
from pathlib import Path

import numpy as np

__all__ = ["KINDS", "SCHEMA_VERSION", "SchemaError", "filter_block", "header", "json_ready", "schema", "validate"]

SCHEMA_VERSION = 1
KINDS = ("simulate", "free", "compare", "run", "montecarlo")


class SchemaError(ValueError):
    """A summary that does not follow the schema of its kind; the message names the key path."""


def header(kind: str) -> dict:
    """The first two keys of a summary.json of ``kind``."""
    if kind not in KINDS:
        raise ValueError(f"summary kind must be one of {', '.join(KINDS)}, got {kind!r}")
    return {"kind": kind, "schema_version": SCHEMA_VERSION}


def json_ready(x):
    """Plain JSON types: numpy scalars to Python, non-finite floats to null (NaN is not JSON),
    tuples to lists, paths to strings; dict keys to strings."""
    if isinstance(x, dict):
        return {str(k): json_ready(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_ready(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, Path):
        return str(x)
    return x


def _schema_file(name: str) -> dict:
    return json.loads(resources.files("irsfusion").joinpath("schemas", name).read_text())


def schema(kind: str) -> dict:
    """The JSON Schema of a summary.json of ``kind``, read from the package."""
    if kind not in KINDS:
        raise ValueError(f"summary kind must be one of {', '.join(KINDS)}, got {kind!r}")
    return _schema_file(f"{kind}.schema.json")


_TYPES = {"object": dict, "array": list, "string": str, "boolean": bool, "null": type(None)}


def _is(value, t) -> bool:
    if t == "number":
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if t == "integer":
        return isinstance(value, int) and not isinstance(value, bool)
    return isinstance(value, _TYPES[t])


def _resolve(ref: str, doc: dict) -> tuple[dict, dict]:
    """(sub-schema, the document it lives in) of ``file.json#/$defs/name`` or ``#/$defs/name``."""
    file, _, frag = ref.partition("#")
    if file:
        doc = _schema_file(file)
    node = doc
    for part in frag.strip("/").split("/") if frag.strip("/") else ():
        node = node[part]
    return node, doc


def _check(value, sch, doc, path):
    """Check ``value`` against schema ``sch`` (of document ``doc``); SchemaError at ``path``."""
    if "$ref" in sch:
        sub, sub_doc = _resolve(sch["$ref"], doc)
        _check(value, sub, sub_doc, path)
    for sub in sch.get("allOf", ()):
        _check(value, sub, doc, path)
    if "anyOf" in sch:
        errs = []
        for sub in sch["anyOf"]:
            try:
                _check(value, sub, doc, path)
                break
            except SchemaError as exc:
                errs.append(str(exc))
        else:
            raise SchemaError(f"{path}: matches none of the allowed forms ({'; '.join(errs)})")
    if "type" in sch:
        types = sch["type"] if isinstance(sch["type"], list) else [sch["type"]]
        if not any(_is(value, t) for t in types):
            raise SchemaError(f"{path}: expected {' or '.join(types)}, got {type(value).__name__} {value!r:.60}")
    if "const" in sch and value != sch["const"]:
        raise SchemaError(f"{path}: expected {sch['const']!r}, got {value!r}")
    if "enum" in sch and value not in sch["enum"]:
        raise SchemaError(f"{path}: expected one of {sch['enum']!r}, got {value!r}")
    if "minimum" in sch and _is(value, "number") and value < sch["minimum"]:
        raise SchemaError(f"{path}: {value!r} is below the minimum {sch['minimum']!r}")
    if isinstance(value, dict):
        for key in sch.get("required", ()):
            if key not in value:
                raise SchemaError(f"{path}: required key {key!r} is missing")
        props = sch.get("properties", {})
        extra = sch.get("additionalProperties", True)
        for key, v in value.items():
            if key in props:
                _check(v, props[key], doc, f"{path}.{key}")
            elif extra is False:
                raise SchemaError(f"{path}: key {key!r} is not in the schema")
            elif isinstance(extra, dict):
                _check(v, extra, doc, f"{path}.{key}")
    if isinstance(value, list) and "items" in sch:
        for i, v in enumerate(value):
            _check(v, sch["items"], doc, f"{path}[{i}]")


def validate(summary: dict, kind: str | None = None) -> None:
    """Raise :class:`SchemaError` naming the first key path where ``summary`` departs from the
    schema of its kind (``kind`` defaults to ``summary["kind"]``)."""
    if not isinstance(summary, dict):
        raise SchemaError("summary: expected an object")
    kind = summary.get("kind") if kind is None else kind
    if kind not in KINDS:
        raise SchemaError(f"summary.kind: expected one of {', '.join(KINDS)}, got {kind!r}")
    if summary.get("kind") != kind:
        raise SchemaError(f"summary.kind: expected {kind!r}, got {summary.get('kind')!r}")
    sch = schema(kind)
    _check(summary, sch, sch, "summary")


def filter_block(cfg, setup) -> dict:
    """The ``"filter"`` block of summary.json (compare, run): the filter configuration in use."""
    lay = setup.layout
    out = {"n_states": lay.n, "cov_interval_s": cfg.cov_interval_s, "gate_probability": cfg.gate_probability,
           "scale_factor_states": cfg.scale_factor_states, "gps_error_states": lay.GPS is not None,
           "gps_velocity": cfg.gps_velocity}
    if getattr(cfg, "gnss_gate_probability", None) is not None:  # only when set ([integrity] sets it)
        out["gnss_gate_probability"] = cfg.gnss_gate_probability
    if lay.misalignment:  # only when on: a summary without these states is as before they existed
        out["misalignment_states"] = True
    if lay.BGM is not None or lay.BAM is not None:  # likewise the bias Gauss-Markov states ([filter] bias_gm_states)
        out["bias_gm_states"] = True
    return out
