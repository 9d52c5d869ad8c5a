"""One detector across missions, conditioned on the mission (beyond the paper: its §V proposes
"conditioning the model to the LTL specification" instead of one model per anomaly type).

The normal mission's syntax tree, in prefix (Polish) order, is a sequence of formula tokens
(operators and propositions: ``F(y1 & F y2)`` -> ``F & y1 F y2``). They are embedded to
``d_model`` with a sinusoidal position and a segment embedding, and put before the action tokens
of the paper's encoder (``model.Detector``): every action token attends to the mission. Pooling
and the head see the action tokens only. Training mixes the cases' datasets, each trajectory with
its own mission; the split of every case is the one its per-case model used (``train.split``
with the same seed), so test sets are comparable.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
import torch
from torch import nn

from .. import ltl
from ..data.trajlog import Trajectory
from . import train
from .detector_params import ModelConfig, TrainConfig
from .encoding import Batch, Vocabulary, encode, sinusoidal
from .model import Detector

__all__ = ["ConditionedDetector", "ConditionedResult", "MissionBatch", "MissionVocabulary", "fit",
           "formula_tokens", "parse_tokens", "predict"]

_UNARY = {ltl.Not: "!", ltl.Next: "X", ltl.WeakNext: "N", ltl.Eventually: "F", ltl.Always: "G"}
_BINARY = {ltl.And: "&", ltl.Or: "|", ltl.Implies: "->", ltl.Iff: "<->", ltl.Until: "U",
           ltl.Release: "R"}
OPERATORS = ("true", "false", *_UNARY.values(), *_BINARY.values())


def formula_tokens(formula: ltl.Formula | str) -> list[str]:
    """The formula in prefix order.

    >>> formula_tokens("F(y1 & F(y2 & F y3))")
    ['F', '&', 'y1', 'F', '&', 'y2', 'F', 'y3']
    """
    f = ltl.parse(formula) if isinstance(formula, str) else formula
    out: list[str] = []

    def walk(g: ltl.Formula) -> None:
        if isinstance(g, ltl.Const):
            out.append("true" if g.value else "false")
        elif isinstance(g, ltl.Prop):
            out.append(g.name)
        elif type(g) in _UNARY:
            out.append(_UNARY[type(g)])
            walk(g.arg)
        else:
            out.append(_BINARY[type(g)])
            walk(g.left)
            walk(g.right)

    walk(f)
    return out


def parse_tokens(tokens: Sequence[str]) -> ltl.Formula:
    """The formula of a prefix token sequence (the inverse of :func:`formula_tokens`).

    >>> str(parse_tokens(formula_tokens("F(y1 & F(y2 & F y3))")))
    'F(y1 & F(y2 & F y3))'
    """
    unary = {v: k for k, v in _UNARY.items()}
    binary = {v: k for k, v in _BINARY.items()}
    pos = 0

    def read() -> ltl.Formula:
        nonlocal pos
        if pos >= len(tokens):
            raise ValueError(f"formula tokens end early: {' '.join(tokens)!r}")
        t = tokens[pos]
        pos += 1
        if t in ("true", "false"):
            return ltl.TRUE if t == "true" else ltl.FALSE
        if t in unary:
            return unary[t](read())
        if t in binary:
            left = read()
            return binary[t](left, read())
        if not t.isidentifier():
            raise ValueError(f"not a formula token: {t!r}")
        return ltl.Prop(t)

    f = read()
    if pos != len(tokens):
        raise ValueError(f"formula tokens go on after a complete formula at {pos}: {tokens[pos]!r}")
    return f


@dataclass
class MissionVocabulary:
    """Formula tokens: index 0 pads, 1 is an unknown proposition; operators are always known."""

    tokens: dict[str, int]

    @staticmethod
    def fit(missions: Sequence[str]) -> MissionVocabulary:
        props = sorted({t for m in set(missions) for t in _mission_tokens(m) if t not in OPERATORS},
                       key=lambda p: (len(p), p))
        return MissionVocabulary({t: i + 2 for i, t in enumerate((*OPERATORS, *props))})

    def ids(self, mission: str) -> list[int]:
        return [self.tokens.get(t, 1) for t in _mission_tokens(mission)]

    def batch(self, missions: Sequence[str]) -> tuple[torch.Tensor, torch.Tensor]:
        """Padded ids ``(B, M)`` and mask ``(B, M)``."""
        rows = [self.ids(m) for m in missions]
        width = max(len(r) for r in rows)
        ids = torch.zeros(len(rows), width, dtype=torch.long)
        for i, r in enumerate(rows):
            ids[i, :len(r)] = torch.tensor(r)
        return ids, ids > 0


@dataclass
class MissionBatch:
    """Action tokens of a batch with their missions' formula tokens ``(B, M)`` and mask."""

    actions: Batch
    ids: torch.Tensor
    mask: torch.Tensor


class ConditionedDetector(Detector):
    """``Detector`` with the mission's formula tokens as a prefix the action tokens attend to;
    ``forward`` takes a :class:`MissionBatch` (so ``train``'s epoch and validation loops serve)."""

    def __init__(self, config: ModelConfig, vocab: Vocabulary, missions: MissionVocabulary):
        super().__init__(config, vocab)
        self.missions = missions
        self.mission_emb = nn.Embedding(len(missions.tokens) + 2, config.d_model, padding_idx=0)
        self.segment = nn.Embedding(2, config.d_model)  # 0: mission token, 1: action token

    def forward(self, mb: MissionBatch) -> torch.Tensor:
        if not isinstance(mb, MissionBatch):
            raise ValueError("a ConditionedDetector needs the missions of the batch (a MissionBatch)")
        b, mission_ids, mission_mask = mb.actions, mb.ids, mb.mask
        x = self.proj(self.tokens(b)) + self.segment.weight[1]                    # (B, L, d)
        m = mission_ids.shape[1]
        pos = sinusoidal(torch.arange(m, device=mission_ids.device), self.config.d_model)   # (M, d)
        mt = self.mission_emb(mission_ids) + pos + self.segment.weight[0]         # (B, M, d)
        h = torch.cat([mt, x], dim=1)                                             # (B, M+L, d)
        mask = torch.cat([mission_mask, b.mask], dim=1)                           # (B, M+L)
        h = self.encoder(h, src_key_padding_mask=~mask)[:, m:]                    # (B, L, d)
        valid = b.mask[..., None]                                                 # (B, L, 1)
        if self.config.pool == "max":
            pooled = h.masked_fill(~valid, float("-inf")).amax(dim=1)             # (B, d)
        else:
            pooled = (h * valid).sum(dim=1) / valid.sum(dim=1).clamp_min(1)       # (B, d)
        return self.head(pooled).squeeze(-1)                                      # (B,)


@dataclass
class ConditionedResult:
    model: ConditionedDetector
    vocab: Vocabulary
    threshold: float
    history: list[dict[str, float]] = field(default_factory=list)
    best_epoch: int = 0
    seconds: float = 0.0


@lru_cache(maxsize=1024)
def _mission_tokens(mission: str) -> tuple[str, ...]:
    return tuple(formula_tokens(mission))  # one parse per mission, not per trajectory


def _mission_batch(trajectories, missions, part, vocab, mvocab) -> MissionBatch:
    return MissionBatch(encode([trajectories[i] for i in part], vocab),
                        *mvocab.batch([missions[i] for i in part]))


def _encoded(trajectories, missions, groups, vocab, mvocab, lengths, heads):
    """As ``train._encoded``: ``(indices, [(part indices, MissionBatch), ...])`` per batch."""
    return [(g, [(part, _mission_batch(trajectories, missions, part, vocab, mvocab))
                 for part in train.micro_batches(g, lengths, heads)]) for g in groups]


def _lengths(trajectories, missions) -> list[int]:
    """Tokens per run: its actions and its mission's formula tokens."""
    return [sum(len(s) for s in t) + len(_mission_tokens(m))
            for t, m in zip(trajectories, missions, strict=True)]


def predict(model: ConditionedDetector, trajectories: Sequence[Trajectory],
            missions: Sequence[str], vocab: Vocabulary, batch_size: int = 256,
            tokens: int = train.INFERENCE_TOKENS) -> np.ndarray:
    """Probability of *spurious* of each trajectory under its mission (batches as
    ``train.predict``'s, the mission's tokens counted)."""
    model.eval()
    lengths = _lengths(trajectories, missions)
    out = np.zeros(len(trajectories))
    with torch.inference_mode():
        for g in train.inference_batches(lengths, model.config.heads, batch_size, tokens):
            mb = _mission_batch(trajectories, missions, g, vocab, model.missions)
            out[g] = torch.sigmoid(model(mb)).numpy()
    return out


def recipe(missions: Sequence[str], split: train.Split) -> train.Recipe:
    """The conditioned detector in the shared fit (``train.prepare``): the paper's vocabulary,
    a :class:`MissionVocabulary` of the training split's missions in the model, lengths and
    batches with each run's mission (``missions[i]`` is trajectory i's).

    >>> r = recipe(["F y1", "G !y2"], train.Split((0,), (1,), ()))
    >>> r.lengths([((1, 2),), ((3,),)])   # actions + formula tokens (F y1: 2, G ! y2: 3)
    [4, 4]
    """
    def model(config: ModelConfig, vocab: Vocabulary) -> ConditionedDetector:
        return ConditionedDetector(config, vocab,
                                   MissionVocabulary.fit([missions[i] for i in split.train]))

    def lengths(trajectories):
        return _lengths(trajectories, missions)

    def encode(trajectories, groups, vocab, lengths, model):
        return _encoded(trajectories, missions, groups, vocab, model.missions, lengths,
                        model.config.heads)

    return train.Recipe(train.PAPER.vocabulary, model, lengths, encode)


def fit(trajectories: Sequence[Trajectory], y: Sequence[int], missions: Sequence[str],
        split: train.Split, config: ModelConfig, tc: TrainConfig,
        progress: bool | str = False) -> ConditionedResult:
    """Train on ``split.train`` with early stopping on the validation loss and the threshold
    fitted on ``split.val`` (``train.run`` of ``train.prepare`` with :func:`recipe`);
    ``missions[i]`` is trajectory i's mission."""
    r = train.run(train.prepare(recipe(missions, split), trajectories, y, config, tc, split,
                                progress))
    return ConditionedResult(r.model, r.vocab, r.threshold, r.history, r.best_epoch, r.seconds)
