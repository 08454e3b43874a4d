"""Observations and rewards.

OBS_LAYOUT is the one place the per-ant observation is defined (R = cfg.lidar_rays):

    index            what                                   scale
    0, 1             own position x, y                      / arena_half, in [-1, 1]
    2, 3             own heading cos, sin
    4, 5             MacGuffin: distance, bearing           / arena side (40), / pi
    6, 7             goal: distance, bearing                / arena side (40), / pi
    8 .. 8+R-1       LiDAR depth per ray                    / lidar_range, 1 = nothing in range
    8+R .. 8+2R-1    LiDAR hit class per ray                class id / 5 (see sim.lidar)
    8+2R             steps remaining                        / max_steps
    9+2R             this ant is active                     1 or 0
    10+2R            agent id (only if cfg.agent_id_obs)    i / (A - 1)
    then, only if cfg.barrier_memory, 5 per barrier slot m (M = cfg.max_barriers):
                     seen this episode                      1 or 0
                     lowest corner of the seen span         forward, left / arena side (40)
                     highest corner of the seen span        forward, left / arena side (40)

Bearings are egocentric: the angle of the target off the ant's forward direction,
counter-clockwise positive; the memory's corners are in the ant's frame too (forward along
its heading, left across it), 0 for a slot not seen. An inactive ant's whole row is zero.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from sim import lidar as lidar_mod
from sim import path
from sim.config import SimConfig
from sim.physics import Geometry
from sim.state import State

OBS_LAYOUT = {
    "position": slice(0, 2),
    "heading": slice(2, 4),
    "macguffin_polar": slice(4, 6),
    "goal_polar": slice(6, 8),
}


def lidar_slices(cfg: SimConfig) -> tuple[slice, slice]:
    """Where the LiDAR depths and classes sit in the observation."""
    R = cfg.lidar_rays
    return slice(8, 8 + R), slice(8 + R, 8 + 2 * R)


def _polar(cfg: SimConfig, st: State, target: Tensor) -> tuple[Tensor, Tensor]:
    """Egocentric (distance / 40, bearing / pi) of target (2, B) from every ant: (A, B) each."""
    dx = target[0][None] - st.ant_pos[0]
    dy = target[1][None] - st.ant_pos[1]
    c, s = st.ant_dir
    fwd, left = dx * c + dy * s, -dx * s + dy * c
    dist = torch.sqrt(dx * dx + dy * dy) / (2 * cfg.arena_half)
    return dist, torch.atan2(left, fwd) / math.pi


def observe(cfg: SimConfig, st: State, g: Geometry) -> Tensor:
    """Every ant's observation (the state's memory, if any, as `observe_state` would update it).

    Returns:
        Shape: (B, A, D), D = cfg.obs_dim, laid out as OBS_LAYOUT.
    """
    return observe_state(cfg, st, g)[1]


def remember(cfg: SimConfig, st: State, g: Geometry, dist: Tensor) -> State:
    """The state with this step's view of the barriers (`sim.lidar.seen_barriers`; dist is
    `lidar`'s first-hit distances) added to the team's memory of them."""
    centre, half, seen = lidar_mod.seen_barriers(cfg, st, g, dist)  # (2, M, B), (M, B)
    K0 = 1 + cfg.num_cubes
    lo, hi, had = lidar_mod.merge_seen(st.seen_lo[:, K0:], st.seen_hi[:, K0:], st.seen_any[K0:], centre, half, seen)
    return st.replace(seen_lo=torch.cat([st.seen_lo[:, :K0], lo], 1), seen_hi=torch.cat([st.seen_hi[:, :K0], hi], 1),
                      seen_any=torch.cat([st.seen_any[:K0], had]))


def _memory_columns(cfg: SimConfig, st: State) -> list[Tensor]:
    """The memory's observation numbers, (A, B) each, in OBS_LAYOUT's order."""
    K0, side = 1 + cfg.num_cubes, 2 * cfg.arena_half
    c, s = st.ant_dir  # (A, B)
    cols = []
    for k in range(K0, cfg.num_polygons):  # a fixed count of barrier slots
        seen = st.seen_any[k][None].float()  # (1, B)
        cols.append(seen.expand_as(c))
        for corner in (st.seen_lo[:, k], st.seen_hi[:, k]):  # (2, B)
            dx, dy = corner[0][None] - st.ant_pos[0], corner[1][None] - st.ant_pos[1]
            cols += [(dx * c + dy * s) / side * seen, (-dx * s + dy * c) / side * seen]
    return cols


def observe_state(cfg: SimConfig, st: State, g: Geometry) -> tuple[State, Tensor]:
    """The state with its memory updated (`remember`, only with cfg.barrier_memory), and every
    ant's observation of it, (B, A, D) laid out as OBS_LAYOUT."""
    A, B = st.ant_active.shape
    dist, cls = lidar_mod.lidar(cfg, st, g)  # (A, R, B)
    if cfg.barrier_memory:  # a config constant, not data
        st = remember(cfg, st, g, dist)
    depth = (dist / cfg.lidar_range).clamp(max=1.0)
    cls = torch.where(dist > cfg.lidar_range, lidar_mod.NONE, cls).float() / (lidar_mod.NUM_CLASSES - 1)
    mg_d, mg_a = _polar(cfg, st, st.poly_pos[:, 0])
    goal_d, goal_a = _polar(cfg, st, st.level.goal_pos)
    remaining = (1 - st.step_count.float() / cfg.max_steps)[None].expand(A, B)
    active = st.ant_active.float()
    cols = [
        st.ant_pos[0] / cfg.arena_half, st.ant_pos[1] / cfg.arena_half,
        st.ant_dir[0], st.ant_dir[1],
        mg_d, mg_a, goal_d, goal_a,
    ]
    parts = [torch.stack(cols), depth.transpose(0, 1), cls.transpose(0, 1), remaining[None], active[None]]
    if cfg.agent_id_obs:
        ids = torch.arange(A, device=active.device, dtype=torch.float32) / max(A - 1, 1)
        parts.append(ids[None, :, None].expand(1, A, B))
    if cfg.barrier_memory:
        parts.append(torch.stack(_memory_columns(cfg, st)))
    obs = torch.cat(parts) * active  # (D, A, B); inactive rows are zero
    return st, obs.permute(2, 1, 0).contiguous()  # (B, A, D)


def goal_reached(cfg: SimConfig, st: State) -> Tensor:
    """Whether the MacGuffin's centre is inside the goal square. Shape: (B,), bool."""
    d = (st.poly_pos[:, 0] - st.level.goal_pos).abs()
    half = cfg.goal_size / 2
    return (d[0] <= half) & (d[1] <= half)


def macguffin_distance(cfg: SimConfig, st: State) -> Tensor:
    """d_t, MacGuffin centre to goal centre: in a straight line, or round the barriers with
    `cfg.progress_distance = "path"` (`sim.path`). Shape: (B,)."""
    if cfg.progress_distance == "path":  # a config constant, not data
        lv = st.level
        return path.distance(st.poly_pos[:, 0], lv.goal_pos, lv.path_centre, lv.path_offset, lv.path_node, lv.path_node_dist)
    return torch.linalg.vector_norm(st.poly_pos[:, 0] - st.level.goal_pos, dim=0)


def reward(cfg: SimConfig, prev_dist: Tensor, dist: Tensor, start_dist: Tensor, speed: Tensor, success: Tensor) -> Tensor:
    """The paper's equations (1)-(4), one scalar per world.

    r = alpha (d_{t-1} - d_t) / d_0  -  beta [|v| < v_th]  +  gamma [success]

    Args:
        prev_dist, dist, start_dist: d_{t-1}, d_t, d_0. Shape: (B,).
        speed: |v| of the MacGuffin after the step. Shape: (B,).
        success: Shape: (B,), bool.
    """
    progress = cfg.progress_scale * (prev_dist - dist) / start_dist.clamp_min(1e-6)
    still = (speed < cfg.stationary_speed).float() * cfg.stationary_penalty
    return progress - still + cfg.success_bonus * success.float()
