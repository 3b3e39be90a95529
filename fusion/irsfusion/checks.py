"""Input protection shared by the commands: an output must never land on an input of the run.

:func:`refuse_outputs_over_inputs` is called with the run's input files (logs, truth, run file,
scenario, sensor specs) before anything is computed. It refuses, whatever ``--overwrite`` says:
  * an output file (``-o report.pdf``) that is an input file;
  * an output folder that is an input file, or that holds an input file at any depth -- the
    outputs are written as a set into that folder (and a transactional writer replaces the folder
    as a whole), so an input inside it could be overwritten or removed.
Paths are compared after ``Path.resolve()`` (symbolic links and ``..`` followed). Blind spot:
hard links to an input under another name are not recognised (no inode comparison across
filesystems is attempted).
"""

from __future__ import annotations

import re
from pathlib import Path

from .config import ConfigError, resolve_named_file


def _real(p) -> Path:
    return Path(p).expanduser().resolve()


def refuse_outputs_over_inputs(inputs: dict, out_dir=None, out_files=(), option: str = "--out") -> None:
    """``inputs``: {label: path} of the run's input files (None values are skipped);
    ``out_dir``: the output folder (or None); ``out_files``: (option, path) pairs of single output
    files. Raises ConfigError naming the option, the output path and the input it would hit."""
    real_inputs = [(label, Path(p), _real(p)) for label, p in inputs.items() if p is not None]
    for opt, f in out_files:
        rf = _real(f)
        for label, p, rp in real_inputs:
            if rf == rp:
                raise ConfigError(f"{opt} {f}: is the run's input {label} ({p}); irsfusion never writes over its inputs "
                                  "(whatever --overwrite says): choose another file")
    if out_dir is None:
        return
    ro = _real(out_dir)
    for label, p, rp in real_inputs:
        if ro == rp:
            raise ConfigError(f"{option} {out_dir}: is the run's input {label} ({p}), not a folder for the outputs")
        if ro in rp.parents:
            raise ConfigError(f"{option} {out_dir}: the output folder holds the run's input {label} ({p}); the outputs "
                              "would overwrite or remove it, whatever --overwrite says: choose another folder")


def runfile_inputs(rf) -> dict:
    """{label: path} of every input of a loaded run file (runfile.RunFile)."""
    key = "gps" if rf.logs.format == "csv" else "gnss"
    out = {"run file": rf.path, "[logs] imu": rf.imu_path, f"[logs] {key}": rf.gps_path, "[logs] baro": rf.baro_path,
           "[logs] truth": rf.truth_path}
    if getattr(rf, "ubx_path", None) is not None:
        out["[logs] ubx"] = rf.ubx_path
    out["[imu] spec"] = resolve_named_file(rf.imu.spec, "models", rf.path, "imu.spec")
    out["[gps] spec"] = resolve_named_file(rf.gps.spec, "models", rf.path, "gps.spec")
    if rf.baro is not None:
        out["[baro] spec"] = resolve_named_file(rf.baro.spec, "models", rf.path, "baro.spec")
    return out


def scenario_inputs(sc, imu_override=None) -> dict:
    """{label: path} of a loaded scenario's file and of the spec files it names."""
    out = {"scenario": sc.path}
    names = [("imu.spec", sc.imu.spec, True), ("gps.spec", sc.gps.spec, sc.gps.enabled),
             ("baro.spec", sc.baro.spec, sc.baro.enabled), ("filter.imu_spec", sc.filter.imu_spec, True),
             ("filter.gps_spec", sc.filter.gps_spec, sc.gps.enabled), ("filter.baro_spec", sc.filter.baro_spec, sc.baro.enabled)]
    for key, name, used in names:
        if name is not None and used:
            out[key] = resolve_named_file(name, "models", sc.path, key)
    if imu_override is not None:
        out["--imu"] = resolve_named_file(imu_override, "models", None, "--imu")
    return out


def check_report_source(source: str) -> None:
    """``irsfusion report SOURCE``: an existing run directory, a scenario file or a bundled
    scenario name; anything else is a ConfigError saying so (a mistyped run folder is not looked
    up as a scenario name), with the closest bundled name or sibling folder suggested."""
    import difflib
    import os

    from .resources import bundled_file, bundled_names

    p = Path(source)
    if p.is_dir() or p.is_file() or (p.suffix != ".toml" and bundled_file("scenarios", str(source)) is not None):
        return
    parent = p.parent if str(p.parent) else Path(".")
    folders = [d for d in (os.listdir(parent) if parent.is_dir() else []) if (parent / d / "summary.json").is_file()]
    names = [str(parent / d) if str(p.parent) not in ("", ".") else d for d in folders] + bundled_names("scenarios")
    close = difflib.get_close_matches(str(source), names, n=1)
    raise ConfigError(f"{source}: no such run directory, scenario file or bundled scenario"
                      + (f"; did you mean {close[0]!r}?" if close else "")
                      + " (a run directory is the --out folder of compare, run or montecarlo; 'irsfusion presets' "
                        "lists the scenarios)")


LEVER_ARM_MAX_M = 100.0  # the largest aircraft (An-225: 84 m long, 88 m span) keeps its antenna within 100 m


def check_lever_arm(lever_arm_m) -> None:
    """ValueError for a lever arm longer than LEVER_ARM_MAX_M (a unit slip: mm or cm for m)."""
    n = sum(x * x for x in lever_arm_m) ** 0.5
    if not n <= LEVER_ARM_MAX_M:
        raise ValueError(f"lever_arm_m {list(lever_arm_m)} is {n:.6g} m long, above {LEVER_ARM_MAX_M:g} m (no airframe is "
                         "that large: millimetres or centimetres given as metres?)")


_NP_SCALAR = re.compile(r"np\.(?:float|int|uint|bool_)\d*\(([^()]*)\)")


def plain_message(msg: str) -> str:
    """A message as the user should read it: numpy scalar reprs (``np.float64(1.5)``, numpy >= 2)
    become their plain value (``1.5``). The CLI prints every error through this."""
    return _NP_SCALAR.sub(r"\1", msg)
