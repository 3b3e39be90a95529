"""Truth at arbitrary stamps (issue 14): a 10-Hz IMU (the demo increments summed in tens) against
a 1-Hz truth whose stamps fall 0.01-0.09 s after an IMU sample. Every aided.csv error column is
filled where truth covers the time and equals the error against the truth interpolated there;
the summary figures equal those of the solution interpolated to the truth times; the outage
drift equals the error at the last truth time before the first returning fix; slerp keeps the
yaw across +-180 deg."""

import numpy as np
import pandas as pd
import pytest

from irsfusion import attitude, metrics, outputs, recorded
from irsfusion.columns import ERROR_COLUMNS, IMU_INC_COLUMNS
from _repo import repo_root
from irsfusion.recorded.truth import Truth, interp_nav, slerp, truth_errors
from irsfusion.scenario import load_scenario
from irsfusion.simulate import simulate

RUN = """
[logs]
imu = "imu10.csv"
gps = "gps.csv"
baro = "baro.csv"
truth = "truth_{tag}.csv"
[imu]
spec = "navigation"
axes = ["y", "x", "-z"]
[gps]
spec = "gps_sps"
lever_arm_m = [2.0, 0.0, -1.5]
[baro]
spec = "baro_adc"
[initial]
alignment = "auto"
[filter]
error_model = "psi"
cov_interval_s = 1.0
"""


@pytest.fixture(scope="module")
def logs10(tmp_path_factory):
    """The demo logs with the 100-Hz increments summed over 0.1 s (exact for increments) and
    truth files sampled once a second at 0.01, 0.05 and 0.09 s after an IMU stamp."""
    sim = simulate(load_scenario(repo_root() / "scenarios" / "log_demo.toml"))
    folder = tmp_path_factory.mktemp("stamps")
    recorded.write_sim_logs(sim, folder, axes=("y", "x", "-z"), kfgins=False)
    imu = pd.read_csv(folder / "imu.csv")
    n = len(imu) // 10 * 10
    g = np.arange(n) // 10
    summed = imu.iloc[:n, 1:].groupby(g).sum()
    summed.insert(0, "t_s", imu.t_s.to_numpy()[9:n:10])
    summed[list(IMU_INC_COLUMNS)].to_csv(folder / "imu10.csv", index=False)
    truth = pd.read_csv(folder / "truth.csv")
    k = np.rint(truth.t_s.to_numpy() * 100).astype(int)
    for off in (1, 5, 9):
        truth[(k % 100) == off].to_csv(folder / f"truth_{off}.csv", index=False)
    return folder


@pytest.mark.parametrize("off", [1, 5, 9])
def test_errors_at_truth_stamps_between_imu_samples(logs10, off):
    folder = logs10
    rf = folder / f"run_{off}.toml"
    rf.write_text(RUN.format(tag=off))
    res = recorded.run_logs(rf, gps_outages="20:15", output_rate_hz=0)
    truth = Truth(pd.read_csv(folder / f"truth_{off}.csv"))
    frac = np.modf(truth.t * 10.0)[0]  # the truth stamps really fall between the 0.1-s IMU samples
    assert np.all(np.abs(frac - off / 10.0) < 1e-6)
    # aided.csv: every error column filled where truth covers the row, equal to the interpolated truth
    a = res.frames["aided"]
    cov = truth.covers(a.t_s.to_numpy())
    assert cov.sum() > 0.95 * len(a)
    errs = a.loc[cov, list(ERROR_COLUMNS)].to_numpy()
    assert np.isfinite(errs).all()
    ref = outputs.error_frame(truth_errors(res.aided_nav[cov], truth.at(res.t[cov])))
    np.testing.assert_allclose(errs, ref[list(ERROR_COLUMNS)].to_numpy(), rtol=0, atol=1e-9)
    # summary figures: the solution interpolated to the truth times
    tt = truth.t[(truth.t > res.t[0]) & (truth.t <= res.t[-1])]
    e = truth_errors(interp_nav(res.t, res.aided_nav, tt), truth.at(tt))
    ref_s = metrics.summarize(tt, e)
    s = res.summary["aided"]
    for key in ("horizontal_error_m", "vertical_error_m", "velocity_error_mps", "attitude_error_deg"):
        assert s[key]["rms"] == pytest.approx(ref_s[key]["rms"], rel=1e-9)
    assert res.summary["aided"]["n_truth_samples"] == len(tt)
    # outage: absolute time in the summary, the offset beside it; drift just before the returning fix
    t0 = res.summary["initial"]["t_s"]
    assert res.summary["outages"] == [[pytest.approx(t0 + 20.0), 15.0]]
    assert res.summary["outages_after_nav_start_s"] == [[pytest.approx(20.0), 15.0]]
    o = res.summary["outage_stats"][0]
    t_fix = o["first_fix_after_t_s"]
    k = np.flatnonzero(tt < t_fix)[-1]
    assert o["t_end_eval_s"] == pytest.approx(tt[k])
    assert o["hor_err_end_m"] == pytest.approx(float(np.hypot(*e["pos"][k, :2])), rel=1e-9)
    assert np.isfinite(o["reconverge_s"]) and o["first_fix_after_nav_start_s"] == pytest.approx(t_fix - t0)


def test_slerp_constant_rate_across_180_deg():
    """Yaw 170 deg -> -170 deg (20 deg through +-180): half way is 180, a quarter 175."""
    qa = attitude.euler_to_quat_batch(np.radians([[0.0, 0.0, 170.0]] * 2))
    qb = attitude.euler_to_quat_batch(np.radians([[0.0, 0.0, -170.0]] * 2))
    q = slerp(qa, qb, np.array([0.5, 0.25]))
    yaw = np.degrees(attitude.quat_to_euler_batch(q)[:, 2])
    np.testing.assert_allclose(np.abs(yaw[0]), 180.0, atol=1e-9)
    np.testing.assert_allclose(yaw[1], 175.0, atol=1e-9)
    # a 60 deg rotation: slerp is at the constant-rate angle, nlerp would be 1.4 deg off at w = 0.25
    qc = attitude.euler_to_quat_batch(np.radians([[0.0, 0.0, 60.0]]))
    y = np.degrees(attitude.quat_to_euler_batch(slerp(qa[:1] * 0 + [1, 0, 0, 0], qc, np.array([0.25])))[0, 2])
    assert y == pytest.approx(15.0, abs=1e-9)
