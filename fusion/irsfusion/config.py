"""TOML -> frozen dataclass loading with one validator: every error names the file and the key.

A spec class is a frozen dataclass whose fields carry datasheet units in their names
(``gyro_bias_dph``). :func:`from_mapping` checks that every key is known, every value is a
finite number of the right shape (or a string / bool where the field says so), and raises
:class:`ConfigError` naming ``file: [table] key`` otherwise. Nothing is coerced silently: an
integer where a float is expected is accepted (TOML writes ``1`` for 1.0), a string is not.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import typing
from pathlib import Path


class ConfigError(ValueError):
    """A scenario, spec or run file is wrong; the message names the file and the key."""


def where(source: str | Path | None, table: str | None, key: str | None = None) -> str:
    parts = [str(source) if source else "<mapping>"]
    loc = ".".join(p for p in (table, key) if p)
    return f"{parts[0]}: {loc}" if loc else parts[0]


def load_toml(path: str | Path) -> dict:
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: file not found")
    raw = path.read_bytes()
    what = _not_text(raw)
    if what:
        raise ConfigError(f"{path}: {what}; a TOML file must be UTF-8 text")
    try:
        return tomllib.loads(raw.decode("utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None


def _not_text(raw: bytes) -> str:
    """Why ``raw`` is not UTF-8 text ('' when it is): a UTF-16/32 byte-order mark, NUL bytes
    (binary, or UTF-16 without a mark), or the first invalid byte with its line and column."""
    if raw[:2] in (b"\xff\xfe", b"\xfe\xff"):
        return "encoded as UTF-16 (byte-order mark at the start)"
    nul = raw.find(b"\x00")
    if nul >= 0:
        line = raw.count(b"\n", 0, nul) + 1
        return f"line {line}: a NUL byte (binary data or UTF-16 text)"
    try:
        raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        col = exc.start - (raw.rfind(b"\n", 0, exc.start) + 1) + 1
        return f"line {line}, column {col}: byte 0x{raw[exc.start]:02x} is not UTF-8 (binary data or another encoding)"
    return ""


def _check_value(value, hint, loc):
    origin = typing.get_origin(hint)
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{loc}: expected true/false, got {value!r}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{loc}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{loc}: must be finite, got {value!r}")
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{loc}: expected an integer, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{loc}: expected a string, got {value!r}")
        return value
    if origin is tuple:
        args = typing.get_args(hint)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{loc}: expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_check_value(v, args[0], f"{loc}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{loc}: expected {len(args)} values, got {len(value)}")
        return tuple(_check_value(v, a, f"{loc}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
    if dataclasses.is_dataclass(hint):  # a sub-table, e.g. [filter.zupt]
        file, _, table = loc.partition(": ")
        return from_mapping(hint, value, file, table)
    if origin is typing.Union or str(origin) == "<class 'types.UnionType'>":
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if value is None:
            return None
        return _check_value(value, args[0], loc)
    raise ConfigError(f"{loc}: unsupported field type {hint}")


def from_mapping(cls, data: dict, file=None, table: str | None = None, /, **extra):
    """Build the frozen dataclass ``cls`` from ``data``; unknown keys, wrong types and
    non-finite numbers raise ConfigError naming the ``file`` and the key. ``extra`` fields
    (e.g. name, source) override the mapping."""
    source = file
    if not isinstance(data, dict):
        raise ConfigError(f"{where(source, table)}: expected a table")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(
            f"{where(source, table, unknown[0])}: unknown key (known keys: {', '.join(sorted(fields))})"
        )
    kwargs = {}
    for name, f in fields.items():
        if name in extra:
            kwargs[name] = extra[name]
            continue
        if name not in data:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise ConfigError(f"{where(source, table, name)}: required key is missing")
            continue
        kwargs[name] = _check_value(data[name], hints[name], where(source, table, name))
    obj = cls(**kwargs)
    validate = getattr(obj, "validate", None)
    if validate is not None:
        try:
            validate()
        except ValueError as exc:
            raise ConfigError(f"{where(source, table)}: {exc}") from None
    return obj


def resolve_named_file(name_or_path: str, folder: str, source=None, key=None):
    """A bundled name (``tactical``) looked up in the package's ``models`` or ``scenarios``
    (:mod:`irsfusion.resources`), or a file path (absolute, or relative to the file that names
    it, else to the current directory)."""
    from . import resources

    cand = Path(name_or_path)
    tries = []
    if cand.suffix == ".toml":
        if not cand.is_absolute() and source is not None:
            tries.append(Path(source).parent / cand)
        tries.append(cand)
    for t in tries:
        if t.is_file():
            return t
    bundled = resources.bundled_file(folder, str(name_or_path)) if cand.suffix != ".toml" else None
    if bundled is not None:
        return bundled
    known = resources.bundled_names(folder)
    import difflib

    close = difflib.get_close_matches(str(name_or_path), known, n=1, cutoff=0.6)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    # a name given on its own (the command line's scenario argument) is named by what it is, not <mapping>
    label = where(source, None, key) if source is not None else (key or _WHAT.get(folder, folder))
    raise ConfigError(
        f"{label}: no file or preset {name_or_path!r}{hint} (presets in {folder}: {', '.join(known)}; "
        f"'irsfusion presets' lists them)"
    )


_WHAT = {"scenarios": "scenario", "models": "sensor spec"}


def scenario_repr(sc) -> str:
    """One line about a scenario (flight or great-circle route): name, duration, segments, IMU,
    GPS outages, frame, seed and file."""
    outs = len(sc.gps.outages) if sc.gps.enabled else None
    nav = getattr(sc, "nav", None)
    parts = [f"{sc.duration_s:g} s", f"{len(sc.segments)} segments", f"IMU {sc.imu.spec} at {sc.imu.rate_hz:g} Hz",
             "no GPS" if outs is None else f"{outs} GPS outage{'s' if outs != 1 else ''}",
             f"frame {nav.frame if nav is not None else 'ned'}", f"seed {sc.seed}"]
    where = f", {sc.path.name}" if getattr(sc, "path", None) is not None else ""
    return f"{type(sc).__name__}({sc.name!r}: {', '.join(parts)}{where})"
