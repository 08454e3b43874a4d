"""Physics invariants and hand-computed behaviour."""

import math

import pytest
import torch

from sim import levels, physics
from sim.config import SimConfig
from sim.scene import make_scene
from sim.state import flatten, state_from_level
from sim.world import Sim

# After every step, no body overlaps a static one (barrier or border) by more than this.
STATIC_OVERLAP_TOL = 0.05


def static_overlap(cfg: SimConfig, sim: Sim) -> float:
    """Deepest penetration of any body into a barrier or the border."""
    st = sim.state
    cs = physics.find_contacts(cfg, st, physics.polygon_geometry(st))
    static = st.level.poly_inv_mass == 0  # (K, B)
    ap = cs.ant_poly.depth * static[None]
    side_static = lambda idx: torch.gather(static, 0, idx.flatten(0, 1)).unflatten(0, idx.shape[:2])  # noqa: E731
    # a vertex of a dynamic body inside a static one
    pp = cs.poly_poly.depth * (side_static(cs.pair_i.flip(0)) & ~side_static(cs.pair_i))[:, :, None]
    pb = cs.poly_border.depth  # dynamic bodies only
    ants_out = (st.ant_pos.abs() - (cfg.arena_half - cfg.ant_radius)).clamp_min(0)
    return max(ap.max().item(), pp.max().item(), pb.max().item(), ants_out.max().item())


@pytest.mark.parametrize("sides, steps", [(4, 220), (5, 80)])  # boxes (the box path), pentagon cubes (the general one)
def test_no_nan_no_escape_no_static_overlap_under_random_and_extreme_actions(sides, steps):
    cfg = SimConfig(max_steps=150, cube_sides=sides)  # includes resets
    assert physics.boxes_only(cfg) == (sides == 4)
    B = 24
    sim = Sim(cfg, B)
    gen = torch.Generator().manual_seed(0)
    worst = 0.0
    for t in range(steps):
        kind = t % 4
        if kind == 0:
            a = torch.rand(B, cfg.num_ants, 3, generator=gen) * 2 - 1
        elif kind == 1:
            a = torch.sign(torch.rand(B, cfg.num_ants, 3, generator=gen) - 0.5) * 1e6  # far beyond the bounds
        elif kind == 2:
            a = torch.ones(B, cfg.num_ants, 3)  # everyone full ahead and turning
        else:
            a = torch.rand(B, cfg.num_ants, 3, generator=gen) * 2 - 1
            a[::3, 0, 0] = float("nan")
            a[1::3, 1, 1] = float("inf")
        out = sim.step(a)
        for x in (sim.state.ant_pos, sim.state.poly_pos, sim.state.poly_rot, sim.state.poly_vel, out.obs, out.reward):
            assert torch.isfinite(x).all()
        worst = max(worst, static_overlap(cfg, sim))
    assert worst <= STATIC_OVERLAP_TOL, worst
    g = physics.polygon_geometry(sim.state)
    assert (g.verts.abs() <= cfg.arena_half + STATIC_OVERLAP_TOL).all()


def test_non_finite_actions_equal_their_clean_values():
    cfg = SimConfig()
    a = torch.rand(4, cfg.num_ants, 3) * 2 - 1
    bad, clean = a.clone(), a.clone()
    bad[0, 0, 0], clean[0, 0, 0] = float("nan"), 0.0
    bad[1, 2, 1], clean[1, 2, 1] = float("inf"), 1.0
    bad[2, 4, 2], clean[2, 4, 2] = -float("inf"), -1.0
    s1, s2 = Sim(cfg, 4), Sim(cfg, 4)
    for _ in range(3):
        s1.step(bad)
        s2.step(clean)
    assert torch.equal(s1.state.ant_pos, s2.state.ant_pos)
    assert torch.equal(s1.state.poly_pos, s2.state.poly_pos)


def test_free_box_decelerates_as_coulomb_friction_says():
    # A cube sliding alone: v(t) = v0 - mu g t until it stops, then it stays put.
    cfg = SimConfig(num_cubes=1, max_barriers=0, contact_friction=0.5)
    st = make_scene(cfg, ants=[], boxes={1: (0.0, 0.0, 0.0, 1.5, 1.5)})
    v0 = 2.0
    st.poly_vel[0, 1, 0] = v0
    sim = Sim(cfg, 1)
    sim.set_state(st)
    a = torch.zeros(1, cfg.num_ants, 3)
    mu_g = cfg.ground_friction * cfg.gravity
    for n in range(1, 12):
        sim.step(a)
        expect = max(0.0, v0 - mu_g * n * cfg.dt)
        assert sim.state.poly_vel[0, 1, 0].item() == pytest.approx(expect, abs=1e-3)
    # Stopping distance v0^2 / (2 mu g), up to the substep discretisation (h = 0.01 s).
    x = sim.state.poly_pos[0, 1, 0].item()
    assert x == pytest.approx(v0 ** 2 / (2 * mu_g), rel=0.03)
    for _ in range(5):
        sim.step(a)
    assert sim.state.poly_pos[0, 1, 0].item() == pytest.approx(x, abs=1e-6)
    assert sim.state.poly_vel[1, 1, 0].item() == 0.0


def drive_ahead(cfg: SimConfig, st, steps: int) -> Sim:
    """Step a hand-made one-world scene with every ant at full forward drive."""
    sim = Sim(cfg, 1)
    sim.set_state(st)
    a = torch.zeros(1, cfg.num_ants, 3)
    a[..., 0] = 1.0
    for _ in range(steps):
        sim.step(a)
    return sim


PUSH_SLOTS = [(-2.0, 0.0), (-2.0, -1.0), (-2.0, 1.0), (-3.0, -0.5), (-3.0, 0.5)]


def push_distance(n_ants: int, steps: int = 50) -> float:
    """How far n ants pushing straight at the MacGuffin move it in `steps` steps."""
    cfg = SimConfig(num_cubes=0, max_barriers=0)
    st = make_scene(cfg, ants=[(x, y, 0.0) for x, y in PUSH_SLOTS[:n_ants]], boxes={0: (0.0, 0.0, 0.0, 3.0, 3.0)},
                    goal=(18.0, 0.0))
    return drive_ahead(cfg, st, steps).state.poly_pos[0, 0, 0].item()


def test_one_ant_moves_the_macguffin_far_slower_than_five():
    one, five = push_distance(1), push_distance(5)
    assert one < 0.15  # friction 98 against a drive of 100: barely moves in 2 s
    assert five > 8.0  # at a useful speed: > 4 units/s on average
    assert five > 50 * one


def test_ant_collisions_conserve_momentum():
    cfg = SimConfig(num_cubes=0, max_barriers=0, ground_friction=0.0, zero_ant_velocity=False)
    st = make_scene(cfg, ants=[(-1.0, 0.1, 0.0), (1.0, -0.1, 0.0), (0.0, 3.0, 0.0)], boxes={})
    vel = torch.zeros(2, cfg.num_ants, 1)
    vel[:, 0, 0] = torch.tensor([4.0, 0.5])
    vel[:, 1, 0] = torch.tensor([-2.0, 0.0])
    vel[:, 2, 0] = torch.tensor([0.3, -3.0])
    st = st.replace(ant_vel=vel)
    sim = Sim(cfg, 1)
    sim.set_state(st)
    p0 = (st.ant_vel * st.ant_active).sum(1)
    a = torch.zeros(1, cfg.num_ants, 3)
    touched = False
    for _ in range(40):
        sim.step(a)
        s = sim.state
        p = (s.ant_vel * s.ant_active).sum(1)
        assert torch.allclose(p, p0, atol=1e-4), (p, p0)
        d = torch.linalg.vector_norm(s.ant_pos[:, 0] - s.ant_pos[:, 1], dim=0).item()
        touched |= d < 1.1
    assert touched  # they did meet


def test_box_against_a_barrier_is_stopped_not_tunnelled():
    cfg = SimConfig(num_cubes=1, max_barriers=1)
    K = cfg.num_polygons
    st = make_scene(cfg, ants=[(-3.0, 0.0, 0.0), (-3.0, -1.0, 0.0), (-3.0, 1.0, 0.0)],
                    boxes={0: (-0.5, 0.0, 0.0, 3.0, 3.0), K - 1: (2.0, 0.0, 0.0, 0.5, 12.0)})
    sim = Sim(cfg, 1)
    sim.set_state(st)
    a = torch.zeros(1, cfg.num_ants, 3)
    a[..., 0] = 1.0
    for _ in range(60):
        sim.step(a)
        assert static_overlap(cfg, sim) <= STATIC_OVERLAP_TOL
    right_edge = physics.polygon_geometry(sim.state).verts[0, 0, :, 0].max().item()
    assert right_edge == pytest.approx(2.0 - 0.25, abs=STATIC_OVERLAP_TOL)


def test_off_centre_push_turns_the_box():
    cfg = SimConfig(num_cubes=0, max_barriers=0)
    st = make_scene(cfg, ants=[(-2.0, 1.2, 0.0)], boxes={0: (0.0, 0.0, 0.0, 3.0, 3.0)})
    # A light MacGuffin so one ant can move it.
    lv = st.level
    lv.poly_inv_mass = lv.poly_inv_mass * 20
    lv.poly_inv_inertia = lv.poly_inv_inertia * 20
    sim = drive_ahead(cfg, st.replace(level=lv), 20)
    rot = sim.state.poly_rot[:, 0, 0]
    angle = math.atan2(rot[1].item(), rot[0].item())
    assert angle < -0.05  # pushed above its centre towards +x: turns clockwise
    assert rot.norm().item() == pytest.approx(1.0, abs=1e-5)


def oblique_push(mu: float):
    """An ant driving at 45 degrees into a cube's left face for 6 steps: (cube dy, ant y)."""
    cfg = SimConfig(num_cubes=1, max_barriers=0, contact_friction=mu)
    st = make_scene(cfg, ants=[(-1.3, 0.0, math.pi / 4)], boxes={1: (0.0, 0.0, 0.0, 1.5, 1.5)})
    sim = drive_ahead(cfg, st, 6)
    return sim.state.poly_pos[1, 1, 0].item(), sim.state.ant_pos[1, 0, 0].item()


def test_friction_between_bodies_drags_along_the_face():
    # Without friction the face's normal (+x) is the only direction the cube is pushed in;
    # Coulomb friction drags it along the face (+y) the more, the larger mu, and holds the
    # ant back from sliding along it.
    (dy0, ant0), (dy5, ant5), (dy10, ant10) = oblique_push(0.0), oblique_push(0.5), oblique_push(1.0)
    assert abs(dy0) < 0.01
    assert 0.05 < dy5 < dy10
    assert ant10 < ant5 < ant0


def test_broad_phase_step_equals_the_all_pairs_step():
    """From every state of a scripted push (the MacGuffin driven into cubes and barriers), one
    step with the default `contact_pairs` equals the step that tests every candidate pair."""
    from eval.policies import scripted_policy
    cfg = SimConfig(max_steps=300)
    every = cfg.replace(contact_pairs=len(physics.candidate_pairs(cfg)[0]))
    B = 12
    sim = Sim(cfg, B)
    push = scripted_policy(cfg)
    most = touching = worst = 0.0
    for t in range(120):
        a = push(None, sim.state)
        if t % 3 == 0:  # every third step, to save time
            st, act = sim.state, a.permute(2, 1, 0)
            sep, _, _ = physics.pair_separation(cfg, st, physics.polygon_geometry(st))
            overlaps = (sep <= 0).sum(0)
            most, touching = max(most, overlaps.max().item()), touching + (overlaps > 0).sum().item()
            mine, full = physics.physics_step(cfg, st, act), physics.physics_step(every, st, act)
            for x, y in zip(flatten(mine)[:9], flatten(full)[:9], strict=True):  # the moving fields
                worst = max(worst, (x.float() - y.float()).abs().max().item())
        sim.step(a)
    assert touching >= 40  # the comparison saw many world-steps with polygons in contact (63 of 480)
    assert most <= cfg.contact_pairs
    assert worst < 1e-5, worst


def test_broad_phase_keeps_the_deepest_overlap():
    """With room for one pair, of two overlapping pairs only the deeper one is pushed apart
    (in one step: the next step's broad phase finds the other pair deepest)."""
    boxes = {1: (-10.0, 0.0, 0.0, 1.0, 1.0), 2: (-9.3, 0.0, 0.0, 1.0, 3.0),  # overlap 0.3
             0: (0.0, 0.0, 0.0, 3.0, 3.0), 3: (1.9, 0.0, 0.0, 1.0, 1.0)}  # overlap 0.1
    moved = {}
    for pairs in (1, 2):
        cfg = SimConfig(contact_pairs=pairs, substeps=1)
        st = make_scene(cfg, ants=[], boxes=boxes)
        out = physics.physics_step(cfg, st, torch.zeros(3, cfg.num_ants, 1))
        moved[pairs] = (out.poly_pos - st.poly_pos)[0, :4, 0].abs()
    assert (moved[1][1:3] > 0.05).all() and (moved[1][[0, 3]] == 0).all()
    assert (moved[2] > 0).all() and torch.equal(moved[2][1:3], moved[1][1:3])


def test_take_by_selects_equals_take_by_gather():
    """The compiled path's `where` chain and the eager path's gather pick the same values."""
    gen = torch.Generator().manual_seed(0)
    K, V, B = 9, 4, 7
    slot = torch.randint(0, K, (2, 3, B), generator=gen)
    for x, axis in ((torch.randn(K, B, generator=gen), 0), (torch.randn(2, K, V, B, generator=gen), 1),
                    (torch.randn(K, V, B, generator=gen), 0), (torch.randn(2, K, B, generator=gen), 1)):
        by_gather, by_selects = physics.take(x, slot, axis, selects=False), physics.take(x, slot, axis, selects=True)
        assert by_gather.shape == by_selects.shape == (*x.shape[:axis], 2, 3, *x.shape[axis + 1:])
        assert torch.equal(by_gather, by_selects)
        b = 5  # one entry by hand
        assert torch.equal(by_gather[..., 1, 2, b] if x.dim() == 2 + axis else by_gather[..., 1, 2, :, b],
                           x.select(axis, int(slot[1, 2, b]))[..., b])


def test_box_path_contacts_equal_the_polygon_path():
    """The box path's gathers (centre, rotation, half extents) give the contacts of the
    general path's (world-frame vertices and planes), on levels whose cubes are pushed into
    the MacGuffin and each other so that many pairs overlap, in rotated, random poses."""
    cfg = SimConfig()
    gen = torch.Generator().manual_seed(3)
    B = 64
    st = state_from_level(levels.generate(cfg, torch.arange(B), torch.zeros(B, dtype=torch.int64)), torch.arange(B))
    N = cfg.num_cubes
    mg = st.poly_pos[:, :1]
    cubes = mg + (torch.rand(2, N, B, generator=gen) - 0.5) * 5  # within ~2.5 of the MacGuffin's centre
    rot = torch.randn(2, 1 + N, B, generator=gen)
    rot = rot / rot.norm(dim=0, keepdim=True)
    st = st.replace(poly_pos=torch.cat([mg, cubes, st.poly_pos[:, 1 + N:]], dim=1),
                    poly_rot=torch.cat([rot, st.poly_rot[:, 1 + N:]], dim=1))
    g = physics.polygon_geometry(st)
    pairs = physics.select_pairs(cfg, st, g)
    box, _ = physics._poly_poly(cfg, st, g, pairs, boxes=True)
    poly, _ = physics._poly_poly(cfg, st, g, pairs, boxes=False)
    touching = box.lam > 0
    assert touching.sum() > 200  # many vertex contacts compared
    assert torch.equal(touching, poly.lam > 0)
    for name in ("lam", "depth", "nx", "ny", "rix", "riy", "rjx", "rjy", "weight"):
        x, y, t = torch.broadcast_tensors(getattr(box, name), getattr(poly, name), touching)
        assert torch.allclose(x[t], y[t], atol=2e-5), name
    for name in ("wi", "ii", "wj", "ij"):
        assert torch.equal(*torch.broadcast_tensors(getattr(box, name), getattr(poly, name))), name


def test_box_path_ant_contacts_equal_the_polygon_path():
    """Ants scattered around and inside rotated boxes: the box path's disc-box contacts (in each
    box's frame) equal the general nearest-feature search's."""
    cfg = SimConfig()
    gen = torch.Generator().manual_seed(4)
    B = 64
    st = state_from_level(levels.generate(cfg, torch.arange(B), torch.zeros(B, dtype=torch.int64)), torch.arange(B))
    rot = torch.randn(2, cfg.num_polygons, B, generator=gen)
    near = st.poly_pos[:, torch.randint(0, cfg.num_polygons, (cfg.num_ants,), generator=gen)]  # (2, A, B)
    st = st.replace(poly_rot=rot / rot.norm(dim=0, keepdim=True),
                    ant_pos=near + (torch.rand(2, cfg.num_ants, B, generator=gen) - 0.5) * 4)
    g = physics.polygon_geometry(st)
    box, poly = physics._ant_poly(cfg, st, g, boxes=True), physics._ant_poly(cfg, st, g, boxes=False)
    touching = box.lam > 0
    deep = (box.depth > cfg.ant_radius) & touching  # centre inside the polygon
    assert touching.sum() > 100 and deep.sum() > 20  # 148 and 73
    assert torch.equal(touching, poly.lam > 0)
    # Near a corner the general search picks the corner or the edge point 1e-4 from it by
    # a float-rounding tie (distances equal to 1e-7); the box frame's clamp does not.
    for name in ("lam", "depth", "nx", "ny", "rjx", "rjy"):
        x, y, t = torch.broadcast_tensors(getattr(box, name), getattr(poly, name), touching)
        assert torch.allclose(x[t], y[t], atol=5e-4), name
        assert (x[t] - y[t]).abs().lt(2e-5).float().mean() > 0.95, name  # all but 3 of 148


def test_broad_phase_pairs_that_do_not_touch_give_no_contacts():
    """With room for more pairs than overlap, the broad phase also hands the contact test pairs
    whose boxes are apart and pairs with an empty slot (not live): only the overlapping pair
    gets contacts, on both the box and the general path."""
    boxes = {0: (0.0, 0.0, 0.0, 3.0, 3.0), 1: (-1.9, 0.0, 0.3, 1.0, 1.0),  # overlaps the MacGuffin
             2: (6.0, 0.0, 0.0, 1.0, 1.0)}  # apart from both
    cfg = SimConfig(contact_pairs=6)
    st = make_scene(cfg, ants=[], boxes=boxes)
    g = physics.polygon_geometry(st)
    pairs = physics.select_pairs(cfg, st, g)
    slots = {tuple(sorted(p)) for p in pairs.slots[:, :, 0].T.tolist()}
    live = dict(zip(map(tuple, pairs.slots[:, :, 0].T.tolist()), pairs.live[:, 0].tolist()))
    assert {(0, 1), (0, 2), (1, 2)} <= slots and len(slots) == 6  # three live pairs, three with an empty slot
    assert sum(live.values()) == 3
    # The fields no substep changes come gathered once per step, side i of each direction: half
    # extents, inverse mass, inverse inertia 1 / (m (hx^2 + hy^2) / 3), by hand for the live slots.
    by_hand = {0: (1.5, 1.5, 1 / cfg.macguffin_mass, 1 / (cfg.macguffin_mass * 1.5)),
               1: (0.5, 0.5, 1 / cfg.cube_mass, 1 / (cfg.cube_mass / 6)),
               2: (0.5, 0.5, 1 / cfg.cube_mass, 1 / (cfg.cube_mass / 6))}
    for d in range(2):
        for p in range(pairs.slots.shape[1]):
            k = int(pairs.slots[d, p, 0])
            if k in by_hand:
                assert torch.allclose(pairs.fixed[:, d, p, 0], torch.tensor(by_hand[k])), (d, p, k)
    for boxes_path in (True, False):
        c, slot_i = physics._poly_poly(cfg, st, g, pairs, boxes=boxes_path)
        per_pair = (c.lam > 0).sum(dim=(0, 2))[:, 0]  # vertex contacts of each selected pair
        for p, n in zip(pairs.slots[:, :, 0].T.tolist(), per_pair.tolist()):
            assert (n > 0) == (sorted(p) == [0, 1]), (p, n)


def test_push_table_open_speed_is_capped_and_barrier_speed_grows_with_the_push():
    """scripts/push_table.py: in the open, ants that start each step at rest cap the
    MacGuffin's speed (3 and 8 ants within 20% of each other after 2 s, under an ant's own mean
    speed of 12.4 units/s, 0.495 units a step); pressed into a barrier, Coulomb's contact
    friction holds it back, so there 8 ants beat 5, and 5 go faster with that friction off."""
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    from push_table import macguffin_speed

    open3, open8 = (macguffin_speed("open", n, 0.5, 50) for n in (3, 8))
    assert 8.0 < open3 < open8 < 1.2 * open3 < 12.4
    bar5, bar8, bar5_free = (macguffin_speed("barrier", n, mu, 50) for n, mu in ((5, 0.5), (8, 0.5), (5, 0.0)))
    assert 0.0 < bar5 < 0.7 * bar8 and bar5 < 0.7 * bar5_free and bar5_free < open3
