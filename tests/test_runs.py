"""The table of training runs, from hand-made run folders."""

import json

import pytest

import hive
from eval.runs import runs_markdown, summarize_run


def make_run(root, name, rows, iterations=10, pooling="attention", max_std=None, gamma=0.99, worlds=512,
             curriculum_start=0.3, progress_distance="straight", blocking_barrier=0.0, width=64, model="hive",
             schedule="adaptive", learning_rate=1e-3, lidar_range=10.0, action_dist="gaussian",
             entropy_coef=0.005):
    run = root / name
    run.mkdir()
    (run / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    (run / "config.json").write_text(json.dumps({"model": {"model": model, "pooling": pooling, "max_std": max_std,
                                                           "width": width, "action_dist": action_dist},
                                                 "ppo": {"gamma": gamma, "steps_per_env": 32, "schedule": schedule,
                                                         "learning_rate": learning_rate, "entropy_coef": entropy_coef},
                                                 "iterations": iterations,
                                                 "worlds": worlds, "curriculum": {"start": curriculum_start},
                                                 "sim": {"progress_distance": progress_distance,
                                                         "blocking_barrier": blocking_barrier, "lidar_range": lidar_range}}))
    (run / "command.txt").write_text("python hive.py train --run x\npython hive.py train --run x --resume\n")
    return run


def row(it, stage, episodes, success, std):
    return {"iteration": it, "env_steps": 1000 * (it + 1), "wall_s": 2.0 * (it + 1), "episodes": episodes,
            "success_rate": success if episodes else None, "curriculum_stage": stage, "policy_std": std}


def test_summary_by_hand(tmp_path):
    run = make_run(tmp_path, "r", [row(0, 0.5, 4, 0.0, 1.0), row(1, 1.0, 0, None, 2.0), row(2, 1.0, 6, 0.5, 3.0),
                                   row(3, 1.0, 2, 1.0, 5.0)])
    s = summarize_run(run, last=3)
    assert s["iterations"] == 4 and s["planned_iterations"] == 10 and s["env_steps"] == 4000 and s["wall_s"] == 8.0
    assert s["env_steps_per_s"] == 500.0 and s["full_levels_at_env_steps"] == 2000
    assert s["last_episodes"] == 8 and s["last_success_rate"] == pytest.approx(5 / 8)  # (3 + 2) of 8, by episodes
    assert s["last_policy_std"] == pytest.approx(10 / 3) and s["command"] == "python hive.py train --run x"
    md = runs_markdown([s])
    assert "| r | hive | 512 x 32 | 4 / 10 | 0.00M | 0 min | 500 | 0.0M | 0.62 (3) | 3.3 |" in md


def test_a_run_never_promoted_and_the_cli(tmp_path, capsys):
    make_run(tmp_path, "stuck", [row(0, 0.3, 3, 0.0, 1.0)], pooling="mean", max_std=1.0)
    assert hive.main(["runs", "--inputs", str(tmp_path / "stuck"), "--out", str(tmp_path / "runs.md")]) == 0
    assert "| stuck | hive, mean pooling, std <= 1 | 512 x 32 | 1 / 10 |" in capsys.readouterr().out
    assert json.loads((tmp_path / "runs.json").read_text())[0]["full_levels_at_env_steps"] is None
    make_run(tmp_path, "alone", [row(0, 0.3, 3, 0.0, 1.0)], pooling="none")
    make_run(tmp_path, "far", [row(0, 0.3, 3, 0.0, 1.0)], gamma=0.998, worlds=2048)  # only a discount off the default is shown
    assert "| far | hive, gamma 0.998 | 2048 x 32 | 1 / 10 |" in runs_markdown([summarize_run(tmp_path / "far")])
    make_run(tmp_path, "plain", [row(0, 1.0, 3, 0.0, 1.0)], curriculum_start=1.0)
    assert "| plain | hive, no curriculum | 512 x 32 | 1 / 10 |" in runs_markdown([summarize_run(tmp_path / "plain")])
    make_run(tmp_path, "round", [row(0, 1.0, 3, 0.0, 1.0)], progress_distance="path")
    assert "| round | hive, path progress | 512 x 32 | 1 / 10 |" in runs_markdown([summarize_run(tmp_path / "round")])
    make_run(tmp_path, "detour", [row(0, 1.0, 3, 0.0, 1.0)], blocking_barrier=0.5)
    assert "| detour | hive, blocking barrier 0.5 | 512 x 32 | 1 / 10 |" in runs_markdown([summarize_run(tmp_path / "detour")])
    ft = make_run(tmp_path, "ft", [row(0, 1.0, 3, 0.0, 1.0)])
    cfg = json.loads((ft / "config.json").read_text())
    cfg |= {"guide": {"teacher": "detour", "learning_rate": 1e-4, "imitate": "move"},
            "init_from": {"path": "results/runs/base/latest.pt", "iteration": 9, "env_steps": 100}}
    (ft / "config.json").write_text(json.dumps(cfg))
    assert "| ft | hive, guided by the detour (move) at 0.0001, from base | 512 x 32 |" in runs_markdown([summarize_run(ft)])
    make_run(tmp_path, "wide", [row(0, 1.0, 3, 0.0, 1.0)], width=128, max_std=1.0)  # only a width off ours is shown
    assert "| wide | hive, width 128, std <= 1 | 512 x 32 | 1 / 10 |" in runs_markdown([summarize_run(tmp_path / "wide")])
    make_run(tmp_path, "slow", [row(0, 1.0, 3, 0.0, 1.0)], schedule="fixed", learning_rate=1e-4, max_std=1.0)
    assert "| slow | hive, std <= 1, fixed lr 0.0001 | 512 x 32 | 1 / 10 |" in runs_markdown([summarize_run(tmp_path / "slow")])
    make_run(tmp_path, "far-sighted", [row(0, 1.0, 3, 0.0, 1.0)], lidar_range=20.0, max_std=1.0)  # only a range off 10
    assert "| far-sighted | hive, std <= 1, LiDAR range 20 | 512 x 32 | 1 / 10 |" in runs_markdown(
        [summarize_run(tmp_path / "far-sighted")])
    make_run(tmp_path, "buckets", [row(0, 1.0, 3, 0.0, 1.0)], action_dist="discrete")  # the Gaussian is not named
    assert "| buckets | hive, discrete actions | 512 x 32 | 1 / 10 |" in runs_markdown([summarize_run(tmp_path / "buckets")])
    make_run(tmp_path, "calm", [row(0, 1.0, 3, 0.0, 1.0)], action_dist="discrete", entropy_coef=0.001)  # only off 0.005
    assert "| calm | hive, discrete actions, entropy 0.001 | 512 x 32 |" in runs_markdown([summarize_run(tmp_path / "calm")])
    alive = make_run(tmp_path, "alive", [row(0, 1.0, 3, 0.0, 1.0)], action_dist="discrete")
    cfg = json.loads((alive / "config.json").read_text())
    cfg["model"]["plain_command"], cfg["sim"]["barrier_memory"] = True, True
    (alive / "config.json").write_text(json.dumps(cfg))
    assert "| alive | hive, plain command, discrete actions, barrier memory | 512 x 32 |" in runs_markdown([summarize_run(alive)])
    leak = make_run(tmp_path, "leak", [row(0, 1.0, 3, 0.0, 1.0)], action_dist="discrete")
    cfg = json.loads((leak / "config.json").read_text())
    cfg["model"]["plain_command"], cfg["model"]["command_negative_slope"] = True, 0.01
    (leak / "config.json").write_text(json.dumps(cfg))
    assert "| leak | hive, plain command, leaky command 0.01, discrete actions | 512 x 32 |" in runs_markdown(
        [summarize_run(leak)])
    make_run(tmp_path, "joint", [row(0, 1.0, 3, 0.0, 1.0)], width=128, model="mlp")  # the MLP's width is per ant
    assert "| joint | mlp | 512 x 32 | 1 / 10 |" in runs_markdown([summarize_run(tmp_path / "joint")])
    assert "| alone | hive, no pooling | 512 x 32 | 1 / 10 |" in runs_markdown([summarize_run(tmp_path / "alone")])
    assert "never" in (tmp_path / "runs.md").read_text()
    assert hive.main(["runs", "--inputs", str(tmp_path / "nope")]) == 2
    assert "cannot be read as training runs" in capsys.readouterr().err


def _episodes(path, successes, blocked, steps=None):
    steps = steps or [10] * len(successes)
    path.write_text("".join(json.dumps({"world": w, "success": s, "steps": n, "start_blocked": b}) + "\n"
                            for w, (s, b, n) in enumerate(zip(successes, blocked, steps))))
    return path


def test_paired_evaluations_by_hand(tmp_path):
    """scripts/paired.py: discordant levels and McNemar's z counted by hand, overall and by start line."""
    import importlib
    import math
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    try:
        pr = importlib.import_module("paired")
    finally:
        sys.path.pop(0)
    blocked = [False, False, True, True, True]
    a = _episodes(tmp_path / "a.jsonl", [True, True, False, False, True], blocked)
    b = _episodes(tmp_path / "b.jsonl", [True, False, True, False, False], blocked)
    out = pr.paired(a, b)
    assert (out["all"]["only_a"], out["all"]["only_b"]) == (2, 1)  # worlds 1 and 4; world 2
    assert out["all"]["z"] == pytest.approx(1 / math.sqrt(3)) and out["all"]["success_a"] == pytest.approx(0.6)
    assert (out["open"]["levels"], out["open"]["only_a"], out["open"]["only_b"]) == (2, 1, 0)
    assert out["open"]["z"] == pytest.approx(1.0)
    assert (out["blocked"]["only_a"], out["blocked"]["only_b"], out["blocked"]["z"]) == (1, 1, 0.0)
    assert pr.paired(a, a)["all"]["z"] == 0.0  # no discordant level
    assert (out["all"]["both"], out["all"]["steps_both"]) == (1, [10, 10])  # only world 0 is solved by both
    fast = _episodes(tmp_path / "f.jsonl", [True, True, True, False, True], blocked, [100, 300, 200, 1000, 500])
    slow = _episodes(tmp_path / "s.jsonl", [True, False, True, True, True], blocked, [400, 1000, 600, 50, 900])
    out = pr.paired(fast, slow)  # worlds 0, 2 and 4 solved by both
    assert out["all"]["both"] == 3 and out["all"]["steps_both"] == pytest.approx([800 / 3, 1900 / 3])
    assert out["open"]["steps_both"] == [100, 400] and out["blocked"]["steps_both"] == [350, 750]
    assert pr.paired(fast, _episodes(tmp_path / "n.jsonl", [False] * 5, blocked))["all"]["steps_both"] is None
    short = _episodes(tmp_path / "c.jsonl", [True] * 4, blocked[:4])
    with pytest.raises(ValueError, match="hold different worlds"):
        pr.paired(a, short)
    (tmp_path / "d.jsonl").write_text(a.read_text() + a.read_text().splitlines()[0] + "\n")
    with pytest.raises(ValueError, match="world 0 appears twice"):
        pr.paired(tmp_path / "d.jsonl", a)
    other = _episodes(tmp_path / "e.jsonl", [True] * 5, [True] * 5)  # the same ids, other levels
    with pytest.raises(ValueError, match="disagree on world 0's 'start_blocked'"):
        pr.paired(a, other)
    assert set(pr.paired(other, other)) == {"all", "blocked"}  # no open level: no open split


def test_windowed_training_success_by_hand(tmp_path, capsys):
    """Windows of 2 iterations over 5: (0, 1), (2, 3), (4,) cut short; each weighted by the
    episodes that ended in it, a window with none is '-'. Two runs side by side, the shorter
    one '-' where it had stopped; runs of one folder name are told apart by their paths."""
    from eval.runs import windowed_success, windows_markdown

    a = make_run(tmp_path, "a", [row(0, 0.3, 4, 0.25, 1.0), row(1, 0.3, 6, 0.5, 1.0), row(2, 1.0, 0, None, 1.0),
                                 row(3, 1.0, 0, None, 1.0), row(4, 1.0, 5, 0.4, 1.0)])
    w = windowed_success(a, 2)
    assert [(x["first_iteration"], x["last_iteration"], x["episodes"]) for x in w] == [(0, 1, 10), (2, 3, 0), (4, 4, 5)]
    assert w[0]["success_rate"] == pytest.approx(4 / 10) and w[1]["success_rate"] is None  # (1 + 3) of 10
    assert w[2]["success_rate"] == pytest.approx(2 / 5) and w[2]["env_steps"] == 5000
    (tmp_path / "other").mkdir()
    b = make_run(tmp_path / "other", "a", [row(0, 0.3, 2, 1.0, 1.0), row(1, 0.3, 2, 0.5, 1.0)])
    md = windows_markdown({"a": w, "b": windowed_success(b, 2)}, 2)
    assert "| 0-1 | 0.400 | 0.750 |" in md and "| 2-3 | - | - |" in md and "| 4-5 | 0.400 (to 4) | - |" in md
    assert hive.main(["runs", "--inputs", str(a), str(b), "--window", "2", "--out", str(tmp_path / "r.md")]) == 0
    assert f"| iterations | {a} | {b} |" in capsys.readouterr().out
    assert [x["success_rate"] for x in json.loads((tmp_path / "r.json").read_text())[1]["windows"]] == [0.75]
    assert hive.main(["runs", "--inputs", str(a), "--window", "0"]) == 2
    assert "--window (0) must be >= 1 iteration." in capsys.readouterr().err
