"""The level curriculum: its two knobs in level generation, the promotion rule, training
stores and restores the stage, evaluation ignores it."""

import json
import math

import pytest
import torch

from eval.protocol import evaluation_config
from nets.config import ModelConfig
from ppo.checkpoint import load_checkpoint
from ppo.config import PPOConfig
from ppo.curriculum import Curriculum, CurriculumConfig
from ppo.train import TrainArgs, train
from sim import levels
from sim.config import ConfigError, SimConfig
from sim.world import Sim

B = 512


def make(cfg):
    world = torch.arange(B)
    return levels.generate(cfg, world, torch.zeros(B, dtype=torch.int64))


def test_goal_distance_scale_moves_only_the_goal_towards_the_macguffin():
    full, near = make(SimConfig()), make(SimConfig(goal_distance_scale=0.3))
    assert torch.equal(full.poly_pos[:, 0], near.poly_pos[:, 0])  # same MacGuffin starts
    torch.testing.assert_close(near.start_dist, 0.3 * full.start_dist)
    torch.testing.assert_close(near.goal_pos - near.poly_pos[:, 0], 0.3 * (full.goal_pos - full.poly_pos[:, 0]))


def test_ant_spawn_radius_keeps_ants_near_the_macguffin_and_clear_of_everything():
    cfg = SimConfig(ant_spawn_radius=5.0)
    lv = make(cfg)
    d = torch.linalg.vector_norm(lv.ant_pos - lv.poly_pos[:, 0:1], dim=0)  # (A, B)
    jitter = 0.5 * (2.0 - 1.0 - 0.3)  # half the free play of a point in its 2.0-wide spawn cell
    assert d.max() <= 5.0 + math.sqrt(2) * 1.0 + jitter  # cell centre within 5, point within its cell
    pair = torch.linalg.vector_norm(lv.ant_pos[:, :, None] - lv.ant_pos[:, None], dim=0)
    off = ~torch.eye(cfg.num_ants, dtype=torch.bool)[..., None].expand_as(pair)
    assert pair[off].min() >= 2 * cfg.ant_radius + cfg.spawn_clearance - 1e-4
    # the ants keep clear of the MacGuffin's box (3 x 3 at rest, axis-aligned at spawn)
    rel = (lv.ant_pos - lv.poly_pos[:, 0:1]).abs()
    assert (rel.amax(0) >= cfg.macguffin_size / 2 + cfg.ant_radius + cfg.spawn_clearance - 1e-4).all()
    # far from it when the knob is off
    assert torch.linalg.vector_norm(make(SimConfig()).ant_pos - lv.poly_pos[:, 0:1], dim=0).mean() > 12


def test_a_radius_with_too_few_free_cells_falls_back_to_cells_further_out():
    cfg = SimConfig(ant_spawn_radius=0.5, num_ants=8)  # no free cell lies within 0.5 of the MacGuffin
    lv = make(cfg)
    pair = torch.linalg.vector_norm(lv.ant_pos[:, :, None] - lv.ant_pos[:, None], dim=0)
    off = ~torch.eye(8, dtype=torch.bool)[..., None].expand_as(pair)
    assert pair[off].min() >= 2 * cfg.ant_radius + cfg.spawn_clearance - 1e-4
    rel = (lv.ant_pos - lv.poly_pos[:, 0:1]).abs()
    assert (rel.amax(0) >= cfg.macguffin_size / 2 + cfg.ant_radius + cfg.spawn_clearance - 1e-4).all()


def test_promotion_rule_by_hand():
    c = Curriculum(CurriculumConfig(start=0.3, step=0.25, promote_at=0.5, min_episodes=10))
    assert not c.update(8, 8)  # 8 < 10 episodes so far
    assert c.update(2, 0) and c.stage == 0.55  # 10 episodes, 8 successes >= 0.5 * 10
    assert c.episodes == 0 and c.successes == 0  # the window starts empty at the new stage
    assert not c.update(20, 4)  # 4 of 20
    assert not c.update(10, 4)  # the window drops the first 20 (10 remain, enough): 4 of 10
    assert c.window == type(c.window)([(10, 4)])
    assert c.update(10, 7) and c.stage == 0.8  # the latest 10 episodes: 7 successes; older failures left out
    assert c.update(10, 10) and c.stage == 1.0  # capped at 1
    assert not c.update(100, 100) and c.stage == 1.0


def test_episodes_ending_just_after_a_rise_are_not_counted():
    c = Curriculum(CurriculumConfig(start=0.3, step=0.1, promote_at=0.5, min_episodes=10), settle=2)
    assert c.update(10, 10) and c.stage == 0.4
    assert not c.update(10, 10) and not c.update(10, 10) and c.episodes == 0  # two settling iterations ignored
    assert c.update(10, 10) and c.stage == 0.5


def test_knobs_go_from_the_start_to_the_papers_levels():
    c = Curriculum(CurriculumConfig(start=0.3, spawn_radius=5.0))
    assert c.knobs(20.0) == {"goal_distance_scale": 0.3, "ant_spawn_radius": 5.0, "blocking_barrier": 0.0}
    c.stage = 0.65  # half way: the geometric mean of 5 and the diagonal
    assert c.knobs(20.0)["ant_spawn_radius"] == pytest.approx(math.sqrt(5.0 * 40 * math.sqrt(2)))
    c.stage = 1.0  # the paper's levels, with the blocking barriers as configured
    assert c.knobs(20.0) == {"goal_distance_scale": 1.0, "ant_spawn_radius": None, "blocking_barrier": None}


def test_blocking_barriers_wait_for_the_papers_levels():
    cfg = SimConfig(blocking_barrier=1.0)
    sim = Sim(cfg, 256)
    c = Curriculum(CurriculumConfig(start=0.9))
    sim.set_curriculum(**c.knobs(cfg.arena_half))  # stage 0.9: none
    assert sim.level_cfg.blocking_barrier == 0.0
    c.stage = 1.0
    sim.set_curriculum(**c.knobs(cfg.arena_half))
    assert sim.level_cfg == cfg  # the paper's distance and spawn, and every level blocked
    assert levels.start_line_blocked(cfg, sim.state.next_level).all()


@pytest.mark.parametrize("field,value", [("start", 0.1), ("step", 0.0), ("promote_at", 1.5), ("min_episodes", 0),
                                         ("spawn_radius", -1.0)])
def test_bad_curriculum_values_are_refused(field, value):
    with pytest.raises(ConfigError, match=f"CurriculumConfig.{field} = "):
        CurriculumConfig(**{field: value})


def test_set_curriculum_changes_the_next_levels_only_and_leaves_the_step_config():
    cfg = SimConfig(num_cubes=1, max_barriers=1, max_steps=20)
    sim = Sim(cfg, 64)
    before = sim.state.level.start_dist.clone()
    sim.set_curriculum(goal_distance_scale=0.4, ant_spawn_radius=4.0)
    assert sim.cfg is cfg and torch.equal(sim.state.level.start_dist, before)  # running episodes untouched
    full_next = make_next(cfg)
    torch.testing.assert_close(sim.state.next_level.start_dist, 0.4 * full_next)
    sim.reset()
    torch.testing.assert_close(sim.state.level.start_dist, 0.4 * before)


def make_next(cfg):
    world = torch.arange(64)
    return levels.generate(cfg, world, torch.ones(64, dtype=torch.int64)).start_dist


def test_evaluation_always_plays_the_papers_levels():
    trained = SimConfig(goal_distance_scale=0.3, ant_spawn_radius=5.0, min_active_ants=2, blocking_barrier=0.5)
    ev = evaluation_config(trained, 8, seed=5)
    assert ev.goal_distance_scale == 1.0 and ev.ant_spawn_radius is None and ev.blocking_barrier == 0.0
    assert ev.num_ants == 8 and ev.min_active_ants is None and ev.seed == 1_000_005


def test_training_stores_the_stage_and_a_resume_continues_from_it(tmp_path, monkeypatch):
    args = dict(net=ModelConfig(width=16, heads=2), ants="3", worlds=4, run="cur", logdir=str(tmp_path), compile=False,
                ppo=PPOConfig(steps_per_env=2, epochs=1, minibatches=1, save_interval=1),
                sim=SimConfig(num_cubes=1, max_barriers=1, max_steps=40),
                curriculum=CurriculumConfig(start=0.3, step=0.2))
    monkeypatch.setattr(Curriculum, "update", lambda self, e, s: setattr(self, "stage", self.stage + 0.2) or True)
    train(TrainArgs(iterations=2, **args))
    rows = [json.loads(r) for r in (tmp_path / "cur" / "metrics.jsonl").read_text().splitlines()]
    assert [round(r["curriculum_stage"], 6) for r in rows] == [0.3, 0.5]  # the stage each iteration played
    info = load_checkpoint(tmp_path / "cur" / "latest.pt")["infos"]["hive"]
    assert info["curriculum_stage"] == pytest.approx(0.7) and info["curriculum"]["start"] == 0.3
    monkeypatch.setattr(Curriculum, "update", lambda self, e, s: False)
    train(TrainArgs(iterations=3, resume=True, **args))
    rows = [json.loads(r) for r in (tmp_path / "cur" / "metrics.jsonl").read_text().splitlines()]
    assert round(rows[-1]["curriculum_stage"], 6) == 0.7  # restored, not the start again


def test_a_resume_can_switch_bf16_and_the_checkpoint_records_it(tmp_path):
    args = dict(net=ModelConfig(width=16, heads=2), ants="3", worlds=4, run="p", logdir=str(tmp_path), compile=False,
                ppo=PPOConfig(steps_per_env=2, epochs=1, minibatches=1, save_interval=1),
                sim=SimConfig(num_cubes=1, max_barriers=1, max_steps=40))
    bf16 = lambda: load_checkpoint(tmp_path / "p" / "latest.pt")["infos"]["hive"]["model"]["bf16"]  # noqa: E731
    with pytest.raises(ConfigError, match="needs --resume"):
        train(TrainArgs(iterations=1, resume_bf16=False, **args))
    assert not (tmp_path / "p").exists()  # refused before anything was written
    train(TrainArgs(iterations=1, **args))
    assert bf16() is False
    train(TrainArgs(iterations=2, resume=True, resume_bf16=True, **args))
    assert bf16() is True
    train(TrainArgs(iterations=3, resume=True, **args))  # no flag: the checkpoint's setting stays
    ckpt = load_checkpoint(tmp_path / "p" / "latest.pt")
    assert ckpt["iter"] == 2 and ckpt["infos"]["hive"]["model"]["bf16"] is True

