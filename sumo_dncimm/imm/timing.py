"""Timings of :func:`sumo_dncimm.imm.imm_step` (and of FilterPy's IMMEstimator, for scale).

``python -m sumo_dncimm.imm.timing [B ...] [--threads N] [--dtype float32|float64]``
prints, per batch size, the median time of one ``imm_step`` of a running filter with a
per-track calibrated transition and likelihood correction and 1 % missing measurements:
in us per step, per track (one batch row) and per vehicle (``TRACKS_PER_VEHICLE`` = 3
tracks, one per horizon), under ``torch.inference_mode()``, with and without the combined
estimate, and with autograd recording (what training pays per step, forward only).
"""
from __future__ import annotations

import argparse
import contextlib
import time

import numpy as np
import torch

from .imm import calibrate_transition, imm_init, imm_step, likelihood_correction
from .motion import MotionModels

#: tracks per vehicle in the co-simulation (one IMM bank per horizon)
TRACKS_PER_VEHICLE = 3


def _inputs(B: int, dtype: torch.dtype, seed: int = 0, requires_grad: bool = False):
    gen = torch.Generator().manual_seed(seed)
    models = MotionModels.from_settings(dtype=dtype)
    z0 = torch.randn(B, 4, generator=gen, dtype=dtype) * torch.tensor([100.0, 1.0, 3.0, 0.2], dtype=dtype)
    z0[:, 2] += 30.0
    zs = [z0 + 0.05 * torch.randn(B, 4, generator=gen, dtype=dtype) for _ in range(8)]
    lane = torch.zeros(B, dtype=dtype)
    targets = torch.stack([lane, lane + 3.5, lane - 3.5], dim=1)
    delta = (torch.randn(B, 3, 3, generator=gen, dtype=dtype).tanh() * 3).requires_grad_(requires_grad)
    r = (torch.randn(B, 3, generator=gen, dtype=dtype).tanh() * 3).requires_grad_(requires_grad)
    mask = torch.rand(B, generator=gen) > 0.01
    state = imm_init(z0, models.log_mu_initial(), models.P0_diag)
    return models, zs, mask, targets, delta, r, state


def time_imm_step(
    B: int,
    dtype: torch.dtype = torch.float32,
    repeats: int = 200,
    inference: bool = True,
    combine: bool = True,
) -> dict[str, float]:
    """Median wall time of one ``imm_step`` at batch ``B``.

    ``inference=False`` runs with autograd recording (``delta`` and ``r`` require grad,
    the graph of one step is built and dropped). Returns
    ``{"B", "us_per_step", "us_per_track", "us_per_vehicle", "cpu_us_per_step"}``: wall
    times, and the process CPU time per step (which other processes' load on the
    machine does not inflate, when torch runs one thread).
    """
    models, zs, mask, targets, delta, r, state = _inputs(B, dtype, requires_grad=not inference)
    times, cpu = [], []
    with torch.inference_mode() if inference else contextlib.nullcontext():
        log_Pi = calibrate_transition(models.log_pi_base(), delta)
        corr = likelihood_correction(r)
        if not inference:
            log_Pi, corr = log_Pi.detach().requires_grad_(), corr.detach().requires_grad_()
        for i in range(repeats + 20):
            c0, t0 = time.process_time(), time.perf_counter()
            res = imm_step(state, zs[i % len(zs)], mask, targets, models, log_Pi, corr, combine=combine)
            t1, c1 = time.perf_counter(), time.process_time()
            if inference:
                state = res.state  # a running filter (with autograd: the same state each time)
            if i >= 20:
                times.append(t1 - t0)
                cpu.append(c1 - c0)
    us = _median(times) * 1e6
    return {
        "B": B,
        "us_per_step": us,
        "us_per_track": us / max(B, 1),
        "us_per_vehicle": us * TRACKS_PER_VEHICLE / max(B, 1),
        "cpu_us_per_step": _median(cpu) * 1e6,
    }


def _median(v: list[float]) -> float:
    v = sorted(v)
    return v[len(v) // 2]


def time_filterpy_step(repeats: int = 200) -> float | None:
    """Median time [us] of one ``predict`` + ``update`` of FilterPy's ``IMMEstimator`` with
    the same three models (one track, float64, numpy); None if FilterPy is absent."""
    try:  # FilterPy is a test extra, not a dependency
        from filterpy.kalman import IMMEstimator, KalmanFilter
    except ImportError:
        return None
    m = MotionModels.from_settings(dtype=torch.float64)
    targets = (0.0, 3.5, -3.5)
    filters = []
    for j in range(3):
        f = KalmanFilter(dim_x=6, dim_z=4, dim_u=1)
        f.F, f.Q, f.H, f.R = (t.numpy().copy() for t in (m.F[j], m.Q[j], m.H, m.R))
        f.B = (m.g[j].numpy() * targets[j]).reshape(6, 1)
        f.x = np.array([[0.0], [0.0], [30.0], [0.0], [0.0], [0.0]])
        f.P = np.diag(m.P0_diag.numpy())
        filters.append(f)
    imm = IMMEstimator(filters, m.mu0.numpy().copy(), m.pi_base.numpy().copy())
    rng = np.random.default_rng(0)
    u = np.ones((1, 1))
    times = []
    for i in range(repeats + 20):
        z = np.array([[30.0 * 0.04 * i], [0.0], [30.0], [0.0]]) + 0.05 * rng.normal(size=(4, 1))
        t0 = time.perf_counter()
        imm.predict(u)
        imm.update(z)
        t1 = time.perf_counter()
        if i >= 20:
            times.append(t1 - t0)
    return _median(times) * 1e6


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description="Timings of imm_step (us per step / track / vehicle).")
    ap.add_argument("B", nargs="*", type=int, default=[1, 120, 600, 3000])
    ap.add_argument("--dtype", choices=["float32", "float64"], default="float32")
    ap.add_argument("--repeats", type=int, default=200)
    ap.add_argument("--threads", type=int, default=None, help="torch.set_num_threads (default: torch's)")
    a = ap.parse_args(argv)
    if a.threads:
        torch.set_num_threads(a.threads)
    dtype = getattr(torch, a.dtype)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} thread(s), {a.dtype}, median of {a.repeats}")
    print(f"{'B':>6} {'mode':>22} {'us/step':>9} {'us/track':>9} {'us/vehicle':>10} {'cpu us/step':>11}")
    for B in a.B:
        for label, kw in (
            ("inference", dict(inference=True)),
            ("inference, no combine", dict(inference=True, combine=False)),
            ("autograd", dict(inference=False)),
        ):
            r = time_imm_step(B, dtype, a.repeats, **kw)
            print(f"{B:>6} {label:>22} {r['us_per_step']:>9.1f} {r['us_per_track']:>9.3f} "
                  f"{r['us_per_vehicle']:>10.3f} {r['cpu_us_per_step']:>11.1f}")
    fp = time_filterpy_step(a.repeats)
    if fp is not None:
        print(f"FilterPy IMMEstimator (1 track, float64): {fp:.1f} us per step")


if __name__ == "__main__":
    main()
