"""Training windows on disk: a RowStore reads what the array would give, its moments are
numpy's, and the parts of recordings built one at a time are the window set built from
all of them at once (and train the same model)."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import torch

from sumo_dncimm.training.dataset import WindowSet, build_windows
from sumo_dncimm.training.store import BASE_FILE, RowStore, load_parts, write_part
from sumo_dncimm.training.train import _column_stats, normalisation
from window_sets import random_window_set as _random_set


def test_parts_read_back_as_the_concatenated_set(tmp_path):
    rng = np.random.default_rng(4)
    sets = [_random_set(rng, 300 + 50 * k, 40 + k, f"{k + 1:02d}") for k in range(3)]
    folders = [write_part(ws, tmp_path / f"{k + 1:02d}") for k, ws in enumerate(sets)]
    write_part(None, tmp_path / "04")  # a recording without samples: skipped
    got = load_parts(folders + [tmp_path / "04"])
    assert isinstance(got.base, RowStore) and got.base.shape == (sum(len(s.base) for s in sets), 183)
    base = np.concatenate([s.base for s in sets])
    offsets = np.cumsum([0] + [len(s.base) for s in sets[:-1]])
    windows = np.concatenate([s.windows + o for s, o in zip(sets, offsets)])
    np.testing.assert_array_equal(got.windows, windows)
    for k in ("z", "targets", "lanes_valid"):
        np.testing.assert_array_equal(getattr(got, k), np.concatenate([getattr(s, k) for s in sets]))
    np.testing.assert_array_equal(got.label, np.concatenate([s.label for s in sets]))
    pd.testing.assert_frame_equal(got.samples, pd.concat([s.samples for s in sets], ignore_index=True))
    # indexing across parts, any shape, as the array would
    idx = rng.integers(0, len(base), (17, 26))
    np.testing.assert_array_equal(got.base[idx], base[idx])
    np.testing.assert_array_equal(got.base[windows[:, -1]], base[windows[:, -1]])
    mem = WindowSet(base, got.z, got.targets, got.lanes_valid, got.windows, got.horizon, got.label, got.samples)
    for a, b in zip(got.inputs(np.arange(5, 30)), mem.inputs(np.arange(5, 30))):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(got.sample_features(), mem.sample_features())
    # the trainer's normalisation, in chunks without a float64 copy, equals numpy's
    mean, std = _column_stats(got.base)
    np.testing.assert_allclose(mean, base.astype(np.float64).mean(axis=0), rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(std, base.astype(np.float64).std(axis=0), rtol=1e-12)
    for a, b in zip(normalisation(got), normalisation(mem)):  # chunked differently: to float32 rounding
        torch.testing.assert_close(a, b, rtol=1e-6, atol=0)
    with pytest.raises(IndexError):
        got.base[np.array([len(base)])]
    with pytest.raises(TypeError):
        got.base[np.array([0.5])]
    assert load_parts([tmp_path / "04"]) is None


def test_a_killed_writer_leaves_no_part(tmp_path, monkeypatch):
    ws = _random_set(np.random.default_rng(1), 200, 10, "01")

    def boom(*a, **k):
        raise RuntimeError("killed")

    monkeypatch.setattr(pd.DataFrame, "to_parquet", boom)
    with pytest.raises(RuntimeError):
        write_part(ws, tmp_path / "01")
    assert not (tmp_path / "01").exists()
    monkeypatch.undo()
    write_part(ws, tmp_path / "01")
    assert (tmp_path / "01" / BASE_FILE).stat().st_size == 200 * 183 * 4


@pytest.mark.sumo
def test_parts_equal_build_windows_of_all_recordings(imported, tmp_path):
    from sumo_dncimm.commands.train import samples_of
    from sumo_dncimm.sources.recording import open_recordings

    recs = open_recordings(imported, "01,02,03")
    samples = samples_of(recs, 0.5, 3)
    whole = build_windows(recs, samples)
    folders = []
    for rec in recs:  # one recording at a time, as reproduce's windows jobs do
        folders.append(write_part(build_windows([rec], samples_of([rec], 0.5, 3)), tmp_path / rec.rid))
    parts = load_parts(folders)
    assert len(parts) == len(whole) > 100
    np.testing.assert_array_equal(parts.base[np.arange(len(parts.base))], whole.base)
    for k in ("z", "targets", "lanes_valid", "windows", "horizon", "label"):
        np.testing.assert_array_equal(getattr(parts, k), getattr(whole, k))
    pd.testing.assert_frame_equal(parts.samples, whole.samples, check_dtype=False)
