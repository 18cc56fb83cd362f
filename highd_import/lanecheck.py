"""Do the file's laneId and the lane of the vehicle centre agree?

One rule names a vehicle's lane everywhere in this project: the lane that contains the
vehicle's centre (between the recording's markings). Labels come from highD's laneId,
which highD documents only as "the lane"; on generated recordings it *is* the lane of the
true centre, and the written (noisy) centre strays from it for a frame or two at a
crossing. :func:`lane_agreement` measures, per recording, how often the two disagree
(all rows, and within ``NEAR_CROSSING_S`` of a crossing) and how many crossings are
*flickers*: the track goes back to the lane it left within ``FLICKER_S``. The importer
records the figures and warns (does not fail) where laneId flickers or disagreement
exceeds ``DISAGREE_WARN`` of the rows.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd

from .roadframe import RoadGeometry

NEAR_CROSSING_S = 1.0  # [s] window around a crossing in which disagreements are counted apart
FLICKER_S = 1.0  # [s] a return to the lane left within this is a flicker
DISAGREE_WARN = 0.005  # [-] share of rows above which the importer warns


@dataclass(frozen=True)
class LaneAgreement:
    rows: int
    disagree_rows: int  # laneId and the centre's lane differ
    near_crossing_rows: int  # rows within NEAR_CROSSING_S of a crossing
    near_crossing_disagree: int
    crossings: int
    flickers: int  # crossings undone within FLICKER_S

    @property
    def share(self) -> float:
        return self.disagree_rows / self.rows if self.rows else 0.0

    def warning(self) -> str | None:
        """One line for the importer, or None when laneId looks as expected."""
        if self.flickers == 0 and self.share <= DISAGREE_WARN:
            return None
        return (f"laneId and the lane of the vehicle centre disagree on {self.disagree_rows} of {self.rows} "
                f"rows ({100 * self.share:.2f} %; {self.near_crossing_disagree} within {NEAR_CROSSING_S:g} s of "
                f"a crossing), {self.flickers} of {self.crossings} crossings undone within {FLICKER_S:g} s")

    def to_dict(self) -> dict:
        return {**asdict(self), "share": self.share}


def centre_lane(road: RoadGeometry, direction: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Lane from the right (0) that contains lateral position ``d`` on each row's carriageway."""
    lane = np.zeros(len(d), np.int64)
    for cw in (road.upper, road.lower):
        m = direction == cw.direction
        b = cw.boundaries
        lane[m] = np.clip(np.searchsorted(b, d[m], side="right") - 1, 0, len(b) - 2)
    return lane


def lane_agreement(road: RoadGeometry, table: pd.DataFrame, events: pd.DataFrame,
                   frame_rate: int) -> LaneAgreement:
    """The figures of the module docstring for one recording's road-frame table."""
    direction = table["direction"].to_numpy()
    differ = centre_lane(road, direction, table["d"].to_numpy()) != table["lane"].to_numpy()
    ids, frames, lane_id = (table[c].to_numpy() for c in ("id", "frame", "laneId"))
    near = np.zeros(len(table), bool)
    flickers = 0
    if len(events):
        first = np.flatnonzero(np.r_[True, ids[1:] != ids[:-1]])
        start = dict(zip(ids[first], first))
        first_frame = dict(zip(ids[first], frames[first]))
        w = int(round(NEAR_CROSSING_S * frame_rate))
        f = int(round(FLICKER_S * frame_rate))
        ev = events.sort_values(["id", "crossFrame"])
        for tid, cross, frm in zip(ev["id"], ev["crossFrame"], ev["fromLane"]):  # per event: a few per track
            r = start[tid] + int(cross - first_frame[tid])
            lo, hi = max(r - w, start[tid]), r + w
            seg = slice(lo, min(hi, len(ids)))
            near[seg] |= ids[seg] == tid
            after = slice(r, min(r + f, len(ids)))
            flickers += int(((lane_id[after] == frm) & (ids[after] == tid)).any())
    return LaneAgreement(int(len(table)), int(differ.sum()), int(near.sum()), int((differ & near).sum()),
                         int(len(events)), flickers)
