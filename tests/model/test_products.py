"""The bank's matrix products: oneDNN for big ones only where it gives mm's bits."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from sumo_dncimm.commands.bench import _frame_features
from sumo_dncimm.model import products
from sumo_dncimm.model.bank import IntentionBank
from sumo_dncimm.model.modelfile import load_model
from sumo_dncimm.model.products import LinearProduct
from sumo_dncimm.pretrained import pretrained_path


def _w(k=128, n=64, seed=0):
    return np.random.default_rng(seed).standard_normal((k, n)).astype(np.float32)


def _x(m, k=128, seed=1):
    return np.random.default_rng(seed).standard_normal((m, k)).astype(np.float32)


def test_products_are_mm_bit_for_bit_at_every_size():
    w = _w()
    p = LinearProduct(w, 100)
    for m in (1, 2, 3, 5, 40, p._min_rows - 1, p._min_rows, p._min_rows + 1, 300, 900, 4001):
        assert np.array_equal(p(_x(m)), torch.mm(torch.from_numpy(_x(m)), torch.from_numpy(w)).numpy()), m


def test_the_bank_sends_its_products_to_onednn_from_the_same_vehicle_count():
    model, _ = load_model(pretrained_path())
    bank = IntentionBank(model)
    rows = {k: p._min_rows for k, p in bank._products.items()}
    v = products.ONEDNN_MIN_VEHICLES
    assert rows == {"w_base": v, "w2t": v * bank.H, "wht": v * bank.H}
    assert LinearProduct(_w(), 1)._min_rows == 4  # never below four rows (mm's small-m kernels differ)


def _counting(monkeypatch, offset=0.0):
    """oneDNN's kernel replaced by one that counts its calls (and is off by ``offset``)."""
    calls = []
    real = torch.ops.mkldnn._linear_pointwise

    def fake(x, w, b, *args):
        calls.append(x.shape[0])
        return real(x, w, b, *args) + offset

    monkeypatch.setattr(products, "_onednn_linear", lambda: fake)
    return calls


@pytest.mark.skipif(not torch.backends.mkldnn.is_available(), reason="a torch without oneDNN")
def test_small_products_go_to_mm_and_big_ones_to_onednn(monkeypatch):
    calls = _counting(monkeypatch)
    p = LinearProduct(_w(), 100)
    assert p.onednn
    calls.clear()
    p(_x(p._min_rows - 1))
    assert calls == []
    p(_x(p._min_rows))
    p(_x(900))
    assert calls == [p._min_rows, 900]


def test_kernels_that_disagree_leave_everything_to_mm(monkeypatch):
    calls = _counting(monkeypatch, offset=1e-3)
    w = _w()
    p = LinearProduct(w, 100)
    assert not p.onednn
    n_probe = len(calls)
    out = p(_x(900))
    assert len(calls) == n_probe  # not called again after the check
    assert np.array_equal(out, torch.mm(torch.from_numpy(_x(900)), torch.from_numpy(w)).numpy())


def test_float64_and_a_torch_without_onednn_stay_with_mm(monkeypatch):
    w64 = _w().astype(np.float64)
    p = LinearProduct(w64, 100)
    assert not p.onednn  # oneDNN's linear takes no float64
    x = _x(900).astype(np.float64)
    assert np.array_equal(p(x), torch.mm(torch.from_numpy(x), torch.from_numpy(w64)).numpy())
    monkeypatch.setattr(products, "_onednn_linear", lambda: None)
    assert not LinearProduct(_w(), 100).onednn


def test_the_check_leaves_torch_threads_as_they_were(monkeypatch):
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        LinearProduct(_w(), 100)
        assert torch.get_num_threads() == 2
        _counting(monkeypatch, offset=1e-3)  # the check fails on its first (one-thread) round
        assert not LinearProduct(_w(), 100).onednn
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)


def test_the_bank_gives_the_same_bits_with_onednn_and_with_mm_alone():
    model, _ = load_model(pretrained_path())
    _, _, feats = _frame_features(300)
    keys = np.arange(300)
    fast, plain = IntentionBank(model), IntentionBank(model)
    plain._products = {k: LinearProduct(p.w.numpy(), None) for k, p in fast._products.items()}
    assert not any(p.onednn for p in plain._products.values())
    for _ in range(5):
        a, b = fast.step(keys, feats), plain.step(keys, feats)
    assert np.isfinite(a.log_mu).all()
    assert np.array_equal(a.log_mu, b.log_mu) and np.array_equal(a.delta, b.delta) \
        and np.array_equal(a.r_centred, b.r_centred)
