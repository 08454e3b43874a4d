"""The README's throughput tables: `python hive.py bench --json` over worlds, ants and obstacles.

    python scripts/bench_table.py --out results/bench_table.md [--steps 50] [--device cpu]

Each configuration runs in its own process (one compile each, cached by inductor after the
first run), one after another, so no two share the CPU.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

WORLDS = [256, 1024, 4096, 16384]
ANTS = [5, 8, 16]
OBSTACLES = [  # (cubes, barrier slots): from an empty arena to twice the default
    (0, 0), (5, 3), (10, 6),
]


def bench(worlds: int, ants: int, cubes: int, barriers: int, steps: int, device: str) -> dict:
    cmd = [sys.executable, os.path.join(ROOT, "hive.py"), "bench", "--worlds", str(worlds), "--ants", str(ants),
           "--steps", str(steps), "--device", device, "--json", "--sim.num-cubes", str(cubes),
           "--sim.max-barriers", str(barriers), "--sim.min-barriers", str(barriers)]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True, cwd=ROOT)
    return json.loads(out.stdout.strip().splitlines()[-1])


def row(r: dict, label: str) -> str:
    return (f"| {label} | {r['ms_per_step']:.2f} | {r['env_steps_per_s']:,.0f} | {r['agent_steps_per_s']:,.0f} "
            f"| {r['rss_mib']:,.0f} |")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="results/bench_table.md")
    p.add_argument("--steps", type=int, default=50)
    p.add_argument("--device", default="cpu")
    a = p.parse_args()
    head = "| {} | ms / step | env-steps/s | ant-steps/s | memory MiB |\n|---|---|---|---|---|"
    lines = [f"Measured by `python scripts/bench_table.py --steps {a.steps} --device {a.device}` "
             f"(compiled step, random actions, auto-resets on).", ""]
    lines += ["Worlds (5 ants, 5 cubes, 3 barriers):", "", head.format("worlds")]
    for b in WORLDS:
        lines.append(row(bench(b, 5, 5, 3, a.steps, a.device), str(b)))
        print(lines[-1], flush=True)
    lines += ["", "Ants (4096 worlds):", "", head.format("ants")]
    for n in ANTS:
        lines.append(row(bench(4096, n, 5, 3, a.steps, a.device), str(n)))
        print(lines[-1], flush=True)
    lines += ["", "Obstacles (4096 worlds, 5 ants; cubes + barriers, every barrier slot asked for):", "",
              head.format("cubes + barriers")]
    for c, m in OBSTACLES:
        lines.append(row(bench(4096, 5, c, m, a.steps, a.device), f"{c} + {m}"))
        print(lines[-1], flush=True)
    os.makedirs(os.path.dirname(os.path.join(ROOT, a.out)), exist_ok=True)
    with open(os.path.join(ROOT, a.out), "w") as f:
        f.write("\n".join(lines) + "\n")
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
