"""The likelihood-ratio reference of the low-level case (paper §IV-A's execution anomalies,
docs/design.md §8): how well *any* detector can separate its normal and anomalous runs.

The generator (``generate.py``) times every action by a sample of its move's duration table and
gives one robot of an anomalous run the slow or fast profile table (``slow``/``fast`` from the
first move, ``slowdown`` after its first 1–3), or raises the places' capacities (``crowding``).
Given a run's log, this module scores it with what the generator knows:

* crowding — a place holds more robots than its nominal capacity after a step: impossible in a
  normal run (the normal net enforces the capacities), so the run is spurious for certain;
* timing — the likelihood ratio of the durations under "anomalous" against "every robot
  nominal": a mixture over the configured variants alike (``crowding`` contributes nothing to
  a run that is not crowded), the robot uniform over those that move, ``slowdown``'s change
  point uniform over 1–3 moves; each move's durations log-normal with the mean and spread of
  the logarithms of its table's samples.

The Bayes decision (log-ratio ≥ 0, equal priors) then needs no fitted threshold. The log-normal
smooths the tables: the generator draws from finitely many samples, so the exact likelihood
would tell the profiles apart by their sample values alone, which no physical detector could;
the smoothed ratio is the reference for a detector that treats durations as measurements.

>>> from nwnlib.data.trajlog import loads
>>> from nwnlib.data.durations import DurationTable, MoveDurations
>>> nominal = DurationTable.from_moves([MoveDurations.of(9, 6, [4.5, 5.0, 5.5])])
>>> slow = DurationTable.from_moves([MoveDurations.of(9, 6, [7.0, 7.5, 8.0])])
>>> o = LikelihoodRatio(nominal, {"slow": slow}, {1: 9}, {9: 2, 6: 2}, ("slow",))
>>> [round(o.log_ratio(t), 1) for t in loads("r1(5):p9(y4),p6(y3)\\n\\nr1(7.5):p9(y4),p6(y3)\\n")]
[-27.0, 12.8]
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping, Sequence

import numpy as np

from ..core.env import Environment
from ..data.durations import DurationTable
from ..data.trajlog import Action, Trajectory

__all__ = ["LikelihoodRatio", "capacities", "log_duration"]

TIMING_VARIANTS = ("slow", "fast", "slowdown")
SLOWDOWN_AFTER = (1, 2, 3)   # the generator's ``rng.randint(1, 3)`` nominal moves before it


def capacities(env: Environment, nominal_capacity: int, start_capacity: int) -> dict[int, int]:
    """The normal runs' place capacities by log place id (as ``generate`` sets them).

    >>> from nwnlib.core.env import load
    >>> capacities(load("shopping_mall"), 2, 4)[9]
    4
    """
    at_start = Counter(r.start for r in env.robots)
    return {env.place_id(q): (max(start_capacity, at_start[q]) if q in at_start else nominal_capacity)
            for q in env.places}


def _log_normal(table: DurationTable) -> dict[tuple[int, int], tuple[float, float]]:
    out = {}
    for key, m in table.moves.items():
        logs = np.log(np.maximum(np.asarray(m.samples, dtype=float), 1e-9))
        out[key] = (float(logs.mean()), max(float(logs.std()), 1e-3))   # a constant move: 0.1 %
    return out


def _logpdf(x: float, mu: float, sd: float) -> float:
    return -0.5 * ((x - mu) / sd) ** 2 - math.log(sd)   # the common -log(sqrt(2 pi) x) cancels


def _logsumexp(xs: Sequence[float]) -> float:
    top = max(xs)
    return top + math.log(sum(math.exp(x - top) for x in xs)) if top > -math.inf else top


def log_duration(a: Action) -> float:
    """The natural log of a move's duration; a logged 0 s move stays finite (log 1e-9).

    >>> from nwnlib.data.trajlog import loads
    >>> round(log_duration(loads("r1(5):p9(y4),p6(y3)\\n")[0][0][0]), 4)
    1.6094
    """
    return math.log(max(float(a.duration), 1e-9))


class LikelihoodRatio:
    """Scores of the module docstring: ``nominal`` and ``profiles`` (``{"slow": t, "fast": t}``)
    are the generator's duration tables, ``start`` each robot's first place and ``capacity``
    the nominal capacity of each place (log ids), ``variants`` the anomalies generated."""

    def __init__(self, nominal: DurationTable, profiles: Mapping[str, DurationTable],
                 start: Mapping[int, int], capacity: Mapping[int, int], variants: Sequence[str]):
        unknown = [v for v in variants if v not in (*TIMING_VARIANTS, "crowding")]
        if unknown:
            raise ValueError(f"variants: expected some of slow, fast, slowdown, crowding, got {unknown}")
        self.n_variants = len(variants)   # a crowding run is always crowded: ratio 0 otherwise
        self.variants = tuple(v for v in variants if v in TIMING_VARIANTS)
        need = {"fast" if v == "fast" else "slow" for v in self.variants}
        missing = sorted(need - set(profiles))
        if missing:
            raise ValueError(f"profiles: the variants {list(self.variants)} need the tables {missing}")
        self.nominal = _log_normal(nominal)
        self.profiles = {k: _log_normal(t) for k, t in profiles.items() if k in need}
        self.start, self.capacity = dict(start), dict(capacity)

    def crowded(self, trajectory: Trajectory) -> bool:
        """Whether a place holds more robots than its nominal capacity after some step."""
        where = dict(self.start)
        for step in trajectory:
            for a in step:
                where[a.robot] = a.p_end
            occ = Counter(where.values())
            if any(occ[a.p_end] > self.capacity.get(a.p_end, math.inf) for a in step):
                return True
        return False

    def _ratios(self, trajectory: Trajectory) -> dict[int, dict[str, list[float]]]:
        """Per robot, per profile: the log-likelihood ratio of each of its moves, in order."""
        out: dict[int, dict[str, list[float]]] = {}
        for step in trajectory:
            for a in step:
                key = (a.p_start, a.p_end)
                if key not in self.nominal:
                    raise ValueError(f"move p{a.p_start} -> p{a.p_end} of robot r{a.robot} is not "
                                     "in the duration tables")
                x = log_duration(a)
                base = _logpdf(x, *self.nominal[key])
                r = out.setdefault(a.robot, {k: [] for k in self.profiles})
                for k, table in self.profiles.items():
                    r[k].append(_logpdf(x, *table[key]) - base)
        return out

    def log_ratio(self, trajectory: Trajectory) -> float:
        """log P(run | one robot anomalous) - log P(run | nominal); +inf if :meth:`crowded`."""
        if self.crowded(trajectory):
            return math.inf
        per_robot = self._ratios(trajectory)
        parts = []
        for v in self.variants:
            table = "fast" if v == "fast" else "slow"
            cands = []   # log ratios of the (robot, change point) choices of this variant
            for r in per_robot.values():
                xs = r[table]
                for k in (SLOWDOWN_AFTER if v == "slowdown" else (0,)):
                    if len(xs) > k:   # the generator keeps only runs where the anomaly shows
                        cands.append(sum(xs[k:]))
            if cands:
                parts.append(_logsumexp(cands) - math.log(len(cands)) - math.log(self.n_variants))
        return _logsumexp(parts) if parts else -math.inf

    def scores(self, trajectories: Sequence[Trajectory]) -> np.ndarray:
        """:meth:`log_ratio` of each trajectory."""
        return np.array([self.log_ratio(t) for t in trajectories])
