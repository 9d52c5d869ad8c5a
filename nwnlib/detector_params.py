"""Configurations of the detector (``params.yaml`` sections ``model`` and ``train``; no torch).

:class:`ModelConfig` is the architecture of ``model.Detector`` (paper §III-E), :data:`CONFIGS`
the named configurations including the paper's ablations (Table "Embedding Methods"), and
:class:`TrainConfig` the optimisation of ``train.fit``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

__all__ = ["CONFIGS", "ModelConfig", "TrainConfig"]


@dataclass(frozen=True)
class ModelConfig:
    """Architecture (``params.yaml`` section ``model``)."""

    encoding: Literal["learned", "onehot", "raw"] = "learned"
    d_model: int = 256
    heads: int = 4
    layers: int = 2
    ff: int = 512
    dropout: float = 0.1
    pool: Literal["max", "mean"] = "max"
    head_hidden: int = 128

    def __post_init__(self) -> None:
        if self.d_model % self.heads:
            raise ValueError(f"d_model {self.d_model} is not a multiple of heads {self.heads}")


CONFIGS: dict[str, ModelConfig] = {
    "paper": ModelConfig(),
    "onehot": ModelConfig(encoding="onehot"),
    "raw": ModelConfig(encoding="raw"),
    "mean_pool": ModelConfig(pool="mean"),
    "reduced_heads": ModelConfig(heads=1, layers=1),
    "increased_heads": ModelConfig(heads=128),
}


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation (``params.yaml`` section ``train``)."""

    epochs: int = 40
    batch_size: int = 64
    lr: float = 3e-4
    weight_decay: float = 0.0
    patience: int = 5            # epochs without a better validation loss before stopping
    min_delta: float = 1e-4      # an improvement of the validation loss smaller than this is none
    seed: int = 0
    threads: int = 2
    val_fraction: float = 0.1
    test_fraction: float = 0.1
