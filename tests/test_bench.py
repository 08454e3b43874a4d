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


def test_kernel_regions_puts_a_clock_before_every_loop_nest():
    """scripts/kernel_regions.py on an inductor-shaped module: one clock read per loop nest
    (the first starts the clock), one report at the kernel's end, and each nest described
    by its loop sizes and its vector lines."""
    import importlib
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    try:
        kr = importlib.import_module("kernel_regions")
    finally:
        sys.path.pop(0)
    loop = "for(int64_t x0=static_cast<int64_t>(0L); x0<static_cast<int64_t>({}L); x0+=static_cast<int64_t>(16L))"
    nest = "{{\n#pragma omp for\n" + loop + "\n{{\nauto tmp0 = at::vec::Vectorized<float>::loadu(in_ptr0 + x0, 16);\n" \
           "auto tmp1 = tmp0 * tmp0;\ntmp1.store(out_ptr0 + x0);\n}}\n}}\n"
    body = "#include <torch/csrc/inductor/cpp_prefix.h>\nvoid kernel() {\n#pragma omp parallel\n{\n" + \
           nest.format(4096) + nest.format(12288) + "}\n    inductor_cpu_integer_div_error_flag = nullptr;\n}\n"
    src = "k = cpp_pybinding(r'''" + body + "''')\nprint('tail')\n"
    out, info = kr.instrument(src, calls=7)
    assert out.count("#pragma omp barrier") == 2 and out.count("last_ = now_();") == 1
    assert out.count("acc_[0] += t - last_") == 1 and out.count("acc_[1] += t - last_") == 1
    assert "calls_ == 7" in out and out.endswith("''')\nprint('tail')\n")
    assert [s.split()[0] for s in info] == ["4096", "12288"] and all("tmps    2 loads   1 stores   1" in s for s in info)


def test_near_counts_counts_every_active_ant_step_once():
    """scripts/near_counts.py with the scripted push on short episodes: each active ant-step is
    counted once per reach, the shares sum to 1, and the wider reach never counts fewer."""
    import importlib
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    try:
        nc = importlib.import_module("near_counts")
    finally:
        sys.path.pop(0)
    from eval.policies import scripted_policy
    cfg = SimConfig(max_steps=30, min_active_ants=2, seed=5)
    out = nc.counts(cfg, 6, scripted_policy(cfg), compile=False)
    sim = Sim(cfg, 6)  # the same first levels: the active ants of each world
    assert out["ant_steps"] == int(sim.state.ant_active.sum()) * cfg.max_steps
    near, far = (torch.tensor(out["share_by_count"][str(r)]) for r in nc.REACHES)
    assert abs(near.sum().item() - 1) < 1e-9 and abs(far.sum().item() - 1) < 1e-9
    assert (far.flip(0).cumsum(0) >= near.flip(0).cumsum(0) - 1e-12).all()  # at least as many at each count
    assert out["most"]["1.5"] >= out["most"]["0.5"]
