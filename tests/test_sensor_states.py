"""The registry's state-block hook (Sensor.states, registry.SensorState, state.aux_block): a
sensor's own states composed into the filter's layout, their linear time-invariant dynamics in
the compiled loop through F_aux (errors.fill_aux), discretized exactly (Van Loan 1978).

GIVEN generic blocks added to a filter WHEN the filter runs THEN: with no measurement their
variance follows the analytic solution of their dynamics (random walk P0 + q t; first-order
Gauss-Markov P0 e^(-2t/tau) + sigma^2 (1 - e^(-2t/tau)); the clock pair bias' = drift) and the
Gauss-Markov estimate decays as e^(-t/tau), while the navigation solution is bit for bit that of
the filter without them; a toy sensor declared outside the package (tests/_toy_bias_sensor.py:
an altimeter with a random-walk bias state) joins the registry for one call through the public
API (``sensors=[...]``, ``registry.extended``), is simulated on its own stream and estimates its
bias within its filter's own sigma; the extension ends with the call, and a bad declaration is
a ConfigError naming the sensor and the key."""

import dataclasses
import math

import numpy as np
import pytest

import _toy_bias_sensor as toy
from _stream_equal import assert_streamed_equals_whole
from irsfusion import navigator, state
from irsfusion.measurements import registry


@pytest.fixture(scope="module")
def sim60():
    from irsfusion.scenario import load_scenario
    from irsfusion.simulate import simulate

    return simulate(load_scenario("short"))


def _setup(sim):
    return navigator.filter_setup(sim.scenario.filter, sim.specs.filter_imu, sim.specs.filter_gps,
                                  sim.specs.filter_baro)


def test_generic_blocks_follow_their_analytic_covariance(sim60):
    sim = sim60
    k = 3000  # 60 s at 50 Hz, on the 1-s covariance grid
    t, th, dv, dt = sim.truth.t[:k + 1], sim.imu.dtheta[:k], sim.imu.dv[:k], sim.dt[:k]
    base = _setup(sim)
    tau, sig, q_rw, p_rw = 20.0, 0.3, 0.01, 0.5
    s_f, s_g = 4.0, 0.2  # a clock pair: bias' = drift + w_f, drift' = w_g (Brown & Hwang Sec. 9.3)
    blocks = (registry.SensorState(state.aux_block("GMX"), [2.0 * sig * sig / tau], [0.1], [[-1.0 / tau]]),
              registry.SensorState(state.aux_block("RWX"), [q_rw], [p_rw], [[0.0]]),
              registry.SensorState(state.aux_block("CLKX", 2, ("b", "d")), [s_f, s_g], [3.0, 0.4],
                                   [[0.0, 1.0], [0.0, 0.0]]))
    setup = registry.add_states(base, blocks)
    lay = setup.layout
    assert lay.n == base.layout.n + 4 and lay.names()[-4:] == ("GMX", "RWX", "CLKX_b", "CLKX_d")
    assert lay.ints.AUX == base.layout.n and lay.ints.W_AUX == base.layout.n_noise
    nav0 = sim.nav0()
    st0 = navigator.aided_start(t, th, dv, dt, nav0, setup)
    est = np.array(st0.est)
    est[lay.block("GMX")] = 1.0
    est[lay.block("CLKX")] = (2.0, 0.5)
    st0 = dataclasses.replace(st0, est=est)
    nav_a, sd_a, est_a = navigator.run_aided_chunk(t, th, dv, dt, st0, setup, final=True)[:3]
    nav_b, sd_b = navigator.run_aided(t, th, dv, dt, nav0, base)[:2]
    T = t[-1] - t[0]
    e2 = math.exp(-2.0 * T / tau)
    i_gm, i_rw, i_c = lay.block("GMX").start, lay.block("RWX").start, lay.block("CLKX").start
    # exact discretization: the analytic solutions to the Van Loan series' accuracy (1e-12 relative)
    assert sd_a[-1, i_gm] ** 2 == pytest.approx(0.01 * e2 + sig * sig * (1.0 - e2), rel=1e-12)
    assert sd_a[-1, i_rw] ** 2 == pytest.approx(p_rw ** 2 + q_rw * T, rel=1e-12)
    # clock pair: P_bb(T) = P_bb0 + P_dd0 T^2 + s_f T + s_g T^3 / 3, P_dd(T) = P_dd0 + s_g T
    assert sd_a[-1, i_c] ** 2 == pytest.approx(9.0 + 0.16 * T * T + s_f * T + s_g * T ** 3 / 3.0, rel=1e-12)
    assert sd_a[-1, i_c + 1] ** 2 == pytest.approx(0.16 + s_g * T, rel=1e-12)
    # the estimates follow the blocks' expectation: e^(-t/tau), b + d t, the random walk still
    assert est_a[-1, i_gm] == pytest.approx(math.exp(-T / tau), rel=1e-12)
    assert est_a[-1, i_c] == pytest.approx(2.0 + 0.5 * T, rel=1e-12)
    assert est_a[-1, i_c + 1] == pytest.approx(0.5, rel=1e-14)
    assert est_a[-1, i_rw] == 0.0
    # no measurement: the navigation does not see P, bit for bit; its sigmas unchanged (decoupled blocks)
    assert np.array_equal(nav_a, nav_b)
    np.testing.assert_allclose(sd_a[:, :base.layout.n], sd_b, rtol=1e-10, atol=0.0)


def test_state_declarations_are_checked():
    with pytest.raises(ValueError, match="a generic block needs F"):
        registry.SensorState(state.aux_block("X1"), [0.1], [1.0])
    with pytest.raises(ValueError, match="qc must be 2 finite values"):
        registry.SensorState(state.aux_block("X2", 2), [0.1], [1.0, 1.0], np.zeros((2, 2)))
    with pytest.raises(ValueError, match="named block's F is the compiled kernel's"):
        registry.SensorState(state.CLK, [1.0, 1.0], [1.0, 1.0], np.zeros((2, 2)))
    with pytest.raises(ValueError, match="not a named block"):
        state.aux_block("CLK")
    with pytest.raises(ValueError, match="generic .aux. blocks come after"):
        state.layout_from_blocks(state.NAV_ERROR + state.IMU_BIAS + (state.aux_block("X3"), state.BARO))


def _toy_mapping():
    """The bundled ``short`` scenario's content with the toy's [altb] and [filter.altb] tables."""
    from irsfusion.config import load_toml
    from irsfusion.resources import bundled_file

    data = load_toml(bundled_file("scenarios", "short"))
    data["altb"] = {"rate_hz": 5.0, "sd_m": 0.5, "bias0_m": 8.0, "bias_rw_m_rt_s": 0.02}
    data.setdefault("filter", {})["altb"] = {"enabled": True, "sd_m": 0.5, "bias_rw_m_rt_s": 0.02}
    return data


@pytest.fixture(scope="module")
def toy_compare():
    """The toy through the public API, ``irsfusion.compare(mapping, sensors=[SENSOR])``: its
    scenario section parsed, simulated on its own stream, its state in the layout, for this call."""
    import irsfusion

    return irsfusion.compare(_toy_mapping(), sensors=[toy.SENSOR], quiet=True)


def test_a_streamed_run_with_a_state_owning_sensor_equals_the_whole(toy_compare):
    """streamsim composes the registry sensors' states at its first chunk as aided_from_sim does:
    the streamed toy run (inside ``registry.extended``, the public scope of the lower-level
    functions) equals the whole one bit for bit (solution, sigmas, estimates with the bias state,
    innovations)."""
    from irsfusion.streamsim import run_streamed

    res = toy_compare.raw
    with registry.extended([toy.SENSOR]):
        s = run_streamed(res.sim.scenario, chunk_s=47.0, decimate_s=0.5)
    assert s.chunks > 5 and s.setup.layout.names()[-1] == "ALTB"
    a = assert_streamed_equals_whole(s, res)
    assert (a.sensor == "altb").sum() > 1000


def test_a_sensor_declared_outside_the_package_estimates_its_own_bias(toy_compare):
    """The toy sensor (tests/_toy_bias_sensor.py) through ``irsfusion.compare(..., sensors=)``:
    its [altb] section simulated on its own stream, its [filter.altb] switching it on, its bias
    state in the layout from its ``states`` hook; the filter, with GPS giving the height,
    estimates the simulated bias (8 m, P0 sigma 10 m) within 3 of its own sigmas at the end, and
    that sigma is below a quarter of the prior's (the bias is observed through the GPS height:
    about the GPS vertical sigma, the 0.5-m readings and the baro averaging down over the 8
    minutes). Its table is written as ``altb`` in its declared columns."""
    from irsfusion.simulate import simulate

    res = toy_compare.raw
    sim = res.sim
    alt = sim.sensors["altb"]
    assert len(alt) > 1000 and list(toy_compare.tables["altb"].columns) == list(toy.COLUMNS)
    lay = res.aided.setup.layout
    ib = lay.block("ALTB").start
    assert lay.names()[-1] == "ALTB" and lay.ints.AUX == ib
    inn = res.aided.innovations
    n_alt = int((inn.sensor == "altb").sum())
    assert len(alt) - 2 <= n_alt <= len(alt) and inn[inn.sensor == "altb"].accepted.mean() > 0.95
    err = res.aided.est[-1, ib] - alt["bias_true_m"].to_numpy()[-1]
    sd = res.aided.sd[-1, ib]
    assert sd < 2.5 and abs(err) < 3.0 * sd, (err, sd)
    # the other sensors' numbers do not move with the toy's stream
    with registry.extended([toy.SENSOR]):  # the section's name is the toy's only in its scope
        base = simulate(sim.scenario.replace(altb=None))  # without [altb]
    assert np.array_equal(sim.imu.dtheta, base.imu.dtheta) and sim.gps.equals(base.gps)


def test_the_extension_is_scoped_to_the_call(toy_compare):
    """After the call the registry is the package's again: no ``altb``, its scenario tables are
    an unknown key naming it, and the built-in scenario runs on the package's layout (the same
    numbers as a run that never saw the toy: the filter's layout without ALTB, the same GPS
    innovations' count)."""
    import irsfusion
    from irsfusion.config import ConfigError

    assert "altb" not in registry.sensors() and registry.extension() == ()
    with pytest.raises(ConfigError, match="altb: unknown key"):
        irsfusion.load_scenario(_toy_mapping())
    with registry.extended([toy.SENSOR]) as now:
        assert list(now)[-1] == "altb" and registry.extension() == (toy.SENSOR,)
        with registry.extended([toy.SENSOR]):  # nested, the same declaration: counted once
            assert registry.extension() == (toy.SENSOR,)
    assert registry.extension() == ()
    sc = irsfusion.load_scenario(_toy_mapping(), sensors=[toy.SENSOR])
    assert registry.scenario_section(sc, "altb").rate_hz == 5.0 and "altb" not in registry.sensors()
    # the scenario loaded with the toy, run without it: its sections are refused, not dropped
    with pytest.raises(ConfigError, match=r"\[altb\]: no sensor 'altb' in the registry"):
        irsfusion.simulate_scenario(sc, quiet=True)
    with pytest.raises(ConfigError, match=r"\[filter.altb\]: no sensor 'altb' in the registry"):
        irsfusion.aided(toy_compare.raw.sim.scenario.replace(sensors=()), quiet=True)


def _bad(**kw):
    return dataclasses.replace(toy.SENSOR, **kw)


@pytest.mark.parametrize("decl, match", [
    (_bad(name="gps"), "sensor 'gps': name clashes with a built-in sensor"),
    (_bad(name="zaru"), "sensor 'zaru': name clashes with a built-in measurement"),
    (_bad(name="imu"), "sensor 'imu': name clashes with a top-level table"),
    (_bad(name="gate_probability"), "name clashes with a key of .filter."),
    (_bad(for_chunk=None), "sensor 'altb': for_chunk must be a callable"),
    (_bad(enabled=None), "sensor 'altb': enabled must be a callable"),
    (_bad(key=""), "sensor 'altb': key must name the configuration key"),
    (_bad(kind="compiled"), "sensor 'altb': kind must be 'table' or 'imu'"),
    (_bad(draw=None), "sensor 'altb': a simulated sensor needs section, epochs, draw and readings; missing draw"),
    (_bad(start_states=len, states=None), "sensor 'altb': start_states without states"),
    (_bad(columns=("alt_m",)), "sensor 'altb': columns must name its table's columns, t_s first"),
    (_bad(frames=("ecef",)), "sensor 'altb': frames must be among"),
    (_bad(fast_path="gps_run"), "sensor 'altb': fast_path is only for the package's compiled sensors"),
    (_bad(replaces=("foo",)), "sensor 'altb': replaces 'foo'"),
    (_bad(infos=[toy.INFO]), "sensor 'altb': infos must be a tuple"),
    (_bad(infos=("altb",)), r"sensor 'altb': infos\[0\]: expected an irsfusion.catalog.MeasurementInfo"),
    (_bad(infos=(dataclasses.replace(toy.INFO, name="baro"),)), r"infos\[0\]: name 'baro' must be an identifier"),
    (_bad(infos=(toy.INFO, toy.INFO)), r"infos\[1\]: name 'altb' must be .* nor repeated"),
    (_bad(infos=(dataclasses.replace(toy.INFO, dim=2),)), r"infos\[0\]: dim must be an int >= 1 with one component"),
    (_bad(infos=(dataclasses.replace(toy.INFO, unit="ft"),)), r"infos\[0\]: .*'ft' has no column suffix"),
    (_bad(infos=(dataclasses.replace(toy.INFO, summary_key="a b"),)), r"infos\[0\]: summary_key must be an identifier"),
])
def test_a_bad_declaration_is_a_config_error_naming_the_sensor_and_key(decl, match):
    from irsfusion.config import ConfigError

    with pytest.raises(ConfigError, match=match):
        with registry.extended([decl]):
            pass
    assert registry.extension() == ()


def test_a_users_fields_are_an_allow_list_that_partitions_the_declaration():
    """Every Sensor field is either one a user's sensor may set (registry._USER_FIELDS) or one
    only the package's compiled sensors set (registry._PACKAGE_ONLY): a field added to Sensor
    must be put in one of them. Each package-only field set away from its default is refused
    with its message, and a field listed in neither (a declaration class with a new field) is
    refused for a user's sensor by default, while its default is accepted."""
    from irsfusion.config import ConfigError

    names = [f.name for f in dataclasses.fields(registry.Sensor)]
    user, package = set(registry._USER_FIELDS), set(registry._PACKAGE_ONLY)
    assert not user & package and sorted(user | package) == sorted(names)
    assert len(registry._USER_FIELDS) + len(registry._PACKAGE_ONLY) == len(names)  # none listed twice
    defaults = {f.name: f.default for f in dataclasses.fields(registry.Sensor)}
    for name in registry._PACKAGE_ONLY:
        d = defaults[name]
        value = "x" if d == "" else (("x",) if d == () else len)  # a non-default value of the field's kind
        with pytest.raises(ConfigError, match=f"sensor 'altb': {name} is only for the package's compiled sensors"):
            with registry.extended([_bad(**{name: value})]):
                pass
    future = dataclasses.make_dataclass("FutureSensor", [("future_path", str, dataclasses.field(default=""))],
                                        bases=(registry.Sensor,), frozen=True)
    base = {f.name: getattr(toy.SENSOR, f.name) for f in dataclasses.fields(registry.Sensor)}
    with registry.extended([future(**base)]):  # the new field at its default: accepted
        assert registry.extension()[0].name == "altb"
    with pytest.raises(ConfigError, match="sensor 'altb': future_path is only for the package's compiled sensors"):
        with registry.extended([future(**base, future_path="x")]):
            pass
    assert registry.extension() == ()


def test_two_declarations_of_one_name_and_a_non_declaration_are_refused():
    from irsfusion.config import ConfigError

    with pytest.raises(ConfigError, match="sensor 'altb': declared twice"):
        with registry.extended([toy.SENSOR, _bad(columns=("t_s", "alt_m", "x"))]):
            pass
    with pytest.raises(ConfigError, match="sensor 'altc': infos name the measurement 'altb' that sensor 'altb'"):
        with registry.extended([toy.SENSOR, _bad(name="altc")]):
            pass
    with pytest.raises(TypeError, match="sensors: expected irsfusion.measurements.registry.Sensor"):
        with registry.extended(["altb"]):
            pass


def test_a_user_table_missing_its_columns_is_an_error_naming_the_sensor():
    """A table given for a user sensor is checked against its declared columns when the filter
    takes it (the stepped filter's update, the batch filter's chunk): ValueError naming both."""
    import pandas as pd

    from irsfusion.stepfilter import AidedFilter

    nav0 = dict(lat_deg=45.0, lon_deg=7.0, alt_m=300.0, vn_mps=0.0, ve_mps=0.0, vd_mps=0.0, roll_deg=0.0,
                pitch_deg=0.0, yaw_deg=0.0)
    f = AidedFilter(nav0, 0.0, 100.0, "navigation", filter={"altb": {"enabled": True}}, sensors=[toy.SENSOR])
    assert f.setup.layout.names()[-1] == "ALTB" and "altb" not in registry.sensors()
    f.propagate(0.01, [0.0, 0.0, 0.0], [0.0, 0.0, -9.8 * 0.01])
    with pytest.raises(ValueError, match="missing column.s. alt_m .the altb table: t_s, alt_m"):
        f.update("altb", {"t_s": 0.01, "height_m": 300.0})
    with registry.extended([toy.SENSOR]):
        with pytest.raises(ValueError, match="sensor 'altb': its table is missing column.s. alt_m"):
            registry.check_table(toy.SENSOR, pd.DataFrame({"t_s": [1.0]}))


def test_tight_gnss_is_the_registrys_gnss_sensor_and_replaces_the_fixes():
    """The registry line ``gnss``: its declaration's hooks, and while its table is in the
    filter's mapping the loose fixes ``gps`` are dropped (registry.replaced, applied in
    navigator.chunk_measurements for every caller); without it the mapping is unchanged."""
    import types

    import pandas as pd

    from irsfusion.measurements import gnss_tight

    s = registry.sensor("gnss")
    assert s is gnss_tight.SENSOR and s.kind == "table" and s.replaces == ("gps",)
    assert set(s.frames) == {"ned", "wander"} and s.states is not None and s.simulate is not None
    assert "gnss" not in registry.log_sensors()  # its table is the measurement, not a log
    fixes = pd.DataFrame({"t_s": [1.0]})
    setup = types.SimpleNamespace(cfg=None)
    assert registry.replaced(setup, {"gps": fixes, "gnss": object()})["gps"] is None
    assert registry.replaced(setup, {"gps": fixes, "gnss": None})["gps"] is fixes


def test_monte_carlo_workers_get_the_users_sensor(toy_compare):
    """``monte_carlo(..., sensors=)`` on one spawned worker process: the declaration travels with
    each task (montecarlo.scoped_task; it pickles by reference to tests/_toy_bias_sensor.py), so
    the worker's run 0 (seed = the scenario's) is the in-process toy run bit for bit (its aided
    errors and sigmas on the campaign grid), the covariance analysis includes the toy's bias
    state (its vertical sigma below the run without the toy), and a declaration with a lambda
    hook is refused before any worker starts, naming the sensor."""
    import irsfusion
    from irsfusion.config import ConfigError
    from irsfusion.covariance import covariance_analysis
    from irsfusion.montecarlo import reduce_run

    res = toy_compare.raw
    mc = irsfusion.monte_carlo(_toy_mapping(), runs=1, workers=1, sensors=[toy.SENSOR], quiet=True)
    camp = mc.raw
    assert camp.meta["executor"] == "local" and camp.meta["workers"] == 1
    ref = reduce_run(res.sim, res.free, res.aided, 1.0)
    assert np.array_equal(camp.err_aided[0], ref.err_aided) and np.array_equal(camp.sd_aided[0], ref.sd_aided)
    # the worker's covariance analysis with the toy equals the toy filter's own sigma (the
    # analysis and the filter run the same models: ratio 1 to the filter's gating, 1e-3), and
    # the toy's height aiding shows in it: its vertical sigma below the analysis without the toy
    cols = [c for c in camp.covariance.columns if c.startswith("aided_sd_")]
    cov = camp.covariance[cols].to_numpy()
    sd = camp.sd_aided[0]
    assert np.abs(np.median(cov[10:] / sd[10:], axis=0) - 1.0).max() < 1e-3
    # its measurement in the campaign's NIS statistics (Sensor.infos, read in the worker): the
    # mc_nis columns and the summary's entry with its texts; the count is the in-process run's
    # altb updates and the band chi2.ppf(0.025 / 0.975, n) / n of that count at dimension 1
    from scipy.stats import chi2

    n_alt = int((res.aided.innovations.sensor == "altb").sum())
    assert {"nis_altb_mean", "nis_altb_count", "nis_altb_lo", "nis_altb_hi"} <= set(mc.tables["mc_nis"].columns)
    assert int(mc.tables["mc_nis"]["nis_altb_count"].sum()) == n_alt
    e = mc.summary["nis"]["altb"]
    assert e["dim"] == 1 and e["count"] == n_alt and e["title"] == "Biased altimeter"
    assert e["bounds95_overall"] == pytest.approx([chi2.ppf(0.025, n_alt) / n_alt, chi2.ppf(0.975, n_alt) / n_alt])
    inn = res.aided.innovations
    assert e["mean"] == pytest.approx(float(inn.nis[inn.sensor == "altb"].mean()), rel=1e-12)
    sc0 = res.sim.scenario
    plain = covariance_analysis(sc0.replace(sensors=(), filter=dataclasses.replace(sc0.filter, sensors=())), None, 1.0)
    d0 = plain["aided_sd_down_m"].to_numpy()[10:]
    assert np.median(cov[10:, 2] / d0) < 0.95  # measured 0.916
    assert "altb" not in registry.sensors()
    with pytest.raises(ConfigError, match="sensor 'altb': its declaration cannot be sent to Monte Carlo worker"):
        irsfusion.monte_carlo(_toy_mapping(), runs=1, workers=1, sensors=[_bad(enabled=lambda cfg: True)],
                              quiet=True)


def _readings_without_alt(sec, sc, truth, idx, draws):
    import pandas as pd

    return pd.DataFrame({"t_s": truth.t[idx], "height_m": truth.alt[idx]})


def test_a_user_simulator_whose_table_lacks_its_columns_is_refused_naming_the_sensor():
    """The simulator's readings are checked against the declared columns when they are made
    (registry.simulate_sensors, simulate_tables), before any filter sees them; 30 s of the short flight."""
    import irsfusion

    data = _toy_mapping()
    data["segment"] = [dict(data["segment"][0], duration_s=30.0)]
    data["gps"].pop("outages")
    with pytest.raises(ValueError, match="sensor 'altb': its table is missing column.s. alt_m"):
        irsfusion.simulate_scenario(data, sensors=[_bad(readings=_readings_without_alt)], quiet=True)
    assert registry.extension() == ()


def test_the_stepped_filter_with_the_users_sensor_equals_the_batch_run(toy_compare):
    """``AidedFilter.from_simulation(sim, sensors=[SENSOR])`` stepped by the caller over the first
    20 s (1000 IMU intervals, the GPS, baro and toy readings of each) equals the batch toy run to
    test_stepfilter's tolerance (1e-9 relative on the sigmas, the bias state's included; the
    same kernels in the same order), its layout ending with the toy's ALTB."""
    import irsfusion
    from irsfusion.navigator import measurements_in

    res = toy_compare.raw
    sim = res.sim
    f = irsfusion.AidedFilter.from_simulation(sim, sensors=[toy.SENSOR])
    assert f.setup.layout.names() == res.aided.setup.layout.names()
    t, dth, dv = sim.truth.t, sim.imu.dtheta, sim.imu.dv
    n = 1000
    sd, est = [], []
    for k in range(1, n + 1):
        f.propagate(t[k], dth[k - 1], dv[k - 1])
        for name, table in (("gps", sim.gps), ("baro", sim.baro), ("altb", sim.sensors["altb"][list(toy.COLUMNS)])):
            rows = measurements_in(table, t[k - 1:k + 1])
            if len(rows):
                f.update(name, rows)
        sd.append(f.sd)
        est.append(f.x_sensor)
    ib = f.setup.layout.block("ALTB").start
    np.testing.assert_allclose(np.array(sd), res.aided.sd[1:n + 1], rtol=1e-9, atol=0)
    np.testing.assert_allclose(np.array(est)[:, ib], res.aided.est[1:n + 1, ib], rtol=1e-9, atol=1e-12)
    assert res.aided.sd[n, ib] < 0.9 * 10.0  # the bias is being observed within the 20 s


def test_the_reserved_names_are_the_loaders_own():
    """catalog.TOP_LEVEL_TABLES / FILTER_KEYS (the names a user's sensor may not take, kept in the
    catalog so the registry imports no higher layer) are exactly the loaders' own keys."""
    from irsfusion import catalog
    from irsfusion.scenario import _ROUTE_TOP_KEYS
    from irsfusion.recorded.runfile import _TOP_KEYS as RUN_KEYS
    from irsfusion.scenario import _TOP_KEYS as SC_KEYS, FilterConfig

    assert set(catalog.TOP_LEVEL_TABLES) == set(SC_KEYS) | set(_ROUTE_TOP_KEYS) | set(RUN_KEYS)
    assert catalog.FILTER_KEYS == tuple(f.name for f in dataclasses.fields(FilterConfig))


# ---- the user sensor's outputs: its measurement's texts and its state's columns ------------------


def test_a_user_sensors_generic_state_is_written_in_aided_csv(toy_compare):
    """aided.csv of the toy run ends with its bias state, ``altb_m`` / ``sd_altb_m`` (state.aux_block
    ``unit="m"``, columns.state_columns) after the package's columns, unchanged (AIDED_COLUMNS
    first, in order): on every output row they are the filter's own estimate and sigma of the
    ALTB state (the same numbers, no unit conversion: the block is declared in metres)."""
    from irsfusion.frames import AIDED_COLUMNS

    res = toy_compare.raw
    df = toy_compare.tables["aided"]
    assert tuple(df.columns[:len(AIDED_COLUMNS)]) == AIDED_COLUMNS
    assert list(df.columns[len(AIDED_COLUMNS):]) == ["altb_m", "sd_altb_m"]
    ib = res.aided.setup.layout.block("ALTB").start
    rows = np.searchsorted(res.aided.t, df["t_s"].to_numpy())
    assert len(df) > 100 and np.array_equal(res.aided.t[rows], df["t_s"].to_numpy())
    assert np.array_equal(df["altb_m"].to_numpy(), res.aided.est[rows, ib])
    assert np.array_equal(df["sd_altb_m"].to_numpy(), res.aided.sd[rows, ib])
    assert 0.0 < df["sd_altb_m"].iloc[-1] < df["sd_altb_m"].iloc[0] == pytest.approx(10.0)  # P0 sigma 10 m, observed


def test_generic_block_columns_are_named_from_the_declaration():
    """columns.state_columns: ``<name>[_<axis>][_<unit suffix>]`` in lower case, one unit per
    component if given so, the declared columns as given; a unit without a column suffix, a wrong
    count of columns and a column taken by another are ValueErrors naming the block."""
    from irsfusion import columns, frames

    assert columns.state_columns(state.aux_block("ALTB", unit="m")) == (("altb_m", "sd_altb_m"),)
    assert columns.state_columns(state.aux_block("GMX")) == (("gmx", "sd_gmx"),)
    clk = state.aux_block("CLKX", 2, ("b", "d"), unit=("m", "m/s"))
    assert columns.state_columns(clk) == (("clkx_b_m", "sd_clkx_b_m"), ("clkx_d_mps", "sd_clkx_d_mps"))
    named = state.aux_block("CLKY", 2, ("b", "d"), unit=("m", "m/s"), columns=("clock_bias_m", "clock_drift_mps"))
    assert columns.state_columns(named) == (("clock_bias_m", "sd_clock_bias_m"), ("clock_drift_mps", "sd_clock_drift_mps"))
    with pytest.raises(ValueError, match="'ALTC'.*'ft' has no column suffix"):
        state.aux_block("ALTC", unit="ft")
    with pytest.raises(ValueError, match="aux state block 'X4': unit must be one string or 2 strings"):
        state.aux_block("X4", 2, unit=("m",))
    with pytest.raises(ValueError, match="aux state block 'X5': columns must be 2 distinct identifiers"):
        state.aux_block("X5", 2, columns=("a", "a"))
    lay = state.layout_from_blocks(state.NAV_ERROR + state.IMU_BIAS + (state.BARO,)
                                   + (state.aux_block("BAD", columns=("baro_bias_m",)),))
    est = np.zeros((2, lay.n))
    with pytest.raises(ValueError, match="aux state block 'BAD': its aided.csv column 'baro_bias_m' is taken"):
        frames.aux_columns(est, est, lay, frames.AIDED_COLUMNS)


def test_a_user_sensors_nis_page_has_its_title_and_chi_square_band(toy_compare, tmp_path):
    """The report of the toy run's output directory, built outside the sensor's scope (a later
    ``irsfusion report DIR``): summary.json records the sensor's ``infos``
    (``aided.measurement_info``), so its NIS panel is titled by the declared title and drawn
    against the 95 % chi-square band of its declared dimension, chi2.ppf(0.025 / 0.975, 1) (scipy,
    an independent implementation of the report's own formula), and its innovation panel names
    the declared component and unit."""
    from scipy.stats import chi2

    from irsfusion.report.data import load_run
    from irsfusion.report.health_pages import health_innovations, health_nis

    assert toy_compare.summary["aided"]["measurement_info"]["altb"] == {
        "title": "Biased altimeter", "phrase": "biased altimeter height", "dim": 1, "unit": "m",
        "components": ["height"], "summary_key": "altb"}
    toy_compare.write(tmp_path / "run")
    assert "altb" not in registry.sensors()
    run = load_run(tmp_path / "run")
    fig = health_nis(run)
    ax = [a for a in fig.axes if a.get_title(loc="left").startswith("NIS, Biased altimeter\n")]
    assert len(ax) == 1
    lo, hi = chi2.ppf(0.025, 1), chi2.ppf(0.975, 1)
    labels = [t.get_text() for t in ax[0].get_legend().get_texts()]
    assert f"χ²(1) 95 % band [{lo:.3g}, {hi:.3g}]" in labels and "expected mean 1" in labels
    assert "Biased altimeter" in [t.get_text() for t in fig.axes[-1].get_xticklabels()]
    fig = health_innovations(run)
    titles = [a.get_title(loc="left") for a in fig.axes]
    assert any(t.startswith("Biased altimeter innovation, height") for t in titles)
    assert "height (m)" in [a.get_ylabel() for a in fig.axes]
