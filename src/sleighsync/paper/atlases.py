"""The report's stability atlases: the beta claim answered over beta in [0.5, 3], and a second
atlas over the platform mass at a fixed forcing frequency.

:func:`compute_atlases` runs :func:`sleighsync.stability.atlas.atlas` for one equation set as
:class:`~sleighsync.paper.reproduce.Config` says; the rest reads an atlas for the report, from
its data alone: which states are stable at the four quarter values of dphi
(:func:`quarter_states`), the stable intervals and boundaries at chosen values
(:func:`boundary_table`), where in a range the picture at the quarters differs from a reference
value (:func:`picture_changes`), how much of the circle each colour of the map covers
(:func:`circle_shares`), and the checks that came with it (:func:`check_lines`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

QUARTERS = (0.0, 0.5 * math.pi, math.pi, 1.5 * math.pi)
QUARTER_LABELS = ("0", "pi/2", "pi", "3pi/2")
TABLE_BETAS = (0.8, 1.0, 1.5, 2.0)
"""The values of beta at which the report tabulates the boundaries (the paper's claim covers
[0.8, 2])."""
CLAIM_RANGE = (0.8, 2.0)
"""The range of beta over which the paper says nothing changes."""
VALUE_TOL = 1e-9
"""Two values of the atlas parameter are the same within this (linspace rounding)."""
ZERO_WIDTH = 1e-9
"""Stable intervals narrower than this [rad] are points, not shown (as the atlas's
:data:`~sleighsync.stability.atlas.ZERO_WIDTH`)."""


DETAIL_INTERVAL = 15.0
"""Seconds between two lines of an atlas's own progress in a reproduction."""


def _ticker(detail: Callable[[str], None] | None, what: str) -> Any:
    """An atlas ``progress(stage, done, total)`` that tells ``detail`` a line at most every
    :data:`DETAIL_INTERVAL` seconds, and at the end of each stage; None without ``detail``."""
    if detail is None:
        return None
    import time

    last = [time.monotonic()]

    def tick(stage: str, done: int, total: int) -> None:
        now = time.monotonic()
        if (done >= total and total > 0) or now - last[0] >= DETAIL_INTERVAL:
            last[0] = now
            detail(f"{what}: {stage} {done}/{total}")

    return tick


def compute_atlases(model: str, config: Any,
                    progress: Callable[[str], None] | None = None,
                    detail: Callable[[str], None] | None = None) -> tuple[Any, Any]:
    """``(beta atlas, second atlas)`` of one equation set: over ``config.atlas_beta`` (START,
    STOP, NUM) at the paper's other parameters, and over the platform mass
    ``config.atlas_mass`` with the forcing frequency held at ``Omega = 1`` rad/s (its value at
    the paper's point; otherwise ``Omega = beta sqrt(K/M)`` would move with M), each with its
    boundary curves, a brute-force overlay of ``config.atlas_overlay_draws`` random starts on
    ``config.atlas_overlay_dphi`` values of dphi per row, and the Lyapunov exponents of the
    overlay runs that do not converge. The second is ``None`` when ``config.atlas_mass`` is,
    or ``model`` is not one of ``config.atlas_mass_models``. ``progress(text)`` is told each
    atlas as it starts, ``detail(text)`` how far it is (at most every
    :data:`DETAIL_INTERVAL` s)."""
    from ..params import build_system
    from ..stability.atlas import atlas, grid_values

    say = progress or (lambda msg: None)
    kw = dict(step=config.atlas_step, overlay_draws=config.atlas_overlay_draws,
              overlay_n_dphi=config.atlas_overlay_dphi, overlay_t_max=config.atlas_t_max,
              lyapunov_t_end=config.atlas_lyapunov_t_end, seed=config.seed)
    beta = second = None
    if config.atlas_beta is not None:
        start, stop, num = config.atlas_beta
        say(f"{model}: stability atlas over beta = {start:g}..{stop:g} ({num} values)")
        beta = atlas(build_system(model=model), "beta", grid_values(start, stop, num, "beta"),
                     progress=_ticker(detail, f"{model}: atlas over beta"), **kw)
    if config.atlas_mass is not None and model in config.atlas_mass_models:
        start, stop, num = config.atlas_mass
        say(f"{model}: stability atlas over M = {start:g}..{stop:g} ({num} values) at Omega = 1")
        second = atlas(build_system(model=model, Omega=1.0), "M",
                       grid_values(start, stop, num, "M"),
                       progress=_ticker(detail, f"{model}: atlas over M"), **kw)
    return beta, second


def _row_index(at: Any, value: float) -> int | None:
    vals = np.asarray(at.values, dtype=float)
    k = int(np.argmin(np.abs(vals - value)))
    return k if abs(vals[k] - value) <= VALUE_TOL * max(1.0, abs(value)) else None


def has_value(at: Any, value: float) -> bool:
    """Whether ``value`` is one of the atlas's computed values (to :data:`VALUE_TOL`)."""
    return _row_index(at, value) is not None


def _value(at: Any, value: float) -> float:
    k = _row_index(at, value)
    if k is None:
        raise ValueError(f"the atlas over {at.parameter} has no row at {value:g} (its values: "
                         + ", ".join(f"{v:g}" for v in at.values) + ")")
    return float(at.values[k])


def quarter_states(at: Any, value: float) -> tuple[frozenset[str], ...]:
    """The states (of opposed, aligned, drifting) stable at dphi = 0, pi/2, pi, 3pi/2 in the
    atlas's row at ``value``, as the map colours them (:meth:`Atlas.regimes_at`)."""
    v = _value(at, value)
    return tuple(at.regimes_at(v, q) for q in QUARTERS)


def states_text(states: frozenset[str]) -> str:
    """``opposed``, ``opposed or aligned`` (two stable: bistable), ``none``."""
    order = ("opposed", "aligned", "drifting")
    return " or ".join(r for r in order if r in states) or "none"


def picture_changes(at: Any, reference: float, lo: float, hi: float) -> list[dict[str, Any]]:
    """Every row of the atlas in ``[lo, hi]`` whose states at the four quarters differ from
    those at ``reference``: ``{"value", "quarters": [labels that differ], "states": [...]}``."""
    ref = quarter_states(at, reference)
    out = []
    for v in at.values:
        if not lo - VALUE_TOL <= v <= hi + VALUE_TOL:
            continue
        st = quarter_states(at, float(v))
        diff = [QUARTER_LABELS[i] for i in range(4) if st[i] != ref[i]]
        if diff:
            out.append({"value": float(v), "quarters": diff,
                        "states": [states_text(s) for s in st]})
    return out


def _intervals_text(at: Any, v: float, regime: str) -> str:
    iv = at.intervals
    rows = iv[np.isclose(iv["value"], v, rtol=0, atol=VALUE_TOL) & (iv["regime"] == regime)]
    rows = rows.sort_values("lo")
    parts = []
    for r in rows.itertuples():
        if r.hi - r.lo <= ZERO_WIDTH or 0.5 * (r.lo + r.hi) > math.pi + 1e-6:
            continue  # a point, or the mirror image 2 pi - dphi of an interval below pi
        parts.append(f"[{r.lo:.4f}, {r.hi:.4f}]")
    return ", ".join(parts) or "none"


def _kind_word(kind: str) -> str:
    k = str(kind)
    if k.startswith("branch ends"):
        return "branch end"
    return k.split(" (")[0]


def boundary_table(at: Any, values: Sequence[float]) -> list[dict[str, str]]:
    """For each of ``values`` (those the atlas has): where each regime is stable (the
    intervals centred in [0, pi]; the map is symmetric under dphi -> 2 pi - dphi) and every
    located boundary in [0, pi] with its kind (``pitchfork``, ``torus``, ``fold``,
    ``period-doubling``, ``branch end``; one entry per location to 1e-6 rad)."""
    out = []
    b = at.boundaries
    for value in values:
        if not has_value(at, value):
            continue
        v = _value(at, value)
        row = {at.parameter: f"{v:g}"}
        for r in ("opposed", "aligned", "drifting"):
            row[f"{r} stable"] = _intervals_text(at, v, r)
        found: dict[float, set[str]] = {}
        if len(b):
            here = b[np.isclose(b["value"], v, rtol=0, atol=VALUE_TOL) &
                     (b["dphi"] <= math.pi + 1e-6)].sort_values("dphi")
            for d, k in zip(here["dphi"], here["kind"], strict=True):
                key = next((x for x in found if abs(x - d) <= 1e-6), float(d))
                found.setdefault(key, set()).add(_kind_word(k))
        row["boundaries in [0, pi] (kind)"] = ", ".join(
            f"{d:.6f} ({', '.join(sorted(k - {'branch end'}) or ['branch end'])})"
            for d, k in sorted(found.items())) or "none"
        out.append(row)
    return out


def circle_shares(at: Any, value: float, n_dphi: int = 3600) -> dict[str, float]:
    """Fractions of the circle dphi in [0, 2 pi) in each colour of the map at ``value``
    (``opposed only``, ``aligned only``, ``drifting``, ``bistable``, ``none``)."""
    from ..stability.plots import GROUPS, atlas_groups

    v = _value(at, value)
    d = (np.arange(n_dphi) + 0.5) * (2 * math.pi / n_dphi)
    k = int(np.flatnonzero(np.isclose(at.values, v, rtol=0, atol=VALUE_TOL))[0])
    g = atlas_groups(at, d)[k]
    return {name: float(np.mean(g == i)) for i, name in enumerate(GROUPS)}


def check_lines(at: Any) -> list[str]:
    """The atlas's own checks, as sentences: the curves against the rows, the overlay against
    the continuation (cells and boundaries), and what the runs that did not converge are."""
    lines = []
    c = at.curves
    if c is not None and len(c):
        g = c[c["on_grid"] & c["grid_error"].notna()]
        err = f"{float(g['grid_error'].max()):.1e} rad" if len(g) else "-"
        lines.append(f"{c['curve'].nunique()} boundary curves traced in (dphi, "
                     f"{at.parameter}); at {len(g)} grid crossings they meet the rows' located "
                     f"boundaries to {err}.")
    if at.overlay is not None:
        ag = at.agreement()
        lines.append(f"Brute-force overlay ({at.overlay.sizes['draw']} random starts on "
                     f"{at.overlay.sizes['dphi']} dphi per row, each until steady or "
                     f"{float(at.overlay.attrs.get('t_max', math.nan)):g} s): "
                     f"{ag['cells_disagreeing']} of {ag['cells_judged']} judged cells disagree "
                     f"with the continuation; {ag['losses_within_one_step']} of "
                     f"{ag['boundaries_total']} boundaries lose their state within one grid "
                     f"step ({ag['grid_step']:.3f} rad), {ag['boundaries_agreeing']} are also "
                     f"seen appearing within one step "
                     f"({ag['unseen_next_to_another_state']} of the others border another "
                     f"stable state).")
        if "examined_runs" in ag:
            from ..stability.atlas import nonperiodic_text

            text = nonperiodic_text(ag)
            lines.append(text[0].upper() + text[1:] + ".")
    t = at.info
    if "wall_time" in t:
        parts = [f"{k.split('_')[0]} {t[k]:.1f} s" for k in
                 ("continuation_seconds", "curve_seconds", "overlay_seconds") if k in t]
        lines.append(f"Wall time {t['wall_time']:.1f} s ({', '.join(parts)}; "
                     f"{t.get('workers', 1)} processes).")
    return lines


# ---------------------------------------------------------------------------------------------
# the report's sections
BETA_INTRO = ("The paper says the results do not change for beta in [0.8, 2]. The atlas "
              "answers it over [{lo:g}, {hi:g}] for each equation set: for every value of "
              "beta, every branch of periodic orbits continued across dphi in [0, 2 pi], "
              "every change of stability located, and where each state (opposed headings, "
              "aligned headings, the drifting pair) is stable; the boundaries traced as "
              "curves between the rows; a brute-force ensemble from random starts over it; "
              "the runs that do not settle classified by their Lyapunov exponent. Colours: "
              "red opposed only, blue aligned only, green drifting, purple bistable (two or "
              "more states stable), grey no stable periodic orbit; open triangles mark cells "
              "with quasi-periodic runs, open diamonds subharmonic ones (periodic after 2 or "
              "more forcing periods), crosses chaotic ones.")
MASS_INTRO = ("The platform mass M against each sleigh's m = {m:g} (the mass ratio m/M from "
              "{r_hi:g} to {r_lo:g}) with the forcing frequency held at Omega = 1 rad/s, its "
              "value at the paper's point, so that only the platform's inertia (and with it "
              "its natural frequency sqrt(2K/M)) changes.")


def _runs_text(values: Sequence[float], same: Sequence[bool]) -> str:
    """Consecutive values where ``same`` holds, as ``a-b`` ranges."""
    out, start, prev = [], None, None
    for v, ok in zip(values, same, strict=True):
        if ok and start is None:
            start = v
        if not ok and start is not None:
            out.append(f"{start:g}" if start == prev else f"{start:g}-{prev:g}")
            start = None
        prev = v
    if start is not None:
        out.append(f"{start:g}" if start == prev else f"{start:g}-{prev:g}")
    return ", ".join(out) or "none"


def _quarter_rows(at: Any, values: Sequence[float], extra: Callable[[float], dict] | None = None
                  ) -> list[dict[str, str]]:
    rows = []
    for v in values:
        if not has_value(at, v):
            continue
        st = quarter_states(at, v)
        sh = circle_shares(at, v)
        row = {at.parameter: f"{_value(at, v):g}"}
        if extra is not None:
            row.update(extra(v))
        row.update({f"dphi = {lab}": states_text(s) for lab, s in zip(QUARTER_LABELS, st,
                                                                        strict=True)})
        row.update({f"{g} [% of circle]": f"{100 * sh[g]:.1f}" for g in
                    ("opposed only", "aligned only", "drifting", "bistable", "none")})
        rows.append(row)
    return rows


def _same_picture(at: Any, reference: float) -> tuple[list[float], list[bool]]:
    ref = quarter_states(at, reference)
    vals = [float(v) for v in at.values]
    return vals, [quarter_states(at, v) == ref for v in vals]


def beta_block(at: Any) -> dict[str, Any]:
    """The beta atlas of one set for the report: tables and sentences, from the atlas alone."""
    lo, hi = CLAIM_RANGE
    if has_value(at, 1.0):
        vals, same = _same_picture(at, 1.0)
        inside = [(v, s) for v, s in zip(vals, same, strict=True)
                  if lo - 1e-9 <= v <= hi + 1e-9 and abs(v - 1.0) > 1e-9]
        lines = [f"The states at the four quarters are those of beta = 1 at beta = "
                 f"{_runs_text(vals, same)} (of the {len(vals)} rows over "
                 f"[{vals[0]:g}, {vals[-1]:g}]); within the paper's [{lo:g}, {hi:g}] at "
                 f"{sum(s for _, s in inside)} of the {len(inside)} other rows, so the "
                 f"picture at the quarters "
                 + ("does not change there." if all(s for _, s in inside) else
                    "changes there.")]
    else:
        lines = ["The atlas has no row at beta = 1, so its picture is not compared with the "
                 "paper's point (give a beta grid through 1)."]
    lines += check_lines(at)
    return {"tables": [("Stable states at the quarters and how much of the circle each colour "
                        "covers", _quarter_rows(at, TABLE_BETAS)),
                       ("Stable intervals (those starting in [0, pi]; the map is symmetric "
                        "under dphi -> 2 pi - dphi) and located boundaries [rad]",
                        boundary_table(at, TABLE_BETAS))],
            "lines": lines}


def mass_block(at: Any) -> dict[str, Any]:
    """The mass atlas of one set for the report: every row's states at the quarters and the
    colours' shares, where the picture differs from the paper's M = 1."""
    vals = [float(v) for v in at.values]
    lines = []
    if has_value(at, 1.0):
        vals, same = _same_picture(at, 1.0)
        lines.append(f"The states at the four quarters are those of the paper's M = 1 at M = "
                     f"{_runs_text(vals, same)} (of {len(vals)} rows over "
                     f"[{vals[0]:g}, {vals[-1]:g}]).")
    m = at.system.sleighs[0].m
    rows = _quarter_rows(at, vals, extra=lambda v: {"m/M": f"{m / v:.3g}"})
    lines += check_lines(at)
    return {"tables": [("Every row: stable states at the quarters and the colours' shares",
                        rows)], "lines": lines}


def report_sections(datas: dict[str, Any]) -> list[dict[str, Any]]:
    """The report's atlas sections: ``[{"title", "intro", "image", "blocks": {model: {"tables":
    [(caption, rows)], "lines": [...]}}}]``, only for atlases that were computed."""
    out = []
    beta = {m: d.atlas for m, d in datas.items() if getattr(d, "atlas", None) is not None}
    if beta:
        first = next(iter(beta.values()))
        out.append({"title": f"The beta claim: the stability atlas over beta in "
                             f"[{first.values[0]:g}, {first.values[-1]:g}]",
                    "intro": BETA_INTRO.format(lo=first.values[0], hi=first.values[-1]),
                    "image": "atlas-beta",
                    "blocks": {m: beta_block(at) for m, at in beta.items()}})
    mass = {m: d.atlas_mass for m, d in datas.items()
            if getattr(d, "atlas_mass", None) is not None}
    if mass:
        first = next(iter(mass.values()))
        out.append({"title": "A second atlas: the platform mass M at a fixed forcing "
                             "frequency Omega = 1 rad/s",
                    "intro": MASS_INTRO.format(m=first.system.sleighs[0].m,
                                               r_hi=first.system.sleighs[0].m / first.values[0],
                                               r_lo=first.system.sleighs[0].m / first.values[-1]),
                    "image": "atlas-M",
                    "blocks": {m: mass_block(at) for m, at in mass.items()}})
    return out
