"""Training windows on disk: built one recording at a time, read one batch at a time.

A :class:`~sumo_dncimm.training.dataset.WindowSet` of 43 highD-size recordings holds a
few million feature rows (183 float32 each, ~0.7 kB): more than a process should keep
resident. Here each recording's windows are built alone (:func:`write_part`: the
recording's table is dropped before the next is read) and saved as one *part*; the
training set is the parts put together (:func:`load_parts`), with the feature rows left
in their files (:class:`RowStore`) and read per batch. Everything else of a window set
(indices, measurements, lane targets, labels: ~30 bytes per row) is small and loaded.

The parts together are exactly the window set :func:`~.dataset.build_windows` builds from
all the recordings at once (same rows, same order; tested).
"""
from __future__ import annotations

import json
import mmap
import os
import shutil
from pathlib import Path

import numpy as np
import pandas as pd

from .dataset import WindowSet

PART_ARRAYS = ("z", "targets", "lanes_valid", "windows", "horizon", "label")  # small, loaded whole
BASE_FILE = "base.f32"  # the feature rows [U, F], raw float32, C order
MOMENT_CHUNK = 8192  # [rows] read at a time when computing feature moments


class RowStore:
    """Feature rows ``[N, F]`` float32 kept in part files, read by index.

    ``store[idx]`` (``idx`` an int array of any shape) gives ``[*idx.shape, F]``, like
    indexing an array. Pages read are handed back to the kernel after each read, so the
    resident memory of a training process stays that of one batch, whatever the number
    of rows (the file pages stay in the page cache, shared and reclaimable).

    The one whole-array use of the training code, the feature normalisation, reads it in
    order through :meth:`chunks` (:func:`~sumo_dncimm.training.train.normalisation`).
    """

    dtype = np.dtype(np.float32)
    ndim = 2

    def __init__(self, files: list[Path], counts: list[int], width: int):
        self.files, self.width = [Path(f) for f in files], int(width)
        self.counts = [int(c) for c in counts]
        self.offsets = np.r_[0, np.cumsum(self.counts)].astype(np.int64)
        self._maps: list[tuple[mmap.mmap, np.ndarray] | None] = [None] * len(self.files)

    @property
    def shape(self) -> tuple[int, int]:
        return int(self.offsets[-1]), self.width

    def __len__(self) -> int:
        return int(self.offsets[-1])

    def _rows(self, p: int) -> np.ndarray:
        if self._maps[p] is None:
            with open(self.files[p], "rb") as fh:
                mm = mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)
            self._maps[p] = (mm, np.frombuffer(mm, np.float32).reshape(self.counts[p], self.width))
        return self._maps[p][1]

    def _release(self, p: int) -> None:
        if self._maps[p] is not None and hasattr(mmap, "MADV_DONTNEED"):
            self._maps[p][0].madvise(mmap.MADV_DONTNEED)

    def __getitem__(self, idx) -> np.ndarray:
        idx = np.asarray(idx)
        if idx.dtype == bool or not np.issubdtype(idx.dtype, np.integer):
            raise TypeError("a RowStore is indexed by integer arrays of row numbers")
        flat = idx.ravel().astype(np.int64)
        if len(flat) and (flat.min() < 0 or flat.max() >= len(self)):
            raise IndexError(f"row index out of range 0..{len(self) - 1}")
        out = np.empty((len(flat), self.width), np.float32)
        part = np.searchsorted(self.offsets, flat, side="right") - 1
        for p in np.unique(part):
            m = part == p
            out[m] = self._rows(int(p))[flat[m] - self.offsets[p]]
            self._release(int(p))
        return out.reshape(idx.shape + (self.width,))

    def chunks(self, rows: int = MOMENT_CHUNK):
        """The rows in order, ``rows`` at a time (float32 copies)."""
        for p in range(len(self.files)):
            data = self._rows(p)
            for a in range(0, self.counts[p], rows):
                yield np.array(data[a:a + rows])
                self._release(p)


def write_part(ws: WindowSet | None, folder: Path, info: dict | None = None) -> Path:
    """Save one recording's windows (``ws``; None: it has no samples) as a part in
    ``folder``, atomically: a killed writer leaves no part, only a hidden scratch folder."""
    folder = Path(folder)
    tmp = folder.with_name(f".{folder.name}.partial")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    meta = {"rows": 0, "samples": 0, "width": 0, **(info or {})}
    if ws is not None:
        base = np.ascontiguousarray(ws.base, np.float32)
        base.tofile(tmp / BASE_FILE)
        np.savez(tmp / "arrays.npz", **{k: getattr(ws, k) for k in PART_ARRAYS})
        ws.samples.to_parquet(tmp / "samples.parquet", index=False)
        meta.update(rows=int(base.shape[0]), samples=len(ws), width=int(base.shape[1]))
    (tmp / "part.json").write_text(json.dumps(meta, indent=1))
    if folder.exists():
        shutil.rmtree(folder)
    os.replace(tmp, folder)
    return folder


def part_info(folder: Path) -> dict:
    return json.loads((Path(folder) / "part.json").read_text())


def load_parts(folders: list[Path]) -> WindowSet | None:
    """The window set of the parts in ``folders`` (in this order), feature rows on disk
    (:class:`RowStore`); None when none of them holds a sample."""
    files, counts, width = [], [], 0
    small = {k: [] for k in PART_ARRAYS}
    samples = []
    offset = 0
    for folder in map(Path, folders):
        info = part_info(folder)
        if info["samples"] == 0:
            continue
        width = info["width"]
        with np.load(folder / "arrays.npz") as arrays:
            for k in PART_ARRAYS:
                a = arrays[k]
                small[k].append(a + offset if k == "windows" else a)
        samples.append(pd.read_parquet(folder / "samples.parquet"))
        files.append(folder / BASE_FILE)
        counts.append(info["rows"])
        offset += info["rows"]
    if not files:
        return None
    cat = {k: np.concatenate(v) for k, v in small.items()}
    return WindowSet(base=RowStore(files, counts, width), z=cat["z"], targets=cat["targets"],
                     lanes_valid=cat["lanes_valid"], windows=cat["windows"], horizon=cat["horizon"],
                     label=cat["label"], samples=pd.concat(samples, ignore_index=True))
