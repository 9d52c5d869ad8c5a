"""Language equivalence of two LTLf formulas: the product of their minimal DFAs.

Two formulas are equivalent when every (non-empty) trace satisfies both or neither. The product
is explored breadth-first over pairs of states; its letters are pairs of guard cubes that agree
on their shared propositions, so formulas over different propositions compare without
enumerating 2^AP. The first pair of states whose verdicts differ gives a shortest
counterexample trace (each letter: the propositions its two cubes require).

>>> equivalent("F(a & F b) & F c", "F c & F(a & F b)").equal
True
>>> r = equivalent("F(y1 & F(y2 & F y3))", "F(y1 & F y2)")
>>> r.equal, [sorted(w) for w in r.counterexample]
(False, [['y1', 'y2']])
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

from .automaton import DFA, Cube, to_dfa
from .syntax import Formula

__all__ = ["Equivalence", "equivalent"]


@dataclass(frozen=True)
class Equivalence:
    """``equal``; otherwise a shortest trace that one formula accepts and the other rejects,
    and which one accepts it (``accepted_by``: 0 the first, 1 the second)."""

    equal: bool
    counterexample: tuple[frozenset[str], ...] | None = None
    accepted_by: int | None = None
    product_states: int = 0


def _compatible(a: Cube, b: Cube) -> bool:
    pa = dict(a)
    return all(pa.get(p, v) == v for p, v in b)


def _letter(a: Cube, b: Cube) -> frozenset[str]:
    return frozenset(p for p, v in (*a, *b) if v)


def _edges(dfa: DFA) -> list[list[tuple[Cube, int]]]:
    out: list[list[tuple[Cube, int]]] = [[] for _ in range(dfa.n_states)]
    for s, g, t in dfa.edges():
        out[s] += [(c, t) for c in g.cubes]
    return out


def equivalent(f: Formula | str | DFA, g: Formula | str | DFA) -> Equivalence:
    """Whether ``f`` and ``g`` have the same language (see the module docstring)."""
    d1 = f if isinstance(f, DFA) else to_dfa(f)
    d2 = g if isinstance(g, DFA) else to_dfa(g)
    e1, e2 = _edges(d1), _edges(d2)
    start = (d1.initial, d2.initial)
    parent: dict[tuple[int, int], tuple[tuple[int, int], frozenset[str]] | None] = {start: None}
    todo = deque([start])
    while todo:
        pair = todo.popleft()
        s1, s2 = pair
        for c1, t1 in e1[s1]:
            for c2, t2 in e2[s2]:
                if not _compatible(c1, c2):
                    continue
                nxt = (t1, t2)
                if nxt in parent:
                    continue
                parent[nxt] = (pair, _letter(c1, c2))
                if (t1 in d1.accepting) != (t2 in d2.accepting):
                    trace = []
                    at: tuple[int, int] = nxt
                    while parent[at] is not None:
                        prev, letter = parent[at]
                        trace.append(letter)
                        at = prev
                    return Equivalence(False, tuple(reversed(trace)),
                                       0 if t1 in d1.accepting else 1, len(parent))
                todo.append(nxt)
    return Equivalence(True, None, None, len(parent))
