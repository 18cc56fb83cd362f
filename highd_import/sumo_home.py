"""Where SUMO lives: the `eclipse-sumo` wheel, unless SUMO_HOME says otherwise."""
from __future__ import annotations

import os
import shutil
from pathlib import Path


def sumo_home() -> Path:
    """Return SUMO_HOME, setting it from the installed `sumo` package when unset."""
    home = os.environ.get("SUMO_HOME")
    if not home:
        import sumo  # the eclipse-sumo wheel

        home = sumo.SUMO_HOME
        os.environ["SUMO_HOME"] = str(home)
    return Path(home)


def sumo_binary(name: str) -> str:
    """Absolute path of a SUMO program (``sumo``, ``sumo-gui``, ``netconvert``)."""
    candidate = sumo_home() / "bin" / name
    if candidate.exists():
        return str(candidate)
    found = shutil.which(name)
    if found:
        return found
    raise FileNotFoundError(f"SUMO program '{name}' not found under {candidate.parent} or on PATH")
