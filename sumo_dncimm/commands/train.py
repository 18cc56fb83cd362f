"""``sumo-dncimm train``: split, samples, windows, training, model file."""
from __future__ import annotations

import platform
import time
from dataclasses import asdict, replace
from pathlib import Path

import torch

from .. import settings
from ..common.config import DEFAULT, Config
from ..common.errors import InputError
from ..common.version import __version__
from ..model.modelfile import save_model
from ..progress import say
from ..sources.recording import fingerprint, open_recordings
from ..training.dataset import WINDOW_COLUMNS, WindowSet, build_windows, concat_windows, window_frames
from ..training.samples import samples_of
from ..training.split import choose_split
from ..training.train import TrainConfig, TrainResult, kept_epochs, train


def windows_of(data: Path, rids: list[str], lk_ratio: float, seed: int) -> WindowSet | None:
    """The training windows of the recordings ``rids`` of ``data``, built one recording at
    a time (so that memory holds one recording besides the windows, not all of them); the
    same set as :func:`build_windows` of all recordings at once. None: no samples."""
    parts = []
    for rid in rids:
        rec = open_recordings(data, rid, list(WINDOW_COLUMNS))[0]  # what the windows job reads too
        samples = samples_of([rec], lk_ratio, seed)
        if len(samples):
            parts.append(build_windows([rec], samples))
        del rec
    return concat_windows(parts) if parts else None


def prepare(data: Path, split: dict, lk_ratio: float, seed: int):
    """Window sets of the train and validation recordings."""
    t0 = time.perf_counter()
    train_set = windows_of(data, split["train"], lk_ratio, seed)
    val_set = windows_of(data, split["val"], lk_ratio, seed)
    if train_set is None or val_set is None:
        which = "training" if train_set is None else "validation"
        raise InputError(f"the {which} recordings hold no lane changes to learn from", file=data,
                         expected="recordings with lane changes (longer or denser recordings)")
    say(f"samples: {len(train_set)} train ({_counts(train_set)}), {len(val_set)} validation "
        f"({_counts(val_set)}); features in {time.perf_counter() - t0:.1f} s")
    return train_set, val_set


def _counts(ws) -> str:
    s = ws.samples
    return ", ".join(f"{m} {int((s['label'] == i).sum())}" for i, m in enumerate(settings.MODES))


def training_settings(cfg: TrainConfig, lk_ratio: float) -> Config:
    """The whole configuration a training run used: the defaults with its own options."""
    return replace(DEFAULT, training=replace(
        DEFAULT.training, epochs=cfg.epochs, batch_size=cfg.batch_size, learning_rate=cfg.lr,
        weight_decay=cfg.weight_decay, lambda_delta=cfg.lambda_delta, lambda_invalid=cfg.lambda_invalid,
        seed=cfg.seed, train_lk_ratio=lk_ratio, lk_loss_share=cfg.lk_loss_share,
        lambda_lk_path=cfg.lambda_lk_path, average_last_epochs=cfg.average_last))


def model_info(cfg: TrainConfig, split: dict, result: TrainResult, data: Path, lk_ratio: float,
               n_train: int, n_val: int) -> dict:
    return {
        "variant": cfg.variant, "config": asdict(cfg), "settings": training_settings(cfg, lk_ratio).to_dict(),
        "split": split, "data": str(Path(data).resolve()),
        "lk_ratio": lk_ratio, "train_window_s": settings.TRAIN_WINDOW_S,
        "window_frames": window_frames(), "samples": {"train": n_train, "val": n_val},
        "history": [{k: (float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else v)
                     for k, v in row.items()} for row in result.history],
        "best_epoch": result.best_epoch, "averaged": result.averaged, "train_seconds": result.seconds,
        "versions": {"sumo_dncimm": __version__, "torch": torch.__version__,
                     "python": platform.python_version()},
        "machine": f"{platform.machine()}, {torch.get_num_threads()} threads",
    }


def train_model(data: Path, out: Path, variant: str = "full", epochs: int = settings.EPOCHS,
                seed: int = settings.SEED, recordings: str | None = None, val: str | None = None,
                lk_ratio: float = settings.TRAIN_LK_RATIO, split: dict | None = None,
                sets=None, average_last: int = settings.AVERAGE_LAST_EPOCHS) -> tuple[Path, TrainResult, dict]:
    split = split or choose_split(data, recordings, val, seed)
    say(f"recordings: train {','.join(split['train'])} | validation {','.join(split['val'])} | "
        f"test {','.join(split['test']) or '-'}")
    train_set, val_set = sets or prepare(data, split, lk_ratio, seed)
    cfg = TrainConfig(variant=variant, epochs=epochs, seed=seed, average_last=average_last)
    result = train(train_set, val_set, cfg)
    info = model_info(cfg, split, result, data, lk_ratio, len(train_set), len(val_set))
    info["fingerprints"] = {rid: fingerprint(data, rid) for rid in split["train"] + split["val"]}
    save_model(out, result.model, info)
    say(f"trained {variant} in {result.seconds:.1f} s (weights kept: {kept_epochs(result)}); wrote {out}")
    return Path(out), result, info
