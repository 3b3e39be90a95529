"""Measurements written outside the package: subclass :class:`UserMeasurement` in your own script,
give it a table (``t_s`` + value columns) and pass it to :func:`irsfusion.aided`,
:func:`irsfusion.compare` or :func:`irsfusion.run_logs` with ``measurements=[...]``.

A user measurement is a measurement model like the package's own (pyins'
``Measurement.compute_matrices(time, pva) -> (z, H, R)``): for each row of its table, at the IMU
sample at or just after ``t_s`` (the filter's one epoch rule, :func:`.base.epoch_rows`), its
:meth:`UserMeasurement.measure` receives the reading's time, the navigation state (a
:class:`NavView`) and the row's values, and returns

    z (dim,)      the innovation, INS-predicted minus measured: z = h(nav) - y (the package's sign),
    H (dim, 9)    dz/d(dx) over the navigation error dx = computed - true, in the phi convention
                  (Groves 2013 Sec. 14.2.1 / 14.1.4: position N, E, D in m, velocity N, E, D in
                  m/s, attitude phi N, E, D in rad, C~_bn = C_bn (I + [phi x])); the columns are
                  named by :data:`POS`, :data:`VEL`, :data:`ATT`; the filter maps H to its own
                  error model (psi: H_psi = H_phi T, :func:`irsfusion.errors.fill_T`),
    R (dim, dim)  the reading's noise covariance,

or None (no update at that row). The filter gates it against the chi-square threshold of ``dim``
degrees of freedom, applies it in the stacked update of its epoch
(:func:`irsfusion.measurements.stacked.stacked_epoch`), and writes its innovations
(innovations.csv ``innov_<name>_<i>``) and NIS (summary ``nis_<name>_mean``,
``<name>_accepted``, ``<name>_rejected``). :meth:`UserMeasurement.check_jacobian` compares H
with central finite differences of the user's own h(nav) through the package's error injection
(:func:`irsfusion.errors.inject_error`), so a wrong sign or a missing term shows before a run.
Both navigation frames: in the wander-azimuth frame the user sees the NED state of the wander
solution (navframe.to_ned) and its H, over the NED phi errors, is mapped to the wander psi errors
(:func:`_ned_phi_to_wander_psi`). That mapping needs a north (the NED phi errors are against the
true NED frame, errors.fill_T's tan(lat)): within 1 deg of a pole a user measurement stops the run
with a ValueError naming it. No states of its own (its errors must be white; a sensor with states
of its own is a registry declaration, docs/extending.md "A sensor's own states").
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .base import Epoch, Measurement, epoch_rows

__all__ = ["POS", "VEL", "ATT", "N_NAV_ERR", "NavView", "JacobianCheck", "UserMeasurement", "check_measurements"]

# the columns of a user H: the navigation error as the package lays it out (irsfusion.state)
POS = slice(0, 3)  # position error north, east, down (m)
VEL = slice(3, 6)  # velocity error north, east, down (m/s)
ATT = slice(6, 9)  # attitude error phi about north, east, down (rad)
N_NAV_ERR = 9
_MAX_DIM = 3  # the stacked update gates blocks of up to 3 rows (stacked.gate_blocks)


@dataclasses.dataclass(frozen=True)
class NavView:
    """The navigation state at an epoch, named: ``lat_rad``, ``lon_rad``, ``alt_m`` (above the
    ellipsoid), ``vel_ned_mps`` (3,), ``quat_nb`` (4,) scalar first (body to NED); ``c_nb``
    the body-to-NED direction cosine matrix; ``array`` the package's (10,) row."""

    array: np.ndarray

    @classmethod
    def of(cls, nav) -> "NavView":
        a = np.array(nav, float)
        if a.shape != (10,):
            raise ValueError(f"a NED navigation state is 10 numbers (lat, lon, alt, vn, ve, vd, q0..q3), "
                             f"got shape {a.shape}")
        return cls(a)

    @property
    def lat_rad(self) -> float:
        return float(self.array[0])

    @property
    def lon_rad(self) -> float:
        return float(self.array[1])

    @property
    def alt_m(self) -> float:
        return float(self.array[2])

    @property
    def vel_ned_mps(self) -> np.ndarray:
        return self.array[3:6].copy()

    @property
    def quat_nb(self) -> np.ndarray:
        return self.array[6:10].copy()

    @property
    def c_nb(self) -> np.ndarray:
        from ..attitude import quat_to_mat

        return np.asarray(quat_to_mat(tuple(self.array[6:10])), float)


@dataclasses.dataclass(frozen=True)
class JacobianCheck:
    """:meth:`UserMeasurement.check_jacobian`'s verdict: ``H`` (dim, 9) from ``measure``, ``H_fd``
    from finite differences of h, ``max_error`` max |H - H_fd| over the entries scaled by
    ``atol + rtol |H_fd|`` (``ok``: at most 1), ``worst`` (row, column name) of that entry."""

    H: np.ndarray
    H_fd: np.ndarray
    max_error: float
    worst: tuple
    ok: bool


_COLUMN_NAMES = ("pos_north", "pos_east", "pos_down", "vel_north", "vel_east", "vel_down", "att_north", "att_east",
                 "att_down")
# finite-difference steps per error component: 1 m, 1 cm/s, 10 urad, where a first-order model
# of a smooth h is exact to < 1e-6 relative (central differences: error ~ h''' step^2 / 6)
_FD_STEPS = np.array([1.0, 1.0, 1.0, 1e-2, 1e-2, 1e-2, 1e-5, 1e-5, 1e-5])


class UserMeasurement:
    """Base class of a measurement defined in a user's script (module docstring). Subclasses set
    ``name`` (its innovations.csv sensor; not a package measurement's name), ``dim`` (1 to 3),
    ``columns`` (the table's value columns besides ``t_s``) and write :meth:`measure`. The
    table: a pandas DataFrame (or dict of columns) with ``t_s`` increasing and finite values."""

    name: str = ""
    dim: int = 1
    columns: tuple = ()

    def __init__(self, table):
        import pandas as pd

        cls = type(self).__name__
        if not isinstance(self.name, str) or not self.name.isidentifier():
            raise ValueError(f"{cls}.name must be an identifier (innovations.csv sensor), got {self.name!r}")
        if not (isinstance(self.dim, int) and 1 <= self.dim <= _MAX_DIM):
            raise ValueError(f"{cls}.dim must be 1 to {_MAX_DIM}, got {self.dim!r}")
        df = pd.DataFrame(table)
        need = ("t_s",) + tuple(self.columns)
        missing = [c for c in need if c not in df.columns]
        if missing:
            raise ValueError(f"{self.name}: table lacks column(s) {', '.join(missing)} (needs {', '.join(need)})")
        t = df["t_s"].to_numpy(float)
        vals = df[list(self.columns)].to_numpy(float).reshape(len(df), len(self.columns))
        bad = np.flatnonzero(~np.isfinite(t) | ~np.isfinite(vals).all(axis=1))
        if len(bad):
            raise ValueError(f"{self.name}: table row {int(bad[0])} is not finite")
        back = np.flatnonzero(np.diff(t) <= 0)
        if len(back):
            raise ValueError(f"{self.name}: t_s must increase, row {int(back[0]) + 1} ({t[back[0] + 1]!r} s) does not")
        self.t_s, self.values = t, vals

    def measure(self, t: float, nav: NavView, values: np.ndarray):
        """(z (dim,), H (dim, 9) over :data:`POS`, :data:`VEL`, :data:`ATT`, R (dim, dim)) of the
        reading ``values`` (one value per ``columns``) at time ``t`` (s), or None."""
        raise NotImplementedError(f"{type(self).__name__}.measure")

    def for_chunk(self, setup, t) -> "_Model":
        """The filter's model of the readings belonging to a chunk on sample times t (those whose
        IMU sample is t[1:]: consecutive chunks take each reading once, as the odometer's)."""
        idx, _, ok = epoch_rows(t, self.t_s)
        later = idx > 0
        return _Model(self, setup.layout, idx[later], np.flatnonzero(ok)[later], setup.frame_parts.name)

    def check_jacobian(self, h, nav, t: float = 0.0, values=None, rtol: float = 1e-3, atol: float = 1e-6,
                       steps=None) -> JacobianCheck:
        """Compare this measurement's H at ``nav`` (a :class:`NavView` or the (10,) row) with
        central finite differences of ``h(nav: NavView) -> (dim,)``, the user's own predicted
        measurement: column i is (h(x(+d e_i)) - h(x(-d e_i))) / 2d, x(dx) the computed state
        whose phi-convention error is dx (:func:`irsfusion.errors.inject_error`; dz/d(dx) = dh/d(dx)
        since z = h - y). ``steps`` (9,) the differences (default 1 m, 1 cm/s, 10 urad)."""
        from .. import errors
        from ..state import make_layout

        nv = nav if isinstance(nav, NavView) else NavView.of(nav)
        vals = np.zeros(len(self.columns)) if values is None else np.asarray(values, float)
        out = self.measure(float(t), nv, vals)
        if out is None:
            raise ValueError(f"{self.name}: measure returned None at the state given; no H to check")
        H = _checked(self, out)[1]
        lay = make_layout(False).ints  # POS, VEL, ATT first, as every filter's
        d = _FD_STEPS if steps is None else np.asarray(steps, float)
        H_fd = np.zeros((self.dim, N_NAV_ERR))
        for i in range(N_NAV_ERR):
            dx = np.zeros(lay.n)
            dx[i] = d[i]
            hp = np.asarray(h(NavView(errors.inject_error(nv.array, dx, errors.PHI, lay))), float).reshape(self.dim)
            hm = np.asarray(h(NavView(errors.inject_error(nv.array, -dx, errors.PHI, lay))), float).reshape(self.dim)
            H_fd[:, i] = (hp - hm) / (2.0 * d[i])
        scaled = np.abs(H - H_fd) / (atol + rtol * np.abs(H_fd))
        r, c = np.unravel_index(int(np.argmax(scaled)), scaled.shape)
        m = float(scaled[r, c])
        return JacobianCheck(H, H_fd, m, (int(r), _COLUMN_NAMES[c]), m <= 1.0)


def _checked(user, out):
    """(z, H, R) of a user's measure, shapes and finiteness checked (an error naming it)."""
    try:
        z, H, R = out
    except (TypeError, ValueError):
        raise ValueError(f"{user.name}: measure must return (z, H, R) or None, got {type(out).__name__}") from None
    d = user.dim
    z = np.asarray(z, float).reshape(-1)
    H = np.asarray(H, float)
    R = np.asarray(R, float)
    for what, a, shape in (("z", z, (d,)), ("H", H, (d, N_NAV_ERR)), ("R", R, (d, d))):
        if a.shape != shape:
            raise ValueError(f"{user.name}: measure's {what} has shape {a.shape}, expected {shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"{user.name}: measure's {what} is not finite")
    if np.any(np.linalg.eigvalsh(0.5 * (R + R.T)) <= 0):
        raise ValueError(f"{user.name}: measure's R must be symmetric positive definite, got {R.tolist()}")
    return z, H, R


class _Model(Measurement):
    """The filter's side of a :class:`UserMeasurement` over one chunk: rows (chunk-local IMU
    samples), the table rows they read, H embedded in the filter's error state."""

    def __init__(self, user, layout, rows, table_rows, frame="ned"):
        self.user, self.layout, self.frame = user, layout, frame
        self.name, self.dim = user.name, user.dim
        self.rows = np.asarray(rows, np.int64)
        self.table_rows = np.asarray(table_rows, np.int64)

    def measure(self, j: int, ep: Epoch):
        i = int(self.table_rows[j])
        nav = np.array(ep.nav, float)
        if self.frame != "ned":  # the user's NED view of the wander row (wander.to_ned, as navframe.to_ned)
            from ..wander import to_ned

            nav = np.asarray(to_ned(nav[None])[0][0], float)
        out = self.user.measure(float(self.user.t_s[i]), NavView(nav), self.user.values[i].copy())
        if out is None:
            return None
        z, h9, R = _checked(self.user, out)
        if self.frame != "ned":
            h9 = _ned_phi_to_wander_psi(self.user.name, h9, nav, ep.nav)
        H = np.zeros((self.dim, self.layout.n))
        lay = self.layout
        H[:, lay.POS], H[:, lay.VEL], H[:, lay.ATT] = h9[:, POS], h9[:, VEL], h9[:, ATT]
        return z, H, R


def _ned_phi_to_wander_psi(name, h9, nav10, wnav):
    """H (dim, 9) over the NED phi errors at the NED state nav10 as H over the wander psi errors
    of the WNAV row wnav: H_phi T (NED psi, errors.fill_T), then the NED psi vectors are the
    wander psi ones turned by C_w^n = Rz(alpha)^T on position, velocity and attitude
    (measurements.wander: e^c = Rz(alpha) e^n, alpha from C_e^w). ValueError within 1 deg of a pole,
    where the NED phi errors are undefined."""
    import math

    from .. import errors
    from ..state import make_layout

    if abs(nav10[0]) > math.radians(89.0):
        raise ValueError(f"{name}: a user measurement's H is over the NED phi errors, undefined within 1 deg of a "
                         f"pole (latitude {math.degrees(nav10[0]):.4f} deg)")
    lay = make_layout(False).ints._replace(n=N_NAV_ERR)  # POS, VEL, ATT first
    T = np.empty((N_NAV_ERR, N_NAV_ERR))
    errors.fill_T(T, nav10[0], nav10[2], nav10[3], nav10[4], nav10[5], lay, 1.0)
    alpha = math.atan2(wnav[5], wnav[2])
    ca, sa = math.cos(alpha), math.sin(alpha)
    rt = np.array([[ca, sa, 0.0], [-sa, ca, 0.0], [0.0, 0.0, 1.0]])  # Rz(alpha)^T
    rot = np.zeros((N_NAV_ERR, N_NAV_ERR))
    for b in (POS, VEL, ATT):
        rot[b, b] = rt
    return h9 @ T @ rot


def check_measurements(measurements) -> tuple:
    """The ``measurements=`` argument of the API as a tuple of :class:`UserMeasurement` (None:
    none); TypeError / ValueError naming the bad item or the repeated name."""
    from ..catalog import MEASUREMENTS

    if measurements is None:
        return ()
    if isinstance(measurements, UserMeasurement):
        measurements = (measurements,)
    out = tuple(measurements)
    seen = set()
    for k, m in enumerate(out):
        if not isinstance(m, UserMeasurement):
            raise TypeError(f"measurements[{k}]: expected a UserMeasurement instance, got {type(m).__name__}")
        if m.name in MEASUREMENTS:
            raise ValueError(f"measurements[{k}]: name {m.name!r} is a package measurement; choose another")
        if m.name in seen:
            raise ValueError(f"measurements[{k}]: name {m.name!r} repeated")
        seen.add(m.name)
    return out
