"""Checkpoints: atomic writes, clear errors on bad files, and rebuilding a policy from one.

A checkpoint is rsl-rl's dict (actor / critic / optimizer state, "iter") whose "infos" hold
a "hive" section with every config needed to rebuild the models and continue the run.
"""

from __future__ import annotations

import os
from pathlib import Path

import torch
from rsl_rl.utils import resolve_class
from tensordict import TensorDict

from nets.config import ModelConfig
from ppo.config import PPOConfig, runner_dict
from sim.config import SimConfig

FORMAT = 1
"""Bumped when the checkpoint layout changes incompatibly."""


class CheckpointError(ValueError):
    """A checkpoint is missing, unreadable or does not fit what it is asked to do."""


def save_atomic(obj: dict, path: str | os.PathLike) -> None:
    """torch.save to a temporary file in the same folder, fsync, then rename over ``path``:
    a kill at any moment leaves either the old file or the new one, never half of one."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        with open(tmp, "wb") as f:
            torch.save(obj, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def load_checkpoint(path: str | os.PathLike) -> dict:
    """Read a checkpoint written by ``hive.py train``; CheckpointError says what is wrong."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist.")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # truncated zip, not a torch file, ...
        raise CheckpointError(f"checkpoint {path} cannot be read (truncated or not a torch file): "
                              f"{type(e).__name__}.") from None
    info = (ckpt.get("infos") or {}).get("hive") if isinstance(ckpt, dict) else None
    if not isinstance(info, dict) or "model" not in info:
        raise CheckpointError(f"checkpoint {path} was not written by hive.py train (it has no 'hive' section).")
    if info.get("format") != FORMAT:
        raise CheckpointError(f"checkpoint {path} has format {info.get('format')}; this code reads format {FORMAT}.")
    return ckpt


def configs(ckpt: dict) -> tuple[ModelConfig, PPOConfig, SimConfig]:
    """The model, PPO and world configs a checkpoint was trained with."""
    info = ckpt["infos"]["hive"]
    return ModelConfig(**info["model"]), PPOConfig(**info["ppo"]), SimConfig(**info["sim"])


def example_obs(num_ants: int, obs_dim: int, device: str | torch.device = "cpu") -> TensorDict:
    """A one-world observation to build models from."""
    return TensorDict({"ants": torch.zeros(1, num_ants, obs_dim, device=device),
                       "mask": torch.ones(1, num_ants, dtype=torch.bool, device=device)}, batch_size=[1], device=device)


def build_models(model: ModelConfig, num_ants: int, obs_dim: int, device: str | torch.device = "cpu"):
    """Fresh (actor, critic) for a team of ``num_ants`` (the same classes training uses)."""
    cfg = runner_dict(model, PPOConfig(), "")
    obs = example_obs(num_ants, obs_dim, device)
    actor_cls, actor_cfg = resolve_class(cfg["actor"])
    critic_cls, critic_cfg = resolve_class(cfg["critic"])
    actor = actor_cls(obs, cfg["obs_groups"], "actor", num_ants * 3, **actor_cfg).to(device)
    critic = critic_cls(obs, cfg["obs_groups"], "critic", 1, **critic_cfg).to(device)
    return actor, critic


def load_policy(path: str | os.PathLike, num_ants: int | None = None, device: str | torch.device = "cpu"):
    """The trained actor of a checkpoint, for a team of ``num_ants`` (default: as trained).

    Returns:
        (actor in eval mode, ModelConfig, SimConfig of training).
    """
    ckpt = load_checkpoint(path)
    model, _, sim = configs(ckpt)
    trained_ants = ckpt["infos"]["hive"]["num_ants"]
    num_ants = trained_ants if num_ants is None else num_ants
    if model.model == "mlp" and num_ants != trained_ants:
        raise CheckpointError(f"checkpoint {path} is the joint MLP baseline trained with {trained_ants} ants; "
                              f"it cannot run with {num_ants} (only the HIVE models change team size).")
    actor, _ = build_models(model, num_ants, sim.obs_dim, device)
    try:
        actor.load_state_dict(ckpt["actor_state_dict"])
    except RuntimeError as e:
        raise CheckpointError(f"checkpoint {path} does not fit a {model.model} model: {str(e).splitlines()[0]}") from None
    return actor.eval(), model, sim
