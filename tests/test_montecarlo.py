"""Monte Carlo campaigns and covariance analysis (irsfusion.montecarlo, irsfusion.covariance).

GIVEN the 8-minute scenario (scenarios/short.toml) and a seed S, WHEN a campaign runs with any
engine or number of workers, THEN its statistics are bit-identical and run i is the run of
``irsfusion compare --seed S+i``; and WHEN N = 40 runs are compared with the filter's own sigma
and with the covariance analysis, THEN the filter is honest (ratios inside the N-run bands)."""

import json
import multiprocessing
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pandas as pd
import pytest

from irsfusion.covariance import NAV_COMPONENTS
from irsfusion.montecarlo import (
    campaign_summary,
    campaign_tables,
    chi2_band,
    ratio_band,
    reduce_run,
    run_campaign,
    run_task,
    write_campaign,
)
from irsfusion.pipeline import run_compare
from irsfusion.scenario import load_scenario

SHORT = load_scenario("short")
S = SHORT.seed
N_HONEST = 40  # band of the RMS/sigma ratio: 1 +- 1.96/sqrt(80) = [0.78, 1.22]
ARRAYS = ("t", "seeds", "err_aided", "sd_aided", "err_free", "nees", "nis_sum", "nis_count")


@pytest.fixture(scope="module")
def pool():
    """One spawn pool of two workers shared by the tests (a worker's start-up -- imports and
    numba cache loading -- costs a few seconds)."""
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as ex:
        yield ex


@pytest.fixture(scope="module")
def local4(pool):
    return run_campaign(SHORT, 4, seed=S, executor=pool)


def assert_same_campaign(a, b):
    for name in ARRAYS:
        assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), name
    assert a.free_summaries == b.free_summaries and a.aided_summaries == b.aided_summaries
    assert a.outages == b.outages
    ta, tb = campaign_tables(a), campaign_tables(b)
    assert ta.keys() == tb.keys()
    for k in ta:
        pd.testing.assert_frame_equal(ta[k], tb[k], check_exact=True)
    assert json.dumps(campaign_summary(a), sort_keys=True) == json.dumps(campaign_summary(b), sort_keys=True)


def test_same_seed_same_statistics_with_one_or_two_workers_and_single_run_replays(local4):
    one = run_campaign(SHORT, 4, seed=S, executor="local", workers=1)
    assert one.meta["workers"] == 1
    assert_same_campaign(one, local4)
    # run i is run_task(S + i) alone ...
    i = 2
    r = run_task(SHORT, S + i, "psi")
    for name in ("err_aided", "sd_aided", "err_free", "nees", "nis_sum", "nis_count"):
        assert np.array_equal(getattr(r, name), getattr(local4, name)[i], equal_nan=True), name
    assert r.aided_summary == local4.aided_summaries[i] and r.outages == local4.outages[i]
    # ... and the run of `irsfusion compare --seed S+i` (pipeline.run_compare)
    cmp = run_compare(SHORT, seed=S + i, error_model="psi")
    rc = reduce_run(cmp.sim, cmp.free, cmp.aided)
    assert np.array_equal(rc.err_aided, r.err_aided) and np.array_equal(rc.err_free, r.err_free)
    assert cmp.summary["aided"] == r.aided_summary and cmp.summary["free"] == r.free_summary


def test_dask_local_cluster_matches_local_processes(local4):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        done = []
        c = run_campaign(SHORT, 4, seed=S, executor="dask", scheduler=cluster.scheduler_address,
                         progress=lambda k, n: done.append((k, n)))
    assert c.meta["executor"] == "dask" and c.meta["workers"] == 2
    assert done[-1] == (4, 4) and len(done) == 4
    assert_same_campaign(c, local4)


def test_written_files(local4, tmp_path):
    paths = write_campaign(tmp_path, local4)
    names = sorted(p.name for p in paths)
    assert names == ["covariance.csv", "mc_epochs.csv", "mc_nis.csv", "mc_outages.csv", "mc_runs.csv", "summary.json"]
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["kind"] == "montecarlo" and s["runs"] == 4 and s["seed"] == S and s["error_model"] == "psi"
    assert s["scenario"] == "short" and s["engine"]["executor"] == "ProcessPoolExecutor"
    ep = pd.read_csv(tmp_path / "mc_epochs.csv")
    assert len(ep) == round(SHORT.duration_s) + 1 and ep.t_s.iloc[-1] == SHORT.duration_s
    assert {f"ratio_{c}" for c in NAV_COMPONENTS} <= set(ep.columns)
    cov = pd.read_csv(tmp_path / "covariance.csv")
    assert list(cov.columns) == ["t_s"] + [f"free_sd_{c}" for c in NAV_COMPONENTS] + [f"aided_sd_{c}" for c in NAV_COMPONENTS]
    runs = pd.read_csv(tmp_path / "mc_runs.csv")
    assert list(runs.seed) == [S, S + 1, S + 2, S + 3]
    out = pd.read_csv(tmp_path / "mc_outages.csv")
    assert len(out) == 4 * len(SHORT.gps.outages)
    nis = pd.read_csv(tmp_path / "mc_nis.csv")
    assert nis.nis_baro_count.sum() == 4 * 10 * round(SHORT.duration_s)  # 10 Hz baro, every fix counted


@pytest.mark.parametrize("model", ["psi", "phi"])
def test_filter_sigma_is_honest(pool, model):
    """N = 40 runs, both error models.

    * RMS over the runs / filter sigma per epoch, 9 components: the time average inside the
      per-epoch 95 % band 1 +- 1.96/sqrt(2N) and >= 80 % of the epochs inside it. Independent
      epochs would give 95 %; neighbouring epochs share most of their error (1-s grid, errors
      correlated over minutes), so whole stretches leave the band together, and the unmodelled
      100-urad misalignment of the tactical spec makes attitude slightly optimistic (measured
      with N = 50: time-averaged ratios 0.98-1.07, yaw 87 % of epochs inside).
    * ANEES (9 states and the 3-state parts) time-averaged inside the per-epoch chi-square band
      (measured 9.23 for 9 states with short.toml's imu_equivalent_noise, 9.70 without), NIS per
      sensor inside its overall band (innovations of a consistent filter are white, so all fixes
      count), >= 98 % of runs inside 3 sigma.
    * Covariance analysis, same model: its aided sigma equals the mean filter sigma within 5 %
      after the first minute. Same F, Q, H, R on the same grid; the only differences are the
      linearisation point (metre-level position and 1e-4 rad attitude errors against an earth
      radius of 6.4e6 m and O(1) coefficients: relative effects < 1e-3) and the gate (rejects
      almost nothing); measured within 0.1 %.
    * Free-inertial: Monte Carlo RMS of the north and east errors at the end of the run over
      the covariance analysis's free sigma inside the N-run band (measured 0.98, 1.02).
    * GPS outage: RMS horizontal drift at the outage end (just before the first fix) over the
      filter's sigma there inside the N-run band."""
    c = run_campaign(SHORT, N_HONEST, seed=S, error_model=model, executor=pool)
    s = campaign_summary(c)
    lo, hi = ratio_band(N_HONEST)
    assert s["rms_over_sd"]["band95"] == [lo, hi]
    for name, st in s["rms_over_sd"]["per_component"].items():
        assert lo < st["mean"] < hi, (name, st)
        assert st["frac_epochs_in_band"] >= 0.8, (name, st)
        assert st["frac_runs_within_3sd"] >= 0.98, (name, st)
    for name, st in s["anees"].items():
        blo, bhi = chi2_band(N_HONEST, st["dof"])
        assert st["bounds95"] == [float(blo), float(bhi)]
        assert blo < st["mean"] < bhi, (name, st)
        assert st["frac_epochs_in_band"] >= 0.8, (name, st)
    for name, st in s["nis"].items():
        assert st["bounds95_overall"][0] < st["mean"] < st["bounds95_overall"][1], (name, st)
    cov = s["covariance"]
    for name, st in cov["aided_cov_sd_over_filter_sd"].items():
        assert 0.95 < st["min"] and st["max"] < 1.05, (name, st)
    for name in ("north_m", "east_m"):
        st = cov["free_mc_rms_over_cov_sd"][name]
        assert lo < st["final"] < hi, (name, st)
        assert st["frac_epochs_in_band"] >= 0.8, (name, st)
    (out,) = s["outages"]
    assert lo < out["hor_drift_rms_over_sd"] < hi
    # the table and the summary agree
    ep = campaign_tables(c)["mc_epochs"]
    assert np.isclose(np.nanmean(ep.ratio_north_m), s["rms_over_sd"]["per_component"]["north_m"]["mean"])
