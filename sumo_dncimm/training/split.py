"""Splits by recording, never by sample: train / validation / test recordings, and the
recordings a model has not seen (the default of evaluation)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import settings
from ..common.errors import InputError
from ..common.selection import parse_selection
from ..sources.recording import fingerprint, recording_ids


def split_recordings(ids: list[str], proportions=settings.SPLIT, seed: int = settings.SEED
                     ) -> tuple[list[str], list[str], list[str]]:
    """Split recording ids into train / validation / test in the given proportions.

    With the 60 recordings of highD and (43, 5, 12) this is the paper's split. Every part
    gets at least one recording when there are three or more.
    """
    ids = sorted(ids, key=lambda r: (len(r), r))
    n = len(ids)
    if n < 3:
        raise InputError(f"only {n} recording(s)", column="DATA",
                         expected="at least 3 recordings to split into train/validation/test "
                         "(or choose them with --recordings/--val)")
    total = sum(proportions)
    n_val = max(1, int(round(n * proportions[1] / total)))
    n_test = max(1, int(round(n * proportions[2] / total)))
    n_train = n - n_val - n_test
    if n_train < 1:
        n_train, n_val, n_test = n - 2, 1, 1
    perm = np.random.default_rng(seed).permutation(n)
    chosen = [ids[i] for i in perm]
    sort = lambda xs: sorted(xs, key=lambda r: (len(r), r))  # noqa: E731
    return (sort(chosen[:n_train]), sort(chosen[n_train:n_train + n_val]),
            sort(chosen[n_train + n_val:]))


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


def test_recordings(data: Path, info: dict, recordings: str | None) -> str:
    """Explicit selection, else every recording of DATA the model has not seen.

    "Seen" means a training or validation recording of the same id *and* the same meta
    data (fingerprint): another data set that reuses the ids 01, 02, ... is not seen.
    """
    if recordings:
        return recordings
    ids = recording_ids(data)
    split = info.get("split", {})
    used = set(split.get("train", [])) | set(split.get("val", []))
    prints = info.get("fingerprints")
    if prints is None:  # a model without fingerprints: go by id
        test = [r for r in split.get("test", []) if r in ids] or [r for r in ids if r not in used]
    else:
        test = [r for r in ids if r not in used or prints.get(r) != fingerprint(data, r)]
    if not test:
        raise InputError("every recording here was used to train this model", file=data,
                         column="--recordings", expected="recordings the model has not seen")
    return ",".join(test)
