"""LiDAR against hand-computed depths: a rotated box, a disc, the border, a miss."""

import math

import pytest
import torch
from hypothesis import example, given, settings
from hypothesis import strategies as st_

from sim import lidar, physics
from sim.config import SimConfig
from sim.observe import lidar_slices, observe
from sim.scene import make_scene

CFG = SimConfig(num_cubes=1, max_barriers=1, lidar_rays=8)  # rays every 45 degrees


def cast(st, cfg=CFG):
    return lidar.lidar(cfg, st, physics.polygon_geometry(st))


def test_ray_to_rotated_box():
    # A 2 x 2 box at (5, 0) turned 45 degrees: its near corner sits at x = 5 - sqrt(2).
    st = make_scene(CFG, ants=[(0.0, 0.0, 0.0)], boxes={1: (5.0, 0.0, math.pi / 4, 2.0, 2.0)})
    dist, cls = cast(st)
    assert dist[0, 0, 0].item() == pytest.approx(5 - math.sqrt(2), abs=1e-5)
    assert cls[0, 0, 0].item() == lidar.CUBE


def test_ray_to_box_face_at_an_angle():
    # The ant faces +x, so ray 1 points at 45 degrees: it meets the box's face y = 3 - 1 = 2
    # (a 10 x 2 box centred at (3, 3)) at x = 2, y = 2, i.e. distance 2 sqrt(2).
    st = make_scene(CFG, ants=[(0.0, 0.0, 0.0)], boxes={0: (3.0, 3.0, 0.0, 10.0, 2.0)})
    dist, cls = cast(st)
    assert dist[0, 1, 0].item() == pytest.approx(2 * math.sqrt(2), abs=1e-5)
    assert cls[0, 1, 0].item() == lidar.MACGUFFIN


def test_ray_to_disc_and_heading_rotates_rays():
    # Ant 0 at the origin facing +y (pi/2); ant 1 at (0, 4): ray 0 hits it at 4 - 0.5.
    st = make_scene(CFG, ants=[(0.0, 0.0, math.pi / 2), (0.0, 4.0, 0.0)], boxes={})
    dist, cls = cast(st)
    assert dist[0, 0, 0].item() == pytest.approx(3.5, abs=1e-5)
    assert cls[0, 0, 0].item() == lidar.ANT
    # Ray 2 of ant 0 points at pi/2 + pi/2 = -x: the border at x = -20, 20 units away.
    assert dist[0, 2, 0].item() == pytest.approx(20.0, abs=1e-4)
    assert cls[0, 2, 0].item() == lidar.BORDER


def test_ray_grazing_a_disc_off_axis():
    # A disc at (4, 0.3): the ray along +x meets it at 4 - sqrt(0.25 - 0.09) = 3.6.
    st = make_scene(CFG, ants=[(0.0, 0.0, 0.0), (4.0, 0.3, 0.0)], boxes={})
    dist, _ = cast(st)
    assert dist[0, 0, 0].item() == pytest.approx(3.6, abs=1e-5)


def test_miss_reads_one_and_class_none():
    # Alone in the middle: every ray's border hit is 20+ units away, beyond the range of 10.
    st = make_scene(CFG, ants=[(0.0, 0.0, 0.3)], boxes={})
    obs = observe(CFG, st, physics.polygon_geometry(st))
    depth, cls = lidar_slices(CFG)
    assert torch.all(obs[0, 0, depth] == 1.0)
    assert torch.all(obs[0, 0, cls] == 0.0)


def test_box_behind_another_is_hidden_and_inactive_ant_is_invisible():
    st = make_scene(CFG, ants=[(0.0, 0.0, 0.0), (2.0, 0.0, 0.0)], boxes={0: (5.0, 0.0, 0.0, 2.0, 2.0),
                                                                         1: (8.0, 0.0, 0.0, 2.0, 2.0)})
    dist, cls = cast(st)
    assert dist[0, 0, 0].item() == pytest.approx(1.5, abs=1e-5) and cls[0, 0, 0].item() == lidar.ANT
    st = st.replace(ant_active=st.ant_active & (torch.arange(CFG.num_ants) != 1)[:, None])
    dist, cls = cast(st)
    assert dist[0, 0, 0].item() == pytest.approx(4.0, abs=1e-5) and cls[0, 0, 0].item() == lidar.MACGUFFIN


def test_ray_starting_inside_a_body_reads_zero():
    st = make_scene(CFG, ants=[(0.0, 0.0, 0.0)], boxes={1: (0.0, 0.0, 0.0, 2.0, 2.0)})
    dist, cls = cast(st)
    assert torch.all(dist[0, :, 0] == 0) and torch.all(cls[0, :, 0] == lidar.CUBE)


@settings(max_examples=60, deadline=None)
@given(bx=st_.floats(-6, 6), by=st_.floats(-6, 6), angle=st_.floats(-3.2, 3.2), w=st_.floats(0.5, 4), h=st_.floats(0.5, 4),
       heading=st_.floats(-3.2, 3.2))
@example(bx=0.0, by=0.0, angle=0.0, w=1.0, h=1.0, heading=1.401298464324817e-45)  # a denormal ray component
@example(bx=2.0, by=1.0, angle=0.0, w=4.0, h=1.0, heading=0.0)  # the 90-degree ray along the face x = 0
def test_lidar_agrees_with_a_ray_march(bx, by, angle, w, h, heading):
    """Any box pose, any heading: no marched point before the reported hit is inside anything,
    and the reported hit lies on the box's boundary or the border."""
    st = make_scene(CFG, ants=[(0.0, 0.0, heading)], boxes={1: (bx, by, angle, w, h)})
    dist, _ = cast(st)
    d = dist[0, :, 0]  # (R,)
    ux, uy = lidar.ray_directions(CFG, st.ant_dir)
    ux, uy = ux[0, :, 0], uy[0, :, 0]  # (R,)
    c, s = math.cos(angle), math.sin(angle)

    def box_sdf(px, py):  # > 0 outside the box, < 0 inside (exact on the faces' normals)
        lx, ly = c * (px - bx) + s * (py - by), -s * (px - bx) + c * (py - by)
        return torch.maximum(lx.abs() - w / 2, ly.abs() - h / 2)

    t = torch.arange(0, 30, 1e-3)[None]  # (1, T)
    px, py = t * ux[:, None], t * uy[:, None]  # (R, T)
    # Inside by more than rounding: a ray along a face (a 90-degree ray's float32 x component
    # is -4e-8, not 0) marches on the face itself, where the rounded points read sdf 0.
    solid = (box_sdf(px, py) < -1e-5) | (px.abs() >= CFG.arena_half) | (py.abs() >= CFG.arena_half)
    before = t < (d[:, None] - 2e-3)
    assert not (solid & before).any()  # nothing was skipped
    hx, hy = d * ux, d * uy
    on_box = box_sdf(hx, hy).abs() < 1e-3
    on_border = (torch.maximum(hx.abs(), hy.abs()) - CFG.arena_half).abs() < 1e-3
    assert (on_box | on_border | (d == 0)).all()


def test_box_slabs_equal_the_edge_planes():
    """The boxes-only slab test in each box's frame gives the general edge-plane test's hit
    distances on whole levels (rays inside, outside, grazing and parallel to faces)."""
    from sim.world import Sim
    cfg = SimConfig()
    assert lidar.boxes_only(cfg) and not lidar.boxes_only(cfg.replace(cube_sides=5))
    sim = Sim(cfg, 64)
    st = sim.state
    g = physics.polygon_geometry(st)
    ux, uy = lidar.ray_directions(cfg, st.ant_dir)
    px, py = st.ant_pos[0][:, None], st.ant_pos[1][:, None]
    cr, sr = lidar.ray_angles(cfg, ux.device)
    planes = torch.stack([lidar._plane_hits(g.normal[:, k], g.offset[k], px, py, ux, uy) for k in range(cfg.num_polygons)])
    frames = lidar.box_frames(st)
    boxes = torch.stack([lidar._box_hits(st, frames, k, cr, sr) for k in range(cfg.num_polygons)])
    hits = torch.isfinite(planes)
    assert torch.equal(hits, torch.isfinite(boxes)) and hits.float().mean() > 0.05
    assert torch.allclose(planes[hits], boxes[hits], atol=1e-4)


SEEN_CFG = SimConfig(num_ants=2, num_cubes=1, max_barriers=2, lidar_rays=30)  # rays every 12 degrees


def seen(st, cfg=SEEN_CFG):
    return lidar.seen_barriers(cfg, st, physics.polygon_geometry(st))


def test_the_team_sees_the_part_of_a_barrier_its_rays_first_hit_within_range():
    # A vertical barrier 0.5 x 20 at (5, 0) (slot 2); the ant at the origin faces +x. The ray
    # at angle a meets the face x = 4.75 at t = 4.75 / cos a, y = 4.75 tan a; within range 10
    # for |a| <= 60 degrees (t = 9.5), not 72 (t = 15.4). So the seen part spans
    # y = +-4.75 tan 60 = +-8.227 and the barrier's whole thickness.
    st = make_scene(SEEN_CFG, ants=[(0.0, 0.0, 0.0)], boxes={2: (5.0, 0.0, 0.0, 0.5, 20.0)})
    centre, half, active = seen(st)
    assert active[:, 0].tolist() == [True, False]  # slot 3 is empty
    torch.testing.assert_close(centre[:, 0, 0], torch.tensor([5.0, 0.0]), atol=1e-4, rtol=0)
    torch.testing.assert_close(half[:, 0, 0], torch.tensor([0.25, 4.75 * math.tan(math.pi / 3)]), atol=1e-4, rtol=0)


def test_a_barrier_seen_only_behind_an_occluder_out_of_range_or_by_an_inactive_ant_is_not_seen():
    # The barrier at x = 5 spans y in [-10, 10]. A cube (1 x 30 wide, slot 1) at x = 2 hides
    # all of it from the ant at the origin facing +x, but for rays steeper than the cube's end
    # (y = +-15 at x = 1.5: none within range reaches past it to the barrier).
    wall = {2: (5.0, 0.0, 0.0, 0.5, 20.0)}
    hidden = make_scene(SEEN_CFG, ants=[(0.0, 0.0, 0.0)], boxes={1: (2.0, 0.0, 0.0, 1.0, 30.0), **wall})
    assert not seen(hidden)[2][0, 0]
    far = make_scene(SEEN_CFG, ants=[(-8.0, 0.0, 0.0)], boxes=wall)  # the face 12.75 away
    assert not seen(far)[2][0, 0]
    # A second ant 9 below the first sees down to y = -9 (its ray 0; ray -12 degrees passes
    # below the barrier's end at -10); an inactive ant at the same spot adds nothing.
    two = make_scene(SEEN_CFG, ants=[(0.0, 0.0, 0.0), (0.0, -9.0, 0.0)], boxes=wall)
    centre, half, _ = seen(two)
    lo, hi = centre[1, 0, 0] - half[1, 0, 0], centre[1, 0, 0] + half[1, 0, 0]
    assert lo.item() == pytest.approx(-9.0, abs=1e-4) and hi.item() == pytest.approx(8.227, abs=1e-3)
    two.ant_active[1] = False
    centre, half, _ = seen(two)
    assert (centre[1, 0, 0] - half[1, 0, 0]).item() == pytest.approx(-8.227, abs=1e-3)
