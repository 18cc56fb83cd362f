"""Atomic writes: a reader sees a file's old contents or its whole new contents, never a part.

Every writer of the project goes through :func:`atomic_write`: the data goes to a hidden
temporary file beside the target (same folder, so the final rename never crosses a file
system) that replaces the target only once it is complete. A writer that fails or is
killed leaves the target as it was and no temporary file behind (a kill leaves at most the
hidden ``.NAME.partial.SUFFIX``, which no reader of the project globs for).
"""
from __future__ import annotations

import json
import os
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator


def partial_path(path: Path) -> Path:
    """The temporary name of ``path`` while it is written. It keeps the suffix, so writers
    that choose the format by it (matplotlib, pandas) still do."""
    return path.with_name(f".{path.name}.partial{path.suffix}")


@contextmanager
def atomic_write(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path to write to; on leaving the block without an error it
    replaces ``path`` (parent folders are created), otherwise it is removed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = partial_path(path)
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with atomic_write(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def write_json(path: str | Path, data, **dumps) -> Path:
    """Write ``data`` as JSON (``indent=1`` unless given) to ``path`` atomically."""
    dumps.setdefault("indent", 1)
    return write_text(path, json.dumps(data, **dumps))
