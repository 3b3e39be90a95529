"""GPS outages of a recorded-log run: the ``--gps-outages`` mini-language
(:func:`parse_gps_outages`), the absolute windows (:func:`outage_windows`), the removal of the
fixes inside them (:func:`remove_fixes`) and the per-outage report (:func:`outage_report`)."""

from __future__ import annotations

import math
import re

import numpy as np

from ..evaluation import outage_stats
from ..timebase import epoch_index, in_outages

__all__ = ["parse_gps_outages", "outage_windows", "check_windows", "remove_fixes", "outage_report"]


_NUM = r"((?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?)"  # also 1e9 notation (issue 27)
_EXPLICIT_RE = re.compile(rf"^{_NUM}:{_NUM}$")
_PERIODIC_RE = re.compile(rf"^{_NUM}@{_NUM}(?:\+{_NUM})?$")


def parse_gps_outages(text) -> tuple:
    """``"300:60,60@180+400"`` -> (("once", 300, 60), ("every", 60, 180, 400)); ValueError
    naming the bad item. Times in seconds after the navigation start (module docstring)."""
    if text is None:
        return ()
    if not isinstance(text, str):  # already a sequence of (start, duration)
        out = []
        for i, item in enumerate(text):
            s, d = (float(x) for x in item)
            if not (s >= 0 and d > 0):
                raise ValueError(f"gps outage {i}: start must be >= 0 and duration > 0, got {list(item)}")
            out.append(("once", s, d))
        return tuple(out)
    items = [x.strip() for x in text.split(",")]
    out = []
    for it in items:
        if not it:
            raise ValueError(f"--gps-outages {text!r}: empty item (two commas or a trailing comma)")
        if any(not math.isfinite(float(x)) for x in re.findall(_NUM, it)):
            raise ValueError(f"--gps-outages item {it!r}: every number must be finite")
        m = _EXPLICIT_RE.match(it)
        if m:
            s, d = float(m.group(1)), float(m.group(2))
            if not d > 0:
                raise ValueError(f"--gps-outages item {it!r}: duration must be > 0")
            out.append(("once", s, d))
            continue
        m = _PERIODIC_RE.match(it)
        if m:
            d, p = float(m.group(1)), float(m.group(2))
            first = float(m.group(3)) if m.group(3) is not None else p
            if not (d > 0 and p > d):
                raise ValueError(f"--gps-outages item {it!r}: need 0 < DURATION < PERIOD in DURATION@PERIOD")
            out.append(("every", d, p, first))
            continue
        raise ValueError(f"--gps-outages item {it!r}: expected START:DURATION or DURATION@PERIOD[+FIRST] (seconds "
                         "after the navigation start), e.g. 300:60 or 60@180+400")
    return tuple(out)


def outage_windows(items, t0: float, t1: float) -> list[tuple[float, float]]:
    """Absolute (start, duration) windows of parsed outage items for a run over [t0, t1];
    periodic items repeat while the outage ends by t1. ValueError when windows overlap."""
    wins = []
    for it in items:
        if it[0] == "once":
            wins.append((t0 + it[1], it[2]))
        else:
            _, d, p, first = it
            k = 0
            while t0 + first + k * p + d <= t1:
                wins.append((t0 + first + k * p, d))
                k += 1
    wins.sort()
    for (s0, d0), (s1, _) in zip(wins, wins[1:]):
        if s1 < s0 + d0:
            raise ValueError(f"GPS outages overlap: {s0 - t0:g}+{d0:g} s and {s1 - t0:g} s after the start")
    return wins


def check_windows(items, wins, gps_t, t0: float, t1: float) -> None:
    """ValueError for outages that say nothing about the run over [t0, t1]: an item starting at
    or after its end, or windows that remove every GPS fix (an "aided" run without GPS; issue 27)."""
    for it in items:
        start = it[1] if it[0] == "once" else it[3]
        if t0 + start >= t1:
            what = f"{start:g}:{it[2]:g}" if it[0] == "once" else f"{it[1]:g}@{it[2]:g}+{it[3]:g}"
            raise ValueError(f"item {what} starts {start:g} s after the navigation start, at or after the end of the "
                             f"run ({t1 - t0:.6g} s after it)")
    t = np.asarray(gps_t, float)
    t = t[(t > t0) & (t <= t1)]
    if len(t) and wins and in_outages(t, wins).all():
        raise ValueError(f"the outages remove every GPS fix of the run ({len(t)} fixes over {t1 - t0:.6g} s after the "
                         "navigation start); use --free-only for a free-inertial run")


def remove_fixes(gps, wins):
    t = gps["t_s"].to_numpy()
    keep = np.ones(len(t), bool)
    counts = []
    for s, d in wins:
        m = in_outages(t, [(s, d)])
        counts.append(int(m.sum()))
        keep &= ~m
    return gps[keep].reset_index(drop=True), counts


def outage_report(wins, removed, innov, acc, t0):
    """Per outage: truth-based error at the end and drift (when truth), and the innovation of
    the first GPS fix after it; with mean / RMS / max."""
    g = innov[innov.sensor == "gps_pos"]
    tg = g.t_s.to_numpy()
    by_truth = {}
    if acc.err is not None:
        te, ep = acc.t_eval, acc.err["pos"]
        for s in outage_stats(te, ep, wins):
            by_truth[s["start_s"]] = s
    out = []
    for (s, d), nrem in zip(wins, removed):
        e = {"start_s": float(s), "start_after_nav_start_s": float(s - t0), "duration_s": float(d), "fixes_removed": nrem}
        st = by_truth.get(float(s))
        if st is not None:
            # drift from the last truth epoch before the outage to the last one before the first
            # returning fix is applied (evaluation.outage_stats: the coasting error, not the corrected one)
            ks = max(int(epoch_index(acc.t_eval, s)) - 1, 0)
            kd = max(int(epoch_index(acc.t_eval, s + d)) - 1, 0)
            dd = acc.err["pos"][kd] - acc.err["pos"][ks]
            e.update(hor_err_end_m=st["hor_err_end_m"], ver_err_end_m=st["ver_err_end_m"],
                     hor_drift_m=float(np.hypot(dd[0], dd[1])), ver_drift_m=float(abs(dd[2])),
                     reconverge_s=st["reconverge_s"], t_end_eval_s=float(acc.t_eval[kd]),
                     t_end_eval_after_nav_start_s=float(acc.t_eval[kd] - t0))
        k = np.flatnonzero(tg >= s + d)
        if len(k):
            r = g.iloc[int(k[0])]
            e.update(first_fix_after_t_s=float(r.t_s), first_fix_after_nav_start_s=float(r.t_s - t0),
                     innov_hor_m=float(math.hypot(r.y0, r.y1)),
                     innov_ver_m=float(abs(r.y2)), innov_accepted=bool(r.accepted))
        out.append(e)
    basis = "truth" if acc.err is not None else "gps_innovation"
    kh, kv = ("hor_err_end_m", "ver_err_end_m") if basis == "truth" else ("innov_hor_m", "innov_ver_m")
    agg = {"basis": basis, "n": 0}
    for key in (kh, kv) + (("hor_drift_m", "ver_drift_m") if basis == "truth" else ()):
        x = np.array([e[key] for e in out if key in e])
        agg["n"] = max(agg["n"], len(x))
        if len(x):
            agg[key] = {"mean": float(x.mean()), "rms": float(np.sqrt(np.mean(x * x))), "max": float(x.max())}
    return out, agg
