"""Clean ends: SIGTERM (a batch scheduler, ``timeout``) and SIGINT (Ctrl-C) close the log,
faults.csv and a truthful run.json; a second signal ends the process at once."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from sumo_dncimm.cosim.log import read_log

NET = Path(__file__).resolve().parents[2] / "networks" / "highway2x2" / "highway2x2.net.xml"
ROUTES = """<routes>
  <vType id="car" speedFactor="1.2"/>
  <route id="r2" edges="d2"/><route id="r1" edges="d1"/>
  <flow id="fast" type="car" route="r2" begin="0" end="3600" vehsPerHour="1800" departLane="free" departSpeed="max"/>
  <flow id="up" type="car" route="r1" begin="0" end="3600" vehsPerHour="900" departLane="free" departSpeed="max"/>
</routes>"""


def _wait_for(cond, proc, timeout=180.0):
    deadline = time.time() + timeout
    while not cond():
        assert proc.poll() is None, proc.communicate()[1][-2000:]
        assert time.time() < deadline, "timed out"
        time.sleep(0.1)


def _parts(out: Path) -> int:
    folder = out / "predictions"
    return len(list(folder.glob("part-*.parquet"))) if folder.exists() else 0


def _check_log_is_whole(out: Path, run: dict, table: pd.DataFrame | None = None, exact: bool = True) -> pd.DataFrame:
    """The log holds every step up to the last one run, each step whole, and run.json
    says that last step's time. (``exact=False``: Python's own Ctrl-C may land between
    the log's append and the count of that step, so the two may differ by that step.)"""
    log = read_log(out)
    last = float(log["time"].max())
    per_frame = log[log["horizon"] == 1].groupby("frame").size()
    assert list(per_frame.index) == list(range(int(per_frame.index.min()), int(per_frame.index.max()) + 1))
    if exact:
        assert run["summary"]["last_step_time_s"] == pytest.approx(last)
        assert len(log) == 3 * run["summary"]["vehicle_steps"]  # nothing in memory was lost
    else:
        assert abs(run["summary"]["last_step_time_s"] - last) <= 0.04 + 1e-9
        assert abs(len(log) - 3 * run["summary"]["vehicle_steps"]) <= 3 * per_frame.max()
    if table is not None:  # a replay: every recorded vehicle of every frame run
        expected = table[table["frame"] <= per_frame.index.max()].groupby("frame").size()
        pd.testing.assert_series_equal(per_frame, expected, check_names=False)
    return log


@pytest.mark.parametrize("sig,code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_ends_a_cosim_run_cleanly(sig, code, imported, trained, tmp_path):
    """The findings: SIGTERM lost the last chunk like kill -9; after Ctrl-C run.json said
    finished with the full simulated time and a real-time factor computed from it."""
    out = tmp_path / "run"
    env = dict(os.environ, SUMO_DNCIMM_LOG_CHUNK="3000")
    proc = subprocess.Popen([sys.executable, "-m", "sumo_dncimm.cli", "cosim", str(imported / "04"),
                             "--model", str(trained), "--out", str(out)], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    _wait_for(lambda: _parts(out) >= 2, proc)
    proc.send_signal(sig)
    on_disk = len(read_log(out))  # the parts written when the signal came (more may follow meanwhile)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == code, err[-2000:]
    assert f"interrupted ({signal.Signals(sig).name})" in err and "Traceback" not in err
    run = json.loads((out / "run.json").read_text())
    assert run["finished"] is False and run["interrupted"] == signal.Signals(sig).name and run["closed"]
    assert 0 < run["frames_run"] < run["frames"]
    assert run["simulated_seconds"] == pytest.approx(run["summary"]["last_step_time_s"])
    assert run["simulated_seconds"] == pytest.approx(run["frames_run"] * 0.04)
    assert run["real_time_factor"] == pytest.approx(run["simulated_seconds"] / run["wall_seconds"])
    table = pd.read_parquet(imported / "04" / "tracks.parquet", columns=["frame"])
    log = _check_log_is_whole(out, run, table)
    assert log["frame"].max() == run["frames_run"]
    assert len(log) > on_disk  # the chunk in memory is there too
    faults = pd.read_csv(out / "faults.csv")
    assert list(faults.columns) == ["time", "vehicle", "kind", "detail"]
    assert not (out / "metrics.json").exists()  # not scored: the run did not finish


def _script(tmp_path: Path, trained: Path, body: str) -> Path:
    (tmp_path / "r.rou.xml").write_text(ROUTES)
    script = tmp_path / "script.py"
    script.write_text(f"""
import sys, time
import libsumo
from sumo_dncimm import DNCIMMListener, stop_on_signals
libsumo.start(["sumo", "-n", {str(NET)!r}, "-r", {str(tmp_path / 'r.rou.xml')!r}, "--step-length", "0.04",
               "--no-step-log", "true"])
hook = DNCIMMListener({str(trained)!r}, out={str(tmp_path / 'run')!r})
libsumo.addStepListener(hook)
def ready():
    if hook.steps == 200:
        open({str(tmp_path / 'ready')!r}, "w").close()
""" + body)
    return script


def _sigint_as_in_a_terminal() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _run_script(script: Path, tmp_path: Path, sig, then=None):
    env = dict(os.environ, SUMO_DNCIMM_LOG_CHUNK="2000")
    # Ctrl-C as a terminal gives it: a shell without job control starts background jobs with
    # SIGINT ignored, which the child inherits, and Python then never raises KeyboardInterrupt.
    proc = subprocess.Popen([sys.executable, str(script)], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=_sigint_as_in_a_terminal)
    _wait_for(lambda: (tmp_path / "ready").exists(), proc)
    time.sleep(0.5)
    proc.send_signal(sig)
    if then:
        then(proc)
    try:
        out, err = proc.communicate(timeout=180)  # the clean end, on a machine shared with other jobs
    except subprocess.TimeoutExpired:
        proc.kill()  # a script that ignored the signal must not step on after the test
        out, err = proc.communicate()
        raise AssertionError(f"the script did not end within 180 s of the signal: {err[-2000:]}")
    return proc.returncode, out, err


def test_a_users_script_opts_in_to_clean_ends(trained, tmp_path):
    script = _script(tmp_path, trained, """
with stop_on_signals(exit=True):
    while True:
        libsumo.simulationStep()
        ready()
""")
    rc, _, err = _run_script(script, tmp_path, signal.SIGTERM)
    assert rc == 143, err[-2000:]
    run = json.loads((tmp_path / "run" / "run.json").read_text())
    assert run["finished"] is False and run["interrupted"] == "SIGTERM" and run["closed"]
    _check_log_is_whole(tmp_path / "run", run)
    assert (tmp_path / "run" / "faults.csv").exists()


def test_ctrl_c_in_a_users_script_without_handlers_is_said(trained, tmp_path):
    """No handlers of ours: Python's KeyboardInterrupt ends the script, and the hook,
    closed at exit, says so."""
    script = _script(tmp_path, trained, """
while True:
    libsumo.simulationStep()
    ready()
""")
    rc, _, err = _run_script(script, tmp_path, signal.SIGINT)
    assert rc != 0 and "KeyboardInterrupt" in err
    run = json.loads((tmp_path / "run" / "run.json").read_text())
    assert run["finished"] is False and run["interrupted"] == "SIGINT" and run["closed"]
    _check_log_is_whole(tmp_path / "run", run, exact=False)


def test_a_second_signal_ends_at_once(trained, tmp_path):
    """The first signal starts the clean end (here a slow one); the second ends the
    process at once, by the signal itself."""
    script = _script(tmp_path, trained, f"""
with stop_on_signals():
    try:
        while True:
            libsumo.simulationStep()
            ready()
    finally:
        open({str(tmp_path / 'cleaning')!r}, "w").close()
        time.sleep(30)
        open({str(tmp_path / 'cleaned')!r}, "w").close()
""")

    def second(proc):
        _wait_for(lambda: (tmp_path / "cleaning").exists(), proc, 60)
        t0 = time.time()
        proc.send_signal(signal.SIGTERM)
        proc.wait(10)
        assert time.time() - t0 < 5

    rc, _, err = _run_script(script, tmp_path, signal.SIGTERM, then=second)
    assert rc == -signal.SIGTERM, err[-2000:]
    assert not (tmp_path / "cleaned").exists()


def test_a_signal_during_a_step_waits_for_the_end_of_the_step(tmp_path):
    """In the process: the handler notes the signal inside a step and raises at its end;
    the handlers that were there before are back afterwards, and a later hook does not
    take an earlier run's signal for its own."""
    from fake_sumo import Car, FakeSumo
    from sumo_dncimm.cosim import signals
    from sumo_dncimm.cosim.hook import DNCIMMListener

    before = signal.getsignal(signal.SIGTERM)
    done = []
    with pytest.raises(signals.Interrupted) as caught:
        with signals.stop_on_signals():
            with signals.step_guard:
                os.kill(os.getpid(), signal.SIGTERM)
                for _ in range(10_000):  # the handler runs in here (between bytecodes) ...
                    pass
                done.append("the rest of the step")  # ... and the step still ends
    assert done and caught.value.signal == "SIGTERM" and caught.value.exit_code == 143
    assert signal.getsignal(signal.SIGTERM) is before
    sumo = FakeSumo()
    sumo.cars["a"] = Car(s=50.0, d=1.8)
    hook = DNCIMMListener(None, conn=sumo, threads=None, out=tmp_path / "later")
    sumo.step(hook)
    hook.close()
    run = json.loads((tmp_path / "later" / "run.json").read_text())
    assert run["finished"] is True and run["interrupted"] is None
