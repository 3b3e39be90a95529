"""Loading the logs a run file names (CSV schema or KF-GINS text), their time offsets, and the
GPS fix-noise source (``[gps] sd``)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd

from .. import logs
from ..columns import GPS_SD_COLUMNS, GPS_VEL_SD_COLUMNS
from ..config import ConfigError, where
from ..logs import LogError
from . import imucheck
from .imugaps import DEFAULT_MAX_GAP_S, Bridger, GapConfig
from .receiver import screen_fixes, stamp_shift_s
from .runfile import RunFile

__all__ = ["Inputs", "load_inputs"]


def _shift_imu(log, off):
    if off == 0.0:
        return log
    return dataclasses.replace(log, t=log.t + off, gaps=tuple((a + off, b + off) for a, b in log.gaps))


def _retime_velocity(gps, mode):
    """The GPS table with its interval-mean velocities moved onto the fixes' tags ([gps] velocity_timing;
    sensors/gps_velocity_timing.recentre_interval_velocity, after the screening: the intervals are those of the
    fixes kept)."""
    from ..sensors.gps_velocity_timing import recentre_interval_velocity

    cols = ["vn_mps", "ve_mps", "vd_mps"]
    v, _ = recentre_interval_velocity(gps["t_s"].to_numpy(float), gps[cols].to_numpy(float), mode)
    gps = gps.copy()
    gps[cols] = v
    return gps


def _shift_frame(df, off):
    if df is None:
        return None
    out = df.copy()
    if off != 0.0:
        out["t_s"] = out["t_s"] + off
    out.attrs = dict(df.attrs)
    return out


def _frame_info(df, path, off):
    if df is None:
        return None
    return {"file": str(path), "rows": int(len(df)), "dropped_nonfinite": int(df.attrs.get("n_dropped_nonfinite", 0)),
            "duplicates": int(df.attrs.get("n_duplicates", 0)), "time_offset_s": off,
            "first_nonfinite_line": df.attrs.get("first_nonfinite_line"), "first_duplicate_line": df.attrs.get("first_duplicate_line"),
            "t_first_s": float(df["t_s"].iloc[0]), "t_last_s": float(df["t_s"].iloc[-1])}


def _drop_implausible_sd(rf, gps):
    """The fixes whose own accuracy report is implausible (:func:`measurements.gps.implausible_sd`)
    are missing fixes: dropped before the initialization (so the initial position and its
    covariance never come from one) and the filter; (gps, count, the first 10 times)."""
    from ..measurements.gps import implausible_sd

    bad = implausible_sd(gps, rf.gps.max_sd_m)
    if not bad.any():
        return gps, 0, []
    first = [float(x) for x in gps["t_s"].to_numpy()[bad][:10]]
    out = gps[~bad].reset_index(drop=True)
    out.attrs = dict(gps.attrs)
    if len(out) == 0:
        raise LogError(f"{rf.gps_path}: every fix reports an implausible accuracy (sd above [gps] max_sd_m = "
                       f"{rf.gps.max_sd_m!r} m in {rf.path}, a placeholder, zero or negative): no usable GPS fix")
    return out, int(bad.sum()), first


def _shift_stamped(chunks, off, stamp):
    """Streamed chunks shifted by the time offset and the [imu] stamp (the first chunk's nominal dt)."""
    shift = None
    for c in chunks:
        if shift is None and len(c):
            shift = off + stamp_shift_s(stamp, c.nominal_dt)
        yield _shift_imu(c, shift if shift is not None else off)


@dataclasses.dataclass
class Inputs:
    chunks: object  # iterator of ImuLog
    gps: pd.DataFrame
    baro: pd.DataFrame | None
    truth: pd.DataFrame | None
    info: dict
    whole: logs.ImuLog | None  # the whole IMU log when not streaming
    bridger: Bridger | None = None  # the IMU gaps and outliers bridged (imugaps), filled as chunks are read
    odometer: pd.DataFrame | None = None  # t_s, speed_mps on the common time base ([filter.odometer])
    fix_sd: pd.DataFrame | None = None  # t_s and the fixes' own sd columns as logged (whatever [gps] sd says)
    sensors: dict = dataclasses.field(default_factory=dict)  # the registry's logs ([logs] <name>), name -> table


def gap_config(rf: RunFile, gnss=None) -> GapConfig:
    """The [imu] gap and outlier rules of a run file, with the spec's white noise as floors, and
    the GNSS consistency test's half-window (:func:`imucheck.window_halfwidth_s`; 0, no test,
    without GNSS velocity) and bias prior (:func:`imucheck.bias_prior_sd`)."""
    import math

    from ..units import DEG

    im, si = rf.imu, rf.imu_spec.si()
    window = imucheck.window_halfwidth_s(gnss.median_interval_s) if gnss is not None else 0.0
    return GapConfig(im.on_gap, im.max_gap_s if im.max_gap_s is not None else DEFAULT_MAX_GAP_S, im.outlier_mad,
                     im.gyro_range_dps * DEG if im.gyro_range_dps is not None else math.inf,
                     im.accel_range_mps2 if im.accel_range_mps2 is not None else math.inf,
                     si.gyro_arw_rad_rt_s, si.accel_vrw_mps_rt_s, str(rf.path), im.outlier_pfa_per_h,
                     tuple(float(x) for x in rf.gps.lever_arm_m), window, imucheck.bias_prior_sd(si))


def _gnss_for_check(rf: RunFile, gps):
    """The GNSS velocity the IMU consistency test uses: the fixes the filter gets, when it uses
    their velocity ([filter] gps_velocity), with the sd the filter gives them."""
    if not rf.filter.gps_velocity or not rf.gps_spec.velocity:
        return None
    return imucheck.gnss_velocity(gps, rf.gps_spec.sigma_vel_mps)


def _table(rf: RunFile, key: str, path, load):
    """Log ``key`` read from its file with ``load`` or, given in memory (the Python API), checked
    by :func:`irsfusion.logs.table_from_frame` with the same rules; None without one."""
    df = rf.frame_of(key)
    if df is not None:
        return logs.table_from_frame(df, key, str(path), check_units=rf.logs.check_units, ignore_extra=key == "gps")
    return load(path) if path is not None else None


def load_inputs(rf: RunFile, chunksize) -> Inputs:
    from ..measurements.registry import sensor  # the registry's log readers ([logs] gps, baro, <name>)

    lg, axes = rf.logs, logs.AxesMapping(tuple(rf.imu.axes))
    gps = baro = truth = None
    imu_df = None
    if lg.format == "kfgins":
        if chunksize is not None:
            raise ConfigError(f"{where(rf.path, 'logs', 'format')}: streaming (chunksize) reads CSV IMU logs only; "
                              "convert the KF-GINS IMU file with logs.import_kfgins and write it as CSV")
        d = logs.import_kfgins(rf.imu_path, rf.gps_path, rf.truth_path, check_units=lg.check_units)
        imu_df, gps, truth = d["imu"], d["gps"], d.get("truth")
    elif lg.format in ("rtkexplorer", "rtkexplorer_sf"):
        from .rtkexplorer import import_rtkexplorer, import_rtkexplorer_sf

        if chunksize is not None:
            raise ConfigError(f"{where(rf.path, 'logs', 'format')}: streaming (chunksize) reads CSV IMU logs only")
        reader = import_rtkexplorer if lg.format == "rtkexplorer" else import_rtkexplorer_sf
        d = reader(rf.imu_path, rf.gps_path, rf.truth_path)
        imu_df, gps, truth = d["imu"], d["gps"], d.get("truth")
    else:
        gps = _table(rf, "gps", rf.gps_path, lambda p: sensor("gps").load(p, lg.check_units))  # the registry's reader
        truth = _table(rf, "truth", rf.truth_path, lambda p: logs.load_truth(p, check_units=lg.check_units))
    if rf.baro_path is not None:
        baro = _table(rf, "baro", rf.baro_path, lambda p: sensor("baro").load(p, lg.check_units))
    if len(gps) == 0:
        raise LogError(f"{rf.gps_path}: no valid GPS fixes")
    whole = None
    if rf.frame_of("imu") is not None:  # the Python API's DataFrame: checked as the file would be
        if chunksize is not None:
            raise ConfigError("chunk_rows: streaming reads a CSV IMU file; this IMU log is a DataFrame in memory")
        imu_df = rf.frame_of("imu")
        if not isinstance(imu_df, pd.DataFrame):
            raise TypeError(f"imu: expected a pandas DataFrame or a file path, got {type(imu_df).__name__}")
        whole = logs.imu_log_from_frame(imu_df, str(rf.imu_path), rf.imu.max_gap_s, axes, lg.check_units,
                                        on_nonfinite=rf.imu.on_nonfinite)
    elif imu_df is not None:
        whole = logs.imu_log_from_frame(imu_df, str(rf.imu_path), rf.imu.max_gap_s, axes, lg.check_units,
                                        lines=np.arange(len(imu_df)) + 1, on_nonfinite=rf.imu.on_nonfinite)
    elif chunksize is None:
        whole = logs.load_imu(rf.imu_path, rf.imu.max_gap_s, axes, lg.check_units, on_nonfinite=rf.imu.on_nonfinite)
    else:
        chunks = logs.iter_imu_chunks(rf.imu_path, int(chunksize), rf.imu.max_gap_s, axes, lg.check_units,
                                      on_nonfinite=rf.imu.on_nonfinite)
    info = {"gps": _frame_info(gps, rf.gps_path, rf.gps.time_offset_s),
            "baro": _frame_info(baro, rf.baro_path, rf.baro.time_offset_s) if baro is not None else None,
            "truth": _frame_info(truth, rf.truth_path, 0.0) if truth is not None else None}
    gps, screen_info = screen_fixes(rf, gps)
    gps = _shift_frame(gps, rf.gps.time_offset_s)
    if rf.gps.velocity_timing != "tag" and "vn_mps" in gps.columns:
        gps = _retime_velocity(gps, rf.gps.velocity_timing)
    baro = _shift_frame(baro, rf.baro.time_offset_s) if baro is not None else None
    if baro is not None:
        logs.check_altitude_units(gps, baro)
    has_sd = set(GPS_SD_COLUMNS) <= set(gps.columns)
    if rf.gps.sd == "log" and not has_sd:
        raise LogError(f"{rf.gps_path}: [gps] sd = \"log\" in {rf.path} needs the columns "
                       f"{', '.join(GPS_SD_COLUMNS)} (the fixes' own sigmas); the log has none")
    sd_source = "log" if has_sd and rf.gps.sd != "spec" else "spec"
    n_bad_sd, bad_t = 0, []
    if has_sd:  # a receiver that reports no accuracy reports no fix, whatever weights the filter uses
        gps, n_bad_sd, bad_t = _drop_implausible_sd(rf, gps)
    # the fixes' own sigmas as reported, kept apart from what the filter uses: the noise of a
    # reference that is the GNSS input itself (smoother consistency at the withheld fixes)
    own = [c for c in (*GPS_SD_COLUMNS, *GPS_VEL_SD_COLUMNS) if c in gps.columns]
    fix_sd = gps[["t_s", *own]].reset_index(drop=True) if own else None
    if sd_source == "spec" and has_sd:
        gps = gps.drop(columns=list(GPS_SD_COLUMNS))
    if rf.gps.sd == "spec":  # the spec's velocity sigma too
        gps = gps.drop(columns=[c for c in GPS_VEL_SD_COLUMNS if c in gps.columns])
    if info["gps"] is not None:
        info["gps"].update(velocity="vn_mps" in gps.columns, sd_columns=has_sd, sd_source=sd_source, **screen_info,
                           velocity_sd_columns=set(GPS_VEL_SD_COLUMNS) <= set(gps.columns),
                           implausible_sd=n_bad_sd, implausible_sd_first_t_s=bad_t, max_sd_m=rf.gps.max_sd_m)
    info["imu_stamp"] = rf.imu.stamp
    off = rf.imu.time_offset_s
    gnss = _gnss_for_check(rf, gps)
    bridger = Bridger(gap_config(rf, gnss), gnss)
    if whole is not None:
        whole = next(bridger.chunks([_shift_imu(whole, off + stamp_shift_s(rf.imu.stamp, whole.nominal_dt))]))
        chunks = iter([whole])
    else:
        chunks = bridger.chunks(_shift_stamped(chunks, off, rf.imu.stamp))
    odo = None
    if rf.odometer_path is not None:  # [logs] odometer: read and checked; applied with [filter.odometer] enabled
        odo = _table(rf, "odometer", rf.odometer_path, lambda p: logs.load_odometer(p, check_units=lg.check_units))
        info["odometer"] = {**_frame_info(odo, rf.odometer_path, rf.odometer.time_offset_s),
                            "used": bool(rf.filter.odometer.enabled)}
        odo = _shift_frame(odo, rf.odometer.time_offset_s)
    reg = {}
    for name, p in rf.sensor_logs:  # the sensor registry's logs (measurements.registry: each its own loader)
        df = rf.frame_of(name)  # a log given in memory (the Python API): the sensor's own reader checks it too
        reg[name] = sensor(name).load(df if df is not None else p)
        info[name] = {**_frame_info(reg[name], p, 0.0), "used": bool(sensor(name).enabled(rf.filter))}
    return Inputs(chunks, gps, baro, truth, info, whole, bridger, odo, fix_sd, reg)
