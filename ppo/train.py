"""Training: rsl-rl's OnPolicyRunner and PPO on HiveEnv, with our models, checkpoints and metrics.

Run folder ``<logdir>/<run>/``: TensorBoard events, ``metrics.jsonl`` (one JSON object per
iteration, read by the plots), ``model_<it>.pt`` every save_interval iterations and at the
end, ``latest.pt`` (the newest of them), ``config.json`` and ``command.txt``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import signal
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Annotated

import torch
import tyro
from rsl_rl.runners import OnPolicyRunner

from nets.config import ModelConfig
from nets.distribution import MIN_STD
from ppo.checkpoint import FORMAT, CheckpointError, configs, load_checkpoint, save_atomic
from ppo.config import PPOConfig, runner_dict
from ppo.curriculum import Curriculum, CurriculumConfig
from ppo.ema import WeightEMA
from ppo.guide import GuideConfig, GuidedEnv
from sim.config import ConfigError, SimConfig
from sim.env import HiveEnv

TRAIN_SEED_LIMIT = 1_000_000
"""Training level seeds are below this; evaluation seeds lie above it (eval.protocol)."""
PROGRESS_KEYS = ("format", "iteration", "env_steps", "wall_s", "curriculum_stage")
"""What a checkpoint's infos say of the run's progress (HiveRunner.save writes them in this order), beside its
configuration; config.json leaves them out."""


@dataclass
class TrainArgs:
    """Train a model with PPO (rsl-rl) and write checkpoints, TensorBoard logs and metrics."""

    net: Annotated[ModelConfig, tyro.conf.OmitArgPrefixes] = field(default_factory=ModelConfig)
    """The model (flags --model, --pooling, --width, ...)."""
    ants: str = "5"
    """Ants per world: a number (5) or a range (3-8: each world draws its team size)."""
    worlds: int = 256
    """B, worlds stepped together."""
    iterations: int = 20
    """Total PPO iterations of the run (a resumed run continues up to this count)."""
    ema: float | None = None
    """Keep a running average of the actor's and critic's weights with this decay per iteration
    (0.996: a mean age of about 250 iterations; ppo.ema), saved in every checkpoint and exported
    by scripts/average_checkpoints.py --ema. A resumed run keeps its checkpoint's decay unless
    another is given (which starts a new average); it cannot be switched off. None: no average."""
    anneal_std: float | None = None
    """Lower the cap on the action std to this value during --anneal-window, log-linearly from
    the model's --max-std (which it needs), and hold it there: the protocol plays the greedy
    means, which a policy trained under wide noise does not act well by (README, "Greedy and
    sampled actions"). Progress through the run is the larger of iterations / --iterations and
    training time / --max-minutes. The cap never rises within a run, also when a resume raises
    those limits. Kept in the checkpoint for --resume; None: no annealing."""
    anneal_window: tuple[float, float] | None = None
    """Fractions of the run between which --anneal-std lowers the cap (default 0.5 0.8, or on
    --resume the checkpoint's)."""
    max_minutes: float | None = None
    """Stop, saving, once the run's training wall time (summed over resumes, the metrics'
    wall_s) reaches this many minutes, even before --iterations; None: no limit."""
    seed: int = 0
    """Seed of the networks, the action noise and the training levels (0 .. 999999)."""
    device: str = "cpu"
    """Torch device (under torchrun each rank takes cuda:LOCAL_RANK)."""
    run: str = "hive"
    """Run name: the folder under --logdir."""
    logdir: str = "logs"
    """Where run folders go."""
    resume: bool = False
    """Continue the run from its latest.pt (configs come from the checkpoint)."""
    init_from: str | None = None
    """Start a new run from this checkpoint's actor and critic weights (a fine-tuning run: its
    own configs, PPO and imitation settings, a fresh optimizer, counters from 0); the model
    flags must match the checkpoint's. Ignored with --resume (the run goes on from its own
    checkpoint). None: random weights."""
    resume_bf16: bool | None = None
    """With --resume: switch bf16 autocast on (True) or off (False) from here on, instead of
    the checkpoint's setting (None). A speed choice like --compile-networks: bf16 pays only
    on CPUs with AVX-512 BF16 or AMX and runs several times slower elsewhere. It changes the
    rounding of later updates, and the checkpoints record the new setting."""
    compile: bool = True
    """Compile the simulation step (about 2 min the first time on 2 cores, cached after)."""
    compile_networks: bool = False
    """Compile the actor and critic too (rsl-rl's torch_compile_mode; a speed choice, free to
    change on --resume)."""
    ppo: PPOConfig = field(default_factory=PPOConfig)
    """PPO settings."""
    curriculum: CurriculumConfig = field(default_factory=CurriculumConfig)
    """Level curriculum (off by default: --curriculum.start 1; see ppo.curriculum)."""
    guide: GuideConfig = field(default_factory=GuideConfig)
    """Imitation of a teacher after each PPO update (off by default: --guide.teacher none;
    see ppo.guide). A resumed run keeps its checkpoint's."""
    sim: SimConfig = field(default_factory=SimConfig)
    """World configuration (--ants sets its num_ants / min_active_ants)."""


def parse_ants(spec: str) -> tuple[int, int | None]:
    """'5' -> (5, None); '3-8' -> (8, 3): slots, and the smallest team size (None: all active)."""
    try:
        parts = [int(p) for p in str(spec).split("-")]
    except ValueError:
        parts = []
    if len(parts) == 1 and parts[0] >= 1:
        return parts[0], None
    if len(parts) == 2 and 1 <= parts[0] <= parts[1]:
        return parts[1], parts[0]
    raise ConfigError(f"--ants {spec!r} is invalid: give a team size (5) or a range lo-hi with 1 <= lo <= hi (3-8).")


def _rank() -> tuple[int, int, int]:
    """(world size, global rank, local rank) as torchrun sets them."""
    return int(os.getenv("WORLD_SIZE", "1")), int(os.getenv("RANK", "0")), int(os.getenv("LOCAL_RANK", "0"))


class _StopRequested(Exception):
    pass


def std_cap(progress: float, start: float, final: float, window: tuple[float, float]) -> float:
    """The action std's cap at ``progress`` (0..1) of a run annealing it from ``start`` to
    ``final``: start before window[0], final after window[1], log-linear in between."""
    a, b = window
    t = min(max((progress - a) / (b - a), 0.0), 1.0)
    return math.exp((1 - t) * math.log(start) + t * math.log(final))


class HiveRunner(OnPolicyRunner):
    """rsl-rl's runner, saving atomically with our configs inside, plus a metrics file."""

    def __init__(self, env: HiveEnv, info: dict, run_dir: Path | None, device: str,
                 env_steps: int = 0, wall_s: float = 0.0, compile_networks: bool = False,
                 max_wall_s: float | None = None, iterations: int | None = None):
        self.info = info
        self.env_steps, self.wall_s = env_steps, wall_s
        self.max_wall_s, self.iterations = max_wall_s, iterations
        model, ppo = ModelConfig(**info["model"]), PPOConfig(**info["ppo"])
        self.guide = guide_config(info)
        guided = (None if self.guide.teacher == "none"
                  else {"imitation_minibatches": self.guide.minibatches, "imitate": self.guide.imitate})
        super().__init__(env, runner_dict(model, ppo, info["run"], compile_networks, guided),
                         log_dir=str(run_dir) if run_dir else None, device=device)
        self.run_dir = run_dir
        self.stop_requested = self.out_of_time = False
        settle = -(-env.cfg.max_steps // ppo.steps_per_env)  # iterations the longest episode spans
        self.curriculum = Curriculum(CurriculumConfig(**info.get("curriculum", {})), info.get("curriculum_stage"), settle)
        if self.curriculum.stage < 1:
            env.sim.set_curriculum(**self.curriculum.knobs(env.cfg.arena_half))
            env.sim.reset()  # the first episodes too
        self._last_totals = env.totals.clone()
        self._last_time = time.perf_counter()
        self.ema: WeightEMA | None = None
        self.iteration_callbacks.append(HiveRunner._record)

    def start_ema(self, decay: float, state: dict | None) -> None:
        """Average the weights from here on (after any checkpoint is loaded), continuing
        ``state`` if it was kept with the same decay."""
        same = state is not None and state.get("decay") == decay
        self.ema = WeightEMA(decay, self.alg.save, state if same else None)

    def _anneal_std(self, it: int) -> float | None:
        """--anneal-std, after iteration ``it``: set the cap for the next rollout and its update,
        and clip the std parameter to it (so a checkpoint holds the std its next rollout acts
        by); returns the cap (the metrics' std_cap), or None when not annealing."""
        final = self.info.get("anneal_std")
        if final is None:
            return None
        cap = std_cap(self._progress(it), self.info["model"]["max_std"], final, tuple(self.info["anneal_window"]))
        cap = min(cap, self.info.get("std_cap", cap))  # never back up, e.g. after a resume with more time
        if _distributed():  # each rank has its own clock: all take the lowest cap, so their weights agree
            t = torch.tensor([cap], dtype=torch.float64, device=self.device)
            torch.distributed.all_reduce(t, op=torch.distributed.ReduceOp.MIN)
            cap = float(t.item())
        self.info["std_cap"] = cap
        if cap >= self.info["model"]["max_std"]:  # before the window: the model's own cap, untouched
            return cap
        dist = getattr(self.alg, "_raw_actor", self.alg.actor).distribution
        dist.max_log_std = math.log(cap)
        with torch.no_grad():
            dist.log_std.clamp_(max=dist.max_log_std)
        return cap

    def _progress(self, it: int) -> float:
        """How far the run is after iteration ``it`` (0..1): the larger of its iterations and
        its time against their limits."""
        progress = (it + 1) / self.iterations if self.iterations else 0.0
        if self.max_wall_s:
            progress = max(progress, self.wall_s / self.max_wall_s)
        return min(progress, 1.0)

    def _guide_rate(self, it: int) -> float | None:
        """--guide, after iteration ``it``: set the imitation's step size for the next update
        and return it (the metrics' imitation_rate), or None when not guided."""
        if self.guide.teacher == "none":
            return None
        rate = self.guide.rate_at(self._progress(it))
        if _distributed():  # each rank has its own clock: all take the lowest, so their weights agree
            t = torch.tensor([rate], dtype=torch.float64, device=self.device)
            torch.distributed.all_reduce(t, op=torch.distributed.ReduceOp.MIN)
            rate = float(t.item())
        self.alg.imitation_rate = rate
        return rate

    def _command_alive(self) -> float | None:
        return command_alive(getattr(self.alg, "_raw_actor", self.alg.actor))

    def _command_units_alive(self) -> float | None:
        return command_units_alive(getattr(self.alg, "_raw_actor", self.alg.actor))

    def _command_spread(self) -> float | None:
        return command_spread(getattr(self.alg, "_raw_actor", self.alg.actor))

    def save(self, path: str, infos: dict | None = None) -> None:
        saved = self.alg.save()
        saved["iter"] = self.current_learning_iteration
        progress = (FORMAT, self.current_learning_iteration, self.env_steps, self.wall_s, self.curriculum.stage)
        saved["infos"] = {"hive": {**self.info, **dict(zip(PROGRESS_KEYS, progress, strict=True))}}
        if self.ema is not None:
            saved["ema"] = self.ema.state_dict()
        save_atomic(saved, path)
        latest = Path(path).with_name("latest.pt")
        if Path(path) != latest:
            tmp = latest.with_name(".latest.pt.link")
            tmp.unlink(missing_ok=True)
            os.link(path, tmp)
            os.replace(tmp, latest)

    def _record(self, it: int, loss_dict: dict, stats_dict: dict) -> None:
        """After each update: append one metrics row; stop here if Ctrl-C asked to."""
        now = time.perf_counter()
        totals = self.env.totals.clone()
        delta = totals - self._last_totals
        if _distributed():  # every rank counts all ranks' worlds, so their curricula move together
            torch.distributed.all_reduce(delta, op=torch.distributed.ReduceOp.SUM)
        d = dict(zip(HiveEnv.TOTALS, delta.tolist()))
        dt = now - self._last_time
        self._last_totals, self._last_time = totals, now
        self.env_steps += int(d["env_steps"])
        self.wall_s += dt
        cap = self._anneal_std(it)
        imitation_rate = self._guide_rate(it)
        if self.ema is not None:
            self.ema.update()
        stage = self.curriculum.stage
        if self.curriculum.update(d["episodes"], d["successes"]):
            knobs = self.curriculum.knobs(self.env.cfg.arena_half)
            self.env.sim.set_curriculum(**knobs)
            if self.run_dir is not None:
                radius = knobs["ant_spawn_radius"]
                print(f"curriculum: stage {stage:g} -> {self.curriculum.stage:g} after {self.env_steps:,} env-steps "
                      f"(goal distance scale {knobs['goal_distance_scale']:g}, ant spawn radius "
                      f"{'anywhere' if radius is None else f'{radius:.1f}'})", flush=True)
        if self.run_dir is not None:  # None on every rank but 0
            episodes = d["episodes"]
            row = {
                "iteration": it, "env_steps": self.env_steps, "wall_s": round(self.wall_s, 3),
                "reward_per_step": d["reward"] / max(d["env_steps"], 1),
                "episodes": int(episodes),
                "success_rate": d["successes"] / episodes if episodes else None,
                "episode_length": d["episode_steps"] / episodes if episodes else None,
                "env_steps_per_s": d["env_steps"] / dt,
                "curriculum_stage": stage,
                **{f"loss_{k}": v for k, v in loss_dict.items()},
                "learning_rate": stats_dict.get("Optimizer/learning_rate"),
                "policy_std": stats_dict.get("Model/mean_policy_std"),
                **({"std_cap": cap} if cap is not None else {}),
                **({"imitation_rate": imitation_rate} if imitation_rate is not None else {}),
                **({"command_alive": alive} if (alive := self._command_alive()) is not None else {}),
                **({"command_units_alive": units} if (units := self._command_units_alive()) is not None else {}),
                **({"command_spread": spread} if (spread := self._command_spread()) is not None else {}),
            }
            with open(self.run_dir / "metrics.jsonl", "a") as f:
                f.write(json.dumps(row) + "\n")
        over = self.max_wall_s is not None and self.wall_s >= self.max_wall_s
        if _distributed():  # a Ctrl-C or a budget on any rank stops every rank after this iteration
            flags = torch.tensor([float(self.stop_requested), float(over)], device=self.device)
            torch.distributed.all_reduce(flags, op=torch.distributed.ReduceOp.MAX)
            self.stop_requested, over = (bool(x) for x in flags.tolist())
        if over:
            if self.run_dir is not None:
                print(f"time budget reached: {self.wall_s / 60:.1f} min of training after iteration {it}.",
                      flush=True)
            self.stop_requested = self.out_of_time = True
        if self.stop_requested:
            raise _StopRequested


def command_alive(actor) -> float | None:
    """The fraction of the actor's last rollout command that is not exactly zero (HIVE models;
    None for the MLP): 0 means the command is dead, ReLU'd to zero for every input, and the
    encoder, pooling and refine get no gradient (README, "The dead command"). A plain command
    (a bare last Linear) is never 0 and can still be constant: see command_units_alive."""
    cmd = getattr(actor, "last_command", None)
    return None if cmd is None else float((cmd != 0).float().mean())


def command_units_alive(actor) -> float | None:
    """The fraction of the units of refine's last activation that are above zero in at least one
    world of the actor's last rollout (HIVE models; None for the MLP). With ReLU, where it is 0
    the command is the same for every input, zero or a plain layer's bias, and no gradient passes
    refine back to the pooling and the encoder (RESULTS.md, "The constant command"); a leaky
    refine (`command_negative_slope`) still passes that share of what is below zero, so
    command_spread is the measure there."""
    act = getattr(actor, "last_command_act", None)
    return None if act is None else float((act > 0).flatten(0, -2).any(0).float().mean())


def command_spread(actor) -> float | None:
    """How much the command moves the ants' heads from world to world, against how much their own
    observations do, in the actor's last rollout step: the std over worlds (and ants) of each unit
    of head_cmd(command), averaged over the units, over the same for head_obs(obs) (HIVE actors;
    None for the MLP). 0 where the command is the same in every world, dead, constant or shut by
    the hive mind's output gate, so that the team does not communicate (RESULTS.md, "A leaky command")."""
    cmd, own = getattr(actor, "last_command_part", None), getattr(actor, "last_obs_part", None)
    if cmd is None or own is None:
        return None

    def spread(t: torch.Tensor) -> torch.Tensor:
        return t.float().flatten(0, -2).std(0).mean()

    return float(spread(cmd) / spread(own).clamp_min(1e-12))


def grown_inputs(base: dict, base_sim: SimConfig, sim: SimConfig) -> dict:
    """`base` (a checkpoint) for a run that observes `sim`: where that adds the barrier memory
    (`SimConfig.barrier_memory`, whose numbers come last in each ant's row) to a base trained
    without it, every weight that reads the observation gets zero columns for the new numbers,
    so the run starts acting and valuing exactly as the base did. Otherwise `base` as it is,
    its observation size checked."""
    old, new = base_sim.obs_dim, sim.obs_dim
    if old == new:
        return base
    adds_memory = sim.barrier_memory and not base_sim.barrier_memory
    if not (adds_memory and old == sim.replace(barrier_memory=False).obs_dim):
        raise ConfigError(f"--init-from's checkpoint observes {old} numbers per ant and this run {new}; they may differ "
                          "only by --sim.barrier-memory, added to a base trained without it.")
    grown = dict(base)
    for key in ("actor_state_dict", "critic_state_dict"):
        weights = dict(base[key])
        for name, w in weights.items():
            if w.dim() == 2 and w.shape[1] == old:
                weights[name] = torch.cat([w, w.new_zeros(w.shape[0], new - old)], dim=1)
        grown[key] = weights
    return grown


def guide_config(info: dict) -> GuideConfig:
    """A run's imitation settings (none for runs from before guided training)."""
    g = dict(info.get("guide") or {})
    if "window" in g:
        g["window"] = tuple(g["window"])
    return GuideConfig(**g)


def _distributed() -> bool:
    return torch.distributed.is_available() and torch.distributed.is_initialized()


def _prune_metrics(path: Path, last_iteration: int) -> None:
    """Drop metric rows past the checkpoint being resumed (written after it, then lost), and
    any line a kill left half-written; the file is replaced atomically."""
    if not path.is_file():
        return
    keep = []
    for line in path.read_text().splitlines():
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(row, dict) and row.get("iteration", math.inf) <= last_iteration:
            keep.append(line)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text("".join(r + "\n" for r in keep))
    os.replace(tmp, path)


def train(args: TrainArgs) -> Path:
    """Run (or continue) one training run; return its folder."""
    world_size, rank, local_rank = _rank()
    device = f"cuda:{local_rank}" if world_size > 1 else args.device
    if torch.device(device).type == "cuda" and not torch.cuda.is_available():
        raise ConfigError(f"--device {device} was asked for, but this machine has no CUDA device; use --device cpu.")
    if args.worlds < 1 or args.iterations < 1:
        raise ConfigError(f"--worlds ({args.worlds}) and --iterations ({args.iterations}) must be >= 1.")
    if args.max_minutes is not None and not args.max_minutes > 0:
        raise ConfigError(f"--max-minutes {args.max_minutes} is invalid: give a positive number of minutes, "
                          f"or leave it out for no time limit.")
    if args.ema is not None and not 0 < args.ema < 1:
        raise ConfigError(f"--ema {args.ema} is invalid: give a decay between 0 and 1 (0.996: a mean age of about "
                          f"250 iterations), or leave it out for no running average.")
    if not 0 <= args.seed < TRAIN_SEED_LIMIT:
        raise ConfigError(f"--seed {args.seed} is invalid: training seeds are 0 .. {TRAIN_SEED_LIMIT - 1} "
                          f"(higher ones are kept for evaluation).")
    if not args.run or "/" in args.run or args.run.startswith("."):
        raise ConfigError(f"--run {args.run!r} is invalid: give a plain folder name.")
    run_dir = Path(args.logdir) / args.run
    latest = run_dir / "latest.pt"

    ckpt = None
    if args.resume:
        if not latest.is_file():
            raise CheckpointError(f"--resume: run {args.run!r} has no checkpoint at {latest}; start it without --resume.")
        ckpt = load_checkpoint(latest)
        info = dict(ckpt["infos"]["hive"])
        configs(ckpt)  # validates what was stored
        if args.resume_bf16 is not None:
            info["model"] = {**info["model"], "bf16": args.resume_bf16}
    else:
        if args.resume_bf16 is not None:
            raise ConfigError(f"--resume-bf16 {args.resume_bf16} needs --resume: a new run takes --bf16 or --no-bf16.")
        if latest.exists():
            raise ConfigError(f"run {args.run!r} already has a checkpoint ({latest}); pass --resume to continue it "
                              f"or choose another --run.")
        num_ants, min_active = parse_ants(args.ants)
        sim = args.sim.replace(num_ants=num_ants, min_active_ants=min_active, seed=args.seed)
        info = {"run": args.run, "model": args.net.to_dict(), "ppo": args.ppo.to_dict(), "sim": asdict(sim),
                "curriculum": args.curriculum.to_dict(), "num_ants": num_ants, "ants": args.ants,
                "worlds": args.worlds, "seed": args.seed}
        if args.init_from is not None:
            base = load_checkpoint(args.init_from)
            base_model = configs(base)[0]
            held, asked = dataclasses.replace(base_model, bf16=args.net.bf16).to_dict(), args.net.to_dict()
            differ = [f"{k} {held[k]!r} there, {asked[k]!r} here" for k in held if held[k] != asked[k]]
            if differ:
                raise ConfigError(f"--init-from {args.init_from} holds another model ({'; '.join(differ)}): give "
                                  f"the checkpoint's model flags.")
            info["init_from"] = {"path": str(args.init_from), "iteration": base["iter"],
                                 "env_steps": base["infos"]["hive"]["env_steps"]}
        if args.guide.teacher != "none":
            if args.net.model == "hive-lstm":
                raise ConfigError("--guide.teacher imitates with a non-recurrent actor; --model hive-lstm "
                                  "has hidden states the imitation pass does not replay: use --model hive or mlp.")
            info["guide"] = args.guide.to_dict()
    if args.ema is not None:
        info["ema_decay"] = args.ema
    if args.anneal_window is not None and args.anneal_std is None and info.get("anneal_std") is None:
        raise ConfigError("--anneal-window sets when --anneal-std lowers the std's cap; give --anneal-std with it.")
    if args.anneal_std is not None or args.anneal_window is not None:
        final = args.anneal_std if args.anneal_std is not None else info["anneal_std"]
        a, b = args.anneal_window or info.get("anneal_window") or (0.5, 0.8)
        max_std = info["model"].get("max_std")
        if max_std is None or not MIN_STD <= final <= max_std:
            raise ConfigError(f"--anneal-std {final} is invalid: it lowers the cap set by --max-std "
                              f"(here {max_std}), so it needs --max-std and a value in [{MIN_STD:g}, --max-std].")
        if not 0 <= a < b <= 1:
            raise ConfigError(f"--anneal-window {a:g} {b:g} is invalid: give two fractions of the run, "
                              f"0 <= start < end <= 1.")
        info["anneal_std"], info["anneal_window"] = final, [a, b]
    if info.get("anneal_std") is not None and args.compile_networks:
        raise ConfigError("--anneal-std changes the std's cap, a constant of the compiled actor, so it cannot "
                          "run with --compile-networks; leave that flag out.")

    _, _, sim = configs({"infos": {"hive": info}})
    start = grown_inputs(base, configs(base)[2], sim) if ckpt is None and args.init_from is not None else None
    done_iterations = 0 if ckpt is None else ckpt["iter"] + 1
    remaining = args.iterations - done_iterations
    if remaining <= 0:
        print(f"run {args.run!r} already has {done_iterations} iterations (asked for {args.iterations}); "
              f"nothing to do. Raise --iterations to train further.")
        return run_dir
    max_wall_s = None if args.max_minutes is None else 60.0 * args.max_minutes
    if ckpt is not None and max_wall_s is not None and info["wall_s"] >= max_wall_s:
        print(f"run {args.run!r} has already trained {info['wall_s'] / 60:.1f} min (--max-minutes "
              f"{args.max_minutes:g}); nothing to do. Raise --max-minutes to train further.")
        return run_dir

    torch.manual_seed(info["seed"] * 1000 + rank + 7919 * done_iterations)
    B = info["worlds"]
    # fresh levels after a resume and on every rank: world ids never repeat within a run
    guide = guide_config(info)
    env_kwargs = dict(device=device, compile=args.compile, world_offset=(done_iterations * world_size + rank) * B)
    env = (HiveEnv(sim, B, **env_kwargs) if guide.teacher == "none"
           else GuidedEnv(sim, B, **env_kwargs, only_detours=guide.only_detours, teacher=guide.teacher))
    is_main = rank == 0
    if is_main:
        run_dir.mkdir(parents=True, exist_ok=True)
        config = {k: v for k, v in info.items() if k not in PROGRESS_KEYS}  # a resumed checkpoint's progress is not config
        (run_dir / "config.json").write_text(json.dumps({**config, "iterations": args.iterations}, indent=2) + "\n")
        if ckpt is None:  # a fresh run: rows a killed attempt wrote before its first checkpoint go
            _prune_metrics(run_dir / "metrics.jsonl", -1)
        with open(run_dir / "command.txt", "a" if ckpt is not None else "w") as f:
            f.write(" ".join(["python", *sys.argv]) + "\n")
    runner = HiveRunner(env, info, run_dir if is_main else None, device,
                        env_steps=0 if ckpt is None else info["env_steps"],
                        wall_s=0.0 if ckpt is None else info["wall_s"], compile_networks=args.compile_networks,
                        max_wall_s=max_wall_s, iterations=args.iterations)
    if ckpt is None and args.init_from is not None:
        runner.alg.load(start, {"actor": True, "critic": True}, strict=True)
        print(f"run {args.run!r} starts from the weights of {args.init_from} (iteration {base['iter']}, "
              f"{info['init_from']['env_steps']:,} env-steps)")
    if ckpt is not None:
        runner.alg.load(ckpt, None, strict=True)
        runner.current_learning_iteration = ckpt["iter"]
        if is_main:
            _prune_metrics(run_dir / "metrics.jsonl", ckpt["iter"])
        print(f"resuming run {args.run!r} after iteration {ckpt['iter']} ({info['env_steps']:,} env-steps so far)")
    runner._anneal_std(done_iterations - 1)  # a resumed run's rollouts and updates keep its cap
    runner._guide_rate(done_iterations - 1)
    if info.get("ema_decay") is not None:
        state = None if ckpt is None else ckpt.get("ema")
        if is_main and state is not None and state.get("decay") != info["ema_decay"]:
            print(f"--ema {info['ema_decay']:g}: the checkpoint's average (decay {state['decay']:g}) is dropped; "
                  f"a new one starts from the weights after the next iteration.")
        runner.start_ema(info["ema_decay"], state)

    def on_sigint(signum, frame):
        runner.stop_requested = True
        signal.signal(signal.SIGINT, signal.default_int_handler)
        print("\nCtrl-C: finishing this iteration, then saving (press again to stop without saving).", flush=True)

    previous = signal.signal(signal.SIGINT, on_sigint)
    try:
        runner.learn(remaining, init_at_random_ep_len=ckpt is None)
    except _StopRequested:
        path = run_dir / f"model_{runner.current_learning_iteration}.pt"
        if is_main:
            runner.save(str(path))
            if runner.current_learning_iteration + 1 >= args.iterations:
                print(f"finished after iteration {runner.current_learning_iteration}, the last; saved {path}.")
            else:
                how = "a higher --max-minutes" if runner.out_of_time else "the same command"
                print(f"stopped after iteration {runner.current_learning_iteration}; saved {path}. "
                      f"Continue with {how} and --resume.")
    finally:
        signal.signal(signal.SIGINT, previous)
    if is_main:
        print(f"run {args.run!r}: {runner.env_steps:,} env-steps in {runner.wall_s:.0f} s; checkpoint {latest}, "
              f"metrics {run_dir / 'metrics.jsonl'}, TensorBoard logs in {run_dir}")
    return run_dir
