"""Do the ants use their team's command? The protocol played three ways per checkpoint: with the
team's own command, with another world's (shuffled) and with the mean over the worlds, paired
level by level (McNemar's z against the own command).

    python scripts/command_test.py --out results/eval/command NAME=CHECKPOINT [NAME=CHECKPOINT ...]

A team that ignores its command plays exactly as well without it; one that uses it loses when it
acts on another level's ('shuffled': world b's ants get world b - 1's command at each step, the
commands' spread kept) or on none in particular ('mean': the average command of the step).
`eval.policies.intervene_command` does the rewriting. Writes per-episode files
NAME-KIND_antsA_episodes.jsonl and one summary line per checkpoint to summary.jsonl (rewritten) under --out,
and prints a markdown table. HIVE checkpoints with pooling only.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from eval.policies import COMMANDS  # noqa: E402
from eval.protocol import evaluate_checkpoint, write_rows  # noqa: E402
from scripts.paired import paired  # noqa: E402


def command_test(name: str, ckpt: str, out: Path, ants: list[int], episodes: int, seed: int,
                 compile: bool = True) -> dict:
    """One checkpoint at each team size and command: success rates and z against 'own'. Each team
    size plays in a world of its own size, as `hive.py eval --ants A` does, so 'own' is the
    protocol's figure to the episode."""
    row: dict = {"name": name, "checkpoint": ckpt, "episodes": episodes, "seed": seed}
    for A in ants:
        files = {}
        for kind in COMMANDS:
            r, ep = evaluate_checkpoint(ckpt, A, episodes, seed, compile=compile, progress=False, command=kind)
            files[kind] = out / f"{name}-{kind}_ants{A}_episodes.jsonl"
            write_rows(files[kind], ep.to_rows())
            row[f"{kind}_{A}"] = r["success_rate"]
        for kind in COMMANDS[1:]:
            row[f"z_{kind}_{A}"] = paired(files["own"], files[kind])["all"]["z"]  # > 0: own solves more
    return row


def markdown(rows: list[dict], ants: list[int]) -> str:
    head = ["checkpoint"] + [f"{kind}, {A} ants" for A in ants for kind in COMMANDS]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [f"`{r['name']}`"]
        for A in ants:
            cells.append(f"{r[f'own_{A}']:.3f}")
            cells += [f"{r[f'{kind}_{A}']:.3f} (z = {r[f'z_{kind}_{A}']:.1f})" for kind in COMMANDS[1:]]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("checkpoints", nargs="+", metavar="NAME=CHECKPOINT")
    p.add_argument("--out", required=True, help="folder for the per-episode files and summary.jsonl")
    p.add_argument("--ants", default="5,8", help="team sizes, comma-separated (default 5,8)")
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--seed", type=int, default=5)
    p.add_argument("--no-compile", action="store_true", help="do not compile the simulation step")
    args = p.parse_args()
    pairs = []
    for item in args.checkpoints:
        name, eq, ckpt = item.partition("=")
        if not eq or not name or not ckpt:
            raise SystemExit(f"error: {item!r} is not NAME=CHECKPOINT (a label, '=', a checkpoint path).")
        pairs.append((name, ckpt))
    try:
        ants = [int(a) for a in args.ants.split(",")]
    except ValueError:
        raise SystemExit(f"error: --ants {args.ants!r} is not a comma-separated list of team sizes.") from None
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.jsonl").write_text("")  # this run's checkpoints only
    rows = []
    for name, ckpt in pairs:
        try:
            row = command_test(name, ckpt, out, ants, args.episodes, args.seed, compile=not args.no_compile)
        except (OSError, ValueError) as e:
            raise SystemExit(f"error: {name}: {e}")
        rows.append(row)
        with open(out / "summary.jsonl", "a") as f:
            f.write(json.dumps(row) + "\n")
        print(json.dumps(row), file=sys.stderr, flush=True)
    print(markdown(rows, ants))


if __name__ == "__main__":
    main()
