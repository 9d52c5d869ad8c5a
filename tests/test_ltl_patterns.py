"""The pattern registry (issue 26): every pattern family is registered, and the search, the
printer, ``nwn mine``'s flags and the test strategies read it; the new mission shapes
(precedence, repeated visits) against the exact semantics and in the learner."""

from __future__ import annotations

import dataclasses
import importlib
import pkgutil
import random
import subprocess
import sys

import numpy as np
import pytest

import nwnlib.ltl
from nwnlib import ltl
from nwnlib.ltl import patterns as pat
from nwnlib.ltl import shapes
from nwnlib.ltl.compare import equivalent
from nwnlib.ltl.families import Never
from nwnlib.ltl.learn import learn
from nwnlib.ltl.search import LearnParams, searched
from nwnlib.ltl.traces import Traces

PROPS = ("a", "b", "c", "d")


def _all_subclasses(cls):
    for sub in cls.__subclasses__():
        yield sub
        yield from _all_subclasses(sub)


def test_every_pattern_class_in_the_package_is_a_registered_family():
    for m in pkgutil.walk_packages(nwnlib.ltl.__path__, "nwnlib.ltl."):
        importlib.import_module(m.name)
    classes = [c for c in _all_subclasses(pat.Pattern) if c.__module__.startswith("nwnlib.")]
    assert classes, "no pattern class found"
    registered = {f.cls for f in pat.FAMILIES.values()}
    assert set(classes) == registered, set(classes) ^ registered
    for name, fam in pat.FAMILIES.items():
        assert fam.name == name == fam.cls.family
        assert fam.help and fam.cls.__doc__


def test_an_unregistered_pattern_is_an_error_not_a_dropped_clause():
    @dataclasses.dataclass(frozen=True)
    class Sneaky(pat.Pattern):
        def formula(self):
            return ltl.parse("F a")

    with pytest.raises(TypeError, match="Sneaky is not a registered pattern family"):
        pat.conjunction([[Never.of("b")], [Sneaky()]])
    with pytest.raises(ValueError, match="'never' is registered twice"):
        pat.family("never", rank=0, help="x")(Sneaky)


def test_every_family_has_examples_candidates_and_prints_in_a_conjunction():
    rng = random.Random(3)
    traces = [[frozenset(q for q in PROPS if rng.random() < 0.4) for _ in range(rng.randint(2, 9))]
              for _ in range(40)]
    t = Traces.of(traces, PROPS)
    for fam in pat.FAMILIES.values():
        ex = fam.cls.example(random.Random(0), PROPS)
        assert type(ex) is fam.cls and pat.family_of(ex) is fam
        # each family's part of a conjunction has its meaning (the printer reads the registry)
        f = pat.conjunction([[ex], [Never.of("zz")]])
        want = ex.holds(t)
        assert ltl.monitor_batch(f, traces).satisfied.tolist() == want.tolist(), (fam.name, str(f))
        if fam.grown:
            with pytest.raises(NotImplementedError):
                next(fam.cls.candidates(t, t, 2, 0))
        else:
            cands = list(fam.cls.candidates(t, t, 2, len(traces) - 1))   # any support
            assert cands and all(type(c) is fam.cls for c in cands), fam.name
            assert len(set(cands)) == len(cands), f"{fam.name}: duplicate candidates"


def test_options_of_the_registry_are_learner_fields_and_mine_flags():
    fields = {f.name: f.default for f in dataclasses.fields(LearnParams)}
    helptext = subprocess.run([sys.executable, "-m", "nwnlib.cli", "mine", "--help"],
                              capture_output=True, text=True, check=True).stdout
    flat = " ".join(helptext.split())
    for fam in pat.FAMILIES.values():
        if fam.option is None:
            continue
        assert fam.option in fields, fam.option
        assert f"--{fam.option}" in flat, fam.option
        assert fam.help in flat, fam.help
    # switching an option off takes the family out of the search, and only that one
    for fam in (f for f in pat.FAMILIES.values() if f.option):
        on = dataclasses.replace(LearnParams(), **{fam.option: True})
        off = dataclasses.replace(LearnParams(), **{fam.option: False})
        assert fam in searched(on) and fam not in searched(off)
        assert set(searched(on)) - set(searched(off)) == {fam}



def test_nwn_mine_says_which_families_its_flags_add():
    """``nwn mine --help``'s description names the flag of every family that is off by default
    (the registry's, so a new family's flag cannot be left out of it)."""
    from nwnlib.cli import build_parser

    (sub,) = [a for a in build_parser()._actions if a.dest == "command"]
    desc = sub.choices["mine"].description
    off = [f"--{f.option}" for f in pat.FAMILIES.values()
           if f.option and not getattr(LearnParams(), f.option)]
    assert off and all(flag in desc for flag in off), (off, desc)


def test_atoms_and_propositions_are_in_the_floors_natural_order():
    from nwnlib.base.order import natural_key

    props = ["y10", "y2", "a", "y1"]
    assert pat.show_atom(frozenset(props)) == "&".join(sorted(props, key=natural_key)) == \
        "a&y1&y2&y10"
    assert Traces.of([[set(props)]]).props == ("a", "y1", "y2", "y10")
    assert sorted([frozenset({"y10"}), frozenset({"y2"}), frozenset({"a", "b"})],
                  key=pat.atom_key) == [frozenset({"y2"}), frozenset({"y10"}), frozenset({"a", "b"})]


@pytest.mark.parametrize("p, trace, want", [
    (shapes.Precedence.of("a", "b"), ["a", "b"], True),
    (shapes.Precedence.of("a", "b"), ["ab"], True),        # b where a first holds: allowed
    (shapes.Precedence.of("a", "b"), ["b", "a"], False),
    (shapes.Precedence.of("a", "b"), ["c", "c"], False),   # a must come (U is strong)
    (shapes.Visits.of("a", 2), ["a", "a", "c", "a"], True),
    (shapes.Visits.of("a", 2), ["a", "a", "c"], False),
    (shapes.Visits.of("a", 3), ["a", "", "a", "", "a"], True),
    (shapes.Visits.of("a", 3), ["a", "", "a", "a"], False),
    (shapes.Factor.of("a", "b"), ["a", "c", "b", "a", "b"], True),
    (shapes.Factor.of("a", "b"), ["a", "c", "b"], False),
    (shapes.Factor.of("a", "b", "a"), ["a", "ab"], False),    # the trace ends before the third
    (shapes.Position.of(2, "a"), ["", "", "a"], True),
    (shapes.Position.of(2, "a"), ["", "a"], False),            # no position 2: X is strong
    (shapes.Position.of(1, "a", negated=True), ["a", "b"], True),
    (shapes.Position.of(1, "a", negated=True), ["a"], False),
])
def test_the_new_shapes_hold_where_their_formulas_do(p, trace, want):
    tr = [frozenset(w) for w in trace]
    assert ltl.holds(p.formula(), tr) is want          # the exact semantics, independently
    assert p.holds(Traces.of([tr], PROPS)).tolist() == [want]


def _runs(rng, n, props, lo=6, hi=16):
    return [[frozenset(q for q in props if rng.random() < 0.25) for _ in range(rng.randint(lo, hi))]
            for _ in range(n)]


@pytest.mark.parametrize("mission", ["!b U a", "F(a & F(!a & F a))", "F(c & F(!c & F(c & F(!c & F c))))",
                                     "F(a & F b) | F(c & F d)"])
def test_the_learner_finds_the_new_shapes_as_patterns(mission):
    """Planted precedence, repeated-visit and alternative-plan missions over five propositions: the pattern
    search (not the general LTLf search) returns a formula with no training error that agrees
    with the mission on fresh runs."""
    rng = random.Random(mission)
    f = ltl.parse(mission)
    props = ("a", "b", "c", "d", "e")
    traces = _runs(rng, 400, props)
    y = [0 if ltl.holds(f, t) else 1 for t in traces]
    assert 20 < sum(y) < 380
    r = learn(traces, y, validation=0.25, budget=20)
    assert r.consistent and r.train.errors == 0 and r.choice != "general", (str(r.formula), r.notes)
    fresh = _runs(random.Random(7), 2000, props)
    truth = np.array([ltl.holds(f, t) for t in fresh])
    got = ltl.monitor_batch(r.formula, fresh).satisfied
    assert (got != truth).mean() < 0.02, str(r.formula)


ALL_ON = {f.option: True for f in pat.FAMILIES.values() if f.option} | {"prefer": "smallest"}


@pytest.mark.parametrize("name", list(pat.FAMILIES))
def test_a_planted_pattern_of_every_registered_family_is_recovered(name):
    """For each registered family, planted instances (its ``example``s over four
    propositions) label 600 random traces; the learner, every family switched on, returns a
    formula with no training error, equivalent to the planted one (the DFA product) or, where
    the sampled traces do not determine it, disagreeing with it on under 2 % of fresh traces."""
    fam = pat.FAMILIES[name]
    rng = random.Random(name)
    done = 0
    for _ in range(40):
        p = fam.cls.example(rng, PROPS)
        traces = _runs(rng, 600, PROPS, lo=4, hi=10)
        y = [0 if ltl.holds(p.formula(), t) else 1 for t in traces]
        if not 60 <= sum(y) <= 540:      # too rare or too common to learn from: another
            continue
        r = learn(traces, y, validation=0.2, budget=20, **ALL_ON)
        assert r.consistent and r.train.errors == 0, (str(p), str(r.formula), r.notes)
        if not equivalent(r.formula, p.formula()).equal:
            fresh = _runs(random.Random(1), 3000, PROPS, lo=4, hi=10)
            truth = np.array([ltl.holds(p.formula(), t) for t in fresh])
            got = ltl.monitor_batch(r.formula, fresh).satisfied
            assert (got != truth).mean() < 0.02, (str(p), str(r.formula))
        done += 1
        if done == 2:
            break
    assert done == 2, f"{name}: too few planted instances with both labels"
