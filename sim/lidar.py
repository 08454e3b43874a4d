"""Vectorised LiDAR: R rays per ant against polygons, other ants and the border.

Rays start at the ant's centre, evenly spaced from its heading counter-clockwise, and are
carried as unit vectors rotated by multiply-add (no trigonometry per ray). A ray meets a
convex polygon where it is inside every edge's half-plane (the Cyrus-Beck test; a box is
two slabs in its own frame), a disc where the quadratic has a root ahead, and the border
where it leaves [-L, L]^2.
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


def ray_angles(cfg: SimConfig, device: torch.device) -> tuple[Tensor, Tensor]:
    """cos and sin of each ray's angle off the heading, constants. Shape: (1, R, 1) each."""
    R = cfg.lidar_rays
    a = torch.arange(R, device=device, dtype=torch.float32) * (2 * math.pi / R)
    return torch.cos(a)[None, :, None], torch.sin(a)[None, :, None]


def ray_directions(cfg: SimConfig, ant_dir: Tensor) -> tuple[Tensor, Tensor]:
    """World-frame unit ray directions from headings (2, A, B). Shape: (A, R, B) each for x and y."""
    cr, sr = ray_angles(cfg, ant_dir.device)
    hc, hs = ant_dir[0][:, None], ant_dir[1][:, None]  # (A, 1, B)
    return cr * hc - sr * hs, sr * hc + cr * hs


def _plane_hits(normal: Tensor, offset: Tensor, px: Tensor, py: Tensor, ux: Tensor, uy: Tensor) -> Tensor:
    """Hit distance of every ray on one convex polygon slot, edge plane by edge plane (the
    Cyrus-Beck test); `inf` for a miss.

    Args:
        normal: the slot's world-frame edge normals (2, V, B); offset: (V, B).
        px, py: ray origins (A, 1, B); ux, uy: directions (A, R, B).

    Returns:
        Shape: (A, R, B). The ray meets the polygon iff it enters before it leaves, ahead.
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
    t = enter.clamp_min(0)
    return torch.where(t <= leave, t, math.inf)


def box_frames(st: State) -> Tensor:
    """Every ant in every polygon slot's frame: its centre (x, y) and its heading (cos, sin).

    One stacked tensor that every slot's rays read, so the compiled LiDAR stores these
    (A, K, B) numbers once instead of recomputing them per ray (1.43x faster LiDAR than
    recomputing, one-off A/B at 4096 worlds).

    Returns:
        Shape: (4, A, K, B).
    """
    c, s = st.poly_rot[0][None], st.poly_rot[1][None]  # (1, K, B)
    dx = st.ant_pos[0][:, None] - st.poly_pos[0][None]  # (A, K, B)
    dy = st.ant_pos[1][:, None] - st.poly_pos[1][None]
    hc, hs = st.ant_dir[0][:, None], st.ant_dir[1][:, None]
    return torch.stack([c * dx + s * dy, c * dy - s * dx, c * hc + s * hs, c * hs - s * hc])


def _box_hits(st: State, frames: Tensor, k: int, cr: Tensor, sr: Tensor) -> Tensor:
    """`_plane_hits` for a box slot, in the box's frame: each axis is one slab |x| <= half
    extent, which the ray crosses in an interval centred at -origin / direction, half as
    wide as half extent / |direction| (one division per slab, no choice of near and far face).

    Args:
        frames: `box_frames`, (4, A, K, B).
        cr, sr: `ray_angles`, (1, R, 1).

    Returns:
        Shape: (A, R, B), `inf` for a miss.
    """
    hx, hy = st.level.poly_local[0, k, 2], st.level.poly_local[1, k, 2]  # (+w, +h) at vertex 2
    ox, oy, rc, rs = (frames[i, :, k, None] for i in range(4))  # (A, 1, B)
    ux, uy = cr * rc - sr * rs, sr * rc + cr * rs  # (A, R, B) the rays in the box's frame
    # Parallel, or so nearly that 1 / u overflows (a denormal component; inf x a zero origin
    # would be NaN): +huge, an empty or a full slab whichever the sign.
    ix = 1.0 / torch.where(ux.abs() < 1e-30, 1e-30, ux)
    iy = 1.0 / torch.where(uy.abs() < 1e-30, 1e-30, uy)
    mx, wx = -ox * ix, hx * ix.abs()
    my, wy = -oy * iy, hy * iy.abs()
    enter = torch.maximum(mx - wx, my - wy).clamp_min(0)
    return torch.where(enter <= torch.minimum(mx + wx, my + wy), enter, math.inf)


def polygon_hits(cfg: SimConfig, st: State, g: Geometry, k: int, ux: Tensor, uy: Tensor,
                 frames: Tensor | None = None) -> Tensor:
    """Hit distance of every ray on polygon slot k, `inf` for a miss or an empty slot.
    frames: `box_frames` where every polygon is a box (None: computed here). Shape: (A, R, B)."""
    if boxes_only(cfg):
        d = _box_hits(st, box_frames(st) if frames is None else frames, k, *ray_angles(cfg, ux.device))
    else:
        px, py = st.ant_pos[0][:, None], st.ant_pos[1][:, None]  # (A, 1, B)
        d = _plane_hits(g.normal[:, k], g.offset[k], px, py, ux, uy)
    return torch.where(st.level.poly_active[k], d, math.inf)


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
    frames = box_frames(st) if boxes_only(cfg) else None
    d_mg, d_cube, d_bar = polygon_hits(cfg, st, g, 0, ux, uy, frames), inf, inf
    for k in range(1, cfg.num_polygons):
        d = polygon_hits(cfg, st, g, k, ux, uy, frames)
        if k <= N:
            d_cube = torch.minimum(d_cube, d)
        else:
            d_bar = torch.minimum(d_bar, d)

    # Other ants: ant i against j = i + o (mod A) for each offset o (A - 1 of them, no self
    # pairs to mask); the ray p + t u meets the disc |x - q| = r at t = b - sqrt(b^2 - c),
    # from 0 where it starts inside. A negative root under the sqrt gives NaN: a miss.
    A = px.shape[0]
    d_ant = inf
    # A fixed count, unrolled in the compiled graph, each offset folding into the running
    # minimum: the loop-free form (all offsets as windows of the ant list written twice, then
    # a min over them) made the compiled LiDAR take 1.28x as long (scripts/ab_step.py --part
    # lidar against the loop, median of 10 block pairs).
    for o in range(1, A):
        mx, my = (torch.roll(px, -o, 0) - px)[:, None], (torch.roll(py, -o, 0) - py)[:, None]  # (A, 1, B)
        c = mx * mx + my * my - cfg.ant_radius**2
        b = mx * ux + my * uy  # (A, R, B)
        t = torch.where(c < 0, 0.0, b - torch.sqrt(b * b - c))
        other = torch.roll(st.ant_active, -o, 0)[:, None]
        d_ant = torch.minimum(d_ant, torch.where(other & (t >= 0), t, math.inf))

    # Border: the ray leaves the square [-L, L]^2 through the nearer of its two walls.
    L = cfg.arena_half
    tx = torch.where(ux > 0, (L - px[:, None]) / ux, torch.where(ux < 0, (-L - px[:, None]) / ux, math.inf))
    ty = torch.where(uy > 0, (L - py[:, None]) / uy, torch.where(uy < 0, (-L - py[:, None]) / uy, math.inf))
    d_border = torch.minimum(tx, ty).clamp_min(0)

    dist = torch.minimum(torch.minimum(torch.minimum(d_mg, d_cube), torch.minimum(d_bar, d_ant)), d_border)
    cls = torch.where(dist == d_border, BORDER, torch.where(dist == d_ant, ANT, torch.where(
        dist == d_bar, BARRIER, torch.where(dist == d_cube, CUBE, MACGUFFIN))))
    return dist, cls


def seen_barriers(cfg: SimConfig, st: State, g: Geometry, dist: Tensor | None = None) -> tuple[Tensor, Tensor, Tensor]:
    """What the team's LiDAR sees of each barrier right now: the part of it between the
    extreme points where the active ants' rays first hit it, within range.

    A barrier is an axis-aligned box (level generation makes them so). A ray sees barrier k
    where its first hit is on k (k's hit distance equals the LiDAR's, to 1e-4) within
    `cfg.lidar_range`. The seen part spans those hit points along each axis, widened to at
    least the barrier's thickness across, and clipped to the barrier. A barrier no ray sees
    is inactive. The same information the team's observations hold (each ray's depth and
    class, from each ant's position and heading), pooled over the team.

    Args:
        dist: `lidar`'s first-hit distances (A, R, B), where already computed.

    Returns:
        centre: the seen parts' centres. Shape: (2, M, B), M = cfg.max_barriers.
        half: their half extents. Shape: (2, M, B).
        active: which barriers are seen at all. Shape: (M, B), bool.
    """
    ux, uy = ray_directions(cfg, st.ant_dir)  # (A, R, B)
    if dist is None:
        dist = lidar(cfg, st, g)[0]
    frames = box_frames(st) if boxes_only(cfg) else None
    px, py = st.ant_pos[0][:, None], st.ant_pos[1][:, None]  # (A, 1, B)
    ray_on = st.ant_active[:, None] & (dist <= cfg.lidar_range)  # (A, R, B)
    K0 = 1 + cfg.num_cubes
    centres, halves, actives = [], [], []
    for k in range(K0, cfg.num_polygons):  # a fixed count of barrier slots
        t = polygon_hits(cfg, st, g, k, ux, uy, frames)
        # this ray's first hit is on barrier k (a margin for the compiled LiDAR's own rounding)
        seen = ray_on & (t <= dist + 1e-4)  # (A, R, B)
        t = torch.where(seen, t, 0.0)
        full = st.level.poly_local[:, k].abs().amax(dim=1)  # (2, B) the barrier's half extents
        thick = full.amin(dim=0)  # (B,)
        c = st.poly_pos[:, k]  # (2, B)
        lo, hi = [], []
        for axis, (p, u) in enumerate(((px, ux), (py, uy))):
            rel = p + t * u - c[axis]  # (A, R, B) hit points off the centre
            low = torch.where(seen, rel, math.inf).flatten(0, 1).amin(dim=0)
            high = torch.where(seen, rel, -math.inf).flatten(0, 1).amax(dim=0)
            lo.append(torch.minimum(low, -thick).clamp_min(-full[axis]))
            hi.append(torch.maximum(high, thick).clamp_max(full[axis]))
        lo, hi = torch.stack(lo), torch.stack(hi)  # (2, B)
        centres.append(c + (lo + hi) / 2)
        halves.append((hi - lo) / 2)
        actives.append(st.level.poly_active[k] & seen.flatten(0, 1).any(dim=0))
    return torch.stack(centres, 1), torch.stack(halves, 1), torch.stack(actives)


def merge_seen(lo: Tensor, hi: Tensor, had: Tensor, centre: Tensor, half: Tensor, seen: Tensor
               ) -> tuple[Tensor, Tensor, Tensor]:
    """A memory of seen spans (corners lo, hi (2, M, B); had (M, B): anything seen yet) with
    this step's view (`seen_barriers`' centre, half, seen) added: per barrier the span from
    the lowest to the highest corner of both; corners stay 0 where nothing was ever seen.
    Returns (lo, hi, had)."""
    lo = torch.where(had, torch.where(seen, torch.minimum(centre - half, lo), lo), torch.where(seen, centre - half, 0.0))
    hi = torch.where(had, torch.where(seen, torch.maximum(centre + half, hi), hi), torch.where(seen, centre + half, 0.0))
    return lo, hi, had | seen
