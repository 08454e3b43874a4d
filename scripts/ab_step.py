"""A/B of the compiled env step against another commit's, interleaved in one process.

    python scripts/ab_step.py --rev HEAD~1 [--worlds 4096] [--ants 5] [--blocks 8] [--steps 32]

The machine's speed drifts by 2-3x within minutes, so timings from separate runs do not
compare. This script extracts `sim/` of commit REV (git archive) into a temporary folder as
the package `sim_rev`, builds one compiled `Sim` from each version on the same seed, and
times them in alternating blocks of `--steps` steps (32: one level refresh per block).
Both see the same drift; the ratio of each pair of neighbouring blocks is the figure.
"""

from __future__ import annotations

import argparse
import importlib
import io
import os
import re
import subprocess
import sys
import tarfile
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def extract_sim(rev: str, dest: str) -> None:
    """sim/ of commit `rev` as the package dest/sim_rev, its imports renamed."""
    tar = subprocess.run(["git", "archive", rev, "sim"], cwd=ROOT, capture_output=True, check=True).stdout
    with tarfile.open(fileobj=io.BytesIO(tar)) as t:
        t.extractall(dest, filter="data")
    pkg = os.path.join(dest, "sim_rev")
    os.rename(os.path.join(dest, "sim"), pkg)
    for name in os.listdir(pkg):
        if name.endswith(".py"):
            path = os.path.join(pkg, name)
            src = open(path).read()
            open(path, "w").write(re.sub(r"\b(from|import) sim\b", r"\1 sim_rev", src))


def time_blocks(sims: dict, action, blocks: int, steps: int) -> dict[str, list[float]]:
    """ms per step of each sim, block by block, the sims alternating."""
    out = {k: [] for k in sims}
    for _ in range(blocks):
        for k, s in sims.items():
            t = time.perf_counter()
            for _ in range(steps):
                s.step(action)
            out[k].append((time.perf_counter() - t) / steps * 1e3)
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--rev", required=True, help="the commit to compare the working tree's sim/ with")
    p.add_argument("--worlds", type=int, default=4096)
    p.add_argument("--ants", type=int, default=5)
    p.add_argument("--blocks", type=int, default=8)
    p.add_argument("--steps", type=int, default=32)
    a = p.parse_args()
    import torch

    sys.path.insert(0, ROOT)
    with tempfile.TemporaryDirectory() as tmp:
        extract_sim(a.rev, tmp)
        sys.path.insert(0, tmp)
        versions = {a.rev: "sim_rev", "working tree": "sim"}
        sims = {}
        for label, pkg in versions.items():
            world, config = importlib.import_module(f"{pkg}.world"), importlib.import_module(f"{pkg}.config")
            sims[label] = world.Sim(config.SimConfig(num_ants=a.ants), a.worlds, compile=True)
        action = torch.rand(a.worlds, a.ants, 3, generator=torch.Generator().manual_seed(0)) * 2 - 1
        t = time.perf_counter()
        for s in sims.values():  # compile both (inductor's disk cache makes a rerun quick)
            for _ in range(3):
                s.step(action)
        print(f"compiled in {time.perf_counter() - t:.0f} s", flush=True)
        res = time_blocks(sims, action, a.blocks, a.steps)
    old, new = res[a.rev], res["working tree"]
    for label, v in res.items():
        print(f"{label:>14}: ms per step by block: " + " ".join(f"{x:.1f}" for x in v))
    ratios = sorted(o / n for o, n in zip(old, new))
    print(f"{a.rev} / working tree, block pairs: min {ratios[0]:.2f}, median {ratios[len(ratios) // 2]:.2f}, "
          f"max {ratios[-1]:.2f}")
    for label, v in res.items():
        print(f"{label:>14}: best block {min(v):.1f} ms per step = {a.worlds / min(v) * 1e3:,.0f} env-steps/s")


if __name__ == "__main__":
    main()
