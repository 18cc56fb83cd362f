"""The network's matrix products, in the bank and in training: ``x @ W`` by torch.mm or by
oneDNN's linear kernel, the same values bit for bit, whichever is faster for the size.

torch's fp32 ``mm`` (MKL) and oneDNN's ``linear`` (``torch.ops.mkldnn._linear_pointwise``,
what torch's own compiler emits for a linear layer on a CPU) give the same bits on the
project's AMD EPYC VM for every product of four rows or more on one thread, twelve or more
on two. There (AVX-512, one thread) oneDNN is about twice as fast for the bank's big
products (174 -> 92 us for ``[300,183] @ [183,128]``, 185 -> 94 us for ``[900,128] @ [128,64]``; MKL takes a
slower path on AMD), and its fixed cost (~14 us a call) loses to ``mm`` for small ones: the
whole bank step breaks even at about 100 vehicles. So the bank sends all three products
to oneDNN from ONEDNN_MIN_VEHICLES on (one library per step: the first product after
another library's pays a second warm-up) and to ``mm`` below.

Training's layers take the same path (:func:`linear`, the encoder's two layers): the forward
product and the input's gradient by oneDNN, the rest as autograd computes it, so the weights
after training are bit for bit those of plain ``nn.Linear`` (tested), 2x faster products.

Where the two do not agree bit for bit (another CPU, another dtype, a torch without
oneDNN) :class:`LinearProduct` does not use oneDNN at all: it checks at construction,
so that a vehicle's posterior never depends on how many others share its step, and
offline evaluation, replay and the pinned golden values stay what ``mm`` gives.
"""
from __future__ import annotations

import numpy as np
import torch

ONEDNN_MIN_VEHICLES = 100  # [vehicles] the bank's products go to oneDNN from here on (break-even, AMD EPYC VM)


def _onednn_linear():
    """oneDNN's linear kernel, or None where this torch has none."""
    try:
        return torch.ops.mkldnn._linear_pointwise if torch.backends.mkldnn.is_available() else None
    except (AttributeError, RuntimeError):
        return None


def _same_bits(pairs) -> bool:
    """Whether each ``(a, b)`` of ``pairs`` (two ways to compute one tensor) gives the same
    bits, on one torch thread and on torch's current number (restored after). A
    RuntimeError (a dtype or layout that oneDNN does not take) counts as no."""
    threads = torch.get_num_threads()
    try:
        for n in sorted({1, threads}):
            torch.set_num_threads(n)
            if not all(torch.equal(a(), b()) for a, b in pairs):
                return False
    except RuntimeError:
        return False
    finally:
        torch.set_num_threads(threads)
    return True


class LinearProduct:
    """``x [m, k] @ w [k, n]`` as a numpy array, for a fixed weight ``w`` (numpy, C order).

    Args:
        w: [k, n] the weight, in the dtype of every ``x`` to come.
        min_rows: products of at least this many rows go to oneDNN (never fewer than
            four: mm's kernels for fewer differ); None: never.
    """

    def __init__(self, w: np.ndarray, min_rows: int | None):
        self.w = torch.from_numpy(np.ascontiguousarray(w))  # [k, n] for mm
        self._linear = _onednn_linear() if min_rows is not None else None
        self._min_rows = max(4, int(min_rows)) if min_rows is not None else 0
        if self._linear is not None:
            self._w_out_in = self.w.t().contiguous()  # [n, k]: the layer's own layout
            if not self._agrees():
                self._linear = None

    @property
    def onednn(self) -> bool:
        """Whether big products go to oneDNN here."""
        return self._linear is not None

    def _agrees(self) -> bool:
        """Both kernels give the same bits for products oneDNN would take (the fewest rows,
        a few more, many with a remainder)."""
        rng = np.random.default_rng(0)
        k, r = self.w.shape[0], self._min_rows
        xs = [torch.from_numpy(rng.standard_normal((m, k)).astype(self.w.numpy().dtype))
              for m in (r, r + 61, 4 * r + 3)]
        return _same_bits([(lambda x=x: torch.mm(x, self.w), lambda x=x: self._onednn(x)) for x in xs])

    def _onednn(self, x: torch.Tensor) -> torch.Tensor:
        return self._linear(x, self._w_out_in, None, "none", [None], "")

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """[m, n] = x [m, k] @ w (x C-contiguous, the weight's dtype)."""
        t = torch.from_numpy(x)
        if self._linear is not None and x.shape[0] >= self._min_rows:
            return self._onednn(t).numpy()
        return torch.mm(t, self.w).numpy()


# --- the network's layers in training -------------------------------------------------
LINEAR_MIN_ROWS = 128  # [rows] a layer's products go to oneDNN from here on


class _OneDNNLinear(torch.autograd.Function):
    """``x @ W^T + b`` and its gradients with the bits of ``F.linear``'s (``addmm``'s):
    the forward product and the input's gradient ``grad @ W`` by oneDNN, the weight's
    gradient ``grad^T @ x`` and the bias's ``sum(grad, 0)`` as autograd computes them."""

    @staticmethod
    def forward(ctx, x, weight, bias, linear):
        ctx.save_for_backward(x, weight)
        ctx.linear = linear
        return linear(x, weight, bias, "none", [None], "")

    @staticmethod
    def backward(ctx, grad):
        x, weight = ctx.saved_tensors
        grad = grad.contiguous()
        grad_x = ctx.linear(grad, weight.t().contiguous(), None, "none", [None], "") \
            if ctx.needs_input_grad[0] else None
        grad_w = grad.t().mm(x) if ctx.needs_input_grad[1] else None
        grad_b = grad.sum(0) if ctx.needs_input_grad[2] else None
        return grad_x, grad_w, grad_b, None


_LAYER_AGREES: dict[tuple, bool] = {}


def _layer_agrees(layer: torch.nn.Linear, linear) -> bool:
    """Whether oneDNN gives ``F.linear``'s bits (float32) for this layer's shape, forward
    and the input's gradient (checked once per shape and torch's thread count)."""
    key = (layer.in_features, layer.out_features, torch.get_num_threads())
    if key not in _LAYER_AGREES:
        g = torch.Generator().manual_seed(0)
        pairs = []
        for rows in (LINEAR_MIN_ROWS, 4 * LINEAR_MIN_ROWS + 3):
            w, b, x, up = (torch.randn(*shape, generator=g) for shape in (
                (layer.out_features, layer.in_features), (layer.out_features,), (rows, layer.in_features),
                (rows, layer.out_features)))
            pairs += [(lambda x=x, w=w, b=b: torch.nn.functional.linear(x, w, b),
                       lambda x=x, w=w, b=b: linear(x, w, b, "none", [None], "")),
                      (lambda up=up, w=w: up.mm(w),
                       lambda up=up, w=w: linear(up, w.t().contiguous(), None, "none", [None], ""))]
        _LAYER_AGREES[key] = _same_bits(pairs)
    return _LAYER_AGREES[key]


def linear(x: torch.Tensor, layer: torch.nn.Linear) -> torch.Tensor:
    """``layer(x)`` for ``x [..., in]``, the same bits and gradients, by oneDNN where it
    gives them (float32, contiguous, at least LINEAR_MIN_ROWS rows): training's big
    products, 2x faster on the AMD EPYC VM. Anything else is ``layer(x)`` itself."""
    kernel = _onednn_linear()
    rows = x.numel() // max(x.shape[-1], 1)
    if (kernel is None or x.dtype != torch.float32 or not x.is_contiguous() or rows < LINEAR_MIN_ROWS
            or layer.bias is None or not _layer_agrees(layer, kernel)):
        return layer(x)
    flat = x.reshape(rows, x.shape[-1])
    out = _OneDNNLinear.apply(flat, layer.weight, layer.bias, kernel)
    return out.reshape(*x.shape[:-1], layer.out_features)
