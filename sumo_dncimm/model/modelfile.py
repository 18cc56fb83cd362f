"""The model file: one ``.pt`` holding weights, feature normalisation, base IMM
parameters, the feature-schema version and how the model was made.

It is a plain dict of tensors, numbers and strings written by ``torch.save`` and read
with ``torch.load(weights_only=True)``: loading never unpickles arbitrary objects. A
file of another feature schema is refused with a message saying so.
"""
from __future__ import annotations

import hashlib
import json
from pathlib import Path

import torch

from ..common.errors import InputError
from ..common.files import atomic_write
from ..features import FEATURE_SCHEMA_VERSION, N_FEATURES
from ..imm import MotionModels
from .calibration import DirectClassifier
from .dncimm import DNCIMM, VARIANTS

FORMAT = "sumo-dncimm-model"
FORMAT_VERSION = 1
KINDS = ("dncimm", "direct")


def save_model(path: str | Path, model: DNCIMM | DirectClassifier, info: dict) -> Path:
    """Write ``model`` and ``info`` (JSON-serialisable) to ``path`` atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(model, DNCIMM):
        payload = {
            "kind": "dncimm", "variant": model.variant,
            "weights": {k: v.detach().cpu().clone() for k, v in model.net.state_dict().items()},
            "norm_mean": model.norm_mean.detach().cpu().clone(),
            "norm_std": model.norm_std.detach().cpu().clone(),
            "imm": model.models.to_dict(),
            "alpha": float(model.alpha), "beta": float(model.beta), "clip": float(model.clip),
            "feature_clip": float(model.feature_clip),
        }
    else:
        payload = {"kind": "direct", "variant": "direct",
                   "weights": {k: v.detach().cpu().clone() for k, v in model.state_dict().items()}}
    payload.update({"format": FORMAT, "format_version": FORMAT_VERSION,
                    "feature_schema_version": FEATURE_SCHEMA_VERSION, "n_features": N_FEATURES,
                    "info": json.dumps(info, sort_keys=True)})
    with atomic_write(path) as tmp:
        torch.save(payload, tmp)
    return path


def file_hash(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def read_payload(path: str | Path) -> dict:
    path = Path(path)
    if not path.exists():
        raise InputError("model file not found", file=path, expected="a file written by 'sumo-dncimm train'")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise InputError(f"not a sumo-dncimm model file ({type(exc).__name__})", file=path,
                         expected="a file written by 'sumo-dncimm train'") from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise InputError("not a sumo-dncimm model file", file=path,
                         expected="a file written by 'sumo-dncimm train'")
    schema = payload.get("feature_schema_version")
    if schema != FEATURE_SCHEMA_VERSION:
        raise InputError(f"model was trained on feature schema {schema}, this sumo-dncimm computes "
                         f"schema {FEATURE_SCHEMA_VERSION}", file=path,
                         expected=f"a model of feature schema {FEATURE_SCHEMA_VERSION} (retrain it with this version)")
    if payload.get("kind") not in KINDS:
        raise InputError(f"unknown model kind {payload.get('kind')!r}", file=path, expected=" or ".join(KINDS))
    return payload


def load_model(path: str | Path) -> tuple[DNCIMM | DirectClassifier, dict]:
    """Load a model file; returns (model in eval mode, info dict)."""
    payload = read_payload(path)
    info = json.loads(payload["info"])
    if payload["kind"] == "direct":
        model = DirectClassifier()
        model.load_state_dict(payload["weights"])
    else:
        if payload["variant"] not in VARIANTS:
            raise InputError(f"unknown variant {payload['variant']!r}", file=path, expected=", ".join(VARIANTS))
        model = DNCIMM(MotionModels.from_dict(payload["imm"]), payload["variant"], payload["alpha"],
                       payload["beta"], payload["clip"], payload["feature_clip"])
        model.net.load_state_dict(payload["weights"])
        model.set_normalisation(payload["norm_mean"], payload["norm_std"])
    model.eval()
    info["file_sha256"] = file_hash(path)
    return model, info
