"""LTLf formula -> minimal DFA by formula progression, with guards as DNF cubes (docs/design.md §3).

The paper's specification net is built from the mission's automaton (paper §III-B); here the
automaton is the minimal DFA of the LTLf formula over 2^AP, AP = the formula's own propositions.

Construction. A state is an obligation on the rest of the trace: a Boolean function, held as a
BDD (``bdd.py``), over the formula's closure atoms (propositions and temporal subformulas). For a
letter σ read at a position that is not the last, ``prog(φ, σ)`` is the obligation on the next
position (``prog(X φ) = φ``, ``prog(F φ) = prog(φ) ∨ F φ``, ``prog(φ U ψ) = prog(ψ) ∨ (prog(φ) ∧
φ U ψ)``, ...); ``last(φ, σ)`` says whether φ holds on the one-letter trace σ (``X φ`` false,
``N φ`` true, ``F φ``/``G φ``/``U``/``R`` as their argument). DFA states are pairs (obligation,
"the trace may end here"), the initial one (φ, false) since LTLf traces are non-empty. Equal
obligations are equal BDD nodes, so the reachable state set is finite; Moore partition refinement
then merges equivalent states, and states are numbered in breadth-first order from the initial
state (letters in code order), which makes the result canonical.

A letter is coded as an integer, bit i set iff ``props[i]`` holds (``props`` in natural order).
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Collection, Iterator, Sequence
from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np

from ..base.order import natural_key
from .bdd import BDD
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

__all__ = ["DFA", "Guard", "to_dfa"]

Cube = tuple[tuple[str, bool], ...]  # a conjunction of literals (prop, polarity), in props order


@dataclass(frozen=True)
class Guard:
    """A Boolean function over ``props``, given by the letter codes where it holds.

    >>> g = to_dfa("F(y1 & F(y2 & F y3))").guard(0, 1); str(g), g({"y1", "y4"}), g.cubes
    ('y1 & !y2', True, ((('y1', True), ('y2', False)),))
    """

    props: tuple[str, ...]
    codes: frozenset[int]

    def __call__(self, letter: Collection[str]) -> bool:
        return _code(self.props, letter) in self.codes

    @cached_property
    def cubes(self) -> tuple[Cube, ...]:
        """Disjoint DNF cubes covering exactly ``codes`` (one spec-net transition per cube)."""
        k = len(self.props)
        table = tuple(c in self.codes for c in range(1 << k))
        return tuple(_cubes(table, self.props))

    def __str__(self) -> str:
        if not self.codes:
            return "false"
        return " | ".join(_show_cube(c) for c in self.cubes)


def _show_cube(cube: Cube) -> str:
    return " & ".join(p if v else f"!{p}" for p, v in cube) or "true"


def _cubes(table: tuple[bool, ...], names: tuple[str, ...]) -> list[Cube]:
    """Shannon expansion on names[0] (bit 0 of the index), merging cubes common to both halves."""
    if all(table):
        return [()]
    if not any(table):
        return []
    lo, hi = table[0::2], table[1::2]
    rest = names[1:]
    if lo == hi:
        return _cubes(lo, rest)
    c_lo, c_hi = _cubes(lo, rest), _cubes(hi, rest)
    both = set(c_lo) & set(c_hi)
    return ([c for c in c_lo if c in both]
            + [((names[0], False), *c) for c in c_lo if c not in both]
            + [((names[0], True), *c) for c in c_hi if c not in both])


def _code(props: tuple[str, ...], letter: Collection[str]) -> int:
    return sum(1 << i for i, p in enumerate(props) if p in letter)


class DFA:
    """A complete minimal DFA over the letters 2^props (see the module docstring).

    >>> d = to_dfa("F(y1 & F(y2 & F y3))")
    >>> d.n_states, d.initial, sorted(d.accepting), sorted(d.traps), d.props
    (4, 0, [3], [], ('y1', 'y2', 'y3'))
    >>> d.accepts([{"y1"}, {"y2"}, {"y3"}]), d.accepts([{"y1"}, {"y3"}, {"y2"}])
    (True, False)
    """

    def __init__(self, formula: Formula, props: tuple[str, ...], table: tuple[tuple[int, ...], ...],
                 accepting: frozenset[int]):
        self.formula, self.props, self.table, self.accepting = formula, props, table, accepting
        self.initial = 0
        self.n_states = len(table)
        reach_acc = _backward(table, accepting)
        self.traps = frozenset(s for s in range(self.n_states) if s not in reach_acc)
        rejecting = frozenset(range(self.n_states)) - accepting
        self.accepting_sinks = frozenset(s for s in range(self.n_states)
                                         if s not in _backward(table, rejecting))

    def __repr__(self) -> str:
        return f"<DFA of {self.formula}: {self.n_states} states, props {', '.join(self.props)}>"

    @cached_property
    def array(self) -> np.ndarray:
        """The transition table as an array ``(n_states, 2**len(props))`` of state indices."""
        return np.asarray(self.table, dtype=np.int32).reshape(self.n_states, 1 << len(self.props))

    @cached_property
    def decided(self) -> frozenset[int]:
        """States whose verdict no continuation can change: the traps and the accepting sinks."""
        return self.traps | self.accepting_sinks

    def code(self, letter: Collection[str]) -> int:
        """The letter's code; propositions outside ``props`` are ignored."""
        if isinstance(letter, str):
            raise TypeError(f"a letter is a set of propositions, got the string {letter!r}")
        return _code(self.props, letter)

    def step(self, state: int, letter: Collection[str]) -> int:
        """The state after reading ``letter`` (a set of proposition names) in ``state``."""
        if isinstance(state, bool) or not isinstance(state, int) or not 0 <= state < self.n_states:
            raise ValueError(f"no state {state!r} in {self!r} (states 0..{self.n_states - 1})")
        return self.table[state][self.code(letter)]

    def run(self, trace: Sequence[Collection[str]]) -> list[int]:
        """The states after each letter of ``trace``."""
        out, s = [], self.initial
        if isinstance(trace, str):
            raise TypeError("a trace is a sequence of sets of propositions, not a string")
        for letter in trace:
            s = self.table[s][self.code(letter)]
            out.append(s)
        return out

    def accepts(self, trace: Sequence[Collection[str]]) -> bool:
        """Whether the (non-empty) trace satisfies the formula."""
        states = self.run(trace)
        if not states:
            raise ValueError("an LTLf trace needs at least one position (got an empty trace)")
        return states[-1] in self.accepting

    def guard(self, source: int, target: int) -> Guard:
        """The letters leading from ``source`` to ``target``, as a Boolean function."""
        row = self.table[source]
        return Guard(self.props, frozenset(c for c, t in enumerate(row) if t == target))

    def edges(self) -> Iterator[tuple[int, Guard, int]]:
        """Every (source, guard, target) with a non-empty guard, in state then target order."""
        for s, row in enumerate(self.table):
            for t in sorted(set(row)):
                yield s, self.guard(s, t), t

    def to_dot(self, hide_traps: bool = False) -> str:
        """Graphviz DOT source: accepting states doubled, traps grey, guards as DNF cubes."""
        lines = ["digraph DFA {", "  rankdir=LR;", '  node [shape=circle, fontname="Helvetica"];',
                 '  edge [fontname="Helvetica", fontsize=10];',
                 f'  label="{_escape(str(self.formula))}"; labelloc=t;',
                 '  init [shape=point, label=""];']
        for s in range(self.n_states):
            if hide_traps and s in self.traps:
                continue
            attrs = ["shape=doublecircle"] if s in self.accepting else []
            if s in self.traps:
                attrs += ["style=filled", "fillcolor=lightgrey"]
            lines.append(f"  q{s} [{', '.join(attrs + [f'label=q{s}'])}];")
        lines.append(f"  init -> q{self.initial};")
        for s, g, t in self.edges():
            if hide_traps and (s in self.traps or t in self.traps):
                continue
            lines.append(f'  q{s} -> q{t} [label="{_escape(str(g))}"];')
        lines.append("}")
        return "\n".join(lines) + "\n"


def _escape(text: str) -> str:
    return text.replace("\\", "\\\\").replace('"', '\\"')


def _backward(table: Sequence[Sequence[int]], targets: Collection[int]) -> set[int]:
    """States from which some state of ``targets`` is reachable (targets included)."""
    preds: list[set[int]] = [set() for _ in table]
    for s, row in enumerate(table):
        for t in row:
            preds[t].add(s)
    seen, todo = set(targets), list(targets)
    while todo:
        for p in preds[todo.pop()]:
            if p not in seen:
                seen.add(p)
                todo.append(p)
    return seen


# -- construction ----------------------------------------------------------------------------
class _Progression:
    """prog/last over BDD obligations for one formula."""

    def __init__(self, formula: Formula, props: tuple[str, ...]):
        self.bdd = BDD()
        self.bit = {p: i for i, p in enumerate(props)}
        self.atoms: list[Formula] = []
        self.index: dict[Formula, int] = {}
        self._of: dict[Formula, int] = {}
        self._prog: dict[tuple[int, int], int] = {}
        self._last: dict[tuple[int, int], bool] = {}
        self.root = self.of(formula)

    def atom(self, f: Formula) -> int:
        i = self.index.get(f)
        if i is None:
            i = self.index[f] = len(self.atoms)
            self.atoms.append(f)
        return self.bdd.var(i)

    def of(self, f: Formula) -> int:
        """The BDD of ``f`` over closure atoms (Boolean connectives compiled away)."""
        u = self._of.get(f)
        if u is not None:
            return u
        b = self.bdd
        if isinstance(f, Const):
            u = 1 if f.value else 0
        elif isinstance(f, Not):
            u = b.neg(self.of(f.arg))
        elif isinstance(f, And):
            u = b.conj(self.of(f.left), self.of(f.right))
        elif isinstance(f, Or):
            u = b.disj(self.of(f.left), self.of(f.right))
        elif isinstance(f, Implies):
            u = b.disj(b.neg(self.of(f.left)), self.of(f.right))
        elif isinstance(f, Iff):
            left, right = self.of(f.left), self.of(f.right)
            u = b.ite(left, right, b.neg(right))
        else:  # Prop and temporal operators are atoms
            for c in f.children:  # number the atoms of the arguments first
                self.of(c)
            u = self.atom(f)
        self._of[f] = u
        return u

    def prog(self, u: int, code: int) -> int:
        if u < 2:
            return u
        key = (u, code)
        r = self._prog.get(key)
        if r is None:
            v, lo, hi = self.bdd.nodes[u]
            r = self._prog[key] = self.bdd.ite(self.prog_atom(self.atoms[v], code),
                                               self.prog(hi, code), self.prog(lo, code))
        return r

    def prog_atom(self, a: Formula, code: int) -> int:
        b = self.bdd
        if isinstance(a, Prop):
            return (code >> self.bit[a.name]) & 1
        if isinstance(a, (Next, WeakNext)):
            return self.of(a.arg)
        me = self.of(a)
        if isinstance(a, Eventually):
            return b.disj(self.prog(self.of(a.arg), code), me)
        if isinstance(a, Always):
            return b.conj(self.prog(self.of(a.arg), code), me)
        if isinstance(a, Until):
            return b.disj(self.prog(self.of(a.right), code),
                          b.conj(self.prog(self.of(a.left), code), me))
        if isinstance(a, Release):
            return b.conj(self.prog(self.of(a.right), code),
                          b.disj(self.prog(self.of(a.left), code), me))
        raise TypeError(f"not an atom: {a!r}")  # pragma: no cover

    def last(self, u: int, code: int) -> bool:
        key = (u, code)
        r = self._last.get(key)
        if r is None:
            w = u
            while w >= 2:
                v, lo, hi = self.bdd.nodes[w]
                w = hi if self.last_atom(self.atoms[v], code) else lo
            r = self._last[key] = w == 1
        return r

    def last_atom(self, a: Formula, code: int) -> bool:
        if isinstance(a, Prop):
            return bool((code >> self.bit[a.name]) & 1)
        if isinstance(a, Next):
            return False
        if isinstance(a, WeakNext):
            return True
        if isinstance(a, (Eventually, Always)):
            return self.last(self.of(a.arg), code)
        if isinstance(a, (Until, Release)):
            return self.last(self.of(a.right), code)
        raise TypeError(f"not an atom: {a!r}")  # pragma: no cover


class DFATooLarge(RuntimeError):
    """The DFA's exploration passed its state limit or deadline (:func:`dfa_states`)."""


def _explore(formula: Formula, props: tuple[str, ...], max_states: int | None = None,
             deadline: float | None = None) -> tuple[list[list[int]], list[bool]]:
    """Reachable (obligation, may-end-here) states and their complete transition table; past
    ``max_states`` states or the ``time.perf_counter()`` ``deadline``, :class:`DFATooLarge`."""
    pr = _Progression(formula, props)
    letters = range(1 << len(props))
    start = (pr.root, False)
    ids = {start: 0}
    order = [start]
    table: list[list[int]] = []
    i = 0
    while i < len(order):
        if (max_states is not None and len(order) > max_states) or \
                (deadline is not None and time.perf_counter() > deadline):
            raise DFATooLarge(f"more than {len(order) - 1} states explored")
        u, _ = order[i]
        row = []
        for c in letters:
            nxt = (pr.prog(u, c), pr.last(u, c))
            j = ids.get(nxt)
            if j is None:
                j = ids[nxt] = len(order)
                order.append(nxt)
            row.append(j)
        table.append(row)
        i += 1
    return table, [acc for _, acc in order]


def _minimise(table: list[list[int]], accepting: list[bool]) -> tuple[tuple[tuple[int, ...], ...],
                                                                     frozenset[int]]:
    """Moore partition refinement, then breadth-first renumbering from state 0."""
    block = [int(a) for a in accepting]
    n_blocks = len(set(block))
    while True:
        sigs: dict[tuple, int] = {}
        new = [sigs.setdefault((block[s], tuple(block[t] for t in row)), len(sigs))
               for s, row in enumerate(table)]
        if len(sigs) == n_blocks:
            break
        block, n_blocks = new, len(sigs)
    rep: dict[int, int] = {}
    for s, b in enumerate(block):
        rep.setdefault(b, s)
    number = {block[0]: 0}
    queue, rows = deque([block[0]]), []
    while queue:
        b = queue.popleft()
        row = []
        for t in table[rep[b]]:
            tb = block[t]
            if tb not in number:
                number[tb] = len(number)
                queue.append(tb)
            row.append(number[tb])
        rows.append(tuple(row))
    acc = frozenset(number[b] for b in number if accepting[rep[b]])
    return tuple(rows), acc


@lru_cache(maxsize=512)
def _to_dfa(formula: Formula) -> DFA:
    props = tuple(sorted(formula.props, key=natural_key))
    table, accepting = _explore(formula, props)
    rows, acc = _minimise(table, accepting)
    return DFA(formula, props, rows, acc)


def dfa_states(formula: Formula | str, max_states: int = 100_000,
               deadline: float | None = None) -> int | None:
    """The number of states of ``formula``'s minimal DFA, or None when building it would pass
    ``max_states`` reachable states or the ``deadline`` (the DFA can be exponential in the
    formula and is built over all ``2^props`` letters).

    >>> dfa_states("F(a & F b)"), dfa_states("F(a & F(b & F(c & F d)))", max_states=3)
    (3, None)
    """
    f = parse(formula) if isinstance(formula, str) else formula
    props = tuple(sorted(f.props, key=natural_key))
    try:
        table, accepting = _explore(f, props, max_states, deadline)
    except DFATooLarge:
        return None
    return len(_minimise(table, accepting)[0])


def to_dfa(formula: Formula | str) -> DFA:
    """The minimal DFA of an LTLf formula (cached per formula).

    >>> d = to_dfa("G !y6")      # initial (the empty trace is no LTLf trace), safe so far, trap
    >>> d.n_states, sorted(d.accepting), sorted(d.traps), d.run([set(), {"y6"}, set()])
    (3, [1], [2], [1, 2, 2])
    """
    return _to_dfa(parse(formula) if isinstance(formula, str) else formula)
