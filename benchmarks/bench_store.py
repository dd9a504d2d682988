"""What reading a sweep store costs: ``load_sweep(DIR)`` (open, verify, read), best of N.

``python benchmarks/bench_store.py DIR [--repeat 5]`` times ``sleighsync.load_sweep(DIR)`` in
this process (after one warm-up call, so the file cache is warm and imports are done), and
``pandas.read_parquet(DIR/results)`` as the baseline a user would otherwise use: the ratio is
what opening the store and checking it adds. Build the store first, e.g. the Fig. 5 sweep
shortened to 20 s (same 7,200 rows in 29 chunks, a few seconds to compute)::

    sed -e 's/t_end = 1000.0/t_end = 20.0/' -e 's/average_periods = 30/average_periods = 2/' \\
        examples/fig5.toml > /tmp/fig5short.toml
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
    print(f"pandas.read_parquet(results):      {t_raw * 1e3:.1f} ms  (best of {args.repeat})")
    print(f"ratio load_sweep / read_parquet: {t_load / t_raw:.2f}")


if __name__ == "__main__":
    main()
