"""What a figure draws from: recordings, the posteriors of their rows, and what produced them.

A :class:`Source` holds, per recording, the recording (rows, labels) and the posteriors
``log_mu [N, H, 3]`` of its rows, with the calibration signals when known, whether they
come from a co-simulation run's prediction log or from a model run offline. Rows not
computed hold NaN. Figures only read them: the commands build sources and compute the
posteriors a figure needs (:mod:`sumo_dncimm.commands.figures`).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import settings
from ..features import RecordingContext
from ..sources.recording import RecordingData

H = len(settings.HORIZONS_S)


@dataclass
class Posteriors:
    """One recording and the posteriors of its rows (NaN where not computed)."""

    rec: RecordingData
    log_mu: np.ndarray  # [N, H, 3]
    delta: np.ndarray | None = None  # [N, H, 3, 3]
    r_centred: np.ndarray | None = None  # [N, H, 3]
    vehicle_names: np.ndarray | None = None  # track id -> name shown (free runs: SUMO ids)
    _ctx: RecordingContext | None = field(default=None, repr=False)

    @classmethod
    def empty(cls, rec: RecordingData) -> "Posteriors":
        """Nothing computed yet."""
        return cls(rec, np.full((len(rec.table), H, 3), np.nan, np.float32))

    def context(self) -> RecordingContext:
        """Features of the recording (built once, on first use)."""
        if self._ctx is None:
            self._ctx = RecordingContext(*self.rec.snapshot())
        return self._ctx

    def vehicle_label(self, track_id: int) -> str:
        if self.vehicle_names is not None:
            return str(self.vehicle_names[int(track_id) - 1])
        return str(int(track_id))

    def track_rows(self, track_id: int) -> np.ndarray:
        return self.rec.tracks.rows_of(track_id)

    def missing(self, track_id: int, signals: bool = False) -> bool:
        """Whether any row of the track lacks its posterior (or, with ``signals``, its
        calibration signals)."""
        rows = self.track_rows(track_id)
        if signals:
            return self.delta is None or bool(np.isnan(self.delta[rows]).any())
        return bool(np.isnan(self.log_mu[rows, 0, 0]).any())


@dataclass(frozen=True)
class ModelFacts:
    """What figures show of a DNC-IMM: its variant, the strengths of its corrections and
    the base transition ``log_pi_base [3, 3]``."""

    variant: str
    alpha: float
    beta: float
    log_pi_base: np.ndarray


@dataclass
class Source:
    """Posteriors of one or more recordings, and what produced them."""

    kind: str  # "replay" | "free" | "offline"
    label: str  # for titles: what was run on what
    items: list[Posteriors]
    model_path: Path | None = None
    model: ModelFacts | None = None  # known when the model file is at hand
    info: dict = field(default_factory=dict)
    model_sha256: str | None = None

    @property
    def has_features(self) -> bool:
        """Recording features (gaps) exist: not for free runs, whose log holds no neighbours."""
        return self.kind != "free"


def lane_change_tracks(rec: RecordingData) -> np.ndarray:
    return np.unique(rec.events["id"].to_numpy()) if len(rec.events) else np.empty(0, np.int64)
