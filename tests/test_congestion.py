"""Congested recordings (a downstream bottleneck, demand above it) and the generate
command line with highD locations; checked on the written files."""
from __future__ import annotations

import pandas as pd
import pytest

from highd_import.columns import RECORDING_META_FILE, TRACKS_FILE, TRACKS_META_FILE


@pytest.mark.slow
@pytest.mark.sumo
def test_congested_recording_is_slow_with_stop_and_go(tmp_path):
    from sumo_dncimm.cli import main

    out = tmp_path / "jam"
    assert main(["generate", str(out), "--recordings", "1", "--minutes", "1.5", "--locations", "2",
                 "--traffic", "congested", "--seed", "5"]) == 0
    meta = pd.read_csv(out / TRACKS_META_FILE.format(rid="01"))
    tracks = pd.read_csv(out / TRACKS_FILE.format(rid="01"))
    rec = pd.read_csv(out / RECORDING_META_FILE.format(rid="01"))
    assert rec.loc[0, "locationId"] == 2 and len(rec.loc[0, "upperLaneMarkings"].split(";")) == 3
    # highD's "mean speed per recording": the mean over tracks of their mean speed
    # (free flow here is ~30 m/s; this recording sits near 20: 19.9 with SUMO's own drivers,
    # 20.0 with the default sublane drivers, whose wander and abandoned manoeuvres move it,
    # 21.1 since location 2's lane speed went 32.5 -> 37 m/s: the vehicles that pass before
    # the queue reaches the section are faster). Below highD's "congested" 20 m/s needs a
    # congestion model that holds stop-and-go (branch genenv-wip, not landed).
    assert meta["meanXVelocity"].mean() < 22.0
    speed = tracks["xVelocity"].abs()
    assert speed.min() < 1.0  # vehicles come to (near) standstill ...
    assert (speed < 5.0).mean() > 0.05 and (speed > 15.0).mean() > 0.02  # ... and move on: stop-and-go
    for d in (1, 2):  # on both carriageways
        ids = meta.loc[meta["drivingDirection"] == d, "id"]
        assert tracks.loc[tracks["id"].isin(ids), "xVelocity"].abs().min() < 2.0


def test_generate_refuses_lanes_with_locations_and_bad_locations(tmp_path, capsys):
    from sumo_dncimm.cli import main

    assert main(["generate", str(tmp_path / "a"), "--locations", "6", "--lanes", "3"]) == 2
    assert "--locations" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["generate", str(tmp_path / "b"), "--locations", "9"])
    with pytest.raises(SystemExit):
        main(["generate", str(tmp_path / "c"), "--traffic", "jammed"])
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def _sweep_table():
    # free flow (speed ~ 33 m/s, flow rising), capacity near 20 veh/km/lane, then congested
    density = [5.0, 10.0, 20.0, 35.0, 50.0]
    speed = [33.0, 32.0, 28.0, 12.0, 5.0]
    t = pd.DataFrame({"demand_veh_per_h": [1000, 2000, 3500, 4000, 5000], "density_veh_per_km_lane": density,
                      "section_speed_m_s": speed})
    t["section_flow_veh_per_h_lane"] = t["density_veh_per_km_lane"] * t["section_speed_m_s"] * 3.6
    for h in (1, 2, 3):
        t[f"macro_f1_{h}s"], t[f"robust_time_{h}s"], t[f"false_alarms_per_h_{h}s"] = 0.9, 2.0, 30.0 * h
    return t


def test_free_flow_ends_at_the_densest_run_still_near_free_speed(tmp_path):
    from sumo_dncimm.plots.sweep import free_flow_end, plot_sweep

    t = _sweep_table()
    assert free_flow_end(t) == 20.0  # 28 >= 0.7 x 33; 12 < 0.7 x 33
    # behind a bottleneck (measured in a sweep of highway3x3-bottleneck): the queue's flow
    # beats the free runs', so the largest flow (at 66 veh/km/lane) is deep in congestion
    queue = pd.DataFrame({"density_veh_per_km_lane": [3.3, 8.2, 51.7, 66.1, 69.7, 90.0],
                          "section_speed_m_s": [27.9, 21.2, 4.2, 3.6, 3.1, 1.6],
                          "section_flow_veh_per_h_lane": [327.0, 629.0, 787.0, 846.0, 785.0, 520.0]})
    assert free_flow_end(queue) == 8.2
    assert free_flow_end(t.iloc[:3]) is None  # never left free flow
    assert free_flow_end(t.drop(columns=["section_speed_m_s"])) is None  # speed not measured
    fig = plot_sweep(t, tmp_path)
    assert fig.png.exists() and "Free flow ends at 20.0 veh/km/lane" in fig.caption
    assert "false alarms per hour" in fig.caption.lower()
    assert fig.selection["free_flow_end_veh_per_km_lane"] == 20.0


def test_behind_a_bottleneck_only_the_section_is_scored(tmp_path):
    """A vehicle moved across a lane at the zipper (past the section) is no lane change."""
    import json

    from sumo_dncimm.cosim.free import SECTION_FILE, run_as_recording

    frames = list(range(1, 201))
    rows = []
    for vid, change_at in (("7", 150), ("8", None)):
        for f in frames:
            lane = 1 if (change_at is not None and f >= change_at) else 0
            for h in (1, 2, 3):
                rows.append({"time": f * 0.04, "frame": f, "vehicle": vid, "horizon": h, "pLK": 0.98,
                             "pLCL": 0.01, "pLCR": 0.01, "intention": "LK", "lane": lane, "d": 1.8 + 3.5 * lane,
                             "sumo_intention": "LK"})
    pd.DataFrame(rows).to_csv(tmp_path / "predictions.csv", index=False)
    # both vehicles are upstream of the section's end up to frame 120 (vehicle 7 changes at 150)
    pd.DataFrame({"frame": frames[:120] * 2, "vehicle": ["7"] * 120 + ["8"] * 120, "speed": 10.0,
                  "direction": 2, "in_section": True}).to_parquet(tmp_path / SECTION_FILE)
    for only, changes, rows_kept in ((False, 1, 400), (True, 0, 240)):
        (tmp_path / "run.json").write_text(json.dumps({"score_section_only": only}))
        rec, log_mu, wish, _ = run_as_recording(tmp_path)
        assert len(rec.events) == changes and len(rec.table) == rows_kept == len(log_mu) == len(wish)


def test_section_detector_counts_the_section_and_keeps_the_road_up_to_its_end(tmp_path):
    """Density, speed and flow from the vehicles whose centre is in the 420 m section; the
    rows kept for scoring are those not yet past the section's downstream end."""
    from types import SimpleNamespace

    import numpy as np
    from traci.constants import VAR_POSITION, VAR_SPEED

    from sumo_dncimm.cosim.free import SectionDetector
    from sumo_dncimm.generator.networks import load_layout

    # vehicles 0-3, 5 m long: direction 2 (+x) at centre x 100 (in), -500 (lead-in), 600 (past);
    # direction 1 (-x) at centre x 300 (in)
    fleet = SimpleNamespace(length=np.full(4, 5.0), direction=np.array([2, 2, 2, 1]))
    front = {"0": 102.5, "1": -497.5, "2": 602.5, "3": 297.5}
    speeds = {"0": 20.0, "1": 30.0, "2": 30.0, "3": 10.0}
    conn = SimpleNamespace(
        vehicle=SimpleNamespace(getIDList=lambda: list(front), subscribe=lambda vid, vars: None,
                                getAllSubscriptionResults=lambda: {
                                    v: {VAR_POSITION: (front[v], 0.0), VAR_SPEED: speeds[v]} for v in front}),
        simulation=SimpleNamespace(getDepartedIDList=lambda: [], getTime=lambda: 4.0))
    det = SectionDetector(conn, load_layout("highway3x3-bottleneck"), fleet)
    for _ in range(5):
        det.step()
    out = det.write(tmp_path / "section.parquet", score_section_only=True)
    rows = pd.read_parquet(tmp_path / "section.parquet")
    assert sorted(rows["vehicle"].unique()) == ["0", "1", "3"] and len(rows) == 15
    assert set(rows.loc[rows["in_section"], "vehicle"]) == {"0", "3"} and (rows["frame"] == 100).all()
    assert out["section_density_veh_per_km_lane"] == pytest.approx(2 / (0.42 * 6))
    assert out["section_speed_m_s"] == pytest.approx(15.0)
    assert out["section_flow_veh_per_h_lane"] == pytest.approx(2 / (0.42 * 6) * 15.0 * 3.6)
    assert out["score_section_only"] is True


def test_sweep_resume_reads_finished_runs_of_the_same_settings_only(tmp_path):
    import json

    from sumo_dncimm.commands.sweep import _finished_run

    run = tmp_path / "demand-3000"
    run.mkdir()
    assert _finished_run(run, "highway3x3-bottleneck", 2.0, 0, True) is None
    (run / "metrics.json").write_text(json.dumps({"horizons": {}}))
    meta = {"finished": True, "network": "highway3x3-bottleneck", "minutes": 2.0, "seed": 0, "sublane": True,
            "warmup_s": 120.0}
    (run / "run.json").write_text(json.dumps(meta))
    assert _finished_run(run, "highway3x3-bottleneck", 2.0, 0, True) == {"horizons": {}}
    for changed in ({"finished": False}, {"minutes": 5.0}, {"seed": 1}, {"sublane": False}, {"network": "highway3x3"},
                    {"warmup_s": 420.0}):
        (run / "run.json").write_text(json.dumps({**meta, **changed}))
        assert _finished_run(run, "highway3x3-bottleneck", 2.0, 0, True) is None, changed
