"""The world state: one dataclass of tensors for B worlds.

Layout: the world axis B is the *last* (contiguous) axis of every field, and 2-D vectors
keep their (x, y) components on the *first* axis, so `px, py = state.ant_pos` unpacks them.
Measured on this CPU (`../shared/PERF_NOTES.md`), worlds-last is what lets the compiled step vectorise
across worlds, where every lane does identical work: 3-4x faster than (B, A, ...) layouts.
Users get (B, A, D) observations from `sim.observe`; only the simulator sees this layout.

Rotations are unit vectors (cos, sin), never angles: the hot loops then need no
trigonometry (`../shared/PERF_NOTES.md`; inductor recomputed a cos per ray-plane pair otherwise).

Dims: B worlds, A ant slots, K polygon slots (MacGuffin, cubes, barriers, in that order),
V vertices per polygon.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import torch
from torch import Tensor

@dataclass
class Level:
    """A fresh episode's initial conditions: what level generation produces."""

    episode: Tensor  # (B,) int64, episode index this level belongs to
    ant_pos: Tensor  # (2, A, B) spawn positions, arena units
    ant_dir: Tensor  # (2, A, B) spawn headings as unit vectors (cos, sin)
    ant_active: Tensor  # (A, B) bool, which ant slots take part
    poly_pos: Tensor  # (2, K, B) polygon centres, arena units
    poly_rot: Tensor  # (2, K, B) polygon rotations as unit vectors (cos, sin)
    poly_local: Tensor  # (2, K, V, B) vertices in the body frame, counter-clockwise
    poly_normal: Tensor  # (2, K, V, B) body-frame outward unit normal of edge v -> v+1
    poly_offset: Tensor  # (K, V, B) body-frame plane offsets: inside is n . x <= offset
    poly_vertex_weight: Tensor  # (K, V, B) 1 for a real vertex, 0 for a padding repeat
    poly_inv_mass: Tensor  # (K, B) 1 / mass; 0 for static bodies and empty slots
    poly_inv_inertia: Tensor  # (K, B) 1 / moment of inertia about the centre; 0 if static
    poly_spin_friction: Tensor  # (K, B) angular deceleration from ground friction, rad/s^2
    poly_active: Tensor  # (K, B) bool, which polygon slots exist in this level
    goal_pos: Tensor  # (2, B) goal square centre, arena units
    start_dist: Tensor  # (B,) d_0, MacGuffin-to-goal distance at the start (straight or path, per config)
    path_centre: Tensor  # (2, M, B) barrier centres for the path distance (sim.path), arena units;
    #   M = 0 (zero-size path fields) unless cfg.progress_distance is "path"
    path_offset: Tensor  # (M, 8, B) the grown barriers' octagon plane offsets; -1 for an unused slot
    path_node: Tensor  # (2, 8 M, B) the path graph's vertices, arena units
    path_node_dist: Tensor  # (8 M, B) each vertex's path distance to the goal; sim.path.FAR if none


@dataclass
class State:
    """Everything that changes during an episode, plus the level it runs on and the next one."""

    ant_pos: Tensor  # (2, A, B) positions, arena units
    ant_dir: Tensor  # (2, A, B) headings as unit vectors (cos, sin)
    ant_vel: Tensor  # (2, A, B) velocities, units/s
    ant_angvel: Tensor  # (A, B) angular velocities, rad/s
    ant_active: Tensor  # (A, B) bool; inactive ants take no part in physics or sensing
    poly_pos: Tensor  # (2, K, B) centres, arena units
    poly_rot: Tensor  # (2, K, B) rotations as unit vectors (cos, sin)
    poly_vel: Tensor  # (2, K, B) velocities, units/s
    poly_angvel: Tensor  # (K, B) angular velocities, rad/s
    level: Level  # the current episode's geometry and masses
    next_level: Level  # the level each world switches to when its episode ends
    prev_dist: Tensor  # (B,) d_{t-1}, MacGuffin-to-goal distance after the last step
    step_count: Tensor  # (B,) int64, steps taken in the current episode
    world_id: Tensor  # (B,) int64, the id that seeds each world's levels
    seen_lo: Tensor  # (2, K, B) the team's memory (cfg.barrier_memory): lowest x, y of each barrier's
    #   seen span this episode (sim.lidar.seen_barriers), arena units; only barrier slots are used
    seen_hi: Tensor  # (2, K, B) highest x, y of the same
    seen_any: Tensor  # (K, B) bool, whether any of the slot has been seen this episode

    def replace(self, **changes) -> "State":
        return dataclasses.replace(self, **changes)

    @property
    def num_worlds(self) -> int:
        return self.ant_pos.shape[-1]


def state_from_level(level: Level, world_id: Tensor) -> State:
    """The state at the first step of `level`, at rest. `next_level` starts as `level` itself.

    The moving fields are copies, never views of the level: a compiled step guards on input
    aliasing and would recompile once the two part ways.
    """
    A, B = level.ant_active.shape
    K = level.poly_active.shape[0]
    z = level.ant_pos.new_zeros
    return State(
        ant_pos=level.ant_pos.clone(),
        ant_dir=level.ant_dir.clone(),
        ant_vel=z(2, A, B),
        ant_angvel=z(A, B),
        ant_active=level.ant_active.clone(),
        poly_pos=level.poly_pos.clone(),
        poly_rot=level.poly_rot.clone(),
        poly_vel=z(2, K, B),
        poly_angvel=z(K, B),
        level=level,
        next_level=level,
        prev_dist=level.start_dist.clone(),
        step_count=torch.zeros_like(level.episode),
        world_id=world_id,
        seen_lo=z(2, K, B),
        seen_hi=z(2, K, B),
        seen_any=torch.zeros_like(level.poly_active),
    )


def flatten(obj) -> list[Tensor]:
    """The tensors of a State or Level, depth first in field order (for torch.compile I/O)."""
    out: list[Tensor] = []
    for name in _FIELDS[type(obj)]:
        v = getattr(obj, name)
        out.extend(flatten(v) if name in _NESTED else [v])
    return out


def unflatten(cls, tensors: list[Tensor] | tuple[Tensor, ...], start: int = 0):
    """Inverse of `flatten`: returns (instance, next index)."""
    values = {}
    i = start
    for name in _FIELDS[cls]:
        if name in _NESTED:
            values[name], i = unflatten(_NESTED[name], tensors, i)
        else:
            values[name] = tensors[i]
            i += 1
    return cls(**values), i


# Field names resolved once, outside any compiled trace (dynamo cannot introspect classes).
_FIELDS = {cls: tuple(f.name for f in dataclasses.fields(cls)) for cls in (State, Level)}
_NESTED = {"level": Level, "next_level": Level}
