"""Vector sine and cosine on contiguous float64 data, and borrowed arrays, as Numba intrinsics.

``make_vsincos(W)`` returns ``vsincos(x, i, s, j, c, k)``: the sine and cosine of ``W``
values at once, :func:`sleighsync.engine.trig.sincos_reduced` written as vector operations
(every element the scalar function's bits). The field hands it every lane's headings and
forcing phase, four at a time: LLVM did not vectorise the scalar function inside the field's
loops (the arrays might overlap), and the four-wide form made the Fig. 5 sweep about 15 %
faster (``docs/performance.md``).

``borrowed(a)`` (any width) is the array ``a`` without its reference: the same data, shape and
strides, a NULL meminfo. A compiled function increfs every array argument on entry and
decrefs it on exit, each an atomic read-modify-write (a full fence), and Numba's reference-count
pruning leaves those pairs in place in the large kernels (the lane field, the lane stepper):
120 atomic operations per DOP853 step of the field alone. Passed a borrowed array they test
for NULL and do nothing. The caller must keep the owning array alive for as long as the view
is used, so the runner passes borrowed views only as call arguments, made at the call from
arrays it still uses afterwards; a callee must not keep or return one.
"""

from __future__ import annotations

from functools import cache

from llvmlite import ir
from numba import types
from numba.core.errors import TypingError
from numba.extending import intrinsic


def _check(arrays, offsets=()):
    for a in arrays:
        if not (isinstance(a, types.Array) and a.dtype == types.float64 and a.layout == "C"):
            raise TypingError(f"vector ops need C-contiguous float64 arrays, got {a}")
    for o in offsets:
        if not isinstance(o, types.Integer):
            raise TypingError(f"vector op offsets must be integers, got {o}")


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
    for k, t in enumerate(ty.types):  # a tuple (the tableau): its arrays borrowed
        val = builder.insert_value(val, _borrow(context, builder, t,
                                                builder.extract_value(val, k)), k)
    return val


def _borrowable(ty):
    return isinstance(ty, types.Array) or (isinstance(ty, types.BaseTuple) and all(
        _borrowable(t) or isinstance(t, types.Integer) for t in ty.types))


@intrinsic
def borrowed(typingctx, a):
    """``a`` as a view that holds no reference to its memory (see the module docstring); of
    a tuple (a :class:`~sleighsync.engine.tableaux.Tableau`), its arrays."""
    if not _borrowable(a):
        raise TypingError(f"borrowed needs an array or a tuple of arrays, got {a}")

    def codegen(context, builder, sig, args):
        return _borrow(context, builder, sig.args[0], args[0])

    return a(a), codegen


@cache
def make_vsincos(W: int):
    """``vsincos(x, i, s, j, c, k)``: ``s.flat[j:j+W], c.flat[k:k+W] = sin, cos of
    x.flat[i:i+W]``, :func:`sleighsync.engine.trig.sincos_reduced` on ``W`` values at once.

    The same operations in the same order as the scalar function, each a ``<W x double>``
    operation carrying ``contract`` like Numba's scalar code, so the backend fuses the same
    multiply-adds and every element is bit-for-bit the scalar result (``tests/test_lanes.py``).
    An argument outside ``|x| < REDUCTION_LIMIT`` (or NaN) is replaced by 0 before the
    float-to-int conversion, whose result would be undefined; the caller puts libm's values
    in its place (``in_range``). All ``W`` inputs are loaded before the outputs are stored, so
    ``s`` or ``c`` may be ``x`` itself.
    """
    from . import trig as T

    vty = ir.VectorType(ir.DoubleType(), W)
    ity = ir.VectorType(ir.IntType(64), W)
    FL = ("contract",)

    def const(v):
        return ir.Constant(vty, [float(v)] * W)

    def iconst(v):
        return ir.Constant(ity, [int(v)] * W)

    def ptr(context, builder, aty, aval, off):
        ary = context.make_array(aty)(context, builder, aval)
        return builder.bitcast(builder.gep(ary.data, [off]), vty.as_pointer())

    def body(builder, x):
        add = lambda a, b: builder.fadd(a, b, flags=FL)  # noqa: E731
        sub = lambda a, b: builder.fsub(a, b, flags=FL)  # noqa: E731
        mul = lambda a, b: builder.fmul(a, b, flags=FL)  # noqa: E731
        ok = builder.and_(builder.fcmp_ordered("<", x, const(T.REDUCTION_LIMIT)),
                          builder.fcmp_ordered(">", x, const(-T.REDUCTION_LIMIT)))
        x = builder.select(ok, x, const(0.0))
        fn = sub(add(mul(x, const(T._INVPIO2)), const(T._ROUND)), const(T._ROUND))
        q = builder.and_(builder.fptosi(fn, ity), iconst(3))
        r = sub(x, mul(fn, const(T._PIO2_1)))
        w = mul(fn, const(T._PIO2_2))
        t = r
        r = sub(t, w)
        w = sub(mul(fn, const(T._PIO2_2T)), sub(sub(t, r), w))
        y0 = sub(r, w)
        y1 = sub(sub(r, y0), w)
        z = mul(y0, y0)
        v = mul(z, y0)
        def horner(cs):  # cs[0] + z (cs[1] + z (...)), as the scalar code nests it
            acc = const(cs[-1])
            for cf in cs[-2::-1]:
                acc = add(const(cf), mul(z, acc))
            return acc

        rs = horner((T._S2, T._S3, T._S4, T._S5, T._S6))
        s = sub(y0, sub(sub(mul(z, sub(mul(const(0.5), y1), mul(v, rs))), y1),
                        mul(v, const(T._S1))))
        rc = mul(z, horner((T._C1, T._C2, T._C3, T._C4, T._C5, T._C6)))
        hz = mul(const(0.5), z)
        wc = sub(const(1.0), hz)
        c = add(wc, add(sub(sub(const(1.0), wc), hz), sub(mul(z, rc), mul(y0, y1))))
        odd = builder.icmp_signed("==", builder.and_(q, iconst(1)), iconst(1))
        a = builder.select(odd, c, s)
        b = builder.select(odd, s, c)
        sa = builder.select(builder.icmp_signed("!=", builder.and_(q, iconst(2)), iconst(0)),
                            const(-1.0), const(1.0))
        sb = builder.select(builder.icmp_signed(
            "!=", builder.and_(builder.add(q, iconst(1)), iconst(2)), iconst(0)),
            const(-1.0), const(1.0))
        return mul(sa, a), mul(sb, b)

    @intrinsic
    def vsincos(typingctx, x, i, s, j, c, k):
        _check((x, s, c), (i, j, k))

        def codegen(context, builder, sig, args):
            xv = builder.load(ptr(context, builder, sig.args[0], args[0], args[1]), align=8)
            sv, cv = body(builder, xv)
            builder.store(sv, ptr(context, builder, sig.args[2], args[2], args[3]), align=8)
            builder.store(cv, ptr(context, builder, sig.args[4], args[4], args[5]), align=8)
            return context.get_dummy_value()

        return types.void(x, i, s, j, c, k), codegen

    return vsincos
