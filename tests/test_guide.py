"""Guided training (ppo.guide): the teacher's labels, the imitation step and its schedule, the CLI."""

import math

import pytest
import torch

import hive
from eval.policies import Detour, TeamDetour, detour_policy
from nets.config import ModelConfig
from ppo.checkpoint import load_checkpoint, load_policy
from ppo.config import PPOConfig
from ppo.guide import GuideConfig, GuidedEnv
from ppo.train import HiveRunner
from sim.config import ConfigError, SimConfig
from sim.scene import make_scene
from sim.world import Sim
from test_ppo import collect
from test_train_cli import metrics, train

ANTS = [(-10.0, -4.0 + 2 * i, 0.0) for i in range(5)]
MACGUFFIN = (-6.0, 0.0, 0.0, 3, 3)
WALL = (0.0, 2.0, 0.0, 0.5, 16.0)  # across the MacGuffin's straight line to the goal at (8, 0)


def test_the_imitation_rate_is_full_then_falls_linearly_to_zero_inside_its_window():
    g = GuideConfig(teacher="detour", learning_rate=1e-3, window=(0.5, 0.8))
    assert g.rate_at(0.0) == g.rate_at(0.5) == 1e-3
    assert g.rate_at(0.65) == pytest.approx(5e-4) and g.rate_at(0.8) == 0 and g.rate_at(1.0) == 0
    with pytest.raises(ConfigError, match=r"GuideConfig.window = \(0.8, 0.5\) is invalid: give two fractions"):
        GuideConfig(window=(0.8, 0.5))
    with pytest.raises(ConfigError, match="GuideConfig.teacher = 'oracle' is invalid: choose one of none, detour"):
        GuideConfig(teacher="oracle")


@pytest.mark.parametrize("wall", [True, False])
def test_guided_observations_hold_the_detours_action_and_weigh_only_bent_routes(wall):
    cfg = SimConfig(num_ants=5, num_cubes=0, max_barriers=1)
    boxes = {0: MACGUFFIN, 1: WALL} if wall else {0: MACGUFFIN}
    envs = {only: GuidedEnv(cfg, 1, only_detours=only) for only in (True, False)}
    for env in envs.values():
        env.sim.set_state(make_scene(cfg, ants=ANTS, boxes=boxes, goal=(8.0, 0.0)))
    obs = envs[True].get_observations()
    torch.testing.assert_close(obs["teacher"], detour_policy(cfg)(obs, envs[True].sim.state))
    assert obs["teacher"].shape == (1, 5, 3)
    assert obs["teacher_weight"].tolist() == [1.0 if wall else 0.0]  # imitated only where the route bends
    assert envs[False].get_observations()["teacher_weight"].tolist() == [1.0]  # everywhere without only_detours


def test_the_detour_rebuilds_its_routes_when_a_reset_brings_new_levels_under_the_same_episode_numbers():
    cfg = SimConfig(num_ants=3, num_cubes=1)
    sim = Sim(cfg, 6)
    teacher = Detour(cfg)
    teacher.refresh(sim.state.level)
    old_key = teacher.graph["key"].clone()
    sim.set_curriculum(goal_distance_scale=0.4, ant_spawn_radius=5.0)
    sim.reset()  # every world back at episode 0, on other levels (nearer goals)
    assert sim.state.level.episode.tolist() == [0] * 6
    teacher.refresh(sim.state.level)
    fresh = Detour(cfg)
    fresh.refresh(sim.state.level)
    assert not torch.equal(old_key, fresh.graph["key"])
    for k, v in fresh.graph.items():
        torch.testing.assert_close(teacher.graph[k], v)
    torch.testing.assert_close(teacher.steer(sim.state)[0], fresh.steer(sim.state)[0])


def test_the_team_detour_goes_round_the_end_it_sees_nearer_where_the_level_detour_knows_the_other_is():
    # A wall at x = 5 from y = -19 to 13; the MacGuffin at y = -1 before it, the goal behind it.
    # The level's detour goes over the top (14 up, against 18 down). The team, at x = -1.5 from
    # y = -3 to 3, sees the wall only from y = -9.94 to 9.94 (its outer ants' rays at +-48
    # degrees; at 60 the wall is beyond range), so the nearer seen end is the lower one. The
    # route's first vertex is the grown octagon's corner on that end's near side, 2 tan(22.5
    # degrees) beyond the end (the octagon keeps 2 units off the faces).
    cfg = SimConfig(num_ants=5, num_cubes=0, max_barriers=1)
    ants = [(-1.5, -3.0 + 1.5 * i, 0.0) for i in range(5)]
    st = make_scene(cfg, ants=ants, boxes={0: (1.0, -1.0, 0.0, 3, 3), 1: (5.0, -3.0, 0.0, 0.5, 32.0)}, goal=(10.0, -1.0))
    level, team = Detour(cfg), TeamDetour(cfg)
    level.refresh(st.level)
    team.refresh(st.level)
    corner = 2 * math.tan(math.pi / 8)
    assert level.waypoint(st)[:, 0].tolist() == pytest.approx([5 - 2.25, 13 + corner], abs=5e-3)
    assert team.waypoint(st)[:, 0].tolist() == pytest.approx([5 - 2.25, -(3 + 6.25 * math.tan(0.8 * math.pi / 3)) - corner], abs=5e-3)
    actions, bends = team.steer(st)
    assert actions.shape == (1, 5, 3) and bends.tolist() == [True]
    open_level = make_scene(cfg, ants=ants, boxes={0: (1.0, -1.0, 0.0, 3, 3)}, goal=(10.0, -1.0))
    torch.testing.assert_close(team.waypoint(open_level), open_level.level.goal_pos)


def test_the_team_detour_with_memory_goes_round_what_it_saw_until_its_level_changes():
    cfg = SimConfig(num_ants=5, num_cubes=0, max_barriers=1)
    wall = (5.0, -3.0, 0.0, 0.5, 32.0)
    near = [(-1.5, -3.0 + 1.5 * i, 0.0) for i in range(5)]
    far = [(-15.0, -3.0 + 1.5 * i, 0.0) for i in range(5)]  # 19.75 from the wall's face: out of range
    scene = lambda ants, bar: make_scene(cfg, ants=ants, boxes={0: (1.0, -1.0, 0.0, 3, 3), 1: bar},  # noqa: E731
                                         goal=(10.0, -1.0))
    view, memory = TeamDetour(cfg), TeamDetour(cfg, memory=True)
    for team in (view, memory):
        team.refresh(scene(near, wall).level)
        team.steer(scene(near, wall))
    seen = memory.waypoint(scene(near, wall))
    away = scene(far, wall)  # the same level (the same key), the team out of the wall's range
    for team in (view, memory):
        team.refresh(away.level)
    torch.testing.assert_close(view.waypoint(away), away.level.goal_pos)  # sees nothing: straight on
    torch.testing.assert_close(memory.waypoint(away), seen)  # remembers the wall's lower seen end
    moved = scene(far, (5.0, -2.0, 0.0, 0.5, 32.0))  # another level: what was seen is forgotten
    memory.refresh(moved.level)
    torch.testing.assert_close(memory.waypoint(moved), moved.level.goal_pos)
    with pytest.raises(RuntimeError, match="refresh"):
        TeamDetour(cfg).steer(away)


def test_the_team_detour_with_memory_steers_as_by_the_states_own_memory_in_a_world_that_keeps_one():
    cfg = SimConfig(num_ants=3, num_cubes=1, max_barriers=2, max_steps=12)
    kept = cfg.replace(barrier_memory=True)
    sims = {c: Sim(c, 8) for c in (cfg, kept)}
    teams = {c: TeamDetour(c, memory=True) for c in sims}
    torch.manual_seed(0)
    for t in range(15):  # across the time-out at step 12, where every world's memory restarts
        actions = {}
        for c, sim in sims.items():
            teams[c].refresh(sim.state.level)
            actions[c] = teams[c].steer(sim.state)[0]
        torch.testing.assert_close(actions[cfg], actions[kept])
        noise = torch.rand(8, 3, 3) * 0.4 - 0.2
        for sim in sims.values():
            sim.step(actions[cfg] + noise)
    assert sims[kept].state.seen_any.any()


def guided_runner(B=6, T=8, only_detours=False, imitate="action"):
    cfg = SimConfig(num_ants=3, num_cubes=1, max_barriers=1)
    torch.manual_seed(0)
    env = GuidedEnv(cfg, B, only_detours=only_detours)
    info = {"run": "test", "model": ModelConfig(action_dist="discrete", width=16, heads=2).to_dict(),
            "ppo": PPOConfig(steps_per_env=T, epochs=1, minibatches=2).to_dict(), "sim": {}, "num_ants": 3,
            "ants": "3", "worlds": B, "seed": 0,
            "guide": GuideConfig(teacher="detour", minibatches=2, only_detours=only_detours,
                                  imitate=imitate).to_dict()}
    return env, HiveRunner(env, info, None, "cpu")


@pytest.mark.parametrize("imitate,buckets", [("action", 4 * 8 * 5), ("move", 4 * 8)])
def test_the_imitation_loss_of_a_uniform_actor_is_the_log_of_its_bucket_count_and_ignores_unweighted_samples(
        imitate, buckets):
    env, runner = guided_runner(imitate=imitate)
    alg = runner.alg
    last = alg.actor.head_rest[-1]
    with torch.no_grad():  # zero logits: every categorical uniform
        last.weight.zero_()
        last.bias.zero_()
    obs = env.get_observations()
    amount = torch.linalg.vector_norm(obs["teacher"][..., :2], dim=-1)
    assert (amount > 0.5).all()  # the teacher walks at full amount: 4 amounts x 8 angles (x 5 turns) per ant
    assert obs["teacher_weight"].tolist() == [1.0] * 6  # every sample imitated (only_detours off)
    assert alg.imitation_loss(obs).item() == pytest.approx(math.log(buckets), rel=1e-5)
    # a trained actor: a sample of weight 0 counts for nothing, whatever its teacher's action
    torch.manual_seed(1)
    with torch.no_grad():
        last.weight.normal_()
    two = obs[:2].clone()
    two["teacher_weight"] = torch.tensor([1.0, 0.0])
    first_only = alg.imitation_loss(obs[:1])
    torch.testing.assert_close(alg.imitation_loss(two), first_only)
    two["teacher"][1] = -two["teacher"][1]
    torch.testing.assert_close(alg.imitation_loss(two), first_only)
    turned = obs[:1].clone()
    turned["teacher"][..., 2] = torch.where(turned["teacher"][..., 2] > 0, -1.0, 1.0)  # another turn bucket
    changed = not torch.allclose(alg.imitation_loss(turned), first_only)
    assert changed == (imitate == "action")  # imitating the move only, the teacher's turn does not count


def test_the_move_log_probability_leaves_out_the_turn_in_both_distributions():
    from nets.distribution import AntCategorical, AntGaussian

    torch.manual_seed(0)
    a = torch.rand(4, 2 * 3) * 2 - 1  # 4 samples, 2 ants
    mask = torch.tensor([[True, True], [True, False], [True, True], [False, True]])
    g = AntGaussian(3, init_std=0.5)
    mean = torch.randn(4, 6)
    g.update(mean, mask)
    z = ((a - mean) / 0.5).view(4, 2, 3)[..., :2]
    by_hand = ((-0.5 * z * z - math.log(0.5) - 0.5 * math.log(2 * math.pi)).sum(-1) * mask).sum(-1)
    torch.testing.assert_close(g.move_log_prob(a), by_hand)
    c = AntCategorical(3)
    c.update(torch.randn(4, 2 * 17), mask)
    executed = c.sample()
    turn_only = executed.view(4, 2, 3).clone()
    turn_only[..., :2] = 0  # amount 0: the move's probability is the amount's alone
    la = c._lpt[:4]  # (4 amounts, 4 samples, 2 ants)
    lt = c._lpt[12:]
    pick = lambda lp, i: lp.gather(0, i.view(1, 4, 2)).squeeze(0)  # noqa: E731
    zero = torch.zeros(4, 2, dtype=torch.long)
    torch.testing.assert_close(c.move_log_prob(turn_only.flatten(1)), (pick(la, zero) * mask).sum(-1))
    turn = torch.round(2 * turn_only[..., 2] + 2).long()
    torch.testing.assert_close(c.log_prob(turn_only.flatten(1)) - c.move_log_prob(turn_only.flatten(1)),
                               (pick(lt, turn) * mask).sum(-1))


def test_the_imitation_step_moves_the_actor_towards_the_teacher_and_leaves_the_critic():
    T = 8
    env, runner = guided_runner(T=T)
    alg = runner.alg
    collect(env, alg, T)
    obs = alg.storage.observations.flatten(0, 1)
    critic = {k: v.clone() for k, v in alg.critic.state_dict().items()}
    before = alg.imitation_loss(obs).item()
    alg.imitation_rate = 1e-2
    for _ in range(10):
        alg._imitate()
    after = alg.imitation_loss(obs).item()
    assert after < before - 0.5, (before, after)
    assert all(torch.equal(v, alg.critic.state_dict()[k]) for k, v in critic.items())
    # at rate 0 the update is rsl-rl's PPO alone: no imitation loss, no imitation step
    alg.imitation_rate = 0.0
    steps = alg.imitation_optimizer.state_dict()["state"][0]["step"].item()
    loss_dict, stats = alg.update()
    assert "imitation" not in loss_dict and stats["Guide/imitation_rate"] == 0.0
    assert alg.imitation_optimizer.state_dict()["state"][0]["step"].item() == steps == 10 * 2


def test_guided_training_through_the_cli_saves_its_teacher_and_resumes_its_schedule(tmp_path):
    guided = ["--action-dist", "discrete", "--guide.teacher", "detour", "--guide.minibatches", "2"]
    r = train(tmp_path, "--run", "g", "--iterations", "2", *guided)
    assert r.returncode == 0, r.stderr[-2000:]
    run = tmp_path / "g"
    ckpt = load_checkpoint(run / "latest.pt")
    assert ckpt["infos"]["hive"]["guide"]["teacher"] == "detour"
    steps = lambda c: int(c["imitation_optimizer_state_dict"]["state"][0]["step"])  # noqa: E731
    assert steps(ckpt) == 2 * 2  # both iterations imitated: progress 0 and 0.5, before the window (0.5, 0.8) falls
    r = train(tmp_path, "--run", "g", "--iterations", "3", "--resume")
    assert r.returncode == 0, r.stderr[-2000:]
    third = load_checkpoint(run / "latest.pt")
    assert steps(third) == 3 * 2  # the third update imitated at the rate of progress 2/3
    assert third["imitation_optimizer_state_dict"]["param_groups"][0]["lr"] == pytest.approx(1e-3 * (0.8 - 2 / 3) / 0.3)
    assert [m["imitation_rate"] for m in metrics(run)] == pytest.approx([1e-3, 0.0, 0.0])
    actor, model, _ = load_policy(run / "latest.pt")  # evaluation reads a guided checkpoint like any other
    assert model.action_dist == "discrete"


def test_a_recurrent_model_is_refused_guidance_in_one_sentence(tmp_path, capsys):
    assert hive.main(["train", "--logdir", str(tmp_path), "--no-compile", "--model", "hive-lstm",
                      "--guide.teacher", "detour"]) == 2
    err = capsys.readouterr().err
    assert "--model hive-lstm has hidden states the imitation pass does not replay" in err
    assert err.startswith("error: ") and err.count("\n") == 1
