"""Baro altitude measurement with its bias state (applied inside the compiled 10-Hz loop).

The baro reads h_baro = h + b + noise, b the baro error (bias, drift and weather together;
:mod:`irsfusion.sensors.baro`); the filter carries the closed-loop residual db of its estimate
b_hat and feeds the bias-corrected reading h_baro - b_hat:
    z = h_ins(t_fix) - (h_baro - b_hat) = -dr_D - db + v,    H = [-1 at POS_D, -1 at BARO]
with the INS height moved back to the fix time along vD (h(t_fix) = h + vD (t_k - t_fix), NED
down positive: h decreases with vD). The compiled loop (:func:`irsfusion.filtercore.propagate`)
takes the sparse row (:meth:`Baro.row`) and R from here.
"""

from __future__ import annotations

import numpy as np

from ..state import ALT, BARO, VD
from .base import Epoch, Measurement, epoch_rows


class Baro(Measurement):
    name = "baro"
    dim = 1
    compiled = True
    blocks = (BARO,)

    def __init__(self, layout, sigma_m: float, rows=None, alt=None, back=None):
        self.layout = layout
        self.sigma_m = float(sigma_m)
        self.rows = np.zeros(0, np.int64) if rows is None else np.asarray(rows, np.int64)
        self.alt = np.zeros(0) if alt is None else np.ascontiguousarray(alt, float)
        self.back = np.zeros(len(self.rows)) if back is None else np.asarray(back, float)

    @classmethod
    def for_chunk(cls, layout, sigma_m, t, baro):
        """The model with the epochs of a baro table (t_s, alt_m) on the chunk's sample times t
        (a fix at or before t[0] precedes the chunk)."""
        if baro is None or not len(baro):
            return cls(layout, sigma_m)
        idx, back, ok = epoch_rows(t, baro["t_s"].to_numpy())
        alt = np.ascontiguousarray(baro["alt_m"].to_numpy()[ok], float)
        keep = idx > 0
        return cls(layout, sigma_m, idx[keep], alt[keep], back[keep])

    @property
    def r(self) -> float:
        return self.sigma_m**2

    def row(self):
        """The sparse H row (idx, val) for the compiled scalar update."""
        return np.array([self.layout.POS.start + 2, self.layout.BARO.start]), np.array([-1.0, -1.0])

    def measure(self, j: int, ep: Epoch):
        nav = ep.nav
        z = np.array([(nav[ALT] + nav[VD] * self.back[j]) - (self.alt[j] - ep.est[self.layout.BARO.start])])
        H = np.zeros((1, self.layout.n))
        idx, val = self.row()
        H[0, idx] = val
        return z, H, np.array([[self.r]])
