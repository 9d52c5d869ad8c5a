"""Benchmark: training and inference of the detector on the CPU, against the machine's limit
(docs/design.md §7).

All timed parts run on ``--threads`` torch threads (default 2, ``torch.set_num_threads``).

1. The limit: fp32 matmuls in this run, square ``torch.mm`` and ``F.linear`` at the model's shapes
   (best of ``--peak-repeat``), on ``--threads`` and on ``--probe-threads`` threads; the fastest on
   ``--threads`` is the peak every floor below uses.
2. One epoch of ``nwnlib.detect.train.fit``'s training loop on ``fit``'s own set-up
   (``train.prepare``, the recipe ``fit`` runs: same split, vocabulary, seeded length buckets of
   ``TrainConfig().batch_size`` for training and validation, encoded once before the loop,
   ``use_deterministic_algorithms``, Adam, BCE-with-logits), over the 1600 training trajectories
   of ``generate("forbidden_zone", 2000, 0)``, the paper model. Seconds per epoch (goal <= 5 s),
   real and padded tokens, achieved GFLOP/s from an analytic FLOP count (printed), and the FLOP
   floor at the peak of section 1. The validation
   pass ``fit`` adds per epoch is timed apart. One more epoch on ``--probe-threads`` threads
   shows whether the cores are shared (OpenMP threads of two processes on two cores).
3. ``train.fit`` to early stopping (``TrainConfig(threads=--threads)``, otherwise the default)
   per case: wall seconds, epochs, test metrics (goal <= 2 min per case).
4. ``train.predict`` (its token-budget batches) on the 2000 trajectories, and fixed batches of
   256 sorted by length (the earlier predict) as the baseline: trajectories/s against the rate of
   the FLOP floor (goal >= 50 % of it); the encoding share is timed apart.
5. The authors' loop: batch size 1, one optimiser step per trajectory, same model and Adam,
   each trajectory encoded alone before timing; ``--bs1-steps`` steps extrapolated to the
   training split (0: a full epoch). Ratio against section 2.
6. Where the epoch's time goes: one epoch under ``torch.profiler`` with regions (embeddings and
   token assembly, projection, each encoder layer, pooling + head, loss, backward, optimiser),
   and the top operators by self time.
7. (``--whatif``) the same epoch with the variants of ``train.py`` one could change without
   changing the model: no fill of uninitialised memory, no deterministic algorithms, Adam
   ``foreach`` / ``fused``; and the validation pass in fit's batches against length-bucketed
   batches of 256.
8. The team detector (``params.yaml``'s ``team``: step tokens, a GRU) beside the paper model, per
   case of ``--train-cases``, both trained to early stopping on the same split and machine in
   this run: fit seconds and epochs, test F1, inference trajectories/s (best of
   ``--predict-repeat``) and the ratios (goals: fit <= 2x the paper model's, inference >= 1x).
9. The price of the head count (Table II's ``increased_heads``) and of attention dropout: one
   training epoch of fit's loop on the ablation case (``--heads-case``, n=2000, the training
   split) for 4 to 128 heads at the paper's dropout, and with the attention weights' dropout
   alone switched off (``self_attn.dropout = 0``: PyTorch then takes its fused CPU attention
   kernel instead of materialising the scores and drawing a Bernoulli mask over them); seconds,
   attention scores per epoch, the share of the FLOP floor.
10. (not in the default sections: minutes of compilation) ``torch.compile(model, dynamic=True)``
   (inductor's C++ kernels, length buckets as dynamic shapes) against eager on section 2's
   setup: ``--epochs-timed`` epochs each, the first of the compiled model including compilation.

Each section ends with its wall and CPU time, the CPU other processes took meanwhile and the
load average: this machine may be shared, and a cpu/wall well under the thread count means
the numbers are inflated.

    python benchmarks/bench_train.py [--threads 2] [--probe-threads 1] [--epochs-timed 3]
                                     [--train-cases forbidden_zone,simultaneity] [--bs1-steps 300]
                                     [--sections 1,2,3,4,5,6,8,9] [--whatif] [--n 2000] [--max-epochs E]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import platform
import random
import time
import warnings
from collections.abc import Sequence
from pathlib import Path

import torch
from _machine import cpu_model, print_totals, table
from torch import nn
from torch.profiler import ProfilerActivity, profile, record_function

from nwnlib import train
from nwnlib.data.generate import generate
from nwnlib.detect.encoding import Batch, encode
from nwnlib.detect.model import CONFIGS, Detector, ModelConfig
from nwnlib.detect.train import TrainConfig

CLK = os.sysconf("SC_CLK_TCK")
CASE = "forbidden_zone"
N = 2000                      # runs per generated case (--n)
MAX_EPOCHS: int | None = None  # --max-epochs: a cap on the fits of sections 3 and 8 (None: theirs)


def fit_config(threads: int) -> TrainConfig:
    """``TrainConfig(threads=threads)``, its epochs capped at :data:`MAX_EPOCHS` when set."""
    tc = TrainConfig(threads=threads)
    return tc if MAX_EPOCHS is None else dataclasses.replace(tc, epochs=min(MAX_EPOCHS, tc.epochs))


# -- contention ------------------------------------------------------------------------------
def proc_stat() -> dict[str, float]:
    """Machine-wide CPU seconds from /proc/stat (all cores)."""
    try:
        f = [int(x) for x in Path("/proc/stat").read_text().splitlines()[0].split()[1:9]]
    except (OSError, ValueError, IndexError):
        return {"busy": 0.0, "nice": 0.0, "steal": 0.0}
    user, nice, system, _idle, _iowait, irq, softirq, steal = f
    return {"busy": (user + nice + system + irq + softirq) / CLK, "nice": nice / CLK, "steal": steal / CLK}


class Meter:
    """Wall and process CPU time of a section, and what the other processes took meanwhile."""

    def __init__(self) -> None:
        self.wall, self.cpu, self.stat = time.perf_counter(), time.process_time(), proc_stat()

    def line(self, threads: int) -> str:
        wall, cpu = time.perf_counter() - self.wall, time.process_time() - self.cpu
        s = proc_stat()
        busy, nice, steal = (s[k] - self.stat[k] for k in ("busy", "nice", "steal"))
        others = max(0.0, busy - cpu)
        return (f"[section: {wall:.1f} s wall, this process {cpu:.1f} s CPU (cpu/wall {cpu / wall:.2f} "
                f"on {threads} threads); other processes {others:.1f} core-s ({others / wall:.2f} cores; "
                f"niced CPU on the machine {nice:.1f} s), steal {steal:.1f} s, "
                f"load average {os.getloadavg()[0]:.2f}]")


def other_cpu_users(seconds: float = 1.0) -> list[str]:
    """Processes other than this one using > 5 % of a core over ``seconds``."""
    def sample() -> dict[int, tuple[float, int, str]]:
        out = {}
        for p in Path("/proc").iterdir():
            if not p.name.isdigit() or int(p.name) == os.getpid():
                continue
            try:
                raw = (p / "stat").read_text()
                fields = raw[raw.rindex(")") + 2:].split()
                cmd = (p / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace").strip()
            except (OSError, ValueError):
                continue
            out[int(p.name)] = ((int(fields[11]) + int(fields[12])) / CLK, int(fields[16]),
                                cmd or raw[raw.index("(") + 1:raw.rindex(")")])
        return out

    a = sample()
    time.sleep(seconds)
    b = sample()
    rows = []
    for pid, (t, ni, cmd) in b.items():
        if pid in a and (t - a[pid][0]) / seconds > 0.05:
            share = (t - a[pid][0]) / seconds
            rows.append((share, f"pid {pid} nice {ni} {100 * share:.0f}% {cmd[:90]}"))
    return [r for _, r in sorted(rows, reverse=True)]


# -- FLOPs -----------------------------------------------------------------------------------
FLOP_FORMULA = (
    "forward FLOPs of a batch (B sequences, padded length L, T real tokens) = "
    "2 * [T * (w*d + layers*(4*d^2 + 2*d*ff))  +  layers * 2*B*L^2*d  +  B*(d*h + h)]: "
    "token-wise matmuls (projection w->d, attention in/out projections 3d^2 + d^2, feed-forward "
    "2*d*ff) over the real tokens, attention scores QK^T and values AV over the padded length, "
    "the head per sequence; training = 3 x forward (backward = 2 x forward). Embedding lookups, "
    "layer norms, softmax, GELU, dropout, Adam are not counted. 'padded' counts the token-wise "
    "matmuls over B*L tokens, as the encoder executes them.")


def batch_shape(b: Batch) -> tuple[int, int, int]:
    return len(b), int(b.mask.shape[1]), int(b.mask.sum())


def flops(cfg: ModelConfig, width: int, shapes: Sequence[tuple[int, int, int]],
          training: bool) -> tuple[float, float]:
    """(real-token, padded) FLOPs of ``shapes`` (B, L, T) by :data:`FLOP_FORMULA`."""
    d, ff, nl, hh = cfg.d_model, cfg.ff, cfg.layers, cfg.head_hidden
    per_token = width * d + nl * (4 * d * d + 2 * d * ff)
    real = padded = 0.0
    for bsz, length, tokens in shapes:
        rest = nl * 2 * bsz * length * length * d + bsz * (d * hh + hh)
        real += 2 * (tokens * per_token + rest)
        padded += 2 * (bsz * length * per_token + rest)
    k = 3 if training else 1
    return k * real, k * padded


# -- 1. peak ---------------------------------------------------------------------------------
def time_best(fn, repeat: int) -> float:
    fn()
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def bench_peak(threads: int, probe: int, repeat: int, rows_model: int) -> float:
    print(f"## 1. fp32 matmul peak (torch.mm, best of {repeat}), torch {torch.__version__}, "
          f"MKL {torch.backends.mkl.is_available()}, "
          f"OMP_WAIT_POLICY={os.environ.get('OMP_WAIT_POLICY', 'unset')}")
    print()
    meter = Meter()
    torch.manual_seed(0)
    rows, peak = [], 0.0
    d, ff = CONFIGS["paper"].d_model, CONFIGS["paper"].ff
    for th in [threads] + ([probe] if probe and probe != threads else []):
        torch.set_num_threads(th)
        for n in (1024, 2048):
            a, b, c = torch.randn(n, n), torch.randn(n, n), torch.empty(n, n)
            t = time_best(lambda a=a, b=b, c=c: torch.mm(a, b, out=c), repeat)
            g = 2 * n ** 3 / t / 1e9
            if th == threads:
                peak = max(peak, g)
            rows.append([f"mm {n}x{n} @ {n}x{n}", str(th), f"{1e3 * t:.1f}", f"{g:.1f}"])
        for k_in, k_out, name in ((d, 3 * d, "attention in_proj"), (d, ff, "linear1"), (ff, d, "linear2"),
                                  (d, d, "attention out_proj")):
            x, w, bias = torch.randn(rows_model, k_in), torch.randn(k_out, k_in), torch.randn(k_out)
            t = time_best(lambda x=x, w=w, bias=bias: nn.functional.linear(x, w, bias), 4 * repeat)
            g = 2 * rows_model * k_in * k_out / t / 1e9
            if th == threads:   # the model's own shapes can beat the square matmuls on this machine
                peak = max(peak, g)
            rows.append([f"F.linear {rows_model}x{k_in} -> {k_out} ({name})", str(th), f"{1e3 * t:.2f}",
                         f"{g:.1f}"])
    torch.set_num_threads(threads)
    table(["matmul", "threads", "best ms", "GFLOP/s"], rows)
    print(f"peak on {threads} threads (the limit used below: the fastest row on {threads} threads): "
          f"{peak:.1f} GFLOP/s. The F.linear rows are "
          f"the token-wise matmuls of one training batch ({rows_model} rows = batch 64 x 40, about the mean "
          "padded length).")
    print(meter.line(threads))
    print()
    return peak


# -- 2. one epoch ----------------------------------------------------------------------------
class Setup:
    """What ``fit`` builds before its epoch loop: ``train.prepare`` itself (the same split,
    vocabulary, model, optimiser and batches, validation included), with one epoch and one
    validation pass of its loop as methods."""

    def __init__(self, trajectories, y, tc: TrainConfig, config: str | ModelConfig = "paper") -> None:
        cfg = CONFIGS[config] if isinstance(config, str) else config
        self.prepared = p = train.prepare(train.PAPER, trajectories, y, cfg, tc)
        self.trajectories, self.y, self.tc, self.split = trajectories, y, p.tc, p.split
        self.vocab, self.model, self.opt, self.loss_fn = p.vocab, p.model, p.opt, p.loss_fn
        self.y_t, self.lengths, self.rng = p.y_t, p.lengths, p.rng
        self.batches, self.val_batches = p.train_batches, p.val_batches
        self.seconds_model, self.seconds_encode = p.seconds_model, p.seconds_encode
        self.epoch_seconds = math.nan  # the best epoch of section 2

    def epoch(self, opt: torch.optim.Optimizer | None = None) -> float:
        """One pass of ``fit``'s inner loop; returns the mean training loss."""
        opt = opt or self.opt
        total = train._epoch(self.model, opt, self.loss_fn, self.y_t, self.batches, self.rng)
        return total / len(self.split.train)

    def validate(self, batches: list | None = None) -> float:
        """``fit``'s validation pass (``batches``: other micro-batches of the validation split)."""
        batches = self.val_batches if batches is None else batches
        return train._evaluate_batches(self.model, batches, self.y_t, self.loss_fn)[0]

    def val_batches_of(self, size: int) -> list:
        """The validation split in length-bucketed batches of ``size`` (``fit``'s seed), as
        micro-batches: ``val_batches_of(tc.batch_size)`` are ``fit``'s own."""
        return [mb for _, parts in self.prepared.batches(self.split.val, size, random.Random(0))
                for mb in parts]


def dataset(case: str, cache: dict) -> tuple[list, list[int], float]:
    if case not in cache:
        t0 = time.perf_counter()
        d = generate(case, N, 0)
        cache[case] = (d.trajectories, [int(r["label"]) for r in d.labels], time.perf_counter() - t0)
    return cache[case]


def bench_epoch(cache: dict, threads: int, probe: int, n_epochs: int, peak: float) -> Setup:
    tc = TrainConfig(threads=threads)
    print(f"## 2. one epoch of fit's training loop: {CASE}, n={N}, the 'paper' model, batch size "
          f"{tc.batch_size}, {threads} threads")
    print()
    meter = Meter()
    trajs, y, gen_s = dataset(CASE, cache)
    st = Setup(trajs, y, tc)
    n_params = sum(p.numel() for p in st.model.parameters())
    shapes = [batch_shape(b) for _, parts in st.batches for _, b in parts]
    real_tok, pad_tok = sum(s[2] for s in shapes), sum(s[0] * s[1] for s in shapes)
    f_real, f_pad = flops(st.model.config, st.model.width, shapes, training=True)
    print(f"generate: {gen_s:.2f} s; split {len(st.split.train)}/{len(st.split.val)}/{len(st.split.test)}; "
          f"model {n_params:,} parameters ({len(list(st.model.parameters()))} tensors), token width "
          f"{st.model.width}; fit's setup before the loop: model {st.seconds_model:.2f} s, encoding the "
          f"{len(st.batches)} training + {len(st.val_batches)} validation batches {st.seconds_encode:.2f} s")
    print(f"epoch: {len(st.batches)} batches, {real_tok:,} real tokens "
          f"({real_tok / len(st.split.train):.1f} per trajectory), {pad_tok:,} padded tokens "
          f"(padding {100 * (pad_tok / real_tok - 1):.1f} %), padded "
          f"lengths {min(s[1] for s in shapes)}..{max(s[1] for s in shapes)}")
    print(FLOP_FORMULA)
    print(f"training FLOPs per epoch: {f_real / 1e9:.1f} GFLOP (real tokens), {f_pad / 1e9:.1f} GFLOP "
          f"(padded); FLOP floor at {peak:.1f} GFLOP/s: {f_real / peak / 1e9:.2f} s")
    print()
    rows, times = [], []
    for e in range(n_epochs):
        t0 = time.perf_counter()
        loss = st.epoch()
        t = time.perf_counter() - t0
        times.append(t)
        rows.append([f"epoch {e + 1}", str(threads), f"{t:.2f}", f"{f_real / t / 1e9:.1f}",
                     f"{100 * f_real / peak / 1e9 / t:.0f} %", f"{loss:.4f}"])
    t0 = time.perf_counter()
    st.validate()
    val_s = time.perf_counter() - t0
    if probe and probe != threads:
        torch.set_num_threads(probe)
        t0 = time.perf_counter()
        loss = st.epoch()
        t = time.perf_counter() - t0
        torch.set_num_threads(threads)
        rows.append([f"epoch {n_epochs + 1} (probe)", str(probe), f"{t:.2f}", f"{f_real / t / 1e9:.1f}",
                     "-", f"{loss:.4f}"])
        if t < min(times):
            rows[-1][4] = f"faster than {threads} threads by {min(times) / t:.2f}x: cores shared"
    table(["", "threads", "seconds", "GFLOP/s (real tokens)", f"of peak {peak:.0f}", "train loss"], rows)
    best = min(times)
    st.epoch_seconds = best
    print(f"best epoch on {threads} threads: {best:.2f} s (goal <= 5 s), {real_tok / best:,.0f} real "
          f"tokens/s, {len(st.split.train) / best:,.0f} trajectories/s; FLOP floor "
          f"{f_real / peak / 1e9:.2f} s "
          f"({100 * f_real / peak / 1e9 / best:.0f} % of peak); the validation pass fit adds per epoch: "
          f"{val_s:.2f} s ({len(st.split.val)} trajectories in fit's batches of {st.tc.batch_size}, "
          "no grad: "
          f"{', '.join('x'.join(map(str, b.mask.shape)) for _, b in st.val_batches)} padded tokens for "
          f"{sum(int(b.mask.sum()) for _, b in st.val_batches):,} real ones)")
    print("timing: fit's epoch loop (train._epoch) on fit's own set-up (train.prepare: same batches, "
          "order, ops); section 3 gives fit's own seconds per epoch (with validation) as a cross-check.")
    print(meter.line(threads))
    print()
    return st


# -- 3. fit to early stopping ----------------------------------------------------------------
def epoch_costs(trajs, y, tc: TrainConfig, peak: float) -> list[str]:
    """What one of ``fit``'s epochs costs on this case by its shapes: tokens, the FLOP floor of
    the training loop, and the validation pass (fit's batches of ``tc.batch_size`` against one
    batch of 256 sorted by length, timed once with the fresh model of ``train.prepare``: the
    speed does not depend on the weights)."""
    st = Setup(trajs, y, tc)
    lengths, model = st.lengths, st.model.eval()

    def shapes(groups):
        return [(len(g), max(lengths[i] for i in g), sum(lengths[i] for i in g)) for g in groups]

    tr = shapes([g for g, _ in st.batches])
    f_train, _ = flops(model.config, model.width, tr, training=True)
    out = [f"{sum(lengths) / len(lengths):.1f} / {max(lengths)}", f"{sum(t[2] for t in tr):,}",
           f"{sum(t[0] * t[1] for t in tr):,}", f"{f_train / peak / 1e9:.2f}"]
    for size in (tc.batch_size, 256):
        batches = st.val_batches_of(size)
        t0 = time.perf_counter()
        st.validate(batches)
        padded = sum(b.mask.numel() for _, b in batches)
        out.append(f"{padded:,} padded: {time.perf_counter() - t0:.2f} s")
    return out


def bench_fit(cache: dict, cases: list[str], threads: int, peak: float) -> None:
    tc = fit_config(threads)
    print(f"## 3. train.fit to early stopping, n={N}, 'paper' model, TrainConfig(threads={threads}) "
          f"(max {tc.epochs} epochs, patience {tc.patience}, batch {tc.batch_size}, lr {tc.lr})")
    print()
    meter = Meter()
    rows, costs = [], []
    for case in cases:
        trajs, y, gen_s = dataset(case, cache)
        t0 = time.perf_counter()
        res = train.fit(trajs, y, "paper", tc)
        wall = time.perf_counter() - t0
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            m = train.evaluate(res, trajs, y)
        epochs = len(res.history)
        rows.append([case, f"{gen_s:.1f}", f"{wall:.1f}", str(epochs), str(res.best_epoch),
                     f"{wall / epochs:.2f}", f"{m['f1']:.4f}", f"{m['accuracy']:.4f}", f"{m['roc_auc']:.4f}",
                     f"{res.threshold:.3f}", "yes" if wall <= 120 else "NO",
                     f"{len(caught)} warning(s)" if caught else "-"])
        torch.set_num_threads(threads)
        costs.append([case, *epoch_costs(trajs, y, tc, peak)])
    table(["case", "generate s", "fit s", "epochs", "best epoch", "s/epoch (incl. validation, setup)",
           "test F1", "test accuracy", "test ROC AUC", "threshold", "<= 120 s", "evaluate"], rows)
    print("per epoch, by the case's shapes (the validation pass timed once, fresh model):")
    print()
    table(["case", "tokens/trajectory mean / max", "training real tokens", "training padded tokens",
           f"training FLOP floor s at {peak:.0f} GFLOP/s",
           f"validation pass, fit's batches of {tc.batch_size}",
           "validation pass, length-bucketed batches of 256"], costs)
    print(meter.line(threads))
    print()


def bench_team(cache: dict, cases: list[str], threads: int, repeat: int) -> None:
    from nwnlib.detect import detectors, families

    tc = fit_config(threads)
    configs = {name: families.get(name).default() for name in ("paper", "team")}
    if MAX_EPOCHS is not None:   # the team family trains for its own epochs
        configs["team"] = dataclasses.replace(configs["team"], epochs=min(MAX_EPOCHS, configs["team"].epochs))
    print(f"## 8. The team detector beside the paper model, n={N}, TrainConfig(threads={threads}); "
          f"team: {configs['team']}")
    print()
    meter = Meter()
    rows = []
    for case in cases:
        trajs, y, _ = dataset(case, cache)
        got = {}
        for name, config in configs.items():
            t0 = time.perf_counter()
            res = detectors.fit(trajs, y, config, tc)
            wall = time.perf_counter() - t0
            det = detectors.trained(res)
            test = [trajs[i] for i in res.split.test]
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                m = train.metrics([y[i] for i in res.split.test], det.predict(test), res.threshold)
                best = time_best(lambda d=det, t=trajs: d.predict(t), repeat)   # after a warm-up call
            got[name] = (wall, len(res.history), m["f1"], len(trajs) / best)
            torch.set_num_threads(threads)
        (pw, pe, pf, pr), (tw, te, tf, tr) = got["paper"], got["team"]
        rows.append([case, f"{pw:.1f}", str(pe), f"{pf:.3f}", f"{pr:,.0f}", f"{tw:.1f}", str(te),
                     f"{tf:.3f}", f"{tr:,.0f}", f"{tw / pw:.2f}", f"{tr / pr:.2f}"])
    table(["case", "paper fit s", "epochs", "test F1", "traj/s", "team fit s", "epochs", "test F1",
           "traj/s", "fit time team/paper (goal <= 2)", "inference team/paper (goal >= 1)"], rows)
    print(meter.line(threads))
    print()


def bench_heads(cache: dict, case: str, threads: int, peak: float) -> None:
    print(f"## 9. an epoch by head count and attention dropout: {case}, n={N}, the paper model "
          f"otherwise (d_model {ModelConfig().d_model}, dropout {ModelConfig().dropout}), "
          f"{threads} threads")
    print()
    meter = Meter()
    trajs, y, _ = dataset(case, cache)
    rows, base = [], None
    for heads, attn_dropout in ((4, True), (16, True), (32, True), (64, True), (128, True),
                                (4, False), (128, False)):
        st = Setup(trajs, y, TrainConfig(threads=threads), ModelConfig(heads=heads))
        if not attn_dropout:
            for layer in st.model.encoder.layers:
                layer.self_attn.dropout = 0.0
        shapes = [batch_shape(b) for _, parts in st.batches for _, b in parts]
        scores = sum(bsz * heads * length * length for bsz, length, _ in shapes) * st.model.config.layers
        f_real = flops(st.model.config, st.model.width, shapes, training=True)[0]
        t0 = time.perf_counter()
        st.epoch()
        t = time.perf_counter() - t0
        base = base or t
        rows.append([str(heads), str(st.model.config.d_model // heads), "on" if attn_dropout else "off",
                     f"{scores / 1e6:,.0f}", f"{t:.1f}", f"{t / base:.2f}",
                     f"{100 * f_real / peak / 1e9 / t:.0f} %"])
    table(["heads", "dims per head", "attention dropout", "attention scores per epoch (M)",
           "epoch s", "ratio to 4 heads", "FLOP floor / epoch"], rows)
    print(meter.line(threads))
    print()


def bench_compile(cache: dict, threads: int, n_epochs: int) -> None:
    print(f"## 10. torch.compile against eager: {CASE}, n={N}, the paper model, {threads} threads")
    print()
    meter = Meter()
    trajs, y, _ = dataset(CASE, cache)
    rows = []
    for mode in ("eager", "compiled"):
        st = Setup(trajs, y, TrainConfig(threads=threads))
        if mode == "compiled":
            st.model = torch.compile(st.model, dynamic=True)
        for e in range(n_epochs):
            t0 = time.perf_counter()
            loss = st.epoch()
            rows.append([mode, str(e + 1), f"{time.perf_counter() - t0:.1f}", f"{loss:.4f}"])
    table(["model", "epoch", "seconds", "train loss"], rows)
    print(meter.line(threads))
    print()


# -- 4. inference ----------------------------------------------------------------------------
def bench_predict(st: Setup, threads: int, peak: float, repeat: int) -> None:
    trajs, vocab, model = st.trajectories, st.vocab, st.model
    print(f"## 4. train.predict (batches of at most 256 runs and {train.INFERENCE_TOKENS} padded "
          f"tokens), all {len(trajs)} trajectories of {CASE} (the section-2 model, eval mode), "
          f"{threads} threads")
    print()
    meter = Meter()
    torch.set_num_threads(threads)
    lengths = st.lengths
    groups = train.inference_batches(lengths, model.config.heads)
    order = sorted(range(len(trajs)), key=lambda i: lengths[i])
    fixed = [order[k:k + 256] for k in range(0, len(order), 256)]   # the earlier predict's batches

    def shapes(gs):
        return [(len(g), max(lengths[i] for i in g), sum(lengths[i] for i in g)) for g in gs]

    f_real, f_pad = flops(model.config, model.width, shapes(groups), training=False)
    floor_rate = len(trajs) / (f_real / peak / 1e9)

    def fixed_predict() -> None:
        with torch.inference_mode():
            for g in fixed:
                for part in train.micro_batches(g, lengths, model.config.heads):
                    torch.sigmoid(model(encode([trajs[i] for i in part], vocab)))

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        t_pred = time_best(lambda: train.predict(model, trajs, vocab), repeat)
        t_fixed = time_best(fixed_predict, repeat)
        t_enc = time_best(lambda: [encode([trajs[i] for i in g], vocab) for g in groups], repeat)
        vocab.unknown.clear()
    batches = [encode([trajs[i] for i in g], vocab) for g in groups]

    def model_only() -> None:
        with torch.inference_mode():
            for b in batches:
                torch.sigmoid(model(b))

    model.eval()
    t_model = time_best(model_only, repeat)
    per_batch = []
    with torch.inference_mode():
        for b in batches:
            t0 = time.perf_counter()
            model(b)
            per_batch.append((time.perf_counter() - t0, "x".join(map(str, b.mask.shape))))
    rate = len(trajs) / t_pred
    print(f"forward FLOPs: {f_real / 1e9:.1f} GFLOP (real tokens), {f_pad / 1e9:.1f} GFLOP (padded), "
          f"{len(groups)} batches sorted by length; FLOP floor at {peak:.1f} GFLOP/s: "
          f"{f_real / peak / 1e9:.3f} s = {floor_rate:,.0f} trajectories/s")
    table(["", f"best of {repeat} s", "trajectories/s", "of the floor rate", "GFLOP/s"],
          [["train.predict (encode + model)", f"{t_pred:.3f}", f"{rate:,.0f}",
            f"{100 * rate / floor_rate:.0f} %", f"{f_real / t_pred / 1e9:.1f}"],
           ["  encode alone (same batches)", f"{t_enc:.3f}", f"{len(trajs) / t_enc:,.0f}", "-", "-"],
           ["  model alone (pre-encoded, inference mode)", f"{t_model:.3f}", f"{len(trajs) / t_model:,.0f}",
            f"{100 * len(trajs) / t_model / floor_rate:.0f} %", f"{f_real / t_model / 1e9:.1f}"],
           ["baseline: fixed batches of 256 sorted by length (encode + model)", f"{t_fixed:.3f}",
            f"{len(trajs) / t_fixed:,.0f}", f"{100 * len(trajs) / t_fixed / floor_rate:.0f} %",
            f"{f_real / t_fixed / 1e9:.1f}"]])
    print(f"goal >= 50 % of the floor rate: {'met' if rate >= floor_rate / 2 else 'NOT met'} "
          f"({100 * rate / floor_rate:.0f} %); {t_fixed / t_pred:.2f}x the fixed batches of 256 "
          f"(widest {max(len(g) for g in fixed)} x {max(lengths)} padded tokens); the encoding is "
          f"{100 * t_enc / t_pred:.0f} % of predict"
          + (f"; {len(caught)} warning(s) about unknown ids" if caught else ""))
    slowest = sorted(per_batch, reverse=True)[:5]
    print(f"model seconds per batch: {len(per_batch)} batches, the slowest (B x L): "
          + ", ".join(f"{s} {t:.3f}" for t, s in slowest))
    print(meter.line(threads))
    print()


# -- 5. batch size 1 -------------------------------------------------------------------------
def bench_bs1(st: Setup, threads: int, steps: int) -> None:
    n_train = len(st.split.train)
    steps = n_train if steps <= 0 else min(steps, n_train)
    print(f"## 5. the authors' loop: batch size 1 (one Adam step per trajectory), same model, "
          f"{threads} threads, {steps} of {n_train} steps timed"
          + (" (a full epoch)" if steps == n_train else ", extrapolated"))
    print()
    meter = Meter()
    tc = st.tc
    torch.manual_seed(tc.seed)
    model = Detector(st.model.config, st.vocab)
    opt = torch.optim.Adam(model.parameters(), lr=tc.lr, weight_decay=tc.weight_decay)
    idx = list(st.split.train)
    random.Random(tc.seed).shuffle(idx)
    warm = 5
    t0 = time.perf_counter()
    singles = [(i, encode([st.trajectories[i]], st.vocab)) for i in idx[:steps + warm]]
    enc_s = time.perf_counter() - t0
    model.train()

    def step(i: int, b: Batch) -> None:
        opt.zero_grad()
        loss = st.loss_fn(model(b), st.y_t[[i]])
        loss.backward()
        opt.step()

    for i, b in singles[:warm]:
        step(i, b)
    t0 = time.perf_counter()
    for i, b in singles[warm:warm + steps]:
        step(i, b)
    t = time.perf_counter() - t0
    epoch = t / steps * n_train
    print(f"{1e3 * t / steps:.1f} ms per step ({steps} steps in {t:.2f} s, after {warm} warm-up steps); "
          f"one epoch of {n_train} steps: {epoch:.1f} s "
          f"({'measured' if steps == n_train else 'extrapolated'});"
          f" against the batched epoch of section 2 ({st.epoch_seconds:.2f} s): "
          f"{epoch / st.epoch_seconds:.1f}x slower. Encoding the trajectories one by one (not timed above): "
          f"{1e3 * enc_s / len(singles):.2f} ms each.")
    print(meter.line(threads))
    print()


# -- 6. profile ------------------------------------------------------------------------------
def annotate(model: Detector) -> list:
    """Profiler regions around the model's parts (forward hooks; undone by the returned list)."""
    undo = []

    def region(module: nn.Module, name: str) -> None:
        stack = []

        def pre(m, args):
            rf = record_function(name)
            rf.__enter__()
            stack.append(rf)

        def post(m, args, out):
            stack.pop().__exit__(None, None, None)

        undo.extend([module.register_forward_pre_hook(pre).remove, module.register_forward_hook(post).remove])

    region(model.proj, "fwd projection")
    for k, layer in enumerate(model.encoder.layers):
        region(layer, f"fwd encoder layer {k}")
    region(model.head, "fwd head")
    tokens = model.tokens

    def wrapped(b: Batch) -> torch.Tensor:
        with record_function("fwd tokens (embeddings, sin/cos, concat)"):
            return tokens(b)

    model.tokens = wrapped  # an instance attribute shadows the method
    undo.append(lambda: delattr(model, "tokens"))
    return undo


def bench_profile(st: Setup, threads: int, top: int) -> None:
    print(f"## 6. where one epoch's time goes (torch.profiler, {threads} threads, {len(st.batches)} batches)")
    print()
    meter = Meter()
    torch.set_num_threads(threads)
    model, opt, loss_fn, y_t = st.model, st.opt, st.loss_fn, st.y_t
    undo = annotate(model)
    model.train()
    try:
        with profile(activities=[ProfilerActivity.CPU]) as prof:
            t0 = time.perf_counter()
            for g, parts in st.batches:
                with record_function("zero_grad"):
                    opt.zero_grad()
                for part, b in parts:  # micro-batches, as train._epoch
                    with record_function("forward"):
                        logits = model(b)
                    with record_function("loss"):
                        loss = loss_fn(logits, y_t[part]) * (len(part) / len(g))
                    with record_function("backward"):
                        loss.backward()
                    float(loss.detach())
                with record_function("optimizer step"):
                    opt.step()
            wall = time.perf_counter() - t0
    finally:
        for u in undo:
            u()
    ev = {e.key: e for e in prof.key_averages()}

    def ms(key: str) -> float:
        return ev[key].cpu_time_total / 1e3 if key in ev else 0.0

    fwd = ms("forward")
    parts = ["fwd tokens (embeddings, sin/cos, concat)", "fwd projection",
             *[f"fwd encoder layer {k}" for k in range(len(model.encoder.layers))], "fwd head"]
    rows = [[p, f"{ms(p):.0f}", f"{100 * ms(p) / wall / 1e3:.1f} %"] for p in parts]
    rest = fwd - sum(ms(p) for p in parts)
    rows.append(["fwd rest (mask conversion, max pooling, squeeze)", f"{rest:.0f}",
                 f"{100 * rest / wall / 1e3:.1f} %"])
    rows.append(["**forward**", f"{fwd:.0f}", f"{100 * fwd / wall / 1e3:.1f} %"])
    for k in ("loss", "backward", "optimizer step", "zero_grad"):
        rows.append([k, f"{ms(k):.0f}", f"{100 * ms(k) / wall / 1e3:.1f} %"])
    outside = wall * 1e3 - sum(ms(k) for k in ("forward", "loss", "backward", "optimizer step", "zero_grad"))
    rows.append(["outside the regions (loop, indexing y, float(loss))", f"{outside:.0f}",
                 f"{100 * outside / wall / 1e3:.1f} %"])
    table(["region", "ms", "of the epoch"], rows)
    aten = [e for e in prof.key_averages() if e.key.startswith("aten::")]
    in_ops = sum(e.self_cpu_time_total for e in aten) / 1e3
    n_ops = sum(e.count for e in aten)
    print(f"profiled epoch {wall:.2f} s (profiler overhead included; section 2: {st.epoch_seconds:.2f} s); "
          f"{n_ops:,} aten op calls ({n_ops / len(st.batches):,.0f} per step), their self time "
          f"{in_ops:.0f} ms = {100 * in_ops / wall / 1e3:.0f} % of the epoch; the rest "
          f"({wall * 1e3 - in_ops:.0f} ms) is Python, dispatch, autograd bookkeeping and profiler overhead")
    print()
    rows = []
    for e in sorted(aten, key=lambda e: e.self_cpu_time_total, reverse=True)[:top]:
        rows.append([e.key, str(e.count), f"{e.self_cpu_time_total / 1e3:.0f}",
                     f"{100 * e.self_cpu_time_total / wall / 1e6:.1f} %"])
    table(["aten op (forward and backward)", "calls", "self ms", "of the epoch"], rows)
    print(meter.line(threads))
    print()


# -- 7. what if ------------------------------------------------------------------------------
def bench_whatif(st: Setup, threads: int, rounds: int) -> None:
    print(f"## 7. what if: variants of train.py's settings (not of the model), one epoch each, best of "
          f"{rounds} interleaved rounds ({threads} threads, same batches, continuing the section-2 model)")
    print()
    meter = Meter()
    torch.set_num_threads(threads)
    det = torch.utils.deterministic
    fill = det.fill_uninitialized_memory
    params = list(st.model.parameters())
    adam = {kw: torch.optim.Adam(params, lr=st.tc.lr, weight_decay=st.tc.weight_decay, **{kw: True})
            for kw in ("foreach", "fused")}

    def deterministic(on: bool, fill_memory: bool) -> None:
        torch.use_deterministic_algorithms(on)
        det.fill_uninitialized_memory = fill_memory

    variants = [
        ("as fit runs it (deterministic algorithms, fill_uninitialized_memory on)",
         lambda: deterministic(True, fill), None),
        ("deterministic, torch.utils.deterministic.fill_uninitialized_memory = False",
         lambda: deterministic(True, False), None),
        ("torch.use_deterministic_algorithms(False)", lambda: deterministic(False, fill), None),
        ("Adam(foreach=True)", lambda: deterministic(True, fill), adam["foreach"]),
        ("Adam(fused=True)", lambda: deterministic(True, fill), adam["fused"]),
    ]
    best = [math.inf] * len(variants)
    for _ in range(rounds):
        for k, (_, prepare, opt) in enumerate(variants):
            prepare()
            t0 = time.perf_counter()
            st.epoch(opt)
            best[k] = min(best[k], time.perf_counter() - t0)
    deterministic(True, fill)
    rows = [[name, f"{t:.2f}", f"{t / best[0]:.2f}"] for (name, _, _), t in zip(variants, best, strict=True)]
    # the validation pass: fit's batches (TrainConfig.batch_size) against length-bucketed ones of 256
    for name, batches in ((f"validation pass, fit's batches of {st.tc.batch_size}", st.val_batches),
                          ("validation pass, length-bucketed batches of 256", st.val_batches_of(256))):
        t = time_best(lambda batches=batches: st.validate(batches), rounds)
        rows.append([name, f"{t:.2f}", f"{t / best[0]:.2f}"])
    table(["variant", "seconds", "vs the first row"], rows)
    print(meter.line(threads))
    print()


def main(argv: list[str] | None = None) -> None:
    global N, MAX_EPOCHS
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=2, help="torch threads of every timed part")
    ap.add_argument("--probe-threads", type=int, default=1,
                    help="also time the peak and one epoch on this many threads (0: no probe)")
    ap.add_argument("--peak-repeat", type=int, default=5, help="best of PEAK_REPEAT matmuls")
    ap.add_argument("--epochs-timed", type=int, default=3, help="epochs timed in section 2 (best one counts)")
    ap.add_argument("--train-cases", default="forbidden_zone,simultaneity", help="cases of section 3")
    ap.add_argument("--predict-repeat", type=int, default=10, help="best of PREDICT_REPEAT in section 4")
    ap.add_argument("--bs1-steps", type=int, default=300,
                    help="batch-size-1 steps timed in section 5 (0: the full epoch)")
    ap.add_argument("--top-ops", type=int, default=15, help="rows of the operator table in section 6")
    ap.add_argument("--sections", default="1,2,3,4,5,6,8,9", help="sections to run (2 is needed by 4-7)")
    ap.add_argument("--heads-case", default="simultaneity", help="case of section 9 (Table II's)")
    ap.add_argument("--whatif", action="store_true", help="also run section 7")
    ap.add_argument("--whatif-rounds", type=int, default=2, help="best of WHATIF_ROUNDS in section 7")
    ap.add_argument("--n", type=int, default=N, help=f"runs per generated case ({N})")
    ap.add_argument("--max-epochs", type=int, help="cap the epochs of the fits of sections 3 and 8 "
                    "(default: theirs, to early stopping)")
    args = ap.parse_args(argv)
    N, MAX_EPOCHS = args.n, args.max_epochs
    sections = {int(s) for s in args.sections.split(",") if s}
    if args.whatif:
        sections.add(7)
    if sections & {4, 5, 6, 7}:
        sections.add(2)
    t_all, c_all = time.perf_counter(), time.process_time()
    torch.set_num_threads(args.threads)
    print(f"machine: {cpu_model()}, {os.cpu_count()} cores, python {platform.python_version()}, torch "
          f"{torch.__version__} ({torch.get_num_threads()} threads set, {torch.get_num_interop_threads()} "
          f"interop), load average {os.getloadavg()[0]:.2f} at start")
    others = other_cpu_users()
    print("other processes using CPU at start: " + ("; ".join(others) if others else "none above 5 %"))
    print()
    cache: dict = {}
    if 1 in sections:
        peak = bench_peak(args.threads, args.probe_threads, args.peak_repeat, 64 * 40)
    else:
        peak = 140.0
        print(f"(section 1 skipped: the floors below assume {peak:.0f} GFLOP/s)")
    st = None
    if 2 in sections:
        st = bench_epoch(cache, args.threads, args.probe_threads, args.epochs_timed, peak)
    if 3 in sections:
        bench_fit(cache, [c for c in args.train_cases.split(",") if c], args.threads, peak)
    if 8 in sections:
        bench_team(cache, [c for c in args.train_cases.split(",") if c], args.threads,
                   args.predict_repeat)
    if 9 in sections:
        bench_heads(cache, args.heads_case, args.threads, peak)
    if 10 in sections:
        bench_compile(cache, args.threads, args.epochs_timed)
    if st is not None:
        if 4 in sections:
            bench_predict(st, args.threads, peak, args.predict_repeat)
        if 5 in sections:
            bench_bs1(st, args.threads, args.bs1_steps)
        if 6 in sections:
            bench_profile(st, args.threads, args.top_ops)
        if 7 in sections:
            bench_whatif(st, args.threads, args.whatif_rounds)
    print_totals(t_all, c_all, args.threads)


if __name__ == "__main__":
    main()
