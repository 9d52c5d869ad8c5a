"""Localising a mission violation with the exact monitor: which step, which robots (beyond the
paper: its §V names the missing localisation).

For a trajectory that violates the mission, :func:`monitor_blame` finds the first step at which
the mission's minimal DFA enters a trap (``decided_at`` of the monitor) and the robots whose
moves in that step made the guard false: the minimal sets of movers whose moves, undone (the robot
stays where it was), keep the DFA out of the trap. When the DFA never enters a trap (missions such
as sequentiality have none), only the end of the run decides: the blamed step is the last one and
no robot is singled out.

This is a torch-free leaf over ``ltl`` and ``trajlog`` (docs/design.md §10: the monitor baseline and
localisation come in through them).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

from .. import ltl
from ..data.trajlog import Action, Trajectory, observations

__all__ = ["Blame", "monitor_blame", "step_observation"]


@dataclass(frozen=True)
class Blame:
    """``kind``: ``"trap"`` (the DFA enters a trap at ``step``), ``"end"`` (the run ends
    unsatisfied without a trap; ``step`` is the last step) or ``"none"`` (satisfied; ``step``
    -1). ``robots``: ids of the robots in the minimal sets of movers to blame (sorted)."""

    kind: str
    step: int
    robots: tuple[int, ...]


def step_observation(before: dict[int, frozenset[str]], step: Sequence[Action],
                     semantics: str, undone: frozenset[int] = frozenset()) -> frozenset[str]:
    """The observation of ``step`` from the labels of every robot's place ``before`` it, with
    the moves of the robots in ``undone`` taken back (they stay where they were).

    >>> from nwnlib.data.trajlog import loads
    >>> step = loads("r1(5):p9(y4),p6(y3)-r2(6):p9(y4),p8(y8)\\n")[0][0]
    >>> before = {1: frozenset({"y4"}), 2: frozenset({"y4"})}
    >>> sorted(step_observation(before, step, "post"))
    ['y3', 'y8']
    >>> sorted(step_observation(before, step, "post", undone=frozenset({2})))
    ['y3', 'y4']
    """
    moved = [a for a in step if a.robot not in undone]
    if semantics == "renew":
        return frozenset().union(*before.values(), *(a.y_end for a in moved))
    where = dict(before)
    for a in moved:
        where[a.robot] = a.y_end
    return frozenset().union(*where.values())


def monitor_blame(mission: ltl.DFA | ltl.Formula | str, trajectory: Trajectory,
                  start: dict[int, frozenset[str]], semantics: str = "post") -> Blame:
    """Where and by whom ``trajectory`` violates ``mission`` (see the module docstring).

    >>> from nwnlib.data.trajlog import loads
    >>> t = loads("r1(5):p9(y4),p6(y3)\\nr1(6):p6(y3),p5(y7)-r2(6):p9(y4),p10(y10)\\n")[0]
    >>> monitor_blame("F(y1 & F(y2 & F y3)) & G !y10", t, {1: frozenset({"y4"}), 2: frozenset({"y4"})})
    Blame(kind='trap', step=1, robots=(2,))
    """
    dfa = mission if isinstance(mission, ltl.DFA) else ltl.to_dfa(mission)
    trace = observations(trajectory, start, semantics)
    states = dfa.run(trace)
    if not states:
        raise ValueError("an empty trajectory has no verdict")
    if states[-1] in dfa.accepting:
        return Blame("none", -1, ())
    k = next((i for i, s in enumerate(states) if s in dfa.traps), None)
    if k is None:
        return Blame("end", len(states) - 1, ())
    q = dfa.initial if k == 0 else states[k - 1]
    before = dict(start)
    for step in trajectory[:k]:
        for a in step:
            before[a.robot] = a.y_end
    movers = sorted({a.robot for a in trajectory[k]})
    for size in range(1, len(movers) + 1):
        found = [set(s) for s in itertools.combinations(movers, size)
                 if dfa.table[q][dfa.code(step_observation(before, trajectory[k], semantics,
                                                           frozenset(s)))] not in dfa.traps]
        if found:
            return Blame("trap", k, tuple(sorted(set().union(*found))))
    # no undoing of this step's moves avoids the trap: the robots standing still caused it
    return Blame("trap", k, ())
