"""Simulated data written as recorded logs (the export side of :mod:`irsfusion.logs`): our CSV
schema with the IMU in sensor axes, and the KF-GINS text files."""

from __future__ import annotations

from pathlib import Path

from .. import logs, outputs
from ..columns import GPS_COLUMNS, GPS_SD_COLUMNS, GPS_VEL_COLUMNS

__all__ = ["write_sim_logs"]


def decimate_increments(t, dtheta, dv, k: int):
    """Increments over (t[i-1], t[i]] summed over consecutive groups of ``k``: the output of the
    same IMU at 1/k of the rate (an increment is the integral of rate or specific force over its
    interval, so integrals over adjacent intervals add; Savage 1998 Sec. 7.1). A trailing partial
    group is dropped. Returns (t of each group's end, dtheta, dv)."""
    k = int(k)
    if k < 1:
        raise ValueError(f"imu_decimate must be >= 1, got {k}")
    if k == 1:
        return t, dtheta, dv
    n = len(t) // k * k
    return (t[k - 1:n:k], dtheta[:n].reshape(-1, k, 3).sum(1), dv[:n].reshape(-1, k, 3).sum(1))


def write_sim_logs(sim, out_dir, axes=("x", "y", "z"), kfgins: bool = True, week: int = 0,
                   imu_decimate: int = 1) -> dict:
    """Write a simulation as recorded logs: ``imu.csv`` (increments resolved in *sensor* axes:
    ``axes`` is the mapping a run file must carry to get the body axes back), ``gps.csv`` (with
    the spec sigmas as sd columns), ``baro.csv``, ``truth.csv``; with ``kfgins`` also the
    KF-GINS files (body axes, :func:`logs.export_kfgins`) in ``out_dir/kfgins``. Returns the paths.
    ``imu_decimate`` k > 1 writes the IMU at 1/k of the simulated rate (each row the sum of k
    increments, :func:`decimate_increments`) and the truth at the same times (every k-th sample)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    tr = sim.truth
    mat_bs = logs.AxesMapping(tuple(axes)).mat_bs
    t_imu, dth, dvel = decimate_increments(tr.t[1:], sim.imu.dtheta, sim.imu.dv, imu_decimate)
    truth_rows = slice(0, len(t_imu) * int(imu_decimate) + 1, int(imu_decimate))  # the IMU times and the start
    imu_b = outputs.imu_frame(t_imu, dth, dvel)
    imu_s = outputs.imu_frame(t_imu, dth @ mat_bs, dvel @ mat_bs)  # vec_s = mat_bs^T vec_b
    gps = sim.gps.copy()
    s_ne, s_d = sim.gps_spec.position_sigma_m(include_gm=True)
    gps["sd_north_m"], gps["sd_east_m"], gps["sd_down_m"] = s_ne, s_ne, s_d
    vel = [c for c in GPS_VEL_COLUMNS if c in gps.columns]
    frames = {"imu": imu_s, "gps": gps[list(GPS_COLUMNS + GPS_SD_COLUMNS) + vel],
              "truth": outputs.truth_frame(tr, truth_rows)}
    from ..measurements.registry import compiled_frames, sensor_frames

    # the registry's tables as logs: the baro's baro.csv (GPS above, with its sd columns), the others'
    frames.update({k: v for k, v in compiled_frames(sim).items() if k not in frames})
    frames.update(sensor_frames(sim))  # the sensor registry's logs ([logs] <name> of the run file)
    paths = {p.stem: p for p in outputs.write_outputs(out, frames)}
    if kfgins:
        paths.update({f"kfgins_{k}": v for k, v in
                      logs.export_kfgins(out / "kfgins", imu_b, gps, outputs.truth_frame(tr, truth_rows), week=week).items()})
    return paths
