"""Timings of :func:`sumo_dncimm.imm.imm_step`.

``python -m sumo_dncimm.imm.bench [B ...]`` prints, per batch size, the time of one
``imm_step`` in us per step, per batch row (one track) and per vehicle (three tracks:
one per horizon), under ``torch.inference_mode()`` and with autograd (forward only).
"""
from __future__ import annotations

import argparse
import time

import torch

from .imm import calibrate_transition, imm_init, imm_step, likelihood_correction
from .motion import MotionModels

#: tracks per vehicle in the co-simulation (one IMM bank per horizon)
TRACKS_PER_VEHICLE = 3


def _inputs(B: int, dtype: torch.dtype, seed: int = 0):
    gen = torch.Generator().manual_seed(seed)
    models = MotionModels.from_settings(dtype=dtype)
    z0 = torch.randn(B, 4, generator=gen, dtype=dtype) * torch.tensor([100.0, 1.0, 3.0, 0.2], dtype=dtype)
    z0[:, 2] += 30.0
    zs = [z0 + 0.05 * torch.randn(B, 4, generator=gen, dtype=dtype) for _ in range(8)]
    lane = torch.zeros(B, dtype=dtype)
    targets = torch.stack([lane, lane + 3.5, lane - 3.5], dim=1)
    delta = torch.randn(B, 3, 3, generator=gen, dtype=dtype).tanh() * 3
    r = torch.randn(B, 3, generator=gen, dtype=dtype).tanh() * 3
    mask = torch.rand(B, generator=gen) > 0.01
    log_Pi = calibrate_transition(models.log_pi_base(), delta)
    corr = likelihood_correction(r)
    state = imm_init(z0, models.log_mu_initial(), models.P0_diag)
    return models, zs, mask, targets, log_Pi, corr, state


def time_imm_step(
    B: int,
    dtype: torch.dtype = torch.float32,
    repeats: int = 200,
    inference: bool = True,
    calibrated: bool = True,
) -> dict[str, float]:
    """Median wall time of one ``imm_step`` at batch ``B`` (a running filter, per-track
    transition and likelihood correction when ``calibrated``).

    Returns ``{"B", "us_per_step", "us_per_track", "us_per_vehicle"}`` where a vehicle
    is ``TRACKS_PER_VEHICLE`` tracks.
    """
    models, zs, mask, targets, log_Pi, corr, state = _inputs(B, dtype)
    if not calibrated:
        log_Pi, corr = calibrate_transition(models.log_pi_base()), None
    ctx = torch.inference_mode() if inference else torch.no_grad() if False else _Null()
    times = []
    with ctx:
        for i in range(repeats + 20):
            t0 = time.perf_counter()
            res = imm_step(state, zs[i % len(zs)], mask, targets, models, log_Pi, corr)
            t1 = time.perf_counter()
            state = res.state
            if i >= 20:
                times.append(t1 - t0)
    times.sort()
    us = times[len(times) // 2] * 1e6
    return {
        "B": B,
        "us_per_step": us,
        "us_per_track": us / max(B, 1),
        "us_per_vehicle": us * TRACKS_PER_VEHICLE / max(B, 1),
    }


class _Null:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("B", nargs="*", type=int, default=[1, 120, 600, 3000, 12000])
    ap.add_argument("--dtype", choices=["float32", "float64"], default="float32")
    ap.add_argument("--repeats", type=int, default=200)
    ap.add_argument("--threads", type=int, default=None, help="torch.set_num_threads")
    a = ap.parse_args(argv)
    if a.threads:
        torch.set_num_threads(a.threads)
    dtype = getattr(torch, a.dtype)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, {a.dtype}")
    print(f"{'B':>7} {'mode':>9} {'us/step':>10} {'us/track':>9} {'us/vehicle':>10}")
    for B in a.B:
        for inference in (True, False):
            r = time_imm_step(B, dtype, a.repeats, inference)
            mode = "inference" if inference else "autograd"
            print(f"{B:>7} {mode:>9} {r['us_per_step']:>10.1f} {r['us_per_track']:>9.3f} {r['us_per_vehicle']:>10.3f}")


if __name__ == "__main__":
    main()
