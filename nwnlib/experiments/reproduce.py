"""``make reproduce``: ``dvc repro`` that says what runs and how far it is (DESIGN.md §9, issue 20).

Before the first stage it lists the stages DVC will run (:func:`plan`: a stage whose
dependencies, parameters and outputs match ``dvc.lock`` is skipped, so an interrupted run
resumes at its first unfinished stage) with their expected seconds. While DVC runs, its output
and the notebooks' (papermill ``--log-output``: cells, and every fit's epochs from
:mod:`nwnlib.detect.progress`) pass through, and each stage starts with a line
``[k/N] stage | elapsed | about T left`` (ipykernel's warning that a kernel runs over a local TCP
socket, printed once per notebook, is left out).

The expected seconds of a stage are what it took on this machine the last time it finished at
the same ``scale`` (``build/stage_seconds.json``, written as stages end), else an estimate from
the committed metrics it writes (the fit and search seconds recorded in ``figures/metrics``, on
the machine that last ran it, plus :data:`STAGE_OVERHEAD`). The time left is the remaining stages' expected
seconds, rescaled by how the stages done so far compared with theirs.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import subprocess
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any, TextIO

import yaml

from ..data.trajlog import write_text_atomic
from ..detect.progress import duration

__all__ = ["STAGE_OVERHEAD", "Progress", "expected_seconds", "plan", "recorded_seconds", "run"]

STAGE_OVERHEAD = 20.0   # s: a kernel's start, imports and I/O of a stage (estimate)
PACE_PRIOR = 300.0      # s: how much of the plan the pace of finished stages must outweigh
SECONDS_KEYS = ("train_seconds", "train_seconds_here", "seconds")   # fits and searches
RUNNING = re.compile(r"^Running stage '([^']+)':")
LOCKED = re.compile(r"^Updating lock file")
TIMES_FILE = Path("build") / "stage_seconds.json"
# every notebook kernel prints it once (ipykernel on a local TCP socket); not shown
KERNEL_NOISE = "[IPKernelApp] WARNING | Kernel is running over TCP without encryption"


def plan(root: str | Path = ".") -> list[str]:
    """The stages a plain ``dvc repro`` in ``root`` will run, in its order: those that changed
    against ``dvc.lock`` (a dependency, parameter, command or output) and those downstream of
    them (their inputs are about to change). An upper bound: a stage whose lost outputs DVC can
    check out of its cache, or whose new inputs turn out the same bytes, is not run again.
    ``dvc repro --dry`` cannot tell on a fresh clone: it stops at the first dependency an
    earlier stage has yet to write.
    """
    return _survey(root)[0]


def _survey(root: str | Path) -> tuple[list[str], dict[str, list[str]]]:
    """:func:`plan`'s stages and every stage's metrics files, from one look at the repository.
    No ``dvc.yaml`` in ``root``, or one DVC cannot read: an error naming it (and the line)."""
    from dvc.dvcfile import PROJECT_FILE
    from dvc.exceptions import DvcException

    if not (Path(root) / PROJECT_FILE).is_file():
        raise FileNotFoundError(f"{Path(root) / PROJECT_FILE}: no pipeline there (run nwn "
                                "reproduce in the repository, or give --root)")
    try:
        return _survey_dvc(root)
    except DvcException as exc:   # DVC names the file; its cause holds the line
        cause = f": {exc.__cause__}" if exc.__cause__ else ""
        raise RuntimeError(f"{Path(root) / PROJECT_FILE}: {exc}{cause}") from exc


def _survey_dvc(root: str | Path) -> tuple[list[str], dict[str, list[str]]]:
    from dvc.dvcfile import PROJECT_FILE
    from dvc.repo import Repo
    from dvc.repo.reproduce import collect_stages, get_active_graph, plan_repro

    # DVC's API resolves paths against the working directory, as its command line does
    with contextlib.chdir(root), Repo(".") as repo, repo.lock:
        graph = get_active_graph(repo.index.graph)   # edges: a stage -> the stages it reads
        planned: list = []
        for stage in plan_repro(graph, collect_stages(repo, [PROJECT_FILE])):   # upstream first
            if any(d in planned for d in graph.successors(stage)) or stage.changed():
                planned.append(stage)
        metrics = {st.name: [o.def_path for o in st.outs if o.metric] for st in repo.index.stages}
        return [st.name for st in planned], metrics   # names as DVC prints them: train@case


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
    a missing or unreadable file counts 0).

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
                total += recorded_seconds(json.loads((root / f).read_text()))
            except (OSError, ValueError):
                pass
        out[s] = total
    return out


class Progress:
    """The stage lines of one ``dvc repro``: feed it DVC's output lines (:meth:`line`); it
    returns the text to show for each.

    >>> now = iter([0.0, 0.0, 60.0, 60.0]).__next__
    >>> p = Progress(["a", "b"], {"a": 40.0, "b": 40.0}, clock=now)
    >>> print(p.header(), end="")
    2 stages to run, expected about 80 s (a 40 s, b 40 s)
    >>> print(p.line("Running stage 'a':"), end="")
    [1/2] a | 0 s elapsed | about 80 s left
    Running stage 'a':
    >>> p.line("Updating lock file 'dvc.lock'")   # a took 60 s for 40: pace (60 + 300) / (40 + 300)
    "Updating lock file 'dvc.lock'\\n"
    >>> print(p.line("Running stage 'b':"), end="")
    [2/2] b | 60 s elapsed | about 42 s left
    Running stage 'b':
    >>> p.finished
    {'a': 60.0}
    """

    def __init__(self, plan: Sequence[str], expected: dict[str, float],
                 clock: Callable[[], float] = time.perf_counter):
        self.plan, self.expected, self.clock = list(plan), expected, clock
        self.t0, self.current, self.started = clock(), None, 0.0
        self.finished: dict[str, float] = {}

    def header(self, planned: bool = True) -> str:
        """What will run; ``planned``: whether :attr:`plan` is the plan (else DVC decides)."""
        if not planned:
            return "dvc repro with options: DVC decides which stages run\n"
        if not self.plan:
            return "every stage is up to date: nothing to run\n"
        each = ", ".join(f"{s} {duration(self.expected[s])}" for s in self.plan)
        total = sum(self.expected[s] for s in self.plan)
        return (f"{len(self.plan)} stages to run, expected about {duration(total)} ({each})\n")

    def left(self) -> float:
        """Expected seconds of the stages not finished, rescaled by the finished ones' pace
        (the plan counting as :data:`PACE_PRIOR` seconds of stages on time, so that a few short
        stages do not swing it)."""
        done_expected = sum(self.expected.get(s, 0.0) for s in self.finished)
        done = sum(self.finished[s] for s in self.finished if s in self.expected)
        pace = (done + PACE_PRIOR) / (done_expected + PACE_PRIOR)
        return pace * sum(self.expected.get(s, 0.0) for s in self.plan if s not in self.finished)

    def line(self, text: str) -> str:
        text = text.rstrip("\n")
        if m := RUNNING.match(text):
            self.current, self.started = m.group(1), self.clock()
            elapsed = f"{duration(self.started - self.t0)} elapsed"
            if self.current not in self.plan:   # no plan (DVC's options) or one DVC added
                return f"[?] {self.current} | {elapsed}\n{text}\n"
            return (f"[{self.plan.index(self.current) + 1}/{len(self.plan)}] {self.current} | "
                    f"{elapsed} | about {duration(self.left())} left\n{text}\n")
        if LOCKED.match(text) and self.current is not None:
            self.finished[self.current] = round(self.clock() - self.started, 1)
            self.current = None
        return text + "\n"


def _dvc() -> str:
    here = Path(sys.executable).parent / "dvc"
    return str(here) if here.exists() else "dvc"


def _read_times(path: Path) -> dict[str, dict[str, float]]:
    """``{scale: {stage: seconds}}`` from :data:`TIMES_FILE` (empty when absent or unreadable:
    it is only an estimate)."""
    try:
        return {str(scale): {str(k): float(v) for k, v in stages.items()}
                for scale, stages in json.loads(path.read_text()).items()}
    except (OSError, ValueError, AttributeError):
        return {}


def _scale(root: Path) -> str:
    try:
        return str(yaml.safe_load((root / "params.yaml").read_text()).get("scale", "full"))
    except (OSError, yaml.YAMLError, AttributeError):
        return "full"


def run(args: Sequence[str] = (), root: str | Path = ".", out: TextIO | None = None,
        command: Sequence[str] | None = None) -> int:
    """Run ``dvc repro ARGS`` in ``root`` with the stage lines; returns DVC's exit status.
    ``command`` replaces ``dvc repro`` (tests)."""
    root, out = Path(root), out or sys.stdout
    env = {**os.environ, "PYTHONUNBUFFERED": "1", "DVC_NO_ANALYTICS": "1"}
    planned = command is None and not args
    # else a stage named or DVC's options: DVC decides, the stage lines say "[?]"
    stages, metrics_of = _survey(root) if planned else ([], {})
    dvc = list(command) if command is not None else [_dvc(), "repro", *args]
    times_path, scale = root / TIMES_FILE, _scale(root)
    times = _read_times(times_path)
    measured = times.setdefault(scale, {})
    progress = Progress(stages, expected_seconds(stages, metrics_of, measured, root))
    out.write(progress.header(planned))
    out.flush()
    proc = subprocess.Popen(dvc, cwd=root, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, bufsize=1)
    saved = 0

    def show(lines) -> None:
        nonlocal saved
        for text in lines:
            if text.startswith(KERNEL_NOISE):
                continue
            out.write(progress.line(text))
            out.flush()
            if len(progress.finished) > saved:   # a stage ended: keep its seconds for next time
                saved = len(progress.finished)
                measured.update(progress.finished)
                times_path.parent.mkdir(parents=True, exist_ok=True)
                write_text_atomic(times_path, json.dumps(times, indent=1, sort_keys=True) + "\n")

    try:
        show(proc.stdout)
        rc = proc.wait()
    except KeyboardInterrupt:   # DVC got the same Ctrl-C: let it stop the stage and say so
        show(proc.stdout)
        rc = proc.wait() or 130
    left = [s for s in stages if s not in progress.finished]
    total = duration(progress.clock() - progress.t0)
    if rc == 0:
        out.write(f"done in {total}: {len(progress.finished)} stages run\n")
    else:
        out.write(f"stopped after {total} (exit {rc}); {len(progress.finished)} stages finished. "
                  f"Run it again to resume: {len(left)} stages left"
                  f"{' from ' + left[0] if left else ''}\n")
    out.flush()
    return rc
