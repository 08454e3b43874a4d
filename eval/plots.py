"""Matplotlib figures (PNG): training curves (the paper's Figure 4), success against team
size, Table 2 as bars, and a strip of snapshots of one episode (the paper's Figure 3)."""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from sim.config import SimConfig  # noqa: E402
from sim.render import draw_world  # noqa: E402
from sim.state import State  # noqa: E402


def read_metrics(run: str | Path) -> list[dict]:
    """The rows of a run's metrics.jsonl (``run`` is the run folder or the file)."""
    path = Path(run)
    path = path / "metrics.jsonl" if path.is_dir() else path
    if not path.is_file():
        raise FileNotFoundError(f"{path} does not exist: give a run folder written by hive.py train "
                                f"(it holds metrics.jsonl) or the metrics file itself.")
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def smooth(values: np.ndarray, window: int) -> np.ndarray:
    """Trailing moving average over ``window`` points (NaNs skipped); window 1 is the identity."""
    if window <= 1:
        return values
    v = np.nan_to_num(values, nan=0.0)
    n = (~np.isnan(values)).astype(float)
    cv, cn = np.cumsum(np.r_[0.0, v]), np.cumsum(np.r_[0.0, n])
    idx = np.arange(1, len(values) + 1)
    lo = np.maximum(idx - window, 0)
    count = cn[idx] - cn[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, (cv[idx] - cv[lo]) / count, np.nan)


def _column(rows: list[dict], key: str) -> np.ndarray:
    return np.array([np.nan if r.get(key) is None else float(r[key]) for r in rows])


def plot_training_curves(runs: list[str | Path], out: str | Path, labels: list[str] | None = None,
                         window: int = 1) -> Path:
    """Reward per step, training success rate and curriculum stage over env-steps, one line
    per run. Training success is the stochastic policy's, at the curriculum's levels."""
    labels = labels or [Path(r).name if Path(r).is_dir() else Path(r).parent.name for r in runs]
    if len(labels) != len(runs):
        raise ValueError(f"{len(labels)} labels given for {len(runs)} runs; give one per run or none.")
    data = [read_metrics(r) for r in runs]
    has_stage = any(any(r.get("curriculum_stage") is not None for r in rows) for rows in data)
    panels = [("reward_per_step", "reward per step"), ("success_rate", "training success rate")]
    if has_stage:
        panels.append(("curriculum_stage", "curriculum stage (1 = paper's levels)"))
    fig, axes = plt.subplots(len(panels), 1, figsize=(9, 2.4 * len(panels)), sharex=True, dpi=120)
    # Up to 20 runs get distinct colours (the default cycle repeats after 10); later runs reuse
    # them dashed.
    colours = plt.get_cmap("tab20" if len(runs) > 10 else "tab10").colors
    for i, (rows, label) in enumerate(zip(data, labels)):
        x = _column(rows, "env_steps")
        for ax, (key, _) in zip(axes, panels):
            ax.plot(x, smooth(_column(rows, key), 1 if key == "curriculum_stage" else window), label=label, lw=1.2,
                    color=colours[i % len(colours)], ls="-" if i < len(colours) else "--")
    for ax, (_, title) in zip(axes, panels):
        ax.set_ylabel(title, fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("env-steps")
    # The legend gets the figure's right fifth, beside the panels, covering none; laid out as
    # part of one axes it would stretch the gaps between the panels to its own height.
    fig.tight_layout(rect=(0, 0, 0.8, 1))
    handles, names = axes[0].get_legend_handles_labels()
    fig.legend(handles, names, fontsize=7, loc="upper left", bbox_to_anchor=(0.8, 0.99))
    return _save(fig, out)


def read_team_size(path: str | Path) -> list[dict]:
    """Rows of `hive.py eval --json` output: one object or {"by_ants": [...]}."""
    obj = json.loads(Path(path).read_text())
    rows = obj["by_ants"] if "by_ants" in obj else [obj]
    return sorted(rows, key=lambda r: r["ants"])


def plot_team_size(results: dict[str, list[dict]], out: str | Path, trained_ants: int | None = 5) -> Path:
    """Success rate against team size, one curve per model (label -> eval rows)."""
    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=120)
    for label, rows in results.items():
        ax.plot([r["ants"] for r in rows], [r["success_rate"] for r in rows], marker="o", label=label)
    if trained_ants:
        ax.axvline(trained_ants, color="gray", ls=":", lw=1, label=f"trained with {trained_ants}")
    ax.set_xlabel("ants")
    ax.set_ylabel("success rate")
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return _save(fig, out)


def plot_table(table: dict, out: str | Path) -> Path:
    """Table 2 (eval.table JSON) as paired bars, ours beside the paper's; the pooling ablation's
    table as bars per pooling, one per team size (`_plot_ablation`)."""
    if table.get("kind", "paper") == "pooling":
        return _plot_ablation(table, out)
    rows = table["rows"]
    x = np.arange(len(rows))
    ours = [r["ours"]["success_rate"] if r["ours"] else np.nan for r in rows]
    paper = [r["paper"]["success_rate"] for r in rows]
    fig, ax = plt.subplots(figsize=(7, 3.5), dpi=120)
    ax.bar(x - 0.2, ours, 0.4, label="ours (this CPU)")
    ax.bar(x + 0.2, paper, 0.4, label="paper (GPU, 1.6e9 steps)", color="#bbbbbb")
    return _finish_bars(fig, ax, x, [r["label"] for r in rows], 7, out)


def _finish_bars(fig, ax, x, labels: list[str], fontsize: int, out: str | Path) -> Path:
    """The bar charts' shared axes: labels broken before their parenthesis, success rate 0-1."""
    ax.set_xticks(x, [label.replace(" (", "\n(") for label in labels], fontsize=fontsize)
    ax.set_ylabel("success rate")
    ax.set_ylim(0, 1)
    ax.legend(fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    return _save(fig, out)


def _plot_ablation(table: dict, out: str | Path) -> Path:
    """A bar per pooling and team size: its success over all its runs' episodes; with one run a
    standard-error whisker, with several (its seeds) a dot per run."""
    from eval.table import pooling_summary, standard_error

    summary = pooling_summary(table)
    sizes = sorted({r["ants"] for r in table["rows"]})
    x, w = np.arange(len(summary)), 0.8 / max(len(sizes), 1)
    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=120)
    for i, a in enumerate(sizes):
        pos = x + (i - (len(sizes) - 1) / 2) * w
        rate = [s["by_ants"][a]["success_rate"] if a in s["by_ants"] else np.nan for s in summary]
        err = [standard_error(s["by_ants"][a]["success_rate"], s["by_ants"][a]["episodes"])
               if a in s["by_ants"] and len(s["runs"]) == 1 else np.nan for s in summary]
        ax.bar(pos, rate, w, yerr=err, capsize=3, label=f"{a} ants")
        runs = [(p, r["ours"]["success_rate"]) for p, s in zip(pos, summary) if len(s["runs"]) > 1
                for r in table["rows"] if r["pooling"] == s["pooling"] and r["ants"] == a and r["ours"]]
        if runs:
            ax.scatter([p for p, _ in runs], [v for _, v in runs], s=10, color="black", zorder=3,
                       label="one run" if i == 0 else None)
    return _finish_bars(fig, ax, x, [s["label"] for s in summary], 8, out)


def snapshot_strip(cfg: SimConfig, states: list[State], steps: list[int], out: str | Path,
                   title: str | None = None) -> Path:
    """One row of top-down snapshots (sim.render.draw_world) of one world, labelled by step."""
    if not states or len(states) != len(steps):
        raise ValueError(f"give one step number per state ({len(states)} states, {len(steps)} steps), at least one.")
    fig, axes = plt.subplots(1, len(states), figsize=(2.6 * len(states), 2.9), dpi=120, squeeze=False)
    for ax, st, t in zip(axes[0], states, steps):
        draw_world(ax, cfg, st, 0, title=f"step {t}")
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return _save(fig, out)


def _save(fig, out: str | Path) -> Path:
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)
    return out
