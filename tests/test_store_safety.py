"""Nothing of the user's is ever lost (issue #29): a store is recognised by its marker, never
assumed; it knows its versions and its parts; its readers cannot be made to hang or blow up;
every failure is one line naming the file and what was kept.

Each test makes the fault with real files (FIFOs, symlinks, sparse files, edited manifests) and
checks what the user sees (exit code, the one line) and what is left on disk (a full snapshot of
the folder: names, types, bytes, symlink targets, modes).
"""

from __future__ import annotations

import errno
import json
import os
import random
import shutil
import stat
import threading
import time
import tracemalloc

import pandas as pd
import pytest
import store_case
from store_case import assert_equals_reference, chunk

import sleighsync.sweep.chunks as chunks_mod
import sleighsync.sweep.store as store_mod
from sleighsync import load_sweep
from sleighsync.cli import main
from sleighsync.sweep import StoreError, run_sweep

# the fixtures of the small sweep this file damages (tests/store_case.py)
spec_path, reference, store = store_case.spec_path, store_case.reference, store_case.store


MARKER = ".sleighsync-store"  # a store's own marker (sleighsync.sweep.manifest.MARKER)


def one_line(args, capsys, rc=2) -> str:
    got = main(args)
    err = capsys.readouterr().err
    assert got == rc, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err


def snapshot(root) -> dict[str, tuple]:
    """Every entry under ``root``, never following a link: type, mode, bytes or link target."""
    out: dict[str, tuple] = {}

    def walk(path: str, rel: str) -> None:
        st = os.lstat(path)
        mode = stat.S_IMODE(st.st_mode)
        if stat.S_ISLNK(st.st_mode):
            out[rel] = ("link", mode, os.readlink(path))
        elif stat.S_ISDIR(st.st_mode):
            out[rel] = ("dir", mode)
            if st.st_mode & stat.S_IRUSR and st.st_mode & stat.S_IXUSR:
                for name in sorted(os.listdir(path)):
                    walk(os.path.join(path, name), f"{rel}/{name}")
        elif stat.S_ISREG(st.st_mode):
            if st.st_mode & stat.S_IRUSR:
                with open(path, "rb") as fh:
                    out[rel] = ("file", mode, fh.read())
            else:
                out[rel] = ("file", mode, st.st_size)
        else:
            out[rel] = ("other", mode, stat.S_IFMT(st.st_mode))

    walk(os.fspath(root), ".")
    return out


# ------------------------------------------------------------------ 1: a folder that is not a store
@pytest.mark.parametrize("force", [True, False])
def test_a_users_folder_is_refused_and_left_byte_for_byte(tmp_path, spec_path, force, capsys):
    p = tmp_path / "p"
    (p / "results").mkdir(parents=True)
    (p / "results" / "fig1.csv").write_text("d\n")
    (p / "paper.tex").write_text("t\n")
    before = snapshot(p)
    err = one_line(["sweep", spec_path, "--out", str(p), "--quiet",
                    *(["--force"] if force else [])], capsys)
    assert f"{p} is not a sweep store" in err and "paper.tex" in err and "results/" in err
    assert snapshot(p) == before  # no .lock, no marker, nothing renamed or deleted


def test_force_on_a_store_deletes_only_what_the_store_wrote(store, spec_path, reference, capsys):
    notes = os.path.join(store, "results", "notes.txt")
    renamed = os.path.join(store, "results", ".unexplained-fig1.csv")  # as 0.1.0 set it aside
    for path in (notes, renamed):
        with open(path, "w") as fh:
            fh.write("mine\n")
    assert main(["sweep", spec_path, "--out", store, "--force", "--quiet"]) == 0
    for path in (notes, renamed):
        with open(path) as fh:
            assert fh.read() == "mine\n"  # not ours: reported, never moved or deleted
    df = load_sweep(store)
    assert any("notes.txt" in p for p in df.attrs["problems"]) and df.attrs["complete"]
    pd.testing.assert_frame_equal(df, reference[1], check_exact=True)


def test_a_store_of_the_released_format_without_a_marker_is_still_recognised(store, reference,
                                                                              capsys):
    os.unlink(os.path.join(store, MARKER))  # what sleighsync 0.1.0 wrote: no marker yet
    for c in (2, 5):
        os.unlink(chunk(store, c))
    assert main(["sweep", "--resume", "--out", store, "--quiet"]) == 0
    assert os.path.isfile(os.path.join(store, MARKER))  # written on the first resume
    assert_equals_reference(store, reference)


def test_an_old_store_with_a_damaged_manifest_is_recognised_once_marked(store, reference,
                                                                        capsys):
    os.unlink(os.path.join(store, MARKER))
    with open(os.path.join(store, "manifest.json"), "r+b") as fh:
        fh.truncate(10)  # nothing says it is a store now
    err = one_line(["sweep-repair", store], capsys)
    assert "is not a sweep store" in err and "manifest.json: not valid JSON" in err
    with open(os.path.join(store, MARKER), "w") as fh:  # the user says it is one (docs/sweeps.md)
        fh.write("sleighsync sweep store\n")
    assert main(["sweep-repair", store]) == 0
    assert "verified 6 of 6" in capsys.readouterr().out
    assert_equals_reference(store, reference)


# ------------------------------------------------------------------ 2: --force through a symlink
def test_force_through_a_symlinked_results_is_refused_and_the_target_untouched(
        store, reference, spec_path, tmp_path, capsys):
    other = str(tmp_path / "other")
    shutil.copytree(reference[0], other)
    shutil.rmtree(os.path.join(store, "results"))
    os.symlink(os.path.join(other, "results"), os.path.join(store, "results"))
    before = snapshot(tmp_path)
    for args in (["--force"], ["--resume"], []):
        err = one_line(["sweep", spec_path, "--out", store, "--quiet", *args] if args != [
            "--resume"] else ["sweep", "--resume", "--out", store, "--quiet"], capsys)
        assert "results is a symbolic link" in err
    err = one_line(["sweep-repair", store], capsys)
    assert "results is a symbolic link" in err
    assert snapshot(tmp_path) == before
    assert_equals_reference(other, reference)


# ------------------------------------------------------------------ 3: versions
@pytest.mark.parametrize("what", ["package_version", "engine_digest"])
def test_resume_under_another_version_is_refused_unless_allowed(store, reference, monkeypatch,
                                                                what, capsys):
    for c in (4, 5):
        os.unlink(chunk(store, c))
    if what == "package_version":
        monkeypatch.setattr(store_mod, "package_version", lambda: "9.9.9")
    else:
        monkeypatch.setattr(store_mod, "engine_digest", lambda: "f" * 64)
    err = one_line(["sweep", "--resume", "--out", store, "--quiet"], capsys)
    assert "--allow-version-mix" in err and ("9.9.9" in err or "ffffffffffff" in err)
    assert sorted(os.listdir(os.path.join(store, "results")))[-1] == "chunk-000003.parquet"
    assert main(["sweep", "--resume", "--out", store, "--quiet", "--allow-version-mix"]) == 0
    assert main(["sweep-info", store, "--rows", "0"]) == 0
    out = capsys.readouterr().out
    assert "a mixed store" in out
    if what == "package_version":
        assert "sleighsync 0.1.0 (4 chunks), 9.9.9 (2 chunks)" in out
    else:
        assert "ffffffffffff" in out
    monkeypatch.undo()
    df = load_sweep(store)  # the values are the same here (the same engine underneath)
    pd.testing.assert_frame_equal(df, reference[1], check_exact=True)


def test_api_takes_allow_version_mix(store, spec_path, monkeypatch):
    os.unlink(chunk(store, 0))
    monkeypatch.setattr(store_mod, "package_version", lambda: "9.9.9")
    with pytest.raises(StoreError, match="allow_version_mix"):
        run_sweep(spec_path, store)
    run = run_sweep(spec_path, store, allow_version_mix=True)
    assert run.computed_chunks == 1


# ------------------------------------------------------------------ 4: finished but missing
def test_chunks_recorded_as_finished_but_missing_are_a_problem(store, reference, capsys):
    os.unlink(chunk(store, 1))
    with pytest.raises(StoreError, match=r"chunk-000001.parquet: recorded as finished in .*"
                                         r"manifest.json, but missing"):
        load_sweep(store)
    part = load_sweep(store, verified_only=True)
    assert len(part) == 40 and not part.attrs["complete"]
    assert len(part.attrs["problems"]) == 1 and "missing" in part.attrs["problems"][0]
    assert main(["sweep-info", store, "--rows", "0"]) == 1
    out = capsys.readouterr().out
    assert "1 problem(s)" in out and "chunk-000001.parquet: recorded as finished" in out
    shutil.rmtree(os.path.join(store, "results"))  # all of results/ gone
    assert main(["sweep-info", store, "--rows", "0"]) == 1
    assert "6 problem(s)" in capsys.readouterr().out
    assert main(["sweep", "--resume", "--out", store, "--quiet"]) == 0
    assert "6 chunk(s) recorded as finished are missing" in capsys.readouterr().err
    assert_equals_reference(store, reference)


# ------------------------------------------------------------------ 12: readers that cannot hang
def test_a_huge_sparse_chunk_is_refused_by_its_size_without_reading_it(store, reference):
    with open(chunk(store, 3), "r+b") as fh:
        fh.truncate(3 * 2**30)  # 3 GiB, sparse: costs nothing on disk
    tracemalloc.start()
    t0 = time.perf_counter()
    try:
        with pytest.raises(StoreError, match=r"chunk-000003.parquet: 3.0 GiB, more than the "):
            load_sweep(store)
        seconds = time.perf_counter() - t0
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert seconds < 2 and peak < 50 * 2**20, (seconds, peak)
    assert main(["sweep", "--resume", "--out", store, "--quiet"]) == 0
    assert os.path.getsize(os.path.join(store, "results", ".damaged-chunk-000003.parquet")) \
        == 3 * 2**30  # set aside, not deleted
    assert_equals_reference(store, reference)


@pytest.mark.parametrize("part", ["chunk", "manifest", "journal"])
def test_parts_symlinked_elsewhere_are_never_followed(store, reference, tmp_path, part, capsys):
    victim = tmp_path / "victim.txt"
    victim.write_text("someone else's\n")
    path = {"chunk": chunk(store, 3), "manifest": os.path.join(store, "manifest.json"),
            "journal": os.path.join(store, "results", ".journal")}[part]
    if os.path.exists(path):
        os.unlink(path)
    os.symlink("/dev/zero", path)
    if part == "chunk":
        with pytest.raises(StoreError, match="chunk-000003.parquet: a symbolic link"):
            load_sweep(store)
    elif part == "manifest":
        with pytest.raises(StoreError, match="manifest.json is damaged: a symbolic link"):
            load_sweep(store)
    else:
        assert load_sweep(store).attrs["complete"]  # the records are the manifest's
    if part == "journal":  # the writer would append to it: point it at a victim instead
        os.unlink(path)
        os.symlink(victim, path)
        os.unlink(chunk(store, 4))
    assert main(["sweep", "--resume", "--out", store, "--quiet"]) == 0
    assert victim.read_text() == "someone else's\n"
    assert_equals_reference(store, reference)


def reads_within(fn, seconds: float = 20.0):
    """Run ``fn`` in a thread; fail (instead of hanging the suite) if it has not returned."""
    box: dict = {}

    def target():
        try:
            box["value"] = fn()
        except BaseException as exc:  # noqa: BLE001 - handed to the test
            box["error"] = exc

    t = threading.Thread(target=target, daemon=True)
    t.start()
    t.join(seconds)
    assert not t.is_alive(), "the reader hangs"
    return box


@pytest.mark.parametrize("name", ["results/chunk-000003.parquet", "results/.journal", ".lock"])
def test_a_fifo_among_the_parts_does_not_hang_readers(store, reference, name, capsys):
    path = os.path.join(store, name)
    if os.path.exists(path):
        os.unlink(path)
    os.mkfifo(path)
    open(os.path.join(store, "results", ".tmp-dead.parquet"), "wb").close()  # a dead writer's
    box = reads_within(lambda: load_sweep(store, verified_only=True))
    if name.endswith("chunk-000003.parquet"):
        assert "chunk-000003.parquet: not a regular file (a FIFO)" in \
            box["value"].attrs["problems"][0]
    elif name == ".lock":
        assert isinstance(box.get("error"), StoreError) and ".lock" in str(box["error"])
        os.unlink(path)
    else:
        assert box["value"].attrs["complete"]
    box = reads_within(lambda: main(["sweep", "--resume", "--out", store, "--quiet"]))
    assert box["value"] == 0, capsys.readouterr().err
    assert_equals_reference(store, reference)


# ------------------------------------------------------------------ 13: manifest entries' types
@pytest.mark.parametrize("edit", [
    ("chunks", {"1": [1, 2]}), ("runs", [1]), ("runs", [None]), ("chunks", {"x": {}}),
    ("chunk_seconds", {"0": "slow"}), ("runs", [{"wall_seconds": "long"}])])
def test_manifest_entries_of_the_wrong_type_are_one_line_then_repaired(store, reference, edit,
                                                                       capsys):
    key, value = edit
    path = os.path.join(store, "manifest.json")
    with open(path) as fh:
        m = json.load(fh)
    if key == "chunks":
        m["chunks"].update(value)
    else:
        m[key] = value
    with open(path, "w") as fh:
        json.dump(m, fh)
    err = one_line(["sweep-info", store], capsys)
    assert "manifest.json is damaged" in err and f"`{key}" in err and "sweep-repair" in err
    assert main(["sweep", "--resume", "--out", store, "--quiet"]) == 0
    assert "rebuilt from the spec and 6 verified" in capsys.readouterr().err
    assert_equals_reference(store, reference)


# ------------------------------------------------------------------ 15: one line, what was kept
def test_a_full_disk_names_the_file_and_says_the_finished_chunks_are_kept(
        spec_path, reference, tmp_path, monkeypatch, capsys):
    out = str(tmp_path / "full")
    real = chunks_mod.write_atomic

    def full(path, write, *a):
        if path.endswith("chunk-000003.parquet"):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(path, write, *a)

    monkeypatch.setattr(chunks_mod, "write_atomic", full)
    err = one_line(["sweep", spec_path, "--out", out, "--quiet", "--workers", "1"], capsys)
    assert f"{chunk(out, 3)!r}: No space left on device" in err
    assert "the 3 finished chunk(s) in" in err and f"sweep --resume --out {out}` continues" in err
    monkeypatch.undo()
    assert main(["sweep", "--resume", "--out", out, "--quiet"]) == 0
    assert_equals_reference(out, reference)


def test_a_refused_out_leaves_nothing_behind_and_is_never_adopted(tmp_path, spec_path, capsys):
    p = tmp_path / "mine"
    p.mkdir()
    (p / "notes.txt").write_text("mine\n")
    before = snapshot(p)
    one_line(["sweep", spec_path, "--out", str(p), "--quiet"], capsys)
    err = one_line(["sweep-info", str(p)], capsys)
    assert "is not a sweep store" in err and "stopped" not in err
    err = one_line(["sweep-repair", str(p), spec_path], capsys)
    assert "is not a sweep store" in err and "notes.txt" in err
    assert snapshot(p) == before


def test_manifest_values_of_the_wrong_type_say_which_type(store, capsys):
    path = os.path.join(store, "manifest.json")
    with open(path) as fh:
        m = json.load(fh)
    m["n_tasks"] = "48"
    with open(path, "w") as fh:
        json.dump(m, fh)
    err = one_line(["sweep-info", store], capsys)
    assert "its `n_tasks` must be the integer 48 (its spec's), got '48'" in err


# ------------------------------------------------------------------ the property: non-stores
NAMES = ["results", "manifest.json", ".lock", "paper.tex", "fig1.csv", "chunk-000000.parquet",
         ".tmp-x.parquet", ".damaged-chunk-000000.parquet", ".journal", "data", ".hidden",
         ".unexplained-a", ".damaged-manifest.json", "notes"]


def make_layout(root: str, rng: random.Random, outside: str, chunk_bytes: bytes,
                depth: int = 0) -> None:
    """A random folder that is not a sweep store (no marker, no sleighsync manifest)."""
    for name in rng.sample(NAMES, rng.randint(1, 5)):
        path = os.path.join(root, name)
        kind = rng.choice(["file", "file", "chunk", "json", "dir", "link", "dangling", "fifo"])
        if kind == "dir" and depth < 2:
            os.mkdir(path)
            make_layout(path, rng, outside, chunk_bytes, depth + 1)
        elif kind == "link":
            os.symlink(rng.choice([outside, os.path.join(outside, "a.txt")]), path)
        elif kind == "dangling":
            os.symlink(os.path.join(outside, "nothing"), path)
        elif kind == "fifo":
            os.mkfifo(path)
        else:
            data = {"chunk": chunk_bytes,
                    "json": json.dumps(rng.choice([{"format": "sleighsync-sweep/3"}, [1, 2],
                                                   {"spec": {}}, {"format": None}])).encode()
                    }.get(kind, rng.randbytes(rng.randint(0, 64)))
            with open(path, "wb") as fh:
                fh.write(data)
            os.chmod(path, rng.choice([0o600, 0o644, 0o755, 0o444]))


@pytest.mark.timeout(300)
def test_force_resume_and_repair_leave_any_folder_that_is_not_a_store_unchanged(
        tmp_path, spec_path, reference, capsys):
    with open(chunk(reference[0], 0), "rb") as fh:
        chunk_bytes = fh.read()
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "a.txt").write_text("outside\n")
    commands = [["sweep", spec_path, "--out", "{d}", "--force", "--quiet"],
                ["sweep", spec_path, "--out", "{d}", "--quiet"],
                ["sweep", "--resume", "--out", "{d}", "--quiet"],
                ["sweep", spec_path, "--resume", "--out", "{d}", "--quiet"],
                ["sweep-repair", "{d}"], ["sweep-repair", "{d}", spec_path],
                ["sweep-info", "{d}"], ["sweep-info", "{d}", "--verified-only"]]
    rng = random.Random(29)
    for i in range(40):
        d = tmp_path / f"layout{i}"
        d.mkdir()
        make_layout(str(d), rng, str(outside), chunk_bytes)
        before = snapshot(tmp_path)
        for args in commands:
            rc = main([a.replace("{d}", str(d)) for a in args])
            err = capsys.readouterr().err
            assert rc == 2 and "Traceback" not in err, (i, args, err)
            assert snapshot(tmp_path) == before, (i, args, err)


# ------------------------------------------------------------------ found by the probes' re-run
def test_a_dangling_link_as_out_is_one_line_not_a_recursion(tmp_path, spec_path, capsys):
    link = tmp_path / "dlink"
    link.symlink_to(tmp_path / "nowhere")
    for force in ([], ["--force"]):
        err = one_line(["sweep", spec_path, "--out", str(link), *force], capsys)
        assert "symbolic link to nothing" in err
    assert link.is_symlink() and not (tmp_path / "nowhere").exists()


def test_force_sets_a_folder_named_like_a_chunk_aside(store, spec_path, reference, capsys):
    os.unlink(chunk(store, 1))
    os.mkdir(chunk(store, 1))
    with open(os.path.join(chunk(store, 1), "notes.txt"), "w") as fh:
        fh.write("mine")
    assert main(["sweep", spec_path, "--out", store, "--force", "--quiet"]) == 0
    assert_equals_reference(store, reference)
    kept = os.path.join(store, "results", ".damaged-" + os.path.basename(chunk(store, 1)))
    assert open(os.path.join(kept, "notes.txt")).read() == "mine"  # kept, out of the way


def test_a_marker_that_is_a_link_says_so(tmp_path, spec_path, capsys):
    d = tmp_path / "s"
    d.mkdir()
    (d / MARKER).symlink_to("/dev/zero")
    err = one_line(["sweep", spec_path, "--out", str(d), "--force"], capsys)
    assert f"its {MARKER} is not a sleighsync marker" in err and f"no {MARKER}" not in err
