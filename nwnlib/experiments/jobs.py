"""Stages side by side: which stages of a plan run together, and running them (issue 29).

``nwn reproduce -j N`` (:mod:`nwnlib.experiments.reproduce`) hands this module the plan of
``dvc repro`` (its stages in DVC's order), what each one waits for (the planned stages it reads,
directly or not), each one's threads and expected seconds. :func:`schedule` lays the plan out as
the runner will take it, and :class:`Jobs` runs it: whenever a stage ends it starts, in plan
order, every stage whose inputs are done that fits — at most ``jobs`` stages at once and their
threads within the ``cores`` (a stage always starts when nothing runs, however many threads it
asks). A stage's threads are what its parameters give its fits (``train.threads``, the
``parallel`` workers times their threads): they round the fits' matmuls, so they are not the
runner's to change, and the bytes stay those of a one-at-a-time ``dvc repro``.

Each stage runs as its own ``dvc repro --single-item STAGE``: DVC releases its repository lock
while a stage's command runs and takes it again to record the stage, so side by side stages
leave ``dvc.lock``, the cache and the run cache exactly as one ``dvc repro`` does.
"""

from __future__ import annotations

import contextlib
import os
import queue
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

from ..detect.progress import duration
from .restore import before_run, restore
from .stages import (
    KERNEL_NOISE,
    PACE_PRIOR,
    RUNNING,
    cores,
    dvc_executable,
    expected_seconds,
    pace,
    plan,
    save_times,
    stage_threads,
    stage_times,
    survey,
)

__all__ = ["Jobs", "Slot", "Timeline", "fits", "run_jobs", "schedule", "timeline"]


@dataclass(frozen=True)
class Slot:
    """One stage in a :func:`schedule`: when it starts and ends (seconds from the start)."""

    stage: str
    start: float
    end: float


def fits(stage: str, threads: Mapping[str, int], running: Sequence[str], jobs: int,
         cores: int) -> bool:
    """Whether ``stage`` may start beside ``running``: fewer than ``jobs`` run and their threads
    and its own stay within ``cores``; nothing running, it always may.

    >>> fits("b", {"a": 1, "b": 2}, ["a"], jobs=2, cores=2)
    False
    >>> fits("b", {"a": 1, "b": 2}, [], jobs=2, cores=2)
    True
    """
    if not running:
        return True
    used = sum(threads.get(s, 1) for s in running)
    return len(running) < jobs and used + threads.get(stage, 1) <= cores


def schedule(plan: Sequence[str], after: Mapping[str, set[str]], seconds: Mapping[str, float],
             threads: Mapping[str, int], jobs: int, cores: int,
             running: Mapping[str, float] | None = None) -> list[Slot]:
    """The plan laid out as :class:`Jobs` takes it, each stage lasting its ``seconds``: at every
    end, the stages of ``plan`` in order whose ``after`` stages are done and that :func:`fits`.
    ``running``: stages already running and the seconds they have left. Sorted by start.

    >>> plan = ["a", "b", "c"]
    >>> after = {"a": set(), "b": set(), "c": {"a"}}
    >>> [(s.stage, s.start, s.end) for s in schedule(plan, after, {"a": 1, "b": 3, "c": 1},
    ...                                               {}, jobs=2, cores=2)]
    [('a', 0.0, 1.0), ('b', 0.0, 3.0), ('c', 1.0, 2.0)]
    """
    now, slots = 0.0, [Slot(s, 0.0, float(left)) for s, left in (running or {}).items()]
    ends = {s.stage: s.end for s in slots}
    waiting = [s for s in plan if s not in ends]
    while waiting:
        on = [s for s, end in ends.items() if end > now]
        for stage in list(waiting):
            if all(d not in waiting and ends.get(d, 0.0) <= now for d in after.get(stage, ())) \
                    and fits(stage, threads, on, jobs, cores):
                ends[stage] = now + float(seconds.get(stage, 0.0))
                slots.append(Slot(stage, now, ends[stage]))
                waiting.remove(stage)
                on.append(stage)
        later = [end for end in ends.values() if end > now]
        if not later and waiting:   # nothing runs and nothing could start
            raise ValueError(f"the plan is not in dependency order: {waiting[0]} waits for "
                             f"{sorted(after.get(waiting[0], ()))}")
        now = min(later, default=now)
    return sorted(slots, key=lambda s: (s.start, plan.index(s.stage) if s.stage in plan else -1))


class Jobs:
    """Runs ``plan`` side by side: ``start(stage)`` launches a stage (a :class:`subprocess.Popen`
    with its output on a text pipe); :meth:`events` yields ``("start", stage, None)``,
    ``("line", stage, text)`` and ``("end", stage, exit status)`` as they happen, starting stages
    as :func:`schedule` does. After a stage fails, or :meth:`stop`, no stage starts; the running
    ones finish (or stop on the SIGINT :meth:`stop` sends them) and their events still come.

    >>> import sys
    >>> run = Jobs(["a", "b"], {"b": {"a"}}, {}, jobs=2, cores=2, start=lambda s: subprocess.Popen(
    ...     [sys.executable, "-c", f"print('{s} ran')"], stdout=subprocess.PIPE, text=True))
    >>> [e for e in run.events() if e[0] != "start"]
    [('line', 'a', 'a ran'), ('end', 'a', 0), ('line', 'b', 'b ran'), ('end', 'b', 0)]
    """

    def __init__(self, plan: Sequence[str], after: Mapping[str, set[str]],
                 threads: Mapping[str, int], jobs: int, cores: int,
                 start: Callable[[str], subprocess.Popen]):
        self.plan, self.after, self.threads = list(plan), after, threads
        self.jobs, self.cores, self._start = jobs, cores, start
        self.running: dict[str, subprocess.Popen] = {}
        self.done: dict[str, int] = {}
        self.stopped = self._begun = False
        self._events: queue.Queue = queue.Queue()

    def _ready(self) -> list[str]:
        return [s for s in self.plan if s not in self.done and s not in self.running
                and all(self.done.get(d) == 0 for d in self.after.get(s, ()) if d in self.plan)]

    def _launch(self) -> Iterator[tuple[str, str, None]]:
        if self.stopped:
            return
        for stage in self._ready():
            if fits(stage, self.threads, list(self.running), self.jobs, self.cores):
                proc = self._start(stage)
                self.running[stage] = proc
                threading.Thread(target=self._read, args=(stage, proc), daemon=True).start()
                yield ("start", stage, None)

    def _read(self, stage: str, proc: subprocess.Popen) -> None:
        for text in proc.stdout:
            self._events.put(("line", stage, text.rstrip("\n")))
        self._events.put(("end", stage, proc.wait()))

    def _signal(self, sig: int) -> None:
        """``sig`` to every running stage: to its process group where it has one of its own
        (``start_new_session``: DVC ignores a SIGINT while its stage's command runs; the command
        must get it)."""
        self.stopped = True
        for proc in self.running.values():
            if proc.poll() is not None:
                continue
            with contextlib.suppress(ProcessLookupError):
                if os.getpgid(proc.pid) == proc.pid:
                    os.killpg(proc.pid, sig)
                else:
                    proc.send_signal(sig)

    def stop(self) -> None:
        """Start no more stages, and send the running ones a SIGINT (a Ctrl-C)."""
        self._signal(signal.SIGINT)

    def kill(self) -> None:
        """End the running stages at once (SIGTERM)."""
        self._signal(signal.SIGTERM)

    def step(self) -> list[tuple[str, str, object]] | None:
        """The next events (the stages it starts, then one line or end and the stages that end
        lets start), waiting for them; ``None`` once nothing runs and nothing may start. A
        Ctrl-C while it waits leaves the run as it was: call it again to go on."""
        if not self._begun:
            self._begun = True
            started = list(self._launch())
            if started:
                return started
        if not self.running:
            return None
        event = self._events.get()
        if event[0] != "end":
            return [event]
        del self.running[event[1]]
        self.done[event[1]] = event[2]
        if event[2] != 0:
            self.stopped = True
        return [event, *self._launch()]

    def events(self) -> Iterator[tuple[str, str, object]]:
        """Every event of the run, as :meth:`step` gives them."""
        while (batch := self.step()) is not None:
            yield from batch
        # stages never started because an input failed or the run stopped stay out of done


class Timeline:
    """The lines of a side-by-side run: the plan (:meth:`header`: each stage's expected start,
    threads, seconds and the stages beside it), a line as each stage starts (:meth:`started`:
    ``[k/N] stage | elapsed | about T left``), and the time left: the :func:`schedule` of what
    is not done, each stage's expected seconds rescaled by the pace of the finished ones (the
    plan counting as ``prior`` seconds of stages on time).

    >>> now = [0.0]
    >>> t = Timeline(["a", "b", "c"], {"c": {"a"}}, {"a": 30, "b": 60, "c": 30}, {}, 2, 2,
    ...              clock=lambda: now[0], prior=0.0)
    >>> print(t.header(), end="")
    3 stages to run, 2 at a time on 2 cores: expected about 60 s (one at a time 2.0 min)
      +0 s     a  1 thread  30 s  beside b
      +0 s     b  1 thread  60 s  beside a, c
      +30 s    c  1 thread  30 s  beside b
    >>> print(t.started("a"), t.started("b"), sep="", end="")
    [1/3] a | 0 s elapsed | about 60 s left
    [2/3] b | 0 s elapsed | about 60 s left | beside a
    >>> now[0] = 45.0   # a took 45 s for 30: the rest is expected 1.5 times slower
    >>> t.ended("a", ran=True)
    >>> print(t.started("c"), end="")
    [3/3] c | 45 s elapsed | about 45 s left | beside b
    """

    def __init__(self, plan: Sequence[str], after: Mapping[str, set[str]],
                 expected: Mapping[str, float], threads: Mapping[str, int], jobs: int,
                 cores: int, clock: Callable[[], float], prior: float = 300.0):
        self.plan, self.after, self.expected = list(plan), after, expected
        self.threads, self.jobs, self.cores, self.clock, self.prior = threads, jobs, cores, clock, prior
        self.t0 = clock()
        self.begun: dict[str, float] = {}
        self.finished: dict[str, float] = {}   # stage -> seconds, of the stages that ran

    def _schedule(self, plan, seconds, running=None) -> list[Slot]:
        return schedule(plan, self.after, seconds, self.threads, self.jobs, self.cores, running)

    def header(self) -> str:
        if not self.plan:
            return "every stage is up to date: nothing to run\n"
        slots = self._schedule(self.plan, self.expected)
        total = max(s.end for s in slots)
        lines = [f"{len(self.plan)} stages to run, {self.jobs} at a time on {self.cores} cores: "
                 f"expected about {duration(total)} (one at a time "
                 f"{duration(sum(self.expected.get(s, 0.0) for s in self.plan))})"]
        width = max(len(s) for s in self.plan)
        for s in slots:
            beside = [o.stage for o in slots if o is not s and o.start < s.end and s.start < o.end]
            n = self.threads.get(s.stage, 1)
            lines.append(f"  {'+' + duration(s.start):<8} {s.stage:<{width}}  {n} thread"
                         f"{'s' if n != 1 else ''}  {duration(s.end - s.start)}"
                         f"{'  beside ' + ', '.join(beside) if beside else ''}")
        return "\n".join(lines) + "\n"

    def left(self) -> float:
        """Expected seconds until the plan is done, from now."""
        rate = pace(self.finished, self.expected, self.prior)
        now = self.clock()
        running = {s: max(rate * self.expected.get(s, 0.0) - (now - t), 0.0)
                   for s, t in self.begun.items() if s not in self.finished}
        rest = [s for s in self.plan if s not in self.begun]
        seconds = {s: rate * self.expected.get(s, 0.0) for s in rest}
        return max((s.end for s in self._schedule(rest, seconds, running)), default=0.0)

    def started(self, stage: str) -> str:
        beside = [s for s in self.begun if s not in self.finished]
        self.begun[stage] = self.clock()
        k = len([s for s in self.begun if s in self.plan]) if stage in self.plan else "?"
        return (f"[{k}/{len(self.plan)}] {stage} | "
                f"{duration(self.begun[stage] - self.t0)} elapsed | about {duration(self.left())} "
                f"left{' | beside ' + ', '.join(beside) if beside else ''}\n")

    def ended(self, stage: str, ran: bool) -> None:
        """``stage`` ended; ``ran``: it ran (its seconds count), rather than was up to date."""
        if ran:
            self.finished[stage] = round(self.clock() - self.begun[stage], 1)
        else:
            self.expected = {**self.expected, stage: 0.0}
            self.finished[stage] = 0.0


def timeline(root: Path, jobs: int, force: bool, n_cores: int):
    """A side-by-side run's :class:`~nwnlib.experiments.stages.Survey`, :class:`Timeline`, the
    times file's contents and this scale's part of them (the run adds to it)."""
    found = survey(root, force)
    times, measured = stage_times(root)
    expected = expected_seconds(found.plan, found.metrics, measured, root)
    threads = stage_threads({s: found.params.get(s, []) for s in found.plan}, root)
    line = Timeline(found.plan, found.after, expected, threads, jobs, n_cores, time.perf_counter,
                    PACE_PRIOR)
    return found, line, times, measured


# what each dvc repro prints after its stage about committing: said once for the run at its end
DVC_HINTS = re.compile(r"^(To track the changes with git, run:|\tgit add |To enable auto staging, "
                       r"run:|\tdvc config core.autostage|Use `dvc push` to send|\s*$)")


def run_jobs(jobs: int, root: str | Path = ".", force: bool = False, out: TextIO | None = None,
             n_cores: int | None = None) -> int:
    """Run the plan's stages side by side: at most ``jobs`` at once, their threads
    (:func:`~nwnlib.experiments.stages.stage_threads`) within ``n_cores`` (default: every core
    this process may use), each as its own ``dvc repro --single-item STAGE`` (``--force`` with
    ``force``), in dependency order. Prints the plan, ``[k/N] stage | elapsed | about T left |
    beside ...`` as each starts, and every line of a stage's output after its name (``stage |
    line``). After a stage fails no other starts, and the running ones finish; a Ctrl-C stops
    them all (a second one ends them at once). Stopped either way, it puts back the committed
    files the run had removed and says which stages are left, as
    :func:`nwnlib.experiments.reproduce.run` does. Returns 0, the first failing stage's status,
    or 130 after a Ctrl-C.
    """
    root, out = Path(root), out or sys.stdout
    n_cores = n_cores or cores()
    found, line, times, measured = timeline(root, jobs, force, n_cores)
    threads = line.threads
    env = {**os.environ, "PYTHONUNBUFFERED": "1", "DVC_NO_ANALYTICS": "1"}
    dvc = [dvc_executable(), "--wait-for-lock", "repro", "--single-item", *(["--force"] if force else [])]

    def start(stage: str) -> subprocess.Popen:
        # a session of its own: a Ctrl-C reaches this runner, which stops every stage
        return subprocess.Popen([*dvc, stage], cwd=root, env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True, bufsize=1,
                                start_new_session=True)

    before = before_run(root)
    out.write(line.header())
    out.flush()
    runner = Jobs(found.plan, found.after, threads, jobs, n_cores, start)
    ran: set[str] = set()
    failed: dict[str, int] = {}
    interrupted = False

    def show(event) -> None:
        kind, stage, value = event
        if kind == "start":
            text = line.started(stage)
        elif kind == "line":
            if value.startswith(KERNEL_NOISE) or DVC_HINTS.match(value):
                return
            if RUNNING.match(value):
                ran.add(stage)
            text = f"{stage} | {value}\n"
        else:
            line.ended(stage, ran=stage in ran and value == 0)
            if value != 0:
                failed[stage] = value
                text = f"{stage} | failed (exit {value})\n"
            else:
                text = ""
                if stage in ran:
                    measured[stage] = line.finished[stage]
                    save_times(root, times)
        out.write(text)
        out.flush()

    try:
        while True:
            try:
                if (batch := runner.step()) is None:
                    break
                for event in batch:
                    show(event)
            except KeyboardInterrupt:   # stop every stage (each in a session of its own)
                if interrupted:
                    raise
                interrupted = True
                runner.stop()
    except BaseException:   # a second Ctrl-C: end the stages, put back what they removed
        runner.kill()
        out.write(restore(root, before) + "\n")
        out.flush()
        raise
    total = duration(line.clock() - line.t0)
    if not failed and not interrupted:
        out.write(f"done in {total}: {len(ran)} stages run (git add dvc.lock and the outputs "
                  "to keep them)\n")
        out.flush()
        return 0
    out.write(restore(root, before) + "\n")
    with contextlib.suppress(RuntimeError, FileNotFoundError):
        left = plan(root)   # after the restore: what a plain run does next
        stopped = sorted(set(failed) & set(left))
        out.write(f"stopped after {total}{' (Ctrl-C)' if interrupted else ''}; "
                  f"{len([s for s in ran if s not in failed])} stages finished"
                  f"{'; did not finish: ' + ', '.join(stopped) if stopped else ''}. "
                  f"Run it again to resume: {len(left)} stages left"
                  f"{' from ' + left[0] if left else ''}\n")
    out.flush()
    return 130 if interrupted else next(iter(failed.values()))
