"""The sub-filter bank integrity monitor on the real handheld walk (rtkexplorer_walk0827: the
run file's MEMS IMU, the u-blox pseudoranges and Doppler; irsfusion.gnss.logintegrity), in the
configuration whose covariance bounds the walk's errors: GPS only with the per-satellite
range-bias states (the slow multipath as states) and a 38 dB-Hz C/N0 mask (``--config ge``: GPS +
Galileo on one clock without range-bias states, whose levels are too small and where the monitor
fires; ``ge_isb`` with the inter-system bias state; ``ge_rb_isb`` with the ISB and range-bias
states for both systems). The
clean walk (nothing may fire: the project's rule for a detector) and a pseudorange ramp added
to one real satellite (G10, tracked throughout) from 30 s after the navigation start, at each
rate given. Prints per run: detections, alerts, exclusions (time after the ramp start and
detector), the largest error / PL against NAV-PVT (the receiver's RTK, less its constant
offset: logintegrity.reference_offset), the clock jumps the
tight filter absorbed, and the bank's runs and seconds.

    python benchmarks/integrity_walk.py                 # clean, 1 m/s
    python benchmarks/integrity_walk.py --rates 0.5 1 2 5
"""

import argparse
import os
import time
from pathlib import Path

from benchrow import shared_dir

ROOT = Path(__file__).resolve().parents[1]
SAT, START_S = "G10", 30.0
# --config: g_rb GPS with range-bias states, 38 dB-Hz mask; ge GPS + Galileo on one clock, no
# range-bias states; ge_isb the same with the inter-system bias state; ge_rb_isb GPS + Galileo with
# the ISB and range-bias states for both systems (RB, RBE), 38 dB-Hz mask
CONFIGS = {"g_rb": {"systems": ("G",), "cn0_min_dbhz": 38.0}, "ge": {"isb": False}, "ge_isb": {},
           "ge_rb_isb": {"rb": True, "cn0_min_dbhz": 38.0}}



def _line(name, df, s, t_ramp):
    ex = ", ".join(f"{e['sat']} at +{e['t_s'] - t_ramp:.2f} s ({e['detector']})" for e in s["exclusions"]) or "none"
    f = s["faults"][0] if s["faults"] else {}
    print(f"{name:<14s} epochs {s['epochs']}, detections {s['detections']}, alerts {s['alerts']}, exclusions {ex}; "
          f"first detection +{f.get('detection_after_s')} s; max h/HPL {(df.h_err_m / df.hpl_m).max():.3f}, "
          f"v/VPL {(df.v_err_m / df.vpl_m).max():.3f}; HPL {df.hpl_m.median():.1f} m, VPL {df.vpl_m.median():.1f} m "
          f"(median); error > PL unalerted h {s['stanford']['horizontal']['error_above_pl_unalerted']} / v "
          f"{s['stanford']['vertical']['error_above_pl_unalerted']}; clock jumps {len(s['clock_jumps'])}; "
          f"{s['bank']['filter_runs']} runs {s['bank']['run_seconds']:.0f} s", flush=True)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rates", type=float, nargs="*", default=[1.0])
    ap.add_argument("--config", choices=tuple(CONFIGS), default="g_rb")
    a = ap.parse_args()
    os.environ.setdefault("IRSFUSION_SHARED", str(shared_dir()))
    from irsfusion.gnss import logintegrity, logtight, spp, ssbank, ubx
    from irsfusion.gnss.faults import GnssFault
    from irsfusion.sensors.gnss_raw import GnssConfig

    kw = dict(CONFIGS[a.config])
    if kw.pop("rb", False):  # range-bias states for both systems (state.RB, RBE), the walk's Doppler sigma
        kw["gnss_cfg"] = GnssConfig(doppler_sigma_mps=0.1, range_bias_states=True)

    t0 = time.perf_counter()
    log = ubx.read_ubx(shared_dir() / "data" / "rtkexplorer_walk0827" / "gnss_1730.ubx")
    res = spp.run_spp(log["obs"], log["ephemerides"], spp.SppConfig(), klobuchar=log["klobuchar"])
    runfile = ROOT / "examples" / "rtkexplorer_walk0827.toml"
    icfg = ssbank.IntegrityConfig(phase="npa")
    print(f"log and SPP {time.perf_counter() - t0:.0f} s")
    lt = logtight.prepare_log_tight(runfile, log, res, **kw)
    off = logintegrity.reference_offset(res, log["pvt"], float(lt.T[0]) + 1.0)
    print(f"satellites {' '.join(sorted(lt.obs.sat.unique()))}; reference offset N/E/D {off.round(2).tolist()} m")
    df, s, _ = logintegrity.run_log_integrity(lt, log["pvt"], icfg, (), off)
    _line("clean", df, s, float(lt.T[0]) + START_S)
    for r in a.rates:
        f = (GnssFault("ramp", START_S, SAT, rate_mps=r),)
        lt = logtight.prepare_log_tight(runfile, log, res, faults=f, **kw)
        df, s, _ = logintegrity.run_log_integrity(lt, log["pvt"], icfg, f, off)
        _line(f"ramp {r:g} m/s", df, s, float(lt.T[0]) + START_S)


if __name__ == "__main__":
    main()
