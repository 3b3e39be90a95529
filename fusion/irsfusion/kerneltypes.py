"""Fast numba typing of the named tuples the compiled kernels take (state.LayoutIndex,
state.Taus).

numba types every argument of a call to a compiled function; for a named tuple it types each
field, and the aided loop passes one to several kernels at every GPS epoch. Every LayoutIndex
has the same numba type (a named tuple of int64), every Taus too (of float64), so the type is
computed once from a sample and returned by a typeof registered for the class
(numba.extending.typeof_impl, a singledispatch on the Python type): the same type object, so
compiled and cached signatures are unchanged. Measured on a call taking one LayoutIndex: 3.1 us
before, 2.3 us after (loaded machine); the rest is numba unboxing the fields, which this does not
change (README, Speed). Imported by the kernel modules (errors, filtercore) before any kernel is
called.
"""

from numba import njit, typeof
from numba.extending import typeof_impl

from .state import LayoutIndex, Taus


def _register(cls, sample):
    ty = typeof(sample)  # numba's own typing of a representative value

    @typeof_impl.register(cls)
    def _typeof(val, c):
        return ty

    return ty


LAYOUT_INDEX_TYPE = _register(LayoutIndex, LayoutIndex(*([0] * len(LayoutIndex._fields))))
TAUS_TYPE = _register(Taus, Taus(*([0.0] * len(Taus._fields))))


# rebuilt inside a kernel from plain tuples (measurements.gps.gps_step: a plain tuple of numbers
# is typed in numba's C dispatcher, 1.2 us a call less than a named tuple); written out field by
# field (numba's inlining does not take *args), so the field counts are checked here
if len(LayoutIndex._fields) != 21 or len(Taus._fields) != 6:  # pragma: no cover - a new field needs both below
    raise ImportError("kerneltypes.layout_from_tuple / taus_from_tuple: update them for the new fields of "
                      f"LayoutIndex ({len(LayoutIndex._fields)}) / Taus ({len(Taus._fields)})")


@njit(cache=True, inline="always")
def layout_from_tuple(t):
    return LayoutIndex(t[0], t[1], t[2], t[3], t[4], t[5], t[6], t[7], t[8], t[9], t[10], t[11], t[12], t[13], t[14],
                       t[15], t[16], t[17], t[18], t[19], t[20])


@njit(cache=True, inline="always")
def taus_from_tuple(t):
    return Taus(t[0], t[1], t[2], t[3], t[4], t[5])
