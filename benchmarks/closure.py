"""Perfect-sensor closure and free-inertial figures quoted in the README.

    python benchmarks/closure.py

For each flight scenario: ideal IMU from the true initial state (the mechanization's own
algorithmic error against the truth generator), then the scenario's IMU preset."""

import numpy as np

from irsfusion.pipeline import run_free_inertial
from irsfusion.scenario import load_scenario
from irsfusion.simulate import simulate
from irsfusion.sensors.imu import load_imu_spec
from irsfusion.timebase import epoch_index


def at(res, t_s):
    k = min(int(epoch_index(res.t, t_s)), len(res.t) - 1)
    e = res.err["pos"]
    hor = np.hypot(e[: k + 1, 0], e[: k + 1, 1])
    return res.t[k], hor.max(), np.abs(e[: k + 1, 2]).max()


def main():
    for name in ("algiers", "thesis_tab_iv1"):
        sc = load_scenario(name)
        ideal = run_free_inertial(simulate(sc, imu_spec=load_imu_spec("ideal")))
        for t_s in sorted({min(1800.0, sc.duration_s), sc.duration_s}):
            t, h, v = at(ideal, t_s)
            print(f"{name:<15s} ideal IMU   max error over the first {t / 60:5.1f} min: horizontal {h:.4f} m, vertical {v:.4f} m")
        free = run_free_inertial(simulate(sc))
        s = free.summary
        print(f"{name:<15s} {sc.imu.spec:<10s}  horizontal RMS {s['horizontal_error_m']['rms']:.0f} m, final "
              f"{s['horizontal_error_m']['final']:.0f} m, drift {s['drift_nmi_per_h']:.1f} NM/h; vertical final "
              f"{s['vertical_error_m']['final']:.0f} m; attitude final {s['attitude_error_deg']['final']:.3f} deg")


if __name__ == "__main__":
    main()
