"""The learning check (slow; `make test-learning`): on an easy level HIVE learns to succeed.

Easy level: a 20 x 20 arena, no cubes, no barriers, the MacGuffin and goal 3-4 units in from
opposite walls (about 13 apart), 300-step episodes. Training: 150 iterations of 512 worlds x
32 steps (2.5M env-steps) at width 64; the README reports the figure this test printed.
"""

import json
import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EASY = ["--sim.arena-half", "10", "--sim.num-cubes", "0", "--sim.max-barriers", "0", "--sim.cube-scale-max", "1.5",
        "--sim.barrier-length-max", "15", "--sim.start-wall-min", "3", "--sim.start-wall-max", "4",
        "--sim.max-steps", "300"]


@pytest.mark.slow
def test_hive_learns_the_easy_level(tmp_path):
    hive = [sys.executable, os.path.join(ROOT, "hive.py")]
    subprocess.run([*hive, "train", "--run", "easy", "--logdir", str(tmp_path), "--worlds", "512", "--iterations",
                    "150", "--width", "64", "--heads", "4", *EASY], check=True, cwd=ROOT, capture_output=True,
                   timeout=1800)
    rows = [json.loads(line) for line in (tmp_path / "easy" / "metrics.jsonl").read_text().splitlines()]
    r = subprocess.run([*hive, "eval", "--ckpt", str(tmp_path / "easy" / "latest.pt"), "--episodes", "500",
                        "--json"], check=True, cwd=ROOT, capture_output=True, text=True, timeout=1800)
    result = json.loads(r.stdout.strip().splitlines()[-1])
    print(f"\neasy level after {rows[-1]['env_steps']:,} env-steps in {rows[-1]['wall_s']:.0f} s of training: "
          f"greedy success {result['success_rate']:.3f} ({result['completed']} / {result['episodes']}), "
          f"avg. time left {result['avg_time_left']:.3f}; last training success rate {rows[-1]['success_rate']}")
    assert rows[0]["success_rate"] in (None, 0.0)  # it could not do this at the start
    assert result["success_rate"] > 0.5
