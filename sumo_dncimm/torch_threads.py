"""Torch's thread count for a stretch of code."""
from __future__ import annotations

from contextlib import contextmanager

import torch


@contextmanager
def torch_threads(n: int):
    """Run with ``n`` torch threads, then restore the previous count.

    The per-step paths (bank, offline runs) step a few tracks at a time: tiny tensors,
    where waking intra-op threads on a busy machine costs ~100x the work (3 ms vs 17 us
    per op measured on 2 cores), so they use one.
    """
    before = torch.get_num_threads()
    torch.set_num_threads(max(1, int(n)))
    try:
        yield
    finally:
        torch.set_num_threads(before)


def one_thread():
    return torch_threads(1)
