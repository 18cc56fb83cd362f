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
"""
from __future__ import annotations

import copy
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import torch

from .. import settings
from ..features import N_BASE, RowFeatures, horizon_onehot
from ..imm import IMMState, imm_init, imm_step
from .dncimm import DNCIMM


@dataclass
class BankOutput:
    """Per vehicle (caller's order) and horizon: ``log_mu [N,H,3]`` posterior log-probabilities,
    ``delta [N,H,3,3]`` transition corrections, ``r_centred [N,H,3]`` centred likelihood scores."""

    keys: np.ndarray
    log_mu: np.ndarray
    delta: np.ndarray
    r_centred: np.ndarray

    @cached_property
    def probs(self) -> np.ndarray:
        """[N, H, 3] posterior probabilities (computed once: the hook's write-back and log
        both read them)."""
        return np.exp(self.log_mu)

    @property
    def intention(self) -> np.ndarray:
        """[N, H] argmax class per horizon (0 LK, 1 LCL, 2 LCR)."""
        return self.log_mu.argmax(axis=-1)


DROPPED_KEY = np.iinfo(np.int64).min  # the key of a state row dropped for being non-finite


class IntentionBank:
    """Stateful DNC-IMM for a changing set of vehicles, ``H`` horizons each."""

    def __init__(self, model: DNCIMM, horizons=settings.HORIZONS_S, dtype=torch.float32):
        self.model = model.eval()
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
        self.state: IMMState | None = None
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

    def __len__(self) -> int:
        return len(self.keys)

    def reset(self) -> None:
        self.keys = np.empty(0, np.int64)
        self.state = None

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

    @torch.inference_mode()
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
        np_dtype = np.float32 if self.dtype == torch.float32 else np.float64
        z = torch.from_numpy(np.repeat(feats.z[:, self._obs], H, axis=0).astype(np_dtype))  # vehicle-major rows
        targets = torch.from_numpy(np.repeat(feats.targets, H, axis=0).astype(np_dtype))
        if self.state is not None and np.array_equal(keys, self.keys):
            # The same vehicles in the same order as last step: no bookkeeping.
            cal = self._calibrate(torch.from_numpy(feats.base).to(self.dtype))
            res = imm_step(self.state, z, None, targets, self.models, cal.log_Pi, cal.correction,
                           combine=False)
            self.state = res.state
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
            prev = self.state.index(torch.from_numpy(hrows(order[pos_c[ci]])))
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
        self.state = state.index(torch.from_numpy(hrows(inverse)))
        self.keys = keys
        log_mu = self.state.log_mu.reshape(N, H, 3).numpy()
        self._drop_non_finite(log_mu)
        delta = torch.cat(parts_delta).reshape(N, H, 3, 3).numpy()[inverse]
        r_c = torch.cat(parts_r).reshape(N, H, 3).numpy()[inverse]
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
