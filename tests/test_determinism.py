"""Same seed -> same trajectory; a batch equals each world alone; inactive ants change nothing."""

import torch

from sim.config import SimConfig
from sim.world import Sim

CFG = SimConfig(max_steps=12, level_refresh_every=5)  # short episodes: resets happen inside the runs


def actions(B, A, T, seed=0):
    g = torch.Generator().manual_seed(seed)
    return torch.rand(T, B, A, 3, generator=g) * 2 - 1


def test_same_seed_same_trajectory_other_seed_differs():
    acts = actions(3, CFG.num_ants, 20)
    runs = []
    for cfg in (CFG, CFG, CFG.replace(seed=7)):
        sim = Sim(cfg, 3)
        traj = [sim.step(a).obs for a in acts]
        runs.append(torch.stack(traj))
    assert torch.equal(runs[0], runs[1])
    assert not torch.allclose(runs[0], runs[2])


def test_batch_equals_each_world_alone():
    B, T = 4, 20
    acts = actions(B, CFG.num_ants, T)
    batch = Sim(CFG, B)
    alone = [Sim(CFG, 1, world_offset=b) for b in range(B)]
    for t in range(T):
        out = batch.step(acts[t])
        for b, sim in enumerate(alone):
            o = sim.step(acts[t, b:b + 1])
            torch.testing.assert_close(o.obs, out.obs[b:b + 1], atol=1e-5, rtol=0)
            torch.testing.assert_close(o.reward, out.reward[b:b + 1], atol=1e-6, rtol=0)
            assert torch.equal(o.done, out.done[b:b + 1])
    assert batch.state.level.episode.min() >= 1  # the run crossed episode boundaries


def test_masked_out_ant_changes_nothing_for_the_others():
    cfg = SimConfig(max_steps=1000)
    B, A, T = 6, cfg.num_ants, 25
    acts = actions(B, A, T, seed=1)
    mask = torch.ones(B, A, dtype=torch.bool)
    mask[:, 2] = False
    s1, s2 = Sim(cfg, B), Sim(cfg, B)
    s1.set_active(mask)
    # In the second run the inactive ant sits on top of ant 0 and acts differently.
    st = s2.state
    pos = st.ant_pos.clone()
    pos[:, 2] = pos[:, 0] + 0.1
    s2.set_state(st.replace(ant_pos=pos))
    s2.set_active(mask)
    keep = [0, 1, 3, 4]
    for t in range(T):
        a2 = acts[t].clone()
        a2[:, 2] = -a2[:, 2]
        o1, o2 = s1.step(acts[t]), s2.step(a2)
        assert torch.equal(o1.obs[:, keep], o2.obs[:, keep])  # includes every LiDAR ray
        assert torch.equal(o1.obs[:, 2], torch.zeros_like(o1.obs[:, 2]))
        assert torch.equal(s1.state.poly_pos, s2.state.poly_pos)
        assert torch.equal(o1.reward, o2.reward)
    # The inactive ant stayed where it was put.
    assert torch.equal(s2.state.ant_pos[:, 2], pos[:, 2])


def test_blocks_of_worlds_step_like_one_batch():
    B, T = 5, 14
    acts = actions(B, CFG.num_ants, T, seed=3)
    one, blocks = Sim(CFG, B), Sim(CFG, B, block_worlds=2)  # blocks of 2, 2 and 1 worlds
    for t in range(T):
        o1, o2 = one.step(acts[t]), blocks.step(acts[t])
        torch.testing.assert_close(o1.obs, o2.obs, atol=1e-5, rtol=0)
        assert torch.equal(o1.done, o2.done)
    torch.testing.assert_close(one.state.poly_pos, blocks.state.poly_pos, atol=1e-5, rtol=0)


def test_pure_step_function_equals_sim_step():
    from sim.world import step

    sim = Sim(CFG, 3)
    st = sim.state
    a = actions(3, CFG.num_ants, 1, seed=4)[0]
    st2, out = step(CFG, st, a.permute(2, 1, 0), sim.iterations)
    ref = sim.step(a)
    assert torch.equal(out.obs, ref.obs) and torch.equal(out.reward, ref.reward)
    assert torch.equal(st2.poly_pos, sim.state.poly_pos)


def test_state_layout_is_the_same_after_steps_and_resets():
    """Every state tensor keeps its shape and strides across steps, resets and level refreshes
    (zero-size fields included): torch.compile guards on strides, and a change made it
    recompile every compiled piece of the step."""
    from sim.state import flatten
    for cfg in (CFG, CFG.replace(progress_distance="path")):
        sim = Sim(cfg, 3)
        first = [(tuple(x.shape), x.stride()) for x in flatten(sim.state)]
        for a in actions(3, cfg.num_ants, 14):  # past an episode end (12) and two refreshes (5)
            sim.step(a)
        assert [(tuple(x.shape), x.stride()) for x in flatten(sim.state)] == first


def test_the_eager_step_makes_no_tensor_from_python_numbers_after_its_first(monkeypatch):
    """On CUDA a tensor made from Python numbers is a host-to-device copy that syncs the host
    (sim.consts): after a first step and reset, the eager step, resets and level generation
    included, makes none. Both progress measures are played (the path one builds octagons)."""
    made = []
    real = torch.tensor

    def counting(*args, **kwargs):
        made.append(args[0] if args else kwargs.get("data"))
        return real(*args, **kwargs)

    for progress in ("straight", "path"):
        cfg = CFG.replace(max_steps=3, progress_distance=progress)  # a reset every third step
        sim = Sim(cfg, 2)
        acts = actions(2, cfg.num_ants, 8)
        for a in acts[:4]:  # the first episode and the first reset make the constants
            sim.step(a)
        monkeypatch.setattr(torch, "tensor", counting)
        episodes = sim.state.level.episode.clone()
        for a in acts[4:]:
            sim.step(a)
        monkeypatch.setattr(torch, "tensor", real)
        assert (sim.state.level.episode > episodes).all()  # a reset happened while counting
        assert made == [], f"the step made tensors from {made[:3]}"


def test_refreshing_only_the_stale_levels_draws_what_refreshing_all_draws(monkeypatch):
    """The periodic refresh draws only the worlds that started an episode since the last one
    (Sim._refresh_next_levels); with the episodes' ends staggered, the whole state must stay
    bit-equal to a Sim that draws every world at every refresh, and the partial draws must
    really be partial."""
    from sim import levels
    from sim.state import flatten
    sizes = []
    real = levels.generate

    def recording(cfg, world_id, episode, compiled=False):
        sizes.append(world_id.shape[0])
        return real(cfg, world_id, episode, compiled)

    monkeypatch.setattr(levels, "generate", recording)
    B, T = 16, 40
    stale, full = Sim(CFG, B), Sim(CFG, B)
    full._refresh_next_levels = lambda everywhere=True: Sim._refresh_next_levels(full, everywhere=True)
    start = torch.arange(B) % CFG.max_steps  # episode ends spread over the 12 steps
    for sim in (stale, full):
        sim.state = sim.state.replace(step_count=start.to(sim.state.step_count))
    for a in actions(B, CFG.num_ants, T):
        out_s, out_f = stale.step(a), full.step(a)
        assert torch.equal(out_s.obs, out_f.obs) and torch.equal(out_s.reward, out_f.reward)
        for x, y in zip(flatten(stale.state), flatten(full.state), strict=True):
            assert torch.equal(x, y)
    assert stale.state.level.episode.min() >= 2  # every world crossed two episode ends
    assert any(0 < n < B for n in sizes)  # some refreshes drew only part of the batch


def test_refreshing_one_stale_world_draws_its_level_and_leaves_the_rest():
    """One stale world is drawn as a batch of two (Sim._refresh_next_levels): its next level
    must still be what drawing every world gives, and the others' must not change."""
    import dataclasses
    B = 4
    sim = Sim(CFG, B)
    before = dataclasses.replace(sim.state.next_level)
    episode = sim.state.level.episode.clone()
    episode[2] += 1  # what a reset does to world 2's episode index
    sim.state = sim.state.replace(level=dataclasses.replace(sim.state.level, episode=episode))
    sim._refresh_next_levels(everywhere=False)
    stale = sim.state.next_level
    sim._refresh_next_levels(everywhere=True)
    for name, x in vars(sim.state.next_level).items():
        assert torch.equal(getattr(stale, name), x), name
        keep = torch.tensor([0, 1, 3])
        assert torch.equal(getattr(stale, name)[..., keep], getattr(before, name)[..., keep]), name
    assert not torch.equal(stale.poly_pos[..., 2], before.poly_pos[..., 2])  # world 2 did draw anew
