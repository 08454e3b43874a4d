"""Policies that play the world: (obs, state) -> actions (B, A, 3). A trained actor acts on
the observation only; the scripted push and the detour read the true state; random ignores both."""

from __future__ import annotations

from typing import Callable

import torch
from tensordict import TensorDict

from nets.distribution import AntCategorical
from sim import lidar, path, physics
from sim.config import SimConfig
from sim.state import State

Policy = Callable[[TensorDict, State], torch.Tensor]
"""(obs, state) -> actions (B, A, 3) in [-1, 1]."""


def random_policy(seed: int = 0) -> Policy:
    """Uniform actions in [-1, 1]^3 per ant, from its own generator."""
    gen = torch.Generator().manual_seed(seed)

    def act(obs: TensorDict, st: State) -> torch.Tensor:
        B, A = obs["mask"].shape
        return (torch.rand(B, A, 3, generator=gen) * 2 - 1).to(obs.device)
    return act


def _push(cfg: SimConfig) -> Callable[..., torch.Tensor]:
    """The hand-written push towards a target point (2, 1, B): each ant walks round the
    MacGuffin to a spot behind it (on the side away from the target; ants spread along that
    side), then drives towards the target, turning to face it. Reads the true state. An ant
    walks straight to where it is going, or through ``route(ant_pos, goal) -> waypoint`` (both
    (2, A, B)) where one is given."""
    back = cfg.macguffin_size / 2 + cfg.ant_radius + 0.4

    def act(st: State, target_pos: torch.Tensor, route=None) -> torch.Tensor:
        m = st.poly_pos[:, 0][:, None]  # (2, 1, B)
        to_target = target_pos - m
        u = to_target / torch.linalg.vector_norm(to_target, dim=0).clamp_min(1e-6)  # (2, 1, B) push direction
        n = torch.stack([-u[1], u[0]])  # left of u
        rel = st.ant_pos - m  # (2, A, B)
        along, side = (rel * u).sum(0), (rel * n).sum(0)  # (A, B)
        # spread the active ants (their rank among the active, not their slot) along the back side
        on = st.ant_active.to(rel.dtype)  # (A, B)
        n_on = on.sum(0).clamp_min(1)  # (B,)
        spread = (on.cumsum(0) - 1 - (n_on - 1) / 2) * (cfg.macguffin_size / n_on)  # (A, B)
        behind = m - u * back + n * spread  # (2, A, B) this ant's pushing spot
        # not behind yet: go round the MacGuffin on the ant's own side, wide of its corners
        around = m - u * (back + 0.5) + n * torch.where(side >= 0, 1.0, -1.0) * (back + 1.5)
        push = m + u * back + n * spread
        at_back = along < -back + 0.6
        lined_up = at_back & ((side - spread).abs() < 0.8)
        target = torch.where(lined_up, push, torch.where(at_back, behind, around))
        d = (target if route is None else route(st.ant_pos, target)) - st.ant_pos
        d = d / torch.linalg.vector_norm(d, dim=0).clamp_min(1e-6)
        c, s = st.ant_dir  # (A, B)
        fwd, strafe = d[0] * c + d[1] * s, -d[0] * s + d[1] * c
        face = torch.atan2(-u[0] * s + u[1] * c, u[0] * c + u[1] * s)  # push direction off the heading
        turn = (2 * face).clamp(-1, 1)
        return torch.stack([fwd, strafe, turn], dim=-1).permute(1, 0, 2)  # (B, A, 3)
    return act


def scripted_policy(cfg: SimConfig) -> Policy:
    """A hand-written push, from the true state, straight at the goal (`_push`). Obstacles
    are ignored: a baseline for open levels and a way to watch the physics, not a solution."""
    push = _push(cfg)
    return lambda obs, st: push(st, st.level.goal_pos[:, None])


DETOUR_CLEARANCE = 2.0
"""How far the detour policy keeps the MacGuffin's centre off each barrier's faces (arena
units): `SimConfig.path_clearance` (1.38) is the least at which a box that does not turn
clears it; the push turns the box a little, so the route keeps a margin."""
DETOUR_ANT_CLEARANCE = 0.7
"""The same for an ant's centre (its radius is 0.5)."""


class Detour:
    """The hand-written push (`_push`) along the shortest route of the MacGuffin's centre
    round the barriers (`sim.path`, each barrier grown by ``clearance``), from the true
    state: it pushes towards the route's first waypoint, a corner of a grown barrier or the
    goal, and each ant walks to its spot round the barriers too (grown by
    ``ant_clearance``). Cubes are ignored (they move). A reference that knows the level, not
    a learner: what a team that does take the detour can reach in this world's physics; and
    the teacher of guided training (`ppo.guide`).

    Call it as a Policy, or `refresh(level)` then `steer(state)`. The route graphs of each
    level are built by `refresh` when a world's level changes (a host-side check of the
    levels, outside any compiled step); `steer` is pure tensor work on them, compiled with
    ``compile`` (about 15 s the first time on 2 cores; then 5.4 against 18.3 ms per step at
    512 worlds, one-off).
    """

    def __init__(self, cfg: SimConfig, clearance: float = DETOUR_CLEARANCE,
                 ant_clearance: float = DETOUR_ANT_CLEARANCE, compile: bool = False) -> None:
        if clearance <= 0 or ant_clearance <= 0:
            raise ValueError(f"clearance = {clearance} and ant_clearance = {ant_clearance} must be > 0 (arena "
                             "units off a barrier's faces).")
        self.cfg, self.clearance, self.ant_clearance = cfg, clearance, ant_clearance
        self._push = _push(cfg)
        self.graph: dict[str, torch.Tensor] = {}
        self._steer = torch.compile(self._steer_eager, dynamic=False) if compile else self._steer_eager

    def _key(self, lv) -> torch.Tensor:
        """What identifies a world's level: its episode, goal and barrier centres. The episode
        alone does not: `Sim.reset` starts every world at episode 0 again, on new levels where
        the curriculum has moved. Shape: (K, B)."""
        K0 = 1 + self.cfg.num_cubes
        return torch.cat([lv.episode[None].to(lv.goal_pos.dtype), lv.goal_pos, lv.poly_pos[:, K0:].flatten(0, 1)])

    def _build(self, lv, worlds: torch.Tensor) -> dict[str, torch.Tensor]:
        K0 = 1 + self.cfg.num_cubes
        half = lv.poly_local[:, K0:, :, worlds].abs().amax(dim=2)  # (2, M, W): axis-aligned barriers
        graph = self._graphs(lv.poly_pos[:, K0:, worlds], half, lv.poly_active[K0:, worlds], lv.goal_pos[:, worlds])
        return dict(key=self._key(lv)[:, worlds], **graph)

    def _graphs(self, centre: torch.Tensor, half: torch.Tensor, active: torch.Tensor,
                goal: torch.Tensor) -> dict[str, torch.Tensor]:
        """The two route graphs round barriers of centres and half extents (2, M, W), active (M, W)."""
        arena = self.cfg.arena_half
        offset = path.octagons(half, active, self.clearance)
        node = path.vertices(centre, offset)
        node_dist = path.vertex_distances(centre, offset, node, goal, arena, self.clearance)
        ant_offset = path.octagons(half, active, self.ant_clearance)
        ant_node = path.vertices(centre, ant_offset)
        ant_pairs = path.vertex_pair_distances(centre, ant_offset, ant_node, arena, self.ant_clearance)
        return dict(centre=centre, offset=offset, node=node, node_dist=node_dist,
                    ant_offset=ant_offset, ant_node=ant_node, ant_pairs=ant_pairs)

    def refresh(self, lv) -> None:
        """Build the route graphs of the worlds whose level changed since the last call (all
        of them the first time, or when the batch size changes)."""
        g = self.graph
        if not g or g["key"].shape[-1] != lv.episode.shape[0]:
            g.update(self._build(lv, torch.arange(lv.episode.shape[0], device=lv.episode.device)))
            return
        new = (g["key"] != self._key(lv)).any(dim=0).nonzero()[:, 0]
        if new.numel():
            for k, v in self._build(lv, new).items():
                g[k] = g[k].index_copy(v.dim() - 1, new, v)

    def waypoint(self, st: State) -> torch.Tensor:
        """Where the MacGuffin is pushed first, on the graphs of the last `refresh`: a grown
        barrier's corner or the goal. Shape: (2, B)."""
        g = self.graph
        return path.waypoint(st.poly_pos[:, 0], st.level.goal_pos, g["centre"], g["offset"], g["node"], g["node_dist"])

    def _steer_eager(self, st: State, g: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        goal = st.level.goal_pos
        way = path.waypoint(st.poly_pos[:, 0], goal, g["centre"], g["offset"], g["node"], g["node_dist"])
        route = lambda p, t: path.first_hop(p, t, g["centre"], g["ant_offset"], g["ant_node"], g["ant_pairs"])  # noqa: E731
        return self._push(st, way[:, None], route), (way != goal).any(dim=0)

    def steer(self, st: State) -> tuple[torch.Tensor, torch.Tensor]:
        """(actions (B, A, 3), bends (B,) bool: whether the route's first leg heads for a
        barrier's corner rather than the goal), on the graphs of the last `refresh`."""
        return self._steer(st, self.graph)

    def __call__(self, obs: TensorDict, st: State) -> torch.Tensor:
        self.refresh(st.level)
        return self.steer(st)[0]


class TeamDetour(Detour):
    """`Detour` that knows only what the team's LiDAR sees: its routes go round the seen part
    of each barrier (`sim.lidar.seen_barriers`, pooled over the active ants' rays), and a
    barrier no ray has hit is not there. With ``memory`` False, what the team sees this step;
    with it, everything the team has seen since its episode began (per barrier, the span
    from the lowest to the highest point seen). The MacGuffin, goal and ants are read from
    the state, as every ant observes them (its own pose, the MacGuffin and goal in polar
    form). So without memory its action is a function of the team's observations of this
    step (cubes aside): what a memoryless team that pools its views could do by the
    detour's rule; with memory, what remembering the views adds (in a world with
    `SimConfig.barrier_memory` it reads the state's memory, which is the same). The route graphs are
    rebuilt every step, inside `steer` (compiled with ``compile``: about 95 s the first time
    on 2 cores, then 73 against 252 ms per step at 512 worlds, one-off). Call `refresh(level)`
    before every `steer`: it forgets what was seen in the worlds whose level changed."""

    def __init__(self, cfg: SimConfig, memory: bool = False, clearance: float = DETOUR_CLEARANCE,
                 ant_clearance: float = DETOUR_ANT_CLEARANCE, compile: bool = False) -> None:
        super().__init__(cfg, clearance, ant_clearance)
        self.memory = memory
        self.seen: dict[str, torch.Tensor] = {}
        """What the team has seen this episode, with ``memory``: per barrier the world-frame
        corners lo, hi (2, M, B) of the seen span, whether any of it was seen (M, B), and the
        levels' keys (see `Detour._key`)."""
        self._team = torch.compile(self._team_eager, dynamic=False) if compile else self._team_eager

    def refresh(self, lv) -> None:
        """Forget what was seen where a world's level changed (all, the first time)."""
        key = self._key(lv)
        M, B = self.cfg.max_barriers, key.shape[-1]
        if not self.seen or self.seen["key"].shape != key.shape:
            zero = torch.zeros(2, M, B, device=key.device)
            self.seen = dict(lo=zero, hi=zero, active=torch.zeros(M, B, dtype=torch.bool, device=key.device), key=key)
            return
        self.seen["active"] = self.seen["active"] & (self.seen["key"] == key).all(dim=0)
        self.seen["key"] = key

    def _view(self, st: State, seen: dict[str, torch.Tensor]):
        """The barriers' parts to go round, and the updated memory."""
        if self.memory and self.cfg.barrier_memory:  # the state keeps the same memory (sim.observe.remember)
            K0 = 1 + self.cfg.num_cubes
            lo, hi = st.seen_lo[:, K0:], st.seen_hi[:, K0:]
            return self._graphs((lo + hi) / 2, (hi - lo) / 2, st.seen_any[K0:], st.level.goal_pos), seen
        centre, half, active = lidar.seen_barriers(self.cfg, st, physics.polygon_geometry(st))
        if self.memory:
            lo, hi, active = lidar.merge_seen(seen["lo"], seen["hi"], seen["active"], centre, half, active)
            centre, half = (lo + hi) / 2, (hi - lo) / 2
            seen = dict(lo=lo, hi=hi, active=active)
        return self._graphs(centre, half, active, st.level.goal_pos), seen

    def _team_eager(self, st: State, seen: dict[str, torch.Tensor]):
        g, seen = self._view(st, seen)
        return *self._steer_eager(st, g), seen

    def _memory(self) -> dict[str, torch.Tensor]:
        if not self.seen:
            raise RuntimeError("TeamDetour.refresh(level) must run before steer or waypoint.")
        return {k: self.seen[k] for k in ("lo", "hi", "active")}

    def steer(self, st: State) -> tuple[torch.Tensor, torch.Tensor]:
        """(actions (B, A, 3), bends (B,) bool), round what the team sees (and has seen)."""
        action, bends, seen = self._team(st, self._memory())
        if self.memory:
            self.seen.update(seen)
        return action, bends

    def waypoint(self, st: State) -> torch.Tensor:
        """Where the MacGuffin is pushed first, round what the team sees (and has seen, without
        remembering this view). Shape: (2, B)."""
        g, _ = self._view(st, self._memory())
        return path.waypoint(st.poly_pos[:, 0], st.level.goal_pos, g["centre"], g["offset"], g["node"], g["node_dist"])


def detour_policy(cfg: SimConfig, clearance: float = DETOUR_CLEARANCE,
                  ant_clearance: float = DETOUR_ANT_CLEARANCE) -> Policy:
    """The push round the barriers (`Detour`), as a Policy."""
    return Detour(cfg, clearance, ant_clearance)


REFERENCES = ("scripted", "detour", "detour-view", "detour-memory", "random")
"""The policies that play without a checkpoint (`hive.py eval --policy`, `replay --policy`)."""


def reference_policy(name: str, cfg: SimConfig, seed: int = 0, compile: bool = False) -> Policy:
    """One of REFERENCES by name: the straight push, the push round the barriers (from the
    level, or from what the team sees now or has seen this episode: `TeamDetour`, its
    steering compiled with ``compile``), or random actions from a generator of ``seed``."""
    if name not in REFERENCES:
        raise ValueError(f"policy = {name!r} is not one of {', '.join(REFERENCES)}.")
    if name == "random":
        return random_policy(seed)
    if name in ("detour-view", "detour-memory"):
        return TeamDetour(cfg, memory=name == "detour-memory", compile=compile)
    return scripted_policy(cfg) if name == "scripted" else detour_policy(cfg)


ACTIONS = ("mean", "expected", "sample")
"""How a trained actor's Gaussian N(m, s^2) becomes the action (the world clips to [-1, 1]):
'mean' is the protocol's greedy m; 'expected' the mean of the action the world executes,
E[clip(a, -1, 1)] per dimension (deterministic; clip(m) as s -> 0, 2 Phi(m / s) - 1 as
s -> inf); 'sample' draws a ~ N(m, s^2) as in training. For an actor with discrete actions
(`nets.distribution.AntCategorical`): 'mean' takes the most likely bucket of each
categorical, 'expected' the mean executed action, 'sample' draws as in training."""


def clipped_gaussian_mean(m: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
    """E[clip(X, -1, 1)] for X ~ N(m, s^2), elementwise (s > 0, broadcast with m).

    With a = (-1 - m) / s and b = (1 - m) / s: P(X < -1) = Phi(a), P(X > 1) = Phi(-b), and
    the part in between contributes m (Phi(b) - Phi(a)) + s (phi(a) - phi(b)).
    """
    a, b = (-1 - m) / s, (1 - m) / s
    Pa, Pb = torch.special.ndtr(a), torch.special.ndtr(b)
    pdf = lambda z: torch.exp(-0.5 * z * z) * 0.3989422804014327  # noqa: E731  standard normal density
    return torch.special.ndtr(-b) - Pa + m * (Pb - Pa) + s * (pdf(a) - pdf(b))


COMMANDS = ("own", "shuffled", "mean")
"""Which team command a HIVE actor's ants act on, a test of whether they use it: 'own' (the
protocol) their team's; 'shuffled' world b's ants get world b - 1's (rolled by one world: a
command from another level at the same step, with the commands' spread kept; a world whose
protocol episode has ended plays on and still lends its command); 'mean' the average over the
worlds of this step (the spread removed)."""


class CommandError(ValueError):
    """A command intervention the actor cannot take (an unknown one, or no team command)."""


def lacks_team_command(actor) -> str | None:
    """What the actor is if it has no team command ('the joint MLP baseline', 'a HIVE model
    without pooling'), for refusals; None for a HIVE actor with pooling."""
    if not hasattr(actor, "head_cmd"):
        return "the joint MLP baseline"
    return "a HIVE model without pooling" if getattr(actor, "pooling_name", None) == "none" else None


def intervene_command(actor, command: str):
    """Make a HIVE actor's ants act on another command (see COMMANDS) by rewriting the output of
    its head_cmd, the command's part of every ant's head (linear and bias-free, so this is the
    same as rewriting the command; for the recurrent model, the hive mind's c_{t-1}).

    Returns:
        The hook's handle (``.remove()`` restores the actor), or None for 'own'.
    """
    if command not in COMMANDS:
        raise CommandError(f"command = {command!r} is not one of {', '.join(COMMANDS)}.")
    if command == "own":
        return None
    if what := lacks_team_command(actor):
        raise CommandError(f"command = {command!r} needs a team command, and {what} has none; use 'own'.")

    def hook(module, inputs, out: torch.Tensor) -> torch.Tensor:  # out (B, W), rollout mode
        if out.dim() != 2:
            raise RuntimeError(f"intervene_command is for one rollout step of B worlds (a (B, W) command), "
                               f"not a batch of shape {tuple(out.shape)} such as PPO's update passes.")
        if command == "shuffled":
            return out.roll(1, dims=0)
        return out.mean(0, keepdim=True).expand_as(out)

    return actor.head_cmd.register_forward_hook(hook)


def actor_policy(actor, actions: str = "mean", seed: int = 0) -> Policy:
    """A trained actor (ppo.checkpoint.load_policy) playing by ``actions`` (see ACTIONS);
    'sample' draws its noise from a generator of ``seed`` on the observations' device."""
    if actions not in ACTIONS:
        raise ValueError(f"actions = {actions!r} is not one of {', '.join(ACTIONS)}.")
    gen: list[torch.Generator] = []

    discrete = isinstance(actor.distribution, AntCategorical)

    def act(obs: TensorDict, st: State) -> torch.Tensor:
        B, A = obs["mask"].shape
        if actions != "mean" and discrete:
            actor(obs, stochastic_output=True)  # sets the distribution; its own draw is not used
            if not gen:
                gen.append(torch.Generator(device=obs["mask"].device).manual_seed(seed))
            dist = actor.distribution
            return (dist.mean if actions == "expected" else dist.sample(generator=gen[0])).view(B, A, 3)
        mean = actor(obs).view(B, A, 3)
        if actions == "mean":
            return mean
        std = actor.distribution.clamped_std().to(mean.dtype)  # (3,)
        if actions == "expected":
            return clipped_gaussian_mean(mean, std)
        if not gen:
            gen.append(torch.Generator(device=mean.device).manual_seed(seed))
        return mean + std * torch.randn(mean.shape, generator=gen[0], device=mean.device, dtype=mean.dtype)
    return act
