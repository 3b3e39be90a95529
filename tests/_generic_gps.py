"""Force the NED filter's GPS epochs onto the generic (Python) path, for the tests that hold the
compiled GPS epoch (measurements/gps.gps_run) equal to it: the GPS models become subclasses,
which the fast path does not take (navigator._ChunkLoop takes ``type(model) is GpsPosition`` only)."""

import dataclasses

from irsfusion import navframe
from irsfusion.measurements import gps as mg


def force_generic_gps(monkeypatch) -> None:
    """Patch ``navframe.parts`` (through ``monkeypatch``) so every chunk's GPS models are subclasses."""

    class Pos(mg.GpsPosition):
        pass

    class Vel(mg.GpsVelocity):
        pass

    def slow_gps(*a, **k):
        p, v = mg.gps_for_chunk(*a, **k)
        p.__class__ = Pos
        if v is not None:
            v.__class__ = Vel
        return p, v

    real_parts = navframe.parts
    monkeypatch.setattr(navframe, "parts", lambda name: dataclasses.replace(real_parts(name), gps_for_chunk=slow_gps))
