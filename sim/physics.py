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
  poly-poly    each vertex of i inside j       (K, K, V, B)
  poly-border  each vertex beyond a wall       (4, K, V, B)
  ant-border   a clamp of the centre to the arena.
The vertex contacts of one pair of bodies share the pair's correction (they are averaged),
so a box lying flat on another is not pushed out twice; contacts of different pairs add.
Ants are discs whose normals pass through their centre: contacts never turn an ant.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor

from sim import geometry
from sim.config import SimConfig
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


def find_contacts(cfg: SimConfig, st: State, g: Geometry) -> dict[str, Contact]:
    """All contacts at the current positions, by kind (see the module docstring)."""
    return {
        "ant_ant": _ant_ant(cfg, st),
        "ant_poly": _ant_poly(cfg, st, g),
        "poly_poly": _poly_poly(st, g),
        "poly_border": _poly_border(cfg, st, g),
    }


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


def _ant_poly(cfg: SimConfig, st: State, g: Geometry) -> Contact:
    lv = st.level
    px, py = st.ant_pos[0][:, None], st.ant_pos[1][:, None]  # (A, 1, B)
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
    cx, cy = st.poly_pos[0][None], st.poly_pos[1][None]  # (1, K, B)
    mask = st.ant_active[:, None] & lv.poly_active[None]
    zero = torch.zeros((), device=px.device)
    return _contact(cfg.ant_radius - s, nx, ny, zero, zero, qx - cx, qy - cy, 1.0 / cfg.ant_mass, zero,
                    lv.poly_inv_mass[None], lv.poly_inv_inertia[None], 1.0, mask)


def _poly_poly(st: State, g: Geometry) -> Contact:
    lv = st.level
    K = lv.poly_active.shape[0]
    vx, vy = g.verts[0][:, None], g.verts[1][:, None]  # (K, 1, V, B): vertex v of body i
    depth = nx = ny = None
    for e in range(g.offset.shape[1]):  # edge e of body j
        n_x, n_y = g.normal[0][None, :, e, None], g.normal[1][None, :, e, None]  # (1, K, 1, B)
        inside = g.offset[None, :, e, None] - (n_x * vx + n_y * vy)  # (K, K, V, B), > 0 inside the plane
        if e == 0:
            depth, nx, ny = inside, n_x.expand_as(inside), n_y.expand_as(inside)
            continue
        shallower = inside < depth
        depth = torch.where(shallower, inside, depth)  # how far vertex v of i is inside j
        nx, ny = torch.where(shallower, n_x, nx), torch.where(shallower, n_y, ny)
    act = lv.poly_active
    eye = torch.eye(K, dtype=torch.bool, device=vx.device)[:, :, None, None]
    mask = act[:, None, None] & act[None, :, None] & ~eye & (lv.poly_vertex_weight[:, None] > 0)
    touch = (mask & (depth > 0)).float().sum(dim=2)  # (K, K, B)
    weight = 1.0 / (touch + touch.transpose(0, 1)).clamp_min(1.0)  # both directions share a pair
    cx, cy = st.poly_pos
    ci = lambda c: c[:, None, None]  # noqa: E731
    cj = lambda c: c[None, :, None]  # noqa: E731
    return _contact(depth, nx, ny, vx - ci(cx), vy - ci(cy), vx - cj(cx), vy - cj(cy),
                    ci(lv.poly_inv_mass), ci(lv.poly_inv_inertia), cj(lv.poly_inv_mass), cj(lv.poly_inv_inertia),
                    weight[:, :, None], mask)


def _poly_border(cfg: SimConfig, st: State, g: Geometry) -> Contact:
    lv = st.level
    L = cfg.arena_half
    vx, vy = g.verts  # (K, V, B)
    depth = torch.stack([-L - vx, vx - L, -L - vy, vy - L])  # (4, K, V, B): left, right, bottom, top
    dev = vx.device
    nx = torch.tensor([1.0, -1.0, 0.0, 0.0], device=dev)[:, None, None, None]
    ny = torch.tensor([0.0, 0.0, 1.0, -1.0], device=dev)[:, None, None, None]
    mask = lv.poly_active[None, :, None] & (lv.poly_vertex_weight[None] > 0)
    touch = (mask & (depth > 0)).float().sum(dim=2, keepdim=True)  # (4, K, 1, B)
    cx, cy = st.poly_pos[0][:, None], st.poly_pos[1][:, None]
    zero = torch.zeros((), device=dev)
    return _contact(depth, nx, ny, vx - cx, vy - cy, zero, zero, lv.poly_inv_mass[:, None], lv.poly_inv_inertia[:, None],
                    zero, zero, 1.0 / touch.clamp_min(1.0), mask)


class Deltas(NamedTuple):
    ant_x: Tensor  # (A, B)
    ant_y: Tensor
    poly_x: Tensor  # (K, B)
    poly_y: Tensor
    poly_t: Tensor


def sum_deltas(cs: dict[str, Contact], side_fn) -> Deltas:
    """Per-body sums of the per-contact corrections `side_fn(contact) -> (side i, side j)`."""
    (aax, aay, _), _ = side_fn(cs["ant_ant"])  # side j of ant-ant is the (j, i) entry's side i
    (apx, apy, _), (pax, pay, pat) = side_fn(cs["ant_poly"])
    (ppx, ppy, ppt), (qqx, qqy, qqt) = side_fn(cs["poly_poly"])
    (pbx, pby, pbt), _ = side_fn(cs["poly_border"])
    ant_x = aax.sum(1) + apx.sum(1)
    ant_y = aay.sum(1) + apy.sum(1)
    poly = lambda a, b, c, d: a.sum(0) + b.sum((1, 2)) + c.sum((0, 2)) + d.sum((0, 2))  # noqa: E731
    return Deltas(ant_x, ant_y, poly(pax, ppx, qqx, pbx), poly(pay, ppy, qqy, pby), poly(pat, ppt, qqt, pbt))


def substep(cfg: SimConfig, st: State, force: Tensor, torque: Tensor, iterations: int = SOLVER_ITERATIONS) -> State:
    """One physics substep.

    Args:
        force: drive force on each ant, world frame. Shape: (2, A, B).
        torque: drive torque on each ant. Shape: (A, B).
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
        cs = find_contacts(cfg, cur, polygon_geometry(cur))
        d = sum_deltas(cs, _position_deltas)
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
    f = {
        # Ants: contact points sit on the line through their centres (r = 0), so spin adds nothing.
        "ant_ant": _friction_deltas(cs["ant_ant"], v_in[:, :, None], 0.0, v_in[:, None], 0.0, mu, h),
        "ant_poly": _friction_deltas(cs["ant_poly"], v_in[:, :, None], 0.0, pv[:, None], pw[None], mu, h),
        "poly_poly": _friction_deltas(cs["poly_poly"], pv[:, :, None, None], pw[:, None, None],
                                      pv[:, None, :, None], pw[None, :, None], mu, h),
        "poly_border": _friction_deltas(cs["poly_border"], pv[:, None, :, None], pw[None, :, None],
                                        torch.zeros((), device=pv.device).expand(2), 0.0, mu, h),
    }
    dv = sum_deltas(f, lambda pair: pair)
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
    for _ in range(cfg.substeps):
        st = substep(cfg, st, force, torque, iterations)
    return end_of_step(cfg, st)


def end_of_step(cfg: SimConfig, st: State) -> State:
    """Zero the ants' velocities after the step, if `cfg.zero_ant_velocity` (the original's rule)."""
    if cfg.zero_ant_velocity:
        st = st.replace(ant_vel=torch.zeros_like(st.ant_vel), ant_angvel=torch.zeros_like(st.ant_angvel))
    return st
