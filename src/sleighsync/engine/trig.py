"""``sincos_reduced(x)``: sine and cosine from one argument reduction, inlined by LLVM.

The vector field needs ``cos theta_i`` and ``sin theta_i`` of every sleigh and the forcing
phase at every evaluation; with libm these are separate calls (about 20 ns for the pair on the
reference machine, half of the field's time). This is the classic fdlibm/FreeBSD algorithm,
inlined, with one reduction shared by both results:

* reduction ``x = k pi/2 + r`` by Cody-Waite with ``pi/2`` split in three parts (the first two
  exact in 33 bits), as ``__ieee754_rem_pio2``'s medium path with two rounds: ``r`` is carried
  as ``y0 + y1`` to about 118 bits, so even arguments within 1e-19 of a multiple of ``pi/2`` keep
  an absolute error near 1e-32;
* the minimax kernels ``__kernel_sin`` and ``__kernel_cos`` on ``[-pi/4, pi/4]`` (error
  below 1 ulp), with the tail ``y1`` folded in;
* the quadrant by selection, without branches.

Valid for ``|x| < 1e5`` (``k`` below 2^16, so ``k * pi/2_1`` is exact), which
:func:`in_range` tells; there is no branch inside, so that a loop over lanes stays
straight-line code. The caller takes ``math.sin``/``math.cos`` where ``in_range`` is False
(huge, infinite or NaN arguments), as ``model.make_rhs_lanes`` does in a separate loop.
``tests/test_lanes.py`` checks it against libm on a million arguments: never more than 1 ulp
apart.

The field itself calls the same algorithm written as ``<4 x double>`` operations
(:func:`sleighsync.engine._simd.make_vsincos`): four arguments at once, each result bit-for-bit
this function's (tested), which takes the constants from here. The scalar form serves the
detuned sleighs' own phases and the tests.
"""

from __future__ import annotations

from ._jitcache import njit  # numba.njit, the cache stamped with the sources

_INVPIO2 = 6.36619772367581382433e-01  # 2/pi
_PIO2_1 = 1.57079632673412561417e+00  # first 33 bits of pi/2
_PIO2_2 = 6.07710050630396597660e-11  # second 33 bits of pi/2
_PIO2_2T = 2.02226624879595063154e-21  # pi/2 - (_PIO2_1 + _PIO2_2)
_ROUND = 6755399441055744.0  # 1.5 * 2^52: adding and subtracting it rounds to an integer
_S1 = -1.66666666666666324348e-01
_S2 = 8.33333333332248946124e-03
_S3 = -1.98412698298579493134e-04
_S4 = 2.75573137070700676789e-06
_S5 = -2.50507602534068634195e-08
_S6 = 1.58969099521155010221e-10
_C1 = 4.16666666666666019037e-02
_C2 = -1.38888888888741095749e-03
_C3 = 2.48015872894767294178e-05
_C4 = -2.75573143513906633035e-07
_C5 = 2.08757232129817482790e-09
_C6 = -1.13596475577881948265e-11

REDUCTION_LIMIT = 1e5


@njit(cache=True, fastmath={"contract"})
def sincos_reduced(x):
    """``(sin x, cos x)`` for ``|x| < REDUCTION_LIMIT`` only: no branch, no call, so that
    loops over independent arguments stay straight-line code. Outside that range the result
    is meaningless and the float-to-int conversion inside is undefined for NaN and huge
    values: callers pass only arguments for which :func:`in_range` holds."""
    fn = (x * _INVPIO2 + _ROUND) - _ROUND  # nearest integer to x / (pi/2)
    q = int(fn) & 3
    r = x - fn * _PIO2_1  # exact: fn has at most 17 bits, _PIO2_1 33
    w = fn * _PIO2_2
    t = r
    r = t - w
    w = fn * _PIO2_2T - ((t - r) - w)  # error of the subtraction plus the next term
    y0 = r - w
    y1 = (r - y0) - w  # reduced argument = y0 + y1
    z = y0 * y0
    v = z * y0
    rs = _S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))
    s = y0 - ((z * (0.5 * y1 - v * rs) - y1) - v * _S1)
    rc = z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6)))))
    hz = 0.5 * z
    wc = 1.0 - hz
    c = wc + (((1.0 - wc) - hz) + (z * rc - y0 * y1))
    # quadrant q: (sin, cos) = (s, c), (c, -s), (-s, -c), (-c, s)
    odd = (q & 1) == 1
    a = c if odd else s
    b = s if odd else c
    sa = -1.0 if (q & 2) != 0 else 1.0
    sb = -1.0 if ((q + 1) & 2) != 0 else 1.0
    return sa * a, sb * b


@njit(cache=True, fastmath={"contract"})
def in_range(x):
    """True when :func:`sincos_reduced` is valid for ``x`` (False for NaN and infinities)."""
    return abs(x) < REDUCTION_LIMIT

