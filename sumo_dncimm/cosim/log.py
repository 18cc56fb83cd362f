"""The prediction log: one row per vehicle, step and horizon, written in chunks.

Parquet (default) or CSV. Parquet parts are separate files ``predictions/part-NNNNN.parquet``
(each complete when it appears: written under a temporary name, then renamed), so a run
that crashes loses at most the chunk in memory and the part being written, and
``pandas.read_parquet(RUN/predictions)`` reads the rest. CSV appends to ``predictions.csv``
and flushes per chunk.

Where the process may run on more than one CPU, a part is compressed and written by one
background thread while the simulation goes on (the step's thread builds the part's table,
then hands it over): compressing a 200,000-row part takes 40-60 ms, which would otherwise
stall one SUMO step in every ~230 at 300 vehicles. At most one part is in flight (the next
flush waits for it), so memory stays bounded; a failed write is raised by the next flush or
by ``close``, which waits for the writer. The thread blocks on its queue between parts,
never spins.

Columns: ``time`` [s], ``frame``, ``vehicle`` (SUMO id), ``horizon`` [s], ``pLK``, ``pLCL``,
``pLCR``, ``intention`` (the class written onto the vehicle: the decision rule's), ``lane`` (index from the right), ``d`` [m], the calibration
signals ``delta_<from>_<to>`` (9) and ``r_<mode>`` (3, centred), and, in free mode,
``sumo_intention`` (SUMO's own lane-change wish: LK/LCL/LCR).
"""
from __future__ import annotations

import os
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from .. import settings
from ..common.files import atomic_write
from ..common.tracks import TrackIndex
from ..torch_threads import cores_allowed

MODES = settings.MODES
DELTA_COLUMNS = [f"delta_{a}_{b}" for a in MODES for b in MODES]
R_COLUMNS = [f"r_{m}" for m in MODES]
CHUNK_ROWS = int(os.environ.get("SUMO_DNCIMM_LOG_CHUNK", 200_000))  # rows kept in memory before a chunk is written


class PredictionLog:
    """Collects per-step arrays and writes them out every CHUNK_ROWS rows."""

    def __init__(self, folder: str | Path, fmt: str = "parquet", chunk_rows: int = CHUNK_ROWS,
                 background: bool | None = None):
        """``background``: write Parquet parts in a writer thread (None: where the process
        may use more than one CPU)."""
        if fmt not in ("parquet", "csv"):
            raise ValueError("log format must be parquet or csv")
        self.folder = Path(folder)
        self.fmt = fmt
        self.chunk_rows = chunk_rows
        self.folder.mkdir(parents=True, exist_ok=True)
        self._parts: list[tuple] = []
        self._rows = 0
        self._names: dict[int, str] = {}  # key -> vehicle id, for the chunk in memory
        self._key_of: dict[str, int] = {}  # when the caller gives no keys
        self._named = np.empty(0, np.int64)  # the keys of the last step, all in _names (sorted)
        self._written_parts = 0
        self.rows_written = 0
        if background is None:
            background = cores_allowed(compute=False) > 1
        self._writer = ThreadPoolExecutor(1, "dncimm-log") if background and fmt == "parquet" else None
        self._pending: Future | None = None  # the part the writer is on
        if fmt == "parquet":
            self.path = self.folder / "predictions"
            self.path.mkdir(exist_ok=True)
        else:
            self.path = self.folder / "predictions.csv"
            self._header = not self.path.exists()

    def append(self, time: float, frame: int, ids: list[str], probs: np.ndarray, lane: np.ndarray,
               d: np.ndarray, delta: np.ndarray, r_centred: np.ndarray,
               horizons=settings.HORIZONS_S, extra: dict | None = None,
               keys: np.ndarray | None = None, intention: np.ndarray | None = None) -> None:
        """One step: probs [N,H,3], delta [N,H,3,3], r_centred [N,H,3]; extra [N] columns;
        intention [N,H] the class written onto the vehicles (default: the argmax of probs).

        ``keys`` (int, one per vehicle for its whole life) let the log store each id once
        per chunk; without them the ids are looked up every step."""
        n, H = probs.shape[:2]
        if n == 0:
            return
        if keys is None:
            keys = np.array([self._key_of.setdefault(v, len(self._key_of)) for v in ids], np.int64)
        else:
            self._note_names(np.asarray(keys, np.int64), ids)
        if intention is None:
            intention = probs.argmax(axis=-1)
        self._parts.append((time, frame, keys, probs, lane, d, delta, r_centred, extra, H, horizons, intention))
        self._rows += n * H
        if self._rows >= self.chunk_rows:
            self.flush()

    def _note_names(self, keys: np.ndarray, ids: list[str]) -> None:
        """Each new key's vehicle id into ``_names`` (the first id a key was given wins):
        only keys that were not in the last step are looked at (none, most steps)."""
        named = self._named
        pos = np.minimum(np.searchsorted(named, keys), max(len(named) - 1, 0))
        new = np.flatnonzero(named[pos] != keys) if len(named) else np.arange(len(keys))
        if len(new):
            names = self._names
            for i in new.tolist():  # the vehicles new since the last step
                names.setdefault(int(keys[i]), ids[i])
            self._named = np.sort(keys)

    def _table(self):
        """The buffered steps as one Arrow table (vehicle and intention dictionary-encoded)."""
        parts = self._parts
        H, horizons = parts[0][9], parts[0][10]
        counts = np.array([len(p[2]) for p in parts])
        rows = counts * H
        keys = np.repeat(np.concatenate([p[2] for p in parts]), H)
        uniq, codes = np.unique(keys, return_inverse=True)
        names = self._names if self._names else {v: k for k, v in self._key_of.items()}
        probs = np.concatenate([p[3].reshape(-1, 3) for p in parts]).astype(np.float32)
        delta = np.concatenate([p[6].reshape(-1, 9) for p in parts]).astype(np.float32)
        r = np.concatenate([p[7].reshape(-1, 3) for p in parts]).astype(np.float32)
        cols = {
            "time": np.repeat(np.array([p[0] for p in parts]), rows),
            "frame": np.repeat(np.array([p[1] for p in parts], np.int32), rows),
            "vehicle": pa.DictionaryArray.from_arrays(codes.astype(np.int32),
                                                      pa.array([names[k] for k in uniq.tolist()])),
            "horizon": np.tile(np.asarray(horizons, np.int8), int(counts.sum())),
            "pLK": probs[:, 0], "pLCL": probs[:, 1], "pLCR": probs[:, 2],
            "intention": pa.DictionaryArray.from_arrays(
                np.concatenate([p[11].reshape(-1) for p in parts]).astype(np.int8), pa.array(MODES)),
            "lane": np.repeat(np.concatenate([p[4] for p in parts]).astype(np.int8), H),
            "d": np.repeat(np.concatenate([p[5] for p in parts]).astype(np.float32), H),
        }
        cols.update({name: delta[:, k] for k, name in enumerate(DELTA_COLUMNS)})
        cols.update({name: r[:, k] for k, name in enumerate(R_COLUMNS)})
        if parts[0][8]:
            for k in parts[0][8]:
                cols[k] = pa.array(np.repeat(np.concatenate([np.asarray(p[8][k]) for p in parts]), H)
                                   .astype(str)).dictionary_encode()
        return pa.table(cols)

    def flush(self) -> None:
        if not self._parts:
            return
        table = self._table()
        if self.fmt == "parquet":
            name = self.path / f"part-{self._written_parts:05d}.parquet"
            self._wait()
            if self._writer is not None:
                try:
                    self._pending = self._writer.submit(_write_part, table, name)
                except RuntimeError:  # the interpreter is exiting (atexit): no new work for threads
                    pass
            if self._pending is None:
                _write_part(table, name)
        else:
            with open(self.path, "a", newline="") as fh:
                table.to_pandas().to_csv(fh, index=False, header=self._header, float_format="%.6g")
                fh.flush()
                os.fsync(fh.fileno())
            self._header = False
        self._written_parts += 1
        self.rows_written += table.num_rows
        self._parts, self._rows = [], 0
        self._names = {}
        self._named = self._named[:0]

    def _wait(self) -> None:
        """Wait for the part in flight; its error, if it failed, is raised here."""
        pending, self._pending = self._pending, None
        if pending is not None:
            pending.result()

    def close(self) -> None:
        """Write what is buffered and wait for the writer. Safe to call twice."""
        try:
            self.flush()
            self._wait()
        finally:
            if self._writer is not None:
                self._writer.shutdown(wait=True)
                self._writer = None


def _write_part(table, name: Path) -> None:
    """One Parquet part, under a temporary name until complete."""
    # Dictionary-encode only the text columns (trying it on floats is what costs),
    # no column statistics, light zstd: ~50 ms per 200k-row part.
    with atomic_write(name) as tmp:
        pq.write_table(table, tmp, compression="zstd", compression_level=1, write_statistics=False,
                       use_dictionary=[c for c in ("vehicle", "intention", "sumo_intention")
                                       if c in table.column_names])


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


def logged_posteriors(log: pd.DataFrame, tracks: TrackIndex, horizons=settings.HORIZONS_S,
                      fill: float = np.nan) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """The posteriors of a replayed recording's rows, from its log (vehicle = track id).

    Returns ``log_mu [N, H, 3]`` and, when the log has them, the calibration signals
    ``delta [N, H, 3, 3]`` and ``r_centred [N, H, 3]`` (else None); rows the log does not
    hold are ``fill``.
    """
    vid = pd.to_numeric(log["vehicle"], errors="coerce").fillna(-1).astype(np.int64).to_numpy()
    row, ok = tracks.row_of(vid, log["frame"].to_numpy())
    h = np.searchsorted(np.asarray(horizons), log["horizon"].to_numpy())
    row, h = row[ok], h[ok]
    n, H = tracks.n_rows, len(horizons)
    log_mu = np.full((n, H, 3), fill, np.float32)
    log_mu[row, h] = np.log(np.maximum(log[["pLK", "pLCL", "pLCR"]].to_numpy(np.float64)[ok], 1e-30))
    delta = r = None
    if all(c in log for c in DELTA_COLUMNS + R_COLUMNS):
        delta = np.full((n, H, 3, 3), fill, np.float32)
        delta[row, h] = log[DELTA_COLUMNS].to_numpy(np.float32)[ok].reshape(-1, 3, 3)
        r = np.full((n, H, 3), fill, np.float32)
        r[row, h] = log[R_COLUMNS].to_numpy(np.float32)[ok]
    return log_mu, delta, r
