"""The swarm study's files: the dataset, the figures, a clip of the largest swarm and
``report.md``, whose sentences are computed from the data (:func:`.analysis.findings`)."""

from __future__ import annotations

import os
from typing import Any

import pandas as pd

from .._io import write_atomic
from .analysis import STATES, findings, state_shares
from .study import settle_stats

INTRO = ("N Chaplygin sleighs on one spring-mounted platform, each driven by its rotor torque "
         "B sin(Omega t + phi_i) with the phases of a named pattern; every start (random "
         "initial headings) run until its steady-state certificate holds or the longest run "
         "ends. A run that did not settle is counted, never measured. States: formation (one "
         "heading cluster, no sleigh turning), opposed pairs (two clusters pi apart), clusters "
         "(another locked pattern), drifting (some sleighs turn).")


def _md_table(df: pd.DataFrame, fmt: str = "{:.2f}") -> list[str]:
    cols = [str(c) for c in df.columns]
    idx = df.index.names if isinstance(df.index, pd.MultiIndex) else [df.index.name or ""]
    out = ["| " + " | ".join([*map(str, idx), *cols]) + " |",
           "|" + "---|" * (len(idx) + len(cols))]
    for key, row in df.iterrows():
        key = key if isinstance(key, tuple) else (key,)
        cells = [fmt.format(v) if isinstance(v, float) else str(v) for v in row.values]
        out.append("| " + " | ".join([*map(str, key), *cells]) + " |")
    return out


def write_dataset(df: pd.DataFrame, out: str) -> str:
    """``out/swarm.parquet``: one row per run, its inputs, summary and collective columns."""
    path = os.path.join(out, "swarm.parquet")
    table = df.copy()
    table.attrs = {}

    def write(tmp: str) -> None:
        table.to_parquet(tmp, index=False)

    write_atomic(path, write)
    return path


def write_figures(df: pd.DataFrame, out: str) -> list[str]:
    """One page per scaling (``swarm-<scale>.png``): R1, R2, formation efficiency, clusters."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .figures import study_figure

    paths = []
    for scale in sorted(df["scale"].unique()):
        fig = study_figure(df, scale=scale)
        path = os.path.join(out, f"swarm-{scale}.png")
        write_atomic(path, lambda tmp, f=fig: f.savefig(tmp, format="png", dpi=110))
        plt.close(fig)
        paths.append(path)
    return paths


def write_clip(df: pd.DataFrame, out: str, seconds: float = 20.0) -> str | None:
    """A clip (gif) of the largest swarm of the study: a settled run of it where there is one
    (else its first), the last ``seconds`` before the run's end (its state, not its transient);
    None when the study has no run."""
    from ..animate import render_clip
    from ..params import ALL_PARAMS, build_system
    from .patterns import phase_pattern, scaled_platform

    if df.empty:
        return None
    n = int(df["n_sleighs"].max())
    rows = df[df["n_sleighs"] == n]
    settled = rows[rows["state"].isin(("formation", "opposed pairs", "clusters"))]
    row = (settled if len(settled) else rows).iloc[0]
    M, K = scaled_platform(row["scale"], n, ALL_PARAMS["M"].default, ALL_PARAMS["K"].default)
    theta0 = [float(row[f"theta0_{i}"]) for i in range(1, n + 1)] \
        if all(f"theta0_{i}" in row for i in range(1, n + 1)) else None
    kw: dict[str, Any] = {"theta0": theta0} if theta0 is not None and \
        all(pd.notna(theta0)) else {}
    system = build_system(n_sleighs=n, phi=phase_pattern(row["pattern"], n), M=M, K=K, **kw)
    path = os.path.join(out, f"swarm-n{n}.gif")
    t_end = float(row["t_reached"]) if pd.notna(row.get("t_reached")) else 100.0
    render_clip(system, path, t_end=t_end, t0=max(0.0, t_end - seconds), fps=10.0,
                size=(640, 400))
    return path


def write_report(df: pd.DataFrame, out: str, images: list[str], clip: str | None,
                 wall: float | None = None) -> str:
    """``out/report.md``: the findings (sentences computed from ``df``), the state shares per
    pattern, scaling and N, the settling times, the figures and the clip."""
    cfg = df.attrs.get("config", {})
    lines = ["# A swarm of sleighs on one platform", "", INTRO, ""]
    if cfg:
        lines += [f"Study `{cfg.get('name')}`: N = {', '.join(map(str, cfg.get('ns', [])))}; "
                  f"phases {', '.join(cfg.get('patterns', []))}; platform "
                  f"{', '.join(cfg.get('scales', []))}; {cfg.get('starts')} starts each, "
                  f"until steady (certificate within {cfg.get('steady_tol'):g} m/s) or "
                  f"{cfg.get('t_max'):g} s" + (f"; computed in {wall:.0f} s." if wall else "."),
                  ""]
    if df.attrs.get("skipped"):
        lines += ["Not run (the pattern does not exist for that N): "
                  + "; ".join(df.attrs["skipped"]) + ".", ""]
    lines += ["## Findings", ""] + [f"- {s}" for s in findings(df)] + [""]
    shares = state_shares(df, ["pattern", "scale", "n_sleighs"])
    shares = shares[[s for s in STATES if shares[s].any()]]
    lines += ["## States", "", "**Table 1.** Share of the starts of each cell that end in each "
              "state.", ""] + _md_table(shares) + [""]
    lines += ["## Time to settle", "", "**Table 2.** Per N, over every pattern and scaling: "
              "runs, settled runs, and the median and longest time to the certificate [s].",
              ""] + _md_table(settle_stats(df), "{:.0f}") + [""]
    if images or clip:
        lines += ["## Figures", ""]
        for k, path in enumerate(images, start=1):
            scale = os.path.basename(path)[len("swarm-"):-len(".png")]
            lines += [f"![{os.path.basename(path)}]({os.path.basename(path)})", "",
                      f"**Figure {k}.** Platform {scale}: the heading order parameters R1 and "
                      "R2 and the formation efficiency against N (median over the settled "
                      "starts, the band from the smallest to the largest), and the share of "
                      "starts ending in each number of clusters.", ""]
        if clip:
            lines += [f"![the largest swarm]({os.path.basename(clip)})", "",
                      f"**Figure {len(images) + 1}.** The largest swarm of the study (a settled "
                      "run where there is one), the last 20 s before the run's end.", ""]
    path = os.path.join(out, "report.md")
    text = "\n".join(lines)

    def write(tmp: str) -> None:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)

    write_atomic(path, write)
    return path
