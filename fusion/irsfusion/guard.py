"""The command line's guard: option validators (argparse errors, exit 2), the pre-flight checks of
the environment (dask scheduler reachable, memory estimate under the limit), the output folder
transaction around each command, and the exception guard (an error of the input or environment
is one line and exit 2; anything else one line, exit 1, with the traceback under ``--debug``)."""

from __future__ import annotations

import argparse
import math
import os
import sys
import traceback

from .config import ConfigError
from .estimate import HOURS_ENV, MEMORY_ENV  # noqa: F401 (the limits' environment variables, re-exported)

#: Seconds to wait for a TCP connection to a --scheduler before refusing it.
CONNECT_TIMEOUT_S = 3.0
SCHEDULER_SCHEMES = ("tcp", "tls", "ws", "wss")


# ---- argparse types -----------------------------------------------------------------------------


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None


def _float(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not math.isfinite(x):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return x


def seed_type(text: str) -> int:
    """A seed of numpy's generator: an integer >= 0."""
    v = _int(text)
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0 (a numpy seed), got {text!r}")
    return v


def positive_int(text: str) -> int:
    v = _int(text)
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}")
    return v


def nonnegative_float(text: str) -> float:
    v = _float(text)
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return v


def positive_float(text: str) -> float:
    v = _float(text)
    if v <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return v


#: --output-rate-hz above this is a unit slip (5x the 2000-Hz IMU-rate limit of a scenario, scenario.ImuConfig;
#: a rate between the IMU rate and it writes every IMU sample, outputs.decimation_step).
MAX_OUTPUT_RATE_HZ = 1e4


def output_rate_type(text: str) -> float:
    v = nonnegative_float(text)
    if v > MAX_OUTPUT_RATE_HZ:
        raise argparse.ArgumentTypeError(f"must be <= {MAX_OUTPUT_RATE_HZ:g} Hz (above any IMU rate; 0 writes every IMU "
                                         f"sample), got {text!r}")
    return v


def parse_scheduler(text: str) -> tuple[str, str, int]:
    """``[scheme://]host:port`` -> (scheme, host, port); scheme tcp (default), tls, ws or wss."""
    s = text.strip()
    scheme, sep, rest = s.partition("://")
    if not sep:
        scheme, rest = "tcp", s
    if scheme not in SCHEDULER_SCHEMES:
        raise argparse.ArgumentTypeError(f"scheme must be one of {', '.join(SCHEDULER_SCHEMES)} "
                                         f"(tcp://host:8786), got {text!r}")
    rest = rest.rstrip("/")
    if rest.startswith("["):  # [ipv6]:port
        host, _, port = rest[1:].partition("]")
        port = port[1:] if port.startswith(":") else ""
    else:
        host, _, port = rest.rpartition(":")
    if not host or any(c in host for c in "/ @?#") or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise argparse.ArgumentTypeError(f"must be [tcp://]HOST:PORT with a port 1-65535 (tcp://host:8786), got {text!r}")
    return scheme, host, int(port)


def scheduler_type(text: str) -> str:
    scheme, host, port = parse_scheduler(text)
    h = f"[{host}]" if ":" in host else host
    return f"{scheme}://{h}:{port}"


def report_output_type(text: str) -> str:
    if text.strip() == "":
        raise argparse.ArgumentTypeError("must name a PDF file, got an empty string")
    if os.path.isdir(text):
        raise argparse.ArgumentTypeError(f"{text!r} is an existing folder; give the PDF file name")
    return text


def _types():
    from .outdir import out_argument

    return {"seed": seed_type, "output_rate_hz": output_rate_type, "workers": positive_int, "chunk_rows": positive_int,
            "runs": positive_int, "decimate_s": positive_float, "scheduler": scheduler_type, "out": out_argument}


def install(ap: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Put the validators on the options of every subcommand (by destination), and add ``--debug``
    (every command) and ``--overwrite`` (every command writing a folder)."""
    types = _types()
    ap.add_argument("--debug", action="store_true", default=False, help="show the Python traceback of an error")
    for action in ap._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sp in action.choices.items():
                dests = set()
                for a in sp._actions:
                    dests.add(a.dest)
                    if a.dest in types:
                        a.type = types[a.dest]
                    elif name == "report" and a.dest == "output":
                        a.type = report_output_type
                sp.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                                help="show the Python traceback of an error")
                if "out" in dests or name == "report":
                    sp.add_argument("--overwrite", action="store_true", default=False,
                                    help="write into a folder even if it holds files irsfusion did not write "
                                         "(those with an output's name are replaced, the others kept)")
    return ap


# ---- pre-flight ---------------------------------------------------------------------------------


def check_scheduler(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """Refuse an unreachable scheduler quickly (TCP connect with a short timeout)."""
    import socket

    _, host, port = parse_scheduler(address)
    try:
        socket.create_connection((host, port), timeout=timeout_s).close()
    except OSError as exc:
        reason = "timed out" if isinstance(exc, (socket.timeout, TimeoutError)) else (exc.strerror or str(exc))
        raise ConfigError(f"--scheduler {address}: cannot connect within {timeout_s:g} s ({reason}); is the dask "
                          "scheduler running there?") from None


def _limit(env: str, default: float, what: str) -> float:
    raw = os.environ.get(env)
    if raw is None or raw.strip() == "":
        return default
    try:
        v = float(raw)
    except ValueError:
        v = float("nan")
    if not math.isfinite(v) or v <= 0:
        raise ConfigError(f"environment {env}: {what} must be a positive number, got {raw!r}")
    return v


def physical_memory_gib() -> float:
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    except (ValueError, OSError, AttributeError):
        return 16.0


def preflight(args) -> None:
    """Checks before any work: the --scheduler answers; the scenario's estimated memory and time
    are under the limits (:mod:`irsfusion.estimate`)."""
    if getattr(args, "scheduler", None):
        check_scheduler(args.scheduler)
    cmd = getattr(args, "cmd", None)
    txn = _out_transaction(args)
    if txn is not None:  # the --out folder's place first (a file, the root, the current folder)
        txn.check_place()
    if cmd == "run" and getattr(args, "out", None) is not None and os.path.isfile(args.runfile):
        # an output path equal to an input (log, truth, run file, spec) is refused before the
        # folder is even looked at, whatever --overwrite says (issue 18)
        from .checks import refuse_outputs_over_inputs, runfile_inputs
        from .recorded import load_runfile

        refuse_outputs_over_inputs(runfile_inputs(load_runfile(args.runfile)), args.out)
    if cmd not in ("simulate", "free", "compare", "montecarlo", "report"):
        return
    source = args.source if cmd == "report" else args.scenario
    if cmd == "report" and source is not None and os.path.isdir(source):
        return
    if cmd == "report" and source is not None:  # neither a run folder nor a scenario: said so (issue 25)
        from .checks import check_report_source

        check_report_source(source)
    from .estimate import check_resources
    from .scenario import load_scenario

    sc = load_scenario(source)
    dec = getattr(args, "decimate_s", None)
    if cmd == "montecarlo" and dec is not None and dec > sc.duration_s:  # the statistics grid would be empty (issue 27)
        raise ConfigError(f"--decimate-s {dec:g}: above the {sc.duration_s:g} s flight of {source or sc.name}; the grid of "
                          "the statistics needs at least one epoch inside it")
    if getattr(args, "out", None) is not None:  # outputs never over the scenario's inputs (issue 18)
        from .checks import refuse_outputs_over_inputs, scenario_inputs

        refuse_outputs_over_inputs(scenario_inputs(sc, getattr(args, "imu", None)), args.out)
    check_resources(sc, cmd, runs=getattr(args, "runs", 1), workers=getattr(args, "workers", None),
                    decimate_s=getattr(args, "decimate_s", 1.0), source=source,
                    max_gib=_limit(MEMORY_ENV, 0.75 * physical_memory_gib(), "the memory limit in GiB"),
                    max_hours=_limit(HOURS_ENV, 24.0, "the time limit in hours"))


# ---- the guard ----------------------------------------------------------------------------------


def _out_transaction(args):
    """The transaction of the command's --out folder (report makes its own), or None."""
    out = getattr(args, "out", None)
    if out is None or getattr(args, "cmd", None) == "report":
        return None
    from .outdir import Transaction

    return Transaction(out, option="--out", overwrite=getattr(args, "overwrite", False), command=args.cmd)


def run(func, args, known: tuple) -> int:
    """Run a parsed command under the guard; returns the exit status."""
    from .outdir import OutDirError

    debug = getattr(args, "debug", False)
    known = tuple(known) + (OutDirError,)
    try:
        preflight(args)
        txn = _out_transaction(args)
        if txn is None:
            func(args)
        else:
            with txn:
                func(args)
    except known as exc:
        if debug:
            traceback.print_exc()
        from .checks import plain_message

        print(f"irsfusion: error: {plain_message(str(exc))}", file=sys.stderr)  # no np.float64(...) reprs
        return 2
    except MemoryError:
        if debug:
            traceback.print_exc()
        print(f"irsfusion: error: out of memory; the run needs more than this machine gives it (the upfront estimate "
              f"is limited by {MEMORY_ENV}; shorten the scenario or lower --output-rate-hz / --workers)", file=sys.stderr)
        return 2
    except BrokenPipeError:  # stdout closed early (irsfusion presets | head): not an error
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except KeyboardInterrupt:
        print("irsfusion: interrupted; the output folder keeps its previous contents", file=sys.stderr)
        return 130
    except OSError as exc:
        if debug:
            traceback.print_exc()
        if getattr(exc, "filename", None):
            print(f"irsfusion: error: {exc.filename}: {exc.strerror or exc}", file=sys.stderr)
            return 2
        print(f"irsfusion: internal error: {type(exc).__name__}: {exc} (run with --debug for the traceback)",
              file=sys.stderr)
        return 1
    except Exception as exc:  # noqa: BLE001 -- the guard: never a bare traceback for the user
        if debug:
            traceback.print_exc()
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        print(f"irsfusion: internal error: {type(exc).__name__}" + (f": {msg}" if msg else "")
              + ("" if debug else " (run with --debug for the traceback)"), file=sys.stderr)
        return 1
    return 0
