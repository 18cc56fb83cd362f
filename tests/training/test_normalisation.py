"""The training split's feature statistics, computed chunk by chunk (no float64 copy of
every window row): numpy's float64 mean and std of the whole array."""
from __future__ import annotations

import numpy as np

from sumo_dncimm.training import train as T


def test_column_stats_over_chunks_equal_numpy_in_float64(monkeypatch):
    monkeypatch.setattr(T, "NORM_CHUNK", 7)  # many chunks, the last one short
    rng = np.random.default_rng(0)
    x = (rng.normal(size=(101, 6)) * [0.01, 1, 30, 200, 1, 1] + [0, 5, -40, 1e3, 3, 0]).astype(np.float32)
    x[:, 4] = 3.0  # a constant column: std 0
    mean, std = T._column_stats(x)
    ref = x.astype(np.float64)
    np.testing.assert_allclose(mean, ref.mean(axis=0), rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(std, ref.std(axis=0), rtol=1e-11, atol=1e-12)
    assert std[4] == 0.0


def test_training_inputs_normalised_in_one_pass_equal_the_models_normalise_bit_for_bit():
    """WindowSet.normalised_inputs (gather + normalise compiled, what training feeds the
    unroll) gives exactly DNCIMM.normalise of the raw window features at steps 1..T-1,
    clipped values, a constant column and NaN included, and the same posterior."""
    import pandas as pd
    import torch

    from sumo_dncimm.model.dncimm import DNCIMM
    from sumo_dncimm.training.dataset import WindowSet

    rng = np.random.default_rng(4)
    U, S, n_t = 60, 9, 26
    base = (rng.normal(size=(U, 183)) * rng.uniform(0.01, 50, 183) + rng.normal(size=183) * 10).astype(np.float32)
    base[:, 7] = 2.5  # constant: std set to 1 by set_normalisation
    base[3, 11] = np.nan
    base[5, 20] = 1e6  # far beyond the clip
    ws = WindowSet(base, rng.normal(size=(U, 4)).astype(np.float32), rng.normal(size=(U, 3)).astype(np.float32),
                   np.ones((U, 3), bool), rng.integers(0, U, size=(S, n_t)), rng.integers(0, 3, S),
                   rng.integers(0, 3, S), pd.DataFrame(index=range(S)))
    torch.manual_seed(0)
    m = DNCIMM()
    m.set_normalisation(*T.normalisation(ws))
    idx = np.array([0, 2, 3, 8])
    z, g, targets, lv = (torch.from_numpy(np.ascontiguousarray(a)) for a in ws.inputs(idx))
    z2, g2, targets2, lv2 = ws.normalised_inputs(idx, m.norm_mean.numpy(), m.norm_std.numpy(), m.feature_clip)
    expect = m.normalise(g[:, 1:].reshape(len(idx) * (n_t - 1), -1)).numpy()
    assert g2.dtype == np.float32 and g2.shape == expect.shape
    np.testing.assert_array_equal(g2, expect)  # bit for bit, NaN where NaN
    assert np.isnan(g2).any() and (np.abs(g2[~np.isnan(g2)]) == m.feature_clip).any()
    for a, b in ((z, z2), (targets, targets2), (lv, lv2)):
        np.testing.assert_array_equal(a.numpy(), b)
    with torch.no_grad():
        a, _ = m.unroll(z, g, targets)
        b, _ = m.unroll_normalised(z, torch.from_numpy(g2), targets)
    torch.testing.assert_close(a, b, rtol=0, atol=0, equal_nan=True)
