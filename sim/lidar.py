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
from sim.physics import Geometry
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


def lidar(cfg: SimConfig, st: State, g: Geometry) -> tuple[Tensor, Tensor]:
    """Distance and class of the first hit of every ray.

    Returns:
        dist: hit distance, `inf` where nothing is hit within any range. Shape: (A, R, B).
        cls: hit class (see the constants above). Shape: (A, R, B), int64.
        Rays beyond `cfg.lidar_range` are not cut here; `observe` scales and cuts them.
    """
    ux, uy = ray_directions(cfg, st.ant_dir)  # (A, R, B)
    px, py = st.ant_pos  # (A, B)

    # Polygons: entering / leaving parameters along each ray, edge plane by edge plane. Bodies
    # lead the shapes, (K, A, R, B), so each min over bodies is an outer reduction that
    # vectorises across worlds; the loop over a slot's V vertices is unrolled by hand (inductor
    # tiled a middle-axis reduction over V 3x slower, measured).
    nx, ny = g.normal  # (K, V, B)
    pxk, pyk = px[None, :, None], py[None, :, None]  # (1, A, 1, B)
    uxk, uyk = ux[None], uy[None]  # (1, A, R, B)
    enter = leave = None
    for v in range(nx.shape[1]):
        n_x, n_y = nx[:, v, None, None], ny[:, v, None, None]  # (K, 1, 1, B)
        num = g.offset[:, v, None, None] - (n_x * pxk + n_y * pyk)  # (K, A, 1, B)
        den = n_x * uxk + n_y * uyk  # (K, A, R, B)
        den = torch.where(den == 0, 1e-30, den)  # parallel: outside the plane -> t = -huge -> a miss
        t = num / den
        e = torch.where(den < 0, t, -math.inf)
        lv = torch.where(den > 0, t, math.inf)
        enter = e if enter is None else torch.maximum(enter, e)
        leave = lv if leave is None else torch.minimum(leave, lv)
    hit = (enter <= leave) & (leave >= 0) & st.level.poly_active[:, None, None]
    d_k = torch.where(hit, enter.clamp_min(0), math.inf)  # (K, A, R, B)
    # Nearest hit per class (value reductions only: they fuse, an argmin + gather did not).
    N = cfg.num_cubes
    d_mg = d_k[0]
    d_cube = d_k[1:1 + N].amin(dim=0) if N else torch.full_like(d_mg, math.inf)
    d_bar = d_k[1 + N:].amin(dim=0) if cfg.max_barriers else torch.full_like(d_mg, math.inf)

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
