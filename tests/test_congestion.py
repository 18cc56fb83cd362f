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
    # 20.0 with the default sublane drivers, whose wander and abandoned manoeuvres move it)
    assert meta["meanXVelocity"].mean() < 21.0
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


def test_free_flow_ends_at_the_largest_flow_when_denser_runs_are_congested(tmp_path):
    from sumo_dncimm.plots.sweep import free_flow_end, plot_sweep

    t = _sweep_table()
    assert free_flow_end(t) == 20.0  # 20 x 28 = 560 > 35 x 12 = 420
    assert free_flow_end(t.iloc[:3]) is None  # never left free flow
    assert free_flow_end(t.drop(columns=["section_speed_m_s"])) is None  # speed not measured
    fig = plot_sweep(t, tmp_path)
    assert fig.png.exists() and "Free flow ends at 20.0 veh/km/lane" in fig.caption
    assert "false alarms per hour" in fig.caption.lower()
    assert fig.selection["free_flow_end_veh_per_km_lane"] == 20.0


def test_behind_a_bottleneck_only_the_section_is_scored(tmp_path):
    """A vehicle moved across a lane at the zipper (outside the section) is no lane change."""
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
    # the section holds both vehicles up to frame 120 (vehicle 7 changes at 150, beyond it)
    pd.DataFrame({"frame": frames[:120] * 2, "vehicle": ["7"] * 120 + ["8"] * 120, "speed": 10.0,
                  "direction": 2}).to_parquet(tmp_path / SECTION_FILE)
    for only, changes, rows_kept in ((False, 1, 400), (True, 0, 240)):
        (tmp_path / "run.json").write_text(json.dumps({"score_section_only": only}))
        rec, log_mu, wish, _ = run_as_recording(tmp_path)
        assert len(rec.events) == changes and len(rec.table) == rows_kept == len(log_mu) == len(wish)
