"""``sumo-dncimm reproduce DATA --out DIR``: the paper's experiment from the released highD
folder, in one command.

Stages, each a set of jobs run as their own processes (:mod:`.jobs`), ``--workers`` at a
time or on a Dask cluster (:mod:`.run`):

1. **import**: validate every recording of DATA (or ``--recordings``) and import it
   (road frame, labels, SUMO network and routes) into ``DIR/work/XX``; a recording that
   fails validation stops the run here, before any training, with its file, line and
   column;
2. **windows**: the training samples and their 1 s windows, one recording at a time, saved
   as parts that training reads per batch (:mod:`sumo_dncimm.training.store`);
3. **train**: DNC-IMM, Likelihood-only, Transition-only, No Neural IMM and the direct
   classifier on the split's training recordings (best on validation);
4. **evaluate**: every model over every frame of every test recording;
5. **report**: the models scored on all test recordings together, the paper-style
   tables, the paper's figures, ``report.md`` / ``report.html``, time and memory per stage.

The split (``--split``, :mod:`.plan`) and the recordings are decided before ``DIR`` is
touched and written to ``DIR/reproduce.json``; a rerun on ``DIR`` resumes: finished jobs
(with ``DIR/jobs/NAME/done.json``) are not run again, and a rerun with another DATA,
split or options is refused.
"""
from .plan import MODELS, make_plan, parse_split

# The rest on first use: a job process imports .jobs alone, without the runner's and the
# report's imports (torch, matplotlib: ~300 MB resident in every job).
_LAZY = {"run_job": ".jobs", "JobFailed": ".run", "reproduce": ".run"}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

__all__ = ["JobFailed", "MODELS", "make_plan", "parse_split", "reproduce", "run_job"]
