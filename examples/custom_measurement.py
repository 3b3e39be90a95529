"""A measurement defined outside the package: a barometric-like altitude with its own sigma,
written here as a subclass of ``irsfusion.UserMeasurement`` and given to ``irs.compare`` (a
simulated flight) and ``irs.run_logs`` (the demo log of ``irsfusion examples``) with
``measurements=[...]``; no package file is edited.

    python examples/custom_measurement.py [--seed N] [--out DIR]

The measurement (the package's sign: INS-predicted minus measured, phi-convention errors):
    y = h_true + w,  w ~ N(0, sd^2)
    z = h_INS - y,   h_INS = h_true - dx_D (the down position error)  =>  H[POS down] = -1, R = sd^2
Its readings are simulated from the run's truth table with this script's own seeded generator.
It prints the Jacobian check and, per run, the accepted/rejected counts and the mean NIS (for a
consistent 1-D measurement near 1, the chi-square mean; Bar-Shalom et al. 2001 Sec. 5.4.2).
"""

import argparse
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

import irsfusion as irs
from irsfusion.demo import write_demo
from irsfusion.measurements.user import POS


class Altimeter(irs.UserMeasurement):
    """Altitude above the ellipsoid, white noise of ``sd_m`` (m), one reading per table row."""

    name = "altimeter"
    dim = 1
    columns = ("alt_m",)

    def __init__(self, table, sd_m):
        super().__init__(table)
        self.sd_m = float(sd_m)

    @staticmethod
    def h(nav):
        """The predicted reading h(nav): the INS altitude."""
        return np.array([nav.alt_m])

    def measure(self, t, nav, values):
        H = np.zeros((1, 9))
        H[0, POS.start + 2] = -1.0  # h = h_true - dx_D: the down position error column
        return self.h(nav) - values, H, np.array([[self.sd_m ** 2]])


def altimeter_table(truth: pd.DataFrame, rate_hz: float, sd_m: float, rng: np.random.Generator) -> pd.DataFrame:
    """Readings at ``rate_hz`` from a truth table (t_s, alt_m), white noise sd_m."""
    t = truth["t_s"].to_numpy()
    ts = np.arange(t[0] + 1.0 / rate_hz, t[-1], 1.0 / rate_hz)
    alt = np.interp(ts, t, truth["alt_m"].to_numpy())
    return pd.DataFrame({"t_s": ts, "alt_m": alt + sd_m * rng.standard_normal(len(ts))})


def report(label, result):
    a = result.summary["aided"]
    inn = result.table("innovations")
    rows = inn[inn.sensor == "altimeter"]
    print(f"{label}: altimeter accepted {a['altimeter_accepted']}, rejected {a['altimeter_rejected']}, "
          f"mean NIS {a['nis_altimeter_mean']:.3f} (1-D: 1 if consistent), "
          f"innovation RMS {np.sqrt(np.mean(rows['innov_altimeter_0'] ** 2)):.3f} m")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", type=Path, default=None, help="folder for the demo log (default: a temporary one)")
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)  # this script's own stream: the package's are untouched
    sd_m = 0.5

    # 1. check H against finite differences of h at a state of the flight
    sim = irs.simulate_scenario("short", seed=args.seed, quiet=True)
    truth = sim.table("truth")
    alt = Altimeter(altimeter_table(truth, 5.0, sd_m, rng), sd_m)
    row = truth.iloc[len(truth) // 2]
    nav = np.r_[np.radians([row.lat_deg, row.lon_deg]), row.alt_m, row.vn_mps, row.ve_mps, row.vd_mps, 1, 0, 0, 0]
    chk = alt.check_jacobian(Altimeter.h, nav, values=[row.alt_m])
    print(f"Jacobian check: ok={chk.ok}, max scaled error {chk.max_error:.2e}")

    # 2. a simulated flight (the truth of a scenario does not depend on the seed)
    report("compare short", irs.compare("short", seed=args.seed, measurements=[alt], quiet=True))

    # 3. the demo log as a recorded run
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or Path(tmp)
        write_demo(out, seed=args.seed)
        demo_truth = pd.read_csv(out / "truth.csv")
        alt_log = Altimeter(altimeter_table(demo_truth, 5.0, sd_m, rng), sd_m)
        report("run_logs demo", irs.run_logs(out / "demo_run.toml", measurements=[alt_log], quiet=True))


if __name__ == "__main__":
    main()
