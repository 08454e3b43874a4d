"""The evaluation protocol: metrics on hand-made records, determinism, held-out seeds, errors."""

import json

import pytest
import torch
from tensordict import TensorDict

import hive
from eval.protocol import EVAL_SEED_BASE, Episodes, eval_level_seed, summarize
from ppo.train import TRAIN_SEED_LIMIT
from sim.config import SimConfig

FAST = ["--no-compile", "--episodes", "6", "--json"]


@pytest.fixture(scope="module")
def ckpts(tiny_checkpoint):
    """Tiny trained checkpoints of the three kinds (one iteration each, 3 ants), on a quick world."""
    sim = SimConfig(num_cubes=1, max_barriers=1, max_steps=40)
    made = {model: tiny_checkpoint(model, 3, sim) for model in ("hive", "hive-lstm", "mlp")}
    made["hive-ids"] = tiny_checkpoint("hive", 3, sim.replace(agent_id_obs=True))
    return made


def test_summary_of_hand_made_episodes():
    ep = Episodes(success=torch.tensor([True, False, True, False]), steps=torch.tensor([200, 1000, 600, 1000]),
                  final_distance=torch.tensor([0.5, 10.0, 1.0, 20.0]), progress=torch.tensor([1.0, 0.5, 0.9, 0.0]))
    s = summarize(ep, 1000)
    assert s["success_rate"] == 0.5 and s["completed"] == 2 and s["episodes"] == 4
    assert s["avg_time_left"] == pytest.approx((0.8 + 0.4) / 2)  # over successful episodes only
    assert s["mean_final_distance"] == pytest.approx(7.875) and s["mean_progress"] == pytest.approx(0.6)
    assert "by_barriers" not in s
    split = summarize(Episodes(ep.success, ep.steps, ep.final_distance, ep.progress, torch.tensor([0, 2, 2, 2]),
                               torch.tensor([False, True, False, False])), 1000)
    assert split["by_barriers"] == {"0": {"episodes": 1, "success_rate": 1.0},
                                    "2": {"episodes": 3, "success_rate": pytest.approx(1 / 3)}}
    assert split["by_start_line"] == {"open": {"episodes": 3, "success_rate": pytest.approx(2 / 3)},
                                      "blocked": {"episodes": 1, "success_rate": 0.0}}
    assert "by_start_line" not in s
    open_only = Episodes(ep.success, ep.steps, ep.final_distance, ep.progress, start_blocked=torch.zeros(4, dtype=torch.bool))
    assert summarize(open_only, 1000)["by_start_line"] == {"open": {"episodes": 4, "success_rate": 0.5}}
    none = Episodes(success=torch.zeros(2, dtype=torch.bool), steps=torch.full((2,), 1000),
                    final_distance=torch.ones(2), progress=torch.zeros(2))
    assert summarize(none, 1000)["avg_time_left"] == 0.0


def test_eval_seeds_never_overlap_training_seeds():
    assert eval_level_seed(0) == EVAL_SEED_BASE >= TRAIN_SEED_LIMIT
    assert hive.main(["train", "--seed", str(TRAIN_SEED_LIMIT), "--no-compile"]) == 2  # training refuses it


def test_eval_is_deterministic_and_counts_each_world_once(ckpts, capsys, tmp_path):
    rows = tmp_path / "ep.jsonl"
    runs = []
    for _ in range(2):
        hive.main(["eval", "--ckpt", ckpts["hive"], *FAST, "--out", str(rows)])
        runs.append(json.loads(capsys.readouterr().out.strip().splitlines()[-1]))
    assert runs[0] == runs[1] and runs[0]["episodes"] == 6 and runs[0]["ants"] == 3
    per_episode = [json.loads(line) for line in rows.read_text().splitlines()]
    assert len(per_episode) == 6 and sum(r["success"] for r in per_episode) == runs[0]["completed"]
    assert all(1 <= r["steps"] <= 40 for r in per_episode)  # the first episode only, within max_steps
    assert all(r["barriers"] in (0, 1) for r in per_episode)  # the test world has one barrier slot


def test_team_size_list_and_conditions(ckpts, capsys):
    assert hive.main(["eval", "--ckpt", ckpts["hive"], *FAST, "--ants", "2-3,5", "--barriers", "0",
                      "--cubes", "0"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert [r["ants"] for r in out["by_ants"]] == [2, 3, 5]


@pytest.mark.parametrize("argv,message", [
    (["--ants", "4"], "joint MLP baseline trained with 3 ants; it cannot run with 4"),
    (["--ants", "0"], "--ants '0' is invalid"),
])
def test_mlp_at_another_team_size_is_a_clear_error(ckpts, capsys, argv, message):
    assert hive.main(["eval", "--ckpt", ckpts["mlp"], *FAST, *argv]) == 2
    assert message in capsys.readouterr().err


def test_missing_and_truncated_checkpoints(ckpts, capsys, tmp_path):
    assert hive.main(["eval", "--ckpt", str(tmp_path / "nope.pt"), *FAST]) == 2
    assert "does not exist" in capsys.readouterr().err
    cut = tmp_path / "cut.pt"
    cut.write_bytes(open(ckpts["hive"], "rb").read()[:1000])
    assert hive.main(["eval", "--ckpt", str(cut), *FAST]) == 2
    assert "truncated or not a torch file" in capsys.readouterr().err


def test_a_model_that_observes_agent_ids_plays_each_team_size_in_a_world_of_its_own(ckpts, capsys, monkeypatch):
    """Agent ids are slot / (slots - 1), so in a shared world of 4 slots a 2-ant team would
    see ids 0 and 1/3 instead of the 0 and 1 it sees alone."""
    from eval import protocol

    calls, real = [], protocol.evaluate_checkpoint
    monkeypatch.setattr(protocol, "evaluate_checkpoint", lambda *a, **k: calls.append(k["slots"]) or real(*a, **k))
    for model in ("hive-ids", "hive"):
        assert hive.main(["eval", "--ckpt", ckpts[model], "--ants", "2,4", *FAST]) == 0
    assert calls == [None, None, 4, 4]
    runs = [r["by_ants"] for r in map(json.loads, capsys.readouterr().out.strip().splitlines())]
    assert [r["ants"] for r in runs[0]] == [2, 4]


@pytest.mark.parametrize("model", ["hive", "hive-lstm"])
def test_a_team_size_list_masks_spare_slots_and_matches_each_size_alone(ckpts, capsys, tmp_path, model):
    """--ants 2,4 runs one world of 4 slots (one compiled step); its 2-ant worlds start and end
    as the worlds of a 2-slot evaluation (the recurrent hive mind included)."""
    alone = tmp_path / "alone.jsonl"
    hive.main(["eval", "--ckpt", ckpts[model], "--ants", "2", *FAST, "--out", str(alone)])
    single = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    listed = tmp_path / "listed.jsonl"
    hive.main(["eval", "--ckpt", ckpts[model], "--ants", "2,4", *FAST, "--out", str(listed)])
    both = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["by_ants"]
    assert [r["ants"] for r in both] == [2, 4] and both[0] == single
    rows = lambda p: [json.loads(line) for line in p.read_text().splitlines()]  # noqa: E731
    assert rows(tmp_path / "listed_ants2.jsonl") == rows(alone)


def test_the_scripted_reference_with_masked_slots_matches_its_team_alone():
    from eval.policies import scripted_policy
    from eval.protocol import evaluation_config, run_episodes

    cfg = evaluation_config(SimConfig(num_cubes=1, max_barriers=1, max_steps=60), 2, seed=5)
    alone = run_episodes(scripted_policy(cfg), cfg, 4, progress=False)
    slots = cfg.replace(num_ants=4)
    masked = run_episodes(scripted_policy(slots), slots, 4, progress=False, active=2)
    assert alone.steps.tolist() == masked.steps.tolist()
    torch.testing.assert_close(alone.progress, masked.progress)


def test_averaged_checkpoints_hold_the_mean_weights_and_evaluate(ckpts, capsys, tmp_path):
    """scripts/average_checkpoints.py: the mean of a checkpoint and a shifted copy is the
    checkpoint shifted by half; the result evaluates; checkpoints of other models are refused."""
    import importlib
    import sys
    from pathlib import Path

    from ppo.checkpoint import load_checkpoint, save_atomic

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    try:
        avg = importlib.import_module("average_checkpoints")
    finally:
        sys.path.pop(0)
    base = load_checkpoint(ckpts["hive"])
    shifted = {**base, "actor_state_dict": {k: v + 2.0 if v.is_floating_point() else v
                                            for k, v in base["actor_state_dict"].items()}}
    save_atomic(shifted, tmp_path / "shifted.pt")
    out = avg.average([ckpts["hive"], str(tmp_path / "shifted.pt")])
    for k, v in base["actor_state_dict"].items():
        torch.testing.assert_close(out["actor_state_dict"][k], v + 1.0 if v.is_floating_point() else v)
    for k, v in base["critic_state_dict"].items():
        torch.testing.assert_close(out["critic_state_dict"][k], v)
    save_atomic(out, tmp_path / "avg.pt")
    assert hive.main(["eval", "--ckpt", str(tmp_path / "avg.pt"), *FAST]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["episodes"] == 6
    with pytest.raises(ValueError, match="holds another model"):
        avg.average([ckpts["mlp"], ckpts["hive"]])


def test_the_clipped_gaussian_mean_matches_its_limits_and_a_monte_carlo_estimate():
    from eval.policies import clipped_gaussian_mean
    m = torch.tensor([-3.0, -1.0, -0.4, 0.0, 0.3, 0.9, 2.5], dtype=torch.float64)
    for s in (0.05, 0.5, 1.0, 3.0):
        x = (m[:, None] + s * torch.randn(len(m), 400_000, dtype=torch.float64,
                                            generator=torch.Generator().manual_seed(0))).clamp(-1, 1)
        torch.testing.assert_close(clipped_gaussian_mean(m, torch.tensor(s, dtype=torch.float64)), x.mean(1),
                                   atol=6e-3 * max(s, 0.2), rtol=0)
    tiny, huge = torch.tensor(1e-9, dtype=torch.float64), torch.tensor(1e4, dtype=torch.float64)
    torch.testing.assert_close(clipped_gaussian_mean(m, tiny), m.clamp(-1, 1))  # s -> 0: clip(m)
    torch.testing.assert_close(clipped_gaussian_mean(m * 1e3, huge), 2 * torch.special.ndtr(m * 0.1) - 1,
                               atol=1e-6, rtol=0)  # s -> inf: 2 Phi(m / s) - 1
    assert clipped_gaussian_mean(torch.tensor(0.0), torch.tensor(2.0)) == 0  # symmetric


def test_eval_actions_mean_expected_and_sample(ckpts, capsys, tmp_path):
    """--actions: sampling is seeded (same seed, same result; another seed may differ per
    episode), 'expected' is deterministic, and each is reported in the summary."""
    def run(*extra, out=None):
        argv = ["eval", "--ckpt", ckpts["hive"], *FAST, *extra] + (["--out", str(out)] if out else [])
        assert hive.main(argv) == 0
        return json.loads(capsys.readouterr().out.strip().splitlines()[-1])

    greedy = run(out=tmp_path / "g.jsonl")
    assert greedy["actions"] == "mean"
    a, b = run("--actions", "sample", out=tmp_path / "a.jsonl"), run("--actions", "sample", out=tmp_path / "b.jsonl")
    assert a == b and a["actions"] == "sample"
    assert (tmp_path / "a.jsonl").read_text() == (tmp_path / "b.jsonl").read_text()
    assert (tmp_path / "a.jsonl").read_text() != (tmp_path / "g.jsonl").read_text()  # the noise reached the world
    e1, e2 = run("--actions", "expected"), run("--actions", "expected")
    assert e1 == e2 and e1["actions"] == "expected"
    assert hive.main(["eval", "--policy", "random", *FAST, "--actions", "sample"]) == 2
    err = capsys.readouterr().err
    assert "--actions sample is for a checkpoint's action distribution" in err and err.count("\n") == 1


def test_actor_policy_actions_are_the_mean_its_clipped_expectation_or_seeded_draws(ckpts):
    from eval.policies import actor_policy, clipped_gaussian_mean
    from ppo.checkpoint import load_policy
    from sim.env import HiveEnv

    actor, _, sim = load_policy(ckpts["hive"])
    env = HiveEnv(sim, 4, compile=False)
    obs = env.get_observations()
    with torch.no_grad():
        actor.distribution.log_std.fill_(0.0)  # std 1 in every dimension
    with torch.inference_mode():
        mean = actor_policy(actor, "mean")(obs, env.sim.state)
        exp = actor_policy(actor, "expected")(obs, env.sim.state)
        s1 = actor_policy(actor, "sample", seed=3)(obs, env.sim.state)
        s2 = actor_policy(actor, "sample", seed=3)(obs, env.sim.state)
        s3 = actor_policy(actor, "sample", seed=4)(obs, env.sim.state)
    assert mean.shape == (4, sim.num_ants, 3)
    torch.testing.assert_close(exp, clipped_gaussian_mean(mean, torch.ones(3)))
    assert torch.equal(s1, s2) and not torch.equal(s1, s3)
    noise = s1 - mean  # standard normal draws
    assert 0.3 < noise.std() < 3 and not torch.equal(s1, mean)
    with pytest.raises(ValueError, match="actions = 'greedy' is not one of mean, expected, sample"):
        actor_policy(actor, "greedy")


def test_a_weaker_push_per_ant_is_a_probe_the_summary_names(ckpts, capsys):
    """--ant-force changes only each ant's force: four ants at 20 push with at most 80, under
    the MacGuffin's ground friction (0.5 x 20 kg x 9.8 = 98), so it cannot move."""
    from eval.policies import scripted_policy
    from eval.protocol import evaluation_config, run_episodes

    base = SimConfig(num_cubes=0, max_barriers=0, max_steps=120)
    full, weak = evaluation_config(base, 4, seed=5), evaluation_config(base, 4, seed=5, ant_force=20.0)
    assert weak.ant_force == 20.0 and weak.replace(ant_force=full.ant_force) == full
    moved, stuck = (run_episodes(scripted_policy(c), c, 4, progress=False) for c in (full, weak))
    assert stuck.progress.abs().max() < 1e-3 < moved.progress.min()
    hive.main(["eval", "--ckpt", ckpts["hive"], *FAST, "--ant-force", "50"])
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["ant_force"] == 50.0
    assert hive.main(["eval", "--ckpt", ckpts["hive"], *FAST, "--ant-force", "-1"]) == 2
    assert "SimConfig.ant_force = -1.0 is invalid: it must be a finite number > 0." in capsys.readouterr().err


def test_ant_mass_with_ant_force_gives_more_push_at_the_trained_speed(ckpts, capsys):
    """An ant starts each step at rest, so a full drive covers sum_k k h^2 (F/m - mu g) =
    10 h^2 (F/m - mu g) per step (4 substeps of h = 0.01 s): 0.4951 at F = 100, m = 0.2 and
    again at F = 200, m = 0.4 (the probe's premise: more push, same speed), 0.9951 at F = 200,
    m = 0.2. The summary names the mass; a bad one gives one error sentence."""
    from eval.protocol import evaluation_config
    from sim.scene import make_scene
    from sim.world import Sim

    base = SimConfig(num_cubes=0, max_barriers=0)
    mu_g = base.ground_friction * base.gravity
    for force, mass in ((None, None), (200.0, None), (200.0, 0.4)):
        cfg = evaluation_config(base, 1, seed=5, ant_force=force, ant_mass=mass)
        assert cfg.replace(ant_force=base.ant_force, ant_mass=base.ant_mass) == evaluation_config(base, 1, seed=5)
        sim = Sim(cfg, 1)
        sim.set_state(make_scene(cfg, ants=[(-10.0, 0.0, 0.0)], boxes={}))
        drive = torch.zeros(1, cfg.num_ants, 3)
        drive[..., 0] = 1.0
        for _ in range(5):
            sim.step(drive)
        expect = 5 * 10 * 0.01 ** 2 * (cfg.ant_force / cfg.ant_mass - mu_g)
        assert sim.state.ant_pos[0, 0, 0].item() + 10.0 == pytest.approx(expect, abs=1e-4)
    hive.main(["eval", "--ckpt", ckpts["hive"], *FAST, "--ant-force", "160", "--ant-mass", "0.32"])
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert (summary["ant_force"], summary["ant_mass"]) == (160.0, 0.32)
    assert hive.main(["eval", "--ckpt", ckpts["hive"], *FAST, "--ant-mass", "0"]) == 2
    assert "SimConfig.ant_mass = 0.0 is invalid: it must be a finite number > 0." in capsys.readouterr().err


def test_reference_policies_by_name_and_a_bad_name_refused():
    """`hive.py eval --policy` names: the detour plays the straight push where nothing stands in
    the way (same actions on an open floor), random is seeded, anything else is refused."""
    from eval.policies import reference_policy
    from sim.scene import make_scene

    cfg = SimConfig(num_ants=3, num_cubes=0, max_barriers=1)
    st = make_scene(cfg, ants=[(-8.0, -2.0, 0.0), (3.0, 4.0, 1.0), (0.0, -5.0, 2.0)], boxes={0: (0.0, 0.0, 0.3, 3, 3)},
                    goal=(12.0, 3.0))
    obs = TensorDict({"mask": st.ant_active.T}, batch_size=[1])
    straight, *detours = (reference_policy(n, cfg)(obs, st) for n in ("scripted", "detour", "detour-view",
                                                                     "detour-memory"))
    assert straight.shape == (1, 3, 3)
    for detour in detours:  # the team's detours too: nothing seen, nothing to go round
        torch.testing.assert_close(detour, straight)
    r1, r2 = (reference_policy("random", cfg, seed=4)(obs, st) for _ in range(2))
    assert torch.equal(r1, r2) and r1.abs().max() <= 1
    with pytest.raises(ValueError, match="not one of scripted, detour, detour-view, detour-memory, random"):
        reference_policy("checkpoint", cfg)


@pytest.mark.parametrize("model", ["hive", "hive-lstm"])
def test_a_shuffled_or_mean_command_is_what_the_ants_act_on(ckpts, model, tiny_checkpoint):
    """intervene_command rewrites the command's part of every ant's head: rolled by one world
    ('shuffled') or averaged over the worlds ('mean'); with every world alike both are the
    team's own, and removing the hook restores the actor."""
    from eval.policies import actor_policy, intervene_command
    from ppo.checkpoint import load_policy
    from sim.env import HiveEnv

    actor, _, sim = load_policy(ckpts[model])
    with torch.no_grad():
        actor.head_cmd.weight.normal_()  # a command that moves the ants (a one-iteration one barely does)
    obs = HiveEnv(sim, 4, compile=False).get_observations()

    def play(o, command="own"):
        actor.reset()  # the recurrent actor acts on c_{t-1}: play two steps from a fresh state
        handle = intervene_command(actor, command)
        with torch.inference_mode():
            actor_policy(actor)(o, None)
            out = actor_policy(actor)(o, None)
        if handle is not None:
            handle.remove()
        return out, actor.last_command_part.squeeze(-2), actor.last_obs_part

    own, own_part, own_obs = play(obs)
    for command, expect in (("shuffled", own_part.roll(1, dims=0)), ("mean", own_part.mean(0).expand_as(own_part))):
        acts, part, obs_part = play(obs, command)
        torch.testing.assert_close(part, expect)
        assert torch.equal(obs_part, own_obs) and not torch.equal(acts, own)
    assert torch.equal(play(obs)[0], own)  # the hook is gone
    alike = obs[:1].expand(4).clone()
    same = play(alike)[0]
    for command in ("shuffled", "mean"):
        torch.testing.assert_close(play(alike, command)[0], same)
    with pytest.raises(ValueError, match="command = 'swap' is not one of own, shuffled, mean"):
        intervene_command(actor, "swap")
    handle = intervene_command(actor, "mean")
    with pytest.raises(RuntimeError, match="is for one rollout step of B worlds"):
        actor.head_cmd(torch.zeros(2, 4, actor.head_cmd.in_features))  # an update-shaped batch
    handle.remove()
    nopool = load_policy(tiny_checkpoint("hive", 3, SimConfig(num_cubes=1, max_barriers=1, max_steps=40), pooling="none"))[0]
    for other, what in ((load_policy(ckpts["mlp"])[0], "the joint MLP baseline"), (nopool, "a HIVE model without pooling")):
        with pytest.raises(ValueError, match=f"needs a team command, and {what} has none"):
            intervene_command(other, "shuffled")


def test_eval_command_is_reported_and_refused_without_a_team_command(ckpts, capsys, tiny_checkpoint, monkeypatch):
    from eval import protocol

    seen, real = [], protocol.intervene_command
    monkeypatch.setattr(protocol, "intervene_command", lambda actor, c: seen.append(c) or real(actor, c))

    def run(ckpt, *extra):
        code = hive.main(["eval", "--ckpt", ckpt, *FAST, *extra])
        cap = capsys.readouterr()
        return code, (json.loads(cap.out.strip().splitlines()[-1]) if code == 0 else cap.err)

    code, own = run(ckpts["hive"])
    assert code == 0 and "command" not in own
    code, shuffled = run(ckpts["hive"], "--ants", "3,2", "--command", "shuffled")
    assert code == 0 and [r["command"] for r in shuffled["by_ants"]] == ["shuffled", "shuffled"]
    assert seen == ["own", "shuffled", "shuffled"]  # reached the actor of each team size
    nopool = tiny_checkpoint("hive", 3, SimConfig(num_cubes=1, max_barriers=1, max_steps=40), pooling="none")
    for ckpt, what in ((ckpts["mlp"], "the joint MLP baseline"), (nopool, "a HIVE model without pooling")):
        code, err = run(ckpt, "--command", "mean")
        assert code == 2 and f"command = 'mean' needs a team command, and {what} has none; use 'own'." in err
        assert err.count("\n") == 1
    assert hive.main(["eval", "--policy", "scripted", *FAST, "--command", "mean"]) == 2
    assert "--command mean is for a checkpoint's team command" in capsys.readouterr().err


def test_command_test_finds_no_use_of_a_command_the_ants_cannot_see(ckpts, tmp_path, monkeypatch):
    """scripts/command_test.py: with head_cmd zeroed the ants never see the command, so the
    shuffled and mean commands play every level exactly as the own one (z = 0). (That a
    rewritten command reaches the actions: the test above.)"""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    from command_test import command_test, markdown
    from ppo.checkpoint import load_checkpoint, save_atomic

    from eval import protocol

    seen, real = [], protocol.intervene_command
    monkeypatch.setattr(protocol, "intervene_command", lambda actor, c: seen.append(c) or real(actor, c))
    ckpt = load_checkpoint(ckpts["hive"])
    ckpt["actor_state_dict"]["head_cmd.weight"].zero_()
    save_atomic(ckpt, tmp_path / "blind.pt")
    row = command_test("blind", str(tmp_path / "blind.pt"), tmp_path, [3, 2], episodes=6, seed=5, compile=False)
    assert seen == ["own", "shuffled", "mean"] * 2
    for A in (3, 2):
        assert row[f"own_{A}"] == row[f"shuffled_{A}"] == row[f"mean_{A}"] and row[f"z_shuffled_{A}"] == row[f"z_mean_{A}"] == 0.0
        files = [(tmp_path / f"blind-{k}_ants{A}_episodes.jsonl").read_text() for k in ("own", "shuffled", "mean")]
        assert files[0] == files[1] == files[2] and files[0].count("\n") == 6
    table = markdown([row], [3]).splitlines()
    assert table[0] == "| checkpoint | own, 3 ants | shuffled, 3 ants | mean, 3 ants |" and table[2].startswith("| `blind` | ")
