"""The innovation table of a chunk (navigator._innovation_table): its sensor column built from
the names' codes through pyarrow equals the object-array column pandas builds itself (the
table before that change), on a table of all three sources (Python epochs, compiled GPS
epochs, compiled baro fixes) with ties in time across sensors."""

import numpy as np
import pandas as pd

from irsfusion import navigator
from irsfusion.measurements import stacked


def _sources():
    rng = np.random.default_rng(7)
    m = 50
    t_gps = np.repeat(np.arange(m, dtype=float), 2)  # position and velocity at the same time: sensor order decides
    gr = np.column_stack([t_gps, np.tile([0.0, 1.0], m), rng.random(2 * m),
                          np.where(rng.random(2 * m) < 0.9, stacked.ACCEPTED, stacked.ACCEPTED + 1),
                          rng.normal(size=(2 * m, 6))])
    t_baro = np.arange(0.0, m, 0.1)  # every 10th at a GPS time
    b_rec = np.column_stack([rng.random(len(t_baro)), (rng.random(len(t_baro)) < 0.95).astype(float),
                             rng.normal(size=(len(t_baro), 2))])
    innov = [(float(t), "zupt", 3, 0.5, True, 0.1, 0.2, 0.3, 1.0, 1.0, 1.0) for t in (3.0, 7.5, 20.0)]
    innov += [(float(t), "odometer", 1, 0.2, False, 0.1, np.nan, np.nan, 1.0, np.nan, np.nan) for t in (3.0, 9.0)]
    return innov, gr, "gps_pos", t_baro, "baro", 1, b_rec


def _object_column(names, codes):
    return np.asarray(names, object)[codes]


def test_sensor_column_equals_pandas_conversion(monkeypatch):
    src = _sources()
    new = navigator._innovation_table(*src)
    monkeypatch.setattr(navigator, "_sensor_column", _object_column)
    old = navigator._innovation_table(*src)
    assert len(new) == 3 + 2 + 100 + 500
    assert new.equals(old) and new.dtypes.equals(old.dtypes)
    assert new.to_csv(index=False) == old.to_csv(index=False)
    # sorted by time, then sensor name; each row's sensor is its source's
    key = list(zip(new["t_s"], new["sensor"]))
    assert key == sorted(key)
    assert (new.loc[new["sensor"] == "baro", "dim"] == 1).all()
    assert set(new["sensor"]) == {"baro", "gps_pos", "gps_vel", "odometer", "zupt"}


def test_sensor_column_dtype_is_pandas_default():
    col = navigator._sensor_column(["a", "b"], np.array([1, 0, 1]))
    ref = pd.Series(np.array(["b", "a", "b"], object))
    assert pd.Series(col).equals(ref)
    assert navigator._sensor_column(["a"], np.zeros(0, np.int64)).shape == (0,)
