"""``make reproduce``: ``dvc repro`` that says what runs and how far it is (docs/design.md §9,
issues 20 and 29).

``nwn reproduce [--root DIR] [--plan] [-j N] [DVC_ARGS ...]`` (:func:`cli`): ``--root``,
``--plan`` and ``-j`` anywhere among the arguments, every other one (``--force``, ``--dry``, a
stage, ``-s``) passed on to ``dvc repro``; a ``--`` is dropped, and what follows it goes to DVC
as it is. With no DVC arguments but ``--force``, the plan's stages run side by side
(:mod:`nwnlib.experiments.jobs`, ``-j`` of them at most, as many as the cores allow by default);
``-j 1`` or DVC's options: one ``dvc repro``, here (:func:`run`). ``nwn reproduce --check ...`` is
the claims check (:mod:`nwnlib.experiments.check`).

Before the first stage it lists the stages DVC will run (:func:`plan`: a stage whose
dependencies, parameters and outputs match ``dvc.lock`` is skipped, so an interrupted run
resumes at its first unfinished stage) with their expected seconds
(:func:`~nwnlib.experiments.stages.expected_seconds`); ``--plan`` prints just that. While DVC
runs, its output and the notebooks' (papermill ``--log-output``: cells, and every fit's epochs
from :mod:`nwnlib.detect.progress`) pass through, and each stage starts with a line ``[k/N]
stage | elapsed | about T left`` (ipykernel's warning that a kernel runs over a local TCP
socket, printed once per notebook, is left out).

DVC removes a stage's outputs before it runs it, so a run stopped in a stage (Ctrl-C, a failing
stage) would leave committed figures, tables and metrics missing; :func:`run` then puts back,
from git, the tracked files that went missing during the run (never over a file that exists;
:mod:`nwnlib.experiments.restore`), says how many, and which stages are left. The time left is
the remaining stages' expected seconds, rescaled by how the stages done so far compared with
theirs.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import re
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TextIO

from ..detect.progress import duration
from . import jobs as side_by_side
from .restore import before_run, restore
from .stages import (
    KERNEL_NOISE,
    RUNNING,
    STAGE_OVERHEAD,
    Survey,
    cores,
    dvc_executable,
    expected_seconds,
    pace,
    plan,
    recorded_seconds,
    save_times,
    stage_times,
    survey,
)

__all__ = ["STAGE_OVERHEAD", "Progress", "cli", "expected_seconds", "plan", "recorded_seconds",
           "run"]

LOCKED = re.compile(r"^Updating lock file")   # DVC has recorded the stage it ran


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
        (:func:`~nwnlib.experiments.stages.pace`: the plan counting as ``PACE_PRIOR`` seconds of
        stages on time, so that a few short stages do not swing it)."""
        left = sum(self.expected.get(s, 0.0) for s in self.plan if s not in self.finished)
        return pace(self.finished, self.expected) * left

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

LOCKED = re.compile(r"^Updating lock file")   # DVC has recorded the stage it ran


def _progress(root: Path, planned: bool) -> tuple[Progress, dict[str, dict[str, float]], dict[str, float]]:
    """The :class:`Progress` of a run in ``root`` (``planned``: a plain ``dvc repro``, whose
    stages :func:`plan` knows), the times file's contents and this scale's part of them."""
    found = survey(root) if planned else Survey([], {}, {}, {})
    stages, metrics_of = found.plan, found.metrics
    times, measured = stage_times(root)
    return Progress(stages, expected_seconds(stages, metrics_of, measured, root)), times, measured


def run(args: Sequence[str] = (), root: str | Path = ".", out: TextIO | None = None,
        command: Sequence[str] | None = None) -> int:
    """Run ``dvc repro ARGS`` in ``root`` with the stage lines; returns DVC's exit status.
    ``command`` replaces ``dvc repro`` (tests).

    Stopped (a non-zero status: Ctrl-C, a failing stage), it puts back the git-tracked files
    under ``root`` that went missing during the run (the outputs DVC removed before the stage it
    did not finish; never a file that exists, nor one missing before the run; outside a git
    work tree it says so and restores nothing), says how many, and which stages are left: for a
    plain run, :func:`plan` after the restore. Files the stage had rewritten stay as they are.

    The restore cannot make a stage look finished that is not. DVC skips a stage only when its
    command, parameters, dependencies *and* outputs all match its ``dvc.lock`` entry, and the
    stopped stage's entry is still the one from before the run (DVC writes it when a stage
    ends). The restore brings back only files that went missing during the run (the outputs DVC
    removed, of the stage it started), as git has them; it changes no input of that stage. So a
    stage that was to run because a dependency, parameter or its command changed still differs
    from its entry and runs again; so does one whose restored outputs are not what its entry
    records (the entry is from an earlier, uncommitted run) or which it had already rewritten.
    It counts as done only when its inputs still match its entry and git's copies of its
    outputs are the ones the entry records: then they are the recorded result of exactly these
    inputs, what ``dvc checkout`` would give back from DVC's cache, and need no run (a stage
    that ran only because of ``--force``, or because its outputs were edited by hand). Nothing
    needs to be forced to run again; the last lines say which stages are left (for a plain run,
    :func:`plan` after the restore) and whether the stopped one is among them.
    """
    root, out = Path(root), out or sys.stdout
    env = {**os.environ, "PYTHONUNBUFFERED": "1", "DVC_NO_ANALYTICS": "1"}
    planned = command is None and not args
    # else a stage named or DVC's options: DVC decides, the stage lines say "[?]"
    progress, times, measured = _progress(root, planned)
    dvc = list(command) if command is not None else [dvc_executable(), "repro", *args]
    before = before_run(root)   # missing already: not the run's to put back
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
                save_times(root, times)

    def follow() -> int:
        try:
            show(proc.stdout)
            return proc.wait()
        except KeyboardInterrupt:   # DVC got the same Ctrl-C: let it stop the stage and say so
            show(proc.stdout)
            return proc.wait() or 130

    try:
        rc = follow()
    except BaseException:   # a second Ctrl-C while DVC stops: still put back what it removed
        out.write(restore(root, before) + "\n")
        out.flush()
        raise
    total = duration(progress.clock() - progress.t0)
    if rc == 0:
        out.write(f"done in {total}: {len(progress.finished)} stages run\n")
        out.flush()
        return rc
    restored = restore(root, before)
    stopped = progress.current   # the stage DVC had started and not finished, if any
    left = [s for s in progress.plan if s not in progress.finished]
    if planned:
        with contextlib.suppress(RuntimeError, FileNotFoundError):
            left = plan(root)   # after the restore: what a plain run does next
    if stopped is None:
        fate = ""
    elif not planned:
        fate = f"; {stopped} did not finish"
    elif stopped in left:
        fate = f"; {stopped} did not finish and runs again"
    else:
        fate = f"; {stopped}'s restored outputs match dvc.lock: it counts as done"
    out.write(f"{restored}{fate}\n")
    where = f" in {stopped}" if stopped else ""
    resume = (f"{len(left)} stages left{' from ' + left[0] if left else ''}" if planned
              else "DVC runs what did not finish")
    out.write(f"stopped after {total} (exit {rc}){where}; {len(progress.finished)} stages finished. "
              f"Run it again to resume: {resume}\n")
    out.flush()
    return rc


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="nwn reproduce", allow_abbrev=False,   # --p is dvc repro's, not --plan
        usage="nwn reproduce [-h] [--root DIR] [--plan] [-j N] [--check ...] [DVC_ARGS ...]",
        description="`make reproduce`: dvc repro with the stages to run, their expected seconds, "
                    "and [k/N] stage | elapsed | time left at each stage, independent stages side "
                    "by side. Stopped (Ctrl-C, a failing stage), it puts back the committed files "
                    "DVC had removed; run again, it resumes at its first unfinished stage.",
        epilog="Every other argument, anywhere, goes to dvc repro (e.g. --force, --dry, a stage, "
               "-s STAGE; `dvc repro --help` lists them); after `--` all do, as they are. With "
               "options other than --force, the stages run one at a time (DVC decides which).")
    p.add_argument("--root", default=".", metavar="DIR", help="the repository (.)")
    p.add_argument("--plan", action="store_true",
                   help="list the stages a plain dvc repro would run, with their expected "
                        "seconds and which run together, and run nothing")
    p.add_argument("-j", "--jobs", type=int, default=None, metavar="N",
                   help="stages at a time, their fits' threads within the cores (default: as "
                        "many as the cores allow; 1: one dvc repro, one stage at a time)")
    p.add_argument("--check", action="store_true",
                   help="the claims check (make check): the rest of the arguments are its own "
                        "(nwn reproduce --check --help)")
    return p


def cli(argv: Sequence[str]) -> int:
    """``nwn reproduce ARGV``: ``--root DIR`` (``--root=DIR``), ``--plan``, ``-j N`` and ``-h``
    wherever they are; every other argument goes to ``dvc repro`` (:func:`run`) in its order,
    and so does all after a ``--`` (the ``--`` itself is dropped). Without DVC arguments (or
    with ``--force`` alone) the stages run side by side
    (:func:`nwnlib.experiments.jobs.run_jobs`, ``-j`` of them at most; default :func:`cores`),
    else one at a time. ``--check`` hands the rest to the claims
    check (:mod:`nwnlib.experiments.check`). The exit status: DVC's, or 0 after ``--plan``.
    Errors (no ``dvc.yaml`` under the root, ``--plan`` with DVC's options, ``-j`` below 1 or with
    DVC's options) raise :class:`ValueError`, :class:`FileNotFoundError` or
    :class:`RuntimeError` naming the file.

    >>> cli(["--plan", "--dry"])
    Traceback (most recent call last):
    ...
    ValueError: --plan shows a plain dvc repro's stages; with --dry ask DVC: nwn reproduce --dry --dry
    >>> cli(["-j", "2", "--dry"])
    Traceback (most recent call last):
    ...
    ValueError: -j 2 runs stages side by side; with --dry one at a time: nwn reproduce -j 1 --dry
    """
    argv = list(argv)
    if argv[:1] == ["--check"]:
        from . import check

        return check.main(argv[1:])
    cut = argv.index("--") if "--" in argv else len(argv)
    opts, dvc_args = _parser().parse_known_args(argv[:cut])
    dvc_args += [a for a in argv[cut + 1:] if a != "--"]
    if opts.check:
        raise ValueError("--check comes first: nwn reproduce --check [its options]")
    if opts.jobs is not None and opts.jobs < 1:
        raise ValueError(f"-j must be at least 1, got {opts.jobs}")
    force = dvc_args in (["--force"], ["-f"])
    side = not dvc_args or force
    jobs = opts.jobs if opts.jobs is not None else (cores() if side else 1)
    if jobs > 1 and not side:
        given = " ".join(dvc_args)
        raise ValueError(f"-j {jobs} runs stages side by side; with {given} one at a time: "
                         f"nwn reproduce -j 1 {given}")
    if opts.plan:
        if dvc_args and not (force and jobs > 1):
            given = " ".join(dvc_args)
            raise ValueError(f"--plan shows a plain dvc repro's stages; with {given} ask DVC: "
                             f"nwn reproduce --dry {given}")
        sys.stdout.write(_plan_text(Path(opts.root), jobs, force))
        return 0
    if jobs > 1:
        return side_by_side.run_jobs(jobs, opts.root, force, n_cores=cores())
    return run(dvc_args, opts.root)


def _plan_text(root: Path, jobs: int, force: bool) -> str:
    """What ``--plan`` prints: one at a time, :class:`Progress`'s header; else the
    :class:`~nwnlib.experiments.jobs.Timeline`'s."""
    if jobs == 1:
        return _progress(root, True)[0].header()
    return side_by_side.timeline(root, jobs, force, cores())[1].header()


