"""The FLOP accounting of ``benchmarks/``: ``bench_train.flops`` (the FLOP formula every floor
uses) and ``bench_pipeline.team_flops`` (the team detector's) against torch's own counter,
``bench_pipeline``'s rebuilt batches against the batches ``train.fit`` and ``team.fit`` build,
and ``bench_patience``'s replay of early stopping against real fits."""

from __future__ import annotations

import json
import random
import re
import sys
from pathlib import Path

import pytest
from torch.utils.flop_counter import FlopCounterMode

from nwnlib import team, train
from nwnlib.data.generate import generate
from nwnlib.detect.detector_params import ModelConfig, TeamConfig, TrainConfig, ablated
from nwnlib.detect.encoding import Vocabulary, encode
from nwnlib.detect.model import Detector, token_width
from nwnlib.detect.state import StateVocabulary, encode_states

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import bench_patience  # noqa: E402
import bench_pipeline  # noqa: E402
import bench_train  # noqa: E402


@pytest.fixture(scope="module")
def runs():
    d = generate("simultaneity", 60, 0)   # lengths 5..253 tokens: micro-batches get cut
    return d.trajectories, [int(r["label"]) for r in d.labels]


@pytest.mark.parametrize("config", ["paper", "onehot", "raw", "reduced_heads"])
def test_flop_formula_is_what_torch_counts(runs, config):
    """The padded count of the formula equals torch's FlopCounterMode on a training-mode forward
    (the path training takes), and its training count (3 x forward) forward + backward, less the
    projection's input gradient where the tokens need none (one-hot and raw: no embeddings)."""
    trajs, _ = runs
    cfg = ablated(ModelConfig(), config)
    vocab = Vocabulary.fit(trajs)
    model = Detector(cfg, vocab).train()
    b = encode(trajs[:8], vocab)
    shape = bench_train.batch_shape(b)
    with FlopCounterMode(display=False) as forward:
        model(b)
    with FlopCounterMode(display=False) as both:
        model(b).sum().backward()
    real, padded = bench_train.flops(cfg, model.width, [shape], training=False)
    assert forward.get_total_flops() == padded
    bsz, length, _ = shape
    no_input_grad = 0 if cfg.encoding == "learned" else 2 * bsz * length * model.width * cfg.d_model
    assert both.get_total_flops() == bench_train.flops(cfg, model.width, [shape], training=True)[1] \
        - no_input_grad
    assert real < padded            # the batch has padding: the real-token count is the lower floor


@pytest.mark.parametrize("heads", [4, 128])
def test_fit_shapes_are_the_batches_fit_encodes(runs, heads):
    """Rebuilt without encoding, the micro-batches are those ``train.fit`` encodes (order, sizes,
    padded length, real tokens); with 128 heads the attention budget cuts some."""
    trajs, y = runs
    tc = TrainConfig(batch_size=8)
    cfg = ModelConfig(heads=heads)
    s = train.split(trajs, y, tc.seed, tc.val_fraction, tc.test_fraction)
    lengths = [sum(len(st) for st in t) for t in trajs]
    vocab = Vocabulary.fit([trajs[i] for i in s.train])
    tr = train._encoded(trajs, train._batches(s.train, lengths, tc.batch_size, random.Random(tc.seed)),
                        vocab, lengths, heads)
    va = train._encoded(trajs, train._batches(s.val, lengths, tc.batch_size, random.Random(0)),
                        vocab, lengths, heads)
    got_tr, got_va = bench_pipeline.fit_shapes(cfg, tc, lengths, s)
    assert got_tr == [bench_train.batch_shape(b) for _, parts in tr for _, b in parts]
    assert got_va == [bench_train.batch_shape(b) for _, parts in va for _, b in parts]
    n_groups = len(train._batches(s.train, lengths, tc.batch_size, random.Random(tc.seed)))
    assert (len(got_tr) > n_groups) == (heads == 128)


def test_fit_cost_counts_epochs_and_the_final_validation(runs):
    trajs, y = runs
    tc, cfg = TrainConfig(batch_size=8), ModelConfig()
    s = train.split(trajs, y, tc.seed, tc.val_fraction, tc.test_fraction)
    lengths = [sum(len(st) for st in t) for t in trajs]
    one, three = (bench_pipeline.fit_cost(cfg, tc, trajs, lengths, s, e) for e in (1, 3))
    tr, va = bench_pipeline.fit_shapes(cfg, tc, lengths, s)
    w = token_width(cfg, Vocabulary.fit([trajs[i] for i in s.train]))
    f_tr = bench_train.flops(cfg, w, tr, training=True)[0]
    f_va = bench_train.flops(cfg, w, va, training=False)[0]
    assert one["flops"] == pytest.approx(f_tr + 2 * f_va)
    assert three["flops"] - one["flops"] == pytest.approx(2 * (f_tr + f_va))
    assert one["tokens"] == sum(lengths[i] for i in s.train)


@pytest.mark.parametrize(("layers", "seen"), [(1, True), (2, True), (1, False)])
def test_team_flop_formula_is_what_torch_counts(runs, layers, seen):
    """The team detector's padded count equals torch's FlopCounterMode on a training-mode
    forward, and its training count (3 x forward) forward + backward less the hidden-matmul
    input gradient of the zero initial state (``2 * B * 3d * d`` per layer: torch skips it).
    FlopCounterMode does see the GRU's matmuls: on the CPU the packed ``nn.GRU`` runs as one
    ``addmm`` per gate group (input and hidden) per step over the runs still going, so the count
    is of real steps only, as the formula's."""
    trajs, y = runs
    cfg = TeamConfig(d_model=16, layers=layers, place_dim=4, head_hidden=8, seen=seen)
    vocab = StateVocabulary.fit(trajs, [v == 0 for v in y])
    model = team.TeamDetector(cfg, vocab).train()
    assert bench_pipeline.team_width(cfg, vocab) == model.width
    b = encode_states(trajs[:8], vocab)
    shape = (len(b.lengths), int(b.mask.shape[1]), int(b.mask.sum()))
    with FlopCounterMode(display=False) as forward:
        model(b)
    with FlopCounterMode(display=False) as both:
        model(b).sum().backward()
    ops = {str(k) for k in forward.get_flop_counts()["Global"]}
    assert ops == {"aten.addmm"}    # the projection, the GRU's gates, the head: nothing else
    real, padded = bench_pipeline.team_flops(cfg, model.width, [shape], training=False)
    assert forward.get_total_flops() == padded
    bsz, _, _ = shape
    h0_grad = layers * 2 * bsz * 3 * cfg.d_model * cfg.d_model
    assert both.get_total_flops() == bench_pipeline.team_flops(
        cfg, model.width, [shape], training=True)[1] - h0_grad
    assert real < padded            # the batch has padding: the projection's real-step count is lower


def test_team_fit_shapes_are_the_batches_fit_builds(runs, monkeypatch):
    """Rebuilt without encoding, the team detector's batches are those ``team.fit`` hands to
    ``train._optimise`` (order, sizes, padded steps, real steps; one part per batch: no
    micro-batches), its model's token width is the one counted, and ``team_fit_cost`` counts the
    epochs and the final validation pass as ``fit_cost`` does."""
    trajs, y = runs
    tc = TrainConfig(batch_size=8, threads=1)
    cfg = TeamConfig(d_model=8, place_dim=2, head_hidden=4)
    seen = {}

    class Stop(Exception):
        pass

    def spy(model, opt, loss_fn, y_t, train_batches, val_batches, val_y, tc_, rng, bar=None):
        seen.update(model=model, train=train_batches, val=val_batches, tc=tc_)
        raise Stop

    monkeypatch.setattr(train, "_optimise", spy)
    with pytest.raises(Stop):
        team.fit(trajs, y, cfg, tc)
    s = train.split(trajs, y, tc.seed, tc.val_fraction, tc.test_fraction)
    got_tr, got_va = bench_pipeline.team_fit_shapes(tc, trajs, s)

    def shape(b):
        return len(b.lengths), int(b.mask.shape[1]), int(b.mask.sum())

    assert all(len(parts) == 1 for _, parts in seen["train"])
    assert got_tr == [shape(b) for _, parts in seen["train"] for _, b in parts]
    assert got_va == [shape(b) for _, b in seen["val"]]
    assert max(L for _, L, _ in got_tr) > min(L for _, L, _ in got_tr)   # buckets of many lengths
    assert (seen["tc"].epochs, seen["tc"].patience) == (cfg.epochs, cfg.patience)
    w = seen["model"].width
    f_tr = bench_pipeline.team_flops(cfg, w, got_tr, training=True)[0]
    f_va = bench_pipeline.team_flops(cfg, w, got_va, training=False)[0]
    one, three = (bench_pipeline.team_fit_cost(cfg, tc, trajs, y, s, e) for e in (1, 3))
    assert one["flops"] == pytest.approx(f_tr + 2 * f_va)
    assert three["flops"] - one["flops"] == pytest.approx(2 * (f_tr + f_va))
    assert one["tokens"] == sum(len(trajs[i]) for i in s.train) and one["scores"] == 0


def test_read_metrics_names_the_file_and_key(tmp_path):
    """Every metrics file is read before any work; a missing file, bad JSON or a missing key is an
    error naming the file (and the key)."""
    import json
    import shutil

    from nwnlib import pipeline

    root = Path(__file__).resolve().parents[1]
    params = pipeline.load(root / "params.yaml", "full")
    with pytest.raises(ValueError, match=r"none/train_forbidden_zone\.json: cannot read"):
        bench_pipeline.read_metrics(tmp_path / "none", params)
    metrics = tmp_path / "metrics"
    shutil.copytree(root / "figures" / "metrics", metrics)
    assert set(bench_pipeline.read_metrics(metrics, params)) >= {
        "train_low_level.json", "ablation_increased_heads.json", "ablation_layers_1.json",
        "published.json", "beyond.json", "train_team_low_level.json", "published_team.json"}
    (metrics / "ablation_raw.json").write_text("{not json")
    with pytest.raises(ValueError, match=r"ablation_raw\.json: cannot read the pipeline's metrics"):
        bench_pipeline.read_metrics(metrics, params)
    shutil.copy(root / "figures" / "metrics" / "ablation_raw.json", metrics / "ablation_raw.json")
    for name, key in (("beyond.json", "conditioned"), ("train_team_recurrency.json",
                                                       "train_seconds")):
        data = json.loads((metrics / name).read_text())   # the key removed: an error naming both
        del data[key]
        (metrics / name).write_text(json.dumps(data))
        with pytest.raises(ValueError, match=rf"{re.escape(name)}: no key '{key}'"):
            bench_pipeline.read_metrics(metrics, params)
        shutil.copy(root / "figures" / "metrics" / name, metrics / name)
    (metrics / "published_team.json").unlink()
    with pytest.raises(ValueError, match=r"published_team\.json: cannot read"):
        bench_pipeline.read_metrics(metrics, params)


def test_patience_replay_is_what_a_shorter_patience_fits(runs):
    """A fit with patience 1 and one with patience 2 stop and keep the epochs that the replay of
    a longer fit's validation losses says, with the same losses up to there (the model of an
    epoch does not depend on the patience)."""
    trajs, y = runs
    cfg = ModelConfig(d_model=16, heads=2, ff=16, layers=1, head_hidden=8)
    tc = TrainConfig(epochs=8, patience=8, threads=1, lr=3e-3)
    long = train.fit(trajs, y, cfg, tc)
    losses = [h["val_loss"] for h in long.history]
    assert bench_patience.replay(losses, 8, tc.min_delta, 8) == (len(long.history),
                                                                 long.best_epoch)
    for patience in (1, 2):
        short = train.fit(trajs, y, cfg, TrainConfig(epochs=8, patience=patience, threads=1,
                                                     lr=3e-3))
        assert bench_patience.replay(losses, patience, tc.min_delta, 8) == (
            len(short.history), short.best_epoch)
        assert len(short.history) < 8 and short.history == long.history[:len(short.history)]


def test_stage_walls_add_a_stage_familys_items_and_name_a_bad_file(tmp_path):
    """``--stage-seconds``: nwn reproduce's full-scale seconds, ``train@a`` and ``train@b`` under
    ``train``; the smoke scale's are not read; a file without them is an error naming it."""
    f = tmp_path / "stage_seconds.json"
    f.write_text(json.dumps({"full": {"train@a": 10.5, "train@b": 4.5, "beyond": 7},
                             "smoke": {"train@a": 1000}}))
    assert bench_pipeline.stage_walls(f) == {"train": 15.0, "beyond": 7.0}
    f.write_text(json.dumps({"smoke": {"train@a": 1}}))
    with pytest.raises(SystemExit, match="stage_seconds.json: cannot read nwn reproduce's full-scale"):
        bench_pipeline.stage_walls(f)


def test_bench_families_runs_every_family_at_toy_size(capsys):
    """``bench_families.py`` at its smallest grid point, budget 1 s, all three learners (ours,
    Scarlet, RPNI): one instance of each of the five families, a line per instance and learner
    (none an error), and every family's row of the table filled in for every learner: solved
    counts, medians where something was solved, the ratio, sizes and Bolt's reference figures."""
    import bench_families

    assert bench_families.main(["--max-traces", "20", "--max-length", "16", "--budget", "1"]) == 0
    out = capsys.readouterr().out
    families = ["Subword", "Subset", "OrderedSequence", "RandomBooleanCombinationsofFactors",
                "Hamming"]
    learners = ["ours", "Scarlet", "RPNI"]
    lines = [line for line in out.splitlines() if " solved " in line and ": solved " in line]
    assert [(line.split("_")[0], line.split(" ")[1][:-1]) for line in lines] == [
        (f, lr) for f in families for lr in learners]
    assert not [line for line in lines if "error:" in line]
    table = [line for line in out.splitlines() if line.startswith("| ")]
    head = [c.strip() for c in table[0].strip("|").split("|")]
    rows = [[c.strip() for c in r.strip("|").split("|")] for r in table[1:]]
    assert [r[0] for r in rows] == families
    assert all(len(r) == len(head) and all(r) for r in rows)
    for lr in learners:
        solved = head.index(f"solved {lr}")
        median = head.index(f"median s {lr} (solved)")
        for r in rows:
            assert r[1] == "1" and r[solved] in ("0", "1")
            assert (r[median] == "—") == (r[solved] == "0")
            if r[median] != "—":
                float(r[median])
    ratio = head.index("median ratio ours/Scarlet on instances both solved")
    for r in rows:
        both = r[head.index("solved ours")] == r[head.index("solved Scarlet")] == "1"
        assert (r[ratio] != "—") == both
    for lr in ("ours", "Scarlet"):
        assert all(" of " in r[head.index(f"size <= known {lr} (solved)")] for r in rows)
    states = head.index("RPNI median DFA states (solved)")
    bolt = next(i for i, h in enumerate(head) if h.startswith("Bolt (reference, from the issue"))
    for f, r in zip(families, rows, strict=True):
        n, solved, med = bench_families.BOLT[f]
        assert r[bolt] == f"{n} / {solved} / {med:.2f}"
        assert r[states] == "—" or int(r[states]) >= 1


def test_bench_families_floor_at_toy_size(capsys):
    """``--floor`` with one call per family: ours' seconds per call beside one ``nwn mine
    --traces`` subprocess on each family's 20-trace, length-16 instance, its own learn seconds
    read back from the CLI's JSON."""
    import bench_families

    assert bench_families.main(["--floor", "--floor-repeats", "1", "--budget", "0.5"]) == 0
    out = capsys.readouterr().out
    rows = [[c.strip() for c in r.strip("|").split("|")] for r in out.splitlines()
            if r.startswith("| ") and "instance" not in r]
    assert [r[0].split("_")[0] for r in rows] == list(bench_families.FAMILIES)
    assert all("_n20_L16_" in r[0] and r[1] == "1" for r in rows)
    for r in rows:
        ours, wall, cli_learn, overhead = map(float, r[2:])
        assert 0 < ours and 0 <= cli_learn < wall and overhead > 0


def test_bench_user_missions_runs_every_mission_at_toy_size(capsys):
    """``bench_user_missions.py`` on the office floor at toy size (40 runs to learn from, 40
    held out, 100 fresh runs, budget 1 s): a line per mission (none an error), and every
    mission's row of the table filled in: the learned formula, its size, ``consistent``, the
    training errors, the held-out F1 and its counts (summing to the held-out runs), the
    learner's seconds, its choice, the language comparison and the fresh-run disagreements."""
    import bench_user_missions

    assert bench_user_missions.main(["--train", "40", "--test", "40", "--fresh", "100",
                                     "--budget", "1"]) == 0
    out = capsys.readouterr().out
    names = list(bench_user_missions.MISSIONS)
    assert len(names) == 8
    lines = [line for line in out.splitlines() if line.split(" ")[0] in names]
    assert [line.split(" ")[0] for line in lines] == names
    assert not [line for line in lines if "error:" in line]
    table = [line for line in out.splitlines() if line.startswith("| ")]

    def cells(r):
        return [c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", r.strip()[1:-1])]

    head, rows = cells(table[0]), [cells(r) for r in table[1:]]
    assert [r[0] for r in rows] == names
    assert all(len(r) == len(head) and all(r) and "—" not in r for r in rows)
    seconds = next(i for i, h in enumerate(head) if h.startswith("learner s ("))
    for r in rows:
        assert r[head.index("learned formula")].startswith("`")
        assert int(r[head.index("size")]) >= 1
        assert r[head.index("consistent")] in ("True", "False")
        assert int(r[head.index("training errors")]) >= 0
        assert 0 <= float(r[head.index("held-out F1")]) <= 1
        assert sum(map(int, r[head.index("tp / fp / fn / tn")].split(" / "))) == 40
        assert float(r[seconds]) > 0
        assert r[head.index("choice")] in ("smallest", "specific", "general")
        assert r[head.index("same language")] in ("yes", "no", "unknown")
        assert r[head.index("fresh runs disagreeing")].endswith(" spurious accepted)")
    assert next(r for r in rows if r[0] == "alternatives")[2] == \
        "`F(y10 & F y1) | F(y8 & F y2)`"   # a formula's | escaped in the table, read back
