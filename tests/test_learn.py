"""The mission learner (issue "Learn the mission"): the pattern evaluators against the exact
monitor, language equivalence against brute force, the learner's counts against the monitor,
planted missions recovered from runs the NWN generator makes, noise, the budget, bad input."""

from __future__ import annotations

import itertools
import random

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nwnlib import ltl
from nwnlib.data.cases import Case
from nwnlib.data.generate import generate
from nwnlib.data.mine import disagreements, mine_runs
from nwnlib.ltl import patterns as pat
from nwnlib.ltl.compare import equivalent
from nwnlib.ltl.learn import LearnParams, confusion, learn
from nwnlib.ltl.patterns import Traces, conjunction, size
from nwnlib.ltl.syntax import (
    Always,
    And,
    Eventually,
    Implies,
    Next,
    Not,
    Or,
    Prop,
    Until,
    WeakNext,
)

ABC = ("a", "b", "c", "d")
letters = st.frozensets(st.sampled_from(ABC), max_size=3)
trace_lists = st.lists(st.lists(letters, min_size=1, max_size=8), min_size=1, max_size=12)
# every registered family's random instances (a family added to the registry is tested here)
patterns = st.one_of(*[st.builds(fam.cls.example, st.randoms(use_true_random=False), st.just(ABC))
                       for fam in pat.FAMILIES.values()])


@settings(max_examples=300)
@given(patterns, trace_lists)
def test_pattern_evaluation_equals_the_monitor(p, traces):
    got = p.holds(Traces.of(traces, ABC))
    want = ltl.monitor_batch(p.formula(), traces).satisfied
    assert got.tolist() == want.tolist(), (str(p), traces)
    assert p.size == size(p.formula())


@given(st.lists(st.lists(patterns, min_size=1, max_size=2), min_size=1, max_size=4), trace_lists)
def test_conjunction_prints_a_formula_of_the_same_meaning(clauses, traces):
    f = conjunction(clauses)
    assert ltl.parse(str(f)) == f
    t = Traces.of(traces, ABC)
    want = np.ones(len(traces), dtype=bool)
    for clause in clauses:
        want &= np.logical_or.reduce([p.holds(t) for p in clause])
    assert ltl.monitor_batch(f, traces).satisfied.tolist() == want.tolist()


# -- language equivalence against brute force ------------------------------------------------
def small_formulas(depth: int = 3) -> st.SearchStrategy:
    leaf = st.sampled_from([Prop(n) for n in ("a", "b", "c")])
    if depth == 0:
        return leaf
    sub = small_formulas(depth - 1)
    unary = st.builds(lambda op, x: op(x), st.sampled_from([Not, Next, WeakNext, Eventually, Always]), sub)
    binary = st.builds(lambda op, x, y: op(x, y), st.sampled_from([And, Or, Implies, Until]), sub, sub)
    return st.one_of(leaf, unary, binary)


def all_traces(props: tuple[str, ...], max_len: int):
    alphabet = [frozenset(c) for k in range(len(props) + 1) for c in itertools.combinations(props, k)]
    for n in range(1, max_len + 1):
        yield from itertools.product(alphabet, repeat=n)


@settings(max_examples=60)
@given(small_formulas(), small_formulas())
def test_equivalence_agrees_with_brute_force(f, g):
    r = equivalent(f, g)
    props = tuple(sorted(f.props | g.props)) or ("a",)
    differ = next((t for t in all_traces(props, 4) if ltl.holds(f, t) != ltl.holds(g, t)), None)
    if r.equal:
        assert differ is None, (str(f), str(g), differ)
    else:
        w = list(r.counterexample)
        assert ltl.holds(f, w) != ltl.holds(g, w)
        assert ltl.holds([f, g][r.accepted_by], w)
        if differ is not None:   # breadth-first: no shorter distinguishing trace exists
            assert len(w) <= len(differ)


def test_equivalence_of_the_papers_missions_in_other_words():
    assert equivalent("F(y3 & y4 & y5) & F y6", "F y6 & F(y5 & y4 & y3)").equal
    assert equivalent("G(!y10 & !y9 & !y6)", "G !y6 & G !y9 & G !y10").equal
    r = equivalent("F(y1 & F(y2 & F y3))", "F(y1 & F y3)")
    assert not r.equal and r.accepted_by == 1


# -- the learner's counts and formula --------------------------------------------------------
@settings(max_examples=40)
@given(trace_lists, st.data())
def test_whatever_it_returns_classifies_its_runs_with_the_counts_it_reports(traces, data):
    if len(traces) < 2:
        traces = traces * 2
    labels = data.draw(st.lists(st.sampled_from([0, 1]), min_size=len(traces), max_size=len(traces)))
    labels[0], labels[1] = 0, 1
    r = learn(traces, labels, max_error=0.45, validation=0, budget=5)
    flagged = [not ltl.holds(r.formula, t) for t in traces]   # the exact semantics, trace by trace
    pairs = list(zip(flagged, labels, strict=True))
    assert (r.train.tp, r.train.fp, r.train.fn, r.train.tn) == (
        pairs.count((True, 1)), pairs.count((True, 0)), pairs.count((False, 1)),
        pairs.count((False, 0)))
    assert r.train.n == len(traces)
    assert ltl.parse(str(r.formula)) == r.formula and r.size == size(r.formula)
    assert r.dfa_states == len(_told_apart(r.formula, traces))


def _told_apart(f, traces) -> list[list[frozenset[str]]]:
    """Words that no DFA of ``f`` can leave in one state: the access words of ``to_dfa(f)``'s
    states, each pair told apart by a suffix on which ``ltl.holds`` (the exact semantics, not the
    automaton) gives the two words different verdicts; so any DFA of ``f`` has at least as many
    states, and ``to_dfa(f)``, which has that many, agrees with ``holds`` on ``traces``."""
    d = ltl.to_dfa(f)
    assert [d.accepts(t) for t in traces] == [ltl.holds(f, t) for t in traces]
    letters = [frozenset(p for k, p in enumerate(d.props) if m >> k & 1)
               for m in range(1 << len(d.props))]

    def verdict(word):   # the empty trace is no LTLf trace: rejected
        return bool(word) and ltl.holds(f, word)

    access, queue = {d.initial: []}, [d.initial]
    for s in queue:
        for w in letters:
            if (t := d.step(s, w)) not in access:
                access[t] = access[s] + [w]
                queue.append(t)
    for s, t in itertools.combinations(sorted(access), 2):
        seen, frontier, suffix = {(s, t)}, [((s, t), [])], None
        while frontier and suffix is None:
            (a, b), u = frontier.pop(0)
            if (a in d.accepting) != (b in d.accepting):
                suffix = u
            for w in letters:
                if (nxt := (d.step(a, w), d.step(b, w))) not in seen:
                    seen.add(nxt)
                    frontier.append((nxt, u + [w]))
        assert suffix is not None, f"states {s} and {t} of {f}'s DFA have the same language"
        assert verdict(access[s] + suffix) != verdict(access[t] + suffix)
    return list(access.values())


def random_traces(rng: random.Random, n: int, props=("a", "b", "c", "d", "e"), lo=6, hi=14):
    return [[frozenset(p for p in props if rng.random() < 0.3) for _ in range(rng.randint(lo, hi))]
            for _ in range(n)]


PLANTED_ON_TRACES = ["F(a & F(b & F c))", "F(a & b) & G !e", "G((a | b) -> c)", "F(b & F d) & G(a -> F e)"]


@pytest.mark.parametrize("mission", PLANTED_ON_TRACES)
def test_a_planted_formula_is_recovered_from_random_traces(mission):
    rng = random.Random(mission)
    traces = random_traces(rng, 1500)
    ok = ltl.monitor_batch(mission, traces).satisfied
    pos = [t for t, v in zip(traces, ok, strict=True) if v][:300]
    neg = [t for t, v in zip(traces, ok, strict=True) if not v][:300]
    r = learn(pos + neg, [0] * len(pos) + [1] * len(neg), seed=1)
    assert r.train.errors == 0 and r.complete
    fresh = random_traces(random.Random(7), 3000)
    dis = (ltl.monitor_batch(r.formula, fresh).satisfied != ltl.monitor_batch(mission, fresh).satisfied)
    assert equivalent(r.formula, mission).equal or dis.mean() < 0.005, (str(r.formula), dis.mean())


def test_noisy_labels_within_the_error_budget_still_give_the_planted_formula():
    mission = "F(a & F(b & F c))"
    rng = random.Random(3)
    traces = random_traces(rng, 2000)
    ok = ltl.monitor_batch(mission, traces).satisfied
    pos = [t for t, v in zip(traces, ok, strict=True) if v][:400]
    neg = [t for t, v in zip(traces, ok, strict=True) if not v][:400]
    y = np.array([0] * len(pos) + [1] * len(neg))
    flip = np.random.default_rng(0).choice(len(y), int(0.05 * len(y)), replace=False)
    y[flip] = 1 - y[flip]
    exact = learn(pos + neg, y, seed=0, budget=10)           # no budget: no formula is exact
    assert exact.train.errors > 0 and exact.notes
    r = learn(pos + neg, y, seed=0, max_error=0.08, budget=10)
    assert equivalent(r.formula, mission).equal, str(r.formula)
    assert r.train.errors == len(flip)


def test_a_tiny_budget_returns_a_valid_formula():
    rng = random.Random(5)
    traces = random_traces(rng, 400)
    y = ltl.monitor_batch("F(a & F(b & F(c & F d)))", traces).satisfied
    labels = [0 if v else 1 for v in y]
    r = learn(traces, labels, budget=1e-4, validation=0)
    assert not r.complete
    assert ltl.parse(str(r.formula)) == r.formula
    assert r.train == confusion(r.formula, traces, labels)


def test_a_disjunction_is_learned_when_no_conjunction_separates():
    rng = random.Random(11)
    traces = random_traces(rng, 3000, props=("a", "b", "c"))
    mission = "(G !a | G !b) & F c"
    ok = ltl.monitor_batch(mission, traces).satisfied
    pos = [t for t, v in zip(traces, ok, strict=True) if v][:300]
    neg = [t for t, v in zip(traces, ok, strict=True) if not v][:300]
    r = learn(pos + neg, [0] * len(pos) + [1] * len(neg), seed=0)
    assert r.train.errors == 0
    assert "|" in str(r.formula) and equivalent(r.formula, mission).equal, str(r.formula)


@pytest.mark.parametrize("labels, message", [
    ([0, 0, 0], "no spurious run"), ([1, 1, 1], "no normal run"), ([0, 1], "3 traces but 2 labels"),
    ([0, 2, 1], r"labels must be 0 \(normal\) or 1 \(spurious\), got \[2\]")])
def test_bad_labels_are_errors(labels, message):
    traces = [[{"a"}], [{"b"}], [{"a"}, {"b"}]]
    with pytest.raises(ValueError, match=message):
        learn(traces, labels)


def test_bad_parameters_are_errors_naming_them():
    with pytest.raises(ValueError, match=r"max_error: expected in \[0, 0.5\), got 0.7"):
        LearnParams(max_error=0.7)
    with pytest.raises(ValueError, match="budget: expected > 0"):
        LearnParams(budget=0)
    with pytest.raises(ValueError, match="prefer: expected 'specific' or 'smallest', got 'small'"):
        LearnParams(prefer="small")


def test_prefer_decides_a_tie_and_only_a_tie():
    """With no validation runs (a tie by construction) ``prefer`` picks the kind; the two
    candidates are the same either way."""
    rng = random.Random(5)   # every run ends at e: the specific formula says so too
    traces = [t + [frozenset({"e"})] for t in random_traces(rng, 120, props=("a", "b", "c", "d"))]
    y = [0 if ltl.holds(ltl.parse("F(a & F b)"), t) else 1 for t in traces]
    spec = learn(traces, y, validation=0, budget=5)
    small = learn(traces, y, validation=0, budget=5, prefer="smallest")
    assert (spec.choice, small.choice) == ("specific", "smallest")
    assert spec.smallest.formula == small.smallest.formula
    assert spec.specific.formula == small.specific.formula
    assert small.formula == small.smallest.formula and spec.formula == spec.specific.formula
    assert (str(small.formula), str(spec.formula)) == ("F(a & F b)", "F(a & F(b & F e))")


# -- missions of the NWN, learned from generated runs ------------------------------------------
PLANTED = [
    Case("p_order", "F(y8 & F(y1 & F y6))", "F(y6 & F(y1 & F y8))", ""),
    Case("p_avoid", "F(y1 & F y2) & G !y10", "F(y1 & F y2)", ""),
    Case("p_together", "F(y5 & y6)", "F y5 & F y6", ""),
    Case("p_guard", "F y7 & G(y7 -> y3)", "F y7", ""),
]


@pytest.mark.parametrize("case", PLANTED, ids=[c.name for c in PLANTED])
def test_a_planted_mission_is_recovered_from_generated_runs(case):
    """Runs of the planted mission and of a mutated one on the mall, labelled by the monitor:
    the learned formula is the mission, or no fresh generated run tells them apart."""
    d = generate(case, 400, seed=0)
    y = [r["label"] for r in d.labels]
    r = mine_runs(d.trajectories, y, "shopping_mall", "post")
    assert r.learned.train.errors == 0
    check = disagreements(r.learned.formula, case, n=1000, seed=9)
    assert check["same_language"] or check["disagreements"] == 0, (str(r.learned.formula), check)


def test_disagreements_of_the_mission_with_itself_and_with_a_weaker_formula():
    case = Case("seq", "F(y1 & F(y2 & F y3))", "F(y3 & F(y2 & F y1))", "")
    same = disagreements("F(y1 & F(y2 & F y3))", case, n=200, seed=4)
    assert same["same_language"] and same["disagreements"] == 0
    weaker = disagreements("F y3", case, n=200, seed=4)
    assert not weaker["same_language"] and weaker["disagreements"] > 0
    assert weaker["disagreements"] == weaker["spurious_runs_accepted"]   # F y3 accepts more


@pytest.mark.parametrize("mission, options", [
    ("F a & F b & F c", {}),                                  # subset
    ("F(a & X F(b & X F c))", {"strict": True}),              # subword
    ("a U (b U c)", {"until": True}),                         # ordered sequence
], ids=["subset", "subword", "ordered_sequence"])
def test_the_standard_benchmark_families_are_recovered(mission, options):
    """The families of the LTLf learning benchmarks (random traces, labelled by the monitor),
    with the pattern families they need switched on."""
    rng = random.Random(mission)
    pos, neg = [], []
    while len(pos) < 200 or len(neg) < 200:
        t = random_traces(rng, 1)[0]
        (pos if ltl.monitor(mission, t).satisfied else neg).append(t)
    r = learn(pos[:200] + neg[:200], [0] * 200 + [1] * 200, seed=0, **options)
    assert equivalent(r.formula, mission).equal, str(r.formula)


def test_the_learner_is_deterministic_across_processes():
    """Sets of propositions hash differently in every process (PYTHONHASHSEED): the search must
    not depend on their order."""
    import os
    import subprocess
    import sys

    code = ("import random; from nwnlib.ltl.learn import learn\n"
            "rng = random.Random(11)\n"
            "t = [[frozenset(p for p in 'abc' if rng.random() < 0.3) for _ in range(rng.randint(6, 14))]"
            " for _ in range(600)]\n"
            "from nwnlib import ltl\n"
            "ok = ltl.monitor_batch('(G !a | G !b) & F c', t).satisfied\n"
            "r = learn(t, [0 if v else 1 for v in ok], seed=0)\n"
            "print(r.formula, r.smallest.formula, r.specific.formula)\n")
    outs = {subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                           env={**os.environ, "PYTHONHASHSEED": seed}).stdout
            for seed in ("1", "2", "3")}
    assert len(outs) == 1, outs
