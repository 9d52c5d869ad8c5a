"""Beyond the paper (issue 8): localisation by the monitor (hand-built trajectories with a known
violating step and robot, and the generator's independent record), gradient x input
attributions, the mission-conditioned model's formula tokens and forward pass, the exact
monitor as a detector on every mission case, ``nwn detect --explain``, the second environment,
the per-robot timing statistic of the low-level case."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st

from nwnlib import conditioned as cond
from nwnlib import ltl
from nwnlib import train as tr
from nwnlib.cli import main
from nwnlib.core.env import load as load_env
from nwnlib.data.cases import CASES
from nwnlib.data.generate import generate
from nwnlib.data.trajlog import Action, dumps, loads, observations
from nwnlib.detect.attribution import explain, token_attributions
from nwnlib.detect.baselines import monitor_predict
from nwnlib.detect.encoding import Vocabulary, encode
from nwnlib.detect.localise import Blame, monitor_blame, step_observation
from nwnlib.detect.model import Detector, ModelConfig
from nwnlib.experiments.beyond import HELD_OUT, timing_statistic

MALL = load_env("shopping_mall")
START = {r.id: MALL.labels(r.start) for r in MALL.robots}       # every robot at p9 {y4}
FORBIDDEN = CASES["forbidden_zone"].normal                       # F(y8 & F(y7 & F y5)) & G(!y10 & !y9 & !y6)
TINY = ModelConfig(d_model=32, heads=2, layers=1, ff=64, head_hidden=16, dropout=0.0)


pytestmark = pytest.mark.usefixtures("torch_state")   # conftest.py


def _start(meta):
    return {int(r[1:]): MALL.labels(p) for r, p in meta["team_start"].items()}


# -- 1. the exact monitor as a detector ------------------------------------------------------------
@pytest.mark.parametrize("case", [c for c in CASES if CASES[c].kind == "mission"])
def test_exact_monitor_detector_scores_one_on_every_mission_case(case):
    d = generate(case, 40, seed=3)
    y = [r["label"] for r in d.labels]
    p = monitor_predict(d.trajectories, CASES[case].normal, _start(d.meta), d.meta["semantics"])
    m = tr.metrics(y, p, 0.5)
    assert (m["accuracy"], m["precision"], m["recall"], m["f1"]) == (1.0, 1.0, 1.0, 1.0)


def test_exact_monitor_cannot_see_low_level_timing():
    d = generate("low_level", 40, seed=3)
    p = monitor_predict(d.trajectories, CASES["low_level"].normal, _start(d.meta), "post")
    assert p.sum() == 0  # every run, slow or fast or crowded, satisfies the mission


# -- 2. localisation by the monitor ---------------------------------------------------------------
def test_blame_names_the_robot_that_entered_the_forbidden_zone():
    # step 0: r1 p9 -> p8 {y8}; step 1: r1 p8 -> p5 {y7} and r2 p9 -> p10 {y10} (forbidden)
    t = loads("r1(6):p9(y4),p8(y8)\nr1(7):p8(y8),p5(y7)-r2(6):p9(y4),p10(y10)\n\n")[0]
    assert monitor_blame(FORBIDDEN, t, START) == Blame("trap", 1, (2,))
    verdict = ltl.monitor(FORBIDDEN, [frozenset(o) for o in
                                      [{"y8", "y4"}, {"y7", "y10", "y4"}]])
    assert verdict.decided_at == 1 and not verdict.satisfied  # the monitor agrees on the step


def test_blame_needs_both_robots_when_both_entered():
    t = loads("r1(6):p9(y4),p10(y10)-r2(6):p9(y4),p10(y10)\n\n")[0]
    assert monitor_blame(FORBIDDEN, t, START) == Blame("trap", 0, (1, 2))


def test_blame_of_a_violation_by_robots_standing_still():
    # G !y4 is violated at step 0 by the robots that stay at p9; the mover is not to blame
    t = loads("r1(6):p9(y4),p8(y8)\n\n")[0]
    assert monitor_blame("G !y4 & F y8", t, START) == Blame("trap", 0, ())


def test_blame_of_a_satisfied_run_and_of_a_run_decided_at_its_end():
    ok = loads("r1(6):p9(y4),p8(y8)\nr1(7):p8(y8),p5(y7)\nr1(4):p5(y7),p3(y1)\nr1(7):p3(y1),p1(y5)\n\n")[0]
    assert monitor_blame(FORBIDDEN, ok, START) == Blame("none", -1, ())
    # sequentiality has no trap: only the end of a run decides
    t = loads("r1(5):p9(y4),p6(y3)\nr1(9):p6(y3),p3(y1)\n\n")[0]
    assert monitor_blame(CASES["sequentiality"].normal, t, START) == Blame("end", 1, ())


def test_blame_of_an_empty_trajectory_is_an_error():
    with pytest.raises(ValueError, match="empty trajectory"):
        monitor_blame(FORBIDDEN, (), START)


def test_step_observation_undoes_moves_under_both_semantics():
    step = loads("r1(6):p9(y4),p10(y10)-r2(6):p9(y4),p8(y8)\n")[0][0]
    before = {1: frozenset({"y4"}), 2: frozenset({"y4"}), 3: frozenset({"y4"})}
    assert step_observation(before, step, "post") == {"y10", "y8", "y4"}
    assert step_observation(before, step, "post", frozenset({1})) == {"y8", "y4"}
    assert step_observation(before, step, "post", frozenset({1, 2})) == {"y4"}
    assert step_observation(before, step, "renew", frozenset({2})) == {"y4", "y10"}


@pytest.mark.parametrize("case", ["forbidden_zone", "mutual_exclusion", "conditional_access"])
def test_blame_step_is_the_generators_violation_step(case):
    """The generator records the trap step from the run's own observations (nets); the blame is
    computed from the log: the two must agree, and every blamed robot really matters."""
    d = generate(case, 40, seed=5)
    dfa = ltl.to_dfa(CASES[case].normal)
    start = _start(d.meta)
    checked = 0
    for t, row in zip(d.trajectories, d.labels, strict=True):
        b = monitor_blame(dfa, t, start)
        if row["label"] == 0:
            assert b.kind == "none"
            continue
        if row["violation_step"] < 0:
            assert b.kind == "end"
            continue
        assert (b.kind, b.step) == ("trap", row["violation_step"])
        checked += 1
        # undoing every other mover's move still leaves the DFA in the trap: the blamed robots
        # are the ones that matter
        trace = observations(t, start)
        q = dfa.initial if b.step == 0 else dfa.run(trace[:b.step])[-1]
        before = _before(start, t, b.step)
        others = frozenset(a.robot for a in t[b.step]) - set(b.robots)
        assert dfa.table[q][dfa.code(step_observation(before, t[b.step], "post", others))] in dfa.traps
        alone = [dfa.table[q][dfa.code(step_observation(before, t[b.step], "post", frozenset({r})))]
                 not in dfa.traps for r in b.robots]
        assert all(alone) or not any(alone)  # minimal sets of one robot each, or of more
    assert checked > 0


def _before(start, t, k):
    where = dict(start)
    for s in t[:k]:
        for a in s:
            where[a.robot] = a.y_end
    return where


# -- 2b. attributions of the learned model --------------------------------------------------------
def _planted(n: int, seed: int):
    """Label 1 iff one step has robot 2 moving into p8 (the planted step); else never p8."""
    rng = random.Random(seed)
    trajs, ys, where = [], [], []
    for i in range(n):
        steps = [tuple(Action(rng.randint(1, 4), 5.0, p, q, frozenset({f"y{p}"}), frozenset({f"y{q}"}))
                       for p, q in [(rng.randint(1, 7), rng.randint(1, 7))])
                 for _ in range(rng.randint(4, 8))]
        k = -1
        if i % 2:
            k = rng.randrange(len(steps))
            steps[k] = (Action(2, 5.0, 3, 8, frozenset({"y3"}), frozenset({"y8"})),)
        trajs.append(tuple(steps))
        ys.append(i % 2)
        where.append(k)
    return trajs, ys, where


def test_token_attributions_have_one_score_per_action_and_explain_sums_them():
    t = loads("r1(5):p9(y4),p6(y3)\nr1(9):p6(y3),p3(y1)-r2(5):p9(y4),p6(y3)\n\n")
    v = Vocabulary.fit(t)
    torch.manual_seed(0)
    m = Detector(TINY, v)
    (a,) = token_attributions(m, t, v)
    (e,) = explain(m, t, v)
    assert a.shape == (3,)
    assert np.allclose(e.steps, [a[0], a[1] + a[2]])
    assert e.robots == pytest.approx({1: a[0] + a[1], 2: a[2]})
    assert all(p.grad is None for p in m.parameters())  # the model is left as it was


def test_gradient_times_input_finds_the_planted_step():
    trajs, ys, where = _planted(240, 0)
    res = tr.fit(trajs, ys, TINY, tr.TrainConfig(epochs=12, threads=1, lr=3e-3))
    idx = [i for i in res.split.test if ys[i] == 1] + [i for i in res.split.val if ys[i] == 1]
    assert tr.evaluate(res, trajs, ys)["accuracy"] >= 0.9
    exps = explain(res.model, [trajs[i] for i in idx], res.vocab)
    hits = [e.step == where[i] for i, e in zip(idx, exps, strict=True)]
    robots = [e.robot == 2 for e in exps]
    chance = np.mean([1 / len(trajs[i]) for i in idx])
    assert np.mean(hits) >= 0.7 > chance + 0.4, (np.mean(hits), chance)
    assert np.mean(robots) >= 0.7


def test_cli_detect_explain(tmp_path, capsys):
    trajs, ys, where = _planted(80, 1)
    res = tr.fit(trajs, ys, TINY, tr.TrainConfig(epochs=6, threads=1, lr=3e-3))
    model = tmp_path / "M.pt"
    tr.save_checkpoint(model, res)
    log = tmp_path / "log.txt"
    log.write_text(dumps(trajs[:10]))
    assert main(["detect", "--explain", "--model", str(model), str(log)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "index,score,label,step,robot" and len(lines) == 11
    p = tr.predict(res.model, trajs[:10], res.vocab)
    exps = explain(res.model, list(trajs[:10]), res.vocab)
    for i, line in enumerate(lines[1:]):
        index, score, label, step, robot = line.split(",")
        assert int(index) == i and int(label) == int(p[i] >= res.threshold)
        if int(label):
            assert (int(step), robot) == (exps[i].step, f"r{exps[i].robot}")
        else:
            assert (step, robot) == ("", "")


# -- 3. the mission-conditioned model ---------------------------------------------------------------
_props = st.sampled_from([f"y{i}" for i in range(1, 11)]).map(ltl.Prop)
_formulas = st.recursive(
    _props | st.sampled_from([ltl.TRUE, ltl.FALSE]),
    lambda inner: st.one_of(
        *[st.builds(k, inner) for k in (ltl.Not, ltl.Next, ltl.WeakNext, ltl.Eventually, ltl.Always)],
        *[st.builds(k, inner, inner) for k in (ltl.And, ltl.Or, ltl.Implies, ltl.Iff, ltl.Until,
                                                ltl.Release)]),
    max_leaves=12)


@given(_formulas)
def test_formula_tokens_round_trip(f):
    tokens = cond.formula_tokens(f)
    assert cond.parse_tokens(tokens) == f
    assert len(tokens) == _size(f)  # one token per node of the syntax tree


def _size(f) -> int:
    return 1 + sum(_size(c) for c in f.children)


@pytest.mark.parametrize("mission", [c.normal for c in CASES.values()] + [c.normal for c in HELD_OUT])
def test_formula_tokens_of_every_mission_round_trip(mission):
    assert cond.parse_tokens(cond.formula_tokens(mission)) == ltl.parse(mission)


@pytest.mark.parametrize("tokens, message", [(["F", "&", "y1"], "end early"),
                                             (["y1", "y2"], "go on after"), (["F", "("], "not a formula")])
def test_parse_tokens_errors(tokens, message):
    with pytest.raises(ValueError, match=message):
        cond.parse_tokens(tokens)


def test_mission_vocabulary_reserves_padding_and_unknown():
    mv = cond.MissionVocabulary.fit(["F(y1 & F y2)"])
    ids, mask = mv.batch(["F(y1 & F y2)", "F y9"])
    assert ids.shape == (2, 5) and mask.tolist() == [[True] * 5, [True, True, False, False, False]]
    assert ids[1, 1] == 1  # y9 was never seen: the unknown index, not a real one


@pytest.fixture(scope="module")
def conditioned_model():
    t = loads("r1(5):p9(y4),p6(y3)\nr1(9):p6(y3),p3(y1)-r2(5):p9(y4),p6(y3)\n\nr1(6):p9(y4),p8(y8)\n\n")
    v = Vocabulary.fit(t)
    mv = cond.MissionVocabulary.fit([c.normal for c in CASES.values()])
    torch.manual_seed(0)
    return cond.ConditionedDetector(TINY, v, mv).eval(), t, v


def test_conditioned_forward_shapes_mission_matters_and_padding_does_not(conditioned_model):
    model, t, v = conditioned_model
    b = encode(t, v)
    a = CASES["forbidden_zone"].normal
    with torch.no_grad():
        out = model(cond.MissionBatch(b, *model.missions.batch([a, a])))
        assert out.shape == (2,)
        other = model(cond.MissionBatch(b, *model.missions.batch([a, CASES["sequentiality"].normal])))
        assert torch.allclose(out[0], other[0]) and not torch.allclose(out[1], other[1])
        padded = model(cond.MissionBatch(b, *model.missions.batch([a, "F(" * 10 + "y1" + ")" * 10])))
        assert torch.allclose(out[0], padded[0], atol=1e-6)  # a longer mission pads the other row
    with pytest.raises(ValueError, match="needs the missions"):
        model(b)


def test_conditioned_fit_is_deterministic_and_predicts_in_order():
    trajs, ys, _ = _planted(60, 2)
    missions = ["F y8" if i % 3 else "G !y8" for i in range(60)]
    s = tr.split(trajs, ys, 0)
    tc = tr.TrainConfig(epochs=2, threads=1)
    a, b = (cond.fit(trajs, ys, missions, s, TINY, tc) for _ in range(2))
    for (k, x), (_, z) in zip(a.model.state_dict().items(), b.model.state_dict().items(), strict=True):
        assert torch.equal(x, z), k
    p = cond.predict(a.model, trajs, missions, a.vocab)
    rev = cond.predict(a.model, trajs[::-1], missions[::-1], a.vocab)
    assert np.allclose(p, rev[::-1], atol=1e-6)


# -- 4. the second environment ------------------------------------------------------------------
def test_office_floor_is_another_topology_with_the_malls_labels():
    office = load_env("office_floor")
    assert office.label_set == MALL.label_set
    degree = lambda e: sorted(len(list(e.neighbours(p))) for p in e.places)  # noqa: E731
    assert degree(office) != degree(MALL)
    for case in CASES:  # every case's missions can be completed there
        d = generate(case, 10, seed=0, env=office)
        assert d.meta["environment"] == "office_floor" and len(d.trajectories) == 10


# -- 5. the low-level case's timing signal per robot ----------------------------------------------
def test_timing_statistic_by_hand():
    mean = {(9, 6): math.log(5.0), (6, 3): math.log(4.0)}
    # r1 twice at 2x its moves' nominal; r2 nominal; r3's move is unknown (left out)
    t = loads("r1(10):p9(y4),p6(y3)-r2(5):p9(y4),p6(y3)-r3(7):p9(y4),p8(y8)\n"
              "r1(8):p6(y3),p3(y1)\n")[0]
    assert timing_statistic(t, mean, 0.2) == pytest.approx(math.log(2) * math.sqrt(2) / 0.2)
    fast = loads("r2(2.5):p9(y4),p6(y3)\n")[0]            # |z| of a fast robot too
    assert timing_statistic(fast, mean, 0.5) == pytest.approx(math.log(2) / 0.5)
    assert timing_statistic(loads("r3(7):p9(y4),p8(y8)\n")[0], mean, 0.2) == 0.0


def test_robot_timing_on_a_generated_low_level_dataset(tmp_path):
    from nwnlib import durations, pipeline, trajlog
    from nwnlib.experiments.beyond import robot_timing

    params = pipeline.load(scale="smoke")
    d = generate("low_level", 200, seed=5)
    trajlog.write_dataset(tmp_path / "ll", d.trajectories, d.labels, d.meta)
    (tmp_path / "tables").mkdir()
    for name, t in _tables(load_env("shopping_mall")).items():   # the reference needs tables
        durations.save(t, tmp_path / "tables" / f"{name}.json")
    y = [int(r["label"]) for r in d.labels]
    result = tr.fit(d.trajectories, y, TINY, tr.TrainConfig(epochs=1, threads=1))
    tr.save_checkpoint(tmp_path / "m.pt", result, None, {"test_indices": list(result.split.test)})
    out = robot_timing(params, tmp_path / "ll", tmp_path / "m.pt", tmp_path / "tables")
    assert out["model"] == pipeline.rounded(tr.evaluate(result, d.trajectories, y))
    by = out["by_variant"]
    assert sum(r["n"] for r in by.values()) == out["timing_statistic"]["n"] == len(result.split.test)
    # nominal durations x N(1, 0.1) noise: a robot 1.6x slow or 0.6x fast throughout stands out,
    # crowding leaves the durations alone
    assert by["slow"]["timing_flagged"] >= 0.75 and by["fast"]["timing_flagged"] >= 0.75
    assert by["normal"]["timing_flagged"] <= 0.25
    assert out["timing_statistic"]["roc_auc"] > 0.8
    other = tr.split(d.trajectories, y, seed=1)
    tr.save_checkpoint(tmp_path / "o.pt", result, None, {"test_indices": list(other.test)})
    with pytest.raises(ValueError, match="split differs"):
        robot_timing(params, tmp_path / "ll", tmp_path / "o.pt", tmp_path / "tables")


# -- the likelihood-ratio reference (nwnlib.detect.oracle) ----------------------------------------------
def _tables(env, spread=(0.85, 1.0, 1.15), slow=1.6, fast=0.6):
    """Tables for every move of ``env``: nominal samples around its nominal seconds; the slow
    and fast profiles scaled."""
    from nwnlib.data.durations import DurationTable, MoveDurations

    def table(f):
        return DurationTable.from_moves(
            MoveDurations.of(env.place_id(a), env.place_id(b), [s * f * k for k in spread])
            for a, b, s in env.directed_moves())
    return {"nominal": table(1.0), "slow": table(slow), "fast": table(fast)}


def test_likelihood_ratio_by_hand_against_scipy():
    from scipy.stats import norm

    from nwnlib.data.durations import DurationTable, MoveDurations
    from nwnlib.detect.oracle import LikelihoodRatio

    def table(xs):
        return DurationTable.from_moves([MoveDurations.of(9, 6, xs), MoveDurations.of(6, 3, xs)])
    nom, slow, fast = [4.0, 5.0, 6.0], [7.0, 8.0, 9.0], [2.5, 3.0, 3.5]
    o = LikelihoodRatio(table(nom), {"slow": table(slow), "fast": table(fast)}, {1: 9, 2: 9},
                        {9: 4, 6: 4, 3: 4}, ("slow", "fast", "slowdown", "crowding"))
    # r1 moves twice (5 s, 8 s), r2 once (3 s)
    t = loads("r1(5):p9(y4),p6(y3)-r2(3):p9(y4),p6(y3)\nr1(8):p6(y3),p3(y1)\n")[0]

    def lr(x, xs):   # log N(log x; mean, sd of log samples) - the same under nominal
        ls = np.log(xs)
        return norm.logpdf(np.log(x), ls.mean(), ls.std()) - norm.logpdf(np.log(x), np.log(nom).mean(),
                                                                           np.log(nom).std())
    s = {"r1": [lr(5, slow), lr(8, slow)], "r2": [lr(3, slow)]}
    f = {"r1": [lr(5, fast), lr(8, fast)], "r2": [lr(3, fast)]}
    mix = (np.mean([np.exp(sum(s["r1"])), np.exp(sum(s["r2"]))])        # slow: r1 or r2
           + np.mean([np.exp(sum(f["r1"])), np.exp(sum(f["r2"]))])      # fast
           + np.exp(s["r1"][1])) / 4                                    # slowdown: r1 after 1 move
    assert o.log_ratio(t) == pytest.approx(math.log(mix), rel=1e-9)
    assert not o.crowded(t)
    # a third robot entering p6 while r1 and r2 are there: 3 > capacity 2
    tight = LikelihoodRatio(table(nom), {"slow": table(slow), "fast": table(fast)},
                            {1: 9, 2: 9, 3: 9}, {9: 4, 6: 2, 3: 2}, ("slow",))
    crowd = loads("r1(5):p9(y4),p6(y3)-r2(5):p9(y4),p6(y3)\nr3(5):p9(y4),p6(y3)\n")[0]
    assert tight.crowded(crowd) and tight.log_ratio(crowd) == math.inf
    assert not tight.crowded(crowd[:1])


def test_likelihood_ratio_errors():
    from nwnlib.detect.oracle import LikelihoodRatio

    tables = _tables(load_env("shopping_mall"))
    with pytest.raises(ValueError, match=r"variants: expected some of .* got \['late'\]"):
        LikelihoodRatio(tables["nominal"], tables, {}, {}, ("slow", "late"))
    with pytest.raises(ValueError, match=r"need the tables \['fast'\]"):
        LikelihoodRatio(tables["nominal"], {"slow": tables["slow"]}, {}, {}, ("slow", "fast"))
    o = LikelihoodRatio(tables["nominal"], tables, {1: 9}, {}, ("slow",))
    with pytest.raises(ValueError, match=r"move p9 -> p99 of robot r1 is not in the duration tables"):
        o.log_ratio(loads("r1(5):p9(y4),p99(y3)\n")[0])


def test_likelihood_ratio_on_a_generated_low_level_dataset(tmp_path):
    """The generator's own capacities: every crowding run is crowded and no normal run is; with
    its tables, the Bayes decision flags slow and fast robots and passes normal runs."""
    from nwnlib import durations, pipeline, trajlog
    from nwnlib.detect.oracle import LikelihoodRatio, capacities
    from nwnlib.experiments.beyond import robot_timing

    env = load_env("shopping_mall")
    tables = _tables(env)
    params = pipeline.load(scale="smoke")
    d = generate("low_level", 200, seed=3, params=params.generator, durations=tables["nominal"],
                 profile_tables={"slow": tables["slow"], "fast": tables["fast"]})
    ll = params.generator.low_level
    o = LikelihoodRatio(tables["nominal"], tables,
                        {int(r[1:]): env.place_id(q) for r, q in d.meta["team_start"].items()},
                        capacities(env, ll.nominal_capacity, ll.start_capacity), ll.variants)
    variant = [r["variant"] for r in d.labels]
    crowded = [o.crowded(t) for t in d.trajectories]
    assert crowded == [v == "crowding" for v in variant] and "crowding" in variant
    s = o.scores(d.trajectories)
    by = {v: np.mean([x >= 0 for x, w in zip(s, variant, strict=True) if w == v]) for v in set(variant)}
    assert by["slow"] == 1.0 and by["fast"] == 1.0 and by["normal"] <= 0.05, by
    # robot_timing reports it beside the statistic and the model
    for name, t in tables.items():
        (tmp_path / "tables").mkdir(exist_ok=True)
        durations.save(t, tmp_path / "tables" / f"{name}.json")
    trajlog.write_dataset(tmp_path / "ll", d.trajectories, d.labels, d.meta)
    y = [int(r["label"]) for r in d.labels]
    result = tr.fit(d.trajectories, y, TINY, tr.TrainConfig(epochs=1, threads=1))
    tr.save_checkpoint(tmp_path / "m.pt", result, None, {"test_indices": list(result.split.test)})
    out = robot_timing(params, tmp_path / "ll", tmp_path / "m.pt", tmp_path / "tables")
    test = list(result.split.test)
    assert out["likelihood_ratio"] == pipeline.rounded(tr.metrics([y[i] for i in test], s[test], 0.0))
    assert all("likelihood_ratio_flagged" in r for r in out["by_variant"].values())


def test_robot_timing_rejects_more_than_one_anomalous_robot(tmp_path):
    import dataclasses

    from nwnlib import pipeline
    from nwnlib.experiments.beyond import robot_timing

    params = pipeline.load(scale="smoke")
    gen = dataclasses.replace(params.generator,
                              low_level=dataclasses.replace(params.generator.low_level, anomalous_robots=2))
    with pytest.raises(ValueError, match=r"generator.low_level.anomalous_robots: .* got 2"):
        robot_timing(dataclasses.replace(params, generator=gen), tmp_path / "ll", tmp_path / "m.pt",
                     tmp_path / "tables")


def test_cross_environment_rows_are_the_same_with_two_workers(tmp_path):
    """The office-floor fits go through ``parallel.fit_many``: two workers give the rows of one
    (but for the seconds), and every row's model is the one the mall's checkpoint was tested
    beside (the split of ``train.split``)."""
    import dataclasses

    from nwnlib import pipeline
    from nwnlib.experiments.beyond import cross_environment
    from nwnlib.experiments.config import ParallelParams

    params = pipeline.load(scale="smoke")
    cases = ["forbidden_zone", "mutual_exclusion"]
    params = dataclasses.replace(params, cases=dataclasses.replace(params.cases, names=cases),
                                 model=TINY)
    for case in cases:   # the mall's models the rows test on the office floor
        d = generate(case, 40, seed=3)
        result = tr.fit(d.trajectories, [int(r["label"]) for r in d.labels], TINY,
                        tr.TrainConfig(epochs=1, threads=1))
        tr.save_checkpoint(tmp_path / f"{case}.pt", result)
    rows = {}
    for workers in (1, 2):
        q = dataclasses.replace(params, parallel=ParallelParams(workers=workers))
        out = cross_environment(q, tmp_path, progress=False)
        rows[workers] = {c: {k: v for k, v in r.items() if k != "train_seconds_here"}
                         for c, r in out["cases"].items()}
    assert list(rows[1]) == cases and rows[2] == rows[1]
    d = generate("mutual_exclusion", params.beyond.cross_n, params.seed, "office_floor",
                 params.generator)
    y = [int(r["label"]) for r in d.labels]
    alone = tr.fit(d.trajectories, y, TINY, params.train,
                   data_split=tr.split(d.trajectories, y, params.train.seed,
                                       params.train.val_fraction, params.train.test_fraction))
    assert rows[1]["mutual_exclusion"]["trained_here"] == pipeline.rounded(
        tr.evaluate(alone, d.trajectories, y))


def test_cross_environment_fits_run_on_parallel_threads(tmp_path, monkeypatch):
    """The office-floor fits run side by side on ``parallel.threads`` threads each (not
    ``train.threads``), ``parallel.workers`` at a time."""
    import dataclasses

    from nwnlib import beyond as beyond_module
    from nwnlib import pipeline
    from nwnlib.experiments.beyond import cross_environment
    from nwnlib.experiments.config import ParallelParams

    params = pipeline.load(scale="smoke")
    params = dataclasses.replace(params, cases=dataclasses.replace(params.cases,
                                                                   names=["forbidden_zone"]),
                                 model=TINY, train=dataclasses.replace(params.train, threads=2),
                                 parallel=ParallelParams(workers=2, threads=1, backend="dask",
                                                         scheduler="tcp://127.0.0.1:1"))
    d = generate("forbidden_zone", 40, seed=3)
    tr.save_checkpoint(tmp_path / "forbidden_zone.pt",
                       tr.fit(d.trajectories, [int(r["label"]) for r in d.labels], TINY,
                              tr.TrainConfig(epochs=1, threads=1)))
    seen = []

    def capture(tasks, workers, progress, backend, scheduler):   # the backend passed on
        seen.append(([t.train for t in tasks], workers, backend, scheduler))
        raise KeyboardInterrupt

    monkeypatch.setattr(beyond_module, "fit_many", capture)
    with pytest.raises(KeyboardInterrupt):
        cross_environment(params, tmp_path, progress=False)
    (trains, workers, backend, scheduler), = seen
    assert (backend, scheduler) == ("dask", "tcp://127.0.0.1:1")
    assert workers == 2 and [t.threads for t in trains] == [1]
    assert dataclasses.replace(trains[0], threads=2) == params.train
