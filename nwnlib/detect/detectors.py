"""The detector families behind one interface (``nwn train --config NAME``, ``nwn evaluate``,
``nwn detect``, the pipeline): the paper's Transformer over action tokens (``paper`` and its
ablations, :mod:`nwnlib.detect.train`) and the ``team`` detector over step tokens
(:mod:`nwnlib.detect.team`), each looked up in the registry :mod:`nwnlib.detect.families`
(training: paper §III-E, §IV-B). A checkpoint says its family by its format.

>>> sorted(NAMES)[:3], "team" in NAMES
(['increased_heads', 'mean_pool', 'onehot'], True)
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from ..data.trajlog import Trajectory
from . import families, train
from .detector_params import ModelConfig, TeamConfig, TrainConfig

__all__ = ["NAMES", "Loaded", "TeamConfig", "config_of", "fit", "load", "save", "trained"]

#: every named configuration of every family (the paper's with its ablations, the team's).
NAMES: dict[str, Any] = {k: c for f in families.FAMILIES.values() for k, c in f.configs.items()}


def config_of(name: str) -> ModelConfig | TeamConfig:
    """The configuration named ``name`` (an error naming the known ones otherwise).

    >>> config_of("team").epochs == TeamConfig().epochs
    True
    """
    if name not in NAMES:
        raise KeyError(f"unknown detector configuration {name!r} (known: {', '.join(NAMES)})")
    return NAMES[name]


def fit(trajectories: Sequence[Trajectory], y: Sequence[int], config: ModelConfig | TeamConfig | str,
        tc: TrainConfig | None = None, data_split: train.Split | None = None,
        progress: bool | str = False) -> train.TrainResult:
    """Train the detector of ``config`` (its family's, :func:`families.of_config`) with the
    shared recipe; a training set of one label is an error."""
    cfg = config_of(config) if isinstance(config, str) else config
    labels = sorted(set(int(v) for v in y))
    if labels != [0, 1]:
        raise ValueError(f"the training runs have only label {labels[0] if labels else 'none'}: "
                         "a detector learns from normal (0) and spurious (1) runs")
    return families.of_config(cfg).fit(trajectories, y, cfg, tc, data_split, progress)


def save(path: str | os.PathLike, result: train.TrainResult, tc: TrainConfig | None = None,
         extra: dict[str, Any] | None = None, replace: bool = False) -> None:
    """The checkpoint of ``result`` in its family's format (``replace``: over a previous one)."""
    families.of_model(result.model).save(path, result, tc, extra, replace=replace)


@dataclass
class Loaded:
    """A detector read back from its checkpoint (or freshly trained), of any family."""

    family: str                   # a name of families.FAMILIES: "paper", "team"
    model: torch.nn.Module
    vocab: Any
    threshold: float
    checkpoint: dict[str, Any]

    def predict(self, trajectories: Sequence[Trajectory]) -> np.ndarray:
        """Probability of *spurious* for each trajectory, in order."""
        return families.get(self.family).predict(self.model, trajectories, self.vocab)

    def explain(self, trajectories: Sequence[Trajectory]):
        """Per step and per robot shares of each trajectory's logit (``attribution.Explanation``)."""
        return families.get(self.family).explain(self.model, trajectories, self.vocab)


def trained(result: train.TrainResult) -> Loaded:
    """A freshly trained detector behind the same interface."""
    return Loaded(families.of_model(result.model).name, result.model, result.vocab,
                  result.threshold, {})


def load(path: str | os.PathLike) -> Loaded:
    """Read a checkpoint of any family (its ``format`` says which; an unknown one is read as
    the paper's, whose error names it)."""
    ck = train.read_checkpoint(path)
    family = families.by_format(ck.get("format")) or families.get("paper")
    try:
        return Loaded(family.name, *family.from_checkpoint(ck, path))
    except (TypeError, KeyError, IndexError, AttributeError, RuntimeError) as exc:
        # a checkpoint whose contents do not fit its format (edited, or another family's)
        first = (str(exc).strip().splitlines() or [""])[0]
        raise ValueError(f"{path}: not a {family.name} detector checkpoint as its format "
                         f"{ck.get('format')!r} says ({type(exc).__name__}: {first})") from None
