"""The bank: one calibrated IMM per live vehicle and per horizon (1, 2, 3 s).

The horizon indicator is an input of the network, and a live simulation does not know
when a vehicle will cross, so every vehicle carries one IMM state per horizon and the
bank reports all three posteriors. Vehicles come and go: an entering vehicle gets a
fresh state (the entry probabilities, no calibration on its first frame), a leaving
one is dropped. Offline evaluation drives the same bank with a recording's tracks.
A vehicle whose state turns non-finite (a NaN fed in) reports NaN for that step and is
dropped, so that it starts afresh the next (:meth:`IntentionBank._drop_non_finite`); the
rows never mix, so the others do not notice.

Cost: the first encoder layer is computed once per vehicle for all horizons (only the
one-hot horizon columns differ), and every IMM of every horizon runs in one batched
:func:`~sumo_dncimm.imm.imm_step`.

Two backends compute the same step. ``"compiled"`` (the default): the network's three
matrix products in torch (:mod:`.products`: MKL's mm or oneDNN's linear, the same bits)
and everything else, calibration and IMM cycle of every row
included, in numba kernels (:mod:`.compiled`), with the IMM state in float64; a handful
of calls per step instead of some hundred small torch operations. ``"torch"``: the
differentiable torch path that training uses (:func:`~sumo_dncimm.imm.imm_step`). Choose
with ``backend=`` or the environment variable ``SUMO_DNCIMM_BANK=torch|compiled``; the
tests hold the two equal (float64, posteriors within 1e-6 over long runs).
"""
from __future__ import annotations

import copy
import os
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import torch
from numba import njit

from .. import settings
from ..features import N_BASE, RowFeatures, horizon_onehot
from ..imm import IMMState, imm_init, imm_step
from . import compiled as _kernels
from .calibration import HEAD_SCALE
from .dncimm import DNCIMM
from .products import ONEDNN_MIN_VEHICLES, LinearProduct


@dataclass
class BankOutput:
    """Per vehicle (caller's order) and horizon: ``log_mu [N,H,3]`` posterior log-probabilities,
    ``delta [N,H,3,3]`` transition corrections, ``r_centred [N,H,3]`` centred likelihood scores."""

    keys: np.ndarray
    log_mu: np.ndarray
    delta: np.ndarray
    r_centred: np.ndarray
    declared: np.ndarray | None = None  # [N, H] the decision rule's class, where one runs

    @cached_property
    def probs(self) -> np.ndarray:
        """[N, H, 3] posterior probabilities (computed once: the hook's write-back and log
        both read them)."""
        return np.exp(self.log_mu)

    @property
    def intention(self) -> np.ndarray:
        """[N, H] class per horizon (0 LK, 1 LCL, 2 LCR): the decision rule's
        (:mod:`~sumo_dncimm.model.decision`) where the online predictor ran it, else the
        argmax of the posterior."""
        return self.declared if self.declared is not None else self.log_mu.argmax(axis=-1)


DROPPED_KEY = np.iinfo(np.int64).min  # the key of a state row dropped for being non-finite
BACKENDS = ("compiled", "torch")
BACKEND_ENV = "SUMO_DNCIMM_BANK"  # environment variable choosing the default backend


def default_backend() -> str:
    """``$SUMO_DNCIMM_BANK`` where set (one of BACKENDS), else ``"compiled"``."""
    b = os.environ.get(BACKEND_ENV, "").strip().lower() or "compiled"
    if b not in BACKENDS:
        raise ValueError(f"{BACKEND_ENV}={b!r}: expected one of {', '.join(BACKENDS)}")
    return b


class IntentionBank:
    """Stateful DNC-IMM for a changing set of vehicles, ``H`` horizons each."""

    def __init__(self, model: DNCIMM, horizons=settings.HORIZONS_S, dtype=torch.float32,
                 backend: str | None = None):
        self.model = model.eval()
        self.backend = default_backend() if backend is None else backend
        if self.backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, not {self.backend!r}")
        self.horizons = tuple(horizons)
        self.H = len(self.horizons)
        self.dtype = dtype
        full = model.models_as(dtype)
        # Only the mode posterior is wanted here: when the longitudinal model is shared by
        # all modes (it is, by construction) the lateral half gives the same posterior at
        # about half the cost (tested against the six-state filter).
        self.reduced = full.longitudinal_shared()
        self.models = full.lateral() if self.reduced else full
        self._obs = list(full.LATERAL_OBS) if self.reduced else [0, 1, 2, 3]
        self.keys = np.empty(0, np.int64)  # internal order of the state rows (vehicle-major)
        self._state: IMMState | None = None  # the torch backend's
        hidx = [settings.HORIZONS_S.index(h) for h in self.horizons]
        onehot = torch.from_numpy(horizon_onehot(np.array(hidx)))
        # The network in the bank's dtype (the model's own when they agree).
        self._net = model.net if next(model.net.parameters()).dtype == dtype else \
            copy.deepcopy(model.net).to(dtype)
        with torch.inference_mode():
            mean, std = model.norm_mean, model.norm_std
            # The horizon columns of the normalised input, one row per horizon.
            hnorm = torch.clamp((onehot - mean[N_BASE:]) / std[N_BASE:], -model.feature_clip,
                                model.feature_clip)
            # The first layer is linear: fc1([g_base | onehot]) = g_base @ W_base + (onehot @ W_h + b),
            # the base part once per vehicle, the rest once per horizon.
            fc1 = model.net.encoder.fc1
            self._w_base = fc1.weight[:, :N_BASE].T.contiguous().to(dtype)  # [183, hidden]
            self._pre_h = (hnorm @ fc1.weight[:, N_BASE:].T + fc1.bias).to(dtype)  # [H, hidden]
            self._mean = mean[:N_BASE].to(dtype)
            self._inv_std = (1.0 / std[:N_BASE]).to(dtype)
            self._log_pi_base = self.models.log_pi_base()
        if self.backend == "compiled":
            self._init_compiled(model, full)

    def _init_compiled(self, model: DNCIMM, full) -> None:
        """numpy copies of the network (in the bank's dtype) and of the models (float64)."""
        np_dtype = np.float32 if self.dtype == torch.float32 else np.float64
        m64 = model.models_as(torch.float64)
        m64 = m64.lateral() if self.reduced else m64
        a = lambda t, dt=np.float64: np.ascontiguousarray(t.detach().cpu().numpy().astype(dt))  # noqa: E731
        net = model.net
        with torch.inference_mode():
            self._c = dict(
                mean=a(self._mean, np_dtype), inv_std=a(self._inv_std, np_dtype),
                w_base=a(self._w_base, np_dtype), pre_h=a(self._pre_h, np_dtype),
                w2t=a(net.encoder.fc2.weight.T, np_dtype), b2=a(net.encoder.fc2.bias, np_dtype),
                wht=a(torch.cat([net.fc_tr.weight, net.fc_like.weight]).T, np_dtype),
                bh=a(torch.cat([net.fc_tr.bias, net.fc_like.bias])),
                F=a(m64.F), Q=a(m64.Q), g=a(m64.g), R=a(m64.R), log_pi_base=a(m64.log_pi_base()),
                log_mu0=a(m64.log_mu_initial()), P0=a(m64.P0_diag),
            )
        # oneDNN for all three products from ONEDNN_MIN_VEHICLES on (the first layer has a
        # row per vehicle, the others one per vehicle and horizon): one library per step
        rows = {"w_base": ONEDNN_MIN_VEHICLES, "w2t": ONEDNN_MIN_VEHICLES * self.H, "wht": ONEDNN_MIN_VEHICLES * self.H}
        self._products = {k: LinearProduct(self._c[k], r) for k, r in rows.items()}
        self._obs_idx = np.asarray(self._obs, np.int64)
        c, m = self._c, model
        # the kernels' constant arguments, once (per step they are only passed on)
        self._cal_args = (c["bh"], bool(m.neural), bool(m.use_delta), bool(m.use_r), float(HEAD_SCALE),
                          float(m.beta), float(m.alpha), float(m.clip), c["log_pi_base"])
        self._model_args = (self.H, c["F"], c["Q"], c["g"], c["R"], c["log_mu0"], c["P0"])
        self._norm_args = (c["mean"], c["inv_std"], np_dtype(m.feature_clip))
        self._np_dtype = np_dtype
        M, n = self._c["F"].shape[:2]
        self._cx, self._cP, self._clm = np.empty((0, M, n)), np.empty((0, M, n, n)), np.empty((0, M))
        self._src_same = np.empty(0, np.int64)

    def __len__(self) -> int:
        return len(self.keys)

    @property
    def state(self) -> IMMState | None:
        """The IMM state of every row (vehicle-major), None before the first vehicle. The
        compiled backend's is float64 (the lateral half where the bank runs that), as
        tensors sharing the arrays' memory."""
        if self.backend == "torch":
            return self._state
        if not len(self._clm):
            return None
        return IMMState(torch.from_numpy(self._cx), torch.from_numpy(self._cP), torch.from_numpy(self._clm))

    def reset(self) -> None:
        self.keys = np.empty(0, np.int64)
        self._state = None
        if self.backend == "compiled":
            self._cx, self._cP, self._clm = self._cx[:0], self._cP[:0], self._clm[:0]

    def _calibrate(self, base: torch.Tensor):
        """Raw base features [n, 183] -> Calibration for n*H rows (vehicle-major)."""
        m = self.model
        n = base.shape[0]
        if not m.neural:
            z = base.new_zeros
            return m.calibration_from_signals(z(n * self.H, 3, 3), z(n * self.H, 3),
                                              self._log_pi_base)
        g = torch.clamp((base - self._mean) * self._inv_std, -m.feature_clip, m.feature_clip)
        pre = (g @ self._w_base).unsqueeze(1) + self._pre_h  # [n, H, hidden]
        delta, r = self._net.from_first_layer(pre.reshape(n * self.H, -1))
        return m.calibration_from_signals(delta, r, self._log_pi_base)

    def step(self, keys: np.ndarray, feats: RowFeatures) -> BankOutput:
        """Advance every present vehicle by one frame.

        keys [N] vehicle keys of this frame (unique); feats their features (rows aligned
        with keys). Vehicles not in ``keys`` are dropped; new keys start fresh.
        """
        keys = np.asarray(keys, np.int64)
        N, H = len(keys), self.H
        if N == 0:
            self.reset()
            e = np.empty
            return BankOutput(keys, e((0, H, 3)), e((0, H, 3, 3)), e((0, H, 3)))
        if self.backend == "compiled":  # no autograd there (tensors from numpy): no inference mode to enter
            return self._step_compiled(keys, feats)
        return self._step_torch(keys, feats)

    @torch.inference_mode()
    def _step_torch(self, keys: np.ndarray, feats: RowFeatures) -> BankOutput:
        N, H = len(keys), self.H
        np_dtype = np.float32 if self.dtype == torch.float32 else np.float64
        z = torch.from_numpy(np.repeat(feats.z[:, self._obs], H, axis=0).astype(np_dtype))  # vehicle-major rows
        targets = torch.from_numpy(np.repeat(feats.targets, H, axis=0).astype(np_dtype))
        if self._state is not None and np.array_equal(keys, self.keys):
            # The same vehicles in the same order as last step: no bookkeeping.
            cal = self._calibrate(torch.from_numpy(feats.base).to(self.dtype))
            res = imm_step(self._state, z, None, targets, self.models, cal.log_Pi, cal.correction,
                           combine=False)
            self._state = res.state
            log_mu = res.log_mu.reshape(N, H, 3).numpy()
            self._drop_non_finite(log_mu)
            return BankOutput(keys, log_mu, cal.delta.reshape(N, H, 3, 3).numpy(),
                              cal.r_centred.reshape(N, H, 3).numpy())
        # Which vehicles continue, and where their rows are in the current state.
        order = np.argsort(self.keys)
        sorted_keys = self.keys[order]
        pos_c = np.minimum(np.searchsorted(sorted_keys, keys), max(len(sorted_keys) - 1, 0))
        cont = sorted_keys[pos_c] == keys if len(sorted_keys) else np.zeros(N, bool)
        ci, ei = np.flatnonzero(cont), np.flatnonzero(~cont)
        hrows = lambda v: (v[:, None] * H + np.arange(H)[None, :]).ravel()  # noqa: E731
        parts_state, parts_delta, parts_r = [], [], []
        if len(ci):
            prev = self._state.index(torch.from_numpy(hrows(order[pos_c[ci]])))
            cal = self._calibrate(torch.from_numpy(feats.base[ci]).to(self.dtype))
            crows = torch.from_numpy(hrows(ci))
            res = imm_step(prev, z[crows], None, targets[crows], self.models, cal.log_Pi,
                           cal.correction, combine=False)
            parts_state.append(res.state)
            parts_delta.append(cal.delta)
            parts_r.append(cal.r_centred)
        if len(ei):
            init = imm_init(z[torch.from_numpy(hrows(ei))], self.models.log_mu_initial(), self.models.P0_diag)
            parts_state.append(init)
            parts_delta.append(z.new_zeros(len(ei) * H, 3, 3))
            parts_r.append(z.new_zeros(len(ei) * H, 3))
        state = parts_state[0] if len(parts_state) == 1 else IMMState.cat(parts_state)
        # Back into the caller's order, so that the next step with the same vehicles
        # takes the fast path.
        internal = np.r_[ci, ei]
        inverse = np.empty(N, np.int64)
        inverse[internal] = np.arange(N)
        self._state = state.index(torch.from_numpy(hrows(inverse)))
        self.keys = keys
        log_mu = self._state.log_mu.reshape(N, H, 3).numpy()
        self._drop_non_finite(log_mu)
        delta = torch.cat(parts_delta).reshape(N, H, 3, 3).numpy()[inverse]
        r_c = torch.cat(parts_r).reshape(N, H, 3).numpy()[inverse]
        return BankOutput(keys, log_mu, delta, r_c)

    def _step_compiled(self, keys: np.ndarray, feats: RowFeatures) -> BankOutput:
        """:meth:`step` through the compiled kernels (:mod:`.compiled`)."""
        N, H, c = len(keys), self.H, self._c
        if len(self._clm) and same_keys(keys, self.keys):
            if len(self._src_same) != N * H:
                self._src_same = np.arange(N * H, dtype=np.int64)
            src = self._src_same
        else:  # which vehicles continue, and their rows in the current state
            order = np.argsort(self.keys)
            sorted_keys = self.keys[order]
            src_v = np.full(N, -1, np.int64)
            if len(sorted_keys):
                pos = np.minimum(np.searchsorted(sorted_keys, keys), len(sorted_keys) - 1)
                cont = sorted_keys[pos] == keys
                src_v[cont] = order[pos[cont]]
            src = np.where(src_v[:, None] >= 0, src_v[:, None] * H + np.arange(H), -1).ravel()
        if self.model.neural:
            # the products in torch (mm or oneDNN, the same bits): its threads are the ones
            # the predictor sets (numpy's BLAS starts its own, which spin against other
            # processes on a shared machine)
            p = self._products
            g = _kernels.normalise(np.ascontiguousarray(feats.base, self._np_dtype), *self._norm_args)
            h1 = _kernels.expand_relu(p["w_base"](g), c["pre_h"])
            h2 = _kernels.bias_relu(p["w2t"](h1), c["b2"])
            heads = p["wht"](h2)
        else:
            heads = np.zeros((N * H, 12), self._np_dtype)
        x, P, lm, delta, r_c, finite = _kernels.bank_step(
            src, self._cx, self._cP, self._clm, heads, *self._cal_args,
            np.ascontiguousarray(feats.z, np.float64), self._obs_idx, np.ascontiguousarray(feats.targets, np.float64),
            *self._model_args)
        self._cx, self._cP, self._clm = x, P, lm
        self.keys = keys
        if self._np_dtype == np.float32:  # the outputs in the bank's dtype, in one call
            log_mu, delta, r_c = _outputs32(lm, delta, r_c, N, H)
        else:
            log_mu, delta, r_c = lm.reshape(N, H, 3), delta.reshape(N, H, 3, 3), r_c.reshape(N, H, 3)
        if not finite:
            self._drop_non_finite(log_mu)
        return BankOutput(keys, log_mu, delta, r_c)

    def _drop_non_finite(self, log_mu: np.ndarray) -> None:
        """Vehicles with a non-finite posterior ``log_mu [N, H, 3]`` in any horizon get the
        key DROPPED_KEY: the next step does not find them and starts them afresh. (A
        non-finite input or estimate makes the posterior non-finite in the same step: the
        likelihood is computed from the estimate.)"""
        if np.isfinite(log_mu).all():
            return
        bad = ~np.isfinite(log_mu).all(axis=(1, 2))
        self.keys = self.keys.copy()
        self.keys[bad] = DROPPED_KEY


@njit(cache=True)
def same_keys(a, b):
    """``np.array_equal`` of two int64 key arrays, without its Python-level overhead."""
    if a.shape[0] != b.shape[0]:
        return False
    for i in range(a.shape[0]):
        if a[i] != b[i]:
            return False
    return True


@njit(cache=True)
def _outputs32(log_mu, delta, r_c, N, H):
    """The bank's float64 outputs (rows vehicle-major) as float32 ``[N,H,3]``,
    ``[N,H,3,3]``, ``[N,H,3]`` (each value rounded as ``astype`` rounds it)."""
    return (log_mu.reshape(N, H, 3).astype(np.float32), delta.reshape(N, H, 3, 3).astype(np.float32),
            r_c.reshape(N, H, 3).astype(np.float32))
