"""``sleighsync reproduce --quick``: every file for all three equation sets, from one run."""

from __future__ import annotations

import os

import numpy as np
import pandas as pd
import pytest
import xarray as xr

from sleighsync import cli
from sleighsync.paper import report
from sleighsync.paper.reproduce import FIGURES, PAPER_MODELS, QUICK, load_data, suffix

pytestmark = pytest.mark.slow  # the quick reproduction (with its atlases) takes 1-2 minutes


@pytest.fixture(scope="session")
def quick_out(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("reproduce"))
    assert cli.main(["reproduce", "--out", out, "--quick", "--quiet"]) == 0
    return out


def test_every_figure_and_report_written(quick_out):
    for m in PAPER_MODELS:
        for name in FIGURES:
            for ext in ("png", "pdf"):
                path = os.path.join(quick_out, f"{name}{suffix(m)}.{ext}")
                assert os.path.getsize(path) > 1000, path
    for name in ("report.md", "report.html"):
        assert os.path.getsize(os.path.join(quick_out, name)) > 1000
    left = [f for f in os.listdir(quick_out) if f.startswith(".tmp-")]
    assert not left  # atomic writes leave no temporaries


def test_report_has_every_claim_for_every_set(quick_out):
    md = open(os.path.join(quick_out, "report.md"), encoding="utf-8").read()
    for c in report.CLAIMS:
        row = [ln for ln in md.splitlines() if ln.startswith(f"| {report._md_cell(c.claim)} |")]
        assert len(row) == 1
        cells = [x.strip() for x in row[0].strip("|").split("|")][1:]
        assert len(cells) == 3 and all(v in report.SCORE for v in cells)
    assert "matched best by the" in md
    # the Fig. 5a claim carries the continuation's eps next to the sweep's, for every set
    assert md.count("continuation: eps = pi/2 - band end") == len(PAPER_MODELS)
    html = open(os.path.join(quick_out, "report.html"), encoding="utf-8").read()
    # the five figures and the beta atlas of each set, the mass atlas of those that have one
    assert html.count("data:image/png;base64,") == (len(FIGURES) + 1) * len(PAPER_MODELS) + \
        len(QUICK.atlas_mass_models)
    assert html.count("data:image/gif;base64,") == 2 * len(PAPER_MODELS)  # animate clips
    assert "src='fig" not in html  # self-contained: no links to files


def test_data_files_replot_without_rerunning(quick_out):
    n = QUICK.n_dphi * QUICK.n_draws
    datas = {}
    for m in PAPER_MODELS:
        d = os.path.join(quick_out, "data")
        sweep = pd.read_parquet(os.path.join(d, f"sweep{suffix(m)}.parquet"))
        assert len(sweep) == n and set(sweep["model"]) == {m}
        assert {"dphi", "draw", "theta0_1", "theta0_2", "ubar_1", "thetabar_2"} <= set(sweep)
        beta = pd.read_parquet(os.path.join(d, f"beta{suffix(m)}.parquet"))
        assert sorted(beta["beta"].unique()) == sorted(QUICK.betas)
        with xr.open_dataset(os.path.join(d, f"traj{suffix(m)}.nc"), engine="h5netcdf") as ds:
            assert ds.sizes["dphi"] == 4 and ds.sizes["sleigh"] == 2
            assert {"u", "omega", "theta", "x", "y", "X", "Y"} <= set(ds.data_vars)
        branches = pd.read_parquet(os.path.join(d, f"branches{suffix(m)}.parquet"))
        bounds = pd.read_parquet(os.path.join(d, f"boundaries{suffix(m)}.parquet"))
        assert {"branch", "dphi", "stable", "max_modulus", "heading_relation"} <= set(branches)
        assert {"branch", "dphi", "width", "kind", "stable_side", "critical_re"} <= set(bounds)
        # every boundary was bisected to the configured width, between orbits of its branch
        assert len(bounds) and (bounds["width"] <= QUICK.floquet_width).all()
        datas[m] = load_data(quick_out, m)
        assert datas[m].boundaries.equals(bounds) and len(datas[m].branches) == len(branches)
    # the verdicts rebuilt from the saved files are those of the report
    rep = report.build(datas)
    md = open(os.path.join(quick_out, "report.md"), encoding="utf-8").read()
    for c in report.CLAIMS:
        row = [ln for ln in md.splitlines() if ln.startswith(f"| {report._md_cell(c.claim)} |")]
        assert row[0].endswith(" | ".join(rep.verdict(c.key, m) for m in PAPER_MODELS) + " |")


def test_bad_input_exits_2(tmp_path, capsys):
    assert cli.main(["reproduce", "--out", str(tmp_path), "--model", "fixed"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--model" in err
    assert cli.main(["reproduce", "--quick"]) == 2
    assert "--out" in capsys.readouterr().err


def test_rerun_with_one_set_leaves_only_its_files(quick_out, tmp_path):
    """A --model run into the folder of an earlier --model all run removes the other sets'
    figures and data (listed in the old manifest) instead of leaving them beside the report."""
    import json
    import shutil

    out = str(tmp_path / "again")
    shutil.copytree(quick_out, out)
    foreign = os.path.join(out, "notes.txt")
    with open(foreign, "w") as fh:
        fh.write("mine")
    assert cli.main(["reproduce", "--out", out, "--quick", "--quiet", "--model",
                     "as-printed"]) == 0
    manifest = json.load(open(os.path.join(out, "manifest.json")))
    assert manifest["models"] == ["as-printed"]
    for rel in manifest["files"]:
        assert os.path.isfile(os.path.join(out, rel)), rel
    for m in PAPER_MODELS:
        path = os.path.join(out, f"{FIGURES[0]}{suffix(m)}.png")
        assert os.path.exists(path) == (m == "as-printed"), path
    assert open(foreign).read() == "mine"  # a file no manifest listed is never touched


def test_the_report_answers_the_beta_claim_with_the_atlas(quick_out):
    """Each set's atlases are written (data and figures) and read back; the report's atlas
    sections hold, for every set, the states at the quarters that the saved atlas gives at
    each tabulated beta, and the beta claim has one atlas check per row in [0.8, 2] besides
    beta = 1, passing exactly where that row's states at the quarters equal beta = 1's."""
    from sleighsync.paper.atlases import TABLE_BETAS, has_value, quarter_states, states_text
    from sleighsync.paper.claims import claim_beta
    from sleighsync.stability.atlas import CLASSES

    md = open(os.path.join(quick_out, "report.md"), encoding="utf-8").read()
    html = open(os.path.join(quick_out, "report.html"), encoding="utf-8").read()
    assert "## The beta claim: the stability atlas over beta in [1, 2]" in md
    assert "## A second atlas: the platform mass M" in md
    assert "The beta claim: the stability atlas" in html
    for m in PAPER_MODELS:
        names = ("atlas-beta", "atlas-M") if m in QUICK.atlas_mass_models else ("atlas-beta",)
        for name in names:
            assert os.path.getsize(os.path.join(quick_out, f"{name}{suffix(m)}.png")) > 10_000
            assert os.path.exists(os.path.join(quick_out, "data", f"{name}{suffix(m)}.nc"))
            assert f"]({name}{suffix(m)}.png)" in md
        has_mass = os.path.exists(os.path.join(quick_out, f"atlas-M{suffix(m)}.png"))
        assert has_mass == (m in QUICK.atlas_mass_models)
        d = load_data(quick_out, m)
        at = d.atlas
        assert (d.atlas_mass is not None) == (m in QUICK.atlas_mass_models)
        if d.atlas_mass is not None:
            assert d.atlas_mass.parameter == "M" and np.allclose(d.atlas_mass.values, [1, 2])
        assert np.allclose(at.values, np.linspace(*QUICK.atlas_beta[:2], QUICK.atlas_beta[2]))
        section = md.split("## The beta claim", 1)[1].split(f"### {m}\n", 1)[1]
        section = section.split("\n### ", 1)[0].split("\n## ", 1)[0]
        quarters = np.array([0.0, 0.5 * np.pi, np.pi, 1.5 * np.pi])
        for b in TABLE_BETAS:
            if not has_value(at, b):
                continue
            # the map's own colours at the quarters (class_map), not the report's helper
            k = int(np.argmin(np.abs(at.values - b)))
            codes = at.class_map(quarters)[k]
            words = [" or ".join(r for r in ("opposed", "aligned", "drifting")
                                 if r in CLASSES[c].split("+")) or "none" for c in codes]
            row = "| " + f"{b:g} | " + " | ".join(words) + " |"
            assert row in section, (m, b, row)
            assert [states_text(x) for x in quarter_states(at, b)] == words
        ms = claim_beta(d)
        atlas_checks = {k: v for k, v in ms.checks.items() if k.startswith("atlas:")}
        ref = quarter_states(at, 1.0)
        expect = {f"atlas: beta = {v:g}, states at the quarters as at beta = 1":
                  quarter_states(at, float(v)) == ref
                  for v in at.values if 0.8 <= v <= 2.0 and v != 1.0}
        assert atlas_checks == expect and len(expect) == 2
