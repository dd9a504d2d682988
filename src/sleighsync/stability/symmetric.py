"""Symmetric orbits by half-period shooting modulo the reflection.

Mirroring the plane about the x-axis, ``R: (X, Y, Xdot, Ydot, u_i, omega_i, theta_i) ->
(X, -Y, Xdot, -Ydot, u_i, -omega_i, -theta_i)``, reverses every torque, and half a forcing
period reverses it back (``sin(x + pi) = -sin x``). So if ``r(t)`` is a solution, so is
``R r(t + T/2)``, and the half-period map ``H(r) = R P_{0 -> T/2}(r)`` squares to the period
map: ``H(H(r)) = P(r)`` (for every equation set; checked in the tests). The locked orbits
(opposed and aligned headings) are the symmetric ones: ``H(r) = g_c r`` for a rotation ``c``
(then the drift is 0). :func:`solve` finds them by Newton on ``g_{-c} H(r) - r = 0`` with the
first heading held, and their multipliers are the squares of those of ``M_H = G_{-c} dH/dr``.

Why: at a pitchfork a real multiplier of the symmetric orbit passes through +1 with an
eigenvector that breaks the symmetry, and the full-period shooting's Jacobian is singular
there, so Newton lands on the drifting orbits born there. For the half map that multiplier
is ``-1`` (a period doubling of ``H``), and its Jacobian ``M_H - I`` stays regular: the
symmetric orbit is as well-conditioned at the pitchfork as anywhere. The rotation's
generator is an eigenvector of ``M_H`` with eigenvalue ``-1`` exactly (the reflection
reverses rotations); :func:`solve` returns the eigenvalues of ``M_H`` on the quotient by it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..engine.layout import N_SLEIGH_R, R_SLEIGH, S_TH, S_W, Y_Y, Y_YD
from ..engine.model import pack_params
from ..engine.variational import n_reduced
from ..params import System
from .floquet import (
    DEFAULT_ATOL,
    DEFAULT_RTOL,
    _active,
    _integrate,
    _linear_act,
    act,
    generators,
)


def reflection(n: int) -> np.ndarray:
    """The diagonal of ``R`` on the reduced state of ``n`` sleighs."""
    d = np.ones(n_reduced(n))
    d[[Y_Y, Y_YD]] = -1.0
    for i in range(n):
        d[R_SLEIGH + N_SLEIGH_R * i + S_W] = -1.0
        d[R_SLEIGH + N_SLEIGH_R * i + S_TH] = -1.0
    return d


def half_map(system: System, r: np.ndarray, *, columns: bool = True, rtol: float = DEFAULT_RTOL,
             atol: float = DEFAULT_ATOL, p: np.ndarray | None = None
             ) -> tuple[np.ndarray, np.ndarray | None]:
    """``H(r) = R P_{0 -> T/2}(r)`` and (``columns``) its Jacobian ``R dP_{T/2}/dr``."""
    n = system.n
    nr = n_reduced(n)
    p = pack_params(system) if p is None else p
    ncol = nr if columns else 0
    y0 = np.zeros(nr * (ncol + 1))
    y0[:nr] = r
    for k in range(ncol):
        y0[nr * (k + 1) + k] = 1.0
    y = _integrate(system, p, y0, 0.0, [0.5 * system.period], rtol, atol,
                   "the integration over half a forcing period")[0]
    R = reflection(n)
    H = R * y[:nr]
    if not columns:
        return H, None
    Phi = y[nr:nr * (nr + 1)].reshape(nr, nr).T
    return H, R[:, None] * Phi


@dataclass
class SymmetricOrbit:
    """``H(r) = g_c r``: the state at ``t = 0``, the rotation ``c``, the eigenvalues of ``M_H``
    on the quotient by the rotation (``half_multipliers``), Newton's residuals."""

    state: np.ndarray
    c: float
    half_multipliers: np.ndarray
    residuals: list[float]
    converged: bool

    @property
    def multipliers(self) -> np.ndarray:
        """The non-symmetry Floquet multipliers of the full period (squares)."""
        return self.half_multipliers ** 2

    @property
    def stable(self) -> bool:
        """Converged, and every half-period multiplier inside the unit circle."""
        return bool(self.converged and np.all(np.abs(self.half_multipliers) < 1.0))


def solve(system: System, r0: np.ndarray, c0: float | None = None, *, tol: float = 1e-10,
          max_iter: int = 12, rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL
          ) -> SymmetricOrbit:
    """Newton on ``g_{-c} H(r) - r = 0`` from ``r0`` (the first heading held at ``r0``'s)."""
    if system.model == "fixed" or system.n < 2:
        raise ValueError("symmetric shooting needs sleighs on a platform (not model fixed)")
    act_idx = _active(system)
    th1 = R_SLEIGH + S_TH
    th = np.array([R_SLEIGH + N_SLEIGH_R * i + S_TH for i in range(system.n)])
    j = int(np.flatnonzero(act_idx == th1)[0])
    p = pack_params(system)
    r = np.array(r0, dtype=float)
    if c0 is None:
        H, _ = half_map(system, r, columns=False, rtol=rtol, atol=atol, p=p)
        c0 = H[th1] - r[th1]
    c = float(c0)
    res: list[float] = []
    M = None
    for it in range(max_iter + 1):
        H, DH = half_map(system, r, rtol=rtol, atol=atol, p=p)
        g = act(system, H, [-c])
        diff = g - r
        # headings are angles: the reflection maps a difference of pi to -pi
        diff[th] = np.remainder(diff[th] + math.pi, 2 * math.pi) - math.pi
        F = diff[act_idx]
        res.append(float(np.max(np.abs(F))))
        M = (_linear_act(system, [-c]) @ DH)[np.ix_(act_idx, act_idx)]
        if not math.isfinite(res[-1]):
            break
        if res[-1] < tol:
            return SymmetricOrbit(r, c, _quotient_eigenvalues(system, M, r), res, True)
        if it == max_iter or (it > 3 and res[-1] > 10 * res[0]):
            break
        J = M - np.eye(len(act_idx))
        J[:, j] = -generators(system, g)[act_idx, 0]
        try:
            dz = np.linalg.solve(J, -F)
        except np.linalg.LinAlgError:
            break
        c += dz[j]
        dz[j] = 0.0
        r[act_idx] += dz
    mult = _quotient_eigenvalues(system, M, r) if M is not None else np.array([])
    return SymmetricOrbit(r, c, mult, res, False)


def _quotient_eigenvalues(system: System, M: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Eigenvalues of ``M`` on the quotient by the generator of the rotation (an invariant
    line: ``M xi = -xi``), sorted by decreasing modulus."""
    xi = generators(system, r)[_active(system)]
    Q = np.linalg.qr(np.column_stack([xi, np.eye(len(xi))]))[0][:, 1:len(xi)]
    ev = np.linalg.eigvals(Q.T @ M @ Q)
    return ev[np.lexsort((-np.angle(ev), -np.abs(ev)))]
