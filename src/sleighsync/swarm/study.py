"""The swarm study: N sleighs on one platform, over N, phase patterns, platform scalings and
random initial headings, each run until steady.

Every cell (one N, one phase pattern, one scaling) is a sweep (:mod:`sleighsync.sweep`) of
``starts`` random initial-heading sets, stored in its own verified, resumable store under
``OUT/runs/``; :func:`run_study` computes the cells not yet stored and :func:`load_study` reads
them all back into one table with the collective columns (:mod:`.analysis`). A pattern that
does not exist for an N (``groups:3`` of two sleighs) is skipped and listed.
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING

from .._io import claim_folder, read_json_marker, write_atomic
from ..params import ALL_PARAMS
from ..progress import as_progress
from .patterns import SCALINGS, phase_pattern, scaled_platform

if TYPE_CHECKING:  # pandas loads when a table is made: `sleighsync --help` stays light
    import pandas as pd

MARKER = "study.json"
"""The study folder's marker and record: written first, before any run."""


def _exists(pattern: str, n: int) -> bool:
    try:
        phase_pattern(pattern, n)
    except ValueError:
        return False
    return True


@dataclass(frozen=True)
class StudyConfig:
    """What the study runs: the numbers of sleighs, the phase patterns (:mod:`.patterns`), the
    platform scalings, the random initial-heading sets per cell, the longest run [s] and the
    certificate's tolerance [m/s] of a run until steady, and the seed of the headings."""

    name: str = "full"
    ns: tuple[int, ...] = (2, 3, 4, 5, 6, 8, 12, 16, 24, 32)
    patterns: tuple[str, ...] = ("equal", "alternating", "splay", "groups:2", "groups:3",
                                 "random")
    scales: tuple[str, ...] = SCALINGS
    starts: int = 16
    t_max: float = 5000.0
    steady_tol: float = 1e-8
    seed: int = 2026

    def __post_init__(self) -> None:
        from ..limits import check_count, check_n_sleighs

        if not self.ns or not self.patterns or not self.scales:
            raise ValueError("the study needs at least one N, one pattern and one scaling")
        object.__setattr__(self, "ns", tuple(sorted({check_n_sleighs(n) for n in self.ns})))
        from ..limits import MAX_SLEIGHS

        for p in self.patterns:  # a bad pattern fails here, in one line; one that does not
            phase_pattern(p, MAX_SLEIGHS)  # exist for some N (groups:3 of two) is skipped
        if not self.cells():
            raise ValueError("no pattern exists for any of the numbers of sleighs: "
                             + "; ".join(f"{p} for N = {n}" for n, p in self.skipped()))
        for s in self.scales:
            if s not in SCALINGS:
                raise ValueError(f"`scales` must be among {', '.join(SCALINGS)}, got {s!r}")
        check_count(self.starts, "starts", 10_000)
        if not (isinstance(self.t_max, (int, float)) and 0 < self.t_max <= 1e6):
            raise ValueError(f"`t_max` must be a number of seconds in (0, 1e6], got "
                             f"{self.t_max!r}")

    def cells(self) -> list[tuple[int, str, str]]:
        """Every (N, pattern, scaling) that exists (``groups:K`` needs K <= N)."""
        return [(n, p, s) for n in self.ns for p in self.patterns for s in self.scales
                if _exists(p, n)]

    def skipped(self) -> list[tuple[int, str]]:
        """The (N, pattern) pairs a pattern does not exist for."""
        return [(n, p) for n in self.ns for p in self.patterns if not _exists(p, n)]


QUICK = StudyConfig(name="quick", ns=(2, 3, 4, 6), patterns=("equal", "alternating", "splay"),
                    scales=("fixed",), starts=4, t_max=2000.0)
"""A first look in about two minutes."""
FULL = StudyConfig()
"""The study of the swarm issue: 10 sizes, 6 patterns, 2 scalings, 16 starts each."""


def cell_name(n: int, pattern: str, scale: str) -> str:
    """The folder name of a cell's store: ``n08-groups3-per-sleigh``."""
    return f"n{n:02d}-{re.sub(r'[^a-z0-9]+', '', pattern)}-{scale}"


def cell_spec(n: int, pattern: str, scale: str, config: StudyConfig):
    """The sweep spec of one cell: ``n`` sleighs with the pattern's phases on the scaled
    platform, ``config.starts`` random initial-heading sets (seeded per N, so that every pattern
    and scaling of one N starts from the same headings), each run until steady."""
    from ..sweep import RandomAxis, SweepSpec, SystemSpec

    M, K = scaled_platform(scale, n, ALL_PARAMS["M"].default, ALL_PARAMS["K"].default)
    params = {"phi": phase_pattern(pattern, n), "M": M, "K": K}
    system = SystemSpec(n_sleighs=n, params=params, steady=True, t_max=config.t_max,
                        steady_tol=config.steady_tol)
    axis = RandomAxis("theta0", uniform=(0.0, "2*pi"), samples=config.starts,
                      seed=config.seed + n)
    return SweepSpec(system=system, axes=(axis,), combine="product", chunk_size=8)


KIND = "sleighsync swarm study"
"""The ``kind`` a study's marker says it is."""


def _is_study(out: str) -> bool:
    doc = read_json_marker(os.path.join(out, MARKER), 1 << 20)
    return isinstance(doc, dict) and doc.get("kind") == KIND


def claim_out(out: str, config: StudyConfig) -> None:
    """Make ``out`` the study's folder: a new or empty one gets the marker first; one with the
    marker of a study is taken (resumed: its stored cells are kept); anything else is refused
    with ``ValueError`` (nothing of it is touched)."""
    claim_folder(out, MARKER, _is_study, _marker(config), "sleighsync swarm study")


def _marker(config: StudyConfig) -> dict:
    """What ``out/study.json`` holds: the marker, and the config :func:`load_study` reads."""
    return {"kind": KIND, "config": asdict(config)}


def _write_marker(out: str, config: StudyConfig) -> None:
    """Record ``config`` in the study's marker (once every cell of it is stored)."""
    text = json.dumps(_marker(config), indent=1) + "\n"

    def write(tmp: str) -> None:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)

    write_atomic(os.path.join(out, MARKER), write)


def _check_resumable(out: str, config: StudyConfig) -> None:
    """Refuse to resume a study in ``out`` whose cells were run with other options than
    ``config`` (naming them): the cells' stores would refuse them one by one."""
    if not _is_study(out):
        return
    with open(os.path.join(out, MARKER), encoding="utf-8") as fh:
        old = json.load(fh).get("config", {})
    changed = [k for k in ("starts", "t_max", "steady_tol", "seed")
               if k in old and old[k] != getattr(config, k)]
    if changed and os.path.isdir(os.path.join(out, "runs")) and os.listdir(
            os.path.join(out, "runs")):
        diff = ", ".join(f"{k} {old[k]!r} -> {getattr(config, k)!r}" for k in changed)
        raise ValueError(f"--out {out!r} holds a study run with other options ({diff}): give "
                         "the same options to resume it, or another --out")


class _Cell:
    """One cell's sweep reporting into the study's bar (runs already stored count as done)."""

    def __init__(self, parent) -> None:
        self.parent = parent

    def start(self, total: int, done: int = 0) -> None:
        if done:
            self.parent.advance(done)

    def advance(self, n: int = 1, text: str | None = None) -> None:
        self.parent.advance(n)

    def note(self, text: str) -> None:
        self.parent.note(text)

    def close(self) -> None:
        pass


def run_study(out: str, config: StudyConfig = FULL, *, workers: int | None = None,
              progress: bool | Callable | None = None) -> pd.DataFrame:
    """Run every cell of ``config`` not yet stored in ``out`` (each a resumable sweep store) and
    return :func:`load_study` of ``out``. ``progress``: a bar of the runs (or a
    ``callable(done, total)``)."""
    from ..sweep import run_sweep

    if workers is not None:
        from ..limits import check_workers

        check_workers(workers, "--workers")
    _check_resumable(out, config)
    claim_out(out, config)
    runs = os.path.join(out, "runs")
    if os.path.islink(runs) or (os.path.lexists(runs) and not os.path.isdir(runs)):
        raise ValueError(f"{runs} is not the study's folder of runs (a link or a file: never "
                         "followed); move it away to resume the study")
    os.makedirs(runs, exist_ok=True)
    cells = config.cells()
    total = len(cells) * config.starts
    prog = as_progress(progress, "swarm", "runs")
    if prog is not None:
        prog.start(total, 0)
    try:
        for n, pattern, scale in cells:
            path = os.path.join(out, "runs", cell_name(n, pattern, scale))
            spec = cell_spec(n, pattern, scale, config)
            if prog is not None:
                prog.note(f"N = {n}, phases {pattern}, platform {scale}")
            # the same spec again resumes the cell's store (its finished chunks are kept)
            run_sweep(spec, path, workers=workers, progress=None if prog is None else _Cell(prog))
    finally:
        if prog is not None:
            prog.close()
    _write_marker(out, config)  # every cell of config is stored: load_study reads these
    return load_study(out)


def load_study(out: str) -> pd.DataFrame:
    """Every stored cell of the study in ``out`` as one table: the runs' summaries, their inputs
    (``n_sleighs``, ``pattern``, ``scale``, ``start``) and the collective columns."""
    from ..sweep import load_sweep

    if not _is_study(out):
        raise ValueError(f"{out!r} is no sleighsync swarm study (no {MARKER})")
    with open(os.path.join(out, MARKER), encoding="utf-8") as fh:
        config = StudyConfig(**{k: tuple(v) if isinstance(v, list) else v
                                for k, v in json.load(fh)["config"].items()})
    if os.path.islink(os.path.join(out, "runs")):
        raise ValueError(f"{out}/runs is a symbolic link: a study's runs are never followed")
    parts = []
    for n, pattern, scale in config.cells():
        path = os.path.join(out, "runs", cell_name(n, pattern, scale))
        if not os.path.isdir(path):
            continue
        df = load_sweep(path, verified_only=True)
        df.insert(0, "n_sleighs_", n)
        df.insert(1, "pattern", pattern)
        df.insert(2, "scale", scale)
        df.insert(3, "start", df["theta0_draw"].to_numpy())  # the draw: the same at every N
        parts.append(df)
    if not parts:
        raise ValueError(f"the study in {out!r} has no stored runs yet")
    import pandas as pd

    from .analysis import collective_columns

    table = pd.concat(parts, ignore_index=True)
    table["n_sleighs"] = table.pop("n_sleighs_")
    out = collective_columns(table)
    out.attrs = {"config": asdict(config),
                 "skipped": [f"{p} for N = {n}" for n, p in config.skipped()]}
    return out


def settle_stats(df: pd.DataFrame) -> pd.DataFrame:
    """Per N: runs, settled runs, and the median and longest time to the certificate."""
    import pandas as pd

    from .analysis import UNSETTLED

    settled = df[~df["state"].isin(UNSETTLED)]
    g = settled.groupby("n_sleighs")["t_reached"]
    out = pd.DataFrame({"runs": df.groupby("n_sleighs").size(),
                        "settled": settled.groupby("n_sleighs").size()}).fillna(0)
    out["median_t"] = g.median()
    out["longest_t"] = g.max()
    out["settled"] = out["settled"].astype(int)
    return out.replace({math.inf: math.nan})


__all__ = ["FULL", "QUICK", "StudyConfig", "cell_spec", "claim_out", "load_study", "run_study",
           "settle_stats"]
