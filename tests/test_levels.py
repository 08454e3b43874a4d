"""Level generation: every placement rule of REFERENCE.md, over many seeds; determinism."""

import torch

from sim import geometry, levels, physics, rng
from sim.config import SimConfig
from sim.state import state_from_level

CFG = SimConfig()
B = 1024


def make(cfg=CFG, episode=0, seed_worlds=B):
    world = torch.arange(seed_worlds)
    return levels.generate(cfg, world, torch.full((seed_worlds,), episode, dtype=torch.int64))


def test_macguffin_and_goal_by_opposite_walls():
    lv = make()
    L = CFG.arena_half
    mg, goal = lv.poly_pos[:, 0], lv.goal_pos  # (2, B)
    # Distance of each to its nearest wall, and which wall that is.
    def wall(p):
        d = torch.stack([p[0] + L, L - p[0], p[1] + L, L - p[1]])  # left, right, bottom, top
        return d.min(0)
    dm, wm = wall(mg)
    dg, wg = wall(goal)
    assert torch.all((dm >= CFG.start_wall_min - 1e-4) & (dm <= CFG.start_wall_max + 1e-4))
    assert torch.all((dg >= CFG.start_wall_min - 1e-4) & (dg <= CFG.start_wall_max + 1e-4))
    assert torch.all(wm ^ 1 == wg)  # 0<->1 and 2<->3: opposite walls
    assert torch.all(lv.start_dist >= 2 * L - 2 * CFG.start_wall_max - 1e-4)
    assert len(set(wm.tolist())) == 4  # all four walls are used


def test_barrier_rules():
    for episode in range(3):
        check_barrier_rules(CFG, make(episode=episode))


def check_barrier_rules(cfg, lv, all_counts=True):
    """Every barrier rule of REFERENCE.md holds in level lv of config cfg."""
    K0 = 1 + cfg.num_cubes
    act = lv.poly_active[K0:]  # (M, B)
    half = lv.poly_local[:, K0:, 2]  # vertex 2 of a box is (+w, +h): (2, M, B)
    pos = lv.poly_pos[:, K0:]
    assert torch.all(lv.poly_inv_mass[K0:] == 0)
    # thickness and length
    thin, long_ = half.min(0).values * 2, half.max(0).values * 2
    assert torch.allclose(thin[act], torch.tensor(cfg.barrier_thickness))
    assert torch.all((long_[act] >= cfg.barrier_length_min - 1e-4) & (long_[act] <= cfg.barrier_length_max + 1e-4))
    mg_half = torch.full((2, 1, 1), cfg.macguffin_size / 2)
    g_half = torch.full((2, 1, 1), cfg.goal_size / 2)
    gap_mg = geometry.aabb_gap(pos, half, lv.poly_pos[:, :1], mg_half)
    gap_goal = geometry.aabb_gap(pos, half, lv.goal_pos[:, None], g_half)
    assert torch.all(gap_mg[act] >= cfg.barrier_clear_macguffin - 1e-4)
    assert torch.all(gap_goal[act] >= cfg.barrier_clear_goal - 1e-4)
    M = act.shape[0]
    for i in range(M):
        for j in range(i + 1, M):
            both = act[i] & act[j]
            gap = geometry.aabb_gap(pos[:, i], half[:, i], pos[:, j], half[:, j])
            assert torch.all(gap[both] >= cfg.barrier_clear_barrier - 1e-4)
    assert torch.all(pos.abs() + half <= cfg.arena_half + 1e-4)
    # The count varies from 0 to 3 over the worlds.
    counts = act.sum(0)
    assert set(counts.tolist()) == ({0, 1, 2, 3} if all_counts else {1, 2, 3})


def sampled_start_line_blocked(cfg, lv):
    """Whether a barrier, grown by half the MacGuffin, crosses the straight line from the
    MacGuffin's start to the goal (80 points along it). Shape: (B,), bool."""
    K0 = 1 + cfg.num_cubes
    pos, half, act = lv.poly_pos[:, K0:], lv.poly_local[:, K0:].abs().amax(2), lv.poly_active[K0:]  # (2, M, B)
    mg, goal = lv.poly_pos[:, 0], lv.goal_pos
    pts = mg[:, None] + (goal - mg)[:, None] * torch.linspace(0, 1, 80)[None, :, None]  # (2, 80, B)
    d = (pts[:, :, None] - pos[:, None]).abs() - half[:, None] - cfg.macguffin_size / 2  # (2, 80, M, B)
    return ((d < 0).all(0).any(0) & act).any(0)


def test_blocking_barrier_crosses_the_start_line_and_keeps_the_rules():
    # On the paper's levels about 37% have a barrier across the MacGuffin's straight line to
    # the goal; with blocking_barrier = 1 every level does, and every placement rule holds.
    paper = make()
    assert 0.3 < sampled_start_line_blocked(CFG, paper).float().mean() < 0.45
    cfg = CFG.replace(blocking_barrier=1.0)
    for episode in range(2):
        lv = make(cfg, episode=episode)
        check_barrier_rules(cfg, lv, all_counts=False)
        assert lv.poly_active[1 + cfg.num_cubes].all()  # the first slot is always placed
        assert sampled_start_line_blocked(cfg, lv).all() and levels.start_line_blocked(cfg, lv).all()


def test_blocking_barrier_leaves_the_other_worlds_levels_alone():
    # With a chance of 0.5, the worlds whose draw says no get exactly the paper's levels
    # (the knob draws from its own stream), and the others get the blocking barrier.
    paper, half = make(), make(CFG.replace(blocking_barrier=0.5))
    world, episode = torch.arange(B), torch.zeros(B, dtype=torch.int64)
    coin = rng.uniform(rng.stream_key(CFG.seed, world, episode, levels._BLOCK), 1)[0] < 0.5
    same = torch.ones(B, dtype=torch.bool)
    for name, x in vars(paper).items():
        same &= (x == getattr(half, name)).reshape(-1, B).all(0)
    assert 0.4 < coin.float().mean() < 0.6
    assert same[~coin].all()
    assert levels.start_line_blocked(CFG, half)[coin].float().mean() > 0.97  # a few find no valid candidate
    # and the cubes and ants still spawn clear of the new barriers
    st = state_from_level(half, torch.arange(B))
    cs = physics.find_contacts(CFG, st, physics.polygon_geometry(st))
    assert all(torch.all(c.lam == 0) for c in cs.by_kind().values())


def test_nothing_overlaps_at_spawn():
    """Ants and cubes keep the spawn clearance from every body, the walls and each other."""
    lv = make()
    st = state_from_level(lv, torch.arange(B))
    g = physics.polygon_geometry(st)
    cs = physics.find_contacts(CFG, st, g)
    for kind, c in cs.by_kind().items():
        assert torch.all(c.lam == 0), f"{kind} contacts at spawn"
    L = CFG.arena_half
    assert torch.all(st.ant_pos.abs() <= L - CFG.ant_radius)
    # Ant-ant gaps, directly.
    d = torch.linalg.vector_norm(st.ant_pos[:, :, None] - st.ant_pos[:, None], dim=0)  # (A, A, B)
    off = ~torch.eye(CFG.num_ants, dtype=torch.bool)[..., None].expand_as(d)
    assert torch.all(d[off] >= 2 * CFG.ant_radius + CFG.spawn_clearance - 1e-4)
    # Cubes keep clear of the goal square (so the goal is never blocked at the start).
    cubes = g.verts[:, 1:1 + CFG.num_cubes]  # (2, N, V, B)
    gd = (cubes - lv.goal_pos[:, None, None]).abs()
    inside_goal = (gd[0] < CFG.goal_size / 2) & (gd[1] < CFG.goal_size / 2)
    assert not inside_goal.any()


def test_cube_sizes_and_masses():
    lv = make()
    half = lv.poly_local[:, 1:1 + CFG.num_cubes, 2]  # (2, N, B)
    side = 2 * half
    assert torch.all(side >= CFG.cube_base * CFG.cube_scale_min - 1e-4)
    assert torch.all(side <= CFG.cube_base * CFG.cube_scale_max + 1e-4)
    assert torch.allclose(lv.poly_inv_mass[1:1 + CFG.num_cubes], torch.tensor(1 / CFG.cube_mass))
    assert torch.allclose(lv.poly_inv_mass[0], torch.tensor(1 / CFG.macguffin_mass))


def test_same_ids_same_level_and_batch_independent():
    a = make()
    b = levels.generate(CFG, torch.arange(B)[100:101], torch.zeros(1, dtype=torch.int64))
    for name, x in vars(a).items():
        assert torch.equal(x[..., 100:101], getattr(b, name)), name
    c = make(episode=1)
    assert not torch.equal(a.poly_pos, c.poly_pos)
    d = levels.generate(CFG.replace(seed=1), torch.arange(B), torch.zeros(B, dtype=torch.int64))
    assert not torch.equal(a.poly_pos, d.poly_pos)


def test_polygon_cubes_are_regular_and_convex():
    cfg = CFG.replace(cube_sides=3)
    lv = make(cfg, seed_worlds=64)
    st = state_from_level(lv, torch.arange(64))
    g = physics.polygon_geometry(st)
    # Every real vertex of a triangle lies on (or inside) all of its own edge planes.
    inside = g.offset[:, None] - (g.normal[0][:, None] * g.verts[0][:, :, None] + g.normal[1][:, None] * g.verts[1][:, :, None])
    assert torch.all(inside > -1e-4)
    assert torch.all(lv.poly_vertex_weight[1:1 + cfg.num_cubes].sum(1) == 3)
    assert torch.all(lv.poly_vertex_weight[0].sum(0) == 4)


def test_compiled_bits_draw_the_same_levels():
    # Sim(compile=True) draws its levels' random bits through one compiled kernel
    # (rng.uniform(..., compiled=True)); the levels must be the same, bit for bit.
    cfg = SimConfig(min_active_ants=2, goal_distance_scale=0.4, ant_spawn_radius=6.0)
    world = torch.arange(300, 557)
    episode = torch.arange(257) % 5
    for c in (cfg, SimConfig(), SimConfig(blocking_barrier=0.5)):
        eager = levels.generate(c, world, episode)
        fast = levels.generate(c, world, episode, compiled=True)
        for name, x in vars(eager).items():
            assert torch.equal(x, getattr(fast, name)), name


def test_blocking_barrier_falls_back_to_the_papers_barriers_where_none_fits():
    # At the curriculum's first stage the goal is too near for a barrier to fit between it
    # and the MacGuffin in most levels: those keep the paper's first barrier (and count).
    near = CFG.replace(goal_distance_scale=0.3)
    paper, block = make(near), make(near.replace(blocking_barrier=1.0))
    check_barrier_rules(near, block)
    K0 = 1 + CFG.num_cubes
    across = levels.start_line_crossings(near, block)[0]  # the first barrier crosses the start line
    assert 0.05 < across.float().mean() < 0.3
    assert block.poly_active[K0][across].all()
    kept = ~across
    for slot in (lambda lv: lv.poly_pos[:, K0], lambda lv: lv.poly_local[:, K0], lambda lv: lv.poly_active[K0]):
        assert torch.equal(slot(paper)[..., kept], slot(block)[..., kept])


def test_start_line_blocked_agrees_with_a_sampled_check():
    # sim.levels.start_line_blocked (exact segment clipping against barriers grown into
    # octagons by path_clearance = 1.38) against 80 points tested in barriers grown into
    # rectangles by 1.5: they may differ only where the line grazes a grown corner.
    lv = make()
    exact, sampled = levels.start_line_blocked(CFG, lv), sampled_start_line_blocked(CFG, lv)
    assert 0.3 < exact.float().mean() < 0.45
    assert (exact == sampled).float().mean() > 0.97
    assert not (exact & ~sampled).any()  # the octagon lies inside the rectangle
    assert torch.equal(levels.start_line_crossings(CFG, lv).any(0), exact)
    none = CFG.replace(max_barriers=0)
    assert levels.start_line_crossings(none, make(none)).shape == (0, B)
