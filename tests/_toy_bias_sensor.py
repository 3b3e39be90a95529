"""A sensor written outside the package, for tests/test_sensor_states.py: an altimeter whose
reading carries a slowly wandering bias, y = h + b + v, b' = w (a random walk), v white. It is
declared here in full -- its scenario section ``[altb]``, its filter section ``[filter.altb]``,
its simulator, its log reader, its measurement model and its own state block -- and joins the
registry for a call through the public API (``irsfusion.compare(..., sensors=[SENSOR])``,
``registry.extended([SENSOR])``): no file of the package is edited, nothing of it is patched.

Its state is a generic block (:func:`irsfusion.state.aux_block`, the layout's AUX region) with
the random-walk dynamics F = 0, qc = q (m^2/s) (Brown & Hwang 4th ed. Sec. 2.9), declared by the
registry's ``states`` hook (:class:`irsfusion.measurements.registry.SensorState`); the compiled
loop takes F through F_aux and discretizes it with the rest of the error model (Van Loan).

Measurement (the package's signs: z = predicted - measured, navigation error dx = computed -
true, sensor error x_b = true - estimate, fed back by est += x):
    z = (h_ins + b^) - y = (h_ins - h) + (b^ - b) - v = -dr_D - x_b - v
so H[POS_D] = -1 and H[ALTB] = -1 (the baro row's form, measurements/baro)."""

import dataclasses

import numpy as np
import pandas as pd

from irsfusion.catalog import MeasurementInfo
from irsfusion.logs.tables import load_columns
from irsfusion.measurements.base import Measurement, epoch_rows
from irsfusion.measurements.registry import Sensor, SensorState, filter_section
from irsfusion.state import ALT, aux_block

BIAS = aux_block("ALTB", 1, unit="m")  # aided.csv: altb_m, sd_altb_m
# its measurement's texts for the report's NIS pages, summary.json and the Monte Carlo NIS table
INFO = MeasurementInfo("altb", "Biased altimeter", "biased altimeter height", 1, "m", ("height",), "altb", True)
COLUMNS = ("t_s", "alt_m")


@dataclasses.dataclass(frozen=True)
class AltbSim:
    """Scenario section [altb]: the simulated sensor."""

    enabled: bool = True
    rate_hz: float = 5.0
    sd_m: float = 0.5
    bias0_m: float = 8.0
    bias_rw_m_rt_s: float = 0.05


@dataclasses.dataclass(frozen=True)
class AltbFilter:
    """Filter section [filter.altb]: what the filter believes."""

    enabled: bool = False
    sd_m: float = 0.5
    bias_sd_m: float = 10.0
    bias_rw_m_rt_s: float = 0.05


def epochs(sec, size, dt):
    step = max(1, int(round(1.0 / (sec.rate_hz * dt))))
    return np.arange(step, size, step)


def draw(sec, m, rng):
    """Per epoch: the bias (a random walk sampled at the epochs, b_k = b_0 + sum sqrt(q dt) w)
    and the white noise, drawn once for the whole flight."""
    w = rng.standard_normal((m, 2))
    bias = sec.bias0_m + np.cumsum(sec.bias_rw_m_rt_s * np.sqrt(1.0 / sec.rate_hz) * w[:, 0])
    return np.column_stack([bias, sec.sd_m * w[:, 1]])


def readings(sec, sc, truth, idx, draws):
    return pd.DataFrame({"t_s": truth.t[idx], "alt_m": truth.alt[idx] + draws[:, 0] + draws[:, 1],
                         "bias_true_m": draws[:, 0]})


def states(setup, table):
    cfg = filter_section(setup.cfg, "altb")
    return (SensorState(BIAS, qc=[cfg.bias_rw_m_rt_s ** 2], p0=[cfg.bias_sd_m], F=[[0.0]]),)


class Altb(Measurement):
    name = "altb"
    dim = 1

    def __init__(self, setup, rows, alt):
        self.lay, self.cfg = setup.layout, filter_section(setup.cfg, "altb")
        self.rows, self.alt = rows, alt

    def measure(self, j, ep):
        ib = self.lay.block("ALTB").start
        H = np.zeros((1, self.lay.n))
        H[0, self.lay.POS.start + 2] = -1.0
        H[0, ib] = -1.0
        z = np.array([ep.nav[ALT] + ep.est[ib] - self.alt[j]])
        return z, H, np.array([[self.cfg.sd_m ** 2]])


def for_chunk(setup, t, table):
    idx, _, ok = epoch_rows(t, table["t_s"].to_numpy())
    alt = table["alt_m"].to_numpy(float)[ok]
    later = idx > 0
    return [Altb(setup, idx[later], alt[later])]


def enabled(cfg):
    return filter_section(cfg, "altb").enabled


def load(path):
    """Its log (a CSV file or a DataFrame in memory) with the package's table rules."""
    return load_columns(path, COLUMNS)


# module-level hooks, no lambda: the declaration pickles by reference (Monte Carlo workers)
SENSOR = Sensor("altb", "table", for_chunk, enabled, "filter.altb.enabled", config=AltbFilter, section=AltbSim,
                epochs=epochs, draw=draw, readings=readings, columns=COLUMNS, load=load, states=states, infos=(INFO,))
