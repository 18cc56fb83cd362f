"""The per-row road-frame table of a recording: what the plugin reads.

One row per (track, frame), sorted by (id, frame), in each carriageway's road frame
(see :mod:`highd_import.roadframe`): the centre's ``s`` and ``d``, speed and lateral
speed with the signs of the road frame, lane index from the right, and the vehicle's
static size and class. Image-frame centres are kept for placing vehicles in SUMO.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from sumo_dncimm.common.tracks import TrackIndex

from .reader import Recording
from .roadframe import RoadGeometry

ROAD_TABLE_COLUMNS = ("id", "frame", "direction", "laneId", "lane", "x", "y", "s", "d",
                      "v_s", "v_d", "a_s", "a_d", "length", "width", "truck")


def road_table(rec: Recording, road: RoadGeometry | None = None) -> pd.DataFrame:
    """The table of ``rec`` in the road frame of ``road`` (default ``rec.road``)."""
    t = rec.tracks
    tracks = TrackIndex.of(t["id"].to_numpy(), t["frame"].to_numpy())
    counts = tracks.length
    meta = rec.tracks_meta.loc[tracks.ids]
    direction = np.repeat(meta["drivingDirection"].to_numpy(), counts).astype(np.int8)
    truck = np.repeat((meta["class"] == "Truck").to_numpy(), counts)

    length = t["width"].to_numpy()  # highD: width is the extent along x = vehicle length
    width = t["height"].to_numpy()
    xc = t["x"].to_numpy() + 0.5 * length
    yc = t["y"].to_numpy() + 0.5 * width
    # Along the direction of travel (+x for direction 2), and to the driver's left
    # (+y for direction 1, -y for direction 2).
    long_sign = np.where(direction == 2, 1.0, -1.0)
    lat_sign = -long_sign
    road = road or rec.road
    return pd.DataFrame({
        "id": t["id"].to_numpy().astype(np.int32),
        "frame": t["frame"].to_numpy().astype(np.int32),
        "direction": direction,
        "laneId": t["laneId"].to_numpy().astype(np.int16),
        "lane": road.lane_of_laneid(direction, t["laneId"].to_numpy()).astype(np.int8),
        "x": xc,
        "y": yc,
        "s": road.s_of_x(direction, xc),
        "d": road.d_of_y(direction, yc),
        "v_s": long_sign * t["xVelocity"].to_numpy(),
        "v_d": lat_sign * t["yVelocity"].to_numpy(),
        "a_s": long_sign * t["xAcceleration"].to_numpy(),
        "a_d": lat_sign * t["yAcceleration"].to_numpy(),
        "length": length.astype(np.float32),
        "width": width.astype(np.float32),
        "truck": truck,
    }, columns=list(ROAD_TABLE_COLUMNS), copy=False)  # new arrays, taken as they are: joining them
    # into one block per dtype would hold the float columns twice (~340 MB at 4.7M rows)
