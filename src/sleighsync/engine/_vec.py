"""Four doubles as one Numba value, ``f64x4`` (an LLVM ``<4 x double>``), and the lane helpers.

The four-lane field and stepper hold one quantity of all four lanes in one variable: ``u =
ld(y, row * 4)`` loads a row of four lanes, ``u * w + b * c`` is four multiply-adds at once,
``st(dy, row * 4, du)`` stores them. Unlike arithmetic on rows of an array (which Numba and
LLVM keep in memory, since they cannot rule out that two rows overlap), the values stay in
registers, and LLVM emits packed AVX instructions.

Every operation is the elementwise scalar operation written the same way, carrying LLVM's
``contract`` flag as Numba's ``fastmath={"contract"}`` emits it for scalar code, so the backend
fuses the same multiply-adds and each lane's results are the bits of the scalar code
(``tests/test_lanes.py`` holds the four-lane field and stepper to the one-lane ones, to the
bit). Arithmetic: ``+ - * /`` and unary ``-`` between two ``f64x4`` or an ``f64x4`` and a float
(broadcast); no in-place forms: write ``a = a + b``, not ``a += b``, which is refused
(Numba lowers an in-place operator on an immutable type with its copying form anyway).

``lane_ops(L)`` returns ``(ld, st, splat, lane, vabs, vmax)`` for ``L`` lanes: with ``L = 4``
the ``f64x4`` versions, with ``L = 1`` the same calls on plain floats, so one source serves
both (the one-lane field is the scalar code). ``vabs`` and ``vmax`` are ``abs`` and Python's ``max``
(``b if b > a else a``) elementwise; on floats they are ``abs`` and ``max`` themselves.
Offsets are element offsets into C-contiguous float64 arrays; nothing checks bounds.
"""

from __future__ import annotations

import operator
from functools import cache

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.core.errors import TypingError
from numba.core.typing.templates import ConcreteTemplate, infer_global, signature
from numba.extending import intrinsic, lower_builtin, models, register_model

W = 4
_VTY = ir.VectorType(ir.DoubleType(), W)
_FL = ("contract",)


class F64x4(types.Type):
    """The Numba type of four doubles in one vector register."""

    def __init__(self):
        super().__init__(name="f64x4")


f64x4 = F64x4()


@register_model(F64x4)
class _F64x4Model(models.PrimitiveModel):
    def __init__(self, dmm, fe_type):
        super().__init__(dmm, fe_type, _VTY)


def _splat(builder, x):
    v = builder.insert_element(ir.Constant(_VTY, ir.Undefined), x, ir.Constant(ir.IntType(32), 0))
    return builder.shuffle_vector(v, ir.Constant(_VTY, ir.Undefined),
                                  ir.Constant(ir.VectorType(ir.IntType(32), W), [0] * W))


def _vec(context, builder, ty, val):
    if isinstance(ty, F64x4):
        return val
    return _splat(builder, context.cast(builder, val, ty, types.float64))


_BINOPS = {operator.add: "fadd", operator.sub: "fsub", operator.mul: "fmul",
           operator.truediv: "fdiv"}
_CASES = [signature(f64x4, f64x4, f64x4), signature(f64x4, types.float64, f64x4),
          signature(f64x4, f64x4, types.float64)]


def _register_typing(op):
    @infer_global(op)
    class _Typing(ConcreteTemplate):
        cases = _CASES


def _register_binop(op, name):
    _register_typing(op)

    def impl(context, builder, sig, args):
        a = _vec(context, builder, sig.args[0], args[0])
        b = _vec(context, builder, sig.args[1], args[1])
        return getattr(builder, name)(a, b, flags=_FL)

    for case in _CASES:
        lower_builtin(op, *case.args)(impl)


for _op, _name in _BINOPS.items():
    _register_binop(_op, _name)


@infer_global(operator.neg)
class _NegTyping(ConcreteTemplate):
    cases = [signature(f64x4, f64x4)]


@lower_builtin(operator.neg, F64x4)
def _neg(context, builder, sig, args):
    return builder.fneg(args[0], flags=_FL)


def _check_array(a, what):
    if not (isinstance(a, types.Array) and a.dtype == types.float64 and a.layout == "C"):
        raise TypingError(f"{what} needs a C-contiguous float64 array, got {a}")


def _ptr(context, builder, aty, aval, off, pty):
    ary = context.make_array(aty)(context, builder, aval)
    return builder.bitcast(builder.gep(ary.data, [off]), pty.as_pointer())


@intrinsic
def ld4(typingctx, a, i):
    """``a.flat[i:i+4]`` as an ``f64x4``."""
    _check_array(a, "ld4")

    def codegen(context, builder, sig, args):
        return builder.load(_ptr(context, builder, sig.args[0], args[0], args[1], _VTY), align=8)

    return f64x4(a, i), codegen


@intrinsic
def st4(typingctx, a, i, v):
    """``a.flat[i:i+4] = v``."""
    _check_array(a, "st4")

    def codegen(context, builder, sig, args):
        v = _vec(context, builder, sig.args[2], args[2])
        builder.store(v, _ptr(context, builder, sig.args[0], args[0], args[1], _VTY), align=8)
        return context.get_dummy_value()

    return types.void(a, i, v), codegen


@intrinsic
def splat4(typingctx, x):
    """``x`` in all four lanes."""

    def codegen(context, builder, sig, args):
        return _vec(context, builder, sig.args[0], args[0])

    return f64x4(x), codegen


@intrinsic
def lane4(typingctx, v, k):
    """Lane ``k`` of ``v``, a float."""

    def codegen(context, builder, sig, args):
        return builder.extract_element(args[0], args[1])

    return types.float64(v, k), codegen


@intrinsic
def vabs4(typingctx, v):
    """``abs`` of each lane."""

    def codegen(context, builder, sig, args):
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(_VTY, [_VTY]),
                                            "llvm.fabs.v4f64")
        return builder.call(fn, [args[0]])

    return f64x4(v), codegen


@intrinsic
def vmax4(typingctx, a, b):
    """Python's ``max(a, b)`` in each lane: ``b if b > a else a``."""

    def codegen(context, builder, sig, args):
        a = _vec(context, builder, sig.args[0], args[0])
        b = _vec(context, builder, sig.args[1], args[1])
        return builder.select(builder.fcmp_ordered(">", b, a), b, a)

    return f64x4(a, b), codegen


@intrinsic
def ld1(typingctx, a, i):
    """``a.flat[i]``: :func:`ld4` for one lane."""
    _check_array(a, "ld1")

    def codegen(context, builder, sig, args):
        return builder.load(_ptr(context, builder, sig.args[0], args[0], args[1],
                                 ir.DoubleType()))

    return types.float64(a, i), codegen


@intrinsic
def st1(typingctx, a, i, x):
    """``a.flat[i] = x``: :func:`st4` for one lane."""
    _check_array(a, "st1")

    def codegen(context, builder, sig, args):
        x = context.cast(builder, args[2], sig.args[2], types.float64)
        builder.store(x, _ptr(context, builder, sig.args[0], args[0], args[1], ir.DoubleType()))
        return context.get_dummy_value()

    return types.void(a, i, x), codegen


@intrinsic
def splat1(typingctx, x):
    """``x`` as a float: :func:`splat4` for one lane."""

    def codegen(context, builder, sig, args):
        return context.cast(builder, args[0], sig.args[0], types.float64)

    return types.float64(x), codegen


@intrinsic
def lane1(typingctx, x, k):
    """``x`` itself: :func:`lane4` for one lane."""

    def codegen(context, builder, sig, args):
        return args[0]

    return types.float64(x, k), codegen


@intrinsic
def vabs1(typingctx, x):
    """``abs(x)`` of a float: :func:`vabs4` for one lane."""

    def codegen(context, builder, sig, args):
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(
            ir.DoubleType(), [ir.DoubleType()]), "llvm.fabs.f64")
        return builder.call(fn, [context.cast(builder, args[0], sig.args[0], types.float64)])

    return types.float64(x), codegen


@intrinsic
def vmax1(typingctx, a, b):
    """Python's ``max(a, b)`` of two floats: :func:`vmax4` for one lane."""

    def codegen(context, builder, sig, args):
        a = context.cast(builder, args[0], sig.args[0], types.float64)
        b = context.cast(builder, args[1], sig.args[1], types.float64)
        return builder.select(builder.fcmp_ordered(">", b, a), b, a)

    return types.float64(a, b), codegen


@cache
def lane_ops(L: int):
    """``(ld, st, splat, lane, vabs, vmax)`` for ``L`` lanes (1 or 4), as the module
    docstring says."""
    if L == W:
        return ld4, st4, splat4, lane4, vabs4, vmax4
    if L == 1:
        return ld1, st1, splat1, lane1, vabs1, vmax1
    raise ValueError(f"lane_ops: 1 or {W} lanes, got {L}")
