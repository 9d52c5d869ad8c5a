"""Putting back the committed files a stopped ``dvc repro`` had removed (docs/design.md §9).

DVC removes a stage's outputs before it runs it, so a run stopped in a stage (Ctrl-C, a failing
stage) would leave committed figures, tables and metrics missing. :func:`missing` before the run
and :func:`restore` after it put back, from git, the tracked files that went missing during the
run, never over a file that exists nor one missing before it. ``make reproduce`` uses them
whether its stages run one at a time or side by side (:mod:`nwnlib.experiments.reproduce`).
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

__all__ = ["NoGit", "before_run", "missing", "restore"]


class NoGit(Exception):
    """git cannot say which tracked files are missing here (not a work tree, git absent)."""


def _git(root: Path, *args: str, stdin: bytes = b"") -> bytes:
    try:
        proc = subprocess.run(["git", *args], cwd=root, input=stdin, capture_output=True)
    except OSError as exc:   # no git on PATH
        raise NoGit(f"git not found ({exc.strerror})") from exc
    if proc.returncode:
        said = proc.stderr.decode(errors="replace").strip().splitlines()
        raise NoGit(said[-1] if said else f"git {args[0]} exited {proc.returncode}")
    return proc.stdout


def missing(root: Path) -> set[str]:
    """The git-tracked files under ``root`` missing from the working tree (paths relative to
    it; ``git ls-files --deleted``). :class:`NoGit` where git cannot tell.

    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     os.environ["GIT_CEILING_DIRECTORIES"] = d
    ...     try:
    ...         missing(Path(d))
    ...     except NoGit as exc:
    ...         print("no work tree")
    ...     finally:
    ...         del os.environ["GIT_CEILING_DIRECTORIES"]
    no work tree
    """
    return {os.fsdecode(f) for f in _git(root, "ls-files", "--deleted", "-z").split(b"\0") if f}


def before_run(root: Path) -> set[str] | str:
    """:func:`missing` before a run, or why git cannot tell (what :func:`restore` takes)."""
    try:
        return missing(root)
    except NoGit as exc:
        return str(exc)


def restore(root: Path, before: set[str] | str) -> str:
    """Put back the tracked files under ``root`` that are missing now but were not before the
    run (``before``: :func:`before_run`), as git has them (its index: the committed file, or the
    one staged), with ``git checkout-index --stdin``: the paths taken literally, never over a
    file that exists. The line that says how many."""
    try:
        if isinstance(before, str):
            raise NoGit(before)
        lost = sorted(missing(root) - before)
        if lost:
            _git(root, "checkout-index", "-u", "-z", "--stdin",
                 stdin=b"".join(os.fsencode(f) + b"\0" for f in lost))
    except NoGit as exc:
        return f"{root}: committed files DVC removed are not restored ({exc}): nothing restored"
    if not lost:
        return "no committed file is missing: nothing to restore"
    back = [f for f in lost if os.path.lexists(root / f)]
    failed = [f for f in lost if f not in back]
    return (f"restored {len(back)} committed file{'s' if len(back) != 1 else ''} the run had "
            f"removed{': ' if back else ''}{', '.join(back[:3])}{', ...' if len(back) > 3 else ''}"
            f"{f' (not {len(failed)}: ' + ', '.join(failed) + ')' if failed else ''}")
