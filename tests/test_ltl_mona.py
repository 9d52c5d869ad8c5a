"""Cross-check ``nwnlib.ltl.to_dfa`` against a third-party translator: ltlf2dfa + MONA.

ltlf2dfa (2.0.0) turns an LTLf formula into a MONA program (WS1S over the trace positions ``$``,
the formula evaluated at position 0) and MONA builds its minimal DFA. ltlf2dfa is not
process-safe (it writes ``automa.mona`` into its own package folder), so this module only asks it
for the program text (``MonaProgram(formula).mona_program()``), writes it under ``tmp_path``, runs
``mona -q -u -w FILE`` and reads MONA's text output itself.

Reading MONA's DFA, as ltlf2dfa's own ``output2dot`` does: MONA's initial state 0 reads one dummy
letter (every one of its transitions is all don't-care, to one state); the state it leads to
(state 1; ``output2dot`` draws ``init -> 1`` and drops state 0's edges) reads the trace's first
letter, and trace letter i is MONA's letter i + 1. A transition is a bit pattern over MONA's free
variables (ltlf2dfa's propositions, upper-cased), ``X`` = don't care. An unsatisfiable formula
gives a one-state DFA whose state 0 loops on everything (``output2dot``: ``UNSAT_DOT``).

What differs from ours: MONA's DFA also decides the empty trace, which is no LTLf trace (n >= 1).
``G !a`` on the empty trace is true for MONA (state 1 accepting) while our initial state is never
accepting. So "same language" means: same verdict on every non-empty trace (a product BFS over
pairs of states, reading every letter over the union of propositions, looking for a pair with
different acceptance reached after >= 1 letter). And "same size" compares our state count with the
minimal DFA of MONA's language less the empty word (MONA's states reachable from state 1, plus a
fresh non-accepting copy of state 1, minimised here by Moore refinement). MONA's own count includes
the dummy state 0; when state 1 accepts (MONA accepts the empty trace) the two counts may differ by
one either way.
"""

from __future__ import annotations

import itertools
import random
import re
import shutil
import subprocess
from collections import deque
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import pytest

from nwnlib.ltl import (
    FALSE,
    TRUE,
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
    holds,
    parse,
    to_dfa,
)

MONA = shutil.which("mona")
if MONA is None:
    pytest.skip("MONA is not on PATH (Debian package `mona`): the ltlf2dfa cross-check needs it",
                allow_module_level=True)

from ltlf2dfa.base import MonaProgram  # noqa: E402
from ltlf2dfa.ltlf2dfa import output2dot  # noqa: E402
from ltlf2dfa.parser.ltlf import LTLfParser  # noqa: E402

# -- the formulas ---------------------------------------------------------------------------
# docs/design.md §3, the paper's seven cases (low_level reuses the forbidden_zone normal mission).
SEVEN_CASES = {
    "forbidden_zone-normal": "F(y8 & F(y7 & F y5)) & G(!y10 & !y9 & !y6)",
    "forbidden_zone-spurious": "F(y8 & F(y7 & F y5))",
    "sequentiality-normal": "F(y1 & F(y2 & F(y3 & F(y4 & F y5))))",
    "sequentiality-spurious": "F(y1 & F(y4 & F(y3 & F(y2 & F y5))))",
    "mutual_exclusion-normal": "((F y1 & F y2 & G(!y3 & !y4)) | (F y3 & F y4 & G(!y1 & !y2))) & F y5",
    "mutual_exclusion-spurious": "(F y1 | F y3) & (F y2 | F y4) & F y5",
    "conditional_access-normal": "F(y1 & F(y2 & F(y6 & F(y7 & F y8)))) & G((y6 | y7) -> (y1 & y2))",
    "conditional_access-spurious": "F y1 & F y2 & F y6 & F y7 & F y8",
    "simultaneity-normal": "F(y3 & y4 & y5) & F y6",
    "simultaneity-spurious": "F y3 & F y4 & F y5 & F y6",
    "recurrency-normal": "F(y1 & F(y2 & F(y3 & F(y1 & F(y2 & F(y3 & F(y1 & F(y2 & F y3))))))))",
    "recurrency-spurious": "F(y1 & F(y2 & F(y3 & F(y1 & F(y2 & F(y3 & F(y3 & F(y2 & F y1))))))))",
}
# The authors' datasets (data/authors/NOTES.md), Φ = G(!y7 & !y8 & !y9 & !y10) written out.
_PHI = "G(!y7 & !y8 & !y9 & !y10)"
AUTHORS = {
    "Dataset1-normal": "F(y8 & F(y7 & F y5)) & G(!y10 & !y9 & !y6)",
    "Dataset1-spurious": "F(y8 & F(y7 & F y5))",
    "Dataset2-normal": "F(y3 & F(y2 & F(y6 & F(y5 & F y1)))) & G(!y10 & !y9 & !y8 & !y7) & G(y1 -> y5)",
    "Dataset2-spurious": "F(y3 & F(y1 & F(y5 & F(y6 & F y2)))) & G(!y10 & !y9 & !y8 & !y7) & G(y2 -> y6)",
    "Dataset3-normal": "F(y8 & y7 & y9 & y10)",
    "Dataset3-spurious": "F y8 & F y7 & F y9 & F y10",
    "Dataset4-normal": "F((y9 | y7) & F(y5 & y6)) & G !y3",
    "Dataset4-spurious-A": "F((y9 & y7) & F(y5 & y6)) & G !y3",
    "Dataset4-spurious-B": "F(y7 & F(y5 & y6)) & G !y3",
    "Dataset6-normal": f"F(y5 | y6) & G !(y5 & y6) & {_PHI}",
    "Dataset6-spurious": f"F(y4 & y5) & {_PHI}",
}
NAMED = {**SEVEN_CASES, **AUTHORS}


def random_formula(rng: random.Random, depth: int, props: tuple[str, ...]) -> Formula:
    """A random formula of depth <= ``depth`` over ``props`` using every operator and constant."""
    if depth == 0 or rng.random() < 0.15:
        return rng.choice((TRUE, FALSE)) if rng.random() < 0.1 else Prop(rng.choice(props))
    op = rng.choice((Not, Next, WeakNext, Eventually, Always,
                     And, Or, Implies, Iff, Until, Release, Until, Release))
    if op in (Not, Next, WeakNext, Eventually, Always):
        return op(random_formula(rng, depth - 1, props))
    return op(random_formula(rng, depth - 1, props), random_formula(rng, depth - 1, props))


def _random_formulas(n: int, seed: int = 20251017) -> list[Formula]:
    rng, out, seen = random.Random(seed), [], set()
    while len(out) < n:
        props = ("a", "b", "c", "d")[:rng.choice((1, 2, 3, 4, 4))]
        f = random_formula(rng, rng.choice((2, 3, 4, 4, 5)), props)
        if f not in seen:
            seen.add(f)
            out.append(f)
    return out


RANDOM = _random_formulas(300)


# -- our AST -> ltlf2dfa text ----------------------------------------------------------------
_LTLF2DFA_NAME = re.compile(r"[a-z][a-z0-9_]*")
_LTLF2DFA_UNARY = {Not: "!", Next: "X", WeakNext: "WX", Eventually: "F", Always: "G"}
_LTLF2DFA_BINARY = {And: "&", Or: "|", Implies: "->", Iff: "<->", Until: "U", Release: "R"}


def to_ltlf2dfa(f: Formula) -> str:
    """ltlf2dfa's syntax, fully parenthesised (its U, R, ->, <-> are n-ary; we never rely on it)."""
    if isinstance(f, Const):
        return "true" if f.value else "false"
    if isinstance(f, Prop):
        if not _LTLF2DFA_NAME.fullmatch(f.name) or f.name in ("true", "false", "last"):
            raise ValueError(f"ltlf2dfa cannot name the proposition {f.name!r}")
        return f.name
    if type(f) in _LTLF2DFA_UNARY:
        return f"{_LTLF2DFA_UNARY[type(f)]}({to_ltlf2dfa(f.arg)})"
    if type(f) in _LTLF2DFA_BINARY:
        return f"({to_ltlf2dfa(f.left)} {_LTLF2DFA_BINARY[type(f)]} {to_ltlf2dfa(f.right)})"
    raise TypeError(f"not a formula: {f!r}")


@cache
def _ltlf2dfa_parser() -> LTLfParser:
    return LTLfParser()


# -- MONA ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class MonaDFA:
    """MONA's DFA as printed by ``mona -w`` (states numbered by MONA)."""

    variables: tuple[str, ...]  # lower-cased free variables = propositions, in pattern order
    initial: int                # MONA's initial state (0), which reads the dummy letter
    start: int                  # the state after the dummy letter: it reads trace letter 0
    accepting: frozenset[int]
    n_states: int               # MONA's count, the dummy initial state included
    transitions: dict[int, tuple[tuple[str, int], ...]]  # state -> ((pattern, target), ...)
    output: str

    def step(self, state: int, letter: frozenset[str]) -> int:
        bits = ["1" if v in letter else "0" for v in self.variables]
        hits = [t for pat, t in self.transitions[state]
                if all(p in ("X", b) for p, b in zip(pat, bits, strict=True))]
        assert len(hits) == 1, f"state {state}, letter {sorted(letter)}: targets {hits}\n{self.output}"
        return hits[0]

    def accepts(self, trace: list[frozenset[str]]) -> bool:
        """MONA's verdict on a trace (the dummy letter first, as ``output2dot`` reads it)."""
        s = self.start
        for letter in trace:
            s = self.step(s, letter)
        return s in self.accepting


_STATE_LINE = re.compile(r"State (\d+):\s*([01X]*)\s*->\s*state (\d+)")


def parse_mona(output: str) -> MonaDFA:
    variables: tuple[str, ...] | None = None
    initial = n_states = None
    accepting: frozenset[int] = frozenset()
    transitions: dict[int, list[tuple[str, int]]] = {}
    for line in output.splitlines():
        if line.startswith("DFA for formula with free variables:"):
            variables = tuple(v.lower() for v in line.split(":", 1)[1].split())
        elif line.startswith("Initial state:"):
            initial = int(line.split(":", 1)[1])
        elif line.startswith("Accepting states:"):
            accepting = frozenset(int(s) for s in line.split(":", 1)[1].split())
        elif m := re.match(r"Automaton has (\d+) states?", line):
            n_states = int(m.group(1))
        elif m := _STATE_LINE.fullmatch(line.strip()):
            src, pat, dst = int(m.group(1)), m.group(2), int(m.group(3))
            assert variables is not None and len(pat) == len(variables), line
            transitions.setdefault(src, []).append((pat, dst))
    assert variables is not None and initial is not None and n_states is not None, output
    assert sorted(transitions) == list(range(n_states)), output
    dummy = {t for _, t in transitions[initial]}
    assert len(dummy) == 1, f"MONA's initial state does not read one dummy letter:\n{output}"
    (start,) = dummy
    assert start == (1 if n_states > 1 else 0), f"not the state output2dot starts from:\n{output}"
    return MonaDFA(variables, initial, start, accepting, n_states,
                   {s: tuple(ts) for s, ts in transitions.items()}, output)


def mona_program(f: Formula) -> str:
    return MonaProgram(_ltlf2dfa_parser()(to_ltlf2dfa(f))).mona_program()


def run_mona(program: str, folder: Path) -> str:
    path = folder / "formula.mona"
    path.write_text(program, encoding="utf-8")
    proc = subprocess.run([MONA, "-q", "-u", "-w", str(path)], capture_output=True, text=True,
                          timeout=120, check=False)
    assert proc.returncode == 0 and "Transitions:" in proc.stdout, (
        f"mona failed (rc {proc.returncode}) on\n{program}\n{proc.stdout}\n{proc.stderr}")
    return proc.stdout


def mona_dfa(f: Formula, folder: Path) -> MonaDFA:
    return parse_mona(run_mona(mona_program(f), folder))


# -- comparing -------------------------------------------------------------------------------
def all_letters(props) -> list[frozenset[str]]:
    props = sorted(props)
    return [frozenset(p for p, bit in zip(props, bits, strict=True) if bit)
            for bits in itertools.product((False, True), repeat=len(props))]


def distinguishing_trace(f: Formula, mona: MonaDFA, extra_props=()) -> list[frozenset[str]] | None:
    """A shortest non-empty trace on which our DFA and MONA's disagree, or None (same language).

    Breadth-first over pairs (our state, MONA state) reading every letter over the union of both
    alphabets; the pair of initial states is a virtual root, so a pair is checked only when it is
    reached after >= 1 letter (the empty trace is no LTLf trace).
    """
    dfa = to_dfa(f)
    letters = all_letters(set(dfa.props) | set(mona.variables) | set(extra_props))
    codes = [dfa.code(w) for w in letters]
    mona_row: dict[int, list[int]] = {}
    parent: dict[tuple[int, int], tuple[tuple[int, int] | None, int]] = {}
    queue: deque[tuple[int, int] | None] = deque([None])
    while queue:
        pair = queue.popleft()
        s, m = pair if pair is not None else (dfa.initial, mona.start)
        if m not in mona_row:
            mona_row[m] = [mona.step(m, w) for w in letters]
        for i, code in enumerate(codes):
            nxt = (dfa.table[s][code], mona_row[m][i])
            if nxt in parent:
                continue
            parent[nxt] = (pair, i)
            if (nxt[0] in dfa.accepting) != (nxt[1] in mona.accepting):
                trace, node = [], nxt
                while node is not None:
                    node, i_ = parent[node]
                    trace.append(letters[i_])
                return trace[::-1]
            queue.append(nxt)
    return None


def moore_size(table: dict[int, list[int]], accepting: set[int], initial: int) -> int:
    """The number of states of the minimal DFA (Moore refinement on the reachable part)."""
    reach, todo = {initial}, [initial]
    while todo:
        for t in table[todo.pop()]:
            if t not in reach:
                reach.add(t)
                todo.append(t)
    block = {s: int(s in accepting) for s in reach}
    while True:
        sig = {s: (block[s], *(block[t] for t in table[s])) for s in reach}
        ids = {v: i for i, v in enumerate(sorted(set(sig.values())))}
        new = {s: ids[sig[s]] for s in reach}
        if len(ids) == len(set(block.values())):
            return len(ids)
        block = new


def mona_sizes(mona: MonaDFA) -> tuple[int, int]:
    """(MONA's states reachable from the start state, the minimal DFA size of its language less ε)."""
    letters = all_letters(mona.variables)
    table = {s: [mona.step(s, w) for w in letters] for s in range(mona.n_states)}
    reach = moore_size(table, set(mona.accepting), mona.start)  # MONA's DFA is minimal already
    fresh = mona.n_states  # a non-accepting copy of the start state: it rejects the empty trace
    table[fresh] = table[mona.start]
    return reach, moore_size(table, set(mona.accepting), fresh)


def _verdicts(f: Formula, mona: MonaDFA, trace: list[frozenset[str]]) -> str:
    shown = [sorted(w) for w in trace]
    return (f"distinguishing trace {shown}: ours {to_dfa(f).accepts(trace)}, MONA "
            f"{mona.accepts(trace)}, direct semantics (holds) {holds(f, trace)}")


def check_same(f: Formula, folder: Path) -> MonaDFA:
    mona = mona_dfa(f, folder)
    trace = distinguishing_trace(f, mona)
    assert trace is None, f"{f}: {_verdicts(f, mona, trace)}\nltlf2dfa text: {to_ltlf2dfa(f)}"
    reach, expected = mona_sizes(mona)
    assert reach == mona.n_states - (mona.start != mona.initial), (
        f"{f}: MONA's DFA less its dummy state 0 is not minimal")
    ours = to_dfa(f).n_states
    assert ours == expected, (f"{f}: ours {ours} states, minimal DFA of MONA's language less the "
                              f"empty trace {expected} (MONA: {mona.n_states} with its dummy state)")
    if mona.start not in mona.accepting:  # MONA rejects the empty trace: the same language
        assert ours == reach
    return mona


# -- tests -----------------------------------------------------------------------------------
@pytest.mark.parametrize("text", list(NAMED.values()), ids=list(NAMED))
def test_named_formulas_same_language_and_size(text, tmp_path):
    check_same(parse(text), tmp_path)


@pytest.mark.parametrize("f", RANDOM, ids=[f"r{i:03d}" for i in range(len(RANDOM))])
def test_random_formulas_same_language_and_size(f, tmp_path):
    check_same(f, tmp_path)


def test_random_formulas_cover_every_operator():
    kinds = {type(g) for f in RANDOM for g in f.subformulas()}
    kinds |= {g for f in RANDOM for g in f.subformulas() if isinstance(g, Const)}
    assert kinds >= {Prop, TRUE, FALSE, Not, Next, WeakNext, Eventually, Always, And, Or, Implies,
                     Iff, Until, Release}
    assert {len(f.props) for f in RANDOM} >= {1, 2, 3, 4}


# Our reading of MONA's output against ltlf2dfa's own (output2dot draws init -> 1, drops state 0).
_DOT_EDGE = re.compile(r'\s*(\d+) -> (\d+) \[label="([^"]*)"\];')
_DOT_GUARD = re.compile(r"[a-z0-9_ ~&|()]*")


def _dot_guard(label: str, letter: frozenset[str]) -> bool:
    """ltlf2dfa's guard (sympy's str, lower-cased: ~ & | true false) on a letter."""
    assert _DOT_GUARD.fullmatch(label), label
    py = re.sub(r"[a-z_][a-z0-9_]*", lambda m: {"true": "True", "false": "False"}.get(
        m.group(), repr(m.group() in letter)), label)
    py = py.replace("~", " not ").replace("&", " and ").replace("|", " or ")
    return bool(eval(py, {"__builtins__": {}}))  # noqa: S307 (only True/False/not/and/or/())


@pytest.mark.parametrize("text", [NAMED["forbidden_zone-normal"], NAMED["mutual_exclusion-normal"],
                                  NAMED["Dataset4-normal"], "G !a", "X true", "a U b", "false"])
def test_mona_reading_mirrors_output2dot(text, tmp_path):
    f = parse(text)
    output = run_mona(mona_program(f), tmp_path)
    mona, dot = parse_mona(output), output2dot(output)
    assert "init -> 1;" in dot
    if mona.n_states == 1:  # unsatisfiable: output2dot answers its fixed one-state DOT
        assert "Formula is unsatisfiable" in output and not mona.accepting
        return
    acc = re.search(r"node \[shape = doublecircle\];([^\n]*)", dot).group(1)
    assert frozenset(int(s) for s in re.findall(r"\d+", acc)) == mona.accepting
    edges = [(int(a), int(b), g) for a, b, g in _DOT_EDGE.findall(dot)]
    assert {a for a, _, _ in edges} == set(range(1, mona.n_states))  # state 0 dropped
    for w in all_letters(mona.variables):
        for s in range(1, mona.n_states):
            (target,) = [b for a, b, g in edges if a == s and _dot_guard(g, w)]
            assert target == mona.step(s, w)


def test_mona_encoding_of_positions_and_empty_trace(tmp_path):
    """Trace letter i is MONA's letter i + 1; MONA also decides the empty trace, we do not."""
    nxt = mona_dfa(parse("X true"), tmp_path)           # a next position exists: length >= 2
    assert [nxt.accepts([frozenset()] * n) for n in range(4)] == [False, False, True, True]
    assert mona_dfa(parse("a"), tmp_path).accepts([frozenset({"a"})])
    safe = mona_dfa(parse("G !a"), tmp_path)
    assert safe.start in safe.accepting                 # MONA: G !a holds on the empty trace
    assert to_dfa("G !a").initial not in to_dfa("G !a").accepting
    assert (to_dfa("G !a").n_states, safe.n_states, mona_sizes(safe)) == (3, 3, (2, 3))
    weak = mona_dfa(parse("N false"), tmp_path)         # "this is the last position"
    assert [weak.accepts([frozenset()] * n) for n in range(3)] == [True, True, False]
    unsat = mona_dfa(parse("a & !a"), tmp_path)
    assert (unsat.n_states, unsat.start, unsat.accepting) == (1, 0, frozenset())


def test_converter_text():
    f = parse("G((y6 | y7) -> (y1 & y2)) & X y1 U N !y3 R (true <-> false)")
    text = "(G(((y6 | y7) -> (y1 & y2))) & (X(y1) U (WX(!(y3)) R (true <-> false))))"
    assert to_ltlf2dfa(f) == text
    assert str(_ltlf2dfa_parser()(text)) == text  # ltlf2dfa reads the tree we meant
    with pytest.raises(ValueError):
        to_ltlf2dfa(parse("Y1"))


def test_distinguishing_trace_finds_a_difference(tmp_path):
    """The comparison is not vacuous: MONA's DFA of F b against our DFA of F a."""
    mona = mona_dfa(parse("F b"), tmp_path)
    trace = distinguishing_trace(parse("F a"), mona)
    assert trace is not None and len(trace) == 1
    assert holds("F a", trace) != mona.accepts(trace)
