"""DNC-IMM: the calibration network steering a standard IMM.

At every step t of a vehicle (after its first):

    g~_t       = clip((g_t - mean) / std, -5, 5)                 normalised features
    Delta_t, r_t = CalibrationNet(g~_t)
    Pi_t       = softmax_row(log Pi_base + beta Delta_t)          calibrated transition
    log L~_j   = log L_j + clip(alpha r'_j, -2, 2),  r' = r - mean(r)
    mu_t       = softmax(log (Pi_t^T mu_{t-1}) + log L~_t)        posterior
    y_t        = argmax_j mu_t                                    the intention

The variants of the ablation switch the corrections off: ``likelihood-only`` (Delta = 0),
``transition-only`` (r' = 0), ``no-neural`` (both 0: the base IMM).
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from .. import settings
from ..features import N_FEATURES
from ..imm import MotionModels, calibrate_transition, imm_init, imm_step
from .calibration import CalibrationNet, Normalised

VARIANTS = ("full", "likelihood-only", "transition-only", "no-neural")
VARIANT_NAMES = {"full": "DNC-IMM", "likelihood-only": "Likelihood-only", "transition-only": "Transition-only",
                 "no-neural": "No Neural IMM", "direct": "Direct classifier"}  # as the paper names them


@dataclass
class Calibration:
    """Per-step calibration of B vehicles: ``log_Pi [B,3,3] | [3,3]``, ``correction [B,3] | None``,
    and the raw signals ``delta [B,3,3]`` and ``r_centred [B,3]`` (zeros where switched off)."""

    log_Pi: Tensor
    correction: Tensor | None
    delta: Tensor
    r_centred: Tensor


class DNCIMM(Normalised):
    """Calibration network + calibrated IMM, for one variant.

    Buffers ``norm_mean`` / ``norm_std`` [186] hold the training split's feature
    statistics; ``models`` the IMM's motion models and base transition.
    """

    def __init__(self, models: MotionModels | None = None, variant: str = "full",
                 alpha: float = settings.ALPHA_LIKE, beta: float = settings.BETA_TRANS,
                 clip: float = settings.LIKELIHOOD_CLIP, feature_clip: float = settings.FEATURE_CLIP):
        super().__init__()
        if variant not in VARIANTS:
            raise ValueError(f"variant must be one of {VARIANTS}, not {variant!r}")
        self.variant = variant
        self.alpha, self.beta, self.clip, self.feature_clip = alpha, beta, clip, feature_clip
        self.net = CalibrationNet()
        self._init_normalisation(N_FEATURES)
        self.set_models(models or MotionModels.from_settings(dtype=torch.float32))

    # --- configuration ---------------------------------------------------------------
    def set_models(self, models: MotionModels) -> None:
        self.models = models
        self._models_cache: dict = {}

    def models_as(self, dtype: torch.dtype) -> MotionModels:
        if dtype not in self._models_cache:
            self._models_cache[dtype] = self.models.to(dtype=dtype)
        return self._models_cache[dtype]

    def posterior_models(self, dtype: torch.dtype) -> tuple[MotionModels, list[int] | None]:
        """The models that give the mode posterior, and the measured components they take
        (None: all four). When the longitudinal motion is shared by all modes (it is, by
        construction) its likelihood factor is common to the modes and cancels in the
        posterior: the lateral half [d, v_d, a_d] gives the same posterior at about half
        the cost of training (:meth:`MotionModels.longitudinal_shared`; the bank does the same)."""
        key = ("posterior", dtype)
        if key not in self._models_cache:
            full = self.models_as(dtype)
            self._models_cache[key] = (full.lateral(), list(full.LATERAL_OBS)) if full.longitudinal_shared() \
                else (full, None)
        return self._models_cache[key]

    @property
    def use_delta(self) -> bool:
        return self.variant in ("full", "transition-only")

    @property
    def use_r(self) -> bool:
        return self.variant in ("full", "likelihood-only")

    @property
    def neural(self) -> bool:
        return self.use_delta or self.use_r

    # --- the calibration branch ------------------------------------------------------------
    def calibration_from_signals(self, delta: Tensor, r: Tensor,
                                 log_pi_base: Tensor | None = None) -> Calibration:
        """Apply the variant's switches to raw head outputs delta [B,3,3], r [B,3]."""
        if log_pi_base is None:
            log_pi_base = self.models_as(delta.dtype).log_pi_base()
        if self.use_delta:
            log_Pi = calibrate_transition(log_pi_base, delta, self.beta)
        else:
            log_Pi = calibrate_transition(log_pi_base, None)
            delta = torch.zeros_like(delta)
        r_centred = r - r.mean(dim=-1, keepdim=True)
        if self.use_r:  # = likelihood_correction(r, alpha, clip), with r' computed once
            correction = torch.clamp(self.alpha * r_centred, -self.clip, self.clip)
        else:
            correction = None
            r_centred = torch.zeros_like(r_centred)
        return Calibration(log_Pi, correction, delta, r_centred)

    def calibrate(self, g_norm: Tensor) -> Calibration:
        """Calibration of B vehicles from normalised features g_norm [B, 186]."""
        if not self.neural:
            B = g_norm.shape[0]
            zeros = g_norm.new_zeros
            return self.calibration_from_signals(zeros(B, 3, 3), zeros(B, 3))
        delta, r = self.net(g_norm)
        return self.calibration_from_signals(delta, r)

    # --- the IMM, unrolled over a window ------------------------------------------------
    def unroll(self, z: Tensor, g: Tensor, targets: Tensor, path: bool = False):
        """Run the calibrated IMM over windows of B vehicles.

        z [B, T, 4] measurements, g [B, T, 186] raw features, targets [B, T, 3] lateral
        targets. The IMM starts at step 0 from z[:, 0] (with the entry probabilities, as a
        vehicle entering the simulation) and is calibrated at steps 1..T-1. Returns the
        posterior log-probabilities at the last step [B, 3] and the calibration signals
        Delta of all calibrated steps [B, T-1, 3, 3] (for the Delta penalty); with ``path``
        also the posterior log-probabilities of every calibrated step [B, T-1, 3].
        """
        B, T, _ = z.shape
        return self.unroll_normalised(z, self.normalise(g[:, 1:].reshape(B * (T - 1), -1)), targets, path)

    def unroll_normalised(self, z: Tensor, g_norm: Tensor, targets: Tensor, path: bool = False):
        """:meth:`unroll` from the normalised features of the calibrated steps,
        g_norm [B (T-1), 186] (step k of window b in row b (T-1) + k - 1): what training
        gathers and normalises in one pass (:meth:`WindowSet.normalised_inputs`)."""
        B, T, _ = z.shape
        models, obs = self.posterior_models(z.dtype)
        if obs is not None:
            z = z[..., obs]
        state = imm_init(z[:, 0], models.log_mu_initial(), models.P0_diag)
        cal = self.calibrate(g_norm)
        def per_step(t: Tensor | None) -> list:
            if t is None:
                return [None] * (T - 1)
            return list(t.reshape(B, T - 1, *t.shape[1:]).unbind(1))
        log_Pis = per_step(cal.log_Pi) if cal.log_Pi.dim() == 3 else [cal.log_Pi] * (T - 1)
        corrections = per_step(cal.correction)
        steps = []
        for k in range(1, T):
            res = imm_step(state, z[:, k], None, targets[:, k], models, log_Pis[k - 1],
                           corrections[k - 1], combine=False)  # only the posterior is read
            state = res.state
            if path:
                steps.append(state.log_mu)
        delta = cal.delta.reshape(B, T - 1, 3, 3)
        if path:
            return state.log_mu, delta, torch.stack(steps, dim=1)
        return state.log_mu, delta
