"""The irsfusion command line. Heavy imports happen inside the subcommands so that
``irsfusion --help`` starts fast; progress (phases, bars with rate and ETA, the first-compile
notice) goes to stderr through :class:`irsfusion.progress.Progress` -- plain rate-limited lines
when stderr is not a terminal, nothing with ``--quiet``."""

from __future__ import annotations

import argparse
import sys

from .progress import Progress as _Progress


def _write(p, out, frames, summary=None, fmt="csv"):
    """Write the tables with a bar over the rows (the writing phase of every command)."""
    from . import outputs

    with p.bar(outputs.table_rows(frames), f"writing {fmt.upper()}", unit="rows", unit_scale=True) as bar:
        return outputs.write_outputs(out, frames, summary, fmt=fmt, progress=bar.update)


def _scenario(args):
    from .scenario import load_scenario

    return load_scenario(args.scenario)


def _sim(args, sc, progress, kernels=None):
    from .progress import PROBE_SIMULATE
    from .simulate import resolve_imu_spec, simulate

    spec = resolve_imu_spec(sc, args.imu)  # validated before any work
    progress.compile_notice(kernels or PROBE_SIMULATE)
    progress(f"simulating {sc.name}: {sc.duration_s:.0f} s at {sc.imu.rate_hz:g} Hz, IMU {spec.name}")
    return simulate(sc, seed=args.seed, imu_spec=spec)


def _fmt_table(rows, header):
    widths = [max(len(str(r[i])) for r in rows + [header]) for i in range(len(header))]
    line = "  ".join(h.ljust(w) if i == 0 else h.rjust(w) for i, (h, w) in enumerate(zip(header, widths)))
    out = [line, "-" * len(line)]
    for r in rows:
        out.append("  ".join(str(c).ljust(w) if i == 0 else str(c).rjust(w) for i, (c, w) in enumerate(zip(r, widths))))
    return "\n".join(out)


def print_summary(summaries: dict):
    names = list(summaries)
    rows = []
    for key, label in [("horizontal_error_m", "horizontal error m"), ("vertical_error_m", "vertical error m"),
                       ("velocity_error_mps", "velocity error m/s"), ("attitude_error_deg", "attitude error deg")]:
        for stat in ("rms", "max", "final"):
            rows.append([f"{label} {stat}"] + [f"{summaries[n][key][stat]:.4g}" for n in names])
    rows.append(["drift NM/h"] + [f"{summaries[n]['drift_nmi_per_h']:.4g}" for n in names])
    print(_fmt_table(rows, ["quantity"] + names))


def cmd_simulate(args):
    from . import outputs

    p = _Progress(args.quiet)
    p("loading the scenario")
    sc = _scenario(args)
    sim = _sim(args, sc, p)
    tr = sim.truth
    frames = {
        "truth": outputs.truth_frame(tr),
        "imu": outputs.imu_frame(tr.t[1:], sim.imu.dtheta, sim.imu.dv),
        "imu_ideal": outputs.imu_frame(tr.t[1:], tr.dtheta, tr.dv),
    }
    if sim.gps is not None:
        frames["gps"] = sim.gps
    if sim.baro is not None:
        from .columns import BARO_COLUMNS

        frames["baro"] = sim.baro[list(BARO_COLUMNS)]  # the error truth stays out of the sensor file
    paths = _write(p, args.out, frames, fmt=args.format)
    print("wrote " + ", ".join(str(x) for x in paths))


def cmd_free(args):
    from . import outputs
    from .navigator import run_free_inertial
    from .progress import PROBE_FREE

    p = _Progress(args.quiet)
    p("loading the scenario")
    sc = _scenario(args)
    sim = _sim(args, sc, p, PROBE_FREE)
    p("free-inertial mechanization")
    res = run_free_inertial(sim)
    summary = {"scenario": sc.name, "seed": sim.seed, "imu_spec": sim.imu_spec.name, "free": res.summary}
    step = outputs.decimation_step(sc.imu.rate_hz, args.output_rate_hz)
    summary["output_rate_hz"] = sc.imu.rate_hz / step
    paths = _write(p, args.out, {"free": outputs.solution_frame(res.t, res.nav, res.err, slice(None, None, step))},
                   summary, args.format)
    print_summary({"free": res.summary})
    print("wrote " + ", ".join(str(x) for x in paths))


def cmd_compare(args):
    from . import outputs
    from .pipeline import compare_frames, run_compare
    from .simulate import resolve_imu_spec

    p = _Progress(args.quiet)
    p("loading the scenario")
    sc = _scenario(args)
    spec = resolve_imu_spec(sc, args.imu)
    p.compile_notice()
    res = run_compare(sc, seed=args.seed, imu_spec=spec, error_model=args.error_model, progress=p)
    step = outputs.decimation_step(sc.imu.rate_hz, args.output_rate_hz)
    res.summary["output_rate_hz"] = sc.imu.rate_hz / step
    _write(p, args.out, compare_frames(res, step), res.summary, args.format)
    print_summary({"free": res.summary["free"], "aided": res.summary["aided"]})
    a = res.summary["aided"]
    print(f"aided: mean NEES {a['nees_mean']:.2f} (9 states, 95 % band {a['nees_bounds95'][0]:.2f}-{a['nees_bounds95'][1]:.2f}), "
          f"{100 * a['frac_within_3sigma']:.1f} % of position errors within 3 sigma; GPS {a['gps_accepted']} accepted / "
          f"{a['gps_rejected']} rejected, baro {a['baro_accepted']} / {a['baro_rejected']}")
    print(f"wrote {args.out}/")


def cmd_report(args):
    from pathlib import Path

    from . import outputs

    p = _Progress(args.quiet)
    src = Path(args.source) if args.source else None
    if src is not None and src.is_dir():
        if not (src / "summary.json").is_file():
            from .config import ConfigError

            raise ConfigError(f"{src}: not a run directory (no summary.json); give a scenario file or the output directory of 'irsfusion compare'")
        run_dir = src
        pdf = Path(args.output) if args.output else run_dir / "report.pdf"
    else:
        from .pipeline import compare_frames, run_compare
        from .scenario import load_scenario
        from .simulate import resolve_imu_spec

        sc = load_scenario(args.source)
        spec = resolve_imu_spec(sc, args.imu)
        if args.output:
            pdf = Path(args.output)
            run_dir = pdf.with_name(pdf.stem + "_run")
        else:
            # relative to the current directory, never inside the installation
            run_dir = Path("reports") / ("default" if args.source is None else sc.name)
            pdf = run_dir / "report.pdf"
        p(f"running {sc.name} (free-inertial and aided) into {run_dir}")
        p.compile_notice()
        res = run_compare(sc, seed=args.seed, imu_spec=spec, error_model=args.error_model, progress=p)
        step = outputs.decimation_step(sc.imu.rate_hz, args.output_rate_hz)
        res.summary["output_rate_hz"] = sc.imu.rate_hz / step
        _write(p, run_dir, compare_frames(res, step), res.summary, args.format)
        print_summary({"free": res.summary["free"], "aided": res.summary["aided"]})
    from .report import build_report

    p(f"building {pdf}")
    pdf.parent.mkdir(parents=True, exist_ok=True)
    try:
        paths = build_report(run_dir, pdf)
    except FileNotFoundError as exc:  # a run directory lacking a file the report needs
        from .report.data import ReportError

        raise ReportError(str(exc)) from None
    print("wrote " + ", ".join(str(x) for x in paths))


def cmd_montecarlo(args):
    import dataclasses

    from .montecarlo import campaign_summary, run_campaign, write_campaign
    from .simulate import resolve_imu_spec

    p = _Progress(args.quiet)
    sc = _scenario(args)
    if args.imu is not None:
        resolve_imu_spec(sc, args.imu)  # validated before any work
        from .config import resolve_named_file

        sc = sc.replace(imu=dataclasses.replace(sc.imu, spec=str(resolve_named_file(args.imu, "models", None, "--imu").resolve())))
    if args.runs < 1:
        from .config import ConfigError

        raise ConfigError(f"--runs: must be >= 1, got {args.runs}")
    p(f"{args.runs} runs of {sc.name} on {args.executor}" + (f" ({args.scheduler})" if args.scheduler else ""))
    p.compile_notice()
    executor = "dask" if args.scheduler else args.executor
    with p.bar(args.runs, "Monte Carlo", unit="run") as bar:
        camp = run_campaign(sc, args.runs, seed=args.seed, error_model=args.error_model, executor=executor,
                            scheduler=args.scheduler, workers=args.workers, decimate_s=args.decimate_s,
                            progress=bar)
    p("writing the campaign tables")
    write_campaign(args.out, camp, fmt=args.format)
    s = campaign_summary(camp)
    print(f"{s['runs']} runs, seeds {s['seeds'][0]}..{s['seeds'][1]}; {s['replay']}")
    for name, a in s["anees"].items():
        if a["mean"] is not None:
            print(f"A{name.upper():<9s} {a['mean']:6.2f}  (dof {a['dof']}, 95 % band {a['bounds95'][0]:.2f}-{a['bounds95'][1]:.2f}, "
                  f"{100 * a['frac_epochs_in_band']:.0f} % of epochs inside)")
    band = s["rms_over_sd"]["band95"]
    print(f"RMS error / filter sigma, time-averaged (band {band[0]:.2f}-{band[1]:.2f}):")
    for name, r in s["rms_over_sd"]["per_component"].items():
        if r["mean"] is not None:
            print(f"  {name:<13s} {r['mean']:.3f}  ({100 * r['frac_epochs_in_band']:.0f} % of epochs in band)")
    print(f"wrote {args.out}/")


def cmd_run(args):
    from .runfile import cli_run

    return cli_run(args)


def cmd_presets(args):
    from .resources import bundled_names, describe

    kinds = (("scenarios", "scenario"), ("models", "spec"))
    width = max((len(n) for kind, _ in kinds for n in bundled_names(kind)), default=0)
    for kind, label in kinds:
        for n in bundled_names(kind):
            print(f"{label:<8s} {n:<{width}s}  {describe(kind, n)}")


_EPILOG = {
    "simulate": """examples:
  irsfusion simulate short --out sim_short
  irsfusion simulate scenarios/my_flight.toml --imu navigation --seed 7 --out sim""",
    "free": """examples:
  irsfusion free short --out free_short
  irsfusion free --imu consumer --out free_consumer   (the default one-hour flight)""",
    "compare": """examples:
  irsfusion compare short --out cmp_short
  irsfusion compare --error-model phi --output-rate-hz 0 --format parquet --out cmp""",
    "report": """examples:
  irsfusion report short -o short.pdf          (runs compare into short_run/ first)
  irsfusion report cmp_short -o cmp_short.pdf  (from the outputs of compare, run or montecarlo)
  irsfusion report                             (the default flight, into ./reports/default/)""",
    "montecarlo": """examples:
  irsfusion montecarlo short --runs 20 --out mc_short
  irsfusion montecarlo --runs 100 --workers 2 --out mc    (the default one-hour flight)
  irsfusion montecarlo short --runs 200 --scheduler tcp://host:8786 --out mc""",
    "run": """examples:
  irsfusion run examples/demo_run.toml --out demo_out
  irsfusion run my_log.toml --gps-outages 300:60,60@180+400 --chunk-rows 100000 --out out""",
    "presets": """example:
  irsfusion presets     (then e.g. irsfusion compare short --imu navigation --out cmp)""",
}


def _rate(text):
    v = float(text)
    if not v >= 0:
        raise argparse.ArgumentTypeError(f"must be >= 0 (0: every IMU sample), got {text!r}")
    return v


def build_parser():
    ap = argparse.ArgumentParser(
        prog="irsfusion", description="Strapdown IRS mechanization and INS/GPS/baro fusion (psi/phi error-state EKF).",
        epilog="examples:\n  irsfusion presets\n  irsfusion compare short --out cmp_short\n  irsfusion report cmp_short -o cmp.pdf\n"
               "Run 'irsfusion COMMAND --help' for the options of a command.",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--version", action="store_true", help="print the version and exit")
    sub = ap.add_subparsers(dest="cmd", metavar="COMMAND")

    def parser(name, help_text):
        return sub.add_parser(name, help=help_text, description=help_text, epilog=_EPILOG[name],
                              formatter_class=argparse.RawDescriptionHelpFormatter)

    def fmt_option(sp):
        sp.add_argument("--format", choices=("csv", "parquet"), default="csv",
                        help="table file format: CSV at round-trip precision or Parquet; same columns and values "
                             "(default csv)")

    def common(sp, out_required=True, rate=True):
        sp.add_argument("scenario", nargs="?", default=None,
                        help="scenario TOML file or bundled name ('irsfusion presets'; default: algiers)")
        sp.add_argument("--out", required=out_required, metavar="DIR", help="output directory")
        sp.add_argument("--seed", type=int, default=None, metavar="N", help="override the scenario's seed")
        sp.add_argument("--imu", default=None, metavar="PRESET_OR_FILE",
                        help="IMU spec (bundled name or TOML file) overriding the scenario's")
        sp.add_argument("--quiet", action="store_true", help="no progress on stderr")
        fmt_option(sp)
        if rate:
            sp.add_argument("--output-rate-hz", type=_rate, default=10.0, metavar="HZ",
                            help="rate of the rows written to the solution tables (default 10; 0: every IMU sample); "
                                 "summary figures always use every IMU sample")

    sp = parser("simulate", "simulate truth, IMU, GPS and baro; write them as tables")
    common(sp, rate=False)
    sp.set_defaults(func=cmd_simulate)
    sp = parser("free", "run the free-inertial baseline against truth")
    common(sp)
    sp.set_defaults(func=cmd_free)
    sp = parser("compare", "free-inertial and GPS/baro-aided runs on the same simulated data")
    common(sp)
    sp.add_argument("--error-model", choices=("psi", "phi"), default=None, help="error-state model (default: the scenario's)")
    sp.set_defaults(func=cmd_compare)
    sp = parser("report", "PDF error report: from a scenario (runs compare first) or from an output directory")
    sp.add_argument("source", nargs="?", default=None,
                    help="scenario file or bundled name, or a directory written by compare, run or montecarlo "
                         "(default: run the default scenario into ./reports/default/)")
    sp.add_argument("-o", "--output", default=None, metavar="FILE.pdf",
                    help="PDF file to write (default: report.pdf in the run directory; with a scenario the run "
                         "goes to FILE_run/ beside it)")
    sp.add_argument("--seed", type=int, default=None, metavar="N", help="override the scenario's seed (scenario source only)")
    sp.add_argument("--imu", default=None, metavar="PRESET_OR_FILE",
                    help="IMU spec overriding the scenario's (scenario source only)")
    sp.add_argument("--error-model", choices=("psi", "phi"), default=None,
                    help="error-state model (scenario source only; default: the scenario's)")
    sp.add_argument("--output-rate-hz", type=_rate, default=10.0, metavar="HZ",
                    help="rate of the solution table rows of the run (scenario source only; default 10)")
    fmt_option(sp)
    sp.add_argument("--quiet", action="store_true", help="no progress on stderr")
    sp.set_defaults(func=cmd_report)
    sp = parser("montecarlo", "Monte Carlo campaign (free and aided) with covariance analysis")
    common(sp, rate=False)
    sp.add_argument("--runs", type=int, default=100, metavar="N", help="number of runs; run i uses seed S+i (default 100)")
    sp.add_argument("--error-model", choices=("psi", "phi"), default=None, help="error-state model (default: the scenario's)")
    sp.add_argument("--executor", choices=("local", "dask"), default="local",
                    help="local processes on this machine (all cores) or a dask.distributed cluster")
    sp.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="dask scheduler address (tcp://host:8786); implies --executor dask")
    sp.add_argument("--workers", type=int, default=None, metavar="K", help="local worker processes (default: all cores)")
    sp.add_argument("--decimate-s", type=float, default=1.0, metavar="S",
                    help="grid of the statistics, s (default 1)")
    sp.set_defaults(func=cmd_montecarlo)
    sp = parser("run", "free-inertial and aided solutions of recorded logs described by a run file")
    sp.add_argument("runfile", help="run file (TOML): logs, sensor specs, initialization, filter")
    sp.add_argument("--out", required=True, metavar="DIR", help="output directory (written only when the whole run succeeds)")
    sp.add_argument("--error-model", choices=("psi", "phi"), default=None, help="error-state model (default: the run file's)")
    sp.add_argument("--gps-outages", default=None, metavar="SPEC",
                    help="GPS outages, seconds after the navigation start: START:DURATION or DURATION@PERIOD[+FIRST], "
                         "comma-separated (e.g. 300:60,60@180+400)")
    sp.add_argument("--output-rate-hz", type=_rate, default=10.0, metavar="HZ",
                    help="rate of the rows written to the solution tables (default 10; 0: every IMU sample)")
    sp.add_argument("--chunk-rows", type=int, default=None, metavar="N",
                    help="stream the IMU CSV N rows at a time in bounded memory (free-inertial and aided)")
    sp.add_argument("--free-only", action="store_true", help="the free-inertial solution only, no aided run")
    fmt_option(sp)
    sp.add_argument("--quiet", action="store_true", help="no progress on stderr")
    sp.set_defaults(func=cmd_run)
    sp = parser("presets", "list the bundled scenarios and sensor specs, one line each")
    sp.set_defaults(func=cmd_presets)
    return ap


def main(argv=None):
    ap = build_parser()
    args = ap.parse_args(argv)
    if args.version:
        from . import __version__

        print(__version__)
        return 0
    if not getattr(args, "func", None):
        ap.print_help(sys.stderr)
        return 2
    from .config import ConfigError

    known = (ConfigError,)
    from .logs import LogError
    from .report.data import ReportError

    known = known + (LogError, ReportError)
    try:
        args.func(args)
    except known as exc:
        print(f"irsfusion: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # stdout closed early (irsfusion presets | head): not an error
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
