"""The steppable filter (irsfusion.AidedFilter): a loop driven by the caller -- propagate with
each IMU interval, update with the GPS fixes and baro altitudes of that interval -- equals the
batch aided run (irsfusion.aided) on the `short` flight."""

import numpy as np
import pytest

import irsfusion as irs
from irsfusion.navigator import measurements_in

N_STEPS = 3000  # the first 60 s at 50 Hz: the initial transient, 60 GPS fixes and 600 baro altitudes


@pytest.fixture(scope="module")
def runs():
    sim = irs.simulate_scenario("short", seed=2, quiet=True)
    batch = irs.aided(sim, output_rate_hz=0, quiet=True)
    f = irs.AidedFilter.from_simulation(sim)
    raw = sim.raw
    t, dth, dv = raw.truth.t, raw.imu.dtheta, raw.imu.dv
    nav, sd, n_gps = [f.nav], [f.sd], 0
    for k in range(1, N_STEPS + 1):
        f.propagate(t[k], dth[k - 1], dv[k - 1])
        for _, fix in measurements_in(sim.gps, t[k - 1:k + 1]).iterrows():  # one fix at a time, as a Series
            f.update_gps(fix)
            n_gps += 1
        b = measurements_in(sim.baro, t[k - 1:k + 1])
        if len(b):
            f.update_baro(b.iloc[0].to_dict())
        nav.append(f.nav)
        sd.append(f.sd)
    return sim, batch, f, np.array(nav), np.array(sd), n_gps


def test_stepped_loop_equals_the_batch_run(runs):
    """Position to 1e-9 m (the angles times the earth radius), velocity 1e-9 m/s, quaternion
    1e-9, sigmas 1e-9 of the batch run's: the same kernels in the same order (measured: 6e-14 m,
    round-off of a different call sequence at most)."""
    sim, batch, f, nav, sd, n_gps = runs
    ref = batch.raw.nav[:N_STEPS + 1]
    R = 6.4e6
    assert np.abs(nav[:, :2] - ref[:, :2]).max() * R < 1e-9
    assert np.abs(nav[:, 2] - ref[:, 2]).max() < 1e-9
    assert np.abs(nav[:, 3:6] - ref[:, 3:6]).max() < 1e-9
    assert np.abs(nav[:, 6:10] - ref[:, 6:10]).max() < 1e-9
    np.testing.assert_allclose(sd, batch.raw.sd[:N_STEPS + 1], rtol=1e-9, atol=0)
    assert n_gps >= 50  # the fixes were applied (the loop is not a free-inertial one)
    ref_est = batch.raw.est[N_STEPS]
    np.testing.assert_allclose(f.x_sensor, ref_est, rtol=1e-9, atol=1e-15)


def test_solution_has_units_at_the_edge(runs):
    sim, batch, f, *_ = runs
    s = f.solution()
    row = batch.aided.iloc[N_STEPS]
    assert s["t_s"] == pytest.approx(row.t_s, abs=1e-9)
    for k in ("lat_deg", "lon_deg"):
        assert s[k] == pytest.approx(row[k], abs=1e-12)  # the same state, in degrees
    for k in ("alt_m", "vn_mps", "roll_deg", "yaw_deg"):
        assert s[k] == pytest.approx(row[k], abs=1e-9)
    assert len(repr(f).splitlines()) == 1 and "psi-angle" in repr(f)


def test_updates_belong_to_the_queued_interval():
    sim = irs.simulate_scenario("short", seed=2, quiet=True)
    f = irs.AidedFilter.from_simulation(sim)
    fix = sim.gps.iloc[0]
    with pytest.raises(ValueError, match="update_gps: no IMU interval is queued"):
        f.update_gps(fix)
    t, dth, dv = sim.raw.truth.t, sim.raw.imu.dtheta, sim.raw.imu.dv
    f.propagate(t[1], dth[0], dv[0])
    with pytest.raises(ValueError, match=r"update_gps: t_s .* outside the queued IMU interval"):
        f.update_gps(fix)  # the first fix is 1 s in: not in (0, 0.02]
    with pytest.raises(ValueError, match="t_s: must be after"):
        f.propagate(t[1], dth[1], dv[1])


def test_built_from_specs_equals_from_simulation():
    """The public constructor with the simulation's belief specs, its initial estimate and
    [filter] table gives the same filter as from_simulation (a few seconds of steps)."""
    sim = irs.simulate_scenario("short", seed=2, quiet=True)
    a = irs.AidedFilter.from_simulation(sim)
    raw = sim.raw
    b = irs.AidedFilter(a.nav, 0.0, raw.scenario.imu.rate_hz, raw.specs.filter_imu, raw.specs.filter_gps,
                        raw.specs.filter_baro, raw.scenario.filter, raw.scenario.gps.lever_arm_m)
    t, dth, dv = raw.truth.t, raw.imu.dtheta, raw.imu.dv
    for k in range(1, 101):
        for f in (a, b):
            f.propagate(t[k], dth[k - 1], dv[k - 1])
            g = measurements_in(sim.gps, t[k - 1:k + 1])
            if len(g):
                f.update_gps(g)
    np.testing.assert_array_equal(a.nav, b.nav)
    np.testing.assert_array_equal(a.P, b.P)


def test_initial_estimate_given_with_units():
    """nav0 as a dict with units (degrees, m, m/s) is the same state as the SI row it was read
    from: the filters step alike (1e-12 rad: the quaternion -> Euler -> quaternion round trip
    loses a few ulp)."""
    sim = irs.simulate_scenario("short", seed=2, quiet=True)
    a = irs.AidedFilter.from_simulation(sim)
    raw = sim.raw
    kw = dict(t0_s=0.0, imu_rate_hz=raw.scenario.imu.rate_hz, imu_spec=raw.specs.filter_imu, gps_spec=raw.specs.filter_gps,
              baro_spec=raw.specs.filter_baro, filter=raw.scenario.filter, lever_arm_m=raw.scenario.gps.lever_arm_m)
    row = irs.AidedFilter(a.nav, **kw)
    units = irs.AidedFilter({k: v for k, v in a.solution().items() if k != "t_s"}, **kw)
    t, dth, dv = raw.truth.t, raw.imu.dtheta, raw.imu.dv
    for k in range(1, 51):
        for f in (row, units):
            f.propagate(t[k], dth[k - 1], dv[k - 1])
    d = np.abs(row.nav - units.nav)
    assert d[:2].max() < 1e-12 and d[6:].max() < 1e-12 and d[2:6].max() < 1e-9
    with pytest.raises(ValueError, match="nav0: missing roll_deg"):
        irs.AidedFilter({"lat_deg": 1, "lon_deg": 2, "alt_m": 3, "vn_mps": 0, "ve_mps": 0, "vd_mps": 0}, **kw)
    with pytest.raises(TypeError, match="imu_spec: "):
        irs.AidedFilter(a.nav, 0.0, 50.0, None)


def test_registry_sensor_stepped_equals_the_batch_run():
    """A registry table sensor through ``AidedFilter.update`` (the magnetometer of ``mag_taxi``,
    with its ZUPT and [filter.mag] calibration) steps like the batch run: the same chunk loop
    (navigator.run_aided_chunk) on one-interval chunks, 1e-9 as above (20 s: 20 GPS fixes, 200 baro
    and 200 magnetometer readings, every one applied: the heading sigma falls from 10 deg)."""
    sim = irs.simulate_scenario("mag_taxi", quiet=True)
    batch = irs.aided(sim, output_rate_hz=0, quiet=True)
    f = irs.AidedFilter.from_simulation(sim)
    raw = sim.raw
    t, dth, dv = raw.truth.t, raw.imu.dtheta, raw.imu.dv
    mag = raw.sensors["mag"]
    n = 1000
    for k in range(1, n + 1):
        f.propagate(t[k], dth[k - 1], dv[k - 1])
        for name, table in (("gps", sim.gps), ("baro", sim.baro), ("mag", mag)):
            rows = measurements_in(table, t[k - 1:k + 1])
            if len(rows):
                f.update(name, rows)
    ref = batch.raw.nav[n]
    assert np.abs(f.nav[:2] - ref[:2]).max() * 6.4e6 < 1e-9
    assert np.abs(f.nav[2:] - ref[2:]).max() < 1e-9
    assert np.abs(f.sd - batch.raw.sd[n]).max() < 1e-9 * max(1.0, np.abs(batch.raw.sd[n]).max())
    assert f.sd[8] < np.radians(2.0)  # the heading was found (10 deg at power-up): the readings were used


def test_update_refuses_what_the_filter_would_drop():
    sim = irs.simulate_scenario("short", seed=2, quiet=True)
    f = irs.AidedFilter.from_simulation(sim)  # no [filter.mag]: the magnetometer is off
    t, dth, dv = sim.raw.truth.t, sim.raw.imu.dtheta, sim.raw.imu.dv
    f.propagate(t[1], dth[0], dv[0])
    row = {"t_s": t[1], "mag_x_ut": 20.0, "mag_y_ut": 0.0, "mag_z_ut": 40.0}
    with pytest.raises(ValueError, match=r"update\('mag'\): the filter does not apply mag readings.*filter\.mag"):
        f.update("mag", row)
    with pytest.raises(ValueError, match=r"update\('sonar'\): unknown sensor \(table sensors: gps, baro, .*mag"):
        f.update("sonar", {"t_s": t[1]})
    with pytest.raises(ValueError, match=r"missing column\(s\) mag_z_ut"):
        f.update("mag", {"t_s": t[1], "mag_x_ut": 1.0, "mag_y_ut": 1.0})
