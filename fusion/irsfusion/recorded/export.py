"""Simulated data written as recorded logs (the export side of :mod:`irsfusion.logs`): our CSV
schema with the IMU in sensor axes, and the KF-GINS text files."""

from __future__ import annotations

from pathlib import Path

from .. import logs, outputs
from ..columns import BARO_COLUMNS, GPS_COLUMNS, GPS_SD_COLUMNS, GPS_VEL_COLUMNS

__all__ = ["write_sim_logs"]


def write_sim_logs(sim, out_dir, axes=("x", "y", "z"), kfgins: bool = True, week: int = 0) -> dict:
    """Write a simulation as recorded logs: ``imu.csv`` (increments resolved in *sensor* axes:
    ``axes`` is the mapping a run file must carry to get the body axes back), ``gps.csv`` (with
    the spec sigmas as sd columns), ``baro.csv``, ``truth.csv``; with ``kfgins`` also the
    KF-GINS files (body axes, :func:`logs.export_kfgins`) in ``out_dir/kfgins``. Returns the paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    tr = sim.truth
    mat_bs = logs.AxesMapping(tuple(axes)).mat_bs
    imu_b = outputs.imu_frame(tr.t[1:], sim.imu.dtheta, sim.imu.dv)
    imu_s = outputs.imu_frame(tr.t[1:], sim.imu.dtheta @ mat_bs, sim.imu.dv @ mat_bs)  # vec_s = mat_bs^T vec_b
    gps = sim.gps.copy()
    s_ne, s_d = sim.gps_spec.position_sigma_m(include_gm=True)
    gps["sd_north_m"], gps["sd_east_m"], gps["sd_down_m"] = s_ne, s_ne, s_d
    vel = [c for c in GPS_VEL_COLUMNS if c in gps.columns]
    frames = {"imu": imu_s, "gps": gps[list(GPS_COLUMNS + GPS_SD_COLUMNS) + vel],
              "truth": outputs.truth_frame(tr)}
    if sim.baro is not None:
        frames["baro"] = sim.baro[list(BARO_COLUMNS)]
    paths = {p.stem: p for p in outputs.write_outputs(out, frames)}
    if kfgins:
        paths.update({f"kfgins_{k}": v for k, v in
                      logs.export_kfgins(out / "kfgins", imu_b, gps, outputs.truth_frame(tr), week=week).items()})
    return paths
