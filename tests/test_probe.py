"""scripts/command_probe.py: the probe's regression, the attention summaries and the world facts
on hand-made inputs, and the recording against the actor it watches."""

import dataclasses
import math
import sys
from pathlib import Path

import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
from command_probe import GAP, RIDGES, TARGETS, attention_stats, collect, fit_r2, memory_facts, probe, ridge_r2, world_facts  # noqa: E402

from eval.policies import CommandError  # noqa: E402
from eval.protocol import evaluation_config  # noqa: E402
from ppo.checkpoint import load_checkpoint, load_policy, save_atomic  # noqa: E402
from sim.config import SimConfig  # noqa: E402
from sim.env import HiveEnv  # noqa: E402
from sim.levels import start_line_blocked  # noqa: E402

SIM = SimConfig(num_cubes=1, max_barriers=1, max_steps=40)


def test_ridge_r2_explains_a_linear_target_and_not_an_unrelated_or_constant_input():
    g = torch.Generator().manual_seed(0)
    x = torch.randn(400, 6, generator=g)
    train = torch.arange(400) % 2 == 0
    noise = torch.randn(400, generator=g)
    y = torch.stack([x @ torch.tensor([1.0, -2, 0, 0, 3, 0]) + 5, noise, torch.ones(400)], 1)
    r2 = ridge_r2(x, y, train)
    assert r2[0] > 0.999  # exactly linear: all but the tiny ridge shrinkage
    assert -0.05 < r2[1] < 0.05  # unrelated noise: no better than the training mean
    assert math.isnan(r2[2])  # a target that never varies has no variance to explain
    const = ridge_r2(torch.full((400, 6), 0.7) + 1e-7 * torch.randn(400, 6, generator=g), y, train)
    mean_only = 1 - ((y[~train, 0] - y[train, 0].mean()) ** 2).sum() / ((y[~train, 0] - y[~train, 0].mean()) ** 2).sum()
    assert const[0] == pytest.approx(float(mean_only), abs=1e-6) and const[0] <= 0  # inputs dropped: the mean predicts


def test_fit_r2_chooses_each_penalty_inside_the_fitted_worlds():
    g = torch.Generator().manual_seed(1)
    world = torch.arange(48).repeat_interleave(3)  # 48 worlds x 3 rows: 36 rows to choose on, 72 to score
    x = torch.randn(len(world), 40, generator=g)
    signal = x[:, 0] + torch.randn(len(world), generator=g)  # one useful input of 40: a small penalty overfits
    y = torch.stack([signal, 2 * x[:, 1] - x[:, 2]], 1)  # and an exactly linear target: it needs none
    r2, lam = fit_r2(x, y, world)
    train = world % 2 == 0
    assert lam[0] > RIDGES[0] and lam[1] == RIDGES[0]
    assert r2[0] > ridge_r2(x, y, train, RIDGES[0])[0] + 0.1  # the overfitted fit scores worse on the odd worlds
    assert r2[1] > 0.99
    for k in range(2):  # what is returned is the plain fit at the chosen penalty
        assert r2[k] == pytest.approx(float(ridge_r2(x, y, train, float(lam[k]))[k]))
    y_scored = y.clone()
    y_scored[~train] = torch.randn(int((~train).sum()), 2, generator=g)  # the scored worlds play no part in the choice
    assert torch.equal(fit_r2(x, y_scored, world)[1], lam)


def test_attention_stats_on_hand_made_weights():
    mask = torch.tensor([[True, True, True, False], [True, True, True, True], [True, False, False, False]])
    dist = torch.tensor([[5.0, 1.0, 2.0, 0.0], [4.0, 3.0, 2.0, 1.0], [1.0, 9.0, 9.0, 9.0]])
    pushing = torch.tensor([[False, True, False, True], [False, False, False, False], [True, False, False, False]])
    uniform = torch.tensor([[1 / 3, 1 / 3, 1 / 3, 0], [0.25] * 4, [1.0, 0, 0, 0]])
    s = attention_stats(uniform, mask, dist, pushing)
    assert s["rows"] == 2  # the one-ant row is left out
    assert s["entropy"] == pytest.approx(1.0) and s["pushing_weight"] == pytest.approx(1.0)
    assert s["chance"] == pytest.approx((1 / 3 + 1 / 4) / 2) and s["pushing_rows"] == 1  # pushing ant 3 is inactive
    on_nearest = torch.tensor([[0.2, 0.6, 0.2, 0], [0.1, 0.1, 0.2, 0.6], [1.0, 0, 0, 0]])
    s = attention_stats(on_nearest, mask, dist, pushing)
    assert s["nearest_heaviest"] == 1.0
    h0 = -(2 * 0.2 * math.log(0.2) + 0.6 * math.log(0.6)) / math.log(3)
    h1 = -(2 * 0.1 * math.log(0.1) + 0.2 * math.log(0.2) + 0.6 * math.log(0.6)) / math.log(4)
    assert s["entropy"] == pytest.approx((h0 + h1) / 2)
    assert s["pushing_weight"] == pytest.approx(0.6 / 0.2)  # row 0 only: ant 1 pushes, ants 0 and 2 do not
    s = attention_stats(on_nearest.flip(1), mask, dist, pushing)
    assert s["nearest_heaviest"] == 0.0


def test_world_facts_and_memory_facts_of_a_hand_placed_state():
    cfg = SIM.replace(num_ants=3)
    st = HiveEnv(cfg, 2).sim.state
    mg = st.level.goal_pos + torch.tensor([[8.0, 0.0], [-6.0, 4.0]])  # world 0 is 10 from the goal, world 1 is 4
    off = torch.tensor([[[1.6, 0.0], [-1.6, 0.0], [0.0, 0.0]],  # x of ants 0-2 from the MacGuffin, per world
                        [[-1.2, 1.0], [1.2, -1.0], [5.0, 0.0]]])  # y
    st = st.replace(poly_pos=torch.cat([mg[:, None], st.poly_pos[:, 1:]], 1), ant_pos=mg[:, None] + off,
                    poly_vel=torch.cat([torch.tensor([[3.0, 0.0], [4.0, 0.0]])[:, None], st.poly_vel[:, 1:]], 1),
                    ant_active=torch.tensor([[True, True], [True, True], [True, False]]),
                    step_count=torch.tensor([10, 20]))
    facts, ant_d, behind = world_facts(cfg, st)
    f = dict(zip(TARGETS, facts.T))
    assert torch.allclose(f["goal_distance"], torch.tensor([10.0, 4.0]) / 40)
    assert torch.allclose(f["speed"], torch.tensor([5.0, 0.0]))
    assert torch.allclose(f["goal_dir_x"], torch.tensor([-0.8, 0.0])) and torch.allclose(f["goal_dir_y"], torch.tensor([0.6, -1.0]))
    assert torch.allclose(ant_d, torch.tensor([[2.0, 2.0, 5.0], [1.0, 1.0, 0.0]]))
    assert torch.allclose(f["ants_at_macguffin"], torch.tensor([2 / 3, 2 / 2]))  # ant 2 of world 1 is inactive
    assert behind.tolist() == [[True, False, False], [True, False, False]]  # on the far side from the goal
    assert torch.allclose(f["time"], torch.tensor([10, 20]) / 40)
    # line_blocked follows the MacGuffin: a barrier placed across its line now, wherever it started
    k = 1 + cfg.num_cubes  # the first barrier slot
    mid = (mg + st.level.goal_pos) / 2
    wall = st.level.poly_local[:, k].abs().amax(1)  # (2, B) the barrier's half extents
    lv = dataclasses.replace(st.level, poly_active=st.level.poly_active.clone())
    lv.poly_active[k] = True
    pos = st.poly_pos.clone()
    pos[:, k] = mid
    pos[:, k, 1] = mid[:, 1] + 2 * wall[:, 1] + 10.0  # world 1: moved well off the line
    st2 = st.replace(poly_pos=pos, level=dataclasses.replace(lv, poly_pos=pos.clone()))
    blocked = dict(zip(TARGETS, world_facts(cfg, st2)[0].T))["line_blocked"]
    assert blocked.tolist() == [1.0, 0.0]
    # the memory probe: world 0's barrier stands across the line, world 1's does not
    t = 50
    for last, rows, target in (([t - 3, t - 3], [False, True], [0.0, 0.0]),  # in sight lately: not a memory row
                               ([t - GAP + 1, t - GAP], [False, True], [0.0, 0.0]),  # the window's edge
                               ([t - GAP, t - GAP], [True, True], [1.0, 0.0]),  # seen just before the window
                               ([5, 5], [True, True], [1.0, 0.0]),
                               ([-1, -1], [True, True], [0.0, 0.0])):  # never seen: nothing to remember
        r, y = memory_facts(cfg, st2, torch.tensor([last]), t)
        assert r.tolist() == rows and y.tolist() == target, last


def test_collect_records_the_actors_command_and_weights_in_first_episodes(tiny_checkpoint, tmp_path):
    ckpt = tiny_checkpoint("hive", 3, SIM)
    r = collect(ckpt, worlds=6, seed=5, every=10, compile=False)
    n = len(r["world"])
    assert 0 < n <= 6 * 4 and r["command"].shape == (n, 16) and r["facts"].shape == (n, len(TARGETS))
    w = r["attention"]
    assert torch.allclose(w.sum(1), torch.ones(n)) and (w[~r["mask"]] == 0).all()
    assert set(r["facts"][:, TARGETS.index("time")].mul(40).round().tolist()) <= {0.0, 10.0, 20.0, 30.0}
    # the first recorded rows are every world at step 0
    assert r["world"][:6].tolist() == list(range(6)) and (r["facts"][:6, TARGETS.index("time")] == 0).all()
    cfg = evaluation_config(load_policy(ckpt)[2], 3, 5)  # at step 0 the line is the start line
    level = HiveEnv(cfg, 6).sim.state.level
    assert r["facts"][:6, TARGETS.index("line_blocked")].bool().tolist() == start_line_blocked(cfg, level).tolist()
    assert r["memory_rows"].shape == r["remembered"].shape == (n,) and r["memory_rows"].dtype == torch.bool
    assert (r["remembered"][:6] == 0).all()  # at step 0 nothing was seen before
    # a command made constant (refine's last linear layer zeroed) explains nothing of any world fact
    blind = load_checkpoint(ckpt)
    blind["actor_state_dict"]["refine.3.weight"].zero_()
    save_atomic(blind, tmp_path / "blind.pt")
    out = probe(str(tmp_path / "blind.pt"), worlds=6, seed=5, every=10, compile=False)
    assert out["command_std_over_obs_mean_std"] == 0.0
    assert all(v <= 1e-6 or math.isnan(v) for v in out["r2_command"].values())
    assert out["r2_obs_mean"]["time"] > 0.99  # the observation carries the steps remaining


def test_collect_leaves_out_the_recurrent_models_zero_first_command(tiny_checkpoint):
    ckpt = tiny_checkpoint("hive-lstm", 3, SIM)
    r = collect(ckpt, worlds=6, seed=5, every=10, compile=False)
    steps = r["facts"][:, TARGETS.index("time")].mul(40).round()
    assert len(steps) and (steps > 0).all() and set(steps.tolist()) <= {10.0, 20.0, 30.0}
    assert (r["command"].abs().sum(1) > 0).all()  # c_{t-1} after a step is no longer the zero state
    # the cell state recorded is the one the command was read out of: h = o * tanh(c), o in (0, 1)
    cell = r["cell"]
    assert cell.shape == r["command"].shape and (cell.abs().sum(1) > 0).all()
    assert (r["command"].abs() <= torch.tanh(cell).abs() + 1e-6).all()
    assert (r["command"] * cell >= 0).all()  # the same sign, unit by unit
    out = probe(ckpt, worlds=6, seed=5, every=10, compile=False)
    assert set(out["r2_cell"]) == set(TARGETS) and "r2_cell" in out["memory"]
    hive = collect(tiny_checkpoint("hive", 3, SIM), worlds=6, seed=5, every=10, compile=False)
    assert "cell" not in hive  # a non-recurrent model has no cell state


def test_probe_refuses_models_without_a_team_command(tiny_checkpoint):
    for model, pooling, what in (("mlp", "attention", "the joint MLP baseline"), ("hive", "none", "a HIVE model without pooling")):
        ckpt = tiny_checkpoint(model, 3, SIM, pooling=pooling)
        with pytest.raises(CommandError, match=f"is {what}, which has no team command to probe"):
            collect(ckpt, worlds=4, seed=5, every=10, compile=False)


def test_probe_cli_writes_a_line_per_checkpoint_and_refuses_in_one_sentence(tiny_checkpoint, tmp_path, monkeypatch, capsys):
    import json

    import command_probe

    hive_ckpt, mlp_ckpt = tiny_checkpoint("hive", 3, SIM), tiny_checkpoint("mlp", 3, SIM)
    out = tmp_path / "probe.jsonl"
    monkeypatch.setattr(sys, "argv", ["command_probe.py", "--worlds", "4", "--no-compile", "--jsonl", str(out),
                                      f"a={hive_ckpt}", hive_ckpt, f"r={tiny_checkpoint('hive-lstm', 3, SIM)}"])
    command_probe.main()
    rows = [json.loads(line) for line in out.read_text().splitlines()]
    assert [r["name"] for r in rows] == ["a", "latest.pt", "r"]
    r2 = [torch.tensor(list(r["r2_command"].values())) for r in rows]
    assert torch.allclose(r2[0], r2[1], equal_nan=True)  # the same checkpoint probes the same
    assert ["r2_cell" in r for r in rows] == [False, False, True]
    table = capsys.readouterr().out.splitlines()
    assert table[0].startswith("| checkpoint | goal_distance R² (obs mean) |") and table[2].startswith("| `a` | ")
    cells = table.index(next(line for line in table if line.startswith("| recurrent checkpoint |")))
    assert table[cells + 2].startswith("| `r` | ") and cells + 3 == len(table)  # the recurrent checkpoint's row only
    monkeypatch.setattr(sys, "argv", ["command_probe.py", "--worlds", "4", "--no-compile", "--jsonl", str(out), mlp_ckpt])
    with pytest.raises(SystemExit, match="is the joint MLP baseline, which has no team command to probe"):
        command_probe.main()
    assert len(out.read_text().splitlines()) == 3  # the refusal wrote nothing
