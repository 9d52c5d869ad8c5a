"""``make reproduce``: ``dvc repro`` that says what runs and how far it is (docs/design.md §9, issue 20).

``nwn reproduce [--root DIR] [--plan] [DVC_ARGS ...]`` (:func:`cli`): ``--root`` and ``--plan``
anywhere among the arguments, every other one (``--force``, ``--dry``, a stage, ``-s``) passed
on to ``dvc repro``; a ``--`` is dropped, and what follows it goes to DVC as it is.

Before the first stage it lists the stages DVC will run (:func:`plan`: a stage whose
dependencies, parameters and outputs match ``dvc.lock`` is skipped, so an interrupted run
resumes at its first unfinished stage) with their expected seconds; ``--plan`` prints just that.
While DVC runs, its output and the notebooks' (papermill ``--log-output``: cells, and every
fit's epochs from :mod:`nwnlib.detect.progress`) pass through, and each stage starts with a line
``[k/N] stage | elapsed | about T left`` (ipykernel's warning that a kernel runs over a local TCP
socket, printed once per notebook, is left out).

DVC removes a stage's outputs before it runs it, so a run stopped in a stage (Ctrl-C, a failing
stage) would leave committed figures, tables and metrics missing; :func:`run` then puts back,
from git, the tracked files that went missing during the run (never over a file that exists),
says how many, and which stages are left.

The expected seconds of a stage are what it took on this machine the last time it finished at
the same ``scale`` (``build/stage_seconds.json``, written as stages end), else an estimate from
the committed metrics it writes (the fit and search seconds recorded in ``figures/metrics``, on
the machine that last ran it, plus :data:`STAGE_OVERHEAD`). The time left is the remaining stages' expected
seconds, rescaled by how the stages done so far compared with theirs.
"""

from __future__ import annotations

import argparse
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

from ..base.files import write_text_atomic
from ..detect.progress import duration

__all__ = ["STAGE_OVERHEAD", "Progress", "cli", "expected_seconds", "plan", "recorded_seconds",
           "run"]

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


class _NoGit(Exception):
    """git cannot say which tracked files are missing here (not a work tree, git absent)."""


def _git(root: Path, *args: str, stdin: bytes = b"") -> bytes:
    try:
        proc = subprocess.run(["git", *args], cwd=root, input=stdin, capture_output=True)
    except OSError as exc:   # no git on PATH
        raise _NoGit(f"git not found ({exc.strerror})") from exc
    if proc.returncode:
        said = proc.stderr.decode(errors="replace").strip().splitlines()
        raise _NoGit(said[-1] if said else f"git {args[0]} exited {proc.returncode}")
    return proc.stdout


def _missing(root: Path) -> set[str]:
    """The git-tracked files under ``root`` missing from the working tree (paths relative to
    it; ``git ls-files --deleted``). :class:`_NoGit` where git cannot tell."""
    return {os.fsdecode(f) for f in _git(root, "ls-files", "--deleted", "-z").split(b"\0") if f}


def _restore(root: Path, before: set[str] | str) -> str:
    """Put back the tracked files under ``root`` that are missing now but were not before the
    run (``before``: :func:`_missing` then, or why git could not tell), as git has them (its
    index: the committed file, or the one staged), with ``git checkout-index --stdin``: the
    paths taken literally, never over a file that exists. The line that says how many."""
    try:
        if isinstance(before, str):
            raise _NoGit(before)
        lost = sorted(_missing(root) - before)
        if lost:
            _git(root, "checkout-index", "-u", "-z", "--stdin",
                 stdin=b"".join(os.fsencode(f) + b"\0" for f in lost))
    except _NoGit as exc:
        return f"{root}: committed files DVC removed are not restored ({exc}): nothing restored"
    if not lost:
        return "no committed file is missing: nothing to restore"
    back = [f for f in lost if os.path.lexists(root / f)]
    failed = [f for f in lost if f not in back]
    return (f"restored {len(back)} committed file{'s' if len(back) != 1 else ''} the run had "
            f"removed{': ' if back else ''}{', '.join(back[:3])}{', ...' if len(back) > 3 else ''}"
            f"{f' (not {len(failed)}: ' + ', '.join(failed) + ')' if failed else ''}")


def _progress(root: Path, planned: bool) -> tuple[Progress, dict[str, dict[str, float]], dict[str, float]]:
    """The :class:`Progress` of a run in ``root`` (``planned``: a plain ``dvc repro``, whose
    stages :func:`plan` knows), the times file's contents and this scale's part of them."""
    stages, metrics_of = _survey(root) if planned else ([], {})
    times = _read_times(root / TIMES_FILE)
    measured = times.setdefault(_scale(root), {})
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
    dvc = list(command) if command is not None else [_dvc(), "repro", *args]
    times_path = root / TIMES_FILE
    try:
        before: set[str] | str = _missing(root)   # missing already: not the run's to put back
    except _NoGit as exc:
        before = str(exc)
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
        out.write(_restore(root, before) + "\n")
        out.flush()
        raise
    total = duration(progress.clock() - progress.t0)
    if rc == 0:
        out.write(f"done in {total}: {len(progress.finished)} stages run\n")
        out.flush()
        return rc
    restored = _restore(root, before)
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
        usage="nwn reproduce [-h] [--root DIR] [--plan] [DVC_ARGS ...]",
        description="`make reproduce`: dvc repro with the stages to run, their expected seconds, "
                    "and [k/N] stage | elapsed | time left at each stage. Stopped (Ctrl-C, a "
                    "failing stage), it puts back the committed files DVC had removed; run again, "
                    "it resumes at its first unfinished stage.",
        epilog="Every other argument, anywhere, goes to dvc repro (e.g. --force, --dry, a stage, "
               "-s STAGE; `dvc repro --help` lists them); after `--` all do, as they are.")
    p.add_argument("--root", default=".", metavar="DIR", help="the repository (.)")
    p.add_argument("--plan", action="store_true",
                   help="list the stages a plain dvc repro would run, with their expected "
                        "seconds, and run nothing")
    return p


def cli(argv: Sequence[str]) -> int:
    """``nwn reproduce ARGV``: ``--root DIR`` (``--root=DIR``), ``--plan`` and ``-h`` wherever
    they are; every other argument goes to ``dvc repro`` (:func:`run`) in its order, and so
    does all after a ``--`` (the ``--`` itself is dropped). The exit status: DVC's, or 0 after
    ``--plan``. Errors (no ``dvc.yaml`` under the root, ``--plan`` with DVC's options) raise
    :class:`ValueError`, :class:`FileNotFoundError` or :class:`RuntimeError` naming the file.

    >>> cli(["--plan", "--force"])
    Traceback (most recent call last):
    ...
    ValueError: --plan shows a plain dvc repro's stages; with --force ask DVC: nwn reproduce --dry --force
    """
    argv = list(argv)
    cut = argv.index("--") if "--" in argv else len(argv)
    opts, dvc_args = _parser().parse_known_args(argv[:cut])
    dvc_args += [a for a in argv[cut + 1:] if a != "--"]
    if opts.plan:
        if dvc_args:
            given = " ".join(dvc_args)
            raise ValueError(f"--plan shows a plain dvc repro's stages; with {given} ask DVC: "
                             f"nwn reproduce --dry {given}")
        sys.stdout.write(_progress(Path(opts.root), True)[0].header())
        return 0
    return run(dvc_args, opts.root)
