"""LTLf formulas evaluated on many traces at once: the truth value of every subformula at every
position of every trace, by dynamic programming over the formula's syntax tree (docs/design.md §3's
finite-trace semantics, as :func:`nwnlib.ltl.semantics.holds` states it one trace at a time).

The traces are laid end to end on one axis of ``T`` positions (:class:`Positions`); a
subformula's value is a boolean vector of length ``T`` and each operator is a few numpy passes
over it: ``X`` shifts within each trace (false at a trace's last position, ``N`` true there),
``F``/``G`` are suffix counts within each trace, ``a U b`` holds where the next position of ``b``
in the same trace comes before the next position of ``!a``. Linear in the formula's size times
``T``, whatever the number of propositions: unlike the minimal DFA (exponential in the worst
case, and in the alphabet ``2^props``), it scores a large learned conjunction in milliseconds.
The learner's counts (:func:`nwnlib.ltl.learn.confusion`) are this exact semantics; the DFA
monitor stays the detector that names the step where a run left the language.

>>> P = Positions.of([[{"a"}, {"b"}], [{"b"}, {"a"}], [{"a"}, set(), {"b"}]])
>>> satisfied(parse("F(a & X F b)"), P).tolist(), satisfied(parse("a U b"), P).tolist()
([True, False, True], [True, True, False])
"""

from __future__ import annotations

from collections.abc import Collection, Sequence
from dataclasses import dataclass

import numpy as np

from .syntax import (
    Always,
    And,
    Const,
    Eventually,
    Formula,
    Iff,
    Implies,
    Next,
    Not,
    Or,
    Prop,
    Release,
    Until,
    WeakNext,
    parse,
)

__all__ = ["Positions", "satisfied", "values"]


@dataclass(frozen=True)
class Positions:
    """Traces laid end to end: the letters of all positions, and where each trace starts."""

    letters: tuple[frozenset[str], ...]   # (T,) the letter of every position
    starts: np.ndarray                     # (B,) index of each trace's first position
    ends: np.ndarray                       # (B,) index one past each trace's last position
    trace_of: np.ndarray                   # (T,) which trace a position belongs to
    end_of: np.ndarray                     # (T,) one past the last position of its trace

    @staticmethod
    def of(traces: Sequence[Sequence[Collection[str]]]) -> Positions:
        """Lay ``traces`` (non-empty sequences of sets of propositions) end to end.

        >>> Positions.of([[{"a"}], [set(), {"b"}]]).ends.tolist()
        [1, 3]
        """
        lengths = np.array([len(t) for t in traces], dtype=np.int64)    # (B,)
        if (lengths == 0).any():
            raise ValueError(f"trace {int(np.argmax(lengths == 0))} is empty: an LTLf trace "
                             "has at least one position")
        ends = np.cumsum(lengths)                                        # (B,)
        starts = ends - lengths                                          # (B,)
        trace_of = np.repeat(np.arange(len(lengths)), lengths)           # (T,)
        letters = tuple(frozenset(w) for t in traces for w in t)
        return Positions(letters, starts, ends, trace_of, ends[trace_of])

    @property
    def size(self) -> int:
        return len(self.letters)


def _next_true(v: np.ndarray, P: Positions) -> np.ndarray:
    """For every position, the first position at or after it in the same trace where ``v``
    holds; the trace's end where none does."""
    idx = np.where(v, np.arange(P.size), P.size)                         # (T,)
    nxt = np.minimum.accumulate(idx[::-1])[::-1]                         # (T,) over all traces
    return np.minimum(nxt, P.end_of)                                     # (T,) clipped to its own


def values(formula: Formula | str, P: Positions) -> np.ndarray:
    """The truth value of ``formula`` at every position: a ``(T,)`` boolean vector.

    >>> P = Positions.of([[{"a"}, {"a"}, {"b"}]])
    >>> values("G a", P).tolist(), values("X b", P).tolist(), values("N false", P).tolist()
    ([False, False, False], [False, True, False], [False, False, True])
    """
    f = parse(formula) if isinstance(formula, str) else formula
    memo: dict[Formula, np.ndarray] = {}
    last = np.zeros(P.size, dtype=bool)                                  # (T,)
    last[P.ends - 1] = True

    def ev(g: Formula) -> np.ndarray:
        if g in memo:
            return memo[g]
        if isinstance(g, Const):
            out = np.full(P.size, g.value, dtype=bool)
        elif isinstance(g, Prop):
            out = np.fromiter((g.name in w for w in P.letters), dtype=bool, count=P.size)
        elif isinstance(g, Not):
            out = ~ev(g.arg)
        elif isinstance(g, And):
            out = ev(g.left) & ev(g.right)
        elif isinstance(g, Or):
            out = ev(g.left) | ev(g.right)
        elif isinstance(g, Implies):
            out = ~ev(g.left) | ev(g.right)
        elif isinstance(g, Iff):
            out = ev(g.left) == ev(g.right)
        elif isinstance(g, (Next, WeakNext)):
            shifted = np.append(ev(g.arg)[1:], False)                    # (T,)
            out = np.where(last, isinstance(g, WeakNext), shifted)
        elif isinstance(g, Eventually):
            out = _next_true(ev(g.arg), P) < P.end_of
        elif isinstance(g, Always):
            out = _next_true(~ev(g.arg), P) >= P.end_of
        elif isinstance(g, Until):    # b at some j >= i, a on [i, j): b comes before !a
            b, not_a = _next_true(ev(g.right), P), _next_true(~ev(g.left), P)
            out = (b < P.end_of) & (b <= not_a)
        elif isinstance(g, Release):  # a R b = !(!a U !b)
            nb, a = _next_true(~ev(g.right), P), _next_true(ev(g.left), P)
            out = ~((nb < P.end_of) & (nb <= a))
        else:  # pragma: no cover - every node type of syntax.py is above
            raise TypeError(f"cannot evaluate {type(g).__name__}")
        memo[g] = out
        return out

    return ev(f)


def satisfied(formula: Formula | str, traces: Positions | Sequence[Sequence[Collection[str]]]
              ) -> np.ndarray:
    """Whether each trace satisfies ``formula`` (its value at the trace's first position): a
    ``(B,)`` boolean vector, the verdicts :func:`nwnlib.ltl.monitor_batch` gives at the end.

    >>> satisfied("F(y1 & F y2)", [[{"y1"}, {"y2"}], [{"y2"}, {"y1"}]]).tolist()
    [True, False]
    """
    P = traces if isinstance(traces, Positions) else Positions.of(traces)
    if not len(P.starts):
        return np.zeros(0, dtype=bool)
    return values(formula, P)[P.starts]                                  # (B,)
