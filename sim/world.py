"""`Sim`: B worlds stepped together, with auto-reset by masks and an optional compiled step.

`step(cfg, state, action)` is a pure function: physics, reward, termination, reset of the
worlds whose episode ended (a `where` with their next level, never a branch) and the new
observation, with no host sync. `Sim` holds the state, compiles the step if asked, and
refreshes the next-episode levels every `cfg.level_refresh_every` steps (a host-side
counter, not a data-dependent branch; on a CPU only the stale ones, see
`Sim._refresh_next_levels`).
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor

from sim import levels, observe, physics
from sim.config import ConfigError, SimConfig
from sim.state import Level, State, flatten, state_from_level, unflatten

# torch.compile runs with inductor's default options. `../shared/PERF_NOTES.md`'s prototype gained 2x
# from raised realize thresholds; here they were measured slower on the LiDAR (34 vs 23 ms at
# 4096 worlds) and made the contact solver's compile run for many minutes.


class StepOutput(NamedTuple):
    """What one env step returns. Metrics of ended episodes are valid where `done`."""

    obs: Tensor  # (B, A, D) first observation of the new episode where done
    reward: Tensor  # (B,)
    terminated: Tensor  # (B,) bool, the MacGuffin reached the goal
    truncated: Tensor  # (B,) bool, time-out without success
    done: Tensor  # (B,) bool, terminated | truncated
    final_progress: Tensor  # (B,) 1 - d_T / d_0 of the episode that just ended
    episode_length: Tensor  # (B,) int64, steps of the episode that just ended


def clean_action(action: Tensor) -> Tensor:
    """Non-finite actions become 0 (NaN) or the bound (+-inf); everything is clipped to [-1, 1]."""
    return torch.nan_to_num(action, nan=0.0, posinf=1.0, neginf=-1.0).clamp(-1.0, 1.0)


def finish_step(cfg: SimConfig, st: State) -> tuple[State, StepOutput]:
    """After the physics: reward, episode ends, reset of ended worlds (by mask), observation."""
    dist = observe.macguffin_distance(cfg, st)
    speed = torch.linalg.vector_norm(st.poly_vel[:, 0], dim=0)
    success = observe.goal_reached(cfg, st)
    reward = observe.reward(cfg, st.prev_dist, dist, st.level.start_dist, speed, success)
    count = st.step_count + 1
    time_out = count >= cfg.max_steps
    done = success | time_out
    progress = 1 - dist / st.level.start_dist.clamp_min(1e-6)

    st = st.replace(prev_dist=dist, step_count=count)
    fresh = state_from_level(st.next_level, st.world_id)
    st = where_state(done, fresh, st)
    st, obs = observe.observe_state(cfg, st, physics.polygon_geometry(st))
    return st, StepOutput(obs, reward, success, time_out & ~success, done, progress, count)


def step(cfg: SimConfig, st: State, action: Tensor,
         iterations: int = physics.SOLVER_ITERATIONS) -> tuple[State, StepOutput]:
    """One env step of all worlds: physics, then `finish_step`.

    Args:
        action: (forward, strafe, turn) per ant. Shape: (3, A, B).
    """
    st = physics.physics_step(cfg, st, clean_action(action), iterations)
    return finish_step(cfg, st)


def where_state(mask: Tensor, a: State, b: State) -> State:
    """Per-world select of every field: `a` where mask (B,) is true, else `b`."""
    flat = [torch.where(mask, x, y) for x, y in zip(flatten(a), flatten(b), strict=True)]
    return unflatten(State, flat)[0]


# Flat-tensor wrappers: torch.compile sees lists of tensors in and out, nothing else.
def _flat_begin(cfg: SimConfig, flat: list[Tensor], action: Tensor):
    """The drive forces and the step's broad phase: (force, torque, *pairs), pairs empty
    where the config has no candidate polygon pair."""
    st, _ = unflatten(State, flat)
    force, torque = physics.drive(cfg, st, clean_action(action))
    pairs = physics.select_pairs(cfg, st, physics.polygon_geometry(st))
    return (force, torque) + (() if pairs is None else tuple(pairs))


def _flat_substep(cfg: SimConfig, iterations: int, flat: list[Tensor], force: Tensor, torque: Tensor, *pairs: Tensor):
    st, _ = unflatten(State, flat)
    return flatten(physics.substep(cfg, st, force, torque, iterations, physics.Pairs(*pairs) if pairs else None))


def _flat_finish(cfg: SimConfig, flat: list[Tensor]):
    st, _ = unflatten(State, flat)
    st, out = finish_step(cfg, physics.end_of_step(cfg, st))
    return flatten(st), tuple(out)


class Sim:
    """B worlds of one `SimConfig` on one device.

    Args:
        cfg: the world's configuration.
        num_worlds: B.
        device: where every tensor lives ("cpu", "cuda", ...).
        world_offset: id of the first world; world b draws levels as world `world_offset + b`
            (so one world alone can replay any world of a batch).
        compile: run the step through `torch.compile` (about 2 minutes to compile on 2 CPU
            cores, seconds once inductor's disk cache has it); the eager path gives the same
            results up to float rounding (tests/test_slow.py).
        solver_iterations: Jacobi iterations of the contact solver per substep
            (`physics.SOLVER_ITERATIONS` says what the default buys).
        block_worlds: step the worlds in blocks of at most this many, one after another (cache
            blocking). It paid while LiDAR and contacts built (K, ...) intermediates (at 4096
            worlds: one block 28k env-steps/s, blocks of 1024 39k); since they fold per slot,
            4096 worlds run faster as one block than as four (36k against 32.5k, back to back;
            a later session: blocks of 2048 and 1024 ran at 0.93x and 0.86x, interleaved).
    """

    def __init__(self, cfg: SimConfig, num_worlds: int, device: str | torch.device = "cpu", world_offset: int = 0,
                 compile: bool = False, solver_iterations: int = physics.SOLVER_ITERATIONS, block_worlds: int = 4096):
        if not isinstance(num_worlds, int) or num_worlds < 1:
            raise ConfigError(f"num_worlds = {num_worlds!r} is invalid: it must be an integer >= 1.")
        if not isinstance(solver_iterations, int) or not 1 <= solver_iterations <= 16:
            raise ConfigError(f"solver_iterations = {solver_iterations!r} is invalid: it must be an integer in 1..16.")
        self.cfg = cfg
        self.level_cfg = cfg
        """The config levels are drawn from: `cfg` but for the curriculum's knobs (set_curriculum)."""
        self.num_worlds = num_worlds
        self.device = torch.device(device)
        self.world_id = torch.arange(num_worlds, device=self.device, dtype=torch.int64) + world_offset
        if not isinstance(block_worlds, int) or block_worlds < 1:
            raise ConfigError(f"block_worlds = {block_worlds!r} is invalid: it must be an integer >= 1.")
        self.iterations = solver_iterations
        self.compiled = compile
        self._all_stale = True  # the next refresh draws every world (see _refresh_next_levels)
        n_blocks = -(-num_worlds // block_worlds)
        size = -(-num_worlds // n_blocks)  # equal blocks (the last may be smaller): one compile, at most two
        self._blocks = [slice(lo, min(lo + size, num_worlds)) for lo in range(0, num_worlds, size)]
        # The step runs as three pieces (drive, one substep called `substeps` times, finish), so
        # compiling costs one substep's graph, not an unrolled step's.
        self._begin, self._substep, self._finish = _flat_begin, _flat_substep, _flat_finish
        if compile:
            self._begin = torch.compile(_flat_begin, dynamic=False)
            self._substep = torch.compile(_flat_substep, dynamic=False)
            self._finish = torch.compile(_flat_finish, dynamic=False)
        self.reset()

    @torch.no_grad()
    def reset(self) -> Tensor:
        """Start every world at episode 0 of its level sequence. Returns obs (B, A, D)."""
        episode = torch.zeros_like(self.world_id)
        self.state = state_from_level(self._generate(self.world_id, episode), self.world_id)
        self._refresh_next_levels()
        self.state, self.obs = observe.observe_state(self.cfg, self.state, physics.polygon_geometry(self.state))
        return self.obs

    def _refresh_next_levels(self, everywhere: bool = True) -> None:
        """Give every world the level of its episode after the current one.

        everywhere False (the periodic refresh) on a CPU draws only the worlds whose next level
        is stale, those that started an episode since the last refresh: the same levels, bit
        for bit, as drawing all (a world's level depends on its ids alone), at a fraction of
        the cost (82-129 ms at 4096 worlds for all; `scripts/refresh_cost.py`). It reads the
        stale count on the host, so on other devices, where that is a sync, every world is
        drawn as before.
        """
        episode = self.state.level.episode + 1
        self._since_refresh = 0
        if everywhere or self._all_stale or self.device.type != "cpu":
            self.state = self.state.replace(next_level=self._generate(self.world_id, episode))
            self._all_stale = False
            return
        old = self.state.next_level
        stale = (old.episode != episode).nonzero()[:, 0]  # (n,)
        if stale.numel() == 0:
            return
        if stale.numel() == 1:  # drawn twice: a batch of one would compile the random bits again,
            stale = stale.repeat(2)  # specialised to size 1, past dynamo's recompile limit
        new = self._generate(self.world_id[stale], episode[stale])
        nxt = Level(**{k: v.index_copy(-1, stale, getattr(new, k)) for k, v in vars(old).items()})
        self.state = self.state.replace(next_level=nxt)

    def _generate(self, world_id: Tensor, episode: Tensor) -> Level:
        # With compile, the random bits come from one compiled kernel (the same bits): the
        # level refresh at 4096 worlds took 176 -> 129 ms (one-off, the same process).
        return levels.generate(self.level_cfg, world_id, episode, compiled=self.compiled)

    def set_curriculum(self, goal_distance_scale: float = 1.0, ant_spawn_radius: float | None = None,
                       blocking_barrier: float | None = None) -> None:
        """Draw the following levels with the curriculum's knobs (the `SimConfig` fields of
        those names; blocking_barrier None: as configured); the episodes running now keep
        theirs. Only level generation reads them: the compiled step is untouched."""
        block = self.cfg.blocking_barrier if blocking_barrier is None else blocking_barrier
        self.level_cfg = self.cfg.replace(goal_distance_scale=goal_distance_scale, ant_spawn_radius=ant_spawn_radius,
                                          blocking_barrier=block)
        self._refresh_next_levels()

    @torch.no_grad()
    def step(self, action: Tensor) -> StepOutput:
        """Advance every world one step.

        Args:
            action: (forward, strafe, turn) per ant in [-1, 1]. Shape: (B, A, 3).
        """
        B, A = self.num_worlds, self.cfg.num_ants
        if tuple(action.shape) != (B, A, 3):
            raise ValueError(f"action has shape {tuple(action.shape)}; expected (worlds, ants, 3) = ({B}, {A}, 3).")
        flat = flatten(self.state)
        # Worlds-last and contiguous, per block: the compiled pieces read a strided view through
        # transposes (the step 3-10% slower at 4096 worlds, one-off A/B).
        act = action.to(self.device, torch.float32).permute(2, 1, 0)  # (3, A, B)
        parts = [self._step_block([x[..., blk] for x in flat], act[..., blk].contiguous()) for blk in self._blocks]
        if len(parts) == 1:
            flat, out = parts[0]
        else:  # world-last state concatenates on its last axis, batch-first outputs on their first
            flat = [torch.cat(xs, dim=-1) for xs in zip(*(p[0] for p in parts))]
            out = tuple(torch.cat(xs, dim=0) for xs in zip(*(p[1] for p in parts)))
        self.state = unflatten(State, flat)[0]
        self._since_refresh += 1
        if self._since_refresh >= self.cfg.level_refresh_every:
            self._refresh_next_levels(everywhere=False)
        out = StepOutput(*out)
        self.obs = out.obs
        return out

    def _step_block(self, flat: list[Tensor], action: Tensor):
        begun = self._begin(self.cfg, flat, action)  # force, torque, the broad phase's pairs
        for _ in range(self.cfg.substeps):  # a fixed count of substeps
            flat = self._substep(self.cfg, self.iterations, flat, *begun)
        return self._finish(self.cfg, flat)

    def set_state(self, st: State) -> Tensor:
        """Replace the whole state (e.g. a hand-made `sim.scene.make_scene`). Returns obs (B, A, D)."""
        if st.num_worlds != self.num_worlds:
            raise ValueError(f"the state holds {st.num_worlds} worlds but this Sim steps {self.num_worlds}.")
        self.state = st
        self._all_stale = True  # a hand-made next level is replaced at the next refresh, as before
        self.state, self.obs = observe.observe_state(self.cfg, self.state, physics.polygon_geometry(self.state))
        return self.obs

    def set_active(self, mask: Tensor) -> None:
        """Set which ants take part for the rest of the current episode. An ant that joins
        appears where it last stood (contacts push it clear of anything that moved there since).
        Later episodes take their team from their level (all ants, or `cfg.min_active_ants`).

        Args:
            mask: Shape: (B, A), bool.
        """
        B, A = self.num_worlds, self.cfg.num_ants
        if tuple(mask.shape) != (B, A) or mask.dtype != torch.bool:
            raise ValueError(f"mask must be a bool tensor of shape ({B}, {A}); got {mask.dtype} {tuple(mask.shape)}.")
        m = mask.to(self.device).T.contiguous()  # (A, B)
        self.state = self.state.replace(ant_active=m)
        self.state, self.obs = observe.observe_state(self.cfg, self.state, physics.polygon_geometry(self.state))

    @property
    def active(self) -> Tensor:
        """The active-ant mask. Shape: (B, A), bool."""
        return self.state.ant_active.T
