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


# --- the network's layers in training -------------------------------------------------
def _layer(i=186, o=128, seed=0):
    torch.manual_seed(seed)
    layer = torch.nn.Linear(i, o)
    torch.nn.init.normal_(layer.bias)  # a bias that matters
    return layer


def _forward_backward(fn, layer, x):
    layer.zero_grad(set_to_none=True)
    x = x.detach().clone().requires_grad_(True)
    y = fn(x)
    (y * torch.linspace(-1, 1, y.numel()).reshape(y.shape)).sum().backward()
    return y.detach(), x.grad, layer.weight.grad.clone(), layer.bias.grad.clone()


@pytest.mark.parametrize("shape", [(300, 186), (20, 25, 186)])
def test_a_layer_by_onednn_gives_its_bits_and_gradients(monkeypatch, shape):
    calls = _counting(monkeypatch)
    layer = _layer()
    x = torch.randn(*shape)
    ours = _forward_backward(lambda t: products.linear(t, layer), layer, x)
    theirs = _forward_backward(layer, layer, x)
    assert calls, "oneDNN was not used"
    for a, b in zip(ours, theirs):
        assert a.shape == b.shape and torch.equal(a, b)


def test_small_non_contiguous_or_float64_inputs_are_the_layer_itself(monkeypatch):
    calls = _counting(monkeypatch)
    layer = _layer(64, 32)
    products.linear(torch.randn(products.LINEAR_MIN_ROWS, 64), layer)
    n = len(calls)
    assert n > 0
    products.linear(torch.randn(products.LINEAR_MIN_ROWS - 1, 64), layer)
    products.linear(torch.randn(64, 2 * products.LINEAR_MIN_ROWS).t(), layer)  # not contiguous
    products.linear(torch.randn(500, 64, dtype=torch.float64), layer.double())
    assert len(calls) == n


def test_a_kernel_that_disagrees_is_not_used_for_layers(monkeypatch):
    calls = _counting(monkeypatch, offset=1e-3)
    products._LAYER_AGREES.clear()
    layer = _layer(64, 32)
    x = torch.randn(500, 64)
    try:
        y = products.linear(x, layer)
        probes = len(calls)
        assert torch.equal(y, layer(x))
        products.linear(x, layer)
        assert len(calls) == probes  # checked once, then left alone
    finally:
        products._LAYER_AGREES.clear()


def test_training_steps_give_the_same_weights_with_onednn_and_without(monkeypatch):
    """Ten AdamW steps of the calibration network on the same batches: bit for bit the
    same weights whether its layers run by oneDNN or by torch alone."""
    from sumo_dncimm.model.calibration import CalibrationNet

    def train(use):
        if not use:
            monkeypatch.setattr(products, "_onednn_linear", lambda: None)
        torch.manual_seed(0)
        net = CalibrationNet()
        for head in (net.fc_tr, net.fc_like):  # heads off zero, so every layer gets a gradient
            torch.nn.init.normal_(head.weight, std=0.1)
        opt = torch.optim.AdamW(net.parameters(), lr=1e-2)
        g = torch.Generator().manual_seed(1)
        for _ in range(10):
            x = torch.randn(32, 25, 186, generator=g)
            delta, r = net(x)
            loss = (delta ** 2).mean() + (r * torch.randn(r.shape, generator=g)).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
        monkeypatch.undo()
        return net.state_dict()

    calls = _counting(monkeypatch)
    fast = train(True)
    assert calls
    plain = train(False)
    assert all(torch.equal(fast[k], plain[k]) for k in fast)
