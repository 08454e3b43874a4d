"""The joint-state MLP baseline: one MLP over every ant's observation, tied to A."""

from __future__ import annotations

import torch
from rsl_rl.utils import unpad_trajectories
from tensordict import TensorDict

from nets.base import AntModel, mlp


class JointMLP(AntModel):
    """One MLP from the concatenated observations of all A ants to all actions (or the value).

    Hidden width A x width_per_ant, ``layers`` hidden layers (original: A x 128, 3 layers).
    Inactive ants' observations are zeroed, so they cannot leak into the output.

    Args:
        obs, obs_groups, obs_set, output_dim: as rsl-rl passes them.
        width_per_ant: Hidden width per ant.
        layers: Hidden layers.
        obs_normalization, bf16, distribution_cfg: as in HiveModel.
    """

    def __init__(self, obs: TensorDict, obs_groups: dict[str, list[str]], obs_set: str, output_dim: int,
                 width_per_ant: int = 128, layers: int = 3, obs_normalization: bool = False, bf16: bool = False,
                 distribution_cfg: dict | None = None) -> None:
        super().__init__(obs, obs_groups, obs_set, output_dim, obs_normalization, bf16, distribution_cfg)
        self.num_ants = obs["ants"].shape[1]
        W = self.num_ants * width_per_ant
        out = self.num_ants * self.distribution.input_dim if self.distribution is not None else 1
        self.net = mlp([self.num_ants * self.obs_dim] + [W] * layers + [out], last_plain=True)
        if self.distribution is not None:
            with torch.no_grad():
                self.net[-1].weight.mul_(0.01)
                self.net[-1].bias.zero_()

    def forward(self, obs: TensorDict, masks: torch.Tensor | None = None, hidden_state=None,
                stochastic_output: bool = False) -> torch.Tensor:
        """Actions (B, A * 3) or values (B, 1)."""
        if masks is not None:
            obs = unpad_trajectories(obs, masks)
        ants, mask = obs["ants"], obs["mask"].bool()
        if ants.shape[-2] != self.num_ants:
            raise ValueError(f"the joint MLP baseline was built for {self.num_ants} ants and cannot run with "
                             f"{ants.shape[-2]}; only the HIVE models change team size.")
        with self._autocast(ants):
            x = self._normalized(ants) * mask[..., None]
            out = self.net(x.flatten(-2))
        return self._finish(out, mask, stochastic_output)
