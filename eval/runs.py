"""One row per training run, read from its folder (metrics.jsonl, config.json, command.txt):
its budget, wall time, when the curriculum reached the paper's levels and the training
success at the end. The README's table of runs is this module's markdown."""

from __future__ import annotations

import json
from pathlib import Path

from eval.plots import read_metrics
from ppo.config import PPOConfig
from sim.config import SimConfig

RUNS_WIDTH = 64
"""The HIVE width of our runs (the Makefile's WIDTH); the table names any other width."""


def summarize_run(run: str | Path, last: int = 100) -> dict:
    """Summary of one run folder; training success is over its ``last`` iterations, weighted by
    the episodes that ended in each."""
    if last < 1:
        raise ValueError(f"last ({last}) must be >= 1.")
    run = Path(run)
    rows = read_metrics(run)
    if not rows:
        raise ValueError(f"{run / 'metrics.jsonl'} has no rows yet: the run has not finished an iteration.")
    cfg_path, cmd_path = run / "config.json", run / "command.txt"
    cfg = json.loads(cfg_path.read_text()) if cfg_path.is_file() else {}
    model = cfg.get("model", {})
    tail = rows[-last:]
    episodes = sum(r["episodes"] for r in tail)
    successes = sum(round(r["success_rate"] * r["episodes"]) for r in tail if r["episodes"])
    stds = [r["policy_std"] for r in tail if r.get("policy_std") is not None]
    # the first iteration played on the paper's levels; an early run logged the stage as goal_distance_scale
    stage = lambda r: r.get("curriculum_stage", r.get("goal_distance_scale", 1.0))  # noqa: E731
    full = next((r for r in rows if stage(r) >= 1.0), None)
    end = rows[-1]
    return {
        "run": run.name,
        "model": model.get("model"),
        "pooling": model.get("pooling"),
        "max_std": model.get("max_std"),
        "action_dist": model.get("action_dist"),
        "width": model.get("width"),
        "gamma": cfg.get("ppo", {}).get("gamma"),
        "entropy_coef": cfg.get("ppo", {}).get("entropy_coef"),
        "schedule": cfg.get("ppo", {}).get("schedule"),
        "learning_rate": cfg.get("ppo", {}).get("learning_rate"),
        "worlds": cfg.get("worlds"),
        "curriculum_start": cfg.get("curriculum", {}).get("start"),
        "progress_distance": cfg.get("sim", {}).get("progress_distance"),
        "blocking_barrier": cfg.get("sim", {}).get("blocking_barrier"),
        "lidar_range": cfg.get("sim", {}).get("lidar_range"),
        "barrier_memory": cfg.get("sim", {}).get("barrier_memory"),
        "plain_command": model.get("plain_command"),
        "command_negative_slope": model.get("command_negative_slope"),
        "guide": cfg.get("guide"),
        "init_from": (cfg.get("init_from") or {}).get("path"),
        "steps_per_env": cfg.get("ppo", {}).get("steps_per_env"),
        "iterations": end["iteration"] + 1,
        "planned_iterations": cfg.get("iterations"),
        "env_steps": end["env_steps"],
        "wall_s": end["wall_s"],
        "env_steps_per_s": end["env_steps"] / end["wall_s"] if end["wall_s"] else None,
        "full_levels_at_env_steps": None if full is None else full["env_steps"],
        "last_iterations": len(tail),
        "last_episodes": episodes,
        "last_success_rate": successes / episodes if episodes else None,
        "last_policy_std": sum(stds) / len(stds) if stds else None,
        "command": cmd_path.read_text().splitlines()[0] if cmd_path.is_file() else None,
    }


def runs_markdown(summaries: list[dict]) -> str:
    """The runs as a markdown table."""
    def num(x, fmt):
        return "-" if x is None else format(x, fmt)

    lines = ["| run | model | worlds x steps | iterations | env-steps | wall time | env-steps/s | paper's levels from | "
             "training success (last its) | policy std (mean, last its) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for s in summaries:
        pooling = "no pooling" if s["pooling"] == "none" else f"{s['pooling']} pooling"
        model = s["model"] if s["pooling"] in (None, "attention") else f"{s['model']}, {pooling}"
        if s["model"] != "mlp" and s.get("width") not in (None, RUNS_WIDTH):  # the MLP's width is per ant
            model += f", width {s['width']}"
        if s.get("plain_command"):
            model += ", plain command"
        if s.get("command_negative_slope"):
            model += f", leaky command {s['command_negative_slope']:g}"
        if s["max_std"] is not None:
            model += f", std <= {s['max_std']:g}"
        if s.get("action_dist") == "discrete":
            model += ", discrete actions"
        if s.get("gamma") not in (None, PPOConfig.gamma):
            model += f", gamma {s['gamma']:g}"
        if s.get("entropy_coef") not in (None, PPOConfig.entropy_coef):
            model += f", entropy {s['entropy_coef']:g}"
        if s.get("schedule") == "fixed":  # an adaptive rate's starting value says little, so it is not shown
            model += f", fixed lr {s['learning_rate']:g}"
        if s.get("curriculum_start") == 1:
            model += ", no curriculum"
        if s.get("progress_distance") == "path":
            model += ", path progress"
        if s.get("blocking_barrier"):
            model += f", blocking barrier {s['blocking_barrier']:g}"
        if s.get("lidar_range") not in (None, SimConfig.lidar_range):
            model += f", LiDAR range {s['lidar_range']:g}"
        if s.get("barrier_memory"):
            model += ", barrier memory"
        guide = s.get("guide") or {}
        if guide.get("teacher", "none") != "none":
            what = " (move)" if guide.get("imitate") == "move" else ""
            model += f", guided by the {guide['teacher']}{what} at {guide['learning_rate']:g}"
        if s.get("init_from"):
            model += f", from {Path(s['init_from']).parent.name or s['init_from']}"
        its = f"{s['iterations']:,}" + (f" / {s['planned_iterations']:,}" if s["planned_iterations"] else "")
        full = "never" if s["full_levels_at_env_steps"] is None else f"{s['full_levels_at_env_steps'] / 1e6:.1f}M"
        batch = "-" if s.get("worlds") is None else f"{s['worlds']} x {s['steps_per_env']}"
        lines.append(f"| {s['run']} | {model} | {batch} | {its} | {s['env_steps'] / 1e6:.2f}M | {s['wall_s'] / 60:.0f} min | "
                     f"{num(s['env_steps_per_s'], ',.0f')} | {full} | {num(s['last_success_rate'], '.2f')} "
                     f"({s['last_iterations']}) | {num(s['last_policy_std'], '.1f')} |")
    return "\n".join(lines) + "\n"


def windowed_success(run: str | Path, window: int) -> list[dict]:
    """Training success of a run over windows of ``window`` iterations (iterations 0 to
    window - 1, window to 2 window - 1, ...; the last one may be cut short), weighted by the
    episodes that ended in each iteration: how two seeds or recipes compare along the way,
    which one number at the end does not say."""
    if window < 1:
        raise ValueError(f"window ({window}) must be >= 1.")
    groups: dict[int, list[dict]] = {}
    for r in read_metrics(Path(run)):
        groups.setdefault(r["iteration"] // window, []).append(r)
    out: list[dict] = []
    for k in sorted(groups):
        part = groups[k]
        episodes = sum(r["episodes"] for r in part)
        successes = sum(round(r["success_rate"] * r["episodes"]) for r in part if r["episodes"])
        out.append({"first_iteration": k * window, "last_iteration": max(r["iteration"] for r in part),
                    "env_steps": max(r["env_steps"] for r in part), "episodes": episodes,
                    "success_rate": successes / episodes if episodes else None})
    return out


def windows_markdown(runs: dict[str, list[dict]], window: int) -> str:
    """Runs' windowed training success side by side, one row per window of ``window``
    iterations; a cell is '-' where a run has no episodes in the window, and names the last
    iteration where the run stopped inside it."""
    names = list(runs)
    by_start = {name: {w["first_iteration"]: w for w in rows} for name, rows in runs.items()}
    starts = sorted({s for rows in by_start.values() for s in rows})
    lines = ["| iterations | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for start in starts:
        cells = []
        for name in names:
            w = by_start[name].get(start)
            if w is None or w["success_rate"] is None:
                cells.append("-")
                continue
            cut = "" if w["last_iteration"] == start + window - 1 else f" (to {w['last_iteration']:,})"
            cells.append(f"{w['success_rate']:.3f}{cut}")
        lines.append(f"| {start:,}-{start + window - 1:,} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
