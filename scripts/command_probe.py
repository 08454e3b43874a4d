"""What does the team's command carry? Linear probes of the command, and where the attention looks.

    python scripts/command_probe.py [--worlds 256] [--every 10] [--jsonl FILE] NAME=CHECKPOINT [NAME=CHECKPOINT ...]

Each checkpoint plays the protocol's first ``--worlds`` held-out levels (greedy actions, its
trained team size), and every ``--every`` steps of each world's first episode records:

- the command the ants act on (`HiveModel.last_command`: the pooled and refined messages, or the
  hive mind's c_{t-1}; for a recurrent model step 0 is left out, where c_{-1} is zero in every
  world), and, as a baseline, the mean of the active ants' raw observations;
- for a recurrent model, also the LSTM's cell state of the same step (the memory c_{t-1} is read
  out of, as the gated tanh of it), which the ants never see;
- facts about the world, none of which any single ant observes directly (TARGETS);
- the weight each ant's message got in the pooling (`last_attention`, the mean over heads; for a
  recurrent model this step's pooling, which feeds c_t, one step after the recorded c_{t-1}), with
  each ant's distance to the MacGuffin and whether it stands on its pushing side.

A ridge regression fitted on the even worlds and scored on the odd ones gives, per fact, the share
of its variance the command explains linearly (R^2 on held-out levels; at most 0 for a constant command),
beside the share the mean observation explains. Its penalty is chosen per fact from RIDGES inside the
even worlds (fitted on those of id 0 mod 4, checked on those of id 2 mod 4), never on the scored ones. The attention is summarised by its entropy over
log(active ants) (1: every ant weighed alike; each row's weights are first scaled to sum to 1,
which max pooling's shares of the maxima need not), how often the heaviest ant is the one nearest the
MacGuffin (chance: 1 / ants), and the weight of the ants pushing it relative to the rest.

One fact needs a memory: on the rows where no barrier across the MacGuffin's line to the goal has
been in the team's sight for the last GAP steps (`sim.lidar.seen_barriers`, tracked every step),
whether one that stands there was seen earlier in the episode (`memory_facts`). What the team sees
now cannot tell it; a command that explains it beyond what the non-recurrent commands and the mean
observation do carries a memory of the barriers.

Prints three markdown tables (the probes, the memory probe, the attention), and for recurrent
checkpoints a fourth: the same probes of the cell state; --jsonl also writes one JSON line per
checkpoint. HIVE checkpoints with pooling only.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
from pathlib import Path

import torch

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from eval.policies import CommandError, actor_policy, lacks_team_command  # noqa: E402
from eval.protocol import evaluation_config, run_episodes  # noqa: E402
from ppo.checkpoint import CheckpointError, load_policy  # noqa: E402
from sim.config import SimConfig  # noqa: E402
from sim import lidar, physics  # noqa: E402
from sim.levels import start_line_blocked, start_line_crossings  # noqa: E402
from sim.state import State  # noqa: E402

NEAR = 3.0
"""An ant within this distance of the MacGuffin's centre is at it (as scripts/failures.py counts)."""
TARGETS = ("goal_distance", "line_blocked", "speed", "ants_at_macguffin", "goal_dir_x", "goal_dir_y", "time")
"""goal_distance: MacGuffin to goal / 40; line_blocked: a barrier stands across the straight line
from the MacGuffin to the goal now (1 or 0); speed: the MacGuffin's speed; ants_at_macguffin: the
share of active ants within NEAR of it; goal_dir_x, _y: the unit vector from the MacGuffin to the
goal, world frame; time: steps taken / max steps."""
RIDGE = 1e-3
"""Ridge penalty per sample on standardised inputs, where one is not chosen."""
RIDGES = (1e-3, 1e-2, 1e-1, 1.0, 10.0)
"""The penalties `fit_r2` chooses from. A fixed 1e-3 overfitted the recurrent commands: the hive
mind's saturated units vary by 1e-8 to 1e-6 on the fitting rows, standardising blows them up,
and the held-out R^2 fell to -3.3 on one fact where a penalty of 1e-2 or more gives about 0."""
GAP = 10
"""The memory probe's rows: no barrier across the line in sight for this many steps (now included),
so that a recurrent command c_{t-1}, made one step before, cannot have seen it either."""


def world_facts(cfg: SimConfig, st: State) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """TARGETS per world (B, len(TARGETS)), each ant's distance to the MacGuffin (B, A) and
    whether it is at the MacGuffin on its far side from the goal, where it pushes goalwards (B, A)."""
    mg, goal = st.poly_pos[:, 0], st.level.goal_pos  # (2, B)
    to_goal = goal - mg
    dist = torch.linalg.vector_norm(to_goal, dim=0)
    unit = to_goal / dist.clamp_min(1e-6)
    blocked = start_line_blocked(cfg, dataclasses.replace(st.level, poly_pos=st.poly_pos)).float()
    rel = st.ant_pos - mg[:, None]  # (2, A, B)
    ant_d = torch.linalg.vector_norm(rel, dim=0)  # (A, B)
    active = st.ant_active
    at = (ant_d < NEAR) & active
    behind = at & ((rel * unit[:, None]).sum(0) < 0)
    speed = torch.linalg.vector_norm(st.poly_vel[:, 0], dim=0)
    share_at = at.sum(0) / active.sum(0).clamp_min(1)
    facts = torch.stack([dist / (2 * cfg.arena_half), blocked, speed, share_at, unit[0], unit[1],
                         st.step_count.float() / cfg.max_steps], dim=1)
    return facts, ant_d.T, behind.T


def memory_facts(cfg: SimConfig, st: State, last_seen: torch.Tensor, t: int) -> tuple[torch.Tensor, torch.Tensor]:
    """The memory probe's rows and target at step ``t``, given the last step each barrier was in
    the team's sight (``last_seen`` (M, B), -1 for never; this step's sightings included).

    Returns:
        rows: no barrier across the MacGuffin's line to the goal now was in sight in the last GAP
            steps (B,) bool;
        target: a barrier across the line now was seen before them (B,) float.
    """
    across = start_line_crossings(cfg, dataclasses.replace(st.level, poly_pos=st.poly_pos))  # (M, B)
    recent = last_seen > t - GAP
    rows = ~(across & recent).any(0)
    target = (across & (last_seen >= 0) & ~recent).any(0)
    return rows, target.float()


def collect(ckpt: str, worlds: int, seed: int, every: int, compile: bool = True) -> dict[str, torch.Tensor]:
    """Play the first ``worlds`` evaluation levels and record, every ``every`` steps of each
    world's first episode, the command, the mean observation, TARGETS and the pooling's weights.

    Returns:
        command (N, W), obs_mean (N, D), facts (N, len(TARGETS)), attention, ant_distance,
        pushing and mask (N, A), world (N,), and the memory probe's memory_rows (N,) bool and
        remembered (N,) (`memory_facts`): one row per world and recorded step; for a recurrent
        model also cell (N, W), the LSTM's cell state that went with the command (the one the
        step began from, as the command is the hidden state it began from).
    """
    actor, _, trained = load_policy(ckpt)
    if what := lacks_team_command(actor):
        raise CommandError(f"checkpoint {ckpt} is {what}, which has no team command to probe.")
    cfg = evaluation_config(trained, trained.num_ants, seed)
    act = actor_policy(actor)
    rows: dict[str, list[torch.Tensor]] = {k: [] for k in ("command", "obs_mean", "facts", "attention",
                                                            "ant_distance", "pushing", "mask", "world",
                                                            "memory_rows", "remembered")}
    if actor.is_recurrent:
        rows["cell"] = []
    clock = [0]
    last_seen = [torch.empty(0)]

    def policy(obs, st):
        state = actor.hidden_state if actor.is_recurrent else None  # (h_{t-1}, c_{t-1}), None at step 0
        out = act(obs, st)  # sets the actor's last_command and last_attention for this state
        t = clock[0]
        clock[0] += 1
        seen = lidar.seen_barriers(cfg, st, physics.polygon_geometry(st))[2]  # (M, B), every step
        if t == 0:
            last_seen[0] = torch.full(seen.shape, -1, dtype=torch.long, device=seen.device)
        last_seen[0] = torch.where(seen, t, last_seen[0])  # first episodes only are recorded: no reset needed
        if t % every == 0 and (t > 0 or not actor.is_recurrent):  # a recurrent c_{-1} is zero everywhere
            keep = st.step_count == t  # the world is still in its first episode
            mask = obs["mask"].bool()
            facts, ant_d, pushing = world_facts(cfg, st)
            memory_rows, remembered = memory_facts(cfg, st, last_seen[0], t)
            m = mask.float()
            obs_mean = (obs["ants"] * m[..., None]).sum(1) / m.sum(1, keepdim=True).clamp_min(1)
            for k, v in (("command", actor.last_command), ("obs_mean", obs_mean), ("facts", facts),
                         ("attention", actor.last_attention), ("ant_distance", ant_d), ("pushing", pushing),
                         ("mask", mask), ("world", torch.arange(len(keep), device=keep.device)),
                         ("memory_rows", memory_rows), ("remembered", remembered),
                         *((("cell", state[1][-1]),) if state is not None else ())):
                v = v[keep].cpu()
                rows[k].append(v.float() if v.is_floating_point() else v)  # a bf16 command as fp32
        return out

    run_episodes(policy, cfg, worlds, compile=compile, progress=False, reset=actor.reset)
    return {k: torch.cat(v) for k, v in rows.items()}


def ridge_r2(x: torch.Tensor, y: torch.Tensor, train: torch.Tensor, ridge: float = RIDGE) -> torch.Tensor:
    """R^2 on the rows not in ``train`` of a ridge regression of y (N, K) on x (N, F) fitted on
    the rows in ``train`` (inputs standardised on them; inputs with a std below 1e-5 there are dropped).
    Each target's R^2 uses its own held-out mean; a target constant on the held-out rows gets NaN."""
    x, y = x.double(), y.double()
    xt, yt, xv, yv = x[train], y[train], x[~train], y[~train]
    mu, sd = xt.mean(0), xt.std(0)
    live = sd > 1e-5  # float rounding of a constant input is far below this; O(0.01-10) inputs vary far above it
    zt, zv = (xt[:, live] - mu[live]) / sd[live], (xv[:, live] - mu[live]) / sd[live]
    ym = yt.mean(0)
    if zt.shape[1]:
        gram = zt.T @ zt + ridge * len(zt) * torch.eye(zt.shape[1], dtype=zt.dtype)
        pred = zv @ torch.linalg.solve(gram, zt.T @ (yt - ym)) + ym
    else:
        pred = ym.expand_as(yv)
    sst = ((yv - yv.mean(0)) ** 2).sum(0)
    r2 = 1 - ((yv - pred) ** 2).sum(0) / sst
    return torch.where(sst > 0, r2, torch.nan).float()


def fit_r2(x: torch.Tensor, y: torch.Tensor, world: torch.Tensor, grid: tuple[float, ...] = RIDGES) -> tuple[torch.Tensor, torch.Tensor]:
    """`ridge_r2` fitted on the even worlds and scored on the odd ones, each target's penalty
    chosen from ``grid`` by the R^2 of a fit on the worlds of id 0 mod 4 scored on those of id 2 mod 4.

    Returns:
        r2 (K,) on the odd worlds, and the penalty chosen per target (K,).
    """
    train = world % 2 == 0
    inner = world[train] % 4 == 0
    checks = torch.stack([ridge_r2(x[train], y[train], inner, lam) for lam in grid])  # (G, K)
    best = torch.nan_to_num(checks, nan=-math.inf).argmax(0)  # (K,)
    scores = torch.stack([ridge_r2(x, y, train, lam) for lam in grid])  # (G, K)
    lams = torch.tensor(grid, dtype=torch.float64)[best]
    return scores.gather(0, best[None])[0], lams


def attention_stats(weights: torch.Tensor, mask: torch.Tensor, ant_distance: torch.Tensor,
                    pushing: torch.Tensor) -> dict[str, float]:
    """Summaries of the pooling's weights (N, A) over the rows with at least two active ants.

    entropy: the entropy of the weights (scaled to sum to 1 per row) over log(active ants),
    averaged (1: all alike);
    nearest_heaviest: share of rows whose heaviest ant is the one nearest the MacGuffin, and
    chance, the same share for a uniformly random pick (mean of 1 / active ants);
    pushing_weight: over the rows with both pushing and other active ants, the mean weight of a
    pushing ant over the mean weight of another (1: no preference)."""
    n = mask.sum(1)
    rows = n >= 2
    w, m, d, p = weights[rows].double(), mask[rows], ant_distance[rows], pushing[rows] & mask[rows]
    n = n[rows].double()
    w = w / w.sum(1, keepdim=True).clamp_min(1e-30)  # max pooling's shares of the maxima need not sum to 1
    ent = -(torch.where(w > 0, w * w.clamp_min(1e-30).log(), 0.0)).sum(1) / n.log()
    heavy = w.masked_fill(~m, -1.0).argmax(1)
    nearest = d.masked_fill(~m, math.inf).argmin(1)
    both = p.any(1) & (m & ~p).any(1)
    pw = (w * p).sum(1) / p.sum(1).clamp_min(1)
    ow = (w * (m & ~p)).sum(1) / (m & ~p).sum(1).clamp_min(1)
    return {"rows": int(rows.sum()), "entropy": float(ent.mean()),
            "nearest_heaviest": float((heavy == nearest).double().mean()), "chance": float((1 / n).mean()),
            "pushing_rows": int(both.sum()),
            "pushing_weight": float(pw[both].mean() / ow[both].mean()) if both.any() else math.nan}


def probe(ckpt: str, worlds: int = 256, seed: int = 5, every: int = 10, compile: bool = True) -> dict:
    """`collect`, then the held-out R^2 per target from the command and from the mean
    observation (`fit_r2`: fitted on even worlds, scored on odd ones), and `attention_stats`; for a
    recurrent model also from the cell state (``r2_cell``, and the memory probe's ``r2_cell``).
    ``command_std_over_obs_mean_std``: the command's std over the samples, averaged over its units,
    over the same of the mean observation (0 for a constant command; not training's command_spread)."""
    r = collect(ckpt, worlds, seed, every, compile)
    inputs = ("command", "obs_mean", "cell") if "cell" in r else ("command", "obs_mean")
    fits = {k: fit_r2(r[k], r["facts"], r["world"]) for k in inputs}
    ratio = r["command"].std(0).mean() / r["obs_mean"].std(0).mean()
    m = r["memory_rows"]
    y = r["remembered"][m, None]
    memory = {"rows": int(m.sum()), "positive": float(y.mean()) if len(y) else math.nan, "gap": GAP,
              **{f"r2_{k}": float(fit_r2(r[k][m], y, r["world"][m])[0][0]) if len(y) else math.nan for k in inputs}}
    return {"checkpoint": ckpt, "worlds": worlds, "seed": seed, "every": every, "samples": len(r["world"]),
            "command_std_over_obs_mean_std": float(ratio),
            **{f"r2_{k}": dict(zip(TARGETS, map(float, fits[k][0]))) for k in inputs},
            "ridge_command": dict(zip(TARGETS, map(float, fits["command"][1]))), "memory": memory,
            "attention": attention_stats(r["attention"], r["mask"], r["ant_distance"], r["pushing"])}


def markdown(rows: list[dict]) -> str:
    head = ["checkpoint"] + [f"{t} R² (obs mean)" for t in TARGETS]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        lines.append("| " + " | ".join([f"`{r['name']}`"] + [f"{r['r2_command'][t]:.2f} ({r['r2_obs_mean'][t]:.2f})"
                                                           for t in TARGETS]) + " |")
    lines += ["", f"| checkpoint | a barrier across the line, out of sight {GAP} steps, seen before: R² (obs mean) | "
              "rows | share seen before |", "|---|---|---|---|"]
    for r in rows:
        m = r["memory"]
        lines.append(f"| `{r['name']}` | {m['r2_command']:.2f} ({m['r2_obs_mean']:.2f}) | {m['rows']} | {m['positive']:.3f} |")
    lines += ["", "| checkpoint | entropy / log A | heaviest = nearest (chance) | pushing ant's weight / other's |",
              "|---|---|---|---|"]
    for r in rows:
        a = r["attention"]
        lines.append(f"| `{r['name']}` | {a['entropy']:.3f} | {a['nearest_heaviest']:.3f} ({a['chance']:.3f}) | "
                     f"{a['pushing_weight']:.2f} |")
    cells = [r for r in rows if "r2_cell" in r]
    if cells:
        head = ["recurrent checkpoint"] + [f"{t} R², cell (command)" for t in TARGETS] + ["barrier seen before, cell (command)"]
        lines += ["", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for r in cells:
            lines.append("| " + " | ".join([f"`{r['name']}`"] + [f"{r['r2_cell'][t]:.2f} ({r['r2_command'][t]:.2f})" for t in TARGETS]
                                           + [f"{r['memory']['r2_cell']:.2f} ({r['memory']['r2_command']:.2f})"]) + " |")
    return "\n".join(lines)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("ckpts", nargs="+", metavar="NAME=CHECKPOINT")
    p.add_argument("--worlds", type=int, default=256)
    p.add_argument("--every", type=int, default=10)
    p.add_argument("--seed", type=int, default=5)
    p.add_argument("--jsonl", help="also write one JSON line per checkpoint to this file (rewritten)")
    p.add_argument("--no-compile", action="store_true")
    a = p.parse_args()
    if a.worlds < 4 or a.every < 1:
        p.error(f"--worlds {a.worlds} / --every {a.every}: need at least 4 worlds (two to fit, two to score) and every >= 1.")
    pairs = [c.split("=", 1) if "=" in c else (os.path.basename(c), c) for c in a.ckpts]
    rows = []
    for name, ckpt in pairs:
        try:
            rows.append({"name": name, **probe(ckpt, a.worlds, a.seed, a.every, not a.no_compile)})
        except (CommandError, CheckpointError) as e:  # one sentence; nothing is written
            sys.exit(str(e))
    if a.jsonl:
        Path(a.jsonl).parent.mkdir(parents=True, exist_ok=True)
        Path(a.jsonl).write_text("".join(json.dumps(r) + "\n" for r in rows))
    print(markdown(rows))


if __name__ == "__main__":
    main()
