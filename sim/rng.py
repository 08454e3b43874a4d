"""Counter-based random numbers: every draw is a pure function of (seed, world, episode, stream).

A world's level therefore depends on nothing but its own ids, so a batch of worlds draws
exactly what each world would draw alone, on any device. Integer arithmetic stays in
int64 below 2**63 (defined behaviour everywhere): values are kept below 2**32 and the
mixer's multipliers below 2**31.
"""

from __future__ import annotations

import torch

_MASK32 = 0xFFFFFFFF


_M1, _M2 = 0x7FEB352D, 0x2C1B3C6D  # odd multipliers below 2**31: x * m < 2**63 for x < 2**32


def hash32(x: torch.Tensor) -> torch.Tensor:
    """A 32-bit xorshift-multiply integer mixer; int64 in, int64 in [0, 2**32) out."""
    x = x & _MASK32
    x = x ^ (x >> 16)
    x = (x * _M1) & _MASK32
    x = x ^ (x >> 15)
    x = (x * _M2) & _MASK32
    x = x ^ (x >> 16)
    return x


def stream_key(seed: int, world: torch.Tensor, episode: torch.Tensor, stream: int) -> torch.Tensor:
    """One key per world for one named stream of draws.

    Args:
        seed: the level seed.
        world: world ids. Shape: (B,), int64.
        episode: episode index of each world. Shape: (B,), int64.
        stream: a small integer naming what is drawn (MacGuffin side, barrier lengths, ...).

    Returns:
        Keys. Shape: (B,), int64 in [0, 2**32).
    """
    k = hash32(torch.full_like(world, seed) ^ 0x5BD1E995)
    k = hash32(k ^ world)
    k = hash32(k ^ hash32(episode + 0x27D4EB2F))
    return hash32(k ^ (stream * 0x9E3779B9 & _MASK32))


def uniform(key: torch.Tensor, n: int, low: float | torch.Tensor = 0.0, high: float | torch.Tensor = 1.0,
            compiled: bool = False) -> torch.Tensor:
    """n uniform floats per world, in [low, high).

    Args:
        key: per-world keys from `stream_key`. Shape: (B,).
        n: draws per world.
        compiled: mix the bits with `torch.compile` (one fused kernel instead of a dozen
            passes over int64 tensors; the same bits, so the same floats).

    Returns:
        Shape: (n, B), float32 (worlds last, like the simulator's state).
    """
    i = torch.arange(n, device=key.device, dtype=torch.int64)[:, None]  # (n, 1)
    return uniform_at(key, i, low, high, compiled)


def uniform_at(key: torch.Tensor, index: torch.Tensor, low: float | torch.Tensor = 0.0,
               high: float | torch.Tensor = 1.0, compiled: bool = False) -> torch.Tensor:
    """The draws number `index` of each world's stream: uniform(key, n)[i] without the rest.

    Args:
        key: Shape: (B,).
        index: draw numbers, int64 >= 0. Shape: (n, B) or (n, 1).
        compiled: as `uniform`.

    Returns:
        Shape: (n, B), float32 in [low, high).
    """
    bits = (_compiled_bits() if compiled else _bits)(key, index)
    # The float part stays eager: a compiled kernel may fuse it into other roundings.
    u = (bits >> 8).to(torch.float32) * (1.0 / (1 << 24))  # 24 bits: exact in float32, never 1.0
    return low + (high - low) * u


def _bits(key: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """32 random bits per (index, world): int64 in [0, 2**32). Shape: index's (n, B) or (n, 1) x key's (B,)."""
    return hash32(key[None, :] ^ hash32(index * 0x632BE5AB + 0x1B873593))


_COMPILED: list = []


def _compiled_bits():
    """`_bits` through torch.compile with dynamic shapes: one compile for every draw's shape."""
    if not _COMPILED:
        _COMPILED.append(torch.compile(_bits, dynamic=True))
    return _COMPILED[0]
