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

from eval.seeds import compare_seeds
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


def checkpoints_by_pooling(paths: list[str]) -> dict[str, list[tuple[str, int, str, int | None]]]:
    """{pooling: [(checkpoint, training env-steps, SHA-256, training seed), ...]} of non-recurrent HIVE
    checkpoints, in the order given; several checkpoints of one pooling are its seeds (runs of
    one recipe)."""
    found: dict[str, list[tuple[str, int, str, int | None]]] = {}
    seen: dict[str, str] = {}
    for p in paths:
        ckpt = load_checkpoint(p)
        model = configs(ckpt)[0]
        if model.model != "hive":
            raise CheckpointError(f"the pooling ablation compares non-recurrent HIVE checkpoints; {p} is a "
                                  f"{model.model} checkpoint.")
        sha = file_sha256(p)
        if sha in seen:
            raise CheckpointError(f"--runs has the same checkpoint twice ({seen[sha]} and {p}); give each run once.")
        seen[sha] = p
        info = ckpt["infos"]["hive"]
        found.setdefault(model.pooling, []).append((p, int(info.get("env_steps", 0)), sha, info.get("seed")))
    return found


def run_label(path: str | Path) -> str:
    """A checkpoint's short name in tables: its run folder and file, e.g. live-max/latest.pt."""
    path = Path(path)
    return f"{path.parent.name}/{path.name}" if path.parent.name else path.name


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
    """The pooling ablation: each pooling with checkpoints among ``paths`` (non-recurrent HIVE;
    one or several per pooling, its seeds) at 5 ants and zero-shot at 8; arguments as for
    ``build_table``, except that an earlier row is kept by its checkpoint's SHA-256 and team
    size, whatever its position. Row keys are ``pooling-ants`` for a pooling's first
    checkpoint and ``pooling-k-ants`` for its k-th (k >= 2); each row names the training seed
    its checkpoint was trained with (``train_seed``), which pairs runs across poolings."""
    ckpts = checkpoints_by_pooling(paths)
    old = {}
    for r in _reusable(previous, "pooling", episodes, seed).values():
        old.setdefault(f"{r['checkpoint_sha256']}-{r['ants']}", r)
    rows = []
    for pooling in POOLINGS:
        runs = ckpts.get(pooling) or [(None, None, None, None)]
        for k, (ckpt, env_steps, sha, train_seed) in enumerate(runs):
            for ants in ABLATION_ANTS:
                key = f"{pooling}-{ants}" if k == 0 else f"{pooling}-{k + 1}-{ants}"
                ours, reused = _ours(f"{sha}-{ants}", ckpt, sha, ants, old, evaluate) if ckpt else (None, False)
                rows.append({"key": key, "label": POOLING_LABELS[pooling], "pooling": pooling, "ants": ants,
                             "checkpoint": ckpt, "checkpoint_sha256": sha, "env_steps": env_steps,
                             "train_seed": train_seed, "reused": reused, "ours": ours})
    return {"kind": "pooling", "episodes": episodes, "seed": seed, "rows": rows}


def pooling_summary(table: dict) -> list[dict]:
    """Per pooling with at least one evaluated checkpoint, in the table's order: its runs and,
    per team size, the success rate over all its runs' episodes (its seeds' mean, as every run
    plays the same episodes), the average time left over them, and the lowest and highest
    single run's success rate."""
    out: dict[str, dict] = {}
    for r in table["rows"]:
        if r["ours"] is None:
            continue
        s = out.setdefault(r["pooling"], {"pooling": r["pooling"], "label": r["label"], "runs": [], "by_ants": {}})
        if r["checkpoint"] not in s["runs"]:
            s["runs"].append(r["checkpoint"])
        a = s["by_ants"].setdefault(r["ants"], {"completed": 0, "episodes": 0, "time_left": 0.0, "rates": []})
        a["completed"] += r["ours"]["completed"]
        a["episodes"] += r["ours"]["episodes"]
        a["time_left"] += r["ours"]["avg_time_left"] * r["ours"]["episodes"]
        a["rates"].append(r["ours"]["success_rate"])
    for s in out.values():
        for a in s["by_ants"].values():
            a["success_rate"] = a["completed"] / a["episodes"]
            a["avg_time_left"] = a.pop("time_left") / a["episodes"]
            rates = a.pop("rates")
            a["lowest"], a["highest"] = min(rates), max(rates)
    return list(out.values())


def seed_comparison(table: dict, reference: str = "attention") -> dict[int, list[dict]]:
    """{team size: eval.seeds.compare_seeds of each pooling's runs against ``reference``'s},
    each run's success rate one sample, paired by the training seed in its checkpoint; {}
    unless ``reference`` and some other pooling were evaluated and one of them has two runs."""
    runs: dict[int, dict[str, list]] = {}
    for r in table["rows"]:
        if r["ours"] is not None:
            runs.setdefault(r["ants"], {}).setdefault(r["pooling"], []).append(
                (r.get("train_seed"), r["ours"]["success_rate"]))
    out = {}
    for ants, by_pooling in runs.items():
        if reference in by_pooling and len(by_pooling) > 1 and max(map(len, by_pooling.values())) > 1:
            out[ants] = compare_seeds(by_pooling, reference)
    return out


def _seeds_markdown(table: dict, reference: str = "attention") -> str:
    """The across-seeds table (``seed_comparison``) with a sentence on how to read it; "" when
    there is nothing to compare."""
    comparison = seed_comparison(table, reference)
    if not comparison:
        return ""

    def test(c: dict | None, extra: str) -> str:
        if c is None:
            return " | |"
        lo, hi = c["interval"]
        return f" {signed(c['t'], 2)} ({extra}) | {signed(lo)} to {signed(hi)} |"

    lines = ["", f"Across seeds, each run's success rate one sample: a pooling's runs' mean ± their standard "
             f"deviation; the difference of means from {POOLING_LABELS[reference]} (positive where the pooling "
             f"does better), Welch's t over all runs (degrees of freedom) and the paired t over the training "
             f"seeds both have (how many), each with its 95% interval from Student's t.", "",
             "| pooling | ants | runs | mean ± sd | difference | Welch's t (df) | 95% interval | paired t (seeds) "
             "| 95% interval |", "|---|---|---|---|---|---|---|---|---|"]
    for ants in ABLATION_ANTS:
        for c in comparison.get(ants, []):
            sd = f" ± {c['sd']:.3f}" if c["sd"] is not None else ""
            row = f"| {POOLING_LABELS[c['name']]} | {ants} | {c['runs']} | {c['mean']:.3f}{sd} |"
            if c["name"] == reference:
                lines.append(row + " | | | | |")
                continue
            w, p = c["welch"], c["paired"]
            lines.append(row + f" {signed(c['difference'])} |" + test(w, f"{w['df']:.1f}" if w else "")
                         + test(p, str(p["n"]) if p else ""))
    return "\n".join(lines) + "\n"


def signed(x: float, digits: int = 3) -> str:
    """``x`` with its sign, to ``digits`` places; one that rounds to zero has none (0.000, not -0.000)."""
    text = f"{x:+.{digits}f}"
    return text[1:] if float(text) == 0 else text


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
    time left at each team size. With several runs of a pooling (its seeds), one line per run,
    named, with three decimals, then a line for the pooling over its runs: the success rate
    over all their episodes with the lowest and highest run's."""
    rows = table["rows"]
    groups = [rows[i:i + len(ABLATION_ANTS)] for i in range(0, len(rows), len(ABLATION_ANTS))]
    summary = {s["pooling"]: s for s in pooling_summary(table)}
    seeds = any(len(s["runs"]) > 1 for s in summary.values())
    sizes = "".join(f" {a} ants: success | worlds | avg. time left |" for a in ABLATION_ANTS)
    if not seeds:
        lines = ["| pooling | env-steps |" + sizes, "|---|---|" + "---|---|---|" * len(ABLATION_ANTS)]
    else:
        lines = ["| pooling | run | env-steps |" + sizes, "|---|---|---|" + "---|---|---|" * len(ABLATION_ANTS)]
    for i, group in enumerate(groups):
        first = group[0]
        run = "" if not seeds else f" {run_label(first['checkpoint'])} |" if first["checkpoint"] else " |"
        if first["ours"] is None:
            lines.append(f"| {first['label']} |{run} not trained |" + " | | |" * len(group))
            continue
        d = 3 if seeds else 2
        cells = "".join(f" {o['success_rate']:.{d}f} ± {standard_error(o['success_rate'], o['episodes']):.{d}f} "
                        f"| {o['completed']} / {o['episodes']} | {o['avg_time_left']:.4f} |"
                        for o in (r["ours"] for r in group))
        lines.append(f"| {first['label']} |{run} {first['env_steps'] / 1e6:.2f}M |" + cells)
        last_of_pooling = i + 1 == len(groups) or groups[i + 1][0]["pooling"] != first["pooling"]
        s = summary[first["pooling"]]
        if seeds and last_of_pooling and len(s["runs"]) > 1:
            cells = "".join(f" **{a['success_rate']:.3f}** ({a['lowest']:.3f}-{a['highest']:.3f}) "
                            f"| {a['completed']} / {a['episodes']} | {a['avg_time_left']:.4f} |"
                            for a in (s["by_ants"][n] for n in ABLATION_ANTS))
            lines.append(f"| **{first['label']}, {len(s['runs'])} runs** | all | |" + cells)
    return "\n".join(lines) + "\n" + _seeds_markdown(table)


def write_table(table: dict, out: str | Path) -> tuple[Path, Path]:
    """Write ``out``.md and ``out``.json; return both paths."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    md, js = out.with_suffix(".md"), out.with_suffix(".json")
    if table.get("kind", "paper") == "pooling":
        head = (f"Pooling ablation: the non-recurrent model with each pooling, {table['episodes']} held-out "
                f"episodes of up to 1000 steps per cell (evaluation seed {table['seed']}), greedy actions, "
                f"zero-shot at a team size a model was not trained with; ± is the binomial standard error.")
        if any(len(p["runs"]) > 1 for p in pooling_summary(table)):
            head += (" A pooling with several runs (its seeds) has one line per run, then a bold line: its success "
                     "over all its runs' episodes (their mean), with the lowest and highest run's in brackets.")
        head += "\n\n"
    else:
        head = (f"Table 2: {table['episodes']} held-out episodes of up to 1000 steps per row (evaluation seed "
                f"{table['seed']}), greedy actions; the paper's numbers are over 1000 episodes.\n\n")
    md.write_text(head + to_markdown(table))
    js.write_text(json.dumps(table, indent=2) + "\n")
    return md, js
