"""Which ReLU units of a checkpoint's actor and critic are alive: for every ReLU (or LeakyReLU)
of each block's LayerNorm + ReLU, the share of its units that are above zero for at least one
input, and the share of its entries above zero, over the first observations of 128 training
levels and, with --steps N, the next N steps of the actor's greedy actions there.

    python scripts/live_units.py logs/mlp-2ep/model_100.pt [more checkpoints] [--steps 200] [--json]

A ReLU unit that is zero for every input passes no gradient back, and under LayerNorm + ReLU a
whole layer can die this way: the HIVE command (README, "The dead command"), the hidden layer
of a plain command (RESULTS.md, "The constant command"), the joint MLP's last hidden layer.
For a HIVE actor it also gives the spread over inputs of the command's part of the ants' heads
(`head_cmd`, 0 where the command is constant) beside the own observation's (`head_obs`).
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import torch
import torch.nn as nn

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from ppo.checkpoint import build_models, configs, load_checkpoint  # noqa: E402
from sim.env import HiveEnv  # noqa: E402

ACTIVATIONS = (nn.ReLU, nn.LeakyReLU)


class ReluActivity:
    """Forward hooks on every activation of ``net``, accumulating over the passes made while
    installed: per activation (by module name), units above zero at least once, entries above zero."""

    def __init__(self, net: nn.Module) -> None:
        self.seen: dict[str, torch.Tensor] = {}
        self.positive: dict[str, float] = {}
        self.entries: dict[str, int] = {}
        self.handles = [m.register_forward_hook(self._hook(n)) for n, m in net.named_modules()
                        if isinstance(m, ACTIVATIONS)]

    def _hook(self, name: str):
        def hook(_module, _inputs, y):
            on = (y > 0).reshape(-1, y.shape[-1])
            self.seen[name] = on.any(0) | self.seen.get(name, False)
            self.positive[name] = self.positive.get(name, 0.0) + float(on.sum())
            self.entries[name] = self.entries.get(name, 0) + on.numel()
        return hook

    def close(self) -> dict[str, dict]:
        """Remove the hooks; {name: {"units_alive", "entries_above_zero"}} (shares in [0, 1])."""
        for h in self.handles:
            h.remove()
        return {n: {"units_alive": float(self.seen[n].float().mean()),
                    "entries_above_zero": self.positive[n] / self.entries[n]} for n in self.seen}


class Spread:
    """Forward hooks on the named modules of ``net``, accumulating over the passes made while
    installed: per module, the std over inputs of each output unit averaged over the units, and
    the rms of the outputs. A HIVE actor's ``head_cmd`` is the command's part of every ant's head:
    its std is 0 where the command is the same for every input."""

    def __init__(self, net: nn.Module, names: tuple[str, ...]) -> None:
        self.sums: dict[str, list] = {}
        mods = dict(net.named_modules())
        self.handles = [mods[n].register_forward_hook(self._hook(n)) for n in names if n in mods]

    def _hook(self, name: str):
        def hook(_module, _inputs, y):
            y = y.detach().double().reshape(-1, y.shape[-1])
            s = self.sums.setdefault(name, [0, 0.0, 0.0])
            s[0] += y.shape[0]
            s[1] = s[1] + y.sum(0)
            s[2] = s[2] + (y * y).sum(0)
        return hook

    def close(self) -> dict[str, dict]:
        """Remove the hooks; {name: {"std_over_inputs", "rms"}}."""
        for h in self.handles:
            h.remove()
        out = {}
        for n, (count, total, squares) in self.sums.items():
            mean, meansq = total / count, squares / count
            out[n] = {"std_over_inputs": float((meansq - mean * mean).clamp_min(0).sqrt().mean()),
                      "rms": float(meansq.mean().sqrt())}
        return out


@torch.no_grad()
def relu_activity(net: nn.Module, obs) -> dict[str, dict]:
    """ReluActivity of one forward pass of ``net`` on ``obs``."""
    rec = ReluActivity(net)
    try:
        net(obs)
    finally:
        out = rec.close()
    return out


@torch.no_grad()
def live_units(path: str, worlds: int = 128, steps: int = 0) -> dict:
    """ReluActivity of a checkpoint's actor and critic on the first observations of ``worlds``
    training levels (5 ants), and on the next ``steps`` steps under the actor's greedy actions."""
    ckpt = load_checkpoint(path)
    model, _, sim_cfg = configs(ckpt)
    cfg = sim_cfg.replace(num_ants=5, min_active_ants=None)
    env = HiveEnv(cfg, worlds)
    obs = env.reset()
    actor, critic = build_models(model, cfg.num_ants, cfg.obs_dim)
    actor.load_state_dict(ckpt["actor_state_dict"])
    critic.load_state_dict(ckpt["critic_state_dict"])
    recs = {"actor": ReluActivity(actor), "critic": ReluActivity(critic)}
    spread = Spread(actor, ("head_cmd", "head_obs"))
    try:
        for t in range(steps + 1):
            critic(obs)
            actions = actor(obs)
            if t < steps:
                obs = env.step(actions)[0]
    finally:
        layers = {name: rec.close() for name, rec in recs.items()}
        heads = spread.close()
    return {"checkpoint": path, "iteration": ckpt["iter"], "model": model.model, "steps": steps, **layers,
            **({"heads": heads} if heads else {})}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoints", nargs="+")
    ap.add_argument("--steps", type=int, default=0, help="greedy steps after the first observations (default 0)")
    ap.add_argument("--json", action="store_true", help="one JSON object per checkpoint")
    args = ap.parse_args()
    if args.steps < 0:
        ap.error(f"--steps must be >= 0; got {args.steps}.")
    for path in args.checkpoints:
        r = live_units(path, steps=args.steps)
        if args.json:
            print(json.dumps(r), flush=True)
            continue
        print(f"{path} (iteration {r['iteration']}, {r['model']}, {args.steps} steps):")
        for name in ("actor", "critic"):
            for layer, v in r[name].items():
                print(f"  {name} {layer}: units alive {v['units_alive']:.3f}, "
                      f"entries above zero {v['entries_above_zero']:.3f}", flush=True)
        for layer, v in r.get("heads", {}).items():
            print(f"  actor {layer} (the {'command' if layer == 'head_cmd' else 'own observation'}'s part of "
                  f"the ants' heads): std over inputs {v['std_over_inputs']:.3g}, rms {v['rms']:.3g}", flush=True)


if __name__ == "__main__":
    main()
