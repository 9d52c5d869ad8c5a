"""The FLOP accounting of ``benchmarks/``: ``bench_pipeline.team_flops`` (the team detector's;
``bench_train``'s own tests are in tests/test_bench_train.py) against torch's own counter,
``bench_pipeline``'s rebuilt batches against the batches ``team.fit`` builds,
and ``bench_patience``'s replay of early stopping against real fits; and every benchmark script's
every numbered section and option once at toy size (:data:`TOYS`), with a check that a section or a
flag added without a toy run fails."""

from __future__ import annotations

import argparse
import contextlib
import gzip
import importlib
import io
import json
import re
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest
from torch.utils.flop_counter import FlopCounterMode

from nwnlib import team, train
from nwnlib.data.generate import generate
from nwnlib.detect.detector_params import ModelConfig, TeamConfig, TrainConfig
from nwnlib.detect.encoding import Vocabulary
from nwnlib.detect.model import token_width
from nwnlib.detect.state import StateVocabulary, encode_states

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import bench_patience  # noqa: E402
import bench_pipeline  # noqa: E402
import bench_train  # noqa: E402


@pytest.fixture(scope="module")
def runs():
    d = generate("simultaneity", 60, 0)   # lengths 5..253 tokens: micro-batches get cut
    return d.trajectories, [int(r["label"]) for r in d.labels]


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


def _check_families_table(out: str, tmp: Path) -> None:
    """``bench_families.py`` at its smallest grid point, budget 1 s, all three learners (ours,
    Scarlet, RPNI): one instance of each of the five families, a line per instance and learner
    (none an error), and every family's row of the table filled in for every learner: solved
    counts, medians where something was solved, the ratio, sizes and Bolt's reference figures."""
    import bench_families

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


def _check_families_floor(out: str, tmp: Path) -> None:
    """``--floor`` with one call per family: ours' seconds per call beside one ``nwn mine
    --traces`` subprocess on each family's 20-trace, length-16 instance, its own learn seconds
    read back from the CLI's JSON."""
    import bench_families

    rows = [[c.strip() for c in r.strip("|").split("|")] for r in out.splitlines()
            if r.startswith("| ") and "instance" not in r]
    assert [r[0].split("_")[0] for r in rows] == list(bench_families.FAMILIES)
    assert all("_n20_L16_" in r[0] and r[1] == "1" for r in rows)
    for r in rows:
        ours, wall, cli_learn, overhead = map(float, r[2:])
        assert 0 < ours and 0 <= cli_learn < wall and overhead > 0


def _check_user_missions(out: str, tmp: Path) -> None:
    """``bench_user_missions.py`` on the office floor at toy size (40 runs to learn from, 40
    held out, 100 fresh runs, budget 1 s): a line per mission (none an error), and every
    mission's row of the table filled in: the learned formula, its size, ``consistent``, the
    training errors, the held-out F1 and its counts (summing to the held-out runs), the
    learner's seconds, its choice, the language comparison and the fresh-run disagreements."""
    import bench_user_missions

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


# -- every benchmark's every section and flag, once at toy size --------------------------------
ROOT = Path(__file__).resolve().parents[1]
BENCHMARKS = ROOT / "benchmarks"
ELSEWHERE = {"bench_train"}   # its sections' toy runs are bench_train's own tests


def _table(out: str, after: str = "") -> tuple[list[str], list[list[str]]]:
    """The first Markdown table printed after the line starting ``after``: head and rows."""
    lines = out.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(after)) if after else 0
    rows = []
    for line in lines[start:]:
        if line.startswith("|"):
            rows.append([c.strip() for c in re.split(r"(?<!\\)\|", line.strip()[1:-1])])
        elif rows:
            break
    return rows[0], rows[2:]


def _check_ltl(out: str, tmp: Path) -> None:
    """The DFA table of the paper's twelve formulas (their state counts, docs/design.md §3), and the
    monitor's verdicts on the random traces: as many satisfied as ``ltl.holds`` says."""
    import bench_ltl

    from nwnlib import ltl

    head, rows = _table(out, "## 1. ")
    assert head == ["case", "kind", "formula", "states", "props"] and len(rows) == 12
    states = {(r[0], r[1]): int(r[3]) for r in rows}
    assert states[("forbidden_zone", "normal")] == 5 and states[("recurrency", "normal")] == 10
    traces = bench_ltl.random_traces(20, 5, 0.3, 1)
    shown = re.findall(r"^### .*: `(.*)` \(\d+ states.*\nsatisfied (\d+)/20,", out, re.M)
    assert [text for text, _ in shown] == [text for _, text in bench_ltl.MONITORED]
    for text, k in shown:
        assert int(k) == sum(ltl.holds(text, t) for t in traces)
    assert out.rstrip().endswith(("all goals met", "all goals NOT met"))


def _check_generate(out: str, tmp: Path) -> None:
    """Section 1's row per case (4 trajectories each) and its diagnostics per net, section 2's
    policy against the naive one per case, section 3's rows per team size: the naive
    enumeration run for N <= 8 and only estimated for N = 16."""
    head, rows = _table(out, "## 1. ")
    assert [r[0] for r in rows] == ["forbidden_zone", "simultaneity"] and head[:3] == [
        "case", "setup s", "full s"]
    assert "all 2 cases: 8 trajectories" in out
    _, diag = _table(out, "### policy diagnostics")
    assert [(r[0], r[1]) for r in diag] == [(c, n) for c in ("forbidden_zone", "simultaneity")
                                            for n in ("normal", "spurious")]
    assert all(sum(map(int, r[2].split("/"))) == 2 for r in diag)   # 2 runs of each net
    _, naive = _table(out, "## 2. ")
    assert [r[0] for r in naive] == ["forbidden_zone", "simultaneity"]
    assert all(float(r[3].rstrip("x")) > 0 for r in naive)
    _, scale = _table(out, "## 3. ")
    assert [r[0] for r in scale] == ["2", "4", "16"]
    _, enum = _table(out, "naive enumeration at the start state")
    assert [r[0] for r in enum] == ["2", "4", "16"]
    for r in enum:
        d, n = int(r[1]), int(r[0])
        assert int(r[2].replace(",", "")) == (1 + d) ** n - 1
        assert (r[4] == "not run") == (n > 8)
    assert re.search(r"N 2 -> 4: [\d.]+x \(default net\).*N 4 -> 16: [\d.]+x", out)


def _lowlevel_common(out: str) -> None:
    assert re.search(r"duration_table: .* 30 envs, .* failures: \d+", out)   # 30 moves x 1
    head, rows = _table(out, "## 4. ")
    assert len(rows) == 30 and head[:4] == ["move", "authors s", "measured mean ± std s", "n"]
    assert all(r[3] == "1" for r in rows)
    assert re.search(r"correlation measured means vs authors: Pearson -?[\d.]+, Spearman", out)


def _check_lowlevel_all(out: str, tmp: Path) -> None:
    """Every section: stepping at 1 and 2 envs, the table, the batch against the loop (the same
    arrival times), the comparison with the authors' durations, and the slow and fast profiles
    (slower and faster than nominal on average)."""
    _lowlevel_common(out)
    _, steps = _table(out, "## 1. ")
    assert steps
    assert re.search(r"batch vs single: 2 comparable, 0 differ", out)
    same = re.search(r"batch replica vs duration_table's samples \(30-env batch\): (\d+)/(\d+)", out)
    assert same and same[1] == same[2]
    _, prof = _table(out, "## 5. ")
    assert len(prof) == 30
    slow = re.search(r"mean slow/nominal ([\d.]+) .*mean fast/nominal ([\d.]+)", out)
    assert float(slow[1]) > 1 > float(slow[2])


def _check_lowlevel_skip(out: str, tmp: Path) -> None:
    """``--skip 1,3,5``: the table and the comparison only."""
    _lowlevel_common(out)
    assert "## 1. " not in out and "## 3. " not in out and "## 5. " not in out


def _check_mine(out: str, tmp: Path) -> None:
    """Two samples, three learners each, in the lines, the table and the JSON; ours' test F1
    is its formula's on the sample's test traces under the exact semantics."""
    import bench_mine

    from nwnlib import ltl

    rows = json.loads((tmp / "mine.json").read_text())
    assert [(r["sample"], r["learner"]) for r in rows] == [
        (s, lr) for s in ("forbidden_zone", "subset") for lr in ("ours", "scarlet", "rpni")]
    assert all(r["fit"] == 20 and r["test"] == 20 and r["limit_s"] == 1 for r in rows)
    _, table = _table(out, "| sample |")
    assert [r[0] for r in table] == ["forbidden_zone", "subset"]
    _, _, test, yt, truth = bench_mine.family_sample("subset", 20, 20, 3, 1)
    assert truth == "F a & F b & F c"
    ours = next(r for r in rows if (r["sample"], r["learner"]) == ("subset", "ours"))
    flagged = [not ltl.holds(ours["formula"], t) for t in test]
    tp = sum(f and v == 1 for f, v in zip(flagged, yt, strict=True))
    fp = sum(f and v == 0 for f, v in zip(flagged, yt, strict=True))
    fn = sum(not f and v == 1 for f, v in zip(flagged, yt, strict=True))
    assert ours["f1"] == pytest.approx(2 * tp / (2 * tp + fp + fn) if tp else 0.0, abs=1e-4)


def _check_parallel(out: str, tmp: Path) -> None:
    """One worker and two: two fits of one epoch each, the same models' bytes."""
    head, rows = _table(out, "## 2 fits of the paper detector, simultaneity, n=40")
    assert [r[0] for r in rows] == ["1", "2"] and head[-1] == "models sha256"
    assert [r[4] for r in rows] == ["2", "2"]
    assert rows[0][-1] == rows[1][-1] and re.fullmatch(r"[0-9a-f]{16}", rows[0][-1])


def _check_parallel_dask(out: str, tmp: Path) -> None:
    """``--backend dask`` (``--scheduler ""``: a LocalCluster of two): the rows of the loky run."""
    _check_parallel(out, tmp)
    assert "thread(s) per fit, workers on Dask LocalCluster" in out


def _check_patience(out: str, tmp: Path) -> None:
    """A row per committed fit (paper and team per case, the ablations with a history), the
    columns of patience 1 and 2; a fit whose curve does not give its committed epochs is an
    error naming it."""
    import bench_patience

    head, rows = _table(out)
    assert head == ["fit", "epochs (best)", "seconds", "patience 1", "patience 2"]
    cases = ["forbidden_zone", "sequentiality", "mutual_exclusion", "conditional_access",
             "simultaneity", "recurrency", "low_level"]
    names = [r[0] for r in rows]
    assert names[:14] == [f"train {f} {c}" for c in cases for f in ("paper", "team")]
    assert all(n.startswith("ablation ") for n in names[14:])
    for r in rows:
        epochs = int(r[1].split(" ")[0])
        for cell in r[3:]:
            assert cell == "-" or 1 <= int(cell.rstrip(" *")) <= epochs
    assert f"{len(rows)} fits," in out
    metrics = json.loads((ROOT / "figures" / "metrics" / "train_recurrency.json").read_text())
    assert next(r for r in rows if r[0] == "train paper recurrency")[1] == \
        f"{metrics['epochs']} ({metrics['best_epoch']})"
    figures = tmp / "figures"   # a committed epoch count the curve does not give
    (figures / "metrics").mkdir(parents=True)
    for f in (ROOT / "figures").glob("curves_*.csv"):
        (figures / f.name).write_bytes(f.read_bytes())
    for f in (ROOT / "figures" / "metrics").glob("*.json"):
        (figures / "metrics" / f.name).write_bytes(f.read_bytes())
    metrics["epochs"] += 1
    (figures / "metrics" / "train_recurrency.json").write_text(json.dumps(metrics))
    with pytest.raises(SystemExit, match="train paper recurrency: the replay of patience"):
        bench_patience.main(["--figures", str(figures)])


def _setup_pipeline(tmp: Path) -> None:
    import yaml

    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    params["cases"]["n"], params["beyond"]["cross_n"] = 40, 20
    (tmp / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    (tmp / "stage_seconds.json").write_text(json.dumps(
        {"full": {"train@forbidden_zone": 100, "team@low_level": 20, "model": 3}}))


def _check_pipeline(out: str, tmp: Path) -> None:
    """From a params file without build/ or the published files beside it: the datasets
    regenerated (and said so), the published stages' fits not counted, a row per fit of every
    other stage, the stages' sums with the walls of ``--stage-seconds``."""
    assert "datasets regenerated without the VMAS tables" in out
    for stage in ("published", "published_team"):
        assert f"{stage}: data/authors/ShoppingMall absent: its fits are not counted" in out
    _, fits = _table(out, "## every fit of the full pipeline")
    stages = [r[0].split(" ")[0] for r in fits]
    assert {s: stages.count(s) for s in dict.fromkeys(stages)} == {
        "train": 7, "ablation": 5, "layers": 1, "beyond": 8, "team": 7}
    assert all(int(r[2].replace(",", "")) > 0 and r[6] != "-" for r in fits)   # tokens, seconds
    head, sums = _table(out, "every stage of ")
    assert head[-2:] == ["stage wall min", "wall / floor"]
    assert [(r[0], r[1]) for r in sums] == [("train", "7"), ("ablation", "5"), ("layers", "1"),
                                            ("beyond", "8"), ("team", "7"), ("all", "28")]
    assert "stage_seconds.json, fits or none: 2.0 min; the graph's stages without fits: model" in out


def _setup_trajlog(tmp: Path) -> None:
    text = gzip.decompress((ROOT / "data/authors/ShoppingMall/Dataset1.txt.gz").read_bytes())
    blocks = text.decode().strip().split("\n\n")[:50]
    (tmp / "logs").mkdir()
    (tmp / "logs" / "Dataset1.txt.gz").write_bytes(gzip.compress(("\n\n".join(blocks) + "\n")
                                                                 .encode()))


def _check_trajlog(out: str, tmp: Path) -> None:
    """The gzipped log read (its text, as the vendored files are): its trajectories and actions
    counted as the text has them; a folder without logs is an error."""
    import bench_trajlog

    text = gzip.decompress((tmp / "logs" / "Dataset1.txt.gz").read_bytes()).decode()
    actions = sum(len(line.split("-")) for line in text.splitlines() if line.strip())
    assert f"files: 1, trajectories: 50, actions: {actions}\n" in out
    assert re.search(r"ratio: [\d.]+x", out)
    (tmp / "empty").mkdir()
    with pytest.raises(SystemExit, match="no Dataset"):
        bench_trajlog.main(["--data", str(tmp / "empty")])


def _check_replay(out: str, tmp: Path) -> None:
    """Dataset1 replayed: every segment accepted by its mission, and the spurious runs that
    satisfy the normal mission as many as NOTES.md reports; unknown or absent files are usage
    errors."""
    import replay_published

    segments = re.findall(r"^  (\w[\w ]*?) +(\d+)-(\d+) +\S+ +(\d+)/(\d+) ", out, re.M)
    assert segments and all(int(b) - int(a) == int(n) == int(k)
                            for _, a, b, k, n in segments)
    assert re.search(r"spurious segments satisfying the normal mission: 28/\d+ +\(NOTES.md: 28/700\)",
                     out)
    for argv, message in ((["--files", "Dataset5"], "no missions known for Dataset5"),
                          (["--data", str(tmp), "--files", "Dataset1"], "not found in")):
        err = io.StringIO()
        with pytest.raises(SystemExit) as e, contextlib.redirect_stderr(err):
            replay_published.main(argv)
        assert e.value.code == 2 and message in err.getvalue()


def _setup_ltlf(tmp: Path) -> None:
    import ltlf_families

    assert ltlf_families.main([str(tmp / "out"), "--only", "Subword", "--max-traces", "20",
                               "--gzip"]) == 0


def _check_ltlf(out: str, tmp: Path) -> None:
    """Two families' 20-trace instances written gzipped (the Subword ones over those written
    before, with ``--force``), readable, balanced, of their lengths."""
    from nwnlib.data.benchmark_traces import read_traces

    names = sorted(p.name for p in (tmp / "out").iterdir())
    assert names == sorted(f"{f}_n20_L{n}_{k}_s0.json.gz" for f, k in (
        ("Subword", "K4_k3"), ("Hamming", "K3_k1")) for n in (16, 32, 64))
    for name in names:
        t = read_traces(tmp / "out" / name)
        assert len(t.traces) == 20 and sum(t.labels) == 10
        assert {len(next(iter(tr.values())) if isinstance(tr, dict) else tr) for tr in t.traces} == {
            int(name.split("_L")[1].split("_")[0])}
    assert len([line for line in out.splitlines() if "traces" in line and "_n20_" in line]) == 6


def _check_reproduce(out: str, tmp: Path) -> None:
    rows = re.findall(r"^\| (\d+) \| ([\d.]+) \| ([\d.]+) \| (\d+) stages run \|$", out, re.M)
    assert [r[0] for r in rows] == ["1", "2"] and rows[0][2] == "1.00", out
    assert all(r[3] == "6" for r in rows)
    assert "j2 against j1: 6 outputs, 6 the same bytes, 0 differing in timings only, 0 otherwise" in out
    assert sorted(p.name for p in (tmp / "copies").iterdir()) == ["j1", "j2"]   # --keep kept them


def _check_watch(out: str, tmp: Path) -> None:
    """``bench_watch.py`` at toy size: the online and offline routes flag the same runs (and the
    monitor step without Watch too), batch and stepwise team alarms agree, every throughput
    figure parses and is positive, the split names a bottleneck, and every latency line (in
    process with and without the team detector, and through the command) has its quantiles."""
    assert out.count("agree: yes") == 3 and "agree: no" not in out
    rates = re.findall(r"^(?:online|offline) .*: [\d.]+ s, ([\d,]+) observations/s", out, re.M)
    assert len(rates) == 2 and all(int(r.replace(",", "")) > 0 for r in rates)
    assert len(re.findall(r"^  \+? ?.*: [\d.]+ s cumulative, ", out, re.M)) == 4
    assert re.search(r"^bottleneck: \w", out, re.M)
    team = re.findall(r"^(batch|stepwise) \(stepwise=(?:False|True).*: [\d.]+ s, ([\d,]+) steps/s",
                      out, re.M)
    assert [k for k, _ in team] == ["batch", "stepwise"]
    assert all(int(v.replace(",", "")) > 0 for _, v in team)
    assert re.search(r"^cuda: ", out, re.M)
    lat = re.findall(r"^latency (.*?): median ([\d.]+) ms, p90 ([\d.]+) ms, max ([\d.]+) ms "
                     r"over (\d+) alarms", out, re.M)
    names = [n for n, *_ in lat]
    assert "monitors (in process)" in names and any(n.startswith("nwn watch --follow") for n in names)
    for _, med, p90, mx, k in lat:
        assert 0 <= float(med) <= float(p90) <= float(mx) and int(k) >= 1
    goals = [line for line in out.splitlines() if line.startswith("goal ")]
    assert len(goals) == 3 and all(re.search(r": (?:\w+ )?(?:met|NOT met) \(", g) for g in goals)


@dataclass(frozen=True)
class Toy:
    """One toy-size run of a benchmark: ``main(argv)`` (``{tmp}`` the test's folder, ``{root}``
    the repository), the numbered sections (``## k.``) it prints, and what its output must show."""

    bench: str
    argv: tuple[str, ...]
    sections: tuple[str, ...]
    check: Callable[[str, Path], None]
    setup: Callable[[Path], None] | None = None


TOYS = [
    Toy("bench_families", ("--learners", "ours,scarlet,rpni", "--max-traces", "20",
                           "--max-length", "16", "--budget", "1"), (), _check_families_table),
    Toy("bench_families", ("--floor", "--floor-repeats", "1", "--budget", "0.5"), (),
        _check_families_floor),
    Toy("bench_user_missions", ("--train", "40", "--test", "40", "--fresh", "100", "--budget", "1",
                                "--seed", "0", "--only", ""), (), _check_user_missions),
    Toy("bench_ltl", ("--repeat", "1", "--traces", "20", "--length", "5", "--p", "0.3",
                      "--holds-sample", "5", "--seed", "1"), ("1", "2"), _check_ltl),
    Toy("bench_generate", ("--n", "4", "--seed", "1", "--gen-repeat", "1", "--repeat", "1",
                           "--diag-runs", "2", "--naive-runs", "1", "--policy-runs", "2",
                           "--scale-steps", "20", "--scale-sizes", "2,4,16", "--scale-capacity", "16",
                           "--cases", "forbidden_zone,simultaneity"), ("1", "2", "3"), _check_generate),
    Toy("bench_lowlevel", ("--envs", "1,2", "--steps", "5", "--repeat", "1", "--seed", "0",
                           "--loop-moves", "2", "--loop-repeats", "1", "--profile-repeats", "1",
                           "--repeats", "1", "--planner-iterations", "800"),
        ("1", "2", "3", "4", "5"), _check_lowlevel_all),
    Toy("bench_lowlevel", ("--skip", "1,3,5", "--repeats", "1", "--planner-iterations", "800"),
        ("2", "4"), _check_lowlevel_skip),
    Toy("bench_mine", ("--fit", "20", "--test", "20", "--limit", "1", "--props", "3", "--seed", "1",
                       "--only", "forbidden_zone,subset", "--json", "{tmp}/mine.json"), (), _check_mine),
    Toy("bench_parallel", ("--case", "simultaneity", "--n", "40", "--fits", "2", "--epochs", "1",
                           "--threads", "1"), (), _check_parallel),
    Toy("bench_parallel", ("--case", "simultaneity", "--n", "40", "--fits", "2", "--epochs", "1",
                           "--threads", "1", "--backend", "dask", "--scheduler", ""), (),
        _check_parallel_dask),
    Toy("bench_patience", ("--figures", "{root}/figures", "--max-patience", "2"), (), _check_patience),
    Toy("bench_pipeline", ("--threads", "1", "--peak-repeat", "1", "--params", "{tmp}/params.yaml",
                           "--metrics", "{root}/figures/metrics", "--stage-seconds",
                           "{tmp}/stage_seconds.json"), (), _check_pipeline, _setup_pipeline),
    Toy("bench_trajlog", ("--data", "{tmp}/logs", "--repeat", "1"), (), _check_trajlog, _setup_trajlog),
    Toy("replay_published", ("--data", "{root}/data/authors/ShoppingMall", "--files", "Dataset1"), (),
        _check_replay),
    Toy("ltlf_families", ("{tmp}/out", "--only", "Subword,Hamming", "--max-traces", "20", "--gzip",
                          "--force"), (), _check_ltlf, _setup_ltlf),
    Toy("bench_reproduce", ("--toy", "--jobs", "1,2", "--scale", "smoke", "--keep", "{tmp}/copies"),
        (), _check_reproduce),
    Toy("bench_watch", ("--n", "20", "--steps", "3000", "--team-steps", "300", "--repeat", "1",
                        "--latency-runs", "4", "--team-interval", "5", "--epochs", "1", "--threads",
                        "2", "--seed", "0"),
        ("1", "2", "3"), _check_watch),
]


def _sections(bench: str) -> list[str]:
    """The numbered sections its source prints (``## k. ...``)."""
    text = (BENCHMARKS / f"{bench}.py").read_text()
    return sorted(set(re.findall(r"""["'](?:\\n)?## (\d+)\. """, text)), key=int)


def _flags(bench: str, monkeypatch) -> set[str]:
    """The options of its command line, read from the parser ``main`` builds (stopped there)."""
    seen = {}

    class Parsed(Exception):
        pass

    def spy(self, args=None, namespace=None):
        seen["parser"] = self
        raise Parsed

    with monkeypatch.context() as m:
        m.setattr(argparse.ArgumentParser, "parse_args", spy)
        with pytest.raises(Parsed):
            importlib.import_module(bench).main([])
    return {o for a in seen["parser"]._actions for o in a.option_strings
            if o.startswith("--") and not isinstance(a, argparse._HelpAction)}


def test_every_benchmark_section_and_flag_has_a_toy_run(monkeypatch):
    """Every script of ``benchmarks/`` has toy runs in :data:`TOYS` that print each of its
    numbered sections and pass each of its options: a section or a flag added without one
    fails here."""
    benches = {p.stem for p in BENCHMARKS.glob("*.py") if not p.stem.startswith("_")}
    assert {t.bench for t in TOYS} == benches - ELSEWHERE, "a benchmark without a toy run"
    assert ELSEWHERE <= benches
    for bench in sorted(benches - ELSEWHERE):
        toys = [t for t in TOYS if t.bench == bench]
        assert sorted({s for t in toys for s in t.sections}, key=int) == _sections(bench), bench
        used = {a for t in toys for a in t.argv if a.startswith("--")}
        flags = _flags(bench, monkeypatch)
        assert flags - used == set(), f"{bench}: no toy run passes {sorted(flags - used)}"
        assert used <= flags
    assert _sections("bench_lowlevel") == ["1", "2", "3", "4", "5"]   # the scan reads the headers
    assert "--skip" in _flags("bench_lowlevel", monkeypatch)


@pytest.mark.parametrize("toy", TOYS, ids=[f"{t.bench}-{k}" for k, t in enumerate(TOYS)])
def test_every_benchmark_runs_at_toy_size(toy, tmp_path, capsys):
    """Each toy run: exit status 0, exactly its sections printed in order, and its output's
    figures (see each check)."""
    if toy.setup:
        toy.setup(tmp_path)
    capsys.readouterr()
    argv = [a.format(tmp=tmp_path, root=ROOT) for a in toy.argv]
    rc = importlib.import_module(toy.bench).main(argv)
    out = capsys.readouterr().out
    assert rc in (None, 0)
    printed = [k for k in re.findall(r"^## (\d+)\. ", out, re.M) if k in _sections(toy.bench)]
    assert printed == list(toy.sections)
    toy.check(out, tmp_path)


def test_bench_lowlevel_skips_only_what_nothing_reads():
    import bench_lowlevel

    with pytest.raises(SystemExit) as e:
        bench_lowlevel.main(["--skip", "2"])
    assert e.value.code == 2
