"""Speed of a robustness sweep: local processes, a 2-worker Dask LocalCluster, and a bare loop.

Run: ``python benchmarks/sweep.py [--cases 1000] [--bare 40] [--workers 2]``.
The sweep: the packaged ``paper`` scenario (20 s at 500 Hz, 2 modes per link),
columns SFC, SFC+ESO and SFC+SMO, payload mass, hub friction, link stiffness
and disturbance amplitude drawn per case.

Rows (same process, same cases):

* bare loop: :func:`flexarm.sweep.run_case` called in this process on
  ``--bare`` of the cases, evenly spread over them, no storage: the cost of a
  case itself;
* local processes: ``flexarm sweep`` without a scheduler (``--workers``
  spawned processes, results committed to SQLite case by case);
* Dask LocalCluster, Dask's defaults: the same, submitted to a
  ``dask.distributed`` LocalCluster of ``--workers`` single-threaded worker
  processes on loopback (its start-up time reported apart);
* Dask LocalCluster, flexarm's settings: the same again, the cluster started
  under :func:`flexarm.sweep.dask_worker_config` (``flexarm dask-config``:
  no glibc malloc threshold in the workers, no worker profiler, slower
  monitors). Both Dask runs store the same numbers; only the time differs.

Overhead = (wall time x workers / cases) / (bare time per case) - 1: what the
parallel path costs per case beyond the work itself, start-up included.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
import warnings
from pathlib import Path

from flexarm.errors import PerformanceWarning
from flexarm.sweep import ResultsStore, dask_worker_config, parse_sweep, run_case, run_sweep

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
        sample = range(0, args.cases, max(1, args.cases // args.bare))[: args.bare]  # spread over all
        t0 = time.perf_counter()
        for c in sample:
            run_case(text, src, tmp, c)
        bare = (time.perf_counter() - t0) / len(sample)

        store = ResultsStore(Path(tmp) / "local.sqlite", spec)
        t0 = time.perf_counter()
        run_sweep(spec, store, workers=args.workers, progress=False)
        local = time.perf_counter() - t0
        local_rows = store.rows()
        n_local = len(local_rows)
        store.close()

        import dask
        from distributed import LocalCluster

        dask_rows = []
        flexarm_settings = dask_worker_config()
        dask_defaults = {  # the same keys at Dask's defaults, whatever this machine's config files say
            "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": 65536,
            "distributed.worker.profile.enabled": True,
            "distributed.worker.memory.monitor-interval": "100ms",
            "distributed.admin.system-monitor.interval": "500ms",
        }
        assert dask_defaults.keys() == flexarm_settings.keys()
        for label, config in (("Dask's defaults", dask_defaults), ("flexarm's settings", flexarm_settings)):
            environ = dict(os.environ)  # a nanny leaks its pre-spawn variables into our environment
            with dask.config.set(config):
                t0 = time.perf_counter()
                cluster = LocalCluster(
                    n_workers=args.workers,
                    threads_per_worker=1,
                    processes=True,
                    host="127.0.0.1",
                    dashboard_address=None,
                )
                startup = time.perf_counter() - t0
                store = ResultsStore(Path(tmp) / f"dask-{len(dask_rows)}.sqlite", spec)
                t0 = time.perf_counter()
                with warnings.catch_warnings():
                    # Dask's defaults warn (that is the point); flexarm's settings must not
                    action = "ignore" if config is dask_defaults else "error"
                    warnings.simplefilter(action, PerformanceWarning)
                    run_sweep(spec, store, scheduler=cluster.scheduler_address, progress=False)
                wall = time.perf_counter() - t0
                rows = store.rows()
                store.close()
                cluster.close()
            os.environ.clear()  # else the next cluster's workers inherit MALLOC_TRIM_THRESHOLD_
            os.environ.update(environ)
            dask_rows.append((f"Dask LocalCluster, {label}", wall, len(rows), startup, rows))
        same = _metrics(local_rows) == _metrics(dask_rows[0][4]) == _metrics(dask_rows[1][4])

    N, W = args.cases, args.workers
    print(f"sweep: {N} cases x {ncol} columns = {N * ncol} runs of 20 s, {W} workers\n")
    print("| path | wall (s) | runs/s | s per case per worker | overhead vs bare |")
    print("|---|---|---|---|---|")
    label = f"bare loop, 1 process ({len(sample)} cases)"
    print(f"| {label} | {bare * len(sample):.1f} | {ncol / bare:.1f} | {bare:.3f} | (baseline) |")
    paths = [("local processes", local, n_local)] + [r[:3] for r in dask_rows]
    for name, wall, n in paths:
        per = wall * W / N
        print(f"| {name} | {wall:.1f} | {n / wall:.1f} | {per:.3f} | {100 * (per / bare - 1):+.1f} % |")
    print()
    for name, _, _, startup, _ in dask_rows:
        print(f"{name}: start-up {startup:.1f} s (not in its wall time)")
    counts = ", ".join(f"{name} {n}" for name, _, n in paths)
    print(f"rows stored: {counts} (expected {N * ncol} each)")
    print(f"all three paths stored the same metrics, case by case: {same}")


def _metrics(rows: list[dict]) -> dict:
    return {(r["case_id"], r["column"]): (r["status"], r["metrics"]) for r in rows}


if __name__ == "__main__":
    main()
