"""Online detection: the alarm while a run happens, at the earliest step, with a witness
(``nwn watch``; beyond the paper, whose detectors judge finished runs).

A run is judged after each of its steps: step ``k`` (1-based) is the ``k``-th letter of its
observation trace (docs/design.md §4, as ``nwn mine`` builds it from the environment's start).
Each detector raises at most one alarm per run:

* ``monitor`` / ``mined`` — the exact monitor of a formula (the mission, or the one ``nwn mine``
  learned, docs/design.md §3): the alarm comes after the first step after which no continuation
  can satisfy the formula (its minimal DFA is in a trap, :func:`nwnlib.ltl.condemned_at`), never
  before; a run that ends unsatisfied without that gets its alarm at its end. The witness names
  the violated part of the formula (the top-level conjuncts condemned first, else the whole
  formula), the prefix's letters over that part's propositions, and the robots whose moves in the
  alarm step made it (:func:`nwnlib.detect.localise.monitor_blame`).
  :class:`Monitors` steps every formula at once: a run's state is every robot's labels as a bit
  mask and the DFAs' states, numbered as met, so a step costs a few dictionary lookups.
* ``team`` / ``paper`` — a learned detector's probability of *spurious* after every step,
  against a threshold chosen on the normal runs of a validation set for a rate of false alarms
  per normal run (:func:`prefix_threshold`). The team detector's GRU carries its state from step
  to step (:meth:`TeamDetector.step`; over a stored run one pass gives every prefix); the paper's
  Transformer has no such state and scores every prefix anew (the baseline). The witness: score,
  threshold, and the step and robot its attribution (gradient x input on the alarm's prefix)
  points at.

The engine that feeds them a stream's events and prints their alarms is
:mod:`nwnlib.detect.watch`.

>>> from nwnlib.core.env import load
>>> from nwnlib.data.trajlog import loads
>>> m = Monitors({"monitor": "G !y10"}, load("shopping_mall"))
>>> runs = loads("r1(5):p9(y4),p6(y3)\\nr2(6):p9(y4),p10(y10)\\nr2(6):p10(y10),p9(y4)\\n")
>>> [a.as_dict() for a in m.judge(runs)[0]]   # doctest: +NORMALIZE_WHITESPACE
[{'run': 0, 'step': 2, 'detector': 'monitor', 'robots': ['r2'],
  'witness': {'violated': 'G !y10', 'reason': 'trap', 'trace': [[], ['y10']]}}]
"""

from __future__ import annotations

import functools
import json
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import ltl
from ..base.order import natural_key
from ..core.env import Environment
from ..data.trajlog import Step, Trajectory, observations
from .localise import monitor_blame

__all__ = ["DETECTORS", "Alarm", "Learned", "Monitors", "mask_bits", "mined_formula",
           "prefix_threshold", "validation_normal_runs"]

#: the detectors' names in the JSON lines, in the order their alarms of one step are listed.
DETECTORS = ("monitor", "mined", "team", "paper")


@dataclass(frozen=True)
class Alarm:
    """One alarm: ``run`` (0-based index in the source), ``step`` (1-based: raised after the
    run's ``step``-th step), the detector, the robots it points at (log ids), the witness."""

    run: int
    step: int
    detector: str
    robots: tuple[int, ...]
    witness: dict[str, Any]

    def as_dict(self) -> dict[str, Any]:
        """The alarm's JSON line (robots written as the log writes them, ``r2``)."""
        return {"run": self.run, "step": self.step, "detector": self.detector,
                "robots": [f"r{r}" for r in self.robots], "witness": self.witness}


def _conjuncts(f: ltl.Formula) -> list[ltl.Formula]:
    return [*_conjuncts(f.left), *_conjuncts(f.right)] if isinstance(f, ltl.And) else [f]


class Monitors:
    """The exact monitors of named formulas (``{"monitor": mission, "mined": learned}``) over the
    runs of a team in ``env`` (its start places; ``semantics`` post or renew). A run's state is
    every robot's labels as a bit mask over the formulas' propositions and the DFAs' states
    (numbered as met); a step costs a few dictionary lookups."""

    def __init__(self, formulas: Mapping[str, ltl.Formula | str], env: Environment,
                 semantics: str = "post", start: Mapping[int, frozenset[str]] | None = None):
        if semantics not in ("post", "renew"):
            raise ValueError(f"--semantics: expected post or renew, got {semantics!r}")
        unknown = [n for n in formulas if n not in DETECTORS[:2]]
        if unknown or not formulas:
            raise ValueError(f"monitors are named {DETECTORS[:2]}, got {list(formulas)}")
        self.names = tuple(formulas)
        self.formulas = tuple(ltl.parse(f) if isinstance(f, str) else f for f in formulas.values())
        self.dfas = tuple(ltl.to_dfa(f) for f in self.formulas)
        self.env, self.semantics = env, semantics
        self.start = dict(start) if start else {r.id: env.labels(r.start) for r in env.robots}
        self.robots = tuple(sorted(self.start))
        self.slot = {r: i for i, r in enumerate(self.robots)}
        self.labels = frozenset(env.label_set)
        self.props = tuple(sorted({p for d in self.dfas for p in d.props}, key=natural_key))
        bit = {p: 1 << i for i, p in enumerate(self.props)}
        self._bit = bit
        # each DFA's letter code of a mask over all the formulas' propositions
        self._codes = [[sum(1 << i for i, p in enumerate(d.props) if m & bit[p])
                        for m in range(1 << len(self.props))] for d in self.dfas]
        self.masks: dict[frozenset[str], int] = {}   # a place's labels -> mask
        self._ids: dict[tuple[int, ...], int] = {}
        self._states: list[tuple[int, ...]] = []     # id -> the DFAs' states
        self.trapped: list[int] = []                 # id -> bit j: formula j condemned
        self.rejecting: list[int] = []               # id -> bit j: formula j unsatisfied
        self.next: dict[tuple[int, int], int] = {}   # (id, letter mask) -> id
        self.initial = self._intern(tuple(d.initial for d in self.dfas))
        # the witnesses' parts: each formula's top-level conjuncts with their automata
        self._parts = [[(c, ltl.to_dfa(c)) for c in _conjuncts(f)] for f in self.formulas]
        self._violations: dict[tuple[int, tuple[int, ...]], tuple[str, frozenset[str]]] = {}
        self.where0 = [self.mask(self.start[r]) for r in self.robots]

    def mask(self, labels: frozenset[str]) -> int:
        """The bit mask of a place's labels (an error for a label the environment lacks)."""
        m = self.masks.get(labels)
        if m is None:
            bad = labels - self.labels
            if bad:
                raise ValueError(f"labels {', '.join(sorted(bad))} are not labels of "
                                 f"environment {self.env.name!r}")
            m = self.masks[labels] = sum(self._bit.get(y, 0) for y in labels)
        return m

    def _intern(self, states: tuple[int, ...]) -> int:
        i = self._ids.get(states)
        if i is None:
            i = self._ids[states] = len(self._states)
            self._states.append(states)
            pairs = list(enumerate(zip(self.dfas, states, strict=True)))
            self.trapped.append(sum(1 << j for j, (d, q) in pairs if q in d.traps))
            self.rejecting.append(sum(1 << j for j, (d, q) in pairs if q not in d.accepting))
        return i

    def _next(self, state: int, letter: int) -> int:
        states = tuple(d.table[q][codes[letter]] for d, q, codes in
                       zip(self.dfas, self._states[state], self._codes, strict=True))
        nxt = self.next[(state, letter)] = self._intern(states)
        return nxt

    def advance(self, state: int, where: list[int], step: Step) -> int:
        """The state after ``step``; ``where`` (every robot's mask) is updated in place. An
        unknown robot or label is an error (the caller names the line)."""
        slot, masks = self.slot, self.masks
        if self.semantics == "renew":
            letter = 0
            for m in where:
                letter |= m
        for a in step:
            i = slot.get(a.robot)
            if i is None:
                raise ValueError(f"robot r{a.robot} is not in the team of environment "
                                 f"{self.env.name!r} ({', '.join(f'r{r}' for r in self.robots)})")
            m = masks.get(a.y_end)
            where[i] = self.mask(a.y_end) if m is None else m
            if a.y_start not in masks:
                self.mask(a.y_start)
            if self.semantics == "renew":
                letter |= where[i]
        if self.semantics == "post":
            letter = 0
            for m in where:
                letter |= m
        nxt = self.next.get((state, letter))
        return self._next(state, letter) if nxt is None else nxt

    def alarm(self, run: int, j: int, steps: Trajectory, reason: str) -> Alarm:
        """The alarm of formula ``j`` after the prefix ``steps`` (``reason``: trap or end)."""
        dfa = self.dfas[j]
        trace = observations(steps, self.start, self.semantics)
        parts = self._parts[j]
        if len(parts) > 1 and reason == "trap":
            bad = tuple(i for i, (_, d) in enumerate(parts) if ltl.condemned_at(d, trace) is not None)
        elif len(parts) > 1:
            bad = tuple(i for i, (_, d) in enumerate(parts) if not d.accepts(trace))
        else:
            bad = ()
        text, keep = self._violated(j, bad)
        robots = monitor_blame(dfa, steps, self.start, self.semantics).robots \
            if reason == "trap" else ()
        return Alarm(run, len(steps), self.names[j], robots,
                     {"violated": text, "reason": reason,
                      "trace": [sorted(w & keep, key=natural_key) for w in trace]})

    def _violated(self, j: int, bad: tuple[int, ...]) -> tuple[str, frozenset[str]]:
        """The text and propositions of formula ``j``'s conjuncts ``bad`` (all: the formula)."""
        key = (j, bad)
        hit = self._violations.get(key)
        if hit is None:
            parts = self._parts[j]
            f = (functools.reduce(ltl.And, (parts[i][0] for i in bad)) if bad
                 else self.formulas[j])
            hit = self._violations[key] = (str(f), frozenset(ltl.to_dfa(f).props))
        return hit

    def judge(self, runs: Iterable[Trajectory]) -> list[list[Alarm]]:
        """The alarms of every run of a list, in step order (as a stream gives them)."""
        out = []
        for i, run in enumerate(runs):
            state, where, raised, alarms = self.initial, list(self.where0), 0, []
            for k, step in enumerate(run, 1):
                state = self.advance(state, where, step)
                new = self.trapped[state] & ~raised
                if new:
                    raised |= new
                    alarms += [self.alarm(i, j, run[:k], "trap") for j in mask_bits(new)]
            alarms += [self.alarm(i, j, run, "end")
                       for j in mask_bits(self.rejecting[state] & ~raised)]
            out.append(alarms)
        return out


def mask_bits(mask: int) -> list[int]:
    """The indices of the bits set in ``mask``, lowest first.

    >>> mask_bits(0b1010)
    [1, 3]
    """
    return [j for j in range(mask.bit_length()) if mask >> j & 1]


def prefix_threshold(normal_scores: Sequence[np.ndarray], false_alarms: float = 0.01) -> float:
    """The lowest threshold at which at most ``false_alarms`` of the normal runs ever reach it
    (a run's alarm comes at its first prefix scoring at least the threshold): the
    ``floor(false_alarms * n) + 1``-th highest per-run maximum, nudged above it.

    >>> runs = [np.array([0.1, 0.3]), np.array([0.2, 0.9]), np.array([0.5])]
    >>> t = prefix_threshold(runs, 0.34); 0.5 < t <= 0.5 + 1e-12    # one of three may alarm
    True
    """
    if not 0 <= false_alarms < 1:
        raise ValueError(f"--false-alarms: expected a share in [0, 1), got {false_alarms}")
    peaks = np.sort([float(np.max(s)) for s in normal_scores if len(s)])[::-1]
    if not len(peaks):
        raise ValueError("no normal run to choose the threshold on")
    k = math.floor(false_alarms * len(peaks) + 1e-9)
    return float(np.nextafter(peaks[k], np.inf)) if k < len(peaks) else 0.0


def mined_formula(path: str | os.PathLike) -> ltl.Formula:
    """The formula of a file ``nwn mine`` wrote (its ``formula`` key); an error names the file.

    >>> import json, tempfile, os; f = os.path.join(tempfile.mkdtemp(), "m.json")
    >>> _ = open(f, "w").write(json.dumps({"formula": "G !y10", "train": {}}))
    >>> str(mined_formula(f))
    'G !y10'
    """
    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"--mined {path}: not a JSON file nwn mine wrote ({exc})") from None
    if not isinstance(data, dict) or not isinstance(data.get("formula"), str):
        raise ValueError(f"--mined {path}: key 'formula': expected the learned formula (a "
                         "string), as nwn mine writes it")
    try:
        return ltl.parse(data["formula"])
    except ltl.LTLSyntaxError as exc:
        raise ValueError(f"--mined {path}: key 'formula': {exc}") from None


def validation_normal_runs(detector, data) -> tuple[list[Trajectory], str]:
    """The normal runs of dataset ``data`` on which to choose a detector's threshold, and where
    they come from: the validation split the detector was trained with, when its checkpoint
    says it was trained on this dataset (the same hash); else all the normal runs of ``data``."""
    from . import train

    extra = detector.checkpoint.get("extra", {})
    tc = detector.checkpoint.get("train_config", {})
    y = data.y
    if extra.get("dataset_hash") == train.dataset_hash(data.trajectories) and tc:
        sp = train.split(data.trajectories, y, tc.get("seed", 0), tc.get("val_fraction", 0.1),
                         tc.get("test_fraction", 0.1))
        if [int(i) for i in extra.get("test_indices", sp.test)] == list(sp.test):
            return ([data.trajectories[i] for i in sp.val if y[i] == 0],
                    "of the checkpoint's validation split")
    return [t for t, v in zip(data.trajectories, y, strict=True) if v == 0], "of the directory"


class Learned:
    """A learned detector online: ``detector`` (a :class:`nwnlib.detect.detectors.Loaded`),
    the alarm ``threshold`` on its prefix scores, the team's start places (robot id -> place
    id) for the team detector's step tokens."""

    def __init__(self, detector, threshold: float, start: Mapping[int, int]):
        self.detector, self.threshold, self.start = detector, float(threshold), dict(start)
        self.name = detector.family
        if self.name not in DETECTORS[2:]:
            raise ValueError(f"no online form for detector family {self.name!r}")

    def prefix_scores(self, runs: Sequence[Trajectory]) -> list[np.ndarray]:
        """Probability after every step of each run: the team detector's GRU once over each
        run; the paper model on every prefix."""
        if self.name == "team":
            from .team import predict_prefixes

            return predict_prefixes(self.detector.model, runs, self.detector.vocab)
        cuts = [(i, k) for i, r in enumerate(runs) for k in range(1, len(r) + 1)]
        p = self.detector.predict([runs[i][:k] for i, k in cuts]) if cuts else np.zeros(0)
        out = [np.zeros(len(r)) for r in runs]
        for (i, k), s in zip(cuts, p, strict=True):
            out[i][k - 1] = s
        return out

    def begin(self) -> Any:
        """The state of a new run (step by step: :meth:`feed`)."""
        if self.name == "team":
            from .state import StateTracker

            return [StateTracker(self.detector.vocab, self.start), None]
        return []

    def feed(self, carry: Any, step: Step) -> float:
        """The score after one more step of the run of ``carry``."""
        if self.name == "team":
            import torch

            tracker, state = carry
            places, feats = tracker.feed(step)
            with torch.inference_mode():
                logit, carry[1] = self.detector.model.step(torch.from_numpy(places)[None],
                                                           torch.from_numpy(feats)[None], state)
            return float(torch.sigmoid(logit)[0])
        carry.append(step)
        return float(self.detector.predict([tuple(carry)])[0])

    def alarm(self, run: int, steps: Trajectory, score: float, explanation=None) -> Alarm:
        """The alarm after the prefix ``steps`` with its attribution's step and robot."""
        e = explanation or self.detector.explain([steps])[0]
        return Alarm(run, len(steps), self.name, (e.robot,),
                     {"score": round(score, 6), "threshold": round(self.threshold, 6),
                      "step": e.step + 1, "robot": f"r{e.robot}"})

    def first_alarms(self, runs: Sequence[Trajectory], indices: Sequence[int] | None = None
                     ) -> list[Alarm | None]:
        """The alarm of each run of a list (None: none), from :meth:`prefix_scores`; the alarms'
        prefixes are explained in one batch. ``indices``: the runs' indices in their source
        (their positions in ``runs`` when not given)."""
        hits = []
        for i, (run, s) in enumerate(zip(runs, self.prefix_scores(runs), strict=True)):
            k = np.flatnonzero(s >= self.threshold)
            if len(k):
                hits.append((i, run[:k[0] + 1], float(s[k[0]])))
        explained = self.detector.explain([p for _, p, _ in hits]) if hits else []
        out: list[Alarm | None] = [None] * len(runs)
        for (i, prefix, score), e in zip(hits, explained, strict=True):
            out[i] = self.alarm(i if indices is None else indices[i], prefix, score, e)
        return out
