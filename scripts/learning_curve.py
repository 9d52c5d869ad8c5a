"""Learning curve of the detector on one case: is it limited by the data? (paper §IV-B's setup
with more runs than the paper's 2,000).

Generates ``--n`` runs of the case (``params.yaml``'s generator and seed, timed by the low-level
tables in ``--tables`` when given), splits them 80/10/10 as ``train.split`` does (seeded, by
content hash), and trains the ``params.yaml`` detector on label-balanced, seeded subsets of the
training split of growing size. Every size is validated (early stopping, threshold) and tested
on the same validation and test runs, so the sizes differ only in the training data. One JSON
line per size on stdout, and all of them in ``--out`` (written atomically).

    python scripts/learning_curve.py --case sequentiality [--n 8000] [--sizes 1600,3200,6400]
        [--family paper|team] [--layers 2,4] [--tables build/lowlevel] [--data DIR]
        [--scale full|smoke] [--backend loky|dask] [--scheduler ADDR] [--out FILE]

``--family team`` trains the team detector (``params.yaml``'s ``team``) instead of the paper's.
``--layers`` trains every size with each number of layers L (default: ``params.yaml``'s), so
depth and data can be told apart.

``--data DIR`` keeps the generated dataset there (and reuses it when it exists).

The fits are independent: they go through ``nwnlib.experiments.parallel.fit_many`` with
``params.yaml``'s ``parallel`` settings, ``parallel.workers`` at a time (fewer where
``workers x train.threads`` would exceed this machine's cores), on ``--backend`` (default:
``parallel.backend``; docs/cluster.md) and ``--scheduler`` (a Dask scheduler's address; it
implies ``--backend dask``). Each fit keeps ``train``'s seed and threads, so the rows are the
same for any workers and backend (but for ``seconds``: the fit's own wall time and its test's);
they are printed once every fit is done.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import random
import sys
import tempfile
import time
from pathlib import Path

from nwnlib import pipeline, train, trajlog
from nwnlib.detect import detectors
from nwnlib.experiments.parallel import FitTask, fit_many


def subsets(train_idx, y, sizes, seed: int) -> list[tuple[int, ...]]:
    """For each size, the first size/2 runs of each label of the seeded shuffle of ``train_idx``
    (so the subsets are nested and balanced)."""
    order = list(train_idx)
    random.Random(seed).shuffle(order)
    by_label = {lab: [i for i in order if y[i] == lab] for lab in (0, 1)}
    out = []
    for size in sizes:
        if size <= 0 or size % 2:
            raise ValueError(f"--sizes: expected positive even sizes, got {size}")
        half = size // 2
        if min(len(idx) for idx in by_label.values()) < half:
            raise ValueError(f"--sizes: {size} needs {half} training runs of each label, the "
                             f"split has {len(by_label[0])} normal and {len(by_label[1])} spurious")
        out.append(tuple(by_label[0][:half] + by_label[1][:half]))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--case", required=True)
    ap.add_argument("--n", type=int, default=8000, help="runs generated (half normal)")
    ap.add_argument("--sizes", default="1600,3200,6400", help="training-set sizes, comma-separated")
    ap.add_argument("--family", default="paper", choices=list(pipeline.FAMILIES),
                    help="the detector: the paper's (default) or the team detector")
    ap.add_argument("--layers", help="numbers of layers, comma-separated (default: params')")
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--scale", default="full", choices=["full", "smoke"])
    ap.add_argument("--tables", help="low-level duration tables (the lowlevel stage's build/lowlevel)")
    ap.add_argument("--data", help="where the generated dataset is kept (reused when present)")
    ap.add_argument("--backend", choices=["loky", "dask"],
                    help="where the fits run (default: params.yaml's parallel.backend)")
    ap.add_argument("--scheduler", metavar="ADDR",
                    help="a Dask scheduler, tcp://host:8786 (default: parallel.scheduler)")
    ap.add_argument("--out", help="JSON file of all sizes")
    a = ap.parse_args(argv)
    try:
        sizes = [int(s) for s in a.sizes.split(",")]
    except ValueError:
        raise ValueError(f"--sizes: expected comma-separated integers, got {a.sizes!r}") from None
    p = pipeline.load(a.params, a.scale)
    try:
        base = pipeline.family_config(p, a.family)
        layers = [int(v) for v in a.layers.split(",")] if a.layers else [base.layers]
    except ValueError:
        raise ValueError(f"--layers: expected comma-separated integers, got {a.layers!r}") from None
    if min(layers) < 1:
        raise ValueError(f"--layers: expected numbers >= 1, got {a.layers!r}")
    p = dataclasses.replace(p, cases=dataclasses.replace(p.cases, n=a.n))
    scheduler = p.parallel.scheduler if a.scheduler is None else a.scheduler
    try:
        par = dataclasses.replace(p.parallel, scheduler=scheduler, backend=a.backend or (
            "dask" if a.scheduler else p.parallel.backend))
    except ValueError as exc:
        raise ValueError(f"--backend/--scheduler: {exc}") from None
    workers = max(1, min(par.workers, (os.cpu_count() or 1) // p.train.threads))
    data_dir = Path(a.data) if a.data else Path(tempfile.mkdtemp(prefix="nwn-curve-"))
    if not (data_dir / "labels.csv").exists():
        if a.tables:
            pipeline.generate_case(p, a.case, a.tables, data_dir)
        else:
            from nwnlib.data.generate import generate

            generate(a.case, a.n, p.seed, p.environment.name, p.generator).write(data_dir)
    data = trajlog.read_dataset(data_dir)
    if len(data.trajectories) != a.n:
        raise ValueError(f"{data_dir}: holds {len(data.trajectories)} runs, --n is {a.n}")
    t, y = data.trajectories, data.y
    s = train.split(t, y, p.train.seed, p.train.val_fraction, p.train.test_fraction)
    rows = []
    runs = [(size, sub, L) for size, sub in zip(sizes, subsets(s.train, y, sizes, p.seed), strict=True)
            for L in layers]
    tasks = [FitTask(t, y, dataclasses.replace(base, layers=L), p.train,
                     f"{a.case} n_train={size} L={L}", train.Split(sub, s.val, s.test))
             for size, sub, L in runs]
    fitted = fit_many(tasks, workers, False, par.backend, par.scheduler)
    for (size, _, L), r in zip(runs, fitted, strict=True):
        t0 = time.perf_counter()
        p_test = detectors.trained(r).predict([t[i] for i in s.test])
        m = train.metrics([y[i] for i in s.test], p_test, r.threshold)
        best = r.history[r.best_epoch - 1]
        rows.append({"case": a.case, "family": a.family, "n": a.n, "n_train": size, "layers": L,
                     "val_n": len(s.val),
                     "test_n": len(s.test), "best_epoch": r.best_epoch, "epochs": len(r.history),
                     "val_loss": round(best["val_loss"], 4),
                     "test": pipeline.rounded(m),
                     "seconds": round(r.seconds + time.perf_counter() - t0, 1)})
        print(json.dumps(rows[-1]), flush=True)
    if a.out:
        trajlog.write_text_atomic(a.out, json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
