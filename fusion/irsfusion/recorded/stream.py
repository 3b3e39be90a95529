"""Streaming a recorded log chunk by chunk: the free-inertial pass with the coning/sculling
increments carried across chunks (:func:`free_pass`), the aided filter fed chunk by chunk
(:class:`AidedStream`), and what each keeps (:class:`Accumulator`: decimated output rows, the
solution at the truth times and at the GPS fixes)."""

from __future__ import annotations

import collections
import dataclasses
import math

import numpy as np
import pandas as pd

from .. import metrics, outputs
from ..columns import BARO_COLUMNS, GPS_SD_COLUMNS
from ..config import ConfigError
from ..evaluation import aided_summary, health_frame, nees_series
from ..frames import aided_frame
from ..jitcache import kernel_array
from ..logs import LogError
from ..strapdown import NAV_SIZE, run_free_chunk
from ..summaries import filter_block
from .outages import check_windows, outage_report, outage_windows, remove_fixes
from .truth import MATCH_TOL_S, antenna_vs_fix, interp_nav, truth_errors

__all__ = ["Accumulator", "AidedStream", "free_pass", "gps_lag", "gps_velocity_timing"]


class Accumulator:
    """Collects one solution over consecutive pieces (chunks): the decimated output rows, the
    solution at the truth times and at the GPS epochs. Pieces are (T (m+1,), nav (m+1, 10)) whose
    first row repeats the previous piece's last row (it is skipped, except for the first piece)."""

    def __init__(self, j0, step_rows, truth, gps, lever, frame="ned"):
        self.j0, self.step, self.truth, self.lever = j0, step_rows, truth, lever
        self.nav_frame = frame  # the solution's mechanization frame: how its errors are formed (truth.truth_errors)
        self.gps_t = gps["t_s"].to_numpy() if gps is not None else np.zeros(0)
        self.gps_lla = (np.column_stack([np.radians(gps["lat_deg"].to_numpy()), np.radians(gps["lon_deg"].to_numpy()),
                                         gps["alt_m"].to_numpy()]) if gps is not None else np.zeros((0, 3)))
        self.rows_t, self.rows_nav, self.rows_j = [], [], []
        self.tr_idx, self.tr_nav = [], []
        self.g_t, self.g_d = [], []
        self.rows_x, self.tr_x = [], []  # extra per-sample arrays: at the output rows, at the truth times
        self.rows_h = []  # a wander-frame solution's (wander angle, wander heading) at the output rows, rad
        self.first = True
        self.t_end = None
        self.nav_end = None

    def add(self, jbase, T, nav, extra=(), heading=None, tr_extra=None):
        """extra: arrays (m+1, ...) on the piece's samples (the aided sd, est) kept at the output
        rows; tr_extra (default extra) at the sample at or just after each truth time, in
        ``tr_x``. heading: (m+1, 2) wander angle and wander heading (rad) of a wander-frame
        solution (:func:`frame_pieces`), written beside the true heading (:meth:`frame`)."""
        lo = 0 if self.first else 1
        t_lo = T[0] - (MATCH_TOL_S if self.first else -MATCH_TOL_S)
        self.first = False
        j = jbase + np.arange(lo, len(T))
        sel = np.flatnonzero((j - self.j0) % self.step == 0) + lo
        self.rows_t.append(T[sel])
        self.rows_nav.append(nav[sel])
        self.rows_j.append(jbase + sel)
        self.rows_x.append([x[sel] for x in extra])
        if heading is not None:
            self.rows_h.append(heading[sel])
        t_hi = T[-1] + MATCH_TOL_S
        if self.truth is not None:
            k = np.flatnonzero((self.truth.t > t_lo) & (self.truth.t <= t_hi))
            if len(k):
                self.tr_idx.append(k)
                self.tr_nav.append(interp_nav(T, nav, self.truth.t[k]))
                i = np.minimum(np.searchsorted(T, self.truth.t[k] - MATCH_TOL_S), len(T) - 1)
                self.tr_x.append([x[i] for x in (extra if tr_extra is None else tr_extra)])
        k = np.flatnonzero((self.gps_t > t_lo) & (self.gps_t <= t_hi))
        if len(k):
            i = np.minimum(np.searchsorted(T, self.gps_t[k] - MATCH_TOL_S), len(T) - 1)
            self.g_t.append(self.gps_t[k])
            self.g_d.append(antenna_vs_fix(nav[i], self.gps_lla[k], self.lever, self.nav_frame))
        self.t_end, self.nav_end = float(T[-1]), nav[-1].copy()

    def finish(self):
        cat = (lambda x, shape: np.concatenate(x) if x else np.zeros(shape))
        self.rows_t, self.rows_nav = cat(self.rows_t, (0,)), cat(self.rows_nav, (0, NAV_SIZE))
        self.rows_j = cat(self.rows_j, (0,)).astype(np.int64)
        self.tr_idx, self.tr_nav = cat(self.tr_idx, (0,)).astype(np.int64), cat(self.tr_nav, (0, NAV_SIZE))
        self.g_t, self.g_d = cat(self.g_t, (0,)), cat(self.g_d, (0, 3))
        self.rows_x = [np.concatenate(x) for x in zip(*self.rows_x)]
        self.tr_x = [np.concatenate(x) for x in zip(*self.tr_x)]
        self.rows_h = np.concatenate(self.rows_h) if self.rows_h else None
        if self.truth is not None and len(self.tr_idx):
            self.t_eval = self.truth.t[self.tr_idx]
            self.err = truth_errors(self.tr_nav, self.truth.states[self.tr_idx], self.nav_frame)
        else:
            self.t_eval, self.err = None, None
        return self

    def row_errors(self, nav=None):
        """Errors at the output rows that truth covers: the truth interpolated to the row time
        (:meth:`Truth.at`: linear position/velocity, quaternion slerp), NaN outside its span; of
        the solution on those rows (default the accumulated one; the smoothed one: nav)."""
        nav = self.rows_nav if nav is None else nav
        n = len(self.rows_t)
        err = {k: np.full((n, 3), np.nan) for k in ("pos", "vel", "euler", "phi")}
        if self.truth is None or n == 0:
            return err
        hit = np.flatnonzero(self.truth.covers(self.rows_t))
        if len(hit):
            e = truth_errors(nav[hit], self.truth.at(self.rows_t[hit]), self.nav_frame)
            for k in err:
                err[k][hit] = e[k]
        return err

    def frame(self):
        base = self.with_heading(outputs.nav_frame(self.rows_t, self.rows_nav))
        if self.truth is None:
            return base
        return pd.concat([base, outputs.error_frame(self.row_errors())], axis=1)

    def with_heading(self, df):
        """A table of the output rows with a wander-frame solution's ``wander_angle_deg``,
        ``wander_heading_deg`` and ``grid_heading_deg`` after ``yaw_deg``, as compare writes them
        (:func:`irsfusion.pipeline.with_heading_columns`); unchanged for an NED solution."""
        if self.rows_h is None:
            return df
        from ..pipeline import with_heading_columns

        return with_heading_columns(df, self.rows_nav, {"wander_angle": self.rows_h[:, 0],
                                                         "wander_heading": self.rows_h[:, 1]})

    def summary(self):
        s = {"duration_s": float(self.t_end - self.rows_t[0]) if len(self.rows_t) else 0.0,
             "final": outputs.nav_frame(np.array([self.t_end]), self.nav_end[None]).iloc[0].to_dict()}
        if self.err is not None:
            s.update(metrics.summarize(self.t_eval, self.err))
            s["n_truth_samples"] = int(len(self.t_eval))
        if len(self.g_t):
            hor = np.hypot(self.g_d[:, 0], self.g_d[:, 1])
            s["vs_gps"] = {"n_fixes": int(len(self.g_t)), "horizontal_m": metrics._stats(hor),
                           "vertical_m": metrics._stats(self.g_d[:, 2])}
        return s


def frame_pieces(fnav, frame):
    """(NED rows (m, 10), heading (m, 2) or None) of a piece of the frame's state rows: the NED
    solution the tables and the evaluation read, and for the wander frame its output-only wander
    angle and wander heading (:func:`irsfusion.navframe.to_ned`)."""
    if frame == "ned":
        return fnav, None
    from ..navframe import to_ned

    nav, ex = to_ned(fnav, frame)
    return nav, np.column_stack([ex["wander_angle"], ex["wander_heading"]])


def free_pass(chunks, j0, nav0, t0, acc, keep_full, aided=None, progress=None, frame="ned"):
    """Free-inertial (and, with ``aided``, the aided filter: :class:`AidedStream`) over the
    chunks from nav index j0, the coning/sculling increments carried across chunks; returns
    (full-rate nav or None, t of the last sample, IMU counters). Chunks are read ahead until a
    non-empty one follows (the aided run must know its last chunk) and, for GPS outages, until
    the IMU time passes the end of any outage that may contain this chunk's fixes (whether a
    periodic outage is in the run depends on the run's end). frame: the mechanization frame
    (``[nav] frame``; nav0 is the NED initial state, the wander frame starts with wander angle 0),
    the solution kept and returned in NED (:func:`frame_pieces`)."""
    from ..navframe import from_ned

    step = run_free_chunk
    if frame != "ned":
        from ..wander import run_free_chunk as step
    state, prev, r0, t_prev, full = from_ned(nav0, frame), None, 0, t0, None
    cnt = {"rows": 0, "dropped_nonfinite": 0, "duplicates": 0, "gaps": [], "first_nonfinite_line": None,
           "first_duplicate_line": None}
    src, buf, done = iter(chunks), collections.deque(), False

    def pull():
        nonlocal done
        c = next(src, None)
        if c is None:
            done = True
        else:
            buf.append(c)
        return c is not None

    def ahead():  # t of the last buffered sample, whether a non-empty chunk is buffered
        ne = [c for c in buf if len(c)]
        return (float(ne[-1].t[-1]) if ne else None), bool(ne)

    while buf or pull():
        c = buf.popleft()
        cnt["rows"] += len(c)
        cnt["dropped_nonfinite"] += c.n_dropped_nonfinite
        cnt["duplicates"] += c.n_duplicates
        cnt["gaps"].extend(c.gaps)
        for k in ("first_nonfinite_line", "first_duplicate_line"):
            cnt[k] = cnt[k] if cnt[k] is not None else getattr(c, k)
        if len(c) == 0:
            continue
        r1 = r0 + len(c)
        if r1 > j0:
            lo = max(j0 - r0, 0)
            th, dv, dt = (kernel_array(a[lo:]) for a in (c.dtheta, c.dv, c.dt))  # one compiled specialization
            T = np.concatenate([[c.t[lo - 1] if lo > 0 else t_prev], c.t[lo:]])
            if prev is None:
                prev = np.concatenate([th[0], dv[0]])
            fnav = step(state, prev, th, dv, dt)
            state = fnav[-1].copy()
            nav, heading = frame_pieces(fnav, frame)
            acc.add(r0 + lo, T, nav, heading=heading)
            full = nav if keep_full else None
            if aided is not None:
                need = float(T[-1]) + aided.lookahead_s
                while not done and (ahead()[0] is None or ahead()[0] < need):
                    pull()
                t_ahead, more = ahead()
                aided.add(r0 + lo, T, th, dv, dt, t_ahead if more else float(T[-1]), final=not more)
        t_prev, r0 = float(c.t[-1]), r1
        if progress is not None:
            progress(t_prev)
    if prev is None:
        raise LogError("IMU log: no samples after the navigation start")
    return full, t_prev, cnt


def _check_fix_sd(rf, gps, setup):
    """A fix's sd is its whole error; with GPS Gauss-Markov states its white part must stay
    positive (:func:`navigator.fix_white_variance`), else the log and the spec contradict."""
    from ..navigator import fix_white_variance

    var, bad = fix_white_variance(gps, setup)
    if bad is None:
        return
    j, i = bad
    c = GPS_SD_COLUMNS[i]
    n_bad = int((~np.all(var > 0, axis=1)).sum())
    raise LogError(
        f"{rf.gps_path}: fix at t_s = {float(gps['t_s'].iloc[j]) - rf.gps.time_offset_s!r}, column {c!r}: "
        f"{float(gps[c].iloc[j])!r} m is not above the Gauss-Markov sigma "
        f"{math.sqrt(setup.gps_state_var_ned[i])!r} m of the GPS spec {rf.gps.spec!r} that the filter carries as a "
        f"state ({n_bad} of {len(var)} fixes): the sd columns are the fix's whole error, so set [gps] sd = "
        f'"spec" or [filter] gps_error_states = false in {rf.path}')


class AidedStream:
    """The aided run fed chunk by chunk (:func:`navigator.run_aided_chunk`): keeps the output
    rows (decimated), the solution and sigmas at the truth times, NEES at the GPS epochs that
    have truth, and the innovations; the full-rate arrays only with ``keep_full`` (one chunk)."""

    def __init__(self, rf, inp, init, items, truth, step_rows, keep_full, smooth_dir=None, measurements=(),
                 store_sink=None):
        from ..navigator import filter_setup

        self.rf, self.init, self.items, self.truth, self.keep_full = rf, init, items, truth, keep_full
        self.setup = filter_setup(init.cfg, rf.imu_spec, rf.gps_spec, rf.baro_spec, frame=rf.frame)
        self.gps = inp.gps
        self.fix_sd = getattr(inp, "fix_sd", None)  # the fixes' own sigmas (smoother consistency at withheld fixes)
        _check_fix_sd(rf, inp.gps, self.setup)
        self.baro_all = inp.baro
        self.baro = inp.baro[list(BARO_COLUMNS)] if inp.baro is not None else None
        self.odo = inp.odometer if init.cfg.odometer.enabled else None  # [filter.odometer]
        self.user = tuple(measurements)  # user measurements with their tables (measurements.user)
        from ..measurements.registry import sensor

        # the sensor registry's logs the filter is configured for (measurements.registry)
        self.reg = {n: df for n, df in getattr(inp, "sensors", {}).items() if sensor(n).enabled(init.cfg)}
        from ..measurements.registry import compose_states

        self.setup = compose_states(self.setup, self.reg)  # their own state blocks (Sensor.states), if any
        self.acc = Accumulator(init.j0, step_rows, truth, inp.gps, rf.gps.lever_arm_m, rf.frame)
        # a periodic outage is in the run when it ends by the run's end: read that far ahead
        self.lookahead_s = max([it[1] for it in items if it[0] == "every"], default=0.0)
        self.state, self.t0 = None, None
        self.innov, self.health = [], []
        self.full = None
        self.bridger = getattr(inp, "bridger", None)  # bridged IMU segments: P inflated after each (imugaps)
        self.n_inflated = 0
        self.truth_gap_excluded = 0  # NEES epochs inside the truth's span but in a gap of it
        self.smoother = None  # --smooth: the forward pass records for the RTS smoother (recorded.smoothing)
        if smooth_dir is not None:
            from .smoothing import StreamSmoother

            self.smoother = StreamSmoother(self.setup, smooth_dir)
        # store_sink(store, row_t): the forward pass's smoother records (smoother.store, in memory) and the
        # time of each run row, handed over before the evaluation (irsfusion.emtune: the EM statistics)
        self.store_sink, self.row_t = store_sink, []
        self.em_store = None
        if store_sink is not None:
            from ..smoother.store import ForwardStore

            self.em_store = self.smoother.store if self.smoother is not None else ForwardStore(self.setup.layout.n)

    def _row_times(self):
        """The time of each run row of the records (row 0: the first chunk's first row)."""
        j0 = self.row_t[0][0] if self.row_t else 0
        n = max((jb - j0 + len(T) for jb, T in self.row_t), default=0)
        out = np.full(n, np.nan)
        for jb, T in self.row_t:
            out[jb - j0:jb - j0 + len(T)] = T
        return out

    def _windows(self, t1):
        try:
            return outage_windows(self.items, self.t0, t1)
        except ValueError as exc:
            raise ConfigError(f"--gps-outages: {exc}") from None

    def _check_windows(self, t1):
        wins = self._windows(t1)
        try:
            check_windows(self.items, wins, self.gps["t_s"].to_numpy(), self.t0, t1)
        except ValueError as exc:
            raise ConfigError(f"--gps-outages: {exc}") from None
        return wins

    def check(self, t0, t1):
        """The outage and baro checks of :meth:`finish` for a run over [t0, t1] known upfront."""
        self.t0 = t0
        self._check_windows(t1)
        if self.baro is not None:
            b = self.baro[(self.baro.t_s > t0 + MATCH_TOL_S) & (self.baro.t_s <= t1 + MATCH_TOL_S)]
            _check_baro_inside(self.rf, b, self.baro_all, t0, t1)

    def add(self, jbase, T, th, dv, dt, t_known, final):
        """One chunk (T: its nav times, T[0] the previous chunk's last); t_known: the IMU time
        read so far (the run's end when final or when the log is exhausted). The chunk is split
        after each bridged IMU segment (:mod:`.imugaps`), where the covariance is inflated by
        the reconstruction's uncertainty (:func:`imugaps.inflation`)."""
        from ..navframe import from_ned
        from ..navigator import aided_start

        if self.state is None:
            self.t0 = float(T[0])
            self.state = aided_start(T, th, dv, dt, from_ned(self.init.nav0, self.rf.frame), self.setup)
            from ..measurements.registry import start_states

            self.state, self.setup = start_states(self.state, self.setup, self.reg, T[0])
        ends = []
        if self.bridger is not None:
            evs = [e for e in self.bridger.events if e.kind != "spanned" and T[0] < e.t1 <= T[-1]]
            ends = sorted({int(np.searchsorted(T, e.t1 - 1e-9)) for e in evs})
        cuts = [0] + [i for i in ends if 0 < i < len(T) - 1] + [len(T) - 1]
        full = []
        for a, b in zip(cuts[:-1], cuts[1:]):
            self._add_piece(jbase + a, T[a:b + 1], th[a:b], dv[a:b], dt[a:b], t_known, final and b == len(T) - 1)
            if self.full is not None:
                full.append(self.full if not full else tuple(x[1:] for x in self.full))
            self._inflate([e for e in evs if T[a] < e.t1 <= T[b]] if ends else [])
        if self.keep_full and full:
            self.full = tuple(np.concatenate(x) for x in zip(*full))

    def _inflate(self, evs):
        from .imugaps import inflation

        if not evs:
            return
        lay = self.setup.layout
        P = self.state.P.copy()
        for e in evs:
            vp, vv, va = inflation(e)
            for sl, v in ((lay.POS, vp), (lay.VEL, vv), (lay.ATT, va)):
                idx = np.arange(sl.start, sl.stop)
                P[idx, idx] += v
            self.n_inflated += 1
        if self.smoother is not None:  # at the next chunk's first row (the piece's last): an inflation record
            self.smoother.store.inflation(self.state.row0, self.state.P, P)
        elif self.em_store is not None:
            self.em_store.inflation(self.state.row0, self.state.P, P)
        self.state = dataclasses.replace(self.state, P=P)

    def _registry_rows(self, T, after):
        """The chunk's rows of each registry log (navigator.measurements_in)."""
        from ..navigator import measurements_in

        return {n: after(measurements_in(df, T)).reset_index(drop=True) for n, df in self.reg.items()}

    def _add_piece(self, jbase, T, th, dv, dt, t_known, final):
        from ..navigator import measurements_in, run_aided_chunk
        after = (lambda df: df[df.t_s > self.t0 + MATCH_TOL_S])  # the start state needs no correction
        g, _ = remove_fixes(after(measurements_in(self.gps, T)), self._windows(t_known))
        b = after(measurements_in(self.baro, T)) if self.baro is not None else None
        o = after(measurements_in(self.odo, T)).reset_index(drop=True) if self.odo is not None else None
        fnav, sd, est, innov, (nidx, np9), self.state = run_aided_chunk(
            T, th, dv, dt, self.state, self.setup, lever_arm_b=self.rf.gps.lever_arm_m,
            use_gps_velocity=self.init.cfg.gps_velocity, final=final,
            record=self.smoother.store if self.smoother is not None else self.em_store, measurements=self.user,
            tables={"gps": g.reset_index(drop=True), "baro": b.reset_index(drop=True) if b is not None else None,
                    "odometer": o, **self._registry_rows(T, after)})
        nav, heading = frame_pieces(fnav, self.rf.frame)  # the frame's rows -> the NED solution
        own = (fnav,) if self.smoother is not None and self.rf.frame != "ned" else ()  # the smoother corrects these
        self.acc.add(jbase, T, nav, (sd, est) + own, heading,
                     tr_extra=(sd[:, self.setup.layout.POS],))  # truth times: sd_pos only
        if self.smoother is not None:
            self.smoother.on_chunk(jbase, T, fnav, nidx, self.truth)
        if self.store_sink is not None:
            self.row_t.append((int(jbase), np.array(T, float)))
        if len(innov):
            self.innov.append(innov)
        if self.truth is not None and len(nidx):
            cov = self.truth.covers(T[nidx])
            inside = (T[nidx] >= self.truth.t[0] - MATCH_TOL_S) & (T[nidx] <= self.truth.t[-1] + MATCH_TOL_S)
            self.truth_gap_excluded += int((inside & ~cov).sum())
            kk = nidx[cov]
            h = nees_series(fnav[kk], self.truth.at(T[kk]), np9[cov], self.setup.model, self.setup.layout,
                            self.rf.frame)  # in the frame's own error definitions
            self.health.append(np.column_stack([T[kk], h]))
        if self.keep_full:
            self.full = (nav, sd, est)

    def finish(self, t_end):
        """Frames, summary parts and arrays of the run over [t0, t_end]."""
        rf, setup, cfg = self.rf, self.setup, self.init.cfg
        lay = setup.layout
        acc = self.acc.finish()
        inside = (lambda df: df[(df.t_s > self.t0 + MATCH_TOL_S) & (df.t_s <= t_end + MATCH_TOL_S)].reset_index(drop=True))
        wins = self._check_windows(t_end)  # a streamed run: its end known only now, still before any output
        g, removed = remove_fixes(inside(self.gps), wins)
        b = inside(self.baro) if self.baro is not None else None
        _check_baro_inside(rf, b, self.baro_all, self.t0, t_end)
        if self.innov:
            innov = pd.concat(self.innov, ignore_index=True)
        else:
            innov = pd.DataFrame(columns=["t_s", "sensor", "dim", "nis", "accepted", "y0", "y1", "y2", "sd_y0", "sd_y1",
                                          "sd_y2"])
        frames, nees, err_pos, sd_eval = {}, None, None, None
        if self.truth is not None:
            h = np.concatenate(self.health) if self.health else np.zeros((0, 5))
            frames["filter_health"] = health_frame(h[:, 0], h[:, 1:])
            nees, err_pos = h[:, 1:], acc.err["pos"]
            sd_eval = acc.tr_x[0] if acc.tr_x else np.zeros((0, 3))
        sd, est = acc.rows_x[:2]
        frames["aided"] = acc.with_heading(aided_frame(acc.rows_t, acc.rows_nav, acc.row_errors() if self.truth is not None
                                                       else None, sd, est, lay))
        frames["innovations"] = outputs.innovation_frame(innov)
        resets = self.state.resets if self.state is not None else ()
        if resets:  # resets.csv only when the gate-health recovery acted
            from ..measurements.recovery import reset_frame

            frames["resets"] = reset_frame(resets)
        summ = {"aided": aided_summary(acc.summary(), innov, setup, nees, err_pos, sd_eval, resets),
                "filter": filter_block(cfg, setup),
                "rows_used": (len(g), None if b is None else len(b))}
        if self.truth is not None:
            summ["truth_gap_excluded"] = self.truth_gap_excluded
        summ.update(estimated_constants(rf, self.state, lay))
        if self.truth is not None:
            summ["components"] = metrics.component_table(acc.err)
        if wins:
            # one time base: absolute log time (the report's axis), the offset from the start beside it
            summ["outages"] = [[float(s), float(d)] for s, d in wins]
            summ["outages_after_nav_start_s"] = [[float(s - self.t0), float(d)] for s, d in wins]
            summ["outage_stats"], summ["outage_summary"] = outage_report(wins, removed, innov, acc, self.t0)
        if self.store_sink is not None:
            self.store_sink(self.em_store, self._row_times())
        if self.smoother is not None:
            fh = (np.column_stack([frames["filter_health"][c].to_numpy() for c in frames["filter_health"].columns])
                  if "filter_health" in frames else None)
            sfr, ssumm = self.smoother.finish(acc, self.truth, wins, fh, self.gps, innov, self.fix_sd)
            frames.update(sfr)
            summ.update(ssumm)
        nav, sd, est = self.full if self.full is not None else (None, None, None)
        arrays = dict(aided_nav=nav, aided_sd=sd, aided_est=est, innovations=innov, setup=setup, gps_used=g, baro_used=b)
        return frames, summ, arrays


def estimated_constants(rf, state, lay) -> dict:
    """The optional random-constant states at the run's end, for summary.json: the GPS antenna
    lever arm (``gps_lever_arm``: configured, estimated = configured + est[LEVER], sd; m, body
    x y z), the odometer scale factor (``odometer_scale_factor``: estimate and sd, ppm) and the
    IMU-to-vehicle boresight (``mounting``: prior, prior sd, estimate = prior + est[MOUNT], sd;
    deg, roll pitch yaw; the roll is unobservable from NHC and odometer, measurements/mounting,
    and held at its prior unless ``estimate_roll``) and the GPS time-tag lag (``gps_time_offset``: the lag
    estimate tau^ of the tags after ``[gps] time_offset_s``, positive late, its sd, and the
    ``time_offset_s`` that would remove it)."""
    out = {}
    if state is None:
        return out
    sd = np.sqrt(np.diag(state.P))
    if lay.LEVER is not None:
        cfg = np.asarray(rf.gps.lever_arm_m, float)
        out["gps_lever_arm"] = {"configured_m": cfg.tolist(), "estimated_m": (cfg + state.est[lay.LEVER]).tolist(),
                                "sd_m": sd[lay.LEVER].tolist()}
    if lay.ODO is not None:
        from ..units import PPM

        out["odometer_scale_factor"] = {"estimated_ppm": float(state.est[lay.ODO][0]) / PPM,
                                        "sd_ppm": float(sd[lay.ODO][0]) / PPM}
    if lay.MOUNT is not None:
        out["mounting"] = mounting_summary(rf.filter, state.est, sd, lay)
    if lay.TOFF is not None:  # the lag tau^ of the tags as shifted by [gps] time_offset_s (measurements/gps)
        tau = float(state.est[lay.TOFF][0])
        out["gps_time_offset"] = {"lag_estimated_s": tau, "sd_s": float(sd[lay.TOFF][0]),
                                  "configured_time_offset_s": rf.gps.time_offset_s,
                                  "time_offset_s_to_set": rf.gps.time_offset_s - tau}
    return out


def mounting_summary(cfg, est, sd, lay) -> dict:
    """summary.json ``mounting`` of a filter config ``cfg`` with the MOUNT block: the boresight
    prior and its sd, the estimate a^ = prior + est[MOUNT] and its sd, deg (roll, pitch, yaw)."""
    from ..measurements.mounting import mounting_config
    from ..units import DEG

    m = mounting_config(cfg)
    return {"prior_deg": list(m.angles_deg), "prior_sd_deg": list(m.sd_deg),
            "estimated_deg": ((m.angles + np.asarray(est[lay.MOUNT], float)) / DEG).tolist(),
            "sd_deg": (np.asarray(sd[lay.MOUNT], float) / DEG).tolist(),
            "roll_observable": False, "roll_held_at_prior": not m.estimate_roll}


def gps_lag(rf, acc, gps):
    """The GPS time-tag lag the GPS velocities show against the free-inertial solution's output
    rows (``acc`` its :class:`Accumulator`; :func:`irsfusion.measurements.recovery.gps_lag_estimate`),
    with a warning naming the key when it exceeds ``[gps] lag_warn_s`` and 3 sd of the estimate;
    None without GPS velocity (or with rows at under 2 Hz)."""
    from ..measurements.recovery import gps_lag_estimate

    est = gps_lag_estimate(acc.rows_t, acc.rows_nav[:, 3:6], gps)
    if est is None:
        return None
    tau, n, sd_a = est
    out = {"estimate_s": tau, "n_intervals": n, "sd_s": sd_a, "warn_above_s": rf.gps.lag_warn_s,
           "warning": None}
    if abs(tau) > rf.gps.lag_warn_s and abs(tau) > 3.0 * sd_a:
        out["warning"] = (f"the GPS velocities lag the IMU-driven along-track acceleration changes by {tau:+.3f} s "
                          f"({n} fix intervals): the fixes look {'late' if tau > 0 else 'early'}; set [gps] "
                          f"time_offset_s = {rf.gps.time_offset_s - tau:.3g} in {rf.path} (it is added to the fix times)")
    return out


def gps_velocity_timing(rf, gps):
    """summary.json ``gps_velocity_timing``: the lag of the GPS velocities (as the filter takes them) behind
    their tags, measured against the fixes' own positions (sensors/gps_velocity_timing.velocity_lag_from_positions;
    nothing of the filter), with a warning naming ``[gps] velocity_timing`` when it is half the fix interval (an
    interval-mean velocity, (p_k - p_{k-1}) / dt) within 3 sd and 20 %, and beyond 3 sd and ``lag_warn_s`` of 0.
    None (no key: every summary without the effect unchanged) unless the option is on or that warning is given."""
    from ..earth import local_ned_offset
    from ..sensors.gps_velocity_timing import velocity_lag_from_positions

    if gps is None or "vn_mps" not in gps.columns or len(gps) < 12:
        return None
    lat, lon = np.radians(gps["lat_deg"].to_numpy(float)), np.radians(gps["lon_deg"].to_numpy(float))
    h = gps["alt_m"].to_numpy(float)
    ned = np.column_stack(local_ned_offset(lat, lon, h, lat[0], lon[0], h[0]))
    t = gps["t_s"].to_numpy(float)
    est = velocity_lag_from_positions(t, ned, gps[["vn_mps", "ve_mps", "vd_mps"]].to_numpy(float))
    if est is None:
        return None
    tau, sd, n = est
    half = 0.5 * float(np.median(np.diff(t)))
    interval_like = abs(tau - half) <= max(3.0 * sd, 0.2 * half) and abs(tau) > max(3.0 * sd, rf.gps.lag_warn_s)
    warn = None
    if interval_like and rf.gps.velocity_timing == "tag":
        warn = (f"the GPS velocities are {tau * 1e3:.1f} ms (sd {sd * 1e3:.1f} ms) late against the fixes' own positions, "
                f"half the {2 * half:g}-s fix interval: they look like the positions' differences over the interval; set "
                f"[gps] velocity_timing = \"interval\" in {rf.path} (docs/recorded-logs.md)")
    if warn is None and rf.gps.velocity_timing == "tag":
        return None
    return {"velocity_timing": rf.gps.velocity_timing, "lag_vs_positions_s": tau, "sd_s": sd, "n_fixes": n,
            "half_interval_s": half, "warning": warn}


def _check_baro_inside(rf, b, baro_all, t0, t1):
    if b is not None and len(b) == 0:
        raise LogError(f"{rf.baro_path}: no baro sample within the run {t0!r}..{t1!r} s (baro covers "
                       f"{baro_all.t_s.iloc[0]!r}..{baro_all.t_s.iloc[-1]!r} s: a different time base? see [baro] "
                       "time_offset_s)")
