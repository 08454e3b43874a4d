"""What every model here shares: the interface rsl-rl's PPO calls on an actor or a critic.

rsl-rl (>= 5) constructs a model as ``cls(obs, obs_groups, obs_set, output_dim, **cfg)`` and
then calls ``forward(obs, masks, hidden_state, stochastic_output)``, the ``output_*``
properties, ``get_output_log_prob``, ``get_kl_divergence``, ``reset``, ``get_hidden_state``,
``detach_hidden_state`` and ``update_normalization``. Observations are the TensorDict of
``sim.env.HiveEnv``: "ants" (B, A, D) and "mask" (B, A) bool.
"""

from __future__ import annotations

import contextlib

import torch
import torch.nn as nn
from rsl_rl.modules import EmpiricalNormalization
from rsl_rl.utils import resolve_class
from tensordict import TensorDict

OBS_KEYS = ("ants", "mask")


def mlp(sizes: list[int], last_plain: bool = False, negative_slope: float = 0.0) -> nn.Sequential:
    """Linear layers, each followed by LayerNorm + ReLU (the original's block); the last
    one bare if ``last_plain``; LeakyReLU(``negative_slope``) instead of ReLU if it is > 0
    (same module indices, so state dicts match)."""
    layers: list[nn.Module] = []
    for i, (n_in, n_out) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(nn.Linear(n_in, n_out))
        if not (last_plain and i == len(sizes) - 2):
            layers += [nn.LayerNorm(n_out), nn.LeakyReLU(negative_slope) if negative_slope > 0 else nn.ReLU()]
    return nn.Sequential(*layers)


class AntModel(nn.Module):
    """Base of the actor and critic models: obs checks, normalisation, the distribution."""

    is_recurrent: bool = False

    def __init__(self, obs: TensorDict, obs_groups: dict[str, list[str]], obs_set: str, output_dim: int,
                 obs_normalization: bool, bf16: bool, distribution_cfg: dict | None) -> None:
        super().__init__()
        groups = list(obs_groups[obs_set])
        if sorted(groups) != sorted(OBS_KEYS):
            raise ValueError(f"obs_groups[{obs_set!r}] = {groups}; these models read exactly {list(OBS_KEYS)}.")
        ants = obs["ants"]
        if ants.dim() != 3:
            raise ValueError(f"obs['ants'] has shape {tuple(ants.shape)}; expected (num_envs, ants, features).")
        self.obs_dim = ants.shape[-1]
        self.bf16 = bf16
        self.obs_normalization = obs_normalization
        self.obs_normalizer = EmpiricalNormalization(self.obs_dim) if obs_normalization else nn.Identity()
        self.distribution = None
        if distribution_cfg is not None:
            num_ants = ants.shape[1]
            if output_dim % num_ants:
                raise ValueError(f"output_dim {output_dim} is not a multiple of the {num_ants} ants.")
            self.act_dim = output_dim // num_ants
            dist_class, dist_cfg = resolve_class(distribution_cfg)
            self.distribution = dist_class(self.act_dim, **dist_cfg)
        elif output_dim != 1:
            raise ValueError(f"a critic has output_dim 1 (the value); got {output_dim}.")

    def _autocast(self, x: torch.Tensor):
        if not self.bf16:
            return contextlib.nullcontext()
        return torch.autocast(device_type=x.device.type, dtype=torch.bfloat16)

    def _normalized(self, ants: torch.Tensor) -> torch.Tensor:
        return self.obs_normalizer(ants) if self.obs_normalization else ants

    def _finish(self, out: torch.Tensor, mask: torch.Tensor, stochastic_output: bool) -> torch.Tensor:
        """Actor: out is the distribution's flat input (..., A * input_dim: the Gaussian's mean,
        the categoricals' logits), the output an action (..., A * act_dim), sampled or the
        distribution's deterministic one; critic: the value (..., 1)."""
        out = out.float()
        if self.distribution is None:
            return out
        if stochastic_output:
            self.distribution.update(out, mask)
            return self.distribution.sample()
        return self.distribution.deterministic_output(out)

    # --- rsl-rl's model interface -------------------------------------------------------
    @property
    def output_mean(self) -> torch.Tensor:
        return self.distribution.mean

    @property
    def output_std(self) -> torch.Tensor:
        return self.distribution.std

    @property
    def output_entropy(self) -> torch.Tensor:
        return self.distribution.entropy

    @property
    def output_distribution_params(self) -> tuple[torch.Tensor, ...]:
        return self.distribution.params

    def get_output_log_prob(self, outputs: torch.Tensor) -> torch.Tensor:
        return self.distribution.log_prob(outputs)

    def get_kl_divergence(self, old_params, new_params) -> torch.Tensor:
        return self.distribution.kl_divergence(old_params, new_params)

    def reset(self, dones: torch.Tensor | None = None, hidden_state=None) -> None:
        pass

    def get_hidden_state(self):
        return None

    def detach_hidden_state(self, dones: torch.Tensor | None = None) -> None:
        pass

    def update_normalization(self, obs: TensorDict) -> None:
        """Update the per-ant feature statistics from the active ants of a batch."""
        if self.obs_normalization:
            ants, mask = obs["ants"], obs["mask"]
            self.obs_normalizer.update(ants[mask.bool()])  # (N active, D)
