"""A running average of a run's weights during training (an exponential moving average).

The greedy policy of a PPO run moves from checkpoint to checkpoint by more than the
protocol's noise, and the mean of a run's last checkpoints succeeds more often than the last
one (README, "The 2 hours from scratch"). ``hive.py train --ema DECAY`` keeps that mean as
it trains instead: after every PPO iteration each floating-point entry of the actor's and
the critic's state dicts moves to ``decay * mean + (1 - decay) * weight`` (the first
iteration's weights start it, so the random initialisation never enters). The mean age of
the weights in it is ``decay / (1 - decay)`` iterations: about 250 for 0.996, as for the mean
of 21 checkpoints 25 apart over the last 500 iterations (but with a tail: 13.5% of its weight
is older than 500 iterations). It is kept in float64 on the training device, saved in every
checkpoint (``"ema"``) and continued on ``--resume``; ``scripts/average_checkpoints.py --ema
CKPT --out OUT`` writes it as a checkpoint of its own that ``hive.py eval`` and ``replay``
read as any other.
"""

from __future__ import annotations

from typing import Callable

import torch

AVERAGED = ("actor_state_dict", "critic_state_dict")
"""The entries of rsl-rl's saved dict (PPO.save) that are averaged."""


class WeightEMA:
    """The exponential moving average of the actor's and the critic's weights.

    Args:
        decay: Weight of the old mean at each update, in (0, 1).
        source: Returns the current weights as a dict holding AVERAGED (rsl-rl's PPO.save).
        state: A previous ``state_dict()`` to continue from (a resumed run), or None.
    """

    def __init__(self, decay: float, source: Callable[[], dict], state: dict | None = None):
        if not 0 < decay < 1:
            raise ValueError(f"--ema {decay} is invalid: give a decay between 0 and 1 (0.996: a mean age of "
                             f"about 250 iterations).")
        self.decay, self.source = decay, source
        self.updates = 0
        self.mean: dict[str, dict[str, torch.Tensor]] = {}
        if state is not None:
            current = source()
            self.updates = int(state["updates"])
            self.mean = {k: {n: state[k][n].to(device=current[k][n].device, dtype=torch.float64) for n in state[k]}
                         for k in AVERAGED}

    @torch.no_grad()
    def update(self) -> None:
        """Fold the current weights in (once per PPO iteration, after the update)."""
        current = self.source()
        for k in AVERAGED:
            weights = {n: t.detach() for n, t in current[k].items() if t.is_floating_point()}
            if self.updates == 0:
                self.mean[k] = {n: t.to(torch.float64, copy=True) for n, t in weights.items()}
            else:
                for n, t in weights.items():
                    self.mean[k][n].lerp_(t.to(torch.float64), 1.0 - self.decay)
        self.updates += 1

    def state_dict(self) -> dict:
        """What a checkpoint stores: the decay, the update count and the float64 means."""
        return {"decay": self.decay, "updates": self.updates,
                **{k: {n: t.clone() for n, t in self.mean[k].items()} for k in AVERAGED}}


def ema_checkpoint(ckpt: dict, path: str) -> dict:
    """A copy of a checkpoint whose actor and critic weights are its running average.

    Raises:
        ValueError: the checkpoint was trained without ``--ema`` (or before its first update).
    """
    ema = ckpt.get("ema")
    if not ema or not ema.get("updates"):
        raise ValueError(f"checkpoint {path} holds no running weight average; train with --ema DECAY "
                         f"(for example --ema 0.996) to keep one.")
    out = {k: v for k, v in ckpt.items() if k != "ema"}
    for k in AVERAGED:
        out[k] = {n: ema[k][n].to(t.dtype) if n in ema[k] else t for n, t in ckpt[k].items()}
    out["infos"] = {**ckpt["infos"], "ema": {"decay": ema["decay"], "updates": ema["updates"], "from": str(path)}}
    return out
