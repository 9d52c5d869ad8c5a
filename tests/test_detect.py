"""Tests of the detector (docs/design.md §6-§7): encoding, model, training, checkpoints, baselines,
the authors' label presets, and the ``nwn train/evaluate/detect/authors-dataset`` commands.

Everything runs on the CPU with tiny models (d_model 32, one layer) and small generated or
hand-made data, so the whole file stays well under a minute on two cores.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import random
import re
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch
from sklearn import metrics as skm

from nwnlib import authors, families, trajlog
from nwnlib import train as tr
from nwnlib.cli import main
from nwnlib.core.env import load as load_env
from nwnlib.data.cases import get as get_case
from nwnlib.data.generate import generate
from nwnlib.data.trajlog import Action, TrajlogError
from nwnlib.detect.baselines import BagOfTransitions, monitor_predict
from nwnlib.detect.encoding import (
    EMBED,
    TOKEN_LAYOUT,
    Vocabulary,
    duration_angle,
    encode,
    sinusoidal,
    token_layout,
    token_width,
)
from nwnlib.detect.model import CONFIGS, Detector, ModelConfig

TINY = ModelConfig(d_model=32, heads=2, layers=1, ff=64, head_hidden=16)
FAST = tr.TrainConfig(epochs=2, threads=1)
AUTHORS = Path(__file__).resolve().parent / "data" / "authors"
ENV = load_env("shopping_mall")


def act(robot, duration, p_start, p_end, y_start=None, y_end=None) -> Action:
    """An action whose places carry the label y<place> unless told otherwise."""
    return Action(robot, float(duration), p_start, p_end,
                  frozenset(y_start or {f"y{p_start}"}), frozenset(y_end or {f"y{p_end}"}))


def n_actions(t) -> int:
    return sum(len(s) for s in t)


def durations(t) -> list[float]:
    return [float(a.duration) for s in t for a in s]


@pytest.fixture(autouse=True)
def _torch_state():
    """``fit`` switches on deterministic algorithms and sets the thread count process-wide:
    give every test the state it found."""
    threads, det = torch.get_num_threads(), torch.are_deterministic_algorithms_enabled()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)
    torch.use_deterministic_algorithms(det)


@pytest.fixture
def one_thread(monkeypatch):
    """The CLI trains with TrainConfig's default of 2 threads; on a busy 2-core machine 2 intra-op
    threads are ~10x slower than 1, so pin the thread count (nothing else changes)."""
    orig = tr._deterministic
    monkeypatch.setattr(tr, "_deterministic", lambda seed, threads: orig(seed, 1))


@pytest.fixture(scope="module")
def fz():
    """60 generated forbidden-zone trajectories (30 normal, 30 spurious)."""
    d = generate("forbidden_zone", 60, seed=0)
    return d.trajectories, [r["label"] for r in d.labels]


@pytest.fixture(scope="module")
def trained(fz):
    torch.set_num_threads(1)
    t, y = fz
    return tr.fit(t, y, TINY, FAST)


def separable(n: int, seed: int) -> tuple[list, list[int]]:
    """Label 1 iff some robot moves into p8; label 0 trajectories never touch p8."""
    rng = random.Random(seed)
    places = [1, 2, 3, 4, 5, 6, 7]
    out, ys = [], []
    for i in range(n):
        label = i % 2
        steps = [tuple(act(rng.randint(1, 4), round(rng.uniform(3, 9), 2), rng.choice(places),
                           rng.choice(places)) for _ in range(rng.randint(1, 2)))
                 for _ in range(rng.randint(2, 6))]
        if label:
            steps.insert(rng.randrange(len(steps) + 1),
                         (act(rng.randint(1, 4), round(rng.uniform(3, 9), 2), rng.choice(places), 8),))
        out.append(tuple(steps))
        ys.append(label)
    return out, ys


# -- 1. encoding --------------------------------------------------------------------------------
def test_token_layout_is_the_papers_order_and_140_wide():
    spans = {k: (s.start, s.stop) for k, s in TOKEN_LAYOUT.items()}
    assert list(spans) == ["robot", "p_start", "p_end", "labels", "duration", "step"]
    assert spans == {"robot": (0, 32), "p_start": (32, 64), "p_end": (64, 96), "labels": (96, 106),
                     "duration": (106, 108), "step": (108, 140)}
    assert EMBED == 32 and token_width(10) == 140
    for k in (1, 3, 10, 17):
        lay = token_layout(k)
        assert token_width(k) == 3 * 32 + k + 2 + 32 == list(lay.values())[-1].stop
        assert lay["labels"].stop - lay["labels"].start == k
        starts = [s.start for s in lay.values()]
        stops = [s.stop for s in lay.values()]
        assert starts == [0] + stops[:-1]  # contiguous, no gaps or overlaps


def test_learned_tokens_follow_the_layout():
    t = trajlog.loads("r1(5):p9(y4),p6(y3)-r2(6):p9(y4),p8(y8)\nr1(9):p6(y3),p3(y1)\n\n"
                      "r3(2):p1(y5),p2(y6)\n\n")
    vocab = Vocabulary.fit(t)
    torch.manual_seed(0)
    model = Detector(TINY, vocab)
    b = encode(t, vocab)
    x = model.tokens(b).detach()
    lay = token_layout(vocab.n_labels)
    assert x.shape == (2, 3, token_width(vocab.n_labels))
    w_r, w_p = model.robot_emb.weight.detach(), model.place_emb.weight.detach()
    assert torch.equal(x[..., lay["robot"]], w_r[b.robot])
    assert torch.equal(x[..., lay["p_start"]], w_p[b.p_start])
    assert torch.equal(x[..., lay["p_end"]], w_p[b.p_end])   # one shared place table
    assert torch.equal(x[..., lay["labels"]], b.labels)
    assert torch.allclose(x[..., lay["duration"]], duration_angle(b.duration, vocab.t_max))
    assert torch.allclose(x[..., lay["step"]], sinusoidal(b.step))


def test_encode_log_order_step_index_and_label_transitions():
    text = ("r1(5):p9(y4),p6(y3)-r2(6):p9(y4),p8(y8)\n"
            "r1(9):p6(y3),p3(y1)\n"
            "r2(4):p8(y8,y1),p3(y1)-r1(3):p3(y1),p3(y1)\n\n"
            "r2(7):p3(y1),p6(y3)\n\n")
    t = trajlog.loads(text)
    vocab = Vocabulary.fit(t)
    assert vocab.robots == {1: 1, 2: 2}                          # index 0 is reserved
    assert vocab.places == {3: 1, 6: 2, 8: 3, 9: 4}
    assert vocab.labels == {"y1": 0, "y3": 1, "y4": 2, "y8": 3}
    assert vocab.t_max == 9.0
    b = encode(t, vocab)
    assert b.robot.tolist() == [[1, 2, 1, 2, 1], [2, 0, 0, 0, 0]]
    assert b.p_start.tolist() == [[4, 4, 2, 3, 1], [1, 0, 0, 0, 0]]
    assert b.p_end.tolist() == [[2, 3, 1, 1, 1], [2, 0, 0, 0, 0]]
    assert b.step.tolist()[0] == [0, 0, 1, 2, 2]                  # the line of the action
    assert b.duration.tolist()[0] == [5, 6, 9, 4, 3]
    assert b.mask.tolist() == [[True] * 5, [True] + [False] * 4]
    #            y1   y3   y4   y8
    assert b.labels[0].tolist() == [
        [0, 1, -1, 0],     # p9(y4) -> p6(y3)
        [0, 0, -1, 1],     # p9(y4) -> p8(y8)
        [1, -1, 0, 0],     # p6(y3) -> p3(y1)
        [0, 0, 0, -1],     # p8(y8,y1) -> p3(y1): y1 at both ends is 0
        [0, 0, 0, 0],      # p3(y1) -> p3(y1)
    ]
    assert b.labels[1].tolist() == [[-1, 1, 0, 0]] + [[0, 0, 0, 0]] * 4
    assert not vocab.unknown


def _reference_encode(trajectories, vocab):
    """A second, plain implementation of docs/design.md §6's fields: one action at a time."""
    width = max(n_actions(t) for t in trajectories)
    rows = {f: [] for f in ("robot", "p_start", "p_end", "labels", "duration", "step", "mask",
                            "robot_raw", "place_raw", "label_raw")}
    unknown = {"robot": 0, "place": 0, "label": 0}

    def number(labels):
        return float(re.sub(r"\D", "", min(labels)) or 0) if labels else 0.0

    for traj in trajectories:
        row = {f: [] for f in rows}
        for s, step in enumerate(traj):
            for a in step:
                ids = [vocab.robots.get(a.robot, 0), vocab.places.get(a.p_start, 0),
                       vocab.places.get(a.p_end, 0)]
                unknown["robot"] += ids[0] == 0
                unknown["place"] += (ids[1] == 0) + (ids[2] == 0)
                lab = [0.0] * vocab.n_labels
                for y in a.y_start | a.y_end:
                    if y in vocab.labels:
                        lab[vocab.labels[y]] = (y in a.y_end) - (y in a.y_start)
                unknown["label"] += sum(y not in vocab.labels for y in a.y_start)
                unknown["label"] += sum(y not in vocab.labels for y in a.y_end)
                for f, v in zip(rows, (*ids, lab, a.duration, s, True, a.robot,
                                       [a.p_start, a.p_end],
                                       [number(a.y_start), number(a.y_end)]), strict=True):
                    row[f].append(v)
        pad = width - len(row["robot"])
        for f, v in row.items():
            zero = [0.0] * len(v[0]) if isinstance(v[0], list) else 0
            rows[f].append(v + [zero] * pad)
    return rows, {k: v for k, v in unknown.items() if v}


@pytest.mark.parametrize("seed", range(4))
def test_encode_equals_a_plain_per_action_encoding(seed):
    """The array-wise ``encode`` against :func:`_reference_encode` on random runs whose robots,
    places and labels are partly unseen in training (unknown ids, label sets of 0-3 labels)."""
    rng = random.Random(seed)

    def labels():
        return frozenset(f"y{rng.randint(1, 40)}" for _ in range(rng.randint(0, 3)))

    def run():
        return tuple(tuple(Action(rng.randint(1, 12), round(rng.uniform(0, 20), 3),
                                  rng.randint(1, 40), rng.randint(1, 40), labels(), labels())
                           for _ in range(rng.randint(1, 3))) for _ in range(rng.randint(1, 9)))

    trajs = [run() for _ in range(30)]
    trajs.insert(rng.randrange(3, 30), ((Action(99, 1.0, 99, 98, frozenset({"y99"}), frozenset()),),))
    vocab = Vocabulary.fit(trajs[:3])        # few runs: many ids of the rest are unseen
    b = encode(trajs, vocab)
    want, unknown = _reference_encode(trajs, vocab)
    assert set(unknown) == {"robot", "place", "label"} and dict(vocab.unknown) == unknown
    for f, v in want.items():
        got = getattr(b, f)
        assert got.tolist() == torch.tensor(v, dtype=got.dtype).tolist(), f


def test_labels_in_natural_order():
    t = trajlog.loads("r1(5):p1(y10),p2(y2)-r2(1):p3(y1),p2(y2)\n\n")
    assert Vocabulary.fit(t).labels == {"y1": 0, "y2": 1, "y10": 2}


def test_duration_angle_by_hand():
    t_max = 10.0
    got = duration_angle(torch.tensor([0.0, t_max, 3.0]), t_max)
    theta_mid = 2 * math.pi * math.log(4.0) / math.log(11.0)
    want = [[0.0, 1.0], [math.sin(2 * math.pi), 1.0], [math.sin(theta_mid), math.cos(theta_mid)]]
    assert got.shape == (3, 2)
    assert np.allclose(got.numpy(), want, atol=1e-6)
    # by hand: theta = 2pi * 1.38629 / 2.39790 = 3.63246 rad, pi + 0.49087
    assert abs(got[2, 0].item() - (-0.47142)) < 1e-4 and abs(got[2, 1].item() - (-0.88190)) < 1e-4


def test_t_max_is_fitted_on_the_given_subset():
    t = trajlog.loads("r1(5):p9(y4),p6(y3)\n\nr1(40):p6(y3),p3(y1)\n\nr2(7.5):p9(y4),p8(y8)\n\n")
    assert Vocabulary.fit(t).t_max == 40.0
    assert Vocabulary.fit([t[0], t[2]]).t_max == 7.5
    assert Vocabulary.fit([t[0]]).t_max == 5.0


def test_unknown_ids_go_to_index_zero_and_are_counted():
    train_t = trajlog.loads("r1(5):p9(y4),p6(y3)\n\nr2(6):p9(y4),p8(y8)\n\n")
    vocab = Vocabulary.fit(train_t)
    test_t = trajlog.loads("r7(5):p9(y4),p42(y3)-r1(2):p43(y4),p44(y8)\n\n")
    b = encode(test_t, vocab)
    assert b.robot.tolist() == [[0, vocab.robots[1]]]
    assert b.p_start.tolist() == [[vocab.places[9], 0]]
    assert b.p_end.tolist() == [[0, 0]]
    assert dict(vocab.unknown) == {"robot": 1, "place": 3}
    real = set(vocab.robots.values()) | set(vocab.places.values())
    assert 0 not in real                                   # 0 never stands for a real id


def test_unseen_label_is_counted_and_contributes_nothing():
    vocab = Vocabulary.fit(trajlog.loads("r1(5):p9(y4),p6(y3)\n\n"))
    with_new = encode(trajlog.loads("r1(5):p9(y4,y99),p6(y3,y77)\n\n"), vocab)
    assert dict(vocab.unknown) == {"label": 2}
    plain = encode(trajlog.loads("r1(5):p9(y4),p6(y3)\n\n"), vocab)
    assert with_new.labels.shape == plain.labels.shape == (1, 1, 2)
    assert torch.equal(with_new.labels, plain.labels)


def test_predict_warns_once_on_unknown_ids_and_never_raises():
    t, y = separable(40, seed=3)
    vocab = Vocabulary.fit(t)
    torch.manual_seed(0)
    model = Detector(TINY, vocab)
    new = trajlog.loads("r9(5):p1(y1),p6(y6)\n\nr1(5):p77(y7),p6(y6,y55)\n\n")
    with pytest.warns(UserWarning, match="unseen in training") as record:
        p = tr.predict(model, list(new) + list(t[:5]), vocab, batch_size=1)   # 7 batches
    assert len(record) == 1
    msg = str(record[0].message)
    # the ids themselves, with how often: r9 once, p77 once (p1 and p6 were seen), y55 once
    assert "robots r9 (1 time)" in msg and "places p77 (1 time)" in msg
    assert re.search(r"labels (y\d+, )*y55(, y\d+)* \(\d+ times?\)", msg), msg
    assert p.shape == (7,) and np.all((p >= 0) & (p <= 1))
    assert not vocab.unknown                                   # reset after the warning
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tr.predict(model, t[:5], vocab)                        # clean input: no warning


def test_validation_unknowns_do_not_leak_into_later_warnings():
    """Encoding the validation split inside ``fit`` counts its unseen ids in ``vocab.unknown``;
    they must not make a later ``predict`` on clean trajectories warn."""
    t, y = separable(40, seed=5)
    odd = trajlog.loads("r9(5):p9(y4),p6(y3)\n\n")[0]   # robot 9 occurs nowhere else
    t, y = t + [odd], y + [1]
    s = tr.split(t[:40], y[:40], seed=0)
    s = tr.Split(s.train, s.val + (40,), s.test)
    result = tr.fit(t, y, TINY, dataclasses.replace(FAST, epochs=1), data_split=s)
    assert 9 not in result.vocab.robots
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tr.predict(result.model, [t[i] for i in s.train[:5]], result.vocab)


# -- 2. model -----------------------------------------------------------------------------------
@pytest.mark.parametrize("encoding", ["learned", "onehot", "raw"])
def test_shapes_through_the_detector(fz, encoding):
    t = fz[0][:5]
    vocab = Vocabulary.fit(fz[0])
    cfg = dataclasses.replace(TINY, encoding=encoding)
    model = Detector(cfg, vocab).eval()
    b = encode(t, vocab)
    B, L = len(t), max(n_actions(x) for x in t)
    assert b.robot.shape == b.p_start.shape == b.p_end.shape == b.step.shape == (B, L)
    assert b.duration.shape == b.mask.shape == b.robot_raw.shape == (B, L)
    assert b.labels.shape == (B, L, vocab.n_labels) and b.place_raw.shape == (B, L, 2)
    k, R, P = vocab.n_labels, len(vocab.robots) + 1, len(vocab.places) + 1
    width = {"learned": token_width(k), "onehot": R + 2 * P + k + 2 + EMBED, "raw": 7}[encoding]
    assert model.width == width
    if encoding == "learned":
        assert width == 140                     # the mall's 10 labels
    assert model.tokens(b).shape == (B, L, width)
    seen = {}
    hooks = [model.proj.register_forward_hook(lambda m, i, o: seen.__setitem__("proj", o.shape)),
             model.encoder.register_forward_hook(lambda m, i, o: seen.__setitem__("enc", o.shape)),
             model.head.register_forward_hook(
                 lambda m, i, o: seen.update(head_in=i[0].shape, head_out=o.shape))]
    logits = model(b)
    for h in hooks:
        h.remove()
    assert seen == {"proj": (B, L, 32), "enc": (B, L, 32), "head_in": (B, 32), "head_out": (B, 1)}
    assert logits.shape == (B,) and torch.isfinite(logits).all()


@pytest.mark.parametrize("encoding,pool", [("learned", "max"), ("learned", "mean"),
                                           ("onehot", "max"), ("raw", "mean")])
def test_padding_does_not_change_the_logit(fz, encoding, pool):
    t = fz[0]
    short = min(t, key=n_actions)
    longest = max(t, key=n_actions)
    assert n_actions(longest) > 5 * n_actions(short)
    vocab = Vocabulary.fit(t)
    torch.manual_seed(1)
    model = Detector(dataclasses.replace(TINY, encoding=encoding, pool=pool), vocab).eval()
    for grad in (False, True):
        with torch.set_grad_enabled(grad):
            alone = model(encode([short], vocab))
            padded = model(encode([longest, short, longest], vocab))
        assert torch.allclose(alone[0], padded[1], atol=1e-5)
        assert torch.allclose(padded[0], padded[2], atol=1e-5)


def test_max_and_mean_pooling_differ_and_pool_the_real_tokens(fz):
    t = fz[0][:6]
    vocab = Vocabulary.fit(fz[0])
    torch.manual_seed(2)
    mx = Detector(TINY, vocab).eval()
    mn = Detector(dataclasses.replace(TINY, pool="mean"), vocab).eval()
    mn.load_state_dict(mx.state_dict())                    # same weights, only the pooling differs
    b = encode(t, vocab)
    with torch.no_grad():
        a, c = mx(b), mn(b)
        assert not torch.allclose(a, c, atol=1e-3)
        h = mx.encoder(mx.proj(mx.tokens(b)), src_key_padding_mask=~b.mask)
        for i, x in enumerate(t):
            real = h[i, :n_actions(x)]
            assert torch.allclose(a[i], mx.head(real.amax(0)).squeeze(-1), atol=1e-5)
            assert torch.allclose(c[i], mx.head(real.mean(0)).squeeze(-1), atol=1e-5)


def test_gradients_reach_the_embeddings(fz):
    t, y = fz
    vocab = Vocabulary.fit(t)
    torch.manual_seed(0)
    model = Detector(TINY, vocab).train()
    b = encode(t[:8], vocab)
    loss = torch.nn.functional.binary_cross_entropy_with_logits(model(b), torch.tensor(y[:8]).float())
    loss.backward()
    for emb in (model.robot_emb, model.place_emb):
        g = emb.weight.grad
        assert g is not None and g.shape == emb.weight.shape
        assert g[1:].abs().sum() > 0                       # the rows of real ids
    used_places = set(b.p_start[b.mask].tolist()) | set(b.p_end[b.mask].tolist())
    for p in used_places:
        assert model.place_emb.weight.grad[p].abs().sum() > 0
    assert torch.count_nonzero(model.robot_emb.weight.grad[0]) == 0   # padding only: no gradient


@pytest.mark.parametrize("name", list(CONFIGS))
def test_every_named_config_builds_and_runs(fz, name):
    cfg = CONFIGS[name]
    vocab = Vocabulary.fit(fz[0])
    model = Detector(cfg, vocab).eval()
    assert model.encoder.layers[0].self_attn.num_heads == cfg.heads
    assert len(model.encoder.layers) == cfg.layers
    with torch.no_grad():
        out = model(encode(fz[0][:3], vocab))
    assert out.shape == (3,) and torch.isfinite(out).all()


def test_named_configs_are_the_papers_ablations():
    assert set(CONFIGS) == {"paper", "onehot", "raw", "mean_pool", "reduced_heads", "increased_heads"}
    p = CONFIGS["paper"]
    assert (p.encoding, p.d_model, p.heads, p.pool) == ("learned", 256, 4, "max")
    assert CONFIGS["onehot"].encoding == "onehot" and CONFIGS["raw"].encoding == "raw"
    assert CONFIGS["mean_pool"].pool == "mean"
    r = CONFIGS["reduced_heads"]
    assert r.heads < p.heads and r.layers <= p.layers
    inc = CONFIGS["increased_heads"]
    assert inc.heads > p.heads and inc.d_model // inc.heads == 2 and inc.d_model % inc.heads == 0
    for name, cfg in CONFIGS.items():   # each ablation changes only what it names
        assert cfg.d_model == p.d_model and cfg.ff == p.ff, name


def test_d_model_not_multiple_of_heads_raises():
    with pytest.raises(ValueError, match="multiple"):
        ModelConfig(d_model=30, heads=4)


# -- 3. training ------------------------------------------------------------------------------
def test_training_is_deterministic(fz):
    t, y = fz
    cfg = dataclasses.replace(FAST, epochs=3, seed=1)
    a, b = tr.fit(t, y, TINY, cfg), tr.fit(t, y, TINY, cfg)
    assert a.history == b.history and len(a.history) == 3
    assert a.threshold == b.threshold and a.split == b.split
    sa, sb = a.model.state_dict(), b.model.state_dict()
    assert sa.keys() == sb.keys()
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    c = tr.fit(t, y, TINY, dataclasses.replace(cfg, seed=2))
    assert not all(torch.equal(sa[k], c.model.state_dict()[k]) for k in sa)


def test_separable_task_is_learnt():
    t, y = separable(200, seed=0)
    r = tr.fit(t, y, TINY, tr.TrainConfig(epochs=15, lr=3e-3, batch_size=16, threads=1, patience=15))
    m = tr.evaluate(r, t, y)
    assert m["n"] == 20 and m["accuracy"] >= 0.95, m
    assert r.seconds < 30
    assert len(r.history) <= 15 and 1 <= r.best_epoch <= len(r.history)
    assert set(r.history[0]) == {"epoch", "train_loss", "val_loss", "val_accuracy", "val_f1"}


def test_split_is_stratified_seeded_and_disjoint():
    t, _ = separable(100, seed=1)
    y = [1] * 40 + [0] * 60
    s = tr.split(t, y, seed=0)
    parts = [s.train, s.val, s.test]
    assert sorted(i for p in parts for i in p) == list(range(100))
    assert (s.duplicates, s.conflicts) == (0, 0)
    for part, frac in zip(parts, (0.8, 0.1, 0.1), strict=True):
        for label, total in ((1, 40), (0, 60)):
            got = sum(1 for i in part if y[i] == label)
            assert abs(got - frac * total) <= 1, (part, label, got)
    assert tr.split(t, y, seed=0) == s
    assert tr.split(t, y, seed=1) != s
    s7 = tr.split(t, y, seed=7, val_fraction=0.2, test_fraction=0.3)
    assert (len(s7.val), len(s7.test)) == (20, 30)


def test_split_keeps_identical_trajectories_together():
    t, y = separable(60, seed=2)
    # five trajectories three times each, and one repeated with the other label (a conflict)
    extra = [t[i] for i in (0, 1, 2, 3, 4) for _ in range(2)] + [t[5]]
    ty = [y[i] for i in (0, 1, 2, 3, 4) for _ in range(2)] + [1 - y[5]]
    data, labels = t + extra, y + ty
    for seed in range(10):
        s = tr.split(data, labels, seed=seed)
        assert (s.duplicates, s.conflicts) == (11, 1)
        where = {}
        for name, part in (("train", s.train), ("val", s.val), ("test", s.test)):
            for i in part:
                h = tr.canonical_hash(data[i])
                assert where.setdefault(h, name) == name, f"seed {seed}: trajectory {i} in two splits"
        assert len(where) == 60


def test_canonical_hash_of_equal_trajectories_is_equal():
    """The same trajectory written ``5`` in one log and ``5.0`` (or built in memory) in another is
    one trajectory (the tuples compare equal); the split must not put the two in different
    splits."""
    a = trajlog.loads("r1(5):p9(y4),p6(y3)\n\n")[0]
    b = trajlog.loads("r1(5.0):p9(y4),p6(y3)\n\n")[0]
    c = ((act(1, 5.0, 9, 6, {"y4"}, {"y3"}),),)
    assert a == b == c
    assert tr.canonical_hash(a) == tr.canonical_hash(c)
    assert tr.canonical_hash(a) == tr.canonical_hash(b)


def test_threshold_and_weights_come_from_train_and_validation_only(monkeypatch):
    t, y = separable(80, seed=4)
    t[3] = ((act(3, 500.0, 1, 2),),)                      # an extreme duration ...
    t[5] = ((act(77, 4.0, 1, 2),),)                       # ... and a robot seen nowhere else
    base = tr.split(t, y, seed=0)
    test = tuple(sorted(set(base.test) | {3, 5}))
    s = tr.Split(tuple(i for i in base.train if i not in (3, 5)),
                 tuple(i for i in base.val if i not in (3, 5)), test)
    encoded = []
    real_encode = tr.encode
    monkeypatch.setattr(tr, "encode", lambda ts, v: encoded.extend(ts) or real_encode(ts, v))
    cfg = dataclasses.replace(FAST, epochs=3)
    a = tr.fit(t, y, TINY, cfg, data_split=s)
    assert not {tr.canonical_hash(t[i]) for i in s.test} & {tr.canonical_hash(x) for x in encoded}
    assert a.vocab.t_max == max(max(durations(t[i])) for i in s.train) < 500
    assert 77 not in a.vocab.robots
    flipped = [1 - v if i in s.test else v for i, v in enumerate(y)]
    b = tr.fit(t, flipped, TINY, cfg, data_split=s)
    assert a.threshold == b.threshold and a.history == b.history
    sa, sb = a.model.state_dict(), b.model.state_dict()
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    # the threshold is the best validation F1 of the chosen model
    p_val = tr.predict(a.model, [t[i] for i in s.val], a.vocab)
    y_val = [y[i] for i in s.val]
    best = max(tr.metrics(y_val, p_val, q)["f1"] for q in [*p_val, 0.5])
    assert tr.metrics(y_val, p_val, a.threshold)["f1"] == pytest.approx(best, abs=1e-9)


def test_metrics_by_hand():
    m = tr.metrics([1, 0, 1, 1, 0, 0], [0.9, 0.8, 0.4, 0.6, 0.1, 0.5], 0.5)
    assert (m["tp"], m["fp"], m["fn"], m["tn"], m["n"]) == (2, 2, 1, 1, 6)  # p >= threshold is 1
    assert m["accuracy"] == pytest.approx(3 / 6)
    assert m["precision"] == pytest.approx(2 / 4) and m["recall"] == pytest.approx(2 / 3)
    assert m["f1"] == pytest.approx(2 * 0.5 * (2 / 3) / (0.5 + 2 / 3))
    assert m["roc_auc"] == pytest.approx(6 / 9)  # 9 pos/neg pairs, 6 ordered right
    assert math.isnan(tr.metrics([1, 1], [0.2, 0.3], 0.5)["roc_auc"])
    assert tr.metrics([0, 0], [0.2, 0.3], 0.5)["f1"] == 0.0


@pytest.mark.parametrize("seed", range(5))
def test_metrics_match_sklearn(seed):
    rng = np.random.default_rng(seed)
    y = rng.integers(0, 2, 200)
    p = rng.random(200)
    if seed % 2:
        p = np.round(p, 1)                                  # many ties
    for threshold in (0.3, 0.5, 0.71):
        m = tr.metrics(y.tolist(), p.tolist(), threshold)
        pred = (p >= threshold).astype(int)
        tn, fp, fn, tp = skm.confusion_matrix(y, pred, labels=[0, 1]).ravel()
        assert (m["tp"], m["fp"], m["fn"], m["tn"]) == (tp, fp, fn, tn)
        assert m["accuracy"] == pytest.approx(skm.accuracy_score(y, pred))
        assert m["precision"] == pytest.approx(skm.precision_score(y, pred, zero_division=0))
        assert m["recall"] == pytest.approx(skm.recall_score(y, pred, zero_division=0))
        assert m["f1"] == pytest.approx(skm.f1_score(y, pred, zero_division=0))
        assert m["roc_auc"] == pytest.approx(skm.roc_auc_score(y, p))


def test_predict_keeps_the_input_order(trained, fz):
    t = fz[0][:12]
    p = tr.predict(trained.model, t, trained.vocab, batch_size=5)
    one = [tr.predict(trained.model, [x], trained.vocab)[0] for x in t]
    assert np.allclose(p, one, atol=1e-6)



@pytest.mark.parametrize("tokens", [1, 60, 2048])
def test_predict_under_any_token_budget_equals_each_run_alone(trained, fz, tokens):
    t = fz[0][:40]
    one = [tr.predict(trained.model, [x], trained.vocab)[0] for x in t]
    assert np.allclose(tr.predict(trained.model, t, trained.vocab, tokens=tokens), one, atol=1e-6)


@pytest.mark.parametrize("seed", range(5))
def test_inference_batches_cover_every_run_once_within_the_budgets(seed):
    rng = random.Random(seed)
    lengths = [rng.choice([1, 3, 10, 40, 200, 1000]) for _ in range(300)]
    heads, max_batch, tokens, budget = rng.choice([1, 4, 128]), rng.choice([1, 7, 256]), 512, 1 << 16
    parts = tr.inference_batches(lengths, heads, max_batch, tokens, budget)
    assert sorted(i for g in parts for i in g) == list(range(len(lengths)))
    flat = [i for g in parts for i in g]
    assert flat == sorted(range(len(lengths)), key=lambda i: (lengths[i], i))   # by length
    for g in parts:
        b, longest = len(g), max(lengths[i] for i in g)
        if b > 1:   # a run alone may exceed a budget; a batch never does
            assert b <= max_batch and b * longest <= tokens and b * heads * longest ** 2 <= budget
    for g, nxt in zip(parts, parts[1:], strict=False):   # greedy: the next run breaks a budget
        b, longest = len(g) + 1, lengths[nxt[0]]
        assert b > max_batch or b * longest > tokens or b * heads * longest ** 2 > budget


def test_inference_batches_bad_sizes():
    with pytest.raises(ValueError, match="max_batch and tokens must be >= 1, got 0, 5"):
        tr.inference_batches([3, 4], heads=4, max_batch=0, tokens=5)

# -- 4. checkpoints ---------------------------------------------------------------------------
def test_checkpoint_round_trip(tmp_path, trained, fz):
    path = tmp_path / "m.pt"
    tr.save_checkpoint(path, trained, FAST, {"note": "x"})
    assert [f.name for f in tmp_path.iterdir()] == ["m.pt"]          # no temporary left behind
    ck = torch.load(path, weights_only=True)
    assert ck["format"] == "nwnlib-detector-1"
    model, vocab, threshold, ck = families.get("paper").load(path)
    assert not model.training
    assert threshold == trained.threshold and ck["extra"] == {"note": "x"}
    assert model.config == trained.model.config and model.t_max == trained.model.t_max
    v = trained.vocab
    assert (vocab.robots, vocab.places, vocab.labels, vocab.t_max) == (v.robots, v.places, v.labels,
                                                                      v.t_max)
    assert np.array_equal(tr.predict(model, fz[0], vocab),
                          tr.predict(trained.model, fz[0], trained.vocab))


@pytest.mark.parametrize("edit", ["robot", "label"])
def test_checkpoint_weights_must_fit_the_vocabulary(tmp_path, trained, edit):
    path = tmp_path / "m.pt"
    tr.save_checkpoint(path, trained)
    ck = torch.load(path, weights_only=True)
    if edit == "robot":
        ck["vocab"]["robots"].append([99, len(ck["vocab"]["robots"]) + 1])
    else:
        ck["vocab"]["labels"].append(["y99", len(ck["vocab"]["labels"])])
    bad = tmp_path / "edited.pt"
    torch.save(ck, bad)
    with pytest.raises(ValueError, match="do not fit the checkpoint's vocabulary") as err:
        families.get("paper").load(bad)
    assert str(bad) in str(err.value)


def test_not_a_checkpoint(tmp_path):
    text = tmp_path / "notes.txt"
    text.write_text("hello\n")
    listed = tmp_path / "list.pt"
    torch.save([1, 2, 3], listed)
    other = tmp_path / "other.pt"
    torch.save({"format": "something-else"}, other)
    for path in (text, listed, other, tmp_path / "missing.pt"):
        with pytest.raises(ValueError, match="not a detector checkpoint") as err:
            families.get("paper").load(path)
        assert str(path) in str(err.value)


# -- 5. bad dataset input ---------------------------------------------------------------------
@pytest.fixture
def dataset_dir(tmp_path, fz):
    t, y = fz
    d = tmp_path / "data"
    trajlog.write_dataset(d, t, [{"index": i, "label": v} for i, v in enumerate(y)], {"case": "x"})
    return d


def test_labels_with_missing_indices(dataset_dir, capsys):
    lines = (dataset_dir / "labels.csv").read_text().splitlines()
    (dataset_dir / "labels.csv").write_text("\n".join(ln for k, ln in enumerate(lines) if k not in (4, 8))
                                            + "\n")
    with pytest.raises(TrajlogError, match=r"labels\.csv.*missing indices \[3, 7\]"):
        trajlog.read_dataset(dataset_dir)
    assert main(["train", "--data", str(dataset_dir), "--epochs", "1", "--quiet",
                 "--out", str(dataset_dir / "m.pt")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("nwn: error: ") and "labels.csv" in err
    assert not (dataset_dir / "m.pt").exists()


def test_log_with_trajectories_the_labels_do_not_cover(dataset_dir, capsys):
    log = dataset_dir / "trajectories.txt"
    log.write_text(log.read_text() + "r1(5):p9(y4),p6(y3)\n\n")
    with pytest.raises(TrajlogError, match=r"labels\.csv: 61 trajectories but 60 labels") as err:
        trajlog.read_dataset(dataset_dir)
    assert err.value.path.endswith("labels.csv")
    assert main(["train", "--data", str(dataset_dir), "--epochs", "1", "--quiet",
                 "--out", str(dataset_dir / "m.pt")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("nwn: error: ") and "labels.csv" in err and "60" in err


# -- 6. CLI end to end ------------------------------------------------------------------------
def _run(capsys, argv):
    rc = main([str(a) for a in argv])
    out = capsys.readouterr()
    return rc, out.out, out.err


TINY_YAML = "d_model: 32\nheads: 2\nlayers: 1\nff: 64\nhead_hidden: 16\n"
METRIC_KEYS = {"accuracy", "precision", "recall", "f1", "roc_auc", "n", "tp", "fp", "fn", "tn"}


def test_cli_train_evaluate_detect(tmp_path, capsys, one_thread):
    data = tmp_path / "D"
    rc, _, err = _run(capsys, ["generate", "--case", "forbidden_zone", "--n", 60, "--seed", 0,
                               "--quiet", "--out", data])
    assert rc == 0, err
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(TINY_YAML)
    model = tmp_path / "M.pt"
    rc, out, err = _run(capsys, ["train", "--data", data, "--config", cfg, "--epochs", 2, "--quiet",
                                 "--out", model])
    assert rc == 0, err
    report = json.loads(out)
    assert set(report["test"]) == METRIC_KEYS and report["test"]["n"] == 6
    assert report["split"] | {"duplicates": 0} == {"train": 48, "val": 6, "test": 6,
                                                   "duplicates": 0, "conflicts": 0}
    assert report["epochs"] == 2 and 0 < report["threshold"] < 1
    assert report["device"] == ("cuda" if torch.cuda.is_available() else "cpu")   # --device auto
    assert model.is_file()
    rows = list(csv.reader(io.StringIO((tmp_path / "M.pt.curves.csv").read_text())))
    assert rows[0] == ["epoch", "train_loss", "val_loss", "val_accuracy", "val_f1"]
    assert [r[0] for r in rows[1:]] == ["1", "2"]
    loaded, vocab, threshold, ck = families.get("paper").load(model)
    assert dataclasses.asdict(loaded.config) == dataclasses.asdict(TINY)
    assert ck["train_config"]["epochs"] == 2 and ck["train_config"]["device"] == "auto"

    rc, out, err = _run(capsys, ["evaluate", "--model", model, "--data", data])
    assert rc == 0, err
    every = json.loads(out)
    assert set(every) == METRIC_KEYS and every["n"] == 60
    assert every["tp"] + every["fp"] + every["fn"] + every["tn"] == 60
    rc, out, err = _run(capsys, ["evaluate", "--model", model, "--data", data, "--split", "test"])
    assert rc == 0, err
    assert json.loads(out) == pytest.approx(report["test"], nan_ok=True)

    other = tmp_path / "D2"
    assert _run(capsys, ["generate", "--case", "forbidden_zone", "--n", 10, "--seed", 1, "--quiet",
                         "--out", other])[0] == 0
    rc, _, err = _run(capsys, ["evaluate", "--model", model, "--data", other, "--split", "test"])
    assert rc == 2 and err.startswith("nwn: error: ") and "not the dataset" in err
    rc, out, _ = _run(capsys, ["evaluate", "--model", model, "--data", other])
    assert rc == 0 and json.loads(out)["n"] == 10

    rc, out, err = _run(capsys, ["detect", "--model", model, data / "trajectories.txt"])
    assert rc == 0, err
    lines = out.splitlines()
    assert lines[0] == "index,score,label" and len(lines) == 61
    rows = [ln.split(",") for ln in lines[1:]]
    assert [int(r[0]) for r in rows] == list(range(60))
    scores = np.array([float(r[1]) for r in rows])
    labels = [int(r[2]) for r in rows]
    assert np.all((scores >= 0) & (scores <= 1))
    expect = tr.predict(loaded, trajlog.read(data / "trajectories.txt"), vocab)
    assert np.allclose(scores, expect, atol=1e-6)               # printed with 6 decimals
    assert labels == [int(s >= threshold) for s in expect]
    assert sum(labels) == every["tp"] + every["fp"]


def test_cli_train_config_errors(tmp_path, capsys, fz):
    t, y = fz
    data = tmp_path / "D"
    trajlog.write_dataset(data, t[:20], [{"index": i, "label": v} for i, v in enumerate(y[:20])], {})
    bad = tmp_path / "bad.yaml"
    bad.write_text(TINY_YAML + "headz: 3\n")
    rc, _, err = _run(capsys, ["train", "--data", data, "--config", bad, "--epochs", 1, "--quiet",
                               "--out", tmp_path / "m.pt"])
    assert rc == 2 and err.startswith("nwn: error: ") and "headz" in err and str(bad) in err
    rc, _, err = _run(capsys, ["train", "--data", data, "--config", tmp_path / "nope.yaml",
                               "--epochs", 1, "--quiet", "--out", tmp_path / "m.pt"])
    assert rc == 2 and "nope.yaml" in err
    assert not (tmp_path / "m.pt").exists()


def test_cli_train_malformed_yaml_config_is_a_clean_error(tmp_path, capsys, fz):
    """Invalid YAML in --config is the user's input error: ``nwn: error:`` and exit 2, not a
    yaml.parser.ParserError traceback."""
    t, y = fz
    data = tmp_path / "D"
    trajlog.write_dataset(data, t[:20], [{"index": i, "label": v} for i, v in enumerate(y[:20])], {})
    mal = tmp_path / "mal.yaml"
    mal.write_text("d_model: [32\n")
    rc, _, err = _run(capsys, ["train", "--data", data, "--config", mal, "--epochs", 1, "--quiet",
                               "--out", tmp_path / "m.pt"])
    assert rc == 2 and err.startswith("nwn: error: ") and "mal.yaml" in err


def test_cli_train_help_states_the_real_epoch_default(capsys):
    """``--epochs`` falls back to TrainConfig.epochs (40, as in params.yaml) for the paper's
    configurations and to TeamConfig.epochs (60) for the team detector; the help says both."""
    from nwnlib.detect.detector_params import TeamConfig

    with pytest.raises(SystemExit):
        main(["train", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert (f"maximum epochs (the paper configurations {tr.TrainConfig().epochs}, team "
            f"{TeamConfig().epochs})") in out
    assert (tr.TrainConfig().epochs, TeamConfig().epochs) == (40, 60)


# -- 7. authors-dataset -----------------------------------------------------------------------
NAMES = [f"ShoppingMall/{kind}{k}{suffix}" for kind in ("Dataset", "Testset")
         for k in ("1", "2", "3", "4", "5", "6", "7_1", "7_2") for suffix in ("", "_noisy")]


def test_presets_cover_every_published_file():
    assert sorted(authors.PRESETS) == sorted(NAMES)
    for name in NAMES:
        segs = authors.preset(name)
        total = 2000 if "Dataset" in name else 300
        at = 0
        for a, b, label, seg_name in segs:
            assert a == at and b > a and label in (0, 1) and seg_name, (name, a, b)
            at = b
        assert at == total, name
        assert sum(b - a for a, b, label, _ in segs if label == 0) == total // 2, name
        assert segs[0][2] == 0 and segs[0][3] == "normal"
    with pytest.raises(KeyError, match="unknown preset"):
        authors.preset("ShoppingMall/Dataset8")


def test_authors_dataset_preset(tmp_path, capsys):
    src = AUTHORS / "Testset4_noisy.txt"
    out = tmp_path / "T4"
    rc, _, err = _run(capsys, ["authors-dataset", src, "--preset", "ShoppingMall/Testset4",
                               "--out", out])
    assert rc == 0, err
    d = trajlog.read_dataset(out)
    assert d.trajectories == trajlog.read(src) and len(d.y) == 300
    assert d.y == [0] * 150 + [1] * 150
    seg = d.labels["segment"].tolist()
    assert seg == ["normal"] * 150 + ["spurious A"] * 75 + ["spurious B"] * 75
    assert d.meta["source"] == "ShoppingMall/Testset4"
    # the semantics of the authors' nets, so that nwn mine on it reads them (not post)
    assert (d.meta["semantics"], d.meta["environment"]) == ("renew", "shopping_mall")
    from nwnlib.data.mine import mine_dataset
    from nwnlib.ltl.learn import LearnParams

    assert mine_dataset(out, params=LearnParams(budget=1)).semantics == "renew"


def test_authors_dataset_segments(tmp_path, capsys):
    src = AUTHORS / "Testset4_noisy.txt"
    out = tmp_path / "T4s"
    rc, _, err = _run(capsys, ["authors-dataset", src, "--segments", "0:100=0,100:300=1", "--out", out])
    assert rc == 0, err
    assert trajlog.read_dataset(out).y == [0] * 100 + [1] * 200


@pytest.mark.parametrize("segments,message", [
    ("0:100=2,100:300=1", "'0:100=2'"),
    ("5:3=0", "START must be below END"),
    ("0:100", "expected START:END=LABEL"),
    ("0:150=0,100:300=1", "trajectory 100 of .* is in two segments"),
    ("0:100=0,150:300=1", "50 trajectories of .* are in no segment \\(first: 100\\)"),
    ("0:100=0,100:301=1", "runs past the 300 trajectories"),
])
def test_authors_dataset_bad_segments(tmp_path, capsys, segments, message):
    out = tmp_path / "bad"
    rc, _, err = _run(capsys, ["authors-dataset", AUTHORS / "Testset4_noisy.txt", "--segments",
                               segments, "--out", out])
    assert rc == 2 and err.startswith("nwn: error: ")
    assert re.search(message, err), err
    assert not out.exists()


def test_authors_dataset_needs_exactly_one_of_preset_and_segments(tmp_path, capsys):
    src = AUTHORS / "Testset4_noisy.txt"
    for extra in ([], ["--preset", "ShoppingMall/Testset4", "--segments", "0:300=0"]):
        rc, _, err = _run(capsys, ["authors-dataset", src, "--out", tmp_path / "x", *extra])
        assert rc == 2 and err.startswith("nwn: error: ") and "exactly one" in err
    rc, _, err = _run(capsys, ["authors-dataset", src, "--preset", "Nope", "--out", tmp_path / "x"])
    assert rc == 2 and "unknown preset" in err
    assert not (tmp_path / "x").exists()


# -- 8. baselines -----------------------------------------------------------------------------
def _slower(t):
    return tuple(tuple(a._replace(duration=float(a.duration) * 2) for a in s) for s in t)


def test_bag_of_transitions_sees_slow_robots():
    base = generate("forbidden_zone", 80, seed=3).trajectories
    train_t, test_t = base[:60], base[60:]
    # each trajectory appears as itself (0) and with every duration doubled (1): everything but the
    # durations is the same in the two, so only the duration features can tell them apart
    model = BagOfTransitions(seed=0).fit(list(train_t) + [_slower(t) for t in train_t],
                                         [0] * 60 + [1] * 60)
    x = list(test_t) + [_slower(t) for t in test_t]
    y = [0] * 20 + [1] * 20
    p = model.predict_proba(x)
    assert skm.roc_auc_score(y, p) >= 0.99
    assert np.mean((p >= 0.5) == np.array(y)) >= 0.9
    f_fast, f_slow = model.features([test_t[0], _slower(test_t[0])])
    moves = [k for k in f_fast if k.startswith("t:")]
    assert moves and all(f_slow[k] == pytest.approx(2 * f_fast[k]) for k in moves)
    assert {k: v for k, v in f_fast.items() if k not in moves} == \
        {k: v for k, v in f_slow.items() if k not in moves}


def _start(meta):
    return {int(r[1:]): ENV.labels(p) for r, p in meta["team_start"].items()}


@pytest.mark.parametrize("case", ["forbidden_zone", "sequentiality"])
def test_exact_monitor_reproduces_the_labels(case):
    d = generate(case, 60, seed=1)
    assert d.meta["semantics"] == "post"
    y = np.array([r["label"] for r in d.labels])
    p = monitor_predict(d.trajectories, get_case(case).normal, _start(d.meta), "post")
    assert p.tolist() == y.astype(float).tolist()
    assert tr.metrics(y, p, 0.5)["accuracy"] == 1.0


def test_monitor_flags_a_forbidden_place_by_hand():
    t = trajlog.loads("r1(5):p9(y4),p8(y8)\nr1(7):p8(y8),p5(y7)\nr1(4):p5(y7),p1(y5)\n\n"
                      "r1(5):p9(y4),p8(y8)\nr1(7):p8(y8),p5(y7)\nr1(4):p5(y7),p1(y5)\n"
                      "r2(6):p9(y4),p10(y10)\n\n")
    start = {r: frozenset({"y4"}) for r in (1, 2)}
    assert monitor_predict(t, get_case("forbidden_zone").normal, start).tolist() == [0.0, 1.0]


def test_micro_batches_accumulate_the_gradient_of_the_whole_batch(fz):
    """fit cuts a batch whose attention exceeds the budget into micro-batches and accumulates
    their gradients, weighted by size: the update is the whole batch's."""
    t, y = fz
    v = Vocabulary.fit(t)
    torch.manual_seed(0)
    model = Detector(dataclasses.replace(TINY, dropout=0.0), v)
    lengths = [n_actions(x) for x in t]
    g = list(range(32))
    y_t = torch.tensor([float(x) for x in y])
    loss_fn = torch.nn.BCEWithLogitsLoss()
    loss_fn(model(encode([t[i] for i in g], v)), y_t[g]).backward()
    whole = [p.grad.clone() for p in model.parameters()]
    budget = TINY.heads * max(lengths) ** 2
    while len(parts := tr.micro_batches(g, lengths, TINY.heads, budget)) < 4:
        budget //= 2
    assert sorted(i for p in parts for i in p) == g
    model.zero_grad()
    for part in parts:
        (loss_fn(model(encode([t[i] for i in part], v)), y_t[part]) * (len(part) / len(g))).backward()
    for a, p in zip(whole, model.parameters(), strict=True):
        assert torch.allclose(a, p.grad, atol=1e-5)
