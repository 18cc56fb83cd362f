"""laneId against the lane of the vehicle centre (highd_import/lanecheck.py), hand-written rows."""
import pandas as pd

from highd_import.importer import import_recordings
from highd_import.lanecheck import lane_agreement
from highd_import.prepare import prepare
from highd_import.reader import read_recording
from highd_rows import write_recording


def test_clean_rows_agree_and_a_flicker_is_found_and_warned(tmp_path, capsys):
    data = write_recording(tmp_path / "data")
    rec = read_recording(data, "01")
    road, table, events = prepare(rec)
    a = lane_agreement(road, table, events, 25)
    assert (a.disagree_rows, a.flickers, a.crossings) == (0, 0, 2)
    assert a.warning() is None
    # track 3 keeps lane 7; give it laneId 6 on frames 60-69: two crossings, the first undone
    # within 1 s (a flicker; the return itself is not undone), and 10 rows whose laneId is not
    # the lane of the centre
    path = data / "01_tracks.csv"
    t = pd.read_csv(path)
    t.loc[(t["id"] == 3) & t["frame"].between(60, 69), "laneId"] = 6
    t.to_csv(path, index=False)
    rec = read_recording(data, "01")
    road, table, events = prepare(rec)
    a = lane_agreement(road, table, events, 25)
    assert (a.disagree_rows, a.crossings, a.flickers) == (10, 4, 1)
    assert a.near_crossing_disagree == 10
    import_recordings(data, tmp_path / "work")
    err = capsys.readouterr().err
    assert "warning: recording 01: laneId and the lane of the vehicle centre disagree on 10" in err
