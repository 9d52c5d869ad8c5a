"""Configurations of the detectors (``params.yaml`` sections ``model``, ``team`` and ``train``;
no torch).

:class:`ModelConfig` is the architecture of ``model.Detector`` (paper §III-E), :data:`CONFIGS`
the named configurations including the paper's ablations (Table "Embedding Methods"),
:class:`TeamConfig` the ``team`` detector's (``team.TeamDetector``, beyond the paper), and
:class:`TrainConfig` the optimisation both train with.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

__all__ = ["ABLATIONS", "CONFIGS", "ModelConfig", "TeamConfig", "TrainConfig", "ablated"]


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
class TeamConfig:
    """The ``team`` detector (``params.yaml`` section ``team``): step tokens of the team's
    state and timing, a GRU over the steps."""

    d_model: int = 128
    layers: int = 1
    place_dim: int = 16          # embedding of each robot's place
    dropout: float = 0.1
    head_hidden: int = 64
    lr: float = 3e-3             # Adam (the train section's lr is the paper model's)
    epochs: int = 60             # at most (the train section's are the paper model's)
    patience: int = 10           # early stopping on the validation loss
    permute: bool = True         # training: the robot slots of each batch in a random order
    seen: bool = True            # tokens also carry the labels observed so far
    counts: bool = False         # ... and how often each label was entered so far, log(1 + n)
    rounds: bool = False         # ... and per ordered pair of labels a, b the rounds a -> b so
                                 # far: entries of b with an entry of a since b's previous one

    def __post_init__(self) -> None:
        for k in ("d_model", "layers", "place_dim", "head_hidden", "epochs", "patience"):
            if getattr(self, k) < 1:
                raise ValueError(f"{k} must be at least 1, got {getattr(self, k)}")
        if not 0 <= self.dropout < 1 or not self.lr > 0:
            raise ValueError(f"dropout must be in [0, 1) and lr > 0, got {self.dropout}, {self.lr}")


DEVICES = ("auto", "cpu", "cuda")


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
    device: str = "auto"         # auto (CUDA when torch sees one) | cpu | cuda; see train.resolve_device

    def __post_init__(self) -> None:
        if self.device not in DEVICES:
            raise ValueError(f"train.device must be one of {', '.join(DEVICES)}, got {self.device!r}")
        for k in ("epochs", "batch_size"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"train.{k} must be an integer >= 1, got {v!r}")
