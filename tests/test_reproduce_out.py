"""``reproduce --out`` writes only into a new or empty folder or an earlier reproduction's:
a user's folder that merely has a ``report.md`` or a ``data/`` is refused, byte for byte
untouched (before, either name was taken for a reproduction and its files overwritten)."""

from __future__ import annotations

import json
import os

import pytest

from sleighsync import cli
from sleighsync.paper.reproduce import MANIFEST, claim_out


def _snapshot(root):
    out = {}
    for d, dirs, files in os.walk(root):
        for name in dirs + files:
            p = os.path.join(d, name)
            st = os.lstat(p)
            out[os.path.relpath(p, root)] = (st.st_mode, None if os.path.isdir(p) else
                                            open(p, "rb").read() if not os.path.islink(p)
                                            else os.readlink(p))
    return out


@pytest.mark.parametrize("layout", [
    {"report.md": "my own report"},
    {"data/fig5.parquet": "mine", "paper.tex": "t"},
    {MANIFEST: "not json"},
    {MANIFEST: json.dumps({"files": "x"})},
])
def test_a_users_folder_is_refused_and_left_as_it_was(tmp_path, capsys, layout):
    out = tmp_path / "p"
    for rel, text in layout.items():
        (out / rel).parent.mkdir(parents=True, exist_ok=True)
        (out / rel).write_text(text)
    before = _snapshot(out)
    assert cli.main(["reproduce", "--out", str(out), "--quick", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no sleighsync reproduction" in err and str(out) in err
    assert _snapshot(out) == before


def test_a_symlinked_manifest_is_no_marker(tmp_path):
    out = tmp_path / "p"
    out.mkdir()
    real = tmp_path / "elsewhere.json"
    real.write_text(json.dumps({"models": [], "files": []}))
    (out / MANIFEST).symlink_to(real)
    with pytest.raises(ValueError, match="no sleighsync reproduction"):
        claim_out(str(out))


def test_a_new_folder_gets_the_marker_first_and_is_taken_again(tmp_path):
    out = str(tmp_path / "new")
    claim_out(out)
    doc = json.load(open(os.path.join(out, MANIFEST)))
    assert doc == {"models": [], "config": None, "files": []}
    # an interrupted reproduction (its marker and some files) is taken over
    open(os.path.join(out, "fig3.png"), "wb").write(b"partial")
    claim_out(out)
    # an earlier reproduction's manifest stays as it was (its file list decides what a new
    # run removes)
    full = {"models": ["consistent"], "config": "quick", "files": ["fig3.png"]}
    open(os.path.join(out, MANIFEST), "w").write(json.dumps(full))
    claim_out(out)
    assert json.load(open(os.path.join(out, MANIFEST))) == full


def test_a_file_as_out_is_refused(tmp_path):
    f = tmp_path / "f"
    f.write_text("x")
    with pytest.raises(ValueError, match="is a file"):
        claim_out(str(f))


def test_the_stage_clock_tells_computing_from_waiting():
    import threading
    import time

    from sleighsync.paper.reproduce import StageClock

    clock = StageClock()
    clock.mark("busy")
    t0 = time.process_time()
    while time.process_time() - t0 < 0.2:  # 0.2 s of CPU, however long it takes
        pass
    clock.mark("waiting")
    threading.Event().wait(0.2)
    clock.close()
    (l1, w1, c1), (l2, w2, c2) = clock.rows
    assert (l1, l2) == ("busy", "waiting")
    assert c1 >= 0.19 and w1 >= c1 * 0.5  # one thread: CPU time within the wall time
    assert w2 >= 0.2 and c2 < 0.1          # waiting costs wall time, not CPU
    table = clock.table()
    assert table.splitlines()[2].startswith("| busy | ")
    assert table.splitlines()[-1].startswith(f"| total | {w1 + w2:.1f} |")
