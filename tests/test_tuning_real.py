"""The tuner on correlated innovations (issue 23: "a term it cannot identify with confidence from
the log is not claimed and keeps the prior"; "on the shared rtkexplorer drive ... accuracy not
worse than today's README table").

NIS matching makes a white R match the innovations' variance; that R is the receiver's white
noise only when the innovations are white (Mehra 1970). With lag-1 autocorrelation rho the log
bounds the white sigma only between the matched value and sqrt((1 + rho) / (1 - rho)) times it
(the equivalent sample size, von Storch & Zwiers 1999 Sec. 6.6.8): claimed only when that factor
is within the claim tolerance 1.5 (rho <= 5 / 13), per axis.
"""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from _repo import shared_folder


def _res(rho, n=4000, seed=3):
    """A run whose gps_pos / gps_vel innovations are AR(1) of lag-1 autocorrelation ``rho`` on every
    axis (unit innovation sigma, 4 Hz)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.25
    rows = []
    for sensor, cols in (("gps_pos", ("north_m", "east_m", "down_m")), ("gps_vel", ("vn_mps", "ve_mps", "vd_mps"))):
        x = np.zeros((n, 3))
        e = rng.standard_normal((n, 3)) * math.sqrt(1 - rho * rho)
        x[0] = rng.standard_normal(3)
        for k in range(1, n):
            x[k] = rho * x[k - 1] + e[k]
        d = {"sensor": sensor, "t_s": t}
        d.update({f"innov_{c}": x[:, j] for j, c in enumerate(cols)})
        d.update({f"sd_innov_{c}": np.ones(n) for c in cols})
        rows.append(pd.DataFrame(d))
    return SimpleNamespace(frames={"innovations": pd.concat(rows, ignore_index=True)})


def test_claim_threshold_is_the_claim_factor():
    """The threshold rho* = (F^2 - 1) / (F^2 + 1) gives sqrt((1 + rho*) / (1 - rho*)) = F exactly."""
    from irsfusion.tuning import CLAIM_FACTOR, MAX_RHO_CLAIM

    assert CLAIM_FACTOR == 1.5 and abs(MAX_RHO_CLAIM - 5 / 13) < 1e-15
    assert abs(math.sqrt((1 + MAX_RHO_CLAIM) / (1 - MAX_RHO_CLAIM)) - CLAIM_FACTOR) < 1e-12


@pytest.mark.parametrize("rho,claimed", [(0.0, True), (0.2, True), (0.6, False), (0.95, False)])
def test_white_sigma_claimed_only_on_white_innovations(rho, claimed):
    """GIVEN matched innovations of lag-1 autocorrelation rho (4000 epochs: the sample rho's sd is
    about (1 - rho^2) / sqrt(n) < 0.016, far from the threshold 0.385 for these rho) WHEN the claim
    rule runs THEN white ones keep the matched sigmas; correlated ones get the run file's value
    back, the reason naming the factor sqrt((1 + rho) / (1 - rho)); with decorrelate the value
    asked for stays written, not claimed."""
    from irsfusion.sensors.gps import GpsSpec
    from irsfusion.tuning import _white_claims

    g0 = GpsSpec(rate_hz=4.0, sigma_h_m=0.1, sigma_v_m=0.2, gm_sigma_h_m=0.0, gm_sigma_v_m=0.0, gm_tau_s=0.0,
                 velocity=True, sigma_vel_mps=0.2)
    matched = dataclasses.replace(g0, sigma_h_m=0.42, sigma_v_m=0.016, sigma_vel_mps=0.048)
    ks = {"sigma_h_m": 1.0, "sigma_v_m": 1.0, "sigma_vel_mps": 1.0}
    spec, why = _white_claims(_res(rho), g0, matched, ks, decorrelate=False)
    keys = ("sigma_h_m", "sigma_v_m", "sigma_vel_mps")
    if claimed:
        assert why == {} and spec == matched
        return
    assert set(why) == set(keys)
    assert all(getattr(spec, k) == getattr(g0, k) for k in keys)
    f = math.sqrt((1 + rho) / (1 - rho))
    for k in keys:  # the factor printed to 3 digits: within the sample rho's scatter of the true one
        got = float(why[k].split("bounded only to a factor ")[1].split(" ")[0])
        assert abs(got / f - 1) < 0.15 and "run file's value kept" in why[k], why[k]
    spec_d, why_d = _white_claims(_res(rho), g0, matched, ks, decorrelate=True)
    assert spec_d == matched and set(why_d) == set(keys) and all("--decorrelate" in w for w in why_d.values())
    # a key not matched (held fixed in the run) is not judged
    _, why_f = _white_claims(_res(rho), g0, matched, {"sigma_vel_mps": 1.0}, decorrelate=False)
    assert set(why_f) == {"sigma_vel_mps"}


def test_triad_value_not_claimed_when_the_axes_disagree():
    """GIVEN white-noise terms read on the three gyro axes (SI, rad/sqrt(s)) WHEN the spec's one
    value per triad is chosen THEN it is the largest axis when the axes agree within the claim
    factor 1.5, and the run file's value (not claimed, the axes named) when they do not (the drive:
    3.03 / 1.95 / 0.536 deg/sqrt(h), a factor 5.65)."""
    from irsfusion.allan import NoiseTerm
    from irsfusion.sensors.imu import ImuSpec
    from irsfusion.units import DEG_RT_H

    spec = dataclasses.replace(ImuSpec(), gyro_arw_deg_rt_h=2.4)
    for vals, claimed in (((3.03, 2.9, 2.2), True), ((3.03, 1.95, 0.536), False)):
        terms = [("gyro", ax, NoiseTerm("white", v * DEG_RT_H, 0.05 * v * DEG_RT_H, 1.0)) for ax, v in zip("xyz", vals)]
        from irsfusion.tuning import tuned_imu_spec

        new, table = tuned_imu_spec(spec, terms, [1000], 0.01, np.random.default_rng(0))
        row = table[(table.axis == "xyz") & (table.key == "gyro_arw_deg_rt_h")].iloc[0]
        if claimed:
            assert row.identified and abs(new.gyro_arw_deg_rt_h - 3.03) < 1e-9
        else:
            assert not row.identified and new.gyro_arw_deg_rt_h == 2.4 and "axes disagree" in row.reason
            assert "5.65" in row.reason, row.reason


def test_pseudo_claim_uses_the_nis_spread_when_heavier_than_chi_square():
    """GIVEN 353 ZUPT updates, 42 independent: chi-square(3)'s relative sd of the mean is
    sqrt(2 / (3 x 42)) = 0.126 (claimed), but when a few gated updates dominate (the NIS values'
    coefficient of variation 3.95, the drive's) the standard error of the mean is 3.95 / sqrt(42) =
    0.61: not claimed. Chi-square-like NIS (cv = sqrt(2/3)) give the chi-square figure back."""
    from irsfusion.tuning import pseudo_claimed

    st = {"n": 353, "n_eff": 42.0}
    ok, rel = pseudo_claimed(st)
    assert ok and abs(rel - math.sqrt(2 / 126)) < 1e-12
    ok, rel = pseudo_claimed({**st, "cv": math.sqrt(2 / 3)})
    assert ok and abs(rel - math.sqrt(2 / 126)) < 1e-12
    ok, rel = pseudo_claimed({**st, "cv": 3.95})
    assert not ok and abs(rel - 3.95 / math.sqrt(42)) < 1e-12


DRIVE = shared_folder() / "data" / "rtkexplorer_drive0708"


@pytest.mark.skipif(not (DRIVE / "imu.csv").is_file(),
                    reason=f"real log not present: {DRIVE} (set IRSFUSION_SHARED to the shared/ folder)")
def test_real_drive_tune_claims_only_what_the_log_identifies(tmp_path):
    """GIVEN the shared rtkexplorer drive (RTK fixes at 4 Hz, 56 s still, engine on) WHEN tuned
    THEN no term is claimed and each keeps the run file's value, for the reason the log gives: the
    GPS white sigmas' matched innovations are time-correlated (lag-1 autocorrelation measured
    0.82-0.998 per axis, against 5 / 13); the receiver's Gauss-Markov error is not found (the
    structure function of the velocity-aided run has none on the horizontal axes); the gyro ARW's axes disagree (3.03 / 1.95 / 0.536
    deg/sqrt(h)); the ZUPT / ZARU mean NIS is decided by a few gated updates (the NIS values'
    coefficient of variation 3.95 / 2.95); the tuned run is therefore the run file's (the same NIS
    and accuracy: not worse, as the table says), where before the tuner wrote a white R that made
    the ZUPT-only outages 9.56 m RMS against 7.41 m."""
    from irsfusion.tuning import tune

    from _repo import repo_root

    res = tune(repo_root() / "examples" / "rtkexplorer_drive0708.toml")
    gt = res.tables["gps_terms"].set_index("term")
    for k in ("sigma_h_m", "sigma_v_m", "sigma_vel_mps"):
        assert not gt.loc[k, "identified"] and gt.loc[k, "after"] == gt.loc[k, "before"], gt.loc[k]
        assert "time-correlated" in gt.loc[k, "reason"]
    for k in ("gm_sigma_h_m", "gm_sigma_v_m", "gm_tau_s"):  # no receiver Gauss-Markov part found: the run file's zeros
        assert not gt.loc[k, "identified"] and gt.loc[k, "after"] == gt.loc[k, "before"] == 0.0, gt.loc[k]
        assert "no Gauss-Markov part on both horizontal axes" in gt.loc[k, "reason"]
    it = res.tables["imu_terms"]
    arw = it[(it.axis == "xyz") & (it.key == "gyro_arw_deg_rt_h")].iloc[0]
    assert not arw.identified and "axes disagree" in arw.reason and res.imu_spec.gyro_arw_deg_rt_h == 2.4
    zt = res.tables["zupt_terms"].set_index("sensor")
    assert not zt.identified.astype(bool).any() and (zt.after == zt.before).all(), zt
    tb = res.table.set_index(["run", "quantity", "sensor"]).value
    for q in ("nis_mean", "horizontal_rms_m", "vertical_rms_m"):
        assert np.allclose(tb.xs("after").xs(q).sort_index(), tb.xs("before").xs(q).sort_index(), rtol=0, atol=0), q
    acc = res.table[(res.table.run == "after") & res.table.quantity.str.endswith("_rms_m")]
    assert len(acc) == 2 and (acc.after_not_worse == 1).all(), acc
