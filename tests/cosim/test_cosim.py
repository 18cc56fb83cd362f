"""Co-simulation: the hook in a user's script, replay consistency, free traffic,
a log that survives a killed run, and bad arguments."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from sumo_dncimm import settings
from sumo_dncimm.cli import main
from sumo_dncimm.cosim.log import read_log

pytestmark = pytest.mark.sumo  # every test here runs SUMO

NET = Path(__file__).resolve().parents[2] / "networks" / "highway2x2" / "highway2x2.net.xml"


def _routes(path: Path) -> Path:
    path.write_text("""<routes>
  <vType id="car" maxSpeedLat="0.8" lcAccelLat="0.4" speedFactor="1.2"/>
  <vType id="slow" vClass="truck" maxSpeed="22" length="12"/>
  <route id="r2" edges="d2"/><route id="r1" edges="d1"/>
  <flow id="fast" type="car" route="r2" begin="0" end="60" vehsPerHour="1800" departLane="free" departSpeed="max"/>
  <flow id="trucks" type="slow" route="r2" begin="0" end="60" vehsPerHour="600" departLane="0" departSpeed="max"/>
  <flow id="up" type="car" route="r1" begin="0" end="60" vehsPerHour="900" departLane="free" departSpeed="max"/>
</routes>""")
    return path


def test_hook_in_a_users_own_script(trained, tmp_path):
    import libsumo

    from sumo_dncimm import DNCIMMListener

    libsumo.start(["sumo", "-n", str(NET), "-r", str(_routes(tmp_path / "r.rou.xml")),
                   "--step-length", "0.04", "--lateral-resolution", "0.25", "--no-step-log", "true"])
    hook = DNCIMMListener(trained, out=tmp_path / "run")
    libsumo.addStepListener(hook)
    try:
        for _ in range(750):
            libsumo.simulationStep()
        ids = libsumo.vehicle.getIDList()
        assert len(ids) > 5
        for vid in ids:
            p = [float(libsumo.vehicle.getParameter(vid, f"dncimm.p{m}")) for m in settings.MODES]
            assert all(0 <= x <= 1 for x in p) and abs(sum(p) - 1) < 0.005
            assert libsumo.vehicle.getParameter(vid, "dncimm.intention") == settings.MODES[int(np.argmax(p))]
            for h in settings.HORIZONS_S:
                ph = [float(libsumo.vehicle.getParameter(vid, f"dncimm.h{h}.p{m}")) for m in settings.MODES]
                assert abs(sum(ph) - 1) < 0.005
            headline = [float(libsumo.vehicle.getParameter(vid, f"dncimm.h{settings.HEADLINE_HORIZON_S}.p{m}"))
                        for m in settings.MODES]
            assert headline == p
    finally:
        summary = hook.close()
        libsumo.close()
    assert summary["steps"] == 750  # step() returned True every time: still registered
    log = read_log(tmp_path / "run")
    assert len(log) == 3 * summary["vehicle_steps"]
    assert set(log["horizon"]) == set(settings.HORIZONS_S)
    np.testing.assert_allclose(log[["pLK", "pLCL", "pLCR"]].sum(axis=1), 1.0, atol=1e-5)
    run = json.loads((tmp_path / "run" / "run.json").read_text())
    assert run["finished"] and run["model"]["file_sha256"] and run["versions"]["interface"] == "libsumo"
    assert run["sumo_version"].startswith("SUMO")


def test_replay_agrees_with_offline_evaluation(imported, trained, tmp_path):
    out = tmp_path / "run"
    assert main(["cosim", str(imported / "04"), "--model", str(trained), "--out", str(out),
                 "--compare-offline"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    c = m["consistency"]
    for h, v in c["macro_f1"].items():
        assert v["abs_diff"] <= 0.01, (h, v)
    assert c["posterior_abs_diff_at_samples"]["max"] < 1e-3
    assert m["run"]["faults"] == {}
    faults = pd.read_csv(out / "faults.csv")
    assert len(faults) == 0
    # every recorded row was predicted: each vehicle from its first to its last frame
    log = read_log(out, ["frame", "vehicle", "horizon"])
    table = pd.read_parquet(imported / "04" / "tracks.parquet")
    assert len(log) == 3 * len(table)


def test_free_traffic_logs_sumos_own_wish(trained, tmp_path):
    out = tmp_path / "free"
    assert main(["cosim", "--free", "--network", "highway2x2", "--demand", "2000", "--minutes", "0.5",
                 "--model", str(trained), "--out", str(out), "--seed", "3"]) == 0
    log = read_log(out)
    assert set(log["sumo_intention"]) <= {"LK", "LCL", "LCR"} and "LK" in set(log["sumo_intention"])
    m = json.loads((out / "metrics.json").read_text())
    assert "sumo_own_wish" in m and m["run"]["network"] == "highway2x2"
    assert json.loads((out / "run.json").read_text())["mode"] == "free"


def test_the_log_survives_a_killed_run(imported, trained, tmp_path):
    out = tmp_path / "killed"
    env = dict(os.environ, SUMO_DNCIMM_LOG_CHUNK="3000")
    proc = subprocess.Popen([sys.executable, "-m", "sumo_dncimm.cli", "cosim", str(imported / "04"),
                             "--model", str(trained), "--out", str(out)], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and len(list((out / "predictions").glob("part-*.parquet"))
                                         if (out / "predictions").exists() else []) < 3:
        time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    parts = sorted((out / "predictions").glob("part-*.parquet"))
    assert len(parts) >= 3
    log = read_log(out)
    assert len(log) >= 3 * 3000
    assert log["frame"].is_monotonic_increasing  # whole steps, in order
    assert json.loads((out / "run.json").read_text())["finished"] is False


@pytest.mark.parametrize("args,fragment", [
    (["cosim", "{missing}", "--out", "{out}"], "missing from an imported recording"),
    (["cosim", "--free", "--network", "nowhere", "--out", "{out}"], "unknown network 'nowhere'"),
    (["cosim", "{rec}", "--model", "{bad_model}", "--out", "{out}"], "not a sumo-dncimm model file"),
    (["cosim", "--out", "{out}"], "no recording folder given"),
    (["cosim", "{rec}", "--out", "{out}", "--p-on", "0.1"], "column '--p-on': the rule needs 0 <= p_off < p_on <= 1"),
    (["cosim", "{rec}", "--out", "{out}", "--p-on", "high"], "--p-on 'high' is not a number"),
    (["cosim", "{rec}", "--out", "{out}", "--confirm", "0"], "column '--confirm': confirm must be a whole number"),
    (["evaluate", "{rec}", "--model", "{bad_model}", "--confirm", "2.5"], "--confirm '2.5' is not a whole number"),
])
def test_bad_arguments_exit_2_with_one_line(args, fragment, imported, tmp_path, capsys):
    bad_model = tmp_path / "bad.pt"
    bad_model.write_text("nope")
    subst = {"missing": str(tmp_path / "nothing"), "out": str(tmp_path / "o"), "rec": str(imported / "04"),
             "bad_model": str(bad_model)}
    rc = main([a.format(**subst) for a in args])
    err = capsys.readouterr().err
    assert rc == 2 and fragment in err and err.count("\n") == 1 and "Traceback" not in err
    assert not (tmp_path / "o").exists()  # refused before SUMO started or RUN was made


def test_replay_applies_and_records_another_decision_rule(imported, trained, tmp_path):
    """cosim --p-on / --confirm: the hook's dncimm.intention (the log's intention) and the
    scores of the decision rule use that operating point, and run.json / metrics.json say so."""
    from sumo_dncimm.model.decision import decide_rows, decision_rule, rule_args

    out = tmp_path / "run"
    assert main(["cosim", str(imported / "04"), "--model", str(trained), "--out", str(out),
                 "--p-on", "0.8", "--confirm", "3"]) == 0
    rule = {"confirm_frames": 3, "p_on": 0.8, "warmup_s": settings.DECISION_WARMUP_S, "p_off": settings.DECISION_P_OFF}
    assert json.loads((out / "run.json").read_text())["model"]["settings"]["decision"] == rule
    assert json.loads((out / "metrics.json").read_text())["decision"]["rule"] == rule
    log = read_log(out).sort_values(["vehicle", "horizon", "frame"], kind="stable")
    for _, g in log.groupby("horizon"):
        start = np.r_[0, np.flatnonzero(g["vehicle"].to_numpy()[1:] != g["vehicle"].to_numpy()[:-1]) + 1]
        first = np.repeat(start, np.diff(np.r_[start, len(g)]))
        probs = g[["pLK", "pLCL", "pLCR"]].to_numpy(np.float32)[:, None, :]
        want = decide_rows(probs, first, **rule_args(decision_rule(p_on=0.8, confirm=3)))[:, 0]
        got = g["intention"].map({m: i for i, m in enumerate(settings.MODES)}).to_numpy()
        assert (got == want).mean() > 0.999, (got != want).sum()  # the log's probabilities: float32 as written
        assert (got != 0).any()


def test_the_hook_runs_under_traci_too(trained, tmp_path):
    """The same hook over a TraCI connection (what --gui uses), colouring vehicles."""
    import traci

    from sumo_dncimm import DNCIMMListener
    from sumo_dncimm.common.sumo_home import sumo_binary

    traci.start([sumo_binary("sumo"), "-n", str(NET), "-r", str(_routes(tmp_path / "r.rou.xml")),
                 "--step-length", "0.04", "--no-step-log", "true"])
    hook = DNCIMMListener(trained, conn=traci, colour=True, out=tmp_path / "run")
    traci.addStepListener(hook)
    try:
        for _ in range(200):
            traci.simulationStep()
        vid = traci.vehicle.getIDList()[0]
        intention = traci.vehicle.getParameter(vid, "dncimm.intention")
        assert intention in settings.MODES
        colour = traci.vehicle.getColor(vid)
        from sumo_dncimm.cosim.vehicles import INTENTION_COLOURS
        assert tuple(colour) == INTENTION_COLOURS[settings.MODES.index(intention)]
    finally:
        hook.close()
        traci.close()
    assert json.loads((tmp_path / "run" / "run.json").read_text())["versions"]["interface"] == "traci"


def test_the_readme_example_runs(trained, tmp_path, monkeypatch):
    """The hook example of the README, as written (its file names provided here)."""
    import re
    import shutil

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    section = readme[readme.index("## Using the hook in your own SUMO script"):]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    _routes(tmp_path / "r.rou.xml")
    (tmp_path / "my.sumocfg").write_text(
        f'<configuration><input><net-file value="{NET}"/><route-files value="r.rou.xml"/></input>'
        '<time><step-length value="0.04"/></time></configuration>')
    shutil.copy(trained, tmp_path / "model.pt")
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "README.md", "exec"), {})
    log = read_log(tmp_path / "run")
    assert len(log) > 0 and log["frame"].max() >= 2999


def test_sumo_trouble_is_logged_and_the_run_goes_on(imported, trained, tmp_path):
    """A vehicle SUMO never has (dropped from the routes) cannot be moved: logged, not fatal."""
    import shutil

    rec = tmp_path / "04"
    shutil.copytree(imported / "04", rec)
    routes = (rec / "04.rou.xml").read_text()
    lines = routes.splitlines()
    victim = next(ln for ln in lines if "<vehicle " in ln and 'depart="0.00"' not in ln)
    vid = victim.split('id="')[1].split('"')[0]
    (rec / "04.rou.xml").write_text("\n".join(ln for ln in lines if ln != victim))
    out = tmp_path / "run"
    assert main(["cosim", str(rec), "--model", str(trained), "--out", str(out)]) == 0
    faults = pd.read_csv(out / "faults.csv", dtype={"vehicle": str})
    assert set(faults["vehicle"]) == {vid}
    assert {"moveToXY refused", "remove failed"} <= set(faults["kind"])
    log = read_log(out, ["vehicle"])
    table = pd.read_parquet(imported / "04" / "tracks.parquet")
    n_victim = int((table["id"] == int(vid)).sum())
    assert len(log) == 3 * (len(table) - n_victim)  # everyone else complete
    assert json.loads((out / "run.json").read_text())["summary"]["faults"]["moveToXY refused"] == n_victim - 1


def test_sweep_writes_table_and_plot(trained, tmp_path):
    out = tmp_path / "sweep"
    assert main(["sweep", "--network", "highway2x2", "--demands", "800,2400", "--minutes", "0.3",
                 "--model", str(trained), "--out", str(out)]) == 0
    table = pd.read_csv(out / "sweep.csv")
    assert list(table["demand_veh_per_h"]) == [800, 2400]
    assert table["density_veh_per_km_lane"].is_monotonic_increasing
    assert (out / "sweep.png").stat().st_size > 10_000 and (out / "sweep.md").exists()


@pytest.mark.skipif(__import__("shutil").which("xvfb-run") is None, reason="needs xvfb-run (Debian: xvfb)")
def test_sumo_gui_shows_the_intention(trained, tmp_path):
    """sumo-gui on a virtual screen, driven over TraCI with the hook colouring vehicles."""
    script = tmp_path / "gui.py"
    script.write_text(f"""
import traci
from sumo_dncimm.common.sumo_home import sumo_binary
from sumo_dncimm import DNCIMMListener
from sumo_dncimm.cosim.vehicles import INTENTION_COLOURS
traci.start([sumo_binary("sumo-gui"), "-n", {str(NET)!r}, "-r", {str(_routes(tmp_path / "r.rou.xml"))!r},
             "--step-length", "0.04", "--start", "true", "--quit-on-end", "true", "--delay", "0"])
hook = DNCIMMListener({str(trained)!r}, conn=traci, colour=True)
traci.addStepListener(hook)
for _ in range(100):
    traci.simulationStep()
vid = traci.vehicle.getIDList()[0]
want = INTENTION_COLOURS[["LK", "LCL", "LCR"].index(traci.vehicle.getParameter(vid, "dncimm.intention"))]
assert tuple(traci.vehicle.getColor(vid)) == want
traci.gui.screenshot("View #0", {str(tmp_path / "shot.png")!r})
traci.simulationStep()
traci.close()
print("ok")
""")
    proc = subprocess.run(["xvfb-run", "-a", sys.executable, str(script)], capture_output=True, text=True,
                          timeout=180)
    assert proc.returncode == 0 and "ok" in proc.stdout, proc.stderr[-2000:]
    png = (tmp_path / "shot.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = int.from_bytes(png[16:20], "big"), int.from_bytes(png[20:24], "big")
    assert width > 100 and height > 100


def test_a_hook_never_closed_still_finishes_its_files_at_exit(trained, tmp_path):
    """A script that forgets hook.close(): at interpreter exit the whole log is written
    (no background thread may start then) and run.json says finished."""
    _routes(tmp_path / "r.rou.xml")
    script = f"""
import libsumo
from sumo_dncimm import DNCIMMListener
libsumo.start(["sumo", "-n", {str(NET)!r}, "-r", {str(tmp_path / 'r.rou.xml')!r}, "--step-length", "0.04",
               "--no-step-log", "true"])
hook = DNCIMMListener({str(trained)!r}, out={str(tmp_path / 'run')!r})
libsumo.addStepListener(hook)
for _ in range(400):
    libsumo.simulationStep()
rows = hook.vehicle_steps * 3
open({str(tmp_path / 'rows.txt')!r}, "w").write(str(rows))
"""
    env = dict(os.environ, SUMO_DNCIMM_LOG_CHUNK="500")
    proc = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr
    parts = sorted((tmp_path / "run" / "predictions").glob("part-*.parquet"))
    assert len(parts) >= 3  # some written in the background, the last at exit
    assert len(read_log(tmp_path / "run")) == int((tmp_path / "rows.txt").read_text())
    assert json.loads((tmp_path / "run" / "run.json").read_text())["finished"] is True
