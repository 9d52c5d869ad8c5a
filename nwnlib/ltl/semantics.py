"""The direct LTLf semantics on a finite trace: the reference oracle (docs/design.md §3).

A trace is w = w_1 ... w_n, n >= 1, each w_i a set of proposition names. At position i:
``X φ`` needs a next position where φ holds; ``N φ`` holds at the last position or where φ holds
next; ``φ U ψ``: ψ at some j >= i and φ at every k in [i, j); ``φ R ψ`` = ¬(¬φ U ¬ψ);
``F φ`` = true U φ; ``G φ`` = ¬F¬φ. This module evaluates those definitions literally (with a memo
per subformula and position), so it is slow but obviously right; the DFA is checked against it.
"""

from __future__ import annotations

from collections.abc import Collection, Sequence
from functools import cache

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

__all__ = ["holds", "check_trace"]


def check_trace(trace: Sequence[Collection[str]]) -> tuple[frozenset[str], ...]:
    """The trace as a tuple of frozensets; an empty trace is an error (LTLf traces have n >= 1)."""
    if isinstance(trace, str):
        raise TypeError("a trace is a sequence of sets of propositions, not a string")
    for i, w in enumerate(trace):
        if isinstance(w, str):
            raise TypeError(f"trace[{i}] is the string {w!r}; give a set of propositions, "
                            f"e.g. {{{w!r}}}")
    letters = tuple(frozenset(w) for w in trace)
    if not letters:
        raise ValueError("an LTLf trace needs at least one position (got an empty trace)")
    for i, w in enumerate(letters):
        for p in w:
            if not isinstance(p, str):
                raise TypeError(f"trace[{i}] holds {p!r}; propositions are strings")
    return letters


def holds(formula: Formula | str, trace: Sequence[Collection[str]], i: int = 0) -> bool:
    """Whether ``trace`` satisfies ``formula`` at position ``i`` (0-based; the whole trace by default).

    >>> f = "F(y1 & F(y2 & F y3))"
    >>> holds(f, [{"y4"}, {"y1"}, {"y3"}, {"y2"}, {"y3"}]), holds(f, [{"y1"}, {"y3"}, {"y2"}])
    (True, False)
    """
    f = parse(formula) if isinstance(formula, str) else formula
    w = check_trace(trace)
    n = len(w)
    if not 0 <= i < n:
        raise IndexError(f"position {i} outside the trace of length {n}")

    @cache
    def sat(g: Formula, k: int) -> bool:
        if isinstance(g, Const):
            return g.value
        if isinstance(g, Prop):
            return g.name in w[k]
        if isinstance(g, Not):
            return not sat(g.arg, k)
        if isinstance(g, And):
            return sat(g.left, k) and sat(g.right, k)
        if isinstance(g, Or):
            return sat(g.left, k) or sat(g.right, k)
        if isinstance(g, Implies):
            return (not sat(g.left, k)) or sat(g.right, k)
        if isinstance(g, Iff):
            return sat(g.left, k) == sat(g.right, k)
        if isinstance(g, Next):
            return k + 1 < n and sat(g.arg, k + 1)
        if isinstance(g, WeakNext):
            return k + 1 == n or sat(g.arg, k + 1)
        if isinstance(g, Until):
            return any(sat(g.right, j) and all(sat(g.left, m) for m in range(k, j))
                       for j in range(k, n))
        if isinstance(g, Release):
            return all(sat(g.right, j) or any(sat(g.left, m) for m in range(k, j))
                       for j in range(k, n))
        if isinstance(g, Eventually):
            return any(sat(g.arg, j) for j in range(k, n))
        if isinstance(g, Always):
            return all(sat(g.arg, j) for j in range(k, n))
        raise TypeError(f"not a formula: {g!r}")  # pragma: no cover

    return sat(f, i)
