"""The models: what PPO relies on (masks, log-probs, shapes) and the symmetries HIVE claims."""

import importlib.util
import math
from pathlib import Path

import pytest
import torch
from tensordict import TensorDict

from nets.config import ModelConfig
from nets.pooling import AttentionPool
from ppo.checkpoint import build_models
from sim.config import ConfigError

D = 70


def make_obs(B, A, seed=0, inactive=()):
    g = torch.Generator().manual_seed(seed)
    mask = torch.ones(B, A, dtype=torch.bool)
    for b, a in inactive:
        mask[b, a] = False
    return TensorDict({"ants": torch.randn(B, A, D, generator=g), "mask": mask}, batch_size=[B])


def models(model="hive", pooling="attention", A=5, seed=0, **kw):
    torch.manual_seed(seed)
    return build_models(ModelConfig(model=model, pooling=pooling, **kw), A, D)


HIVE_VARIANTS = [("hive", p) for p in ("attention", "mean", "max", "none")] + [("hive-lstm", "attention")]
DISCRETE = [("hive", "attention", "discrete"), ("hive-lstm", "attention", "discrete")]
"""The original's discrete actions, on the symmetry tests too."""


def test_attention_pool_equals_torch_multihead_attention():
    W, H, B, A = 32, 4, 3, 6
    torch.manual_seed(0)
    pool = AttentionPool(W, H)
    ref = torch.nn.MultiheadAttention(W, H, batch_first=True)
    with torch.no_grad():  # ref's query projection is the identity, so its query is pool.query itself
        ref.in_proj_weight.copy_(torch.cat([torch.eye(W), pool.k_proj.weight, pool.v_proj.weight]))
        ref.in_proj_bias.copy_(torch.cat([torch.zeros(W), pool.k_proj.bias, pool.v_proj.bias]))
        ref.out_proj.weight.copy_(pool.out_proj.weight)
        ref.out_proj.bias.copy_(pool.out_proj.bias)
    msgs = torch.randn(B, A, W)
    mask = torch.rand(B, A) > 0.4
    mask[:, 0] = True
    got, weights = pool(msgs, mask)
    want, want_w = ref(pool.query.expand(B, 1, W), msgs, msgs, key_padding_mask=~mask)
    torch.testing.assert_close(got, want[:, 0], atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(weights, want_w[:, 0], atol=1e-6, rtol=1e-5)  # averaged over heads, like torch
    assert torch.all(weights[~mask] == 0)


def test_the_speed_baselines_first_attention_form_equals_the_current_one():
    """scripts/bench_attention.py times the first version against the current one: the
    comparison holds only if both compute the same function (no active ant included)."""
    path = Path(__file__).resolve().parents[1] / "scripts" / "bench_attention.py"
    spec = importlib.util.spec_from_file_location("bench_attention", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    torch.manual_seed(1)
    pool = AttentionPool(16, 4)
    msgs, mask = torch.randn(5, 6, 16), torch.rand(5, 6) > 0.5
    mask[0] = False
    got, got_w = pool(msgs, mask)
    want, want_w = bench.values_after_sum(pool, msgs, mask)
    torch.testing.assert_close(got, want, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(got_w, want_w)


def rollout(model, seq):
    """Outputs of a fresh episode fed the observations in ``seq`` (recurrent state carried)."""
    model.reset()
    return [model(o) for o in seq]


@pytest.mark.parametrize("model,pooling,action_dist", [(*v, "gaussian") for v in HIVE_VARIANTS] + DISCRETE)
def test_permuting_ants_permutes_actions_and_keeps_the_value(model, pooling, action_dist):
    actor, critic = models(model, pooling, action_dist=action_dist)
    obs = [make_obs(4, 5, seed=s, inactive=[(1, 2)]) for s in range(3)]
    perm = torch.tensor([3, 0, 4, 1, 2])
    pobs = [TensorDict({"ants": o["ants"][:, perm], "mask": o["mask"][:, perm]}, batch_size=[4]) for o in obs]
    # three steps, so the recurrent model's later actions depend on the earlier commands
    for a, pa in zip(rollout(actor, obs), rollout(actor, pobs)):
        torch.testing.assert_close(pa.view(4, 5, 3), a.view(4, 5, 3)[:, perm], atol=1e-5, rtol=1e-4)
    for v, pv in zip(rollout(critic, obs), rollout(critic, pobs)):
        torch.testing.assert_close(pv, v, atol=1e-5, rtol=1e-4)


@pytest.mark.parametrize("model,pooling,action_dist", [(*v, "gaussian") for v in HIVE_VARIANTS] + DISCRETE)
def test_inactive_ants_change_nothing(model, pooling, action_dist):
    actor, critic = models(model, pooling, action_dist=action_dist)
    obs = make_obs(3, 5, inactive=[(0, 1), (2, 4), (2, 0)])
    other = obs.clone()
    other["ants"][~obs["mask"]] = torch.randn(3, D) * 5
    actions = torch.randn(3, 15)
    out = []
    for o in (obs, other):
        actor.reset(), critic.reset()
        actor(o), critic(o)  # a first step, so the recurrent model's command carries the change too
        actor(o, stochastic_output=True)
        out.append((actor.output_mean.view(3, 5, 3)[o["mask"]], critic(o), actor.get_output_log_prob(actions),
                    actor.output_entropy))
    for x, y in zip(*out):
        torch.testing.assert_close(x, y)


def test_recurrent_ants_act_on_the_previous_command():
    actor, _ = models("hive-lstm")
    obs = make_obs(2, 5)
    other = obs.clone()
    other["ants"][:, 1:] += 1.0  # change every ant but ant 0
    first = [actor.reset() or actor(o).view(2, 5, 3)[:, 0] for o in (obs, other)]
    torch.testing.assert_close(first[0], first[1])  # step 0: ant 0 saw only its own observation
    second = []
    for o in (obs, other):
        actor.reset()
        actor(o)
        second.append(actor(obs).view(2, 5, 3)[:, 0])
    assert not torch.allclose(second[0], second[1])  # step 1: the team's step-0 messages reached it


def test_log_prob_and_entropy_count_active_ants_only():
    actor, _ = models()
    obs = make_obs(2, 5, inactive=[(1, 3), (1, 4)])
    actions = actor(obs, stochastic_output=True)
    mean, std = actor.output_mean.view(2, 5, 3), actor.output_std.view(2, 5, 3)
    normal = torch.distributions.Normal(mean, std)
    want = (normal.log_prob(actions.view(2, 5, 3)).sum(-1) * obs["mask"]).sum(-1)
    torch.testing.assert_close(actor.get_output_log_prob(actions), want)
    per_ant = normal.entropy().sum(-1)[0, 0]
    torch.testing.assert_close(actor.output_entropy, per_ant * torch.tensor([5.0, 3.0]))
    assert actor.distribution.log_std.shape == (3,)  # one std per action dimension, shared by ants
    old = actor.output_distribution_params
    assert torch.allclose(actor.get_kl_divergence(old, old), torch.zeros(2), atol=1e-6)


def test_max_std_caps_the_std_and_stops_the_entropy_pushing_it():
    actor, _ = build_models(ModelConfig(width=16, heads=2, max_std=1.0), 3, 70)
    with torch.no_grad():
        actor.distribution.log_std.copy_(torch.tensor([2.0, -0.5, 0.0]))
    actor(make_obs(2, 3), stochastic_output=True)
    torch.testing.assert_close(actor.output_std.view(2, 3, 3)[0, 0], torch.tensor([1.0, math.exp(-0.5), 1.0]))
    actor.output_entropy.sum().backward()
    grad = actor.distribution.log_std.grad
    assert grad[0] == 0 and grad[1] > 0  # above the cap the entropy bonus no longer raises it
    with pytest.raises(ConfigError, match="ModelConfig.max_std = 0.5 is invalid"):
        ModelConfig(max_std=0.5)


@pytest.mark.parametrize("model,action_dist", [("hive", "gaussian"), ("hive-lstm", "gaussian"), ("hive", "discrete")])
def test_a_five_ant_model_loads_and_acts_with_eight(model, action_dist):
    a5, c5 = models(model, A=5, action_dist=action_dist)
    a8, c8 = models(model, A=8, seed=1, action_dist=action_dist)
    count = lambda m: sum(p.numel() for p in m.parameters())
    assert count(a5) == count(a8) and count(c5) == count(c8)
    a8.load_state_dict(a5.state_dict())
    c8.load_state_dict(c5.state_dict())
    obs = make_obs(3, 8)
    assert a8(obs, stochastic_output=True).shape == (3, 24) and c8(obs).shape == (3, 1)
    # the first five ants of an 8-slot world with three inactive act as in a 5-ant world
    obs8 = make_obs(3, 8, inactive=[(b, a) for b in range(3) for a in (5, 6, 7)])
    obs5 = TensorDict({"ants": obs8["ants"][:, :5], "mask": obs8["mask"][:, :5]}, batch_size=[3])
    a5.reset(), a8.reset()
    torch.testing.assert_close(a8(obs8).view(3, 8, 3)[:, :5], a5(obs5).view(3, 5, 3), atol=1e-5, rtol=1e-5)


def test_mlp_baseline_is_tied_to_its_team_size():
    actor, critic = models("mlp", A=5)
    assert actor(make_obs(2, 5)).shape == (2, 15)
    with pytest.raises(ValueError, match="built for 5 ants and cannot run with 8"):
        actor(make_obs(2, 8))
    obs = make_obs(2, 5, inactive=[(0, 2)])
    other = obs.clone()
    other["ants"][0, 2] += 3.0
    torch.testing.assert_close(critic(obs), critic(other))
    width = 5 * 128
    assert actor.net[0].out_features == width and sum(isinstance(m, torch.nn.Linear) for m in actor.net) == 4


def test_a_world_with_no_active_ant_gives_finite_outputs_and_gradients():
    actor, critic = models()
    obs = make_obs(2, 5, inactive=[(0, a) for a in range(5)])
    actions = actor(obs, stochastic_output=True)
    loss = actor.get_output_log_prob(actions).sum() + critic(obs).sum()
    loss.backward()
    assert torch.isfinite(loss)
    assert all(torch.isfinite(p.grad).all() for p in actor.parameters() if p.grad is not None)


def test_bad_model_settings_are_one_clear_error():
    with pytest.raises(ConfigError, match="ModelConfig.pooling = 'sum' is invalid"):
        ModelConfig(pooling="sum")
    with pytest.raises(ConfigError, match="recurrent model needs a team command"):
        ModelConfig(model="hive-lstm", pooling="none")
    with pytest.raises(ConfigError, match="multiple of heads"):
        ModelConfig(width=100, heads=8)


@pytest.mark.parametrize("model", ["hive", "hive-lstm", "mlp"])
def test_bf16_models_train_and_stay_close_to_fp32(model):
    a32, _ = models(model)
    a16, _ = models(model, bf16=True)
    a16.load_state_dict(a32.state_dict())
    obs = make_obs(4, 5, inactive=[(2, 1)])
    for _ in range(2):  # the recurrent model's second step uses the LSTM's command
        m32, m16 = a32(obs), a16(obs)
        assert m16.dtype == torch.float32
        torch.testing.assert_close(m16, m32, atol=0.02, rtol=0.05)
    a16(obs, stochastic_output=True)
    a16.get_output_log_prob(torch.zeros(4, 15)).sum().backward()
    grads = [p.grad for p in a16.parameters()]
    assert all(g is not None and torch.isfinite(g).all() for g in grads)  # every layer trains under bf16


def test_a_dead_command_is_reported_and_a_plain_command_cannot_die_that_way():
    # refine's last LayerNorm shifted far below zero: its ReLU outputs 0 for every input, so the
    # command is exactly 0 and no gradient reaches the encoder; a bare last Linear has no ReLU.
    from ppo.train import command_alive

    obs = make_obs(4, 5)
    for plain in (False, True):
        actor, _ = models(width=16, heads=2, plain_command=plain)
        with torch.no_grad():
            actor.refine[-1 if plain else -2].bias.fill_(-100.0)  # the bare Linear, or the last LayerNorm
        actor(obs).sum().backward()
        alive = command_alive(actor)
        encoder_grad = actor.encoder[0].weight.grad.abs().max().item()
        if plain:
            assert alive == 1.0 and encoder_grad > 0
            assert isinstance(actor.refine[-1], torch.nn.Linear)
        else:
            assert alive == 0.0 and encoder_grad == 0.0
    assert command_alive(models("mlp")[0]) is None


def test_live_units_counts_units_that_no_input_turns_on():
    # The joint MLP's first LayerNorm set to output -1 for the first 3/4 of its units and +1 for
    # the last 1/4, whatever the input: after its ReLU a quarter of the units are alive, each in
    # every entry; the other layers see real inputs and keep some units alive.
    path = Path(__file__).resolve().parent.parent / "scripts" / "live_units.py"
    spec = importlib.util.spec_from_file_location("live_units", path)
    live = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(live)
    actor, _ = models("mlp", mlp_width_per_ant=8)
    ln = actor.net[1]
    n = ln.weight.numel()
    with torch.no_grad():
        ln.weight.zero_()
        ln.bias.fill_(-1.0)
        ln.bias[3 * n // 4:] = 1.0
    layers = live.relu_activity(actor, make_obs(4, 5))
    assert list(layers) == ["net.2", "net.5", "net.8"]
    assert layers["net.2"] == {"units_alive": 0.25, "entries_above_zero": 0.25}
    assert all(0 < v["units_alive"] <= 1 for v in layers.values())
    assert not actor.net[2]._forward_hooks  # the hooks are removed


def test_a_constant_plain_command_is_reported_and_a_leaky_command_keeps_its_gradient():
    # A plain command whose hidden layer is pushed below zero is refine's last Linear's bias for
    # every input: command_alive (entries not zero) is fooled, command_units_alive is not, and no
    # gradient reaches the encoder. With a leak the same push leaves a gradient to the encoder.
    from ppo.train import command_alive, command_spread, command_units_alive

    obs = make_obs(4, 5)
    for slope in (0.0, 0.01):
        actor, _ = models(width=16, heads=2, plain_command=True, command_negative_slope=slope)
        with torch.no_grad():
            actor.refine[1].bias.fill_(-100.0)  # the hidden block's LayerNorm
        actor(obs).sum().backward()
        cmd = actor.last_command
        encoder_grad = actor.encoder[0].weight.grad.abs().max().item()
        assert command_alive(actor) == 1.0  # a bias is not zero
        if slope == 0.0:
            assert isinstance(actor.refine[2], torch.nn.ReLU)
            assert command_units_alive(actor) == 0.0 and encoder_grad == 0.0
            assert (cmd == cmd[:1]).all()  # the same command in every world
            assert command_spread(actor) == 0.0
        else:
            assert isinstance(actor.refine[2], torch.nn.LeakyReLU) and actor.refine[2].negative_slope == 0.01
            assert command_units_alive(actor) == 0.0 and encoder_grad > 0
            assert not (cmd == cmd[:1]).all()
            assert command_spread(actor) > 0
    fresh, _ = models(width=16, heads=2, plain_command=True)
    fresh(obs)
    assert command_units_alive(fresh) > 0.5
    part, own = fresh.last_command_part, fresh.last_obs_part  # (4, 1, 16), (4, 5, 16)
    by_hand = part[:, 0].std(0).mean() / own.reshape(-1, 16).std(0).mean()
    assert command_spread(fresh) == pytest.approx(float(by_hand), rel=1e-6)
    assert command_spread(models("mlp")[0]) is None
    assert command_units_alive(models("mlp")[0]) is None
    leaky, relu = models(command_negative_slope=0.01)[0], models()[0]
    assert leaky.state_dict().keys() == relu.state_dict().keys()  # checkpoints keep their layout
    with pytest.raises(ConfigError, match="command_negative_slope"):
        ModelConfig(command_negative_slope=1.0)
