"""Online detection's ground truth and delays (beyond the paper: the paper scores whole runs).

An online detector (``nwn watch``, :mod:`nwnlib.detect.online`) raises at most one alarm per run
at a 1-based step k: after the run's k-th step, the k-th letter of its observation trace. Its
ground truth is each run's *earliest detectable step* (:func:`earliest_steps`):

* a normal run (label 0): 0, nothing to detect;
* a spurious run of a mission case: the first step after which no continuation satisfies the
  normal mission (its minimal DFA is in a trap, :func:`nwnlib.ltl.condemned_at`; LTLf,
  docs/design.md §3), or the run's length when no prefix is condemned (only its end shows it);
* a spurious run of the ``low_level`` case: the generator's record, ``violation_step + 1`` (the
  first step in which the anomalous robot moves with its altered profile; for ``crowding`` the
  first step after which a place exceeds its nominal capacity).

:func:`delay_metrics` scores the alarms against it: catches, false alarms, and the delay in steps
and in robot-seconds (the summed durations of every action between the earliest step and the
alarm).
"""

from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence
from typing import Any

import numpy as np

from .. import ltl
from ..data.cases import CASES
from ..data.mine import environment_of, start_labels
from ..data.trajlog import Trajectory, observations

__all__ = ["delay_metrics", "delay_seconds", "earliest_of_dataset", "earliest_steps"]

KINDS = ("mission", "low_level")


def _column(labels: Any, name: str, n: int) -> list[Any] | None:
    """Column ``name`` of a DataFrame or of a sequence of dict rows; None if it lacks it."""
    if hasattr(labels, "columns"):
        return list(labels[name]) if name in labels.columns else None
    rows = list(labels)
    if len(rows) != n:
        raise ValueError(f"expected {n} label rows (one per trajectory), got {len(rows)}")
    if not all(name in r for r in rows):
        return None
    return [r[name] for r in rows]


def earliest_steps(trajectories: Sequence[Trajectory], labels: Any, kind: str,
                   mission: ltl.DFA | ltl.Formula | str | None = None,
                   start: Mapping[int, Collection[str]] | None = None,
                   semantics: str = "post") -> np.ndarray:
    """The earliest detectable 1-based step of every run, int64 ``(N,)`` (module docstring).

    ``labels``: dict rows or a DataFrame with ``label`` (and, for ``low_level``,
    ``violation_step``); ``mission``: the normal mission (mission cases); ``start``: robot id ->
    the labels of its start place (:func:`nwnlib.data.mine.start_labels`).

    >>> from nwnlib.data.trajlog import loads
    >>> runs = loads("r1(1):p1(y1),p2(y2)\\nr1(1):p2(y2),p6(y6)\\nr1(1):p6(y6),p5(y5)\\n\\n"
    ...              "r1(1):p1(y1),p2(y2)\\n")
    >>> rows = [{"label": 1, "violation_step": 1}, {"label": 0, "violation_step": -1}]
    >>> earliest_steps(runs, rows, "mission", "G !y6", {1: {"y1"}}).tolist()
    [2, 0]
    """
    if kind not in KINDS:
        raise ValueError(f"kind: expected one of {', '.join(KINDS)}, got {kind!r}")
    n = len(trajectories)
    y = _column(labels, "label", n)
    if y is None or len(y) != n:
        raise ValueError(f"labels: expected a 'label' column with {n} rows")
    spurious = [i for i, v in enumerate(y) if int(v) == 1]
    out = np.zeros(n, dtype=np.int64)
    if kind == "low_level":
        at = _column(labels, "violation_step", n)
        index = _column(labels, "index", n) or list(range(n))
        for i in spurious:
            if at is None or int(at[i]) < 0:
                raise ValueError(f"run {i} (index {index[i]}): a spurious low_level run needs its "
                                 "violation_step (the generator's record), got "
                                 f"{None if at is None else at[i]}")
            out[i] = int(at[i]) + 1
        return out
    if mission is None or start is None:
        raise ValueError("a mission case needs the normal mission and the start labels")
    dfa = mission if isinstance(mission, ltl.DFA) else ltl.to_dfa(mission)
    first = {r: frozenset(s) for r, s in start.items()}
    traces = [observations(trajectories[i], first, semantics) for i in spurious]
    if traces:
        at = ltl.condemned_codes(dfa, *ltl.encode_traces(dfa, traces))
        lengths = np.array([len(t) for t in traces], dtype=np.int64)
        out[spurious] = np.where(at >= 0, at + 1, lengths)
    return out


def earliest_of_dataset(dataset: Any, env: Any = None) -> np.ndarray:
    """:func:`earliest_steps` of a dataset (read or generated): the case kind, the normal
    mission, the semantics and the team's start from its ``meta``; ``env`` as in
    :func:`nwnlib.data.mine.environment_of` (given, it overrides ``meta``'s ``team_start``).

    >>> import pandas as pd
    >>> from nwnlib.data.trajlog import Dataset, loads
    >>> meta = {"kind": "mission", "missions": {"normal": "F y5 & G !y6"}, "semantics": "post"}
    >>> d = Dataset(loads("r1(1):p9(y4),p6(y3)\\n"), pd.DataFrame({"label": [1]}), meta)
    >>> earliest_of_dataset(d).tolist()
    [1]
    """
    meta = dataset.meta or {}
    kind = meta.get("kind")
    if kind is None:
        case = CASES.get(meta.get("case", ""))
        if case is None:
            raise ValueError("meta.json: neither 'kind' nor a known 'case' says the case kind")
        kind = case.kind
    if kind == "low_level":
        return earliest_steps(dataset.trajectories, dataset.labels, kind)
    mission = (meta.get("missions") or {}).get("normal")
    if mission is None:
        raise ValueError("meta.json: a mission case needs 'missions': {'normal': ...}")
    e = environment_of(env, meta)
    start = start_labels(e, meta.get("team_start") if env is None else None)
    return earliest_steps(dataset.trajectories, dataset.labels, kind, mission, start,
                          meta.get("semantics") or "post")


def delay_seconds(trajectory: Trajectory, earliest: int, alarm: int) -> float:
    """The robot-seconds from the earliest step to the alarm step (1-based): the summed durations
    of every action in steps ``earliest+1 .. alarm``; minus those of ``alarm+1 .. earliest`` for
    an early alarm.

    >>> from nwnlib.data.trajlog import loads
    >>> t = loads("r1(2):p1(y1),p2(y2)\\nr1(3):p2(y2),p3(y3)-r2(4):p1(y1),p2(y2)\\n")[0]
    >>> delay_seconds(t, 1, 2), delay_seconds(t, 2, 1), delay_seconds(t, 2, 2)
    (7.0, -7.0, 0.0)
    """
    lo, hi = sorted((earliest, alarm))
    total = float(sum(a.duration for step in trajectory[lo:hi] for a in step))
    return total if alarm >= earliest else -total


def delay_metrics(alarms: Sequence[int], earliest: Sequence[int], y: Sequence[int],
                  trajectories: Sequence[Trajectory]) -> dict[str, Any]:
    """Alarms (1-based step per run, 0 = none) against the earliest steps and labels ``y``:
    counts, shares and delays (steps and robot-seconds, over caught runs; an early alarm is
    caught with a negative delay). Undefined values are None.

    >>> from nwnlib.data.trajlog import loads
    >>> runs = loads("r1(2):p1(y1),p2(y2)\\nr1(3):p2(y2),p3(y3)\\n\\nr1(1):p1(y1),p2(y2)\\n")
    >>> m = delay_metrics([2, 1], [1, 0], [1, 0], runs)
    >>> m["caught"], m["false_alarms"], m["median_delay_steps"], m["median_delay_s"]
    (1, 1, 1.0, 3.0)
    """
    alarms, earliest, y = (np.asarray(v, dtype=np.int64).reshape(-1)
                           for v in (alarms, earliest, y))
    n = len(trajectories)
    if not len(alarms) == len(earliest) == len(y) == n:
        raise ValueError(f"alarms, earliest, y and trajectories: expected one per run, got "
                         f"{len(alarms)}, {len(earliest)}, {len(y)} and {n}")
    for i in range(n):
        if not 0 <= alarms[i] <= len(trajectories[i]):
            raise ValueError(f"run {i}: alarm step {alarms[i]} outside 0..{len(trajectories[i])}")
        if y[i] == 1 and not 1 <= earliest[i] <= len(trajectories[i]):
            raise ValueError(f"run {i}: a spurious run's earliest step {earliest[i]} is outside "
                             f"1..{len(trajectories[i])}")
    spurious, normal, alarmed = y == 1, y == 0, alarms > 0
    caught = np.flatnonzero(spurious & alarmed)
    steps = (alarms[caught] - earliest[caught]).astype(float)
    secs = np.array([delay_seconds(trajectories[i], int(earliest[i]), int(alarms[i]))
                     for i in caught], dtype=float)

    def share(k: int, of: int) -> float | None:
        return k / of if of else None

    def stat(v: np.ndarray, q: float) -> float | None:
        return float(np.percentile(v, q)) if len(v) else None

    n_exact = int((steps == 0).sum())
    n_false = int((normal & alarmed).sum())
    return {"spurious": int(spurious.sum()), "normal": int(normal.sum()), "caught": len(caught),
            "caught_share": share(len(caught), int(spurious.sum())),
            "false_alarms": n_false, "false_alarms_per_run": share(n_false, int(normal.sum())),
            "early": int((steps < 0).sum()), "exact": n_exact,
            "exact_share": share(n_exact, len(caught)),
            "median_delay_steps": float(np.median(steps)) if len(steps) else None,
            "p90_delay_steps": stat(steps, 90),
            "median_delay_s": float(np.median(secs)) if len(secs) else None,
            "p90_delay_s": stat(secs, 90)}
