"""Detection experiments: the Transformer (and baselines) on our generated cases and on the
authors' published ShoppingMall files. Writes one JSON per run under ``--out`` and prints a
Markdown table; runs already done (their JSON exists) are skipped, so it can be resumed.

    python benchmarks/run_detection.py [--what generated,authors,relabelled] [--epochs 20]

* generated: each of the seven cases, ``generate(case, 2000, seed)``, 80/10/10 split; the
  Transformer, the bag-of-transitions logistic regression, and the exact monitor of the normal
  mission (post semantics).
* authors: train on DatasetK_noisy (README labels, ``nwnlib.authors`` presets), report on its
  held-out 10 % and on TestsetK_noisy.
* relabelled: the same files with labels recomputed by the monitor: spurious iff the run
  violates the normal mission under renew semantics (NOTES.md missions), or is a slow/fast
  segment (Dataset1, 2, 3, 6).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import time
from pathlib import Path

import numpy as np

from nwnlib import authors, train, trajlog
from nwnlib.baselines import BagOfTransitions, monitor_predict
from nwnlib.cases import CASES
from nwnlib.env import load
from nwnlib.generate import generate

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data" / "authors" / "ShoppingMall"
MISSIONS = {  # NOTES.md: the normal missions recovered from the authors' nets
    "1": "F(y8 & F(y7 & F y5)) & G(!y10 & !y9 & !y6)",
    "2": "F(y3 & F(y2 & F(y6 & F(y5 & F y1)))) & G(!y10 & !y9 & !y8 & !y7) & G(y1 -> y5)",
    "3": "F(y8 & y7 & y9 & y10)",
    "6": "F(y5 | y6) & G !(y5 & y6) & G(!y7 & !y8 & !y9 & !y10)",
}


def rounded(m: dict) -> dict:
    return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in m.items()}


def run_generated(case: str, args, out: Path) -> dict:
    env = load("shopping_mall")
    d = generate(case, args.n, args.seed, env=env)
    y = d.y if hasattr(d, "y") else [r["label"] for r in d.labels]
    tc = train.TrainConfig(epochs=args.epochs, seed=args.seed)
    res = train.fit(d.trajectories, y, "paper", tc)
    test = train.evaluate(res, d.trajectories, y)
    idx_tr, idx_te = list(res.split.train), list(res.split.test)
    bag = BagOfTransitions(args.seed).fit([d.trajectories[i] for i in idx_tr], [y[i] for i in idx_tr])
    p_bag = bag.predict_proba([d.trajectories[i] for i in idx_te])
    start = {r.id: env.labels(r.start) for r in env.robots}
    t0 = time.perf_counter()
    p_mon = monitor_predict([d.trajectories[i] for i in idx_te], CASES[case].normal, start, "post")
    mon_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    train.predict(res.model, [d.trajectories[i] for i in idx_te], res.vocab)
    model_s = time.perf_counter() - t0
    return {"what": "generated", "case": case, "n": args.n, "seed": args.seed,
            "model": rounded(test), "bag_of_transitions": rounded(train.metrics(
                [y[i] for i in idx_te], p_bag, 0.5)),
            "monitor": rounded(train.metrics([y[i] for i in idx_te], p_mon, 0.5)),
            "monitor_traj_per_s": round(len(idx_te) / max(mon_s, 1e-9)),
            "model_traj_per_s": round(len(idx_te) / max(model_s, 1e-9)),
            "threshold": res.threshold, "epochs": len(res.history), "best_epoch": res.best_epoch,
            "train_seconds": round(res.seconds, 1),
            "split": dataclasses.asdict(res.split) | {"train": len(res.split.train),
                                                      "val": len(res.split.val),
                                                      "test": len(res.split.test)}}


def authors_labels(k: str, trajs, segments, relabel: bool) -> list[int]:
    y = [0] * len(trajs)
    for a, b, label, _ in segments:
        for i in range(a, b):
            y[i] = label
    if not relabel:
        return y
    from nwnlib import ltl
    from nwnlib.nwn import SystemNet
    from nwnlib.replay import replay_one

    env = load("shopping_mall")
    net = SystemNet(env, MISSIONS[k], semantics="renew", guided=False)
    dfa = ltl.to_dfa(MISSIONS[k])
    out = []
    for i, t in enumerate(trajs):
        slowfast = any(a <= i < b and ("slow" in name or "fast" in name)
                       for a, b, _, name in segments)
        r = replay_one(net, t, i)  # observations under renew (the normal net may refuse a step)
        obs = list(r.observations)
        if r.first_illegal_step >= 0:  # the step the normal net refuses: a violation
            out.append(1)
            continue
        out.append(int(slowfast or not ltl.monitor(dfa, obs).satisfied))
    return out


def run_authors(k: str, args, relabel: bool) -> dict:
    train_file, test_file = DATA / f"Dataset{k}_noisy.txt", DATA / f"Testset{k}_noisy.txt"
    trajs = trajlog.read(train_file)
    tests = trajlog.read(test_file)
    y = authors_labels(k, trajs, authors.preset(f"ShoppingMall/Dataset{k}"), relabel)
    y_test = authors_labels(k, tests, authors.preset(f"ShoppingMall/Testset{k}"), relabel)
    tc = train.TrainConfig(epochs=args.epochs, seed=args.seed)
    res = train.fit(trajs, y, "paper", tc)
    held = train.evaluate(res, trajs, y)
    p = train.predict(res.model, tests, res.vocab)
    testset = train.metrics(y_test, p, res.threshold)
    idx_tr, idx_te = list(res.split.train), list(res.split.test)
    bag = BagOfTransitions(args.seed).fit([trajs[i] for i in idx_tr], [y[i] for i in idx_tr])
    return {"what": "relabelled" if relabel else "authors", "dataset": f"Dataset{k}_noisy",
            "labels_1": int(sum(y)), "n": len(y), "heldout": rounded(held),
            "testset": rounded(testset),
            "bag_heldout": rounded(train.metrics([y[i] for i in idx_te], bag.predict_proba(
                [trajs[i] for i in idx_te]), 0.5)),
            "epochs": len(res.history), "train_seconds": round(res.seconds, 1),
            "duplicates": res.split.duplicates, "conflicts": res.split.conflicts}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--what", default="generated,authors,relabelled")
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--datasets", default="1,2,3,4,5,6,7_1,7_2")
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--epochs", type=int, default=20)
    ap.add_argument("--out", type=Path, default=ROOT / "build" / "detection")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    print(f"machine: {platform.machine()}, python {platform.python_version()}", flush=True)
    jobs = []
    what = args.what.split(",")
    if "generated" in what:
        jobs += [(f"generated_{c}", lambda c=c: run_generated(c, args, args.out))
                 for c in args.cases.split(",")]
    if "authors" in what and DATA.is_dir():
        jobs += [(f"authors_{k}", lambda k=k: run_authors(k, args, False))
                 for k in args.datasets.split(",")]
    if "relabelled" in what and DATA.is_dir():
        jobs += [(f"relabelled_{k}", lambda k=k: run_authors(k, args, True))
                 for k in args.datasets.split(",") if k in MISSIONS]
    for name, job in jobs:
        path = args.out / f"{name}.json"
        if path.exists():
            continue
        t0 = time.perf_counter()
        result = job()
        result["wall_seconds"] = round(time.perf_counter() - t0, 1)
        trajlog.write_text_atomic(path, json.dumps(result, indent=2) + "\n")
        print(name, json.dumps({k: v for k, v in result.items() if k in (
            "model", "heldout", "testset", "monitor", "bag_of_transitions", "wall_seconds")}),
            flush=True)
    np.set_printoptions(precision=3)


if __name__ == "__main__":
    main()
