"""The paper's claims as data, each evaluated from one equation set's data.

Each claim is a short statement, the quantity measured, the interpretation/tolerance, and a
function of one equation set's :class:`~sleighsync.paper.reproduce.ModelData` returning the
measured values and a list of named checks. The verdict follows from the checks alone:
**holds** when every check passes, **does not hold** when none does, **partly** otherwise. The
same functions run on every equation set; nothing is written in by hand. :mod:`.report` turns
the evaluated claims into Markdown and HTML.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from . import analysis as A
from .bands import sync_band

# Tolerances. The ensembles integrate to rtol = atol = 1e-8 (DOP853), which gives period averages
# to ~3e-10 (docs/performance.md); the runs also carry a residual transient. "Equal" is taken as
# 1e-6: more than 1000x the integration error, yet more than 1000x below the effects the paper
# describes (speed differences of ~1e-3 m/s, heading differences of order 1 rad).
TOL_ANGLE = 1e-6  # rad
"""Two angles are equal within this [rad]."""
TOL_SPEED = 1e-6  # m/s
"""Two speeds are equal within this [m/s]."""
TOL_CYCLE = 1e-5  # max-norm distance of two (u [m/s], omega [rad/s]) cycles
"""Two (u [m/s], omega [rad/s]) cycles are equal within this max-norm distance."""
NEGLIGIBLE = 1e-3  # platform amplitude "negligible": below this fraction of the largest one
"""A platform amplitude is negligible below this fraction of the largest one compared."""
SLOW_RATIO = 0.1  # "slow sleigh": displacement below this fraction of the fast one's
"""A slow sleigh moves less than this fraction of the fast one's displacement."""
EPS_PAPER = 0.045  # the paper's bound on epsilon (Fig. 5a)
"""The paper's bound on epsilon (Fig. 5a) [rad]."""
STEP_WINDOW = math.radians(10.0)  # "a step at pi/2": the largest jump lies within 10 degrees
""""A step at pi/2": the largest jump lies within this of pi/2 (10 degrees) [rad]."""

HOLDS, PARTLY, FAILS = "holds", "partly", "does not hold"
SCORE = {HOLDS: 1.0, PARTLY: 0.5, FAILS: 0.0}
"""Points per verdict for a set's score: holds 1, partly 1/2, does not hold 0."""


@dataclass
class Measurement:
    """Measured values (label -> text) and named checks (label -> passed).

    A claim whose meaning depends on a convention the paper does not fix has ``readings``:
    each reading (a label that says the convention) names the checks that decide it, and the
    verdict is that of the reading that holds best (:attr:`reading`), never an unlabelled mix.
    """

    values: dict[str, str]
    checks: dict[str, bool]
    readings: dict[str, tuple[str, ...]] = field(default_factory=dict)

    def reading_verdicts(self) -> dict[str, str]:
        """The verdict of each reading, from the checks it names alone (``{}`` for a claim with one
        meaning)."""
        return {r: verdict_of({k: self.checks[k] for k in keys})
                for r, keys in self.readings.items()}

    @property
    def reading(self) -> str | None:
        """The reading the verdict is that of (None for a claim with one meaning)."""
        rv = self.reading_verdicts()
        if not rv:
            return None
        names = list(rv)  # the first listed reading wins a tie: the literal one comes first
        return max(names, key=lambda r: (SCORE[rv[r]], -names.index(r)))

    @property
    def verdict(self) -> str:
        """``holds``, ``partly`` or ``does not hold``: from every check (:func:`verdict_of`), or for
        a claim with readings, the verdict of :attr:`reading`."""
        r = self.reading
        return verdict_of(self.checks) if r is None else self.reading_verdicts()[r]


def verdict_of(checks: dict[str, bool]) -> str:
    """holds if every check passes, does not hold if none does, partly otherwise."""
    n = sum(bool(v) for v in checks.values())
    if checks and n == len(checks):
        return HOLDS
    return FAILS if n == 0 else PARTLY


@dataclass(frozen=True)
class Claim:
    """One claim of the paper and how it is evaluated.

    ``key``: a short name (the report's row); ``claim``: the statement as the paper makes it;
    ``quantity``: what is measured; ``interpretation``: how the statement is read, with its
    tolerances; ``evaluate``: a function of one equation set's
    :class:`~sleighsync.paper.reproduce.ModelData` that returns the :class:`Measurement`.
    """

    key: str
    claim: str
    quantity: str
    interpretation: str
    evaluate: Callable[..., Measurement]


# ------------------------------------------------------------------------------------------------
# helpers on one set's data
def _rows(sweep: pd.DataFrame, dphi: float) -> pd.DataFrame:
    r = sweep[np.isclose(sweep["dphi"], dphi, atol=1e-12, rtol=0)]
    if r.empty:
        raise ValueError(f"the sweep has no rows at dphi = {dphi:g}")
    return r


def _traj(data, dphi: float):
    return data.traj.sel(dphi=dphi, method="nearest")


def _fmt(x: float, digits: int = 3) -> str:
    return f"{x:.{digits}g}" if math.isfinite(x) else "nan"


def _ok(r: pd.DataFrame) -> bool:
    return bool((r["status"] == "ok").all())


def _dev_from_pi(hd: np.ndarray) -> float:
    return float(np.max(math.pi - np.abs(A.wrap_angle(hd))))


def _np(data) -> int:
    return int(data.traj.attrs.get("average_periods", 2))


def _cycle(data, dphi: float, shift_fraction: float) -> float:
    ds = _traj(data, dphi)
    return A.cycle_distance(ds, data.period, shift_fraction * data.period,
                            n_periods=min(2, _np(data)))


def _best(data, dphi: float) -> tuple[float, float]:
    return A.best_cycle_shift(_traj(data, dphi), data.period, n_periods=min(2, _np(data)))


# ------------------------------------------------------------------------------------------------
# the claims
def claim_dphi0(data) -> Measurement:
    """dphi = 0: identical, in-phase limit cycles and mean headings pi apart.

    Checks, over every draw of the sweep at dphi = 0: ``|wrap(thetabar_2 - thetabar_1)|`` within
    ``TOL_ANGLE`` of pi (every run ok), ``|ubar_1 - ubar_2| <= TOL_SPEED``, and the two sleighs'
    (u, omega) cycles of the trajectory within ``TOL_CYCLE`` of each other without a time shift.
    """
    r = _rows(data.sweep, 0.0)
    hd = r["heading_difference"].to_numpy(float)
    du = float(np.max(np.abs(r["ubar_1"] - r["ubar_2"])))
    d0 = _cycle(data, 0.0, 0.0)
    dev = _dev_from_pi(hd)
    return Measurement(
        {"max pi - |wrap(thetabar_2 - thetabar_1)|": f"{_fmt(dev)} rad",
         "max |ubar_1 - ubar_2|": f"{_fmt(du)} m/s",
         "in-phase cycle distance max|(u,w)_1(t) - (u,w)_2(t)|": _fmt(d0),
         "ubar_1": f"{_fmt(float(r['ubar_1'].median()), 4)} m/s"},
        {"headings pi apart": _ok(r) and dev <= TOL_ANGLE,
         "equal speeds": du <= TOL_SPEED,
         "identical in-phase limit cycles": d0 <= TOL_CYCLE})


def _slow_fast(data, dphi: float) -> tuple[float, float, int]:
    ds = _traj(data, dphi)
    t1 = float(ds["time"][-1])
    t0 = t1 - _np(data) * data.period
    d = [A.displacement(ds, s, t0, t1) for s in (1, 2)]
    slow = int(np.argmin(d))
    return d[slow], d[1 - slow], slow + 1


def claim_quarters(data) -> Measurement:
    """dphi = pi/2 and 3pi/2: speeds and limit cycles differ, one sleigh is slow and its motion
    bounded.

    At both values: every draw's ``|ubar_1 - ubar_2| > TOL_SPEED`` (every run ok), the cycles
    differ by more than ``TOL_CYCLE`` at the best time shift, the slower sleigh's displacement
    over the averaging window is below ``SLOW_RATIO`` times the faster one's, and its mean drift
    speed (displacement / window) is at most ``TOL_SPEED``.
    """
    vals, checks = {}, {}
    speeds, cycles, slow_ok, bounded = True, True, True, True
    for dphi, lab in ((0.5 * math.pi, "pi/2"), (1.5 * math.pi, "3pi/2")):
        r = _rows(data.sweep, dphi)
        du = float(np.min(np.abs(r["ubar_1"] - r["ubar_2"])))
        dist, _ = _best(data, dphi)
        ds_, df_, who = _slow_fast(data, dphi)
        win = _np(data) * data.period
        vals[f"{lab}: min |ubar_1 - ubar_2|"] = f"{_fmt(du)} m/s"
        vals[f"{lab}: ubar (draw 0)"] = (f"{_fmt(float(r['ubar_1'].iloc[0]))}, "
                                          f"{_fmt(float(r['ubar_2'].iloc[0]))} m/s")
        vals[f"{lab}: cycle distance (best shift)"] = _fmt(dist)
        vals[f"{lab}: displacement over window, slow (sleigh {who}) / fast"] = (
            f"{_fmt(ds_)} m / {_fmt(df_)} m")
        vals[f"{lab}: slow sleigh drift |dr|/dt"] = f"{_fmt(ds_ / win)} m/s"
        speeds &= _ok(r) and du > TOL_SPEED
        cycles &= dist > TOL_CYCLE
        slow_ok &= ds_ < SLOW_RATIO * df_
        bounded &= ds_ / win <= TOL_SPEED
    checks = {"speeds differ": speeds, "limit cycles differ": cycles,
              "one sleigh much slower": slow_ok,
              "slow sleigh bounded to numerical accuracy": bounded}
    return Measurement(vals, checks)


def claim_quarter_headings(data) -> Measurement:
    """dphi = pi/2 and 3pi/2: equal mean headings, ``|wrap(thetabar_2 - thetabar_1)| <= TOL_ANGLE``
    for every draw (every run ok)."""
    vals, ok = {}, True
    for dphi, lab in ((0.5 * math.pi, "pi/2"), (1.5 * math.pi, "3pi/2")):
        r = _rows(data.sweep, dphi)
        hd = np.abs(A.wrap_angle(r["heading_difference"].to_numpy(float)))
        vals[f"{lab}: |wrap(thetabar_2 - thetabar_1)| min..max"] = (
            f"{_fmt(float(hd.min()))}..{_fmt(float(hd.max()))} rad")
        ok &= _ok(r) and float(hd.max()) <= TOL_ANGLE
    return Measurement(vals, {"equal mean headings at pi/2 and 3pi/2": ok})


def claim_dphi_pi(data) -> Measurement:
    """dphi = pi: identical limit cycles in anti-phase, equal ubar and equal thetabar.

    Checks, over every draw: ``|wrap(thetabar_2 - thetabar_1)| <= TOL_ANGLE`` (every run ok),
    ``|ubar_1 - ubar_2| <= TOL_SPEED``, and sleigh 2's cycle shifted by half a forcing period
    within ``TOL_CYCLE`` of sleigh 1's.
    """
    r = _rows(data.sweep, math.pi)
    hd = float(np.max(np.abs(A.wrap_angle(r["heading_difference"].to_numpy(float)))))
    du = float(np.max(np.abs(r["ubar_1"] - r["ubar_2"])))
    dh = _cycle(data, math.pi, 0.5)
    dist, shift = _best(data, math.pi)
    return Measurement(
        {"max |wrap(thetabar_2 - thetabar_1)|": f"{_fmt(hd)} rad",
         "max |ubar_1 - ubar_2|": f"{_fmt(du)} m/s",
         "anti-phase cycle distance max|(u,w)_1(t) - (u,w)_2(t + T/2)|": _fmt(dh),
         "best shift": f"{shift:.3f} T ({_fmt(dist)})",
         "ubar_1": f"{_fmt(float(r['ubar_1'].median()), 4)} m/s"},
        {"equal mean headings": _ok(r) and hd <= TOL_ANGLE,
         "equal speeds": du <= TOL_SPEED,
         "identical limit cycles in anti-phase": dh <= TOL_CYCLE})


def _stats(data) -> pd.DataFrame:
    return A.sweep_statistics(data.sweep, TOL_ANGLE)


def _eps_check(e1: float, e2: float, res: float) -> bool:
    """The paper's 0 <= eps < 0.045 on both sides, to the resolution ``res``."""
    return bool(math.isfinite(e1) and math.isfinite(e2) and -res < e1 < EPS_PAPER + res
                and -res < e2 < EPS_PAPER + res)


def _fig5a_continuation(data) -> tuple[dict[str, str], dict[str, bool]]:
    br, bd = getattr(data, "branches", None), getattr(data, "boundaries", None)
    if br is None or not len(br):
        return {"continuation": "not computed (data without the Floquet continuation)"}, {}
    lo, hi = sync_band(br, bd, "low"), sync_band(br, bd, "high")
    vals: dict[str, str] = {}
    if not (lo.found and hi.found):
        vals["continuation"] = ("no single stable heading relation at dphi = 0 and 2pi "
                                f"(stable there: {lo.relation or 'several/none'})")
        return vals, {"continuation: one stable heading relation on [0, pi/2 - 0.045] and "
                      "[3pi/2 + 0.045, 2pi]": False,
                      "continuation: lost within 0.045 before pi/2 and after 3pi/2": False}
    h = 0.5 * math.pi
    vals["continuation: branch stable at 0 stops being stable at"] = (
        f"{lo.own.text()}; pi/2 - that = {h - lo.own.dphi:+.4f}")
    vals["continuation: branch stable at 2pi starts being stable at"] = (
        f"{hi.own.text()}; that - 3pi/2 = {hi.own.dphi - 3 * h:+.4f}")
    for band, lab in ((lo, "above 0"), (hi, "below 2pi")):
        vals[f"continuation: another heading relation first stable {lab}"] = (
            band.rival.text() if band.rival is not None else "none")
    e1, e2 = h - lo.end.dphi, hi.end.dphi - 3 * h
    prec = max(lo.end.half_width, hi.end.half_width)
    vals["continuation: synchronized band"] = (
        f"[0, {lo.end.dphi:.6f}] and [{hi.end.dphi:.6f}, 2pi] ({lo.relation} headings)")
    vals["continuation: eps = pi/2 - band end, band start - 3pi/2"] = (
        f"{e1:.4f}, {e2:.4f} (+- {prec:.2g} rad)")
    checks = {"continuation: one stable heading relation on [0, pi/2 - 0.045] and "
              "[3pi/2 + 0.045, 2pi]": bool(lo.end.dphi >= h - EPS_PAPER - prec
                                            and hi.end.dphi <= 3 * h + EPS_PAPER + prec),
              "continuation: lost within 0.045 before pi/2 and after 3pi/2":
              _eps_check(e1, e2, prec)}
    return vals, checks


def claim_fig5a(data) -> Measurement:
    """Fig. 5a: headings synchronized on [0, pi/2 - eps] and [3pi/2 + eps, 2pi], eps < 0.045.

    From the sweep: every grid point of the two intervals is locked (the same heading difference
    for every draw) and the locked bands end within ``EPS_PAPER`` of pi/2 and 3pi/2, to one grid
    step. From the Floquet continuation, where the data has it: the same two checks on the band
    in which one heading relation alone is stable (:func:`sync_band`), to half the bisection
    bracket. With the continuation the claim has two readings of eps (where every initial
    condition stops locking, or where the locked branch loses stability); the bistable bands
    between them are listed in the values.
    """
    st = _stats(data)
    d = st["dphi"].to_numpy(float)
    lk = st["locked"].to_numpy(bool)
    lo_band = d <= 0.5 * math.pi - EPS_PAPER
    hi_band = d >= 1.5 * math.pi + EPS_PAPER
    up, lo = A.lock_boundaries(st)
    e1 = 0.5 * math.pi - up
    e2 = lo - 1.5 * math.pi
    grid = float(np.min(np.diff(d))) if d.size > 1 else math.nan
    locked_at = ", ".join(f"{math.degrees(x):.0f}" for x in d[lk])
    vals = {"sweep: locked band around 0 ends at": f"{_fmt(up, 4)} rad (eps = pi/2 - that = "
                                                   f"{_fmt(e1, 3)})",
            "sweep: locked band before 2pi starts at": f"{_fmt(lo, 4)} rad (eps = that - 3pi/2 "
                                                       f"= {_fmt(e2, 3)})",
            "sweep: grid step (resolution)": f"{_fmt(grid, 3)} rad",
            "sweep: locked grid points (deg)": locked_at if len(locked_at) < 400 else
            f"{int(lk.sum())} of {lk.size}",
            "sweep: heading difference in the band": f"{_fmt(float(st['hd_mean'].iloc[0]), 4)}"
                                                     " rad"}
    checks = {"sweep: locked on [0, pi/2 - 0.045] and [3pi/2 + 0.045, 2pi)":
              bool(lk[lo_band].all() and lk[hi_band].all()),
              "sweep: lock lost within 0.045 of pi/2 and 3pi/2": _eps_check(e1, e2, grid)}
    cv, cc = _fig5a_continuation(data)
    vals.update(cv)
    checks.update(cc)
    lock = tuple(k for k in checks if k.startswith(("sweep:", "continuation:")))
    readings = {"eps = where the band of dphi in which every initial condition locks ends":
                lock}
    sv, sc = _fig5a_stability(data)
    if sc:
        vals.update(sv)
        checks.update(sc)
        readings["eps = where the locked branch loses stability (Floquet multiplier)"] = \
            tuple(sc)
    vals.update(_bistable_values(data))
    return Measurement(vals, checks, readings if sc else {})


def _fig5a_stability(data) -> tuple[dict[str, str], dict[str, bool]]:
    """The other reading of eps: pi/2 minus where the branch stable at 0 loses stability (and
    that minus 3 pi/2 for the branch stable at 2 pi), whatever else is stable meanwhile."""
    br, bd = getattr(data, "branches", None), getattr(data, "boundaries", None)
    if br is None or not len(br):
        return {}, {}
    lo, hi = sync_band(br, bd, "low"), sync_band(br, bd, "high")
    if not (lo.found and hi.found):
        return {}, {}
    h = 0.5 * math.pi
    e1, e2 = h - lo.own.dphi, hi.own.dphi - 3 * h
    prec = max(lo.own.half_width, hi.own.half_width)
    vals = {"stability: eps = pi/2 - loss of stability, gain of stability - 3pi/2":
            f"{e1:.4f}, {e2:.4f} (+- {prec:.2g} rad)"}
    return vals, {"stability: the locked branch loses stability within 0.045 before pi/2 "
                  "and regains it within 0.045 after 3pi/2": _eps_check(e1, e2, prec)}


def _bistable_values(data) -> dict[str, str]:
    """Between the two readings: where both heading relations are stable, and the shares of
    initial headings that end in each state there (basins at the band's middle)."""
    bi = getattr(data, "bistable", None)
    if bi is None:
        return {}
    if not len(bi):
        return {"bistable band": "none (a single stable state at every dphi of the ends)"}
    out = {}
    for _, r in bi.iterrows():
        shares = ", ".join(f"{c[6:]} {100 * r[c]:.0f} %" for c in bi.columns
                           if c.startswith("share_") and r[c] > 0)
        out[f"bistable band ({r['side']} end)"] = (
            f"[{r['start']:.4f}, {r['end']:.4f}] rad: {r['own']} and {r['rival']} headings both "
            f"stable; at dphi = {r['dphi']:.4f}, {int(r['n_initial'])} initial headings end "
            f"{shares}")
    return out


def _fig5b_checks(d, du, z0, zpi, label: str) -> tuple[dict[str, str], dict[str, bool]]:
    """The half-cosine shape of ``du`` against ``d`` on [0, pi] (``label`` prefixes names)."""
    first = (d > 0) & (d < 0.5 * math.pi - STEP_WINDOW)
    second = (d > 0.5 * math.pi + STEP_WINDOW) & (d < math.pi)
    f1 = A.monotone_fraction(d[first], du[first], -1)
    f2 = A.monotone_fraction(d[second], du[second], -1)
    half = d <= math.pi + 1e-12
    steps = np.diff(du[half])
    mid = 0.5 * (d[half][1:] + d[half][:-1])
    k = int(np.argmax(steps)) if steps.size else 0
    jump = float(steps[k]) if steps.size else math.nan
    typical = float(np.median(np.abs(steps))) if steps.size else math.nan
    where = float(mid[k]) if steps.size else math.nan
    vals = {f"{label}: fraction of decreasing steps on (0, pi/2) / (pi/2, pi)":
            f"{_fmt(f1, 2)} / {_fmt(f2, 2)}",
            f"{label}: largest upward jump on [0, pi]": f"{_fmt(jump)} m/s at {_fmt(where, 3)} "
                                                       f"rad (median |step| {_fmt(typical)})"}
    checks = {f"{label}: zero at 0": z0 <= TOL_SPEED, f"{label}: zero at pi": zpi <= TOL_SPEED,
              f"{label}: decreasing on (0, pi/2)": f1 >= 0.9,
              f"{label}: decreasing on (pi/2, pi)": f2 >= 0.9,
              f"{label}: step increase at pi/2": bool(
                  steps.size and jump > 5 * typical and jump > 0
                  and abs(where - 0.5 * math.pi) <= STEP_WINDOW)}
    return vals, checks


FIG5B_READINGS = ("as printed: ubar_1 - ubar_2",
                  "mirrored: ubar_2 - ubar_1 (the same as dphi -> -dphi)")
"""The two readings of Fig. 5b: ``ubar_1 - ubar_2`` as printed, and mirrored."""


def claim_fig5b(data) -> Measurement:
    """Fig. 5b: ``ubar_1 - ubar_2`` (median over draws) is a half cosine on [0, pi]: zero at 0 and
    pi (within ``TOL_SPEED``, every draw), decreasing on (0, pi/2) and (pi/2, pi) (at least 90 %
    of the grid steps down, 10 degrees either side of pi/2 left out), with a step increase at
    pi/2 (the largest upward jump on [0, pi] above 5 times the median step and within 10 degrees
    of pi/2). Which sleigh is "1" is a convention: two readings, ``ubar_1 - ubar_2`` as printed
    and its mirror ``ubar_2 - ubar_1``."""
    st = _stats(data)
    d = st["dphi"].to_numpy(float)
    du = st["du_median"].to_numpy(float)
    z0 = float(np.max(np.abs(_rows(data.sweep, 0.0).eval("ubar_1 - ubar_2"))))
    zpi = float(np.max(np.abs(_rows(data.sweep, math.pi).eval("ubar_1 - ubar_2"))))
    vals = {"max |ubar_1 - ubar_2| at 0 / at pi": f"{_fmt(z0)} / {_fmt(zpi)} m/s",
            "ubar_1 - ubar_2 range": f"{_fmt(float(np.nanmin(du)))}..{_fmt(float(np.nanmax(du)))}"
                                     " m/s"}
    checks: dict[str, bool] = {}
    readings: dict[str, tuple[str, ...]] = {}
    # which sleigh is "1" is a convention: the paper's shape may be read for either sign
    for label, sign in zip(FIG5B_READINGS, (1.0, -1.0), strict=True):
        v, c = _fig5b_checks(d, sign * du, z0, zpi, label.split(":")[0])
        vals.update(v)
        checks.update(c)
        readings[label] = tuple(c)
    return Measurement(vals, checks, readings)


def claim_fig6(data) -> Measurement:
    """Fig. 6: at dphi = pi the mean heading ``(thetabar_1 + thetabar_2) / 2`` equals the mean
    initial heading ``(theta1(0) + theta2(0)) / 2``, modulo pi, within ``TOL_ANGLE`` for every
    draw (every run ok)."""
    r = _rows(data.sweep, math.pi)
    off = np.abs(A.mean_heading_offset(r))
    return Measurement(
        {"max |(thetabar_1 + thetabar_2)/2 - (theta1(0) + theta2(0))/2| (mod pi)":
         f"{_fmt(float(off.max()))} rad",
         "initial conditions": str(len(r))},
        {"mean heading = mean initial heading for every draw":
         _ok(r) and float(off.max()) <= TOL_ANGLE})


def claim_fig7(data) -> Measurement:
    """Fig. 7: the platform amplitude ``max|(X, Y)|`` (median over draws) is negligible at dphi = 0
    (below ``NEGLIGIBLE`` times the largest of the four quarters), larger at pi/2 and 3pi/2 than
    at 0, and smaller at pi than at pi/2 and 3pi/2."""
    amp = {q: float(_rows(data.sweep, q)["platform_amplitude"].median()) for q in
           (0.0, 0.5 * math.pi, math.pi, 1.5 * math.pi)}
    a0, a1, a2, a3 = amp.values()
    big = max(amp.values())
    return Measurement(
        {"median max|(X, Y)| at 0, pi/2, pi, 3pi/2":
         ", ".join(_fmt(a) for a in amp.values()) + " m"},
        {"negligible at 0": a0 <= NEGLIGIBLE * big,
         "larger at pi/2 and 3pi/2 than at 0": min(a1, a3) > a0,
         "smaller at pi than at pi/2 and 3pi/2": a2 < min(a1, a3)})


def _fingerprint(tab: pd.DataFrame) -> dict[str, bool]:
    """The qualitative results at the four quarters, from one beta's rows."""
    def r(q):
        return _rows(tab, q)
    hd0 = r(0.0)["heading_difference"].to_numpy(float)
    hdp = r(math.pi)["heading_difference"].to_numpy(float)
    amp = [float(r(q)["platform_amplitude"].median()) for q in
           (0.0, 0.5 * math.pi, math.pi, 1.5 * math.pi)]
    duq = min(float(np.min(np.abs(r(q).eval("ubar_1 - ubar_2"))))
              for q in (0.5 * math.pi, 1.5 * math.pi))
    return {
        "headings pi apart at 0": _dev_from_pi(hd0) <= TOL_ANGLE,
        "equal speeds at 0": float(np.max(np.abs(r(0.0).eval("ubar_1 - ubar_2")))) <= TOL_SPEED,
        "equal headings at pi": float(np.max(np.abs(A.wrap_angle(hdp)))) <= TOL_ANGLE,
        "equal speeds at pi":
        float(np.max(np.abs(r(math.pi).eval("ubar_1 - ubar_2")))) <= TOL_SPEED,
        "mean heading kept at pi": float(np.max(np.abs(A.mean_heading_offset(r(math.pi)))))
        <= TOL_ANGLE,
        "speeds differ at pi/2, 3pi/2": duq > TOL_SPEED,
        "amplitude negligible at 0": amp[0] <= NEGLIGIBLE * max(amp),
        "amplitude smaller at pi than at pi/2, 3pi/2": amp[2] < min(amp[1], amp[3]),
    }


def claim_beta(data) -> Measurement:
    """The results do not change for beta in [0.8, 2]: for each beta of the data's beta sweep, the
    qualitative features at the four quarter values of dphi (headings, speeds, mean heading,
    platform amplitude; the same tolerances) are the same yes/no as in the main sweep at beta =
    1; and, when the data has the stability atlas over beta, for each of its rows in [0.8, 2]
    the states stable at the four quarters (opposed, aligned, drifting; from the continuation)
    are those at beta = 1. One check per beta of each source."""
    from .atlases import (
        CLAIM_RANGE,
        QUARTER_LABELS,
        has_value,
        picture_changes,
        quarter_states,
        states_text,
    )

    ref = _fingerprint(data.sweep)
    vals, checks = {}, {}
    for b, g in data.beta.groupby("beta", sort=True):
        fp = _fingerprint(g)
        diff = [k for k in ref if fp[k] != ref[k]]
        vals[f"beta = {b:g}"] = "same as beta = 1" if not diff else "differs: " + "; ".join(
            f"{k} ({'yes' if fp[k] else 'no'})" for k in diff)
        checks[f"beta = {b:g} as at beta = 1"] = not diff
    vals["features compared"] = "; ".join(ref)
    at = getattr(data, "atlas", None)
    if at is not None and has_value(at, 1.0):
        lo, hi = CLAIM_RANGE
        ref_q = quarter_states(at, 1.0)
        vals["atlas: stable at 0, pi/2, pi, 3pi/2 at beta = 1"] = "; ".join(
            states_text(x) for x in ref_q)
        changed = {round(c["value"], 9): c for c in picture_changes(at, 1.0, lo, hi)}
        rows = [float(v) for v in at.values if lo - 1e-9 <= v <= hi + 1e-9]
        for v in rows:
            if abs(v - 1.0) <= 1e-9:
                continue  # the reference row itself
            c = changed.get(round(v, 9))
            checks[f"atlas: beta = {v:g}, states at the quarters as at beta = 1"] = c is None
        vals[f"atlas: rows in [{lo:g}, {hi:g}] with another picture at the quarters"] = (
            f"{len(changed)} of {len(rows) - 1} besides beta = 1" + (": " + "; ".join(
                f"beta = {c['value']:g} at {', '.join(c['quarters'])} ("
                + ", ".join(f"{QUARTER_LABELS[i]}: {c['states'][i]}" for i in range(4)) + ")"
                for c in changed.values()) if changed else ""))
    return Measurement(vals, checks)


def claim_figure8(data) -> Measurement:
    """The limit cycles are figure-8 shaped in (u, omega): at dphi = 0, pi/2, pi and 3pi/2, one
    forcing period of each sleigh's (u, omega) curve crosses itself exactly once, with two loops
    of opposite orientation (:func:`~sleighsync.paper.analysis.cycle_shape`)."""
    vals, checks = {}, {}
    for q, lab in ((0.0, "0"), (0.5 * math.pi, "pi/2"), (math.pi, "pi"),
                   (1.5 * math.pi, "3pi/2")):
        ds = _traj(data, q)
        res = [A.cycle_shape(ds, data.period, s) for s in (1, 2)]
        vals[f"dphi = {lab}: crossings (sleigh 1, 2)"] = ", ".join(str(x.crossings) for x in res)
        checks[f"figure-8 at dphi = {lab}"] = all(x.is_figure_eight for x in res)
    return Measurement(vals, checks)


CLAIMS: tuple[Claim, ...] = (
    Claim("dphi0", "dphi = 0: identical, in-phase limit cycles; mean headings pi apart",
          "wrap(thetabar_2 - thetabar_1), ubar_1 - ubar_2 (all draws); max|(u,w)_1 - (u,w)_2| "
          "over the last 2 periods (trajectory)",
          f"pi apart / equal within {TOL_ANGLE:g} rad, {TOL_SPEED:g} m/s, cycles within "
          f"{TOL_CYCLE:g}", claim_dphi0),
    Claim("quarters", "dphi = pi/2, 3pi/2: speeds and limit cycles differ; one sleigh is slow "
          "and its motion bounded",
          "ubar_1 - ubar_2 (all draws); smallest cycle distance over all time shifts; "
          "displacement of each sleigh over the averaging window (trajectory)",
          f"differ: > {TOL_SPEED:g} m/s and > {TOL_CYCLE:g}; slow: displacement < "
          f"{SLOW_RATIO:g} x the fast one's; bounded to numerical accuracy: drift <= "
          f"{TOL_SPEED:g} m/s", claim_quarters),
    Claim("quarter-headings", "dphi = pi/2, 3pi/2: the mean headings converge (are equal)",
          "|wrap(thetabar_2 - thetabar_1)| over all draws",
          f"equal within {TOL_ANGLE:g} rad for every draw", claim_quarter_headings),
    Claim("dphi-pi", "dphi = pi: identical limit cycles in anti-phase; equal ubar; equal "
          "thetabar", "as for dphi = 0, cycle distance with a half-period shift",
          f"equal within {TOL_ANGLE:g} rad, {TOL_SPEED:g} m/s; cycles within {TOL_CYCLE:g}",
          claim_dphi_pi),
    Claim("fig5a", "Fig. 5a: headings synchronized on [0, pi/2 - eps] and [3pi/2 + eps, 2pi], "
          "eps < 0.045", "circular spread of wrap(thetabar_1 - thetabar_2) over the draws at "
          "each grid dphi (sweep); stability boundaries of the periodic orbits continued in dphi, "
          "bisected (Floquet continuation)",
          f"'synchronized' = locked: sweep: the heading difference is the same for every draw "
          f"(spread <= {TOL_ANGLE:g} rad, every run ok), whatever its value; continuation: "
          "exactly one heading relation (aligned or opposed, not drifting) has a stable orbit. "
          "eps = pi/2 - (end of the synchronized band from 0) and (start of the band before 2pi) "
          "- 3pi/2, where the band ends where the branch stable at 0 (resp. 2pi) loses stability "
          "or an orbit with another heading relation becomes stable, whichever is nearer; eps < "
          "0 would mean the band extends past pi/2. Each source must show the lock on both "
          "intervals and 0 <= eps < 0.045 on both sides, to its resolution (sweep: one grid "
          "step; continuation: half the bisection bracket). The verdict counts the four checks "
          "alike: holds = both sources pass both, partly = some pass (the values show which "
          "source disagrees), does not hold = none", claim_fig5a),
    Claim("fig5b", "Fig. 5b: ubar_1 - ubar_2 is a half cosine: zero at 0 and pi, decreasing, "
          "with a step increase at pi/2", "median over draws of ubar_1 - ubar_2 on the grid",
          f"zero within {TOL_SPEED:g} m/s; decreasing = >= 90 % of grid steps down (10 degrees "
          "either side of pi/2 excluded); step = the largest upward jump on [0, pi] is > 5x the "
          "median |step| and within 10 degrees of pi/2", claim_fig5b),
    Claim("fig6", "Fig. 6: at dphi = pi the mean heading converges to the mean of the initial "
          "headings, for all 20 initial conditions",
          "(thetabar_1 + thetabar_2)/2 - (theta1(0) + theta2(0))/2, wrapped modulo pi",
          f"within {TOL_ANGLE:g} rad for every draw (the half-sum of two angles is only "
          "defined modulo pi)", claim_fig6),
    Claim("fig7", "Fig. 7: platform amplitude negligible at dphi = 0, larger at pi/2 and "
          "3pi/2, smaller at pi", "median over draws of max|(X, Y)| over the averaging window",
          f"negligible = below {NEGLIGIBLE:g} x the largest of the four", claim_fig7),
    Claim("beta", "the results do not change for beta in [0.8, 2]",
          "the qualitative results at the four quarter dphi (listed) for each beta of the "
          "beta check (ensembles); when the stability atlas was computed (not with "
          "--no-atlas), the states stable at the four quarters for each of its rows in "
          "[0.8, 2] (continuation)",
          "each feature (same tolerances as above) must be the same yes/no as at beta = 1; "
          "each atlas row must have the same stable states at 0, pi/2, pi, 3pi/2 as the row "
          "at beta = 1 (where the boundaries move between the quarters, the picture counts as "
          "unchanged: the atlas section, when there is one, says where they sit)",
          claim_beta),
    Claim("figure8", "the limit cycles are figure-8 shaped in (u, omega)",
          "self-intersections of one period of (u_i, omega_i) and the orientation of its loops",
          "figure-8 = exactly one self-crossing and two loops of opposite orientation, for "
          "both sleighs", claim_figure8),
)
"""Every claim the report evaluates, in the report's order."""
