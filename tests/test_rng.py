"""The counter-based generator: uniform, independent across worlds and streams, addressable."""

import torch

from sim import rng


def keys(n=4096, stream=0, episode=0, seed=0):
    return rng.stream_key(seed, torch.arange(n), torch.full((n,), episode, dtype=torch.int64), stream)


def test_uniform_histogram_and_range():
    u = rng.uniform(keys(), 64)  # (64, 4096)
    assert u.min() >= 0 and u.max() < 1
    counts = torch.histc(u, bins=20, min=0, max=1)
    expected = u.numel() / 20
    chi2 = ((counts - expected) ** 2 / expected).sum().item()
    assert chi2 < 60  # 19 degrees of freedom: p ~ 1e-5 at 50


def test_worlds_streams_episodes_are_uncorrelated():
    base = rng.uniform(keys(), 8).flatten()
    for other in (keys(stream=1), keys(episode=1), keys(seed=1), rng.stream_key(0, torch.arange(1, 4097), torch.zeros(4096, dtype=torch.int64), 0)):
        corr = torch.corrcoef(torch.stack([base, rng.uniform(other, 8).flatten()]))[0, 1].abs().item()
        assert corr < 0.03
    # Successive draws within a stream are uncorrelated too.
    u = rng.uniform(keys(), 2)
    assert torch.corrcoef(u)[0, 1].abs().item() < 0.05


def test_uniform_at_addresses_single_draws():
    k = keys(16)
    full = rng.uniform(k, 50)
    idx = torch.tensor([[3, 49, 0, 7] * 4])  # (1, 16): one draw number per world
    picked = rng.uniform_at(k, idx)
    assert torch.equal(picked[0], full[idx[0], torch.arange(16)])
