"""Explicit embedded Runge-Kutta methods as tableau data.

A method is one :class:`Tableau` value: Butcher coefficients, error weights and dense-output
data, built by keyword with :func:`make_tableau`, which checks the method's identities. The value
is a named tuple of arrays and integers, which Numba passes into compiled code at no cost, so
the compiled stepper (:mod:`.stepper`) takes any method as one argument.
"""

from __future__ import annotations

from fractions import Fraction as F
from typing import NamedTuple

import numpy as np

from . import _dop853_tableau as _d8


class Tableau(NamedTuple):
    """An explicit embedded Runge-Kutta pair with FSAL and a dense output.

    ``A`` is (s+1)x(s+1) including the FSAL row (the new point), ``E`` are error weights over
    the s+1 stages, ``E3`` a second estimator (DOP853's combined 5th/3rd-order estimate; zeros
    when unused). Dense output: ``dense == 1`` polynomial ``P`` ((s+1) x q, SciPy's RK45
    form); ``dense == 2`` DOP853's extra stages ``A_ext``/``C_ext`` and ``D``. ``order`` is the
    order of the propagated solution, ``error_order`` that of the error estimate (the
    controller's exponent is ``1 / (error_order + 1)``).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    E: np.ndarray
    E3: np.ndarray
    P: np.ndarray
    A_ext: np.ndarray
    C_ext: np.ndarray
    D: np.ndarray
    order: int
    error_order: int
    dense: int

    @property
    def stages(self) -> int:
        """The number of stages ``s`` of one step (the length of ``B``; ``A`` has one row more, the
        FSAL row)."""
        return len(self.B)


DENSE_POLYNOMIAL = 1  # dense output y + h sum_k K_k sum_r P[k, r] x^(r+1)
"""``Tableau.dense`` for a dense output polynomial ``y + h sum_k K_k sum_r P[k, r] x^(r+1)``."""
DENSE_EXTRA_STAGES = 2  # DOP853's interpolant with extra stages (Hairer's CONTD8)
"""``Tableau.dense`` for DOP853's interpolant with extra stages (Hairer's CONTD8)."""
_TOL = 1e-13  # identities of float coefficients hold to rounding (entries up to ~40 in DOP853)


def _check(name: str, ok: bool, what: str) -> None:
    if not ok:
        raise ValueError(f"tableau {name}: {what}")


def make_tableau(name: str, *, A, B, C, E, order: int, error_order: int, embedded_order: int,
                 E3=None, E3_order: int | None = None, P=None, A_ext=None, C_ext=None,
                 D=None) -> Tableau:
    """Build a :class:`Tableau` and check the method's identities.

    Checked: shapes; ``A`` strictly lower triangular with the FSAL row ``A[s, :s] = B`` and
    ``C[s] = 1``; row sums ``A.sum(1) = C``; the quadrature conditions
    ``sum_i B_i C_i^(k-1) = 1/k`` for ``k = 1..order``; for each error estimate ``E`` the
    embedded solution ``B - E`` satisfies them up to its own order (``embedded_order``,
    ``E3_order``); the dense output reproduces ``B`` at the end of the step (``P``) or has
    consistent extra stages (``A_ext`` row sums ``= C_ext``). Raises ``ValueError`` naming the
    identity that fails.
    """
    A, B, C, E = (np.asarray(x, dtype=float) for x in (A, B, C, E))
    s = len(B)
    _check(name, A.shape == (s + 1, s + 1), f"A must be (s+1)x(s+1) = {s + 1}x{s + 1}")
    _check(name, C.shape == (s + 1,) and E.shape == (s + 1,), "C and E need s+1 entries")
    _check(name, not np.any(np.triu(A)), "A must be strictly lower triangular (explicit)")
    _check(name, np.array_equal(A[s, :s], B) and C[s] == 1.0,
           "the FSAL row A[s, :s] must equal B, with C[s] = 1")
    _check(name, np.allclose(A.sum(1), C, rtol=0, atol=_TOL), "row sums of A must equal C")
    Bx = np.append(B, 0.0)

    def quadrature(b, k):
        return abs(float(b @ C ** (k - 1)) - 1.0 / k) <= _TOL

    for k in range(1, order + 1):
        _check(name, quadrature(Bx, k), f"B fails the order-{k} quadrature condition")
    E3 = np.zeros(s + 1) if E3 is None else np.asarray(E3, dtype=float)
    for w, o, label in ((E, embedded_order, "E"), (E3, E3_order, "E3")):
        if o is None:
            _check(name, not np.any(w), f"{label} is given without its order")
            continue
        for k in range(1, o + 1):
            _check(name, quadrature(Bx - w, k),
                   f"the embedded solution B - {label} fails the order-{k} condition")
    if P is not None:
        P = np.asarray(P, dtype=float)
        _check(name, P.shape[0] == s + 1, "P needs one row per stage (s+1)")
        _check(name, np.allclose(P.sum(1), Bx, rtol=0, atol=_TOL),
               "the dense polynomial must end at the step's solution (P summed over powers = B)")
        dense = DENSE_POLYNOMIAL
        A_ext = D = np.zeros((1, 1))
        C_ext = np.zeros(1)
    else:
        A_ext, C_ext, D = (np.asarray(x, dtype=float) for x in (A_ext, C_ext, D))
        n_ext = len(C_ext)
        _check(name, A_ext.shape == (n_ext, s + 1 + n_ext) and D.shape[1] == s + 1 + n_ext,
               "A_ext and D need s+1 plus one column per extra stage")
        _check(name, np.allclose(A_ext.sum(1), C_ext, rtol=0, atol=_TOL),
               "row sums of A_ext must equal C_ext")
        dense = DENSE_EXTRA_STAGES
        P = np.zeros((1, 1))
    _check(name, error_order >= 1 and order > embedded_order, "orders out of order")
    return Tableau(A, B, C, E, E3, P, A_ext, C_ext, D, int(order), int(error_order), dense)


def _arr(rows) -> np.ndarray:
    return np.array([[float(x) for x in r] for r in rows]) if isinstance(rows[0], (list, tuple)) \
        else np.array([float(x) for x in rows])


def _dopri5() -> Tableau:
    c = [F(0), F(1, 5), F(3, 10), F(4, 5), F(8, 9), F(1), F(1)]
    a = [
        [],
        [F(1, 5)],
        [F(3, 40), F(9, 40)],
        [F(44, 45), F(-56, 15), F(32, 9)],
        [F(19372, 6561), F(-25360, 2187), F(64448, 6561), F(-212, 729)],
        [F(9017, 3168), F(-355, 33), F(46732, 5247), F(49, 176), F(-5103, 18656)],
        [F(35, 384), F(0), F(500, 1113), F(125, 192), F(-2187, 6784), F(11, 84)],
    ]
    A = np.zeros((7, 7))
    for i, row in enumerate(a):
        A[i, : len(row)] = [float(x) for x in row]
    b = a[6] + [F(0)]
    bhat = [F(5179, 57600), F(0), F(7571, 16695), F(393, 640), F(-92097, 339200),
            F(187, 2100), F(1, 40)]
    E = [bi - bh for bi, bh in zip(b, bhat, strict=True)]
    # Shampine's continuous extension (order 4), as used by SciPy's RK45 and Hairer's DOPRI5
    P = [
        [F(1), F(-8048581381, 2820520608), F(8663915743, 2820520608),
         F(-12715105075, 11282082432)],
        [F(0)] * 4,
        [F(0), F(131558114200, 32700410799), F(-68118460800, 10900136933),
         F(87487479700, 32700410799)],
        [F(0), F(-1754552775, 470086768), F(14199869525, 1410260304),
         F(-10690763975, 1880347072)],
        [F(0), F(127303824393, 49829197408), F(-318862633887, 49829197408),
         F(701980252875, 199316789632)],
        [F(0), F(-282668133, 205662961), F(2019193451, 616988883),
         F(-1453857185, 822651844)],
        [F(0), F(40617522, 29380423), F(-110615467, 29380423), F(69997945, 29380423)],
    ]
    return make_tableau("dopri5", A=A, B=_arr(b[:6]), C=_arr(c), E=_arr(E), P=_arr(P), order=5,
                        error_order=4, embedded_order=4)


def _dop853() -> Tableau:
    s = _d8.N_STAGES
    # contiguous, as every tableau's: its rows are then the same array type as B and E (one
    # compiled specialisation of the stepper's sums for both)
    A = np.ascontiguousarray(np.array(_d8.A)[: s + 1, : s + 1])
    C = np.array(_d8.C)[: s + 1]
    E5 = np.zeros(s + 1)
    E5[: len(_d8.E5)] = _d8.E5
    E3 = np.zeros(s + 1)
    E3[: len(_d8.E3)] = _d8.E3
    # the error estimate combines a 5th- and a 3rd-order embedded solution into an O(h^8) one
    return make_tableau("dop853", A=A, B=np.array(_d8.B), C=C, E=E5, E3=E3, order=8,
                        error_order=7, embedded_order=5, E3_order=3,
                        A_ext=np.array(_d8.A)[s + 1:], C_ext=np.array(_d8.C)[s + 1:],
                        D=np.array(_d8.D))


TABLEAUX: dict[str, Tableau] = {"dopri5": _dopri5(), "dop853": _dop853()}
"""The methods by name: ``dopri5`` (Dormand-Prince 5(4)) and ``dop853`` (Dormand-Prince 8(5,3))."""
METHODS = tuple(TABLEAUX)
"""The names a ``method`` option accepts (the keys of :data:`TABLEAUX`)."""
