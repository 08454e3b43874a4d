"""Pooling: many ant messages in, one team vector out (the paper's ablation, one flag each).

Every pooling takes messages (..., A, W) and the ant mask (..., A) and returns the pooled
vector (..., W) and the weight each ant received (..., A), which replays draw. Inactive ants
get weight 0 and never change the result; a world with no active ant pools to zeros.
"""

from __future__ import annotations

import torch
import torch.nn as nn

POOLINGS = ("attention", "mean", "max", "none")


class AttentionPool(nn.Module):
    """Multi-head attention with one learned query over the active ants' messages.

    Equal to ``nn.MultiheadAttention`` with a single learned query, rewritten for the CPU:
    with one query, head h's score of message m is q_h . (W_k m)_h = m . (W_k,h^T q_h), so
    the keys fold into one W x H matmul for all heads; the values are projected per ant (one
    tall (ants, W) x (W, W) matmul) and each head's slice is summed over the ants with its
    weights, elementwise. (Projecting after the weighted sum saves that matmul's FLOPs but
    needs one tiny (H x A) @ (A x W) matmul per world, which ran at a few percent of the
    matmul peak and took 19% of a PPO update at width 128 under the profiler.)
    """

    def __init__(self, width: int, heads: int) -> None:
        super().__init__()
        if width % heads:
            raise ValueError(f"attention width {width} must be a multiple of its {heads} heads.")
        self.heads, self.head_dim = heads, width // heads
        self.query = nn.Parameter(torch.randn(width) * width ** -0.5)  # the learned query, (W,)
        self.k_proj = nn.Linear(width, width)
        self.v_proj = nn.Linear(width, width)
        self.out_proj = nn.Linear(width, width)

    def forward(self, msgs: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        *lead, A, W = msgs.shape
        H, dh = self.heads, self.head_dim
        # A learned query needs no W_q: W_q q + b_q is just another learned vector.
        q = self.query.view(H, dh)
        wk = self.k_proj.weight.view(H, dh, W)
        score_w = torch.einsum("hd,hdw->wh", q, wk) * dh ** -0.5  # (W, H)
        score_b = (q * self.k_proj.bias.view(H, dh)).sum(-1) * dh ** -0.5  # (H,)
        dt = msgs.dtype  # einsum is not on autocast's list: keep every operand in the messages' dtype
        scores = msgs @ score_w.to(dt) + score_b.to(dt)  # (..., A, H)
        # a finite fill keeps the backward pass free of NaN when a world has no active ant
        scores = scores.masked_fill(~mask[..., None], -1e9)
        weights = torch.softmax(scores, dim=-2) * mask[..., None]  # (..., A, H); all inactive -> 0
        values = self.v_proj(msgs).view(*lead, A, H, dh)  # (..., A, H, dh), v_proj's bias included
        # weights of inactive ants are 0 and sum to 1 (or 0 with no active ant) over the rest
        heads = (weights.to(values.dtype)[..., None] * values).sum(-3)  # (..., H, dh)
        return self.out_proj(heads.reshape(*lead, W)), weights.mean(-1)


class MeanPool(nn.Module):
    """CommNet's mean over the active ants."""

    def forward(self, msgs: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        m = mask.to(msgs.dtype)
        weights = m / m.sum(-1, keepdim=True).clamp_min(1)  # (..., A)
        return (weights[..., None] * msgs).sum(-2), weights


class MaxPool(nn.Module):
    """Feature-wise max over the active ants; the weight of an ant is its share of the maxima."""

    def forward(self, msgs: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        masked = msgs.masked_fill(~mask[..., None], float("-inf"))
        pooled = masked.amax(-2)  # (..., W)
        argmax_share = (masked == pooled[..., None, :]).to(msgs.dtype).mean(-1)  # (..., A)
        return torch.where(mask.any(-1, keepdim=True), pooled, 0.0), argmax_share * mask


class NoPool(nn.Module):
    """No communication: each ant keeps its own message (returned per ant, (..., A, W))."""

    def forward(self, msgs: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return msgs, mask.to(msgs.dtype)


def make_pooling(name: str, width: int, heads: int) -> nn.Module:
    """Build a pooling by name: one of POOLINGS."""
    if name == "attention":
        return AttentionPool(width, heads)
    if name == "mean":
        return MeanPool()
    if name == "max":
        return MaxPool()
    if name == "none":
        return NoPool()
    raise ValueError(f"pooling {name!r} is unknown; choose one of {', '.join(POOLINGS)}.")
