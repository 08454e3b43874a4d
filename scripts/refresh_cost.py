"""What the periodic level refresh costs, against the share of worlds whose next level is stale.

    python scripts/refresh_cost.py [--worlds 4096] [--reps 5] [--eager]

Every `SimConfig.level_refresh_every` steps `Sim` draws the next level of each world that
started an episode since the last refresh (`Sim._refresh_next_levels`). This script makes a
given share of the worlds stale (it moves their current episode index on by one, which is
what a reset does to it), times that refresh, and times drawing every world beside it, in the
same process. It prints one row per share: ms per refresh (the best of `--reps`) and what that
adds to each env step.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import torch  # noqa: E402

from sim.config import SimConfig  # noqa: E402
from sim.world import Sim  # noqa: E402

SHARES = (0.0, 1 / 32, 1 / 8, 1 / 2, 1.0)


def make_stale(sim: Sim, n: int) -> None:
    """Move n evenly spread worlds' current episode on by one: their next level is then stale."""
    idx = torch.arange(n, device=sim.device) * sim.num_worlds // max(n, 1)
    episode = sim.state.level.episode.clone()
    episode[idx] += 1
    sim.state = sim.state.replace(level=dataclasses.replace(sim.state.level, episode=episode))


def best_ms(sim: Sim, n: int, everywhere: bool, reps: int) -> float:
    times = []
    for _ in range(reps):
        make_stale(sim, n)
        t = time.perf_counter()
        sim._refresh_next_levels(everywhere=everywhere)
        times.append((time.perf_counter() - t) * 1e3)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worlds", type=int, default=4096)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--eager", action="store_true", help="draw the random bits eagerly (Sim(compile=False))")
    args = ap.parse_args()
    cfg = SimConfig()
    sim = Sim(cfg, args.worlds, compile=not args.eager)  # the step is never called: only the bits compile
    for n in (1, 2, args.worlds // 3):  # warm-up: the compiled bits' first shapes
        make_stale(sim, n)
        sim._refresh_next_levels(everywhere=False)
    every = cfg.level_refresh_every
    full = best_ms(sim, 0, True, args.reps)
    print(f"{args.worlds} worlds, a refresh every {every} steps, {'eager' if args.eager else 'compiled'} bits")
    print("| stale share | worlds drawn | ms / refresh | ms / step |")
    print("|---|---|---|---|")
    for share in SHARES:
        n = round(share * args.worlds)
        ms = best_ms(sim, n, False, args.reps)
        print(f"| {share:.3f} | {n} | {ms:.2f} | {ms / every:.2f} |")
    print(f"| all, drawn as before | {args.worlds} | {full:.2f} | {full / every:.2f} |")


if __name__ == "__main__":
    main()
