"""The README's training-speed table: `python hive.py bench --train --json` for each model.

    python scripts/bench_train_table.py --out results/bench_train.md [--worlds 1024] [--iterations 2]

Each row runs in its own process, one after another, so no two share the CPU.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

ROWS = [  # (label, extra flags)
    ("hive, fp32", ["--model", "hive"]),
    ("hive, bf16", ["--model", "hive", "--bf16"]),
    ("hive, width 64, bf16", ["--model", "hive", "--width", "64", "--heads", "4", "--bf16"]),
    ("hive-lstm, bf16", ["--model", "hive-lstm", "--bf16"]),
    ("mlp, bf16", ["--model", "mlp", "--bf16"]),
]


def bench(worlds: int, iterations: int, flags: list[str]) -> dict:
    cmd = [sys.executable, os.path.join(ROOT, "hive.py"), "bench", "--train", "--worlds", str(worlds),
           "--iterations", str(iterations), "--json", *flags]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True, cwd=ROOT)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="results/bench_train.md")
    p.add_argument("--worlds", type=int, default=1024)
    p.add_argument("--iterations", type=int, default=2)
    a = p.parse_args()
    lines = [f"`python scripts/bench_train_table.py --worlds {a.worlds} --iterations {a.iterations}`: "
             f"{a.worlds} worlds x 5 ants, default world and PPO settings (T = 32, 4 epochs x 4 minibatches).",
             "",
             "| model | params | sim alone env-steps/s | training env-steps/s | sim | policy | update | other "
             "| MFLOP / env-step | GFLOP/s | matmul peak | matmuls alone: GFLOP/s | matmuls' share "
             "| non-network share |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for label, flags in ROWS:
        r = bench(a.worlds, a.iterations, flags)
        s, it = r["split_s"], r["iteration_s"]
        other = s["other"] + s["storage"] + s["returns"]
        lines.append(
            f"| {label} | {r['parameters']:,} | {r['env_steps_per_s']:,.0f} | {r['train_env_steps_per_s']:,.0f} "
            f"| {s['sim'] / it:.0%} | {s['policy'] / it:.0%} | {s['update'] / it:.0%} | {other / it:.0%} "
            f"| {r['model_flops_per_env_step'] / 1e6:.2f} | {r['model_gflops_per_s']:.0f} "
            f"| {r['peak_gflops_per_s']:.0f} | {r['matmul_ceiling_gflops_per_s']:.0f} "
            f"| {r['matmul_share_of_network']:.0%} | {r['non_network_share']:.0%} |")
        print(lines[-1], flush=True)
    os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
    with open(a.out, "w") as f:
        f.write("\n".join(lines) + "\n")
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
