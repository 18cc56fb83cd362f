"""``sumo-dncimm train``: split, samples, windows, training, model file."""
from __future__ import annotations

import platform
import time
from dataclasses import asdict
from pathlib import Path

import pandas as pd
import torch

from .. import __version__, settings
from ..common.errors import InputError
from ..common.selection import parse_selection
from ..model.modelfile import save_model
from ..progress import say
from ..sources.recording import fingerprint, open_recordings, recording_ids
from ..training.dataset import build_windows, window_frames
from ..training.samples import recording_samples, split_recordings
from ..training.train import TrainConfig, TrainResult, train


def choose_split(data: Path, recordings: str | None, val: str | None, seed: int) -> dict:
    """Train / validation / test recording ids: explicit ones win, the rest by proportion."""
    ids = recording_ids(data)
    if recordings is None and val is None:
        tr, va, te = split_recordings(ids, settings.SPLIT, seed)
        return {"train": tr, "val": va, "test": te}
    train_ids = parse_selection(recordings, ids, "--recordings") if recordings else None
    val_ids = parse_selection(val, ids, "--val") if val else None
    if train_ids is None:
        rest = [r for r in ids if r not in val_ids]
        tr, _, te = split_recordings(rest, (settings.SPLIT[0], 0, settings.SPLIT[2]), seed) \
            if len(rest) >= 3 else (rest, [], [])
        train_ids = tr
    if val_ids is None:
        rest = [r for r in ids if r not in train_ids]
        if not rest:
            raise InputError("no recording left for validation", column="--val",
                             expected="validation recordings not used for training")
        n_val = max(1, round(len(rest) * settings.SPLIT[1] / (settings.SPLIT[1] + settings.SPLIT[2])))
        val_ids = rest[:n_val]
    overlap = sorted(set(train_ids) & set(val_ids))
    if overlap:
        raise InputError(f"recording(s) {', '.join(overlap)} in both --recordings and --val",
                         column="--val", expected="separate training and validation recordings")
    test_ids = [r for r in ids if r not in train_ids and r not in val_ids]
    return {"train": train_ids, "val": val_ids, "test": test_ids}


def samples_of(recs, lk_ratio: float, seed: int) -> pd.DataFrame:
    frames = [recording_samples(r, lk_ratio, seed) for r in recs]
    frames = [f for f in frames if len(f)]
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def prepare(data: Path, split: dict, lk_ratio: float, seed: int):
    """Window sets of the train and validation recordings."""
    t0 = time.perf_counter()
    train_recs = open_recordings(data, ",".join(split["train"]))
    val_recs = open_recordings(data, ",".join(split["val"]))
    train_samples = samples_of(train_recs, lk_ratio, seed)
    val_samples = samples_of(val_recs, lk_ratio, seed)
    if len(train_samples) == 0 or len(val_samples) == 0:
        which = "training" if len(train_samples) == 0 else "validation"
        raise InputError(f"the {which} recordings hold no lane changes to learn from", file=data,
                         expected="recordings with lane changes (longer or denser recordings)")
    train_set = build_windows(train_recs, train_samples)
    val_set = build_windows(val_recs, val_samples)
    say(f"samples: {len(train_set)} train ({_counts(train_set)}), {len(val_set)} validation "
        f"({_counts(val_set)}); features in {time.perf_counter() - t0:.1f} s")
    return train_set, val_set


def _counts(ws) -> str:
    s = ws.samples
    return ", ".join(f"{m} {int((s['label'] == i).sum())}" for i, m in enumerate(settings.MODES))


def model_info(cfg: TrainConfig, split: dict, result: TrainResult, data: Path, lk_ratio: float,
               n_train: int, n_val: int) -> dict:
    return {
        "variant": cfg.variant, "config": asdict(cfg), "split": split, "data": str(Path(data).resolve()),
        "lk_ratio": lk_ratio, "train_window_s": settings.TRAIN_WINDOW_S,
        "window_frames": window_frames(), "samples": {"train": n_train, "val": n_val},
        "history": [{k: (float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else v)
                     for k, v in row.items()} for row in result.history],
        "best_epoch": result.best_epoch, "train_seconds": result.seconds,
        "versions": {"sumo_dncimm": __version__, "torch": torch.__version__,
                     "python": platform.python_version()},
        "machine": f"{platform.machine()}, {torch.get_num_threads()} threads",
    }


def train_model(data: Path, out: Path, variant: str = "full", epochs: int = settings.EPOCHS,
                seed: int = settings.SEED, recordings: str | None = None, val: str | None = None,
                lk_ratio: float = settings.LK_RATIO, split: dict | None = None,
                sets=None) -> tuple[Path, TrainResult, dict]:
    split = split or choose_split(data, recordings, val, seed)
    say(f"recordings: train {','.join(split['train'])} | validation {','.join(split['val'])} | "
        f"test {','.join(split['test']) or '-'}")
    train_set, val_set = sets or prepare(data, split, lk_ratio, seed)
    cfg = TrainConfig(variant=variant, epochs=epochs, seed=seed)
    result = train(train_set, val_set, cfg)
    info = model_info(cfg, split, result, data, lk_ratio, len(train_set), len(val_set))
    info["fingerprints"] = {rid: fingerprint(data, rid) for rid in split["train"] + split["val"]}
    save_model(out, result.model, info)
    say(f"trained {variant} in {result.seconds:.1f} s (best epoch {result.best_epoch}); wrote {out}")
    return Path(out), result, info
