"""Benchmark: the full pipeline's training against its FLOP floor on this machine (DESIGN.md §9).

Where do the hours of ``dvc repro`` go, and could any implementation of the configured work meet
the 30-minute goal on 2 cores? For every model the full-scale pipeline trains (``train@<case>``,
``ablation@<config>``, ``layers@1``, ``published``'s eleven, ``beyond``'s conditioned model and
its seven office-floor models) this script rebuilds the training and validation batches exactly
as the stage did (same dataset, ``train.split``, seeded ``train._batches`` length buckets,
``train.micro_batches``), counts their FLOPs with ``bench_train.FLOP_FORMULA`` times the epochs
the stage ran (read from the committed ``figures/metrics/*.json``; each epoch is a training pass,
3 x forward, and a validation pass, plus the final validation pass of the best model), and
divides by the fp32 matmul peak measured in the same run. Against it: the fit's measured
seconds from the same metrics files (``train_seconds``; ``train_seconds_here`` for the office
floor). Also printed: the attention scores per epoch (B x heads x L^2 summed), the elementwise
work of softmax, masking and attention dropout that the FLOP formula leaves out (it explains
the 128-head ablation).

Exact when the pipeline's ``build/datasets`` exist (after ``dvc repro``); otherwise the datasets
are regenerated here without the VMAS tables (same generator and seed, nominal durations: the
runs and so the shapes differ slightly, and the output says so). The published files come from
``published.data`` and are skipped, with a line saying so, when absent. Inference passes
(test splits, held-out missions) are not counted: under 2 % of the FLOPs.

    python benchmarks/bench_pipeline.py [--threads 2] [--peak-repeat 5] [--metrics figures/metrics]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import random
import time
from pathlib import Path

import torch
from _machine import cpu_model, print_totals, table
from bench_train import FLOP_FORMULA, bench_peak, flops

from nwnlib import conditioned, pipeline, train, trajlog
from nwnlib.data.generate import generate
from nwnlib.detect.detector_params import ModelConfig, ablated
from nwnlib.detect.encoding import Vocabulary
from nwnlib.detect.model import token_width
from nwnlib.experiments.beyond import pooled


def fit_shapes(cfg: ModelConfig, tc, lengths, split) -> tuple[list, list]:
    """The ``(B, L, T)`` of every training and validation micro-batch of ``train.fit``: the same
    seeded ``_batches`` length buckets cut by ``micro_batches`` (L the longest run of each)."""
    def shapes(groups):
        return [(len(p), max(lengths[i] for i in p), sum(lengths[i] for i in p))
                for g in groups for p in train.micro_batches(g, lengths, cfg.heads)]

    return (shapes(train._batches(split.train, lengths, tc.batch_size, random.Random(tc.seed))),
            shapes(train._batches(split.val, lengths, tc.batch_size, random.Random(0))))


def fit_cost(cfg: ModelConfig, tc, trajectories, lengths, split, epochs: int) -> dict[str, float]:
    """FLOPs and attention scores of a fit of ``epochs`` epochs, batched as ``train.fit``: each
    epoch a training pass (3 x forward) and a validation pass, and the final validation pass."""
    w = token_width(cfg, Vocabulary.fit([trajectories[i] for i in split.train]))
    tr, va = fit_shapes(cfg, tc, lengths, split)
    f_tr, f_va = flops(cfg, w, tr, training=True)[0], flops(cfg, w, va, training=False)[0]
    scores = sum(b * cfg.heads * L * L for b, L, _ in tr) * cfg.layers
    return {"flops": epochs * (f_tr + f_va) + f_va, "tokens": sum(t for *_, t in tr),
            "scores": scores, "epochs": epochs}


def datasets(params, root: Path) -> tuple[dict[str, object], str]:
    """Each case's dataset: the pipeline's, or regenerated when absent (and how, in words)."""
    out, exact = {}, True
    for case in params.cases.names:
        d = root / "build" / "datasets" / case
        if (d / "labels.csv").exists():
            out[case] = trajlog.read_dataset(d)
        else:
            exact = False
            out[case] = generate(case, params.cases.n, params.seed, params.environment.name,
                                 params.generator)
    how = ("the pipeline's build/datasets (exact)" if exact else
           "regenerated without the VMAS tables (build/datasets absent: shapes approximate)")
    return out, how


def labels(d) -> list[int]:
    return d.y if isinstance(d, trajlog.Dataset) else [int(r["label"]) for r in d.labels]


def lengths_of(trajectories) -> list[int]:
    return [sum(len(s) for s in t) for t in trajectories]


def mission_of(d, case: str) -> str:
    """The normal mission of a dataset (its meta.json, or the case registry when regenerated)."""
    if isinstance(d, trajlog.Dataset):
        return d.meta["missions"]["normal"]
    from nwnlib.data.cases import CASES
    return CASES[case].normal


def ablation_runs(params) -> list[tuple[str, ModelConfig]]:
    """The ablation stage's runs and the layers stage's (the configured L is the train stage's)."""
    base = params.model
    return ([(c, ablated(base, c)) for c in params.ablation.configs]
            + [(f"layers_{L}", dataclasses.replace(base, layers=L)) for L in params.ablation.layers
               if L != base.layers])


def read_metrics(directory: Path, params) -> dict[str, dict]:
    """Every metrics file the benchmark reads, read before any work, each checked for the keys it
    needs; a missing or malformed file or key is a ValueError naming the file (and key)."""
    need: dict[str, tuple[str, ...]] = {f"train_{c}.json": ("epochs", "train_seconds")
                                        for c in params.cases.names}
    need |= {f"ablation_{n}.json": ("epochs", "train_seconds") for n, _ in ablation_runs(params)}
    need |= {"published.json": ("available", "rows"), "beyond.json": ("conditioned",
                                                                      "cross_environment")}
    out = {}
    for name, keys in need.items():
        path = directory / name
        try:
            out[name] = json.loads(path.read_text())
        except (OSError, ValueError) as e:
            raise ValueError(f"{path}: cannot read the pipeline's metrics ({e}); run dvc repro") from e
        missing = [k for k in keys if not isinstance(out[name], dict) or k not in out[name]]
        if missing:
            raise ValueError(f"{path}: no key {missing[0]!r} (expected the pipeline's metrics; "
                             "run dvc repro)")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--peak-repeat", type=int, default=5)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--metrics", default="figures/metrics", help="the pipeline's metrics files")
    a = ap.parse_args(argv)
    t_all, c_all = time.perf_counter(), time.process_time()
    root = Path(a.params).resolve().parent
    params = pipeline.load(a.params, "full")
    try:
        m = read_metrics(Path(a.metrics), params)
    except ValueError as e:
        raise SystemExit(str(e)) from e

    print(f"# bench_pipeline: {cpu_model()}, {platform.machine()}, torch {torch.__version__}, "
          f"{a.threads} threads")
    print()
    torch.set_num_threads(a.threads)
    peak = bench_peak(a.threads, 0, a.peak_repeat, 64 * 40) * 1e9
    print(FLOP_FORMULA)
    print()
    data, how = datasets(params, root)
    tc, base = params.train, params.model
    rows = []   # (stage, run, cost, measured seconds or None)

    def split_of(trajs, y):
        return train.split(trajs, y, tc.seed, tc.val_fraction, tc.test_fraction)

    for case in params.cases.names:
        d, mc = data[case], m[f"train_{case}.json"]
        rows.append(("train", case, fit_cost(base, tc, d.trajectories, lengths_of(d.trajectories),
                                             split_of(d.trajectories, labels(d)), mc["epochs"]),
                     mc["train_seconds"]))
    d = data[params.ablation.case]
    y, lens = labels(d), lengths_of(d.trajectories)
    s = split_of(d.trajectories, y)
    for name, cfg in ablation_runs(params):
        ma = m[f"ablation_{name}.json"]
        stage = "layers" if name.startswith("layers") else "ablation"
        rows.append((stage, name, fit_cost(cfg, tc, d.trajectories, lens, s, ma["epochs"]),
                     ma["train_seconds"]))
    pub, beyond = m["published.json"], m["beyond.json"]
    files = pipeline.published_files(params, root)
    if files is None or not pub.get("available"):
        print(f"published: {params.published.data} absent: its fits are not counted")
    else:
        for r in pub["rows"]:
            if r.get("fit_of", r["labels"]) != r["labels"]:
                continue  # the row reports another row's fit (the same labels)
            k = r["dataset"][len("Dataset"):-len("_noisy")]
            trajs, segs = files[r["dataset"]]
            y = pipeline.published_labels(k, trajs, segs, r["labels"] == "replay")
            rows.append(("published", f"{r['dataset']} {r['labels']}", fit_cost(
                base, tc, trajs, lengths_of(trajs), split_of(trajs, y), r["epochs"]),
                r["train_seconds"]))
    trajs, _, missions, split, _ = pooled(
        {c: (d.trajectories, labels(d), mission_of(d, c)) for c, d in data.items()}, tc)
    c = beyond["conditioned"]
    rows.append(("beyond", "conditioned (mission tokens counted as tokens)", fit_cost(
        base, tc, trajs, conditioned._lengths(trajs, missions), split, c["epochs"]),
        c["train_seconds"]))
    for case, r in beyond["cross_environment"]["cases"].items():
        do = generate(case, params.beyond.cross_n, params.seed, params.beyond.other_environment,
                      params.generator)
        yo = labels(do)
        rows.append(("beyond", f"{params.beyond.other_environment} {case}", fit_cost(
            base, tc, do.trajectories, lengths_of(do.trajectories), split_of(do.trajectories, yo),
            r["epochs_here"]), r.get("train_seconds_here")))

    print(f"## every fit of the full pipeline: datasets {how}; peak {peak / 1e9:.1f} GFLOP/s")
    print()
    out, stages = [], {}
    for stage, run, cost, sec in rows:
        floor = cost["flops"] / peak
        st = stages.setdefault(stage, [0.0, 0.0, 0.0, 0])
        st[0] += floor
        if sec is not None:
            st[1] += sec
            st[2] += floor
        st[3] += 1
        out.append([f"{stage} {run}", str(cost["epochs"]), f"{cost['tokens']:,}",
                    f"{cost['scores'] / 1e6:,.0f}", f"{cost['flops'] / 1e12:.2f}", f"{floor:.0f}",
                    "-" if sec is None else f"{sec:.0f}",
                    "-" if sec is None else f"{100 * floor / sec:.0f} %"])
    table(["fit", "epochs", "training tokens / epoch", "attention scores / epoch (M)", "TFLOP",
           "floor s", "measured s", "floor / measured"], out)
    total = [0.0, 0.0, 0.0, 0]
    srows = []
    for stage, (floor, sec, floor_timed, n) in stages.items():
        total = [total[0] + floor, total[1] + sec, total[2] + floor_timed, total[3] + n]
        srows.append([stage, str(n), f"{floor / 60:.1f}", f"{sec / 60:.1f}" if sec else "-",
                      f"{100 * floor_timed / sec:.0f} %" if sec else "-"])
    srows.append(["all", str(total[3]), f"{total[0] / 60:.1f}", f"{total[1] / 60:.1f}",
                  f"{100 * total[2] / total[1]:.0f} %"])
    table(["stage", "fits", "FLOP floor min", "measured min (timed fits)", "floor / measured"], srows)
    print(f"the training FLOPs alone need {total[0] / 60:.1f} min at the peak; a 30-minute pipeline "
          f"would have to train at {100 * total[0] / 60 / 30:.0f} % of the peak with nothing else "
          "(environment, simulation, generation, inference, notebooks) taking any time")
    print()
    print_totals(t_all, c_all, a.threads)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
