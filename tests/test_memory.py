"""The team's memory of the barriers it has seen (SimConfig.barrier_memory): kept, forgotten
at an episode's end, and observed in each ant's frame, against hand-computed numbers."""

import math

import pytest
import torch

from sim import lidar, observe, physics
from sim.config import MEMORY_NUMBERS, SimConfig
from sim.scene import make_scene
from sim.world import Sim

CFG = SimConfig(num_ants=2, num_cubes=1, max_barriers=2, barrier_memory=True)
WALL = {2: (5.0, 0.0, 0.0, 0.5, 20.0)}  # slot 2, the first barrier slot: x in [4.75, 5.25], y in [-10, 10]
SEEN_Y = 4.75 * math.tan(math.pi / 3)  # the ray at 60 degrees meets the face x = 4.75 at 9.5 < 10 (range)


def memory_numbers(obs, ant, slot):
    """The 5 numbers of barrier slot `slot` (0-based among the barrier slots) in one ant's row."""
    start = CFG.obs_dim - MEMORY_NUMBERS * CFG.max_barriers + MEMORY_NUMBERS * slot
    return obs[0, ant, start:start + MEMORY_NUMBERS].tolist()


def test_the_observation_grows_by_five_numbers_per_barrier_slot_only_with_memory():
    assert CFG.obs_dim == CFG.replace(barrier_memory=False).obs_dim + 5 * 2
    with pytest.raises(ValueError, match="barrier_memory = 1 is invalid: it must be True or False"):
        SimConfig(barrier_memory=1)


def test_what_the_team_saw_stays_in_memory_after_it_walks_away_and_is_observed_in_each_ants_frame():
    near = make_scene(CFG, ants=[(0.0, 0.0, 0.0)], boxes=WALL)
    st = observe.remember(CFG, near, physics.polygon_geometry(near), lidar.lidar(CFG, near, physics.polygon_geometry(near))[0])
    assert st.seen_any[:, 0].tolist() == [False, False, True, False]  # MacGuffin, cube, barrier, empty barrier slot
    torch.testing.assert_close(st.seen_lo[:, 2, 0], torch.tensor([4.75, -SEEN_Y]), atol=1e-4, rtol=0)
    torch.testing.assert_close(st.seen_hi[:, 2, 0], torch.tensor([5.25, SEEN_Y]), atol=1e-4, rtol=0)
    # The ant walks to (-8, 3) and turns to face +y: the wall is beyond range, nothing new is
    # seen, the memory holds; in its frame (forward = +y, left = -x) the lowest corner (4.75,
    # -8.227) is 12.75 to its right and 11.227 behind it.
    away = st.replace(ant_pos=torch.tensor([[[-8.0], [-15.0]], [[3.0], [-19.0]]]),
                      ant_dir=torch.tensor([[[0.0], [1.0]], [[1.0], [0.0]]]))
    st2, obs = observe.observe_state(CFG, away, physics.polygon_geometry(away))
    for name in ("seen_lo", "seen_hi", "seen_any"):
        torch.testing.assert_close(getattr(st2, name), getattr(st, name))
    expected = [1.0, (-SEEN_Y - 3.0) / 40, -(4.75 + 8.0) / 40, (SEEN_Y - 3.0) / 40, -(5.25 + 8.0) / 40]
    assert memory_numbers(obs, 0, 0) == pytest.approx(expected, abs=1e-5)
    assert memory_numbers(obs, 0, 1) == [0.0] * 5  # the empty slot
    assert memory_numbers(obs, 1, 0) == [0.0] * 5  # the inactive ant's row is zero


def test_an_episodes_end_forgets_the_memory_and_within_an_episode_it_only_grows():
    cfg = SimConfig(num_ants=5, barrier_memory=True, max_steps=6)
    sim = Sim(cfg, 64)
    torch.manual_seed(0)
    K0 = 1 + cfg.num_cubes
    before = sim.state.seen_any.clone()
    for t in range(1, 7):
        out = sim.step(torch.rand(64, 5, 3) * 2 - 1)
        st = sim.state
        view = lidar.seen_barriers(cfg, st, physics.polygon_geometry(st))[2]
        if t < 6:
            assert not out.done.any()
            assert (st.seen_any[K0:] >= view).all() and (st.seen_any >= before).all()  # it holds what it had
        else:  # every episode ended at the time-out: the new episodes remember only their first view
            assert out.done.all()
            assert torch.equal(st.seen_any[K0:], view) and not st.seen_any[:K0].any()
        before = st.seen_any.clone()
    assert before.any()  # some barrier was seen at all


def test_a_base_trained_without_memory_grows_zero_columns_and_acts_and_values_as_before():
    from tensordict import TensorDict

    from nets.config import ModelConfig
    from ppo.checkpoint import build_models
    from ppo.train import grown_inputs
    from sim.config import ConfigError

    plain, memory = SimConfig(), SimConfig(barrier_memory=True)
    D0, D1 = plain.obs_dim, memory.obs_dim
    torch.manual_seed(0)
    cfg = ModelConfig(width=16, heads=2, action_dist="discrete")
    actor0, critic0 = build_models(cfg, 5, D0)
    actor1, critic1 = build_models(cfg, 5, D1)
    base = {"actor_state_dict": actor0.state_dict(), "critic_state_dict": critic0.state_dict(), "iter": 3}
    grown = grown_inputs(base, plain, memory)
    assert base["actor_state_dict"]["encoder.0.weight"].shape == (16, D0)  # the base is left as it was
    actor1.load_state_dict(grown["actor_state_dict"])
    critic1.load_state_dict(grown["critic_state_dict"])
    ants = torch.randn(4, 5, D1)
    mask = torch.ones(4, 5, dtype=torch.bool)
    full, cut = TensorDict({"ants": ants, "mask": mask}, [4]), TensorDict({"ants": ants[..., :D0], "mask": mask}, [4])
    torch.testing.assert_close(actor1(full), actor0(cut))  # the memory's numbers are read with weight 0
    torch.testing.assert_close(critic1(full), critic0(cut))
    assert grown_inputs(base, plain, plain) is base
    with pytest.raises(ConfigError, match="observes 70 numbers per ant and this run 50; they may differ only by "
                                          "--sim.barrier-memory"):
        grown_inputs(base, plain, SimConfig(lidar_rays=20))
