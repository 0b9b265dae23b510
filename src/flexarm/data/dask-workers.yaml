# Dask settings for a cluster that runs flexarm sweeps.
#
# `flexarm dask-config` prints this file. Put it where Dask reads its
# configuration on every machine that runs a scheduler or a worker, before
# they start:
#
#     mkdir -p ~/.config/dask && flexarm dask-config > ~/.config/dask/flexarm.yaml
#
# or, for a cluster started from Python:
#
#     with dask.config.set(flexarm.sweep.dask_worker_config()):
#         cluster = distributed.LocalCluster(...)
#
# Without it a sweep runs the same cases to the same numbers, only slower:
# `benchmarks/sweep.py` times both on a 2-worker LocalCluster. The settings
# change how much Dask's own bookkeeping takes from the cases, nothing in the
# results. `flexarm sweep --scheduler` warns when the workers run without the
# first two.
distributed:
  nanny:
    pre-spawn-environ:
      # Dask sets MALLOC_TRIM_THRESHOLD_=65536 in each worker. Setting any glibc
      # malloc threshold fixes the mmap threshold at 128 KiB, so every array of
      # (10001, 2) float64 or more (one 20 s record at 500 Hz for two links) is
      # mmapped, page-faulted and unmapped afresh. A case allocates over a hundred of
      # them. null leaves glibc's adaptive threshold alone.
      MALLOC_TRIM_THRESHOLD_: null
  worker:
    profile:
      # The statistical profiler wakes every 10 ms and takes the GIL from the
      # task to sample its stack.
      enabled: false
    memory:
      # Each nanny reads its worker's memory from /proc every 100 ms by default;
      # a sweep case holds tens of MB, so once a second is plenty.
      monitor-interval: 1s
  admin:
    system-monitor:
      # CPU, memory and network sampling in the scheduler and each worker
      # (default every 500 ms).
      interval: 2s
