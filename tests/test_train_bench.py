"""`hive.py bench --train`'s accounting: the matmul recorder against FlopCounterMode and
hand-counted shapes, and one tiny benchmark's invariants (no timing is asserted)."""

import pytest
import torch
from tensordict import TensorDict
from torch.utils.flop_counter import FlopCounterMode

from nets.config import ModelConfig
from ppo.bench import MatmulRecorder, _factor, bench_train, counting_flops, matmul_flops
from ppo.checkpoint import build_models
from ppo.config import PPOConfig
from sim.config import SimConfig


def test_recorder_sees_a_linear_layers_three_matmuls_as_the_flop_counter_counts_them():
    torch.manual_seed(0)
    layer = torch.nn.Linear(7, 5)
    x = torch.randn(3, 7, requires_grad=True)
    with FlopCounterMode(display=False) as counter, MatmulRecorder() as rec:
        layer(x).square().sum().backward()
    # forward (3x7)(7x5); backward: grad of x (3x5)(5x7), grad of the weight (5x3)(3x7)
    mkn = sorted((a[0][-2], a[0][-1], b[0][-1]) for a, b, _ in rec.calls)
    assert mkn == [(3, 5, 7), (3, 7, 5), (5, 3, 7)]
    assert all(n == 1 for n in rec.calls.values())
    total = sum(n * matmul_flops(a, b) for (a, b, _), n in rec.calls.items())
    assert total == 3 * 2 * 3 * 7 * 5 == counter.get_total_flops()
    # the weight's gradient multiplies a transposed view of the output gradient
    (grad_out_t,) = [a for a, b, _ in rec.calls if a[0] == (5, 3)]
    assert grad_out_t[1] == (1, 5)


def test_recorder_counts_batched_matmuls_and_repeats():
    a, b = torch.randn(4, 2, 3), torch.randn(4, 3, 6)
    with MatmulRecorder() as rec:
        for _ in range(3):
            torch.bmm(a, b)
    ((key, n),) = rec.calls.items()
    assert n == 3 and key[0] == ((4, 2, 3), (6, 3, 1)) and key[2] == torch.float32
    assert matmul_flops(key[0], key[1]) == 2 * 4 * 2 * 3 * 6


def test_a_rebuilt_factor_has_the_recorded_shape_stride_and_dtype():
    t = _factor(((5, 3), (1, 5)), torch.bfloat16, torch.device("cpu"))
    assert t.shape == (5, 3) and t.stride() == (1, 5) and t.dtype == torch.bfloat16
    e = _factor(((4, 2), (0, 1)), torch.float32, torch.device("cpu"))  # a broadcast factor becomes dense
    assert e.shape == (4, 2) and e.is_contiguous()


def test_an_lstms_matmuls_are_counted_with_the_fused_kernels_off():
    """oneDNN's fused LSTM has no FLOP formula (0 counted); counting_flops unfuses it.
    By hand, T steps of N rows, input I, hidden H: forward 2 T N 4H (I + H); backward twice
    that, less the first step's hidden-state gradient (h0 needs none), 2 N 4H H."""
    T, N, I, H = 7, 5, 16, 32
    fused_flag = torch.backends.mkldnn.enabled
    torch.manual_seed(0)
    lstm = torch.nn.LSTM(I, H)
    x = torch.randn(T, N, I, requires_grad=True)
    with FlopCounterMode(display=False) as fused:
        lstm(x)[0].sum().backward()
    if torch.backends.mkldnn.is_available():  # the fused oneDNN op runs, and counts nothing:
        assert fused.get_total_flops() == 0  # why counting_flops exists
    forward = 2 * T * N * 4 * H * (I + H)
    with counting_flops() as counter:
        out = lstm(x)[0].sum()
    assert counter.get_total_flops() == forward
    with counting_flops() as counter:
        out.backward()
    assert counter.get_total_flops() == 2 * forward - 2 * N * 4 * H * H
    assert torch.backends.mkldnn.enabled == fused_flag  # the flag is restored


def test_the_recurrent_critic_counts_its_lstm_step_on_top_of_the_non_recurrent_one():
    """One rollout step of B worlds: the hive-lstm critic is the hive critic plus one LSTM
    step over its W-wide command, 2 B 4W (W + W) FLOPs."""
    A, D, W, B = 3, 70, 16, 4
    batch = TensorDict({"ants": torch.randn(B, A, D), "mask": torch.ones(B, A, dtype=torch.bool)}, batch_size=[B])
    counts = {}
    for model in ("hive", "hive-lstm"):
        _, critic = build_models(ModelConfig(model=model, width=W, heads=2), A, D)
        with counting_flops() as counter:
            critic(batch)
        counts[model] = counter.get_total_flops()
    assert counts["hive-lstm"] - counts["hive"] == 2 * B * 4 * W * (W + W)


@pytest.mark.parametrize("model", ["hive", "hive-lstm"])
def test_a_tiny_training_benchmark_records_every_matmul_it_counts(model):
    """The matmuls timed alone are all the FLOPs FlopCounterMode counted in that iteration
    (the LSTM's included), so the ceiling and the share are of the same work."""
    r = bench_train(SimConfig(num_ants=3), worlds=4, model=ModelConfig(model=model, width=16, heads=2),
                    ppo=PPOConfig(steps_per_env=4, epochs=1, minibatches=2), iterations=1, compile=False, sim_steps=2)
    s = r["split_s"]
    assert min(s[k] for k in ("sim", "policy", "update", "returns", "storage")) > 0  # every phase was timed
    assert r["model_flops_per_env_step"] > 0
    assert r["matmul_flops_per_env_step"] == pytest.approx(r["model_flops_per_env_step"], rel=1e-12)
    assert r["matmuls_alone_s"] > 0 and r["matmul_ceiling_gflops_per_s"] > 0
