"""Where a training iteration's time goes: sim, policy inference, PPO update, other.

Everything is measured in one process, one after the other: the sim alone with random
actions, a plain matmul at the networks' precision (the "peak"), then a few full rsl-rl
iterations with each phase timed, then one more iteration under FlopCounterMode to count
the networks' FLOPs (matmuls only, as is usual).
"""

from __future__ import annotations

import time
from collections import defaultdict

import torch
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

    # 4. one more iteration to count the networks' FLOPs
    alg.actor, alg.critic = alg._raw_actor, alg._raw_critic  # count in eager mode (same FLOPs, compiled or not)
    with FlopCounterMode(display=False) as counter:
        runner.learn(1)
    flops = counter.get_total_flops()
    network_s = split.get("policy", 0) + split.get("update", 0) + split.get("returns", 0)
    model_gflops = flops / network_s / 1e9 if network_s else float("nan")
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
    }
