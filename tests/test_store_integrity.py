"""A sweep store never returns a silently wrong number: every fault that was measured to slip
through (issue #13) is refused with a clear error, or set aside and recomputed, or repaired, and
the store afterwards equals an uninterrupted run on every column, to the bit.

Faults are made with real files (copies, byte flips, truncation) and real processes killed with
SIGKILL at a chosen point (a sweep in a fresh process, paused there by wrapping the package's
own atomic writer, then killed).
"""

from __future__ import annotations

import glob
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import pandas as pd
import pyarrow.parquet as pq
import pytest
import store_case
from store_case import SPEC, assert_equals_reference, chunk

from sleighsync import load_sweep
from sleighsync.cli import main
from sleighsync.sweep import StoreError, SweepSpec, run_sweep
from sleighsync.sweep.chunks import META_KEY, SPEC_KEY, ChunkError, read_journal, verify_chunk
from sleighsync.sweep.repair import repair_store
from sleighsync.sweep.store import SweepStore

# the fixtures of the small sweep this file damages (tests/store_case.py)
spec_path, reference, store = store_case.spec_path, store_case.reference, store_case.store


def resume(out, capsys) -> str:
    assert main(["sweep", "--resume", "--out", out, "--quiet"]) == 0
    return capsys.readouterr().err


def one_line_exit_2(args, capsys) -> str:
    rc = main(args)
    err = capsys.readouterr().err
    assert rc == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err


# ------------------------------------------------------------------------------ what a chunk says
def test_each_chunk_carries_its_identity_checksum_and_spec(reference, spec_path):
    out, _ = reference
    spec = SweepSpec.load(spec_path)
    meta = pq.read_schema(chunk(out, 2)).metadata
    ident = json.loads(meta[META_KEY])
    assert ident["spec_digest"] == spec.digest and ident["chunk"] == 2
    assert ident["tasks"] == [16, 24] and ident["rows"] == 8
    assert hashlib.sha256(meta[SPEC_KEY]).hexdigest() == spec.digest  # repair can trust it
    with open(os.path.join(out, "manifest.json")) as fh:
        m = json.load(fh)
    with open(chunk(out, 2), "rb") as fh:
        file_sha = hashlib.sha256(fh.read()).hexdigest()
    assert m["chunks"]["2"] == {"rows": 8, "tasks": [16, 24], "sha256": file_sha,
                                "content_sha256": ident["content_sha256"],
                                "package_version": ident["package_version"]}
    assert m["finished_chunks"] == list(range(6)) and m["format"] == "sleighsync-sweep/2"


# ------------------------------------------------------------------------------ swapped, foreign
def test_chunk_replaced_by_its_neighbour_is_refused_then_recomputed(store, reference, capsys):
    shutil.copy(chunk(store, 2), chunk(store, 3))
    with pytest.raises(StoreError, match=r"chunk-000003.parquet: holds chunk 2 \(tasks 16-23\), "
                                         r"not chunk 3 \(tasks 24-31\)"):
        load_sweep(store)
    part = load_sweep(store, verified_only=True)
    assert len(part) == 40 and part["task"].is_unique and not part.attrs["complete"]
    assert "chunk-000003.parquet: holds chunk 2" in part.attrs["problems"][0]
    err = one_line_exit_2(["sweep-info", store], capsys)
    assert "holds chunk 2" in err and "--verified-only" in err
    assert main(["sweep-info", store, "--verified-only"]) == 1  # shown, but not whole
    assert "problem: " in capsys.readouterr().out
    err = resume(store, capsys)
    assert "set aside as .damaged-chunk-000003.parquet and recomputed" in err
    assert os.path.exists(os.path.join(store, "results", ".damaged-chunk-000003.parquet"))
    assert_equals_reference(store, reference)


def test_chunk_from_another_sweep_is_refused_then_recomputed(store, reference, spec_path,
                                                              tmp_path, capsys):
    other = tmp_path / "other.toml"
    other.write_text(SPEC.replace("t_end = 20.0", "t_end = 25.0"))
    run_sweep(str(other), tmp_path / "other")
    shutil.copy(chunk(tmp_path / "other", 1), chunk(store, 1))  # same name, rows, columns
    with pytest.raises(StoreError, match=r"chunk-000001.parquet: belongs to another sweep"):
        load_sweep(store)
    assert "belongs to another sweep" in resume(store, capsys)
    assert_equals_reference(store, reference)


# ------------------------------------------------------------------------------ flipped bytes
def column_bytes(path: str, name: str) -> range:
    """Offsets of the column chunk ``name`` in the file (data pages and their headers)."""
    md = pq.ParquetFile(path).metadata
    rg = md.row_group(0)
    col = next(rg.column(i) for i in range(rg.num_columns) if rg.column(i).path_in_schema == name)
    start = col.dictionary_page_offset or col.data_page_offset
    return range(start, start + col.total_compressed_size)


@pytest.mark.parametrize("records", ["manifest", "none"])
def test_every_single_byte_flip_in_a_value_column_is_caught(store, reference, records):
    """``manifest``: the file's SHA-256 recorded when it was written catches every flip;
    ``none``: with the record gone (deleted by hand), the content checksum alone catches every
    flip that changes a value, and a file it accepts decodes to exactly the rows written."""
    s = SweepStore.open(store)
    rec = s.manifest["chunks"]["4"] if records == "manifest" else None
    path = chunk(store, 4)
    with open(path, "rb") as fh:
        good = fh.read()
    offsets = column_bytes(path, "ubar_1")
    ref_rows = reference[1].iloc[32:40].reset_index(drop=True)
    caught, same = 0, 0
    for off in offsets:
        bad = bytearray(good)
        bad[off] ^= 0x5A
        with open(path, "wb") as fh:
            fh.write(bad)
        try:
            table, _ = verify_chunk(path, 4, s.expect, rec, keep=True)
        except ChunkError:
            caught += 1
            continue
        # accepted: then it decodes to exactly the rows that were written
        pd.testing.assert_frame_equal(table.to_pandas(), ref_rows, check_exact=True)
        same += 1
    assert caught + same == len(offsets)
    if records == "manifest":
        assert same == 0
    else:  # page-header bytes that decoding ignores
        assert caught >= 0.5 * len(offsets), (caught, same)
    with open(path, "wb") as fh:
        fh.write(good)
    verify_chunk(path, 4, s.expect, rec)  # the original passes again


@pytest.mark.slow
def test_byte_flips_anywhere_in_a_chunk_file_never_give_other_values(store, reference):
    """Every 13th byte of a whole file (data pages, footer, metadata): with the record of its
    bytes every flip is caught; without it, whatever is accepted decodes to the rows written."""
    s = SweepStore.open(store)
    rec = s.manifest["chunks"]["5"]
    path = chunk(store, 5)
    with open(path, "rb") as fh:
        good = fh.read()
    ref_rows = reference[1].iloc[40:48].reset_index(drop=True)
    offsets = range(0, len(good), 13)
    for off in offsets:
        bad = bytearray(good)
        bad[off] ^= 0x01
        with open(path, "wb") as fh:
            fh.write(bad)
        with pytest.raises(ChunkError):
            verify_chunk(path, 5, s.expect, rec)
        try:
            table, _ = verify_chunk(path, 5, s.expect, None, keep=True)
        except ChunkError:
            continue
        pd.testing.assert_frame_equal(table.to_pandas(), ref_rows, check_exact=True)


def test_flipped_value_is_refused_then_recomputed(store, reference, capsys):
    path = chunk(store, 4)
    off = column_bytes(path, "ubar_1")[-3]  # inside the plain-encoded values
    with open(path, "r+b") as fh:
        fh.seek(off)
        b = fh.read(1)
        fh.seek(off)
        fh.write(bytes([b[0] ^ 0x10]))
    with pytest.raises(StoreError, match="chunk-000004.parquet: "):
        load_sweep(store)
    resume(store, capsys)
    assert_equals_reference(store, reference)


# ------------------------------------------------------------------------------ extra file
def test_file_no_task_range_explains_is_reported_ignored_and_moved_aside(store, reference,
                                                                          capsys):
    shutil.copy(chunk(store, 0), os.path.join(store, "results", "chunk-000999.parquet"))
    df = load_sweep(store)
    err = capsys.readouterr().err
    assert "chunk-000999.parquet: no chunk of this sweep has this name; ignored" in err
    assert len(df) == 48 and df.attrs["complete"] and len(df.attrs["problems"]) == 1
    pd.testing.assert_frame_equal(df, reference[1], check_exact=True)
    assert main(["sweep-info", store, "--rows", "0"]) == 0
    out = capsys.readouterr().out
    assert "6/6 chunks, 48/48 trajectories" in out and "chunk-000999.parquet" in out
    assert "set aside as .unexplained-chunk-000999.parquet" in resume(store, capsys)
    assert_equals_reference(store, reference)
    assert len(pd.read_parquet(os.path.join(store, "results"))) == 48  # the raw dataset too


# ------------------------------------------------------------------------------ the manifest
def edit_manifest(store, fn) -> None:
    path = os.path.join(store, "manifest.json")
    with open(path) as fh:
        m = json.load(fh)
    fn(m)
    with open(path, "w") as fh:
        json.dump(m, fh)


def test_manifest_spec_edited_is_caught_by_its_digest_and_repaired(store, reference, capsys):
    edit_manifest(store, lambda m: m["spec"]["system"].update(t_end=25.0))
    with pytest.raises(StoreError, match=r"manifest.json is damaged: its `spec_digest` does not "
                                         r"match its spec.*sweep-repair"):
        load_sweep(store)
    one_line_exit_2(["sweep-info", store], capsys)
    assert main(["sweep-repair", store]) == 0
    out = capsys.readouterr().out
    assert "spec from the chunks; manifest was damaged" in out and "verified 6 of 6" in out
    assert os.path.exists(os.path.join(store, ".damaged-manifest.json"))
    assert_equals_reference(store, reference)


def test_manifest_spec_and_digest_edited_together_disagree_with_every_chunk(store, reference,
                                                                            capsys):
    def edit(m):
        m["spec"]["system"]["t_end"] = 25.0
        m["spec_digest"] = SweepSpec.from_dict(m["spec"]).digest

    edit_manifest(store, edit)
    with pytest.raises(StoreError, match="its chunk files belong to .*the manifest was edited or "
                                         "replaced; `sleighsync sweep-repair"):
        load_sweep(store)
    err = one_line_exit_2(["sweep", "--resume", "--out", store, "--quiet"], capsys)
    assert "edited or replaced" in err  # refused, not 6 chunks thrown away
    assert len(os.listdir(os.path.join(store, "results"))) == 6
    assert main(["sweep-repair", store]) == 0
    out = capsys.readouterr().out
    assert "spec from the chunks; manifest was intact but of another sweep than the chunks " \
           "(edited or replaced)" in out and "verified 6 of 6" in out
    assert os.path.exists(os.path.join(store, ".replaced-manifest.json"))
    assert_equals_reference(store, reference)


@pytest.mark.parametrize("damage", ["removed", "truncated", "emptied", "no spec", "spec a list"])
def test_lost_or_damaged_manifest_is_refused_then_repaired(store, reference, damage, capsys):
    path = os.path.join(store, "manifest.json")
    if damage == "removed":
        os.unlink(path)
    elif damage == "truncated":
        with open(path, "r+b") as fh:
            fh.truncate(os.path.getsize(path) // 2)
    elif damage == "emptied":
        open(path, "w").close()
    elif damage == "no spec":
        edit_manifest(store, lambda m: m.pop("spec"))
    else:
        edit_manifest(store, lambda m: m.update(spec=[1, 2]))
    with pytest.raises(StoreError, match="sweep-repair") as info:
        load_sweep(store)
    assert "\n" not in str(info.value)
    one_line_exit_2(["sweep-info", store], capsys)
    report = repair_store(store)
    assert report.spec_from == "the chunks" and report.verified == 6
    assert_equals_reference(store, reference)


@pytest.mark.parametrize("how", ["rerun", "resume", "force"])
def test_lost_manifest_rerun_resume_and_force_all_work(store, reference, spec_path, how, capsys):
    with open(os.path.join(store, "manifest.json"), "r+b") as fh:
        fh.truncate(10)
    args = {"rerun": [spec_path], "resume": ["--resume"], "force": [spec_path, "--force"]}[how]
    assert main(["sweep", *args, "--out", store, "--quiet"]) == 0
    err = capsys.readouterr().err
    with open(os.path.join(store, "manifest.json")) as fh:
        computed = json.load(fh)["runs"][-1]["chunks_computed"]
    if how == "force":
        assert computed == 6  # discarded, started afresh
    else:
        assert "was damaged" in err and "rebuilt from the spec and 6 verified" in err
        assert computed == 0  # nothing recomputed: the chunks proved what they are
    assert_equals_reference(store, reference)


def test_rerun_with_the_spec_keeps_chunks_of_another_sweep_untouched(store, tmp_path, capsys):
    os.unlink(os.path.join(store, "manifest.json"))
    other = tmp_path / "other.toml"
    other.write_text(SPEC.replace("seed = 7", "seed = 8"))
    err = one_line_exit_2(["sweep", str(other), "--out", store, "--quiet"], capsys)
    assert "holds chunks of another sweep" in err and "--force" in err
    assert sorted(os.listdir(os.path.join(store, "results")))[0] == "chunk-000000.parquet"
    with pytest.raises(StoreError, match="none of its chunk files belongs to"):
        repair_store(store, SweepSpec.load(other))
    (tmp_path / "plain").mkdir()
    (tmp_path / "plain" / "notes.txt").write_text("not a store")
    with pytest.raises(StoreError, match="is not a sweep store .* nothing to repair"):
        repair_store(tmp_path / "plain", SweepSpec.load(other))
    assert os.listdir(tmp_path / "plain") == ["notes.txt"]  # nothing made in a stranger folder


def test_a_store_of_the_unreleased_first_format_is_refused_untouched(store, capsys):
    """sleighsync-sweep/1 (chunks without identity or checksum) was never released: its stores
    are not upgraded, and nothing in them is changed."""
    for c in range(6):  # what sleighsync-sweep/1 wrote: the table and pandas metadata only
        t = pq.read_table(chunk(store, c))
        keep = {k: v for k, v in t.schema.metadata.items() if k == b"pandas"}
        pq.write_table(t.replace_schema_metadata(keep), chunk(store, c))
    edit_manifest(store, lambda m: (m.update(format="sleighsync-sweep/1"), m.pop("chunks")))
    before = {p: open(p, "rb").read() for p in sorted(glob.glob(os.path.join(store, "**"),
                                                                 recursive=True))
              if os.path.isfile(p)}
    with pytest.raises(StoreError):
        load_sweep(store)
    one_line_exit_2(["sweep", "--resume", "--out", store], capsys)
    after = {p: open(p, "rb").read() for p in sorted(glob.glob(os.path.join(store, "**"),
                                                                recursive=True))
             if os.path.isfile(p)}
    assert after == before


# ------------------------------------------------------------------------------ killed writers
PAUSE = r"""
import os, sys, time
import sleighsync._io as io
import sleighsync.sweep.chunks as chunks, sleighsync.sweep.store as store
real, target, marker = io.write_atomic, sys.argv[3], sys.argv[4]

def paused(path, write, prefix=io.TMP_PREFIX):
    def w(tmp):
        write(tmp)
        if path.endswith(target):  # the file is written, not yet renamed: wait to be killed
            with open(marker + ".part", "w") as fh:  # renamed: never read half-written
                fh.write(tmp)
            os.replace(marker + ".part", marker)
            time.sleep(600)
    return real(path, w, prefix)

store.write_atomic = chunks.write_atomic = paused
from sleighsync.sweep import run_sweep
# the manifest only when the store is made: later chunks have their records in the journal alone
run_sweep(sys.argv[1], sys.argv[2], workers=1, manifest_interval=1e9)
"""


def start_paused(spec_path, out, target, tmp_path):
    """A real sweep (``run_sweep`` in a fresh process) that stops just before renaming
    ``target`` into place."""
    marker = tmp_path / "paused"
    proc = subprocess.Popen([sys.executable, "-c", PAUSE, spec_path, str(out), target,
                             str(marker)], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 90
    while not marker.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    assert marker.exists(), proc.communicate(timeout=30)[1].decode()
    return proc, marker.read_text()


def kill(proc) -> None:
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=30)
    assert proc.returncode == -signal.SIGKILL


@pytest.mark.slow
@pytest.mark.timeout(180)
def test_sigkill_before_the_first_manifest_then_rerun(spec_path, reference, tmp_path, capsys):
    out = tmp_path / "killed"
    proc, tmp = start_paused(spec_path, out, "manifest.json", tmp_path)
    kill(proc)
    assert os.path.exists(tmp) and not (out / "manifest.json").exists()  # a dead writer's file
    with pytest.raises(StoreError, match="stopped before its first chunk; rerun"):
        load_sweep(out)  # (and the reader removed the dead writer's file)
    assert not os.path.exists(tmp)
    one_line_exit_2(["sweep", "--resume", "--out", str(out)], capsys)
    err = one_line_exit_2(["sweep-repair", str(out)], capsys)  # nothing says which sweep
    assert "no spec to rebuild from" in err and "give SPEC.toml" in err
    assert main(["sweep", spec_path, "--out", str(out), "--quiet"]) == 0  # plain rerun
    assert_equals_reference(str(out), reference)
    assert not [f for f in os.listdir(out) if f.startswith(".tmp-")]


@pytest.mark.slow
@pytest.mark.timeout(180)
def test_temporary_files_of_a_live_writer_are_kept_of_a_dead_one_removed(spec_path, reference,
                                                                        tmp_path, capsys):
    out = tmp_path / "killed"
    proc, tmp = start_paused(spec_path, out, "chunk-000002.parquet", tmp_path)
    try:
        assert main(["sweep", spec_path, "--out", str(out), "--quiet"]) == 2
        assert "another sweep is writing" in capsys.readouterr().err
        assert main(["sweep-repair", str(out)]) == 2
        assert "another sweep is writing" in capsys.readouterr().err
        part = load_sweep(out)  # a reader while the writer lives: its file stays
        assert os.path.exists(tmp) and list(part["task"]) == list(range(16))
        assert not part.attrs["complete"]
    finally:
        kill(proc)
    # chunks 0 and 1 were written after the only manifest: their records are in the journal,
    # fsynced before each file was renamed into place
    with open(out / "manifest.json") as fh:
        assert json.load(fh)["chunks"] == {}
    journal = read_journal(str(out / "results"), 2**20)
    for c in (0, 1):
        with open(chunk(out, c), "rb") as fh:
            assert journal[str(c)]["sha256"] == hashlib.sha256(fh.read()).hexdigest()
    load_sweep(out)  # the writer is dead now: its file goes
    assert not os.path.exists(tmp)
    assert main(["sweep", spec_path, "--out", str(out), "--quiet"]) == 0
    assert_equals_reference(str(out), reference)
