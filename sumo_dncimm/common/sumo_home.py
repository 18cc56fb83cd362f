"""Where SUMO lives: the `eclipse-sumo` wheel, unless SUMO_HOME names a full SUMO install."""
from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

try:
    import sumo as _wheel  # the eclipse-sumo wheel (data and programs, no libsumo)
except ImportError:  # SUMO installed otherwise: SUMO_HOME must say where
    _wheel = None


def _wheel_home() -> Path | None:
    if _wheel is None:
        return None
    home = getattr(_wheel, "SUMO_HOME", None)
    return Path(home) if home else None


def sumo_home() -> Path:
    """Return SUMO_HOME, setting it from the installed `sumo` package when unset.

    ``import libsumo`` sets SUMO_HOME to the `sumo-data` package when it is unset; that
    folder has SUMO's data but no programs, so a SUMO_HOME without ``bin/`` gives way to
    the eclipse-sumo wheel (same version, pinned together).
    """
    home = os.environ.get("SUMO_HOME")
    if home and (Path(home) / "bin").is_dir():
        return Path(home)
    wheel = _wheel_home()
    if wheel is not None:
        os.environ["SUMO_HOME"] = str(wheel)
        return wheel
    if home:
        return Path(home)
    raise FileNotFoundError("SUMO not found: install eclipse-sumo (see README) or set SUMO_HOME")


def sumo_binary(name: str) -> str:
    """Absolute path of a SUMO program (``sumo``, ``sumo-gui``, ``netconvert``)."""
    candidate = sumo_home() / "bin" / name
    if candidate.exists():
        return str(candidate)
    # the wheel's launchers sit beside this interpreter even when the venv is not activated
    found = shutil.which(name) or shutil.which(name, path=str(Path(sys.executable).parent))
    if found:
        return found
    raise FileNotFoundError(f"SUMO program '{name}' not found under {candidate.parent} or on PATH")
