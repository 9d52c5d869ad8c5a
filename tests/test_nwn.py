"""Tests of :mod:`nwnlib.core.nwn`: robot nets, the spec net, the system net's GEF, guidance, policy.

Oracles are independent of the module under test: the ShoppingMall's moves and durations are
hand-typed from docs/design.md §2; the GEF is re-implemented from its definition in docs/design.md §4
(``gef_oracle``: observation Y and capacity under ``post`` / ``renew``, then the DFA step), and
the co-reachable set of the guided GEF is recomputed by brute force (exploration of the product
with the oracle, then a backward fixpoint) on small teams. Hand cases on the mall (4 robots in
p9, label y4) carry their expected observations worked out in comments.
"""

from __future__ import annotations

import itertools
import random
import re
from collections import Counter
from functools import cache

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, invariant, precondition, rule

from nwnlib import cases, ltl, nwn
from nwnlib.core.env import from_dict, load, shipped_path
from nwnlib.core.nwn import Move, State, SystemNet
from nwnlib.core.petri import Marking, NotEnabledError, enabled, fire

MALL_MOVES = {("p1", "p2"): 5, ("p1", "p3"): 7, ("p2", "p4"): 7, ("p3", "p4"): 8, ("p3", "p5"): 4,
              ("p3", "p6"): 9, ("p4", "p6"): 9, ("p4", "p7"): 4, ("p5", "p6"): 6, ("p5", "p8"): 7,
              ("p6", "p7"): 6, ("p6", "p9"): 5, ("p7", "p10"): 7, ("p8", "p9"): 6, ("p9", "p10"): 6}
RUNNING = "F(y1 & F(y2 & F y3))"
FORBIDDEN, MUTEX = cases.get("forbidden_zone").normal, cases.get("mutual_exclusion").normal
ENV = load("shopping_mall")
P9 = ("p9",) * 4


def mall_env(**changes):
    """The shipped mall with top-level keys of its YAML replaced."""
    data = yaml.safe_load(shipped_path("shopping_mall").read_text(encoding="utf-8"))
    return from_dict({**data, **changes})


def hetero_env(order=("ground", "fast"), starts=("p9", "p9")):
    """Robots of class ``ground`` (no p2, no p7; 1.5x slower) and ``fast`` (0.5x), in ``order``."""
    return mall_env(classes={"ground": {"places": [f"p{i}" for i in (1, 3, 4, 5, 6, 8, 9, 10)],
                                        "duration_factor": 1.5},
                             "fast": {"places": list(ENV.places), "duration_factor": 0.5}},
                    team={"robots": [{"id": i + 1, "class": c, "start": p}
                                     for i, (c, p) in enumerate(zip(order, starts, strict=True))]})


@cache
def mall_net(mission: str, sem: str, caps: tuple = ()) -> SystemNet:
    """The guided system net of a mission on the mall (built once per arguments)."""
    return SystemNet(ENV, mission, semantics=sem, capacity=dict(caps))


# -- independent oracles (docs/design.md §4) ----------------------------------------------------
def gef_oracle(env, dfa, semantics, caps, state, moves):
    """(enabled without guidance, Y, next state) of well-formed ``moves``, by the definition."""
    after = tuple({m.robot: m.target for m in moves}.get(r, p) for r, p in enumerate(state.places))
    if semantics == "post":
        observed, occ = after, Counter(after)
    else:  # renew: the places before plus the movers' destinations; sources are not freed
        observed = list(state.places) + [m.target for m in moves]
        occ = Counter(state.places) + Counter(m.target for m in moves)
    y = frozenset().union(*(env.labels(p) for p in observed))
    q2 = dfa.step(state.q, y)
    return all(n <= caps[p] for p, n in occ.items()) and q2 not in dfa.traps, y, State(after, q2)


def allowed_places(env):  # per robot: the places of its class
    return [sorted(env.classes[r.cls].places) if r.cls else env.places for r in env.robots]


def well_formed_steps(env, state):
    """Every non-empty choice of one robot-net move per robot of a subset (no GEF)."""
    options = [[None] + [Move(r, p, b) for b in env.neighbours(p) if b in ok]
               for r, (p, ok) in enumerate(zip(state.places, allowed_places(env), strict=True))]
    for combo in itertools.product(*options):
        if moves := tuple(m for m in combo if m is not None):
            yield moves


def brute_force(env, dfa, semantics, caps, starts, key=lambda s: s):
    """Product states reachable from ``starts`` by the oracle GEF (``key``: a canonical form),
    and those from which an accepting state is reachable (the run stops there)."""
    succ, todo = {}, [key(s) for s in starts]
    while todo:
        s = todo.pop()
        if s in succ:
            continue
        succ[s] = nxt = set()
        for moves in () if s.q in dfa.accepting else well_formed_steps(env, s):
            ok, _, s2 = gef_oracle(env, dfa, semantics, caps, s, moves)
            if ok:
                nxt.add(key(s2))
                todo.append(key(s2))
    good = {s for s in succ if s.q in dfa.accepting}
    while (new := good | {s for s, nxt in succ.items() if nxt & good}) != good:
        good = new
    return succ, good


def cube_holds(text: str, letter) -> bool:
    """Evaluate a spec transition's guard cube such as ``y1 & !y2`` (or ``true``)."""
    return text == "true" or all((lit[1:] not in letter) if lit[0] == "!" else (lit in letter)
                                 for lit in text.split(" & "))


def spec_transition(spec, marking, letter):
    """The one enabled spec transition whose guard holds on ``letter`` (None: none does)."""
    hits = [t for t in enabled(spec, marking) if cube_holds(t.data["guard"], letter)]
    assert len(hits) <= 1, [t.name for t in hits]
    return hits[0] if hits else None


# -- robot nets ---------------------------------------------------------------------------------
def durations(net):
    """{(a, b): seconds} of a robot net, checking each transition is a labelled a -> b move."""
    out = {}
    for t in net.transitions:
        ((a, wa),), ((b, wb),) = net.pre[t.name].items(), net.post[t.name].items()
        assert wa == wb == 1 and t.label == f"{a}->{b}"
        out[a, b] = float(t.data["duration"])
    return out


def test_mall_robot_net():
    net = nwn.robot_net(ENV, ENV.robots[0])
    assert sorted(net.places) == sorted(f"p{i}" for i in range(1, 11)) and len(net.transitions) == 30
    assert durations(net) == {**MALL_MOVES, **{(b, a): s for (a, b), s in MALL_MOVES.items()}}
    assert {nwn.robot_net(ENV, r).initial for r in ENV.robots} == {Marking({"p9": 1})}


def test_heterogeneous_robot_nets_restrict_places_and_scale_durations():
    ground, fast = (nwn.robot_net(hetero_env(), r) for r in hetero_env().robots)
    assert set(ground.places) == {"p1", "p3", "p4", "p5", "p6", "p8", "p9", "p10"}
    kept = {e: 1.5 * s for e, s in MALL_MOVES.items() if "p2" not in e and "p7" not in e}
    assert len(kept) == 10  # the undirected mall moves avoiding p2 and p7, both directions
    assert durations(ground) == pytest.approx({**kept, **{(b, a): s for (a, b), s in kept.items()}})
    assert ground.transition("p1_p3").data["duration"] == "10.5"
    assert len(fast.transitions) == 30 and fast.transition("p9_p6").data["duration"] == "2.5"
    assert ground.name != fast.name and ground.initial == fast.initial == Marking({"p9": 1})
    # in the system net the ground robot has no move p4 -> p7; the fast one has
    net = SystemNet(hetero_env(), "F y5", guided=False)
    assert "no move p4 -> p7" in net.check(State(("p4", "p4"), 0), [Move(0, "p4", "p7")])
    assert net.check(State(("p4", "p4"), 0), [Move(1, "p4", "p7")]) is None


# -- spec net -----------------------------------------------------------------------------------
@pytest.mark.parametrize("mission", [RUNNING, FORBIDDEN, MUTEX, "G !y6", "y1 U y2", "X y1 & N y2"])
def test_spec_net_structure(mission):
    dfa = ltl.to_dfa(mission)
    net = nwn.spec_net(dfa)
    assert net.places == tuple(f"q{s}" for s in range(dfa.n_states) if s not in dfa.traps) + ("p_end",)
    assert net.initial == Marking({f"q{dfa.initial}": 1})
    live_edges = [g for s, g, t in dfa.edges() if s not in dfa.traps and t not in dfa.traps]
    assert len(net.transitions) == sum(len(g.cubes) for g in live_edges)
    for t in net.transitions:
        s, q = int(t.data["source"]), int(t.data["target"])
        assert dict(net.pre[t.name]) == {f"q{s}": 1}
        assert dict(net.post[t.name]) == {f"q{q}": 1, **({"p_end": 1} if q in dfa.accepting else {})}
        for code in range(1 << len(dfa.props)):  # every letter the cube admits leads s -> q
            letter = {p for i, p in enumerate(dfa.props) if code >> i & 1}
            assert not cube_holds(t.data["guard"], letter) or dfa.step(s, letter) == q


@given(mission=st.sampled_from([RUNNING, "G !y6", "F y1 & G(y2 -> F y3)", "y1 U (y2 & X y3)"]),
       trace=st.lists(st.sets(st.sampled_from(["y1", "y2", "y3", "y6"])), min_size=1, max_size=8))
def test_spec_net_follows_dfa_run(mission, trace):
    """Firing the spec net along a trace: p_end is first marked exactly when the DFA first
    accepts; no guard holds exactly when the DFA enters a trap."""
    dfa = ltl.to_dfa(mission)
    net = nwn.spec_net(dfa)
    m = net.initial
    for letter, q in zip(trace, dfa.run(trace), strict=True):
        t = spec_transition(net, m, letter)
        assert (t is None) == (q in dfa.traps)
        if t is None:
            return
        m = fire(net, m, t)
        assert {p: n for p, n in m.as_dict().items() if p != "p_end"} == {f"q{q}": 1}
        assert (m["p_end"] > 0) == (q in dfa.accepting)
        if q in dfa.accepting:
            return  # the run ends the first time p_end is marked


@pytest.mark.parametrize("mission", ["F y1 & G !y1", "false", "X false"])
def test_unsatisfiable_or_unknown_mission_is_rejected(mission):
    with pytest.raises(ValueError, match="unsatisfiable"):
        nwn.spec_net(ltl.to_dfa(mission))
    with pytest.raises(ValueError, match="unsatisfiable"):
        SystemNet(ENV, mission)
    with pytest.raises(ValueError, match="y99"):  # a label no place of the mall carries
        SystemNet(ENV, f"F y99 | ({mission})")
    with pytest.raises(ValueError, match="semantics"):
        SystemNet(ENV, "F y5", semantics="pre")


# -- GEF hand cases on the mall ------------------------------------------------------------------
@pytest.fixture(scope="module", params=["post", "renew"])
def semantics(request):
    return request.param


@pytest.mark.parametrize("places, moves, post_y, renew_y", [
    # one move p9 -> p6. post: r0 in p6 (y3), three robots stay in p9 (y4) -> {y3, y4};
    # renew: everyone's place before (p9: y4) plus the destination p6 (y3) -> {y4, y3}
    (P9, [Move(0, "p9", "p6")], {"y3", "y4"}, {"y4", "y3"}),
    # all four leave p9 for p8 (y8), p8, p10 (y10), p6 (y3). post: nobody is left in p9, no y4;
    # renew: the sources p9 are observed, so y4 is there
    (P9, [Move(0, "p9", "p8"), Move(1, "p9", "p8"), Move(2, "p9", "p10"), Move(3, "p9", "p6")],
     {"y8", "y10", "y3"}, {"y4", "y8", "y10", "y3"}),
    # the only robot in p6 moves on to p3 (y1). post: p3 and p9 -> {y1, y4}; renew adds p6's y3
    (("p6", "p9", "p9", "p9"), [Move(0, "p6", "p3")], {"y1", "y4"}, {"y3", "y1", "y4"}),
])
def test_observation_hand_cases(semantics, places, moves, post_y, renew_y):
    net = SystemNet(ENV, RUNNING, semantics=semantics, guided=False)
    assert net.initial_state() == State(P9, 0)
    s, expect = State(places, 0), post_y if semantics == "post" else renew_y
    assert net.observation(s, moves) == expect
    s2, step = net.fire(s, moves)
    assert step.observation == expect and step.moves == tuple(moves)
    after = tuple({m.robot: m.target for m in moves}.get(r, p) for r, p in enumerate(places))
    # the running mission's DFA leaves q0 only on y1 (q0 -> q1 on y1 & !y2)
    assert s2 == State(after, 1 if "y1" in expect else 0) and step.q_from == 0


def test_capacity_post_frees_sources_renew_does_not():
    env = mall_env(capacity={"default": 2},
                   team={"robots": 4, "start": {"r1": "p9", "r2": "p9", "r3": "p8", "r4": "p8"}})
    post, renew = (SystemNet(env, "F y5", semantics=sem, guided=False) for sem in ("post", "renew"))
    assert (s0 := post.initial_state()).places == ("p9", "p9", "p8", "p8")
    # r0 p9 -> p8 while r2 leaves p8 for p5. post: p8 then holds r3 and r0, 2 <= 2;
    # renew: 2 before + 1 entering = 3 > 2. Same for a swap p9 <-> p8 (renew: 3 and 3)
    for moves in ([Move(0, "p9", "p8"), Move(2, "p8", "p5")], [Move(0, "p9", "p8"), Move(2, "p8", "p9")]):
        assert post.check(s0, moves) is None
        assert "p8 would hold 3 robots" in renew.check(s0, moves) and "capacity 2" in renew.check(s0, moves)
    # r2 p8 -> p9 alone: p9 would hold 3 under both rules
    for net in (post, renew):
        assert "p9 would hold 3 robots" in net.check(s0, [Move(2, "p8", "p9")])
        with pytest.raises(NotEnabledError, match="capacity"):
            net.fire(s0, [Move(2, "p8", "p9")])
    # a capacity override on the mall: p6 takes one robot
    net = SystemNet(ENV, "F y5", guided=False, capacity={"p6": 1})
    assert net.check(net.initial_state(), [Move(0, "p9", "p6")]) is None
    assert "p6 would hold 2" in net.check(net.initial_state(), [Move(0, "p9", "p6"), Move(1, "p9", "p6")])
    for bad in ({"p99": 1}, {"p6": 0}, {"p6": True}):
        with pytest.raises(ValueError):
            SystemNet(ENV, "F y5", capacity=bad)


@pytest.mark.parametrize("mission, moves, reason", [
    ("G !y3", [Move(0, "p9", "p6")], "observation {y3,y4} enables no spec transition from q0 (trap)"),
    (RUNNING, [Move(0, "p9", "p6"), Move(0, "p9", "p8")], "robot r1 moves twice"),
    (RUNNING, [Move(1, "p9", "p1")], "robot r2 has no move p9 -> p1"),
    (RUNNING, [Move(2, "p8", "p5")], "robot r3 is in p9, not p8"),
    (RUNNING, [Move(7, "p9", "p6")], "no robot 7"),
    (RUNNING, [], "at least one robot"),
])
def test_refused_macro_transitions_say_why(semantics, mission, moves, reason):
    net, unguided = mall_net(mission, semantics), SystemNet(ENV, mission, semantics=semantics, guided=False)
    s0 = net.initial_state()
    assert reason in net.check(s0, moves) and reason in unguided.check(s0, moves)
    with pytest.raises(NotEnabledError, match=re.escape(reason)):
        net.fire(s0, moves)


TIGHT = {"p3": 1, "p4": 1, "p6": 2, "p8": 1, "p9": 4, "p10": 2}


@settings(max_examples=60)
@given(sem=st.sampled_from(["post", "renew"]), mission=st.sampled_from([RUNNING, FORBIDDEN, MUTEX]),
       places=st.lists(st.sampled_from(ENV.places), min_size=4, max_size=4), data=st.data())
def test_gef_matches_oracle_on_random_states(sem, mission, places, data):
    """Every well-formed macro-transition from a random state under tight capacities:
    ``check(guided=False)``, the observation and the next state agree with the definition."""
    caps = {**ENV.capacities, **TIGHT}
    if any(n > caps[p] for p, n in Counter(places).items()):
        return
    net = SystemNet(ENV, mission, semantics=sem, guided=False, capacity=TIGHT)
    q = data.draw(st.sampled_from([s for s in range(net.dfa.n_states) if s not in net.dfa.traps]))
    s = State(tuple(places), q)
    for moves in well_formed_steps(ENV, s):
        ok, y, s2 = gef_oracle(ENV, net.dfa, sem, caps, s, moves)
        assert (net.check(s, moves, guided=False) is None) == ok, moves
        assert net.observation(s, moves) == y
        after, step = net.fire(s, moves, check=False)
        assert after == s2 and (step.moves, step.observation, step.q_from, step.q_to) == (moves, y, q, s2.q)


# -- guidance (docs/design.md §4 "Dead ends") --------------------------------------------------
def test_guided_first_step_leaves_p9_for_p8_or_p10():
    guided, s0 = mall_net(MUTEX, "post"), mall_net(MUTEX, "post").initial_state()
    assert guided.guided and guided.guidance.startswith("on") and guided.coreachable(s0)
    firsts = set()
    for seed in range(300):
        moves = guided.sample(s0, random.Random(seed))
        assert sorted(m.robot for m in moves) == [0, 1, 2, 3]
        assert {m.source for m in moves} == {"p9"} and {m.target for m in moves} <= {"p8", "p10"}
        firsts.add(frozenset(moves))
    every = {frozenset(Move(r, "p9", t) for r, t in enumerate(ts))
             for ts in itertools.product(["p8", "p10"], repeat=4)}
    assert {frozenset(m) for m in guided.enabled_steps(s0)} == every
    assert len(firsts) >= 12  # the policy draws among all 16, not one favourite


def test_unguided_first_steps_hit_dead_ends():
    guided, unguided = mall_net(MUTEX, "post"), SystemNet(ENV, MUTEX, guided=False)
    s0 = unguided.initial_state()
    firsts = [unguided.fire(s0, unguided.sample(s0, random.Random(seed)))[0] for seed in range(200)]
    assert all(map(unguided.coreachable, firsts))  # unguided: only traps count
    assert sum(not guided.coreachable(s) for s in firsts) > 100
    # one robot to p6 (y3) leaves only the y3/y4 branch, which never reaches y5 in the mall
    assert not guided.coreachable(unguided.fire(s0, [Move(0, "p9", "p6")])[0])
    assert "dead end" in guided.check(s0, [Move(0, "p9", "p6")])
    # four robots: along unguided walks, co-reachable iff final or some unguided successor is
    rng = random.Random(7)
    for mission in (MUTEX, FORBIDDEN):
        guided, unguided = mall_net(mission, "post"), SystemNet(ENV, mission, guided=False)
        for _ in range(3):
            s = unguided.initial_state()
            for _ in range(5):
                succs = [unguided.fire(s, m)[0] for m in unguided.enabled_steps(s)]
                assert guided.coreachable(s) == (guided.is_final(s) or any(map(guided.coreachable, succs)))
                if not succs or guided.is_final(s):
                    break
                s = rng.choice(succs)


SMALL_TEAMS = {  # name: (environment changes, capacity override)
    "2 robots": ({}, None),
    "capacity 1": ({"capacity": {"default": 1}, "team": {"robots": 2, "start": {"r1": "p9", "r2": "p8"}}},
                   None),
    "override": ({}, {"p3": 1, "p6": 1, "p8": 1}),
    "multi-label": (dict(places={**{p: sorted(ys) for p, ys in ENV.place_labels.items()},
                                 "p6": ["y3", "y5"], "p2": ["y6", "y1"]}), None),
}


@pytest.mark.parametrize("team", [*SMALL_TEAMS, "heterogeneous"])
@pytest.mark.parametrize("mission", [MUTEX, FORBIDDEN, "F y5 & G !y4", "F(y3 & y4 & y5) & F y6"])
def test_coreachable_matches_brute_force(team, mission, semantics):
    """Two robots, over the whole product (every legal configuration x live DFA state): the
    guided GEF's co-reachability and its enabled steps agree with the brute force."""
    changes, override = SMALL_TEAMS.get(team, (None, None))
    env = hetero_env() if changes is None else mall_env(**{"team": {"robots": 2, "start": "p9"}, **changes})
    caps = {**env.capacities, **(override or {})}
    net = SystemNet(env, mission, semantics=semantics, capacity=override)
    dfa = net.dfa
    configs = [c for c in itertools.product(*allowed_places(env))
               if all(n <= caps[p] for p, n in Counter(c).items())]
    starts = [State(c, q) for c in configs for q in range(dfa.n_states) if q not in dfa.traps]
    succ, good = brute_force(env, dfa, semantics, caps, starts)
    for s in succ:
        assert net.coreachable(s) == (s in good), s
        if s.q not in dfa.accepting:
            expect = {frozenset(m) for m in well_formed_steps(env, s)
                      if (o := gef_oracle(env, dfa, semantics, caps, s, m))[0] and o[2] in good}
            assert {frozenset(m) for m in net.enabled_steps(s)} == expect, s


@pytest.mark.parametrize("mission", [MUTEX, FORBIDDEN])
def test_coreachable_matches_brute_force_three_robots(mission, semantics):
    """Three identical robots (states up to permutation), and three robots of two classes
    listed fast, ground, fast with different starts: forward from the initial state."""
    same = mall_env(team={"robots": 3, "start": "p9"})
    mixed = hetero_env(order=("fast", "ground", "fast"), starts=("p9", "p8", "p10"))
    for env, key in ((same, lambda s: State(tuple(sorted(s.places)), s.q)), (mixed, lambda s: s)):
        net = SystemNet(env, mission, semantics=semantics)
        succ, good = brute_force(env, net.dfa, semantics, env.capacities, [net.initial_state()], key)
        assert net.coreachable(net.initial_state()) == (key(net.initial_state()) in good)
        assert all(net.coreachable(s) == (s in good) for s in succ)


# -- the policy ---------------------------------------------------------------------------------
@settings(max_examples=40)
@given(sem=st.sampled_from(["post", "renew"]), seed=st.integers(0, 2**32 - 1),
       name=st.sampled_from(["forbidden_zone", "sequentiality", "conditional_access", "recurrency"]))
def test_sample_returns_only_enabled_steps(sem, name, seed):
    net, rng = mall_net(cases.get(name).normal, sem), random.Random(seed)
    s = net.initial_state()
    for _ in range(30):
        moves = net.sample(s, rng)
        assert moves is not None, s  # guided, from a co-reachable state: never a deadlock
        assert net.check(s, moves) is None, (s, moves)
        s, _ = net.fire(s, moves)
        s = net.initial_state() if net.is_final(s) else s


def test_sample_is_none_at_a_deadlock():
    net = mall_net(MUTEX, "renew")  # renew sees the start's y4 in step 1: no branch survives
    assert not net.coreachable(net.initial_state())
    assert net.sample(net.initial_state(), random.Random(0)) is None
    assert list(net.enabled_steps(net.initial_state())) == []


def test_k_is_uniform_and_order_random():
    """Over 20000 policy steps of the forbidden_zone normal mission (post, guided)."""
    net, rng, n = mall_net(FORBIDDEN, "post"), random.Random(2024), 20_000
    ks, orders, s = Counter(), Counter(), net.initial_state()
    for _ in range(n):
        moves = net.sample(s, rng)
        ks[len(moves)] += 1
        if len(moves) == 4:
            orders[tuple(m.robot for m in moves)] += 1
        s, _ = net.fire(s, moves, check=False)
        s = net.initial_state() if net.is_final(s) else s
    freq = {k: ks[k] / n for k in range(1, 5)}
    assert sum((ks[k] - n / 4) ** 2 / (n / 4) for k in range(1, 5)) < 16.27, freq  # chi2(3), p=.001
    assert all(abs(f - 0.25) < 0.0125 for f in freq.values()), freq  # within 5 % of 1/4
    assert len(orders) == 24 and max(orders.values()) < 3 * min(orders.values()), orders


# -- stateful: the system net as a machine -----------------------------------------------------
MACHINE_CAPS = (("p3", 2), ("p5", 2), ("p6", 2), ("p8", 2))  # tight enough that capacity binds


class SystemNetMachine(RuleBasedStateMachine):
    """Fire random enabled macro-transitions of the forbidden_zone normal mission (tight
    capacities); track every token net with the Petri-net engine alongside the system net."""

    semantics = "post"

    def __init__(self):
        super().__init__()
        self.net, self.dfa = mall_net(FORBIDDEN, self.semantics, MACHINE_CAPS), ltl.to_dfa(FORBIDDEN)
        self.caps = {**ENV.capacities, **dict(MACHINE_CAPS)}
        self.new_run()

    def _fire(self, moves):
        before = self.state
        self.state, step = self.net.fire(before, moves)
        ok, y, after = gef_oracle(ENV, self.dfa, self.semantics, self.caps, before, moves)
        assert ok and step.observation == y and self.state == after and step.q_from == before.q
        for m in moves:  # each mover's robot net fires its own transition
            rn = self.net.robot_nets[m.robot]
            self.marks[m.robot] = fire(rn, self.marks[m.robot], f"{m.source}_{m.target}")
        t = spec_transition(self.net.spec, self.spec_mark, y)
        assert t is not None, (before, moves, y)
        self.spec_mark = fire(self.net.spec, self.spec_mark, t)
        self.log.append((tuple(moves), y, self.state))

    @precondition(lambda self: not self.net.is_final(self.state))
    @rule(seed=st.integers(0, 2**32 - 1))
    def fire_sampled(self, seed):
        self._fire(self.net.sample(self.state, random.Random(seed)))

    @precondition(lambda self: not self.net.is_final(self.state))
    @rule(data=st.data())
    def fire_enumerated(self, data):
        self._fire(data.draw(st.sampled_from(list(self.net.enabled_steps(self.state)))))

    @precondition(lambda self: self.net.is_final(self.state))
    @rule()
    def new_run(self):
        self.state = self.net.initial_state()
        self.marks = [rn.initial for rn in self.net.robot_nets]
        self.spec_mark, self.log = self.net.spec.initial, []

    @invariant()
    def one_token_per_robot_net_and_capacities_hold(self):
        for rn, mark, p in zip(self.net.robot_nets, self.marks, self.state.places, strict=True):
            assert mark == Marking({p: 1}) and p in rn.places
        assert all(n <= self.caps[p] for p, n in Counter(self.state.places).items())

    @invariant()
    def spec_net_is_one_safe(self):
        q = self.state.q
        assert 0 <= q < self.dfa.n_states and q not in self.dfa.traps
        assert {p: n for p, n in self.spec_mark.as_dict().items() if p != "p_end"} == {f"q{q}": 1}
        assert self.spec_mark["p_end"] == int(self.net.is_final(self.state))

    @invariant()
    def trace_never_in_a_trap(self):
        run = self.dfa.run([y for _, y, _ in self.log])  # the DFA on Y_1 .. Y_t, independently
        assert not set(run) & self.dfa.traps
        assert (run[-1] if run else self.dfa.initial) == self.state.q
        assert self.net.coreachable(self.state)

    @invariant()
    def replay_agrees(self):
        s = self.net.initial_state()
        for moves, y, expect in self.log:
            s, step = self.net.fire(s, moves)
            assert s == expect and step.observation == y


class RenewMachine(SystemNetMachine):
    semantics = "renew"


TestPostMachine = SystemNetMachine.TestCase
TestRenewMachine = RenewMachine.TestCase
TestPostMachine.settings = TestRenewMachine.settings = settings(max_examples=15, stateful_step_count=25)
