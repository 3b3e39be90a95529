"""Free-inertial vs aided on the same sensor realization: the run behind ``irsfusion compare``
(and the Monte Carlo tasks), and the tables it writes."""

from __future__ import annotations

import dataclasses
import datetime

import numpy as np
import pandas as pd

from . import __version__, attitude, metrics, outputs
from .columns import SD_COLUMNS
from .navigator import aided_from_sim, outage_stats, run_free_inertial
from .units import DPH, UG


@dataclasses.dataclass(frozen=True)
class CompareResult:
    sim: object
    free: object  # FreeResult
    aided: object  # AidedResult
    summary: dict


def spec_dict(spec):
    """The non-zero fields of a sensor spec (datasheet units), for summaries and reports."""
    if spec is None:
        return None
    d = dataclasses.asdict(spec)
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items() if v not in (0, 0.0, (0.0, 0.0, 0.0)) or k in ("name",)}


def euler_sd(quat_nb, sd_att):
    """1-sigma of roll, pitch, yaw (rad) from the sigma of the attitude-error vector (rad, n
    axes): with mat_c = (I - [phi x]) mat_t the Euler errors are d_euler = -M^-1 phi,
    M = [Rz Ry e_x, Rz e_y, e_z] (Titterton & Weston Eq. 3.52 inverted); the vector's
    components are treated as uncorrelated (the diagonal of P)."""
    rpy = attitude.quat_to_euler_batch(np.ascontiguousarray(quat_nb))
    p, y = rpy[:, 1], rpy[:, 2]
    cp, sp, cy, sy = np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    m = np.zeros((len(p), 3, 3))
    m[:, :, 0] = np.stack([cp * cy, cp * sy, -sp], -1)
    m[:, :, 1] = np.stack([-sy, cy, np.zeros_like(y)], -1)
    m[:, 2, 2] = 1.0
    minv = np.linalg.inv(m)
    var = np.einsum("kij,kj->ki", minv**2, sd_att**2)
    return np.sqrt(var)


def aided_frame(res, sim, rows=slice(None)) -> pd.DataFrame:
    """aided.csv: the solution, its errors, the filter sigmas and the sensor-error estimates
    next to their simulated truth (datasheet units), for the selected rows."""
    lay = res.setup.layout
    cols = outputs.solution_columns(res.t, res.nav, res.err, rows)
    sd = res.sd[rows]
    est = res.est[rows]
    sdd = np.column_stack([sd[:, lay.POS], sd[:, lay.VEL],
                           np.degrees(euler_sd(res.nav[rows, 6:10], sd[:, lay.ATT]))])
    cols.update({name: sdd[:, i] for i, name in enumerate(SD_COLUMNS)})

    def with_first(a):  # interval series (n, 3) -> sample rows (n + 1, 3): row 0 repeats interval 1
        return np.vstack([a[:1], a])[rows]

    truth_of = {"gyro_bias": (with_first(sim.imu.gyro_bias_radps), DPH, "dph", lay.BG),
                "accel_bias": (with_first(sim.imu.accel_bias_mps2), UG, "ug", lay.BA)}
    if lay.scale_factors:
        truth_of["gyro_scale"] = (with_first(sim.imu.gyro_scale), 1e-6, "ppm", lay.SG)
        truth_of["accel_scale"] = (with_first(sim.imu.accel_scale), 1e-6, "ppm", lay.SA)
    for name, (true, unit, suffix, sl) in truth_of.items():
        for i, ax in enumerate("xyz"):
            cols[f"{name}_{ax}_{suffix}"] = est[:, sl.start + i] / unit
            cols[f"{name}_true_{ax}_{suffix}"] = true[:, i] / unit
            cols[f"sd_{name}_{ax}_{suffix}"] = sd[:, sl.start + i] / unit
    cols["baro_bias_m"] = est[:, lay.BARO.start]
    if sim.baro is not None and "bias_true_m" in sim.baro:
        cols["baro_bias_true_m"] = np.interp(res.t[rows], sim.baro.t_s.to_numpy(), sim.baro.bias_true_m.to_numpy())
    else:
        cols["baro_bias_true_m"] = np.full(len(cols["t_s"]), np.nan)
    cols["sd_baro_bias_m"] = sd[:, lay.BARO.start]
    return pd.DataFrame(cols)


def run_compare(sc, seed=None, imu_spec=None, error_model=None, created=None, progress=None) -> CompareResult:
    """Simulate once, then run free-inertial and aided on that same sensor realization.
    ``progress(message)``, when given, is called at the start of each phase."""
    from .simulate import simulate
    from .sensors.imu import load_imu_spec
    from .sensors.gps import load_gps_spec
    from .sensors.baro import load_baro_spec

    cfg = sc.filter if error_model is None else dataclasses.replace(sc.filter, error_model=error_model)
    cfg.validate()
    say = progress or (lambda msg: None)
    say(f"simulating {sc.name}: {sc.duration_s:.0f} s at {sc.imu.rate_hz:g} Hz")
    sim = simulate(sc, seed=seed, imu_spec=imu_spec)
    f_imu = load_imu_spec(cfg.imu_spec, sc.path, "filter.imu_spec") if cfg.imu_spec else None
    f_gps = load_gps_spec(cfg.gps_spec, sc.path, "filter.gps_spec") if cfg.gps_spec else None
    f_baro = load_baro_spec(cfg.baro_spec, sc.path, "filter.baro_spec") if cfg.baro_spec else None
    say("free-inertial mechanization")
    free = run_free_inertial(sim)
    say(f"aided ({cfg.error_model}-angle error-state filter)")
    aided = aided_from_sim(sim, cfg, f_imu, f_gps, f_baro)
    outs = [list(o) for o in sc.gps.outages] if sc.gps.enabled else []
    summary = {
        "scenario": sc.name,
        "description": sc.description,
        "seed": sim.seed,
        "version": __version__,
        "error_model": cfg.error_model,
        "created": created or datetime.date.today().isoformat(),
        "imu_rate_hz": sc.imu.rate_hz,
        "specs": {
            "imu": spec_dict(sim.imu_spec),
            "filter_imu": spec_dict(f_imu or sim.imu_spec),
            "gps": spec_dict(sim.gps_spec),
            "baro": spec_dict(sim.baro_spec),
        },
        "filter": {"n_states": aided.setup.layout.n, "cov_interval_s": cfg.cov_interval_s,
                   "gate_probability": cfg.gate_probability, "scale_factor_states": cfg.scale_factor_states},
        "outages": outs,
        "free": free.summary,
        "aided": aided.summary,
        "components": {"free": metrics.component_table(free.err), "aided": metrics.component_table(aided.err)},
        "outage_stats": outage_stats(aided.t, aided.err["pos"], sc.gps.outages) if sc.gps.enabled else [],
    }
    return CompareResult(sim, free, aided, summary)


def compare_frames(res: CompareResult, step: int = 1) -> dict:
    """The CSV tables of a compare run; the IMU-rate series keep every ``step``-th row and are
    built block by block as they are written (:class:`irsfusion.outputs.LazyTable`)."""
    from .columns import BARO_COLUMNS

    sim = res.sim
    rows = np.arange(0, len(sim.truth.t), step)
    frames = {
        "truth": outputs.LazyTable(rows, lambda r: outputs.truth_frame(sim.truth, r)),
        "free": outputs.LazyTable(rows, lambda r: outputs.solution_frame(res.free.t, res.free.nav, res.free.err, r)),
        "aided": outputs.LazyTable(rows, lambda r: aided_frame(res.aided, sim, r)),
        "innovations": outputs.innovation_frame(res.aided.innovations),
        "filter_health": res.aided.health,
    }
    if sim.gps is not None:
        frames["gps"] = sim.gps
    if sim.baro is not None:
        frames["baro"] = sim.baro[list(BARO_COLUMNS)]
    return frames
