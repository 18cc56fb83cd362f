"""Neural calibration branch: g_t -> (Delta_t, r_t).

    h_t     = MLP(g_t)                      g_t in R^186, h_t in R^64
    Delta_t = 3 tanh(FC_tr(h_t))            3 x 3 transition correction
    r_t     = 3 tanh(FC_like(h_t))          3 likelihood scores (centred later)

The heads start at zero, so an untrained network is the base IMM.
"""
from __future__ import annotations

import torch
from torch import Tensor, nn

from .. import settings
from ..features import N_FEATURES
from .products import linear

N_MODES = len(settings.MODES)
HEAD_SCALE = 3.0  # [-] bound of Delta and r (the paper's 3 tanh)


class Encoder(nn.Module):
    """Shared MLP: 186 -> ENCODER_HIDDEN -> HIDDEN with ReLU."""

    def __init__(self, n_in: int = N_FEATURES, hidden: int = settings.ENCODER_HIDDEN,
                 out: int = settings.HIDDEN):
        super().__init__()
        self.fc1 = nn.Linear(n_in, hidden)
        self.fc2 = nn.Linear(hidden, out)

    def forward(self, g: Tensor) -> Tensor:
        """g [..., 186] (normalised) -> h [..., 64]."""
        return self.second(linear(g, self.fc1))

    def second(self, pre1: Tensor) -> Tensor:
        """The rest of the encoder from the first layer's pre-activation (lets the bank
        compute the first layer once per vehicle for all horizons)."""
        return torch.relu(linear(torch.relu(pre1), self.fc2))


class CalibrationNet(nn.Module):
    """Encoder and two independent heads; ``forward(g) -> (Delta [...,3,3], r [...,3])``."""

    def __init__(self, n_in: int = N_FEATURES):
        super().__init__()
        self.encoder = Encoder(n_in)
        self.fc_tr = nn.Linear(settings.HIDDEN, N_MODES * N_MODES)
        self.fc_like = nn.Linear(settings.HIDDEN, N_MODES)
        for head in (self.fc_tr, self.fc_like):
            nn.init.zeros_(head.weight)
            nn.init.zeros_(head.bias)

    def heads(self, h: Tensor) -> tuple[Tensor, Tensor]:
        delta = HEAD_SCALE * torch.tanh(self.fc_tr(h)).unflatten(-1, (N_MODES, N_MODES))
        r = HEAD_SCALE * torch.tanh(self.fc_like(h))
        return delta, r

    def forward(self, g: Tensor) -> tuple[Tensor, Tensor]:
        """g [..., 186] normalised -> (Delta [..., 3, 3], r [..., 3])."""
        return self.from_first_layer(linear(g, self.encoder.fc1))

    def from_first_layer(self, pre1: Tensor) -> tuple[Tensor, Tensor]:
        """The forward pass from the first layer's pre-activation on (the bank computes that
        layer once per vehicle for all horizons, as base features @ W + per-horizon bias)."""
        return self.heads(self.encoder.second(pre1))


class Normalised(nn.Module):
    """Feature normalisation of a model: the training split's mean and std [186] as buffers
    (saved with the weights); ``normalise`` standardises and clips to +-feature_clip."""

    feature_clip: float = settings.FEATURE_CLIP

    def _init_normalisation(self, n_in: int = N_FEATURES) -> None:
        self.register_buffer("norm_mean", torch.zeros(n_in))
        self.register_buffer("norm_std", torch.ones(n_in))

    def set_normalisation(self, mean: Tensor, std: Tensor) -> None:
        self.norm_mean.copy_(mean)
        self.norm_std.copy_(torch.where(std > 1e-6, std, torch.ones_like(std)))

    def normalise(self, g: Tensor) -> Tensor:
        """g [..., 186] raw -> normalised and clipped."""
        g = (g - self.norm_mean.to(g.dtype)) / self.norm_std.to(g.dtype)
        return torch.clamp(g, -self.feature_clip, self.feature_clip)


class DirectClassifier(Normalised):
    """The baseline a user would otherwise pick: the same encoder, a softmax head."""

    def __init__(self, n_in: int = N_FEATURES):
        super().__init__()
        self.encoder = Encoder(n_in)
        self.fc_out = nn.Linear(settings.HIDDEN, N_MODES)
        self._init_normalisation(n_in)

    def forward(self, g: Tensor) -> Tensor:
        """g [..., 186] normalised -> class log-probabilities [..., 3]."""
        return torch.log_softmax(self.fc_out(self.encoder(g)), dim=-1)
