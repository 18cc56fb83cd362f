"""The bank's matrix products: ``x @ W`` by torch.mm or by oneDNN's linear kernel, the
same values bit for bit, whichever is faster for the size.

torch's fp32 ``mm`` (MKL) and oneDNN's ``linear`` (``torch.ops.mkldnn._linear_pointwise``,
what torch's own compiler emits for a linear layer on a CPU) give the same bits on the
project's AMD EPYC VM for every product of four rows or more on one thread, twelve or more
on two. There (AVX-512, one thread) oneDNN is about twice as fast for the bank's big products (174 -> 92
us for ``[300,183] @ [183,128]``, 185 -> 94 us for ``[900,128] @ [128,64]``; MKL takes a
slower path on AMD), and its fixed cost (~14 us a call) loses to ``mm`` for small ones: the
whole bank step breaks even at about 100 vehicles. So the bank sends all three products
to oneDNN from ONEDNN_MIN_VEHICLES on (one library per step: the first product after
another library's pays a second warm-up) and to ``mm`` below.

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
        a few more, many with a remainder), on one thread and on torch's current number."""
        rng = np.random.default_rng(0)
        k, r = self.w.shape[0], self._min_rows
        xs = [torch.from_numpy(rng.standard_normal((m, k)).astype(self.w.numpy().dtype))
              for m in (r, r + 61, 4 * r + 3)]
        threads = torch.get_num_threads()
        try:
            for n in sorted({1, threads}):
                torch.set_num_threads(n)
                if not all(torch.equal(torch.mm(x, self.w), self._onednn(x)) for x in xs):
                    return False
        except RuntimeError:  # a dtype or layout that oneDNN does not take
            return False
        finally:
            torch.set_num_threads(threads)
        return True

    def _onednn(self, x: torch.Tensor) -> torch.Tensor:
        return self._linear(x, self._w_out_in, None, "none", [None], "")

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """[m, n] = x [m, k] @ w (x C-contiguous, the weight's dtype)."""
        t = torch.from_numpy(x)
        if self._linear is not None and x.shape[0] >= self._min_rows:
            return self._onednn(t).numpy()
        return torch.mm(t, self.w).numpy()
