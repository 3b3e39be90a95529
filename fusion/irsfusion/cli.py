"""The irsfusion command line. Heavy imports happen inside the subcommands so that
``irsfusion --help`` starts fast; progress and timing lines go to stderr on a terminal."""

from __future__ import annotations

import argparse
import sys
import time

from .catalog import ERROR_MODEL_NAMES, NAV_FRAME_NAMES


class _Progress:
    def __init__(self, quiet=False):
        self.on = not quiet and sys.stderr.isatty()
        self.t0 = time.perf_counter()

    def __call__(self, msg):
        if self.on:
            print(f"[{time.perf_counter() - self.t0:7.2f} s] {msg}", file=sys.stderr, flush=True)


def _scenario(args):
    from .scenario import load_scenario

    return _with_frame(args, load_scenario(args.scenario))


def _with_frame(args, sc):
    """The scenario with ``--frame`` overriding its ``[nav] frame``."""
    if getattr(args, "frame", None) is None:
        return sc
    from .greatcircle import NavConfig

    return sc.replace(nav=NavConfig(args.frame))


def _sim(args, sc, progress):
    from .simulate import simulate
    from .specs import resolve_imu_spec

    spec = resolve_imu_spec(sc, args.imu)  # validated before any work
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
    from .pipeline import truth_frame

    p = _Progress(args.quiet)
    sc = _scenario(args)
    sim = _sim(args, sc, p)
    tr = sim.truth
    frames = {
        "truth": truth_frame(tr),
        "imu": outputs.imu_frame(tr.t[1:], sim.imu.dtheta, sim.imu.dv),
        "imu_ideal": outputs.imu_frame(tr.t[1:], tr.dtheta, tr.dv),
    }
    if sim.gps is not None:
        frames["gps"] = sim.gps
    if sim.baro is not None:
        from .columns import BARO_COLUMNS

        frames["baro"] = sim.baro[list(BARO_COLUMNS)]  # the error truth stays out of the sensor file
    p("writing CSV files")
    from .pipeline import simulate_summary
    from .summaries import json_ready

    paths = outputs.write_outputs(args.out, frames, json_ready(simulate_summary(sim, frames)))
    print("wrote " + ", ".join(str(x) for x in paths))


def cmd_free(args):
    from . import outputs
    from .pipeline import free_frame, free_summary, refuse_ned_route, run_free_inertial
    from .summaries import json_ready

    p = _Progress(args.quiet)
    sc = _scenario(args)
    refuse_ned_route(sc)
    sim = _sim(args, sc, p)
    p("free-inertial mechanization")
    res = run_free_inertial(sim)
    p("writing outputs")
    step = outputs.decimation_step(sc.imu.rate_hz, args.output_rate_hz)
    summary = free_summary(sim, res, sc.imu.rate_hz / step)
    outputs.write_outputs(args.out, {"free": free_frame(res, slice(None, None, step))}, json_ready(summary))
    print_summary({"free": res.summary})
    print(f"wrote {args.out}/free.csv, {args.out}/summary.json")


def _run_compare_and_write(args, sc, out_dir, progress, before_write=None):
    """``compare`` of scenario ``sc`` with the command's --seed, --imu, --error-model and
    --output-rate-hz, written into ``out_dir``; prints the summary table. ``before_write`` (if
    given) runs after the computation and before any file is written (the report opens the run
    folder's transaction there)."""
    from .pipeline import run_compare, write_compare
    from .specs import resolve_imu_spec

    spec = resolve_imu_spec(sc, args.imu)  # validated before any work
    progress(f"simulating {sc.name} and running free-inertial and aided ({args.error_model or sc.filter.error_model})"
             f" into {out_dir}")
    res = run_compare(sc, seed=args.seed, imu_spec=spec, error_model=args.error_model,
                      output_rate_hz=args.output_rate_hz)
    progress("writing outputs")
    if before_write is not None:
        before_write()
    write_compare(res, out_dir)
    print_summary({"free": res.summary["free"], "aided": res.summary["aided"]})
    return res


def cmd_compare(args):
    p = _Progress(args.quiet)
    sc = _scenario(args)
    res = _run_compare_and_write(args, sc, args.out, p)
    a = res.summary["aided"]
    print(f"aided: mean NEES {a['nees_mean']:.2f} (9 states, 95 % band {a['nees_bounds95'][0]:.2f}-{a['nees_bounds95'][1]:.2f}), "
          f"{100 * a['frac_within_3sigma']:.1f} % of position errors within 3 sigma; GPS {a['gps_accepted']} accepted / "
          f"{a['gps_rejected']} rejected, baro {a['baro_accepted']} / {a['baro_rejected']}")
    print(f"wrote {args.out}/")


def cmd_report(args):
    from contextlib import ExitStack

    with ExitStack() as stack:  # the run folder's transaction (issue 16), committed on leaving
        paths = _cmd_report(args, stack)
    print("wrote " + ", ".join(str(x) for x in paths))


def _cmd_report(args, stack):
    import os
    from pathlib import Path

    from . import outdir
    from .config import repo_root

    def folder(run_dir, keep, expect=()):
        return stack.enter_context(outdir.Transaction(run_dir, option="-o/--output" if args.output else "report folder",
                                                      overwrite=args.overwrite, keep=keep, command="report", expect=expect))

    p = _Progress(args.quiet)
    src = Path(args.source) if args.source else None
    if src is not None and src.is_dir():
        if not (src / "summary.json").is_file():
            from .config import ConfigError

            raise ConfigError(f"{src}: not a run directory (no summary.json); give a scenario file or the output directory of 'irsfusion compare'")
        run_dir = src
        pdf = Path(args.output) if args.output else run_dir / "report.pdf"
        if outdir.inside(pdf, run_dir):  # the PDF goes into the run folder: a transaction adding to it
            rel = os.path.relpath(os.path.abspath(pdf), os.path.abspath(run_dir))
            folder(run_dir, keep=True, expect=[rel] + [os.path.join(os.path.dirname(rel), f"{pdf.stem}_{t}.csv")
                                                      for t in ("summary", "outages", "montecarlo")])
    else:
        from .scenario import load_scenario
        from .specs import resolve_imu_spec

        sc = _with_frame(args, load_scenario(args.source))
        resolve_imu_spec(sc, args.imu)  # validated before any work
        if args.output:
            pdf = Path(args.output)
            run_dir = pdf.with_name(pdf.stem + "_run")
        else:
            run_dir = repo_root() / "reports" / ("default" if args.source is None else sc.name)
            pdf = run_dir / "report.pdf"
        _run_compare_and_write(args, sc, run_dir, p, before_write=lambda: folder(run_dir, keep=False))
    from .report import build_report

    p(f"building {pdf}")
    outdir.staged(pdf).parent.mkdir(parents=True, exist_ok=True)
    try:
        paths = build_report(outdir.staged(run_dir), outdir.staged(pdf))
    except FileNotFoundError as exc:  # a run directory lacking a file the report needs
        from .report.data import ReportError

        raise ReportError(str(exc)) from None
    return [outdir.unstaged(x) for x in paths]


def cmd_montecarlo(args):
    import dataclasses

    from .montecarlo import campaign_summary, run_campaign, write_campaign
    from .specs import resolve_imu_spec

    p = _Progress(args.quiet)
    sc = _scenario(args)
    if args.imu is not None:
        resolve_imu_spec(sc, args.imu)  # validated before any work
        from .config import resolve_named_file

        sc = sc.replace(imu=dataclasses.replace(sc.imu, spec=str(resolve_named_file(args.imu, "models", None, "--imu").resolve())))
    if args.runs < 1:
        from .config import ConfigError

        raise ConfigError(f"--runs: must be >= 1, got {args.runs}")
    from .pipeline import filter_config, nav_frame, refuse_ned_route

    filter_config(sc, args.error_model)  # the error model against the frame, before any work
    refuse_ned_route(sc)  # NED over a pole: refused before any run
    p(f"{args.runs} runs of {sc.name} on {args.executor}" + (f" ({args.scheduler})" if args.scheduler else ""))
    executor = "dask" if args.scheduler else args.executor
    camp = run_campaign(sc, args.runs, seed=args.seed, error_model=args.error_model, executor=executor,
                        scheduler=args.scheduler, workers=args.workers, decimate_s=args.decimate_s,
                        progress=lambda done, total: p(f"run {done}/{total} done"),
                        covariance=nav_frame(sc) == "ned")  # the covariance analysis is written in NED
    write_campaign(args.out, camp)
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
            print(f"  {name:<10s} {r['mean']:.3f}  ({100 * r['frac_epochs_in_band']:.0f} % of epochs in band)")
    print(f"wrote {args.out}/")


def cmd_run(args):
    """``irsfusion run RUNFILE --out DIR [--error-model psi|phi] [--gps-outages ...]
    [--output-rate-hz HZ] [--chunk-rows N] [--free-only]``."""
    from .recorded import run_and_write

    res = run_and_write(args.runfile, args.out, error_model=args.error_model, gps_outages=args.gps_outages,
                        chunksize=args.chunk_rows, aided=not args.free_only, output_rate_hz=args.output_rate_hz)
    s = res.summary
    al = s["alignment"]
    if al is not None:
        print(f"alignment over {al['window_s'][0]:.6g}..{al['window_s'][1]:.6g} s: roll {al['roll_deg']:.4f}, pitch "
              f"{al['pitch_deg']:.4f}, yaw {al['yaw_deg']:.3f} deg (1 sigma {al['sigma_roll_deg']:.2g} / "
              f"{al['sigma_pitch_deg']:.2g} / {al['sigma_yaw_deg']:.2g} deg), heading from {al['heading_source']}"
              + (f" ({al['gyrocompass_refused']})" if al["gyrocompass_refused"] else ""))
    runs = {k: s[k] for k in ("free", "aided") if s.get(k) is not None}
    if all("horizontal_error_m" in v for v in runs.values()):
        print_summary(runs)
    for k, v in runs.items():
        if "vs_gps" in v:
            g = v["vs_gps"]
            print(f"{k} vs GPS ({g['n_fixes']} fixes): horizontal RMS {g['horizontal_m']['rms']:.4g} m, max "
                  f"{g['horizontal_m']['max']:.4g} m; vertical RMS {g['vertical_m']['rms']:.4g} m")
    o = s.get("outage_summary")
    if o:
        kh = "hor_err_end_m" if o["basis"] == "truth" else "innov_hor_m"
        kv = "ver_err_end_m" if o["basis"] == "truth" else "innov_ver_m"
        if kh in o:
            print(f"{o['n']} GPS outages ({o['basis']}): horizontal at the end mean {o[kh]['mean']:.4g} / RMS "
                  f"{o[kh]['rms']:.4g} / max {o[kh]['max']:.4g} m; vertical max {o[kv]['max']:.4g} m")
    print(f"wrote {args.out}/")


def build_parser():
    ap = argparse.ArgumentParser(prog="irsfusion", description="Strapdown IRS mechanization and INS/GPS/baro fusion (psi/phi error-state EKF).")
    ap.add_argument("--version", action="store_true", help="print the version and exit")
    sub = ap.add_subparsers(dest="cmd")

    def common(sp, out_required=True):
        sp.add_argument("scenario", nargs="?", default=None, help="scenario TOML file or bundled name (default: algiers)")
        sp.add_argument("--out", required=out_required, help="output directory")
        sp.add_argument("--seed", type=int, default=None, help="override the scenario's seed")
        sp.add_argument("--imu", default=None, help="IMU preset name or spec file overriding the scenario's")
        sp.add_argument("--quiet", action="store_true", help="no progress lines")
        if sp.prog.split()[-1] != "simulate":
            sp.add_argument("--frame", choices=NAV_FRAME_NAMES, default=None,
                            help="navigation frame overriding the scenario's [nav] frame (ned; wander: wander azimuth, "
                                 "over the poles)")
            sp.add_argument("--output-rate-hz", type=float, default=10.0,
                            help="rate of the rows written to the solution CSVs (default 10; 0: every IMU sample); "
                                 "summary figures always use every IMU sample")

    sp = sub.add_parser("simulate", help="simulate truth, IMU, GPS and baro; write CSV files")
    common(sp)
    sp.set_defaults(func=cmd_simulate)
    sp = sub.add_parser("free", help="run the free-inertial baseline against truth")
    common(sp)
    sp.set_defaults(func=cmd_free)
    sp = sub.add_parser("compare", help="free-inertial and GPS/baro-aided runs on the same simulated data")
    common(sp)
    sp.add_argument("--error-model", choices=ERROR_MODEL_NAMES, default=None, help="error-state model (default: the scenario's)")
    sp.set_defaults(func=cmd_compare)
    sp = sub.add_parser("report", help="PDF error report: from a scenario (runs compare first) or from a compare output directory")
    sp.add_argument("source", nargs="?", default=None,
                    help="scenario file or bundled name, or a directory written by 'irsfusion compare' (default: run the default scenario into reports/default/)")
    sp.add_argument("-o", "--output", default=None, help="PDF file to write (default: report.pdf in the run directory)")
    sp.add_argument("--seed", type=int, default=None, help="override the scenario's seed")
    sp.add_argument("--imu", default=None, help="IMU preset name or spec file overriding the scenario's")
    sp.add_argument("--error-model", choices=ERROR_MODEL_NAMES, default=None)
    sp.add_argument("--frame", choices=NAV_FRAME_NAMES, default=None, help="navigation frame overriding the scenario's")
    sp.add_argument("--output-rate-hz", type=float, default=10.0, help="rate of the solution CSV rows (default 10)")
    sp.add_argument("--quiet", action="store_true")
    sp.set_defaults(func=cmd_report)
    sp = sub.add_parser("montecarlo", help="Monte Carlo campaign (free and aided) with covariance analysis")
    common(sp)
    sp.add_argument("--runs", type=int, default=100, help="number of runs; run i uses seed S+i (default 100)")
    sp.add_argument("--error-model", choices=ERROR_MODEL_NAMES, default=None)
    sp.add_argument("--executor", choices=("local", "dask"), default="local",
                    help="local processes on this machine (all cores) or a dask.distributed cluster")
    sp.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="dask scheduler address (tcp://host:8786); implies --executor dask")
    sp.add_argument("--workers", type=int, default=None, help="local worker processes (default: all cores)")
    sp.add_argument("--decimate-s", type=float, default=1.0, help="statistics grid, s (default 1)")
    sp.set_defaults(func=cmd_montecarlo)
    sp = sub.add_parser("run", help="free-inertial and aided solutions of recorded logs described by a run file")
    sp.add_argument("runfile", help="run file (TOML): logs, sensor specs, initialization, filter")
    sp.add_argument("--out", required=True, help="output directory (written only when the whole run succeeds)")
    sp.add_argument("--error-model", choices=ERROR_MODEL_NAMES, default=None, help="error-state model (default: the run file's)")
    sp.add_argument("--gps-outages", default=None, metavar="SPEC",
                    help="GPS outages, seconds after the navigation start: START:DURATION or DURATION@PERIOD[+FIRST], "
                         "comma-separated (e.g. 300:60,60@180+400)")
    sp.add_argument("--output-rate-hz", type=float, default=10.0,
                    help="rate of the rows written to the solution CSVs (default 10; 0: every IMU sample)")
    sp.add_argument("--chunk-rows", type=int, default=None, metavar="N",
                    help="stream the IMU CSV N rows at a time in bounded memory (free-inertial and aided)")
    sp.add_argument("--free-only", action="store_true", help="the free-inertial solution only, no aided run")
    sp.add_argument("--quiet", action="store_true", help="no progress lines")
    sp.set_defaults(func=cmd_run)
    from .guard import install

    return install(ap)  # option validators, --debug, --overwrite (issue 16)


def main(argv=None):
    ap = build_parser()
    args = ap.parse_args(argv)
    if args.version:
        from . import __version__

        print(__version__)
        return 0
    if not getattr(args, "func", None):
        ap.print_help()
        return 0
    from .config import ConfigError

    known = (ConfigError,)
    from .logs import LogError
    from .report.data import ReportError

    known = known + (LogError, ReportError)
    from .guard import run

    return run(args.func, args, known)  # pre-flight, --out transaction, exit 2 / 1 (issue 16)


if __name__ == "__main__":
    sys.exit(main())
