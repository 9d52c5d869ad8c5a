"""The ``team`` detector: a recurrent network over step tokens of the team's state and timing
(issue "A learned detector that sees the team's state and the timing"; beyond the paper).

Tokens (:mod:`nwnlib.detect.state`): per step, every robot's place (a learned embedding of
``place_dim`` per robot slot, waiting robots carried over), who moved, the labels observed and
entered, the occupancy of every place, and the movers' timing residuals with per-robot running
sums. A linear projection to ``d_model`` with GELU, a GRU of ``layers`` layers over the steps
(packed: padding never enters it), the last state and the max over steps concatenated, an MLP
head (two linear layers, GELU) to one logit. It trains with the paper model's loop
(:func:`train.prepare` / :func:`train.run` with this family's :data:`RECIPE`: Adam, BCE, early
stopping on the validation loss, the threshold that maximises the validation F1), on the same
split; the vocabulary with its timing statistics, fitted on the training split's normal runs,
is saved in the checkpoint (format ``nwnlib-team-1``). The family is registered in
:mod:`nwnlib.detect.families`.

>>> from nwnlib.data.trajlog import loads
>>> runs = loads("r1(5):p9(y4),p6(y3)\\nr2(6):p9(y4),p8(y8)\\n\\n")
>>> v = StateVocabulary.fit(runs, [True])
>>> TeamDetector(TeamConfig(d_model=16), v)(encode_states(runs, v)).shape
torch.Size([1])
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from torch import nn

from ..data.trajlog import Trajectory
from . import train
from .attribution import Explanation
from .detector_params import TeamConfig, TrainConfig
from .state import ROBOT_FEATURES, StateBatch, StateVocabulary, encode_states, feature_layout, feature_width

__all__ = ["FORMAT", "RECIPE", "TeamConfig", "TeamDetector", "explain", "fit",
           "predict", "predict_prefixes", "save_checkpoint", "step_lengths"]

FORMAT = "nwnlib-team-1"


class TeamDetector(nn.Module):
    """The classifier; ``forward(batch)`` gives logits ``(B,)``."""

    def __init__(self, config: TeamConfig, vocab: StateVocabulary):
        super().__init__()
        self.config = config
        self.n_robots, self.n_labels = vocab.n_robots, len(vocab.labels)
        layout = feature_layout(vocab)
        self.observed = layout["observed"]   # the labels observed after each step
        self.entered = layout["entered"]     # the labels the movers entered in each step
        self.place_emb = nn.Embedding(vocab.n_places + 1, config.place_dim, padding_idx=0)
        self.width = (vocab.n_robots * config.place_dim + feature_width(vocab)
                      + (self.n_labels if config.seen else 0)
                      + (self.n_labels if config.counts else 0)
                      + (self.n_labels ** 2 if config.rounds else 0))
        self.proj = nn.Linear(self.width, config.d_model)
        self.rnn = nn.GRU(config.d_model, config.d_model, num_layers=config.layers,
                          batch_first=True, dropout=config.dropout if config.layers > 1 else 0.0)
        self.drop = nn.Dropout(config.dropout)
        self.head = nn.Sequential(nn.Linear(2 * config.d_model, config.head_hidden), nn.GELU(),
                                  nn.Linear(config.head_hidden, 1))

    def tokens(self, b: StateBatch) -> torch.Tensor:
        """The token of every step ``(B, T, width)``."""
        places, feats = b.places, b.feats
        if self.training and self.config.permute and self.n_robots > 1:
            # identical robots: the same run with its robots renamed (a fresh order per batch)
            perm = torch.randperm(self.n_robots).to(places.device)   # the CPU generator
            places = places[..., perm]
            r = self.n_robots
            k = len(ROBOT_FEATURES)   # per-robot blocks first, then the team's columns
            cols = torch.cat([perm + j * r for j in range(k)]
                             + [torch.arange(k * r, feats.shape[-1], device=places.device)])
            feats = feats[..., cols]
        where = self.place_emb(places).flatten(-2)                              # (B, T, R * d_p)
        parts = [where, feats]
        if self.config.seen:
            obs = feats[..., self.observed]                                      # (B, T, L)
            parts.append(torch.cummax(obs, dim=1).values)                        # (B, T, L)
        if self.config.counts:   # visits so far: rounds of a mission are counts, not flags
            ent = feats[..., self.entered]                                       # (B, T, L)
            parts.append(torch.log1p(torch.cumsum(ent, dim=1)))                  # (B, T, L)
        if self.config.rounds:
            parts.append(torch.log1p(torch.cumsum(self._rounds(feats), dim=1)).flatten(-2))
        return torch.cat(parts, dim=-1)                                          # (B, T, width)

    def _rounds(self, feats: torch.Tensor) -> torch.Tensor:
        """Per step and ordered pair ``(a, b)`` of labels: 1 where the step enters ``b`` and ``a``
        was entered since ``b``'s previous entry (this step included) ``(B, T, L, L)``."""
        ent = feats[..., self.entered]                                           # (B, T, L)
        t = torch.arange(1, ent.shape[1] + 1, dtype=ent.dtype, device=ent.device)
        last = torch.cummax(ent * t[None, :, None], dim=1).values                # (B, T, L)
        before = torch.nn.functional.pad(last[:, :-1], (0, 0, 1, 0))             # (B, T, L)
        return ent[..., None, :] * (last[..., :, None] > before[..., None, :])   # (B, T, L, L)

    def states(self, b: StateBatch) -> tuple[torch.Tensor, torch.Tensor]:
        """The GRU's top-layer output after every step ``(B, T, d)`` (0 on padding) and its
        last state ``(B, d)``. Every step's output depends on that step and the earlier ones
        only (the tokens' running flags and counts are causal)."""
        x = self.drop(nn.functional.gelu(self.proj(self.tokens(b))))            # (B, T, d)
        packed = nn.utils.rnn.pack_padded_sequence(x, b.lengths, batch_first=True,
                                                   enforce_sorted=False)
        out, h = self.rnn(packed)
        out, _ = nn.utils.rnn.pad_packed_sequence(out, batch_first=True,
                                                  total_length=x.shape[1])      # (B, T, d)
        return out, h[-1]

    def forward(self, b: StateBatch) -> torch.Tensor:
        out, last = self.states(b)
        peak = out.masked_fill(~b.mask[..., None], float("-inf")).amax(dim=1)   # (B, d)
        return self.head(self.drop(torch.cat([last, peak], dim=-1))).squeeze(-1)   # (B,)

    def prefix_logits(self, b: StateBatch) -> torch.Tensor:
        """The logit of every prefix ``(B, T)``: entry ``[i, t]`` is what :meth:`forward`
        gives run ``i`` cut after step ``t`` (its last state is the output at ``t``, its peak
        the running max), from one pass over the steps; padding entries are meaningless."""
        out, _ = self.states(b)                                                  # (B, T, d)
        peak = torch.cummax(out, dim=1).values                                   # (B, T, d)
        return self.head(self.drop(torch.cat([out, peak], dim=-1))).squeeze(-1)  # (B, T)

    def step(self, places: torch.Tensor, feats: torch.Tensor, carry: tuple | None = None
             ) -> tuple[torch.Tensor, tuple]:
        """One more step of each run of a batch (``nwn watch``): ``places (B, R)`` and ``feats
        (B, F)`` of the step (:class:`nwnlib.detect.state.StateTracker`), ``carry`` what the
        previous step returned (None before the first). Returns the prefixes' logits ``(B,)``
        (as :meth:`prefix_logits`) and the carry: the GRU state, the running max of its outputs,
        the labels seen, the visits and rounds so far."""
        if carry is None:
            b = places.shape[0]
            n = self.n_labels
            carry = (None, torch.full((b, self.config.d_model), float("-inf")),
                     torch.zeros(b, n), torch.zeros(b, n), torch.zeros(b, n),
                     torch.zeros(b, n, n), 0)
        h, peak, seen, visits, last, rounds, t = carry
        parts = [self.place_emb(places).flatten(-2), feats]                     # (B, R*d_p), (B, F)
        if self.config.seen:
            seen = torch.maximum(seen, feats[..., self.observed])               # (B, L)
            parts.append(seen)
        if self.config.counts:
            visits = visits + feats[..., self.entered]                          # (B, L)
            parts.append(torch.log1p(visits))
        if self.config.rounds:   # as _rounds, one step on: entry times are 1-based steps
            ent = feats[..., self.entered]                                      # (B, L)
            now = torch.where(ent > 0, torch.full_like(ent, t + 1), last)       # (B, L)
            rounds = rounds + ent[..., None, :] * (now[..., :, None] > last[..., None, :])
            last = now
            parts.append(torch.log1p(rounds).flatten(-2))                        # (B, L * L)
        x = self.drop(nn.functional.gelu(self.proj(torch.cat(parts, dim=-1))))  # (B, d)
        out, h = self.rnn(x[:, None, :], h)                                     # (B, 1, d)
        out = out[:, 0]                                                         # (B, d)
        peak = torch.maximum(peak, out)                                         # (B, d)
        logit = self.head(self.drop(torch.cat([out, peak], dim=-1))).squeeze(-1)   # (B,)
        return logit, (h, peak, seen, visits, last, rounds, t + 1)

    def config_dict(self) -> dict:
        return dataclasses.asdict(self.config)


def _batches(trajectories, groups, vocab) -> list[tuple[list[int], list[tuple[list[int], StateBatch]]]]:
    """``train._optimise``'s batches: ``(indices, [(indices, StateBatch)])`` (no micro-batches:
    a GRU's memory is linear in the steps)."""
    return [(g, [(g, encode_states([trajectories[i] for i in g], vocab))]) for g in groups]


def step_lengths(trajectories: Sequence[Trajectory]) -> list[int]:
    """Steps (tokens of the team encoding) per run.

    >>> from nwnlib.data.trajlog import loads
    >>> step_lengths(loads("r1(5):p9(y4),p6(y3)-r2(6):p9(y4),p8(y8)\\n\\n"))
    [1]
    """
    return [len(t) for t in trajectories]


def _vocabulary(trajectories, y, indices) -> StateVocabulary:
    """Fitted on the training split; only its normal runs give the timing statistics."""
    return StateVocabulary.fit([trajectories[i] for i in indices], [int(y[i]) == 0 for i in indices])


def _train_config(config: TeamConfig, tc: TrainConfig) -> TrainConfig:
    """The team detector's epochs, patience and Adam learning rate over the train section's."""
    return dataclasses.replace(tc, epochs=config.epochs, patience=config.patience, lr=config.lr)


def _encode(trajectories, groups, vocab, lengths, model):
    return _batches(trajectories, groups, vocab)


#: the team detector in the shared fit (``train.prepare``).
RECIPE = train.Recipe(_vocabulary, TeamDetector, step_lengths, _encode, _train_config)


def fit(trajectories: Sequence[Trajectory], y: Sequence[int], config: TeamConfig | None = None,
        tc: TrainConfig | None = None, data_split: train.Split | None = None,
        progress: bool | str = False) -> train.TrainResult:
    """Train a team detector on the split of :func:`train.split` (the paper model's split for the
    same seed and fractions); the timing statistics come from the training split's normal runs
    only, so validation and test runs never move them."""
    return train.run(train.prepare(RECIPE, trajectories, y, config or TeamConfig(), tc,
                                   data_split, progress))


def predict(model: TeamDetector, trajectories: Sequence[Trajectory], vocab: StateVocabulary,
            batch_size: int = 256) -> np.ndarray:
    """Probability of *spurious* for each trajectory, in order (batches sorted by steps)."""
    model.eval()
    order = sorted(range(len(trajectories)), key=lambda i: (len(trajectories[i]), i))
    out = np.zeros(len(trajectories))
    with torch.inference_mode():
        for k in range(0, len(order), batch_size):
            g = order[k:k + batch_size]
            b = encode_states([trajectories[i] for i in g], vocab)
            out[g] = torch.sigmoid(model(b)).numpy()
    vocab.warn_unknown()
    return out


def predict_prefixes(model: TeamDetector, trajectories: Sequence[Trajectory],
                     vocab: StateVocabulary, batch_size: int = 256) -> list[np.ndarray]:
    """Probability of *spurious* after every step of each trajectory (one array of its steps
    each, in order): one pass of the GRU per batch, no prefix recomputed; the last entry is
    :func:`predict`'s score of the whole run."""
    model.eval()
    order = sorted(range(len(trajectories)), key=lambda i: (len(trajectories[i]), i))
    out: list[np.ndarray] = [np.zeros(0)] * len(trajectories)
    with torch.inference_mode():
        for k in range(0, len(order), batch_size):
            g = order[k:k + batch_size]
            b = encode_states([trajectories[i] for i in g], vocab)
            p = torch.sigmoid(model.prefix_logits(b)).numpy()                    # (B, T)
            for row, i in enumerate(g):
                out[i] = p[row, :len(trajectories[i])].astype(np.float64)
    vocab.warn_unknown()
    return out


def explain(model: TeamDetector, trajectories: Sequence[Trajectory], vocab: StateVocabulary,
            batch_size: int = 64) -> list[Explanation]:
    """Gradient x input on each step token (as ``attribution.explain`` does for the paper
    model): per step the magnitude of its share in the logit; per robot the share of its own
    features (its place embedding, moved flag, timing residuals) summed over the steps."""
    model.eval()
    captured: dict[str, torch.Tensor] = {}

    def leaf(_module, args):
        captured["x"] = args[0].detach().requires_grad_(True)
        return (captured["x"],)

    d_p, n_r = model.config.place_dim, model.n_robots
    robot_cols = [list(range(i * d_p, (i + 1) * d_p))
                  + [n_r * d_p + j * n_r + i for j in range(len(ROBOT_FEATURES))]
                  for i in range(n_r)]
    out = []
    handle = model.proj.register_forward_pre_hook(leaf)
    try:
        for k in range(0, len(trajectories), batch_size):
            group = trajectories[k:k + batch_size]
            model(encode_states(group, vocab)).sum().backward()
            x = captured["x"]
            share = (x.grad * x).detach()                                       # (B, T, W)
            for i, t in enumerate(group):
                steps = share[i, :len(t)].sum(-1).abs().numpy()
                robots = {r: float(share[i, :len(t)][:, cols].sum(-1).abs().sum())
                          for r, cols in zip(vocab.robots, robot_cols, strict=True)}
                out.append(Explanation(steps, robots))
            model.zero_grad(set_to_none=True)
    finally:
        handle.remove()
    return out


# -- checkpoints -------------------------------------------------------------------------------
def save_checkpoint(path: str | os.PathLike, result: train.TrainResult,
                    tc: TrainConfig | None = None, extra: dict[str, Any] | None = None,
                    replace: bool = False) -> None:
    """Weights, configurations, the state vocabulary (timing statistics included), threshold,
    written atomically (``train.save_checkpoint`` in this family's format)."""
    train.save_checkpoint(path, result, tc, extra, fmt=FORMAT, replace=replace)
