"""Top-down 2-D rigid-body physics: a batched position-based solver with Coulomb friction.

Each env step runs `cfg.substeps` substeps of length h. A substep integrates the ants'
drive forces, moves every body, then pushes overlapping bodies apart (Jacobi: all contacts
of an iteration are found from the same positions and their corrections summed), applies
ground friction to the substep's displacement, derives velocities from displacements as
position-based dynamics does (so resolved contacts are perfectly inelastic), and finally
applies Coulomb friction between touching bodies as velocity impulses bounded by
mu x the normal impulse (from the relative velocity the bodies entered the contact with).

Contacts, each with a penetration depth d, a normal n pushing body i out of body j, and
the contact point as offsets r_i, r_j from the two centres:
  ant-ant      discs                           (A, A, B)
  ant-polygon  disc against a convex polygon   (A, K, B)
  poly-poly    each vertex of i inside j       (2, P, V, B): P pairs, both ways
  poly-border  each vertex beyond a wall       (2, 1 + N, V, B): x and y walls, dynamic bodies
  ant-border   a clamp of the centre to the arena.
Polygon pairs go through a broad phase, once per env step: of the candidate pairs (at least
one body dynamic), the `cfg.contact_pairs` whose axis-aligned bounding boxes are nearest
(deepest overlap first) are tested in every substep, by per-world gathers, and their
corrections go back to the bodies through equality masks. Where every polygon is a box (the
default), the contact tests work in each box's frame from its centre, rotation and half
extents (fewer numbers to gather than world-frame vertices and planes); the general path
serves any convex polygons, and tests check that the two agree.
The vertex contacts of one pair of bodies share the pair's correction (they are averaged),
so a box lying flat on another is not pushed out twice; contacts of different pairs add.
Ants are discs whose normals pass through their centre: contacts never turn an ant.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch
from torch import Tensor

from sim import geometry
from sim.config import SimConfig
from sim.consts import constant
from sim.state import State

_EPS = 1e-9
# Jacobi iterations per substep: 1 keeps any overlap with a static body under 0.02 in the
# soak tests (2: under 0.015) at half the cost.
SOLVER_ITERATIONS = 1


class Contact(NamedTuple):
    """Contacts of one kind, all fields broadcastable to one shape (the kind's shape above)."""

    lam: Tensor  # position impulse, mass x length; 0 where not touching
    nx: Tensor  # normal, from j to i
    ny: Tensor
    rix: Tensor  # contact point minus centre of i
    riy: Tensor
    rjx: Tensor  # contact point minus centre of j
    rjy: Tensor
    wi: Tensor  # inverse masses and inverse inertias
    ii: Tensor
    wj: Tensor
    ij: Tensor
    weight: Tensor  # 1 / contacts of this pair of bodies
    depth: Tensor  # penetration where touching, else 0 (diagnostics and tests)


def _contact(d, nx, ny, rix, riy, rjx, rjy, wi, ii, wj, ij, weight, mask) -> Contact:
    """The impulse that removes depth d at the contact, shared by mass (Jacobi)."""
    cri = rix * ny - riy * nx  # r_i x n
    crj = rjx * ny - rjy * nx
    w = wi + ii * cri * cri + wj + ij * crj * crj  # generalised inverse mass along n
    touching = mask & (d > 0) & (w > 0)
    lam = torch.where(touching, d * weight / w.clamp_min(_EPS), 0.0)
    depth = torch.where(mask & (d > 0), d, 0.0)
    return Contact(lam, nx, ny, rix, riy, rjx, rjy, wi, ii, wj, ij, weight, depth)


def _position_deltas(c: Contact):
    """Translation and rotation corrections of side i and side j (not yet summed)."""
    pi = c.lam * c.wi
    pj = c.lam * c.wj
    ti = c.lam * c.ii * (c.rix * c.ny - c.riy * c.nx)
    tj = c.lam * c.ij * (c.rjx * c.ny - c.rjy * c.nx)
    return (pi * c.nx, pi * c.ny, ti), (-pj * c.nx, -pj * c.ny, -tj)


def _friction_deltas(c: Contact, vi, oi, vj, oj, mu: float, h: float):
    """Velocity changes of sides i and j from Coulomb friction at the contacts.

    The tangential impulse stops the sliding at the contact point, but never exceeds
    mu times the normal impulse lam / h of the same contact.
    """
    ux = (vi[0] - oi * c.riy) - (vj[0] - oj * c.rjy)  # velocity of i's point relative to j's
    uy = (vi[1] + oi * c.rix) - (vj[1] + oj * c.rjx)
    un = ux * c.nx + uy * c.ny
    tx, ty = ux - un * c.nx, uy - un * c.ny
    slide = torch.sqrt(tx * tx + ty * ty)
    tx, ty = tx / slide.clamp_min(_EPS), ty / slide.clamp_min(_EPS)
    cti = c.rix * ty - c.riy * tx
    ctj = c.rjx * ty - c.rjy * tx
    wt = c.wi + c.ii * cti * cti + c.wj + c.ij * ctj * ctj
    p = torch.minimum(c.weight * slide / wt.clamp_min(_EPS), mu * c.lam / h)
    p = torch.where(c.lam > 0, p, 0.0)
    return (-p * c.wi * tx, -p * c.wi * ty, -p * c.ii * cti), (p * c.wj * tx, p * c.wj * ty, p * c.ij * ctj)


class Geometry(NamedTuple):
    """World-frame polygon geometry at the current positions."""

    verts: Tensor  # (2, K, V, B)
    normal: Tensor  # (2, K, V, B)
    offset: Tensor  # (K, V, B)


def polygon_geometry(st: State) -> Geometry:
    lv = st.level
    c, s = st.poly_rot
    verts = geometry.to_world(lv.poly_local, st.poly_pos, c, s)
    normal, offset = geometry.world_planes(lv.poly_normal, lv.poly_offset, st.poly_pos, c, s)
    return Geometry(verts, normal, offset)


class Contacts(NamedTuple):
    """All contacts at one set of positions (shapes as in the module docstring)."""

    ant_ant: Contact
    ant_poly: Contact
    poly_poly: Contact | None  # (2, P, V, B); None when the world has no candidate pair
    poly_border: Contact  # (2, 1 + N, V, B): x and y walls, dynamic bodies only
    pair_i: Tensor | None  # (2, P, B) int64, polygon slot of side i of each poly_poly contact;
    # side j's slots are pair_i.flip(0) (direction 1 swaps the pair's roles)

    def by_kind(self) -> dict[str, Contact]:
        """The contact kinds present, by name."""
        return {k: c for k, c in zip(self._fields[:4], self[:4]) if c is not None}


class Pairs(NamedTuple):
    """The polygon pairs the broad phase gives to the contact test (`select_pairs`)."""

    slots: Tensor  # (2, P, B) int64: slots i and j of each pair
    live: Tensor  # (P, B) bool: both slots exist in this world's level
    fixed: Tensor  # (4, 2, P, B): half extents x, y (box vertex 2; the box path's), inverse mass
    # and inverse inertia of side i of each direction: fields no substep changes, gathered once


def find_contacts(cfg: SimConfig, st: State, g: Geometry, pairs: Pairs | None = None) -> Contacts:
    """All contacts at the current positions, by kind (see the module docstring).

    Args:
        pairs: the polygon pairs to test; None: `select_pairs` at these positions.
    """
    pp, pair_i = _poly_poly(cfg, st, g, select_pairs(cfg, st, g) if pairs is None else pairs)
    return Contacts(_ant_ant(cfg, st), _ant_poly(cfg, st, g), pp, _poly_border(cfg, st, g), pair_i)


def _ant_ant(cfg: SimConfig, st: State) -> Contact:
    A = st.ant_active.shape[0]
    px, py = st.ant_pos
    dx = px[:, None] - px[None]  # (A, A, B), i minus j
    dy = py[:, None] - py[None]
    dist = torch.sqrt(dx * dx + dy * dy)
    nx, ny = dx / dist.clamp_min(_EPS), dy / dist.clamp_min(_EPS)
    act = st.ant_active
    eye = torch.eye(A, dtype=torch.bool, device=px.device)[..., None]
    mask = act[:, None] & act[None] & ~eye
    w = 1.0 / cfg.ant_mass
    zero = torch.zeros((), device=px.device)
    return _contact(2 * cfg.ant_radius - dist, nx, ny, zero, zero, zero, zero, w, zero, w, zero, 1.0, mask)


def _unit(x: Tensor, y: Tensor) -> tuple[Tensor, Tensor]:
    n = torch.sqrt(x * x + y * y).clamp_min(_EPS)
    return x / n, y / n


# Nearest-feature searches below loop over a polygon slot's V vertices (a fixed, small count)
# and keep the best so far with `where`: pointwise work the compiler fuses. An argmin + gather
# blew inductor's compile time up, and a reduction over the short V axis ran 3x slower.


def _ant_poly(cfg: SimConfig, st: State, g: Geometry, boxes: bool | None = None) -> Contact:
    """Disc-polygon contacts (A, K, B): the ant's centre against the polygon's nearest
    feature. Args: boxes as `_poly_poly` (the box path works in each box's frame)."""
    lv = st.level
    px, py = st.ant_pos[0][:, None], st.ant_pos[1][:, None]  # (A, 1, B)
    cx, cy = st.poly_pos[0][None], st.poly_pos[1][None]  # (1, K, B)
    if boxes_only(cfg) if boxes is None else boxes:
        nx, ny, s, qx, qy = _disc_box(st, px, py, cx, cy)
    else:
        nx, ny, s, qx, qy = _disc_polygon(g, px, py)
    mask = st.ant_active[:, None] & lv.poly_active[None]
    zero = torch.zeros((), device=px.device)
    return _contact(cfg.ant_radius - s, nx, ny, zero, zero, qx - cx, qy - cy, 1.0 / cfg.ant_mass, zero,
                    lv.poly_inv_mass[None], lv.poly_inv_inertia[None], 1.0, mask)


def _disc_box(st: State, px: Tensor, py: Tensor, cx: Tensor, cy: Tensor):
    """`_disc_polygon` for boxes, in each box's frame: the nearest point is the centre clamped
    to the box; inside, the face nearest the centre (ties: the first in box_vertices' order of
    edges, facing -y, +x, +y, -x of the body, as the general search)."""
    c, s = st.poly_rot[0][None], st.poly_rot[1][None]  # (1, K, B)
    hx, hy = st.level.poly_local[0, :, 2][None], st.level.poly_local[1, :, 2][None]  # (+w, +h) at vertex 2
    dx, dy = px - cx, py - cy  # (A, K, B)
    lx, ly = c * dx + s * dy, c * dy - s * dx  # the centre in the box's frame
    ox, oy = lx - lx.clamp(-hx, hx), ly - ly.clamp(-hy, hy)  # from the nearest point, box frame
    dist = torch.sqrt(ox * ox + oy * oy)
    ux, uy = _unit(ox, oy)
    face = [(-ly - hy, s, -c), (lx - hx, c, s), (ly - hy, -s, c), (-lx - hx, -c, -s)]  # (separation, normal)
    smax, fx, fy = face[0][0], face[0][1].expand_as(lx), face[0][2].expand_as(lx)
    for sep, n_x, n_y in face[1:]:
        outer = sep > smax
        smax, fx, fy = torch.maximum(sep, smax), torch.where(outer, n_x, fx), torch.where(outer, n_y, fy)
    inside = smax < 0
    nx = torch.where(inside, fx, c * ux - s * uy)
    ny = torch.where(inside, fy, s * ux + c * uy)
    sd = torch.where(inside, smax, dist)  # signed distance centre -> box
    return nx, ny, sd, px - sd * nx, py - sd * ny


def _disc_polygon(g: Geometry, px: Tensor, py: Tensor):
    """The nearest feature of every polygon to every ant's centre (A, 1, B).

    Returns:
        normal (nx, ny) from the polygon to the centre, the signed distance of the centre
        (< 0 inside), and the contact point on the polygon's surface; (A, K, B) each.
    """
    ax, ay = g.verts[0][None], g.verts[1][None]  # (1, K, V, B)
    nwx, nwy = g.normal[0][None], g.normal[1][None]
    V = ax.shape[2]
    best = qx = qy = smax = fx = fy = None
    for v in range(V):
        w = (v + 1) % V
        ex, ey = ax[:, :, w] - ax[:, :, v], ay[:, :, w] - ay[:, :, v]  # edge v -> v+1, (1, K, B)
        t = ((px - ax[:, :, v]) * ex + (py - ay[:, :, v]) * ey) / (ex * ex + ey * ey).clamp_min(_EPS)
        t = t.clamp(0.0, 1.0)  # (A, K, B), closest point of the edge segment
        cx, cy = ax[:, :, v] + t * ex, ay[:, :, v] + t * ey
        d2 = (px - cx) ** 2 + (py - cy) ** 2
        sep = nwx[:, :, v] * px + nwy[:, :, v] * py - g.offset[None, :, v]  # signed distance to the edge line
        if v == 0:
            best, qx, qy, smax, fx, fy = d2, cx, cy, sep, nwx[:, :, v].expand_as(sep), nwy[:, :, v].expand_as(sep)
            continue
        closer, outer = d2 < best, sep > smax
        best, qx, qy = torch.where(closer, d2, best), torch.where(closer, cx, qx), torch.where(closer, cy, qy)
        fx, fy = torch.where(outer, nwx[:, :, v], fx), torch.where(outer, nwy[:, :, v], fy)
        smax = torch.maximum(sep, smax)
    inside = smax < 0  # (A, K, B)
    dist = torch.sqrt(best)
    ox, oy = _unit(px - qx, py - qy)
    nx = torch.where(inside, fx, ox)
    ny = torch.where(inside, fy, oy)
    s = torch.where(inside, smax, dist)  # signed distance centre -> polygon
    qx = torch.where(inside, px - s * nx, qx)  # contact point on the polygon's surface
    qy = torch.where(inside, py - s * ny, qy)
    return nx, ny, s, qx, qy


def candidate_pairs(cfg: SimConfig) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """Polygon slot pairs (i < j) that can touch: i dynamic (MacGuffin or cube), j any later
    slot. Barriers are static and never touch each other, so no pair of two is a candidate."""
    K, dyn = cfg.num_polygons, 1 + cfg.num_cubes
    pairs = [(i, j) for i in range(dyn) for j in range(i + 1, K)]
    return tuple(i for i, _ in pairs), tuple(j for _, j in pairs)


def take(x: Tensor, slot: Tensor, axis: int, selects: bool | None = None) -> Tensor:
    """Per-world gather along x's polygon axis: x[..., slot[s, b], ..., b].

    Compiled, a chain of `where`s over the K slots: inductor's gather of a per-world index
    loads lane by lane on a CPU, the selects are plain vector code. Eager, one torch.gather
    (one op instead of K). Both give the same values (tests/test_physics.py).

    Args:
        x: (..., K, [V,] B), the polygon axis at `axis`.
        slot: polygon slots. Shape: (S..., B), int64.
        selects: force the `where` chain (True) or the gather (False); None: by compilation.

    Returns:
        x's shape with the polygon axis replaced by S...
    """
    pre, rest, B = x.shape[:axis], x.shape[axis + 1:-1], x.shape[-1]
    S = slot.shape[:-1]
    if not (torch.compiler.is_compiling() if selects is None else selects):  # a fact of the trace
        q = slot.reshape(-1, *([1] * len(rest)), B).expand(*pre, slot[..., 0].numel(), *rest, B)
        return torch.gather(x, axis, q).unflatten(axis, S)
    m = slot.reshape(*S, *([1] * len(rest)), B)
    at = lambda k: x.select(axis, k).reshape(*pre, *([1] * len(S)), *rest, B)  # noqa: E731
    out = at(0)
    for k in range(1, x.shape[axis]):
        out = torch.where(m == k, at(k), out)
    return out.expand(*pre, *S, *rest, B)


def pair_separation(cfg: SimConfig, st: State, g: Geometry) -> tuple[Tensor, Tensor, Tensor]:
    """Signed separation of the bounding boxes of every candidate pair: > 0 apart, <= 0
    overlapping (more negative: deeper), inf where a slot is empty.

    Returns:
        sep (C, B), and the pairs' slots i and j, (C,) each.
    """
    I0, J0 = candidate_pairs(cfg)
    dev = g.verts.device
    cx, cy, hx, hy = bounding_boxes(g)
    it, jt = constant(I0, dev), constant(J0, dev)
    sep = torch.maximum((cx[it] - cx[jt]).abs() - hx[it] - hx[jt], (cy[it] - cy[jt]).abs() - hy[it] - hy[jt])
    return torch.where(st.level.poly_active[it] & st.level.poly_active[jt], sep, math.inf), it, jt


def bounding_boxes(g: Geometry) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """Each polygon's axis-aligned bounding box: centre x, y and half extents x, y, (K, B)
    each. Barriers are axis-aligned, so theirs are exact."""
    vx, vy = g.verts  # (K, V, B)
    lox, hix, loy, hiy = vx[:, 0], vx[:, 0], vy[:, 0], vy[:, 0]
    for v in range(1, vx.shape[1]):
        lox, hix = torch.minimum(lox, vx[:, v]), torch.maximum(hix, vx[:, v])
        loy, hiy = torch.minimum(loy, vy[:, v]), torch.maximum(hiy, vy[:, v])
    return (lox + hix) / 2, (loy + hiy) / 2, (hix - lox) / 2, (hiy - loy) / 2


def boxes_only(cfg: SimConfig) -> bool:
    """Whether every polygon slot is a box (4 vertices, opposite edges parallel): the default."""
    return cfg.num_vertices == 4 and cfg.cube_sides == 4


def _box_sides(st: State, a: Tensor, fixed: Tensor):
    """The selected pairs' bodies as boxes, by per-world gathers of 4 numbers per body
    (centre, rotation; half extents and masses come gathered in `fixed`, Pairs.fixed) instead
    of the 28 of a polygon's world-frame vertices, planes and vertex weights.

    Returns:
        corners: world-frame vertices (2, 2, P, V, B) of each direction's side i, in
        `geometry.box_vertices`' order; inside: f(qx, qy, e) -> how far points are inside
        edge e's plane of each direction's side j, with that plane's normal; centres
        (2, 2, P, 1, B); wi, ii (2, P, 1, B) of side i.
    """
    px, py, c, s = take(torch.stack([*st.poly_pos, *st.poly_rot]), a, 1)  # (2, P, B) each, side i of each direction
    hx, hy, wi, ii = fixed
    sx = constant((-1.0, 1.0, 1.0, -1.0), px.device)[:, None]  # (V, 1) corner signs
    sy = constant((-1.0, -1.0, 1.0, 1.0), px.device)[:, None]
    ux, uy = (hx * c)[:, :, None], (hx * s)[:, :, None]  # half extents along the body axes
    wx, wy = (-hy * s)[:, :, None], (hy * c)[:, :, None]
    corners = torch.stack([px[:, :, None] + sx * ux + sy * wx, py[:, :, None] + sx * uy + sy * wy])
    # Side j of a direction is side i of the other: its fields are the flipped ones.
    pxj, pyj, cj, sj, hxj, hyj = (x.flip(0)[:, :, None] for x in (px, py, c, s, hx, hy))
    # Edge e's outward normal and how far a point is inside it, from its coordinates in j's frame:
    # edges of box_vertices' order face -y, +x, +y, -x of the body.
    normals = ((sj, -cj), (cj, sj), (-sj, cj), (-cj, -sj))

    def inside(qx: Tensor, qy: Tensor, e: int):
        dx, dy = qx - pxj, qy - pyj
        lx, ly = cj * dx + sj * dy, cj * dy - sj * dx
        depth = (hyj + ly, hxj - lx, hyj - ly, hxj + lx)[e]
        return depth, normals[e][0], normals[e][1]

    centres = torch.stack([px, py])[..., None, :]  # (2, 2, P, 1, B)
    return corners, inside, centres, wi[:, :, None], ii[:, :, None]


def _polygon_sides(st: State, g: Geometry, a: Tensor, fixed: Tensor):
    """`_box_sides` for any convex polygons: world-frame vertices and planes by per-world
    gathers (the masses from `fixed`, Pairs.fixed); also returns which vertices of side i are
    real (not padding), (2, P, V, B)."""
    lv = st.level
    b = a.flip(0)  # side j
    corners = take(g.verts, a, 1)  # (2, 2, P, V, B): the vertices of side i
    nwx, nwy = take(g.normal, b, 1)  # the edge planes of side j
    off = take(g.offset, b, 0)

    def inside(qx: Tensor, qy: Tensor, e: int):
        n_x, n_y = nwx[:, :, e, None], nwy[:, :, e, None]  # (2, P, 1, B)
        return off[:, :, e, None] - (n_x * qx + n_y * qy), n_x, n_y

    centres = take(st.poly_pos, a, 1)[..., None, :]  # (2, 2, P, 1, B)
    wi, ii = fixed[2][:, :, None], fixed[3][:, :, None]  # (2, P, 1, B)
    return corners, inside, centres, wi, ii, take(lv.poly_vertex_weight, a, 0) > 0


def select_pairs(cfg: SimConfig, st: State, g: Geometry) -> Pairs | None:
    """The broad phase: the `cfg.contact_pairs` candidate pairs whose bounding boxes are
    nearest (most overlapping first), or None where the config has no candidate pair.

    It runs once per env step, at the step's start, and its pairs serve every substep: the
    step is exact while every pair that touches during the step ranks among the nearest at
    its start (a pair whose boxes do not overlap cannot touch; bodies move a fraction of a
    unit per step).
    """
    I0, _ = candidate_pairs(cfg)
    if not I0:  # a static fact of the config, not of the data
        return None
    P = min(cfg.contact_pairs, len(I0))
    sep, it, jt = pair_separation(cfg, st, g)
    near, sel = torch.topk(sep, P, dim=0, largest=False, sorted=False)  # (P, B)
    slots = torch.stack([it[sel], jt[sel]])
    lv = st.level
    fixed = torch.stack([*lv.poly_local[:, :, 2], lv.poly_inv_mass, lv.poly_inv_inertia])  # (4, K, B)
    return Pairs(slots, near < math.inf, take(fixed, slots, 1))


def _poly_poly(cfg: SimConfig, st: State, g: Geometry, pairs: Pairs | None, boxes: bool | None = None):
    """Vertex-in-polygon contacts of the broad phase's pairs (`select_pairs`).

    Each pair (i, j) is tested both ways, vertices of i inside j (direction 0) and of j
    inside i (direction 1), so contact fields are (2, P, V, B) and side i of direction 1 is
    body j. Returns (contact, slots of side i (2, P, B)), or two Nones without pairs.

    Args:
        boxes: take the box path (`_box_sides`, True) or the general one (False); None: the
            box path where every slot is a box. Both give the same contacts up to rounding.
    """
    if pairs is None:
        return None, None
    a = pairs.slots  # (2, P, B): side i of each direction; side j is a.flip(0)
    mask = pairs.live[None, :, None]  # (1, P, 1, B); a vertex inside j means the boxes overlap
    if boxes_only(cfg) if boxes is None else boxes:
        (qx, qy), inside, ci, wi, ii = _box_sides(st, a, pairs.fixed)
    else:
        (qx, qy), inside, ci, wi, ii, real = _polygon_sides(st, g, a, pairs.fixed)
        mask = mask & real
    depth = nx = ny = None
    for e in range(qx.shape[2]):  # edge e of side j
        d, n_x, n_y = inside(qx, qy, e)  # (2, P, V, B), > 0 inside the plane
        if e == 0:
            depth, nx, ny = d, n_x.expand_as(d), n_y.expand_as(d)
            continue
        shallower = d < depth
        depth = torch.where(shallower, d, depth)  # how far vertex v of side i is inside side j
        nx, ny = torch.where(shallower, n_x, nx), torch.where(shallower, n_y, ny)
    mask = mask.expand_as(depth)
    touch = (mask & (depth > 0)).float().sum(dim=(0, 2), keepdim=True)  # (1, P, 1, B)
    weight = 1.0 / touch.clamp_min(1.0)  # both directions share a pair
    cj = ci.flip(1)
    contact = _contact(depth, nx, ny, qx - ci[0], qy - ci[1], qx - cj[0], qy - cj[1],
                       wi, ii, wi.flip(0), ii.flip(0), weight, mask)
    return contact, a


def _poly_border(cfg: SimConfig, st: State, g: Geometry) -> Contact:
    """Vertices of the dynamic bodies (slots 0..N) beyond a wall, one contact per axis: a body
    is far smaller than the arena, so it never reaches both walls of one axis (barriers are
    static and never need the walls)."""
    lv = st.level
    D = 1 + cfg.num_cubes
    v = g.verts[:, :D]  # (2, D, V, B)
    depth = v.abs() - cfg.arena_half  # (2, D, V, B): beyond the x walls, beyond the y walls
    toward = -torch.sign(v)  # the normal points back into the arena
    zero = torch.zeros((), device=v.device)
    nx, ny = torch.stack([toward[0], zero.expand_as(toward[0])]), torch.stack([zero.expand_as(toward[1]), toward[1]])
    mask = lv.poly_active[None, :D, None] & (lv.poly_vertex_weight[None, :D] > 0)
    touch = (mask & (depth > 0)).float().sum(dim=2, keepdim=True)  # (2, D, 1, B)
    cx, cy = st.poly_pos[0][:D, None], st.poly_pos[1][:D, None]
    return _contact(depth, nx, ny, v[0] - cx, v[1] - cy, zero, zero, lv.poly_inv_mass[:D, None],
                    lv.poly_inv_inertia[:D, None], zero, zero, 1.0 / touch.clamp_min(1.0), mask)


def _scatter_pairs(si: Tensor, sj: Tensor, pair_i: Tensor, K: int, D: int) -> Tensor:
    """Per-body sums of the polygon pairs' corrections: side i (si) and side j (sj), each
    (2, P, V, B), onto the bodies of pair_i (2, P, B) -> (K, B).

    Body pair_i[0] is side i of direction 0 and side j of direction 1, body pair_i[1] the
    other way round, so the two directions add before the bodies are looked up. Only the
    D dynamic slots can move (a static body's inverse mass and inertia are 0, so are its
    corrections). Equality masks and a sum rather than scatter_add: pointwise work the
    compiler fuses.
    """
    si, sj = si.sum(dim=2), sj.sum(dim=2)  # (2, P, B)
    first, second = si[0] + sj[1], sj[0] + si[1]  # (P, B), onto pair_i[0] and pair_i[1]
    k = torch.arange(D, device=si.device)[:, None, None]
    out = torch.where(pair_i[0][None] == k, first[None], 0.0).sum(1) + torch.where(pair_i[1][None] == k, second[None], 0.0).sum(1)
    return out if D == K else torch.cat([out, out.new_zeros(K - D, out.shape[-1])])


class Deltas(NamedTuple):
    ant_x: Tensor  # (A, B)
    ant_y: Tensor
    poly_x: Tensor  # (K, B)
    poly_y: Tensor
    poly_t: Tensor


def sum_deltas(cs: Contacts, sides: dict[str, tuple]) -> Deltas:
    """Per-body sums of per-contact corrections.

    Args:
        sides: by contact kind, ((x, y, turn) of side i, (x, y, turn) of side j), each
            shaped as that kind's contacts.
    """
    (aax, aay, _), _ = sides["ant_ant"]  # side j of ant-ant is the (j, i) entry's side i
    (apx, apy, _), (pax, pay, pat) = sides["ant_poly"]
    (pbx, pby, pbt), _ = sides["poly_border"]
    K, D = cs.ant_poly.lam.shape[1], cs.poly_border.lam.shape[1]

    def border(x: Tensor) -> Tensor:  # (2, D, V, B) -> (K, B): barrier slots never touch a wall
        x = x.sum((0, 2))
        return x if D == K else torch.cat([x, x.new_zeros(K - D, x.shape[-1])])

    poly = [pa.sum(0) + border(pb) for pa, pb in ((pax, pbx), (pay, pby), (pat, pbt))]
    if cs.poly_poly is not None:
        si, sj = sides["poly_poly"]
        poly = [p + _scatter_pairs(a, b, cs.pair_i, K, D) for p, a, b in zip(poly, si, sj)]
    return Deltas(aax.sum(1) + apx.sum(1), aay.sum(1) + apy.sum(1), *poly)


def substep(cfg: SimConfig, st: State, force: Tensor, torque: Tensor, iterations: int = SOLVER_ITERATIONS,
            pairs: Pairs | None = None) -> State:
    """One physics substep.

    Args:
        force: drive force on each ant, world frame. Shape: (2, A, B).
        torque: drive torque on each ant. Shape: (A, B).
        pairs: the env step's broad phase (`select_pairs`, None where the config has no
            candidate polygon pair); a config with candidates and no pairs given chooses
            them at each Jacobi iteration's positions (as `find_contacts`).
    """
    h = cfg.dt / cfg.substeps
    lv = st.level
    act = st.ant_active.float()
    dyn = lv.poly_inv_mass > 0
    ant_inertia = 0.5 * cfg.ant_mass * cfg.ant_radius**2
    ant_v = st.ant_vel + h * act * force / cfg.ant_mass
    v_in = ant_v  # (2, A, B) the ants' velocities entering this substep's contacts
    ant_w = st.ant_angvel + h * act * torque / ant_inertia
    x0, px0, rot0 = st.ant_pos, st.poly_pos, st.poly_rot
    ant_pos = x0 + h * ant_v
    ant_turn = h * ant_w  # (A, B) rotation this substep, radians
    poly_pos = px0 + h * st.poly_vel
    poly_turn = h * st.poly_angvel  # (K, B)
    L = cfg.arena_half - cfg.ant_radius

    cs = None
    for _ in range(iterations):  # a fixed count of Jacobi iterations
        cur = st.replace(ant_pos=ant_pos, poly_pos=poly_pos, poly_rot=geometry.rotate(rot0, poly_turn))
        cs = find_contacts(cfg, cur, polygon_geometry(cur), pairs)
        d = sum_deltas(cs, {k: _position_deltas(c) for k, c in cs.by_kind().items()})
        ant_pos = (ant_pos + torch.stack([d.ant_x, d.ant_y])).clamp(-L, L)
        poly_pos = poly_pos + torch.stack([d.poly_x, d.poly_y])
        poly_turn = poly_turn + d.poly_t

    # Ground friction: Coulomb, on the substep's displacement, so a body pushed by less than
    # mu m g does not creep (static friction equal to dynamic, as the original's 0.5 / 0.5).
    slip = cfg.ground_friction * cfg.gravity * h * h
    ant_pos = x0 + _shrink(ant_pos - x0, slip)
    poly_pos = px0 + _shrink(poly_pos - px0, slip)
    ant_spin = cfg.ground_friction * cfg.gravity * (2 / 3) * cfg.ant_radius / (0.5 * cfg.ant_radius**2)  # a disc
    ant_turn = _shrink_angle(ant_turn, ant_spin * h * h)
    poly_turn = _shrink_angle(poly_turn, lv.poly_spin_friction * h * h)

    moving = dyn & lv.poly_active
    ant_pos = torch.where(st.ant_active, ant_pos, x0)
    ant_turn = torch.where(st.ant_active, ant_turn, 0.0)
    poly_pos = torch.where(moving, poly_pos, px0)
    poly_turn = torch.where(moving, poly_turn, 0.0)

    ant_v = (ant_pos - x0) / h
    ant_w = ant_turn / h
    poly_v = (poly_pos - px0) / h
    poly_w = poly_turn / h

    # Coulomb friction between bodies, from the last iteration's contacts and the velocities the
    # bodies entered them with (before the projection): it then depends on nothing the position
    # pass computes, so the compiler evaluates both from one contact search instead of two.
    mu = cfg.contact_friction
    pv, pw = st.poly_vel, st.poly_angvel
    D = 1 + cfg.num_cubes  # dynamic slots, the only ones with border contacts
    f = {
        # Ants: contact points sit on the line through their centres (r = 0), so spin adds nothing.
        "ant_ant": _friction_deltas(cs.ant_ant, v_in[:, :, None], 0.0, v_in[:, None], 0.0, mu, h),
        "ant_poly": _friction_deltas(cs.ant_poly, v_in[:, :, None], 0.0, pv[:, None], pw[None], mu, h),
        "poly_border": _friction_deltas(cs.poly_border, pv[:, None, :D, None], pw[None, :D, None],
                                        torch.zeros((), device=pv.device).expand(2), 0.0, mu, h),
    }
    if cs.poly_poly is not None:
        vi, oi = take(pv, cs.pair_i, 1)[..., None, :], take(pw, cs.pair_i, 0)[:, :, None]  # side j: flipped
        f["poly_poly"] = _friction_deltas(cs.poly_poly, vi, oi, vi.flip(1), oi.flip(0), mu, h)
    dv = sum_deltas(cs, f)
    ant_v = ant_v + act * torch.stack([dv.ant_x, dv.ant_y])
    poly_v = poly_v + torch.stack([dv.poly_x, dv.poly_y])
    poly_w = poly_w + dv.poly_t

    return st.replace(ant_pos=ant_pos, ant_dir=geometry.rotate(st.ant_dir, ant_turn), ant_vel=ant_v, ant_angvel=ant_w,
                      poly_pos=poly_pos, poly_rot=geometry.rotate(rot0, poly_turn), poly_vel=poly_v, poly_angvel=poly_w)


def _shrink(delta: Tensor, by: float) -> Tensor:
    """Shorten 2-D displacements (2, ...) by `by`, stopping at zero."""
    n = torch.sqrt(delta[0] ** 2 + delta[1] ** 2)
    return delta * (1 - by / n.clamp_min(_EPS)).clamp_min(0.0)


def _shrink_angle(delta: Tensor, by: Tensor | float) -> Tensor:
    return torch.sign(delta) * (delta.abs() - by).clamp_min(0.0)


def drive(cfg: SimConfig, st: State, action: Tensor) -> tuple[Tensor, Tensor]:
    """Ant actions to world-frame force and torque.

    Args:
        action: (forward, strafe, turn) per ant, in [-1, 1]. Shape: (3, A, B). The
            (forward, strafe) pair is clipped to the unit disc, so the force never exceeds
            `ant_force` in any direction, as the original's (amount, angle) action.

    Returns:
        force (2, A, B) and torque (A, B).
    """
    fwd, strafe, turn = action
    n = torch.sqrt(fwd * fwd + strafe * strafe).clamp_min(1.0)
    fwd, strafe = fwd / n, strafe / n
    c, s = st.ant_dir
    fx = cfg.ant_force * (fwd * c - strafe * s)  # strafe is to the ant's left
    fy = cfg.ant_force * (fwd * s + strafe * c)
    return torch.stack([fx, fy]), cfg.ant_torque * turn


def physics_step(cfg: SimConfig, st: State, action: Tensor, iterations: int = SOLVER_ITERATIONS) -> State:
    """One env step of physics: `cfg.substeps` substeps, then the ants' velocities are zeroed
    (if `cfg.zero_ant_velocity`, as the original)."""
    force, torque = drive(cfg, st, action)
    pairs = select_pairs(cfg, st, polygon_geometry(st))
    for _ in range(cfg.substeps):
        st = substep(cfg, st, force, torque, iterations, pairs)
    return end_of_step(cfg, st)


def end_of_step(cfg: SimConfig, st: State) -> State:
    """Zero the ants' velocities after the step, if `cfg.zero_ant_velocity` (the original's rule)."""
    if cfg.zero_ant_velocity:
        st = st.replace(ant_vel=torch.zeros_like(st.ant_vel), ant_angvel=torch.zeros_like(st.ant_angvel))
    return st
