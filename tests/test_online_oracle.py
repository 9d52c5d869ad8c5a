"""The online alarm's step (``condemned_at``, ``condemned_codes``) against a brute-force oracle.

The oracle knows nothing of the DFA's table: a prefix ``w[:i+1]`` is *condemned* iff no extension
``w[:i+1] + u`` satisfies the formula according to the reference semantics ``ltl.holds``, with
``u`` ranging over every word of length ``0 .. n_states - 1`` over the letters of the formula's
propositions. The DFA is used for one thing only: its state count, the bound on ``|u|``.

Why the bound suffices: the language of the formula is recognised by its minimal DFA with
``n_states`` states. After reading the prefix the DFA is in some state ``s``; some extension is
accepted iff an accepting state is reachable from ``s``, and if one is, a shortest path to it
visits no state twice, so it has at most ``n_states - 1`` edges: an accepted extension with
``|u| <= n_states - 1`` exists. (Letters need only range over the formula's propositions, since
``holds`` ignores every other proposition.) The formulas are random (seeded) over a, b, c with
every operator of the syntax; the traces are random of length 1..6.
"""

from __future__ import annotations

import itertools
import random

import numpy as np
import pytest

from nwnlib import ltl
from nwnlib.ltl import (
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
)

UNARY = (Not, Next, WeakNext, Eventually, Always)
BINARY = (And, Or, Implies, Iff, Until, Release)
PROPS = ("a", "b", "c")

CHUNKS = 10               # parametrised seeds
FORMULAS_PER_CHUNK = 15
TRACES_PER_FORMULA = 6    # 10 * 15 * 6 = 900 formula/trace pairs
MAX_EXTENSIONS = 1500     # words u enumerated per prefix at most (keeps the oracle fast)


def random_formula(rng: random.Random, props: tuple[str, ...], depth: int) -> Formula:
    """A random formula of depth <= ``depth`` over ``props``, with constants and every operator."""
    if depth == 0 or rng.random() < 0.2:
        return Const(rng.random() < 0.5) if rng.random() < 0.12 else Prop(rng.choice(props))
    if rng.random() < 0.45:
        return rng.choice(UNARY)(random_formula(rng, props, depth - 1))
    op = rng.choice(BINARY)
    return op(random_formula(rng, props, depth - 1), random_formula(rng, props, depth - 1))


def random_trace(rng: random.Random, props: tuple[str, ...]) -> list[frozenset[str]]:
    return [frozenset(p for p in props if rng.random() < 0.5) for _ in range(rng.randint(1, 6))]


def letters_of(formula: Formula) -> list[frozenset[str]]:
    """Every letter over the formula's propositions (2^k of them)."""
    props = sorted(formula.props)
    return [frozenset(p for p, bit in zip(props, bits, strict=True) if bit)
            for bits in itertools.product((False, True), repeat=len(props))]


def n_extensions(n_letters: int, bound: int) -> int:
    return sum(n_letters ** n for n in range(bound + 1))


class Oracle:
    """Brute-force condemnation of prefixes by ``ltl.holds`` alone (memoised per whole trace)."""

    def __init__(self, formula: Formula, bound: int):
        self.formula, self.bound = formula, bound
        self.letters = letters_of(formula)
        self._holds: dict[tuple[frozenset[str], ...], bool] = {}

    def holds(self, trace: tuple[frozenset[str], ...]) -> bool:
        got = self._holds.get(trace)
        if got is None:
            got = self._holds[trace] = ltl.holds(self.formula, trace)
        return got

    def condemned(self, prefix: tuple[frozenset[str], ...]) -> bool:
        """No extension ``prefix + u``, ``|u| <= bound``, satisfies the formula."""
        for n in range(self.bound + 1):   # shortest first: a live prefix exits early
            for u in itertools.product(self.letters, repeat=n):
                if self.holds(prefix + u):
                    return False
        return True

    def flags(self, trace: list[frozenset[str]]) -> list[bool]:
        """Whether each prefix ``trace[:i+1]`` is condemned."""
        w = tuple(frozenset(x) for x in trace)
        return [self.condemned(w[:i + 1]) for i in range(len(w))]


def draw_formula(rng: random.Random) -> tuple[Formula, ltl.DFA, int]:
    """A random formula, its DFA and the extension bound, redrawn until the oracle is cheap."""
    while True:
        props = PROPS[:rng.choice((2, 3, 3))]
        f = random_formula(rng, props, rng.choice((3, 4)))
        dfa = ltl.to_dfa(f)
        bound = dfa.n_states - 1
        if n_extensions(1 << len(f.props), bound) <= MAX_EXTENSIONS:
            return f, dfa, bound


def first_condemned(flags: list[bool]) -> int | None:
    return next((i for i, x in enumerate(flags) if x), None)


def show(trace) -> str:
    return "[" + ", ".join("{" + ",".join(sorted(x)) + "}" for x in trace) + "]"


@pytest.mark.parametrize("seed", range(CHUNKS))
def test_condemned_at_matches_brute_force_oracle(seed: int) -> None:
    rng = random.Random(20261220 + seed)
    outcomes = {"none": 0, "at0": 0, "later": 0}
    for k in range(FORMULAS_PER_CHUNK):
        f, dfa, bound = draw_formula(rng)
        assert ltl.parse(str(f)) == f
        oracle = Oracle(f, bound)
        traces = [random_trace(rng, PROPS) for _ in range(TRACES_PER_FORMULA)]
        expected = []
        for j, trace in enumerate(traces):
            flags = oracle.flags(trace)
            where = f"formula {f}  trace {show(trace)}  oracle flags {flags}"
            # the oracle property: once condemned, every longer prefix is condemned
            i0 = first_condemned(flags)
            assert i0 is None or all(flags[i0:]), f"condemnation not monotone: {where}"
            # condemned_at accepts a DFA, a Formula or formula text: use each in turn
            arg = (dfa, f, str(f))[(k + j) % 3]
            got = ltl.condemned_at(arg, trace)
            assert got == i0, f"condemned_at = {got}, oracle {i0}: {where}"
            expected.append(-1 if i0 is None else i0)
            outcomes["none" if i0 is None else "at0" if i0 == 0 else "later"] += 1
        batch = ltl.condemned_codes(dfa, *ltl.encode_traces(dfa, traces))
        assert isinstance(batch, np.ndarray) and batch.shape == (len(traces),)
        assert batch.tolist() == expected, (
            f"condemned_codes {batch.tolist()} != per trace {expected}: formula {f}, traces "
            + "; ".join(show(t) for t in traces))
    # not vacuous: the chunk saw live runs, runs condemned at once and runs condemned later
    assert all(outcomes.values()), outcomes


def tr(*letters: str) -> list[frozenset[str]]:
    """``tr("a b", "")`` is the trace ``[{a, b}, {}]``."""
    return [frozenset(w.split()) for w in letters]


@pytest.mark.parametrize(("formula", "trace", "expected"), [
    ("G !a", tr("b", "", "a", "b"), 2),            # at the first a
    ("G !a", tr("a"), 0),
    ("G !a", tr("b", "c", ""), None),
    ("F a", tr("b", "c", ""), None),               # ends unsatisfied, yet never condemned
    ("F a", tr("", "a", ""), None),
    ("a U b", tr("a", "a", "", "b"), 2),           # at the first letter with neither
    ("a U b", tr("", "a"), 0),
    ("a U b", tr("a", "b", "", ""), None),         # b came first: satisfied for good
    ("a U b", tr("a", "a c"), None),
    ("X false", tr("a"), 0),                       # no trace satisfies it at all
    ("X false", tr("", "b", "c"), 0),
    ("false", tr("a", "b"), 0),
    ("true", tr("", "a", "b c"), None),
    ("N false", tr("a"), None),                    # satisfied by length-1 traces only
    ("N false", tr("a", "b"), 1),
    ("G a & F !a", tr("a", "a"), 0),               # unsatisfiable, though not syntactically
])
def test_condemned_at_hand_cases(formula: str, trace: list[frozenset[str]],
                                 expected: int | None) -> None:
    assert ltl.condemned_at(formula, trace) == expected
    dfa = ltl.to_dfa(formula)
    assert ltl.condemned_at(dfa, trace) == expected
    got = ltl.condemned_codes(dfa, *ltl.encode_traces(dfa, [trace]))
    assert got.tolist() == [-1 if expected is None else expected]
    # and the hand value agrees with the oracle
    f = ltl.parse(formula)
    assert first_condemned(Oracle(f, dfa.n_states - 1).flags(trace)) == expected


def test_condemned_codes_empty_batch() -> None:
    dfa = ltl.to_dfa("G !a")
    got = ltl.condemned_codes(dfa, *ltl.encode_traces(dfa, []))
    assert got.shape == (0,) and got.dtype == np.int64
