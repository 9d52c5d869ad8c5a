"""``benchmarks/bench_train.py`` (the detector's training and inference against the machine's
limit; paper §III-E, §IV-B): its FLOP formula against torch's own counter, its set-up against
the one ``train.fit`` trains on (``train.prepare``: the same batches, validation included),
``bench_pipeline.fit_shapes`` against the batches ``fit`` really trains on, and every section
run once at toy size."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import pytest
import torch
from torch.utils.flop_counter import FlopCounterMode

from nwnlib import train
from nwnlib.data.generate import generate
from nwnlib.detect.detector_params import ModelConfig, TrainConfig, ablated
from nwnlib.detect.encoding import Vocabulary, encode
from nwnlib.detect.model import Detector

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import bench_pipeline  # noqa: E402
import bench_train  # noqa: E402

pytestmark = pytest.mark.usefixtures("torch_state")   # conftest.py


@pytest.fixture(scope="module")
def runs():
    d = generate("simultaneity", 60, 0)   # lengths 5..253 tokens: micro-batches get cut
    return d.trajectories, [int(r["label"]) for r in d.labels]


def shapes_of(batches) -> list[tuple[int, int, int]]:
    """``bench_train.batch_shape`` of every micro-batch of ``[(indices, [(part, Batch)])]``."""
    return [bench_train.batch_shape(b) for _, parts in batches for _, b in parts]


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
def test_fit_shapes_are_the_batches_fit_encodes(runs, heads, monkeypatch):
    """Rebuilt without encoding, ``bench_pipeline.fit_shapes`` are the micro-batches ``train.fit``
    hands to ``train._optimise`` (order, sizes, padded length, real tokens), which are those of
    ``train.prepare``; with 128 heads the attention budget cuts some batches."""
    trajs, y = runs
    tc = TrainConfig(batch_size=8, epochs=1, threads=1)
    cfg = ModelConfig(d_model=128, heads=heads, layers=1, ff=32, head_hidden=8)
    seen = {}
    optimise = train._optimise

    def spy(model, opt, loss_fn, y_t, train_batches, val_batches, *args, **kwargs):
        seen["train"], seen["val"] = shapes_of(train_batches), [
            bench_train.batch_shape(b) for _, b in val_batches]
        return optimise(model, opt, loss_fn, y_t, train_batches, val_batches, *args, **kwargs)

    monkeypatch.setattr(train, "_optimise", spy)
    result = train.fit(trajs, y, cfg, tc)
    p = train.prepare(train.PAPER, trajs, y, cfg, tc)
    assert p.split == result.split
    assert seen["train"] == shapes_of(p.train_batches)
    assert seen["val"] == [bench_train.batch_shape(b) for _, b in p.val_batches]
    got_tr, got_va = bench_pipeline.fit_shapes(cfg, tc, p.lengths, p.split)
    assert (got_tr, got_va) == (seen["train"], seen["val"])
    assert (len(got_tr) > len(p.train_batches)) == (heads == 128)


def test_setup_is_what_fit_trains_on(runs):
    """``bench_train.Setup`` is ``train.prepare``'s set-up: the same weights, training and
    validation batches (fit's ``batch_size``, not 256), and its epoch is ``fit``'s first."""
    trajs, y = runs
    tc = TrainConfig(batch_size=8, epochs=1, threads=1)
    cfg = ModelConfig(d_model=32, heads=2, layers=1, ff=32, head_hidden=8)
    st = bench_train.Setup(trajs, y, tc, cfg)
    p = train.prepare(train.PAPER, trajs, y, cfg, tc)
    assert shapes_of(st.batches) == shapes_of(p.train_batches)
    assert [g for g, _ in st.val_batches] == [g for g, _ in p.val_batches]
    assert max(len(g) for g, _ in st.val_batches) <= tc.batch_size
    assert [g for g, _ in st.val_batches_of(tc.batch_size)] == [g for g, _ in p.val_batches]
    for a, b in zip(st.model.state_dict().values(), p.model.state_dict().values(), strict=True):
        assert torch.equal(a, b)
    st.epoch()
    fitted = train.fit(trajs, y, cfg, tc)   # one epoch: its model is that epoch's
    for a, b in zip(st.model.state_dict().values(), fitted.model.state_dict().values(), strict=True):
        assert torch.equal(a, b)
    assert st.validate() == pytest.approx(fitted.history[0]["val_loss"], abs=1e-6)


TOY = ["--n", "40", "--threads", "1", "--probe-threads", "0", "--peak-repeat", "1",
       "--epochs-timed", "1", "--train-cases", "forbidden_zone", "--predict-repeat", "1",
       "--bs1-steps", "3", "--top-ops", "3", "--heads-case", "forbidden_zone", "--max-epochs", "1",
       "--whatif-rounds", "1"]


def toy_globals(monkeypatch) -> None:
    """``main`` sets the module's ``N`` and ``MAX_EPOCHS`` from its flags: restore them after
    the test; no /proc scan of other processes."""
    monkeypatch.setattr(bench_train, "N", bench_train.N)
    monkeypatch.setattr(bench_train, "MAX_EPOCHS", bench_train.MAX_EPOCHS)
    monkeypatch.setattr(bench_train, "other_cpu_users", lambda seconds=1.0: [])


def test_every_section_runs_at_toy_size(capsys, monkeypatch):
    """Sections 1-9 (7 is ``--whatif``) once on 40 runs: each prints its header, table and
    resource line; the fits stop at ``--max-epochs``; section 7's validation rows are fit's
    batches and the 256 ones (it used to raise a TypeError)."""
    toy_globals(monkeypatch)
    bench_train.main([*TOY, "--sections", "1,2,3,4,5,6,8,9", "--whatif"])
    out = capsys.readouterr().out
    headers = [int(m) for m in re.findall(r"^## (\d+)\. ", out, re.M)]
    assert sorted(headers) == [1, 2, 3, 4, 5, 6, 7, 8, 9]
    assert out.count("[section: ") == 9
    assert "n=40" in out and "fit's batches of 64" in out
    assert "validation pass, length-bucketed batches of 256" in out
    fit_row = next(ln for ln in out.splitlines() if ln.startswith("| forbidden_zone |"))
    assert fit_row.split("|")[4].strip() == "1"       # section 3's epochs: --max-epochs
    team_row = [ln for ln in out.splitlines() if ln.startswith("| forbidden_zone |")][-1]
    cells = [c.strip() for c in team_row.split("|")[1:-1]]
    assert len(cells) == 11 and cells[2] == cells[6] == "1"   # section 8: both families' epochs
    assert bench_train.N == 40 and bench_train.MAX_EPOCHS == 1


def test_compile_section_runs_at_toy_size(capsys, monkeypatch):
    """Section 10 (``torch.compile``; not in the default sections): eager and compiled epochs."""
    pytest.importorskip("torch._inductor")
    toy_globals(monkeypatch)
    bench_train.main([*TOY, "--sections", "10"])
    out = capsys.readouterr().out
    rows = [ln.split("|")[1:-1] for ln in out.splitlines() if ln.startswith(("| eager |", "| compiled |"))]
    assert [r[0].strip() for r in rows] == ["eager", "compiled"]
    assert all(0 < float(r[3]) < 10 for r in rows)    # a training loss of each
