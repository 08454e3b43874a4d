"""The HIVE models: shared ant encoder, pooling into one command, per-ant action heads.

    message_i = enc(o_i)                              (B, A, W)  one MLP shared by every ant
    p         = pool(messages, mask)                  (B, W)     attention with a learned query
    c         = refine(p)                             (B, W)     the command ("hive mind")
    [recurrent: c_t = LSTM(refine(p_t), state_{t-1}); ants act on c_{t-1}]
    a_i       = head(o_i, c)                          (B, A, 3)  one head shared by every ant

The critic is the same encoder / pooling / refine stack with its own weights, ending in one
value per world. Nothing depends on A, so a model trained with 5 ants runs with 8.
"""

from __future__ import annotations

import torch
import torch.nn as nn
from rsl_rl.utils import unpad_trajectories
from tensordict import TensorDict

from nets.base import AntModel, mlp
from nets.pooling import NoPool, make_pooling


class HiveModel(AntModel):
    """HIVE actor (with a distribution config) or critic (without), optionally recurrent.

    Args:
        obs: An observation batch, to read D from.
        obs_groups, obs_set: rsl-rl's observation routing; the set must be ["ants", "mask"].
        output_dim: A * 3 for the actor, 1 for the critic.
        width: W, message and command width (original: 128).
        heads: Attention heads (original: 8).
        pooling: attention, mean, max or none (no communication: each ant uses its own message).
        recurrent: Add a one-layer LSTM after pooling (the recurrent HIVE).
        obs_normalization: Normalise per-ant features with running statistics.
        bf16: Run the layers under bfloat16 autocast (outputs stay fp32).
        distribution_cfg: rsl-rl distribution config; given for the actor only.
        plain_command: End refine with a bare Linear (`nets.config.ModelConfig.plain_command`).
        command_negative_slope: LeakyReLU slope of refine's activations, 0 for ReLU
            (`nets.config.ModelConfig.command_negative_slope`).
    """

    def __init__(self, obs: TensorDict, obs_groups: dict[str, list[str]], obs_set: str, output_dim: int,
                 width: int = 128, heads: int = 8, pooling: str = "attention", recurrent: bool = False,
                 obs_normalization: bool = False, bf16: bool = False, distribution_cfg: dict | None = None,
                 plain_command: bool = False, command_negative_slope: float = 0.0) -> None:
        super().__init__(obs, obs_groups, obs_set, output_dim, obs_normalization, bf16, distribution_cfg)
        D, W = self.obs_dim, width
        self.is_actor = self.distribution is not None
        if pooling == "none":
            if recurrent:
                raise ValueError("pooling 'none' has no team command to feed an LSTM; use the non-recurrent model.")
            if not self.is_actor:  # a value is one number per world: a no-communication actor's critic pools by mean
                pooling = "mean"
        self.pooling_name = pooling
        self.is_recurrent = recurrent
        self.encoder = mlp([D, W, W])
        self.pool = make_pooling(pooling, W, heads)
        self.refine = mlp([W, W, W], last_plain=plain_command, negative_slope=command_negative_slope)
        self._last_act = max(i for i, m in enumerate(self.refine) if isinstance(m, (nn.ReLU, nn.LeakyReLU)))
        """Index in refine of the last activation on the command's path (the command itself unless plain)."""
        if recurrent:
            self.lstm = nn.LSTM(W, W)
            self.hidden_state: tuple[torch.Tensor, torch.Tensor] | None = None
        if self.is_actor:
            # head(o_i, c) = MLP([o_i, c]); its first layer is split so the command's part runs once per world
            self.head_obs = nn.Linear(D, W)
            self.head_cmd = nn.Linear(W, W, bias=False)
            self.head_rest = nn.Sequential(nn.LayerNorm(W), nn.ReLU(), nn.Linear(W, self.distribution.input_dim))
            self.distribution.init_mlp_weights(self.head_rest)
            with torch.no_grad():  # start near zero-mean actions
                self.head_rest[-1].weight.mul_(0.01)
                self.head_rest[-1].bias.zero_()
        else:
            self.value = nn.Linear(W, 1)
        self.last_attention: torch.Tensor | None = None
        """Rollout mode: the weight each ant's message got in the last pooling, (B, A)."""
        self.last_command: torch.Tensor | None = None
        """Rollout mode: the command the ants acted on, (B, W) ((B, A, W) with no pooling)."""
        self.last_command_act: torch.Tensor | None = None
        """Rollout mode: the output of refine's last activation, (B, W) ((B, A, W) with no pooling)."""
        self.last_command_part: torch.Tensor | None = None
        """Rollout mode, actor: head_cmd(command), the command's part of the ants' heads, (B, 1, W) ((B, A, W) with no pooling)."""
        self.last_obs_part: torch.Tensor | None = None
        """Rollout mode, actor: head_obs(obs), each ant's own observation's part of its head, (B, A, W)."""

    def forward(self, obs: TensorDict, masks: torch.Tensor | None = None, hidden_state=None,
                stochastic_output: bool = False) -> torch.Tensor:
        """Actions (..., A * 3) (actor) or values (..., 1) (critic).

        Rollout mode: obs batch (B,). Update mode (masks given): padded trajectories
        (T, N) when recurrent, else flat; outputs are unpadded to (T, B_batch, ...).
        """
        batch_mode = masks is not None
        if batch_mode and not self.is_recurrent:
            obs = unpad_trajectories(obs, masks)
        ants, mask = obs["ants"], obs["mask"].bool()
        with self._autocast(ants):
            x = self._normalized(ants)
            msgs = self.encoder(x)  # (..., A, W)
            pooled, weights = self.pool(msgs, mask)  # (..., W), or (..., A, W) with no pooling
            cmd = pooled
            for i, layer in enumerate(self.refine):
                cmd = layer(cmd)
                if i == self._last_act:
                    act = cmd
            if self.is_recurrent:
                cmd = self._recur(cmd, masks, hidden_state)
            if not batch_mode:
                self.last_attention = weights.detach()
                self.last_command = cmd.detach()
                self.last_command_act = act.detach()
            if self.is_actor:
                cmd_part = self.head_cmd(cmd)
                if not isinstance(self.pool, NoPool):
                    cmd_part = cmd_part.unsqueeze(-2)  # broadcast over ants
                obs_part = self.head_obs(x)
                if not batch_mode:
                    self.last_command_part, self.last_obs_part = cmd_part.detach(), obs_part.detach()
                out = self.head_rest(obs_part + cmd_part).flatten(-2)  # (..., A * 3)
            else:
                out = self.value(cmd)  # (..., 1)
        if batch_mode and self.is_recurrent:
            out, mask = unpad_trajectories(out, masks), unpad_trajectories(mask, masks)
        return self._finish(out, mask, stochastic_output)

    def _recur(self, cmd: torch.Tensor, masks: torch.Tensor | None, hidden_state) -> torch.Tensor:
        """Run the LSTM; return the command the model uses: the actor's ants act on the
        previous step's command c_{t-1} (so ants and hive mind can run in parallel), the
        critic values the current one."""
        with torch.autocast(device_type=cmd.device.type, enabled=False):  # the LSTM state stays fp32
            return self._recur_fp32(cmd.float(), masks, hidden_state)

    def _recur_fp32(self, cmd: torch.Tensor, masks: torch.Tensor | None, hidden_state) -> torch.Tensor:
        if masks is None:  # one rollout step, cmd (B, W); state kept here across calls
            state = self.hidden_state
            prev = state[0][-1] if state is not None else torch.zeros_like(cmd)
            out, self.hidden_state = self.lstm(cmd.unsqueeze(0), state)
            return prev if self.is_actor else out[0]
        if hidden_state is None:
            raise ValueError("a recurrent model's update needs the rollout's hidden states.")
        out, _ = self.lstm(cmd, hidden_state)  # cmd (T, N, W) padded trajectories
        if not self.is_actor:
            return out
        return torch.cat([hidden_state[0][-1].unsqueeze(0), out[:-1]], dim=0)  # c_{t-1}, (T, N, W)

    # --- recurrent state, as rsl-rl's RNN module keeps it -----------------------------------
    def reset(self, dones: torch.Tensor | None = None, hidden_state=None) -> None:
        if not self.is_recurrent:
            return
        if dones is None:
            self.hidden_state = hidden_state
        elif self.hidden_state is not None:
            keep = (1 - dones.float()).view(1, -1, 1)  # zero the done worlds without a host sync
            self.hidden_state = tuple(h * keep for h in self.hidden_state)

    def get_hidden_state(self):
        return self.hidden_state if self.is_recurrent else None

    def detach_hidden_state(self, dones: torch.Tensor | None = None) -> None:
        if self.is_recurrent and self.hidden_state is not None:
            self.hidden_state = tuple(h.detach() for h in self.hidden_state)
