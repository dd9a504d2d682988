"""``sleighsync swarm``: the study end to end (``--quick``), resumed without recomputing, its
report's sentences those of its data; a user's folder is refused untouched; bad options exit 2."""

from __future__ import annotations

import os

import pandas as pd
import pytest

from sleighsync import cli
from sleighsync.swarm.analysis import findings
from sleighsync.swarm.study import QUICK, StudyConfig, cell_spec, load_study


@pytest.mark.slow  # 48 runs until steady and a clip
def test_quick_study_end_to_end_and_resumed(tmp_path, capsys):
    out = str(tmp_path / "swarm")
    assert cli.main(["swarm", "--out", out, "--quick", "--quiet"]) == 0
    for name in ("report.md", "swarm.parquet", "swarm-fixed.png", "swarm-n6.gif", "study.json"):
        assert os.path.isfile(os.path.join(out, name)), name
    df = pd.read_parquet(os.path.join(out, "swarm.parquet"))
    assert len(df) == len(QUICK.cells()) * QUICK.starts
    assert set(df["n_sleighs"]) == set(QUICK.ns) and set(df["pattern"]) == set(QUICK.patterns)
    # the report's findings are the sentences of the stored data
    report = open(os.path.join(out, "report.md"), encoding="utf-8").read()
    again = load_study(out)
    for line in findings(again):
        assert f"- {line}" in report, line
    # run again: every cell is resumed from its store, nothing is computed
    stamps = {d: os.path.getmtime(os.path.join(out, "runs", d))
              for d in os.listdir(os.path.join(out, "runs"))}
    chunks = sorted(os.path.join(r, f) for r, _, fs in os.walk(os.path.join(out, "runs"))
                    for f in fs if f.endswith(".parquet"))
    before = {p: os.path.getmtime(p) for p in chunks}
    assert cli.main(["swarm", "--out", out, "--quick", "--quiet", "--no-clip"]) == 0
    assert {p: os.path.getmtime(p) for p in chunks} == before
    assert set(stamps) == set(os.listdir(os.path.join(out, "runs")))


def test_a_users_folder_is_refused_untouched(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("keep")
    assert cli.main(["swarm", "--out", str(out), "--quick"]) == 2
    err = capsys.readouterr().err
    assert "no sleighsync swarm study" in err and err.count("\n") == 1
    assert os.listdir(out) == ["notes.txt"] and (out / "notes.txt").read_text() == "keep"


@pytest.mark.parametrize("argv, match", [
    (["--n", "2,x"], "--n"),
    (["--n", "2,100000"], "n_sleighs"),
    (["--patterns", "spiral"], "phases"),
    (["--scales", "double"], "scales"),
    (["--starts", "0"], "starts"),
    (["--t-max", "-5"], "--t-max"),
])
def test_bad_options_exit_2_in_one_line(tmp_path, capsys, argv, match):
    assert cli.main(["swarm", "--out", str(tmp_path / "s"), *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and match in err, err


def test_cells_and_their_specs():
    cfg = StudyConfig(name="t", ns=(2, 3), patterns=("alternating", "groups:3"),
                      scales=("fixed", "per-sleigh"), starts=3, t_max=100.0)
    assert cfg.skipped() == [(2, "groups:3")]
    assert len(cfg.cells()) == 2 + 2 + 2
    spec = cell_spec(3, "groups:3", "per-sleigh", cfg)
    params = spec.system.params
    assert spec.system.n_sleighs == 3 and spec.system.steady and spec.n_tasks == 3
    assert params["M"] == pytest.approx(1.5 * cell_spec(3, "groups:3", "fixed", cfg)
                                        .system.params["M"])
    # one N starts every pattern and scaling from the same headings
    a = cell_spec(3, "alternating", "fixed", cfg).axes[0]
    assert (a.seed, a.samples) == (spec.axes[0].seed, spec.axes[0].samples)


def test_a_pattern_that_needs_more_sleighs_is_skipped_not_refused(tmp_path):
    cfg = StudyConfig(name="t", ns=(2,), patterns=("alternating", "groups:3"),
                      scales=("fixed",), starts=2, t_max=500.0)
    assert cfg.cells() == [(2, "alternating", "fixed")]
    assert cfg.skipped() == [(2, "groups:3")]


def test_resuming_with_other_options_names_them(tmp_path, capsys):
    out = str(tmp_path / "s")
    args = ["swarm", "--out", out, "--n", "2", "--patterns", "equal", "--scales", "fixed",
            "--t-max", "300", "--no-clip", "--quiet"]
    assert cli.main([*args, "--starts", "2"]) == 0
    capsys.readouterr()
    assert cli.main([*args, "--starts", "3"]) == 2
    err = capsys.readouterr().err
    assert "starts 2 -> 3" in err and err.count("\n") == 1


def test_a_study_never_writes_through_a_linked_runs_folder(tmp_path, capsys):
    out = tmp_path / "s"
    args = ["swarm", "--out", str(out), "--n", "2", "--patterns", "equal", "--scales", "fixed",
            "--starts", "1", "--t-max", "300", "--no-clip", "--quiet"]
    assert cli.main(args) == 0
    victim = tmp_path / "victim"
    victim.mkdir()
    import shutil

    shutil.rmtree(out / "runs")
    (out / "runs").symlink_to(victim)
    assert cli.main(args) == 2
    assert "never followed" in capsys.readouterr().err
    assert os.listdir(victim) == []
