"""Convex-polygon geometry, batched with worlds last.

A polygon slot is V counter-clockwise vertices in its body frame plus, for each edge
v -> v+1, an outward unit normal n and offset o such that the polygon is
{x : n . x <= o for every edge}. Smaller polygons repeat their last vertex to fill V; the
repeated edges copy the closing edge's plane, so every test below needs no special case.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from sim.consts import constant


def box_vertices(half_w: Tensor, half_h: Tensor, V: int) -> Tensor:
    """Vertices of axis-aligned boxes in their body frame, padded to V.

    Args:
        half_w, half_h: half extents. Shape: (...,) any.

    Returns:
        Shape: (2, ..., V), counter-clockwise from (-w, -h).
    """
    sx = constant((-1.0, 1.0, 1.0, -1.0) + (-1.0,) * (V - 4), half_w.device)
    sy = constant((-1.0, -1.0, 1.0, 1.0) + (1.0,) * (V - 4), half_w.device)
    return torch.stack([half_w[..., None] * sx, half_h[..., None] * sy])


def regular_vertices(radius: Tensor, sides: int, V: int) -> Tensor:
    """Vertices of regular polygons (circumradius `radius`) in their body frame, padded to V.

    Returns:
        Shape: (2, ..., V), counter-clockwise, the first vertex at angle -pi/2 + pi/sides
        (so a 4-gon is an axis-aligned square).
    """
    k = torch.arange(V, device=radius.device).clamp(max=sides - 1).float()
    ang = -math.pi / 2 + math.pi / sides + 2 * math.pi * k / sides  # (V,)
    return torch.stack([radius[..., None] * torch.cos(ang), radius[..., None] * torch.sin(ang)])


def edge_planes(verts: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """Outward normals, offsets and vertex weights of padded counter-clockwise polygons.

    Args:
        verts: Shape: (2, ..., V).

    Returns:
        normal (2, ..., V), offset (..., V), weight (..., V): weight is 0 for a vertex that
        repeats the one before it (a padding copy), else 1.
    """
    nxt = torch.roll(verts, -1, dims=-1)
    ex, ey = nxt[0] - verts[0], nxt[1] - verts[1]  # edge v -> v+1
    length = torch.sqrt(ex * ex + ey * ey)
    real = length > 1e-9
    nx, ny = ey / length.clamp_min(1e-9), -ex / length.clamp_min(1e-9)  # outward for CCW
    # A zero-length (padding) edge borrows the plane of the closing edge V-1 -> 0.
    nx = torch.where(real, nx, nx[..., -1:])
    ny = torch.where(real, ny, ny[..., -1:])
    offset = nx * verts[0] + ny * verts[1]
    offset = torch.where(real, offset, offset[..., -1:])
    prev = torch.roll(verts, 1, dims=-1)
    dup = ((verts - prev).abs().amax(dim=0) < 1e-9)
    dup[..., 0] = False
    return torch.stack([nx, ny]), offset, (~dup).float()


def to_world(local: Tensor, pos: Tensor, cos: Tensor, sin: Tensor) -> Tensor:
    """Body-frame points to world frame.

    Args:
        local: Shape: (2, K, V, B).
        pos: body centres. Shape: (2, K, B).
        cos, sin: body rotations. Shape: (K, B).

    Returns:
        Shape: (2, K, V, B).
    """
    c, s = cos[:, None], sin[:, None]
    x = c * local[0] - s * local[1] + pos[0][:, None]
    y = s * local[0] + c * local[1] + pos[1][:, None]
    return torch.stack([x, y])


def world_planes(normal: Tensor, offset: Tensor, pos: Tensor, cos: Tensor, sin: Tensor) -> tuple[Tensor, Tensor]:
    """Body-frame edge planes to world frame: normals (2, K, V, B), offsets (K, V, B)."""
    c, s = cos[:, None], sin[:, None]
    nx = c * normal[0] - s * normal[1]
    ny = s * normal[0] + c * normal[1]
    off = offset + nx * pos[0][:, None] + ny * pos[1][:, None]
    return torch.stack([nx, ny]), off


def rotate(v: Tensor, angle: Tensor) -> Tensor:
    """Rotate unit vectors v (2, ...) by small angles (...), without trigonometry.

    cos and sin come from their Taylor series to 5th order, then the result is renormalised:
    error below 1e-6 rad for |angle| < 0.3 (a substep turns bodies by < 0.05 rad here).
    Polynomials fuse into the compiled loops; a cos there was recomputed per ray-plane pair.
    """
    a2 = angle * angle
    c = 1 - a2 * (0.5 - a2 / 24)
    s = angle * (1 - a2 * (1 / 6 - a2 / 120))
    x = c * v[0] - s * v[1]
    y = s * v[0] + c * v[1]
    n = torch.rsqrt(x * x + y * y)
    return torch.stack([x * n, y * n])


def aabb_gap(c1: Tensor, h1: Tensor, c2: Tensor, h2: Tensor) -> Tensor:
    """Euclidean gap between axis-aligned boxes (0 when they touch or overlap).

    Args:
        c1, c2: centres. Shape: (2, ...) broadcastable.
        h1, h2: half extents. Shape: (2, ...) broadcastable.
    """
    gx = ((c1[0] - c2[0]).abs() - h1[0] - h2[0]).clamp_min(0)
    gy = ((c1[1] - c2[1]).abs() - h1[1] - h2[1]).clamp_min(0)
    return torch.sqrt(gx * gx + gy * gy)
