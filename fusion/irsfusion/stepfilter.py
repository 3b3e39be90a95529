"""A steppable aided filter for users who drive their own loop (filterpy / navlie style).

    f = AidedFilter.from_simulation(sim)            # or AidedFilter(nav0, t0_s, imu_rate_hz, imu_spec=...)
    for t, dtheta, dv in imu_rows:
        f.propagate(t, dtheta, dv)                  # one IMU interval (t_prev, t]: increments, rad and m/s
        for fix in fixes_in_that_interval:
            f.update_gps(fix)                       # t_s, lat_deg, lon_deg, alt_m [+ vn_mps ...]
        f.update_baro({"t_s": t, "alt_m": 812.0})
        f.update("mag", {"t_s": t, "heading_rad": 0.3})   # any table sensor of the registry
        f.solution()                                # lat_deg ... yaw_deg; f.P, f.sd, f.x_sensor

No physics here: every step is one call of the batch filter's own chunk loop
(:func:`irsfusion.navigator.run_aided_chunk`) on a chunk of one IMU interval with the measurements
attached to it, carrying :class:`irsfusion.navigator.AidedState` from one step to the next. The
chunked loop equals the single-call run bit for bit (navigator), so a stepped run reproduces
:func:`irsfusion.aided` (same mechanization, covariance grid, gating, feedback and reset;
Groves 2013 Sec. 14.1.4) -- tests/test_stepfilter.py checks it to 1e-9.

Order of operations: a measurement belongs to the IMU interval that ends at the sample at or
just after its time (:func:`irsfusion.measurements.base.epoch_rows`), so ``propagate`` only
*queues* the interval; the updates given before the state is next read (or before the next
``propagate``) are applied with it, in the batch filter's order (baro, GPS position, GPS
velocity, then the sensor registry's sensors in the registry's order). :meth:`AidedFilter.update`
takes the readings of any table sensor of the registry (:data:`irsfusion.catalog.SENSORS`:
``odometer``, ``mag``, ... with their log columns; ``gps`` and ``baro`` too); the filter applies a
registry sensor only when its ``[filter.<name>]`` table switches it on (the ``filter`` mapping). Reading the state (``nav``, ``P``, ``solution()`` ...) processes the queued interval;
an update for an interval already processed is refused (ValueError): give the measurements of
an interval before reading its state.

The covariance is propagated on the filter's grid (``[filter] cov_interval_s``) and at the
measurement epochs, not at every IMU sample: ``P`` is the covariance at the last of those times
(``t_P``), as in the batch run's ``sd_*`` columns.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["AidedFilter"]


def _rows(m, what: str):
    """A measurement (dict, pandas Series, or DataFrame of rows) as a DataFrame."""
    import pandas as pd

    if isinstance(m, pd.DataFrame):
        df = m
    elif isinstance(m, pd.Series):
        df = m.to_frame().T
    elif isinstance(m, dict):
        df = pd.DataFrame([m])
    else:
        raise TypeError(f"{what}: expected a dict, a pandas Series or a DataFrame of rows, got {type(m).__name__}")
    if "t_s" not in df.columns:
        raise ValueError(f"{what}: the measurement needs its time t_s")
    return df.astype(float).reset_index(drop=True)


class AidedFilter:
    """The GPS/baro-aided error-state filter, stepped by the caller.

    ``nav0``: the initial estimate, a dict ``lat_deg, lon_deg, alt_m, vn_mps, ve_mps, vd_mps,
    roll_deg, pitch_deg, yaw_deg`` or the SI state row ``[lat, lon, h, vN, vE, vD, q0..q3]``
    (rad, m, m/s, quaternion scalar first). ``t0_s``: its time. ``imu_rate_hz``: the nominal
    IMU rate (the covariance grid step). ``imu_spec``, ``gps_spec``, ``baro_spec``: the specs
    the filter believes (bundled names, spec files or spec objects). ``filter``: the
    ``[filter]`` keys (dict) or a :class:`irsfusion.scenario.FilterConfig`. ``lever_arm_m``:
    IMU to GPS antenna, body FRD. ``sensors``: user sensor declarations
    (:class:`irsfusion.measurements.registry.Sensor`) the filter takes readings of with
    :meth:`update` (and whose ``[filter.<name>]`` tables ``filter`` may hold), scoped to this
    filter; a declared sensor's own state blocks (``states(setup, table)``, given an empty table of
    its columns) are composed into the layout at construction when it is switched on; its
    ``start_states`` hook is not called (the stepped filter has no first readings to start from)."""

    def __init__(self, nav0, t0_s: float, imu_rate_hz: float, imu_spec, gps_spec="gps_sps", baro_spec="baro_adc",
                 filter=None, lever_arm_m=(0.0, 0.0, 0.0), frame: str = "ned", sensors=None):
        self._sensors = _declarations(sensors)
        with self._scope():
            self._construct(nav0, t0_s, imu_rate_hz, imu_spec, gps_spec, baro_spec, filter, lever_arm_m, frame)

    def _scope(self):
        """The sensor registry extended by this filter's user sensors (registry.extended), or
        nothing when it has none."""
        import contextlib

        from .measurements.registry import extended

        return extended(self._sensors) if self._sensors else contextlib.nullcontext()

    def _construct(self, nav0, t0_s, imu_rate_hz, imu_spec, gps_spec, baro_spec, filter, lever_arm_m, frame):
        from .navframe import from_ned
        from .navigator import filter_setup
        from .scenario import FilterConfig, filter_from_mapping
        from .sensors.baro import load_baro_spec
        from .sensors.gps import load_gps_spec
        from .sensors.imu import load_imu_spec

        if imu_spec is None:
            raise TypeError("imu_spec: the IMU spec the filter believes is needed (a bundled name such as 'navigation', "
                            "a spec file or an ImuSpec)")
        # the [filter] keys with the registry sensors' [filter.<name>] sub-tables (scenario.filter_from_mapping)
        cfg = filter if isinstance(filter, FilterConfig) else filter_from_mapping(dict(filter or {}), None)
        cfg.validate()
        setup = filter_setup(cfg, _spec(load_imu_spec, imu_spec, "imu_spec"), _spec(load_gps_spec, gps_spec, "gps_spec"),
                             _spec(load_baro_spec, baro_spec, "baro_spec"), frame=frame)
        self._init(setup, from_ned(_nav_row(nav0), frame), t0_s, imu_rate_hz, lever_arm_m, frame)

    def _init(self, setup, nav0_frame_row, t0_s, imu_rate_hz, lever_arm_m, frame):
        import pandas as pd

        from .measurements.registry import compose_states

        # the user sensors' own state blocks (an empty table of their columns: no readings yet)
        setup = compose_states(setup, {s.name: pd.DataFrame(columns=list(s.columns)) for s in self._sensors})
        self.frame = frame
        self.setup = setup
        self.cfg = setup.cfg
        rate = float(imu_rate_hz)
        if not rate > 0:
            raise ValueError(f"imu_rate_hz: must be > 0, got {imu_rate_hz!r}")
        self._dt_nominal = 1.0 / rate
        self.lever_arm_m = tuple(float(x) for x in lever_arm_m)
        self.use_gps_velocity = bool(getattr(self.cfg, "gps_velocity", True))
        self._nav0 = np.array(nav0_frame_row, float)
        self._t = float(t0_s)
        self._state = None  # navigator.AidedState, made at the first interval (its increments seed the coning terms)
        self._pending = None  # (t, dtheta, dv) of the queued interval
        self._queued = {}  # sensor name -> [DataFrame] of the queued interval
        self._last = None  # the outputs of the last processed interval
        self.innovations = None  # DataFrame of the last processed interval's measurements

    @classmethod
    def from_simulation(cls, sim, error_model: str | None = None, sensors=None) -> "AidedFilter":
        """The filter :func:`irsfusion.aided` runs on a simulation (a :func:`irsfusion.simulate_scenario`
        result or its ``raw``): the same belief specs, initial estimate (the true state plus the
        ``init`` stream's draw from P0), lever arm and configuration; ``sensors`` as the constructor's."""
        f = cls.__new__(cls)
        f._sensors = _declarations(sensors)
        with f._scope():
            return f._from_simulation(sim, error_model)

    def _from_simulation(self, sim, error_model):
        from .navigator import filter_setup
        from .pipeline import filter_config, initial_estimate, nav_frame
        from .simulate import rng_streams

        sim = getattr(sim, "raw", sim)
        cfg = filter_config(sim.scenario, error_model)
        frame = nav_frame(sim.scenario)
        specs = sim.specs
        setup = filter_setup(cfg, specs.filter_imu, specs.filter_gps, specs.filter_baro, frame=frame)
        nav0 = initial_estimate(sim.nav0(), setup, rng_streams(sim.seed)["init"], frame)  # as pipeline.aided_from_sim
        self._init(setup, nav0, float(sim.truth.t[0]), 1.0 / float(sim.truth.dt), sim.scenario.gps.lever_arm_m, frame)
        return self

    # -- stepping
    def propagate(self, t_s: float, dtheta, dv) -> "AidedFilter":
        """Queue the IMU interval (t_prev, t_s] with its increments ``dtheta`` (rad) and ``dv``
        (m/s), body FRD; the interval queued before is processed first."""
        self._flush()
        t_s = float(t_s)
        if not t_s > self._t:
            raise ValueError(f"t_s: must be after the filter's time {self._t!r} s, got {t_s!r}")
        dtheta = np.asarray(dtheta, float).reshape(3)
        dv = np.asarray(dv, float).reshape(3)
        if not (np.isfinite(dtheta).all() and np.isfinite(dv).all()):
            raise ValueError(f"dtheta, dv: must be finite at t_s = {t_s!r}")
        self._pending = (t_s, dtheta, dv)
        return self

    def _check_time(self, df, what):
        from .timebase import EPOCH_TOL_S

        if self._pending is None:
            raise ValueError(f"{what}: no IMU interval is queued (call propagate first; a measurement belongs to the "
                             "interval that ends at or just after its time, given before the state is read)")
        t = df["t_s"].to_numpy() - EPOCH_TOL_S
        t_prev, t_k = self._t, self._pending[0]
        if ((t <= t_prev) | (t > t_k)).any():
            raise ValueError(f"{what}: t_s {df['t_s'].tolist()} outside the queued IMU interval ({t_prev!r}, {t_k!r}] s")

    def update_gps(self, fix) -> "AidedFilter":
        """A GPS fix (``t_s, lat_deg, lon_deg, alt_m`` [+ ``vn_mps, ve_mps, vd_mps``] [+ the
        ``sd_*_m`` columns], as the rows of the ``gps`` table) in the queued interval."""
        return self._queue("gps", fix, "update_gps")

    def update_baro(self, fix) -> "AidedFilter":
        """A baro altitude (``t_s, alt_m``) in the queued interval."""
        return self._queue("baro", fix, "update_baro")

    def update(self, sensor: str, rows) -> "AidedFilter":
        """Readings of table sensor ``sensor`` in the queued interval: ``gps``, ``baro`` or a
        table sensor of the registry (``odometer``, ``mag``, ...), with that sensor's log columns
        (``t_s`` first; :data:`irsfusion.catalog.SENSORS`, the sensor module's ``columns``). A
        registry sensor is applied when the filter configuration switches it on
        (``[filter.<name>]``); its readings are refused otherwise, so none is silently dropped."""
        return self._queue(sensor, rows, f"update({sensor!r})")

    def _queue(self, sensor: str, rows, what: str) -> "AidedFilter":
        with self._scope():
            return self._queue_scoped(sensor, rows, what)

    def _queue_scoped(self, sensor: str, rows, what: str) -> "AidedFilter":
        from .measurements.registry import log_sensors, table_sensors

        known = log_sensors()
        known.update({s.name: table_sensors()[s.name] for s in self._sensors if s.kind == "table"})
        if sensor not in ("gps", "baro") and sensor not in known:
            raise ValueError(f"{what}: unknown sensor (table sensors: gps, baro, {', '.join(known)})")
        df = _rows(rows, what)
        if sensor in known:
            s = known[sensor]
            missing = [c for c in s.columns if c not in df.columns]
            if missing:
                raise ValueError(f"{what}: missing column(s) {', '.join(missing)} (the {sensor} table: "
                                 f"{', '.join(s.columns)})")
            if not s.enabled(self.cfg):
                raise ValueError(f"{what}: the filter does not apply {sensor} readings (switch it on with "
                                 f"{s.key} = true in the filter configuration)")
        self._check_time(df, what)
        self._queued.setdefault(sensor, []).append(df)
        return self

    def _flush(self) -> None:
        """Process the queued interval with its measurements (navigator.run_aided_chunk)."""
        if self._pending is None:
            return
        with self._scope():
            self._flush_scoped()

    def _flush_scoped(self) -> None:
        import pandas as pd

        from .navigator import aided_start, run_aided_chunk

        t_k, dtheta, dv = self._pending
        t = np.array([self._t, t_k])
        dth, dvv, dt = dtheta[None, :], dv[None, :], np.array([t_k - self._t])
        if self._state is None:
            self._state = aided_start(t, dth, dvv, np.array([self._dt_nominal]), self._nav0, self.setup)
        tables = {"gps": None, "baro": None}
        tables.update({k: pd.concat(v, ignore_index=True).sort_values("t_s", kind="stable", ignore_index=True)
                       for k, v in self._queued.items()})
        nav, sd, est, innov, _, st = run_aided_chunk(t, dth, dvv, dt, self._state, self.setup,
                                                     lever_arm_b=self.lever_arm_m,
                                                     use_gps_velocity=self.use_gps_velocity, final=False,
                                                     tables=tables)
        self._state, self._t = st, t_k
        self._last = (nav[-1].copy(), sd[-1].copy(), est[-1].copy())
        self.innovations = innov
        self._pending, self._queued = None, {}

    # -- the state (reading it processes the queued interval)
    @property
    def t(self) -> float:
        """Time of the state, s (the last processed IMU sample)."""
        self._flush()
        return self._t

    @property
    def nav(self) -> np.ndarray:
        """The navigation state row (NED: ``[lat, lon, h, vN, vE, vD, q0..q3]``, SI, rad)."""
        self._flush()
        return (self._state.nav if self._state is not None else self._nav0).copy()

    @property
    def P(self) -> np.ndarray:
        """The error-state covariance (the model's error definitions; ``setup.layout`` names the
        slices), at the last covariance-grid point or measurement epoch."""
        self._flush()
        return (self._state.P if self._state is not None else self.setup.p0).copy()

    @property
    def sd(self) -> np.ndarray:
        """The filter's 1-sigma per error state (sqrt of P's diagonal), as the ``sd_*`` columns."""
        self._flush()
        return self._last[1].copy() if self._last is not None else np.sqrt(np.diag(self.setup.p0))

    @property
    def x_sensor(self) -> np.ndarray:
        """The accumulated sensor-error estimates (the sensor slices of the layout; zeros elsewhere)."""
        self._flush()
        return (self._state.est if self._state is not None else np.zeros(self.setup.layout.n)).copy()

    def solution(self) -> dict:
        """The state with units at the edge: lat_deg, lon_deg, alt_m, vn_mps, ve_mps, vd_mps,
        roll_deg, pitch_deg, yaw_deg (NED, whatever the mechanization frame)."""
        from .attitude import quat_to_euler
        from .navframe import to_ned

        n10 = to_ned(self.nav[None, :], self.frame)[0][0]
        r, p, y = quat_to_euler(np.ascontiguousarray(n10[6:10]))
        return {"t_s": self._t, "lat_deg": math.degrees(n10[0]), "lon_deg": math.degrees(n10[1]), "alt_m": float(n10[2]),
                "vn_mps": float(n10[3]), "ve_mps": float(n10[4]), "vd_mps": float(n10[5]), "roll_deg": math.degrees(r),
                "pitch_deg": math.degrees(p), "yaw_deg": math.degrees(y)}

    def __repr__(self) -> str:
        s = self.solution() if self._state is not None else None
        where = (f"lat {s['lat_deg']:.6f} deg, lon {s['lon_deg']:.6f} deg, alt {s['alt_m']:.1f} m" if s else "not started")
        return (f"AidedFilter({self.setup.model_name}-angle, {self.setup.layout.n} states, {self.frame}, "
                f"t = {self._t:.6g} s: {where})")


def _declarations(sensors) -> tuple:
    """The user sensor declarations of a filter, checked (registry.check_declaration)."""
    from .measurements.registry import Sensor, check_declaration

    if sensors is None:
        return ()
    if isinstance(sensors, Sensor) or hasattr(sensors, "SENSOR"):
        sensors = (sensors,)
    return tuple(dict.fromkeys(check_declaration(s) for s in sensors))


def _spec(load, v, key):
    """A spec by bundled name or file (``load``), a spec object as is, or None."""
    from pathlib import Path

    return load(v, None, key) if isinstance(v, (str, Path)) else v


def _nav_row(nav0) -> np.ndarray:
    """The NED SI state row of an initial estimate given as a dict with units or as the row."""
    if not isinstance(nav0, dict):
        v = np.asarray(nav0, float)
        if v.shape != (10,):
            raise ValueError(f"nav0: expected the state row [lat, lon, h, vN, vE, vD, q0..q3] (10,), got shape {v.shape}")
        return v
    from .attitude import euler_to_quat

    need = ("lat_deg", "lon_deg", "alt_m", "vn_mps", "ve_mps", "vd_mps", "roll_deg", "pitch_deg", "yaw_deg")
    missing = [k for k in need if k not in nav0]
    if missing:
        raise ValueError(f"nav0: missing {', '.join(missing)}")
    q = euler_to_quat(math.radians(nav0["roll_deg"]), math.radians(nav0["pitch_deg"]), math.radians(nav0["yaw_deg"]))
    return np.concatenate([[math.radians(nav0["lat_deg"]), math.radians(nav0["lon_deg"]), nav0["alt_m"],
                            nav0["vn_mps"], nav0["ve_mps"], nav0["vd_mps"]], np.asarray(q, float)])
