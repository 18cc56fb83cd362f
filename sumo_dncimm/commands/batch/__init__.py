"""``sumo-dncimm batch SPEC.toml``: many co-simulation runs, fanned out, merged.

A batch is replays of imported recordings and free-traffic runs (networks x demands x
seeds), each for one or more models. Every run is its own subprocess,
``python -m sumo_dncimm.cli cosim ...`` (libsumo holds one simulation per process, and
threads would not help), so a crash stays inside its run. A failed run is logged and
retried once (``retries``), and the batch goes on without it.

Where runs execute:

* locally (default): ``--workers N`` processes at a time (default: the CPUs);
* on a Dask cluster: ``--scheduler tcp://HOST:8786`` submits the same runs to
  ``dask.distributed.Client(ADDRESS)``. Start workers with one thread per run they
  should hold at once, e.g. ``dask worker tcp://HOST:8786 --nworkers 1 --nthreads 16``
  on a 16-core machine. The workers need this package installed and the spec's paths
  (recordings, models, the out folder) on a filesystem they share with you; metrics
  come back over the wire, so the merged table is complete either way.

Outputs in the ``out`` folder: ``runs/<run>/`` (each run's log, metrics, report),
``logs/<run>.attempt<k>.log``, the merged table ``batch.csv`` and ``batch.md``,
``batch.json`` (jobs, attempts, timings) and ``report.md`` / ``report.html``.

The spec (TOML; this is ``docs/batch-example.toml``)::

    # A batch for `sumo-dncimm batch docs/batch-example.toml [--workers N | --scheduler ADDRESS]`.
    #
    # It expands to one co-simulation run per combination below; each run is its own
    # `python -m sumo_dncimm.cli cosim ...` process writing OUT/runs/<run name>/.
    # Relative paths are relative to this file. Every key is optional unless marked.

    [batch]
    name = "density-study"        # default: the file name
    out = "batch-density-study"   # output folder (default: <file name>-out beside this file)
    retries = 1                   # extra attempts of a failed run (default 1)
    timeout_minutes = 120         # a run still going after this is stopped and counts as failed
    threads_per_run = 1           # torch/BLAS threads in each run (default 1: one core per SUMO)

    [models]                      # name = model file; runs are made for every model unless a group says
    shipped = "shipped"           # "shipped" = the model that comes with sumo-dncimm
    likelihood-only = "../sumo_dncimm/pretrained/variant-likelihood-only.pt"

    [[replay]]                    # replays of imported recordings (sumo-dncimm import)
    data = "../dncimm-demo/work"  # required: an import folder (or one recording folder in it)
    recordings = "01-02"          # like --recordings; default: every recording in data
    compare_offline = true        # also evaluate offline and report the difference (default false)
    neighbours = "geometry"       # or "sumo" (SUMO's getLeader/getNeighbors)
    models = ["shipped"]          # default: all of [models]

    [[free]]                      # SUMO's own drivers on a shipped network
    network = "highway3x3"        # or networks = ["highway2x2", "highway3x3"]
    demands = [1000, 2000, 3000]  # required: vehicles per hour per carriageway (or demand = 2000)
    minutes = 5                   # minutes after the 2-minute warm-up (default 5)
    seeds = [0, 1]                # or seed = 0 (default 0)
    sublane = true                # SUMO's sublane lane-change model (default true)
"""
from .runner import BatchResult, run_batch
from .spec import BatchSpec, Job, load_spec

__all__ = ["BatchResult", "BatchSpec", "Job", "load_spec", "run_batch"]
