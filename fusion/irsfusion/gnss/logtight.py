"""Tightly coupled GNSS/INS on a recorded log: a run file's IMU (and its alignment) with the
pseudoranges and Doppler of a u-blox raw log, beside the SPP and the loose filter on the SPP
fixes of the same observations (the comparison of docs/gnss.md, "Tight coupling on the walk").

The tight measurement is :class:`irsfusion.measurements.gnss_tight.TightGnss` with the broadcast
ephemerides decoded from the log as its satellite source. Its observation table comes from the
SPP run (:func:`tight_observations`): the satellites the SPP used (healthy ephemeris, above the
mask), each pseudorange with the Klobuchar and Saastamoinen delays at the SPP position removed
(the tight model has no atmosphere term; at metres of position error the delays change by
millimetres), time-tagged at the true receive time rcvTow - b_SPP / c (the tight model computes
the transmit time from the receive time; rcvTow itself is 1.6 ms off on the walk, ~1 m of range
at 800 m/s of range rate). GPS and Galileo share the filter's one receiver clock: the receiver
aligns its constellations (the SPP's inter-system bias on the walk is -0.09 +- 0.52 m).

The filter starts from the SPP fix and Doppler velocity at the navigation start (P0 3 m / 5 m,
0.3 / 0.5 m/s), with the attitude of the run file's alignment.
"""

import dataclasses

import numpy as np
import pandas as pd

from ..state import ALT, LAT, LON, VD, VE, VN

WEEK_S = 604800.0


def tight_observations(spp_result, obs, systems=("G", "E"), signals=("L1CA", "E1C")):
    """TightGnss observations (``t_s`` GPS time of week of reception, ``sat``, ``pr_m`` with the
    modelled atmosphere removed, ``prr_mps``, ``cn0_dbhz``) of the satellites an SPP run used."""
    sol, res = spp_result.solutions, spp_result.residuals
    r = res.merge(sol[["epoch", "t_gps_s", "week"]], on="epoch")
    o = obs[obs["signal"].isin(signals)][["epoch", "sat", "pr_m", "prr_mps", "cn0_dbhz"]]
    r = r.merge(o, on=["epoch", "sat"])
    r = r[r["sat"].str[0].isin(systems)]
    r = r.assign(t_s=r["t_gps_s"] - r["week"] * WEEK_S, pr_m=r["pr_m"] - r["iono_m"] - r["tropo_m"])
    return r.sort_values(["t_s", "sat"])[["t_s", "sat", "pr_m", "prr_mps", "cn0_dbhz"]].reset_index(drop=True)


def _nav_table(T, fnav, week):
    return pd.DataFrame({"t_gps_s": T + week * WEEK_S, "lat_deg": np.degrees(fnav[:, LAT]),
                         "lon_deg": np.degrees(fnav[:, LON]), "height_m": fnav[:, ALT],
                         "vn_mps": fnav[:, VN], "ve_mps": fnav[:, VE], "vd_mps": fnav[:, VD]})


def _imu_arrays(rf):
    """Initialization (the run file's alignment) and the IMU increments from the navigation start."""
    from ..jitcache import kernel_array
    from ..recorded.initialize import head_need, initialize, read_head
    from ..recorded.inputs import load_inputs
    from ..recorded.truth import Truth

    inp = load_inputs(rf, None)
    truth = Truth(inp.truth) if inp.truth is not None and len(inp.truth) else None
    head, _, _ = read_head(inp.chunks, head_need(rf, inp.gps))
    init = initialize(rf, head, inp.gps, truth)
    c, j0 = inp.whole, init.j0
    th, dv, dt = (kernel_array(a[j0:]) for a in (c.dtheta, c.dv, c.dt))
    T = np.concatenate([[c.t[j0 - 1] if j0 > 0 else float(head.T[0])], c.t[j0:]])
    return init, T, th, dv, dt


def _spp_start(nav0, sol, t0):
    """nav0 with position and velocity of the SPP at t0 (GPS time of week)."""
    nav = np.array(nav0, float)
    t = sol["t_gps_s"].to_numpy() - sol["week"].to_numpy() * WEEK_S
    nav[LAT] = np.radians(np.interp(t0, t, sol["lat_deg"]))
    nav[LON] = np.radians(np.interp(t0, t, sol["lon_deg"]))
    nav[ALT] = np.interp(t0, t, sol["height_m"])
    for k, c in ((VN, "vn_mps"), (VE, "ve_mps"), (VD, "vd_mps")):
        nav[k] = np.interp(t0, t, sol[c])
    return nav


@dataclasses.dataclass(frozen=True)
class LogTight:
    """What a tight run on a recorded log needs (:func:`prepare_log_tight`): the run file, its
    IMU increments from the navigation start (T GPS time of week), the start state nav0 and its
    sigmas (cfg0), the tight observations, the catalogue, the clock preset and the GPS week."""

    rf: object
    init: object
    T: np.ndarray
    th: np.ndarray
    dv: np.ndarray
    dt: np.ndarray
    nav0: np.ndarray
    cfg0: object
    obs: pd.DataFrame
    gcfg: object
    clock: str
    week: int
    ephemerides: object
    isb: bool = True  # an inter-system bias state when the observations hold GPS and Galileo


def _systems(lt: LogTight, obs) -> tuple:
    """The systems of the tight filter's layout (gnss_tight.tight_states): those of the observations,
    or GPS alone (one clock for both, no ISB state) with ``lt.isb`` off."""
    present = tuple(sorted(set(obs["sat"].astype(str).str[:1]), key="GE".find))
    return present if lt.isb else ("G",)


def prepare_log_tight(runfile, log, spp_result, gnss_cfg=None, clock="tcxo", systems=("G", "E"), sats=None,
                      cn0_min_dbhz=0.0, faults=(), isb=True, fault_where=("recorded log", "[[gnss_fault]]")) -> LogTight:
    """The inputs of :func:`run_log_tight`'s tight filter. ``faults``: :class:`gnss.faults.GnssFault`
    added to the recorded pseudoranges (a ramp on one real satellite, ...), their ``start_s`` in
    seconds after the navigation start (T[0]). ``isb``: with GPS and Galileo observations, an
    inter-system bias state (gnss_tight.ISB); off, both systems share the one receiver clock.
    ``fault_where``: (source, table) named by the error of a fault on an untracked satellite."""
    from ..recorded.runfile import load_runfile
    from ..sensors.gnss_raw import GnssConfig
    from .faults import apply_faults

    rf = runfile if not isinstance(runfile, (str, bytes)) and hasattr(runfile, "imu_spec") else load_runfile(runfile)
    # Doppler 0.1 m/s: the receiver's median sigma_prr on the walk; range-bias states cover GPS only
    gps_only = tuple(systems) == ("G",) or (sats is not None and all(x[0] == "G" for x in sats))
    gcfg = gnss_cfg or GnssConfig(doppler_sigma_mps=0.1, range_bias_states=gps_only)
    init, T, th, dv, dt = _imu_arrays(rf)
    sol = spp_result.solutions
    nav0 = _spp_start(init.nav0, sol, float(T[0]))
    cfg0 = dataclasses.replace(init.cfg, init_pos_sd_m=(3.0, 3.0, 5.0), init_vel_sd_mps=(0.3, 0.3, 0.5))
    obs = tight_observations(spp_result, log["obs"], systems)
    if sats is not None:
        obs = obs[obs["sat"].isin(list(sats))].reset_index(drop=True)
    obs = obs[obs["cn0_dbhz"] >= cn0_min_dbhz]
    obs = obs[obs["t_s"] > T[0] + 1e-3].reset_index(drop=True)
    if faults:
        obs = apply_faults(obs, [dataclasses.replace(f, start_s=f.start_s + float(T[0])) for f in faults], *fault_where)
    return LogTight(rf, init, T, th, dv, dt, nav0, cfg0, obs, gcfg, clock, int(sol["week"].iloc[0]),
                    log["ephemerides"], isb)


def tight_run(lt: LogTight, obs=None):
    """The tight filter of a prepared log on ``obs`` (default all of lt.obs; a subset leaves
    satellites out: the integrity bank's sub-filters). Returns (nav (n+1, 10), sd (n+1, n_states),
    innovations, the setup, the TightGnss measurement)."""
    nav, sd, _, innov, setup, tight = tight_run_est(lt, obs)
    return nav, sd, innov, setup, tight


def tight_run_est(lt: LogTight, obs=None):
    """:func:`tight_run` with the sensor-error estimates: (nav, sd, est (n+1, n_states),
    innovations, setup, TightGnss)."""
    from ..gnss.clock import clock_preset
    from ..measurements import gnss_tight, registry
    from ..navframe import from_ned, to_ned
    from ..navigator import aided_start, filter_setup, run_aided_chunk

    obs = lt.obs if obs is None else obs
    rf, T, th, dv, dt = lt.rf, lt.T, lt.th, lt.dv, lt.dt
    fr = rf.frame  # [nav] frame: the tight rows are written for both (measurements.gnss_tight)
    tight = gnss_tight.TightGnss(obs, lt.ephemerides, lt.gcfg, rf.gps.lever_arm_m, 0.0)
    tight.clock = clock_preset(lt.clock)
    tight.systems = _systems(lt, lt.obs)  # of all the log's observations: a subset keeps the layout
    # the registry's "gnss" sensor: its table is the measurement, its states the clock (range biases, ISB)
    tables = {"gnss": tight}
    setup = registry.compose_states(filter_setup(lt.cfg0, rf.imu_spec, None, rf.baro_spec, frame=fr), tables)
    st0, setup = registry.start_states(aided_start(T, th, dv, dt, from_ned(lt.nav0, fr), setup), setup, tables, T[0])
    fnav, sd, est, innov, _, _ = run_aided_chunk(T, th, dv, dt, st0, setup, None, None, rf.gps.lever_arm_m,
                                                 lt.init.cfg.gps_velocity, final=True, tables=tables)
    return to_ned(fnav, fr)[0], sd, est, innov, setup, tight


def run_log_tight(runfile, log, spp_result, gnss_cfg=None, clock="tcxo", systems=("G", "E"),
                  loose_sigmas=(1.2, 2.9, 0.2), sats=None, cn0_min_dbhz=0.0, faults=(), isb=True):
    """Tight and loose GNSS/INS of a recorded run (module docstring). ``log`` the
    :func:`irsfusion.gnss.ubx.read_ubx` output, ``spp_result`` its :func:`spp.run_spp`;
    ``loose_sigmas`` (horizontal m, vertical m, velocity m/s) the loose filter's fix sigmas
    (the SPP's scatter on the walk); ``sats`` a subset of satellites for the tight filter (a
    partial sky: fewer than the SPP needs); ``faults`` injected into the tight filter's
    pseudoranges (:func:`prepare_log_tight`). Returns {"tight": nav table, "loose": nav table,
    "innovations": the tight run's, "gnss_cfg": the catalogue used, "isb": the inter-system bias
    estimate and sigma at the end (m; None without the ISB state)}. ``isb``: :func:`prepare_log_tight`."""
    from ..navframe import from_ned, to_ned
    from ..navigator import aided_start, filter_setup, run_aided_chunk

    lt = prepare_log_tight(runfile, log, spp_result, gnss_cfg, clock, systems, sats, cn0_min_dbhz, faults, isb)
    rf, T, th, dv, dt, week = lt.rf, lt.T, lt.th, lt.dv, lt.dt, lt.week
    fnav, sd_t, est_t, innov, setup_t, _ = tight_run_est(lt)
    k_isb = setup_t.layout.block("ISB")
    isb_end = None if k_isb is None else (float(est_t[-1, k_isb.start]), float(sd_t[-1, k_isb.start]))
    sol = spp_result.solutions
    t_sol = sol["t_gps_s"].to_numpy() - week * WEEK_S
    fix = pd.DataFrame({"t_s": t_sol, "lat_deg": sol["lat_deg"], "lon_deg": sol["lon_deg"], "alt_m": sol["height_m"],
                        "vn_mps": sol["vn_mps"], "ve_mps": sol["ve_mps"], "vd_mps": sol["vd_mps"]})
    fix = fix[fix["t_s"] > T[0] + 1e-3].reset_index(drop=True)
    sh, sv, svel = loose_sigmas
    gspec = dataclasses.replace(rf.gps_spec, sigma_h_m=sh, sigma_v_m=sv, sigma_vel_mps=svel, velocity=True,
                                gm_sigma_h_m=0.0, gm_sigma_v_m=0.0, gm_tau_s=0.0)
    fr = rf.frame
    setup_l = filter_setup(lt.cfg0, rf.imu_spec, gspec, rf.baro_spec, frame=fr)
    fl = run_aided_chunk(T, th, dv, dt, aided_start(T, th, dv, dt, from_ned(lt.nav0, fr), setup_l), setup_l, fix, None,
                         rf.gps.lever_arm_m, True, final=True)[0]
    fl = to_ned(fl, fr)[0]
    return {"tight": _nav_table(T, fnav, week), "loose": _nav_table(T, fl, week), "innovations": innov,
            "gnss_cfg": lt.gcfg, "isb": isb_end}


def at_epochs(nav, t_gps_s):
    """A navigation table interpolated to the given times (the GNSS epochs)."""
    tn = nav["t_gps_s"].to_numpy()
    out = pd.DataFrame({k: np.interp(t_gps_s, tn, nav[k]) for k in nav.columns if k != "t_gps_s"})
    out.insert(0, "t_gps_s", np.asarray(t_gps_s, float))
    return out
