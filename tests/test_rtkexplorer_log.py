"""The real car log rtkexplorer_drive0708 (shared/data beside the checkout, or $IRSFUSION_SHARED)
through the example run file and the author's protocol (examples/rtkexplorer_protocol.py):
skipped with its reason when the data folder is absent."""

import importlib.util
import math

import pytest

from _repo import repo_root, shared_folder

DATA = shared_folder() / "data" / "rtkexplorer_drive0708"
pytestmark = pytest.mark.skipif(not (DATA / "imu.csv").is_file(),
                                reason=f"real log not present: {DATA} (set IRSFUSION_SHARED to the shared/ folder)")


def _protocol():
    spec = importlib.util.spec_from_file_location("rtkexplorer_protocol", repo_root() / "examples" / "rtkexplorer_protocol.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_author_protocol_windows():
    """15-s outages from 40 s after the first GNSS epoch, every 45 s, the last ending by 30 s
    before the last GNSS epoch (GNSS_IMU.py's coast loop)."""
    p = _protocol()
    w = p.outage_windows(243258.499, 243807.499)
    assert w[0] == (pytest.approx(243298.499), 15.0) and len(w) == 11
    assert all(b[0] - a[0] == pytest.approx(45.0) for a, b in zip(w, w[1:]))
    assert w[-1][0] + 15.0 <= 243807.499 - 30.0 < w[-1][0] + 45.0 + 15.0


def test_protocol_zupt_nhc_end_of_outage_errors():
    """GIVEN the example run file with ZUPT and NHC WHEN the author's 11 outages are withheld THEN
    every end-of-outage horizontal error against the withheld RTK fix is finite and below 15 m
    (a consumer MEMS coasting 15 s: a 0.05 m/s^2 residual acceleration error alone gives
    0.5 a t^2 = 5.6 m), and the summary's mean/RMS/max are those of the list."""
    p = _protocol()
    ((name, stats, summ, _),) = p.run_protocol(names=["ZUPT+NHC"])
    h = [o["hor_err_end_m"] for o in stats]
    assert len(h) == 11 and all(math.isfinite(x) and x < 15.0 for x in h)
    assert summ["hor_err_end_m"]["max"] == pytest.approx(max(h))
    assert summ["hor_err_end_m"]["rms"] == pytest.approx(math.sqrt(sum(x * x for x in h) / len(h)))
    for o in stats:  # scored at the last withheld fix, inside the outage
        assert o["start_s"] < o["t_end_eval_s"] < o["start_s"] + o["duration_s"]


def test_protocol_smoothed_errors():
    """GIVEN ZUPT and NHC WHEN the RTS smoother runs over the protocol (``--smooth``) THEN at every
    outage's end the smoothed horizontal error is below the forward one and below 0.5 m (the
    returning fix, weighted 0.1 m per axis, pins the smoothed solution: 3 sigma horizontal 0.42 m),
    and the largest smoothed error inside each outage is below the largest forward one there."""
    p = _protocol()
    ((name, stats, summ, sm),) = p.run_protocol(names=["ZUPT+NHC"], smooth=True)
    assert len(sm) == len(stats) == 11
    for o in sm:
        assert o["hor_err_end_m"] < min(o["forward_hor_err_end_m"], 0.5), o
        assert o["hor_err_max_in_m"] < o["forward_hor_err_max_in_m"], o


def test_protocol_smoother_consistency_and_never_worse():
    """GIVEN the example run file (ZUPT on, NHC off) WHEN the author's 11 outages are withheld and
    the run is smoothed THEN the truth is recognised as the GNSS input (the RTK-fixed epochs), the
    consistency and the accuracy are scored on the output rows inside the outages; there the
    smoothed horizontal and vertical RMS are not above the forward ones (measured 1.64 vs 3.31 m
    and 0.078 vs 0.39 m: the 5th outage ends in a gate-health reset, across which the smoother
    takes nothing back, 12.9 m smoothed at its end against 15.5 m forward), nor the heading
    against the withheld fixes' course (0.63 vs 1.45 deg); the smoothed NEES is reported with its band and, being far above it
    (measured: velocity 11.6 against 2.26-3.84, the withheld fixes' own sigmas included), the smoothed sigmas are flagged as not to be trusted."""
    import tempfile
    from pathlib import Path

    import pandas as pd

    from irsfusion import recorded

    p = _protocol()
    rf = recorded.load_runfile(p.RUNFILE)
    gps = pd.read_csv(rf.gps_path, usecols=["t"])
    wins = p.outage_windows(float(gps.t.iloc[0]), float(gps.t.iloc[-1]))
    with tempfile.TemporaryDirectory() as tmp:
        res = recorded.run_logs(rf, gps_outages=[(s - rf.initial.t_s, d) for s, d in wins], smooth_dir=Path(tmp))
    c = res.summary["smoother_consistency"]
    assert c["truth_is_gnss"] and "withheld" in c["basis"]
    for k in ("horizontal_m", "vertical_m", "heading_deg"):  # heading: against the withheld fixes' course > 5 m/s
        assert c["accuracy"][k]["smoothed_not_worse"] is True, c["accuracy"]
    assert c["accuracy"]["heading_deg"]["rows"] > 500  # measured 1274 rows: 1.45 deg forward, 0.63 deg smoothed
    v = c["smoothed"]["nees_vel"]
    assert v["mean"] > v["band95"][1] and v["verdict"] == "overconfident"
    assert c["sigmas_trusted"]["smoothed"] is False
