"""The prediction log: one row per vehicle, step and horizon, written in chunks.

Parquet (default) or CSV. Parquet parts are separate files ``predictions/part-NNNNN.parquet``
(each complete when it appears: written under a temporary name, then renamed), so a run
that crashes loses at most the chunk in memory and ``pandas.read_parquet(RUN/predictions)``
reads the rest. CSV appends to ``predictions.csv`` and flushes per chunk.

Columns: ``time`` [s], ``frame``, ``vehicle`` (SUMO id), ``horizon`` [s], ``pLK``, ``pLCL``,
``pLCR``, ``intention``, ``lane`` (index from the right), ``d`` [m], the calibration
signals ``delta_<from>_<to>`` (9) and ``r_<mode>`` (3, centred), and, in free mode,
``sumo_intention`` (SUMO's own lane-change wish: LK/LCL/LCR).
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pandas as pd

from .. import settings

MODES = settings.MODES
DELTA_COLUMNS = [f"delta_{a}_{b}" for a in MODES for b in MODES]
R_COLUMNS = [f"r_{m}" for m in MODES]
CHUNK_ROWS = int(os.environ.get("SUMO_DNCIMM_LOG_CHUNK", 200_000))  # rows kept in memory before a chunk is written


class PredictionLog:
    """Collects per-step arrays and writes them out every CHUNK_ROWS rows."""

    def __init__(self, folder: str | Path, fmt: str = "parquet", chunk_rows: int = CHUNK_ROWS):
        if fmt not in ("parquet", "csv"):
            raise ValueError("log format must be parquet or csv")
        self.folder = Path(folder)
        self.fmt = fmt
        self.chunk_rows = chunk_rows
        self.folder.mkdir(parents=True, exist_ok=True)
        self._parts: list[dict] = []
        self._rows = 0
        self._written_parts = 0
        self.rows_written = 0
        if fmt == "parquet":
            self.path = self.folder / "predictions"
            self.path.mkdir(exist_ok=True)
        else:
            self.path = self.folder / "predictions.csv"
            self._header = not self.path.exists()

    def append(self, time: float, frame: int, ids: list[str], probs: np.ndarray, lane: np.ndarray,
               d: np.ndarray, delta: np.ndarray, r_centred: np.ndarray,
               horizons=settings.HORIZONS_S, extra: dict | None = None) -> None:
        """One step: probs [N,H,3], delta [N,H,3,3], r_centred [N,H,3]; extra [N] columns."""
        n, H = probs.shape[:2]
        if n == 0:
            return
        part = {
            "time": np.full(n * H, time), "frame": np.full(n * H, frame, np.int32),
            "vehicle": np.repeat(np.asarray(ids, dtype=object), H),
            "horizon": np.tile(np.asarray(horizons, np.int8), n),
            "p": probs.reshape(n * H, 3).astype(np.float32),
            "lane": np.repeat(lane.astype(np.int8), H), "d": np.repeat(d.astype(np.float32), H),
            "delta": delta.reshape(n * H, 9).astype(np.float32),
            "r": r_centred.reshape(n * H, 3).astype(np.float32),
        }
        if extra:
            part["extra"] = {k: np.repeat(np.asarray(v), H) for k, v in extra.items()}
        self._parts.append(part)
        self._rows += n * H
        if self._rows >= self.chunk_rows:
            self.flush()

    def _frame(self) -> pd.DataFrame:
        cat = lambda k: np.concatenate([p[k] for p in self._parts])  # noqa: E731
        p, delta, r = cat("p"), cat("delta"), cat("r")
        cols = {"time": cat("time"), "frame": cat("frame"), "vehicle": cat("vehicle"),
                "horizon": cat("horizon"), "pLK": p[:, 0], "pLCL": p[:, 1], "pLCR": p[:, 2],
                "intention": pd.Categorical.from_codes(p.argmax(axis=1), MODES),
                "lane": cat("lane"), "d": cat("d")}
        cols.update({name: delta[:, k] for k, name in enumerate(DELTA_COLUMNS)})
        cols.update({name: r[:, k] for k, name in enumerate(R_COLUMNS)})
        if "extra" in self._parts[0]:
            for k in self._parts[0]["extra"]:
                cols[k] = np.concatenate([p["extra"][k] for p in self._parts])
        return pd.DataFrame(cols)

    def flush(self) -> None:
        if not self._parts:
            return
        df = self._frame()
        if self.fmt == "parquet":
            name = self.path / f"part-{self._written_parts:05d}.parquet"
            tmp = self.path / f".{name.name}.partial"
            df.to_parquet(tmp, index=False)
            os.replace(tmp, name)
        else:
            with open(self.path, "a", newline="") as fh:
                df.to_csv(fh, index=False, header=self._header, float_format="%.6g")
                fh.flush()
                os.fsync(fh.fileno())
            self._header = False
        self._written_parts += 1
        self.rows_written += len(df)
        self._parts, self._rows = [], 0

    def close(self) -> None:
        self.flush()


def read_log(run: str | Path, columns: list[str] | None = None) -> pd.DataFrame:
    """Read a run's prediction log (Parquet parts or CSV)."""
    run = Path(run)
    if (run / "predictions").is_dir():
        parts = sorted((run / "predictions").glob("part-*.parquet"))
        if not parts:
            return pd.DataFrame(columns=columns or [])
        return pd.concat([pd.read_parquet(p, columns=columns) for p in parts], ignore_index=True)
    if (run / "predictions.csv").exists():
        return pd.read_csv(run / "predictions.csv", usecols=columns)
    raise FileNotFoundError(f"no prediction log in {run}")
