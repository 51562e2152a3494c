"""The G&CNet (SPEC section 3): raw state in, normalized rotor commands u in [0, 1]^4 out.

The input normalization (mean/std of the TRAINING split) is part of the module as buffers, so
the same object trains, checkpoints and exports with its statistics inside the graph: a caller
never has to know them.
"""
from __future__ import annotations

import torch
from torch import nn

HIDDEN = (120, 120, 120)
N_OUTPUTS = 4
# a state component that never varies in the training data keeps a unit scale instead of 1/0
MIN_STD = 1e-8


class GcNet(nn.Module):
    """(B, n_inputs) raw state [SPEC units] -> (B, 4) commands in [0, 1].

    Layers: normalize -> 3 x (Linear 120, ReLU) -> Linear 4 -> sigmoid.
    """

    def __init__(self, n_inputs: int, hidden: tuple[int, ...] = HIDDEN):
        super().__init__()
        if n_inputs < 1:
            raise ValueError(f"n_inputs must be positive, got {n_inputs}")
        self.n_inputs = n_inputs
        self.register_buffer("in_mean", torch.zeros(n_inputs))
        self.register_buffer("in_std", torch.ones(n_inputs))
        layers: list[nn.Module] = []
        width = n_inputs
        for h in hidden:
            layers += [nn.Linear(width, h), nn.ReLU()]
            width = h
        layers.append(nn.Linear(width, N_OUTPUTS))
        self.mlp = nn.Sequential(*layers)

    def set_normalization(self, mean, std) -> None:
        """Store input statistics ((n_inputs,) each, SPEC units); tiny std values become 1."""
        mean_t = torch.as_tensor(mean, dtype=torch.float32).reshape(self.n_inputs)
        std_t = torch.as_tensor(std, dtype=torch.float32).reshape(self.n_inputs)
        if not (torch.all(torch.isfinite(mean_t)) and torch.all(torch.isfinite(std_t))):
            raise ValueError("normalization statistics must be finite")
        std_t = torch.where(std_t > MIN_STD, std_t, torch.ones_like(std_t))
        self.in_mean.copy_(mean_t)
        self.in_std.copy_(std_t)

    def forward_normalized(self, z: torch.Tensor) -> torch.Tensor:
        """(B, n_inputs) already normalized inputs -> (B, 4) commands (training fast path)."""
        return torch.sigmoid(self.mlp(z))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, n_inputs) raw state -> (B, 4) commands in [0, 1]."""
        return self.forward_normalized((x - self.in_mean) / self.in_std)
