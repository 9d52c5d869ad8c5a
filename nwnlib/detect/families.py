"""The detector families: what differs between the paper's detector and the team detector (and
any family added later), looked up by name instead of branched on (issue 27 §3).

Every family trains with the same recipe (``train.prepare`` / ``train.run``: deterministic
set-up, vocabulary of the training split, model, Adam, BCE-with-logits, seeded length-bucketed
batches, early stopping on the validation loss, the threshold that maximises the validation F1;
paper §III-E, §IV-B). A :class:`Family` says what the recipe plugs in (its :class:`train.Recipe`)
and what is its own around it: the configuration class and its ``params.yaml`` section, the named
configurations (``nwn train --config NAME``), the checkpoint format, the model and vocabulary
classes a checkpoint is read back into, prediction and explanation, and the file-name stem of
the pipeline's outputs. :data:`FAMILIES` is the registry: adding a family is one module (its
configuration, model, recipe, predict, explain) and one line here (docs/families.md).

>>> list(FAMILIES), get("team").case_stem("simultaneity"), get("paper").published_stem
(['paper', 'team'], 'team_simultaneity', 'published')
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from torch import nn

from ..data.trajlog import Trajectory
from . import attribution, team, train
from .detector_params import CONFIGS, ModelConfig, TeamConfig, TrainConfig
from .encoding import Vocabulary
from .model import Detector
from .state import StateVocabulary

__all__ = ["FAMILIES", "Family", "by_format", "get", "of_config", "of_model"]


@dataclass(frozen=True)
class Family:
    """One detector family: the hooks of the shared recipe and what is its own around them."""

    name: str                       # "paper", "team": nwn's and the pipeline's family name
    config: type                    # its configuration dataclass (ModelConfig, TeamConfig)
    params_key: str | None          # its params.yaml section (None: the config class's defaults)
    configs: Mapping[str, Any]      # its named configurations (nwn train --config NAME)
    recipe: train.Recipe            # vocabulary, model, lengths, batches, training settings
    format: str                     # the checkpoint's "format" field
    model: type                     # the network class (tells a trained result's family)
    vocabulary: type                # its vocabulary class (to_dict / from_dict)
    predict: Callable[[nn.Module, Sequence[Trajectory], Any], np.ndarray]
    explain: Callable[[nn.Module, Sequence[Trajectory], Any], list[attribution.Explanation]]
    stem: str = ""                  # file names of its pipeline outputs ("" for the paper's)

    def case_stem(self, case: str) -> str:
        """The file-name stem of a case's outputs (``<stem>_<case>``; the paper's: ``<case>``).

        >>> get("paper").case_stem("recurrency"), get("team").case_stem("recurrency")
        ('recurrency', 'team_recurrency')
        """
        return f"{self.stem}_{case}" if self.stem else case

    @property
    def published_stem(self) -> str:
        """The file-name stem of the published-data outputs (``published[_<stem>]``).

        >>> get("team").published_stem
        'published_team'
        """
        return f"published_{self.stem}" if self.stem else "published"

    def default(self) -> Any:
        """The family's default configuration (the first of :attr:`configs`).

        >>> get("team").default() == TeamConfig()
        True
        """
        return next(iter(self.configs.values()))

    def prepare(self, trajectories: Sequence[Trajectory], y: Sequence[int], config: Any = None,
                tc: TrainConfig | None = None, data_split: train.Split | None = None,
                progress: bool | str = False) -> train.Prepared:
        """``train.prepare`` with this family's recipe (``config``: :meth:`default` if None).

        >>> import torch
        >>> from nwnlib.data.trajlog import loads
        >>> t = loads("".join(f"r1({i}):p9(y4),p6(y3)\\n\\n" for i in range(1, 21)))
        >>> p = get("team").prepare(t, [0, 1] * 10, TeamConfig(d_model=8, epochs=3),
        ...                         TrainConfig(threads=torch.get_num_threads()))
        >>> p.tc.epochs, p.lengths[:2], type(p.vocab).__name__
        (3, [1, 1], 'StateVocabulary')
        >>> torch.use_deterministic_algorithms(False)   # prepare switched it on, process-wide
        """
        return train.prepare(self.recipe, trajectories, y, self.default() if config is None
                             else config, tc, data_split, progress)

    def fit(self, trajectories: Sequence[Trajectory], y: Sequence[int], config: Any = None,
            tc: TrainConfig | None = None, data_split: train.Split | None = None,
            progress: bool | str = False) -> train.TrainResult:
        """``train.run`` of :meth:`prepare`.

        >>> import torch
        >>> from nwnlib.data.trajlog import loads
        >>> t = loads("".join(f"r1({i}):p9(y4),p6(y{3 + i % 2})\\n\\n" for i in range(1, 21)))
        >>> r = get("team").fit(t, [i % 2 for i in range(20)], TeamConfig(d_model=8, epochs=2),
        ...                     TrainConfig(threads=torch.get_num_threads()))
        >>> len(r.history), type(r.model).__name__
        (2, 'TeamDetector')
        >>> torch.use_deterministic_algorithms(False)   # fit switched it on, process-wide
        """
        return train.run(self.prepare(trajectories, y, config, tc, data_split, progress))

    def save(self, path: str | os.PathLike, result: train.TrainResult,
             tc: TrainConfig | None = None, extra: dict[str, Any] | None = None,
             replace: bool = False) -> None:
        """``train.save_checkpoint`` in this family's :attr:`format` (read back by
        :meth:`from_checkpoint`).

        >>> import tempfile, pathlib, torch
        >>> from nwnlib.data.trajlog import loads
        >>> t = loads("".join(f"r1({i}):p9(y4),p6(y{3 + i % 2})\\n\\n" for i in range(1, 21)))
        >>> team = get("team")
        >>> r = team.fit(t, [i % 2 for i in range(20)], TeamConfig(d_model=8, epochs=1),
        ...              TrainConfig(threads=torch.get_num_threads()))
        >>> path = pathlib.Path(tempfile.mkdtemp()) / "team.pt"
        >>> team.save(path, r)
        >>> model, vocab, threshold, ck = team.from_checkpoint(train.read_checkpoint(path), path)
        >>> ck["format"], threshold == r.threshold, bool((team.predict(model, t, vocab)
        ...                                               == team.predict(r.model, t, r.vocab)).all())
        ('nwnlib-team-1', True, True)
        >>> torch.use_deterministic_algorithms(False)   # fit switched it on, process-wide
        """
        train.save_checkpoint(path, result, tc, extra, fmt=self.format, replace=replace)

    def from_checkpoint(self, ck: dict[str, Any], path: str | os.PathLike
                        ) -> tuple[nn.Module, Any, float, dict[str, Any]]:
        """The model (eval mode), vocabulary, threshold and fields of a checkpoint read by
        ``train.read_checkpoint`` from ``path``; another format is an error naming it."""
        fmt = ck.get("format")
        if fmt != self.format:
            other = by_format(fmt)
            if other is None:
                raise ValueError(f"{path}: not a detector checkpoint (format {fmt!r})")
            raise ValueError(f"{path}: not a {self.name} detector checkpoint (format {fmt!r}, "
                             f"expected {self.format!r}): a {other.name} detector checkpoint, "
                             f"not the {self.name} detector's (detectors.load reads every family)")
        vocab = self.vocabulary.from_dict(ck["vocab"])
        model = self.recipe.model(self.config(**ck["model_config"]), vocab)
        return train.load_weights(model, ck, path), vocab, float(ck["threshold"]), ck

    def load(self, path: str | os.PathLike) -> tuple[nn.Module, Any, float, dict[str, Any]]:
        """The model (eval mode), vocabulary, threshold and fields of this family's checkpoint
        at ``path`` (``detectors.load`` reads a checkpoint of any family).

        >>> import tempfile, pathlib, torch
        >>> from nwnlib.data.trajlog import loads
        >>> t = loads("".join(f"r1({i}):p9(y4),p6(y{3 + i % 2})\\n\\n" for i in range(1, 21)))
        >>> team = get("team")
        >>> path = pathlib.Path(tempfile.mkdtemp()) / "team.pt"
        >>> team.save(path, team.fit(t, [i % 2 for i in range(20)], TeamConfig(d_model=8, epochs=1),
        ...                          TrainConfig(threads=torch.get_num_threads())))
        >>> type(team.load(path)[0]).__name__
        'TeamDetector'
        >>> try:
        ...     get("paper").load(path)
        ... except ValueError as exc:
        ...     print(str(exc).rsplit("): ", 1)[1])
        a team detector checkpoint, not the paper detector's (detectors.load reads every family)
        >>> torch.use_deterministic_algorithms(False)   # fit switched it on, process-wide
        """
        return self.from_checkpoint(train.read_checkpoint(path), path)


def _explain_paper(model, trajectories, vocab):
    return attribution.explain(model, trajectories, vocab)


#: the registry, by name; the first is the default family.
FAMILIES: dict[str, Family] = {f.name: f for f in (
    Family("paper", ModelConfig, "model", CONFIGS, train.PAPER, "nwnlib-detector-1", Detector,
           Vocabulary, train.predict, _explain_paper),
    Family("team", TeamConfig, "team", {"team": TeamConfig()}, team.RECIPE, team.FORMAT,
           team.TeamDetector, StateVocabulary, team.predict, team.explain, stem="team"),
)}


def get(name: str) -> Family:
    """The family named ``name``; an unknown name is an error naming the known ones.

    >>> get("gru")
    Traceback (most recent call last):
    ...
    KeyError: "unknown detector family 'gru' (families: paper, team)"
    """
    if name not in FAMILIES:
        raise KeyError(f"unknown detector family {name!r} (families: {', '.join(FAMILIES)})")
    return FAMILIES[name]


def by_format(fmt: Any) -> Family | None:
    """The family whose checkpoints say ``format: fmt`` (None if none does).

    >>> by_format("nwnlib-team-1").name, by_format("x")
    ('team', None)
    """
    return next((f for f in FAMILIES.values() if f.format == fmt), None)


def of_config(config: Any) -> Family:
    """The family of a configuration object (by its class).

    >>> of_config(TeamConfig()).name, of_config(CONFIGS["onehot"]).name
    ('team', 'paper')
    """
    for f in FAMILIES.values():
        if isinstance(config, f.config):
            return f
    raise TypeError(f"no detector family configures with a {type(config).__name__} "
                    f"(families: {', '.join(f'{f.name} ({f.config.__name__})' for f in FAMILIES.values())})")


def of_model(model: nn.Module) -> Family:
    """The family of a trained model (by its class).

    >>> import dataclasses
    >>> of_model(Detector(dataclasses.replace(CONFIGS["paper"], layers=1),
    ...          Vocabulary({1: 1}, {1: 1}, {}, 1.0))).name
    'paper'
    """
    for f in FAMILIES.values():
        if isinstance(model, f.model):
            return f
    raise TypeError(f"no detector family has a {type(model).__name__} model "
                    f"(families: {', '.join(FAMILIES)})")
