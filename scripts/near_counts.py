"""How many polygons are near each ant while a model plays: what a per-ant broad phase must hold.

    python scripts/near_counts.py --ckpt results/checkpoints/hive.pt [--ants 5 --episodes 256 --seed 5 --json]
    python scripts/near_counts.py --scripted [--ants 5 ...]

Plays the protocol's levels (`eval.protocol.run_episodes`: greedy actions, evaluation seed
5) and, at the start of every step, counts for each active ant the polygons whose bounding
box (`physics.bounding_boxes`) is within a reach of its centre (`geometry.aabb_gap`, never
more than the distance to the polygon). An ant can touch a polygon during a step only if
that gap is under about 1.5 at the step's start: its radius 0.5, plus at most about 0.5
that the ant moves in one step (its force from rest over 4 substeps, velocity zeroed after
each step) and about as much for the polygon it meets. So an ant-polygon contact test that took only
each ant's M nearest polygons at the step's start would be exact for every ant-step with at
most M polygons within 1.5; the count within 0.5 is how many it can be touching now. Such a
broad phase was built and measured slower than testing all of them (README "Layout and
speed"). Prints the share of active ant-steps with each count.
"""

from __future__ import annotations

import argparse
import json

import torch

from eval.policies import actor_policy, scripted_policy
from eval.protocol import evaluation_config, run_episodes
from ppo.checkpoint import load_policy
from sim import geometry, physics
from sim.config import SimConfig

REACHES = (0.5, 1.5)


def counts(cfg: SimConfig, episodes: int, policy, reset=None, compile: bool = True) -> dict:
    K = cfg.num_polygons
    hist = {r: torch.zeros(K + 1, dtype=torch.int64) for r in REACHES}

    def watch(t, st):
        cx, cy, hx, hy = physics.bounding_boxes(physics.polygon_geometry(st))
        gap = geometry.aabb_gap(st.ant_pos[:, :, None], torch.zeros(2, 1, 1, 1), torch.stack([cx, cy])[:, None],
                                torch.stack([hx, hy])[:, None])  # (A, K, B)
        for r in REACHES:
            n = ((gap <= r) & st.level.poly_active[None]).sum(1)[st.ant_active]
            hist[r] += torch.bincount(n, minlength=K + 1)

    ep = run_episodes(policy, cfg, episodes, compile=compile, progress=False, reset=reset, watch=watch)
    total = int(hist[REACHES[0]].sum())
    return {"ant_steps": total, "success_rate": float(ep.success.float().mean()),
            "share_by_count": {str(r): [float(c) / total for c in h] for r, h in hist.items()},
            "most": {str(r): int(torch.nonzero(h).max()) for r, h in hist.items()}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ckpt", help="checkpoint to play (or --scripted)")
    ap.add_argument("--scripted", action="store_true", help="play the hand-written push instead")
    ap.add_argument("--ants", type=int, default=5)
    ap.add_argument("--episodes", type=int, default=256)
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    if bool(a.ckpt) == a.scripted:
        ap.error("give exactly one of --ckpt PATH and --scripted")
    if a.scripted:
        cfg = evaluation_config(SimConfig(), a.ants, a.seed)
        out = counts(cfg, a.episodes, scripted_policy(cfg))
    else:
        actor, _, trained = load_policy(a.ckpt, a.ants)
        out = counts(evaluation_config(trained, a.ants, a.seed), a.episodes, actor_policy(actor), reset=actor.reset)
    out = {"policy": "scripted" if a.scripted else a.ckpt, "ants": a.ants, "episodes": a.episodes, "seed": a.seed, **out}
    if a.json:
        print(json.dumps(out))
        return
    print(f"{out['policy']}, {a.ants} ants, {a.episodes} worlds x {evaluation_config(SimConfig(), a.ants, a.seed).max_steps} "
          f"steps: {out['ant_steps']:,} active ant-steps, success {out['success_rate']:.3f}")
    for r, shares in out["share_by_count"].items():
        cells = ", ".join(f"{n}: {100 * s:.3g}%" for n, s in enumerate(shares) if s > 0)
        print(f"  polygons within {r} of an ant's centre: {cells}")


if __name__ == "__main__":
    main()
