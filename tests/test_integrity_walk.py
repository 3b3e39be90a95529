"""The integrity monitor on the real handheld walk (rtkexplorer_walk0827, gnss.logintegrity;
skipped with its reason when the shared data is absent). GIVEN the tight filter on the u-blox
pseudoranges, WHEN the sub-filter bank monitors the clean walk, THEN nothing fires (no
detection, no exclusion, no alert, no clock jump: a detector is done only when it is silent on
clean real data) and the error against NAV-PVT stays inside the levels; WHEN a 1 m/s ramp is
added to the real G10 pseudorange from 30 s after the navigation start, THEN G10 and only G10
is excluded within the NPA time to alert (10 s), no alert after, and the error stays inside
the levels. Figures:
benchmarks/integrity_walk.py, docs/integrity.md."""

import numpy as np
import pytest

from _repo import repo_root, shared_folder

pytest.importorskip("pyubx2", reason="pyubx2 (irsfusion[gnss]) not installed")

DATA = shared_folder() / "data" / "rtkexplorer_walk0827"
pytestmark = pytest.mark.skipif(not (DATA / "gnss_1730.ubx").is_file() or not (DATA / "imu_1730_sf.csv").is_file(),
                                reason=f"real log not present: {DATA} (set IRSFUSION_SHARED)")


@pytest.fixture(scope="module")
def walk():
    from irsfusion.gnss import spp, ubx

    mp = pytest.MonkeyPatch()
    mp.setenv("IRSFUSION_SHARED", str(shared_folder()))
    log = ubx.read_ubx(DATA / "gnss_1730.ubx")
    res = spp.run_spp(log["obs"], log["ephemerides"], spp.SppConfig(), klobuchar=log["klobuchar"])
    yield log, res
    mp.undo()


def _monitor(walk, faults=()):
    """GPS only with the range-bias states and a 38 dB-Hz C/N0 mask (benchmarks/integrity_walk.py:
    the configuration whose covariance bounds the walk's errors), errors about the reference's
    constant offset."""
    from irsfusion.gnss import logintegrity, logtight, ssbank

    log, res = walk
    lt = logtight.prepare_log_tight(repo_root() / "examples" / "rtkexplorer_walk0827.toml", log, res, faults=faults,
                                    systems=("G",), cn0_min_dbhz=38.0)
    off = logintegrity.reference_offset(res, log["pvt"], float(lt.T[0]) + 1.0)
    df, s, _ = logintegrity.run_log_integrity(lt, log["pvt"], ssbank.IntegrityConfig(phase="npa"), faults, off)
    return lt, df, s


def test_nothing_fires_on_the_clean_walk(walk):
    _, df, s = _monitor(walk)
    assert s["detections"] == 0 and s["alerts"] == 0 and not s["exclusions"] and not s["clock_jumps"], s["first_events"]
    ok = df.h_err_m.notna()
    assert ok.sum() > 0.9 * len(df)
    assert (df.h_err_m[ok] < df.hpl_m[ok]).all() and (df.v_err_m[ok] < df.vpl_m[ok]).all()


def test_ramp_on_a_real_satellite_excluded_within_the_time_to_alert(walk):
    from irsfusion.gnss.faults import GnssFault

    f = (GnssFault("ramp", 30.0, "G10", rate_mps=1.0),)
    lt, df, s = _monitor(walk, f)
    t_ramp = float(lt.T[0]) + 30.0
    assert [e["sat"] for e in s["exclusions"]] == ["G10"], s["first_events"]
    after = s["exclusions"][0]["t_s"] - t_ramp
    assert 0 < after <= 10.0, after
    assert df.alert[df.t_s > t_ramp + after].sum() == 0
    ok = df.h_err_m.notna().to_numpy()
    assert np.all(df.h_err_m[ok] < df.hpl_m[ok]) and np.all(df.v_err_m[ok] < df.vpl_m[ok])


def test_nothing_fires_with_gps_galileo_isb_and_range_bias_states(walk):
    """GPS + Galileo with the inter-system bias state and the range-bias states of both systems
    (state.RB, gnss_tight.RBE) and the 38 dB-Hz mask: the clean walk is silent too (without range-bias states
    the white R leaves the slow errors out of P and the monitor excludes the healthy G08 and E08,
    with or without the ISB state: docs/integrity.md), and the error stays inside the levels."""
    from irsfusion.gnss import logintegrity, logtight, ssbank
    from irsfusion.sensors.gnss_raw import GnssConfig

    log, res = walk
    lt = logtight.prepare_log_tight(repo_root() / "examples" / "rtkexplorer_walk0827.toml", log, res,
                                    gnss_cfg=GnssConfig(doppler_sigma_mps=0.1, range_bias_states=True), cn0_min_dbhz=38.0)
    assert {s[0] for s in lt.obs.sat} == {"G", "E"}
    off = logintegrity.reference_offset(res, log["pvt"], float(lt.T[0]) + 1.0)
    df, s, _ = logintegrity.run_log_integrity(lt, log["pvt"], ssbank.IntegrityConfig(phase="npa"), (), off)
    assert s["detections"] == 0 and s["alerts"] == 0 and not s["exclusions"], s["first_events"]
    ok = df.h_err_m.notna()
    assert ok.sum() > 0.9 * len(df)
    assert (df.h_err_m[ok] < df.hpl_m[ok]).all() and (df.v_err_m[ok] < df.vpl_m[ok]).all()
