"""Following one branch of relative periodic orbits in one parameter, around folds.

The unknowns of a point on a branch are ``x = (z, lam)``: ``z`` holds the moving components
of the reduced state at ``t = 0`` with the held heading's slot (the phase condition of
:mod:`.floquet`) replaced by the drift angle ``a`` per period, and ``lam`` is the parameter
(:mod:`.parameter`). A point solves ``F(z, lam) = g_{-a} P_lam(r) - r = 0``.

*Pseudo-arclength.* From a point ``x0`` with unit tangent ``t0`` (the null vector of
``[F_z F_lam]``), the predictor is ``x0 + h t0`` and the corrector solves ``F = 0`` on the
hyperplane ``t0 . W (x - x0 - h t0) = 0``: the bordered Jacobian ``[[F_z, F_lam], [t0^T W]]``
stays regular at a fold, where ``F_z`` is singular and ``lam`` turns back, so a branch goes
around it. ``W`` weighs the state by ``1 / len(z)`` and the parameter by 1, so that a step of
``h`` moves the parameter by about ``h`` where the orbit changes slowly. *Natural parameter*
(``method="natural"``) fixes ``lam`` instead and stops at a fold.

``F_z`` is the monodromy minus the identity with the held column replaced by ``-xi`` (the
symmetry generator), from :mod:`sleighsync.engine.variational`; ``F_lam`` is the variational
sensitivity column for ``dphi`` and central differences of the period map for any other
parameter.

*Events.* Between consecutive points the number of non-symmetry multipliers outside the unit
circle is compared; a change is located by a bracketing secant (Illinois, bisection-
safeguarded) along the chord, each trial point corrected on the hyperplane normal to the
chord, until the bracket is ``<= width`` in the parameter. A sign change of the tangent's
``lam`` component is a fold. A drifting branch (``a != 0``) whose drift changes sign has passed
through a symmetric orbit: it has reached the branch point (a pitchfork) where it was born, and
it ends there.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .branch import CONTINUITY, SYMMETRIC, Event, Point, Problem, on_branch, same_relation
from .floquet import (
    Orbit,
)

MAX_LOCATE = 60  # iterations of the event search at most
G_NOISE = 1e-10  # accuracy of a multiplier's modulus at the shooting tolerances (rtol 1e-12)
REL_STEP = 0.1
"""A step moves a parameter that is not a phase by at most this fraction of its scale, the
larger of ``|lam|`` and the parameter's own scale (:func:`step_cap`): steps of about 10 % in
``log(lam)`` where ``lam`` spans decades. The count of unstable multipliers is compared
between consecutive points only, so a step that jumps over a pair of bifurcations (out and
back in) sees neither; the scale of the parameter, not the width of the span, is what bounds
how close such a pair can lie (at the paper's constants the pitchforks at beta = 0.555 and
0.792 are 0.24 apart, and ``(100 - 0.5) / 64`` = 1.55 jumped both)."""
COMPLETE_ENDS = ("span", "closed", "drift changes sign")
"""The ends of a leg (:class:`Leg`) at which the branch was followed as far as it goes: the
span's end, back to its start, or (a drifting branch) into the pitchfork it was born at. The
others (``no continuous orbit``, ``points``) stop early and say why in ``Leg.detail``."""


def _kth_modulus(o: Orbit, k: int) -> float:
    m = np.sort(np.abs(o.nontrivial))[::-1]
    return float(m[k - 1]) if 0 < k <= len(m) else 0.0


def _crossing(o: Orbit, k: int) -> complex:
    """The multiplier with the ``k``-th largest modulus."""
    nt = o.nontrivial
    order = np.argsort(-np.abs(nt))
    return complex(nt[order[k - 1]]) if 0 < k <= len(nt) else complex(0.0)


def _multiplier_kind(z: complex) -> str:
    ang = abs(math.atan2(z.imag, z.real))
    if ang < 1e-3:
        return "+1"
    if ang > math.pi - 1e-3:
        return "-1"
    return "complex"


@dataclass
class Located:
    """The result of :func:`locate`: the final bracket ``(lo, hi)`` (in the order of the
    branch), the parameter where ``g`` vanishes and the uncertainty of that value."""

    lo: Point
    hi: Point
    lam: float
    error: float


def _root_estimate(hist: list[tuple[float, float]]) -> tuple[float, float]:
    """``lam`` where ``g = 0`` from the samples ``(g, lam)`` nearest the root: the inverse
    quadratic through the three nearest, its error taken as its distance from the inverse
    linear interpolation through the two nearest of opposite sign (or the nearest two)."""
    pts = sorted(hist, key=lambda q: abs(q[0]))
    neg = [q for q in pts if q[0] < 0]
    pos = [q for q in pts if q[0] > 0]
    pair = (neg[0], pos[0]) if neg and pos else (pts[0], pts[1])
    (g0, l0), (g1, l1) = pair
    lin = l0 - g0 * (l1 - l0) / (g1 - g0) if g1 != g0 else 0.5 * (l0 + l1)
    if len(pts) < 3:
        return lin, abs(l1 - l0)
    # the test functions (moduli, tangent components) are accurate to about G_NOISE: the
    # root is no better than G_NOISE over the slope
    floor = G_NOISE * abs((l1 - l0) / (g1 - g0)) if g1 != g0 else 0.0
    (ga, la), (gb, lb), (gc, lc) = pts[:3]
    if len({ga, gb, gc}) < 3:
        return lin, max(abs(l1 - l0), floor)
    quad = (la * gb * gc / ((ga - gb) * (ga - gc)) + lb * ga * gc / ((gb - ga) * (gb - gc))
            + lc * ga * gb / ((gc - ga) * (gc - gb)))
    return quad, max(abs(quad - lin), floor)


def locate(prob: Problem, a: Point, b: Point, g: Callable[[Point], float], width: float,
           continuity: bool = True) -> Located:
    """Locate the sign change of ``g`` between ``a`` and ``b`` to ``width`` in the parameter.

    Each trial point lies on the chord between the current bracket's ends and is corrected on
    the hyperplane normal to that chord (so a fold, where the parameter turns, is no obstacle,
    and the predictor's error shrinks with the bracket); the bracket shrinks by the Illinois
    rule (bisection where the secant would land next to an end). It stops when the bracket is
    ``<= width`` in the parameter and ``<= sqrt(width)`` along the chord (a fold's parameter is
    quadratic in the arc), or when trial points fail or leave the branch: within about 1e-6 of
    a pitchfork the symmetric orbit is ill-conditioned (the bifurcating direction is nearly
    neutral, and the corrector may land on the drifting orbits born there), so the root is then
    interpolated from the samples taken (inverse quadratic, with its own error estimate).
    """
    ga, gb = g(a), g(b)
    hist = [(ga, a.lam), (gb, b.lam)]
    if ga == 0.0 or gb == 0.0:
        p = a if ga == 0.0 else b
        return Located(p, p, p.lam, 0.0)
    rel = a.orbit.regime
    side = 0
    fails = 0
    for _ in range(MAX_LOCATE):
        chord = b.x - a.x
        clen = prob.norm(chord)
        if clen == 0.0 or (abs(b.lam - a.lam) <= width and clen <= math.sqrt(width)):
            break
        f = ga / (ga - gb)
        if fails or not (0.05 < f < 0.95):
            f = 0.5
        xp = a.x + f * chord
        c = prob.w * chord / clen
        p = prob.correct(xp, c, float(c @ xp))
        if p is None or (continuity and prob.norm(p.x - xp) > CONTINUITY * clen + 1e-7) \
                or p.orbit.regime != rel:
            fails += 1
            if fails >= 2:
                break
            continue
        fails = 0
        gp = g(p)
        hist.append((gp, p.lam))
        if gp == 0.0:
            return Located(p, p, p.lam, 0.0)
        if (gp > 0) == (ga > 0):
            a, ga = p, gp
            if side == -1:
                gb *= 0.5  # Illinois: the retained end's value is halved
            side = -1
        else:
            b, gb = p, gp
            if side == +1:
                ga *= 0.5
            side = +1
    lam, err = _root_estimate(hist)
    if not (min(a.lam, b.lam) <= lam <= max(a.lam, b.lam)):
        lam, err = 0.5 * (a.lam + b.lam), 0.5 * abs(b.lam - a.lam)
    return Located(a, b, lam, min(err, 0.5 * abs(b.lam - a.lam)))


def locate_multiplier_event(prob: Problem, a: Point, b: Point, width: float) -> Event:
    """Locate where the count of multipliers outside the unit circle changes between ``a`` and
    ``b``; classify by the multiplier that crossed and by a turn of the parameter."""
    k = max(a.n_unstable, b.n_unstable)

    def g(p: Point) -> float:
        return _kth_modulus(p.orbit, k) - 1.0

    loc = locate(prob, a, b, g, width)
    lo, hi = loc.lo, loc.hi
    out = hi if hi.n_unstable >= k else lo
    z = _crossing(out.orbit, k)
    mk = _multiplier_kind(z)
    if mk == "+1":
        sym = a.orbit.regime in SYMMETRIC
        kind = ("pitchfork (multiplier +1: a drifting pair is born)" if sym
                else "branch point (multiplier +1)")
    elif mk == "-1":
        kind = "period doubling (multiplier -1)"
    else:
        kind = "torus (a complex pair crosses the unit circle)"
    return Event(kind, loc.lam, 2 * loc.error, lo, hi, z, {"k": k})


def locate_fold(prob: Problem, a: Point, b: Point, width: float) -> Event:
    """Locate the turn of the parameter (a fold) between ``a`` and ``b``."""
    chord = b.x - a.x

    def g(p: Point) -> float:
        return float(prob.tangent(p, chord)[-1])

    loc = locate(prob, a, b, g, width)
    lo, hi = loc.lo, loc.hi
    pick = lo if abs(g(lo)) <= abs(g(hi)) else hi
    nt = pick.orbit.nontrivial
    z = complex(nt[int(np.argmin(np.abs(nt - 1.0)))]) if len(nt) else complex(1.0)
    return Event("fold (multiplier +1: the branch turns back)", loc.lam, 2 * loc.error, lo, hi,
                 z)


def drift_end(prev: Point | None, a: Point, b: Point) -> tuple[float, float]:
    """Where a drifting branch passes through zero drift between ``a`` and ``b`` (drift signs
    differ): the parameter is even in the drift there (a pitchfork), so ``lam`` is fitted as
    ``l0 + c drift^2`` through ``a`` and ``b``; the uncertainty is the change from a straight
    interpolation (and from a fit through ``prev``)."""
    da, db = a.drift, b.drift
    la, lb = a.lam, b.lam
    lin = la + (lb - la) * (0 - da) / (db - da)
    if da * da == db * db:
        quad = 0.5 * (la + lb)
    else:
        c = (lb - la) / (db * db - da * da)
        quad = la - c * da * da
    err = abs(quad - lin)
    if prev is not None and prev.drift * a.drift > 0 and prev.drift != a.drift:
        c2 = (a.lam - prev.lam) / (a.drift ** 2 - prev.drift ** 2)
        err = max(err, abs((a.lam - c2 * a.drift ** 2) - quad))
    return quad, err


def branch_direction(prob: Problem, pt: Point) -> np.ndarray | None:
    """At (or next to) a pitchfork of a symmetric branch: the direction of the branch born
    there, the combination of the two-dimensional null space of ``[F_z F_lam]`` that leaves the
    parameter unchanged (at a pitchfork the new branch is ``lam_c + O(eps^2)``), normalised in
    the W-norm. ``None`` when ``pt`` is not next to a branch point or the direction does not
    change the drift (it would not break the symmetry)."""
    A = np.column_stack([pt.Fz, pt.Flam])
    _, sv, Vt = np.linalg.svd(A)
    if len(sv) >= 2 and sv[-1] > 1e-3 * sv[-2]:
        return None  # not near a branch point
    n1, n2 = Vt[-2], Vt[-1]
    v = n1 * n2[-1] - n2 * n1[-1]
    if prob.norm(v) < 1e-12:
        return None
    v = v / prob.norm(v)
    if abs(v[prob.pos[0]]) < 1e-6:
        return None
    return v


def solve_at_drift(prob: Problem, alpha: float, guess: np.ndarray) -> Point | None:
    """The orbit with drift ``alpha`` per period (first held angle), parameter free: on a
    drifting branch next to its pitchfork this excludes the symmetric branch (drift 0)."""
    x = np.array(guess, dtype=float)
    j = prob.pos[0]
    x[j] = alpha
    e = np.zeros(len(x))
    e[j] = 1.0
    return prob.correct(x, e, alpha)


def refine_drift_end(prob: Problem, a: Point, b: Point) -> tuple[float, float] | None:
    """The parameter of the pitchfork where a drifting branch ends, from orbits at small fixed
    drifts ``d, 2 d, 4 d``: by the mirror symmetry ``lam(drift)`` is even, so Richardson
    extrapolation in ``drift^2`` removes the ``d^2`` term; the error is the change between the
    two extrapolations. ``a``, ``b``: the branch's last orbits on either side of zero drift."""
    d = 0.25 * min(abs(a.drift), abs(b.drift))
    if d <= 0:
        return None
    near = a if abs(a.drift) <= abs(b.drift) else b
    sgn = 1.0 if near.drift > 0 else -1.0
    lams = []
    guess = near.x
    for k in (4, 2, 1):
        p = solve_at_drift(prob, sgn * k * d, guess)
        if p is None or p.orbit.regime in SYMMETRIC:
            return None
        lams.append(p.lam)
        guess = p.x
    l4, l2, l1 = lams
    r1 = (4 * l1 - l2) / 3
    r2 = (4 * l2 - l4) / 3
    return r1, abs(r1 - r2)


@dataclass
class Leg:
    """What :func:`follow` found going one way from a seed: the points after the seed (in
    order), the events between them, and why it stopped."""

    points: list[Point]
    events: list[Event]
    end: str  # "span", "closed", "no continuous orbit", "drift changes sign", "points"
    detail: str = ""  # why it stopped there, in words (for the ends not in COMPLETE_ENDS)

    @property
    def complete(self) -> bool:
        """Whether the branch was followed as far as it goes (:data:`COMPLETE_ENDS`)."""
        return self.end in COMPLETE_ENDS


def step_cap(step: float, rel_step: float | None, scale: float) -> Callable[[float], float]:
    """The largest step at the parameter value ``lam``: ``step``, and with ``rel_step`` at
    most ``rel_step * max(|lam|, scale)``."""
    if rel_step is None:
        return lambda lam: step
    return lambda lam: min(step, rel_step * max(abs(lam), scale))


def step_count(span: tuple[float, float], step: float, rel_step: float | None,
               scale: float) -> float:
    """Steps of :func:`step_cap`'s largest size across ``span`` (the integral of
    ``dlam / cap(lam)``): what a branch takes at least to cross it."""
    lo, hi = span
    if rel_step is None or rel_step * scale >= step:
        return (hi - lo) / step
    c1, c2 = scale, step / rel_step  # |lam| where the cap becomes relative, then ``step``

    def G(u: float) -> float:  # steps from 0 to |lam| = u
        if u <= c1:
            return u / (rel_step * c1)
        if u <= c2:
            return c1 / (rel_step * c1) + math.log(u / c1) / rel_step
        return 1.0 / rel_step + math.log(c2 / c1) / rel_step + (u - c2) / step

    if lo >= 0:
        return G(hi) - G(lo)
    if hi <= 0:
        return G(-lo) - G(-hi)
    return G(hi) + G(-lo)


def _lands(lam: float, span: tuple[float, float]) -> int:
    """-1 / +1 if ``lam`` lies below / above ``span``, else 0."""
    return -1 if lam < span[0] else (1 if lam > span[1] else 0)


def follow(prob: Problem, seed: Point, direction: int, *, span: tuple[float, float],
           step: float, min_step: float, width: float, method: str = "arclength",
           max_points: int = 10_000, on_point: Callable[[Point], None] | None = None,
           rel_step: float | None = None, scale: float = 1.0) -> Leg:
    """Follow the branch of ``seed`` starting in the parameter direction ``direction`` (+1, -1).

    ``method``: ``"arclength"`` (steps of ``h`` along the tangent, around folds) or
    ``"natural"`` (steps of ``h`` in the parameter, tangent predictor; stops at a fold). The
    step is halved down to ``min_step`` (at most 1/1024 of the largest step there) when the
    corrector fails or leaves the branch
    (:func:`on_branch`, or a change of heading relation), doubled back after a success. The
    branch stops at the ends of ``span`` (a point is placed exactly there), when it closes on
    itself, when no continuous orbit is found one ``min_step`` further, or (a drifting branch)
    where its drift changes sign: it has reached the symmetric orbit it bifurcated from; the
    :class:`Leg` says which, and why in words when it stopped early. With ``rel_step`` no step
    exceeds ``rel_step * max(|lam|, scale)`` (:func:`step_cap`).
    """
    cap = step_cap(step, rel_step, scale)
    e_lam = np.zeros(len(seed.x))
    e_lam[-1] = 1.0
    t = prob.tangent(seed, None)
    if direction < 0:
        t = -t
    seed.tangent = t
    cur, prev = seed, None
    pts: list[Point] = []
    events: list[Event] = []
    h = cap(seed.lam)
    s = 0.0
    far = 0.0
    label = prob.param.label
    while len(pts) < max_points:
        t = cur.tangent
        if (cur.lam >= span[1] - 1e-12 and t[-1] > 0) or \
                (cur.lam <= span[0] + 1e-12 and t[-1] < 0):
            return Leg(pts, events, "span")
        h = min(h, cap(cur.lam))
        h_min = min(min_step, cap(cur.lam) / 1024)
        landing = False
        if method == "natural":
            if abs(t[-1]) < 1e-12:
                return Leg(pts, events, "no continuous orbit",
                           f"the branch turns back at {label} = {cur.lam:.6g} (a fold), which "
                           "natural-parameter steps cannot pass; use arclength continuation")
            lam_new = cur.lam + direction * h
            if _lands(lam_new, span):
                lam_new, landing = span[1] if direction > 0 else span[0], True
            pred = cur.x + (lam_new - cur.lam) / t[-1] * t
            c, d = e_lam, lam_new
        else:
            pred = cur.x + h * t
            side = _lands(pred[-1], span)
            if side and t[-1] != 0.0 and _lands(cur.lam, span) == 0:
                end = span[1] if side > 0 else span[0]
                pred = cur.x + (end - cur.lam) / t[-1] * t
                c, d, landing = e_lam, end, True
            else:
                c = prob.w * t
                d = float(c @ pred)
        new = prob.correct(pred, c, d)
        ok = new is not None and on_branch(prob, new.x, pred, cur.x) \
            and (same_relation(new.orbit, cur.orbit)
                 or (cur.orbit.regime not in SYMMETRIC and method != "natural"))
        if ok and cur.orbit.regime not in SYMMETRIC and method != "natural" \
                and new.drift * cur.drift <= 0.0:
            lam_end, err = drift_end(prev, cur, new)
            how = "drift^2 fit"
            ref = refine_drift_end(prob, cur, new)
            if ref is not None and abs(ref[0] - lam_end) <= 10 * err + 1e-9:
                (lam_end, err), how = ref, "Richardson in drift^2"
            events.append(Event("branch ends at a pitchfork (joins a symmetric branch)",
                                lam_end, 2 * err, cur, new, complex(1.0), {"estimate": how},
                                s=s + direction * 0.5 * prob.norm(new.x - cur.x)))
            return Leg(pts, events, "drift changes sign")
        if ok and new.orbit.regime != cur.orbit.regime:
            ok = False  # onto another branch
        if not ok:
            if h > h_min:
                h = max(h_min, h / 2)
                continue
            if new is None:
                why = prob.last_failure or "the corrector failed"
            elif not on_branch(prob, new.x, pred, cur.x):
                why = (f"the corrector left the branch (landed {prob.norm(new.x - pred):.2g} "
                       f"off the predictor, on another branch)")
            else:
                why = (f"the orbit there is of another regime ({cur.orbit.regime} to "
                       f"{new.orbit.regime})")
            mm = cur.orbit.max_modulus
            if abs(mm - 1.0) < 1e-6:  # a nearly neutral direction: the orbit is ill-determined
                why += (f"; the last orbit's largest non-symmetry |multiplier| is {mm:.10f}, "
                        f"nearly neutral, so the orbit is barely determined there")
            return Leg(pts, events, "no continuous orbit",
                       f"no orbit continuous with the branch was found one step of {h:.3g} "
                       f"beyond {label} = {cur.lam:.6g}: {why}")
        new.tangent = prob.tangent(new, t)
        s += direction * prob.norm(new.x - cur.x)
        new.s = s
        # events between cur and new, placed on the arclength between them
        found = []
        fold = method != "natural" and new.tangent[-1] * t[-1] < 0
        if fold:
            found.append(locate_fold(prob, cur, new, width))
        if new.n_unstable != cur.n_unstable:
            ev = locate_multiplier_event(prob, cur, new, width)
            if not (fold and _multiplier_kind(ev.critical) == "+1"):  # else: the fold is it
                found.append(ev)
        step_len = prob.norm(new.x - cur.x)
        for ev in found:
            ev.s = cur.s + direction * min(prob.norm(ev.lo.x - cur.x), step_len)
        events += found
        pts.append(new)
        if on_point is not None:
            on_point(new)
        prev, cur = cur, new
        far = max(far, prob.norm(new.x - seed.x))
        if len(pts) > 3 and far > 2 * step and prob.norm(new.x - seed.x) < 0.5 * step:
            return Leg(pts, events, "closed")
        if landing:
            return Leg(pts, events, "span")
        h = min(cap(new.lam), 2 * h) if new.iterations <= 4 else min(h, cap(new.lam))
    return Leg(pts, events, "points",
               f"the branch took {max_points:,} points (the most a branch may) by {label} = "
               f"{cur.lam:.6g}")
