"""`HiveEnv`: the simulator behind rsl-rl's `VecEnv` contract.

Observations are a TensorDict with batch size [B]:
    "ants": (B, A, D) float, every ant's observation (sim.observe.OBS_LAYOUT)
    "mask": (B, A) bool, the active ants
Actions are flat (B, A * 3), (forward, strafe, turn) of ant 0, then ant 1, ...: rsl-rl's
storage needs one flat vector per world.

`extras["log"]` holds episode metrics without a host sync: for each world, the outcome of
its most recent finished episode; each value is the mean over the worlds that have
finished at least one (rsl-rl averages the step values over an iteration).
"""

from __future__ import annotations

import torch
from tensordict import TensorDict
from rsl_rl.env import VecEnv

from sim.config import SimConfig
from sim.world import Sim


class HiveEnv(VecEnv):
    """B transport worlds as one rsl-rl vectorised environment.

    Args:
        cfg: the world's configuration.
        num_envs: B.
        device: "cpu", "cuda", ...
        compile: compile the simulation step (see `sim.world.Sim`).
        world_offset: id of the first world (evaluation uses ids the training never sees).
    """

    def __init__(self, cfg: SimConfig, num_envs: int, device: str | torch.device = "cpu", compile: bool = False,
                 world_offset: int = 0):
        self.cfg = cfg
        self.sim = Sim(cfg, num_envs, device=device, compile=compile, world_offset=world_offset)
        self.num_envs = num_envs
        self.num_ants = cfg.num_ants
        self.num_actions = cfg.num_ants * 3
        self.max_episode_length = cfg.max_steps
        self.device = self.sim.device
        z = torch.zeros(num_envs, device=self.device)
        self._last_success, self._last_progress, self._last_length, self._finished = z.clone(), z.clone(), z.clone(), z.clone()
        self._num_envs_t = torch.tensor(float(num_envs), device=self.device)
        self.totals = torch.zeros(len(self.TOTALS), dtype=torch.float64, device=self.device)
        """Running sums since construction, in the order of TOTALS (read once per iteration);
        float64, so that counts stay exact past float32's 2**24 (16.7M env-steps)."""

    TOTALS = ("episodes", "successes", "episode_steps", "reward", "env_steps")
    """episodes finished, of which successes, their summed lengths, summed reward, world-steps."""

    @property
    def episode_length_buf(self) -> torch.Tensor:
        """Steps taken in each world's current episode. Shape: (B,), int64."""
        return self.sim.state.step_count

    @episode_length_buf.setter
    def episode_length_buf(self, value: torch.Tensor) -> None:
        # rsl-rl may randomise episode lengths at start; our time-outs follow step_count.
        self.sim.state = self.sim.state.replace(step_count=value.to(self.sim.state.step_count))

    def get_observations(self) -> TensorDict:
        return self._obs()

    def _obs(self) -> TensorDict:
        return TensorDict({"ants": self.sim.obs, "mask": self.sim.active}, batch_size=[self.num_envs], device=self.device)

    def reset(self) -> TensorDict:
        self.sim.reset()
        return self._obs()

    def step(self, actions: torch.Tensor):
        """Step every world.

        Args:
            actions: Shape: (B, A * 3).

        Returns:
            obs TensorDict, rewards (B,), dones (B,) bool, extras with "time_outs" (B,) bool and "log".
        """
        B, A = self.num_envs, self.num_ants
        if tuple(actions.shape) != (B, A * 3):
            raise ValueError(f"actions have shape {tuple(actions.shape)}; expected (num_envs, ants * 3) = ({B}, {A * 3}).")
        out = self.sim.step(actions.view(B, A, 3))
        done = out.done.float()
        keep = 1 - done
        self._last_success = keep * self._last_success + done * out.terminated.float()
        self._last_progress = keep * self._last_progress + done * out.final_progress
        self._last_length = keep * self._last_length + done * out.episode_length.float()
        self._finished = torch.maximum(self._finished, done)
        n = self._finished.sum().clamp_min(1)
        log = {
            "/episode/success_rate": (self._last_success * self._finished).sum() / n,
            "/episode/progress": (self._last_progress * self._finished).sum() / n,
            "/episode/length": (self._last_length * self._finished).sum() / n,
        }
        self.totals += torch.stack([done.sum(), out.terminated.float().sum(), (done * out.episode_length).sum(),
                                    out.reward.float().sum(), self._num_envs_t]).double()
        extras = {"time_outs": out.truncated, "log": log}
        return self._obs(), out.reward, out.done, extras
