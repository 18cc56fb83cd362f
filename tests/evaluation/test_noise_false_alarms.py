"""The shipped model under position noise: a few centimetres must not turn lane keeping
into alarms (issue 8: 3 cm once gave 7,000+ false alarms per hour).

On the session's small generated set (SUMO's sublane drivers with wander, recorded
exactly; 2.6 hours of lane keeping), the shipped model runs on the positions as written
and with the sensor model's 3 cm per axis and frame added. Measured when the model was
shipped (2 s IMM, argmax; seed 0 of the README's recipe on wmix60): 54 false alarms per
hour clean, 96 with 3 cm; macro F1 1.000 / 0.978 clean, 1.000 / 0.967 with noise at 1 / 2 s. The bounds leave room for
another machine's rounding, not for a regression of the kind the round-1 slope features
showed (thousands per hour).
"""
from __future__ import annotations

import pytest

from sumo_dncimm.evaluation.robustness import noise_sweep
from sumo_dncimm.model.modelfile import load_model
from sumo_dncimm.pretrained import MODEL_FILE
from sumo_dncimm.sources.recording import open_recordings

NOISE_M = 0.03  # [m] the sensor noise of a tracker without smoothing
FA_BOUND_PER_H = 150.0  # [1/h] false alarms per hour of lane keeping, 2 s IMM, at 3 cm
FA_RISE_PER_H = 100.0  # [1/h] at most this many more than without noise
F1_DROP = 0.05  # [-] macro F1 at 1 and 2 s falls by at most this much


@pytest.fixture(scope="module")
def sweep(imported):
    model, _ = load_model(MODEL_FILE)
    recs = open_recordings(imported)
    clean, noisy = noise_sweep(model, recs, [0.0, NOISE_M])
    return clean.metrics, noisy.metrics


def test_noise_does_not_raise_false_alarms_beyond_a_bound(sweep):
    clean, noisy = sweep
    fa_clean = clean.horizons[2].false_alarms_per_hour
    fa_noisy = noisy.horizons[2].false_alarms_per_hour
    assert noisy.horizons[2].lane_keeping_hours > 0.5
    assert fa_noisy <= FA_BOUND_PER_H, (fa_clean, fa_noisy)
    assert fa_noisy <= fa_clean + FA_RISE_PER_H, (fa_clean, fa_noisy)


def test_noise_costs_little_macro_f1_at_one_and_two_seconds(sweep):
    clean, noisy = sweep
    for h in (1, 2):
        assert noisy.horizons[h].macro_f1 >= clean.horizons[h].macro_f1 - F1_DROP, h
