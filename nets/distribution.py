"""A Gaussian over every ant's action with one std per action dimension, shared by all ants.

rsl-rl's own GaussianDistribution keeps one std per entry of the flat (B, A * 3) action, which
ties a model to A. Here the std has shape (3,), so a model trained with 5 ants loads with 8,
and the ant mask takes inactive ants out of the log-probability, the entropy and the KL.
"""

from __future__ import annotations

import math

import torch
import torch.nn as nn
from rsl_rl.modules.distribution import Distribution

_LOG_SQRT_2PI = 0.5 * math.log(2 * math.pi)
MIN_STD = 1e-3
"""The std's default lower clamp (keeps the log-probability finite)."""


class AntGaussian(Distribution):
    """Diagonal Gaussian per ant; the team's log-probability is the sum over active ants.

    Args:
        output_dim: Action dimensions per ant (3: forward, strafe, turn).
        init_std: Initial standard deviation of every dimension.
        min_std: Lower clamp of the std (keeps the log-probability finite).
        max_std: Upper clamp of the std, or None. The world clips actions to [-1, 1], so a std
            far above 1 only makes them bang-bang, and with an entropy bonus nothing else stops
            it growing.
    """

    def __init__(self, output_dim: int, init_std: float = 1.0, min_std: float = MIN_STD,
                 max_std: float | None = None) -> None:
        super().__init__(output_dim)
        if not init_std > min_std > 0 or (max_std is not None and not max_std >= init_std):
            raise ValueError(f"AntGaussian needs max_std >= init_std > min_std > 0; got init_std={init_std}, "
                             f"min_std={min_std}, max_std={max_std}.")
        self.log_std = nn.Parameter(torch.full((output_dim,), math.log(init_std)))
        self.min_log_std = math.log(min_std)
        self.max_log_std = math.log(max_std) if max_std is not None else None
        self._mean = self._std = self._mask = None

    def clamped_std(self) -> torch.Tensor:
        """The std every ant acts with, log_std clamped to [min_std, max_std]. Shape: (3,)."""
        return self.log_std.clamp(self.min_log_std, self.max_log_std).exp()

    def update(self, mean: torch.Tensor, mask: torch.Tensor | None = None) -> None:
        """Set the distribution for one batch.

        Args:
            mean: Action means. Shape: (..., A * act_dim).
            mask: Active ants. Shape: (..., A) bool or float; None means all active.
        """
        mean = mean.float()
        *lead, n = mean.shape
        self._mean = mean.view(*lead, n // self.output_dim, self.output_dim)  # (..., A, 3)
        self._std = self.clamped_std()
        self._mask = (torch.ones(self._mean.shape[:-1], device=mean.device) if mask is None
                      else mask.to(mean.dtype))  # (..., A)

    def sample(self) -> torch.Tensor:
        """Shape: (..., A * act_dim)."""
        x = self._mean + self._std * torch.randn_like(self._mean)
        return x.flatten(-2)

    def deterministic_output(self, mlp_output: torch.Tensor) -> torch.Tensor:
        return mlp_output

    def as_deterministic_output_module(self) -> nn.Module:
        return nn.Identity()

    @property
    def input_dim(self) -> int:
        return self.output_dim

    @property
    def mean(self) -> torch.Tensor:
        return self._mean.flatten(-2)

    @property
    def std(self) -> torch.Tensor:
        return self._std.expand_as(self._mean).flatten(-2)

    @property
    def entropy(self) -> torch.Tensor:
        """Entropy of the active ants' joint action. Shape: (...)."""
        per_ant = (0.5 + _LOG_SQRT_2PI + self._std.log()).sum()
        return per_ant * self._mask.sum(-1)

    @property
    def params(self) -> tuple[torch.Tensor, ...]:
        """(mean (..., A*3), std (..., A*3), mask (..., A) float): enough to rebuild it for the KL."""
        return self.mean, self.std, self._mask

    def log_prob(self, outputs: torch.Tensor) -> torch.Tensor:
        """Log-density of flat actions, summed over dimensions and active ants. Shape: (...)."""
        x = outputs.float().view_as(self._mean)
        z = (x - self._mean) / self._std
        per_ant = (-0.5 * z * z - self._std.log() - _LOG_SQRT_2PI).sum(-1)  # (..., A)
        return (per_ant * self._mask).sum(-1)

    def kl_divergence(self, old_params: tuple[torch.Tensor, ...], new_params: tuple[torch.Tensor, ...]) -> torch.Tensor:
        """KL(old || new) summed over dimensions and the active ants (old mask). Shape: (...)."""
        mu0, s0, mask = old_params
        mu1, s1, _ = new_params
        kl = torch.log(s1 / s0) + (s0 * s0 + (mu0 - mu1) ** 2) / (2 * s1 * s1) - 0.5  # (..., A*3)
        kl = kl.view(*mask.shape, -1).sum(-1)  # (..., A)
        return (kl * mask).sum(-1)
