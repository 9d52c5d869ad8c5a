"""Mission shapes as pattern families (issue 26; registered in
:data:`nwnlib.ltl.patterns.FAMILIES` after those of :mod:`nwnlib.ltl.families`): the shapes of
missions robotics users write that the first families cannot express, and the positional shapes
of the LTLf-learning benchmark families.

====================  ==================================  =====================================
family                formula                             holds on a trace when
====================  ==================================  =====================================
:class:`Precedence`   ``!b U a``                          ``a`` occurs, and no ``b`` before it
:class:`Visits`       ``F(a & F(!a & F a))``              ``a`` holds in ``k`` separate
                                                          stretches (here k = 2)
:class:`Factor`       ``F(a & X(b & X c))``               ``a b c`` at consecutive positions
:class:`Position`     ``X X a`` / ``X X !a``              the trace has position i, and ``a``
                                                          holds (or not) there
====================  ==================================  =====================================

Evaluated on all traces at once: a precedence by first occurrences, visits by counting the
stretches, a factor by shifted masks, a position by index. Alternatives of sequences
(``F(a & F b) | F(c & F d)``) are clauses of two chains (:func:`nwnlib.ltl.search.clauses`).

>>> t = Traces.of([[{"a"}, {"b"}], [{"b"}, {"a"}, {"a"}], [{"a", "b"}]])
>>> Precedence.of("a", "b").holds(t).tolist(), Visits.of("a", 2).holds(t).tolist()
([True, False, True], [False, False, False])
>>> Factor.of("b", "a").holds(t).tolist(), str(Position.of(1, "a", negated=True).formula())
([False, True, False], 'X !a')
"""

from __future__ import annotations

import itertools
import random
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from . import families as _families  # noqa: F401  (registered first: the search's order)
from .patterns import Atom, Pattern, as_atom, atom_formula, family, random_atom, show_atom, singles
from .syntax import And, Eventually, Formula, Next, Not
from .syntax import Until as UntilOp
from .traces import Traces

__all__ = ["Factor", "Position", "Precedence", "Visits"]


@family("precedence", rank=4, option="precedence",
        help="precedence !b U a: a is visited, and b not before it")
@dataclass(frozen=True)
class Precedence(Pattern):
    """Precedence ``!b U a``: ``a`` holds somewhere, and ``b`` nowhere before the first ``a``
    (``b`` may hold where ``a`` first does)."""

    first: Atom      # a
    before: Atom     # b

    @classmethod
    def of(cls, a: str | Iterable[str], b: str | Iterable[str]) -> Precedence:
        return cls(as_atom(a), as_atom(b))

    def formula(self) -> Formula:
        return UntilOp(Not(atom_formula(self.before)), atom_formula(self.first))

    def holds(self, traces: Traces) -> np.ndarray:
        fa = traces.next_occurrence(self.first)[traces.starts]            # (B,)
        fb = traces.next_occurrence(self.before)[traces.starts]           # (B,)
        return (fa < traces.n_positions) & (fa <= fb)

    def __repr__(self) -> str:
        return f"Precedence({show_atom(self.first)} before {show_atom(self.before)})"

    @classmethod
    def candidates(cls, pos: Traces, neg: Traces, max_conj: int, errors: int
                   ) -> Iterator[Precedence]:
        """Every ordered pair of distinct propositions the normal runs show."""
        props = singles(pos)
        for a in props:
            for b in props:
                if a != b:
                    yield cls(a, b)

    @classmethod
    def example(cls, rng: random.Random, props: Sequence[str]) -> Precedence:
        a, b = rng.sample(list(props), 2)
        return cls.of(a, b)


@family("visits", rank=5, option="visits",
        help="repeated visits F(a & F(!a & F a)): a in k separate stretches")
@dataclass(frozen=True)
class Visits(Pattern):
    """At least ``k >= 2`` separate visits of ``a``: ``F(a & F(!a & F(a & ...)))`` (``a``
    holds in ``k`` maximal stretches of positions)."""

    atom: Atom
    k: int

    def __post_init__(self) -> None:
        if self.k < 2:
            raise ValueError(f"visits: k >= 2 (one visit is the chain F a), got {self.k}")

    @classmethod
    def of(cls, a: str | Iterable[str], k: int) -> Visits:
        return cls(as_atom(a), k)

    def formula(self) -> Formula:
        a = atom_formula(self.atom)
        out: Formula = Eventually(a)
        for _ in range(self.k - 1):
            out = Eventually(And(a, Eventually(And(Not(a), out))))
        return out

    def stretches(self, traces: Traces) -> np.ndarray:
        """(B,) how many maximal stretches of ``a`` each trace has."""
        h = traces.holds_at(self.atom)                                   # (T,)
        before = np.concatenate([[False], h[:-1]])                       # (T,)
        before[traces.starts] = False
        return traces.count_per_trace(h & ~before)

    def holds(self, traces: Traces) -> np.ndarray:
        return self.stretches(traces) >= self.k

    def __repr__(self) -> str:
        return f"Visits({show_atom(self.atom)} x{self.k})"

    #: the most visits a candidate asks for
    MAX_K: ClassVar[int] = 6

    @classmethod
    def candidates(cls, pos: Traces, neg: Traces, max_conj: int, errors: int
                   ) -> Iterator[Visits]:
        """For each proposition, ``k`` from 2 to what all but E normal runs reach (at most
        :attr:`MAX_K`)."""
        if not len(pos):
            return
        for a in singles(pos):
            counts = np.sort(cls(a, 2).stretches(pos))
            reach = int(counts[min(errors, len(counts) - 1)])
            for k in range(2, min(reach, cls.MAX_K) + 1):
                yield cls(a, k)

    @classmethod
    def example(cls, rng: random.Random, props: Sequence[str]) -> Visits:
        return cls(random_atom(rng, props, 1), rng.randint(2, 3))


@family("factor", rank=6, option="factors",
        help="factors F(a & X(b & X c)): atoms at consecutive positions")
@dataclass(frozen=True)
class Factor(Pattern):
    """A factor ``F(a1 & X(a2 & X(... ak)))``: somewhere, ``a1`` and then ``a2`` at the very
    next position, ... (the benchmark's Boolean-combination family is made of these)."""

    atoms: tuple[Atom, ...]

    @classmethod
    def of(cls, *atoms: str | Iterable[str]) -> Factor:
        return cls(tuple(as_atom(a) for a in atoms))

    def formula(self) -> Formula:
        out: Formula = atom_formula(self.atoms[-1])
        for a in reversed(self.atoms[:-1]):
            out = And(atom_formula(a), Next(out))
        return Eventually(out)

    def at(self, traces: Traces) -> np.ndarray:
        """(T,) the positions where the factor starts."""
        t = traces.n_positions
        idx = np.arange(t)
        ok = traces.holds_at(self.atoms[0])                              # (T,)
        for j, a in enumerate(self.atoms[1:], start=1):
            h = traces.holds_at(a)
            ok = ok & (idx + j < traces.ends) & h[np.minimum(idx + j, t - 1)]
        return ok

    def holds(self, traces: Traces) -> np.ndarray:
        return traces.any_per_trace(self.at(traces))

    def __repr__(self) -> str:
        return f"Factor({', '.join(show_atom(a) for a in self.atoms)})"

    #: the longest factor a candidate has
    MAX_K: ClassVar[int] = 3

    @classmethod
    def candidates(cls, pos: Traces, neg: Traces, max_conj: int, errors: int) -> Iterator[Factor]:
        """Factors of two and three propositions; those of three only over pairs some normal run
        shows (a factor no normal run shows fits no clause)."""
        props = singles(pos)
        shown = set()
        for a, b in itertools.product(props, repeat=2):
            f = cls((a, b))
            if f.holds(pos).any():
                shown.add((a, b))
            yield f
        for a, b, c in itertools.product(props, repeat=3):
            if (a, b) in shown and (b, c) in shown:
                yield cls((a, b, c))

    @classmethod
    def example(cls, rng: random.Random, props: Sequence[str]) -> Factor:
        return cls(tuple(random_atom(rng, props) for _ in range(rng.randint(1, 3))))


@family("position", rank=7, option="positions",
        help="positions from the start X X a, X X !a: a (or not a) at step i")
@dataclass(frozen=True)
class Position(Pattern):
    """``X^i a`` (or ``X^i !a``): the trace has a position ``i`` (from 0) and ``a`` holds there
    (or does not)."""

    index: int
    atom: Atom
    negated: bool = False

    @classmethod
    def of(cls, index: int, a: str | Iterable[str], negated: bool = False) -> Position:
        return cls(index, as_atom(a), negated)

    def formula(self) -> Formula:
        out: Formula = atom_formula(self.atom)
        if self.negated:
            out = Not(out)
        for _ in range(self.index):
            out = Next(out)
        return out

    def holds(self, traces: Traces) -> np.ndarray:
        ok = traces.lengths > self.index                                # (B,)
        at = np.minimum(traces.starts + self.index, max(traces.n_positions - 1, 0))   # (B,)
        h = traces.holds_at(self.atom)[at]                                            # (B,)
        return ok & (~h if self.negated else h)

    def __repr__(self) -> str:
        return f"Position({self.index}, {'!' if self.negated else ''}{show_atom(self.atom)})"

    #: the last position a candidate names
    MAX_INDEX: ClassVar[int] = 15

    @classmethod
    def candidates(cls, pos: Traces, neg: Traces, max_conj: int, errors: int
                   ) -> Iterator[Position]:
        """Every proposition and its negation at positions 0..MAX_INDEX that a normal run has."""
        last = min(int(pos.lengths.max(initial=0)) - 1, cls.MAX_INDEX)
        for i in range(last + 1):
            for a in singles(pos):
                yield cls(i, a)
                yield cls(i, a, True)

    @classmethod
    def example(cls, rng: random.Random, props: Sequence[str]) -> Position:
        return cls(rng.randint(0, 4), random_atom(rng, props, 1), rng.random() < 0.5)
