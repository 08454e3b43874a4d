"""The original's discrete actions (`nets.distribution.AntCategorical`): buckets, probabilities, use."""

import itertools
import json
import math

import pytest
import torch

import hive
from nets.config import ModelConfig
from nets.distribution import AntCategorical
from sim.config import ConfigError, SimConfig

BUCKETS = (4, 8, 5)


def every_bucket():
    """The 160 (amount, angle, turn) combinations, (160,) int64 each."""
    return torch.tensor(list(itertools.product(*(range(n) for n in BUCKETS)))).unbind(-1)


def dist(logits, mask=None):
    d = AntCategorical(3)
    d.update(logits, mask)
    return d


def torch_categoricals(logits, B, A):
    return [torch.distributions.Categorical(logits=x) for x in logits.view(B, A, 17).split(BUCKETS, -1)]


def test_every_bucket_decodes_to_its_force_direction_and_turn_and_back():
    amount, angle, turn = every_bucket()
    acts = AntCategorical.decode(amount, angle, turn).view(-1, 3)
    at = lambda k, j, t: acts[(k * 8 + j) * 5 + t]  # noqa: E731
    torch.testing.assert_close(at(3, 2, 4), torch.tensor([0.0, 1.0, 1.0]), atol=1e-6, rtol=0)  # full strafe left
    torch.testing.assert_close(at(1, 4, 0), torch.tensor([-1 / 3, 0.0, -1.0]), atol=1e-6, rtol=0)  # a third, backwards
    h = 2 / 3 * math.sqrt(0.5)
    torch.testing.assert_close(at(2, 1, 2), torch.tensor([h, h, 0.0]), atol=1e-6, rtol=0)  # forward-left at 45 deg
    torch.testing.assert_close(at(2, 7, 3), torch.tensor([h, -h, 0.5]), atol=1e-6, rtol=0)  # forward-right
    assert torch.all(acts[amount == 0, :2] == 0)
    assert torch.all(acts[:, :2].norm(dim=-1) <= 1 + 1e-6) and torch.all(acts[:, 2].abs() <= 1)
    k, j, t = AntCategorical.encode(acts.reshape(1, -1))  # the 160 as one team of 160 ants
    assert torch.equal(k[0], amount) and torch.equal(t[0], turn)
    assert torch.equal(j[0][amount > 0], angle[amount > 0])  # a stop is the same action at every angle


def test_log_prob_entropy_and_kl_are_torch_categoricals_summed_over_active_ants():
    g = torch.Generator().manual_seed(0)
    B, A = 4, 5
    logits = 2 * torch.randn(B, A * 17, generator=g)
    mask = torch.ones(B, A, dtype=torch.bool)
    mask[1, 3] = mask[2, 0] = False
    d = dist(logits, mask)
    cats = torch_categoricals(logits, B, A)
    acts = d.sample(torch.Generator().manual_seed(1))
    k, j, t = AntCategorical.encode(acts)
    assert (k == 0).any() and (k > 0).any()
    # a stop's probability is its amount's alone: what the world executes is the same at every angle
    want = cats[0].log_prob(k) + torch.where(k > 0, cats[1].log_prob(j), 0.0) + cats[2].log_prob(t)
    torch.testing.assert_close(d.log_prob(acts), (want * mask).sum(-1))
    torch.testing.assert_close(d.entropy, (sum(c.entropy() for c in cats) * mask).sum(-1))
    new_logits = logits + torch.randn(B, A * 17, generator=g)
    new = dist(new_logits, mask)
    kl = sum(torch.distributions.kl_divergence(c, n) for c, n in zip(cats, torch_categoricals(new_logits, B, A)))
    torch.testing.assert_close(d.kl_divergence(d.params, new.params), (kl * mask).sum(-1))
    torch.testing.assert_close(d.kl_divergence(d.params, d.params), torch.zeros(B), atol=1e-6, rtol=0)


def test_logits_far_below_their_groups_best_are_floored_and_the_rest_is_unchanged():
    logits = torch.zeros(2, 17)
    logits[0, 0], logits[0, 1] = 100.0, 60.0  # amount: 0 leads 1 by 40 and 2, 3 by 100, beyond the floor of 30
    logits[1, 4:12] = torch.arange(8.0)  # angle: a spread of 7, inside the floor
    d = dist(logits)
    lp = d.params[0]  # (2, 17), batch-first
    floor = AntCategorical.LOGIT_FLOOR
    torch.testing.assert_close(lp[0, 1:4], torch.full((3,), floor) - torch.log1p(3 * torch.tensor(floor).exp()))
    torch.testing.assert_close(lp[0, :4].exp().sum(), torch.tensor(1.0), atol=1e-12, rtol=0)
    torch.testing.assert_close(lp[1, 4:12], torch.arange(8.0).log_softmax(0))  # a spread under 30 is exact
    assert torch.all(lp >= floor - math.log(8))


def test_mean_and_std_are_the_executed_actions_moments_over_all_buckets():
    logits = torch.randn(17, generator=torch.Generator().manual_seed(2))
    d = dist(logits[None])  # one world, one ant
    amount, angle, turn = every_bucket()
    p = [x.softmax(-1) for x in logits.split(BUCKETS)]
    weight = p[0][amount] * p[1][angle] * p[2][turn]  # (160,), sums to 1
    acts = AntCategorical.decode(amount, angle, turn).view(-1, 3)
    mean = (weight[:, None] * acts).sum(0)
    std = ((weight[:, None] * (acts - mean) ** 2).sum(0)).sqrt()
    torch.testing.assert_close(d.mean[0], mean, atol=1e-6, rtol=1e-5)
    torch.testing.assert_close(d.std[0], std, atol=1e-6, rtol=1e-5)


def test_draws_follow_the_probabilities_and_the_mode_is_each_argmax():
    logits = torch.randn(17, generator=torch.Generator().manual_seed(3))
    N = 40_000
    d = dist(logits.expand(N, 17))  # N worlds of one ant
    k, j, t = (x[:, 0] for x in AntCategorical.encode(d.sample(torch.Generator().manual_seed(4))))
    p = [x.softmax(-1) for x in logits.split(BUCKETS)]
    for idx, probs in ((k, p[0]), (t, p[2]), (j[k > 0], p[1])):  # draws' sd <= 0.0025 + 0.003 at these counts
        torch.testing.assert_close(torch.bincount(idx, minlength=len(probs)) / len(idx), probs, atol=0.015, rtol=0)
    mode = d.deterministic_output(logits[None])
    torch.testing.assert_close(mode, AntCategorical.decode(*(x.argmax()[None, None] for x in logits.split(BUCKETS))))
    assert torch.equal(d.as_deterministic_output_module()(logits[None]), mode)
    same = d.sample(torch.Generator().manual_seed(4))
    assert torch.equal(AntCategorical.encode(same)[0][:, 0], k)  # seeded draws repeat


def test_a_discrete_hive_actor_has_a_head_of_17_logits_per_ant_and_acts_on_the_grid():
    from ppo.checkpoint import build_models
    from tests.test_nets import D, make_obs

    torch.manual_seed(0)
    gauss, _ = build_models(ModelConfig(width=16, heads=2), 5, D)
    actor, _ = build_models(ModelConfig(width=16, heads=2, action_dist="discrete"), 5, D)
    count = lambda m: sum(p.numel() for p in m.parameters())  # noqa: E731
    assert count(actor) == count(gauss) - 3 + 14 * 17  # no log_std; the last layer is 16 -> 17, not 16 -> 3
    assert isinstance(actor.distribution, AntCategorical)
    obs = make_obs(3, 5, inactive=[(0, 2)])
    for a in (actor(obs), actor(obs, stochastic_output=True)):
        k, j, t = AntCategorical.encode(a)
        torch.testing.assert_close(a, AntCategorical.decode(k, j, t), atol=1e-6, rtol=0)  # on the bucket grid


def test_a_std_cap_with_discrete_actions_is_one_clear_error(capsys):
    with pytest.raises(ConfigError, match="ModelConfig.max_std = 1.0 is invalid: it caps the Gaussian's std"):
        ModelConfig(action_dist="discrete", max_std=1.0)
    with pytest.raises(ConfigError, match="ModelConfig.action_dist = 'beta' is invalid: choose gaussian or discrete"):
        ModelConfig(action_dist="beta")
    with pytest.raises(ValueError, match="3 dimensions per ant; got 4"):
        AntCategorical(4)
    with pytest.raises(SystemExit) as e:
        hive.main(["train", "--action-dist", "discrete", "--max-std", "1"])
    assert e.value.code == 2
    assert "it caps the Gaussian's std" in " ".join(capsys.readouterr().err.replace("│", " ").split())


def test_a_discrete_checkpoint_trains_evaluates_and_samples_reproducibly(tiny_checkpoint, capsys, tmp_path):
    from eval.policies import actor_policy
    from ppo.checkpoint import load_policy
    from sim.env import HiveEnv

    ckpt = tiny_checkpoint("hive", 3, SimConfig(num_cubes=1, max_barriers=1, max_steps=40), action_dist="discrete")
    actor, _, sim = load_policy(ckpt)
    assert isinstance(actor.distribution, AntCategorical)
    env = HiveEnv(sim, 4, compile=False)
    obs = env.get_observations()
    with torch.inference_mode():
        mean = actor_policy(actor, "mean")(obs, env.sim.state)
        expected = actor_policy(actor, "expected")(obs, env.sim.state)
        s1, s2, s3 = (actor_policy(actor, "sample", seed=s)(obs, env.sim.state) for s in (3, 3, 4))
        actor(obs, stochastic_output=True)
        want_expected = actor.distribution.mean.view(4, 3, 3)
        lp = actor.distribution.params[0].view(4, 3, 17)  # batch-first log-probabilities
        want_mode = AntCategorical.decode(*(g.argmax(-1) for g in lp.split(BUCKETS, -1)))
    torch.testing.assert_close(mean, want_mode.view(4, 3, 3))
    torch.testing.assert_close(expected, want_expected)
    assert torch.equal(s1, s2) and not torch.equal(s1, s3)
    runs = []
    for actions in ("mean", "sample", "sample"):
        argv = ["eval", "--ckpt", ckpt, "--no-compile", "--episodes", "4", "--json", "--actions", actions]
        assert hive.main(argv) == 0
        runs.append(json.loads(capsys.readouterr().out.strip().splitlines()[-1]))
    assert runs[1] == runs[2] and runs[1]["actions"] == "sample" and runs[0]["episodes"] == 4
