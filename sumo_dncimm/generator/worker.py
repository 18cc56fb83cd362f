"""Worker process of ``generate``: simulates and writes one recording.

``python -m sumo_dncimm.generator.worker OUT INDEX LAYOUT MINUTES DEMAND SEED``
prints one JSON line (wall time, nudged rows) when done; exit code 1 on failure.
"""
from __future__ import annotations

import json
import sys

from .core import generate_recording


def main(argv: list[str]) -> int:
    out, index, layout, minutes, demand, seed = argv
    info = generate_recording(out, int(index), layout, float(minutes), float(demand), int(seed),
                              stats=False)
    print(json.dumps(info), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
