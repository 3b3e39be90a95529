"""Write a simulated recorded log whose run file's IMU and GPS specs are 10x wrong, for ``irsfusion tune``.

    python examples/make_tune_log.py OUT_DIR [--seed N] [--hold-s S] [--bias gm|rw] [--tune]

The flight: a ``hold`` of ``--hold-s`` (default 3600 s: the still period the Allan deviation needs
for a 20-s bias correlation time) on the Algiers apron, then take-off, climb, a turn and cruise
(345 s); IMU at 10 Hz with white noise and first-order Gauss-Markov bias drift, GPS at 1 Hz with
white plus Gauss-Markov position error and white velocity noise (``imu_true.toml``,
``gps_true.toml``, written beside the logs). The run file ``run.toml`` believes ``imu_wrong.toml``
and ``gps_wrong.toml``: ARW / VRW ten times too large, bias-instability sigmas ten times too small
and their correlation times ten times too long, GPS sigmas ten times too large and its correlation
time ten times too short (``--sway-mps``: the vehicle sways, :func:`sway_section`; ``--bias rw``: the bias drift a random walk, 31 deg/h/sqrt(h) and 180
ug/sqrt(h), believed ten times too small and ten times too large). With ``--tune`` the script runs :func:`irsfusion.tuning.tune` on it,
prints the result and writes the tuned specs and tables into ``OUT_DIR/tuned``.
"""

import argparse
import math
import sys
from pathlib import Path

TRUE_IMU = """name = "tune_true_imu"
source = "examples/make_tune_log.py: the simulated IMU"
[imu]
gyro_bias_sigma_dph = 3.0
gyro_bias_gm_sigma_dph = 5.0
gyro_bias_gm_tau_s = 20.0
gyro_arw_deg_rt_h = 0.15
accel_bias_sigma_ug = 300.0
accel_bias_gm_sigma_ug = 60.0
accel_bias_gm_tau_s = 20.0
accel_vrw_mps_rt_h = 0.03
"""
# --bias rw: the bias drift a random walk (IEEE 952 rate random walk) instead, the filter's own model
TRUE_IMU_RW = (TRUE_IMU.replace("gyro_bias_gm_sigma_dph = 5.0\ngyro_bias_gm_tau_s = 20.0", "gyro_bias_rw_dph_rt_h = 31.0")
               .replace("accel_bias_gm_sigma_ug = 60.0\naccel_bias_gm_tau_s = 20.0", "accel_bias_rw_ug_rt_h = 180.0"))
TRUE_GPS = """name = "tune_true_gps"
source = "examples/make_tune_log.py: the simulated receiver"
[gps]
rate_hz = 1.0
sigma_h_m = 1.0
sigma_v_m = 2.0
gm_sigma_h_m = 1.5
gm_sigma_v_m = 2.5
gm_tau_s = 30.0
velocity = true
sigma_vel_mps = 0.05
"""
# the EM test's log (tests/test_emtune.py): a consumer MEMS IMU whose process noise is large against an
# RTK-grade receiver's noise at 5 Hz (the shared rtkexplorer drive's kind: its spec's VRW, ARW and bias random
# walks), so that the innovations carry the process noise (Shumway & Stoffer 1982: EM needs the data to)
MEMS_IMU_RW = """name = "tune_true_mems"
source = "examples/make_tune_log.py: a simulated MEMS IMU (the rtkexplorer drive's spec)"
[imu]
gyro_bias_sigma_dph = 720.0
gyro_bias_rw_dph_rt_h = 16.4
gyro_arw_deg_rt_h = 2.4
accel_bias_sigma_ug = 20400.0
accel_bias_rw_ug_rt_h = 1680.0
accel_vrw_mps_rt_h = 0.6
"""
RTK_GPS = """name = "tune_true_rtk"
source = "examples/make_tune_log.py: a simulated RTK receiver at 5 Hz"
[gps]
rate_hz = 5.0
sigma_h_m = 0.01
sigma_v_m = 0.02
gm_sigma_h_m = 0.0
gm_sigma_v_m = 0.0
gm_tau_s = 0.0
velocity = true
sigma_vel_mps = 0.02
"""
# ten times wrong, in both directions (the turn-on bias sigmas are right: one log cannot tell them)
WRONG = {"gyro_bias_rw_dph_rt_h": 0.1, "accel_bias_rw_ug_rt_h": 10.0, "gyro_arw_deg_rt_h": 10.0, "gyro_bias_gm_sigma_dph": 0.1, "gyro_bias_gm_tau_s": 10.0,
         "accel_vrw_mps_rt_h": 10.0, "accel_bias_gm_sigma_ug": 0.1, "accel_bias_gm_tau_s": 10.0,
         "sigma_h_m": 10.0, "sigma_v_m": 10.0, "gm_sigma_h_m": 10.0, "gm_sigma_v_m": 10.0, "gm_tau_s": 0.1,
         "sigma_vel_mps": 10.0}
FLIGHT = """
[[segment]]
kind = "takeoff_roll"
duration_s = 35.0
accel_mps2 = 1.9
transition_s = 3.0
[[segment]]
kind = "rotate"
duration_s = 10.0
accel_mps2 = 0.5
path_angle_deg = 6.0
pitch_offset_deg = 5.0
transition_s = 6.0
[[segment]]
kind = "climb"
duration_s = 120.0
accel_mps2 = 0.15
pitch_offset_deg = 3.0
transition_s = 10.0
[[segment]]
kind = "turn"
duration_s = 60.0
bank_deg = 25.0
transition_s = 8.0
[[segment]]
kind = "cruise"
duration_s = 120.0
"""


def _wrong(text):
    out = []
    for line in text.splitlines():
        key = line.split("=")[0].strip()
        if key in WRONG:
            line = f"{key} = {float(line.split('=')[1]) * WRONG[key]!r}"
        elif key == "name":
            line = line.replace("true", "wrong")
        out.append(line)
    return "\n".join(out) + "\n"


# --sway-mps: the vehicle at rest is not exactly still. Its idling engines (and wind, people and
# loads moving) shake the body; the ZUPT's R stands for exactly this motion (Groves 2013 Sec.
# 15.3: z = v_ins - 0, the true velocity zero to within that noise). Modelled with [vibration]'s
# band-limited random motion (sensors/vibration.py; Bendat & Piersol 2010 Sec. 5.2), translation
# only, at a constant level (idle_fraction = 1: at rest and in motion alike), in its default
# engine / body band 3-50 Hz. A flat acceleration PSD S over [f1, f2] integrates to a velocity
# variance S / (4 pi^2) (1 / f1 - 1 / f2) = a_rms^2 / (4 pi^2 f1 f2), so a_rms = 2 pi sqrt(f1 f2)
# sigma_v (0.3 mm/s: 0.023 m/s^2 per axis, the order of an idling car's or aircraft's floor
# vibration). Its velocity decorrelates within 1 / (2 pi f1) = 0.05 s: the 1-Hz ZUPTs see it white.
SWAY_BAND_HZ = (3.0, 50.0)


def sway_section(sway_mps: float) -> str:
    """The scenario's [vibration] section of a sway of velocity RMS ``sway_mps`` per axis (m/s)."""
    lo, hi = SWAY_BAND_HZ
    accel = 2.0 * math.pi * math.sqrt(lo * hi) * float(sway_mps)
    return (f"[vibration]\nenabled = true\naccel_rms_mps2 = {accel!r}\nband_low_hz = {lo!r}\nband_high_hz = {hi!r}\n"
            "idle_fraction = 1.0\n")


def make(out_dir, seed: int = 5, hold_s: float = 3600.0, zupt: bool = True, bias: str = "gm",
         zupt_sd_mps: float | None = None, zaru_sd_dph: float | None = None, sway_mps: float = 0.0,
         imu_text: str | None = None, gps_text: str | None = None):
    """Write the logs, the true and wrong specs and run.toml into out_dir; returns run.toml's path.
    ``bias``: "gm" (Gauss-Markov bias instability) or "rw" (a bias random walk); ``zupt_sd_mps`` /
    ``zaru_sd_dph``: the run file's [filter.zupt] velocity_sd_mps / angular_rate_sd_dph (default:
    the ZuptConfig defaults, 0.01 m/s and 1 deg/h); ``sway_mps``: the velocity RMS per axis of
    the vehicle's sway (:func:`sway_section`; 0, the default: exactly still at rest, the logs
    byte-identical to those written before the key existed); ``imu_text`` / ``gps_text``: the true IMU /
    receiver spec TOML instead of :data:`TRUE_IMU` (or :data:`TRUE_IMU_RW`) / :data:`TRUE_GPS` (e.g.
    :data:`MEMS_IMU_RW`, :data:`RTK_GPS`: the EM test's log, tests/test_emtune.py); the run file's
    specs are the same ten times wrong."""
    import pandas as pd

    from irsfusion.recorded import write_sim_logs
    from irsfusion.scenario import load_scenario
    from irsfusion.simulate import simulate

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    imu_text = imu_text or (TRUE_IMU if bias == "gm" else TRUE_IMU_RW)
    for name, text in (("imu_true.toml", imu_text), ("gps_true.toml", gps_text or TRUE_GPS)):
        (out / name).write_text(text)
        (out / name.replace("true", "wrong")).write_text(_wrong(text))
    (out / "scenario.toml").write_text(f"""name = "tune_log"
seed = {int(seed)}
[initial]
lat_deg = 36.7
lon_deg = 3.2
alt_m = 26.0
yaw_deg = 56.0
pitch_deg = 1.9
speed_mps = 0.0
[imu]
spec = "imu_true.toml"
rate_hz = 10.0
[gps]
spec = "gps_true.toml"
[[segment]]
kind = "hold"
duration_s = {float(hold_s)!r}
""" + FLIGHT + (sway_section(sway_mps) if sway_mps > 0 else ""))
    write_sim_logs(simulate(load_scenario(out / "scenario.toml")), out / "logs", kfgins=False)
    tr = pd.read_csv(out / "logs" / "truth.csv").iloc[0]
    init = "\n".join(f"{k} = {float(tr[k])!r}" for k in ("t_s", "lat_deg", "lon_deg", "alt_m", "roll_deg", "pitch_deg",
                                                          "yaw_deg"))
    (out / "run.toml").write_text(f"""# A simulated log whose specs are 10x wrong (examples/make_tune_log.py); irsfusion tune finds them.
name = "tune_log"
[logs]
imu = "logs/imu.csv"
gps = "logs/gps.csv"
truth = "logs/truth.csv"
[imu]
spec = "imu_wrong.toml"
[gps]
spec = "gps_wrong.toml"
sd = "spec"
[initial]
{init}
vn_mps = 0.0
ve_mps = 0.0
vd_mps = 0.0
[filter.zupt]
enabled = {'true' if zupt else 'false'}
angular_rate = true         # ZARU: at rest the gyros see the earth rate only, their bias is observed (without it
                            # the filter's heading wanders at rest: 70-80 deg after the hour in 2 of 4 runs)
interval_s = 1.0            # one ZUPT / ZARU a second (the default 0.1 s costs 10x the time for the same result)
""" + (f"velocity_sd_mps = {float(zupt_sd_mps)!r}\n" if zupt_sd_mps is not None else "")
        + (f"angular_rate_sd_dph = {float(zaru_sd_dph)!r}\n" if zaru_sd_dph is not None else ""))
    return out / "run.toml"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out_dir", nargs="?", default="tune_log")
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--hold-s", type=float, default=3600.0)
    ap.add_argument("--bias", choices=("gm", "rw"), default="gm",
                    help="the simulated bias drift: Gauss-Markov (bias instability) or random walk")
    ap.add_argument("--sway-mps", type=float, default=0.0,
                    help="velocity RMS per axis of the vehicle's sway at rest and in motion (default 0: exactly still)")
    ap.add_argument("--tune", action="store_true", help="also run irsfusion tune on it")
    args = ap.parse_args(argv)
    run = make(args.out_dir, args.seed, args.hold_s, bias=args.bias, sway_mps=args.sway_mps)
    print(f"wrote {run}")
    if args.tune:
        from irsfusion.tuning import console_lines, tune, write_specs

        res = tune(run)
        write_specs(res, Path(args.out_dir) / "tuned")
        print("\n".join(console_lines(res)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
