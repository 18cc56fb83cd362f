"""Training of the calibration network through the unrolled IMM.

Loss (the paper's Eq. 13), on the posterior at the sample time of each window:

    L = L_post + lambda_Delta L_Delta + lambda_invalid L_invalid + lambda_LK L_LK
    L_post    = sum_i w_i (-log mu_t[true mode of i]) / sum_i w_i      posterior alignment
    L_Delta   = mean of Delta^2 over the window's steps      keeps corrections small
    L_invalid = mu_t[LCL] (no left lane) + mu_t[LCR] (no right lane)
    L_LK      = mean over the LK samples' windows of -log mu_k[LK] at every step k
                (lane keeping is lane keeping on every frame, not only at the sample)

The weights ``w`` give the LK samples (drawn across all lane-keeping frames, several per
LC sample) a total weight of LK_LOSS_SHARE x that of the LC samples: many and diverse
lane-keeping frames without tilting the posterior towards LK.

Gradients flow through every IMM step of the window (TRAIN_WINDOW_S, 1 s by default:
the IMM starts at the window's first frame and is calibrated at the 25 frames up to the
sample). AdamW with the paper's hyper-parameters. The weights kept are the mean of the
weights after each of the last AVERAGE_LAST_EPOCHS epochs (stochastic weight averaging: seeds
of the shipped recipe spread far less than when the epoch best on the small validation set is
kept; the README's Results give the figures); with 0, that best epoch (validation macro F1,
mean over horizons).
"""
from __future__ import annotations

import copy
import os
import time
from dataclasses import dataclass, field

import numpy as np
import torch

from .. import settings
from ..common.errors import InputError
from ..evaluation.metrics import f1_scores
from ..model.calibration import DirectClassifier
from ..model.dncimm import DNCIMM
from ..progress import Progress, say
from ..torch_threads import torch_threads
from .dataset import WindowSet


@dataclass
class TrainConfig:
    variant: str = "full"  # full | likelihood-only | transition-only | no-neural | direct
    epochs: int = settings.EPOCHS
    batch_size: int = settings.BATCH_SIZE
    lr: float = settings.LEARNING_RATE
    weight_decay: float = settings.WEIGHT_DECAY
    lambda_delta: float = settings.LAMBDA_DELTA
    lambda_invalid: float = settings.LAMBDA_INVALID
    lk_loss_share: float = settings.LK_LOSS_SHARE
    lambda_lk_path: float = settings.LAMBDA_LK_PATH
    seed: int = settings.SEED
    average_last: int = settings.AVERAGE_LAST_EPOCHS  # 0: the best epoch; N: the mean weights of the last N


@dataclass
class TrainResult:
    model: DNCIMM | DirectClassifier
    history: list = field(default_factory=list)  # one dict per epoch
    best_epoch: int = 0
    seconds: float = 0.0
    averaged: dict | None = None  # with average_last: the epochs averaged and the average's validation


def normalisation(train: WindowSet) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean and std [186] of the training split: base features over every window row,
    the horizon indicator over the samples."""
    base_mean, base_std = _column_stats(train.base)
    onehot = np.eye(3)[train.horizon]
    mean = np.r_[base_mean, onehot.mean(axis=0)]
    std = np.r_[base_std, onehot.std(axis=0)]
    return torch.tensor(mean, dtype=torch.float32), torch.tensor(std, dtype=torch.float32)


NORM_CHUNK = 65536  # [rows] float64 copies of a chunk, not of every window row (~0.9 GB per 600k rows)


def _column_stats(x) -> tuple[np.ndarray, np.ndarray]:
    """Mean and population std of each column of x [N, C] (an array, or a
    :class:`~sumo_dncimm.training.store.RowStore` read through its ``chunks()``) in
    float64, two passes over chunks of rows: what x.astype(float64).mean / .std give, to
    rounding, without a float64 copy of x."""
    def chunks():
        if hasattr(x, "chunks"):
            return x.chunks()
        return (x[a:a + NORM_CHUNK] for a in range(0, len(x), NORM_CHUNK))
    n = len(x)
    total = np.zeros(x.shape[1])
    for c in chunks():
        total += c.sum(axis=0, dtype=np.float64)
    mean = total / n
    sq = np.zeros(x.shape[1])
    for c in chunks():
        d = c.astype(np.float64) - mean
        sq += np.einsum("ij,ij->j", d, d)
    return mean, np.sqrt(sq / n)


def sample_weights(label: np.ndarray, lk_loss_share: float) -> np.ndarray:
    """[S] loss weight of each sample: 1 for LC samples, and for LK samples what gives
    them a total of ``lk_loss_share`` x the LC samples' total."""
    lk = label == 0
    n_lk, n_lc = int(lk.sum()), int((~lk).sum())
    w = np.ones(len(label), np.float32)
    if n_lk and n_lc:
        w[lk] = lk_loss_share * n_lc / n_lk
    return w


def losses(model: DNCIMM, ws: WindowSet, idx: np.ndarray, cfg: TrainConfig):
    z, g_norm, targets, lanes_valid = (torch.from_numpy(np.ascontiguousarray(a)) for a in ws.normalised_inputs(
        idx, model.norm_mean.numpy(), model.norm_std.numpy(), model.feature_clip))
    label_np = ws.label[idx]
    path = cfg.lambda_lk_path > 0 and bool((label_np == 0).any())
    if path:
        log_mu, delta, steps = model.unroll_normalised(z, g_norm, targets, path=True)
    else:
        log_mu, delta = model.unroll_normalised(z, g_norm, targets)
    label = torch.from_numpy(label_np)
    w = torch.from_numpy(ws.weights[idx]) if ws.weights is not None else torch.ones(len(idx))
    post = (w * -log_mu.gather(1, label[:, None])[:, 0]).sum() / w.sum()
    mu = log_mu.exp()
    invalid = (mu * (~lanes_valid).float()).sum(dim=1).mean()
    dpen = (delta ** 2).mean() if model.use_delta else delta.new_zeros(())
    total = post + cfg.lambda_delta * dpen + cfg.lambda_invalid * invalid
    if path:
        lk = torch.from_numpy(label_np == 0)
        # weighted like L_post: the LK share of the batch's weight
        lk_path = -steps[lk][:, :, 0].mean() * (w[lk].sum() / w.sum())
        total = total + cfg.lambda_lk_path * lk_path
    return total, post, dpen, invalid, log_mu


def direct_losses(model: DirectClassifier, g: torch.Tensor, label: torch.Tensor):
    log_p = model(model.normalise(g))
    return -log_p.gather(1, label[:, None]).mean(), log_p


def _validate(model, val: WindowSet, cfg: TrainConfig, val_g=None) -> dict:
    model.eval()
    preds, total = [], 0.0
    with torch.no_grad():
        for a in range(0, len(val), 4096):
            idx = np.arange(a, min(a + 4096, len(val)))
            if isinstance(model, DirectClassifier):
                loss, log_mu = direct_losses(model, val_g[idx], torch.from_numpy(val.label[idx]))
            else:
                loss, *_, log_mu = losses(model, val, idx, cfg)
            total += float(loss) * len(idx)
            preds.append(log_mu.argmax(dim=1).numpy())
    model.train()
    pred = np.concatenate(preds)
    per_h = {}
    for hi, h in enumerate(settings.HORIZONS_S):
        m = val.horizon == hi
        if m.any():
            per_h[h] = f1_scores(val.label[m], pred[m])["macro_f1"]
    return {"val_loss": total / max(len(val), 1), "val_macro_f1": per_h,
            "val_mean_macro_f1": float(np.mean(list(per_h.values()))) if per_h else 0.0}


TRAIN_THREADS_DEFAULT = 1  # [threads] see train_threads


def train_threads() -> int:
    """Torch threads for training: ``settings.TRAIN_THREADS``, else the environment's
    ``SUMO_DNCIMM_TRAIN_THREADS``, else one (TRAIN_THREADS_DEFAULT).

    Why one: the unrolled IMM is some thousand small operations per batch, and torch's
    threads hand each other every one of them. With OMP_WAIT_POLICY=PASSIVE (set by the
    package: spinning threads collapse when another process holds a core) the second
    thread sleeps between them, and two threads ran slower than one on this project's
    2-core machine even when it was quiet (220 against 136 ms per batch of 1,024 windows;
    ``train`` of 3,684 samples x 20 epochs 20-23 against 12-15 s). Ask for more where
    you have measured that they pay.
    """
    if settings.TRAIN_THREADS:
        return int(settings.TRAIN_THREADS)
    env = os.environ.get("SUMO_DNCIMM_TRAIN_THREADS", "").strip()
    if env:
        try:
            n = int(env)
        except ValueError:
            raise InputError(f"SUMO_DNCIMM_TRAIN_THREADS={env!r}", expected="a whole number of threads >= 1") from None
        if n < 1:
            raise InputError(f"SUMO_DNCIMM_TRAIN_THREADS={env!r}", expected="a whole number of threads >= 1")
        return n
    return TRAIN_THREADS_DEFAULT


def train(train_set: WindowSet, val_set: WindowSet, cfg: TrainConfig) -> TrainResult:
    """Train one variant (or the direct classifier) and return the best checkpoint.

    Runs on ``train_threads()`` torch threads, whatever the process set before: a seed
    then gives the same model on the same machine and thread count.
    """
    with torch_threads(train_threads()):
        return _train(train_set, val_set, cfg)


def _train(train_set: WindowSet, val_set: WindowSet, cfg: TrainConfig) -> TrainResult:
    t0 = time.perf_counter()
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    mean, std = normalisation(train_set)
    train_set.weights = sample_weights(train_set.label, cfg.lk_loss_share)
    direct = cfg.variant == "direct"
    model = DirectClassifier() if direct else DNCIMM(variant=cfg.variant)
    model.set_normalisation(mean, std)
    result = TrainResult(model)
    if not direct and not model.neural:  # the base IMM: nothing to learn
        result.history.append({"epoch": 0, **_validate(model, val_set, cfg)})
        result.seconds = time.perf_counter() - t0
        return result
    params = model.parameters() if direct else model.net.parameters()
    opt = torch.optim.AdamW(params, lr=cfg.lr, weight_decay=cfg.weight_decay)
    train_g = torch.from_numpy(train_set.sample_features()) if direct else None
    val_g = torch.from_numpy(val_set.sample_features()) if direct else None
    n_batches = int(np.ceil(len(train_set) / cfg.batch_size))
    best, best_state = -1.0, None
    # a run of fewer epochs than average_last averages all of them
    average_from = max(1, cfg.epochs - cfg.average_last + 1) if cfg.average_last else None
    acc: dict[str, torch.Tensor] | None = None
    bar = Progress(cfg.epochs * n_batches, f"train {cfg.variant}", "batch")
    model.train()
    for epoch in range(1, cfg.epochs + 1):
        perm = rng.permutation(len(train_set))
        sums = np.zeros(4)
        for b in range(n_batches):
            idx = np.sort(perm[b * cfg.batch_size:(b + 1) * cfg.batch_size])
            opt.zero_grad(set_to_none=True)
            if direct:
                total, _ = direct_losses(model, train_g[idx], torch.from_numpy(train_set.label[idx]))
                parts = (total, total, total.new_zeros(()), total.new_zeros(()))
            else:
                total, post, dpen, invalid, _ = losses(model, train_set, idx, cfg)
                parts = (total, post, dpen, invalid)
            total.backward()
            opt.step()
            sums += np.array([float(p.detach()) for p in parts]) * len(idx)
            bar.update()
            bar.set_postfix(f"loss {float(total.detach()):.3f}")
        epoch_loss = sums / len(train_set)
        val = _validate(model, val_set, cfg, val_g)
        row = {"epoch": epoch, "loss": epoch_loss[0], "loss_post": epoch_loss[1],
               "loss_delta": epoch_loss[2], "loss_invalid": epoch_loss[3], **val}
        result.history.append(row)
        improved = val["val_mean_macro_f1"] > best
        if improved:
            best, best_state, result.best_epoch = val["val_mean_macro_f1"], copy.deepcopy(model.state_dict()), epoch
        if average_from is not None and epoch >= average_from:
            acc = _accumulate(acc, model.state_dict())
        say(f"epoch {epoch}/{cfg.epochs}: loss {epoch_loss[0]:.4f} (post {epoch_loss[1]:.4f}, "
            f"delta {epoch_loss[2]:.4f}, invalid {epoch_loss[3]:.4f}); {_validation_text(val)}"
            f"{'  *best' if improved else ''}")
    bar.close()
    if acc is not None:
        n = cfg.epochs - average_from + 1
        dtypes = {k: v.dtype for k, v in model.state_dict().items()}
        model.load_state_dict({k: (v / n).to(dtypes[k]) for k, v in acc.items()})
        model.eval()
        val = _validate(model, val_set, cfg, val_g)
        result.averaged = {"from_epoch": average_from, "to_epoch": cfg.epochs, **val}
        say(f"weights averaged over epochs {average_from}-{cfg.epochs}: {_validation_text(val)}")
    else:
        model.load_state_dict(best_state)
    model.eval()
    result.seconds = time.perf_counter() - t0
    return result


def _validation_text(val: dict) -> str:
    f1 = " / ".join(f"{v:.3f}" for v in val["val_macro_f1"].values())
    return f"val loss {val['val_loss']:.4f}, val macro F1 {f1} (1/2/3 s)"


def kept_epochs(result: TrainResult) -> str:
    """Which weights training kept, for tables: ``mean 11-20`` (averaged) or ``best 16``."""
    if result.averaged:
        return f"mean {result.averaged['from_epoch']}-{result.averaged['to_epoch']}"
    return f"best {result.best_epoch}"


def _accumulate(acc: dict | None, state: dict) -> dict:
    """The running sum (float64) of the weights of the epochs averaged."""
    if acc is None:
        return {k: v.detach().to(torch.float64).clone() for k, v in state.items()}
    for k, v in state.items():
        acc[k] += v.detach().to(torch.float64)
    return acc
