"""HIVE networks: ant encoder, swappable pooling, hive mind, per-ant heads; the MLP baseline."""

from nets.config import MODELS, ModelConfig
from nets.pooling import POOLINGS

__all__ = ["MODELS", "POOLINGS", "ModelConfig"]
