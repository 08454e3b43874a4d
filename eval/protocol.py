"""The paper's evaluation protocol (their infer.py): n worlds in parallel, each running one
episode of up to max_steps (1000) steps with greedy actions on held-out levels.

A world succeeds the first time its MacGuffin's centre enters the goal; its time left is
(max_steps - steps taken) / max_steps. Reported: success rate, worlds completed (k / n),
average time left over the successful worlds, mean final distance and progress.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import torch
from tqdm import tqdm

from ppo.train import TRAIN_SEED_LIMIT
from eval.policies import Policy, actor_policy, intervene_command
from sim.config import SimConfig
from sim.env import HiveEnv
from sim.levels import start_line_blocked

EVAL_SEED_BASE = TRAIN_SEED_LIMIT
"""Evaluation seed s plays the levels of seed EVAL_SEED_BASE + s; training seeds lie below it."""


def eval_level_seed(seed: int) -> int:
    """The level seed evaluation seed ``seed`` plays: never one a training run can use."""
    if seed < 0:
        raise ValueError(f"evaluation seed {seed} is invalid: it must be >= 0.")
    return EVAL_SEED_BASE + seed


@dataclass(frozen=True)
class Episodes:
    """Per-world outcome of the first episode. Every field has shape (n,)."""

    success: torch.Tensor  # bool, reached the goal within max_steps
    steps: torch.Tensor  # int64, steps the episode took (max_steps when it timed out)
    final_distance: torch.Tensor  # float, MacGuffin-to-goal distance at its end
    progress: torch.Tensor  # float, 1 - d_end / d_0
    barriers: torch.Tensor | None = None  # int64, barriers in the level (for failure analysis)
    start_blocked: torch.Tensor | None = None  # bool, a barrier across the start line (sim.levels.start_line_blocked)

    def to_rows(self) -> list[dict]:
        none = [None] * len(self.success)
        bars = self.barriers.tolist() if self.barriers is not None else none
        blocked = self.start_blocked.tolist() if self.start_blocked is not None else none
        return [{"world": i, "success": bool(s), "steps": int(n), "final_distance": float(d), "progress": float(p),
                 "barriers": b, "start_blocked": k}
                for i, (s, n, d, p, b, k) in enumerate(zip(self.success.tolist(), self.steps.tolist(),
                                                           self.final_distance.tolist(), self.progress.tolist(), bars,
                                                           blocked))]


def summarize(ep: Episodes, max_steps: int) -> dict:
    """The paper's numbers from per-world outcomes."""
    n = int(ep.success.numel())
    k = int(ep.success.sum())
    time_left = (max_steps - ep.steps.float()) / max_steps
    return {
        "success_rate": k / n if n else 0.0,
        "completed": k,
        "episodes": n,
        "avg_time_left": float(time_left[ep.success].mean()) if k else 0.0,
        "mean_final_distance": float(ep.final_distance.float().mean()) if n else 0.0,
        "mean_progress": float(ep.progress.float().mean()) if n else 0.0,
        **({"by_barriers": {str(b): {"episodes": int((ep.barriers == b).sum()),
                                     "success_rate": float(ep.success[ep.barriers == b].float().mean())}
                            for b in sorted(set(ep.barriers.tolist()))}} if ep.barriers is not None else {}),
        **({"by_start_line": {name: {"episodes": int(sel.sum()), "success_rate": float(ep.success[sel].float().mean())}
                              for name, sel in (("open", ~ep.start_blocked), ("blocked", ep.start_blocked))
                              if sel.any()}}
           if ep.start_blocked is not None else {}),
    }


@torch.inference_mode()
def run_episodes(policy: Policy, sim: SimConfig, episodes: int, device: str | torch.device = "cpu",
                 compile: bool = False, progress: bool = True, reset=None, active: int | None = None,
                 watch=None) -> Episodes:
    """Play one episode in each of ``episodes`` parallel worlds (sim already set to the
    evaluation levels, team size and conditions).

    Args:
        policy: (obs, state) -> actions (B, A, 3); `eval.policies.actor_policy` for a trained
            actor.
        reset: called as reset() at the start and reset(done) after each step (a recurrent
            actor's `reset`), if given.
        active: play with only the first ``active`` of the sim's ant slots (the rest masked
            out): one compiled step then serves every team size up to sim.num_ants. The
            active ants start where a sim of ``active`` slots puts them (same level draws).
        watch: called as watch(t, state) before step t (0-based), if given: a hook for
            analyses of the state (scripts/failures.py).
    """
    env = HiveEnv(sim, episodes, device=device, compile=compile)
    if active is not None:
        if not 1 <= active <= sim.num_ants:
            raise ValueError(f"active = {active} is invalid: it must be in 1..{sim.num_ants} (the ant slots).")
        env.sim.set_active(torch.arange(sim.num_ants, device=env.device).expand(episodes, -1) < active)
    n, T = episodes, sim.max_steps
    start_dist = env.sim.state.level.start_dist.clone()
    barriers = env.sim.state.level.poly_active[1 + sim.num_cubes:].sum(0)
    start_blocked = start_line_blocked(sim, env.sim.state.level)
    open_ = torch.ones(n, dtype=torch.bool, device=env.device)  # first episode still running
    success = torch.zeros(n, dtype=torch.bool, device=env.device)
    steps = torch.full((n,), T, dtype=torch.long, device=env.device)
    prog = torch.zeros(n, device=env.device)
    reset = reset or (lambda done=None: None)
    reset()
    obs = env.get_observations()
    for t in tqdm(range(T), desc=f"eval {n} episodes x {sim.num_ants} ants", disable=not progress, unit="step"):
        if watch is not None:
            watch(t, env.sim.state)
        out = env.sim.step(policy(obs, env.sim.state))
        obs = env.get_observations()
        ended = open_ & out.done
        success |= ended & out.terminated
        steps = torch.where(ended, out.episode_length, steps)
        prog = torch.where(ended, out.final_progress, prog)
        open_ &= ~out.done
        reset(out.done)
    return Episodes(success=success.cpu(), steps=steps.cpu(), final_distance=(start_dist * (1 - prog)).cpu(),
                    progress=prog.cpu(), barriers=barriers.cpu(), start_blocked=start_blocked.cpu())


def evaluation_config(trained: SimConfig, num_ants: int, seed: int, barriers: int | None = None,
                      min_barriers: int | None = None, cubes: int | None = None,
                      ant_force: float | None = None, ant_mass: float | None = None) -> SimConfig:
    """The world an evaluation plays: the trained world with ``num_ants`` ants, all active,
    on the held-out levels of ``seed``, always at the paper's difficulty (no curriculum, no
    extra blocking barriers) and with the paper's straight-line progress;
    optionally with other barrier or cube counts (generalisation probes) or another force per
    ant (a team of A ants pushes with at most A x ``ant_force``: a probe of whether more ants
    help by their force or by where they are) or mass per ant. Ants start each step at rest
    (``zero_ant_velocity``), so their speed scales with ``ant_force / ant_mass``: scaling both
    by one factor gives more push at the trained speed."""
    changes = {"num_ants": num_ants, "min_active_ants": None, "seed": eval_level_seed(seed),
               "goal_distance_scale": 1.0, "ant_spawn_radius": None,
               "progress_distance": "straight", "blocking_barrier": 0.0}
    if barriers is not None:
        changes.update(max_barriers=barriers, min_barriers=min(trained.min_barriers, barriers))
    if min_barriers is not None:
        changes["min_barriers"] = min_barriers
    if cubes is not None:
        changes["num_cubes"] = cubes
    if ant_force is not None:
        changes["ant_force"] = ant_force
    if ant_mass is not None:
        changes["ant_mass"] = ant_mass
    return trained.replace(**changes)


def evaluate_checkpoint(path: str | Path, num_ants: int | None, episodes: int, seed: int,
                        device: str | torch.device = "cpu", compile: bool = False, progress: bool = True,
                        slots: int | None = None, actions: str = "mean", command: str = "own",
                        **conditions) -> tuple[dict, Episodes]:
    """The protocol for one checkpoint and team size (None: as trained).

    With ``slots`` (>= the team size; HIVE models only) the world has that many ant slots
    and only the team's are active, so evaluating many team sizes compiles one step.
    ``actions`` (eval.policies.ACTIONS): the protocol's greedy 'mean', or 'expected' or
    'sample' (noise seeded by ``seed``). ``command`` (eval.policies.COMMANDS, HIVE models with
    pooling): the team's own command (the protocol), another world's ('shuffled') or the mean
    over the worlds ('mean'), a test of whether the ants use it.

    Returns:
        (summary with ants, model, pooling and seed added, per-world episodes).
    """
    from ppo.checkpoint import load_policy

    actor, model, trained = load_policy(path, slots or num_ants, device)
    intervene_command(actor, command)
    team = trained.num_ants if num_ants is None else num_ants
    sim = evaluation_config(trained, slots or team, seed, **conditions)
    ep = run_episodes(actor_policy(actor, actions, seed), sim, episodes, device, compile, progress=progress,
                      reset=actor.reset, active=team if slots else None)
    return {"ants": team, "model": model.model, "pooling": model.pooling, "seed": seed,
            "actions": actions, **({"command": command} if command != "own" else {}), **{k: v for k, v in conditions.items() if v is not None},
            **summarize(ep, sim.max_steps)}, ep


def write_rows(path: str | Path, rows: list[dict]) -> None:
    """Per-episode results as JSON lines."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text("".join(json.dumps(r) + "\n" for r in rows))
