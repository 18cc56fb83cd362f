"""reproduce end to end on six generated highD-shaped recordings: killed (SIGKILL) in the
middle of training, run again and stopped (SIGTERM) in the middle of evaluation, run a
third time, it finishes without redoing a finished job and its outputs are complete; its DNC-IMM scores are those of `evaluate` on the same model and
test recordings; its evaluation and report redone on a Dask cluster are the same. A
recording that fails validation stops it before any training, naming file, line and
column."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from sumo_dncimm.cli import main
from sumo_dncimm.commands.reproduce.plan import MODELS, Layout

from highd_rows import write_recording

pytestmark = [pytest.mark.slow, pytest.mark.sumo]

SPLIT = "recordings:01,02,03,06/04/05"  # 05 has the most lane changes of this set: the test recording
ARGS = ["--split", SPLIT, "--epochs", "3", "--seed", "1"]


@pytest.fixture(scope="module")
def highd6(tmp_path_factory) -> Path:
    """Six 1-minute recordings at the locations of highD's 01-06 (2, 2, 2, 3, 3, 3)."""
    from sumo_dncimm.generator import generate

    out = tmp_path_factory.mktemp("highd6")
    generate(out, recordings=6, minutes=1.0, locations="highd", seed=3, demand=None)
    return out


def _cli(data: Path, out: Path, *executor: str) -> list[str]:
    return [sys.executable, "-m", "sumo_dncimm.cli", "reproduce", str(data), "--out", str(out), *ARGS,
            *(executor or ("--workers", "2"))]


def _jobs_alive(out: Path) -> list[int]:
    """Processes still running a job of this reproduction."""
    alive = []
    for proc in Path("/proc").iterdir():
        if proc.name.isdigit():
            try:
                cmd = (proc / "cmdline").read_bytes().split(b"\0")
            except OSError:
                continue
            if b"--job" in cmd and str(out).encode() in cmd:
                alive.append(int(proc.name))
    return alive


def _done(layout: Layout) -> dict[str, float]:
    return {p.parent.name: p.stat().st_mtime_ns for p in layout.jobs.glob("*/done.json")}


def _interrupt(highd6: Path, layout: Layout, after: str, sig: int) -> None:
    """Start reproduce, and send ``sig`` to it (alone, not its jobs) as soon as this run's
    stages.log says a job whose name starts with ``after`` finished; its jobs must die with it."""
    skip = len(layout.stage_log.read_text().splitlines()) if layout.stage_log.exists() else 0
    proc = subprocess.Popen(_cli(highd6, layout.out), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)
    deadline = time.monotonic() + 900
    while time.monotonic() < deadline and proc.poll() is None:
        if layout.stage_log.exists() and any(f"finished {after}" in ln
                                              for ln in layout.stage_log.read_text().splitlines()[skip:]):
            break
        time.sleep(0.2)
    assert proc.poll() is None, proc.stderr.read().decode()
    os.kill(proc.pid, sig)
    assert proc.wait() == -sig
    deadline = time.monotonic() + 20  # a job still importing dies when it gets to its first line
    while _jobs_alive(layout.out) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert _jobs_alive(layout.out) == []


def _skipped_not_rerun(log: list[str], names) -> None:
    for name in names:
        assert any(ln.endswith(f"skipped {name} (finished before)") for ln in log), name
        assert not any(f"submitted {name}" in ln for ln in log), name


def test_killed_during_training_resumes_without_redoing(highd6, tmp_path):
    out = tmp_path / "run"
    layout = Layout(out)
    _interrupt(highd6, layout, "train-", signal.SIGKILL)
    before = _done(layout)
    trained = sorted(n for n in before if n.startswith("train-"))
    assert 1 <= len(trained) < len(MODELS)  # killed in the middle of training
    assert all(f"import-{r}" in before for r in ("01", "02", "03", "04", "05", "06"))
    assert not (out / "report.md").exists()
    models_before = {p.name: p.stat().st_mtime_ns for p in layout.models.glob("*.pt")}
    lines_before = len(layout.stage_log.read_text().splitlines())

    # run 2: stopped with SIGTERM in the middle of evaluation
    _interrupt(highd6, layout, "eval-", signal.SIGTERM)
    middle = _done(layout)
    assert {n: middle[n] for n in before} == before
    assert all(f"train-{v}" in middle for v in MODELS)
    evals = sorted(n for n in middle if n.startswith("eval-"))
    assert 1 <= len(evals) < len(MODELS) and "report" not in middle
    assert not (out / "report.md").exists()
    second = layout.stage_log.read_text().splitlines()[lines_before:]
    _skipped_not_rerun(second, before)
    assert any("submitted train-" in ln for ln in second)
    lines_middle = len(layout.stage_log.read_text().splitlines())

    # run 3: to the end
    res = subprocess.run(_cli(highd6, out), capture_output=True, text=True, timeout=900)
    assert res.returncode == 0, res.stderr[-3000:]
    after = _done(layout)
    # nothing finished before was run again: same records, same model files, "skipped" in the log
    assert {n: after[n] for n in middle} == middle
    for name, mtime in models_before.items():
        if f"train-{name[:-3]}" in before:
            assert (layout.models / name).stat().st_mtime_ns == mtime
    third = layout.stage_log.read_text().splitlines()[lines_middle:]
    _skipped_not_rerun(third, middle)
    assert any("submitted eval-" in ln for ln in third) and any("submitted report" in ln for ln in third)
    # complete outputs
    for v in MODELS:
        assert layout.model(v).exists() and (layout.results / f"{v}.metrics.json").exists()
        assert (layout.eval_dir(v, "05") / "log_mu.npy").exists()
    for name in ("report.md", "report.html", "timings.md", "commands.txt", "commands.sh", "results/tables.md"):
        assert (out / name).stat().st_size > 0, name
    report = (out / "report.md").read_text()
    for words in ("Macro F1 (this run)", "paper, real highD", "Per-class F1", "Robust prediction time",
                  "false alarms", "Time and memory per stage", "report-figures/", "test | 1 | 05"):
        assert words in report, words
    assert len(list((out / "report-figures").glob("*.png"))) >= 3
    plan = json.loads(layout.plan.read_text())
    assert (plan["split"]["train"], plan["split"]["val"], plan["split"]["test"]) == (["01", "02", "03", "06"],
                                                                                  ["04"], ["05"])
    assert (out / "commands.txt").read_text().count(f"sumo-dncimm reproduce {highd6} --out {out}") == 3
    timings = json.loads((out / "timings.json").read_text())
    assert [r["stage"] for r in timings["stages"]] == ["import", "windows", "train", "evaluate", "report"]
    assert all(0 < r["peak_rss_mb"] < 2048 for r in timings["stages"])

    # the scores are evaluate's on the same model and test recording
    evaluated = tmp_path / "full.json"
    assert main(["evaluate", str(layout.work), "--model", str(layout.model("full")), "--recordings", "05",
                 "--out", str(evaluated)]) == 0
    mine = json.loads((layout.results / "full.metrics.json").read_text())
    theirs = json.loads(evaluated.read_text())
    for h in ("1", "2", "3"):
        for key in ("macro_f1", "f1", "confusion", "false_alarms", "robust_prediction_time_s"):
            assert mine["horizons"][h][key] == theirs["horizons"][h][key], (h, key)

    # evaluation and report of one model again, on a 2-worker Dask cluster: the same results
    distributed = pytest.importorskip("distributed")
    log_mu = np.load(layout.eval_dir("transition-only", "05") / "log_mu.npy")
    scores = (layout.results / "transition-only.metrics.json").read_text()
    for name in ("eval-transition-only-05", "report"):
        (layout.done_file(name)).unlink()
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as c:
        res = subprocess.run(_cli(highd6, out, "--scheduler", c.scheduler_address), capture_output=True, text=True,
                             timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    np.testing.assert_array_equal(np.load(layout.eval_dir("transition-only", "05") / "log_mu.npy"), log_mu)
    assert json.loads((layout.results / "transition-only.metrics.json").read_text())["horizons"] == \
        json.loads(scores)["horizons"]
    fourth = layout.stage_log.read_text().split("run started")[-1]
    assert "Dask scheduler" in fourth and "submitted eval-transition-only-05" in fourth
    assert "submitted eval-full-05" not in fourth and "skipped eval-full-05" in fourth


def test_validation_failure_stops_before_training(tmp_path, capsys):
    data = tmp_path / "data"
    for k in range(1, 7):
        write_recording(data, f"{k:02d}")
    bad = data / "04_tracks.csv"
    lines = bad.read_bytes().split(b"\n")
    fields = lines[51].split(b",")
    fields[-1] = b"3"  # line 52: track 1 (lower carriageway, lanes 6-8) given an upper lane
    lines[51] = b",".join(fields)
    bad.write_bytes(b"\n".join(lines))
    out = tmp_path / "out"
    assert main(["reproduce", str(data), "--out", str(out), "--split", "recordings:01-03/05/04,06",
                 "--workers", "2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()  # progress lines, then the one error line
    errors = [ln for ln in err if "error" in ln]
    assert len(errors) == 1 and errors[0] == err[-1] and err[-1].startswith("sumo-dncimm: error: "), err
    assert "04_tracks.csv, line 52, column 'laneId'" in err[-1], err[-1]
    layout = Layout(out)
    assert not layout.models.exists() and not layout.windows.exists()
    assert not any(layout.jobs.glob("train-*")) and not any(layout.jobs.glob("windows-*"))
    assert "stopped at import-04" in layout.stage_log.read_text()
