"""Where a trained model's failed episodes end: a breakdown over the paper's protocol.

    python scripts/failures.py --ckpt results/checkpoints/hive.pt [--ants 5 --episodes 1000 --seed 5 --json]

Plays the protocol (`eval.protocol.run_episodes`: greedy actions, the first episode in every
world, evaluation seed 5 by default) and, for each world that times out, looks at the state
one step before the end (after max_steps - 1 steps; 300 steps before that for the motion):
- against a border: the MacGuffin's bounding box (rotation included) within 0.3 of a wall;
- against a barrier: that box within 0.5 of a barrier;
- static: the MacGuffin moved less than 1 unit over those 300 steps;
- ants near: active ants within 3 of the MacGuffin's centre.
Over all levels: success with the start line open or blocked (`sim.levels.start_line_blocked`),
and on blocked ones by the length of the longest barrier across the line.
"""

from __future__ import annotations

import argparse
import json

import torch

from eval.policies import actor_policy
from eval.protocol import evaluation_config, run_episodes
from ppo.checkpoint import load_policy
from sim import geometry
from sim.env import HiveEnv
from sim.levels import start_line_crossings

LENGTH_BINS = (5, 10, 15, 20, 25, 30.01)  # barrier lengths, the paper's U(5, 30)
LOOK_BACK = 300  # steps over which "static" is judged


def breakdown(ckpt: str, ants: int, episodes: int, seed: int, compile: bool = True) -> dict:
    actor, _, trained = load_policy(ckpt, ants)
    cfg = evaluation_config(trained, ants, seed)
    T = cfg.max_steps
    if T <= LOOK_BACK:
        raise ValueError(f"max_steps = {T} is too short for this breakdown: it needs more than {LOOK_BACK} steps.")
    level = HiveEnv(cfg, episodes).sim.state.level  # the levels run_episodes will play (a pure function of ids)
    K0 = 1 + cfg.num_cubes
    bar_pos, bar_half, bar_on = level.poly_pos[:, K0:], level.poly_local[:, K0:].abs().amax(2), level.poly_active[K0:]
    crosses = start_line_crossings(cfg, level)  # (M, B)
    block_len = torch.where(crosses, 2 * bar_half.amax(0), 0.0).amax(0)  # (B,) the longest one across it

    snap = {}

    def watch(t, st):
        if t in (T - 1 - LOOK_BACK, T - 1):
            snap[t] = (st.poly_pos[:, 0].clone(), st.poly_rot[:, 0].clone(), st.ant_pos.clone(), st.ant_active.clone())

    ep = run_episodes(actor_policy(actor), cfg, episodes, compile=compile, progress=False, reset=actor.reset,
                      watch=watch)
    success, blocked = ep.success, ep.start_blocked
    assert torch.equal(blocked, crosses.any(0))  # the same levels
    mg, rot, ant_pos, active = snap[T - 1]
    reach = cfg.macguffin_size / 2 * (rot[0].abs() + rot[1].abs())  # (B,) half side of its bounding box
    wall_gap = cfg.arena_half - mg.abs().amax(0) - reach
    gaps = geometry.aabb_gap(mg[:, None], reach[None, None].expand(2, 1, -1), bar_pos, bar_half)  # (M, B)
    bar_gap = torch.where(bar_on, gaps, torch.inf).amin(0)
    moved = torch.linalg.vector_norm(mg - snap[T - 1 - LOOK_BACK][0], dim=0)
    near = ((torch.linalg.vector_norm(ant_pos - mg[:, None], dim=0) < 3.0) & active).sum(0)
    fail = ~success

    def rate(sel):
        return float(success[sel].float().mean()) if sel.any() else None

    def count(sel):
        return int((sel & fail).sum())
    return {
        "checkpoint": ckpt, "ants": ants, "episodes": episodes, "seed": seed,
        "success_rate": float(success.float().mean()), "failures": int(fail.sum()),
        "start_line": {name: {"levels": int(sel.sum()), "success_rate": rate(sel), "failures": count(sel)}
                       for name, sel in (("open", ~blocked), ("blocked", blocked))},
        "blocked_by_length": [{"length": [lo, hi], "levels": int(sel.sum()), "success_rate": rate(sel)}
                              for lo, hi in zip(LENGTH_BINS[:-1], LENGTH_BINS[1:])
                              for sel in [blocked & (block_len >= lo) & (block_len < hi)]],
        "failures_against_border": count(wall_gap < 0.3),
        "failures_against_barrier": count(bar_gap < 0.5),
        "failures_static": count(moved < 1.0),
        "failures_static_touching_neither": count((moved < 1.0) & (wall_gap >= 0.3) & (bar_gap >= 0.5)),
        "failures_by_ants_near": [count(near == k) for k in range(ants + 1)],
        "failures_median_goal_distance": float(torch.linalg.vector_norm(mg - level.goal_pos, dim=0)[fail].median())
        if fail.any() else None,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--ckpt", required=True)
    p.add_argument("--ants", type=int, default=5)
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--seed", type=int, default=5)
    p.add_argument("--no-compile", action="store_true", help="step eagerly (slower; no compile wait)")
    p.add_argument("--json", action="store_true")
    a = p.parse_args()
    r = breakdown(a.ckpt, a.ants, a.episodes, a.seed, compile=not a.no_compile)
    if a.json:
        print(json.dumps(r))
        return
    print(f"{a.ckpt}, {a.ants} ants: success {r['success_rate']:.3f}, {r['failures']} failures")
    for name, v in r["start_line"].items():
        print(f"  start line {name}: {v['levels']} levels, success {v['success_rate']}, {v['failures']} failures")
    print("  blocked start line by the longest barrier across it: " + ", ".join(
        f"{b['length'][0]:g}-{b['length'][1]:.0f}: {b['success_rate']} ({b['levels']})" for b in r["blocked_by_length"]))
    for k in ("failures_against_border", "failures_against_barrier", "failures_static",
              "failures_static_touching_neither", "failures_by_ants_near", "failures_median_goal_distance"):
        print(f"  {k.replace('_', ' ')}: {r[k]}")


if __name__ == "__main__":
    main()
