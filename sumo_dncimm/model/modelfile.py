"""The model file: one ``.pt`` holding weights, feature normalisation, base IMM
parameters, the feature-schema version and how the model was made.

It is a plain dict of tensors, numbers and strings written by ``torch.save`` and read
with ``torch.load(weights_only=True)``: loading never unpickles arbitrary objects. Every
command and the hook load it through :func:`load_model`, which validates the whole file
first (keys, shapes and dtypes against this version's network, finiteness, the IMM's
probabilities and covariances, the feature schema, the kind the command needs) and
refuses a bad one with one line naming the file and what is wrong, before anything
starts or is written.
"""
from __future__ import annotations

import json
import math
import pickle
import warnings
from pathlib import Path

import torch

from .. import settings
from ..common.errors import InputError
from ..common.files import atomic_write
from ..common.provenance import file_sha256
from ..features import FEATURE_SCHEMA_VERSION, N_FEATURES
from ..imm import MotionModels
from .calibration import N_MODES, CalibrationNet, DirectClassifier
from .dncimm import DNCIMM, VARIANTS

MOTION_FIELDS = ("F", "Q", "g", "H", "R", "pi_base", "mu0", "P0_diag", "dt")  # MotionModels.to_dict
STATE_DIM = 6  # [s, d, v_s, v_d, a_s, a_d]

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


_EXPECTED = "a file written by 'sumo-dncimm train'"
KIND_NAMES = {"dncimm": "a DNC-IMM model", "direct": "a direct classifier"}

# Plausibility of what a model file holds (weights of a trained network are O(1); these
# bounds keep every activation far from float32 overflow, 3e38, for inputs clipped to +-5).
WEIGHT_ABS_MAX = 1e6
NORM_MEAN_ABS_MAX = 1e7  # feature means (gaps up to 150 m, times up to 20 s, ...)
NORM_STD_RANGE = (1e-7, 1e7)  # feature standard deviations (set_normalisation floors at 1e-6)
STOCHASTIC_TOLERANCE = 1e-4  # rows of pi_base and mu0 sum to 1 within this
SCALARS = {  # name: (low, high), closed
    "alpha": (0.0, 1e3), "beta": (0.0, 1e3), "clip": (0.0, 1e3), "feature_clip": (1e-3, 1e3),
}


class _Check:
    """Raises the one-line InputError of a model file."""

    def __init__(self, path: Path):
        self.path = path

    def fail(self, message: str, expected: str = _EXPECTED):
        raise InputError(message, file=self.path, expected=expected)

    def key(self, payload: dict, name: str, types: tuple, what: str):
        if name not in payload:
            self.fail(f"'{name}' is missing", f"{what} under '{name}' ({_EXPECTED})")
        value = payload[name]
        if not isinstance(value, types) or isinstance(value, bool) and bool not in types:
            self.fail(f"'{name}' is a {type(value).__name__}", f"{what} under '{name}'")
        return value

    def tensor(self, t, name: str, shape: tuple | None, abs_max: float | None = None,
               positive: bool = False) -> None:
        if not isinstance(t, torch.Tensor):
            self.fail(f"{name} is a {type(t).__name__}", "a tensor")
        if t.layout != torch.strided or not t.dtype.is_floating_point:
            self.fail(f"{name} has dtype {t.dtype}", "a dense floating-point tensor")
        if shape is not None and tuple(t.shape) != tuple(shape):
            self.fail(f"{name} has shape {list(t.shape)}", f"shape {list(shape)}, as this "
                      "sumo-dncimm's network has (was the file made by another version?)")
        finite = torch.isfinite(t)
        if not bool(finite.all()):
            bad = t[~finite].flatten()[0].item()
            self.fail(f"{name} holds {bad} ({int((~finite).sum())} of {t.numel()} values not finite)",
                      "finite numbers (a model whose training diverged cannot be used)")
        if abs_max is not None and t.numel() and float(t.abs().max()) > abs_max:
            self.fail(f"{name} holds {float(t.abs().max()):.3g}", f"|values| <= {abs_max:g}")
        if positive and t.numel() and float(t.min()) <= 0:
            self.fail(f"{name} holds {float(t.min()):.3g}", "positive values")


def _reference_weights(kind: str) -> dict[str, torch.Tensor]:
    """The state dict this version's network of ``kind`` has (names and shapes)."""
    if kind not in _REFERENCE:
        net = CalibrationNet() if kind == "dncimm" else DirectClassifier()
        _REFERENCE[kind] = {k: v.detach() for k, v in net.state_dict().items()}
    return _REFERENCE[kind]


_REFERENCE: dict[str, dict] = {}


def _check_weights(c: _Check, weights, kind: str) -> None:
    if not isinstance(weights, dict):
        c.fail(f"'weights' is a {type(weights).__name__}", "a dict of tensors under 'weights'")
    ref = _reference_weights(kind)
    missing = [k for k in ref if k not in weights]
    if missing:
        c.fail(f"weights['{missing[0]}'] is missing ({len(missing)} of {len(ref)} tensors)",
               "every tensor of the network: " + ", ".join(ref))
    extra = [k for k in weights if k not in ref]
    if extra:
        c.fail(f"weights['{extra[0]}'] is not part of this sumo-dncimm's network",
               "exactly the tensors " + ", ".join(ref))
    for k, r in ref.items():
        norm = k.startswith("norm_")
        c.tensor(weights[k], f"weights['{k}']", tuple(r.shape),
                 abs_max=None if norm else WEIGHT_ABS_MAX)
    if kind == "direct":
        _check_normalisation(c, weights["norm_mean"], weights["norm_std"], "weights['norm_mean']",
                             "weights['norm_std']")


def _check_normalisation(c: _Check, mean, std, mean_name="norm_mean", std_name="norm_std") -> None:
    c.tensor(mean, mean_name, (N_FEATURES,), abs_max=NORM_MEAN_ABS_MAX)
    c.tensor(std, std_name, (N_FEATURES,), abs_max=NORM_STD_RANGE[1])
    if float(std.min()) < NORM_STD_RANGE[0]:
        c.fail(f"{std_name} holds {float(std.min()):.3g}",
               f"feature standard deviations >= {NORM_STD_RANGE[0]:g} (a division by it follows)")


def _check_imm(c: _Check, imm) -> MotionModels:
    if not isinstance(imm, dict):
        c.fail(f"'imm' is a {type(imm).__name__}", "the IMM's motion models (a dict of tensors) under 'imm'")
    for f in MOTION_FIELDS:
        if f not in imm:
            c.fail(f"imm['{f}'] is missing", "the IMM's tensors " + ", ".join(MOTION_FIELDS))
        c.tensor(imm[f], f"imm['{f}']", None)
    try:
        models = MotionModels.from_dict(imm)
    except (ValueError, TypeError, KeyError, RuntimeError) as exc:
        c.fail(f"imm: {str(exc).splitlines()[0]}", "the IMM's motion models as 'train' writes them")
    M, n = models.F.shape[0], models.F.shape[1]
    if M != N_MODES or n != STATE_DIM:
        c.fail(f"imm has {M} modes of {n} states", f"{N_MODES} modes (LK, LCL, LCR) of {STATE_DIM} states")
    if abs(float(models.dt) - settings.DT) > 1e-6:
        c.fail(f"imm['dt'] is {float(models.dt):g} s", f"{settings.DT:g} s: one highD frame at "
               f"{settings.FRAME_RATE} Hz, the step of the co-simulation")
    for name, t in (("pi_base", models.pi_base), ("mu0", models.mu0.unsqueeze(0))):
        rows = t.double().sum(dim=-1)
        if float(t.min()) < 0 or float((rows - 1).abs().max()) > STOCHASTIC_TOLERANCE:
            c.fail(f"imm['{name}'] is not a probability {'matrix' if name == 'pi_base' else 'vector'}",
                   "non-negative entries, each row summing to 1")
    for name, t in (("R", models.R), ("Q", models.Q)):
        sym = t.double()
        if float((sym - sym.transpose(-1, -2)).abs().max()) > 1e-6 * max(1.0, float(sym.abs().max())):
            c.fail(f"imm['{name}'] is not symmetric", "a covariance matrix")
        scale = max(1e-30, float(sym.abs().max()))
        if float(torch.linalg.eigvalsh(sym).min()) < (1e-9 if name == "R" else -1e-6) * scale:
            c.fail(f"imm['{name}'] is not positive {'definite' if name == 'R' else 'semi-definite'}",
                   "a covariance matrix")
    if float(models.P0_diag.min()) <= 0:
        c.fail("imm['P0_diag'] holds a variance <= 0", "positive initial variances")
    return models


def read_payload(path: str | Path, kind: str | None = None) -> dict:
    """Read and validate a model file: everything a user's file could get wrong is one
    :class:`InputError` naming the file and what is wrong (keys, shapes, dtypes,
    finiteness, the feature schema, and the kind against ``kind`` when given)."""
    path = Path(path)
    c = _Check(path)
    if not path.exists():
        c.fail("model file not found")
    if not path.is_file():
        c.fail("is not a file")
    try:
        with warnings.catch_warnings():  # torch warns about foreign pickles: the error says it
            warnings.simplefilter("ignore")
            payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:
        why = "refused: it would run code when loaded" if isinstance(exc, pickle.UnpicklingError) \
            or "weights_only" in str(exc) else f"damaged or truncated: {type(exc).__name__}"
        c.fail(f"not a sumo-dncimm model file ({why})")
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        c.fail("not a sumo-dncimm model file")
    version = payload.get("format_version")
    if version != FORMAT_VERSION:
        c.fail(f"model file format version {version!r}", f"version {FORMAT_VERSION} (this sumo-dncimm's)")
    schema = payload.get("feature_schema_version")
    if schema != FEATURE_SCHEMA_VERSION:
        raise InputError(f"model was trained on feature schema {schema}, this sumo-dncimm computes "
                         f"schema {FEATURE_SCHEMA_VERSION}", file=path,
                         expected=f"a model of feature schema {FEATURE_SCHEMA_VERSION} (retrain it with this version)")
    if payload.get("n_features") != N_FEATURES:
        c.fail(f"n_features is {payload.get('n_features')!r}", f"{N_FEATURES} features")
    got = payload.get("kind")
    if got not in KINDS:
        c.fail(f"unknown model kind {got!r}", " or ".join(KINDS))
    if kind is not None and got != kind:
        c.fail(f"is {KIND_NAMES[got]} (kind '{got}')", f"{KIND_NAMES[kind]} file here"
               + (" (train --variant full, likelihood-only, transition-only or no-neural): "
                  "co-simulation runs the IMM filter" if kind == "dncimm" else ""))
    variant = c.key(payload, "variant", (str,), "the variant name")
    info = c.key(payload, "info", (str,), "the training record (JSON text)")
    try:
        parsed = json.loads(info)
    except ValueError:
        c.fail("'info' is not JSON", "the training record as JSON text")
    if not isinstance(parsed, dict):
        c.fail("'info' is not a JSON object", "the training record as a JSON object")
    if got == "direct":
        if variant != "direct":
            c.fail(f"variant {variant!r} of a direct classifier", "'direct'")
        _check_weights(c, payload.get("weights"), "direct")
        return payload
    if variant not in VARIANTS:
        c.fail(f"unknown variant {variant!r}", ", ".join(VARIANTS))
    if "weights" not in payload:
        c.fail("'weights' is missing", "the network's tensors under 'weights'")
    _check_weights(c, payload["weights"], "dncimm")
    for name in ("norm_mean", "norm_std"):
        if name not in payload:
            c.fail(f"'{name}' is missing", "the feature normalisation under 'norm_mean', 'norm_std'")
    _check_normalisation(c, payload["norm_mean"], payload["norm_std"])
    _check_imm(c, payload.get("imm"))
    for name, (lo, hi) in SCALARS.items():
        v = c.key(payload, name, (int, float), "a number")
        if not (math.isfinite(v) and lo <= v <= hi):
            c.fail(f"'{name}' is {v!r}", f"a number from {lo:g} to {hi:g}")
    return payload


def load_model(path: str | Path, kind: str | None = None) -> tuple[DNCIMM | DirectClassifier, dict]:
    """Load a model file, validated by :func:`read_payload` (``kind``: 'dncimm' or
    'direct' where the command needs one); returns (model in eval mode, info dict)."""
    payload = read_payload(path, kind)
    info = json.loads(payload["info"])
    try:
        if payload["kind"] == "direct":
            model = DirectClassifier()
            model.load_state_dict(payload["weights"])
        else:
            model = DNCIMM(MotionModels.from_dict(payload["imm"]), payload["variant"], payload["alpha"],
                           payload["beta"], payload["clip"], payload["feature_clip"])
            model.net.load_state_dict(payload["weights"])
            model.set_normalisation(payload["norm_mean"], payload["norm_std"])
    except (RuntimeError, ValueError, TypeError, KeyError) as exc:  # checked above: a safety net
        raise InputError(f"cannot be loaded ({str(exc).splitlines()[0]})", file=path,
                         expected=_EXPECTED) from None
    model.eval()
    info["file_sha256"] = file_sha256(path)
    return model, info
