"""Slow checks, run on purpose with `make test-slow`: the compiled step, and a long soak."""

import pytest
import torch

from sim.config import SimConfig
from sim.world import Sim

from test_physics import STATIC_OVERLAP_TOL, static_overlap


@pytest.mark.slow
def test_compiled_step_matches_eager():
    cfg = SimConfig(max_steps=20, level_refresh_every=7)
    B = 64
    eager, compiled = Sim(cfg, B), Sim(cfg, B, compile=True)
    g = torch.Generator().manual_seed(0)
    for _ in range(30):  # crosses an episode boundary
        a = torch.rand(B, cfg.num_ants, 3, generator=g) * 2 - 1
        o1, o2 = eager.step(a), compiled.step(a)
        assert torch.equal(o1.done, o2.done)
        torch.testing.assert_close(o2.obs, o1.obs, atol=2e-4, rtol=0)
        torch.testing.assert_close(o2.reward, o1.reward, atol=1e-5, rtol=0)


@pytest.mark.slow
def test_long_soak_stays_finite_inside_and_apart():
    cfg = SimConfig()  # full 1000-step episodes
    B = 32
    sim = Sim(cfg, B)
    g = torch.Generator().manual_seed(1)
    worst = 0.0
    for t in range(1200):
        a = torch.rand(B, cfg.num_ants, 3, generator=g) * 2 - 1
        if t % 50 < 10:
            a = torch.sign(a)  # saturated bursts
        out = sim.step(a)
        assert torch.isfinite(out.obs).all() and torch.isfinite(sim.state.poly_pos).all()
        if t % 20 == 0:
            worst = max(worst, static_overlap(cfg, sim))
    assert worst <= STATIC_OVERLAP_TOL
    assert (sim.state.level.episode >= 1).all()  # every world timed out and reset once
