"""Generate -> import: the lane changes found are exactly the ones SUMO made."""
from __future__ import annotations

import pandas as pd

from highd_import import read_recording
from highd_import.events import find_lane_changes
from sumo_dncimm.sources.recording import open_recordings


def test_events_found_are_exactly_sumos_lane_changes(generated):
    total = 0
    for rid in ("01", "02", "03", "04"):
        rec = read_recording(generated, rid)
        events = find_lane_changes(rec.tracks, rec.tracks_meta)
        truth = pd.read_csv(generated / "sumo_truth" / f"{rid}_laneChanges.csv")
        # SUMO's truth counts lanes from the right (its lane index) and left/right as driven.
        found = set(zip(events["id"], events["crossFrame"], events["cls"]))
        made = set(zip(truth["id"], truth["frame"], truth["direction"].map({"left": "LCL", "right": "LCR"})))
        assert found == made, (rid, found ^ made)
        total += len(found)
    assert total > 20


def test_imported_work_folder_and_raw_folder_give_the_same_recording(generated, imported):
    raw = open_recordings(generated, "02")[0]
    imp = open_recordings(imported, "02")[0]
    pd.testing.assert_frame_equal(raw.table, imp.table)
    pd.testing.assert_frame_equal(raw.events.reset_index(drop=True), imp.events.reset_index(drop=True))
