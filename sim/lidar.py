"""Vectorised LiDAR: R rays per ant against polygons, other ants and the border.

Rays start at the ant's centre, evenly spaced from its heading counter-clockwise, and are
carried as unit vectors rotated by multiply-add (no trigonometry per ray). A ray meets a
convex polygon where it is inside every edge's half-plane (the slab / Cyrus-Beck test),
a disc where the quadratic has a root ahead, and the border where it leaves [-L, L]^2.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from sim.config import SimConfig
from sim.physics import Geometry, boxes_only
from sim.state import State

# Hit classes, as the original: none, cube, border, barrier, ant, MacGuffin.
NONE, CUBE, BORDER, BARRIER, ANT, MACGUFFIN = range(6)
NUM_CLASSES = 6


def ray_directions(cfg: SimConfig, ant_dir: Tensor) -> tuple[Tensor, Tensor]:
    """World-frame unit ray directions from headings (2, A, B). Shape: (A, R, B) each for x and y."""
    R = cfg.lidar_rays
    a = torch.arange(R, device=ant_dir.device, dtype=torch.float32) * (2 * math.pi / R)
    cr, sr = torch.cos(a)[None, :, None], torch.sin(a)[None, :, None]  # (1, R, 1), constants
    hc, hs = ant_dir[0][:, None], ant_dir[1][:, None]  # (A, 1, B)
    return cr * hc - sr * hs, sr * hc + cr * hs


def _edge_planes(normal: Tensor, offset: Tensor, px: Tensor, py: Tensor, ux: Tensor, uy: Tensor):
    """Ray parameters entering and leaving one convex polygon slot, edge plane by edge plane
    (the Cyrus-Beck test).

    Args:
        normal: the slot's world-frame edge normals (2, V, B); offset: (V, B).
        px, py: ray origins (A, 1, B); ux, uy: directions (A, R, B).

    Returns:
        enter, leave: (A, R, B); the ray meets the polygon iff enter <= leave and leave >= 0.
    """
    enter = leave = None
    for v in range(offset.shape[0]):
        n_x, n_y = normal[0, v], normal[1, v]  # (B,)
        num = offset[v] - (n_x * px + n_y * py)  # (A, 1, B)
        den = n_x * ux + n_y * uy  # (A, R, B)
        den = torch.where(den == 0, 1e-30, den)  # parallel: outside the plane -> t = -huge -> a miss
        t = num / den
        e = torch.where(den < 0, t, -math.inf)
        lv = torch.where(den > 0, t, math.inf)
        enter = e if enter is None else torch.maximum(enter, e)
        leave = lv if leave is None else torch.minimum(leave, lv)
    return enter, leave


def _box_slabs(normal: Tensor, offset: Tensor, px: Tensor, py: Tensor, ux: Tensor, uy: Tensor):
    """`_edge_planes` for a box: edges v and v + 2 bound one slab {-o_{v+2} <= n_v . x <= o_v},
    which the ray crosses between the parameters of its two faces: it enters through face
    v + 2 where n_v . u > 0, through face v otherwise. One division per slab instead of one
    per edge, and each per-ray product is used once (the compiled loop keeps it in a register;
    min and max of the two products made inductor store both for every ray and slot)."""
    enter = leave = None
    for v in range(2):
        n_x, n_y = normal[0, v], normal[1, v]  # (B,)
        q = n_x * px + n_y * py  # (A, 1, B)
        den = n_x * ux + n_y * uy  # (A, R, B)
        inv = 1.0 / torch.where(den == 0, 1e-30, den)  # parallel: +-huge, an empty or full interval
        near, far = -offset[v + 2] - q, offset[v] - q  # (A, 1, B), face v + 2's and face v's
        ahead = inv > 0
        lo, hi = torch.where(ahead, near, far) * inv, torch.where(ahead, far, near) * inv
        enter = lo if enter is None else torch.maximum(enter, lo)
        leave = hi if leave is None else torch.minimum(leave, hi)
    return enter, leave


def polygon_hits(cfg: SimConfig, st: State, g: Geometry, k: int, ux: Tensor, uy: Tensor) -> Tensor:
    """Hit distance of every ray on polygon slot k, `inf` for a miss. Shape: (A, R, B)."""
    crossing = _box_slabs if boxes_only(cfg) else _edge_planes
    px, py = st.ant_pos[0][:, None], st.ant_pos[1][:, None]  # (A, 1, B)
    enter, leave = crossing(g.normal[:, k], g.offset[k], px, py, ux, uy)
    hit = (enter <= leave) & (leave >= 0) & st.level.poly_active[k]
    return torch.where(hit, enter.clamp_min(0), math.inf)


def lidar(cfg: SimConfig, st: State, g: Geometry) -> tuple[Tensor, Tensor]:
    """Distance and class of the first hit of every ray.

    Returns:
        dist: hit distance, `inf` where nothing is hit within any range. Shape: (A, R, B).
        cls: hit class (see the constants above). Shape: (A, R, B), int64.
        Rays beyond `cfg.lidar_range` are not cut here; `observe` scales and cuts them.
    """
    ux, uy = ray_directions(cfg, st.ant_dir)  # (A, R, B)
    px, py = st.ant_pos  # (A, B)

    # Polygons, one slot at a time: each slot's hits fold into its class's running minimum,
    # so nothing of shape (K, A, R, B) is stored (inductor wrote four such buffers, 5.5 MB
    # each at 1024 worlds, before the min over K read them back).
    N = cfg.num_cubes
    inf = torch.full_like(ux, math.inf)
    d_mg, d_cube, d_bar = polygon_hits(cfg, st, g, 0, ux, uy), inf, inf
    for k in range(1, cfg.num_polygons):
        d = polygon_hits(cfg, st, g, k, ux, uy)
        if k <= N:
            d_cube = torch.minimum(d_cube, d)
        else:
            d_bar = torch.minimum(d_bar, d)

    # Other ants j: the ray p + t u meets the disc |x - q| = r at t = b - sqrt(b^2 - c).
    mx = px[:, None] - px[None]  # (A_j, A_i, B): other ant j minus this ant i
    my = py[:, None] - py[None]
    b = mx[:, :, None] * ux[None] + my[:, :, None] * uy[None]  # (A_j, A_i, R, B)
    c = (mx * mx + my * my - cfg.ant_radius**2)[:, :, None]  # (A_j, A_i, 1, B)
    disc = b * b - c
    t_ant = torch.where(c < 0, 0.0, b - torch.sqrt(disc.clamp_min(0)))  # starting inside: 0
    A = px.shape[0]
    other = (st.ant_active[:, None] & ~torch.eye(A, dtype=torch.bool, device=px.device)[..., None])[:, :, None]
    hit_ant = other & ((c < 0) | ((disc >= 0) & (t_ant >= 0)))
    d_ant = torch.where(hit_ant, t_ant, math.inf).amin(dim=0)  # (A, R, B)

    # Border: the ray leaves the square [-L, L]^2 through the nearer of its two walls.
    L = cfg.arena_half
    tx = torch.where(ux > 0, (L - px[:, None]) / ux, torch.where(ux < 0, (-L - px[:, None]) / ux, math.inf))
    ty = torch.where(uy > 0, (L - py[:, None]) / uy, torch.where(uy < 0, (-L - py[:, None]) / uy, math.inf))
    d_border = torch.minimum(tx, ty).clamp_min(0)

    dist = torch.minimum(torch.minimum(torch.minimum(d_mg, d_cube), torch.minimum(d_bar, d_ant)), d_border)
    cls = torch.where(dist == d_border, BORDER, torch.where(dist == d_ant, ANT, torch.where(
        dist == d_bar, BARRIER, torch.where(dist == d_cube, CUBE, MACGUFFIN))))
    return dist, cls
