"""The aided solution as a table: ``aided.csv``, one schema for ``compare``, ``run`` and the
report, built by :func:`aided_frame` only.

Columns, in order (``AIDED_COLUMNS``): the solution (``t_s``, ``lat_deg`` ... ``yaw_deg``), its
errors against truth (``err_*``; empty without truth at that row), the filter 1-sigma
(``sd_north_m`` ... ``sd_yaw_deg``), then per sensor-error group and axis the estimate, its
simulated truth and its sigma in datasheet units -- ``gyro_bias_<ax>_dph``,
``gyro_bias_true_<ax>_dph``, ``sd_gyro_bias_<ax>_dph``, likewise ``accel_bias_*_ug``,
``gyro_scale_*_ppm``, ``accel_scale_*_ppm`` --, ``baro_bias_m``, ``baro_bias_true_m``,
``sd_baro_bias_m``, and the GPS Gauss-Markov error estimate ``gps_err_<north|east|down>_m`` with
``sd_gps_err_*_m``. A column that does not apply is there, empty (NaN): the ``*_true_*``
columns of a recorded log (no truth of its sensor errors), the scale-factor columns without
scale-factor states, the ``gps_err_*`` columns without GPS error states.

With misalignment states (``[filter] misalignment_states``, blocks MG, MA) the table goes on
with ``MISALIGN_COLUMNS``: per triad and off-diagonal ``ij`` of M (sensor axis i's sensitivity to
body axis j: xy, xz, yx, yz, zx, zy) ``gyro_misalign_<ij>_urad``, ``gyro_misalign_true_<ij>_urad``,
``sd_gyro_misalign_<ij>_urad``, likewise ``accel_misalign_*``; without them the table is
``AIDED_COLUMNS`` exactly, as before those states existed.

With generic state blocks (a user sensor's own states, :func:`irsfusion.state.aux_block`) the
table ends with each block's estimate and sigma per component, ``<column>`` and
``sd_<column>`` in the block's declared SI unit (:func:`aux_columns`,
:func:`irsfusion.columns.state_columns`; e.g. ``altb_m``, ``sd_altb_m``); the package's own
layouts have none, so their tables are unchanged.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from . import attitude, outputs
from .columns import ERROR_COLUMNS, SD_COLUMNS, TRUTH_COLUMNS, state_columns
from .state import MISALIGN_AXES
from .units import DPH, UG, URAD

__all__ = ["AIDED_COLUMNS", "MISALIGN_COLUMNS", "MISALIGN_GROUPS", "SENSOR_GROUPS", "aided_frame", "aux_columns", "euler_sd"]

# sensor-error group -> (unit suffix, factor SI -> datasheet unit, StateLayout attribute)
SENSOR_GROUPS = {"gyro_bias": ("dph", DPH, "BG"), "accel_bias": ("ug", UG, "BA"),
                 "gyro_scale": ("ppm", 1e-6, "SG"), "accel_scale": ("ppm", 1e-6, "SA")}
GPS_AXES = ("north", "east", "down")
AIDED_COLUMNS = (TRUTH_COLUMNS + ERROR_COLUMNS + SD_COLUMNS
                 + tuple(c for g, (u, _, _) in SENSOR_GROUPS.items() for ax in "xyz"
                         for c in (f"{g}_{ax}_{u}", f"{g}_true_{ax}_{u}", f"sd_{g}_{ax}_{u}"))
                 + ("baro_bias_m", "baro_bias_true_m", "sd_baro_bias_m")
                 + tuple(c for ax in GPS_AXES for c in (f"gps_err_{ax}_m", f"sd_gps_err_{ax}_m")))

# misalignment group -> StateLayout attribute (rad inside, urad in the columns)
MISALIGN_GROUPS = {"gyro_misalign": "MG", "accel_misalign": "MA"}
MISALIGN_COLUMNS = tuple(c for g in MISALIGN_GROUPS for ax in MISALIGN_AXES
                         for c in (f"{g}_{ax}_urad", f"{g}_true_{ax}_urad", f"sd_{g}_{ax}_urad"))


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


def aided_frame(t, nav, err, sd, est, layout, sensor_truth=None) -> pd.DataFrame:
    """aided.csv (module docstring) for rows already selected: ``t`` (k,), ``nav`` (k, 10),
    ``err`` the errors against truth on those rows (:func:`metrics.nav_errors` keys; None: no
    truth), ``sd``, ``est`` (k, n) the filter sigmas and sensor-error estimates, ``layout`` the
    filter's StateLayout, ``sensor_truth`` the simulated sensor errors on those rows in SI
    ({group: (k, 3)}, ``"baro_bias"``: (k,)), None for a recorded log."""
    k = len(t)
    nan = np.full(k, np.nan)
    truth = sensor_truth or {}
    cols = outputs.nav_columns(t, nav)
    if err is not None:
        cols.update(outputs.error_columns(err))
    else:
        cols.update({c: nan for c in ERROR_COLUMNS})
    lay = layout
    sdd = np.column_stack([sd[:, lay.POS], sd[:, lay.VEL], np.degrees(euler_sd(nav[:, 6:10], sd[:, lay.ATT]))])
    cols.update({name: sdd[:, i] for i, name in enumerate(SD_COLUMNS)})
    for name, (suffix, unit, attr) in SENSOR_GROUPS.items():
        sl = getattr(lay, attr) if (lay.scale_factors or attr in ("BG", "BA")) else None
        gm = {"BG": lay.BGM, "BA": lay.BAM}.get(attr)  # the bias's Gauss-Markov part, with [filter] bias_gm_states
        true = truth.get(name)
        for i, ax in enumerate("xyz"):
            cols[f"{name}_{ax}_{suffix}"] = est[:, sl.start + i] / unit if sl is not None else nan
            cols[f"{name}_true_{ax}_{suffix}"] = true[:, i] / unit if true is not None else nan
            cols[f"sd_{name}_{ax}_{suffix}"] = sd[:, sl.start + i] / unit if sl is not None else nan
            if gm is not None:  # the sensed bias b_on + b_gm (state.BGM); its sd from the diagonal only (the two
                # parts' covariance is not in sd: their root-sum-square, not the sum's exact sigma)
                cols[f"{name}_{ax}_{suffix}"] = (est[:, sl.start + i] + est[:, gm.start + i]) / unit
                cols[f"sd_{name}_{ax}_{suffix}"] = np.hypot(sd[:, sl.start + i], sd[:, gm.start + i]) / unit
    cols["baro_bias_m"] = est[:, lay.BARO.start]
    cols["baro_bias_true_m"] = truth["baro_bias"] if truth.get("baro_bias") is not None else nan
    cols["sd_baro_bias_m"] = sd[:, lay.BARO.start]
    for i, ax in enumerate(GPS_AXES):
        cols[f"gps_err_{ax}_m"] = est[:, lay.GPS.start + i] if lay.GPS is not None else nan
        cols[f"sd_gps_err_{ax}_m"] = sd[:, lay.GPS.start + i] if lay.GPS is not None else nan
    names = AIDED_COLUMNS
    if lay.misalignment:
        names = AIDED_COLUMNS + MISALIGN_COLUMNS
        for name, attr in MISALIGN_GROUPS.items():
            sl, true = getattr(lay, attr), truth.get(name)  # true: (k, 6) in MISALIGN_AXES order
            for i, ax in enumerate(MISALIGN_AXES):
                cols[f"{name}_{ax}_urad"] = est[:, sl.start + i] / URAD if sl is not None else nan
                cols[f"{name}_true_{ax}_urad"] = true[:, i] / URAD if true is not None else nan
                cols[f"sd_{name}_{ax}_urad"] = sd[:, sl.start + i] / URAD if sl is not None else nan
    aux = aux_columns(est, sd, lay, names)
    cols.update(aux)
    return pd.DataFrame(cols, columns=list(names) + list(aux))


def aux_columns(est, sd, layout, taken=()) -> dict:
    """The columns of the layout's generic state blocks (a user sensor's own states,
    :func:`irsfusion.state.aux_block`), after every other column: per component its estimate
    and ``sd_`` sigma in the block's declared SI unit (:func:`irsfusion.columns.state_columns`);
    none without generic blocks (the built-in layouts). A name clashing with another column is a
    ValueError naming the block."""
    out, seen = {}, set(taken)
    for b in layout.blocks:
        if not b.aux:
            continue
        sl = layout.block(b.name)
        for i, pair in enumerate(state_columns(b)):
            clash = [c for c in pair if c in seen]
            if clash:
                raise ValueError(f"aux state block {b.name!r}: its aided.csv column {clash[0]!r} is taken by another "
                                 "column; give the block other columns (state.aux_block(..., columns=...))")
            seen.update(pair)
            out[pair[0]] = est[:, sl.start + i]
            out[pair[1]] = sd[:, sl.start + i]
    return out
