"""Replays: episodes recorded to a rerun file (`rerun episode.rrd` opens it), played by any
`eval.policies.Policy` (a trained actor, random actions, the scripted push).

Entities (2-D, arena units; timeline "step" counts env steps over the whole recording):
    world/arena             border of the free area (static)
    world/goal              goal square (per episode)
    world/barriers          barrier outlines (per episode)
    world/cubes             cube outlines
    world/macguffin         MacGuffin outline
    world/ants              ant discs, coloured by the attention weight their message got
                            (grey: inactive; with no attention, one colour)
    world/ants/heading      heading arrows
    world/rays              LiDAR rays cut at their first hit (with rays=True)
    policy/attention        the weight each ant's message got (one series per ant slot)
    policy/command_norm     the L2 norm of the command the ants acted on
    episode/reward          reward of the step
    episode/progress        1 - d_t / d_0
    episode/index           which episode of the recording is playing
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict

from eval.policies import Policy
from sim import lidar as lidar_mod
from sim import physics
from sim.config import SimConfig
from sim.state import State
from sim.world import Sim


@dataclass
class ReplaySummary:
    path: str
    steps: int
    episodes: list[dict]  # per episode: success, steps


def _closed(verts: np.ndarray) -> list[np.ndarray]:
    """(2, K, V) polygon vertices -> K closed strips of (V + 1, 2) points."""
    pts = verts.transpose(1, 2, 0)
    return [np.concatenate([p, p[:1]], axis=0) for p in pts]


def _attention_colors(weights: np.ndarray, active: np.ndarray) -> np.ndarray:
    """Ant colours: uniform attention (1 / n active) is mid red, twice that or more is
    saturated, none is pale; inactive ants are grey. RGB uint8, (A, 3)."""
    n = max(int(active.sum()), 1)
    t = np.clip(weights * n / 2, 0, 1)[:, None]
    pale, full = np.array([250, 210, 200]), np.array([170, 0, 0])
    rgb = pale + t * (full - pale)
    return np.where(active[:, None], rgb, np.array([190, 190, 190])).astype(np.uint8)


@torch.inference_mode()
def record_replay(cfg: SimConfig, policy: Policy, out: str | Path, episodes: int = 1, world: int = 0,
                  rays: bool = False, actor=None, max_total_steps: int | None = None,
                  device: str | torch.device = "cpu", strip: str | Path | None = None,
                  frames: int = 6) -> ReplaySummary:
    """Play ``episodes`` consecutive episodes of world ``world`` of ``cfg.seed``'s levels and
    write them to the rerun file ``out``.

    Args:
        policy: see `Policy`.
        actor: the HIVE actor behind ``policy``, if any: its attention weights and command
            norm are logged (`nets.hive.HiveModel.last_attention` / `last_command`).
        max_total_steps: stop after this many steps even if episodes are still running.
        strip: also draw ``frames`` snapshots of the first episode, evenly spaced, to this PNG
            (eval.plots.snapshot_strip).
    """
    import rerun as rr

    if episodes < 1:
        raise ValueError(f"episodes = {episodes} is invalid: it must be >= 1.")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    sim = Sim(cfg, 1, device=device, world_offset=world)
    rec = rr.RecordingStream("hive-torch", recording_id=f"{out.stem}")
    rec.save(str(out))
    L = cfg.arena_half
    rec.log("world/arena", rr.LineStrips2D([[[-L, -L], [L, -L], [L, L], [-L, L], [-L, -L]]], colors=[[68, 68, 68]]),
            static=True)
    if actor is not None:
        actor.reset()
    limit = episodes * cfg.max_steps if max_total_steps is None else max_total_steps
    results, t, ep_index, new_episode = [], 0, 0, True
    obs = TensorDict({"ants": sim.obs, "mask": sim.active}, batch_size=[1])
    first_episode: list[State] = []
    while t < limit and len(results) < episodes:
        st = sim.state
        if not results:
            first_episode.append(st)
        rec.set_time("step", sequence=t)
        if new_episode:
            _log_episode_start(rec, cfg, st, ep_index)
            new_episode = False
        action = policy(obs, st)
        _log_bodies(rec, cfg, st, rays, actor)
        res = sim.step(action)
        obs = TensorDict({"ants": res.obs, "mask": sim.active}, batch_size=[1])
        rec.log("episode/reward", rr.Scalars(float(res.reward[0])))
        done = bool(res.done[0])
        rec.log("episode/progress", rr.Scalars(float(res.final_progress[0]) if done else
                                                float(1 - sim.state.prev_dist[0] / sim.state.level.start_dist[0])))
        t += 1
        if done:
            results.append({"episode": ep_index, "success": bool(res.terminated[0]), "steps": int(res.episode_length[0])})
            ep_index += 1
            new_episode = True
            if actor is not None:
                actor.reset(res.done)
    rec.flush()
    rec.disconnect()
    if strip is not None:
        from eval.plots import snapshot_strip

        picks = np.unique(np.linspace(0, len(first_episode) - 1, max(frames, 1)).round().astype(int)).tolist()
        outcome = (f"success in {results[0]['steps']} steps" if results and results[0]["success"]
                   else "no success" if results else f"first {len(first_episode)} steps")
        snapshot_strip(cfg, [first_episode[i] for i in picks], picks, strip,
                       title=f"level seed {cfg.seed}, world {world}: {outcome}")
    return ReplaySummary(path=str(out), steps=t, episodes=results)


def _log_episode_start(rec, cfg: SimConfig, st: State, index: int) -> None:
    import rerun as rr

    g = cfg.goal_size / 2
    rec.log("episode/index", rr.Scalars(float(index)))
    rec.log("world/goal", rr.Boxes2D(centers=[st.level.goal_pos[:, 0].tolist()], half_sizes=[[g, g]],
                                     colors=[[92, 184, 92]], labels=["goal"]))
    verts = physics.polygon_geometry(st).verts[..., 0].cpu().numpy()  # (2, K, V)
    active = st.level.poly_active[:, 0].cpu().numpy()
    bars = [s for k, s in enumerate(_closed(verts)) if k >= 1 + cfg.num_cubes and active[k]]
    rec.log("world/barriers", rr.LineStrips2D(bars, colors=[[122, 92, 62]], radii=cfg.barrier_thickness / 4))


def _log_bodies(rec, cfg: SimConfig, st: State, rays: bool, actor) -> None:
    import rerun as rr

    geo = physics.polygon_geometry(st)
    strips = _closed(geo.verts[..., 0].cpu().numpy())
    active = st.level.poly_active[:, 0].cpu().numpy()
    rec.log("world/macguffin", rr.LineStrips2D([strips[0]], colors=[[224, 168, 0]], radii=0.08, labels=["MacGuffin"]))
    cubes = [s for k, s in enumerate(strips[1:1 + cfg.num_cubes], start=1) if active[k]]
    rec.log("world/cubes", rr.LineStrips2D(cubes, colors=[[110, 140, 160]], radii=0.05))

    pos = st.ant_pos[..., 0].T.cpu().numpy()  # (A, 2)
    hdir = st.ant_dir[..., 0].T.cpu().numpy()
    ant_on = st.ant_active[:, 0].cpu().numpy()
    weights = None
    if actor is not None and getattr(actor, "last_attention", None) is not None:
        weights = actor.last_attention[0].float().cpu().numpy()
    colors = _attention_colors(weights if weights is not None else ant_on / max(ant_on.sum(), 1), ant_on)
    rec.log("world/ants", rr.Points2D(pos, radii=cfg.ant_radius, colors=colors,
                                      labels=[f"ant {a}" for a in range(len(pos))]))
    rec.log("world/ants/heading", rr.Arrows2D(origins=pos[ant_on], vectors=hdir[ant_on] * cfg.ant_radius * 1.6,
                                              colors=[[255, 255, 255]]))
    if weights is not None:
        rec.log("policy/attention", rr.Scalars(weights.astype(np.float64)))
        cmd = actor.last_command[0].float()
        rec.log("policy/command_norm", rr.Scalars(float(torch.linalg.vector_norm(cmd, dim=-1).mean())))
    if rays:
        dist, _ = lidar_mod.lidar(cfg, st, geo)  # (A, R, 1)
        ux, uy = lidar_mod.ray_directions(cfg, st.ant_dir)
        d = dist[..., 0].clamp(max=cfg.lidar_range).cpu().numpy()
        ux, uy = ux[..., 0].cpu().numpy(), uy[..., 0].cpu().numpy()
        segs = [np.array([p, p + dj * np.array([x, y])]) for a, p in enumerate(pos) if ant_on[a]
                for dj, x, y in zip(d[a], ux[a], uy[a])]
        rec.log("world/rays", rr.LineStrips2D(segs, colors=[[52, 152, 219]], radii=0.02))


def read_entities(path: str | Path) -> dict[str, int]:
    """Entity path -> rows logged, read back from a rerun file with rerun's own reader."""
    from rerun.chunk import RrdReader

    counts: dict[str, int] = {}
    for chunk in RrdReader(Path(path)).stream():
        counts[chunk.entity_path] = counts.get(chunk.entity_path, 0) + chunk.num_rows
    return counts



def read_scalars(path: str | Path, entity: str) -> dict[int, list[float]]:
    """Step -> the values logged as rr.Scalars at ``entity`` (e.g. "episode/reward"), read back."""
    from rerun.chunk import RrdReader

    out: dict[int, list[float]] = {}
    for chunk in RrdReader(Path(path)).stream():
        if chunk.entity_path.strip("/") != entity.strip("/"):
            continue
        rb = chunk.to_record_batch()
        for step, values in zip(rb.column("step").to_pylist(), rb.column("Scalars:scalars").to_pylist()):
            out[step] = values
    return out
