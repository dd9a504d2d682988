"""The example sweep specs that ship with the package and ``sleighsync example``."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from sleighsync import examples
from sleighsync.cli import main
from sleighsync.sweep import SweepSpec


def test_the_examples_are_the_package_files_and_valid_specs():
    assert examples.names() == ("fig5", "sweep-small")
    for name in examples.names():
        spec = examples.load(name)
        assert spec.digest == SweepSpec.from_toml(examples.text(name)).digest
        assert examples.description(name) and "\n" not in examples.description(name)


def test_fig5_is_the_papers_figure_5_sweep():
    """20 random initial heading pairs in [0, 2 pi) times Δφ on a 1-degree grid, 1000 s each."""
    spec = examples.load("fig5")
    axes = {a.name: a for a in spec.axes}
    assert spec.n_tasks == 360 * 20 and spec.combine == "product"
    dphi = np.array(axes["dphi"].resolved())
    assert len(dphi) == 360 and dphi[0] == 0.0
    np.testing.assert_allclose(np.diff(dphi), math.pi / 180, rtol=1e-12)
    draws = axes["theta0"].draws(2)
    assert draws.shape == (20, 2) and (draws >= 0).all() and (draws < 2 * math.pi).all()
    assert spec.system.t_end == 1000.0 and spec.system.n_sleighs == 2


def test_cli_prints_the_spec_and_it_round_trips(tmp_path, capsys):
    assert main(["example", "fig5"]) == 0
    out = capsys.readouterr().out
    assert out == examples.text("fig5")
    path = tmp_path / "fig5.toml"
    path.write_text(out, encoding="utf-8")
    assert SweepSpec.load(path).digest == examples.load("fig5").digest


def test_cli_lists_the_examples_one_line_each(capsys):
    assert main(["example"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == list(examples.names())
    assert "Fig. 5" in lines[0] and "4 random heading pairs x 12" in lines[1]


@pytest.mark.parametrize("name", ["FIG5", "fig5.toml", ""])
def test_an_unknown_name_is_one_line_and_exit_2(name, capsys):
    assert main(["example", name]) == 2
    err = capsys.readouterr()
    assert err.out == "" and err.err.splitlines() == [
        f"sleighsync: error: example: unknown name {name!r}; allowed: fig5, sweep-small"]


def test_an_unknown_name_in_a_real_process_has_no_traceback():
    r = subprocess.run([sys.executable, "-m", "sleighsync", "example", "fig6"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.splitlines() == [
        "sleighsync: error: example: unknown name 'fig6'; allowed: fig5, sweep-small"]


def test_the_loader_refuses_what_is_not_a_name():
    with pytest.raises(ValueError, match="allowed: fig5, sweep-small"):
        examples.text(None)  # type: ignore[arg-type]
