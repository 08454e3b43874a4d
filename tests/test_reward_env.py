"""Reward equations, episode ends, auto-reset, and the rsl-rl VecEnv contract."""

import math

import pytest
import torch
from tensordict import TensorDict

from sim import observe
from sim.config import SimConfig
from sim.env import HiveEnv
from sim.scene import make_scene
from sim.world import Sim

PUSH = [(-2.0, 0.0), (-2.0, -1.0), (-2.0, 1.0), (-3.0, -0.5), (-3.0, 0.5)]


def test_progress_term_sums_to_alpha_along_a_path_to_the_goal():
    cfg = SimConfig(progress_scale=2.0, stationary_penalty=0.0, success_bonus=0.0)
    goal = torch.tensor([[10.0], [-4.0]])
    start = torch.tensor([[-12.0], [3.0]])
    d0 = torch.linalg.vector_norm(start - goal, dim=0)
    # A wiggly path: progress telescopes, so only the end points matter.
    ts = torch.linspace(0, 1, 37)
    path = start + (goal - start) * ts + torch.stack([torch.sin(7 * ts), torch.cos(5 * ts) - 1])[:, None, :].squeeze(1) * (1 - ts)
    d = torch.linalg.vector_norm(path - goal, dim=0)
    r = observe.reward(cfg, d[:-1], d[1:], d0.expand(36), torch.ones(36), torch.zeros(36, dtype=torch.bool))
    assert r.sum().item() == pytest.approx(2.0, abs=1e-5)


def test_carrying_to_the_goal_pays_progress_plus_success_and_ends_the_episode():
    cfg = SimConfig(num_cubes=0, max_barriers=0, stationary_penalty=0.0)
    st = make_scene(cfg, ants=[(x, y, 0.0) for x, y in PUSH], boxes={0: (0.0, 0.0, 0.0, 3.0, 3.0)}, goal=(9.0, 0.0))
    sim = Sim(cfg, 1)
    sim.set_state(st)
    a = torch.zeros(1, cfg.num_ants, 3)
    a[..., 0] = 1.0
    total = 0.0
    for _ in range(200):
        out = sim.step(a)
        total += out.reward.item()
        if out.done.item():
            break
    assert out.terminated.item() and not out.truncated.item()
    p = out.final_progress.item()
    assert p >= 1 - 1.5 * math.sqrt(2) / 9.0  # the centre is inside the 3 x 3 goal square
    assert total == pytest.approx(p + cfg.success_bonus, abs=1e-4)
    assert sim.state.step_count.item() == 0  # a new episode began
    assert not torch.equal(sim.state.poly_pos[:, 0], torch.tensor([[p * 9.0], [0.0]]))


def test_stationary_penalty_per_step_when_nothing_moves():
    cfg = SimConfig(num_cubes=0, max_barriers=0)
    st = make_scene(cfg, ants=[(-8.0, 5.0, 0.0)], boxes={0: (0.0, 0.0, 0.0, 3.0, 3.0)})
    sim = Sim(cfg, 1)
    sim.set_state(st)
    for _ in range(3):
        out = sim.step(torch.zeros(1, cfg.num_ants, 3))
        assert out.reward.item() == pytest.approx(-cfg.stationary_penalty, abs=1e-9)


def test_time_out_is_truncation_and_returns_the_next_episodes_first_obs():
    cfg = SimConfig(max_steps=5)
    sim = Sim(cfg, 3)
    first_level = sim.state.level.poly_pos.clone()
    for t in range(5):
        out = sim.step(torch.zeros(3, cfg.num_ants, 3))
        assert out.done.tolist() == [t == 4] * 3
    assert out.truncated.all() and not out.terminated.any()
    assert torch.all(out.episode_length == 5)
    steps_left = out.obs[:, :, 8 + 2 * cfg.lidar_rays]
    assert torch.all(steps_left == 1.0)  # a fresh episode: all its steps remain
    assert torch.all(sim.state.level.episode == 1)
    assert not torch.equal(sim.state.level.poly_pos, first_level)
    # The observation matches the fresh state, not the old one.
    assert torch.allclose(out.obs[:, :, 0] * cfg.arena_half, sim.state.ant_pos[0].T)


def test_vecenv_contract():
    cfg = SimConfig(max_steps=4, min_active_ants=2)
    B, A = 16, cfg.num_ants
    env = HiveEnv(cfg, B)
    assert env.num_envs == B and env.num_actions == 3 * A and env.max_episode_length == 4
    obs = env.get_observations()
    assert isinstance(obs, TensorDict) and obs.batch_size == torch.Size([B])
    assert obs["ants"].shape == (B, A, cfg.obs_dim) and obs["mask"].dtype == torch.bool
    sizes = obs["mask"].sum(1)
    assert sizes.min() >= 2 and sizes.max() <= A and len(set(sizes.tolist())) > 1  # mixed teams in one batch
    assert torch.all(obs["ants"][~obs["mask"]] == 0)
    with pytest.raises(ValueError, match=r"expected \(num_envs, ants \* 3\)"):
        env.step(torch.zeros(B, A, 3))
    for t in range(4):
        obs, rew, dones, extras = env.step(torch.zeros(B, 3 * A))
        assert rew.shape == (B,) and dones.shape == (B,) and extras["time_outs"].shape == (B,)
        assert torch.equal(env.episode_length_buf, torch.full((B,), (t + 1) % 4))
    assert dones.all() and extras["time_outs"].all()
    log = extras["log"]
    assert log["/episode/success_rate"].item() == 0.0
    assert log["/episode/length"].item() == 4.0
    assert set(log) == {"/episode/success_rate", "/episode/progress", "/episode/length"}


def test_setting_episode_length_buf_moves_the_time_out():
    # rsl-rl may start worlds at random points of their episodes.
    cfg = SimConfig(max_steps=6)
    env = HiveEnv(cfg, 4)
    env.episode_length_buf = torch.tensor([0, 2, 4, 5])
    done_at = [None] * 4
    for t in range(1, 7):
        _, _, dones, extras = env.step(torch.zeros(4, 3 * cfg.num_ants))
        for b in range(4):
            if dones[b] and done_at[b] is None:
                done_at[b] = t
                assert extras["time_outs"][b]
    assert done_at == [6, 4, 2, 1]
