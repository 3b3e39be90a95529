"""Tightly coupled GNSS/INS on the real handheld walk (rtkexplorer_walk0827: the run file's MEMS
IMU with the u-blox log's pseudoranges and Doppler; skipped with its reason when the shared data
is absent). GIVEN the SPP of the log, WHEN the tight filter (and the loose one on the SPP fixes)
runs on the same observations, THEN the tight solution is better than the SPP and the loose
solution. Figures: benchmarks/gnss_walk_tight.py, docs/gnss.md."""

import os

import numpy as np
import pytest

from _repo import repo_root, shared_folder

pytest.importorskip("pyubx2", reason="pyubx2 (irsfusion[gnss]) not installed")

DATA = shared_folder() / "data" / "rtkexplorer_walk0827"
pytestmark = pytest.mark.skipif(not (DATA / "gnss_1730.ubx").is_file() or not (DATA / "imu_1730_sf.csv").is_file(),
                                reason=f"real log not present: {DATA} (set IRSFUSION_SHARED)")


@pytest.fixture(scope="module")
def walk_log(monkeypatch_module):
    from irsfusion.gnss import spp, ubx

    monkeypatch_module.setenv("IRSFUSION_SHARED", str(shared_folder()))
    log = ubx.read_ubx(DATA / "gnss_1730.ubx")
    return log, spp.run_spp(log["obs"], log["ephemerides"], spp.SppConfig(), klobuchar=log["klobuchar"])


@pytest.fixture(scope="module")
def walk(walk_log):
    from irsfusion.gnss import logtight
    from irsfusion.gnss.evaluate import error_summary, reference_errors

    log, res = walk_log
    out = logtight.run_log_tight(repo_root() / "examples" / "rtkexplorer_walk0827.toml", log, res)
    sol = res.solutions
    ep = sol[sol["t_gps_s"] > out["tight"]["t_gps_s"].iloc[0] + 1.0]
    score = {name: error_summary(reference_errors(tab, log["pvt"])) for name, tab in
             (("spp", ep), ("tight", logtight.at_epochs(out["tight"], ep["t_gps_s"])),
              ("loose", logtight.at_epochs(out["loose"], ep["t_gps_s"])))}
    return out, score


@pytest.fixture(scope="module")
def monkeypatch_module():
    mp = pytest.MonkeyPatch()
    yield mp
    mp.undo()


def test_tight_beats_spp_and_loose_on_the_walk(walk):
    out, s = walk
    spp_, tight, loose = s["spp"], s["tight"], s["loose"]
    assert tight["n"] > 480  # 4-Hz epochs over the 122 s after the navigation start
    # the same pseudoranges: the same constant offset of the reference (docs/gnss.md), within 1 m
    assert np.hypot(tight["mean_dn_m"] - spp_["mean_dn_m"], tight["mean_de_m"] - spp_["mean_de_m"]) < 1.0
    # about it, the tight solution's horizontal scatter is 40 % of the SPP's (measured 0.46 m vs
    # 1.14 m: the INS averages the code noise and multipath between epochs) and below the loose
    # filter's on the SPP fixes (0.83 m: each fix's own geometry and noise, correlated in time)
    assert tight["h_rms_about_mean_m"] < 0.5 * spp_["h_rms_about_mean_m"]
    assert tight["h_rms_about_mean_m"] < loose["h_rms_about_mean_m"]
    assert tight["v_rms_about_mean_m"] < spp_["v_rms_about_mean_m"]
    # Doppler through the INS: velocity better than the snapshot Doppler solution
    assert tight["vel_h_rms_mps"] < spp_["vel_h_rms_mps"] and tight["vel_v_rms_mps"] < 0.5 * spp_["vel_v_rms_mps"]


def test_tight_filter_consistency_on_the_walk(walk):
    out, _ = walk
    g = out["innovations"]
    g = g[g["sensor"].astype(str).str.startswith("gnss")]
    assert len(g) > 4000  # 9-10 satellites x 490 epochs
    # 2-dof NIS of the satellite blocks: mean 1.80 with the receiver's median Doppler sigma (0.1 m/s)
    # -- in [0.5, 3] (the catalogue's white R for errors that are correlated in time) -- and
    # nearly every block accepted by the 2-dof gate
    assert 0.5 < g["nis"].mean() < 3.0
    assert g["accepted"].mean() > 0.95


def test_tight_walk_in_the_wander_frame_agrees_with_ned(walk, walk_log):
    """The run file's ``[nav] frame = "wander"`` (issue 30): the tight and the loose filter of the
    real walk in the wander-azimuth frame give the NED solution (< 1 mm, the issue's bound, on
    every output row; the same innovations accepted)."""
    import dataclasses

    from _navdiff import pos_diff

    from irsfusion.gnss import logtight
    from irsfusion.recorded.runfile import load_runfile

    out, _ = walk
    log, res = walk_log
    rf = load_runfile(repo_root() / "examples" / "rtkexplorer_walk0827.toml")
    wan = logtight.run_log_tight(dataclasses.replace(rf, frame="wander"), log, res)
    for key in ("tight", "loose"):
        a, b = out[key], wan[key]
        rows = [np.column_stack([np.radians(t["lat_deg"]), np.radians(t["lon_deg"]), t["height_m"],
                                 np.zeros((len(t), 7))]) for t in (a, b)]
        assert len(a) == len(b) > 1000 and pos_diff(*rows).max() < 1e-3, key
    ia, ib = out["innovations"], wan["innovations"]
    assert len(ia) == len(ib) and (ia.accepted.to_numpy() == ib.accepted.to_numpy()).all()


def test_isb_on_the_walk_agrees_with_the_spp(walk, walk_log):
    """GPS + Galileo observations give the tight filter the inter-system bias state (gnss_tight.ISB); its
    estimate at the end agrees with the SPP's per-epoch ISB (an independent estimate: the snapshot
    least squares with one clock unknown per system) within 2 sigma of the two combined (the SPP's
    epoch scatter and the filter's sigma), and is below 1 m (the walk's receiver aligns its
    systems: the SPP's ISB is -0.09 +- 0.52 m, docs/gnss.md)."""
    out, _ = walk
    _, res = walk_log
    assert out["isb"] is not None
    isb, sd = out["isb"]
    spp_isb = res.solutions["isb_gal_m"].dropna()
    assert len(spp_isb) > 400
    m, s = float(spp_isb.mean()), float(spp_isb.std())
    assert abs(isb - m) < 2 * np.hypot(s, sd) and abs(isb) < 1.0, (isb, sd, m, s)
