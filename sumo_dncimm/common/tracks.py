"""Where each track's rows are: the bookkeeping of every table sorted by (id, frame).

highD's tracks, the road-frame table, a free run's log turned into a table: all hold one
row per (track, frame), sorted by track id and then frame, with the frames of a track
consecutive. :class:`TrackIndex` is computed once from the id and frame columns and
answers every question code used to re-derive by hand (first row of a track, its
length, the row of (id, frame), whether a row starts or ends its track).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class TrackIndex:
    """Tracks of a table of ``n_rows`` rows: ``ids [T]`` (increasing), ``first [T]`` row of
    each track's first frame, ``length [T]`` rows, ``first_frame [T]``."""

    ids: np.ndarray
    first: np.ndarray
    length: np.ndarray
    first_frame: np.ndarray
    n_rows: int

    @classmethod
    def of(cls, ids: np.ndarray, frames: np.ndarray) -> "TrackIndex":
        """The index of rows with track ``ids [N]`` and ``frames [N]`` (sorted by id, then frame)."""
        ids, frames = np.asarray(ids), np.asarray(frames)
        n = len(ids)
        first = np.flatnonzero(np.r_[True, ids[1:] != ids[:-1]]) if n else np.empty(0, np.int64)
        length = np.diff(np.r_[first, n])
        return cls(ids[first], first, length, frames[first], n)

    def __len__(self) -> int:
        return len(self.ids)

    @property
    def last(self) -> np.ndarray:
        """[T] row of each track's last frame."""
        return self.first + self.length - 1

    def start_of_rows(self) -> np.ndarray:
        """[N] first row of each row's track."""
        return np.repeat(self.first, self.length)

    def is_first(self) -> np.ndarray:
        """[N] the row is its track's first."""
        out = np.zeros(self.n_rows, bool)
        out[self.first] = True
        return out

    def is_last(self) -> np.ndarray:
        """[N] the row is its track's last."""
        out = np.zeros(self.n_rows, bool)
        out[self.last] = True
        return out

    def changes(self, values) -> np.ndarray:
        """Rows whose value differs from the previous row of the same track (for laneId:
        the lane crossings)."""
        v = np.asarray(values)
        differs = np.r_[False, v[1:] != v[:-1]]
        differs[self.first] = False
        return np.flatnonzero(differs)

    def run_start(self, values) -> np.ndarray:
        """[N] first row of the run of equal ``values`` within its track that each row is in."""
        n = self.n_rows
        new_run = np.zeros(n, bool)
        new_run[self.changes(values)] = True
        new_run[self.first] = True
        return np.maximum.accumulate(np.where(new_run, np.arange(n), 0)) if n else np.empty(0, np.int64)

    def track_of(self, ids) -> tuple[np.ndarray, np.ndarray]:
        """(position of each id among the tracks [M], whether it is there [M])."""
        ids = np.asarray(ids)
        if len(self.ids) == 0:
            return np.zeros(len(ids), np.int64), np.zeros(len(ids), bool)
        k = np.minimum(np.searchsorted(self.ids, ids), len(self.ids) - 1)
        return k, self.ids[k] == ids

    def rows_of(self, track_id) -> np.ndarray:
        """Rows of one track, first to last (empty when it is not there)."""
        k, found = self.track_of(np.array([track_id]))
        if not found[0]:
            return np.empty(0, np.int64)
        return np.arange(self.first[k[0]], self.first[k[0]] + self.length[k[0]])

    def row_of(self, ids, frames) -> tuple[np.ndarray, np.ndarray]:
        """(row of each (id, frame) [M], whether that row exists [M]); rows where it does
        not are 0, so the result can index arrays directly under the mask."""
        k, found = self.track_of(ids)
        if len(self.ids) == 0:
            return np.zeros(len(k), np.int64), found
        offset = np.asarray(frames) - self.first_frame[k]
        found &= (offset >= 0) & (offset < self.length[k])
        return np.where(found, self.first[k] + offset, 0), found
