"""Odometer aiding through a GPS outage on a simulated car (scenarios/car.toml) run as a
recorded log: the along- and cross-track error at the end of a 120-s outage, with and without
the odometer (``[filter.odometer]``, measurements/odometer.py) and the NHC.

    python examples/car_odometer.py OUT_DIR [--seed N]

writes OUT_DIR/imu.csv, gps.csv, truth.csv (write_sim_logs), OUT_DIR/odometer.csv (10 Hz, white
noise 0.05 m/s, scale-factor error +0.5 %, the rear axle 1.5 m behind and 0.4 m below the IMU),
one run file per variant, runs each (``irsfusion run RUNFILE --gps-outages 240:120``) into
OUT_DIR/out_<variant> and prints the errors at the last truth epoch before the first returning
fix. The same run is a test (tests/test_odometer.py).
"""

import argparse
import sys
from pathlib import Path

import numpy as np

from irsfusion.recorded import run_and_write, write_sim_logs
from irsfusion.scenario import load_scenario
from irsfusion.sensors.odometer import simulate_odometer
from irsfusion.simulate import simulate

OUTAGE = (240.0, 120.0)  # s after the navigation start, s: inside the last 180-s straight
ODO_SCALE = 0.005  # the odometer's true scale-factor error (a tyre 1.5 mm larger in radius than assumed)
ODO_SD_MPS = 0.05
ODO_LEVER_M = (-1.5, 0.0, 0.4)  # the rear-axle centre from the IMU, body FRD

RUN = """name = "car_{variant}"
description = "scenarios/car.toml as recorded logs, variant {variant}"
[logs]
imu = "imu.csv"
gps = "gps.csv"
truth = "truth.csv"
{odometer_log}
[imu]
spec = "tactical"
[gps]
spec = "gps_sps"
lever_arm_m = [0.5, 0.0, -1.2]
[initial]
alignment = "auto"
course_min_speed_mps = 10.0
[filter]
error_model = "psi"
cov_interval_s = 0.1
{filter_extra}
"""

VARIANTS = {
    "none": "",
    "nhc": "[filter.nhc]\nenabled = true\nsd_mps = 0.05",
    "odometer": ("[filter.odometer]\nenabled = true\nsd_mps = 0.05\nlever_arm_m = [-1.5, 0.0, 0.4]\n"
                 "scale_factor_states = true\nscale_factor_sd_ppm = 10000.0"),
    "odometer_no_scale_state": "[filter.odometer]\nenabled = true\nsd_mps = 0.05\nlever_arm_m = [-1.5, 0.0, 0.4]",
}
VARIANTS["odometer_nhc"] = VARIANTS["odometer"] + "\n" + VARIANTS["nhc"]


def make(out_dir, seed=None):
    """The logs and run files of every variant in out_dir; returns the simulation."""
    out = Path(out_dir)
    sim = simulate(load_scenario("car"), seed=seed)  # bundled (scenarios/car.toml)
    write_sim_logs(sim, out, kfgins=False)
    rng = np.random.default_rng([sim.seed, 77])  # the odometer's own stream of the seed
    simulate_odometer(sim.truth, rng, 10.0, ODO_SD_MPS, ODO_SCALE, ODO_LEVER_M).to_csv(out / "odometer.csv", index=False)
    for v, extra in VARIANTS.items():
        log = 'odometer = "odometer.csv"' if "odometer" in v else ""
        (out / f"car_{v}.toml").write_text(RUN.format(variant=v, odometer_log=log, filter_extra=extra))
    return sim


def outage_drift(res):
    """(along-track, cross-track, vertical) drift m over the outage: the error on the last
    aided.csv row before the first returning fix minus the error on the last row before the
    outage, resolved along the truth's track at the end."""
    st = res.summary["outage_stats"][0]
    a = res.frames["aided"]
    t = a.t_s.to_numpy()
    k1 = int(np.flatnonzero(t <= st["t_end_eval_s"] + 1e-9)[-1])
    k0 = int(np.flatnonzero(t < st["start_s"] - 1e-9)[-1])
    tr = res.frames["truth"]
    j = int(np.argmin(np.abs(tr.t_s.to_numpy() - t[k1])))
    u = np.array([tr.vn_mps.iloc[j], tr.ve_mps.iloc[j]])
    u = u / np.linalg.norm(u)
    e = a[["err_north_m", "err_east_m", "err_down_m"]].to_numpy()
    d = e[k1] - e[k0]
    return float(d[:2] @ u), float(u[0] * d[1] - u[1] * d[0]), float(d[2])


def run_variant(out_dir, variant):
    out = Path(out_dir)
    return run_and_write(out / f"car_{variant}.toml", out / f"out_{variant}", gps_outages=[OUTAGE])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out_dir")
    ap.add_argument("--seed", type=int, default=None)
    args = ap.parse_args(argv)
    make(args.out_dir, args.seed)
    print("120-s GPS outage at 15 m/s (1.8 km), drift over it: along-track / cross-track / vertical")
    for v in VARIANTS:
        res = run_variant(args.out_dir, v)
        al, cr, vd = outage_drift(res)
        print(f"{v:24s} {al:8.2f} {cr:8.2f} {vd:8.2f} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
