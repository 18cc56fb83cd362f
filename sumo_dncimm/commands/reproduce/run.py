"""``sumo-dncimm reproduce``: the stages in order, their jobs fanned out, resumable.

The plan (:mod:`.plan`) is made and checked before ``DIR`` is touched. Then, holding a
lock on ``DIR``, each stage's unfinished jobs (:mod:`.jobs`) run as their own processes,
``--workers N`` at a time on this machine or on a Dask cluster (``--scheduler``), through
the executors of ``sumo-dncimm batch``. A finished job has its record
``DIR/jobs/NAME/done.json`` and is skipped by a later run; ``DIR/stages.log`` says which
jobs each run started, finished or skipped. A job that fails on bad input (exit code 2:
a recording that fails validation, say) stops the run with its one line; one that
crashes is retried once, then stops the run naming its log.

Local jobs die with the ``reproduce`` that started them (``kill -9`` included), so a
resumed run never races a job of the killed one.
"""
from __future__ import annotations

import fcntl
import json
import os
import queue
import shlex
import time
from contextlib import contextmanager
from pathlib import Path

from ... import settings
from ...common.errors import EXIT_BAD_INPUT, InputError
from ...common.files import write_json, write_text
from ...progress import LINE_INTERVAL, Progress, say
from ...reports.report import versions
from ..batch.jobs import execute
from ..batch.runner import DaskExecutor, LocalExecutor, cpu_count
from ...common.parent import PARENT_ENV
from .jobs import LOG, peak_rss_mb
from .plan import DONE, STAGE_TITLES, STAGES, Layout, compare_plan, job_names, make_plan, read_plan
from .timings import write_timings

STATUS_INTERVAL = 30.0  # [s] between lines on what the running jobs are doing
TIMEOUT_S = {"import": 3600.0, "windows": 3600.0, "train": 24 * 3600.0, "evaluate": 3600.0, "report": 3600.0}
ERROR_PREFIX = "sumo-dncimm: error: "


@contextmanager
def _locked(path: Path):
    """One ``reproduce`` per folder at a time (the lock goes with the process, kill -9 too)."""
    fh = open(path, "a")
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        fh.close()
        raise InputError("another reproduce is running on this folder", file=path.parent,
                         expected="one run per --out folder at a time") from None
    try:
        yield
    finally:
        fcntl.flock(fh, fcntl.LOCK_UN)
        fh.close()


def _log_stage(layout: Layout, line: str) -> None:
    with open(layout.stage_log, "a", encoding="utf-8") as fh:
        fh.write(f"{time.strftime('%Y-%m-%dT%H:%M:%S')} {line}\n")


def _last_line(path: Path, limit: int = 4096) -> str:
    try:
        with open(path, "rb") as fh:
            fh.seek(0, os.SEEK_END)
            fh.seek(max(0, fh.tell() - limit))
            lines = [ln for ln in fh.read().decode(errors="replace").splitlines() if ln.strip()]
        return lines[-1].strip() if lines else ""
    except OSError:
        return ""


def _error_line(output: str) -> str | None:
    """The one line of a job that stopped on bad input."""
    for line in reversed(output.splitlines()):
        if line.startswith(ERROR_PREFIX):
            return line[len(ERROR_PREFIX):]
    return None


class Runner:
    """Runs the jobs of one stage through an executor; records what it did."""

    def __init__(self, data: Path, layout: Layout, executor, local: bool, threads: int, retries: int):
        self.data, self.layout, self.executor = data, layout, executor
        self.local, self.threads, self.retries = local, threads, retries

    def job(self, name: str, stage: str) -> dict:
        env = {k: str(self.threads) for k in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")}
        if self.local:
            env[PARENT_ENV] = str(os.getpid())
        return {"name": name, "argv": ["reproduce", str(self.data), "--out", str(self.layout.out), "--job", name,
                                       "--threads", str(self.threads)],
                "out": str(self.layout.job_dir(name)), "result": DONE, "timeout_s": TIMEOUT_S[stage], "env": env}

    def run_stage(self, stage: str, names: list[str]) -> dict:
        layout = self.layout
        done_before = [n for n in names if layout.is_done(n)]
        todo = [n for n in names if n not in done_before]
        for n in done_before:
            _log_stage(layout, f"skipped {n} (finished before)")
        title = STAGE_TITLES[stage]
        if not todo:
            say(f"{title}: all {len(names)} job(s) finished before")
            return {"stage": stage, "jobs_run": 0, "elapsed_s": 0.0}
        say(f"{title}: {len(todo)} job(s) to run" + (f", {len(done_before)} finished before" if done_before else ""))
        t0, started = time.perf_counter(), time.strftime("%Y-%m-%dT%H:%M:%S")
        results: queue.Queue = queue.Queue()
        running: dict[str, int] = {}

        def submit(name: str, attempt: int) -> None:
            _log_stage(layout, f"submitted {name}" + (f" (attempt {attempt})" if attempt > 1 else ""))
            fut = self.executor.submit(self.job(name, stage), attempt)
            fut.add_done_callback(lambda f, name=name, attempt=attempt: results.put((name, attempt, f)))
            running[name] = attempt

        bar = Progress(len(names), stage, "jobs")
        bar.update(len(done_before))
        last_status = time.monotonic()
        try:
            for name in todo:
                submit(name, 1)
            while running:
                try:
                    name, attempt, fut = results.get(timeout=LINE_INTERVAL)
                except queue.Empty:
                    if time.monotonic() - last_status >= STATUS_INTERVAL:
                        last_status = time.monotonic()
                        for n in list(running)[:4]:
                            line = _last_line(layout.job_dir(n) / LOG)
                            bar.write(f"  {n}: {line[:160]}" if line else f"  {n}: starting")
                    bar.update(0)
                    continue
                del running[name]
                try:
                    res = fut.result()
                except Exception as exc:  # the task itself died (a lost Dask worker, say)
                    res = {"ok": False, "rc": None, "error": f"{type(exc).__name__}: {exc}", "output": ""}
                if res["ok"]:
                    rec = res["metrics"]
                    _log_stage(layout, f"finished {name} in {rec['wall_s']:.1f} s, peak {rec['peak_rss_mb']:.0f} MB")
                    bar.write(f"{name}: done in {rec['wall_s']:.1f} s (peak {rec['peak_rss_mb']:.0f} MB resident)")
                    bar.update()
                    continue
                line = _error_line(res.get("output", ""))
                self._keep_log(name, res)
                if res.get("rc") == EXIT_BAD_INPUT and line:
                    _log_stage(layout, f"stopped at {name}: {line}")
                    raise InputError(line)
                if attempt <= self.retries:
                    _log_stage(layout, f"failed {name} ({res['error']}); retrying")
                    bar.write(f"{name}: attempt {attempt} failed ({res['error']}); retrying")
                    submit(name, attempt + 1)
                    continue
                _log_stage(layout, f"failed {name} after {attempt} attempt(s): {res['error']}")
                raise JobFailed(f"job {name} failed after {attempt} attempt(s): {res['error']} "
                                f"(its log: {layout.out / 'logs' / (name + '.log')})")
        finally:
            bar.close(final_line=False)
        elapsed = time.perf_counter() - t0
        entry = {"stage": stage, "started": started, "elapsed_s": elapsed, "jobs_run": len(todo)}
        with open(layout.out / "phases.jsonl", "a", encoding="utf-8") as fh:
            fh.write(json.dumps(entry) + "\n")
        say(f"{title}: {len(todo)} job(s) in {elapsed / 60:.1f} min")
        return entry

    def _keep_log(self, name: str, res: dict) -> None:
        """A failed attempt's output, kept where the next attempt cannot wipe it."""
        logs = self.layout.out / "logs"
        logs.mkdir(exist_ok=True)
        write_text(logs / f"{name}.log", res.get("output") or res.get("error") or "")


class JobFailed(Exception):
    """A job that crashed on every attempt (not a user's mistake: exit code 1)."""


def command_of(data: Path, out: Path, split: str, recordings, workers, scheduler, epochs, seed, lk_ratio,
               threads) -> str:
    """This run as one command line (whatever way it was started: shell, Python, a test)."""
    argv = ["sumo-dncimm", "reproduce", str(data), "--out", str(out), "--split", split]
    if recordings:
        argv += ["--recordings", recordings]
    argv += ["--scheduler", scheduler] if scheduler else (["--workers", str(workers)] if workers else [])
    argv += ["--epochs", str(epochs), "--seed", str(seed), "--lk-ratio", f"{lk_ratio:g}", "--threads", str(threads)]
    return shlex.join(argv)


def _record_invocation(layout: Layout, command: str) -> None:
    v = ", ".join(f"{k} {x}" for k, x in versions().items())
    with open(layout.out / "commands.txt", "a", encoding="utf-8") as fh:
        fh.write(f"# {time.strftime('%Y-%m-%dT%H:%M:%S')} in {os.getcwd()} ({v})\n{command}\n")


def reproduce(data: Path, out: Path, split: str = "paper", recordings: str | None = None,
              workers: int | None = None, scheduler: str | None = None, epochs: int = 20, seed: int = 0,
              lk_ratio: float = settings.TRAIN_LK_RATIO, threads: int = 1, retries: int = 1) -> Path:
    """The paper's experiment on DATA into ``out`` (see the package docstring); returns
    the report's path. Resumes a run killed earlier in ``out``."""
    if workers is not None and scheduler:
        raise InputError("give either --workers or --scheduler, not both", column="--workers",
                         expected="--workers N (local processes) or --scheduler ADDRESS (a Dask cluster)")
    if workers is not None and workers < 1:
        raise InputError(f"--workers {workers}", column="--workers", expected="1 or more")
    data, layout = Path(data), Layout(Path(out))
    plan = make_plan(data, split, recordings, epochs, seed, lk_ratio)  # every check before DIR is touched
    if layout.out.exists() and not layout.out.is_dir():
        raise InputError("exists and is not a folder", file=layout.out, column="--out", expected="an output folder")
    if layout.plan.exists():
        compare_plan(read_plan(layout.plan), plan, layout.plan)
    elif layout.out.exists() and any(p.name != layout.lock.name for p in layout.out.iterdir()):
        raise InputError("is not empty and holds no reproduction", file=layout.out, column="--out",
                         expected="a new or empty folder, or one an earlier reproduce wrote (to resume it)")
    executor = DaskExecutor(scheduler) if scheduler else None  # a bad address: before DIR is made
    layout.out.mkdir(parents=True, exist_ok=True)
    with _locked(layout.lock):
        if not layout.plan.exists():
            write_json(layout.plan, plan)
            _log_stage(layout, f"plan written: split {plan['split']['spec']}, {len(plan['recordings'])} recordings")
        _record_invocation(layout, command_of(data, layout.out, split, recordings, workers, scheduler, epochs, seed,
                                              lk_ratio, threads))
        names = job_names(plan)
        n_jobs = max(len(v) for v in names.values())
        executor = executor or LocalExecutor(max(1, min(workers or cpu_count(), n_jobs)))
        s = plan["split"]
        say(f"reproduce: {len(plan['recordings'])} recordings of {plan['data']}; split {s['spec']}: "
            f"train {len(s['train'])}, validation {len(s['val'])}, test {len(s['test'])} ({','.join(s['test'])}); "
            f"{executor.description}; outputs in {layout.out}")
        runner = Runner(Path(plan["data"]), layout, executor, scheduler is None, threads, retries)
        _log_stage(layout, f"run started ({executor.description})")
        try:
            for stage in STAGES:
                runner.run_stage(stage, names[stage])
                write_timings(layout, plan, peak_rss_mb())
        except KeyboardInterrupt:
            executor.close(cancel=True)
            raise
        except BaseException:
            executor.close(cancel=True)
            write_timings(layout, plan, peak_rss_mb())
            raise
        executor.close()
        _log_stage(layout, "run finished")
    report = layout.out / "report.md"
    say(f"reproduce: done; {report} and report.html, tables in {layout.results / 'tables.md'}, "
        f"time and memory per stage in {layout.out / 'timings.md'}")
    return report
