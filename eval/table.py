"""The paper's Table 2: the three models at 5 ants, the two HIVE models zero-shot at 8, with
the paper's numbers beside ours (markdown and JSON)."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Callable

from ppo.checkpoint import CheckpointError, configs, load_checkpoint

PAPER = (
    # key, row label, model, ants, success rate, worlds completed, avg. time left (REFERENCE.md)
    ("mlp-5", "baseline MLP (5 ants)", "mlp", 5, 0.00, 0, 0.0000),
    ("hive-5", "non-recurrent (5 ants)", "hive", 5, 0.89, 892, 0.6961),
    ("hive-8", "non-recurrent (8 ants, zero-shot)", "hive", 8, 0.86, 863, 0.7101),
    ("hive-lstm-5", "recurrent (5 ants)", "hive-lstm", 5, 0.73, 731, 0.5896),
    ("hive-lstm-8", "recurrent (8 ants, zero-shot)", "hive-lstm", 8, 0.68, 676, 0.6120),
)
PAPER_EPISODES = 1000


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


def build_table(paths: list[str], episodes: int, seed: int, evaluate: Callable[[str, int], dict],
                previous: dict | None = None) -> dict:
    """Evaluate each row whose model has a checkpoint among ``paths``.

    Args:
        evaluate: (checkpoint, ants) -> the protocol's summary (eval.protocol.evaluate_checkpoint).
        previous: an earlier table (this function's output); a row of it is kept instead of
            evaluated again when its checkpoint has the same SHA-256 and the table the same
            episodes and seed (the protocol is deterministic: greedy actions, seeded levels).
    """
    ckpts = checkpoints_by_model(paths)
    sha = {model: file_sha256(p) for model, p in ckpts.items()}
    old = {}
    if previous is not None and previous.get("episodes") == episodes and previous.get("seed") == seed:
        old = {r["key"]: r for r in previous.get("rows", []) if r.get("ours") and r.get("checkpoint_sha256")}
    rows = []
    for key, label, model, ants, success, completed, time_left in PAPER:
        ours, reused = None, False
        if model in ckpts:
            if key in old and old[key]["checkpoint_sha256"] == sha[model]:
                ours, reused = old[key]["ours"], True
            else:
                r = evaluate(ckpts[model], ants)
                ours = {k: r[k] for k in ("success_rate", "completed", "episodes", "avg_time_left")}
        rows.append({"key": key, "label": label, "model": model, "ants": ants, "checkpoint": ckpts.get(model),
                     "checkpoint_sha256": sha.get(model), "reused": reused,
                     "ours": ours, "paper": {"success_rate": success, "completed": completed,
                                             "episodes": PAPER_EPISODES, "avg_time_left": time_left}})
    return {"episodes": episodes, "seed": seed, "rows": rows}


def to_markdown(table: dict) -> str:
    lines = ["| model | success | worlds | avg. time left | paper: success | worlds | avg. time left |",
             "|---|---|---|---|---|---|---|"]
    for row in table["rows"]:
        o, p = row["ours"], row["paper"]
        ours = (f"{o['success_rate']:.2f} | {o['completed']} / {o['episodes']} | {o['avg_time_left']:.4f}"
                if o else "not trained | |")
        lines.append(f"| {row['label']} | {ours} | {p['success_rate']:.2f} | {p['completed']} / {p['episodes']} "
                     f"| {p['avg_time_left']:.4f} |")
    return "\n".join(lines) + "\n"


def write_table(table: dict, out: str | Path) -> tuple[Path, Path]:
    """Write ``out``.md and ``out``.json; return both paths."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    md, js = out.with_suffix(".md"), out.with_suffix(".json")
    head = (f"Table 2: {table['episodes']} held-out episodes of up to 1000 steps per row (evaluation seed "
            f"{table['seed']}), greedy actions; the paper's numbers are over 1000 episodes.\n\n")
    md.write_text(head + to_markdown(table))
    js.write_text(json.dumps(table, indent=2) + "\n")
    return md, js
