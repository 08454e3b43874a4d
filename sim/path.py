"""Path distance: how far the MacGuffin's centre must travel to the goal round the barriers.

An option of ours (`SimConfig.progress_distance = "path"`), not the paper's: its progress
reward (equation 1) measures the MacGuffin-to-goal distance in a straight line, so pushing
the MacGuffin round a barrier that stands between it and the goal is penalised first.

Where the centre cannot go is, near each (axis-aligned) barrier, the barrier grown by the
MacGuffin's reach: half its side off a face, more round a corner as it turns. We grow each
barrier into an octagon, by the clearance c off its faces and with its corners cut at
distance c from the barrier's corners (so a centre held 1.5 from every point of the barrier
is outside it while c <= 1.5 cos 22.5 deg = 1.386). Shortest paths round convex polygons
bend only at their vertices, so a visibility graph over the 8 M vertices is exact: per
level, Bellman-Ford gives each vertex its distance to the goal; per step, the distance is
the best of the straight line (where it clears every octagon) and each visible vertex plus
that vertex's distance. Cubes move and are left out. Batched over worlds, worlds last.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from sim.consts import constant

EPS = 1e-3  # vertices sit this far outside their octagon, which segment tests shrink by as much
FAR = 1e4  # "no path" (finite, so differences stay finite)
SIDES = 8
_ANGLE = [k * math.pi / 4 for k in range(SIDES)]  # plane normals: +x, then counter-clockwise
_NORMAL = tuple((round(math.cos(a), 12), round(math.sin(a), 12)) for a in _ANGLE)


def _norm(d: Tensor) -> Tensor:
    """Length of vectors stacked on the leading axis, (2, ...) -> (...): pointwise, where
    `torch.linalg.vector_norm(d, dim=0)` reduces over the outer axis, eagerly 12.6 ms against
    0.03 for (2, 5, 24, 512) on 2 cores (one-off); it took the detour policy from 27 to 16 ms
    per step at 512 worlds."""
    return torch.hypot(d[0], d[1])


def _normals(like: Tensor) -> Tensor:
    """The octagon's outward unit normals. Shape: (2, 8)."""
    return constant(_NORMAL, like.device, like.dtype).T


def octagons(half: Tensor, active: Tensor, clearance: float) -> Tensor:
    """Plane offsets of each grown barrier, in its centre's frame (inside: n . x <= offset),
    less EPS; every offset -1 (an empty octagon) for an unused slot.

    Args:
        half: barrier half extents. Shape: (2, M, B).
        active: Shape: (M, B), bool.

    Returns:
        Shape: (M, 8, B).
    """
    n = _normals(half)
    support = (n.abs()[:, None, :, None] * half[:, :, None]).sum(0)  # (M, 8, B): the box's extent along n
    off = support + (clearance - EPS)
    return torch.where(active[:, None], off, -1.0)


def blocked(a: Tensor, b: Tensor, centre: Tensor, offset: Tensor) -> Tensor:
    """Whether the segment a -> b crosses any octagon (Cyrus-Beck clipping).

    Args:
        a, b: segment ends, broadcastable to (2, ..., B).
        centre: octagon centres (2, M, B); offset: (M, 8, B) from `octagons`, or per segment
            (M, 8, ..., B) with the segments' axes (`_seen_from`).

    Returns:
        Shape: (..., B), bool.
    """
    M, B = offset.shape[0], offset.shape[-1]
    extra = max(a.dim(), b.dim()) - 2  # the segments' own axes between (x, y) and the worlds
    one = [1] * extra
    n = _normals(offset).reshape(2, 1, SIDES, *one, 1)
    c = centre.reshape(2, M, 1, *one, B)
    o = offset.reshape(M, SIDES, *one, B) if offset.dim() == 3 else offset  # per segment: (M, 8, ..., B)
    a, b = a[:, None, None], b[:, None, None]  # (2, 1, 1, ..., B)
    num = o - (n * (a - c)).sum(0)  # >= 0 where a is inside plane k
    den = (n * (b - a)).sum(0)  # < 0 where the segment runs into the octagon across plane k
    den = torch.where(den.abs() < 1e-9, torch.full_like(den, -1e-9), den)  # parallel: in or out by num's sign
    t = num / den
    enter = torch.where(den < 0, t, -FAR).amax(dim=1).clamp_min(0.0)  # (M, ..., B)
    leave = torch.where(den > 0, t, FAR).amin(dim=1).clamp_max(1.0)
    return ((enter < leave) & (o[:, 0] > 0)).any(dim=0)


def vertices(centre: Tensor, offset: Tensor) -> Tensor:
    """The graph's nodes: each octagon's 8 vertices, pushed out by 2 EPS.

    Args:
        centre: (2, M, B); offset: (M, 8, B).

    Returns:
        Shape: (2, 8 M, B), octagon m's vertices at 8 m .. 8 m + 7.
    """
    M, B = offset.shape[0], offset.shape[-1]
    n = _normals(offset)  # (2, 8)
    o = offset + 2 * EPS
    # vertex k is where planes k and k + 1 meet: solve [n_k; n_k+1] x = [o_k; o_k+1]
    n2 = n.roll(-1, dims=1)
    o2 = o.roll(-1, dims=1)
    det = n[0] * n2[1] - n[1] * n2[0]  # (8,), sin 45 deg
    x = (o * n2[1][None, :, None] - o2 * n[1][None, :, None]) / det[None, :, None]  # (M, 8, B)
    y = (o2 * n[0][None, :, None] - o * n2[0][None, :, None]) / det[None, :, None]
    return (torch.stack([x, y]) + centre[:, :, None]).reshape(2, SIDES * M, B)


def _edges(centre: Tensor, offset: Tensor, node: Tensor, arena_half: float, clearance: float) -> tuple[Tensor, Tensor]:
    """Which vertices are usable (in an active slot, inside the arena's free area and outside
    every other octagon), and the graph's edge lengths (FAR where two vertices do not see each
    other or one is unusable). Shapes: (N, B) and (N, N, B)."""
    slot_ok = (offset[:, 0] > 0).repeat_interleave(SIDES, dim=0)  # (N, B)
    inside_arena = (node.abs() <= arena_half - clearance).all(dim=0)
    inside_other = blocked(node, node, centre, offset)  # a zero-length segment: the point itself
    ok = slot_ok & inside_arena & ~inside_other
    pair_ok = ok[:, None] & ok[None] & ~blocked(node[:, :, None], node[:, None], centre, offset)  # (N, N, B)
    edge = torch.where(pair_ok, _norm(node[:, :, None] - node[:, None]), FAR)
    return ok, edge


def vertex_distances(centre: Tensor, offset: Tensor, node: Tensor, goal: Tensor, arena_half: float,
                     clearance: float) -> Tensor:
    """Each vertex's shortest-path distance to the goal; FAR where there is none (an unused
    slot, a vertex outside the arena's free area or inside another octagon).

    Args:
        centre: (2, M, B); offset: (M, 8, B); node: (2, N, B) with N = 8 M; goal: (2, B).

    Returns:
        Shape: (N, B).
    """
    N = node.shape[1]
    ok, edge = _edges(centre, offset, node, arena_half, clearance)
    to_goal = torch.where(ok & ~blocked(node, goal[:, None], centre, offset),
                          _norm(node - goal[:, None]), FAR)
    dist = to_goal
    for _ in range(max(N - 1, 0)):  # Bellman-Ford; a fixed count of rounds
        dist = torch.minimum(dist, (edge + dist[None]).amin(dim=1))
    return dist.clamp_max(FAR)


def vertex_pair_distances(centre: Tensor, offset: Tensor, node: Tensor, arena_half: float,
                          clearance: float) -> Tensor:
    """Shortest-path distances between every two vertices (Floyd-Warshall over the visibility
    graph); 0 from a vertex to itself, FAR where there is no path or a vertex is unusable.

    Args:
        centre: (2, M, B); offset: (M, 8, B); node: (2, N, B).

    Returns:
        Shape: (N, N, B).
    """
    N = node.shape[1]
    ok, dist = _edges(centre, offset, node, arena_half, clearance)
    eye = torch.eye(N, dtype=torch.bool, device=node.device)[..., None]
    dist = torch.where(eye & ok[None], 0.0, dist)
    for k in range(N):  # a fixed count of rounds
        dist = torch.minimum(dist, dist[:, k:k + 1] + dist[k:k + 1])
    return dist.clamp_max(FAR)


def _seen_from(p: Tensor, centre: Tensor, offset: Tensor) -> Tensor:
    """The octagons as seen from points p (2, ..., B): the solver can press a centre a little
    into an octagon, and seen from there that octagon shrinks until p is on its boundary, so
    a route leaves from where p is. Shape: (M, 8, ..., B), for `blocked`."""
    M, B = offset.shape[0], offset.shape[-1]
    one = [1] * (p.dim() - 2)
    n = _normals(offset).reshape(2, 1, SIDES, *one, 1)
    o = offset.reshape(M, SIDES, *one, B)
    depth = (o - (n * (p[:, None, None] - centre.reshape(2, M, 1, *one, B))).sum(0)).amin(dim=1)  # (M, ..., B)
    inside = (depth > 0) & (o[:, 0] > 0)
    return o - torch.where(inside, depth + 2 * EPS, 0.0)[:, None]


def _routes(p: Tensor, goal: Tensor, centre: Tensor, offset: Tensor, node: Tensor,
            node_dist: Tensor) -> tuple[Tensor, Tensor]:
    """The two kinds of route from p: straight to the goal (FAR where an octagon is in the
    way) and via each vertex (FAR where p cannot see it). Shapes: (B,) and (N, B)."""
    straight = _norm(p - goal)
    offset = _seen_from(p, centre, offset)  # (M, 8, B)
    direct = torch.where(blocked(p, goal, centre, offset), FAR, straight)
    via = _norm(p[:, None] - node) + node_dist  # (N, B)
    via = torch.where(blocked(p[:, None], node, centre, offset), FAR, via)
    return direct, via


def distance(p: Tensor, goal: Tensor, centre: Tensor, offset: Tensor, node: Tensor, node_dist: Tensor) -> Tensor:
    """Path distance from p to the goal; the straight distance where no path is found (walled
    in, which a level never is).

    Args:
        p, goal: Shape: (2, B).
        centre: (2, M, B); offset: (M, 8, B); node: (2, N, B); node_dist: (N, B).

    Returns:
        Shape: (B,).
    """
    straight = _norm(p - goal)
    if node.shape[1] == 0:  # a world without barrier slots (a static shape, not data)
        return straight
    direct, via = _routes(p, goal, centre, offset, node, node_dist)
    best = torch.minimum(direct, via.amin(dim=0))
    return torch.where(best >= FAR, straight, best)


def waypoint(p: Tensor, goal: Tensor, centre: Tensor, offset: Tensor, node: Tensor, node_dist: Tensor) -> Tensor:
    """Where the shortest path from p heads first: the goal where p sees it past every
    octagon, else the vertex of the shortest route via a visible vertex (the goal where no
    path is found). For the detour policy of `eval.policies`.

    Args: as `distance`.

    Returns:
        Shape: (2, B).
    """
    if node.shape[1] == 0:
        return goal
    direct, via = _routes(p, goal, centre, offset, node, node_dist)
    best, k = via.min(dim=0)  # (B,)
    first = node.gather(1, k[None, None].expand(2, 1, -1))[:, 0]  # (2, B)
    take_vertex = (best < direct) & (best < FAR)
    return torch.where(take_vertex, first, goal)


def first_hop(p: Tensor, target: Tensor, centre: Tensor, offset: Tensor, node: Tensor, pair_dist: Tensor) -> Tensor:
    """Where the shortest route from each point to its own target heads first: the target
    where p sees it past every octagon, else the first vertex of the shortest route through
    the graph; the target where no route is found. For the detour policy's ants.

    Args:
        p, target: Shape: (2, A, B).
        centre: (2, M, B); offset: (M, 8, B); node: (2, N, B); pair_dist: (N, N, B) from
            `vertex_pair_distances`.

    Returns:
        Shape: (2, A, B).
    """
    if node.shape[1] == 0:
        return target
    seen = _seen_from(p, centre, offset)  # (M, 8, A, B)
    direct = torch.where(blocked(p, target, centre, seen), FAR, _norm(p - target))  # (A, B)
    # last leg, vertex j -> target (the target may sit pressed into an octagon too)
    at_target = _seen_from(target, centre, offset)[:, :, :, None]  # (M, 8, A, 1, B)
    last = torch.where(blocked(node[:, None], target[:, :, None], centre, at_target), FAR,
                       _norm(node[:, None] - target[:, :, None]))  # (A, N, B)
    rest = (pair_dist[None] + last[:, None]).amin(dim=2)  # (A, N, B): vertex i -> ... -> target
    first = torch.where(blocked(p[:, :, None], node[:, None], centre, seen[:, :, :, None]), FAR,
                        _norm(p[:, :, None] - node[:, None]))  # (A, N, B)
    best, k = (first + rest).min(dim=1)  # (A, B)
    hop = node.gather(1, k[None].expand(2, -1, -1))  # (2, A, B)
    return torch.where((best < direct) & (best < FAR), hop, target)
