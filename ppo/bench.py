"""Where a training iteration's time goes: sim, policy inference, PPO update, other.

Everything is measured in one process, one after the other: the sim alone with random
actions, a plain matmul at the networks' precision (the "peak"), then a few full rsl-rl
iterations with each phase timed, then one more iteration under FlopCounterMode to count
the networks' FLOPs (matmuls only, as is usual) while MatmulRecorder notes every matmul's
shapes, and last each of those matmuls timed alone: the time the networks would take if
nothing but their matmuls cost anything, hence the best GFLOP/s their shapes allow.

The counted iteration runs with the fused RNN kernels off (`counting_flops`): FlopCounterMode
has no formula for oneDNN's or cuDNN's LSTM, which would count as 0 FLOPs; unfused, the
LSTM's gate matmuls show as mm and addmm like every other layer's. The timed iterations keep
the fused kernels.
"""

from __future__ import annotations

import contextlib
import time
import warnings
from collections import Counter, defaultdict

import torch
from torch.utils._python_dispatch import TorchDispatchMode
from torch.utils.flop_counter import FlopCounterMode

from nets.config import ModelConfig
from ppo.config import PPOConfig
from ppo.train import HiveRunner
from sim.config import SimConfig
from sim.env import HiveEnv


def matmul_peak_gflops(dtype: torch.dtype, device: torch.device, n: int = 2048, reps: int = 6) -> float:
    """Best-of GFLOP/s of an n x n matmul in ``dtype`` (the machine's plain-matmul peak)."""
    a = torch.randn(n, n, device=device).to(dtype)
    b = torch.randn(n, n, device=device).to(dtype)
    best = float("inf")
    for _ in range(reps):
        _sync(device)
        t = time.perf_counter()
        a @ b
        _sync(device)
        best = min(best, time.perf_counter() - t)
    return 2 * n ** 3 / best / 1e9


_aten = torch.ops.aten
_MATMULS = {_aten.mm.default: (0, 1), _aten.bmm.default: (0, 1),  # op -> positions of its two factors
            _aten.addmm.default: (1, 2), _aten.baddbmm.default: (1, 2)}

Operand = tuple[tuple[int, ...], tuple[int, ...]]
"""A matmul factor as (shape, stride): a transposed view multiplies at another speed."""


class MatmulRecorder(TorchDispatchMode):
    """Counts every mm / addmm / bmm / baddbmm that runs inside it, by its factors' shapes,
    strides and dtype: ``calls[(a, b, dtype)] = n``, with ``a`` and ``b`` Operands."""

    def __init__(self) -> None:
        super().__init__()
        self.calls: Counter = Counter()

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        kwargs = kwargs or {}
        if func in _MATMULS:
            i, j = _MATMULS[func]
            a, b = args[i], args[j]
            self.calls[((tuple(a.shape), tuple(a.stride())), (tuple(b.shape), tuple(b.stride())), a.dtype)] += 1
        else:  # composite ops (aten.linear, aten.matmul in inference mode): record what they run
            with self:
                out = func.decompose(*args, **kwargs)
            if out is not NotImplemented:
                return out
        return func(*args, **kwargs)


@contextlib.contextmanager
def counting_flops():
    """FlopCounterMode (yielded) with the fused RNN kernels off, so that an LSTM's matmuls
    are counted: oneDNN's and cuDNN's LSTM ops have no FLOP formula and would count 0."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="TF32 acceleration on top of oneDNN")  # set with the flags
        with torch.backends.mkldnn.flags(enabled=False), torch.backends.cudnn.flags(enabled=False), \
                FlopCounterMode(display=False) as counter:
            yield counter


def matmul_flops(a: Operand, b: Operand) -> int:
    """FLOPs of one (batched) product of factors shaped (..., m, k) and (..., k, n)."""
    (sa, _), (sb, _) = a, b
    batch = sa[0] if len(sa) == 3 else 1
    return 2 * batch * sa[-2] * sa[-1] * sb[-1]


def _factor(op: Operand, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    shape, stride = op
    if 0 in stride:  # a broadcast (expanded) factor: time it as a dense one
        return torch.randn(shape, device=device).to(dtype)
    return torch.empty_strided(shape, stride, dtype=dtype, device=device).normal_()


def matmuls_alone_s(calls: Counter, device: torch.device, reps: int = 5) -> float:
    """Seconds the recorded matmuls take run one by one on fresh operands of the same shapes,
    strides and dtype (each the best of ``reps``), summed over their counts."""
    total = 0.0
    for (a, b, dtype), n in calls.items():
        x, y = _factor(a, dtype, device), _factor(b, dtype, device)
        best = float("inf")
        for _ in range(reps):
            _sync(device)
            t = time.perf_counter()
            torch.matmul(x, y)
            _sync(device)
            best = min(best, time.perf_counter() - t)
        total += n * best
    return total


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


class _Timers:
    """Wraps callables so each call's wall time is added to a named bucket."""

    def __init__(self, device: torch.device):
        self.device, self.s = device, defaultdict(float)

    def wrap(self, fn, name: str):
        def timed(*a, **k):
            _sync(self.device)
            t = time.perf_counter()
            out = fn(*a, **k)
            _sync(self.device)
            self.s[name] += time.perf_counter() - t
            return out
        return timed


def bench_train(sim: SimConfig, worlds: int, model: ModelConfig, ppo: PPOConfig, iterations: int = 3,
                device: str = "cpu", compile: bool = True, sim_steps: int = 30, compile_networks: bool = False) -> dict:
    """Run ``iterations`` timed training iterations (after one warm-up) and report the split."""
    dev = torch.device(device)
    B, T = worlds, ppo.steps_per_env
    env = HiveEnv(sim, B, device=dev, compile=compile)

    # 1. the sim alone, random actions
    gen = torch.Generator(device=dev).manual_seed(0)
    acts = [torch.rand(B, sim.num_ants * 3, device=dev, generator=gen) * 2 - 1 for _ in range(4)]
    for i in range(3):
        env.step(acts[i % 4])
    _sync(dev)
    t = time.perf_counter()
    for i in range(sim_steps):
        env.step(acts[i % 4])
    _sync(dev)
    sim_only = B * sim_steps / (time.perf_counter() - t)

    # 2. the peak a plain matmul reaches at the networks' precision
    peak = matmul_peak_gflops(torch.bfloat16 if model.bf16 else torch.float32, dev)

    # 3. full iterations, phases timed
    info = {"run": "bench", "model": model.to_dict(), "ppo": ppo.to_dict(), "sim": {}, "num_ants": sim.num_ants,
            "ants": str(sim.num_ants), "worlds": B, "seed": 0}
    runner = HiveRunner(env, info, None, device, compile_networks=compile_networks)
    alg, timers = runner.alg, _Timers(dev)
    env.step = timers.wrap(env.step, "sim")
    alg.act = timers.wrap(alg.act, "policy")
    alg.process_env_step = timers.wrap(alg.process_env_step, "storage")
    alg.compute_returns = timers.wrap(alg.compute_returns, "returns")
    alg.update = timers.wrap(alg.update, "update")
    runner.learn(1, init_at_random_ep_len=True)  # warm-up: compiles, allocates the storage
    timers.s.clear()
    _sync(dev)
    t = time.perf_counter()
    runner.learn(iterations)
    _sync(dev)
    total = time.perf_counter() - t
    split = {k: v / iterations for k, v in timers.s.items()}
    per_it = total / iterations

    # 4. one more iteration to count the networks' FLOPs and note their matmuls
    alg.actor, alg.critic = alg._raw_actor, alg._raw_critic  # count in eager mode (same FLOPs, compiled or not)
    with counting_flops() as counter, MatmulRecorder() as recorder:
        runner.learn(1)
    flops = counter.get_total_flops()
    network_s = split.get("policy", 0) + split.get("update", 0) + split.get("returns", 0)
    model_gflops = flops / network_s / 1e9 if network_s else float("nan")

    # 5. the same matmuls alone: the best the networks could do with these shapes
    matmul_s = matmuls_alone_s(recorder.calls, dev)
    matmul_flops_total = sum(n * matmul_flops(a, b) for (a, b, _), n in recorder.calls.items())
    params = sum(p.numel() for p in alg.actor.parameters()) + sum(p.numel() for p in alg.critic.parameters())
    other = per_it - sum(split.values())
    return {
        "worlds": B, "ants": sim.num_ants, "model": model.model, "pooling": model.pooling, "width": model.width,
        "bf16": model.bf16, "compile_networks": compile_networks, "steps_per_env": T, "epochs": ppo.epochs,
        "minibatches": ppo.minibatches,
        "device": str(dev), "threads": torch.get_num_threads(), "parameters": params,
        "env_steps_per_s": sim_only,
        "train_env_steps_per_s": B * T / per_it,
        "iteration_s": per_it,
        "split_s": {"sim": split.get("sim", 0), "policy": split.get("policy", 0), "update": split.get("update", 0),
                    "returns": split.get("returns", 0), "storage": split.get("storage", 0), "other": other},
        "non_network_share": (split.get("sim", 0) + split.get("storage", 0) + other) / per_it,
        "model_flops_per_env_step": flops / (B * T),
        "model_gflops_per_s": model_gflops,
        "peak_gflops_per_s": peak,
        "fraction_of_peak": model_gflops / peak,
        "matmul_flops_per_env_step": matmul_flops_total / (B * T),
        "matmuls_alone_s": matmul_s,
        "matmul_ceiling_gflops_per_s": matmul_flops_total / matmul_s / 1e9,
        "matmul_share_of_network": matmul_s / network_s if network_s else float("nan"),
    }
