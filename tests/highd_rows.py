"""Hand-written highD recordings for the importer's tests.

A 3+3 road (laneIds 2,3,4 upper; 6,7,8 lower) with four tracks: a car on each
carriageway changing to its left, a car keeping its lane, and a truck.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from highd_import.columns import RECORDING_META_COLUMNS, TRACKS_COLUMNS, TRACKS_META_COLUMNS

UPPER = [8.0, 11.8, 15.5, 19.2]
LOWER = [22.0, 25.7, 29.4, 33.2]


def _lane_centre(markings, k_top):
    return 0.5 * (markings[k_top] + markings[k_top + 1])


def _track(tid, direction, first, n, x0, speed, lane_ids, change_at=None, length=4.5, width=1.9):
    """Rows of one track; ``lane_ids`` = (from, to) highD laneIds; change centred at ``change_at``."""
    frames = np.arange(first, first + n)
    t = (frames - first) / 25.0
    sign = 1.0 if direction == 2 else -1.0
    xc = x0 + sign * speed * t
    markings = UPPER if direction == 1 else LOWER
    first_id = 2 if direction == 1 else 6
    y_from = _lane_centre(markings, lane_ids[0] - first_id)
    y_to = _lane_centre(markings, lane_ids[-1] - first_id)
    if change_at is None:
        yc = np.full(n, y_from)
    else:  # a smooth 5 s manoeuvre, crossing at its middle
        tau = np.clip((frames - change_at) / (5 * 25) + 0.5, 0.0, 1.0)
        yc = y_from + (y_to - y_from) * (3 * tau**2 - 2 * tau**3)
    yvel = np.gradient(yc) * 25.0
    boundary = [m for m in markings]
    lane_k = np.searchsorted(boundary, yc, side="right") - 1
    lane = first_id + lane_k
    rows = pd.DataFrame({c: 0.0 for c in TRACKS_COLUMNS}, index=range(n))
    rows["frame"] = frames
    rows["id"] = tid
    rows["x"] = xc - length / 2
    rows["y"] = yc - width / 2
    rows["width"] = length
    rows["height"] = width
    rows["xVelocity"] = sign * speed
    rows["yVelocity"] = yvel
    rows["frontSightDistance"] = np.where(direction == 2, 420 - xc, xc)
    rows["backSightDistance"] = 420 - rows["frontSightDistance"]
    rows["laneId"] = lane
    return rows


def write_recording(folder: Path, rid: str = "01") -> Path:
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    tracks = pd.concat([
        _track(1, 2, 1, 250, 10.0, 30.0, (8, 7), change_at=120),
        _track(2, 1, 5, 250, 410.0, 32.0, (2, 3), change_at=150),
        _track(3, 2, 10, 200, 60.0, 28.0, (7,)),
        _track(4, 1, 1, 300, 400.0, 24.0, (2,), length=12.0, width=2.5),
    ], ignore_index=True)
    for c in TRACKS_COLUMNS:
        if c not in ("x", "y", "width", "height", "xVelocity", "yVelocity", "xAcceleration",
                     "yAcceleration", "frontSightDistance", "backSightDistance", "dhw", "thw",
                     "ttc", "precedingXVelocity"):
            tracks[c] = tracks[c].astype(np.int64)
    tracks = tracks.sort_values(["id", "frame"])
    tracks[list(TRACKS_COLUMNS)].to_csv(folder / f"{rid}_tracks.csv", index=False, float_format="%.3f")
    meta_rows = []
    for tid, g in tracks.groupby("id"):
        vx = g["xVelocity"].abs()
        meta_rows.append({
            "id": tid, "width": g["width"].iloc[0], "height": g["height"].iloc[0],
            "initialFrame": g["frame"].min(), "finalFrame": g["frame"].max(),
            "numFrames": len(g), "class": "Truck" if g["width"].iloc[0] > 8 else "Car",
            "drivingDirection": 2 if g["xVelocity"].mean() > 0 else 1,
            "traveledDistance": float(vx.sum() / 25), "minXVelocity": vx.min(),
            "maxXVelocity": vx.max(), "meanXVelocity": vx.mean(), "minDHW": -1, "minTHW": -1,
            "minTTC": -1, "numLaneChanges": int((g["laneId"].diff().fillna(0) != 0).sum()),
        })
    pd.DataFrame(meta_rows, columns=list(TRACKS_META_COLUMNS)).to_csv(
        folder / f"{rid}_tracksMeta.csv", index=False, float_format="%.3f")
    rec = {
        "id": int(rid), "frameRate": 25, "locationId": 2, "speedLimit": -1, "month": "09.2017",
        "weekDay": "Tue", "startTime": "08:38", "duration": 12.0, "totalDrivenDistance": 1000.0,
        "totalDrivenTime": 40.0, "numVehicles": 4, "numCars": 3, "numTrucks": 1,
        "upperLaneMarkings": ";".join(map(str, UPPER)),
        "lowerLaneMarkings": ";".join(map(str, LOWER)),
    }
    pd.DataFrame([rec], columns=list(RECORDING_META_COLUMNS)).to_csv(
        folder / f"{rid}_recordingMeta.csv", index=False)
    return folder
