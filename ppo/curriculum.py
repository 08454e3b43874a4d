"""A curriculum over level difficulty: the ants start around the MacGuffin and the goal near
it; both move out to the paper's levels as the team learns (ours; the paper trained on full
levels only, for 1.6e9 steps).

Why: on the paper's levels the ants spawn anywhere in the 40 x 40 arena, one ant alone
barely moves the MacGuffin, and random actions almost never bring several to push it
together, so the reward is the stationary penalty at every step and PPO has nothing to
learn from (measured: with only the goal moved nearer, 1.44M env-steps of `hive.py train`
at -0.001 reward per step, the penalty alone, and no success; README, "The level curriculum").

One number, the stage s from `start` to 1, sets both knobs of the levels drawn next:
`SimConfig.goal_distance_scale` = s, and `SimConfig.ant_spawn_radius` grows geometrically
from `spawn_radius` at s = start to the arena's diagonal (anywhere) at s = 1. The rule,
checked after every PPO iteration: over the latest iterations at the current stage that
together ended at least `min_episodes` episodes (a sliding window: how the team does now,
not while it was still learning), if the training success rate is at least `promote_at`,
s rises by `step` (to at most 1) and the window starts empty again. Episodes that end in the
first `settle` iterations after a rise are not counted: they may have begun at the old
stage (`settle` = ceil(max_steps / steps_per_env): the longest episode). Below s = 1 the
levels also draw no extra blocking barriers (`SimConfig.blocking_barrier` applies on the
paper's levels only: from the first stage on, it stalled the curriculum, README). Evaluation
never uses the curriculum: it always plays the paper's levels.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import asdict, dataclass

from sim.config import require


@dataclass(frozen=True)
class CurriculumConfig:
    """Level curriculum; start = 1 turns it off (the paper's levels from the first step)."""

    start: float = 1.0
    """Stage of the first levels (0.2 .. 1; 1 = no curriculum)."""
    step: float = 0.1
    """How much the stage rises at each promotion."""
    promote_at: float = 0.5
    """Training success rate (stochastic policy) at which the stage rises."""
    min_episodes: int = 256
    """Episodes the window must hold (ended at the current stage) before the stage can rise."""
    spawn_radius: float = 5.0
    """Ant spawn radius around the MacGuffin's centre at the first stage."""

    def __post_init__(self) -> None:
        require(self, isinstance(self.start, (int, float)) and 0.2 <= self.start <= 1, "start", "it must be in [0.2, 1]")
        require(self, isinstance(self.step, (int, float)) and 0 < self.step <= 1, "step", "it must be in (0, 1]")
        require(self, isinstance(self.promote_at, (int, float)) and 0 < self.promote_at <= 1, "promote_at",
                "it must be in (0, 1]")
        require(self, isinstance(self.min_episodes, int) and self.min_episodes >= 1, "min_episodes",
                "it must be an integer >= 1")
        require(self, isinstance(self.spawn_radius, (int, float)) and self.spawn_radius > 0, "spawn_radius",
                "it must be a number > 0")

    def to_dict(self) -> dict:
        return asdict(self)


class Curriculum:
    """The rule's state: the current stage and the window of recent iterations at it."""

    def __init__(self, cfg: CurriculumConfig, stage: float | None = None, settle: int = 0):
        self.cfg = cfg
        self.stage = cfg.start if stage is None else float(stage)
        self.settle = settle
        self.window: deque[tuple[int, int]] = deque()  # (episodes, successes) per iteration, oldest first
        self._skip = 0  # iterations still to ignore after a rise

    @property
    def episodes(self) -> int:
        return sum(e for e, _ in self.window)

    @property
    def successes(self) -> int:
        return sum(s for _, s in self.window)

    def knobs(self, arena_half: float) -> dict:
        """The SimConfig fields of the current stage (`sim.world.Sim.set_curriculum`'s arguments)."""
        if self.stage >= 1:
            return {"goal_distance_scale": 1.0, "ant_spawn_radius": None, "blocking_barrier": None}
        full = 2 * math.sqrt(2) * arena_half  # the arena's diagonal: anywhere
        frac = (self.stage - self.cfg.start) / (1 - self.cfg.start)
        return {"goal_distance_scale": self.stage,
                "ant_spawn_radius": self.cfg.spawn_radius * (full / self.cfg.spawn_radius) ** frac,
                "blocking_barrier": 0.0}

    def update(self, episodes: int, successes: int) -> bool:
        """Count one iteration's ended episodes; True when the stage rose."""
        if self._skip > 0:
            self._skip -= 1
            return False
        self.window.append((int(episodes), int(successes)))
        while len(self.window) > 1 and self.episodes - self.window[0][0] >= self.cfg.min_episodes:
            self.window.popleft()  # the rest still hold enough episodes
        n = self.episodes
        if self.stage < 1 and n >= self.cfg.min_episodes and self.successes >= self.cfg.promote_at * n:
            self.stage = round(min(1.0, self.stage + self.cfg.step), 6)
            self.window.clear()
            self._skip = self.settle
            return True
        return False
