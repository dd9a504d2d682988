"""Every use of Numba's internals or of its undocumented behaviour in the engine, in one place.

Each item here says what it relies on, and ``tests/test_numba_compat.py`` fails loudly, with the
item's name, when a Numba release changes it. Moving the tested Numba range (``pyproject.toml``)
means running that test file first. (The compile cache's internals are :mod:`._jitcache`'s.)

* :func:`borrowed`: an array passed without its reference. It relies on Numba's array data
  model having exactly the fields it copies, and on NRT's incref and decref doing nothing for a
  NULL meminfo.
* :func:`clone_function`: one kernel compiled under several names with different globals. It
  relies on Numba's on-disk cache keying each function by its ``__qualname__`` (a clone under
  its own name gets its own cache entry).
"""

from __future__ import annotations

from types import FunctionType

from llvmlite import ir
from numba import types
from numba.core.errors import TypingError
from numba.extending import intrinsic

ARRAY_FIELDS = ("meminfo", "parent", "nitems", "itemsize", "data", "shape", "strides")
"""The fields of Numba's array struct, as :func:`borrowed` builds it (a test checks them)."""


def _borrow(context, builder, ty, val):
    if isinstance(ty, types.Array):
        src = context.make_array(ty)(context, builder, val)
        dst = context.make_array(ty)(context, builder)
        for field in ("nitems", "itemsize", "data", "shape", "strides"):
            setattr(dst, field, getattr(src, field))
        dst.meminfo = ir.Constant(dst.meminfo.type, None)
        dst.parent = ir.Constant(dst.parent.type, None)
        return dst._getvalue()
    if not isinstance(ty, types.BaseTuple):  # an integer of the tableau: as it is
        return val
    for k, t in enumerate(ty.types):  # a tuple (a record): its arrays borrowed
        val = builder.insert_value(val, _borrow(context, builder, t,
                                                builder.extract_value(val, k)), k)
    return val


def _borrowable(ty):
    return isinstance(ty, types.Array) or (isinstance(ty, types.BaseTuple) and all(
        _borrowable(t) or isinstance(t, types.Integer) for t in ty.types))


@intrinsic
def borrowed(typingctx, a):
    """``a`` as a view that holds no reference to its memory; of a record (a named tuple, such
    as a :class:`~sleighsync.engine.tableaux.Tableau`), its arrays.

    The same data, shape and strides with a NULL meminfo. A compiled function increfs every
    array argument on entry and decrefs it on exit, each an atomic read-modify-write (a full
    fence), and Numba's reference-count pruning leaves those pairs in place in the large
    kernels (the lane field, the lane stepper): 120 atomic operations per DOP853 step of the
    field alone. Given a borrowed array they test for NULL and do nothing.

    The rule: the owner must stay referenced, in the same function, for as long as the view
    or any view of it is used; a borrowed view is never returned, stored in an array or a
    record, or kept by a callee. (The runner makes them at its calls, and ``borrowed(Pm)[k]``
    for one step, from arguments it holds.)
    """
    if not _borrowable(a):
        raise TypingError(f"borrowed needs an array or a record of arrays, got {a}")

    def codegen(context, builder, sig, args):
        return _borrow(context, builder, sig.args[0], args[0])

    return a(a), codegen


def clone_function(func, name: str, **globals_):
    """A copy of the plain function ``func`` named ``name``, whose globals are ``func``'s with
    ``globals_`` replaced: one source compiled as several kernels (say, per lane count).

    A module-level function with its variant's values in its globals, not a closure: Numba
    keys a cached closure on its pickled cells, and a compiled function pickles with a
    per-process id, so a closure over a kernel would be compiled again in every process. Each
    clone's own ``__qualname__`` gives it its own cache entry; two clones under one name would
    share an index, and one could load the other's machine code.
    """
    env = dict(func.__globals__)
    env.update(globals_)
    f = FunctionType(func.__code__, env, name)
    f.__qualname__ = name
    f.__doc__ = func.__doc__
    f.__module__ = func.__module__
    return f
