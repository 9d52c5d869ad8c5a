"""Tests of :mod:`nwnlib.core.petri`: markings, the token game, net validation and PNML.

The token game is checked on hand-built nets (expected markings written out by hand), the PNML
export by a round trip through our reader and by a third-party consumer: pm4py imports the
document and replays the same firing sequence with its own semantics, marking by marking. The
nets under test are the ShoppingMall's robot net and the spec net of the paper's running mission
``F(y1 & F(y2 & F y3))`` (docs/design.md §4), plus small weighted nets.
"""

from __future__ import annotations

import re

import pytest
from hypothesis import given
from hypothesis import strategies as st

from nwnlib import ltl, nwn
from nwnlib.core.env import load
from nwnlib.core.petri import (
    Marking,
    NotEnabledError,
    PetriNet,
    PNMLError,
    Transition,
    enabled,
    fire,
    fire_sequence,
    from_pnml,
    is_enabled,
    read_pnml,
    to_pnml,
    write_pnml,
)

RUNNING_MISSION = "F(y1 & F(y2 & F y3))"


def weighted_net() -> PetriNet:
    """p1 --2--> t_join --1--> p2 ; p2 --1--> t_split --3--> p1 (initially 3 tokens in p1)."""
    return PetriNet.build("w", ["p1", "p2"], [
        (Transition("t_join", "join", {"k": "v"}), {"p1": 2}, {"p2": 1}),
        (Transition("t_split"), {"p2": 1}, {"p1": 3}),
    ], {"p1": 3})


@pytest.fixture(scope="module")
def mall_robot_net() -> PetriNet:
    env = load("shopping_mall")
    return nwn.robot_net(env, env.robots[0])


@pytest.fixture(scope="module")
def running_spec_net() -> PetriNet:
    return nwn.spec_net(ltl.to_dfa(RUNNING_MISSION))


def between(net: PetriNet, a: str, b: str) -> str:
    """The one transition of a state-machine net that takes the token from ``a`` to ``b``."""
    (name,) = [t.name for t in net.transitions
               if dict(net.pre[t.name]) == {a: 1} and b in net.post[t.name]]
    return name


def net_summary(net: PetriNet) -> tuple:
    """Everything a round trip must keep, in comparable form."""
    return (net.name, net.places,
            [(t.name, t.label, dict(t.data)) for t in net.transitions],
            {t.name: dict(net.pre.get(t.name, {})) for t in net.transitions},
            {t.name: dict(net.post.get(t.name, {})) for t in net.transitions},
            net.initial.as_dict())


# -- Marking -------------------------------------------------------------------------------
def test_marking_ignores_zero_counts_and_is_hashable():
    m = Marking({"p9": 1, "p1": 0})
    assert m == Marking({"p9": 1}) == Marking([("p9", 1)])
    assert hash(m) == hash(Marking({"p9": 1}))
    assert m["p9"] == 1 and m["p1"] == 0 and m["p42"] == 0
    assert m.as_dict() == {"p9": 1}
    assert len({m, Marking({"p9": 1, "p3": 0}), Marking({"p9": 2})}) == 2
    assert Marking() == Marking({"p1": 0})


def test_marking_order_independent():
    assert Marking({"a": 1, "b": 2}) == Marking({"b": 2, "a": 1})
    assert Marking([("a", 1), ("a", 2)]) == Marking({"a": 3})


@pytest.mark.parametrize("bad", [-1, True, False, 1.0, "1", None])
def test_marking_rejects_negative_and_non_integer_counts(bad):
    with pytest.raises(ValueError, match="p1"):
        Marking({"p1": bad})


# -- token game ----------------------------------------------------------------------------
def test_enabled_and_fire_are_pure():
    net = weighted_net()
    m0 = net.initial
    assert [t.name for t in enabled(net, m0)] == ["t_join"]
    m1 = fire(net, m0, "t_join")
    assert m0 == Marking({"p1": 3})          # the input marking is unchanged
    assert m1 == Marking({"p1": 1, "p2": 1})  # weight 2 consumed, weight 1 produced
    assert [t.name for t in enabled(net, m1)] == ["t_split"]
    assert fire(net, m1, net.transition("t_split")) == Marking({"p1": 4})  # weight 3 produced
    assert is_enabled(net, m0, "t_join") and not is_enabled(net, m0, "t_split")


def test_weighted_arc_needs_its_full_weight():
    net = weighted_net()
    m = Marking({"p1": 1})
    assert enabled(net, m) == ()
    with pytest.raises(NotEnabledError):
        fire(net, m, "t_join")


def test_fire_sequence_lists_every_intermediate_marking():
    net = weighted_net()
    seq = ["t_join", "t_split", "t_join", "t_join"]
    # 3 -> (1, 1) -> (4, 0) -> (2, 1) -> (0, 2)
    assert fire_sequence(net, seq) == [Marking({"p1": 1, "p2": 1}), Marking({"p1": 4}),
                                       Marking({"p1": 2, "p2": 1}), Marking({"p2": 2})]
    assert fire_sequence(net, []) == []
    assert fire_sequence(net, ["t_split"], Marking({"p2": 1})) == [Marking({"p1": 3})]


def test_not_enabled_error_names_transition_and_marking():
    net = weighted_net()
    with pytest.raises(NotEnabledError) as info:
        fire(net, net.initial, "t_split")
    msg = str(info.value)
    assert "t_split" in msg and "p1: 3" in msg
    assert isinstance(info.value, ValueError)
    with pytest.raises(NotEnabledError, match="t_join"):
        fire_sequence(net, ["t_join", "t_join"])  # one token left, weight 2


def test_unknown_transition_is_a_key_error():
    with pytest.raises(KeyError, match="nope"):
        fire(weighted_net(), Marking({"p1": 3}), "nope")


def test_robot_net_walk(mall_robot_net):
    net = mall_robot_net
    walk = [between(net, "p9", "p6"), between(net, "p6", "p3"), between(net, "p3", "p4")]
    assert [m.as_dict() for m in fire_sequence(net, walk)] == [{"p6": 1}, {"p3": 1}, {"p4": 1}]
    # from p9 only the moves to p6, p8, p10 (docs/design.md §2) are enabled
    assert sorted(t.label for t in enabled(net, net.initial)) == ["p9->p10", "p9->p6", "p9->p8"]


# -- validation ----------------------------------------------------------------------------
@pytest.mark.parametrize("places, arcs, initial, match", [
    (["p", "p"], [], {}, "duplicate place"),
    (["p"], [(Transition("t"), {"p": 1}, {}), (Transition("t"), {}, {"p": 1})], {}, "duplicate transition"),
    (["p"], [(Transition("t"), {"q": 1}, {})], {}, "unknown place 'q'"),
    (["p"], [(Transition("t"), {}, {"q": 1})], {}, "unknown place 'q'"),
    (["p"], [(Transition("t"), {"p": 0}, {})], {}, "weight 0"),
    (["p"], [(Transition("t"), {}, {"p": True})], {}, "weight True"),
    (["p"], [(Transition("t"), {"p": 1}, {})], {"q": 1}, "unknown place 'q'"),
])
def test_petri_net_validation(places, arcs, initial, match):
    with pytest.raises(ValueError, match=match):
        PetriNet.build("bad", places, arcs, initial)


def test_place_and_transition_sharing_a_name_is_rejected_or_round_trips():
    """PNML ids are unique per net: a place and a transition called ``x`` either fail at
    construction, or ``to_pnml`` must still write a document that ``from_pnml`` reads back."""
    try:
        net = PetriNet.build("n", ["x", "p"], [(Transition("x"), {"x": 1}, {"p": 1})], {"x": 1})
    except ValueError:
        return
    assert net_summary(from_pnml(to_pnml(net))) == net_summary(net)


# -- PNML round trip -----------------------------------------------------------------------
def test_pnml_round_trip_robot_net(mall_robot_net):
    back = from_pnml(to_pnml(mall_robot_net))
    assert net_summary(back) == net_summary(mall_robot_net)
    assert back.transition("p9_p6").data["duration"] == "5"


def test_pnml_round_trip_spec_net(running_spec_net):
    back = from_pnml(to_pnml(running_spec_net))
    assert net_summary(back) == net_summary(running_spec_net)
    assert back.initial == Marking({"q0": 1}) and "p_end" in back.places


def test_pnml_round_trip_weighted():
    net = weighted_net()
    assert net_summary(from_pnml(to_pnml(net))) == net_summary(net)


def test_write_and_read_pnml(tmp_path, running_spec_net):
    path = tmp_path / "spec.pnml"
    write_pnml(running_spec_net, path)
    assert net_summary(read_pnml(path)) == net_summary(running_spec_net)
    assert [p.name for p in tmp_path.iterdir()] == ["spec.pnml"]  # no temp file left behind
    write_pnml(weighted_net(), path)  # overwrites in place
    assert read_pnml(path).name == "w"


def test_pnml_ids_are_unique():
    """ISO/IEC 15909-2 wants unique ids; arc ids must not clash with a place named ``a0``."""
    net = PetriNet.build("n", ["a0", "a1"], [(Transition("t"), {"a0": 1}, {"a1": 1})], {"a0": 1})
    ids = re.findall(r'\bid="([^"]*)"', to_pnml(net))
    assert len(ids) == len(set(ids)), sorted(ids)


SAFE_TEXT = st.text(st.characters(codec="utf-8", categories=("L", "N", "P", "S")), min_size=1,
                    max_size=8)


@st.composite
def small_nets(draw) -> PetriNet:
    places = [f"p{i}" for i in range(draw(st.integers(1, 5)))]
    arcs = []
    for i in range(draw(st.integers(0, 5))):
        weights = st.dictionaries(st.sampled_from(places), st.integers(1, 3), max_size=3)
        label = draw(st.none() | SAFE_TEXT.filter(lambda s, i=i: s != f"t{i}"))
        data = draw(st.dictionaries(SAFE_TEXT, SAFE_TEXT | st.just("a b"), max_size=3))
        arcs.append((Transition(f"t{i}", label, data), draw(weights), draw(weights)))
    initial = draw(st.dictionaries(st.sampled_from(places), st.integers(0, 4), max_size=3))
    return PetriNet.build("rand", places, arcs, initial)


@given(small_nets())
def test_pnml_round_trip_random_nets(net):
    assert net_summary(from_pnml(to_pnml(net))) == net_summary(net)


# -- bad PNML ------------------------------------------------------------------------------
GOOD = to_pnml(weighted_net())


@pytest.mark.parametrize("text, match", [
    ("this is not xml", "not XML"),
    ("<pnml><net", "not XML"),
    ("", "not XML"),
    ('<pnml xmlns="http://www.pnml.org/version-2009/grammar/pnml"/>', "no <net>"),
    (GOOD.replace('target="t_join"', 'target="p2"', 1), "arc 'a0'"),
    (GOOD.replace('target="t_join"', 'target="ghost"', 1), "'ghost'"),
    (GOOD.replace("<text>2</text>", "<text>two</text>", 1), "arc 'a0'.*'two'"),
    (GOOD.replace("<text>2</text>", "<text>1.5</text>", 1), "arc 'a0'.*'1.5'"),
    (GOOD.replace("<text>2</text>", "<text>0</text>", 1), "arc 'a0'"),
    (GOOD.replace("<text>2</text>", "<text>-2</text>", 1), "arc 'a0'"),
    (GOOD.replace("<text>3</text>", "<text>3.0</text>", 1), "place 'p1'.*'3.0'"),
    (GOOD.replace("<text>3</text>", "<text>many</text>", 1), "place 'p1'"),
    (GOOD.replace('<place id="p1">', "<place>", 1), "<place> without id"),
    (GOOD.replace('<transition id="t_join">', "<transition>", 1), "<transition> without id"),
])
def test_bad_pnml_names_the_element(text, match):
    assert "<text>2</text>" in GOOD and "<text>3</text>" in GOOD and 'id="a0"' in GOOD
    with pytest.raises(PNMLError, match=match):
        from_pnml(text, source="bad.pnml")


@pytest.mark.parametrize("digit", ["\u00b2", "\u2460"])  # superscript two, circled one
def test_bad_pnml_unicode_digits_are_pnml_errors(digit):
    """``str.isdigit`` accepts these but ``int`` does not: still a PNMLError naming the element."""
    with pytest.raises(PNMLError, match="arc 'a0'"):
        from_pnml(GOOD.replace("<text>2</text>", f"<text>{digit}</text>", 1))
    with pytest.raises(PNMLError, match="place 'p1'"):
        from_pnml(GOOD.replace("<text>3</text>", f"<text>{digit}</text>", 1))


def test_read_pnml_names_the_file(tmp_path):
    path = tmp_path / "broken.pnml"
    path.write_text("<pnml>", encoding="utf-8")
    with pytest.raises(PNMLError, match="broken.pnml"):
        read_pnml(path)


# -- pm4py as a third-party consumer -------------------------------------------------------
@pytest.fixture(scope="module")
def pm4py_api():
    from pm4py.objects.petri_net import semantics
    from pm4py.objects.petri_net.importer import importer as pnml_importer
    return pnml_importer, semantics


def replay_in_pm4py(pm4py_api, net: PetriNet, sequence: list[str], tmp_path) -> None:
    """Import our PNML into pm4py and replay ``sequence`` there and here, step by step."""
    pnml_importer, semantics = pm4py_api
    path = tmp_path / f"{net.name}.pnml"
    write_pnml(net, path)
    pn, im, _ = pnml_importer.apply(str(path))
    assert {p.name for p in pn.places} == set(net.places)
    assert {(t.name, t.label) for t in pn.transitions} == {
        (t.name, t.label if t.label is not None else t.name) for t in net.transitions}
    by_name = {t.name: t for t in pn.transitions}

    def as_dict(m) -> dict[str, int]:
        return {p.name: n for p, n in m.items() if n}

    ours, theirs = net.initial, im
    assert as_dict(theirs) == ours.as_dict()
    for name in sequence:
        assert {t.name for t in semantics.enabled_transitions(pn, theirs)} == {
            t.name for t in enabled(net, ours)}, f"before {name}"
        ours, theirs = fire(net, ours, name), semantics.execute(by_name[name], pn, theirs)
        assert theirs is not None, f"pm4py refuses {name}"
        assert as_dict(theirs) == ours.as_dict(), f"after {name}"


def test_pm4py_replays_robot_net_walk(pm4py_api, mall_robot_net, tmp_path):
    net = mall_robot_net
    walk = [between(net, a, b) for a, b in [("p9", "p6"), ("p6", "p3"), ("p3", "p4")]]
    replay_in_pm4py(pm4py_api, net, walk, tmp_path)


def test_pm4py_replays_spec_net_path_to_p_end(pm4py_api, running_spec_net, tmp_path):
    net = running_spec_net
    # the trace {y4} {y1} {y2} {y3}: stay in q0, then q0 -> q1 -> q2 -> q3 (accepting, marks p_end)
    path = [between(net, a, b) for a, b in [("q0", "q0"), ("q0", "q1"), ("q1", "q2"), ("q2", "q3")]]
    assert fire_sequence(net, path)[-1] == Marking({"q3": 1, "p_end": 1})
    replay_in_pm4py(pm4py_api, net, path, tmp_path)


def test_pm4py_replays_weighted_arcs(pm4py_api, tmp_path):
    replay_in_pm4py(pm4py_api, weighted_net(), ["t_join", "t_split", "t_join", "t_join"], tmp_path)
