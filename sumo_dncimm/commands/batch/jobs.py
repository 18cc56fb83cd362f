"""One attempt of one run, as a subprocess: ``python -m sumo_dncimm.cli cosim ...``.

This is the function that executes on a worker, local or on a Dask cluster. It takes
and returns plain dicts (picklable, no project objects), starts the run in its own
process (libsumo holds one simulation per process; a crash or a leak stays there),
and sends back the exit status, the output and the run's ``metrics.json`` (or the JSON
file ``job["result"]`` names: ``reproduce``'s jobs send their records), so the
batch's table is complete even where the workers' disks are not shared.
"""
from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

OUTPUT_LIMIT = 200_000  # [characters] of a run's output sent back (the tail)
TERM_GRACE_S = 60.0  # [s] a run past its timeout gets SIGTERM (a clean end) and this long before SIGKILL


def execute(job: dict, attempt: int) -> dict:
    """Run ``job`` (:meth:`Job.to_dict`) once; never raises for a failed run."""
    out = Path(job["out"])
    if out.exists():  # a failed earlier attempt must not leave log parts behind
        shutil.rmtree(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "-m", "sumo_dncimm.cli", *job["argv"]]
    env = {**os.environ, **job.get("env", {})}
    start = time.time()
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env, text=True,
                            errors="replace")
    try:
        output, _ = proc.communicate(timeout=job["timeout_s"])
        rc, error = proc.returncode, None
    except subprocess.TimeoutExpired:
        # SIGTERM first: the run closes its log, faults.csv and a run.json that says how far
        # it got (cosim/signals.py); SIGKILL only if it does not end within TERM_GRACE_S.
        proc.terminate()
        try:
            output, _ = proc.communicate(timeout=TERM_GRACE_S)
            how = "stopped with SIGTERM"
        except subprocess.TimeoutExpired:
            proc.kill()
            output, _ = proc.communicate()
            how = f"killed: no clean end {TERM_GRACE_S:g} s after SIGTERM"
        rc, error = None, f"timed out after {job['timeout_s'] / 60:g} min ({how})"
    except BaseException:  # the batch itself is stopped: so is its run
        proc.kill()
        proc.wait()
        raise
    wall = time.perf_counter() - t0
    metrics = None
    metrics_file = out / job.get("result", "metrics.json")  # the file that says the run finished
    if rc == 0 and metrics_file.exists():
        metrics = json.loads(metrics_file.read_text())
    if error is None and rc != 0:
        lines = [ln for ln in output.strip().splitlines() if ln.strip()]
        error = f"exit code {rc}: {lines[-1] if lines else 'no output'}"
    elif error is None and metrics is None:
        error = f"finished without {metrics_file.name}"
    return {"name": job["name"], "attempt": attempt, "ok": metrics is not None, "rc": rc, "error": error,
            "wall_s": wall, "started": time.strftime("%Y-%m-%dT%H:%M:%S", time.localtime(start)),
            "host": socket.gethostname(), "command": " ".join(cmd[1:]), "metrics": metrics,
            "output": output[-OUTPUT_LIMIT:]}
