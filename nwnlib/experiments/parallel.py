"""Independent detector fits side by side (issue 20; the published files' fits of paper §IV-C).

A stage that trains several models on data it already holds hands them to :func:`fit_many`,
which runs them through joblib (``backend="loky"``: worker processes on this machine; the same
call runs on a Dask or Ray cluster inside ``joblib.parallel_backend``). Each fit keeps its own
``TrainConfig`` (seed, threads, device), so the models — and every table made from them — are
the same bytes with one worker or several: ``workers`` trades wall time only, and is left out
of DVC's parameters. Choose ``workers x train.threads <= cores``.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from ..data.trajlog import Trajectory
from ..detect.detector_params import TrainConfig

__all__ = ["FitTask", "fit_many"]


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


def fit_many(tasks: Sequence[FitTask], workers: int = 1, progress: bool = False) -> list:
    """The ``TrainResult`` of every task, in order; ``workers`` fits at a time (1: in this
    process, one after the other). With ``progress`` every fit reports its epochs under its
    label (:mod:`nwnlib.detect.progress`; a worker's lines interleave with the others').

    >>> fit_many([], workers=2)
    []
    """
    if workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers}")
    if workers == 1 or len(tasks) < 2:
        return [_fit(t, progress) for t in tasks]
    from joblib import Parallel, delayed

    threads = max(t.train.threads for t in tasks)
    if min(workers, len(tasks)) * threads > (os.cpu_count() or 1):
        warnings.warn(f"{min(workers, len(tasks))} workers x {threads} threads exceed the "
                      f"{os.cpu_count()} cores: oversubscribed fits run several times slower "
                      "(benchmarks/bench_parallel.py)", stacklevel=2)

    return Parallel(n_jobs=min(workers, len(tasks)), backend="loky")(
        delayed(_fit)(t, progress) for t in tasks)
