"""Recorded logs through the free-inertial and aided solutions: the run behind ``irsfusion run``.

Modules: :mod:`.runfile` (the run-file schema, :func:`load_runfile`), :mod:`.inputs` (loading the
logs), :mod:`.outages` (``--gps-outages``), :mod:`.initialize` (alignment and the initial state),
:mod:`.truth` (the reference and interpolation), :mod:`.stream` (the chunked free and aided
passes), :mod:`.run` (:func:`run_logs`, :func:`run_and_write`), :mod:`.export` (a simulation
written as recorded logs).

A *run file* (TOML) names the logs and says what the sensors are; :func:`run_logs` loads and
checks everything, initializes the navigation state (from the run file, the first GPS fix and a
stationary coarse alignment), runs the free-inertial mechanization and the aided filter, and
evaluates both against a reference trajectory when one is given. :func:`run_and_write` writes
the tables only after the whole run succeeded (:func:`irsfusion.outputs.write_outputs`), so a bad
input leaves the output directory untouched.

Run file (paths relative to the run file; every key but ``[logs] imu``/``gps`` and ``[imu] spec``
optional; a full commented example is ``examples/demo_run.toml``)::

    [logs]
    format = "csv"                # "csv" (our schema, logs.py) or "kfgins" (KF-GINS text files)
    imu = "imu.csv"               # kfgins: "imu.txt"
    gps = "gps.csv"               # csv only; kfgins: gnss = "gnss.txt"
    baro = "baro.csv"             # optional, our CSV schema in both formats
    odometer = "odometer.csv"     # optional forward-speed log t_s, speed_mps ([filter.odometer])
    truth = "truth.csv"           # optional reference; kfgins: "truth.nav"
    check_units = true            # unit-sanity tests of logs.py
    [imu]
    spec = "navigation"           # preset in models/ or an IMU spec file
    axes = ["y", "x", "-z"]       # body FRD axis i = sensor axis axes[i] (logs.AxesMapping)
    time_offset_s = 0.0           # added to the file's t_s (onto the common time base)
    max_gap_s = 0.5               # an IMU gap longer than this is an error (default 2 s)
    on_gap = "bridge"             # gaps up to max_gap_s bridged (imugaps) | "refuse": any gap is an error
    outlier_mad = 12.0            # transient screen, robust sigmas (0: off): screened samples are
                                  # replaced only when the GNSS velocity contradicts them (imucheck)
    outlier_pfa_per_h = 1e-3      # that test's false-replacement probability per hour
    gyro_range_dps = 450.0        # optional per-axis ranges: samples beyond are outliers
    accel_range_mps2 = 160.0
    [gps]
    spec = "gps_sps"
    lever_arm_m = [2.0, 0.0, -1.5]   # IMU -> antenna, body FRD, m
    time_offset_s = 0.0
    sd = "auto"                   # fix noise: "log" (sd_*_m columns) | "spec" | "auto" (log if present)
    [baro]
    spec = "baro_adc"
    time_offset_s = 0.0
    [initial]
    alignment = "auto"            # "auto" | [t0_s, t1_s] | "none"
    heading_deg = 56.0            # used when gyrocompassing is refused or gyrocompass = false
    [filter]                      # scenario.FilterConfig keys
    error_model = "psi"
    [nav]
    frame = "ned"                 # "ned" (default) | "wander" (wander azimuth; run.check_ned_logs,
                                  # runfile.check_frame_filter)

Initialization rules (each recorded in ``summary.json["initial"]``)
------------------------------------------------------------------
* ``[initial]`` may give ``t_s``, position (``lat_deg, lon_deg, alt_m``), velocity
  (``vn_mps, ve_mps, vd_mps``) and attitude (``roll_deg, pitch_deg, yaw_deg``), each group all or
  none. Attitude given means no alignment (``alignment`` must then be ``"none"`` or absent);
  attitude not given means alignment (default ``"auto"``).
* Alignment: ``"auto"`` looks for the first still period (:func:`alignment.detect_stationary`)
  in the first ``alignment_search_s`` (600 s) of the IMU log; a detected period that ends in
  motion loses its last ``initialize.ALIGN_END_MARGIN_S`` (the onset of motion hides in a window average
  for a fraction of a window). ``[t0, t1]`` uses that window as given. Navigation starts at the
  window start (the state is constant over the still window), or at ``t_s`` inside it.
* Heading: gyrocompassing (:func:`alignment.align`) when its predicted sigma is within
  ``max_heading_sd_deg`` (5 deg, the limit of alignment.py) and ``gyrocompass = true``;
  otherwise ``heading_deg`` (sigma ``heading_sd_deg``) when given; otherwise the GPS course of
  the first fix after the window faster than ``initialize.COURSE_MIN_SPEED_MPS``
  (:func:`alignment.heading_from_gps_course`; from the velocity columns, else from the
  displacement to the next fix), carried back to the start through the gyros: the mechanization
  is run from the levelled attitude to that fix and the initial yaw is turned by the difference
  (twice, so that the earth-rate compensation uses the right heading). Valid without sideslip or
  crab (a ground roll). ``heading_source`` names the choice: ``gyrocompass``, ``given``,
  ``gps_course`` or ``initial`` (attitude from the run file).
* Position: the run file, else the first GPS fix inside the still window (aligned), else the
  first fix at or after ``t_s`` (or the IMU start), where navigation then starts; the antenna
  fix is moved to the IMU by the lever arm, and by v x (t_nav - t_fix) onto the IMU sample.
* Velocity: the run file, else zero (aligned: at rest), else the fix's velocity columns (antenna
  velocity, lever-arm term neglected), else the difference of the first two fixes.
* Filter initial sigmas (``init_pos_sd_m``, ``init_vel_sd_mps``, ``init_att_sd_deg``) follow the
  source of each part unless ``[filter]`` gives them: the GPS sigma of the fix (largest axis),
  the GPS velocity sigma, sqrt(2) sigma_h / dt for a position difference, the alignment sigmas.

Evaluation: when a truth log is given, errors are computed at the truth times inside the run
(the navigation solution interpolated to them, exactly the sample where a truth time lies within
``truth.MATCH_TOL_S`` of an IMU time); the solution CSVs carry the error columns on rows that have a
truth sample at their time (NaN elsewhere). ``vs_gps`` compares each solution with the GPS fixes
(antenna position, at the IMU sample at or just after each fix) with or without truth.

GPS outages (``--gps-outages``, :func:`parse_gps_outages`): comma-separated items, times in
seconds after the navigation start: ``START:DURATION`` (one outage) or
``DURATION@PERIOD[+FIRST]`` (a DURATION-long outage every PERIOD seconds, the first one at FIRST,
default PERIOD, up to the end of the run), e.g. ``300:60,60@180+400``. Fixes with t in
[start, start + duration) are removed before the aided run. Per outage the summary reports,
against truth, the error at the end (:func:`irsfusion.evaluation.outage_stats`) and the drift (error change)
over it; with or without truth, the innovation of the first fix after it (INS antenna minus GPS,
which includes the GPS error); their mean, RMS and max (basis: truth when given).

Large logs: ``chunksize`` streams a CSV IMU log through :func:`logs.iter_imu_chunks`; the
free-inertial solution is integrated chunk by chunk with the coning/sculling increments carried
across chunks, and the aided filter runs chunk by chunk carrying its state
(:func:`navigator.run_aided_chunk`: navigation state, P, sensor-error estimates, increments,
covariance-grid accumulators), both equal to the single-chunk run bit for bit. Only the output
rows (``output_rate_hz``), the solution and the filter sigmas at the truth times, NEES at the GPS
epochs and the innovations are kept, so memory is bounded by the chunk (and the GPS/baro/truth
logs, which are read whole); every statistic (errors, NEES, fraction within 3 sigma, outage
figures) is computed from those, exactly as in the whole-file run (which takes the same path
with one chunk). Periodic GPS outages are decided by the run's end: chunks are read ahead by
the outage duration. The covariance grid step comes from the median IMU interval of the first
chunk (of the whole log in a whole-file run).
"""

from .export import write_sim_logs
from .outages import outage_windows, parse_gps_outages
from .run import RunResult, run_and_write, run_logs, write_run
from .runfile import RunFile, load_runfile

__all__ = [
    "RunFile", "RunResult", "load_runfile", "parse_gps_outages", "outage_windows", "run_logs", "write_run",
    "run_and_write", "write_sim_logs",
]
