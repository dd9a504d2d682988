"""Vector sine and cosine on contiguous float64 data, as a Numba intrinsic.

``make_vsincos(W)`` returns ``vsincos(x, i, s, j, c, k)``: the sine and cosine of ``W``
values at once, :func:`sleighsync.engine.trig.sincos_reduced` written as vector operations
(every element the scalar function's bits). The field hands it every lane's headings and
forcing phase, four at a time: LLVM did not vectorise the scalar function inside the field's
loops (the arrays might overlap), and the four-wide form made the Fig. 5 sweep about 15 %
faster (``docs/performance.md``).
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
