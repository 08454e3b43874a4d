"""The paper's Table 2: the three models at 5 ants, the two HIVE models zero-shot at 8, with
the paper's numbers beside ours; and the pooling ablation: the non-recurrent model with each
pooling at 5 and 8 ants (markdown and JSON). Both are built from protocol evaluations, and a
row whose checkpoint is unchanged is reused instead of evaluated again."""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path
from typing import Callable

from nets.pooling import POOLINGS
from ppo.checkpoint import CheckpointError, configs, load_checkpoint

PAPER = (
    # key, row label, model, ants, success rate, worlds completed, avg. time left (`../shared/REFERENCE.md`)
    ("mlp-5", "baseline MLP (5 ants)", "mlp", 5, 0.00, 0, 0.0000),
    ("hive-5", "non-recurrent (5 ants)", "hive", 5, 0.89, 892, 0.6961),
    ("hive-8", "non-recurrent (8 ants, zero-shot)", "hive", 8, 0.86, 863, 0.7101),
    ("hive-lstm-5", "recurrent (5 ants)", "hive-lstm", 5, 0.73, 731, 0.5896),
    ("hive-lstm-8", "recurrent (8 ants, zero-shot)", "hive-lstm", 8, 0.68, 676, 0.6120),
)
PAPER_EPISODES = 1000

# The pooling ablation (issue 5): row labels of nets.pooling's poolings, and its team sizes.
POOLING_LABELS = {"attention": "attention (HIVE)", "mean": "mean (CommNet)", "max": "max",
                  "none": "none (no communication)"}
ABLATION_ANTS = (5, 8)


def checkpoints_by_model(paths: list[str]) -> dict[str, str]:
    """{model kind: checkpoint}; one checkpoint per kind (hive, hive-lstm, mlp)."""
    found: dict[str, str] = {}
    for p in paths:
        kind = configs(load_checkpoint(p))[0].model
        if kind in found:
            raise CheckpointError(f"--runs has two {kind} checkpoints ({found[kind]} and {p}); give one per model.")
        found[kind] = p
    return found


def file_sha256(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes: what identifies a checkpoint when rows are reused."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def checkpoints_by_pooling(paths: list[str]) -> dict[str, tuple[str, int]]:
    """{pooling: (checkpoint, training env-steps)} of non-recurrent HIVE checkpoints, one per pooling."""
    found: dict[str, tuple[str, int]] = {}
    for p in paths:
        ckpt = load_checkpoint(p)
        model = configs(ckpt)[0]
        if model.model != "hive":
            raise CheckpointError(f"the pooling ablation compares non-recurrent HIVE checkpoints; {p} is a "
                                  f"{model.model} checkpoint.")
        if model.pooling in found:
            raise CheckpointError(f"--runs has two {model.pooling}-pooling checkpoints ({found[model.pooling][0]} "
                                  f"and {p}); give one per pooling.")
        found[model.pooling] = (p, int(ckpt["infos"]["hive"].get("env_steps", 0)))
    return found


def _reusable(previous: dict | None, kind: str, episodes: int, seed: int) -> dict[str, dict]:
    """The rows of an earlier table of this kind, episodes and seed that may be kept, by key."""
    if previous is None or previous.get("kind", "paper") != kind or previous.get("episodes") != episodes \
            or previous.get("seed") != seed:
        return {}
    return {r["key"]: r for r in previous.get("rows", []) if r.get("ours") and r.get("checkpoint_sha256")}


def _ours(key: str, ckpt: str, sha: str, ants: int, old: dict[str, dict],
          evaluate: Callable[[str, int], dict]) -> tuple[dict, bool]:
    """(our result for one row, whether it was kept from ``old``)."""
    if key in old and old[key]["checkpoint_sha256"] == sha:
        return old[key]["ours"], True
    r = evaluate(ckpt, ants)
    return {k: r[k] for k in ("success_rate", "completed", "episodes", "avg_time_left")}, False


def build_table(paths: list[str], episodes: int, seed: int, evaluate: Callable[[str, int], dict],
                previous: dict | None = None) -> dict:
    """Table 2: evaluate each row whose model has a checkpoint among ``paths``.

    Args:
        evaluate: (checkpoint, ants) -> the protocol's summary (eval.protocol.evaluate_checkpoint).
        previous: an earlier table (this function's output); a row of it is kept instead of
            evaluated again when its checkpoint has the same SHA-256 and the table the same
            episodes and seed (the protocol is deterministic: greedy actions, seeded levels).
    """
    ckpts = checkpoints_by_model(paths)
    sha = {model: file_sha256(p) for model, p in ckpts.items()}
    old = _reusable(previous, "paper", episodes, seed)
    rows = []
    for key, label, model, ants, success, completed, time_left in PAPER:
        ours, reused = _ours(key, ckpts[model], sha[model], ants, old, evaluate) if model in ckpts else (None, False)
        rows.append({"key": key, "label": label, "model": model, "ants": ants, "checkpoint": ckpts.get(model),
                     "checkpoint_sha256": sha.get(model), "reused": reused,
                     "ours": ours, "paper": {"success_rate": success, "completed": completed,
                                             "episodes": PAPER_EPISODES, "avg_time_left": time_left}})
    return {"kind": "paper", "episodes": episodes, "seed": seed, "rows": rows}


def build_ablation(paths: list[str], episodes: int, seed: int, evaluate: Callable[[str, int], dict],
                   previous: dict | None = None) -> dict:
    """The pooling ablation: each pooling with a checkpoint among ``paths`` (non-recurrent HIVE,
    one per pooling) at 5 ants and zero-shot at 8; arguments as for ``build_table``."""
    ckpts = checkpoints_by_pooling(paths)
    sha = {pooling: file_sha256(p) for pooling, (p, _) in ckpts.items()}
    old = _reusable(previous, "pooling", episodes, seed)
    rows = []
    for pooling in POOLINGS:
        ckpt, env_steps = ckpts.get(pooling, (None, None))
        for ants in ABLATION_ANTS:
            key = f"{pooling}-{ants}"
            ours, reused = _ours(key, ckpt, sha[pooling], ants, old, evaluate) if ckpt else (None, False)
            rows.append({"key": key, "label": POOLING_LABELS[pooling], "pooling": pooling, "ants": ants, "checkpoint": ckpt,
                         "checkpoint_sha256": sha.get(pooling), "env_steps": env_steps, "reused": reused,
                         "ours": ours})
    return {"kind": "pooling", "episodes": episodes, "seed": seed, "rows": rows}


def standard_error(rate: float, episodes: int) -> float:
    """The binomial standard error of a success rate measured over ``episodes`` episodes."""
    return math.sqrt(rate * (1.0 - rate) / episodes)


def to_markdown(table: dict) -> str:
    if table.get("kind", "paper") == "pooling":
        return _ablation_markdown(table)
    lines = ["| model | success | worlds | avg. time left | paper: success | worlds | avg. time left |",
             "|---|---|---|---|---|---|---|"]
    for row in table["rows"]:
        o, p = row["ours"], row["paper"]
        ours = (f"{o['success_rate']:.2f} | {o['completed']} / {o['episodes']} | {o['avg_time_left']:.4f}"
                if o else "not trained | |")
        lines.append(f"| {row['label']} | {ours} | {p['success_rate']:.2f} | {p['completed']} / {p['episodes']} "
                     f"| {p['avg_time_left']:.4f} |")
    return "\n".join(lines) + "\n"


def _ablation_markdown(table: dict) -> str:
    """One line per pooling (build_ablation's rows come grouped by pooling, team sizes in
    order): its training budget, then success (with its standard error), worlds completed and
    time left at each team size."""
    head = "| pooling | env-steps |" + "".join(f" {a} ants: success | worlds | avg. time left |" for a in ABLATION_ANTS)
    lines = [head, "|---|---|" + "---|---|---|" * len(ABLATION_ANTS)]
    rows = table["rows"]
    for i in range(0, len(rows), len(ABLATION_ANTS)):
        group = rows[i:i + len(ABLATION_ANTS)]
        if group[0]["ours"] is None:
            lines.append(f"| {group[0]['label']} | not trained |" + " | | |" * len(group))
            continue
        cells = "".join(f" {o['success_rate']:.2f} ± {standard_error(o['success_rate'], o['episodes']):.2f} "
                        f"| {o['completed']} / {o['episodes']} | {o['avg_time_left']:.4f} |"
                        for o in (r["ours"] for r in group))
        lines.append(f"| {group[0]['label']} | {group[0]['env_steps'] / 1e6:.2f}M |" + cells)
    return "\n".join(lines) + "\n"


def write_table(table: dict, out: str | Path) -> tuple[Path, Path]:
    """Write ``out``.md and ``out``.json; return both paths."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    md, js = out.with_suffix(".md"), out.with_suffix(".json")
    if table.get("kind", "paper") == "pooling":
        head = (f"Pooling ablation: the non-recurrent model with each pooling, {table['episodes']} held-out "
                f"episodes of up to 1000 steps per cell (evaluation seed {table['seed']}), greedy actions, "
                f"zero-shot at a team size a model was not trained with; ± is the binomial standard error.\n\n")
    else:
        head = (f"Table 2: {table['episodes']} held-out episodes of up to 1000 steps per row (evaluation seed "
                f"{table['seed']}), greedy actions; the paper's numbers are over 1000 episodes.\n\n")
    md.write_text(head + to_markdown(table))
    js.write_text(json.dumps(table, indent=2) + "\n")
    return md, js
