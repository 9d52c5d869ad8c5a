"""Benchmark: the full pipeline's training against its FLOP floor on this machine (docs/design.md §9).

Where do the hours of ``dvc repro`` go, and could any implementation of the configured work meet
the 30-minute goal on 2 cores? For every model the full-scale pipeline trains (``train@<case>``,
``ablation@<config>``, ``layers@1``, ``published``'s eleven, ``beyond``'s conditioned model and
its seven office-floor models; the team detector's ``team@<case>`` and ``published_team``'s
eleven) this script rebuilds the training and validation batches exactly as the stage did (same
dataset, ``train.split``, seeded ``train._batches`` length buckets, ``train.micro_batches``; the
team detector's ``team.fit`` buckets by steps per run and cuts no micro-batches), counts their
FLOPs with ``bench_train.FLOP_FORMULA`` (the team detector's with :data:`TEAM_FLOP_FORMULA`, a
GRU over step tokens) times the epochs the stage ran (read from the committed
``figures/metrics/*.json``; each epoch is a training pass, 3 x forward, and a validation pass,
plus the final validation pass of the best model), and divides by the fp32 matmul peak measured
in the same run. Against it: the fit's measured seconds from the same metrics files
(``train_seconds``; ``train_seconds_here`` for the office floor). Also printed: the attention
scores per epoch (B x heads x L^2 summed), the elementwise work of softmax, masking and
attention dropout that the FLOP formula leaves out (it explains the 128-head ablation; the team
detector has none: 0); the team detector's tokens are its steps (one state token per step).

Exact when the pipeline's ``build/datasets`` exist (after ``dvc repro``); otherwise the datasets
are regenerated here without the VMAS tables (same generator and seed, nominal durations: the
runs and so the shapes differ slightly, and the output says so). The published files come from
``published.data``; ``published``'s and ``published_team``'s fits are skipped, with a line
saying so, when they are absent. Inference passes (test splits, held-out missions) are not
counted: under 2 % of the FLOPs.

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
from nwnlib.detect import families
from nwnlib.detect.detector_params import ModelConfig, TeamConfig, ablated
from nwnlib.detect.encoding import Vocabulary
from nwnlib.detect.model import token_width
from nwnlib.detect.state import StateVocabulary, feature_width
from nwnlib.experiments.beyond import pooled

TEAM_FLOP_FORMULA = (
    "team detector, forward FLOPs of a batch (B runs, padded steps S, T real steps; w the step "
    "token width, d = d_model, h = head_hidden) = 2 * [T * (w*d + layers * 3*(d*d + d*d))  +  "
    "B*(2d*h + h)]: the projection w->d of every step token, per GRU layer 3 gates (reset, "
    "update, new) of an input matmul d->d and a hidden matmul d->d per real step (the GRU runs "
    "packed: padding never enters it), the head 2d->h->1 per run (last state and max over "
    "steps); training = 3 x forward (torch's backward skips the hidden-matmul input gradient of "
    "the zero initial state: 2*B*3d*d per layer less). Embedding lookups, cummax, the GRU's "
    "gate nonlinearities, GELU, dropout, Adam are not counted. 'padded' counts the projection "
    "over B*S steps, as the model executes it.")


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


def team_width(cfg: TeamConfig, vocab: StateVocabulary) -> int:
    """The step token width of ``team.TeamDetector(cfg, vocab)``: a place embedding per robot,
    the numeric features, and the labels observed so far when ``cfg.seen``."""
    return (vocab.n_robots * cfg.place_dim + feature_width(vocab)
            + (len(vocab.labels) if cfg.seen else 0))


def team_flops(cfg: TeamConfig, width: int, shapes, training: bool) -> tuple[float, float]:
    """(real-step, padded) FLOPs of the team detector on ``shapes`` (B, S, T) by
    :data:`TEAM_FLOP_FORMULA`."""
    d, hh = cfg.d_model, cfg.head_hidden
    gru = cfg.layers * 3 * (d * d + d * d)   # every layer's input is d wide (the projection's)
    real = padded = 0.0
    for bsz, length, steps in shapes:
        head = bsz * (2 * d * hh + hh)
        real += 2 * (steps * (width * d + gru) + head)
        padded += 2 * (bsz * length * width * d + steps * gru + head)
    k = 3 if training else 1
    return k * real, k * padded


def team_fit_shapes(tc, trajectories, split) -> tuple[list, list]:
    """The ``(B, S, T)`` of every training and validation batch of ``team.fit``: the seeded
    ``train._batches`` buckets by steps per run, each one batch (``team._batches``: no
    micro-batches), S the most steps of a run in it, T its steps."""
    steps = [len(t) for t in trajectories]

    def shapes(groups):
        return [(len(g), max(steps[i] for i in g), sum(steps[i] for i in g)) for g in groups]

    return (shapes(train._batches(split.train, steps, tc.batch_size, random.Random(tc.seed))),
            shapes(train._batches(split.val, steps, tc.batch_size, random.Random(0))))


def team_fit_cost(cfg: TeamConfig, tc, trajectories, y, split, epochs: int) -> dict[str, float]:
    """:func:`fit_cost` of a team detector fit (``team.fit``): the token width from the state
    vocabulary of the training split, ``tokens`` the training steps per epoch, no attention
    scores."""
    vocab = StateVocabulary.fit([trajectories[i] for i in split.train],
                                [int(y[i]) == 0 for i in split.train])
    w = team_width(cfg, vocab)
    tr, va = team_fit_shapes(tc, trajectories, split)
    f_tr, f_va = team_flops(cfg, w, tr, training=True)[0], team_flops(cfg, w, va, training=False)[0]
    return {"flops": epochs * (f_tr + f_va) + f_va, "tokens": sum(t for *_, t in tr),
            "scores": 0, "epochs": epochs}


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
    team = families.get("team")   # its outputs' file names
    need |= {f"train_{team.case_stem(c)}.json": ("epochs", "train_seconds") for c in params.cases.names}
    need |= {f"{team.published_stem}.json": ("available", "rows")}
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


def stage_walls(path: Path) -> dict[str, float]:
    """Seconds per stage family (``train@a`` and ``train@b`` add up under ``train``) of the
    full-scale run that ``nwn reproduce`` kept in ``path`` (``{scale: {stage: seconds}}``)."""
    try:
        full = json.loads(path.read_text())["full"]
        out: dict[str, float] = {}
        for stage, sec in full.items():
            out[stage.split("@")[0]] = out.get(stage.split("@")[0], 0.0) + float(sec)
        return out
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as e:
        raise SystemExit(f"{path}: cannot read nwn reproduce's full-scale stage seconds ({e!r})") from e


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--peak-repeat", type=int, default=5)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--metrics", default="figures/metrics", help="the pipeline's metrics files")
    ap.add_argument("--stage-seconds", default=None,
                    help="nwn reproduce's build/stage_seconds.json: each stage's wall beside its floor")
    a = ap.parse_args(argv)
    t_all, c_all = time.perf_counter(), time.process_time()
    root = Path(a.params).resolve().parent
    params = pipeline.load(a.params, "full")
    try:
        m = read_metrics(Path(a.metrics), params)
        walls = None if a.stage_seconds is None else stage_walls(Path(a.stage_seconds))
    except ValueError as e:
        raise SystemExit(str(e)) from e

    print(f"# bench_pipeline: {cpu_model()}, {platform.machine()}, torch {torch.__version__}, "
          f"{a.threads} threads")
    print()
    torch.set_num_threads(a.threads)
    peak = bench_peak(a.threads, 0, a.peak_repeat, 64 * 40) * 1e9
    print(FLOP_FORMULA)
    print()
    print(TEAM_FLOP_FORMULA)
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
    files = pipeline.published_files(params, root)

    def published_rows(stage, cost):
        """The rows of ``stage``'s fits (one per ``fit_of``), ``cost(trajs, y, split, epochs)``."""
        pub = m[f"{stage}.json"]
        if files is None or not pub.get("available"):
            print(f"{stage}: {params.published.data} absent: its fits are not counted")
            return
        for r in pub["rows"]:
            if r.get("fit_of", r["labels"]) != r["labels"]:
                continue  # the row reports another row's fit (the same labels)
            k = r["dataset"][len("Dataset"):-len("_noisy")]
            trajs, segs = files[r["dataset"]]
            y = pipeline.published_labels(k, trajs, segs, r["labels"] == "replay")
            rows.append((stage, f"{r['dataset']} {r['labels']}",
                         cost(trajs, y, split_of(trajs, y), r["epochs"]), r["train_seconds"]))

    published_rows("published", lambda t, y, s, e: fit_cost(base, tc, t, lengths_of(t), s, e))
    beyond = m["beyond.json"]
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
    team = families.get("team")
    team_cfg = pipeline.family_config(params, "team")   # team.fit: params.train with its epochs
    for case in params.cases.names:
        d, mt = data[case], m[f"train_{team.case_stem(case)}.json"]
        y = labels(d)
        rows.append(("team", case, team_fit_cost(team_cfg, tc, d.trajectories, y,
                                                 split_of(d.trajectories, y), mt["epochs"]),
                     mt["train_seconds"]))
    published_rows(team.published_stem, lambda t, y, s, e: team_fit_cost(team_cfg, tc, t, y, s, e))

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
    table(["fit", "epochs", "training tokens (team: steps) / epoch", "attention scores / epoch (M)",
           "TFLOP", "floor s", "measured s", "floor / measured"], out)
    total = [0.0, 0.0, 0.0, 0]
    srows = []
    for stage, (floor, sec, floor_timed, n) in stages.items():
        total = [total[0] + floor, total[1] + sec, total[2] + floor_timed, total[3] + n]
        srows.append([stage, str(n), f"{floor / 60:.1f}", f"{sec / 60:.1f}" if sec else "-",
                      f"{100 * floor_timed / sec:.0f} %" if sec else "-"])
    srows.append(["all", str(total[3]), f"{total[0] / 60:.1f}", f"{total[1] / 60:.1f}",
                  f"{100 * total[2] / total[1]:.0f} %"])
    head = ["stage", "fits", "FLOP floor min", "measured min (timed fits)", "floor / measured"]
    if walls is not None:   # the stages' walls: fits side by side overlap, their seconds add up
        for row in srows:
            wall = (sum(walls.values()) if row[0] == "all" else walls.get(row[0]))
            floor = total[0] if row[0] == "all" else stages[row[0]][0]
            row += ["-", "-"] if not wall else [f"{wall / 60:.1f}", f"{wall / floor:.1f}"]
        head += ["stage wall min", "wall / floor"]
        print(f"every stage of {a.stage_seconds}, fits or none: {sum(walls.values()) / 60:.1f} min; "
              f"the graph's stages without fits: {', '.join(k for k in walls if k not in stages)}")
        print()
    table(head, srows)
    print(f"the training FLOPs alone need {total[0] / 60:.1f} min at the peak; a 30-minute pipeline "
          f"would have to train at {100 * total[0] / 60 / 30:.0f} % of the peak with nothing else "
          "(environment, simulation, generation, inference, notebooks) taking any time")
    print()
    print_totals(t_all, c_all, a.threads)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
