"""Action-token encoding of trajectories (paper §III-D, docs/design.md §6).

One token per action, in log order. The token of the paper is::

    [robot-ID embedding 32 | start-place embedding 32 | end-place embedding 32 (one shared table)
     | label transition in {-1, 0, 1}^N_reg (-1 origin labels, +1 destination labels, 0 both/none)
     | duration angle (sin θ, cos θ), θ = 2π·log(t+1)/log(t_max+1)
     | sinusoidal embedding 32 of the step (log line) index]

140 wide for N_reg = 10. The embeddings are parameters of the model (``model.py``); this module
turns trajectories into the integer ids and numeric fields they are looked up from, padded per
batch with a mask. The :class:`Vocabulary` (robots, places, labels, t_max) is fitted on the
training split; ids unseen there map to the reserved index 0 and are counted in ``unknown``
(a warning, never a crash and never a real id). Labels unseen in training have no coordinate:
they are counted and left out.

Ablation encodings (paper Table "Embedding Methods"): ``onehot`` (one-hot robot and place fields
instead of learned embeddings) and ``raw`` (the numeric fields as they are: robot id, place ids,
label ids, duration, step).
"""

from __future__ import annotations

import math
import warnings
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from ..data.trajlog import Trajectory

__all__ = ["EMBED", "TOKEN_LAYOUT", "Batch", "Vocabulary", "duration_angle", "encode", "sinusoidal",
           "token_layout", "token_width"]

EMBED = 32  # width of the robot, place and step embeddings


def token_layout(n_labels: int) -> dict[str, slice]:
    """The named fields of a token, in order (the paper's layout; docs/design.md §6).

    >>> {k: (s.start, s.stop) for k, s in token_layout(10).items()}["duration"]
    (106, 108)
    """
    widths = [("robot", EMBED), ("p_start", EMBED), ("p_end", EMBED), ("labels", n_labels),
              ("duration", 2), ("step", EMBED)]
    out, at = {}, 0
    for name, w in widths:
        out[name] = slice(at, at + w)
        at += w
    return out


TOKEN_LAYOUT = token_layout(10)  # the ShoppingMall's 10 labels: 140 wide


def token_width(n_labels: int, encoding: str = "learned", n_robots: int = 0,
                n_places: int = 0) -> int:
    """Width of a token for ``n_labels`` labels under ``encoding`` (the model's projection
    input; ``learned``: :func:`token_layout`'s, 140 for 10 labels). ``onehot`` needs the
    vocabulary's ``n_robots`` and ``n_places`` (each one-hot with the unknown id).

    >>> token_width(10), token_width(3, "onehot", n_robots=1, n_places=3), token_width(3, "raw")
    (140, 47, 7)
    """
    if encoding == "learned":   # robot, start and end place embeddings; labels; sin/cos; step
        return list(token_layout(n_labels).values())[-1].stop
    if encoding == "onehot":    # the ids one-hot, unknown included
        return n_robots + 1 + 2 * (n_places + 1) + n_labels + 2 + EMBED
    if encoding == "raw":       # robot id, place ids, label ids, duration, step
        return 1 + 2 + 2 + 1 + 1
    raise ValueError(f"unknown encoding {encoding!r} (learned, onehot, raw)")


def sinusoidal(index: torch.Tensor, dim: int = EMBED) -> torch.Tensor:
    """Sinusoidal embedding ``(..., dim)`` of integer positions ``(...)`` (Vaswani et al.)."""
    half = torch.arange(0, dim, 2, dtype=torch.float32, device=index.device)
    freq = torch.exp(-math.log(10000.0) * half / dim)                             # (dim/2,)
    angle = index.to(torch.float32)[..., None] * freq                            # (..., dim/2)
    return torch.stack([angle.sin(), angle.cos()], dim=-1).flatten(-2)           # (..., dim)


@dataclass
class Vocabulary:
    """Robots, places and labels seen in training (index 0 is reserved for unknown ids), and
    t_max, the largest training duration."""

    robots: dict[int, int]
    places: dict[int, int]
    labels: dict[str, int]
    t_max: float
    unknown: Counter = field(default_factory=Counter)   # kind -> how many (robot, place, label)
    unseen: dict[str, set] = field(default_factory=dict, compare=False)   # kind -> the ids

    @staticmethod
    def fit(trajectories: Sequence[Trajectory]) -> Vocabulary:
        """Fit on the training split."""
        robots, places, labels, t_max = set(), set(), set(), 0.0
        for traj in trajectories:
            for step in traj:
                for a in step:
                    robots.add(a.robot)
                    places.update((a.p_start, a.p_end))
                    labels.update(a.y_start | a.y_end)
                    t_max = max(t_max, float(a.duration))
        if not robots:
            raise ValueError("cannot fit a vocabulary on no actions")
        from ..base.order import natural_key

        return Vocabulary({r: i + 1 for i, r in enumerate(sorted(robots))},
                          {p: i + 1 for i, p in enumerate(sorted(places))},
                          {y: i for i, y in enumerate(sorted(labels, key=natural_key))},
                          max(t_max, 1e-6))

    def to_dict(self) -> dict[str, Any]:
        """Plain data for a checkpoint (loadable with ``torch.load(weights_only=True)``)."""
        return {"robots": [[k, v] for k, v in self.robots.items()],
                "places": [[k, v] for k, v in self.places.items()],
                "labels": [[k, v] for k, v in self.labels.items()], "t_max": self.t_max}

    @staticmethod
    def from_dict(d: dict[str, Any]) -> Vocabulary:
        return Vocabulary({int(k): int(v) for k, v in d["robots"]},
                          {int(k): int(v) for k, v in d["places"]},
                          {str(k): int(v) for k, v in d["labels"]}, float(d["t_max"]))

    @property
    def n_labels(self) -> int:
        return len(self.labels)

    def warn_unknown(self) -> None:
        """Emit one warning with the counts of unknown robots, places and labels, and reset."""
        if self.unknown:
            from ..base.order import natural_key

            def ids(kind: str) -> str:
                return ", ".join(sorted(self.unseen.get(kind, ()), key=natural_key))
            warnings.warn("ids unseen in training were encoded as unknown: " + "; ".join(
                f"{k}s {ids(k)} ({n} time{'s' if n > 1 else ''})"
                for k, n in sorted(self.unknown.items())), stacklevel=2)
            self.unknown.clear()
            self.unseen.clear()


@dataclass
class Batch:
    """A padded batch: integer ids and numeric fields per token, the mask of real tokens."""

    robot: torch.Tensor      # (B, L) long, 0 = unknown / padding
    p_start: torch.Tensor    # (B, L) long
    p_end: torch.Tensor      # (B, L) long
    labels: torch.Tensor     # (B, L, N_reg) float in {-1, 0, 1}
    duration: torch.Tensor   # (B, L) float, seconds
    step: torch.Tensor       # (B, L) long, the log line of the action
    mask: torch.Tensor       # (B, L) bool, True for real tokens
    robot_raw: torch.Tensor  # (B, L) float: the ids as written (for the raw ablation)
    place_raw: torch.Tensor  # (B, L, 2) float
    label_raw: torch.Tensor  # (B, L, 2) float: a numeric id of the start and end labels

    def __len__(self) -> int:
        return self.robot.shape[0]


def encode(trajectories: Sequence[Trajectory], vocab: Vocabulary) -> Batch:
    """Encode trajectories into one padded batch (tokens in log order).

    >>> from nwnlib.data.trajlog import loads
    >>> t = loads("r1(5):p9(y4),p6(y3)-r2(6):p9(y4),p8(y8)\\nr1(9):p6(y3),p3(y1)\\n")
    >>> b = encode(t, Vocabulary.fit(t)); b.robot.shape, b.mask.tolist(), b.step.tolist()
    (torch.Size([1, 3]), [[True, True, True]], [[0, 0, 1]])
    """
    n = len(trajectories)
    lengths = [sum(len(s) for s in t) for t in trajectories]
    if n == 0 or min(lengths) == 0:
        raise ValueError("every trajectory needs at least one action")
    width = max(lengths)
    k = vocab.n_labels
    # one pass over the actions into flat arrays, then whole-array writes (per-field numpy
    # scalar stores were most of inference's Python time); label sets are encoded once per
    # distinct (origin labels, destination labels) pair
    robots, places, pairs = vocab.robots, vocab.places, {}
    acts = [a for traj in trajectories for actions in traj for a in actions]
    ids = np.array([(robots.get(a.robot, 0), places.get(a.p_start, 0), places.get(a.p_end, 0),
                     pairs.setdefault((a.y_start, a.y_end), len(pairs)), a.robot, a.p_start,
                     a.p_end) for a in acts], np.int64).reshape(-1, 7)          # (N, 7)
    steps = np.array([s for traj in trajectories for s, actions in enumerate(traj)
                      for _ in actions], np.int64)                              # (N,)
    rows = np.concatenate([np.arange(length) + b * width for b, length in enumerate(lengths)])
    unknown = vocab.unknown
    # label transitions: -1 at the origin's labels, +1 at the destination's (both: 0)
    table = np.zeros((len(pairs), k), np.float32)                               # (P, N_reg)
    missing = np.zeros(len(pairs), np.int64)
    numbers = np.zeros((len(pairs), 2), np.float32)
    for (ys, ye), p in pairs.items():
        for labels, sign in ((ys, -1.0), (ye, 1.0)):
            for y in labels:
                i = vocab.labels.get(y)
                if i is None:
                    missing[p] += 1
                else:
                    table[p, i] += sign
        numbers[p] = (_label_number(ys), _label_number(ye))
    counts = (("robot", int((ids[:, 0] == 0).sum())),
              ("place", int((ids[:, 1] == 0).sum() + (ids[:, 2] == 0).sum())),
              ("label", int(missing[ids[:, 3]].sum())))
    for key, count in counts:
        if count:
            unknown[key] += count
    if unknown:   # which ids, for the warning
        seen = vocab.unseen
        seen.setdefault("robot", set()).update(f"r{r}" for r in ids[ids[:, 0] == 0, 4].tolist())
        seen.setdefault("place", set()).update(
            f"p{q}" for q in ids[ids[:, 1] == 0, 5].tolist() + ids[ids[:, 2] == 0, 6].tolist())
        seen.setdefault("label", set()).update(
            y for pair in pairs for y in (*pair[0], *pair[1]) if y not in vocab.labels)

    def field(values, dtype, shape=()) -> np.ndarray:
        out = np.zeros((n * width, *shape), dtype)
        out[rows] = values
        return out.reshape(n, width, *shape)

    robot, ps, pe = field(ids[:, 0], np.int64), field(ids[:, 1], np.int64), field(ids[:, 2], np.int64)
    lab = field(table[ids[:, 3]], np.float32, (k,))
    dur = field(np.array([a.duration for a in acts], np.float32), np.float32)
    step = field(steps, np.int64)
    mask = field(True, bool)
    r_raw = field(ids[:, 4], np.float32)
    p_raw = field(ids[:, 5:7], np.float32, (2,))
    y_raw = field(numbers[ids[:, 3]], np.float32, (2,))
    return Batch(torch.from_numpy(robot), torch.from_numpy(ps), torch.from_numpy(pe),
                 torch.from_numpy(lab), torch.from_numpy(dur), torch.from_numpy(step),
                 torch.from_numpy(mask), torch.from_numpy(r_raw), torch.from_numpy(p_raw),
                 torch.from_numpy(y_raw))


def _label_number(labels: frozenset[str]) -> float:
    """The raw ablation's numeric label id: the digits of the (first) label, ``y5`` -> 5."""
    digits = "".join(ch for ch in min(labels) if ch.isdigit()) if labels else ""
    return float(digits) if digits else 0.0


def duration_angle(duration: torch.Tensor, t_max: float) -> torch.Tensor:
    """``(sin θ, cos θ)`` ``(..., 2)`` of durations ``(...)``, θ = 2π log(t+1) / log(t_max+1)."""
    theta = 2 * math.pi * torch.log1p(duration.clamp_min(0)) / math.log1p(t_max)
    return torch.stack([theta.sin(), theta.cos()], dim=-1)
