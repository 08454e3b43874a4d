"""Whether a HIVE checkpoint's team command is alive: the fraction of its entries that are not
exactly zero, for the actor and the critic, on the first observations of 128 training levels.

    python scripts/command_alive.py results/runs/hive-2ep-discrete/latest.pt [more checkpoints] [--json]

The command is refine(pool(encoder(obs))). With the default refine, whose last layer is
LayerNorm + ReLU, a command that is 0 for every input is dead: no gradient reaches the
encoder, the pooling or refine again, and the ants act on their own observations alone
(README, "The dead command"). `--plain-command` models end refine in a bare Linear. The
recurrent model's command here is refine's output, before its LSTM.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import torch

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from ppo.checkpoint import build_models, configs, load_checkpoint  # noqa: E402
from sim.world import Sim  # noqa: E402


@torch.no_grad()
def alive(path: str, worlds: int = 128) -> dict:
    ckpt = load_checkpoint(path)
    model, _, sim_cfg = configs(ckpt)
    if model.model == "mlp":
        raise SystemExit(f"{path} holds the joint MLP baseline, which has no team command.")
    cfg = sim_cfg.replace(num_ants=5, min_active_ants=None)
    sim = Sim(cfg, worlds)
    actor, critic = build_models(model, cfg.num_ants, cfg.obs_dim)
    actor.load_state_dict(ckpt["actor_state_dict"])
    critic.load_state_dict(ckpt["critic_state_dict"])
    out = {"checkpoint": path, "iteration": ckpt["iter"], "model": model.model, "pooling": model.pooling}
    for name, net in (("actor", actor), ("critic", critic)):
        pooled, _ = net.pool(net.encoder(sim.obs), sim.active)
        out[name] = float((net.refine(pooled) != 0).float().mean())
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoints", nargs="+")
    ap.add_argument("--json", action="store_true", help="one JSON object per checkpoint")
    args = ap.parse_args()
    for path in args.checkpoints:
        r = alive(path)
        print(json.dumps(r) if args.json else
              f"{path} (iteration {r['iteration']}, {r['model']} / {r['pooling']}): command entries not zero: "
              f"actor {r['actor']:.3f}, critic {r['critic']:.3f}", flush=True)


if __name__ == "__main__":
    main()
