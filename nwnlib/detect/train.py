"""Training and evaluating the detector (paper §III-E, §IV-B; docs/design.md §7).

Splits are 80/10/10, stratified by label, seeded, and never put one trajectory in two splits:
identical trajectories (same canonical text) are grouped and the group goes to one split.
Training is Adam on BCE-with-logits over length-bucketed minibatches, deterministic
(``torch.use_deterministic_algorithms``) on the device of ``TrainConfig.device`` (the CPU, or
CUDA when torch sees one and the device is ``auto`` or ``cuda``; the fitted model is returned on
the CPU, where prediction, attribution and checkpoints run); early stopping watches the
validation loss and the decision threshold is the one that maximises the validation F1 — the
test split is touched only by :func:`evaluate`. A checkpoint holds the weights
(``state_dict``), the model and training configurations, the vocabulary and the threshold,
written atomically and read back with ``torch.load(..., weights_only=True)``.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import io
import json
import math
import os
import random
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from ..data import outputs, trajlog
from ..data.trajlog import Trajectory
from . import progress as progress_
from .detector_params import CONFIGS, DEVICES, ModelConfig, TrainConfig
from .encoding import Batch, Vocabulary, encode
from .model import Detector

__all__ = ["PAPER", "Prepared", "Recipe", "Split", "TrainConfig", "TrainResult", "action_lengths",
           "canonical_hash", "evaluate", "fit", "inference_batches",
           "load_weights", "metrics", "predict", "prepare", "read_checkpoint",
           "resolve_device", "run", "save_checkpoint", "split", "to_device"]


@dataclass(frozen=True)
class Split:
    """Indices of the train, validation and test trajectories."""

    train: tuple[int, ...]
    val: tuple[int, ...]
    test: tuple[int, ...]
    duplicates: int = 0          # trajectories identical to an earlier one (kept in its split)
    conflicts: int = 0           # identical trajectories with different labels


@dataclass
class TrainResult:
    model: Detector
    vocab: Vocabulary
    threshold: float
    split: Split
    history: list[dict[str, float]] = field(default_factory=list)
    best_epoch: int = 0
    seconds: float = 0.0


def dataset_hash(trajectories: Sequence[Trajectory]) -> str:
    """A hash of a whole log (to check that a checkpoint's test split refers to this data)."""
    return hashlib.sha256(trajlog.dumps(trajectories).encode()).hexdigest()


def canonical_hash(trajectory: Trajectory) -> str:
    """A hash of the trajectory's content: equal trajectories, equal hashes (``5`` and ``5.0``
    are the same duration; label sets are sorted)."""
    rows = [[[a.robot, float(a.duration), a.p_start, a.p_end, sorted(a.y_start), sorted(a.y_end)]
             for a in step] for step in trajectory]
    return hashlib.sha256(json.dumps(rows).encode()).hexdigest()


def split(trajectories: Sequence[Trajectory], y: Sequence[int], seed: int = 0,
          val_fraction: float = 0.1, test_fraction: float = 0.1) -> Split:
    """A stratified, seeded split that keeps identical trajectories together.

    >>> from nwnlib.data.trajlog import loads
    >>> t = loads("".join(f"r1({i}):p9(y4),p6(y3)\\n\\n" for i in range(1, 21)))
    >>> s = split(t, [0] * 10 + [1] * 10, seed=0); len(s.train), len(s.val), len(s.test)
    (16, 2, 2)
    """
    if len(trajectories) != len(y):
        raise ValueError(f"{len(trajectories)} trajectories but {len(y)} labels")
    groups: dict[str, list[int]] = {}
    for i, t in enumerate(trajectories):
        groups.setdefault(canonical_hash(t), []).append(i)
    conflicts = sum(1 for g in groups.values() if len({y[i] for i in g}) > 1)
    by_label: dict[int, list[list[int]]] = {}
    for g in groups.values():
        by_label.setdefault(int(y[g[0]]), []).append(g)
    rng = random.Random(seed)
    parts: tuple[list[int], list[int], list[int]] = ([], [], [])
    for label in sorted(by_label):
        gs = by_label[label]
        rng.shuffle(gs)
        total = sum(len(g) for g in gs)
        n_test, n_val = round(total * test_fraction), round(total * val_fraction)
        counts = [0, 0, 0]
        for g in gs:  # fill test, then validation, then train
            k = 2 if counts[2] < n_test else 1 if counts[1] < n_val else 0
            parts[k].extend(g)
            counts[k] += len(g)
    return Split(tuple(sorted(parts[0])), tuple(sorted(parts[1])), tuple(sorted(parts[2])),
                 len(trajectories) - len(groups), conflicts)


def _batches(indices: Sequence[int], lengths: Sequence[int], size: int, rng: random.Random
             ) -> list[list[int]]:
    """Length-bucketed batches: shuffle, sort chunks of 50 batches by length, cut."""
    idx = list(indices)
    rng.shuffle(idx)
    out = []
    for c in range(0, len(idx), 50 * size):
        chunk = sorted(idx[c:c + 50 * size], key=lambda i: lengths[i])
        out.extend(chunk[k:k + size] for k in range(0, len(chunk), size))
    rng.shuffle(out)
    return out


# Attention scores one micro-batch may hold per layer (B x heads x L^2 floats: 64 MB). A batch
# whose padded attention exceeds it is cut into micro-batches by length and its gradient
# accumulated (the same update): long runs and many heads (the increased_heads ablation: 128)
# would otherwise need gigabytes.
ATTENTION_BUDGET = 1 << 24


def micro_batches(group: Sequence[int], lengths: Sequence[int], heads: int,
                  budget: int = ATTENTION_BUDGET) -> list[list[int]]:
    """``group`` sorted by length and cut where ``B * heads * L_max^2`` would exceed ``budget``.

    >>> micro_batches([0, 1, 2], [10, 400, 20], heads=4, budget=4 * 400 ** 2)
    [[0, 2], [1]]
    """
    return _cut(group, lengths, lambda b, longest: b * heads * longest * longest <= budget)


def _cut(indices: Iterable[int], lengths: Sequence[int], fits: Callable[[int, int], bool]
         ) -> list[list[int]]:
    """``indices`` sorted by (length, index), cut greedily where ``fits(B, L_max)`` fails."""
    parts: list[list[int]] = []
    cur: list[int] = []
    for i in sorted(indices, key=lambda j: (lengths[j], j)):
        if cur and not fits(len(cur) + 1, max(lengths[i], 1)):
            parts.append(cur)
            cur = []
        cur.append(i)
    if cur:
        parts.append(cur)
    return parts


# Padded tokens one inference batch may hold: about the rows of a training batch (64 runs x
# 40 tokens), where the token-wise matmuls run near the machine's peak. Fixed batches of 256
# sorted by length put the long tail into one wide batch (208 x 184 tokens on forbidden_zone,
# over half of the time); a token budget keeps every batch near this size (benchmarks/bench_train.py).
INFERENCE_TOKENS = 2048


def inference_batches(lengths: Sequence[int], heads: int, max_batch: int = 256,
                      tokens: int = INFERENCE_TOKENS, budget: int = ATTENTION_BUDGET
                      ) -> list[list[int]]:
    """All indices of ``lengths`` sorted by (length, index), cut where a batch would exceed
    ``max_batch`` runs, ``B * L_max <= tokens`` padded tokens or ``B * heads * L_max^2 <= budget``
    attention scores (a run longer than ``tokens`` gets a batch of its own).

    >>> inference_batches([10, 400, 20, 20, 5], heads=4, max_batch=3, tokens=40)
    [[4, 0], [2, 3], [1]]
    """
    if max_batch < 1 or tokens < 1:
        raise ValueError(f"inference_batches: max_batch and tokens must be >= 1, "
                         f"got {max_batch!r}, {tokens!r}")
    return _cut(range(len(lengths)), lengths, lambda b, longest: (
        b <= max_batch and b * longest <= tokens and b * heads * longest * longest <= budget))


def _encoded(trajectories, groups, vocab, lengths, heads
             ) -> list[tuple[list[int], list[tuple[list[int], Batch]]]]:
    """Each batch with its micro-batches encoded: ``(indices, [(part indices, Batch), ...])``."""
    return [(g, [(part, encode([trajectories[i] for i in part], vocab))
                 for part in micro_batches(g, lengths, heads)]) for g in groups]


def _deterministic(seed: int, threads: int) -> None:
    torch.manual_seed(seed)
    torch.use_deterministic_algorithms(True)
    # deterministic mode fills every fresh allocation by default; the kernels are deterministic
    # without it (8-12 % of an epoch)
    torch.utils.deterministic.fill_uninitialized_memory = False
    torch.set_num_threads(threads)


# -- the recipe: one fit for every detector family (§III-E, §IV-B) ------------------------------
@dataclass(frozen=True)
class Recipe:
    """What a detector family plugs into the shared fit (:func:`prepare`, :func:`run`).

    ``vocabulary(trajectories, y, train_indices)`` is fitted on the training split;
    ``model(config, vocab)`` builds the network (the first draw of the seeded torch generator);
    ``lengths(trajectories)`` are the run sizes the batches are bucketed by; ``encode(
    trajectories, groups, vocab, lengths, model)`` gives ``[(indices, [(part, batch), ...])]``
    per group (micro-batches, see :func:`micro_batches`); ``train_config(config, tc)`` is the
    family's own optimisation settings (the team detector's epochs, patience and lr).

    >>> PAPER.lengths([((1, 2), (3,))])       # the paper's: actions per run
    [3]
    """

    vocabulary: Callable[[Sequence[Trajectory], Sequence[int], Sequence[int]], Any]
    model: Callable[[Any, Any], nn.Module]
    lengths: Callable[[Sequence[Trajectory]], list[int]]
    encode: Callable[..., list]
    train_config: Callable[[Any, TrainConfig], TrainConfig] = lambda config, tc: tc


@dataclass(kw_only=True)
class Prepared:
    """Everything a fit builds before its epochs (:func:`prepare`), in the order it builds it;
    :func:`run` trains on it. ``rng`` has drawn the training batches and goes on to the epochs'
    order; ``val_batches`` are micro-batches ``(indices, batch)`` with labels ``val_y``."""

    recipe: Recipe
    trajectories: Sequence[Trajectory]
    y: Sequence[int]
    config: Any
    tc: TrainConfig              # with the family's settings (Recipe.train_config)
    split: Split
    vocab: Any
    model: nn.Module
    opt: torch.optim.Optimizer
    loss_fn: nn.Module
    y_t: torch.Tensor            # (N,) float labels of all runs
    lengths: list[int]
    rng: random.Random
    train_batches: list          # [(indices, [(part, batch), ...])]
    val_batches: list            # [(part, batch)]
    val_y: np.ndarray            # (n_val,) labels in val_batches' order
    progress: bool | str = False
    started: float = 0.0         # time.perf_counter() at the set-up's start
    seconds_model: float = 0.0   # set-up before the batches (vocabulary, model, optimiser)
    seconds_encode: float = 0.0  # drawing and encoding the batches

    def batches(self, indices: Sequence[int], size: int, rng: random.Random) -> list:
        """``indices`` in length-bucketed batches of ``size`` drawn by ``rng``, encoded as
        :attr:`train_batches` are (for other batchings of the same fit, e.g. benchmarks)."""
        return self.recipe.encode(self.trajectories, _batches(indices, self.lengths, size, rng),
                                  self.vocab, self.lengths, self.model)


def prepare(recipe: Recipe, trajectories: Sequence[Trajectory], y: Sequence[int], config: Any,
            tc: TrainConfig | None = None, data_split: Split | None = None,
            progress: bool | str = False) -> Prepared:
    """A fit's set-up: the split (:func:`split` unless given), the deterministic torch state,
    the vocabulary of the training split, the model, Adam, BCE-with-logits, and the seeded
    length-bucketed training and validation batches, encoded once.

    >>> from nwnlib.data.trajlog import loads
    >>> t = loads("".join(f"r1({i}):p9(y4),p6(y3)\\n\\n" for i in range(1, 21)))
    >>> tiny = ModelConfig(d_model=8, heads=1, layers=1, ff=8, head_hidden=4)
    >>> tc = TrainConfig(epochs=1, threads=torch.get_num_threads(), batch_size=4)
    >>> p = prepare(PAPER, t, [0, 1] * 10, tiny, tc)
    >>> len(p.split.train), [len(g) for g, _ in p.train_batches], len(p.val_y)
    (16, [4, 4, 4, 4], 2)
    >>> torch.use_deterministic_algorithms(False)   # prepare switched it on, process-wide
    """
    tc = recipe.train_config(config, tc or TrainConfig())
    s = data_split or split(trajectories, y, tc.seed, tc.val_fraction, tc.test_fraction)
    if not s.train or not s.val:
        raise ValueError(f"need training and validation trajectories, got {len(s.train)} and "
                         f"{len(s.val)}")
    t0 = time.perf_counter()
    _deterministic(tc.seed, tc.threads)
    vocab = recipe.vocabulary(trajectories, y, s.train)
    model = recipe.model(config, vocab)
    opt = torch.optim.Adam(model.parameters(), lr=tc.lr, weight_decay=tc.weight_decay)
    loss_fn = nn.BCEWithLogitsLoss()
    y_t = torch.tensor([float(v) for v in y])                                    # (N,)
    lengths = recipe.lengths(trajectories)
    t1 = time.perf_counter()
    rng = random.Random(tc.seed)
    train_batches = recipe.encode(trajectories, _batches(s.train, lengths, tc.batch_size, rng),
                                  vocab, lengths, model)
    val_batches = [mb for _, parts in recipe.encode(  # length-bucketed too: one batch of all
        trajectories, _batches(s.val, lengths, tc.batch_size, random.Random(0)), vocab, lengths,
        model) for mb in parts]                      # would pad to the longest
    vocab.unknown.clear()  # validation ids unseen in training are expected; do not report them later
    val_y = np.array([y[i] for g, _ in val_batches for i in g])                  # (n_val,)
    return Prepared(recipe=recipe, trajectories=trajectories, y=y, config=config, tc=tc,
                    split=s, vocab=vocab, model=model, opt=opt, loss_fn=loss_fn, y_t=y_t,
                    lengths=lengths, rng=rng, train_batches=train_batches,
                    val_batches=val_batches, val_y=val_y, progress=progress, started=t0,
                    seconds_model=t1 - t0, seconds_encode=time.perf_counter() - t1)


def run(p: Prepared) -> TrainResult:
    """Train the fit set up by :func:`prepare` (:func:`_optimise`: early stopping on the
    validation loss) and fit its threshold on the validation split; the test split is left
    untouched.

    >>> from nwnlib.data.trajlog import loads
    >>> t = loads("".join(f"r1({i}):p9(y4),p6(y{3 + i % 2})\\n\\n" for i in range(1, 21)))
    >>> tiny = ModelConfig(d_model=8, heads=1, layers=1, ff=8, head_hidden=4)
    >>> tc = TrainConfig(epochs=2, threads=torch.get_num_threads())
    >>> r = run(prepare(PAPER, t, [i % 2 for i in range(20)], tiny, tc))
    >>> len(r.history), 0 < r.threshold < 1
    (2, True)
    >>> torch.use_deterministic_algorithms(False)   # prepare switched it on, process-wide
    """
    history, best_epoch, val_p = _optimise(p.model, p.opt, p.loss_fn, p.y_t, p.train_batches,
                                           p.val_batches, p.val_y, p.tc, p.rng,
                                           progress_.epochs(p.tc.epochs, p.progress))
    threshold = best_threshold(p.val_y, val_p)
    return TrainResult(p.model, p.vocab, threshold, p.split, history, best_epoch,
                       time.perf_counter() - p.started)


def action_lengths(trajectories: Sequence[Trajectory]) -> list[int]:
    """Actions (tokens of the paper's encoding) per run.

    >>> from nwnlib.data.trajlog import loads
    >>> action_lengths(loads("r1(5):p9(y4),p6(y3)-r2(6):p9(y4),p8(y8)\\n\\n"))
    [2]
    """
    return [sum(len(st) for st in t) for t in trajectories]


def _paper_vocabulary(trajectories, y, indices) -> Vocabulary:
    return Vocabulary.fit([trajectories[i] for i in indices])


def _paper_encode(trajectories, groups, vocab, lengths, model):
    return _encoded(trajectories, groups, vocab, lengths, model.config.heads)


#: the paper's detector (and its ablations) in the shared fit.
PAPER = Recipe(_paper_vocabulary, Detector, action_lengths, _paper_encode)


def fit(trajectories: Sequence[Trajectory], y: Sequence[int], config: ModelConfig | str = "paper",
        train: TrainConfig | None = None, data_split: Split | None = None,
        progress: bool | str = False) -> TrainResult:
    """Train a detector (see the module docstring): :func:`run` of :func:`prepare` with the
    paper's :data:`PAPER` recipe; the test split is left untouched. ``progress``: ``False``,
    ``True`` or the fit's label (:func:`nwnlib.detect.progress.epochs`)."""
    cfg = CONFIGS[config] if isinstance(config, str) else config
    return run(prepare(PAPER, trajectories, y, cfg, train, data_split, progress))


def resolve_device(name: str) -> torch.device:
    """The torch device of ``TrainConfig.device``: ``auto`` is CUDA when torch sees a CUDA device,
    else the CPU; ``cuda`` without one is an error.

    >>> resolve_device("cpu")
    device(type='cpu')
    >>> resolve_device("auto").type == ("cuda" if torch.cuda.is_available() else "cpu")
    True
    """
    if name == "cpu" or (name == "auto" and not torch.cuda.is_available()):
        return torch.device("cpu")
    if name in ("auto", "cuda"):
        if not torch.cuda.is_available():
            raise ValueError(f"train.device is cuda, but torch {torch.__version__} sees no CUDA "
                             "device (use auto or cpu)")
        # deterministic cuBLAS needs a fixed workspace, set before its first call
        os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")
        return torch.device("cuda")
    raise ValueError(f"train.device must be one of {', '.join(DEVICES)}, got {name!r}")


CPU_FIELDS = frozenset({"lengths"})   # pack_padded_sequence reads its lengths on the CPU


def to_device(obj: Any, device: torch.device) -> Any:
    """``obj`` (a tensor, a batch dataclass of tensors, or tuples/lists of them) on ``device``;
    a field named in :data:`CPU_FIELDS` stays where it is.

    >>> b = to_device((torch.zeros(2), [torch.ones(1)]), torch.device("meta"))
    >>> b[0].device.type, b[1][0].device.type
    ('meta', 'meta')
    """
    if isinstance(obj, torch.Tensor):
        return obj.to(device)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return dataclasses.replace(obj, **{
            f.name: to_device(getattr(obj, f.name), device) for f in dataclasses.fields(obj)
            if f.name not in CPU_FIELDS})
    if isinstance(obj, (tuple, list)):
        return type(obj)(to_device(x, device) for x in obj)
    return obj


def _optimise(model: nn.Module, opt: torch.optim.Optimizer, loss_fn: nn.Module, y_t: torch.Tensor,
              train_batches: list, val_batches: list, val_y: np.ndarray, tc: TrainConfig,
              rng: random.Random, bar=None) -> tuple[list[dict[str, float]], int, np.ndarray]:
    """The epochs of :func:`fit` (and ``conditioned.fit``): train on ``train_batches`` (from
    :func:`_encoded`), watch the loss on ``val_batches`` (micro-batches, labels ``val_y`` in their
    order), stop after ``tc.patience`` epochs without an improvement of ``tc.min_delta``, and
    leave ``model`` at its best epoch, on the CPU. Training runs on ``tc.device``
    (:func:`resolve_device`). Returns the history, the best epoch and the validation
    probabilities of the best model."""
    bar = bar or progress_.NoProgress()
    device = resolve_device(tc.device)
    if device.type != "cpu":   # the parameters move in place: ``opt`` keeps them
        model.to(device)
        y_t = y_t.to(device)
        train_batches = [(g, [(part, to_device(b, device)) for part, b in parts])
                         for g, parts in train_batches]
        val_batches = [(g, to_device(b, device)) for g, b in val_batches]
    n_train = sum(len(g) for g, _ in train_batches)
    best, best_loss, since, history, best_epoch = None, math.inf, 0, [], 0
    for epoch in range(tc.epochs):
        total = _epoch(model, opt, loss_fn, y_t, train_batches, rng)
        val_loss, val_p = _evaluate_batches(model, val_batches, y_t, loss_fn)
        m = metrics(val_y, val_p, 0.5)
        history.append({"epoch": epoch + 1, "train_loss": total / n_train, "val_loss": val_loss,
                        "val_accuracy": m["accuracy"], "val_f1": m["f1"]})
        bar.set_postfix(loss=f"{total / n_train:.3f}", val_loss=f"{val_loss:.3f}",
                        val_f1=f"{m['f1']:.3f}")
        bar.update(1)
        if best is None or val_loss < best_loss - tc.min_delta:
            best_loss, since, best_epoch = val_loss, 0, epoch + 1
            best = {k: v.detach().clone() for k, v in model.state_dict().items()}
        else:
            since += 1
            if since >= tc.patience:
                break
    bar.close()
    model.load_state_dict(best)
    val_p = _evaluate_batches(model, val_batches, y_t, loss_fn)[1]
    model.cpu()
    return history, best_epoch, val_p


def _epoch(model, opt, loss_fn, y_t, batches, rng: random.Random) -> float:
    """One training pass over ``batches`` (from :func:`_encoded`) in a shuffled order; returns
    the summed loss (times batch sizes)."""
    model.train()
    order = list(range(len(batches)))
    rng.shuffle(order)
    total = 0.0
    for k in order:
        g, parts = batches[k]
        opt.zero_grad()
        for part, b in parts:  # gradient accumulation over the micro-batches of one batch
            loss = loss_fn(model(b), y_t[part]) * (len(part) / len(g))
            loss.backward()
            total += float(loss.detach()) * len(g)
        opt.step()
    return total


def _evaluate_batches(model, batches, y_t, loss_fn) -> tuple[float, np.ndarray]:
    model.eval()
    total, n, probs = 0.0, 0, []
    with torch.no_grad():
        for g, b in batches:
            logit = model(b)
            total += float(loss_fn(logit, y_t[g])) * len(g)
            n += len(g)
            probs.append(torch.sigmoid(logit).cpu().numpy())
    return total / n, np.concatenate(probs)


def best_threshold(y: np.ndarray, p: np.ndarray) -> float:
    """The threshold in (0, 1) maximising F1 on ``y``/``p`` (validation); ties: nearest 0.5."""
    cands = np.unique(np.concatenate([p, [0.5]]))
    best, best_key = 0.5, (-1.0, 0.0)
    for t in cands:
        f = metrics(y, p, float(t))["f1"]
        key = (f, -abs(float(t) - 0.5))
        if key > best_key:
            best, best_key = float(t), key
    return best


def predict(model: Detector, trajectories: Sequence[Trajectory], vocab: Vocabulary,
            batch_size: int = 256, tokens: int = INFERENCE_TOKENS) -> np.ndarray:
    """Probability of *spurious* for each trajectory, in order (batches of
    :func:`inference_batches`: sorted by length, at most ``batch_size`` runs and ``tokens``
    padded tokens each)."""
    model.eval()
    lengths = [sum(len(s) for s in t) for t in trajectories]
    out = np.zeros(len(trajectories))
    with torch.inference_mode():
        for g in inference_batches(lengths, model.config.heads, batch_size, tokens):
            out[g] = torch.sigmoid(model(encode([trajectories[i] for i in g], vocab))).numpy()
    vocab.warn_unknown()
    return out


def metrics(y: Sequence[int], p: Sequence[float], threshold: float) -> dict[str, float]:
    """Accuracy, precision, recall, F1, ROC AUC and the confusion counts (label 1 = spurious),
    by scikit-learn (``sklearn.metrics``; precision/recall/F1 0 where undefined, ROC AUC NaN
    with one class only). Scores may be infinite (a log-likelihood ratio of an impossible
    move): ROC AUC depends on their order only, so it is computed on their ranks.

    >>> m = metrics([0, 0, 1, 1], [0.1, 0.6, 0.4, 0.9], 0.5)
    >>> m["f1"], m["roc_auc"], (m["tp"], m["fp"], m["fn"], m["tn"])
    (0.5, 0.75, (1, 1, 1, 1))
    >>> metrics([0, 0, 1, 1], [-float("inf"), 0.6, 0.4, float("inf")], 0.5)["roc_auc"]
    0.75
    """
    from scipy.stats import rankdata
    from sklearn.metrics import confusion_matrix, precision_recall_fscore_support, roc_auc_score

    y, p = np.asarray(y, dtype=int), np.asarray(p, dtype=float)
    pred = (p >= threshold).astype(int)
    n = len(y)
    tn, fp, fn, tp = (int(v) for v in confusion_matrix(y, pred, labels=[0, 1]).ravel()) if n else (0,) * 4
    if n:
        prec, rec, f1, _ = precision_recall_fscore_support(y, pred, labels=[1], average=None,
                                                           zero_division=0)
        prec, rec, f1 = float(prec[0]), float(rec[0]), float(f1[0])
    else:
        prec = rec = f1 = 0.0
    if np.isnan(p).any():
        raise ValueError(f"metrics: {int(np.isnan(p).sum())} of {n} scores are NaN")
    auc = float(roc_auc_score(y, rankdata(p))) if len(set(y.tolist())) == 2 else float("nan")
    return {"accuracy": (tp + tn) / n if n else 0.0, "precision": prec, "recall": rec, "f1": f1,
            "roc_auc": auc, "n": n, "tp": tp, "fp": fp, "fn": fn, "tn": tn}


def evaluate(result: TrainResult, trajectories: Sequence[Trajectory], y: Sequence[int],
             indices: Sequence[int] | None = None) -> dict[str, float]:
    """Metrics of a trained detector on ``indices`` (default: its test split)."""
    idx = list(result.split.test if indices is None else indices)
    p = predict(result.model, [trajectories[i] for i in idx], result.vocab)
    return metrics([y[i] for i in idx], p, result.threshold)


# -- checkpoints -------------------------------------------------------------------------------
def save_checkpoint(path: str | os.PathLike, result: TrainResult,
                    train: TrainConfig | None = None, extra: dict[str, Any] | None = None,
                    fmt: str = "nwnlib-detector-1", replace: bool = False) -> None:
    """Weights, configurations, vocabulary, threshold and split sizes, written atomically where
    nothing stands or (``replace``) over a previous checkpoint (:mod:`nwnlib.data.outputs`);
    ``fmt`` names the detector family (``team.save_checkpoint`` passes its own)."""
    ck = {"format": fmt, "state_dict": result.model.state_dict(),
          "model_config": result.model.config_dict(),
          "train_config": dataclasses.asdict(train or TrainConfig()),
          "vocab": result.vocab.to_dict(), "threshold": float(result.threshold),
          "best_epoch": int(result.best_epoch), "extra": extra or {}}
    p = Path(path)   # torch.save records the file's name: a fixed one keeps the bytes
    outputs.write_file(p, outputs.CHECKPOINT, lambda tmp: torch.save(ck, tmp), replace=replace,
                       tmp_name=f".{p.name}.tmp")


def read_checkpoint(path: str | os.PathLike) -> dict[str, Any]:
    """A checkpoint's plain data (``torch.load(weights_only=True)``, on the CPU) of either
    detector family; a file that is not one is an error naming it."""
    try:
        ck = torch.load(path, weights_only=True, map_location="cpu")
    except Exception as exc:  # noqa: BLE001 - torch raises many types for a bad file
        first = (str(exc).strip().splitlines() or [""])[0]   # torch's messages run to pages
        raise ValueError(f"{path}: not a detector checkpoint ({type(exc).__name__}: {first})") \
            from None
    if not isinstance(ck, dict):
        raise ValueError(f"{path}: not a detector checkpoint")
    return ck


def load_weights(model: nn.Module, ck: dict[str, Any], path: str | os.PathLike) -> nn.Module:
    """``model`` with the checkpoint's weights, in eval mode; weights of another shape are an
    error naming the file."""
    try:
        model.load_state_dict(ck["state_dict"])
    except RuntimeError as exc:
        raise ValueError(f"{path}: weights do not fit the checkpoint's vocabulary and "
                         f"configuration: {str(exc).splitlines()[0]}") from None
    return model.eval()


def curves_csv(history: Sequence[dict[str, float]]) -> str:
    """The training curves as CSV text."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(history[0]), lineterminator="\n")
    w.writeheader()
    w.writerows(history)
    return buf.getvalue()
