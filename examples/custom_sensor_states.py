"""A whole sensor declared outside the package, with a state of its own: an altimeter whose
reading carries a slowly wandering bias, given to ``irs.compare`` (a simulated flight) and
``irs.run_logs`` (its simulated logs as DataFrames) with ``sensors=[SENSOR]``; no package file
is edited and nothing is patched: the sensor exists for those calls only.

    python examples/custom_sensor_states.py [--seed N] [--duration-s S]

The sensor (Brown & Hwang 4th ed. Sec. 2.9: a random walk is white noise integrated):
    y = h + b + v,  b' = w,  w ~ N(0, q),  v ~ N(0, sd^2)
The filter carries b as a generic state block ALTB (``state.aux_block``: F = 0, qc = q, P0 from
[filter.alt_bias]); the package's signs (z = predicted - measured, navigation error dx = computed
- true, sensor error x_b = true - estimate, fed back by est += x):
    z = (h_INS + b^) - y = -dx_D - x_b - v  =>  H[POS down] = -1, H[ALTB] = -1, R = sd^2
It prints, for each entry point, the bias estimated at the end against the simulated one, with
the filter's sigma, and the altimeter's mean NIS (1-D: near 1 if consistent; Bar-Shalom et al.
2001 Sec. 5.4.2).
"""

import argparse
import dataclasses

import numpy as np
import pandas as pd

import irsfusion as irs
from irsfusion.config import ConfigError
from irsfusion.logs.tables import load_columns
from irsfusion.measurements.base import Measurement, epoch_rows
from irsfusion.measurements.registry import filter_section
from irsfusion.state import ALT, aux_block

NAME = "alt_bias"
BIAS = aux_block("ALTB", 1, unit="m")  # a generic block: the layout's AUX region, no package code;
# aided.csv carries its estimate and sigma as altb_m, sd_altb_m (metres, the unit declared here)
COLUMNS = ("t_s", "alt_m")  # its table (log) columns
# its measurement's texts (the report's NIS page title and chi-square band, summary.json, the
# Monte Carlo NIS table): the same record the package's own measurements have
INFO = irs.MeasurementInfo(NAME, "Biased altimeter", "biased altimeter height", 1, "m", ("height",), NAME, True)


@dataclasses.dataclass(frozen=True)
class AltBiasSim:
    """Scenario section [alt_bias]: the simulated sensor."""

    enabled: bool = True
    rate_hz: float = 5.0
    sd_m: float = 0.5
    bias0_m: float = 8.0
    bias_rw_m_rt_s: float = 0.05


@dataclasses.dataclass(frozen=True)
class AltBiasFilter:
    """Filter section [filter.alt_bias]: what the filter believes."""

    enabled: bool = False
    sd_m: float = 0.5
    bias_sd_m: float = 10.0
    bias_rw_m_rt_s: float = 0.05


# ---- its simulator: epochs on the IMU grid, every random draw at once, readings from a truth ----
def epochs(sec, size, dt):
    step = max(1, int(round(1.0 / (sec.rate_hz * dt))))
    return np.arange(step, size, step)


def draw(sec, m, rng):
    """The bias random walk sampled at the epochs (b_k = b_0 + sum sqrt(q dt) w) and the white
    noise; ``rng`` is this sensor's own stream (it shifts no other sensor's numbers)."""
    w = rng.standard_normal((m, 2))
    bias = sec.bias0_m + np.cumsum(sec.bias_rw_m_rt_s * np.sqrt(1.0 / sec.rate_hz) * w[:, 0])
    return np.column_stack([bias, sec.sd_m * w[:, 1]])


def readings(sec, sc, truth, idx, draws):
    return pd.DataFrame({"t_s": truth.t[idx], "alt_m": truth.alt[idx] + draws[:, 0] + draws[:, 1],
                         "bias_true_m": draws[:, 0]})


# ---- its state block and measurement model ----
def states(setup, table):
    cfg = filter_section(setup.cfg, NAME)
    return (irs.SensorState(BIAS, qc=[cfg.bias_rw_m_rt_s ** 2], p0=[cfg.bias_sd_m], F=[[0.0]]),)


class AltBias(Measurement):
    name = NAME
    dim = 1

    def __init__(self, setup, rows, alt):
        self.lay, self.cfg = setup.layout, filter_section(setup.cfg, NAME)
        self.rows, self.alt = rows, alt  # rows: the IMU samples of the readings in this chunk

    def measure(self, j, ep):
        ib = self.lay.block("ALTB").start
        H = np.zeros((1, self.lay.n))
        H[0, self.lay.POS.start + 2] = -1.0
        H[0, ib] = -1.0
        z = np.array([ep.nav[ALT] + ep.est[ib] - self.alt[j]])
        return z, H, np.array([[self.cfg.sd_m ** 2]])


def for_chunk(setup, t, table):
    idx, _, ok = epoch_rows(t, table["t_s"].to_numpy())
    later = idx > 0  # a reading at the chunk's first sample belongs to the chunk before
    return [AltBias(setup, idx[later], table["alt_m"].to_numpy(float)[ok][later])]


def enabled(cfg):
    return filter_section(cfg, NAME).enabled


def load(path):
    return load_columns(path, COLUMNS)  # a CSV file or a DataFrame, the package's table rules


# module-level hooks (no lambda), so the declaration also pickles for Monte Carlo workers
SENSOR = irs.Sensor(NAME, "table", for_chunk, enabled, f"filter.{NAME}.enabled", config=AltBiasFilter,
                    section=AltBiasSim, epochs=epochs, draw=draw, readings=readings, columns=COLUMNS, load=load,
                    states=states, infos=(INFO,))


def scenario(duration_s: float) -> dict:
    """The bundled ``short`` flight's start (a hold, then the takeoff roll) cut to ``duration_s``,
    with the sensor's [alt_bias] and [filter.alt_bias] tables."""
    from irsfusion.config import load_toml
    from irsfusion.resources import bundled_file

    data = load_toml(bundled_file("scenarios", "short"))
    hold = min(20.0, duration_s / 2.0)
    data["segment"] = [dict(data["segment"][0], duration_s=hold),
                       dict(data["segment"][1], duration_s=duration_s - hold)]
    data["gps"].pop("outages", None)
    data[NAME] = {"rate_hz": 5.0, "sd_m": 0.5, "bias0_m": 8.0, "bias_rw_m_rt_s": 0.02}
    data["filter"][NAME] = {"enabled": True, "sd_m": 0.5, "bias_rw_m_rt_s": 0.02}
    return data


def report(label, setup, est, sd, summary, bias_true_m):
    """The bias state at the end (est, sd: the filter's rows, the layout names its slice)."""
    ib = setup.layout.block("ALTB").start
    z = (est[-1, ib] - bias_true_m) / sd[-1, ib]
    print(f"{label}: bias estimated {est[-1, ib]:.2f} m, sigma {sd[-1, ib]:.2f} m, simulated {bias_true_m:.2f} m "
          f"(prior sigma 10 m; error {z:+.2f} sigma, within 3 sigma: {abs(z) < 3.0}); {NAME} accepted "
          f"{summary[f'{NAME}_accepted']}, mean NIS {summary[f'nis_{NAME}_mean']:.2f}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--duration-s", type=float, default=60.0)
    args = ap.parse_args(argv)
    data = scenario(args.duration_s)

    # 1. a simulated flight: the sensor's section simulated on its own stream, its state filtered
    res = irs.compare(data, seed=args.seed, sensors=[SENSOR], quiet=True)
    a = res.raw.aided
    report("compare", a.setup, a.est, a.sd, res.summary["aided"], res.raw.sim.sensors[NAME]["bias_true_m"].iloc[-1])

    # 2. the same flight's logs as a recorded run: the sensor's log by name, [filter.alt_bias] on
    sim = irs.simulate_scenario(data, seed=args.seed, sensors=[SENSOR], quiet=True)
    logs = {k: sim.table(k) for k in ("imu", "gps", "baro", "truth", NAME)}
    runfile = {"imu": {"spec": "tactical"}, "gps": {"lever_arm_m": [2.0, 0.0, -1.5]},
               "filter": {"scale_factor_states": True, NAME: {"enabled": True, "sd_m": 0.5, "bias_rw_m_rt_s": 0.02}}}
    run = irs.run_logs(runfile, **logs, sensors=[SENSOR], quiet=True)
    r = run.raw
    report("run_logs", r.setup, r.aided_est, r.aided_sd, run.summary["aided"],
           sim.raw.sensors[NAME]["bias_true_m"].iloc[-1])

    # 3. outside those calls the package is as it was: the section is an unknown key again
    try:
        irs.load_scenario(data)
    except ConfigError as exc:
        print(f"without sensors=: {str(exc)[:60]}...")


if __name__ == "__main__":
    main()
