"""3D sine position embedding of raw keypoint coordinates (spec §6); no learnable parameters."""
from __future__ import annotations

import math

import torch
from torch import nn


class PositionEmbeddingCoordsSine(nn.Module):
    """Map (..., 3) coordinates to (..., d_model) sine features.

    ``n = d_model // 3 // 2 * 2`` features per axis; for axis a and j < n/2, with
    ``d_j = 10000**(2j/n)`` and ``u = (2*pi*scaling * c_a) / d_j``:
    ``pe[n*a + 2j] = sin(u)``, ``pe[n*a + 2j + 1] = cos(u)``; the last ``d_model - 3n`` entries are 0.
    Coordinates are used as given (no centring or normalisation), in the same units as the input.
    """

    def __init__(self, d_model: int, scaling: float = 1.0, temperature: float = 10000.0) -> None:
        super().__init__()
        self.d_model = d_model
        self.per_axis = d_model // 3 // 2 * 2
        self.scale = 2.0 * math.pi * scaling
        self.temperature = temperature

    def forward(self, xyz: torch.Tensor) -> torch.Tensor:
        """xyz (..., 3) float32 -> (..., d_model) float32."""
        n = self.per_axis
        idx = torch.arange(n, dtype=torch.float32, device=xyz.device)
        dim_t = self.temperature ** (2 * torch.div(idx, 2, rounding_mode="floor") / n)  # (n,)
        u = (xyz * self.scale)[..., None] / dim_t  # (..., 3, n); pairs (2j, 2j+1) share d_j
        pe = torch.stack([u[..., 0::2].sin(), u[..., 1::2].cos()], -1).flatten(-3)  # (..., 3n)
        pad = self.d_model - 3 * n
        if pad:
            pe = torch.cat([pe, pe.new_zeros(pe.shape[:-1] + (pad,))], -1)
        return pe
