"""The smoother's honesty figures (irsfusion.smoother.consistency) and the claim "smoothed never
worse than forward" on the simulated scenarios short, car, taxi, mag_taxi and log_demo (the
other bundled scenarios: benchmarks/smoother_ensemble.py, docs/smoothing.md)."""

import math

import numpy as np
import pandas as pd
import pytest

from _repo import repo_root
from irsfusion.smoother import consistency as sc


def test_effective_count_white_and_ar1():
    """White noise: every epoch independent (m_eff = m within 10 %: each lag's sample
    autocorrelation scatters by 1/sqrt(m) = 0.016, and the positive ones before the first
    negative one add twice that to tau). AR(1) with phi = 0.9: the
    integrated autocorrelation time is (1 + phi) / (1 - phi) = 19 (Sokal 1997 Eq. 2.18); the
    truncated estimate of 20000 samples within 25 % (its truncation at the first non-positive
    lag biases it low by a few %, the sampling scatter at this length is ~10 %)."""
    rng = np.random.default_rng(7)
    x = rng.standard_normal(4000)
    assert sc.effective_count(x, np.arange(4000.0)) == pytest.approx(4000, rel=0.1)
    w = rng.standard_normal(20000)
    e = np.zeros_like(w)
    for i in range(1, len(w)):
        e[i] = 0.9 * e[i - 1] + w[i]
    tau = 20000 / sc.effective_count(e, np.arange(20000.0))
    assert tau == pytest.approx(19.0, rel=0.25)


def test_effective_count_does_not_correlate_across_gaps():
    """Two stretches separated by a gap: a constant offset per stretch is not read as a lag
    correlation across the gap (each stretch's own lags only)."""
    rng = np.random.default_rng(3)
    t = np.concatenate([np.arange(500.0), 1000.0 + np.arange(500.0)])
    x = rng.standard_normal(1000)
    assert sc.effective_count(x, t) == pytest.approx(1000, rel=0.1)


def test_nees_verdicts():
    """chi-square(3) samples: consistent; the same errors against sigmas half as large (NEES x 4):
    overconfident, errors 2 x the sigmas; sigmas twice too large (NEES / 4): conservative."""
    rng = np.random.default_rng(11)
    z = rng.standard_normal((3000, 9))
    nees = np.column_stack([(z ** 2).sum(1), (z[:, :3] ** 2).sum(1), (z[:, 3:6] ** 2).sum(1), (z[:, 6:] ** 2).sum(1)])
    t = np.arange(3000.0)
    ok = sc.nees_check(nees, t)
    assert all(p["verdict"] == "consistent" for p in ok.values()), ok
    over = sc.nees_check(4 * nees, t)
    assert over["nees_pos"]["verdict"] == "overconfident"
    assert over["nees_pos"]["error_over_sigma"] == pytest.approx(2.0, rel=0.05)  # 3000 samples: 2.6 % sd of the mean
    assert sc.nees_check(nees / 4, t)["nees_vel"]["verdict"] == "conservative"
    blk = sc.consistency_block("test", 4 * nees, t, nees, t, {"h": sc.accuracy_entry(1.0, 2.0)}, "test")
    assert blk["sigmas_trusted"] == {"forward": False, "smoothed": True}
    assert any("forward (aided) sigmas NOT to be trusted" in m for m in blk["messages"])
    assert any("smoothed worse than forward in h RMS" in m for m in blk["messages"])


def test_nis_check_and_truth_is_gnss():
    """NIS per sensor from accepted innovations only; the rtkexplorer truth (the fixes themselves)
    is recognised, a truth 1 m off is not."""
    rng = np.random.default_rng(5)
    z = rng.standard_normal((400, 3))
    innov = pd.DataFrame({"t_s": np.arange(400.0), "sensor": "gps_pos", "dim": 3, "nis": (z ** 2).sum(1),
                          "accepted": np.r_[np.ones(390, int), np.zeros(10, int)]})
    innov.loc[390:, "nis"] = 1e6  # rejected: not in the statistic
    n = sc.nis_check(innov)["gps_pos"]
    assert n["epochs"] == 390 and n["verdict"] == "consistent"
    t = np.arange(10.0)
    lat = 40.0 + 1e-5 * t
    assert sc.truth_is_gnss(t, lat, lat, t, lat, lat)
    assert not sc.truth_is_gnss(t, lat + 1e-5, lat, t, lat, lat)


# ------------------------------------------------------------------------- simulated scenarios
N_SEEDS = 8
ENSEMBLE = ("short", "car", "taxi", "mag_taxi", "log_demo")


@pytest.fixture(scope="module")
def ensembles():
    """short, car, taxi, mag_taxi and log_demo (bundled scenarios: 480 s, 420 s, 200 s, 200 s with
    the magnetometer, 600 s) over N_SEEDS seeds each, forward and smoothed, with the scenario's own
    filter model (the truth model)."""
    from irsfusion.pipeline import run_compare
    from irsfusion.scenario import load_scenario

    out = {}
    for name in ENSEMBLE:
        sc_ = load_scenario(repo_root() / "scenarios" / f"{name}.toml")
        rows = []
        for i in range(N_SEEDS):
            r = run_compare(sc_, seed=sc_.seed + i, smooth=True)
            c = r.summary["components"]
            rows.append([c[run][k]["rms"] for run in ("aided", "smoothed") for k in ("horizontal_m", "vertical_m", "yaw_deg")])
            if i == 0:
                out[name + "_summary"] = r.summary
        out[name] = np.array(rows)
    return out


@pytest.mark.parametrize("name", ENSEMBLE)
def test_smoothed_never_worse_than_forward(ensembles, name):
    """GIVEN the filter's model equal to the simulation's WHEN each of N_SEEDS runs is smoothed
    THEN over the runs the smoothed mean-square horizontal, vertical and heading error is not
    above the forward one. The RTS smoother minimizes the expected squared error at every time
    (Rauch, Tung & Striebel 1965), so the claim holds in expectation, not run by run: in the
    channels the fixes' own time-correlated error dominates (vertical; car horizontal: smoothed
    sigma only 7 % below the forward one) single runs are worse (measured: 3 of 8). The test
    therefore bounds the paired difference d = smoothed^2 - forward^2 of the run RMS figures:
    mean(d) <= 2 standard errors of the mean (a defective smoother, e.g. a sign error in the
    backward gain, is worse by many standard errors)."""
    a = ensembles[name]
    for j, q in enumerate(("horizontal", "vertical", "heading")):
        f, s = a[:, j], a[:, 3 + j]
        d = s ** 2 - f ** 2
        se = d.std(ddof=1) / math.sqrt(len(d))
        assert d.mean() <= 2.0 * se, (name, q, f, s)


def test_smoothed_better_where_the_model_says_so(ensembles):
    """short (a 60-s outage in the turn): the smoothed horizontal and heading RMS over the runs
    at least 20 % below the forward ones (measured: 2.19 vs 3.02 m, 0.042 vs 0.101 deg), so a
    smoother doing nothing fails."""
    a = ensembles["short"]
    rms = np.sqrt(np.mean(a ** 2, axis=0))
    assert rms[3] < 0.8 * rms[0] and rms[5] < 0.8 * rms[2]


def test_simulated_summary_consistency_block(ensembles):
    """The compare summary's smoother_consistency: both solutions' NEES next to a band over the
    effective epochs, consistent on the model-matched short scenario, the accuracy side by side."""
    c = ensembles["short_summary"]["smoother_consistency"]
    assert c["basis"] == sc.BASIS_TRUTH
    for sol in ("forward", "smoothed"):
        p = c[sol]["nees"]
        assert p["epochs"] == 420 and 1 <= p["effective_epochs"] < p["epochs"]
        assert p["band95"][0] < 9 < p["band95"][1]
        assert c["sigmas_trusted"][sol] is True, c[sol]
    assert set(c["accuracy"]) == {"horizontal_m", "vertical_m", "heading_deg"}


GPS_OVERCONFIDENT = """name = "gps_oc"
source = "gps_sps with every sigma / 4: a filter that believes its GPS 4 x better than it is"
[gps]
rate_hz = 1.0
sigma_h_m = 0.625
sigma_v_m = 1.125
gm_sigma_h_m = 0.375
gm_sigma_v_m = 0.625
gm_tau_s = 600.0
velocity = true
sigma_vel_mps = 0.025
"""


def test_smoother_across_gate_health_resets(tmp_path):
    """GIVEN the car scenario with a filter believing its GPS 4 x better than it is (forward mean
    NEES about 240: the gate rejects the fixes and the gate-health recovery resets 28-37 times a
    run, re-levelling the attitude in some) WHEN smoothed THEN over 4 seeds the smoothed
    horizontal, vertical and heading RMS are each not above the forward ones (measured: 6.38 /
    2.58 m / 8.11 deg against 7.73 / 4.01 m / 8.57 deg). Each reset's diffuse prior is a forget
    record (smoother.store: the true state goes on, the smoother puts back what the filter
    dropped), a re-levelling a jump (the small-angle error model does not hold before it).
    Before any record, every reset's correction was carried back as an error of the solution
    before it: smoothed horizontal RMS 1064 m against 8.2 m forward (8 seeds); crossing every
    reset as a jump (nothing flows back): 8.0 m, vertical 3.93 m, heading 7.67 deg against
    7.18; forgets with the re-levellings as forgets too: vertical 7.67 m against 4.28 m. The
    car's road vibration is switched off: the case is the reset crossing; with it the smoothed
    heading of this misconfigured filter is 5 % above the forward one over 8 seeds (6.32 vs
    6.03 deg; benchmarks/smoother_ensemble.py --gps-overconfident car, docs/smoothing.md)."""
    import dataclasses

    from irsfusion.sensors.vibration import VibrationConfig

    from irsfusion.pipeline import run_compare
    from irsfusion.scenario import load_scenario

    (tmp_path / "gps_oc.toml").write_text(GPS_OVERCONFIDENT)
    sc_ = load_scenario(repo_root() / "scenarios" / "car.toml")
    sc_ = dataclasses.replace(sc_, filter=dataclasses.replace(sc_.filter, gps_spec=str(tmp_path / "gps_oc.toml")),
                              vibration=VibrationConfig())
    rows, resets = [], 0
    for i in range(4):
        r = run_compare(sc_, seed=sc_.seed + i, smooth=True)
        c = r.summary["components"]
        resets += r.summary["aided"]["resets"]
        rows.append([c[run][k]["rms"] for run in ("aided", "smoothed") for k in ("horizontal_m", "vertical_m", "yaw_deg")])
    a = np.sqrt(np.mean(np.array(rows) ** 2, axis=0))
    assert resets >= 4 * 20  # the case under test: resets in every run
    assert a[3] <= a[0] and a[4] <= a[1] and a[5] <= a[2], a


def _paired_not_worse(f, s):
    """The paired test of test_smoothed_never_worse_than_forward: mean(s^2 - f^2) <= 2 standard
    errors of the mean over the runs."""
    d = np.asarray(s) ** 2 - np.asarray(f) ** 2
    return d.mean() <= 2.0 * d.std(ddof=1) / math.sqrt(len(d))


def test_smoother_across_fault_resets_with_the_right_model():
    """GIVEN the short flight cut to 4.5 min with the filter's model equal to the simulation's and
    faults the gate-health step resets on (tests/test_fast_update.py: GPS 100 m north for 8 s,
    the position reset after 5 s onto the faulty fixes and back after they return; 7 s of baro
    60 m high, the baro bias reset), the initial heading right or 30 deg off (the heading check
    fires in some) WHEN each of the 6 runs (3 seeds, 2 headings) is smoothed THEN the smoothed
    horizontal RMS is below half the forward one in every run: the fixes after each reset flow
    back across it (forget records; measured 2.9-6.2 m against 20.0-21.0 m forward; crossed as
    jumps, before: the forward's 20 m), and over the runs the smoothed vertical and heading are
    not worse than the forward ones by the paired test (measured: vertical 0.98 vs 0.93 m,
    heading within the paired test's noise; the baro bias reset is a jump record, a step of the
    sensor: as a forget the vertical RMS was 1.7 m against 0.9 m forward and the test fails)."""
    import dataclasses

    from test_fast_update import _faulty

    from irsfusion import navigator
    from irsfusion.attitude import euler_to_quat, quat_to_euler
    from irsfusion.evaluation import errors_vs_truth
    from irsfusion.scenario import load_scenario
    from irsfusion.simulate import simulate
    from irsfusion.smoother import ForwardStore, backward
    from irsfusion.smoother.rts import smooth_rows
    from irsfusion.state import NAV_QUAT

    sc_ = load_scenario("short")
    s = sc_.segments
    sc_ = sc_.replace(segments=(dataclasses.replace(s[0], duration_s=30.0), s[1], s[2],
                                dataclasses.replace(s[3], duration_s=60.0), dataclasses.replace(s[5], duration_s=60.0)),
                      gps=dataclasses.replace(sc_.gps, outages=()))
    rms = (lambda x: float(np.sqrt(np.mean(x * x))))
    rows, resets = [], 0
    for seed in range(3):
        sim = simulate(sc_, seed=sc_.seed + seed)
        setup = navigator.filter_setup(sc_.filter, sim.imu_spec, sim.gps_spec, sim.baro_spec)
        gps, baro = _faulty(sim)
        tr = sim.truth
        for off_deg in (0.0, 30.0):
            nav0 = sim.nav0().copy()
            r, p, y = quat_to_euler(nav0[NAV_QUAT])
            nav0[NAV_QUAT] = euler_to_quat(r, p, y + np.radians(off_deg))
            st = ForwardStore(setup.layout.n)
            st0 = navigator.aided_start(tr.t, sim.imu.dtheta, sim.imu.dv, sim.dt, nav0, setup)
            fnav, _, est, _, _, end = navigator.run_aided_chunk(tr.t, sim.imu.dtheta, sim.imu.dv, sim.dt, st0, setup, gps,
                                                                baro, sc_.gps.lever_arm_m, True, final=True, record=st)
            resets += len(end.resets)
            nav_s, _, _ = smooth_rows(backward(st), np.arange(len(tr.t)), fnav, est, setup)
            row = []
            for e in (errors_vs_truth(fnav, tr), errors_vs_truth(nav_s, tr)):
                row += [rms(np.hypot(e["pos"][:, 0], e["pos"][:, 1])), rms(e["pos"][:, 2]), rms(np.degrees(e["euler"][:, 2]))]
            rows.append(row)
    a = np.array(rows)
    assert resets >= 6 * 4  # the case under test: GPS and baro resets in every run
    assert np.all(a[:, 3] < 0.5 * a[:, 0]), a
    assert _paired_not_worse(a[:, 1], a[:, 4]) and _paired_not_worse(a[:, 2], a[:, 5]), a


def test_report_page_and_untrusted_labels(tmp_path):
    """GIVEN compare --smooth outputs WHEN the report is drawn THEN the smoother page shows both
    NEES next to their band and the verdicts; with the smoothed sigmas marked untrusted in
    summary.json the error pages' smoothed 3-sigma label says so."""
    import json

    from irsfusion.pipeline import run_compare, write_compare
    from irsfusion.report.data import load_run
    from irsfusion.report.pages import position_errors
    from irsfusion.report.smoother_pages import smoother_consistency_page
    from irsfusion.scenario import load_scenario

    res = run_compare(load_scenario(repo_root() / "scenarios" / "taxi.toml"), smooth=True, output_rate_hz=10.0)
    write_compare(res, tmp_path)
    run = load_run(tmp_path)

    def texts(fig):  # every text artist of the page: titles, table cells, legend labels
        return " ".join(t.get_text() for t in fig.findobj(lambda a: hasattr(a, "get_text")))

    page_text = texts(smoother_consistency_page(run))
    c = run.summary["smoother_consistency"]
    assert "Time-mean NEES against its band" in page_text and c["messages"][0].split(":")[0] in page_text
    assert "consistent" in page_text or "overconfident" in page_text or "conservative" in page_text
    assert "NOT to be trusted" not in texts(position_errors(run)) or c["sigmas_trusted"]["smoothed"] is False
    s = json.loads((tmp_path / "summary.json").read_text())
    s["smoother_consistency"]["sigmas_trusted"]["smoothed"] = False
    (tmp_path / "summary.json").write_text(json.dumps(s))
    assert "±3σ (smoother) — NOT to be trusted" in texts(position_errors(load_run(tmp_path)))


def test_knowingly_wrong_model_is_flagged_not_trusted(tmp_path):
    """GIVEN the vibrating car (road vibration on, as bundled) with a filter believing its GPS 4 x
    better than it is (the one simulated case where the smoothed heading is worse than the forward
    one over 8 seeds: 6.32 vs 6.03 deg, benchmarks/smoother_ensemble.py --gps-overconfident car)
    WHEN compared with --smooth THEN summary.json's smoother_consistency does not present its
    sigmas as usable: both solutions' 9-state NEES lie above their 95 % band (verdict
    "overconfident"; measured forward 138 against 7.2-11.1, smoothed 2.5e3 against 5.1-14.0),
    sigmas_trusted is false for both, and every channel in which the smoothed RMS is above the
    forward one is named in a message (issue 23: "where it is not (NEES outside a stated band) the
    summary and the report say so"). The model is wrong by a factor 4 in sigma, 16 in NEES: a
    verdict that did not fire here could not fire at all."""
    import dataclasses

    from irsfusion.pipeline import run_compare
    from irsfusion.scenario import load_scenario

    (tmp_path / "gps_oc.toml").write_text(GPS_OVERCONFIDENT)
    sc_ = load_scenario(repo_root() / "scenarios" / "car.toml")
    assert sc_.vibration.enabled  # the bundled car vibrates: the case under test
    sc_ = dataclasses.replace(sc_, filter=dataclasses.replace(sc_.filter, gps_spec=str(tmp_path / "gps_oc.toml")))
    r = run_compare(sc_, seed=sc_.seed, smooth=True)
    c = r.summary["smoother_consistency"]
    for sol in ("forward", "smoothed"):
        p = c[sol]["nees"]
        assert p["verdict"] == "overconfident" and p["mean"] > p["band95"][1], (sol, p)
        assert c["sigmas_trusted"][sol] is False
    label = {"forward": "forward (aided)", "smoothed": "smoothed"}
    for sol in ("forward", "smoothed"):
        assert any(m.startswith(f"{label[sol]} sigmas NOT to be trusted") for m in c["messages"]), c["messages"]
    acc = c["accuracy"]
    worse = {k for k, a in acc.items() if a["smoothed"] > a["forward"]}
    named = {k for k in acc for m in c["messages"] if m.startswith("smoothed worse than forward") and f"{k} RMS" in m}
    assert worse == named, (acc, c["messages"])
