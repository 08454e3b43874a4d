"""Hand-made worlds: place every body yourself (tests, calibration, demos).

    st = make_scene(cfg, ants=[(-3, 0, 0.0)], boxes={0: (0, 0, 0.0, 3, 3)}, goal=(15, 0))

gives one world with an ant at (-3, 0) facing +x, the MacGuffin (slot 0) as a 3 x 3 box at
the origin, the goal at (15, 0), and every other polygon slot empty.
"""

from __future__ import annotations

import math

import torch

from sim import geometry, levels
from sim.config import SimConfig
from sim.state import State, state_from_level


def make_scene(cfg: SimConfig, ants: list[tuple[float, float, float]], boxes: dict[int, tuple[float, float, float, float, float]],
               goal: tuple[float, float] = (15.0, 0.0), static: set[int] | None = None) -> State:
    """A one-world state with the given bodies at rest.

    Args:
        ants: (x, y, heading) per ant; slots beyond the list are inactive. At most cfg.num_ants.
        boxes: polygon slot -> (x, y, angle, width, height). Slot 0 is the MacGuffin, then
            the cubes, then the barriers. Slots not given are left empty (inactive).
        goal: goal square centre.
        static: slots to make immovable (barriers always are).

    Returns:
        A `State` with B = 1; its next level is itself.
    """
    A, K, V = cfg.num_ants, cfg.num_polygons, cfg.num_vertices
    if len(ants) > A:
        raise ValueError(f"{len(ants)} ants given but cfg.num_ants = {A}.")
    if any(not 0 <= k < K for k in boxes):
        raise ValueError(f"polygon slots must be in 0..{K - 1}; got {sorted(boxes)}.")
    static = set(static or ()) | set(range(1 + cfg.num_cubes, K))
    zero = torch.zeros(1, dtype=torch.int64)
    lv = levels.generate(cfg, zero, zero)

    ant_pos = torch.zeros(2, A, 1)
    ant_dir = torch.zeros(2, A, 1)
    ant_dir[0] = 1.0
    for a, (x, y, h) in enumerate(ants):
        ant_pos[:, a, 0] = torch.tensor([x, y])
        ant_dir[:, a, 0] = torch.tensor([math.cos(h), math.sin(h)])
    for a in range(len(ants), A):  # park inactive ants in a corner row, out of the way
        ant_pos[:, a, 0] = torch.tensor([-cfg.arena_half + 1.0 + 1.5 * a, -cfg.arena_half + 1.0])
    ant_active = (torch.arange(A) < len(ants))[:, None]

    pos, ang = torch.zeros(2, K, 1), torch.zeros(K, 1)
    half = torch.full((2, K), 0.5)
    active = torch.zeros(K, 1, dtype=torch.bool)
    for k, (x, y, a, w, h) in boxes.items():
        pos[:, k, 0] = torch.tensor([x, y])
        ang[k, 0] = a
        half[:, k] = torch.tensor([w / 2, h / 2])
        active[k, 0] = True
    local = geometry.box_vertices(half[0], half[1], V)  # (2, K, V)
    normal, offset, weight = geometry.edge_planes(local)
    mass = torch.tensor([cfg.macguffin_mass] + [cfg.cube_mass] * (K - 1))
    movable = torch.tensor([k not in static for k in range(K)])
    ipm = (half[0] ** 2 + half[1] ** 2) / 3
    inv_mass = torch.where(movable, 1 / mass, 0.0)
    inv_inertia = torch.where(movable, 1 / (mass * ipm), 0.0)
    spin = torch.where(movable, levels.spin_friction(cfg, ipm), 0.0)

    goal_pos = torch.tensor(goal, dtype=torch.float32)[:, None]
    bars = slice(1 + cfg.num_cubes, K)
    if cfg.progress_distance == "path" and any(boxes[k][2] % math.pi != 0 for k in range(bars.start, K) if k in boxes):
        raise ValueError('progress_distance = "path" needs axis-aligned barriers: give barrier slots an angle of 0 or pi.')
    lv = lv.__class__(
        episode=lv.episode, ant_pos=ant_pos, ant_dir=ant_dir, ant_active=ant_active,
        poly_pos=pos, poly_rot=torch.stack([torch.cos(ang), torch.sin(ang)]), poly_local=local[..., None], poly_normal=normal[..., None],
        poly_offset=offset[..., None], poly_vertex_weight=weight[..., None],
        poly_inv_mass=inv_mass[:, None], poly_inv_inertia=inv_inertia[:, None], poly_spin_friction=spin[:, None],
        poly_active=active, goal_pos=goal_pos,
        **levels.path_fields(cfg, pos[:, 0], goal_pos, pos[:, bars], half[:, bars, None], active[bars]),
    )
    return state_from_level(lv, zero)
