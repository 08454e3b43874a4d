"""HIVE-torch: the one command-line entry point.

Examples:
    python hive.py render --seed 3 --out world.png --rays
    python hive.py bench --worlds 4096 --ants 5 --steps 200
    python hive.py bench --worlds 256 --ants 8 --steps 50 --no-compile --json
    python hive.py render --seed 7 --out tri.png --sim.cube-sides 3 --sim.max-barriers 0
    python hive.py train --model hive --pooling attention --ants 5 --worlds 1024 --iterations 200 --run hive
    python hive.py train --run hive --iterations 400 --resume
    python hive.py bench --train --worlds 1024 --ants 5 --model hive --json
    python hive.py eval --ckpt logs/hive/latest.pt --ants 5,8 --episodes 1000 --json
    python hive.py table --runs results/checkpoints/hive.pt results/checkpoints/mlp.pt --episodes 1000
    python hive.py table --kind pooling --runs results/checkpoints/hive.pt results/runs/pool-mean/latest.pt
    python hive.py plot --kind curves --inputs logs/hive logs/mlp --smooth 10
    python hive.py runs --inputs results/runs/hive results/runs/hive-lstm --last 100 --window 500
    python hive.py replay --ckpt results/checkpoints/hive.pt --ants 8 --out episode.rrd --strip strip.png
    python hive.py replay --policy scripted --rays --out scripted.rrd

Every flag comes from a typed dataclass below (or `sim.config.SimConfig`, under `--sim.*`);
`python hive.py CMD --help` lists them with their documentation.
"""

from __future__ import annotations

import json
import resource
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Literal

import torch
import tyro

from eval.policies import CommandError
from nets.config import ModelConfig
from ppo.checkpoint import CheckpointError
from ppo.config import PPOConfig
from ppo.train import TrainArgs
from sim.config import ConfigError, SimConfig


def _sim_config(base: SimConfig, ants: int | None, seed: int | None = None) -> SimConfig:
    changes = {}
    if ants is not None:
        changes["num_ants"] = ants
    if seed is not None:
        changes["seed"] = seed
    return base.replace(**changes) if changes else base


@dataclass
class Render:
    """Draw one world top-down to a PNG: border, barriers, cubes, MacGuffin, goal, ants."""

    out: str = "world.png"
    """PNG file to write."""
    seed: int = 0
    """Level seed."""
    world: int = 0
    """World id within that seed (each id is a different level)."""
    ants: int | None = None
    """Ants per world (default: the config's)."""
    rays: bool = False
    """Also draw the LiDAR rays, coloured by what they hit."""
    steps: int = 0
    """Step the world this many times with random actions first (to see physics at work)."""
    sim: SimConfig = field(default_factory=SimConfig)
    """World configuration."""


@dataclass
class Bench:
    """Step the full world (physics, LiDAR, observations, rewards, auto-resets) with random
    actions and report env-steps/s and ant-steps/s."""

    worlds: int = 4096
    """B, worlds stepped together."""
    ants: int | None = None
    """A, ants per world (default: the config's, 5)."""
    steps: int = 100
    """Timed steps (after the warm-up)."""
    warmup: int = 5
    """Untimed steps first (they include the compilation)."""
    device: str = "cpu"
    """Torch device: cpu, cuda, cuda:1, ..."""
    compile: bool = True
    """Compile the step with torch.compile (about a minute on 2 CPU cores, cached after)."""
    json: bool = False
    """Print one JSON object instead of text."""
    block_worlds: int = 4096
    """Step the worlds in blocks of at most this many (cache blocking; see sim.world.Sim)."""
    train: bool = False
    """Benchmark whole training iterations instead (rollout inference + PPO update), with the
    split of an iteration, the model's FLOPs per env-step and a matmul peak, all in this run."""
    iterations: int = 3
    """--train: timed iterations (after one warm-up iteration)."""
    compile_networks: bool = False
    """--train: compile the actor and critic (rsl-rl's torch_compile_mode)."""
    net: Annotated[ModelConfig, tyro.conf.OmitArgPrefixes] = field(default_factory=ModelConfig)
    """--train: the model (flags --model, --pooling, --width, --bf16, ...)."""
    ppo: PPOConfig = field(default_factory=PPOConfig)
    """--train: PPO settings."""
    sim: SimConfig = field(default_factory=SimConfig)
    """World configuration."""


@dataclass
class Eval:
    """The paper's protocol: one greedy episode of up to 1000 steps in each of --episodes
    parallel worlds, on held-out levels; success rate, worlds completed, average time left
    (--actions plays a checkpoint's other actions on the same levels, outside the protocol)."""

    ckpt: str | None = None
    """Checkpoint written by `hive.py train` (a run's latest.pt or model_<it>.pt)."""
    policy: Literal["checkpoint", "scripted", "detour", "detour-view", "detour-memory", "random"] = "checkpoint"
    """Who plays: the checkpoint's actor (see --actions), or (no --ckpt) a reference without learning:
    the scripted push of eval.policies straight at the goal, the same push along the shortest
    route round the barriers (detour; it reads the level), or round only what the team's LiDAR
    sees of them this step (detour-view) or has seen this episode (detour-memory;
    eval.policies.TeamDetour), or uniform random actions, on the default world."""
    ants: str = ""
    """Team size(s): 8, a range 1-16 or a list 5,8 (default: as trained)."""
    episodes: int = 1000
    """n, episodes (= worlds, run in parallel)."""
    seed: int = 5
    """Evaluation seed (the paper's is 5); it plays levels no training seed can produce."""
    device: str = "cpu"
    """Torch device."""
    compile: bool = True
    """Compile the simulation step (about 2 min the first time on 2 cores, cached after)."""
    json: bool = False
    """Print one JSON object (with several team sizes: {"by_ants": [...]})."""
    out: str | None = None
    """Write per-episode results (JSON lines) here; with several team sizes, one file each,
    named <stem>_ants<A><suffix>."""
    barriers: int | None = None
    """Barrier slots (default: as trained, 0 to 3); each level draws up to this many."""
    min_barriers: int | None = None
    """Fewest barriers a level gets (default: as trained)."""
    cubes: int | None = None
    """Movable cubes (default: as trained, 5)."""
    ant_force: float | None = None
    """Force of an ant's full move action (default: as trained, 100). Outside the protocol: a
    probe of whether more ants help by their force (A ants push with at most A x this)."""
    ant_mass: float | None = None
    """Mass of an ant (default: as trained, 0.2). Outside the protocol: an ant starts each step
    at rest, so its speed scales with force / mass; scale both to give more push at the same
    speed."""
    actions: Literal["mean", "expected", "sample"] = "mean"
    """How the checkpoint's Gaussian N(m, s^2) becomes actions: the protocol's greedy mean m;
    'expected', the mean of the clipped action the world executes, E[clip(a, -1, 1)]
    (deterministic too); or 'sample', drawn as in training (noise seeded by --seed; it depends
    on the device, and a list of team sizes is then played one size at a time). With discrete
    actions (--action-dist discrete): each bucket's most likely value, the mean executed
    action, or a draw."""
    command: Literal["own", "shuffled", "mean"] = "own"
    """Which team command the ants act on (HIVE models with pooling), a test of whether they use
    it: their own (the protocol); 'shuffled', another world's of the same step (world b gets
    world b - 1's: the commands' spread kept, their link to the team's level broken); or 'mean',
    the average over the worlds of the step. Outside the protocol."""


@dataclass
class Replay:
    """Record episodes to a rerun file (open it with `rerun FILE.rrd`): bodies, ants with
    headings, optional LiDAR rays, attention weights, command norm, reward and progress.
    Without --ckpt a scripted or random team plays, to inspect the world before training."""

    out: str = "results/replays/episode.rrd"
    """Rerun file to write."""
    ckpt: str | None = None
    """Checkpoint whose greedy actor plays (default: --policy)."""
    policy: Literal["scripted", "detour", "detour-view", "detour-memory", "random"] = "scripted"
    """Without --ckpt: a hand-written push (eval.policies.scripted_policy), the same push round the
    barriers (eval.policies.detour_policy), round what the team sees of them now or has seen
    this episode (detour-view, detour-memory: eval.policies.TeamDetour) or uniform random actions."""
    ants: int | None = None
    """Team size (default: as trained, or 5)."""
    seed: int = 5
    """Evaluation seed: held-out levels, as hive.py eval plays them."""
    world: int = 0
    """Which world of that seed (hive.py eval's world w plays the same level)."""
    episodes: int = 1
    """Consecutive episodes to record."""
    max_steps: int | None = None
    """Stop after this many steps in all (default: when the episodes end)."""
    rays: bool = False
    """Also record every ant's LiDAR rays."""
    strip: str | None = None
    """Also draw a strip of snapshots of the first episode to this PNG."""
    frames: int = 6
    """Snapshots in the strip."""
    device: str = "cpu"
    """Torch device."""
    sim: SimConfig = field(default_factory=SimConfig)
    """World configuration without --ckpt (with one: as trained)."""


@dataclass
class Table:
    """The paper's Table 2 from a set of checkpoints (one per model kind): MLP at 5 ants,
    non-recurrent and recurrent HIVE at 5 and 8, beside the paper's numbers; or, with --kind
    pooling, the pooling ablation: non-recurrent checkpoints (one or more per pooling, its
    seeds) at 5 and 8 ants."""

    runs: list[str]
    """Checkpoints: one per model kind (hive, hive-lstm, mlp), or with --kind pooling
    non-recurrent HIVE checkpoints, one or more per pooling (several are its seeds, each
    with its own line and their mean on another, and each pooling is compared with attention
    across seeds: Welch's and the paired t by training seed); rows of a missing one say so."""
    kind: Literal["paper", "pooling"] = "paper"
    """paper: Table 2; pooling: the pooling ablation."""
    episodes: int = 1000
    """Episodes per row (the paper's protocol: 1000)."""
    seed: int = 5
    """Evaluation seed."""
    out: str | None = None
    """Writes OUT.md and OUT.json (default results/table2, or results/ablation for --kind pooling)."""
    reuse: bool = True
    """Keep the rows of an existing OUT.json whose checkpoint (by SHA-256), episodes and seed
    are unchanged instead of evaluating them again (--no-reuse evaluates every row)."""
    device: str = "cpu"
    """Torch device."""
    compile: bool = True
    """Compile the simulation step."""


@dataclass
class Plot:
    """Figures (PNG): training curves from runs' metrics, success against team size from
    `hive.py eval --json` files, or Table 2 or the pooling ablation as bars from `hive.py table`'s JSON."""

    kind: Literal["curves", "team-size", "table"]
    """Which figure."""
    inputs: list[str]
    """curves: run folders (or metrics.jsonl files); team-size: eval JSON files; table: the table JSON."""
    labels: list[str] = field(default_factory=list)
    """One label per input (default: the run folder or file name)."""
    out: str | None = None
    """PNG to write (default: results/plots/KIND.png)."""
    smooth: int = 1
    """curves: trailing moving average over this many iterations."""
    trained_ants: int = 5
    """team-size: the training team size, marked on the plot (0: none)."""


@dataclass
class Runs:
    """A table of training runs (from their folders): iterations, env-steps, wall time,
    env-steps/s, when the curriculum reached the paper's levels, training success at the end."""

    inputs: list[str]
    """Run folders written by `hive.py train` (logs/NAME or results/runs/NAME)."""
    last: int = 100
    """Training success and policy std over each run's last LAST iterations."""
    out: str | None = None
    """Also write the markdown table here (and OUT with .json for the summaries)."""
    window: int | None = None
    """Also a second table: each run's training success over windows of WINDOW iterations, side
    by side (how two seeds or recipes compare along the way)."""


def parse_team_sizes(spec: str) -> list[int]:
    """'8' -> [8]; '1-4' -> [1, 2, 3, 4]; '5,8' -> [5, 8]."""
    sizes: list[int] = []
    try:
        for part in spec.split(","):
            lo, _, hi = part.partition("-")
            sizes += list(range(int(lo), int(hi or lo) + 1))
    except ValueError:
        sizes = []
    if not sizes or min(sizes) < 1:
        raise ConfigError(f"--ants {spec!r} is invalid: give a team size (8), a range (1-16) or a list (5,8), "
                          f"all >= 1.")
    return sizes


def run_eval(args: Eval) -> dict:
    from eval.policies import reference_policy
    from eval.protocol import evaluate_checkpoint, evaluation_config, run_episodes, summarize, write_rows
    from ppo.checkpoint import load_checkpoint

    if args.episodes < 1:
        raise ConfigError(f"--episodes ({args.episodes}) must be >= 1.")
    if args.seed < 0:
        raise ConfigError(f"--seed ({args.seed}) must be >= 0.")
    if (args.policy == "checkpoint") == (args.ckpt is None):
        raise ConfigError("give --ckpt (a trained model) or --policy scripted|detour|detour-view|detour-memory|random "
                          "(a reference), not both or neither.")
    if args.actions != "mean" and args.ckpt is None:
        raise ConfigError(f"--actions {args.actions} is for a checkpoint's action distribution; give --ckpt with it "
                          "(the reference policies take --actions mean).")
    if args.command != "own" and args.ckpt is None:
        raise ConfigError(f"--command {args.command} is for a checkpoint's team command; give --ckpt with it.")
    info = load_checkpoint(args.ckpt)["infos"]["hive"] if args.ckpt else None
    trained_ants = info["num_ants"] if info else SimConfig().num_ants
    sizes = parse_team_sizes(args.ants) if args.ants else [trained_ants]
    conditions = dict(barriers=args.barriers, min_barriers=args.min_barriers, cubes=args.cubes,
                      ant_force=args.ant_force, ant_mass=args.ant_mass)
    # several team sizes: one world of max(sizes) ant slots, the unused ones masked out, so the
    # compiled step is built once (the active ants start as in a world of their own size); not
    # for a model that observes agent ids, which are scaled by the slot count
    ids = bool(info and info["sim"].get("agent_id_obs"))
    # or for sampled actions, whose noise would depend on the slot count
    slots = max(sizes) if len(sizes) > 1 and not ids and args.actions != "sample" else None
    results = []
    for A in sizes:
        if args.ckpt:
            r, ep = evaluate_checkpoint(args.ckpt, A, args.episodes, args.seed, args.device, args.compile,
                                        progress=not args.json, slots=slots,
                                        actions=args.actions, command=args.command, **conditions)
        else:
            sim = evaluation_config(SimConfig(), A, args.seed, **conditions)
            policy = reference_policy(args.policy, sim, args.seed, compile=args.compile)
            ep = run_episodes(policy, sim.replace(num_ants=slots or A), args.episodes, args.device, args.compile,
                              progress=not args.json, active=A if slots else None)
            r = {"ants": A, "model": args.policy, "pooling": None, "seed": args.seed, **summarize(ep, sim.max_steps)}
        results.append(r)
        if args.out:
            path = args.out
            if len(sizes) > 1:
                stem, dot, suffix = args.out.rpartition(".")
                path = f"{stem}_ants{A}.{suffix}" if dot else f"{args.out}_ants{A}"
            write_rows(path, ep.to_rows())
        if not args.json:
            who = r["model"] + (f" ({r['pooling']})" if r["pooling"] else "") + (f", {args.actions} actions" if args.actions != "mean" else "") + (f", {args.command} command" if args.command != "own" else "")
            print(f"{who}, {A} ants, seed {args.seed}: success {r['success_rate']:.3f} "
                  f"({r['completed']} / {r['episodes']}), avg. time left {r['avg_time_left']:.4f}, "
                  f"final distance {r['mean_final_distance']:.2f}, progress {r['mean_progress']:.3f}; by barriers: "
                  + ", ".join(f"{b}: {v['success_rate']:.3f} ({v['episodes']})" for b, v in r["by_barriers"].items())
                  + "; start line " + ", ".join(f"{k}: {v['success_rate']:.3f} ({v['episodes']})"
                                                for k, v in r["by_start_line"].items()))
    out = results[0] if len(results) == 1 else {"by_ants": results}
    if args.json:
        print(json.dumps(out))
    return out


def run_replay(args: Replay) -> None:
    from eval.protocol import evaluation_config
    from eval.policies import actor_policy, reference_policy
    from eval.replay import record_replay
    from ppo.checkpoint import load_policy

    if args.episodes < 1 or args.frames < 1 or (args.max_steps is not None and args.max_steps < 1):
        raise ConfigError(f"--episodes ({args.episodes}), --frames ({args.frames}) and --max-steps "
                          f"({args.max_steps}) must be >= 1.")
    if args.seed < 0 or args.world < 0:
        raise ConfigError(f"--seed ({args.seed}) and --world ({args.world}) must be >= 0.")
    actor = None
    if args.ckpt:
        actor, model, trained = load_policy(args.ckpt, args.ants, args.device)
        cfg = evaluation_config(trained, args.ants or trained.num_ants, args.seed)
        policy, who = actor_policy(actor), f"{model.model} ({model.pooling}) from {args.ckpt}"
    else:
        cfg = evaluation_config(args.sim, args.ants or args.sim.num_ants, args.seed)
        policy = reference_policy(args.policy, cfg, args.seed)
        who = f"the {args.policy} policy"
    r = record_replay(cfg, policy, args.out, args.episodes, args.world, args.rays, actor, args.max_steps,
                      args.device, args.strip, args.frames)
    outcome = ", ".join(f"episode {e['episode']}: {'success' if e['success'] else 'time-out'} in {e['steps']} steps"
                        for e in r.episodes) or "no episode ended"
    print(f"{who}, {cfg.num_ants} ants, seed {args.seed}, world {args.world}: {r.steps} steps ({outcome}).")
    print(f"wrote {r.path} (open it with: rerun {r.path})" + (f" and {args.strip}" if args.strip else ""))


def run_table(args: Table) -> dict:
    from eval.protocol import evaluate_checkpoint
    from eval.table import build_ablation, build_table, to_markdown, write_table

    if args.episodes < 1 or args.seed < 0:
        raise ConfigError(f"--episodes ({args.episodes}) must be >= 1 and --seed ({args.seed}) >= 0.")

    def evaluate(ckpt: str, ants: int) -> dict:
        return evaluate_checkpoint(ckpt, ants, args.episodes, args.seed, args.device, args.compile)[0]

    out = args.out or ("results/ablation" if args.kind == "pooling" else "results/table2")
    previous, old = None, Path(out).with_suffix(".json")
    if args.reuse and old.is_file():
        try:
            previous = json.loads(old.read_text())
        except json.JSONDecodeError:
            print(f"{old} is not valid JSON; evaluating every row again.", file=sys.stderr)
    build = build_ablation if args.kind == "pooling" else build_table
    table = build(args.runs, args.episodes, args.seed, evaluate, previous)
    kept = [r["key"] for r in table["rows"] if r["reused"]]
    if kept:
        print(f"kept from {old} (same checkpoint, episodes and seed): {', '.join(kept)}")
    md, js = write_table(table, out)
    print(to_markdown(table), end="")
    print(f"wrote {md} and {js}")
    return table


def run_runs(args: Runs) -> list[dict]:
    from eval.runs import runs_markdown, summarize_run, windowed_success, windows_markdown

    if args.last < 1:
        raise ConfigError(f"--last ({args.last}) must be >= 1.")
    if args.window is not None and args.window < 1:
        raise ConfigError(f"--window ({args.window}) must be >= 1 iteration.")
    try:
        summaries = [summarize_run(p, args.last) for p in args.inputs]
        names = [s["run"] for s in summaries]
        names = names if len(set(names)) == len(names) else list(args.inputs)  # logs/X beside results/runs/X
        windows = {n: windowed_success(p, args.window) for n, p in zip(names, args.inputs)} if args.window else None
    except (FileNotFoundError, KeyError, ValueError, json.JSONDecodeError) as e:
        raise ConfigError(f"--inputs cannot be read as training runs: {type(e).__name__}: {e}") from None
    md = runs_markdown(summaries)
    if windows is not None:
        md += f"\nTraining success per {args.window:,} iterations:\n\n" + windows_markdown(windows, args.window)
        for s, n in zip(summaries, windows):
            s["windows"] = windows[n]
    print(md, end="")
    if args.out:
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(md)
        out.with_suffix(".json").write_text(json.dumps(summaries, indent=2) + "\n")
        print(f"wrote {out} and {out.with_suffix('.json')}")
    return summaries


def run_plot(args: Plot) -> None:
    from eval import plots

    out = args.out or f"results/plots/{args.kind}.png"
    if args.labels and len(args.labels) != len(args.inputs):
        raise ConfigError(f"--labels has {len(args.labels)} names for {len(args.inputs)} inputs; give one per input.")
    try:
        if args.kind == "curves":
            if args.smooth < 1:
                raise ConfigError(f"--smooth ({args.smooth}) must be >= 1.")
            path = plots.plot_training_curves(args.inputs, out, args.labels or None, args.smooth)
        elif args.kind == "team-size":
            labels = args.labels or [Path(p).stem.removeprefix("team_size_") for p in args.inputs]
            path = plots.plot_team_size({lab: plots.read_team_size(p) for lab, p in zip(labels, args.inputs)}, out,
                                        args.trained_ants or None)
        else:
            if len(args.inputs) != 1:
                raise ConfigError(f"--kind table takes one input (the table JSON); got {len(args.inputs)}.")
            path = plots.plot_table(json.loads(Path(args.inputs[0]).read_text()), out)
    except (FileNotFoundError, KeyError, json.JSONDecodeError) as e:
        raise ConfigError(f"--inputs cannot be read as {args.kind} data: {type(e).__name__}: {e}") from None
    print(f"wrote {path}")


def run_render(args: Render) -> None:
    from sim.render import save_world_png
    from sim.world import Sim

    cfg = _sim_config(args.sim, args.ants, args.seed)
    sim = Sim(cfg, 1, world_offset=args.world)
    gen = torch.Generator().manual_seed(args.seed)
    for _ in range(args.steps):
        sim.step(torch.rand(1, cfg.num_ants, 3, generator=gen) * 2 - 1)
    save_world_png(cfg, sim.state, args.out, rays=args.rays,
                   title=f"seed {args.seed}, world {args.world}, step {args.steps}")
    print(f"wrote {args.out}")


def _rss_mib() -> float:
    """Resident memory of this process now, MiB (Linux; NaN elsewhere)."""
    try:
        with open("/proc/self/status") as f:
            return next(int(line.split()[1]) for line in f if line.startswith("VmRSS:")) / 1024
    except (OSError, StopIteration):
        return float("nan")


def run_bench(args: Bench) -> dict:
    from sim.world import Sim

    cfg = _sim_config(args.sim, args.ants)
    if args.worlds < 1 or args.steps < 1 or args.warmup < 0:
        raise ConfigError(f"--worlds ({args.worlds}) and --steps ({args.steps}) must be >= 1 and --warmup ({args.warmup}) >= 0.")
    device = torch.device(args.device)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError(f"--device {args.device} was asked for, but this machine has no CUDA device; use --device cpu.")
    if args.train:
        return _bench_train(args, cfg)
    B, A = args.worlds, cfg.num_ants
    t0 = time.perf_counter()
    sim = Sim(cfg, B, device=device, compile=args.compile, block_worlds=args.block_worlds)
    gen = torch.Generator(device=device).manual_seed(0)
    actions = [torch.rand(B, A, 3, device=device, generator=gen) * 2 - 1 for _ in range(8)]

    def sync():
        if device.type == "cuda":
            torch.cuda.synchronize(device)

    for i in range(max(args.warmup, 1)):
        sim.step(actions[i % 8])
    sync()
    warm_s = time.perf_counter() - t0
    t1 = time.perf_counter()
    for i in range(args.steps):
        sim.step(actions[i % 8])
    sync()
    dt = time.perf_counter() - t1
    result = {
        "worlds": B, "ants": A, "steps": args.steps, "device": str(device), "compile": args.compile,
        "block_worlds": args.block_worlds,
        "polygons": cfg.num_polygons, "lidar_rays": cfg.lidar_rays,
        "env_steps_per_s": B * args.steps / dt, "agent_steps_per_s": B * A * args.steps / dt,
        "ms_per_step": 1000 * dt / args.steps, "setup_and_warmup_s": warm_s,
        "threads": torch.get_num_threads(),
        "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,  # includes compiling
        "rss_mib": _rss_mib(),  # after the timed steps: what stepping B worlds holds
    }
    if args.json:
        print(json.dumps(result))
    else:
        print(f"{B} worlds x {A} ants, {cfg.num_cubes} cubes, {cfg.max_barriers} barrier slots, {args.device}, "
              f"compile={args.compile}: {result['ms_per_step']:.2f} ms/step, "
              f"{result['env_steps_per_s']:,.0f} env-steps/s, {result['agent_steps_per_s']:,.0f} ant-steps/s "
              f"(setup + warm-up {warm_s:.1f} s, memory {result['rss_mib']:,.0f} MiB)")
    return result


def _bench_train(args: Bench, cfg: SimConfig) -> dict:
    from ppo.bench import bench_train

    if args.iterations < 1:
        raise ConfigError(f"--iterations ({args.iterations}) must be >= 1.")
    r = bench_train(cfg, args.worlds, args.net, args.ppo, args.iterations, args.device, args.compile,
                    compile_networks=args.compile_networks)
    if args.json:
        print(json.dumps(r))
        return r
    sp = r["split_s"]
    print(f"{r['worlds']} worlds x {r['ants']} ants, {r['model']} ({r['pooling']}, width {r['width']}, "
          f"bf16={r['bf16']}, {r['parameters']:,} parameters), T={r['steps_per_env']}, "
          f"{r['epochs']} epochs x {r['minibatches']} minibatches")
    print(f"  sim alone {r['env_steps_per_s']:,.0f} env-steps/s; whole loop {r['train_env_steps_per_s']:,.0f} "
          f"env-steps/s ({r['iteration_s']:.2f} s per iteration)")
    print("  split: " + ", ".join(f"{k} {v:.2f} s ({v / r['iteration_s']:.0%})" for k, v in sp.items()))
    print(f"  networks: {r['model_flops_per_env_step'] / 1e6:.2f} MFLOP per env-step, "
          f"{r['model_gflops_per_s']:.1f} GFLOP/s against a {r['peak_gflops_per_s']:.1f} GFLOP/s matmul peak "
          f"({r['fraction_of_peak']:.0%}); non-network share {r['non_network_share']:.0%}")
    print(f"  their matmuls alone: {r['matmuls_alone_s']:.2f} s per iteration "
          f"({r['matmul_share_of_network']:.0%} of the networks' time), "
          f"{r['matmul_ceiling_gflops_per_s']:.1f} GFLOP/s: the most these shapes allow")
    return r


def run_train(args: TrainArgs) -> None:
    from ppo.train import train

    train(args)


COMMANDS = {"render": (Render, run_render), "bench": (Bench, run_bench), "train": (TrainArgs, run_train),
            "eval": (Eval, run_eval), "table": (Table, run_table), "plot": (Plot, run_plot), "runs": (Runs, run_runs),
            "replay": (Replay, run_replay)}


def main(argv: list[str] | None = None) -> int:
    try:
        args = tyro.extras.subcommand_cli_from_dict({k: v[0] for k, v in COMMANDS.items()}, args=argv,
                                                    description=__doc__)
        for cls, fn in COMMANDS.values():
            if isinstance(args, cls):
                fn(args)
        return 0
    except (ConfigError, CheckpointError, CommandError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
