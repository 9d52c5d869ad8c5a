"""Independent detector fits side by side (issue 20; the published files' fits of paper §IV-C).

A stage that trains several models on data it already holds hands them to :func:`fit_many`,
which runs them through joblib (``backend="loky"``: worker processes on this machine) or on a
Dask cluster (``backend="dask"``, issue 29: a ``LocalCluster`` it starts here, or the scheduler
at ``scheduler``; docs/cluster.md). Each fit keeps its own ``TrainConfig`` (seed, threads,
device), so the models — and every table made from them — are the same bytes with one worker or
several, and with either backend: ``workers``, ``backend`` and ``scheduler`` trade wall time
only, and are left out of DVC's parameters. Choose ``workers x train.threads <= cores``.
"""

from __future__ import annotations

import logging
import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from ..data.trajlog import Trajectory
from ..detect.detector_params import TrainConfig
from .config import BACKENDS  # where fit_many runs the fits: loky processes, a Dask cluster

__all__ = ["BACKENDS", "FitTask", "fit_many"]


#: seconds :func:`fit_many` waits for a Dask scheduler to answer before it gives up
CONNECT_TIMEOUT_S = 10.0

#: Dask's nanny sets ``MALLOC_TRIM_THRESHOLD_`` in the workers it spawns, which turns off glibc's
#: adaptive mmap threshold: a fit there ran 1.4x slower (docs/benchmarks.md). The LocalCluster's
#: workers go without it (for a cluster's, docs/cluster.md); the bytes do not depend on it.
_LOCAL_WORKERS = {"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}


@dataclass(frozen=True)
class FitTask:
    """One fit: its runs, labels, detector configuration (``detectors.fit``'s) and training;
    ``split`` fixes its split (else ``train.split`` of the training seed and fractions);
    ``label`` names it in the progress lines."""

    trajectories: Sequence[Trajectory]
    y: Sequence[int]
    config: Any
    train: TrainConfig
    label: str = "fit"
    split: Any = None


def _fit(task: FitTask, progress: bool):
    from ..detect import detectors

    return detectors.fit(task.trajectories, task.y, task.config, task.train, task.split,
                         progress=progress and task.label)


def _warn_oversubscribed(tasks: Sequence[FitTask], workers: int) -> None:
    threads = max(t.train.threads for t in tasks)
    if min(workers, len(tasks)) * threads > (os.cpu_count() or 1):
        warnings.warn(f"{min(workers, len(tasks))} workers x {threads} threads exceed the "
                      f"{os.cpu_count()} cores: oversubscribed fits run several times slower "
                      "(benchmarks/bench_parallel.py)", stacklevel=3)


def fit_many(tasks: Sequence[FitTask], workers: int = 1, progress: bool = False,
             backend: str = "loky", scheduler: str = "") -> list:
    """The ``TrainResult`` of every task, in order. With ``progress`` every fit reports its
    epochs under its label (:mod:`nwnlib.detect.progress`; a worker's lines interleave with the
    others', and a remote Dask worker prints them in its own log).

    ``backend="loky"``: ``workers`` fits at a time in joblib's worker processes (1: in this
    process, one after the other). ``backend="dask"`` without ``scheduler``: the same on a
    ``dask.distributed.LocalCluster`` of ``workers`` processes of one thread each, started and
    closed here (1 worker, or a single task: in this process). ``backend="dask"`` with
    ``scheduler`` (an address such as ``tcp://host:8786``): every fit is sent to that cluster,
    which runs one at a time on each of its workers (of one thread each: a worker of more is
    refused); ``workers`` is then only checked (at least 1), it neither caps nor sizes anything.
    A fit's exception is raised here; an unreachable scheduler is a ``ValueError`` naming it.

    >>> fit_many([], workers=2)
    []
    >>> fit_many([], backend="ray")
    Traceback (most recent call last):
    ...
    ValueError: backend must be one of loky, dask, got 'ray'
    """
    if workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers}")
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if scheduler and backend != "dask":
        raise ValueError(f"a scheduler ({scheduler!r}) needs backend 'dask', got {backend!r}")
    if not tasks:
        return []
    if backend == "dask" and scheduler:
        return _on_dask(tasks, progress, scheduler=scheduler)
    if workers == 1 or len(tasks) < 2:
        return [_fit(t, progress) for t in tasks]
    _warn_oversubscribed(tasks, workers)
    if backend == "dask":
        return _on_dask(tasks, progress, workers=min(workers, len(tasks)))
    from joblib import Parallel, delayed

    return Parallel(n_jobs=min(workers, len(tasks)), backend="loky")(
        delayed(_fit)(t, progress) for t in tasks)


def _on_dask(tasks: Sequence[FitTask], progress: bool, scheduler: str = "",
             workers: int = 1) -> list:
    """The fits on a ``dask.distributed.Client``: to ``scheduler``, else to a quiet
    ``LocalCluster`` of ``workers`` one-thread processes (no dashboard, its scheduler's HTTP
    server on a free port of 127.0.0.1, no memory limit: loky has none either, no
    ``MALLOC_TRIM_THRESHOLD_``), closed on the way out. A worker of several threads is refused:
    a fit seeds torch and sets its threads process-wide, so two fits side by side in one process
    would not be the bytes of one alone (a worker that joins after the check is not seen)."""
    from contextlib import ExitStack

    import dask
    from dask.distributed import Client, LocalCluster

    with ExitStack() as stack:
        if scheduler:
            try:
                client = stack.enter_context(Client(scheduler, timeout=CONNECT_TIMEOUT_S,
                                                    set_as_default=False))
            except ValueError as exc:   # no protocol://host:port
                raise ValueError(f"{scheduler!r} is not a Dask scheduler address "
                                 f"(parallel.scheduler): {exc}") from None
            except (OSError, TimeoutError) as exc:
                raise ValueError(f"cannot reach the Dask scheduler at {scheduler!r} "
                                 f"(parallel.scheduler) within {CONNECT_TIMEOUT_S:g} s: "
                                 f"{exc}") from None
            many = sorted(w for w, n in client.nthreads().items() if n > 1)
            if many:   # torch's seed and threads are a process's: two fits in one would mix them
                raise ValueError(f"the Dask workers {', '.join(many)} of {scheduler!r} run several "
                                 "threads: the fits need one thread per worker process (dask "
                                 "worker --nthreads 1; docs/cluster.md)")
        else:
            with dask.config.set(_LOCAL_WORKERS):   # read when the nannies start
                cluster = stack.enter_context(LocalCluster(
                    n_workers=workers, threads_per_worker=1, processes=True, memory_limit=0,
                    silence_logs=logging.CRITICAL, dashboard_address=None,   # no shutdown noise
                    scheduler_kwargs={"dashboard_address": "127.0.0.1:0"}))   # not 8787: no clash
            client = stack.enter_context(Client(cluster, set_as_default=False))
        futures = client.map(_fit, list(tasks), [progress] * len(tasks), pure=False)
        return client.gather(futures)
