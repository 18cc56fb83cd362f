"""The one stage from a validated recording to what everything downstream reads.

``prepare(rec)`` gives the road geometry cut to the recorded section (and where each
lane exists along it, :mod:`.lanes`), the road-frame
table (:mod:`.roadtable`) and the lane-change events (:mod:`.events`). ``import``
writes them to disk; the plugin's raw-folder source (``sumo_dncimm.sources.recording``)
calls the same function in memory, so an imported recording and its raw folder give the
same tables (tested).
"""
from __future__ import annotations

import math
from typing import NamedTuple

import pandas as pd

from .events import find_lane_changes
from .lanes import lane_extents
from .reader import Recording
from .roadframe import RoadGeometry
from .roadtable import road_table


# The columns of highD's tracks that prepare reads (the rest are validated and then needed
# no more: a reader asked for these alone keeps less than half of a recording's rows).
PREPARE_COLUMNS = ("frame", "id", "x", "y", "width", "height", "xVelocity", "yVelocity",
                   "xAcceleration", "yAcceleration", "laneId")


class Prepared(NamedTuple):
    road: RoadGeometry  # geometry of both carriageways over the recorded section, lane extents included
    table: pd.DataFrame  # the road-frame table, sorted by (id, frame)
    events: pd.DataFrame  # lane crossings: id, crossFrame, fromLane, toLane, cls


def section_extent(rec: Recording) -> tuple[float, float]:
    """Image x range of the recorded section, from where vehicles were seen."""
    x = rec.tracks["x"].to_numpy()
    x_end = x + rec.tracks["width"].to_numpy()
    return float(min(0.0, math.floor(x.min()))), float(math.ceil(x_end.max()))


def prepare(rec: Recording) -> Prepared:
    """Road geometry of the recorded section (with where each lane exists,
    :mod:`.lanes`), road-frame table and events of ``rec``."""
    road = rec.road.with_section(*section_extent(rec))
    road = road.with_lanes(lane_extents(road, rec.tracks))
    return Prepared(road, road_table(rec, road), find_lane_changes(rec.tracks, rec.tracks_meta))
