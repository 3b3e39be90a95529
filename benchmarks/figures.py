"""Aided-navigation figures quoted in the README (accuracy, consistency, grid cost).

    python benchmarks/figures.py            # default scenario + 50-run consistency campaign
"""

import dataclasses

import numpy as np
from scipy.stats import chi2

from irsfusion import earth, trajectory
from irsfusion.pipeline import aided_from_sim, run_compare
from irsfusion.scenario import load_scenario
from irsfusion.simulate import simulate
from irsfusion.timebase import epoch_index


def gps_fix_rms(sim):
    g = sim.gps
    idx = epoch_index(sim.truth.t, g.t_s.to_numpy())
    dn, de, dd = earth.local_ned_offset(np.radians(g.lat_deg.to_numpy()), np.radians(g.lon_deg.to_numpy()),
                                        g.alt_m.to_numpy(), sim.truth.lat[idx], sim.truth.lon[idx], sim.truth.alt[idx])
    return float(np.sqrt(np.mean(dn**2 + de**2))), float(np.sqrt(np.mean(dd**2)))


def default_flight():
    sc = load_scenario(None)
    for em in ("psi", "phi"):
        r = run_compare(sc, error_model=em)
        a, f = r.summary["aided"], r.summary["free"]
        c = r.summary["components"]["aided"]
        print(f"[{em}] aided horizontal RMS {a['horizontal_error_m']['rms']:.3f} m, max {a['horizontal_error_m']['max']:.2f} m; "
              f"vertical RMS {a['vertical_error_m']['rms']:.3f} m; velocity RMS {a['velocity_error_mps']['rms']:.3f} m/s; "
              f"attitude RMS {a['attitude_error_deg']['rms']:.4f} deg (roll {c['roll_deg']['rms']:.4f}, pitch "
              f"{c['pitch_deg']['rms']:.4f}, yaw {c['yaw_deg']['rms']:.4f})")
        print(f"[{em}] free horizontal RMS {f['horizontal_error_m']['rms']:.0f} m, max {f['horizontal_error_m']['max']:.0f} m, "
              f"vertical RMS {f['vertical_error_m']['rms']:.0f} m, attitude RMS {f['attitude_error_deg']['rms']:.3f} deg; "
              f"ratio free/aided horizontal RMS {f['horizontal_error_m']['rms'] / a['horizontal_error_m']['rms']:.0f}")
        print(f"[{em}] NEES mean {a['nees_mean']:.2f} (band {a['nees_bounds95'][0]:.2f}-{a['nees_bounds95'][1]:.2f}), "
              f"pos/vel/att {a['nees_pos_mean']:.2f}/{a['nees_vel_mean']:.2f}/{a['nees_att_mean']:.2f}; within 3 sigma "
              f"{100 * a['frac_within_3sigma']:.2f} %; GPS {a['gps_accepted']}/{a['gps_rejected']}, baro "
              f"{a['baro_accepted']}/{a['baro_rejected']} accepted/rejected; NIS gps_pos {a['nis_gps_pos_mean']:.2f}, "
              f"gps_vel {a.get('nis_gps_vel_mean', float('nan')):.2f}, baro {a['nis_baro_mean']:.2f}")
        for o in r.summary["outage_stats"]:
            print(f"[{em}] outage {o['start_s']:.0f}+{o['duration_s']:.0f} s: horizontal {o['hor_err_end_m']:.2f} m, "
                  f"vertical {o['ver_err_end_m']:.2f} m at its end, reconverged in {o['reconverge_s']:.1f} s")
    h, v = gps_fix_rms(r.sim)
    print(f"GPS fixes' own error: horizontal RMS {h:.2f} m, vertical RMS {v:.2f} m")
    ar, sim = r.aided, r.sim
    lay = ar.setup.layout
    z = np.concatenate([(ar.est[-1, lay.BG] - sim.imu.gyro_bias_radps[-1]) / ar.sd[-1, lay.BG],
                        (ar.est[-1, lay.BA] - sim.imu.accel_bias_mps2[-1]) / ar.sd[-1, lay.BA]])
    print(f"final bias errors / sigma (gyro xyz, accel xyz): {np.round(z, 2)}")
    for cov in (0.1, 1.0):
        cfg = dataclasses.replace(sc.filter, cov_interval_s=cov)
        s = aided_from_sim(sim, cfg).summary
        print(f"covariance grid {cov:g} s: horizontal RMS {s['horizontal_error_m']['rms']:.3f} m, vertical "
              f"{s['vertical_error_m']['rms']:.3f} m, NEES {s['nees_mean']:.2f}")


def consistency(n_runs=50):
    sc = load_scenario("short")
    truth = trajectory.generate(sc.initial, sc.segments, sc.dt)
    nees, inside = [], []
    for i in range(n_runs):
        ar = aided_from_sim(simulate(sc, seed=sc.seed + i, truth=truth), sc.filter)
        nees.append(ar.health[["nees", "nees_pos", "nees_vel", "nees_att"]].to_numpy())
        inside.append(ar.summary["frac_within_3sigma"])
    an = np.mean(nees, axis=0)
    lo, hi = chi2.ppf([0.025, 0.975], 9 * n_runs) / n_runs
    lo3, hi3 = chi2.ppf([0.025, 0.975], 3 * n_runs) / n_runs
    frac = np.mean((an[:, 0] >= lo) & (an[:, 0] <= hi))
    print(f"{n_runs} runs of 'short': ANEES {an[:, 0].mean():.2f} (band {lo:.2f}-{hi:.2f}), pos/vel/att "
          f"{an[:, 1].mean():.2f}/{an[:, 2].mean():.2f}/{an[:, 3].mean():.2f} (band {lo3:.2f}-{hi3:.2f}), "
          f"{100 * frac:.0f} % of epochs inside the band, {100 * np.mean(inside):.2f} % of position errors within 3 sigma")


if __name__ == "__main__":
    default_flight()
    consistency()
