"""Write the demo flight (scenarios/log_demo.toml) as recorded logs and run it as a recorded log.

    python examples/make_demo_log.py OUT_DIR [--run]

writes OUT_DIR/imu.csv (IMU mounted x-right, y-forward, z-up: the run file carries
``axes = ["y", "x", "-z"]``), gps.csv, baro.csv, truth.csv, the KF-GINS files in OUT_DIR/kfgins,
and the run files OUT_DIR/demo_run.toml and OUT_DIR/demo_run_kfgins.toml (copies of the ones next
to this script); with --run it runs both through irsfusion.recorded.run_and_write into
OUT_DIR/out_csv and OUT_DIR/out_kfgins and prints the figures.
"""

import argparse
import shutil
import sys
from pathlib import Path

from irsfusion.recorded import run_and_write, write_sim_logs
from irsfusion.scenario import load_scenario
from irsfusion.simulate import simulate

HERE = Path(__file__).resolve().parent
AXES = ("y", "x", "-z")  # body FRD x = sensor y, body y = sensor x, body z = -sensor z


def make(out_dir, seed=None):
    sc = load_scenario("log_demo")  # bundled (scenarios/log_demo.toml)
    sim = simulate(sc, seed=seed)
    paths = write_sim_logs(sim, out_dir, axes=AXES)
    for name in ("demo_run.toml", "demo_run_kfgins.toml"):
        shutil.copy(HERE / name, Path(out_dir) / name)
    return sim, paths


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out_dir")
    ap.add_argument("--run", action="store_true")
    args = ap.parse_args(argv)
    out = Path(args.out_dir)
    make(out)
    print(f"wrote {out}/")
    if args.run:
        for name, sub in (("demo_run.toml", "out_csv"), ("demo_run_kfgins.toml", "out_kfgins")):
            s = run_and_write(out / name, out / sub).summary
            al = s["alignment"]
            print(f"{name}: heading from {al['heading_source']}, yaw sigma {al['sigma_yaw_deg']:.3g} deg, "
                  f"aided horizontal RMS {s['aided']['horizontal_error_m']['rms']:.3g} m, "
                  f"free final {s['free']['horizontal_error_m']['final']:.3g} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
