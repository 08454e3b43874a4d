"""Our models inside rsl-rl's PPO: recurrent replays match the rollout, checkpoints, configs."""

import pytest
import torch

from nets.config import ModelConfig
from ppo.checkpoint import CheckpointError, load_checkpoint, save_atomic
from ppo.config import PPOConfig, runner_dict
from ppo.train import HiveRunner, parse_ants
from sim.config import ConfigError, SimConfig
from sim.env import HiveEnv


def make_runner(model="hive", B=6, T=12, compile_networks=False, action_dist="gaussian", **sim):
    cfg = SimConfig(num_cubes=1, max_barriers=0, **sim)
    torch.manual_seed(0)
    env = HiveEnv(cfg, B)
    info = {"run": "test", "model": ModelConfig(model=model, action_dist=action_dist).to_dict(),
            "ppo": PPOConfig(steps_per_env=T, epochs=1, minibatches=2).to_dict(), "sim": {}, "num_ants": cfg.num_ants,
            "ants": str(cfg.num_ants), "worlds": B, "seed": 0}
    return env, HiveRunner(env, info, None, "cpu", compile_networks=compile_networks)


def collect(env, alg, T):
    obs = env.get_observations()
    with torch.inference_mode():
        for _ in range(T):
            actions = alg.act(obs)
            obs, rewards, dones, extras = env.step(actions)
            alg.process_env_step(obs, rewards, dones, extras)
        alg.compute_returns(obs)


@pytest.mark.parametrize("model,action_dist", [("hive-lstm", "gaussian"), ("hive", "gaussian"),
                                               ("hive-lstm", "discrete"), ("hive", "discrete")])
def test_update_recomputes_the_rollouts_log_probs_and_values(model, action_dist):
    T = 12
    env, runner = make_runner(model, T=T, max_steps=5, action_dist=action_dist)
    alg = runner.alg
    env.episode_length_buf = torch.tensor([0, 1, 2, 3, 4, 0])  # episodes end at different steps
    collect(env, alg, T)
    alg.storage.clear()
    collect(env, alg, T)  # a second rollout starts from a non-zero recurrent state
    st = alg.storage
    assert st.dones.sum() >= 12  # every world crossed at least two episode boundaries
    gen = (st.recurrent_mini_batch_generator if alg.actor.is_recurrent else st.mini_batch_generator)(2, 1)
    for batch in gen:
        with torch.no_grad():
            alg.actor(batch.observations, masks=batch.masks, hidden_state=batch.hidden_states[0],
                      stochastic_output=True)
            log_prob = alg.actor.get_output_log_prob(batch.actions)
            values = alg.critic(batch.observations, masks=batch.masks, hidden_state=batch.hidden_states[1])
        torch.testing.assert_close(log_prob, batch.old_actions_log_prob.squeeze(-1), atol=1e-4, rtol=1e-5)
        torch.testing.assert_close(values, batch.values, atol=1e-5, rtol=1e-5)


def test_one_update_changes_every_trained_parameter_group():
    env, runner = make_runner("hive-lstm", T=8)
    before = {k: v.clone() for k, v in runner.alg.actor.state_dict().items()}
    runner.learn(1)
    after = runner.alg.actor.state_dict()
    for name in ("encoder.0.weight", "pool.query", "lstm.weight_hh_l0", "head_obs.weight", "distribution.log_std"):
        assert not torch.equal(before[name], after[name]), name


def test_runner_dict_is_fresh_each_time():
    a = runner_dict(ModelConfig(), PPOConfig(), "x")
    a["actor"]["width"] = 3
    a["algorithm"].pop("gamma")
    b = runner_dict(ModelConfig(), PPOConfig(), "x")
    assert b["actor"]["width"] == 128 and b["algorithm"]["gamma"] == 0.99


def test_compiled_networks_save_the_plain_models(tmp_path):
    """--compile-networks wraps the actor and critic, but checkpoints keep the plain modules' keys,
    so a run can switch it on or off on --resume."""
    _, plain = make_runner()
    _, compiled = make_runner(compile_networks=True)
    assert runner_dict(ModelConfig(), PPOConfig(), "x")["torch_compile_mode"] is None
    assert isinstance(compiled.alg.actor, torch._dynamo.eval_frame.OptimizedModule)
    assert compiled.alg.get_policy() is compiled.alg._raw_actor
    compiled.save(str(tmp_path / "c.pt"))
    saved = load_checkpoint(tmp_path / "c.pt")
    assert list(saved["actor_state_dict"]) == list(plain.alg.actor.state_dict())
    plain.alg.load(saved, None, strict=True)


def test_parse_ants():
    assert parse_ants("5") == (5, None) and parse_ants("3-8") == (8, 3)
    for bad in ("0", "8-3", "x", "3-"):
        with pytest.raises(ConfigError, match="--ants"):
            parse_ants(bad)


def test_a_failed_save_keeps_the_old_checkpoint(tmp_path, monkeypatch):
    path = tmp_path / "model.pt"
    save_atomic({"a": torch.ones(3)}, path)

    def broken_save(obj, f):
        f.write(b"half a file")
        raise OSError("disk full")

    monkeypatch.setattr(torch, "save", broken_save)
    with pytest.raises(OSError):
        save_atomic({"a": torch.zeros(3)}, path)
    monkeypatch.undo()
    assert torch.equal(torch.load(path)["a"], torch.ones(3))
    assert [p.name for p in tmp_path.iterdir()] == ["model.pt"]  # no temporary file left behind


def test_bad_checkpoints_get_one_clear_sentence(tmp_path):
    with pytest.raises(CheckpointError, match="does not exist"):
        load_checkpoint(tmp_path / "nope.pt")
    good = tmp_path / "good.pt"
    save_atomic({"a": torch.ones(1000)}, good)
    with pytest.raises(CheckpointError, match="not written by hive.py train"):
        load_checkpoint(good)
    cut = tmp_path / "cut.pt"
    cut.write_bytes(good.read_bytes()[:300])
    with pytest.raises(CheckpointError, match="truncated or not a torch file"):
        load_checkpoint(cut)
