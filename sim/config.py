"""`SimConfig`: every constant of the world, with `../shared/REFERENCE.md`'s values as defaults.

Units: lengths in arena units (the arena is 40 x 40), time in seconds, mass in kg-like
units, angles in radians. Where a value is ours rather than the original's, the field's
docstring says why.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass


MEMORY_NUMBERS = 5
"""Observation numbers per barrier slot with `SimConfig.barrier_memory` (see `sim.observe`)."""


class ConfigError(ValueError):
    """A configuration value is out of range; the message names the field and what is allowed."""


@dataclass(frozen=True)
class SimConfig:
    """The world: arena, bodies, physics, sensors, reward and level generation."""

    # --- team -----------------------------------------------------------------------------
    num_ants: int = 5
    """A, ant slots per world. Worlds may use fewer through the active-ant mask."""
    min_active_ants: int | None = None
    """If set, each level draws its team size uniformly from min_active_ants..num_ants (the
    rest of the slots are inactive); None keeps all num_ants active."""
    ant_radius: float = 0.5
    """Ant disc radius (original: 0.5)."""
    ant_mass: float = 0.2
    """Ant mass (original: inverse mass 5)."""
    ant_force: float = 100.0
    """Force of a full forward/strafe action (original: 3 x 100/3). Against the MacGuffin's
    ground friction (mu * g * m = 98) one ant barely moves it; several move it well."""
    ant_torque: float = 2.0
    """Torque of a full turn action. Ours: the original's torque (32) acted on a 3-D body of
    unknown inertia; 2.0 on our disc (I = m r^2 / 2 = 0.025) turns about 0.08 rad per step."""
    zero_ant_velocity: bool = True
    """Zero each ant's linear and angular velocity after every env step, as the original does:
    ants are near-kinematic pushers whose speed cannot build up over steps."""

    # --- arena and bodies -----------------------------------------------------------------
    arena_half: float = 20.0
    """Half the arena side: the free area is [-20, 20]^2, the border walls lie outside it."""
    wall_thickness: float = 0.5
    """Border wall thickness (drawing only: the walls are half-planes in the physics)."""
    macguffin_size: float = 3.0
    """Side of the square MacGuffin."""
    macguffin_mass: float = 20.0
    """MacGuffin mass (original: inverse mass 0.05)."""
    num_cubes: int = 5
    """Movable cubes per world (original: exactly 5)."""
    cube_base: float = 1.5
    """Cube side = cube_base * U(cube_scale_min, cube_scale_max), drawn per side."""
    cube_scale_min: float = 0.5
    """Smallest cube scale factor."""
    cube_scale_max: float = 2.0
    """Largest cube scale factor."""
    cube_mass: float = 5.0
    """Cube mass (original: inverse mass 0.2)."""
    cube_sides: int = 4
    """Vertices of each cube polygon: 4 is a box; 3, 5, 6... make regular polygons inscribed
    in the cube's box (a config change, not a rewrite)."""
    max_barriers: int = 3
    """Barrier slots; each level draws U{min_barriers..max_barriers} barriers."""
    min_barriers: int = 0
    """Fewest barriers a level asks for (original: 0)."""
    barrier_thickness: float = 0.5
    """Barrier thickness."""
    barrier_length_min: float = 5.0
    """Shortest barrier."""
    barrier_length_max: float = 30.0
    """Longest barrier."""
    barrier_tries: int = 30
    """Rejection-sampling candidates per barrier (original: 30); a barrier with no valid
    candidate is left out of that level."""
    barrier_clear_macguffin: float = 1.0
    """Least gap between a barrier and the MacGuffin's start box."""
    barrier_clear_goal: float = 5.0
    """Least gap between a barrier and the goal square."""
    barrier_clear_barrier: float = 8.0
    """Least gap between two barriers."""
    goal_size: float = 3.0
    """Side of the goal square (no collision body; LiDAR never sees it)."""
    start_wall_min: float = 3.0
    """Least distance from the MacGuffin's centre (and the goal's) to its wall."""
    start_wall_max: float = 6.0
    """Largest distance from the MacGuffin's centre (and the goal's) to its wall."""
    goal_distance_scale: float = 1.0
    """Curriculum knob, ours: the goal sits this fraction of the way from the MacGuffin's
    start to where the level rule puts it (1 = the paper's levels, ~30 units away; 0.25
    puts it ~8 away). Evaluation always uses 1."""
    ant_spawn_radius: float | None = None
    """Curriculum knob, ours: ants spawn in cells within this distance of the MacGuffin's
    centre while such cells are free (then further out); None: anywhere, as the paper.
    Evaluation always uses None."""
    blocking_barrier: float = 0.0
    """Training knob, ours: the chance that a level's first barrier is drawn across the
    MacGuffin's straight line to the goal (each candidate crosses the line at a random point
    of its middle 60%, at a random point along the barrier), so that it must be carried round;
    such a level then has at least one barrier. Every placement rule still holds: when none of
    these candidates passes them, the slot takes the paper's candidates and count. 0: the
    paper's levels (about 37% of them have a barrier across the start line). The curriculum
    (ppo.curriculum) holds it at 0 below its last stage; evaluation always uses 0."""
    spawn_clearance: float = 0.3
    """Least gap between an ant or cube and anything at spawn; cubes also keep this gap
    to the goal square so a level never starts with the goal blocked."""

    # --- physics --------------------------------------------------------------------------
    dt: float = 0.04
    """Seconds per env step (original: 0.04)."""
    substeps: int = 4
    """Physics substeps per env step (original: 4)."""
    ground_friction: float = 0.5
    """Coulomb friction coefficient against the ground, every dynamic body (original: 0.5)."""
    contact_friction: float = 0.5
    """Coulomb friction coefficient between bodies (original: 0.5)."""
    contact_pairs: int = 6
    """Broad phase, ours: polygon pairs per world given to the polygon-polygon contact test,
    chosen once per env step as those whose bounding boxes are nearest (deepest overlap
    first) among the candidates (every pair with a dynamic body, 33 in the default world;
    more than that means all of them). Exact while every pair that touches during a step is
    among them (with the shipped policy never more than 5 overlap at once, README "Layout
    and speed"); beyond it the shallowest overlaps wait for a later step."""
    gravity: float = 9.8
    """Gravity, which with ground_friction sets the ground friction force mu * m * g."""

    # --- sensors --------------------------------------------------------------------------
    lidar_rays: int = 30
    """R, rays per ant, evenly spaced starting at the ant's heading (original: 30)."""
    lidar_range: float = 10.0
    """Ray length; depth is distance / range in [0, 1], 1 for a miss (original: 0 for a miss)."""
    agent_id_obs: bool = False
    """Append the original's agent id i / (A - 1) to each ant's observation. Off by default:
    it breaks permutation symmetry and changes meaning with A."""
    barrier_memory: bool = False
    """Ours, off by default (not the paper's observation): append to each ant's observation
    the team's memory of every barrier slot, the span of it the team's LiDAR has seen since
    the episode began (`sim.lidar.seen_barriers`, kept in the state), in the ant's own frame.
    LiDAR reaches 10 and barriers are up to 30 long, so a memoryless team cannot tell where
    a barrier it has walked along ends (README, "What the team sees")."""

    # --- reward and episode ---------------------------------------------------------------
    max_steps: int = 1000
    """Steps per episode before a time-out (original: 1000)."""
    progress_scale: float = 1.0
    """alpha: the progress term sums to alpha over a start-to-goal carry."""
    stationary_penalty: float = 1.0 / 1000
    """Penalty per step while the MacGuffin is slower than stationary_speed."""
    stationary_speed: float = 0.1
    """v_th, the MacGuffin speed below which it counts as stuck (original: 0.1)."""
    success_bonus: float = 1.0
    """gamma, the reward when the MacGuffin's centre enters the goal square."""
    progress_distance: str = "straight"
    """What d measures in the progress reward: "straight", the centre-to-centre distance (the
    paper's), or "path", ours, the shortest path of the MacGuffin's centre round the barriers
    grown by path_clearance (`sim.path`), so carrying it round a barrier is progress.
    Evaluation always uses "straight"; success does not depend on it."""
    path_clearance: float = 1.38
    """How far each barrier (and the arena's border) grows for the path distance: just under
    1.5 cos 22.5 deg, so that a MacGuffin's centre, held 1.5 or more from every barrier point,
    is outside every grown octagon (`sim.path`)."""

    # --- levels ---------------------------------------------------------------------------
    seed: int = 0
    """Level seed: a world's level is a pure function of (seed, world id, episode index)."""
    level_refresh_every: int = 32
    """Next-episode levels are generated every this many steps, off the per-step path, for
    all worlds at once (on a CPU only for those that started an episode since the last
    time). A world that ends two episodes between refreshes plays the second one's level
    again: on the paper's levels no episode is that short (the MacGuffin starts about 30
    units from the goal), but on the curriculum's first stages, with the goal nearer, a few
    are."""

    def __post_init__(self) -> None:
        _check(self)

    def replace(self, **changes) -> "SimConfig":
        """A copy with `changes` applied (validated like a fresh config)."""
        return dataclasses.replace(self, **changes)

    # --- derived sizes --------------------------------------------------------------------
    @property
    def num_polygons(self) -> int:
        """K, polygon slots: MacGuffin, cubes, barriers (in that order)."""
        return 1 + self.num_cubes + self.max_barriers

    @property
    def num_vertices(self) -> int:
        """V, vertices per polygon slot (smaller polygons repeat their last vertex)."""
        return max(4, self.cube_sides)

    @property
    def obs_dim(self) -> int:
        """D, numbers per ant observation (see `sim.observe.OBS_LAYOUT`)."""
        memory = MEMORY_NUMBERS * self.max_barriers if self.barrier_memory else 0
        return 8 + 2 * self.lidar_rays + 2 + int(self.agent_id_obs) + memory


def ant_spawn_cell(cfg: SimConfig) -> float:
    """Side of an ant spawn cell: one ant per cell, jittered, keeps the spawn clearance."""
    return 2 * cfg.ant_radius + 2 * cfg.spawn_clearance + 0.4


def max_ants_that_fit(cfg: SimConfig) -> int:
    """The largest team the spawn grid can place: a quarter of its cells, so that even with
    every barrier and cube down there are free cells to spare."""
    per_side = int(2 * cfg.arena_half // ant_spawn_cell(cfg))
    return per_side * per_side // 4


def require(cfg, ok: bool, name: str, allowed: str) -> None:
    """Raise ConfigError naming ``cfg``'s class, the field, its value and what is allowed."""
    if not ok:
        raise ConfigError(f"{type(cfg).__name__}.{name} = {getattr(cfg, name)!r} is invalid: {allowed}.")


def _check(cfg: SimConfig) -> None:
    def need(ok: bool, name: str, allowed: str) -> None:
        require(cfg, ok, name, allowed)

    for name in ("ant_radius", "ant_mass", "ant_force", "ant_torque", "arena_half", "macguffin_size",
                 "macguffin_mass", "cube_base", "cube_mass", "barrier_thickness", "goal_size", "dt",
                 "gravity", "lidar_range"):
        v = getattr(cfg, name)
        need(isinstance(v, (int, float)) and math.isfinite(v) and v > 0, name, "it must be a finite number > 0")
    for name in ("ground_friction", "contact_friction", "stationary_penalty", "stationary_speed",
                 "success_bonus", "progress_scale", "spawn_clearance", "wall_thickness",
                 "barrier_clear_macguffin", "barrier_clear_goal", "barrier_clear_barrier"):
        v = getattr(cfg, name)
        need(isinstance(v, (int, float)) and math.isfinite(v) and v >= 0, name, "it must be a finite number >= 0")
    need(isinstance(cfg.num_ants, int) and cfg.num_ants >= 1, "num_ants", "it must be an integer >= 1")
    fit = max_ants_that_fit(cfg)
    need(cfg.num_ants <= fit, "num_ants", f"at most {fit} ants fit in a {2 * cfg.arena_half:g}-wide arena")
    need(cfg.min_active_ants is None or (isinstance(cfg.min_active_ants, int) and 1 <= cfg.min_active_ants <= cfg.num_ants),
         "min_active_ants", "it must be None or an integer in 1..num_ants")
    need(isinstance(cfg.num_cubes, int) and 0 <= cfg.num_cubes <= 16, "num_cubes", "it must be an integer in 0..16")
    need(isinstance(cfg.cube_sides, int) and 3 <= cfg.cube_sides <= 12, "cube_sides", "it must be an integer in 3..12")
    need(0 < cfg.cube_scale_min <= cfg.cube_scale_max, "cube_scale_min", "it must satisfy 0 < cube_scale_min <= cube_scale_max")
    need(cfg.cube_base * cfg.cube_scale_max <= cfg.arena_half / 4, "cube_scale_max",
         "cube_base * cube_scale_max must be at most arena_half / 4 so cubes fit the spawn grid")
    need(isinstance(cfg.max_barriers, int) and 0 <= cfg.max_barriers <= 8, "max_barriers", "it must be an integer in 0..8")
    need(isinstance(cfg.min_barriers, int) and 0 <= cfg.min_barriers <= cfg.max_barriers, "min_barriers",
         "it must be an integer in 0..max_barriers")
    need(0 < cfg.barrier_length_min <= cfg.barrier_length_max <= 2 * cfg.arena_half, "barrier_length_max",
         "it must satisfy 0 < barrier_length_min <= barrier_length_max <= the arena side")
    need(isinstance(cfg.barrier_tries, int) and cfg.barrier_tries >= 1, "barrier_tries", "it must be an integer >= 1")
    need(cfg.start_wall_min <= cfg.start_wall_max < cfg.arena_half - cfg.macguffin_size, "start_wall_max",
         "it must satisfy start_wall_min <= start_wall_max < arena_half - macguffin_size")
    need(cfg.start_wall_min >= cfg.macguffin_size / 2, "start_wall_min", "the MacGuffin must start clear of its wall (>= half its size)")
    need(isinstance(cfg.goal_distance_scale, (int, float)) and 0.2 <= cfg.goal_distance_scale <= 1,
         "goal_distance_scale", "it must be a number in [0.2, 1] (below 0.2 the goal could overlap the MacGuffin)")
    need(cfg.ant_spawn_radius is None or (isinstance(cfg.ant_spawn_radius, (int, float))
                                          and cfg.ant_spawn_radius > 0), "ant_spawn_radius", "it must be None or a number > 0")
    need(isinstance(cfg.blocking_barrier, (int, float)) and 0 <= cfg.blocking_barrier <= 1, "blocking_barrier",
         "it must be a number in [0, 1]")
    need(cfg.progress_distance in ("straight", "path"), "progress_distance", 'it must be "straight" or "path"')
    need(isinstance(cfg.path_clearance, (int, float)) and 0 <= cfg.path_clearance < cfg.arena_half / 2, "path_clearance",
         "it must be a number in [0, arena_half / 2)")
    need(isinstance(cfg.substeps, int) and 1 <= cfg.substeps <= 64, "substeps", "it must be an integer in 1..64")
    need(isinstance(cfg.contact_pairs, int) and 1 <= cfg.contact_pairs <= 256, "contact_pairs",
         "it must be an integer in 1..256")
    need(isinstance(cfg.lidar_rays, int) and 1 <= cfg.lidar_rays <= 1024, "lidar_rays", "it must be an integer in 1..1024")
    need(isinstance(cfg.max_steps, int) and cfg.max_steps >= 1, "max_steps", "it must be an integer >= 1")
    need(isinstance(cfg.barrier_memory, bool), "barrier_memory", "it must be True or False")
    need(isinstance(cfg.seed, int) and 0 <= cfg.seed < 2**31, "seed", "it must be an integer in [0, 2**31)")
    need(isinstance(cfg.level_refresh_every, int) and cfg.level_refresh_every >= 1, "level_refresh_every",
         "it must be an integer >= 1")
