"""Timings of the whole bank's step, both backends, beside FilterPy's loop, in one run.

``python -m sumo_dncimm.model.timing [N ...] [--threads N]`` prints, per vehicle count,
the median time per vehicle-step of :meth:`IntentionBank.step` with the shipped model
(network and the IMMs of three horizons) and with the base IMM alone (no network), for
the compiled and the torch backend, and FilterPy's ``IMMEstimator`` loop for scale
(:func:`sumo_dncimm.imm.timing.time_filterpy_step`, three per vehicle).
"""
from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from ..features import N_FEATURES, RowFeatures
from ..imm.timing import TRACKS_PER_VEHICLE, time_filterpy_step
from ..pretrained import pretrained_path
from .bank import BACKENDS, IntentionBank
from .dncimm import DNCIMM
from .modelfile import load_model

TARGETS = (1.875, 5.625, -1.875)  # [m] own, left, right lane centre of the timed frames


def _frames(n: int, count: int = 8, seed: int = 0) -> list[RowFeatures]:
    """``count`` frames of n vehicles keeping their lane (random context features: the
    network's cost does not depend on their values)."""
    rng = np.random.default_rng(seed)
    d = rng.normal(TARGETS[0], 0.2, n)
    out = []
    for t in range(count):
        z = np.stack([np.full(n, 1.2 * t), d + 0.01 * t, np.full(n, 30.0), np.full(n, 0.25)], 1)
        out.append(RowFeatures(rng.normal(size=(n, N_FEATURES - 3)).astype(np.float32), z,
                               np.tile(np.array(TARGETS, np.float32), (n, 1)), np.ones((n, 3), bool)))
    return out


def time_bank(n: int, backend: str, neural: bool = True, repeats: int | None = None) -> float:
    """Median wall time [us] per vehicle-step of the bank's step for n vehicles present
    every step: the shipped model, or the base IMM alone (``neural=False``)."""
    model = load_model(pretrained_path())[0] if neural else DNCIMM(variant="no-neural")
    frames = _frames(n)
    keys = np.arange(n)
    bank = IntentionBank(model, backend=backend)
    repeats = repeats or max(30, 20000 // max(n, 1))
    times = []
    for i in range(repeats + 10):
        t0 = time.perf_counter()
        bank.step(keys, frames[i % len(frames)])
        if i >= 10:
            times.append(time.perf_counter() - t0)
    return sorted(times)[len(times) // 2] * 1e6 / max(n, 1)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description="The bank's step per vehicle, compiled vs torch vs FilterPy.")
    ap.add_argument("N", nargs="*", type=int, default=[1, 100, 1000])
    ap.add_argument("--threads", type=int, default=None, help="torch.set_num_threads (default: torch's)")
    a = ap.parse_args(argv)
    if a.threads:
        torch.set_num_threads(a.threads)
    fp = time_filterpy_step()
    fp = None if fp is None else fp * TRACKS_PER_VEHICLE
    print(f"torch {torch.__version__}, {torch.get_num_threads()} thread(s); FilterPy loop: "
          f"{'(not installed)' if fp is None else f'{fp:.0f} us'} per vehicle-step")
    print(f"{'vehicles':>8} {'backend':>9} {'bank us/veh':>11} {'IMM only':>9} {'FilterPy/bank':>13}")
    for n in a.N:
        for be in BACKENDS:
            t, t_imm = time_bank(n, be), time_bank(n, be, neural=False)
            ratio = "" if fp is None else f"{fp / t:.0f}x"
            print(f"{n:>8} {be:>9} {t:>11.2f} {t_imm:>9.2f} {ratio:>13}")


if __name__ == "__main__":
    main()
