"""The team detector (issue "A learned detector that sees the team's state and the timing"):
state tokens carry waiting robots, timing residuals come from the training split's normal runs
only, checkpoints round-trip, scores do not depend on padding, a planted timing anomaly is
learned, the metrics are scikit-learn's, and bad input gives clear errors."""

from __future__ import annotations

import dataclasses
import json
import math
import random

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from nwnlib.cli import main
from nwnlib.data.generate import generate
from nwnlib.data.trajlog import Action, Duration, loads, write_dataset
from nwnlib.detect import detectors, families, team, train
from nwnlib.detect.detector_params import CONFIGS, TeamConfig, TrainConfig
from nwnlib.detect.state import StateVocabulary, encode_states, feature_width, state_features

LOG = ("r1(5):p9(y4),p6(y3)\nr2(6):p9(y4),p8(y8)\nr1(9):p6(y3),p3(y1)-r3(5):p9(y4),p6(y3)\n\n"
       "r3(5):p9(y4),p6(y3)\nr2(6):p9(y4),p8(y8)\n\n")


def test_a_robot_that_waits_keeps_its_place_in_every_token():
    runs = loads(LOG)
    v = StateVocabulary.fit(runs, [True, True])
    places, feats = state_features(runs[0], v)
    name = {i + 1: f"p{p}" for i, p in enumerate(v.place_ids)}
    rows = [[name[i] for i in row] for row in places.tolist()]     # robots r1, r2, r3
    assert rows == [["p6", "p9", "p9"], ["p6", "p8", "p9"], ["p3", "p8", "p6"]]
    moved = feats[:, :3].tolist()
    assert moved == [[1, 0, 0], [0, 1, 0], [1, 0, 1]]
    # the labels observed after step 0: r1 at p6 (y3), r2 and r3 still at p9 (y4)
    obs = feats[0, 4 * 3:4 * 3 + len(v.labels)]
    assert {y for y, x in zip(v.labels, obs, strict=True) if x} == {"y3", "y4"}
    occ = feats[0, 4 * 3 + 2 * len(v.labels):]
    assert occ[v.place_ids.index(9)] == pytest.approx(2 / 3) and occ.sum() == pytest.approx(1.0)


def test_timing_residuals_are_the_standardised_log_durations_of_normal_training_runs():
    runs = loads("r1(5):p9(y4),p6(y3)\n\nr1(6):p9(y4),p6(y3)\n\nr1(7):p9(y4),p6(y3)\n\n"
                 "r1(50):p9(y4),p6(y3)\n\n")
    v = StateVocabulary.fit(runs, [True, True, True, False])       # the slow run is spurious
    logs = np.log([5.0, 6.0, 7.0])
    mu, sd = v.moves[(9, 6)]
    assert mu == pytest.approx(logs.mean()) and sd == pytest.approx(logs.std())
    _, feats = state_features(runs[3], v)
    assert feats[0, 1] == pytest.approx((math.log(50) - mu) / sd)        # z of r1
    assert feats[0, 2] == pytest.approx((math.log(50) - mu) / sd)        # its running sum / sqrt(1)


def _durations(traj, factor):
    return tuple(tuple(Action(a.robot, Duration(f"{float(a.duration) * factor:.2f}"), a.p_start,
                              a.p_end, a.y_start, a.y_end) for a in step) for step in traj)


@pytest.fixture(scope="module")
def small():
    d = generate("forbidden_zone", 80, seed=1)
    return d.trajectories, [r["label"] for r in d.labels]


def test_validation_and_test_runs_do_not_move_the_fitted_statistics(small):
    trajs, y = small
    tc = TrainConfig(epochs=1, threads=1)
    cfg = TeamConfig(d_model=16, head_hidden=8, epochs=1)
    s = train.split(trajs, y, tc.seed, tc.val_fraction, tc.test_fraction)
    a = team.fit(trajs, y, cfg, tc, s)
    slowed = list(trajs)
    for i in (*s.val, *s.test):
        slowed[i] = _durations(trajs[i], 3.0)
    b = team.fit(slowed, y, cfg, tc, s)
    assert a.vocab.moves == b.vocab.moves
    want = StateVocabulary.fit([trajs[i] for i in s.train], [y[i] == 0 for i in s.train])
    assert a.vocab.moves == want.moves


def test_checkpoint_round_trip_keeps_weights_statistics_and_scores(small, tmp_path):
    trajs, y = small
    r = team.fit(trajs, y, TeamConfig(d_model=16, head_hidden=8, epochs=2), TrainConfig(threads=1))
    path = tmp_path / "team.pt"
    detectors.save(path, r, TrainConfig(), {"note": "x"})
    loaded = detectors.load(path)
    assert loaded.family == "team" and loaded.checkpoint["extra"] == {"note": "x"}
    assert loaded.vocab.moves == r.vocab.moves and loaded.vocab.robots == r.vocab.robots
    assert loaded.threshold == pytest.approx(r.threshold)
    np.testing.assert_allclose(loaded.predict(trajs), detectors.trained(r).predict(trajs), atol=1e-6)


def test_scores_do_not_depend_on_padding(small):
    trajs, y = small
    r = team.fit(trajs, y, TeamConfig(d_model=16, head_hidden=8, epochs=1), TrainConfig(threads=1))
    short = min(range(len(trajs)), key=lambda i: len(trajs[i]))
    long = max(range(len(trajs)), key=lambda i: len(trajs[i]))
    alone = team.predict(r.model, [trajs[short]], r.vocab)
    padded = team.predict(r.model, [trajs[short], trajs[long]], r.vocab, batch_size=2)
    assert len(trajs[long]) > len(trajs[short])
    assert alone[0] == pytest.approx(padded[0], abs=1e-6)


def test_a_planted_timing_anomaly_is_learned():
    """Normal runs, and the same runs with one robot 1.8 times slower: only timing differs."""
    d = generate("forbidden_zone", 400, seed=2)
    normal = [t for t, row in zip(d.trajectories, d.labels, strict=True) if row["label"] == 0]
    rng = random.Random(0)
    runs, y = [], []
    for t in normal:
        runs.append(t)
        y.append(0)
        r = rng.choice([1, 2, 3, 4])
        slow = tuple(tuple(a._replace(duration=Duration(f"{float(a.duration) * 1.8:.2f}"))
                           if a.robot == r else a for a in step) for step in t)
        runs.append(slow)
        y.append(1)
    res = team.fit(runs, y, TeamConfig(epochs=15), TrainConfig(threads=1))
    test = list(res.split.test)
    m = train.metrics([y[i] for i in test], team.predict(res.model, [runs[i] for i in test], res.vocab),
                      res.threshold)
    assert m["accuracy"] >= 0.95, m
    assert res.seconds < 120


def _auc_by_ranks(y, p):
    """The rank statistic (ties one half): the hand-written AUC the project used before."""
    pos, neg = p[y == 1], p[y == 0]
    wins = sum((a > b) + 0.5 * (a == b) for a in pos for b in neg)
    return wins / (len(pos) * len(neg))


@given(st.lists(st.tuples(st.sampled_from([0, 1]), st.sampled_from([0.1, 0.3, 0.5, 0.7, 0.9])),
                min_size=2, max_size=40))
def test_metrics_are_scikit_learns_and_equal_the_rank_statistic(pairs):
    y = np.array([a for a, _ in pairs])
    p = np.array([b for _, b in pairs])
    m = train.metrics(y, p, 0.5)
    pred = p >= 0.5
    tp, fp = int((pred & (y == 1)).sum()), int((pred & (y == 0)).sum())
    fn, tn = int((~pred & (y == 1)).sum()), int((~pred & (y == 0)).sum())
    assert (m["tp"], m["fp"], m["fn"], m["tn"]) == (tp, fp, fn, tn)
    f1 = 2 * tp / (2 * tp + fp + fn) if tp else 0.0
    assert m["f1"] == pytest.approx(f1)
    if len(set(y.tolist())) == 2:
        assert m["roc_auc"] == pytest.approx(_auc_by_ranks(y, p))
    else:
        assert math.isnan(m["roc_auc"])


def test_registry_names_every_configuration():
    # the paper's model, its five ablations of Table II (params.yaml ablation.configs) and the team
    # detector, written out: what each name trains, read through config_of
    assert sorted(detectors.NAMES) == ["increased_heads", "mean_pool", "onehot", "paper", "raw",
                                       "reduced_heads", "team"]
    paper = detectors.config_of("paper")
    assert (paper.encoding, paper.pool, paper.heads, paper.layers) == ("learned", "max", 4, 2)
    assert {n: dataclasses.asdict(detectors.config_of(n)).items() - dataclasses.asdict(paper).items()
            for n in ("onehot", "raw", "mean_pool", "reduced_heads", "increased_heads")} == {
        "onehot": {("encoding", "onehot")}, "raw": {("encoding", "raw")},
        "mean_pool": {("pool", "mean")}, "reduced_heads": {("heads", 1), ("layers", 1)},
        "increased_heads": {("heads", 128)}}
    assert isinstance(detectors.config_of("team"), TeamConfig)
    with pytest.raises(KeyError, match="unknown detector configuration 'gru'"):
        detectors.config_of("gru")


def test_bad_input_is_a_clear_error(small, tmp_path):
    trajs, y = small
    r = team.fit(trajs, y, TeamConfig(d_model=16, head_hidden=8, epochs=1), TrainConfig(threads=1))
    path = tmp_path / "team.pt"
    detectors.save(path, r)
    with pytest.raises(ValueError, match="a team detector checkpoint, not the paper detector's"):
        families.get("paper").load(path)
    paper = train.fit(trajs, y, dataclasses.replace(CONFIGS["paper"], d_model=16, heads=2, ff=16,
                                                    head_hidden=8, layers=1),
                      TrainConfig(epochs=1, threads=1))
    ppath = tmp_path / "paper.pt"
    train.save_checkpoint(ppath, paper)
    with pytest.raises(ValueError, match="not a team detector checkpoint .format 'nwnlib-detector-1'"):
        families.get("team").load(ppath)
    assert detectors.load(ppath).family == "paper"
    bad = loads("r1(5):p9(y4),p11(y11)\n\n")
    with pytest.raises(ValueError, match=r"trajectory 0, step 0: place p11 .* not a place of the detector"):
        team.predict(r.model, bad, r.vocab)
    stranger = loads("r7(5):p9(y4),p6(y3)\n\n")
    with pytest.raises(ValueError, match=r"robot r7 is not in the detector's team"):
        encode_states(stranger, r.vocab)
    assert feature_width(r.vocab) == 4 * 4 + 2 * len(r.vocab.labels) + r.vocab.n_places


def test_cli_trains_evaluates_and_explains_the_team_detector(small, tmp_path, capsys):
    trajs, y = small
    rows = [{"index": i, "label": v} for i, v in enumerate(y)]
    write_dataset(tmp_path / "data", trajs, rows, {"case": "forbidden_zone"})
    model = tmp_path / "team.pt"
    assert main(["train", "--data", str(tmp_path / "data"), "--config", "team", "--epochs", "2",
                 "--quiet", "--out", str(model)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["epochs"] <= 2 and set(out["test"]) >= {"f1", "roc_auc", "tp"}
    assert main(["evaluate", "--model", str(model), "--data", str(tmp_path / "data"),
                 "--split", "test"]) == 0
    assert json.loads(capsys.readouterr().out) == out["test"]
    log = tmp_path / "log.txt"
    log.write_text("r1(5):p9(y4),p6(y3)\nr2(6):p9(y4),p8(y8)\n\n")
    assert main(["detect", "--model", str(model), "--explain", str(log)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "index,score,label,step,robot" and len(lines) == 2
