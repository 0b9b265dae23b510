"""Robustness sweeps: many cases of a scenario, on local processes or a Dask cluster, stored in SQLite.

A sweep file (TOML) names a base scenario (:mod:`flexarm.scenario`), the
columns (controllers) to compare, the parameters to vary and how, the number
of cases and a seed::

    [sweep]
    name = "payload-and-friction"
    scenario = "paper"                  # a packaged scenario or a path (relative to this file)
    cases = 1000
    seed = 1
    columns = ["SFC", "SFC+ESO", "SFC+SMO"]
    # max_rows = 1000000                # optional: the most cases x columns allowed (MAX_ROWS)

    [override.scenario]                 # optional: keys of the scenario replaced for every case
    periods = 1

    [vary.payload_mass]                 # one table per varied parameter (see PARAMETERS)
    distribution = "uniform"            # uniform, normal, log-uniform, grid or list
    low = 0.5                           # relative = true (default): factors of the scenario's value
    high = 2.0

Every number of ``[sweep]`` and ``[vary.*]`` must be finite (TOML allows
``inf`` and ``nan``); ``[override.*]`` keys are checked by the scenario.

Case ``k`` draws its values from a generator seeded by (sweep seed, k) alone,
so a case computes the same wherever and whenever it runs; grid parameters
are laid out as a full factorial over the case index, and every case also
gets its own sensor-noise seed. :func:`run_case` computes one case (every
column) and is what local processes and Dask workers run. Results go to
SQLite, one row per (case, column), committed case by case
(:class:`ResultsStore`): re-running resumes, nothing finished is lost to a
crash, an interrupt or a lost worker, and a results file made from another
sweep file is refused.

The modules, by concern: :mod:`~flexarm.sweep.spec` (the sweep file, each
case's values and seed), :mod:`~flexarm.sweep.case` (one case, every
column), :mod:`~flexarm.sweep.store` (the SQLite results store),
:mod:`~flexarm.sweep.run` (:func:`run_sweep`), :mod:`~flexarm.sweep.local`
(the process pool), :mod:`~flexarm.sweep.cluster` (the Dask path and its
worker settings), :mod:`~flexarm.sweep.fingerprint` (the code fingerprint)
and :mod:`~flexarm.sweep.reporting` (``flexarm sweep-report``).
"""

from .case import case_rows, run_case
from .cluster import DASK_WORKER_CONFIG_FILE, dask_worker_config
from .cluster import _worker_facts as _worker_facts  # tests ask a worker for its facts
from .fingerprint import code_fingerprint
from .reporting import report
from .run import check_execution, run_sweep
from .spec import DISTRIBUTIONS, PARAMETERS, SweepSpec, apply_values, case_values, load_sweep, parse_sweep
from .store import ResultsStore

__all__ = [
    "DASK_WORKER_CONFIG_FILE",
    "DISTRIBUTIONS",
    "PARAMETERS",
    "ResultsStore",
    "SweepSpec",
    "apply_values",
    "case_rows",
    "case_values",
    "check_execution",
    "code_fingerprint",
    "dask_worker_config",
    "load_sweep",
    "parse_sweep",
    "report",
    "run_case",
    "run_sweep",
]
