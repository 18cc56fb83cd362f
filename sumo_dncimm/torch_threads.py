"""Torch's thread count for a stretch of code."""
from __future__ import annotations

import os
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


def cores_allowed(compute: bool = True) -> int:
    """The CPUs this process may run on (``os.sched_getaffinity``); for ``compute``
    threads fewer where OMP_NUM_THREADS says so, as batch and reproduce jobs set it (a
    thread that mostly waits, such as the log's writer, asks with ``compute=False``)."""
    try:
        n = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        n = os.cpu_count() or 1
    env = os.environ.get("OMP_NUM_THREADS", "")
    if compute and env.isdigit() and int(env) > 0:
        n = min(n, int(env))
    return max(1, n)
