"""The error state, named once: state blocks, the layout derived from them, the indices the
compiled kernels read by name, the navigation-vector indices, and the continuous noise of the
sensor-error states.

State blocks (error convention dx = computed - true; :mod:`irsfusion.errors` for the models)
    block  size  contributed by                      driving noise
    POS    3     navigation error (errors)           -
    VEL    3     navigation error (errors)           W_ACCEL (accelerometer white noise)
    ATT    3     navigation error (errors)           W_GYRO (gyro white noise)
    BG, BA 3+3   IMU biases (sensors/imu)            W_BG, W_BA
    BARO   1     baro measurement (measurements/baro) W_BARO
    SG, SA 3+3   IMU scale factors, optional          W_SG, W_SA
    GPS    3     GPS position Gauss-Markov error, optional (measurements/gps) W_GPS
    ODO    1     odometer scale-factor error, optional (measurements/odometer) -  (random constant)
    LEVER  3     GPS antenna lever-arm error, body x y z, optional (measurements/gps) -  (random constant)
    MOUNT  3     IMU-to-vehicle mounting (boresight) roll, pitch, yaw error, optional
                 (measurements/mounting, for NHC and odometer) -  (random constant)
    TOFF   1     GPS time-tag lag against the IMU clock, s, optional (measurements/gps) - (random constant)
    MG, MA 6+6   IMU misalignment / non-orthogonality, the off-diagonals of M (sensors/imu), optional
                 -  (random constants)
    CLK    2     GNSS receiver clock bias (m) and drift (m/s), tight coupling, optional
                 (measurements/gnss_tight; bias' = drift)         W_CLK (gnss/clock: h0, h-2)
    RB     32    pseudorange bias per GPS satellite (PRN 1-32), tight coupling, optional
                 (measurements/gnss_tight)                        W_RB (random walk)
    BGM, BAM 3+3 the in-run first-order Gauss-Markov part of the gyro / accelerometer bias, optional
                 ([filter] bias_gm_states; the sensed bias is BG + BGM, BA + BAM)  W_BGM, W_BAM
A layout is the concatenation of the blocks a filter is composed of (:func:`layout_from_blocks`);
a block's position is wherever the composition puts it. Compiled kernels receive
:attr:`StateLayout.ints`, a :class:`LayoutIndex` named tuple of start indices (``lay.BG``;
-1 for a block the composition does not contain), so no kernel knows a position.

Navigation vector (10,): [lat rad, lon rad, h m, vN, vE, vD m/s, q0..q3 (quat_nb, scalar first)];
:data:`LAT`, :data:`LON`, :data:`ALT`, :data:`VN` .. :data:`VD`, :data:`Q0` (ints for the kernels)
and the slices :data:`NAV_VEL`, :data:`NAV_QUAT`. :data:`N_NAV_ERR` = 9 navigation error
components (POS, VEL, ATT), the NEES dimension.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

# ---- navigation vector ----------------------------------------------------------------------
LAT, LON, ALT = 0, 1, 2
VN, VE, VD = 3, 4, 5
Q0 = 6
N_NAV = 10
NAV_VEL = slice(VN, VD + 1)
NAV_QUAT = slice(Q0, Q0 + 4)
N_NAV_ERR = 9  # POS (3), VEL (3), ATT (3)


# ---- blocks ---------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class StateBlock:
    """One block of the error state: ``name`` (a :class:`LayoutIndex` field), ``size``,
    ``noise`` the name of its white driving-noise block (None: not driven), ``axes`` the
    component labels (a string of one character each, a tuple of labels for a block of matrix
    entries; "" for a scalar)."""

    name: str
    size: int
    noise: str | None
    axes: str
    aux: bool = False  # a generic block (aux_block): no LayoutIndex field of its own, in the AUX region
    # a generic block's output (aux_block): the SI unit of its components ("" none, or one per
    # component) and its aided.csv column names (() : the defaults of columns.state_columns)
    unit: str | tuple = ""
    columns: tuple = ()


def aux_block(name: str, size: int = 1, axes=None, unit="", columns=None) -> StateBlock:
    """A generic state block a sensor declares without editing this module (the registry's
    ``states`` hook, :class:`irsfusion.measurements.registry.SensorState`): placed in the layout's
    AUX region (after every named block), one white driving-noise input per component (W_AUX),
    its linear time-invariant dynamics given as F_aux (the compiled loop adds them to F:
    :func:`irsfusion.errors.fill_aux`). ``axes``: component labels (default "0", "1", ...).
    ``unit``: the SI unit of its components (one for all or one per component; a unit of
    :func:`irsfusion.columns.unit_suffix`, "" none), ``columns``: its estimate columns in
    aided.csv (one identifier per component; default ``<name>_<axis>_<unit suffix>`` in lower
    case, :func:`irsfusion.columns.state_columns`), each with its sigma ``sd_<column>``."""
    if not name.isidentifier() or name in LayoutIndex._fields:
        raise ValueError(f"aux state block {name!r}: an identifier that is not a named block ({', '.join(_STATE_NAMES)})")
    if not (isinstance(size, int) and size >= 1):
        raise ValueError(f"aux state block {name!r}: size must be an int >= 1, got {size!r}")
    axes = tuple(str(i) for i in range(size)) if axes is None else axes
    if size > 1 and len(axes) != size:
        raise ValueError(f"aux state block {name!r}: {len(axes)} axes for {size} components")
    units = (unit,) * size if isinstance(unit, str) else tuple(unit)
    if len(units) != size or not all(isinstance(u, str) for u in units):
        raise ValueError(f"aux state block {name!r}: unit must be one string or {size} strings, got {unit!r}")
    from .columns import unit_suffix

    for u in units:
        if u:
            unit_suffix(u, name)  # ValueError naming the block and the known units
    columns = () if columns is None else tuple(columns)
    if columns and (len(columns) != size or not all(isinstance(c, str) and c.isidentifier() for c in columns)
                    or len(set(columns)) != size):
        raise ValueError(f"aux state block {name!r}: columns must be {size} distinct identifiers, got {columns!r}")
    return StateBlock(name, size, "W_AUX", "" if size == 1 else axes, aux=True, unit=unit if isinstance(unit, str) else units,
                      columns=columns)


# navigation error (errors.py): POS and the white IMU noises that drive VEL and ATT
POS = StateBlock("POS", 3, None, "NED")
VEL = StateBlock("VEL", 3, None, "NED")
ATT = StateBlock("ATT", 3, None, "NED")
NAV_ERROR = (POS, VEL, ATT)
NAV_NOISE = (("W_GYRO", 3), ("W_ACCEL", 3))  # gyro (ATT) and accelerometer (VEL) white noise
# IMU sensor errors (sensors/imu.py: b_g, b_a, s_g, s_a of the increments' error model)
BG = StateBlock("BG", 3, "W_BG", "xyz")
BA = StateBlock("BA", 3, "W_BA", "xyz")
SG = StateBlock("SG", 3, "W_SG", "xyz")
SA = StateBlock("SA", 3, "W_SA", "xyz")
IMU_BIAS = (BG, BA)
IMU_SCALE = (SG, SA)
# aiding-sensor errors (contributed by their measurement models)
BARO = StateBlock("BARO", 1, "W_BARO", "")
GPS = StateBlock("GPS", 3, "W_GPS", "NED")
ODO = StateBlock("ODO", 1, None, "")  # odometer scale factor, a random constant (the tyre's rolling radius)
LEVER = StateBlock("LEVER", 3, None, "xyz")  # GPS antenna lever arm in the body frame, a random constant
MOUNT = StateBlock("MOUNT", 3, None, "rpy")  # IMU-to-vehicle boresight roll, pitch, yaw, a random constant
TOFF = StateBlock("TOFF", 1, None, "")  # GPS time-tag lag against the IMU clock (s), a random constant
# IMU misalignment / non-orthogonality: the six off-diagonals of M in measured = (I + S + M) true
# (sensors/imu.py; Groves 2013 Eq. 4.18), row-major (M_xy, M_xz, M_yx, M_yz, M_zx, M_zy: sensor axis i's
# sensitivity to body axis j), random constants
MISALIGN_AXES = ("xy", "xz", "yx", "yz", "zx", "zy")
MISALIGN_IJ = ((0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1))  # (i, j) of each component
MG = StateBlock("MG", 6, None, MISALIGN_AXES)
MA = StateBlock("MA", 6, None, MISALIGN_AXES)
IMU_MISALIGN = (MG, MA)
# the in-run Gauss-Markov bias drift of the IMU spec (sensors/imu.py b_gm: gyro_bias_gm_sigma_dph /
# gyro_bias_gm_tau_s, the accelerometer's likewise) as states of their own beside the turn-on (random
# constant + random walk) bias BG, BA: b = b_on + b_gm, db_gm/dt = -b_gm / tau + w (Groves 2013 Sec. 3.4.3;
# Maybeck 1979 Vol. 1 Sec. 4.9), optional ([filter] bias_gm_states)
BGM = StateBlock("BGM", 3, "W_BGM", "xyz")
BAM = StateBlock("BAM", 3, "W_BAM", "xyz")
# GNSS receiver clock of the tightly coupled filter (measurements/gnss_tight): bias b (m) and drift
# d (m/s), b' = d + w_f, d' = w_g (Brown & Hwang 4th ed. Sec. 9.3, two-state clock model)
CLK = StateBlock("CLK", 2, "W_CLK", ("bias", "drift"))
# per-satellite pseudorange bias of the tightly coupled filter (measurements/gnss_tight), GPS PRN 1-32:
# the slowly varying errors (SISRE, ionosphere and troposphere residuals) as random walks
RB = StateBlock("RB", 32, "W_RB", tuple(f"G{i:02d}" for i in range(1, 33)))


class LayoutIndex(NamedTuple):
    """Start index of every block in the error state (POS .. MA, then n) and in the noise input
    (W_GYRO .. W_GPS, then n_noise); -1 for a block the layout does not contain. A numba-
    compatible named tuple: the compiled kernels read ``lay.BG``, never a position."""

    POS: int
    VEL: int
    ATT: int
    BG: int
    BA: int
    BARO: int
    SG: int
    SA: int
    GPS: int
    ODO: int
    LEVER: int
    MOUNT: int
    TOFF: int
    MG: int
    MA: int
    CLK: int
    RB: int
    BGM: int
    BAM: int
    AUX: int  # the generic blocks of the registry's sensors (state.aux_block), after every named block
    n: int
    W_GYRO: int
    W_ACCEL: int
    W_BG: int
    W_BA: int
    W_BARO: int
    W_SG: int
    W_SA: int
    W_GPS: int
    W_CLK: int
    W_RB: int
    W_BGM: int
    W_BAM: int
    W_AUX: int  # one driving-noise input per AUX component, in the same order
    n_noise: int


_STATE_NAMES = LayoutIndex._fields[: LayoutIndex._fields.index("n")]
_NOISE_NAMES = LayoutIndex._fields[LayoutIndex._fields.index("n") + 1 : -1]


@dataclasses.dataclass(frozen=True)
class StateLayout:
    """Error-state and noise-input layout of one filter composition, as slices (None for a block
    it does not contain); ``n`` states, ``n_noise`` white-noise inputs, ``blocks`` the
    composition in order."""

    POS: slice
    VEL: slice
    ATT: slice
    BG: slice
    BA: slice
    BARO: slice | None
    SG: slice | None
    SA: slice | None
    n: int
    W_GYRO: slice
    W_ACCEL: slice
    W_BG: slice
    W_BA: slice
    W_BARO: slice | None
    W_SG: slice | None
    W_SA: slice | None
    n_noise: int
    GPS: slice | None = None
    W_GPS: slice | None = None
    ODO: slice | None = None
    LEVER: slice | None = None
    MOUNT: slice | None = None
    TOFF: slice | None = None
    MG: slice | None = None
    MA: slice | None = None
    CLK: slice | None = None
    W_CLK: slice | None = None
    RB: slice | None = None
    W_RB: slice | None = None
    BGM: slice | None = None
    W_BGM: slice | None = None
    BAM: slice | None = None
    W_BAM: slice | None = None
    AUX: slice | None = None
    W_AUX: slice | None = None
    blocks: tuple = ()

    @property
    def scale_factors(self) -> bool:
        return self.SG is not None

    @property
    def misalignment(self) -> bool:
        """The layout holds IMU misalignment states (MG and/or MA)."""
        return self.MG is not None or self.MA is not None

    @property
    def nav(self) -> slice:
        """The navigation error part (POS, VEL, ATT)."""
        return slice(self.POS.start, self.ATT.stop)

    @property
    def sensor(self) -> slice:
        """The sensor-error part: every state after the navigation error (fed back into the
        accumulated estimates)."""
        return slice(self.ATT.stop, self.n)

    @property
    def ints(self) -> LayoutIndex:
        """The :class:`LayoutIndex` of this layout, for the compiled kernels."""
        def start(name):
            s = getattr(self, name)
            return s.start if s is not None else -1

        return LayoutIndex(*(start(k) for k in _STATE_NAMES), self.n, *(start(k) for k in _NOISE_NAMES), self.n_noise)

    def has(self, block: StateBlock) -> bool:
        if block.aux:
            return any(b.name == block.name for b in self.blocks)
        return getattr(self, block.name) is not None

    def block(self, name: str) -> slice | None:
        """The slice of a block by name, a named or a generic (AUX) one; None when absent."""
        i = 0
        for b in self.blocks:
            if b.name == name:
                return slice(i, i + b.size)
            i += b.size
        return None

    def noise_block(self, name: str) -> slice | None:
        """The slice of a block's driving-noise inputs in the W vector (NAV_NOISE first, then each
        driven block's in the layout's order), by the block's name, a named or a generic (AUX)
        one; None when absent or undriven."""
        i = sum(size for _, size in NAV_NOISE)
        for b in self.blocks:
            if b.noise is not None:
                if b.name == name:
                    return slice(i, i + b.size)
                i += b.size
        return None

    def names(self) -> tuple[str, ...]:
        """State names in order, e.g. 'POS_N', 'ATT_D', 'BG_x', 'BARO'."""
        out = []
        for b in self.blocks:
            out += [b.name] if b.size == 1 else [f"{b.name}_{a}" for a in b.axes]
        return tuple(out)


def layout_from_blocks(blocks) -> StateLayout:
    """The layout of a composition: the blocks in the order given (the navigation error first:
    every kernel needs POS, VEL, ATT and the IMU biases), the noise inputs NAV_NOISE then the
    driving noise of each driven block in the same order."""
    blocks = tuple(blocks)
    names = [b.name for b in blocks]
    if len(set(names)) != len(names):
        raise ValueError(f"a state block appears twice in {names}")
    aux = [b.aux for b in blocks]
    if any(aux) and aux != sorted(aux):
        raise ValueError(f"the generic (aux) blocks come after every named block, got {names}")
    unknown = [b.name for b in blocks if b.name not in _STATE_NAMES and not b.aux] + \
        [b.noise for b in blocks if b.noise is not None and b.noise not in _NOISE_NAMES]
    if unknown:
        raise ValueError(f"blocks {unknown} are not LayoutIndex fields (add them in state.py)")
    if blocks[:3] != NAV_ERROR or any(b not in blocks for b in IMU_BIAS):
        raise ValueError(f"a layout starts with POS, VEL, ATT and holds BG, BA, got {names}")
    fields = {k: None for k in _STATE_NAMES + _NOISE_NAMES}
    i = 0
    for b in blocks:
        if b.aux:  # the AUX region: from the first generic block to the end
            fields["AUX"] = slice(fields["AUX"].start if fields["AUX"] else i, i + b.size)
        else:
            fields[b.name] = slice(i, i + b.size)
        i += b.size
    n = i
    i = 0
    for name, size in NAV_NOISE + tuple((b.noise, b.size) for b in blocks if b.noise is not None):
        if name == "W_AUX":
            fields[name] = slice(fields[name].start if fields[name] else i, i + size)
        else:
            fields[name] = slice(i, i + size)
        i += size
    return StateLayout(**fields, n=n, n_noise=i, blocks=blocks)


def make_layout(scale_factors: bool, gps_states: bool = False, misalignment: bool = False) -> StateLayout:
    """The standard composition (:func:`irsfusion.navigator.filter_setup` builds the same from
    its models): navigation error, IMU biases, baro bias, the optional IMU scale factors, the
    optional GPS Gauss-Markov error and the optional IMU misalignment -- 16 states, 22 with scale
    factors, 3 more with GPS states, 12 more with misalignment states."""
    return layout_from_blocks(NAV_ERROR + IMU_BIAS + (BARO,) + (IMU_SCALE if scale_factors else ()) +
                              ((GPS,) if gps_states else ()) + (IMU_MISALIGN if misalignment else ()))


# ---- continuous noise of the sensor-error states ----------------------------------------------


class Taus(NamedTuple):
    """Correlation times (s, inf: random walk / random constant) of the sensor-error blocks, for
    the compiled F (read by name: ``tau.BG``)."""

    BG: float
    BA: float
    BARO: float
    SG: float
    SA: float
    GPS: float
    BGM: float = math.inf  # the bias Gauss-Markov blocks (state.BGM, BAM), when the layout has them
    BAM: float = math.inf


@dataclasses.dataclass(frozen=True)
class NoiseParams:
    """Continuous-time noise of the error model, SI units (datasheet units are converted at the
    edges, :mod:`irsfusion.units`).

    gyro_arw   rad/sqrt(s)   white rate noise density (angle random walk)
    accel_vrw  m/s/sqrt(s)   white specific-force noise density (velocity random walk)
    For each sensor-error state x in (gyro_bias rad/s, accel_bias m/s^2, baro_bias m,
    gyro_scale 1, accel_scale 1, gps m):
    x_sigma    steady-state sigma of a first-order Gauss-Markov process (with x_tau finite);
               with x_tau = inf it only serves as the initial uncertainty (random constant)
    x_tau      correlation time, s; inf: random walk / random constant (F diagonal 0)
    x_rw       random-walk driving density, unit/sqrt(s)
    The white driving-noise intensity is q = 2 sigma^2 / tau + rw^2  (first-order Gauss-Markov,
    Brown & Hwang 4th ed. Ch. 2) -- rw^2 alone when tau = inf.
    """

    gyro_arw: float
    accel_vrw: float
    gyro_bias_sigma: float = 0.0
    gyro_bias_tau: float = math.inf
    gyro_bias_rw: float = 0.0
    accel_bias_sigma: float = 0.0
    accel_bias_tau: float = math.inf
    accel_bias_rw: float = 0.0
    baro_bias_sigma: float = 0.0
    baro_bias_tau: float = math.inf
    baro_bias_rw: float = 0.0
    gyro_scale_sigma: float = 0.0
    gyro_scale_tau: float = math.inf
    gyro_scale_rw: float = 0.0
    accel_scale_sigma: float = 0.0
    accel_scale_tau: float = math.inf
    accel_scale_rw: float = 0.0
    gps_sigma: float = 0.0
    gps_tau: float = math.inf
    gps_rw: float = 0.0
    gyro_gm_sigma: float = 0.0  # the BGM / BAM blocks: the spec's in-run Gauss-Markov bias (state.BGM)
    gyro_gm_tau: float = math.inf
    gyro_gm_rw: float = 0.0
    accel_gm_sigma: float = 0.0
    accel_gm_tau: float = math.inf
    accel_gm_rw: float = 0.0

    def __post_init__(self):
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name.endswith("_tau"):
                if not v > 0:
                    raise ValueError(f"{f.name} must be > 0 (inf for a random walk), got {v}")
            elif not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{f.name} must be finite and >= 0, got {v}")

    @property
    def taus(self) -> Taus:
        """Correlation times of the sensor-error blocks, s (:class:`Taus`)."""
        return Taus(float(self.gyro_bias_tau), float(self.accel_bias_tau), float(self.baro_bias_tau),
                    float(self.gyro_scale_tau), float(self.accel_scale_tau), float(self.gps_tau),
                    float(self.gyro_gm_tau), float(self.accel_gm_tau))

    def driving_intensity(self, name: str) -> float:
        """q of one sensor-error state ('gyro_bias', ..., 'accel_scale', 'gps'), unit^2/s."""
        sigma, tau, rw = (getattr(self, f"{name}_{k}") for k in ("sigma", "tau", "rw"))
        return (2.0 * sigma * sigma / tau if math.isfinite(tau) else 0.0) + rw * rw


# noise block -> NoiseParams name of its driving intensity
_DRIVING = {"W_BG": "gyro_bias", "W_BA": "accel_bias", "W_BARO": "baro_bias", "W_SG": "gyro_scale",
            "W_SA": "accel_scale", "W_GPS": "gps", "W_BGM": "gyro_gm", "W_BAM": "accel_gm"}


def noise_intensity(noise: NoiseParams, layout: StateLayout):
    """Diagonal of the continuous white-noise intensity Qc (n_noise,), ordered as the W_* blocks."""
    import numpy as np

    qc = np.zeros(layout.n_noise)
    qc[layout.W_GYRO] = noise.gyro_arw**2
    qc[layout.W_ACCEL] = noise.accel_vrw**2
    for w, name in _DRIVING.items():
        if getattr(layout, w) is not None:
            qc[getattr(layout, w)] = noise.driving_intensity(name)
    return qc
