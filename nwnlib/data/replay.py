"""Replay validator: is each logged trajectory a run of the NWN model? (docs/design.md §4, §5)

Every step of a trajectory must be an enabled macro-transition of the system net of the given
environment and mission, without the dead-end guidance: each action moves a robot along its
robot net from its current place, the log's labels are the environment's, no robot moves twice
in a step, capacities hold and no trap of the mission's DFA is entered (all under the chosen
observation semantics). A trajectory is *accepted* when every step is legal and the run ends in
an accepting state. Steps after the mission is first satisfied are legal (the authors' Büchi
automata allow them) unless ``strict_end``.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from .. import ltl
from ..core.env import Environment
from ..core.nwn import Move, Semantics, State, SystemNet
from .trajlog import Trajectory

__all__ = ["ReplayResult", "replay", "replay_one"]


@dataclass(frozen=True)
class ReplayResult:
    """Verdict on one trajectory; ``first_illegal_step`` is 0-based, -1 when every step is legal."""

    index: int
    accepted: bool
    first_illegal_step: int
    reason: str
    observations: tuple[frozenset[str], ...] = ()


def _moves(net: SystemNet, env: Environment, state: State, step, robot_index) -> list[Move] | str:
    moves = []
    for a in step:
        r = robot_index.get(a.robot)
        if r is None:
            return f"unknown robot r{a.robot} (team: {', '.join(f'r{x.id}' for x in env.robots)})"
        src, dst = f"p{a.p_start}", f"p{a.p_end}"
        for place, labels, which in ((src, a.y_start, "start"), (dst, a.y_end, "end")):
            if place not in env.place_labels:
                return f"r{a.robot}: unknown {which} place {place}"
            if labels != env.labels(place):
                return (f"r{a.robot}: the log labels {place} {{{','.join(sorted(labels))}}}, the "
                        f"environment {{{','.join(sorted(env.labels(place)))}}}")
        moves.append(Move(r, src, dst))
    return moves


def replay_one(net: SystemNet, trajectory: Trajectory, index: int = 0,
               strict_end: bool = False) -> ReplayResult:
    """Replay one trajectory on ``net`` (built with ``guided=False``)."""
    env = net.env
    robot_index = {r.id: i for i, r in enumerate(env.robots)}
    state = net.initial_state()
    observations = []
    for i, step in enumerate(trajectory):
        if strict_end and net.is_final(state):
            return ReplayResult(index, False, i, "the run goes on after the mission is satisfied",
                                tuple(observations))
        moves = _moves(net, env, state, step, robot_index)
        if isinstance(moves, str):
            return ReplayResult(index, False, i, moves, tuple(observations))
        why = net.check(state, moves, guided=False)
        if why is not None:
            return ReplayResult(index, False, i, why, tuple(observations))
        state, fired = net.fire(state, moves, check=False)
        observations.append(fired.observation)
    if not trajectory:
        return ReplayResult(index, False, 0, "empty trajectory")
    if not net.is_final(state):
        return ReplayResult(index, False, -1, f"ends in q{state.q}, not an accepting state",
                            tuple(observations))
    return ReplayResult(index, True, -1, "", tuple(observations))


def replay(env: Environment, mission: ltl.DFA | ltl.Formula | str,
           trajectories: Iterable[Trajectory], semantics: Semantics = "post",
           strict_end: bool = False) -> list[ReplayResult]:
    """Replay every trajectory; one :class:`ReplayResult` each, in order.

    >>> from nwnlib.core.env import load
    >>> from nwnlib.data.trajlog import loads
    >>> log = "r1(5):p9(y4),p6(y3)\\nr1(9):p6(y3),p3(y1)\\nr1(8):p3(y1),p4(y2)-r2(5):p9(y4),p6(y3)\\n\\n"
    >>> [r.accepted for r in replay(load("shopping_mall"), "F(y1 & F(y2 & F y3))", loads(log))]
    [True]
    """
    net = SystemNet(env, mission, semantics=semantics, guided=False)
    return [replay_one(net, t, i, strict_end) for i, t in enumerate(trajectories)]


def to_csv_rows(results: Sequence[ReplayResult]) -> list[str]:
    """CSV lines ``index,accepted,first_illegal_step,reason`` (reason quoted when needed)."""
    import csv
    import io

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["index", "accepted", "first_illegal_step", "reason"])
    for r in results:
        w.writerow([r.index, int(r.accepted), r.first_illegal_step, r.reason])
    return buf.getvalue().splitlines()
