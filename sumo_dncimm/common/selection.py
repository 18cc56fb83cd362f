"""Which recordings: the ids found in a folder of highD files, and a user's selection of them."""
from __future__ import annotations

import re
from pathlib import Path
from typing import Iterable

from .errors import InputError

_RID = re.compile(r"^(\d+)_(recordingMeta|tracksMeta|tracks)\.csv$")


def discover_recordings(folder: str | Path) -> list[str]:
    """Recording ids (e.g. '01') that have any highD file in ``folder``, sorted."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError("not a folder", file=folder, expected="a folder of highD CSV files")
    ids = sorted({m.group(1) for p in folder.iterdir() if (m := _RID.match(p.name))},
                 key=int)
    if not ids:
        raise InputError("no highD recordings found", file=folder,
                         expected="files named XX_recordingMeta.csv, XX_tracksMeta.csv, XX_tracks.csv")
    return ids


def parse_selection(text: str | None, available: Iterable[str], source: str = "--recordings") -> list[str]:
    """Parse '01-05,09' against the available ids (numbers may be written without zeros)."""
    available = list(available)
    if text is None or text.strip() == "":
        return available
    by_number = {int(r): r for r in available}
    chosen: list[str] = []
    for part in text.split(","):
        part = part.strip()
        m = re.fullmatch(r"(\d+)(?:-(\d+))?", part)
        if not m:
            raise InputError(f"'{part}' is not a recording number or range", column=source,
                             expected="numbers and ranges like 01-05,09")
        lo = int(m.group(1))
        hi = int(m.group(2)) if m.group(2) else lo
        if hi < lo:
            raise InputError(f"range '{part}' runs backwards", column=source,
                             expected="a range low-high")
        for n in range(lo, hi + 1):
            if n not in by_number:
                raise InputError(f"recording {n:02d} is not there", column=source,
                                 expected="one of " + ", ".join(available))
            if by_number[n] not in chosen:
                chosen.append(by_number[n])
    return chosen
