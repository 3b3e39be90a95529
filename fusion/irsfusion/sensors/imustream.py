"""The IMU error model of :mod:`irsfusion.sensors.imu` applied chunk by chunk (streamed runs),
with exactly the numbers of the whole-run :func:`~irsfusion.sensors.imu.corrupt_imu`."""

from __future__ import annotations

import math

import numpy as np

from .imu import ImuErrorDraw, ImuOutput, ImuSpec, _corrupt_both, _term_draws, _triad_params, _TriadSeries, draw_imu_errors

__all__ = ["ImuStream"]


def _skip_normals(rng, count: int, block: int = 1 << 20) -> None:
    """Advance ``rng`` past ``count`` standard normals (drawn and discarded in bounded blocks:
    the ziggurat sampler uses a variable number of raw draws per normal, so drawing is the only
    exact skip)."""
    while count > 0:
        rng.standard_normal(min(count, block))
        count -= block


class ImuStream:
    """:func:`corrupt_imu` of an ``n``-interval run with uniform interval ``dt`` applied chunk by
    chunk (:meth:`corrupt`), giving exactly the numbers of the whole-run call with the same
    ``rng``: the per-run draw is taken first, then the generator is snapshotted at the start of
    each time-series term and advanced past that term's draws for the whole run (about 8 ns a
    normal: 1.5 s for 10 h at 200 Hz), so each term draws its own numbers chunk by chunk."""

    def __init__(self, spec: ImuSpec, rng: np.random.Generator, n: int, dt: float, draw: ImuErrorDraw | None = None):
        spec.validate()
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError("dt must be finite and > 0")
        self.spec, self.dt, self.n, self.done = spec, float(dt), int(n), 0
        self.draw = draw_imu_errors(spec, rng) if draw is None else draw
        sers = []
        for gyro in (True, False):
            gens = {}
            for term, count in _term_draws(_triad_params(spec, gyro), self.n).items():
                g = np.random.Generator(type(rng.bit_generator)())
                g.bit_generator.state = rng.bit_generator.state
                gens[term] = g
                _skip_normals(rng, count)
            sers.append(_TriadSeries(gens))
        self.g_ser, self.a_ser = sers

    def corrupt(self, dtheta, dv) -> ImuOutput:
        """The next chunk of increments (m, 3) each, in order; the chunks must add up to n."""
        dtheta = np.array(dtheta, dtype=float)
        dv = np.array(dv, dtype=float)
        if dtheta.ndim != 2 or dtheta.shape[1] != 3 or dv.shape != dtheta.shape:
            raise ValueError(f"dtheta and dv must both be (m, 3), got {dtheta.shape} and {dv.shape}")
        if self.done + len(dtheta) > self.n:
            raise ValueError(f"chunks exceed the stream's {self.n} intervals")
        self.done += len(dtheta)
        return _corrupt_both(dtheta, dv, self.dt, self.dt, self.spec, self.draw, self.g_ser, self.a_ser)
