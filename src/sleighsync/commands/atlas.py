"""``sleighsync atlas``: the stability atlas over (dphi, a second parameter): where each
synchronized state (opposed, aligned, drifting headings) is stable, its boundaries traced as
curves, checked against a brute-force ensemble."""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

from ..defaults import (
    DEFAULT_BOUNDARY_WIDTH,
    DEFAULT_LYAP_T_END,
    DEFAULT_OVERLAY_DPHI,
    DEFAULT_OVERLAY_DRAWS,
    DEFAULT_T_MAX,
)
from ..limits import MAX_TASKS, WORKERS_PER_CORE, check_workers
from ..progress import Progress
from ..stability.parameter import NAMES
from ._common import (
    add_system_options,
    check_outputs,
    count,
    dump_json,
    number,
    positive_int,
    require_positive,
    system_from_args,
    write_atomic,
)

DEFAULT_STEP = 2 * math.pi / 64


def register(sub) -> None:
    """Add the ``atlas`` subcommand and its options to ``sub``, the subparsers of
    :func:`~sleighsync.cli.build_parser`; its ``func`` is :func:`run`."""
    p = sub.add_parser(
        "atlas", help="the stability atlas: where each synchronized state is stable over "
                      "dphi and a second parameter",
        description="For each of NUM values of the parameter NAME from START to STOP, follow "
                    "every branch of periodic orbits across dphi in [0, 2 pi] (as `sleighsync "
                    "continue`: seeds at 0, pi/2, pi, 3pi/2, pseudo-arclength, drifting "
                    "branches started at the pitchforks), locate every stability boundary "
                    "and keep where each state is stable: opposed headings, aligned headings, "
                    "drifting (both turning). Each boundary is then traced as a curve in "
                    "(dphi, NAME) through the condition that defines it (a Floquet multiplier "
                    "on the unit circle), and a coarse ensemble of long runs from random "
                    "initial headings (the overlay) checks the map independently. Rows run in "
                    "--workers processes; each branch is seeded by the orbit a run of --t-end "
                    "seconds reaches. Reading the map: each row is one value; its colour says "
                    "which states are stable there (opposed only, aligned only, drifting, "
                    "bistable = two or more, none); black lines are the traced boundaries; "
                    "the dots are the states the random starts reached, in the same hues; "
                    "where runs do not settle, crosses mark chaos, open triangles "
                    "quasi-periodic motion and open diamonds subharmonics (by their Lyapunov "
                    "exponent, see --lyapunov-t-end). "
                    "Examples: sleighsync atlas --vary beta=0.5:3:26 "
                    "--plot atlas.png; sleighsync atlas --vary K=0.5:2:7 --param Omega=2 "
                    "--json; sleighsync atlas --vary M=0.5:4:8 --model as-printed "
                    "--output atlas.nc",
    )
    add_system_options(p, omit=("rtol", "atol", "method", "average_periods", "dphi"))
    g = p.add_argument_group("atlas")
    g.add_argument("--vary", required=True, metavar="NAME=START:STOP:NUM",
                   help="the second parameter and its NUM (>= 2) values from START to STOP "
                        "inclusive (pi expressions allowed); NAME one of "
                        + ", ".join(n for n in NAMES if n != "dphi")
                        + " (per-sleigh ones also with a 1-based index, e.g. B[2])")
    g.add_argument("--step", type=number, default=DEFAULT_STEP,
                   help="largest continuation step in dphi [rad] (default 2pi/64)")
    g.add_argument("--width", type=number, default=DEFAULT_BOUNDARY_WIDTH,
                   help=f"locate boundaries to this bracket in dphi [rad] (default "
                        f"{DEFAULT_BOUNDARY_WIDTH:g})")
    g.add_argument("--no-curves", action="store_true",
                   help="do not trace the boundaries as curves between the rows")
    g.add_argument("--overlay-draws", type=count, default=DEFAULT_OVERLAY_DRAWS, metavar="N",
                   help=f"random initial heading pairs per overlay cell (default "
                        f"{DEFAULT_OVERLAY_DRAWS}; 0: no overlay)")
    g.add_argument("--overlay-dphi", type=positive_int, default=DEFAULT_OVERLAY_DPHI,
                   metavar="N", help=f"dphi values of the overlay per row (default "
                                     f"{DEFAULT_OVERLAY_DPHI}: a "
                                     f"{360 / DEFAULT_OVERLAY_DPHI:g} degree grid)")
    g.add_argument("--overlay-t-max", type=number, default=DEFAULT_T_MAX, metavar="S",
                   help=f"each overlay run lasts until steady or this long [s] (default "
                        f"{DEFAULT_T_MAX:g})")
    g.add_argument("--lyapunov-t-end", type=number, default=DEFAULT_LYAP_T_END, metavar="S",
                   help=f"each overlay run that did not converge is continued this long [s] "
                        f"for its largest Lyapunov exponent, its rotation number and after how "
                        f"many forcing periods it repeats; the map marks chaotic, "
                        f"quasi-periodic (a torus: drift that never locks) and subharmonic "
                        f"cells, and the summary counts T-periodic runs where the continuation "
                        f"has no stable orbit (default {DEFAULT_LYAP_T_END:g}; 0: not examined)")
    g.add_argument("--seed", type=int, default=2021,
                   help="seed of the overlay's random headings (default 2021)")
    g.add_argument("--workers", type=positive_int, default=None, metavar="N",
                   help=f"processes for the rows, threads for the overlay (default: one per "
                        f"core, {os.cpu_count() or 1} here; at most {WORKERS_PER_CORE} per "
                        f"core)")
    p.add_argument("--output", metavar="FILE.nc",
                   help="write the atlas: .nc (netCDF: the map over (NAME, dphi), boundaries, "
                        "overlay) or .csv (the boundary table); the folder must exist")
    p.add_argument("--plot", metavar="FILE.png",
                   help="draw the atlas (png, pdf or svg; the folder must exist)")
    p.add_argument("--max-tasks", type=positive_int, default=MAX_TASKS, metavar="N",
                   help=f"refuse an atlas of more than N orbits and runs (default "
                        f"{MAX_TASKS:,})")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object on stdout: `boundaries` (each with value, "
                        "dphi, kind, heading_relation, regime, stable_side, the critical "
                        "multiplier, ...), `intervals` (where each state is stable), the "
                        "checks and the wall time")
    p.add_argument("--quiet", action="store_true", help="no progress")
    p.set_defaults(func=run)


class _Stages:
    """One progress display per stage of the atlas (rows, curves, overlay)."""

    def __init__(self, quiet: bool) -> None:
        self.quiet, self.key, self.prog = quiet, None, None

    def __call__(self, stage: str, done: int, total: int) -> None:
        key = stage.split(" at ")[0].split(":")[0]
        if key != self.key:
            self.close()
            self.key = key
            self.prog = Progress(f"atlas: {stage}" if ":" in stage else f"atlas: {key}",
                                 total, quiet=self.quiet)
        text = stage.split(" at ", 1)[1] if " at " in stage else None
        self.prog.update(done, total=total, text=text)

    def close(self) -> None:
        if self.prog is not None:
            self.prog.close()


def _boundary_records(at, verdicts=None) -> list[dict]:
    """The boundary table as records, with the overlay's verdict on each (``overlay_*``:
    grid steps into the unstable side where runs still reach the state, into the stable side
    before they first do, and whether both are within one step)."""
    out = []
    for k, r in enumerate(at.boundaries.to_dict(orient="records")):
        r["critical_multiplier"] = [r.get("critical_re"), r.get("critical_im")]
        r["parameter"] = at.parameter
        if verdicts is not None and len(verdicts) == len(at.boundaries):
            v = verdicts.iloc[k]
            r["overlay_loss_steps"] = float(v["loss_steps"])
            r["overlay_seen_steps"] = float(v["seen_steps"])
            r["overlay_next_to_another_state"] = bool(v["bistable"])
            r["overlay_agrees"] = bool(v["agrees"])
        out.append(r)
    return out


def run(args: argparse.Namespace) -> int:
    """Compute the atlas over ``--vary``, print its rows, boundaries and checks (or ``--json``),
    write ``--output`` / ``--plot`` if given. Returns 0."""
    from ..stability.atlas import atlas, check_pair, check_size, grid_values, split_range

    name, start, stop, num = split_range(args.vary)
    if args.workers is not None:
        check_workers(args.workers, "--workers")  # before any process starts
    if args.seed < 0:
        raise ValueError(f"--seed must be an integer >= 0, got {args.seed}")
    system = system_from_args(args)
    check_pair(system, "the atlas", "--n-sleighs")
    if system.model == "fixed":
        raise ValueError("--model fixed: the sleighs do not interact on fixed ground, so there "
                         "is no synchronization to map; choose consistent, as-printed or "
                         "as-printed-signfix")
    require_positive(args, "step", "width", "overlay_t_max", "t_end")
    if args.overlay_draws and args.overlay_dphi < 2:
        raise ValueError(f"--overlay-dphi must be >= 2 for an overlay, got {args.overlay_dphi}")
    check_outputs(args, (".nc", ".csv"))
    check_size(num, args.step, args.overlay_draws * args.overlay_dphi * num, args.max_tasks)
    values = grid_values(start, stop, num, name)  # only now: NUM is within the limits
    stages = _Stages(args.quiet or args.json)
    t0 = time.perf_counter()
    try:
        # atlas() checks the rest (sleighs, forcing, --vary and its values, --lyapunov-t-end,
        # the size) before it computes anything
        at = atlas(system, name, values, step=args.step, width=args.width,
                   guess_time=args.t_end, trace=not args.no_curves,
                   overlay_draws=args.overlay_draws, overlay_n_dphi=args.overlay_dphi,
                   overlay_t_max=args.overlay_t_max, lyapunov_t_end=args.lyapunov_t_end,
                   seed=args.seed, workers=args.workers,
                   progress=stages, max_tasks=args.max_tasks)
    finally:
        stages.close()
    wall = time.perf_counter() - t0
    if args.output:
        if args.output.endswith(".csv"):
            write_atomic(args.output, lambda p: at.boundaries.to_csv(p, index=False))
        else:
            at.save(args.output)
    if args.plot:
        from ..stability.plots import plot_atlas

        write_atomic(args.plot, lambda p: plot_atlas(at, p))
    checks, verdicts = _checks(at)
    if args.json:
        print(dump_json({"parameter": at.parameter, "values": [float(v) for v in at.values],
                         "model": system.model,
                         "boundaries": _boundary_records(at, verdicts),
                         "intervals": at.intervals.to_dict(orient="records"),
                         "checks": checks, "wall_time": wall,
                         "incomplete_rows": at.info.get("incomplete_rows", []),
                         "timing": {k: at.info[k] for k in ("continuation_seconds",
                                                            "curve_seconds",
                                                            "overlay_seconds", "workers")
                                    if k in at.info}}))
        return 0
    _print_summary(at, checks, wall)
    return 0


def _checks(at) -> tuple[dict, object]:
    out: dict = {}
    verdicts = None
    c = at.curves
    if c is not None and len(c):
        g = c[c["on_grid"] & c["grid_error"].notna()]
        out["curves"] = {"n": int(c["curve"].nunique()), "grid_points": len(g),
                         "max_grid_error": float(g["grid_error"].max()) if len(g) else None}
    if at.overlay is not None:
        ag = at.agreement()
        out["overlay"] = {k: ag[k] for k in ("cells_judged", "cells_disagreeing", "grid_step",
                                             "boundaries_total", "boundaries_agreeing",
                                             "losses_within_one_step",
                                             "unseen_next_to_another_state")}
        out["overlay"]["disagreements"] = ag["disagreements"][:20]
        if "examined_runs" in ag:
            out["nonperiodic"] = {k: ag[k] for k in (
                "unconverged_runs", "lyapunov_t_end", "examined_runs", "nonperiodic_runs",
                "subharmonic_periods", "nonperiodic_cells",
                "nonperiodic_cells_without_stable_orbit", "nonperiodic_cells_beside_stable_orbit",
                "nonperiodic_beside", "periodic_cells_unmapped", "periodic_unmapped")}
        verdicts = ag["boundaries"]
    return out, verdicts


def _print_summary(at, checks: dict, wall: float) -> None:
    name = at.parameter
    print(f"atlas over dphi and {name} ({len(at.values)} values, {at.system.model} set) in "
          f"{wall:.1f} s")
    iv = at.intervals
    for v in at.values:
        rows = iv[iv["value"] == v].sort_values("lo")
        parts = [f"{r.regime} [{r.lo:.4f}, {r.hi:.4f}]" for r in rows.itertuples()]
        print(f"  {name} = {v:.6g}: " + ("; ".join(parts) if parts else "no stable orbit"))
    for r in at.info.get("incomplete_rows", []):
        print(f"  {name} = {r['value']:.6g}: the continuation did not finish, the row maps only "
              f"what it covered: {r['coverage']}")
    b = at.boundaries
    print(f"{len(b)} boundaries (value, dphi, regime, kind, stable side):")
    for r in b.itertuples():
        print(f"  {r.value:.6g}  {r.dphi:.8f}  {r.regime:8s} {r.kind} (stable {r.stable_side})")
    if "curves" in checks:
        cc = checks["curves"]
        err = "-" if cc["max_grid_error"] is None else f"{cc['max_grid_error']:.1e} rad"
        print(f"{cc['n']} boundary curves; at {cc['grid_points']} grid crossings they meet the "
              f"rows' boundaries to {err}")
    if "overlay" in checks:
        o = checks["overlay"]
        print(f"overlay: {o['cells_disagreeing']} of {o['cells_judged']} judged cells disagree; "
              f"{o['losses_within_one_step']} of {o['boundaries_total']} boundaries lose their "
              f"state within one step ({o['grid_step']:.4f} rad), {o['boundaries_agreeing']} "
              f"agree both ways ({o['unseen_next_to_another_state']} not seen appearing next "
              "to another stable state)")
    if "nonperiodic" in checks:
        from ..stability.atlas import nonperiodic_text

        print(nonperiodic_text(checks["nonperiodic"]))
    sys.stdout.flush()

