"""The bank's two backends (compiled numba kernels, torch) are one model: equal posteriors."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from sumo_dncimm.features import N_FEATURES, RowFeatures
from sumo_dncimm.model import bank as bank_mod
from sumo_dncimm.model.bank import IntentionBank
from sumo_dncimm.model.modelfile import load_model
from sumo_dncimm.pretrained import pretrained_path

from test_model import _random_model

TARGETS = np.array([1.875, 5.625, -1.875])


def _drive(banks, steps=1500, n=30, seed=0, nan_at=None):
    """Step every bank with the same frames: n vehicle slots with churn (a few leave and
    come back under new keys), lateral drift and lane changes, random context features.
    Returns the largest deviation of the posteriors (probabilities), deltas and r."""
    rng = np.random.default_rng(seed)
    key = np.arange(n)
    d = 1.875 + rng.normal(0, 0.2, n)
    vd = np.zeros(n)
    worst = np.zeros(3)
    moved = 0.0
    for t in range(steps):
        if t % 50 == 25:  # some vehicles leave; their slot comes back as a new vehicle
            gone = rng.random(n) < 0.1
            key = np.where(gone, key + 1000 * (t + 1), key)
        present = np.flatnonzero(rng.random(n) > 0.03)
        start = rng.random(n) < 0.004
        vd = np.where(start, rng.choice([-0.8, 0.8], n), vd * 0.995)
        d = d + vd * 0.04 + rng.normal(0, 0.01, n)
        z = np.stack([np.full(n, 1.2 * t), d, np.full(n, 30.0), vd + rng.normal(0, 0.05, n)], 1)
        if nan_at is not None and t == nan_at:
            z[0, 1] = np.nan
        k = len(present)
        feats = RowFeatures(rng.normal(size=(k, N_FEATURES - 3)).astype(np.float32), z[present],
                            np.tile(TARGETS, (k, 1)).astype(np.float32), np.ones((k, 3), bool))
        outs = [b.step(key[present], feats) for b in banks]
        a, b = outs[0], outs[1]
        fin = np.isfinite(a.log_mu)
        assert (fin == np.isfinite(b.log_mu)).all(), f"step {t}: non-finite rows differ"
        worst = np.maximum(worst, [np.abs(np.exp(a.log_mu[fin]) - np.exp(b.log_mu[fin])).max(initial=0),
                                   np.abs(a.delta - b.delta)[np.isfinite(a.delta)].max(initial=0),
                                   np.abs(a.r_centred - b.r_centred)[np.isfinite(a.r_centred)].max(initial=0)])
        moved = max(moved, np.exp(a.log_mu[fin][..., 1:]).max(initial=0))
    return worst, moved


@pytest.mark.parametrize("variant", ["full", "likelihood-only", "transition-only", "no-neural"])
def test_compiled_bank_equals_torch_bank_in_float64_over_1500_steps(variant):
    m = _random_model(variant)
    worst, moved = _drive([IntentionBank(m, dtype=torch.float64, backend="torch"),
                           IntentionBank(m, dtype=torch.float64, backend="compiled")])
    assert worst.max() < 1e-6, worst
    assert moved > 0.5  # the posteriors did move toward a lane change somewhere


def test_compiled_bank_equals_torch_bank_with_six_state_models():
    """Models whose modes move differently along the road are not reduced to the lateral
    half: the bank then runs the general kernel (imm_row) for every row, still equal."""
    from sumo_dncimm.imm import MotionModels

    full = MotionModels.from_settings(dtype=torch.float32)
    F = full.F.clone()
    F[1, 0, 2] *= 1.01
    six = MotionModels(F=F, Q=full.Q, g=full.g, H=full.H, R=full.R, pi_base=full.pi_base,
                       mu0=full.mu0, P0_diag=full.P0_diag, dt=full.dt)
    m = _random_model()
    m6 = type(m)(models=six)
    m6.load_state_dict(m.state_dict(), strict=False)
    m6.eval()
    banks = [IntentionBank(m6, dtype=torch.float64, backend="torch"),
             IntentionBank(m6, dtype=torch.float64, backend="compiled")]
    assert not banks[1].reduced
    worst, moved = _drive(banks, steps=400)
    assert worst.max() < 1e-6, worst
    assert moved > 0.5


def test_compiled_bank_equals_torch_bank_with_the_shipped_model():
    model, _ = load_model(pretrained_path())
    worst, _ = _drive([IntentionBank(model, dtype=torch.float64, backend="torch"),
                       IntentionBank(model, dtype=torch.float64, backend="compiled")], steps=600)
    assert worst.max() < 1e-6, worst
    # the default (float32 network) stays within float32 rounding of the torch path
    worst32, _ = _drive([IntentionBank(model, backend="torch"), IntentionBank(model)], steps=300)
    assert worst32.max() < 2e-4, worst32


def test_compiled_bank_drops_a_non_finite_vehicle_like_the_torch_bank():
    m = _random_model()
    banks = [IntentionBank(m, dtype=torch.float64, backend="torch"),
             IntentionBank(m, dtype=torch.float64, backend="compiled")]
    worst, _ = _drive(banks, steps=60, n=5, nan_at=30)
    assert worst.max() < 1e-6
    assert banks[1].keys.tolist() == banks[0].keys.tolist()


def test_backend_switch(monkeypatch):
    m = _random_model()
    assert IntentionBank(m).backend == "compiled"
    monkeypatch.setenv(bank_mod.BACKEND_ENV, "torch")
    assert IntentionBank(m).backend == "torch"
    monkeypatch.setenv(bank_mod.BACKEND_ENV, "cuda")
    with pytest.raises(ValueError, match="SUMO_DNCIMM_BANK"):
        IntentionBank(m)


def test_offline_run_is_the_same_with_either_backend(tmp_path, monkeypatch):
    """A recording run frame by frame through the online predictor (as the hook does),
    float64: the two backends give the same posteriors."""
    from highd_rows import write_recording

    from sumo_dncimm import predictor
    from sumo_dncimm.evaluation.offline import run_frames
    from sumo_dncimm.sources.recording import open_recordings

    rec = open_recordings(write_recording(tmp_path / "data"))[0]
    model = _random_model(seed=2)
    runs = {}
    for be in ("torch", "compiled"):
        monkeypatch.setattr(predictor, "IntentionBank",
                            lambda m, h, be=be: IntentionBank(m, h, dtype=torch.float64, backend=be))
        runs[be] = run_frames(model, rec)
    a, b = runs["torch"].log_mu, runs["compiled"].log_mu
    assert a.shape == b.shape and np.isfinite(a).any()
    fin = np.isfinite(a)
    assert (fin == np.isfinite(b)).all()
    assert np.abs(np.exp(a[fin]) - np.exp(b[fin])).max() < 1e-6
