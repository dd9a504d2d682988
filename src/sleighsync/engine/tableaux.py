"""Explicit embedded Runge-Kutta methods as tableau data.

A method is a :class:`Tableau` (Butcher coefficients, error weights, dense-output data); the
compiled stepper (:mod:`.stepper`) takes any of them.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction as F

import numpy as np

from . import _dop853_tableau as _d8


@dataclass(frozen=True, eq=False)
class Tableau:
    """An explicit embedded Runge-Kutta pair with FSAL and a dense output.

    ``A`` is (s+1)x(s+1) including the FSAL row (the new point), ``E`` are error weights over the
    s+1 stages, ``E3`` an optional second estimator (DOP853's combined 5th/3rd-order estimate).
    Dense output: ``dense == 1`` polynomial ``P`` ((s+1) x q, SciPy's RK45 form); ``dense == 2``
    DOP853's extra stages ``A_ext``/``C_ext`` and ``D``.
    """

    name: str
    order: int
    error_order: int
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    E: np.ndarray
    E3: np.ndarray
    dense: int
    P: np.ndarray
    A_ext: np.ndarray
    C_ext: np.ndarray
    D: np.ndarray

    def __post_init__(self) -> None:
        s = len(self.B)
        if self.A.shape != (s + 1, s + 1) or not np.array_equal(self.A[s, :s], self.B):
            raise ValueError(f"tableau {self.name}: A must be (s+1)x(s+1) with the FSAL row "
                             "A[s, :s] equal to B")

    @property
    def stages(self) -> int:
        return len(self.B)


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
    z = np.zeros((1, 1))
    return Tableau("dopri5", 5, 4, A, _arr(b[:6]), _arr(c), _arr(E), np.zeros(7), 1,
                   _arr(P), z, np.zeros(1), z)


def _dop853() -> Tableau:
    s = _d8.N_STAGES
    A = np.array(_d8.A)[: s + 1, : s + 1]
    C = np.array(_d8.C)[: s + 1]
    E5 = np.zeros(s + 1)
    E5[: len(_d8.E5)] = _d8.E5
    E3 = np.zeros(s + 1)
    E3[: len(_d8.E3)] = _d8.E3
    return Tableau("dop853", 8, 7, A, np.array(_d8.B), C, E5, E3, 2, np.zeros((1, 1)),
                   np.array(_d8.A)[s + 1:], np.array(_d8.C)[s + 1:], np.array(_d8.D))


TABLEAUX: dict[str, Tableau] = {"dopri5": _dopri5(), "dop853": _dop853()}
METHODS = tuple(TABLEAUX)
