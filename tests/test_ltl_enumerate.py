"""The enumerative LTLf learner (nwnlib.ltl.enumerate, issue 26): its vectorised operators
against the reference semantics, recovery of planted formulas, the deadline, the candidate cap,
inconsistent and noisy labels, long inputs learned on a sample."""

from __future__ import annotations

import functools
import random
import time

import numpy as np
import pytest

from nwnlib.ltl import (
    FALSE,
    TRUE,
    Always,
    And,
    Eventually,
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
)
from nwnlib.ltl.compare import equivalent
from nwnlib.ltl.enumerate import _packed, _Runs, _Search, enumerate_learn
from nwnlib.ltl.patterns import size

PROPS = ("a", "b", "c")
UNARY = (Not, Next, WeakNext, Eventually, Always)
BINARY = (And, Or, Implies, Iff, Until, Release)


def random_trace(rng: random.Random, lo: int = 1, hi: int = 12) -> list[frozenset[str]]:
    """Letters over a, b, c (empty ones included), each proposition with its own density."""
    q = {p: rng.uniform(0.05, 0.7) for p in PROPS}
    return [frozenset(p for p in PROPS if rng.random() < q[p]) for _ in range(rng.randint(lo, hi))]


def random_formula(rng: random.Random, n: int):
    if n <= 1:
        return rng.choice([Prop("a"), Prop("b"), Prop("c"), TRUE, FALSE])
    if n == 2 or rng.random() < 0.4:
        return rng.choice(UNARY)(random_formula(rng, n - 1))
    i = rng.randint(1, n - 2)
    return rng.choice(BINARY)(random_formula(rng, i), random_formula(rng, n - 1 - i))


def oracle(f, trace) -> list[bool]:
    return [holds(f, trace, i) for i in range(len(trace))]


def evaluate(f, traces) -> list[np.ndarray]:
    """The formula's value at every position of every trace, by the enumeration's own kernels
    (``_packed`` on a ``_Runs``: what the search computes), one array per trace."""
    props = sorted(f.props | set().union(*(w for t in traces for w in t)))
    r = _Runs([tuple(frozenset(w) for w in t) for t in traces], props,
              np.zeros(len(traces), np.int64))
    return np.split(r.unpack(_packed(f, r))[0], r.starts[1:])                      # (T,) split


# -- 1. the vectorised operators are the semantics ------------------------------------------
def test_every_operator_matches_holds_at_every_position():
    rng = random.Random(7)
    seen_ops = set()
    for _ in range(250):
        traces = [random_trace(rng) for _ in range(6)]
        f = random_formula(rng, rng.randint(1, 7))
        seen_ops |= {type(g) for g in f.subformulas()}
        for trace, got in zip(traces, evaluate(f, traces), strict=True):
            assert got.tolist() == oracle(f, trace), (str(f), [sorted(w) for w in trace])
    assert set(UNARY) | set(BINARY) <= seen_ops


def test_enumerated_truth_vectors_match_holds():
    """The batch kernels (pairs by broadcasting, packed bits, the beam's prefixes) and the
    bookkeeping: every kept formula's stored vector is its value at every position, its size
    is the recorded one, and no two kept vectors are equal."""
    rng = random.Random(11)
    traces = [random_trace(rng) for _ in range(25)]
    y = np.array([rng.randint(0, 1) for _ in traces])
    runs = _Runs(traces, list(PROPS), y)
    search = _Search(runs, bound=-1, deadline=float("inf"), cap=2500, beam=300, max_size=7,
                     props=list(PROPS))
    search.run()
    assert any("did not fit" in n for n in search.notes)          # the beam path ran too
    assert set(search.sizes) == set(range(1, 7))
    assert len(np.unique(search.rows, axis=0)) == len(search.rows)
    for k in range(0, len(search.sizes), 3):
        f = search.formula(search.op[k], *search.kid[k], list(PROPS))
        assert size(f) == search.sizes[k]
        got = runs.unpack(search.rows[k:k + 1])[0].tolist()
        assert got == [v for t in traces for v in oracle(f, t)], str(f)


# -- 2. planted formulas ---------------------------------------------------------------------
TARGETS = [
    "F(a & X F(b & X F c))",    # subword
    "F a & F b & F c",          # subset
    "a U (b U c)",              # ordered sequence
    "F(a & X(b & X c))",        # factor
    "X X a",                    # Hamming-like: a letter at a position
    "!b U a",                   # precedence
    "F(a & F(!a & F a))",       # repeated visit
    "G(a -> F b)",              # response
    "F a | G b",
    "G(a -> X b)",
    "F(a & X b) & G !c",
    "a U b",
]


def sample(f, n: int = 200, seed: int = 0, hi: int = 16) -> tuple[list, list[int]]:
    """n traces, half satisfying f (label 0) and half not (label 1), some of the latter
    near misses: a satisfying trace with one letter changed or removed."""
    rng = random.Random(seed)
    pos, neg = [], []
    for _ in range(100_000):
        if len(pos) >= n // 2 and len(neg) >= n // 2:
            break
        t = random_trace(rng, 1, hi)
        if holds(f, t):
            if len(pos) < n // 2:
                pos.append(t)
            m = list(t)
            i = rng.randrange(len(m))
            if rng.random() < 0.5 and len(m) > 1:
                del m[i]
            else:
                m[i] = m[i] ^ {rng.choice(PROPS)}
            if len(neg) < n // 2 and rng.random() < 0.5 and not holds(f, m):
                neg.append(m)
        elif len(neg) < n // 2:
            neg.append(t)
    assert len(pos) == len(neg) == n // 2
    rows = [(t, 0) for t in pos] + [(t, 1) for t in neg]
    rng.shuffle(rows)
    return [t for t, _ in rows], [v for _, v in rows]


@functools.cache
def learned(text: str):
    f = parse(text)
    traces, y = sample(f, seed=TARGETS.index(text))
    return f, traces, y, enumerate_learn(traces, y, max_size=size(f))


@pytest.mark.parametrize("text", TARGETS)
def test_planted_formula_fits_with_at_most_its_size(text):
    f, traces, y, r = learned(text)
    assert r.errors == 0, (text, str(r.formula), r.notes)
    assert r.size <= size(f), (text, str(r.formula))
    assert sum(holds(r.formula, t) != (v == 0) for t, v in zip(traces, y, strict=True)) == 0


def test_planted_formulas_recovered_up_to_equivalence():
    misses = [(t, str(learned(t)[3].formula)) for t in TARGETS
              if not equivalent(learned(t)[3].formula, parse(t)).equal]
    assert len(misses) <= len(TARGETS) // 5, f"not recovered: {misses}"


def test_small_targets_are_found_complete_and_minimal():
    """Full enumeration: the answer is a smallest formula (none of size - 1 fits)."""
    for text in ("X X a", "!b U a", "G(a -> X b)"):
        f, traces, y, r = learned(text)
        assert r.complete and r.size == size(f), (text, str(r.formula))
        smaller = enumerate_learn(traces, y, max_size=r.size - 1)
        assert smaller.errors > 0 and smaller.complete


def test_boolean_set_cover_combines_enumerated_formulas():
    """With too few formulas kept to reach size 8, the conjunction of three size-2 ones."""
    f = parse("F a & F b & F c")
    traces, y = sample(f, seed=1)
    r = enumerate_learn(traces, y, max_size=8, max_candidates=300, beam=0)
    assert any("conjunction of 3" in n for n in r.notes), r.notes
    assert r.errors == 0 and r.size == 8 and not r.complete and equivalent(r.formula, f).equal


# -- 3. the deadline and the candidate cap -----------------------------------------------------
def random_instance(n: int, length: int, seed: int):
    rng = random.Random(seed)
    traces = [[frozenset(p for p in PROPS if rng.random() < 0.5) for _ in range(length)]
              for _ in range(n)]
    return traces, [rng.randint(0, 1) for _ in traces]


def _seeded_instance():
    rng = random.Random(3)
    mission = parse("F(a & F(b & F(c & F d))) | X X e")
    traces = [[frozenset(q for q in "abcde" if rng.random() < 0.3) for _ in range(rng.randint(5, 12))]
              for _ in range(300)]
    return mission, traces, [0 if holds(mission, t) else 1 for t in traces]


def test_seeds_are_parts_of_combinations_beyond_the_enumerated_sizes():
    """A disjunction of an 11-node chain and ``X X e``: beyond what the enumeration reaches in
    the time given, found at once with the chain as a seed (and its formula is the seed's,
    not another formula's: the seed's id stays valid as more formulas are kept)."""
    mission, traces, y = _seeded_instance()
    seed = parse("F(a & F(b & F(c & F d)))")
    plain = enumerate_learn(traces, y, max_size=30, deadline=time.perf_counter() + 2)
    seeded = enumerate_learn(traces, y, max_size=30, deadline=time.perf_counter() + 10, seeds=[seed])
    assert plain.errors > 0
    assert seeded.errors == 0 and seeded.formula == Or(seed, parse("X X e")), str(seeded.formula)
    assert equivalent(seeded.formula, mission).equal


def test_the_learner_seeds_the_general_search_with_its_patterns():
    from nwnlib.ltl.learn import learn

    mission, traces, y = _seeded_instance()
    r = learn(traces, y, budget=20, validation=0)
    assert r.consistent and r.choice == "general", r.notes
    assert equivalent(r.formula, mission).equal, str(r.formula)


def test_deadline_is_kept():
    traces, y = random_instance(300, 40, seed=1)
    t0 = time.perf_counter()
    r = enumerate_learn(traces, y, max_size=15, deadline=time.perf_counter() + 1.0)
    assert time.perf_counter() - t0 < 1.5
    assert not r.complete and any("deadline" in n for n in r.notes)
    assert r.formula is not None and 0 < r.errors < 300


def test_candidate_cap_is_kept_and_reported():
    traces, y = random_instance(60, 12, seed=2)
    for beam in (0, 2000):
        r = enumerate_learn(traces, y, max_size=12, max_candidates=1000, beam=beam,
                            deadline=time.perf_counter() + 20)
        assert r.candidates <= 1000
        assert not r.complete and any("cap (1000" in n for n in r.notes), r.notes
    assert any("larger formulas were not generated" in n for n in r.notes)


# -- 4. inconsistent and noisy labels ------------------------------------------------------
def test_inconsistent_labels_give_the_fewest_errors_formula():
    traces = [[{"a"}, {"b"}], [{"a"}, {"b"}], [{"b"}], [{"a"}, {"a"}], [{"c"}, {"b"}], [{"a"}]]
    y = [0, 1, 0, 1, 0, 1]       # the first two are the same trace: one of them must be wrong
    r = enumerate_learn(traces, y, max_size=5)
    assert r.errors == 1 and r.complete
    assert sum(holds(r.formula, t) != (v == 0) for t, v in zip(traces, y, strict=True)) == 1
    assert any("fewest-errors" in n for n in r.notes)


def test_max_error_tolerates_flipped_labels():
    f = parse("F a | G b")
    traces, y = sample(f, seed=5)
    noisy = list(y)
    for i in range(0, 200, 40):           # 5 flipped labels of 200
        noisy[i] = 1 - noisy[i]
    exact = enumerate_learn(traces, noisy, max_size=5)
    assert exact.errors > 0               # no formula of size 5 fits the flipped labels
    r = enumerate_learn(traces, noisy, max_size=5, max_error=0.025)     # 5 errors allowed
    assert r.errors == 5 and equivalent(r.formula, f).equal
    loose = enumerate_learn(traces, noisy, max_size=5, max_error=0.05)  # 10: a smaller one
    assert loose.errors <= 10 and loose.size < size(f)


# -- the rest of the contract ----------------------------------------------------------------
def test_long_input_is_learned_on_a_sample_and_verified_on_all():
    f = parse("F(a & X b)")
    traces, y = sample(f, n=300, seed=3, hi=40)
    assert sum(map(len, traces)) > 4096
    r = enumerate_learn(traces, y, max_size=5)
    assert any("learned on" in n for n in r.notes)
    assert r.errors == 0 and equivalent(r.formula, f).equal


def test_deterministic_and_props_respected():
    f, traces, y, _ = learned("G(a -> F b)")
    one = enumerate_learn(traces, y, max_size=5)
    assert one.formula == enumerate_learn(traces, y, max_size=5).formula
    only_c = enumerate_learn(traces, y, max_size=3, props=["c"])
    assert only_c.formula.props <= {"c"}


def test_bad_input_is_refused():
    with pytest.raises(ValueError):
        enumerate_learn([[{"a"}]], [0, 1])
    with pytest.raises(ValueError):
        enumerate_learn([[{"a"}]], [2])
    with pytest.raises(ValueError):
        enumerate_learn([[]], [0])
    assert enumerate_learn([], []).formula is None
