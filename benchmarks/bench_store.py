"""What reading a sweep store costs: ``load_sweep(DIR)`` (open, verify, read), best of N; and
what writing a verified chunk costs.

``python benchmarks/bench_store.py DIR [--repeat 5]`` times ``sleighsync.load_sweep(DIR)`` in
this process (after one warm-up call, so the file cache is warm and imports are done), and
``pandas.read_parquet(DIR/results)`` as the baseline a user would otherwise use: the ratio is
what opening the store and checking it adds. Build the store first, e.g. the Fig. 5 sweep
shortened to 20 s (same 7,200 rows in 29 chunks, a few seconds to compute)::

    sleighsync example fig5 | sed -e 's/t_end = 1000.0/t_end = 20.0/' \\
        -e 's/average_periods = 30/average_periods = 2/' > /tmp/fig5short.toml
    sleighsync sweep /tmp/fig5short.toml --out /tmp/fig5short --quiet
    python benchmarks/bench_store.py /tmp/fig5short
"""

from __future__ import annotations

import argparse
import os
import time

import pandas as pd

from sleighsync import load_sweep


def best(fn, repeat: int) -> float:
    fn()  # warm-up: imports, file cache
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("store")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    results = os.path.join(args.store, "results")
    df = load_sweep(args.store)
    n_files = sum(f.startswith("chunk-") for f in os.listdir(results))
    t_load = best(lambda: load_sweep(args.store), args.repeat)
    t_raw = best(lambda: pd.read_parquet(results), args.repeat)
    print(f"store {args.store}: {len(df)} rows, {n_files} chunk files")
    print(f"load_sweep (open + verify + read): {t_load * 1e3:.1f} ms  (best of {args.repeat})")
    try:
        from sleighsync.sweep.chunks import table_rows
        from sleighsync.sweep.store import SweepStore
    except ImportError:  # a sleighsync from before chunks were verified
        pass
    else:
        def full() -> None:  # as after a crash: no manifest records, every checksum recomputed
            scan = SweepStore.open(args.store).scan(records={}, keep=True)
            table_rows(scan.tables[c] for c in sorted(scan.tables)).to_pandas()

        t_full = best(full, args.repeat)
        print(f"  every content checksum recomputed: {t_full * 1e3:.1f} ms")
        write_cost(args.store, args.repeat)
    print(f"pandas.read_parquet(results):      {t_raw * 1e3:.1f} ms  (best of {args.repeat})")
    print(f"ratio load_sweep / read_parquet: {t_load / t_raw:.2f}")


def write_cost(store_path: str, repeat: int) -> None:
    """Writing one chunk: the plain atomic Parquet write against the verified one (identity,
    checksum, read-back, file SHA-256, journal), into a scratch folder."""
    import tempfile

    import pyarrow.parquet as pq

    from sleighsync._io import write_atomic
    from sleighsync.sweep.chunks import write_chunk_file
    from sleighsync.sweep.store import SweepStore

    store = SweepStore.open(store_path)
    path = store.chunk_path(0)
    table = pq.ParquetFile(path).read()
    meta = {k: v for k, v in table.schema.metadata.items() if k == b"pandas"}
    table = table.replace_schema_metadata(meta)
    spec = store.spec
    with tempfile.TemporaryDirectory() as scratch:
        out = os.path.join(scratch, "chunk.parquet")
        t_plain = best(lambda: write_atomic(out, lambda tmp: pq.write_table(table, tmp)),
                       repeat)
        t_verified = best(lambda: write_chunk_file(
            out, table, spec_digest=spec.digest, spec_json="{}", chunk=0,
            tasks=store.expect.tasks(0), package_version="bench", journal=scratch), repeat)
    print(f"write one chunk of {table.num_rows} rows: plain atomic {t_plain * 1e3:.1f} ms, "
          f"verified {t_verified * 1e3:.1f} ms")


if __name__ == "__main__":
    main()
