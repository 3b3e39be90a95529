"""The barometric altimeter declared in the sensor registry
(:mod:`irsfusion.measurements.registry`).

The baro is the filter's own sensor (kind ``"compiled"``): its model
(:class:`irsfusion.measurements.baro.Baro`, z = h_ins - (h_baro - b_hat), H = [-1 at POS_D,
-1 at BARO]) is applied inside the compiled propagation loop (``fast_path``:
:func:`irsfusion.filtercore.propagate`, the ``BaroFixes`` buffers), which records each reading's
verdict. Its scenario section ``[baro]`` is a registry section (:class:`BaroConfig`; an absent one
is a disabled one), its spec :func:`irsfusion.sensors.baro.load_baro_spec` (``[baro] spec``,
``[filter] baro_spec``; also the flight's ISA ceiling check, ``domain_key``), its log ``[logs] baro`` of a run file, its table ``baro.csv`` (t_s, alt_m; the error truth
``bias_true_m`` stays out of it). Its simulator draws from the legacy stream
``simulate.STREAMS["baro"]`` in the order of :func:`irsfusion.sensors.baro.simulate_baro`
(turn-on bias, Gauss-Markov drift, white noise), so every output is unchanged by the registry.

Gate health (:func:`recover`): after ``[filter.reset] baro_after_s`` of rejected readings the
baro bias state is made diffuse, so that the next reading sets it (ArduPilot EKF3
``hgtRetryTime``/``ResetHeight``; :mod:`irsfusion.measurements.recovery`).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..columns import BARO_COLUMNS
from .registry import Sensor

__all__ = ["SENSOR", "BaroConfig", "BaroSection", "recover"]


@dataclasses.dataclass(frozen=True)
class BaroConfig:
    """Scenario section ``[baro]`` (also ``irsfusion.scenario.BaroConfig``)."""

    spec: str = "baro_adc"
    enabled: bool = True


@dataclasses.dataclass(frozen=True)
class BaroSection:
    """Run-file table ``[baro]`` (``run_section``; also ``irsfusion.recorded.runfile.BaroSection``)."""

    spec: str = "baro_adc"
    time_offset_s: float = 0.0


def _load_spec(name, folder, key):
    from ..sensors.baro import load_baro_spec

    return load_baro_spec(name, folder, key)


def for_chunk(setup, t, table, **_run):
    """[the compiled baro model with the readings of the chunk] (:meth:`Baro.for_chunk`; the
    run's keywords, navigator.chunk_measurements, are the GPS's)."""
    from .baro import Baro

    return [Baro.for_chunk(setup.layout, setup.baro_sigma, t, table)]


def recover(tracker, resets, cfg, res, at, ep, x, P, to_model, lay, setup, marks):
    """The baro's gate-health step of an epoch: its verdicts were recorded by the compiled loop
    (``at["baro"]`` = (the loop's baro record, the index of its last reading so far); the
    navigator writes them into the tracker before); when its rejection streak has lasted
    ``baro_after_s``, the bias variance diffuse (the next reading sets the bias) and one
    resets.csv row. Returns x (unchanged: the reset is of P only)."""
    from .recovery import DIFFUSE_VAR, _mark, _marked, diffuse

    rec = at.get("baro")
    if lay.BARO is None or rec is None or not tracker.due("baro", cfg.baro_after_s):
        return x
    b_rec, j = rec
    t = float(ep.t)
    sd = (lambda sl: float(np.sqrt(np.max(np.diag(P)[sl]))))
    streak, nrej = tracker.streak("baro")
    _mark(marks, P, x)
    diffuse(P, [(lay.BARO.start, DIFFUSE_VAR["BARO"])])  # the next reading sets the bias
    _marked(marks, P, sensor_step=True)
    resets.append((t, "baro", "BARO", streak, nrej, abs(float(b_rec[j, 2])), math.nan, math.nan,
                   sd(lay.POS), sd(lay.VEL), math.degrees(math.sqrt(P[lay.ATT.start + 2, lay.ATT.start + 2])), 0.0))
    tracker.clear("baro")
    return x


def simulate(sc, specs, truth, rng):
    """The registry's ``simulate`` hook: ``{"baro": the scenario's readings over a whole truth}``
    (:func:`irsfusion.sensors.baro.simulate_baro` on the legacy stream ``rng["baro"]``), None
    without a baro spec ([baro] enabled = false)."""
    if specs.baro is None:
        return {"baro": None}
    from ..sensors import baro as baro_mod

    return {"baro": baro_mod.simulate_baro(truth.t, truth.alt, specs.baro, rng["baro"])}


def flight_draws(sc, specs, n, dt, rng):
    """A streamed flight of n intervals: (epochs, errors) for the whole flight
    (:func:`irsfusion.sensors.baro.baro_errors`), None without a baro spec."""
    if specs.baro is None:
        return None
    from ..sensors import baro as baro_mod
    from ..sensors import gps as gps_mod

    specs.baro.validate()
    idx = gps_mod.grid_epoch_indices(n + 1, dt, specs.baro.rate_hz)
    return idx, baro_mod.baro_errors(idx.size, specs.baro, rng)


def chunk_readings(sc, specs, draws, piece, k0, k1, dt):
    """The readings of the chunk (k0, k1] (:func:`irsfusion.sensors.baro.baro_readings`)."""
    from ..sensors import baro as baro_mod

    idx, err = draws
    a, b = np.searchsorted(idx, k0, side="right"), np.searchsorted(idx, k1, side="right")
    return baro_mod.baro_readings(idx[a:b] * dt, piece.alt[idx[a:b] - k0], specs.baro, (err[0], err[1][a:b], err[2][a:b]))


def covariance(sc, cfg, setup, tr, spec, rows_of):
    """The covariance analysis's baro model on truth ``tr`` (:mod:`irsfusion.covariance`): the
    compiled model's rows at the epochs the simulation delivers (its readings unused: only the
    sparse row and R matter); no rows without a baro spec."""
    from ..sensors import gps as gps_mod
    from .baro import Baro

    rows = rows_of(tr.t, tr.t[gps_mod.epoch_indices(tr.t, spec.rate_hz)]) if spec is not None else np.zeros(0, np.int64)
    return Baro(setup.layout, setup.baro_sigma, rows, np.zeros(len(rows)))


def load(path, check_units=True):
    """A baro log of a run file's ``[logs] baro`` (CSV: :func:`irsfusion.logs.tables.load_baro`)."""
    from ..logs.tables import load_baro

    return load_baro(path, check_units=check_units)


def frame(sim):
    """baro.csv of a simulation: its log columns (the error truth stays out of the sensor file)."""
    return None if sim.baro is None else sim.baro[list(BARO_COLUMNS)]


SENSOR = Sensor("baro", "compiled", for_chunk, lambda cfg: True, "baro.enabled", frames=("ned", "wander"),
                section=BaroConfig, section_off=True, load_spec=_load_spec, domain_key="baro_spec",
                columns=BARO_COLUMNS, recover=recover, fast_path="irsfusion.filtercore.propagate", stream="baro",
                simulate=simulate, flight_draws=flight_draws, chunk_readings=chunk_readings, frame=frame,
                covariance=covariance, load=load, verdicts=("baro",), run_section=BaroSection)
