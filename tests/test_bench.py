"""pytest-benchmark: the full step and LiDAR alone (eager, small batch, so the suite stays fast).

Timing is off in the default run (`--benchmark-disable`: each body runs once and its
assertions still hold); `make bench` turns it on. Compare figures within one run only, as
ratios to `test_bench_baseline_ray_pairs`: one multiply-add over as many floats as LiDAR has
ray-polygon pairs, the memory-bound floor of any pass over them.
"""

import torch

from sim import lidar, physics
from sim.config import SimConfig
from sim.world import Sim

CFG = SimConfig()
B = 64


def test_bench_step(benchmark):
    sim = Sim(CFG, B)
    a = torch.rand(B, CFG.num_ants, 3) * 2 - 1
    out = benchmark(sim.step, a)
    assert out.obs.shape == (B, CFG.num_ants, CFG.obs_dim) and torch.isfinite(out.obs).all()


def test_bench_lidar(benchmark):
    sim = Sim(CFG, B)
    st = sim.state
    g = physics.polygon_geometry(st)
    dist, cls = benchmark(lidar.lidar, CFG, st, g)
    # Every ray hits at least the border, never farther than the arena's diagonal.
    assert torch.isfinite(dist).all() and dist.max() <= 2 * CFG.arena_half * 2**0.5 + 1e-3
    assert dist.shape == (CFG.num_ants, CFG.lidar_rays, B)


def test_bench_baseline_ray_pairs(benchmark):
    K, A, R = CFG.num_polygons, CFG.num_ants, CFG.lidar_rays
    x = torch.rand(K, A, R, B)
    y = benchmark(torch.addcmul, x, x, x)
    assert y.shape == (K, A, R, B) and torch.allclose(y, x + x * x)


def test_bench_physics_only(benchmark):
    sim = Sim(CFG, B)
    a = (torch.rand(B, CFG.num_ants, 3) * 2 - 1).permute(2, 1, 0)
    st = benchmark(physics.physics_step, CFG, sim.state, a)
    assert torch.isfinite(st.poly_pos).all()


def test_ab_script_loads_another_commits_sim_beside_ours(tmp_path):
    """scripts/ab_step.py's extraction: HEAD's sim/ becomes the package sim_rev, with no import
    left pointing at our sim/, and where sim/ has no uncommitted change (CI's clean clone) its
    first observation from the same seed is ours."""
    import importlib
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    if subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True).returncode != 0:
        import pytest
        pytest.skip("not a git checkout")
    sys.path.insert(0, str(root / "scripts"))
    try:
        ab = importlib.import_module("ab_step")
    finally:
        sys.path.pop(0)
    ab.extract_sim("HEAD", str(tmp_path))
    sources = [p.read_text() for p in (tmp_path / "sim_rev").glob("*.py")]
    assert len(sources) >= 10 and not any("from sim." in s or "from sim import" in s for s in sources)
    sys.path.insert(0, str(tmp_path))
    try:
        rev_world, rev_config = importlib.import_module("sim_rev.world"), importlib.import_module("sim_rev.config")
        theirs = rev_world.Sim(rev_config.SimConfig(), 4).obs
    finally:
        sys.path.pop(0)
        for name in [m for m in sys.modules if m == "sim_rev" or m.startswith("sim_rev.")]:
            del sys.modules[name]
    assert rev_world.Sim is not Sim
    if subprocess.run(["git", "diff", "--quiet", "HEAD", "--", "sim"], cwd=root).returncode == 0:
        assert torch.equal(theirs, Sim(CFG, 4).obs)
