"""tune --em on the shared rtkexplorer drive (issue 23; docs/tuning.md "EM"): skipped without the log."""

import pytest

from _repo import repo_root, shared_folder

DRIVE = shared_folder() / "data" / "rtkexplorer_drive0708"


@pytest.mark.skipif(not (DRIVE / "imu.csv").is_file(),
                    reason=f"real log not present: {DRIVE} (set IRSFUSION_SHARED to the shared/ folder)")
def test_em_on_the_drive_claims_nothing_and_keeps_the_run_file():
    """GIVEN the drive's 4-Hz RTK fixes WHEN EM identifies the process noise and the GPS sigmas THEN the
    likelihood's GPS sigmas are the fixes' cm level (measured 5.2 mm / 9.0 mm, RTK-fixed receivers quote
    about 1 cm), the process terms are not identified (SEM EM rate >= 0.95: under 5 % of the
    complete-data information; the bias random walks 0.999), nothing is claimed, and the written specs are
    the run file's (so the README's drive figures are the tuned run's)."""
    from irsfusion import emtune
    from irsfusion.recorded import load_runfile

    rf = load_runfile(repo_root() / "examples" / "rtkexplorer_drive0708.toml")
    fit = emtune.em_noise(rf, iterations=40)
    t = fit.terms.set_index("key")
    assert t.em_value["sigma_h_m"] < 0.02 and t.em_value["sigma_v_m"] < 0.02
    for key in ("accel_vrw_mps_rt_h", "gyro_arw_deg_rt_h", "gyro_bias_rw_dph_rt_h", "accel_bias_rw_ug_rt_h"):
        assert t.em_rate[key] >= 0.95, key
    assert not t.identified.any()
    assert fit.imu_spec == rf.imu_spec and fit.gps_spec == rf.gps_spec
