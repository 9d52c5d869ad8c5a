"""Mission patterns and their evaluation on many traces at once (the learner's vocabulary).

The learner (:mod:`nwnlib.ltl.learn`) builds missions as Boolean combinations of four LTLf
pattern families over *atoms* (conjunctions of propositions, ``y3 & y4 & y5``):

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
pattern).

:class:`Traces` holds traces flattened over one proposition order (letters as bitmasks), and
each pattern's ``holds(traces)`` evaluates it on all of them with numpy: a chain by greedy
earliest matching through next-occurrence arrays (exact for F-chains: the earliest match of a
prefix leaves the most room for the rest), the ``G`` patterns by segment reductions. These
evaluators are the learner's fast path; what it returns is checked with the exact monitor.

>>> t = Traces.of([[{"y1"}, {"y2"}, {"y3"}], [{"y2"}, {"y1"}], [{"y1", "y2"}]])
>>> Chain.of("y1", "y2").holds(t).tolist(), str(Chain.of("y1", "y2").formula())
([True, False, True], 'F(y1 & F y2)')
>>> Never.of("y3").holds(t).tolist(), Guard.of("y1", "y2").holds(t).tolist()
([False, True, True], [False, False, True])
"""

from __future__ import annotations

import itertools
from collections.abc import Collection, Iterable, Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .automaton import _natural_key
from .syntax import TRUE, Always, And, Eventually, Formula, Implies, Next, Not, Or, Prop
from .syntax import Until as UntilOp

__all__ = ["Atom", "Chain", "Guard", "Never", "Pattern", "Response", "Traces", "Until",
           "atoms_of", "conjunction", "size"]

Atom = frozenset  # a conjunction of propositions, frozenset[str]


def size(f: Formula) -> int:
    """The number of nodes of the formula's syntax tree (the learner's size measure).

    >>> size(Chain.of("y1", "y2").formula()), size(Never.of("y6").formula())
    (5, 3)
    """
    return 1 + sum(size(c) for c in f.children)


def _atom_formula(atom: Atom) -> Formula:
    props = sorted(atom, key=_natural_key)
    out: Formula = Prop(props[0])
    for p in props[1:]:
        out = And(out, Prop(p))
    return out


def _show_atom(atom: Atom) -> str:
    return "&".join(sorted(atom, key=_natural_key))


def _atom(a: str | Iterable[str]) -> Atom:
    out = frozenset([a]) if isinstance(a, str) else frozenset(a)
    if not out:
        raise ValueError("an atom is a non-empty conjunction of propositions")
    return out


@dataclass(frozen=True)
class Traces:
    """Traces over ``props``, flattened: ``codes`` (T,) letter bitmasks, ``starts``/``lengths``
    (B,), ``ends`` (T,) the end (exclusive) of each position's trace."""

    props: tuple[str, ...]
    codes: np.ndarray
    starts: np.ndarray
    lengths: np.ndarray
    _nxt: dict = field(default_factory=dict, repr=False, compare=False)

    @classmethod
    def of(cls, traces: Sequence[Sequence[Collection[str]]],
           props: Sequence[str] | None = None) -> Traces:
        """Flatten ``traces`` (non-empty sequences of sets of propositions)."""
        if props is None:
            props = sorted(set().union(*(set().union(*t) for t in traces)) if traces else set(),
                           key=_natural_key)
        props = tuple(props)
        if len(props) > 62:
            raise ValueError(f"at most 62 propositions are supported, got {len(props)}")
        bit = {p: 1 << i for i, p in enumerate(props)}
        lengths = np.fromiter((len(t) for t in traces), dtype=np.int64, count=len(traces))
        if len(traces) and lengths.min() == 0:
            raise ValueError(f"trace {int(np.argmin(lengths))} is empty (LTLf traces need at "
                             "least one position)")
        memo: dict[frozenset, int] = {}

        def code(letter) -> int:
            key = letter if isinstance(letter, frozenset) else frozenset(letter)
            c = memo.get(key)
            if c is None:
                c = memo[key] = sum(bit.get(p, 0) for p in key)
            return c

        codes = np.fromiter((code(w) for t in traces for w in t), dtype=np.int64,
                            count=int(lengths.sum()))
        starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
        return cls(props, codes, starts, lengths)

    def __len__(self) -> int:
        return len(self.lengths)

    @property
    def n_positions(self) -> int:
        return len(self.codes)

    @cached_property
    def ends(self) -> np.ndarray:
        return np.repeat(self.starts + self.lengths, self.lengths)          # (T,)

    @cached_property
    def successor(self) -> np.ndarray:
        """(T + 1,) the next position of the same trace, else T (also at the sentinel T)."""
        t = self.n_positions
        nxt = np.arange(1, t + 1)
        return np.append(np.where(nxt < self.ends, nxt, t), t).astype(np.int32)

    def mask(self, atom: Atom) -> int:
        """The atom's bitmask; 0 bits set where it names a proposition the traces never carry
        (then it never holds: see :meth:`holds_at`)."""
        bit = {p: i for i, p in enumerate(self.props)}
        return sum(1 << bit[p] for p in atom if p in bit)

    def holds_at(self, atom: Atom) -> np.ndarray:
        """(T,) whether ``atom`` holds at each position."""
        if any(p not in self.props for p in atom):
            return np.zeros(self.n_positions, dtype=bool)
        m = self.mask(atom)
        return (self.codes & m) == m

    def next_occurrence(self, atom: Atom) -> np.ndarray:
        """(T + 1,) the first position >= i of i's trace where ``atom`` holds, else T (also at
        index T, the sentinel). Cached per atom."""
        out = self._nxt.get(atom)
        if out is None:
            t = self.n_positions
            hold = np.flatnonzero(self.holds_at(atom))
            j = np.searchsorted(hold, np.arange(t))
            cand = np.append(hold, t)[j]
            out = np.append(np.where(cand < self.ends, cand, t), t).astype(np.int32)
            self._nxt[atom] = out
        return out

    def any_per_trace(self, flags: np.ndarray) -> np.ndarray:
        """(B,) whether some position of each trace is flagged."""
        if not len(self):
            return np.zeros(0, dtype=bool)
        return np.logical_or.reduceat(flags, self.starts)

    def last_per_trace(self, flags: np.ndarray) -> np.ndarray:
        """(B,) the last flagged position of each trace (global index), -1 if none."""
        if not len(self):
            return np.zeros(0, dtype=np.int64)
        pos = np.where(flags, np.arange(self.n_positions), -1)
        return np.maximum.reduceat(pos, self.starts)


class Pattern:
    """Base of the pattern families: ``formula()``, ``holds(traces)``, ``size``."""

    def formula(self) -> Formula:
        raise NotImplementedError

    def holds(self, traces: Traces) -> np.ndarray:
        raise NotImplementedError

    @property
    def size(self) -> int:
        return size(self.formula())

    def __str__(self) -> str:
        return str(self.formula())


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
        a = tuple(_atom(x) for x in atoms)
        return cls(a, (False,) + (True,) * (len(a) - 1) if strict and a else ())

    def _strict(self, i: int) -> bool:
        return bool(self.strict) and self.strict[i]

    def formula(self) -> Formula:
        out: Formula | None = None
        for i in range(len(self.atoms) - 1, -1, -1):
            inner = _atom_formula(self.atoms[i])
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
        links = [_show_atom(a) if not self._strict(i) else f"X {_show_atom(a)}"
                 for i, a in enumerate(self.atoms)]
        return f"Chain({', '.join(links)})"


@dataclass(frozen=True)
class Until(Pattern):
    """Ordered phases ``a1 U (a2 U (... U ak))``: from the first position, ``a1`` holds until
    ``a2`` does, which holds until ... ``ak`` (the ordered-sequence pattern); one atom alone:
    ``a1`` at the first position."""

    atoms: tuple[Atom, ...]

    @classmethod
    def of(cls, *atoms: str | Iterable[str]) -> Until:
        return cls(tuple(_atom(a) for a in atoms))

    def formula(self) -> Formula:
        out: Formula = _atom_formula(self.atoms[-1])
        for a in reversed(self.atoms[:-1]):
            out = UntilOp(_atom_formula(a), out)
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
        return f"Until({', '.join(_show_atom(a) for a in self.atoms)})"


@dataclass(frozen=True)
class Never(Pattern):
    """Avoidance ``G !a``."""

    atom: Atom

    @classmethod
    def of(cls, *props: str) -> Never:
        return cls(_atom(props))

    def formula(self) -> Formula:
        return Always(Not(_atom_formula(self.atom)))

    def holds(self, traces: Traces) -> np.ndarray:
        return ~traces.any_per_trace(traces.holds_at(self.atom))

    def __repr__(self) -> str:
        return f"Never({_show_atom(self.atom)})"


@dataclass(frozen=True)
class Guard(Pattern):
    """Same-step guard ``G(a -> b)``: wherever atom ``a`` holds, proposition ``b`` holds."""

    antecedent: Atom
    consequent: str

    @classmethod
    def of(cls, a: str | Iterable[str], b: str) -> Guard:
        return cls(_atom(a), b)

    def formula(self) -> Formula:
        return Always(Implies(_atom_formula(self.antecedent), Prop(self.consequent)))

    def holds(self, traces: Traces) -> np.ndarray:
        bad = traces.holds_at(self.antecedent) & ~traces.holds_at(frozenset([self.consequent]))
        return ~traces.any_per_trace(bad)

    def __repr__(self) -> str:
        return f"Guard({_show_atom(self.antecedent)} -> {self.consequent})"


@dataclass(frozen=True)
class Response(Pattern):
    """Response ``G(a -> F b)``: every position where ``a`` holds is followed (at or after it)
    by one where ``b`` holds."""

    antecedent: Atom
    consequent: Atom

    @classmethod
    def of(cls, a: str | Iterable[str], b: str | Iterable[str]) -> Response:
        return cls(_atom(a), _atom(b))

    def formula(self) -> Formula:
        return Always(Implies(_atom_formula(self.antecedent),
                              Eventually(_atom_formula(self.consequent))))

    def holds(self, traces: Traces) -> np.ndarray:
        last_a = traces.last_per_trace(traces.holds_at(self.antecedent))
        last_b = traces.last_per_trace(traces.holds_at(self.consequent))
        return last_b >= last_a

    def __repr__(self) -> str:
        return f"Response({_show_atom(self.antecedent)} -> {_show_atom(self.consequent)})"


def _and_all(parts: Sequence[Formula]) -> Formula:
    out = parts[0]
    for p in parts[1:]:
        out = And(out, p)
    return out


def _or_all(parts: Sequence[Formula]) -> Formula:
    out = parts[0]
    for p in parts[1:]:
        out = Or(out, p)
    return out


def conjunction(clauses: Sequence[Sequence[Pattern]]) -> Formula:
    """The formula of a conjunction of clauses (each a disjunction of patterns), written
    compactly: unit ``Never`` patterns share one ``G(!a & !b)``, unit guards with a common
    consequent set share one ``G((a | b) -> (c & d))``; chains first, in a stable order.

    >>> str(conjunction([[Chain.of("y1", "y2")], [Never.of("y9")], [Never.of("y6")]]))
    'F(y1 & F y2) & G(!y6 & !y9)'
    >>> g = [[Guard.of(a, b)] for a in ("y6", "y7") for b in ("y1", "y2")]
    >>> str(conjunction(g))
    'G((y6 | y7) -> (y1 & y2))'
    """
    if not clauses:
        return TRUE
    units = [c[0] for c in clauses if len(c) == 1]
    rest = [c for c in clauses if len(c) > 1]
    chains = sorted({p for p in units if isinstance(p, Chain)}, key=_chain_key)
    nevers = sorted({p.atom for p in units if isinstance(p, Never)}, key=_atom_key)
    guards = {(p.antecedent, p.consequent) for p in units if isinstance(p, Guard)}
    responses = sorted({p for p in units if isinstance(p, (Response, Until))}, key=repr)
    parts: list[Formula] = [c.formula() for c in chains]
    # guards: group antecedents by their set of consequents, then consequent sets by antecedents
    by_ante: dict[Atom, set[str]] = {}
    for a, b in guards:
        by_ante.setdefault(a, set()).add(b)
    groups: dict[frozenset[str], list[Atom]] = {}
    for a, bs in by_ante.items():
        groups.setdefault(frozenset(bs), []).append(a)
    for bs, antes in sorted(groups.items(), key=lambda kv: _atom_key(kv[0])):
        lhs = _or_all([_atom_formula(a) for a in sorted(antes, key=_atom_key)])
        rhs = _and_all([Prop(b) for b in sorted(bs, key=_natural_key)])
        parts.append(Always(Implies(lhs, rhs)))
    parts += [r.formula() for r in responses]
    if nevers:
        parts.append(Always(_and_all([Not(_atom_formula(a)) for a in nevers])))
    parts += [_or_all([p.formula() for p in c]) for c in sorted(rest, key=lambda c: [repr(p) for p in c])]
    return _and_all(parts)


def _atom_key(atom: Atom) -> tuple:
    return (len(atom), [_natural_key(p) for p in sorted(atom, key=_natural_key)])


def _chain_key(c: Chain) -> tuple:
    return (-len(c.atoms), [_atom_key(a) for a in c.atoms])


def atoms_of(letters: Iterable[frozenset[str]], max_conj: int) -> set[Atom]:
    """Every conjunction of 1..``max_conj`` propositions that holds on one of ``letters``."""
    out: set[Atom] = set()
    for w in letters:
        ws = sorted(w)
        for k in range(1, min(max_conj, len(ws)) + 1):
            out.update(frozenset(c) for c in itertools.combinations(ws, k))
    return out
