"""Worker process of ``generate``: simulates and writes one recording.

``python -m sumo_dncimm.generator.worker JOB_JSON`` (the keyword arguments of
``generate_recording``; ``lateral`` as a dict of :class:`.drivers.LateralOptions`)
prints one JSON line (wall time, diagnostics) when done; exit code 1 on failure.
"""
from __future__ import annotations

import json
import sys

from .core import generate_recording
from .drivers import LateralOptions


def main(argv: list[str]) -> int:
    job = json.loads(argv[0])
    job["lateral"] = LateralOptions(**job["lateral"])
    info = generate_recording(**job, stats=False)
    print(json.dumps(info), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
