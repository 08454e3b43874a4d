"""A/B of attention pooling's two exact forms, inside one PPO-like forward + backward.

    python scripts/bench_attention.py [--width 64] [--bf16] [--samples 4096] [--rounds 25]

Builds the HIVE actor and critic, then alternates, round by round in one process, one
forward + backward of a PPO-style loss over a fixed minibatch of ``--samples`` worlds x 5
ants with (a) ``values_after_sum``, the first version, which projects the values after the
weighted sum (fewer FLOPs, but one tiny (H x A) @ (A x W) matmul per world), and (b) the
current ``AttentionPool.forward``, which projects them per ant. Prints each one's min and
median milliseconds; the machine is noisy, so compare them only within one run.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import torch

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from rsl_rl.utils import resolve_class  # noqa: E402
from tensordict import TensorDict  # noqa: E402

from nets.config import ModelConfig  # noqa: E402
from nets.pooling import AttentionPool  # noqa: E402

CURRENT = AttentionPool.forward


def values_after_sum(self: AttentionPool, msgs: torch.Tensor, mask: torch.Tensor):
    """The first version of AttentionPool.forward: W_v applied to the H weighted sums of raw
    messages (the value projection commutes with the weighted sum)."""
    *lead, A, W = msgs.shape
    H, dh = self.heads, self.head_dim
    q = self.query.view(H, dh)
    score_w = torch.einsum("hd,hdw->wh", q, self.k_proj.weight.view(H, dh, W)) * dh ** -0.5
    score_b = (q * self.k_proj.bias.view(H, dh)).sum(-1) * dh ** -0.5
    dt = msgs.dtype
    scores = (msgs @ score_w.to(dt) + score_b.to(dt)).masked_fill(~mask[..., None], -1e9)
    weights = torch.softmax(scores, dim=-2) * mask[..., None]  # (..., A, H)
    mixed = torch.einsum("...ah,...aw->...hw", weights.to(dt), msgs)  # (..., H, W): one tiny bmm per world
    heads = torch.einsum("...hw,hdw->...hd", mixed, self.v_proj.weight.view(H, dh, W).to(dt))
    heads = heads + self.v_proj.bias.view(H, dh) * weights.sum(-2)[..., None]
    return self.out_proj(heads.reshape(*lead, W)), weights.mean(-1)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--width", type=int, default=64)
    p.add_argument("--heads", type=int, default=8)
    p.add_argument("--bf16", action="store_true")
    p.add_argument("--samples", type=int, default=4096, help="worlds in the minibatch (PPO's default run: 4096)")
    p.add_argument("--rounds", type=int, default=25)
    a = p.parse_args()
    torch.manual_seed(0)
    N, A, D = a.samples, 5, 70
    obs = TensorDict({"ants": torch.randn(N, A, D), "mask": torch.ones(N, A, dtype=torch.bool)}, batch_size=[N])
    actor_cfg, critic_cfg = ModelConfig(width=a.width, heads=a.heads, bf16=a.bf16).actor_critic()
    groups = {"actor": ["ants", "mask"], "critic": ["ants", "mask"]}
    (ac, acfg), (cc, ccfg) = resolve_class(actor_cfg), resolve_class(critic_cfg)
    actor, critic = ac(obs, groups, "actor", A * 3, **acfg), cc(obs, groups, "critic", 1, **ccfg)
    actions, adv, ret = torch.randn(N, A * 3), torch.randn(N), torch.randn(N, 1)

    def step() -> None:
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=a.bf16):
            actor(obs, stochastic_output=True)
            logp = actor.get_output_log_prob(actions)
            value = critic(obs)
            loss = (-(adv * torch.exp(logp - logp.detach())).mean() + (value - ret).pow(2).mean()
                    - 0.005 * actor.output_entropy.mean())
        loss.backward()

    forms = {"values after the sum (first version)": values_after_sum, "values per ant (current)": CURRENT}
    ms: dict[str, list[float]] = {k: [] for k in forms}
    for fwd in forms.values():  # warm-up: first-call allocations out of the timings
        AttentionPool.forward = fwd
        step()
    for _ in range(a.rounds):
        for name, fwd in forms.items():
            AttentionPool.forward = fwd
            t = time.perf_counter()
            step()
            ms[name].append((time.perf_counter() - t) * 1e3)
    AttentionPool.forward = CURRENT
    print(f"width {a.width}, {a.heads} heads, {'bf16' if a.bf16 else 'fp32'}, {N} worlds x {A} ants, "
          f"{a.rounds} alternating rounds of actor + critic forward + backward:")
    for name, xs in ms.items():
        print(f"  {name}: min {min(xs):.1f} ms, median {statistics.median(xs):.1f} ms")


if __name__ == "__main__":
    main()
