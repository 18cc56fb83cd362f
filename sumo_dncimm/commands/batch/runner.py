"""Fan a batch's runs out over local processes or a Dask cluster, retry failures once,
merge the results.

Both executors run :func:`sumo_dncimm.commands.batch.jobs.execute` (each attempt its own
``python -m sumo_dncimm.cli cosim`` subprocess). Locally a thread pool of ``workers``
threads starts the subprocesses (the threads only wait on them); with ``scheduler`` the
same function is submitted to ``dask.distributed.Client(scheduler)``, one task per
attempt, and runs wherever the cluster places it. Results come back to one queue; a
failed attempt is logged and submitted again up to ``retries`` times; the batch
goes on either way.
"""
from __future__ import annotations

import os
import queue
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from ... import settings
from ...common.errors import InputError
from ...common.files import atomic_write, write_json, write_text
from ...evaluation.metrics import Metrics
from ...progress import LINE_INTERVAL, Progress
from ...reports.tables import horizon_columns, lane_changes_scored
from .jobs import execute
from .report import batch_report
from .spec import BatchSpec, load_spec

TABLE_COLUMNS = ["job", "kind", "model", "recording", "network", "demand_veh_per_h", "minutes", "seed",
                 "status", "attempts", "wall_s", "host"]


def cpu_count() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


class LocalExecutor:
    """Threads that each start and wait on one subprocess at a time."""

    def __init__(self, workers: int):
        self.workers = workers
        self.pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="batch")
        self.description = f"local, {workers} process{'es' if workers > 1 else ''} at a time"

    def submit(self, job: dict, attempt: int):
        return self.pool.submit(execute, job, attempt)

    def close(self, cancel: bool = False) -> None:
        self.pool.shutdown(wait=not cancel, cancel_futures=cancel)


class DaskExecutor:
    """Tasks on a Dask distributed cluster (one task per attempt)."""

    def __init__(self, address: str):
        from distributed import Client  # heavy, and only for clusters

        try:
            self.client = Client(address, timeout="30s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise InputError(f"cannot reach the Dask scheduler ({type(exc).__name__}: {exc})", column="--scheduler",
                             expected="the address of a running scheduler, e.g. tcp://10.0.0.5:8786") from None
        info = self.client.scheduler_info()
        workers = info.get("workers", {})
        threads = sum(w.get("nthreads", 1) for w in workers.values())
        self.description = f"Dask scheduler {address}: {len(workers)} worker(s), {threads} thread(s)"

    def submit(self, job: dict, attempt: int):
        # pure=False: a retry is a new task, not the cached result of the failed one
        return self.client.submit(execute, job, attempt, pure=False, key=f"{job['name']}-attempt{attempt}-{time.time_ns()}")

    def close(self, cancel: bool = False) -> None:
        self.client.close()


@dataclass
class BatchResult:
    table: pd.DataFrame
    attempts: list[dict] = field(default_factory=list)
    wall_s: float = 0.0
    executor: str = ""
    out: Path | None = None

    @property
    def failed(self) -> list[str]:
        return self.table.loc[self.table["status"] != "ok", "job"].tolist()


def metric_columns(metrics_json: dict | None) -> dict:
    """The merged table's metric columns of one run (names as sweep.csv's where shared),
    from the run's metrics.json as it came back."""
    if not metrics_json:
        return {}
    metrics = Metrics.from_dict(metrics_json)
    row = {}
    run = metrics.run or {}
    for k in ("density_veh_per_km_lane", "mean_vehicles"):
        if k in run:
            row[k] = run[k]
    row["lane_changes_scored"] = lane_changes_scored(metrics)
    cols = horizon_columns(metrics)
    wish = {k: cols.pop(k) for k in list(cols) if k.startswith("sumo_wish")}
    row.update(cols)
    row["macro_f1_2_3s"] = metrics.macro_f1_2_3s
    row["mean_macro_f1"] = metrics.mean_macro_f1
    row.update(wish)
    if metrics.consistency is not None:
        row["offline_max_abs_diff_macro_f1"] = max(v["abs_diff"] for v in metrics.consistency["macro_f1"].values())
    row["model_sha256"] = (metrics.model or {}).get("sha256")
    row["hook_us_per_vehicle_step"] = run.get("hook_us_per_vehicle_step")
    row["real_time_factor"] = run.get("real_time_factor")
    return row


def _write_log(out: Path, res: dict) -> Path:
    path = out / "logs" / f"{res['name']}.attempt{res['attempt']}.log"
    head = (f"# {res['command']}\n# host {res['host']}, started {res['started']}, {res['wall_s']:.1f} s, "
            f"exit code {res['rc']}{', ' + res['error'] if res['error'] else ''}\n")
    write_text(path, head + (res.get("output") or ""))
    return path


def run_batch(spec: BatchSpec | Path, workers: int | None = None, scheduler: str | None = None,
              out: Path | None = None, quiet: bool = False) -> BatchResult:
    """Run every job of ``spec`` (a :class:`BatchSpec` or a TOML path); write the merged
    table (``batch.csv``, ``batch.md``), ``batch.json`` and the report into the batch's
    out folder; return the result. Failed runs are in the table with status 'failed'."""
    if not isinstance(spec, BatchSpec):
        spec = load_spec(Path(spec), out)
    if workers is not None and workers < 1:
        raise InputError(f"--workers {workers}", column="--workers", expected="1 or more")
    jobs = [j.to_dict() for j in spec.jobs]
    spec.out.mkdir(parents=True, exist_ok=True)
    if scheduler:
        executor = DaskExecutor(scheduler)
    else:
        executor = LocalExecutor(max(1, min(workers or cpu_count(), len(jobs))))
    results: queue.Queue = queue.Queue()
    final: dict[str, dict] = {}
    attempts: list[dict] = []
    t0 = time.perf_counter()
    bar = Progress(len(jobs), f"batch {spec.name}", "runs")
    say = (lambda line: None) if quiet else bar.write
    say(f"batch {spec.name}: {len(jobs)} run(s) on {executor.description}; outputs in {spec.out}")

    def submit(job: dict, attempt: int) -> None:
        fut = executor.submit(job, attempt)
        fut.add_done_callback(lambda f, job=job, attempt=attempt: results.put((job, attempt, f)))

    running = 0
    try:
        for job in jobs:
            submit(job, 1)
            running += 1
        while running:
            try:
                job, attempt, fut = results.get(timeout=LINE_INTERVAL)
            except queue.Empty:
                bar.update(0)  # a periodic line while long runs go on
                continue
            running -= 1
            try:
                res = fut.result()
            except Exception as exc:  # the task itself died (e.g. a killed Dask worker)
                res = {"name": job["name"], "attempt": attempt, "ok": False, "rc": None,
                       "error": f"{type(exc).__name__}: {exc}", "wall_s": float("nan"), "started": "",
                       "host": "?", "command": " ".join(job["argv"]), "metrics": None, "output": ""}
            log = _write_log(spec.out, res)
            attempts.append({k: v for k, v in res.items() if k not in ("output", "metrics")} | {"log": str(log)})
            if res["ok"]:
                final[job["name"]] = res
                m = res["metrics"]["horizons"].get(str(settings.HEADLINE_HORIZON_S), {})  # JSON as it came
                say(f"[{len(final)}/{len(jobs)}] {job['name']}: ok in {res['wall_s']:.1f} s "
                    f"(attempt {attempt}; macro F1 @{settings.HEADLINE_HORIZON_S} s {m.get('macro_f1', float('nan')):.3f})")
            elif attempt <= spec.retries:
                say(f"{job['name']}: attempt {attempt} failed ({res['error']}); retrying (log: {log})")
                submit(job, attempt + 1)
                running += 1
                continue
            else:
                final[job["name"]] = res
                say(f"[{len(final)}/{len(jobs)}] {job['name']}: FAILED after {attempt} attempt(s): {res['error']} "
                    f"(log: {log})")
            n_ok = sum(r["ok"] for r in final.values())
            bar.set_postfix(f"ok {n_ok}, failed {len(final) - n_ok}")
            bar.update()
    except KeyboardInterrupt:
        executor.close(cancel=True)
        raise
    finally:
        bar.close()
    executor.close()
    wall = time.perf_counter() - t0
    rows = []
    for job in jobs:  # spec order, whatever order they finished in
        res = final[job["name"]]
        n_att = sum(a["name"] == job["name"] for a in attempts)
        p = job["params"]
        rows.append({"job": job["name"], "kind": job["kind"], "model": p.get("model"),
                     "recording": p.get("recording"), "network": p.get("network"),
                     "demand_veh_per_h": p.get("demand_veh_per_h"), "minutes": p.get("minutes"),
                     "seed": p.get("seed"), "status": "ok" if res["ok"] else "failed", "attempts": n_att,
                     "wall_s": res["wall_s"], "host": res["host"], "error": res["error"],
                     **metric_columns(res["metrics"])})
    table = pd.DataFrame(rows)
    result = BatchResult(table, attempts, wall, executor.description, spec.out)
    _write_outputs(spec, result)
    n_fail = len(result.failed)
    say(f"batch {spec.name}: {len(jobs) - n_fail} ok, {n_fail} failed, in {wall:.1f} s; "
        f"table {spec.out / 'batch.csv'}, report {spec.out / 'report.html'}")
    return result


def _write_outputs(spec: BatchSpec, result: BatchResult) -> None:
    out = spec.out
    with atomic_write(out / "batch.csv") as tmp:
        result.table.to_csv(tmp, index=False)
    data = {"spec": str(spec.path), "spec_sha256": spec.sha256, "name": spec.name, "executor": result.executor,
            "wall_s": result.wall_s, "retries": spec.retries, "threads_per_run": spec.threads_per_run,
            "models": {k: str(v) for k, v in spec.models.items()}, "jobs": [j.to_dict() for j in spec.jobs],
            "attempts": result.attempts}
    write_json(out / "batch.json", data, default=str)
    batch_report(spec, result)
