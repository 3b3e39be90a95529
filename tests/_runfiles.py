"""Run files (``irsfusion run``'s TOML, recorded/runfile.py) for the tests that write simulated
flights as recorded logs and read them back: one builder (:func:`run_toml`) and the presets the
tests share, instead of a copy of the TOML in each test module.

- :func:`car_run`: scenarios/car.toml's logs (tactical IMU, GPS SPS with the 0.5 / 0 / -1.2 m
  lever arm, alignment from the course above 10 m/s, psi filter with the covariance kept every
  0.1 s): the run file of examples/car_odometer.py, which keeps its own copy (an example is read
  whole); tests/test_examples.py checks that the two are the same TOML.
- :func:`demo_run`: the log_demo flight (navigation-grade IMU in sensor axes y, x, -z, GPS with a
  2 / 0 / -1.5 m lever arm, baro, automatic alignment, scale-factor states).

The tables come out in the order given; a table whose text is empty is left out."""

from __future__ import annotations

LOGS = (("imu", "imu.csv"), ("gps", "gps.csv"), ("truth", "truth.csv"))  # every simulated log set has these


def run_toml(*, name=None, description=None, frame=None, logs=LOGS, extra_logs=(), imu='spec = "tactical"',
             gps='spec = "gps_sps"', baro="", initial='alignment = "auto"', filt='error_model = "psi"',
             tables=()) -> str:
    """The text of a run file. ``logs`` / ``extra_logs``: (key, file) pairs of ``[logs]``;
    ``imu``, ``gps``, ``baro``, ``initial``, ``filt``: the body lines of those tables
    (``filt`` is ``[filter]``); ``tables``: further (table name, body) pairs after ``[filter]``
    (``("filter.mag", "enabled = true")``); ``frame``: a ``[nav] frame`` (None: none, NED)."""
    head = []
    if name is not None:
        head.append(f'name = "{name}"')
    if description is not None:
        head.append(f'description = "{description}"')
    body = [("nav", f'frame = "{frame}"' if frame is not None else ""),
            ("logs", "\n".join(f'{k} = "{v}"' for k, v in tuple(logs) + tuple(extra_logs))),
            ("imu", imu), ("gps", gps), ("baro", baro), ("initial", initial), ("filter", filt), *tables]
    parts = head + [f"[{t}]\n{text.strip()}" for t, text in body if text.strip()]
    return "\n".join(parts) + "\n"


CAR_GPS = 'spec = "gps_sps"\nlever_arm_m = [0.5, 0.0, -1.2]'
CAR_INITIAL = 'alignment = "auto"\ncourse_min_speed_mps = 10.0'
CAR_FILTER = 'error_model = "psi"\ncov_interval_s = 0.1'


def car_run(name, *, extra_logs=(), tables=(), description=None, **kw) -> str:
    """scenarios/car.toml's logs as a run file (the preset of examples/car_odometer.py), with
    further logs and tables; ``kw`` overrides any other argument of :func:`run_toml`."""
    args = dict(name=name, description=description, extra_logs=extra_logs, gps=CAR_GPS, initial=CAR_INITIAL,
                filt=CAR_FILTER, tables=tables)
    return run_toml(**{**args, **kw})


def demo_run(*, frame=None, spec="navigation", axes='axes = ["y", "x", "-z"]', lever="lever_arm_m = [2.0, 0.0, -1.5]",
             initial='alignment = "auto"', filt="scale_factor_states = true\ncov_interval_s = 1.0") -> str:
    """The log_demo flight's run file (tests/test_recorded_wander.py); each argument replaces
    its lines (an empty string: none)."""
    return run_toml(frame=frame, logs=(("imu", "imu.csv"), ("gps", "gps.csv"), ("baro", "baro.csv"), ("truth", "truth.csv")),
                    imu=f'spec = "{spec}"\n{axes}', gps=f'spec = "gps_sps"\n{lever}', baro='spec = "baro_adc"',
                    initial=initial, filt=f'error_model = "psi"\n{filt}')
