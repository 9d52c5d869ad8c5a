"""Configurations of the detector (``params.yaml`` sections ``model`` and ``train``; no torch).

:class:`ModelConfig` is the architecture of ``model.Detector`` (paper §III-E), :data:`CONFIGS`
the named configurations including the paper's ablations (Table "Embedding Methods"), and
:class:`TrainConfig` the optimisation of ``train.fit``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

__all__ = ["ABLATIONS", "CONFIGS", "ModelConfig", "TrainConfig", "ablated"]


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


# The paper's ablations (Table "Embedding Methods") as changes to a base configuration.
ABLATIONS: dict[str, dict[str, object]] = {
    "onehot": {"encoding": "onehot"},
    "raw": {"encoding": "raw"},
    "mean_pool": {"pool": "mean"},
    "reduced_heads": {"heads": 1, "layers": 1},
    "increased_heads": {"heads": 128},    # d_head = 256 / 128 = 2
}


def ablated(base: ModelConfig, name: str) -> ModelConfig:
    """``base`` with the ablation ``name`` applied (``"paper"``: ``base`` itself).

    >>> ablated(ModelConfig(), "reduced_heads").heads, ablated(ModelConfig(layers=3), "raw").layers
    (1, 3)
    """
    if name == "paper":
        return base
    if name not in ABLATIONS:
        raise KeyError(f"unknown ablation {name!r} (ablations: {', '.join(ABLATIONS)})")
    return replace(base, **ABLATIONS[name])


CONFIGS: dict[str, ModelConfig] = {"paper": ModelConfig(),
                                   **{k: ablated(ModelConfig(), k) for k in ABLATIONS}}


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
