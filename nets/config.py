"""The model's typed config, and its translation into rsl-rl's actor / critic dicts."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Literal

from nets.pooling import POOLINGS
from sim.config import require

MODELS = ("hive", "hive-lstm", "mlp")
ACTION_DISTS = ("gaussian", "discrete")


@dataclass(frozen=True)
class ModelConfig:
    """Which network, and its sizes. Defaults are the paper's (`../shared/REFERENCE.md`, "Networks")."""

    model: Literal["hive", "hive-lstm", "mlp"] = "hive"
    """hive: non-recurrent HIVE; hive-lstm: with an LSTM hive mind; mlp: the joint-state baseline."""
    pooling: Literal["attention", "mean", "max", "none"] = "attention"
    """How the ants' messages become one command (HIVE models only; 'none' = no communication)."""
    width: int = 128
    """W, message and command width of the HIVE models."""
    heads: int = 8
    """Attention heads (W must be a multiple)."""
    mlp_width_per_ant: int = 128
    """Joint MLP baseline: hidden width per ant (its width is A times this)."""
    mlp_layers: int = 3
    """Joint MLP baseline: hidden layers."""
    action_dist: Literal["gaussian", "discrete"] = "gaussian"
    """gaussian: continuous (forward, strafe, turn), one std per dimension shared by the ants;
    discrete: the original's buckets, 4 move amounts x 8 move angles and 5 turns per ant
    (`nets.distribution.AntCategorical`; no std, so no init_std or max_std)."""
    init_std: float = 1.0
    """Initial action std, one per action dimension shared by all ants."""
    max_std: float | None = None
    """Cap on the action std (None: none). Actions are clipped to [-1, 1], so above ~1 a larger
    std only makes them bang-bang; the entropy bonus grew it from 1 to 30 in our first hive run."""
    obs_normalization: bool = False
    """Normalise per-ant features with running statistics (ours are already scaled to about [-1, 1])."""
    bf16: bool = False
    """Run the networks under bfloat16 autocast (CPUs with AVX-512 BF16 run about 2x faster)."""
    plain_command: bool = False
    """HIVE models: end the command's MLP (refine) with a bare Linear layer, not LayerNorm +
    ReLU. Ours, off by default so that earlier checkpoints rebuild as trained: with the ReLU
    the actor's command died (exactly zero for every input, so no gradient reaches the
    encoder, pooling or refine again) in most of our runs (README, "The dead command")."""
    command_negative_slope: float = 0.0
    """HIVE models: refine's activations are LeakyReLU with this slope below zero instead of
    ReLU (0: ReLU, the original's), in the actor and the critic. Ours: with ReLU, refine's hidden
    layer died too in 14 of our 16 --plain-command runs with pooling (all its units 0 for every
    input, so the command was a constant, its bias); a leak keeps a gradient below zero, which
    Adam, scale-free, still follows (RESULTS.md, "The constant command")."""

    def __post_init__(self) -> None:
        def need(ok: bool, name: str, rule: str) -> None:
            require(self, ok, name, rule)
        need(self.model in MODELS, "model", f"choose one of {', '.join(MODELS)}")
        need(self.pooling in POOLINGS, "pooling", f"choose one of {', '.join(POOLINGS)}")
        need(not (self.model == "hive-lstm" and self.pooling == "none"), "pooling",
             "the recurrent model needs a team command, so 'none' is for the non-recurrent model")
        need(self.width >= 1 and self.heads >= 1 and self.width % self.heads == 0, "width",
             f"it must be a positive multiple of heads ({self.heads})")
        need(self.mlp_width_per_ant >= 1 and self.mlp_layers >= 1, "mlp_width_per_ant",
             "mlp_width_per_ant and mlp_layers must be >= 1")
        need(self.init_std > 1e-3, "init_std", "it must be > 1e-3")
        need(self.max_std is None or self.max_std >= self.init_std, "max_std", "it must be None or >= init_std")
        need(0.0 <= self.command_negative_slope < 1.0, "command_negative_slope",
             "it must be in [0, 1): 0 for ReLU, a small slope such as 0.01 for LeakyReLU")
        need(self.action_dist in ACTION_DISTS, "action_dist", f"choose {' or '.join(ACTION_DISTS)}")
        need(self.action_dist == "gaussian" or self.max_std is None, "max_std",
             "it caps the Gaussian's std, and discrete actions have none, so leave it None with action_dist='discrete'")

    def actor_critic(self) -> tuple[dict, dict]:
        """Fresh rsl-rl ``actor`` and ``critic`` dicts (rsl-rl mutates what it is given)."""
        common = {"obs_normalization": self.obs_normalization, "bf16": self.bf16}
        if self.model == "mlp":
            net = {"class_name": "nets.mlp:JointMLP", "width_per_ant": self.mlp_width_per_ant,
                   "layers": self.mlp_layers, **common}
        else:
            net = {"class_name": "nets.hive:HiveModel", "width": self.width, "heads": self.heads,
                   "pooling": self.pooling, "recurrent": self.model == "hive-lstm",
                   "plain_command": self.plain_command, "command_negative_slope": self.command_negative_slope,
                   **common}
        if self.action_dist == "discrete":
            dist = {"class_name": "nets.distribution:AntCategorical"}
        else:
            dist = {"class_name": "nets.distribution:AntGaussian", "init_std": self.init_std, "max_std": self.max_std}
        return {**net, "distribution_cfg": dist}, dict(net)

    def to_dict(self) -> dict:
        return asdict(self)
