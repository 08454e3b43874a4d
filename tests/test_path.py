"""The path distance of `SimConfig.progress_distance = "path"` (sim/path.py)."""

import math

import pytest
import torch

from eval.protocol import evaluation_config
from sim import levels, observe, path
from sim.config import ConfigError, SimConfig
from sim.scene import make_scene
from sim.world import Sim

CFG = SimConfig(progress_distance="path")
K = CFG.num_polygons
BAR = K - 1  # the last barrier slot
C = CFG.path_clearance


def _scene(barrier, goal=(10.0, 0.0), mg=(-10.0, 0.0)):
    boxes = {0: (*mg, 0.0, 3.0, 3.0)}
    if barrier is not None:
        boxes[BAR] = barrier
    return make_scene(CFG, ants=[(-15.0, 0.0, 0.0)], boxes=boxes, goal=goal)


def test_a_wall_between_start_and_goal_is_walked_round_its_nearer_end():
    # A vertical barrier at x = 1 from y = -2 to y = 8: the short way passes below it.
    st = _scene((1.0, 3.0, 0.0, 0.5, 10.0))
    # The grown octagon's bottom edge: c below the barrier, from x = 1 - w to 1 + w, where the
    # corner cuts (at distance c from the barrier's corners) meet it; the taut path goes
    # straight to its two ends (the cut's other vertices stay above the line).
    w, lo = 0.25 + C * (math.sqrt(2) - 1), -2.0 - C
    via = (1.0 - w, lo), (1.0 + w, lo)
    expected = math.dist((-10, 0), via[0]) + 2 * w + math.dist(via[1], (10, 0))
    assert st.level.start_dist.item() == pytest.approx(expected, abs=0.01)
    assert expected > 20.5  # longer than the straight line (20)


def test_a_barrier_joined_to_the_border_leaves_only_the_other_way():
    # From y = -4 up to the top wall (y = 20): the top corners lie outside the free arena.
    st = _scene((0.0, 8.0, 0.0, 0.5, 24.0))
    w, lo = 0.25 + C * (math.sqrt(2) - 1), -4.0 - C
    expected = 2 * math.dist((-10, 0), (-w, lo)) + 2 * w
    assert st.level.start_dist.item() == pytest.approx(expected, abs=0.01)


def test_the_path_is_the_straight_line_when_nothing_stands_in_the_way():
    for barrier in (None, (0.0, 10.0, 0.0, 0.5, 10.0), (0.0, -6.0, math.pi, 20.0, 0.5)):
        st = _scene(barrier)
        assert st.level.start_dist.item() == pytest.approx(20.0, abs=1e-5)


def test_random_levels_never_shorter_than_straight_and_equal_without_barriers():
    world = torch.arange(600)
    lv = levels.generate(CFG, world, torch.zeros_like(world))
    straight = torch.linalg.vector_norm(lv.poly_pos[:, 0] - lv.goal_pos, dim=0)
    bars = lv.poly_active[1 + CFG.num_cubes:].sum(0)
    assert torch.all(lv.start_dist >= straight - 1e-4)
    assert torch.allclose(lv.start_dist[bars == 0], straight[bars == 0])
    longer = lv.start_dist > straight + 0.01
    assert 0.2 < longer[bars > 0].float().mean() < 0.9  # some barriers are in the way, not all
    assert torch.all(lv.start_dist < 3 * straight)  # every level has a way round (no _FAR fallback)
    # The straight-distance config has an empty graph and d_0 the straight distance.
    flat = levels.generate(SimConfig(), world, torch.zeros_like(world))
    assert flat.path_offset.numel() == 0 and flat.path_node.shape == (2, 0, 600) and torch.allclose(flat.start_dist, straight)


def test_the_distance_is_continuous_round_a_barrier_corner():
    # Sweep the centre along a line past the barrier's lower end, 1.5 below it (where a
    # MacGuffin's centre stops against it): no jump as the way round changes.
    st = _scene((1.0, 3.0, 0.0, 0.5, 10.0))
    lv = st.level
    xs = torch.linspace(-6.0, 6.0, 400)
    p = torch.stack([xs, torch.full_like(xs, -2.0 - 1.5)])
    rep = lambda x: x.expand(*x.shape[:-1], 400)  # noqa: E731
    d = path.distance(p, rep(lv.goal_pos), rep(lv.path_centre), rep(lv.path_offset), rep(lv.path_node),
                      rep(lv.path_node_dist))
    step = (d[1:] - d[:-1]).abs()
    assert step.max().item() < 2 * (xs[1] - xs[0]).item() + 1e-4
    straight = torch.linalg.vector_norm(p - lv.goal_pos, dim=0)
    assert torch.all(d >= straight - 1e-4)


def test_the_progress_reward_telescopes_to_alpha_along_the_path():
    # Carry the MacGuffin (by hand, teleporting its centre) round the barrier to the goal.
    cfg = CFG.replace(stationary_penalty=0.0, success_bonus=0.0, num_cubes=0, max_barriers=1)
    # A barrier at x = 1 from y = -8 to 10, the MacGuffin 5 before it: the way round moves
    # away from the goal first.
    st = make_scene(cfg, ants=[(-15.0, 0.0, 0.0)], boxes={0: (-4.0, 0.0, 0.0, 3.0, 3.0), 1: (1.0, 1.0, 0.0, 0.5, 18.0)},
                    goal=(10.0, 0.0))
    waypoints = torch.tensor([[-4.0, 0.0], [-1.0, -10.5], [3.0, -10.5], [10.0, 0.0]]).T
    ts = torch.linspace(0, 1, 60)
    seg = (ts * 3).clamp(max=2.999)
    i = seg.long()
    pts = waypoints[:, i] + (waypoints[:, i + 1] - waypoints[:, i]) * (seg - i)[None]  # (2, 60)
    pts[:, -1] = waypoints[:, -1]
    d = []
    for k in range(pts.shape[1]):
        pos = st.poly_pos.clone()
        pos[:, 0, 0] = pts[:, k]
        d.append(observe.macguffin_distance(cfg, st.replace(poly_pos=pos)))
    d = torch.cat(d)
    d0 = st.level.start_dist
    r = observe.reward(cfg, d[:-1], d[1:], d0.expand(59), torch.ones(59), torch.zeros(59, dtype=torch.bool))
    assert r.sum().item() == pytest.approx(1.0, abs=1e-4)
    # going round pays on every stretch; the straight distance would charge for the detour
    assert torch.all(r > -1e-6)
    straight = torch.linalg.vector_norm(pts - st.level.goal_pos, dim=0)
    assert (straight[1:] - straight[:-1] > 0.05).any()


def test_path_worlds_step_with_finite_rewards_and_evaluation_uses_the_straight_line():
    sim = Sim(CFG, 64)
    gen = torch.Generator().manual_seed(0)
    for _ in range(40):
        out = sim.step(torch.rand(64, CFG.num_ants, 3, generator=gen) * 2 - 1)
        assert torch.isfinite(out.reward).all() and out.reward.abs().max() < 0.1
    assert evaluation_config(CFG, 5, 5).progress_distance == "straight"


def _graph(lv, clearance=C):
    offset = path.octagons(lv.poly_local[:, BAR:BAR + 1].abs().amax(dim=2), lv.poly_active[BAR:BAR + 1], clearance)
    centre = lv.poly_pos[:, BAR:BAR + 1]
    return centre, offset, path.vertices(centre, offset)


def test_the_waypoint_is_the_nearer_end_of_a_wall_in_the_way_and_the_goal_otherwise():
    st = _scene((1.0, 3.0, 0.0, 0.5, 10.0))  # the wall of the first test: the short way passes below
    lv = st.level
    w, lo = 0.25 + C * (math.sqrt(2) - 1), -2.0 - C
    way = path.waypoint(lv.poly_pos[:, 0], lv.goal_pos, lv.path_centre, lv.path_offset, lv.path_node, lv.path_node_dist)
    assert way[:, 0].tolist() == pytest.approx([1.0 - w, lo], abs=0.01)
    # past the wall's end, on the goal's side of it: straight to the goal
    p = torch.tensor([[4.0], [-6.0]])
    way = path.waypoint(p, lv.goal_pos, lv.path_centre, lv.path_offset, lv.path_node, lv.path_node_dist)
    assert way[:, 0].tolist() == pytest.approx([10.0, 0.0])


def test_vertex_pair_distances_agree_with_the_distances_to_the_goal():
    # On random levels: symmetric, 0 on the diagonal of usable vertices, and each vertex's
    # distance to the goal is its best pair distance plus a last straight leg (two algorithms).
    world = torch.arange(64)
    lv = levels.generate(CFG, world, torch.zeros_like(world))
    centre, offset, node = lv.path_centre, lv.path_offset, lv.path_node
    D = path.vertex_pair_distances(centre, offset, node, CFG.arena_half, C)
    torch.testing.assert_close(D, D.transpose(0, 1))
    usable = torch.diagonal(D).T == 0  # (N, B)
    assert usable.any() and torch.all(torch.diagonal(D).T[~usable] == path.FAR)
    leg = torch.linalg.vector_norm(node - lv.goal_pos[:, None], dim=0)
    leg = torch.where(path.blocked(node, lv.goal_pos[:, None], centre, offset) | ~usable, path.FAR, leg)
    via = (D + leg[None]).amin(dim=1).clamp_max(path.FAR)
    torch.testing.assert_close(via, lv.path_node_dist, atol=1e-3, rtol=0)


def test_an_ant_behind_a_wall_heads_for_its_nearer_end_and_a_clear_one_goes_straight():
    st = _scene((1.0, 3.0, 0.0, 0.5, 10.0))  # the wall x = 1, y from -2 to 8
    c = 0.7
    centre, offset, node = _graph(st.level, c)
    D = path.vertex_pair_distances(centre, offset, node, CFG.arena_half, c)
    p = torch.tensor([[-3.0, -3.0], [6.0, -6.0]])[:, :, None]  # (2, A = 2, B = 1): behind the wall, and below it
    target = torch.tensor([[5.0, 5.0], [6.0, -6.0]])[:, :, None]
    hop = path.first_hop(p, target, centre, offset, node, D)
    # ant 0 sees the wall's top end nearer (y = 8 is 2 above it, the bottom 8 below): the grown
    # wall's top-left corner vertex, on the ant's side
    w = 0.25 + c * (math.sqrt(2) - 1)
    assert hop[:, 0, 0].tolist() == pytest.approx([1.0 - w, 8.0 + c], abs=0.01)
    assert hop[:, 1, 0].tolist() == pytest.approx([5.0, -6.0])  # nothing in the way


def test_bad_settings_are_refused():
    with pytest.raises(ConfigError, match="progress_distance"):
        SimConfig(progress_distance="geodesic")
    with pytest.raises(ValueError, match="axis-aligned"):
        _scene((1.0, 3.0, 0.3, 0.5, 10.0))
