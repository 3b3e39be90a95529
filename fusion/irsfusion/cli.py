"""The irsfusion command line. Heavy imports happen inside the subcommands so that
``irsfusion --help`` starts fast; progress (phases, bars with rate and ETA, the first-compile
notice) goes to stderr through :class:`irsfusion.progress.Progress` -- plain rate-limited lines
when stderr is not a terminal, nothing with ``--quiet``."""

from __future__ import annotations

import argparse
import sys

from .progress import PROBE_AIDED, Progress

from .catalog import ERROR_MODEL_NAMES, NAV_FRAME_NAMES


class _Progress(Progress):
    """progress.Progress whose compile notice also starts the second compile process ahead on a
    cold cache (irsfusion.coldsplit: the filter loop's kernels split over two processes)."""

    def compile_notice(self, modules=PROBE_AIDED) -> bool:
        cold = super().compile_notice(modules)
        if cold:
            from .coldsplit import prestart_split

            prestart_split(modules)
        return cold


def _write(p, out, frames, summary=None, fmt="csv"):
    """Write the tables with a bar over the rows (the writing phase of every command)."""
    from . import outputs

    with p.bar(outputs.table_rows(frames), f"writing {fmt.upper()}", unit="rows", unit_scale=True) as bar:
        return outputs.write_outputs(out, frames, summary, fmt=fmt, progress=bar.update)


def _scenario(args):
    from .checks import refuse_outputs_over_inputs, scenario_inputs
    from .scenario import load_scenario

    sc = _with_frame(args, load_scenario(args.scenario))
    if getattr(args, "out", None) is not None:  # before any computation (issue 18)
        refuse_outputs_over_inputs(scenario_inputs(sc, getattr(args, "imu", None)), args.out)
    return sc


def _with_frame(args, sc):
    """The scenario with ``--frame`` overriding its ``[nav] frame``."""
    if getattr(args, "frame", None) is None:
        return sc
    from .greatcircle import NavConfig

    return sc.replace(nav=NavConfig(args.frame))


def _sim(args, sc, progress, kernels=None):
    from .progress import PROBE_SIMULATE
    from .simulate import simulate
    from .specs import resolve_imu_spec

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


def _g(x) -> str:
    """A figure for the console; a non-finite one (None in summary.json) as 'n/a'."""
    return "n/a" if x is None else f"{x:.4g}"


def print_summary(summaries: dict):
    names = list(summaries)
    rows = []
    for key, label in [("horizontal_error_m", "horizontal error m"), ("vertical_error_m", "vertical error m"),
                       ("velocity_error_mps", "velocity error m/s"), ("attitude_error_deg", "attitude error deg")]:
        for stat in ("rms", "max", "final"):
            rows.append([f"{label} {stat}"] + [_g(summaries[n][key][stat]) for n in names])
    # a drift rate means something for the free-inertial solution only (report.tables.FREE_ONLY)
    rows.append(["drift NM/h (free-inertial)"] + [_g(summaries[n]["drift_nmi_per_h"]) if n == "free" else "-" for n in names])
    print(_fmt_table(rows, ["quantity"] + names))


def health_line(aided: dict, top: dict | None = None, runs: int | None = None) -> str:
    """The gate-health line of a run (or of ``runs`` Monte Carlo runs summed): accepted /
    rejected per sensor (catalog.MEASUREMENTS names, the summary's ``<summary_key>_accepted``),
    the resets by sensor, the bridged IMU gaps when the summary has ``imu_gaps_bridged``."""
    from .catalog import MEASUREMENTS

    parts = []
    for m in MEASUREMENTS.values():
        acc, rej = aided.get(f"{m.summary_key}_accepted"), aided.get(f"{m.summary_key}_rejected")
        if acc is not None and rej is not None and (acc or rej):
            parts.append(f"{m.name} {acc} accepted / {rej} rejected")
    by = aided.get("resets_by_sensor") or {}
    n = aided.get("resets", 0) or 0
    parts.append(f"{n} reset{'s' if n != 1 else ''}" + (" (" + ", ".join(f"{k} {v}" for k, v in by.items()) + ")" if by else ""))
    for src in (aided, top or {}):
        if src.get("imu_gaps_bridged") is not None:
            parts.append(f"{src['imu_gaps_bridged']} IMU gaps bridged")
            break
    return ("gate health" + (f" over {runs} runs" if runs else "") + ": " + "; ".join(parts))


def _sum_health(summaries):
    """The counts of :func:`health_line` summed over Monte Carlo runs' aided summaries."""
    out = {}
    for a in summaries:
        for k, v in a.items():
            if k.endswith(("_accepted", "_rejected")) or k in ("resets", "imu_gaps_bridged"):
                out[k] = out.get(k, 0) + int(v or 0)
            elif k == "resets_by_sensor":
                by = out.setdefault(k, {})
                for s_, c in v.items():
                    by[s_] = by.get(s_, 0) + c
    return out


def _print_resets(aided: dict):
    for r in (aided.get("reset_list") or [])[:10]:
        why = (f"yaw corrections beyond their sigma over {r['rejected_for_s']:.3g} s" if r["sensor"] == "heading" else
               f"{r['sensor']} rejected for {r['rejected_for_s']:.3g} s")  # heading: measurements.recovery.heading_check
        # a baro reset moves no position or velocity: its sizes are NaN, None in summary.json ('n/a')
        print(f"  reset at t = {r['t_s']:.6g} s: {why} -> {r['states']} "
              f"(position {_g(r.get('d_pos_m'))} m, velocity {_g(r.get('d_vel_mps'))} m/s)")


def cmd_simulate(args):
    from . import outputs
    from .pipeline import truth_frame

    p = _Progress(args.quiet)
    p("loading the scenario")
    sc = _scenario(args)
    sim = _sim(args, sc, p)
    tr = sim.truth
    frames = {
        "truth": truth_frame(tr),
        "imu": outputs.imu_frame(tr.t[1:], sim.imu.dtheta, sim.imu.dv),
        "imu_ideal": outputs.imu_frame(tr.t[1:], tr.dtheta, tr.dv),
    }
    from .measurements.registry import compiled_frames, sensor_frames

    frames.update(compiled_frames(sim))  # the registry's GPS and baro (the baro's error truth stays out of baro.csv)
    if sim.gnss is not None:  # [gnss]: the raw observations (sensors.gnss_raw)
        frames["gnss_obs"] = sim.gnss

    frames.update(sensor_frames(sim))  # the sensor registry's tables
    from .pipeline import simulate_summary
    from .summaries import json_ready

    paths = _write(p, args.out, frames, json_ready(simulate_summary(sim, frames)), fmt=args.format)
    print("wrote " + ", ".join(str(x) for x in paths))


def cmd_free(args):
    from . import outputs
    from .pipeline import free_frame, free_summary, refuse_ned_route, run_free_inertial
    from .progress import PROBE_FREE
    from .summaries import json_ready

    p = _Progress(args.quiet)
    p("loading the scenario")
    sc = _scenario(args)
    refuse_ned_route(sc)
    sim = _sim(args, sc, p, PROBE_FREE)
    p("free-inertial mechanization")
    res = run_free_inertial(sim)
    step = outputs.decimation_step(sc.imu.rate_hz, args.output_rate_hz)
    summary = free_summary(sim, res, sc.imu.rate_hz / step)
    paths = _write(p, args.out, {"free": free_frame(res, slice(None, None, step))}, json_ready(summary), args.format)
    print_summary({"free": res.summary})
    print("wrote " + ", ".join(str(x) for x in paths))


def _run_compare_and_write(args, sc, out_dir, progress, before_write=None):
    """``compare`` of scenario ``sc`` with the command's --seed, --imu, --error-model and
    --output-rate-hz, written into ``out_dir``; prints the summary table. ``before_write`` (if
    given) runs after the computation and before any file is written (the report opens the run
    folder's transaction there)."""
    from .pipeline import compare_frames, run_compare
    from .specs import resolve_imu_spec
    from .summaries import json_ready

    spec = resolve_imu_spec(sc, args.imu)  # validated before any work
    progress(f"running {sc.name}: free-inertial and aided ({args.error_model or sc.filter.error_model}) into {out_dir}")
    progress.compile_notice()
    res = run_compare(sc, seed=args.seed, imu_spec=spec, error_model=args.error_model,
                      output_rate_hz=args.output_rate_hz, progress=progress, smooth=getattr(args, "smooth", False))
    if before_write is not None:
        before_write()
    _write(progress, out_dir, compare_frames(res), json_ready(res.summary), args.format)
    print_summary({"free": res.summary["free"], "aided": res.summary["aided"],
                   **({"smoothed": res.summary["smoothed"]} if "smoothed" in res.summary else {})})
    return res


def cmd_compare(args):
    p = _Progress(args.quiet)
    p("loading the scenario")
    sc = _scenario(args)
    res = _run_compare_and_write(args, sc, args.out, p)
    a = res.summary["aided"]
    if len(a["nees_bounds95"]) == 2:  # no band of the mean: one run's epochs are correlated (report.tables.consistency)
        from .evaluation import nees_in_epoch_band

        b = nees_in_epoch_band(res.aided.health["nees"].to_numpy())
        nees = (f"mean NEES {a['nees_mean']:.2f} (9 states; {100 * b['inside']:.1f} % of the GPS epochs inside the per-epoch "
                "95 % band, consistency is tested by montecarlo)")
    else:  # the NEES is evaluated at the GPS epochs: none, no statistic (not a failure)
        nees = "no GPS epoch in the run: NEES not evaluated"
    print(f"aided: {nees}, {100 * a['frac_within_3sigma']:.1f} % of position errors within 3 sigma; GPS "
          f"{a['gps_accepted']} accepted / {a['gps_rejected']} rejected, baro {a['baro_accepted']} / {a['baro_rejected']}")
    print(health_line(a, res.summary))
    _print_resets(a)
    if "integrity" in res.summary:  # [integrity]: the sub-filter bank (gnss.ssbank)
        from .gnss.ssbank import integrity_line

        print(integrity_line(res.summary["integrity"]))
    if "smoothed" in res.summary:
        s = res.summary["smoothed"]
        print(f"smoothed: mean NEES {s['nees_mean']:.2f}, {100 * s['frac_within_3sigma']:.1f} % of position errors within 3 sigma; "
              "end of outage horizontal error forward / smoothed m: " + ", ".join(
                  f"{f['hor_err_end_m']:.2f} / {g['hor_err_end_m']:.2f}"
                  for f, g in zip(res.summary["outage_stats"], res.summary["smoothed_outage_stats"])))
    _print_smoother_consistency(res.summary)
    print(f"wrote {args.out}/")


def _print_smoother_consistency(summary):
    """The ``smoother_consistency`` verdicts (irsfusion.smoother.consistency): NEES of both
    solutions against their band, and whether their sigmas are to be trusted."""
    c = summary.get("smoother_consistency")
    if not c:
        return
    print(f"smoother consistency ({c['basis']}):")
    for sol in ("forward", "smoothed"):
        parts = [f"{n} {p['mean']:.3g} [{p['band95'][0]:.3g}-{p['band95'][1]:.3g}] {p['verdict']}"
                 for n, p in c[sol].items() if p["mean"] is not None]
        if parts:
            print(f"  {sol} NEES (time mean [95 % band over the effective epochs]): " + "; ".join(parts))
    for sensor, n in (c.get("forward_nis") or {}).items():
        print(f"  forward NIS {sensor} {n['mean']:.3g} ({n['dof']} dof) [{n['band95'][0]:.3g}-{n['band95'][1]:.3g}] {n['verdict']}")
    for line in c["messages"]:
        print(f"  {line}")


def cmd_report(args):
    from contextlib import ExitStack

    with ExitStack() as stack:  # the run folder's transaction (issue 16), committed on leaving
        paths = _cmd_report(args, stack)
    print("wrote " + ", ".join(str(x) for x in paths))


def _cmd_report(args, stack):
    import os
    from pathlib import Path

    from . import outdir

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
        from .checks import refuse_outputs_over_inputs
        from .report.data import OPTIONAL_FILES, REQUIRED_FILES

        refuse_outputs_over_inputs({n: run_dir / n for n in (*REQUIRED_FILES, *OPTIONAL_FILES)}, None, [("-o", pdf)])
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
            # relative to the current directory, never inside the installation
            run_dir = Path("reports") / ("default" if args.source is None else sc.name)
            pdf = run_dir / "report.pdf"
        from .checks import refuse_outputs_over_inputs, scenario_inputs

        refuse_outputs_over_inputs(scenario_inputs(sc, args.imu), run_dir, [("-o", pdf)], option="run folder")
        folder(run_dir, keep=False)  # the run folder's lock from the start of the run, not only while writing (issue 27)
        _run_compare_and_write(args, sc, run_dir, p)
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
    if args.workers is not None and args.workers < 1:  # 0 never silently means "all cores"
        from .config import ConfigError

        raise ConfigError(f"--workers: must be >= 1 (omit the option for all cores), got {args.workers}")

    from .pipeline import filter_config, refuse_ned_route

    filter_config(sc, args.error_model)  # the error model against the frame, before any work
    refuse_ned_route(sc)  # NED over a pole: refused before any run
    p(f"{args.runs} runs of {sc.name} on {args.executor}" + (f" ({args.scheduler})" if args.scheduler else ""))
    p.compile_notice()
    executor = "dask" if args.scheduler else args.executor
    with p.bar(args.runs, "Monte Carlo", unit="run") as bar:
        camp = run_campaign(sc, args.runs, seed=args.seed, error_model=args.error_model, executor=executor,
                            scheduler=args.scheduler, workers=args.workers, decimate_s=args.decimate_s,
                            progress=bar, smooth=args.smooth)  # with the covariance analysis, in either frame
    p("writing the campaign tables")
    write_campaign(args.out, camp, fmt=args.format)
    s = campaign_summary(camp)
    print(f"{s['runs']} runs, seeds {s['seeds'][0]}..{s['seeds'][1]}; {s['replay']}")
    for name, a in s["anees"].items():
        if a["mean"] is not None:
            print(f"A{name.upper():<9s} {a['mean']:6.2f}  (dof {a['dof']}, 95 % band {a['bounds95'][0]:.2f}-{a['bounds95'][1]:.2f}, "
                  f"{100 * a['frac_epochs_in_band']:.0f} % of epochs inside)")
    band = s["rms_over_sd"]["band95"]
    if s["runs"] >= 2:
        print(f"RMS error / filter sigma, time-averaged (band {band[0]:.2f}-{band[1]:.2f}):")
    else:  # 1 +- 1.96/sqrt(2N) is a large-N band: for N = 1 its lower end is negative, i.e. meaningless
        print("RMS error / filter sigma, time-averaged (95 % band undefined for fewer than 2 runs):")
    for name, r in s["rms_over_sd"]["per_component"].items():
        if r["mean"] is not None:
            inband = f"  ({100 * r['frac_epochs_in_band']:.0f} % of epochs in band)" if s["runs"] >= 2 else ""
            print(f"  {name:<13s} {r['mean']:.3f}{inband}")
    print(health_line(_sum_health(camp.aided_summaries), runs=len(camp.aided_summaries)))
    if "smoothed" in s:
        sm = s["smoothed"]
        for name, a in sm["anees"].items():
            if a["mean"] is not None:
                print(f"smoothed A{name.upper():<9s} {a['mean']:6.2f}  (95 % band {a['bounds95'][0]:.2f}-{a['bounds95'][1]:.2f}, "
                      f"{100 * a['frac_epochs_in_band']:.0f} % of epochs inside)")
        print("smoothed RMS error / smoothed sigma, time-averaged:")
        for name, r in sm["rms_over_sd"]["per_component"].items():
            if r["mean"] is not None:
                print(f"  {name:<13s} {r['mean']:.3f}  ({100 * r['frac_epochs_in_band']:.0f} % of epochs in band)")
        for o in sm["outages"]:
            f, g = o["forward_hor_err_end_m"], o["smoothed_hor_err_end_m"]
            print(f"outage {o['start_s']:g}+{o['duration_s']:g} s, horizontal error at its end forward / smoothed m: "
                  f"mean {f['mean']:.2f} / {g['mean']:.2f}, RMS {f['rms']:.2f} / {g['rms']:.2f}, max {f['max']:.2f} / {g['max']:.2f}")
    print(f"wrote {args.out}/")


def cmd_tune(args):
    """``irsfusion tune RUNFILE --out DIR [--iterations N] [--seed N] [--decorrelate]``: the IMU and GPS noise
    identified from the log (:mod:`irsfusion.tuning`), the tuned spec TOMLs and the tables."""
    from .checks import refuse_outputs_over_inputs, runfile_inputs
    from .recorded import load_runfile
    from .tuning import console_lines, tune, write_specs

    rf = load_runfile(args.runfile)
    refuse_outputs_over_inputs(runfile_inputs(rf), args.out)
    p = _Progress(getattr(args, "quiet", False))
    p.compile_notice()
    res = tune(rf, iterations=args.iterations, seed=args.seed, progress=p, decorrelate=args.decorrelate,
               bias_gm_states=True if getattr(args, "bias_gm_states", False) else None,
               zupt_mehra=bool(getattr(args, "zupt_mehra", False)), em=bool(getattr(args, "em", False)),
               em_iterations=getattr(args, "em_iterations", 40))
    write_specs(res, args.out)
    for line in console_lines(res):
        print(line)
    print(f"wrote {args.out}/ (imu_tuned.toml, gps_tuned.toml, " + ("filter_tuned.toml, " if res.zupt is not None or res.bias_gm_states else "")
          + "table.csv, imu_terms.csv, gps_terms.csv, gps_iterations.csv, allan.csv"
          + (", zupt_terms.csv" if res.zupt is not None else "") + (", em_terms.csv, em_iterations.csv" if "em_terms" in res.tables
                                                                      else "") + ")")


def cmd_run(args):
    """``irsfusion run RUNFILE --out DIR [--error-model psi|phi] [--gps-outages ...]
    [--output-rate-hz HZ] [--chunk-rows N] [--free-only]``."""
    from .checks import refuse_outputs_over_inputs, runfile_inputs
    from pathlib import Path

    from .recorded import load_runfile, run_logs

    # an output path equal to an input (log, truth, run file, spec) is refused before anything is computed
    refuse_outputs_over_inputs(runfile_inputs(load_runfile(args.runfile)), args.out)

    p = _Progress(getattr(args, "quiet", False))
    p.compile_notice()
    bars = []

    def hook(*a):  # phases as lines; chunks on a bar (log seconds reached of the span the GPS log covers)
        if len(a) == 1:
            while bars:  # a phase after the chunks: the bar is done
                bars.pop().__exit__(None, None, None)
            p(a[0])
            return
        t, (t0, t1) = a
        if not bars:
            bars.append(p.bar(round(t1 - t0, 1), "IMU log", unit="s of log"))
        bars[0](round(min(max(t - t0, 0.0), t1 - t0), 1))

    try:
        res = run_logs(args.runfile, error_model=args.error_model, gps_outages=args.gps_outages,
                       chunksize=args.chunk_rows, aided=not args.free_only, output_rate_hz=args.output_rate_hz,
                       progress=hook, smooth_dir=Path(args.out).resolve().parent if args.smooth else None)
    finally:
        while bars:
            bars.pop().__exit__(None, None, None)
    _write(p, args.out, res.frames, res.summary, getattr(args, "format", "csv"))
    _print_run_inputs(res.summary)
    _print_run_aided(res)
    _print_smoother_consistency(res.summary)
    if "integrity" in res.summary:  # [integrity] in the run file: the sub-filter bank (recorded.integrity)
        from .gnss.ssbank import integrity_line

        print(integrity_line(res.summary["integrity"]))
    print(f"wrote {args.out}/")


def _print_run_inputs(s):
    """``irsfusion run``'s console lines: the alignment, the IMU log's bridged segments, the
    free / aided summary and the GPS outages."""
    al = s["alignment"]
    if al is not None:
        w0, w1 = (round(float(x), 6) + 0.0 for x in al["window_s"])  # a 4e-16 s start is 0 s (the log's microseconds)
        print(f"alignment over {w0:.6g}..{w1:.6g} s: roll {al['roll_deg']:.4f}, pitch "
              f"{al['pitch_deg']:.4f}, yaw {al['yaw_deg']:.3f} deg (1 sigma {al['sigma_roll_deg']:.2g} / "
              f"{al['sigma_pitch_deg']:.2g} / {al['sigma_yaw_deg']:.2g} deg), heading from {al['heading_source']}"
              + (f" ({al['gyrocompass_refused']})" if al["gyrocompass_refused"] else ""))
    from .recorded.imugaps import console_lines, transient_lines

    for line in console_lines(s["input"]["imu"].get("bridged"), s["input"]["imu"]["file"]):
        print(line)
    for line in transient_lines(s["input"]["imu"].get("imu_transients_kept")):
        print(line)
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
        print("  outages at log time (after the navigation start): " + "; ".join(
            f"{a:.6g} s (+{r:.6g} s), {d:.6g} s" for (a, d), (r, _) in zip(s["outages"], s["outages_after_nav_start_s"])))


def _print_run_aided(res):
    """``irsfusion run``'s console lines: the GPS accuracy reports, the aided filter's health, the
    lag, boresight and time-offset estimates, the smoothed outages."""
    s = res.summary
    gi = (s.get("input") or {}).get("gps") or {}
    if gi.get("implausible_sd"):
        print(f"GPS: {gi['implausible_sd']} fixes with an implausible accuracy report (sd above [gps] max_sd_m = "
              f"{gi['max_sd_m']:g} m, a placeholder, zero or negative) taken as missing, the first at t_s = "
              f"{gi['implausible_sd_first_t_s'][0]:.6g}")
    if s.get("aided") is not None:
        a = s["aided"]
        health = res.frames.get("filter_health") if hasattr(res.frames, "get") else None
        b = None
        if a.get("nees_mean") is not None and health is not None and "nees" in health:  # with a truth log (issue 27)
            from .evaluation import nees_in_epoch_band

            b = nees_in_epoch_band(health["nees"].to_numpy(), a.get("nees_dof", 9))
        if b is not None:  # one run's epochs are correlated: no band of their mean (as compare; report.tables)
            print(f"aided: mean NEES {a['nees_mean']:.2f} ({b['dof']} states; {100 * b['inside']:.1f} % of the GPS epochs "
                  f"inside the per-epoch 95 % band), {100 * a['frac_within_3sigma']:.1f} % of position errors within "
                  "3 sigma")
        else:
            print("aided: NEES not evaluated (it needs [logs] truth and GPS fixes)")
        print(health_line(a, s))
        _print_resets(a)
    lag = s.get("gps_lag")
    if lag and lag.get("warning"):
        print(f"warning: {lag['warning']}", file=sys.stderr)
    vt = s.get("gps_velocity_timing")
    if vt and vt.get("warning"):  # recorded.stream.gps_velocity_timing
        print(f"warning: {vt['warning']}", file=sys.stderr)
    mo = s.get("mounting")
    if mo:  # [filter.mounting] (measurements/mounting): the roll is unobservable, its sd stays at the prior's
        print("IMU-to-vehicle boresight roll / pitch / yaw: " + " / ".join(
            f"{e:+.3f} (sd {d:.3f})" for e, d in zip(mo["estimated_deg"], mo["sd_deg"])) +
            " deg (the roll is unobservable from NHC and odometer" +
            (": held at its prior)" if mo.get("roll_held_at_prior") else ")"))
    to = s.get("gps_time_offset")
    if to:  # [filter] gps_time_offset_states (measurements/gps)
        print(f"GPS time-tag lag (state): {to['lag_estimated_s']:+.4f} s (sd {to['sd_s']:.4f} s, positive: late); "
              f"[gps] time_offset_s = {to['time_offset_s_to_set']:.4g} would remove it")
    so = s.get("smoothed_outage_stats")
    if so:
        import numpy as np

        f = np.array([o["forward_hor_err_end_m"] for o in so])
        g = np.array([o["hor_err_end_m"] for o in so])
        print(f"{len(so)} GPS outages (output rows), horizontal error at the end forward / smoothed: mean "
              f"{f.mean():.4g} / {g.mean():.4g}, RMS {np.sqrt(np.mean(f**2)):.4g} / {np.sqrt(np.mean(g**2)):.4g}, "
              f"max {f.max():.4g} / {g.max():.4g} m")


def cmd_examples(args):
    """``irsfusion examples DIR``: the demo flight as recorded logs and its run files (demo.py)."""
    from .demo import write_demo
    from .progress import PROBE_SIMULATE

    p = _Progress(args.quiet)
    p.compile_notice(PROBE_SIMULATE)
    p("writing the demo flight as recorded logs and run files")
    paths = write_demo(args.out, seed=args.seed)
    print("wrote " + ", ".join(str(x) for x in paths))
    print(f"next: irsfusion run {args.out}/demo_run.toml --out {args.out.rstrip('/')}_out")


WARMUP_JOBS = ("simulate", "free", "compare", "phi", "wander", "smooth", "run")


def cmd_warmup(args):
    """``irsfusion warmup``: compile (or load) every kernel the commands run, ahead of the first
    real run (a container build, a cluster image): the bundled ``short`` flight through
    simulate, free, compare with psi and phi, in the wander frame and smoothed, and the demo
    flight as a recorded log, in a temporary folder that is removed. Afterwards no command
    compiles (checked by .ci/run in a fresh cache folder)."""
    import shutil
    import tempfile
    import time as _time
    from pathlib import Path

    from . import api
    from .jitcache import cache_dir

    jobs = [j.strip() for j in args.jobs.split(",") if j.strip()] if args.jobs else list(WARMUP_JOBS)
    bad = [j for j in jobs if j not in WARMUP_JOBS]
    if bad:
        from .config import ConfigError

        raise ConfigError(f"--jobs: unknown job {bad[0]!r} (jobs: {', '.join(WARMUP_JOBS)})")
    p = _Progress(args.quiet)
    p.compile_notice()
    t0 = _time.perf_counter()
    work = Path(tempfile.mkdtemp(prefix="irsfusion-warmup-"))
    try:
        sim = None
        for job in jobs:
            p(f"warmup: {job}")
            if job == "run":
                from .demo import write_demo

                write_demo(work / "demo", seed=None)
                api.run_logs(work / "demo" / "demo_run.toml", smooth=True, quiet=True)
                continue
            if sim is None:
                sim = api.simulate_scenario("short", quiet=True)
            if job == "free":
                api.free_inertial(sim, quiet=True)
            elif job == "compare":
                api.aided(sim, quiet=True)
            elif job == "phi":
                api.aided(sim, error_model="phi", quiet=True)
            elif job == "wander":
                api.free_inertial(sim, frame="wander", quiet=True)
                api.aided(sim, frame="wander", quiet=True)
            elif job == "smooth":
                api.aided(sim, smooth=True, quiet=True)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    print(f"warmup: {', '.join(jobs)} in {_time.perf_counter() - t0:.1f} s; kernels cached in {cache_dir()}")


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
  irsfusion examples demo && irsfusion run demo/demo_run.toml --out demo_out
  irsfusion run my_log.toml --gps-outages 300:60,60@180+400 --chunk-rows 100000 --out out""",
    "examples": """examples:
  irsfusion examples demo                          (then: irsfusion run demo/demo_run.toml --out demo_out)
  irsfusion examples demo --seed 7""",
    "warmup": """examples:
  irsfusion warmup                    (everything: about 30 s of CPU on an empty cache, seconds when cached)
  irsfusion warmup --jobs simulate,compare""",
    "tune": """examples:
  irsfusion tune examples/rtkexplorer_drive0708.toml --out tuned_car
  (then point the run file's [imu] spec / [gps] spec at tuned_car/imu_tuned.toml, gps_tuned.toml,
  and copy the [filter.zupt] keys of tuned_car/filter_tuned.toml into the run file)""",
    "presets": """example:
  irsfusion presets     (then e.g. irsfusion compare short --imu navigation --out cmp)""",
}


def _rate(text):
    v = float(text)
    if not v >= 0:
        raise argparse.ArgumentTypeError(f"must be >= 0 (0: every IMU sample), got {text!r}")
    return v


def _jitcache_line():
    from .jitcache import describe

    return describe().replace(" (", "\n(", 1)  # the folder on its own line


def build_parser():
    ap = argparse.ArgumentParser(
        prog="irsfusion", description="Strapdown IRS mechanization and INS/GPS/baro fusion (psi/phi error-state EKF).",
        epilog="examples:\n  irsfusion presets\n  irsfusion compare short --out cmp_short\n  irsfusion report cmp_short -o cmp.pdf\n"
               "Run 'irsfusion COMMAND --help' for the options of a command.\n" + _jitcache_line(),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--version", action="store_true", help="print the version and exit")
    sub = ap.add_subparsers(dest="cmd", metavar="COMMAND")

    def parser(name, help_text):
        return sub.add_parser(name, help=help_text, description=help_text, epilog=_EPILOG[name],
                              formatter_class=argparse.RawDescriptionHelpFormatter)

    _scenario_commands(parser)
    _log_commands(parser)
    from .guard import install

    return install(ap)  # option validators, --debug, --overwrite (issue 16)


def _fmt_option(sp):
    sp.add_argument("--format", choices=("csv", "parquet"), default="csv",
                    help="table file format: CSV at round-trip precision or Parquet; same columns and values "
                         "(default csv)")

def _common(sp, out_required=True, rate=True, frame=True):
    sp.add_argument("scenario", nargs="?", default=None,
                    help="scenario TOML file or bundled name ('irsfusion presets'; default: algiers)")
    sp.add_argument("--out", required=out_required, metavar="DIR", help="output directory")
    sp.add_argument("--seed", type=int, default=None, metavar="N", help="override the scenario's seed")
    sp.add_argument("--imu", default=None, metavar="PRESET_OR_FILE",
                    help="IMU spec (bundled name or TOML file) overriding the scenario's")
    sp.add_argument("--quiet", action="store_true", help="no progress on stderr")
    _fmt_option(sp)
    if frame:
        sp.add_argument("--frame", choices=NAV_FRAME_NAMES, default=None,
                        help="navigation frame overriding the scenario's [nav] frame (ned; wander: wander azimuth, "
                             "valid over the poles)")
    if rate:
        sp.add_argument("--output-rate-hz", type=_rate, default=10.0, metavar="HZ",
                        help="rate of the rows written to the solution tables (default 10; 0: every IMU sample); "
                             "summary figures always use every IMU sample")



def _scenario_commands(parser):
    """The scenario commands of :func:`build_parser`: simulate, free, compare, report, montecarlo."""
    sp = parser("simulate", "simulate truth, IMU, GPS and baro; write them as tables")
    _common(sp, rate=False, frame=False)
    sp.set_defaults(func=cmd_simulate)
    sp = parser("free", "run the free-inertial baseline against truth")
    _common(sp)
    sp.set_defaults(func=cmd_free)
    sp = parser("compare", "free-inertial and GPS/baro-aided runs on the same simulated data")
    _common(sp)
    sp.add_argument("--error-model", choices=ERROR_MODEL_NAMES, default=None, help="error-state model (default: the scenario's)")
    sp.add_argument("--smooth", action="store_true",
                    help="also the Rauch-Tung-Striebel smoothed solution: smoothed.csv, smoothed_health.csv, summary 'smoothed'")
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
    sp.add_argument("--error-model", choices=ERROR_MODEL_NAMES, default=None,
                    help="error-state model (scenario source only; default: the scenario's)")
    sp.add_argument("--output-rate-hz", type=_rate, default=10.0, metavar="HZ",
                    help="rate of the solution table rows of the run (scenario source only; default 10)")
    sp.add_argument("--frame", choices=NAV_FRAME_NAMES, default=None,
                    help="navigation frame overriding the scenario's (scenario source only)")
    _fmt_option(sp)
    sp.add_argument("--quiet", action="store_true", help="no progress on stderr")
    sp.set_defaults(func=cmd_report)
    sp = parser("montecarlo", "Monte Carlo campaign (free and aided) with covariance analysis")
    _common(sp, rate=False)
    sp.add_argument("--runs", type=int, default=100, metavar="N", help="number of runs; run i uses seed S+i (default 100)")
    sp.add_argument("--error-model", choices=ERROR_MODEL_NAMES, default=None, help="error-state model (default: the scenario's)")
    sp.add_argument("--executor", choices=("local", "dask"), default="local",
                    help="local processes on this machine (all cores) or a dask.distributed cluster")
    sp.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="dask scheduler address (tcp://host:8786); implies --executor dask")
    sp.add_argument("--workers", type=int, default=None, metavar="K", help="local worker processes (default: all cores)")
    sp.add_argument("--decimate-s", type=float, default=1.0, metavar="S",
                    help="grid of the statistics, s (default 1)")
    sp.add_argument("--smooth", action="store_true",
                    help="also smooth each run (RTS): smoothed RMS/sigma, ANEES and outage errors, mc_smoothed_epochs.csv")
    sp.set_defaults(func=cmd_montecarlo)


def _log_commands(parser):
    """The log and tool commands of :func:`build_parser`: run, examples, warmup, tune, presets."""
    sp = parser("run", "free-inertial and aided solutions of recorded logs described by a run file")
    sp.add_argument("runfile", help="run file (TOML): logs, sensor specs, initialization, filter")
    sp.add_argument("--out", required=True, metavar="DIR", help="output directory (written only when the whole run succeeds)")
    sp.add_argument("--error-model", choices=ERROR_MODEL_NAMES, default=None, help="error-state model (default: the run file's)")
    sp.add_argument("--gps-outages", default=None, metavar="SPEC",
                    help="GPS outages, seconds after the navigation start: START:DURATION or DURATION@PERIOD[+FIRST], "
                         "comma-separated (e.g. 300:60,60@180+400)")
    sp.add_argument("--output-rate-hz", type=_rate, default=10.0, metavar="HZ",
                    help="rate of the rows written to the solution tables (default 10; 0: every IMU sample)")
    sp.add_argument("--chunk-rows", type=int, default=None, metavar="N",
                    help="stream the IMU CSV N rows at a time in bounded memory (free-inertial and aided)")
    sp.add_argument("--free-only", action="store_true", help="the free-inertial solution only, no aided run")
    sp.add_argument("--smooth", action="store_true",
                    help="also the RTS-smoothed solution (smoothed.csv); the forward pass spills to a temporary "
                         "directory in the output folder's parent")
    _fmt_option(sp)
    sp.add_argument("--quiet", action="store_true", help="no progress on stderr")
    sp.set_defaults(func=cmd_run)
    sp = parser("examples", "write a demo flight as recorded logs with its run files (for 'irsfusion run')")
    sp.add_argument("out", metavar="DIR", help="folder to write (imu.csv, gps.csv, baro.csv, truth.csv, kfgins/, "
                                               "demo_run.toml, demo_run_kfgins.toml)")
    sp.add_argument("--seed", type=int, default=None, metavar="N", help="override the demo scenario's seed")
    sp.add_argument("--quiet", action="store_true", help="no progress on stderr")
    sp.set_defaults(func=cmd_examples)
    sp = parser("warmup", "compile every kernel ahead of the first run (a container build), into the numba cache")
    sp.add_argument("--jobs", default=None, metavar="LIST",
                    help=f"comma-separated subset of: {', '.join(WARMUP_JOBS)} (default: all)")
    sp.add_argument("--quiet", action="store_true", help="no progress on stderr")
    sp.set_defaults(func=cmd_warmup)
    sp = parser("tune", "identify the IMU noise (Allan deviation of the still periods) and the GPS noise (innovations) "
                        "of a recorded log; write tuned spec files and a before/after table")
    sp.add_argument("runfile", help="run file (TOML) of the log to tune")
    sp.add_argument("--out", required=True, metavar="DIR", help="output directory for the tuned specs and tables")
    sp.add_argument("--iterations", type=int, default=6, metavar="N",
                    help="covariance-matching iterations of the GPS noise at most (default 6)")
    sp.add_argument("--seed", type=int, default=0, metavar="N",
                    help="seed of the bootstrap of the bias-instability uncertainty (default 0)")
    sp.add_argument("--decorrelate", action="store_true",
                    help="inflate the GPS white variances by (1 + rho) / (1 - rho) for the innovations' lag-1 "
                         "correlation rho (time-correlated fixes weighed as fewer independent ones; NIS then below its band)")
    sp.add_argument("--bias-gm-states", action="store_true",
                    help="the tuned runs with the identified Gauss-Markov bias drift as filter states ([filter] "
                         "bias_gm_states = true, written to filter_tuned.toml; default: the run file's setting)")
    sp.add_argument("--zupt-mehra", action="store_true",
                    help="the ZUPT sigma from Mehra's R_hat = mean(nu^2) - mean(H P- H^T) of the last matching run where it "
                         "is positive (default: the NIS ratio step's; docs/tuning.md, a vehicle that sways at rest)")
    sp.add_argument("--em", action="store_true",
                    help="the IMU process noise (VRW, ARW, bias random walks) and the GPS white sigmas by EM with the "
                         "RTS smoother from the run file's spec, each written only when the log identifies it "
                         "(docs/tuning.md, EM)")
    sp.add_argument("--em-iterations", type=int, default=40, metavar="N", help="EM iterations at most (default 40)")
    sp.add_argument("--quiet", action="store_true", help="no progress on stderr")
    sp.set_defaults(func=cmd_tune)
    sp = parser("presets", "list the bundled scenarios and sensor specs, one line each")
    sp.set_defaults(func=cmd_presets)


def main(argv=None):
    """The command line; Ctrl-C anywhere (also during the heavy imports of the first half second)
    is one line and exit 130: the SIGINT handler is installed before them, and an interrupt that an
    imported library swallowed still stops the command before it starts (issue 27)."""
    import signal

    interrupted = []

    def _sigint(signum, frame):
        interrupted.append(signum)
        raise KeyboardInterrupt

    try:
        previous = signal.signal(signal.SIGINT, _sigint)
    except ValueError:  # not the main thread (an in-process caller's worker): signals are left alone
        previous = None
    try:
        return _main(argv, interrupted)
    except KeyboardInterrupt:
        print("irsfusion: interrupted; the output folder keeps its previous contents", file=sys.stderr)
        return 130
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)


def _main(argv, interrupted):
    from .blasthreads import configure_process

    configure_process()  # the command line's own process (and its workers): one BLAS thread (blasthreads.py)
    ap = build_parser()
    args = ap.parse_args(argv)
    if args.version:
        from ._version import __version__

        print(__version__)
        return 0
    if not getattr(args, "func", None):
        ap.print_help(sys.stderr)
        return 2
    from .config import ConfigError

    known = (ConfigError,)
    from .logerrors import LogError, LogWarning  # not irsfusion.logs: its readers import pandas and numba

    known = known + (LogError,)
    if args.func is cmd_report:  # only the report raises it; its package imports matplotlib and scipy (~1 s)
        from .report.data import ReportError

        known = known + (ReportError,)
    import warnings

    from .guard import run

    def _note(message, category, *rest, **kw):  # dropped/repaired rows: one console line per kind and file
        if issubclass(category, LogWarning):
            print(f"irsfusion: note: {message}", file=sys.stderr, flush=True)
        else:
            show(message, category, *rest, **kw)

    with warnings.catch_warnings():
        show = warnings.showwarning
        warnings.simplefilter("always", LogWarning)
        warnings.showwarning = _note
        if interrupted:  # a Ctrl-C during the imports above that a library caught: do not start
            raise KeyboardInterrupt
        return run(args.func, args, known)  # pre-flight, --out transaction, exit 2 / 1 (issue 16)


if __name__ == "__main__":
    sys.exit(main())
