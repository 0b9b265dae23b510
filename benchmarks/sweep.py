"""Speed of a robustness sweep: local processes, a 2-worker Dask LocalCluster, and a bare loop.

Run: ``python benchmarks/sweep.py [--cases 1000] [--bare 40] [--workers 2]``.
The sweep: the packaged ``paper`` scenario (20 s at 500 Hz, 2 modes per link),
columns SFC, SFC+ESO and SFC+SMO, payload mass, hub friction, link stiffness
and disturbance amplitude drawn per case.

Rows (same process, same cases):

* bare loop: :func:`flexarm.sweep.run_case` called in this process on the
  first ``--bare`` cases, no storage: the cost of a case itself;
* local processes: ``flexarm sweep`` without a scheduler (``--workers``
  spawned processes, results committed to SQLite case by case);
* Dask LocalCluster: the same, submitted to a ``dask.distributed``
  LocalCluster of ``--workers`` single-threaded worker processes on
  loopback (its start-up time reported apart).

Overhead = (wall time x workers / cases) / (bare time per case) - 1: what the
parallel path costs per case beyond the work itself, start-up included.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from flexarm.sweep import ResultsStore, parse_sweep, run_case, run_sweep

SWEEP = """
[sweep]
name = "benchmark"
scenario = "paper"
cases = {cases}
seed = 2026
columns = ["SFC", "SFC+ESO", "SFC+SMO"]

[vary.payload_mass]
distribution = "uniform"
low = 0.5
high = 2.0

[vary.viscous_friction]
distribution = "log-uniform"
low = 0.5
high = 2.0

[vary.coulomb_friction]
distribution = "uniform"
low = 0.5
high = 1.5

[vary.stiffness]
distribution = "normal"
mean = 1.0
std = 0.1

[vary.disturbance]
distribution = "uniform"
low = 0.5
high = 1.5
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=1000)
    ap.add_argument("--bare", type=int, default=40, help="cases in the bare loop (default 40)")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    text = SWEEP.format(cases=args.cases)
    with tempfile.TemporaryDirectory() as tmp:
        src = str(Path(tmp) / "sweep.toml")
        Path(src).write_text(text)
        spec = parse_sweep(text, src, Path(tmp))
        ncol = len(spec.columns)
        run_case(text, src, tmp, 0)  # compile / load caches before timing
        t0 = time.perf_counter()
        for c in range(args.bare):
            run_case(text, src, tmp, c)
        bare = (time.perf_counter() - t0) / args.bare

        store = ResultsStore(Path(tmp) / "local.sqlite", spec)
        t0 = time.perf_counter()
        run_sweep(spec, store, workers=args.workers, progress=False)
        local = time.perf_counter() - t0
        n_local = len(store.rows())
        store.close()

        from distributed import LocalCluster

        t0 = time.perf_counter()
        cluster = LocalCluster(
            n_workers=args.workers,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
        )
        startup = time.perf_counter() - t0
        store = ResultsStore(Path(tmp) / "dask.sqlite", spec)
        t0 = time.perf_counter()
        run_sweep(spec, store, scheduler=cluster.scheduler_address, progress=False)
        dask = time.perf_counter() - t0
        n_dask = len(store.rows())
        store.close()
        cluster.close()

    N, W = args.cases, args.workers
    print(f"sweep: {N} cases x {ncol} columns = {N * ncol} runs of 20 s, {W} workers\n")
    print("| path | wall (s) | runs/s | s per case per worker | overhead vs bare |")
    print("|---|---|---|---|---|")
    label = f"bare loop, 1 process ({args.bare} cases)"
    print(f"| {label} | {bare * args.bare:.1f} | {ncol / bare:.1f} | {bare:.3f} | (baseline) |")
    for name, wall, n in (("local processes", local, n_local), ("Dask LocalCluster", dask, n_dask)):
        per = wall * W / N
        print(f"| {name} | {wall:.1f} | {n / wall:.1f} | {per:.3f} | {100 * (per / bare - 1):+.1f} % |")
    print(f"\nDask LocalCluster start-up (not in its wall time): {startup:.1f} s")
    print(f"rows stored: local {n_local}, Dask {n_dask} (expected {N * ncol} each)")


if __name__ == "__main__":
    main()
