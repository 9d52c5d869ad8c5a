"""State tokens of a trajectory: the team's configuration and the timing after each step (the
``team`` detector's input; issue "A learned detector that sees the team's state").

The paper's tokens (``encoding.py``) are one per *action*: a robot that waits appears in no
token, so "three robots at y3, y4 and y5 in the same step" needs every waiting robot's place
carried over, and a duration is a raw angle. Here there is one token per *step*, holding:

* the place of every robot of the team after the step (ids, looked up in a learned embedding by
  the model), waiting robots carried over: a robot's place before its first move is the start
  of that move (a robot that never moves is at its most frequent start in the training runs);
* which robots moved; the labels observed after the step (every robot's place) and the labels
  entered (the movers' destinations) — with the previous token's, both observation semantics;
* the occupancy of every place (robots there / team size): crowding is visible;
* each mover's **timing residual** ``z = (log t - mu_move) / sigma_move`` with ``mu, sigma``
  fitted on the *normal* runs of the training split (0 and an unknown flag for a move never seen
  there), and per robot the running ``sum z / sqrt(k)`` over its ``k`` moves so far: one slow
  robot stands out.

The :class:`StateVocabulary` (team, places with their labels, default starts, per-move
log-duration statistics) is fitted on the training split and saved in the checkpoint. A robot or
place it does not know is an error naming the trajectory and step (its team and map are fixed).

>>> from nwnlib.data.trajlog import loads
>>> runs = loads("r1(5):p9(y4),p6(y3)\\nr2(6):p9(y4),p8(y8)\\n\\nr2(6):p9(y4),p8(y8)\\n\\n")
>>> v = StateVocabulary.fit(runs, normal=[True, True])
>>> places, feats = state_features(runs[0], v)
>>> [[v.place_ids[i - 1] for i in row] for row in places.tolist()]   # r1, r2 after each step
[[6, 9], [6, 8]]
"""

from __future__ import annotations

import math
import warnings
from collections import Counter, defaultdict
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from ..base.order import natural_key
from ..data.trajlog import Trajectory

__all__ = ["ROBOT_FEATURES", "StateBatch", "StateTracker", "StateVocabulary", "encode_states",
           "feature_layout", "feature_width", "state_features"]

#: the per-robot blocks of a step token's features, in order, one column per robot slot each:
#: moved, timing residual z, running sum of z, unknown move (the rest: :func:`feature_layout`).
ROBOT_FEATURES = ("moved", "z", "run", "unknown")


@dataclass
class StateVocabulary:
    """The team (robot ids, slot order), the places (id order; index 0 is padding) with their
    labels, each robot's default start, and per directed move the mean and spread of the
    log-durations of the training split's normal runs (``moves``; ``sigma`` the pooled spread
    where a move has fewer than 3 samples)."""

    robots: tuple[int, ...]
    place_ids: tuple[int, ...]
    place_labels: dict[int, frozenset[str]]
    labels: tuple[str, ...]
    default_start: dict[int, int]
    moves: dict[tuple[int, int], tuple[float, float]]
    sigma: float
    unknown: Counter = field(default_factory=Counter)

    @staticmethod
    def fit(trajectories: Sequence[Trajectory], normal: Sequence[bool]) -> StateVocabulary:
        """Fit on the training split; ``normal[i]``: trajectory ``i`` is a normal run (only
        those give the timing statistics)."""
        if len(trajectories) != len(normal):
            raise ValueError(f"{len(trajectories)} trajectories but {len(normal)} normal flags")
        robots, labels = set(), set()
        place_labels: dict[int, frozenset[str]] = {}
        starts: dict[int, Counter] = defaultdict(Counter)
        logs: dict[tuple[int, int], list[float]] = defaultdict(list)
        for traj, ok in zip(trajectories, normal, strict=True):
            first: dict[int, int] = {}
            for step in traj:
                for a in step:
                    robots.add(a.robot)
                    place_labels.setdefault(a.p_start, a.y_start)
                    place_labels.setdefault(a.p_end, a.y_end)
                    labels |= a.y_start | a.y_end
                    first.setdefault(a.robot, a.p_start)
                    if ok:
                        logs[(a.p_start, a.p_end)].append(math.log(max(float(a.duration), 1e-3)))
            for r, p in first.items():
                starts[r][p] += 1
        if not robots:
            raise ValueError("cannot fit a state vocabulary on no actions")
        moves, resid = {}, []
        for mv, xs in logs.items():
            mu = float(np.mean(xs))
            moves[mv] = (mu, float(np.std(xs)) if len(xs) >= 3 else math.nan)
            resid += [x - mu for x in xs] if len(xs) >= 3 else []
        pooled = float(np.std(resid)) if len(resid) >= 3 else 0.1
        pooled = max(pooled, 1e-3)
        moves = {mv: (mu, max(sd, 1e-3) if not math.isnan(sd) else pooled)
                 for mv, (mu, sd) in moves.items()}
        return StateVocabulary(tuple(sorted(robots)), tuple(sorted(place_labels)), place_labels,
                               tuple(sorted(labels, key=natural_key)),
                               {r: c.most_common(1)[0][0] for r, c in starts.items()},
                               moves, pooled)

    @property
    def n_robots(self) -> int:
        return len(self.robots)

    @property
    def n_places(self) -> int:
        return len(self.place_ids)

    def to_dict(self) -> dict[str, Any]:
        """Plain data for a checkpoint (loadable with ``torch.load(weights_only=True)``)."""
        return {"robots": list(self.robots), "place_ids": list(self.place_ids),
                "place_labels": [[p, sorted(ys)] for p, ys in self.place_labels.items()],
                "labels": list(self.labels),
                "default_start": [[r, p] for r, p in self.default_start.items()],
                "moves": [[a, b, mu, sd] for (a, b), (mu, sd) in self.moves.items()],
                "sigma": self.sigma}

    @staticmethod
    def from_dict(d: dict[str, Any]) -> StateVocabulary:
        return StateVocabulary(tuple(int(r) for r in d["robots"]),
                               tuple(int(p) for p in d["place_ids"]),
                               {int(p): frozenset(ys) for p, ys in d["place_labels"]},
                               tuple(d["labels"]),
                               {int(r): int(p) for r, p in d["default_start"]},
                               {(int(a), int(b)): (float(mu), float(sd)) for a, b, mu, sd in d["moves"]},
                               float(d["sigma"]))

    def warn_unknown(self) -> None:
        if self.unknown:
            warnings.warn("moves unseen in the training runs (timing residual 0): " + ", ".join(
                f"{m} ({n} time{'s' if n > 1 else ''})" for m, n in self.unknown.items()),
                stacklevel=2)
            self.unknown.clear()


def feature_layout(v: StateVocabulary) -> dict[str, slice]:
    """The named column blocks of a step token's features, in order: the
    :data:`ROBOT_FEATURES` (one column per robot slot each), the labels ``observed`` and
    ``entered`` (one per label), the ``occupancy`` of every place.

    >>> from nwnlib.data.trajlog import loads
    >>> v = StateVocabulary.fit(loads("r1(5):p9(y4),p6(y3)\\n"), [True])
    >>> {k: (b.start, b.stop) for k, b in feature_layout(v).items()}["observed"]
    (4, 6)
    """
    n_l = len(v.labels)
    widths = [*((k, v.n_robots) for k in ROBOT_FEATURES), ("observed", n_l), ("entered", n_l),
              ("occupancy", v.n_places)]
    out, at = {}, 0
    for name, w in widths:
        out[name] = slice(at, at + w)
        at += w
    return out


def feature_width(v: StateVocabulary) -> int:
    """Numeric features per step token (:func:`feature_layout`): moved, z, running z, unknown
    move (per robot), labels observed and entered, occupancy per place.

    >>> from nwnlib.data.trajlog import loads
    >>> v = StateVocabulary.fit(loads("r1(5):p9(y4),p6(y3)\\n"), [True])
    >>> v.n_robots, len(v.labels), v.n_places, feature_width(v)   # 4*1 + 2*2 + 2
    (1, 2, 2, 10)
    """
    return feature_layout(v)["occupancy"].stop


def state_features(traj: Trajectory, v: StateVocabulary, index: int = 0
                   ) -> tuple[np.ndarray, np.ndarray]:
    """``(places (T, R) int64, features (T, feature_width) float32)`` of one trajectory:
    place ids are 1-based indices into ``v.place_ids`` (0: padding)."""
    here = {r: v.default_start.get(r, v.place_ids[0]) for r in v.robots}
    seen: set[int] = set()
    for step in traj:   # each robot's place before its first move
        for a in step:
            if a.robot not in seen and a.robot in here:
                seen.add(a.robot)
                here[a.robot] = a.p_start
    tracker = StateTracker(v, here, index)
    t = len(traj)
    places = np.zeros((t, v.n_robots), dtype=np.int64)                        # (T, R)
    feats = np.zeros((t, feature_width(v)), dtype=np.float32)                  # (T, F)
    for k, step in enumerate(traj):
        tracker.feed(step, places[k], feats[k])
    return places, feats


class StateTracker:
    """The step tokens of one run, one step at a time (``nwn watch`` reads runs as they
    happen; :func:`state_features` is this over a whole run): ``here`` is every robot's place
    before the run (robot id -> place id; :func:`state_features` takes each robot's first move's
    start, online it is the environment's start)."""

    def __init__(self, v: StateVocabulary, here: dict[int, int], index: int = 0):
        self.v, self.index, self.k = v, index, 0
        self.slot = {r: i for i, r in enumerate(v.robots)}
        self.pidx = {p: i for i, p in enumerate(v.place_ids)}
        self.lidx = {y: i for i, y in enumerate(v.labels)}
        lay = feature_layout(v)
        self.o_moved, self.o_z, self.o_run, self.o_unk = (lay[k].start for k in ROBOT_FEATURES)
        self.o_obs, self.o_ent, self.o_occ = (lay["observed"].start, lay["entered"].start,
                                              lay["occupancy"].start)
        self.width = lay["occupancy"].stop
        self.here = [here.get(r, v.default_start.get(r, v.place_ids[0])) for r in v.robots]
        self.zsum, self.count = np.zeros(v.n_robots), np.zeros(v.n_robots)

    def feed(self, step, places: np.ndarray | None = None, row: np.ndarray | None = None
             ) -> tuple[np.ndarray, np.ndarray]:
        """The next step's ``(places (R,), features (F,))``, written into ``places`` and
        ``row`` when given (zeros); an unknown robot or place is an error naming the step."""
        v, k, slot, pidx, lidx = self.v, self.k, self.slot, self.pidx, self.lidx
        for a in step:
            if a.robot not in slot:
                raise ValueError(f"trajectory {self.index}, step {k}: robot r{a.robot} is not in "
                                 f"the detector's team ({', '.join(f'r{r}' for r in v.robots)})")
            for p in (a.p_start, a.p_end):
                if p not in pidx:
                    raise ValueError(f"trajectory {self.index}, step {k}: place p{p} (move "
                                     f"p{a.p_start} -> p{a.p_end} of r{a.robot}) is not a place "
                                     f"of the detector's map ({v.n_places} places)")
        if places is None:
            places = np.zeros(v.n_robots, dtype=np.int64)                      # (R,)
        if row is None:
            row = np.zeros(self.width, dtype=np.float32)                       # (F,)
        here, zsum, count, n_r = self.here, self.zsum, self.count, v.n_robots
        for a in step:
            i = slot[a.robot]
            here[i] = a.p_end
            row[self.o_moved + i] = 1.0
            stats = v.moves.get((a.p_start, a.p_end))
            if stats is None:
                row[self.o_unk + i] = 1.0
                v.unknown[f"p{a.p_start}->p{a.p_end}"] += 1
            else:
                z = (math.log(max(float(a.duration), 1e-3)) - stats[0]) / stats[1]
                row[self.o_z + i] = z
                zsum[i] += z
                count[i] += 1
            for y in a.y_end:
                if y in lidx:
                    row[self.o_ent + lidx[y]] = 1.0
        row[self.o_run:self.o_run + n_r] = zsum / np.sqrt(np.maximum(count, 1))
        for i, p in enumerate(here):
            places[i] = pidx[p] + 1
            row[self.o_occ + pidx[p]] += 1.0 / n_r
            for y in v.place_labels.get(p, ()):
                if y in lidx:
                    row[self.o_obs + lidx[y]] = 1.0
        self.k += 1
        return places, row


@dataclass(frozen=True)
class StateBatch:
    """Padded step tokens of a batch: ``places (B, T, R)``, ``feats (B, T, F)``, ``mask (B, T)``
    and ``lengths (B,)``."""

    places: torch.Tensor
    feats: torch.Tensor
    mask: torch.Tensor
    lengths: torch.Tensor


def encode_states(trajectories: Sequence[Trajectory], v: StateVocabulary,
                  first_index: int = 0) -> StateBatch:
    """The step tokens of ``trajectories``, padded to the longest (every run has a step)."""
    parts = [state_features(t, v, first_index + i) for i, t in enumerate(trajectories)]
    lengths = [len(p) for p, _ in parts]
    if not lengths or min(lengths) == 0:
        raise ValueError("every trajectory needs at least one step")
    b, t, r, f = len(parts), max(lengths), v.n_robots, feature_width(v)
    places = np.zeros((b, t, r), dtype=np.int64)                            # (B, T, R)
    feats = np.zeros((b, t, f), dtype=np.float32)                           # (B, T, F)
    for i, (p, x) in enumerate(parts):
        places[i, :len(p)] = p
        feats[i, :len(x)] = x
    lens = torch.tensor(lengths)
    mask = torch.arange(t)[None, :] < lens[:, None]                         # (B, T)
    return StateBatch(torch.from_numpy(places), torch.from_numpy(feats), mask, lens)
