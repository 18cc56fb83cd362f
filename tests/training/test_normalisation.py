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
