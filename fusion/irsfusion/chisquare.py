"""Chi-square bands of a filter's consistency statistics (NEES, NIS): the band of the mean of m
chi-square values and the per-epoch band (Bar-Shalom, Li & Kirubarajan 2001, Sec. 5.4.2). NumPy
only, so that a report process imports neither numba (irsfusion.evaluation's error models) nor,
for the bands a report draws, scipy.special (issue 26); irsfusion.evaluation re-exports them."""

from __future__ import annotations

import numpy as np

from .state import N_NAV_ERR  # 9 navigation error states: position, velocity, attitude

__all__ = ["chi2_mean_band", "nees_bounds", "nees_epoch_band", "nees_in_epoch_band"]

# scipy.special.gammaincinv(a, q) at the (a, q) of a report's per-epoch bands: a = k/2 for k = 1..12
# degrees of freedom, q = 0.025 and 0.975 as written and as (1 -+ 0.95)/2 computes them, the values
# scipy returns (written with repr: the same floats; tests/test_report_speed.py compares them with
# scipy's), so that a report's NEES and NIS bands need no scipy.special import (about 0.3 s of CPU
# of a report process's start; issue 26). Every other (a, q) is scipy's own call.
_GAMMAINCINV = {
    (0.5, 0.025): 0.0004910345585876278, (0.5, 0.975): 2.511943093657444,
    (0.5, 0.025000000000000022): 0.0004910345585876292, (1.0, 0.025): 0.025317807984289876,
    (1.0, 0.975): 3.6888794541139354, (1.0, 0.025000000000000022): 0.025317807984289897,
    (1.5, 0.025): 0.10789764131194893, (1.5, 0.975): 4.674201802248074,
    (1.5, 0.025000000000000022): 0.10789764131194898, (2.0, 0.025): 0.24220927854396496,
    (2.0, 0.975): 5.571643390938898, (2.0, 0.025000000000000022): 0.24220927854396507,
    (2.5, 0.025): 0.41560580674333125, (2.5, 0.975): 6.4162509970150134,
    (2.5, 0.025000000000000022): 0.4156058067433315, (3.0, 0.025): 0.6186721228956014,
    (3.0, 0.975): 7.22468766772396, (3.0, 0.025000000000000022): 0.6186721228956015,
    (3.5, 0.025): 0.8449345903386775, (3.5, 0.975): 8.006382137314663,
    (3.5, 0.025000000000000022): 0.8449345903386777, (4.0, 0.025): 1.0898653736263249,
    (4.0, 0.975): 8.767273069742323, (4.0, 0.025000000000000022): 1.089865373626325,
    (4.5, 0.025): 1.3501947499901792, (4.5, 0.975): 9.511383899320816,
    (4.5, 0.025000000000000022): 1.3501947499901792, (5.0, 0.025): 1.6234863901184207,
    (5.0, 0.975): 10.241588675403694, (5.0, 0.025000000000000022): 1.623486390118421,
    (5.5, 0.025): 1.9078741261180496, (5.5, 0.975): 10.9600246305106,
    (5.5, 0.025000000000000022): 1.90787412611805, (6.0, 0.025): 2.2018942534908508,
    (6.0, 0.975): 11.66833207932267, (6.0, 0.025000000000000022): 2.201894253490851,
}


def _gammaincinv(a: float, q: float) -> float:
    """The inverse of the regularized lower incomplete gamma function P(a, x) in x
    (scipy.special.gammaincinv), from :data:`_GAMMAINCINV` where it holds (a, q)."""
    v = _GAMMAINCINV.get((a, q))
    if v is None:
        from scipy.special import gammaincinv

        v = gammaincinv(a, q)
    return v


def chi2_mean_band(dof_sum: float, m: float, q_lo: float = 0.025, q_hi: float = 0.975) -> tuple[float, float]:
    """The band (quantiles ``q_lo``, ``q_hi``) of the mean of ``m`` chi-square values with
    ``dof_sum`` degrees of freedom in all: chi2.ppf(q, dof_sum) / m (Bar-Shalom, Li & Kirubarajan
    2001, Sec. 5.4.2), chi2.ppf(q, k) = 2 gammaincinv(k/2, q) (scipy.stats' own form, without
    importing scipy.stats; :func:`_gammaincinv`); ``dof_sum`` and ``m`` may be non-integer (an
    effective count)."""
    return float(2.0 * _gammaincinv(dof_sum / 2, q_lo) / m), float(2.0 * _gammaincinv(dof_sum / 2, q_hi) / m)


def nees_bounds(dof: int, m: int) -> list[float]:
    """95 % two-sided band of the mean of m chi-square(dof) values (:func:`chi2_mean_band` with
    dof m degrees of freedom); [] when m = 0."""
    if m == 0:
        return []
    return list(chi2_mean_band(dof * m, m))


def nees_epoch_band(dof: int, p: float = 0.95) -> tuple[float, float]:
    """The two-sided per-epoch band of probability ``p`` of a chi-square(dof) NEES (Bar-Shalom,
    Li & Kirubarajan 2001, Sec. 5.4.2: a consistent filter's NEES at one epoch is chi2(dof))."""
    return chi2_mean_band(dof, 1, (1 - p) / 2, (1 + p) / 2)


def nees_in_epoch_band(nees, dof: int = N_NAV_ERR, p: float = 0.95) -> dict | None:
    """A NEES series against its per-epoch band (:func:`nees_epoch_band`): ``n`` and the fractions
    ``inside``, ``above``, ``below``, with the ``band`` and ``dof``; None without a finite epoch.
    Descriptive for one run (its epochs are time-correlated); the test is the Monte Carlo ANEES."""
    x = np.asarray(nees, float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return None
    lo, hi = nees_epoch_band(dof, p)
    return {"n": int(x.size), "inside": float(np.mean((x >= lo) & (x <= hi))), "above": float(np.mean(x > hi)),
            "below": float(np.mean(x < lo)), "band": (lo, hi), "dof": int(dof)}
