"""Replays (read back with rerun's own reader), the scripted policy, Table 2 and the plots."""

import json

import numpy as np
import pytest
from tensordict import TensorDict

import hive
from eval import plots
from eval.policies import actor_policy, scripted_policy
from eval.replay import read_entities, read_scalars, record_replay
from eval.table import PAPER, build_ablation, build_table, pooling_summary, standard_error, to_markdown, write_table
from nets.config import ModelConfig
from ppo.checkpoint import CheckpointError, build_models, load_checkpoint, save_atomic
from sim.config import SimConfig
from sim.scene import make_scene
from sim.world import Sim

QUICK = SimConfig(num_cubes=2, max_barriers=1, max_steps=30)
BODIES = {"/world/arena", "/world/goal", "/world/barriers", "/world/cubes", "/world/macguffin", "/world/ants",
          "/world/ants/heading", "/episode/reward", "/episode/progress", "/episode/index"}


@pytest.fixture(scope="module")
def ckpts(tiny_checkpoint):
    """Tiny checkpoints of the three model kinds (one iteration each, 5 ants)."""
    return {model: tiny_checkpoint(model, 5, QUICK) for model in ("hive", "hive-lstm", "mlp")}


def test_scripted_team_carries_the_macguffin_to_the_goal():
    """On an open floor the hand-written push reaches a goal 15 away, starting on the wrong side."""
    cfg = SimConfig(num_ants=5, max_steps=400)
    sim = Sim(cfg, 1)
    sim.set_state(make_scene(cfg, ants=[(8, -4 + 2 * i, 0.0) for i in range(5)], boxes={0: (0, 0, 0.0, 3, 3)},
                             goal=(15, 0)))
    policy = scripted_policy(cfg)
    for t in range(400):
        out = sim.step(policy(TensorDict({"ants": sim.obs, "mask": sim.active}, batch_size=[1]), sim.state))
        if out.done[0]:
            break
    assert bool(out.terminated[0]) and t < 300  # reached the goal, well before the time-out


def test_the_detour_reference_carries_the_macguffin_round_a_wall_the_straight_push_meets():
    """A wall across the MacGuffin's straight line to the goal: the straight push drives it into
    the wall and stays there; the detour pushes it round the wall's nearer end to the goal."""
    from eval.policies import detour_policy

    cfg = SimConfig(num_ants=5, num_cubes=0, max_barriers=1, max_steps=400)
    ends = {}
    for name, policy in (("straight", scripted_policy(cfg)), ("detour", detour_policy(cfg))):
        sim = Sim(cfg, 1)
        sim.set_state(make_scene(cfg, ants=[(-10.0, -4.0 + 2 * i, 0.0) for i in range(5)],
                                 boxes={0: (-6.0, 0.0, 0.0, 3, 3), 1: (0.0, 2.0, 0.0, 0.5, 16.0)}, goal=(8.0, 0.0)))
        for t in range(cfg.max_steps - 1):  # stop before the time-out, which would reset the world
            x = sim.state.poly_pos[0, 0, 0].item()  # the MacGuffin's x before this step
            out = sim.step(policy(TensorDict({"ants": sim.obs, "mask": sim.active}, batch_size=[1]), sim.state))
            if out.done[0]:
                break
        ends[name] = (bool(out.terminated[0]), t, x)
    assert ends["detour"][0] and ends["detour"][1] < 300, ends  # reached the goal, well before the time-out
    assert not ends["straight"][0] and ends["straight"][2] < 0, ends  # held on the wall's near side (x < 0)


def test_replay_file_holds_every_entity_once_per_step(tmp_path):
    cfg = QUICK.replace(num_ants=3)
    r = record_replay(cfg, scripted_policy(cfg), tmp_path / "e.rrd", episodes=2, rays=True, strip=tmp_path / "s.png",
                      frames=4)
    assert [e["episode"] for e in r.episodes] == [0, 1] and r.steps == sum(e["steps"] for e in r.episodes)
    counts = read_entities(r.path)
    assert BODIES | {"/world/rays"} <= set(counts)
    for per_step in ("/world/ants", "/world/macguffin", "/episode/reward", "/world/rays"):
        assert counts[per_step] == r.steps
    assert counts["/episode/index"] == 2 and counts["/world/goal"] == 2  # once per episode
    assert (tmp_path / "s.png").stat().st_size > 10_000
    # the rewards read back are the ones the simulator gave, in step order
    sim = Sim(cfg, 1)
    policy = scripted_policy(cfg)
    want = [float(sim.step(policy(TensorDict({"ants": sim.obs, "mask": sim.active}, batch_size=[1]), sim.state)
                           ).reward[0]) for _ in range(10)]
    got = read_scalars(r.path, "episode/reward")
    assert [got[t][0] for t in range(10)] == pytest.approx(want)


def test_replay_of_a_hive_actor_logs_attention_that_sums_to_one(tmp_path):
    cfg = QUICK.replace(num_ants=4)
    actor, _ = build_models(ModelConfig(width=16, heads=2), 4, cfg.obs_dim)
    actor.eval()
    r = record_replay(cfg, actor_policy(actor), tmp_path / "a.rrd", max_total_steps=12, actor=actor)
    att = read_scalars(r.path, "policy/attention")
    assert len(att) == 12 and all(len(v) == 4 for v in att.values())
    assert all(sum(v) == pytest.approx(1.0, abs=1e-5) for v in att.values())
    norms = read_scalars(r.path, "policy/command_norm")
    assert len(norms) == 12 and all(v[0] > 0 for v in norms.values())


def test_replay_cli_without_a_checkpoint_and_with_one(ckpts, tmp_path, capsys):
    out = tmp_path / "r.rrd"
    assert hive.main(["replay", "--policy", "random", "--out", str(out), "--max-steps", "5", "--ants", "2"]) == 0
    assert read_entities(out)["/world/ants"] == 5
    assert hive.main(["replay", "--ckpt", ckpts["hive"], "--ants", "6", "--out", str(out), "--max-steps", "5"]) == 0
    assert len(read_scalars(out, "policy/attention")[0]) == 6  # zero-shot team size
    assert "wrote" in capsys.readouterr().out
    assert hive.main(["replay", "--ckpt", ckpts["mlp"], "--ants", "6", "--out", str(out)]) == 2
    assert "joint MLP" in capsys.readouterr().err


def test_table_rows_markdown_and_json(ckpts, tmp_path):
    calls = []

    def evaluate(ckpt, ants):
        calls.append((ckpt, ants))
        return {"success_rate": 0.25, "completed": 1, "episodes": 4, "avg_time_left": 0.5}

    table = build_table([ckpts["hive"], ckpts["mlp"]], 4, 5, evaluate)
    assert calls == [(ckpts["mlp"], 5), (ckpts["hive"], 5), (ckpts["hive"], 8)]  # no recurrent checkpoint given
    by_key = {r["key"]: r for r in table["rows"]}
    assert list(by_key) == [p[0] for p in PAPER]
    assert by_key["hive-8"]["ours"]["completed"] == 1 and by_key["hive-lstm-5"]["ours"] is None
    assert by_key["hive-5"]["paper"] == {"success_rate": 0.89, "completed": 892, "episodes": 1000, "avg_time_left": 0.6961}
    md = to_markdown(table)
    assert "| non-recurrent (5 ants) | 0.25 | 1 / 4 | 0.5000 | 0.89 | 892 / 1000 | 0.6961 |" in md
    assert "| recurrent (8 ants, zero-shot) | not trained | | | 0.68 | 676 / 1000 | 0.6120 |" in md
    md_path, js_path = write_table(table, tmp_path / "t2")
    assert json.loads(js_path.read_text()) == table and md_path.read_text().endswith(md)
    with pytest.raises(CheckpointError, match="two hive checkpoints"):
        build_table([ckpts["hive"], ckpts["hive"]], 4, 5, evaluate)


def test_table_reuses_rows_of_an_unchanged_checkpoint_only(ckpts):
    calls = []

    def evaluate(ckpt, ants):
        calls.append((ckpt, ants))
        return {"success_rate": 0.5, "completed": 2, "episodes": 4, "avg_time_left": 0.25}

    first = build_table([ckpts["hive"], ckpts["mlp"]], 4, 5, evaluate)
    assert len(calls) == 3 and not any(r["reused"] for r in first["rows"])
    calls.clear()
    again = build_table([ckpts["hive"], ckpts["mlp"], ckpts["hive-lstm"]], 4, 5, evaluate, previous=first)
    assert calls == [(ckpts["hive-lstm"], 5), (ckpts["hive-lstm"], 8)]  # only the new model is evaluated
    assert [r["key"] for r in again["rows"] if r["reused"]] == ["mlp-5", "hive-5", "hive-8"]
    assert again["rows"][1]["ours"] == first["rows"][1]["ours"]
    calls.clear()
    build_table([ckpts["hive"]], 4, 6, evaluate, previous=first)  # another seed: evaluated again
    assert calls == [(ckpts["hive"], 5), (ckpts["hive"], 8)]
    calls.clear()
    changed = json.loads(json.dumps(first))
    changed["rows"][1]["checkpoint_sha256"] = "0" * 64  # as if hive.pt had been retrained
    build_table([ckpts["hive"]], 4, 5, evaluate, previous=changed)
    assert calls == [(ckpts["hive"], 5)]


def test_table_cli_evaluates_with_the_protocol(ckpts, tmp_path, capsys):
    out = tmp_path / "table2"
    assert hive.main(["table", "--runs", ckpts["hive"], ckpts["hive-lstm"], ckpts["mlp"], "--episodes", "3",
                      "--no-compile", "--out", str(out)]) == 0
    table = json.loads(out.with_suffix(".json").read_text())
    assert all(r["ours"]["episodes"] == 3 for r in table["rows"])
    capsys.readouterr()
    assert hive.main(["table", "--runs", ckpts["hive"], ckpts["mlp"], "--episodes", "3", "--no-compile",
                      "--out", str(out)]) == 0
    assert "kept from" in capsys.readouterr().out and "hive-lstm-5" not in \
        [r["key"] for r in json.loads(out.with_suffix(".json").read_text())["rows"] if r["ours"]]
    r = hive.main(["eval", "--ckpt", ckpts["hive"], "--ants", "8", "--episodes", "3", "--no-compile", "--json"])
    assert r == 0 and json.loads(capsys.readouterr().out.strip().splitlines()[-1])["success_rate"] == \
        table["rows"][2]["ours"]["success_rate"]


def test_ablation_rows_markdown_errors_and_reuse(ckpts, tiny_checkpoint, tmp_path):
    mean = tiny_checkpoint("hive", 5, QUICK, pooling="mean")
    calls = []

    def evaluate(ckpt, ants):
        calls.append((ckpt, ants))
        return {"success_rate": 0.25 if ants == 5 else 0.5, "completed": 1 if ants == 5 else 2, "episodes": 4,
                "avg_time_left": 0.125}

    table = build_ablation([mean, ckpts["hive"]], 4, 5, evaluate)
    assert calls == [(ckpts["hive"], 5), (ckpts["hive"], 8), (mean, 5), (mean, 8)]  # in the table's order
    by_key = {r["key"]: r for r in table["rows"]}
    assert list(by_key) == [f"{p}-{a}" for p in ("attention", "mean", "max", "none") for a in (5, 8)]
    assert by_key["mean-8"]["ours"]["completed"] == 2 and by_key["max-5"]["ours"] is None
    assert by_key["attention-5"]["env_steps"] == 4 * 2  # 4 worlds x 2 steps x 1 iteration
    md = to_markdown(table)
    # standard errors by hand: sqrt(0.25 * 0.75 / 4) = 0.2165, sqrt(0.5 * 0.5 / 4) = 0.25
    assert "| mean (CommNet) | 0.00M | 0.25 ± 0.22 | 1 / 4 | 0.1250 | 0.50 ± 0.25 | 2 / 4 | 0.1250 |" in md
    assert "| max | not trained | | | | | | |" in md
    assert standard_error(0.6, 1000) == pytest.approx(0.01549, abs=1e-5)
    md_path, js_path = write_table(table, tmp_path / "abl")
    assert json.loads(js_path.read_text()) == table and "Pooling ablation" in md_path.read_text()
    with pytest.raises(CheckpointError, match="compares non-recurrent HIVE checkpoints.*mlp checkpoint"):
        build_ablation([ckpts["mlp"]], 4, 5, evaluate)
    with pytest.raises(CheckpointError, match="the same checkpoint twice"):
        build_ablation([ckpts["hive"], ckpts["hive"]], 4, 5, evaluate)
    calls.clear()
    again = build_ablation([ckpts["hive"], mean], 4, 5, evaluate, previous=table)
    assert calls == [] and all(r["reused"] for r in again["rows"] if r["ours"])
    paper = build_table([ckpts["hive"]], 4, 5, evaluate)
    calls.clear()
    build_ablation([ckpts["hive"]], 4, 5, evaluate, previous=paper)  # a Table 2 is never a source of rows
    assert calls == [(ckpts["hive"], 5), (ckpts["hive"], 8)]
    assert hive.main(["plot", "--kind", "table", "--inputs", str(js_path), "--out", str(tmp_path / "a.png")]) == 0
    assert (tmp_path / "a.png").stat().st_size > 10_000


def test_ablation_with_seeds_rows_summary_and_reuse(ckpts, tiny_checkpoint, tmp_path):
    """Several checkpoints of one pooling are its seeds: a line each, then their mean over all
    their episodes; rows are kept by checkpoint, wherever they stood in the earlier table."""
    mean = tiny_checkpoint("hive", 5, QUICK, pooling="mean")
    second = tmp_path / "seed2" / "latest.pt"  # a second attention run: the same weights, another file
    second.parent.mkdir()
    ck = load_checkpoint(ckpts["hive"])
    first_seed = ck["infos"]["hive"]["seed"]
    ck["infos"]["hive"]["env_steps"], ck["infos"]["hive"]["seed"] = 16, first_seed + 6
    save_atomic(ck, second)
    rates = {(ckpts["hive"], 5): (3, 0.5), (ckpts["hive"], 8): (2, 0.25), (str(second), 5): (1, 0.75),
             (str(second), 8): (4, 0.0), (mean, 5): (0, 1.0), (mean, 8): (4, 0.5)}
    calls = []

    def evaluate(ckpt, ants):
        calls.append((ckpt, ants))
        done, left = rates[(ckpt, ants)]
        return {"success_rate": done / 4, "completed": done, "episodes": 4, "avg_time_left": left}

    table = build_ablation([ckpts["hive"], mean, str(second)], 4, 5, evaluate)
    assert [r["key"] for r in table["rows"] if r["ours"]] == \
        ["attention-5", "attention-8", "attention-2-5", "attention-2-8", "mean-5", "mean-8"]
    assert table["rows"][2]["env_steps"] == 16
    assert [r["train_seed"] for r in table["rows"][:4]] == [first_seed] * 2 + [first_seed + 6] * 2
    att, mn = pooling_summary(table)
    assert att["runs"] == [ckpts["hive"], str(second)] and mn["runs"] == [mean]
    # attention at 5 ants: (3 + 1) / 8 episodes, time left (0.5 * 4 + 0.75 * 4) / 8; at 8: 6 / 8, 0.125
    assert att["by_ants"][5] == {"completed": 4, "episodes": 8, "success_rate": 0.5, "avg_time_left": 0.625,
                                 "lowest": 0.25, "highest": 0.75}
    assert att["by_ants"][8]["success_rate"] == 0.75 and att["by_ants"][8]["avg_time_left"] == 0.125
    assert (att["by_ants"][8]["lowest"], att["by_ants"][8]["highest"]) == (0.5, 1.0)
    md = to_markdown(table)
    assert "| attention (HIVE) | seed2/latest.pt | 0.00M | 0.250 ± 0.217 | 1 / 4 | 0.7500 | 1.000 ± 0.000 | 4 / 4 " \
           "| 0.0000 |" in md
    assert "| **attention (HIVE), 2 runs** | all | | **0.500** (0.250-0.750) | 4 / 8 | 0.6250 | **0.750** " \
           "(0.500-1.000) | 6 / 8 | 0.1250 |" in md
    assert "mean (CommNet), 1 runs" not in md and "| max | | not trained |" in md
    # across seeds at 5 ants: attention's runs 0.75 and 0.25 (sd 0.354); mean's one run 0.0, so
    # no Welch's t, and the one seed it shares with attention is too few for a paired t
    assert "| attention (HIVE) | 5 | 2 | 0.500 ± 0.354 | | | | | |" in md
    assert "| mean (CommNet) | 5 | 1 | 0.000 | -0.500 | | | | |" in md
    md_path, js_path = write_table(table, tmp_path / "abl")
    assert "bold line" in md_path.read_text()
    calls.clear()
    again = build_ablation([str(second), ckpts["hive"]], 4, 5, evaluate, previous=table)  # the seeds swapped
    assert calls == [] and [r["ours"]["completed"] for r in again["rows"] if r["ours"]] == [1, 4, 3, 2]
    assert hive.main(["plot", "--kind", "table", "--inputs", str(js_path), "--out", str(tmp_path / "s.png")]) == 0
    assert (tmp_path / "s.png").stat().st_size > 10_000


def test_ablation_cli_writes_its_own_table_by_default(ckpts, tiny_checkpoint, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    none = tiny_checkpoint("hive", 5, QUICK, pooling="none")
    assert hive.main(["table", "--kind", "pooling", "--runs", ckpts["hive"], none, "--episodes", "2",
                      "--no-compile"]) == 0
    table = json.loads((tmp_path / "results" / "ablation.json").read_text())
    assert not (tmp_path / "results" / "table2.json").exists()  # Table 2 is not overwritten
    assert [r["key"] for r in table["rows"] if r["ours"]] == ["attention-5", "attention-8", "none-5", "none-8"]
    capsys.readouterr()
    assert hive.main(["eval", "--ckpt", none, "--ants", "8", "--episodes", "2", "--no-compile", "--json"]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["success_rate"] == \
        table["rows"][-1]["ours"]["success_rate"]
    assert hive.main(["table", "--kind", "pooling", "--runs", ckpts["mlp"], "--episodes", "2"]) == 2
    assert "mlp checkpoint" in capsys.readouterr().err


def test_smoothing_by_hand():
    v = np.array([1.0, 3.0, np.nan, 5.0])
    np.testing.assert_allclose(plots.smooth(v, 2), [1.0, 2.0, 3.0, 5.0])
    np.testing.assert_allclose(plots.smooth(v, 1), v)


def test_plots_from_metrics_eval_json_and_table(tmp_path):
    run = tmp_path / "runA"
    run.mkdir()
    rows = [{"iteration": i, "env_steps": 1000 * (i + 1), "reward_per_step": -0.001 + 1e-4 * i,
             "success_rate": None if i == 0 else i / 10, "curriculum_stage": 0.3} for i in range(8)]
    (run / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    assert hive.main(["plot", "--kind", "curves", "--inputs", str(run), "--smooth", "3",
                      "--out", str(tmp_path / "c.png")]) == 0
    (tmp_path / "ts.json").write_text(json.dumps({"by_ants": [{"ants": a, "success_rate": a / 16} for a in (3, 1, 2)]}))
    assert plots.read_team_size(tmp_path / "ts.json")[0]["ants"] == 1  # sorted by team size
    assert hive.main(["plot", "--kind", "team-size", "--inputs", str(tmp_path / "ts.json"),
                      "--out", str(tmp_path / "t.png")]) == 0
    table = build_table([], 4, 5, lambda c, a: {})
    (tmp_path / "t2.json").write_text(json.dumps(table))
    assert hive.main(["plot", "--kind", "table", "--inputs", str(tmp_path / "t2.json"),
                      "--out", str(tmp_path / "b.png")]) == 0
    for name in ("c.png", "t.png", "b.png"):
        assert (tmp_path / name).stat().st_size > 10_000


@pytest.mark.parametrize("argv,message", [
    (["plot", "--kind", "curves", "--inputs", "/nonexistent/run"], "cannot be read as curves data"),
    (["plot", "--kind", "curves", "--inputs", "a", "b", "--labels", "x"], "--labels has 1 names for 2 inputs"),
    (["plot", "--kind", "table", "--inputs", "a.json", "b.json"], "takes one input"),
    (["replay", "--episodes", "0"], "must be >= 1"),
])
def test_bad_plot_and_replay_flags_are_one_sentence(argv, message, capsys):
    assert hive.main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.startswith("error: ") and "Traceback" not in err
