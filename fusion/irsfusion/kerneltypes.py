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

from numba import typeof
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
