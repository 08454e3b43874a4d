"""Average the weights of several checkpoints of one run (Polyak / SWA-style), for evaluation.

    python scripts/average_checkpoints.py logs/hive-2h/model_2950.pt ... logs/hive-2h/model_3450.pt --out avg.pt
    python scripts/average_checkpoints.py --ema logs/<run>/latest.pt --out ema.pt   # a run trained with --ema

The greedy policy of a PPO run moves from checkpoint to checkpoint by more than the
protocol's noise (README, "Results"); the mean of the actor's and the critic's weights over
the last checkpoints of one run is a cheap way to smooth that without training. The output
is the last checkpoint with its actor and critic weights replaced by the means (the
optimizer state and the run's counters are the last one's), so `hive.py eval`, `replay` and
`--resume` read it as any other. All inputs must be checkpoints of the same run's model.
With ``--ema``, the one checkpoint given must hold the running average that ``hive.py train
--ema DECAY`` keeps (ppo.ema), and the output carries that average as its weights instead.
"""

from __future__ import annotations

import argparse

import torch

from ppo.checkpoint import configs, load_checkpoint, save_atomic
from ppo.ema import ema_checkpoint

AVERAGED = ("actor_state_dict", "critic_state_dict")


def average(paths: list[str]) -> dict:
    """The last checkpoint of `paths` with its actor and critic weights averaged over all of them."""
    if len(paths) < 1:
        raise ValueError("give at least one checkpoint to average.")
    ckpts = [load_checkpoint(p) for p in paths]
    model = configs(ckpts[-1])[0]
    for p, c in zip(paths, ckpts):
        if configs(c)[0] != model or any(c[k].keys() != ckpts[-1][k].keys() for k in AVERAGED):
            raise ValueError(f"{p} holds another model than {paths[-1]}: average checkpoints of one run only.")
    out = dict(ckpts[-1])
    for k in AVERAGED:
        out[k] = {name: (torch.stack([c[k][name].double() for c in ckpts]).mean(0).to(t.dtype)
                         if t.is_floating_point() else t)
                  for name, t in ckpts[-1][k].items()}
    out["infos"] = {**out["infos"], "averaged_from": [str(p) for p in paths]}
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("ckpts", nargs="+", help="checkpoints of one run (hive.py train's model_<it>.pt)")
    p.add_argument("--out", required=True, help="where to write the averaged checkpoint")
    p.add_argument("--ema", action="store_true",
                   help="write the running average kept by hive.py train --ema (one checkpoint) instead")
    args = p.parse_args()
    try:
        if args.ema and len(args.ckpts) != 1:
            raise ValueError(f"--ema exports the running average of one checkpoint; {len(args.ckpts)} were given.")
        out = ema_checkpoint(load_checkpoint(args.ckpts[0]), args.ckpts[0]) if args.ema else average(args.ckpts)
        save_atomic(out, args.out)
    except ValueError as e:  # CheckpointError is a ValueError
        raise SystemExit(f"error: {e}")
    if args.ema:
        print(f"wrote the running average of {args.ckpts[0]} ({out['infos']['ema']['updates']} updates, decay "
              f"{out['infos']['ema']['decay']:g}) into {args.out}")
    else:
        print(f"averaged {len(args.ckpts)} checkpoints into {args.out}")


if __name__ == "__main__":
    main()
