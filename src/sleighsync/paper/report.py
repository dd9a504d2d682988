"""The claims report: every claim of :mod:`.claims` on every equation set, as Markdown and
self-contained HTML.
"""

from __future__ import annotations

import base64
import copy
import html
import os
from dataclasses import dataclass, field

import numpy as np

from ..defaults import DEFAULT_ATOL, DEFAULT_RTOL
from ..engine.ensemble import QUALITY_FACTORS
from . import analysis as A
from .atlases import report_sections
from .claims import CLAIMS, FAILS, HOLDS, PARTLY, SCORE, Measurement, _fmt


@dataclass
class Report:
    """Evaluated claims: ``results[claim key][model] = Measurement`` on the converged data (the
    sweep run until steady, where it was computed), ``fixed[claim key][model]`` on the paper's
    fixed-length protocol (only where the steady sweep exists), ``convergence[model]``: how
    the two sweeps differ; ``atlases``: the stability atlases' sections
    (:func:`sleighsync.paper.atlases.report_sections`)."""

    models: list[str]
    results: dict[str, dict[str, Measurement]]
    checks: dict[str, dict[str, str]] = field(default_factory=dict)
    info: dict = field(default_factory=dict)
    fixed: dict[str, dict[str, Measurement]] = field(default_factory=dict)
    convergence: dict[str, dict[str, str]] = field(default_factory=dict)
    atlases: list[dict] = field(default_factory=list)

    def verdict(self, key: str, model: str) -> str:
        """The verdict of claim ``key`` on the equation set ``model`` (from ``results``)."""
        return self.results[key][model].verdict

    def fixed_verdict(self, key: str, model: str) -> str | None:
        """The verdict under the fixed protocol when it differs from the converged one."""
        f = self.fixed.get(key, {}).get(model)
        v = None if f is None else f.verdict
        return v if v is not None and v != self.verdict(key, model) else None

    def verdict_text(self, key: str, model: str) -> str:
        """The verdict, the reading it needs (if any) and the fixed protocol's if different."""
        ms = self.results[key][model]
        text = ms.verdict
        if ms.reading is not None:
            text += f" (reading: {ms.reading})"
        fv = self.fixed_verdict(key, model)
        if fv is not None:
            text += f"; {self.info.get('t_end', 0):g} s protocol: {fv}"
        return text

    def scores(self) -> dict[str, float]:
        """The score of each equation set: the sum over the claims of holds = 1, partly = 1/2, does
        not hold = 0."""
        return {m: sum(SCORE[self.verdict(c.key, m)] for c in CLAIMS) for m in self.models}

    def best_match(self) -> str:
        """The equation set with the most claims holding (partly counts half)."""
        s = self.scores()
        return max(self.models, key=lambda m: (s[m], -self.models.index(m)))


def evaluate(data) -> dict[str, Measurement]:
    """Every claim on one set's data."""
    return {c.key: c.evaluate(data) for c in CLAIMS}


def converged_view(data):
    """The set's data with the sweep replaced by the converged rows of its run-until-steady
    sweep (``None`` when that was not computed)."""
    st = getattr(data, "sweep_steady", None)
    if st is None:
        return None
    view = copy.copy(data)
    view.sweep = st[st["converged"].astype(bool)].reset_index(drop=True)
    return view


def convergence_lines(data, t_end: float) -> dict[str, str]:
    """How far the fixed protocol's rows were from steady: counts and sizes, from data."""
    f, s = data.sweep, getattr(data, "sweep_steady", None)
    if s is None or "converged" not in f:
        return {}
    moved = np.maximum(np.abs(f["ubar_1"] - s["ubar_1"]), np.abs(f["ubar_2"] - s["ubar_2"]))
    unconv = ~f["converged"].astype(bool)
    sc = s["converged"].astype(bool)
    meta = getattr(data, "meta", {}) or {}
    out = {f"rows not converged at {t_end:g} s (certificate > tol)":
           f"{int(unconv.sum())} of {len(f)} ({100 * unconv.mean():.1f} %)",
           "of those, moved by more than 1e-8 m/s when run until steady":
           f"{int((moved[unconv] > 1e-8).sum())}",
           "largest / median |ubar change| of the unconverged rows":
           (f"{_fmt(float(moved[unconv].max()))} / {_fmt(float(np.median(moved[unconv])))} m/s"
            if unconv.any() else "n/a"),
           f"converged rows at {t_end:g} s that moved by more than 1e-8 m/s":
           f"{int((moved[~unconv & sc] > 1e-8).sum())}",
           "run until steady: converged / flagged (t_max reached or no decay)":
           f"{int(sc.sum())} / {int((~sc).sum())}",
           "run until steady: largest residual among converged rows":
           f"{_fmt(float(s['steady_residual'][sc].max()))} m/s" if sc.any() else "n/a",
           "run until steady: median / longest run":
           f"{_fmt(float(s['t_reached'].median()))} / {_fmt(float(s['t_reached'].max()))} s"}
    if "sweep_seconds" in meta:
        out["wall time: fixed sweep / run until steady"] = (
            f"{meta['sweep_seconds']:.1f} / {meta['steady_sweep_seconds']:.1f} s")
    return out


BALANCE_LIMIT = QUALITY_FACTORS["momentum"] * max(DEFAULT_RTOL, DEFAULT_ATOL)
"""A set keeps the balance laws when its largest relative momentum and power residuals on the
sweep are within this (the engine's quality threshold at the default tolerances)."""


def balance(data) -> tuple[float, float]:
    """The largest relative momentum and power residuals of a set's sweep."""
    s = data.sweep
    return float(s["res_momentum"].max()), float(s["res_power"].max())


def _equation_checks(data) -> dict[str, str]:
    s = data.sweep
    traj = data.traj
    res = max(A.periodicity_residual(traj.sel(dphi=q), data.period) for q in traj["dphi"].values)
    mom, pw = balance(data)
    return {"runs ok": f"{int((s['status'] == 'ok').sum())} / {len(s)}",
            "max momentum residual (relative)": _fmt(mom),
            "max power residual (relative)": _fmt(pw),
            "balance laws": "kept" if max(mom, pw) <= BALANCE_LIMIT else "broken",
            "max |z(t) - z(t - T)| at the end (periodicity)": _fmt(res)}


def build(datas: dict, *, config=None, wall_time: float | None = None) -> Report:
    """Evaluate every claim for every set in ``datas`` ({model: ModelData})."""
    models = list(datas)
    results = {c.key: {} for c in CLAIMS}
    fixed = {c.key: {} for c in CLAIMS}
    for m, d in datas.items():
        view = converged_view(d)
        for k, v in evaluate(d if view is None else view).items():
            results[k][m] = v
        if view is not None:
            for k, v in evaluate(d).items():
                fixed[k][m] = v
    info = {"config": getattr(config, "name", None), "wall_time": wall_time}
    t_end = getattr(config, "t_end", 1000.0)
    if config is not None:
        info.update(n_dphi=config.n_dphi, n_draws=config.n_draws, t_end=config.t_end,
                    betas=list(config.betas), seed=config.seed,
                    atlas_beta=getattr(config, "atlas_beta", None),
                    atlas_mass=getattr(config, "atlas_mass", None))
    conv = {m: convergence_lines(d, t_end) for m, d in datas.items()}
    return Report(models, results, {m: _equation_checks(d) for m, d in datas.items()}, info,
                  fixed, {m: c for m, c in conv.items() if c}, report_sections(datas))


def verdict_table(rep: Report) -> dict[str, dict[str, str]]:
    """The verdicts as ``{claim key: {model: verdict}}``, claims in the order of ``CLAIMS``."""
    return {c.key: {m: rep.verdict(c.key, m) for m in rep.models} for c in CLAIMS}


def kept_balance(rep: Report, model: str) -> bool | None:
    """Whether ``model``'s runs kept the balance laws (None where the report has no checks)."""
    c = rep.checks.get(model, {})
    return None if "balance laws" not in c else c["balance laws"] == "kept"


def summary_lines(rep: Report) -> list[str]:
    """The report's summary (Markdown lines): each equation set's score, the set that matches the
    paper best, qualified by whether its runs keep the balance laws (momentum and power), and
    with the consistent equations which claims hold, partly hold and do not hold."""
    s = rep.scores()
    best = rep.best_match()
    headline = f"The paper's results are matched best by the **{best}** equations"
    if kept_balance(rep, best) is False:
        c = rep.checks[best]
        headline += (f", whose runs break the balance laws (relative residuals up to "
                     f"{c['max momentum residual (relative)']} in momentum and "
                     f"{c['max power residual (relative)']} in power, against a limit of "
                     f"{BALANCE_LIMIT:.0e}): a match of behaviour, not of mechanics")
        kept = [m for m in rep.models if kept_balance(rep, m)]
        if kept:
            top = max(kept, key=lambda m: (s[m], -rep.models.index(m)))
            headline += (f". Of the sets that keep them, the **{top}** equations match best "
                         f"(score {s[top]:g} of {len(CLAIMS)})")
    elif kept_balance(rep, best):
        headline += ", whose runs keep the balance laws"
    lines = [f"Score (holds = 1, partly = 1/2) over {len(CLAIMS)} claims: "
             + ", ".join(f"{m} {s[m]:g}" for m in rep.models) + ".", headline + "."]
    if "consistent" in rep.models:
        keep = [c.key for c in CLAIMS if rep.verdict(c.key, "consistent") == HOLDS]
        part = [c.key for c in CLAIMS if rep.verdict(c.key, "consistent") == PARTLY]
        lose = [c.key for c in CLAIMS if rep.verdict(c.key, "consistent") == FAILS]
        lines.append("With the consistent equations: holds: " + (", ".join(keep) or "none")
                     + "; partly: " + (", ".join(part) or "none") + "; does not hold: "
                     + (", ".join(lose) or "none") + ".")
    return lines


def _md_cell(s: str) -> str:
    return s.replace("|", "\\|").replace("\n", " ")


VERDICT_NOTE = ("Verdicts are computed on the converged rows of the sweep run until steady "
                "(each run's certificate within 1e-8 m/s); where the paper's fixed {t:g} s "
                "protocol gives another verdict, or a claim needs a convention the paper does "
                "not fix (a reading), it is listed here.")
CONVERGENCE_NOTE = ("Every row carries a steady-state certificate (how far its window averages "
                    "still are from their limits, docs/stability.md). The sweep was run twice: "
                    "with the paper's fixed length, and each run until its certificate is "
                    "within 1e-8 m/s (or the longest run is reached, then flagged).")


def _verdict_notes(rep: Report, key: str, model: str, sep: str = "<br>") -> str:
    ms = rep.results[key][model]
    out = ""
    if ms.reading is not None:
        out += f"{sep}reading: {ms.reading}"
        for r, v in ms.reading_verdicts().items():
            if r != ms.reading:
                out += f"{sep}other reading ({r}): {v}"
    fv = rep.fixed_verdict(key, model)
    if fv is not None:
        out += f"{sep}{rep.info.get('t_end', 1000.0):g} s protocol: {fv}"
    return out


def to_markdown(rep: Report, images: dict[str, dict[str, str]] | None = None,
                base: str = ".") -> str:
    """The report as Markdown (figures linked relative to ``base``)."""
    out = ["# sleighsync: the paper's claims, checked", ""]
    i = rep.info
    if i.get("config"):
        out.append(f"Run: {i['config']} ({i.get('n_dphi')} dphi x {i.get('n_draws')} initial "
                   f"conditions, t_end = {i.get('t_end'):g} s, beta check at "
                   f"{', '.join(f'{b:g}' for b in i.get('betas', []))}, seed {i.get('seed')}"
                   + _atlas_run_text(i) + ")"
                   + (f", computed in {i['wall_time']:.0f} s." if i.get("wall_time") else "."))
        out.append("")
    out += ["## Summary", ""] + [f"- {x}" for x in summary_lines(rep)] + [""]
    out += [f"**Table 1.** {TABLE1}", "",
            "| claim | " + " | ".join(rep.models) + " |", "|---|" + "---|" * len(rep.models)]
    for c in CLAIMS:
        out.append(f"| {_md_cell(c.claim)} | "
                   + " | ".join(rep.verdict(c.key, m) for m in rep.models) + " |")
    out += ["", f"**Table 2.** {TABLE2_TEXT.format(limit=BALANCE_LIMIT)}", "", "| equation set | " +
            " | ".join(_md_cell(k) for k in next(iter(rep.checks.values()), {})) + " |",
            "|---|" + "---|" * len(next(iter(rep.checks.values()), {}))]
    for m, d in rep.checks.items():
        out.append(f"| {m} | " + " | ".join(d.values()) + " |")
    notes = [(c, m) for c in CLAIMS for m in rep.models
             if rep.results[c.key][m].reading is not None or rep.fixed_verdict(c.key, m)]
    out += ["", "## Verdicts: readings and the paper's protocol", "",
            VERDICT_NOTE.format(t=i.get("t_end", 1000.0))]
    if notes:
        out.append("")
        out += [f"- {c.key}, {m}: {rep.verdict_text(c.key, m)}" for c, m in notes]
    if rep.convergence:
        out += ["", "## Convergence: the paper's protocol against run-until-steady", "",
                CONVERGENCE_NOTE, "", "| | " + " | ".join(rep.convergence) + " |",
                "|---|" + "---|" * len(rep.convergence)]
        keys = list(next(iter(rep.convergence.values())))
        for k in keys:
            out.append(f"| {_md_cell(k)} | " + " | ".join(
                _md_cell(rep.convergence[m].get(k, "")) for m in rep.convergence) + " |")
    out += _atlas_markdown(rep, images, base)
    out += ["", "## Claims in detail", ""]
    for c in CLAIMS:
        out += [f"### {c.key}: {c.claim}", "", f"- Quantity: {c.quantity}",
                f"- Interpretation and tolerance: {c.interpretation}", "",
                "| equation set | measured | checks | verdict |", "|---|---|---|---|"]
        for m in rep.models:
            ms = rep.results[c.key][m]
            vals = "; ".join(f"{_md_cell(k)}: {_md_cell(v)}" for k, v in ms.values.items())
            chk = "; ".join(f"{'yes' if v else 'no'}: {_md_cell(k)}"
                            for k, v in ms.checks.items())
            notes = _verdict_notes(rep, c.key, m, sep="; ")
            out.append(f"| {m} | {vals} | {chk} | **{ms.verdict}**{notes} |")
        out.append("")
    if images:
        out += ["## Figures", ""]
        for k, (m, name, path) in enumerate(_figures(images), start=1):
            out += [f"![{name} ({m})]({os.path.relpath(path, base)})", "",
                    f"**Figure {k}.** {figure_caption(name, m)}", ""]
    return "\n".join(out)


ATLAS_IMAGES = ("atlas-beta", "atlas-M")

TABLE1 = ("The paper's claims, each judged on each equation set from the data of this run "
          "(holds, partly, does not hold); the readings and the fixed-protocol verdicts that "
          "differ follow the tables.")
TABLE2_TEXT = ("Checks of the equation sets on the Fig. 5 sweep: runs that ended normally, the "
          "largest relative residuals of the momentum and power balances (kept when both are "
          "within {limit:.0e}) and how periodic the trajectories are at the end.")

def figure_caption(name: str, model: str) -> str:
    """The caption of figure ``name`` (a file name such as ``fig5``) of equation set ``model``:
    the first paragraph of its figure module's docstring, so the caption says what the module
    draws."""
    import importlib

    key = next((k for k in ("fig3", "fig4", "fig5", "fig6", "fig7") if name.startswith(k)), None)
    if key is None:
        return f"{name}. Equations: {model}."
    doc = importlib.import_module(f".figures.{key}", __package__).__doc__ or ""
    text = " ".join(doc.strip().split("\n\n")[0].split())
    return f"{text} Equations: {model}."


def _figures(images: dict[str, dict[str, str]]) -> list[tuple[str, str, str]]:
    """``(model, name, path)`` of every figure shown in the Figures section, in order."""
    return [(m, name, path) for m, figs in images.items() for name, path in figs.items()
            if name not in ATLAS_IMAGES]  # the atlases are shown in their own sections


def _atlas_run_text(info: dict) -> str:
    parts = []
    for key, name, extra in (("atlas_beta", "beta", ""), ("atlas_mass", "M", " at Omega = 1")):
        r = info.get(key)
        if r is not None:
            parts.append(f"{name} = {r[0]:g}..{r[1]:g} ({r[2]} values){extra}")
    return ("; stability atlases over " + " and ".join(parts)) if parts else ""


def _table_md(rows: list[dict[str, str]]) -> list[str]:
    if not rows:
        return ["(no rows)"]
    keys = list(rows[0])
    return (["| " + " | ".join(_md_cell(k) for k in keys) + " |", "|" + "---|" * len(keys)]
            + ["| " + " | ".join(_md_cell(str(r.get(k, ""))) for k in keys) + " |"
               for r in rows])


def _atlas_markdown(rep: Report, images: dict[str, dict[str, str]] | None,
                    base: str) -> list[str]:
    out: list[str] = []
    for sec in rep.atlases:
        out += ["", f"## {sec['title']}", "", sec["intro"]]
        for m, block in sec["blocks"].items():
            out += ["", f"### {m}", ""]
            path = (images or {}).get(m, {}).get(sec["image"])
            if path:
                out += [f"![{sec['image']} ({m})]({os.path.relpath(path, base)})", ""]
            for caption, rows in block["tables"]:
                out += [f"{caption}:", ""] + _table_md(rows) + [""]
            out += [f"- {x}" for x in block["lines"]]
    return out


def _table_html(rows: list[dict[str, str]]) -> str:
    esc = html.escape
    if not rows:
        return "<p>(no rows)</p>"
    keys = list(rows[0])
    return ("<table><tr>" + "".join(f"<th>{esc(k)}</th>" for k in keys) + "</tr>"
            + "".join("<tr>" + "".join(f"<td>{esc(str(r.get(k, '')))}</td>" for k in keys)
                      + "</tr>" for r in rows) + "</table>")


def _atlas_html(rep: Report, images: dict[str, dict[str, str]] | None) -> list[str]:
    esc = html.escape
    h: list[str] = []
    for sec in rep.atlases:
        h.append(f"<h2>{esc(sec['title'])}</h2><p>{esc(sec['intro'])}</p>")
        for m, block in sec["blocks"].items():
            h.append(f"<h3>{esc(m)}</h3>")
            path = (images or {}).get(m, {}).get(sec["image"])
            if path:
                with open(path, "rb") as fh:
                    b64 = base64.b64encode(fh.read()).decode()
                h.append(f"<figure><img src='data:image/png;base64,{b64}' "
                         f"alt='{esc(sec['image'])} ({esc(m)})'></figure>")
            for caption, rows in block["tables"]:
                h.append(f"<p>{esc(caption)}:</p>" + _table_html(rows))
            h.append("<ul>" + "".join(f"<li>{esc(x)}</li>" for x in block["lines"]) + "</ul>")
    return h


def to_html(rep: Report, images: dict[str, dict[str, str]] | None = None,
            clips: dict[str, str] | None = None) -> str:
    """Self-contained HTML: the Markdown content as tables, PNGs embedded as base64."""
    esc = html.escape
    h = [("<!doctype html><html><head><meta charset='utf-8'><title>sleighsync claims report"
         "</title><style>body{font-family:sans-serif;max-width:1200px;margin:auto;padding:1em}"
         "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;padding:4px "
         "6px;vertical-align:top;font-size:90%}.holds{background:#d9f2d9}.partly{background:"
         "#fff3c4}.does{background:#f7d4d4}img{max-width:100%}</style></head><body>"),
         "<h1>sleighsync: the paper's claims, checked</h1>", "<h2>Summary</h2><ul>"]
    h += [f"<li>{esc(x).replace('**', '')}</li>" for x in summary_lines(rep)] + ["</ul>"]

    def cls(v: str) -> str:
        return v.split()[0]

    h.append(f"<table><caption><b>Table 1.</b> {esc(TABLE1)}</caption><tr><th>claim</th>"
             + "".join(f"<th>{esc(m)}</th>" for m in rep.models) + "</tr>")
    for c in CLAIMS:
        h.append(f"<tr><td>{esc(c.claim)}</td>" + "".join(
            f"<td class='{cls(rep.verdict(c.key, m))}'>{rep.verdict(c.key, m)}</td>"
            for m in rep.models) + "</tr>")
    h.append("</table>")
    h.append(f"<table><caption><b>Table 2.</b> "
             f"{esc(TABLE2_TEXT.format(limit=BALANCE_LIMIT))}</caption>")
    for j, (m, d) in enumerate(rep.checks.items()):
        if j == 0:
            h.append("<tr><th>equation set</th>" + "".join(f"<th>{esc(k)}</th>" for k in d)
                     + "</tr>")
        h.append(f"<tr><td>{esc(m)}</td>" + "".join(f"<td>{esc(v)}</td>" for v in d.values())
                 + "</tr>")
    h.append("</table>")
    h.append("<h2>Verdicts: readings and the paper's protocol</h2>"
             f"<p>{esc(VERDICT_NOTE.format(t=rep.info.get('t_end', 1000.0)))}</p><ul>")
    h += [f"<li>{esc(c.key)}, {esc(m)}: {esc(rep.verdict_text(c.key, m))}</li>"
          for c in CLAIMS for m in rep.models
          if rep.results[c.key][m].reading is not None or rep.fixed_verdict(c.key, m)]
    h.append("</ul>")
    if rep.convergence:
        h.append("<h2>Convergence: the paper's protocol against run-until-steady</h2>"
                 f"<p>{esc(CONVERGENCE_NOTE)}</p><table><tr><th></th>"
                 + "".join(f"<th>{esc(m)}</th>" for m in rep.convergence) + "</tr>")
        for k in next(iter(rep.convergence.values())):
            h.append(f"<tr><td>{esc(k)}</td>" + "".join(
                f"<td>{esc(rep.convergence[m].get(k, ''))}</td>" for m in rep.convergence)
                + "</tr>")
        h.append("</table>")
    h += _atlas_html(rep, images)
    h.append("<h2>Claims in detail</h2>")
    for c in CLAIMS:
        h.append(f"<h3>{esc(c.key)}: {esc(c.claim)}</h3><p>Quantity: {esc(c.quantity)}<br>"
                 f"Interpretation and tolerance: {esc(c.interpretation)}</p><table><tr>"
                 "<th>equation set</th><th>measured</th><th>checks</th><th>verdict</th></tr>")
        for m in rep.models:
            ms = rep.results[c.key][m]
            vals = "<br>".join(f"{esc(k)}: {esc(v)}" for k, v in ms.values.items())
            chk = "<br>".join(f"{'yes' if v else 'no'}: {esc(k)}" for k, v in ms.checks.items())
            notes = esc(_verdict_notes(rep, c.key, m, sep="\n")).replace("\n", "<br>")
            h.append(f"<tr><td>{esc(m)}</td><td>{vals}</td><td>{chk}</td>"
                     f"<td class='{cls(ms.verdict)}'><b>{ms.verdict}</b>{notes}</td></tr>")
        h.append("</table>")
    if clips:
        h.append("<h2>Animations</h2>")
        for label, path in clips.items():
            with open(path, "rb") as fh:
                b64 = base64.b64encode(fh.read()).decode()
            h.append(f"<figure><img src='data:image/gif;base64,{b64}' alt='{esc(label)}'>"
                     f"<figcaption>{esc(label)}</figcaption></figure>")
    if images:
        h.append("<h2>Figures</h2>")
        for k, (m, name, path) in enumerate(_figures(images), start=1):
            with open(path, "rb") as fh:
                b64 = base64.b64encode(fh.read()).decode()
            h.append(f"<figure><img src='data:image/png;base64,{b64}' alt='{name} ({esc(m)})'>"
                     f"<figcaption><b>Figure {k}.</b> {esc(figure_caption(name, m))}"
                     "</figcaption></figure>")
    h.append("</body></html>")
    return "\n".join(h)


def write(rep: Report, out: str, images: dict[str, dict[str, str]] | None = None,
          clips: dict[str, str] | None = None) -> list[str]:
    """Write ``out/report.md`` and ``out/report.html``; returns their paths."""
    from .._io import write_atomic  # the project's one atomic writer

    md = os.path.join(out, "report.md")
    ht = os.path.join(out, "report.html")
    text_md = to_markdown(rep, images, base=out)
    text_ht = to_html(rep, images, clips)

    def put(text: str):
        def w(p: str) -> None:
            with open(p, "w", encoding="utf-8") as fh:
                fh.write(text)
        return w

    write_atomic(md, put(text_md))
    write_atomic(ht, put(text_ht))
    return [md, ht]
