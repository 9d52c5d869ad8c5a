"""The learner's first pattern families (registered in :data:`nwnlib.ltl.patterns.FAMILIES`),
each evaluated on many traces at once:

====================  ==================================  =====================================
family                formula                             holds on a trace when
====================  ==================================  =====================================
:class:`Chain`        ``F(a1 & F(a2 & ... F ak))``        the atoms occur in this order (one
                                                          position may serve consecutive atoms)
:class:`Never`        ``G !a``                            the atom never holds
:class:`Guard`        ``G(a -> b)``                       wherever ``a`` holds, ``b`` holds too
:class:`Response`     ``G(a -> F b)``                     every ``a`` is followed by some ``b``
:class:`Until`        ``a U (b U c)``                     phases from the first position on
====================  ==================================  =====================================

A chain's links may be strict (``F(a & X F b)``: ``b`` strictly after ``a``, the subword
pattern). Chains are grown by the search's beam (:func:`nwnlib.ltl.search.chains`); the other
families' candidates come from their ``candidates`` class method. The mission shapes added for
the missions users write are in :mod:`nwnlib.ltl.shapes`.

Each ``holds(traces)`` is numpy over :class:`~nwnlib.ltl.traces.Traces`: a chain by greedy
earliest matching through next-occurrence arrays (exact for F-chains: the earliest match of a
prefix leaves the most room for the rest), the ``G`` patterns by segment reductions. These
evaluators are the learner's fast path; what it returns is checked with the exact semantics, and
the tests check every registered family's evaluator against them.

>>> t = Traces.of([[{"y1"}, {"y2"}, {"y3"}], [{"y2"}, {"y1"}], [{"y1", "y2"}]])
>>> Chain.of("y1", "y2").holds(t).tolist(), str(Chain.of("y1", "y2").formula())
([True, False, True], 'F(y1 & F y2)')
>>> Never.of("y3").holds(t).tolist(), Guard.of("y1", "y2").holds(t).tolist()
([False, True, True], [False, False, True])
"""

from __future__ import annotations

import itertools
import random
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from ..base.order import natural_key
from .patterns import (
    Atom,
    Pattern,
    and_all,
    as_atom,
    atom_formula,
    atom_key,
    atoms_of,
    family,
    or_all,
    random_atom,
    show_atom,
)
from .syntax import TRUE, Always, And, Eventually, Formula, Implies, Next, Not, Prop
from .syntax import Until as UntilOp
from .traces import Traces

__all__ = ["Chain", "Guard", "Never", "Response", "Until"]


@family("chain", rank=0, grown=True, help="ordered visits F(a & F b) (always searched)")
@dataclass(frozen=True)
class Chain(Pattern):
    """Ordered visits ``F(a1 & F(a2 & ... F ak))``; with ``strict[i]`` the link into atom ``i``
    is ``X F`` (atom ``i`` strictly after atom ``i - 1``: the subword pattern
    ``F(a & X F(b & X F c))``)."""

    atoms: tuple[Atom, ...]
    strict: tuple[bool, ...] = ()     # per atom (the first is never strict); () = none

    def __post_init__(self) -> None:
        if self.strict and (len(self.strict) != len(self.atoms) or self.strict[0]):
            raise ValueError(f"strict: one flag per atom, the first False; got {self.strict}")

    @classmethod
    def of(cls, *atoms: str | Iterable[str], strict: bool = False) -> Chain:
        a = tuple(as_atom(x) for x in atoms)
        return cls(a, (False,) + (True,) * (len(a) - 1) if strict and a else ())

    def _strict(self, i: int) -> bool:
        return bool(self.strict) and self.strict[i]

    def formula(self) -> Formula:
        out: Formula | None = None
        for i in range(len(self.atoms) - 1, -1, -1):
            inner = atom_formula(self.atoms[i])
            body = inner if out is None else And(inner, Next(out) if self._strict(i + 1) else out)
            out = Eventually(body)
        return out if out is not None else TRUE

    def match(self, traces: Traces, at: np.ndarray | None = None) -> np.ndarray:
        """(B,) the greedy match position of the whole chain in each trace (T where it fails),
        starting from ``at`` (default: each trace's start)."""
        pos = traces.starts if at is None else at
        for i, a in enumerate(self.atoms):
            if i and self._strict(i):
                pos = traces.successor[pos]
            pos = traces.next_occurrence(a)[pos]
        return pos

    def holds(self, traces: Traces) -> np.ndarray:
        return self.match(traces) < traces.n_positions

    @property
    def size(self) -> int:
        return (sum(2 * len(a) for a in self.atoms) + len(self.atoms) - 1
                + sum(self._strict(i) for i in range(1, len(self.atoms))))

    def __repr__(self) -> str:
        links = [show_atom(a) if not self._strict(i) else f"X {show_atom(a)}"
                 for i, a in enumerate(self.atoms)]
        return f"Chain({', '.join(links)})"

    @classmethod
    def example(cls, rng: random.Random, props: Sequence[str]) -> Chain:
        atoms = tuple(random_atom(rng, props) for _ in range(rng.randint(1, 3)))
        strict = (False,) + tuple(rng.random() < 0.5 for _ in atoms[1:]) if rng.random() < 0.5 else ()
        return cls(atoms, strict)

    @classmethod
    def written(cls, units: Sequence[Pattern]) -> list[Formula]:
        return [c.formula() for c in sorted(set(units), key=_chain_key)]


@family("never", rank=9, help="avoidance G !a (always searched)")
@dataclass(frozen=True)
class Never(Pattern):
    """Avoidance ``G !a``."""

    atom: Atom

    @classmethod
    def of(cls, *props: str) -> Never:
        return cls(as_atom(props))

    def formula(self) -> Formula:
        return Always(Not(atom_formula(self.atom)))

    def holds(self, traces: Traces) -> np.ndarray:
        return ~traces.any_per_trace(traces.holds_at(self.atom))

    def __repr__(self) -> str:
        return f"Never({show_atom(self.atom)})"

    @classmethod
    def candidates(cls, pos: Traces, neg: Traces, max_conj: int, errors: int) -> Iterator[Never]:
        """The atoms some spurious run shows."""
        for a in sorted(atoms_of(neg.letters(), max_conj), key=atom_key):
            yield cls(a)

    @classmethod
    def example(cls, rng: random.Random, props: Sequence[str]) -> Never:
        return cls(random_atom(rng, props))

    @classmethod
    def written(cls, units: Sequence[Pattern]) -> list[Formula]:
        """One ``G(!a & !b)`` for all of them."""
        atoms = sorted({p.atom for p in units}, key=atom_key)
        return [Always(and_all([Not(atom_formula(a)) for a in atoms]))] if atoms else []


@family("guard", rank=1, help="same-step guard G(a -> b) (always searched)")
@dataclass(frozen=True)
class Guard(Pattern):
    """Same-step guard ``G(a -> b)``: wherever atom ``a`` holds, proposition ``b`` holds."""

    antecedent: Atom
    consequent: str

    @classmethod
    def of(cls, a: str | Iterable[str], b: str) -> Guard:
        return cls(as_atom(a), b)

    def formula(self) -> Formula:
        return Always(Implies(atom_formula(self.antecedent), Prop(self.consequent)))

    def holds(self, traces: Traces) -> np.ndarray:
        bad = traces.holds_at(self.antecedent) & ~traces.holds_at(frozenset([self.consequent]))
        return ~traces.any_per_trace(bad)

    def __repr__(self) -> str:
        return f"Guard({show_atom(self.antecedent)} -> {self.consequent})"

    @classmethod
    def candidates(cls, pos: Traces, neg: Traces, max_conj: int, errors: int) -> Iterator[Guard]:
        """Antecedents: atoms of up to two propositions the normal runs show; consequents:
        every other proposition."""
        for a in sorted(atoms_of(pos.letters(), 2), key=atom_key):
            for b in pos.props:
                if b not in a:
                    yield cls(a, b)

    @classmethod
    def example(cls, rng: random.Random, props: Sequence[str]) -> Guard:
        b = rng.choice(list(props))
        return cls(random_atom(rng, [q for q in props if q != b]), b)

    @classmethod
    def written(cls, units: Sequence[Pattern]) -> list[Formula]:
        """Antecedents grouped by their set of consequents: ``G((a | b) -> (c & d))``."""
        by_ante: dict[Atom, set[str]] = {}
        for g in set(units):
            by_ante.setdefault(g.antecedent, set()).add(g.consequent)
        groups: dict[frozenset[str], list[Atom]] = {}
        for a, bs in by_ante.items():
            groups.setdefault(frozenset(bs), []).append(a)
        out = []
        for bs, antes in sorted(groups.items(), key=lambda kv: atom_key(kv[0])):
            lhs = or_all([atom_formula(a) for a in sorted(antes, key=atom_key)])
            rhs = and_all([Prop(b) for b in sorted(bs, key=natural_key)])
            out.append(Always(Implies(lhs, rhs)))
        return out


@family("response", rank=2, help="response G(a -> F b) (always searched)")
@dataclass(frozen=True)
class Response(Pattern):
    """Response ``G(a -> F b)``: every position where ``a`` holds is followed (at or after it)
    by one where ``b`` holds."""

    antecedent: Atom
    consequent: Atom

    @classmethod
    def of(cls, a: str | Iterable[str], b: str | Iterable[str]) -> Response:
        return cls(as_atom(a), as_atom(b))

    def formula(self) -> Formula:
        return Always(Implies(atom_formula(self.antecedent),
                              Eventually(atom_formula(self.consequent))))

    def holds(self, traces: Traces) -> np.ndarray:
        last_a = traces.last_per_trace(traces.holds_at(self.antecedent))
        last_b = traces.last_per_trace(traces.holds_at(self.consequent))
        return last_b >= last_a

    def __repr__(self) -> str:
        return f"Response({show_atom(self.antecedent)} -> {show_atom(self.consequent)})"

    @classmethod
    def candidates(cls, pos: Traces, neg: Traces, max_conj: int, errors: int
                   ) -> Iterator[Response]:
        """A single proposition followed by an atom of up to two that some run shows."""
        seen = sorted(atoms_of(pos.letters() | neg.letters(), 2), key=atom_key)
        for a in sorted(pos.props, key=natural_key):
            for b in seen:
                if a not in b:
                    yield cls(frozenset([a]), b)

    @classmethod
    def example(cls, rng: random.Random, props: Sequence[str]) -> Response:
        return cls(random_atom(rng, props), random_atom(rng, props))


@family("until", rank=3, option="until", help="also ordered phases, a U (b U c)")
@dataclass(frozen=True)
class Until(Pattern):
    """Ordered phases ``a1 U (a2 U (... U ak))``: from the first position, ``a1`` holds until
    ``a2`` does, which holds until ... ``ak`` (the ordered-sequence pattern); one atom alone:
    ``a1`` at the first position."""

    atoms: tuple[Atom, ...]

    @classmethod
    def of(cls, *atoms: str | Iterable[str]) -> Until:
        return cls(tuple(as_atom(a) for a in atoms))

    def formula(self) -> Formula:
        out: Formula = atom_formula(self.atoms[-1])
        for a in reversed(self.atoms[:-1]):
            out = UntilOp(atom_formula(a), out)
        return out

    def at(self, traces: Traces) -> np.ndarray:
        """(T,) where the pattern holds (from each position)."""
        sat = traces.holds_at(self.atoms[-1])
        for a in reversed(self.atoms[:-1]):
            # a U b at p: the first q >= p where b holds or a fails is in the trace, with b
            stop = np.flatnonzero(sat | ~traces.holds_at(a))
            t = traces.n_positions
            q = np.append(stop, t)[np.searchsorted(stop, np.arange(t))]
            q = np.where(q < traces.ends, q, t)
            sat = np.append(sat, False)[q]
        return sat

    def holds(self, traces: Traces) -> np.ndarray:
        if not len(traces):
            return np.zeros(0, dtype=bool)
        return self.at(traces)[traces.starts]

    @property
    def size(self) -> int:
        return sum(2 * len(a) - 1 for a in self.atoms) + len(self.atoms) - 1

    def __repr__(self) -> str:
        return f"Until({', '.join(show_atom(a) for a in self.atoms)})"

    @classmethod
    def candidates(cls, pos: Traces, neg: Traces, max_conj: int, errors: int) -> Iterator[Until]:
        """Phases of one to three single propositions, no two consecutive ones equal."""
        singles = [frozenset([q]) for q in sorted(pos.props, key=natural_key)]
        for k in (1, 2, 3):
            for c in itertools.product(singles, repeat=k):
                if all(a != b for a, b in zip(c, c[1:], strict=False)):
                    yield cls(c)

    @classmethod
    def example(cls, rng: random.Random, props: Sequence[str]) -> Until:
        return cls(tuple(random_atom(rng, props) for _ in range(rng.randint(1, 3))))


def _chain_key(c: Chain) -> tuple:
    return (-len(c.atoms), [atom_key(a) for a in c.atoms])
