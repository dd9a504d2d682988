"""``sleighsync sweep`` (run or resume a TOML sweep into a store) and ``sweep-info`` (verify and
show one); ``sweep-repair`` is in :mod:`.sweep_repair`."""

from __future__ import annotations

import argparse
import collections
import os
import sys

from .._io import check_out_dir
from ..defaults import DEFAULT_WORKER_TIMEOUT
from ..limits import MAX_TASKS
from ..progress import Progress
from ._common import number, positive_int


def register(sub) -> None:
    """Add the ``sweep`` and ``sweep-info`` subcommands and their options to ``sub``, the subparsers
    of :func:`~sleighsync.cli.build_parser`; their ``func`` are :func:`run` and :func:`run_info`."""
    p = sub.add_parser(
        "sweep", help="run a TOML parameter sweep into a resumable Parquet store",
        description="Run every task of a sweep spec (`sleighsync example fig5` prints one; "
                    "docs/sweeps.md) and store one row per trajectory in DIR/results (Parquet, one "
                    "file per chunk). Rerunning into the same DIR computes only the missing "
                    "chunks. Example: sleighsync example fig5 > fig5.toml && "
                    "sleighsync sweep fig5.toml --out fig5 --dask-local 2",
    )
    p.add_argument("spec", nargs="?", metavar="SPEC.toml",
                   help="the sweep spec (optional with --resume: the stored spec is used)")
    p.add_argument("--out", required=True, metavar="DIR", help="result store directory")
    p.add_argument("--backend", choices=("local", "dask"), default=None,
                   help="local: compiled ensemble on all cores, chunk by chunk (default); "
                        "dask: dask.distributed (implied by --scheduler or --dask-local)")
    p.add_argument("--workers", type=positive_int, default=None, metavar="N",
                   help="local: threads (default all cores); dask without --scheduler: "
                        "LocalCluster workers")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="join a running Dask scheduler, e.g. tcp://HOST:8786")
    p.add_argument("--connect-timeout", type=number, default=30.0, metavar="SECONDS",
                   help="how long to wait for --scheduler to answer (default 30)")
    p.add_argument("--dask-local", type=positive_int, default=None, metavar="N",
                   help="start a LocalCluster of N single-threaded workers on 127.0.0.1 (at "
                        "most 4 per core)")
    p.add_argument("--worker-timeout", type=number, default=DEFAULT_WORKER_TIMEOUT,
                   metavar="SECONDS",
                   help="dask: stop when the scheduler has had no worker for this long "
                        f"(default {DEFAULT_WORKER_TIMEOUT:g}); the finished chunks are kept "
                        "and --resume continues, as after a lost scheduler")
    p.add_argument("--resume", action="store_true",
                   help="continue the sweep stored in DIR (it must exist)")
    p.add_argument("--force", action="store_true",
                   help="discard DIR's results if they belong to another spec (or to this "
                        "one) and start afresh; only in a sweep store (the files the store "
                        "wrote: any other folder is refused and left as it is)")
    p.add_argument("--allow-version-mix", action="store_true",
                   help="resume a store whose chunks another sleighsync version or engine "
                        "computed (refused otherwise: one table would mix results of both)")
    p.add_argument("--max-tasks", type=positive_int, default=MAX_TASKS, metavar="N",
                   help=f"refuse a spec of more than N tasks (default {MAX_TASKS:,}; checked "
                        "before anything is computed, like the other size limits in "
                        "docs/sweeps.md)")
    p.add_argument("--quiet", action="store_true", help="no progress and no summary line")
    p.set_defaults(func=run)

    q = sub.add_parser(
        "sweep-info", help="show a sweep store: spec, progress, statuses, first rows",
        description="Verify every chunk of a sweep store and print its spec, how many chunks "
                    "and trajectories are done, the versions that computed them, the counts "
                    "by status and the first rows. A chunk file that fails verification "
                    "(another chunk's or another sweep's file, a changed byte) is an error "
                    "naming it, unless --verified-only. Exit code 1 when chunks that the "
                    "manifest records as finished are missing, or (--verified-only) fail.",
    )
    q.add_argument("dir", metavar="DIR", help="result store directory")
    q.add_argument("--rows", type=int, default=5, metavar="N",
                   help="how many first rows to show (default 5)")
    q.add_argument("--verified-only", action="store_true",
                   help="show the verified chunks and list the files that fail, instead of "
                        "stopping at the first")
    q.set_defaults(func=run_info)


def _statuses(df) -> str:
    if "status" not in df or not len(df):
        return "none"
    counts = collections.Counter(df["status"])
    return ", ".join(f"{k} {v}" for k, v in sorted(counts.items(), key=lambda kv: -kv[1]))


def run(args: argparse.Namespace) -> int:
    """Run (or ``--resume``) the sweep of ``args.spec`` into ``--out`` on the chosen backend and
    print a summary line and warnings. Returns 1 if the sweep raised ``RuntimeError`` (a chunk
    failed on the cluster, or a chunk file did not read back as written; the finished chunks are
    kept), else 0."""
    from ..sweep import load_sweep, run_sweep

    backend = args.backend
    if backend is None:
        backend = "dask" if (args.scheduler or args.dask_local) else "local"
    if args.spec is None and not args.resume:
        raise ValueError("give SPEC.toml, or --resume to continue the sweep in --out DIR")
    check_out_dir(args.out, "--out")
    # a line every 10 s off a terminal (logs of long sweeps), a bar on one, nothing if quiet
    progress = None if args.quiet else Progress("sweep", unit="trajectories", interval=10.0,
                                                 transient=False)
    if args.scheduler and not args.quiet:
        print(f"sweep: connecting to {args.scheduler} (waiting up to {args.connect_timeout:g} s;"
              " --connect-timeout)", file=sys.stderr)
    try:
        res = run_sweep(args.spec, args.out, backend=backend, workers=args.workers,
                        scheduler=args.scheduler, dask_local=args.dask_local,
                        resume=args.resume, force=args.force,
                        allow_version_mix=args.allow_version_mix, progress=progress,
                        connect_timeout=args.connect_timeout, max_tasks=args.max_tasks,
                        worker_timeout=args.worker_timeout)
    except RuntimeError as exc:  # a chunk failed on the cluster; finished chunks are kept
        print(f"sleighsync: error: {exc}", file=sys.stderr)
        return 1
    if not args.quiet:
        df = load_sweep(res.path)
        note = "resumed, " if res.resumed else ""
        print(f"sweep done: {len(df)}/{res.n_tasks} trajectories in {res.n_chunks} chunks "
              f"({note}{res.computed_chunks} computed now) in {res.wall_seconds:.1f} s on "
              f"{res.backend.get('backend')}; status: {_statuses(df)} -> {res.path}")
        for line in _flags(df):
            print(f"sleighsync: warning: {line}", file=sys.stderr)
    return 0


def _flags(df) -> list[str]:
    """One line per kind of row not to take at face value (quality flags, unsettled)."""
    out = []
    if "quality" in df:
        bad = int((~df["quality"].isin(["ok", "n/a"])).sum())
        if bad:
            out.append(f"{bad} rows violate their balance laws (column `quality`)")
    if "converged" in df:
        ok = df["status"] == "ok"
        # detuned rows have no certificate (steady_state "aperiodic forcing"): not unsettled
        aper = df["steady_state"] == "aperiodic forcing" if "steady_state" in df else False
        unset = int((ok & ~df["converged"].astype(bool) & ~aper).sum())
        if unset:
            out.append(f"{unset} rows had not settled (column `converged`; steady = true in "
                       "[system] runs each task until steady)")
        n_aper = int((ok & aper).sum()) if "steady_state" in df else 0
        if n_aper:
            out.append(f"{n_aper} rows have detuned sleighs: no steady-state certificate "
                       "(steady_state `aperiodic forcing`)")
    return out


def run_info(args: argparse.Namespace) -> int:
    """``sleighsync sweep-info``: verify the store ``args.dir`` and print its spec, progress,
    verification, versions, runs, counts by status and the first ``--rows`` rows. A chunk file
    that fails verification is an error (a ``StoreError``) unless ``--verified-only``. Returns
    1 when a chunk recorded as finished is missing or (``--verified-only``) fails, else 0."""
    from ..sweep import SweepStore

    if args.rows < 0:
        raise ValueError(f"--rows must be >= 0, got {args.rows}")
    store = SweepStore.open(args.dir)
    m = store.manifest
    spec = store.spec
    df = store.read_table(verified_only=args.verified_only)
    done = df.attrs["n_chunks_verified"]
    print(f"# sweep store {os.path.abspath(args.dir)}")
    print(f"# sleighsync {m.get('package_version')}, git {m.get('git_revision') or 'n/a'}, "
          f"created {m.get('created')}, updated {m.get('updated')}")
    versions = df.attrs["versions"]
    engines = sorted({str(r["engine_digest"])[:12] + "..." for r in m.get("runs", [])
                      if r.get("engine_digest") and r.get("chunks_computed")})
    mixed = len(versions) > 1 or len(engines) > 1
    print("versions: sleighsync " + ", ".join(f"{v} ({n} chunks)" for v, n in
                                              sorted(versions.items()))
          + (f"; engine {', '.join(engines)}" if engines else "")
          + ("; a mixed store (resumed with --allow-version-mix)" if mixed else ""))
    print("# spec:")
    print(spec.to_toml())
    pct = 100.0 * len(df) / m["n_tasks"] if m["n_tasks"] else 100.0
    print(f"progress: {done}/{m['n_chunks']} chunks, {len(df)}/{m['n_tasks']} trajectories "
          f"({pct:.1f}%){', complete' if df.attrs['complete'] else ''}")
    print(f"verified: {done} chunk file(s) (sweep {m['spec_digest'][:12]}..., task ranges, "
          f"checksums); {len(df.attrs['problems'])} problem(s)")
    for line in df.attrs["problems"]:
        print(f"problem: {line}")
    runs = m.get("runs", [])  # (their entries' types were checked when the manifest was read)
    if runs:
        wall = sum(r.get("wall_seconds", 0.0) for r in runs)
        last = runs[-1]
        print(f"runs: {len(runs)}, total wall {wall:.1f} s; last on {last.get('backend', '?')}"
              f" ({last.get('chunks_computed', 0)} chunks in {last.get('wall_seconds', 0):.1f}"
              " s)")
    print(f"status: {_statuses(df)}")
    if args.rows and len(df):
        import pandas as pd

        with pd.option_context("display.width", 200, "display.max_columns", 12):
            print(df.head(args.rows).to_string(max_cols=12))
    return 1 if df.attrs["missing"] or df.attrs["failed"] else 0
