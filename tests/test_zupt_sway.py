"""The ZUPT's noise is the vehicle's micro-motion at rest (issue 23: the tune log's hold below its
NEES band).

A ZUPT says "the true velocity is zero to within velocity_sd_mps" (Groves 2013 Sec. 15.3; z =
v_ins - 0, R = sd^2 I). In a simulation whose truth is exactly still the pseudo-measurement is
error-free, and for any R > 0 the filter's velocity is then pessimistic: after an update of an
error-free measurement the posterior error is R / (P- + R) times the prior one while the
posterior variance is P- R / (P- + R), so the velocity NEES goes as 3 R / (P- + R) -> below its
band whatever R (the measured 0.05 of benchmarks/tune_anees.py's hold). A real vehicle at rest
sways (idling engines, wind, loads moving): examples/make_tune_log.py ``sway_mps`` gives the
truth that motion ([vibration] at a constant level, translation only, 3-50 Hz), and with the
ZUPT's sigma equal to the sway's the hold's velocity NEES is inside its band.
"""

from __future__ import annotations

import dataclasses
import importlib.util

import numpy as np
import pandas as pd
import pytest

from _repo import repo_root

SWAY_MPS = 3e-4  # 0.3 mm/s per axis: 0.023 m/s^2 of 3-50 Hz floor vibration (make_tune_log.sway_section)
HOLD_S = 300.0


def _example():
    spec = importlib.util.spec_from_file_location("make_tune_log", repo_root() / "examples" / "make_tune_log.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _hold_nees(tmp_path, sway, zupt_sd):
    """Mean velocity NEES (3 dof) over the hold's GPS epochs and their count: the true IMU and GPS
    specs, the Gauss-Markov bias states (the truth's bias model), ZUPT sigma ``zupt_sd`` and the
    ZARU's residual rate at its floor (the sway has no rotation: the ZARU's R is the ARW part)."""
    from irsfusion import recorded
    from irsfusion.sensors.gps import load_gps_spec
    from irsfusion.sensors.imu import load_imu_spec

    base = tmp_path / f"sway_{sway:g}_sd_{zupt_sd:g}"
    run = _example().make(base, seed=7, hold_s=HOLD_S, sway_mps=sway, zupt_sd_mps=zupt_sd, zaru_sd_dph=1e-3)
    rf = recorded.load_runfile(run)
    rf = dataclasses.replace(rf, imu_spec=load_imu_spec(str(base / "imu_true.toml")),
                             gps_spec=load_gps_spec(str(base / "gps_true.toml")),
                             filter=dataclasses.replace(rf.filter, bias_gm_states=True))
    fh = recorded.run_logs(rf, output_rate_hz=1.0).frames["filter_health"]
    hold = fh[fh.t_s < fh.t_s.min() + HOLD_S]
    return float(hold.nees_vel.mean()), len(hold)


def test_sway_is_the_stated_velocity_rms(tmp_path):
    """The sway section's acceleration RMS 2 pi sqrt(f1 f2) sigma_v gives the truth's velocity
    RMS sigma_v per axis over the hold (a flat acceleration PSD over [f1, f2] integrates to a
    velocity variance a_rms^2 / (4 pi^2 f1 f2)): within 5 % (one realization of 3-50 Hz noise
    over 300 s: thousands of independent velocity samples, its RMS scatters by ~1 %; the
    discrete band of the synthesis grid by less); and without the key no [vibration] at all
    (the logs of the default, still vehicle, as before)."""
    ex = _example()
    run = ex.make(tmp_path / "s", seed=7, hold_s=HOLD_S, sway_mps=SWAY_MPS)
    tr = pd.read_csv(run.parent / "logs" / "truth.csv")
    hold = tr[tr.t_s < tr.t_s.iloc[0] + HOLD_S]
    rms = np.sqrt((hold[["vn_mps", "ve_mps", "vd_mps"]].to_numpy() ** 2).mean(axis=0))
    assert rms == pytest.approx([SWAY_MPS] * 3, rel=0.05)
    still = ex.make(tmp_path / "still", seed=7, hold_s=HOLD_S)
    assert "[vibration]" not in (still.parent / "scenario.toml").read_text()
    assert "[vibration]" in (run.parent / "scenario.toml").read_text()


def test_zupt_consistent_only_when_its_sigma_is_the_sway(tmp_path):
    """GIVEN the tune log's flight with a 5-min hold, the filter given the true specs WHEN the
    truth sways by SWAY_MPS and the ZUPT's sigma is SWAY_MPS THEN the hold's mean velocity NEES
    is inside the 95 % band of the mean of its n chi-square(3) values (measured 2.81, band
    2.73-3.28; the posterior error nearly white at 1 Hz: K = P- / (P- + R) ~ 0.7, the carry-over
    small, and the sway's velocity decorrelates within 0.05 s). The same sigma on the exactly
    still truth: far below the band (measured 0.25: the error-free ZUPT); the sway with the
    tuner's floor 1e-4 m/s (what tune writes when it cannot identify the sigma): far above it
    (measured 25: overconfident by (3e-4 / 1e-4)^2 = 9 per axis)."""
    from irsfusion.evaluation import chi2_mean_band

    matched, n = _hold_nees(tmp_path, SWAY_MPS, SWAY_MPS)
    lo, hi = chi2_mean_band(3 * n, n)
    assert n >= 290 and lo <= matched <= hi, (matched, lo, hi)
    exact, _ = _hold_nees(tmp_path, 0.0, SWAY_MPS)
    assert exact < 0.25 * lo, exact
    floored, _ = _hold_nees(tmp_path, SWAY_MPS, 1e-4)
    assert floored > 4.0 * hi, floored


def test_zupt_mehra_estimate_rule():
    """tune(..., zupt_mehra=True)'s rule (tuning._zupt_mehra): Mehra's R_hat = mean(nu^2) -
    mean(H P- H^T) > 0 gives the sigma sqrt(R_hat) (the swaying log's last matching run: 1.03e-7
    (m/s)^2 -> 3.21e-4 m/s, the sway 3.0e-4) and clears the floor flag; R_hat <= 0 (no R is
    identified: the still truth, the real drive) or a root at or below the floor keeps the ratio
    step's sigma; no ZUPT, nothing."""
    from irsfusion.measurements.zupt import ZuptConfig
    from irsfusion.tuning import MIN_ZUPT_SD_MPS, _zupt_mehra

    zc = ZuptConfig(enabled=True, velocity_sd_mps=1.27e-4)
    floored = {"zupt": True}
    out, note = _zupt_mehra(zc, {"r_hat": 1.03e-7, "k": 0.97}, floored)
    assert out.velocity_sd_mps == pytest.approx(3.209e-4, rel=1e-3) and floored["zupt"] is False and "Mehra" in note
    for r_hat in (-4.1e-6, 0.0, (0.5 * MIN_ZUPT_SD_MPS) ** 2):
        same, note = _zupt_mehra(zc, {"r_hat": r_hat, "k": 1.0}, {})
        assert same == zc and note == ""
    assert _zupt_mehra(None, None, {}) == (None, "")
