"""The pattern families' contract and registry, and the printer of their conjunctions (the
learner's vocabulary, :mod:`nwnlib.ltl.learn`; issue 26: pattern families through a registry).

A pattern family is a :class:`Pattern` subclass registered in :data:`FAMILIES` by the
:func:`family` decorator: its formula, its evaluation on all traces at once
(:class:`~nwnlib.ltl.traces.Traces`), its size, the candidates the search scores, a random
instance for the tests, and how its unit clauses print in a conjunction. The search
(:mod:`nwnlib.ltl.search`), the printer (:func:`conjunction`), ``nwn mine``'s flags and the tests
all read the registry; a pattern of an unregistered class is an error (:func:`family_of`), not a
clause silently left out of the printed formula. The families themselves:
:mod:`nwnlib.ltl.families` (ordered visits, avoidances, guards, responses, phases) and
:mod:`nwnlib.ltl.shapes` (precedences, repeated visits, factors, positions from the start).
Patterns combine *atoms*: conjunctions of propositions (``y3 & y4 & y5``).

>>> from nwnlib.ltl import shapes   # registers every family (families first)
>>> list(FAMILIES)
['chain', 'never', 'guard', 'response', 'until', 'precedence', 'visits', 'factor', 'position']
>>> [f.name for f in sorted(FAMILIES.values(), key=lambda f: f.rank)][:3]
['chain', 'guard', 'response']
"""

from __future__ import annotations

import itertools
import random
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..base.order import natural_key
from .syntax import TRUE, And, Formula, Or, Prop
from .traces import Atom, Traces

__all__ = ["FAMILIES", "Atom", "Family", "Pattern", "Traces", "and_all", "as_atom", "atom_formula",
           "atom_key", "atoms_of", "conjunction", "family", "family_of", "or_all", "random_atom",
           "show_atom", "singles", "size"]


def size(f: Formula) -> int:
    """The number of nodes of the formula's syntax tree (the learner's size measure).

    >>> from nwnlib.ltl.families import Chain, Never
    >>> size(Chain.of("y1", "y2").formula()), size(Never.of("y6").formula())
    (5, 3)
    """
    return 1 + sum(size(c) for c in f.children)


def atom_formula(atom: Atom) -> Formula:
    """The conjunction of the atom's propositions, in natural order.

    >>> str(atom_formula(frozenset({"y10", "y2"})))
    'y2 & y10'
    """
    props = sorted(atom, key=natural_key)
    out: Formula = Prop(props[0])
    for p in props[1:]:
        out = And(out, Prop(p))
    return out


def show_atom(atom: Atom) -> str:
    """The atom as text, its propositions in natural order.

    >>> show_atom(frozenset({"y10", "y2"}))
    'y2&y10'
    """
    return "&".join(sorted(atom, key=natural_key))


def as_atom(a: str | Iterable[str]) -> Atom:
    out = frozenset([a]) if isinstance(a, str) else frozenset(a)
    if not out:
        raise ValueError("an atom is a non-empty conjunction of propositions")
    return out


class Pattern:
    """Base of the pattern families: ``formula()``, ``holds(traces)``, ``size``, and the class
    methods the registry's readers call (``candidates``, ``example``, ``written``)."""

    family: ClassVar[str] = ""     # its name in FAMILIES (set by @family)

    def formula(self) -> Formula:
        raise NotImplementedError

    def holds(self, traces: Traces) -> np.ndarray:
        raise NotImplementedError

    @property
    def size(self) -> int:
        return size(self.formula())

    def __str__(self) -> str:
        return str(self.formula())

    @classmethod
    def candidates(cls, pos: Traces, neg: Traces, max_conj: int, errors: int
                   ) -> Iterator[Pattern]:
        """The family's patterns for the search to score, in a fixed order, over the normal
        (``pos``) and spurious (``neg``) runs; ``errors`` is the error budget E (a pattern more
        than E normal runs violate is dropped by the search anyway)."""
        raise NotImplementedError(f"{cls.__name__}: a grown family has no candidate list")

    @classmethod
    def example(cls, rng: random.Random, props: Sequence[str]) -> Pattern:
        """A random instance over ``props`` (at least two), for the tests."""
        raise NotImplementedError

    @classmethod
    def written(cls, units: Sequence[Pattern]) -> list[Formula]:
        """The family's unit clauses as parts of a conjunction (default: one formula each, in
        a stable order)."""
        return [p.formula() for p in sorted(set(units), key=repr)]


@dataclass(frozen=True)
class Family:
    """A registered pattern family."""

    name: str                    # e.g. "precedence"
    cls: type[Pattern]
    option: str | None           # the LearnParams field (and nwn mine flag) that puts it in the
                                 # search; None: always searched
    grown: bool                  # grown by search.chains (a beam), not from candidates()
    rank: int                    # where its unit clauses print in a conjunction
    help: str                    # one line: the shape, for --help and the docs


#: every pattern family, in the order the search scores their candidates
FAMILIES: dict[str, Family] = {}


def family(name: str, *, rank: int, help: str, option: str | None = None,
           grown: bool = False) -> Callable[[type[Pattern]], type[Pattern]]:
    """Register a :class:`Pattern` subclass as the family ``name`` (a class decorator)."""
    def register(cls: type[Pattern]) -> type[Pattern]:
        if name in FAMILIES:
            raise ValueError(f"pattern family {name!r} is registered twice")
        cls.family = name
        FAMILIES[name] = Family(name, cls, option, grown, rank, help)
        return cls
    return register


def family_of(p: Pattern) -> Family:
    """The registered family of ``p``; a TypeError names an unregistered class.

    >>> from nwnlib.ltl.families import Never
    >>> family_of(Never.of("y1")).name
    'never'
    """
    fam = FAMILIES.get(getattr(type(p), "family", ""))
    if fam is None or fam.cls is not type(p):
        raise TypeError(f"{type(p).__name__} is not a registered pattern family "
                        f"(nwnlib.ltl.patterns.FAMILIES: {', '.join(FAMILIES)})")
    return fam


def singles(t: Traces) -> list[Atom]:
    """The propositions ``t`` shows somewhere, as atoms, in natural order."""
    return [frozenset([q]) for q in sorted(set().union(*t.letters()), key=natural_key)]


def random_atom(rng: random.Random, props: Sequence[str], width: int = 2) -> Atom:
    return frozenset(rng.sample(list(props), rng.randint(1, min(width, len(props)))))


def and_all(parts: Sequence[Formula]) -> Formula:
    out = parts[0]
    for p in parts[1:]:
        out = And(out, p)
    return out


def or_all(parts: Sequence[Formula]) -> Formula:
    out = parts[0]
    for p in parts[1:]:
        out = Or(out, p)
    return out


def conjunction(clauses: Sequence[Sequence[Pattern]]) -> Formula:
    """The formula of a conjunction of clauses (each a disjunction of patterns), written by
    each family's ``written`` in the registry's print order: chains first, unit ``Never``
    patterns share one ``G(!a & !b)``, unit guards with a common consequent set share one
    ``G((a | b) -> (c & d))``; clauses of several patterns last. A pattern of an unregistered
    class is a TypeError (see :func:`family_of`).

    >>> from nwnlib.ltl.families import Chain, Guard, Never
    >>> str(conjunction([[Chain.of("y1", "y2")], [Never.of("y9")], [Never.of("y6")]]))
    'F(y1 & F y2) & G(!y6 & !y9)'
    >>> g = [[Guard.of(a, b)] for a in ("y6", "y7") for b in ("y1", "y2")]
    >>> str(conjunction(g))
    'G((y6 | y7) -> (y1 & y2))'
    """
    if not clauses:
        return TRUE
    units: dict[str, list[Pattern]] = {}
    rest = []
    for c in clauses:
        fams = [family_of(p) for p in c]
        if len(c) == 1:
            units.setdefault(fams[0].name, []).append(c[0])
        else:
            rest.append(c)
    parts: list[Formula] = []
    for fam in sorted(FAMILIES.values(), key=lambda f: f.rank):
        parts += fam.cls.written(units.get(fam.name, ()))
    parts += [or_all([p.formula() for p in c])
              for c in sorted(rest, key=lambda c: [repr(p) for p in c])]
    return and_all(parts)


def atom_key(atom: Atom) -> tuple:
    """The order of atoms everywhere in the learner: fewer propositions first, then their
    natural order.

    >>> [show_atom(a) for a in sorted([frozenset({"a", "b"}), frozenset({"y10"}),
    ...                                frozenset({"y2"})], key=atom_key)]
    ['y2', 'y10', 'a&b']
    """
    return (len(atom), [natural_key(p) for p in sorted(atom, key=natural_key)])


def atoms_of(letters: Iterable[frozenset[str]], max_conj: int) -> set[Atom]:
    """Every conjunction of 1..``max_conj`` propositions that holds on one of ``letters``."""
    out: set[Atom] = set()
    for w in letters:
        ws = sorted(w)
        for k in range(1, min(max_conj, len(ws)) + 1):
            out.update(frozenset(c) for c in itertools.combinations(ws, k))
    return out
