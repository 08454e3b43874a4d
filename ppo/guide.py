"""Guided training: PPO plus an imitation step towards a teacher that knows the level.

The detour reference (`eval.policies.Detour`) solves 75% of the protocol's blocked levels at
5 ants, where the best trained model solves 45%: the policies have not found the detour round
a barrier by PPO alone. Here the teacher labels every state the student visits (online
imitation: the student acts, so the states are its own, DAgger without the teacher's actions
in the rollouts), and after each PPO update one pass over the rollout raises the student's
log-probability of the teacher's actions. The student still sees only its observation.

- `GuidedEnv` is `HiveEnv` with two more observation keys, which the models do not read:
  "teacher" (B, A, 3), the teacher's action in the state the observation is of, and
  "teacher_weight" (B,), 1 where the sample is imitated. With ``only_detours`` (the default)
  only where the MacGuffin's route bends round a barrier: on open levels the trained models
  already beat the teacher (0.96 against 0.87 at 5 ants), so there PPO alone decides.
- `GuidedPPO` is rsl-rl's PPO, unchanged, plus that imitation step after its update, with its
  own Adam (its step size is the imitation's weight: Adam undoes a scale on the loss). The
  runner sets the step size before every update (`GuideConfig.rate_at`).

Cost: the teacher's steering is compiled (5.4 ms per step at 512 worlds on 2 cores, one-off),
and the imitation pass is one actor forward and backward over the rollout: fine-tuning runs
made 13.0k env-steps/s guided against 17.9k unguided, one after the other on one machine
(README, "Guided by the detour"). Non-recurrent models only (the imitation pass has no hidden
states to replay).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Literal

import torch
import torch.nn as nn
from tensordict import TensorDict
from rsl_rl.algorithms import PPO
from rsl_rl.utils import reduce_gradients_in_buckets

from eval.policies import Detour, TeamDetour
from sim.config import SimConfig, require
from sim.env import HiveEnv

TEACHERS = ("none", "detour", "detour-view", "detour-memory")
IMITATE = ("action", "move")


@dataclass(frozen=True)
class GuideConfig:
    """The imitation step of guided training (teacher 'none': plain PPO)."""

    teacher: Literal["none", "detour", "detour-view", "detour-memory"] = "none"
    """Whose actions the student imitates: 'detour' (eval.policies.Detour, which reads the
    level's barriers), 'detour-view' or 'detour-memory' (eval.policies.TeamDetour, the same
    round only what the team's LiDAR sees of them this step, or has seen this episode), or
    'none'."""
    learning_rate: float = 1e-3
    """Adam's step size of the imitation step while at full weight."""
    window: tuple[float, float] = (0.5, 0.8)
    """Fractions of the run between which the step size falls linearly to 0 (and stays);
    progress is the larger of iterations / --iterations and time / --max-minutes."""
    only_detours: bool = True
    """Imitate only where the MacGuffin's route bends round a barrier (see the module)."""
    imitate: Literal["action", "move"] = "action"
    """What of the teacher's action is imitated: all of it, or its move (where each ant walks:
    forward and strafe, or the discrete amount and angle), leaving the turn to PPO: a trained
    team pushes in its own style (how it turns), which the teacher's turn would overwrite."""
    minibatches: int = 4
    """The imitation pass's minibatches (one pass over the rollout per iteration)."""

    def __post_init__(self) -> None:
        def need(ok: bool, name: str, rule: str) -> None:
            require(self, ok, name, rule)
        need(self.teacher in TEACHERS, "teacher", f"choose one of {', '.join(TEACHERS)}")
        need(self.learning_rate > 0, "learning_rate", "it must be > 0")
        a, b = self.window
        need(0 <= a < b <= 1, "window", "give two fractions of the run, 0 <= start < end <= 1")
        need(self.minibatches >= 1, "minibatches", "it must be >= 1")
        need(self.imitate in IMITATE, "imitate", f"choose {' or '.join(IMITATE)}")

    def rate_at(self, progress: float) -> float:
        """The imitation's step size at ``progress`` (0..1) of the run."""
        a, b = self.window
        return self.learning_rate * min(max((b - progress) / (b - a), 0.0), 1.0)

    def to_dict(self) -> dict:
        return {**asdict(self), "window": list(self.window)}


class GuidedEnv(HiveEnv):
    """`HiveEnv` whose observations also hold the teacher's action and the imitation weight
    (see the module). Args: as `HiveEnv`, plus ``only_detours`` and ``teacher`` (`GuideConfig`)."""

    def __init__(self, cfg: SimConfig, num_envs: int, device: str | torch.device = "cpu", compile: bool = False,
                 world_offset: int = 0, only_detours: bool = True, teacher: str = "detour"):
        super().__init__(cfg, num_envs, device=device, compile=compile, world_offset=world_offset)
        if teacher not in TEACHERS[1:]:
            raise ValueError(f"teacher = {teacher!r} is not one of {', '.join(TEACHERS[1:])}.")
        self.teacher = (Detour(cfg, compile=compile) if teacher == "detour"
                        else TeamDetour(cfg, memory=teacher == "detour-memory", compile=compile))
        self.only_detours = only_detours

    def _obs(self) -> TensorDict:
        obs = super()._obs()
        st = self.sim.state
        self.teacher.refresh(st.level)
        action, bends = self.teacher.steer(st)
        obs["teacher"] = action
        obs["teacher_weight"] = (bends if self.only_detours else torch.ones_like(bends)).float()
        return obs


class GuidedPPO(PPO):
    """rsl-rl's PPO with an imitation step after each update (see the module).

    Args:
        imitation_minibatches: minibatches of the imitation pass.
        imitate: 'action' (all of the teacher's action) or 'move' (its move, not its turn).
        Everything else: as rsl-rl's PPO.
    """

    def __init__(self, *args, imitation_minibatches: int = 4, imitate: str = "action", **kwargs) -> None:
        super().__init__(*args, **kwargs)
        if self.actor.is_recurrent:
            raise ValueError("GuidedPPO's imitation step is for non-recurrent actors; the recurrent model has "
                             "hidden states it would have to replay.")
        self.imitation_minibatches = imitation_minibatches
        self.imitate = imitate
        self.imitation_rate = 0.0
        """Adam's step size of the next imitation step; 0 skips it (set by the runner)."""
        self.imitation_optimizer = torch.optim.Adam(self._raw_actor.parameters(), lr=1e-3)

    def imitation_loss(self, obs: TensorDict) -> torch.Tensor:
        """The mean negative log-probability per imitated ant of the teacher's actions under
        the actor, over the samples of weight 1."""
        with torch.amp.autocast(device_type=torch.device(self.device).type, enabled=self.use_mixed_precision,
                                dtype=torch.bfloat16):
            self.actor(obs, stochastic_output=True)
            teacher = obs["teacher"].flatten(1)
            log_prob = (self.actor.get_output_log_prob(teacher) if self.imitate == "action"
                        else self.actor.distribution.move_log_prob(teacher))  # (N,), summed over active ants
        w = obs["teacher_weight"].float()
        ants = (w * obs["mask"].float().sum(-1)).sum()
        return -(w * log_prob.float()).sum() / ants.clamp_min(1.0)

    def update(self) -> tuple[dict[str, float], dict[str, float]]:
        loss_dict, stats_dict = super().update()  # clears the storage's step counter, not its data
        if self.imitation_rate > 0:
            loss_dict["imitation"] = self._imitate()
        stats_dict["Guide/imitation_rate"] = self.imitation_rate
        return loss_dict, stats_dict

    def _imitate(self) -> float:
        for group in self.imitation_optimizer.param_groups:
            group["lr"] = self.imitation_rate
        obs = self.storage.observations.flatten(0, 1)
        n = obs.batch_size[0]
        order = torch.randperm(n, device=self.device)
        k = self.imitation_minibatches
        total, count = torch.zeros((), device=self.device), 0
        for i in range(k):
            batch = obs[order[i * n // k:(i + 1) * n // k]]
            loss = self.imitation_loss(batch)
            self.imitation_optimizer.zero_grad()
            loss.backward()
            if self.is_multi_gpu:
                reduce_gradients_in_buckets(self.actor.parameters(), self.gpu_world_size, self.grad_reduce_bucket_mb)
            nn.utils.clip_grad_norm_(self.actor.parameters(), self.max_grad_norm)
            self.imitation_optimizer.step()
            total, count = total + loss.detach(), count + 1
        return float(total / count)

    def save(self) -> dict:
        saved = super().save()
        saved["imitation_optimizer_state_dict"] = self.imitation_optimizer.state_dict()
        return saved

    def load(self, loaded_dict: dict, load_cfg: dict | None, strict: bool) -> bool:
        out = super().load(loaded_dict, load_cfg, strict)
        if "imitation_optimizer_state_dict" in loaded_dict:
            self.imitation_optimizer.load_state_dict(loaded_dict["imitation_optimizer_state_dict"])
        return out
