"""A/B of the compiled env step against another commit's, interleaved in one process.

    python scripts/ab_step.py --rev HEAD~1 [--worlds 4096] [--ants 5] [--blocks 8] [--steps 32] [--part lidar]

The machine's speed drifts by 2-3x within minutes, so timings from separate runs do not
compare. This script extracts `sim/` of commit REV (git archive) into a temporary folder as
the package `sim_rev`, builds one compiled `Sim` from each version on the same seed, and
times them in alternating blocks of `--steps` steps (32: one level refresh per block).
Both see the same drift; the ratio of each pair of neighbouring blocks is the figure.
`--part lidar` times each version's compiled `lidar.lidar` alone instead, on its own Sim's
state after the warm-up steps (the two states start from the same levels and actions).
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


def time_blocks(calls: dict, blocks: int, steps: int) -> dict[str, list[float]]:
    """ms per call of each function, block by block, the functions alternating."""
    out = {k: [] for k in calls}
    for _ in range(blocks):
        for k, f in calls.items():
            t = time.perf_counter()
            for _ in range(steps):
                f()
            out[k].append((time.perf_counter() - t) / steps * 1e3)
    return out


def lidar_call(pkg: str, sim):
    """A compiled call of version `pkg`'s LiDAR on `sim`'s current state."""
    import torch
    lidar, physics = importlib.import_module(f"{pkg}.lidar"), importlib.import_module(f"{pkg}.physics")
    fn = torch.compile(lambda st: lidar.lidar(sim.cfg, st, physics.polygon_geometry(st)), dynamic=False)
    st = sim.state

    def call():
        with torch.no_grad():
            fn(st)
    return call


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--rev", required=True, help="the commit to compare the working tree's sim/ with")
    p.add_argument("--worlds", type=int, default=4096)
    p.add_argument("--ants", type=int, default=5)
    p.add_argument("--blocks", type=int, default=8)
    p.add_argument("--steps", type=int, default=32)
    p.add_argument("--part", choices=["step", "lidar"], default="step", help="what to time: the whole step or the LiDAR alone")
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
        if a.part == "step":
            calls = {k: (lambda s=s: s.step(action)) for k, s in sims.items()}
        else:
            calls = {k: lidar_call(versions[k], s) for k, s in sims.items()}
            for f in calls.values():
                f()
        print(f"compiled in {time.perf_counter() - t:.0f} s", flush=True)
        res = time_blocks(calls, a.blocks, a.steps)
    old, new = res[a.rev], res["working tree"]
    for label, v in res.items():
        print(f"{label:>14}: ms per {a.part} by block: " + " ".join(f"{x:.1f}" for x in v))
    ratios = sorted(o / n for o, n in zip(old, new))
    print(f"{a.rev} / working tree, block pairs: min {ratios[0]:.2f}, median {ratios[len(ratios) // 2]:.2f}, "
          f"max {ratios[-1]:.2f}")
    for label, v in res.items():
        rate = f" = {a.worlds / min(v) * 1e3:,.0f} env-steps/s" if a.part == "step" else ""
        print(f"{label:>14}: best block {min(v):.1f} ms per {a.part}{rate}")


if __name__ == "__main__":
    main()
