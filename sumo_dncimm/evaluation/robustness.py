"""Robustness to sensing: the same model and recordings, with position noise added.

For each noise level the recordings' vehicle positions are perturbed by the sensor model
(:mod:`sumo_dncimm.sensor`, independent Gaussian error per axis and frame, through
:func:`~sumo_dncimm.sources.recording.with_position_noise`) *before* the features, and the
model is run and scored as ``evaluate`` does. Labels stay the recording's (laneId).
"""
from __future__ import annotations

from dataclasses import dataclass

from ..evaluation.metrics import Metrics
from ..evaluation.offline import run_recording
from ..evaluation.score import score
from ..sources.recording import RecordingData, with_position_noise

NOISE_SEED = 0  # [-] seed of the added noise: the same levels give the same noise


@dataclass
class NoiseResult:
    """The scores at one noise level [m] (per axis and frame)."""

    noise_m: float
    metrics: Metrics

    def to_dict(self) -> dict:
        return {"noise_m": self.noise_m, "metrics": self.metrics.to_dict()}


def noise_sweep(model, recs: list[RecordingData], levels: list[float], seed: int = NOISE_SEED,
                progress=None) -> list[NoiseResult]:
    """Run and score ``model`` on ``recs`` with each noise level added to the positions."""
    out = []
    for sd in levels:
        noisy = [with_position_noise(r, sd, seed) for r in recs]
        runs = [run_recording(model, r, progress=progress) for r in noisy]
        out.append(NoiseResult(float(sd), score(noisy, [run.log_mu for run in runs])))
    return out
