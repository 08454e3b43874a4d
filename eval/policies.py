"""Policies that play the world: (obs, state) -> actions (B, A, 3). A trained actor acts on
the observation only; the scripted push reads the true state; random ignores both."""

from __future__ import annotations

from typing import Callable

import torch
from tensordict import TensorDict

from nets.distribution import AntCategorical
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


def scripted_policy(cfg: SimConfig) -> Policy:
    """A hand-written push, from the true state: each ant walks round the MacGuffin to a
    spot behind it (on the side away from the goal; ants spread along that side), then
    drives towards the goal, turning to face it. Obstacles are ignored: a baseline for
    open levels and a way to watch the physics, not a solution."""
    back = cfg.macguffin_size / 2 + cfg.ant_radius + 0.4

    def act(obs: TensorDict, st: State) -> torch.Tensor:
        m = st.poly_pos[:, 0][:, None]  # (2, 1, B)
        to_goal = st.level.goal_pos[:, None] - m
        u = to_goal / torch.linalg.vector_norm(to_goal, dim=0).clamp_min(1e-6)  # (2, 1, B) push direction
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
        d = target - st.ant_pos
        d = d / torch.linalg.vector_norm(d, dim=0).clamp_min(1e-6)
        c, s = st.ant_dir  # (A, B)
        fwd, strafe = d[0] * c + d[1] * s, -d[0] * s + d[1] * c
        face = torch.atan2(-u[0] * s + u[1] * c, u[0] * c + u[1] * s)  # goal direction off the heading
        turn = (2 * face).clamp(-1, 1)
        return torch.stack([fwd, strafe, turn], dim=-1).permute(1, 0, 2)  # (B, A, 3)
    return act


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
