"""Fits per hour with one worker and with two (issue 20: ``nwnlib.experiments.parallel``).

The same ``--fits`` independent fits (the paper's detector on ``--n`` runs of one case, each its
own seed, ``--threads`` threads each, at most ``--epochs`` epochs) run one after the other
(``workers=1``) and then two at a time (``workers=2``, joblib's loky processes); both runs' models
are hashed to show they are the same bytes. Goal: two workers on 2 cores at least 1.3x the fits
per hour of one (with one thread per fit; two workers of two threads would oversubscribe).

``--backend dask`` (issue 29) runs the two at a time on a ``dask.distributed.LocalCluster`` of two
one-thread worker processes (its start and close counted in the wall time), or, with
``--scheduler ADDR``, on the cluster of that scheduler (the row ``cluster``: as many at a time as
its workers' threads); the one-worker row runs in this process as before.

    python benchmarks/bench_parallel.py [--case forbidden_zone] [--n 1000] [--fits 4]
                                        [--epochs 5] [--threads 1] [--backend loky|dask]
                                        [--scheduler tcp://host:8786]
"""

from __future__ import annotations

import argparse
import hashlib
import os
import platform
import time
import warnings

import torch
from _machine import cpu_model, print_totals, table

from nwnlib.data.generate import generate
from nwnlib.detect.detector_params import TrainConfig
from nwnlib.experiments.parallel import BACKENDS, FitTask, fit_many


def digest(results) -> str:
    h = hashlib.sha256()
    for r in results:
        for v in r.model.state_dict().values():
            h.update(v.numpy().tobytes())
        h.update(repr((r.threshold, r.history)).encode())
    return h.hexdigest()[:16]


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="forbidden_zone")
    ap.add_argument("--n", type=int, default=1000, help="runs per fit")
    ap.add_argument("--fits", type=int, default=4)
    ap.add_argument("--epochs", type=int, default=5, help="at most (early stopping may end sooner)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads per fit")
    ap.add_argument("--backend", choices=BACKENDS, default="loky",
                    help="where the two at a time run: joblib's loky processes or Dask")
    ap.add_argument("--scheduler", default="", metavar="ADDR",
                    help="with --backend dask: that scheduler's cluster (default: a LocalCluster)")
    args = ap.parse_args(argv)
    if args.scheduler and args.backend != "dask":
        ap.error("--scheduler needs --backend dask")
    t_all, c_all = time.perf_counter(), time.process_time()
    print(f"machine: {cpu_model()}, {os.cpu_count()} cores, python {platform.python_version()}, "
          f"torch {torch.__version__}, load average {os.getloadavg()[0]:.2f} at start")
    d = generate(args.case, args.n, seed=0)
    y = [int(r["label"]) for r in d.labels]
    tasks = [FitTask(d.trajectories, y, "paper",
                     TrainConfig(epochs=args.epochs, seed=s, threads=args.threads, device="cpu"))
             for s in range(args.fits)]
    rows, base = [], None
    for workers in (1, 2):
        t0 = time.perf_counter()
        with warnings.catch_warnings():   # the oversubscribed case is measured on purpose
            warnings.simplefilter("ignore")
            results = fit_many(tasks, workers, backend=args.backend,
                               scheduler=args.scheduler if workers > 1 else "")
        wall = time.perf_counter() - t0
        per_hour = len(tasks) * 3600 / wall
        base = base or per_hour
        name = "cluster" if args.scheduler and workers > 1 else str(workers)
        rows.append([name, f"{wall:.1f}", f"{per_hour:.0f}", f"{per_hour / base:.2f}",
                     str(sum(len(r.history) for r in results)), digest(results)])
    where = (f"Dask scheduler {args.scheduler}" if args.scheduler else
             "Dask LocalCluster" if args.backend == "dask" else "loky")
    print(f"\n## {args.fits} fits of the paper detector, {args.case}, n={args.n}, "
          f"<= {args.epochs} epochs, {args.threads} thread(s) per fit, workers on {where}\n")
    table(["workers", "wall s", "fits per hour", "ratio to 1 worker (goal >= 1.3)", "epochs",
           "models sha256"], rows)
    print()
    print_totals(t_all, c_all)


if __name__ == "__main__":
    main()
