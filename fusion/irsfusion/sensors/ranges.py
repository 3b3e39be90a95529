"""Physical plausibility ranges of every sensor-spec key and of the filter's initial sigmas.

A spec value outside its range is not a sensor that exists: a unit slip (deg/s for deg/h, m for
mm), a typo (1e30 for 1e3), or a value under which a model leaves its domain (a Gauss-Markov
correlation time below the IMU interval is white noise; an initial attitude sigma of 1e6 deg is
outside the small-angle error model). It is refused when the spec (or the scenario's [filter]) is
loaded, naming the file, the key, the value and the range; the ranges, with the datasheet or
textbook each comes from, are listed in docs/spec-ranges.md (a test keeps that table and this
module the same).

Each :class:`Range` bounds the magnitude ``|value|`` (per element for a 3-vector); ``lo`` applies
to non-zero values only: zero means "the term is absent" (an ideal IMU is all zeros).
The ceilings are 30x or more above the worst bundled or example device (models/consumer.toml,
models/automotive.toml, examples/rtkexplorer_imu.toml: gyro bias 720 deg/h, ARW 2.4 deg/sqrt(h),
accelerometer bias 20400 ug, scale factor 10000 ppm, misalignment 5000 urad), so that no real
datasheet is refused.
"""

from __future__ import annotations

import dataclasses
import math


@dataclasses.dataclass(frozen=True)
class Range:
    hi: float  # |value| <= hi
    why: str  # what the ceiling is, and its source
    lo: float = 0.0  # a non-zero |value| >= lo (0: no floor)
    lo_why: str = ""


# a correlation time: zero (with a zero sigma: no such process), else 0.1 s .. 1e7 s
_TAU = dict(hi=1e7, why="1e7 s = 116 days: longer than any run, a constant (Brown & Hwang 2012 Sec. 2.9)",
            lo=0.1, lo_why="a Gauss-Markov process correlated over less than 0.1 s (10 samples at 100 Hz) is "
                           "white noise, not a bias drift (IEEE Std 952-1997 Annex C: bias instability shows at "
                           "10-1000 s cluster times); give it as angle/velocity random walk")

IMU = {
    "gyro_bias_fixed_dph": Range(3.6e5, "100 deg/s (500x the consumer MEMS 720 deg/h; thesis Tab. II.2)"),
    "gyro_bias_sigma_dph": Range(3.6e5, "100 deg/s (500x the consumer MEMS 720 deg/h; thesis Tab. II.2)"),
    "gyro_bias_gm_sigma_dph": Range(3.6e5, "100 deg/s (thesis Tab. II.2)"),
    "gyro_bias_gm_tau_s": Range(**_TAU),
    "gyro_bias_rw_dph_rt_h": Range(3.6e5, "100 deg/s per sqrt(h) (IEEE Std 952-1997 rate random walk)"),
    "gyro_scale_fixed_ppm": Range(1e5, "10 % (consumer MEMS 3 % tolerance, MPU-6050 datasheet)"),
    "gyro_scale_ppm": Range(1e5, "10 % (consumer MEMS 3 % tolerance, MPU-6050 datasheet)"),
    "gyro_scale_asym_ppm": Range(1e5, "10 % (Titterton & Weston 2004 Ch. 8)"),
    "gyro_scale_instab_ppm": Range(1e5, "10 % (Titterton & Weston 2004 Ch. 8)"),
    "gyro_scale_instab_tau_s": Range(**_TAU),
    "gyro_nonlin_ppm_per_dps": Range(1e5, "10 % per deg/s (Titterton & Weston 2004 Ch. 8)"),
    "gyro_misalign_urad": Range(1e5, "0.1 rad = 5.7 deg (consumer cross-axis 2 %, MPU-6050 datasheet)"),
    "gyro_dead_zone_dps": Range(1.0, "1 deg/s: 10x the lock-in rate of an undithered ring-laser gyro, the largest "
                                     "dead zone of an inertial gyro (Titterton & Weston 2004 Sec. 6.2); above it a "
                                     "vehicle's turns are not sensed"),
    "gyro_quant_rad": Range(1e-3, "1 mrad per LSB: 100x a 16-bit MEMS at 2000 deg/s and 100 Hz (1.1e-5 rad)"),
    "gyro_arw_deg_rt_h": Range(600.0, "1 deg/sqrt(s) (250x the rtkexplorer MEMS 2.4 deg/sqrt(h); IEEE Std 952-1997)"),
    "accel_bias_fixed_ug": Range(1e6, "1 g (50x the rtkexplorer MEMS 20400 ug; thesis Tab. II.2)"),
    "accel_bias_sigma_ug": Range(1e6, "1 g (50x the rtkexplorer MEMS 20400 ug; thesis Tab. II.2)"),
    "accel_bias_gm_sigma_ug": Range(1e6, "1 g (thesis Tab. II.2)"),
    "accel_bias_gm_tau_s": Range(**_TAU),
    "accel_bias_rw_ug_rt_h": Range(1e6, "1 g per sqrt(h) (IEEE Std 1293-1998)"),
    "accel_scale_fixed_ppm": Range(1e5, "10 % (consumer MEMS 3 %, MPU-6050 datasheet)"),
    "accel_scale_ppm": Range(1e5, "10 % (consumer MEMS 3 %, MPU-6050 datasheet)"),
    "accel_scale_asym_ppm": Range(1e5, "10 % (Titterton & Weston 2004 Ch. 8)"),
    "accel_scale_instab_ppm": Range(1e5, "10 % (Titterton & Weston 2004 Ch. 8)"),
    "accel_scale_instab_tau_s": Range(**_TAU),
    "accel_nonlin_ug_per_g2": Range(1e6, "1 g per g^2 (IEEE Std 1293-1998)"),
    "accel_misalign_urad": Range(1e5, "0.1 rad = 5.7 deg (consumer cross-axis 2 %, MPU-6050 datasheet)"),
    "accel_dead_zone_ug": Range(1e4, "10 mg: 100x the threshold of a navigation accelerometer and 4x the consumer "
                                     "bias (thesis Sec. II.7.1.5, Tab. II.2)"),
    "accel_quant_mps": Range(1e-2, "0.01 m/s per LSB (1 m/s^2 at 100 Hz): 200x a 16-bit MEMS at 16 g and 100 Hz "
                                   "(4.8e-5 m/s)"),
    "accel_vrw_mps_rt_h": Range(600.0, "10 m/s per sqrt(s) (1000x the rtkexplorer MEMS 0.6 m/s/sqrt(h); IEEE Std 1293-1998)"),
}

GPS = {
    "rate_hz": Range(100.0, "100 Hz: the fastest GNSS receiver output (u-blox ZED-F9P 25 Hz, high-rate receivers "
                            "100 Hz)"),
    "sigma_h_m": Range(1e3, "1 km: 100x the GPS SPS 95 % bound of 9 m (SPS Performance Standard 2020 Sec. 3.8); "
                            "a worse fix is no fix"),
    "sigma_v_m": Range(1e3, "1 km: 60x the GPS SPS 95 % vertical bound of 15 m (SPS PS 2020 Sec. 3.8)"),
    "gm_sigma_h_m": Range(1e3, "1 km (SPS PS 2020 Sec. 3.8)"),
    "gm_sigma_v_m": Range(1e3, "1 km (SPS PS 2020 Sec. 3.8)"),
    "gm_tau_s": Range(**_TAU),
    "sigma_vel_mps": Range(100.0, "100 m/s: 1000x the SPS Doppler velocity sigma of ~0.1 m/s (Groves 2013 Sec. 9.4)"),
}

BARO = {
    "rate_hz": Range(1000.0, "1 kHz: above any altimeter's output rate (BMP388 datasheet: 200 Hz)"),
    "sigma_m": Range(1e3, "1 km: 13x the RVSM altimetry system error limit of 245 ft (ICAO Doc 9574, FAA AC 91-85B)"),
    "bias_m": Range(5e3, "5 km: 3x the pressure-altitude error of the +-200 hPa weather offset limit (ICAO Doc 7488 ISA)"),
    "bias_sigma_m": Range(5e3, "5 km (ICAO Doc 7488 ISA, as bias_m)"),
    "gm_sigma_m": Range(1e3, "1 km (ICAO Doc 9574)"),
    "gm_tau_s": Range(**_TAU),
    "scale_ppm": Range(1e5, "10 %: the ISA altitude scale error of a 30 K temperature deviation (ICAO Doc 7488; "
                            "T/T0 = 30/288)"),
    "qnh_offset_hpa": Range(200.0, "+-200 hPa: beyond the recorded sea-level pressure extremes 870..1084 hPa"),
    "temp_offset_k": Range(100.0, "+-100 K: beyond the recorded surface temperature extremes"),
}

FILTER = {
    "init_pos_sd_m": Range(1e4, "10 km: the flat-earth position error model (Groves 2013 Ch. 14) neglects "
                                "dN^2 / 2R = 8 m there; a start known worse than that is no initialization"),
    "init_vel_sd_mps": Range(100.0, "100 m/s: a velocity unknown by more than an airliner's approach speed is "
                                    "no initialization"),
    "init_att_sd_deg": Range(30.0, "30 deg: the small-angle error-state models (psi/phi, Groves 2013 Ch. 14; "
                                   "sin 30 deg = 0.955 x 30 deg in rad) hold within 5 % up to there"),
    "gps_lever_arm_sd_m": Range(100.0, "100 m, the lever-arm length limit of checks.check_lever_arm"),
}

TABLES = {"imu": IMU, "gps": GPS, "baro": BARO, "filter": FILTER}


def check_ranges(obj, table: dict, what: str) -> None:
    """Raise ValueError naming the first key of ``obj`` (a spec or filter dataclass) whose value
    is outside its :class:`Range` in ``table``; non-finite values are left to the callers' own
    checks (they say "must be finite")."""
    for name, r in table.items():
        v = getattr(obj, name, None)
        if v is None or isinstance(v, (bool, str)):
            continue
        vals = v if isinstance(v, tuple) else (v,)
        shown = list(v) if isinstance(v, tuple) else v
        for x in vals:
            if not math.isfinite(x):
                continue
            if abs(x) > r.hi:
                raise ValueError(f"{name}: {shown!r} is above {r.hi:g} in magnitude ({r.why}): not a physical {what}, "
                                 "check the unit")
            if 0.0 < abs(x) < r.lo:
                raise ValueError(f"{name}: {shown!r} is below {r.lo:g} ({r.lo_why}); 0 if the term is absent")


def markdown() -> str:
    """The ranges as the Markdown tables of docs/spec-ranges.md (below its introduction)."""
    out = []
    for kind, table in TABLES.items():
        out += [f"### [{kind}]", "", "| key | range | why (source) |", "|---|---|---|"]
        for name, r in table.items():
            rng = f"0 or {r.lo:g} .. {r.hi:g}" if r.lo > 0 else f"magnitude <= {r.hi:g}"
            why = r.why + (f"; floor: {r.lo_why}" if r.lo > 0 else "")
            out.append(f"| `{name}` | {rng} | {why} |")
        out.append("")
    return "\n".join(out)
