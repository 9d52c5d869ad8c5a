"""The pipeline's stages as DVC sees them (docs/design.md §9, issues 20 and 29): which ones a
``dvc repro`` will run (:func:`plan`, :func:`survey`: DVC's order, what each waits for, its
metrics files and parameters), the threads each stage's fits take (:func:`stage_threads`), and
how long each is expected to take (:func:`expected_seconds`).

The expected seconds of a stage are what it took on this machine the last time it finished at
the same ``scale`` (:data:`TIMES_FILE`, written as stages end), else an estimate from the
committed metrics it writes (the fit and search seconds recorded in ``figures/metrics``, on the
machine that last ran it, plus :data:`STAGE_OVERHEAD`). :mod:`nwnlib.experiments.reproduce` runs
the stages one at a time, :mod:`nwnlib.experiments.jobs` side by side.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import sys
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from ..base.files import write_text_atomic

__all__ = ["KERNEL_NOISE", "PACE_PRIOR", "RUNNING", "STAGE_OVERHEAD", "Survey", "TIMES_FILE",
           "cores", "dvc_executable", "expected_seconds", "plan", "read_times", "recorded_seconds",
           "save_times", "scale_of", "stage_threads", "stage_times", "survey", "pace"]

STAGE_OVERHEAD = 20.0   # s: a kernel's start, imports and I/O of a stage (estimate)
PACE_PRIOR = 300.0      # s: how much of the plan the pace of finished stages must outweigh
SECONDS_KEYS = ("train_seconds", "train_seconds_here", "seconds")   # fits and searches
RUNNING = re.compile(r"^Running stage '([^']+)':")
TIMES_FILE = Path("build") / "stage_seconds.json"
# every notebook kernel prints it once (ipykernel on a local TCP socket); not shown
KERNEL_NOISE = "[IPKernelApp] WARNING | Kernel is running over TCP without encryption"


def plan(root: str | Path = ".", force: bool = False) -> list[str]:
    """The stages a plain ``dvc repro`` in ``root`` will run, in its order: those that changed
    against ``dvc.lock`` (a dependency, parameter, command or output) and those downstream of
    them (their inputs are about to change); with ``force`` every stage. An upper bound: a stage
    whose lost outputs DVC can check out of its cache, or whose new inputs turn out the same
    bytes, is not run again. ``dvc repro --dry`` cannot tell on a fresh clone: it stops at the
    first dependency an earlier stage has yet to write.
    """
    return survey(root, force).plan


@dataclass(frozen=True)
class Survey:
    """One look at a pipeline: :func:`plan`'s stages, what each planned stage waits for (the
    planned stages it reads, directly or through others), every stage's metrics files and
    the ``params.yaml`` keys it lists."""

    plan: list[str]
    after: dict[str, set[str]]
    metrics: dict[str, list[str]]
    params: dict[str, list[str]]


def survey(root: str | Path = ".", force: bool = False) -> Survey:
    """The :class:`Survey` of the pipeline in ``root``. No ``dvc.yaml`` there, or one DVC
    cannot read: an error naming it (and the line)."""
    from dvc.dvcfile import PROJECT_FILE
    from dvc.exceptions import DvcException

    if not (Path(root) / PROJECT_FILE).is_file():
        raise FileNotFoundError(f"{Path(root) / PROJECT_FILE}: no pipeline there (run nwn "
                                "reproduce in the repository, or give --root)")
    try:
        return _survey_dvc(root, force)
    except DvcException as exc:   # DVC names the file; its cause holds the line
        cause = f": {exc.__cause__}" if exc.__cause__ else ""
        raise RuntimeError(f"{Path(root) / PROJECT_FILE}: {exc}{cause}") from exc


def _survey_dvc(root: str | Path, force: bool) -> Survey:
    import networkx as nx
    from dvc.dependency.param import ParamsDependency
    from dvc.dvcfile import PROJECT_FILE
    from dvc.repo import Repo
    from dvc.repo.reproduce import collect_stages, get_active_graph, plan_repro

    # DVC's API resolves paths against the working directory, as its command line does
    with contextlib.chdir(root), Repo(".") as repo, repo.lock:
        graph = get_active_graph(repo.index.graph)   # edges: a stage -> the stages it reads
        planned: list = []
        for stage in plan_repro(graph, collect_stages(repo, [PROJECT_FILE])):   # upstream first
            if force or any(d in planned for d in graph.successors(stage)) or stage.changed():
                planned.append(stage)
        after = {st.name: {d.name for d in nx.descendants(graph, st) if d in planned}
                 for st in planned}
        metrics = {st.name: [o.def_path for o in st.outs if o.metric] for st in repo.index.stages}
        params = {st.name: [k for d in st.deps if isinstance(d, ParamsDependency)
                            for k in (d.params or [])] for st in repo.index.stages}
        # names as DVC prints them: train@case
        return Survey([st.name for st in planned], after, metrics, params)


def stage_threads(params_of: dict[str, list[str]], root: str | Path = ".") -> dict[str, int]:
    """The threads each stage's fits take, from the ``params.yaml`` keys it lists: a stage
    that lists ``train`` (or ``train.threads``) fits on ``train.threads`` (``smoke.threads`` at
    smoke scale), one that lists ``parallel.threads`` runs ``parallel.workers`` fits of that many
    threads side by side; any other stage counts one. A ``params.yaml`` that does not load counts
    every stage one (the stages themselves then say what is wrong with it).

    >>> stage_threads({"train@a": ["scale", "train"], "mine@a": ["train.seed"]}, "/nowhere")
    {'train@a': 1, 'mine@a': 1}
    """
    from .config import load_params, scaled

    try:
        params = scaled(load_params(Path(root) / "params.yaml"))
    except (OSError, ValueError):
        return dict.fromkeys(params_of, 1)
    out = {}
    for stage, keys in params_of.items():
        n = 1
        if "train" in keys or "train.threads" in keys:
            n = params.train.threads
        if "parallel.threads" in keys:
            n = max(n, params.parallel.workers * params.parallel.threads)
        out[stage] = n
    return out


def recorded_seconds(metrics: Any) -> float:
    """The sum of the fit and search seconds (:data:`SECONDS_KEYS`) anywhere in a metrics
    document.

    >>> recorded_seconds({"train_seconds": 90.5, "rows": [{"seconds": 2}, {"n": 7}]})
    92.5
    """
    if isinstance(metrics, dict):
        return sum(float(v) if k in SECONDS_KEYS and isinstance(v, (int, float))
                   else recorded_seconds(v) for k, v in metrics.items())
    if isinstance(metrics, list):
        return sum(recorded_seconds(v) for v in metrics)
    return 0.0


def expected_seconds(stages: Iterable[str], metrics_of: dict[str, list[str]],
                     measured: dict[str, float], root: Path) -> dict[str, float]:
    """Each stage's expected seconds: ``measured`` here before, else :data:`STAGE_OVERHEAD`
    plus :func:`recorded_seconds` of its metrics files (``metrics_of``, paths under ``root``;
    a missing or unreadable file counts 0). A file whose ``runtime`` records only fits run side
    by side (``side_by_side`` and no ``threads`` of its own) counts its seconds divided by
    their ``workers``.

    >>> expected_seconds(["a", "b"], {"b": []}, {"a": 12.0}, Path("."))
    {'a': 12.0, 'b': 20.0}
    """
    out = {}
    for s in stages:
        if s in measured:
            out[s] = measured[s]
            continue
        total = STAGE_OVERHEAD
        for f in metrics_of.get(s, []):
            try:
                metrics = json.loads((root / f).read_text())
            except (OSError, ValueError):
                continue
            runtime = metrics.get("runtime") if isinstance(metrics, dict) else None
            at_once = 1
            if isinstance(runtime, dict) and "threads" not in runtime:
                at_once = max(int((runtime.get("side_by_side") or {}).get("workers", 1)), 1)
            total += recorded_seconds(metrics) / at_once
        out[s] = total
    return out


def stage_times(root: Path) -> tuple[dict[str, dict[str, float]], dict[str, float]]:
    """:data:`TIMES_FILE`'s contents under ``root`` and this scale's part of them (a run adds the
    stages it finishes there, and :func:`save_times` writes it back)."""
    times = read_times(root / TIMES_FILE)
    return times, times.setdefault(scale_of(root), {})


def save_times(root: Path, times: dict[str, dict[str, float]]) -> None:
    """Write :func:`stage_times`'s contents back to :data:`TIMES_FILE` (atomically)."""
    path = root / TIMES_FILE
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(path, json.dumps(times, indent=1, sort_keys=True) + "\n")


def pace(finished: dict[str, float], expected: dict[str, float],
         prior: float = PACE_PRIOR) -> float:
    """How much longer than expected the finished stages took, the plan counting as ``prior``
    seconds of stages on time (so that a few short stages do not swing it); stages without an
    expectation do not count.

    >>> pace({"a": 60.0}, {"a": 40.0, "b": 40.0})   # (60 + 300) / (40 + 300)
    1.0588235294117647
    """
    done = [s for s in finished if s in expected]
    base = sum(expected[s] for s in done) + prior
    return (sum(finished[s] for s in done) + prior) / base if base > 0 else 1.0


def dvc_executable() -> str:
    """The environment's ``dvc`` (beside this Python), else the one on ``PATH``."""
    here = Path(sys.executable).parent / "dvc"
    return str(here) if here.exists() else "dvc"


def read_times(path: Path) -> dict[str, dict[str, float]]:
    """``{scale: {stage: seconds}}`` from :data:`TIMES_FILE` (empty when absent or unreadable:
    it is only an estimate)."""
    try:
        return {str(scale): {str(k): float(v) for k, v in stages.items()}
                for scale, stages in json.loads(path.read_text()).items()}
    except (OSError, ValueError, AttributeError):
        return {}


def scale_of(root: Path) -> str:
    """``root``'s ``params.yaml`` ``scale`` (``full`` where it cannot be read: an estimate's key)."""
    try:
        return str(yaml.safe_load((root / "params.yaml").read_text()).get("scale", "full"))
    except (OSError, yaml.YAMLError, AttributeError):
        return "full"


def cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:   # not Linux
        return os.cpu_count() or 1
