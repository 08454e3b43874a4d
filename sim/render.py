"""Top-down matplotlib drawing of one world: how users check physics and levels by eye."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import torch  # noqa: E402
from matplotlib.patches import Circle, Polygon, Rectangle  # noqa: E402

from sim import lidar as lidar_mod  # noqa: E402
from sim import physics  # noqa: E402
from sim.config import SimConfig  # noqa: E402
from sim.state import State  # noqa: E402

COLORS = {
    "border": "#444444", "barrier": "#7a5c3e", "cube": "#9db4c0", "macguffin": "#e0a800",
    "goal": "#5cb85c", "ant": "#c0392b", "inactive": "#bbbbbb", "ray": "#3498db",
}
_RAY_CLASS_COLOR = {lidar_mod.NONE: "#cccccc", lidar_mod.CUBE: COLORS["cube"], lidar_mod.BORDER: COLORS["border"],
                    lidar_mod.BARRIER: COLORS["barrier"], lidar_mod.ANT: COLORS["ant"], lidar_mod.MACGUFFIN: COLORS["macguffin"]}


def draw_world(ax, cfg: SimConfig, st: State, world: int = 0, rays: bool = False, title: str | None = None) -> None:
    """Draw world `world` of `st` on a matplotlib axis.

    Args:
        rays: also draw every active ant's LiDAR rays, cut at the first hit and coloured by
            the hit's class.
    """
    L, w = cfg.arena_half, cfg.wall_thickness
    b = world
    ax.add_patch(Rectangle((-L - w, -L - w), 2 * (L + w), 2 * (L + w), color=COLORS["border"], zorder=0))
    ax.add_patch(Rectangle((-L, -L), 2 * L, 2 * L, color="white", zorder=0))
    gx, gy = st.level.goal_pos[:, b].tolist()
    g = cfg.goal_size / 2
    ax.add_patch(Rectangle((gx - g, gy - g), 2 * g, 2 * g, color=COLORS["goal"], alpha=0.5, zorder=1, label="goal"))

    geo = physics.polygon_geometry(st)
    verts = geo.verts[..., b].cpu().numpy()  # (2, K, V)
    active = st.level.poly_active[:, b].tolist()
    for k in range(verts.shape[1]):
        if not active[k]:
            continue
        kind = "macguffin" if k == 0 else "cube" if k <= cfg.num_cubes else "barrier"
        ax.add_patch(Polygon(verts[:, k].T, closed=True, color=COLORS[kind], ec="black", lw=0.6, zorder=2))

    pos = st.ant_pos[..., b].cpu().numpy()  # (2, A)
    hdir = st.ant_dir[..., b].cpu().numpy()  # (2, A)
    ant_active = st.ant_active[:, b].tolist()
    r = cfg.ant_radius
    if rays:
        dist, cls = lidar_mod.lidar(cfg, st, geo)
        ux, uy = lidar_mod.ray_directions(cfg, st.ant_dir)
        d = dist[..., b].clamp(max=cfg.lidar_range).cpu().numpy()
        c = torch.where(dist[..., b] > cfg.lidar_range, lidar_mod.NONE, cls[..., b]).cpu().numpy()
        ux, uy = ux[..., b].cpu().numpy(), uy[..., b].cpu().numpy()
        for a in range(pos.shape[1]):
            if not ant_active[a]:
                continue
            for j in range(d.shape[1]):
                ax.plot([pos[0, a], pos[0, a] + d[a, j] * ux[a, j]], [pos[1, a], pos[1, a] + d[a, j] * uy[a, j]],
                        color=_RAY_CLASS_COLOR[int(c[a, j])], lw=0.5, zorder=3)
    for a in range(pos.shape[1]):
        col = COLORS["ant"] if ant_active[a] else COLORS["inactive"]
        ax.add_patch(Circle((pos[0, a], pos[1, a]), r, color=col, ec="black", lw=0.6, zorder=4))
        ax.plot([pos[0, a], pos[0, a] + r * hdir[0, a]], [pos[1, a], pos[1, a] + r * hdir[1, a]],
                color="white", lw=1.2, zorder=5)
    ax.set_xlim(-L - w - 0.5, L + w + 0.5)
    ax.set_ylim(-L - w - 0.5, L + w + 0.5)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    if title:
        ax.set_title(title, fontsize=9)


def save_world_png(cfg: SimConfig, st: State, out: str, world: int = 0, rays: bool = False, title: str | None = None) -> None:
    """Draw one world to a PNG file."""
    fig, ax = plt.subplots(figsize=(6, 6), dpi=120)
    draw_world(ax, cfg, st, world, rays, title)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
