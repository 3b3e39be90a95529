"""Tight vs loose vs SPP on the real handheld walk (rtkexplorer_walk0827): the run file's MEMS IMU
with the u-blox log's pseudoranges and Doppler, the figures of docs/gnss.md.

    python benchmarks/gnss_walk_tight.py

SPP (GPS L1 C/A + Galileo E1C), the tight filter on the same observations
(irsfusion.gnss.logtight, GPS + Galileo with the inter-system bias state, on one clock, and with
the ISB and range-bias states for both systems; GPS alone with the per-satellite
range-bias states; four GPS satellites only, beside the SPP of those four) and the
loose filter on the SPP fixes, all scored at the GNSS
epochs after the navigation start against NAV-PVT (the receiver's RTK solution, ellipsoidal
heights): RMS, the constant offset (the reference's, docs/gnss.md) and the scatter about it.
"""

import os
import sys
import time
from pathlib import Path

from benchrow import shared_dir

ROOT = Path(__file__).resolve().parents[1]
FOUR = ("G10", "G23", "G27", "G32")  # four GPS satellites: an exactly determined snapshot fix
WEAK = ("G08", "G18", "G24")  # the CNAV-only satellites: C/N0 35-38 dB-Hz, low



def main():
    os.environ.setdefault("IRSFUSION_SHARED", str(shared_dir()))
    from irsfusion.gnss import logtight, spp, ubx
    from irsfusion.gnss.evaluate import error_summary, reference_errors

    t0 = time.perf_counter()
    log = ubx.read_ubx(shared_dir() / "data" / "rtkexplorer_walk0827" / "gnss_1730.ubx")
    res = spp.run_spp(log["obs"], log["ephemerides"], spp.SppConfig(), klobuchar=log["klobuchar"])
    runfile = ROOT / "examples" / "rtkexplorer_walk0827.toml"
    ge = logtight.run_log_tight(runfile, log, res)  # GPS + Galileo with the inter-system bias state
    ge1 = logtight.run_log_tight(runfile, log, res, isb=False)  # GPS + Galileo on one clock
    from irsfusion.sensors.gnss_raw import GnssConfig

    ge_rb = logtight.run_log_tight(runfile, log, res, gnss_cfg=GnssConfig(doppler_sigma_mps=0.1, range_bias_states=True))
    g = logtight.run_log_tight(runfile, log, res, systems=("G",))
    g4 = logtight.run_log_tight(runfile, log, res, sats=FOUR)
    strong = [x for x in log["ephemerides"].satellites if x not in WEAK]
    gs = logtight.run_log_tight(runfile, log, res, sats=strong)
    obs4 = log["obs"][log["obs"]["sat"].isin(FOUR)]
    res4 = spp.run_spp(obs4, log["ephemerides"], spp.SppConfig(signals=("L1CA",)), klobuchar=log["klobuchar"])
    ep4 = res4.solutions[res4.solutions["t_gps_s"] > ge["tight"]["t_gps_s"].iloc[0] + 1.0]
    sol = res.solutions
    ep = sol[sol["t_gps_s"] > ge["tight"]["t_gps_s"].iloc[0] + 1.0]  # after the navigation start
    rows = [("SPP GPS+Galileo", ep, None), ("loose on the SPP fixes", logtight.at_epochs(ge["loose"], ep["t_gps_s"]), None),
            ("tight GPS+Galileo, ISB", logtight.at_epochs(ge["tight"], ep["t_gps_s"]), ge["innovations"]),
            ("tight GPS+Galileo, one clock", logtight.at_epochs(ge1["tight"], ep["t_gps_s"]), ge1["innovations"]),
            ("tight GPS+Gal, ISB, RB+RBE", logtight.at_epochs(ge_rb["tight"], ep["t_gps_s"]), ge_rb["innovations"]),
            ("tight GPS only (RB states)", logtight.at_epochs(g["tight"], ep["t_gps_s"]), g["innovations"]),
            ("tight without G08 G18 G24", logtight.at_epochs(gs["tight"], ep["t_gps_s"]), gs["innovations"]),
            ("SPP 4 GPS satellites", ep4, None),
            ("tight 4 GPS satellites (RB)", logtight.at_epochs(g4["tight"], ep["t_gps_s"]), g4["innovations"])]
    print(f"{len(ep)} GNSS epochs after the navigation start; errors against NAV-PVT (RTK)")
    print(f"{'solution':<28s} {'H RMS':>6s} {'V RMS':>6s} {'mean N':>7s} {'mean E':>7s} {'mean D':>7s} "
          f"{'H scat':>6s} {'V scat':>6s} {'vH RMS':>7s} {'vV RMS':>7s} {'NIS':>5s} {'acc %':>6s}")
    for name, tab, inn in rows:
        s = error_summary(reference_errors(tab, log["pvt"]))
        nis = acc = float("nan")
        if inn is not None:
            gi = inn[inn["sensor"].astype(str).str.startswith("gnss")]
            nis, acc = float(gi["nis"].mean()), 100.0 * float(gi["accepted"].mean())
        print(f"{name:<28s} {s['h_rms_m']:>6.2f} {s['v_rms_m']:>6.2f} {s['mean_dn_m']:>7.2f} {s['mean_de_m']:>7.2f} "
              f"{s['mean_dd_m']:>7.2f} {s['h_rms_about_mean_m']:>6.2f} {s['v_rms_about_mean_m']:>6.2f} "
              f"{s['vel_h_rms_mps']:>7.3f} {s['vel_v_rms_mps']:>7.3f} {nis:>5.2f} {acc:>6.1f}")
    for name, r in (("GPS+Galileo", ge), ("GPS+Galileo, RB+RBE", ge_rb)):
        print(f"ISB (Galileo - GPS) of the tight filter at the end, {name}: {r['isb'][0]:+.2f} +- {r['isb'][1]:.2f} m")
    print(f"(SPP of 4 satellites: {len(ep4)} epochs solved, {len(res4.failed)} failed over the log; NIS: mean 2-dof NIS"
          f" of the satellite blocks; {time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    sys.exit(main())
