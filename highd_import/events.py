"""Lane-change events: the labels.

A crossing is the first frame whose laneId differs from the previous frame's (the
vehicle centre has crossed the marking); each change of a track is one event. The
class is taken from the driver's view: on drivingDirection 1 (moving towards -x) the
driver's left is +y, so a left change *raises* laneId; on drivingDirection 2 it
*lowers* it.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from sumo_dncimm.common.tracks import TrackIndex

EVENT_COLUMNS = ("id", "crossFrame", "fromLane", "toLane", "cls")


def lane_change_class(direction: np.ndarray, from_lane: np.ndarray, to_lane: np.ndarray) -> np.ndarray:
    """'LCL' or 'LCR' of each change, from the driver's view."""
    up = np.asarray(to_lane) > np.asarray(from_lane)
    left = np.where(np.asarray(direction) == 1, up, ~up)
    return np.where(left, "LCL", "LCR")


def find_lane_changes(tracks: pd.DataFrame, tracks_meta: pd.DataFrame) -> pd.DataFrame:
    """All lane crossings of a recording whose tracks are sorted by (id, frame).

    Returns a frame with columns ``id, crossFrame, fromLane, toLane, cls`` (laneId as
    in the file), ordered by id then crossFrame.
    """
    events = crossings(tracks["id"].to_numpy(), tracks["frame"].to_numpy(), tracks["laneId"].to_numpy())
    direction = tracks_meta["drivingDirection"].reindex(events["id"]).to_numpy()
    events["cls"] = lane_change_class(direction, events["fromLane"].to_numpy(), events["toLane"].to_numpy())
    return events


def crossings(ids: np.ndarray, frame: np.ndarray, lane: np.ndarray) -> pd.DataFrame:
    """``id, crossFrame, fromLane, toLane`` of rows sorted by (id, frame): every row whose
    lane differs from the previous row of its track."""
    change = TrackIndex.of(ids, frame).changes(lane)
    return pd.DataFrame({"id": ids[change], "crossFrame": frame[change], "fromLane": lane[change - 1],
                         "toLane": lane[change]})
