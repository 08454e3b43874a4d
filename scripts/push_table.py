"""How fast ants drive the MacGuffin, in the open and along a barrier: a check of the calibration.

    python scripts/push_table.py [--steps 50] [--json]

Hand-made one-world scenes (`sim.scene.make_scene`), every ant at full forward drive for
`--steps` env steps (50 = 2 s), one thread, eager:
- `open`: n ants in a block behind the MacGuffin, driving at it along +x;
- `barrier`: the MacGuffin under a barrier (its top face 0.02 below the barrier's lower one),
  n ants at its left and lower faces all driving at 45 degrees (up and right), so they press it
  into the barrier and along it at once.

For each, with the world's contact friction (0.5) and with none, the MacGuffin's speed along +x
over the last 10 steps. In the open the speed is capped by the ants' own (an ant starts each
step at rest and covers at most about 0.5 units in it, `zero_ant_velocity`), so from 3 ants on
more ants add little. Along a barrier Coulomb's law holds the MacGuffin back by mu_contact x the
push into the barrier, on top of its ground friction (mu_ground m g = 98), so there speed
grows with the push; an ant on the lower face pushes only into the barrier when mu_contact = 0.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sim.config import SimConfig  # noqa: E402
from sim.scene import make_scene  # noqa: E402
from sim.world import Sim  # noqa: E402

OPEN_SLOTS = [(-2.0, 0.0), (-2.0, -1.0), (-2.0, 1.0), (-3.0, -0.5), (-3.0, 0.5),
              (-4.0, 0.0), (-4.0, -1.0), (-4.0, 1.0)]
# round the MacGuffin's left face (x = -1.5) and lower face (y = -1.5), clear of each other
BARRIER_SLOTS = [(-2.2, -1.0), (-2.2, 0.0), (-1.0, -2.2), (0.0, -2.2), (-2.0, -2.0),
                 (1.0, -2.2), (-2.2, 1.0), (-3.2, -1.2)]


def macguffin_speed(scene: str, ants: int, contact_friction: float, steps: int) -> float:
    """The MacGuffin's mean speed along +x over the last 10 of `steps` steps of full drive."""
    cfg = SimConfig(num_ants=len(OPEN_SLOTS), num_cubes=0, max_barriers=1, contact_friction=contact_friction)
    K = cfg.num_polygons
    boxes = {0: (0.0, 0.0, 0.0, 3.0, 3.0)}
    if scene == "open":
        placed = [(x, y, 0.0) for x, y in OPEN_SLOTS[:ants]]
    else:
        placed = [(x, y, math.pi / 4) for x, y in BARRIER_SLOTS[:ants]]
        half = cfg.barrier_thickness / 2
        boxes[K - 1] = (0.0, 1.5 + half + 0.02, 0.0, 30.0, cfg.barrier_thickness)
    sim = Sim(cfg, 1)
    sim.set_state(make_scene(cfg, ants=placed, boxes=boxes, goal=(18.0, -15.0)))
    drive = torch.zeros(1, cfg.num_ants, 3)
    drive[..., 0] = 1.0
    xs = []
    for _ in range(steps):
        sim.step(drive)
        xs.append(sim.state.poly_pos[0, 0, 0].item())
    return (xs[-1] - xs[-11]) / (10 * cfg.dt)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=50, help="env steps of full drive (>= 11)")
    parser.add_argument("--json", action="store_true", help="print the rows as JSON lines")
    args = parser.parse_args(argv)
    if args.steps < 11:
        parser.error(f"--steps {args.steps} is too few: the speed is measured over the last 10 steps, so give >= 11.")
    torch.set_num_threads(1)
    cfg = SimConfig()
    rows = []
    for scene in ("open", "barrier"):
        for ants in (1, 2, 3, 5, 8):
            for mu in (cfg.contact_friction, 0.0):
                speed = macguffin_speed(scene, ants, mu, args.steps)
                rows.append({"scene": scene, "ants": ants, "contact_friction": mu, "speed": round(speed, 3)})
    if args.json:
        print("".join(json.dumps(r) + "\n" for r in rows), end="")
        return 0
    print("| scene | ants | contact friction | MacGuffin speed along +x (units/s) |")
    print("|---|---|---|---|")
    for r in rows:
        print(f"| {r['scene']} | {r['ants']} | {r['contact_friction']} | {r['speed']:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
