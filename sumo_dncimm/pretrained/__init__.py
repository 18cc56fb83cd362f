"""The model shipped with the package, trained on generated recordings (see README)."""
from __future__ import annotations

from pathlib import Path

from ..common.errors import InputError

MODEL_FILE = Path(__file__).with_name("dncimm-generated.pt")


def pretrained_path() -> Path:
    if not MODEL_FILE.exists():
        raise InputError("the shipped model is missing from this installation", file=MODEL_FILE,
                         expected="the file made by the command in the README (section 'Pretrained model')")
    return MODEL_FILE
