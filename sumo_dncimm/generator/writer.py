"""Writing the highD CSV files: exact column order, fixed rounding, atomic renames.

Floats are written in their shortest round-trip form after rounding (``12.5``,
``-0.034``), integers as integers, like the released highD files. pyarrow's CSV
writer does the formatting (pandas' is ~10x slower on a million rows).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv

from ..common.files import atomic_write, write_text

_OPTIONS = pacsv.WriteOptions(include_header=False, quoting_style="none")


def _write_csv(path: Path, header: str, table: pa.Table | None) -> None:
    with atomic_write(path) as part, open(part, "wb") as f:
        f.write((header + "\n").encode())
        if table is not None and table.num_rows:
            pacsv.write_csv(table, f, _OPTIONS)


def write_table(path: Path, columns: tuple[str, ...], data: dict[str, np.ndarray]) -> None:
    """Write ``data`` with exactly ``columns`` in that order (all must be present)."""
    missing = [c for c in columns if c not in data]
    if missing:
        raise KeyError(f"{path.name}: columns missing: {missing}")
    table = pa.table({c: pa.array(np.asarray(data[c])) for c in columns})
    _write_csv(Path(path), ",".join(columns), table)


def write_rows(path: Path, columns: tuple[str, ...], rows: list[list[str]]) -> None:
    """Write rows of already formatted strings (the one-row recordingMeta)."""
    lines = [",".join(columns)] + [",".join(r) for r in rows]
    write_text(path, "\n".join(lines) + "\n")
