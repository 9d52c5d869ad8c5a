"""Tests of ``nwnlib.ltl``: LTLf parser, semantics, minimal DFA, guards and monitor (docs/design.md §3).

Oracles used here, all independent of the DFA construction: ASTs and error columns written out
by hand; the literal semantics ``holds`` (itself checked against textbook dualities and hand
traces); brute-force searches over the DFA's own table (distinguishing words, reachability,
traps); and Myhill–Nerode classes counted from ``holds`` on bounded sets of words.
"""

from __future__ import annotations

import functools
import itertools
import re
from collections import deque

import graphviz
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nwnlib.ltl import (
    DFA,
    FALSE,
    TRUE,
    Always,
    And,
    Eventually,
    Formula,
    Guard,
    Iff,
    Implies,
    LTLSyntaxError,
    Next,
    Not,
    Or,
    Prop,
    Release,
    Until,
    Verdict,
    WeakNext,
    holds,
    monitor,
    monitor_batch,
    parse,
    to_dfa,
)

a, b, c, d = Prop("a"), Prop("b"), Prop("c"), Prop("d")


def tr(*letters: str) -> list[frozenset[str]]:
    """A trace, one argument per position: ``tr("y1 y2", "")`` is ``[{y1, y2}, {}]``."""
    return [frozenset(w.split()) for w in letters]


# The paper's twelve missions: the normal and spurious one of six cases (docs/design.md §3 table).
MISSIONS = {
    "forbidden_zone": "F(y8 & F(y7 & F y5)) & G(!y10 & !y9 & !y6)",
    "forbidden_zone/spurious": "F(y8 & F(y7 & F y5))",
    "sequentiality": "F(y1 & F(y2 & F(y3 & F(y4 & F y5))))",
    "sequentiality/spurious": "F(y1 & F(y4 & F(y3 & F(y2 & F y5))))",
    "mutual_exclusion": "((F y1 & F y2 & G(!y3 & !y4)) | (F y3 & F y4 & G(!y1 & !y2))) & F y5",
    "mutual_exclusion/spurious": "(F y1 | F y3) & (F y2 | F y4) & F y5",
    "conditional_access": "F(y1 & F(y2 & F(y6 & F(y7 & F y8)))) & G((y6 | y7) -> (y1 & y2))",
    "conditional_access/spurious": "F y1 & F y2 & F y6 & F y7 & F y8",
    "simultaneity": "F(y3 & y4 & y5) & F y6",
    "simultaneity/spurious": "F y3 & F y4 & F y5 & F y6",
    "recurrency": "F(y1 & F(y2 & F(y3 & F(y1 & F(y2 & F(y3 & F(y1 & F(y2 & F y3))))))))",
    "recurrency/spurious": "F(y1 & F(y2 & F(y3 & F(y1 & F(y2 & F(y3 & F(y3 & F(y2 & F y1))))))))",
}


# -- 1. parser ---------------------------------------------------------------------------------
SYNTAX = [
    ("a", a), ("true", TRUE), ("false", FALSE), ("(a)", a), ("((a))", a),
    ("F a", Eventually(a)), ("<> a", Eventually(a)), ("◇a", Eventually(a)), ("F(a)", Eventually(a)),
    ("G a", Always(a)), ("[] a", Always(a)), ("□a", Always(a)),
    ("X a", Next(a)), ("N a", WeakNext(a)),
    ("!a", Not(a)), ("~a", Not(a)), ("¬a", Not(a)), ("!!a", Not(Not(a))),
    ("a U b", Until(a, b)), ("a R b", Release(a, b)),
    ("a & b", And(a, b)), ("a && b", And(a, b)), ("a ∧ b", And(a, b)),
    ("a | b", Or(a, b)), ("a || b", Or(a, b)), ("a ∨ b", Or(a, b)),
    ("a -> b", Implies(a, b)), ("a → b", Implies(a, b)),
    ("a <-> b", Iff(a, b)), ("a ↔ b", Iff(a, b)),
    ("a&&b||c", Or(And(a, b), c)), ("a<->b->c", Iff(a, Implies(b, c))),
    # precedence and associativity
    ("a -> b -> c", Implies(a, Implies(b, c))),
    ("a U b U c", Until(a, Until(b, c))),
    ("a R b U c", Release(a, Until(b, c))),
    ("!a & b", And(Not(a), b)),
    ("F a U b", Until(Eventually(a), b)),
    ("a U F b", Until(a, Eventually(b))),
    ("a | b & c", Or(a, And(b, c))),
    ("a & b | c", Or(And(a, b), c)),
    ("a & b & c", And(And(a, b), c)),
    ("a | b | c", Or(Or(a, b), c)),
    ("a <-> b <-> c", Iff(Iff(a, b), c)),
    ("a -> b <-> c", Iff(Implies(a, b), c)),
    ("a | b -> c", Implies(Or(a, b), c)),
    ("a & b U c", And(a, Until(b, c))),
    ("(a -> b) -> c", Implies(Implies(a, b), c)),
    ("a U (b U c)", Until(a, Until(b, c))),
    ("(a U b) U c", Until(Until(a, b), c)),
    ("F G a", Eventually(Always(a))), ("X N !a", Next(WeakNext(Not(a)))),
    ("!(a & b)", Not(And(a, b))), ("G(a -> F b)", Always(Implies(a, Eventually(b)))),
    ("!true | false", Or(Not(TRUE), FALSE)),
    # identifiers that start like keywords are propositions
    ("Fy3", Prop("Fy3")), ("F1", Prop("F1")), ("X_a", Prop("X_a")), ("true1", Prop("true1")),
    ("FGa", Prop("FGa")), ("_u", Prop("_u")), ("Ua", Prop("Ua")), ("F Fy3", Eventually(Prop("Fy3"))),
    ("a U Ub", Until(a, Prop("Ub"))),
    ("F(y1 & F(y2 & F y3))", Eventually(And(Prop("y1"), Eventually(And(Prop("y2"),
                                                                        Eventually(Prop("y3"))))))),
    ("◇(y1 ∧ ◇ y2)", Eventually(And(Prop("y1"), Eventually(Prop("y2"))))),
]


@pytest.mark.parametrize("text, expected", SYNTAX, ids=[t for t, _ in SYNTAX])
def test_parse_syntax_forms(text, expected):
    f = parse(text)
    assert f == expected
    assert parse(str(f)) == f
    assert parse(f"  ( {text} )\t") == expected


def test_formulas_are_hashable_values():
    f, g = parse("F(a & X b)"), parse("<>(a && X b)")
    assert f == g and f is not g and hash(f) == hash(g)
    assert {f: 1}[g] == 1 and len({f, g, parse("◇(a ∧ X b)")}) == 1
    # different operators over the same argument are different formulas
    assert len({Not(a), Next(a), WeakNext(a), Eventually(a), Always(a)}) == 5
    assert len({And(a, b), Or(a, b), Until(a, b), Release(a, b), Implies(a, b), Iff(a, b)}) == 6
    assert And(a, b) != And(b, a)
    assert parse("a & b & c").props == frozenset("abc")


# -- 2. errors ---------------------------------------------------------------------------------
ERRORS = [
    # text, column, token
    ("F(y1 & F y2))", 13, ")"),   # F=1 (=2 y1=3,4 ' '=5 &=6 ' '=7 F=8 ' '=9 y2=10,11 )=12 )=13
    ("F(y1 & F(y2)))", 14, ")"),  # ... F=8 (=9 y2=10,11 )=12 )=13, the extra ) is 14
    ("(a & b", 7, ""),            # ends (length 6) while a ')' is expected: column 7
    ("((a)", 5, ""), ("", 1, ""), ("   ", 4, ""), ("F", 2, ""),
    ("a &", 4, ""),               # a=1 ' '=2 &=3, end at 4
    ("& a", 1, "&"), ("a b", 3, "b"), ("(a", 3, ""), ("a)", 2, ")"), ("()", 2, ")"),
    ("#", 1, "#"), ("a $ b", 3, "$"),
    ("G(a # b)", 5, "#"),         # G=1 (=2 a=3 ' '=4 #=5
    ("[", 1, "["), ("[ ] a", 1, "["), ("<", 1, "<"), ("a < b", 3, "<"),
    ("a - b", 3, "-"), ("a <- b", 3, "<"), ("U a", 1, "U"), ("a U", 4, ""), ("R", 1, "R"),
    ("a -> -> b", 6, "->"),       # a=1 ' '=2 ->=3,4 ' '=5 ->=6
    ("true false", 6, "false"),
    ("F G", 4, ""),
    ("FG a", 4, "a"),             # "FG" is one proposition, then a second atom at 4
]


@pytest.mark.parametrize("text, column, token", ERRORS, ids=[repr(t) for t, _, _ in ERRORS])
def test_syntax_errors(text, column, token):
    with pytest.raises(LTLSyntaxError) as info:
        parse(text)
    e = info.value
    assert isinstance(e, ValueError)
    assert (e.column, e.token, e.text) == (column, token, text)
    assert f'at column {column} in "{text}"' in str(e)
    if token:
        assert f"unexpected {token!r}" in str(e)


def test_error_message_format():
    with pytest.raises(ValueError, match=re.escape('''unexpected ')' at column 13 in "F(y1 & F y2))"''')):
        parse("F(y1 & F y2))")


@pytest.mark.parametrize("text", ["(" * 200 + "a" + ")" * 200, "(" * 200 + "a"], ids=["valid", "unbalanced"])
def test_deep_nesting_parses_or_raises_syntax_error(text):
    # Valid (or merely unbalanced) text must give a formula or LTLSyntaxError, never RecursionError.
    try:
        f = parse(text)
    except LTLSyntaxError:
        assert text.count("(") != text.count(")")
    except RecursionError:
        pytest.fail(f"RecursionError from parse on {len(text)} characters nested {text.count('(')} deep")
    else:
        assert f.props == {"a"}


FUZZ_ALPHABET = "FGXNUR!~¬&|∧∨→↔◇□-<>[]()#$ abxy1_"


@settings(max_examples=400)
@given(st.text(alphabet=FUZZ_ALPHABET, max_size=30))
def test_arbitrary_text_parses_or_raises_syntax_error(text):
    try:
        f = parse(text)
    except LTLSyntaxError as e:
        assert e.text == text
        assert 1 <= e.column <= len(text) + 1
        assert text[e.column - 1:].startswith(e.token)
        assert (e.token == "") == (e.column == len(text) + 1)
        assert f"at column {e.column}" in str(e)
    else:
        assert isinstance(f, Formula)
        assert parse(str(f)) == f


# -- strategies ---------------------------------------------------------------------------------
UNARY = (Not, Next, WeakNext, Eventually, Always)
BINARY = (And, Or, Implies, Iff, Until, Release)


@functools.cache
def formulas(names: tuple[str, ...], depth: int) -> st.SearchStrategy[Formula]:
    """Random formulas of depth <= ``depth`` over ``names``, with every operator and both constants."""
    leaf = st.sampled_from([Prop(n) for n in names] * 3 + [TRUE, FALSE])
    if depth == 0:
        return leaf
    sub = formulas(names, depth - 1)
    unary = st.builds(lambda op, x: op(x), st.sampled_from(UNARY), sub)
    binary = st.builds(lambda op, x, y: op(x, y), st.sampled_from(BINARY), sub, sub)
    # no leaf above depth 3 and binary nodes twice as likely: formulas that mix propositions
    return st.one_of(*([] if depth > 3 else [leaf]), unary, binary, binary)


ABCD, ABC = ("a", "b", "c", "d"), ("a", "b", "c")  # a formula uses any 1-4 of them (or none)


def traces(names: tuple[str, ...], min_size: int = 1, max_size: int = 10):
    """Traces over subsets of ``names`` plus ``z``, a proposition no formula mentions (nor, often,
    some of ``names``)."""
    return st.lists(st.frozensets(st.sampled_from((*names, "z"))), min_size=min_size, max_size=max_size)


formula_and_trace = st.tuples(formulas(ABCD, 5), traces(ABCD))
small_formulas = formulas(ABC, 4)


def reach(dfa: DFA, s: int) -> set[int]:
    """States reachable from ``s`` (itself included), by breadth-first search over the table."""
    seen, todo = {s}, deque([s])
    while todo:
        for t in dfa.table[todo.popleft()]:
            if t not in seen:
                seen.add(t)
                todo.append(t)
    return seen


def traps_and_sinks(dfa: DFA) -> tuple[set[int], set[int]]:
    """Independently: states that cannot reach acceptance, and accepting states that cannot leave it."""
    r = {s: reach(dfa, s) for s in range(dfa.n_states)}
    traps = {s for s in r if not r[s] & dfa.accepting}
    sinks = {s for s in r if r[s] <= dfa.accepting}
    return traps, sinks


# -- 3. properties against the literal semantics ----------------------------------------------
@given(formula_and_trace)
def test_dfa_and_monitor_agree_with_semantics(case):
    f, t = case
    truth = holds(f, t)
    dfa = to_dfa(f)
    assert dfa.accepts(t) == truth
    assert monitor(f, t).satisfied == truth
    assert monitor(dfa, t).satisfied == truth
    assert parse(str(f)) == f
    assert holds(str(f), t) == truth


@given(formula_and_trace)
def test_semantics_dualities(case):
    # Textbook LTLf identities: a bug in one clause of ``holds`` breaks one of these.
    g, t = case
    for i in range(len(t)):
        h = functools.partial(holds, trace=t, i=i)
        assert h(Always(g)) == (not h(Eventually(Not(g))))
        assert h(Eventually(g)) == h(Until(TRUE, g))
        assert h(Release(g, b)) == (not h(Until(Not(g), Not(b))))
        assert h(WeakNext(g)) == (not h(Next(Not(g))))
        assert h(Next(g)) == (i + 1 < len(t) and h(g, i=i + 1))
        assert h(Until(g, b)) == (h(b) or (h(g) and h(Next(Until(g, b)))))
        assert h(Iff(g, b)) == (h(Implies(g, b)) and h(Implies(b, g)))


@given(st.data())
def test_monitor_batch_equals_monitor(data):
    f = data.draw(formulas(ABCD, 5))
    ts = data.draw(st.lists(traces(ABCD), min_size=1, max_size=6))
    batch = monitor_batch(f, ts)
    assert len(batch) == len(ts)
    for k, t in enumerate(ts):
        v = monitor(f, t)
        assert batch[k] == v
        assert bool(batch.satisfied[k]) == v.satisfied
        assert int(batch.decided_at[k]) == (-1 if v.decided_at is None else v.decided_at)


@settings(max_examples=150)
@given(st.data())
def test_decided_at_is_final(data):
    f = data.draw(formulas(ABC, 5))
    t = data.draw(traces(ABC))
    v = monitor(f, t)
    dfa = to_dfa(f)
    states = dfa.run(t)
    traps, sinks = traps_and_sinks(dfa)
    decided = traps | sinks
    if v.decided_at is None:
        assert states[-1] not in traps and states[-1] not in sinks
        assert not decided & set(states)
        return
    i = v.decided_at
    assert 0 <= i < len(t)
    assert states[i] in decided and not decided & set(states[:i])
    assert all(holds(f, t[:j + 1]) == v.satisfied for j in range(i, len(t)))
    for _ in range(4):
        u = t[:i + 1] + data.draw(traces(ABC, min_size=0, max_size=6))
        assert all(holds(f, u[:j + 1]) == v.satisfied for j in range(i, len(u)))


# -- 4. minimality and shape of the DFA --------------------------------------------------------
def distinguishable(dfa: DFA, p: int, q: int) -> bool:
    """Is there a word of length <= n_states leading (p, q) to states of different acceptance?"""
    frontier, seen = {(p, q)}, {(p, q)}
    for _ in range(dfa.n_states + 1):
        if any((x in dfa.accepting) != (y in dfa.accepting) for x, y in frontier):
            return True
        frontier = {(dfa.table[x][k], dfa.table[y][k]) for x, y in frontier
                    for k in range(1 << len(dfa.props))} - seen
        seen |= frontier
    return False


def all_letters(props) -> list[frozenset[str]]:
    return [frozenset(s) for r in range(len(props) + 1) for s in itertools.combinations(props, r)]


@given(small_formulas)
def test_dfa_is_minimal_complete_and_reachable(f):
    dfa = to_dfa(f)
    n = dfa.n_states
    assert set(dfa.props) == f.props and len(dfa.props) == len(f.props)
    assert dfa.initial == 0 and n == len(dfa.table) >= 1
    assert all(len(row) == 2 ** len(dfa.props) and set(row) <= set(range(n)) for row in dfa.table)
    assert dfa.accepting <= set(range(n))
    assert dfa.array.shape == (n, 2 ** len(dfa.props)) and dfa.array.tolist() == [list(r) for r in dfa.table]
    assert reach(dfa, 0) == set(range(n))
    for p, q in itertools.combinations(range(n), 2):
        assert distinguishable(dfa, p, q), (str(f), p, q)
    traps, sinks = traps_and_sinks(dfa)
    assert dfa.traps == traps
    assert dfa.accepting_sinks == sinks
    assert dfa.decided == traps | sinks
    # step/run agree with the table as read through guards (no reliance on the letter coding)
    for s in range(n):
        for letter in all_letters(dfa.props):
            assert dfa.step(s, letter) == dfa.step(s, letter | {"z"})
            assert dfa.guard(s, dfa.step(s, letter))(letter)


# -- 5. guards ---------------------------------------------------------------------------------
def cube_holds(cube, letter) -> bool:
    return all((p in letter) == v for p, v in cube)


def check_guard(g: Guard, props) -> None:
    """Disjoint cubes over ``props`` whose union is the guard; ``str`` parses back to it."""
    letters = all_letters(g.props)
    text = parse(str(g))
    assert text.props <= set(props)
    assert all(isinstance(x, (Prop, Not, And, Or, type(TRUE))) for x in text.subformulas())
    for cube in g.cubes:
        names = [p for p, _ in cube]
        assert set(names) <= set(props) and len(names) == len(set(names))
    for letter in letters:
        hits = sum(cube_holds(cube, letter) for cube in g.cubes)
        assert hits <= 1, (str(g), sorted(letter))
        assert (hits == 1) == g(letter)
        assert holds(text, [letter]) == g(letter)


@pytest.mark.parametrize("k", [0, 1, 2, 3])
def test_every_guard_over_few_props(k):
    props = ("p", "q", "r")[:k]
    for codes in itertools.product([False, True], repeat=2 ** k):  # every Boolean function
        g = Guard(props, frozenset(i for i, x in enumerate(codes) if x))
        check_guard(g, props)
        assert {sum(1 << i for i, p in enumerate(props) if p in w) for w in all_letters(props)
                if g(w)} == g.codes


@given(st.frozensets(st.integers(0, 15)))
def test_guards_over_four_props(codes):
    check_guard(Guard(("a", "b", "c", "d"), codes), "abcd")


@given(small_formulas)
def test_dfa_guards_partition_the_letters(f):
    dfa = to_dfa(f)
    edges = list(dfa.edges())
    for s in range(dfa.n_states):
        out = [(g, t) for src, g, t in edges if src == s]
        targets = [t for _, t in out]
        assert targets == sorted(set(targets))
        for letter in all_letters(dfa.props):  # the guards out of s partition the letters
            assert [t for g, t in out if g(letter)] == [dfa.step(s, letter)]
    for _, g, _ in edges:
        assert g.codes and g.props == dfa.props
        check_guard(g, f.props)


@pytest.mark.parametrize("f", ["F((a & c) | b)", *MISSIONS.values()])
def test_dfa_guards_of_examples(f):
    for _, g, _ in to_dfa(f).edges():
        check_guard(g, parse(f).props)


def test_guard_example():
    dfa = to_dfa("F(y1 & F(y2 & F y3))")
    g = dfa.guard(0, 1)  # from the start, y1 without y2: one step of progress
    assert str(g) == "y1 & !y2" and g.cubes == ((("y1", True), ("y2", False)),)
    assert g({"y1", "y4"}) and not g({"y1", "y2"}) and not g(set())
    assert str(to_dfa("true").guard(0, 1)) == "true"
    assert str(dfa.guard(0, 0)) == "!y1"  # no y1: no progress


# -- 6. the paper's missions -------------------------------------------------------------------
ROUND = ("y1", "y2", "y3")
HAND = [  # mission, trace, verdict; why
    ("forbidden_zone", tr("y4", "y8", "y3", "y7", "y1", "y5"), Verdict(True, None)),  # G may still fail
    ("forbidden_zone", tr("y4", "y8", "y6", "y7", "y5"), Verdict(False, 2)),  # y6 at 2: trap
    ("forbidden_zone", tr("y9"), Verdict(False, 0)),                        # y9 at once
    ("forbidden_zone", tr("y8", "y5", "y7"), Verdict(False, None)),          # y5 before y7
    ("forbidden_zone", tr("y8 y7 y5"), Verdict(True, None)),                 # all three at once
    ("forbidden_zone/spurious", tr("y4", "y8", "y6", "y7", "y5", "y10"), Verdict(True, 4)),  # y6 ok
    ("forbidden_zone/spurious", tr("y5", "y8", "y7", "y1", "y5"), Verdict(True, 4)),  # 1st y5 too early
    ("forbidden_zone/spurious", tr("y5", "y7", "y8"), Verdict(False, None)),           # reversed
    ("sequentiality", tr("y4", "y1", "y2", "y3", "y4", "y5", "y6"), Verdict(True, 5)),
    ("sequentiality", tr("y1", "y4", "y3", "y2", "y5"), Verdict(False, None)),  # y2 after y3
    ("sequentiality", tr("y1 y2 y3 y4 y5"), Verdict(True, 0)),  # one position satisfies every F
    ("sequentiality/spurious", tr("y1", "y4", "y3", "y2", "y5"), Verdict(True, 4)),
    ("sequentiality/spurious", tr("y1", "y2", "y3", "y4", "y5"), Verdict(False, None)),  # no y3 after y4
    ("mutual_exclusion", tr("y1", "y2", "y5"), Verdict(True, None)),        # a y3 would still break it
    ("mutual_exclusion", tr("y3", "y5", "", "y4"), Verdict(True, None)),     # the other branch
    ("mutual_exclusion", tr("y1", "y4", "y5"), Verdict(False, 1)),           # y1 and y4: both G fail
    ("mutual_exclusion", tr("y1", "y2"), Verdict(False, None)),              # no y5 yet
    ("mutual_exclusion/spurious", tr("y1", "y4", "y5"), Verdict(True, 2)),
    ("mutual_exclusion/spurious", tr("y1", "y3", "y5", "y1"), Verdict(False, None)),  # no y2 nor y4
    ("conditional_access", tr("y1", "y2", "y1 y2 y6", "y1 y2 y7", "y8"), Verdict(True, None)),
    ("conditional_access", tr("y1", "y2", "y6", "y7", "y8"), Verdict(False, 2)),  # y6 without y1, y2
    ("conditional_access", tr("y1 y2 y7", "y8"), Verdict(False, None)),  # y6 never visited
    ("conditional_access/spurious", tr("y8", "y7", "y6", "y2", "y1"), Verdict(True, 4)),  # any order
    ("conditional_access/spurious", tr("y1", "y2", "y6", "y7"), Verdict(False, None)),    # no y8
    ("simultaneity", tr("y6", "y3 y4 y5"), Verdict(True, 1)),
    ("simultaneity", tr("y3", "y4", "y5", "y6"), Verdict(False, None)),  # never all three at once
    ("simultaneity/spurious", tr("y3", "y4", "y5", "y6"), Verdict(True, 3)),
    ("simultaneity/spurious", tr("y3 y4 y5"), Verdict(False, None)),  # no y6
    ("recurrency", tr(*ROUND * 2), Verdict(False, None)),  # two rounds only
    ("recurrency", tr(*ROUND * 3), Verdict(True, 8)),
    ("recurrency", tr(*ROUND * 2, "y3", "y2", "y1"), Verdict(False, None)),  # third round reversed
    ("recurrency/spurious", tr(*ROUND * 2, "y3", "y2", "y1"), Verdict(True, 8)),  # y3 at 5 serves twice
    ("recurrency/spurious", tr(*ROUND * 2, "y2", "y1"), Verdict(True, 7)),
    ("recurrency/spurious", tr(*ROUND * 3), Verdict(False, None)),  # no y1 after the last y2
    ("recurrency/spurious", tr(*ROUND, "y1", "y2", "y3"), Verdict(False, None)),
]


@pytest.mark.parametrize("mission, trace, verdict", HAND,
                         ids=[f"{m}-{i}" for i, (m, _, _) in enumerate(HAND)])
def test_missions_by_hand(mission, trace, verdict):
    f = MISSIONS[mission]
    assert holds(f, trace) == verdict.satisfied
    assert to_dfa(f).accepts(trace) == verdict.satisfied
    assert monitor(f, trace) == verdict
    assert monitor_batch(f, [trace])[0] == verdict


def test_missions_have_accepted_and_rejected_cases():
    for m in MISSIONS:
        assert {v.satisfied for mm, _, v in HAND if mm == m} == {True, False}, m


def test_eventually_decided_when_y5_first_appears():
    trace = tr("y4", "y8", "y6", "y7", "y5", "y5")  # y5 first appears (after y8, y7) at 4
    assert monitor("F y5", trace) == Verdict(True, 4)
    assert monitor(MISSIONS["forbidden_zone/spurious"], trace) == Verdict(True, 4)
    assert monitor(MISSIONS["forbidden_zone"], trace) == Verdict(False, 2)
    assert monitor("F y5", tr("y5")) == Verdict(True, 0)
    assert monitor("F y5", tr("y1", "y2")) == Verdict(False, None)


STATE_COUNTS = {  # what to_dfa gives; each checked independently below
    "forbidden_zone": 5, "forbidden_zone/spurious": 4, "sequentiality": 6,
    "sequentiality/spurious": 6, "mutual_exclusion": 15, "mutual_exclusion/spurious": 8,
    "conditional_access": 5, "conditional_access/spurious": 32, "simultaneity": 4,
    "simultaneity/spurious": 16, "recurrency": 10, "recurrency/spurious": 9,
}
SAFETY_PART = {"forbidden_zone", "mutual_exclusion", "conditional_access"}  # those with a G


def words(alphabet, n):
    return [w for k in range(n + 1) for w in itertools.product(alphabet, repeat=k)]


def nerode_classes(f: str, alphabet, n_prefix: int, n_suffix: int, witnesses=()) -> int:
    """Distinct residuals of the prefixes on the suffixes (words up to the bounds, plus every prefix
    and suffix of the witnesses), the empty trace being rejected: a lower bound on the number of
    Myhill–Nerode classes, computed with ``holds`` alone."""
    g = parse(f)
    prefixes, suffixes = set(words(alphabet, n_prefix)), set(words(alphabet, n_suffix))
    for w in witnesses:
        w = tuple(w)
        prefixes |= {w[:i] for i in range(len(w) + 1)}
        suffixes |= {w[i:] for i in range(len(w) + 1)}
    suffixes = sorted(suffixes, key=lambda v: (len(v), [sorted(x) for x in v]))
    return len({tuple(bool(u + v) and holds(g, u + v) for v in suffixes) for u in prefixes})


def nerode_setup(mission):
    """Letters: every subset of the mission's propositions (one letter reaches every state of these
    missions and one more tells them apart); for forbidden_zone y9 and y10 are dropped (they act like
    y6; fewer letters can only lower the count). Recurrency needs long words: singletons, words of
    length <= 2, and the prefixes/suffixes of the round sequence that the mission asks for."""
    props = sorted(parse(MISSIONS[mission]).props - {"y9", "y10"})
    if mission.startswith("recurrency"):
        letters = tr("", *ROUND)
        rounds = ROUND * 3 if mission == "recurrency" else ROUND * 2 + ("y2", "y1")
        return letters, 2, 2, [tr(*rounds)]
    return all_letters(props), 1, 1, []


@pytest.mark.parametrize("mission", list(MISSIONS))
def test_mission_state_counts(mission):
    f = MISSIONS[mission]
    dfa = to_dfa(f)
    assert dfa.n_states == STATE_COUNTS[mission]
    assert dfa.n_states == nerode_classes(f, *nerode_setup(mission))
    # Only the missions with a G part can be violated for good; only the others satisfied for good.
    assert len(dfa.traps) == (1 if mission in SAFETY_PART else 0)
    assert len(dfa.accepting_sinks) == (0 if mission in SAFETY_PART else 1)


# -- 7. caching and DOT ------------------------------------------------------------------------
def test_to_dfa_is_cached():
    f = parse("F(a & X(b U c))")
    assert to_dfa(f) is to_dfa(parse("<>(a ∧ X(b U c))")) is to_dfa("F(a & X(b U c))")
    assert to_dfa("F(a & X(b U c))") is to_dfa("F(a & X(b U c))")
    assert to_dfa("F a") is not to_dfa("G a")


@pytest.mark.parametrize("f", [*MISSIONS.values(), "true", "false", "G !y6", "a U (b R X c)"])
def test_to_dot_renders(f):
    dfa = to_dfa(f)
    dot = dfa.to_dot()
    nodes = dict(re.findall(r"^\s*q(\d+) \[([^\]]*)\]", dot, re.M))
    assert sorted(map(int, nodes)) == list(range(dfa.n_states))
    assert {int(q) for q, attrs in nodes.items() if "doublecircle" in attrs} == dfa.accepting
    assert len(re.findall(r"^\s*q\d+ -> q\d+", dot, re.M)) == len(list(dfa.edges()))
    svg = graphviz.Source(dot).pipe(format="svg")
    assert b"<svg" in svg
    hidden = dict(re.findall(r"^\s*q(\d+) \[([^\]]*)\]", dfa.to_dot(hide_traps=True), re.M))
    assert {int(q) for q in hidden} == set(range(dfa.n_states)) - dfa.traps
    assert b"<svg" in graphviz.Source(dfa.to_dot(hide_traps=True)).pipe(format="svg")


# -- 8. bad input ------------------------------------------------------------------------------
def test_empty_traces_are_rejected():
    f = parse("F a")
    with pytest.raises(ValueError):
        holds(f, [])
    with pytest.raises(ValueError):
        to_dfa(f).accepts([])
    with pytest.raises(ValueError):
        monitor(f, [])
    with pytest.raises(ValueError):
        monitor_batch(f, [tr("a"), []])


def test_step_with_a_bad_state():
    dfa = to_dfa("a U b")
    for bad in (-1, dfa.n_states, dfa.n_states + 5):
        with pytest.raises(ValueError):
            dfa.step(bad, {"a"})
    assert dfa.step(0, {"b"}) in dfa.accepting


def test_non_string_proposition():
    with pytest.raises(TypeError):
        holds("F a", [{"a"}, {1}])
    with pytest.raises(TypeError):
        holds("F a", [frozenset({None})])
