"""The tuner's GPS Gauss-Markov error: identified from the innovations' structure function, claimed
only when its parametric bootstrap bounds it (issue 23: "claims it only when identified (its
bootstrap/CI within the claim factor 1.5, as the tuner's other terms)").

The structure function of white plus first-order Gauss-Markov error, D(m) = 2 sigma_w^2 +
2 sigma_gm^2 (1 - exp(-m dt / tau)) (Brown & Hwang 4th ed. Sec. 2.9), plus the velocity-aided INS
drift, is fitted per axis (:func:`irsfusion.tuning.gm_structure_fit`); the bootstrap redraws the
fitted model at the log's epochs and refits it (:func:`irsfusion.tuning.gps_gm_bootstrap`). A term
is claimed when the sd of the log of its estimate is at most 0.2 (the factor 1.5 is then 2 sigma,
as the IMU's Gauss-Markov terms). The end-to-end case (examples/make_tune_log.py: the 10x wrong
prior, sigma_h 1.5 m, sigma_v 2.5 m, tau 30 s recovered within 1.5 and claimed) is
tests/test_tuning.py::test_claimed_terms_are_within_a_factor_of_the_truth.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

# the tune log's receiver error (examples/make_tune_log.py, gps_true.toml): white 1 / 2 m, Gauss-Markov
# 1.5 / 2.5 m with tau 30 s, at 1 Hz; plus a small random-walk INS drift of the velocity-aided run
FITS = [(1.0, 1.5, 30.0, (1e-4, 0.0)), (1.0, 1.5, 30.0, (1e-4, 0.0)), (2.0, 2.5, 30.0, (1e-3, 0.0))]
TRUE = {"gm_sigma_h_m": 1.5, "gm_sigma_v_m": 2.5, "gm_tau_s": 30.0}


def _logs(n, count, rng):
    from irsfusion.tuning import _axis_fits, _combine, synthetic_innovations

    t = np.arange(n) * 1.0
    est = []
    for _ in range(count):
        nu = np.column_stack([synthetic_innovations(t, 1.0, f, rng) for f in FITS])
        est.append(_combine(_axis_fits(t, nu, 1.0))[2:])
    return t, np.array(est)


def test_synthetic_innovations_have_the_model_structure_function():
    """GIVEN a long series (2e5 epochs at 1 Hz) of white 1 m plus Gauss-Markov 1.5 m / 30 s WHEN its
    structure function is taken THEN D(m) = 2 sigma_w^2 + 2 sigma_gm^2 (1 - e^(-m / tau)) within 3 %
    at lags 1, 10, 30, 100 s (the relative sd of D from 2e5 pairs correlated over ~tau is below 1 %)."""
    from irsfusion.tuning import structure_function, synthetic_innovations

    t = np.arange(200_000) * 1.0
    x = synthetic_innovations(t, 1.0, (1.0, 1.5, 30.0, (0.0, 0.0)), np.random.default_rng(4))
    d, _ = structure_function(x, t, 1.0, 100)
    for m in (1, 10, 30, 100):
        want = 2.0 + 2.0 * 1.5**2 * (1.0 - math.exp(-m / 30.0))
        assert d[m - 1] == pytest.approx(want, rel=0.03), m


def test_bootstrap_sd_is_the_spread_of_independent_logs():
    """GIVEN 24 independent 3945-s logs of the tune log's receiver error WHEN each is fitted THEN the
    estimates are within the claim factor of the truth (median), and the bootstrap's sd of ln of one
    log's estimate is within a factor 1.5 of the spread of the 24 (measured 0.052 / 0.060 / 0.129
    against 0.041 / 0.060 / 0.122 for sigma_h / sigma_v / tau; an sd from 16 or 24 draws scatters
    by 15-18 %), all below the claim limit 0.2: the three terms are claimed."""
    from irsfusion.tuning import MAX_REL_SD_CLAIM, _axis_fits, gps_gm_bootstrap

    rng = np.random.default_rng(11)
    t, est = _logs(3945, 24, rng)
    assert (est[:, 2] > 0).all()
    mc = np.std(np.log(est), axis=0, ddof=1)
    from irsfusion.tuning import synthetic_innovations

    nu = np.column_stack([synthetic_innovations(t, 1.0, f, rng) for f in FITS])
    boot = gps_gm_bootstrap(t, 1.0, _axis_fits(t, nu, 1.0), np.random.default_rng(3))
    for j, key in enumerate(TRUE):
        assert 1 / 1.5 < np.median(est[:, j]) / TRUE[key] < 1.5, key
        assert 1 / 1.5 < boot[key] / mc[j] < 1.5, (key, boot[key], mc[j])
        assert boot[key] <= MAX_REL_SD_CLAIM
    assert boot["found"] == 16


def test_short_log_is_not_claimed():
    """GIVEN 1500-s logs of the same error WHEN fitted THEN the spread of the correlation time is
    above the claim limit (measured sd of ln tau 0.22 over 24 logs; the median 22 s against 30 s)
    and the bootstrap of one such log says so: the term is not claimed."""
    from irsfusion.tuning import MAX_REL_SD_CLAIM, _axis_fits, gps_gm_bootstrap, synthetic_innovations

    rng = np.random.default_rng(11)
    t, est = _logs(1500, 24, rng)
    ok = est[:, 2] > 0
    assert np.std(np.log(est[ok, 2]), ddof=1) > MAX_REL_SD_CLAIM
    nu = np.column_stack([synthetic_innovations(t, 1.0, f, rng) for f in FITS])
    boot = gps_gm_bootstrap(t, 1.0, _axis_fits(t, nu, 1.0), np.random.default_rng(3))
    assert not boot["gm_tau_s"] <= MAX_REL_SD_CLAIM


def test_gm_claim_rule_keeps_the_prior_when_not_identified():
    """GIVEN a Gauss-Markov part found by the structure function and its bootstrap sds WHEN the claim
    rule runs THEN: all within 0.2, the found values written, no reason; the tau (or the horizontal
    sigma) above it, the run file's three values kept and each key says why; the vertical sigma
    alone above it, the run file's vertical value kept, the horizontal part claimed."""
    from irsfusion.sensors.gps import GpsSpec
    from irsfusion.tuning import _gm_claims

    g0 = GpsSpec(rate_hz=1.0, sigma_h_m=10.0, sigma_v_m=20.0, gm_sigma_h_m=15.0, gm_sigma_v_m=25.0, gm_tau_s=3.0,
                 velocity=True, sigma_vel_mps=0.5)
    sd = {"gm_sigma_h_m": 0.05, "gm_sigma_v_m": 0.06, "gm_tau_s": 0.13, "found": 16}
    assert _gm_claims(g0, 1.5, 2.4, 29.0, sd)[:4] == (1.5, 2.4, 29.0, {})
    h, v, tau, why, _ = _gm_claims(g0, 1.5, 2.4, 29.0, {**sd, "gm_tau_s": 0.35, "found": 12})
    assert (h, v, tau) == (15.0, 25.0, 3.0) and set(why) == set(TRUE)
    assert all("gm_tau_s 0.35 > 0.2" in w and "12 of 16" in w and "run file's values kept" in w for w in why.values())
    h, v, tau, why, _ = _gm_claims(g0, 1.5, 2.4, 29.0, {**sd, "gm_sigma_v_m": math.inf})
    assert (h, v, tau) == (1.5, 25.0, 29.0) and set(why) == {"gm_sigma_v_m"}
