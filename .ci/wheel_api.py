"""The Python API from an installed wheel in an empty folder (run by .ci/run; issue 25): the
README's API snippet, a smoothed aided run, run_logs with DataFrames and no run file, a stepped
filter loop equal to the batch run, import leaving os.environ unchanged, Result.write refusing the
log folder. Prints one line per check; exits non-zero on the first failure."""

import os
import sys
from pathlib import Path

env_before = dict(os.environ)
import irsfusion as irs  # noqa: E402

assert dict(os.environ) == env_before, "import irsfusion changed os.environ"
assert Path.cwd() not in Path(irs.__file__).resolve().parents, "irsfusion imported from the current folder"
print(f"import: os.environ unchanged ({irs.__file__})")

# the README's API snippet
sim = irs.simulate_scenario("short", seed=1)
free, aided = irs.free_inertial(sim), irs.aided(sim)
a = aided.tables["aided"]
inside = (a["err_north_m"].abs() <= 3 * a["sd_north_m"]).mean()
print(f"free  horizontal RMS {free.summary['free']['horizontal_error_m']['rms']:.0f} m")
print(f"aided horizontal RMS {aided.summary['aided']['horizontal_error_m']['rms']:.2f} m")
print(f"aided north error within 3 sigma on {100 * inside:.1f} % of {len(a)} rows")

# a smoothed aided run
sm = irs.aided(sim, smooth=True, quiet=True)
assert {"smoothed", "smoothed_health"} <= set(sm.tables)
print(f"smoothed: horizontal RMS {sm.summary['smoothed']['horizontal_error_m']['rms']:.2f} m "
      f"(forward {sm.summary['aided']['horizontal_error_m']['rms']:.2f} m)")
assert len(repr(sm)) < 400

# run_logs with DataFrames, no run file, no temporary CSV
import pandas as pd  # noqa: E402
from irsfusion.cli import main  # noqa: E402

assert main(["examples", "demo", "--quiet"]) == 0
frames = {k: pd.read_csv(f"demo/{k}.csv") for k in ("imu", "gps", "baro", "truth")}
import tomllib  # noqa: E402

cfg = tomllib.loads(Path("demo/demo_run.toml").read_text())  # the run file's settings as a dict, its logs in memory
del cfg["logs"]
mem = irs.run_logs(cfg, **frames, quiet=True)
files = irs.run_logs("demo/demo_run.toml", quiet=True)
pd.testing.assert_frame_equal(mem["aided"], files["aided"], check_exact=True)
print(f"run_logs from DataFrames: {len(mem['aided'])} aided rows, equal to the run file's")
try:
    files.write("demo")
except ValueError as exc:
    print(f"Result.write into the log folder refused: {str(exc)[:80]}...")
else:
    sys.exit("Result.write into the log folder was not refused")

# a stepped filter loop equals the batch run
import numpy as np  # noqa: E402
from irsfusion.navigator import measurements_in  # noqa: E402

batch = irs.aided(sim, output_rate_hz=0, quiet=True)
f = irs.AidedFilter.from_simulation(sim)
t, dth, dv = sim.raw.truth.t, sim.raw.imu.dtheta, sim.raw.imu.dv
worst = 0.0
for k in range(1, 1501):
    f.propagate(t[k], dth[k - 1], dv[k - 1])
    for df, upd in ((sim.gps, f.update_gps), (sim.baro, f.update_baro)):
        rows = measurements_in(df, t[k - 1:k + 1])
        if len(rows):
            upd(rows)
    d = np.abs(f.nav - batch.raw.nav[k])
    worst = max(worst, d[:2].max() * 6.4e6, d[2:].max())
assert worst < 1e-9, worst
print(f"stepped loop of 1500 IMU intervals equals the batch run: max difference {worst:.2g}")
print("wheel API checks passed")
