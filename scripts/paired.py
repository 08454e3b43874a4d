"""Two evaluations of the same levels, paired level by level (McNemar's test).

    python scripts/paired.py results/eval/A_episodes.jsonl results/eval/B_episodes.jsonl [--json]

Reads the per-episode files that `hive.py eval --out` writes (one JSON line per world:
`world`, `success`, `start_blocked`, ...), joins them by world, and counts the levels that
only A solves (b) and only B solves (c). McNemar's z = (b - c) / sqrt(b + c) says how many
standard errors A's success rate is above B's on these levels (|z| > 2: a difference; the
two rates' own binomial errors overstate the noise of a paired difference). The same split
by whether the MacGuffin's straight line to the goal is blocked by a barrier (`open`,
`blocked`), where the files carry `start_blocked`. Where the files carry `steps`, also the
mean episode length of each on the levels both solve (`steps_both`: which one is faster where
both succeed).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path


def read_episodes(path: str | Path) -> dict[int, dict]:
    """World id -> episode row; a file that repeats a world or lacks a field is refused."""
    rows: dict[int, dict] = {}
    for n, line in enumerate(Path(path).read_text().splitlines(), 1):
        if not line.strip():
            continue
        row = json.loads(line)
        if "world" not in row or "success" not in row:
            raise ValueError(f"{path}, line {n}: an episode row needs 'world' and 'success' (hive.py eval --out).")
        if row["world"] in rows:
            raise ValueError(f"{path}, line {n}: world {row['world']} appears twice; give one evaluation per file.")
        rows[row["world"]] = row
    return rows


def mcnemar(a: list[bool], b: list[bool], steps_a: list[int] | None = None, steps_b: list[int] | None = None) -> dict:
    """Paired successes a[i], b[i] of the same levels -> rates, discordant counts and z; with
    the episodes' lengths, also their means over the levels both solve (None if none)."""
    only_a = sum(x and not y for x, y in zip(a, b))
    only_b = sum(y and not x for x, y in zip(a, b))
    n = len(a)
    out = {"levels": n, "success_a": sum(a) / n if n else None, "success_b": sum(b) / n if n else None,
           "only_a": only_a, "only_b": only_b,
           "z": (only_a - only_b) / math.sqrt(only_a + only_b) if only_a + only_b else 0.0}
    if steps_a is not None and steps_b is not None:
        both = [i for i in range(n) if a[i] and b[i]]
        out["both"] = len(both)
        out["steps_both"] = ([sum(steps_a[i] for i in both) / len(both), sum(steps_b[i] for i in both) / len(both)]
                             if both else None)
    return out


def paired(path_a: str | Path, path_b: str | Path) -> dict:
    """McNemar's test of A against B over all levels, and on open and blocked start lines."""
    a, b = read_episodes(path_a), read_episodes(path_b)
    if a.keys() != b.keys():
        raise ValueError(f"{path_a} and {path_b} hold different worlds ({len(a)} and {len(b)}, "
                         f"{len(a.keys() ^ b.keys())} in one only): pair evaluations of the same levels.")
    worlds = sorted(a)
    if not worlds:
        raise ValueError(f"{path_a} and {path_b} hold no episodes.")
    for key in ("barriers", "start_blocked"):  # the same world ids with another seed are other levels
        w = next((w for w in worlds if a[w].get(key) != b[w].get(key)), None)
        if w is not None:
            raise ValueError(f"{path_a} and {path_b} disagree on world {w}'s {key!r} ({a[w].get(key)} against "
                             f"{b[w].get(key)}): they are not the same levels (another --seed?).")
    has_steps = all("steps" in a[w] and "steps" in b[w] for w in worlds)

    def test(ws: list[int]) -> dict:
        steps = ([a[w]["steps"] for w in ws], [b[w]["steps"] for w in ws]) if has_steps else (None, None)
        return mcnemar([a[w]["success"] for w in ws], [b[w]["success"] for w in ws], *steps)

    out = {"all": test(worlds)}
    if all(isinstance(a[w].get("start_blocked"), bool) for w in worlds):
        for name, blocked in (("open", False), ("blocked", True)):
            ws = [w for w in worlds if a[w]["start_blocked"] == blocked]
            if ws:
                out[name] = test(ws)
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("a", help="per-episode file of evaluation A (hive.py eval --out)")
    p.add_argument("b", help="per-episode file of evaluation B, the same levels")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    args = p.parse_args()
    try:
        out = paired(args.a, args.b)
    except (OSError, ValueError) as e:
        raise SystemExit(f"error: {e}")
    if args.json:
        print(json.dumps(out))
        return
    for name, r in out.items():
        steps = r.get("steps_both")
        both = (f"; steps where both succeed ({r['both']}): A {steps[0]:.0f}, B {steps[1]:.0f}" if steps else "")
        print(f"{name}: {r['levels']} levels, A {r['success_a']:.3f}, B {r['success_b']:.3f}; "
              f"only A {r['only_a']}, only B {r['only_b']}, McNemar z = {r['z']:.1f}{both}")


if __name__ == "__main__":
    main()
