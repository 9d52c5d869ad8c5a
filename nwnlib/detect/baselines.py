"""Cheap baselines beside the Transformer (issue "Detection"): bag-of-transitions features with
logistic regression (scikit-learn), and the exact LTLf monitor used as a classifier.

The features of a trajectory are the counts of each directed move, the counts of each label
entered and left, the number of steps, of actions, and of actions per step size k, and the mean
duration of each directed move relative to that move's mean over the training split (so slow or
fast robots show). The monitor baseline labels a trajectory spurious iff its observation trace
(``trajlog.observations``) violates the normal mission.
"""

from __future__ import annotations

from collections import Counter, defaultdict
from collections.abc import Sequence

import numpy as np

from .. import ltl
from ..data.trajlog import Trajectory, observations

__all__ = ["BagOfTransitions", "monitor_predict"]


class BagOfTransitions:
    """Logistic regression on bag-of-transitions features.

    >>> from nwnlib.data.trajlog import loads
    >>> t = loads("r1(5):p9(y4),p6(y3)\\n\\nr1(9):p9(y4),p8(y8)\\n\\n")
    >>> BagOfTransitions(seed=0).fit(t * 5, [0, 1] * 5).predict_proba(t).round(1).tolist()
    [0.0, 1.0]
    """

    def __init__(self, seed: int = 0, c: float = 1.0):
        self.seed, self.c = seed, c

    def features(self, trajectories: Sequence[Trajectory]) -> list[dict[str, float]]:
        rows = []
        for t in trajectories:
            f: Counter = Counter()
            dur: dict[str, list[float]] = defaultdict(list)
            for step in t:
                f[f"k={len(step)}"] += 1
                for a in step:
                    move = f"p{a.p_start}->p{a.p_end}"
                    f[move] += 1
                    for y in a.y_end - a.y_start:
                        f[f"+{y}"] += 1
                    for y in a.y_start - a.y_end:
                        f[f"-{y}"] += 1
                    dur[move].append(float(a.duration))
            f["steps"] = len(t)
            f["actions"] = sum(len(s) for s in t)
            row = dict(f)
            for move, xs in dur.items():
                row[f"t:{move}"] = float(np.mean(xs)) / self.move_mean.get(move, float(np.mean(xs)))
            rows.append(row)
        return rows

    def fit(self, trajectories: Sequence[Trajectory], y: Sequence[int]) -> BagOfTransitions:
        from sklearn.feature_extraction import DictVectorizer
        from sklearn.linear_model import LogisticRegression
        from sklearn.pipeline import make_pipeline
        from sklearn.preprocessing import StandardScaler

        sums: dict[str, list[float]] = defaultdict(list)
        for t in trajectories:
            for step in t:
                for a in step:
                    sums[f"p{a.p_start}->p{a.p_end}"].append(float(a.duration))
        self.move_mean = {m: float(np.mean(xs)) for m, xs in sums.items()}
        self.model = make_pipeline(DictVectorizer(sparse=False), StandardScaler(),
                                   LogisticRegression(C=self.c, max_iter=5000,
                                                      random_state=self.seed))
        self.model.fit(self.features(trajectories), list(y))
        return self

    def predict_proba(self, trajectories: Sequence[Trajectory]) -> np.ndarray:
        """Probability of *spurious* for each trajectory."""
        return self.model.predict_proba(self.features(trajectories))[:, 1]


def monitor_predict(trajectories: Sequence[Trajectory], mission: ltl.Formula | str,
                    start: dict[int, frozenset[str]], semantics: str = "post") -> np.ndarray:
    """1.0 where the trajectory violates ``mission`` (the exact monitor), else 0.0.

    >>> from nwnlib.data.trajlog import loads
    >>> t = loads("r1(5):p9(y4),p6(y3)\\n\\nr1(6):p9(y4),p8(y8)\\n\\n")
    >>> monitor_predict(t, "F y8", {1: frozenset({"y4"})}).tolist()
    [1.0, 0.0]
    """
    dfa = ltl.to_dfa(mission)
    verdicts = ltl.monitor_batch(dfa, [observations(t, start, semantics) for t in trajectories])
    return (~verdicts.satisfied).astype(float)
