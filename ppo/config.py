"""Typed PPO settings, converted to rsl-rl's runner dict at this boundary only."""

from __future__ import annotations

from dataclasses import asdict, dataclass

from nets.config import ModelConfig
from sim.config import require


@dataclass(frozen=True)
class PPOConfig:
    """rsl-rl PPO and rollout settings. Defaults are rsl-rl's usual ones, not the original's
    very conservative ones (lr 1e-4, 1 minibatch, 2 epochs, gamma 0.998; `../shared/REFERENCE.md`):
    with a CPU's budget, sample efficiency matters more than stability at 1.6e9 steps."""

    steps_per_env: int = 32
    """Rollout length T per iteration (original: 40)."""
    epochs: int = 4
    """Passes over each rollout (original: 2)."""
    minibatches: int = 4
    """Minibatches per epoch (original: 1)."""
    learning_rate: float = 1e-3
    """Adam step size (original: 1e-4); adapted to the KL when schedule is adaptive."""
    schedule: str = "adaptive"
    """'adaptive' (rsl-rl: scale lr to keep the KL near desired_kl) or 'fixed'."""
    desired_kl: float = 0.01
    """KL target of the adaptive schedule."""
    gamma: float = 0.99
    """Discount (original: 0.998)."""
    lam: float = 0.95
    """GAE lambda (original: 0.95)."""
    clip: float = 0.2
    """PPO ratio clip (original: 0.2)."""
    value_loss_coef: float = 1.0
    """Weight of the value loss (original: 0.5)."""
    entropy_coef: float = 0.005
    """Weight of the entropy bonus (original: 0.01)."""
    max_grad_norm: float = 1.0
    """Gradient clip (original: 0.5)."""
    save_interval: int = 25
    """Iterations between checkpoints."""

    def __post_init__(self) -> None:
        def need(ok: bool, name: str, rule: str) -> None:
            require(self, ok, name, rule)
        need(self.steps_per_env >= 1, "steps_per_env", "it must be >= 1")
        need(self.epochs >= 1, "epochs", "it must be >= 1")
        need(self.minibatches >= 1, "minibatches", "it must be >= 1")
        need(self.learning_rate > 0, "learning_rate", "it must be > 0")
        need(self.schedule in ("adaptive", "fixed"), "schedule", "choose 'adaptive' or 'fixed'")
        need(self.desired_kl > 0, "desired_kl", "it must be > 0")
        need(0 < self.gamma <= 1 and 0 <= self.lam <= 1, "gamma", "gamma must be in (0, 1] and lam in [0, 1]")
        need(self.clip > 0, "clip", "it must be > 0")
        need(self.value_loss_coef >= 0 and self.entropy_coef >= 0, "entropy_coef",
             "value_loss_coef and entropy_coef must be >= 0")
        need(self.max_grad_norm > 0, "max_grad_norm", "it must be > 0")
        need(self.save_interval >= 1, "save_interval", "it must be >= 1")

    def to_dict(self) -> dict:
        return asdict(self)


def runner_dict(model: ModelConfig, ppo: PPOConfig, run_name: str, compile_networks: bool = False,
                imitation: dict | None = None) -> dict:
    """A fresh rsl-rl OnPolicyRunner config (rsl-rl mutates the dict it is given).

    Args:
        compile_networks: torch.compile the actor and critic (rsl-rl's torch_compile_mode
            'default'); a speed choice, not a hyperparameter, so it is not stored in checkpoints.
        imitation: None for rsl-rl's PPO; else `ppo.guide.GuidedPPO` (PPO plus an imitation
            step) with these arguments (imitation_minibatches, imitate).
    """
    actor, critic = model.actor_critic()
    guided = {} if imitation is None else {"class_name": "ppo.guide:GuidedPPO", **imitation}
    return {
        "num_steps_per_env": ppo.steps_per_env,
        "save_interval": ppo.save_interval,
        "run_name": run_name,
        "logger": "tensorboard",
        "check_for_nan": True,
        "torch_compile_mode": "default" if compile_networks else None,
        "obs_groups": {"actor": ["ants", "mask"], "critic": ["ants", "mask"]},
        "actor": actor,
        "critic": critic,
        "algorithm": {
            "class_name": "PPO",
            "num_learning_epochs": ppo.epochs,
            "num_mini_batches": ppo.minibatches,
            "learning_rate": ppo.learning_rate,
            "schedule": ppo.schedule,
            "desired_kl": ppo.desired_kl,
            "gamma": ppo.gamma,
            "lam": ppo.lam,
            "clip_param": ppo.clip,
            "value_loss_coef": ppo.value_loss_coef,
            "entropy_coef": ppo.entropy_coef,
            "max_grad_norm": ppo.max_grad_norm,
            "use_clipped_value_loss": True,
            "normalize_advantage_per_mini_batch": False,
            "use_mixed_precision": model.bf16,
            **guided,
        },
    }
