# Dask settings for a cluster that runs flexarm sweeps.
#
# `flexarm dask-config` prints this file. Put it where Dask reads its
# configuration on every machine that runs a scheduler or a worker, before
# they start:
#
#     mkdir -p ~/.config/dask && flexarm dask-config > ~/.config/dask/flexarm.yaml
#
# (or /etc/dask/, or the folder $DASK_CONFIG names: bake it into a container
# image there), then restart the workers that already run. For a cluster
# started from Python:
#
#     from flexarm.sweep import dask_worker_config
#     with dask.config.set(dask_worker_config()):
#         cluster = distributed.LocalCluster(...)
#
# (only the workers started inside the `with` get them: not the ones a later
# scale() or adapt() starts).
#
# Without it a sweep runs the same cases to the same numbers, only slower:
# `benchmarks/sweep.py` times both on a 2-worker LocalCluster. The settings
# change how much Dask's own bookkeeping takes from the cases, nothing in the
# results. `flexarm sweep --scheduler` warns when the workers run without the
# first two.
distributed:
  nanny:
    pre-spawn-environ:
      # Dask sets MALLOC_TRIM_THRESHOLD_=65536 in each worker. Setting the trim
      # threshold (like M_TOP_PAD, M_MMAP_THRESHOLD or M_MMAP_MAX) stops glibc's
      # adaptive mmap threshold, which then stays at 128 KiB, so every array of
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
      # Each nanny reads its worker's memory from /proc every 100 ms by default,
      # and the worker checks its spill and pause limits as often; a sweep case
      # holds tens of MB, so once a second is plenty (a runaway task is then
      # caught at its memory limit up to a second later).
      monitor-interval: 1s
  admin:
    system-monitor:
      # CPU, memory and network sampling in the scheduler and each worker
      # (default every 500 ms).
      interval: 2s
