"""Level generation: batched, deterministic, with every placement rule of `../shared/REFERENCE.md`.

A level is a pure function of (seed, world id, episode index). Rejection sampling is done
as tensors: each world draws all its candidates at once and keeps the first valid one
(barriers: 30 tries, as the original), or a random subset of valid cells of a spawn grid
(cubes and ants: distinct cells cannot overlap, so no pairwise test is needed).
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from sim import geometry, path, rng
from sim.config import SimConfig, ant_spawn_cell
from sim.consts import constant
from sim.state import Level

# Streams of random draws, one name each (the values only need to differ).
_SIDE, _MG, _GOAL, _NBAR, _BAR, _CUBE_CELL, _CUBE_SIZE, _CUBE_ANGLE, _ANT_CELL, _ANT_ANGLE, _TEAM, _BLOCK = range(12)

# Unit vectors towards each border wall: left, right, bottom, top.
_WALL_DIR = ((-1.0, 0.0), (1.0, 0.0), (0.0, -1.0), (0.0, 1.0))


def cube_cell(cfg: SimConfig) -> float:
    """Side of a cube spawn cell: wide enough for the largest cube at any rotation."""
    return 2 * cube_bound_radius(cfg) + 2 * cfg.spawn_clearance + 0.4


def cube_bound_radius(cfg: SimConfig) -> float:
    side = cfg.cube_base * cfg.cube_scale_max
    return side * math.sqrt(0.5) if cfg.cube_sides == 4 else side / 2


def generate(cfg: SimConfig, world_id: Tensor, episode: Tensor, compiled: bool = False) -> Level:
    """Levels for B worlds.

    Args:
        world_id: Shape: (B,), int64.
        episode: Shape: (B,), int64.
        compiled: draw the random bits through a compiled kernel (`rng.uniform`): the same
            levels, bit for bit (tests/test_levels.py), about a quarter faster at 4096 worlds.

    Returns:
        A `Level` with worlds last; K = 1 + num_cubes + max_barriers polygon slots.
    """
    dev = world_id.device
    B, L, V = world_id.shape[0], cfg.arena_half, cfg.num_vertices
    key = lambda stream: rng.stream_key(cfg.seed, world_id, episode, stream)  # noqa: E731
    draw = lambda stream, n: rng.uniform(key(stream), n, compiled=compiled)  # noqa: E731

    # MacGuffin and goal: 3-6 units in from a random wall, the goal by the opposite wall.
    side = (draw(_SIDE, 1)[0] * 4).long().clamp(max=3)  # (B,)
    wall = constant(_WALL_DIR, dev)[side].T  # (2, B)
    along = torch.stack([wall[1].abs(), wall[0].abs()])  # (2, B) unit vector along that wall
    span = L - cfg.start_wall_max

    def by_wall(stream: int, sign: float) -> Tensor:
        u = draw(stream, 2)
        inward = cfg.start_wall_min + (cfg.start_wall_max - cfg.start_wall_min) * u[0]
        return sign * wall * (L - inward) + along * (span * (2 * u[1] - 1))

    mg_pos, goal_pos = by_wall(_MG, 1.0), by_wall(_GOAL, -1.0)  # (2, B) each
    goal_pos = mg_pos + cfg.goal_distance_scale * (goal_pos - mg_pos)  # the curriculum's nearer goal
    mg_half = torch.full((2, B), cfg.macguffin_size / 2, device=dev)
    goal_half = torch.full((2, B), cfg.goal_size / 2, device=dev)

    bar_pos, bar_half, bar_active = _barriers(cfg, draw, mg_pos, mg_half, goal_pos, goal_half)
    cube_pos, cube_verts, cube_angle, cube_inertia_per_mass = _cubes(
        cfg, key, draw, compiled, mg_pos, mg_half, goal_pos, goal_half, bar_pos, bar_half, bar_active)

    # Assemble the K polygon slots: MacGuffin, cubes, barriers.
    mg_verts = geometry.box_vertices(mg_half[0][None], mg_half[1][None], V).permute(0, 1, 3, 2)  # (2, 1, V, B)
    bar_verts = geometry.box_vertices(bar_half[0], bar_half[1], V).permute(0, 1, 3, 2)  # (2, M, V, B)
    local = torch.cat([mg_verts, cube_verts, bar_verts], dim=1)  # (2, K, V, B)
    normal, offset, weight = geometry.edge_planes(local.permute(0, 1, 3, 2))  # planes along the last axis
    normal, offset, weight = normal.permute(0, 1, 3, 2), offset.permute(0, 2, 1), weight.permute(0, 2, 1)

    N, M = cfg.num_cubes, cfg.max_barriers
    mass = constant((cfg.macguffin_mass,) + (cfg.cube_mass,) * N, dev)[:, None].expand(1 + N, B)
    mg_ipm = (mg_half[0] ** 2 + mg_half[1] ** 2)[None] / 3  # box: I / m = (w^2 + h^2) / 12, full sides
    ipm = torch.cat([mg_ipm, cube_inertia_per_mass], dim=0)  # (1 + N, B) inertia per unit mass
    inv_mass = torch.cat([1 / mass, mass.new_zeros(M, B)])  # barriers are static
    inv_inertia = torch.cat([1 / (mass * ipm), mass.new_zeros(M, B)])
    spin = torch.cat([spin_friction(cfg, ipm), mass.new_zeros(M, B)])

    poly_pos = torch.cat([mg_pos[:, None], cube_pos, bar_pos], dim=1)  # (2, K, B)
    poly_angle = torch.cat([torch.zeros(1, B, device=dev), cube_angle, torch.zeros(M, B, device=dev)])
    poly_rot = torch.stack([torch.cos(poly_angle), torch.sin(poly_angle)])  # (2, K, B)
    poly_active = torch.cat([torch.ones(1 + N, B, dtype=torch.bool, device=dev), bar_active])

    ant_pos, ant_angle = _ants(cfg, key, draw, compiled, poly_pos, poly_rot, normal, offset, poly_active)
    ant_active = _team(cfg, draw, B, dev)

    return contiguous(Level(
        episode=episode.clone(),
        ant_pos=ant_pos,
        ant_dir=torch.stack([torch.cos(ant_angle), torch.sin(ant_angle)]),
        ant_active=ant_active,
        poly_pos=poly_pos,
        poly_rot=poly_rot,
        poly_local=local,
        poly_normal=normal,
        poly_offset=offset,
        poly_vertex_weight=weight,
        poly_inv_mass=inv_mass,
        poly_inv_inertia=inv_inertia,
        poly_spin_friction=spin,
        poly_active=poly_active,
        goal_pos=goal_pos,
        **path_fields(cfg, mg_pos, goal_pos, bar_pos, bar_half, bar_active),
    ))


def path_fields(cfg: SimConfig, mg_pos: Tensor, goal_pos: Tensor, bar_pos: Tensor, bar_half: Tensor,
                bar_active: Tensor) -> dict[str, Tensor]:
    """The `Level` fields of the progress distance: start_dist and the path graph (`sim.path`).
    With the straight distance the graph has no barriers (zero-size fields), so neither level
    generation nor the step pays for it.

    Args:
        mg_pos, goal_pos: Shape: (2, B). bar_pos, bar_half: axis-aligned barriers, (2, M, B);
        bar_active: (M, B).
    """
    if cfg.progress_distance != "path":  # no barrier slots in the graph: zero-size fields
        bar_pos, bar_half, bar_active = bar_pos[:, :0], bar_half[:, :0], bar_active[:0]
    offset = path.octagons(bar_half, bar_active, cfg.path_clearance)
    node = path.vertices(bar_pos, offset)
    node_dist = path.vertex_distances(bar_pos, offset, node, goal_pos, cfg.arena_half, cfg.path_clearance)
    start = path.distance(mg_pos, goal_pos, bar_pos, offset, node, node_dist)
    out = dict(start_dist=start, path_centre=bar_pos, path_offset=offset, path_node=node, path_node_dist=node_dist)
    # Dense row-major strides, also for the zero-size fields (`contiguous` keeps a slice's):
    # the compiled step's outputs have them, and a stride differing from the first state's
    # made torch.compile recompile each step function on its guards.
    return {k: v.clone(memory_format=torch.contiguous_format) for k, v in out.items()}


def start_line_crossings(cfg: SimConfig, level: Level) -> Tensor:
    """Which barriers stand across the MacGuffin's straight line from its start to the goal:
    the line crosses the barrier grown by cfg.path_clearance (`sim.path.octagons`), so the
    MacGuffin's centre cannot follow it. For failure analysis and tests. Shape: (M, B), bool."""
    K0 = 1 + cfg.num_cubes
    half = level.poly_local[:, K0:].abs().amax(dim=2)  # (2, M, B): axis-aligned barriers
    offset = path.octagons(half, level.poly_active[K0:], cfg.path_clearance)  # (M, 8, B)
    mg, goal, centre = level.poly_pos[:, 0], level.goal_pos, level.poly_pos[:, K0:]
    rows = [path.blocked(mg, goal, centre[:, k:k + 1], offset[k:k + 1]) for k in range(cfg.max_barriers)]
    return torch.stack(rows) if rows else torch.zeros(0, mg.shape[-1], dtype=torch.bool, device=mg.device)


def start_line_blocked(cfg: SimConfig, level: Level) -> Tensor:
    """Whether any barrier stands across the start line (`start_line_crossings`). Shape: (B,), bool."""
    return start_line_crossings(cfg, level).any(dim=0)


def spin_friction(cfg: SimConfig, inertia_per_mass: Tensor) -> Tensor:
    """Angular deceleration from ground friction, rad/s^2: torque mu g m r_f over I, with r_f
    the footprint's mean radius, taken as (2/3) sqrt(2 I / m) (exact for a disc, 0.6% off
    for a square)."""
    r_f = (2 / 3) * torch.sqrt(2 * inertia_per_mass)
    return cfg.ground_friction * cfg.gravity * r_f / inertia_per_mass


def contiguous(level: Level) -> Level:
    """Every field in plain worlds-last memory order: permuted views made the compiled LiDAR
    read vertices with strides (98 -> 88 ms at 4096 worlds once contiguous)."""
    return Level(**{k: v.contiguous() for k, v in vars(level).items()})


def _first_valid(valid: Tensor) -> tuple[Tensor, Tensor]:
    """Index of the first true candidate (T, B) -> (B,), and whether any was true."""
    return valid.to(torch.uint8).argmax(dim=0), valid.any(dim=0)


def _take(x: Tensor, idx: Tensor) -> Tensor:
    """Candidate idx (B,) of each world from x (2, T, B) -> (2, B)."""
    return x.gather(1, idx[None, None].expand(2, 1, -1))[:, 0]


def _barriers(cfg, draw, mg_pos, mg_half, goal_pos, goal_half):
    """0..max_barriers axis-aligned walls by rejection sampling, 30 tries each, in order.

    With `cfg.blocking_barrier`, the first slot of a world whose draw says so tries its
    candidates across the start line first (`_blocking_candidates`) and is then placed even
    if the world asked for no barrier; where none of them passes the rules, it falls back to
    the paper's candidates and count. The other worlds draw exactly the paper's barriers."""
    dev, B, L, T, M = mg_pos.device, mg_pos.shape[1], cfg.arena_half, cfg.barrier_tries, cfg.max_barriers
    want = cfg.min_barriers + (draw(_NBAR, 1)[0] * (M - cfg.min_barriers + 1)).long()  # (B,)
    pos = torch.zeros(2, M, B, device=dev)
    half = torch.zeros(2, M, B, device=dev)
    active = torch.zeros(M, B, dtype=torch.bool, device=dev)
    u = draw(_BAR, 4 * T * max(M, 1)).view(max(M, 1), 4, T, B)
    block = None
    if cfg.blocking_barrier > 0 and M > 0:  # a config constant: the paper's levels draw nothing more
        block, c_block, h_block = _blocking_candidates(cfg, draw, mg_pos, goal_pos)
    for m in range(M):  # a fixed count of slots; each sees the ones placed before it
        horizontal = u[m, 0] < 0.5  # (T, B)
        length = cfg.barrier_length_min + (cfg.barrier_length_max - cfg.barrier_length_min) * u[m, 1]
        hx = torch.where(horizontal, length / 2, cfg.barrier_thickness / 2)
        hy = torch.where(horizontal, cfg.barrier_thickness / 2, length / 2)
        c = torch.stack([(L - hx) * (2 * u[m, 2] - 1), (L - hy) * (2 * u[m, 3] - 1)])  # (2, T, B)
        h = torch.stack([hx, hy])
        blocking = m == 0 and block is not None
        if blocking:  # the blocking candidates first, then the paper's
            c, h = torch.cat([c_block, c], dim=1), torch.cat([h_block, h], dim=1)  # (2, 2T, B)
        ok = geometry.aabb_gap(c, h, mg_pos[:, None], mg_half[:, None]) >= cfg.barrier_clear_macguffin
        ok &= geometry.aabb_gap(c, h, goal_pos[:, None], goal_half[:, None]) >= cfg.barrier_clear_goal
        if m > 0:
            gap = geometry.aabb_gap(c[:, :, None], h[:, :, None], pos[:, None, :m], half[:, None, :m])  # (T, m, B)
            ok &= ((gap >= cfg.barrier_clear_barrier) | ~active[None, :m]).all(dim=1)
        if blocking:
            ok[:T] &= block[None]
        idx, found = _first_valid(ok)
        if blocking:
            across = found & (idx < T)  # (B,) placed across the start line
            idx = torch.where(found, idx, T)  # none valid: the paper's first candidate, as without the knob
            want = torch.where(across, want.clamp(min=1), want)
        pos[:, m], half[:, m] = _take(c, idx), _take(h, idx)
        active[m] = found & (m < want)
    return pos, half, active


def _blocking_candidates(cfg, draw, mg_pos, goal_pos):
    """Barrier candidates across the MacGuffin's straight line to the goal (`blocking_barrier`).

    Each crosses the line at a point of its middle 60%, square to the line's main axis
    (horizontal when the goal lies above or below), at a uniform point along its own length;
    lengths as the paper's. Returns:
        which worlds block (B,) bool, centres and half-extents (2, T, B) each.
    """
    T = cfg.barrier_tries
    ub = draw(_BLOCK, 1 + 3 * T)
    block = ub[0] < cfg.blocking_barrier  # (B,)
    t, lu, su = 0.2 + 0.6 * ub[1:1 + T], ub[1 + T:1 + 2 * T], ub[1 + 2 * T:]  # (T, B) each
    line = goal_pos - mg_pos  # (2, B)
    horizontal = (line[1].abs() >= line[0].abs())[None]  # (1, B): the barrier lies across the line
    length = cfg.barrier_length_min + (cfg.barrier_length_max - cfg.barrier_length_min) * lu
    shift = (su - 0.5) * length  # where along the barrier the line crosses it
    cross = mg_pos[:, None] + t[None] * line[:, None]  # (2, T, B)
    hx = torch.where(horizontal, length / 2, cfg.barrier_thickness / 2)
    hy = torch.where(horizontal, cfg.barrier_thickness / 2, length / 2)
    h = torch.stack([hx, hy])
    c = cross + torch.stack([torch.where(horizontal, shift, 0.0), torch.where(horizontal, 0.0, shift)])
    c = torch.maximum(torch.minimum(c, cfg.arena_half - h), h - cfg.arena_half)  # inside the arena
    return block, c, h


def _random_cells(key: Tensor, G: int, cell: float, L: float, jitter: float, n: int, near: Tensor | None = None,
                  radius: float | None = None, compiled: bool = False):
    """n distinct random cells of a G x G grid per world, each with a jittered point; with
    ``near`` (2, B) and ``radius``, cells whose centre lies within radius of it come first.

    Returns:
        points (2, n, B) and their random keys (n, B) in increasing order, in [0, 2).
    """
    C = G * G
    u = rng.uniform(key, C, compiled=compiled)  # (C, B)
    origin = -G * cell / 2
    if radius is not None:
        idx = torch.arange(C, device=u.device)
        centre = torch.stack([origin + (idx % G + 0.5) * cell, origin + (idx // G + 0.5) * cell])  # (2, C)
        far = torch.linalg.vector_norm(centre[:, :, None] - near[:, None], dim=0) > radius  # (C, B)
        u = u + far.to(u.dtype)
    keys, cells = torch.topk(u, n, dim=0, largest=False)  # (n, B): a random subset, in key order
    jit = torch.stack([rng.uniform_at(key, C + cells, compiled=compiled),
                       rng.uniform_at(key, 2 * C + cells, compiled=compiled)]) * 2 - 1  # (2, n, B)
    cx, cy = cells % G, cells // G
    pts = torch.stack([origin + (cx + 0.5) * cell, origin + (cy + 0.5) * cell]) + jitter * jit
    return pts, keys


def _pick_valid(pts: Tensor, keys: Tensor, valid: Tensor, n: int) -> Tensor:
    """The n valid candidates with the smallest keys (invalid ones only if too few are valid)."""
    score = keys + 4.0 * (~valid).float()  # keys are in [0, 2): valid ones always come first
    idx = torch.topk(score, n, dim=0, largest=False).indices  # (n, B)
    return pts.gather(1, idx[None].expand(2, n, -1))


def _cubes(cfg, key, draw, compiled, mg_pos, mg_half, goal_pos, goal_half, bar_pos, bar_half, bar_active):
    """num_cubes movable polygons in distinct cells of a coarse grid, clear of everything."""
    dev, B, L, N, V = mg_pos.device, mg_pos.shape[1], cfg.arena_half, cfg.num_cubes, cfg.num_vertices
    cell = cube_cell(cfg)
    G = int(2 * L // cell)
    R = cube_bound_radius(cfg)
    n_cand = min(G * G, max(4 * N, 16))
    pts, keys = _random_cells(key(_CUBE_CELL), G, cell, L, (cell - 2 * R - cfg.spawn_clearance) / 2, n_cand,
                               compiled=compiled)
    need = R + cfg.spawn_clearance
    zero = torch.zeros(2, 1, 1, device=dev)
    ok = geometry.aabb_gap(pts, zero, mg_pos[:, None], mg_half[:, None]) >= need
    ok &= geometry.aabb_gap(pts, zero, goal_pos[:, None], goal_half[:, None]) >= need
    gap = geometry.aabb_gap(pts[:, :, None], zero[..., None], bar_pos[:, None], bar_half[:, None])  # (n, M, B)
    ok &= ((gap >= need) | ~bar_active[None]).all(dim=1)
    pos = _pick_valid(pts, keys, ok, N)  # (2, N, B)

    u = draw(_CUBE_SIZE, 2 * N).view(2, N, B)
    scale = cfg.cube_scale_min + (cfg.cube_scale_max - cfg.cube_scale_min) * u
    half = cfg.cube_base * scale / 2  # (2, N, B)
    if cfg.cube_sides == 4:
        verts = geometry.box_vertices(half[0], half[1], V)  # (2, N, B, V)
        ipm = (half[0] ** 2 + half[1] ** 2) / 3
    else:  # a regular polygon with circumradius = half the first side
        verts = geometry.regular_vertices(half[0], cfg.cube_sides, V)
        ipm = half[0] ** 2 * (2 + math.cos(2 * math.pi / cfg.cube_sides)) / 6
    angle = draw(_CUBE_ANGLE, N).view(N, B) * (2 * math.pi)
    return pos, verts.permute(0, 1, 3, 2), angle, ipm


def _ants(cfg, key, draw, compiled, poly_pos, poly_rot, normal, offset, poly_active):
    """A ants in distinct cells of a fine grid, clear of every polygon, random headings."""
    L, A, B = cfg.arena_half, cfg.num_ants, poly_pos.shape[-1]
    cell = ant_spawn_cell(cfg)
    G = int(2 * L // cell)
    n_cand = min(G * G, 4 * A + 32)
    pts, keys = _random_cells(key(_ANT_CELL), G, cell, L, (cell - 2 * cfg.ant_radius - cfg.spawn_clearance) / 2, n_cand,
                              near=poly_pos[:, 0], radius=cfg.ant_spawn_radius, compiled=compiled)
    nw, ow = geometry.world_planes(normal, offset, poly_pos, poly_rot[0], poly_rot[1])
    # Signed plane distance max_e (n . p - o) is a lower bound of the true distance outside.
    sep = (nw[0][None] * pts[0][:, None, None] + nw[1][None] * pts[1][:, None, None] - ow[None]).amax(dim=2)  # (n, K, B)
    ok = ((sep >= cfg.ant_radius + cfg.spawn_clearance) | ~poly_active[None]).all(dim=1)  # (n, B)
    pos = _pick_valid(pts, keys, ok, A)
    angle = draw(_ANT_ANGLE, A).view(A, B) * (2 * math.pi)
    return pos, angle


def _team(cfg: SimConfig, draw, B: int, dev) -> Tensor:
    """All A slots active, unless the config draws a team size per level."""
    A = cfg.num_ants
    if cfg.min_active_ants is None:
        return torch.ones(A, B, dtype=torch.bool, device=dev)
    n = cfg.min_active_ants + (draw(_TEAM, 1)[0] * (A - cfg.min_active_ants + 1)).long()  # (B,)
    return torch.arange(A, device=dev)[:, None] < n[None]
