"""The claims report: every claim of :mod:`.claims` on every equation set, as Markdown and
self-contained HTML.
"""

from __future__ import annotations

import base64
import html
import os
from dataclasses import dataclass, field

from . import analysis as A
from .claims import CLAIMS, FAILS, HOLDS, PARTLY, SCORE, Measurement, _fmt


@dataclass
class Report:
    """Evaluated claims: ``results[claim key][model] = Measurement``."""

    models: list[str]
    results: dict[str, dict[str, Measurement]]
    checks: dict[str, dict[str, str]] = field(default_factory=dict)
    info: dict = field(default_factory=dict)

    def verdict(self, key: str, model: str) -> str:
        return self.results[key][model].verdict

    def scores(self) -> dict[str, float]:
        return {m: sum(SCORE[self.verdict(c.key, m)] for c in CLAIMS) for m in self.models}

    def best_match(self) -> str:
        """The equation set with the most claims holding (partly counts half)."""
        s = self.scores()
        return max(self.models, key=lambda m: (s[m], -self.models.index(m)))


def evaluate(data) -> dict[str, Measurement]:
    """Every claim on one set's data."""
    return {c.key: c.evaluate(data) for c in CLAIMS}


def _equation_checks(data) -> dict[str, str]:
    s = data.sweep
    traj = data.traj
    res = max(A.periodicity_residual(traj.sel(dphi=q), data.period) for q in traj["dphi"].values)
    return {"runs ok": f"{int((s['status'] == 'ok').sum())} / {len(s)}",
            "max momentum residual (relative)": _fmt(float(s["res_momentum"].max())),
            "max power residual (relative)": _fmt(float(s["res_power"].max())),
            "max |z(t) - z(t - T)| at the end (periodicity)": _fmt(res)}


def build(datas: dict, *, config=None, wall_time: float | None = None) -> Report:
    """Evaluate every claim for every set in ``datas`` ({model: ModelData})."""
    models = list(datas)
    results = {c.key: {} for c in CLAIMS}
    for m, d in datas.items():
        for k, v in evaluate(d).items():
            results[k][m] = v
    info = {"config": getattr(config, "name", None), "wall_time": wall_time}
    if config is not None:
        info.update(n_dphi=config.n_dphi, n_draws=config.n_draws, t_end=config.t_end,
                    betas=list(config.betas), seed=config.seed)
    return Report(models, results, {m: _equation_checks(d) for m, d in datas.items()}, info)


def verdict_table(rep: Report) -> dict[str, dict[str, str]]:
    return {c.key: {m: rep.verdict(c.key, m) for m in rep.models} for c in CLAIMS}


def summary_lines(rep: Report) -> list[str]:
    s = rep.scores()
    best = rep.best_match()
    lines = [f"Score (holds = 1, partly = 1/2) over {len(CLAIMS)} claims: "
             + ", ".join(f"{m} {s[m]:g}" for m in rep.models) + ".",
             f"The paper's results are matched best by the **{best}** equations."]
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


def to_markdown(rep: Report, images: dict[str, dict[str, str]] | None = None,
                base: str = ".") -> str:
    """The report as Markdown (figures linked relative to ``base``)."""
    out = ["# sleighsync: the paper's claims, checked", ""]
    i = rep.info
    if i.get("config"):
        out.append(f"Run: {i['config']} ({i.get('n_dphi')} dphi x {i.get('n_draws')} initial "
                   f"conditions, t_end = {i.get('t_end'):g} s, beta check at "
                   f"{', '.join(f'{b:g}' for b in i.get('betas', []))}, seed {i.get('seed')})"
                   + (f", computed in {i['wall_time']:.0f} s." if i.get("wall_time") else "."))
        out.append("")
    out += ["## Summary", ""] + [f"- {x}" for x in summary_lines(rep)] + [""]
    out += ["## Verdicts", "", "| claim | " + " | ".join(rep.models) + " |",
            "|---|" + "---|" * len(rep.models)]
    for c in CLAIMS:
        out.append(f"| {_md_cell(c.claim)} | "
                   + " | ".join(rep.verdict(c.key, m) for m in rep.models) + " |")
    out += ["", "## Claims in detail", ""]
    for c in CLAIMS:
        out += [f"### {c.key}: {c.claim}", "", f"- Quantity: {c.quantity}",
                f"- Interpretation and tolerance: {c.interpretation}", "",
                "| equation set | measured | checks | verdict |", "|---|---|---|---|"]
        for m in rep.models:
            ms = rep.results[c.key][m]
            vals = "<br>".join(f"{_md_cell(k)}: {_md_cell(v)}" for k, v in ms.values.items())
            chk = "<br>".join(f"{'yes' if v else 'no'}: {_md_cell(k)}"
                              for k, v in ms.checks.items())
            out.append(f"| {m} | {vals} | {chk} | **{ms.verdict}** |")
        out.append("")
    out += ["## Checks of the equation sets", "", "| equation set | " +
            " | ".join(_md_cell(k) for k in next(iter(rep.checks.values()), {})) + " |",
            "|---|" + "---|" * len(next(iter(rep.checks.values()), {}))]
    for m, d in rep.checks.items():
        out.append(f"| {m} | " + " | ".join(d.values()) + " |")
    out.append("")
    if images:
        out += ["## Figures", ""]
        for m, figs in images.items():
            for name, path in figs.items():
                rel = os.path.relpath(path, base)
                out.append(f"![{name} ({m})]({rel})")
            out.append("")
    return "\n".join(out)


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

    h.append("<h2>Verdicts</h2><table><tr><th>claim</th>"
             + "".join(f"<th>{esc(m)}</th>" for m in rep.models) + "</tr>")
    for c in CLAIMS:
        h.append(f"<tr><td>{esc(c.claim)}</td>" + "".join(
            f"<td class='{cls(rep.verdict(c.key, m))}'>{rep.verdict(c.key, m)}</td>"
            for m in rep.models) + "</tr>")
    h.append("</table><h2>Claims in detail</h2>")
    for c in CLAIMS:
        h.append(f"<h3>{esc(c.key)}: {esc(c.claim)}</h3><p>Quantity: {esc(c.quantity)}<br>"
                 f"Interpretation and tolerance: {esc(c.interpretation)}</p><table><tr>"
                 "<th>equation set</th><th>measured</th><th>checks</th><th>verdict</th></tr>")
        for m in rep.models:
            ms = rep.results[c.key][m]
            vals = "<br>".join(f"{esc(k)}: {esc(v)}" for k, v in ms.values.items())
            chk = "<br>".join(f"{'yes' if v else 'no'}: {esc(k)}" for k, v in ms.checks.items())
            h.append(f"<tr><td>{esc(m)}</td><td>{vals}</td><td>{chk}</td>"
                     f"<td class='{cls(ms.verdict)}'><b>{ms.verdict}</b></td></tr>")
        h.append("</table>")
    h.append("<h2>Checks of the equation sets</h2><table>")
    for j, (m, d) in enumerate(rep.checks.items()):
        if j == 0:
            h.append("<tr><th>equation set</th>" + "".join(f"<th>{esc(k)}</th>" for k in d)
                     + "</tr>")
        h.append(f"<tr><td>{esc(m)}</td>" + "".join(f"<td>{esc(v)}</td>" for v in d.values())
                 + "</tr>")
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
        for m, figs in images.items():
            for name, path in figs.items():
                with open(path, "rb") as fh:
                    b64 = base64.b64encode(fh.read()).decode()
                h.append(f"<figure><img src='data:image/png;base64,{b64}' alt='{name}'>"
                         f"<figcaption>{esc(name)} ({esc(m)})</figcaption></figure>")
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
